//! One policy learning online from a stream of episodes: the core that the headless runner
//! ([`super::adapt`], feedback from an oracle) and a session ([`crate::session`], feedback
//! from a person) share, so both apply exactly the same arithmetic.
//!
//! Randomness, all from the one recorded seed: episode `i` of the stream is rolled out with
//! its own generator `rng(seed, 1_000_000 + i)` (the base and the adapted policy draw from the
//! same state: common random numbers), and the learner (SGR's masks) draws from one stream
//! `rng(seed, 5)` that advances with every update. The state that carries from one episode
//! to the next is therefore the parameters, the learner's own state and that stream's
//! position: [`OnlineState`], which is what undo restores and a checkpoint stores.
//!
//! Beside the learner sit what makes each label count (see [`crate::learn::labels::query`]): the success
//! predictor, the asker that spends a label budget, and the buffer of labels reused by
//! `--replay`. All three are part of [`OnlineState`] (keys of its learner map), and none
//! draws from a generator unless reuse is on (which picks the replayed label from the
//! learner's stream), so with the default label settings every update is exactly the
//! paper's.

use rand_chacha::ChaCha8Rng;

use crate::learn::core::config::LearnerConfig;
use crate::learn::core::{LearnError, LearnerState};
use crate::learn::labels::health::Health;
use crate::learn::labels::predictor::{FEATURES, Predictor};
use crate::learn::labels::query::Asker;
use crate::learn::labels::team::{Team, is_gold};
use crate::learn::memory::{Map, Memory};
use crate::learn::update::build;
use crate::learn::update::learner::{Learner, UpdateStats};
use crate::learn::update::reuse::Buffer;
use crate::metrics::EpisodeScore;
use crate::oracle::Feedback;
use crate::policy::Model;
use crate::policy::agent::{Agent, Rollout, RolloutMode};

pub use crate::learn::core::seeds::{episode_rng, rng};

mod play;
mod teach;

pub use teach::{Lesson, Taught};

const LEARN_PURPOSE: u64 = 5;

/// Everything an update reads that earlier updates wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct OnlineState {
    pub params: Vec<f32>,
    pub learner: LearnerState,
    /// Position of the learner's generator (ChaCha word position).
    pub rng_word_pos: u128,
}

/// One rolled-out episode with its ground-truth score (for metrics, never for the learner).
#[derive(Debug, Clone)]
pub struct Played {
    pub rollout: Rollout,
    pub score: EpisodeScore,
}

/// What the learner makes of an episode it just played, before anyone labels it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Judged {
    pub features: [f32; FEATURES],
    /// The success predictor's P(success).
    pub guess: f32,
    /// How much the query rule wants this label (mean step entropy, or closeness of the
    /// guess to 0.5).
    pub query_score: f32,
    /// Whether the episode is to be shown to the person (or oracle).
    pub ask: bool,
}

/// Where the label an update learns from came from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Label {
    /// A person or oracle was asked (`None`: asked, no answer).
    Asked(Option<Feedback>),
    /// Nobody was asked: the self-label rule decides.
    NotAsked,
    /// Asked and answered, the answer kept but not applied (its annotator's answers are
    /// retracted): learned from as a skip is.
    Withheld(Option<Feedback>),
    /// Asked and answered by an annotator a person vouched for (`session reapply`): applied
    /// at full weight, not weighed on gold, never quarantined.
    Trusted(Option<Feedback>),
}

/// What the update of [`Online::teach`] did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Learned {
    pub stats: UpdateStats,
    /// The label: the answer, or the learner's own label for an episode not asked.
    pub feedback: Option<Feedback>,
    /// The scale its update had ([`crate::learn::labels::team`]): 1 without gold; 0 when the answer was not
    /// applied (its annotator is quarantined or untrusted, or a gold answer not learned from).
    pub weight: f32,
    /// Whether the episode was gold.
    pub gold: bool,
}

impl Default for Learned {
    fn default() -> Self {
        Learned {
            stats: UpdateStats::default(),
            feedback: None,
            weight: 1.0,
            gold: false,
        }
    }
}

fn l1(params: &[f32], mask: &[bool]) -> f64 {
    params
        .iter()
        .zip(mask)
        .filter(|(_, m)| **m)
        .map(|(x, _)| x.abs() as f64)
        .sum()
}

pub struct Online {
    pub agent: Agent,
    /// The learner's copy of the model: updates borrow it while the agent's tape is borrowed.
    model: Model,
    base: Vec<f32>,
    /// [`Online::base_weight_l1`], fixed with `base`: every published view asks for it.
    base_l1: f64,
    params: Vec<f32>,
    config: LearnerConfig,
    learner: Box<dyn Learner>,
    mode: RolloutMode,
    seed: u64,
    learn_rng: ChaCha8Rng,
    predictor: Predictor,
    asker: Asker,
    buffer: Buffer,
    /// `--memory on`: the labelled episodes remembered ([`crate::learn::memory`]).
    memory: Option<Memory>,
    /// `--map on`: every walk, and what was seen where ([`crate::learn::memory::map`]).
    map: Option<Map>,
    /// The annotators, weighed on gold episodes (empty without gold).
    team: Team,
    /// The plasticity alarm, from gold episodes ([`crate::learn::labels::health`]).
    health: Health,
}

impl Online {
    /// With `--places on` the agent's model gets its place tables ([`Model`]'s
    /// `with_places`), zero in `base`, so the policy starts exactly as given.
    pub fn new(
        mut agent: Agent,
        mut base: Vec<f32>,
        config: &LearnerConfig,
        mode: RolloutMode,
        seed: u64,
    ) -> Self {
        if config.places
            && !agent.model.has_places()
            && let Ok(model) = Model::new(agent.model.config.with_places())
        {
            base.resize(model.num_params(), 0.0);
            agent.model = model;
        }
        let model = agent.model.clone();
        let learner = build(config, &model);
        Online {
            agent,
            params: base.clone(),
            base_l1: l1(&base, model.adaptable_mask()),
            base,
            model,
            config: config.clone(),
            learner,
            mode,
            seed,
            learn_rng: rng(seed, LEARN_PURPOSE),
            predictor: Predictor::default(),
            asker: Asker::default(),
            buffer: Buffer::default(),
            memory: config.memory.map(|_| Memory::default()),
            map: config.map.then(Map::default),
            team: Team::default(),
            health: Health::default(),
        }
    }

    /// The plasticity alarm's state.
    pub fn health(&self) -> &Health {
        &self.health
    }

    /// The annotators as weighed so far (empty without gold episodes).
    pub fn team(&self) -> &Team {
        &self.team
    }

    /// Whether stream episode `index` is gold (its outcome known, to score its annotator).
    pub fn is_gold(&self, index: usize) -> bool {
        is_gold(self.seed, index, self.config.team.gold_rate)
    }

    /// The map of every walk, with `--map on`.
    pub fn map(&self) -> Option<&Map> {
        self.map.as_ref()
    }

    /// The memory of labelled episodes, with `--memory on`.
    pub fn memory(&self) -> Option<&Memory> {
        self.memory.as_ref()
    }

    /// Labels the success predictor has learned from.
    pub fn predictor_labels(&self) -> usize {
        self.predictor.labels()
    }

    /// Labels asked for so far.
    pub fn labels_used(&self) -> usize {
        self.asker.used()
    }

    pub fn params(&self) -> &[f32] {
        &self.params
    }

    pub fn base_params(&self) -> &[f32] {
        &self.base
    }

    pub fn model(&self) -> &Model {
        &self.model
    }

    pub fn mode(&self) -> RolloutMode {
        self.mode
    }

    /// L1 norm of the adaptable parameters (the weight-magnitude curve).
    pub fn weight_l1(&self) -> f64 {
        l1(&self.params, self.model.adaptable_mask())
    }

    /// The same for the base policy, before any update: where the curve starts.
    pub fn base_weight_l1(&self) -> f64 {
        self.base_l1
    }

    /// Back to the base policy with a fresh learner (a new per-scene segment); the learner's
    /// generator goes on, and so do the predictor, the label budget and the reuse buffer
    /// (what was learned about judging episodes is not the policy's adaptation).
    pub fn reset(&mut self) {
        self.params.clone_from(&self.base);
        self.learner = build(&self.config, &self.model);
        self.buffer = Buffer::default();
        if let Some(m) = &mut self.memory {
            *m = Memory::default();
        }
        if let Some(m) = &mut self.map {
            *m = Map::default();
        }
    }

    pub fn snapshot(&self) -> OnlineState {
        let mut learner = self.learner.state();
        self.predictor.state(&mut learner);
        self.asker.state(&mut learner);
        if self.config.labels.replay > 0 {
            self.buffer.state(&mut learner);
        }
        if let Some(m) = &self.memory {
            m.state(&mut learner);
        }
        if let Some(m) = &self.map {
            m.state(&mut learner);
        }
        self.team.state(&mut learner);
        self.health.state(&mut learner);
        OnlineState {
            params: self.params.clone(),
            learner,
            rng_word_pos: self.learn_rng.get_word_pos(),
        }
    }

    /// Puts back a snapshot; on error nothing has changed.
    pub fn restore(&mut self, state: &OnlineState) -> Result<(), LearnError> {
        if state.params.len() != self.params.len() {
            return Err(LearnError::BadState(format!(
                "{} parameters, the model has {}",
                state.params.len(),
                self.params.len()
            )));
        }
        let mut learner = build(&self.config, &self.model);
        learner.restore(&state.learner)?;
        let mut predictor = Predictor::default();
        predictor.restore(&state.learner)?;
        let mut asker = Asker::default();
        asker.restore(&state.learner)?;
        let mut buffer = Buffer::default();
        buffer.restore(&state.learner)?;
        let mut team = Team::default();
        team.restore(&state.learner)?;
        let mut health = Health::default();
        health.restore(&state.learner)?;
        let memory = match &self.memory {
            Some(old) => {
                let mut m = old.clone();
                m.restore(&state.learner)?;
                Some(m)
            }
            None => None,
        };
        let map = match &self.map {
            Some(_) => {
                let mut m = Map::default();
                m.restore(&state.learner)?;
                Some(m)
            }
            None => None,
        };
        self.learner = learner;
        self.predictor = predictor;
        self.asker = asker;
        self.buffer = buffer;
        self.memory = memory;
        self.map = map;
        self.team = team;
        self.health = health;
        self.params.clone_from(&state.params);
        self.learn_rng = rng(self.seed, LEARN_PURPOSE);
        self.learn_rng.set_word_pos(state.rng_word_pos);
        Ok(())
    }
}
