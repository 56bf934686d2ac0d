//! Several people on one episode: their votes, the label merged from them, who is trusted
//! or retracted, and resuming the updates the plasticity alarm froze.

use super::*;

impl Session {
    /// One person's answer to pending episode `p` of an overlap session, logged as a vote;
    /// the episode stays pending (its seq moved on) for the others.
    pub(super) fn vote(
        &mut self,
        mut p: Pending,
        vote: Vote,
        annotator: Option<String>,
        client: Option<String>,
    ) -> Result<usize, SessionError> {
        let event = Event {
            annotator,
            // The event names its annotator; the vote need not again.
            vote: Some(Vote {
                annotator: None,
                ..vote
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

    /// The votes given to the pending episode so far (the votes at the log's end, less any
    /// undone), each with its annotator, oldest first.
    pub fn pending_votes(&self) -> Vec<Vote> {
        self.pending_vote_events()
            .into_iter()
            .map(|e| Vote {
                annotator: e.annotator.clone(),
                ..e.vote.clone().unwrap_or(Vote {
                    feedback: None,
                    annotator: None,
                    unsure: None,
                    comment: None,
                })
            })
            .collect()
    }

    /// The events of [`Session::pending_votes`].
    pub(super) fn pending_vote_events(&self) -> Vec<&Event> {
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
    pub(super) fn merged(&self, p: &Pending, votes: &[Vote]) -> Option<Feedback> {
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
    pub(super) fn resume(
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

    /// Whether the last event is a resume no answer has taken up yet.
    pub(super) fn resume_pending(&self) -> bool {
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
    pub(super) fn latest_answer_of(&self, annotator: &str) -> Option<&Event> {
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
}
