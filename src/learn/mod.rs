//! Learning: the test-time learners (FeedTTA with SGR/GD/GS, Tent, FSTTA, the dense-reward
//! baseline) behind one trait, the online runner they share with sessions, imitation
//! pretraining of the base policy, and the paper's experiments.

pub mod adapt;
pub mod agreement;
mod atena;
pub mod base;
pub mod config;
pub mod curves;
mod dense;
pub mod experiment;
mod feedtta;
mod fstta;
pub mod health;
pub mod learner;
pub mod memory;
pub mod names;
pub mod online;
pub mod optim;
pub mod predictor;
pub mod pretrain;
pub mod query;
pub mod reuse;
pub mod seeds;
pub mod settings;
pub mod sgr;
mod sim_team;
pub mod team;
mod tent;

pub use atena::Atena;
pub use config::{
    FsttaConfig, LearnerConfig, MAX_ABS_ALPHA, MAX_CLIP, MAX_LR, Method, Optimizer, parse_baseline,
};
pub use dense::DenseReinforce;
pub use feedtta::FeedTta;
pub use fstta::Fstta;
pub use learner::{DenseReward, Frozen, Learner, Replayed, Signal, UpdateStats};
pub use predictor::{Predictor, PredictorQuality};
pub use query::{LabelConfig, Query, SelfLabel};
pub use settings::{Kind as SettingKind, LEARNER_SETTINGS, LearnerSettings, Setting};
pub use sgr::{RegConfig, RegKind};
pub use tent::Tent;

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum LearnError {
    #[error("unknown method `{0}` (expected one of {names})", names = Method::NAMES.join(", "))]
    UnknownMethod(String),
    #[error("unknown regulariser `{0}` (expected one of {names})", names = RegKind::NAMES.join(", "))]
    UnknownReg(String),
    #[error("invalid learning rate {0}: must lie in (0, {MAX_LR}]")]
    InvalidLearningRate(f32),
    #[error("invalid discount gamma {0}: must lie in (0, 1]")]
    InvalidGamma(f32),
    #[error("invalid reversion rate p = {0}: must lie in (0, 1)")]
    InvalidP(f32),
    #[error("{reg} needs alpha {need}, not {alpha}")]
    AlphaSign {
        reg: &'static str,
        need: &'static str,
        alpha: f32,
    },
    #[error(
        "alpha = {alpha} with p = {p} makes the rescaling 1/(alpha*p + 1 - p) undefined or negative"
    )]
    UndefinedRescaling { p: f32, alpha: f32 },
    #[error("unknown setting `{0}`")]
    UnknownSetting(String),
    #[error("{name} `{value}`: {reason}")]
    BadSetting {
        name: String,
        value: String,
        reason: String,
    },
    #[error("invalid baseline `{0}` (expected ema:DECAY with DECAY in [0, 1), or none)")]
    BadBaseline(String),
    #[error("invalid fail weight {0}: must lie in [0, 1]")]
    BadFailWeight(f32),
    #[error("invalid gradient clip {0}: must lie in (0, {MAX_CLIP}] (0 turns clipping off)")]
    BadClip(f32),
    #[error(
        "invalid reversion magnitude alpha = {0}: must lie in [-{MAX_ABS_ALPHA}, {MAX_ABS_ALPHA}]"
    )]
    InvalidAlpha(f32),
    #[error("unknown optimiser `{0}` (expected sgd or adam)")]
    UnknownOptimizer(String),
    #[error("{0}")]
    BadLabels(String),
    #[error("learner state: {0}")]
    BadState(String),
}

/// What a learner carries from one episode to the next (optimiser moments, the reward
/// baseline, FSTTA's buffers) as named f32 vectors, so a session can keep it for undo and
/// checkpoint it to disk. Scratch buffers are not state.
pub type LearnerState = std::collections::BTreeMap<String, Vec<f32>>;

/// The vector `name` of `state`, checked against the expected length.
pub(crate) fn take(
    state: &LearnerState,
    name: &str,
    len: Option<usize>,
) -> Result<Vec<f32>, LearnError> {
    let v = state
        .get(name)
        .ok_or_else(|| LearnError::BadState(format!("`{name}` is missing")))?;
    match len {
        Some(n) if v.len() != n => Err(LearnError::BadState(format!(
            "`{name}` has {} values, expected {n}",
            v.len()
        ))),
        _ => Ok(v.clone()),
    }
}

use crate::metrics::{EpisodeScore, score_episode};
use crate::policy::Model;
use crate::policy::agent::{Agent, Rollout, RolloutMode};
use crate::world::{Goal, Split, TaskRef, World};

/// One scored rollout.
#[derive(Debug, Clone)]
pub struct Scored {
    pub task: TaskRef,
    pub rollout: Rollout,
    pub score: EpisodeScore,
}

/// Rolls out `params` on `tasks` of `split` and scores each against the ground truth (the
/// metrics read goals; the agent does not).
pub fn evaluate(
    agent: &mut Agent,
    params: &[f32],
    world: &World,
    split: Split,
    tasks: &[TaskRef],
    mode: RolloutMode,
    rng: &mut impl rand::Rng,
) -> Vec<Scored> {
    tasks
        .iter()
        .map(|&task| {
            let (ep, scene) = world.episode(split, task);
            let rollout = agent.rollout(params, scene, ep, task.instruction, mode, rng, None);
            let score = score_episode(scene, ep, &rollout.path, rollout.predicted_object);
            Scored {
                task,
                rollout,
                score,
            }
        })
        .collect()
}

/// The object the episode asks for, if any (ground truth: for labels and metrics only).
pub fn target_object(world: &World, split: Split, task: TaskRef) -> Option<usize> {
    match world.episode(split, task).0.goal {
        Goal::Object { object, .. } => Some(object),
        Goal::Viewpoint => None,
    }
}

/// The learner `config` describes, over `model`'s parameters.
pub fn build(config: &LearnerConfig, model: &Model) -> Box<dyn Learner> {
    let n = model.num_params();
    match config.method {
        Method::None => Box::new(Frozen),
        Method::Feedtta => Box::new(FeedTta::new(config, n)),
        Method::Dense => Box::new(DenseReinforce::new(config, n)),
        Method::Tent => Box::new(Tent::new(config, n)),
        Method::Fstta => Box::new(Fstta::new(config, model)),
        Method::Atena => Box::new(Atena::new(config, n)),
    }
}
