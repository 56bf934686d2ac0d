//! Reading a session's files without opening it, and the parts (world, policy, results
//! file) a session is assembled from, each checked against the digest session.json records.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use super::{
    CONFIG_FILE, EVENTS_FILE, Event, SessionConfig, SessionError, Slot, Summary, effective, store,
};
use crate::eval::{ResultEntry, parse_results};
use crate::policy::Model;
use crate::policy::checkpoint::{self, digest_bytes};
use crate::world::World;

/// A session's files read without opening it (no lock, no re-execution): for listing,
/// showing and exporting, also while it is open elsewhere.
#[derive(Debug, Clone)]
pub struct SessionFiles {
    pub dir: PathBuf,
    pub config: SessionConfig,
    pub events: Vec<Event>,
    pub stack: Vec<Slot>,
    /// Bytes of a torn (or still being written) final line.
    pub torn: Option<usize>,
}

impl SessionFiles {
    pub fn read(dir: &Path) -> Result<SessionFiles, SessionError> {
        let config = store::read_config(dir)?;
        let log = store::read_log(dir)?;
        let stack = effective(&log.events, &dir.join(EVENTS_FILE))?;
        Ok(SessionFiles {
            dir: dir.to_path_buf(),
            config,
            events: log.events,
            stack,
            torn: log.torn.map(|t| t.len()),
        })
    }

    pub fn summary(&self) -> Summary {
        Summary::new(&self.config, &self.events, &self.stack)
    }

    /// The answers in effect as the history lists them.
    pub fn history(&self) -> Vec<super::HistoryEntry> {
        let mut tally = super::tally::Tally::default();
        tally.catch_up(&self.config, &self.events, &self.stack);
        tally.history().to_vec()
    }

    pub fn answers(&self) -> impl Iterator<Item = &Event> + '_ {
        self.stack.iter().map(|s| s.of(&self.events))
    }
}

/// The sessions under `root` (directories with a session.json), by name; not the hidden
/// ones (`.making-*`, a session being built aside, nor `.half-made-*`).
pub fn list(root: &Path) -> Result<Vec<Result<SessionFiles, SessionError>>, SessionError> {
    let rd = match std::fs::read_dir(root) {
        Ok(rd) => rd,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => return Err(store::io(root)(e)),
    };
    let mut dirs: Vec<PathBuf> = rd
        .filter_map(Result::ok)
        .filter(|e| !e.file_name().to_string_lossy().starts_with('.'))
        .map(|e| e.path())
        .filter(|p| p.join(CONFIG_FILE).exists())
        .collect();
    dirs.sort();
    Ok(dirs.iter().map(|d| SessionFiles::read(d)).collect())
}

pub(super) type Parts = (Arc<World>, Model, Vec<f32>, Option<Vec<ResultEntry>>);

/// Loads the world, the session's copy of the policy and, for an external session, its copy
/// of the results file, checking both copies' digests.
pub(super) fn load_parts(dir: &Path, config: &SessionConfig) -> Result<Parts, SessionError> {
    let world = World::shared(&config.world)?;
    let external = match &config.external {
        None => None,
        Some(x) => {
            let path = dir.join(&x.file);
            let bytes = std::fs::read(&path).map_err(store::io(&path))?;
            let d = digest_bytes(bytes.iter().copied());
            if d != x.digest {
                return Err(SessionError::BadFile {
                    path,
                    reason: format!(
                        "digest {d} does not match {} recorded in session.json",
                        x.digest
                    ),
                });
            }
            let text = String::from_utf8_lossy(&bytes);
            Some(parse_results(&text, &path, &world, config.split, false)?.entries)
        }
    };
    let path = dir.join(&config.policy.file);
    let (model, params, meta) = checkpoint::load(&path)?;
    if meta.param_digest != config.policy.digest {
        return Err(SessionError::BadFile {
            path,
            reason: format!(
                "policy digest {} does not match {} recorded in session.json",
                meta.param_digest, config.policy.digest
            ),
        });
    }
    Ok((world, model, params, external))
}
