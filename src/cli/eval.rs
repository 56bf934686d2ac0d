//! `feedtta eval`: score an agent's results file on a real (or synthetic) world.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context;
use clap::Args;

use super::args::{SplitArgs, UsageError, WorldArgs, load_world, print_metrics_header};
use feedtta::eval::{EvalError, read_results, score_results};

/// The world is required: a results file answers one (`r2r:DIR`, `reverie:DIR`, or a
/// synthetic world; see `feedtta world --help`).
#[derive(Debug, Args)]
#[command(mut_arg("world", |a| a.default_value(None::<&str>).required(true)))]
pub struct EvalArgs {
    #[command(flatten)]
    pub world: WorldArgs,
    /// The split the trajectories answer.
    #[command(flatten)]
    pub split: SplitArgs,
    /// Results file in the R2R submission format: a JSON list of
    /// `{"instr_id", "trajectory": [[viewpoint, heading, elevation], ...]}` (REVERIE adds
    /// `predObjId`).
    #[arg(long)]
    pub trajectories: PathBuf,
    /// Write the metrics and one row per episode as JSON here.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Set malformed entries aside and count them instead of stopping at the first.
    #[arg(long)]
    pub lenient: bool,
}

pub fn eval(a: &EvalArgs) -> anyhow::Result<()> {
    let split = a.split.split;
    let started = Instant::now();
    let world = load_world(&a.world.spec)?;
    let loaded = started.elapsed();
    let results = read_results(&a.trajectories, &world, split, a.lenient).map_err(|e| match e {
        // A file that does not fit the world is the user's input, like a bad flag.
        e @ (EvalError::Entry { .. } | EvalError::Json { .. }) => {
            anyhow::Error::new(UsageError(e.to_string()))
        }
        e => anyhow::Error::new(e),
    })?;
    let (metrics, rows) = score_results(&world, split, &results);
    println!(
        "{} on {} {split}: {} trajectories scored ({} rejected, {} instructions missing); world loaded in {:.2} s",
        a.trajectories.display(),
        world.name,
        rows.len(),
        results.rejected.len(),
        results.missing,
        loaded.as_secs_f64()
    );
    for r in results.rejected.iter().take(5) {
        println!(
            "  rejected entry {} ({}): {}",
            r.index, r.instr_id, r.reason
        );
    }
    if results.rejected.len() > 5 {
        println!(
            "  ... and {} more (all in the JSON)",
            results.rejected.len() - 5
        );
    }
    print_metrics_header();
    super::args::print_metrics_row(split.name(), &metrics);
    if let Some(path) = &a.json {
        let report = serde_json::json!({
            "world": world.name,
            "split": split,
            "trajectories": a.trajectories,
            "scored": rows.len(),
            "rejected": results.rejected.len(),
            "missing": results.missing,
            "metrics": metrics,
            "rejections": results.rejected,
            "episodes": rows,
        });
        let text = serde_json::to_string_pretty(&report)?;
        std::fs::write(path, text + "\n").with_context(|| format!("writing {}", path.display()))?;
        println!("wrote {}", path.display());
    }
    Ok(())
}
