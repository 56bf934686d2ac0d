//! Which answers are in effect: the log read as a stack (an answer pushes, an undo pops, a
//! relabel or a revert puts a new stack), checked as it is read.

use std::path::Path;

use super::{Action, Event, SessionError};

/// Where an answer in effect is: a logged answer event (`redo: None`), or answer `k` a
/// relabel event re-made.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Slot {
    pub event: usize,
    pub redo: Option<usize>,
}

impl Slot {
    pub fn of(self, events: &[Event]) -> &Event {
        match self.redo {
            None => &events[self.event],
            Some(k) => &events[self.event].redo[k],
        }
    }
}

/// Whether event `seq` (1-based) of `events` is a `what`.
pub(super) fn is_action(events: &[Event], seq: u64, what: Action) -> bool {
    (seq as usize)
        .checked_sub(1)
        .and_then(|k| events.get(k))
        .is_some_and(|e| e.action == what)
}

/// The events in effect: indices (into `events`) of the answers not undone, in order. Checks
/// the log's structure: each answer is for the next stream position, each undo reverts the
/// last answer in effect.
pub fn effective(events: &[Event], path: &Path) -> Result<Vec<Slot>, SessionError> {
    let mut stack: Vec<Slot> = Vec::new();
    for (i, e) in events.iter().enumerate() {
        let corrupt = |reason: String| SessionError::Corrupt {
            path: path.to_path_buf(),
            line: i + 1,
            reason,
        };
        let at = |d: usize| stack[d].of(events);
        match e.action {
            Action::Undo
                if e.undone
                    .is_some_and(|u| is_action(&events[..i], u, Action::Vote)) => {}
            Action::Undo
                if e.undone
                    .is_some_and(|u| is_action(&events[..i], u, Action::Revert)) =>
            {
                // An undo of a revert: the answers in effect just before it, again. Only the
                // predictor's answers may come between.
                let r = e.undone.unwrap_or(0) as usize;
                if !events[r..i].iter().all(Event::is_auto) {
                    return Err(corrupt(format!(
                        "undo of the revert at event {r}, but people answered after it"
                    )));
                }
                stack = effective(&events[..r - 1], path)?;
            }
            Action::Revert => {
                let to = e.undone.unwrap_or(u64::MAX);
                if to > i as u64 {
                    return Err(corrupt(format!(
                        "revert to event {to}, which is not before it"
                    )));
                }
                stack = effective(&events[..to as usize], path)?;
            }
            Action::Undo => {
                // An undo reverts a person's answer and the predictor's answers after it.
                let mut depth = stack.len();
                while depth > 0 && at(depth - 1).is_auto() && Some(at(depth - 1).seq) != e.undone {
                    depth -= 1;
                }
                let top = depth
                    .checked_sub(1)
                    .map(|d| at(d).seq)
                    .ok_or_else(|| corrupt("undo with no answer in effect".into()))?;
                if e.undone != Some(top) {
                    return Err(corrupt(format!(
                        "undo reverts event {:?}, but the last answer in effect is event {top}",
                        e.undone
                    )));
                }
                stack.truncate(depth - 1);
            }
            // A resume changes no answer (the next answer records it), nor does a vote or the
            // undo of one (the K-th vote's answer holds them all).
            Action::Resume | Action::Vote => {}
            Action::Relabel | Action::Retract | Action::Reapply => {
                let d = (0..stack.len())
                    .find(|&d| Some(at(d).seq) == e.undone && !at(d).is_auto())
                    .ok_or_else(|| {
                        corrupt(format!(
                            "relabel changes event {:?}, which is no person's answer in effect",
                            e.undone
                        ))
                    })?;
                if e.redo.len() != stack.len() - d {
                    return Err(corrupt(format!(
                        "relabel re-makes {} answers, but {} were in effect from event {:?} on",
                        e.redo.len(),
                        stack.len() - d,
                        e.undone
                    )));
                }
                for (k, r) in e.redo.iter().enumerate() {
                    let old = at(d + k);
                    let ok = r.seq == old.seq
                        && r.index == old.index
                        && r.is_answer()
                        && r.is_auto() == old.is_auto()
                        && r.record
                            .as_ref()
                            .is_some_and(|x| x.feedback == r.action.feedback());
                    if !ok {
                        return Err(corrupt(format!(
                            "relabel's answer {} does not stand for event {}",
                            k + 1,
                            old.seq
                        )));
                    }
                }
                stack.truncate(d);
                stack.extend((0..e.redo.len()).map(|k| Slot {
                    event: i,
                    redo: Some(k),
                }));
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
                stack.push(Slot {
                    event: i,
                    redo: None,
                });
            }
        }
    }
    Ok(stack)
}
