//! FSTTA (Gao et al., ICML 2024): fast–slow test-time adaptation by principal directions of
//! the entropy gradients.

use crate::learn::core::LearnError;
use crate::learn::core::LearnerState;
use crate::learn::core::config::{FsttaConfig, LearnerConfig};
use crate::learn::core::take;
use crate::learn::update::learner::neg_entropy_grad;
use crate::learn::update::learner::{Learner, Signal, Step, UpdateStats};
use crate::policy::Model;

/// Fast–slow test-time adaptation (FSTTA, Gao et al. 2024), from the paper's description.
///
/// Fast: the entropy-minimisation gradient of every step is kept (in the adaptable
/// dimensions); each `fast_steps` gradients form a matrix G whose principal direction u (top
/// eigenvector of G·Gᵀ, via faer) calibrates the update: Δ = (ḡ·u)·u, with the learning rate
/// scaled by the gradients' consistency λ₁ / Σλ. Slow: every `slow_every` fast updates, the
/// parameters' trajectory since the last slow point is projected on its own principal
/// direction, and the parameters move there.
///
/// The official code's known defects (Feliciaxyao/ICML2024-FSTTA issue #1: the gradient
/// accumulators were local variables re-created every step, and `loss.grad` — always `None`
/// for a non-leaf loss — was accumulated instead of the parameters' gradients) are resolved
/// here by accumulating the parameters' gradients in persistent state across steps and
/// episodes.
pub struct Fstta {
    lr: f32,
    cfg: FsttaConfig,
    /// Indices of the adaptable dimensions.
    dims: Vec<usize>,
    grads: Vec<f32>,
    /// Pending step gradients, each over `dims`.
    pending: Vec<Vec<f32>>,
    anchor: Vec<f32>,
    trajectory: Vec<Vec<f32>>,
}

impl Fstta {
    pub(super) fn new(config: &LearnerConfig, model: &Model) -> Self {
        let dims: Vec<usize> = model
            .adaptable_mask()
            .iter()
            .enumerate()
            .filter(|(_, m)| **m)
            .map(|(i, _)| i)
            .collect();
        Fstta {
            lr: config.lr,
            cfg: config.fstta,
            dims,
            grads: vec![0.0; model.num_params()],
            pending: Vec::new(),
            anchor: Vec::new(),
            trajectory: Vec::new(),
        }
    }
}

/// Principal direction of the rows of `rows` (unit vector) and the share of the top
/// eigenvalue of the Gram matrix, λ₁ / Σλ.
fn principal_direction(rows: &[Vec<f32>]) -> Option<(Vec<f32>, f32)> {
    let m = rows.len();
    if m == 0 {
        return None;
    }
    let gram = faer::Mat::<f64>::from_fn(m, m, |i, j| {
        rows[i]
            .iter()
            .zip(&rows[j])
            .map(|(a, b)| *a as f64 * *b as f64)
            .sum()
    });
    let evd = gram.self_adjoint_eigen(faer::Side::Lower).ok()?;
    let s = evd.S().column_vector();
    let total: f64 = (0..m).map(|i| s[i].max(0.0)).sum();
    let top = s[m - 1];
    if top.is_nan() || top <= 0.0 || total <= 0.0 {
        return None;
    }
    let u = evd.U();
    let d = rows[0].len();
    let mut dir = vec![0f64; d];
    for (i, row) in rows.iter().enumerate() {
        let c = u[(i, m - 1)];
        for k in 0..d {
            dir[k] += c * row[k] as f64;
        }
    }
    let n = dir.iter().map(|x| x * x).sum::<f64>().sqrt();
    if n <= 0.0 {
        return None;
    }
    Some((
        dir.iter().map(|x| (x / n) as f32).collect(),
        (top / total) as f32,
    ))
}

impl Learner for Fstta {
    fn update(&mut self, step: Step<'_>, _: Signal<'_>) -> UpdateStats {
        let Step {
            model,
            params,
            tape,
            rollout,
            ..
        } = step;
        if self.anchor.is_empty() {
            self.anchor = self.dims.iter().map(|&i| params[i]).collect();
        }
        let mut stats = UpdateStats::default();
        for t in 0..rollout.actions.len() {
            neg_entropy_grad(tape, t..t + 1, 1.0);
            self.grads.fill(0.0);
            model.backward(params, tape, &mut self.grads, false);
            self.pending
                .push(self.dims.iter().map(|&i| self.grads[i]).collect());
            if self.pending.len() < self.cfg.fast_steps {
                continue;
            }
            let d = self.dims.len();
            let mean: Vec<f32> = (0..d)
                .map(|k| self.pending.iter().map(|g| g[k]).sum::<f32>() / self.pending.len() as f32)
                .collect();
            if let Some((u, consistency)) = principal_direction(&self.pending) {
                let proj: f32 = mean.iter().zip(&u).map(|(a, b)| a * b).sum();
                let lr = self.lr * consistency;
                for (k, &i) in self.dims.iter().enumerate() {
                    params[i] += lr * proj * u[k];
                }
                stats.updated = true;
                stats.grad_norm = mean.iter().map(|x| x * x).sum::<f32>().sqrt();
            }
            self.pending.clear();
            self.trajectory
                .push(self.dims.iter().map(|&i| params[i]).collect());
            if self.trajectory.len() >= self.cfg.slow_every {
                let deltas: Vec<Vec<f32>> = self
                    .trajectory
                    .iter()
                    .map(|p| p.iter().zip(&self.anchor).map(|(a, b)| a - b).collect())
                    .collect();
                if let Some((v, _)) = principal_direction(&deltas) {
                    let mean_proj: f32 = deltas
                        .iter()
                        .map(|dl| dl.iter().zip(&v).map(|(a, b)| a * b).sum::<f32>())
                        .sum::<f32>()
                        / deltas.len() as f32;
                    for (k, &i) in self.dims.iter().enumerate() {
                        params[i] = self.anchor[k] + self.cfg.slow_scale * mean_proj * v[k];
                    }
                }
                self.anchor = self.dims.iter().map(|&i| params[i]).collect();
                self.trajectory.clear();
            }
        }
        stats
    }

    /// The pending step gradients and the trajectory points are stored as one concatenated
    /// vector each (every row has one value per adaptable dimension).
    fn state(&self) -> LearnerState {
        let mut s = LearnerState::new();
        s.insert("fstta.anchor".into(), self.anchor.clone());
        s.insert("fstta.pending".into(), self.pending.concat());
        s.insert("fstta.trajectory".into(), self.trajectory.concat());
        s
    }

    fn restore(&mut self, state: &LearnerState) -> Result<(), LearnError> {
        let d = self.dims.len();
        let rows = |name: &str| -> Result<Vec<Vec<f32>>, LearnError> {
            let flat = take(state, name, None)?;
            if d == 0 || flat.len() % d != 0 {
                return Err(LearnError::BadState(format!(
                    "`{name}` has {} values, not a multiple of {d}",
                    flat.len()
                )));
            }
            Ok(flat.chunks(d).map(<[f32]>::to_vec).collect())
        };
        let anchor = take(state, "fstta.anchor", None)?;
        if !anchor.is_empty() && anchor.len() != d {
            return Err(LearnError::BadState(format!(
                "`fstta.anchor` has {} values, expected {d}",
                anchor.len()
            )));
        }
        self.pending = rows("fstta.pending")?;
        self.trajectory = rows("fstta.trajectory")?;
        self.anchor = anchor;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn principal_direction_finds_the_shared_axis() {
        let rows = vec![
            vec![1.0f32, 0.1, 0.0],
            vec![2.0, -0.1, 0.0],
            vec![-1.5, 0.0, 0.05],
        ];
        let (u, share) = principal_direction(&rows).unwrap();
        assert!(u[0].abs() > 0.99, "{u:?}");
        assert!(share > 0.9);
    }
}
