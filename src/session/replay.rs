//! Re-executing a session's log from its initial policy, in memory, checking every digest.

use std::path::Path;
use std::time::Instant;

use serde::Serialize;

use super::files::load_parts;
use super::{Action, Command, EVENTS_FILE, Event, Session, SessionError, effective, store};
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
        if logged.action == Action::Undo {
            undos += 1;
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
