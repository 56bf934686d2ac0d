//! What the memory of labelled episodes ([`crate::learn::memory`]) tells one rollout, and
//! how a rollout uses it. The memory is the learner's; this is the policy's read of it for
//! one instruction in one house:
//!
//! - **cues**: places where an earlier episode in this house stopped, with how strongly its
//!   instruction names the same things as this one ([`Cue::success`] for episodes a person
//!   called a success there, [`Cue::fail`] for fails);
//! - **walked**: the viewpoints and edges the agent itself walked in those episodes, with the
//!   lengths it walked (never the simulator's graph beyond them).
//!
//! A rollout adds the evidence to the option scores, as fixed offsets the policy's softmax
//! sees (so every learner's gradient accounts for them; nothing about memory is a
//! parameter):
//!
//! - graph policy: a remembered success becomes an option (reached along known routes,
//!   which may pass through walked places), scored `+ weight · success`; STOP where the agent
//!   stands gets `+ weight · stop` of the cue there (success minus fail, the evidence from
//!   this start weighed [`crate::learn::memory::STOP_GAIN`] times), so a remembered fail for
//!   the same words counts against stopping there. With the map ([`Recall::commit`]) a
//!   recalled place is a goal: going there is stopping there, and what draws the agent to
//!   it is the evidence for stopping there (success minus fails);
//! - local policy: the neighbour that is the next hop of the shortest walked route toward
//!   the strongest remembered success gets `+ weight · success`, and STOP as above.
//!
//! The goal is never read: cues come from the labels people gave, the instruction's words,
//! and where the agent itself went.

use std::collections::{BTreeMap, BinaryHeap};
use std::sync::Arc;

use crate::world::Vp;

/// Remembered successes offered as options beyond the graph policy's frontier, at most
/// (the strongest). The policy's to bound, the memory's to fill: the agent reads it here.
pub const RECALLED_OPTIONS: usize = 4;

/// Evidence about one remembered place for the current instruction.
#[derive(Debug, Clone, PartialEq)]
pub struct Cue {
    pub viewpoint: Vp,
    /// Relevance (0..=1, up to 1 + [`crate::learn::memory::SAME_START`] from the same
    /// start) of the best remembered success that stopped here; 0 if none.
    pub success: f32,
    /// The same for remembered fails.
    pub fail: f32,
    /// Every remembered label here counted, each by its relevance: successes minus fails
    /// (the map's read weighs them as evidence, [`crate::learn::memory::map`]).
    pub tally: f32,
    /// The evidence about stopping here: `success − fail`, weighed
    /// [`crate::learn::memory::STOP_GAIN`] times for a route instruction (whose evidence
    /// comes from this episode's start, or from routes that ended within a route's reach
    /// of it).
    pub stop: f32,
    /// The remembered episode behind the stronger of the two, as a person saw it.
    pub source: Source,
}

/// Which remembered episode a cue comes from, for front ends to name.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Source {
    /// Stream position (0-based) of the remembered episode.
    pub index: usize,
    pub success: bool,
    /// The instruction word both instructions share most strongly (empty when they share
    /// none and the start brought it back).
    pub word: String,
    /// Whether the remembered episode started where this one starts (route instructions
    /// only; [`crate::learn::memory::SAME_START`]).
    pub same_start: bool,
    /// Whether a label backs this cue (`index`, `success` and `word` are then the
    /// strongest label's); a cue from the map alone has none.
    pub labelled: bool,
    /// The map's evidence (`--map on`): what was seen there that the instruction names.
    pub saw: Option<Saw>,
}

/// What the map remembers seeing at a place that the instruction names.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Saw {
    /// The object names, the target's first ("towel, sink").
    pub objects: String,
    /// Stream position (0-based) of the latest episode that stood there.
    pub episode: usize,
}

/// Each walked viewpoint's walked neighbours with the edge's length, both directions, each
/// list sorted: what the memory and the map know of a house's graph.
pub type Adjacency = BTreeMap<Vp, Vec<(Vp, f64)>>;

/// The memory's read for one rollout.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Recall {
    /// Sorted by viewpoint, at most one per viewpoint.
    pub cues: Vec<Cue>,
    /// Walked edges of this house, both directions, each viewpoint's list sorted (shared
    /// with the memory, which keeps it up to date).
    pub walked: Arc<Adjacency>,
    /// How many logits one unit of relevance is worth.
    pub weight: f32,
    /// Whether choosing a recalled place means going there and stopping (the map's read,
    /// `--map on`): the place is a candidate goal, as DUET's global planner takes one, not
    /// a waypoint to decide again at. Off, the memory's places are waypoints.
    pub commit: bool,
}

/// A decision the memory shaped: the option chosen (or STOP, declined) carried memory's
/// evidence. Front ends say so in words ([`Shaped::describe`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Shaped {
    /// Decision index in the rollout.
    pub decision: usize,
    /// The place the evidence is about.
    pub viewpoint: Vp,
    /// Whether the agent stood there when it decided.
    pub here: bool,
    pub source: Source,
}

impl Shaped {
    /// `remembered: success here for 'pillow', episode 412`, or `… for 'pillow' from this
    /// start, …` when the remembered episode started here too; for the map's evidence, `map:
    /// heading for place 12: saw pillow, bed there, episode 88`. Episodes are numbered from
    /// 1, as both front ends number them; `place` names a viewpoint that is not here.
    pub fn describe(&self, place: &str) -> String {
        let s = &self.source;
        let said = if s.success { "success" } else { "fail" };
        let word = match s.word.is_empty() {
            true => String::new(),
            false => format!(" for '{}'", s.word),
        };
        let label = s.index + 1;
        if let Some(saw) = &s.saw {
            let (what, n) = (&saw.objects, saw.episode + 1);
            let seen = match self.here {
                true => format!("map: saw {what} here, episode {n}"),
                false => format!("map: heading for {place}: saw {what} there, episode {n}"),
            };
            return match s.labelled {
                true => format!("{seen}; {said} there{word}, episode {label}"),
                false => seen,
            };
        }
        let at = match self.here {
            true => "here".to_string(),
            false => format!("at {place}"),
        };
        let start = if s.same_start { " from this start" } else { "" };
        format!("remembered: {said} {at}{word}{start}, episode {label}")
    }
}

impl Recall {
    pub fn is_empty(&self) -> bool {
        self.cues.is_empty()
    }

    pub fn cue(&self, vp: Vp) -> Option<&Cue> {
        self.cues
            .binary_search_by_key(&vp, |c| c.viewpoint)
            .ok()
            .map(|i| &self.cues[i])
    }

    /// The offset memory adds to STOP's score at `vp`.
    pub fn stop_bias(&self, vp: Vp) -> f32 {
        self.cue(vp).map_or(0.0, |c| self.weight * c.stop)
    }

    /// The offset memory adds to going to `vp` as a destination (graph policy).
    pub fn go_bias(&self, vp: Vp) -> f32 {
        self.cue(vp).map_or(0.0, |c| self.weight * self.pull(c))
    }

    /// How strongly `cue` draws the agent to its place: its success evidence, or, where
    /// going there is stopping there ([`Recall::commit`]), the success minus the fails.
    pub fn pull(&self, cue: &Cue) -> f32 {
        match self.commit {
            true => cue.stop,
            false => cue.success,
        }
    }

    pub fn walked_from(&self, vp: Vp) -> &[(Vp, f64)] {
        self.walked.get(&vp).map_or(&[], Vec::as_slice)
    }

    /// The strongest remembered success, ties to the lowest viewpoint.
    pub fn best_success(&self) -> Option<&Cue> {
        self.cues
            .iter()
            .filter(|c| c.success > 0.0)
            .fold(None::<&Cue>, |best, c| match best {
                Some(b) if b.success >= c.success => Some(b),
                _ => Some(c),
            })
    }

    /// The local policy's way to the strongest remembered success: the walked distances to
    /// it (none without a remembered success).
    pub fn toward(&self) -> Option<Toward<'_>> {
        let cue = self.best_success()?;
        Some(Toward {
            cue,
            distances: self.distances_to(cue.viewpoint),
        })
    }

    /// Walked distances to `target` from every walked viewpoint that reaches it (Dijkstra
    /// over the walked edges only).
    pub fn distances_to(&self, target: Vp) -> BTreeMap<Vp, f64> {
        walked_distances(&self.walked, target, f64::INFINITY)
    }
}

/// Walked distances from `from` to every walked viewpoint within `limit` of it (Dijkstra
/// over the walked edges only; walked edges are undirected, so these are distances *to*
/// `from` too).
pub fn walked_distances(walked: &Adjacency, from: Vp, limit: f64) -> BTreeMap<Vp, f64> {
    let mut dist = BTreeMap::new();
    dist.insert(from, 0.0);
    let mut heap = BinaryHeap::new();
    heap.push(Queued(0.0, from));
    while let Some(Queued(d, v)) = heap.pop() {
        if dist.get(&v).is_some_and(|&best| d > best) {
            continue;
        }
        for &(nb, w) in walked.get(&v).map_or(&[][..], Vec::as_slice) {
            let len = d + w;
            if len <= limit && dist.get(&nb).is_none_or(|&best| len < best) {
                dist.insert(nb, len);
                heap.push(Queued(len, nb));
            }
        }
    }
    dist
}

/// The walked way to a remembered success ([`Recall::toward`]).
#[derive(Debug, Clone)]
pub struct Toward<'a> {
    pub cue: &'a Cue,
    distances: BTreeMap<Vp, f64>,
}

impl Toward<'_> {
    /// Which of the `hops` (neighbour, length; in the panorama's order) from `here` is the
    /// next one of the shortest walked route: a neighbour walked closer to the cue, the
    /// shortest total first. `None` off the walked routes.
    pub fn next_hop(&self, here: Vp, hops: impl Iterator<Item = (Vp, f64)>) -> Option<usize> {
        let d_here = *self.distances.get(&here)?;
        hops.enumerate()
            .filter_map(|(j, (v, len))| {
                let d = *self.distances.get(&v)?;
                (d < d_here).then_some((j, d + len))
            })
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .map(|(j, _)| j)
    }
}

/// A min-heap entry on length, ties by viewpoint (so routes never depend on hashing).
#[derive(PartialEq)]
pub(crate) struct Queued(pub f64, pub Vp);
impl Eq for Queued {}
impl PartialOrd for Queued {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for Queued {
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        other
            .0
            .total_cmp(&self.0)
            .then_with(|| other.1.cmp(&self.1))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn recall() -> Recall {
        let mut walked = Adjacency::new();
        for (a, b, w) in [(0, 1, 1.0), (1, 2, 1.0), (2, 3, 1.0), (0, 3, 5.0)] {
            walked.entry(a).or_default().push((b, w));
            walked.entry(b).or_default().push((a, w));
        }
        let src = |success| Source {
            index: 4,
            success,
            word: "sink".into(),
            same_start: false,
            labelled: true,
            saw: None,
        };
        Recall {
            cues: vec![
                Cue {
                    viewpoint: 2,
                    success: 0.8,
                    fail: 0.0,
                    tally: 0.8,
                    stop: 0.8,
                    source: src(true),
                },
                Cue {
                    viewpoint: 3,
                    success: 0.0,
                    fail: 0.6,
                    tally: -0.6,
                    stop: -0.6,
                    source: src(false),
                },
            ],
            walked: Arc::new(walked),
            weight: 2.0,
            commit: false,
        }
    }

    #[test]
    fn biases_follow_the_evidence() {
        let r = recall();
        assert_eq!(r.go_bias(2), 1.6);
        assert_eq!(r.stop_bias(2), 1.6);
        assert_eq!(r.stop_bias(3), -1.2);
        assert_eq!(r.go_bias(3), 0.0);
        assert_eq!(r.stop_bias(7), 0.0);
        assert_eq!(r.best_success().map(|c| c.viewpoint), Some(2));
    }

    #[test]
    fn walked_distances_use_walked_edges_only() {
        let r = recall();
        let d = r.distances_to(2);
        assert_eq!(d[&0], 2.0);
        assert_eq!(d[&3], 1.0);
        assert!(!d.contains_key(&9));
        // From 0 the way to the success at 2 goes by 1, not by 3 (walked 5 m away).
        let t = r.toward().unwrap();
        assert_eq!(t.next_hop(0, [(3, 5.0), (1, 1.0)].into_iter()), Some(1));
        assert_eq!(t.next_hop(9, [(1, 1.0)].into_iter()), None);
    }

    #[test]
    fn a_shaped_decision_reads_as_words() {
        let mut s = Shaped {
            decision: 1,
            viewpoint: 2,
            here: true,
            source: Source {
                index: 411,
                success: true,
                word: "pillow".into(),
                same_start: false,
                labelled: true,
                saw: None,
            },
        };
        assert_eq!(
            s.describe("x"),
            "remembered: success here for 'pillow', episode 412"
        );
        s.source.same_start = true;
        s.here = false;
        assert_eq!(
            s.describe("the hall"),
            "remembered: success at the hall for 'pillow' from this start, episode 412"
        );
        s.source.word.clear();
        assert_eq!(
            s.describe("the hall"),
            "remembered: success at the hall from this start, episode 412"
        );
        // The map's evidence: what was seen there, and the label there when one backs it.
        s.source.same_start = false;
        s.source.word = "pillow".into();
        s.source.saw = Some(Saw {
            objects: "pillow, bed".into(),
            episode: 87,
        });
        assert_eq!(
            s.describe("place 12"),
            "map: heading for place 12: saw pillow, bed there, episode 88; success there for 'pillow', episode 412"
        );
        s.source.labelled = false;
        s.here = true;
        assert_eq!(s.describe("x"), "map: saw pillow, bed here, episode 88");
    }
}
