//! Scripts: a session driven from a file of decisions, one per line — the form tests and
//! batch labelling use.
//!
//! ```text
//! # comments and blank lines are ignored
//! success          # also: s, y, yes
//! fail             # also: f, n, no
//! skip             # also: k
//! unsure           # a skip with a reason: can't tell (also: ?)
//! unsure:broken_episode  # or another reason: cant_tell, broken_episode,
//!                        # unclear_instruction, other
//! undo             # also: u
//! gt               # answer with the ground truth (a simulated perfect annotator)
//! success ana      # an optional second word names the annotator
//! ```
//!
//! Line `i` of the decisions stands for event `i` of the log not logged by the predictor
//! (the episodes a session with `--budget` or `--query` does not ask about are answered by
//! the session itself, see [`Command::Auto`]), so running a script on a session that
//! already has events checks that they agree with its first lines and goes on from there: a
//! script interrupted at any point (even by `kill -9`) is finished by running it again.

use std::path::Path;

use super::{Action, Command, Event, Session, SessionError, UnsureReason};
use crate::oracle::{Feedback, Verdict};

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Decision {
    Success,
    Fail,
    Skip,
    /// A skip with a reason.
    Unsure(UnsureReason),
    Undo,
    /// The pending episode's ground truth.
    Truth,
}

impl Decision {
    /// Whether a logged event could have come from this decision.
    pub fn matches(self, event: &Event) -> bool {
        let action = event.action;
        match self {
            Decision::Truth => matches!(action, Action::Success | Action::Fail),
            Decision::Success => action == Action::Success,
            Decision::Fail => action == Action::Fail,
            Decision::Skip => action == Action::Skip && event.unsure().is_none(),
            Decision::Unsure(r) => action == Action::Skip && event.unsure() == Some(r),
            Decision::Undo => action == Action::Undo,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ScriptLine {
    /// 1-based line number in the file.
    pub line: usize,
    pub decision: Decision,
    pub annotator: Option<String>,
}

pub fn parse_script(text: &str, path: &Path) -> Result<Vec<ScriptLine>, SessionError> {
    let mut out = Vec::new();
    for (i, raw) in text.lines().enumerate() {
        let content = raw.split('#').next().unwrap_or_default().trim();
        if content.is_empty() {
            continue;
        }
        let mut words = content.split_whitespace();
        let word = words.next().unwrap_or_default();
        let (head, reason) = word.split_once(':').unwrap_or((word, ""));
        let bad = |reason: String| SessionError::Script {
            path: path.to_path_buf(),
            line: i + 1,
            reason,
        };
        let decision = match (head.to_ascii_lowercase().as_str(), reason) {
            ("unsure" | "?", "") => Some(Decision::Unsure(UnsureReason::CantTell)),
            ("unsure" | "?", r) => Some(Decision::Unsure(UnsureReason::parse(r).ok_or_else(
                || {
                    bad(format!(
                        "unknown reason `{r}` for unsure (expected {})",
                        UnsureReason::words()
                    ))
                },
            )?)),
            (_, r) if !r.is_empty() => None,
            ("success" | "s" | "y" | "yes", _) => Some(Decision::Success),
            ("fail" | "f" | "n" | "no", _) => Some(Decision::Fail),
            ("skip" | "k", _) => Some(Decision::Skip),
            ("undo" | "u", _) => Some(Decision::Undo),
            ("gt" | "truth", _) => Some(Decision::Truth),
            _ => None,
        };
        let Some(decision) = decision else {
            return Err(bad(format!(
                "unknown decision `{word}` (expected success, fail, skip, unsure, undo or gt)"
            )));
        };
        let annotator = words.next().map(str::to_string);
        if let Some(a) = &annotator
            && let Err(e) = super::validate_label("annotator", a)
        {
            return Err(SessionError::Script {
                path: path.to_path_buf(),
                line: i + 1,
                reason: e.to_string(),
            });
        }
        if let Some(extra) = words.next() {
            return Err(SessionError::Script {
                path: path.to_path_buf(),
                line: i + 1,
                reason: format!("unexpected `{extra}` (a decision and an annotator at most)"),
            });
        }
        out.push(ScriptLine {
            line: i + 1,
            decision,
            annotator,
        });
    }
    Ok(out)
}

pub fn read_script(path: &Path) -> Result<Vec<ScriptLine>, SessionError> {
    let text = std::fs::read_to_string(path).map_err(super::store::io(path))?;
    parse_script(&text, path)
}

impl Session {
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
                    comment: None,
                }
            }
            Decision::Skip | Decision::Unsure(_) => Command::Skip {
                episode: episode()?,
                annotator,
                unsure: match decision {
                    Decision::Unsure(r) => Some(r),
                    _ => None,
                },
                comment: None,
            },
            Decision::Undo => Command::Undo {
                seq: self.next_seq(),
                annotator,
            },
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_decisions_annotators_and_comments_and_names_bad_lines() {
        let p = Path::new("s.txt");
        let lines = parse_script("# head\nsuccess\n\n f  ana # x\nK\nundo\ngt\n", p).unwrap();
        let d: Vec<Decision> = lines.iter().map(|l| l.decision).collect();
        assert_eq!(
            d,
            [
                Decision::Success,
                Decision::Fail,
                Decision::Skip,
                Decision::Undo,
                Decision::Truth
            ]
        );
        assert_eq!(lines[1].line, 4);
        assert_eq!(lines[1].annotator.as_deref(), Some("ana"));
        let err = parse_script("success\nmaybe\n", p).unwrap_err().to_string();
        assert!(
            err.starts_with("s.txt:2:") && err.contains("maybe"),
            "{err}"
        );
        assert!(parse_script("s a b\n", p).is_err());
    }

    #[test]
    fn unsure_takes_a_reason_after_a_colon_and_names_a_wrong_one() {
        let p = Path::new("s.txt");
        let lines = parse_script("unsure\n?:broken-episode ana\nunsure:other\n", p).unwrap();
        let d: Vec<Decision> = lines.iter().map(|l| l.decision).collect();
        assert_eq!(
            d,
            [
                Decision::Unsure(UnsureReason::CantTell),
                Decision::Unsure(UnsureReason::BrokenEpisode),
                Decision::Unsure(UnsureReason::Other),
            ]
        );
        assert_eq!(lines[1].annotator.as_deref(), Some("ana"));
        let err = parse_script("success\nunsure:bored\n", p)
            .unwrap_err()
            .to_string();
        assert!(
            err.starts_with("s.txt:2:") && err.contains("bored") && err.contains("cant_tell"),
            "{err}"
        );
        // A reason belongs to unsure only.
        assert!(parse_script("skip:cant_tell\n", p).is_err());
    }
}
