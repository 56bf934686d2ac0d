//! Rolling a policy out on a list of tasks and scoring each episode (held-out scoring, the
//! base policy's figures, pretraining's validation).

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
            let (ep, scene) = world.episode(split, task);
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
    match world.episode(split, task).0.goal {
        Goal::Object { object, .. } => Some(object),
        Goal::Viewpoint => None,
    }
}
