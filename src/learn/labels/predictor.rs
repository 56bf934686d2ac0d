//! The success predictor: P(success) of an episode as played, from what the policy itself
//! has, learned online from the labels it receives.
//!
//! Choices where the issue and ATENA leave room, and why:
//! - **Inputs** are summaries of the episode's own decisions, never ground truth: the mean,
//!   largest and final step entropy, the probability the policy gave to stopping where it
//!   stopped, the mean log-probability and the smallest probability of its chosen actions,
//!   the episode's length, how much of its path revisits viewpoints, whether the step cap
//!   ended it, and the grounding head's confidence (REVERIE-style instructions); and what a
//!   person judging the episode looks at first, from what the agent perceives where it
//!   stopped: the share of the instruction's object words (words naming an object category
//!   of the house) that name something in view there, whether any does, and whether the
//!   instruction names the room it stopped in ([`InView`]). The policy's
//!   hidden state is left out: a few hundred labels cannot fit a head over its 64 dimensions
//!   without overfitting, and these summaries already carry what the final state says about
//!   the policy's certainty.
//! - **Model**: logistic regression on the inputs standardised by running means and
//!   variances of the episodes it was trained on (so the scale of entropies on a new world
//!   does not matter), trained with its own Adam (lr 0.05) by one logistic-loss step per
//!   label, with a light L2 (1e-3) so early labels do not saturate it.
//! - **State**: weights, Adam moments and the running statistics are learner state
//!   ([`LearnerState`] keys under `predictor.`), so undo, resume and replay reproduce every
//!   guess bit for bit. It draws no random numbers.

use serde::{Deserialize, Serialize};

use std::collections::BTreeSet;

use crate::learn::core::optim::Adam;
use crate::learn::core::{LearnError, LearnerState, take};
use crate::policy::agent::Rollout;
use crate::policy::model::Tape;
use crate::render::describe::{InView, name_words, names_in};
use crate::world::Scene;

/// Number of inputs (without the bias).
pub const FEATURES: usize = 13;

const LR: f32 = 0.05;
const L2: f32 = 1e-3;
const PREFIX: &str = "predictor.";

/// The predictor's inputs for the episode whose forward pass is on `tape`, played in
/// `scene` following `instruction`.
pub fn features(
    rollout: &Rollout,
    tape: &Tape<f32>,
    scene: &Scene,
    instruction: &str,
) -> [f32; FEATURES] {
    let t_len = rollout.actions.len();
    let mut x = [0f32; FEATURES];
    if t_len == 0 {
        return x;
    }
    if let (Some(&vp), Some(end)) = (rollout.path.last(), rollout.trajectory.trajectory.last()) {
        let view = InView::at(scene, vp, end.1);
        let objects: BTreeSet<String> = scene
            .objects
            .iter()
            .flat_map(|o| name_words(&o.category))
            .collect();
        let words: Vec<&str> = instruction
            .split(|c: char| !c.is_alphanumeric())
            .filter(|w| names_in(w, &objects))
            .collect();
        let in_view = words.iter().filter(|w| names_in(w, &view.words)).count();
        if !words.is_empty() {
            x[10] = in_view as f32 / words.len() as f32;
        }
        x[11] = if in_view > 0 { 1.0 } else { 0.0 };
        let room: BTreeSet<String> = view.place.iter().flat_map(|p| name_words(p)).collect();
        x[12] = if instruction
            .split(|c: char| !c.is_alphanumeric())
            .any(|w| names_in(w, &room))
        {
            1.0
        } else {
            0.0
        };
    }
    let n = t_len as f32;
    let ent = &rollout.entropies;
    x[0] = ent.iter().sum::<f32>() / n;
    x[1] = ent.iter().copied().fold(0.0, f32::max);
    x[2] = ent[t_len - 1];
    let last = tape.step_probs(t_len - 1);
    x[3] = last[last.len() - 1];
    x[4] = rollout
        .chosen_probs
        .iter()
        .map(|p| p.max(1e-6).ln())
        .sum::<f32>()
        / n;
    x[5] = rollout.chosen_probs.iter().copied().fold(1.0, f32::min);
    x[6] = (1.0 + n).ln();
    let mut seen = rollout.path.clone();
    seen.sort_unstable();
    seen.dedup();
    x[7] = 1.0 - seen.len() as f32 / rollout.path.len().max(1) as f32;
    let stopped = rollout.actions[t_len - 1] == tape.steps[t_len - 1].n_opt - 1;
    x[8] = if stopped { 0.0 } else { 1.0 };
    x[9] = if tape.grounded() {
        tape.g_probs.iter().copied().fold(0.0, f32::max)
    } else {
        0.0
    };
    x
}

/// Logistic regression on standardised [`features`], trained online.
#[derive(Debug, Clone)]
pub struct Predictor {
    /// FEATURES weights and the bias last.
    w: Vec<f32>,
    adam: Adam,
    /// Running count, means and sums of squared deviations (Welford) of the inputs trained on.
    count: f32,
    mean: [f32; FEATURES],
    m2: [f32; FEATURES],
    scratch: Vec<f32>,
}

impl Default for Predictor {
    fn default() -> Self {
        Predictor {
            w: vec![0.0; FEATURES + 1],
            adam: Adam::new(FEATURES + 1, LR),
            count: 0.0,
            mean: [0.0; FEATURES],
            m2: [0.0; FEATURES],
            scratch: vec![0.0; FEATURES + 1],
        }
    }
}

fn sigmoid(z: f32) -> f32 {
    1.0 / (1.0 + (-z).exp())
}

impl Predictor {
    fn standardised(&self, x: &[f32; FEATURES]) -> [f32; FEATURES] {
        let mut z = [0f32; FEATURES];
        for i in 0..FEATURES {
            let var = if self.count > 1.0 {
                self.m2[i] / (self.count - 1.0)
            } else {
                1.0
            };
            z[i] = (x[i] - self.mean[i]) / var.max(1e-6).sqrt();
        }
        z
    }

    /// P(success) for an episode with inputs `x` (0.5 before any label).
    pub fn predict(&self, x: &[f32; FEATURES]) -> f32 {
        let z = self.standardised(x);
        let s: f32 = z.iter().zip(&self.w).map(|(a, b)| a * b).sum::<f32>() + self.w[FEATURES];
        sigmoid(s)
    }

    /// How many labels it has learned from.
    pub fn labels(&self) -> usize {
        self.count as usize
    }

    /// One logistic-loss step towards `success` for inputs `x`.
    pub fn train(&mut self, x: &[f32; FEATURES], success: bool) {
        self.count += 1.0;
        for (i, &xi) in x.iter().enumerate() {
            let d = xi - self.mean[i];
            self.mean[i] += d / self.count;
            self.m2[i] += d * (xi - self.mean[i]);
        }
        let z = self.standardised(x);
        let y = if success { 1.0 } else { 0.0 };
        let err = self.predict(x) - y;
        for ((g, &zi), &wi) in self.scratch.iter_mut().zip(&z).zip(&self.w) {
            *g = err * zi + L2 * wi;
        }
        self.scratch[FEATURES] = err;
        self.adam.step(&mut self.w, &self.scratch);
    }

    pub fn state(&self, out: &mut LearnerState) {
        out.insert(format!("{PREFIX}w"), self.w.clone());
        let mut stats = vec![self.count];
        stats.extend_from_slice(&self.mean);
        stats.extend_from_slice(&self.m2);
        out.insert(format!("{PREFIX}stats"), stats);
        self.adam.state(PREFIX, out);
    }

    /// Puts back a state from [`Predictor::state`]. A state without the predictor's keys (a
    /// checkpoint written before it existed) gives a fresh predictor.
    pub fn restore(&mut self, state: &LearnerState) -> Result<(), LearnError> {
        let key = format!("{PREFIX}w");
        if !state.contains_key(&key) {
            *self = Predictor::default();
            return Ok(());
        }
        // A state from before the inputs about what is in view (11 weights) starts afresh:
        // its weights do not fit the new inputs.
        if state.get(&key).is_some_and(|w| w.len() == 11) {
            *self = Predictor::default();
            return Ok(());
        }
        self.w = take(state, &key, Some(FEATURES + 1))?;
        let stats = take(state, &format!("{PREFIX}stats"), Some(1 + 2 * FEATURES))?;
        self.count = stats[0];
        self.mean.copy_from_slice(&stats[1..1 + FEATURES]);
        self.m2.copy_from_slice(&stats[1 + FEATURES..]);
        self.adam.restore(PREFIX, state)
    }
}

/// How well guesses matched the ground truth: the form `adapt --json` writes as `predictor`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PredictorQuality {
    /// Episodes judged (every guess made after the predictor's first label).
    pub judged: usize,
    /// Area under the ROC curve (ties count half); absent when only one class occurred.
    pub auroc: Option<f64>,
    /// Mean squared error of the probabilities.
    pub brier: Option<f64>,
    /// Expected calibration error over ten equal-width bins.
    pub ece: Option<f64>,
    /// Share of guesses on the right side of 0.5.
    pub accuracy: Option<f64>,
    /// Ten bins of predicted probability: (mean guess, observed success rate, episodes).
    pub reliability: Vec<ReliabilityBin>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReliabilityBin {
    pub predicted: f64,
    pub observed: f64,
    pub episodes: usize,
}

impl PredictorQuality {
    /// `AUROC 0.712, Brier 0.190, ECE 0.081, accuracy 73.2 %` (`-` for what is absent): how
    /// `adapt` and `session show` print it.
    pub fn describe(&self) -> String {
        let num = |x: Option<f64>| x.map_or("-".into(), |v| format!("{v:.3}"));
        format!(
            "AUROC {}, Brier {}, ECE {}, accuracy {}",
            num(self.auroc),
            num(self.brier),
            num(self.ece),
            self.accuracy
                .map_or("-".into(), |a| format!("{:.1} %", 100.0 * a))
        )
    }

    /// Scores `(guess, truth)` pairs.
    pub fn of(pairs: &[(f32, bool)]) -> PredictorQuality {
        let mut sorted = pairs.to_vec();
        sorted.sort_by(|a, b| a.0.total_cmp(&b.0));
        PredictorQuality::of_sorted(pairs, &sorted)
    }

    /// [`PredictorQuality::of`] given the pairs sorted by guess too (a session keeps both as
    /// answers come, so a summary sorts nothing).
    pub fn of_sorted(pairs: &[(f32, bool)], sorted: &[(f32, bool)]) -> PredictorQuality {
        let n = pairs.len();
        if n == 0 {
            return PredictorQuality {
                judged: 0,
                auroc: None,
                brier: None,
                ece: None,
                accuracy: None,
                reliability: Vec::new(),
            };
        }
        let nf = n as f64;
        let brier = pairs
            .iter()
            .map(|&(p, y)| (p as f64 - if y { 1.0 } else { 0.0 }).powi(2))
            .sum::<f64>()
            / nf;
        let accuracy = pairs.iter().filter(|&&(p, y)| (p >= 0.5) == y).count() as f64 / nf;
        let mut bins = vec![(0f64, 0usize, 0usize); 10];
        for &(p, y) in pairs {
            let b = ((p as f64 * 10.0) as usize).min(9);
            bins[b].0 += p as f64;
            bins[b].1 += usize::from(y);
            bins[b].2 += 1;
        }
        let reliability: Vec<ReliabilityBin> = bins
            .iter()
            .filter(|b| b.2 > 0)
            .map(|&(sum, pos, k)| ReliabilityBin {
                predicted: sum / k as f64,
                observed: pos as f64 / k as f64,
                episodes: k,
            })
            .collect();
        let ece = reliability
            .iter()
            .map(|b| b.episodes as f64 / nf * (b.predicted - b.observed).abs())
            .sum();
        PredictorQuality {
            judged: n,
            auroc: auroc_sorted(sorted),
            brier: Some(brier),
            ece: Some(ece),
            accuracy: Some(accuracy),
            reliability,
        }
    }
}

/// The probability that a random success is guessed higher than a random failure (ties half).
pub fn auroc(pairs: &[(f32, bool)]) -> Option<f64> {
    let mut sorted: Vec<(f32, bool)> = pairs.to_vec();
    sorted.sort_by(|a, b| a.0.total_cmp(&b.0));
    auroc_sorted(&sorted)
}

/// [`auroc`] of pairs already sorted by guess.
fn auroc_sorted(sorted: &[(f32, bool)]) -> Option<f64> {
    let pos = sorted.iter().filter(|p| p.1).count();
    let neg = sorted.len() - pos;
    if pos == 0 || neg == 0 {
        return None;
    }
    // Sum of the positives' ranks, tied groups sharing their mean rank.
    let mut rank_sum = 0f64;
    let mut i = 0;
    while i < sorted.len() {
        let mut j = i;
        while j < sorted.len() && sorted[j].0 == sorted[i].0 {
            j += 1;
        }
        let mean_rank = (i + 1 + j) as f64 / 2.0;
        rank_sum += mean_rank * sorted[i..j].iter().filter(|p| p.1).count() as f64;
        i = j;
    }
    let (pos, neg) = (pos as f64, neg as f64);
    Some((rank_sum - pos * (pos + 1.0) / 2.0) / (pos * neg))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn auroc_orders_and_ties() {
        assert_eq!(auroc(&[(0.2, false), (0.8, true)]), Some(1.0));
        assert_eq!(auroc(&[(0.8, false), (0.2, true)]), Some(0.0));
        assert_eq!(auroc(&[(0.5, false), (0.5, true)]), Some(0.5));
        assert_eq!(auroc(&[(0.5, true), (0.6, true)]), None);
        let q = PredictorQuality::of(&[(0.9, true), (0.1, false), (0.6, false), (0.4, true)]);
        assert_eq!(q.auroc, Some(0.75));
        assert_eq!(q.accuracy, Some(0.5));
        assert!((q.brier.unwrap() - (0.01 + 0.01 + 0.36 + 0.36) / 4.0).abs() < 1e-6);
    }

    #[test]
    fn learns_a_separable_signal_and_restores_exactly() {
        let mut p = Predictor::default();
        let x = |s: bool, k: f32| {
            let mut v = [k; FEATURES];
            v[0] = if s { 0.2 } else { 1.5 } + 0.01 * k;
            v
        };
        assert_eq!(p.predict(&x(true, 0.0)), 0.5);
        for k in 0..100 {
            p.train(&x(k % 3 == 0, k as f32 * 0.01), k % 3 == 0);
        }
        assert!(p.predict(&x(true, 0.5)) > 0.7);
        assert!(p.predict(&x(false, 0.5)) < 0.3);
        let mut s = LearnerState::new();
        p.state(&mut s);
        let mut q = Predictor::default();
        q.restore(&s).unwrap();
        let probe = x(true, 0.3);
        assert_eq!(p.predict(&probe).to_bits(), q.predict(&probe).to_bits());
        p.train(&probe, true);
        q.train(&probe, true);
        assert_eq!(p.predict(&probe).to_bits(), q.predict(&probe).to_bits());
        let mut fresh = Predictor::default();
        fresh.restore(&LearnerState::new()).unwrap();
        assert_eq!(fresh.labels(), 0);
    }
}
