//! The base policy of a world: pretrained once by imitation and cached, so every command and
//! front end that needs "the world's policy" gets the same checkpoint (`~/.cache/feedtta/
//! base-<world>.safetensors`), and a stand-in untrained policy for sessions that label
//! another agent's trajectories and never run one of ours.

use std::path::{Path, PathBuf};

use rand::SeedableRng;

pub mod pretrain;

use crate::policy::agent::Agent;
use crate::policy::checkpoint::{self, CheckpointError, CheckpointMeta, save};
use crate::policy::model::ModelError;
use crate::policy::{Model, ModelConfig, PolicyKind};
use crate::world::{Split, World};
use pretrain::{PretrainConfig, PretrainReport};

#[derive(Debug, thiserror::Error)]
pub enum BaseError {
    #[error("--lr must be positive, not {0}")]
    BadLearningRate(f32),
    #[error("--teacher-end must lie in [0, 1], not {0}")]
    BadTeacher(f32),
    #[error("the training was stopped before it finished; nothing was written")]
    Cancelled,
    #[error(transparent)]
    Model(#[from] ModelError),
    #[error(transparent)]
    Checkpoint(#[from] CheckpointError),
    #[error("creating {}: {source}", path.display())]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
}

/// Pretraining epochs for the graph policy when `--epochs` is not given.
pub const GRAPH_EPOCHS: usize = 30;

/// How a base policy is trained (the `pretrain` flags); the default is what the cache holds.
#[derive(Debug, Clone, PartialEq)]
pub struct BaseSettings {
    pub epochs: Option<usize>,
    pub lr: Option<f32>,
    pub hidden: usize,
    pub seed: u64,
    /// Which navigator ([`PolicyKind`]); the cached base policy is local.
    pub kind: PolicyKind,
    /// The expert's share of the last epoch's decisions (DAgger), from 1 at the first.
    pub teacher_end: Option<f32>,
}

impl Default for BaseSettings {
    fn default() -> Self {
        BaseSettings {
            epochs: None,
            lr: None,
            hidden: 32,
            seed: 0,
            kind: PolicyKind::Local,
            teacher_end: None,
        }
    }
}

/// What training reports as it goes, for a front end to show.
pub enum Training<'a> {
    Start {
        instructions: usize,
        epochs: usize,
        params: usize,
        adaptable: usize,
    },
    Episodes {
        done: usize,
        total: usize,
        loss: f64,
    },
    Done(&'a PretrainReport),
    /// The checkpoint is written.
    Saved(&'a Path),
}

/// Where a world's base policy is cached: `$FEEDTTA_CACHE`, else `$XDG_CACHE_HOME/feedtta`,
/// else `~/.cache/feedtta`.
pub fn cache_dir() -> PathBuf {
    if let Some(d) = std::env::var_os("FEEDTTA_CACHE") {
        return PathBuf::from(d);
    }
    if let Some(d) = std::env::var_os("XDG_CACHE_HOME") {
        return PathBuf::from(d).join("feedtta");
    }
    match std::env::var_os("HOME") {
        Some(h) => PathBuf::from(h).join(".cache").join("feedtta"),
        None => PathBuf::from(".feedtta-cache"),
    }
}

/// Where `feedtta pretrain --policy-kind KIND` writes by default: the world's cached base
/// policy for the local kind (what `adapt` and the annotator load); a file of its own for
/// the graph kind, so training one never replaces the other (pass it with `--policy`).
pub fn trained_policy_path(world: &str, kind: PolicyKind) -> PathBuf {
    let local = base_policy_path(world);
    match kind {
        PolicyKind::Local => local,
        PolicyKind::Graph => local.with_file_name(
            local
                .file_name()
                .map(|n| n.to_string_lossy().replacen("base-", "graph-", 1))
                .unwrap_or_default(),
        ),
    }
}

pub fn base_policy_path(world: &str) -> PathBuf {
    // Aliases (`synth:07`, `synth:+7`) share the canonical spelling's file, and a world
    // with `|images=` its file without them.
    let name: String = crate::world::spec::policy_key(world)
        .chars()
        .map(|c| if c.is_ascii_alphanumeric() { c } else { '-' })
        .collect();
    cache_dir().join(format!("base-{name}.safetensors"))
}

fn create_dir(dir: &Path) -> Result<(), BaseError> {
    std::fs::create_dir_all(dir).map_err(|source| BaseError::Io {
        path: dir.to_path_buf(),
        source,
    })
}

/// Trains a base policy on `world` (named `spec`) and saves it to `out`.
pub fn train_base(
    world: &World,
    spec: &str,
    settings: &BaseSettings,
    out: &Path,
    report: &mut dyn FnMut(Training<'_>),
) -> Result<(), BaseError> {
    train_base_until(world, spec, settings, out, report, &|| false)
}

/// [`train_base`], stopped at the next batch once `stop()` says so (nothing is written
/// then: [`BaseError::Cancelled`]).
pub fn train_base_until(
    world: &World,
    spec: &str,
    settings: &BaseSettings,
    out: &Path,
    report: &mut dyn FnMut(Training<'_>),
    stop: &dyn Fn() -> bool,
) -> Result<(), BaseError> {
    let mut config = PretrainConfig {
        seed: settings.seed,
        ..PretrainConfig::default()
    };
    // The graph policy's inputs and action space take longer to learn: 30 epochs rather
    // than 20 raised val_seen SR on both real tasks (R2R 34.8 → 37.1, REVERIE 18.6 → 26.1;
    // chosen on val_seen, docs/results.md) and stays under 4 minutes on two cores.
    if settings.kind == PolicyKind::Graph {
        config.epochs = GRAPH_EPOCHS;
    }
    if let Some(e) = settings.epochs {
        config.epochs = e;
    }
    if let Some(t) = settings.teacher_end {
        if !(0.0..=1.0).contains(&t) {
            return Err(BaseError::BadTeacher(t));
        }
        config.teacher_end = t;
    }
    if let Some(lr) = settings.lr {
        if !(lr.is_finite() && lr > 0.0) {
            return Err(BaseError::BadLearningRate(lr));
        }
        config.lr = lr;
    }
    let model = Model::new(ModelConfig {
        hidden: settings.hidden,
        kind: settings.kind,
        ..ModelConfig::default()
    })?;
    report(Training::Start {
        instructions: world.tasks(Split::Train).len(),
        epochs: config.epochs,
        params: model.num_params(),
        adaptable: model.num_adaptable(),
    });
    let mut agent = Agent::new(
        model.clone(),
        world.lexicon.clone(),
        crate::sim::DEFAULT_STEP_CAP,
    );
    let total = world.tasks(Split::Train).len() * config.epochs;
    let (params, trained) = pretrain::pretrain(world, &mut agent, &config, &mut |done, _, loss| {
        report(Training::Episodes { done, total, loss });
        !stop()
    })
    .ok_or(BaseError::Cancelled)?;
    report(Training::Done(&trained));
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        create_dir(dir)?;
    }
    let meta = CheckpointMeta {
        vocabulary: world.vocabulary(Split::Train).into_iter().collect(),
        pretrain: serde_json::to_value(&config).ok(),
        report: serde_json::to_value(&trained).ok(),
        ..CheckpointMeta::new(&model, &params, &crate::world::spec::canonical(spec))
    };
    save(out, &model, &params, &meta)?;
    report(Training::Saved(out));
    Ok(())
}

/// An untrained policy (default architecture, initialised from seed 0), cached: the stand-in
/// for sessions that label another agent's trajectories and never run a policy of ours.
pub fn untrained_policy() -> Result<PathBuf, BaseError> {
    let path = cache_dir().join("untrained-policy.safetensors");
    if !path.exists() {
        let model = Model::new(ModelConfig {
            hidden: 32,
            ..ModelConfig::default()
        })?;
        let params = model.init_params(&mut rand_chacha::ChaCha8Rng::seed_from_u64(0));
        create_dir(&cache_dir())?;
        let meta = CheckpointMeta::new(&model, &params, "untrained");
        save(&path, &model, &params, &meta)?;
    }
    Ok(path)
}

/// The policy at `path`, or the world's cached base policy, trained with the default
/// settings and cached first if it is not there yet (`report` hears of the training).
pub fn load_or_train(
    world: &World,
    spec: &str,
    path: Option<&Path>,
    report: &mut dyn FnMut(Training<'_>),
) -> Result<(Model, Vec<f32>, CheckpointMeta, PathBuf), BaseError> {
    let path = match path {
        Some(p) => p.to_path_buf(),
        None => {
            let p = base_policy_path(spec);
            if !p.exists() {
                train_base(world, spec, &BaseSettings::default(), &p, report)?;
            }
            p
        }
    };
    let (model, params, meta) = checkpoint::load(&path)?;
    Ok((model, params, meta, path))
}

/// Trainings of base policies shared by everyone who asks (a server's requests): one per
/// world at a time, however many wait for it; at most `max` worlds training at once and at
/// most `max_worlds` worlds waiting or training (more are refused, not queued without end).
/// A training stops at its next batch when everyone who asked for it has gone (a client
/// that left) or when [`Trainings::stop`] is called (a server shutting down).
pub struct Trainings {
    /// Per cache file: the lock held while that world trains, and the callers waiting for
    /// it, each with the flag that says it has gone.
    per_world: std::sync::Mutex<std::collections::HashMap<PathBuf, std::sync::Arc<WorldQueue>>>,
    running: std::sync::Mutex<usize>,
    freed: std::sync::Condvar,
    max: usize,
    max_worlds: usize,
    stopping: std::sync::atomic::AtomicBool,
}

#[derive(Default)]
struct WorldQueue {
    lock: std::sync::Mutex<()>,
    waiting: std::sync::Mutex<Vec<std::sync::Arc<std::sync::atomic::AtomicBool>>>,
}

/// Why [`Trainings::once`] did not train.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum TrainingRefused {
    #[error("{0} worlds are already waiting to train their base policy; try again later")]
    QueueFull(usize),
    #[error("the training was stopped (everyone who asked for it left, or the server is stopping)")]
    Cancelled,
}

impl Trainings {
    pub fn new(max: usize) -> Trainings {
        Trainings::bounded(max, 4)
    }

    /// At most `max` trainings at once, and `max_worlds` worlds waiting or training.
    pub fn bounded(max: usize, max_worlds: usize) -> Trainings {
        Trainings {
            per_world: std::sync::Mutex::new(std::collections::HashMap::new()),
            running: std::sync::Mutex::new(0),
            freed: std::sync::Condvar::new(),
            max: max.max(1),
            max_worlds: max_worlds.max(1),
            stopping: std::sync::atomic::AtomicBool::new(false),
        }
    }

    /// Stops every training at its next batch, and refuses new ones.
    pub fn stop(&self) {
        self.stopping
            .store(true, std::sync::atomic::Ordering::SeqCst);
        self.freed.notify_all();
    }

    /// Runs `train` unless `path` exists (checked again once this world's turn comes), one
    /// caller per `path` at a time and at most `max` trainings at once. `gone` is set when
    /// this caller no longer wants the answer; `train` is handed the question "should I
    /// stop?" (true once every caller waiting for this world has gone, or on
    /// [`Trainings::stop`]) and says how it ended. Blocking.
    pub fn once<E: From<TrainingRefused>>(
        &self,
        path: &Path,
        gone: std::sync::Arc<std::sync::atomic::AtomicBool>,
        train: impl FnOnce(&dyn Fn() -> bool) -> Result<(), E>,
    ) -> Result<(), E> {
        use std::sync::atomic::Ordering;
        if self.stopping.load(Ordering::SeqCst) {
            return Err(TrainingRefused::Cancelled.into());
        }
        let queue = {
            let mut map = self.per_world.lock().unwrap_or_else(|p| p.into_inner());
            // Worlds nobody waits for any more leave the map.
            map.retain(|_, q| std::sync::Arc::strong_count(q) > 1);
            if !map.contains_key(path) && map.len() >= self.max_worlds {
                return Err(TrainingRefused::QueueFull(map.len()).into());
            }
            std::sync::Arc::clone(map.entry(path.to_path_buf()).or_default())
        };
        queue
            .waiting
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .push(std::sync::Arc::clone(&gone));
        let result = self.turn(path, &queue, train);
        queue
            .waiting
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .retain(|g| !std::sync::Arc::ptr_eq(g, &gone));
        result
    }

    fn turn<E: From<TrainingRefused>>(
        &self,
        path: &Path,
        queue: &WorldQueue,
        train: impl FnOnce(&dyn Fn() -> bool) -> Result<(), E>,
    ) -> Result<(), E> {
        use std::sync::atomic::Ordering;
        let _mine = queue.lock.lock().unwrap_or_else(|p| p.into_inner());
        if path.exists() {
            return Ok(());
        }
        let stop = || {
            self.stopping.load(Ordering::SeqCst)
                || queue
                    .waiting
                    .lock()
                    .unwrap_or_else(|p| p.into_inner())
                    .iter()
                    .all(|g| g.load(Ordering::SeqCst))
        };
        {
            let mut running = self.running.lock().unwrap_or_else(|p| p.into_inner());
            while *running >= self.max {
                if stop() {
                    return Err(TrainingRefused::Cancelled.into());
                }
                running = self
                    .freed
                    .wait_timeout(running, std::time::Duration::from_millis(200))
                    .map(|(g, _)| g)
                    .unwrap_or_else(|p| p.into_inner().0);
            }
            *running += 1;
        }
        let result = if stop() {
            Err(TrainingRefused::Cancelled.into())
        } else {
            train(&stop)
        };
        *self.running.lock().unwrap_or_else(|p| p.into_inner()) -= 1;
        self.freed.notify_one();
        result
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::{AtomicUsize, Ordering};

    /// Issue 25, item 4: aliases of one world share its cached base policy, so a server
    /// trains it once however the request spells it.
    #[test]
    fn aliases_share_one_cached_base_policy() {
        let canon = base_policy_path("synth:7");
        for alias in ["synth:07", "synth:+7", "synth:7:all"] {
            assert_eq!(base_policy_path(alias), canon, "{alias}");
        }
        assert_ne!(base_policy_path("synth:7:none"), canon, "another world");
        assert_ne!(base_policy_path("synth:8"), canon);
    }

    /// Issue 14, item 11: many requests for one world train it once; trainings of
    /// different worlds never run more than `max` at a time.
    #[test]
    fn one_training_per_world_and_a_bounded_number_at_once() {
        let dir = std::env::temp_dir().join(format!("feedtta-trainings-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let trainings = Trainings::new(1);
        let (runs, now, peak) = (
            AtomicUsize::new(0),
            AtomicUsize::new(0),
            AtomicUsize::new(0),
        );
        std::thread::scope(|s| {
            for i in 0..12 {
                let (trainings, runs, now, peak, dir) = (&trainings, &runs, &now, &peak, &dir);
                s.spawn(move || {
                    let path = dir.join(format!("w{}.safetensors", i % 3));
                    let gone = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
                    trainings
                        .once(&path, gone, |_| {
                            runs.fetch_add(1, Ordering::SeqCst);
                            let n = now.fetch_add(1, Ordering::SeqCst) + 1;
                            peak.fetch_max(n, Ordering::SeqCst);
                            std::thread::sleep(std::time::Duration::from_millis(30));
                            std::fs::write(&path, b"trained").unwrap();
                            now.fetch_sub(1, Ordering::SeqCst);
                            Ok::<(), TrainingRefused>(())
                        })
                        .unwrap();
                    assert!(path.exists());
                });
            }
        });
        assert_eq!(runs.load(Ordering::SeqCst), 3, "once per world");
        assert_eq!(peak.load(Ordering::SeqCst), 1, "at most one at a time");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
