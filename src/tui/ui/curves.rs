//! The charts: cumulative success rates, the weights' change, and the figures beside them.

use ratatui::Frame;
use ratatui::layout::{Constraint, Layout, Rect};
use ratatui::style::{Color, Style};
use ratatui::symbols::Marker;
use ratatui::text::Line;
use ratatui::widgets::{
    Axis, Block, Borders, Chart, Dataset, GraphType, LegendPosition, Paragraph,
};

use super::pct;
use crate::session::View;
use crate::tui::app::App;

/// One point draws no line: a series with one answer shows as a dot, never blank.
fn graph_type(d: &[(f64, f64)]) -> GraphType {
    match d.len() {
        1 => GraphType::Scatter,
        _ => GraphType::Line,
    }
}

/// A curve of the SR chart, named with its latest value.
fn curve<'d>(what: &str, colour: Color, d: &'d [(f64, f64)]) -> Dataset<'d> {
    let name = match d.last() {
        Some((_, y)) => format!("{what} {y:.1}"),
        None => what.to_string(),
    };
    Dataset::default()
        .name(name)
        .marker(Marker::Braille)
        .graph_type(graph_type(d))
        .style(Style::new().fg(colour))
        .data(d)
}

/// Okabe–Ito colours, readable with the common colour-vision deficiencies (the 256-colour
/// palette's nearest where the terminal has no 24-bit colour).
#[derive(Clone, Copy)]
enum Series {
    Labels,
    Truth,
    Base,
    Predictor,
    Weights,
    Gold,
}

fn colour(s: Series, truecolor: bool) -> Color {
    let (rgb, indexed) = match s {
        Series::Labels => ([0xe6, 0x9f, 0x00], 214),
        Series::Truth => ([0x56, 0xb4, 0xe9], 74),
        Series::Base => ([0x99, 0x99, 0x99], 246),
        Series::Predictor => ([0xd5, 0x5e, 0x00], 166),
        Series::Weights => ([0xcc, 0x79, 0xa7], 175),
        Series::Gold => ([0xcc, 0x9a, 0x06], 178),
    };
    match truecolor {
        true => Color::Rgb(rgb[0], rgb[1], rgb[2]),
        false => Color::Indexed(indexed),
    }
}

/// The compact screen's figures in one line, where the charts do not fit.
pub(super) fn draw_figures(frame: &mut Frame, view: &View, area: Rect) {
    let mut parts = vec![
        format!("labels {}", view.labelled),
        format!("SR by your labels {}", pct(view.feedback_sr)),
    ];
    parts.push(match view.truth_hidden {
        true => "SR by ground truth at the end".to_string(),
        false => format!(
            "SR (gt) {} (base {})",
            pct(view.ground_truth_sr),
            pct(view.base_sr)
        ),
    });
    // What the learner did with the last answer matters more than the truth's figures.
    if let Some(a) = &view.last_answer {
        parts.insert(2, format!("learner: {}", a.effect_compact()));
    }
    let change = view.curves.weight_change();
    parts.push(format!("weights {}", change.latest()));
    frame.render_widget(
        Paragraph::new(Line::styled(
            super::fit_parts(&parts, area.width as usize),
            Style::new().fg(Color::Gray),
        )),
        area,
    );
}

pub(super) fn draw_curves(frame: &mut Frame, app: &App, view: &View, area: Rect) {
    let tc = app.truecolor;
    let [sr, l1, stats] = Layout::horizontal([
        Constraint::Percentage(45),
        Constraint::Percentage(30),
        Constraint::Percentage(25),
    ])
    .areas(area);
    let c = &view.curves;
    let n = c.curves.weight_l1.len();
    // (answer number, value), skipping answers without one.
    let points = |v: &mut dyn Iterator<Item = Option<f64>>| -> Vec<(f64, f64)> {
        v.enumerate()
            .filter_map(|(i, y)| y.map(|y| ((i + 1) as f64, y)))
            .collect()
    };
    let fb = points(&mut c.curves.cumulative_feedback_sr.iter().copied());
    let truth = points(&mut c.curves.cumulative_sr.iter().map(|&y| Some(y)));
    let base = points(&mut c.curves.cumulative_base_sr.iter().map(|&y| Some(y)));
    let by_predictor = points(&mut c.cumulative_predictor_sr.iter().copied());
    let x_max = (n.max(2)) as f64;
    let x_axis = Axis::default()
        .bounds([1.0, x_max])
        .labels(["1".to_string(), format!("{}", n.max(2))]);
    // Labels, truth and base share braille cells where they agree; the legend tells them
    // apart, and each name carries its latest value (the curve's reading in words).
    let line = |what: &str, which: Series, d| curve(what, colour(which, tc), d);
    let mut series = vec![line("SR by feedback", Series::Labels, &fb)];
    if !view.truth_hidden {
        series.push(line("SR by ground truth", Series::Truth, &truth));
        series.push(line("base SR (gt)", Series::Base, &base));
    }
    if !by_predictor.is_empty() {
        series.push(line("SR by predictor", Series::Predictor, &by_predictor));
    }
    // The plasticity signal, with gold episodes: gold SR over the alarm's window.
    let gold = points(&mut c.gold_sr.iter().copied());
    if !gold.is_empty() {
        series.push(line("gold SR (window)", Series::Gold, &gold));
    }
    let chart = Chart::new(series)
        .legend_position(Some(LegendPosition::TopLeft))
        .hidden_legend_constraints((Constraint::Percentage(100), Constraint::Percentage(100)))
        .block(
            Block::default()
                .borders(Borders::ALL)
                .title(" cumulative success rate (%) "),
        )
        .x_axis(x_axis.clone())
        .y_axis(
            Axis::default()
                .bounds([0.0, 100.0])
                .labels(["0", "50", "100"]),
        );
    frame.render_widget(chart, sr);
    let change = c.weight_change();
    let delta: Vec<(f64, f64)> = change
        .values
        .iter()
        .enumerate()
        .map(|(i, &y)| ((i + 1) as f64, y))
        .collect();
    let (lo, hi) = change.axis;
    let l1_chart = Chart::new(vec![
        Dataset::default()
            .marker(Marker::Braille)
            .graph_type(graph_type(&delta))
            .style(Style::new().fg(colour(Series::Weights, tc)))
            .data(&delta),
    ])
    .block(Block::default().borders(Borders::ALL).title(format!(
        " weight L1 − {}: {} ",
        if change.from_start { "start" } else { "first" },
        change.latest()
    )))
    .x_axis(x_axis)
    .y_axis(
        Axis::default()
            .bounds([lo, hi])
            // The middle label is the midpoint's value, not 0, which can lie anywhere (or
            // outside) between the bounds.
            .labels(crate::plot::even_labels(lo, hi, change.decimals)),
    );
    frame.render_widget(l1_chart, l1);
    let text = vec![
        Line::from(match view.predicted {
            0 => format!("labels    {}", view.labelled),
            n => format!("labels    {} (+{n} by predictor)", view.labelled),
        }),
        Line::from(format!("SR (fb)   {}", pct(view.feedback_sr))),
        Line::from(match view.truth_hidden {
            true => "SR (gt)   at the end".to_string(),
            false => format!("SR (gt)   {}", pct(view.ground_truth_sr)),
        }),
        Line::from(match view.truth_hidden {
            true => "base SR   at the end".to_string(),
            false => format!("base SR   {}", pct(view.base_sr)),
        }),
        Line::from(format!(
            "update    {}",
            view.last_update_us
                .map_or("-".into(), |u| format!("{u:.0} µs"))
        )),
        // What the learner did with the last answer (the chart has the change since the start).
        Line::from(match &view.last_answer {
            Some(a) => format!("learner   {}", a.effect_short()),
            None => "learner   -".to_string(),
        }),
    ];
    frame.render_widget(
        Paragraph::new(text).block(Block::default().borders(Borders::ALL).title(" so far ")),
        stats,
    );
}
