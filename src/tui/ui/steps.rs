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
    if let Some(u) = uncertain {
        scrub.push(Span::raw(format!(
            "   uncertainty zone (highest entropy): step {} H {:.2}",
            u + 1,
            p.decision_at(u).map_or(0.0, |d| p.steps[d].entropy)
        )));
    }
    if app.playing() {
        scrub.push(Span::styled("   ▶ playing", Style::new().fg(Color::Green)));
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
            let mut spans = vec![Span::raw(format!(
                "policy over {} frontier nodes + STOP (H {:.2} nats): ",
                nodes.len(),
                s.entropy
            ))];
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
                spans.push(Span::styled(format!("{name} {:.2}  ", s.probs[i]), style));
            }
            Line::from(spans)
        }
        Some(s) => {
            let scene = &app.world.scenes[p.scene];
            let pano = p.candidates.get(step).map_or(&[][..], Vec::as_slice);
            let mut spans = vec![Span::raw(format!("policy (H {:.2} nats): ", s.entropy))];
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
                spans.push(Span::styled(format!("{name} {q:.2}"), style));
                spans.push(Span::styled(format!("{bar:<1} "), style.fg(Color::Cyan)));
            }
            Line::from(spans)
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
    let mut keys = vec![Span::styled(
        format!(
            "{}/{} step  {} play  {} reveal goal  {} predictor's guess  —  judge: did the agent follow the instruction?",
            app.keys.label(Intent::Prev),
            app.keys.label(Intent::Next),
            app.keys.label(Intent::Play),
            app.keys.label(Intent::Reveal),
            app.keys.label(Intent::Guess),
        ),
        Style::new().fg(Color::DarkGray),
    )];
    if app.show_guess {
        let guess = p
            .guess
            .map_or("none for another agent's episodes".into(), |g| {
                format!("{:.0} % success", 100.0 * g)
            });
        keys.insert(
            0,
            Span::styled(
                format!("predictor's guess: {guess}  "),
                Style::new().fg(Color::Cyan).bold(),
            ),
        );
    }
    let keys = Line::from(keys);
    frame.render_widget(
        Paragraph::new(vec![Line::from(scrub), dist, keys]).wrap(Wrap { trim: false }),
        area,
    );
}
