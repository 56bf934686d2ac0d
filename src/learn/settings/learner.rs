//! The learner's settings as a person gives them, one row each ([`settings_table!`]): its
//! flag, help, the form of its value, bounds and default in words, and how it is applied to
//! a [`LearnerConfig`]. The CLI's flags, the JSON API's fields and the browser's creation
//! form are all made from [`LEARNER_SETTINGS`], and [`LearnerSettings::config`] is the one
//! place the values become a checked config.

use super::table::{Kind, settings_table};
use crate::learn::core::LearnError;
use crate::learn::core::config::{
    BUDGET_BASELINE_DECAY, BUDGET_SELF_LABEL_CONFIDENCE, DEFAULT_MEMORY_WEIGHT, LearnerConfig,
    MAX_ABS_ALPHA, MAX_CLIP, MAX_LR, MAX_MEMORY_WEIGHT, Method, Optimizer, parse_baseline,
};
use crate::learn::labels::query::{Query, SelfLabel};
use crate::learn::labels::team::MAX_GOLD_RATE;
use crate::learn::update::sgr::RegKind;

/// The values of `merge`.
pub const MERGE_RULES: [&str; 2] = ["majority", "dawid-skene"];

/// The values of an on/off setting.
pub const ON_OFF: [&str; 2] = ["off", "on"];

fn on(v: &Option<String>) -> bool {
    v.as_deref() == Some("on")
}

fn on_off(b: bool) -> String {
    if b { "on" } else { "off" }.into()
}

fn defaults() -> LearnerConfig {
    LearnerConfig::default()
}

settings_table! {
    /// A learner's settings as a person gives them (command-line flags, the browser's form,
    /// the JSON API): every field left out keeps [`LearnerConfig::default`]'s value.
    pub struct LearnerSettings, applied to LearnerConfig;
    /// Every learner setting, in the order flags are spelled back
    /// ([`LearnerSettings::flags`]) and listed in `--help`, and applied.
    pub const LEARNER_SETTINGS;

    budget: usize {
        flag: "budget", value: "N", kind: Kind::Count, form: true, label: Some("labels"),
        help: "Ask for at most N labels over the stream. With a budget the defaults below \
               become `--query uncertain --self-label predictor:0.8 --baseline ema:0.9` \
               (chosen by `feedtta experiment budget`); without one they are the paper's \
               FeedTTA",
        bounds: None,
        default: || "every episode".into(),
        apply: |s, c| {
            c.labels.budget = s.budget;
            Ok(())
        },
    }
    method: String {
        flag: "method", value: "METHOD", kind: Kind::Choice(&Method::NAMES), form: true,
        label: None,
        help: "The learner",
        bounds: None,
        default: || defaults().method.name().into(),
        apply: |s, c| {
            if let Some(m) = &s.method {
                c.method = m.parse()?;
            }
            Ok(())
        },
    }
    reg: String {
        flag: "reg", value: "REG", kind: Kind::Choice(&RegKind::NAMES), form: true,
        label: None,
        help: "Gradient regulariser for feedtta and dense",
        bounds: None,
        default: || defaults().reg.kind.name().into(),
        // The regulariser belongs to the feedback learners (FeedTTA and the dense baseline);
        // for the others it is none whatever was asked.
        apply: |s, c| {
            if let Some(reg) = &s.reg {
                c.reg.kind = reg.parse()?;
            }
            if !matches!(c.method, Method::Feedtta | Method::Dense) {
                c.reg.kind = RegKind::None;
            }
            Ok(())
        },
    }
    p: f32 {
        flag: "p", value: "X", kind: Kind::Number, form: true, label: None,
        help: "Reversion rate p (SGR's Bernoulli mask probability)",
        bounds: Some(|| "in (0, 1)".into()),
        default: || defaults().reg.p.to_string(),
        apply: |s, c| {
            c.reg.p = s.p.unwrap_or(c.reg.p);
            Ok(())
        },
    }
    alpha: f32 {
        flag: "alpha", value: "X", kind: Kind::Number, form: true, label: None,
        help: "Reversion magnitude alpha (< 0 for sgr, > 0 for gs; gd uses 0)",
        bounds: Some(|| format!("in [-{MAX_ABS_ALPHA}, {MAX_ABS_ALPHA}]")),
        default: || defaults().reg.alpha.to_string(),
        apply: |s, c| {
            c.reg.alpha = s.alpha.unwrap_or(c.reg.alpha);
            Ok(())
        },
    }
    lr: f32 {
        flag: "lr", value: "X", kind: Kind::Number, form: true, label: None,
        help: "Learning rate",
        bounds: Some(|| format!("in (0, {MAX_LR}]")),
        default: || defaults().lr.to_string(),
        apply: |s, c| {
            c.lr = s.lr.unwrap_or(c.lr);
            Ok(())
        },
    }
    gamma: f32 {
        flag: "gamma", value: "X", kind: Kind::Number, form: false, label: None,
        help: "Discount of the per-step weights gamma^(T-t-1)",
        bounds: Some(|| "in (0, 1]".into()),
        default: || defaults().gamma.to_string(),
        apply: |s, c| {
            c.gamma = s.gamma.unwrap_or(c.gamma);
            Ok(())
        },
    }
    optimizer: String {
        flag: "optimizer", value: "OPTIMIZER", kind: Kind::Choice(&Optimizer::NAMES),
        form: false, label: None,
        help: "sgd (Eq. 6 as written) or adam",
        bounds: None,
        default: || defaults().optimizer.name().into(),
        apply: |s, c| {
            if let Some(o) = &s.optimizer {
                c.optimizer = o.parse()?;
            }
            Ok(())
        },
    }
    clip: f32 {
        flag: "clip", value: "X", kind: Kind::Number, form: false, label: None,
        help: "Clip each episode's gradient to this L2 norm, 0 for none",
        bounds: Some(|| format!("at most {MAX_CLIP}")),
        default: || defaults().max_grad_norm.unwrap_or(0.0).to_string(),
        apply: |s, c| {
            if let Some(clip) = s.clip {
                c.max_grad_norm = Some(clip).filter(|&c| c != 0.0);
            }
            Ok(())
        },
    }
    // With a budget, the settings `experiment budget` chose (on seeds 1–3 of synth:7) are
    // the defaults of the next three: ask where the predictor is least sure, learn from its
    // confident guesses elsewhere, against a reward baseline (FeedTTA's; no other learner
    // reads one). Without a budget, the paper's FeedTTA.
    query: String {
        flag: "query", value: "RULE", kind: Kind::Choice(&Query::NAMES), form: false,
        label: None,
        help: "Which episodes to ask about within the budget: first (the paper's first-K), \
               entropy (ATENA: high mean step entropy) or uncertain (predicted success \
               nearest 0.5)",
        bounds: None,
        default: || "first; uncertain with --budget".into(),
        apply: |s, c| {
            c.labels.query = match s.query.as_deref() {
                Some(q) => q.parse()?,
                None if s.budget.is_some() => Query::Uncertain,
                None => Query::First,
            };
            Ok(())
        },
    }
    self_label: String {
        flag: "self-label", value: "RULE", kind: Kind::Text, form: false, label: None,
        help: "What the learner does with episodes not asked about: none, or \
               predictor[:CONFIDENCE] to learn from the success predictor's own label when \
               it is that sure",
        bounds: None,
        default: || format!("none; predictor:{BUDGET_SELF_LABEL_CONFIDENCE} with --budget"),
        apply: |s, c| {
            c.labels.self_label = match s.self_label.as_deref() {
                Some(l) => l.parse()?,
                None if s.budget.is_some() => SelfLabel::Predictor {
                    confidence: BUDGET_SELF_LABEL_CONFIDENCE,
                },
                None => SelfLabel::None,
            };
            Ok(())
        },
    }
    baseline: String {
        flag: "baseline", value: "RULE", kind: Kind::Text, form: false, label: None,
        help: "Beyond the paper: a reward baseline, ema:DECAY or none",
        bounds: None,
        default: || format!("none; ema:{BUDGET_BASELINE_DECAY} with --budget"),
        apply: |s, c| {
            c.baseline_decay = match s.baseline.as_deref() {
                Some(b) => parse_baseline(b)?,
                None if s.budget.is_some() && c.method == Method::Feedtta => {
                    Some(BUDGET_BASELINE_DECAY)
                }
                None => None,
            };
            Ok(())
        },
    }
    replay: usize {
        flag: "replay", value: "N", kind: Kind::Count, form: false, label: None,
        help: "After each label, N further updates on earlier labels (importance-corrected)",
        bounds: None,
        default: || "0".into(),
        apply: |s, c| {
            c.labels.replay = s.replay.unwrap_or(0);
            Ok(())
        },
    }
    fail_weight: f32 {
        flag: "fail-weight", value: "W", kind: Kind::Number, form: false, label: None,
        help: "Beyond the paper: a fail label's weight relative to a success's \
               (success-weighted steps, for streams where nearly every label is fail)",
        bounds: Some(|| "in [0, 1]".into()),
        default: || "1".into(),
        apply: |s, c| {
            c.fail_weight = s.fail_weight.filter(|&w| w != 1.0);
            Ok(())
        },
    }
    memory: String {
        flag: "memory", value: "ON|OFF", kind: Kind::Choice(&ON_OFF), form: true, label: None,
        help: "Beyond the paper: remember labelled episodes per house (where the agent \
               stopped, what was said, the instruction's words, the path it walked) and let \
               later episodes in the house read them",
        bounds: None,
        default: || "off".into(),
        apply: |s, c| {
            c.memory = on(&s.memory).then(|| s.memory_weight.unwrap_or(DEFAULT_MEMORY_WEIGHT));
            Ok(())
        },
    }
    memory_weight: f32 {
        flag: "memory-weight", value: "W", kind: Kind::Number, form: false, label: None,
        help: "How many logits a fully relevant remembered label is worth (with --memory on)",
        bounds: Some(|| format!("in [0, {MAX_MEMORY_WEIGHT}]")),
        default: || DEFAULT_MEMORY_WEIGHT.to_string(),
        // Read by `memory`'s row: a weight without memory is no memory.
        apply: |_, _| Ok(()),
    }
    map: String {
        flag: "map", value: "ON|OFF", kind: Kind::Choice(&ON_OFF), form: true, label: None,
        help: "Beyond the paper: the house as a map. Per house, every viewpoint the agent \
               stood at, the edges it walked and the objects it saw there; for an \
               instruction that names its goal, the places whose seen objects match it become \
               goals the graph policy can go back to",
        bounds: None,
        default: || "off".into(),
        apply: |s, c| {
            c.map = on(&s.map);
            Ok(())
        },
    }
    places: String {
        flag: "places", value: "ON|OFF", kind: Kind::Choice(&ON_OFF), form: true, label: None,
        help: "Place inputs: per-viewpoint and per-appearance biases on STOP and on each \
               option, neutral at the start, adapted by the learner",
        bounds: None,
        default: || "off".into(),
        apply: |s, c| {
            c.places = on(&s.places);
            Ok(())
        },
    }
    gold_rate: f32 {
        flag: "gold-rate", value: "R", kind: Kind::Number, form: true,
        label: Some("gold rate"),
        help: "Share of episodes whose outcome is known (gold), which score each annotator; \
               a label's update is weighted by its annotator's score, and an annotator \
               scoring below --quarantine is quarantined. 0: nobody is weighed",
        bounds: Some(|| format!("in [0, {MAX_GOLD_RATE}]")),
        default: || defaults().team.gold_rate.to_string(),
        apply: |s, c| {
            c.team.gold_rate = s.gold_rate.unwrap_or(c.team.gold_rate);
            Ok(())
        },
    }
    gold_learn: String {
        flag: "gold-learn", value: "ON|OFF", kind: Kind::Choice(&ON_OFF), form: false,
        label: None,
        help: "Whether the answer to a gold episode also updates the learner",
        bounds: None,
        default: || on_off(defaults().team.gold_learn),
        apply: |s, c| {
            if let Some(g) = &s.gold_learn {
                c.team.gold_learn = g == "on";
            }
            Ok(())
        },
    }
    quarantine: f32 {
        flag: "quarantine", value: "ACCURACY", kind: Kind::Number, form: false, label: None,
        help: "Quarantine an annotator whose estimated accuracy on gold, (right + 2) / \
               (gold + 2), falls below this: their labels stay in the log, not applied",
        bounds: Some(|| "in [0, 1)".into()),
        default: || defaults().team.quarantine_below.to_string(),
        apply: |s, c| {
            c.team.quarantine_below = s.quarantine.unwrap_or(c.team.quarantine_below);
            Ok(())
        },
    }
    alarm_window: usize {
        flag: "alarm-window", value: "N", kind: Kind::Count, form: false, label: None,
        help: "Plasticity alarm (with gold): over the last N gold episodes, the adapted \
               policy's SR against the base policy's on the same episodes",
        bounds: Some(|| "in [1, 1000]".into()),
        default: || defaults().team.alarm_window.to_string(),
        apply: |s, c| {
            c.team.alarm_window = s.alarm_window.unwrap_or(c.team.alarm_window);
            Ok(())
        },
    }
    alarm_margin: f32 {
        flag: "alarm-margin", value: "POINTS", kind: Kind::Number, form: false, label: None,
        help: "The alarm fires when that SR is below the base's by more than this many points",
        bounds: Some(|| "in [0, 100]".into()),
        default: || defaults().team.alarm_margin.to_string(),
        apply: |s, c| {
            c.team.alarm_margin = s.alarm_margin.unwrap_or(c.team.alarm_margin);
            Ok(())
        },
    }
    freeze_on_alarm: String {
        flag: "freeze-on-alarm", value: "ON|OFF", kind: Kind::Choice(&ON_OFF), form: true,
        label: Some("freeze on alarm"),
        help: "Stop updates when the alarm fires, until a person resumes them",
        bounds: None,
        default: || "off".into(),
        apply: |s, c| {
            c.team.freeze_on_alarm = on(&s.freeze_on_alarm);
            Ok(())
        },
    }
    overlap: usize {
        flag: "overlap", value: "K", kind: Kind::Count, form: true,
        label: Some("people per episode"),
        help: "People asked about each episode before it is learned from; their answers \
               merge into one label (--merge). With adapt: that many members of a team oracle",
        bounds: Some(|| "in [1, 10]".into()),
        default: || "1".into(),
        apply: |s, c| {
            c.team.overlap = s.overlap.unwrap_or(c.team.overlap);
            Ok(())
        },
    }
    merge: String {
        flag: "merge", value: "RULE", kind: Kind::Choice(&MERGE_RULES), form: false,
        label: None,
        help: "How the answers to one episode become one label: majority (ties go to the \
               side that weighs more) or dawid-skene (EM over every episode answered so far)",
        bounds: None,
        default: || "majority".into(),
        apply: |s, c| {
            if let Some(m) = &s.merge {
                c.team.merge = m.parse().map_err(|reason| LearnError::BadSetting {
                    name: "merge".into(),
                    value: m.clone(),
                    reason,
                })?;
            }
            Ok(())
        },
    }
}

impl LearnerSettings {
    /// The checked config: every row applied to [`LearnerConfig::default`] in the table's
    /// order, then the values checked together.
    pub fn config(&self) -> Result<LearnerConfig, LearnError> {
        let mut learner = LearnerConfig::default();
        self.apply(&mut learner)?;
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
            ("map", "on"),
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
        assert_eq!(LEARNER_SETTINGS.len(), 26);
        let mut names: Vec<&str> = LEARNER_SETTINGS.iter().map(|s| s.name).collect();
        names.sort();
        names.dedup();
        assert_eq!(names.len(), 26, "each setting once");
        assert!(s.set("method", "nope").is_err());
        assert!(s.set("lr", "fast").is_err());
        assert!(matches!(
            s.set("lrr", "1"),
            Err(LearnError::UnknownSetting(_))
        ));
    }
}
