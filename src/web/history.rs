//! The history page: a session's answers in effect, each of a person's changeable in place
//! (`POST /api/sessions/{name}/relabel`, [`crate::session::Command::Relabel`]).

use askama::Template;
use axum::extract::{Path, State};
use axum::response::{IntoResponse, Response};

use super::pages::{cookie_annotator, render};
use super::{ApiError, Shared, live};

/// One row of the history.
struct Row {
    /// The event that gave it (what a relabel names).
    seq: u64,
    /// Stream position, 1-based.
    position: usize,
    episode_id: String,
    answer: &'static str,
    annotator: String,
    /// The answers it can be changed to (none for the predictor's).
    options: Vec<&'static str>,
    redone: bool,
}

#[derive(Template)]
#[template(path = "history.html")]
struct HistoryPage {
    name: String,
    next_seq: u64,
    rows: Vec<Row>,
    last_event: String,
}

pub async fn history_show(
    State(state): State<Shared>,
    Path(name): Path<String>,
    headers: axum::http::HeaderMap,
) -> Result<Response, ApiError> {
    let live = live(&state, &name).await?;
    let view = live.snapshot().view;
    let me = cookie_annotator(&headers);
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
                answer,
                annotator: match (e.annotator.as_deref(), me.as_deref()) {
                    (Some(a), Some(m)) if a == m => format!("{a} (you)"),
                    (a, _) => a.unwrap_or("someone").to_string(),
                },
                options: match e.auto {
                    true => Vec::new(),
                    false => ["success", "fail", "skip"]
                        .into_iter()
                        .filter(|o| *o != answer)
                        .collect(),
                },
                redone: e.redone,
            }
        })
        .collect();
    Ok(render(&HistoryPage {
        name: view.session.clone(),
        next_seq: view.next_seq,
        rows,
        last_event: view.last_event.clone().unwrap_or_default(),
    })?
    .into_response())
}
