//! session.json: what a session is (world, split, policy, learner, seeds), written once at
//! creation and read by everything that opens, replays, lists or exports it.

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use super::SessionError;
use crate::learn::tta::LearnerConfig;
use crate::policy::agent::RolloutMode;
use crate::world::Split;

/// What session.json records: everything needed to rebuild the session from its log.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SessionConfig {
    pub schema_version: u32,
    pub name: String,
    /// World spec (`synth:7`).
    pub world: String,
    pub split: Split,
    pub policy: PolicyRecord,
    pub learner: LearnerConfig,
    pub rollout: RolloutMode,
    /// The one seed every generator derives from: the stream order (as `adapt --order
    /// general` with nothing held out), each episode's rollout, and the learner.
    pub seed: u64,
    /// Stream length.
    pub episodes: usize,
    pub checkpoint_every: usize,
    pub created_ms: u64,
    pub created: String,
    /// Another agent's trajectories, labelled instead of the policy's own rollouts.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub external: Option<ExternalRecord>,
}

/// The results file an external session shows: where it came from, the copy in the session
/// directory, its digest and how many entries it has.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ExternalRecord {
    pub source: String,
    pub file: String,
    pub digest: String,
    pub entries: usize,
}

/// The session's copy of an external results file.
pub const TRAJECTORIES_FILE: &str = "trajectories.json";

/// The initial policy: where it came from, the copy in the session directory, its digest.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PolicyRecord {
    pub source: String,
    pub file: String,
    pub digest: String,
}

/// Settings of a new session.
#[derive(Debug, Clone)]
pub struct NewSession {
    pub world: String,
    pub split: Split,
    pub policy: PathBuf,
    pub learner: LearnerConfig,
    pub rollout: RolloutMode,
    pub seed: u64,
    /// Stream length cap (default: every episode of the split once).
    pub episodes: Option<usize>,
    pub checkpoint_every: usize,
    /// Label another agent's episodes from this results file (R2R submission format) instead
    /// of the policy's own; the learner is then off.
    pub trajectories: Option<PathBuf>,
}

/// Checks a session name: it becomes a directory name and a URL segment.
pub fn validate_name(name: &str) -> Result<(), SessionError> {
    let ok = !name.is_empty()
        && name.len() <= 64
        && !name.starts_with('.')
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'));
    if ok {
        Ok(())
    } else {
        Err(SessionError::BadName(name.to_string()))
    }
}
