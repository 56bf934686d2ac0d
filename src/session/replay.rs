//! Re-executing a session's log from its initial policy, in memory, checking every digest.

use std::path::Path;
use std::sync::Arc;
use std::time::Instant;

use serde::Serialize;

use super::event::{step_records, trajectory_digest};
use super::files::load_parts;
use super::{Action, Command, EVENTS_FILE, Event, Session, SessionError, effective, store};
use crate::learn::online::Label;
use crate::oracle::Verdict;
use crate::policy::checkpoint::digest;
use crate::world::World;

/// Called by [`replay`] with each logged event once it has re-executed (for a recording).
pub type EventObserver<'a> = &'a mut dyn FnMut(&World, &Event);

/// What [`replay`] checked.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ReplayReport {
    pub session: String,
    pub events: usize,
    pub answers: usize,
    pub undos: usize,
    /// Earlier answers changed ([`Command::Relabel`]).
    pub relabels: usize,
    /// Reverts, retracts and reapplies ([`Command::Revert`], [`Command::Retract`],
    /// [`Command::Reapply`]).
    pub rewinds: usize,
    /// Votes on episodes several people answered (`--overlap K`).
    pub votes: usize,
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
    let (mut answers, mut undos, mut relabels, mut rewinds, mut votes) = (0, 0, 0, 0, 0);
    for (i, logged) in log.events.iter().enumerate() {
        let divergence = |what: String| SessionError::Divergence {
            path: path.clone(),
            line: i + 1,
            seq: logged.seq,
            what,
        };
        if logged.action == Action::Undo {
            undos += 1;
        } else if logged.action == Action::Relabel {
            relabels += 1;
        } else if logged.action == Action::Vote {
            votes += 1;
        } else if !logged.is_answer() {
            rewinds += 1;
        } else {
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
        }
        let command = Command::again(logged, s.pending.as_ref().map(|p| &p.episode))
            .ok_or_else(|| divergence("an answer after the stream's end".into()))?;
        // A remake logged before the judge-again rule re-executes under the rule it was made by.
        s.legacy_remake = logged.is_remake() && !logged.judge_again;
        // One event at a time: the predictor's answers are in the log as their own lines.
        let at = s
            .step(command, logged.client.clone())
            .map_err(|e| divergence(e.to_string()))?;
        let event = &s.events[at];
        if event.params_digest != logged.params_digest {
            return Err(divergence(format!(
                "parameter digest {} after the event, the log has {}",
                event.params_digest, logged.params_digest
            )));
        }
        // A relabel's answers, each as the log has them.
        for (k, (made, had)) in event.redo.iter().zip(&logged.redo).enumerate() {
            let digests = |e: &Event| {
                (
                    e.record.as_ref().map(|r| r.trajectory_digest.clone()),
                    e.params_digest.clone(),
                )
            };
            if digests(made) != digests(had) {
                return Err(divergence(format!(
                    "the {:?} event's answer {} (event {}) came out differently from the log's",
                    logged.action,
                    k + 1,
                    had.seq
                )));
            }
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
        relabels,
        rewinds,
        votes,
        final_params_digest: s.params_digest(),
        seconds: t0.elapsed().as_secs_f64(),
        warnings,
    })
}

/// Restoring the state a log describes: from a checkpoint or a recent snapshot, then the
/// answers after it re-executed and checked (opening, undo).
impl Session {
    /// Sets the learner's state to the one after the first `depth` answers in effect, from
    /// the best source: a recent snapshot, the newest valid checkpoint, or the initial state,
    /// re-executing (and checking) the answers after it. Returns the checkpoint used and the
    /// number re-executed.
    pub(super) fn rebuild(&mut self, depth: usize) -> Result<(Option<u64>, usize), SessionError> {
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

    /// Applies the logged answer at `slot` again, checking its trajectory and parameters.
    fn reexecute(&mut self, slot: super::Slot) -> Result<(), SessionError> {
        let e = slot.of(&self.events);
        let divergence = |what: String| SessionError::Divergence {
            path: self.dir.join(EVENTS_FILE),
            line: slot.event + 1,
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
        let judged = self.online.judge(
            &world,
            split,
            task,
            &played.rollout,
            self.stream.len() - r.index,
        );
        let label = match (e.is_auto(), r.withheld, r.trusted) {
            (true, _, _) => Label::NotAsked,
            (false, true, _) => Label::Withheld(r.feedback),
            (false, false, true) => Label::Trusted(r.feedback),
            (false, false, false) => Label::Asked(r.feedback),
        };
        // As the answer did; the base policy's outcome is the log's (it never depends on the
        // learner).
        Session::teach(
            &mut self.online,
            &world,
            split,
            super::Logged {
                task,
                index: r.index,
                rollout: &played.rollout,
                judged: &judged,
                label,
                truth: Verdict::of(&played.score),
                base: r.truth.as_ref().map(|t| Verdict::of(&t.base).success),
                annotator: e.annotator.as_deref(),
                votes: &r.votes,
                resumed: r.resumed,
            },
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
}
