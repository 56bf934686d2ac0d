//! What every part of learning shares: the config types, the errors, the state a learner
//! carries between episodes, the optimiser, the seeded generators and the names of choices.

pub mod bounds;
pub mod config;
mod error;
pub mod names;
pub mod optim;
pub mod seeds;
mod state;

pub use error::LearnError;
pub use state::LearnerState;
pub(crate) use state::take;
