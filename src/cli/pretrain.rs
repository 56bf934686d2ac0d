//! `feedtta pretrain`: imitation pretraining of a world's base policy.

use std::path::PathBuf;

use clap::Args;

use super::args::{TrainingPrinter, WorldArgs, load_world};
use feedtta::learn::base::{BaseSettings, train_base, trained_policy_path};

#[derive(Debug, Args)]
pub struct PretrainArgs {
    /// The world whose train split it trains on.
    #[command(flatten)]
    pub world: WorldArgs,
    /// Output checkpoint (safetensors; metadata goes to `<out>.json`). Default: the world's
    /// cached base policy, which `adapt` and the annotator use; for `--policy-kind graph`,
    /// `graph-<world>.safetensors` beside it (pass it with `--policy`).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Passes over the train split [default: 20; 30 for `--policy-kind graph`].
    #[arg(long)]
    pub epochs: Option<usize>,
    #[arg(long)]
    pub lr: Option<f32>,
    #[arg(long, default_value_t = 32)]
    pub hidden: usize,
    #[arg(long, default_value_t = feedtta::learn::seeds::DEFAULT_SEED)]
    pub seed: u64,
    /// How often the expert drives in the last epoch (DAgger; 1 in the first, linearly
    /// between) [default: 0.2].
    #[arg(long)]
    pub teacher_end: Option<f32>,
    /// `local`: choose among the neighbouring viewpoints each step. `graph`: keep a map of
    /// the episode and choose among every viewpoint seen but not visited (walking the known
    /// route there), with word matches between the instruction and the objects in view; STOP
    /// ends at the visited viewpoint it scored best. The checkpoint records the kind, and
    /// every command that takes `--policy` runs either.
    #[arg(long, default_value = "local", value_parser = ["local", "graph"])]
    pub policy_kind: String,
}

pub fn pretrain(args: &PretrainArgs) -> anyhow::Result<()> {
    let world = load_world(&args.world.spec)?;
    let settings = BaseSettings {
        epochs: args.epochs,
        lr: args.lr,
        hidden: args.hidden,
        seed: args.seed,
        teacher_end: args.teacher_end,
        kind: args
            .policy_kind
            .parse()
            .map_err(|e: feedtta::policy::kind::UnknownKind| {
                super::args::UsageError(e.to_string())
            })?,
    };
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| trained_policy_path(&args.world.spec, settings.kind));
    let mut printer = TrainingPrinter::new(&args.world.spec);
    train_base(&world, &args.world.spec, &settings, &out, &mut |t| {
        printer.show(t)
    })
    .map_err(|e| match e {
        e @ (feedtta::learn::base::BaseError::BadLearningRate(_)
        | feedtta::learn::base::BaseError::BadTeacher(_)
        | feedtta::learn::base::BaseError::Model(_)) => {
            super::args::UsageError(e.to_string()).into()
        }
        e => anyhow::Error::from(e),
    })
}
