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
}
