//! The log schema: the commands that change a session and the events (lines of
//! events.jsonl) they leave behind.

use serde::{Deserialize, Serialize};

use crate::metrics::EpisodeScore;
use crate::oracle::Feedback;
use crate::policy::agent::Rollout;
use crate::policy::checkpoint::digest_bytes;
use crate::policy::{PolicyKind, Tape};
use crate::sim::Trajectory;

use super::SessionError;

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
        /// What the annotator wrote beside the answer ([`validate_comment`]).
        comment: Option<String>,
    },
    /// Pass the pending episode without a label (learners that need none still update).
    /// With a reason it is the `unsure` answer: the person looked and could not answer, and
    /// says why. It teaches the learner exactly what a skip does; the reason is for the
    /// people reading the log, the export and the history.
    Skip {
        episode: EpisodeRef,
        annotator: Option<String>,
        unsure: Option<UnsureReason>,
        comment: Option<String>,
    },
    /// Revert the last answer a person gave and its update, with the predictor's answers
    /// after it; its episode is pending again. `seq` is the sequence number the issuer saw as
    /// next ([`Session::next_seq`]).
    Undo { seq: u64, annotator: Option<String> },
    /// Change a person's earlier answer (event `target`, still in effect) to `feedback`
    /// (`None`: a skip). The learner is rebuilt from the state before it: that episode is
    /// answered anew, then every later answer is applied again as it was given (a person's
    /// label stays theirs, the predictor answers its own again), all in one logged event.
    /// The result equals a session that had the new answer from the start. `seq` is the
    /// sequence number the issuer saw as next.
    Relabel {
        seq: u64,
        target: u64,
        feedback: Option<Feedback>,
        annotator: Option<String>,
    },
    /// Back to the state after event `to` (0: the start), as one logged event: the answers
    /// in effect then are in effect again, the learner exactly as it was. An undo right after
    /// it (only the predictor's answers between) undoes the revert. `seq` is the sequence
    /// number the issuer saw as next.
    Revert {
        seq: u64,
        to: u64,
        annotator: Option<String>,
    },
    /// Withhold `subject`'s answers from the learner: from their first answer in effect on,
    /// every answer is applied again with theirs kept in the log but not applied (as skips),
    /// and so are their later answers, until a [`Command::Reapply`]. One logged event.
    Retract {
        seq: u64,
        subject: String,
        annotator: Option<String>,
    },
    /// Apply `subject`'s answers again, from their first in effect, at full weight: the
    /// inverse of [`Command::Retract`], and the way back from a quarantine. They are vouched
    /// for from then on: not weighed on gold, never quarantined.
    Reapply {
        seq: u64,
        subject: String,
        annotator: Option<String>,
    },
    /// Resume the updates the plasticity alarm froze (`--freeze-on-alarm`). Logged as an
    /// event; the next answer records that it came after it (`resumed`), so every
    /// re-execution resumes at the same point.
    Resume { seq: u64, annotator: Option<String> },
    /// An episode the session chose not to ask about (`--budget`, `--query`): the learner
    /// labels it itself (`--self-label`) or passes it, logged with annotator [`PREDICTOR`].
    /// The session issues these itself right after the episode is rolled out; one for an
    /// episode chosen to ask is refused.
    Auto { episode: EpisodeRef },
}

/// The annotator of the events the session logs for the episodes it did not ask about; no
/// person may take the name.
pub const PREDICTOR: &str = "predictor";

/// Why a person answered `unsure`: a small closed set, so the reasons can be counted and
/// filtered; anything more goes in the answer's comment (`other` says to look there).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum UnsureReason {
    /// The episode is fine but the person cannot judge whether the agent succeeded.
    CantTell,
    /// The episode itself is wrong (a path through a wall, a missing view, a bad graph).
    BrokenEpisode,
    /// The instruction does not say clearly where to go.
    UnclearInstruction,
    /// Another reason, in the comment.
    Other,
}

impl UnsureReason {
    pub const ALL: [UnsureReason; 4] = [
        UnsureReason::CantTell,
        UnsureReason::BrokenEpisode,
        UnsureReason::UnclearInstruction,
        UnsureReason::Other,
    ];

    /// The word logs, the API and exports use: `cant_tell`, `broken_episode`, ...
    pub fn word(self) -> &'static str {
        match self {
            UnsureReason::CantTell => "cant_tell",
            UnsureReason::BrokenEpisode => "broken_episode",
            UnsureReason::UnclearInstruction => "unclear_instruction",
            UnsureReason::Other => "other",
        }
    }

    /// How screens show it: "can't tell", "broken episode", ...
    pub fn label(self) -> &'static str {
        match self {
            UnsureReason::CantTell => "can't tell",
            UnsureReason::BrokenEpisode => "broken episode",
            UnsureReason::UnclearInstruction => "unclear instruction",
            UnsureReason::Other => "other",
        }
    }

    /// The reason a word names (also its label, `-` for `_`), or `None`.
    pub fn parse(word: &str) -> Option<UnsureReason> {
        let w = word.trim().to_ascii_lowercase().replace(['-', ' '], "_");
        let w = w.replace(['\'', '\u{2019}'], "");
        Self::ALL.into_iter().find(|r| r.word() == w)
    }

    /// The words accepted, for an error message.
    pub fn words() -> String {
        Self::ALL.map(UnsureReason::word).join(", ")
    }
}

/// The longest comment an answer may carry, in characters: a note, not an essay (it is in
/// every export line and history row).
pub const MAX_COMMENT_CHARS: usize = 500;

/// A comment as an answer keeps it: trimmed, `None` when nothing is left. Refused: longer
/// than [`MAX_COMMENT_CHARS`], or holding a control character (a line break too: a comment is
/// one line in the terminal, the history and a CSV cell) or one that reorders or hides text.
pub fn validate_comment(comment: Option<&str>) -> Result<Option<String>, SessionError> {
    let Some(text) = comment.map(str::trim).filter(|t| !t.is_empty()) else {
        return Ok(None);
    };
    let n = text.chars().count();
    if n > MAX_COMMENT_CHARS {
        return Err(SessionError::BadComment(format!(
            "{n} characters; at most {MAX_COMMENT_CHARS}"
        )));
    }
    if let Some(c) = text
        .chars()
        .find(|&c| c.is_control() || super::config::reorders_or_hides(c))
    {
        return Err(SessionError::BadComment(format!(
            "holds {:?} (U+{:04X}); control, bidirectional and invisible characters are refused",
            c, c as u32
        )));
    }
    Ok(Some(text.to_string()))
}

impl Event {
    /// Whether the session logged this for an episode it did not ask about.
    pub fn is_auto(&self) -> bool {
        self.is_answer() && self.annotator.as_deref() == Some(PREDICTOR)
    }

    /// Whether this answers an episode (not an undo, a relabel, a revert, a retract or a
    /// reapply, which change answers).
    pub fn is_answer(&self) -> bool {
        !matches!(
            self.action,
            Action::Undo
                | Action::Relabel
                | Action::Revert
                | Action::Retract
                | Action::Reapply
                | Action::Resume
                | Action::Vote
        )
    }

    /// An event that answers no episode (an undo, a revert, a vote, a resume), at stream
    /// position `index` (episode `episode_id`) with the parameters' digest after it; the
    /// caller sets who gave it and what it names with struct update syntax.
    pub(super) fn marker(
        seq: u64,
        action: Action,
        index: usize,
        episode_id: String,
        params_digest: String,
    ) -> Event {
        Event {
            seq,
            time_ms: now_ms(),
            action,
            annotator: None,
            index,
            episode_id,
            params_digest,
            undone: None,
            subject: None,
            vote: None,
            record: None,
            client: None,
            redo: Vec::new(),
            remade: None,
            judge_again: false,
        }
    }

    /// A relabel, a retract or a reapply: an event that makes answers again ([`Event::redo`]).
    pub fn is_remake(&self) -> bool {
        matches!(
            self.action,
            Action::Relabel | Action::Retract | Action::Reapply
        )
    }

    /// Why its person answered `unsure` (a skip with a reason), for an answer or a vote.
    pub fn unsure(&self) -> Option<UnsureReason> {
        match (&self.vote, &self.record) {
            (Some(v), _) => v.unsure,
            (None, Some(r)) => r.unsure,
            (None, None) => None,
        }
    }

    /// What its person wrote beside the answer or vote.
    pub fn comment(&self) -> Option<&str> {
        match (&self.vote, &self.record) {
            (Some(v), _) => v.comment.as_deref(),
            (None, Some(r)) => r.comment.as_deref(),
            (None, None) => None,
        }
    }

    /// Whether this answer is kept in the log but not applied (its annotator retracted).
    pub fn is_withheld(&self) -> bool {
        self.record.as_ref().is_some_and(|r| r.withheld)
    }

    /// Whether this answer's annotator was vouched for ([`Command::Reapply`]).
    pub fn is_trusted(&self) -> bool {
        self.record.as_ref().is_some_and(|r| r.trusted)
    }

    /// Whether every number the event carries is finite (JSON can hold no other).
    pub fn is_finite(&self) -> bool {
        let Some(r) = &self.record else {
            return true;
        };
        let u = &r.update;
        r.weight_l1.is_finite()
            && u.grad_norm.is_finite()
            && u.reversed_fraction.is_finite()
            && u.micros.is_finite()
            && r.success_estimate.is_none_or(f32::is_finite)
            && r.steps.iter().all(StepRecord::is_finite)
    }
}

impl StepRecord {
    pub fn is_finite(&self) -> bool {
        self.entropy.is_finite() && self.probs.iter().all(|p| p.is_finite())
    }
}

impl Command {
    /// The sequence number the event this command logs will get.
    pub fn seq(&self) -> u64 {
        match self {
            Command::Feedback { episode, .. }
            | Command::Skip { episode, .. }
            | Command::Auto { episode } => episode.seq,
            Command::Undo { seq, .. }
            | Command::Relabel { seq, .. }
            | Command::Revert { seq, .. }
            | Command::Retract { seq, .. }
            | Command::Reapply { seq, .. }
            | Command::Resume { seq, .. } => *seq,
        }
    }

    /// The annotator the command names.
    pub fn annotator(&self) -> Option<&str> {
        match self {
            Command::Feedback { annotator, .. }
            | Command::Skip { annotator, .. }
            | Command::Undo { annotator, .. }
            | Command::Relabel { annotator, .. }
            | Command::Revert { annotator, .. }
            | Command::Retract { annotator, .. }
            | Command::Reapply { annotator, .. }
            | Command::Resume { annotator, .. } => annotator.as_deref(),
            Command::Auto { .. } => Some(PREDICTOR),
        }
    }

    /// Whether `event` is what applying this command logged (a retry recognised).
    pub fn matches(&self, event: &Event) -> bool {
        let (same_episode, same_action) = match self {
            Command::Feedback {
                episode, feedback, ..
            } => (
                event.episode_id == episode.id,
                event.action == Action::of(*feedback),
            ),
            Command::Skip {
                episode, unsure, ..
            } => (
                event.episode_id == episode.id,
                event.action == Action::Skip && event.unsure() == *unsure,
            ),
            // The learner chose the action: any answer from the predictor.
            Command::Auto { episode } => (event.episode_id == episode.id, event.is_auto()),
            Command::Undo { .. } => (true, event.action == Action::Undo),
            Command::Relabel {
                target, feedback, ..
            } => (
                event.undone == Some(*target),
                event.action == Action::Relabel
                    && event.redo.first().map(|e| e.action.feedback()) == Some(*feedback),
            ),
            Command::Revert { to, .. } => {
                (event.undone == Some(*to), event.action == Action::Revert)
            }
            Command::Retract { subject, .. } => (
                event.subject.as_ref() == Some(subject),
                event.action == Action::Retract,
            ),
            Command::Reapply { subject, .. } => (
                event.subject.as_ref() == Some(subject),
                event.action == Action::Reapply,
            ),
            Command::Resume { .. } => (true, event.action == Action::Resume),
        };
        event.seq == self.seq() && same_action && same_episode
    }

    /// The command that applies logged event `event` again, with `pending` the episode then
    /// pending (what replay re-executes); `None` for an answer with nothing pending.
    pub fn again(event: &Event, pending: Option<&EpisodeRef>) -> Option<Command> {
        let annotator = event.annotator.clone();
        if event.action == Action::Undo {
            return Some(Command::Undo {
                seq: event.seq,
                annotator,
            });
        }
        if event.action == Action::Relabel {
            return Some(Command::Relabel {
                seq: event.seq,
                target: event.undone?,
                feedback: event.redo.first()?.action.feedback(),
                annotator,
            });
        }
        match (event.action, event.subject.clone()) {
            (Action::Revert, _) => {
                return Some(Command::Revert {
                    seq: event.seq,
                    to: event.undone?,
                    annotator,
                });
            }
            (Action::Retract, Some(subject)) => {
                return Some(Command::Retract {
                    seq: event.seq,
                    subject,
                    annotator,
                });
            }
            (Action::Reapply, Some(subject)) => {
                return Some(Command::Reapply {
                    seq: event.seq,
                    subject,
                    annotator,
                });
            }
            (Action::Retract | Action::Reapply, None) => return None,
            (Action::Resume, _) => {
                return Some(Command::Resume {
                    seq: event.seq,
                    annotator,
                });
            }
            _ => {}
        }
        let episode = pending?.clone();
        if event.is_auto() {
            return Some(Command::Auto { episode });
        }
        // A vote, or the answer the last vote merged: what that person said.
        let last_vote = event.record.as_ref().and_then(|r| r.votes.last());
        let said = match (&event.vote, event.action, last_vote) {
            (Some(v), Action::Vote, _) | (_, _, Some(v)) => v.clone(),
            _ => Vote {
                feedback: event.action.feedback(),
                annotator: None,
                unsure: event.unsure(),
                comment: event.comment().map(str::to_string),
            },
        };
        Some(match said.feedback {
            Some(feedback) => Command::Feedback {
                episode,
                feedback,
                annotator,
                revealed_goal: event.record.as_ref().is_some_and(|r| r.revealed_goal),
                comment: said.comment,
            },
            None => Command::Skip {
                episode,
                annotator,
                unsure: said.unsure,
                comment: said.comment,
            },
        })
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Action {
    Success,
    Fail,
    Skip,
    Undo,
    /// A person's earlier answer changed ([`Command::Relabel`]).
    Relabel,
    /// The session back at the state after an earlier event ([`Command::Revert`]).
    Revert,
    /// An annotator's answers withheld from the learner ([`Command::Retract`]).
    Retract,
    /// An annotator's withheld answers applied again ([`Command::Reapply`]).
    Reapply,
    /// Updates the plasticity alarm froze resume ([`Command::Resume`]).
    Resume,
    /// One person's answer to an episode several are asked about (`--overlap K`), before the
    /// K-th answer merges them into one answer event.
    Vote,
}

impl Action {
    pub fn of(feedback: Feedback) -> Action {
        match feedback {
            Feedback::Success => Action::Success,
            Feedback::Fail => Action::Fail,
        }
    }

    pub fn feedback(self) -> Option<Feedback> {
        match self {
            Action::Success => Some(Feedback::Success),
            Action::Fail => Some(Feedback::Fail),
            Action::Skip
            | Action::Undo
            | Action::Relabel
            | Action::Revert
            | Action::Retract
            | Action::Reapply
            | Action::Resume
            | Action::Vote => None,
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
    /// For an undo: the event it reverted; for a relabel, the answer it changed; for a
    /// revert, the event whose state it went back to; for a retract or a reapply, the first
    /// answer it made again.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub undone: Option<u64>,
    /// For a retract or a reapply: the annotator whose answers it withheld or applied.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub subject: Option<String>,
    /// For a vote (`--overlap K`): what its annotator said.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub vote: Option<Vote>,
    /// For an answer: the episode as it was shown and answered.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub record: Option<Box<EpisodeRecord>>,
    /// The client (a browser tab) that sent the command, so a retry whose reply was lost
    /// gets this event back, also after a restart. Not part of any digest.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub client: Option<String>,
    /// For a relabel: the answers it made anew, the changed one first, then each later one
    /// applied again (each keeps its own `seq`, annotator and time); for a retract or a
    /// reapply, every answer from the subject's first on. They replace the answers in effect
    /// from there on ([`super::Slot`]).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub redo: Vec<Event>,
    /// Where the log line leaves the re-made answers after the first (issue 36: a relabel
    /// of event 1 in a 1,000-answer session was a 2.5 MB line): their own file beside the
    /// log, with its digest. Read back into `redo` as the log is read, so every reader sees
    /// the whole event; `None` in memory and for lines written whole.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub remade: Option<RemadeFile>,
    /// For a relabel, retract or reapply: a re-made answer whose episode now walks
    /// elsewhere is not learned from with the verdict given on the old walk; it waits to be
    /// judged again ([`EpisodeRecord::stale`]). Events logged before this rule (issue 37)
    /// kept the old verdicts, and re-execute as they were made.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub judge_again: bool,
}

/// A verdict given on a walk the episode no longer takes: a change of an earlier answer
/// rebuilt the learner, and the episode rolled out again went elsewhere. Kept to show (the
/// judge-again queue says what was said), never learned from; `walk` is the digest of the
/// walk it was given on ([`walk_digest`]), so a later change that brings that walk back
/// applies it again.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct StaleVerdict {
    pub feedback: Feedback,
    pub walk: String,
}

/// A file of re-made answers ([`Event::remade`]): its path in the session's directory,
/// how many answers it holds, and the digest of its bytes.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct RemadeFile {
    pub file: String,
    pub answers: usize,
    pub digest: String,
}

/// One person's answer to an episode several are asked about.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Vote {
    /// `None`: a skip.
    pub feedback: Option<Feedback>,
    /// Who said it (in an answer's `votes`; a vote event has its own `annotator`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub annotator: Option<String>,
    /// A skip with a reason: the `unsure` answer.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub unsure: Option<UnsureReason>,
    /// What its person wrote beside it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub comment: Option<String>,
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
    /// The graph policy's decisions: the path index where it was made (its options were
    /// the map's frontier there, [`crate::policy::graph`]). Absent for the local policy,
    /// whose decision `t` is made at path index `t`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub at: Option<usize>,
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
    /// The scale the annotator's weight gave the update ([`crate::learn::team`]), when it
    /// was not 1 (0: not applied, the annotator quarantined or not trusted).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub weight: Option<f32>,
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
    /// Kept in the log, not applied: its annotator's answers are retracted.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub withheld: bool,
    /// Its annotator was vouched for (`session reapply`): applied at full weight, not weighed
    /// on gold, never quarantined.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub trusted: bool,
    /// A gold episode: its outcome known, the answer scored against it.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub gold: bool,
    /// The first answer after a resume ([`Command::Resume`]): the learner resumed before it.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub resumed: bool,
    /// With `--overlap K`: the K answers merged into `feedback`, in the order given.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub votes: Vec<Vote>,
    /// A skip with a reason: the `unsure` answer (absent in logs from before it existed).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub unsure: Option<UnsureReason>,
    /// What the annotator wrote beside the answer ([`validate_comment`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub comment: Option<String>,
    /// Waiting to be judged again: learned from as a skip, with the verdict given on the
    /// walk it no longer takes ([`StaleVerdict`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stale: Option<StaleVerdict>,
}

impl EpisodeRecord {
    /// The digest of what a person judges of this episode: where it went and what it
    /// grounded ([`walk_digest`]).
    pub fn walk(&self) -> String {
        walk_digest(&self.trajectory, self.predicted_object.as_deref())
    }
}

/// Digest of a walk as a person sees it: the viewpoints with their headings and
/// elevations, and the object grounded at the end. Unlike the trajectory digest it leaves
/// out the policy's distributions, which any change of the learner moves: the same walk
/// under other weights is the same walk to the person who judged it.
pub fn walk_digest(trajectory: &Trajectory, object: Option<&str>) -> String {
    let mut bytes = Vec::new();
    for p in &trajectory.trajectory {
        bytes.extend_from_slice(p.0.as_bytes());
        bytes.extend_from_slice(&p.1.to_le_bytes());
        bytes.extend_from_slice(&p.2.to_le_bytes());
    }
    // The object with its length, so no walk's bytes run into another's.
    match object {
        Some(o) => {
            bytes.extend_from_slice(&(o.len() as u64).to_le_bytes());
            bytes.extend_from_slice(o.as_bytes());
        }
        None => bytes.extend_from_slice(&u64::MAX.to_le_bytes()),
    }
    digest_bytes(bytes)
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

/// Digest of what a rollout did and how the policy saw it: the trajectory, the options taken
/// with their full distributions, the grounded object.
pub(super) fn trajectory_digest(rollout: &Rollout, steps: &[StepRecord]) -> String {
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

pub(super) fn step_records(rollout: &Rollout, tape: &Tape<f32>) -> Vec<StepRecord> {
    rollout
        .actions
        .iter()
        .enumerate()
        .map(|(t, &action)| StepRecord {
            action,
            probs: tape.step_probs(t).to_vec(),
            entropy: rollout.entropies[t],
            at: (rollout.kind == PolicyKind::Graph).then(|| rollout.decisions[t]),
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unsure_reasons_read_back_from_their_words_and_their_labels() {
        for r in UnsureReason::ALL {
            assert_eq!(UnsureReason::parse(r.word()), Some(r));
            assert_eq!(UnsureReason::parse(r.label()), Some(r));
            let json = serde_json::to_string(&r).unwrap();
            assert_eq!(json, format!("\"{}\"", r.word()));
        }
        assert_eq!(
            UnsureReason::parse("Can\u{2019}t-Tell"),
            Some(UnsureReason::CantTell)
        );
        assert_eq!(UnsureReason::parse("tired"), None);
    }

    #[test]
    fn a_comment_is_one_bounded_line() {
        assert_eq!(validate_comment(None).unwrap(), None);
        assert_eq!(validate_comment(Some(" \t ")).unwrap(), None);
        assert_eq!(
            validate_comment(Some(" ok ")).unwrap().as_deref(),
            Some("ok")
        );
        let at_bound = "ü".repeat(MAX_COMMENT_CHARS);
        assert_eq!(validate_comment(Some(&at_bound)).unwrap(), Some(at_bound));
        let long = "a".repeat(MAX_COMMENT_CHARS + 1);
        for bad in [long.as_str(), "a\rb", "a\u{200B}b"] {
            assert!(matches!(
                validate_comment(Some(bad)),
                Err(SessionError::BadComment(_))
            ));
        }
    }
}
