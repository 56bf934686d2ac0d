//! Test-time learners behind one trait: the frozen base policy, FeedTTA with its
//! regularisers (SGR, gradient dropout, gradient scaling), Tent, FSTTA and the dense-reward
//! baseline.
//!
//! Every learner changes only the adaptable dimensions of the flat buffer (the cross-modal
//! part, [`Model::adaptable_mask`]), with one update per episode (batch size 1), after the
//! episode, as Algorithm 1 does. Only [`Method::Dense`] receives goal information (distances
//! to the goal along the path, Table 7's comparison); FeedTTA sees the trajectory and F.

use rand::RngExt;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::oracle::Feedback;
use crate::policy::agent::Rollout;
use crate::policy::model::{Model, Tape};
use crate::policy::ops::softmax_inplace;

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum LearnError {
    #[error("unknown method `{0}` (expected none, feedtta, tent, fstta or dense)")]
    UnknownMethod(String),
    #[error("unknown regulariser `{0}` (expected sgr, gd, gs or none)")]
    UnknownReg(String),
    #[error("invalid learning rate {0}: must be finite and positive")]
    InvalidLearningRate(f32),
    #[error("invalid discount gamma {0}: must lie in (0, 1]")]
    InvalidGamma(f32),
    #[error("invalid reversion rate p = {0}: must lie in (0, 1)")]
    InvalidP(f32),
    #[error("{reg} needs alpha {need}, not {alpha}")]
    AlphaSign {
        reg: &'static str,
        need: &'static str,
        alpha: f32,
    },
    #[error(
        "alpha = {alpha} with p = {p} makes the rescaling 1/(alpha*p + 1 - p) undefined or negative"
    )]
    UndefinedRescaling { p: f32, alpha: f32 },
    #[error("invalid baseline `{0}` (expected ema:DECAY with DECAY in [0, 1))")]
    BadBaseline(String),
    #[error("invalid gradient clip {0}: must be finite and positive")]
    BadClip(f32),
    #[error("unknown optimiser `{0}` (expected sgd or adam)")]
    UnknownOptimizer(String),
    #[error("learner state: {0}")]
    BadState(String),
}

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

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Method {
    None,
    Feedtta,
    Tent,
    Fstta,
    Dense,
}

impl std::str::FromStr for Method {
    type Err = LearnError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Ok(match s {
            "none" => Method::None,
            "feedtta" => Method::Feedtta,
            "tent" => Method::Tent,
            "fstta" => Method::Fstta,
            "dense" => Method::Dense,
            _ => return Err(LearnError::UnknownMethod(s.to_string())),
        })
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RegKind {
    None,
    /// Stochastic Gradient Reversion: alpha < 0.
    Sgr,
    /// Gradient dropout: alpha = 0.
    Gd,
    /// Gradient scaling: alpha > 0.
    Gs,
}

impl std::str::FromStr for RegKind {
    type Err = LearnError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Ok(match s {
            "none" => RegKind::None,
            "sgr" => RegKind::Sgr,
            "gd" => RegKind::Gd,
            "gs" => RegKind::Gs,
            _ => return Err(LearnError::UnknownReg(s.to_string())),
        })
    }
}

/// Eq. 4–5: each episode, a fresh Bernoulli(p) mask over the adaptable dimensions; masked
/// gradients are reversed (multiplied by alpha), and the result is rescaled by
/// 1/(alpha·p + 1 − p) so that the expected modified gradient equals the original.
///
/// The paper is inconsistent here: Eq. 5 as printed rescales only the unmasked part, which
/// gives E[g'] = (p·alpha + (1 − p)/(alpha·p + 1 − p))·g, not g; appendix B.1 derives the
/// rescaling for the whole modified gradient, g' = g·(alpha·b + 1 − b)/(alpha·p + 1 − p), and
/// that is what makes E[g'] = g hold. We follow B.1, the derivation the authors give for
/// their claim. At the paper's settings the two differ little (p = 0.05, alpha = −0.2: the
/// printed form's expectation is 1.0006·g), so the reported behaviour is the same.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RegConfig {
    pub kind: RegKind,
    pub p: f32,
    pub alpha: f32,
}

impl RegConfig {
    /// Validates once; the variants fix alpha's sign (GD forces alpha = 0).
    pub fn check(mut self) -> Result<RegConfig, LearnError> {
        if self.kind == RegKind::None {
            return Ok(self);
        }
        if !(self.p > 0.0 && self.p < 1.0) {
            return Err(LearnError::InvalidP(self.p));
        }
        match self.kind {
            RegKind::Sgr if self.alpha >= 0.0 || self.alpha.is_nan() => {
                return Err(LearnError::AlphaSign {
                    reg: "sgr",
                    need: "< 0",
                    alpha: self.alpha,
                });
            }
            RegKind::Gs if self.alpha <= 0.0 || self.alpha.is_nan() => {
                return Err(LearnError::AlphaSign {
                    reg: "gs",
                    need: "> 0",
                    alpha: self.alpha,
                });
            }
            RegKind::Gd => self.alpha = 0.0,
            _ => {}
        }
        if !self.alpha.is_finite() || self.alpha * self.p + 1.0 - self.p <= 0.0 {
            return Err(LearnError::UndefinedRescaling {
                p: self.p,
                alpha: self.alpha,
            });
        }
        Ok(self)
    }

    /// Modifies `grads` in place over the dimensions where `mask` is true; returns the
    /// fraction of those dimensions drawn for reversal.
    pub fn apply(&self, grads: &mut [f32], mask: &[bool], rng: &mut ChaCha8Rng) -> f32 {
        if self.kind == RegKind::None {
            return 0.0;
        }
        let keep = 1.0 / (self.alpha * self.p + 1.0 - self.p);
        let reverse = self.alpha * keep;
        let (mut drawn, mut total) = (0usize, 0usize);
        for (g, &m) in grads.iter_mut().zip(mask) {
            if !m {
                continue;
            }
            total += 1;
            if rng.random_bool(self.p as f64) {
                *g *= reverse;
                drawn += 1;
            } else {
                *g *= keep;
            }
        }
        drawn as f32 / total.max(1) as f32
    }
}

/// FSTTA's knobs (Gao et al., ICML 2024).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FsttaConfig {
    /// Steps whose entropy gradients form one fast update.
    pub fast_steps: usize,
    /// Fast updates between slow updates.
    pub slow_every: usize,
    /// Step along the trajectory's principal direction in a slow update.
    pub slow_scale: f32,
}

impl Default for FsttaConfig {
    fn default() -> Self {
        FsttaConfig {
            fast_steps: 4,
            slow_every: 16,
            slow_scale: 1.0,
        }
    }
}

/// How an update is applied. The paper writes Eq. 6 as plain gradient ascent and otherwise
/// keeps "the default configuration of the target policy", whose optimiser is AdamW for
/// DUET; both are offered.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Optimizer {
    /// θ ← θ + η g (Eq. 6).
    Sgd,
    /// Adam on the ascent direction, its moments kept across the stream.
    Adam,
}

impl std::str::FromStr for Optimizer {
    type Err = LearnError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "sgd" => Ok(Optimizer::Sgd),
            "adam" => Ok(Optimizer::Adam),
            _ => Err(LearnError::UnknownOptimizer(s.to_string())),
        }
    }
}

/// Applies ascent steps with the configured optimiser to the adaptable dimensions.
struct Stepper {
    optimizer: Optimizer,
    lr: f32,
    adam: Option<super::optim::Adam>,
    scratch: Vec<f32>,
}

impl Stepper {
    fn new(optimizer: Optimizer, lr: f32, n: usize) -> Self {
        Stepper {
            optimizer,
            lr,
            adam: (optimizer == Optimizer::Adam).then(|| super::optim::Adam::new(n, lr)),
            scratch: vec![0.0; n],
        }
    }

    fn state(&self, out: &mut LearnerState) {
        if let Some(adam) = &self.adam {
            adam.state("", out);
        }
    }

    fn restore(&mut self, state: &LearnerState) -> Result<(), LearnError> {
        match self.adam.as_mut() {
            Some(adam) => adam.restore("", state),
            None => Ok(()),
        }
    }

    /// `params += step(g)` on the dimensions where `mask` is true.
    fn ascend(&mut self, params: &mut [f32], g: &[f32], mask: &[bool]) {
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

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LearnerConfig {
    pub method: Method,
    pub reg: RegConfig,
    pub optimizer: Optimizer,
    pub lr: f32,
    pub gamma: f32,
    /// Largest L2 norm of one episode's raw gradient; larger ones are scaled down to it
    /// before the regulariser (the target policies' training clips too; HAMT at 40).
    pub max_grad_norm: Option<f32>,
    /// Beyond the paper: subtract an exponential moving average of F (decay) from F.
    pub baseline_decay: Option<f32>,
    pub fstta: FsttaConfig,
}

/// The defaults of `feedtta adapt`: FeedTTA with SGR (p 0.05, alpha −0.2, the paper's REVERIE
/// val-unseen setting), plain gradient ascent at lr 0.003, gamma 0.9, each episode's gradient
/// clipped to norm 5 — the best of the sweep the README reports.
impl Default for LearnerConfig {
    fn default() -> Self {
        LearnerConfig {
            method: Method::Feedtta,
            reg: RegConfig {
                kind: RegKind::Sgr,
                p: 0.05,
                alpha: -0.2,
            },
            optimizer: Optimizer::Sgd,
            lr: 0.003,
            gamma: 0.9,
            max_grad_norm: Some(5.0),
            baseline_decay: None,
            fstta: FsttaConfig::default(),
        }
    }
}

impl LearnerConfig {
    /// One line for people: `feedtta+sgr (p 0.05, alpha -0.2), lr 0.003`.
    pub fn describe(&self) -> String {
        let name = |v: serde_json::Result<serde_json::Value>| {
            v.ok()
                .and_then(|v| v.as_str().map(str::to_string))
                .unwrap_or_default()
        };
        let mut out = name(serde_json::to_value(self.method));
        if self.method == Method::None {
            // Nothing is updated, so the update's settings would only mislead.
            return out + " (no updates)";
        }
        if self.reg.kind != RegKind::None {
            out += &format!(
                "+{} (p {}, alpha {})",
                name(serde_json::to_value(self.reg.kind)),
                self.reg.p,
                self.reg.alpha
            );
        }
        out += &format!(", lr {}", self.lr);
        if self.optimizer == Optimizer::Adam {
            out += ", adam";
        }
        if let Some(d) = self.baseline_decay {
            out += &format!(", baseline ema:{d}");
        }
        out
    }

    pub fn check(mut self) -> Result<LearnerConfig, LearnError> {
        if !(self.lr.is_finite() && self.lr > 0.0) {
            return Err(LearnError::InvalidLearningRate(self.lr));
        }
        if !(self.gamma > 0.0 && self.gamma <= 1.0) {
            return Err(LearnError::InvalidGamma(self.gamma));
        }
        if let Some(c) = self.max_grad_norm
            && !(c.is_finite() && c > 0.0)
        {
            return Err(LearnError::BadClip(c));
        }
        if let Some(d) = self.baseline_decay
            && !(0.0..1.0).contains(&d)
        {
            return Err(LearnError::BadBaseline(format!("ema:{d}")));
        }
        self.reg = self.reg.check()?;
        Ok(self)
    }
}

/// Parses `--baseline ema:DECAY`.
pub fn parse_baseline(s: &str) -> Result<f32, LearnError> {
    s.strip_prefix("ema:")
        .and_then(|d| d.parse::<f32>().ok())
        .filter(|d| (0.0..1.0).contains(d))
        .ok_or_else(|| LearnError::BadBaseline(s.to_string()))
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
}

#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct UpdateStats {
    pub updated: bool,
    /// L2 norm of the raw gradient (before regularisation).
    pub grad_norm: f32,
    /// Fraction of adaptable dimensions SGR reversed (or dropped / scaled).
    pub reversed_fraction: f32,
}

pub trait Learner: Send {
    /// One update from the episode just rolled out (its forward pass is still on `tape`).
    fn update(
        &mut self,
        model: &Model,
        params: &mut [f32],
        tape: &mut Tape<f32>,
        rollout: &Rollout,
        signal: Signal<'_>,
        rng: &mut ChaCha8Rng,
    ) -> UpdateStats;

    /// Everything [`Learner::update`] reads that an earlier update wrote.
    fn state(&self) -> LearnerState;

    /// Puts back a state taken by [`Learner::state`] from a learner of the same config.
    fn restore(&mut self, state: &LearnerState) -> Result<(), LearnError>;
}

pub fn build(config: &LearnerConfig, model: &Model) -> Box<dyn Learner> {
    let n = model.num_params();
    match config.method {
        Method::None => Box::new(Frozen),
        Method::Feedtta => Box::new(FeedTta {
            config: config.clone(),
            grads: vec![0.0; n],
            baseline: 0.0,
            stepper: Stepper::new(config.optimizer, config.lr, n),
        }),
        Method::Dense => Box::new(DenseReinforce {
            config: config.clone(),
            grads: vec![0.0; n],
            stepper: Stepper::new(config.optimizer, config.lr, n),
        }),
        Method::Tent => Box::new(Tent {
            grads: vec![0.0; n],
            stepper: Stepper::new(config.optimizer, config.lr, n),
        }),
        Method::Fstta => Box::new(Fstta::new(config, model)),
    }
}

/// The base policy, unchanged.
pub struct Frozen;
impl Learner for Frozen {
    fn update(
        &mut self,
        _: &Model,
        _: &mut [f32],
        _: &mut Tape<f32>,
        _: &Rollout,
        _: Signal<'_>,
        _: &mut ChaCha8Rng,
    ) -> UpdateStats {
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
#[allow(clippy::too_many_arguments)]
fn score_function_gradient(
    model: &Model,
    params: &[f32],
    tape: &mut Tape<f32>,
    rollout: &Rollout,
    weights: &[f32],
    ground_weight: f32,
    temperature: f32,
    grads: &mut [f32],
) {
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
    model.backward(params, tape, grads, false);
}

/// Scales `g` down to norm `max` when its norm `n` exceeds it.
fn clip(g: &mut [f32], n: f32, max: Option<f32>) {
    if let Some(max) = max
        && n > max
    {
        let k = max / n;
        for x in g {
            *x *= k;
        }
    }
}

fn norm(mask: &[bool], g: &[f32]) -> f32 {
    g.iter()
        .zip(mask)
        .filter(|(_, m)| **m)
        .map(|(x, _)| x * x)
        .sum::<f32>()
        .sqrt()
}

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
        let mask = model.adaptable_mask();
        let grad_norm = norm(mask, &self.grads);
        clip(&mut self.grads, grad_norm, self.config.max_grad_norm);
        let reversed_fraction = self.config.reg.apply(&mut self.grads, mask, rng);
        self.stepper.ascend(params, &self.grads, mask);
        UpdateStats {
            updated: true,
            grad_norm,
            reversed_fraction,
        }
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

/// HAMT-style dense reward (Table 7): each move is rewarded by how much it reduced the
/// shortest-path distance to the goal, and the episode's last action by +2 on success and −2
/// otherwise; REINFORCE with discounted returns G_t = Σ_k γ^k r_(t+k).
pub struct DenseReinforce {
    config: LearnerConfig,
    grads: Vec<f32>,
    stepper: Stepper,
}

impl Learner for DenseReinforce {
    fn update(
        &mut self,
        model: &Model,
        params: &mut [f32],
        tape: &mut Tape<f32>,
        rollout: &Rollout,
        signal: Signal<'_>,
        rng: &mut ChaCha8Rng,
    ) -> UpdateStats {
        let Some(d) = signal.dense else {
            return UpdateStats::default();
        };
        let t_len = rollout.actions.len();
        let mut rewards = vec![0f32; t_len];
        let mut vp_index = 0;
        for (t, &a) in rollout.actions.iter().enumerate() {
            let stop = a == tape.steps[t].n_opt - 1;
            if !stop && vp_index + 1 < d.distances.len() {
                rewards[t] = (d.distances[vp_index] - d.distances[vp_index + 1]) as f32;
                vp_index += 1;
            }
        }
        let terminal = if d.success { 2.0 } else { -2.0 };
        if let Some(last) = rewards.last_mut() {
            *last += terminal;
        }
        let mut returns = vec![0f32; t_len];
        let mut acc = 0.0;
        for t in (0..t_len).rev() {
            acc = rewards[t] + self.config.gamma * acc;
            returns[t] = acc;
        }
        score_function_gradient(
            model,
            params,
            tape,
            rollout,
            &returns,
            terminal,
            signal.temperature,
            &mut self.grads,
        );
        let mask = model.adaptable_mask();
        let grad_norm = norm(mask, &self.grads);
        clip(&mut self.grads, grad_norm, self.config.max_grad_norm);
        let reversed_fraction = self.config.reg.apply(&mut self.grads, mask, rng);
        self.stepper.ascend(params, &self.grads, mask);
        UpdateStats {
            updated: true,
            grad_norm,
            reversed_fraction,
        }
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

/// Sets `tape.dlogits` to the gradient of `−H(π(·|s_t))` w.r.t. the scores for the steps in
/// `steps` (each scaled by `scale`): `∂(−H)/∂s_k = p_k (ln p_k + H)`.
fn neg_entropy_grad(tape: &mut Tape<f32>, steps: std::ops::Range<usize>, scale: f32) {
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

/// Tent applied per episode, as the paper does: one step of entropy minimisation of the
/// episode's action distributions (mean over its steps) after each episode.
pub struct Tent {
    grads: Vec<f32>,
    stepper: Stepper,
}

impl Learner for Tent {
    fn update(
        &mut self,
        model: &Model,
        params: &mut [f32],
        tape: &mut Tape<f32>,
        rollout: &Rollout,
        _: Signal<'_>,
        _: &mut ChaCha8Rng,
    ) -> UpdateStats {
        let t_len = rollout.actions.len();
        neg_entropy_grad(tape, 0..t_len, 1.0 / t_len.max(1) as f32);
        self.grads.fill(0.0);
        model.backward(params, tape, &mut self.grads, false);
        let mask = model.adaptable_mask();
        let grad_norm = norm(mask, &self.grads);
        self.stepper.ascend(params, &self.grads, mask);
        UpdateStats {
            updated: true,
            grad_norm,
            reversed_fraction: 0.0,
        }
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

/// Fast–slow test-time adaptation (FSTTA, Gao et al. 2024), from the paper's description.
///
/// Fast: the entropy-minimisation gradient of every step is kept (in the adaptable
/// dimensions); each `fast_steps` gradients form a matrix G whose principal direction u (top
/// eigenvector of G·Gᵀ, via faer) calibrates the update: Δ = (ḡ·u)·u, with the learning rate
/// scaled by the gradients' consistency λ₁ / Σλ. Slow: every `slow_every` fast updates, the
/// parameters' trajectory since the last slow point is projected on its own principal
/// direction, and the parameters move there.
///
/// The official code's known defects (Feliciaxyao/ICML2024-FSTTA issue #1: the gradient
/// accumulators were local variables re-created every step, and `loss.grad` — always `None`
/// for a non-leaf loss — was accumulated instead of the parameters' gradients) are resolved
/// here by accumulating the parameters' gradients in persistent state across steps and
/// episodes.
pub struct Fstta {
    lr: f32,
    cfg: FsttaConfig,
    /// Indices of the adaptable dimensions.
    dims: Vec<usize>,
    grads: Vec<f32>,
    /// Pending step gradients, each over `dims`.
    pending: Vec<Vec<f32>>,
    anchor: Vec<f32>,
    trajectory: Vec<Vec<f32>>,
}

impl Fstta {
    fn new(config: &LearnerConfig, model: &Model) -> Self {
        let dims: Vec<usize> = model
            .adaptable_mask()
            .iter()
            .enumerate()
            .filter(|(_, m)| **m)
            .map(|(i, _)| i)
            .collect();
        Fstta {
            lr: config.lr,
            cfg: config.fstta,
            dims,
            grads: vec![0.0; model.num_params()],
            pending: Vec::new(),
            anchor: Vec::new(),
            trajectory: Vec::new(),
        }
    }
}

/// Principal direction of the rows of `rows` (unit vector) and the share of the top
/// eigenvalue of the Gram matrix, λ₁ / Σλ.
fn principal_direction(rows: &[Vec<f32>]) -> Option<(Vec<f32>, f32)> {
    let m = rows.len();
    if m == 0 {
        return None;
    }
    let gram = faer::Mat::<f64>::from_fn(m, m, |i, j| {
        rows[i]
            .iter()
            .zip(&rows[j])
            .map(|(a, b)| *a as f64 * *b as f64)
            .sum()
    });
    let evd = gram.self_adjoint_eigen(faer::Side::Lower).ok()?;
    let s = evd.S().column_vector();
    let total: f64 = (0..m).map(|i| s[i].max(0.0)).sum();
    let top = s[m - 1];
    if top.is_nan() || top <= 0.0 || total <= 0.0 {
        return None;
    }
    let u = evd.U();
    let d = rows[0].len();
    let mut dir = vec![0f64; d];
    for (i, row) in rows.iter().enumerate() {
        let c = u[(i, m - 1)];
        for k in 0..d {
            dir[k] += c * row[k] as f64;
        }
    }
    let n = dir.iter().map(|x| x * x).sum::<f64>().sqrt();
    if n <= 0.0 {
        return None;
    }
    Some((
        dir.iter().map(|x| (x / n) as f32).collect(),
        (top / total) as f32,
    ))
}

impl Learner for Fstta {
    fn update(
        &mut self,
        model: &Model,
        params: &mut [f32],
        tape: &mut Tape<f32>,
        rollout: &Rollout,
        _: Signal<'_>,
        _: &mut ChaCha8Rng,
    ) -> UpdateStats {
        if self.anchor.is_empty() {
            self.anchor = self.dims.iter().map(|&i| params[i]).collect();
        }
        let mut stats = UpdateStats::default();
        for t in 0..rollout.actions.len() {
            neg_entropy_grad(tape, t..t + 1, 1.0);
            self.grads.fill(0.0);
            model.backward(params, tape, &mut self.grads, false);
            self.pending
                .push(self.dims.iter().map(|&i| self.grads[i]).collect());
            if self.pending.len() < self.cfg.fast_steps {
                continue;
            }
            let d = self.dims.len();
            let mean: Vec<f32> = (0..d)
                .map(|k| self.pending.iter().map(|g| g[k]).sum::<f32>() / self.pending.len() as f32)
                .collect();
            if let Some((u, consistency)) = principal_direction(&self.pending) {
                let proj: f32 = mean.iter().zip(&u).map(|(a, b)| a * b).sum();
                let lr = self.lr * consistency;
                for (k, &i) in self.dims.iter().enumerate() {
                    params[i] += lr * proj * u[k];
                }
                stats.updated = true;
                stats.grad_norm = mean.iter().map(|x| x * x).sum::<f32>().sqrt();
            }
            self.pending.clear();
            self.trajectory
                .push(self.dims.iter().map(|&i| params[i]).collect());
            if self.trajectory.len() >= self.cfg.slow_every {
                let deltas: Vec<Vec<f32>> = self
                    .trajectory
                    .iter()
                    .map(|p| p.iter().zip(&self.anchor).map(|(a, b)| a - b).collect())
                    .collect();
                if let Some((v, _)) = principal_direction(&deltas) {
                    let mean_proj: f32 = deltas
                        .iter()
                        .map(|dl| dl.iter().zip(&v).map(|(a, b)| a * b).sum::<f32>())
                        .sum::<f32>()
                        / deltas.len() as f32;
                    for (k, &i) in self.dims.iter().enumerate() {
                        params[i] = self.anchor[k] + self.cfg.slow_scale * mean_proj * v[k];
                    }
                }
                self.anchor = self.dims.iter().map(|&i| params[i]).collect();
                self.trajectory.clear();
            }
        }
        stats
    }

    /// The pending step gradients and the trajectory points are stored as one concatenated
    /// vector each (every row has one value per adaptable dimension).
    fn state(&self) -> LearnerState {
        let mut s = LearnerState::new();
        s.insert("fstta.anchor".into(), self.anchor.clone());
        s.insert("fstta.pending".into(), self.pending.concat());
        s.insert("fstta.trajectory".into(), self.trajectory.concat());
        s
    }

    fn restore(&mut self, state: &LearnerState) -> Result<(), LearnError> {
        let d = self.dims.len();
        let rows = |name: &str| -> Result<Vec<Vec<f32>>, LearnError> {
            let flat = take(state, name, None)?;
            if d == 0 || flat.len() % d != 0 {
                return Err(LearnError::BadState(format!(
                    "`{name}` has {} values, not a multiple of {d}",
                    flat.len()
                )));
            }
            Ok(flat.chunks(d).map(<[f32]>::to_vec).collect())
        };
        let anchor = take(state, "fstta.anchor", None)?;
        if !anchor.is_empty() && anchor.len() != d {
            return Err(LearnError::BadState(format!(
                "`fstta.anchor` has {} values, expected {d}",
                anchor.len()
            )));
        }
        self.pending = rows("fstta.pending")?;
        self.trajectory = rows("fstta.trajectory")?;
        self.anchor = anchor;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn regulariser_values_are_validated_once() {
        let sgr = |p, alpha| {
            RegConfig {
                kind: RegKind::Sgr,
                p,
                alpha,
            }
            .check()
        };
        assert!(sgr(0.05, -0.2).is_ok());
        assert!(matches!(sgr(0.05, 0.2), Err(LearnError::AlphaSign { .. })));
        assert!(matches!(sgr(0.0, -0.2), Err(LearnError::InvalidP(_))));
        // alpha·p + 1 − p = 0 at p = 0.5, alpha = −1.
        assert!(matches!(
            sgr(0.5, -1.0),
            Err(LearnError::UndefinedRescaling { .. })
        ));
        let gs = RegConfig {
            kind: RegKind::Gs,
            p: 0.1,
            alpha: -0.5,
        }
        .check();
        assert!(matches!(gs, Err(LearnError::AlphaSign { .. })));
        let gd = RegConfig {
            kind: RegKind::Gd,
            p: 0.1,
            alpha: 3.0,
        }
        .check()
        .unwrap();
        assert_eq!(gd.alpha, 0.0);
    }

    /// Appendix B.1: E[g'] = g for every dimension.
    #[test]
    fn sgr_preserves_the_expected_gradient() {
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        for (kind, p, alpha) in [
            (RegKind::Sgr, 0.05, -0.2),
            (RegKind::Sgr, 0.3, -0.5),
            (RegKind::Gd, 0.2, 0.0),
            (RegKind::Gs, 0.1, 0.5),
        ] {
            let reg = RegConfig { kind, p, alpha }.check().unwrap();
            let g = [0.7f32, -1.3, 2.0];
            let mask = [true; 3];
            let trials = 200_000;
            let mut sum = [0f64; 3];
            for _ in 0..trials {
                let mut x = g;
                reg.apply(&mut x, &mask, &mut rng);
                for k in 0..3 {
                    sum[k] += x[k] as f64;
                }
            }
            for k in 0..3 {
                let mean = sum[k] / trials as f64;
                assert!(
                    (mean - g[k] as f64).abs() < 0.02 * g[k].abs() as f64 + 0.01,
                    "{kind:?} p={p} alpha={alpha}: {mean} vs {}",
                    g[k]
                );
            }
        }
    }

    #[test]
    fn sgr_leaves_frozen_dimensions_alone() {
        let reg = RegConfig {
            kind: RegKind::Sgr,
            p: 0.5,
            alpha: -0.5,
        }
        .check()
        .unwrap();
        let mut g = [1.0f32; 4];
        let frac = reg.apply(
            &mut g,
            &[false, true, false, true],
            &mut ChaCha8Rng::seed_from_u64(1),
        );
        assert_eq!(g[0], 1.0);
        assert_eq!(g[2], 1.0);
        assert!((0.0..=1.0).contains(&frac));
    }

    #[test]
    fn principal_direction_finds_the_shared_axis() {
        let rows = vec![
            vec![1.0f32, 0.1, 0.0],
            vec![2.0, -0.1, 0.0],
            vec![-1.5, 0.0, 0.05],
        ];
        let (u, share) = principal_direction(&rows).unwrap();
        assert!(u[0].abs() > 0.99, "{u:?}");
        assert!(share > 0.9);
    }
}
