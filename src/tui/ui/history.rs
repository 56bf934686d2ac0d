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
    let mut lines: Vec<Line> = view
        .history
        .iter()
        .enumerate()
        .skip(first)
        .take(rows)
        .map(|(i, e)| {
            let style = match (i == selected, e.auto) {
                (true, _) => Style::new().black().on_cyan(),
                (false, true) => Style::new().fg(Color::DarkGray),
                (false, false) => Style::new(),
            };
            Line::styled(format!(" {} ", e.describe()), style)
        })
        .collect();
    lines.push(Line::from(""));
    lines.push(Line::styled(
        format!(
            "↑/↓ choose · {} success · {} fail · {} skip: change it (later answers are applied again) · any other key closes",
            app.keys.label(Intent::Success),
            app.keys.label(Intent::Fail),
            app.keys.label(Intent::Skip)
        ),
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
