//! Inline SVG for the pages: the top-down map of an episode (the same geometry as the
//! terminal map, [`crate::render::topdown`]) and line charts of the session's curves. Every
//! text that comes from data is escaped.

use std::fmt::Write;

use crate::render::topdown::TopDown;
use crate::world::{Scene, Vp};

pub fn escape(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&#39;"),
            c => out.push(c),
        }
    }
    out
}

const WIDTH: f64 = 460.0;

/// One SVG per floor the agent's path (or, revealed, the expert's) touches: graph, rooms,
/// the path with a marker per step (`data-step`, for the scrubber), start and end; the
/// expert path and goal only when `reveal`.
pub fn episode_maps(scene: &Scene, path: &[Vp], expert: &[Vp], goal: Vp, reveal: bool) -> String {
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
        out.push_str("</svg>");
    }
    out
}

/// A line chart: each series `(css class, label, values)` over episodes 1..=n; `range` fixes
/// the y axis (None: fit the data).
pub fn chart(
    title: &str,
    series: &[(&str, &str, Vec<Option<f64>>)],
    range: Option<(f64, f64)>,
) -> String {
    let (w, h, pad) = (300.0, 140.0, 28.0);
    let n = series.iter().map(|s| s.2.len()).max().unwrap_or(0);
    let values = series.iter().flat_map(|s| s.2.iter().flatten().copied());
    let (lo, hi) = range.unwrap_or_else(|| {
        let (lo, hi) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(v), b.max(v))
        });
        if lo.is_finite() {
            (lo, if hi > lo { hi } else { lo + 1.0 })
        } else {
            (0.0, 1.0)
        }
    });
    let x = |i: usize| pad + (w - pad - 6.0) * (i as f64) / ((n.max(2) - 1) as f64);
    let y = |v: f64| h - pad + (pad - h + 8.0) * (v - lo) / (hi - lo);
    let mut out = format!(
        r#"<svg class="chart" viewBox="0 0 {w} {h}" role="img" aria-label="{t}"><title>{t}</title><line class="axis" x1="{pad}" y1="{:.1}" x2="{:.1}" y2="{:.1}"/><line class="axis" x1="{pad}" y1="8" x2="{pad}" y2="{:.1}"/><text class="tick" x="2" y="{:.1}">{}</text><text class="tick" x="2" y="14">{}</text><text class="tick" x="{:.1}" y="{:.1}">{n}</text>"#,
        h - pad,
        w - 6.0,
        h - pad,
        h - pad,
        h - pad,
        fmt_tick(lo),
        fmt_tick(hi),
        w - 24.0,
        h - 10.0,
        t = escape(title),
    );
    for (k, (class, label, vals)) in series.iter().enumerate() {
        let pts: Vec<String> = vals
            .iter()
            .enumerate()
            .filter_map(|(i, v)| v.map(|v| format!("{:.1},{:.1}", x(i), y(v))))
            .collect();
        let _ = write!(
            out,
            r#"<polyline class="{class}" points="{}"/><text class="legend {class}" x="{:.1}" y="{:.1}">{}</text>"#,
            pts.join(" "),
            pad + 6.0 + 95.0 * k as f64,
            h - 2.0,
            escape(label)
        );
    }
    out.push_str("</svg>");
    out
}

fn fmt_tick(v: f64) -> String {
    if v.abs() >= 100.0 {
        format!("{v:.0}")
    } else {
        format!("{v:.1}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn escapes_markup() {
        assert_eq!(
            escape("<b a=\"1\">&'"),
            "&lt;b a=&quot;1&quot;&gt;&amp;&#39;"
        );
    }

    #[test]
    fn chart_has_one_polyline_per_series() {
        let s = chart(
            "sr <x>",
            &[
                ("a", "fb", vec![Some(0.0), None, Some(50.0)]),
                ("b", "gt", vec![Some(100.0)]),
            ],
            Some((0.0, 100.0)),
        );
        assert_eq!(s.matches("<polyline").count(), 2);
        assert!(s.contains("sr &lt;x&gt;") && !s.contains("<x>"));
    }
}
