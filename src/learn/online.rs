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

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::{DenseReward, LearnError, Learner, LearnerConfig, LearnerState, Method, Signal};
use super::{UpdateStats, build};
use crate::metrics::{EpisodeScore, score_episode};
use crate::oracle::{Feedback, Verdict};
use crate::policy::Model;
use crate::policy::agent::{Agent, Rollout, RolloutMode};
use crate::world::{Episode, Scene, Split, TaskRef, World};

/// A generator for one purpose, derived from the run's seed.
pub fn rng(seed: u64, purpose: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) ^ purpose)
}

/// The generator episode `index` of a stream is rolled out with.
pub fn episode_rng(seed: u64, index: usize) -> ChaCha8Rng {
    rng(seed, 1_000_000 + index as u64)
}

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

pub struct Online {
    pub agent: Agent,
    /// The learner's copy of the model: updates borrow it while the agent's tape is borrowed.
    model: Model,
    base: Vec<f32>,
    params: Vec<f32>,
    config: LearnerConfig,
    learner: Box<dyn Learner>,
    mode: RolloutMode,
    seed: u64,
    learn_rng: ChaCha8Rng,
}

impl Online {
    pub fn new(
        agent: Agent,
        base: Vec<f32>,
        config: &LearnerConfig,
        mode: RolloutMode,
        seed: u64,
    ) -> Self {
        let model = agent.model.clone();
        let learner = build(config, &model);
        Online {
            agent,
            params: base.clone(),
            base,
            model,
            config: config.clone(),
            learner,
            mode,
            seed,
            learn_rng: rng(seed, LEARN_PURPOSE),
        }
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
        self.params
            .iter()
            .zip(self.model.adaptable_mask())
            .filter(|(_, m)| **m)
            .map(|(x, _)| x.abs() as f64)
            .sum()
    }

    /// Back to the base policy with a fresh learner (a new per-scene segment); the learner's
    /// generator goes on.
    pub fn reset(&mut self) {
        self.params.clone_from(&self.base);
        self.learner = build(&self.config, &self.model);
    }

    fn roll(
        &mut self,
        adapted: bool,
        world: &World,
        split: Split,
        task: TaskRef,
        index: usize,
        mode: RolloutMode,
    ) -> Played {
        let ep = &world.episodes(split)[task.episode];
        let scene = &world.scenes[ep.scene];
        let params = if adapted { &self.params } else { &self.base };
        let rollout = self.agent.rollout(
            params,
            scene,
            ep,
            task.instruction,
            mode,
            &mut episode_rng(self.seed, index),
            None,
        );
        let score = score_episode(scene, ep, &rollout.path, rollout.predicted_object);
        Played { rollout, score }
    }

    /// The base policy on stream episode `index` (in `mode`; the stream's mode for the
    /// comparison ASR makes). Overwrites the agent's tape.
    pub fn play_base(
        &mut self,
        world: &World,
        split: Split,
        task: TaskRef,
        index: usize,
        mode: RolloutMode,
    ) -> Played {
        self.roll(false, world, split, task, index, mode)
    }

    /// The adapted policy on stream episode `index`; its forward pass stays on the agent's
    /// tape for [`Online::learn`].
    pub fn play(&mut self, world: &World, split: Split, task: TaskRef, index: usize) -> Played {
        self.roll(true, world, split, task, index, self.mode)
    }

    /// One update from the episode [`Online::play`] just rolled out. `truth` reaches only
    /// the dense-reward baseline (Table 7's comparison), with the distances to the goal;
    /// every other learner sees the trajectory and `feedback` alone.
    pub fn learn(
        &mut self,
        scene: &Scene,
        ep: &Episode,
        rollout: &Rollout,
        feedback: Option<Feedback>,
        truth: Verdict,
    ) -> UpdateStats {
        let dense = (self.config.method == Method::Dense).then(|| DenseReward {
            distances: rollout
                .path
                .iter()
                .map(|&v| scene.graph.distance(v, ep.goal_viewpoint()))
                .collect(),
            success: truth.success,
        });
        let signal = Signal {
            feedback,
            dense: dense.as_ref(),
            temperature: self.mode.temperature(),
        };
        self.learner.update(
            &self.model,
            &mut self.params,
            &mut self.agent.tape,
            rollout,
            signal,
            &mut self.learn_rng,
        )
    }

    /// The agent with the adapted and the base parameters, for evaluations beside the stream.
    pub fn parts(&mut self) -> (&mut Agent, &[f32], &[f32]) {
        (&mut self.agent, &self.params, &self.base)
    }

    pub fn snapshot(&self) -> OnlineState {
        OnlineState {
            params: self.params.clone(),
            learner: self.learner.state(),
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
        self.learner = learner;
        self.params.clone_from(&state.params);
        self.learn_rng = rng(self.seed, LEARN_PURPOSE);
        self.learn_rng.set_word_pos(state.rng_word_pos);
        Ok(())
    }
}
