//! The flags several commands share, and the small helpers that turn them into the engine's
//! types: where episodes and the policy come from, the learner's settings, the real-scan
//! folders, the sessions directory, and one set of session-creation flags.

use std::path::{Path, PathBuf};

use anyhow::Context;
use clap::Args;

use clap::builder::{PossibleValuesParser, TypedValueParser};
use feedtta::learn::base::{self, Training};
use feedtta::learn::settings::ON_OFF;
use feedtta::learn::{LEARNER_SETTINGS, LearnError, LearnerSettings, Setting, SettingKind};
use feedtta::session::{SESSION_SETTINGS, SessionError, SessionSettings};
use feedtta::world::spec::PATH_FIELDS;
use feedtta::world::{Split, World};

/// The world a command works on, declared once for every command that reads one: `--world`
/// and the real-scan folders ([`DataArgs`]). A command with another default changes it with
/// `#[command(mut_arg("world", ..))]`.
#[derive(Debug, Clone, Args)]
pub struct WorldArgs {
    /// `synth[:SEED[:SHIFTS]]`, `r2r:DIR` or `reverie:DIR` (see `feedtta world --help`).
    #[arg(
        id = "world",
        long = "world",
        value_name = "SPEC",
        default_value = "synth"
    )]
    pub spec: String,
    #[command(flatten)]
    pub data: DataArgs,
}

impl WorldArgs {
    /// Folds `--connectivity`/`--bbox`/`--wordnet`/`--images` into the spec (see [`DataArgs::fold`]).
    pub fn fold(&mut self) -> Result<(), UsageError> {
        self.data.fold(&mut self.spec)
    }
}

/// The split a command works on, declared once: one spelling of the default, and R2R's
/// file spellings (`val_unseen`) read as ours (`val-unseen`).
#[derive(Debug, Clone, Copy, Args)]
pub struct SplitArgs {
    /// train, val-seen or val-unseen (`val_seen`, `val_unseen` are read too).
    #[arg(long, default_value_t = Split::DEFAULT, value_parser = split_value)]
    pub split: Split,
}

fn split_value(s: &str) -> Result<Split, String> {
    s.parse::<Split>().map_err(|e| e.to_string())
}

/// Where the episodes and the initial policy come from, shared by `adapt` and the session
/// commands.
#[derive(Debug, Clone, Args)]
pub struct SourceArgs {
    #[command(flatten)]
    pub world: WorldArgs,
    #[command(flatten)]
    pub split: SplitArgs,
    /// Policy checkpoint (default: the world's cached base policy, trained once if missing).
    #[arg(long)]
    pub policy: Option<PathBuf>,
}

/// One flag per row of a settings table, with its help and default from the row (so a
/// setting added to a table is a flag here, a field of the JSON API and, if it is on the
/// form, a form field). `check` is the table's own reading of a value.
fn table_flags(
    mut cmd: clap::Command,
    table: &'static [Setting],
    check: fn(&str, &str) -> Result<(), LearnError>,
) -> clap::Command {
    for s in table {
        let name = s.name;
        let mut arg = clap::Arg::new(name)
            .long(s.flag)
            .value_name(s.value_name)
            .action(clap::ArgAction::Set)
            .help(s.describe());
        arg = match s.kind {
            // An on/off setting alone means on (`--freeze-on-alarm`).
            SettingKind::Choice(list) if list == ON_OFF => arg
                .value_parser(PossibleValuesParser::new(list.iter().copied()))
                .num_args(0..=1)
                .default_missing_value("on"),
            // `--help` lists the choices; `val_unseen` reads as `val-unseen` (the table's
            // own reading decides).
            SettingKind::Choice(list) => arg.value_parser(
                PossibleValuesParser::new(list.iter().map(|&c| {
                    let alias = c.replace('-', "_");
                    let value = clap::builder::PossibleValue::new(c);
                    if alias != c {
                        value.alias(alias)
                    } else {
                        value
                    }
                }))
                .try_map(move |v: String| match check(name, &v) {
                    Ok(()) => Ok(v),
                    Err(e) => Err(e.to_string()),
                }),
            ),
            // Checked as the table reads it, so a bad value is a usage error (exit 2).
            _ => arg
                .allow_negative_numbers(true)
                .value_parser(move |v: &str| {
                    check(name, v)
                        .map(|()| v.to_string())
                        .map_err(|e| e.to_string())
                }),
        };
        cmd = cmd.arg(arg);
    }
    cmd
}

/// The values given for `table`'s flags, each handed to `set`.
fn table_values(
    m: &clap::ArgMatches,
    table: &'static [Setting],
    mut set: impl FnMut(&str, &str) -> Result<(), LearnError>,
) -> Result<(), clap::Error> {
    for s in table {
        if let Some(v) = m.get_one::<String>(s.name) {
            set(s.name, v).map_err(|e| {
                clap::Error::raw(clap::error::ErrorKind::ValueValidation, format!("{e}\n"))
            })?;
        }
    }
    Ok(())
}

/// Flags made from a settings table, as one `#[command(flatten)]` field.
macro_rules! table_args {
    ($(#[$meta:meta])* $Args:ident($Settings:ty) from $TABLE:expr) => {
        $(#[$meta])*
        #[derive(Debug, Clone, Default)]
        pub struct $Args {
            pub settings: $Settings,
        }

        impl clap::Args for $Args {
            fn augment_args(cmd: clap::Command) -> clap::Command {
                table_flags(cmd, $TABLE, |name, v| {
                    <$Settings>::default().set(name, v)
                })
            }

            fn augment_args_for_update(cmd: clap::Command) -> clap::Command {
                Self::augment_args(cmd)
            }
        }

        impl clap::FromArgMatches for $Args {
            fn from_arg_matches(m: &clap::ArgMatches) -> Result<Self, clap::Error> {
                let mut settings = <$Settings>::default();
                table_values(m, $TABLE, |name, v| settings.set(name, v))?;
                Ok($Args { settings })
            }

            fn update_from_arg_matches(&mut self, m: &clap::ArgMatches) -> Result<(), clap::Error> {
                *self = Self::from_arg_matches(m)?;
                Ok(())
            }
        }
    };
}

table_args! {
    /// The learner's settings, shared by `adapt` and the session commands: one flag per row
    /// of [`LEARNER_SETTINGS`].
    LearnerArgs(LearnerSettings) from LEARNER_SETTINGS
}

table_args! {
    /// A new session's own settings: one flag per row of [`SESSION_SETTINGS`].
    SessionArgs(SessionSettings) from SESSION_SETTINGS
}

impl LearnerArgs {
    pub fn settings(&self) -> LearnerSettings {
        self.settings.clone()
    }

    /// The checked learner config these flags describe (defaults: [`LearnerConfig::default`]).
    pub fn config(&self) -> anyhow::Result<feedtta::learn::LearnerConfig> {
        self.settings()
            .config()
            .map_err(|e| UsageError(e.to_string()).into())
    }
}

/// The settings a new session is created with: `annotate` (when its session does not exist
/// yet) and `session new` take the same flags, and the browser's form the same fields.
#[derive(Debug, Clone, Args)]
pub struct NewSessionArgs {
    #[command(flatten)]
    pub world: WorldArgs,
    /// Policy checkpoint, copied into the session (default: the world's cached base policy,
    /// trained once if missing).
    #[arg(long)]
    pub policy: Option<PathBuf>,
    #[command(flatten)]
    pub session: SessionArgs,
    #[command(flatten)]
    pub learner: LearnerArgs,
    /// Show ground truth while labelling: SR by ground truth, the truth and base curves and
    /// your own accuracy. By default they show once every episode is answered, so a chart
    /// never tells you an answer was wrong. Recorded in the session.
    #[arg(long)]
    pub show_truth: bool,
}

impl NewSessionArgs {
    pub fn settings(&self) -> feedtta::session::NewSessionSettings {
        feedtta::session::NewSessionSettings {
            world: self.world.spec.clone(),
            learner: self.learner.settings(),
            session: self.session.settings.clone(),
            trajectories: None,
            show_truth: self.show_truth,
        }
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

/// Separate locations of the Matterport and REVERIE folders for `--world r2r:DIR` /
/// `reverie:DIR`, when they are not in DIR or beside it: the spec's path fields
/// ([`PATH_FIELDS`]), whose help they show.
#[derive(Debug, Clone, Default, Args)]
pub struct DataArgs {
    #[arg(long, value_name = "DIR", help = PATH_FIELDS[0].help)]
    pub connectivity: Option<PathBuf>,
    #[arg(long, value_name = "DIR", help = PATH_FIELDS[1].help)]
    pub bbox: Option<PathBuf>,
    #[arg(long, value_name = "DIR", help = PATH_FIELDS[2].help)]
    pub wordnet: Option<PathBuf>,
    #[arg(long, value_name = "DIR", help = PATH_FIELDS[3].help)]
    pub images: Option<PathBuf>,
}

impl DataArgs {
    /// Folds the flags into the world spec (`r2r:DIR|connectivity=..|bbox=..`), with every
    /// path made absolute, so a session file or a cache key names the same files from any
    /// working directory.
    pub fn fold(&self, world: &mut String) -> Result<(), UsageError> {
        use feedtta::world::spec::WorldSpec;
        let given = [&self.connectivity, &self.bbox, &self.wordnet, &self.images];
        let parsed = WorldSpec::parse(world).map_err(|e| UsageError(e.to_string()))?;
        let WorldSpec::Scans {
            dataset,
            dir,
            mut paths,
        } = parsed
        else {
            if given.iter().any(|p| p.is_some()) {
                return Err(UsageError(format!(
                    "--connectivity, --bbox, --wordnet and --images apply to `r2r:DIR` and `reverie:DIR` worlds, not `{world}`"
                )));
            }
            return Ok(());
        };
        if let Some(images) = self.images.as_ref().filter(|p| !p.is_dir()) {
            return Err(UsageError(format!(
                "--images {}: not a directory (Matterport3D's v1/scans folder)",
                images.display()
            )));
        }
        // A flag overrides the spec's part; every path is made absolute.
        let abs = |p: &Path| std::fs::canonicalize(p).unwrap_or_else(|_| p.to_path_buf());
        for (part, flag) in [
            (&mut paths.connectivity, &self.connectivity),
            (&mut paths.bbox, &self.bbox),
            (&mut paths.wordnet, &self.wordnet),
            (&mut paths.images, &self.images),
        ] {
            *part = flag.clone().or(part.take()).as_deref().map(abs);
        }
        *world = WorldSpec::Scans {
            dataset,
            dir: abs(&dir),
            paths,
        }
        .canonical();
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

/// Loads `--policy`, or the world's cached base policy, training and caching it first (with
/// a progress bar) if it is not there yet.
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
    if path.is_none() {
        let p = base::base_policy_path(spec);
        if !p.exists() {
            println!(
                "no cached base policy for {spec} at {}: training it once",
                p.display()
            );
        }
    }
    let mut printer = TrainingPrinter::new(spec);
    Ok(base::load_or_train(world, spec, path, &mut |t| {
        printer.show(t)
    })?)
}

/// Shows a base policy's training: a header, a progress bar, the epochs, the scores.
pub(crate) struct TrainingPrinter {
    spec: String,
    bar: Option<indicatif::ProgressBar>,
}

impl TrainingPrinter {
    pub(crate) fn new(spec: &str) -> TrainingPrinter {
        TrainingPrinter {
            spec: spec.to_string(),
            bar: None,
        }
    }

    pub(crate) fn show(&mut self, t: Training<'_>) {
        match t {
            Training::Start {
                instructions,
                epochs,
                params,
                adaptable,
            } => {
                println!(
                    "pretraining on {} train: {instructions} instructions, {epochs} epochs, {params} parameters ({adaptable} adaptable)",
                    self.spec
                );
                let bar = indicatif::ProgressBar::new((instructions * epochs) as u64);
                bar.set_style(
                    indicatif::ProgressStyle::with_template(
                        "  {bar:40} {pos}/{len} episodes  {msg}  eta {eta}",
                    )
                    .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
                );
                self.bar = Some(bar);
            }
            Training::Episodes { done, loss, .. } => {
                if let Some(bar) = &self.bar {
                    bar.set_position(done as u64);
                    bar.set_message(format!("loss {loss:.3}"));
                }
            }
            Training::Done(report) => {
                if let Some(bar) = self.bar.take() {
                    bar.finish_and_clear();
                }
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
            }
            Training::Saved(path) => println!("saved {}", path.display()),
        }
    }
}

#[derive(Debug, Clone, Args)]
pub struct SessionsDir {
    /// Directory holding the sessions [default: $FEEDTTA_SESSIONS, else ./sessions].
    #[arg(long)]
    pub sessions: Option<PathBuf>,
}

impl SessionsDir {
    pub fn root(&self) -> PathBuf {
        self.sessions
            .clone()
            .or_else(|| std::env::var_os("FEEDTTA_SESSIONS").map(PathBuf::from))
            .unwrap_or_else(|| PathBuf::from("sessions"))
    }

    /// A session named by its name (under the root) or by a path (anything with a `/`).
    pub fn resolve(&self, name: &str) -> PathBuf {
        if name.contains(std::path::MAIN_SEPARATOR) || name.contains('/') {
            PathBuf::from(name)
        } else {
            self.root().join(name)
        }
    }
}

/// Session errors the user caused by naming or giving something wrong exit with 2.
pub(crate) fn classify(e: SessionError) -> anyhow::Error {
    match e {
        SessionError::NotFound(_)
        | SessionError::Exists(_)
        | SessionError::BadName(_)
        | SessionError::Script { .. }
        | SessionError::Locked { .. } => UsageError(e.to_string()).into(),
        e => e.into(),
    }
}

pub(crate) fn write_json(path: &Path, value: &impl serde::Serialize) -> anyhow::Result<()> {
    let text = serde_json::to_string_pretty(value)?;
    std::fs::write(path, text + "\n").with_context(|| format!("writing {}", path.display()))
}
