//! What the learner remembers per house (`--memory on`; beyond the paper): the labelled
//! episodes, what people said where ([`labels`]).

pub mod labels;

pub use labels::*;
