//! The status line: the keys, then what happened.

use ratatui::Frame;
use ratatui::layout::Rect;
use ratatui::style::{Color, Style, Stylize};
use ratatui::text::{Line, Span};
use ratatui::widgets::{Paragraph, Wrap};

use crate::tui::app::App;
use crate::tui::keys::Intent;

/// The status line's key spans (seven keys, each a key and its name).
const KEY_SPANS: usize = 14;

pub(super) fn draw_status(frame: &mut Frame, app: &App, area: Rect) {
    let k = |i: Intent| app.keys.label(i);
    let mut spans = vec![
        format!(" {} ", k(Intent::Success)).black().on_green(),
        Span::raw(" success "),
        format!(" {} ", k(Intent::Fail)).black().on_red(),
        Span::raw(" fail "),
        format!(" {} ", k(Intent::Skip)).black().on_gray(),
        Span::raw(" skip "),
        format!(" {} ", k(Intent::Unsure)).black().on_yellow(),
        Span::raw(" unsure "),
        format!(" {} ", k(Intent::Undo)).black().on_gray(),
        Span::raw(" undo "),
        format!(" {} ", k(Intent::Help)).black().on_gray(),
        Span::raw(" help "),
        format!(" {} ", k(Intent::Quit)).black().on_gray(),
        Span::raw(" quit "),
    ];
    if let Some(m) = &app.message {
        spans.push(Span::styled(
            format!(
                "  {}",
                super::fit_words(m, (area.width as usize).saturating_sub(2))
            ),
            Style::new().fg(Color::LightRed),
        ));
    } else if !app.comment.trim().is_empty() {
        // Said until the answer goes, so nobody forgets it is attached.
        spans.push(Span::styled(
            format!("  comment with your answer: {}", app.comment.trim()),
            Style::new().fg(Color::Yellow),
        ));
    } else if let Some(view) = &app.view {
        // After an answer, what the predictor had guessed (never before, unless asked).
        let text = match (&view.last_answer, &view.last_event) {
            (Some(a), _) => Some(a.describe(app.annotator.as_deref())),
            (None, e) => e.clone(),
        };
        // Its own row where the keys take the first: cut at a word, never mid-word.
        if let Some(t) = text {
            let room = match area.height >= 2 {
                true => area.width as usize,
                false => (area.width as usize).saturating_sub(54),
            };
            spans.push(Span::styled(
                format!("  {}", super::fit_words(&t, room.saturating_sub(2))),
                Style::new().fg(Color::DarkGray),
            ));
        }
    }
    // Two rows: the keys, then what happened (never cut mid-sentence by the keys).
    let lines = match (area.height >= 2, spans.len() > KEY_SPANS) {
        (true, true) => {
            let said = spans.split_off(KEY_SPANS);
            let said: Vec<Span> = said
                .into_iter()
                .map(|s| Span::styled(s.content.trim_start().to_string(), s.style))
                .collect();
            vec![Line::from(spans), Line::from(said)]
        }
        _ => vec![Line::from(spans)],
    };
    frame.render_widget(Paragraph::new(lines).wrap(Wrap { trim: true }), area);
}
