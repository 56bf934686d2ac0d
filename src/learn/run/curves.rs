//! The learning curves, computed in one place for `adapt`'s report and for sessions: one
//! point per episode in stream order, from what each episode came to.

use serde::{Deserialize, Serialize};

use crate::oracle::Feedback;

/// The curves of a stream, one point per episode.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Curves {
    /// Cumulative SR (ground truth) of the adapted stream after each episode (only while
    /// ground truth is known for every episode so far).
    pub cumulative_sr: Vec<f64>,
    /// Cumulative SR by the feedback given (episodes without feedback do not count).
    pub cumulative_feedback_sr: Vec<Option<f64>>,
    pub cumulative_base_sr: Vec<f64>,
    /// L1 norm of the adaptable parameters after each episode.
    pub weight_l1: Vec<f64>,
}

/// What one episode came to, for the curves.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CurvePoint {
    /// Ground-truth success of the adapted and of the base policy's episode, when known.
    pub truth: Option<(bool, bool)>,
    /// The label counted in the feedback curve (a person's; `None` for a skip or an episode
    /// not asked).
    pub feedback: Option<Feedback>,
    /// The adaptable weights' L1 magnitude after the episode.
    pub weight_l1: f64,
}

/// A share of labels saying success, in percent.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LabelShare {
    labels: usize,
    successes: usize,
}

impl LabelShare {
    pub fn add(&mut self, feedback: Option<Feedback>) {
        if let Some(f) = feedback {
            self.labels += 1;
            self.successes += usize::from(f == Feedback::Success);
        }
    }

    pub fn labels(&self) -> usize {
        self.labels
    }

    /// `100 · successes / labels`, or `None` before the first label.
    pub fn percent(&self) -> Option<f64> {
        (self.labels > 0).then(|| 100.0 * self.successes as f64 / self.labels as f64)
    }
}

/// The running counts behind [`Curves`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct CurveTally {
    episodes: usize,
    hits: usize,
    base_hits: usize,
    feedback: LabelShare,
}

impl CurveTally {
    /// Labels counted in the feedback curve so far.
    pub fn labels(&self) -> usize {
        self.feedback.labels()
    }

    /// Adds one episode's point to `curves`.
    pub fn push(&mut self, curves: &mut Curves, p: CurvePoint) {
        self.episodes += 1;
        self.feedback.add(p.feedback);
        curves.cumulative_feedback_sr.push(self.feedback.percent());
        if let Some((success, base)) = p.truth {
            self.hits += usize::from(success);
            self.base_hits += usize::from(base);
            let n = self.episodes as f64;
            curves.cumulative_sr.push(100.0 * self.hits as f64 / n);
            curves
                .cumulative_base_sr
                .push(100.0 * self.base_hits as f64 / n);
        }
        curves.weight_l1.push(p.weight_l1);
    }
}

/// The per-house learning curve: how the k-th episode in a house fares, for k in doubling
/// bins (1, 2, 3–4, 5–8, …), which is what a memory of the house should move.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct HouseCurve {
    pub bins: Vec<HouseBin>,
}

/// One bin of [`HouseCurve`]: episodes that were the `from`-th to `to`-th in their house.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HouseBin {
    pub from: usize,
    pub to: usize,
    pub episodes: usize,
    /// Share of the labels given there saying success, in percent (`None` without labels).
    pub feedback_sr: Option<f64>,
    /// Ground-truth SR of the adapted and the base policy there, when known for every
    /// episode of the bin.
    pub sr: Option<f64>,
    pub base_sr: Option<f64>,
}

#[derive(Debug, Clone, Default)]
struct BinTally {
    episodes: usize,
    feedback: LabelShare,
    known: usize,
    hits: usize,
    base_hits: usize,
}

/// The running counts behind [`HouseCurve`].
#[derive(Debug, Clone, Default)]
pub struct HouseTally {
    seen: std::collections::HashMap<String, usize>,
    bins: Vec<BinTally>,
}

/// The bin of the k-th episode (1-based): 0 for 1, 1 for 2, 2 for 3–4, 3 for 5–8, …
fn bin_of(k: usize) -> usize {
    (usize::BITS - (k - 1).leading_zeros()) as usize
}

impl HouseTally {
    /// One episode in house `house`, with the label counted (a person's or an oracle's) and
    /// the ground truth (adapted, base) when known.
    pub fn push(&mut self, house: &str, feedback: Option<Feedback>, truth: Option<(bool, bool)>) {
        let k = match self.seen.get_mut(house) {
            Some(k) => k,
            None => self.seen.entry(house.to_string()).or_default(),
        };
        *k += 1;
        let b = bin_of(*k);
        if self.bins.len() <= b {
            self.bins.resize(b + 1, BinTally::default());
        }
        let t = &mut self.bins[b];
        t.episodes += 1;
        t.feedback.add(feedback);
        if let Some((s, base)) = truth {
            t.known += 1;
            t.hits += usize::from(s);
            t.base_hits += usize::from(base);
        }
    }

    pub fn curve(&self) -> HouseCurve {
        let pct = |n: usize, of: usize| 100.0 * n as f64 / of as f64;
        HouseCurve {
            bins: self
                .bins
                .iter()
                .enumerate()
                .filter(|(_, t)| t.episodes > 0)
                .map(|(b, t)| {
                    let known = t.known == t.episodes;
                    HouseBin {
                        from: if b == 0 { 1 } else { (1 << (b - 1)) + 1 },
                        to: 1 << b,
                        episodes: t.episodes,
                        feedback_sr: t.feedback.percent(),
                        sr: known.then(|| pct(t.hits, t.episodes)),
                        base_sr: known.then(|| pct(t.base_hits, t.episodes)),
                    }
                })
                .collect(),
        }
    }
}

impl HouseBin {
    /// `1`, `2`, `3–4`: which episodes in a house the bin holds.
    pub fn label(&self) -> String {
        if self.from == self.to {
            self.from.to_string()
        } else {
            format!("{}–{}", self.from, self.to)
        }
    }
}

impl HouseCurve {
    /// The curve as a standalone SVG: SR (and the base's, and the labels') against the
    /// episode's place in its house.
    pub fn svg(&self, title: &str) -> String {
        let ticks: Vec<String> = self.bins.iter().map(HouseBin::label).collect();
        let mut series = Vec::new();
        let line = |f: &dyn Fn(&HouseBin) -> Option<f64>| -> Option<Vec<f64>> {
            self.bins.iter().map(f).collect()
        };
        if let Some(v) = line(&|b| b.sr) {
            series.push(("SR (adapted)".to_string(), v));
        }
        if let Some(v) = line(&|b| b.base_sr) {
            series.push(("SR (base)".to_string(), v));
        }
        if let Some(v) = line(&|b| b.feedback_sr) {
            series.push(("labels saying success".to_string(), v));
        }
        crate::plot::categories(
            title,
            "k-th episode in its house",
            &ticks,
            "success rate (%)",
            &series,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shares_count_labels_only_and_rates_every_episode() {
        let mut c = Curves::default();
        let mut t = CurveTally::default();
        let point = |s, b, f| CurvePoint {
            truth: Some((s, b)),
            feedback: f,
            weight_l1: 1.0,
        };
        t.push(&mut c, point(true, false, None));
        t.push(&mut c, point(false, false, Some(Feedback::Fail)));
        t.push(&mut c, point(true, true, Some(Feedback::Success)));
        assert_eq!(c.cumulative_feedback_sr, [None, Some(0.0), Some(50.0)]);
        assert_eq!(c.cumulative_sr, [100.0, 50.0, 200.0 / 3.0]);
        assert_eq!(c.cumulative_base_sr, [0.0, 0.0, 100.0 / 3.0]);
        assert_eq!(c.weight_l1.len(), 3);
    }

    #[test]
    fn the_kth_episode_of_each_house_lands_in_its_bin() {
        assert_eq!(
            (1..=9).map(bin_of).collect::<Vec<_>>(),
            [0, 1, 2, 2, 3, 3, 3, 3, 4]
        );
        let mut t = HouseTally::default();
        for (house, s) in [("a", false), ("b", true), ("a", true), ("a", true)] {
            t.push(
                house,
                Some(if s { Feedback::Success } else { Feedback::Fail }),
                Some((s, false)),
            );
        }
        let c = t.curve();
        assert_eq!(c.bins.len(), 3);
        assert_eq!((c.bins[0].label(), c.bins[0].episodes), ("1".into(), 2));
        assert_eq!(c.bins[0].sr, Some(50.0));
        assert_eq!(
            (c.bins[2].label(), c.bins[2].sr),
            ("3–4".into(), Some(100.0))
        );
        assert_eq!(c.bins[1].feedback_sr, Some(100.0));
        // Without ground truth for every episode of a bin, no SR there.
        t.push("a", None, None);
        assert_eq!(t.curve().bins[2].sr, None);
        assert!(c.svg("t").contains("k-th episode in its house"));
    }
}
