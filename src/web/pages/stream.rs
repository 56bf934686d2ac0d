//! The live refresh: one Server-Sent Event per change of a session, for every open page.

use std::convert::Infallible;
use std::sync::Arc;

use axum::extract::{Path, State};
use axum::http::StatusCode;
use axum::response::sse::{Event as SseEvent, KeepAlive, Sse};
use futures_util::Stream;
use serde_json::json;

use crate::web::{ApiError, Shared, blocking};

/// Server-Sent Events: one `update` event with the session's progress whenever it changes
/// (an answer from any tab, an undo), so every open page refreshes itself.
pub async fn events_stream(
    State(state): State<Shared>,
    Path(name): Path<String>,
) -> Result<Sse<impl Stream<Item = Result<SseEvent, Infallible>>>, ApiError> {
    // A bounded number of streams, so they cannot take every connection the server has.
    let guard = crate::web::StreamGuard::take(&state).ok_or_else(|| {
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
