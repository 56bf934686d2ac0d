//! The panorama picture: the 36 discretised views of a viewpoint as a 12×3 grid of tiles
//! (rows looking up, level, down), centred on the agent's heading, with each visible object
//! drawn as its box in its own (lit) colour and labelled with its name, a numbered marker for
//! each navigable direction, and the region each direction leads to.
//!
//! The same function draws real scans: it needs only the viewpoint's object sightings (names
//! and boxes, as REVERIE's `BBox` files give them); colours and room surfaces are used when
//! the scene has them and replaced by neutral greys and name-derived colours when it does not.
//! Given the viewpoint's skybox ([`PanoramaOptions::backdrop`], from `|images=`), each tile
//! is the real view instead ([`super::backdrop`]) and the boxes are outlines over it, so a
//! person can check what the names alone cannot ("the star shaped chandelier").

use std::sync::Arc;

use super::image::{RgbImage, contrast, shade};
use crate::sim::Panorama;
use crate::world::skybox::CubeMap;
use crate::world::{
    BBox, Scene, VIEW_HEIGHT, VIEW_VFOV_DEG, VIEW_WIDTH, view_direction, wrap_angle,
};

#[derive(Debug, Clone, PartialEq)]
pub struct PanoramaOptions {
    /// Size of one view tile in pixels (the view's 640×480 image scaled down).
    pub tile_width: u32,
    pub tile_height: u32,
    /// Put the agent's heading in the middle column (otherwise column 0 is heading 0°).
    pub centre_on_heading: bool,
    /// A candidate (index into the panorama's candidates) to mark as the one taken.
    pub highlight: Option<usize>,
    /// Pixels per font pixel for labels, heading marks and markers: 1 for pictures seen at
    /// their size or smaller (the terminal's cells), 2 for a page that shows the picture
    /// about as wide as it is, where 5×7 letters would be too small to read.
    pub text_scale: u32,
    /// Objects' names and the heading marks drawn in the picture. Off where the caller
    /// writes them over it as text (the terminal), so no letters show twice.
    pub words: bool,
    /// What each candidate's marker reads (the episode's place numbers); empty: 1, 2, ….
    pub marker_labels: Vec<String>,
    /// The viewpoint's real skybox ([`crate::world::World::skybox`]): tiles show it instead
    /// of grey walls and filled boxes. `None`: today's drawing.
    pub backdrop: Option<Arc<CubeMap>>,
    /// The object the agent points at (an index into the scene's objects), outlined in
    /// white and black wherever it shows: REVERIE's truth needs that very object.
    pub grounded: Option<usize>,
}

impl Default for PanoramaOptions {
    fn default() -> Self {
        PanoramaOptions {
            tile_width: 128,
            tile_height: 96,
            centre_on_heading: true,
            highlight: None,
            text_scale: 1,
            words: true,
            marker_labels: Vec::new(),
            backdrop: None,
            grounded: None,
        }
    }
}

impl PanoramaOptions {
    /// The browser page's panorama: drawn about as wide as the page shows it (1536 px),
    /// letters twice the font's pixels, so labels and heading marks read at the page's size
    /// (a 5×7 font shrunk by the browser does not).
    pub fn page(highlight: Option<usize>) -> PanoramaOptions {
        PanoramaOptions {
            tile_width: 128,
            tile_height: 96,
            centre_on_heading: true,
            highlight,
            text_scale: 2,
            words: true,
            marker_labels: Vec::new(),
            backdrop: None,
            grounded: None,
        }
    }
}

/// The 30° bin of the column the agent faces (the middle one, 6, when centred).
fn agent_bin(pano: &Panorama, centre_on_heading: bool) -> i64 {
    if centre_on_heading {
        ((pano.heading.rem_euclid(std::f64::consts::TAU) / 30f64.to_radians()).round() as i64)
            .rem_euclid(12)
    } else {
        6
    }
}

/// The picture's column (0–11) of heading bin `bin`.
fn column_of(bin: i64, agent_bin: i64) -> i64 {
    (bin - agent_bin + 6).rem_euclid(12)
}

/// The heading mark over column `col`, relative to the agent: `L30`, `AHEAD`, `R30`, ...
pub fn heading_mark(col: i64) -> String {
    match (col - 6) * 30 {
        0 => "AHEAD".to_string(),
        180 | -180 => "BEHIND".to_string(),
        r if r > 0 => format!("R{r}"),
        r => format!("L{}", -r),
    }
}

/// An object's name where the panorama draws it: tile column (0–11, as the picture lays
/// them out) and row (0 looking up, 1 level, 2 down, top to bottom), and the box's top-left
/// corner as a fraction of the tile. For a front end that writes the names as text over
/// the picture (the terminal, whose cells are too coarse for the picture's letters).
#[derive(Debug, Clone, PartialEq)]
pub struct TileLabel {
    pub col: u32,
    pub row: u32,
    pub fx: f32,
    pub fy: f32,
    pub name: String,
    pub colour: [u8; 3],
}

/// The view each object seen is named in: the one where its box is largest (an object spans
/// several views; one name is what a person reads, not one per tile).
fn naming_views(pano: &Panorama) -> std::collections::BTreeMap<usize, u8> {
    let mut best: std::collections::BTreeMap<usize, (u8, f32)> = Default::default();
    for (view, v) in pano.views.iter().enumerate() {
        for &(o, bb) in &v.objects {
            let area = bb[2] * bb[3];
            let e = best.entry(o).or_insert((view as u8, area));
            if area > e.1 {
                *e = (view as u8, area);
            }
        }
    }
    best.into_iter().map(|(o, (v, _))| (o, v)).collect()
}

/// Every object's label, once, in the view it is largest in ([`naming_views`]), largest
/// box first within each tile (the order the picture draws them).
pub fn tile_labels(scene: &Scene, pano: &Panorama, centre_on_heading: bool) -> Vec<TileLabel> {
    let agent = agent_bin(pano, centre_on_heading);
    let naming = naming_views(pano);
    let mut out = Vec::new();
    for view in 0..36u8 {
        for (o, name, bb, colour) in view_objects(scene, pano, view) {
            if naming.get(&o) != Some(&view) {
                continue;
            }
            out.push(TileLabel {
                col: column_of((view % 12) as i64, agent) as u32,
                row: 2 - (view / 12) as u32,
                fx: bb[0] / VIEW_WIDTH as f32,
                fy: bb[1] / VIEW_HEIGHT as f32,
                name: name.to_string(),
                colour,
            });
        }
    }
    out
}

/// The objects of one of the 36 views with the colour the camera records, largest box
/// first (so small ones are drawn on top).
fn view_objects<'a>(
    scene: &'a Scene,
    pano: &Panorama,
    view: u8,
) -> Vec<(usize, &'a str, BBox, [u8; 3])> {
    let mut objects: Vec<(usize, &str, BBox, [u8; 3])> = pano.views[view as usize]
        .objects
        .iter()
        .map(|&(o, bb)| {
            let obj = &scene.objects[o];
            let rgb = obj
                .attributes
                .rgb
                .unwrap_or_else(|| name_colour(&obj.category));
            (o, obj.category.as_str(), bb, scene.lighting.apply(rgb))
        })
        .collect();
    objects.sort_by(|a, b| (b.2[2] * b.2[3]).total_cmp(&(a.2[2] * a.2[3])));
    objects
}

/// Height of the header band (the heading marks) over the tiles, in pixels.
pub fn header_height(opts: &PanoramaOptions) -> u32 {
    band(opts.text_scale.max(1))
}

/// Header and footer bands: a line of text and its margins.
fn band(scale: u32) -> u32 {
    (super::font::HEIGHT + 7) * scale
}
const GRID: [u8; 3] = [20, 20, 20];
const MARKER: [u8; 3] = [255, 220, 0];
const AGENT: [u8; 3] = [230, 30, 30];
/// The grounded object's frame: white, with a black rim, over any picture.
const GROUNDED: [u8; 3] = [255, 255, 255];

/// Image size for `opts`.
pub fn panorama_size(opts: &PanoramaOptions) -> (u32, u32) {
    let s = opts.text_scale.max(1);
    (12 * opts.tile_width, 2 * band(s) + 3 * opts.tile_height)
}

/// A stable colour for objects whose scene gives none (real scans): derived from the name.
fn name_colour(name: &str) -> [u8; 3] {
    let mut h: u32 = 2166136261;
    for b in name.bytes() {
        h = (h ^ b as u32).wrapping_mul(16777619);
    }
    [
        90 + (h & 0x7f) as u8,
        90 + ((h >> 8) & 0x7f) as u8,
        90 + ((h >> 16) & 0x7f) as u8,
    ]
}

fn truncate_to(text: &str, max_px: u32, scale: u32) -> String {
    let max_chars = ((max_px + scale) / (6 * scale)) as usize;
    text.chars().take(max_chars).collect()
}

/// Draws the panorama `pano` of `scene`.
pub fn render_panorama(scene: &Scene, pano: &Panorama, opts: &PanoramaOptions) -> RgbImage {
    let (tw, th) = (opts.tile_width as i64, opts.tile_height as i64);
    let (w, h) = panorama_size(opts);
    let scale = opts.text_scale.max(1);
    let k = scale as i64;
    let header = band(scale) as i64;
    let glyph_h = (super::font::HEIGHT * scale) as i64;
    let mut img = RgbImage::new(w, h, [40, 40, 40]);
    let light = scene.lighting;
    let region = scene.region_of(pano.viewpoint);
    let wall = light.apply(region.and_then(|r| r.wall_rgb).unwrap_or([150, 150, 150]));
    let floor = light.apply(region.and_then(|r| r.floor_rgb).unwrap_or([105, 105, 105]));
    let ceiling = shade(wall, 1.1);
    let agent_bin = agent_bin(pano, opts.centre_on_heading);
    let column_of_bin = |bin: i64| column_of(bin, agent_bin);
    let sx = opts.tile_width as f32 / VIEW_WIDTH as f32;
    let sy = opts.tile_height as f32 / VIEW_HEIGHT as f32;
    let focal = (VIEW_HEIGHT as f64 / 2.0) / (VIEW_VFOV_DEG.to_radians() / 2.0).tan();

    // Header: heading of each column relative to the agent.
    for col in (0..12i64).filter(|_| opts.words) {
        let rel = (col - 6) * 30;
        let label = heading_mark(col);
        let x = col * tw + (tw - super::font::text_width(&label, scale) as i64) / 2;
        let fg = if rel == 0 { AGENT } else { [220, 220, 220] };
        img.draw_text(x, 4 * k, &label, scale, fg);
    }
    for view in 0..36u8 {
        let bin = (view % 12) as i64;
        let row = (view / 12) as i64;
        let x0 = column_of_bin(bin) * tw;
        let y0 = header + (2 - row) * th;
        if let Some(cube) = &opts.backdrop {
            super::backdrop::draw_view(&mut img, x0, y0, tw, th, view, cube);
            // Outlines only: the picture under a box is what the person checks.
            for (_, _, bb, c) in view_objects(scene, pano, view) {
                let bx = x0 + (bb[0] * sx) as i64;
                let by = y0 + (bb[1] * sy) as i64;
                let bw = ((bb[2] * sx) as i64).max(2 * k);
                let bh = ((bb[3] * sy) as i64).max(2 * k);
                for i in 0..k {
                    img.stroke_rect(bx + i, by + i, bw - 2 * i, bh - 2 * i, c);
                }
                img.stroke_rect(bx - 1, by - 1, bw + 2, bh + 2, shade(c, 0.3));
            }
            img.stroke_rect(x0, y0, tw, th, GRID);
            continue;
        }
        // Room surfaces: ceiling above, walls at eye level, floor below.
        match row {
            2 => {
                img.fill_rect(x0, y0, tw, th * 6 / 10, ceiling);
                img.fill_rect(x0, y0 + th * 6 / 10, tw, th - th * 6 / 10, wall);
            }
            1 => {
                img.fill_rect(x0, y0, tw, th * 7 / 10, wall);
                img.fill_rect(x0, y0 + th * 7 / 10, tw, th - th * 7 / 10, floor);
            }
            _ => img.fill_rect(x0, y0, tw, th, floor),
        }
        let objects = view_objects(scene, pano, view);
        for &(_, _, bb, c) in &objects {
            let bx = x0 + (bb[0] * sx) as i64;
            let by = y0 + (bb[1] * sy) as i64;
            let bw = ((bb[2] * sx) as i64).max(2 * k);
            let bh = ((bb[3] * sy) as i64).max(2 * k);
            img.fill_rect(bx, by, bw, bh, c);
            img.stroke_rect(bx, by, bw, bh, shade(c, 0.45));
        }
        img.stroke_rect(x0, y0, tw, th, GRID);
    }
    // The grounded object over every tile it shows in, in a frame no object colour has.
    for view in (0..36u8).filter(|_| opts.grounded.is_some()) {
        let (x0, y0) = (
            column_of_bin((view % 12) as i64) * tw,
            header + (2 - (view / 12) as i64) * th,
        );
        for (o, _, bb, _) in view_objects(scene, pano, view) {
            if Some(o) != opts.grounded {
                continue;
            }
            let bx = x0 + (bb[0] * sx) as i64;
            let by = y0 + (bb[1] * sy) as i64;
            let bw = ((bb[2] * sx) as i64).max(2 * k);
            let bh = ((bb[3] * sy) as i64).max(2 * k);
            for i in 0..2 * k {
                img.stroke_rect(
                    bx - 2 - i,
                    by - 2 - i,
                    bw + 4 + 2 * i,
                    bh + 4 + 2 * i,
                    GROUNDED,
                );
            }
            img.stroke_rect(
                bx - 2 - 2 * k,
                by - 2 - 2 * k,
                bw + 4 + 4 * k,
                bh + 4 + 4 * k,
                [0, 0, 0],
            );
        }
    }
    // Names after every tile, so none is painted over: each object once, where it is
    // largest, and a name that would overlap one already written is left out (the words
    // under the picture list every object).
    let mut written: Vec<[f64; 4]> = Vec::new();
    let naming = naming_views(pano);
    for view in (0..36u8).filter(|_| opts.words) {
        let (x0, y0) = (
            column_of_bin((view % 12) as i64) * tw,
            header + (2 - (view / 12) as i64) * th,
        );
        for (o, name, bb, c) in view_objects(scene, pano, view) {
            if naming.get(&o) != Some(&view) {
                continue;
            }
            // Whole, never cut: a long name runs over the next tile (clear of the names
            // written, or left to the words under the picture).
            let label = name.to_string();
            let bx = (x0 + (bb[0] * sx) as i64).clamp(x0 + 2, x0 + tw - 2);
            let by = (y0 + (bb[1] * sy) as i64 + 2).clamp(y0 + 2, y0 + th - glyph_h - 3);
            let lw = super::font::text_width(&label, scale) as i64;
            let lx = bx.min(x0 + tw - lw - 2).min(w as i64 - lw - 2).max(2);
            let rect = [lx - k, by - k, lx + lw + k, by + glyph_h + k].map(|v| v as f64);
            if written.iter().any(|r| crate::plot::overlaps(rect, *r)) {
                continue;
            }
            written.push(rect);
            let bg = shade(c, 0.6);
            img.draw_label(lx, by, &label, scale, contrast(bg), bg);
        }
    }
    // The agent's heading: a red frame around the level view it faces.
    let ax = column_of_bin(agent_bin) * tw;
    let ay = header + th;
    img.stroke_rect(ax, ay, tw, th, AGENT);
    img.stroke_rect(ax + 1, ay + 1, tw - 2, th - 2, AGENT);
    // Candidate markers at the direction of each navigable viewpoint.
    let mut discs: Vec<(i64, i64)> = Vec::new();
    for (i, c) in pano.candidates.iter().enumerate() {
        let (vh, ve) = view_direction(c.view);
        let dh = wrap_angle(c.heading - vh);
        let de = c.rel_elevation - ve;
        let px = VIEW_WIDTH as f64 / 2.0 + focal * dh.tan();
        let py = VIEW_HEIGHT as f64 / 2.0 - focal * de.tan() / dh.cos();
        let bin = (c.view % 12) as i64;
        let row = (c.view / 12) as i64;
        let x = column_of_bin(bin) * tw + (px as f32 * sx) as i64;
        let mut y = header + (2 - row) * th + (py as f32 * sy) as i64;
        // Two viewpoints in nearly one direction: the later marker moves down, below the
        // first, so neither number hides the other (the column still says the heading).
        while discs
            .iter()
            .any(|&(dx, dy): &(i64, i64)| (dx - x).abs() < 15 * k && (dy - y).abs() < 15 * k)
        {
            y += 15 * k;
        }
        discs.push((x, y));
        let taken = opts.highlight == Some(i);
        if taken {
            // The direction taken: a larger red ring around the marker.
            img.fill_disc(x, y, 11 * k, AGENT);
        }
        img.fill_disc(x, y, 7 * k, [0, 0, 0]);
        img.fill_disc(x, y, 6 * k, MARKER);
        let n = opts
            .marker_labels
            .get(i)
            .cloned()
            .unwrap_or_else(|| (i + 1).to_string());
        img.draw_text(
            x - super::font::text_width(&n, scale) as i64 / 2,
            y - 3 * k,
            &n,
            scale,
            [0, 0, 0],
        );
        if taken && scale > 1 {
            // Where a person reads the picture at its size, the ring gets words too.
            let w = super::font::text_width("TAKEN", scale) as i64;
            img.draw_label(
                x - w / 2,
                y - 12 * k - glyph_h,
                "TAKEN",
                scale,
                [255, 255, 255],
                AGENT,
            );
        }
        let target = scene.region_of(c.viewpoint);
        if target.map(|r| &r.id) != region.map(|r| &r.id)
            && let Some(t) = target
        {
            let label = truncate_to(&t.kind, opts.tile_width.saturating_sub(4), scale);
            let lw = super::font::text_width(&label, scale) as i64;
            img.draw_label(x - lw / 2, y + 10 * k, &label, scale, [0, 0, 0], MARKER);
        }
    }
    // Footer: where this is.
    let vp = &scene.viewpoints[pano.viewpoint];
    // No viewpoint id: Matterport's are 32 hex digits no one reads.
    let footer = format!(
        "{}  {}  HEADING {:.0}",
        scene.id,
        super::describe::level_name(vp.floor).to_uppercase(),
        pano.heading.to_degrees().rem_euclid(360.0)
    );
    let place = region.map(|r| r.kind.as_str()).unwrap_or("");
    img.draw_text(
        4 * k,
        h as i64 - header + 4 * k,
        &format!("{footer}  {place}"),
        scale,
        [230, 230, 230],
    );
    img
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Issue 26: an object seen in several views is named once, in the view it is largest.
    #[test]
    fn each_object_is_named_once_where_it_is_largest() {
        let world = crate::world::World::from_spec("synth:7").unwrap();
        let mut checked = 0;
        for scene in world.scenes.iter().take(3) {
            for vp in 0..scene.viewpoints.len() {
                let pano = crate::sim::observe(scene, vp, 0.0);
                let labels = tile_labels(scene, &pano, true);
                let seen: std::collections::BTreeSet<usize> = pano
                    .views
                    .iter()
                    .flat_map(|v| v.objects.iter().map(|o| o.0))
                    .collect();
                assert_eq!(labels.len(), seen.len(), "{} {vp}", scene.id);
                checked += usize::from(
                    pano.views.iter().filter(|v| !v.objects.is_empty()).count() > seen.len(),
                );
            }
        }
        assert!(checked > 0, "some object spans several views");
    }
}
