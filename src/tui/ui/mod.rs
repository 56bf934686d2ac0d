//! Drawing the annotator from `&App`: instruction and progress, the top-down map, the
//! panorama, the step scrubber with the policy's distribution, the learning curves, the keys.

mod curves;
mod header;
mod help;
mod history;
mod idle;
mod map;
mod note;
mod panorama_view;
mod status;
mod steps;

use crate::render::describe::mark_words;
use crate::session::percent;
use ratatui::Frame;
use ratatui::layout::{Alignment, Constraint, Layout, Rect};
use ratatui::style::{Color, Modifier, Style, Stylize};
use ratatui::text::{Line, Span};
use ratatui::widgets::{Paragraph, Wrap};

use super::app::{App, Mode};
use super::keys::Intent;
use curves::{draw_curves, draw_figures};
use header::draw_header;
use help::draw_help;
use history::draw_history;
use idle::{draw_finished, draw_predicting};
use map::draw_map;
use note::{draw_comment, draw_unsure};
use panorama_view::draw_panorama;
use status::draw_status;
use steps::draw_steps;

/// Below this height the charts give way to a line of figures.
pub const COMPACT_BELOW: u16 = 32;

/// Below this the screen says so instead of drawing a cramped one.
pub const MIN_WIDTH: u16 = 80;
pub const MIN_HEIGHT: u16 = 24;

pub fn draw(frame: &mut Frame, app: &App) {
    let area = frame.area();
    if area.width < MIN_WIDTH || area.height < MIN_HEIGHT {
        let text = vec![
            Line::from("terminal too small".bold()),
            Line::from(format!(
                "{}x{}: the annotator needs at least {MIN_WIDTH}x{MIN_HEIGHT}",
                area.width, area.height
            )),
            Line::from(format!("{} quits", app.keys.label(Intent::Quit))),
        ];
        let y = area.height.saturating_sub(3) / 2;
        let r = Rect::new(area.x, area.y + y, area.width, 3.min(area.height));
        frame.render_widget(Paragraph::new(text).alignment(Alignment::Center), r);
        return;
    }
    let Some(view) = &app.view else {
        frame.render_widget(
            Paragraph::new("opening the session…").alignment(Alignment::Center),
            area,
        );
        return;
    };
    // Below 32 rows (80×24, 100×30) the charts give way to one line of figures, so the map
    // and the panorama keep room to be read; the status takes two lines where the keys
    // and the last answer do not fit on one.
    let compact = area.height < COMPACT_BELOW;
    let curves_h = match area.height {
        40.. => 11,
        _ if !compact => 6,
        _ => 1,
    };
    let status_h = if area.width < 150 { 2 } else { 1 };
    // Memory's lines go under the instruction, one row each (at most two).
    let memory = view.pending.as_ref().map_or(&[][..], |p| &p.memory[..]);
    let memory_h = memory.len().min(if compact { 1 } else { 2 }) as u16;
    // The instruction's rows: as many as it wraps to, at most three.
    let instr_h = view.pending.as_ref().map_or(3, |p| {
        let chars = "Instruction: ".len() + p.instruction.chars().count();
        (chars as u16).div_ceil(area.width.max(1)).clamp(1, 3)
    });
    let [header, gauge, instr, main, steps, curves, status] = Layout::vertical([
        Constraint::Length(1),
        Constraint::Length(1),
        Constraint::Length(instr_h + 1 + memory_h),
        Constraint::Min(8),
        Constraint::Length(3),
        Constraint::Length(curves_h),
        Constraint::Length(status_h),
    ])
    .areas(area);
    draw_header(frame, app, view, header, gauge);
    match &view.pending {
        Some(p) => {
            // The words naming something in view at this step stand out (a reading aid).
            let mut text = vec!["Instruction: ".bold()];
            for (piece, marked) in mark_words(&p.instruction, &app.in_view.words) {
                text.push(match marked {
                    true => Span::styled(
                        piece,
                        Style::new()
                            .fg(Color::Cyan)
                            .add_modifier(Modifier::BOLD | Modifier::UNDERLINED),
                    ),
                    false => Span::raw(piece),
                });
            }
            let text = Line::from(text);
            let [instr, rule, remembered] = Layout::vertical([
                Constraint::Min(1),
                Constraint::Length(1),
                Constraint::Length(memory_h),
            ])
            .areas(instr);
            frame.render_widget(Paragraph::new(text).wrap(Wrap { trim: true }), instr);
            // The rule a label answers, always in view: without it a label is a guess.
            let mut rule_text = p.rule.to_string();
            if !p.rooms_known {
                rule_text = format!("{rule_text} · {}", crate::session::ROOMS_UNKNOWN);
            }
            frame.render_widget(
                Paragraph::new(Line::styled(rule_text, Style::new().fg(Color::Gray))),
                rule,
            );
            let lines: Vec<Line> = memory
                .iter()
                .take(2)
                .map(|m| Line::styled(m.clone(), Style::new().fg(Color::Magenta)))
                .collect();
            frame.render_widget(Paragraph::new(lines), remembered);
            let [map, pano] =
                Layout::horizontal([Constraint::Percentage(38), Constraint::Percentage(62)])
                    .areas(main);
            draw_map(frame, app, p, map);
            draw_panorama(frame, app, p, pano);
            draw_steps(frame, app, p, steps);
        }
        None if view.predictor_busy => draw_predicting(frame, view, instr.union(main).union(steps)),
        None => draw_finished(frame, app, view, instr.union(main).union(steps)),
    }
    match compact {
        true => draw_figures(frame, view, curves),
        false => draw_curves(frame, app, view, curves),
    }
    draw_status(frame, app, status);
    match app.mode {
        Mode::Help { .. } => draw_help(frame, app, view, area),
        Mode::History { selected, .. } => draw_history(frame, app, view, selected, area),
        Mode::Unsure { selected, .. } => draw_unsure(frame, app, selected, area),
        Mode::Comment { .. } => draw_comment(frame, app, area),
        _ => {}
    }
}

fn pct(x: Option<f64>) -> String {
    percent(x, "-", " %")
}
