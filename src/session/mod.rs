//! Annotation sessions: a person (or a script) answers episodes one at a time with success,
//! fail, skip or unsure (a skip that says why), any of them with a comment, may undo, and the
//! policy learns from each answer as it is given (from an unsure one as from a skip).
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
//!
//! The rooms: this file holds the state and the one way in (`apply`, which dispatches each
//! command); `create` and `open` make a session, `answer` takes a label, `rewind` undoes,
//! relabels, retracts and reverts, `votes` merges several people's answers, `branch` and
//! [`replay()`] re-execute a log; `tally` keeps the summary, `view` is what front ends draw,
//! [`worker`] runs a session on its own thread.

mod annotators;
mod answer;
mod branch;
mod config;
mod create;
mod error;
mod event;
mod files;
mod making;
mod open;
mod replay;
mod report;
mod rewind;
mod script;
mod settings;
mod stack;
mod store;
mod tally;
mod view;
mod votes;
pub mod worker;

use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

pub use annotators::{TeamMember, team_of};
pub use config::{
    BranchRecord, ExternalRecord, NewSession, NewSessionSettings, PolicyRecord, SessionConfig,
    TRAJECTORIES_FILE, name_key, validate_label, validate_name,
};
pub use error::SessionError;
pub use event::{
    Action, Command, EpisodeRecord, EpisodeRef, Event, MAX_COMMENT_CHARS, PREDICTOR, RemadeFile,
    StaleVerdict, StepRecord, TruthRecord, UnsureReason, UpdateRecord, Vote, iso8601, now_ms,
    validate_comment, walk_digest,
};
pub use files::{SessionFiles, list};
pub use making::set_aside_half_made;
pub use replay::{EventObserver, ReplayReport, replay};
pub use report::{
    Agreement, AnnotatorStats, ExportFormat, HealthSummary, SessionCurves, Summary, WeightChange,
    export, percent,
};
pub use script::{Decision, ScriptLine, parse_script, read_script};
pub use settings::{SESSION_SETTINGS, SessionSettings};
pub use store::{CONFIG_FILE, CheckpointKey, EVENTS_FILE, TORN_FILE};
pub use view::{
    Ending, GOLD_LAG, HistoryEntry, LastAnswer, Pace, PendingView, ROOMS_UNKNOWN, View,
};
pub use worker::{Applied, Observer, Outcome, Publisher, Refusal, Request, Snapshot, Worker};

use crate::eval::ResultEntry;
use crate::learn::adapt::{Order, plan_stream};
use crate::learn::online::{Judged, Label, Learned, Lesson, Online, OnlineState, Played};
use crate::learn::team::{MERGED, UNNAMED};
use crate::metrics::{EpisodeScore, score_episode};
use crate::oracle::{Feedback, Verdict};
use crate::policy::Model;
use crate::policy::agent::{Agent, Rollout};
use crate::policy::checkpoint::digest;
use crate::sim::DEFAULT_STEP_CAP;
use crate::world::{Split, TaskRef, World};
use answer::{Given, Logged, Note};
use event::{step_records, trajectory_digest};
use files::load_parts;
use stack::is_action;
pub use stack::{Slot, effective};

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
    /// A re-execution of a remake logged before the judge-again rule
    /// ([`Event::judge_again`] false): its later answers keep their verdicts, as they did.
    legacy_remake: bool,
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
            if command.annotator().is_some_and(config::is_merged_name) {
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
                comment,
            } => {
                let note = Note::checked(None, comment)?;
                let label = Label::Asked(Some(feedback));
                self.answer(episode, label, annotator, revealed_goal, client, note)
            }
            Command::Skip {
                episode,
                annotator,
                unsure,
                comment,
            } => {
                let note = Note::checked(unsure, comment)?;
                self.answer(episode, Label::Asked(None), annotator, false, client, note)
            }
            Command::Auto { episode } => self.answer(
                episode,
                Label::NotAsked,
                Some(PREDICTOR.to_string()),
                false,
                client,
                Note::default(),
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
        let mut s = self.tallied(|t| t.summary(&self.config, &self.events));
        s.curves.weight_l1_start = Some(self.online.base_weight_l1());
        s
    }

    /// The answers in effect as the history lists them.
    pub fn history(&self) -> Vec<HistoryEntry> {
        self.tallied(|t| t.history().to_vec())
    }

    /// `f` of the summary's fold, caught up with the answers in effect first.
    pub(super) fn tallied<R>(&self, f: impl FnOnce(&tally::Tally) -> R) -> R {
        let mut tally = self.tally.lock().unwrap_or_else(|p| p.into_inner());
        tally.catch_up(&self.config, &self.events, &self.stack);
        f(&tally)
    }

    /// Events were taken back (a line that could not be stored): the next ones reuse their
    /// places, so the fold starts again from the first answer.
    fn forget_tally(&mut self) {
        *self.tally.get_mut().unwrap_or_else(|p| p.into_inner()) = tally::Tally::default();
    }
}
