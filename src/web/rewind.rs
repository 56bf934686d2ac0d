//! Steering a session's learner from the browser: a revert to an earlier event (one logged,
//! undoable event, [`Command::Revert`]), a branch into a new session from any event
//! ([`Session::branch`]), and resuming the updates the plasticity alarm froze
//! ([`Command::Resume`]), and withholding or applying again a person's answers
//! ([`Command::Retract`], [`Command::Reapply`]); from the pages' forms or the JSON API.
//!
//! Who may: reverting and branching are an admin's (a branch is a new session, which only
//! an admin makes), resuming, retracting and reapplying a reviewer's.

use axum::Json;
use axum::extract::rejection::JsonRejection;
use axum::extract::{Extension, Form, Path, State};
use axum::http::{HeaderMap, StatusCode};
use axum::response::{IntoResponse, Redirect, Response};
use serde::Deserialize;
use serde_json::json;

use super::api::{apply, check_text, json_body};
use super::hub::HubError;
use super::pages::cookie_annotator;
use super::{ApiError, Caller, Shared, blocking};
use crate::people::Role;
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

async fn revert(
    state: &Shared,
    caller: &Caller,
    name: &str,
    b: RevertBody,
) -> Result<Applied, ApiError> {
    caller.require(Role::Admin, "reverting a session")?;
    check_text("client", &b.client)?;
    check_text("annotator", &b.annotator)?;
    let command = Command::Revert {
        seq: b.seq,
        to: b.to,
        annotator: caller.acting(b.annotator)?,
    };
    Ok(apply(state, name, command, b.client, None).await?.1)
}

/// A new session from the first `at` events of `name`'s log; the source is only read. It
/// counts as a creation ([`super::AppState::take_creation`]), and is refused while the
/// server holds as many sessions open as it may: re-executing a long log takes a core.
async fn branch(
    state: &Shared,
    caller: &Caller,
    name: &str,
    b: BranchBody,
) -> Result<String, ApiError> {
    caller.require(Role::Admin, "branching a session")?;
    let src = state.hub.dir_of(name)?;
    let dir = state.hub.dir_of(&b.name)?;
    if !src.join(crate::session::CONFIG_FILE).exists() {
        return Err(ApiError::new(
            StatusCode::NOT_FOUND,
            format!("no session `{name}`"),
        ));
    }
    state
        .take_creation()
        .map_err(|wait| super::form::too_many_creations(state, wait))?;
    // Re-executing the log holds a session's place while it runs.
    let _place = state.hub.hold_place()?;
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
    Extension(caller): Extension<Caller>,
    Path(name): Path<String>,
    body: Result<Json<RevertBody>, JsonRejection>,
) -> Result<Json<serde_json::Value>, ApiError> {
    let b = json_body(body)?;
    let a = revert(&state, &caller, &name, b).await?;
    Ok(Json(json!({
        "event": { "seq": a.event.seq, "action": a.event.action, "undone": a.event.undone,
                   "params_digest": a.event.params_digest },
        "repeated": a.repeated,
    })))
}

pub async fn api_branch_create(
    State(state): State<Shared>,
    Extension(caller): Extension<Caller>,
    Path(name): Path<String>,
    body: Result<Json<BranchBody>, JsonRejection>,
) -> Result<Response, ApiError> {
    let b = json_body(body)?;
    let at = b.at;
    let new = branch(&state, &caller, &name, b).await?;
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
    Extension(caller): Extension<Caller>,
    Path(name): Path<String>,
    headers: HeaderMap,
    Form(f): Form<RevertForm>,
) -> Result<Response, ApiError> {
    let body = RevertBody {
        seq: f.seq,
        to: f.to,
        client: None,
        annotator: signed_in_or_cookie(&caller, &headers),
    };
    revert(&state, &caller, &name, body).await?;
    Ok(Redirect::to(&format!("/s/{name}/summary")).into_response())
}

/// The summary page's branch form: on to the new session.
pub async fn branch_form(
    State(state): State<Shared>,
    Extension(caller): Extension<Caller>,
    Path(name): Path<String>,
    Form(f): Form<BranchForm>,
) -> Result<Response, ApiError> {
    let body = BranchBody {
        at: f.at,
        name: f.name.trim().to_string(),
    };
    let new = branch(&state, &caller, &name, body).await?;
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

async fn resume(
    state: &Shared,
    caller: &Caller,
    name: &str,
    b: ResumeBody,
) -> Result<Applied, ApiError> {
    caller.require(Role::Reviewer, "resuming the updates")?;
    check_text("annotator", &b.annotator)?;
    let command = Command::Resume {
        seq: b.seq,
        annotator: caller.acting(b.annotator)?,
    };
    Ok(apply(state, name, command, None, None).await?.1)
}

pub async fn api_resume_create(
    State(state): State<Shared>,
    Extension(caller): Extension<Caller>,
    Path(name): Path<String>,
    body: Result<Json<ResumeBody>, JsonRejection>,
) -> Result<Json<serde_json::Value>, ApiError> {
    let b = json_body(body)?;
    let a = resume(&state, &caller, &name, b).await?;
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
    Extension(caller): Extension<Caller>,
    Path(name): Path<String>,
    headers: HeaderMap,
    Form(f): Form<ResumeForm>,
) -> Result<Response, ApiError> {
    let body = ResumeBody {
        seq: f.seq,
        annotator: signed_in_or_cookie(&caller, &headers),
    };
    resume(&state, &caller, &name, body).await?;
    Ok(Redirect::to(&format!("/s/{name}")).into_response())
}

/// A form's issuer: the signed-in person, else the name the page keeps in its cookie.
fn signed_in_or_cookie(caller: &Caller, headers: &HeaderMap) -> Option<String> {
    caller.name.clone().or_else(|| cookie_annotator(headers))
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RetractBody {
    /// The sequence number the page saw as next.
    pub seq: u64,
    /// Whose answers.
    pub subject: String,
    #[serde(default)]
    pub annotator: Option<String>,
}

/// Withholds (`withhold`) or applies again a person's answers: a reviewer's call.
async fn retract(
    state: &Shared,
    caller: &Caller,
    name: &str,
    b: RetractBody,
    withhold: bool,
) -> Result<Applied, ApiError> {
    let what = match withhold {
        true => "retracting a person's answers",
        false => "reapplying a person's answers",
    };
    caller.require(Role::Reviewer, what)?;
    check_text("annotator", &b.annotator)?;
    check_text("subject", &Some(b.subject.clone()))?;
    let annotator = caller.acting(b.annotator)?;
    super::api::remake_allowed(state, name)?;
    let command = match withhold {
        true => Command::Retract {
            seq: b.seq,
            subject: b.subject,
            annotator,
        },
        false => Command::Reapply {
            seq: b.seq,
            subject: b.subject,
            annotator,
        },
    };
    Ok(apply(state, name, command, None, None).await?.1)
}

async fn retract_json(
    state: Shared,
    caller: Caller,
    name: String,
    body: Result<Json<RetractBody>, JsonRejection>,
    withhold: bool,
) -> Result<Json<serde_json::Value>, ApiError> {
    let b = json_body(body)?;
    let a = retract(&state, &caller, &name, b, withhold).await?;
    Ok(Json(json!({
        "event": { "seq": a.event.seq, "action": a.event.action, "params_digest": a.event.params_digest },
        "repeated": a.repeated,
    })))
}

pub async fn api_retract_create(
    State(state): State<Shared>,
    Extension(caller): Extension<Caller>,
    Path(name): Path<String>,
    body: Result<Json<RetractBody>, JsonRejection>,
) -> Result<Json<serde_json::Value>, ApiError> {
    retract_json(state, caller, name, body, true).await
}

pub async fn api_reapply_create(
    State(state): State<Shared>,
    Extension(caller): Extension<Caller>,
    Path(name): Path<String>,
    body: Result<Json<RetractBody>, JsonRejection>,
) -> Result<Json<serde_json::Value>, ApiError> {
    retract_json(state, caller, name, body, false).await
}

#[derive(Debug, Deserialize)]
pub struct RetractForm {
    seq: u64,
    subject: String,
    /// `retract` or `reapply`.
    act: String,
}

/// The summary page's buttons beside each person: withhold or apply again their answers.
pub async fn retract_form(
    State(state): State<Shared>,
    Extension(caller): Extension<Caller>,
    Path(name): Path<String>,
    headers: HeaderMap,
    Form(f): Form<RetractForm>,
) -> Result<Response, ApiError> {
    let withhold = match f.act.as_str() {
        "retract" => true,
        "reapply" => false,
        other => {
            return Err(ApiError::new(
                StatusCode::BAD_REQUEST,
                format!("act `{other}`: expected retract or reapply"),
            ));
        }
    };
    let body = RetractBody {
        seq: f.seq,
        subject: f.subject,
        annotator: signed_in_or_cookie(&caller, &headers),
    };
    retract(&state, &caller, &name, body, withhold).await?;
    Ok(Redirect::to(&format!("/s/{name}/summary")).into_response())
}
