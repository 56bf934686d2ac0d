//! Learning: imitation pretraining of the base policy, and (later) the test-time learners.

pub mod adapt;
pub mod base;
pub mod experiment;
pub mod online;
pub mod optim;
pub mod pretrain;
pub mod tta;

use crate::metrics::{EpisodeScore, score_episode};
use crate::policy::agent::{Agent, Rollout, RolloutMode};
use crate::world::{Goal, Split, TaskRef, World};

/// One scored rollout.
#[derive(Debug, Clone)]
pub struct Scored {
    pub task: TaskRef,
    pub rollout: Rollout,
    pub score: EpisodeScore,
}

/// Rolls out `params` on `tasks` of `split` and scores each against the ground truth (the
/// metrics read goals; the agent does not).
pub fn evaluate(
    agent: &mut Agent,
    params: &[f32],
    world: &World,
    split: Split,
    tasks: &[TaskRef],
    mode: RolloutMode,
    rng: &mut impl rand::Rng,
) -> Vec<Scored> {
    tasks
        .iter()
        .map(|&task| {
            let ep = &world.episodes(split)[task.episode];
            let scene = &world.scenes[ep.scene];
            let rollout = agent.rollout(params, scene, ep, task.instruction, mode, rng, None);
            let score = score_episode(scene, ep, &rollout.path, rollout.predicted_object);
            Scored {
                task,
                rollout,
                score,
            }
        })
        .collect()
}

/// The object the episode asks for, if any (ground truth: for labels and metrics only).
pub fn target_object(world: &World, split: Split, task: TaskRef) -> Option<usize> {
    match world.episodes(split)[task.episode].goal {
        Goal::Object { object, .. } => Some(object),
        Goal::Viewpoint => None,
    }
}
