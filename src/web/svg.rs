//! Inline SVG for the pages: the top-down map of an episode (the same geometry as the
//! terminal map, [`crate::render::topdown`]). Every text that comes from data is escaped;
//! the session's charts are [`crate::plot`]'s.

use std::fmt::Write;

use crate::plot::escape;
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

/// One SVG per floor the agent's path (or, revealed, the expert's) touches: graph, rooms,
/// the path with a marker per step (`data-step`, for the scrubber), start and end; the
/// expert path and goal only when `reveal`. For the graph policy, each decision's frontier
/// with its probabilities, shown with the step it was decided at, each labelled by its
/// number in `places` ([`crate::session::PendingView::places`]) and never over another label.
/// A scale bar at the bottom left.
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
        let _ = write!(
            out,
            r#"<svg class="map" viewBox="0 0 {WIDTH:.0} {height:.0}" role="img" aria-label="floor {}"><title>floor {}</title>"#,
            f + 1,
            f + 1
        );
        for room in &fm.rooms {
            let (ax, ay) = px([room.rect[0], room.rect[3]]);
            let (bx, by) = px([room.rect[2], room.rect[1]]);
            let _ = write!(
                out,
                r#"<rect class="room" x="{ax:.1}" y="{ay:.1}" width="{:.1}" height="{:.1}"/><text class="room-label" x="{:.1}" y="{:.1}">{}</text>"#,
                bx - ax,
                by - ay,
                ax + 3.0,
                ay + 11.0,
                escape(&room.label)
            );
        }
        for [a, b] in &fm.edges {
            let (ax, ay) = px(*a);
            let (bx, by) = px(*b);
            let _ = write!(
                out,
                r#"<line class="edge" x1="{ax:.1}" y1="{ay:.1}" x2="{bx:.1}" y2="{by:.1}"/>"#
            );
        }
        let on_floor = |v: Vp| scene.viewpoints[v].floor == f;
        let pos = |v: Vp| {
            let p = scene.viewpoints[v].position;
            px([p[0], p[1]])
        };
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
                    r#"<circle class="goal" cx="{x:.1}" cy="{y:.1}" r="7"/><text class="mark" x="{:.1}" y="{:.1}">G</text>"#,
                    x + 8.0,
                    y - 6.0
                );
            }
        }
        let mut remembered_here = false;
        for &[a, b] in remembered {
            if on_floor(a) && on_floor(b) {
                remembered_here = true;
                let ((ax, ay), (bx, by)) = (pos(a), pos(b));
                let _ = write!(
                    out,
                    r#"<line class="remembered" x1="{ax:.1}" y1="{ay:.1}" x2="{bx:.1}" y2="{by:.1}"/>"#
                );
            }
        }
        out.push_str(&polyline("path", path));
        for &(t, nodes, probs) in frontiers {
            let _ = write!(out, r#"<g class="frontier" data-step="{t}">"#);
            // Likeliest first; a label that would overlap one written stays a bare circle.
            let mut order: Vec<usize> = (0..nodes.len()).collect();
            let q = |i: usize| probs.get(i).copied().unwrap_or(0.0);
            order.sort_by(|&a, &b| q(b).total_cmp(&q(a)));
            let mut written: Vec<[f64; 4]> = Vec::new();
            for i in order {
                let v = nodes[i];
                if !on_floor(v) {
                    continue;
                }
                let (x, y) = pos(v);
                let name = places
                    .iter()
                    .position(|&p| p == v)
                    .map_or("?".to_string(), |k| (k + 1).to_string());
                let text = format!("{name}: {:.0} %", q(i) * 100.0);
                let _ = write!(
                    out,
                    r#"<circle class="frontier-node" cx="{x:.1}" cy="{y:.1}" r="{:.1}"><title>place {}</title></circle>"#,
                    3.0 + 6.0 * q(i).sqrt(),
                    text
                );
                let rect = [
                    x + 5.0,
                    y - 15.0,
                    x + 5.0 + 6.5 * text.len() as f64,
                    y - 3.0,
                ];
                let clear = !written.iter().any(|r| crate::plot::overlaps(rect, *r));
                if clear && q(i) >= 0.1 {
                    written.push(rect);
                    let _ = write!(
                        out,
                        r#"<text class="frontier-score" x="{:.1}" y="{:.1}">{text}</text>"#,
                        x + 5.0,
                        y - 5.0
                    );
                }
            }
            if let Some(q) = probs.last() {
                let (x, y) = pos(path[t.min(path.len() - 1)]);
                let _ = write!(
                    out,
                    r#"<text class="frontier-score stop" x="{:.1}" y="{:.1}">STOP {:.0}</text>"#,
                    x + 5.0,
                    y + 14.0,
                    q * 100.0
                );
            }
            out.push_str("</g>");
        }
        for (t, &v) in path.iter().enumerate() {
            if on_floor(v) {
                let (x, y) = pos(v);
                let _ = write!(
                    out,
                    r#"<circle class="step" data-step="{t}" cx="{x:.1}" cy="{y:.1}" r="4"/>"#
                );
            }
        }
        for (label, v) in [("S", path.first()), ("E", path.last())] {
            if let Some(&v) = v
                && on_floor(v)
            {
                let (x, y) = pos(v);
                let _ = write!(
                    out,
                    r#"<text class="mark" x="{:.1}" y="{:.1}">{label}</text>"#,
                    x + 6.0,
                    y + 12.0
                );
            }
        }
        if remembered_here {
            let _ = write!(
                out,
                r#"<g class="legend"><rect x="2" y="2" width="204" height="36" rx="3"/><line class="remembered" x1="8" y1="12" x2="26" y2="12"/><text x="32" y="16">remembered from earlier walks</text><line class="path" x1="8" y1="28" x2="26" y2="28"/><text x="32" y="32">this walk</text></g>"#
            );
        }
        // The scale bar: a round length near a fifth of the width.
        let len = crate::plot::scale_length(WIDTH / 5.0 / k);
        let _ = write!(
            out,
            r#"<g class="scale"><line class="scale" x1="8" y1="{:.1}" x2="{:.1}" y2="{:.1}"/><text class="scale" x="{:.1}" y="{:.1}">{len} m</text></g>"#,
            height - 8.0,
            8.0 + len * k,
            height - 8.0,
            12.0 + len * k,
            height - 4.0
        );
        out.push_str("</svg>");
    }
    out
}
