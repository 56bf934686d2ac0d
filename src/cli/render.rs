//! `feedtta render`: an episode's start panorama (or any viewpoint's) as a PNG.

use std::path::PathBuf;

use anyhow::Context;
use clap::Args;

use super::args::{UsageError, WorldArgs, load_world};
use feedtta::render::{PanoramaOptions, render_panorama};
use feedtta::sim::observe;

#[derive(Debug, Args)]
#[command(group = clap::ArgGroup::new("what").required(true).args(["episode", "scene"]))]
pub struct RenderArgs {
    #[command(flatten)]
    pub world: WorldArgs,
    /// Instruction id, `<path_id>_<k>` (see `feedtta world`): renders its start panorama.
    #[arg(long)]
    pub episode: Option<String>,
    /// Scene (scan) id: renders one of its viewpoints instead of an episode's start.
    #[arg(long, conflicts_with = "episode")]
    pub scene: Option<String>,
    /// Viewpoint id within `--scene` (default: its first viewpoint).
    #[arg(long, requires = "scene")]
    pub viewpoint: Option<String>,
    /// Agent heading in degrees for `--scene` (Matterport convention: 0 = +y, clockwise).
    #[arg(long, default_value_t = 0.0, requires = "scene")]
    pub heading: f64,
    /// Output PNG file.
    #[arg(long)]
    pub out: PathBuf,
    /// Width of one of the 36 view tiles in pixels (height is 3/4 of it).
    #[arg(long, default_value_t = 128, value_parser = clap::value_parser!(u32).range(32..=640))]
    pub tile_width: u32,
}

pub fn render(args: &RenderArgs) -> anyhow::Result<()> {
    let world = load_world(&args.world.spec)?;
    let (scene, vp, heading, caption) = match (&args.episode, &args.scene) {
        (Some(id), _) => {
            let (split, task) = world
                .find_task(id)
                .map_err(|e| UsageError(format!("{e} in world {}", args.world.spec)))?;
            let episode = world.episode(split, task).0;
            let caption = format!(
                "start of {id} ({split}): {}",
                episode.instructions[task.instruction]
            );
            (
                &world.scenes[episode.scene],
                episode.start(),
                episode.heading,
                caption,
            )
        }
        (None, Some(scan)) => {
            let scene = world
                .scene(scan)
                .map_err(|e| UsageError(format!("{e} in world {}", args.world.spec)))?;
            let vp = match &args.viewpoint {
                None => 0,
                Some(v) => scene.viewpoint_index(v).ok_or_else(|| {
                    UsageError(format!("unknown viewpoint `{v}` in scene {scan}"))
                })?,
            };
            let caption = format!("viewpoint {}", scene.viewpoints[vp].id);
            (scene, vp, args.heading.to_radians(), caption)
        }
        (None, None) => return Err(UsageError("give --episode or --scene".into()).into()),
    };
    let pano = observe(scene, vp, heading);
    let opts = PanoramaOptions {
        tile_width: args.tile_width,
        tile_height: args.tile_width * 3 / 4,
        centre_on_heading: true,
        highlight: None,
        // Legible at the picture's own size: letters 2 px per font pixel from 128 px tiles.
        text_scale: (args.tile_width / 64).max(1),
        words: true,
        marker_labels: Vec::new(),
        backdrop: world.skybox(scene, vp),
        // A viewpoint drawn alone: nothing is grounded.
        grounded: None,
    };
    for w in world.images.iter().flat_map(|i| i.take_warnings()) {
        eprintln!("warning: {w}");
    }
    let img = render_panorama(scene, &pano, &opts);
    let png = img.encode_png()?;
    std::fs::write(&args.out, &png).with_context(|| format!("writing {}", args.out.display()))?;
    println!(
        "{} ({}x{} px) in {}: {caption}",
        args.out.display(),
        img.width,
        img.height,
        scene.id
    );
    Ok(())
}
