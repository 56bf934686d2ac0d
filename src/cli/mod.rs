//! The binary's wing: argument definitions and the commands, one file each (`args.rs` holds
//! the flags several share). This module only parses and dispatches; it is, with the
//! command files, the only code that prints.

mod adapt;
pub mod annotate;
mod args;
mod eval;
mod experiment;
mod predict;
mod pretrain;
mod render;
mod replay;
mod rerun;
mod serve;
mod session;
mod user;
mod world;

use clap::{Parser, Subcommand};

pub use args::UsageError;

#[derive(Debug, Parser)]
#[command(
    name = "feedtta",
    version,
    about = "Teach a navigation agent with success/fail feedback (FeedTTA)"
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Option<Verb>,
}

#[derive(Debug, Subcommand)]
pub enum Verb {
    /// Label episodes in the terminal while the policy learns (what a bare `feedtta` runs).
    Annotate(Box<annotate::AnnotateArgs>),
    /// Summarise a world split: scenes, viewpoints, episodes, path lengths, vocabulary.
    World(world::WorldCommandArgs),
    /// Render the start panorama of an episode to a PNG.
    Render(render::RenderArgs),
    /// Pretrain the base policy by imitation on the train split, then score it.
    Pretrain(pretrain::PretrainArgs),
    /// Adapt a policy online on a stream of unseen episodes with simulated feedback.
    Adapt(Box<adapt::AdaptArgs>),
    /// Serve the browser annotator: sessions over HTTP for several people at once.
    Serve(serve::ServeArgs),
    /// Score an agent's R2R/REVERIE results file as the official evaluation scripts do.
    Eval(eval::EvalArgs),
    /// Write a policy's greedy episodes on a split as an R2R/REVERIE results file.
    Predict(predict::PredictArgs),
    /// Reproduce one of the paper's analyses (or `all`) into docs/results.md.
    Experiment(experiment::ExperimentArgs),
    /// Annotation sessions: new, run (from a script), list, show.
    Session(session::SessionArgs),
    /// Re-execute a recorded session from its initial policy and check every digest.
    Replay(replay::ReplayArgs),
    /// Write a session's labels as a feedback dataset (jsonl or csv).
    Export(replay::ExportArgs),
    /// The people who may use a server's sessions: add (a key and a role), list, revoke.
    User(user::UserArgs),
}

/// Folds `--connectivity`/`--bbox` into the `--world` spec of whichever command has one.
fn fold_data_args(command: &mut Option<Verb>) -> Result<(), UsageError> {
    use session::SessionCommand;
    match command {
        Some(Verb::World(a)) => a.world.fold(),
        Some(Verb::Render(a)) => a.world.fold(),
        Some(Verb::Pretrain(a)) => a.world.fold(),
        Some(Verb::Adapt(a)) => a.source.world.fold(),
        Some(Verb::Eval(a)) => a.world.fold(),
        Some(Verb::Predict(a)) => a.world.fold(),
        Some(Verb::Experiment(a)) => {
            a.as_typed = format!("--world {}", a.world.spec);
            for (flag, p) in [
                ("connectivity", &a.world.data.connectivity),
                ("bbox", &a.world.data.bbox),
                ("wordnet", &a.world.data.wordnet),
                ("images", &a.world.data.images),
            ] {
                if let Some(p) = p {
                    a.as_typed += &format!(" --{flag} {}", p.display());
                }
            }
            a.world.fold()
        }
        Some(Verb::Annotate(a)) => a.new.world.fold(),
        Some(Verb::Session(a)) => match &mut a.command {
            SessionCommand::New(n) => n.new.world.fold(),
            _ => Ok(()),
        },
        _ => Ok(()),
    }
}

pub fn run(mut cli: Cli) -> anyhow::Result<()> {
    fold_data_args(&mut cli.command)?;
    match cli.command {
        Some(Verb::World(a)) => world::world(&a),
        Some(Verb::Render(a)) => render::render(&a),
        Some(Verb::Pretrain(a)) => pretrain::pretrain(&a),
        Some(Verb::Adapt(a)) => adapt::adapt(&a),
        Some(Verb::Eval(a)) => eval::eval(&a),
        Some(Verb::Predict(a)) => predict::predict(&a),
        Some(Verb::Serve(a)) => serve::serve(&a),
        Some(Verb::Experiment(a)) => experiment::experiment(&a),
        Some(Verb::Session(a)) => session::run(&a),
        Some(Verb::Replay(a)) => replay::replay(&a),
        Some(Verb::Export(a)) => replay::export(&a),
        Some(Verb::User(a)) => user::run(&a),
        Some(Verb::Annotate(a)) => annotate::annotate(&a),
        None => annotate::annotate(&annotate::AnnotateArgs::defaults()),
    }
}
