//! FeedTTA's learner (Eq. 2–3 and 6): REINFORCE on the binary episodic feedback.

use crate::learn::core::LearnError;
use crate::learn::core::LearnerState;
use crate::learn::core::config::LearnerConfig;
use crate::learn::core::take;
use crate::learn::update::learner::{Learner, Reinforce, Replayed, Signal, Step, UpdateStats};
use crate::learn::update::learner::{tempered_chosen, tempered_ground};
use crate::learn::update::reuse::clipped_weight;

/// FeedTTA: REINFORCE on binary episodic feedback (Eq. 2–3): the log-probability of the
/// action at step t is weighted by γ^(T−t−1)·F; the object chosen by grounding, when the
/// instruction asks for one, is the episode's last decision and weighted by F. One
/// gradient-ascent step per episode (Eq. 6), after the regulariser (Eq. 4–5).
/// No feedback, no update.
pub struct FeedTta {
    core: Reinforce,
    baseline: f32,
}

impl FeedTta {
    /// A fresh learner over `n` parameters.
    pub(super) fn new(config: &LearnerConfig, n: usize) -> FeedTta {
        FeedTta {
            core: Reinforce::new(config, n),
            baseline: 0.0,
        }
    }

    /// F with a fail label's weight applied ([`LearnerConfig::fail_weight`]).
    fn weighted(&self, f: f32) -> f32 {
        match self.core.config.fail_weight {
            Some(w) if f < 0.0 => f * w,
            _ => f,
        }
    }

    /// Eq. 2's weights: `γ^(T−t−1)·f` for steps `t < T`.
    fn discounted(&self, f: f32, t_len: usize) -> impl Iterator<Item = f32> {
        let gamma = self.core.config.gamma;
        (0..t_len).map(move |t| gamma.powi((t_len - t - 1) as i32) * f)
    }
}

impl Learner for FeedTta {
    fn update(&mut self, step: Step<'_>, signal: Signal<'_>) -> UpdateStats {
        let Some(fb) = signal.feedback else {
            return UpdateStats::default();
        };
        let mut f = self.weighted(fb.sign()) * signal.weight;
        if let Some(decay) = self.core.config.baseline_decay {
            let centred = f - self.baseline;
            self.baseline = decay * self.baseline + (1.0 - decay) * f;
            f = centred;
        }
        let weights: Vec<f32> = self.discounted(f, step.rollout.actions.len()).collect();
        self.core.step(step, &weights, f, signal.temperature)
    }

    /// The label again, each decision's weight corrected by PPO's clipped ratio of its
    /// probability now to its probability then ([`clipped_weight`]); the baseline, when
    /// one is kept, centres the label but is not updated (the label was counted once).
    fn replay(&mut self, step: Step<'_>, label: Replayed<'_>) -> UpdateStats {
        let (tape, rollout) = (&*step.tape, step.rollout);
        let mut f = self.weighted(label.feedback.sign());
        if self.core.config.baseline_decay.is_some() {
            f -= self.baseline;
        }
        let now = tempered_chosen(tape, &rollout.actions, label.temperature);
        let weights: Vec<f32> = self
            .discounted(f, rollout.actions.len())
            .zip(now.iter().zip(label.probs))
            .map(|(a, (now, then))| clipped_weight(a, now / then))
            .collect();
        let ground = match (rollout.ground_action, label.ground_prob) {
            (Some(g), Some(then)) => tempered_ground(tape, g, label.temperature)
                .map_or(0.0, |now| clipped_weight(f, now / then)),
            _ => 0.0,
        };
        self.core.step(step, &weights, ground, label.temperature)
    }

    fn state(&self) -> LearnerState {
        let mut s = LearnerState::new();
        self.core.state(&mut s);
        s.insert("baseline".into(), vec![self.baseline]);
        s
    }

    fn restore(&mut self, state: &LearnerState) -> Result<(), LearnError> {
        self.core.restore(state)?;
        self.baseline = take(state, "baseline", Some(1))?[0];
        Ok(())
    }
}
