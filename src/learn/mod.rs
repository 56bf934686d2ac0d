//! Learning, by concern:
//! - [`core`]: the config types, errors, learner state, optimiser, seeds and names;
//! - [`update`]: the test-time learners (FeedTTA with SGR/GD/GS, Tent, FSTTA, ATENA, the
//!   dense-reward baseline) behind one trait;
//! - [`labels`]: which episodes are asked, the predictor, the team, agreement, health;
//! - [`memory`]: what the learner remembers per house;
//! - [`run`]: the online runner sessions and `adapt` share, and the curves;
//! - [`base`]: the base policy and its imitation pretraining;
//! - [`experiment`]: the paper's experiments;
//! - [`settings`]: the settings a person gives, one row each.
//!
//! The old flat paths (`learn::adapt`, `learn::team`, …) are re-exported below, so callers
//! outside learn/ did not change.

pub mod base;
pub mod core;
pub mod experiment;
pub mod labels;
pub mod memory;
pub mod run;
pub mod settings;
pub mod update;

pub use self::core::config::{
    FsttaConfig, LearnerConfig, MAX_ABS_ALPHA, MAX_CLIP, MAX_LR, Method, Optimizer, parse_baseline,
};
pub use self::core::{LearnError, LearnerState, config, names, optim, seeds};
pub use base::pretrain;
pub use labels::predictor::{Predictor, PredictorQuality};
pub use labels::query::{LabelConfig, Query, SelfLabel};
pub use labels::{agreement, health, predictor, query, team};
pub use run::evaluate::{Scored, evaluate, target_object};
pub use run::{adapt, curves, online};
pub use settings::{Kind as SettingKind, LEARNER_SETTINGS, LearnerSettings, Setting};
pub use update::learner::{DenseReward, Frozen, Learner, Replayed, Signal, Step, UpdateStats};
pub use update::sgr::{RegConfig, RegKind};
pub use update::{Atena, DenseReinforce, FeedTta, Fstta, Tent, build, learner, reuse, sgr};
