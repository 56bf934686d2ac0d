//! The simulated team of `adapt` (`--oracle team:A,B,…`, or one oracle weighed on gold
//! episodes): who is asked each episode, what they answer, the label their answers make, and
//! what the report says of them. Sessions do the same with people ([`crate::session`]);
//! both weigh answers through the learner's own [`crate::learn::labels::team::Team`].

use serde::Serialize;

use crate::learn::labels::agreement::{Item, Merge, PairKappa, dawid_skene, kappas, merge_last};
use crate::learn::labels::team::{MERGED, TeamConfig};
use crate::learn::run::online::Online;
use crate::oracle::{Feedback, Member, OracleError, OracleSpec, OracleStats, Seen, Verdict};

/// One annotator of a run, as the learner weighed them (`annotators` of the report).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AnnotatorReport {
    pub name: String,
    pub labels: usize,
    pub gold_answers: usize,
    /// Right answers among their gold ones (`None`: no gold answered).
    pub gold_accuracy: Option<f64>,
    /// Their labels' update scale at the end (0 when quarantined).
    pub weight: f32,
    /// Their label count when quarantined.
    pub quarantined_at: Option<usize>,
    /// Their labels against the ground truth, every one (what the learner could not see).
    pub accuracy: Option<f64>,
}

/// Agreement and the merged labels of an `--overlap K` run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct OverlapReport {
    pub k: usize,
    pub merge: Merge,
    /// Episodes asked of K members, and the merged label's accuracy against the truth, in
    /// percent (`None`: no merged label).
    pub items: usize,
    pub merged_accuracy: Option<f64>,
    /// Episodes whose answers gave no label (a tie of weights, or no answer).
    pub no_label: usize,
    /// Cohen's κ of each pair that shared episodes.
    pub pairs: Vec<PairKappa>,
    /// Fleiss' κ over the episodes answered by K members.
    pub fleiss_kappa: Option<f64>,
    /// Dawid–Skene's estimate of each member's accuracy at the end (`merge dawid-skene`).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub estimated_accuracy: Vec<f64>,
}

pub(super) struct SimTeam {
    members: Vec<Member>,
    /// Answers carry their member's name: a team oracle, or gold episodes to weigh one
    /// oracle on.
    named: bool,
    /// The member whose turn is next.
    turn: usize,
    overlap: OverlapTally,
    /// Every answer a member gave (member, answer, truth): their true accuracy.
    answers: Vec<(usize, Feedback, bool)>,
}

/// What the team said about one episode ([`SimTeam::ask`]).
pub(super) struct Answers {
    /// The members put to it, the first one first (a single label is learned as theirs).
    assigned: Vec<usize>,
    votes: Vec<(usize, Feedback)>,
    /// The label: the one answer, or the merge of K (`--overlap K`).
    pub feedback: Option<Feedback>,
    /// Answered on a gold episode.
    pub gold: bool,
}

impl Answers {
    fn merged(&self) -> bool {
        self.assigned.len() > 1
    }
}

impl SimTeam {
    /// The team `oracle` makes for a run of `seed`, weighed as `team` says.
    pub fn new(oracle: &OracleSpec, seed: u64, team: &TeamConfig) -> Result<SimTeam, OracleError> {
        Ok(SimTeam {
            // One oracle keeps its seed of old; a team's members each get their own.
            members: oracle.members(seed ^ 0x04ac_1e00)?,
            named: matches!(oracle, OracleSpec::Team { .. }) || team.active(),
            turn: 0,
            overlap: OverlapTally::default(),
            answers: Vec::new(),
        })
    }

    /// Puts stream episode `index` to the team when it is `asked`. The asked episodes go
    /// round the team, passing a quarantined member by (as a team's queue stops giving them
    /// work), K members each with `--overlap K`, whose answers are merged.
    #[allow(clippy::too_many_arguments)]
    pub fn ask(
        &mut self,
        online: &Online,
        config: &TeamConfig,
        asked: bool,
        gold: bool,
        index: usize,
        total: usize,
        truth: Verdict,
        seen: &Seen<'_>,
    ) -> Result<Answers, OracleError> {
        let n = self.members.len();
        let members = &mut self.members;
        let quarantined = |k: usize| {
            online
                .team()
                .get(&members[k].0)
                .is_some_and(|a| a.quarantined_at.is_some())
        };
        let mut assigned: Vec<usize> = (0..n)
            .map(|k| (self.turn + k) % n)
            .filter(|&k| !quarantined(k))
            .take(config.overlap.max(1))
            .collect();
        if assigned.is_empty() {
            assigned.push(self.turn % n);
        }
        let mut votes: Vec<(usize, Feedback)> = Vec::new();
        if asked {
            self.turn = assigned[assigned.len() - 1] + 1;
            for &k in &assigned {
                if let Some(f) = members[k].1.judge_seen(index, total, truth, seen)? {
                    votes.push((k, f));
                }
            }
        }
        let feedback = match assigned.len() > 1 {
            false => votes.first().map(|v| v.1),
            true => {
                let weights: Vec<f32> = members
                    .iter()
                    .map(|(m, _)| online.team().get(m).map_or(1.0, |a| a.weight()))
                    .collect();
                let item = Item {
                    votes: votes.iter().map(|&(k, f)| (k, bool::from(f))).collect(),
                    gold: gold.then_some(truth.success),
                };
                self.overlap
                    .push(item, truth.success, config.merge, &weights, n)
            }
        };
        Ok(Answers {
            assigned,
            votes,
            feedback,
            gold,
        })
    }

    /// The name the learner weighs the label by: its member's, or the merge's.
    pub fn learner_name(&self, a: &Answers) -> Option<String> {
        match a.merged() {
            false => self.named.then(|| self.members[a.assigned[0]].0.clone()),
            true => Some(MERGED.to_string()),
        }
    }

    /// Who answered, for the episode's record: the member asked, or the voters joined by `+`.
    pub fn annotator(&self, a: &Answers, asked: bool) -> Option<String> {
        match a.merged() {
            false => self.learner_name(a).filter(|_| asked),
            true => Some(
                a.votes
                    .iter()
                    .map(|&(k, _)| self.members[k].0.as_str())
                    .collect::<Vec<_>>()
                    .join("+"),
            ),
        }
    }

    /// Each member's answer in a merged label, for the episode's record.
    pub fn votes(&self, a: &Answers) -> Vec<(String, Feedback)> {
        match a.merged() {
            false => Vec::new(),
            true => a
                .votes
                .iter()
                .map(|&(k, f)| (self.members[k].0.clone(), f))
                .collect(),
        }
    }

    /// After the learner took the label (and counted a merged label's votes): a gold episode
    /// is put to the members not asked (every member answers gold).
    pub fn after_learning(
        &mut self,
        online: &mut Online,
        a: &Answers,
        index: usize,
        total: usize,
        truth: Verdict,
        seen: &Seen<'_>,
    ) -> Result<(), OracleError> {
        if a.gold {
            for (k, (other, oracle)) in self.members.iter_mut().enumerate() {
                if !a.assigned.contains(&k)
                    && let Some(f) = oracle.judge_seen(index, total, truth, seen)?
                {
                    online.count_answer(other, f, Some(truth));
                    self.answers.push((k, f, truth.success));
                }
            }
        }
        if self.named {
            let answers = a.votes.iter().map(|&(k, f)| (k, f, truth.success));
            self.answers.extend(answers);
        }
        Ok(())
    }

    /// The team as the learner weighed it, with each member's true accuracy beside it
    /// (none without names).
    pub fn annotators(&self, online: &Online) -> Vec<AnnotatorReport> {
        if !self.named {
            return Vec::new();
        }
        self.members
            .iter()
            .enumerate()
            .map(|(k, (name, _))| {
                let known = online.team().get(name).copied().unwrap_or_default();
                let theirs: Vec<bool> = self
                    .answers
                    .iter()
                    .filter(|a| a.0 == k)
                    .map(|&(_, f, truth)| bool::from(f) == truth)
                    .collect();
                AnnotatorReport {
                    name: name.clone(),
                    labels: known.labels.max(theirs.len()),
                    gold_answers: known.gold_right + known.gold_wrong,
                    gold_accuracy: known.gold_accuracy(),
                    weight: known.weight(),
                    quarantined_at: known.quarantined_at,
                    accuracy: (!theirs.is_empty()).then(|| {
                        theirs.iter().filter(|&&r| r).count() as f64 / theirs.len() as f64
                    }),
                }
            })
            .collect()
    }

    /// Agreement and the merged labels, with `--overlap K`.
    pub fn overlap(&self, config: &TeamConfig) -> Option<OverlapReport> {
        config
            .overlapping()
            .then(|| self.overlap.report(config, &self.members))
    }

    /// The oracle's name in the report: the one oracle's own, or the team's spec.
    pub fn oracle_name(&self, spec: &OracleSpec) -> String {
        match self.members.as_slice() {
            [(_, one)] => one.name(),
            _ => spec.to_string(),
        }
    }

    /// Every member's model-server calls and cache reads, together.
    pub fn stats(&self) -> OracleStats {
        self.members
            .iter()
            .map(|(_, o)| o.stats())
            .fold(OracleStats::default(), |a, b| OracleStats {
                calls: a.calls + b.calls,
                cached: a.cached + b.cached,
                invalid_answers: a.invalid_answers + b.invalid_answers,
            })
    }
}

/// What an `--overlap` run gathers as it goes.
#[derive(Debug, Default)]
struct OverlapTally {
    items: Vec<Item>,
    right: usize,
    labelled: usize,
    no_label: usize,
}

impl OverlapTally {
    /// Merges one episode's votes (`item`, with the member weights now) and tallies them.
    fn push(
        &mut self,
        item: Item,
        truth: bool,
        merge: Merge,
        weights: &[f32],
        members: usize,
    ) -> Option<Feedback> {
        self.items.push(item);
        let merged = merge_last(&self.items, merge, weights, members);
        match merged {
            Some(f) => {
                self.labelled += 1;
                self.right += usize::from(bool::from(f) == truth);
            }
            None => self.no_label += 1,
        }
        merged
    }

    fn report(&self, config: &TeamConfig, members: &[Member]) -> OverlapReport {
        let name = |k: usize| members.get(k).map_or(String::new(), |m| m.0.clone());
        let (pairs, fleiss_kappa) = kappas(&self.items, config.overlap, name);
        OverlapReport {
            k: config.overlap,
            merge: config.merge,
            items: self.items.len(),
            merged_accuracy: (self.labelled > 0)
                .then(|| 100.0 * self.right as f64 / self.labelled as f64),
            no_label: self.no_label,
            pairs,
            fleiss_kappa,
            estimated_accuracy: match config.merge {
                Merge::DawidSkene => dawid_skene(&self.items, members.len()).1,
                Merge::Majority => Vec::new(),
            },
        }
    }
}
