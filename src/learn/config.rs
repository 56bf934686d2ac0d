//! The learners' settings: which method, its regulariser, the optimiser and the update's
//! knobs, validated once ([`LearnerConfig::check`]); and [`LearnerSettings`], the same as a
//! person gives them (flags, a form, JSON), turned into a checked config in one place.

use serde::{Deserialize, Serialize};

use super::LearnError;
use super::query::{LabelConfig, Query, SelfLabel};
use super::sgr::{RegConfig, RegKind};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Method {
    None,
    Feedtta,
    Tent,
    Fstta,
    Dense,
    /// ATENA's mixture-entropy update (see [`super::atena::Atena`]).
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

    pub fn name(self) -> &'static str {
        Method::ALL
            .iter()
            .find(|(m, _)| *m == self)
            .map_or("none", |(_, n)| n)
    }

    /// The names, comma-separated, for help and errors.
    pub fn names() -> String {
        Method::ALL.map(|(_, n)| n).join(", ")
    }
}

impl std::str::FromStr for Method {
    type Err = LearnError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Method::ALL
            .iter()
            .find(|(_, n)| *n == s)
            .map(|(m, _)| *m)
            .ok_or_else(|| LearnError::UnknownMethod(s.to_string()))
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
}

/// The largest learning rate accepted. The paper's are 1e-5 to 1e-4 (Adam) and this
/// project's default 0.003 (plain ascent); a rate of 1 already moves a clipped update by up
/// to its whole clip norm, and larger ones only make the parameters overflow.
pub const MAX_LR: f32 = 1.0;

/// The largest gradient clip norm accepted (the paper's targets clip at 40).
pub const MAX_CLIP: f32 = 1e4;

/// The largest |alpha| accepted: the paper's SGR values lie in [-0.5, -0.1], GS's above 0.
pub const MAX_ABS_ALPHA: f32 = 10.0;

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
        if let Some(w) = self.fail_weight {
            out += &format!(", fail weight {w}");
        }
        let labels = self.labels.describe();
        if !labels.is_empty() {
            out += ", ";
            out += &labels;
        }
        out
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
        self.reg = self.reg.check()?;
        self.labels = self.labels.check()?;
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

/// A learner's settings as a person gives them (command-line flags, the browser's form, the
/// JSON API): every field left out keeps [`LearnerConfig::default`]'s value. [`Self::config`]
/// is the one place they become a checked config, so every front end applies the same rules.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct LearnerSettings {
    /// One of [`Method::ALL`].
    pub method: Option<String>,
    /// sgr, gd, gs or none.
    pub reg: Option<String>,
    pub p: Option<f32>,
    pub alpha: Option<f32>,
    pub lr: Option<f32>,
    pub gamma: Option<f32>,
    /// sgd or adam.
    pub optimizer: Option<String>,
    /// Gradient clip norm; 0 for none.
    pub clip: Option<f32>,
    /// `ema:DECAY`.
    pub baseline: Option<String>,
    /// Most labels asked over the stream.
    pub budget: Option<usize>,
    /// first, entropy or uncertain.
    pub query: Option<String>,
    /// none or predictor[:CONFIDENCE].
    pub self_label: Option<String>,
    /// Further updates on earlier labels after each label.
    pub replay: Option<usize>,
    /// A fail label's weight relative to a success's, in [0, 1] (1: the paper).
    pub fail_weight: Option<f32>,
}

impl LearnerSettings {
    /// The flags that give these settings (`--budget 200 --query uncertain ...`), in the
    /// order `feedtta adapt --help` lists them with the label flags first.
    pub fn flags(&self) -> String {
        let mut out: Vec<String> = Vec::new();
        let mut flag = |name: &str, value: Option<String>| {
            if let Some(v) = value {
                out.push(format!("--{name} {v}"));
            }
        };
        flag("budget", self.budget.map(|b| b.to_string()));
        flag("method", self.method.clone());
        flag("reg", self.reg.clone());
        flag("p", self.p.map(|x| x.to_string()));
        flag("alpha", self.alpha.map(|x| x.to_string()));
        flag("lr", self.lr.map(|x| x.to_string()));
        flag("gamma", self.gamma.map(|x| x.to_string()));
        flag("optimizer", self.optimizer.clone());
        flag("clip", self.clip.map(|x| x.to_string()));
        flag("query", self.query.clone());
        flag("self-label", self.self_label.clone());
        flag("baseline", self.baseline.clone());
        flag("replay", self.replay.map(|x| x.to_string()));
        flag("fail-weight", self.fail_weight.map(|x| x.to_string()));
        out.join(" ")
    }

    /// The checked config. The regulariser belongs to the feedback learners (FeedTTA and the
    /// dense baseline); for the others it is set to none whatever was asked.
    pub fn config(&self) -> Result<LearnerConfig, LearnError> {
        let mut learner = LearnerConfig::default();
        if let Some(m) = &self.method {
            learner.method = m.parse()?;
        }
        if let Some(reg) = &self.reg {
            learner.reg.kind = reg.parse()?;
        }
        if !matches!(learner.method, Method::Feedtta | Method::Dense) {
            learner.reg.kind = RegKind::None;
        }
        learner.reg.p = self.p.unwrap_or(learner.reg.p);
        learner.reg.alpha = self.alpha.unwrap_or(learner.reg.alpha);
        learner.lr = self.lr.unwrap_or(learner.lr);
        learner.gamma = self.gamma.unwrap_or(learner.gamma);
        if let Some(o) = &self.optimizer {
            learner.optimizer = o.parse()?;
        }
        if let Some(c) = self.clip {
            learner.max_grad_norm = Some(c).filter(|&c| c != 0.0);
        }
        learner.fail_weight = self.fail_weight.filter(|&w| w != 1.0);
        // With a budget, the settings `experiment budget` chose (on seeds 1–3 of synth:7)
        // are the defaults: ask where the predictor is least sure, learn from its confident
        // guesses elsewhere, against a reward baseline (FeedTTA's; no other learner reads
        // one). Without a budget, the paper's FeedTTA.
        let budgeted = self.budget.is_some();
        learner.baseline_decay = match self.baseline.as_deref() {
            Some(b) => parse_baseline(b)?,
            None if budgeted && learner.method == Method::Feedtta => Some(BUDGET_BASELINE_DECAY),
            None => None,
        };
        learner.labels = LabelConfig {
            budget: self.budget,
            query: match self.query.as_deref() {
                Some(q) => q.parse()?,
                None if budgeted => Query::Uncertain,
                None => Query::First,
            },
            self_label: match self.self_label.as_deref() {
                Some(s) => s.parse()?,
                None if budgeted => SelfLabel::Predictor {
                    confidence: BUDGET_SELF_LABEL_CONFIDENCE,
                },
                None => SelfLabel::None,
            },
            replay: self.replay.unwrap_or(0),
        };
        learner.check()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_fail_weight_of_one_is_the_paper_and_out_of_range_weights_are_refused() {
        let with = |w: f32| {
            LearnerSettings {
                fail_weight: Some(w),
                ..LearnerSettings::default()
            }
            .config()
        };
        assert_eq!(with(1.0).unwrap(), LearnerConfig::default());
        let quarter = with(0.25).unwrap();
        assert_eq!(quarter.fail_weight, Some(0.25));
        assert!(quarter.describe().contains("fail weight 0.25"));
        assert!(matches!(with(1.5), Err(LearnError::BadFailWeight(_))));
        assert!(matches!(with(-0.1), Err(LearnError::BadFailWeight(_))));
        // The paper's record keeps its bytes: no fail_weight key.
        let json = serde_json::to_string(&LearnerConfig::default()).unwrap();
        assert!(!json.contains("fail_weight"), "{json}");
    }

    #[test]
    fn a_budget_brings_the_budgeted_defaults_and_flags_spell_settings_back() {
        let budget = |more: LearnerSettings| LearnerSettings {
            budget: Some(200),
            ..more
        };
        let defaults = budget(LearnerSettings::default()).config().unwrap();
        let spelled = budget(LearnerSettings {
            query: Some("uncertain".into()),
            self_label: Some(format!("predictor:{BUDGET_SELF_LABEL_CONFIDENCE}")),
            baseline: Some(format!("ema:{BUDGET_BASELINE_DECAY}")),
            ..LearnerSettings::default()
        });
        assert_eq!(defaults, spelled.config().unwrap());
        assert_eq!(
            spelled.flags(),
            "--budget 200 --query uncertain --self-label predictor:0.8 --baseline ema:0.9"
        );
        // Every default can be turned off again: the paper's first-K under a budget.
        let paper = budget(LearnerSettings {
            query: Some("first".into()),
            self_label: Some("none".into()),
            baseline: Some("none".into()),
            ..LearnerSettings::default()
        })
        .config()
        .unwrap();
        assert_eq!(paper.baseline_decay, None);
        assert_eq!(paper.labels.query, Query::First);
        assert_eq!(paper.labels.self_label, SelfLabel::None);
        // Without a budget nothing changes.
        assert_eq!(
            LearnerSettings::default().config().unwrap(),
            LearnerConfig::default()
        );
        assert!(parse_baseline("ema:1.5").is_err());
    }
}
