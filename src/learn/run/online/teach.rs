//! Teaching: one answer applied in the order every caller shares ([`Online::teach`]), so a
//! session, its replay and `adapt` cannot each run the protocol their own way.

use rand::RngExt;

use super::{Judged, Label, Learned, Online, rng};
use crate::learn::core::config::Method;
use crate::learn::labels::health::Observed;
use crate::learn::labels::team::UNNAMED;
use crate::learn::update::learner::{DenseReward, Replayed, Signal, Step, UpdateStats};
use crate::learn::update::learner::{tempered_chosen, tempered_ground};
use crate::learn::update::reuse::Entry;
use crate::oracle::{Feedback, Verdict};
use crate::policy::agent::{Decision, Rollout, RolloutMode};
use crate::world::{Episode, Scene, Split, TaskRef, World};

/// One answer to teach: the episode as it was played and judged, the label, and who gave it.
#[derive(Debug, Clone, Copy)]
pub struct Lesson<'a> {
    pub task: TaskRef,
    /// The episode's place in the stream.
    pub index: usize,
    pub rollout: &'a Rollout,
    pub judged: &'a Judged,
    pub label: Label,
    /// The ground truth: only the dense baseline's update and scoring an annotator on a gold
    /// episode read it.
    pub truth: Verdict,
    /// The base policy's success on the episode, when known (the alarm compares with it).
    pub base: Option<bool>,
    /// Whose label it is (for a label merged from votes, the merged label's name).
    pub by: Option<&'a str>,
    /// The answers a merged label came from, each counted for its annotator.
    pub votes: &'a [(&'a str, Feedback)],
    /// A person resumed updates the alarm froze, with this answer.
    pub resumed: bool,
}

impl<'a> Lesson<'a> {
    /// `label` on an episode, from nobody in particular: no votes, no base outcome.
    pub fn new(
        task: TaskRef,
        index: usize,
        rollout: &'a Rollout,
        judged: &'a Judged,
        label: Label,
        truth: Verdict,
    ) -> Lesson<'a> {
        Lesson {
            task,
            index,
            rollout,
            judged,
            label,
            truth,
            base: None,
            by: None,
            votes: &[],
            resumed: false,
        }
    }
}

/// What [`Online::teach`] did: the update, and what the plasticity alarm saw.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Taught {
    pub learned: Learned,
    pub observed: Observed,
}

impl Online {
    /// Teaches one answer, in this order: a resume (if the person gave one) unfreezes
    /// updates; the label is weighed and learned from ([`Online::learn`]); the walk joins
    /// the map (`--map on`); each vote of a merged label is counted for its annotator
    /// (scored on a gold episode); and a gold episode's outcome, beside the base policy's,
    /// goes to the plasticity alarm. The order is part of what a replay reproduces.
    pub fn teach(&mut self, world: &World, split: Split, l: Lesson<'_>) -> Taught {
        if l.resumed {
            self.resume();
        }
        let learned = self.learn(
            world, split, l.task, l.index, l.rollout, l.judged, l.label, l.truth, l.by,
        );
        // What the agent saw on its walk, whatever was said about it (and even while the
        // alarm holds updates: an observation is not a label).
        if let Some(map) = &mut self.map {
            map.record(world, split, l.task, l.index, &l.rollout.path);
        }
        let gold = learned.gold.then_some(l.truth);
        for &(who, f) in l.votes {
            self.count_answer(who, f, gold);
        }
        let observed = match l.base {
            Some(base) => self.observe_gold(l.index, l.truth.success, base),
            None => Observed::default(),
        };
        Taught { learned, observed }
    }

    /// The outcome of gold episode `index` (the adapted policy's success and the base
    /// policy's on it) for the plasticity alarm; called after the update. Nothing for
    /// an episode that is not gold.
    fn observe_gold(&mut self, index: usize, adapted: bool, base: bool) -> Observed {
        match self.is_gold(index) {
            true => self.health.observe(index, adapted, base, &self.config.team),
            false => Observed::default(),
        }
    }

    /// A person resumes updates the alarm froze.
    fn resume(&mut self) {
        self.health.resume();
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

    /// One update from the episode [`Online::play`] just rolled out, judged by
    /// [`Online::judge`]. `truth` reaches only the dense-reward baseline (Table 7's
    /// comparison), with the distances to the goal; every other learner sees the trajectory
    /// and the label alone. An answered label also trains the predictor and, with
    /// `--replay K`, joins the reuse buffer and is followed by K updates on labels from it.
    ///
    /// With gold episodes, an answer is first weighed ([`crate::learn::labels::team`]): `by`
    /// (the annotator's name) is scored on a gold episode against `truth`, and the update is
    /// scaled by their weight; an answer of weight 0 is counted but not applied (no update,
    /// predictor or memory). While the plasticity alarm has frozen updates
    /// ([`crate::learn::labels::health`]), no label is applied, a person's or the
    /// predictor's.
    #[allow(clippy::too_many_arguments)]
    fn learn(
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
        let step = Step {
            model: &self.model,
            params: &mut self.params,
            tape: &mut self.agent.tape,
            rollout,
            rng: &mut self.learn_rng,
        };
        self.learner.update(step, signal)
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
        let step = Step {
            model: &self.model,
            params: &mut self.params,
            tape: &mut self.agent.tape,
            rollout: &rollout,
            rng: &mut self.learn_rng,
        };
        self.learner.replay(step, label);
    }
}
