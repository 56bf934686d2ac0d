//! ATENA's update (Ko et al., NeurIPS 2025, the FeedTTA authors' follow-up): mixture
//! entropy optimisation on episodic feedback.

use crate::learn::core::LearnError;
use crate::learn::core::LearnerState;
use crate::learn::core::config::LearnerConfig;
use crate::learn::update::learner::{
    Learner, Replayed, Signal, Step, Stepper, UpdateStats, entropy_step,
};
use crate::oracle::Feedback;

/// ATENA's mixture-entropy update, at this project's size: after a success the episode's
/// action distributions are sharpened (one step of entropy minimisation, mean over its
/// steps), after a failure flattened (entropy maximisation), so the policy grows confident
/// where it was right and uncertain — and therefore exploring — where it was wrong. It uses
/// no regulariser (ATENA has none), clips like FeedTTA, and with `--query entropy
/// --self-label predictor` gets ATENA's entropy-threshold questions and self-prediction
/// labels (`experiment budget` runs it so). The paper's exact weighting between the two
/// terms is not given in the issue that asked for it; equal weights, as here, are its
/// symmetric reading. A replayed label applies the same update again: the objective reads
/// the current distributions at the replayed states, so it needs no importance correction.
pub struct Atena {
    max_grad_norm: Option<f32>,
    grads: Vec<f32>,
    stepper: Stepper,
}

impl Atena {
    /// A fresh learner over `n` parameters.
    pub(super) fn new(config: &LearnerConfig, n: usize) -> Atena {
        Atena {
            max_grad_norm: config.max_grad_norm,
            grads: vec![0.0; n],
            stepper: Stepper::new(config.optimizer, config.lr, n),
        }
    }

    fn step(&mut self, step: Step<'_>, feedback: Feedback, weight: f32) -> UpdateStats {
        let t_len = step.rollout.actions.len();
        // Ascending −H sharpens (success); ascending +H flattens (failure).
        entropy_step(
            step,
            feedback.sign() * weight / t_len.max(1) as f32,
            self.max_grad_norm,
            &mut self.grads,
            &mut self.stepper,
        )
    }
}

impl Learner for Atena {
    fn update(&mut self, step: Step<'_>, signal: Signal<'_>) -> UpdateStats {
        match signal.feedback {
            Some(f) => self.step(step, f, signal.weight),
            None => UpdateStats::default(),
        }
    }

    fn replay(&mut self, step: Step<'_>, label: Replayed<'_>) -> UpdateStats {
        self.step(step, label.feedback, 1.0)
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
