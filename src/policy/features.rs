//! What the frozen encoders read: the raw observation of one step, built from the simulator's
//! panorama, and the instruction's word vectors.
//!
//! # What the visual encoder may use
//! Only what a camera at the current viewpoint records:
//! - for each object seen from here (any of the 36 views): the visual embedding of what it is
//!   (see below), its recorded colour (surface colour under the scene's light, sRGB / 255),
//!   the fraction of the view its largest box covers, and whether it is seen looking down,
//!   level or up;
//! - for each navigable direction: the objects seen in the view it falls in, the appearance of
//!   the place it leads to (the room seen through that opening) and its recorded wall colour,
//!   and its heading, elevation and distance relative to the agent;
//! - for "here" (the STOP option): the current room's appearance and every object seen here.
//!
//! Never the goal, never another viewpoint's objects, never a map of the house. (The graph
//! policy, [`super::graph`], remembers what it has itself seen this episode: the viewpoints
//! it has stood at and what it saw toward each neighbour; that is its own memory, built
//! from these same observations.)
//!
//! # Word matches (graph policy)
//! The graph policy also gets, for each object row, how well the instruction names it
//! ([`Encoders::name_match`]: the best [`Lexicon::relatedness`] between an instruction
//! word and the object's name, WordNet's synonyms and kinds on real scans) and the same
//! counting only the instruction's last third; and for each option the best of these among
//! the objects in its view and how many are named. The instruction's words and the objects'
//! names, nothing else.
//!
//! On a real scan (Matterport graph + REVERIE `BBox` files, see `world::matterport`) that
//! comes down to: each object's name (through the visual embedding below), its box size and
//! view row, the objects in each direction's view, and the geometry of each direction. The
//! files carry no colours or rooms, so every object's recorded colour is the same neutral grey
//! and every place embedding is the zero vector there.
//!
//! # Visual embeddings (a CLIP-like camera model)
//! A pretrained visual encoder places the image of a kitchen near the text "kitchen". We model
//! it so: the appearance of a room or object is the [`Lexicon`] vector of its name, moved by
//! the light it is seen under, `normalize(v(name) + LIGHT_RESPONSE · R · (gain − 1))`, with `R`
//! a fixed random D×3 matrix. Training houses' light barely moves it; the val-unseen light moves
//! it a lot, but a kitchen still looks like a kitchen. Names unknown to a scene (real scans
//! without room labels) give the zero vector.

use std::collections::HashMap;

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::kind::PolicyKind;
use crate::sim::Panorama;
use crate::world::lexicon::EMBED_DIM;
use crate::world::{Lexicon, Lighting, Scene, VIEW_HEIGHT, VIEW_WIDTH, tokenize};

/// Token input: word vector plus 4 position features.
pub const LANG_IN: usize = EMBED_DIM + 4;
// The input widths that tell the two navigators apart live with them.
pub use super::kind::{CAND_FIXED, GRAPH_CAND_EXTRA, GRAPH_OBJ_EXTRA, OBJ_IN};
/// How far the light moves a visual embedding (see the module doc).
pub const LIGHT_RESPONSE: f32 = 2.0;
/// Instructions are cut at this many tokens.
pub const MAX_TOKENS: usize = 60;

/// One step's raw observation, in flat reusable buffers.
#[derive(Debug, Default)]
pub struct StepObs {
    /// `objects.len() / OBJ_IN` objects seen from here.
    pub objects: Vec<f32>,
    /// Candidates then STOP last: `CAND_FIXED` values each.
    pub cand_fixed: Vec<f32>,
    /// `cand_objects[cand_ranges[j].0..cand_ranges[j].1]`: objects in candidate `j`'s view.
    pub cand_ranges: Vec<(u32, u32)>,
    pub cand_objects: Vec<u16>,
    /// Scene object index of each object row (for grounding predictions).
    pub object_ids: Vec<usize>,
    /// Offsets added to the options' scores (memory's evidence, [`super::recall`]); empty
    /// for none.
    pub bias: Vec<f32>,
    /// Each option's place and appearance buckets (place inputs, see
    /// [`super::model::PLACE_TABLES`]); empty for a policy without them.
    pub place: Vec<[u32; 2]>,
}

impl Clone for StepObs {
    fn clone(&self) -> Self {
        let mut out = StepObs::default();
        out.clone_from(self);
        out
    }

    /// Field by field, so a warm buffer is reused (the derived `clone_from` reallocates).
    fn clone_from(&mut self, source: &Self) {
        self.objects.clone_from(&source.objects);
        self.cand_fixed.clone_from(&source.cand_fixed);
        self.cand_ranges.clone_from(&source.cand_ranges);
        self.cand_objects.clone_from(&source.cand_objects);
        self.object_ids.clone_from(&source.object_ids);
        self.bias.clone_from(&source.bias);
        self.place.clone_from(&source.place);
    }
}

impl StepObs {
    pub fn num_objects(&self) -> usize {
        self.object_ids.len()
    }
    /// Candidates including STOP.
    pub fn num_options(&self) -> usize {
        self.cand_ranges.len()
    }
    pub fn clear(&mut self) {
        self.objects.clear();
        self.cand_fixed.clear();
        self.cand_ranges.clear();
        self.cand_objects.clear();
        self.object_ids.clear();
        self.bias.clear();
        self.place.clear();
    }
}

/// Words of an instruction that never name an object: articles, prepositions and the
/// language of moving. WordNet has nouns for some ("turn", "left", "walk"), and an object
/// never answers to them.
const NOT_OBJECT_WORDS: &[&str] = &[
    "the", "and", "you", "your", "then", "into", "onto", "with", "from", "that", "this", "there",
    "here", "where", "which", "who", "its", "for", "are", "was", "will", "until", "once", "when",
    "after", "before", "through", "towards", "toward", "between", "across", "past", "near", "next",
    "front", "behind", "inside", "outside", "around", "over", "under", "above", "below", "left",
    "right", "turn", "walk", "head", "go", "stop", "wait", "exit", "enter", "continue", "straight",
    "forward", "back", "side", "way", "end", "top", "bottom", "step", "steps", "room", "area",
    "please", "bring", "find", "get", "take", "move", "make", "one", "two", "three", "first",
    "second", "third", "level", "floor", "down", "stand",
];

/// Word pairs whose relatedness is kept between episodes, at most.
const RELATED_CACHE: usize = 200_000;

/// A match this good counts as the instruction naming the object (a synonym or a kind of
/// it, [`Lexicon::relatedness`]); the count feature counts these.
pub const MATCH_NAMED: f32 = 0.5;

/// Word and name vectors, cached; the only way the policy reads the lexicon.
#[derive(Debug, Clone)]
pub struct Encoders {
    lexicon: Lexicon,
    cache: HashMap<String, [f32; EMBED_DIM]>,
    response: [[f32; 3]; EMBED_DIM],
    /// The current instruction's words that may name an object, each with whether it comes
    /// in the instruction's last third (where the goal is usually named: "... by the bed").
    instr_words: Vec<(String, bool)>,
    /// Object name → its match with the current instruction.
    name_match: HashMap<String, [f32; 2]>,
    /// (instruction word, name word) → relatedness, across episodes.
    related: HashMap<(String, String), f32>,
    /// The last observation's object matches (any word, last-third words), one per row
    /// (graph inputs only).
    matches: Vec<[f32; 2]>,
}

impl Encoders {
    pub fn new(lexicon: Lexicon) -> Self {
        // The camera's response to light: fixed, like a pretrained encoder's weights.
        let mut rng = ChaCha8Rng::seed_from_u64(0x00c1_1e55_ca3e_7a01);
        let mut response = [[0f32; 3]; EMBED_DIM];
        for row in &mut response {
            for x in row.iter_mut() {
                *x = (rng.random::<f32>() - 0.5) * 2.0 / (EMBED_DIM as f32).sqrt() * 3.0;
            }
        }
        Encoders {
            lexicon,
            cache: HashMap::new(),
            response,
            instr_words: Vec::new(),
            name_match: HashMap::new(),
            related: HashMap::new(),
            matches: Vec::new(),
        }
    }

    /// How well the current instruction names an object called `name`, in [0, 1]: the best
    /// [`Lexicon::relatedness`] between one of its words and the whole name or its head
    /// (last) word, a modifier word counting half ("towel" names a "towel rack" less than a
    /// "bath towel"). The second value counts only the words of the instruction's last
    /// third. Reads the instruction and the name, never the goal.
    pub fn name_match(&mut self, name: &str) -> [f32; 2] {
        if let Some(&m) = self.name_match.get(name) {
            return m;
        }
        let words = tokenize(name);
        let whole = words.join("_");
        let mut best = [0f32; 2];
        let instr = std::mem::take(&mut self.instr_words);
        for (w, late) in &instr {
            let mut m = 0f32;
            for (i, nw) in words.iter().enumerate() {
                let weight = if i + 1 == words.len() { 1.0 } else { 0.5 };
                if weight > m {
                    m = m.max(weight * self.related(w, nw));
                }
            }
            if words.len() > 1 && m < 1.0 {
                m = m.max(self.related(w, &whole));
            }
            best[0] = best[0].max(m);
            if *late {
                best[1] = best[1].max(m);
            }
        }
        self.instr_words = instr;
        self.name_match.insert(name.to_string(), best);
        best
    }

    /// The words of `text` that may name an object (as the word matches read them), each
    /// once, in order.
    pub fn object_words(text: &str) -> Vec<String> {
        let mut out: Vec<String> = Vec::new();
        for w in tokenize(text) {
            if w.len() >= 3 && !NOT_OBJECT_WORDS.contains(&w.as_str()) && !out.contains(&w) {
                out.push(w);
            }
        }
        out
    }

    fn related(&mut self, a: &str, b: &str) -> f32 {
        let key = (a.to_string(), b.to_string());
        if let Some(&r) = self.related.get(&key) {
            return r;
        }
        let r = self.lexicon.relatedness(a, b);
        // Bounded: a long run meets ever more word pairs, and recomputing one is cheap.
        if self.related.len() >= RELATED_CACHE {
            self.related.clear();
        }
        self.related.insert(key, r);
        r
    }

    /// The last observation's object matches, one per object row (graph inputs only).
    pub fn matches(&self) -> &[[f32; 2]] {
        &self.matches
    }

    pub fn word(&mut self, w: &str) -> [f32; EMBED_DIM] {
        if let Some(v) = self.cache.get(w) {
            return *v;
        }
        let v = self.lexicon.embed(w);
        self.cache.insert(w.to_string(), v);
        v
    }

    /// Visual embedding of a named thing under `light`.
    pub fn visual(&mut self, name: &str, light: &Lighting) -> [f32; EMBED_DIM] {
        let words = tokenize(name);
        if words.is_empty() {
            return [0.0; EMBED_DIM];
        }
        let mut v = [0f32; EMBED_DIM];
        for w in &words {
            let e = self.word(w);
            for i in 0..EMBED_DIM {
                v[i] += e[i];
            }
        }
        let d = [
            light.gain[0] - 1.0,
            light.gain[1] - 1.0,
            light.gain[2] - 1.0,
        ];
        for (i, r) in self.response.iter().enumerate() {
            v[i] = v[i] / words.len() as f32
                + LIGHT_RESPONSE * (r[0] * d[0] + r[1] * d[1] + r[2] * d[2]);
        }
        let n = v.iter().map(|x| x * x).sum::<f32>().sqrt().max(1e-6);
        v.map(|x| x / n)
    }

    /// Token inputs of an instruction, `LANG_IN` values per token, into `out`.
    pub fn instruction(&mut self, text: &str, out: &mut Vec<f32>) {
        out.clear();
        let words = tokenize(text);
        self.name_match.clear();
        self.instr_words.clear();
        for (i, w) in words.iter().enumerate() {
            if w.len() < 3 || NOT_OBJECT_WORDS.contains(&w.as_str()) {
                continue;
            }
            let late = 3 * i >= 2 * words.len();
            match self.instr_words.iter_mut().find(|(x, _)| x == w) {
                Some(entry) => entry.1 |= late,
                None => self.instr_words.push((w.clone(), late)),
            }
        }
        let n = words.len().clamp(1, MAX_TOKENS);
        for (i, w) in words.iter().take(MAX_TOKENS).enumerate() {
            out.extend_from_slice(&self.word(w));
            let r = i as f32 / n as f32;
            let angle = std::f32::consts::PI * r;
            out.extend_from_slice(&[angle.sin(), angle.cos(), r, 1.0]);
        }
        if out.is_empty() {
            out.extend(std::iter::repeat_n(0.0, LANG_IN));
        }
    }

    /// The observation at `pano` (candidates in the panorama's order, then STOP); `visited`
    /// lists the viewpoints this episode has been at.
    pub fn observe(
        &mut self,
        scene: &Scene,
        pano: &Panorama,
        visited: &[usize],
        out: &mut StepObs,
    ) {
        self.observe_as(PolicyKind::Local, scene, pano, visited, out);
    }

    /// [`Encoders::observe`] with the inputs of `kind`: the graph policy's rows also carry
    /// each object's [`Encoders::name_match`] and each option's best match, count of named
    /// objects and hops (0 here: every option of one panorama is a neighbour).
    pub fn observe_as(
        &mut self,
        kind: PolicyKind,
        scene: &Scene,
        pano: &Panorama,
        visited: &[usize],
        out: &mut StepObs,
    ) {
        let graph = kind == PolicyKind::Graph;
        out.clear();
        self.matches.clear();
        let light = scene.lighting;
        let area = (VIEW_WIDTH * VIEW_HEIGHT) as f32;
        // Objects seen from here, one row each, with the views they are seen in.
        let sightings = &scene.sightings[pano.viewpoint];
        for s in sightings {
            let o = &scene.objects[s.object];
            out.objects
                .extend_from_slice(&self.visual(&o.category, &light));
            let rgb = light.apply(o.attributes.rgb.unwrap_or([128, 128, 128]));
            out.objects.extend(rgb.iter().map(|&c| c as f32 / 255.0));
            let (best, row) = s
                .views
                .iter()
                .map(|v| (v.bbox[2] * v.bbox[3] / area, v.view / 12))
                .fold((0f32, 1u8), |a, b| if b.0 > a.0 { b } else { a });
            out.objects
                .extend_from_slice(&[best.sqrt(), row as f32 - 1.0]);
            if graph {
                let m = self.name_match(&o.category);
                out.objects.extend_from_slice(&m);
                self.matches.push(m);
            }
            out.object_ids.push(s.object);
        }
        let place = |enc: &mut Self, vp: usize| -> ([f32; EMBED_DIM], [f32; 3]) {
            match scene.region_of(vp) {
                Some(r) => {
                    let wall = light.apply(r.wall_rgb.unwrap_or([128, 128, 128]));
                    (enc.visual(&r.kind, &light), wall.map(|c| c as f32 / 255.0))
                }
                None => ([0.0; EMBED_DIM], [0.5; 3]),
            }
        };
        let here = scene.viewpoints[pano.viewpoint].region;
        for c in &pano.candidates {
            let (look, wall) = place(self, c.viewpoint);
            let doorway = scene.viewpoints[c.viewpoint].region != here;
            let been = visited.contains(&c.viewpoint);
            let start = out.cand_objects.len() as u32;
            for (row, s) in sightings.iter().enumerate() {
                if s.views.iter().any(|v| v.view == c.view) {
                    out.cand_objects.push(row as u16);
                }
            }
            let count = out.cand_objects.len() as u32 - start;
            out.cand_fixed.extend_from_slice(&look);
            out.cand_fixed.extend_from_slice(&wall);
            out.cand_fixed.extend_from_slice(&[
                c.rel_heading.sin() as f32,
                c.rel_heading.cos() as f32,
                c.rel_elevation.sin() as f32,
                (c.distance / 3.0) as f32,
                0.0,
                count as f32 / 4.0,
                f32::from(u8::from(doorway)),
                f32::from(u8::from(been)),
            ]);
            if graph {
                let rows = &out.cand_objects[start as usize..];
                out.cand_fixed
                    .extend_from_slice(&match_features(&self.matches, rows, 0));
            }
            out.cand_ranges.push((start, start + count));
        }
        // STOP: here, with everything seen from here.
        let (look, wall) = place(self, pano.viewpoint);
        let start = out.cand_objects.len() as u32;
        out.cand_objects.extend(0..sightings.len() as u16);
        out.cand_fixed.extend_from_slice(&look);
        out.cand_fixed.extend_from_slice(&wall);
        out.cand_fixed.extend_from_slice(&[
            0.0,
            0.0,
            0.0,
            0.0,
            1.0,
            sightings.len() as f32 / 4.0,
            0.0,
            0.0,
        ]);
        if graph {
            let rows = &out.cand_objects[start as usize..];
            out.cand_fixed
                .extend_from_slice(&match_features(&self.matches, rows, 0));
        }
        out.cand_ranges.push((start, out.cand_objects.len() as u32));
    }
}

/// The bucket of viewpoint `viewpoint` of scan `scan` (place inputs): the id the
/// simulator reports, hashed (FNV-1a, so the same on every machine).
pub fn place_bucket(scan: &str, viewpoint: &str) -> u32 {
    let mut h = Fnv::default();
    h.write(scan.as_bytes());
    h.write(&[0]);
    h.write(viewpoint.as_bytes());
    h.finish()
}

/// The bucket of an appearance: the set of object instances seen in a view of `scan`. A
/// sum of one hash per instance, so the same set gives the same bucket in any order (and no
/// sorting: this runs for every option of every decision).
pub fn appearance_bucket(scan: &str, objects: impl Iterator<Item = usize>) -> u32 {
    let mut h = Fnv::default();
    h.write(scan.as_bytes());
    let base = h.0;
    let mut sum = 0u64;
    for id in objects {
        let mut o = Fnv(base);
        o.write(&(id as u64).to_le_bytes());
        sum = sum.wrapping_add(o.0);
    }
    let mut h = Fnv(base);
    h.write(&sum.to_le_bytes());
    h.finish()
}

/// Both buckets of every option of `obs` (options' viewpoints `options`, then STOP at
/// `here`) into `obs.place`.
pub fn place_inputs(scene: &Scene, here: usize, options: &[usize], obs: &mut StepObs) {
    obs.place.clear();
    for j in 0..obs.num_options() {
        let vp = options.get(j).copied().unwrap_or(here);
        let (a, b) = obs.cand_ranges[j];
        let look = appearance_bucket(
            &scene.id,
            obs.cand_objects[a as usize..b as usize]
                .iter()
                .map(|&o| obs.object_ids[o as usize]),
        );
        obs.place
            .push([place_bucket(&scene.id, &scene.viewpoints[vp].id), look]);
    }
}

#[derive(Debug)]
struct Fnv(u64);
impl Default for Fnv {
    fn default() -> Self {
        Fnv(0xcbf2_9ce4_8422_2325)
    }
}
impl Fnv {
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 ^= b as u64;
            self.0 = self.0.wrapping_mul(0x0000_0100_0000_01b3);
        }
    }
    fn finish(&self) -> u32 {
        (self.0 ^ (self.0 >> 32)) as u32
    }
}

/// The graph policy's extra option inputs ([`GRAPH_CAND_EXTRA`]): the best match among the
/// object rows `rows` (indices into `matches`), how many are named (/ 2), the best match to
/// the instruction's last third, and `hops` (/ 4).
pub fn match_features(matches: &[[f32; 2]], rows: &[u16], hops: usize) -> [f32; GRAPH_CAND_EXTRA] {
    let (mut best, mut late, mut named) = (0f32, 0f32, 0usize);
    for &r in rows {
        let [m, l] = matches[r as usize];
        best = best.max(m);
        late = late.max(l);
        named += usize::from(m >= MATCH_NAMED);
    }
    [best, named as f32 / 2.0, late, hops as f32 / 4.0]
}
