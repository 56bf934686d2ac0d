//! Everything a learner refuses: a setting out of bounds, an unknown name, a state that does
//! not fit.

use crate::learn::core::bounds::{MAX_ABS_ALPHA, MAX_CLIP, MAX_LR};

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum LearnError {
    /// A word that names no choice: `what` (method, regulariser), the word, and the choices.
    #[error("unknown {what} `{given}` (expected one of {expected})")]
    UnknownName {
        what: &'static str,
        given: String,
        expected: String,
    },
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
