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
    // The keys and the lines around them, with the three that wrap at this width.
    let h = (Intent::ALL.len() as u16 + 11).min(area.height);
    let r = Rect::new(
        area.x + (area.width - w) / 2,
        area.y + (area.height - h) / 2,
        w,
        h,
    );
    let mut lines = vec![Line::from(
        "Watch the episode, then say whether the agent did what the instruction asked.",
    )];
    lines.push(Line::from(""));
    for i in Intent::ALL {
        lines.push(Line::from(vec![
            Span::styled(format!("{:>12}  ", app.keys.label(i)), Style::new().bold()),
            Span::raw(i.describe()),
        ]));
    }
    lines.push(Line::from(""));
    lines.push(Line::from(format!(
        "Keys are remapped in {}",
        app.keys.path.display()
    )));
    lines.push(Line::from(format!(
        "Every label is saved before the next episode shows. Resume: feedtta annotate --session {}",
        view.session
    )));
    lines.push(Line::from("Any key closes this help."));
    frame.render_widget(Clear, r);
    frame.render_widget(
        Paragraph::new(lines)
            .wrap(Wrap { trim: false })
            .block(Block::default().borders(Borders::ALL).title(" help ")),
        r,
    );
}
