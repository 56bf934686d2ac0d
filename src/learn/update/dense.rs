//! The dense-reward baseline (Table 7): REINFORCE with per-move rewards from the goal
//! distance, the one learner that gets goal information.

use crate::learn::core::LearnError;
use crate::learn::core::LearnerState;
use crate::learn::core::config::LearnerConfig;
use crate::learn::update::learner::{Learner, Reinforce, Signal, Step, UpdateStats};

/// HAMT-style dense reward (Table 7): each move is rewarded by how much it reduced the
/// shortest-path distance to the goal, and the episode's last action by +2 on success and −2
/// otherwise; REINFORCE with discounted returns G_t = Σ_k γ^k r_(t+k).
pub struct DenseReinforce {
    core: Reinforce,
}

impl DenseReinforce {
    /// A fresh learner over `n` parameters.
    pub(super) fn new(config: &LearnerConfig, n: usize) -> DenseReinforce {
        DenseReinforce {
            core: Reinforce::new(config, n),
        }
    }
}

impl Learner for DenseReinforce {
    fn update(&mut self, step: Step<'_>, signal: Signal<'_>) -> UpdateStats {
        let rollout = step.rollout;
        let Some(d) = signal.dense else {
            return UpdateStats::default();
        };
        let t_len = rollout.actions.len();
        let mut rewards = vec![0f32; t_len];
        // Decision t's reward is the progress from where it was made to where the next one
        // was (the end, for the last): one hop for the local policy, the whole walk to the
        // chosen node (or, for STOP, back to the best-scored one) for the graph policy.
        let at = |t: usize| rollout.decisions.get(t).copied().unwrap_or(t);
        let last = d.distances.len().saturating_sub(1);
        for (t, r) in rewards.iter_mut().enumerate() {
            let to = if t + 1 < t_len { at(t + 1) } else { last };
            *r = (d.distances[at(t).min(last)] - d.distances[to.min(last)]) as f32;
        }
        let terminal = if d.success { 2.0 } else { -2.0 };
        if let Some(last) = rewards.last_mut() {
            *last += terminal;
        }
        let mut returns = vec![0f32; t_len];
        let mut acc = 0.0;
        for t in (0..t_len).rev() {
            acc = rewards[t] + self.core.config.gamma * acc;
            returns[t] = acc;
        }
        self.core.step(step, &returns, terminal, signal.temperature)
    }

    fn state(&self) -> LearnerState {
        let mut s = LearnerState::new();
        self.core.state(&mut s);
        s
    }

    fn restore(&mut self, state: &LearnerState) -> Result<(), LearnError> {
        self.core.restore(state)
    }
}
