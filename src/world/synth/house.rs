//! Building one house: floors, hallway, rooms, doors, stairs, viewpoints on a jittered grid,
//! objects with their attributes, lighting.

use super::*;

/// Whether a house is generated with the training or the shifted distribution.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Domain {
    Train,
    Unseen,
}

pub(super) struct HouseBuilder {
    pub(super) viewpoints: Vec<Viewpoint>,
    pub(super) edges: Vec<(Vp, Vp)>,
    pub(super) regions: Vec<Region>,
    /// Viewpoints of each region.
    pub(super) members: Vec<Vec<Vp>>,
}

impl HouseBuilder {
    fn add_region(
        &mut self,
        kind: &str,
        floor: u8,
        bounds: [f64; 4],
        wall: [u8; 3],
        fl: [u8; 3],
    ) -> usize {
        self.regions.push(Region {
            id: format!("r{:02}", self.regions.len()),
            kind: kind.to_string(),
            floor,
            bounds: Some(bounds),
            wall_rgb: Some(wall),
            floor_rgb: Some(fl),
        });
        self.members.push(Vec::new());
        self.regions.len() - 1
    }

    fn add_vp(&mut self, position: [f64; 3], floor: u8, region: usize) -> Vp {
        let vp = self.viewpoints.len();
        self.viewpoints.push(Viewpoint {
            id: format!("v{vp:03}"),
            position,
            floor,
            region: Some(region),
        });
        self.members[region].push(vp);
        vp
    }

    fn closest_pair(&self, a: &[Vp], b: &[Vp]) -> (Vp, Vp, f64) {
        let mut best = (a[0], b[0], f64::INFINITY);
        for &x in a {
            for &y in b {
                let d = euclidean(self.viewpoints[x].position, self.viewpoints[y].position);
                if d < best.2 {
                    best = (x, y, d);
                }
            }
        }
        best
    }
}

pub(super) struct PlannedRoom {
    pub(super) kind: &'static str,
    pub(super) floor: usize,
    pub(super) north: bool,
    pub(super) width: f64,
    pub(super) depth: f64,
}

pub(super) fn plan_rooms(rng: &mut ChaCha8Rng, layout: &Layout) -> (Vec<PlannedRoom>, usize) {
    let n_rooms = rng.random_range(layout.rooms.0..=layout.rooms.1);
    let n_floors = rng
        .random_range(layout.floors.0..=layout.floors.1)
        .min(n_rooms / 2)
        .max(1);
    let mut kinds: Vec<&'static str> = vec!["kitchen", "living room", "bathroom", "bedroom"];
    while kinds.len() < n_rooms {
        kinds.push(*weighted(rng, EXTRA_ROOM_WEIGHTS));
    }
    // Kitchen and living room stay on the ground floor; the rest are shuffled over floors.
    let mut rest: Vec<&'static str> = kinds.split_off(2);
    rest.shuffle(rng);
    let mut per_floor: Vec<Vec<&'static str>> = vec![Vec::new(); n_floors];
    per_floor[0].extend(kinds);
    for (i, k) in rest.into_iter().enumerate() {
        // Fill floors evenly so each has at least two rooms.
        let f = if i < 2 * n_floors {
            i % n_floors
        } else {
            rng.random_range(0..n_floors)
        };
        per_floor[f].push(k);
    }
    let mut rooms = Vec::new();
    for (f, list) in per_floor.into_iter().enumerate() {
        let mut order = list;
        order.shuffle(rng);
        for (i, kind) in order.into_iter().enumerate() {
            let small = kind == "closet" || kind == "bathroom" || kind == "laundry room";
            let sizes: &[f64] = if small { &[4.0, 5.0] } else { &[4.0, 5.0, 6.0] };
            rooms.push(PlannedRoom {
                kind,
                floor: f,
                north: i % 2 == 0,
                width: *sizes.choose(rng).unwrap_or(&4.0),
                depth: *sizes.choose(rng).unwrap_or(&4.0),
            });
        }
    }
    (rooms, n_floors)
}

/// Object colour and look, drawn from the category's catalogue or, shifted, outside it.
pub(super) fn draw_attributes(
    rng: &mut ChaCha8Rng,
    cat: &Category,
    domain: Domain,
    shift: &AppearanceShift,
) -> ObjectAttributes {
    let off_catalogue =
        domain == Domain::Unseen && rng.random_bool((0.3 * shift.palette as f64).clamp(0.0, 1.0));
    let colour = if off_catalogue {
        COLOURS.choose(rng).map(|c| c.0).unwrap_or("grey")
    } else {
        cat.colours.choose(rng).copied().unwrap_or("grey")
    };
    let amplitude = match domain {
        Domain::Train => 12.0,
        Domain::Unseen => 12.0 + 40.0 * shift.palette as f64,
    };
    ObjectAttributes {
        colour: Some(colour.to_string()),
        rgb: Some(jitter_rgb(rng, colour_rgb(colour), amplitude)),
        size: cat.has_size.then(|| {
            if rng.random_bool(0.5) {
                "small"
            } else {
                "large"
            }
            .to_string()
        }),
        shape: cat.has_shape.then(|| {
            if rng.random_bool(0.5) {
                "round"
            } else {
                "square"
            }
            .to_string()
        }),
    }
}

pub(super) fn object_weights(
    kind: &RoomType,
    domain: Domain,
    shift: &AppearanceShift,
) -> Vec<(&'static str, f64)> {
    let n = kind.objects.len();
    let m = match domain {
        Domain::Train => 0.0,
        Domain::Unseen => shift.object_mix as f64,
    };
    (0..n)
        .map(|i| {
            let (name, w) = kind.objects[i];
            let reversed = kind.objects[n - 1 - i].1;
            (name, (1.0 - m) * w + m * reversed)
        })
        .collect()
}

pub(super) fn lighting_for(
    rng: &mut ChaCha8Rng,
    domain: Domain,
    shift: &AppearanceShift,
) -> Lighting {
    let brightness = uniform(rng, 0.9, 1.1) as f32;
    let mut gain: [f32; 3] =
        std::array::from_fn(|_| brightness * (1.0 + uniform(rng, -0.05, 0.05) as f32));
    if domain == Domain::Unseen {
        let s = shift.lighting;
        let tint = [1.0 + 0.15 * s, 1.0 + 0.02 * s, 1.0 - 0.2 * s];
        for c in 0..3 {
            gain[c] *= (1.0 - 0.3 * s) * tint[c];
        }
    }
    Lighting { gain }
}

/// Projects an object into each of the 36 views of a camera at `cam` and returns the views
/// where a meaningful part of it falls inside the 640×480 image, with the clipped box.
pub(crate) fn project_object(cam: [f64; 3], centre: [f64; 3], half: [f64; 2]) -> Vec<ViewBox> {
    let focal = (VIEW_HEIGHT as f64 / 2.0) / (VIEW_VFOV_DEG.to_radians() / 2.0).tan();
    let d = [centre[0] - cam[0], centre[1] - cam[1], centre[2] - cam[2]];
    let mut out = Vec::new();
    for view in 0..NUM_VIEWS as u8 {
        let (h, e) = crate::world::view_direction(view);
        let (sh, ch, se, ce) = (h.sin(), h.cos(), e.sin(), e.cos());
        let forward = [sh * ce, ch * ce, se];
        let right = [ch, -sh, 0.0];
        let up = [-sh * se, -ch * se, ce];
        let dot = |a: [f64; 3]| a[0] * d[0] + a[1] * d[1] + a[2] * d[2];
        let zc = dot(forward);
        if zc < 0.2 {
            continue;
        }
        let (xc, yc) = (dot(right), dot(up));
        let cx = VIEW_WIDTH as f64 / 2.0 + focal * xc / zc;
        let cy = VIEW_HEIGHT as f64 / 2.0 - focal * yc / zc;
        let hw = focal * half[0] / zc;
        let hh = focal * half[1].max(0.08) / zc;
        let (x0, x1) = ((cx - hw).max(0.0), (cx + hw).min(VIEW_WIDTH as f64));
        let (y0, y1) = ((cy - hh).max(0.0), (cy + hh).min(VIEW_HEIGHT as f64));
        if x1 - x0 < 4.0 || y1 - y0 < 4.0 {
            continue;
        }
        let visible = (x1 - x0) * (y1 - y0);
        // Keep a view only if a fair part of the box is in it, or the box fills the view.
        if visible < 0.25 * (4.0 * hw * hh) && visible < 0.25 * (VIEW_WIDTH * VIEW_HEIGHT) as f64 {
            continue;
        }
        out.push(ViewBox {
            view,
            bbox: [x0 as f32, y0 as f32, (x1 - x0) as f32, (y1 - y0) as f32],
        });
    }
    out
}

pub(super) fn build_house(
    scan: String,
    rng: &mut ChaCha8Rng,
    layout: &Layout,
    domain: Domain,
    shift: &AppearanceShift,
) -> Scene {
    let (rooms, n_floors) = plan_rooms(rng, layout);
    let mut b = HouseBuilder {
        viewpoints: Vec::new(),
        edges: Vec::new(),
        regions: Vec::new(),
        members: Vec::new(),
    };
    let style_amp = match domain {
        Domain::Train => 15.0,
        Domain::Unseen => 15.0 + 20.0 * shift.palette as f64,
    };
    // Room footprints: rooms of a floor and side are laid out along x.
    let mut footprints = Vec::new();
    let mut cursor = vec![[0.0f64; 2]; n_floors];
    for room in &rooms {
        let side = usize::from(!room.north);
        let x0 = cursor[room.floor][side];
        cursor[room.floor][side] += room.width;
        let (y0, y1) = if room.north {
            (1.0, 1.0 + room.depth)
        } else {
            (-1.0 - room.depth, -1.0)
        };
        footprints.push([x0, y0, x0 + room.width, y1]);
    }
    let length = cursor.iter().map(|c| c[0].max(c[1])).fold(4.0f64, f64::max);
    let mut hallway_vps = Vec::new();
    for f in 0..n_floors {
        let z = f as f64 * FLOOR_HEIGHT_M + CAMERA_HEIGHT_M;
        let r = b.add_region(
            "hallway",
            f as u8,
            [0.0, -1.0, length, 1.0],
            jitter_rgb(rng, HALLWAY.wall, style_amp),
            jitter_rgb(rng, HALLWAY.floor, style_amp),
        );
        let n = ((length / 2.0).floor() as usize).max(1);
        let vps: Vec<Vp> = (0..n)
            .map(|i| {
                b.add_vp(
                    [
                        1.0 + 2.0 * i as f64 + uniform(rng, -0.1, 0.1),
                        uniform(rng, -0.1, 0.1),
                        z,
                    ],
                    f as u8,
                    r,
                )
            })
            .collect();
        for w in vps.windows(2) {
            b.edges.push((w[0], w[1]));
        }
        hallway_vps.push(vps);
    }
    // Rooms: a jittered grid of viewpoints, a door to the hallway, sometimes one to the
    // neighbouring room.
    let mut room_regions = Vec::new();
    for (room, fp) in rooms.iter().zip(&footprints) {
        let rt = room_type(room.kind);
        let z = room.floor as f64 * FLOOR_HEIGHT_M + CAMERA_HEIGHT_M;
        let r = b.add_region(
            room.kind,
            room.floor as u8,
            *fp,
            jitter_rgb(rng, rt.wall, style_amp),
            jitter_rgb(rng, rt.floor, style_amp),
        );
        room_regions.push(r);
        let nx = (room.width / 2.5).ceil() as usize;
        let ny = (room.depth / 2.5).ceil() as usize;
        let (sx, sy) = (room.width / nx as f64, room.depth / ny as f64);
        let mut vps = Vec::new();
        for j in 0..ny {
            for i in 0..nx {
                let p = [
                    fp[0] + (i as f64 + 0.5) * sx + uniform(rng, -0.15, 0.15),
                    fp[1] + (j as f64 + 0.5) * sy + uniform(rng, -0.15, 0.15),
                    z,
                ];
                vps.push(b.add_vp(p, room.floor as u8, r));
            }
        }
        for (a, &x) in vps.iter().enumerate() {
            for &y in &vps[a + 1..] {
                if euclidean(b.viewpoints[x].position, b.viewpoints[y].position) <= MAX_EDGE_M {
                    b.edges.push((x, y));
                }
            }
        }
        let (door_room, door_hall, _) = b.closest_pair(&vps, &hallway_vps[room.floor]);
        b.edges.push((door_room, door_hall));
    }
    for i in 0..rooms.len() {
        for j in (i + 1)..rooms.len() {
            let (a, c) = (&rooms[i], &rooms[j]);
            let touching = a.floor == c.floor
                && a.north == c.north
                && (footprints[i][2] - footprints[j][0]).abs() < 1e-9;
            if touching && rng.random_bool(0.35) {
                let (x, y, d) =
                    b.closest_pair(&b.members[room_regions[i]], &b.members[room_regions[j]]);
                if d <= MAX_EDGE_M {
                    b.edges.push((x, y));
                }
            }
        }
    }
    // Stairs alternate between the west and east ends of the hallways.
    for f in 0..n_floors.saturating_sub(1) {
        let west = f % 2 == 0;
        let end = |list: &Vec<Vp>| if west { list[0] } else { list[list.len() - 1] };
        // The stairs start 2 m beyond whichever hallway end they are at.
        let landing = b.viewpoints[end(&hallway_vps[f])].position[0];
        let x = if west { landing - 2.0 } else { landing + 2.0 };
        let out = if west { -1.2 } else { 1.2 };
        let z = f as f64 * FLOOR_HEIGHT_M + CAMERA_HEIGHT_M;
        let bounds = if west {
            [x - 2.0, -1.0, x + 1.0, 1.0]
        } else {
            [x - 1.0, -1.0, x + 2.0, 1.0]
        };
        let r = b.add_region("stairs", f as u8, bounds, STAIRS_WALL, STAIRS_FLOOR);
        let bottom = b.add_vp([x, 0.0, z], f as u8, r);
        let mid = b.add_vp([x + out, 0.0, z + FLOOR_HEIGHT_M / 2.0], f as u8, r);
        let top = b.add_vp([x, 0.0, z + FLOOR_HEIGHT_M], f as u8 + 1, r);
        b.edges.extend([
            (end(&hallway_vps[f]), bottom),
            (bottom, mid),
            (mid, top),
            (top, end(&hallway_vps[f + 1])),
        ]);
    }
    // Objects: typical of each region's type, placed near one of its viewpoints so at least
    // one viewpoint sees each of them.
    let mut objects = Vec::new();
    for (r, region) in b.regions.iter().enumerate() {
        if region.kind == "stairs" {
            continue;
        }
        let rt = room_type(&region.kind);
        let weights = object_weights(rt, domain, shift);
        let count = if region.kind == "hallway" {
            rng.random_range(1..=3)
        } else {
            rng.random_range(3..=6)
        };
        let bounds = region.bounds.unwrap_or([0.0; 4]);
        for _ in 0..count {
            let name = *weighted(rng, &weights);
            let c = category(name);
            let attributes = draw_attributes(rng, c, domain, shift);
            let scale: f64 = match attributes.size.as_deref() {
                Some("large") => 1.25,
                Some("small") => 0.75,
                _ => 1.0,
            };
            let anchor = b.members[r][rng.random_range(0..b.members[r].len())];
            let ap = b.viewpoints[anchor].position;
            let angle = uniform(rng, 0.0, std::f64::consts::TAU);
            let dist = uniform(rng, 0.8, 2.0);
            let margin = 0.4;
            let x = (ap[0] + dist * angle.sin()).clamp(bounds[0] + margin, bounds[2] - margin);
            let y = (ap[1] + dist * angle.cos()).clamp(bounds[1] + margin, bounds[3] - margin);
            let floor_z = region.floor as f64 * FLOOR_HEIGHT_M;
            objects.push(SceneObject {
                id: objects.len().to_string(),
                category: name.to_string(),
                attributes,
                position: Some([x, y, floor_z + c.z * scale.min(1.0)]),
                half_extent: Some([c.half[0] * scale, c.half[1] * scale]),
                region: Some(r),
            });
        }
    }
    let sightings = b
        .viewpoints
        .iter()
        .map(|vp| {
            objects
                .iter()
                .enumerate()
                .filter(|(_, o)| o.region == vp.region)
                .filter_map(|(i, o)| {
                    let pos = o.position?;
                    if euclidean(pos, vp.position) > VISIBILITY_RANGE_M {
                        return None;
                    }
                    let views = project_object(vp.position, pos, o.half_extent?);
                    (!views.is_empty()).then_some(Sighting { object: i, views })
                })
                .collect()
        })
        .collect();
    let positions = b.viewpoints.iter().map(|v| v.position).collect();
    let graph = NavGraph::new(positions, &b.edges);
    let lighting = lighting_for(rng, domain, shift);
    Scene::new(
        scan,
        b.viewpoints,
        graph,
        b.regions,
        objects,
        sightings,
        lighting,
    )
}
