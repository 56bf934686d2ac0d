//! The step scrubber and the policy's distribution at the current step.

use ratatui::Frame;
use ratatui::layout::Rect;
use ratatui::style::{Color, Modifier, Style};
use ratatui::text::{Line, Span};
use ratatui::widgets::{Paragraph, Wrap};

use crate::session::PendingView;
use crate::tui::app::App;
use crate::tui::keys::Intent;

pub(super) fn draw_steps(frame: &mut Frame, app: &App, p: &PendingView, area: Rect) {
    let n = p.path.len();
    let step = app.step.min(n.saturating_sub(1));
    let uncertain = p.uncertain_step();
    let mut scrub = vec![Span::raw(format!("step {:>2}/{n:<2} ", step + 1))];
    for t in 0..n {
        let (sym, style) = if t == step {
            ("◉", Style::new().fg(Color::Red).bold())
        } else if Some(t) == uncertain {
            ("!", Style::new().fg(Color::LightRed))
        } else if t < step {
            ("●", Style::new().fg(Color::Yellow))
        } else {
            ("·", Style::new().fg(Color::Gray))
        };
        scrub.push(Span::styled(sym, style));
    }
    // After the dots, what fits of: playing, the least sure step (long words first).
    let width = area.width as usize;
    let mut used = 12 + n;
    if app.playing() && used + 12 < width {
        scrub.push(Span::styled("   ▶ playing", Style::new().fg(Color::Green)));
        used += 12;
    }
    if let Some(u) = uncertain {
        let h = p.decision_at(u).map_or(0.0, |d| p.steps[d].entropy);
        let long = format!(
            "   uncertainty zone (highest entropy): step {} H {h:.2}",
            u + 1
        );
        let short = format!("   least sure: step {} (H {h:.2})", u + 1);
        if let Some(t) = [long, short]
            .into_iter()
            .find(|t| used + t.chars().count() < width)
        {
            scrub.push(Span::raw(t));
        }
    }
    let frontier = p.frontier_at(step);
    let dist = match p.decision_at(step).map(|d| &p.steps[d]) {
        Some(s) if frontier.is_some() => {
            // The graph policy: its options are the map's frontier, drawn on the map; here
            // the most probable few.
            let scene = &app.world.scenes[p.scene];
            let nodes = frontier.map_or(&[][..], |(f, _)| f);
            let mut order: Vec<usize> = (0..s.probs.len()).collect();
            order.sort_by(|&a, &b| s.probs[b].total_cmp(&s.probs[a]));
            let spans = vec![Span::raw(format!(
                "policy over {} frontier nodes + STOP (H {:.2} nats): ",
                nodes.len(),
                s.entropy
            ))];
            let mut entries = Vec::new();
            for &i in order.iter().take(4) {
                // The ring and number the map draws it with, and its room when known.
                let name = match (nodes.get(i), nodes.get(i).and_then(|&v| p.place(v))) {
                    (Some(&v), Some(k)) => match scene.region_of(v) {
                        Some(r) => format!("○{k} {}", r.kind),
                        None => format!("○{k}"),
                    },
                    _ => "STOP".to_string(),
                };
                let style = if i == s.action {
                    Style::new().fg(Color::Yellow).add_modifier(Modifier::BOLD)
                } else {
                    Style::new()
                };
                entries.push((
                    s.probs[i],
                    i == s.action,
                    vec![Span::styled(format!("{name} {:.2}  ", s.probs[i]), style)],
                ));
            }
            fit_entries(spans, entries, width)
        }
        Some(s) => {
            let scene = &app.world.scenes[p.scene];
            let pano = p.candidates.get(step).map_or(&[][..], Vec::as_slice);
            let spans = vec![Span::raw(format!("policy (H {:.2} nats): ", s.entropy))];
            let mut entries = Vec::new();
            for (i, &q) in s.probs.iter().enumerate() {
                let name = if i + 1 == s.probs.len() {
                    "STOP".to_string()
                } else {
                    // The place's number, and its room where the world names rooms.
                    let c = pano.get(i);
                    let k = c
                        .and_then(|c| p.place(c.viewpoint))
                        .map_or("?".to_string(), |k| k.to_string());
                    match c.and_then(|c| scene.region_of(c.viewpoint)) {
                        Some(r) => format!("{k} {}", r.kind),
                        None => k,
                    }
                };
                let bar = "█".repeat((q * 8.0).round() as usize);
                let style = if i == s.action {
                    Style::new().fg(Color::Yellow).add_modifier(Modifier::BOLD)
                } else {
                    Style::new()
                };
                entries.push((
                    q,
                    i == s.action,
                    vec![
                        Span::styled(format!("{name} {q:.2}"), style),
                        Span::styled(format!("{bar:<1} "), style.fg(Color::Cyan)),
                    ],
                ));
            }
            fit_entries(spans, entries, width)
        }
        // Another agent's trajectory (an external session) carries no distributions.
        None if p.steps.is_empty() => {
            Line::from("another agent's trajectory: its action probabilities are not known")
        }
        None if !p.frontiers.is_empty() && step + 1 < n => {
            Line::from("walking the known route to the node the policy chose")
        }
        None => Line::from("no decision at this position (step limit reached)"),
    };
    let k = |i: Intent| app.keys.label(i);
    let mut parts = vec![
        format!("{}/{} step", k(Intent::Prev), k(Intent::Next)),
        format!("{} play", k(Intent::Play)),
        format!("{} reveal goal", k(Intent::Reveal)),
        format!("{} predictor's guess", k(Intent::Guess)),
        "judge: did the agent follow the instruction?".to_string(),
    ];
    let mut room = width.saturating_sub(1);
    let mut guess_span = None;
    if app.show_guess {
        let guess = p
            .guess
            .map_or("none for another agent's episodes".into(), |g| {
                format!("{:.0} % success", 100.0 * g)
            });
        let said = format!("predictor's guess: {guess}  ");
        room = room.saturating_sub(said.chars().count());
        guess_span = Some(Span::styled(said, Style::new().fg(Color::Cyan).bold()));
    }
    // The question goes first where the keys do not all fit (it is what to do).
    if parts.join(" · ").chars().count() > room {
        parts.rotate_right(1);
    }
    let mut keys: Vec<Span> = guess_span.into_iter().collect();
    keys.push(Span::styled(
        super::fit_parts(&parts, room),
        Style::new().fg(Color::DarkGray),
    ));
    let keys = Line::from(keys);
    frame.render_widget(
        Paragraph::new(vec![Line::from(scrub), dist, keys]).wrap(Wrap { trim: false }),
        area,
    );
}

/// `head`, then the entries (probability, taken, spans) that fit in `width` in their order:
/// the least probable go first (never the one taken), and how many went is said.
fn fit_entries(
    head: Vec<Span<'static>>,
    mut entries: Vec<(f32, bool, Vec<Span<'static>>)>,
    width: usize,
) -> Line<'static> {
    let len = |spans: &[Span]| {
        spans
            .iter()
            .map(|s| s.content.chars().count())
            .sum::<usize>()
    };
    let head_len = len(&head);
    let mut dropped = 0;
    loop {
        let more = match dropped {
            0 => 0,
            d => format!("+{d} more").len(),
        };
        let total = head_len + more + entries.iter().map(|e| len(&e.2)).sum::<usize>();
        if total < width {
            break;
        }
        let weakest = entries
            .iter()
            .enumerate()
            .filter(|(_, e)| !e.1)
            .min_by(|a, b| a.1.0.total_cmp(&b.1.0))
            .map(|(k, _)| k);
        match weakest {
            Some(k) => {
                entries.remove(k);
                dropped += 1;
            }
            None => break,
        }
    }
    let mut spans = head;
    spans.extend(entries.into_iter().flat_map(|e| e.2));
    if dropped > 0 {
        spans.push(Span::styled(
            format!("+{dropped} more"),
            Style::new().fg(Color::DarkGray),
        ));
    }
    Line::from(spans)
}
