//! The HTML pages: the index of sessions, the annotation page, the summary, and what they
//! load (panorama PNGs, the live-refresh event stream). Pages render from a session's
//! published [`View`] snapshot; every change goes through [`crate::session::Worker::submit`].

use std::convert::Infallible;
use std::sync::Arc;

use askama::Template;
use axum::extract::{Path, Query, State};
use axum::http::{StatusCode, header};
use axum::response::sse::{Event as SseEvent, KeepAlive, Sse};
use axum::response::{Html, IntoResponse, Response};
use futures_util::Stream;
use serde::Deserialize;
use serde_json::json;

use super::listing::{Row, files, rows};
use super::{ApiError, Shared, blocking, live, svg};
use super::{pct, truth_text};
use crate::render::describe::{InView, mark_words, names_in};
use crate::render::{PanoramaOptions, render_panorama};
use crate::session::{Ending, SessionCurves};
use crate::sim::observe;

pub(super) fn render(t: &impl Template) -> Result<Html<String>, ApiError> {
    t.render()
        .map(Html)
        .map_err(|e| ApiError::new(StatusCode::INTERNAL_SERVER_ERROR, e))
}

#[derive(Template)]
#[template(path = "index.html")]
pub(super) struct IndexPage {
    /// A session, or why its directory could not be read.
    pub(super) rows: Vec<Result<Row, String>>,
    pub(super) default_world: String,
    pub(super) message: Option<String>,
    pub(super) form: CreateForm,
}

/// The creation form's choices and defaults, made from the engine's own lists: the splits
/// ([`crate::world::Split::ALL`]) and the learner settings marked for the form in
/// [`crate::learn::LEARNER_SETTINGS`] (their choices, help and defaults), so a method or a
/// setting added there appears here by itself.
pub(super) struct CreateForm {
    pub(super) splits: Vec<&'static str>,
    pub(super) learner: Vec<FormField>,
}

/// One learner setting on the form.
pub(super) struct FormField {
    pub(super) name: &'static str,
    pub(super) label: &'static str,
    pub(super) help: String,
    /// The choices of a select; empty for a text input.
    pub(super) options: Vec<&'static str>,
    /// The input's starting value (a number's default) ...
    pub(super) value: String,
    /// ... or, without one, what leaving it empty means.
    pub(super) placeholder: String,
    /// The keyboard a phone offers: `decimal`, `numeric`, or none for text.
    pub(super) inputmode: &'static str,
}

impl Default for CreateForm {
    fn default() -> Self {
        use crate::learn::SettingKind;
        // val-unseen (what a session gets when none is chosen) first, then val-seen, train.
        let splits = crate::world::Split::ALL
            .iter()
            .rev()
            .map(|s| s.name())
            .collect();
        let learner = crate::learn::LEARNER_SETTINGS
            .iter()
            .filter(|s| s.on_form)
            .map(|s| {
                let value = s.form_value();
                FormField {
                    name: s.name,
                    label: s.label.unwrap_or(s.name),
                    help: s.describe(),
                    options: match s.kind {
                        SettingKind::Choice(list) => list.to_vec(),
                        _ => Vec::new(),
                    },
                    placeholder: match value {
                        Some(_) => String::new(),
                        None => format!("({})", s.default_text()),
                    },
                    value: value.unwrap_or_default(),
                    inputmode: match s.kind {
                        SettingKind::Number => "decimal",
                        SettingKind::Count => "numeric",
                        _ => "",
                    },
                }
            })
            .collect();
        CreateForm { splits, learner }
    }
}

impl IndexPage {
    pub(super) fn new(
        rows: Vec<Result<Row, String>>,
        default_world: String,
        message: Option<String>,
    ) -> IndexPage {
        IndexPage {
            rows,
            default_world,
            message,
            form: CreateForm::default(),
        }
    }
}

pub async fn sessions_index(State(state): State<Shared>) -> Result<Html<String>, ApiError> {
    let s = Arc::clone(&state);
    let rows = blocking(move || Ok(rows(&s))).await?;
    render(&IndexPage::new(rows, state.default_world.clone(), None))
}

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

/// What a page says where ground truth is withheld.
pub(super) const TRUTH_LATER: &str = "shown once every episode is answered (the session was \
     created without show-truth, so no chart tells an answer was wrong)";

/// The charts; without the truth and base series while ground truth is withheld.
fn charts(c: &SessionCurves, truth_hidden: bool) -> (String, String) {
    // Each legend entry carries the latest value, so the chart's reading is in words too.
    let named = |what: &str, v: &[Option<f64>]| match v.iter().rev().flatten().next() {
        Some(x) => format!("{what} {x:.1}"),
        None => what.to_string(),
    };
    let some = |v: &[f64]| v.iter().map(|&x| Some(x)).collect::<Vec<_>>();
    let mut raw: Vec<(&str, &str, Vec<Option<f64>>)> =
        vec![("s-fb", "labels", c.curves.cumulative_feedback_sr.clone())];
    if !truth_hidden {
        raw.push(("s-gt", "truth", some(&c.curves.cumulative_sr)));
        raw.push(("s-base", "base", some(&c.curves.cumulative_base_sr)));
    }
    if c.cumulative_predictor_sr.iter().any(Option::is_some) {
        raw.push(("s-pred", "predictor", c.cumulative_predictor_sr.clone()));
    }
    // The plasticity signals (with gold episodes): gold SR over the alarm's window beside
    // the base policy's on the same episodes, and how often the predictor disagreed.
    if c.gold_sr.iter().any(Option::is_some) {
        raw.push(("s-gold", "gold", c.gold_sr.clone()));
        raw.push(("s-goldbase", "gold base", c.gold_base_sr.clone()));
    }
    if c.predictor_disagreement.iter().any(Option::is_some) {
        raw.push((
            "s-dis",
            "predictor disagrees",
            c.predictor_disagreement.clone(),
        ));
    }
    let labels: Vec<String> = raw.iter().map(|(_, what, v)| named(what, v)).collect();
    let series: Vec<(&str, &str, Vec<Option<f64>>)> = raw
        .into_iter()
        .zip(&labels)
        .map(|((class, _, v), label)| (class, label.as_str(), v))
        .collect();
    let sr = crate::plot::inline("cumulative success rate (%)", &series, Some((0.0, 100.0)));
    let change = c.weight_change();
    let label = format!("{}: {}", change.title(), change.latest());
    let l1 = crate::plot::inline(
        change.title(),
        &[("s-l1", &label, some(&change.values))],
        Some(change.axis),
    );
    (sr, l1)
}

#[derive(Deserialize)]
pub struct PageQuery {
    #[serde(default)]
    reveal: Option<u8>,
}

/// The annotator name the page's script keeps in the `feedtta_annotator` cookie.
pub(super) fn cookie_annotator(headers: &axum::http::HeaderMap) -> Option<String> {
    headers
        .get_all(axum::http::header::COOKIE)
        .iter()
        .filter_map(|v| v.to_str().ok())
        .flat_map(|v| v.split(';'))
        .find_map(|c| c.trim().strip_prefix("feedtta_annotator="))
        .and_then(|v| {
            form_urlencoded::parse(format!("n={v}").as_bytes())
                .next()
                .map(|(_, n)| n.trim().to_string())
        })
        .filter(|n| !n.is_empty() && crate::session::validate_label("annotator", n).is_ok())
}

pub async fn session_show(
    State(state): State<Shared>,
    Path(name): Path<String>,
    Query(q): Query<PageQuery>,
    headers: axum::http::HeaderMap,
) -> Result<Response, ApiError> {
    let me = cookie_annotator(&headers);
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
    let (sr_chart, l1_chart) = charts(&view.curves, view.truth_hidden);
    let (answered, episodes) = view.progress;
    let mut page = SessionPage {
        name: view.session.clone(),
        world: view.world_name.clone(),
        split: view.split.to_string(),
        learner: view.learner.clone(),
        answered,
        episodes,
        next_seq: view.next_seq,
        can_undo: view.can_undo,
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
        sr: truth_text(view.truth_hidden, view.ground_truth_sr),
        base_sr: truth_text(view.truth_hidden, view.base_sr),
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
        frozen: view.health.as_ref().is_some_and(|h| h.frozen),
    };
    if let Some(p) = &view.pending {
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
        page.maps = svg::episode_maps(
            scene, &p.path, &p.expert, p.goal, reveal, &frontiers, &p.places,
        );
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

#[derive(Template)]
#[template(path = "summary.html")]
struct SummaryPage {
    name: String,
    lines: Vec<(String, String)>,
    sr_chart: String,
    l1_chart: String,
    /// The per-house learning curve, in words and drawn.
    houses: Vec<String>,
    house_chart: String,
    /// Each person as the learner weighs them.
    annotators: Vec<String>,
    /// Events logged, and the seq the next gets (what the revert form names).
    events: usize,
    next_seq: usize,
}

pub async fn summary_show(
    State(state): State<Shared>,
    Path(name): Path<String>,
) -> Result<Response, ApiError> {
    let s = files(&state, &name).await?.summary();
    let metric = |m: &Option<crate::metrics::Metrics>| {
        m.as_ref().map_or("–".to_string(), |m| {
            format!(
                "SR {:.1}  SPL {:.1}  OSR {:.1}  NE {:.2} m  TL {:.2} m{}",
                m.sr,
                m.spl,
                m.osr,
                m.ne,
                m.tl,
                m.rgs
                    .map(|r| format!("  RGS {r:.1}  RGSPL {:.1}", m.rgspl.unwrap_or(0.0)))
                    .unwrap_or_default()
            )
        })
    };
    let mut lines = vec![
        ("world".to_string(), format!("{} {}", s.world, s.split)),
        ("learner".to_string(), s.learner.clone()),
        (
            "progress".to_string(),
            format!(
                "{} / {} answered ({} labelled: {} success; {} skipped), {} events, {} undos",
                s.answered,
                s.episodes,
                s.labelled,
                s.labelled_success,
                s.skipped,
                s.events,
                s.undos
            ),
        ),
        ("feedback SR".to_string(), pct(s.feedback_sr)),
    ];
    if s.truth_hidden {
        lines.push(("ground truth".to_string(), TRUTH_LATER.to_string()));
    } else {
        lines.push(("adapted (ground truth)".to_string(), metric(&s.metrics)));
        lines.push(("base policy".to_string(), metric(&s.base_metrics)));
    }
    if let Some(r) = &s.rates {
        lines.push((
            "adaptation".to_string(),
            format!(
                "ASR {}  PSR {}  CSR {} (PSR: the base policy's failures the adapted one \
                 turned into successes; CSR: its successes kept; ASR: their mean)",
                pct(r.asr),
                pct(r.psr),
                pct(r.csr)
            ),
        ));
    }
    if let Some(a) = &s.annotator {
        let line = |x: &crate::session::Agreement| {
            format!(
                "accuracy {}, precision {}, recall {} over {} labels",
                pct(x.accuracy),
                pct(x.precision),
                pct(x.recall),
                x.labels
            )
        };
        lines.push(("annotator vs ground truth".to_string(), line(&a.overall)));
        lines.push(("  over the last 50".to_string(), line(&a.last_50)));
    }
    if let Some(h) = &s.health {
        lines.push(("plasticity".to_string(), h.line()));
    }
    if let Some(a) = &s.agreement {
        lines.push(("agreement".to_string(), a.line()));
    }
    lines.extend(
        s.predictor_lines()
            .into_iter()
            .map(|(k, v)| (k.to_string(), v)),
    );
    let (sr_chart, l1_chart) = charts(&s.curves, s.truth_hidden);
    // A line needs two points: one bin is said in words only.
    let house_chart = match s.house_curve.bins.len() {
        0 | 1 => String::new(),
        _ => s
            .house_curve
            .svg("success of the k-th episode in its house"),
    };
    Ok(render(&SummaryPage {
        name: s.name.clone(),
        lines,
        sr_chart,
        l1_chart,
        houses: s.house_lines(),
        house_chart,
        annotators: s.annotators.iter().map(|m| m.line()).collect(),
        events: s.events,
        next_seq: s.events + 1,
    })?
    .into_response())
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
            ..PanoramaOptions::page(p.taken(scene, step).filter(|_| !p.steps.is_empty()))
        };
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

/// Server-Sent Events: one `update` event with the session's progress whenever it changes
/// (an answer from any tab, an undo), so every open page refreshes itself.
pub async fn events_stream(
    State(state): State<Shared>,
    Path(name): Path<String>,
) -> Result<Sse<impl Stream<Item = Result<SseEvent, Infallible>>>, ApiError> {
    // A bounded number of streams, so they cannot take every connection the server has.
    let guard = super::StreamGuard::take(&state).ok_or_else(|| {
        ApiError::new(
            StatusCode::SERVICE_UNAVAILABLE,
            "too many live-refresh streams open; the page still works without one",
        )
    })?;
    let s = Arc::clone(&state);
    let rx = blocking(move || s.hub.watch(&name).map_err(ApiError::from)).await?;
    let stop = state.stopping();
    let stream =
        futures_util::stream::unfold((rx, stop, guard), |(mut rx, mut stop, guard)| async move {
            if *stop.borrow() {
                return None;
            }
            tokio::select! {
                changed = rx.changed() => changed.ok()?,
                _ = stop.changed() => return None,
            }
            let snap = rx.borrow_and_update().clone();
            let data = json!({
                "version": snap.version,
                "next_seq": snap.view.next_seq,
                "answered": snap.view.progress.0,
                "episodes": snap.view.progress.1,
                "predictor_busy": snap.view.predictor_busy,
            });
            Some((
                Ok(SseEvent::default().event("update").data(data.to_string())),
                (rx, stop, guard),
            ))
        });
    Ok(Sse::new(stream).keep_alive(KeepAlive::default()))
}

// ---- JSON API ----

#[cfg(test)]
mod tests {
    use super::*;
    use crate::world::Split;

    #[test]
    fn text_from_data_is_escaped_in_pages() {
        let evil = "<script>alert(1)</script>\"'&";
        let page = IndexPage {
            rows: vec![
                Ok(Row {
                    name: "s1".into(),
                    world: evil.into(),
                    split: Split::ValUnseen,
                    learner: evil.into(),
                    answered: 1,
                    episodes: 2,
                    feedback_sr: None,
                    sr: None,
                    truth_hidden: false,
                }),
                Err(evil.into()),
            ],
            default_world: evil.into(),
            message: Some(evil.into()),
            form: CreateForm::default(),
        };
        let html = page.render().unwrap();
        // Issue 25: the form lists every method of the engine's one list, atena included,
        // and a field for each learner setting the table puts on the form.
        for (_, m) in crate::learn::Method::ALL {
            assert!(html.contains(&format!("<option>{m}</option>")), "{m}");
        }
        for s in crate::learn::LEARNER_SETTINGS.iter().filter(|s| s.on_form) {
            assert!(html.contains(&format!("name=\"{}\"", s.name)), "{}", s.name);
        }
        assert!(!html.contains("<script>alert"), "{html}");
        // askama writes `<` as `&#60;`; whichever entity, the text is there and inert.
        assert!(
            html.contains("script&#62;alert(1)&#60;/script")
                || html.contains("script&gt;alert(1)&lt;/script"),
            "{html}"
        );
    }
}
