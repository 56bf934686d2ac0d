//! FeedTTA's learner (Eq. 2–3 and 6): REINFORCE on the binary episodic feedback.

use rand_chacha::ChaCha8Rng;

use super::LearnError;
use super::LearnerState;
use super::config::LearnerConfig;
use super::learner::{Learner, Signal, Stepper, UpdateStats};
use super::learner::{regularised_ascent, score_function_gradient};
use super::take;
use crate::policy::agent::Rollout;
use crate::policy::model::{Model, Tape};

/// FeedTTA: REINFORCE on binary episodic feedback (Eq. 2–3): the log-probability of the
/// action at step t is weighted by γ^(T−t−1)·F; the object chosen by grounding, when the
/// instruction asks for one, is the episode's last decision and weighted by F. One
/// gradient-ascent step per episode (Eq. 6), after the regulariser (Eq. 4–5).
/// No feedback, no update.
pub struct FeedTta {
    config: LearnerConfig,
    grads: Vec<f32>,
    baseline: f32,
    stepper: Stepper,
}

impl FeedTta {
    /// A fresh learner over `n` parameters.
    pub(super) fn new(config: &LearnerConfig, n: usize) -> FeedTta {
        FeedTta {
            config: config.clone(),
            grads: vec![0.0; n],
            baseline: 0.0,
            stepper: Stepper::new(config.optimizer, config.lr, n),
        }
    }
}

impl Learner for FeedTta {
    fn update(
        &mut self,
        model: &Model,
        params: &mut [f32],
        tape: &mut Tape<f32>,
        rollout: &Rollout,
        signal: Signal<'_>,
        rng: &mut ChaCha8Rng,
    ) -> UpdateStats {
        let Some(fb) = signal.feedback else {
            return UpdateStats::default();
        };
        let mut f = fb.sign();
        if let Some(decay) = self.config.baseline_decay {
            let centred = f - self.baseline;
            self.baseline = decay * self.baseline + (1.0 - decay) * f;
            f = centred;
        }
        let t_len = rollout.actions.len();
        let gamma = self.config.gamma;
        let weights: Vec<f32> = (0..t_len)
            .map(|t| gamma.powi((t_len - t - 1) as i32) * f)
            .collect();
        score_function_gradient(
            model,
            params,
            tape,
            rollout,
            &weights,
            f,
            signal.temperature,
            &mut self.grads,
        );
        regularised_ascent(
            model,
            &self.config,
            &mut self.stepper,
            params,
            &mut self.grads,
            rng,
        )
    }

    fn state(&self) -> LearnerState {
        let mut s = LearnerState::new();
        self.stepper.state(&mut s);
        s.insert("baseline".into(), vec![self.baseline]);
        s
    }

    fn restore(&mut self, state: &LearnerState) -> Result<(), LearnError> {
        self.stepper.restore(state)?;
        self.baseline = take(state, "baseline", Some(1))?[0];
        Ok(())
    }
}
