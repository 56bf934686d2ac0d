//! Opening a session from its directory: the config, the log checked against the world and
//! the policy, the state rebuilt from the nearest checkpoint, a torn last line set aside.

use super::*;

impl Session {
    /// Opens an existing session for writing, restoring the state after its last event.
    /// Every file is checked before any is touched; a torn final line of the log is then
    /// set aside (see [`store`]) and reported in [`Session::resume_info`].
    pub fn open(dir: &Path) -> Result<Session, SessionError> {
        Session::open_bounded(dir, None)
    }

    /// [`Session::open`], giving at most `settle_limit` of the predictor's answers owed
    /// (see [`Session::set_settle_limit`]).
    pub fn open_bounded(dir: &Path, settle_limit: Option<usize>) -> Result<Session, SessionError> {
        Session::open_with(dir, settle_limit, None)
    }

    /// [`Session::open_bounded`] with the session's lock already held (`lock`: a session
    /// just made aside and renamed into place keeps the lock it was made under, so no other
    /// opener, and no child process forked meanwhile, comes between).
    pub(super) fn open_with(
        dir: &Path,
        settle_limit: Option<usize>,
        lock: Option<std::fs::File>,
    ) -> Result<Session, SessionError> {
        let t0 = Instant::now();
        let config = store::read_config(dir)?;
        let lock = match lock {
            Some(l) => l,
            None => store::lock(dir)?,
        };
        let log = store::read_log(dir)?;
        let (world, model, params, external) = load_parts(dir, &config)?;
        let mut session = Session::assemble(dir, config, world, model, params, external, None);
        let path = dir.join(EVENTS_FILE);
        session.stack = effective(&log.events, &path)?;
        session.check_episodes(&log.events)?;
        session.events = log.events.clone();
        let (checkpoint, reexecuted) = session.rebuild(session.stack.len())?;
        let mut warnings = Vec::new();
        if let Some(torn) = &log.torn {
            warnings.push(format!(
                "{}: line {} was torn ({} bytes without a newline: a crash while it was \
                 written, so it was never acknowledged); set aside in {}",
                path.display(),
                log.events.len() + 1,
                torn.len(),
                dir.join(TORN_FILE).display()
            ));
        }
        session.store = Some(store::Store::open(dir, lock, &log)?);
        session.settle_limit = settle_limit;
        session.advance();
        let events = session.events.len();
        // A crash may have come between a person's answer and the predictor's after it.
        if let Err(e) = session.settle() {
            warnings.push(format!(
                "the predictor's answer to the pending episode: {e}"
            ));
        }
        session.resume = ResumeInfo {
            events,
            checkpoint,
            reexecuted,
            millis: t0.elapsed().as_secs_f64() * 1e3,
            warnings,
        };
        Ok(session)
    }

    pub(super) fn assemble(
        dir: &Path,
        config: SessionConfig,
        world: Arc<World>,
        model: Model,
        params: Vec<f32>,
        external: Option<Vec<ResultEntry>>,
        store: Option<store::Store>,
    ) -> Session {
        let stream = match &external {
            Some(entries) => entries
                .iter()
                .take(config.episodes)
                .map(|e| e.task)
                .collect(),
            None => stream_of(&world, config.split, config.seed, Some(config.episodes)),
        };
        let agent = Agent::new(model, world.lexicon.clone(), DEFAULT_STEP_CAP);
        let online = Online::new(agent, params, &config.learner, config.rollout, config.seed);
        let initial = online.snapshot();
        Session {
            config,
            store,
            dir: dir.to_path_buf(),
            world,
            stream,
            online,
            initial,
            events: Vec::new(),
            stack: Vec::new(),
            pending: None,
            recent: VecDeque::new(),
            use_checkpoints: true,
            resume: ResumeInfo::default(),
            warnings: Vec::new(),
            last_stop: None,
            settle_limit: None,
            legacy_remake: false,
            external: external.map(Arc::new),
            tally: Default::default(),
        }
    }

    /// Stream position `index` of an external session, played back: a rollout with no
    /// actions (so no step records), and its score.
    pub(super) fn external_episode(&self, index: usize) -> Option<Played> {
        let entry = self.external.as_ref()?.get(index)?;
        let (ep, scene) = self.world.episode(self.config.split, entry.task);
        let predicted = entry.pred_object;
        let rollout = Rollout {
            trajectory: entry.trajectory.clone(),
            path: entry.path.clone(),
            kind: crate::policy::PolicyKind::Local,
            actions: Vec::new(),
            decisions: Vec::new(),
            entropies: Vec::new(),
            chosen_probs: Vec::new(),
            predicted_object: predicted,
            ground_action: None,
            options: Vec::new(),
            shaped: Vec::new(),
            remembered: Default::default(),
        };
        let score = score_episode(scene, ep, &rollout.path, predicted);
        Some(Played { rollout, score })
    }

    /// Whether the episodes come from another agent's results file.
    pub fn is_external(&self) -> bool {
        self.external.is_some()
    }

    /// Every logged episode must be the stream's episode at its position.
    pub(super) fn check_episodes(&self, events: &[Event]) -> Result<(), SessionError> {
        let path = self.dir.join(EVENTS_FILE);
        for (i, e) in events.iter().enumerate() {
            // A revert (or its undo) names the episode pending after it, which may be none.
            if matches!(e.action, Action::Revert | Action::Resume)
                || e.undone
                    .is_some_and(|u| is_action(events, u, Action::Revert))
            {
                continue;
            }
            let expected = self.stream.get(e.index).map(|t| self.instr_id(*t));
            if expected.as_deref() != Some(e.episode_id.as_str()) {
                let reason = match expected {
                    None => format!(
                        "event for stream position {}, but the stream has {} episodes",
                        e.index,
                        self.stream.len()
                    ),
                    Some(x) => match self.world.find_task(&e.episode_id) {
                        Err(_) => format!(
                            "event for episode {}, which does not exist in world {}",
                            e.episode_id, self.config.world
                        ),
                        Ok(_) => format!(
                            "event for episode {} at stream position {}, where the stream has {x}",
                            e.episode_id, e.index
                        ),
                    },
                };
                return Err(SessionError::Corrupt {
                    path,
                    line: i + 1,
                    reason,
                });
            }
        }
        Ok(())
    }
}
