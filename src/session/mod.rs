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

mod annotators;
mod branch;
mod config;
mod create;
mod error;
mod event;
mod files;
mod replay;
mod report;
mod script;
mod store;
mod tally;
mod view;
pub mod worker;

use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

pub use annotators::{TeamMember, team_of};
pub use config::{
    BranchRecord, ExternalRecord, NewSession, NewSessionSettings, PolicyRecord, SessionConfig,
    TRAJECTORIES_FILE, validate_label, validate_name,
};
pub use error::SessionError;
pub use event::{
    Action, Command, EpisodeRecord, EpisodeRef, Event, PREDICTOR, Slot, StepRecord, TruthRecord,
    UpdateRecord, Vote, effective, iso8601, now_ms,
};
pub use files::{SessionFiles, list};
pub use replay::{EventObserver, ReplayReport, replay};
pub use report::{
    Agreement, AnnotatorStats, ExportFormat, HealthSummary, SessionCurves, Summary, WeightChange,
    export, percent,
};
pub use script::{Decision, ScriptLine, parse_script, read_script};
pub use store::{CONFIG_FILE, CheckpointKey, EVENTS_FILE, TORN_FILE};
pub use view::{
    Ending, GOLD_LAG, HistoryEntry, LastAnswer, Pace, PendingView, ROOMS_UNKNOWN, View,
};
pub use worker::{Applied, Observer, Outcome, Publisher, Refusal, Request, Snapshot, Worker};

use crate::eval::ResultEntry;
use crate::learn::adapt::{Order, plan_stream};
use crate::learn::online::{Judged, Label, Learned, Online, OnlineState, Played};
use crate::learn::team::{MERGED, UNNAMED};
use crate::metrics::{EpisodeScore, score_episode};
use crate::oracle::{Feedback, Verdict};
use crate::policy::Model;
use crate::policy::agent::{Agent, Rollout};
use crate::policy::checkpoint::digest;
use crate::sim::DEFAULT_STEP_CAP;
use crate::world::{Split, TaskRef, World};
use event::{is_action, step_records, trajectory_digest};
use files::load_parts;

/// Version of session.json, events.jsonl and checkpoint files this build reads and writes.
pub const SCHEMA_VERSION: u32 = 1;

/// Checkpoint the learner's state every this many events by default.
pub const DEFAULT_CHECKPOINT_EVERY: usize = 25;

/// The largest checkpoint interval accepted.
pub const MAX_CHECKPOINT_EVERY: usize = 100_000;

/// In-memory snapshots kept for instant undo; deeper undos rebuild from a checkpoint.
const RECENT_SNAPSHOTS: usize = 64;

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
    /// The success predictor's guess, made before anyone answers.
    pub judged: Judged,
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

fn non_finite(p: &Pending, config: &SessionConfig) -> SessionError {
    SessionError::NonFinite {
        episode: p.episode.id.clone(),
        lr: config.learner.lr,
    }
}

/// The stream of a session: the split's instructions in the seeded order `adapt` uses
/// (general order, nothing held out), cut to `episodes`.
pub fn stream_of(world: &World, split: Split, seed: u64, episodes: Option<usize>) -> Vec<TaskRef> {
    let plan = plan_stream(world, split, Order::General, seed, 0.0, episodes);
    plan.segments.into_iter().next().map_or(Vec::new(), |s| s.0)
}

/// Who gave an answer and how, as its event records it.
struct Given {
    annotator: Option<String>,
    revealed_goal: bool,
    client: Option<String>,
    /// The first answer after a resume.
    resumed: bool,
    /// The votes a merged label came from (`--overlap K`).
    votes: Vec<Vote>,
}

/// One answer for [`Session::teach`].
struct Lesson<'a> {
    task: TaskRef,
    index: usize,
    rollout: &'a Rollout,
    judged: &'a Judged,
    label: Label,
    truth: Verdict,
    /// The base policy's success on the episode, when known (the alarm compares with it).
    base: Option<bool>,
    annotator: Option<&'a str>,
    /// The votes a merged label came from.
    votes: &'a [Vote],
    /// The first answer after a resume.
    resumed: bool,
}

/// What [`Session::remake`] changes while making the answers in effect again.
enum Change {
    /// The first answer, to this.
    Relabel(Option<Feedback>),
    /// This annotator's answers, withheld.
    Retract(String),
    /// This annotator's answers, applied again.
    Reapply(String),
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
    /// Where the answers in effect are: logged answers, or a relabel's re-made ones.
    stack: Vec<Slot>,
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
    /// STOP's probability at the last decision of a person's last label, before its update
    /// and after it (`None` after: the replay walks elsewhere): what the screens say the
    /// learner did. Not logged: it is said once, right after the label.
    last_stop: Option<(f32, Option<f32>)>,
    /// The results file's entries, for an external session.
    external: Option<Arc<Vec<ResultEntry>>>,
    /// At most this many of the predictor's answers per command (the rest are owed, for a
    /// [`Worker`] to give in the background); `None`: all of them at once.
    settle_limit: Option<usize>,
    /// The summary's fold of the answers in effect, caught up when a summary is asked for
    /// (behind a lock: asking reads the session, [`Session::summary`] takes `&self`).
    tally: std::sync::Mutex<tally::Tally>,
}

/// How many of the predictor's answers a worker gives at a time: one command (a person's
/// answer, a session being opened or created) does at most this much of that work, and the
/// worker gives the rest between requests, publishing its progress. With `budget: 0` on a
/// 1,200-episode stream, that is 75 slices of about 0.2 s rather than one 13 s request.
pub const SETTLE_CHUNK: usize = 16;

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
    /// Opens an existing session for writing, restoring the state after its last event.
    /// Every file is checked before any is touched; a torn final line of the log is then
    /// set aside (see [`store`]) and reported in [`Session::resume_info`].
    pub fn open(dir: &Path) -> Result<Session, SessionError> {
        Session::open_bounded(dir, None)
    }

    /// [`Session::open`], giving at most `settle_limit` of the predictor's answers owed
    /// (see [`Session::set_settle_limit`]).
    pub fn open_bounded(dir: &Path, settle_limit: Option<usize>) -> Result<Session, SessionError> {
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
        session.settle_limit = settle_limit;
        session.advance();
        let events = session.events.len();
        // A crash may have come between a person's answer and the predictor's after it.
        if let Err(e) = session.settle() {
            warnings.push(format!(
                "the predictor's answer to the pending episode: {e}"
            ));
        }
        session.resume = ResumeInfo {
            events,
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
            last_stop: None,
            settle_limit: None,
            external: external.map(Arc::new),
            tally: Default::default(),
        }
    }

    /// Stream position `index` of an external session, played back: a rollout with no
    /// actions (so no step records), and its score.
    fn external_episode(&self, index: usize) -> Option<Played> {
        let entry = self.external.as_ref()?.get(index)?;
        let (ep, scene) = self.world.episode(self.config.split, entry.task);
        let predicted = entry.pred_object;
        let rollout = Rollout {
            trajectory: entry.trajectory.clone(),
            path: entry.path.clone(),
            kind: crate::policy::PolicyKind::Local,
            actions: Vec::new(),
            decisions: Vec::new(),
            entropies: Vec::new(),
            chosen_probs: Vec::new(),
            predicted_object: predicted,
            ground_action: None,
            options: Vec::new(),
            shaped: Vec::new(),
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
            // A revert (or its undo) names the episode pending after it, which may be none.
            if matches!(e.action, Action::Revert | Action::Resume)
                || e.undone
                    .is_some_and(|u| is_action(events, u, Action::Revert))
            {
                continue;
            }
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
        self.world
            .episode(self.config.split, task)
            .0
            .instr_id(task.instruction)
    }

    fn top_at(&self, depth: usize) -> Option<u64> {
        // The logged event holding the top answer: a relabel's re-made answers keep their own
        // seqs, so the relabel's seq is what tells the states after it from those before.
        depth
            .checked_sub(1)
            .map(|d| self.events[self.stack[d].event].seq)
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
        let judged = self.online.judge(
            &world,
            split,
            task,
            &played.rollout,
            self.stream.len() - index,
        );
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
            judged,
        });
    }

    /// Applies a command: on success its event is in the log (fsync'd) and the next episode
    /// is pending; on error nothing has changed. Then the episodes the session chose not to
    /// ask about (`--budget`, `--query`) are answered by the predictor, each its own event,
    /// up to the next episode for a person (see [`Command::Auto`]). The event returned is
    /// the command's own.
    pub fn apply(&mut self, command: Command) -> Result<&Event, SessionError> {
        self.apply_from(command, None)
    }

    /// [`Session::apply`] for a command from `client` (a browser tab), recorded with the
    /// event so a retry is recognised even after a restart.
    pub fn apply_from(
        &mut self,
        command: Command,
        client: Option<String>,
    ) -> Result<&Event, SessionError> {
        if !matches!(command, Command::Auto { .. }) {
            if command.annotator() == Some(MERGED) {
                return Err(SessionError::BadSetting(format!(
                    "annotator `{MERGED}` is the session's own, for the label several people's \
                     answers merge into; choose another name"
                )));
            }
            if command.annotator().is_some_and(config::is_predictor_name) {
                return Err(SessionError::BadSetting(format!(
                    "annotator `{PREDICTOR}` is the session's own, for the episodes it labels \
                     itself; choose another name"
                )));
            }
            // A person answers only what is shown: the episodes before it that the
            // predictor answers come first (they are pending if logging them failed, or
            // while a worker gives them in the background).
            self.settle()?;
            if self.owes() {
                let (answered, total) = self.progress();
                return Err(SessionError::PredictorBusy { answered, total });
            }
        }
        let at = self.step(command, client)?;
        if let Err(e) = self.settle() {
            self.warnings.push(format!(
                "the predictor's answer to the next episode is not logged yet ({e}); it is \
                 retried with the next command"
            ));
        }
        Ok(&self.events[at])
    }

    /// Applies one command, logging one event (its index in `events`): what [`replay`]
    /// re-executes, event by event.
    fn step(&mut self, command: Command, client: Option<String>) -> Result<usize, SessionError> {
        match command {
            Command::Feedback {
                episode,
                feedback,
                annotator,
                revealed_goal,
            } => self.answer(
                episode,
                Label::Asked(Some(feedback)),
                annotator,
                revealed_goal,
                client,
            ),
            Command::Skip { episode, annotator } => {
                self.answer(episode, Label::Asked(None), annotator, false, client)
            }
            Command::Auto { episode } => self.answer(
                episode,
                Label::NotAsked,
                Some(PREDICTOR.to_string()),
                false,
                client,
            ),
            Command::Undo { seq, annotator } => self.undo(seq, annotator, client),
            Command::Relabel {
                seq,
                target,
                feedback,
                annotator,
            } => self.relabel(seq, target, feedback, annotator, client),
            Command::Revert { seq, to, annotator } => self.revert(seq, to, annotator, client),
            Command::Retract {
                seq,
                subject,
                annotator,
            } => self.retract(seq, subject, true, annotator, client),
            Command::Reapply {
                seq,
                subject,
                annotator,
            } => self.retract(seq, subject, false, annotator, client),
            Command::Resume { seq, annotator } => self.resume(seq, annotator, client),
        }
    }

    /// Logs the predictor's answers to the pending episodes not chosen to ask, until one is
    /// (or the stream ends), at most the session's settle limit of them.
    fn settle(&mut self) -> Result<(), SessionError> {
        self.settle_some(self.settle_limit.unwrap_or(usize::MAX))
            .map(|_| ())
    }

    /// Logs up to `max` of the predictor's answers owed; returns how many.
    pub fn settle_some(&mut self, max: usize) -> Result<usize, SessionError> {
        let mut n = 0;
        while n < max
            && let Some(p) = &self.pending
            && !p.judged.ask
        {
            let episode = p.episode.clone();
            self.step(Command::Auto { episode }, None)?;
            n += 1;
        }
        Ok(n)
    }

    /// Whether the pending episode is the predictor's to answer: answers are owed before a
    /// person has anything to answer.
    pub fn owes(&self) -> bool {
        self.pending.as_ref().is_some_and(|p| !p.judged.ask)
    }

    /// At most `limit` of the predictor's answers per command from now on (`None`: all).
    pub fn set_settle_limit(&mut self, limit: Option<usize>) {
        self.settle_limit = limit;
    }

    fn answer(
        &mut self,
        episode: EpisodeRef,
        label: Label,
        annotator: Option<String>,
        revealed_goal: bool,
        client: Option<String>,
    ) -> Result<usize, SessionError> {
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
        // Who answers is decided by the episode: a person what was chosen to ask, the
        // predictor the rest.
        let asked = matches!(label, Label::Asked(_));
        // With several people per episode, others' answers move the seq on: the episode
        // names what is answered, and each person answers it once.
        let overlap = asked && self.config.learner.team.overlapping();
        let same = match overlap {
            true => p.episode.id == episode.id,
            false => p.episode == episode,
        };
        if !same || asked != p.judged.ask {
            let pending = Some(p.episode.clone());
            let chosen = p.episode == episode && !asked;
            self.pending = Some(p);
            return Err(if chosen {
                SessionError::ChosenToAsk(episode)
            } else {
                SessionError::StaleEpisode {
                    pending,
                    got: episode,
                }
            });
        }
        let (mut label, mut votes) = (label, Vec::new());
        if overlap {
            let who = annotator.clone().unwrap_or_else(|| UNNAMED.to_string());
            let given = self.pending_votes();
            let k = self.config.learner.team.overlap;
            if given
                .iter()
                .any(|v| v.annotator.as_deref() == Some(who.as_str()))
            {
                let waiting = k - given.len();
                self.pending = Some(p);
                return Err(SessionError::AlreadyAnswered {
                    episode: episode.id,
                    annotator: who,
                    waiting,
                });
            }
            let feedback = match label {
                Label::Asked(f) => f,
                _ => None,
            };
            if given.len() + 1 < k {
                return self.vote(p, feedback, annotator, client);
            }
            votes = given;
            votes.push(Vote {
                feedback,
                annotator: Some(who),
            });
            label = Label::Asked(self.merged(&p, &votes));
        }
        let before = self.online.snapshot();
        let resumed = self.resume_pending();
        let given = Given {
            annotator,
            revealed_goal,
            client,
            resumed,
            votes,
        };
        let event = self.learned(&p, label, given);
        // A person's label: what the update did to STOP where the agent ended.
        let stop = match (label, p.steps.last()) {
            (Label::Asked(Some(_)), Some(last)) => last.probs.last().map(|&b| {
                let world = Arc::clone(&self.world);
                let now =
                    self.online
                        .stop_now(&world, self.config.split, p.task, p.index, &p.rollout);
                (b, now)
            }),
            (Label::NotAsked, _) => self.last_stop,
            _ => None,
        };
        let depth = self.stack.len();
        let top = self.top_at(depth);
        // JSON has no NaN or infinity (serde writes `null`), so a non-finite number in the
        // log would make it unreadable: such an update is refused and undone. The next
        // episode, rolled out with the updated parameters, counts too (parameters near f32's
        // limit are finite themselves but overflow the next logits).
        let finite = event.is_finite() && self.online.params().iter().all(|x| x.is_finite());
        self.events.push(event);
        self.stack.push(Slot {
            event: self.events.len() - 1,
            redo: None,
        });
        let stored = if finite {
            self.advance();
            match (&self.pending, self.store.as_mut()) {
                (Some(next), _) if !next.steps.iter().all(StepRecord::is_finite) => {
                    Err(non_finite(&p, &self.config))
                }
                (_, Some(store)) => store.append(self.events.last().expect("just pushed")),
                (_, None) => Ok(()),
            }
        } else {
            Err(non_finite(&p, &self.config))
        };
        if let Err(e) = stored {
            // Not acknowledged: back to the state before, the same episode pending (rolled
            // out again so the tape holds its forward pass).
            self.events.pop();
            self.stack.pop();
            self.forget_tally();
            self.online.restore(&before)?;
            self.advance();
            return Err(e);
        }
        self.recent.push_back((depth, top, before));
        if self.recent.len() > RECENT_SNAPSHOTS {
            self.recent.pop_front();
        }
        self.last_stop = stop;
        self.after_event();
        Ok(self.events.len() - 1)
    }

    /// STOP's probability where a person's last label ended, before and after its update
    /// (`None` after: replayed, the episode walks elsewhere); `None` after an undo, a
    /// change, a skip or a reopen.
    pub fn last_stop(&self) -> Option<(f32, Option<f32>)> {
        self.last_stop
    }

    /// What an answer does to the learner, as [`Session::learned`] applies it and replaying
    /// the log applies it again: a pending resume taken up, the label learned (a merged one
    /// weighed as the merge's, not its last voter's), each voter of a merged label counted
    /// (and scored on gold), and the gold outcome observed for the plasticity alarm (not
    /// logged: re-executing the answer observes it again).
    fn teach(online: &mut Online, world: &World, split: Split, l: Lesson<'_>) -> Learned {
        if l.resumed {
            online.resume();
        }
        let by = match l.votes.is_empty() {
            true => l.annotator,
            false => Some(MERGED),
        };
        // An external session's learner is `none` (see `create`): it changes nothing.
        let learned = online.learn(
            world, split, l.task, l.index, l.rollout, l.judged, l.label, l.truth, by,
        );
        for v in l.votes {
            if let (Some(f), Some(who)) = (v.feedback, &v.annotator) {
                let gold = learned.gold.then_some(l.truth);
                online.count_answer(who, f, gold);
            }
        }
        if let Some(base) = l.base {
            online.observe_gold(l.index, l.truth.success, base);
        }
        learned
    }

    /// Applies `label` to pending episode `p` (the learner updates) and returns the event
    /// that records it, not yet logged: `answer` logs it, `relabel` gathers many.
    fn learned(&mut self, p: &Pending, label: Label, given: Given) -> Event {
        let Given {
            annotator,
            revealed_goal,
            client,
            resumed,
            votes,
        } = given;
        let world = Arc::clone(&self.world);
        let (ep, scene) = world.episode(self.config.split, p.task);
        let truth = Verdict::of(&p.score);
        // A retracted annotator's answer is logged as given and learned from as a skip.
        let label = match (label, annotator.as_deref()) {
            (Label::Asked(f), Some(a)) if self.is_retracted(a) => Label::Withheld(f),
            (Label::Asked(f), Some(a)) if self.is_trusted(a) => Label::Trusted(f),
            (label, _) => label,
        };
        let t0 = Instant::now();
        let learned = Self::teach(
            &mut self.online,
            &world,
            self.config.split,
            Lesson {
                task: p.task,
                index: p.index,
                rollout: &p.rollout,
                judged: &p.judged,
                label,
                truth,
                base: Some(Verdict::of(&p.base).success),
                annotator: annotator.as_deref(),
                votes: &votes,
                resumed,
            },
        );
        let stats = learned.stats;
        let feedback = match label {
            Label::Withheld(f) => f,
            _ => learned.feedback,
        };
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
            // An external session's episodes have no decisions to judge.
            success_estimate: (!self.is_external()).then_some(p.judged.guess),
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
                weight: (learned.weight != 1.0).then_some(learned.weight),
            },
            weight_l1: self.online.weight_l1(),
            trajectory_digest: p.trajectory_digest.clone(),
            withheld: matches!(label, Label::Withheld(_)),
            trusted: matches!(label, Label::Trusted(_)),
            gold: learned.gold,
            resumed,
            votes,
        };
        Event {
            seq: self.next_seq(),
            time_ms: now_ms(),
            action,
            annotator,
            index: p.index,
            episode_id: p.episode.id.clone(),
            params_digest: digest(self.online.params()),
            undone: None,
            record: Some(Box::new(record)),
            client,
            subject: None,
            vote: None,
            redo: Vec::new(),
        }
    }

    /// [`Command::Relabel`]: answer `target` anew with `feedback`, then every later answer
    /// again as given, from the state before `target`; one logged event holds them all.
    ///
    /// Later episodes are rolled out again with the rebuilt learner, so one may walk
    /// differently from what its answerer saw; their labels are kept (what the paper's
    /// learner would have been given had the answer been right from the start). Who answered
    /// each stays: a person's label is applied to its episode even if the query rule would
    /// now not ask, and the predictor answers its own again.
    fn relabel(
        &mut self,
        seq: u64,
        target: u64,
        feedback: Option<Feedback>,
        annotator: Option<String>,
        client: Option<String>,
    ) -> Result<usize, SessionError> {
        self.check_seq("a change of an earlier label", seq)?;
        let depth = (0..self.stack.len())
            .find(|&d| {
                let e = self.stack[d].of(&self.events);
                e.seq == target && !e.is_auto()
            })
            .ok_or(SessionError::NotAnAnswer(target))?;
        self.remake(depth, seq, Change::Relabel(feedback), annotator, client)
    }

    /// [`Command::Retract`] (`withhold`) or [`Command::Reapply`]: every answer from
    /// `subject`'s first one in effect (for a reapply, their first withheld one) made again,
    /// with theirs withheld or applied, in one logged event.
    fn retract(
        &mut self,
        seq: u64,
        subject: String,
        withhold: bool,
        annotator: Option<String>,
        client: Option<String>,
    ) -> Result<usize, SessionError> {
        let what = if withhold { "a retract" } else { "a reapply" };
        self.check_seq(what, seq)?;
        if self.config.learner.team.overlapping() {
            return Err(SessionError::BadSetting(
                "retract and reapply act on one person's answers; with several people per \
                 episode each label is a merge (revert or relabel instead)"
                    .into(),
            ));
        }
        config::validate_label("--annotator", &subject)?;
        // A reapply is for someone retracted or quarantined; either way their answers are made
        // again from their first one in effect.
        let held = self.is_retracted(&subject)
            || self
                .online
                .team()
                .get(&subject)
                .is_some_and(|a| a.quarantined_at.is_some());
        let depth = (0..self.stack.len())
            .find(|&d| {
                let e = self.stack[d].of(&self.events);
                e.annotator.as_deref() == Some(subject.as_str()) && !e.is_auto()
            })
            .filter(|_| withhold || held)
            .ok_or_else(|| {
                SessionError::BadSetting(match withhold {
                    true => format!("annotator `{subject}` has no answer in effect to retract"),
                    false => format!(
                        "annotator `{subject}` is neither retracted nor quarantined: nothing to reapply"
                    ),
                })
            })?;
        let change = match withhold {
            true => Change::Retract(subject),
            false => Change::Reapply(subject),
        };
        self.remake(depth, seq, change, annotator, client)
    }

    /// Makes every answer in effect from `depth` on again under `change`, from the state
    /// before it, as one logged event (what relabel, retract and reapply share). On any
    /// failure nothing has changed.
    ///
    /// Later episodes are rolled out again with the rebuilt learner, so one may walk
    /// differently from what its answerer saw; their labels are kept (what the paper's
    /// learner would have been given had the change been there from the start). Who answered
    /// each stays: a person's label is applied to its episode even if the query rule would
    /// now not ask, and the predictor answers its own again.
    fn remake(
        &mut self,
        depth: usize,
        seq: u64,
        change: Change,
        annotator: Option<String>,
        client: Option<String>,
    ) -> Result<usize, SessionError> {
        let originals: Vec<Event> = self.stack[depth..]
            .iter()
            .map(|s| s.of(&self.events).clone())
            .collect();
        let (stack, current) = (self.stack.clone(), self.online.snapshot());
        let at = self.events.len();
        let done = self.redo_from(depth, seq, &originals, &change, annotator, client);
        let stored = match (done, self.store.as_mut()) {
            (Err(e), _) => Err(e),
            (Ok(()), Some(store)) => store.append(&self.events[at]),
            (Ok(()), None) => Ok(()),
        };
        if let Err(e) = stored {
            self.events.truncate(at);
            self.stack = stack;
            self.forget_tally();
            self.online.restore(&current)?;
            self.advance();
            return Err(e);
        }
        // Snapshots after the first changed answer are of states no longer in effect.
        self.recent.retain(|(d, _, _)| *d <= depth);
        self.last_stop = None;
        self.after_event();
        self.advance();
        Ok(at)
    }

    /// The work of [`Session::remake`]: pushes the event (its `redo` filled as each answer is
    /// made again) with the stack re-pointed at it.
    fn redo_from(
        &mut self,
        depth: usize,
        seq: u64,
        originals: &[Event],
        change: &Change,
        annotator: Option<String>,
        client: Option<String>,
    ) -> Result<(), SessionError> {
        self.rebuild(depth)?;
        let first = &originals[0];
        let at = self.events.len();
        let (action, subject) = match change {
            Change::Relabel(_) => (Action::Relabel, None),
            Change::Retract(x) => (Action::Retract, Some(x.clone())),
            Change::Reapply(x) => (Action::Reapply, Some(x.clone())),
        };
        // Its digest is the last re-made answer's, set once they are all made.
        self.events.push(Event {
            annotator: annotator.clone(),
            undone: Some(first.seq),
            subject,
            client: client.clone(),
            ..Event::marker(
                seq,
                action,
                first.index,
                first.episode_id.clone(),
                String::new(),
            )
        });
        self.stack.truncate(depth);
        for (k, o) in originals.iter().enumerate() {
            self.advance();
            let p = self
                .pending
                .take()
                .ok_or(SessionError::NotAnAnswer(o.seq))?;
            let given = o.record.as_ref().and_then(|r| r.feedback);
            let revealed = o.record.as_ref().is_some_and(|r| r.revealed_goal);
            let resumed = o.record.as_ref().is_some_and(|r| r.resumed);
            let votes = o.record.as_ref().map_or(Vec::new(), |r| r.votes.clone());
            let theirs = |x: &String| o.annotator.as_ref() == Some(x);
            let (withheld, trusted) = match change {
                Change::Retract(x) if theirs(x) => (true, false),
                Change::Reapply(x) if theirs(x) => (false, true),
                _ => (o.is_withheld(), o.is_trusted()),
            };
            let as_given = Given {
                annotator: o.annotator.clone(),
                revealed_goal: revealed,
                client: o.client.clone(),
                resumed,
                votes,
            };
            let mut e = match (k, o.is_auto(), change) {
                (0, _, Change::Relabel(feedback)) => {
                    let by = Given {
                        annotator: annotator.clone(),
                        client: client.clone(),
                        votes: Vec::new(),
                        ..as_given
                    };
                    self.learned(&p, Label::Asked(*feedback), by)
                }
                (_, true, _) => {
                    let by = Given {
                        revealed_goal: false,
                        votes: Vec::new(),
                        ..as_given
                    };
                    self.learned(&p, Label::NotAsked, by)
                }
                (_, false, _) => {
                    let label = match (withheld, trusted) {
                        (true, _) => Label::Withheld(given),
                        (false, true) => Label::Trusted(given),
                        (false, false) => Label::Asked(given),
                    };
                    self.learned(&p, label, as_given)
                }
            };
            if !e.is_finite() || !self.online.params().iter().all(|x| x.is_finite()) {
                return Err(non_finite(&p, &self.config));
            }
            // Each answer keeps its place: its seq (undo names it) and when it was shown and
            // given (the event has the time of the change).
            e.seq = o.seq;
            e.time_ms = o.time_ms;
            if let (Some(r), Some(was)) = (e.record.as_mut(), o.record.as_ref()) {
                r.shown_ms = was.shown_ms;
            }
            self.events[at].redo.push(e);
            self.stack.push(Slot {
                event: at,
                redo: Some(k),
            });
        }
        self.events[at].params_digest = digest(self.online.params());
        Ok(())
    }

    /// [`Command::Revert`]: the answers in effect after event `to`, in effect again.
    fn revert(
        &mut self,
        seq: u64,
        to: u64,
        annotator: Option<String>,
        client: Option<String>,
    ) -> Result<usize, SessionError> {
        self.check_seq("a revert", seq)?;
        if to > self.events.len() as u64 {
            return Err(SessionError::BadSetting(format!(
                "--to {to}: the session has {} events",
                self.events.len()
            )));
        }
        let target = effective(&self.events[..to as usize], &self.dir.join(EVENTS_FILE))?;
        self.restack(target, |s| {
            let index = s.stack.len();
            let episode = s.stream.get(index).map(|&t| s.instr_id(t));
            Event {
                annotator,
                undone: Some(to),
                client,
                ..Event::marker(
                    seq,
                    Action::Revert,
                    index,
                    episode.unwrap_or_default(),
                    s.params_digest(),
                )
            }
        })
    }

    /// Puts `target` in effect (the learner rebuilt for it) and logs the event `event` makes
    /// of the new state: a revert, or the undo of one. On any failure nothing has changed.
    fn restack(
        &mut self,
        target: Vec<Slot>,
        event: impl FnOnce(&Self) -> Event,
    ) -> Result<usize, SessionError> {
        let (stack, current) = (
            std::mem::replace(&mut self.stack, target),
            self.online.snapshot(),
        );
        let built = self.rebuild(self.stack.len()).map(|_| event(self));
        let stored = match (built, self.store.as_mut()) {
            (Err(e), _) => Err(e),
            (Ok(e), Some(store)) => store.append(&e).map(|()| e),
            (Ok(e), None) => Ok(e),
        };
        match stored {
            Ok(e) => self.events.push(e),
            Err(e) => {
                self.stack = stack;
                self.online.restore(&current)?;
                self.advance();
                return Err(e);
            }
        }
        // The snapshots are of other states' answers.
        self.recent.clear();
        self.last_stop = None;
        self.after_event();
        self.advance();
        Ok(self.events.len() - 1)
    }

    /// One person's answer to pending episode `p` of an overlap session, logged as a vote;
    /// the episode stays pending (its seq moved on) for the others.
    fn vote(
        &mut self,
        mut p: Pending,
        feedback: Option<Feedback>,
        annotator: Option<String>,
        client: Option<String>,
    ) -> Result<usize, SessionError> {
        let event = Event {
            annotator,
            vote: Some(Vote {
                feedback,
                annotator: None,
            }),
            client,
            ..Event::marker(
                self.next_seq(),
                Action::Vote,
                p.index,
                p.episode.id.clone(),
                self.params_digest(),
            )
        };
        let logged = self.log(event);
        if logged.is_ok() {
            p.episode.seq = self.next_seq();
            self.last_stop = None;
        }
        self.pending = Some(p);
        logged
    }

    /// Logs `event`, which changes no answer in effect (a vote, the undo of one, a resume);
    /// on error nothing has changed.
    fn log(&mut self, event: Event) -> Result<usize, SessionError> {
        if let Some(store) = self.store.as_mut() {
            store.append(&event)?;
        }
        self.events.push(event);
        self.after_event();
        Ok(self.events.len() - 1)
    }

    /// The votes given to the pending episode so far (the votes at the log's end, less any
    /// undone), each with its annotator, oldest first.
    pub fn pending_votes(&self) -> Vec<Vote> {
        self.pending_vote_events()
            .into_iter()
            .map(|e| Vote {
                feedback: e.vote.as_ref().and_then(|v| v.feedback),
                annotator: e.annotator.clone(),
            })
            .collect()
    }

    /// The events of [`Session::pending_votes`].
    fn pending_vote_events(&self) -> Vec<&Event> {
        let mut undone = Vec::new();
        let mut votes = Vec::new();
        for e in self.events.iter().rev() {
            match (e.action, e.undone) {
                (Action::Vote, _) if !undone.contains(&e.seq) => votes.push(e),
                (Action::Vote, _) => {}
                (Action::Undo, Some(u)) if is_action(&self.events, u, Action::Vote) => {
                    undone.push(u)
                }
                _ => break,
            }
        }
        votes.reverse();
        votes
    }

    /// The label `votes` on pending episode `p` merge into ([`crate::learn::agreement`]):
    /// the majority, ties by the voters' weights; or Dawid–Skene over every merged answer in
    /// effect and this one, gold episodes clamped to their outcome. Skips are no vote.
    fn merged(&self, p: &Pending, votes: &[Vote]) -> Option<Feedback> {
        use crate::learn::agreement::{Merge, merge_last};
        let merge = self.config.learner.team.merge;
        let mut names = annotators::Names::default();
        // Dawid–Skene reads every merged answer in effect; the majority only this one.
        let mut items: Vec<_> = match merge {
            Merge::DawidSkene => self
                .answers()
                .filter_map(|e| e.record.as_deref())
                .filter(|r| !r.votes.is_empty())
                .map(|r| {
                    let known = r
                        .gold
                        .then(|| r.truth.as_ref().map(|t| t.success))
                        .flatten();
                    names.item(&r.votes, known)
                })
                .collect(),
            Merge::Majority => Vec::new(),
        };
        let gold = self
            .online
            .is_gold(p.index)
            .then(|| Verdict::of(&p.score).success);
        items.push(names.item(votes, gold));
        let team = self.online.team();
        let weights: Vec<f32> = names
            .0
            .iter()
            .map(|n| team.get(n).map_or(1.0, |a| a.weight()))
            .collect();
        merge_last(&items, merge, &weights, names.0.len())
    }

    /// [`Command::Resume`]: the updates the alarm froze go on from the next answer, which
    /// records it and resumes the learner before it is applied.
    fn resume(
        &mut self,
        seq: u64,
        annotator: Option<String>,
        client: Option<String>,
    ) -> Result<usize, SessionError> {
        self.check_seq("a resume", seq)?;
        if !self.online.health().frozen() || self.resume_pending() {
            return Err(SessionError::BadSetting(
                "updates are not frozen: there is nothing to resume".into(),
            ));
        }
        let (index, episode_id) = match &self.pending {
            Some(p) => (p.index, p.episode.id.clone()),
            None => (self.stack.len(), String::new()),
        };
        let event = Event {
            annotator,
            client,
            ..Event::marker(seq, Action::Resume, index, episode_id, self.params_digest())
        };
        // The learner resumes with the answer that takes the resume up (`learned`), so the
        // state before that answer (what an undo, a checkpoint or a snapshot holds) is the
        // frozen one, as re-executing the log gives it.
        self.log(event)
    }

    /// The revert an undo now takes back: the last event, the predictor's answers aside, if
    /// it is a revert.
    pub fn undoable_revert(&self) -> Option<&Event> {
        self.events
            .iter()
            .rev()
            .find(|e| !e.is_auto())
            .filter(|e| e.action == Action::Revert)
    }

    /// Whether the last event is a resume no answer has taken up yet.
    fn resume_pending(&self) -> bool {
        self.events
            .last()
            .is_some_and(|e| e.action == Action::Resume)
    }

    /// Whether the plasticity alarm froze updates (and no resume is pending).
    pub fn frozen(&self) -> bool {
        self.online.health().frozen() && !self.resume_pending()
    }

    /// The stream position of the plasticity alarm's last firing.
    pub fn alarm_at(&self) -> Option<usize> {
        self.online.health().alarm_at()
    }

    /// Whether `annotator` was vouched for ([`Command::Reapply`]): their latest answer in
    /// effect is trusted.
    pub fn is_trusted(&self, annotator: &str) -> bool {
        self.latest_answer_of(annotator)
            .is_some_and(Event::is_trusted)
    }

    /// `annotator`'s latest answer in effect (a person's: the predictor's never count).
    /// Searched from the newest: every answer asks this of its annotator, whose latest is
    /// usually near the top.
    fn latest_answer_of(&self, annotator: &str) -> Option<&Event> {
        self.answers()
            .rev()
            .find(|e| e.annotator.as_deref() == Some(annotator) && !e.is_auto())
    }

    /// Whether `annotator`'s answers are retracted now: their latest answer in effect is
    /// withheld ([`Command::Retract`] withholds every one from their first on, and each
    /// later one while it lasts).
    pub fn is_retracted(&self, annotator: &str) -> bool {
        self.latest_answer_of(annotator)
            .is_some_and(Event::is_withheld)
    }

    /// An undo or a relabel names the state it was issued against by the next `seq`.
    fn check_seq(&self, what: &'static str, seq: u64) -> Result<(), SessionError> {
        match seq == self.next_seq() {
            true => Ok(()),
            false => Err(SessionError::StaleUndo {
                what,
                next: self.next_seq(),
                got: seq,
            }),
        }
    }

    fn undo(
        &mut self,
        seq: u64,
        annotator: Option<String>,
        client: Option<String>,
    ) -> Result<usize, SessionError> {
        self.check_seq("undo", seq)?;
        // With several people per episode: undo takes back the issuer's own vote on the
        // pending episode; while others' votes wait there, nothing earlier is undone.
        let votes = self.pending_vote_events();
        if !votes.is_empty() {
            let who = annotator.clone().unwrap_or_else(|| UNNAMED.to_string());
            // A person votes once per episode, so theirs is the one among the pending votes.
            let Some(v) = votes
                .iter()
                .find(|e| e.annotator.as_deref() == Some(who.as_str()))
            else {
                return Err(SessionError::BadSetting(format!(
                    "others have answered the pending episode; {who} can undo only their own answer"
                )));
            };
            let event = Event {
                annotator,
                undone: Some(v.seq),
                client,
                ..Event::marker(
                    seq,
                    Action::Undo,
                    v.index,
                    v.episode_id.clone(),
                    self.params_digest(),
                )
            };
            let at = self.log(event)?;
            let next = self.next_seq();
            if let Some(p) = self.pending.as_mut() {
                p.episode.seq = next;
            }
            return Ok(at);
        }
        // Right after a revert (the predictor's answers aside), undo takes the revert back.
        if let Some(r) = self.undoable_revert() {
            let (r_seq, index, episode_id) = (r.seq, r.index, r.episode_id.clone());
            let path = self.dir.join(EVENTS_FILE);
            let target = effective(&self.events[..r_seq as usize - 1], &path)?;
            return self.restack(target, |s| Event {
                annotator,
                undone: Some(r_seq),
                client,
                ..Event::marker(seq, Action::Undo, index, episode_id, s.params_digest())
            });
        }
        // The person's last answer, under the predictor's answers after it (which were
        // made from the state it left, so they go with it).
        let Some(depth) = self
            .stack
            .iter()
            .rposition(|s| !s.of(&self.events).is_auto())
        else {
            return Err(SessionError::NothingToUndo);
        };
        let top = self.stack[depth];
        let current = self.online.snapshot();
        // Rebuilding re-rolls episodes on the agent's tape: on any failure, put the state
        // back and roll the pending episode out again so the tape is its forward pass.
        if let Err(e) = self.rebuild(depth) {
            self.online.restore(&current)?;
            self.advance();
            return Err(e);
        }
        let undone = top.of(&self.events);
        let event = Event {
            annotator,
            undone: Some(undone.seq),
            client,
            ..Event::marker(
                seq,
                Action::Undo,
                undone.index,
                undone.episode_id.clone(),
                self.params_digest(),
            )
        };
        if let Some(store) = self.store.as_mut()
            && let Err(e) = store.append(&event)
        {
            self.online.restore(&current)?;
            self.advance();
            return Err(e);
        }
        self.stack.truncate(depth);
        self.recent.retain(|(d, _, _)| *d <= depth);
        self.last_stop = None;
        self.events.push(event);
        self.after_event();
        self.advance();
        Ok(self.events.len() - 1)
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

    /// A problem that lost nothing, for the next command's reply (a worker that reopened
    /// the session after a panic between requests, say).
    pub fn warn(&mut self, warning: String) {
        self.warnings.push(warning);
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
    pub fn answers(&self) -> impl DoubleEndedIterator<Item = &Event> + '_ {
        self.stack.iter().map(|s| s.of(&self.events))
    }

    /// Ground truth is withheld from people now: the session was created without
    /// `show_truth` and is not finished ([`Summary::hide_truth`]).
    pub fn truth_hidden(&self) -> bool {
        !self.config.show_truth && self.stack.len() < self.stream.len()
    }

    /// Where each answer in effect is, oldest first.
    pub fn slots(&self) -> &[Slot] {
        &self.stack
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
        let mut tally = self.tally.lock().unwrap_or_else(|p| p.into_inner());
        tally.catch_up(&self.config, &self.events, &self.stack);
        let mut s = tally.summary(&self.config, &self.events);
        s.curves.weight_l1_start = Some(self.online.base_weight_l1());
        s
    }

    /// A person's answers in effect: labels, skips, and how long each took (for the pace).
    pub(crate) fn pace_inputs(&self) -> (usize, usize, Vec<u64>) {
        let mut tally = self.tally.lock().unwrap_or_else(|p| p.into_inner());
        tally.catch_up(&self.config, &self.events, &self.stack);
        let (labels, skips, times) = tally.pace();
        (labels, skips, times.to_vec())
    }

    /// The answers in effect as the history lists them.
    pub fn history(&self) -> Vec<HistoryEntry> {
        let mut tally = self.tally.lock().unwrap_or_else(|p| p.into_inner());
        tally.catch_up(&self.config, &self.events, &self.stack);
        tally.history().to_vec()
    }

    /// Events were taken back (a line that could not be stored): the next ones reuse their
    /// places, so the fold starts again from the first answer.
    fn forget_tally(&mut self) {
        *self.tally.get_mut().unwrap_or_else(|p| p.into_inner()) = tally::Tally::default();
    }
}
