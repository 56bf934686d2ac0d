//! Reusing labels (`--replay K`): a bounded buffer of earlier labelled episodes, and the
//! importance correction that lets a policy which has moved since learn from them again.
//!
//! Each entry keeps what replaying needs and nothing the learner may not see: the episode
//! (to roll its stored actions out again under the current parameters), the actions, the
//! label, and the probabilities the policy gave its chosen actions when it acted. The
//! correction is PPO's clipped surrogate (Schulman et al. 2017) per decision: with
//! advantage `A` and ratio `r = π_now(a) / π_then(a)`, the step is weighted by `A·r` while
//! `r` has not yet moved past `1 ± ε` in the direction `A` pushes, and by 0 after. So an
//! unchanged policy (r = 1) gets exactly the REINFORCE update, a replayed label can never push
//! a decision further than `ε` beyond where the label left it, and every weight is bounded by
//! `(1 + ε)·|A|`. We chose this over plain clipped importance weights because those keep
//! pushing a decision whose probability already moved the right way, which over-fits the few
//! labels a person gives.

use std::collections::VecDeque;

use crate::learn::core::{LearnError, LearnerState, take};
use crate::oracle::Feedback;
use crate::world::TaskRef;

/// Labelled episodes kept for reuse (the oldest go first).
pub const CAPACITY: usize = 64;

/// PPO's clip range.
pub const EPSILON: f32 = 0.2;

const PREFIX: &str = "replay.";

/// One labelled episode kept for reuse.
#[derive(Debug, Clone, PartialEq)]
pub struct Entry {
    pub task: TaskRef,
    /// The stream position it was played at.
    pub index: usize,
    pub feedback: Feedback,
    pub actions: Vec<usize>,
    pub ground: Option<usize>,
    /// Probabilities (at the rollout temperature) of the chosen actions when played.
    pub probs: Vec<f32>,
    pub ground_prob: Option<f32>,
}

/// The weight of one decision with advantage `advantage` and importance ratio `ratio`
/// (the gradient of `min(r·A, clip(r, 1−ε, 1+ε)·A)` w.r.t. log π, divided by ∇ log π).
pub fn clipped_weight(advantage: f32, ratio: f32) -> f32 {
    let past = if advantage >= 0.0 {
        ratio > 1.0 + EPSILON
    } else {
        ratio < 1.0 - EPSILON
    };
    if past || !ratio.is_finite() {
        0.0
    } else {
        // PPO leaves a negative advantage's weight unbounded as the ratio grows; capping
        // the ratio there too (as dual-clip PPO does) keeps every weight within (1 + ε)·|A|.
        advantage * ratio.min(1.0 + EPSILON)
    }
}

#[derive(Debug, Clone, Default, PartialEq)]
pub struct Buffer {
    entries: VecDeque<Entry>,
}

impl Buffer {
    pub fn push(&mut self, entry: Entry) {
        if self.entries.len() == CAPACITY {
            self.entries.pop_front();
        }
        self.entries.push_back(entry);
    }

    pub fn len(&self) -> usize {
        self.entries.len()
    }

    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    pub fn get(&self, i: usize) -> Option<&Entry> {
        self.entries.get(i)
    }

    /// As learner state: per entry `[episode, instruction, index, feedback (±1), steps,
    /// ground or −1, ground probability or −1]` in `replay.meta` (indices as f32 are exact
    /// below 2^24), the actions and probabilities concatenated in `replay.actions` and
    /// `replay.probs`.
    pub fn state(&self, out: &mut LearnerState) {
        let (mut meta, mut actions, mut probs) = (Vec::new(), Vec::new(), Vec::new());
        for e in &self.entries {
            meta.extend([
                e.task.episode as f32,
                e.task.instruction as f32,
                e.index as f32,
                e.feedback.sign(),
                e.actions.len() as f32,
                e.ground.map_or(-1.0, |g| g as f32),
                e.ground_prob.unwrap_or(-1.0),
            ]);
            actions.extend(e.actions.iter().map(|&a| a as f32));
            probs.extend_from_slice(&e.probs);
        }
        out.insert(format!("{PREFIX}meta"), meta);
        out.insert(format!("{PREFIX}actions"), actions);
        out.insert(format!("{PREFIX}probs"), probs);
    }

    /// From [`Buffer::state`]; no keys (a learner without reuse, or an older checkpoint) is
    /// an empty buffer.
    pub fn restore(&mut self, state: &LearnerState) -> Result<(), LearnError> {
        self.entries.clear();
        let key = format!("{PREFIX}meta");
        if !state.contains_key(&key) {
            return Ok(());
        }
        let bad = |what: &str| LearnError::BadState(format!("replay buffer: {what}"));
        let meta = take(state, &key, None)?;
        let actions = take(state, &format!("{PREFIX}actions"), None)?;
        let probs = take(state, &format!("{PREFIX}probs"), None)?;
        if !meta.len().is_multiple_of(7) || meta.len() / 7 > CAPACITY {
            return Err(bad("malformed entry table"));
        }
        let index = |x: f32| (x >= 0.0 && x.fract() == 0.0).then_some(x as usize);
        let mut at = 0;
        for m in meta.chunks(7) {
            let n = index(m[4]).ok_or_else(|| bad("bad step count"))?;
            if at + n > actions.len() || at + n > probs.len() {
                return Err(bad("fewer actions than the entries say"));
            }
            let feedback = match m[3] {
                1.0 => Feedback::Success,
                -1.0 => Feedback::Fail,
                _ => return Err(bad("label is neither +1 nor -1")),
            };
            self.entries.push_back(Entry {
                task: TaskRef {
                    episode: index(m[0]).ok_or_else(|| bad("bad episode"))?,
                    instruction: index(m[1]).ok_or_else(|| bad("bad instruction"))?,
                },
                index: index(m[2]).ok_or_else(|| bad("bad index"))?,
                feedback,
                actions: actions[at..at + n]
                    .iter()
                    .map(|&a| index(a).ok_or_else(|| bad("bad action")))
                    .collect::<Result<_, _>>()?,
                ground: index(m[5]),
                probs: probs[at..at + n].to_vec(),
                ground_prob: (m[6] >= 0.0).then_some(m[6]),
            });
            at += n;
        }
        if at != actions.len() || at != probs.len() {
            return Err(bad("more actions than the entries say"));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};

    /// Properties over many seeded draws (advantages in ±10, ratios in [0, 100)).
    #[test]
    fn importance_correction_properties() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        for _ in 0..100_000 {
            let a: f32 = rng.random_range(-10.0..10.0);
            let r: f32 = if rng.random_bool(0.2) {
                1.0
            } else {
                rng.random_range(0.0..100.0)
            };
            let w = clipped_weight(a, r);
            // An unchanged policy gets plain REINFORCE.
            if r == 1.0 {
                assert_eq!(w, a);
            }
            // Bounded, never against the label.
            assert!(
                w.abs() <= (1.0 + EPSILON) * a.abs() + 1e-6,
                "a {a} r {r} w {w}"
            );
            assert!(w == 0.0 || w.signum() == a.signum());
            // No update once the decision moved past the clip in the label's direction.
            if (a > 0.0 && r > 1.0 + EPSILON) || (a < 0.0 && r < 1.0 - EPSILON) {
                assert_eq!(w, 0.0);
            }
        }
    }

    #[test]
    fn non_finite_ratio_gives_no_update() {
        assert_eq!(clipped_weight(1.0, f32::NAN), 0.0);
        assert_eq!(clipped_weight(-1.0, f32::INFINITY), 0.0);
    }

    #[test]
    fn state_round_trips_and_capacity_holds() {
        let mut b = Buffer::default();
        for i in 0..(CAPACITY + 5) {
            b.push(Entry {
                task: TaskRef {
                    episode: i,
                    instruction: i % 3,
                },
                index: i,
                feedback: if i % 2 == 0 {
                    Feedback::Success
                } else {
                    Feedback::Fail
                },
                actions: vec![i % 4, 1, 0],
                ground: (i % 2 == 0).then_some(2),
                probs: vec![0.5, 0.25, 0.125],
                ground_prob: (i % 2 == 0).then_some(0.75),
            });
        }
        assert_eq!(b.len(), CAPACITY);
        assert_eq!(b.get(0).unwrap().index, 5);
        let mut s = LearnerState::new();
        b.state(&mut s);
        let mut c = Buffer::default();
        c.restore(&s).unwrap();
        assert_eq!(b, c);
        s.get_mut("replay.actions").unwrap().pop();
        assert!(c.restore(&s).is_err());
    }
}
