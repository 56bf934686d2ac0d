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

use super::app::{App, Mode, Showing};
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
    let memory = app.shown.as_ref().map_or(&[][..], |p| &p.memory[..]);
    let memory_h = memory.len().min(if compact { 1 } else { 2 }) as u16;
    // The instruction's rows: as many as it wraps to, at most three.
    let instr_h = app.shown.as_ref().map_or(3, |p| {
        let text = format!("Instruction: {}", p.instruction);
        rows_of(&text, area.width.saturating_sub(1)).clamp(1, 3)
    });
    // The rule's rows: as many as it wraps to (it is never cut).
    let rule_h = app.shown.as_ref().map_or(1, |p| {
        rows_of(&p.rule_parts().join(" · "), area.width.saturating_sub(1)).clamp(1, 3)
    });
    // An earlier answer on screen says so above its instruction, in one row.
    let banner = banner(app, area.width);
    let banner_h = u16::from(banner.is_some());
    let [header, gauge, instr, main, steps, curves, status] = Layout::vertical([
        Constraint::Length(1),
        Constraint::Length(1),
        Constraint::Length(banner_h + instr_h + rule_h + memory_h),
        Constraint::Min(8),
        Constraint::Length(3),
        Constraint::Length(curves_h),
        Constraint::Length(status_h),
    ])
    .areas(area);
    draw_header(frame, app, view, header, gauge);
    match &app.shown {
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
            let [top, instr, rule, remembered] = Layout::vertical([
                Constraint::Length(banner_h),
                Constraint::Min(1),
                Constraint::Length(rule_h),
                Constraint::Length(memory_h),
            ])
            .areas(instr);
            if let Some(b) = banner {
                frame.render_widget(Paragraph::new(b), top);
            }
            frame.render_widget(
                Paragraph::new(text).wrap(Wrap { trim: true }),
                margin(instr),
            );
            // The rule a label answers, always in view and whole: without it a label is a
            // guess.
            frame.render_widget(
                Paragraph::new(Line::styled(
                    p.rule_parts().join(" · "),
                    Style::new().fg(Color::Gray),
                ))
                .wrap(Wrap { trim: true }),
                margin(rule),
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

/// What the screen says above an earlier answer's instruction, in one row of `width`: that
/// it waits to be judged again, and what was said of its old walk; or that it is watched
/// again from the history.
fn banner(app: &App, width: u16) -> Option<Line<'static>> {
    let k = |i: Intent| app.keys.label(i);
    let keys = format!(
        "{}/{}/{}",
        k(Intent::Success),
        k(Intent::Fail),
        k(Intent::Skip)
    );
    let (tag, style, said) = match app.showing() {
        Showing::Pending => return None,
        Showing::JudgeAgain { entry, left } => (
            format!(" judge again: {left} waiting "),
            Style::new().black().on_yellow(),
            vec![
                format!("answer {} now walks elsewhere", entry.index + 1),
                format!(
                    "you said {} of its old walk",
                    crate::oracle::Feedback::word(entry.stale())
                ),
                format!("{keys}: judge this walk"),
            ],
        ),
        Showing::Rewatch(entry) => (
            format!(" answer {} again ", entry.index + 1),
            Style::new().black().on_cyan(),
            vec![
                format!(
                    "{} by {}",
                    entry.answer(),
                    entry.annotator.as_deref().unwrap_or("someone")
                ),
                format!("{keys} changes it"),
                "Esc back to the history".to_string(),
            ],
        ),
    };
    let room = (width as usize).saturating_sub(tag.chars().count() + 2);
    Some(Line::from(vec![
        Span::styled(tag, style),
        Span::raw(" "),
        Span::raw(fit_parts(&said, room)),
    ]))
}

/// As many of `parts` as fit in `width`, joined by ` · `, the first cut at a word when
/// even it does not fit: what matters most goes first, and nothing ends mid-word.
pub fn fit_parts<S: AsRef<str>>(parts: &[S], width: usize) -> String {
    let mut out = String::new();
    for p in parts {
        let p = p.as_ref();
        let next = match out.is_empty() {
            true => p.to_string(),
            false => format!("{out} · {p}"),
        };
        if next.chars().count() > width {
            // The part that does not fit: its first words, if a few fit.
            let room = match out.is_empty() {
                true => width,
                false => width.saturating_sub(out.chars().count() + 3),
            };
            if out.is_empty() || room >= 12 {
                let part = fit_words(p, room);
                out = match out.is_empty() {
                    true => part,
                    false => format!("{out} · {part}"),
                };
            }
            break;
        }
        out = next;
    }
    out
}

/// The rows `text` takes wrapped at words in `width` columns (as the paragraphs here wrap).
pub(super) fn rows_of(text: &str, width: u16) -> u16 {
    let width = width.max(1) as usize;
    let (mut rows, mut used) = (1u16, 0usize);
    for word in text.split_whitespace() {
        let n = word.chars().count();
        match used {
            0 => used = n,
            _ if used + 1 + n <= width => used += 1 + n,
            _ => {
                rows += 1;
                used = n;
            }
        }
        // A word longer than a row takes rows of its own.
        while used > width {
            rows += 1;
            used -= width;
        }
    }
    rows
}

/// `area` less its last column: wrapped text then never runs into the screen's edge, so a
/// line that fills its row cannot be mistaken for one cut.
fn margin(area: Rect) -> Rect {
    Rect {
        width: area.width.saturating_sub(1),
        ..area
    }
}

/// `text` in at most `width` characters, cut after a whole word with `…` when it does not
/// fit (a word longer than the room is cut with `…`): nothing on screen ends mid-word.
pub fn fit_words(text: &str, width: usize) -> String {
    if text.chars().count() <= width {
        return text.to_string();
    }
    if width == 0 {
        return String::new();
    }
    let mut out = String::new();
    for word in text.split_whitespace() {
        let next = match out.is_empty() {
            true => word.to_string(),
            false => format!("{out} {word}"),
        };
        // Room for the ellipsis after it.
        if next.chars().count() + 1 > width {
            break;
        }
        out = next;
    }
    if out.is_empty() {
        // Not even the first word fits: its first letters.
        out = text.chars().take(width - 1).collect();
    }
    out.trim_end_matches([',', ';', ':']).to_string() + "…"
}

fn pct(x: Option<f64>) -> String {
    percent(x, "-", " %")
}
