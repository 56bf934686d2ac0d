//! The session page: the pending episode (instruction, map, panorama, steps), the buttons,
//! the curves; and the panorama pictures it loads.

use std::sync::Arc;

use askama::Template;
use axum::extract::{Extension, Path, Query, State};
use axum::http::{StatusCode, header};
use axum::response::{IntoResponse, Response};
use serde::Deserialize;

use super::{charts, cookie_annotator, render};
use crate::render::describe::{InView, mark_words, names_in};
use crate::render::{PanoramaOptions, render_panorama};
use crate::session::Ending;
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
}

#[derive(Deserialize)]
pub struct PageQuery {
    #[serde(default)]
    reveal: Option<u8>,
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
        finished: view.pending.is_none() && !view.predictor_busy,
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
    };
    if let Some(p) = &view.pending {
        if revealed {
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
        page.rule = p.rule.to_string();
        if !p.rooms_known {
            page.rule += &format!(" · {}", crate::session::ROOMS_UNKNOWN);
        }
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
        page.steps = (0..p.path.len())
            .map(|t| {
                let here = p.place_name(p.path[t]);
                let label = match p.decision_at(t).map(|d| (d, &p.steps[d])) {
                    Some((d, s)) => {
                        let chosen = match p.frontiers.get(d) {
                            _ if s.action + 1 == s.probs.len() => "STOP".to_string(),
                            Some(f) => format!(
                                "frontier {} of {} ({})",
                                s.action + 1,
                                f.len(),
                                f.get(s.action).map_or("?".to_string(), |&v| p.place_name(v))
                            ),
                            None => {
                                let nb = scene.graph.neighbours(p.path[t]);
                                match nb.get(s.action) {
                                    Some(&(v, _)) => format!("the way to {}", p.place_name(v)),
                                    None => format!("direction {}", s.action + 1),
                                }
                            }
                        };
                        let probs: Vec<String> =
                            s.probs.iter().map(|q| format!("{q:.2}")).collect();
                        format!(
                            "step {}/{} at {here}: took {chosen}; policy [{}], entropy {:.2} nats{}",
                            t + 1,
                            p.path.len(),
                            probs.join(" "),
                            s.entropy,
                            if Some(t) == uncertain {
                                " — uncertainty zone (highest entropy)"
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

/// The panorama at `step` of the episode shown at event `seq`, as PNG.
pub async fn panorama_show(
    State(state): State<Shared>,
    Path((name, seq, step)): Path<(String, u64, usize)>,
) -> Result<Response, ApiError> {
    let live = live(&state, &name).await?;
    let view = live.snapshot().view;
    let world = Arc::clone(live.world());
    let png = blocking(move || {
        let p = view
            .pending
            .as_ref()
            .filter(|p| p.episode.seq == seq)
            .ok_or_else(|| {
                ApiError::new(StatusCode::NOT_FOUND, "that episode is no longer pending")
            })?;
        let (Some(&vp), Some(&heading)) = (p.path.get(step), p.headings.get(step)) else {
            return Err(ApiError::new(StatusCode::NOT_FOUND, "no such step"));
        };
        let scene = &world.scenes[p.scene];
        let pano = observe(scene, vp, heading);
        let opts = PanoramaOptions {
            marker_labels: p.marker_labels(scene, step),
            backdrop: world.skybox(scene, vp),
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
