//! The learners' settings: which method, its regulariser, the optimiser and the update's
//! knobs, validated once ([`LearnerConfig::check`]); and [`LearnerSettings`], the same as a
//! person gives them (flags, a form, JSON), turned into a checked config in one place.

use serde::{Deserialize, Serialize};

use crate::learn::core::LearnError;
pub use crate::learn::core::bounds::*;
use crate::learn::core::names::{by_name, name_of, names};
use crate::learn::labels::query::LabelConfig;
use crate::learn::labels::team::TeamConfig;
use crate::learn::update::sgr::{RegConfig, RegKind};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Method {
    None,
    Feedtta,
    Tent,
    Fstta,
    Dense,
    /// ATENA's mixture-entropy update (see [`crate::learn::update::atena::Atena`]).
    Atena,
}

impl Method {
    /// Every method with its name, in the order the form and `--help` list them: the one
    /// list the CLI, the API, the page's form and the errors read.
    pub const ALL: [(Method, &'static str); 6] = [
        (Method::Feedtta, "feedtta"),
        (Method::None, "none"),
        (Method::Tent, "tent"),
        (Method::Fstta, "fstta"),
        (Method::Dense, "dense"),
        (Method::Atena, "atena"),
    ];

    pub const NAMES: [&'static str; 6] = names(&Method::ALL);

    pub fn name(self) -> &'static str {
        name_of(&Method::ALL, self)
    }
}

impl std::str::FromStr for Method {
    type Err = LearnError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        by_name(&Method::ALL, s).ok_or_else(|| LearnError::UnknownName {
            what: "method",
            given: s.to_string(),
            expected: Method::NAMES.join(", "),
        })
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

impl Optimizer {
    /// Every optimiser with its name.
    pub const ALL: [(Optimizer, &'static str); 2] =
        [(Optimizer::Sgd, "sgd"), (Optimizer::Adam, "adam")];
    pub const NAMES: [&'static str; 2] = names(&Optimizer::ALL);

    pub fn name(self) -> &'static str {
        name_of(&Optimizer::ALL, self)
    }
}

impl std::str::FromStr for Optimizer {
    type Err = LearnError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        by_name(&Optimizer::ALL, s).ok_or_else(|| LearnError::UnknownOptimizer(s.to_string()))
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
    /// Beyond the paper: a "fail" label's F is `-fail_weight` instead of −1 (success-weighted
    /// steps). Where nearly every label is fail, full-weight failures mostly push probability
    /// away from whatever was done; a smaller weight makes the few successes count. Left out
    /// of the record when absent (the paper's ±1), so earlier runs keep their bytes.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fail_weight: Option<f32>,
    pub fstta: FsttaConfig,
    /// Which labels are asked for and how they are reused; left out of the record when it
    /// is the default (ask about every episode, reuse nothing), so the paper's runs keep
    /// their bytes.
    #[serde(default, skip_serializing_if = "LabelConfig::is_default")]
    pub labels: LabelConfig,
    /// Beyond the paper: the memory of labelled episodes ([`crate::learn::memory`]) with the
    /// weight of its evidence in logits; `None` is off, and is left out of the record, so
    /// runs without memory keep their bytes.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub memory: Option<f32>,
    /// Place inputs: per-place and per-appearance biases on STOP and on each option,
    /// parameters the learner adapts ([`crate::policy::model::PLACE_TABLES`]); off (and
    /// left out of the record) by default.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub places: bool,
    /// Beyond the paper: the house as a map of what the agent saw where
    /// ([`crate::learn::memory::map`]); off (and left out of the record) by default. Its
    /// evidence weighs as the memory's (`memory`'s weight, or its default without memory).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub map: bool,
    /// Beyond the paper: gold episodes, annotator weights and quarantine ([`crate::learn::labels::team`]);
    /// off (no gold) and left out of the record by default.
    #[serde(default, skip_serializing_if = "TeamConfig::is_default")]
    pub team: TeamConfig,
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
            fail_weight: None,
            fstta: FsttaConfig::default(),
            labels: LabelConfig::default(),
            memory: None,
            places: false,
            map: false,
            team: TeamConfig::default(),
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
        let mut memory = String::new();
        if self.places {
            memory += ", places";
        }
        if let Some(w) = self.memory {
            memory += &format!(", memory (weight {w})");
        }
        if self.map {
            memory += ", map";
        }
        let team = self.team.describe();
        if !team.is_empty() {
            memory += ", ";
            memory += &team;
        }
        if self.method == Method::None {
            // Nothing is updated, so the update's settings would only mislead.
            return out + " (no updates)" + &memory;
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
        if let Some(w) = self.fail_weight {
            out += &format!(", fail weight {w}");
        }
        let labels = self.labels.describe();
        if !labels.is_empty() {
            out += ", ";
            out += &labels;
        }
        out + &memory
    }

    /// Validates once, every field whatever the method (a field a method ignores is still
    /// written to session.json, and must read back): each number finite and in a range
    /// where an update stays finite ([`MAX_LR`], [`MAX_CLIP`], [`MAX_ABS_ALPHA`]).
    pub fn check(mut self) -> Result<LearnerConfig, LearnError> {
        if !(self.lr > 0.0 && self.lr <= MAX_LR) {
            return Err(LearnError::InvalidLearningRate(self.lr));
        }
        if !(self.gamma > 0.0 && self.gamma <= 1.0) {
            return Err(LearnError::InvalidGamma(self.gamma));
        }
        if let Some(c) = self.max_grad_norm
            && !(c > 0.0 && c <= MAX_CLIP)
        {
            return Err(LearnError::BadClip(c));
        }
        if let Some(d) = self.baseline_decay
            && !(0.0..1.0).contains(&d)
        {
            return Err(LearnError::BadBaseline(format!("ema:{d}")));
        }
        if let Some(w) = self.fail_weight
            && !(0.0..=1.0).contains(&w)
        {
            return Err(LearnError::BadFailWeight(w));
        }
        if let Some(w) = self.memory
            && !(0.0..=MAX_MEMORY_WEIGHT).contains(&w)
        {
            return Err(LearnError::BadSetting {
                name: "memory_weight".into(),
                value: w.to_string(),
                reason: format!("must lie in [0, {MAX_MEMORY_WEIGHT}]"),
            });
        }
        if (self.memory.is_some() || self.map) && self.labels.replay > 0 {
            // Reuse rolls stored action indices out again; memory's recalled options change
            // which option an index names, so a replayed label could credit other decisions.
            let (which, whose) = match self.memory {
                Some(_) => ("--memory on", "memory's"),
                None => ("--map on", "the map's"),
            };
            return Err(LearnError::BadSetting {
                name: "replay".into(),
                value: self.labels.replay.to_string(),
                reason: format!(
                    "label reuse cannot be combined with {which} ({whose} recalled options \
                     change what a stored action names)"
                ),
            });
        }
        if self.team.active() && self.labels.replay > 0 {
            // A reused label is applied again at full weight; its annotator's weight (and any
            // later quarantine) is not stored with it.
            return Err(LearnError::BadSetting {
                name: "replay".into(),
                value: self.labels.replay.to_string(),
                reason: "label reuse cannot be combined with gold episodes (a reused label \
                         would not carry its annotator's weight)"
                    .into(),
            });
        }
        self.reg = self.reg.check()?;
        self.labels = self.labels.check()?;
        self.team = self.team.check()?;
        Ok(self)
    }
}

/// The reward baseline a budgeted run uses unless `--baseline` says otherwise.
pub const BUDGET_BASELINE_DECAY: f32 = 0.9;

/// The self-label confidence a budgeted run uses unless `--self-label` says otherwise: 0.8,
/// the best of 0.6–0.9 at 50–400 labels on seeds 1–3 of synth:7 once the predictor saw what
/// is in view where the agent stopped (0.7 was the best before).
pub const BUDGET_SELF_LABEL_CONFIDENCE: f32 = 0.8;

/// Parses `--baseline ema:DECAY` (or `none`).
pub fn parse_baseline(s: &str) -> Result<Option<f32>, LearnError> {
    if s == "none" {
        return Ok(None);
    }
    s.strip_prefix("ema:")
        .and_then(|d| d.parse::<f32>().ok())
        .filter(|d| (0.0..1.0).contains(d))
        .map(Some)
        .ok_or_else(|| LearnError::BadBaseline(s.to_string()))
}
