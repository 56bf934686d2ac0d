//! A team's labels weighed before they are learned from: gold episodes (whose outcome the
//! world knows) score each annotator, the score weights their labels' updates, and an
//! annotator whose score falls below a bound is quarantined (their labels are kept, not
//! applied).
//!
//! Choices the issue leaves open, made as a labelling team would expect:
//! - **Which episodes are gold** is drawn per stream position from the run's seed
//!   ([`is_gold`]), so a replay, an undo or a second tab sees the same ones, and nothing on
//!   screen tells them apart.
//! - **An annotator's accuracy** is the mean of a Beta posterior that starts from
//!   [`TRUST_PRIOR`] right gold answers and no wrong ones: p̂ = (right + 2) / (gold + 2). A new
//!   annotator is trusted fully, one wrong answer among few does not silence anyone, and three
//!   wrong answers with none right bring p̂ to 0.4.
//! - **The weight** of a label is 2·p̂ − 1 (clamped to [0, 1]): the expected agreement of the
//!   label's sign with the truth's, so an update's expected direction is the truth's scaled
//!   by how far the annotator can be trusted. A perfect annotator's weight stays 1, so with
//!   honest people every update is the paper's.
//! - **Quarantine** is p̂ < the bound ([`TeamConfig::quarantine_below`], 0.5: worse than a
//!   coin). It lasts: a quarantined annotator's later answers are logged and scored on gold,
//!   never applied, until a person vouches for them (`session reapply`), which makes every
//!   answer of theirs again at full weight and stops weighing them.
//!
//! Everything here is learner state ([`Team::state`]): undo, checkpoints and replay restore
//! it with the parameters.

use std::collections::BTreeMap;

use rand::RngExt;
use serde::{Deserialize, Serialize};

use crate::learn::core::LearnerState;
use crate::learn::core::seeds::rng;
use crate::learn::labels::agreement::Merge;

/// Right gold answers every annotator starts with (the weight's prior trust).
pub const TRUST_PRIOR: f32 = 2.0;

/// The generator purposes gold draws come from (one per stream position).
const GOLD_PURPOSE: u64 = 3_000_000;

/// How a team's labels are checked: the share of gold episodes, whether a gold answer also
/// teaches the learner, and the quarantine bound. The default (no gold) weighs nobody and is
/// left out of every record, so earlier runs keep their bytes.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TeamConfig {
    /// Share of episodes whose outcome is known, in [0, 0.5].
    pub gold_rate: f32,
    /// Whether the answer to a gold episode updates the learner like any other label.
    pub gold_learn: bool,
    /// An annotator whose estimated accuracy falls below this is quarantined, in [0, 1).
    pub quarantine_below: f32,
    /// The plasticity alarm ([`super::health`]): over the last this many gold episodes...
    #[serde(default = "default_alarm_window")]
    pub alarm_window: usize,
    /// ... the adapted policy's SR below the base policy's by more than this many points.
    #[serde(default = "default_alarm_margin")]
    pub alarm_margin: f32,
    /// Whether the alarm stops updates until a person resumes them.
    #[serde(default)]
    pub freeze_on_alarm: bool,
    /// People asked about each episode before it is learned from (`--overlap K`), their
    /// answers merged by `merge` ([`super::agreement`]); 1: one answer each.
    #[serde(default = "one", skip_serializing_if = "is_one")]
    pub overlap: usize,
    #[serde(default = "majority", skip_serializing_if = "is_majority")]
    pub merge: Merge,
}

/// The most people asked about one episode.
pub const MAX_OVERLAP: usize = 10;

fn one() -> usize {
    1
}

fn is_one(k: &usize) -> bool {
    *k == 1
}

fn majority() -> Merge {
    Merge::Majority
}

fn is_majority(m: &Merge) -> bool {
    *m == Merge::Majority
}

/// The alarm's window by default: ten gold episodes (200 episodes at 5 % gold).
pub const DEFAULT_ALARM_WINDOW: usize = 10;

/// The alarm's margin by default, in SR points: two of ten gold episodes lost beyond the base.
pub const DEFAULT_ALARM_MARGIN: f32 = 20.0;

fn default_alarm_window() -> usize {
    DEFAULT_ALARM_WINDOW
}

fn default_alarm_margin() -> f32 {
    DEFAULT_ALARM_MARGIN
}

impl Default for TeamConfig {
    fn default() -> Self {
        TeamConfig {
            gold_rate: 0.0,
            gold_learn: true,
            quarantine_below: 0.5,
            alarm_window: DEFAULT_ALARM_WINDOW,
            alarm_margin: DEFAULT_ALARM_MARGIN,
            freeze_on_alarm: false,
            overlap: 1,
            merge: Merge::Majority,
        }
    }
}

/// The largest gold rate accepted: beyond half, most of a person's work tests them.
pub const MAX_GOLD_RATE: f32 = 0.5;

impl TeamConfig {
    pub fn is_default(&self) -> bool {
        *self == TeamConfig::default()
    }

    /// Whether annotators are weighed at all (gold episodes exist).
    pub fn active(&self) -> bool {
        self.gold_rate > 0.0
    }

    /// Whether several people answer each episode.
    pub fn overlapping(&self) -> bool {
        self.overlap > 1
    }

    /// Checked: the rate in [0, 0.5], the bound in [0, 1).
    pub fn check(self) -> Result<TeamConfig, crate::learn::core::LearnError> {
        let bad =
            |name: &str, value: f32, reason: &str| crate::learn::core::LearnError::BadSetting {
                name: name.into(),
                value: value.to_string(),
                reason: reason.into(),
            };
        if !(0.0..=MAX_GOLD_RATE).contains(&self.gold_rate) {
            return Err(bad(
                "gold_rate",
                self.gold_rate,
                "must lie in [0, 0.5] (the share of episodes that are gold)",
            ));
        }
        if !(1..=MAX_OVERLAP).contains(&self.overlap) {
            return Err(bad(
                "overlap",
                self.overlap as f32,
                "must lie in [1, 10] (people per episode)",
            ));
        }
        if !(1..=1000).contains(&self.alarm_window) {
            return Err(bad(
                "alarm_window",
                self.alarm_window as f32,
                "must lie in [1, 1000] (gold episodes)",
            ));
        }
        if !(0.0..=100.0).contains(&self.alarm_margin) {
            return Err(bad(
                "alarm_margin",
                self.alarm_margin,
                "must lie in [0, 100] (SR points)",
            ));
        }
        if !(0.0..1.0).contains(&self.quarantine_below) {
            return Err(bad(
                "quarantine",
                self.quarantine_below,
                "must lie in [0, 1) (an accuracy)",
            ));
        }
        Ok(self)
    }

    /// One phrase for people (empty without gold or overlap).
    pub fn describe(&self) -> String {
        let overlap = match self.overlapping() {
            true => format!("{} people per episode ({})", self.overlap, self.merge),
            false => String::new(),
        };
        if !self.active() {
            return overlap;
        }
        let sep = if overlap.is_empty() { "" } else { ", " };
        overlap
            + sep
            + &format!(
                "gold {} % ({}), quarantine below {}{}",
                // Rounded: 0.3 as f32 is 30.000002 %.
                format!("{:.2}", self.gold_rate * 100.0)
                    .trim_end_matches('0')
                    .trim_end_matches('.'),
                if self.gold_learn {
                    "learned from"
                } else {
                    "not learned from"
                },
                self.quarantine_below,
                if self.freeze_on_alarm {
                    ", freeze on alarm"
                } else {
                    ""
                }
            )
    }
}

/// Whether stream episode `index` of a run seeded `seed` is gold at `rate`.
pub fn is_gold(seed: u64, index: usize, rate: f32) -> bool {
    rate > 0.0 && rng(seed, GOLD_PURPOSE + index as u64).random::<f32>() < rate
}

/// What is known of one annotator.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Annotator {
    /// Answers given (gold and not).
    pub labels: usize,
    pub gold_right: usize,
    pub gold_wrong: usize,
    /// Their label count when quarantined.
    pub quarantined_at: Option<usize>,
}

impl Annotator {
    /// p̂ = (right + prior) / (gold + prior).
    pub fn accuracy_estimate(&self) -> f32 {
        let gold = (self.gold_right + self.gold_wrong) as f32;
        (self.gold_right as f32 + TRUST_PRIOR) / (gold + TRUST_PRIOR)
    }

    /// Their answers' share right on gold, if they answered any.
    pub fn gold_accuracy(&self) -> Option<f64> {
        let gold = self.gold_right + self.gold_wrong;
        (gold > 0).then(|| self.gold_right as f64 / gold as f64)
    }

    /// What their label's update is scaled by: 2·p̂ − 1 in [0, 1]; 0 once quarantined.
    pub fn weight(&self) -> f32 {
        self.label_weight(0.5)
    }

    /// The weight of one of their labels that the success predictor finds right with
    /// probability `agree`: 2·P(label right | p̂, agree) − 1 in [0, 1], where
    /// P = p̂·agree / (p̂·agree + (1 − p̂)(1 − agree)) (one E-step of Dawid–Skene with the
    /// predictor as the prior on the truth). A perfect record keeps weight 1 whatever the
    /// predictor says; an unsure predictor (0.5) leaves 2·p̂ − 1.
    pub fn label_weight(&self, agree: f32) -> f32 {
        if self.quarantined_at.is_some() {
            return 0.0;
        }
        let p = self.accuracy_estimate();
        let agree = agree.clamp(0.0, 1.0);
        let right = p * agree;
        let wrong = (1.0 - p) * (1.0 - agree);
        if right + wrong <= 0.0 {
            return 0.0;
        }
        (2.0 * right / (right + wrong) - 1.0).clamp(0.0, 1.0)
    }
}

/// The team as the learner knows it, by annotator name.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Team {
    members: BTreeMap<String, Annotator>,
}

/// The name an unnamed annotator is kept under.
pub const UNNAMED: &str = "unnamed";

/// The name the learner weighs merged labels under (`--overlap K`); no person may take it.
pub const MERGED: &str = "merged";

impl Team {
    pub fn get(&self, name: &str) -> Option<&Annotator> {
        self.members.get(name)
    }

    /// Counts one answer by `name`; on a gold episode, `correct` says whether it matched the
    /// known outcome. Returns the weight the answer's update gets, after its gold check (so
    /// the answer that reveals an annotator is already discounted).
    pub fn answer(
        &mut self,
        name: &str,
        correct: Option<bool>,
        agree: f32,
        config: &TeamConfig,
    ) -> f32 {
        let a = self.members.entry(name.to_string()).or_default();
        a.labels += 1;
        match correct {
            Some(true) => a.gold_right += 1,
            Some(false) => a.gold_wrong += 1,
            None => {}
        }
        if a.quarantined_at.is_none() && a.accuracy_estimate() < config.quarantine_below {
            a.quarantined_at = Some(a.labels);
        }
        a.label_weight(agree)
    }

    /// Writes the team under `team.<name>` keys: [labels, right, wrong, quarantined at or −1].
    /// Counts stay exact in f32 below 2^24.
    pub fn state(&self, out: &mut LearnerState) {
        for (name, a) in &self.members {
            out.insert(
                format!("team.{name}"),
                vec![
                    a.labels as f32,
                    a.gold_right as f32,
                    a.gold_wrong as f32,
                    a.quarantined_at.map_or(-1.0, |q| q as f32),
                ],
            );
        }
    }

    /// Reads back what [`Team::state`] wrote (no keys: an empty team).
    pub fn restore(&mut self, state: &LearnerState) -> Result<(), crate::learn::core::LearnError> {
        let mut members = BTreeMap::new();
        for (key, v) in state.range("team.".to_string()..) {
            let Some(name) = key.strip_prefix("team.") else {
                break;
            };
            let [labels, right, wrong, q] = v[..] else {
                return Err(crate::learn::core::LearnError::BadState(format!(
                    "`{key}` has {} values, expected 4",
                    v.len()
                )));
            };
            let count = |x: f32| x as usize;
            members.insert(
                name.to_string(),
                Annotator {
                    labels: count(labels),
                    gold_right: count(right),
                    gold_wrong: count(wrong),
                    quarantined_at: (q >= 0.0).then(|| count(q)),
                },
            );
        }
        self.members = members;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn config() -> TeamConfig {
        TeamConfig {
            gold_rate: 0.05,
            ..TeamConfig::default()
        }
    }

    #[test]
    fn a_wrong_annotator_is_discounted_then_quarantined_and_an_honest_one_is_not() {
        let mut team = Team::default();
        let c = config();
        assert_eq!(team.answer("ana", None, 0.5, &c), 1.0);
        for _ in 0..5 {
            assert_eq!(team.answer("ana", Some(true), 0.5, &c), 1.0);
        }
        let first = team.answer("bo", Some(false), 0.5, &c);
        assert!((first - 1.0 / 3.0).abs() < 1e-6, "{first:?}");
        assert_eq!(team.answer("bo", Some(false), 0.5, &c), 0.0);
        assert!(team.get("bo").unwrap().quarantined_at.is_none());
        assert_eq!(team.answer("bo", Some(false), 0.5, &c), 0.0);
        assert_eq!(team.get("bo").unwrap().quarantined_at, Some(3));
        // Lasting: a right answer later does not lift it.
        assert_eq!(team.answer("bo", Some(true), 0.5, &c), 0.0);
        assert_eq!(team.get("bo").unwrap().quarantined_at, Some(3));
        assert_eq!(team.get("ana").unwrap().gold_accuracy(), Some(1.0));
    }

    #[test]
    fn the_team_round_trips_through_learner_state() {
        let mut team = Team::default();
        let c = config();
        team.answer("ana", Some(true), 0.5, &c);
        for _ in 0..3 {
            team.answer("web tab", Some(false), 0.5, &c);
        }
        let mut state = LearnerState::new();
        state.insert("predictor.w".into(), vec![0.5]);
        team.state(&mut state);
        let mut back = Team::default();
        back.restore(&state).unwrap();
        assert_eq!(back, team);
        state.insert("team.x".into(), vec![1.0]);
        assert!(back.restore(&state).is_err());
    }

    #[test]
    fn gold_episodes_are_drawn_from_the_seed_at_about_the_rate() {
        let gold = (0..4000).filter(|&i| is_gold(7, i, 0.05)).count();
        assert!((150..250).contains(&gold), "{gold}");
        assert_eq!(
            (0..50).map(|i| is_gold(7, i, 0.1)).collect::<Vec<_>>(),
            (0..50).map(|i| is_gold(7, i, 0.1)).collect::<Vec<_>>()
        );
        assert!((0..100).all(|i| !is_gold(7, i, 0.0)));
    }
}
