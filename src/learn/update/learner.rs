//! The trait every test-time learner implements (the frozen base policy here; FeedTTA,
//! Tent, FSTTA and the dense-reward baseline each in its file, built by
//! [`super::build`]), and what they share: the optimiser stepper, the score-function
//! gradient and the REINFORCE update.
//!
//! Every learner changes only the adaptable dimensions of the flat buffer (the cross-modal
//! part, [`Model::adaptable_mask`]), with one update per episode (batch size 1), after the
//! episode, as Algorithm 1 does. Only [`Method::Dense`] receives goal information (distances
//! to the goal along the path, Table 7's comparison); FeedTTA sees the trajectory and F.

use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::learn::core::config::{LearnerConfig, Optimizer};
use crate::learn::core::{LearnError, LearnerState};
use crate::oracle::Feedback;
use crate::policy::agent::Rollout;
use crate::policy::model::{Model, Tape};
use crate::policy::ops::softmax_inplace;

/// Applies ascent steps with the configured optimiser to the adaptable dimensions.
pub(super) struct Stepper {
    optimizer: Optimizer,
    lr: f32,
    adam: Option<crate::learn::core::optim::Adam>,
    scratch: Vec<f32>,
}

impl Stepper {
    pub(super) fn new(optimizer: Optimizer, lr: f32, n: usize) -> Self {
        Stepper {
            optimizer,
            lr,
            adam: (optimizer == Optimizer::Adam)
                .then(|| crate::learn::core::optim::Adam::new(n, lr)),
            scratch: vec![0.0; n],
        }
    }

    pub(super) fn state(&self, out: &mut LearnerState) {
        if let Some(adam) = &self.adam {
            adam.state("", out);
        }
    }

    pub(super) fn restore(&mut self, state: &LearnerState) -> Result<(), LearnError> {
        match self.adam.as_mut() {
            Some(adam) => adam.restore("", state),
            None => Ok(()),
        }
    }

    /// `params += step(g)` on the dimensions where `mask` is true.
    pub(super) fn ascend(&mut self, params: &mut [f32], g: &[f32], mask: &[bool]) {
        match (self.optimizer, self.adam.as_mut()) {
            (Optimizer::Adam, Some(adam)) => {
                // Adam minimises: hand it −g, masked so frozen dimensions see no gradient.
                for ((s, &x), &m) in self.scratch.iter_mut().zip(g).zip(mask) {
                    *s = if m { -x } else { 0.0 };
                }
                adam.step_masked(params, &self.scratch, mask);
            }
            _ => {
                for ((p, &x), &m) in params.iter_mut().zip(g).zip(mask) {
                    if m {
                        *p += self.lr * x;
                    }
                }
            }
        }
    }
}

/// Goal information for the dense-reward baseline only.
#[derive(Debug, Clone, PartialEq)]
pub struct DenseReward {
    /// Shortest-path distance to the goal at each viewpoint of the path.
    pub distances: Vec<f64>,
    pub success: bool,
}

/// What a learner gets after an episode.
#[derive(Debug, Clone, Copy)]
pub struct Signal<'a> {
    pub feedback: Option<Feedback>,
    pub dense: Option<&'a DenseReward>,
    /// Temperature the actions were drawn at (1 for greedy).
    pub temperature: f32,
    /// How far the label's annotator is trusted ([`crate::learn::labels::team`]): F is scaled by it. 1
    /// without gold episodes, so the update is the paper's.
    pub weight: f32,
}

/// An earlier label being reused, with what the policy did then.
#[derive(Debug, Clone, Copy)]
pub struct Replayed<'a> {
    pub feedback: Feedback,
    /// Probabilities of the chosen actions when the episode was played (at `temperature`).
    pub probs: &'a [f32],
    pub ground_prob: Option<f32>,
    pub temperature: f32,
}

#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct UpdateStats {
    pub updated: bool,
    /// L2 norm of the raw gradient (before regularisation).
    pub grad_norm: f32,
    /// Fraction of adaptable dimensions SGR reversed (or dropped / scaled).
    pub reversed_fraction: f32,
}

/// What one update works on: the model, the parameters it moves, the episode's forward pass
/// and the learner's generator (SGR's masks draw from it). One struct, so a learner's
/// signature says only what is its own (the signal or the reused label).
pub struct Step<'a> {
    pub model: &'a Model,
    pub params: &'a mut [f32],
    /// The episode's forward pass (for a reused label, its actions rolled out again).
    pub tape: &'a mut Tape<f32>,
    pub rollout: &'a Rollout,
    pub rng: &'a mut ChaCha8Rng,
}

pub trait Learner: Send {
    /// One update from the episode just rolled out (its forward pass is still on the tape).
    fn update(&mut self, step: Step<'_>, signal: Signal<'_>) -> UpdateStats;

    /// Another update from an earlier labelled episode (`--replay`), its stored actions
    /// rolled out again under the current parameters on the tape. Learners that cannot reuse
    /// a label leave the parameters alone (the default).
    fn replay(&mut self, _step: Step<'_>, _label: Replayed<'_>) -> UpdateStats {
        UpdateStats::default()
    }

    /// Everything [`Learner::update`] reads that an earlier update wrote.
    fn state(&self) -> LearnerState;

    /// Puts back a state taken by [`Learner::state`] from a learner of the same config.
    fn restore(&mut self, state: &LearnerState) -> Result<(), LearnError>;
}

/// The base policy, unchanged.
pub struct Frozen;
impl Learner for Frozen {
    fn update(&mut self, _: Step<'_>, _: Signal<'_>) -> UpdateStats {
        UpdateStats::default()
    }

    fn state(&self) -> LearnerState {
        LearnerState::new()
    }

    fn restore(&mut self, _: &LearnerState) -> Result<(), LearnError> {
        Ok(())
    }
}

/// Sets `tape.dlogits` to `Σ_t w_t ∇_s log π_τ(a_t | s_t)` and the grounding gradient to
/// `w_g ∇ log π_τ(g)`, then backpropagates into `grads` (zeroed first, adaptable part only).
/// `∇_s log softmax(s/τ)_a = (onehot(a) − softmax(s/τ)) / τ`.
fn score_function_gradient(
    step: &mut Step<'_>,
    weights: &[f32],
    ground_weight: f32,
    temperature: f32,
    grads: &mut [f32],
) {
    let (tape, rollout) = (&mut *step.tape, step.rollout);
    tape.zero_loss_grads();
    let mut scratch = Vec::new();
    for (t, (&a, &w)) in rollout.actions.iter().zip(weights).enumerate() {
        let off = tape.logit_offset(t);
        let n = tape.steps[t].n_opt;
        scratch.clear();
        scratch.extend(tape.logits[off..off + n].iter().map(|s| s / temperature));
        softmax_inplace(&mut scratch);
        for (j, &q) in scratch.iter().enumerate() {
            let y = if j == a { 1.0 } else { 0.0 };
            tape.dlogits[off + j] = w * (y - q) / temperature;
        }
    }
    if let Some(g) = rollout.ground_action
        && tape.grounded()
        && ground_weight != 0.0
    {
        scratch.clear();
        scratch.extend(tape.g_probs.iter().map(|p| p.max(1e-30).ln() / temperature));
        softmax_inplace(&mut scratch);
        tape.d_ground
            .extend(scratch.iter().enumerate().map(|(o, &q)| {
                let y = if o == g { 1.0 } else { 0.0 };
                ground_weight * (y - q) / temperature
            }));
    }
    grads.fill(0.0);
    step.model.backward(step.params, tape, grads, false);
}

/// The probability `softmax(s_t/τ)` gave each chosen action, from the forward pass on `tape`.
pub(crate) fn tempered_chosen(tape: &Tape<f32>, actions: &[usize], temperature: f32) -> Vec<f32> {
    let mut scratch = Vec::new();
    actions
        .iter()
        .enumerate()
        .map(|(t, &a)| {
            let off = tape.logit_offset(t);
            let n = tape.steps[t].n_opt;
            scratch.clear();
            scratch.extend(tape.logits[off..off + n].iter().map(|s| s / temperature));
            softmax_inplace(&mut scratch);
            scratch[a]
        })
        .collect()
}

/// The probability the tempered grounding distribution gave option `g`.
pub(crate) fn tempered_ground(tape: &Tape<f32>, g: usize, temperature: f32) -> Option<f32> {
    if !tape.grounded() || g >= tape.g_probs.len() {
        return None;
    }
    let mut scratch: Vec<f32> = tape
        .g_probs
        .iter()
        .map(|p| p.max(1e-30).ln() / temperature)
        .collect();
    softmax_inplace(&mut scratch);
    Some(scratch[g])
}

/// Scales `g` down to norm `max` when its norm `n` exceeds it.
pub(super) fn clip(g: &mut [f32], n: f32, max: Option<f32>) {
    if let Some(max) = max
        && n > max
    {
        let k = max / n;
        for x in g {
            *x *= k;
        }
    }
}

pub(super) fn norm(mask: &[bool], g: &[f32]) -> f32 {
    g.iter()
        .zip(mask)
        .filter(|(_, m)| **m)
        .map(|(x, _)| x * x)
        .sum::<f32>()
        .sqrt()
}

/// The update both REINFORCE learners (FeedTTA and the dense baseline) share: the
/// score-function gradient of the weighted steps, its norm, clipping, the regulariser (SGR,
/// GD or GS) and one ascent step. They differ only in the weights.
pub(super) struct Reinforce {
    pub(super) config: LearnerConfig,
    grads: Vec<f32>,
    stepper: Stepper,
}

impl Reinforce {
    pub(super) fn new(config: &LearnerConfig, n: usize) -> Reinforce {
        Reinforce {
            config: config.clone(),
            grads: vec![0.0; n],
            stepper: Stepper::new(config.optimizer, config.lr, n),
        }
    }

    /// One update: step `t`'s log-probability weighted by `weights[t]`, the grounding
    /// decision by `ground_weight`.
    pub(super) fn step(
        &mut self,
        mut step: Step<'_>,
        weights: &[f32],
        ground_weight: f32,
        temperature: f32,
    ) -> UpdateStats {
        score_function_gradient(
            &mut step,
            weights,
            ground_weight,
            temperature,
            &mut self.grads,
        );
        let mask = step.model.adaptable_mask();
        let grad_norm = norm(mask, &self.grads);
        clip(&mut self.grads, grad_norm, self.config.max_grad_norm);
        let reversed_fraction = self.config.reg.apply(&mut self.grads, mask, step.rng);
        self.stepper.ascend(step.params, &self.grads, mask);
        UpdateStats {
            updated: true,
            grad_norm,
            reversed_fraction,
        }
    }

    pub(super) fn state(&self, out: &mut LearnerState) {
        self.stepper.state(out);
    }

    pub(super) fn restore(&mut self, state: &LearnerState) -> Result<(), LearnError> {
        self.stepper.restore(state)
    }
}

/// One ascent step on `scale · Σ_t −H(π(·|s_t))` over the rollout's steps (Tent with
/// `scale = 1/T`; ATENA with `±1/T` by the label), the gradient clipped to `max_norm` first.
pub(super) fn entropy_step(
    step: Step<'_>,
    scale: f32,
    max_norm: Option<f32>,
    grads: &mut [f32],
    stepper: &mut Stepper,
) -> UpdateStats {
    neg_entropy_grad(step.tape, 0..step.rollout.actions.len(), scale);
    grads.fill(0.0);
    step.model.backward(step.params, step.tape, grads, false);
    let mask = step.model.adaptable_mask();
    let grad_norm = norm(mask, grads);
    clip(grads, grad_norm, max_norm);
    stepper.ascend(step.params, grads, mask);
    UpdateStats {
        updated: true,
        grad_norm,
        reversed_fraction: 0.0,
    }
}

/// Sets `tape.dlogits` to the gradient of `−H(π(·|s_t))` w.r.t. the scores for the steps in
/// `steps` (each scaled by `scale`): `∂(−H)/∂s_k = p_k (ln p_k + H)`.
pub(super) fn neg_entropy_grad(tape: &mut Tape<f32>, steps: std::ops::Range<usize>, scale: f32) {
    tape.zero_loss_grads();
    for t in steps {
        let off = tape.logit_offset(t);
        let n = tape.steps[t].n_opt;
        let h: f32 = -(0..n)
            .map(|j| {
                let p = tape.probs[off + j];
                if p > 0.0 { p * p.ln() } else { 0.0 }
            })
            .sum::<f32>();
        for j in 0..n {
            let p = tape.probs[off + j];
            tape.dlogits[off + j] = scale * p * (p.max(1e-30).ln() + h);
        }
    }
}
