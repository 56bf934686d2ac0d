//! Command-line definitions and the commands themselves; with `experiments.rs` and
//! `session_cmd.rs`, the only code that prints.

use std::path::PathBuf;

use anyhow::Context;
use clap::{Args, Parser, Subcommand};
use serde::Serialize;

use feedtta::render::{PanoramaOptions, render_panorama};
use feedtta::sim::observe;
use feedtta::world::{InstructionStyle, Split, World};

#[derive(Debug, Parser)]
#[command(
    name = "feedtta",
    version,
    about = "Teach a navigation agent with success/fail feedback (FeedTTA)"
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Option<Command>,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Label episodes in the terminal while the policy learns (what a bare `feedtta` runs).
    Annotate(Box<crate::annotate::AnnotateArgs>),
    /// Summarise a world split: scenes, viewpoints, episodes, path lengths, vocabulary.
    World(WorldArgs),
    /// Render the start panorama of an episode to a PNG.
    Render(RenderArgs),
    /// Pretrain the base policy by imitation on the train split, then score it.
    Pretrain(PretrainArgs),
    /// Adapt a policy online on a stream of unseen episodes with simulated feedback.
    Adapt(Box<AdaptArgs>),
    /// Serve the browser annotator: sessions over HTTP for several people at once.
    Serve(crate::serve_cmd::ServeArgs),
    /// Score an agent's R2R/REVERIE results file as the official evaluation scripts do.
    Eval(crate::eval_cmd::EvalArgs),
    /// Reproduce one of the paper's analyses (or `all`) into docs/results.md.
    Experiment(crate::experiments::ExperimentArgs),
    /// Annotation sessions: new, run (from a script), list, show.
    Session(crate::session_cmd::SessionArgs),
    /// Re-execute a recorded session from its initial policy and check every digest.
    Replay(crate::session_cmd::ReplayArgs),
    /// Write a session's labels as a feedback dataset (jsonl or csv).
    Export(crate::session_cmd::ExportArgs),
}

#[derive(Debug, Args)]
pub struct AdaptArgs {
    #[command(flatten)]
    pub source: SourceArgs,
    #[command(flatten)]
    pub learner: LearnerArgs,
    /// gt, noisy:ACCURACY, inverted, first-k:FRACTION, interval:K or llm (see --llm-*).
    #[arg(long, default_value = "gt")]
    pub oracle: String,
    #[command(flatten)]
    pub llm: LlmArgs,
    /// general, continual or per-scene.
    #[arg(long, default_value = "general")]
    pub order: String,
    /// greedy or sample:TEMPERATURE [default: sample:0.5].
    #[arg(long)]
    pub rollout: Option<String>,
    /// Stream length (default: every stream episode once).
    #[arg(long)]
    pub episodes: Option<usize>,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Write the report as JSON here.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Also write wall-clock medians into the JSON (they make it differ run to run).
    #[arg(long)]
    pub timing: bool,
    /// After the stream, score the adapted policy on val-seen beside the base (forgetting).
    #[arg(long)]
    pub eval_seen: bool,
    #[command(flatten)]
    pub rerun: crate::rerun_cmd::RerunArgs,
}

/// The language-model oracle (`--oracle llm`): an OpenAI-compatible chat-completions server.
#[derive(Debug, Clone, Args)]
pub struct LlmArgs {
    /// Server base URL (`.../v1`; `/chat/completions` is appended unless present).
    #[arg(long)]
    pub llm_url: Option<String>,
    /// Model name the server knows.
    #[arg(long)]
    pub llm_model: Option<String>,
    /// Environment variable holding the API key (the key itself never goes on the command line).
    #[arg(long, value_name = "VAR")]
    pub llm_key_env: Option<String>,
    /// Send the final panorama as an image (true) or a text description of it (false).
    #[arg(long, default_value_t = true, action = clap::ArgAction::Set)]
    pub llm_vision: bool,
    /// Directory of prompt files replacing the built-in ones (see prompts/README.md).
    #[arg(long)]
    pub llm_prompts: Option<PathBuf>,
    /// Answer cache [default: the feedtta cache directory, `llm/`].
    #[arg(long)]
    pub llm_cache: Option<PathBuf>,
    /// Seconds to wait for one answer.
    #[arg(long, default_value_t = 60.0)]
    pub llm_timeout: f64,
    /// Retries after a failed request (with exponential backoff from 0.5 s).
    #[arg(long, default_value_t = 3)]
    pub llm_retries: u32,
}

impl LlmArgs {
    pub fn config(&self) -> feedtta::oracle::llm::LlmConfig {
        feedtta::oracle::llm::LlmConfig {
            url: self.llm_url.clone().unwrap_or_default(),
            model: self.llm_model.clone().unwrap_or_default(),
            key_env: self.llm_key_env.clone(),
            vision: self.llm_vision,
            prompts: self.llm_prompts.clone(),
            cache: Some(
                self.llm_cache
                    .clone()
                    .unwrap_or_else(|| cache_dir().join("llm")),
            ),
            timeout_secs: self.llm_timeout,
            retries: self.llm_retries,
            ..Default::default()
        }
    }
}

/// Where the episodes and the initial policy come from, shared by `adapt` and the session
/// commands.
#[derive(Debug, Clone, Args)]
pub struct SourceArgs {
    /// `synth[:SEED[:SHIFTS]]`, `r2r:DIR` or `reverie:DIR` (see `feedtta world --help`).
    #[arg(long, default_value = "synth")]
    pub world: String,
    #[command(flatten)]
    pub data: DataArgs,
    #[arg(long, default_value = "val-unseen")]
    pub split: String,
    /// Policy checkpoint (default: the world's cached base policy, trained once if missing).
    #[arg(long)]
    pub policy: Option<PathBuf>,
}

/// The learner's settings, shared by `adapt` and the session commands.
#[derive(Debug, Clone, Args)]
pub struct LearnerArgs {
    /// none, feedtta, tent, fstta or dense.
    #[arg(long, default_value = "feedtta")]
    pub method: String,
    /// Gradient regulariser for feedtta/dense: sgr, gd, gs or none [default: sgr].
    #[arg(long)]
    pub reg: Option<String>,
    /// Reversion rate p (SGR's Bernoulli mask probability) [default: 0.05].
    #[arg(long)]
    pub p: Option<f32>,
    /// Reversion magnitude alpha (< 0 for sgr, > 0 for gs; gd uses 0) [default: -0.2].
    #[arg(long, allow_negative_numbers = true)]
    pub alpha: Option<f32>,
    /// Learning rate [default: 0.003].
    #[arg(long)]
    pub lr: Option<f32>,
    /// Discount of the per-step weights gamma^(T-t-1) [default: 0.9].
    #[arg(long)]
    pub gamma: Option<f32>,
    /// sgd (Eq. 6 as written) or adam [default: sgd].
    #[arg(long)]
    pub optimizer: Option<String>,
    /// Clip each episode's gradient to this L2 norm, 0 for none [default: 5].
    #[arg(long)]
    pub clip: Option<f32>,
    /// Beyond the paper, off by default: a reward baseline, ema:DECAY.
    #[arg(long)]
    pub baseline: Option<String>,
}

impl LearnerArgs {
    /// The checked learner config these flags describe (defaults: [`LearnerConfig::default`]).
    pub fn config(&self) -> anyhow::Result<feedtta::learn::tta::LearnerConfig> {
        use feedtta::learn::tta::{LearnError, LearnerConfig, Method, RegKind, parse_baseline};
        let usage = |e: LearnError| -> anyhow::Error { UsageError(e.to_string()).into() };
        let mut learner = LearnerConfig {
            method: self.method.parse().map_err(usage)?,
            ..LearnerConfig::default()
        };
        if let Some(reg) = &self.reg {
            learner.reg.kind = reg.parse().map_err(usage)?;
        }
        // The regulariser belongs to the feedback learners; the others ignore it.
        if !matches!(learner.method, Method::Feedtta | Method::Dense) {
            learner.reg.kind = RegKind::None;
        }
        learner.reg.p = self.p.unwrap_or(learner.reg.p);
        learner.reg.alpha = self.alpha.unwrap_or(learner.reg.alpha);
        learner.lr = self.lr.unwrap_or(learner.lr);
        learner.gamma = self.gamma.unwrap_or(learner.gamma);
        if let Some(o) = &self.optimizer {
            learner.optimizer = o.parse().map_err(usage)?;
        }
        if let Some(c) = self.clip {
            learner.max_grad_norm = Some(c).filter(|&c| c != 0.0);
        }
        learner.baseline_decay = self
            .baseline
            .as_deref()
            .map(parse_baseline)
            .transpose()
            .map_err(usage)?;
        learner.check().map_err(usage)
    }
}

/// `--rollout greedy|sample:T`, or the default.
pub fn parse_rollout(
    s: Option<&str>,
    default: feedtta::policy::agent::RolloutMode,
) -> anyhow::Result<feedtta::policy::agent::RolloutMode> {
    match s {
        Some(r) => r
            .parse()
            .map_err(|e: feedtta::policy::agent::BadRolloutMode| UsageError(e.to_string()).into()),
        None => Ok(default),
    }
}

#[derive(Debug, Args)]
pub struct PretrainArgs {
    /// `synth[:SEED[:SHIFTS]]`, `r2r:DIR` or `reverie:DIR`; trains on its train split.
    #[arg(long, default_value = "synth")]
    pub world: String,
    #[command(flatten)]
    pub data: DataArgs,
    /// Output checkpoint (safetensors; metadata goes to `<out>.json`). Default: the world's
    /// cached base policy, which `adapt` and the annotator use.
    #[arg(long)]
    pub out: Option<PathBuf>,
    #[arg(long)]
    pub epochs: Option<usize>,
    #[arg(long)]
    pub lr: Option<f32>,
    #[arg(long, default_value_t = 32)]
    pub hidden: usize,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
}

#[derive(Debug, Args)]
pub struct WorldArgs {
    /// World to load: `synth`, `synth:SEED`, `synth:SEED:SHIFTS`, or real scans: `r2r:DIR`
    /// (DIR holds `R2R_<split>.json`) or `reverie:DIR` (`REVERIE_<split>.json`), with the
    /// Matterport `connectivity/` folder (and REVERIE's `BBox/`) in DIR, beside it, or named
    /// by --connectivity / --bbox.
    #[arg(long, default_value = "synth")]
    pub world: String,
    #[command(flatten)]
    pub data: DataArgs,
    /// Split: train, val-seen or val-unseen.
    #[arg(long, default_value = "val-unseen")]
    pub split: String,
    /// Also write the summary as JSON to this file.
    #[arg(long)]
    pub json: Option<PathBuf>,
}

#[derive(Debug, Args)]
#[command(group = clap::ArgGroup::new("what").required(true).args(["episode", "scene"]))]
pub struct RenderArgs {
    #[arg(long, default_value = "synth")]
    pub world: String,
    #[command(flatten)]
    pub data: DataArgs,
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

/// Separate locations of the Matterport and REVERIE folders for `--world r2r:DIR` /
/// `reverie:DIR`, when they are not in DIR or beside it.
#[derive(Debug, Clone, Default, Args)]
pub struct DataArgs {
    /// Folder of `<scan>_connectivity.json` files [default: DIR/connectivity,
    /// DIR/../connectivity or DIR/../matterport/connectivity].
    #[arg(long, value_name = "DIR")]
    pub connectivity: Option<PathBuf>,
    /// REVERIE's `BBox/` folder of `<scan>_<viewpoint>.json` object boxes [default: DIR/BBox,
    /// DIR/../BBox or DIR/../reverie/BBox]; R2R worlds use it too when found, for what the
    /// agent sees.
    #[arg(long, value_name = "DIR")]
    pub bbox: Option<PathBuf>,
}

impl DataArgs {
    /// Folds the flags into the world spec (`r2r:DIR|connectivity=..|bbox=..`), with every
    /// path made absolute, so a session file or a cache key names the same files from any
    /// working directory.
    pub fn fold(&self, world: &mut String) -> Result<(), UsageError> {
        use feedtta::world::matterport::{DataPaths, parse_location};
        let Some((kind, rest)) = world
            .split_once(':')
            .filter(|(k, _)| *k == "r2r" || *k == "reverie")
        else {
            if self.connectivity.is_some() || self.bbox.is_some() {
                return Err(UsageError(format!(
                    "--connectivity and --bbox apply to `r2r:DIR` and `reverie:DIR` worlds, not `{world}`"
                )));
            }
            return Ok(());
        };
        let (dir, mut paths) =
            parse_location(world, rest).map_err(|e| UsageError(e.to_string()))?;
        if let Some(c) = &self.connectivity {
            paths.connectivity = Some(c.clone());
        }
        if let Some(b) = &self.bbox {
            paths.bbox = Some(b.clone());
        }
        let abs =
            |p: &std::path::Path| std::fs::canonicalize(p).unwrap_or_else(|_| p.to_path_buf());
        let paths = DataPaths {
            connectivity: paths.connectivity.as_deref().map(abs),
            bbox: paths.bbox.as_deref().map(abs),
        };
        *world = paths.spec(kind, &abs(&dir));
        Ok(())
    }
}

/// An error the user caused by naming something that does not exist: exit code 2.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct UsageError(pub String);

pub(crate) fn load_world(spec: &str) -> anyhow::Result<World> {
    World::from_spec(spec).map_err(|e| UsageError(e.to_string()).into())
}

/// The world, shared: while the caller holds it, a session created on the same spec uses
/// it instead of building it again (a real-scan world is a quarter-second load).
pub(crate) fn load_shared_world(spec: &str) -> anyhow::Result<std::sync::Arc<World>> {
    World::shared(spec).map_err(|e| UsageError(e.to_string()).into())
}

pub(crate) fn parse_split(s: &str) -> anyhow::Result<Split> {
    s.parse::<Split>()
        .map_err(|e| UsageError(e.to_string()).into())
}

#[derive(Debug, Serialize)]
pub struct WorldSummary {
    pub world: String,
    pub split: Split,
    pub scenes: usize,
    pub viewpoints: usize,
    pub edges: usize,
    pub floors_mean: f64,
    pub rooms_mean: f64,
    pub objects: usize,
    pub paths: usize,
    pub instructions: usize,
    pub goal_oriented_paths: usize,
    pub step_by_step_paths: usize,
    pub mean_path_length_m: f64,
    pub mean_path_moves: f64,
    pub vocabulary_size: usize,
    /// Percentage of this split's word types that also occur in train instructions.
    pub vocabulary_overlap_with_train: f64,
    pub words_absent_from_train: Vec<String>,
}

pub fn summarize_world(world: &World, split: Split) -> WorldSummary {
    let scenes: Vec<_> = world.scenes_of(split).collect();
    let episodes = world.episodes(split);
    let n_eps = episodes.len().max(1) as f64;
    let vocab = world.vocabulary(split);
    let train = world.vocabulary(Split::Train);
    let absent: Vec<String> = vocab.difference(&train).cloned().collect();
    let rooms = |s: &&feedtta::world::Scene| {
        s.regions
            .iter()
            .filter(|r| r.kind != "hallway" && r.kind != "stairs")
            .count()
    };
    WorldSummary {
        world: world.name.clone(),
        split,
        scenes: scenes.len(),
        viewpoints: scenes.iter().map(|s| s.viewpoints.len()).sum(),
        edges: scenes.iter().map(|s| s.graph.num_edges()).sum(),
        floors_mean: scenes.iter().map(|s| s.num_floors() as f64).sum::<f64>()
            / scenes.len().max(1) as f64,
        rooms_mean: scenes.iter().map(|s| rooms(s) as f64).sum::<f64>()
            / scenes.len().max(1) as f64,
        objects: scenes.iter().map(|s| s.objects.len()).sum(),
        paths: episodes.len(),
        instructions: episodes.iter().map(|e| e.instructions.len()).sum(),
        goal_oriented_paths: episodes
            .iter()
            .filter(|e| e.style == InstructionStyle::GoalOriented)
            .count(),
        step_by_step_paths: episodes
            .iter()
            .filter(|e| e.style == InstructionStyle::StepByStep)
            .count(),
        mean_path_length_m: episodes
            .iter()
            .map(|e| {
                world.scenes[e.scene]
                    .graph
                    .distance(e.start(), e.goal_viewpoint())
            })
            .sum::<f64>()
            / n_eps,
        mean_path_moves: episodes
            .iter()
            .map(|e| (e.path.len() - 1) as f64)
            .sum::<f64>()
            / n_eps,
        vocabulary_size: vocab.len(),
        vocabulary_overlap_with_train: if vocab.is_empty() {
            100.0
        } else {
            100.0 * (vocab.len() - absent.len()) as f64 / vocab.len() as f64
        },
        words_absent_from_train: absent,
    }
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

pub fn world(args: &WorldArgs) -> anyhow::Result<()> {
    let split = parse_split(&args.split)?;
    let world = load_world(&args.world)?;
    let summary = summarize_world(&world, split);
    print_summary(&summary, &world);
    if let Some(path) = &args.json {
        let text = serde_json::to_string_pretty(&summary)?;
        std::fs::write(path, text + "\n").with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(())
}

pub fn render(args: &RenderArgs) -> anyhow::Result<()> {
    let world = load_world(&args.world)?;
    let (scene, vp, heading, caption) = match (&args.episode, &args.scene) {
        (Some(id), _) => {
            let (split, task) = world
                .find_task(id)
                .map_err(|e| UsageError(format!("{e} in world {}", args.world)))?;
            let episode = &world.episodes(split)[task.episode];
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
                .map_err(|e| UsageError(format!("{e} in world {}", args.world)))?;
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
    };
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

/// Where a world's base policy is cached: `$FEEDTTA_CACHE`, else `$XDG_CACHE_HOME/feedtta`,
/// else `~/.cache/feedtta`.
pub fn cache_dir() -> PathBuf {
    if let Some(d) = std::env::var_os("FEEDTTA_CACHE") {
        return PathBuf::from(d);
    }
    if let Some(d) = std::env::var_os("XDG_CACHE_HOME") {
        return PathBuf::from(d).join("feedtta");
    }
    match std::env::var_os("HOME") {
        Some(h) => PathBuf::from(h).join(".cache").join("feedtta"),
        None => PathBuf::from(".feedtta-cache"),
    }
}

pub fn base_policy_path(world: &str) -> PathBuf {
    let name: String = world
        .chars()
        .map(|c| if c.is_ascii_alphanumeric() { c } else { '-' })
        .collect();
    cache_dir().join(format!("base-{name}.safetensors"))
}

pub(crate) fn print_metrics_row(name: &str, m: &feedtta::metrics::Metrics) {
    println!(
        "  {name:<11} {:>6} {:>6.2} {:>6.2} {:>6.2} {:>6.2} {:>6.2} {:>7} {:>7}",
        m.episodes,
        m.tl,
        m.ne,
        m.sr,
        m.osr,
        m.spl,
        m.rgs
            .map(|x| format!("{x:.2}"))
            .unwrap_or_else(|| "-".into()),
        m.rgspl
            .map(|x| format!("{x:.2}"))
            .unwrap_or_else(|| "-".into()),
    );
}

pub fn print_metrics_header() {
    println!(
        "  {:<11} {:>6} {:>6} {:>6} {:>6} {:>6} {:>6} {:>7} {:>7}",
        "", "N", "TL", "NE", "SR", "OSR", "SPL", "RGS", "RGSPL"
    );
}

pub fn pretrain(args: &PretrainArgs) -> anyhow::Result<()> {
    let world = load_world(&args.world)?;
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| base_policy_path(&args.world));
    train_base(&world, args, &out)
}

/// Trains a base policy on `world` with the settings of `args` and saves it to `out`.
fn train_base(world: &World, args: &PretrainArgs, out: &std::path::Path) -> anyhow::Result<()> {
    use feedtta::learn::pretrain::{PretrainConfig, pretrain};
    use feedtta::policy::agent::Agent;
    use feedtta::policy::checkpoint::{CheckpointMeta, save};
    use feedtta::policy::{Model, ModelConfig};

    let mut config = PretrainConfig {
        seed: args.seed,
        ..PretrainConfig::default()
    };
    if let Some(e) = args.epochs {
        config.epochs = e;
    }
    if let Some(lr) = args.lr {
        anyhow::ensure!(
            lr.is_finite() && lr > 0.0,
            UsageError(format!("--lr must be positive, not {lr}"))
        );
        config.lr = lr;
    }
    let model = Model::new(ModelConfig {
        hidden: args.hidden,
        ..ModelConfig::default()
    })
    .map_err(|e| UsageError(e.to_string()))?;
    println!(
        "pretraining on {} train: {} instructions, {} epochs, {} parameters ({} adaptable)",
        args.world,
        world.tasks(Split::Train).len(),
        config.epochs,
        model.num_params(),
        model.num_adaptable()
    );
    let mut agent = Agent::new(
        model.clone(),
        world.lexicon.clone(),
        feedtta::sim::DEFAULT_STEP_CAP,
    );
    let total = (world.tasks(Split::Train).len() * config.epochs) as u64;
    let bar = indicatif::ProgressBar::new(total);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "  {bar:40} {pos}/{len} episodes  {msg}  eta {eta}",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let (params, report) = pretrain(world, &mut agent, &config, &mut |done, _, loss| {
        bar.set_position(done as u64);
        bar.set_message(format!("loss {loss:.3}"));
    });
    bar.finish_and_clear();
    for e in &report.epochs {
        println!(
            "  epoch {:>2}  teacher {:.2}  loss {:.3}  expert agreement {:.1} %",
            e.epoch + 1,
            e.teacher,
            e.loss,
            100.0 * e.accuracy
        );
    }
    println!("base policy, greedy ({:.0} s):", report.seconds);
    print_metrics_header();
    print_metrics_row("val-seen", &report.val_seen);
    print_metrics_row("val-unseen", &report.val_unseen);
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    let meta = CheckpointMeta {
        vocabulary: world.vocabulary(Split::Train).into_iter().collect(),
        pretrain: Some(config),
        report: Some(report),
        ..CheckpointMeta::new(&model, &params, &args.world)
    };
    save(out, &model, &params, &meta)?;
    println!("saved {}", out.display());
    Ok(())
}

/// An untrained policy (default architecture, initialised from seed 0), cached: the stand-in
/// for sessions that label another agent's trajectories and never run a policy of ours.
pub(crate) fn untrained_policy() -> anyhow::Result<PathBuf> {
    use feedtta::policy::checkpoint::{CheckpointMeta, save};
    use feedtta::policy::{Model, ModelConfig};
    use rand::SeedableRng;
    let path = cache_dir().join("untrained-policy.safetensors");
    if !path.exists() {
        let model = Model::new(ModelConfig {
            hidden: 32,
            ..ModelConfig::default()
        })?;
        let params = model.init_params(&mut rand_chacha::ChaCha8Rng::seed_from_u64(0));
        std::fs::create_dir_all(cache_dir())
            .with_context(|| format!("creating {}", cache_dir().display()))?;
        let meta = CheckpointMeta::new(&model, &params, "untrained");
        save(&path, &model, &params, &meta)?;
    }
    Ok(path)
}

/// Loads `--policy`, or the world's cached base policy, training and caching it first if
/// it is not there yet.
pub(crate) fn load_policy(
    world: &World,
    spec: &str,
    path: Option<&std::path::Path>,
) -> anyhow::Result<(
    feedtta::policy::Model,
    Vec<f32>,
    feedtta::policy::checkpoint::CheckpointMeta,
    PathBuf,
)> {
    let path = match path {
        Some(p) => p.to_path_buf(),
        None => {
            let p = base_policy_path(spec);
            if !p.exists() {
                println!(
                    "no cached base policy for {spec} at {}: training it once",
                    p.display()
                );
                train_base(
                    world,
                    &PretrainArgs {
                        world: spec.to_string(),
                        data: DataArgs::default(),
                        out: Some(p.clone()),
                        epochs: None,
                        lr: None,
                        hidden: 32,
                        seed: 0,
                    },
                    &p,
                )?;
            }
            p
        }
    };
    let (model, params, meta) = feedtta::policy::checkpoint::load(&path)?;
    Ok((model, params, meta, path))
}

fn print_row(name: &str, r: &feedtta::learn::adapt::TableRow) {
    let opt = |x: Option<f64>| x.map(|v| format!("{v:.2}")).unwrap_or_else(|| "-".into());
    println!(
        "  {name:<22} {:>5} {:>6.2} {:>6.2} {:>6.2} {:>6.2} {:>6.2} {:>6} {:>6} {:>6} {:>6} {:>6}",
        r.episodes,
        r.tl,
        r.ne,
        r.sr,
        r.osr,
        r.spl,
        opt(r.rgs),
        opt(r.rgspl),
        opt(r.asr),
        opt(r.psr),
        opt(r.csr)
    );
}

pub fn adapt(args: &AdaptArgs) -> anyhow::Result<()> {
    use feedtta::learn::adapt::{AdaptConfig, Order, run_adapt_observed};
    use feedtta::oracle::OracleSpec;
    use feedtta::policy::agent::Agent;

    let usage = |e: String| -> anyhow::Error { UsageError(e).into() };
    let defaults = AdaptConfig::default();
    let split = parse_split(&args.source.split)?;
    let learner = args.learner.config()?;
    let mut oracle: OracleSpec = args
        .oracle
        .parse()
        .map_err(|e: feedtta::oracle::OracleError| usage(e.to_string()))?;
    if let OracleSpec::Llm(c) = &mut oracle {
        *c = args.llm.config();
        // Fail now on a missing URL, model or key, not after the policy is loaded.
        feedtta::oracle::llm::LlmOracle::new(c.clone()).map_err(|e| usage(e.to_string()))?;
    }
    let order: Order = args.order.parse().map_err(usage)?;
    let rollout = parse_rollout(args.rollout.as_deref(), defaults.rollout)?;
    if oracle == OracleSpec::Human {
        return Err(usage(
            feedtta::oracle::OracleError::NeedsFrontEnd.to_string(),
        ));
    }
    let world = load_world(&args.source.world)?;
    let (model, params, meta, policy_path) =
        load_policy(&world, &args.source.world, args.source.policy.as_deref())?;
    let config = AdaptConfig {
        split,
        learner,
        oracle,
        order,
        rollout,
        episodes: args.episodes,
        seed: args.seed,
        eval_seen: args.eval_seen,
        ..defaults
    };
    let record = serde_json::json!({
        "world": args.source.world,
        "split": split,
        "policy": policy_path.display().to_string(),
        "policy_digest": meta.param_digest,
        "method": args.learner.method,
        "reg": config.learner.reg.kind,
        "p": config.learner.reg.p,
        "alpha": config.learner.reg.alpha,
        "lr": config.learner.lr,
        "optimizer": config.learner.optimizer,
        "max_grad_norm": config.learner.max_grad_norm,
        "gamma": config.learner.gamma,
        "oracle": config.oracle.to_string(),
        "order": args.order,
        "rollout": config.rollout.to_string(),
        "episodes": config.episodes,
        "seed": config.seed,
        "baseline": args.learner.baseline,
        "heldout_fraction": config.heldout_fraction,
        "adaptable_parameters": model.num_adaptable(),
    });
    let mut agent = Agent::new(model, world.lexicon.clone(), feedtta::sim::DEFAULT_STEP_CAP);
    let bar = indicatif::ProgressBar::new(0);
    bar.set_style(
        indicatif::ProgressStyle::with_template("  {bar:40} {pos}/{len} episodes  eta {eta}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let world = std::sync::Arc::new(world);
    let mut rec = crate::rerun_cmd::Rec::start(&args.rerun, world.clone())?;
    rec.close_on_ctrl_c();
    let mut report = run_adapt_observed(
        &world,
        &mut agent,
        &params,
        &config,
        record,
        true,
        &mut |done, total| {
            bar.set_length(total as u64);
            bar.set_position(done as u64);
        },
        &mut |step| {
            if let Some(w) = rec.adapt_step(step) {
                bar.suspend(|| eprintln!("warning: {w}"));
            }
        },
    )?;
    bar.finish_and_clear();
    rec.finish()?;
    println!(
        "{} on {} {} ({} order, {} rollouts, oracle {}), seed {}",
        args.learner.method,
        args.source.world,
        split,
        args.order,
        config.rollout,
        config.oracle,
        args.seed
    );
    println!(
        "  {:<22} {:>5} {:>6} {:>6} {:>6} {:>6} {:>6} {:>6} {:>6} {:>6} {:>6} {:>6}",
        "", "N", "TL", "NE", "SR", "OSR", "SPL", "RGS", "RGSPL", "ASR", "PSR", "CSR"
    );
    print_row("stream: base", &report.base_metrics);
    if let Some(g) = &report.base_greedy_metrics {
        print_row("stream: base (greedy)", g);
    }
    print_row("stream: adapted", &report.metrics);
    print_row("held-out: base", &report.heldout_base_metrics);
    print_row("held-out: adapted", &report.heldout_metrics);
    if let (Some(b), Some(a)) = (&report.seen_base_metrics, &report.seen_metrics) {
        print_row("val-seen: base", b);
        print_row("val-seen: adapted", a);
    }
    let q = &report.oracle_quality;
    let pc = |x: Option<f64>| x.map_or("-".into(), |v| format!("{v:.1} %"));
    println!(
        "  oracle {}: accuracy {}, recall {}, precision {} over {} judged episodes; {} without feedback",
        q.oracle,
        pc(q.agreement.accuracy),
        pc(q.agreement.recall),
        pc(q.agreement.precision),
        q.agreement.labels,
        q.no_feedback
    );
    if q.stats.calls + q.stats.cached > 0 {
        println!(
            "  model calls {}, cached answers {}, answers neither Yes nor No {}",
            q.stats.calls, q.stats.cached, q.stats.invalid_answers
        );
    }
    let t = &report.timing;
    println!(
        "  timing: rollout {} us, update {} us (medians)",
        t.rollout_us_median
            .map(|x| format!("{x:.0}"))
            .unwrap_or_else(|| "-".into()),
        t.update_us_median
            .map(|x| format!("{x:.0}"))
            .unwrap_or_else(|| "-".into())
    );
    if let Some(path) = &args.json {
        if !args.timing {
            report.timing.rollout_us_median = None;
            report.timing.update_us_median = None;
        }
        let text = serde_json::to_string_pretty(&report)?;
        std::fs::write(path, text + "\n").with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(())
}

/// Folds `--connectivity`/`--bbox` into the `--world` spec of whichever command has one.
fn fold_data_args(command: &mut Option<Command>) -> Result<(), UsageError> {
    use crate::session_cmd::SessionCommand;
    match command {
        Some(Command::World(a)) => a.data.fold(&mut a.world),
        Some(Command::Render(a)) => a.data.fold(&mut a.world),
        Some(Command::Pretrain(a)) => a.data.fold(&mut a.world),
        Some(Command::Adapt(a)) => a.source.data.fold(&mut a.source.world),
        Some(Command::Eval(a)) => a.data.fold(&mut a.world),
        Some(Command::Experiment(a)) => {
            a.as_typed = format!("--world {}", a.world);
            for (flag, p) in [
                ("connectivity", &a.data.connectivity),
                ("bbox", &a.data.bbox),
            ] {
                if let Some(p) = p {
                    a.as_typed += &format!(" --{flag} {}", p.display());
                }
            }
            a.data.fold(&mut a.world)
        }
        Some(Command::Annotate(a)) => a.source.data.fold(&mut a.source.world),
        Some(Command::Session(a)) => match &mut a.command {
            SessionCommand::New(n) => n.source.data.fold(&mut n.source.world),
            _ => Ok(()),
        },
        _ => Ok(()),
    }
}

pub fn run(mut cli: Cli) -> anyhow::Result<()> {
    fold_data_args(&mut cli.command)?;
    match cli.command {
        Some(Command::World(a)) => world(&a),
        Some(Command::Render(a)) => render(&a),
        Some(Command::Pretrain(a)) => pretrain(&a),
        Some(Command::Adapt(a)) => adapt(&a),
        Some(Command::Eval(a)) => crate::eval_cmd::eval(&a),
        Some(Command::Serve(a)) => crate::serve_cmd::serve(&a),
        Some(Command::Experiment(a)) => crate::experiments::experiment(&a),
        Some(Command::Session(a)) => crate::session_cmd::run(&a),
        Some(Command::Replay(a)) => crate::session_cmd::replay(&a),
        Some(Command::Export(a)) => crate::session_cmd::export(&a),
        Some(Command::Annotate(a)) => crate::annotate::annotate(&a),
        None => crate::annotate::annotate(&crate::annotate::AnnotateArgs::defaults()),
    }
}
