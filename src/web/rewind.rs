//! Steering a session's learner from the browser: a revert to an earlier event (one logged,
//! undoable event, [`Command::Revert`]), a branch into a new session from any event
//! ([`Session::branch`]), and resuming the updates the plasticity alarm froze
//! ([`Command::Resume`]); from the pages' forms or the JSON API.

use axum::Json;
use axum::extract::rejection::JsonRejection;
use axum::extract::{Form, Path, State};
use axum::http::{HeaderMap, StatusCode};
use axum::response::{IntoResponse, Redirect, Response};
use serde::Deserialize;
use serde_json::json;

use super::api::{apply, check_text, json_body};
use super::hub::HubError;
use super::pages::cookie_annotator;
use super::{ApiError, Shared, blocking};
use crate::session::{Applied, Command, Session, SessionError};

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RevertBody {
    /// The sequence number the page saw as next (a stale page is refused).
    pub seq: u64,
    /// The event whose state the session goes back to (0: the start).
    pub to: u64,
    #[serde(default)]
    pub client: Option<String>,
    #[serde(default)]
    pub annotator: Option<String>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BranchBody {
    /// How many of the session's events the branch starts with.
    pub at: usize,
    /// The new session's name.
    pub name: String,
}

async fn revert(state: &Shared, name: &str, b: RevertBody) -> Result<Applied, ApiError> {
    check_text("client", &b.client)?;
    check_text("annotator", &b.annotator)?;
    let command = Command::Revert {
        seq: b.seq,
        to: b.to,
        annotator: b.annotator.or(Some("web".into())),
    };
    Ok(apply(state, name, command, b.client).await?.1)
}

/// A new session from the first `at` events of `name`'s log; the source is only read.
async fn branch(state: &Shared, name: &str, b: BranchBody) -> Result<String, ApiError> {
    let src = state.hub.dir_of(name)?;
    let dir = state.hub.dir_of(&b.name)?;
    if !src.join(crate::session::CONFIG_FILE).exists() {
        return Err(ApiError::new(
            StatusCode::NOT_FOUND,
            format!("no session `{name}`"),
        ));
    }
    blocking(move || match Session::branch(&src, b.at, &dir) {
        // Closed at once: the hub opens it when someone asks for it.
        Ok(_) => Ok(b.name),
        Err(e @ SessionError::BadSetting(_)) => {
            Err(ApiError::new(StatusCode::BAD_REQUEST, e.public()))
        }
        Err(e) => Err(ApiError::from(HubError::Session(e))),
    })
    .await
}

pub async fn api_revert_create(
    State(state): State<Shared>,
    Path(name): Path<String>,
    body: Result<Json<RevertBody>, JsonRejection>,
) -> Result<Json<serde_json::Value>, ApiError> {
    let b = json_body(body)?;
    let a = revert(&state, &name, b).await?;
    Ok(Json(json!({
        "event": { "seq": a.event.seq, "action": a.event.action, "undone": a.event.undone,
                   "params_digest": a.event.params_digest },
        "repeated": a.repeated,
    })))
}

pub async fn api_branch_create(
    State(state): State<Shared>,
    Path(name): Path<String>,
    body: Result<Json<BranchBody>, JsonRejection>,
) -> Result<Response, ApiError> {
    let b = json_body(body)?;
    let at = b.at;
    let new = branch(&state, &name, b).await?;
    Ok((
        StatusCode::CREATED,
        Json(json!({ "session": new, "branched_from": { "session": name, "at": at } })),
    )
        .into_response())
}

#[derive(Debug, Deserialize)]
pub struct RevertForm {
    seq: u64,
    to: u64,
}

#[derive(Debug, Deserialize)]
pub struct BranchForm {
    at: usize,
    name: String,
}

/// The summary page's revert form: back to the summary, which shows the new state.
pub async fn revert_form(
    State(state): State<Shared>,
    Path(name): Path<String>,
    headers: HeaderMap,
    Form(f): Form<RevertForm>,
) -> Result<Response, ApiError> {
    let body = RevertBody {
        seq: f.seq,
        to: f.to,
        client: None,
        annotator: cookie_annotator(&headers),
    };
    revert(&state, &name, body).await?;
    Ok(Redirect::to(&format!("/s/{name}/summary")).into_response())
}

/// The summary page's branch form: on to the new session.
pub async fn branch_form(
    State(state): State<Shared>,
    Path(name): Path<String>,
    Form(f): Form<BranchForm>,
) -> Result<Response, ApiError> {
    let body = BranchBody {
        at: f.at,
        name: f.name.trim().to_string(),
    };
    let new = branch(&state, &name, body).await?;
    Ok(Redirect::to(&format!("/s/{new}/summary")).into_response())
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ResumeBody {
    /// The sequence number the page saw as next.
    pub seq: u64,
    #[serde(default)]
    pub annotator: Option<String>,
}

async fn resume(state: &Shared, name: &str, b: ResumeBody) -> Result<Applied, ApiError> {
    check_text("annotator", &b.annotator)?;
    let command = Command::Resume {
        seq: b.seq,
        annotator: b.annotator.or(Some("web".into())),
    };
    Ok(apply(state, name, command, None).await?.1)
}

pub async fn api_resume_create(
    State(state): State<Shared>,
    Path(name): Path<String>,
    body: Result<Json<ResumeBody>, JsonRejection>,
) -> Result<Json<serde_json::Value>, ApiError> {
    let b = json_body(body)?;
    let a = resume(&state, &name, b).await?;
    Ok(Json(json!({
        "event": { "seq": a.event.seq, "action": a.event.action },
        "repeated": a.repeated,
    })))
}

#[derive(Debug, Deserialize)]
pub struct ResumeForm {
    seq: u64,
}

/// The session page's resume button: back to the page.
pub async fn resume_form(
    State(state): State<Shared>,
    Path(name): Path<String>,
    headers: HeaderMap,
    Form(f): Form<ResumeForm>,
) -> Result<Response, ApiError> {
    let body = ResumeBody {
        seq: f.seq,
        annotator: cookie_annotator(&headers),
    };
    resume(&state, &name, body).await?;
    Ok(Redirect::to(&format!("/s/{name}")).into_response())
}
