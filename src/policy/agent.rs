//! Rollouts: the policy driving the simulator through one instruction.
//!
//! The agent reads only what [`Encoders::observe`] builds from the simulator's panorama and
//! the instruction text; the episode's goal is never passed in. Whether to ground an object at
//! the end is the task type (a REVERIE-style instruction asks for an object), not the goal.

use std::sync::Arc;

use rand::RngExt;
use serde::{Deserialize, Serialize};

use super::features::{Encoders, StepObs};
use super::graph::TopoMap;
use super::model::{Model, PolicyKind, Tape};
use super::recall::{Adjacency, Recall, Shaped};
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
    /// Viewpoints visited, start first: every one walked, the graph policy's backtracking
    /// included.
    pub path: Vec<Vp>,
    /// Which policy made it (the graph policy's options are its map's frontier).
    pub kind: PolicyKind,
    /// Option chosen at each decision (the last option of a decision is STOP).
    pub actions: Vec<usize>,
    /// Index into `path` where each decision was made: `0, 1, 2, …` for the local policy,
    /// whose every decision is one hop; the graph policy may walk several hops per decision.
    pub decisions: Vec<usize>,
    /// Entropy (nats) of each step's action distribution, at temperature 1.
    pub entropies: Vec<f32>,
    /// Probability of the chosen action at each step, at temperature 1.
    pub chosen_probs: Vec<f32>,
    /// The grounded object (scene index) for object-seeking instructions.
    pub predicted_object: Option<usize>,
    /// Grounding option chosen (row among the objects at the final viewpoint).
    pub ground_action: Option<usize>,
    /// The graph policy's options at each decision, STOP excluded (its map's frontier, then
    /// any place memory recalled); empty for the local policy.
    pub options: Vec<Vec<Vp>>,
    /// The decisions memory shaped ([`crate::policy::recall`]); empty without memory.
    pub shaped: Vec<Shaped>,
    /// The walked edges memory or the map knew in this house before this episode (both
    /// directions; empty without either): what front ends draw as the remembered map,
    /// apart from this walk.
    pub remembered: Arc<Adjacency>,
}

/// What a [`Chooser`] is shown at each decision.
#[derive(Debug, Clone, Copy)]
pub struct Decision<'a> {
    /// Decision index (0-based).
    pub step: usize,
    /// Where the agent stands.
    pub here: Vp,
    /// The options' viewpoints, STOP excluded (the last option is STOP).
    pub options: &'a [Vp],
    /// The options' scores (logits), STOP last.
    pub scores: &'a [f32],
    /// The graph policy's map (visited and frontier); `None` for the local policy.
    pub map: Option<&'a TopoMap>,
}

/// Picks an action at a decision. Used by pretraining to mix the expert in and by label
/// reuse to replay recorded actions; `None` means the rollout mode.
pub type Chooser<'a> = dyn FnMut(&Decision<'_>) -> Option<usize> + 'a;

/// A [`Chooser`] that takes `rollout`'s decisions again, for asking what the policy thinks
/// of a walk now. A decision is the option it chose, found by its viewpoint among the
/// options as they are now, or STOP: the graph policy's options move when memory changes
/// (a recalled place added or gone), so a stored index may name another place, or none
/// at all. Where the recorded choice is no longer offered the chooser gives `None` (the
/// rollout mode decides), and the caller sees a path that is not the recorded one.
pub fn replaying(rollout: &Rollout) -> impl FnMut(&Decision<'_>) -> Option<usize> + '_ {
    move |d: &Decision<'_>| {
        let &a = rollout.actions.get(d.step)?;
        let stop = d.scores.len().checked_sub(1)?;
        let Some(then) = rollout.options.get(d.step) else {
            // The local policy: its options are the panorama's, fixed by where it stands.
            return (a <= stop).then_some(a);
        };
        match then.get(a) {
            None => Some(stop),
            Some(v) => d.options.iter().position(|o| o == v),
        }
    }
}

/// A model with its reusable buffers.
#[derive(Debug, Clone)]
pub struct Agent {
    pub model: Model,
    pub encoders: Encoders,
    pub step_cap: usize,
    obs: StepObs,
    /// The graph policy's panorama observation, before the map turns it into options.
    local: StepObs,
    map: TopoMap,
    /// Memory's recalled places, as observed when the agent stood there.
    views: Vec<(Vp, StepObs)>,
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
            local: StepObs::default(),
            map: TopoMap::default(),
            views: Vec::new(),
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
        chooser: Option<&mut Chooser<'_>>,
    ) -> Rollout {
        self.rollout_recalling(params, scene, episode, k, mode, rng, chooser, None)
    }

    /// [`Agent::rollout`] reading memory's `recall` for this instruction (its evidence
    /// offsets the option scores, its walked edges extend the known routes, see
    /// [`super::recall`]); `None` or an empty recall is the rollout without memory.
    #[allow(clippy::too_many_arguments)]
    pub fn rollout_recalling(
        &mut self,
        params: &[f32],
        scene: &Scene,
        episode: &Episode,
        k: usize,
        mode: RolloutMode,
        rng: &mut impl rand::Rng,
        chooser: Option<&mut Chooser<'_>>,
        recall: Option<&Recall>,
    ) -> Rollout {
        let recall = recall.filter(|r| !r.is_empty() || !r.walked.is_empty());
        let mut rollout = match self.model.kind() {
            PolicyKind::Graph => {
                self.rollout_graph(params, scene, episode, k, mode, rng, chooser, recall)
            }
            PolicyKind::Local => {
                self.rollout_local(params, scene, episode, k, mode, rng, chooser, recall)
            }
        };
        if let Some(r) = recall {
            rollout.remembered = Arc::clone(&r.walked);
        }
        rollout
    }

    #[allow(clippy::too_many_arguments)]
    fn rollout_local(
        &mut self,
        params: &[f32],
        scene: &Scene,
        episode: &Episode,
        k: usize,
        mode: RolloutMode,
        rng: &mut impl rand::Rng,
        mut chooser: Option<&mut Chooser<'_>>,
        recall: Option<&Recall>,
    ) -> Rollout {
        let mut sim = self.begin(params, scene, episode, k, self.step_cap);
        let model = &self.model;
        let mut trace = Trace::default();
        let mut cand_vps = Vec::new();
        let toward = recall.and_then(Recall::toward);
        while !sim.is_done() {
            let pano = sim.observe();
            self.encoders
                .observe(scene, &pano, sim.path(), &mut self.obs);
            cand_vps.clear();
            cand_vps.extend(pano.candidates.iter().map(|c| c.viewpoint));
            let here = sim.state().viewpoint;
            let via = toward.as_ref().and_then(|t| {
                let hops = pano.candidates.iter().map(|c| (c.viewpoint, c.distance));
                Some((t.next_hop(here, hops)?, t.cue))
            });
            if let Some(r) = recall {
                let n = cand_vps.len() + 1;
                self.obs.bias.clear();
                self.obs.bias.resize(n, 0.0);
                if let Some((j, best)) = via {
                    self.obs.bias[j] = r.weight * best.success;
                }
                self.obs.bias[n - 1] = r.stop_bias(here);
            }
            if model.has_places() {
                super::features::place_inputs(scene, here, &cand_vps, &mut self.obs);
            }
            let (a, _) = decide(
                Scored {
                    model,
                    params,
                    obs: &self.obs,
                    here,
                    options: &cand_vps,
                    map: None,
                },
                &mut self.tape,
                &mut self.scratch,
                mode,
                rng,
                &mut chooser,
                &mut trace,
            );
            let n = self.obs.num_options();
            if let Some(r) = recall {
                let decision = trace.actions.len() - 1;
                let shaped = match via {
                    Some((j, best)) if a == j => Some(Shaped {
                        decision,
                        viewpoint: best.viewpoint,
                        here: false,
                        source: best.source.clone(),
                    }),
                    _ => stop_shaped(r, here, decision, a == n - 1),
                };
                trace.shaped.extend(shaped);
            }
            let action = if a == n - 1 {
                Action::Stop
            } else {
                Action::Move(a)
            };
            if sim.step(action).is_err() {
                unreachable!("options come from the simulator's own candidates");
            }
        }
        trace.decisions = (0..trace.actions.len()).collect();
        self.finish(params, scene, episode, k, mode, rng, sim, trace)
    }

    /// Encodes instruction `k` of `episode` onto a fresh tape and puts the agent at its start.
    fn begin<'s>(
        &mut self,
        params: &[f32],
        scene: &'s Scene,
        episode: &Episode,
        k: usize,
        cap: usize,
    ) -> Sim<'s> {
        self.encoders
            .instruction(&episode.instructions[k], &mut self.tokens);
        self.model.begin(params, &self.tokens, &mut self.tape);
        // A valid start (the world guarantees it) cannot fail here.
        match Sim::new(scene, episode.start(), episode.heading, cap) {
            Ok(s) => s,
            Err(_) => unreachable!("episode start is a viewpoint of its scene"),
        }
    }

    /// Grounding at the final viewpoint (object instructions) and the rollout record.
    #[allow(clippy::too_many_arguments)]
    fn finish(
        &mut self,
        params: &[f32],
        scene: &Scene,
        episode: &Episode,
        k: usize,
        mode: RolloutMode,
        rng: &mut impl rand::Rng,
        sim: Sim<'_>,
        trace: Trace,
    ) -> Rollout {
        let model = &self.model;
        let mut predicted_object = None;
        let mut ground_action = None;
        if episode.style == InstructionStyle::GoalOriented {
            let end = sim.state().viewpoint;
            let pano = observe(scene, end, sim.state().heading);
            self.encoders
                .observe_as(model.kind(), scene, &pano, sim.path(), &mut self.obs);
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
            kind: model.kind(),
            actions: trace.actions,
            decisions: trace.decisions,
            entropies: trace.entropies,
            chosen_probs: trace.chosen_probs,
            predicted_object,
            ground_action,
            options: trace.options,
            shaped: trace.shaped,
            remembered: Arc::default(),
        }
    }

    /// The graph policy's rollout ([`super::graph`]): decisions over the map's frontier and
    /// STOP, each walked along the shortest known route; the end is the visited viewpoint
    /// with the highest STOP probability, or a goal the map recalled ([`Recall::commit`]),
    /// which the rollout walks to and stops at once it is chosen.
    #[allow(clippy::too_many_arguments)]
    fn rollout_graph(
        &mut self,
        params: &[f32],
        scene: &Scene,
        episode: &Episode,
        k: usize,
        mode: RolloutMode,
        rng: &mut impl rand::Rng,
        mut chooser: Option<&mut Chooser<'_>>,
        recall: Option<&Recall>,
    ) -> Rollout {
        // The simulator's own cap never binds: decisions are capped here, and a walk is
        // at most one hop per viewpoint of the scene.
        let walk_cap = (self.step_cap + 1) * scene.viewpoints.len().max(1);
        let mut sim = self.begin(params, scene, episode, k, walk_cap);
        self.map.clear();
        if let Some(r) = recall {
            self.recall_views(scene, r);
            self.map.remember(r, &self.views);
        }
        let model = &self.model;
        let mut trace = Trace::default();
        let mut cand_vps = Vec::new();
        // STOP probability where each decision was made (DUET's stop scores).
        let mut stop_scores: Vec<(Vp, f32)> = Vec::new();
        loop {
            let here = sim.state().viewpoint;
            let pano = sim.observe();
            cand_vps.clear();
            cand_vps.extend(pano.candidates.iter().map(|c| c.viewpoint));
            self.encoders
                .observe_as(PolicyKind::Graph, scene, &pano, sim.path(), &mut self.local);
            self.map.arrive(scene, here, &cand_vps, &self.local);
            self.map.observe_options(
                scene,
                here,
                sim.state().heading,
                &cand_vps,
                &self.local,
                &mut self.obs,
            );
            if let Some(r) = recall {
                self.obs.bias.clear();
                self.obs
                    .bias
                    .extend(self.map.options.iter().map(|&v| r.go_bias(v)));
                self.obs.bias.push(r.stop_bias(here));
            }
            if model.has_places() {
                super::features::place_inputs(scene, here, &self.map.options, &mut self.obs);
            }
            trace.options.push(self.map.options.clone());
            let scored = Scored {
                model,
                params,
                obs: &self.obs,
                here,
                options: &self.map.options,
                map: Some(&self.map),
            };
            let (a, stop) = decide(
                scored,
                &mut self.tape,
                &mut self.scratch,
                mode,
                rng,
                &mut chooser,
                &mut trace,
            );
            let n = self.obs.num_options();
            if let Some(r) = recall {
                let decision = trace.actions.len() - 1;
                let shaped = match self.map.options.get(a) {
                    Some(&v) if r.go_bias(v) != 0.0 => r.cue(v).map(|c| Shaped {
                        decision,
                        viewpoint: v,
                        here: false,
                        source: c.source.clone(),
                    }),
                    _ => stop_shaped(r, here, decision, a + 1 == n),
                };
                trace.shaped.extend(shaped);
            }
            stop_scores.push((here, stop));
            trace.decisions.push(sim.path().len() - 1);
            // A candidate goal the map recalled: go there and stop. On REVERIE val_seen
            // streams, seeds 1–3 (places + memory + map): going there to decide again, 41.56 /
            // 45.94 stream / held-out SR; stopping there, 43.59 / 48.83 (before labels
            // counted); with labels counted, stopping there always 49.63 / 57.52, only from
            // evidence 0.8 up 48.72 / 52.93, from 1.0 up 45.32 / 50.98.
            let goal = self
                .map
                .options
                .get(a)
                .copied()
                .filter(|&v| recall.is_some_and(|r| r.commit && r.go_bias(v) > 0.0));
            let end = match goal {
                Some(v) => v,
                None => {
                    if a + 1 < n {
                        let route = self.map.route(self.map.options[a]).map(|(p, _)| p);
                        walk(&mut sim, route.as_deref().unwrap_or(&[]));
                        if trace.actions.len() < self.step_cap {
                            continue;
                        }
                        // Capped: this viewpoint was never scored, so the end is among the
                        // others.
                        self.map.stand(scene, sim.state().viewpoint);
                    }
                    stop_scores
                        .iter()
                        .fold(None::<(Vp, f32)>, |b, &(v, p)| match b {
                            Some((_, bp)) if bp >= p => b,
                            _ => Some((v, p)),
                        })
                        .map_or(here, |(v, _)| v)
                }
            };
            let route = self.map.route(end).map(|(p, _)| p);
            walk(&mut sim, route.as_deref().unwrap_or(&[]));
            if sim.step(Action::Stop).is_err() {
                unreachable!("the walk never reaches the simulator's cap");
            }
            break;
        }
        self.finish(params, scene, episode, k, mode, rng, sim, trace)
    }

    /// The graph observations at the strongest remembered successes (at most
    /// [`super::recall::RECALLED_OPTIONS`]) into `self.views`: what the agent saw
    /// when it stood there, word matches read against the current instruction. (The
    /// simulator is deterministic, so looking again is remembering what it saw.)
    fn recall_views(&mut self, scene: &Scene, recall: &Recall) {
        let mut best: Vec<&super::recall::Cue> = recall
            .cues
            .iter()
            .filter(|c| recall.pull(c) > 0.0)
            .collect();
        best.sort_by(|a, b| {
            recall
                .pull(b)
                .total_cmp(&recall.pull(a))
                .then(a.viewpoint.cmp(&b.viewpoint))
        });
        best.truncate(super::recall::RECALLED_OPTIONS);
        self.views.resize_with(best.len(), Default::default);
        for (slot, cue) in self.views.iter_mut().zip(best) {
            let pano = observe(scene, cue.viewpoint, 0.0);
            slot.0 = cue.viewpoint;
            self.encoders
                .observe_as(PolicyKind::Graph, scene, &pano, &[], &mut slot.1);
        }
    }

    /// Object rows seen at the final viewpoint of the last rollout (for grounding labels).
    pub fn final_objects(&self) -> &[usize] {
        &self.obs.object_ids
    }
}

/// What a rollout records per decision, as it goes.
#[derive(Debug, Default)]
struct Trace {
    actions: Vec<usize>,
    decisions: Vec<usize>,
    entropies: Vec<f32>,
    chosen_probs: Vec<f32>,
    options: Vec<Vec<Vp>>,
    shaped: Vec<Shaped>,
}

/// Memory shaped a decision at `here` through STOP: STOP was chosen with a remembered
/// success here, or declined with a remembered fail here.
fn stop_shaped(recall: &Recall, here: Vp, decision: usize, stopped: bool) -> Option<Shaped> {
    let bias = recall.stop_bias(here);
    let counts = if stopped { bias > 0.0 } else { bias < 0.0 };
    if !counts {
        return None;
    }
    Some(Shaped {
        decision,
        viewpoint: here,
        here: true,
        source: recall.cue(here)?.source.clone(),
    })
}

/// A decision about to be made: the model, what it scores, and what a chooser is shown.
struct Scored<'a> {
    model: &'a Model,
    params: &'a [f32],
    obs: &'a StepObs,
    here: Vp,
    options: &'a [Vp],
    map: Option<&'a TopoMap>,
}

/// One decision of either policy: the model scores the options, the chooser (or the rollout
/// mode) picks one, the tape records it, and `trace` its action, entropy and probability.
/// Returns the action and STOP's probability.
fn decide(
    d: Scored<'_>,
    tape: &mut Tape<f32>,
    scratch: &mut Vec<f32>,
    mode: RolloutMode,
    rng: &mut impl rand::Rng,
    chooser: &mut Option<&mut Chooser<'_>>,
    trace: &mut Trace,
) -> (usize, f32) {
    let probs = d.model.step(d.params, d.obs, tape);
    trace.entropies.push(
        -probs
            .iter()
            .map(|&p| if p > 0.0 { p * p.ln() } else { 0.0 })
            .sum::<f32>(),
    );
    let n = d.obs.num_options();
    let stop = probs[n - 1];
    let step = tape.steps.len() - 1;
    let off = tape.logit_offset(step);
    let logits = &tape.logits[off..off + n];
    let decision = Decision {
        step,
        here: d.here,
        options: d.options,
        scores: logits,
        map: d.map,
    };
    // A chooser's index past the options would credit the update to an action never
    // offered; it is ignored, and the caller sees the walk it did not ask for.
    let forced = chooser
        .as_mut()
        .and_then(|c| c(&decision))
        .filter(|&a| a < n);
    let a = forced.unwrap_or_else(|| pick(logits, mode, rng, scratch));
    trace.chosen_probs.push(tape.step_probs(step)[a]);
    d.model.act(d.params, a, tape);
    trace.actions.push(a);
    (a, stop)
}

/// Walks `route` (its first viewpoint is where the simulator stands) hop by hop.
fn walk(sim: &mut Sim<'_>, route: &[Vp]) {
    for &next in route.iter().skip(1) {
        let Some(i) = sim.candidates().iter().position(|c| c.viewpoint == next) else {
            unreachable!("map routes follow the navigation graph");
        };
        if sim.step(Action::Move(i)).is_err() {
            unreachable!("the walk never reaches the simulator's cap");
        }
    }
}
