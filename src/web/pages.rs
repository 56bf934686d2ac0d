//! Page and API handlers. Pages render from a session's published [`View`] snapshot; every
//! change goes through [`crate::session::Worker::submit`], i.e. through the session's `Command`s.

use std::convert::Infallible;
use std::sync::Arc;

use askama::Template;
use axum::Json;
use axum::extract::rejection::JsonRejection;
use axum::extract::{Form, Path, Query, State};
use axum::http::{StatusCode, header};
use axum::response::sse::{Event as SseEvent, KeepAlive, Sse};
use axum::response::{Html, IntoResponse, Redirect, Response};
use futures_util::Stream;
use serde::Deserialize;
use serde_json::json;

use super::{ApiError, Shared, blocking, live, svg};
use crate::learn::tta::{LearnerConfig, Method, RegKind};
use crate::oracle::Feedback;
use crate::render::{PanoramaOptions, render_panorama};
use crate::session::{Applied, Request, View};
use crate::session::{
    Command, EpisodeRef, ExportFormat, NewSession, SessionCurves, SessionFiles, export,
};
use crate::sim::observe;
use crate::world::Split;

fn render(t: &impl Template) -> Result<Html<String>, ApiError> {
    t.render()
        .map(Html)
        .map_err(|e| ApiError::new(StatusCode::INTERNAL_SERVER_ERROR, e))
}

fn pct(x: Option<f64>) -> String {
    x.map_or("–".to_string(), |v| format!("{v:.1} %"))
}

/// One session as the index page and `GET /api/sessions` list it.
#[derive(serde::Serialize)]
struct Row {
    name: String,
    world: String,
    split: Split,
    learner: String,
    answered: usize,
    episodes: usize,
    feedback_sr: Option<f64>,
    sr: Option<f64>,
}

impl Row {
    fn feedback_sr_text(&self) -> String {
        pct(self.feedback_sr)
    }
    fn sr_text(&self) -> String {
        pct(self.sr)
    }
}

#[derive(Template)]
#[template(path = "index.html")]
struct IndexPage {
    /// A session, or why its directory could not be read.
    rows: Vec<Result<Row, String>>,
    default_world: String,
    message: Option<String>,
}

/// Every session under the sessions directory (blocking: it reads each one's files).
fn listing(
    root: &std::path::Path,
) -> Result<Vec<Result<Row, String>>, crate::session::SessionError> {
    Ok(crate::session::list(root)?
        .into_iter()
        .map(|r| {
            r.map(|files| {
                let s = files.summary();
                Row {
                    sr: s.metrics.as_ref().map(|m| m.sr),
                    name: s.name,
                    world: s.world,
                    split: s.split,
                    learner: s.learner,
                    answered: s.answered,
                    episodes: s.episodes,
                    feedback_sr: s.feedback_sr,
                }
            })
            .map_err(|e| e.to_string())
        })
        .collect())
}

/// The index's rows; an unreadable sessions directory is shown, not hidden as "no sessions".
fn rows(state: &Shared) -> Vec<Result<Row, String>> {
    listing(state.hub.root()).unwrap_or_else(|e| vec![Err(e.to_string())])
}

pub async fn index(State(state): State<Shared>) -> Result<Html<String>, ApiError> {
    let s = Arc::clone(&state);
    let rows = blocking(move || Ok(rows(&s))).await?;
    render(&IndexPage {
        rows,
        default_world: state.default_world.clone(),
        message: None,
    })
}

/// A form field or a JSON value: the API may send `"lr": 0.001` where the form sends text.
fn text_or_number<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Option<String>, D::Error> {
    let v = Option::<serde_json::Value>::deserialize(d)?;
    Ok(match v {
        None | Some(serde_json::Value::Null) => None,
        Some(serde_json::Value::String(s)) => Some(s),
        Some(other) => Some(other.to_string()),
    })
}

/// What creates a session, from the form or the API.
#[derive(Debug, Deserialize)]
pub struct CreateRequest {
    pub name: String,
    #[serde(default)]
    pub world: Option<String>,
    #[serde(default)]
    pub split: Option<String>,
    /// Policy checkpoint path on the server (default: the world's base policy).
    #[serde(default)]
    pub policy: Option<String>,
    #[serde(default)]
    pub method: Option<String>,
    #[serde(default)]
    pub reg: Option<String>,
    #[serde(default, deserialize_with = "text_or_number")]
    pub p: Option<String>,
    #[serde(default, deserialize_with = "text_or_number")]
    pub alpha: Option<String>,
    #[serde(default, deserialize_with = "text_or_number")]
    pub lr: Option<String>,
    #[serde(default, deserialize_with = "text_or_number")]
    pub episodes: Option<String>,
    #[serde(default, deserialize_with = "text_or_number")]
    pub seed: Option<String>,
}

fn field<T: std::str::FromStr>(v: &Option<String>, name: &str) -> Result<Option<T>, ApiError>
where
    T::Err: std::fmt::Display,
{
    match v.as_deref().map(str::trim).filter(|s| !s.is_empty()) {
        None => Ok(None),
        Some(s) => s
            .parse()
            .map(Some)
            .map_err(|e| ApiError::new(StatusCode::BAD_REQUEST, format!("{name} `{s}`: {e}"))),
    }
}

async fn create(state: &Shared, req: CreateRequest) -> Result<String, ApiError> {
    let world = req
        .world
        .clone()
        .filter(|w| !w.trim().is_empty())
        .unwrap_or_else(|| state.default_world.clone());
    let split: Split = field(&req.split, "split")?.unwrap_or(Split::ValUnseen);
    let mut learner = LearnerConfig::default();
    if let Some(m) = field::<Method>(&req.method, "method")? {
        learner.method = m;
    }
    if let Some(r) = field::<RegKind>(&req.reg, "reg")? {
        learner.reg.kind = r;
    }
    if let Some(p) = field(&req.p, "p")? {
        learner.reg.p = p;
    }
    if let Some(a) = field(&req.alpha, "alpha")? {
        learner.reg.alpha = a;
    }
    if let Some(lr) = field(&req.lr, "lr")? {
        learner.lr = lr;
    }
    let episodes = field(&req.episodes, "episodes")?;
    let seed = field(&req.seed, "seed")?.unwrap_or(0);
    let name = req.name.trim().to_string();
    state.hub.dir_of(&name)?;
    let s = Arc::clone(state);
    blocking(move || {
        let policy = (s.resolver)(&world, req.policy.as_deref().filter(|p| !p.is_empty()))
            .map_err(|e| ApiError::new(StatusCode::BAD_REQUEST, e))?;
        let new = NewSession {
            world,
            split,
            policy,
            learner,
            rollout: crate::learn::adapt::AdaptConfig::default().rollout,
            seed,
            episodes,
            checkpoint_every: crate::session::DEFAULT_CHECKPOINT_EVERY,
            trajectories: None,
        };
        s.hub.create(&name, &new).map_err(|e| match e {
            super::HubError::Session(
                ref inner @ (crate::session::SessionError::World(_)
                | crate::session::SessionError::Learn(_)
                | crate::session::SessionError::Checkpoint(_)),
            ) => ApiError::new(StatusCode::BAD_REQUEST, inner),
            e => e.into(),
        })?;
        Ok(name)
    })
    .await
}

pub async fn create_form(
    State(state): State<Shared>,
    Form(req): Form<CreateRequest>,
) -> Result<Response, ApiError> {
    match create(&state, req).await {
        Ok(name) => Ok(Redirect::to(&format!("/s/{name}")).into_response()),
        Err(e) => {
            let s = Arc::clone(&state);
            let rows = blocking(move || Ok(rows(&s))).await?;
            let message = e.body["error"].as_str().map(str::to_string);
            let page = render(&IndexPage {
                rows,
                default_world: state.default_world.clone(),
                message,
            })?;
            Ok((e.status, page).into_response())
        }
    }
}

/// One step of the pending episode as the page lists it.
struct StepRow {
    label: String,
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
    steps: Vec<StepRow>,
    last_step: usize,
    reveal: bool,
    goal_text: String,
    maps: String,
    sr_chart: String,
    l1_chart: String,
    feedback_sr: String,
    sr: String,
    base_sr: String,
    last_update: String,
    finished: bool,
    last_event: String,
}

fn charts(c: &SessionCurves) -> (String, String) {
    let sr = svg::chart(
        "cumulative success rate (%)",
        &[
            ("s-fb", "feedback", c.cumulative_feedback_sr.clone()),
            (
                "s-gt",
                "ground truth",
                c.cumulative_sr.iter().map(|&v| Some(v)).collect(),
            ),
            (
                "s-base",
                "base",
                c.cumulative_base_sr.iter().map(|&v| Some(v)).collect(),
            ),
        ],
        Some((0.0, 100.0)),
    );
    let l1 = svg::chart(
        "L1 magnitude of the adapted weights",
        &[(
            "s-l1",
            "weight L1",
            c.weight_l1.iter().map(|&v| Some(v)).collect(),
        )],
        None,
    );
    (sr, l1)
}

#[derive(Deserialize)]
pub struct PageQuery {
    #[serde(default)]
    reveal: Option<u8>,
}

pub async fn annotate(
    State(state): State<Shared>,
    Path(name): Path<String>,
    Query(q): Query<PageQuery>,
) -> Result<Response, ApiError> {
    let live = match live(&state, &name).await {
        Ok(l) => l,
        // A person opened this page: a line of text, not the API's JSON.
        Err(e) => {
            let text = e.body["error"].as_str().unwrap_or("error").to_string();
            return Ok((e.status, text + "\n").into_response());
        }
    };
    let view = live.snapshot().view;
    let reveal = q.reveal == Some(1);
    let world = Arc::clone(live.world());
    let (sr_chart, l1_chart) = charts(&view.curves);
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
        steps: Vec::new(),
        last_step: 0,
        reveal,
        goal_text: String::new(),
        maps: String::new(),
        sr_chart,
        l1_chart,
        feedback_sr: pct(view.feedback_sr),
        sr: pct(view.ground_truth_sr),
        base_sr: pct(view.base_sr),
        last_update: view
            .last_update_us
            .map_or("–".into(), |u| format!("{:.2} ms", u / 1e3)),
        finished: view.pending.is_none(),
        last_event: view.last_event.clone().unwrap_or_default(),
    };
    if let Some(p) = &view.pending {
        let scene = &world.scenes[p.scene];
        page.episode_id = p.episode.id.clone();
        page.scan = p.scan.clone();
        page.instruction = p.instruction.clone();
        page.last_step = p.path.len().saturating_sub(1);
        page.maps = svg::episode_maps(scene, &p.path, &p.expert, p.goal, reveal);
        page.goal_text = match &p.goal_object {
            Some(o) => format!("goal: the {o}, seen from {}", scene.viewpoints[p.goal].id),
            None => format!("goal: viewpoint {}", scene.viewpoints[p.goal].id),
        };
        let uncertain = p.uncertain_step();
        page.steps = (0..p.path.len())
            .map(|t| {
                let here = &scene.viewpoints[p.path[t]].id;
                let label = match p.steps.get(t) {
                    Some(s) => {
                        let chosen = if s.action + 1 == s.probs.len() {
                            "STOP".to_string()
                        } else {
                            format!("direction {}", s.action + 1)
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
                    None => format!("step {}/{} at {here}: end of the trajectory", t + 1, p.path.len()),
                };
                StepRow { label }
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
}

pub async fn summary(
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
        ("adapted (ground truth)".to_string(), metric(&s.metrics)),
        ("base policy".to_string(), metric(&s.base_metrics)),
    ];
    if let Some(r) = &s.rates {
        lines.push((
            "adaptation".to_string(),
            format!("ASR {}  PSR {}  CSR {}", pct(r.asr), pct(r.psr), pct(r.csr)),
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
    let (sr_chart, l1_chart) = charts(&s.curves);
    Ok(render(&SummaryPage {
        name: s.name.clone(),
        lines,
        sr_chart,
        l1_chart,
    })?
    .into_response())
}

/// The panorama at `step` of the episode shown at event `seq`, as PNG.
pub async fn panorama(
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
            tile_width: 96,
            tile_height: 72,
            centre_on_heading: true,
            highlight: p
                .steps
                .get(step)
                .map(|s| s.action)
                .filter(|&a| a < pano.candidates.len()),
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
pub async fn events(
    State(state): State<Shared>,
    Path(name): Path<String>,
) -> Result<Sse<impl Stream<Item = Result<SseEvent, Infallible>>>, ApiError> {
    let live = live(&state, &name).await?;
    let rx = live.subscribe();
    let stop = state.stopping();
    let stream = futures_util::stream::unfold((rx, stop), |(mut rx, mut stop)| async move {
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
        });
        Some((
            Ok(SseEvent::default().event("update").data(data.to_string())),
            (rx, stop),
        ))
    });
    Ok(Sse::new(stream).keep_alive(KeepAlive::default()))
}

// ---- JSON API ----

pub async fn api_list(State(state): State<Shared>) -> Result<Json<serde_json::Value>, ApiError> {
    let root = state.hub.root().to_path_buf();
    let rows = blocking(move || {
        listing(&root).map_err(|e| ApiError::new(StatusCode::INTERNAL_SERVER_ERROR, e))
    })
    .await?;
    let sessions: Vec<serde_json::Value> = rows
        .into_iter()
        .map(|r| match r {
            Ok(row) => json!(row),
            Err(e) => json!({ "error": e }),
        })
        .collect();
    Ok(Json(json!({ "sessions": sessions })))
}

fn json_body<T>(body: Result<Json<T>, JsonRejection>) -> Result<T, ApiError> {
    body.map(|Json(b)| b)
        .map_err(|e| ApiError::new(e.status(), e.body_text()))
}

pub async fn api_create(
    State(state): State<Shared>,
    body: Result<Json<CreateRequest>, JsonRejection>,
) -> Result<Response, ApiError> {
    let req = json_body(body)?;
    let name = create(&state, req).await?;
    let live = live(&state, &name).await?;
    Ok((StatusCode::CREATED, Json(state_json(&live.snapshot().view))).into_response())
}

fn state_json(view: &View) -> serde_json::Value {
    let pending = view.pending.as_ref().map(|p| {
        json!({
            "episode_id": p.episode.id,
            "seq": p.episode.seq,
            "index": p.index,
            "scan": p.scan,
            "instruction": p.instruction,
            "steps": p.path.len(),
        })
    });
    json!({
        "session": view.session,
        "world": view.world_name,
        "split": view.split,
        "learner": view.learner,
        "answered": view.progress.0,
        "episodes": view.progress.1,
        "next_seq": view.next_seq,
        "pending": pending,
        "feedback_sr": view.feedback_sr,
        "sr": view.ground_truth_sr,
        "base_sr": view.base_sr,
    })
}

pub async fn api_state(
    State(state): State<Shared>,
    Path(name): Path<String>,
) -> Result<Json<serde_json::Value>, ApiError> {
    let live = live(&state, &name).await?;
    Ok(Json(state_json(&live.snapshot().view)))
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AnswerBody {
    pub episode_id: String,
    pub seq: u64,
    /// `success` or `fail` (feedback only).
    #[serde(default)]
    pub feedback: Option<String>,
    #[serde(default)]
    pub client: Option<String>,
    #[serde(default)]
    pub annotator: Option<String>,
    #[serde(default)]
    pub revealed_goal: bool,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct UndoBody {
    pub seq: u64,
    #[serde(default)]
    pub client: Option<String>,
    #[serde(default)]
    pub annotator: Option<String>,
}

fn check_text(what: &str, v: &Option<String>) -> Result<(), ApiError> {
    match v {
        Some(s) if s.len() > 64 || s.chars().any(char::is_control) => Err(ApiError::new(
            StatusCode::BAD_REQUEST,
            format!("{what}: at most 64 printable characters"),
        )),
        _ => Ok(()),
    }
}

async fn submit(
    state: &Shared,
    name: &str,
    command: Command,
    client: Option<String>,
) -> Result<Json<serde_json::Value>, ApiError> {
    let live = live(state, name).await?;
    let Applied {
        event,
        repeated,
        warnings,
    } = live.submit(Request { command, client }).await?;
    // Problems that lost nothing (a checkpoint not written): the server's console is where
    // its operator looks.
    for w in warnings {
        eprintln!("session {name}: {w}");
    }
    let view = live.snapshot().view;
    Ok(Json(json!({
        "event": { "seq": event.seq, "action": event.action, "episode_id": event.episode_id,
                   "params_digest": event.params_digest },
        "repeated": repeated,
        "state": state_json(&view),
    })))
}

/// The episode an answer names, once its free-text fields are checked.
fn checked(b: &AnswerBody) -> Result<EpisodeRef, ApiError> {
    check_text("client", &b.client)?;
    check_text("annotator", &b.annotator)?;
    Ok(EpisodeRef {
        id: b.episode_id.clone(),
        seq: b.seq,
    })
}

/// Who answered: the annotator the request names, else "web".
fn annotator(a: Option<String>) -> Option<String> {
    a.or(Some("web".into()))
}

pub async fn api_feedback(
    State(state): State<Shared>,
    Path(name): Path<String>,
    body: Result<Json<AnswerBody>, JsonRejection>,
) -> Result<Json<serde_json::Value>, ApiError> {
    let b = json_body(body)?;
    let episode = checked(&b)?;
    let feedback = match b.feedback.as_deref() {
        Some("success") => Feedback::Success,
        Some("fail") => Feedback::Fail,
        other => {
            return Err(ApiError::new(
                StatusCode::BAD_REQUEST,
                format!(
                    "feedback must be \"success\" or \"fail\", not {}",
                    other.map_or("missing".to_string(), |o| format!("\"{o}\""))
                ),
            ));
        }
    };
    let command = Command::Feedback {
        episode,
        feedback,
        annotator: annotator(b.annotator),
        revealed_goal: b.revealed_goal,
    };
    submit(&state, &name, command, b.client).await
}

pub async fn api_skip(
    State(state): State<Shared>,
    Path(name): Path<String>,
    body: Result<Json<AnswerBody>, JsonRejection>,
) -> Result<Json<serde_json::Value>, ApiError> {
    let b = json_body(body)?;
    let episode = checked(&b)?;
    let command = Command::Skip {
        episode,
        annotator: annotator(b.annotator),
    };
    submit(&state, &name, command, b.client).await
}

pub async fn api_undo(
    State(state): State<Shared>,
    Path(name): Path<String>,
    body: Result<Json<UndoBody>, JsonRejection>,
) -> Result<Json<serde_json::Value>, ApiError> {
    let b = json_body(body)?;
    check_text("client", &b.client)?;
    check_text("annotator", &b.annotator)?;
    let command = Command::Undo {
        seq: b.seq,
        annotator: annotator(b.annotator),
    };
    submit(&state, &name, command, b.client).await
}

async fn files(state: &Shared, name: &str) -> Result<SessionFiles, ApiError> {
    let dir = state.hub.dir_of(name)?;
    let name = name.to_string();
    blocking(move || {
        if !dir.join(crate::session::CONFIG_FILE).exists() {
            return Err(ApiError::new(
                StatusCode::NOT_FOUND,
                format!("no session `{name}`"),
            ));
        }
        SessionFiles::read(&dir).map_err(|e| ApiError::new(StatusCode::INTERNAL_SERVER_ERROR, e))
    })
    .await
}

pub async fn api_metrics(
    State(state): State<Shared>,
    Path(name): Path<String>,
) -> Result<Json<serde_json::Value>, ApiError> {
    let f = files(&state, &name).await?;
    let mut s = serde_json::to_value(f.summary())
        .map_err(|e| ApiError::new(StatusCode::INTERNAL_SERVER_ERROR, e))?;
    if let Some(o) = s.as_object_mut() {
        o.remove("curves");
    }
    Ok(Json(s))
}

pub async fn api_curves(
    State(state): State<Shared>,
    Path(name): Path<String>,
) -> Result<Json<serde_json::Value>, ApiError> {
    let f = files(&state, &name).await?;
    Ok(Json(json!(f.summary().curves)))
}

#[derive(Deserialize)]
pub struct ExportQuery {
    #[serde(default)]
    format: Option<String>,
}

pub async fn api_export(
    State(state): State<Shared>,
    Path(name): Path<String>,
    Query(q): Query<ExportQuery>,
) -> Result<Response, ApiError> {
    let format: ExportFormat = q
        .format
        .as_deref()
        .unwrap_or("jsonl")
        .parse()
        .map_err(|e| ApiError::new(StatusCode::BAD_REQUEST, e))?;
    let f = files(&state, &name).await?;
    let mut out = Vec::new();
    export(&f, format, &mut out)
        .map_err(|e| ApiError::new(StatusCode::INTERNAL_SERVER_ERROR, e))?;
    let kind = match format {
        ExportFormat::Csv => "text/csv; charset=utf-8",
        _ => "application/x-ndjson",
    };
    Ok(([(header::CONTENT_TYPE, kind)], out).into_response())
}

#[cfg(test)]
mod tests {
    use super::*;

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
                }),
                Err(evil.into()),
            ],
            default_world: evil.into(),
            message: Some(evil.into()),
        };
        let html = page.render().unwrap();
        assert!(!html.contains("<script>alert"), "{html}");
        // askama writes `<` as `&#60;`; whichever entity, the text is there and inert.
        assert!(
            html.contains("script&#62;alert(1)&#60;/script")
                || html.contains("script&gt;alert(1)&lt;/script"),
            "{html}"
        );
    }
}
