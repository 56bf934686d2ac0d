//! The paper's analyses as named experiments: lists of adaptation runs (variants × seeds),
//! run on both cores, aggregated as mean ± standard deviation.
//!
//! This module only runs and aggregates; tables are [`crate::learn::experiment`]'s caller's,
//! plots [`crate::plot`]'s.

pub mod catalogue;
pub mod tables;

use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

use serde::Serialize;

use crate::learn::run::adapt::{AdaptConfig, AdaptError, AdaptReport, run_adapt};
use crate::policy::agent::Agent;
use crate::policy::model::Model;
use crate::world::World;

/// One configuration of an experiment, run once per seed.
#[derive(Debug, Clone)]
pub struct Variant {
    pub label: String,
    /// The `adapt` flags that reproduce it (beside `--world` and `--seed`).
    pub flags: String,
    pub config: AdaptConfig,
}

/// Mean and sample standard deviation.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct MeanStd {
    pub mean: f64,
    pub std: f64,
}

impl MeanStd {
    pub fn of(xs: &[f64]) -> MeanStd {
        let n = xs.len().max(1) as f64;
        let mean = xs.iter().sum::<f64>() / n;
        let var = if xs.len() > 1 {
            xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0)
        } else {
            0.0
        };
        MeanStd {
            mean,
            std: var.sqrt(),
        }
    }
}

impl std::fmt::Display for MeanStd {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{:.2} ± {:.2}", self.mean, self.std)
    }
}

/// Every seed's report of one variant.
#[derive(Debug, Clone)]
pub struct VariantResult {
    pub variant: Variant,
    pub reports: Vec<(u64, AdaptReport)>,
}

impl VariantResult {
    pub fn stat(&self, f: impl Fn(&AdaptReport) -> f64) -> MeanStd {
        MeanStd::of(&self.reports.iter().map(|(_, r)| f(r)).collect::<Vec<_>>())
    }
}

/// Runs every variant with every seed, `threads` at a time, each thread with its own agent.
/// Results come back in variant order, seeds ascending, whatever the scheduling.
pub fn run_variants(
    world: &World,
    model: &Model,
    base_params: &[f32],
    variants: &[Variant],
    seeds: &[u64],
    threads: usize,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<Vec<VariantResult>, AdaptError> {
    let jobs: Vec<(usize, u64)> = (0..variants.len())
        .flat_map(|v| seeds.iter().map(move |&s| (v, s)))
        .collect();
    let next = AtomicUsize::new(0);
    let done = AtomicUsize::new(0);
    let results: Mutex<Vec<Option<Result<AdaptReport, AdaptError>>>> =
        Mutex::new((0..jobs.len()).map(|_| None).collect());
    std::thread::scope(|scope| {
        for _ in 0..threads.max(1) {
            scope.spawn(|| {
                let mut agent = Agent::new(
                    model.clone(),
                    world.lexicon.clone(),
                    crate::sim::DEFAULT_STEP_CAP,
                );
                loop {
                    let i = next.fetch_add(1, Ordering::SeqCst);
                    let Some(&(v, seed)) = jobs.get(i) else { break };
                    let mut config = variants[v].config.clone();
                    config.seed = seed;
                    let r = run_adapt(
                        world,
                        &mut agent,
                        base_params,
                        &config,
                        serde_json::json!({}),
                        false,
                        &mut |_, _| {},
                    );
                    if let Ok(mut slots) = results.lock() {
                        slots[i] = Some(r);
                    }
                    progress(done.fetch_add(1, Ordering::SeqCst) + 1, jobs.len());
                }
            });
        }
    });
    let slots = results.into_inner().unwrap_or_default();
    let mut out: Vec<VariantResult> = variants
        .iter()
        .map(|v| VariantResult {
            variant: v.clone(),
            reports: Vec::new(),
        })
        .collect();
    for ((v, seed), slot) in jobs.into_iter().zip(slots) {
        if let Some(r) = slot {
            out[v].reports.push((seed, r?));
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mean_and_sample_std() {
        let m = MeanStd::of(&[1.0, 2.0, 3.0]);
        assert_eq!(m.mean, 2.0);
        assert!((m.std - 1.0).abs() < 1e-12);
        assert_eq!(MeanStd::of(&[4.0]).std, 0.0);
        assert_eq!(format!("{m}"), "2.00 ± 1.00");
    }
}
