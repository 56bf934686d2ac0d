//! Rollouts: the policy driving the simulator through one instruction.
//!
//! The agent reads only what [`Encoders::observe`] builds from the simulator's panorama and
//! the instruction text; the episode's goal is never passed in. Whether to ground an object at
//! the end is the task type (a REVERIE-style instruction asks for an object), not the goal.

use rand::RngExt;
use serde::{Deserialize, Serialize};

use super::features::{Encoders, StepObs};
use super::model::{Model, Tape};
use crate::sim::{Action, Sim, Trajectory, observe};
use crate::world::{Episode, InstructionStyle, Lexicon, Scene, Vp};

/// How actions are picked from the policy.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum RolloutMode {
    /// The most probable action (ties: the lowest index).
    Greedy,
    /// A draw from `softmax(scores / temperature)`.
    Sample { temperature: f32 },
}

impl RolloutMode {
    pub fn temperature(self) -> f32 {
        match self {
            RolloutMode::Greedy => 1.0,
            RolloutMode::Sample { temperature } => temperature,
        }
    }
}

impl std::fmt::Display for RolloutMode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            RolloutMode::Greedy => f.write_str("greedy"),
            RolloutMode::Sample { temperature } => write!(f, "sample:{temperature}"),
        }
    }
}

#[derive(Debug, thiserror::Error)]
#[error("invalid rollout mode `{0}` (expected greedy or sample:TEMP with TEMP > 0)")]
pub struct BadRolloutMode(pub String);

impl std::str::FromStr for RolloutMode {
    type Err = BadRolloutMode;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        if s == "greedy" {
            return Ok(RolloutMode::Greedy);
        }
        let t = s
            .strip_prefix("sample:")
            .and_then(|t| t.parse::<f32>().ok())
            .filter(|t| t.is_finite() && *t > 0.0)
            .ok_or_else(|| BadRolloutMode(s.to_string()))?;
        Ok(RolloutMode::Sample { temperature: t })
    }
}

/// What happened in one rollout, for metrics, learners and front ends.
#[derive(Debug, Clone, PartialEq)]
pub struct Rollout {
    pub trajectory: Trajectory,
    /// Viewpoints visited, start first.
    pub path: Vec<Vp>,
    /// Option chosen at each step (the last option of a step is STOP).
    pub actions: Vec<usize>,
    /// Entropy (nats) of each step's action distribution, at temperature 1.
    pub entropies: Vec<f32>,
    /// Probability of the chosen action at each step, at temperature 1.
    pub chosen_probs: Vec<f32>,
    /// The grounded object (scene index) for object-seeking instructions.
    pub predicted_object: Option<usize>,
    /// Grounding option chosen (row among the objects at the final viewpoint).
    pub ground_action: Option<usize>,
}

/// Picks an action given the step index, the current viewpoint, the candidates' viewpoints
/// and the scores. Used by pretraining to mix the expert in; `None` means the rollout mode.
pub type Chooser<'a> = dyn FnMut(usize, Vp, &[Vp], &[f32]) -> Option<usize> + 'a;

/// A model with its reusable buffers.
#[derive(Debug, Clone)]
pub struct Agent {
    pub model: Model,
    pub encoders: Encoders,
    pub step_cap: usize,
    obs: StepObs,
    tokens: Vec<f32>,
    scratch: Vec<f32>,
    pub tape: Tape<f32>,
}

fn pick(
    scores: &[f32],
    mode: RolloutMode,
    rng: &mut impl rand::Rng,
    scratch: &mut Vec<f32>,
) -> usize {
    match mode {
        RolloutMode::Greedy => {
            let mut best = 0;
            for (i, &s) in scores.iter().enumerate() {
                if s > scores[best] {
                    best = i;
                }
            }
            best
        }
        RolloutMode::Sample { temperature } => {
            scratch.clear();
            scratch.extend(scores.iter().map(|s| s / temperature));
            super::ops::softmax_inplace(scratch);
            let x: f32 = rng.random();
            let mut acc = 0.0;
            for (i, &q) in scratch.iter().enumerate() {
                acc += q;
                if x < acc {
                    return i;
                }
            }
            scratch.len() - 1
        }
    }
}

impl Agent {
    pub fn new(model: Model, lexicon: Lexicon, step_cap: usize) -> Self {
        Agent {
            model,
            encoders: Encoders::new(lexicon),
            step_cap,
            obs: StepObs::default(),
            tokens: Vec::new(),
            scratch: Vec::new(),
            tape: Tape::default(),
        }
    }

    /// Runs instruction `k` of `episode` from its start. The tape keeps the forward pass for a
    /// learner's backward pass until the next rollout.
    #[allow(clippy::too_many_arguments)]
    pub fn rollout(
        &mut self,
        params: &[f32],
        scene: &Scene,
        episode: &Episode,
        k: usize,
        mode: RolloutMode,
        rng: &mut impl rand::Rng,
        mut chooser: Option<&mut Chooser<'_>>,
    ) -> Rollout {
        let model = &self.model;
        self.encoders
            .instruction(&episode.instructions[k], &mut self.tokens);
        model.begin(params, &self.tokens, &mut self.tape);
        // A valid start (the world guarantees it) cannot fail here.
        let mut sim = match Sim::new(scene, episode.start(), episode.heading, self.step_cap) {
            Ok(s) => s,
            Err(_) => unreachable!("episode start is a viewpoint of its scene"),
        };
        let mut actions = Vec::new();
        let mut entropies = Vec::new();
        let mut chosen_probs = Vec::new();
        let mut cand_vps = Vec::new();
        while !sim.is_done() {
            let pano = sim.observe();
            self.encoders
                .observe(scene, &pano, sim.path(), &mut self.obs);
            let probs = model.step(params, &self.obs, &mut self.tape);
            entropies.push(
                -probs
                    .iter()
                    .map(|&p| if p > 0.0 { p * p.ln() } else { 0.0 })
                    .sum::<f32>(),
            );
            let step = self.tape.steps.len() - 1;
            let off = self.tape.logit_offset(step);
            let n = self.obs.num_options();
            cand_vps.clear();
            cand_vps.extend(pano.candidates.iter().map(|c| c.viewpoint));
            let logits = &self.tape.logits[off..off + n];
            let forced = chooser
                .as_mut()
                .and_then(|c| c(step, sim.state().viewpoint, &cand_vps, logits));
            let a = forced.unwrap_or_else(|| pick(logits, mode, rng, &mut self.scratch));
            chosen_probs.push(self.tape.step_probs(step)[a]);
            model.act(params, a, &mut self.tape);
            actions.push(a);
            let action = if a == n - 1 {
                Action::Stop
            } else {
                Action::Move(a)
            };
            if sim.step(action).is_err() {
                unreachable!("options come from the simulator's own candidates");
            }
        }
        let mut predicted_object = None;
        let mut ground_action = None;
        if episode.style == InstructionStyle::GoalOriented {
            let end = sim.state().viewpoint;
            let pano = observe(scene, end, sim.state().heading);
            self.encoders
                .observe(scene, &pano, sim.path(), &mut self.obs);
            if model.ground(params, &self.obs, &mut self.tape).is_some() {
                let g = pick(
                    &self.tape.g_probs.iter().map(|p| p.ln()).collect::<Vec<_>>(),
                    mode,
                    rng,
                    &mut self.scratch,
                );
                ground_action = Some(g);
                predicted_object = Some(self.obs.object_ids[g]);
            }
        }
        Rollout {
            trajectory: sim.trajectory(&episode.instr_id(k)),
            path: sim.path().to_vec(),
            actions,
            entropies,
            chosen_probs,
            predicted_object,
            ground_action,
        }
    }

    /// Object rows seen at the final viewpoint of the last rollout (for grounding labels).
    pub fn final_objects(&self) -> &[usize] {
        &self.obs.object_ids
    }
}
