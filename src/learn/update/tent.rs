//! Tent, per episode: entropy minimisation of the episode's action distributions.

use crate::learn::core::LearnError;
use crate::learn::core::LearnerState;
use crate::learn::core::config::LearnerConfig;
use crate::learn::update::learner::{Learner, Signal, Step, Stepper, UpdateStats, entropy_step};

/// Tent applied per episode, as the paper does: one step of entropy minimisation of the
/// episode's action distributions (mean over its steps) after each episode.
pub struct Tent {
    grads: Vec<f32>,
    stepper: Stepper,
}

impl Tent {
    /// A fresh learner over `n` parameters.
    pub(super) fn new(config: &LearnerConfig, n: usize) -> Tent {
        Tent {
            grads: vec![0.0; n],
            stepper: Stepper::new(config.optimizer, config.lr, n),
        }
    }
}

impl Learner for Tent {
    fn update(&mut self, step: Step<'_>, _: Signal<'_>) -> UpdateStats {
        let t_len = step.rollout.actions.len();
        // Tent does not clip (its gradients are small; see `experiment methods`).
        entropy_step(
            step,
            1.0 / t_len.max(1) as f32,
            None,
            &mut self.grads,
            &mut self.stepper,
        )
    }

    fn state(&self) -> LearnerState {
        let mut s = LearnerState::new();
        self.stepper.state(&mut s);
        s
    }

    fn restore(&mut self, state: &LearnerState) -> Result<(), LearnError> {
        self.stepper.restore(state)
    }
}
