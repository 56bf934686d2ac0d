//! Optimisers over the flat parameter buffer.

/// Adam (Kingma & Ba, 2015) with bias correction, minimising.
#[derive(Debug, Clone)]
pub struct Adam {
    pub lr: f32,
    pub beta1: f32,
    pub beta2: f32,
    pub eps: f32,
    m: Vec<f32>,
    v: Vec<f32>,
    t: i32,
}

impl Adam {
    pub fn new(n: usize, lr: f32) -> Self {
        Adam {
            lr,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
            m: vec![0.0; n],
            v: vec![0.0; n],
            t: 0,
        }
    }

    /// The moments and step count, for checkpoints (`t` as f32 is exact below 2^24 steps).
    pub fn state(&self, prefix: &str, out: &mut crate::learn::core::LearnerState) {
        out.insert(format!("{prefix}adam.m"), self.m.clone());
        out.insert(format!("{prefix}adam.v"), self.v.clone());
        out.insert(format!("{prefix}adam.t"), vec![self.t as f32]);
    }

    pub fn restore(
        &mut self,
        prefix: &str,
        state: &crate::learn::core::LearnerState,
    ) -> Result<(), crate::learn::core::LearnError> {
        self.m = crate::learn::core::take(state, &format!("{prefix}adam.m"), Some(self.m.len()))?;
        self.v = crate::learn::core::take(state, &format!("{prefix}adam.v"), Some(self.v.len()))?;
        self.t = crate::learn::core::take(state, &format!("{prefix}adam.t"), Some(1))?[0] as i32;
        Ok(())
    }

    /// Like [`Adam::step`] but only on the dimensions where `mask` is true (the others keep
    /// their values and moments).
    pub fn step_masked(&mut self, params: &mut [f32], grads: &[f32], mask: &[bool]) {
        self.t += 1;
        let c1 = 1.0 - self.beta1.powi(self.t);
        let c2 = 1.0 - self.beta2.powi(self.t);
        for i in 0..params.len() {
            if !mask[i] {
                continue;
            }
            let g = grads[i];
            self.m[i] = self.beta1 * self.m[i] + (1.0 - self.beta1) * g;
            self.v[i] = self.beta2 * self.v[i] + (1.0 - self.beta2) * g * g;
            params[i] -= self.lr * (self.m[i] / c1) / ((self.v[i] / c2).sqrt() + self.eps);
        }
    }

    /// `params -= lr · m̂ / (√v̂ + ε)`.
    pub fn step(&mut self, params: &mut [f32], grads: &[f32]) {
        self.t += 1;
        let c1 = 1.0 - self.beta1.powi(self.t);
        let c2 = 1.0 - self.beta2.powi(self.t);
        for i in 0..params.len() {
            let g = grads[i];
            self.m[i] = self.beta1 * self.m[i] + (1.0 - self.beta1) * g;
            self.v[i] = self.beta2 * self.v[i] + (1.0 - self.beta2) * g * g;
            params[i] -= self.lr * (self.m[i] / c1) / ((self.v[i] / c2).sqrt() + self.eps);
        }
    }
}

/// Scales `grads` so its L2 norm is at most `max_norm`; returns the norm before clipping.
pub fn clip_norm(grads: &mut [f32], max_norm: f32) -> f32 {
    let norm = grads.iter().map(|g| g * g).sum::<f32>().sqrt();
    if norm > max_norm && norm > 0.0 {
        let k = max_norm / norm;
        for g in grads {
            *g *= k;
        }
    }
    norm
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn adam_minimises_a_quadratic() {
        let mut p = vec![3.0f32, -2.0];
        let mut opt = Adam::new(2, 0.1);
        for _ in 0..500 {
            let g = vec![2.0 * p[0], 2.0 * p[1]];
            opt.step(&mut p, &g);
        }
        assert!(p.iter().all(|x| x.abs() < 1e-2), "{p:?}");
        let mut g = vec![3.0f32, 4.0];
        assert_eq!(clip_norm(&mut g, 1.0), 5.0);
        assert!((g[0] - 0.6).abs() < 1e-6);
    }
}
