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
//! ([`Encoders::object_words`]) are compared with [`Encoders::relatedness`] (WordNet's
//! synonyms and kinds on real scans), and the relevance is the soft overlap
//! `(Σ_{a∈A} max_b r(a,b) + Σ_{b∈B} max_a r(a,b)) / (|A| + |B|)`: 1 for the same words,
//! about the share of words they have in common otherwise. A remembered episode counts
//! from [`RELEVANT`] up (below it, it only contributes its walked edges), and a success only
//! within [`MARGIN`] of the best-matching one. Both were chosen on REVERIE val_seen streams
//! (relevance 0.2 against 0.1–0.5; an inverse-document-frequency weighting of the words and
//! matching only the instructions' last thirds were tried there and did worse).
//!
//! The memory is learner state: [`Memory::state`] writes it into the learner map (keys
//! `memory.*`), so undo, checkpoints, reopen and replay restore it exactly, and a learner
//! without memory writes no key at all (its sessions and reports are unchanged). Each house
//! keeps at most [`PER_HOUSE`] episodes, the oldest going first. Reading it
//! ([`Memory::recall`]) changes nothing, which is what held-out scoring relies on.

use std::borrow::Cow;
use std::collections::{BTreeMap, HashMap, VecDeque};

use super::{LearnError, LearnerState, take};
use crate::oracle::Feedback;
use crate::policy::Encoders;
use crate::policy::recall::{Cue, Recall, Source};
use crate::world::{Split, TaskRef, Vp, World};

/// Episodes kept per house.
pub const PER_HOUSE: usize = 256;

/// Relevance from which a remembered episode is evidence for or against its stop.
pub const RELEVANT: f32 = 0.2;

/// A remembered success counts only within this much relevance of the best one for the
/// instruction (chosen on REVERIE val_seen streams: 0.15 against 0.05 and none).
pub const MARGIN: f32 = 0.15;

/// Remembered successes offered as options beyond the graph policy's frontier, at most
/// (the strongest).
pub const RECALLED_OPTIONS: usize = 4;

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

#[derive(Debug, Clone, Default, PartialEq)]
pub struct Memory {
    houses: BTreeMap<usize, VecDeque<Remembered>>,
    /// Object words of each remembered instruction (derived from the world, not state).
    words: HashMap<TaskRef, Vec<String>>,
}

impl Memory {
    /// Episodes remembered, over every house.
    pub fn len(&self) -> usize {
        self.houses.values().map(VecDeque::len).sum()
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
        self.houses.get(&scene).into_iter().flatten()
    }

    /// Viewpoints remembered (path entries), over every house: what its size grows with.
    pub fn viewpoints(&self) -> usize {
        self.houses.values().flatten().map(|r| r.path.len()).sum()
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
        let (ep, _) = world.episode(split, task);
        let house = self.houses.entry(ep.scene).or_default();
        if house.len() == PER_HOUSE
            && let Some(old) = house.pop_front()
            && !house.iter().any(|r| r.task == old.task)
        {
            self.words.remove(&old.task);
        }
        house.push_back(Remembered {
            scene: ep.scene,
            task,
            index,
            feedback,
            path: path.to_vec(),
        });
        self.words
            .entry(task)
            .or_insert_with(|| Encoders::object_words(&ep.instructions[task.instruction]));
    }

    /// What the memory says about instruction `task` of `split`, read through `enc`'s
    /// relatedness: the remembered stops in its house with their evidence, and the edges
    /// walked there. Reads the instruction and the memory, never the goal; changes nothing
    /// the memory's state holds (the encoders' word cache only).
    pub fn recall(
        &self,
        world: &World,
        split: Split,
        task: TaskRef,
        enc: &mut Encoders,
        weight: f32,
    ) -> Recall {
        let (ep, scene) = world.episode(split, task);
        let Some(house) = self.houses.get(&ep.scene) else {
            return Recall {
                weight,
                ..Recall::default()
            };
        };
        let words = Encoders::object_words(&ep.instructions[task.instruction]);
        let mut walked: BTreeMap<Vp, Vec<(Vp, f64)>> = BTreeMap::new();
        let mut cues: BTreeMap<Vp, Cue> = BTreeMap::new();
        // Relatedness of a remembered word to each of this instruction's words.
        let mut rows: HashMap<String, Vec<f32>> = HashMap::new();
        for r in house {
            for pair in r.path.windows(2) {
                let (a, b) = (pair[0], pair[1]);
                if a == b {
                    continue;
                }
                if let Some(&(_, w)) = scene.graph.neighbours(a).iter().find(|e| e.0 == b) {
                    for (x, y) in [(a, b), (b, a)] {
                        let list = walked.entry(x).or_default();
                        if !list.iter().any(|e| e.0 == y) {
                            list.push((y, w));
                        }
                    }
                }
            }
            let theirs: Cow<'_, [String]> = match self.words.get(&r.task) {
                Some(w) => Cow::Borrowed(w),
                None => {
                    let (old, _) = world.episode(split, r.task);
                    Cow::Owned(Encoders::object_words(
                        &old.instructions[r.task.instruction],
                    ))
                }
            };
            let (rho, word) = relevance(&words, &theirs, &mut rows, enc);
            if rho < RELEVANT {
                continue;
            }
            let success = r.feedback == Feedback::Success;
            let cue = cues.entry(r.stop()).or_insert_with(|| Cue {
                viewpoint: r.stop(),
                success: 0.0,
                fail: 0.0,
                source: Source {
                    index: r.index,
                    success,
                    word: word.clone(),
                },
            });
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
                    };
                }
                if success {
                    cue.success = rho;
                } else {
                    cue.fail = rho;
                }
            }
        }
        for list in walked.values_mut() {
            list.sort_by_key(|e| e.0);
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
        Recall {
            cues: cues.into_values().collect(),
            walked,
            weight,
        }
    }

    /// Object words of every remembered instruction not yet known (after a restore); the
    /// memory's state is unchanged.
    pub fn fill_words(&mut self, world: &World, split: Split) {
        for r in self.houses.values().flatten() {
            self.words.entry(r.task).or_insert_with(|| {
                let (ep, _) = world.episode(split, r.task);
                Encoders::object_words(&ep.instructions[r.task.instruction])
            });
        }
    }

    /// As learner state: per episode `[scene, episode, instruction, index, feedback (±1),
    /// path length]` in `memory.meta`, oldest first per house and houses in order, and the
    /// paths concatenated in `memory.paths` (indices as f32 are exact below 2^24).
    pub fn state(&self, out: &mut LearnerState) {
        let (mut meta, mut paths) = (Vec::new(), Vec::new());
        for r in self.houses.values().flatten() {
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
        let mut houses: BTreeMap<usize, VecDeque<Remembered>> = BTreeMap::new();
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
            let house = houses.entry(scene).or_default();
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
        self.words
            .retain(|t, _| houses.values().flatten().any(|r| r.task == *t));
        self.houses = houses;
        Ok(())
    }
}

/// The soft overlap of two word lists (see the module doc) and the remembered word that
/// matches best (ties: the first). `rows` caches each remembered word's relatedness to
/// `mine`, for one recall.
fn relevance(
    mine: &[String],
    theirs: &[String],
    rows: &mut HashMap<String, Vec<f32>>,
    enc: &mut Encoders,
) -> (f32, String) {
    if mine.is_empty() || theirs.is_empty() {
        return (0.0, String::new());
    }
    let mut best_mine = vec![0f32; mine.len()];
    let (mut sum_theirs, mut top, mut word) = (0f32, -1f32, String::new());
    for t in theirs {
        let row = rows
            .entry(t.clone())
            .or_insert_with(|| mine.iter().map(|m| enc.relatedness(m, t)).collect());
        let best = row.iter().copied().fold(0f32, f32::max);
        for (b, &r) in best_mine.iter_mut().zip(row.iter()) {
            *b = b.max(r);
        }
        sum_theirs += best;
        if best > top {
            top = best;
            word.clone_from(t);
        }
    }
    let rho = (sum_theirs + best_mine.iter().sum::<f32>()) / (mine.len() + theirs.len()) as f32;
    (rho, word)
}
