//! What can go wrong with a session, each case naming the file (and line) it concerns.

use std::path::PathBuf;

use super::{EpisodeRef, SCHEMA_VERSION};
use crate::eval::EvalError;
use crate::learn::LearnError;
use crate::policy::checkpoint::CheckpointError;
use crate::world::WorldError;

#[derive(Debug, thiserror::Error)]
pub enum SessionError {
    #[error("{got} is not the pending episode ({})", pending.as_ref().map_or("none: the session is finished".to_string(), |p| p.to_string()))]
    StaleEpisode {
        pending: Option<EpisodeRef>,
        got: EpisodeRef,
    },
    #[error("undo issued at event {got}, but the session is at event {next}: refresh and retry")]
    StaleUndo { next: u64, got: u64 },
    #[error("{0} was chosen to ask a person; the predictor answers only the others")]
    ChosenToAsk(EpisodeRef),
    #[error("nothing to undo")]
    NothingToUndo,
    #[error("the session is finished: all {total} episodes are answered")]
    SessionFinished { total: usize },
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{}:{line}: {reason}", path.display())]
    Corrupt {
        path: PathBuf,
        line: usize,
        reason: String,
    },
    #[error("{}: {reason}", path.display())]
    BadFile { path: PathBuf, reason: String },
    #[error("{}: schema_version {found} is not supported (this build reads {SCHEMA_VERSION})", path.display())]
    Schema { path: PathBuf, found: u64 },
    #[error("{}: the session is open in another process ({holder}); close it there first", path.display())]
    Locked { path: PathBuf, holder: String },
    #[error("{}: a session already exists there", .0.display())]
    Exists(PathBuf),
    #[error("{}: no session there (no session.json)", .0.display())]
    NotFound(PathBuf),
    #[error(
        "invalid session name `{0}`: use 1-64 letters, digits, `-`, `_` or `.`, not starting with `.`"
    )]
    BadName(String),
    #[error("{}:{line}: event {seq} does not replay: {what}", path.display())]
    Divergence {
        path: PathBuf,
        line: usize,
        seq: u64,
        what: String,
    },
    #[error("{}:{line}: {reason}", path.display())]
    Script {
        path: PathBuf,
        line: usize,
        reason: String,
    },
    #[error("{0}")]
    BadSetting(String),
    #[error(
        "the update from the answer to {episode} would make the parameters non-finite (learning rate {lr}); it was refused and nothing changed"
    )]
    NonFinite { episode: String, lr: f32 },
    #[error(transparent)]
    Checkpoint(#[from] CheckpointError),
    /// The policy a new session was asked to start from could not be read.
    #[error(transparent)]
    BadPolicy(CheckpointError),
    #[error(transparent)]
    World(#[from] WorldError),
    #[error(transparent)]
    Learn(#[from] LearnError),
    #[error(transparent)]
    Trajectories(#[from] EvalError),
}

impl SessionError {
    /// Whether the error is the disk (or the user's quota) being full: a server answers it
    /// with 507 rather than a bare 500.
    pub fn is_disk_full(&self) -> bool {
        let io = match self {
            SessionError::Io { source, .. } => Some(source),
            SessionError::Checkpoint(CheckpointError::Io { source, .. }) => Some(source),
            _ => None,
        };
        // ENOSPC and EDQUOT on Linux.
        io.is_some_and(|e| {
            e.kind() == std::io::ErrorKind::StorageFull
                || matches!(e.raw_os_error(), Some(28 | 122))
        })
    }
}
