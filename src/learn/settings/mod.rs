//! Settings as a person gives them, one row each: the learner's ([`learner`]).

pub mod learner;

pub use learner::*;
