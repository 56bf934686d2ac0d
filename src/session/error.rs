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
    /// An undo or a change of an earlier label issued against an older state.
    #[error("{what} issued at event {got}, but the session is at event {next}: refresh and retry")]
    StaleUndo {
        what: &'static str,
        next: u64,
        got: u64,
    },
    #[error("{0} was chosen to ask a person; the predictor answers only the others")]
    ChosenToAsk(EpisodeRef),
    #[error("nothing to undo")]
    NothingToUndo,
    /// With `--overlap K`: this person already answered the pending episode.
    #[error("{annotator} already answered episode {episode}; waiting for {waiting} more")]
    AlreadyAnswered {
        episode: String,
        annotator: String,
        waiting: usize,
    },
    #[error("event {0} is not a person's answer in effect: only those can be changed")]
    NotAnAnswer(u64),
    #[error(
        "the predictor is still answering the episodes it was not asked about ({answered} of {total} answered); the next one for a person comes when it is done"
    )]
    PredictorBusy { answered: usize, total: usize },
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
    /// An answer's comment refused ([`super::event::validate_comment`]).
    #[error("comment: {0}")]
    BadComment(String),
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

/// A path's last part: a session's name for its folder, a file's name for a file.
fn base_name(dir: &std::path::Path) -> String {
    dir.file_name()
        .map_or_else(String::new, |n| n.to_string_lossy().into_owned())
}

/// Where a file of a session is, as a client may be told: `` `NAME`: events.jsonl `` or
/// `` `NAME`: checkpoints/00000004.safetensors ``; never the folder the sessions live in.
/// Read off the path alone: a session's files are `DIR/FILE` and `DIR/checkpoints/FILE`.
fn in_session(file: &std::path::Path) -> String {
    let name = base_name(file);
    let parent = file.parent().unwrap_or(file);
    match parent.file_name().and_then(|n| n.to_str()) {
        Some(super::store::CHECKPOINT_DIR) => format!(
            "`{}`: {}/{name}",
            base_name(parent.parent().unwrap_or(parent)),
            super::store::CHECKPOINT_DIR
        ),
        _ => format!("`{}`: {name}", base_name(parent)),
    }
}

impl SessionError {
    /// The error as a client of the server is told it: which session (and which of its
    /// files), not where the session lives on the server's disk or what its lock holds.
    pub fn public(&self) -> String {
        match self {
            SessionError::Locked { path, .. } => format!(
                "session `{}` is open in another process; close it there first",
                base_name(path.parent().unwrap_or(path))
            ),
            SessionError::Exists(p) => format!("session `{}` already exists", base_name(p)),
            SessionError::NotFound(p) => format!("no session `{}`", base_name(p)),
            SessionError::Corrupt { path, line, reason } => {
                format!("session {}:{line}: {reason}", in_session(path))
            }
            SessionError::BadFile { path, reason } => {
                format!("session {}: {reason}", in_session(path))
            }
            SessionError::Schema { path, found } => format!(
                "session {}: schema_version {found} is not supported (this build reads {SCHEMA_VERSION})",
                in_session(path)
            ),
            SessionError::Divergence {
                path,
                line,
                seq,
                what,
            } => format!(
                "session {}:{line}: event {seq} does not replay: {what}",
                in_session(path)
            ),
            SessionError::Io { path, .. } => {
                format!(
                    "session {}: the file could not be read or written",
                    in_session(path)
                )
            }
            SessionError::Checkpoint(_) | SessionError::BadPolicy(_) => {
                "a checkpoint could not be read".to_string()
            }
            other => other.to_string(),
        }
    }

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
