//! The JSON API: sessions listed and created, a session's state, answers (feedback, skip,
//! undo), metrics, curves and exports.

use std::sync::Arc;

use axum::Json;
use axum::extract::rejection::JsonRejection;
use axum::extract::{Extension, Path, Query, State};
use axum::http::{StatusCode, header};
use axum::response::{IntoResponse, Response};
use serde::Deserialize;
use serde_json::json;

use super::form::{CreateRequest, create};
use super::listing::{files, listing, summary_for};
use super::{ApiError, Caller, Shared, blocking, live};
use crate::oracle::Feedback;
use crate::people::Role;
use crate::session::{Applied, Request, View, Worker};
use crate::session::{Command, EpisodeRef, ExportFormat, UnsureReason, export, validate_comment};

pub async fn api_sessions_list(
    State(state): State<Shared>,
    Extension(caller): Extension<Caller>,
) -> Result<Json<serde_json::Value>, ApiError> {
    let root = state.hub.root().to_path_buf();
    let hide = caller.hides_truth(false);
    let rows = blocking(move || {
        listing(&root, hide).map_err(|e| ApiError::new(StatusCode::INTERNAL_SERVER_ERROR, e))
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

pub(super) fn json_body<T>(body: Result<Json<T>, JsonRejection>) -> Result<T, ApiError> {
    body.map(|Json(b)| b)
        .map_err(|e| ApiError::new(e.status(), e.body_text()))
}

pub async fn api_sessions_create(
    State(state): State<Shared>,
    Extension(caller): Extension<Caller>,
    body: Result<Json<CreateRequest>, JsonRejection>,
) -> Result<Response, ApiError> {
    let req = json_body(body)?;
    let name = create(&state, &caller, req).await?;
    let live = live(&state, &name).await?;
    Ok((
        StatusCode::CREATED,
        Json(state_json(&live.snapshot().view, &caller)),
    )
        .into_response())
}

/// A session's state as `caller` may read it: the truth figures only where they may.
fn state_json(view: &View, caller: &Caller) -> serde_json::Value {
    let hidden = caller.hides_truth(view.truth_hidden);
    let pending = view.pending.as_ref().map(|p| {
        json!({
            "episode_id": p.episode.id,
            "seq": p.episode.seq,
            "index": p.index,
            "scan": p.scan,
            "instruction": p.instruction,
            "steps": p.path.len(),
            "memory": p.memory,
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
        // Answers whose episodes walk elsewhere since a change: a relabel of each judges
        // its new walk (the session page shows them first).
        "judge_again": view
            .judge_again()
            .map(|e| json!({
                "seq": e.seq,
                "episode_id": e.episode_id.as_ref(),
                "annotator": e.annotator.as_deref(),
                "said_of_old_walk": crate::oracle::Feedback::word(e.stale()),
            }))
            .collect::<Vec<_>>(),
        "predictor_busy": view.predictor_busy,
        "feedback_sr": view.feedback_sr,
        "sr": view.ground_truth_sr.filter(|_| !hidden),
        "base_sr": view.base_sr.filter(|_| !hidden),
        "truth_hidden": hidden,
    })
}

pub async fn api_session_show(
    State(state): State<Shared>,
    Extension(caller): Extension<Caller>,
    Path(name): Path<String>,
) -> Result<Json<serde_json::Value>, ApiError> {
    let live = live(&state, &name).await?;
    Ok(Json(state_json(&live.snapshot().view, &caller)))
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AnswerBody {
    pub episode_id: String,
    pub seq: u64,
    /// `success`, `fail` or `unsure` (feedback only).
    #[serde(default)]
    pub feedback: Option<String>,
    /// Why the answer is `unsure` (`cant_tell`, `broken_episode`, ...; `cant_tell` when
    /// absent); refused with any other answer.
    #[serde(default)]
    pub reason: Option<String>,
    /// A note beside any answer, a skip's too (at most
    /// [`crate::session::MAX_COMMENT_CHARS`] characters,
    /// one line).
    #[serde(default)]
    pub comment: Option<String>,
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

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RelabelBody {
    /// The sequence number the page saw as next.
    pub seq: u64,
    /// The event whose answer changes.
    pub target: u64,
    /// `success`, `fail` or `skip`.
    pub feedback: String,
    #[serde(default)]
    pub client: Option<String>,
    #[serde(default)]
    pub annotator: Option<String>,
}

/// A free-text field (a client id, an annotator's name), checked as every label is.
pub(super) fn check_text(what: &str, v: &Option<String>) -> Result<(), ApiError> {
    match v {
        Some(s) => crate::session::validate_label(what, s)
            .map_err(|e| ApiError::new(StatusCode::BAD_REQUEST, e)),
        None => Ok(()),
    }
}

/// Applies `command` to session `name`: what every request that changes a session goes
/// through. Its warnings go to the server's console.
pub(super) async fn apply(
    state: &Shared,
    name: &str,
    command: Command,
    client: Option<String>,
    only: Option<String>,
) -> Result<(Arc<Worker>, Applied), ApiError> {
    let live = live(state, name).await?;
    let applied = live
        .submit(Request {
            command,
            client,
            only,
        })
        .await?;
    // Problems that lost nothing (a checkpoint not written): the server's console is where
    // its operator looks.
    for w in &applied.warnings {
        eprintln!("session {name}: {w}");
    }
    Ok((live, applied))
}

async fn submit(
    state: &Shared,
    caller: &Caller,
    name: &str,
    command: Command,
    client: Option<String>,
) -> Result<Json<serde_json::Value>, ApiError> {
    let (
        live,
        Applied {
            event, repeated, ..
        },
    ) = apply(state, name, command, client, caller.own_only()).await?;
    let view = live.snapshot().view;
    Ok(Json(json!({
        "event": { "seq": event.seq, "action": event.action, "episode_id": event.episode_id,
                   "params_digest": event.params_digest, "reason": event.unsure(),
                   "comment": event.comment() },
        "repeated": repeated,
        "state": state_json(&view, caller),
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

pub async fn api_feedback_create(
    State(state): State<Shared>,
    Extension(caller): Extension<Caller>,
    Path(name): Path<String>,
    body: Result<Json<AnswerBody>, JsonRejection>,
) -> Result<Json<serde_json::Value>, ApiError> {
    let b = json_body(body)?;
    let episode = checked(&b)?;
    let comment = comment_of(&b)?;
    let bad = |m: String| ApiError::new(StatusCode::BAD_REQUEST, m);
    let feedback = match b.feedback.as_deref() {
        Some("success") => Feedback::Success,
        Some("fail") => Feedback::Fail,
        Some("unsure") => {
            let unsure = match b.reason.as_deref() {
                None => UnsureReason::CantTell,
                Some(r) => UnsureReason::parse(r).ok_or_else(|| {
                    bad(format!(
                        "reason must be one of {}, not \"{r}\"",
                        UnsureReason::words()
                    ))
                })?,
            };
            let command = Command::Skip {
                episode,
                annotator: caller.acting(b.annotator)?,
                unsure: Some(unsure),
                comment,
            };
            return submit(&state, &caller, &name, command, b.client).await;
        }
        other => {
            return Err(bad(format!(
                "feedback must be \"success\", \"fail\" or \"unsure\", not {}",
                other.map_or("missing".to_string(), |o| format!("\"{o}\""))
            )));
        }
    };
    if b.reason.is_some() {
        return Err(bad(
            "a reason goes with \"feedback\": \"unsure\" only".to_string()
        ));
    }
    // Shown by this server's page, whatever the client says.
    let revealed_goal = b.revealed_goal || state.was_revealed(&name, episode.seq);
    let command = Command::Feedback {
        episode,
        feedback,
        annotator: caller.acting(b.annotator)?,
        revealed_goal,
        comment,
    };
    submit(&state, &caller, &name, command, b.client).await
}

/// An answer's comment, checked before the session is asked (the session checks it again).
fn comment_of(b: &AnswerBody) -> Result<Option<String>, ApiError> {
    validate_comment(b.comment.as_deref()).map_err(|e| ApiError::new(StatusCode::BAD_REQUEST, e))
}

pub async fn api_skip_create(
    State(state): State<Shared>,
    Extension(caller): Extension<Caller>,
    Path(name): Path<String>,
    body: Result<Json<AnswerBody>, JsonRejection>,
) -> Result<Json<serde_json::Value>, ApiError> {
    let b = json_body(body)?;
    let episode = checked(&b)?;
    if b.reason.is_some() {
        return Err(ApiError::new(
            StatusCode::BAD_REQUEST,
            "a skip with a reason is the unsure answer: POST feedback with \"feedback\": \"unsure\"",
        ));
    }
    let comment = comment_of(&b)?;
    let command = Command::Skip {
        episode,
        annotator: caller.acting(b.annotator)?,
        unsure: None,
        comment,
    };
    submit(&state, &caller, &name, command, b.client).await
}

pub async fn api_undo_create(
    State(state): State<Shared>,
    Extension(caller): Extension<Caller>,
    Path(name): Path<String>,
    body: Result<Json<UndoBody>, JsonRejection>,
) -> Result<Json<serde_json::Value>, ApiError> {
    let b = json_body(body)?;
    check_text("client", &b.client)?;
    check_text("annotator", &b.annotator)?;
    let command = Command::Undo {
        seq: b.seq,
        annotator: caller.acting(b.annotator)?,
    };
    submit(&state, &caller, &name, command, b.client).await
}

/// 429 beyond `relabels_per_minute` changes that re-make `name`'s answers this minute.
pub(super) fn remake_allowed(state: &Shared, name: &str) -> Result<(), ApiError> {
    state.take_remake(name).map_err(|wait| {
        ApiError::new(
            StatusCode::TOO_MANY_REQUESTS,
            format!(
                "too many changes to earlier answers of `{name}` in the last minute (at most {}; each re-makes every later answer); try again in {wait} s",
                state.options.relabels_per_minute
            ),
        )
    })
}

pub async fn api_relabel_create(
    State(state): State<Shared>,
    Extension(caller): Extension<Caller>,
    Path(name): Path<String>,
    body: Result<Json<RelabelBody>, JsonRejection>,
) -> Result<Json<serde_json::Value>, ApiError> {
    let b = json_body(body)?;
    check_text("client", &b.client)?;
    check_text("annotator", &b.annotator)?;
    let feedback = match b.feedback.as_str() {
        "success" => Some(Feedback::Success),
        "fail" => Some(Feedback::Fail),
        "skip" => None,
        other => {
            return Err(ApiError::new(
                StatusCode::BAD_REQUEST,
                format!("feedback `{other}`: expected success, fail or skip"),
            ));
        }
    };
    remake_allowed(&state, &name)?;
    let command = Command::Relabel {
        seq: b.seq,
        target: b.target,
        feedback,
        annotator: caller.acting(b.annotator)?,
    };
    submit(&state, &caller, &name, command, b.client).await
}

pub async fn api_metrics_show(
    State(state): State<Shared>,
    Extension(caller): Extension<Caller>,
    Path(name): Path<String>,
) -> Result<Json<serde_json::Value>, ApiError> {
    let f = files(&state, &name).await?;
    let mut s = serde_json::to_value(summary_for(&f, &caller))
        .map_err(|e| ApiError::new(StatusCode::INTERNAL_SERVER_ERROR, e))?;
    if let Some(o) = s.as_object_mut() {
        o.remove("curves");
    }
    Ok(Json(s))
}

pub async fn api_curves_show(
    State(state): State<Shared>,
    Extension(caller): Extension<Caller>,
    Path(name): Path<String>,
) -> Result<Json<serde_json::Value>, ApiError> {
    let f = files(&state, &name).await?;
    Ok(Json(json!(summary_for(&f, &caller).curves)))
}

#[derive(Deserialize)]
pub struct ExportQuery {
    #[serde(default)]
    format: Option<String>,
}

/// A reviewer's or an admin's: an export is every person's answers. The truth and gold
/// travel with it for an admin, and for a reviewer once the session shows the truth.
pub async fn api_export_show(
    State(state): State<Shared>,
    Extension(caller): Extension<Caller>,
    Path(name): Path<String>,
    Query(q): Query<ExportQuery>,
) -> Result<Response, ApiError> {
    caller.require(Role::Reviewer, "exporting a session's labels")?;
    let format: ExportFormat = q
        .format
        .as_deref()
        .unwrap_or("jsonl")
        .parse()
        .map_err(|e| ApiError::new(StatusCode::BAD_REQUEST, e))?;
    let f = files(&state, &name).await?;
    let truth = caller.exports_truth(f.summary().truth_hidden);
    let mut out = Vec::new();
    export(&f, format, truth, &mut out)
        .map_err(|e| ApiError::new(StatusCode::INTERNAL_SERVER_ERROR, e))?;
    let (kind, ext) = match format {
        ExportFormat::Csv => ("text/csv; charset=utf-8", "csv"),
        _ => ("application/x-ndjson", "jsonl"),
    };
    // A download named after the session: `files` found it, so its name passed
    // `validate_name` (ASCII letters, digits, `-_.`), which a header keeps as it is.
    let disposition = format!("attachment; filename=\"{name}-labels.{ext}\"");
    Ok((
        [
            (header::CONTENT_TYPE, kind.to_string()),
            (header::CONTENT_DISPOSITION, disposition),
        ],
        out,
    )
        .into_response())
}
