//! A memory of labelled episodes (`--memory on`; beyond the paper): what a person said,
//! where the agent stopped, the instruction's words, and the path the agent itself walked,
//! kept per house and read by later episodes in the same house through
//! [`crate::policy::recall::Recall`].
//!
//! Why: the val-unseen streams ask about a few houses again and again (85 % of REVERIE's
//! episodes ask for an object an earlier episode asked for), and the policy's inputs are
//! generic (object names, headings, word matches), so a label can move its weights only
//! toward generic behaviour. A label the memory keeps is specific: "success here for these
//! words".
//!
//! What it keeps is only what a real agent could: the label, the viewpoint ids it stood at,
//! the instruction text. Never the goal, and never the simulator's graph beyond the edges it
//! walked (their lengths are what it walked). Only answered labels are remembered (a person's
//! or an oracle's), not the predictor's guesses for episodes nobody was asked about.
//!
//! How an instruction is matched to a remembered one: their object words
//! ([`Encoders::object_words`]) are compared with [`Lexicon::relatedness`] (WordNet's
//! synonyms and kinds on real scans; the memory keeps each word's [`Concept`], so a recall
//! looks nothing up twice), and the relevance is the soft overlap
//! `(Σ_{a∈A} max_b r(a,b) + Σ_{b∈B} max_a r(a,b)) / (|A| + |B|)`: 1 for the same words,
//! about the share of words they have in common otherwise. That is all for instructions
//! that name their goal (REVERIE's). Route instructions (R2R's) name the rooms on the way,
//! so they are matched by their last words ([`ROUTE_TAIL`]), where they say where the route
//! ends, and only two kinds of remembered episode count for them: one from the same start
//! (from [`ROUTE_RELEVANT`], with [`SAME_START`] added), and one from another start that
//! stopped where a route from this start can end, a walked length from it within the
//! training routes' [`ROUTE_REACH`] (from [`ROUTE_ELSEWHERE`]); their evidence about
//! stopping weighs [`STOP_GAIN`] times. A remembered episode
//! counts from [`RELEVANT`] up (below it, it only contributes its walked edges), and a
//! success only within [`MARGIN`] of the best-matching one. Both were chosen on REVERIE
//! val_seen streams (relevance 0.2 against 0.1–0.5; an inverse-document-frequency
//! weighting of the words and matching only the instructions' last thirds were tried there
//! and did worse).
//!
//! The memory is learner state: [`Memory::state`] writes it into the learner map (keys
//! `memory.*`), so undo, checkpoints, reopen and replay restore it exactly, and a learner
//! without memory writes no key at all (its sessions and reports are unchanged). Each house
//! keeps at most [`PER_HOUSE`] episodes, the oldest going first. Reading it
//! ([`Memory::recall`]) changes nothing, which is what held-out scoring relies on.

use std::collections::{BTreeMap, HashMap, VecDeque};
use std::sync::{Arc, OnceLock};

use super::walked::Walked;
use crate::learn::core::{LearnError, LearnerState, take};
use crate::oracle::Feedback;
use crate::policy::Encoders;
use crate::policy::recall::{Cue, Recall, Source, walked_distances};
use crate::world::lexicon::Concept;
use crate::world::{InstructionStyle, Lexicon, Scene, Split, TaskRef, Vp, World};

/// Episodes kept per house.
pub const PER_HOUSE: usize = 256;

/// Relevance from which a remembered episode is evidence for or against its stop.
pub const RELEVANT: f32 = 0.2;

/// A remembered success counts only within this much relevance of the best one for the
/// instruction (chosen on REVERIE val_seen streams: 0.15 against 0.05 and none).
pub const MARGIN: f32 = 0.15;

/// Relevance a remembered episode gains, for a route instruction, when it started where
/// this one starts. The start is what the agent itself observes first (the viewpoint id the
/// simulator reports), and R2R gives each path three instructions from one start. Route
/// instructions name the rooms on the way, not the goal, so their words alone pick no
/// remembered stop (a house's other routes pass the same rooms: R2R val_seen held-out Δ SR
/// −7.17 with word matching alone); the start is the agent's evidence that it is asked
/// this route again. Instructions that name their goal (REVERIE's) keep words alone:
/// another path from the same start asks for another object, and on synth:7 seeds 1–3 the
/// start there cost held-out SR (−1.46 against +6.60 with route instructions only). Not a
/// path identity: on R2R val_unseen 510 of 783 paths share their start with another.
/// Chosen on R2R val_seen streams: 1.0 against none and 0.5 (stream Δ SR with memory
/// −1.76, +12.70 and +14.70, with [`STOP_GAIN`] 5).
pub const SAME_START: f32 = 1.0;

/// The share of a route instruction's object words it is matched by: the last, where it
/// says where the route ends ("… stop at the bottom of the stairs"). Routes from one start
/// begin alike and part later.
pub const ROUTE_TAIL: f32 = 1.0 / 3.0;

/// Relevance of the last words ([`ROUTE_TAIL`]) from which a remembered route from this
/// start counts: below it, the same start more likely began another route. Chosen with
/// [`ROUTE_TAIL`] on R2R *train* streams (seed 1, memory without updates, the graph
/// policy): a start is shared by another path there as on val_unseen (2,560 of 4,675
/// paths; 510 of 783 on val_unseen, 16 of 340 on val_seen, which cannot tell), so a start
/// alone pulled held-out episodes to other routes' stops. The rule: the largest stream
/// gain that loses at most 2 points of held-out SR. All words, any relevance: stream
/// +7.25, held-out −6.99; all words from 0.3: +6.46 / −3.10; the last third from 0.3:
/// +5.75 / −1.43 (seed 2: +5.88 / −1.85); the last 34 % from 0.4: +5.02 / −1.46 and from
/// 0.5: +3.47 / −0.53 (stream gains below the last third's). On synth:7 seeds 1–3 (FeedTTA
/// with memory) the last third from 0.3 also lifted held-out SR from +6.60 to +11.67.
pub const ROUTE_RELEVANT: f32 = 0.3;

/// How much more a remembered route from this start says about stopping at its stop than
/// about going there. A policy's own STOP score early in an episode is far below its
/// scores for moving on (few first decisions are the end), so evidence weighed like a
/// destination's brought the agent to the remembered success and walked it on: on R2R
/// val_seen, given the same start's success, a greedy graph rollout stopped within 3 m in
/// 14 of 60 episodes at 1, 39 at 3 and 50 at 5 (23 without memory). Chosen on R2R val_seen
/// streams (5 against 1 and 3). Word evidence keeps a gain of 1 (REVERIE's choice).
pub const STOP_GAIN: f32 = 5.0;

/// Relevance of the last words ([`ROUTE_TAIL`]) from which a remembered route from *another*
/// start counts, when it stopped within [`ROUTE_REACH`] of this start along walked edges.
/// A held-out route is a new path, so no remembered episode started and ended where it
/// does; but a house's routes end at a few places again and again (on R2R train, with 20 %
/// of the paths held out, 92–94 % of held-out goals lie within 3 m of a stream path's end,
/// counted from the data files), and a route's last words say which ("… wait by the
/// bathroom door"). Weaker than the same start's evidence, which outranks it
/// ([`SAME_START`]). Chosen as [`ROUTE_RELEVANT`] was, on R2R *train* streams (memory
/// without updates, the graph policy, seeds 1 and 2), by its rule (the largest stream gain
/// that loses at most 2 points of held-out SR): without it +5.75 / −1.43 and +5.88 /
/// −1.85; from 0.5 +8.20 / −2.78 (seed 1); from 0.6 +8.09 / −0.71 and +7.38 / −0.68; from
/// 0.7 +7.10 / +0.25 and +6.62 / −1.03. On synth:7 seeds 1–3 (FeedTTA with memory)
/// held-out Δ SR was +11.67 without it and +15.00, +13.06 and +12.57 from 0.5, 0.6 and
/// 0.7. [`ROUTE_REACH`] was not varied.
pub const ROUTE_ELSEWHERE: f32 = 0.6;

/// The walked lengths from this start at which another start's remembered stop may be a
/// route's end, as quantiles of the lengths of the world's *training* routes (the routes
/// the policy learned from, never this split's): a route ends neither where it starts nor
/// across the house. On R2R train the 10th and 95th percentiles are 6.1 m and 15.8 m.
pub const ROUTE_REACH: (f64, f64) = (0.10, 0.95);

pub use crate::policy::recall::RECALLED_OPTIONS;

const PREFIX: &str = "memory.";
const META: usize = 6;

/// One remembered episode.
#[derive(Debug, Clone, PartialEq)]
pub struct Remembered {
    pub scene: usize,
    pub task: TaskRef,
    /// The stream position it was played at.
    pub index: usize,
    pub feedback: Feedback,
    /// Every viewpoint walked, start first; the last is where it stopped.
    pub path: Vec<Vp>,
}

impl Remembered {
    pub fn stop(&self) -> Vp {
        self.path.last().copied().unwrap_or(0)
    }
}

/// What is derived from a house's episodes and the world, kept so that a recall costs no
/// more than reading it: the instructions' words as ids into the house's vocabulary, and
/// the walked edges with how many remembered episodes walked each. Not state: rebuilt from
/// the episodes after a restore ([`Memory::prepare`]).
#[derive(Debug, Clone, Default)]
struct Derived {
    vocab: Vec<String>,
    /// Each vocabulary word as the world's lexicon relates it.
    concepts: Vec<Concept>,
    ids: HashMap<String, u32>,
    /// One list per episode, in the episodes' order.
    words: VecDeque<Vec<u32>>,
    walked: Walked,
}

#[derive(Debug, Clone, Default)]
struct House {
    episodes: VecDeque<Remembered>,
    /// `None` until [`Memory::prepare`] after a restore.
    derived: Option<Derived>,
}

impl Derived {
    fn of(world: &World, split: Split, scene: &Scene, episodes: &VecDeque<Remembered>) -> Derived {
        let mut d = Derived::default();
        for r in episodes {
            d.add(world, split, scene, r);
        }
        d
    }

    fn add(&mut self, world: &World, split: Split, scene: &Scene, r: &Remembered) {
        let (ep, _) = world.episode(split, r.task);
        let words = matched_words(ep, r.task.instruction);
        let ids = words
            .into_iter()
            .map(|w| match self.ids.get(&w) {
                Some(&id) => id,
                None => {
                    let id = self.vocab.len() as u32;
                    self.ids.insert(w.clone(), id);
                    self.concepts.push(world.lexicon.concept(&w));
                    self.vocab.push(w);
                    id
                }
            })
            .collect();
        self.words.push_back(ids);
        self.walked.add(scene, &r.path);
    }

    /// Forgets the oldest episode, `r`.
    fn pop_front(&mut self, r: &Remembered) {
        self.words.pop_front();
        self.walked.remove(&r.path);
    }
}

#[derive(Debug, Clone, Default)]
pub struct Memory {
    houses: BTreeMap<usize, House>,
    /// [`ROUTE_REACH`] in metres for the world read (`None` without training routes):
    /// derived from the world once, not state.
    reach: OnceLock<Option<(f64, f64)>>,
}

/// Two memories are equal when they remember the same episodes (what is derived follows).
impl PartialEq for Memory {
    fn eq(&self, other: &Memory) -> bool {
        self.houses.len() == other.houses.len()
            && self
                .houses
                .iter()
                .zip(&other.houses)
                .all(|((a, x), (b, y))| a == b && x.episodes == y.episodes)
    }
}

impl Memory {
    /// Episodes remembered, over every house.
    pub fn len(&self) -> usize {
        self.houses.values().map(|h| h.episodes.len()).sum()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Houses with at least one remembered episode.
    pub fn houses(&self) -> usize {
        self.houses.len()
    }

    /// The episodes remembered in house `scene`, oldest first.
    pub fn house(&self, scene: usize) -> impl Iterator<Item = &Remembered> + '_ {
        self.houses
            .get(&scene)
            .into_iter()
            .flat_map(|h| h.episodes.iter())
    }

    /// Viewpoints remembered (path entries), over every house: what its size grows with.
    pub fn viewpoints(&self) -> usize {
        self.houses
            .values()
            .flat_map(|h| h.episodes.iter())
            .map(|r| r.path.len())
            .sum()
    }

    /// Remembers a labelled episode of `split` that walked `path`.
    pub fn record(
        &mut self,
        world: &World,
        split: Split,
        task: TaskRef,
        index: usize,
        feedback: Feedback,
        path: &[Vp],
    ) {
        self.prepare(world, split);
        let (ep, scene) = world.episode(split, task);
        let house = self.houses.entry(ep.scene).or_default();
        let derived = house.derived.get_or_insert_with(Derived::default);
        if house.episodes.len() == PER_HOUSE
            && let Some(old) = house.episodes.pop_front()
        {
            derived.pop_front(&old);
        }
        let r = Remembered {
            scene: ep.scene,
            task,
            index,
            feedback,
            path: path.to_vec(),
        };
        derived.add(world, split, scene, &r);
        house.episodes.push_back(r);
    }

    /// Builds what is derived for every house that lacks it (after a restore); the memory's
    /// state is unchanged.
    pub fn prepare(&mut self, world: &World, split: Split) {
        for (&scene, house) in &mut self.houses {
            if house.derived.is_none() {
                let s = &world.scenes[scene];
                house.derived = Some(Derived::of(world, split, s, &house.episodes));
            }
        }
    }

    /// What the memory says about instruction `task` of `split`, its words related through
    /// the world's lexicon: the remembered stops in its house with their evidence, and the
    /// edges walked there. Reads the instruction and the memory, never the goal, and
    /// changes nothing. A house not yet [`Memory::prepare`]d is derived on the spot.
    pub fn recall(&self, world: &World, split: Split, task: TaskRef, weight: f32) -> Recall {
        let (ep, scene) = world.episode(split, task);
        let Some(house) = self.houses.get(&ep.scene) else {
            return Recall {
                weight,
                ..Recall::default()
            };
        };
        let fresh;
        let derived = match &house.derived {
            Some(d) => d,
            None => {
                fresh = Derived::of(world, split, scene, &house.episodes);
                &fresh
            }
        };
        let words: Vec<Concept> = matched_words(ep, task.instruction)
            .iter()
            .map(|w| world.lexicon.concept(w))
            .collect();
        // Relatedness of each vocabulary word to each of this instruction's words, as met.
        let mut rows: Vec<Option<Vec<f32>>> = vec![None; derived.vocab.len()];
        let mut cues: BTreeMap<Vp, Cue> = BTreeMap::new();
        let start = ep.start();
        // Route instructions name the rooms on the way, which many routes in a house share,
        // not the goal: their words alone do not pick a remembered stop. A route's evidence
        // comes from its own start (SAME_START) or from a stop where a route from it can
        // end (ROUTE_ELSEWHERE); a goal's never depends on the start.
        let words_pick_stops = ep.style == InstructionStyle::GoalOriented;
        let route = !words_pick_stops;
        // Where another start's remembered stops may end this route: walked lengths from
        // this start, within the training routes' reach (none off the walked places).
        let reach = self.reach.get_or_init(|| route_reach(world));
        let from_start = match (route, reach) {
            (true, Some((_, far))) => walked_distances(derived.walked.adjacency(), start, *far),
            _ => BTreeMap::new(),
        };
        for (r, theirs) in house.episodes.iter().zip(&derived.words) {
            let here = r.path.first() == Some(&start);
            if route && !here {
                let within = reach.is_some_and(|(near, far)| {
                    from_start
                        .get(&r.stop())
                        .is_some_and(|&d| d >= near && d <= far)
                });
                if !within {
                    continue;
                }
            }
            for &id in theirs {
                let slot = &mut rows[id as usize];
                if slot.is_none() {
                    let t = &derived.concepts[id as usize];
                    *slot = Some(words.iter().map(|m| Lexicon::related(m, t)).collect());
                }
            }
            let (mut rho, word) = relevance(words.len(), theirs, &rows);
            if route && here {
                if rho < ROUTE_RELEVANT {
                    continue;
                }
                rho += SAME_START;
            } else if route && rho < ROUTE_ELSEWHERE {
                continue;
            }
            if rho < RELEVANT {
                continue;
            }
            let word = word.map_or_else(String::new, |w| derived.vocab[w as usize].clone());
            let success = r.feedback == Feedback::Success;
            let cue = cues.entry(r.stop()).or_insert_with(|| Cue {
                viewpoint: r.stop(),
                success: 0.0,
                fail: 0.0,
                tally: 0.0,
                stop: 0.0,
                source: Source {
                    index: r.index,
                    success,
                    word: word.clone(),
                    same_start: route && here,
                    labelled: true,
                    saw: None,
                },
            });
            // Every label counts by its relevance (the map's read, `Cue::tally`).
            cue.tally += if success { rho } else { -rho };
            let (mine, other) = if success {
                (cue.success, cue.fail)
            } else {
                (cue.fail, cue.success)
            };
            // The strongest evidence names the source; a later equal one is the fresher.
            if rho >= mine {
                if rho >= other {
                    cue.source = Source {
                        index: r.index,
                        success,
                        word,
                        same_start: route && here,
                        labelled: true,
                        saw: None,
                    };
                }
                if success {
                    cue.success = rho;
                } else {
                    cue.fail = rho;
                }
            }
        }
        // Only the best-matching successes speak for a place: in a house remembered often,
        // many instructions share a word or two with this one.
        let best = cues.values().map(|c| c.success).fold(0f32, f32::max);
        for c in cues.values_mut() {
            if c.success < best - MARGIN {
                c.success = 0.0;
            }
        }
        cues.retain(|_, c| c.success > 0.0 || c.fail > 0.0);
        let gain = if route { STOP_GAIN } else { 1.0 };
        for c in cues.values_mut() {
            // Each side weighed, then the difference: the tables in docs/results.md are
            // this rounding's.
            c.stop = gain * c.success - gain * c.fail;
        }
        Recall {
            cues: cues.into_values().collect(),
            walked: Arc::clone(derived.walked.adjacency()),
            weight,
            commit: false,
        }
    }

    /// As learner state: per episode `[scene, episode, instruction, index, feedback (±1),
    /// path length]` in `memory.meta`, oldest first per house and houses in order, and the
    /// paths concatenated in `memory.paths` (indices as f32 are exact below 2^24).
    pub fn state(&self, out: &mut LearnerState) {
        let (mut meta, mut paths) = (Vec::new(), Vec::new());
        for r in self.houses.values().flat_map(|h| h.episodes.iter()) {
            meta.extend([
                r.scene as f32,
                r.task.episode as f32,
                r.task.instruction as f32,
                r.index as f32,
                r.feedback.sign(),
                r.path.len() as f32,
            ]);
            paths.extend(r.path.iter().map(|&v| v as f32));
        }
        out.insert(format!("{PREFIX}meta"), meta);
        out.insert(format!("{PREFIX}paths"), paths);
    }

    /// From [`Memory::state`]; no keys is an empty memory. On error nothing has changed.
    pub fn restore(&mut self, state: &LearnerState) -> Result<(), LearnError> {
        let key = format!("{PREFIX}meta");
        if !state.contains_key(&key) {
            *self = Memory::default();
            return Ok(());
        }
        let bad = |what: &str| LearnError::BadState(format!("memory: {what}"));
        let meta = take(state, &key, None)?;
        let paths = take(state, &format!("{PREFIX}paths"), None)?;
        if !meta.len().is_multiple_of(META) {
            return Err(bad("malformed episode table"));
        }
        let index = |x: f32| (x >= 0.0 && x.fract() == 0.0).then_some(x as usize);
        let mut houses: BTreeMap<usize, House> = BTreeMap::new();
        let mut at = 0;
        for m in meta.chunks(META) {
            let n = index(m[5])
                .filter(|&n| n > 0)
                .ok_or_else(|| bad("bad path length"))?;
            if at + n > paths.len() {
                return Err(bad("fewer viewpoints than the episodes say"));
            }
            let feedback = match m[4] {
                1.0 => Feedback::Success,
                -1.0 => Feedback::Fail,
                _ => return Err(bad("label is neither +1 nor -1")),
            };
            let scene = index(m[0]).ok_or_else(|| bad("bad house"))?;
            let house = &mut houses.entry(scene).or_default().episodes;
            if house.len() == PER_HOUSE {
                return Err(bad("more episodes in a house than it keeps"));
            }
            house.push_back(Remembered {
                scene,
                task: TaskRef {
                    episode: index(m[1]).ok_or_else(|| bad("bad episode"))?,
                    instruction: index(m[2]).ok_or_else(|| bad("bad instruction"))?,
                },
                index: index(m[3]).ok_or_else(|| bad("bad index"))?,
                feedback,
                path: paths[at..at + n]
                    .iter()
                    .map(|&v| index(v).ok_or_else(|| bad("bad viewpoint")))
                    .collect::<Result<_, _>>()?,
            });
            at += n;
        }
        if at != paths.len() {
            return Err(bad("more viewpoints than the episodes say"));
        }
        self.houses = houses;
        Ok(())
    }
}

/// [`ROUTE_REACH`] in metres: the quantiles of the walked lengths of the world's training
/// route instructions' reference paths; `None` when it has none (then only a route's own
/// start brings a remembered stop back).
pub fn route_reach(world: &World) -> Option<(f64, f64)> {
    let mut lengths: Vec<f64> = world
        .episodes(Split::Train)
        .iter()
        .filter(|e| e.style == InstructionStyle::StepByStep)
        .filter_map(|e| world.scenes[e.scene].graph.path_length(&e.path))
        .collect();
    if lengths.is_empty() {
        return None;
    }
    lengths.sort_by(f64::total_cmp);
    let at = |q: f64| lengths[((lengths.len() - 1) as f64 * q).round() as usize];
    Some((at(ROUTE_REACH.0), at(ROUTE_REACH.1)))
}

/// The object words instruction `k` of `ep` is matched by: all of them for an instruction
/// that names its goal, the last [`ROUTE_TAIL`] of a route's.
fn matched_words(ep: &crate::world::Episode, k: usize) -> Vec<String> {
    let mut words = Encoders::object_words(&ep.instructions[k]);
    if ep.style == InstructionStyle::StepByStep {
        let keep = (words.len() as f32 * ROUTE_TAIL).ceil() as usize;
        words.drain(..words.len() - keep.min(words.len()));
    }
    words
}

/// The soft overlap of this instruction's `mine` words with a remembered one's word ids
/// (see the module doc), from `rows` (each id's relatedness to each of `mine`, filled for
/// every id of `theirs`), and the remembered word that matches best (ties: the first; none
/// when either has no words).
fn relevance(mine: usize, theirs: &[u32], rows: &[Option<Vec<f32>>]) -> (f32, Option<u32>) {
    if mine == 0 || theirs.is_empty() {
        return (0.0, None);
    }
    let mut best_mine = vec![0f32; mine];
    let (mut sum_theirs, mut top, mut word) = (0f32, -1f32, theirs[0]);
    for &id in theirs {
        let Some(row) = &rows[id as usize] else {
            continue;
        };
        let best = row.iter().copied().fold(0f32, f32::max);
        for (b, &r) in best_mine.iter_mut().zip(row) {
            *b = b.max(r);
        }
        sum_theirs += best;
        if best > top {
            top = best;
            word = id;
        }
    }
    let rho = (sum_theirs + best_mine.iter().sum::<f32>()) / (mine + theirs.len()) as f32;
    (rho, Some(word))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::world::{Episode, Goal};

    fn episode(style: InstructionStyle, text: &str) -> Episode {
        Episode {
            id: "1".into(),
            path_id: "1".into(),
            scene: 0,
            scan: "s".into(),
            path: vec![0, 1],
            heading: 0.0,
            instructions: vec![text.into()],
            style,
            goal: Goal::Viewpoint,
        }
    }

    #[test]
    fn a_route_is_matched_by_its_last_words_and_a_goal_by_all() {
        let text = "Walk past the sofa and the table, through the kitchen, stop at the sink.";
        let all = Encoders::object_words(text);
        assert!(all.len() >= 4, "{all:?}");
        let goal = matched_words(&episode(InstructionStyle::GoalOriented, text), 0);
        assert_eq!(goal, all);
        let route = matched_words(&episode(InstructionStyle::StepByStep, text), 0);
        let keep = (all.len() as f32 / 3.0).ceil() as usize;
        assert_eq!(route, all[all.len() - keep..]);
        assert_eq!(route.last().map(String::as_str), Some("sink"));
    }
}
