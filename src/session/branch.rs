//! A new session from any point of another, exact: the engine of issue 24's `session branch
//! SRC --at EVENT NEW`, whose command comes with `revert`, `retract` and `reapply`. The CLI
//! offers the four; the web summary offers branch and revert.

use std::io::Write;
use std::path::Path;

use super::config::BranchRecord;
use super::{
    EVENTS_FILE, Session, SessionError, SessionFiles, TRAJECTORIES_FILE, effective, iso8601,
    now_ms, store,
};
use crate::policy::checkpoint;

impl Session {
    /// A new session at `dir` whose log is the first `at` events of the session at `src`,
    /// byte for byte, with that session's own files (its policy copy, an external results
    /// file): opened by re-executing them and checking every digest, so its state is the one
    /// replaying those events gives. session.json records where it came from
    /// ([`super::SessionConfig::branched_from`]). The source is only read (it may be open
    /// elsewhere); a failure leaves nothing at `dir`.
    pub fn branch(src: &Path, at: usize, dir: &Path) -> Result<Session, SessionError> {
        let files = SessionFiles::read(src)?;
        if at > files.events.len() {
            // The session's name, not where it lives: a server's client is told this too.
            return Err(SessionError::BadSetting(format!(
                "--at {at}: session `{}` has {} events",
                files.config.name,
                files.events.len()
            )));
        }
        // The prefix must stand on its own (an undo names an answer before it).
        effective(&files.events[..at], &src.join(EVENTS_FILE))?;
        let name = super::config::name_of_dir(dir)?;
        if dir.join(super::CONFIG_FILE).exists() {
            return Err(SessionError::Exists(dir.to_path_buf()));
        }
        // Built aside and renamed into place, as a creation is (see [`super::making`]).
        let aside = super::making::Aside::new(dir)?;
        write_branch(src, &files, at, &aside.dir, name)?;
        let lock = aside.finish(dir)?;
        Session::open_with(dir, None, Some(lock))
    }
}

/// The branch's files in `dir` (aside, locked): the source's copies, the log's first `at`
/// lines, session.json last.
fn write_branch(
    src: &Path,
    files: &SessionFiles,
    at: usize,
    dir: &Path,
    name: String,
) -> Result<(), SessionError> {
    let policy = Path::new(store::POLICY_FILE);
    let mut copies = vec![policy.to_path_buf(), checkpoint::meta_path(policy)];
    if files.config.external.is_some() {
        copies.push(TRAJECTORIES_FILE.into());
    }
    for f in copies {
        let (from, to) = (src.join(&f), dir.join(&f));
        if from.exists() {
            let bytes = std::fs::read(&from).map_err(store::io(&from))?;
            checkpoint::write_atomic(&to, &bytes)?;
        }
    }
    let log = src.join(EVENTS_FILE);
    let text = std::fs::read(&log).map_err(store::io(&log))?;
    // The first `at` lines, newlines included (read above: they parse as events).
    let end = text
        .iter()
        .enumerate()
        .filter(|(_, b)| **b == b'\n')
        .take(at)
        .last()
        .map_or(0, |(i, _)| i + 1);
    // The re-made answers the prefix's relabels keep beside the log (`remade/SEQ.jsonl`).
    let remade = src.join(store::REMADE_DIR);
    if remade.is_dir() {
        let to = dir.join(store::REMADE_DIR);
        std::fs::create_dir_all(&to).map_err(store::io(&to))?;
        for e in files.events[..at].iter().filter(|e| e.redo.len() > 1) {
            let name = format!("{}.jsonl", e.seq);
            let from = remade.join(&name);
            if from.exists() {
                let bytes = std::fs::read(&from).map_err(store::io(&from))?;
                checkpoint::write_atomic(&to.join(&name), &bytes)?;
            }
        }
    }
    let path = dir.join(EVENTS_FILE);
    let mut f = std::fs::File::create(&path).map_err(store::io(&path))?;
    f.write_all(&text[..end]).map_err(store::io(&path))?;
    f.sync_all().map_err(store::io(&path))?;
    let created_ms = now_ms();
    let config = super::SessionConfig {
        name,
        created_ms,
        created: iso8601(created_ms),
        branched_from: Some(BranchRecord {
            session: files.config.name.clone(),
            at,
        }),
        ..files.config.clone()
    };
    store::write_config(dir, &config)
}
