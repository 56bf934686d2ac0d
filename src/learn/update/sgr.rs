//! The gradient regulariser of FeedTTA: Stochastic Gradient Reversion (and, as its special
//! cases, gradient dropout and gradient scaling), Eq. 4–5.

use rand::RngExt;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::learn::core::LearnError;
use crate::learn::core::names::{by_name, name_of, names};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RegKind {
    None,
    /// Stochastic Gradient Reversion: alpha < 0.
    Sgr,
    /// Gradient dropout: alpha = 0.
    Gd,
    /// Gradient scaling: alpha > 0.
    Gs,
}

impl RegKind {
    /// Every regulariser with its name, as the form and `--help` list them.
    pub const ALL: [(RegKind, &'static str); 4] = [
        (RegKind::Sgr, "sgr"),
        (RegKind::Gd, "gd"),
        (RegKind::Gs, "gs"),
        (RegKind::None, "none"),
    ];

    pub const NAMES: [&'static str; 4] = names(&RegKind::ALL);

    pub fn name(self) -> &'static str {
        name_of(&RegKind::ALL, self)
    }
}

impl std::str::FromStr for RegKind {
    type Err = LearnError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        by_name(&RegKind::ALL, s).ok_or_else(|| LearnError::UnknownName {
            what: "regulariser",
            given: s.to_string(),
            expected: RegKind::NAMES.join(", "),
        })
    }
}

/// Eq. 4–5: each episode, a fresh Bernoulli(p) mask over the adaptable dimensions; masked
/// gradients are reversed (multiplied by alpha), and the result is rescaled by
/// 1/(alpha·p + 1 − p) so that the expected modified gradient equals the original.
///
/// The paper is inconsistent here: Eq. 5 as printed rescales only the unmasked part, which
/// gives E[g'] = (p·alpha + (1 − p)/(alpha·p + 1 − p))·g, not g; appendix B.1 derives the
/// rescaling for the whole modified gradient, g' = g·(alpha·b + 1 − b)/(alpha·p + 1 − p), and
/// that is what makes E[g'] = g hold. We follow B.1, the derivation the authors give for
/// their claim. At the paper's settings the two differ little (p = 0.05, alpha = −0.2: the
/// printed form's expectation is 1.0006·g), so the reported behaviour is the same.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RegConfig {
    pub kind: RegKind,
    pub p: f32,
    pub alpha: f32,
}

impl RegConfig {
    /// Validates once; the variants fix alpha's sign (GD forces alpha = 0).
    pub fn check(mut self) -> Result<RegConfig, LearnError> {
        // p and alpha are recorded whatever the kind, so they are checked whatever the kind.
        if !(self.p > 0.0 && self.p < 1.0) {
            return Err(LearnError::InvalidP(self.p));
        }
        if self.alpha.is_nan() || self.alpha.abs() > crate::learn::core::bounds::MAX_ABS_ALPHA {
            return Err(LearnError::InvalidAlpha(self.alpha));
        }
        if self.kind == RegKind::None {
            return Ok(self);
        }
        match self.kind {
            RegKind::Sgr if self.alpha >= 0.0 || self.alpha.is_nan() => {
                return Err(LearnError::AlphaSign {
                    reg: "sgr",
                    need: "< 0",
                    alpha: self.alpha,
                });
            }
            RegKind::Gs if self.alpha <= 0.0 || self.alpha.is_nan() => {
                return Err(LearnError::AlphaSign {
                    reg: "gs",
                    need: "> 0",
                    alpha: self.alpha,
                });
            }
            RegKind::Gd => self.alpha = 0.0,
            _ => {}
        }
        if !self.alpha.is_finite() || self.alpha * self.p + 1.0 - self.p <= 0.0 {
            return Err(LearnError::UndefinedRescaling {
                p: self.p,
                alpha: self.alpha,
            });
        }
        Ok(self)
    }

    /// Modifies `grads` in place over the dimensions where `mask` is true; returns the
    /// fraction of those dimensions drawn for reversal.
    pub fn apply(&self, grads: &mut [f32], mask: &[bool], rng: &mut ChaCha8Rng) -> f32 {
        if self.kind == RegKind::None {
            return 0.0;
        }
        let keep = 1.0 / (self.alpha * self.p + 1.0 - self.p);
        let reverse = self.alpha * keep;
        let (mut drawn, mut total) = (0usize, 0usize);
        for (g, &m) in grads.iter_mut().zip(mask) {
            if !m {
                continue;
            }
            total += 1;
            if rng.random_bool(self.p as f64) {
                *g *= reverse;
                drawn += 1;
            } else {
                *g *= keep;
            }
        }
        drawn as f32 / total.max(1) as f32
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn regulariser_values_are_validated_once() {
        let sgr = |p, alpha| {
            RegConfig {
                kind: RegKind::Sgr,
                p,
                alpha,
            }
            .check()
        };
        assert!(sgr(0.05, -0.2).is_ok());
        assert!(matches!(sgr(0.05, 0.2), Err(LearnError::AlphaSign { .. })));
        assert!(matches!(sgr(0.0, -0.2), Err(LearnError::InvalidP(_))));
        // alpha·p + 1 − p = 0 at p = 0.5, alpha = −1.
        assert!(matches!(
            sgr(0.5, -1.0),
            Err(LearnError::UndefinedRescaling { .. })
        ));
        let gs = RegConfig {
            kind: RegKind::Gs,
            p: 0.1,
            alpha: -0.5,
        }
        .check();
        assert!(matches!(gs, Err(LearnError::AlphaSign { .. })));
        let gd = RegConfig {
            kind: RegKind::Gd,
            p: 0.1,
            alpha: 3.0,
        }
        .check()
        .unwrap();
        assert_eq!(gd.alpha, 0.0);
    }

    /// Appendix B.1: E[g'] = g for every dimension.
    #[test]
    fn sgr_preserves_the_expected_gradient() {
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        for (kind, p, alpha) in [
            (RegKind::Sgr, 0.05, -0.2),
            (RegKind::Sgr, 0.3, -0.5),
            (RegKind::Gd, 0.2, 0.0),
            (RegKind::Gs, 0.1, 0.5),
        ] {
            let reg = RegConfig { kind, p, alpha }.check().unwrap();
            let g = [0.7f32, -1.3, 2.0];
            let mask = [true; 3];
            let trials = 200_000;
            let mut sum = [0f64; 3];
            for _ in 0..trials {
                let mut x = g;
                reg.apply(&mut x, &mask, &mut rng);
                for k in 0..3 {
                    sum[k] += x[k] as f64;
                }
            }
            for k in 0..3 {
                let mean = sum[k] / trials as f64;
                assert!(
                    (mean - g[k] as f64).abs() < 0.02 * g[k].abs() as f64 + 0.01,
                    "{kind:?} p={p} alpha={alpha}: {mean} vs {}",
                    g[k]
                );
            }
        }
    }

    #[test]
    fn sgr_leaves_frozen_dimensions_alone() {
        let reg = RegConfig {
            kind: RegKind::Sgr,
            p: 0.5,
            alpha: -0.5,
        }
        .check()
        .unwrap();
        let mut g = [1.0f32; 4];
        let frac = reg.apply(
            &mut g,
            &[false, true, false, true],
            &mut ChaCha8Rng::seed_from_u64(1),
        );
        assert_eq!(g[0], 1.0);
        assert_eq!(g[2], 1.0);
        assert!((0.0..=1.0).contains(&frac));
    }
}
