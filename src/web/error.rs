//! How the API reports what went wrong: a status and `{"error": ...}`, a server fault's
//! detail kept to the operator's console.

use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};
use serde_json::json;

use super::{HubError, Unresolved};
use crate::session::Refusal;

/// An error as the API reports it: a status and `{"error": ...}` (plus the pending episode
/// for a 409).
#[derive(Debug)]
pub struct ApiError {
    pub status: StatusCode,
    pub body: serde_json::Value,
}

/// What a client is told of a server fault: the detail (paths, OS errors) is for the
/// operator's console, not for whoever sent the request.
pub const SERVER_FAULT: &str = "something went wrong on the server; its console has the detail";

/// What a client is told when the server's disk is full (507).
pub const DISK_FULL: &str =
    "the server's disk is full: nothing was stored; send it again once there is space";

impl ApiError {
    /// A client error carries its message; a server fault (5xx) is logged with its detail
    /// and answered with [`SERVER_FAULT`].
    pub fn new(status: StatusCode, message: impl std::fmt::Display) -> ApiError {
        // 503 says which limit was reached (no path, no OS error): the client may wait.
        if status.is_server_error() && status != StatusCode::SERVICE_UNAVAILABLE {
            eprintln!("server error {}: {message}", status.as_u16());
            let said = match status {
                StatusCode::INSUFFICIENT_STORAGE => DISK_FULL,
                _ => SERVER_FAULT,
            };
            return ApiError {
                status,
                body: json!({ "error": said }),
            };
        }
        ApiError {
            status,
            body: json!({ "error": message.to_string() }),
        }
    }
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        (self.status, axum::Json(self.body)).into_response()
    }
}

impl From<HubError> for ApiError {
    fn from(e: HubError) -> ApiError {
        let status = match &e {
            HubError::BadName(_) => StatusCode::BAD_REQUEST,
            HubError::NotFound(_) => StatusCode::NOT_FOUND,
            HubError::TooManyOpen(_) => StatusCode::SERVICE_UNAVAILABLE,
            HubError::Session(crate::session::SessionError::Exists(_)) => StatusCode::CONFLICT,
            HubError::Session(crate::session::SessionError::Locked { .. }) => StatusCode::CONFLICT,
            HubError::Session(s) if s.is_disk_full() => StatusCode::INSUFFICIENT_STORAGE,
            _ => StatusCode::INTERNAL_SERVER_ERROR,
        };
        match &e {
            // Which session, not where it lives or what its lock holds (the console keeps
            // the detail).
            HubError::Session(s) if !status.is_server_error() => {
                eprintln!("refused: {s}");
                ApiError::new(status, s.public())
            }
            _ => ApiError::new(status, e),
        }
    }
}

impl From<Refusal> for ApiError {
    fn from(r: Refusal) -> ApiError {
        match &r {
            Refusal::Stale {
                pending, next_seq, ..
            } => ApiError {
                status: StatusCode::CONFLICT,
                body: json!({
                    "error": r.to_string(),
                    "pending": pending,
                    "next_seq": next_seq,
                }),
            },
            Refusal::Finished(_) | Refusal::NothingToUndo | Refusal::NotAnAnswer(_) => {
                ApiError::new(StatusCode::CONFLICT, &r)
            }
            Refusal::Bad(_) => ApiError::new(StatusCode::BAD_REQUEST, &r),
            Refusal::NotYours(_) => ApiError::new(StatusCode::FORBIDDEN, &r),
            Refusal::NoSpace(_) => ApiError::new(StatusCode::INSUFFICIENT_STORAGE, &r),
            // The session was reopened from its log: the page shows what happened and
            // reloads the session as it now is.
            Refusal::Recovered { said, .. } => {
                eprintln!("{r}");
                ApiError {
                    status: StatusCode::INTERNAL_SERVER_ERROR,
                    body: json!({ "error": format!("{said} {SERVER_FAULT}"), "recovered": true }),
                }
            }
            Refusal::Failed(_) | Refusal::Gone => {
                ApiError::new(StatusCode::INTERNAL_SERVER_ERROR, &r)
            }
        }
    }
}

impl From<Unresolved> for ApiError {
    fn from(u: Unresolved) -> ApiError {
        match u {
            Unresolved::Refused(m) => ApiError::new(StatusCode::BAD_REQUEST, m),
            Unresolved::Busy(m) => ApiError::new(StatusCode::SERVICE_UNAVAILABLE, m),
        }
    }
}
