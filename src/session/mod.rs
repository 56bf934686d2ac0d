//! Annotation sessions: a person (or a script) answers episodes one at a time with success,
//! fail or skip, may undo, and the policy learns from each answer as it is given.
//!
//! A [`Session`] owns a world split, a policy with its learner ([`Online`], the same core
//! the headless `adapt` runs on), an episode stream and its generators. It changes only
//! through [`Command`]s, each answered with the [`Event`] it logged or a typed
//! [`SessionError`]; reading (the pending episode, progress, metrics) goes through `&self`
//! methods, so a query cannot change anything.
//!
//! The pending episode is rolled out before it is shown, and every command names the state
//! it was issued against: an answer names the episode (instruction id and the sequence
//! number the answering event will get), an undo the sequence number it expects next. So a
//! late or repeated command (a second tab, a retried request) is refused with
//! [`SessionError::StaleEpisode`] rather than applied twice.
//!
//! The state after a sequence of events is a pure function of the answers in effect
//! (answers not undone), in order: episode `i` of the stream is always rolled out with the
//! same generator, and the learner's state after answer `i` depends only on the answers
//! before it. Undo therefore restores the state before the undone answer exactly (from a
//! recent in-memory snapshot, else the newest valid checkpoint plus re-execution), and so do
//! resuming after a crash and [`replay`]. Every answer records the digest of its trajectory
//! and of the parameters after its update; every re-execution checks both.
//!
//! A session made from another agent's results file ([`NewSession::trajectories`]) shows
//! that agent's episodes, in file order, for labelling only: the file is copied into the
//! session (`trajectories.json`, its digest in session.json), the learner is off (method
//! `none`, nothing is rolled out and the parameters never change), and the labels export as
//! any session's do.

mod report;
mod script;
mod store;

use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use serde::{Deserialize, Serialize};

pub use report::{Agreement, AnnotatorStats, ExportFormat, SessionCurves, Summary, export};
pub use script::{Decision, ScriptLine, parse_script, read_script};
pub use store::{CONFIG_FILE, CheckpointKey, EVENTS_FILE, TORN_FILE};

use crate::eval::{EvalError, ResultEntry, parse_results};
use crate::learn::adapt::{Order, plan_stream};
use crate::learn::online::{Online, OnlineState, Played};
use crate::learn::tta::{LearnError, LearnerConfig, Method};
use crate::metrics::{EpisodeScore, score_episode};
use crate::oracle::{Feedback, Verdict};
use crate::policy::agent::{Agent, Rollout, RolloutMode};
use crate::policy::checkpoint::{self, CheckpointError, digest, digest_bytes};
use crate::policy::{Model, Tape};
use crate::sim::{DEFAULT_STEP_CAP, Trajectory};
use crate::world::{Split, TaskRef, World, WorldError};

/// Version of session.json, events.jsonl and checkpoint files this build reads and writes.
pub const SCHEMA_VERSION: u32 = 1;

/// Checkpoint the learner's state every this many events by default.
pub const DEFAULT_CHECKPOINT_EVERY: usize = 25;

/// In-memory snapshots kept for instant undo; deeper undos rebuild from a checkpoint.
const RECENT_SNAPSHOTS: usize = 64;

#[derive(Debug, thiserror::Error)]
pub enum SessionError {
    #[error("{got} is not the pending episode ({})", pending.as_ref().map_or("none: the session is finished".to_string(), |p| p.to_string()))]
    StaleEpisode {
        pending: Option<EpisodeRef>,
        got: EpisodeRef,
    },
    #[error("undo issued at event {got}, but the session is at event {next}: refresh and retry")]
    StaleUndo { next: u64, got: u64 },
    #[error("nothing to undo")]
    NothingToUndo,
    #[error("the session is finished: all {total} episodes are answered")]
    SessionFinished { total: usize },
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{}:{line}: {reason}", path.display())]
    Corrupt {
        path: PathBuf,
        line: usize,
        reason: String,
    },
    #[error("{}: {reason}", path.display())]
    BadFile { path: PathBuf, reason: String },
    #[error("{}: schema_version {found} is not supported (this build reads {SCHEMA_VERSION})", path.display())]
    Schema { path: PathBuf, found: u64 },
    #[error("{}: the session is open in another process ({holder}); close it there first", path.display())]
    Locked { path: PathBuf, holder: String },
    #[error("{}: a session already exists there", .0.display())]
    Exists(PathBuf),
    #[error("{}: no session there (no session.json)", .0.display())]
    NotFound(PathBuf),
    #[error(
        "invalid session name `{0}`: use 1-64 letters, digits, `-`, `_` or `.`, not starting with `.`"
    )]
    BadName(String),
    #[error("{}:{line}: event {seq} does not replay: {what}", path.display())]
    Divergence {
        path: PathBuf,
        line: usize,
        seq: u64,
        what: String,
    },
    #[error("{}:{line}: {reason}", path.display())]
    Script {
        path: PathBuf,
        line: usize,
        reason: String,
    },
    #[error(transparent)]
    Checkpoint(#[from] CheckpointError),
    #[error(transparent)]
    World(#[from] WorldError),
    #[error(transparent)]
    Learn(#[from] LearnError),
    #[error(transparent)]
    Trajectories(#[from] EvalError),
}

/// What session.json records: everything needed to rebuild the session from its log.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SessionConfig {
    pub schema_version: u32,
    pub name: String,
    /// World spec (`synth:7`).
    pub world: String,
    pub split: Split,
    pub policy: PolicyRecord,
    pub learner: LearnerConfig,
    pub rollout: RolloutMode,
    /// The one seed every generator derives from: the stream order (as `adapt --order
    /// general` with nothing held out), each episode's rollout, and the learner.
    pub seed: u64,
    /// Stream length.
    pub episodes: usize,
    pub checkpoint_every: usize,
    pub created_ms: u64,
    pub created: String,
    /// Another agent's trajectories, labelled instead of the policy's own rollouts.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub external: Option<ExternalRecord>,
}

/// The results file an external session shows: where it came from, the copy in the session
/// directory, its digest and how many entries it has.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ExternalRecord {
    pub source: String,
    pub file: String,
    pub digest: String,
    pub entries: usize,
}

/// The session's copy of an external results file.
pub const TRAJECTORIES_FILE: &str = "trajectories.json";

/// The initial policy: where it came from, the copy in the session directory, its digest.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PolicyRecord {
    pub source: String,
    pub file: String,
    pub digest: String,
}

/// Settings of a new session.
#[derive(Debug, Clone)]
pub struct NewSession {
    pub world: String,
    pub split: Split,
    pub policy: PathBuf,
    pub learner: LearnerConfig,
    pub rollout: RolloutMode,
    pub seed: u64,
    /// Stream length cap (default: every episode of the split once).
    pub episodes: Option<usize>,
    pub checkpoint_every: usize,
    /// Label another agent's episodes from this results file (R2R submission format) instead
    /// of the policy's own; the learner is then off.
    pub trajectories: Option<PathBuf>,
}

/// Names an episode as shown: its instruction id and the sequence number the event
/// answering it will get (so each showing, even of the same episode after an undo, differs).
#[derive(Debug, Clone, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct EpisodeRef {
    pub id: String,
    pub seq: u64,
}

impl std::fmt::Display for EpisodeRef {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "episode {} at event {}", self.id, self.seq)
    }
}

/// The only way a session changes.
#[derive(Debug, Clone, PartialEq)]
pub enum Command {
    /// The annotator's verdict on the pending episode; the learner updates from it.
    Feedback {
        episode: EpisodeRef,
        feedback: Feedback,
        annotator: Option<String>,
        /// Whether the annotator had the expert path and goal revealed when answering.
        revealed_goal: bool,
    },
    /// Pass the pending episode without a label (learners that need none still update).
    Skip {
        episode: EpisodeRef,
        annotator: Option<String>,
    },
    /// Revert the last answer and its update; its episode is pending again. `seq` is the
    /// sequence number the issuer saw as next ([`Session::next_seq`]).
    Undo { seq: u64, annotator: Option<String> },
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Action {
    Success,
    Fail,
    Skip,
    Undo,
}

impl Action {
    pub fn feedback(self) -> Option<Feedback> {
        match self {
            Action::Success => Some(Feedback::Success),
            Action::Fail => Some(Feedback::Fail),
            Action::Skip | Action::Undo => None,
        }
    }
}

/// One line of events.jsonl.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Event {
    /// 1, 2, 3, ...: the line number.
    pub seq: u64,
    /// Unix time in milliseconds when the event was applied.
    pub time_ms: u64,
    pub action: Action,
    pub annotator: Option<String>,
    /// Stream position and instruction id of the episode answered (for an undo: the episode
    /// whose answer it reverts, now pending again).
    pub index: usize,
    pub episode_id: String,
    /// Digest of the parameters after the event.
    pub params_digest: String,
    /// For an undo: the event it reverted.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub undone: Option<u64>,
    /// For an answer: the episode as it was shown and answered.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub record: Option<Box<EpisodeRecord>>,
}

/// One step of a rollout as the policy saw it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StepRecord {
    /// Option taken (the last option is STOP).
    pub action: usize,
    /// The policy's distribution over the options, at temperature 1.
    pub probs: Vec<f32>,
    /// Its entropy in nats.
    pub entropy: f32,
}

/// Ground truth of an episode, when the world knows it: for metrics and the annotator's
/// agreement, never for the learner.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TruthRecord {
    /// The adapted policy's episode, as shown.
    pub score: EpisodeScore,
    /// The base policy on the same episode with the same generator.
    pub base: EpisodeScore,
    /// What a perfect annotator would have said.
    pub success: bool,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct UpdateRecord {
    pub updated: bool,
    pub grad_norm: f32,
    pub reversed_fraction: f32,
    /// Wall-clock time of the update in microseconds (not part of any digest).
    pub micros: f64,
}

/// An answered episode.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeRecord {
    pub index: usize,
    pub episode_id: String,
    pub scan: String,
    pub instruction: String,
    /// `None` for a skip.
    pub feedback: Option<Feedback>,
    pub revealed_goal: bool,
    /// Unix time in milliseconds when the episode became pending.
    pub shown_ms: u64,
    /// The trajectory in the R2R results format.
    pub trajectory: Trajectory,
    /// Object id grounded at the end (object-seeking instructions).
    pub predicted_object: Option<String>,
    pub steps: Vec<StepRecord>,
    /// The policy's own estimate of success: `None`, the policy has no success head (the
    /// paper's target policies have none either; F comes from outside).
    pub success_estimate: Option<f32>,
    pub truth: Option<TruthRecord>,
    pub update: UpdateRecord,
    /// L1 magnitude of the adaptable parameters after the update.
    pub weight_l1: f64,
    pub trajectory_digest: String,
}

/// The episode waiting for an answer, rolled out before it is shown.
#[derive(Debug, Clone)]
pub struct Pending {
    pub episode: EpisodeRef,
    pub index: usize,
    pub task: TaskRef,
    pub rollout: Rollout,
    pub steps: Vec<StepRecord>,
    pub score: EpisodeScore,
    pub base: EpisodeScore,
    pub trajectory_digest: String,
    pub shown_ms: u64,
}

/// How a session was brought back when it was opened.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ResumeInfo {
    pub events: usize,
    /// The checkpoint the state was restored from (event seq), if any.
    pub checkpoint: Option<u64>,
    /// Answers re-executed on top of it.
    pub reexecuted: usize,
    pub millis: f64,
    /// Torn final lines set aside, and similar things the opener should be told.
    pub warnings: Vec<String>,
}

/// Checks a session name: it becomes a directory name and a URL segment.
pub fn validate_name(name: &str) -> Result<(), SessionError> {
    let ok = !name.is_empty()
        && name.len() <= 64
        && !name.starts_with('.')
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'));
    if ok {
        Ok(())
    } else {
        Err(SessionError::BadName(name.to_string()))
    }
}

pub fn now_ms() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_millis() as u64)
}

/// `2026-12-12T09:52:08.123Z` for a Unix time in milliseconds.
pub fn iso8601(ms: u64) -> String {
    let secs = ms / 1000;
    let (days, rem) = (secs / 86_400, secs % 86_400);
    // Civil date from days since 1970-01-01 (H. Hinnant's algorithm).
    let z = days as i64 + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!(
        "{y:04}-{m:02}-{d:02}T{:02}:{:02}:{:02}.{:03}Z",
        rem / 3600,
        rem / 60 % 60,
        rem % 60,
        ms % 1000
    )
}

/// The stream of a session: the split's instructions in the seeded order `adapt` uses
/// (general order, nothing held out), cut to `episodes`.
pub fn stream_of(world: &World, split: Split, seed: u64, episodes: Option<usize>) -> Vec<TaskRef> {
    let plan = plan_stream(world, split, Order::General, seed, 0.0, episodes);
    plan.segments.into_iter().next().map_or(Vec::new(), |s| s.0)
}

/// Digest of what a rollout did and how the policy saw it: the trajectory, the options taken
/// with their full distributions, the grounded object.
fn trajectory_digest(rollout: &Rollout, steps: &[StepRecord]) -> String {
    let mut bytes = Vec::new();
    for p in &rollout.trajectory.trajectory {
        bytes.extend_from_slice(p.0.as_bytes());
        bytes.extend_from_slice(&p.1.to_le_bytes());
        bytes.extend_from_slice(&p.2.to_le_bytes());
    }
    for s in steps {
        bytes.extend_from_slice(&(s.action as u64).to_le_bytes());
        for p in &s.probs {
            bytes.extend_from_slice(&p.to_le_bytes());
        }
    }
    let object = rollout.predicted_object.map_or(u64::MAX, |o| o as u64);
    bytes.extend_from_slice(&object.to_le_bytes());
    digest_bytes(bytes)
}

fn step_records(rollout: &Rollout, tape: &Tape<f32>) -> Vec<StepRecord> {
    rollout
        .actions
        .iter()
        .enumerate()
        .map(|(t, &action)| StepRecord {
            action,
            probs: tape.step_probs(t).to_vec(),
            entropy: rollout.entropies[t],
        })
        .collect()
}

/// The events in effect: indices (into `events`) of the answers not undone, in order. Checks
/// the log's structure: each answer is for the next stream position, each undo reverts the
/// last answer in effect.
pub fn effective(events: &[Event], path: &Path) -> Result<Vec<usize>, SessionError> {
    let mut stack: Vec<usize> = Vec::new();
    for (i, e) in events.iter().enumerate() {
        let corrupt = |reason: String| SessionError::Corrupt {
            path: path.to_path_buf(),
            line: i + 1,
            reason,
        };
        match e.action {
            Action::Undo => {
                let top = stack
                    .last()
                    .map(|&j| events[j].seq)
                    .ok_or_else(|| corrupt("undo with no answer in effect".into()))?;
                if e.undone != Some(top) {
                    return Err(corrupt(format!(
                        "undo reverts event {:?}, but the last answer in effect is event {top}",
                        e.undone
                    )));
                }
                stack.pop();
            }
            action => {
                let Some(r) = &e.record else {
                    return Err(corrupt("answer without its episode record".into()));
                };
                if r.index != stack.len() || e.index != r.index {
                    return Err(corrupt(format!(
                        "answer for stream position {}, but position {} was pending",
                        r.index,
                        stack.len()
                    )));
                }
                if r.feedback != action.feedback() {
                    return Err(corrupt("action and recorded feedback disagree".into()));
                }
                stack.push(i);
            }
        }
    }
    Ok(stack)
}

type Parts = (Arc<World>, Model, Vec<f32>, Option<Vec<ResultEntry>>);

/// Loads the world, the session's copy of the policy and, for an external session, its copy
/// of the results file, checking both copies' digests.
fn load_parts(dir: &Path, config: &SessionConfig) -> Result<Parts, SessionError> {
    let world = World::shared(&config.world)?;
    let external = match &config.external {
        None => None,
        Some(x) => {
            let path = dir.join(&x.file);
            let bytes = std::fs::read(&path).map_err(store::io(&path))?;
            let d = digest_bytes(bytes.iter().copied());
            if d != x.digest {
                return Err(SessionError::BadFile {
                    path,
                    reason: format!(
                        "digest {d} does not match {} recorded in session.json",
                        x.digest
                    ),
                });
            }
            let text = String::from_utf8_lossy(&bytes);
            Some(parse_results(&text, &path, &world, config.split, false)?.entries)
        }
    };
    let path = dir.join(&config.policy.file);
    let (model, params, meta) = checkpoint::load(&path)?;
    if meta.param_digest != config.policy.digest {
        return Err(SessionError::BadFile {
            path,
            reason: format!(
                "policy digest {} does not match {} recorded in session.json",
                meta.param_digest, config.policy.digest
            ),
        });
    }
    Ok((world, model, params, external))
}

pub struct Session {
    config: SessionConfig,
    /// None for a session rebuilt in memory (replay).
    store: Option<store::Store>,
    dir: PathBuf,
    world: Arc<World>,
    stream: Vec<TaskRef>,
    online: Online,
    initial: OnlineState,
    events: Vec<Event>,
    /// Indices into `events` of the answers in effect.
    stack: Vec<usize>,
    pending: Option<Pending>,
    /// (depth, top, state): the state with `depth` answers in effect, the last being event
    /// `top`, taken just before the next answer was applied.
    recent: VecDeque<(usize, Option<u64>, OnlineState)>,
    /// Whether undo and opening may start from the checkpoints on disk (not in replay,
    /// which starts from the initial policy only).
    use_checkpoints: bool,
    resume: ResumeInfo,
    /// Problems that lost nothing (a checkpoint that could not be written) for the front
    /// end to show.
    warnings: Vec<String>,
    /// The results file's entries, for an external session.
    external: Option<Arc<Vec<ResultEntry>>>,
}

impl std::fmt::Debug for Session {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Session")
            .field("name", &self.config.name)
            .field("dir", &self.dir)
            .field("events", &self.events.len())
            .field("depth", &self.stack.len())
            .finish()
    }
}

impl Session {
    /// Creates `dir` as a new session (copying the policy into it) and opens it.
    pub fn create(dir: &Path, new: &NewSession) -> Result<Session, SessionError> {
        let name = dir
            .file_name()
            .and_then(|n| n.to_str())
            .unwrap_or_default()
            .to_string();
        validate_name(&name)?;
        if dir.join(CONFIG_FILE).exists() {
            return Err(SessionError::Exists(dir.to_path_buf()));
        }
        let world = World::shared(&new.world)?;
        let (learner, external) = match &new.trajectories {
            None => (new.learner.clone().check()?, None),
            Some(path) => {
                let bytes = std::fs::read(path).map_err(store::io(path))?;
                let text = String::from_utf8_lossy(&bytes);
                let entries = parse_results(&text, path, &world, new.split, false)?.entries;
                let learner = LearnerConfig {
                    method: Method::None,
                    ..new.learner.clone()
                };
                (learner.check()?, Some((bytes, entries)))
            }
        };
        let (model, params, meta) = checkpoint::load(&new.policy)?;
        let available = match &external {
            Some((_, entries)) => entries.len(),
            None => world.tasks(new.split).len(),
        };
        let episodes = new.episodes.unwrap_or(available).min(available);
        std::fs::create_dir_all(dir).map_err(store::io(dir))?;
        let lock = store::lock(dir)?;
        let copy = dir.join(store::POLICY_FILE);
        checkpoint::save(&copy, &model, &params, &meta)?;
        let external_record = match &external {
            Some((bytes, entries)) => {
                let file = dir.join(TRAJECTORIES_FILE);
                checkpoint::write_atomic(&file, bytes)?;
                Some(ExternalRecord {
                    source: new
                        .trajectories
                        .as_deref()
                        .map(|p| p.display().to_string())
                        .unwrap_or_default(),
                    file: TRAJECTORIES_FILE.to_string(),
                    digest: digest_bytes(bytes.iter().copied()),
                    entries: entries.len(),
                })
            }
            None => None,
        };
        let created_ms = now_ms();
        let config = SessionConfig {
            schema_version: SCHEMA_VERSION,
            name,
            world: new.world.clone(),
            split: new.split,
            policy: PolicyRecord {
                source: new.policy.display().to_string(),
                file: store::POLICY_FILE.to_string(),
                digest: meta.param_digest.clone(),
            },
            learner,
            rollout: new.rollout,
            seed: new.seed,
            episodes,
            checkpoint_every: new.checkpoint_every.max(1),
            created_ms,
            created: iso8601(created_ms),
            external: external_record,
        };
        // The log exists before session.json names the directory a session.
        let log = store::Log {
            events: Vec::new(),
            good_len: 0,
            torn: None,
        };
        let store = store::Store::open(dir, lock, &log)?;
        store::write_config(dir, &config)?;
        let entries = external.map(|(_, e)| e);
        let mut session =
            Session::assemble(dir, config, world, model, params, entries, Some(store));
        session.advance();
        Ok(session)
    }

    /// Opens an existing session for writing, restoring the state after its last event.
    /// Every file is checked before any is touched; a torn final line of the log is then
    /// set aside (see [`store`]) and reported in [`Session::resume_info`].
    pub fn open(dir: &Path) -> Result<Session, SessionError> {
        let t0 = Instant::now();
        let config = store::read_config(dir)?;
        let lock = store::lock(dir)?;
        let log = store::read_log(dir)?;
        let (world, model, params, external) = load_parts(dir, &config)?;
        let mut session = Session::assemble(dir, config, world, model, params, external, None);
        let path = dir.join(EVENTS_FILE);
        session.stack = effective(&log.events, &path)?;
        session.check_episodes(&log.events)?;
        session.events = log.events.clone();
        let (checkpoint, reexecuted) = session.rebuild(session.stack.len())?;
        let mut warnings = Vec::new();
        if let Some(torn) = &log.torn {
            warnings.push(format!(
                "{}: line {} was torn ({} bytes without a newline: a crash while it was \
                 written, so it was never acknowledged); set aside in {}",
                path.display(),
                log.events.len() + 1,
                torn.len(),
                dir.join(TORN_FILE).display()
            ));
        }
        session.store = Some(store::Store::open(dir, lock, &log)?);
        session.advance();
        session.resume = ResumeInfo {
            events: session.events.len(),
            checkpoint,
            reexecuted,
            millis: t0.elapsed().as_secs_f64() * 1e3,
            warnings,
        };
        Ok(session)
    }

    fn assemble(
        dir: &Path,
        config: SessionConfig,
        world: Arc<World>,
        model: Model,
        params: Vec<f32>,
        external: Option<Vec<ResultEntry>>,
        store: Option<store::Store>,
    ) -> Session {
        let stream = match &external {
            Some(entries) => entries
                .iter()
                .take(config.episodes)
                .map(|e| e.task)
                .collect(),
            None => stream_of(&world, config.split, config.seed, Some(config.episodes)),
        };
        let agent = Agent::new(model, world.lexicon.clone(), DEFAULT_STEP_CAP);
        let online = Online::new(agent, params, &config.learner, config.rollout, config.seed);
        let initial = online.snapshot();
        Session {
            config,
            store,
            dir: dir.to_path_buf(),
            world,
            stream,
            online,
            initial,
            events: Vec::new(),
            stack: Vec::new(),
            pending: None,
            recent: VecDeque::new(),
            use_checkpoints: true,
            resume: ResumeInfo::default(),
            warnings: Vec::new(),
            external: external.map(Arc::new),
        }
    }

    /// Stream position `index` of an external session, played back: a rollout with no
    /// actions (so no step records), and its score.
    fn external_episode(&self, index: usize) -> Option<Played> {
        let entry = self.external.as_ref()?.get(index)?;
        let ep = &self.world.episodes(self.config.split)[entry.task.episode];
        let scene = &self.world.scenes[ep.scene];
        let predicted = entry.pred_object;
        let rollout = Rollout {
            trajectory: entry.trajectory.clone(),
            path: entry.path.clone(),
            actions: Vec::new(),
            entropies: Vec::new(),
            chosen_probs: Vec::new(),
            predicted_object: predicted,
            ground_action: None,
        };
        let score = score_episode(scene, ep, &rollout.path, predicted);
        Some(Played { rollout, score })
    }

    /// Whether the episodes come from another agent's results file.
    pub fn is_external(&self) -> bool {
        self.external.is_some()
    }

    /// Every logged episode must be the stream's episode at its position.
    fn check_episodes(&self, events: &[Event]) -> Result<(), SessionError> {
        let path = self.dir.join(EVENTS_FILE);
        for (i, e) in events.iter().enumerate() {
            let expected = self.stream.get(e.index).map(|t| self.instr_id(*t));
            if expected.as_deref() != Some(e.episode_id.as_str()) {
                let reason = match expected {
                    None => format!(
                        "event for stream position {}, but the stream has {} episodes",
                        e.index,
                        self.stream.len()
                    ),
                    Some(x) => match self.world.find_task(&e.episode_id) {
                        Err(_) => format!(
                            "event for episode {}, which does not exist in world {}",
                            e.episode_id, self.config.world
                        ),
                        Ok(_) => format!(
                            "event for episode {} at stream position {}, where the stream has {x}",
                            e.episode_id, e.index
                        ),
                    },
                };
                return Err(SessionError::Corrupt {
                    path,
                    line: i + 1,
                    reason,
                });
            }
        }
        Ok(())
    }

    fn instr_id(&self, task: TaskRef) -> String {
        self.world.episodes(self.config.split)[task.episode].instr_id(task.instruction)
    }

    fn top_at(&self, depth: usize) -> Option<u64> {
        depth.checked_sub(1).map(|d| self.events[self.stack[d]].seq)
    }

    /// Rolls out stream position `index` as the pending episode (none past the end).
    fn advance(&mut self) {
        let index = self.stack.len();
        let Some(&task) = self.stream.get(index) else {
            self.pending = None;
            return;
        };
        let (world, split) = (Arc::clone(&self.world), self.config.split);
        let (played, base) = match self.external_episode(index) {
            // The other agent's episode is both "base" and "adapted": nothing adapts.
            Some(played) => (played.clone(), played),
            None => {
                let base = self
                    .online
                    .play_base(&world, split, task, index, self.config.rollout);
                // Last, so the agent's tape holds the adapted episode for the update.
                (self.online.play(&world, split, task, index), base)
            }
        };
        let steps = step_records(&played.rollout, &self.online.agent.tape);
        self.pending = Some(Pending {
            episode: EpisodeRef {
                id: self.instr_id(task),
                seq: self.next_seq(),
            },
            index,
            task,
            trajectory_digest: trajectory_digest(&played.rollout, &steps),
            rollout: played.rollout,
            steps,
            score: played.score,
            base: base.score,
            shown_ms: now_ms(),
        });
    }

    /// Sets the learner's state to the one after the first `depth` answers in effect, from
    /// the best source: a recent snapshot, the newest valid checkpoint, or the initial state,
    /// re-executing (and checking) the answers after it. Returns the checkpoint used and the
    /// number re-executed.
    fn rebuild(&mut self, depth: usize) -> Result<(Option<u64>, usize), SessionError> {
        let top = self.top_at(depth);
        if let Some((_, _, state)) = self
            .recent
            .iter()
            .rev()
            .find(|(d, t, _)| *d == depth && *t == top)
        {
            let state = state.clone();
            self.online.restore(&state)?;
            return Ok((None, 0));
        }
        let mut from = 0;
        let mut used = None;
        let mut restored = false;
        let on_disk = if self.use_checkpoints {
            store::list_checkpoints(&self.dir)?
        } else {
            Vec::new()
        };
        for (seq, path) in on_disk.into_iter().rev() {
            if seq as usize > self.events.len() {
                return Err(SessionError::BadFile {
                    path,
                    reason: format!(
                        "checkpoint after event {seq}, but events.jsonl has only {} events",
                        self.events.len()
                    ),
                });
            }
            let expected = &self.events[seq as usize - 1].params_digest;
            let (key, state) = store::read_checkpoint(&path, expected)?;
            if key.seq != seq {
                return Err(SessionError::BadFile {
                    path,
                    reason: format!("records event {}, its name says {seq}", key.seq),
                });
            }
            if key.depth <= depth && key.top == self.top_at(key.depth) {
                self.online.restore(&state)?;
                from = key.depth;
                used = Some(seq);
                restored = true;
                break;
            }
        }
        if !restored {
            let initial = self.initial.clone();
            self.online.restore(&initial)?;
        }
        for d in from..depth {
            self.reexecute(self.stack[d])?;
        }
        Ok((used, depth - from))
    }

    /// Applies logged answer `events[i]` again, checking its trajectory and parameters.
    fn reexecute(&mut self, i: usize) -> Result<(), SessionError> {
        let e = &self.events[i];
        let divergence = |what: String| SessionError::Divergence {
            path: self.dir.join(EVENTS_FILE),
            line: i + 1,
            seq: e.seq,
            what,
        };
        let Some(r) = e.record.as_deref() else {
            return Err(divergence("not an answer".into()));
        };
        let task = self.stream[r.index];
        let (world, split) = (Arc::clone(&self.world), self.config.split);
        let played = match self.external_episode(r.index) {
            Some(played) => played,
            None => self.online.play(&world, split, task, r.index),
        };
        let steps = step_records(&played.rollout, &self.online.agent.tape);
        let traj = trajectory_digest(&played.rollout, &steps);
        if traj != r.trajectory_digest {
            return Err(divergence(format!(
                "trajectory digest {traj}, the log has {}",
                r.trajectory_digest
            )));
        }
        let ep = &world.episodes(split)[task.episode];
        let scene = &world.scenes[ep.scene];
        self.online.learn(
            scene,
            ep,
            &played.rollout,
            r.feedback,
            Verdict::of(&played.score),
        );
        let d = digest(self.online.params());
        if d != e.params_digest {
            return Err(divergence(format!(
                "parameter digest {d} after the update, the log has {}",
                e.params_digest
            )));
        }
        Ok(())
    }

    /// Applies a command: on success its event is in the log (fsync'd) and the next episode
    /// is pending; on error nothing has changed.
    pub fn apply(&mut self, command: Command) -> Result<&Event, SessionError> {
        match command {
            Command::Feedback {
                episode,
                feedback,
                annotator,
                revealed_goal,
            } => self.answer(episode, Some(feedback), annotator, revealed_goal),
            Command::Skip { episode, annotator } => self.answer(episode, None, annotator, false),
            Command::Undo { seq, annotator } => self.undo(seq, annotator),
        }
    }

    fn answer(
        &mut self,
        episode: EpisodeRef,
        feedback: Option<Feedback>,
        annotator: Option<String>,
        revealed_goal: bool,
    ) -> Result<&Event, SessionError> {
        let Some(p) = self.pending.take() else {
            return Err(if self.next_seq() == episode.seq {
                SessionError::SessionFinished {
                    total: self.stream.len(),
                }
            } else {
                SessionError::StaleEpisode {
                    pending: None,
                    got: episode,
                }
            });
        };
        if p.episode != episode {
            let pending = Some(p.episode.clone());
            self.pending = Some(p);
            return Err(SessionError::StaleEpisode {
                pending,
                got: episode,
            });
        }
        let before = self.online.snapshot();
        let world = Arc::clone(&self.world);
        let ep = &world.episodes(self.config.split)[p.task.episode];
        let scene = &world.scenes[ep.scene];
        let truth = Verdict::of(&p.score);
        let t0 = Instant::now();
        // An external session's learner is `none` (see `create`): it changes nothing.
        let stats = self.online.learn(scene, ep, &p.rollout, feedback, truth);
        let micros = t0.elapsed().as_secs_f64() * 1e6;
        let action = match feedback {
            Some(Feedback::Success) => Action::Success,
            Some(Feedback::Fail) => Action::Fail,
            None => Action::Skip,
        };
        let record = EpisodeRecord {
            index: p.index,
            episode_id: p.episode.id.clone(),
            scan: ep.scan.clone(),
            instruction: ep.instructions[p.task.instruction].clone(),
            feedback,
            revealed_goal,
            shown_ms: p.shown_ms,
            trajectory: p.rollout.trajectory.clone(),
            predicted_object: p
                .rollout
                .predicted_object
                .map(|o| scene.objects[o].id.clone()),
            steps: p.steps.clone(),
            success_estimate: None,
            truth: Some(TruthRecord {
                score: p.score.clone(),
                base: p.base.clone(),
                success: truth.success,
            }),
            update: UpdateRecord {
                updated: stats.updated,
                grad_norm: stats.grad_norm,
                reversed_fraction: stats.reversed_fraction,
                micros,
            },
            weight_l1: self.online.weight_l1(),
            trajectory_digest: p.trajectory_digest.clone(),
        };
        let event = Event {
            seq: self.next_seq(),
            time_ms: now_ms(),
            action,
            annotator,
            index: p.index,
            episode_id: p.episode.id.clone(),
            params_digest: digest(self.online.params()),
            undone: None,
            record: Some(Box::new(record)),
        };
        if let Some(store) = self.store.as_mut()
            && let Err(e) = store.append(&event)
        {
            // Not acknowledged: back to the state before, the same episode pending (rolled
            // out again so the tape holds its forward pass).
            self.online.restore(&before)?;
            self.advance();
            return Err(e);
        }
        let depth = self.stack.len();
        self.recent.push_back((depth, self.top_at(depth), before));
        if self.recent.len() > RECENT_SNAPSHOTS {
            self.recent.pop_front();
        }
        self.events.push(event);
        self.stack.push(self.events.len() - 1);
        self.after_event();
        self.advance();
        Ok(self.last_event())
    }

    fn undo(&mut self, seq: u64, annotator: Option<String>) -> Result<&Event, SessionError> {
        if seq != self.next_seq() {
            return Err(SessionError::StaleUndo {
                next: self.next_seq(),
                got: seq,
            });
        }
        let Some(&top) = self.stack.last() else {
            return Err(SessionError::NothingToUndo);
        };
        let current = self.online.snapshot();
        let depth = self.stack.len() - 1;
        // Rebuilding re-rolls episodes on the agent's tape: on any failure, put the state
        // back and roll the pending episode out again so the tape is its forward pass.
        if let Err(e) = self.rebuild(depth) {
            self.online.restore(&current)?;
            self.advance();
            return Err(e);
        }
        let undone = &self.events[top];
        let event = Event {
            seq,
            time_ms: now_ms(),
            action: Action::Undo,
            annotator,
            index: undone.index,
            episode_id: undone.episode_id.clone(),
            params_digest: digest(self.online.params()),
            undone: Some(undone.seq),
            record: None,
        };
        if let Some(store) = self.store.as_mut()
            && let Err(e) = store.append(&event)
        {
            self.online.restore(&current)?;
            self.advance();
            return Err(e);
        }
        self.stack.pop();
        self.recent.retain(|(d, _, _)| *d <= depth);
        self.events.push(event);
        self.after_event();
        self.advance();
        Ok(self.last_event())
    }

    fn last_event(&self) -> &Event {
        &self.events[self.events.len() - 1]
    }

    /// Writes a checkpoint when one is due. The event is already safe in the log, so a
    /// failure here loses nothing (resuming re-executes from an older state); it becomes a
    /// warning, not an error of the command.
    fn after_event(&mut self) {
        let seq = self.events.len() as u64;
        if self.store.is_none() || !seq.is_multiple_of(self.config.checkpoint_every as u64) {
            return;
        }
        let depth = self.stack.len();
        let key = CheckpointKey {
            seq,
            depth,
            top: self.top_at(depth),
        };
        if let Err(e) = store::write_checkpoint(&self.dir, key, &self.online.snapshot()) {
            self.warnings
                .push(format!("checkpoint after event {seq} not written: {e}"));
        }
    }

    /// Warnings since the last call (see [`Session::apply`]).
    pub fn take_warnings(&mut self) -> Vec<String> {
        std::mem::take(&mut self.warnings)
    }

    pub fn config(&self) -> &SessionConfig {
        &self.config
    }

    pub fn dir(&self) -> &Path {
        &self.dir
    }

    pub fn world(&self) -> &Arc<World> {
        &self.world
    }

    pub fn pending(&self) -> Option<&Pending> {
        self.pending.as_ref()
    }

    /// The sequence number the next event will get.
    pub fn next_seq(&self) -> u64 {
        self.events.len() as u64 + 1
    }

    pub fn events(&self) -> &[Event] {
        &self.events
    }

    /// The answers in effect, in stream order.
    pub fn answers(&self) -> impl Iterator<Item = &Event> + '_ {
        self.stack.iter().map(|&i| &self.events[i])
    }

    /// (answered, stream length).
    pub fn progress(&self) -> (usize, usize) {
        (self.stack.len(), self.stream.len())
    }

    pub fn params_digest(&self) -> String {
        digest(self.online.params())
    }

    pub fn weight_l1(&self) -> f64 {
        self.online.weight_l1()
    }

    pub fn resume_info(&self) -> &ResumeInfo {
        &self.resume
    }

    pub fn summary(&self) -> Summary {
        Summary::new(&self.config, &self.events, &self.stack)
    }

    /// The command a script decision stands for against the current state. `Truth` answers
    /// with the ground truth of the pending episode (a simulated perfect annotator).
    pub fn command_for(&self, decision: Decision, annotator: Option<String>) -> Option<Command> {
        let pending = self.pending.as_ref();
        let episode = || pending.map(|p| p.episode.clone());
        Some(match decision {
            Decision::Success | Decision::Fail | Decision::Truth => {
                let p = pending?;
                let feedback = match decision {
                    Decision::Success => Feedback::Success,
                    Decision::Fail => Feedback::Fail,
                    _ => Feedback::from_success(Verdict::of(&p.score).success),
                };
                Command::Feedback {
                    episode: episode()?,
                    feedback,
                    annotator,
                    revealed_goal: false,
                }
            }
            Decision::Skip => Command::Skip {
                episode: episode()?,
                annotator,
            },
            Decision::Undo => Command::Undo {
                seq: self.next_seq(),
                annotator,
            },
        })
    }
}

/// Called by [`replay`] with each logged event once it has re-executed (for a recording).
pub type EventObserver<'a> = &'a mut dyn FnMut(&World, &Event);

/// What [`replay`] checked.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ReplayReport {
    pub session: String,
    pub events: usize,
    pub answers: usize,
    pub undos: usize,
    pub final_params_digest: String,
    pub seconds: f64,
    pub warnings: Vec<String>,
}

/// Re-executes every event of the session in `dir` from its initial policy, in memory,
/// checking each recorded trajectory and parameter digest; the first disagreement is a
/// [`SessionError::Divergence`] naming the line. Reads only: a session open elsewhere can be
/// replayed, and a torn final line is reported, not moved.
pub fn replay(
    dir: &Path,
    progress: &mut dyn FnMut(usize, usize),
    mut on_event: Option<EventObserver<'_>>,
) -> Result<ReplayReport, SessionError> {
    let t0 = Instant::now();
    let config = store::read_config(dir)?;
    let log = store::read_log(dir)?;
    let path = dir.join(EVENTS_FILE);
    effective(&log.events, &path)?;
    let (world, model, params, external) = load_parts(dir, &config)?;
    let mut s = Session::assemble(dir, config, world, model, params, external, None);
    s.use_checkpoints = false;
    s.check_episodes(&log.events)?;
    s.advance();
    let total = log.events.len();
    let (mut answers, mut undos) = (0, 0);
    for (i, logged) in log.events.iter().enumerate() {
        let divergence = |what: String| SessionError::Divergence {
            path: path.clone(),
            line: i + 1,
            seq: logged.seq,
            what,
        };
        let command = match logged.action {
            Action::Undo => {
                undos += 1;
                Command::Undo {
                    seq: logged.seq,
                    annotator: logged.annotator.clone(),
                }
            }
            action => {
                answers += 1;
                let p = s
                    .pending
                    .as_ref()
                    .ok_or_else(|| divergence("an answer after the stream's end".into()))?;
                let r = logged
                    .record
                    .as_deref()
                    .ok_or_else(|| divergence("answer without its episode record".into()))?;
                if p.trajectory_digest != r.trajectory_digest {
                    return Err(divergence(format!(
                        "episode {} rolled out with trajectory digest {}, the log has {}",
                        p.episode.id, p.trajectory_digest, r.trajectory_digest
                    )));
                }
                let episode = p.episode.clone();
                match action.feedback() {
                    Some(feedback) => Command::Feedback {
                        episode,
                        feedback,
                        annotator: logged.annotator.clone(),
                        revealed_goal: r.revealed_goal,
                    },
                    None => Command::Skip {
                        episode,
                        annotator: logged.annotator.clone(),
                    },
                }
            }
        };
        let event = s.apply(command).map_err(|e| divergence(e.to_string()))?;
        if event.params_digest != logged.params_digest {
            return Err(divergence(format!(
                "parameter digest {} after the event, the log has {}",
                event.params_digest, logged.params_digest
            )));
        }
        if let Some(f) = on_event.as_mut() {
            // The logged event: it carries the original times and annotator.
            f(&s.world, logged);
        }
        progress(i + 1, total);
    }
    let mut warnings = Vec::new();
    if let Some(torn) = &log.torn {
        warnings.push(format!(
            "{}: final line {} is torn ({} bytes without a newline) and was not replayed",
            path.display(),
            total + 1,
            torn.len()
        ));
    }
    Ok(ReplayReport {
        session: s.config.name.clone(),
        events: total,
        answers,
        undos,
        final_params_digest: s.params_digest(),
        seconds: t0.elapsed().as_secs_f64(),
        warnings,
    })
}

/// A session's files read without opening it (no lock, no re-execution): for listing,
/// showing and exporting, also while it is open elsewhere.
#[derive(Debug, Clone)]
pub struct SessionFiles {
    pub dir: PathBuf,
    pub config: SessionConfig,
    pub events: Vec<Event>,
    pub stack: Vec<usize>,
    /// Bytes of a torn (or still being written) final line.
    pub torn: Option<usize>,
}

impl SessionFiles {
    pub fn read(dir: &Path) -> Result<SessionFiles, SessionError> {
        let config = store::read_config(dir)?;
        let log = store::read_log(dir)?;
        let stack = effective(&log.events, &dir.join(EVENTS_FILE))?;
        Ok(SessionFiles {
            dir: dir.to_path_buf(),
            config,
            events: log.events,
            stack,
            torn: log.torn.map(|t| t.len()),
        })
    }

    pub fn summary(&self) -> Summary {
        Summary::new(&self.config, &self.events, &self.stack)
    }

    pub fn answers(&self) -> impl Iterator<Item = &Event> + '_ {
        self.stack.iter().map(|&i| &self.events[i])
    }
}

/// The sessions under `root` (directories with a session.json), by name.
pub fn list(root: &Path) -> Result<Vec<Result<SessionFiles, SessionError>>, SessionError> {
    let rd = match std::fs::read_dir(root) {
        Ok(rd) => rd,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => return Err(store::io(root)(e)),
    };
    let mut dirs: Vec<PathBuf> = rd
        .filter_map(Result::ok)
        .map(|e| e.path())
        .filter(|p| p.join(CONFIG_FILE).exists())
        .collect();
    dirs.sort();
    Ok(dirs.iter().map(|d| SessionFiles::read(d)).collect())
}
