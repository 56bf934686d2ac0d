//! The history page: a session's answers in effect, each of a person's changeable in place
//! (`POST /api/sessions/{name}/relabel`, [`crate::session::Command::Relabel`]).

use askama::Template;
use axum::extract::{Extension, Path, State};
use axum::response::{IntoResponse, Response};

use super::pages::{cookie_annotator, render};
use super::{ApiError, Caller, Shared, live};

/// One row of the history.
struct Row {
    /// The event that gave it (what a relabel names).
    seq: u64,
    /// Stream position, 1-based.
    position: usize,
    episode_id: String,
    /// The answer with its reason: `unsure (can't tell)`.
    verdict: String,
    /// What its person wrote beside it (empty: nothing).
    comment: String,
    annotator: String,
    /// The answers it can be changed to (none for the predictor's, nor for someone else's
    /// when the reader may change only their own).
    options: Vec<&'static str>,
    auto: bool,
    redone: bool,
    /// What the person judged: the episode's instruction.
    instruction: String,
    /// Waiting to be judged again: what was said of its old walk.
    stale: Option<&'static str>,
}

#[derive(Template)]
#[template(path = "history.html")]
struct HistoryPage {
    name: String,
    /// The person a key signed in (see the session page), and their role.
    signed_in: Option<String>,
    role: &'static str,
    next_seq: u64,
    rows: Vec<Row>,
    last_event: String,
}

pub async fn history_show(
    State(state): State<Shared>,
    Path(name): Path<String>,
    Extension(caller): Extension<Caller>,
    headers: axum::http::HeaderMap,
) -> Result<Response, ApiError> {
    let live = live(&state, &name).await?;
    let view = live.snapshot().view;
    let me = caller.name.clone().or_else(|| cookie_annotator(&headers));
    // An annotator may change only their own answers; a reviewer anyone's.
    let mine = |a: Option<&str>| caller.own_only().is_none_or(|me| a == Some(me.as_str()));
    let rows = view
        .history
        .iter()
        .rev()
        .map(|e| {
            let answer = e.answer();
            Row {
                seq: e.seq,
                position: e.index + 1,
                episode_id: e.episode_id.to_string(),
                verdict: e.verdict(),
                comment: e.comment.as_deref().unwrap_or_default().to_string(),
                annotator: match (e.annotator.as_deref(), me.as_deref()) {
                    (Some(a), Some(m)) if a == m => format!("{a} (you)"),
                    (a, _) => a.unwrap_or("someone").to_string(),
                },
                options: match e.auto || !mine(e.annotator.as_deref()) {
                    true => Vec::new(),
                    false => ["success", "fail", "skip"]
                        .into_iter()
                        .filter(|o| *o != answer)
                        .collect(),
                },
                auto: e.auto,
                redone: e.redone,
                instruction: e.instruction().to_string(),
                stale: e.stale().map(|f| crate::oracle::Feedback::word(Some(f))),
            }
        })
        .collect();
    Ok(render(&HistoryPage {
        name: view.session.clone(),
        signed_in: caller.name.clone(),
        role: caller.role.name(),
        next_seq: view.next_seq,
        rows,
        last_event: view.last_event.clone().unwrap_or_default(),
    })?
    .into_response())
}
