//! The paper's analyses as named lists of variants of the default run: which runs each
//! experiment is made of (`feedtta experiment NAME`).

use super::Variant;
use crate::learn::labels::agreement::Merge;
use crate::learn::run::adapt::{AdaptConfig, Order};
use crate::learn::{LearnError, LearnerSettings, Method, RegKind};
use crate::oracle::OracleSpec;

#[derive(Debug, thiserror::Error)]
pub enum ExperimentError {
    #[error("unknown experiment `{name}` (expected one of {} or all)", NAMES.join(", "))]
    Unknown { name: String },
    #[error("{label}: {source}")]
    BadVariant { label: String, source: LearnError },
}

pub const NAMES: &[&str] = &[
    "methods",
    "regularizers",
    "feedback-accuracy",
    "first-k",
    "interval",
    "forgetting",
    "dense",
    "order",
    "grid",
    "path-length",
    "exploration",
    "budget",
    "annotators",
];

/// The gold rate of `experiment annotators` (the 5 %).
pub const ANNOTATORS_GOLD_RATE: f32 = 0.05;

/// Label budgets of `experiment budget` (`None`: every episode).
pub const BUDGETS: [Option<usize>; 5] = [Some(50), Some(100), Some(200), Some(400), None];

/// The confidence self-labels need in `experiment budget` (tuned on seeds 1–3 of synth:7
/// among 0.6–0.9): the budgeted default.
pub const SELF_LABEL_CONFIDENCE: f32 = crate::learn::core::config::BUDGET_SELF_LABEL_CONFIDENCE;

/// The `--replay` of `experiment budget`.
pub const BUDGET_REPLAY: usize = 4;

/// The learning rate of ATENA's entropy update (see `methods`).
pub const ATENA_LR: f32 = 1e-4;

/// The default FeedTTA+SGR run (`feedtta adapt`'s defaults), which every variant modifies.
pub fn base_config(episodes: Option<usize>) -> AdaptConfig {
    AdaptConfig {
        episodes,
        ..AdaptConfig::default()
    }
}

/// The `adapt` flags that spell out `config`'s learner settings, for the tables' captions.
pub fn default_flags(config: &AdaptConfig) -> String {
    let l = &config.learner;
    format!(
        "--rollout {} --lr {} --gamma {} --clip {} --reg {} --p {} --alpha {} --oracle {}",
        config.rollout,
        l.lr,
        l.gamma,
        l.max_grad_norm.unwrap_or(0.0),
        serde_json::to_value(l.reg.kind)
            .ok()
            .and_then(|v| v.as_str().map(str::to_string))
            .unwrap_or_default(),
        l.reg.p,
        l.reg.alpha,
        config.oracle
    )
}

/// A team oracle of `experiment annotators`, parsed.
fn team_spec(team: &str) -> Result<OracleSpec, ExperimentError> {
    team.parse().map_err(
        |e: crate::oracle::OracleError| ExperimentError::BadVariant {
            label: team.to_string(),
            source: LearnError::BadSetting {
                name: "oracle".into(),
                value: team.into(),
                reason: e.to_string(),
            },
        },
    )
}

fn variant(
    label: &str,
    flags: &str,
    base: &AdaptConfig,
    edit: impl FnOnce(&mut AdaptConfig),
) -> Result<Variant, ExperimentError> {
    let mut config = base.clone();
    edit(&mut config);
    config.learner = config
        .learner
        .check()
        .map_err(|source| ExperimentError::BadVariant {
            label: label.to_string(),
            source,
        })?;
    Ok(Variant {
        label: label.to_string(),
        flags: flags.to_string(),
        config,
    })
}

pub fn variants(name: &str, base: &AdaptConfig) -> Result<Vec<Variant>, ExperimentError> {
    let method = |m: Method| {
        move |c: &mut AdaptConfig| {
            c.learner.method = m;
            if m != Method::Feedtta && m != Method::Dense {
                c.learner.reg.kind = RegKind::None;
            }
        }
    };
    let reg = |k: RegKind, alpha: f32| {
        move |c: &mut AdaptConfig| {
            c.learner.reg.kind = k;
            c.learner.reg.alpha = alpha;
        }
    };
    let oracle = |o: OracleSpec| move |c: &mut AdaptConfig| c.oracle = o;
    let mut v = Vec::new();
    match name {
        "methods" => {
            v.push(variant(
                "none",
                "--method none",
                base,
                method(Method::None),
            )?);
            // Entropy minimisation needs a smaller step: 1e-4 was the best of 1e-5, 1e-4 and
            // 1e-3 for both on synth:7 (at FeedTTA's 3e-3 they collapse).
            let entropy_lr = |m: Method| {
                move |c: &mut AdaptConfig| {
                    method(m)(c);
                    c.learner.lr = 1e-4;
                }
            };
            v.push(variant(
                "tent",
                "--method tent --lr 0.0001",
                base,
                entropy_lr(Method::Tent),
            )?);
            v.push(variant(
                "fstta",
                "--method fstta --lr 0.0001",
                base,
                entropy_lr(Method::Fstta),
            )?);
            v.push(variant(
                "atena",
                &format!("--method atena --lr {ATENA_LR}"),
                base,
                |c| {
                    method(Method::Atena)(c);
                    c.learner.lr = ATENA_LR;
                },
            )?);
            v.push(variant(
                "feedtta + sgr",
                "--method feedtta --reg sgr",
                base,
                |_| {},
            )?);
        }
        "budget" => {
            // Each rule as the flags a person would type, turned into a learner by the same
            // path `adapt` takes, so the captions reproduce the runs exactly. Rules other
            // than the budgeted default spell out what they leave off (with a budget,
            // `--query`, `--self-label` and `--baseline` have budgeted defaults).
            let rule =
                |query: &str, self_label: String, baseline: &str, replay: usize| LearnerSettings {
                    query: Some(query.into()),
                    self_label: Some(self_label),
                    baseline: Some(baseline.into()),
                    replay: (replay > 0).then_some(replay),
                    ..LearnerSettings::default()
                };
            let confident = format!("predictor:{SELF_LABEL_CONFIDENCE}");
            let none = || "none".to_string();
            let rules = [
                ("first (paper)", rule("first", none(), "none", 0)),
                ("entropy", rule("entropy", none(), "none", 0)),
                ("uncertain", rule("uncertain", none(), "none", 0)),
                (
                    "first + replay",
                    rule("first", none(), "none", BUDGET_REPLAY),
                ),
                (
                    "uncertain + self-labels",
                    rule("uncertain", confident.clone(), "none", 0),
                ),
                (
                    "uncertain + self-labels + replay",
                    rule("uncertain", confident.clone(), "none", BUDGET_REPLAY),
                ),
                (
                    "default with --budget (+ baseline ema:0.9)",
                    rule("uncertain", confident.clone(), "ema:0.9", 0),
                ),
                // The memory of labelled episodes (issue 23) on the budgeted default: it
                // keeps only the labels a person gave, so a budget bounds it too.
                (
                    "default with --budget, memory",
                    LearnerSettings {
                        memory: Some("on".into()),
                        ..rule("uncertain", confident.clone(), "ema:0.9", 0)
                    },
                ),
                (
                    "default with --budget, places + memory",
                    LearnerSettings {
                        memory: Some("on".into()),
                        places: Some("on".into()),
                        ..rule("uncertain", confident.clone(), "ema:0.9", 0)
                    },
                ),
                // The house as a map (issue 34) beside the memory: the map keeps every walk,
                // labelled or not, so a budget bounds only what the labels add to it.
                (
                    "default with --budget, memory + map",
                    LearnerSettings {
                        memory: Some("on".into()),
                        map: Some("on".into()),
                        ..rule("uncertain", confident, "ema:0.9", 0)
                    },
                ),
                (
                    "atena",
                    LearnerSettings {
                        method: Some("atena".into()),
                        lr: Some(ATENA_LR),
                        query: Some("entropy".into()),
                        self_label: Some("predictor".into()),
                        ..LearnerSettings::default()
                    },
                ),
            ];
            for (name, settings) in rules {
                for budget in BUDGETS {
                    let label = match budget {
                        Some(n) => format!("{name}, {n} labels"),
                        None => format!("{name}, all labels"),
                    };
                    let settings = LearnerSettings {
                        budget,
                        ..settings.clone()
                    };
                    let learner =
                        settings
                            .config()
                            .map_err(|source| ExperimentError::BadVariant {
                                label: label.clone(),
                                source,
                            })?;
                    v.push(variant(&label, &settings.flags(), base, |c| {
                        c.learner = learner
                    })?);
                }
            }
        }
        "regularizers" => {
            v.push(variant(
                "none",
                "--reg none",
                base,
                reg(RegKind::None, 0.0),
            )?);
            v.push(variant(
                "gd (alpha 0)",
                "--reg gd",
                base,
                reg(RegKind::Gd, 0.0),
            )?);
            v.push(variant(
                "gs (alpha +0.2)",
                "--reg gs --alpha 0.2",
                base,
                reg(RegKind::Gs, 0.2),
            )?);
            v.push(variant(
                "sgr (alpha -0.2)",
                "--reg sgr --alpha -0.2",
                base,
                |_| {},
            )?);
        }
        "annotators" => {
            // Each team with gold (weighed, quarantined) and without (every label at face
            // value), every label and a budget of 200.
            for budget in [None, Some(200)] {
                for team in ["team:gt,gt", "team:gt,gt,inverted", "team:gt,gt,noisy:0.7"] {
                    for gold in [ANNOTATORS_GOLD_RATE, 0.0] {
                        let spec = team_spec(team)?;
                        let mut settings = LearnerSettings {
                            budget,
                            ..LearnerSettings::default()
                        };
                        if gold > 0.0 {
                            settings.gold_rate = Some(gold);
                        }
                        let learner =
                            settings
                                .config()
                                .map_err(|source| ExperimentError::BadVariant {
                                    label: team.to_string(),
                                    source,
                                })?;
                        let label = format!(
                            "{team}, {}, {}",
                            if gold > 0.0 { "gold 5 %" } else { "no gold" },
                            budget.map_or("all labels".to_string(), |b| format!("{b} labels"))
                        );
                        let mut flags = format!("--oracle {team}");
                        if gold > 0.0 {
                            flags += &format!(" --gold-rate {gold}");
                        }
                        if let Some(b) = budget {
                            flags += &format!(" --budget {b}");
                        }
                        v.push(variant(&label, &flags, base, |c| {
                            c.oracle = spec;
                            c.learner = learner;
                        })?);
                    }
                }
            }
            // Two of the three asked about every episode, their answers merged.
            for merge in [Merge::Majority, Merge::DawidSkene] {
                let team = "team:gt,gt,noisy:0.7";
                let spec = team_spec(team)?;
                let label = format!("{team}, gold 5 %, overlap 2 ({merge}), all labels");
                let flags = format!(
                    "--oracle {team} --gold-rate {ANNOTATORS_GOLD_RATE} --overlap 2 --merge {merge}"
                );
                v.push(variant(&label, &flags, base, |c| {
                    c.oracle = spec;
                    c.learner.team.gold_rate = ANNOTATORS_GOLD_RATE;
                    c.learner.team.overlap = 2;
                    c.learner.team.merge = merge;
                })?);
            }
        }
        "feedback-accuracy" => {
            for a in [0.5, 0.6, 0.7, 0.8, 0.9, 1.0] {
                let spec = if a == 1.0 {
                    OracleSpec::Gt
                } else {
                    OracleSpec::Noisy { accuracy: a }
                };
                v.push(variant(
                    &format!("{:.0} %", a * 100.0),
                    &format!("--oracle {spec}"),
                    base,
                    oracle(spec.clone()),
                )?);
            }
        }
        "first-k" => {
            for f in [0.1, 0.2, 0.4, 0.6, 0.8, 1.0] {
                let spec = OracleSpec::FirstK { fraction: f };
                v.push(variant(
                    &format!("first {:.0} %", f * 100.0),
                    &format!("--oracle {spec}"),
                    base,
                    oracle(spec.clone()),
                )?);
            }
        }
        "interval" => {
            for k in [1, 2, 4, 10, 20, 100] {
                let spec = OracleSpec::Interval { every: k };
                v.push(variant(
                    &format!("every {k}"),
                    &format!("--oracle {spec}"),
                    base,
                    oracle(spec.clone()),
                )?);
            }
        }
        "forgetting" => {
            v.push(variant("feedtta + sgr", "--eval-seen", base, |c| {
                c.eval_seen = true
            })?);
        }
        "dense" => {
            v.push(variant(
                "binary feedback (feedtta + sgr)",
                "--method feedtta",
                base,
                |_| {},
            )?);
            v.push(variant(
                "dense distance reward",
                "--method dense",
                base,
                method(Method::Dense),
            )?);
        }
        "order" => {
            v.push(variant("general", "--order general", base, |c| {
                c.order = Order::General
            })?);
            v.push(variant("continual", "--order continual", base, |c| {
                c.order = Order::Continual
            })?);
            v.push(variant("per-scene", "--order per-scene", base, |c| {
                c.order = Order::PerScene
            })?);
        }
        "grid" => {
            for p in [0.01, 0.05, 0.1, 0.2, 0.3] {
                for alpha in [-0.01, -0.025, -0.05, -0.075, -0.1, -0.2, -0.3] {
                    v.push(variant(
                        &format!("p {p} alpha {alpha}"),
                        &format!("--p {p} --alpha {alpha}"),
                        base,
                        |c| {
                            c.learner.reg.p = p;
                            c.learner.reg.alpha = alpha;
                        },
                    )?);
                }
            }
        }
        "path-length" | "exploration" => {
            v.push(variant("feedtta + sgr", "", base, |_| {})?);
        }
        _ => {
            return Err(ExperimentError::Unknown {
                name: name.to_string(),
            });
        }
    }
    Ok(v)
}
