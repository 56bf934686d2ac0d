//! Which episodes to ask a person (or oracle) about, and what happens to the others:
//! `--budget`, `--query`, `--self-label` and `--replay`.
//!
//! The defaults (no budget, `first`, no self-labels, no replay) ask about every episode and
//! learn nothing else: exactly the paper's FeedTTA.

use std::collections::VecDeque;

use serde::{Deserialize, Serialize};

use crate::learn::core::names::{by_name, name_of, names};
use crate::learn::core::{LearnError, LearnerState, take};
use crate::oracle::Feedback;

/// How episodes are chosen to be asked about.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Query {
    /// The first N episodes of the stream (the paper's first-K).
    #[default]
    First,
    /// ATENA's rule: episodes whose mean step entropy is high.
    Entropy,
    /// Prodigy's `prefer_uncertain`: episodes whose predicted success is nearest 0.5.
    Uncertain,
}

impl Query {
    /// Every rule with its name.
    pub const ALL: [(Query, &'static str); 3] = [
        (Query::First, "first"),
        (Query::Entropy, "entropy"),
        (Query::Uncertain, "uncertain"),
    ];
    pub const NAMES: [&'static str; 3] = names(&Query::ALL);
}

impl std::str::FromStr for Query {
    type Err = LearnError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        by_name(&Query::ALL, s).ok_or_else(|| {
            LearnError::BadLabels(format!(
                "unknown query `{s}` (expected first, entropy or uncertain)"
            ))
        })
    }
}

impl std::fmt::Display for Query {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(name_of(&Query::ALL, *self))
    }
}

/// What the learner does with an episode nobody was asked about.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SelfLabel {
    /// Nothing.
    #[default]
    None,
    /// Learns from the success predictor's own label when its guess is at least
    /// `confidence` one way or the other (ATENA's self-active learning).
    Predictor { confidence: f32 },
}

impl SelfLabel {
    /// The label for an episode nobody was asked about, whose predicted success is `guess`.
    pub fn label(self, guess: f32) -> Option<Feedback> {
        match self {
            SelfLabel::None => None,
            SelfLabel::Predictor { confidence } if guess >= confidence => Some(Feedback::Success),
            SelfLabel::Predictor { confidence } if guess <= 1.0 - confidence => {
                Some(Feedback::Fail)
            }
            SelfLabel::Predictor { .. } => None,
        }
    }
}

/// The confidence `--self-label predictor` uses when none is given.
pub const DEFAULT_CONFIDENCE: f32 = 0.8;

impl std::str::FromStr for SelfLabel {
    type Err = LearnError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let bad = || {
            LearnError::BadLabels(format!(
                "invalid self-label `{s}` (expected none or predictor[:CONFIDENCE] with \
                 CONFIDENCE in [0.5, 1))"
            ))
        };
        match s {
            "none" => Ok(SelfLabel::None),
            "predictor" => Ok(SelfLabel::Predictor {
                confidence: DEFAULT_CONFIDENCE,
            }),
            _ => {
                let c: f32 = s
                    .strip_prefix("predictor:")
                    .and_then(|c| c.parse().ok())
                    .ok_or_else(bad)?;
                if (0.5..1.0).contains(&c) {
                    Ok(SelfLabel::Predictor { confidence: c })
                } else {
                    Err(bad())
                }
            }
        }
    }
}

impl std::fmt::Display for SelfLabel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            SelfLabel::None => f.write_str("none"),
            SelfLabel::Predictor { confidence } => write!(f, "predictor:{confidence}"),
        }
    }
}

/// The largest `--replay` accepted: each replayed update costs about one rollout.
pub const MAX_REPLAY: usize = 32;

/// The labels a learner asks for and how it reuses them.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct LabelConfig {
    /// The most labels asked over the stream (`None`: every episode).
    pub budget: Option<usize>,
    pub query: Query,
    pub self_label: SelfLabel,
    /// Further updates on earlier labelled episodes after each label.
    pub replay: usize,
}

impl LabelConfig {
    pub fn is_default(&self) -> bool {
        *self == LabelConfig::default()
    }

    pub fn check(self) -> Result<LabelConfig, LearnError> {
        if self.replay > MAX_REPLAY {
            return Err(LearnError::BadLabels(format!(
                "--replay {} is more than {MAX_REPLAY}",
                self.replay
            )));
        }
        if let SelfLabel::Predictor { confidence } = self.self_label
            && !(0.5..1.0).contains(&confidence)
        {
            return Err(LearnError::BadLabels(format!(
                "self-label confidence {confidence} is outside [0.5, 1)"
            )));
        }
        Ok(self)
    }

    /// `budget 200, query entropy, self-label predictor:0.8, replay 4` (empty for defaults).
    pub fn describe(&self) -> String {
        let mut parts = Vec::new();
        if let Some(b) = self.budget {
            parts.push(format!("budget {b}"));
        }
        if self.query != Query::First {
            parts.push(format!("query {}", self.query));
        }
        if self.self_label != SelfLabel::None {
            parts.push(format!("self-label {}", self.self_label));
        }
        if self.replay > 0 {
            parts.push(format!("replay {}", self.replay));
        }
        parts.join(", ")
    }
}

/// Scores remembered to place the next one among (the adaptive threshold).
const WINDOW: usize = 128;
/// Episodes asked about unconditionally at the start (the threshold has nothing to go on).
const WARM_UP: usize = 8;
const PREFIX: &str = "query.";

/// Decides episode by episode whether to ask, keeping within the budget. For `entropy` and
/// `uncertain` the threshold adapts so the budget lasts the stream: an episode is asked
/// about when its score ranks within the top `q` of the last [`WINDOW`] scores, `q` being
/// the budget left over the episodes left (ties count half).
#[derive(Debug, Clone, Default)]
pub struct Asker {
    used: usize,
    window: VecDeque<f32>,
}

impl Asker {
    /// Labels asked so far.
    pub fn used(&self) -> usize {
        self.used
    }

    /// Whether to ask about an episode with score `score` (higher: more worth asking),
    /// `remaining` episodes being left including this one.
    pub fn would_ask(&self, config: &LabelConfig, score: f32, remaining: usize) -> bool {
        match config.budget {
            None => true,
            Some(b) if self.used >= b => false,
            Some(b) => match config.query {
                Query::First => true,
                Query::Entropy | Query::Uncertain => {
                    let left = (b - self.used) as f64;
                    let q = left / remaining.max(1) as f64;
                    if q >= 1.0 || self.window.len() < WARM_UP {
                        true
                    } else {
                        let above = self.window.iter().filter(|&&w| w > score).count() as f64;
                        let tied = self.window.iter().filter(|&&w| w == score).count() as f64;
                        above + 0.5 * tied < q * self.window.len() as f64
                    }
                }
            },
        }
    }

    /// Records an episode's score and whether it was asked about.
    pub fn record(&mut self, config: &LabelConfig, score: f32, asked: bool) {
        if config.query != Query::First {
            self.window.push_back(score);
            if self.window.len() > WINDOW {
                self.window.pop_front();
            }
        }
        self.used += usize::from(asked);
    }

    pub fn state(&self, out: &mut LearnerState) {
        out.insert(format!("{PREFIX}used"), vec![self.used as f32]);
        out.insert(
            format!("{PREFIX}window"),
            self.window.iter().copied().collect(),
        );
    }

    /// From [`Asker::state`]; a state without its keys (written before it existed) starts
    /// afresh.
    pub fn restore(&mut self, state: &LearnerState) -> Result<(), LearnError> {
        let key = format!("{PREFIX}used");
        if !state.contains_key(&key) {
            *self = Asker::default();
            return Ok(());
        }
        self.used = take(state, &key, Some(1))?[0] as usize;
        self.window = take(state, &format!("{PREFIX}window"), None)?.into();
        if self.window.len() > WINDOW {
            return Err(LearnError::BadState(format!(
                "`{PREFIX}window` has {} values, at most {WINDOW} expected",
                self.window.len()
            )));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Decides and records, as a learner does over one episode.
    fn ask(a: &mut Asker, config: &LabelConfig, score: f32, remaining: usize) -> bool {
        let yes = a.would_ask(config, score, remaining);
        a.record(config, score, yes);
        yes
    }

    #[test]
    fn parses_flags() {
        assert_eq!("entropy".parse::<Query>().unwrap(), Query::Entropy);
        assert!("most".parse::<Query>().is_err());
        assert_eq!(
            "predictor".parse::<SelfLabel>().unwrap(),
            SelfLabel::Predictor { confidence: 0.8 }
        );
        assert_eq!(
            "predictor:0.9".parse::<SelfLabel>().unwrap(),
            SelfLabel::Predictor { confidence: 0.9 }
        );
        assert!("predictor:1.5".parse::<SelfLabel>().is_err());
        assert!("predictor:0.3".parse::<SelfLabel>().is_err());
    }

    #[test]
    fn never_exceeds_the_budget_and_spreads_it() {
        for query in [Query::First, Query::Entropy, Query::Uncertain] {
            let config = LabelConfig {
                budget: Some(50),
                query,
                ..LabelConfig::default()
            };
            let mut asker = Asker::default();
            let total = 1000;
            let mut asked = Vec::new();
            for i in 0..total {
                let score = ((i * 7919) % 101) as f32;
                if ask(&mut asker, &config, score, total - i) {
                    asked.push(i);
                }
            }
            assert!(asker.used() <= 50, "{query:?}: {}", asker.used());
            assert_eq!(asked.len(), asker.used());
            if query == Query::First {
                assert_eq!(asked, (0..50).collect::<Vec<_>>());
            } else {
                // Spread over the stream, not spent at its start.
                assert!(asked.iter().any(|&i| i > total / 2), "{query:?}: {asked:?}");
                assert!(asker.used() >= 40, "{query:?}: only {}", asker.used());
            }
        }
    }

    #[test]
    fn state_round_trips() {
        let config = LabelConfig {
            budget: Some(10),
            query: Query::Entropy,
            ..LabelConfig::default()
        };
        let mut a = Asker::default();
        for i in 0..30 {
            ask(&mut a, &config, i as f32 * 0.37 % 1.0, 100 - i);
        }
        let mut s = LearnerState::new();
        a.state(&mut s);
        let mut b = Asker::default();
        b.restore(&s).unwrap();
        for i in 30..60 {
            let x = i as f32 * 0.37 % 1.0;
            assert_eq!(
                ask(&mut a, &config, x, 100 - i),
                ask(&mut b, &config, x, 100 - i)
            );
        }
    }
}
