//! ATENA's update (Ko et al., NeurIPS 2025, the FeedTTA authors' follow-up): mixture
//! entropy optimisation on episodic feedback.

use rand_chacha::ChaCha8Rng;

use crate::learn::core::LearnError;
use crate::learn::core::LearnerState;
use crate::learn::core::config::LearnerConfig;
use crate::learn::update::learner::{
    Learner, Replayed, Signal, Stepper, UpdateStats, entropy_step,
};
use crate::oracle::Feedback;
use crate::policy::agent::Rollout;
use crate::policy::model::{Model, Tape};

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

    fn step(
        &mut self,
        model: &Model,
        params: &mut [f32],
        tape: &mut Tape<f32>,
        rollout: &Rollout,
        feedback: Feedback,
        weight: f32,
    ) -> UpdateStats {
        let t_len = rollout.actions.len();
        // Ascending −H sharpens (success); ascending +H flattens (failure).
        entropy_step(
            model,
            params,
            tape,
            t_len,
            feedback.sign() * weight / t_len.max(1) as f32,
            self.max_grad_norm,
            &mut self.grads,
            &mut self.stepper,
        )
    }
}

impl Learner for Atena {
    fn update(
        &mut self,
        model: &Model,
        params: &mut [f32],
        tape: &mut Tape<f32>,
        rollout: &Rollout,
        signal: Signal<'_>,
        _: &mut ChaCha8Rng,
    ) -> UpdateStats {
        match signal.feedback {
            Some(f) => self.step(model, params, tape, rollout, f, signal.weight),
            None => UpdateStats::default(),
        }
    }

    fn replay(
        &mut self,
        model: &Model,
        params: &mut [f32],
        tape: &mut Tape<f32>,
        rollout: &Rollout,
        label: Replayed<'_>,
        _: &mut ChaCha8Rng,
    ) -> UpdateStats {
        self.step(model, params, tape, rollout, label.feedback, 1.0)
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
