//! Inline SVG for the pages: the top-down map of an episode (the same geometry as the
//! terminal map, [`crate::render::topdown`]). Every text that comes from data is escaped;
//! the session's charts are [`crate::plot`]'s.

use std::fmt::Write;

use crate::plot::escape;
use crate::render::describe::level_name;
use crate::render::topdown::TopDown;
use crate::world::{Scene, Vp};

const WIDTH: f64 = 460.0;

/// The graph policy's options at one path step: the frontier viewpoints and the
/// probabilities (STOP's last).
pub type Frontier<'a> = (usize, &'a [Vp], &'a [f32]);

/// What an episode's maps draw besides the house.
#[derive(Debug, Clone, Copy)]
pub struct Layers<'a> {
    pub path: &'a [Vp],
    pub expert: &'a [Vp],
    pub goal: Vp,
    pub reveal: bool,
    pub places: &'a [Vp],
    pub remembered: &'a [[Vp; 2]],
}

/// One map per floor the agent's path (or, revealed, the expert's) touches, each a figure
/// named by its level ([`level_name`], the numbering the instructions use): graph, rooms,
/// the path with a marker per step (`data-step`, for the scrubber), start and end; the
/// expert path and goal only when `reveal`. For the graph policy, each decision's frontier
/// with its probabilities, shown with the step it was decided at, each labelled by its
/// number in `places` ([`crate::session::PendingView::places`]). A scale bar at the bottom
/// left.
///
/// No two names or markers overlap: every text is placed greedily ([`Taken`]) at the first
/// of a few spots around what it names that is clear of everything placed before it, in
/// order of importance (start, end and goal; room names; then, per decision, the frontier's
/// circles, sized to stay apart, their scores and STOP). A name with no clear spot is left
/// to its marker's tooltip, never cut.
///
/// With memory or the map, the walked edges known before this episode (`remembered`) are
/// drawn as a broad pale band under the path, and a legend tells the two apart.
pub fn episode_maps(scene: &Scene, layers: &Layers<'_>, frontiers: &[Frontier<'_>]) -> String {
    let Layers {
        path,
        expert,
        goal,
        reveal,
        places,
        remembered,
    } = *layers;
    let map = TopDown::new(scene);
    let mut floors: Vec<u8> = path.iter().map(|&v| scene.viewpoints[v].floor).collect();
    if reveal {
        floors.extend(expert.iter().map(|&v| scene.viewpoints[v].floor));
    }
    floors.sort_unstable();
    floors.dedup();
    let mut out = String::new();
    for f in floors {
        let Some(fm) = map.floors.get(f as usize) else {
            continue;
        };
        let [x0, y0, x1, y1] = fm.bounds;
        let k = WIDTH / (x1 - x0).max(1.0);
        let height = ((y1 - y0) * k).clamp(120.0, 520.0);
        let k = k.min(height / (y1 - y0).max(1.0));
        let px = |p: [f64; 2]| ((p[0] - x0) * k, (y1 - p[1]) * k);
        let level = level_name(f);
        let on_floor = |v: Vp| scene.viewpoints[v].floor == f;
        let mut ends = Vec::new();
        if path.first().is_some_and(|&v| on_floor(v)) {
            ends.push("the walk starts here");
        }
        if path.last().is_some_and(|&v| on_floor(v)) {
            ends.push("it ends here");
        }
        if reveal && on_floor(goal) {
            ends.push("the goal is here");
        }
        let caption = match ends.is_empty() {
            true => level.clone(),
            false => format!("{level} · {}", ends.join(", ")),
        };
        let _ = write!(
            out,
            r#"<figure class="floor" data-level="{}"><figcaption class="level-name">{caption}</figcaption><svg class="map" viewBox="0 0 {WIDTH:.0} {height:.0}" role="img" aria-label="map of {level}"><title>{level}</title>"#,
            u16::from(f) + 1,
        );
        let pos = |v: Vp| {
            let p = scene.viewpoints[v].position;
            px([p[0], p[1]])
        };
        // What every label must stay clear of: the legend, the scale bar, the steps.
        let mut taken = Taken::within(WIDTH, height);
        let len = crate::plot::scale_length(WIDTH / 5.0 / k);
        taken.push([
            0.0,
            height - 20.0,
            16.0 + len * k + text_width(&format!("{len} m"), 10.0),
            height,
        ]);
        let remembered_here = remembered.iter().any(|&[a, b]| on_floor(a) && on_floor(b));
        if remembered_here {
            taken.push([0.0, 0.0, 208.0, 40.0]);
        }
        for &v in path.iter().filter(|&&v| on_floor(v)) {
            let (x, y) = pos(v);
            taken.push([x - 4.5, y - 4.5, x + 4.5, y + 4.5]);
        }
        // Each decision's circles, sized now so the names around them can avoid them all.
        let circles: Vec<Vec<(usize, f64, f64, f64)>> = frontiers
            .iter()
            .map(|&(_, nodes, probs)| frontier_circles(nodes, probs, &|v| on_floor(v), &pos))
            .collect();
        for c in circles.iter().flatten() {
            taken.push(circle_box(c.1, c.2, c.3));
        }
        let mut marks = String::new();
        let mut mark = |taken: &mut Taken, label: &str, (x, y): (f64, f64), title: &str| match taken
            .place_text(label, MARK_PX, BOLD, x, y, 6.0)
        {
            Some((tx, ty)) => {
                let _ = write!(
                    marks,
                    r#"<text class="mark" x="{tx:.1}" y="{ty:.1}"><title>{title}</title>{label}</text>"#
                );
            }
            None => {
                let _ = write!(
                    marks,
                    r#"<circle class="mark-dot" cx="{x:.1}" cy="{y:.1}" r="1"><title>{label}: {title}</title></circle>"#
                );
            }
        };
        if reveal && on_floor(goal) {
            mark(&mut taken, "G", pos(goal), "the goal");
        }
        if let Some(&v) = path.first().filter(|&&v| on_floor(v)) {
            mark(&mut taken, "S", pos(v), "start");
        }
        if let Some(&v) = path.last().filter(|&&v| on_floor(v)) {
            mark(&mut taken, "E", pos(v), "end: where the agent stopped");
        }
        for room in &fm.rooms {
            let (ax, ay) = px([room.rect[0], room.rect[3]]);
            let (bx, by) = px([room.rect[2], room.rect[1]]);
            let label = escape(&room.label);
            let _ = write!(
                out,
                r#"<rect class="room" x="{ax:.1}" y="{ay:.1}" width="{:.1}" height="{:.1}"><title>{label}</title></rect>"#,
                bx - ax,
                by - ay,
            );
            // Inside the room: its top left, else another corner.
            let w = text_width(&room.label, ROOM_PX);
            let spots = [
                (ax + 3.0, ay + 11.0),
                (bx - 3.0 - w, ay + 11.0),
                (ax + 3.0, by - 3.0),
                (bx - 3.0 - w, by - 3.0),
            ];
            if let Some((tx, ty)) = taken.place_at(&room.label, ROOM_PX, 1.0, &spots) {
                let _ = write!(
                    marks,
                    r#"<text class="room-label" x="{tx:.1}" y="{ty:.1}">{label}</text>"#
                );
            }
        }
        for [a, b] in &fm.edges {
            let (ax, ay) = px(*a);
            let (bx, by) = px(*b);
            let _ = write!(
                out,
                r#"<line class="edge" x1="{ax:.1}" y1="{ay:.1}" x2="{bx:.1}" y2="{by:.1}"/>"#
            );
        }
        let polyline = |class: &str, vs: &[Vp]| {
            let pts: Vec<String> = vs
                .iter()
                .filter(|&&v| on_floor(v))
                .map(|&v| {
                    let (x, y) = pos(v);
                    format!("{x:.1},{y:.1}")
                })
                .collect();
            format!(r#"<polyline class="{class}" points="{}"/>"#, pts.join(" "))
        };
        if reveal {
            out.push_str(&polyline("expert", expert));
            if on_floor(goal) {
                let (x, y) = pos(goal);
                let _ = write!(
                    out,
                    r#"<circle class="goal" cx="{x:.1}" cy="{y:.1}" r="7"/>"#
                );
            }
        }
        for &[a, b] in remembered {
            if on_floor(a) && on_floor(b) {
                let ((ax, ay), (bx, by)) = (pos(a), pos(b));
                let _ = write!(
                    out,
                    r#"<line class="remembered" x1="{ax:.1}" y1="{ay:.1}" x2="{bx:.1}" y2="{by:.1}"/>"#
                );
            }
        }
        out.push_str(&polyline("path", path));
        for (t, &v) in path.iter().enumerate() {
            if on_floor(v) {
                let (x, y) = pos(v);
                let _ = write!(
                    out,
                    r#"<circle class="step" data-step="{t}" cx="{x:.1}" cy="{y:.1}" r="4"/>"#
                );
            }
        }
        out.push_str(&marks);
        for (&(t, nodes, probs), circles) in frontiers.iter().zip(&circles) {
            let _ = write!(out, r#"<g class="frontier" data-step="{t}">"#);
            // Only one decision shows at a time: its names avoid the map's and each other.
            let mut here = taken.clone();
            let q = |i: usize| probs.get(i).copied().unwrap_or(0.0);
            for &(i, x, y, r) in circles {
                let name = places
                    .iter()
                    .position(|&p| p == nodes[i])
                    .map_or("?".to_string(), |k| (k + 1).to_string());
                let text = format!("{name}: {:.0} %", q(i) * 100.0);
                let _ = write!(
                    out,
                    r#"<circle class="frontier-node" cx="{x:.1}" cy="{y:.1}" r="{r:.1}"><title>place {text}</title></circle>"#,
                );
                if q(i) < 0.1 {
                    continue;
                }
                if let Some((tx, ty)) = here.place_text(&text, SCORE_PX, 1.0, x, y, r + 2.0) {
                    let _ = write!(
                        out,
                        r#"<text class="frontier-score" x="{tx:.1}" y="{ty:.1}">{text}</text>"#
                    );
                }
            }
            if let Some(q) = probs.last() {
                let at = path[t.min(path.len() - 1)];
                if on_floor(at) {
                    let text = format!("STOP {:.0} %", q * 100.0);
                    let (x, y) = pos(at);
                    if let Some((tx, ty)) = here.place_text(&text, SCORE_PX, 1.0, x, y, 6.0) {
                        let _ = write!(
                            out,
                            r#"<text class="frontier-score stop" x="{tx:.1}" y="{ty:.1}">{text}</text>"#
                        );
                    }
                }
            }
            out.push_str("</g>");
        }
        if remembered_here {
            let _ = write!(
                out,
                r#"<g class="legend"><rect x="2" y="2" width="204" height="36" rx="3"/><line class="remembered" x1="8" y1="12" x2="26" y2="12"/><text x="32" y="16">remembered from earlier walks</text><line class="path" x1="8" y1="28" x2="26" y2="28"/><text x="32" y="32">this walk</text></g>"#
            );
        }
        // The scale bar: a round length near a fifth of the width.
        let _ = write!(
            out,
            r#"<g class="scale"><line class="scale" x1="8" y1="{:.1}" x2="{:.1}" y2="{:.1}"/><text class="scale" x="{:.1}" y="{:.1}">{len} m</text></g>"#,
            height - 8.0,
            8.0 + len * k,
            height - 8.0,
            12.0 + len * k,
            height - 4.0
        );
        out.push_str("</svg></figure>");
    }
    out
}

/// Font sizes (px, as app.css sets them) of the map's texts, for their boxes.
const MARK_PX: f64 = 12.0;
const ROOM_PX: f64 = 10.0;
const SCORE_PX: f64 = 10.0;
/// Bold glyphs are wider.
const BOLD: f64 = 1.12;

/// A text's width at `px`, generously: the page's sans-serif runs below 0.62 em a glyph
/// on average, a wide one (`%`, `M`) to 0.9 em, so each counts as 0.64 em and wide ones more.
fn text_width(text: &str, px: f64) -> f64 {
    let em: f64 = text
        .chars()
        .map(|c| match c {
            'm' | 'w' | 'M' | 'W' | '%' => 0.95,
            'A'..='Z' => 0.74,
            ' ' | 'i' | 'l' | 'j' | '.' | ':' | ',' => 0.36,
            _ => 0.64,
        })
        .sum();
    em * px + 1.0
}

fn circle_box(x: f64, y: f64, r: f64) -> [f64; 4] {
    [x - r, y - r, x + r, y + r]
}

/// One decision's circles on this floor, likeliest first: `(option, x, y, radius)`. The
/// radius grows with the probability but stays under half the gap to the nearest other
/// circle (measured along an axis, as boxes are), so no two touch.
fn frontier_circles(
    nodes: &[Vp],
    probs: &[f32],
    on_floor: &dyn Fn(Vp) -> bool,
    pos: &dyn Fn(Vp) -> (f64, f64),
) -> Vec<(usize, f64, f64, f64)> {
    let q = |i: usize| f64::from(probs.get(i).copied().unwrap_or(0.0));
    let mut order: Vec<usize> = (0..nodes.len()).filter(|&i| on_floor(nodes[i])).collect();
    order.sort_by(|&a, &b| q(b).total_cmp(&q(a)));
    let at: Vec<(f64, f64)> = order.iter().map(|&i| pos(nodes[i])).collect();
    order
        .iter()
        .enumerate()
        .map(|(j, &i)| {
            let (x, y) = at[j];
            let gap = at
                .iter()
                .enumerate()
                .filter(|&(m, _)| m != j)
                .map(|(_, &(ox, oy))| (ox - x).abs().max((oy - y).abs()))
                .fold(f64::INFINITY, f64::min);
            let r = (3.0 + 6.0 * q(i).sqrt()).min(gap / 2.0 - 0.5).max(1.0);
            (i, x, y, r)
        })
        .collect()
}

/// The boxes already drawn on one map, for the next text to stay clear of.
#[derive(Debug, Clone)]
struct Taken {
    boxes: Vec<[f64; 4]>,
    /// The picture's size: a text stays inside it.
    size: (f64, f64),
}

impl Taken {
    fn within(width: f64, height: f64) -> Taken {
        Taken {
            boxes: Vec::new(),
            size: (width, height),
        }
    }

    fn push(&mut self, b: [f64; 4]) {
        self.boxes.push(b);
    }

    /// The first of `spots` (a text's left end on its baseline) where `text` at `px`
    /// overlaps nothing taken; taken now.
    fn place_at(
        &mut self,
        text: &str,
        px: f64,
        wide: f64,
        spots: &[(f64, f64)],
    ) -> Option<(f64, f64)> {
        let w = text_width(text, px) * wide;
        // The glyphs' box as browsers measure it: ascent to descent of the font.
        let boxed = |(x, y): (f64, f64)| [x - 1.0, y - 0.96 * px, x + w + 1.0, y + 0.28 * px];
        let (width, height) = self.size;
        let spot = spots.iter().copied().find(|&s| {
            let b = boxed(s);
            b[0] >= 0.0
                && b[1] >= 0.0
                && b[2] <= width
                && b[3] <= height
                && !self.boxes.iter().any(|r| crate::plot::overlaps(b, *r))
        })?;
        self.boxes.push(boxed(spot));
        Some(spot)
    }

    /// [`Taken::place_at`] around a point: right, left, above, below, then the corners,
    /// `gap` away, and once more twice as far.
    fn place_text(
        &mut self,
        text: &str,
        px: f64,
        wide: f64,
        x: f64,
        y: f64,
        gap: f64,
    ) -> Option<(f64, f64)> {
        let w = text_width(text, px) * wide;
        let mid = 0.34 * px;
        let mut spots = Vec::new();
        for g in [gap, 2.0 * gap + 4.0] {
            spots.extend([
                (x + g, y + mid),
                (x - g - w, y + mid),
                (x - w / 2.0, y - g),
                (x - w / 2.0, y + g + px),
                (x + g, y - g),
                (x + g, y + g + px),
                (x - g - w, y - g),
                (x - g - w, y + g + px),
            ]);
        }
        self.place_at(text, px, wide, &spots)
    }
}
