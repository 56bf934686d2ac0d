//! Making a new session: every setting checked and the world, learner and policy loaded
//! before anything is written; then its files, session.json last, in a locked directory
//! beside the sessions that is renamed into place ([`super::making`]); on any failure,
//! nothing left behind and the name still free.

use std::path::Path;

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
        // Built aside and renamed into place: a creation cut short leaves no half-made
        // directory under the name (see [`super::making`]).
        let aside = super::making::Aside::new(dir)?;
        Session::write_new(
            &aside.dir, new, name, learner, &model, &params, &meta, external, episodes,
        )?;
        let lock = aside.finish(dir)?;
        let mut session = Session::open_with(dir, settle_limit, Some(lock))?;
        // The first episodes are always asked (the asker's warm-up), but the rule is the
        // session's to apply (opening settles what is owed), not this function's to assume.
        session.warnings.append(&mut session.resume.warnings);
        Ok(session)
    }

    /// The files of a new session, in `dir` (aside, locked): the policy copy, the results
    /// file's copy, an empty log, and session.json last (it is what makes the directory a
    /// session).
    #[allow(clippy::too_many_arguments)]
    fn write_new(
        dir: &Path,
        new: &NewSession,
        name: String,
        learner: LearnerConfig,
        model: &Model,
        params: &[f32],
        meta: &checkpoint::CheckpointMeta,
        external: Option<(Vec<u8>, Vec<ResultEntry>)>,
        episodes: usize,
    ) -> Result<(), SessionError> {
        let copy = dir.join(store::POLICY_FILE);
        checkpoint::save(&copy, model, params, meta)?;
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
        let log = dir.join(EVENTS_FILE);
        let f = std::fs::File::create(&log).map_err(store::io(&log))?;
        f.sync_all().map_err(store::io(&log))?;
        store::write_config(dir, &config)
    }
}
