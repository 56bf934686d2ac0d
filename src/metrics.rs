//! Navigation metrics, defined as the R2R and REVERIE evaluation scripts define them, and the
//! paper's adaptation metrics (ASR, PSR, CSR). Percentages are 0–100, as in the paper's
//! tables; distances are metres.
//!
//! Per episode, with `path` the visited viewpoints (consecutive repeats are turns in place):
//! - TL: sum of shortest-path distances between consecutive viewpoints of `path`;
//! - NE: shortest-path distance from the final viewpoint to the goal viewpoint;
//! - success: R2R, `NE < 3 m`; REVERIE (object goals), the final viewpoint is one from which
//!   the target is visible (listed in its `BBox` file);
//! - oracle success: the same test on any visited viewpoint (R2R: the smallest distance to the
//!   goal along the path is under 3 m);
//! - SPL: `S · SP / max(TL, SP, 0.01)` with SP the start→goal shortest distance (the 0.01 m
//!   floor is the evaluation scripts' guard against 0/0);
//! - RGS (object goals only): the predicted object id equals the target's (the REVERIE
//!   script compares ids; the prediction is chosen among objects at the stop viewpoint);
//!   RGSPL: `RGS · SP / max(TL, SP, 0.01)`.

use serde::{Deserialize, Serialize};

use crate::world::{Episode, Goal, Scene, Vp};

/// The R2R/REVERIE success radius.
pub const SUCCESS_DISTANCE_M: f64 = 3.0;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeScore {
    pub tl: f64,
    pub ne: f64,
    pub success: bool,
    pub oracle_success: bool,
    pub spl: f64,
    /// `None` for episodes without an object goal.
    pub rgs: Option<bool>,
    pub rgspl: Option<f64>,
}

/// Scores one trajectory. `path` must start at the episode's start and be non-empty;
/// `predicted_object` is the object index the agent grounded, if any.
///
/// # Panics
/// If `path` is empty.
#[track_caller]
pub fn score_episode(
    scene: &Scene,
    episode: &Episode,
    path: &[Vp],
    predicted_object: Option<usize>,
) -> EpisodeScore {
    assert!(!path.is_empty(), "a trajectory has at least its start");
    let g = &scene.graph;
    let goal = episode.goal_viewpoint();
    let end = path[path.len() - 1];
    let tl: f64 = path.windows(2).map(|w| g.distance(w[0], w[1])).sum();
    let ne = g.distance(end, goal);
    let sp = g.distance(episode.start(), goal);
    let weight = sp / tl.max(sp).max(0.01);
    match &episode.goal {
        Goal::Viewpoint => {
            let success = ne < SUCCESS_DISTANCE_M;
            let oracle = path
                .iter()
                .map(|&v| g.distance(v, goal))
                .fold(f64::INFINITY, f64::min);
            EpisodeScore {
                tl,
                ne,
                success,
                oracle_success: oracle < SUCCESS_DISTANCE_M,
                spl: if success { weight } else { 0.0 },
                rgs: None,
                rgspl: None,
            }
        }
        Goal::Object { object, .. } => {
            let sees = |v: Vp| scene.sightings[v].iter().any(|s| s.object == *object);
            let success = sees(end);
            let rgs = predicted_object == Some(*object);
            EpisodeScore {
                tl,
                ne,
                success,
                oracle_success: path.iter().any(|&v| sees(v)),
                spl: if success { weight } else { 0.0 },
                rgs: Some(rgs),
                rgspl: Some(if rgs { weight } else { 0.0 }),
            }
        }
    }
}

/// Mean metrics over a set of episodes. RGS and RGSPL average over the object-goal episodes
/// only and are `None` when there are none.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Metrics {
    pub episodes: usize,
    pub tl: f64,
    pub ne: f64,
    pub sr: f64,
    pub osr: f64,
    pub spl: f64,
    pub rgs: Option<f64>,
    pub rgspl: Option<f64>,
}

pub fn summarize(scores: &[EpisodeScore]) -> Metrics {
    let mut sum = MetricsSum::default();
    for s in scores {
        sum.push(s);
    }
    sum.metrics()
}

/// [`summarize`] as scores come: running sums in stream order, so the means are those of
/// the whole list (a session's summary adds one score per answer instead of summing again).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MetricsSum {
    episodes: usize,
    tl: f64,
    ne: f64,
    success: f64,
    oracle_success: f64,
    spl: f64,
    grounded: usize,
    rgs: f64,
    rgspl: f64,
}

impl Default for MetricsSum {
    /// Sums start where `Iterator::sum` starts for floats (−0.0), so an empty list's
    /// means are what they were when summed at once.
    fn default() -> Self {
        MetricsSum {
            episodes: 0,
            tl: -0.0,
            ne: -0.0,
            success: -0.0,
            oracle_success: -0.0,
            spl: -0.0,
            grounded: 0,
            rgs: -0.0,
            rgspl: -0.0,
        }
    }
}

impl MetricsSum {
    /// Scores summed so far.
    pub fn episodes(&self) -> usize {
        self.episodes
    }

    pub fn push(&mut self, s: &EpisodeScore) {
        self.episodes += 1;
        self.tl += s.tl;
        self.ne += s.ne;
        self.success += f64::from(u8::from(s.success));
        self.oracle_success += f64::from(u8::from(s.oracle_success));
        self.spl += s.spl;
        if s.rgs.is_some() {
            self.grounded += 1;
            self.rgs += f64::from(u8::from(s.rgs == Some(true)));
            self.rgspl += s.rgspl.unwrap_or(0.0);
        }
    }

    pub fn metrics(&self) -> Metrics {
        let n = self.episodes.max(1) as f64;
        let g = self.grounded;
        let gmean = |sum: f64| (g > 0).then(|| 100.0 * sum / g as f64);
        Metrics {
            episodes: self.episodes,
            tl: self.tl / n,
            ne: self.ne / n,
            sr: 100.0 * (self.success / n),
            osr: 100.0 * (self.oracle_success / n),
            spl: 100.0 * (self.spl / n),
            rgs: gmean(self.rgs),
            rgspl: gmean(self.rgspl),
        }
    }
}

/// Success judgments (an annotator's labels, an oracle's feedback) against the ground truth,
/// success being the positive class: the form of the paper's Table 4, in percent.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Agreement {
    pub labels: usize,
    pub accuracy: Option<f64>,
    /// Of the episodes labelled success, the share that succeeded.
    pub precision: Option<f64>,
    /// Of the episodes that succeeded, the share labelled success.
    pub recall: Option<f64>,
    pub true_positive: usize,
    pub false_positive: usize,
    pub true_negative: usize,
    pub false_negative: usize,
}

impl Agreement {
    /// From (label, ground truth) pairs; a label is anything that says success or not
    /// (the oracle's `Feedback`).
    pub fn of<L: Into<bool>>(pairs: impl IntoIterator<Item = (L, bool)>) -> Agreement {
        let mut a = Agreement::default();
        for (label, truth) in pairs {
            a.labels += 1;
            match (label.into(), truth) {
                (true, true) => a.true_positive += 1,
                (true, false) => a.false_positive += 1,
                (false, false) => a.true_negative += 1,
                (false, true) => a.false_negative += 1,
            }
        }
        let pct = |num: usize, den: usize| (den > 0).then(|| 100.0 * num as f64 / den as f64);
        a.accuracy = pct(a.true_positive + a.true_negative, a.labels);
        a.precision = pct(a.true_positive, a.true_positive + a.false_positive);
        a.recall = pct(a.true_positive, a.true_positive + a.false_negative);
        a
    }
}

/// The paper's sample-wise transition metrics (section 4.2), in percent:
/// PSR = P(success after adaptation | base succeeded), CSR = P(success after | base failed),
/// ASR = (PSR + CSR) / 2. A conditional rate with no episode to condition on is `None`, and
/// so is ASR then: the paper's mean is undefined with one side missing.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct AdaptationRates {
    pub psr: Option<f64>,
    pub csr: Option<f64>,
    pub asr: Option<f64>,
}

/// # Panics
/// If the two slices differ in length.
#[track_caller]
pub fn adaptation_rates(base: &[bool], adapted: &[bool]) -> AdaptationRates {
    assert_eq!(
        base.len(),
        adapted.len(),
        "one base outcome per adapted outcome"
    );
    let rate = |want_base: bool| {
        let (hits, total) = base
            .iter()
            .zip(adapted)
            .filter(|(b, _)| **b == want_base)
            .fold((0usize, 0usize), |(h, t), (_, a)| {
                (h + usize::from(*a), t + 1)
            });
        (total > 0).then(|| 100.0 * hits as f64 / total as f64)
    };
    let psr = rate(true);
    let csr = rate(false);
    AdaptationRates {
        psr,
        csr,
        asr: psr.zip(csr).map(|(p, c)| (p + c) / 2.0),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn agreement_counts_the_four_cells() {
        use crate::oracle::Feedback::*;
        let a = Agreement::of([
            (Success, true),
            (Success, false),
            (Fail, false),
            (Fail, true),
        ]);
        assert_eq!(
            (
                a.true_positive,
                a.false_positive,
                a.true_negative,
                a.false_negative
            ),
            (1, 1, 1, 1)
        );
        assert_eq!(a.accuracy, Some(50.0));
        let b = Agreement::of([(Success, true), (Success, true), (Fail, true)]);
        assert_eq!(b.precision, Some(100.0));
        assert!((b.recall.unwrap() - 66.666).abs() < 0.01);
        assert_eq!(Agreement::of([(Fail, false)]).precision, None);
    }

    use crate::world::{
        InstructionStyle, Lighting, NavGraph, ObjectAttributes, SceneObject, Sighting, ViewBox,
        Viewpoint,
    };

    /// A 4-node line 0 -(2)- 1 -(2)- 2 -(2)- 3 with a shortcut 1-3 of length 2.5 (node 3 sits
    /// off the line): hand-computable distances.
    fn line_scene() -> Scene {
        let pos = vec![
            [0.0, 0.0, 0.0],
            [2.0, 0.0, 0.0],
            [4.0, 0.0, 0.0],
            [3.5, 2.0, 0.0],
        ];
        // |1-3| = sqrt(1.5² + 2²) = 2.5, |2-3| = sqrt(0.25 + 4) ≈ 2.0616
        let graph = NavGraph::new(pos.clone(), &[(0, 1), (1, 2), (2, 3), (1, 3)]);
        let viewpoints = pos
            .iter()
            .enumerate()
            .map(|(i, &p)| Viewpoint {
                id: format!("v{i}"),
                position: p,
                floor: 0,
                region: None,
            })
            .collect();
        let object = SceneObject {
            id: "7".into(),
            category: "mirror".into(),
            attributes: ObjectAttributes {
                colour: None,
                rgb: None,
                size: None,
                shape: None,
            },
            position: None,
            half_extent: None,
            region: None,
        };
        let seen = || Sighting {
            object: 0,
            views: vec![ViewBox {
                view: 12,
                bbox: [0.0, 0.0, 10.0, 10.0],
            }],
        };
        // The mirror is visible from viewpoints 2 and 3 only.
        let sightings = vec![vec![], vec![], vec![seen()], vec![seen()]];
        Scene::new(
            "line".into(),
            viewpoints,
            graph,
            vec![],
            vec![object],
            sightings,
            Lighting::default(),
        )
    }

    fn episode(goal: Goal) -> Episode {
        Episode {
            id: "1".into(),
            path_id: "1".into(),
            scene: 0,
            scan: "line".into(),
            path: vec![0, 1, 3],
            heading: 0.0,
            instructions: vec!["go".into()],
            style: InstructionStyle::StepByStep,
            goal,
        }
    }

    #[test]
    fn r2r_metrics_match_hand_computed_values() {
        let s = line_scene();
        let ep = episode(Goal::Viewpoint);
        // SP = 0→1→3 = 2 + 2.5 = 4.5.
        let exact = score_episode(&s, &ep, &[0, 1, 3], None);
        assert_eq!(exact.tl, 4.5);
        assert_eq!(exact.ne, 0.0);
        assert!(exact.success && exact.oracle_success);
        assert_eq!(exact.spl, 1.0);
        // Detour 0→1→2→3 with a turn in place at 2: TL = 4 + 2.0616, success, SPL = 4.5/TL.
        let detour = score_episode(&s, &ep, &[0, 1, 2, 2, 3], None);
        let tl = 4.0 + 4.25f64.sqrt();
        assert!((detour.tl - tl).abs() < 1e-12);
        assert!((detour.spl - 4.5 / tl).abs() < 1e-12);
        // Stopping at 1: NE = 2.5 < 3 is a success under R2R's rule.
        let short = score_episode(&s, &ep, &[0, 1], None);
        assert_eq!(short.ne, 2.5);
        assert!(short.success);
        assert!((short.spl - 4.5 / 4.5f64.max(2.0)).abs() < 1e-12);
        // Stopping at start: NE = 4.5, failure, and the path never came within 3 m.
        let stay = score_episode(&s, &ep, &[0], None);
        assert_eq!(stay.ne, 4.5);
        assert!(!stay.success && !stay.oracle_success);
        assert_eq!(stay.spl, 0.0);
        assert_eq!(stay.tl, 0.0);
        // Going 0→1→0 passes within 3 m (at 1): oracle success without success.
        let back = score_episode(&s, &ep, &[0, 1, 0], None);
        assert!(!back.success && back.oracle_success);
        assert_eq!(back.tl, 4.0);
    }

    #[test]
    fn reverie_metrics_need_visibility_and_the_right_object() {
        let s = line_scene();
        let ep = episode(Goal::Object {
            object: 0,
            obj_id: "7".into(),
        });
        // Stopping at 1 is within 3 m but the mirror is not visible there: failure.
        let near = score_episode(&s, &ep, &[0, 1], Some(0));
        assert!(!near.success);
        assert_eq!(near.rgs, Some(true));
        let at_2 = score_episode(&s, &ep, &[0, 1, 2], Some(0));
        assert!(at_2.success);
        assert_eq!(at_2.rgs, Some(true));
        assert!((at_2.rgspl.unwrap() - 4.5 / 4.5f64.max(4.0)).abs() < 1e-12);
        let wrong = score_episode(&s, &ep, &[0, 1, 3], None);
        assert!(wrong.success);
        assert_eq!(wrong.rgs, Some(false));
        assert_eq!(wrong.rgspl, Some(0.0));
        let m = summarize(&[at_2, wrong]);
        assert_eq!(m.sr, 100.0);
        assert_eq!(m.rgs, Some(50.0));
    }

    #[test]
    fn summary_is_in_percent() {
        let s = line_scene();
        let ep = episode(Goal::Viewpoint);
        let scores = vec![
            score_episode(&s, &ep, &[0, 1, 3], None),
            score_episode(&s, &ep, &[0], None),
        ];
        let m = summarize(&scores);
        assert_eq!(m.sr, 50.0);
        assert_eq!(m.osr, 50.0);
        assert_eq!(m.spl, 50.0);
        assert_eq!(m.tl, 2.25);
        assert_eq!(m.rgs, None);
    }

    #[test]
    fn adaptation_rates_follow_the_paper() {
        let base = [true, true, false, false, false, true];
        let after = [true, false, true, false, false, true];
        let r = adaptation_rates(&base, &after);
        assert!((r.psr.unwrap() - 200.0 / 3.0).abs() < 1e-9);
        assert!((r.csr.unwrap() - 100.0 / 3.0).abs() < 1e-9);
        assert!((r.asr.unwrap() - 50.0).abs() < 1e-9);
        let none = adaptation_rates(&[false, false], &[true, false]);
        assert_eq!(none.psr, None);
        assert_eq!(none.csr, Some(50.0));
        assert_eq!(none.asr, None);
    }
}
