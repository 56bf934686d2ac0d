//! Each person of a session as the learner weighs them: their labels, their answers on gold
//! episodes, the weight their next label gets and whether they are quarantined or retracted.
//! Read from the answers in effect alone, in the order the learner took them, through the
//! same [`Team`] the learner keeps ([`crate::learn::team`]), so a summary made from the files
//! says what the open session's learner holds.

use serde::Serialize;

use super::{Event, SessionConfig};
use crate::learn::agreement::{Item, PairKappa, kappas};
use crate::learn::team::Team;
use crate::oracle::Feedback;

/// One person of a session.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TeamMember {
    pub name: String,
    /// Labels in effect (success or fail), skips, and labels withheld (retracted).
    pub labels: usize,
    pub skips: usize,
    pub withheld: usize,
    pub gold_answers: usize,
    /// Right answers among their gold ones (`None`: none answered, or no gold episodes).
    pub gold_accuracy: Option<f64>,
    /// The scale their next label's update gets before the predictor's prior (1 without
    /// gold; 0 when quarantined).
    pub weight: f32,
    /// Their label count when the learner quarantined them.
    pub quarantined_at: Option<usize>,
    /// Their labels saying what the success predictor guessed (P > 0.5), in percent: needs
    /// no ground truth.
    pub predictor_agreement: Option<f64>,
    /// Their labels against the ground truth, in percent (withheld with the truth).
    pub accuracy: Option<f64>,
}

/// The people who answered among `answers` (in effect, in stream order), in order of their
/// first answer. The predictor is not one of them.
pub fn team_of(config: &SessionConfig, answers: &[&Event]) -> Vec<TeamMember> {
    let mut t = TeamTally::default();
    for e in answers {
        t.push(config, e);
    }
    t.members()
}

/// [`team_of`] as answers come: the people so far, with what the learner's [`Team`] holds
/// of them.
#[derive(Debug, Clone, Default)]
pub struct TeamTally {
    team: Team,
    members: Vec<TeamMember>,
    /// Per member: agree, guessed, right, known.
    tallies: Vec<[usize; 4]>,
}

impl TeamTally {
    /// One answer in effect, the next in stream order: a person's own, or their votes in a
    /// merged label (`--overlap K`); nothing for the predictor's.
    pub fn push(&mut self, config: &SessionConfig, e: &Event) {
        if e.is_auto() {
            return;
        }
        let Some(r) = e.record.as_deref() else {
            return;
        };
        let unnamed = crate::learn::team::UNNAMED;
        match r.votes.is_empty() {
            true => {
                let name = e.annotator.as_deref().unwrap_or(unnamed);
                self.given(config, name, r.feedback, r, false);
            }
            false => {
                for v in &r.votes {
                    let name = v.annotator.as_deref().unwrap_or(unnamed);
                    self.given(config, name, v.feedback, r, true);
                }
            }
        }
    }

    fn given(
        &mut self,
        config: &SessionConfig,
        name: &str,
        answer: Option<Feedback>,
        r: &super::EpisodeRecord,
        voted: bool,
    ) {
        let members = &mut self.members;
        let k = match members.iter().position(|m| m.name == name) {
            Some(k) => k,
            None => {
                members.push(TeamMember {
                    name: name.to_string(),
                    labels: 0,
                    skips: 0,
                    withheld: 0,
                    gold_answers: 0,
                    gold_accuracy: None,
                    weight: 1.0,
                    quarantined_at: None,
                    predictor_agreement: None,
                    accuracy: None,
                });
                self.tallies.push([0; 4]);
                members.len() - 1
            }
        };
        let Some(f) = answer else {
            members[k].skips += 1;
            return;
        };
        if r.withheld {
            members[k].withheld += 1;
            return;
        }
        members[k].labels += 1;
        let said = f == Feedback::Success;
        let tally = &mut self.tallies[k];
        if let Some(g) = r.success_estimate {
            tally[0] += usize::from((g > 0.5) == said);
            tally[1] += 1;
        }
        if let Some(t) = &r.truth {
            tally[2] += usize::from(t.success == said);
            tally[3] += 1;
        }
        let team_config = config.learner.team;
        if team_config.active() && !r.trusted {
            // As the learner did: scored on gold, weighed with the predictor's guess (a
            // vote is counted without it: the merged label is what the learner weighs).
            let correct = r
                .gold
                .then(|| r.truth.as_ref().map(|t| t.success == said))
                .flatten();
            let guess = r.success_estimate.unwrap_or(0.5);
            let agree = match (voted, said) {
                (true, _) => 0.5,
                (false, true) => guess,
                (false, false) => 1.0 - guess,
            };
            self.team.answer(name, correct, agree, &team_config);
        }
    }

    /// The people so far, in order of their first answer.
    pub fn members(&self) -> Vec<TeamMember> {
        let pc = |a: usize, n: usize| (n > 0).then(|| 100.0 * a as f64 / n as f64);
        let mut members = self.members.clone();
        for (m, t) in members.iter_mut().zip(&self.tallies) {
            m.predictor_agreement = pc(t[0], t[1]);
            m.accuracy = pc(t[2], t[3]);
            if let Some(a) = self.team.get(&m.name) {
                m.gold_answers = a.gold_right + a.gold_wrong;
                m.gold_accuracy = a.gold_accuracy().map(|x| x * 100.0);
                m.weight = a.weight();
                m.quarantined_at = a.quarantined_at;
            }
        }
        members
    }
}

impl TeamMember {
    /// One line for the summary: `ana: 12 labels, 1 skip · gold 4 of 5 right · weight 0.80 ·
    /// agrees with the predictor 70 % · accuracy 90 %`, and any quarantine or retraction.
    pub fn line(&self) -> String {
        let mut out = format!(
            "{}: {} label{}",
            self.name,
            self.labels,
            if self.labels == 1 { "" } else { "s" }
        );
        if self.skips > 0 {
            out += &format!(
                ", {} skip{}",
                self.skips,
                if self.skips == 1 { "" } else { "s" }
            );
        }
        if self.withheld > 0 {
            out += &format!(", {} withheld (retracted)", self.withheld);
        }
        if let Some(a) = self.gold_accuracy {
            let right = (a / 100.0 * self.gold_answers as f64).round() as usize;
            out += &format!(" · gold {right} of {} right", self.gold_answers);
        }
        out += &format!(" · weight {:.2}", self.weight);
        if let Some(q) = self.quarantined_at {
            out += &format!(" · quarantined at their label {q}");
        }
        if let Some(a) = self.predictor_agreement {
            out += &format!(" · agrees with the predictor {a:.0} %");
        }
        if let Some(a) = self.accuracy {
            out += &format!(" · accuracy {a:.0} %");
        }
        out
    }

    /// What the person is told about themselves: `gold 4 of 5 right · weight 0.80`, or the
    /// quarantine. `None` without gold episodes answered and nothing withheld.
    pub fn own_line(&self) -> Option<String> {
        let gold = self.gold_accuracy.map(|a| {
            let right = (a / 100.0 * self.gold_answers as f64).round() as usize;
            format!("gold {right} of {} right", self.gold_answers)
        });
        // Told as of GOLD_LAG answers ago, and without the label it came at: either would
        // say which episode was gold (issue 36).
        let lag = super::GOLD_LAG;
        if self.quarantined_at.is_some() {
            return Some(format!(
                "quarantined{} as of {lag} of your answers ago: your answers are kept, not learned from",
                gold.map(|g| format!(" ({g})")).unwrap_or_default()
            ));
        }
        if self.withheld > 0 {
            return Some(format!(
                "your answers are retracted ({} withheld): kept, not learned from",
                self.withheld
            ));
        }
        gold.map(|g| {
            format!(
                "{g} · weight {:.2}, as of {lag} of your answers ago",
                self.weight
            )
        })
    }
}

/// How far the people of an overlap session agree, over the episodes several answered.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TeamAgreement {
    pub episodes: usize,
    /// Cohen's κ of each pair that answered episodes in common.
    pub pairs: Vec<PairKappa>,
    /// Fleiss' κ over the episodes answered (not skipped) by the full K.
    pub fleiss_kappa: Option<f64>,
}

/// How far the people of an overlap session agree, as answers come: the merged answers'
/// votes so far.
#[derive(Debug, Clone, Default)]
pub struct AgreementTally {
    names: Names,
    items: Vec<Item>,
}

impl AgreementTally {
    pub fn push(&mut self, r: &super::EpisodeRecord) {
        if !r.votes.is_empty() {
            let item = self.names.item(&r.votes, None);
            self.items.push(item);
        }
    }

    pub fn agreement(&self, config: &SessionConfig) -> Option<TeamAgreement> {
        if self.items.is_empty() {
            return None;
        }
        let names = &self.names;
        let (pairs, fleiss_kappa) = kappas(&self.items, config.learner.team.overlap, |k| {
            names.0[k].clone()
        });
        Some(TeamAgreement {
            episodes: self.items.len(),
            pairs,
            fleiss_kappa,
        })
    }
}

/// Annotators' names as the indices [`crate::learn::agreement`] counts in, in order of
/// their first vote.
#[derive(Debug, Clone, Default)]
pub(super) struct Names(pub(super) Vec<String>);

impl Names {
    pub(super) fn index(&mut self, name: &str) -> usize {
        match self.0.iter().position(|n| n == name) {
            Some(k) => k,
            None => {
                self.0.push(name.to_string());
                self.0.len() - 1
            }
        }
    }

    /// `votes` as one item (skips and unnamed votes are no vote), gold if `gold` is known.
    pub(super) fn item(&mut self, votes: &[super::Vote], gold: Option<bool>) -> Item {
        Item {
            votes: votes
                .iter()
                .filter_map(|v| {
                    let said = v.feedback? == Feedback::Success;
                    Some((self.index(v.annotator.as_deref()?), said))
                })
                .collect(),
            gold,
        }
    }
}

impl TeamAgreement {
    /// One line: `12 episodes · Fleiss' κ 0.61 · κ ana/bo 0.58 (12)`.
    pub fn line(&self) -> String {
        let k = |x: Option<f64>| x.map_or("-".into(), |v| format!("{v:.2}"));
        let mut out = format!(
            "{} episodes · Fleiss' κ {}",
            self.episodes,
            k(self.fleiss_kappa)
        );
        for p in &self.pairs {
            out += &format!(" · κ {}/{} {} ({})", p.a, p.b, k(p.kappa), p.items);
        }
        out
    }
}
