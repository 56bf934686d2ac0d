//! Imitation pretraining of the base policy from the shortest-path expert on the train split.
//!
//! DAgger-style: each rollout follows the expert with probability `teacher` (annealed from
//! `teacher_start` to `teacher_end` over the epochs) and otherwise a draw from the policy, so
//! the policy also sees the states its own mistakes lead to; the label at every visited state
//! is the expert's next move from there (a shortest-path hop towards the goal, or STOP at it),
//! and for object instructions the target among the objects seen at the final viewpoint.
//! The loss is cross-entropy on those labels, minimised with Adam in mini-batches.
//!
//! The graph policy's expert is re-planned from the map at every decision
//! ([`expert_choice`]): the frontier node that starts a shortest path to the goal through what
//! the agent may walk, or STOP at the goal. When the policy's own moves have already passed
//! the goal, no move is right in the graph action space (visited nodes are not options), so
//! that decision gets no label and the episode is ended by STOP (at the best STOP score).

use rand::seq::SliceRandom;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::learn::core::optim::{Adam, clip_norm};
use crate::learn::run::evaluate::{evaluate, target_object};
use crate::metrics::{Metrics, summarize};
use crate::policy::agent::{Agent, Decision, RolloutMode};
use crate::policy::graph::{Expert, expert_choice};
use crate::policy::model::Model;
use crate::world::{Split, World};

/// A decision the expert gives no label for ([`Expert::Behind`]).
const NO_LABEL: usize = usize::MAX;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PretrainConfig {
    pub epochs: usize,
    pub batch: usize,
    pub lr: f32,
    pub teacher_start: f32,
    pub teacher_end: f32,
    pub grad_clip: f32,
    pub seed: u64,
}

impl Default for PretrainConfig {
    fn default() -> Self {
        PretrainConfig {
            epochs: 20,
            batch: 16,
            lr: 3e-3,
            teacher_start: 1.0,
            teacher_end: 0.2,
            grad_clip: 5.0,
            seed: 0,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpochStats {
    pub epoch: usize,
    pub loss: f64,
    /// Fraction of steps where the policy's most probable action was the expert's.
    pub accuracy: f64,
    pub teacher: f32,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PretrainReport {
    pub epochs: Vec<EpochStats>,
    pub val_seen: Metrics,
    pub val_unseen: Metrics,
    pub seconds: f64,
}

/// Progress callback: (tasks done, tasks total, running loss) → whether to go on (`false`
/// stops the training after this batch, and [`pretrain`] gives `None`).
pub type Progress<'a> = dyn FnMut(usize, usize, f64) -> bool + 'a;

pub fn pretrain(
    world: &World,
    agent: &mut Agent,
    config: &PretrainConfig,
    progress: &mut Progress<'_>,
) -> Option<(Vec<f32>, PretrainReport)> {
    let started = std::time::Instant::now();
    let model: Model = agent.model.clone();
    let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
    let mut params = model.init_params(&mut rng);
    let mut adam = Adam::new(params.len(), config.lr);
    let mut grads = vec![0f32; params.len()];
    let mut tasks = world.tasks(Split::Train);
    let total = tasks.len() * config.epochs;
    let mut done = 0;
    let mut epochs = Vec::new();
    let mut labels: Vec<usize> = Vec::new();
    for epoch in 0..config.epochs {
        tasks.shuffle(&mut rng);
        let frac = if config.epochs > 1 {
            epoch as f32 / (config.epochs - 1) as f32
        } else {
            1.0
        };
        let teacher = config.teacher_start + (config.teacher_end - config.teacher_start) * frac;
        let (mut loss_sum, mut steps, mut hits) = (0f64, 0usize, 0usize);
        for batch in tasks.chunks(config.batch) {
            grads.fill(0.0);
            for &task in batch {
                let (ep, scene) = world.episode(Split::Train, task);
                let goal = ep.goal_viewpoint();
                labels.clear();
                let mut coin = ChaCha8Rng::seed_from_u64(rng.random());
                let mut expert = |d: &Decision<'_>| {
                    let stop = d.options.len();
                    let label = match d.map {
                        // The graph policy: re-planned from the map as it stands.
                        Some(map) => match expert_choice(scene, map, d.here, goal) {
                            Expert::Stop => stop,
                            Expert::Go(i) => i,
                            Expert::Behind => NO_LABEL,
                        },
                        None if d.here == goal => stop,
                        None => {
                            let next = scene.graph.shortest_path(d.here, goal).map(|p| p[1]);
                            next.and_then(|n| d.options.iter().position(|&c| c == n))
                                .unwrap_or(stop)
                        }
                    };
                    labels.push(label);
                    if label == NO_LABEL {
                        return Some(stop);
                    }
                    coin.random_bool(teacher as f64).then_some(label)
                };
                let sample = RolloutMode::Sample { temperature: 1.0 };
                agent.rollout(
                    &params,
                    scene,
                    ep,
                    task.instruction,
                    sample,
                    &mut rng,
                    Some(&mut expert),
                );
                let tape = &mut agent.tape;
                tape.zero_loss_grads();
                for (i, &label) in labels.iter().enumerate() {
                    if label == NO_LABEL {
                        continue;
                    }
                    let off = tape.logit_offset(i);
                    let n = tape.steps[i].n_opt;
                    let probs = tape.step_probs(i);
                    loss_sum -= (probs[label].max(1e-12) as f64).ln();
                    let best = (0..n).fold(0, |b, j| if probs[j] > probs[b] { j } else { b });
                    hits += usize::from(best == label);
                    steps += 1;
                    for j in 0..n {
                        tape.dlogits[off + j] =
                            tape.probs[off + j] - if j == label { 1.0 } else { 0.0 };
                    }
                }
                if let (Some(target), true) =
                    (target_object(world, Split::Train, task), tape.grounded())
                    && let Some(row) = agent.final_objects().iter().position(|&o| o == target)
                {
                    let tape = &mut agent.tape;
                    let k = tape.g_probs.len();
                    tape.d_ground.resize(k, 0.0);
                    for o in 0..k {
                        tape.d_ground[o] = tape.g_probs[o] - if o == row { 1.0 } else { 0.0 };
                    }
                }
                let scale = 1.0 / batch.len() as f32;
                for x in agent
                    .tape
                    .dlogits
                    .iter_mut()
                    .chain(agent.tape.d_ground.iter_mut())
                {
                    *x *= scale;
                }
                model.backward(&params, &mut agent.tape, &mut grads, true);
                done += 1;
            }
            clip_norm(&mut grads, config.grad_clip);
            adam.step(&mut params, &grads);
            if !progress(done, total, loss_sum / steps.max(1) as f64) {
                return None;
            }
        }
        epochs.push(EpochStats {
            epoch,
            loss: loss_sum / steps.max(1) as f64,
            accuracy: hits as f64 / steps.max(1) as f64,
            teacher,
        });
    }
    let mut eval_rng = ChaCha8Rng::seed_from_u64(config.seed ^ 0xe7a1);
    let mut metrics = |split: Split| {
        let tasks = world.tasks(split);
        let scored = evaluate(
            agent,
            &params,
            world,
            split,
            &tasks,
            RolloutMode::Greedy,
            &mut eval_rng,
        );
        summarize(&scored.iter().map(|s| s.score.clone()).collect::<Vec<_>>())
    };
    let val_seen = metrics(Split::ValSeen);
    let val_unseen = metrics(Split::ValUnseen);
    let report = PretrainReport {
        epochs,
        val_seen,
        val_unseen,
        seconds: started.elapsed().as_secs_f64(),
    };
    Some((params, report))
}
