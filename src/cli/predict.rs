//! `feedtta predict`: a policy's greedy episodes as an R2R/REVERIE results file.

use std::path::PathBuf;
use std::time::Instant;

use clap::Args;
use rand::SeedableRng;

use super::args::{
    SplitArgs, WorldArgs, load_policy, load_world, print_metrics_header, write_json,
};
use feedtta::eval::result_entry;
use feedtta::metrics::{score_episode, summarize};
use feedtta::policy::agent::{Agent, RolloutMode};

/// The world is required (`r2r:DIR`, `reverie:DIR` or a synthetic world; see `feedtta
/// world --help`).
#[derive(Debug, Args)]
#[command(mut_arg("world", |a| a.default_value(None::<&str>).required(true)))]
pub struct PredictArgs {
    #[command(flatten)]
    pub world: WorldArgs,
    /// The split to answer.
    #[command(flatten)]
    pub split: SplitArgs,
    /// Checkpoint (either policy kind) [default: the world's cached base policy].
    #[arg(long)]
    pub policy: Option<PathBuf>,
    /// Results file to write: a JSON list of `{"instr_id", "trajectory": [[viewpoint,
    /// heading, elevation], ...]}`, with `predObjId` for REVERIE; score it with `feedtta
    /// eval --trajectories` or the official scripts.
    #[arg(long)]
    pub out: PathBuf,
}

pub fn predict(a: &PredictArgs) -> anyhow::Result<()> {
    let split = a.split.split;
    let started = Instant::now();
    let world = load_world(&a.world.spec)?;
    let (model, params, meta, policy_path) =
        load_policy(&world, &a.world.spec, a.policy.as_deref())?;
    let kind = model.kind();
    let mut agent = Agent::new(model, world.lexicon.clone(), feedtta::sim::DEFAULT_STEP_CAP);
    let tasks = world.tasks(split);
    let bar = indicatif::ProgressBar::new(tasks.len() as u64).with_style(
        indicatif::ProgressStyle::with_template("  {bar:40} {pos}/{len} episodes  {eta} left")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    // Greedy draws nothing; the generator only fills the signature.
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
    let mut entries = Vec::with_capacity(tasks.len());
    let mut scores = Vec::with_capacity(tasks.len());
    for &task in &tasks {
        let (ep, scene) = world.episode(split, task);
        let rollout = agent.rollout(
            &params,
            scene,
            ep,
            task.instruction,
            RolloutMode::Greedy,
            &mut rng,
            None,
        );
        scores.push(score_episode(
            scene,
            ep,
            &rollout.path,
            rollout.predicted_object,
        ));
        entries.push(result_entry(&world, split, task, &rollout));
        bar.inc(1);
    }
    bar.finish_and_clear();
    write_json(&a.out, &entries)?;
    println!(
        "{} ({} policy, {}) on {} {split}: {} trajectories, greedy, in {:.1} s; wrote {}",
        policy_path.display(),
        kind,
        meta.param_digest,
        world.name,
        entries.len(),
        started.elapsed().as_secs_f64(),
        a.out.display()
    );
    println!(
        "what `feedtta eval --trajectories {}` will report:",
        a.out.display()
    );
    print_metrics_header();
    super::args::print_metrics_row(split.name(), &summarize(&scores));
    Ok(())
}
