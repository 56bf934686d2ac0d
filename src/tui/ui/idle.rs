//! What shows when no episode is pending: the predictor at work, or the session finished.

use ratatui::Frame;
use ratatui::layout::{Alignment, Rect};
use ratatui::style::Stylize;
use ratatui::text::Line;
use ratatui::widgets::{Block, Borders, Paragraph};

use super::pct;
use crate::session::View;
use crate::tui::app::App;
use crate::tui::keys::Intent;

/// While the predictor answers the episodes it was not asked about, in slices between
/// requests: the count moves, and the next episode for a person comes when it is done.
pub(super) fn draw_predicting(frame: &mut Frame, view: &View, area: Rect) {
    let (done, total) = view.progress;
    let text = vec![
        Line::from(""),
        Line::from("The predictor is answering the episodes it was not asked about.".bold()),
        Line::from(format!(
            "{done} of {total} answered; your next episode comes when it is done."
        )),
    ];
    frame.render_widget(
        Paragraph::new(text).alignment(Alignment::Center).block(
            Block::default()
                .borders(Borders::ALL)
                .title(" predictor at work "),
        ),
        area,
    );
}

pub(super) fn draw_finished(frame: &mut Frame, app: &App, view: &View, area: Rect) {
    let (done, total) = view.progress;
    let text = vec![
        Line::from(""),
        Line::from(format!("All {total} episodes of the session are answered ({done}).").bold()),
        Line::from(format!(
            "Labels given: {}; success by your labels {}; by ground truth {} (base policy {}).",
            view.labelled,
            pct(view.feedback_sr),
            pct(view.ground_truth_sr),
            pct(view.base_sr)
        )),
        Line::from(format!(
            "{} undoes the last answer; {} quits. `feedtta session show {}` prints the full summary.",
            app.keys.label(Intent::Undo),
            app.keys.label(Intent::Quit),
            view.session
        )),
    ];
    frame.render_widget(
        Paragraph::new(text)
            .alignment(Alignment::Center)
            .block(Block::default().borders(Borders::ALL).title(" finished ")),
        area,
    );
}
