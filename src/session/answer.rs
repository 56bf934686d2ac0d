//! Answering the pending episode: a person's label or skip, the predictor's own answer,
//! the update it teaches, and the event that records both.

use super::*;

/// Who gave an answer and how, as its event records it.
pub(super) struct Given {
    pub(super) annotator: Option<String>,
    pub(super) revealed_goal: bool,
    pub(super) client: Option<String>,
    /// The first answer after a resume.
    pub(super) resumed: bool,
    /// The votes a merged label came from (`--overlap K`).
    pub(super) votes: Vec<Vote>,
    /// The person's reason and comment, kept in the answer's record.
    pub(super) note: Note,
}

/// What a person said beside an answer: why they were unsure (a skip with a reason) and a
/// comment. It never reaches the learner.
#[derive(Debug, Clone, Default, PartialEq)]
pub(super) struct Note {
    pub(super) unsure: Option<UnsureReason>,
    pub(super) comment: Option<String>,
}

impl Note {
    /// The note a command carries, its comment checked ([`validate_comment`]).
    pub(super) fn checked(
        unsure: Option<UnsureReason>,
        comment: Option<String>,
    ) -> Result<Note, SessionError> {
        Ok(Note {
            unsure,
            comment: validate_comment(comment.as_deref())?,
        })
    }

    /// The note an answer's record keeps (what a re-made answer is given again).
    pub(super) fn of(record: Option<&EpisodeRecord>) -> Note {
        record.map_or_else(Note::default, |r| Note {
            unsure: r.unsure,
            comment: r.comment.clone(),
        })
    }
}

/// One answer as the session knows it (its annotator, its votes), for [`Session::teach`].
pub(super) struct Logged<'a> {
    pub(super) task: TaskRef,
    pub(super) index: usize,
    pub(super) rollout: &'a Rollout,
    pub(super) judged: &'a Judged,
    pub(super) label: Label,
    pub(super) truth: Verdict,
    /// The base policy's success on the episode, when known (the alarm compares with it).
    pub(super) base: Option<bool>,
    pub(super) annotator: Option<&'a str>,
    /// The votes a merged label came from.
    pub(super) votes: &'a [Vote],
    /// The first answer after a resume.
    pub(super) resumed: bool,
}

impl Session {
    pub(super) fn answer(
        &mut self,
        episode: EpisodeRef,
        label: Label,
        annotator: Option<String>,
        revealed_goal: bool,
        client: Option<String>,
        note: Note,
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
            let vote = Vote {
                feedback,
                annotator: Some(who),
                unsure: note.unsure,
                comment: note.comment.clone(),
            };
            if given.len() + 1 < k {
                return self.vote(p, vote, annotator, client);
            }
            votes = given;
            votes.push(vote);
            label = Label::Asked(self.merged(&p, &votes));
        }
        let before = self.online.snapshot();
        let resumed = self.resume_pending();
        // A merged label's notes are its votes'.
        let note = match votes.is_empty() {
            true => note,
            false => Note::default(),
        };
        let given = Given {
            annotator,
            revealed_goal,
            client,
            resumed,
            votes,
            note,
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
    /// the log applies it again: one call to [`Online::teach`], which owns the order (a
    /// pending resume, the label, the voters of a merged label, the gold outcome for the
    /// alarm). A merged label is weighed as the merge's, not its last voter's.
    pub(super) fn teach(
        online: &mut Online,
        world: &World,
        split: Split,
        l: Logged<'_>,
    ) -> Learned {
        let by = match l.votes.is_empty() {
            true => l.annotator,
            false => Some(MERGED),
        };
        let votes: Vec<(&str, Feedback)> = l
            .votes
            .iter()
            .filter_map(|v| Some((v.annotator.as_deref()?, v.feedback?)))
            .collect();
        // An external session's learner is `none` (see `create`): it changes nothing.
        let lesson = Lesson {
            base: l.base,
            by,
            votes: &votes,
            resumed: l.resumed,
            ..Lesson::new(l.task, l.index, l.rollout, l.judged, l.label, l.truth)
        };
        online.teach(world, split, lesson).learned
    }

    /// Applies `label` to pending episode `p` (the learner updates) and returns the event
    /// that records it, not yet logged: `answer` logs it, `relabel` gathers many.
    pub(super) fn learned(&mut self, p: &Pending, label: Label, given: Given) -> Event {
        let Given {
            annotator,
            revealed_goal,
            client,
            resumed,
            votes,
            note,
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
            Logged {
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
            stale: None,
            // A reason says why there is no label: never beside one.
            unsure: note.unsure.filter(|_| feedback.is_none()),
            comment: note.comment,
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
            remade: None,
            judge_again: false,
        }
    }
}
