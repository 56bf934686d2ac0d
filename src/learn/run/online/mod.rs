//! One policy learning online from a stream of episodes: the core that the headless runner
//! ([`crate::learn::run::adapt`], feedback from an oracle) and a session ([`crate::session`], feedback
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

use rand::RngExt;
use rand_chacha::ChaCha8Rng;

use crate::learn::core::config::{LearnerConfig, Method};
use crate::learn::core::{LearnError, LearnerState};
use crate::learn::labels::health::{Health, Observed};
use crate::learn::labels::predictor::{FEATURES, Predictor, features};
use crate::learn::labels::query::{Asker, Query};
use crate::learn::labels::team::{Team, UNNAMED, is_gold};
use crate::learn::memory::Memory;
use crate::learn::update::build;
use crate::learn::update::learner::{DenseReward, Learner, Replayed, Signal, UpdateStats};
use crate::learn::update::learner::{tempered_chosen, tempered_ground};
use crate::learn::update::reuse::{Buffer, Entry};
use crate::metrics::{EpisodeScore, score_episode};
use crate::oracle::{Feedback, Verdict};
use crate::policy::Model;
use crate::policy::agent::{Agent, Decision, Rollout, RolloutMode, replaying};
use crate::world::{Episode, Scene, Split, TaskRef, World};

pub use crate::learn::core::seeds::{episode_rng, rng};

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

/// What [`Online::learn`] did.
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
            team: Team::default(),
            health: Health::default(),
        }
    }

    /// The plasticity alarm's state.
    pub fn health(&self) -> &Health {
        &self.health
    }

    /// The outcome of gold episode `index` (the adapted policy's success and the base
    /// policy's on it) for the plasticity alarm; call after [`Online::learn`]. Nothing for
    /// an episode that is not gold.
    pub fn observe_gold(&mut self, index: usize, adapted: bool, base: bool) -> Observed {
        match self.is_gold(index) {
            true => self.health.observe(index, adapted, base, &self.config.team),
            false => Observed::default(),
        }
    }

    /// A person resumes updates the alarm froze.
    pub fn resume(&mut self) {
        self.health.resume();
    }

    /// The annotators as weighed so far (empty without gold episodes).
    pub fn team(&self) -> &Team {
        &self.team
    }

    /// Whether stream episode `index` is gold (its outcome known, to score its annotator).
    pub fn is_gold(&self, index: usize) -> bool {
        is_gold(self.seed, index, self.config.team.gold_rate)
    }

    /// Counts `by`'s answer without learning from it (a simulated team's members other than
    /// the one learned from: all are shown a gold episode, K answer with `--overlap K`),
    /// scored against `gold`'s known outcome on a gold episode. Nothing without gold
    /// episodes.
    pub fn count_answer(&mut self, by: &str, feedback: Feedback, gold: Option<Verdict>) {
        if self.config.team.active() {
            let correct = gold.map(|t| bool::from(feedback) == t.success);
            self.team.answer(by, correct, 0.5, &self.config.team);
        }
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

    /// The predictor's guess and the query decision for the episode [`Online::play`] just
    /// rolled out (its forward pass on the tape), `remaining` stream episodes being left
    /// including this one. Changes nothing: [`Online::learn`] records the decision.
    pub fn judge(
        &self,
        world: &World,
        split: Split,
        task: TaskRef,
        rollout: &Rollout,
        remaining: usize,
    ) -> Judged {
        let ep = world.episode(split, task).0;
        let x = features(
            rollout,
            &self.agent.tape,
            &world.scenes[ep.scene],
            &ep.instructions[task.instruction],
        );
        let guess = self.predictor.predict(&x);
        let labels = &self.config.labels;
        let query_score = match labels.query {
            Query::First => 0.0,
            Query::Entropy => x[0],
            Query::Uncertain => 1.0 - (2.0 * guess - 1.0).abs(),
        };
        Judged {
            features: x,
            guess,
            query_score,
            ask: self.asker.would_ask(labels, query_score, remaining),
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
        self.roll_with(
            adapted,
            world,
            split,
            task,
            mode,
            &mut episode_rng(self.seed, index),
        )
    }

    /// STOP's probability at the last decision of `rollout` (an episode of `task` just
    /// learned from) under the parameters and memory as they are now: the same actions
    /// replayed through the policy, so "P(STOP here) 0.48 → 0.41" says what the update did
    /// to the place that was judged. `None` when the replay no longer walks that path (the
    /// graph policy's options moved with memory). Changes nothing but the agent's tape and
    /// the memory's derived indexes; the caller rolls the next episode out after it.
    pub fn stop_now(
        &mut self,
        world: &World,
        split: Split,
        task: TaskRef,
        index: usize,
        rollout: &Rollout,
    ) -> Option<f32> {
        let (ep, scene) = world.episode(split, task);
        let recall = self.recall(world, split, task);
        let mut forced = replaying(rollout);
        let again = self.agent.rollout_recalling(
            &self.params,
            scene,
            ep,
            task.instruction,
            self.mode,
            &mut episode_rng(self.seed, index),
            Some(&mut forced),
            recall.as_ref(),
        );
        let last = again.actions.len().checked_sub(1)?;
        (again.path == rollout.path)
            .then(|| self.agent.tape.step_probs(last).last().copied())
            .flatten()
    }

    /// What memory recalls for `task` (none without memory), its derived indexes brought up
    /// to date first.
    fn recall(
        &mut self,
        world: &World,
        split: Split,
        task: TaskRef,
    ) -> Option<crate::policy::recall::Recall> {
        let (m, weight) = (self.memory.as_mut()?, self.config.memory?);
        m.prepare(world, split);
        Some(m.recall(world, split, task, weight))
    }

    /// The adapted policy (reading its memory) or the base policy (no memory) on `task`,
    /// scored against the ground truth: the one rollout behind the stream and held-out
    /// scoring. Changes nothing but the agent's tape and the memory's derived indexes.
    fn roll_with(
        &mut self,
        adapted: bool,
        world: &World,
        split: Split,
        task: TaskRef,
        mode: RolloutMode,
        rng: &mut impl rand::Rng,
    ) -> Played {
        let (ep, scene) = world.episode(split, task);
        let recall = adapted.then(|| self.recall(world, split, task)).flatten();
        let params = if adapted { &self.params } else { &self.base };
        let rollout = self.agent.rollout_recalling(
            params,
            scene,
            ep,
            task.instruction,
            mode,
            rng,
            None,
            recall.as_ref(),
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

    /// One update from the episode [`Online::play`] just rolled out, judged by
    /// [`Online::judge`]. `truth` reaches only the dense-reward baseline (Table 7's
    /// comparison), with the distances to the goal; every other learner sees the trajectory
    /// and the label alone. An answered label also trains the predictor and, with
    /// `--replay K`, joins the reuse buffer and is followed by K updates on labels from it.
    ///
    /// With gold episodes, an answer is first weighed ([`crate::learn::labels::team`]): `by` (the annotator's
    /// name) is scored on a gold episode against `truth`, and the update is scaled by their
    /// weight; an answer of weight 0 is counted but not applied (no update, predictor or
    /// memory). While the plasticity alarm has frozen updates ([`crate::learn::labels::health`]), no label
    /// is applied, a person's or the predictor's.
    #[allow(clippy::too_many_arguments)]
    pub fn learn(
        &mut self,
        world: &World,
        split: Split,
        task: TaskRef,
        index: usize,
        rollout: &Rollout,
        judged: &Judged,
        label: Label,
        truth: Verdict,
        by: Option<&str>,
    ) -> Learned {
        let (ep, scene) = world.episode(split, task);
        let labels = self.config.labels;
        self.asker.record(
            &labels,
            judged.query_score,
            !matches!(label, Label::NotAsked),
        );
        let (feedback, answered) = match label {
            Label::Asked(f) | Label::Trusted(f) => (f, f),
            Label::NotAsked => (labels.self_label.label(judged.guess), None),
            Label::Withheld(_) => (None, None),
        };
        let gold = self.is_gold(index);
        let mut weight = 1.0;
        let weighed = !matches!(label, Label::Trusted(_));
        if let (Some(f), true, true) = (answered, self.config.team.active(), weighed) {
            let correct = gold.then(|| bool::from(f) == truth.success);
            let team = self.config.team;
            // How likely the predictor finds this label right: the prior of the label's weight.
            let agree = match f {
                Feedback::Success => judged.guess,
                Feedback::Fail => 1.0 - judged.guess,
            };
            let w = self
                .team
                .answer(by.unwrap_or(UNNAMED), correct, agree, &team);
            weight = if gold && !team.gold_learn { 0.0 } else { w };
        }
        if self.health.frozen() {
            // Frozen by the alarm: every label kept, none applied, until a person resumes.
            weight = 0.0;
        }
        if weight <= 0.0 {
            return Learned {
                stats: UpdateStats::default(),
                feedback,
                weight: 0.0,
                gold,
            };
        }
        let temperature = self.mode.temperature();
        // What the policy did, for reusing the answer later.
        let entry = answered
            .filter(|_| labels.replay > 0)
            .map(|feedback| Entry {
                task,
                index,
                feedback,
                actions: rollout.actions.clone(),
                ground: rollout.ground_action,
                probs: tempered_chosen(&self.agent.tape, &rollout.actions, temperature),
                ground_prob: rollout
                    .ground_action
                    .and_then(|g| tempered_ground(&self.agent.tape, g, temperature)),
            });
        let stats = self.update(scene, ep, rollout, feedback, truth, weight);
        if let Some(f) = answered {
            self.predictor
                .train(&judged.features, f == Feedback::Success);
            if let Some(m) = &mut self.memory {
                m.record(world, split, task, index, f, &rollout.path);
            }
        }
        if let Some(entry) = entry {
            // Taken out while its entries are replayed (each replay needs `self` mutably).
            let mut buffer = std::mem::take(&mut self.buffer);
            buffer.push(entry);
            for _ in 0..labels.replay {
                let pick = self.learn_rng.random_range(0..buffer.len());
                if let Some(e) = buffer.get(pick) {
                    self.reuse(world, split, e);
                }
            }
            self.buffer = buffer;
        }
        Learned {
            stats,
            feedback,
            weight,
            gold,
        }
    }

    fn update(
        &mut self,
        scene: &Scene,
        ep: &Episode,
        rollout: &Rollout,
        feedback: Option<Feedback>,
        truth: Verdict,
        weight: f32,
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
            weight,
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

    /// One update from reused label `e`: its actions rolled out again under the current
    /// parameters (the simulator is deterministic, so the same path), then the learner's
    /// replay update.
    fn reuse(&mut self, world: &World, split: Split, e: &Entry) {
        let (ep, scene) = world.episode(split, e.task);
        let actions = &e.actions;
        let mut forced = |d: &Decision<'_>| actions.get(d.step).copied();
        // Greedy draws nothing; the generator is only the signature's.
        let mut unused = rng(self.seed, 0);
        // Without memory: `LearnerConfig::check` refuses reuse with it.
        let mut rollout = self.agent.rollout(
            &self.params,
            scene,
            ep,
            e.task.instruction,
            RolloutMode::Greedy,
            &mut unused,
            Some(&mut forced),
        );
        if rollout.actions != e.actions {
            // Cannot happen with a deterministic simulator; a mismatched replay would
            // credit the label to decisions it was not given for.
            return;
        }
        rollout.ground_action = e.ground;
        let label = Replayed {
            feedback: e.feedback,
            probs: &e.probs,
            ground_prob: e.ground_prob,
            temperature: self.mode.temperature(),
        };
        self.learner.replay(
            &self.model,
            &mut self.params,
            &mut self.agent.tape,
            &rollout,
            label,
            &mut self.learn_rng,
        );
    }

    /// The agent with the adapted and the base parameters, for evaluations beside the stream.
    pub fn parts(&mut self) -> (&mut Agent, &[f32], &[f32]) {
        (&mut self.agent, &self.params, &self.base)
    }

    /// The adapted policy, frozen, on `tasks` (its memory read, never written), or the base
    /// policy (no memory), each scored against the ground truth.
    pub fn evaluate(
        &mut self,
        adapted: bool,
        world: &World,
        split: Split,
        tasks: &[TaskRef],
        mode: RolloutMode,
        rng: &mut impl rand::Rng,
    ) -> Vec<crate::learn::run::evaluate::Scored> {
        tasks
            .iter()
            .map(|&task| {
                let Played { rollout, score } =
                    self.roll_with(adapted, world, split, task, mode, rng);
                crate::learn::run::evaluate::Scored {
                    task,
                    rollout,
                    score,
                }
            })
            .collect()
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
        self.learner = learner;
        self.predictor = predictor;
        self.asker = asker;
        self.buffer = buffer;
        self.memory = memory;
        self.team = team;
        self.health = health;
        self.params.clone_from(&state.params);
        self.learn_rng = rng(self.seed, LEARN_PURPOSE);
        self.learn_rng.set_word_pos(state.rng_word_pos);
        Ok(())
    }
}
