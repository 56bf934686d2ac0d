//! The house as a map (`--map on`; beyond the paper): per house, every walk the agent
//! itself made (each episode's path, labelled or not), so the viewpoints it stood at, the
//! edges it walked with their walked lengths, and what it saw at each viewpoint it stood at:
//! the objects, and the room where the house names its rooms (synthetic houses; the
//! Matterport3D scans as loaded here have no room names). Never the goal, and never the
//! simulator's graph beyond the edges walked.
//!
//! Why: on REVERIE the memory of labels ([`super::labels`]) remembers only where labelled
//! episodes stopped, so an instruction asking for an object the agent once *saw* but never
//! stopped at brings nothing back. A probe outside the project found that stopping at the
//! remembered viewpoint whose seen objects best match the instruction (a map of what the
//! agent saw) is worth more than the memory of labels, and that labels still add on top.
//!
//! How it is read ([`Map::shape`]): for an instruction that names its goal, the words that
//! something seen anywhere in the house resembles (from [`MAP_RELEVANT`], by the world's
//! [`Lexicon::relatedness`], WordNet on real scans) are kept: the instruction's verbs and
//! "upstairs" name nothing a map could hold. One of them is the target ([`target_word`]:
//! the first kept word of the instruction's last clause). A place the agent stood at is a
//! candidate goal when something seen there resembles the target from [`MAP_RELEVANT`];
//! its cover is [`TARGET_SHARE`] of that match and the rest the other words' matches, each
//! weighed by how few of the house's places it picks out, scaled by [`MAP_GAIN`]. Only the
//! instruction's side counts: a place full of things does not lose for what else it holds.
//!
//! Then the labels, as evidence with counts: the memory's read brings every label at a
//! place, counted by how closely its instruction names the same things (`Cue::tally`, Σ of
//! ±relevance), and a place's evidence is `cover + LABEL_GAIN · tally`. Several successes
//! for related words make a place likely; one fail lowers it without erasing what was seen
//! there; fails that outweigh it make it a place not to stop at. The places within
//! [`MAP_MARGIN`] of the best are the goals, and going to one is stopping there
//! ([`Recall::commit`]), as DUET's global planner picks a node to stop at, reached along
//! walked edges. The learner's update applies to that decision as to any other.
//!
//! Route instructions (R2R's) name rooms on the way, not a goal: the map leaves their read
//! alone (the memory's route rules, chosen without the map, and its walked edges), so R2R
//! runs with `--map on` are those without it.
//!
//! The map is learner state (keys `map.*`), so undo, checkpoints, reopen and replay restore
//! it exactly; a learner without the map writes no key at all. Each house keeps at most
//! [`WALKS_PER_HOUSE`] walks, the oldest going first. Reading it changes nothing, which is
//! what held-out scoring relies on.

use std::collections::{BTreeMap, VecDeque};
use std::sync::Arc;

use super::walked::Walked;
use crate::learn::core::{LearnError, LearnerState, take};
use crate::policy::Encoders;
use crate::policy::recall::{Cue, Recall, Saw, Source};
use crate::world::lexicon::Concept;
use crate::world::{InstructionStyle, Lexicon, Scene, Split, TaskRef, Vp, World};

/// Walks kept per house.
pub const WALKS_PER_HOUSE: usize = 512;

/// How closely something seen must resemble a word for the word to count, and the target
/// for a place to be a goal. Chosen with the first map (which needed every word's mean
/// match to reach it too) on REVERIE val_seen streams, seeds 1–3, with memory and places on
/// (stream / held-out SR: 0.5 40.09 / 40.03, 0.7 41.56 / 45.94; with gain 0.5: 0.7 40.00 /
/// 42.83, 0.85 41.05 / 46.06): differences within a seed's spread, 0.7 the best stream.
pub const MAP_RELEVANT: f32 = 0.7;

/// A seen place's evidence relative to a labelled success's (relevance units). Chosen
/// with the first map on the same streams (relevance 0.5): 0.5 41.44 / 45.25, 1.0 40.09 /
/// 40.03, 1.5 40.30 / 43.69; at relevance 0.7, 0.3 40.72 / 47.27, 0.5 40.00 / 42.83, 0.7
/// 40.69 / 45.34, 1.0 41.56 / 45.94. Within noise; 1 keeps a seen place level with a
/// labelled success.
pub const MAP_GAIN: f32 = 1.0;

/// A place whose evidence is within this of the best one's is still a goal (the memory's
/// `MARGIN`).
pub const MAP_MARGIN: f32 = 0.15;

/// How much of a place's cover is the target word's match ([`target_word`]); the rest is
/// the other words', weighed by how few places they pick out. On REVERIE val_seen streams,
/// seeds 1–3, the map alone (`--method none --map on`, going to a recalled place meaning
/// stopping there): the mean over every kept word, 35.97 / 37.31 stream / held-out SR;
/// half the target's, 39.91 / 42.38. The best-scored place saw the goal in 31 % of the
/// episodes before, 42 % after (seed 1, counted outside the learner).
pub const TARGET_SHARE: f32 = 0.5;

/// What one fully relevant label at a place is worth against a place that saw everything
/// the instruction names: a place's evidence is `cover + LABEL_GAIN · Σ ±relevance` over
/// every label there (success +, fail −), so labels count. On the same streams with places
/// and memory on: 0.5 48.27 / 58.03, 1 49.63 / 57.52, 2 48.15 / 53.08; with only the
/// strongest label of each side, as the memory reads them, 43.59 / 48.83 (fails ignored
/// when choosing where to go) and 40.33 / 44.04 (fails against it). Each label weighed by
/// its relevance as is: only from 0.5 up, 44.42 / 51.06; by relevance², 48.07 / 54.86; by
/// √relevance, 45.50 / 48.27; all alike, 42.74 / 45.45. Beside it, a margin of 0.3 or 0.05
/// instead of [`MAP_MARGIN`] (48.33 / 58.14, 48.88 / 57.28) and a memory weight of 5 (50.02 /
/// 55.85): within the seeds' spread, not adopted. With `--oracle noisy:0.8`: 1 42.28 /
/// 45.89, 0.5 44.06 / 44.67, so a smaller gain does not make noisy labels safer.
pub const LABEL_GAIN: f32 = 1.0;

const PREFIX: &str = "map.";

/// One walk: the stream position it was played at and every viewpoint it stood at.
#[derive(Debug, Clone, PartialEq)]
struct Walk {
    index: usize,
    path: Vec<Vp>,
}

/// A viewpoint stood at: how many kept walks stood there, the newest one's stream position,
/// and what was seen there, objects and the room where it has a name (names and concepts).
#[derive(Debug, Clone)]
struct Place {
    walks: u32,
    newest: usize,
    seen: Vec<(String, Concept)>,
}

/// What is derived from a house's walks and the world: the places stood at and the walked
/// edges. Not state: rebuilt after a restore ([`Map::prepare`]).
#[derive(Debug, Clone, Default)]
struct Derived {
    places: BTreeMap<Vp, Place>,
    walked: Walked,
}

impl Derived {
    fn of(world: &World, scene: &Scene, walks: &VecDeque<Walk>) -> Derived {
        let mut d = Derived::default();
        for w in walks {
            d.add(world, scene, w);
        }
        d
    }

    fn add(&mut self, world: &World, scene: &Scene, w: &Walk) {
        for v in stood_on(&w.path) {
            let place = self.places.entry(v).or_insert_with(|| Place {
                walks: 0,
                newest: w.index,
                seen: seen_at(world, scene, v),
            });
            place.walks += 1;
            place.newest = w.index;
        }
        self.walked.add(scene, &w.path);
    }

    /// Forgets the oldest walk, `w` (a place another walk stood at keeps its newest index,
    /// which is that later walk's).
    fn pop_front(&mut self, w: &Walk) {
        for v in stood_on(&w.path) {
            if let Some(place) = self.places.get_mut(&v) {
                place.walks -= 1;
                if place.walks == 0 {
                    self.places.remove(&v);
                }
            }
        }
        self.walked.remove(&w.path);
    }
}

/// The word naming what the instruction asks for, as an index into `names`: the first of
/// `words` (those something seen in the house resembles) in the instruction's last clause
/// that has one. REVERIE's instructions say where, then what: "go to the bathroom with the
/// striped wall *and* bring me the towel next to the sink". A clause is split at " and ";
/// without any, the whole instruction is one clause ("clean the sink in the bathroom").
fn target_word(text: &str, names: &[String], words: &[usize]) -> Option<usize> {
    text.to_lowercase().rsplit(" and ").find_map(|clause| {
        Encoders::object_words(clause)
            .iter()
            .find_map(|w| words.iter().copied().find(|&k| names[k] == *w))
    })
}

/// The viewpoints a path stood at, each once, in order.
fn stood_on(path: &[Vp]) -> Vec<Vp> {
    let mut v = path.to_vec();
    v.sort_unstable();
    v.dedup();
    v
}

/// The names of the objects the agent sees standing at `vp` (its panorama's sightings), each
/// once, with their concepts.
fn seen_at(world: &World, scene: &Scene, vp: Vp) -> Vec<(String, Concept)> {
    let mut names: Vec<String> = scene.sightings[vp]
        .iter()
        .map(|s| scene.objects[s.object].category.to_lowercase())
        .collect();
    // The room it stood in, where the house names its rooms (synthetic houses; the agent
    // sees the room there). On synth:7 seeds 1–3, memory + map 58.91 / 50.62 without it,
    // 61.55 / 54.44 with it; the map alone 45.69 / 45.28 and 52.53 / 57.57. A category's
    // head noun beside it ("chair" for "dining chair") was tried on REVERIE val_seen, seeds
    // 1–3: 49.33 / 55.73 against 49.63 / 57.52 with places and memory, not adopted.
    names.extend(scene.region_of(vp).map(|r| r.kind.to_lowercase()));
    names.sort();
    names.dedup();
    names
        .into_iter()
        .map(|n| {
            let c = world.lexicon.concept(&n);
            (n, c)
        })
        .collect()
}

#[derive(Debug, Clone, Default)]
struct House {
    walks: VecDeque<Walk>,
    derived: Option<Derived>,
}

/// Every house's walks.
#[derive(Debug, Clone, Default)]
pub struct Map {
    houses: BTreeMap<usize, House>,
}

/// Two maps are equal when they hold the same walks (what is derived follows).
impl PartialEq for Map {
    fn eq(&self, other: &Map) -> bool {
        self.houses.len() == other.houses.len()
            && self
                .houses
                .iter()
                .zip(&other.houses)
                .all(|((a, x), (b, y))| a == b && x.walks == y.walks)
    }
}

impl Map {
    /// Walks kept, over every house.
    pub fn walks(&self) -> usize {
        self.houses.values().map(|h| h.walks.len()).sum()
    }

    /// Viewpoints stood at, over every house (what reading the map grows with).
    pub fn places(&self) -> usize {
        self.houses
            .keys()
            .map(|&scene| self.stood(scene).len())
            .sum()
    }

    /// Houses walked in.
    pub fn houses(&self) -> usize {
        self.houses.len()
    }

    /// Whether house `scene` holds an edge `a`–`b` (either way): only walked edges are.
    /// `false` for a house not [`Map::prepare`]d.
    pub fn has_edge(&self, scene: usize, a: Vp, b: Vp) -> bool {
        self.derived(scene).is_some_and(|d| d.walked.has(a, b))
    }

    /// The viewpoints stood at in house `scene`.
    pub fn stood(&self, scene: usize) -> Vec<Vp> {
        let paths = self.houses.get(&scene).into_iter().flat_map(|h| &h.walks);
        stood_on(
            &paths
                .flat_map(|w| w.path.iter().copied())
                .collect::<Vec<_>>(),
        )
    }

    fn derived(&self, scene: usize) -> Option<&Derived> {
        self.houses.get(&scene)?.derived.as_ref()
    }

    /// Keeps the walk the agent made in episode `task` of `split`, played at stream position
    /// `index`.
    pub fn record(
        &mut self,
        world: &World,
        split: Split,
        task: TaskRef,
        index: usize,
        path: &[Vp],
    ) {
        if path.is_empty() {
            return;
        }
        let scene_id = world.episode(split, task).0.scene;
        let scene = &world.scenes[scene_id];
        let house = self.houses.entry(scene_id).or_default();
        let derived = house
            .derived
            .get_or_insert_with(|| Derived::of(world, scene, &house.walks));
        if house.walks.len() == WALKS_PER_HOUSE
            && let Some(old) = house.walks.pop_front()
        {
            derived.pop_front(&old);
        }
        let w = Walk {
            index,
            path: path.to_vec(),
        };
        derived.add(world, scene, &w);
        house.walks.push_back(w);
    }

    /// Builds what is derived for every house that lacks it (after a restore).
    pub fn prepare(&mut self, world: &World) {
        for (&scene, house) in &mut self.houses {
            if house.derived.is_none() {
                house.derived = Some(Derived::of(world, &world.scenes[scene], &house.walks));
            }
        }
    }

    /// Adds what the map says about instruction `task` to `recall` (the memory's read, or
    /// an empty one): the places where something seen resembles the instruction's target,
    /// as cues whose `stop` is the place's evidence (what was seen plus the labels there,
    /// counted) and whose `success` is its positive part; the edges walked in the house;
    /// and [`Recall::commit`], so going to a place is stopping there. Reads the instruction
    /// and the map, never the goal, and changes nothing; a house not [`Map::prepare`]d adds
    /// nothing.
    pub fn shape(&self, world: &World, split: Split, task: TaskRef, recall: &mut Recall) {
        let ep = world.episode(split, task).0;
        let Some(derived) = self.derived(ep.scene) else {
            return;
        };
        // Route instructions name the rooms on the way, not a goal; the memory's route rules
        // were chosen without the map, so they keep their own read (R2R unchanged).
        if ep.style != InstructionStyle::GoalOriented {
            return;
        }
        // Every walk's edges: the memory's are those of labelled walks, a subset.
        recall.walked = Arc::clone(derived.walked.adjacency());
        let text = &ep.instructions[task.instruction];
        let names = Encoders::object_words(text);
        let all: Vec<Concept> = names.iter().map(|w| world.lexicon.concept(w)).collect();
        // Each place's best match for each word, related once: the seen object closest to
        // the word, and how close.
        let best: Vec<Vec<(f32, &str)>> = derived
            .places
            .values()
            .map(|place| {
                all.iter()
                    .map(|w| {
                        place
                            .seen
                            .iter()
                            .map(|(n, c)| (Lexicon::related(w, c), n.as_str()))
                            .fold((0f32, ""), |a, b| if b.0 > a.0 { b } else { a })
                    })
                    .collect()
            })
            .collect();
        // Only the words something seen in this house resembles: an instruction's verbs and
        // its "upstairs" name nothing the map could hold, and would dilute every place alike.
        let relevant: Vec<usize> = (0..all.len())
            .map(|k| best.iter().filter(|row| row[k].0 >= MAP_RELEVANT).count())
            .collect();
        let words: Vec<usize> = (0..all.len()).filter(|&k| relevant[k] > 0).collect();
        let Some(target) = target_word(text, &names, &words) else {
            return;
        };
        // The other words tell one place holding the target from another, each by how few
        // places it picks out (inverse document frequency over this house's places): "wall"
        // and "door" are seen nearly everywhere.
        let context: Vec<(usize, f32)> = words
            .iter()
            .filter(|&&k| k != target)
            .map(|&k| (k, ((best.len() + 1) as f32 / relevant[k] as f32).ln()))
            .collect();
        let context_total: f32 = context.iter().map(|c| c.1).sum();
        // Each place's evidence: every label there counted by how closely its instruction
        // names the same things (several successes make a place likely; one fail lowers it
        // without erasing what was seen), and what was seen there, added below.
        let mut cues: BTreeMap<Vp, Cue> = recall
            .cues
            .drain(..)
            .map(|mut c| {
                c.stop = LABEL_GAIN * c.tally;
                (c.viewpoint, c)
            })
            .collect();
        for ((&vp, place), row) in derived.places.iter().zip(&best) {
            let (hit, name) = row[target];
            if hit < MAP_RELEVANT {
                continue;
            }
            let around = match context_total > 0.0 {
                true => context.iter().map(|&(k, w)| w * row[k].0).sum::<f32>() / context_total,
                false => hit,
            };
            let cover = MAP_GAIN * (TARGET_SHARE * hit + (1.0 - TARGET_SHARE) * around);
            let mut saw = vec![name];
            for &(k, _) in &context {
                let (r, n) = row[k];
                if r >= MAP_RELEVANT && !saw.contains(&n) && saw.len() < 3 {
                    saw.push(n);
                }
            }
            let saw = Saw {
                objects: saw.join(", "),
                episode: place.newest,
            };
            let c = cues.entry(vp).or_insert_with(|| Cue {
                viewpoint: vp,
                success: 0.0,
                fail: 0.0,
                tally: 0.0,
                stop: 0.0,
                source: Source {
                    index: place.newest,
                    success: true,
                    word: String::new(),
                    same_start: false,
                    labelled: false,
                    saw: None,
                },
            });
            c.stop += cover;
            c.source.saw = Some(saw);
        }
        let best = cues.values().map(|c| c.stop).fold(0f32, f32::max);
        for c in cues.values_mut() {
            if c.stop > 0.0 && c.stop < best - MAP_MARGIN {
                c.stop = 0.0;
            }
            c.success = c.stop.max(0.0);
        }
        cues.retain(|_, c| c.stop != 0.0);
        recall.cues = cues.into_values().collect();
        recall.commit = true;
    }

    /// As learner state: per walk `[scene, index, path length]` in `map.meta`, oldest first
    /// per house and houses in order, and the paths concatenated in `map.paths`.
    pub fn state(&self, out: &mut LearnerState) {
        let (mut meta, mut paths) = (Vec::new(), Vec::new());
        for (&scene, h) in &self.houses {
            for w in &h.walks {
                meta.extend([scene as f32, w.index as f32, w.path.len() as f32]);
                paths.extend(w.path.iter().map(|&v| v as f32));
            }
        }
        out.insert(format!("{PREFIX}meta"), meta);
        out.insert(format!("{PREFIX}paths"), paths);
    }

    /// From [`Map::state`]; no keys is an empty map. On error nothing has changed.
    pub fn restore(&mut self, state: &LearnerState) -> Result<(), LearnError> {
        let key = format!("{PREFIX}meta");
        if !state.contains_key(&key) {
            *self = Map::default();
            return Ok(());
        }
        let bad = |what: &str| LearnError::BadState(format!("map: {what}"));
        let meta = take(state, &key, None)?;
        let paths = take(state, &format!("{PREFIX}paths"), None)?;
        if !meta.len().is_multiple_of(3) {
            return Err(bad("malformed walk table"));
        }
        let index = |x: f32| (x >= 0.0 && x.fract() == 0.0).then_some(x as usize);
        let mut houses: BTreeMap<usize, House> = BTreeMap::new();
        let mut at = 0;
        for m in meta.chunks(3) {
            let n = index(m[2])
                .filter(|&n| n > 0)
                .ok_or_else(|| bad("bad path length"))?;
            if at + n > paths.len() {
                return Err(bad("fewer viewpoints than the walks say"));
            }
            let scene = index(m[0]).ok_or_else(|| bad("bad house"))?;
            let walks = &mut houses.entry(scene).or_default().walks;
            if walks.len() == WALKS_PER_HOUSE {
                return Err(bad("more walks in a house than it keeps"));
            }
            walks.push_back(Walk {
                index: index(m[1]).ok_or_else(|| bad("bad index"))?,
                path: paths[at..at + n]
                    .iter()
                    .map(|&v| index(v).ok_or_else(|| bad("bad viewpoint")))
                    .collect::<Result<_, _>>()?,
            });
            at += n;
        }
        if at != paths.len() {
            return Err(bad("more viewpoints than the walks say"));
        }
        self.houses = houses;
        Ok(())
    }
}
