//! The sessions as the pages and the API read them, without opening them: the index's rows
//! and one session's files.

use axum::http::StatusCode;

use super::{ApiError, Shared, blocking, pct};
use crate::session::SessionFiles;
use crate::world::Split;

/// One session as the index page and `GET /api/sessions` list it.
#[derive(serde::Serialize)]
pub(super) struct Row {
    pub(super) name: String,
    pub(super) world: String,
    pub(super) split: Split,
    pub(super) learner: String,
    pub(super) answered: usize,
    pub(super) episodes: usize,
    pub(super) feedback_sr: Option<f64>,
    pub(super) sr: Option<f64>,
    pub(super) truth_hidden: bool,
    /// Listed for an annotator, who never sees the truth.
    #[serde(skip)]
    pub(super) never: bool,
}

impl Row {
    pub(super) fn feedback_sr_text(&self) -> String {
        pct(self.feedback_sr)
    }
    pub(super) fn sr_text(&self) -> String {
        super::truth_text(self.truth_hidden, self.never, self.sr)
    }
}

/// Every session under the sessions directory (blocking: it reads each one's files), the
/// truth left out of every row when `hide_truth` (an annotator's listing).
pub(super) fn listing(
    root: &std::path::Path,
    hide_truth: bool,
) -> Result<Vec<Result<Row, String>>, crate::session::SessionError> {
    Ok(crate::session::list(root)?
        .into_iter()
        .map(|r| {
            r.map(|files| {
                let s = files.summary();
                let hidden = s.truth_hidden || hide_truth;
                Row {
                    sr: s.metrics.as_ref().map(|m| m.sr).filter(|_| !hidden),
                    truth_hidden: hidden,
                    never: hide_truth,
                    name: s.name,
                    world: s.world,
                    split: s.split,
                    learner: s.learner,
                    answered: s.answered,
                    episodes: s.episodes,
                    feedback_sr: s.feedback_sr,
                }
            })
            .map_err(|e| e.public())
        })
        .collect())
}

/// The index's rows; an unreadable sessions directory is shown, not hidden as "no sessions".
pub(super) fn rows(state: &Shared, hide_truth: bool) -> Vec<Result<Row, String>> {
    listing(state.hub.root(), hide_truth).unwrap_or_else(|e| {
        eprintln!("listing sessions: {e}");
        vec![Err("the sessions directory could not be read".to_string())]
    })
}

/// One session's files (blocking reads on a blocking task); 404 if there is none.
pub(super) async fn files(state: &Shared, name: &str) -> Result<SessionFiles, ApiError> {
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

/// A session's summary as `caller` may read it: an annotator's without the truth, with
/// their own record only (lagged) and no agreement; a reviewer's without the truth where
/// the session hides it (every summary does while a person labels, see
/// [`crate::session::Summary::hide_truth`]).
pub(super) fn summary_for(
    f: &crate::session::SessionFiles,
    caller: &super::Caller,
) -> crate::session::Summary {
    let mut s = f.summary();
    if caller.role == crate::people::Role::Annotator {
        let answers: Vec<_> = f.answers().collect();
        s.for_annotator(caller.name.as_deref(), &f.config, &answers);
    }
    s
}
