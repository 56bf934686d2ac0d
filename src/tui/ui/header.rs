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
    // Most important first: narrow terminals cut the end.
    let mut spans = vec![" feedtta ".black().on_cyan().bold()];
    if let Some(p) = &view.pending {
        spans.push(Span::styled(
            format!(" episode {}/{total}", p.index + 1),
            Style::new().bold(),
        ));
        spans.push(Span::raw(format!(" · {} · {}", p.scan, p.episode.id)));
    }
    spans.push(Span::raw(format!(
        " · session {} · {} {} · {}",
        view.session, view.world_name, view.split, view.learner
    )));
    if app.busy() {
        spans.push(Span::raw("  "));
        spans.push(" updating… ".black().on_yellow());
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
            .label(format!(
                "{done} / {total} answered · {}{}{}",
                view.pace.describe(),
                [
                    view.waiting_line(app.annotator.as_deref()),
                    view.own_line(app.annotator.as_deref())
                ]
                .into_iter()
                .flatten()
                .map(|l| format!(" · {l}"))
                .collect::<String>(),
                match &view.health {
                    Some(h) if h.frozen => format!(
                        " · alarm: gold SR fell, updates frozen ({} resumes)",
                        app.keys.label(Intent::Resume)
                    ),
                    Some(h) => h
                        .alarm_at
                        .map(|i| format!(" · alarm at episode {}", i + 1))
                        .unwrap_or_default(),
                    None => String::new(),
                }
            )),
        gauge,
    );
}
