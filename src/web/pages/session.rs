//! The session page: the pending episode (instruction, map, panorama, steps), the buttons,
//! the curves; and the panorama pictures it loads.

use std::sync::Arc;

use askama::Template;
use axum::extract::{Extension, Path, Query, State};
use axum::http::{StatusCode, header};
use axum::response::{IntoResponse, Response};
use serde::Deserialize;

use super::{charts, cookie_annotator, render};
use crate::render::describe::{InView, level_name, mark_words, names_in};
use crate::render::{PanoramaOptions, render_panorama};
use crate::session::{Ending, HistoryEntry, MAX_COMMENT_CHARS, PendingView, UnsureReason};
use crate::sim::observe;
use crate::web::{ApiError, Caller, Shared, blocking, live, svg};
use crate::web::{pct, truth_text};

/// One step of the pending episode as the page lists it.
struct StepRow {
    label: String,
    /// What is in view at the step, in words (and, at the last, that the agent stopped).
    seen: String,
}

/// A piece of the instruction; a word naming something in view at some step lists those
/// steps (`data-in-view`, for the scrubber to highlight it).
struct WordPiece {
    text: String,
    steps: String,
}

#[derive(Template)]
#[template(path = "session.html")]
struct SessionPage {
    name: String,
    /// The person a key signed in: the page's name box shows them and cannot be changed.
    signed_in: Option<String>,
    /// Their role, said beside the name.
    role: &'static str,
    world: String,
    split: String,
    learner: String,
    answered: usize,
    episodes: usize,
    next_seq: u64,
    can_undo: bool,
    episode_id: String,
    scan: String,
    instruction: String,
    words: Vec<WordPiece>,
    steps: Vec<StepRow>,
    last_step: usize,
    reveal: bool,
    /// The goal was shown on this page, now or before it was hidden again.
    revealed: bool,
    goal_text: String,
    maps: String,
    sr_chart: String,
    l1_chart: String,
    feedback_sr: String,
    sr: String,
    base_sr: String,
    last_update: String,
    finished: bool,
    /// The predictor is answering the episodes it was not asked about (progress moves).
    busy: bool,
    last_event: String,
    /// The predictor's guess for the pending episode, in words (shown on request).
    guess: Option<String>,
    labels: String,
    /// What memory did in this episode, in words.
    memory: Vec<String>,
    /// The success rule in words (and what the scan does not know).
    rule: String,
    /// Labels and skips, time, pace and what is left ([`crate::session::Pace`]).
    pace: String,
    /// The person's own gold record and weight, or their quarantine.
    you: String,
    /// The plasticity alarm, once it fired; whether it froze the updates.
    health: String,
    frozen: bool,
    /// An earlier answer on the page instead of the pending episode (waiting to be judged
    /// again, or opened from the history): what the page says above it, and the answer a
    /// label changes (`data-target`: the buttons relabel it).
    banner: String,
    target: Option<u64>,
    /// The event whose episode the panorama pictures are of (the pending one's next seq,
    /// or the answer's).
    pano_seq: u64,
    /// `answer=SEQ&` for links that keep the answer on the page (reveal), else empty.
    keep: String,
    /// The reasons an `unsure` answer chooses from.
    reasons: &'static [UnsureReason],
    /// The longest comment accepted (the comment box's `maxlength`).
    max_comment: usize,
}

#[derive(Deserialize)]
pub struct PageQuery {
    #[serde(default)]
    reveal: Option<u8>,
    /// An earlier answer to watch again (from the history), by its event.
    #[serde(default)]
    answer: Option<u64>,
}

pub async fn session_show(
    State(state): State<Shared>,
    Path(name): Path<String>,
    Query(q): Query<PageQuery>,
    Extension(caller): Extension<Caller>,
    headers: axum::http::HeaderMap,
) -> Result<Response, ApiError> {
    let me = caller.name.clone().or_else(|| cookie_annotator(&headers));
    let live = match live(&state, &name).await {
        Ok(l) => l,
        // A person opened this page: a line of text, not the API's JSON.
        Err(e) => {
            let text = e.body["error"].as_str().unwrap_or("error").to_string();
            return Ok((e.status, text + "\n").into_response());
        }
    };
    let view = live.snapshot().view;
    // 1: the goal shown; 2: hidden again after showing (the answer still records it).
    let reveal = q.reveal == Some(1);
    let revealed = matches!(q.reveal, Some(1 | 2));
    let world = Arc::clone(live.world());
    let hidden = caller.hides_truth(view.truth_hidden);
    let never = caller.role == crate::people::Role::Annotator;
    let (sr_chart, l1_chart) = charts(&view.curves, hidden);
    let (answered, episodes) = view.progress;
    // What the page shows: an answer asked for, else the reader's oldest answer waiting
    // to be judged again (an annotator's own; a reviewer's or the token's anyone's), else
    // the pending episode.
    let mine = |e: &HistoryEntry| {
        caller
            .own_only()
            .is_none_or(|me| e.annotator.as_deref() == Some(me.as_str()))
    };
    let chosen = match q.answer {
        Some(seq) => view.history.iter().find(|e| e.seq == seq && !e.auto),
        None => view.judge_again().find(|e| mine(e)),
    };
    let answer_view = chosen.and_then(|e| PendingView::of_answer(&world, &view, e));
    let chosen = chosen.filter(|_| answer_view.is_some());
    let shown = answer_view.as_ref().or(view.pending.as_ref());
    let banner = match chosen {
        Some(e) if e.stale().is_some() => {
            let waiting = view.judge_again().filter(|e| mine(e)).count();
            format!(
                "Judge again ({waiting} waiting): answer {} now walks elsewhere, since an earlier answer changed. On its old walk {} said {}. Your answer judges this walk.",
                e.index + 1,
                e.annotator.as_deref().unwrap_or("someone"),
                crate::oracle::Feedback::word(e.stale())
            )
        }
        Some(e) => format!(
            "Watching answer {} again ({} by {}). A button changes it; the later answers are made again.",
            e.index + 1,
            e.answer(),
            e.annotator.as_deref().unwrap_or("someone")
        ),
        None => String::new(),
    };
    let mut page = SessionPage {
        name: view.session.clone(),
        signed_in: caller.name.clone(),
        role: caller.role.name(),
        world: view.world_name.clone(),
        split: view.split.to_string(),
        learner: view.learner.clone(),
        answered,
        episodes,
        next_seq: view.next_seq,
        reasons: &UnsureReason::ALL,
        max_comment: MAX_COMMENT_CHARS,
        // An annotator may undo only their own: the button waits while the last answer is
        // someone else's (their own vote on the pending episode always can be).
        can_undo: view.can_undo
            && caller.own_only().is_none_or(|me| {
                let voted = view.pending.as_ref().is_some_and(|p| p.voted.contains(&me));
                let last = view.history.iter().rev().find(|e| !e.auto);
                voted || last.is_some_and(|e| e.annotator.as_deref() == Some(me.as_str()))
            }),
        episode_id: String::new(),
        scan: String::new(),
        instruction: String::new(),
        words: Vec::new(),
        steps: Vec::new(),
        last_step: 0,
        reveal,
        revealed,
        goal_text: String::new(),
        maps: String::new(),
        sr_chart,
        l1_chart,
        feedback_sr: pct(view.feedback_sr),
        sr: truth_text(hidden, never, view.ground_truth_sr),
        base_sr: truth_text(hidden, never, view.base_sr),
        last_update: view
            .last_update_us
            .map_or("–".into(), |u| format!("{:.2} ms", u / 1e3)),
        finished: shown.is_none() && !view.predictor_busy,
        busy: view.predictor_busy,
        // After an answer, what the predictor had guessed for it.
        last_event: match &view.last_answer {
            Some(a) => format!("{} · learner: {}", a.describe(me.as_deref()), a.effect()),
            None => view.last_event.clone().unwrap_or_default(),
        },
        guess: None,
        labels: match view.predicted {
            0 => view.labelled.to_string(),
            n => format!("{} (+{n} by the predictor)", view.labelled),
        },
        memory: Vec::new(),
        rule: String::new(),
        pace: view.pace.describe(),
        you: [
            view.waiting_line(me.as_deref()),
            view.own_line(me.as_deref()),
        ]
        .into_iter()
        .flatten()
        .collect::<Vec<_>>()
        .join(" · "),
        health: view
            .health
            .as_ref()
            .filter(|h| h.alarm_at.is_some() || h.frozen)
            .map(|h| h.line())
            .unwrap_or_default(),
        // Resuming is a reviewer's: an annotator sees the alarm, not the button.
        frozen: view.health.as_ref().is_some_and(|h| h.frozen)
            && caller.role >= crate::people::Role::Reviewer,
        banner,
        target: chosen.map(|e| e.seq),
        pano_seq: shown.map_or(view.next_seq, |p| p.episode.seq),
        keep: chosen.map_or(String::new(), |e| format!("answer={}&", e.seq)),
    };
    if let Some(p) = shown {
        // Revealing on an earlier answer's page is not recorded with the pending one.
        if revealed && chosen.is_none() {
            state.revealed(&view.session, p.episode.seq);
        }
        let scene = &world.scenes[p.scene];
        page.episode_id = p.episode.id.clone();
        page.scan = p.scan.clone();
        page.instruction = p.instruction.clone();
        page.last_step = p.path.len().saturating_sub(1);
        page.guess = p.guess.map(|g| format!("{:.0} % success", 100.0 * g));
        page.memory.clone_from(&p.memory);
        let frontiers: Vec<svg::Frontier<'_>> = (0..p.path.len())
            .filter_map(|t| p.frontier_at(t).map(|(f, q)| (t, f, q)))
            .collect();
        let layers = svg::Layers {
            path: &p.path,
            expert: &p.expert,
            goal: p.goal,
            reveal,
            places: &p.places,
            remembered: &p.remembered,
        };
        page.maps = svg::episode_maps(scene, &layers, &frontiers);
        let goal_at = match p.place(p.goal) {
            Some(k) => format!("place {k} (G on the map)"),
            None => "G on the map".to_string(),
        };
        page.goal_text = match &p.goal_object {
            Some(o) => format!("goal: the {o}, seen from {goal_at}"),
            None => format!("goal: {goal_at}"),
        };
        page.rule = p.rule_parts().join(" · ");
        let uncertain = p.uncertain_step();
        let in_view: Vec<InView> = (0..p.path.len())
            .map(|t| InView::at(scene, p.path[t], p.headings.get(t).copied().unwrap_or(0.0)))
            .collect();
        let all: std::collections::BTreeSet<String> = in_view
            .iter()
            .flat_map(|v| v.words.iter().cloned())
            .collect();
        page.words = mark_words(&p.instruction, &all)
            .into_iter()
            .map(|(text, marked)| {
                let steps: Vec<String> = match marked {
                    true => (0..in_view.len())
                        .filter(|&t| names_in(&text, &in_view[t].words))
                        .map(|t| t.to_string())
                        .collect(),
                    false => Vec::new(),
                };
                WordPiece {
                    text,
                    steps: steps.join(" "),
                }
            })
            .collect();
        // On a house of several floors, each step says its level as the maps name it.
        let storeys = scene.viewpoints.iter().any(|v| v.floor > 0);
        page.steps = (0..p.path.len())
            .map(|t| {
                let mut here = p.place_name(p.path[t]);
                if storeys {
                    here += &format!(" on {}", level_name(scene.viewpoints[p.path[t]].floor));
                }
                let label = match p.decision_at(t).map(|d| (d, &p.steps[d])) {
                    Some((d, s)) => {
                        // Option `i` of the decision in words: STOP is the last.
                        let option = |i: usize| match p.frontiers.get(d) {
                            _ if i + 1 == s.probs.len() => "STOP".to_string(),
                            Some(f) => f.get(i).map_or("?".to_string(), |&v| p.place_name(v)),
                            None => match scene.graph.neighbours(p.path[t]).get(i) {
                                Some(&(v, _)) => format!("the way to {}", p.place_name(v)),
                                None => format!("direction {}", i + 1),
                            },
                        };
                        let chosen = match p.frontiers.get(d) {
                            _ if s.action + 1 == s.probs.len() => "STOP".to_string(),
                            Some(f) => format!(
                                "frontier {} of {} ({})",
                                s.action + 1,
                                f.len(),
                                option(s.action)
                            ),
                            None => option(s.action),
                        };
                        format!(
                            "step {}/{} at {here}: took {chosen}; policy: {}; {}{}",
                            t + 1,
                            p.path.len(),
                            policy_words(&s.probs, &option),
                            sureness(s.entropy, s.probs.len()),
                            if Some(t) == uncertain {
                                " — uncertainty zone (its least sure step)"
                            } else {
                                ""
                            }
                        )
                    }
                    None if p.steps.is_empty() => format!(
                        "step {}/{} at {here} (another agent's trajectory)",
                        t + 1,
                        p.path.len()
                    ),
                    None if t + 1 < p.path.len() => format!(
                        "step {}/{} at {here}: walking the known route to the node chosen",
                        t + 1,
                        p.path.len()
                    ),
                    None => format!("step {}/{} at {here}: end of the trajectory", t + 1, p.path.len()),
                };
                let v = &in_view[t];
                let mut seen = format!("seen here: {}", v.objects_line());
                if let Some(place) = &v.place {
                    seen += &format!(" — in the {place}");
                }
                if t + 1 == p.path.len() {
                    seen += match p.ending() {
                        Ending::BestStop => {
                            " — the episode ended here: the visited viewpoint it scored best for STOP"
                        }
                        Ending::Stopped => " — the agent stopped here",
                        Ending::External => " — where the agent stopped",
                        Ending::StepLimit => " — end of the trajectory (step limit)",
                    };
                }
                StepRow { label, seen }
            })
            .collect();
    }
    Ok(render(&page)?.into_response())
}

/// A decision's probabilities in words: the likeliest option, and the runner-up when it has
/// a share worth saying (`62 % → place 4, next 21 % → STOP`).
fn policy_words(probs: &[f32], option: &dyn Fn(usize) -> String) -> String {
    let mut order: Vec<usize> = (0..probs.len()).collect();
    order.sort_by(|&a, &b| probs[b].total_cmp(&probs[a]));
    let pct = |i: usize| format!("{:.0} % → {}", 100.0 * probs[i], option(i));
    match order.as_slice() {
        [] => "no options".to_string(),
        [first] => pct(*first),
        [first, second, ..] if probs[*second] >= 0.05 => {
            format!("{}, next {}", pct(*first), pct(*second))
        }
        [first, ..] => format!("{}, the others under 5 % each", pct(*first)),
    }
}

/// How sure a decision was, from its entropy against the most it could be (all `n`
/// options alike), with the nats for whoever compares steps.
fn sureness(entropy: f32, n: usize) -> String {
    let most = (n.max(2) as f32).ln();
    let word = match entropy / most {
        r if r < 0.35 => "sure",
        r if r < 0.7 => "unsure",
        _ => "very unsure",
    };
    format!("{word} (entropy {entropy:.2} nats)")
}

/// The panorama at `step` of the episode shown at event `seq`, as PNG.
pub async fn panorama_show(
    State(state): State<Shared>,
    Path((name, seq, step)): Path<(String, u64, usize)>,
) -> Result<Response, ApiError> {
    let live = live(&state, &name).await?;
    let view = live.snapshot().view;
    let world = Arc::clone(live.world());
    let png = blocking(move || {
        // The pending episode, or an answer in effect (watched again, judged again).
        let answer = view
            .history
            .iter()
            .find(|e| e.seq == seq)
            .and_then(|e| crate::session::PendingView::of_answer(&world, &view, e));
        let p = view
            .pending
            .as_ref()
            .filter(|p| p.episode.seq == seq)
            .or(answer.as_ref())
            .ok_or_else(|| {
                ApiError::new(StatusCode::NOT_FOUND, "that episode is no longer shown")
            })?;
        let (Some(&vp), Some(&heading)) = (p.path.get(step), p.headings.get(step)) else {
            return Err(ApiError::new(StatusCode::NOT_FOUND, "no such step"));
        };
        let scene = &world.scenes[p.scene];
        let pano = observe(scene, vp, heading);
        let opts = PanoramaOptions {
            marker_labels: p.marker_labels(scene, step),
            backdrop: world.skybox(scene, vp),
            grounded: p.grounded_at(scene, step),
            ..PanoramaOptions::page(p.taken(scene, step).filter(|_| !p.steps.is_empty()))
        };
        // The server's log says which file did not read; the page shows the boxes.
        for w in world.images.iter().flat_map(|i| i.take_warnings()) {
            eprintln!("session {name}: {w}");
        }
        render_panorama(scene, &pano, &opts)
            .encode_png()
            .map_err(|e| ApiError::new(StatusCode::INTERNAL_SERVER_ERROR, e))
    })
    .await?;
    Ok((
        [
            (header::CONTENT_TYPE, "image/png"),
            (header::CACHE_CONTROL, "private, max-age=3600"),
        ],
        png,
    )
        .into_response())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Issue 37: a step line says the decision in words, never as a vector.
    #[test]
    fn a_decision_is_said_in_words() {
        let name = |i: usize| match i {
            3 => "STOP".to_string(),
            i => format!("place {}", i + 1),
        };
        assert_eq!(
            policy_words(&[0.21, 0.62, 0.02, 0.15], &name),
            "62 % → place 2, next 21 % → place 1"
        );
        assert_eq!(
            policy_words(&[0.01, 0.97, 0.01, 0.01], &name),
            "97 % → place 2, the others under 5 % each"
        );
        assert_eq!(policy_words(&[1.0], &name), "100 % → place 1");
        assert_eq!(sureness(0.02, 4), "sure (entropy 0.02 nats)");
        assert_eq!(sureness(1.30, 4), "very unsure (entropy 1.30 nats)");
        assert!(sureness(0.7, 4).starts_with("unsure"));
    }
}
