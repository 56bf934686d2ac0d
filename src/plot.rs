//! Line charts as SVG, the one place the project draws them: [`document`] for the plots
//! beside docs/results.md (standalone files with axes and a legend), [`inline`] for the
//! browser's live curves (styled by the page's CSS classes). Hand-written rather than a
//! plotting crate so the committed plots regenerate byte for byte; every text from data is
//! escaped.

use std::fmt::Write;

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

/// A line plot of curves as a standalone SVG: one polyline per series, with axes and a legend.
pub fn document(title: &str, y_label: &str, series: &[(String, Vec<f64>)]) -> String {
    categories(title, "episode", &[], y_label, series)
}

/// [`document`] over categories: point `j` of every series sits above `ticks[j]` (none: no
/// tick labels), and the x axis is named `x_label` (gain against labels used).
pub fn categories(
    title: &str,
    x_label: &str,
    ticks: &[String],
    y_label: &str,
    series: &[(String, Vec<f64>)],
) -> String {
    let (w, h, left, right, top, bottom) = (720.0, 420.0, 60.0, 180.0, 30.0, 40.0);
    let n = series
        .iter()
        .map(|(_, v)| v.len())
        .max()
        .unwrap_or(1)
        .max(2);
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for (_, v) in series {
        for &y in v {
            lo = lo.min(y);
            hi = hi.max(y);
        }
    }
    if !lo.is_finite() || hi <= lo {
        lo = 0.0;
        hi = lo + 1.0;
    }
    let pad = (hi - lo) * 0.05;
    let (lo, hi) = (lo - pad, hi + pad);
    let x = |i: usize| left + (w - left - right) * i as f64 / (n - 1) as f64;
    let y = |v: f64| top + (h - top - bottom) * (1.0 - (v - lo) / (hi - lo));
    const COLOURS: [&str; 8] = [
        "#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f",
    ];
    // Text nodes only: quotes need no escaping there (and the committed plots have none).
    let esc = |s: &str| {
        s.replace('&', "&amp;")
            .replace('<', "&lt;")
            .replace('>', "&gt;")
    };
    let mut out = format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w}\" height=\"{h}\" viewBox=\"0 0 {w} {h}\" font-family=\"sans-serif\" font-size=\"12\">\n<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n<text x=\"{left}\" y=\"18\" font-size=\"14\">{}</text>\n",
        esc(title)
    );
    out += &format!(
        "<line x1=\"{left}\" y1=\"{}\" x2=\"{}\" y2=\"{}\" stroke=\"black\"/>\n<line x1=\"{left}\" y1=\"{top}\" x2=\"{left}\" y2=\"{}\" stroke=\"black\"/>\n",
        h - bottom,
        w - right,
        h - bottom,
        h - bottom
    );
    for k in 0..=4 {
        let v = lo + (hi - lo) * k as f64 / 4.0;
        out += &format!(
            "<text x=\"{}\" y=\"{:.1}\" text-anchor=\"end\">{v:.1}</text>\n",
            left - 6.0,
            y(v) + 4.0
        );
    }
    for (j, t) in ticks.iter().enumerate() {
        out += &format!(
            "<text x=\"{:.1}\" y=\"{}\" text-anchor=\"middle\">{}</text>\n",
            x(j),
            h - bottom + 14.0,
            esc(t)
        );
    }
    out += &format!(
        "<text x=\"{}\" y=\"{}\" text-anchor=\"middle\">{}</text>\n",
        (left + w - right) / 2.0,
        h - 10.0,
        esc(x_label)
    );
    out += &format!(
        "<text x=\"14\" y=\"{}\" transform=\"rotate(-90 14 {})\" text-anchor=\"middle\">{}</text>\n",
        (top + h - bottom) / 2.0,
        (top + h - bottom) / 2.0,
        esc(y_label)
    );
    for (i, (name, v)) in series.iter().enumerate() {
        let c = COLOURS[i % COLOURS.len()];
        let pts: Vec<String> = v
            .iter()
            .enumerate()
            .map(|(j, &p)| format!("{:.1},{:.1}", x(j), y(p)))
            .collect();
        out += &format!(
            "<polyline fill=\"none\" stroke=\"{c}\" stroke-width=\"1.5\" points=\"{}\"/>\n",
            pts.join(" ")
        );
        let ly = top + 16.0 * i as f64 + 8.0;
        out += &format!(
            "<line x1=\"{}\" y1=\"{ly}\" x2=\"{}\" y2=\"{ly}\" stroke=\"{c}\" stroke-width=\"2\"/><text x=\"{}\" y=\"{}\">{}</text>\n",
            w - right + 10.0,
            w - right + 30.0,
            w - right + 36.0,
            ly + 4.0,
            esc(name)
        );
    }
    out + "</svg>\n"
}

/// A line chart: each series `(css class, label, values)` over episodes 1..=n; `range` fixes
/// the y axis (None: fit the data). The legend is HTML under the picture, in the page's
/// body size (text inside the SVG shrinks with it), each entry in its series' colour.
pub fn inline(
    title: &str,
    series: &[(&str, &str, Vec<Option<f64>>)],
    range: Option<(f64, f64)>,
) -> String {
    // The left pad holds the longest y tick (`-0.00010`) right-aligned against the axis;
    // the bottom one the x tick.
    let (w, h, pad, bottom) = (360.0, 112.0, 58.0, 20.0);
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
    let decimals = tick_decimals(lo, hi);
    let x = |i: usize| pad + (w - pad - 6.0) * (i as f64) / ((n.max(2) - 1) as f64);
    let y = |v: f64| h - bottom + (bottom - h + 8.0) * (v - lo) / (hi - lo);
    let mut out = format!(
        r#"<figure class="chart"><svg viewBox="0 0 {w} {h}" role="img" aria-label="{t}"><title>{t}</title><line class="axis" x1="{pad}" y1="{:.1}" x2="{:.1}" y2="{:.1}"/><line class="axis" x1="{pad}" y1="8" x2="{pad}" y2="{:.1}"/><text class="tick" x="{:.1}" y="{:.1}" text-anchor="end">{}</text><text class="tick" x="{:.1}" y="14" text-anchor="end">{}</text><text class="tick" x="{:.1}" y="{:.1}" text-anchor="end">{n}</text>"#,
        h - bottom,
        w - 6.0,
        h - bottom,
        h - bottom,
        // The y ticks end left of the axis (a long one never crosses it), the x tick
        // under its end.
        pad - 3.0,
        h - bottom,
        fmt_axis(lo, decimals),
        pad - 3.0,
        fmt_axis(hi, decimals),
        w - 6.0,
        h - bottom + 13.0,
        t = escape(title),
    );
    let mut legend = String::new();
    for (class, label, vals) in series {
        let mut pts: Vec<String> = vals
            .iter()
            .enumerate()
            .filter_map(|(i, v)| v.map(|v| format!("{:.1},{:.1}", x(i), y(v))))
            .collect();
        // One point is no line: drawn twice, the round cap shows it as a dot (never blank
        // after one answer).
        if let [p] = pts.as_slice() {
            pts.push(p.clone());
        }
        let _ = write!(
            out,
            r#"<polyline class="{class}" points="{}"/>"#,
            pts.join(" "),
        );
        let _ = write!(
            legend,
            r#"<span class="key {class}">{}</span>"#,
            escape(label)
        );
    }
    let _ = write!(
        out,
        r#"</svg><figcaption class="legend">{legend}</figcaption></figure>"#
    );
    out
}

/// Decimals that tell `lo` from `hi` apart on an axis (two significant digits of the
/// span, at most six): a weight change of 0.004 reads `0.004`, not `0.0` at both ends.
pub fn tick_decimals(lo: f64, hi: f64) -> usize {
    let span = (hi - lo).abs();
    if !span.is_finite() || span == 0.0 {
        return 1;
    }
    (1.0 - span.log10().floor()).clamp(0.0, 6.0) as usize
}

/// An axis value with `decimals` decimals, without a sign on zero.
pub fn fmt_axis(v: f64, decimals: usize) -> String {
    let s = format!("{v:.decimals$}");
    match s.strip_prefix('-') {
        Some(rest) if rest.chars().all(|c| c == '0' || c == '.') => rest.to_string(),
        _ => s,
    }
}

/// The labels of an axis from `lo` to `hi` drawn evenly spaced (as ratatui spaces them):
/// each one the value at its place, the middle one with a decimal more when the midpoint
/// needs it (0.01 to 0.02 reads 0.01, 0.015, 0.02, never a rounded 0.02 at mid-height).
pub fn even_labels(lo: f64, hi: f64, decimals: usize) -> [String; 3] {
    let mid = (lo + hi) / 2.0;
    let scale = 10f64.powi(decimals as i32);
    let exact = ((mid * scale).round() - mid * scale).abs() < 1e-6;
    let mid_decimals = if exact { decimals } else { decimals + 1 };
    [
        fmt_axis(lo, decimals),
        fmt_axis(mid, mid_decimals),
        fmt_axis(hi, decimals),
    ]
}

/// A map's scale bar for about `metres` across: the nearest lower round length (1, 2 or 5
/// times a power of ten), in metres. Both front ends' maps draw it.
pub fn scale_length(metres: f64) -> f64 {
    let m = metres.max(0.1);
    let p = 10f64.powf(m.log10().floor());
    [5.0, 2.0, 1.0]
        .into_iter()
        .map(|k| k * p)
        .find(|&l| l <= m)
        .unwrap_or(p)
}

/// Whether boxes `[x0, y0, x1, y1]` `a` and `b` overlap: labels are placed where they do not.
pub fn overlaps(a: [f64; 4], b: [f64; 4]) -> bool {
    a[0] < b[2] && b[0] < a[2] && a[1] < b[3] && b[1] < a[3]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_point_is_drawn_as_a_dot() {
        let svg = inline("t", &[("s-fb", "fb", vec![Some(50.0)])], Some((0.0, 100.0)));
        let pts = svg
            .split("points=\"")
            .nth(1)
            .unwrap()
            .split('"')
            .next()
            .unwrap();
        let p: Vec<&str> = pts.split(' ').collect();
        assert_eq!(p.len(), 2, "{svg}");
        assert_eq!(p[0], p[1]);
    }

    #[test]
    fn even_labels_read_the_value_at_their_place() {
        // The issue's case: 0.035 at the top and −0.022 at the bottom put +0.0065 at mid-height.
        assert_eq!(even_labels(-0.022, 0.035, 3), ["-0.022", "0.0065", "0.035"]);
        assert_eq!(even_labels(0.0, 100.0, 0), ["0", "50", "100"]);
        assert_eq!(even_labels(-0.01, 0.01, 2), ["-0.01", "0.00", "0.01"]);
    }

    #[test]
    fn axis_labels_have_the_digits_the_span_needs() {
        assert_eq!(tick_decimals(0.0, 100.0), 0);
        assert_eq!(tick_decimals(-0.02, 0.0), 3);
        assert_eq!(fmt_axis(-0.0004, 3), "0.000");
        assert_eq!(fmt_axis(-0.0214, 3), "-0.021");
        assert_eq!(tick_decimals(3161.1, 3161.7), 2);
        assert_eq!(tick_decimals(1.0, 1.0), 1);
    }

    #[test]
    fn escapes_markup() {
        assert_eq!(
            escape("<b a=\"1\">&'"),
            "&lt;b a=&quot;1&quot;&gt;&amp;&#39;"
        );
    }

    #[test]
    fn chart_has_one_polyline_per_series() {
        let s = inline(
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

    #[test]
    fn svg_has_one_polyline_per_series_and_escapes_names() {
        let s = document(
            "t",
            "SR",
            &[
                ("a<b".into(), vec![1.0, 2.0]),
                ("c".into(), vec![3.0, 1.0, 2.0]),
            ],
        );
        assert_eq!(s.matches("<polyline").count(), 2);
        assert!(s.contains("a&lt;b"));
        assert!(s.starts_with("<svg"));
    }
}
