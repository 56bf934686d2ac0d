//! The top lines: the session, the episode, the learner, and the progress gauge.

use ratatui::Frame;
use ratatui::layout::Rect;
use ratatui::style::{Color, Style, Stylize};
use ratatui::text::{Line, Span};
use ratatui::widgets::{Gauge, Paragraph};

use crate::session::View;
use crate::tui::app::App;
use crate::tui::keys::Intent;

pub(super) fn draw_header(frame: &mut Frame, app: &App, view: &View, header: Rect, gauge: Rect) {
    let (done, total) = view.progress;
    // Most important first: what does not fit is left off whole, from the end.
    let tag = " feedtta ";
    let busy = " updating… ";
    let mut room = (header.width as usize).saturating_sub(tag.chars().count());
    if app.busy() {
        room = room.saturating_sub(busy.chars().count() + 2);
    }
    let mut parts = Vec::new();
    if let Some(p) = &app.shown {
        parts.push(format!("episode {}/{total}", p.index + 1));
        parts.push(format!("{} · {}", p.scan, p.episode.id));
    }
    parts.push(format!("session {}", view.session));
    parts.push(format!("{} {}", view.world_name, view.split));
    parts.push(view.learner.clone());
    let text = super::fit_parts(&parts, room.saturating_sub(1));
    let mut spans = vec![
        tag.black().on_cyan().bold(),
        Span::styled(format!(" {text}"), Style::new()),
    ];
    if app.busy() {
        spans.push(Span::raw("  "));
        spans.push(busy.black().on_yellow());
    }
    frame.render_widget(Paragraph::new(Line::from(spans)), header);
    let ratio = if total == 0 {
        1.0
    } else {
        done as f64 / total as f64
    };
    frame.render_widget(
        Gauge::default()
            .gauge_style(Style::new().fg(Color::Cyan).bg(Color::Black))
            .ratio(ratio.clamp(0.0, 1.0))
            .label(super::fit_parts(
                &progress_parts(app, view),
                gauge.width as usize - 1,
            )),
        gauge,
    );
}

/// The progress bar's words, most needed first (the rest go where the bar is narrow): how
/// far, when the asking ends, the alarm, then the pace and the person's own record.
fn progress_parts(app: &App, view: &View) -> Vec<String> {
    let (done, total) = view.progress;
    let pace = view.pace.describe();
    let (eta, rest): (Vec<&str>, Vec<&str>) =
        pace.split(" · ").partition(|p| p.starts_with("about "));
    let mut parts = vec![format!("{done} / {total} answered")];
    parts.extend(eta.iter().map(|p| p.to_string()));
    match &view.health {
        Some(h) if h.frozen => parts.push(format!(
            "alarm: gold SR fell, updates frozen ({} resumes)",
            app.keys.label(Intent::Resume)
        )),
        Some(h) => parts.extend(h.alarm_at.map(|i| format!("alarm at episode {}", i + 1))),
        None => {}
    }
    parts.extend(rest.iter().map(|p| p.to_string()));
    parts.extend(view.waiting_line(app.annotator.as_deref()));
    parts.extend(view.own_line(app.annotator.as_deref()));
    parts
}
