//! What a person says beside an answer: the reason chooser of the `unsure` answer and the
//! comment being written.

use ratatui::Frame;
use ratatui::layout::Rect;
use ratatui::style::{Color, Style};
use ratatui::text::Line;
use ratatui::widgets::{Block, Borders, Clear, Paragraph, Wrap};

use crate::session::{MAX_COMMENT_CHARS, UnsureReason};
use crate::tui::app::App;
use crate::tui::keys::Intent;

/// A box of `w`×`h` in the middle of `area`.
fn centred(area: Rect, w: u16, h: u16) -> Rect {
    let (w, h) = (w.min(area.width), h.min(area.height));
    Rect::new(
        area.x + (area.width - w) / 2,
        area.y + (area.height - h) / 2,
        w,
        h,
    )
}

/// The reasons, the chosen one highlighted, and the comment so far.
pub(super) fn draw_unsure(frame: &mut Frame, app: &App, selected: usize, area: Rect) {
    let mut lines = vec![Line::from(
        "Why can you not answer? Passed without a label.",
    )];
    lines.push(Line::from(""));
    for (i, r) in UnsureReason::ALL.iter().enumerate() {
        let style = match i == selected {
            true => Style::new().black().on_cyan(),
            false => Style::new(),
        };
        lines.push(Line::styled(format!(" {}  {} ", i + 1, r.label()), style));
    }
    lines.push(Line::from(""));
    lines.push(match app.comment.trim().is_empty() {
        true => Line::styled("no comment", Style::new().fg(Color::DarkGray)),
        false => Line::from(format!("comment: {}", app.comment.trim())),
    });
    lines.push(Line::styled(
        format!(
            "1-{} or ↑/↓ enter: answer unsure · {} comment · esc cancels",
            UnsureReason::ALL.len(),
            app.keys.label(Intent::Comment)
        ),
        Style::new().fg(Color::Gray),
    ));
    let r = centred(area, 60, lines.len() as u16 + 2);
    frame.render_widget(Clear, r);
    frame.render_widget(
        Paragraph::new(lines)
            .wrap(Wrap { trim: false })
            .block(Block::default().borders(Borders::ALL).title(" unsure ")),
        r,
    );
}

/// The comment being written, with a cursor and how much room is left.
pub(super) fn draw_comment(frame: &mut Frame, app: &App, area: Rect) {
    let n = app.comment.chars().count();
    let lines = vec![
        Line::from("A comment goes with your answer to this episode (export, history)."),
        Line::from(""),
        Line::from(format!("{}▏", app.comment)),
        Line::from(""),
        Line::styled(
            format!("enter keeps it · esc drops it · {n}/{MAX_COMMENT_CHARS} characters"),
            Style::new().fg(Color::Gray),
        ),
    ];
    // Wide enough for a sentence; as tall as the comment wraps to.
    let w = 72.min(area.width);
    let rows = (n + 1).div_ceil(usize::from(w.saturating_sub(2)).max(1)) as u16;
    let r = centred(area, w, rows + 6);
    frame.render_widget(Clear, r);
    frame.render_widget(
        Paragraph::new(lines)
            .wrap(Wrap { trim: false })
            .block(Block::default().borders(Borders::ALL).title(" comment ")),
        r,
    );
}
