//! The summary as answers come in: the fold [`Summary::new`] runs over the answers in effect,
//! kept as a value that takes one answer at a time. An open session keeps one and folds in
//! only the answers added since it last looked, so what a label costs (its update, its
//! fsync'd line and the view published after it) does not grow with the session. A change
//! behind the answers already folded (an undo, a relabel, a revert, a line not stored) folds
//! them again from the first.

use std::sync::Arc;

use super::annotators::{AgreementTally, TeamTally};
use super::report::{AnnotatorStats, HealthSummary, SessionCurves, Summary};
use super::{Action, EpisodeRecord, Event, HistoryEntry, SessionConfig, Slot};
use crate::learn::curves::{CurvePoint, CurveTally, HouseTally, LabelShare};
use crate::learn::health::Health;
use crate::learn::predictor::PredictorQuality;
use crate::metrics::{Agreement, EpisodeScore, MetricsSum, adaptation_rates};
use crate::oracle::{Feedback, Verdict};

impl Summary {
    /// The summary of the answers in effect (`stack`) of a session with `events`, folded at
    /// once (from a session's files; an open session keeps its tally).
    pub fn new(config: &SessionConfig, events: &[Event], stack: &[Slot]) -> Summary {
        Tally::of(config, events, stack).summary(config, events)
    }
}

/// What the answers folded so far amount to.
#[derive(Debug, Clone, Default)]
pub struct Tally {
    /// The answers folded, as the stack named them: a stack that no longer starts with
    /// these is folded again.
    slots: Vec<Slot>,
    /// Answers with a record (every answer has one but an external session's header).
    answered: usize,
    person: usize,
    labelled: usize,
    /// A person's answers waiting to be judged again (neither a label nor a skip).
    waiting: usize,
    successes: usize,
    predicted: usize,
    self_labelled: usize,
    /// The ground truth's scores, of the adapted and the base policy (when every record has
    /// them, the metrics are known).
    scores: MetricsSum,
    base: MetricsSum,
    base_success: Vec<bool>,
    success: Vec<bool>,
    /// (label, truth) of a person's labels and of the predictor's, for their agreement.
    person_pairs: Vec<(Feedback, bool)>,
    predicted_pairs: Vec<(Feedback, bool)>,
    curves: SessionCurves,
    tally: CurveTally,
    houses: HouseTally,
    /// The predictor's own labels (a person's are the tally's feedback curve).
    predictor: LabelShare,
    /// The predictor learns from a person's labels only; a guess counts once it has one.
    /// In stream order, and by guess for its AUROC.
    guesses: Vec<(f32, bool)>,
    guesses_sorted: Vec<(f32, bool)>,
    /// The plasticity alarm, as the learner kept it.
    health: Health,
    disagreed: usize,
    judged: usize,
    /// Update times of the answers that updated, in order (for the median), and the last.
    micros: Vec<f64>,
    last_micros: Option<f64>,
    team: TeamTally,
    agreement: AgreementTally,
    /// The answers as the history lists them.
    history: Vec<HistoryEntry>,
    /// How long each of a person's answers took (capped at a break), for the pace.
    times: Vec<u64>,
}

impl Tally {
    /// The answers of `stack` folded from the first.
    pub fn of(config: &SessionConfig, events: &[Event], stack: &[Slot]) -> Tally {
        let mut t = Tally::default();
        t.catch_up(config, events, stack);
        t
    }

    /// Folds in the answers of `stack` not folded yet; from the first when the stack no
    /// longer starts with the answers folded.
    pub fn catch_up(&mut self, config: &SessionConfig, events: &[Event], stack: &[Slot]) {
        if !stack.starts_with(&self.slots) {
            *self = Tally::default();
        }
        for &slot in &stack[self.slots.len()..] {
            let e = slot.of(events);
            self.push(config, e);
            self.slots.push(slot);
            self.history.push(HistoryEntry {
                seq: e.seq,
                index: e.index,
                episode_id: e.episode_id.as_str().into(),
                feedback: e.record.as_ref().and_then(|r| r.feedback),
                unsure: e.unsure(),
                comment: e.comment().map(Into::into),
                annotator: e.annotator.as_deref().map(Into::into),
                auto: e.is_auto(),
                redone: slot.redo.is_some(),
                record: e.record.as_deref().cloned().map(Arc::new),
            });
        }
    }

    /// A person's answers folded: labels, skips, and how long each took.
    pub fn pace(&self) -> (usize, usize, &[u64]) {
        (
            self.labelled,
            self.person - self.labelled - self.waiting,
            &self.times,
        )
    }

    /// Every answer folded, in stream order.
    pub fn history(&self) -> &[HistoryEntry] {
        &self.history
    }

    fn push(&mut self, config: &SessionConfig, e: &Event) {
        self.team.push(config, e);
        let Some(r) = e.record.as_deref() else {
            return;
        };
        self.agreement.push(r);
        let auto = e.is_auto();
        self.count(r, auto);
        if !auto {
            let took = e.time_ms.saturating_sub(r.shown_ms);
            self.times.push(took.min(super::Pace::AWAY_MS));
        }
        let team = config.learner.team;
        let curves = &mut self.curves;
        if team.active() {
            if r.resumed {
                self.health.resume();
            }
            if let (true, Some(t)) = (r.gold, &r.truth) {
                let ok = |s: &EpisodeScore| Verdict::of(s).success;
                self.health
                    .observe(r.index, ok(&t.score), ok(&t.base), &team);
            }
            let window = self.health.window_sr(&team);
            curves.gold_sr.push(window.map(|w| w.0));
            curves.gold_base_sr.push(window.map(|w| w.1));
            if let (false, Some(f), Some(g)) = (auto, r.feedback, r.success_estimate) {
                self.judged += 1;
                self.disagreed += usize::from((g > 0.5) != (f == Feedback::Success));
            }
            let (d, j) = (self.disagreed, self.judged);
            curves
                .predictor_disagreement
                .push((j > 0).then(|| 100.0 * d as f64 / j as f64));
        }
        if let (Some(g), Some(t), true) = (r.success_estimate, &r.truth, self.tally.labels() > 0) {
            self.guesses.push((g, t.success));
            let at = self
                .guesses_sorted
                .partition_point(|x| x.0.total_cmp(&g).is_le());
            self.guesses_sorted.insert(at, (g, t.success));
        }
        if auto {
            self.predictor.add(r.feedback);
        }
        curves
            .cumulative_predictor_sr
            .push(self.predictor.percent());
        let truth = r.truth.as_ref().map(|t| (t.score.success, t.base.success));
        self.houses
            .push(&r.scan, r.feedback.filter(|_| !auto), truth);
        self.tally.push(
            &mut curves.curves,
            CurvePoint {
                truth,
                feedback: r.feedback.filter(|_| !auto),
                weight_l1: r.weight_l1,
            },
        );
        if r.update.updated {
            let m = r.update.micros;
            let at = self.micros.partition_point(|x| x.total_cmp(&m).is_le());
            self.micros.insert(at, m);
            self.last_micros = Some(m);
        }
    }

    /// The counts and the truth's lists.
    fn count(&mut self, r: &EpisodeRecord, auto: bool) {
        self.answered += 1;
        let pairs = match auto {
            false => {
                self.person += 1;
                self.labelled += usize::from(r.feedback.is_some());
                self.waiting += usize::from(r.stale.is_some());
                self.successes += usize::from(r.feedback == Some(Feedback::Success));
                &mut self.person_pairs
            }
            true => {
                self.predicted += 1;
                self.self_labelled += usize::from(r.feedback.is_some());
                &mut self.predicted_pairs
            }
        };
        if let Some(t) = &r.truth {
            if let Some(f) = r.feedback {
                pairs.push((f, t.success));
            }
            self.scores.push(&t.score);
            self.base.push(&t.base);
            self.success.push(t.score.success);
            self.base_success.push(t.base.success);
        }
    }

    /// The summary of the answers folded, in a session with `events` (counted, not folded:
    /// the events and the undos among them).
    pub fn summary(&self, config: &SessionConfig, events: &[Event]) -> Summary {
        let truths = self.scores.episodes();
        let known = truths > 0 && truths == self.answered;
        let agreement = |pairs: &[(Feedback, bool)]| {
            (!pairs.is_empty()).then(|| AnnotatorStats {
                overall: Agreement::of(pairs.iter().copied()),
                last_50: Agreement::of(pairs[pairs.len().saturating_sub(50)..].iter().copied()),
            })
        };
        let micros = &self.micros;
        let team = config.learner.team;
        let mut summary = Summary {
            name: config.name.clone(),
            world: config.world.clone(),
            split: config.split,
            method: config.learner.method,
            learner: config.learner.describe(),
            episodes: config.episodes,
            answered: self.answered,
            labelled: self.labelled,
            labelled_success: self.successes,
            skipped: self.person - self.labelled,
            predicted: self.predicted,
            self_labelled: self.self_labelled,
            events: events.len(),
            undos: events.iter().filter(|e| e.action == Action::Undo).count(),
            feedback_sr: (self.labelled > 0)
                .then(|| 100.0 * self.successes as f64 / self.labelled as f64),
            metrics: known.then(|| self.scores.metrics()),
            base_metrics: known.then(|| self.base.metrics()),
            rates: known.then(|| adaptation_rates(&self.base_success, &self.success)),
            annotator: agreement(&self.person_pairs),
            self_labels: agreement(&self.predicted_pairs),
            predictor: (!self.guesses.is_empty())
                .then(|| PredictorQuality::of_sorted(&self.guesses, &self.guesses_sorted)),
            update_us_median: (!micros.is_empty()).then(|| micros[micros.len() / 2]),
            last_update_us: self.last_micros,
            curves: self.curves.clone(),
            house_curve: self.houses.curve(),
            annotators: self.team.members(),
            agreement: self.agreement.agreement(config),
            health: team.active().then(|| {
                let mut health = self.health.clone();
                if events.last().is_some_and(|e| e.action == Action::Resume) {
                    health.resume();
                }
                let window = health.window_sr(&team);
                HealthSummary {
                    alarm_at: health.alarm_at(),
                    frozen: health.frozen(),
                    gold_sr: window.map(|w| w.0),
                    base_sr: window.map(|w| w.1),
                    window: team.alarm_window,
                }
            }),
            truth_hidden: false,
        };
        if !config.show_truth && summary.answered < config.episodes {
            summary.hide_truth();
        }
        summary
    }
}
