//! The navigation policy: features from the simulator, the model (frozen encoders and the
//! adaptable cross-modal part), rollouts, and checkpoints.

pub mod agent;
pub mod checkpoint;
pub mod features;
pub mod graph;
pub mod kind;
pub mod model;
pub mod ops;
pub mod recall;

pub use features::{Encoders, StepObs};
pub use model::{Model, ModelConfig, PolicyKind, Tape};
