//! The graph policy's topological map: DUET's dual-scale idea at this project's size.
//!
//! During an episode the agent keeps a map of what it has seen: the viewpoints it has
//! visited and the frontier, every navigable viewpoint seen from a visited one but not yet
//! visited itself. Each frontier node remembers what was seen toward it (the last time it
//! was seen): the place and wall appearance of that direction, the objects in that view with
//! their word matches, its elevation. At every decision the options are all frontier nodes
//! (in the order they were discovered) and STOP. An option's input is the local policy's
//! candidate input, with the direction and distance recomputed from where the agent stands
//! (the heading toward the node and the length of the shortest known path), plus the graph
//! inputs: its best word match, how many objects named by the instruction are in that view,
//! and how many hops away it is.
//!
//! How the local scale is fused in: the frontier nodes next to the agent are exactly its local
//! candidates, and their inputs are the live view of this panorama (seen now, not remembered),
//! with hops 0; the network scores near and far nodes with one scorer, so a neighbour's fine
//! view competes directly with a remembered far node. (DUET adds a learned gate between a
//! local and a global scorer; with one scorer of this size we found no need for a second.)
//!
//! The agent walks the shortest known path to the node chosen (every viewpoint on the way is
//! listed in the trajectory). STOP, or the step cap, ends the episode at the visited
//! viewpoint whose STOP probability was highest when the agent stood there, walking back if
//! it is not here, as DUET does: so going one node too far costs nothing.

use std::collections::{BinaryHeap, HashMap};
use std::sync::Arc;

use super::features::{CAND_FIXED, GRAPH_CAND_EXTRA, StepObs};
use super::recall::{Queued, Recall};
use crate::world::lexicon::EMBED_DIM;
use crate::world::{Scene, Vp, elevation_between, heading_between, wrap_angle};

/// Where the direction and distance inputs sit in an option's fixed input (see
/// [`super::features::CAND_FIXED`]).
const SIN_HEADING: usize = EMBED_DIM + 3;
const COS_HEADING: usize = EMBED_DIM + 4;
const SIN_ELEVATION: usize = EMBED_DIM + 5;
const DISTANCE: usize = EMBED_DIM + 6;
const IS_STOP: usize = EMBED_DIM + 7;
const HOPS: usize = CAND_FIXED + GRAPH_CAND_EXTRA - 1;

/// What a frontier node remembers.
#[derive(Debug, Clone, Default)]
struct Node {
    /// Its option input as last seen (direction fields are recomputed at each decision).
    fixed: Vec<f32>,
    /// The object rows of that view, `obj_in` values each, and their scene ids.
    objects: Vec<f32>,
    ids: Vec<usize>,
}

/// One episode's map. Reused across episodes (cleared by [`TopoMap::clear`]).
#[derive(Debug, Clone, Default)]
pub struct TopoMap {
    /// Visited viewpoints, in the order first reached.
    pub visited: Vec<Vp>,
    /// Seen but not visited, in the order first seen: the options of the next decision.
    pub frontier: Vec<Vp>,
    nodes: HashMap<Vp, Node>,
    /// Shortest known routes from the current viewpoint, per viewpoint.
    routes: HashMap<Vp, Leg>,
    /// With memory ([`Recall`]): the edges walked in earlier episodes of this house, which
    /// routes may follow; and the remembered successes offered as options beyond the
    /// frontier, each with its view as the agent saw it when it stood there.
    walked: Arc<super::recall::Adjacency>,
    recalled: Vec<(Vp, Node)>,
    /// The options of the last decision, STOP excluded: the frontier, then the recalled
    /// places reachable now.
    pub options: Vec<Vp>,
}

/// The last leg of a shortest known route: its length, hops, and the viewpoint before.
#[derive(Debug, Clone, Copy)]
struct Leg {
    len: f64,
    hops: usize,
    prev: Vp,
}

impl TopoMap {
    pub fn clear(&mut self) {
        self.visited.clear();
        self.frontier.clear();
        self.nodes.clear();
        self.routes.clear();
        self.walked = Arc::default();
        self.recalled.clear();
        self.options.clear();
    }

    /// Starts an episode with memory's read of this house: its walked edges join the known
    /// routes, and each remembered success (`views[i]`: the graph observation at
    /// `recall.cues`' successes, in order, taken when the agent stood there) may become an
    /// option. Call after [`TopoMap::clear`].
    pub fn remember(&mut self, recall: &Recall, views: &[(Vp, StepObs)]) {
        self.walked = Arc::clone(&recall.walked);
        self.recalled.clear();
        for (vp, obs) in views {
            let width = obs.cand_fixed.len() / obs.num_options().max(1);
            let obj_in = obs.objects.len() / obs.num_objects().max(1);
            let stop = obs.num_options() - 1;
            let mut fixed = obs.cand_fixed[stop * width..(stop + 1) * width].to_vec();
            fixed[IS_STOP] = 0.0;
            let (a, b) = obs.cand_ranges[stop];
            let mut node = Node {
                fixed,
                ..Node::default()
            };
            for &o in &obs.cand_objects[a as usize..b as usize] {
                let o = o as usize;
                node.objects
                    .extend_from_slice(&obs.objects[o * obj_in..(o + 1) * obj_in]);
                node.ids.push(obs.object_ids[o]);
            }
            self.recalled.push((*vp, node));
        }
    }

    /// The frontier at each decision of a graph rollout, from its path and the path index of
    /// each decision ([`crate::policy::agent::Rollout::decisions`]): what the options were,
    /// in order, for a front end to draw with their probabilities. The map is a function of
    /// where the agent stood to decide (panoramas list neighbours in graph order).
    pub fn frontiers(scene: &Scene, path: &[Vp], decisions: &[usize]) -> Vec<Vec<Vp>> {
        let mut map = TopoMap::default();
        decisions
            .iter()
            .map(|&at| {
                let here = path.get(at).copied().unwrap_or(0);
                map.visit(here);
                for &(nb, _) in scene.graph.neighbours(here) {
                    map.discover(nb);
                }
                map.frontier.clone()
            })
            .collect()
    }

    pub fn is_visited(&self, vp: Vp) -> bool {
        self.visited.contains(&vp)
    }

    /// The agent stands at `here` and has observed `local` there (the graph inputs of this
    /// panorama, [`super::Encoders::observe_as`], candidates in the panorama's order, with
    /// `cands` their viewpoints): `here` leaves the frontier, its unvisited neighbours join
    /// it or refresh what they remember, and the known routes from `here` are recomputed.
    pub fn arrive(&mut self, scene: &Scene, here: Vp, cands: &[Vp], local: &StepObs) {
        self.visit(here);
        let width = local.cand_fixed.len() / local.num_options().max(1);
        let obj_in = local.objects.len() / local.num_objects().max(1);
        for (j, &vp) in cands.iter().enumerate() {
            if !self.discover(vp) {
                continue;
            }
            let node = self.nodes.entry(vp).or_default();
            node.fixed.clear();
            node.fixed
                .extend_from_slice(&local.cand_fixed[j * width..(j + 1) * width]);
            node.objects.clear();
            node.ids.clear();
            let (a, b) = local.cand_ranges[j];
            for &o in &local.cand_objects[a as usize..b as usize] {
                let o = o as usize;
                node.objects
                    .extend_from_slice(&local.objects[o * obj_in..(o + 1) * obj_in]);
                node.ids.push(local.object_ids[o]);
            }
        }
        self.route_from(scene, here);
    }

    /// The agent stands at `here` without looking (the step cap ended the episode there):
    /// it is visited, and the known routes start from it.
    pub fn stand(&mut self, scene: &Scene, here: Vp) {
        self.visit(here);
        self.route_from(scene, here);
    }

    /// `vp` is seen: it joins the frontier unless visited or already there. Whether it is
    /// on the frontier now.
    fn discover(&mut self, vp: Vp) -> bool {
        if self.is_visited(vp) {
            return false;
        }
        if !self.frontier.contains(&vp) {
            self.frontier.push(vp);
        }
        true
    }

    fn visit(&mut self, here: Vp) {
        if !self.is_visited(here) {
            self.visited.push(here);
        }
        self.frontier.retain(|&v| v != here);
        self.nodes.remove(&here);
    }

    /// Dijkstra from `here` through visited viewpoints; a frontier node is reached from its
    /// best visited neighbour.
    fn route_from(&mut self, scene: &Scene, here: Vp) {
        self.routes.clear();
        let start = Leg {
            len: 0.0,
            hops: 0,
            prev: here,
        };
        self.routes.insert(here, start);
        let mut heap = BinaryHeap::new();
        heap.push(Queued(0.0, here));
        while let Some(Queued(d, v)) = heap.pop() {
            let hops = match self.routes.get(&v) {
                Some(leg) if d <= leg.len => leg.hops,
                _ => continue,
            };
            // A frontier node ends a route, unless the agent walked on from it before.
            let seen = if self.is_visited(v) {
                scene.graph.neighbours(v)
            } else {
                &[]
            };
            let walked = self.walked.get(&v).map_or(&[][..], Vec::as_slice);
            for &(nb, w) in seen.iter().chain(walked) {
                if !self.is_visited(nb)
                    && !self.nodes.contains_key(&nb)
                    && !self.walked.contains_key(&nb)
                {
                    continue;
                }
                let len = d + w;
                if self.routes.get(&nb).is_none_or(|leg| len < leg.len) {
                    let leg = Leg {
                        len,
                        hops: hops + 1,
                        prev: v,
                    };
                    self.routes.insert(nb, leg);
                    heap.push(Queued(len, nb));
                }
            }
        }
    }

    /// The length of the shortest known route to `to` (see [`TopoMap::route`]).
    pub fn known_length(&self, to: Vp) -> Option<f64> {
        self.routes.get(&to).map(|leg| leg.len)
    }

    /// The shortest known route from the viewpoint of the last [`TopoMap::arrive`] to `to`
    /// (a visited or frontier viewpoint), both ends included; its length in metres.
    pub fn route(&self, to: Vp) -> Option<(Vec<Vp>, f64)> {
        let len = self.known_length(to)?;
        let mut path = vec![to];
        let mut v = to;
        while let Some(leg) = self.routes.get(&v).filter(|leg| leg.hops > 0) {
            path.push(leg.prev);
            v = leg.prev;
        }
        path.reverse();
        Some((path, len))
    }

    /// The graph decision's observation into `out`: every frontier node, then the recalled
    /// places reachable now ([`TopoMap::remember`]), then STOP (the local observation's STOP
    /// option); [`TopoMap::options`] lists them. Objects are the local rows (for the
    /// neighbours and STOP) followed by each remembered far node's rows.
    pub fn observe_options(
        &mut self,
        scene: &Scene,
        here: Vp,
        heading: f64,
        cands: &[Vp],
        local: &StepObs,
        out: &mut StepObs,
    ) {
        out.clear();
        out.objects.extend_from_slice(&local.objects);
        out.object_ids.extend_from_slice(&local.object_ids);
        let width = local.cand_fixed.len() / local.num_options().max(1);
        let pos = scene.graph.position(here);
        self.options.clear();
        for &f in &self.frontier {
            self.options.push(f);
            let start = out.cand_objects.len() as u32;
            match cands.iter().position(|&c| c == f) {
                Some(j) => {
                    // A neighbour: this panorama's own view of it.
                    out.cand_fixed
                        .extend_from_slice(&local.cand_fixed[j * width..(j + 1) * width]);
                    let (a, b) = local.cand_ranges[j];
                    out.cand_objects
                        .extend_from_slice(&local.cand_objects[a as usize..b as usize]);
                }
                None => self.far(scene, pos, heading, f, &self.nodes[&f], out),
            }
            out.cand_ranges.push((start, out.cand_objects.len() as u32));
        }
        for (vp, node) in &self.recalled {
            let vp = *vp;
            if self.is_visited(vp) || self.frontier.contains(&vp) || !self.routes.contains_key(&vp)
            {
                continue;
            }
            self.options.push(vp);
            let start = out.cand_objects.len() as u32;
            self.far(scene, pos, heading, vp, node, out);
            out.cand_ranges.push((start, out.cand_objects.len() as u32));
        }
        let stop = local.num_options() - 1;
        out.cand_fixed
            .extend_from_slice(&local.cand_fixed[stop * width..(stop + 1) * width]);
        let (a, b) = local.cand_ranges[stop];
        let start = out.cand_objects.len() as u32;
        out.cand_objects
            .extend_from_slice(&local.cand_objects[a as usize..b as usize]);
        out.cand_ranges.push((start, out.cand_objects.len() as u32));
    }

    /// A node not next to the agent as an option of `out`: what it remembers, with the
    /// direction and distance recomputed from `pos` along the known route.
    fn far(
        &self,
        scene: &Scene,
        pos: [f64; 3],
        heading: f64,
        f: Vp,
        node: &Node,
        out: &mut StepObs,
    ) {
        let (len, hops) = self
            .routes
            .get(&f)
            .map_or((0.0, 1), |leg| (leg.len, leg.hops));
        let fixed_at = out.cand_fixed.len();
        out.cand_fixed.extend_from_slice(&node.fixed);
        let first = out.object_ids.len();
        out.objects.extend_from_slice(&node.objects);
        out.object_ids.extend_from_slice(&node.ids);
        let n = node.ids.len();
        out.cand_objects
            .extend((first..first + n).map(|o| o as u16));
        let there = scene.graph.position(f);
        let h = wrap_angle(heading_between(pos, there) - heading);
        let fixed = &mut out.cand_fixed[fixed_at..];
        fixed[SIN_HEADING] = h.sin() as f32;
        fixed[COS_HEADING] = h.cos() as f32;
        fixed[SIN_ELEVATION] = elevation_between(pos, there).sin() as f32;
        fixed[DISTANCE] = (len / 3.0) as f32;
        fixed[HOPS] = hops.saturating_sub(1) as f32 / 4.0;
    }
}

/// What the imitation expert does at a map state.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Expert {
    /// The goal is here.
    Stop,
    /// Go to this frontier option.
    Go(usize),
    /// The goal was visited earlier: STOP ends there if the policy scored it best, and no
    /// move in the graph action space is right, so there is no label.
    Behind,
}

/// The imitation expert's choice in the graph action space, re-planned from any map state:
/// from `here`, the frontier node `f` minimising (shortest known route to `f`) + (shortest
/// path from `f` to the goal), ties to the earliest discovered; that is the first leg of a
/// shortest path to the goal given what the agent may walk.
pub fn expert_choice(scene: &Scene, map: &TopoMap, here: Vp, goal: Vp) -> Expert {
    if here == goal {
        return Expert::Stop;
    }
    if map.is_visited(goal) {
        return Expert::Behind;
    }
    let mut best: Option<(f64, usize)> = None;
    for (i, &f) in map.frontier.iter().enumerate() {
        let Some(known) = map.known_length(f) else {
            continue;
        };
        let cost = known + scene.graph.distance(f, goal);
        if best.is_none_or(|(b, _)| cost < b - 1e-9) {
            best = Some((cost, i));
        }
    }
    best.map_or(Expert::Behind, |(_, i)| Expert::Go(i))
}
