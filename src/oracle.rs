//! Feedback sources behind one trait. An oracle turns a finished episode into the single bit
//! F ∈ {+1, −1} (Eq. 1), or into no feedback at all.
//!
//! Only [`GroundTruth`] and the wrappers around it read goals (through the metrics' verdict
//! passed in as [`Verdict`]); the learner sees F and the trajectory, never the goal.

pub mod llm;

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// The annotator's (or oracle's) judgement of one episode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Feedback {
    Success,
    Fail,
}

/// Whether the label says success (what agreement with the ground truth counts).
impl From<Feedback> for bool {
    fn from(f: Feedback) -> bool {
        f == Feedback::Success
    }
}

impl Feedback {
    /// How logs, exports and screens name an answer: `success`, `fail`, or `skip` for none.
    pub fn word(answer: Option<Feedback>) -> &'static str {
        match answer {
            Some(Feedback::Success) => "success",
            Some(Feedback::Fail) => "fail",
            None => "skip",
        }
    }

    /// F of Eq. 1.
    pub fn sign(self) -> f32 {
        match self {
            Feedback::Success => 1.0,
            Feedback::Fail => -1.0,
        }
    }

    pub fn from_success(ok: bool) -> Self {
        if ok {
            Feedback::Success
        } else {
            Feedback::Fail
        }
    }

    pub fn flipped(self) -> Self {
        match self {
            Feedback::Success => Feedback::Fail,
            Feedback::Fail => Feedback::Success,
        }
    }
}

/// Ground truth for one episode: what a perfect judge would say. R2R-style episodes succeed
/// when NE < 3 m; object episodes also need the right object.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Verdict {
    pub success: bool,
}

impl Verdict {
    /// What a perfect judge says of a scored episode: object episodes need the right object
    /// grounded as well as the right place.
    pub fn of(score: &crate::metrics::EpisodeScore) -> Self {
        Verdict {
            success: score.success && score.rgs != Some(false),
        }
    }
}

/// What a person watching the episode would see: for oracles that judge the episode itself
/// (a language model), never the goal.
#[derive(Debug, Clone, Copy)]
pub struct Seen<'a> {
    pub scene: &'a crate::world::Scene,
    pub instruction: &'a str,
    /// Where the agent stopped, facing where.
    pub viewpoint: crate::world::Vp,
    pub heading: f64,
}

/// Counts an oracle keeps about itself.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct OracleStats {
    /// Requests sent to a model server (cache hits excluded).
    pub calls: usize,
    /// Answers read from the on-disk cache.
    pub cached: usize,
    /// Answers that were neither Yes nor No (no feedback).
    pub invalid_answers: usize,
}

/// A source of feedback. `index` is the episode's position in the stream, `total` its length.
pub trait Oracle: Send {
    fn judge(&mut self, index: usize, total: usize, truth: Verdict) -> Option<Feedback>;

    /// With the episode in view. Oracles that read only the truth keep this default.
    fn judge_seen(
        &mut self,
        index: usize,
        total: usize,
        truth: Verdict,
        _seen: &Seen<'_>,
    ) -> Result<Option<Feedback>, OracleError> {
        Ok(self.judge(index, total, truth))
    }

    fn name(&self) -> String;

    fn stats(&self) -> OracleStats {
        OracleStats::default()
    }
}

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum OracleError {
    #[error(
        "unknown oracle `{0}` (expected gt, noisy:ACCURACY, inverted, first-k:FRACTION, interval:K, llm, human or team:A,B,...)"
    )]
    Unknown(String),
    #[error("--oracle llm: {0}")]
    LlmConfig(String),
    #[error("language model at {url}: {reason}")]
    Llm { url: String, reason: String },
    #[error("oracle `{spec}`: {reason}")]
    BadValue { spec: String, reason: String },
    #[error("the human oracle needs a front end (feedtta annotate or feedtta serve)")]
    NeedsFrontEnd,
}

/// A parsed `--oracle` value.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "kind")]
pub enum OracleSpec {
    Gt,
    Noisy {
        accuracy: f64,
    },
    Inverted,
    FirstK {
        fraction: f64,
    },
    Interval {
        every: usize,
    },
    Human,
    /// A language model judging from the instruction and the final view (section 5.3).
    Llm(llm::LlmConfig),
    /// A simulated team (`team:gt,gt,inverted`): its members take the labels in turn, and
    /// all of them answer a gold episode ([`crate::learn::team`]).
    Team {
        members: Vec<OracleSpec>,
    },
}

impl std::str::FromStr for OracleSpec {
    type Err = OracleError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let bad = |reason: &str| OracleError::BadValue {
            spec: s.to_string(),
            reason: reason.to_string(),
        };
        let (kind, arg) = match s.split_once(':') {
            Some((k, a)) => (k, Some(a)),
            None => (s, None),
        };
        let unit = |a: Option<&str>| -> Result<f64, OracleError> {
            let x: f64 = a
                .ok_or_else(|| bad("needs a value"))?
                .parse()
                .map_err(|_| bad("not a number"))?;
            if (0.0..=1.0).contains(&x) {
                Ok(x)
            } else {
                Err(bad("must lie in [0, 1]"))
            }
        };
        match (kind, arg) {
            ("team", Some(list)) => {
                let members = list
                    .split(',')
                    .map(|m| match m.trim().parse::<OracleSpec>() {
                        Ok(OracleSpec::Team { .. }) => Err(bad("a team cannot hold a team")),
                        Ok(OracleSpec::Human) => Err(bad(
                            "a simulated team has no human (people label in feedtta serve)",
                        )),
                        other => other,
                    })
                    .collect::<Result<Vec<_>, _>>()?;
                if members.len() < 2 {
                    return Err(bad("a team needs at least two members (team:gt,noisy:0.7)"));
                }
                Ok(OracleSpec::Team { members })
            }
            ("gt", None) => Ok(OracleSpec::Gt),
            ("inverted", None) => Ok(OracleSpec::Inverted),
            ("human", None) => Ok(OracleSpec::Human),
            ("llm", None) => Ok(OracleSpec::Llm(llm::LlmConfig::default())),
            ("noisy", a) => Ok(OracleSpec::Noisy { accuracy: unit(a)? }),
            ("first-k", a) => Ok(OracleSpec::FirstK { fraction: unit(a)? }),
            ("interval", a) => {
                let every: usize = a
                    .ok_or_else(|| bad("needs a value"))?
                    .parse()
                    .map_err(|_| bad("not a whole number"))?;
                if every == 0 {
                    return Err(bad("must be at least 1"));
                }
                Ok(OracleSpec::Interval { every })
            }
            _ => Err(OracleError::Unknown(s.to_string())),
        }
    }
}

impl std::fmt::Display for OracleSpec {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            OracleSpec::Gt => f.write_str("gt"),
            OracleSpec::Noisy { accuracy } => write!(f, "noisy:{accuracy}"),
            OracleSpec::Inverted => f.write_str("inverted"),
            OracleSpec::FirstK { fraction } => write!(f, "first-k:{fraction}"),
            OracleSpec::Interval { every } => write!(f, "interval:{every}"),
            OracleSpec::Human => f.write_str("human"),
            OracleSpec::Llm(c) => write!(f, "llm:{}", c.model),
            OracleSpec::Team { members: m } => {
                let names: Vec<String> = m.iter().map(ToString::to_string).collect();
                write!(f, "team:{}", names.join(","))
            }
        }
    }
}

impl OracleSpec {
    /// Builds the oracle; `seed` drives the noisy oracle's coin.
    pub fn build(&self, seed: u64) -> Result<Box<dyn Oracle>, OracleError> {
        Ok(match self {
            OracleSpec::Gt => Box::new(GroundTruth),
            OracleSpec::Noisy { accuracy } => Box::new(Noisy {
                accuracy: *accuracy,
                rng: ChaCha8Rng::seed_from_u64(seed),
            }),
            OracleSpec::Inverted => Box::new(Inverted),
            OracleSpec::FirstK { fraction } => Box::new(FirstK {
                fraction: *fraction,
            }),
            OracleSpec::Interval { every } => Box::new(Interval { every: *every }),
            OracleSpec::Human => return Err(OracleError::NeedsFrontEnd),
            OracleSpec::Llm(c) => Box::new(llm::LlmOracle::new(c.clone())?),
            OracleSpec::Team { .. } => {
                return Err(OracleError::BadValue {
                    spec: self.to_string(),
                    reason: "a team is built member by member (OracleSpec::members)".into(),
                });
            }
        })
    }

    /// The annotators this oracle stands for, each built with its own seed: a team's members
    /// named `gt#1`, `gt#2`, `inverted#3` in turn order; any other oracle alone, by its name.
    pub fn members(&self, seed: u64) -> Result<Vec<Member>, OracleError> {
        match self {
            OracleSpec::Team { members: m } => m
                .iter()
                .enumerate()
                .map(|(k, spec)| {
                    let seed = seed ^ ((k as u64 + 1) << 40);
                    Ok((format!("{spec}#{}", k + 1), spec.build(seed)?))
                })
                .collect(),
            one => Ok(vec![(one.to_string(), one.build(seed)?)]),
        }
    }
}

/// One annotator of a simulated team: its name and its judge.
pub type Member = (String, Box<dyn Oracle>);

/// The truth, always.
pub struct GroundTruth;
impl Oracle for GroundTruth {
    fn judge(&mut self, _: usize, _: usize, truth: Verdict) -> Option<Feedback> {
        Some(Feedback::from_success(truth.success))
    }
    fn name(&self) -> String {
        "gt".into()
    }
}

/// The truth with probability `accuracy`, its opposite otherwise (Fig. 4a).
pub struct Noisy {
    accuracy: f64,
    rng: ChaCha8Rng,
}
impl Oracle for Noisy {
    fn judge(&mut self, _: usize, _: usize, truth: Verdict) -> Option<Feedback> {
        let f = Feedback::from_success(truth.success);
        Some(if self.rng.random_bool(self.accuracy) {
            f
        } else {
            f.flipped()
        })
    }
    fn name(&self) -> String {
        format!("noisy:{}", self.accuracy)
    }
}

/// Always wrong.
pub struct Inverted;
impl Oracle for Inverted {
    fn judge(&mut self, _: usize, _: usize, truth: Verdict) -> Option<Feedback> {
        Some(Feedback::from_success(!truth.success))
    }
    fn name(&self) -> String {
        "inverted".into()
    }
}

/// Feedback for the first `fraction` of the stream only (Fig. 4b).
pub struct FirstK {
    fraction: f64,
}
impl Oracle for FirstK {
    fn judge(&mut self, index: usize, total: usize, truth: Verdict) -> Option<Feedback> {
        let limit = (self.fraction * total as f64).round() as usize;
        (index < limit).then(|| Feedback::from_success(truth.success))
    }
    fn name(&self) -> String {
        format!("first-k:{}", self.fraction)
    }
}

/// Feedback on every `every`-th episode (Fig. 4c), starting with the first.
pub struct Interval {
    every: usize,
}
impl Oracle for Interval {
    fn judge(&mut self, index: usize, _: usize, truth: Verdict) -> Option<Feedback> {
        index
            .is_multiple_of(self.every)
            .then(|| Feedback::from_success(truth.success))
    }
    fn name(&self) -> String {
        format!("interval:{}", self.every)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn specs_parse_and_bad_values_are_refused() {
        assert_eq!("gt".parse::<OracleSpec>(), Ok(OracleSpec::Gt));
        assert_eq!(
            "noisy:0.7".parse::<OracleSpec>(),
            Ok(OracleSpec::Noisy { accuracy: 0.7 })
        );
        assert_eq!(
            "interval:10".parse::<OracleSpec>(),
            Ok(OracleSpec::Interval { every: 10 })
        );
        assert!("noisy:1.5".parse::<OracleSpec>().is_err());
        assert!("interval:0".parse::<OracleSpec>().is_err());
        assert!("psychic".parse::<OracleSpec>().is_err());
        assert!(matches!(
            OracleSpec::Human.build(0),
            Err(OracleError::NeedsFrontEnd)
        ));
        let team: OracleSpec = "team:gt,noisy:0.7,inverted".parse().unwrap();
        assert_eq!(team.to_string(), "team:gt,noisy:0.7,inverted");
        let names: Vec<String> = team.members(1).unwrap().into_iter().map(|m| m.0).collect();
        assert_eq!(names, ["gt#1", "noisy:0.7#2", "inverted#3"]);
        for bad in [
            "team:gt",
            "team:gt,human",
            "team:gt,team:gt",
            "team:gt,psychic",
            "team",
        ] {
            assert!(bad.parse::<OracleSpec>().is_err(), "{bad}");
        }
    }

    #[test]
    fn oracles_behave_as_named() {
        let ok = Verdict { success: true };
        let mut gt = OracleSpec::Gt.build(0).unwrap();
        assert_eq!(gt.judge(0, 10, ok), Some(Feedback::Success));
        let mut inv = OracleSpec::Inverted.build(0).unwrap();
        assert_eq!(inv.judge(0, 10, ok), Some(Feedback::Fail));
        let mut fk = OracleSpec::FirstK { fraction: 0.2 }.build(0).unwrap();
        let given: Vec<bool> = (0..10).map(|i| fk.judge(i, 10, ok).is_some()).collect();
        assert_eq!(given.iter().filter(|&&g| g).count(), 2);
        assert!(given[0] && given[1] && !given[2]);
        let mut iv = OracleSpec::Interval { every: 4 }.build(0).unwrap();
        let given: Vec<usize> = (0..10).filter(|&i| iv.judge(i, 10, ok).is_some()).collect();
        assert_eq!(given, vec![0, 4, 8]);
        let mut noisy = OracleSpec::Noisy { accuracy: 0.7 }.build(5).unwrap();
        let right = (0..10_000)
            .filter(|&i| noisy.judge(i, 10_000, ok) == Some(Feedback::Success))
            .count();
        assert!((6_700..7_300).contains(&right), "{right}");
    }
}
