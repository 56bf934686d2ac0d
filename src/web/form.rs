//! Creating a session from the index page's form or the JSON API: the fields, checked into
//! the [`NewSessionSettings`] every front end creates sessions from.

use std::sync::Arc;

use axum::extract::{Extension, Form, State};
use axum::http::StatusCode;
use axum::response::{IntoResponse, Redirect, Response};
use serde::Deserialize;

use super::listing::rows;
use super::pages::{IndexPage, render};
use super::{ApiError, Caller, Shared, blocking};
use crate::learn::LearnerSettings;
use crate::people::Role;
use crate::session::{NewSessionSettings, SESSION_SETTINGS, SessionSettings};

/// A form field or a JSON value: the API may send `"lr": 0.001` where the form sends text.
fn text_or_number<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Option<String>, D::Error> {
    let v = Option::<serde_json::Value>::deserialize(d)?;
    Ok(match v {
        None | Some(serde_json::Value::Null) => None,
        Some(serde_json::Value::String(s)) => Some(s),
        Some(other) => Some(other.to_string()),
    })
}

/// What creates a session, from the form or the API: its name, world, policy and whether it
/// shows the truth, and any setting of [`crate::session::SESSION_SETTINGS`] or
/// [`crate::learn::LEARNER_SETTINGS`] by name (`"seed": 3`, `"lr": 0.001` or `lr=0.001`).
#[derive(Debug, Deserialize)]
pub struct CreateRequest {
    pub name: String,
    #[serde(default)]
    pub world: Option<String>,
    /// Policy checkpoint path on the server (default: the world's base policy).
    #[serde(default)]
    pub policy: Option<String>,
    /// The form's free-text fields beside its world and policy pickers: typed, they win.
    #[serde(default)]
    pub world_text: Option<String>,
    #[serde(default)]
    pub policy_text: Option<String>,
    /// Ground truth shown while labelling: the form's checkbox sends `on`, the API `true`.
    #[serde(default, deserialize_with = "text_or_number")]
    pub show_truth: Option<String>,
    /// The settings given, by their names in the two tables.
    #[serde(flatten)]
    pub settings: std::collections::BTreeMap<String, Text>,
}

/// A value read as [`text_or_number`] reads one.
#[derive(Debug)]
pub struct Text(pub Option<String>);

impl<'de> Deserialize<'de> for Text {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Text, D::Error> {
        text_or_number(d).map(Text)
    }
}

/// The form's (or the JSON's) fields as the settings every front end creates sessions from.
fn settings(state: &Shared, req: &CreateRequest) -> Result<NewSessionSettings, ApiError> {
    let text = |v: &Option<String>| {
        v.as_deref()
            .map(str::trim)
            .filter(|s| !s.is_empty())
            .map(str::to_string)
    };
    let (mut learner, mut session) = (LearnerSettings::default(), SessionSettings::default());
    for (name, value) in &req.settings {
        let Some(text) = text(&value.0) else {
            continue;
        };
        match SESSION_SETTINGS.iter().any(|s| s.name == name) {
            true => session.set(name, &text),
            false => learner.set(name, &text),
        }
        .map_err(|e| ApiError::new(StatusCode::BAD_REQUEST, e))?;
    }
    Ok(NewSessionSettings {
        world: text(&req.world_text)
            .or_else(|| text(&req.world))
            .unwrap_or_else(|| state.default_world.clone()),
        learner,
        session,
        trajectories: None,
        show_truth: match text(&req.show_truth).as_deref() {
            None | Some("false" | "off" | "0") => false,
            Some("true" | "on" | "1") => true,
            Some(other) => {
                return Err(ApiError::new(
                    StatusCode::BAD_REQUEST,
                    format!("show_truth `{other}`: expected true or false"),
                ));
            }
        },
    })
}

/// 429: more than `--creates-per-minute` sessions made (created or branched) in a minute.
pub(super) fn too_many_creations(state: &Shared, wait: u64) -> ApiError {
    ApiError::new(
        StatusCode::TOO_MANY_REQUESTS,
        format!(
            "too many sessions created in the last minute (at most {}); try again in {wait} s",
            state.options.creates_per_minute
        ),
    )
}

pub(super) async fn create(
    state: &Shared,
    caller: &Caller,
    req: CreateRequest,
) -> Result<String, ApiError> {
    caller.require(Role::Admin, "creating a session")?;
    state
        .take_creation()
        .map_err(|wait| too_many_creations(state, wait))?;
    let settings = settings(state, &req)?;
    settings
        .check()
        .map_err(|e| ApiError::new(StatusCode::BAD_REQUEST, e))?;
    state.places.world(&settings.world)?;
    let typed = |v: &Option<String>| {
        v.as_deref()
            .map(str::trim)
            .filter(|p| !p.is_empty())
            .map(str::to_string)
    };
    let policy = match typed(&req.policy_text)
        .or_else(|| typed(&req.policy))
        .as_deref()
    {
        Some(p) => Some(state.places.policy(p)?),
        None => None,
    };
    let world = settings.world.clone();
    let name = req.name.trim().to_string();
    state.hub.dir_of(&name)?;
    let s = Arc::clone(state);
    // Dropped with this future if the client leaves while its base policy trains.
    let gone = super::GoneOnDrop(Arc::new(std::sync::atomic::AtomicBool::new(false)));
    let flag = Arc::clone(&gone.0);
    let created = blocking(move || {
        let policy = (s.resolver)(&world, policy.as_deref().and_then(|p| p.to_str()), &flag)?;
        let new = settings
            .build(policy)
            .map_err(|e| ApiError::new(StatusCode::BAD_REQUEST, e))?;
        s.hub.create(&name, &new).map_err(|e| match e {
            super::HubError::Session(
                ref inner @ (crate::session::SessionError::World(_)
                | crate::session::SessionError::Learn(_)
                | crate::session::SessionError::BadSetting(_)),
            ) => ApiError::new(StatusCode::BAD_REQUEST, inner),
            // What the checkpoint's parser said may quote the file: not for the client.
            super::HubError::Session(crate::session::SessionError::BadPolicy(ref c)) => {
                eprintln!("creating session {name}: {c}");
                ApiError::new(
                    StatusCode::BAD_REQUEST,
                    "policy: not a readable policy checkpoint",
                )
            }
            e => e.into(),
        })?;
        Ok(name)
    })
    .await;
    drop(gone);
    created
}

pub async fn sessions_create_form(
    State(state): State<Shared>,
    Extension(caller): Extension<Caller>,
    Form(req): Form<CreateRequest>,
) -> Result<Response, ApiError> {
    match create(&state, &caller, req).await {
        Ok(name) => Ok(Redirect::to(&format!("/s/{name}")).into_response()),
        Err(e) => {
            let s = Arc::clone(&state);
            let hide = caller.role == Role::Annotator;
            let message = e.body["error"].as_str().map(str::to_string);
            let page = blocking(move || Ok(IndexPage::new(&s, rows(&s, hide), message))).await?;
            let page = render(&page)?;
            Ok((e.status, page).into_response())
        }
    }
}
