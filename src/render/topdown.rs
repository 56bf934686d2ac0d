//! Top-down geometry: the graph, rooms and paths of a scene as 2-D primitives per floor,
//! in metres (x east, y north), ready for a terminal canvas, an SVG or Rerun.

use serde::Serialize;

use crate::world::{Scene, Vp};

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RoomOutline {
    pub region: usize,
    pub label: String,
    /// `[xmin, ymin, xmax, ymax]`.
    pub rect: [f64; 4],
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FloorMap {
    pub floor: u8,
    /// `[xmin, ymin, xmax, ymax]` covering every room and viewpoint (with a 1 m margin).
    pub bounds: [f64; 4],
    pub rooms: Vec<RoomOutline>,
    /// Viewpoints on this floor with their 2-D positions.
    pub nodes: Vec<(Vp, [f64; 2])>,
    /// Edges with both ends on this floor.
    pub edges: Vec<[[f64; 2]; 2]>,
    /// Viewpoints on this floor that have an edge to another floor (stairs).
    pub stair_nodes: Vec<Vp>,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TopDown {
    pub floors: Vec<FloorMap>,
}

/// One piece of a path on one floor.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FloorPolyline {
    pub floor: u8,
    pub points: Vec<[f64; 2]>,
}

fn xy(p: [f64; 3]) -> [f64; 2] {
    [p[0], p[1]]
}

impl TopDown {
    pub fn new(scene: &Scene) -> Self {
        let n_floors = scene.num_floors();
        let mut floors: Vec<FloorMap> = (0..n_floors)
            .map(|f| FloorMap {
                floor: f as u8,
                bounds: [
                    f64::INFINITY,
                    f64::INFINITY,
                    f64::NEG_INFINITY,
                    f64::NEG_INFINITY,
                ],
                rooms: Vec::new(),
                nodes: Vec::new(),
                edges: Vec::new(),
                stair_nodes: Vec::new(),
            })
            .collect();
        // Bounds cover every viewpoint with a 1 m margin, and every room outline.
        let grow = |b: &mut [f64; 4], p: [f64; 2], margin: f64| {
            b[0] = b[0].min(p[0] - margin);
            b[1] = b[1].min(p[1] - margin);
            b[2] = b[2].max(p[0] + margin);
            b[3] = b[3].max(p[1] + margin);
        };
        for (i, v) in scene.viewpoints.iter().enumerate() {
            let f = &mut floors[v.floor as usize];
            f.nodes.push((i, xy(v.position)));
            grow(&mut f.bounds, xy(v.position), 1.0);
        }
        for (r, region) in scene.regions.iter().enumerate() {
            if let Some(rect) = region.bounds
                && let Some(f) = floors.get_mut(region.floor as usize)
            {
                f.rooms.push(RoomOutline {
                    region: r,
                    label: region.kind.clone(),
                    rect,
                });
                grow(&mut f.bounds, [rect[0], rect[1]], 0.0);
                grow(&mut f.bounds, [rect[2], rect[3]], 0.0);
            }
        }
        for (a, b, _) in scene.graph.edges() {
            let (fa, fb) = (scene.viewpoints[a].floor, scene.viewpoints[b].floor);
            let (pa, pb) = (
                xy(scene.viewpoints[a].position),
                xy(scene.viewpoints[b].position),
            );
            if fa == fb {
                floors[fa as usize].edges.push([pa, pb]);
            } else {
                floors[fa as usize].stair_nodes.push(a);
                floors[fb as usize].stair_nodes.push(b);
            }
        }
        TopDown { floors }
    }

    /// A path as polylines, split wherever it changes floor.
    pub fn path_polylines(scene: &Scene, path: &[Vp]) -> Vec<FloorPolyline> {
        let mut out: Vec<FloorPolyline> = Vec::new();
        for &v in path {
            let vp = &scene.viewpoints[v];
            let p = xy(vp.position);
            match out.last_mut() {
                Some(l) if l.floor == vp.floor => {
                    if l.points.last() != Some(&p) {
                        l.points.push(p);
                    }
                }
                _ => out.push(FloorPolyline {
                    floor: vp.floor,
                    points: vec![p],
                }),
            }
        }
        out
    }
}
