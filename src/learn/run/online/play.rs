//! Playing: the adapted or the base policy on an episode, scored against the ground truth
//! (for metrics, never for the learner); the predictor's judgement before anyone labels it;
//! and the echo of what an update did to STOP where the agent ended.

use super::{Judged, Online, Played, episode_rng};
use crate::learn::core::config::DEFAULT_MEMORY_WEIGHT;
use crate::learn::labels::predictor::features;
use crate::learn::labels::query::Query;
use crate::learn::run::evaluate::Scored;
use crate::metrics::score_episode;
use crate::policy::agent::{Agent, Rollout, RolloutMode, replaying};
use crate::policy::recall::Recall;
use crate::world::{Split, TaskRef, World};

impl Online {
    /// The predictor's guess and the query decision for the episode [`Online::play`] just
    /// rolled out (its forward pass on the tape), `remaining` stream episodes being left
    /// including this one. Changes nothing: [`Online::teach`] records the decision.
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

    /// What memory and the map recall for `task` (none without either), their derived
    /// indexes brought up to date first.
    fn recall(&mut self, world: &World, split: Split, task: TaskRef) -> Option<Recall> {
        let weight = self
            .config
            .memory
            .or(self.config.map.then_some(DEFAULT_MEMORY_WEIGHT))?;
        let mut recall = match self.memory.as_mut() {
            Some(m) => {
                m.prepare(world, split);
                m.recall(world, split, task, weight)
            }
            None => Recall {
                weight,
                ..Recall::default()
            },
        };
        if let Some(map) = self.map.as_mut() {
            map.prepare(world);
            map.shape(world, split, task, &mut recall);
        }
        Some(recall)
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
    /// tape for [`Online::teach`].
    pub fn play(&mut self, world: &World, split: Split, task: TaskRef, index: usize) -> Played {
        self.roll(true, world, split, task, index, self.mode)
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
    ) -> Vec<Scored> {
        tasks
            .iter()
            .map(|&task| {
                let Played { rollout, score } =
                    self.roll_with(adapted, world, split, task, mode, rng);
                Scored {
                    task,
                    rollout,
                    score,
                }
            })
            .collect()
    }
}
