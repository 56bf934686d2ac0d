//! The answers so far, to choose one to change.

use ratatui::Frame;
use ratatui::layout::Rect;
use ratatui::style::{Color, Style};
use ratatui::text::Line;
use ratatui::widgets::{Block, Borders, Clear, Paragraph, Wrap};

use crate::session::View;
use crate::tui::app::App;
use crate::tui::keys::Intent;

/// The answers so far, the chosen one highlighted, scrolled to keep it in view.
pub(super) fn draw_history(frame: &mut Frame, app: &App, view: &View, selected: usize, area: Rect) {
    let w = 76.min(area.width);
    // The answers, a blank line and the two lines of keys, in the frame.
    let h = (view.history.len() as u16 + 5)
        .clamp(8, 20)
        .min(area.height);
    let r = Rect::new(
        area.x + (area.width - w) / 2,
        area.y + (area.height - h) / 2,
        w,
        h,
    );
    let rows = h.saturating_sub(4) as usize;
    let first = (selected + 1).saturating_sub(rows);
    // Inside the border, a space either side.
    let inner = w.saturating_sub(4) as usize;
    let mut lines: Vec<Line> = view
        .history
        .iter()
        .enumerate()
        .skip(first)
        .take(rows)
        .map(|(i, e)| {
            let style = match (i == selected, e.auto, e.stale().is_some()) {
                (true, _, _) => Style::new().black().on_cyan(),
                (false, true, _) => Style::new().fg(Color::DarkGray),
                (false, false, true) => Style::new().fg(Color::Yellow),
                (false, false, false) => Style::new(),
            };
            // Who said what, then as much of the instruction as fits, cut at a word.
            let said = format!(
                "{:>3} {:<11} {:<8} ",
                e.index + 1,
                e.answer(),
                e.annotator.as_deref().unwrap_or("someone")
            );
            let room = inner.saturating_sub(said.chars().count());
            Line::styled(
                format!(" {said}{} ", super::fit_words(e.instruction(), room)),
                style,
            )
        })
        .collect();
    lines.push(Line::from(""));
    let keys = [
        "↑/↓ choose".to_string(),
        "Enter watch it again".to_string(),
        format!(
            "{}/{}/{} change it",
            app.keys.label(Intent::Success),
            app.keys.label(Intent::Fail),
            app.keys.label(Intent::Skip)
        ),
        "Esc closes".to_string(),
    ];
    lines.push(Line::styled(
        super::fit_parts(&keys, inner + 2),
        Style::new().fg(Color::Gray),
    ));
    lines.push(Line::styled(
        super::fit_words("A change makes the later answers again.", inner + 2),
        Style::new().fg(Color::Gray),
    ));
    frame.render_widget(Clear, r);
    frame.render_widget(
        Paragraph::new(lines).wrap(Wrap { trim: false }).block(
            Block::default()
                .borders(Borders::ALL)
                .title(format!(" history: {} answers ", view.history.len())),
        ),
        r,
    );
}
