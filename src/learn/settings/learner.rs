//! A learner's settings as a person gives them, declared once: [`LEARNER_SETTINGS`] lists
//! each with its flag, help, default and the form of its value. The CLI's flags, the JSON
//! API's fields and the browser's creation form are all made from that list, and
//! [`LearnerSettings::config`] is the one place the values become a checked
//! [`LearnerConfig`].

use crate::learn::core::LearnError;
use crate::learn::core::config::{
    BUDGET_BASELINE_DECAY, BUDGET_SELF_LABEL_CONFIDENCE, DEFAULT_MEMORY_WEIGHT, LearnerConfig,
    MAX_ABS_ALPHA, MAX_CLIP, MAX_LR, MAX_MEMORY_WEIGHT, Method, Optimizer, parse_baseline,
};
use crate::learn::labels::query::{LabelConfig, Query, SelfLabel};
use crate::learn::labels::team::MAX_GOLD_RATE;
use crate::learn::update::sgr::RegKind;

/// The form of a setting's value.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// One of these words.
    Choice(&'static [&'static str]),
    /// A number (it may be negative: alpha).
    Number,
    /// A whole number.
    Count,
    /// Free text with a grammar of its own (`ema:0.9`, `predictor:0.8`).
    Text,
}

/// One learner setting.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Setting {
    /// Its name in the JSON API and the form (`self_label`).
    pub name: &'static str,
    /// Its command-line flag, without `--` (`self-label`).
    pub flag: &'static str,
    /// What it does, and where a value must lie.
    pub help: &'static str,
    pub kind: Kind,
    /// What `--help` calls its value (`<N>`, `<METHOD>`).
    pub value_name: &'static str,
    /// On the browser's creation form (the rest are in the JSON API and the CLI).
    pub on_form: bool,
    /// The form's label when it is not the name.
    pub label: Option<&'static str>,
}

/// Every learner setting, in the order flags are spelled back ([`LearnerSettings::flags`])
/// and listed in `--help`.
pub const LEARNER_SETTINGS: [Setting; 25] = [
    Setting {
        name: "budget",
        flag: "budget",
        help: "Ask for at most N labels over the stream. With a budget the defaults below become \
               `--query uncertain --self-label predictor:0.8 --baseline ema:0.9` (chosen by \
               `feedtta experiment budget`); without one they are the paper's FeedTTA",
        kind: Kind::Count,
        value_name: "N",
        on_form: true,
        label: Some("labels"),
    },
    Setting {
        name: "method",
        flag: "method",
        help: "The learner",
        kind: Kind::Choice(&Method::NAMES),
        value_name: "METHOD",
        on_form: true,
        label: None,
    },
    Setting {
        name: "reg",
        flag: "reg",
        help: "Gradient regulariser for feedtta and dense",
        kind: Kind::Choice(&RegKind::NAMES),
        value_name: "REG",
        on_form: true,
        label: None,
    },
    Setting {
        name: "p",
        flag: "p",
        help: "Reversion rate p (SGR's Bernoulli mask probability)",
        kind: Kind::Number,
        value_name: "X",
        on_form: true,
        label: None,
    },
    Setting {
        name: "alpha",
        flag: "alpha",
        help: "Reversion magnitude alpha (< 0 for sgr, > 0 for gs; gd uses 0)",
        kind: Kind::Number,
        value_name: "X",
        on_form: true,
        label: None,
    },
    Setting {
        name: "lr",
        flag: "lr",
        help: "Learning rate",
        kind: Kind::Number,
        value_name: "X",
        on_form: true,
        label: None,
    },
    Setting {
        name: "gamma",
        flag: "gamma",
        help: "Discount of the per-step weights gamma^(T-t-1)",
        kind: Kind::Number,
        value_name: "X",
        on_form: false,
        label: None,
    },
    Setting {
        name: "optimizer",
        flag: "optimizer",
        help: "sgd (Eq. 6 as written) or adam",
        kind: Kind::Choice(&Optimizer::NAMES),
        value_name: "OPTIMIZER",
        on_form: false,
        label: None,
    },
    Setting {
        name: "clip",
        flag: "clip",
        help: "Clip each episode's gradient to this L2 norm, 0 for none",
        kind: Kind::Number,
        value_name: "X",
        on_form: false,
        label: None,
    },
    Setting {
        name: "query",
        flag: "query",
        help: "Which episodes to ask about within the budget: first (the paper's first-K), \
               entropy (ATENA: high mean step entropy) or uncertain (predicted success nearest \
               0.5)",
        kind: Kind::Choice(&Query::NAMES),
        value_name: "RULE",
        on_form: false,
        label: None,
    },
    Setting {
        name: "self_label",
        flag: "self-label",
        help: "What the learner does with episodes not asked about: none, or \
               predictor[:CONFIDENCE] to learn from the success predictor's own label when it \
               is that sure",
        kind: Kind::Text,
        value_name: "RULE",
        on_form: false,
        label: None,
    },
    Setting {
        name: "baseline",
        flag: "baseline",
        help: "Beyond the paper: a reward baseline, ema:DECAY or none",
        kind: Kind::Text,
        value_name: "RULE",
        on_form: false,
        label: None,
    },
    Setting {
        name: "replay",
        flag: "replay",
        help: "After each label, N further updates on earlier labels (importance-corrected)",
        kind: Kind::Count,
        value_name: "N",
        on_form: false,
        label: None,
    },
    Setting {
        name: "fail_weight",
        flag: "fail-weight",
        help: "Beyond the paper: a fail label's weight relative to a success's \
               (success-weighted steps, for streams where nearly every label is fail)",
        kind: Kind::Number,
        value_name: "W",
        on_form: false,
        label: None,
    },
    Setting {
        name: "memory",
        flag: "memory",
        help: "Beyond the paper: remember labelled episodes per house (where the agent \
               stopped, what was said, the instruction's words, the path it walked) and let \
               later episodes in the house read them",
        kind: Kind::Choice(&ON_OFF),
        value_name: "ON|OFF",
        on_form: true,
        label: None,
    },
    Setting {
        name: "memory_weight",
        flag: "memory-weight",
        help: "How many logits a fully relevant remembered label is worth (with --memory on)",
        kind: Kind::Number,
        value_name: "W",
        on_form: false,
        label: None,
    },
    Setting {
        name: "places",
        flag: "places",
        help: "Place inputs: per-viewpoint and per-appearance biases on STOP and on each \
               option, neutral at the start, adapted by the learner",
        kind: Kind::Choice(&ON_OFF),
        value_name: "ON|OFF",
        on_form: true,
        label: None,
    },
    Setting {
        name: "gold_rate",
        flag: "gold-rate",
        help: "Share of episodes whose outcome is known (gold), which score each annotator; \
               a label's update is weighted by its annotator's score, and an annotator \
               scoring below --quarantine is quarantined. 0: nobody is weighed",
        kind: Kind::Number,
        value_name: "R",
        on_form: true,
        label: Some("gold rate"),
    },
    Setting {
        name: "gold_learn",
        flag: "gold-learn",
        help: "Whether the answer to a gold episode also updates the learner",
        kind: Kind::Choice(&ON_OFF),
        value_name: "ON|OFF",
        on_form: false,
        label: None,
    },
    Setting {
        name: "quarantine",
        flag: "quarantine",
        help: "Quarantine an annotator whose estimated accuracy on gold, (right + 2) / \
               (gold + 2), falls below this: their labels stay in the log, not applied",
        kind: Kind::Number,
        value_name: "ACCURACY",
        on_form: false,
        label: None,
    },
    Setting {
        name: "alarm_window",
        flag: "alarm-window",
        help: "Plasticity alarm (with gold): over the last N gold episodes, the adapted \
               policy's SR against the base policy's on the same episodes",
        kind: Kind::Count,
        value_name: "N",
        on_form: false,
        label: None,
    },
    Setting {
        name: "alarm_margin",
        flag: "alarm-margin",
        help: "The alarm fires when that SR is below the base's by more than this many points",
        kind: Kind::Number,
        value_name: "POINTS",
        on_form: false,
        label: None,
    },
    Setting {
        name: "freeze_on_alarm",
        flag: "freeze-on-alarm",
        help: "Stop updates when the alarm fires, until a person resumes them",
        kind: Kind::Choice(&ON_OFF),
        value_name: "ON|OFF",
        on_form: true,
        label: Some("freeze on alarm"),
    },
    Setting {
        name: "overlap",
        flag: "overlap",
        help: "People asked about each episode before it is learned from; their answers merge \
               into one label (--merge). With adapt: that many members of a team oracle",
        kind: Kind::Count,
        value_name: "K",
        on_form: true,
        label: Some("people per episode"),
    },
    Setting {
        name: "merge",
        flag: "merge",
        help: "How the answers to one episode become one label: majority (ties go to the side \
               that weighs more) or dawid-skene (EM over every episode answered so far)",
        kind: Kind::Choice(&MERGE_RULES),
        value_name: "RULE",
        on_form: false,
        label: None,
    },
];

/// The values of `merge`.
pub const MERGE_RULES: [&str; 2] = ["majority", "dawid-skene"];

/// The values of an on/off setting.
pub const ON_OFF: [&str; 2] = ["off", "on"];

impl Setting {
    /// Where a value must lie, in words, from the bounds [`LearnerConfig::check`] applies
    /// (`None` where the choices or the grammar say it).
    pub fn bounds_text(&self) -> Option<String> {
        Some(match self.name {
            "p" => "in (0, 1)".into(),
            "alpha" => format!("in [-{MAX_ABS_ALPHA}, {MAX_ABS_ALPHA}]"),
            "lr" => format!("in (0, {MAX_LR}]"),
            "gamma" => "in (0, 1]".into(),
            "clip" => format!("at most {MAX_CLIP}"),
            "fail_weight" => "in [0, 1]".into(),
            "memory_weight" => format!("in [0, {MAX_MEMORY_WEIGHT}]"),
            "gold_rate" => format!("in [0, {MAX_GOLD_RATE}]"),
            "quarantine" => "in [0, 1)".into(),
            "alarm_window" => "in [1, 1000]".into(),
            "alarm_margin" => "in [0, 100]".into(),
            "overlap" => "in [1, 10]".into(),
            _ => return None,
        })
    }

    /// What `--help` and the form's tooltip say: the help, the bounds and the default.
    pub fn describe(&self) -> String {
        match self.bounds_text() {
            Some(b) => format!("{}, {b} [default: {}]", self.help, self.default_text()),
            None => format!("{} [default: {}]", self.help, self.default_text()),
        }
    }

    /// Its default in words, read from [`LearnerConfig::default`] (and the budget's rules).
    pub fn default_text(&self) -> String {
        let d = LearnerConfig::default();
        match self.name {
            "budget" => "every episode".into(),
            "method" => d.method.name().into(),
            "reg" => d.reg.kind.name().into(),
            "p" => d.reg.p.to_string(),
            "alpha" => d.reg.alpha.to_string(),
            "lr" => d.lr.to_string(),
            "gamma" => d.gamma.to_string(),
            "optimizer" => d.optimizer.name().into(),
            "clip" => d.max_grad_norm.unwrap_or(0.0).to_string(),
            "query" => "first; uncertain with --budget".into(),
            "self_label" => {
                format!("none; predictor:{BUDGET_SELF_LABEL_CONFIDENCE} with --budget")
            }
            "baseline" => format!("none; ema:{BUDGET_BASELINE_DECAY} with --budget"),
            "replay" => "0".into(),
            "fail_weight" => "1".into(),
            "memory" | "places" => "off".into(),
            "memory_weight" => DEFAULT_MEMORY_WEIGHT.to_string(),
            "gold_rate" => d.team.gold_rate.to_string(),
            "gold_learn" => if d.team.gold_learn { "on" } else { "off" }.into(),
            "quarantine" => d.team.quarantine_below.to_string(),
            "alarm_window" => d.team.alarm_window.to_string(),
            "alarm_margin" => d.team.alarm_margin.to_string(),
            "freeze_on_alarm" => "off".into(),
            "overlap" => "1".into(),
            "merge" => "majority".into(),
            _ => String::new(),
        }
    }

    /// The default a form field starts with: the number itself for a number with one.
    pub fn form_value(&self) -> Option<String> {
        match self.kind {
            Kind::Number => Some(self.default_text()),
            _ => None,
        }
    }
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
    /// on or off.
    pub memory: Option<String>,
    pub memory_weight: Option<f32>,
    /// on or off.
    pub places: Option<String>,
    /// Share of gold episodes.
    pub gold_rate: Option<f32>,
    /// on or off.
    pub gold_learn: Option<String>,
    /// Quarantine bound on an annotator's estimated accuracy.
    pub quarantine: Option<f32>,
    pub alarm_window: Option<usize>,
    pub alarm_margin: Option<f32>,
    /// on or off.
    pub freeze_on_alarm: Option<String>,
    pub overlap: Option<usize>,
    /// majority or dawid-skene.
    pub merge: Option<String>,
}

impl LearnerSettings {
    /// The flags that give these settings (`--budget 200 --query uncertain ...`), in the
    /// table's order ([`LEARNER_SETTINGS`]: the label flags first).
    pub fn flags(&self) -> String {
        LEARNER_SETTINGS
            .iter()
            .filter_map(|s| Some(format!("--{} {}", s.flag, self.get(s.name)?)))
            .collect::<Vec<_>>()
            .join(" ")
    }

    /// The setting `name` (one of [`LEARNER_SETTINGS`]) from its text, as a flag, a form
    /// field or a JSON value gives it. Only the text's form is checked here (a number, a
    /// listed choice); [`Self::config`] checks the values together.
    pub fn set(&mut self, name: &str, text: &str) -> Result<(), LearnError> {
        let text = text.trim();
        let bad = |reason: String| LearnError::BadSetting {
            name: name.to_string(),
            value: text.to_string(),
            reason,
        };
        let number = || text.parse::<f32>().map_err(|e| bad(e.to_string()));
        let count = || text.parse::<usize>().map_err(|e| bad(e.to_string()));
        let spec = LEARNER_SETTINGS
            .iter()
            .find(|s| s.name == name)
            .ok_or_else(|| LearnError::UnknownSetting(name.to_string()))?;
        if let Kind::Choice(list) = spec.kind
            && !list.contains(&text)
        {
            return Err(bad(format!("expected one of {}", list.join(", "))));
        }
        let word = || Some(text.to_string());
        match name {
            "method" => self.method = word(),
            "reg" => self.reg = word(),
            "p" => self.p = Some(number()?),
            "alpha" => self.alpha = Some(number()?),
            "lr" => self.lr = Some(number()?),
            "gamma" => self.gamma = Some(number()?),
            "optimizer" => self.optimizer = word(),
            "clip" => self.clip = Some(number()?),
            "baseline" => self.baseline = word(),
            "budget" => self.budget = Some(count()?),
            "query" => self.query = word(),
            "self_label" => self.self_label = word(),
            "replay" => self.replay = Some(count()?),
            "fail_weight" => self.fail_weight = Some(number()?),
            "memory" => self.memory = word(),
            "memory_weight" => self.memory_weight = Some(number()?),
            "places" => self.places = word(),
            "gold_rate" => self.gold_rate = Some(number()?),
            "gold_learn" => self.gold_learn = word(),
            "quarantine" => self.quarantine = Some(number()?),
            "alarm_window" => self.alarm_window = Some(count()?),
            "alarm_margin" => self.alarm_margin = Some(number()?),
            "freeze_on_alarm" => self.freeze_on_alarm = word(),
            "overlap" => self.overlap = Some(count()?),
            "merge" => self.merge = word(),
            _ => return Err(LearnError::UnknownSetting(name.to_string())),
        }
        Ok(())
    }

    /// The setting `name` as text, if it was given.
    pub fn get(&self, name: &str) -> Option<String> {
        let num = |x: Option<f32>| x.map(|x| x.to_string());
        match name {
            "method" => self.method.clone(),
            "reg" => self.reg.clone(),
            "p" => num(self.p),
            "alpha" => num(self.alpha),
            "lr" => num(self.lr),
            "gamma" => num(self.gamma),
            "optimizer" => self.optimizer.clone(),
            "clip" => num(self.clip),
            "baseline" => self.baseline.clone(),
            "budget" => self.budget.map(|b| b.to_string()),
            "query" => self.query.clone(),
            "self_label" => self.self_label.clone(),
            "replay" => self.replay.map(|r| r.to_string()),
            "fail_weight" => num(self.fail_weight),
            "memory" => self.memory.clone(),
            "memory_weight" => num(self.memory_weight),
            "places" => self.places.clone(),
            "gold_rate" => num(self.gold_rate),
            "gold_learn" => self.gold_learn.clone(),
            "quarantine" => num(self.quarantine),
            "alarm_window" => self.alarm_window.map(|w| w.to_string()),
            "alarm_margin" => num(self.alarm_margin),
            "freeze_on_alarm" => self.freeze_on_alarm.clone(),
            "overlap" => self.overlap.map(|k| k.to_string()),
            "merge" => self.merge.clone(),
            _ => None,
        }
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
        let on = |v: &Option<String>| v.as_deref() == Some("on");
        learner.memory =
            on(&self.memory).then(|| self.memory_weight.unwrap_or(DEFAULT_MEMORY_WEIGHT));
        learner.places = on(&self.places);
        learner.team.gold_rate = self.gold_rate.unwrap_or(learner.team.gold_rate);
        if let Some(g) = &self.gold_learn {
            learner.team.gold_learn = g == "on";
        }
        learner.team.quarantine_below = self.quarantine.unwrap_or(learner.team.quarantine_below);
        learner.team.alarm_window = self.alarm_window.unwrap_or(learner.team.alarm_window);
        learner.team.alarm_margin = self.alarm_margin.unwrap_or(learner.team.alarm_margin);
        learner.team.freeze_on_alarm = on(&self.freeze_on_alarm);
        learner.team.overlap = self.overlap.unwrap_or(learner.team.overlap);
        if let Some(m) = &self.merge {
            learner.team.merge = m.parse().map_err(|reason| LearnError::BadSetting {
                name: "merge".into(),
                value: m.clone(),
                reason,
            })?;
        }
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

    /// Issue 23: memory and label reuse are refused together, by name; memory's weight is
    /// bounded.
    #[test]
    fn memory_with_label_reuse_is_refused_and_its_weight_is_bounded() {
        let with = |replay: usize, weight: f32| {
            LearnerSettings {
                memory: Some("on".into()),
                memory_weight: Some(weight),
                replay: Some(replay),
                ..LearnerSettings::default()
            }
            .config()
        };
        assert_eq!(with(0, 3.0).unwrap().memory, Some(3.0));
        let e = with(2, 3.0).unwrap_err().to_string();
        assert!(e.contains("replay") && e.contains("--memory on"), "{e}");
        assert!(with(0, 25.0).is_err());
        assert!(with(0, -1.0).is_err());
    }

    /// Issue 25: every setting of the table can be set from text and read back, and the
    /// table names each field of [`LearnerSettings`] once.
    #[test]
    fn every_setting_round_trips_through_its_text() {
        let mut s = LearnerSettings::default();
        for (name, text) in [
            ("budget", "200"),
            ("method", "atena"),
            ("reg", "gs"),
            ("p", "0.1"),
            ("alpha", "-0.3"),
            ("lr", "0.01"),
            ("gamma", "0.8"),
            ("optimizer", "adam"),
            ("clip", "0"),
            ("query", "entropy"),
            ("self_label", "predictor:0.7"),
            ("baseline", "ema:0.5"),
            ("replay", "2"),
            ("fail_weight", "0.5"),
            ("memory", "on"),
            ("memory_weight", "2.5"),
            ("places", "on"),
            ("gold_rate", "0.05"),
            ("gold_learn", "off"),
            ("quarantine", "0.6"),
            ("alarm_window", "5"),
            ("alarm_margin", "10"),
            ("freeze_on_alarm", "on"),
            ("overlap", "2"),
            ("merge", "dawid-skene"),
        ] {
            s.set(name, text).unwrap();
            assert_eq!(s.get(name).as_deref(), Some(text), "{name}");
        }
        assert_eq!(LEARNER_SETTINGS.len(), 25);
        let mut names: Vec<&str> = LEARNER_SETTINGS.iter().map(|s| s.name).collect();
        names.sort();
        names.dedup();
        assert_eq!(names.len(), 25, "each setting once");
        assert!(s.set("method", "nope").is_err());
        assert!(s.set("lr", "fast").is_err());
        assert!(matches!(
            s.set("lrr", "1"),
            Err(LearnError::UnknownSetting(_))
        ));
    }
}
