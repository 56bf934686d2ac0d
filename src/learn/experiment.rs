//! The paper's analyses as named experiments: lists of adaptation runs (variants × seeds),
//! run on both cores, aggregated as mean ± standard deviation.
//!
//! This module only runs and aggregates; writing tables and plots is the caller's business.

use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

use serde::Serialize;

use super::adapt::{AdaptConfig, AdaptError, AdaptReport, run_adapt};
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

/// A line plot of curves as a standalone SVG: one polyline per series, with axes and a legend.
pub fn svg_plot(title: &str, y_label: &str, series: &[(String, Vec<f64>)]) -> String {
    let (w, h, left, right, top, bottom) = (720.0, 420.0, 60.0, 180.0, 30.0, 40.0);
    let n = series
        .iter()
        .map(|(_, v)| v.len())
        .max()
        .unwrap_or(1)
        .max(2);
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for (_, v) in series {
        for &y in v {
            lo = lo.min(y);
            hi = hi.max(y);
        }
    }
    if !lo.is_finite() || hi <= lo {
        lo = 0.0;
        hi = lo + 1.0;
    }
    let pad = (hi - lo) * 0.05;
    let (lo, hi) = (lo - pad, hi + pad);
    let x = |i: usize| left + (w - left - right) * i as f64 / (n - 1) as f64;
    let y = |v: f64| top + (h - top - bottom) * (1.0 - (v - lo) / (hi - lo));
    const COLOURS: [&str; 8] = [
        "#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f",
    ];
    let esc = |s: &str| {
        s.replace('&', "&amp;")
            .replace('<', "&lt;")
            .replace('>', "&gt;")
    };
    let mut out = format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w}\" height=\"{h}\" viewBox=\"0 0 {w} {h}\" font-family=\"sans-serif\" font-size=\"12\">\n<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n<text x=\"{left}\" y=\"18\" font-size=\"14\">{}</text>\n",
        esc(title)
    );
    out += &format!(
        "<line x1=\"{left}\" y1=\"{}\" x2=\"{}\" y2=\"{}\" stroke=\"black\"/>\n<line x1=\"{left}\" y1=\"{top}\" x2=\"{left}\" y2=\"{}\" stroke=\"black\"/>\n",
        h - bottom,
        w - right,
        h - bottom,
        h - bottom
    );
    for k in 0..=4 {
        let v = lo + (hi - lo) * k as f64 / 4.0;
        out += &format!(
            "<text x=\"{}\" y=\"{:.1}\" text-anchor=\"end\">{v:.1}</text>\n",
            left - 6.0,
            y(v) + 4.0
        );
    }
    out += &format!(
        "<text x=\"{}\" y=\"{}\" text-anchor=\"middle\">episode</text>\n",
        (left + w - right) / 2.0,
        h - 10.0
    );
    out += &format!(
        "<text x=\"14\" y=\"{}\" transform=\"rotate(-90 14 {})\" text-anchor=\"middle\">{}</text>\n",
        (top + h - bottom) / 2.0,
        (top + h - bottom) / 2.0,
        esc(y_label)
    );
    for (i, (name, v)) in series.iter().enumerate() {
        let c = COLOURS[i % COLOURS.len()];
        let pts: Vec<String> = v
            .iter()
            .enumerate()
            .map(|(j, &p)| format!("{:.1},{:.1}", x(j), y(p)))
            .collect();
        out += &format!(
            "<polyline fill=\"none\" stroke=\"{c}\" stroke-width=\"1.5\" points=\"{}\"/>\n",
            pts.join(" ")
        );
        let ly = top + 16.0 * i as f64 + 8.0;
        out += &format!(
            "<line x1=\"{}\" y1=\"{ly}\" x2=\"{}\" y2=\"{ly}\" stroke=\"{c}\" stroke-width=\"2\"/><text x=\"{}\" y=\"{}\">{}</text>\n",
            w - right + 10.0,
            w - right + 30.0,
            w - right + 36.0,
            ly + 4.0,
            esc(name)
        );
    }
    out + "</svg>\n"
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

    #[test]
    fn svg_has_one_polyline_per_series_and_escapes_names() {
        let s = svg_plot(
            "t",
            "SR",
            &[
                ("a<b".into(), vec![1.0, 2.0]),
                ("c".into(), vec![3.0, 1.0, 2.0]),
            ],
        );
        assert_eq!(s.matches("<polyline").count(), 2);
        assert!(s.contains("a&lt;b"));
        assert!(s.starts_with("<svg"));
    }
}
