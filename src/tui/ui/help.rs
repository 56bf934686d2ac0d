//! The help screen.

use ratatui::Frame;
use ratatui::layout::Rect;
use ratatui::style::Style;
use ratatui::text::{Line, Span};
use ratatui::widgets::{Block, Borders, Clear, Paragraph, Wrap};

use crate::session::View;
use crate::tui::app::App;
use crate::tui::keys::Intent;

pub(super) fn draw_help(frame: &mut Frame, app: &App, view: &View, area: Rect) {
    let w = 76.min(area.width);
    let mut lines = Vec::new();
    for i in Intent::ALL {
        lines.push(Line::from(vec![
            Span::styled(format!("{:>12}  ", app.keys.label(i)), Style::new().bold()),
            Span::raw(i.describe()),
        ]));
    }
    // The lines under the keys, the first to go where rows are short last: "any key
    // closes" always shows.
    let mut footer = vec![
        Line::from(""),
        Line::from(format!("Keys are remapped in {}", app.keys.path.display())),
        Line::from("Every label is saved before the next episode shows."),
        Line::from(format!(
            "Resume: {}",
            app.resume
                .clone()
                .unwrap_or_else(|| format!("feedtta annotate --session {}", view.session))
        )),
        Line::from("Any key closes this help."),
    ];
    for drop in [0, 1, 0] {
        if lines.len() + footer.len() + 2 > area.height as usize {
            footer.remove(drop);
        }
    }
    lines.extend(footer);
    // The line on what to judge, where the keys leave it room (one line each, no wrap).
    if lines.len() as u16 + 4 <= area.height {
        lines.insert(0, Line::from(""));
        lines.insert(
            0,
            Line::from("Watch the episode; then judge whether the agent did what it was asked."),
        );
    }
    let h = (lines.len() as u16 + 2).min(area.height);
    let r = Rect::new(
        area.x + (area.width - w) / 2,
        area.y + (area.height - h) / 2,
        w,
        h,
    );
    frame.render_widget(Clear, r);
    frame.render_widget(
        Paragraph::new(lines)
            .wrap(Wrap { trim: false })
            .block(Block::default().borders(Borders::ALL).title(" help ")),
        r,
    );
}
