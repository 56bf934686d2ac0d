//! `feedtta world`: what a world split holds.

use std::path::PathBuf;

use anyhow::Context;
use clap::Args;

use super::args::{SplitArgs, WorldArgs, load_world};
use feedtta::world::World;
use feedtta::world::summary::{WorldSummary, summarize_world};

/// The world to load: `synth`, `synth:SEED`, `synth:SEED:SHIFTS`, or real scans: `r2r:DIR`
/// (DIR holds `R2R_<split>.json`) or `reverie:DIR` (`REVERIE_<split>.json`), with the
/// Matterport `connectivity/` folder (and REVERIE's `BBox/`) in DIR, beside it, or named by
/// --connectivity / --bbox.
#[derive(Debug, Args)]
pub struct WorldCommandArgs {
    #[command(flatten)]
    pub world: WorldArgs,
    #[command(flatten)]
    pub split: SplitArgs,
    /// Also write the summary as JSON to this file.
    #[arg(long)]
    pub json: Option<PathBuf>,
}

fn print_summary(s: &WorldSummary, world: &World) {
    println!("world {}  split {}", s.world, s.split);
    println!("  scenes             {}", s.scenes);
    println!("  viewpoints         {} ({} edges)", s.viewpoints, s.edges);
    println!("  floors per scene   {:.2}", s.floors_mean);
    println!("  rooms per scene    {:.2}", s.rooms_mean);
    println!("  objects            {}", s.objects);
    println!(
        "  episodes           {} instructions over {} paths ({} goal-oriented, {} step-by-step)",
        s.instructions, s.paths, s.goal_oriented_paths, s.step_by_step_paths
    );
    println!(
        "  mean path length   {:.2} m ({:.2} moves)",
        s.mean_path_length_m, s.mean_path_moves
    );
    println!(
        "  vocabulary         {} words, {:.1} % shared with train",
        s.vocabulary_size, s.vocabulary_overlap_with_train
    );
    if !s.words_absent_from_train.is_empty() {
        let shown: Vec<&str> = s
            .words_absent_from_train
            .iter()
            .take(12)
            .map(String::as_str)
            .collect();
        let more = s.words_absent_from_train.len().saturating_sub(shown.len());
        let tail = if more > 0 {
            format!(" (+{more} more)")
        } else {
            String::new()
        };
        println!("  never in train     {}{tail}", shown.join(", "));
    }
    let split = s.split;
    if let Some(e) = world.episodes(split).first() {
        println!(
            "  first episode      {}: {}",
            e.instr_id(0),
            e.instructions[0]
        );
    }
}

pub fn world(args: &WorldCommandArgs) -> anyhow::Result<()> {
    let split = args.split.split;
    let world = load_world(&args.world.spec)?;
    let summary = summarize_world(&world, split);
    print_summary(&summary, &world);
    if let Some(path) = &args.json {
        let text = serde_json::to_string_pretty(&summary)?;
        std::fs::write(path, text + "\n").with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(())
}
