//! What the learner remembers per house (beyond the paper): the labelled episodes, what
//! people said where ([`labels`], `--memory on`), and the house as a map, what the agent
//! saw where ([`map`], `--map on`).

pub mod labels;
pub mod map;
mod walked;

pub use labels::*;
pub use map::Map;
