//! Going back: undo, changing an earlier answer (relabel), withholding and re-applying an
//! annotator (retract, reapply), and reverting to an earlier event, each one logged event
//! that leaves the learner exactly as the answers in effect make it.

use super::*;

/// What [`Session::remake`] changes while making the answers in effect again.
pub(super) enum Change {
    /// The first answer, to this.
    Relabel(Option<Feedback>),
    /// This annotator's answers, withheld.
    Retract(String),
    /// This annotator's answers, applied again.
    Reapply(String),
}

impl Session {
    /// [`Command::Relabel`]: answer `target` anew with `feedback`, then every later answer
    /// again as given, from the state before `target`; one logged event holds them all.
    ///
    /// Later episodes are rolled out again with the rebuilt learner, so one may walk
    /// differently from what its answerer saw; their labels are kept (what the paper's
    /// learner would have been given had the answer been right from the start). Who answered
    /// each stays: a person's label is applied to its episode even if the query rule would
    /// now not ask, and the predictor answers its own again.
    pub(super) fn relabel(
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
    pub(super) fn retract(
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
    pub(super) fn remake(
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
    pub(super) fn redo_from(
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
        let judge_again = !self.legacy_remake;
        self.events.push(Event {
            annotator: annotator.clone(),
            undone: Some(first.seq),
            subject,
            client: client.clone(),
            judge_again,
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
                note: Note::of(o.record.as_deref()),
            };
            let mut e = match (k, o.is_auto(), change) {
                // A new answer: the old one's reason and comment were about that one.
                (0, _, Change::Relabel(feedback)) => {
                    let by = Given {
                        annotator: annotator.clone(),
                        client: client.clone(),
                        votes: Vec::new(),
                        note: Note::default(),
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
                    // A withheld answer is not learned from whatever it walks.
                    let verdict = match judge_again && !withheld {
                        true => verdict_now(o, &p, &self.world, self.config.split),
                        false => Ok(given),
                    };
                    match verdict {
                        Ok(given) => {
                            let label = match (withheld, trusted) {
                                (true, _) => Label::Withheld(given),
                                (false, true) => Label::Trusted(given),
                                (false, false) => Label::Asked(given),
                            };
                            self.learned(&p, label, as_given)
                        }
                        // Learned from as a skip (the votes were on the old walk too).
                        Err(stale) => {
                            let by = Given {
                                votes: Vec::new(),
                                ..as_given
                            };
                            let mut e = self.learned(&p, Label::Asked(None), by);
                            if let Some(r) = e.record.as_mut() {
                                r.stale = Some(stale);
                            }
                            e
                        }
                    }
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

    /// The answers in effect waiting to be judged again ([`EpisodeRecord::stale`]), oldest
    /// first: what both front ends show before the next episode.
    pub fn judge_again(&self) -> Vec<&Event> {
        self.stack
            .iter()
            .map(|s| s.of(&self.events))
            .filter(|e| e.record.as_ref().is_some_and(|r| r.stale.is_some()))
            .collect()
    }

    /// [`Command::Revert`]: the answers in effect after event `to`, in effect again.
    pub(super) fn revert(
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
    pub(super) fn restack(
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

    /// The revert an undo now takes back: the last event, the predictor's answers aside, if
    /// it is a revert.
    pub fn undoable_revert(&self) -> Option<&Event> {
        self.events
            .iter()
            .rev()
            .find(|e| !e.is_auto())
            .filter(|e| e.action == Action::Revert)
    }

    /// Whose answer `command` would take back or change, where that is someone's: an undo's
    /// (the last answer a person gave, or the revert it takes back), a relabel's target's.
    /// `None` for every other command, and for an undo of the issuer's own vote (it finds
    /// theirs by name). What a front end checks when a person may change only their own.
    pub fn changes_whose(&self, command: &Command) -> Option<String> {
        let owner = |e: &Event| e.annotator.clone().unwrap_or_else(|| UNNAMED.to_string());
        match command {
            Command::Undo { .. } => {
                if !self.pending_vote_events().is_empty() {
                    return None;
                }
                if let Some(r) = self.undoable_revert() {
                    return Some(owner(r));
                }
                self.stack
                    .iter()
                    .map(|s| s.of(&self.events))
                    .rfind(|e| !e.is_auto())
                    .map(owner)
            }
            Command::Relabel { target, .. } => self
                .stack
                .iter()
                .map(|s| s.of(&self.events))
                .find(|e| e.seq == *target && !e.is_auto())
                .map(owner),
            _ => None,
        }
    }

    /// An undo or a relabel names the state it was issued against by the next `seq`.
    pub(super) fn check_seq(&self, what: &'static str, seq: u64) -> Result<(), SessionError> {
        match seq == self.next_seq() {
            true => Ok(()),
            false => Err(SessionError::StaleUndo {
                what,
                next: self.next_seq(),
                got: seq,
            }),
        }
    }

    pub(super) fn undo(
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
}

/// The verdict that applies to answer `o` made again as pending episode `p`: the one given
/// (or, for an answer waiting to be judged again, the one given on its old walk) if `p`
/// walks where that verdict was given, else the verdict kept aside as stale. A skip has no
/// verdict to go stale.
fn verdict_now(
    o: &Event,
    p: &Pending,
    world: &World,
    split: Split,
) -> Result<Option<Feedback>, StaleVerdict> {
    let Some(r) = o.record.as_deref() else {
        return Ok(None);
    };
    let (feedback, walk) = match &r.stale {
        Some(s) => (s.feedback, s.walk.clone()),
        None => match r.feedback {
            Some(f) => (f, r.walk()),
            None => return Ok(None),
        },
    };
    let (_, scene) = world.episode(split, p.task);
    let object = p
        .rollout
        .predicted_object
        .map(|i| scene.objects[i].id.as_str());
    match walk_digest(&p.rollout.trajectory, object) == walk {
        true => Ok(Some(feedback)),
        false => Err(StaleVerdict { feedback, walk }),
    }
}
