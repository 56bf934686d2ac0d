//! Settings as a person gives them, one row each: what a table is ([`table`]) and the
//! learner's ([`learner`]); the session's own are in `session/settings.rs`.

pub mod learner;
pub mod table;

pub use learner::*;
pub use table::{Kind, Setting, SettingValue};
