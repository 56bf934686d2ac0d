//! What a learner carries between episodes, as named vectors.

use crate::learn::core::LearnError;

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
