//! Making a new session: every setting checked and the world, learner and policy loaded
//! before anything is written; then, under the session's lock, its files, session.json
//! last; and on any failure, nothing left behind.

use std::path::Path;
use std::sync::Arc;

use super::{
    CONFIG_FILE, EVENTS_FILE, ExternalRecord, MAX_CHECKPOINT_EVERY, NewSession, PolicyRecord,
    SCHEMA_VERSION, Session, SessionConfig, SessionError, TRAJECTORIES_FILE, iso8601, now_ms,
    store,
};
use crate::eval::{ResultEntry, parse_results};
use crate::learn::{LearnerConfig, Method};
use crate::policy::Model;
use crate::policy::checkpoint::{self, digest_bytes};
use crate::world::World;

/// What a session records of a file it copied in: its name, no directory, so session.json
/// names nothing of the machine it was made on (the copy and its digest say the rest).
fn file_name(path: &Path) -> String {
    path.file_name().map_or_else(
        || path.display().to_string(),
        |n| n.to_string_lossy().into_owned(),
    )
}

impl Session {
    /// Creates `dir` as a new session (copying the policy into it) and opens it.
    pub fn create(dir: &Path, new: &NewSession) -> Result<Session, SessionError> {
        Session::create_bounded(dir, new, None)
    }

    /// [`Session::create`], giving at most `settle_limit` of the predictor's answers owed
    /// (see [`Session::set_settle_limit`]).
    pub fn create_bounded(
        dir: &Path,
        new: &NewSession,
        settle_limit: Option<usize>,
    ) -> Result<Session, SessionError> {
        let name = super::config::name_of_dir(dir)?;
        if new.episodes == Some(0) {
            return Err(SessionError::BadSetting(
                "episodes must be at least 1".into(),
            ));
        }
        if !(1..=MAX_CHECKPOINT_EVERY).contains(&new.checkpoint_every) {
            return Err(SessionError::BadSetting(format!(
                "checkpoint_every must lie in 1..={MAX_CHECKPOINT_EVERY}, not {}",
                new.checkpoint_every
            )));
        }
        // A quick refusal before any work; the authoritative check is under the lock.
        if dir.join(CONFIG_FILE).exists() {
            return Err(SessionError::Exists(dir.to_path_buf()));
        }
        let world = World::shared(&new.world)?;
        let (learner, external) = match &new.trajectories {
            None => (new.learner.clone().check()?, None),
            Some(path) => {
                let bytes = std::fs::read(path).map_err(store::io(path))?;
                let text = String::from_utf8_lossy(&bytes);
                let entries = parse_results(&text, path, &world, new.split, false)?.entries;
                let learner = LearnerConfig {
                    method: Method::None,
                    ..new.learner.clone()
                };
                (learner.check()?, Some((bytes, entries)))
            }
        };
        let (model, params, meta) =
            checkpoint::load(&new.policy).map_err(SessionError::BadPolicy)?;
        let available = match &external {
            Some((_, entries)) => entries.len(),
            None => world.tasks(new.split).len(),
        };
        let episodes = new.episodes.unwrap_or(available).min(available);
        if let Some(parent) = dir.parent().filter(|p| !p.as_os_str().is_empty()) {
            std::fs::create_dir_all(parent).map_err(store::io(parent))?;
        }
        // Whether this call made the directory: only then may a failure remove it.
        let fresh = match std::fs::create_dir(dir) {
            Ok(()) => true,
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => false,
            Err(e) => return Err(store::io(dir)(e)),
        };
        // The lock first, then the check: of two creators of one name, exactly one gets on,
        // and the other touches nothing (the directory may be the winner's by now).
        // A second handle on the lock keeps it held through the clean-up below (the first
        // goes into the store, and with it on an error).
        let locked =
            store::lock(dir).and_then(|lock| Ok((lock.try_clone().map_err(store::io(dir))?, lock)));
        let (guard, lock) = match locked {
            Ok(l) => l,
            // Another creator holds it: the directory is theirs now, leave it alone.
            Err(e @ SessionError::Locked { .. }) => return Err(e),
            Err(e) => {
                // The lock file could not be written (a full disk): a directory this call
                // made goes again, rather than staying behind holding an empty `lock`.
                if fresh {
                    let _ = std::fs::remove_dir_all(dir);
                }
                return Err(e);
            }
        };
        if dir.join(CONFIG_FILE).exists() {
            return Err(SessionError::Exists(dir.to_path_buf()));
        }
        let written = Session::write_new(
            dir, new, name, lock, world, learner, model, params, meta, external, episodes,
        );
        if written.is_err() {
            // A failed create leaves nothing behind (a full disk, say): the directory if
            // this call made it, else the files it wrote.
            if fresh {
                let _ = std::fs::remove_dir_all(dir);
            } else {
                for f in [
                    store::POLICY_FILE.to_string(),
                    checkpoint::meta_path(Path::new(store::POLICY_FILE))
                        .display()
                        .to_string(),
                    TRAJECTORIES_FILE.to_string(),
                    EVENTS_FILE.to_string(),
                    CONFIG_FILE.to_string(),
                ] {
                    let _ = std::fs::remove_file(dir.join(f));
                }
            }
        }
        drop(guard);
        let mut session = written?;
        session.set_settle_limit(settle_limit);
        session.advance();
        // The first episodes are always asked (the asker's warm-up), but the rule is the
        // session's to apply, not this function's to assume.
        if let Err(e) = session.settle() {
            session
                .warnings
                .push(format!("the predictor's answer to the first episode: {e}"));
        }
        Ok(session)
    }

    /// The files of a new session, written under its lock: the policy copy, the results
    /// file's copy, an empty log, and session.json last (it is what makes the directory a
    /// session).
    #[allow(clippy::too_many_arguments)]
    fn write_new(
        dir: &Path,
        new: &NewSession,
        name: String,
        lock: std::fs::File,
        world: Arc<World>,
        learner: LearnerConfig,
        model: Model,
        params: Vec<f32>,
        meta: checkpoint::CheckpointMeta,
        external: Option<(Vec<u8>, Vec<ResultEntry>)>,
        episodes: usize,
    ) -> Result<Session, SessionError> {
        let copy = dir.join(store::POLICY_FILE);
        checkpoint::save(&copy, &model, &params, &meta)?;
        let external_record = match &external {
            Some((bytes, entries)) => {
                let file = dir.join(TRAJECTORIES_FILE);
                checkpoint::write_atomic(&file, bytes)?;
                Some(ExternalRecord {
                    source: new
                        .trajectories
                        .as_deref()
                        .map(file_name)
                        .unwrap_or_default(),
                    file: TRAJECTORIES_FILE.to_string(),
                    digest: digest_bytes(bytes.iter().copied()),
                    entries: entries.len(),
                })
            }
            None => None,
        };
        let created_ms = now_ms();
        let config = SessionConfig {
            schema_version: SCHEMA_VERSION,
            name,
            world: new.world.clone(),
            split: new.split,
            policy: PolicyRecord {
                source: file_name(&new.policy),
                file: store::POLICY_FILE.to_string(),
                digest: meta.param_digest.clone(),
            },
            learner,
            rollout: new.rollout,
            seed: new.seed,
            episodes,
            checkpoint_every: new.checkpoint_every,
            created_ms,
            created: iso8601(created_ms),
            external: external_record,
            show_truth: new.show_truth,
            branched_from: None,
        };
        // The log exists before session.json names the directory a session.
        let log = store::Log {
            events: Vec::new(),
            good_len: 0,
            torn: None,
        };
        let store = store::Store::open(dir, lock, &log)?;
        store::write_config(dir, &config)?;
        let entries = external.map(|(_, e)| e);
        Ok(Session::assemble(
            dir,
            config,
            world,
            model,
            params,
            entries,
            Some(store),
        ))
    }
}
