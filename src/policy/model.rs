//! The navigation policy: frozen language and visual encoders, then the adaptable cross-modal
//! part, as the paper adapts "from the cross-modal encoder onward".
//!
//! Per episode the instruction's tokens are encoded once, `t_i = tanh(W_lang [w_i; pos_i] + b)`,
//! and the state starts at `h_0 = tanh(W_init mean(t) + b)`. At each step, with `z_o` the
//! encodings of the objects seen here, `z_o = tanh(W_obj x_o + b)`, and for each option `j`
//! (every navigable candidate, then STOP) `v_j = tanh(W_vis [fixed_j; mean_{o in view j} z_o] + b)`:
//!
//! - attention of the state over the instruction: `q = W_attn h + b`,
//!   `α = softmax(t · q / √H)`, `c = Σ α_i t_i`;
//! - option scores `s_j = v_act · tanh(W_act [v_j; c; h] + b_act) + m_j`, policy
//!   `softmax(s)`, where `m_j` is memory's fixed evidence for option `j` (0 without memory,
//!   see [`super::recall`]);
//! - after moving to option `a`, the history `h' = tanh(W_hist [h; v_a; c] + b)`.
//!
//! For object goals, grounding at the final viewpoint scores each object seen there:
//! `β = softmax(t · q_g / √H)`, `c_g = Σ β_i t_i`, `r_o = z_o · (W_g c_g + b_g)`.
//!
//! All parameters live in one flat buffer ([`ParamLayout`]); forward and backward run on faer
//! views of it and write into preallocated tape buffers that are reused across episodes.
//!
//! Why one attention per step from the state rather than one per candidate view: we tried
//! the latter (`q_j = W [h; v_j] + b`, each option scored with its own context) on synth:7.
//! It generalised worse (val-unseen SR 31.7 against 37.4, val-seen equal at 65.9) and adapted
//! worse (held-out gain +6.7 against +8.3 with the default FeedTTA settings, and greedy
//! adaptation then lost), so the candidates meet the instruction through the state's context
//! `c` inside the scorer instead.

// Index loops mirror the equations in the doc comment above (several arrays indexed by the
// same token/dimension), so clippy's iterator rewrite would obscure them.
#![allow(clippy::needless_range_loop)]

use std::ops::Range;

use serde::{Deserialize, Serialize};

use super::features::{CAND_FIXED, GRAPH_CAND_EXTRA, GRAPH_OBJ_EXTRA, LANG_IN, OBJ_IN, StepObs};
use super::ops::{Scalar, add_assign, dot, matvec, matvec_t_add, outer_add, softmax_inplace};

/// Which navigator: the same network reading two action spaces.
///
/// - `Local`: the options are the navigable viewpoints next to the agent, then STOP.
/// - `Graph`: the options are the episode map's frontier (every viewpoint seen but not yet
///   visited, however far) then STOP, and the agent walks the shortest known path to the
///   one chosen; STOP ends at the visited viewpoint whose STOP probability was highest
///   (see [`crate::policy::graph`]). Its inputs add the instruction-to-object word matches
///   (`GRAPH_CAND_EXTRA` per option, `GRAPH_OBJ_EXTRA` per object) and how far each option is.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PolicyKind {
    #[default]
    Local,
    Graph,
}

impl PolicyKind {
    pub fn is_local(&self) -> bool {
        *self == PolicyKind::Local
    }
    pub fn name(self) -> &'static str {
        match self {
            PolicyKind::Local => "local",
            PolicyKind::Graph => "graph",
        }
    }
    /// Width of one option's fixed input.
    pub fn cand_fixed(self) -> usize {
        match self {
            PolicyKind::Local => CAND_FIXED,
            PolicyKind::Graph => CAND_FIXED + GRAPH_CAND_EXTRA,
        }
    }
    /// Width of one object's input.
    pub fn obj_in(self) -> usize {
        match self {
            PolicyKind::Local => OBJ_IN,
            PolicyKind::Graph => OBJ_IN + GRAPH_OBJ_EXTRA,
        }
    }
}

impl std::fmt::Display for PolicyKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for PolicyKind {
    type Err = ModelError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "local" => Ok(PolicyKind::Local),
            "graph" => Ok(PolicyKind::Graph),
            _ => Err(ModelError::UnknownKind(s.to_string())),
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModelConfig {
    pub hidden: usize,
    /// Absent in checkpoints written before the graph policy: those are all local, and a
    /// local config still writes exactly the JSON it always did.
    #[serde(default, skip_serializing_if = "PolicyKind::is_local")]
    pub kind: PolicyKind,
    /// Names of the parameter tensors a learner may change at test time.
    pub adaptable: Vec<String>,
    /// Buckets of each place table ([`PLACE_TABLES`]); 0 (and absent from the JSON) for a
    /// policy without place inputs, which every pretrained base is.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub places: usize,
}

fn is_zero(n: &usize) -> bool {
    *n == 0
}

/// Place inputs (`--places on`): four tables of per-place biases, appended after the
/// network's tensors. An option's score gets `PLACE_SCALE · (place.go[h(v)] + look.go[a])`,
/// with `h(v)` the bucket of the viewpoint id the simulator reports for where it leads and
/// `a` the bucket of its appearance fingerprint (the object instances in that view); STOP
/// gets the same from `place.stop` and `look.stop` for where the agent stands and all it
/// sees there. Zero at the start (a pretrained policy is unchanged), adapted by the
/// learners like any parameter: so "success here" can become a preference for this place.
pub const PLACE_TABLES: [&str; 4] = ["place.go", "place.stop", "look.go", "look.stop"];

/// Buckets per place table: the houses of a split hold a few thousand viewpoints, and a
/// collision only shares a bias between two places.
pub const PLACE_BUCKETS: usize = 4096;

/// How much one unit of a place parameter moves a score. Biases learn from one label at a
/// time at the network's learning rate; the scale makes one success move a place's score by
/// about `PLACE_SCALE² · lr` (0.3 at the default rate) instead of `lr`.
pub const PLACE_SCALE: f32 = 10.0;

impl ModelConfig {
    /// This config with place inputs: the tables appended and adaptable.
    pub fn with_places(&self) -> ModelConfig {
        let mut config = self.clone();
        config.places = PLACE_BUCKETS;
        for t in PLACE_TABLES {
            if !config.adaptable.iter().any(|a| a == t) {
                config.adaptable.push(t.to_string());
            }
        }
        config
    }
}

/// The cross-modal part, as the paper adapts it.
pub const DEFAULT_ADAPTABLE: &[&str] = &[
    "init.w", "init.b", "attn.w", "attn.b", "act.w", "act.b", "act.v", "hist.w", "hist.b",
    "ground.q", "ground.w", "ground.b",
];

impl Default for ModelConfig {
    fn default() -> Self {
        ModelConfig {
            hidden: 32,
            kind: PolicyKind::Local,
            adaptable: DEFAULT_ADAPTABLE.iter().map(|s| s.to_string()).collect(),
            places: 0,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ParamEntry {
    pub name: String,
    pub offset: usize,
    /// `[rows, cols]` (a vector has one column).
    pub shape: [usize; 2],
}

impl ParamEntry {
    pub fn range(&self) -> Range<usize> {
        self.offset..self.offset + self.shape[0] * self.shape[1]
    }
}

/// Names, shapes and offsets of every tensor in the flat buffer.
#[derive(Debug, Clone, PartialEq)]
pub struct ParamLayout {
    pub entries: Vec<ParamEntry>,
    pub total: usize,
}

impl ParamLayout {
    pub fn get(&self, name: &str) -> Option<&ParamEntry> {
        self.entries.iter().find(|e| e.name == name)
    }
}

#[derive(Debug, Clone)]
struct Slots {
    lang_w: Range<usize>,
    lang_b: Range<usize>,
    obj_w: Range<usize>,
    obj_b: Range<usize>,
    vis_w: Range<usize>,
    vis_b: Range<usize>,
    init_w: Range<usize>,
    init_b: Range<usize>,
    attn_w: Range<usize>,
    attn_b: Range<usize>,
    act_w: Range<usize>,
    act_b: Range<usize>,
    act_v: Range<usize>,
    hist_w: Range<usize>,
    hist_b: Range<usize>,
    ground_q: Range<usize>,
    ground_w: Range<usize>,
    ground_b: Range<usize>,
    /// Where [`PLACE_TABLES`] start, in order (`None` without place inputs).
    places: Option<[usize; 4]>,
}

#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    #[error("unknown parameter tensor `{0}` in the adaptable list")]
    UnknownTensor(String),
    #[error("hidden size must be between 4 and 256, not {0}")]
    BadHidden(usize),
    #[error("unknown policy kind `{0}` (expected local or graph)")]
    UnknownKind(String),
}

/// The policy's structure (no parameter values: those are a `&[T]` the caller owns).
#[derive(Debug, Clone)]
pub struct Model {
    pub config: ModelConfig,
    pub layout: ParamLayout,
    slots: Slots,
    /// 1 for adaptable dimensions, 0 for frozen ones.
    adaptable_mask: Vec<bool>,
    /// Width of an option's fixed input and of an object's input ([`PolicyKind`]).
    cand_fixed: usize,
    obj_in: usize,
}

impl Model {
    pub fn new(config: ModelConfig) -> Result<Self, ModelError> {
        let h = config.hidden;
        if !(4..=256).contains(&h) {
            return Err(ModelError::BadHidden(h));
        }
        let shapes: [(&str, [usize; 2]); 18] = [
            ("lang.w", [h, LANG_IN]),
            ("lang.b", [h, 1]),
            ("obj.w", [h, config.kind.obj_in()]),
            ("obj.b", [h, 1]),
            ("vis.w", [h, config.kind.cand_fixed() + h]),
            ("vis.b", [h, 1]),
            ("init.w", [h, h]),
            ("init.b", [h, 1]),
            ("attn.w", [h, h]),
            ("attn.b", [h, 1]),
            ("act.w", [h, 3 * h]),
            ("act.b", [h, 1]),
            ("act.v", [h, 1]),
            ("hist.w", [h, 3 * h]),
            ("hist.b", [h, 1]),
            ("ground.q", [h, 1]),
            ("ground.w", [h, h]),
            ("ground.b", [h, 1]),
        ];
        let mut entries = Vec::new();
        let mut offset = 0;
        let places = PLACE_TABLES.map(|t| (t, [config.places, 1]));
        let places = if config.places > 0 { &places[..] } else { &[] };
        for &(name, shape) in shapes.iter().chain(places) {
            entries.push(ParamEntry {
                name: name.to_string(),
                offset,
                shape,
            });
            offset += shape[0] * shape[1];
        }
        let layout = ParamLayout {
            entries,
            total: offset,
        };
        let r = |n: &str| layout.get(n).map(ParamEntry::range).unwrap_or(0..0);
        let slots = Slots {
            lang_w: r("lang.w"),
            lang_b: r("lang.b"),
            obj_w: r("obj.w"),
            obj_b: r("obj.b"),
            vis_w: r("vis.w"),
            vis_b: r("vis.b"),
            init_w: r("init.w"),
            init_b: r("init.b"),
            attn_w: r("attn.w"),
            attn_b: r("attn.b"),
            act_w: r("act.w"),
            act_b: r("act.b"),
            act_v: r("act.v"),
            hist_w: r("hist.w"),
            hist_b: r("hist.b"),
            ground_q: r("ground.q"),
            ground_w: r("ground.w"),
            ground_b: r("ground.b"),
            places: (config.places > 0).then(|| PLACE_TABLES.map(|t| r(t).start)),
        };
        let mut adaptable_mask = vec![false; layout.total];
        for name in &config.adaptable {
            let e = layout
                .get(name)
                .ok_or_else(|| ModelError::UnknownTensor(name.clone()))?;
            adaptable_mask[e.range()].fill(true);
        }
        Ok(Model {
            cand_fixed: config.kind.cand_fixed(),
            obj_in: config.kind.obj_in(),
            config,
            layout,
            slots,
            adaptable_mask,
        })
    }

    pub fn hidden(&self) -> usize {
        self.config.hidden
    }

    pub fn kind(&self) -> PolicyKind {
        self.config.kind
    }

    /// Input width of the visual encoder: an option's fixed input, then its pooled objects.
    fn cand_in(&self) -> usize {
        self.cand_fixed + self.hidden()
    }

    pub fn num_params(&self) -> usize {
        self.layout.total
    }

    /// Which dimensions of the flat buffer a learner may change.
    pub fn adaptable_mask(&self) -> &[bool] {
        &self.adaptable_mask
    }

    pub fn num_adaptable(&self) -> usize {
        self.adaptable_mask.iter().filter(|&&b| b).count()
    }

    /// Glorot-uniform weights and zero biases from `rng`.
    pub fn init_params(&self, rng: &mut impl rand::Rng) -> Vec<f32> {
        use rand::RngExt;
        let mut p = vec![0f32; self.layout.total];
        for e in &self.layout.entries {
            let [rows, cols] = e.shape;
            if cols == 1 && !e.name.ends_with(".v") && !e.name.ends_with(".q") {
                continue;
            }
            let limit = (6.0 / (rows + cols) as f32).sqrt();
            for x in &mut p[e.range()] {
                *x = (rng.random::<f32>() * 2.0 - 1.0) * limit;
            }
        }
        p
    }

    /// Encodes the instruction (`LANG_IN` values per token) and starts the episode.
    pub fn begin<T: Scalar>(&self, p: &[T], tokens: &[f32], tape: &mut Tape<T>) {
        let h = self.hidden();
        let s = &self.slots;
        let n_tok = tokens.len() / LANG_IN;
        tape.reset(h, n_tok);
        tape.tok_in
            .extend(tokens.iter().map(|&x| T::from_f64(x as f64)));
        tape.tokens.resize(n_tok * h, T::default());
        for i in 0..n_tok {
            let x = &tape.tok_in[i * LANG_IN..(i + 1) * LANG_IN];
            let y = &mut tape.tokens[i * h..(i + 1) * h];
            y.copy_from_slice(&p[s.lang_b.clone()]);
            matvec(y, &p[s.lang_w.clone()], x, true);
            for v in y.iter_mut() {
                *v = v.tanh();
            }
        }
        let inv = T::from_f64(1.0 / n_tok as f64);
        tape.tbar.fill(T::default());
        for i in 0..n_tok {
            add_assign(&mut tape.tbar, &tape.tokens[i * h..(i + 1) * h]);
        }
        for v in &mut tape.tbar {
            *v *= inv;
        }
        tape.h_all.extend_from_slice(&p[s.init_b.clone()]);
        matvec(&mut tape.h_all[..h], &p[s.init_w.clone()], &tape.tbar, true);
        for v in tape.h_all.iter_mut() {
            *v = v.tanh();
        }
    }

    /// One decision: scores every option of `obs` (candidates, then STOP) and returns the
    /// action probabilities. Record the chosen action with [`Model::act`].
    ///
    /// # Panics
    /// If the previous decision has no recorded action or was STOP (the episode is over), or
    /// `obs` has no options.
    #[track_caller]
    pub fn step<'t, T: Scalar>(&self, p: &[T], obs: &StepObs, tape: &'t mut Tape<T>) -> &'t [T] {
        let h = self.hidden();
        let s = &self.slots;
        let ci = self.cand_in();
        let (cf, oi) = (self.cand_fixed, self.obj_in);
        let k = obs.num_objects();
        let m = obs.num_options();
        let step = tape.steps.len();
        assert!(m > 0, "an observation has at least the STOP option");
        if let Some(prev) = tape.steps.last() {
            assert!(
                prev.action != usize::MAX && prev.action != prev.n_opt - 1,
                "step after {}: record a move with `act` first",
                if prev.action == usize::MAX {
                    "an unrecorded decision"
                } else {
                    "STOP"
                }
            );
        }
        let rec = StepRec {
            obj_off: tape.z.len() / h,
            n_obj: k,
            opt_off: tape.v.len() / h,
            n_opt: m,
            action: usize::MAX,
        };
        if tape.obs.len() <= step {
            tape.obs.push(StepObs::default());
        }
        tape.obs[step].clone_from(obs);
        // Object encodings.
        tape.obj_in
            .extend(obs.objects.iter().map(|&x| T::from_f64(x as f64)));
        tape.z.resize(tape.z.len() + k * h, T::default());
        for o in 0..k {
            let x = &tape.obj_in[(rec.obj_off + o) * oi..(rec.obj_off + o + 1) * oi];
            let z = &mut tape.z[(rec.obj_off + o) * h..(rec.obj_off + o + 1) * h];
            z.copy_from_slice(&p[s.obj_b.clone()]);
            matvec(z, &p[s.obj_w.clone()], x, true);
            for v in z.iter_mut() {
                *v = v.tanh();
            }
        }
        // Option encodings.
        tape.vin.resize(tape.vin.len() + m * ci, T::default());
        tape.v.resize(tape.v.len() + m * h, T::default());
        for j in 0..m {
            let row = rec.opt_off + j;
            let vin = &mut tape.vin[row * ci..(row + 1) * ci];
            for (d, &x) in vin[..cf]
                .iter_mut()
                .zip(&obs.cand_fixed[j * cf..(j + 1) * cf])
            {
                *d = T::from_f64(x as f64);
            }
            let (a, b) = obs.cand_ranges[j];
            let pooled = &mut vin[cf..];
            pooled.fill(T::default());
            if b > a {
                let inv = T::from_f64(1.0 / (b - a) as f64);
                for &o in &obs.cand_objects[a as usize..b as usize] {
                    let z =
                        &tape.z[(rec.obj_off + o as usize) * h..(rec.obj_off + o as usize + 1) * h];
                    for (d, &zz) in pooled.iter_mut().zip(z) {
                        *d += zz * inv;
                    }
                }
            }
            let v = &mut tape.v[row * h..(row + 1) * h];
            v.copy_from_slice(&p[s.vis_b.clone()]);
            matvec(
                v,
                &p[s.vis_w.clone()],
                &tape.vin[row * ci..(row + 1) * ci],
                true,
            );
            for x in v.iter_mut() {
                *x = x.tanh();
            }
        }
        // Attention over the instruction.
        let hin = step * h;
        let n_tok = tape.n_tok;
        let scale = T::from_f64(1.0 / (h as f64).sqrt());
        tape.q.resize(tape.q.len() + h, T::default());
        {
            let q = &mut tape.q[step * h..(step + 1) * h];
            q.copy_from_slice(&p[s.attn_b.clone()]);
            matvec(q, &p[s.attn_w.clone()], &tape.h_all[hin..hin + h], true);
        }
        tape.alpha.resize(tape.alpha.len() + n_tok, T::default());
        {
            let q = &tape.q[step * h..(step + 1) * h];
            let alpha = &mut tape.alpha[step * n_tok..(step + 1) * n_tok];
            for i in 0..n_tok {
                alpha[i] = dot(&tape.tokens[i * h..(i + 1) * h], q) * scale;
            }
            softmax_inplace(alpha);
        }
        tape.c.resize(tape.c.len() + h, T::default());
        for i in 0..n_tok {
            let a = tape.alpha[step * n_tok + i];
            for d in 0..h {
                tape.c[step * h + d] += a * tape.tokens[i * h + d];
            }
        }
        // Option scores.
        tape.u.resize(tape.u.len() + m * 3 * h, T::default());
        tape.a.resize(tape.a.len() + m * h, T::default());
        tape.probs.resize(tape.probs.len() + m, T::default());
        for j in 0..m {
            let row = rec.opt_off + j;
            {
                let u = &mut tape.u[row * 3 * h..(row + 1) * 3 * h];
                u[..h].copy_from_slice(&tape.v[row * h..(row + 1) * h]);
                u[h..2 * h].copy_from_slice(&tape.c[step * h..(step + 1) * h]);
                u[2 * h..].copy_from_slice(&tape.h_all[hin..hin + h]);
            }
            let a = &mut tape.a[row * h..(row + 1) * h];
            a.copy_from_slice(&p[s.act_b.clone()]);
            matvec(
                a,
                &p[s.act_w.clone()],
                &tape.u[row * 3 * h..(row + 1) * 3 * h],
                true,
            );
            for x in a.iter_mut() {
                *x = x.tanh();
            }
            tape.probs[row] = dot(&p[s.act_v.clone()], a);
            if let Some(&b) = obs.bias.get(j) {
                tape.probs[row] += T::from_f64(b as f64);
            }
            if let Some([go, look]) = self.place_slots(obs, j) {
                tape.probs[row] += T::from_f64(PLACE_SCALE as f64) * (p[go] + p[look]);
            }
        }
        tape.logits
            .extend_from_slice(&tape.probs[rec.opt_off..rec.opt_off + m]);
        softmax_inplace(&mut tape.probs[rec.opt_off..rec.opt_off + m]);
        tape.steps.push(rec);
        &tape.probs[rec.opt_off..rec.opt_off + m]
    }

    /// The parameters of option `j`'s place biases, for a model with place inputs and an
    /// observation that carries its places.
    fn place_slots(&self, obs: &StepObs, j: usize) -> Option<[usize; 2]> {
        let [go, stop, look_go, look_stop] = self.slots.places?;
        let &[at, look] = obs.place.get(j)?;
        let n = self.config.places;
        let is_stop = j + 1 == obs.num_options();
        let (a, b) = if is_stop {
            (stop, look_stop)
        } else {
            (go, look_go)
        };
        Some([a + at as usize % n, b + look as usize % n])
    }

    pub fn has_places(&self) -> bool {
        self.config.places > 0
    }

    /// Records the action taken at the last step; a move updates the history state.
    ///
    /// # Panics
    /// If no step is pending or `action` is out of range.
    #[track_caller]
    pub fn act<T: Scalar>(&self, p: &[T], action: usize, tape: &mut Tape<T>) {
        let h = self.hidden();
        let s = &self.slots;
        let step = tape.steps.len() - 1;
        let rec = tape.steps[step];
        assert!(action < rec.n_opt, "action {action} of {}", rec.n_opt);
        tape.steps[step].action = action;
        if action == rec.n_opt - 1 {
            return;
        }
        let row = rec.opt_off + action;
        let base = tape.hist_in.len();
        tape.hist_in
            .extend_from_slice(&tape.h_all[step * h..(step + 1) * h]);
        tape.hist_in
            .extend_from_slice(&tape.v[row * h..(row + 1) * h]);
        tape.hist_in
            .extend_from_slice(&tape.c[step * h..(step + 1) * h]);
        let start = tape.h_all.len();
        tape.h_all.extend_from_slice(&p[s.hist_b.clone()]);
        matvec(
            &mut tape.h_all[start..start + h],
            &p[s.hist_w.clone()],
            &tape.hist_in[base..base + 3 * h],
            true,
        );
        for x in &mut tape.h_all[start..] {
            *x = x.tanh();
        }
    }

    /// Grounding: probabilities over the objects of `obs` (the final viewpoint's), or `None`
    /// when nothing is seen there.
    pub fn ground<'t, T: Scalar>(
        &self,
        p: &[T],
        obs: &StepObs,
        tape: &'t mut Tape<T>,
    ) -> Option<&'t [T]> {
        let h = self.hidden();
        let s = &self.slots;
        let k = obs.num_objects();
        let n_tok = tape.n_tok;
        tape.g_obj_in.clear();
        tape.g_obj_in
            .extend(obs.objects.iter().map(|&x| T::from_f64(x as f64)));
        tape.g_z.clear();
        tape.g_z.resize(k * h, T::default());
        tape.grounded = k > 0;
        if k == 0 {
            return None;
        }
        for o in 0..k {
            let z = &mut tape.g_z[o * h..(o + 1) * h];
            z.copy_from_slice(&p[s.obj_b.clone()]);
            matvec(
                z,
                &p[s.obj_w.clone()],
                &tape.g_obj_in[o * self.obj_in..(o + 1) * self.obj_in],
                true,
            );
            for x in z.iter_mut() {
                *x = x.tanh();
            }
        }
        let scale = T::from_f64(1.0 / (h as f64).sqrt());
        tape.beta.clear();
        for i in 0..n_tok {
            tape.beta
                .push(dot(&tape.tokens[i * h..(i + 1) * h], &p[s.ground_q.clone()]) * scale);
        }
        softmax_inplace(&mut tape.beta);
        tape.cg.fill(T::default());
        for i in 0..n_tok {
            for d in 0..h {
                tape.cg[d] += tape.beta[i] * tape.tokens[i * h + d];
            }
        }
        tape.gw.copy_from_slice(&p[s.ground_b.clone()]);
        matvec(&mut tape.gw, &p[s.ground_w.clone()], &tape.cg, true);
        tape.g_probs.clear();
        for o in 0..k {
            tape.g_probs
                .push(dot(&tape.g_z[o * h..(o + 1) * h], &tape.gw));
        }
        softmax_inplace(&mut tape.g_probs);
        Some(&tape.g_probs)
    }

    /// Backpropagates the loss gradients set in `tape.dlogits` (one per option of every step,
    /// w.r.t. the scores `s`) and `tape.d_ground` (w.r.t. the grounding scores `r`) into
    /// `grads` (accumulated). With `encoders == false` the frozen encoders get no gradient and
    /// the work for them is skipped.
    pub fn backward<T: Scalar>(
        &self,
        p: &[T],
        tape: &mut Tape<T>,
        grads: &mut [T],
        encoders: bool,
    ) {
        let h = self.hidden();
        let s = &self.slots;
        let ci = self.cand_in();
        let (cf, oi) = (self.cand_fixed, self.obj_in);
        let n_tok = tape.n_tok;
        let zero = T::default();
        let one = T::from_f64(1.0);
        let scale = T::from_f64(1.0 / (h as f64).sqrt());
        let ws = &mut tape.work;
        ws.prepare(h, n_tok, tape.z.len() / h, tape.v.len() / h, ci);
        // Grounding first: it only touches tokens and its own object encodings.
        if tape.grounded && !tape.d_ground.is_empty() {
            let k = tape.g_z.len() / h;
            ws.dgw.fill(zero);
            ws.dgz.clear();
            ws.dgz.resize(k * h, zero);
            for o in 0..k {
                let dr = tape.d_ground[o];
                for d in 0..h {
                    ws.dgw[d] += dr * tape.g_z[o * h + d];
                    ws.dgz[o * h + d] = dr * tape.gw[d];
                }
            }
            add_assign(&mut grads[s.ground_b.clone()], &ws.dgw);
            outer_add(&mut grads[s.ground_w.clone()], &ws.dgw, &tape.cg);
            ws.dcg.fill(zero);
            matvec_t_add(&mut ws.dcg, &p[s.ground_w.clone()], &ws.dgw);
            attention_backward(
                &tape.tokens,
                &tape.beta,
                &ws.dcg,
                &p[s.ground_q.clone()],
                scale,
                h,
                &mut ws.dt,
                &mut grads[s.ground_q.clone()],
                &mut ws.datt,
            );
            if encoders {
                for o in 0..k {
                    tanh_layer_backward(
                        &mut ws.dpre,
                        &ws.dgz[o * h..(o + 1) * h],
                        &tape.g_z[o * h..(o + 1) * h],
                        &tape.g_obj_in[o * self.obj_in..(o + 1) * self.obj_in],
                        grads,
                        &s.obj_w,
                        &s.obj_b,
                    );
                }
            }
        }
        // Steps, last to first, carrying dL/dh backwards.
        ws.dh.fill(zero);
        let mut hist_row = tape
            .steps
            .iter()
            .filter(|r| r.action != usize::MAX && r.action != r.n_opt - 1)
            .count();
        for step in (0..tape.steps.len()).rev() {
            let rec = tape.steps[step];
            let hin = &tape.h_all[step * h..(step + 1) * h];
            ws.dc.fill(zero);
            ws.dhin.fill(zero);
            // History update out of this step.
            let moved = rec.action != usize::MAX && rec.action != rec.n_opt - 1;
            if moved {
                hist_row -= 1;
                tanh_layer_backward(
                    &mut ws.dpre,
                    &ws.dh,
                    &tape.h_all[(step + 1) * h..(step + 2) * h],
                    &tape.hist_in[hist_row * 3 * h..(hist_row + 1) * 3 * h],
                    grads,
                    &s.hist_w,
                    &s.hist_b,
                );
                ws.du.fill(zero);
                matvec_t_add(&mut ws.du, &p[s.hist_w.clone()], &ws.dpre);
                add_assign(&mut ws.dhin, &ws.du[..h]);
                let row = rec.opt_off + rec.action;
                add_assign(&mut ws.dv[row * h..(row + 1) * h], &ws.du[h..2 * h]);
                add_assign(&mut ws.dc, &ws.du[2 * h..]);
            }
            // Option scores.
            let dl = &tape.dlogits[rec.opt_off..rec.opt_off + rec.n_opt];
            for j in 0..rec.n_opt {
                let ds = dl[j];
                if ds == zero {
                    continue;
                }
                if let Some(slots) = self.place_slots(&tape.obs[step], j) {
                    for slot in slots {
                        grads[slot] += T::from_f64(PLACE_SCALE as f64) * ds;
                    }
                }
                let row = rec.opt_off + j;
                let a = &tape.a[row * h..(row + 1) * h];
                for d in 0..h {
                    grads[s.act_v.start + d] += ds * a[d];
                    ws.dpre[d] = ds * p[s.act_v.start + d] * (one - a[d] * a[d]);
                }
                add_assign(&mut grads[s.act_b.clone()], &ws.dpre);
                outer_add(
                    &mut grads[s.act_w.clone()],
                    &ws.dpre,
                    &tape.u[row * 3 * h..(row + 1) * 3 * h],
                );
                ws.du.fill(zero);
                matvec_t_add(&mut ws.du, &p[s.act_w.clone()], &ws.dpre);
                add_assign(&mut ws.dv[row * h..(row + 1) * h], &ws.du[..h]);
                add_assign(&mut ws.dc, &ws.du[h..2 * h]);
                add_assign(&mut ws.dhin, &ws.du[2 * h..]);
            }
            // Attention: dc → dq → dh, and into the tokens.
            let alpha = &tape.alpha[step * n_tok..(step + 1) * n_tok];
            let q = &tape.q[step * h..(step + 1) * h];
            ws.dq.fill(zero);
            attention_backward(
                &tape.tokens,
                alpha,
                &ws.dc,
                q,
                scale,
                h,
                &mut ws.dt,
                &mut ws.dq,
                &mut ws.datt,
            );
            add_assign(&mut grads[s.attn_b.clone()], &ws.dq);
            outer_add(&mut grads[s.attn_w.clone()], &ws.dq, hin);
            matvec_t_add(&mut ws.dhin, &p[s.attn_w.clone()], &ws.dq);
            // Visual encoders of this step's options and objects.
            if encoders {
                let obs = &tape.obs[step];
                for j in 0..rec.n_opt {
                    let row = rec.opt_off + j;
                    tanh_layer_backward(
                        &mut ws.dpre,
                        &ws.dv[row * h..(row + 1) * h],
                        &tape.v[row * h..(row + 1) * h],
                        &tape.vin[row * ci..(row + 1) * ci],
                        grads,
                        &s.vis_w,
                        &s.vis_b,
                    );
                    ws.dvin.fill(zero);
                    matvec_t_add(&mut ws.dvin, &p[s.vis_w.clone()], &ws.dpre);
                    let (a, b) = obs.cand_ranges[j];
                    if b > a {
                        let inv = T::from_f64(1.0 / (b - a) as f64);
                        for &o in &obs.cand_objects[a as usize..b as usize] {
                            let zrow = rec.obj_off + o as usize;
                            for d in 0..h {
                                ws.dz[zrow * h + d] += ws.dvin[cf + d] * inv;
                            }
                        }
                    }
                }
                for o in 0..rec.n_obj {
                    let zrow = rec.obj_off + o;
                    tanh_layer_backward(
                        &mut ws.dpre,
                        &ws.dz[zrow * h..(zrow + 1) * h],
                        &tape.z[zrow * h..(zrow + 1) * h],
                        &tape.obj_in[zrow * oi..(zrow + 1) * oi],
                        grads,
                        &s.obj_w,
                        &s.obj_b,
                    );
                }
            }
            ws.dh.copy_from_slice(&ws.dhin);
        }
        // h0 = tanh(W_init tbar + b).
        tanh_layer_backward(
            &mut ws.dpre,
            &ws.dh,
            &tape.h_all[..h],
            &tape.tbar,
            grads,
            &s.init_w,
            &s.init_b,
        );
        if encoders {
            ws.du.fill(zero);
            matvec_t_add(&mut ws.du[..h], &p[s.init_w.clone()], &ws.dpre);
            let inv = T::from_f64(1.0 / n_tok as f64);
            for i in 0..n_tok {
                for d in 0..h {
                    ws.dt[i * h + d] += ws.du[d] * inv;
                }
            }
            for i in 0..n_tok {
                tanh_layer_backward(
                    &mut ws.dpre,
                    &ws.dt[i * h..(i + 1) * h],
                    &tape.tokens[i * h..(i + 1) * h],
                    &tape.tok_in[i * LANG_IN..(i + 1) * LANG_IN],
                    grads,
                    &s.lang_w,
                    &s.lang_b,
                );
            }
        }
    }
}

/// Backward of `y = tanh(W x + b)` given `dy`: sets `dpre = dy ⊙ (1 − y²)` and adds
/// `dpre` to the bias gradient and `dpre xᵀ` to the weight gradient; the caller takes
/// `dx = Wᵀ dpre` from `dpre` when it needs it.
fn tanh_layer_backward<T: Scalar>(
    dpre: &mut [T],
    dy: &[T],
    y: &[T],
    x: &[T],
    grads: &mut [T],
    w: &Range<usize>,
    b: &Range<usize>,
) {
    let one = T::from_f64(1.0);
    for ((p, &g), &v) in dpre.iter_mut().zip(dy).zip(y) {
        *p = g * (one - v * v);
    }
    add_assign(&mut grads[b.clone()], dpre);
    outer_add(&mut grads[w.clone()], dpre, x);
}

/// Backward of `c = Σ α_i t_i`, `α = softmax(t · q · scale)`: adds into `dt` and `dq`.
#[allow(clippy::too_many_arguments)]
fn attention_backward<T: Scalar>(
    tokens: &[T],
    alpha: &[T],
    dc: &[T],
    q: &[T],
    scale: T,
    h: usize,
    dt: &mut [T],
    dq: &mut [T],
    datt: &mut Vec<T>,
) {
    let n = alpha.len();
    datt.clear();
    let mut mean = T::default();
    for i in 0..n {
        let da = dot(&tokens[i * h..(i + 1) * h], dc);
        datt.push(da);
        mean += alpha[i] * da;
    }
    for i in 0..n {
        let de = alpha[i] * (datt[i] - mean) * scale;
        for d in 0..h {
            dt[i * h + d] += alpha[i] * dc[d] + de * q[d];
            dq[d] += de * tokens[i * h + d];
        }
    }
}

#[derive(Debug, Clone, Copy, Default)]
pub struct StepRec {
    obj_off: usize,
    n_obj: usize,
    opt_off: usize,
    pub n_opt: usize,
    /// `usize::MAX` until [`Model::act`]; `n_opt - 1` is STOP.
    pub action: usize,
}

/// Everything one episode's forward pass recorded, for the backward pass. Buffers keep their
/// capacity across episodes, so a warmed-up tape allocates nothing.
#[derive(Debug, Clone, Default)]
pub struct Tape<T> {
    n_tok: usize,
    tok_in: Vec<T>,
    tokens: Vec<T>,
    tbar: Vec<T>,
    /// States: `h_all[0..H]` is h0, then one more per move.
    h_all: Vec<T>,
    hist_in: Vec<T>,
    pub steps: Vec<StepRec>,
    obs: Vec<StepObs>,
    obj_in: Vec<T>,
    z: Vec<T>,
    vin: Vec<T>,
    v: Vec<T>,
    q: Vec<T>,
    alpha: Vec<T>,
    c: Vec<T>,
    u: Vec<T>,
    a: Vec<T>,
    /// Softmax of each step's scores, flattened over steps.
    pub probs: Vec<T>,
    /// The raw scores, flattened like `probs`.
    pub logits: Vec<T>,
    /// Loss gradient w.r.t. `logits`, set by the learner before [`Model::backward`].
    pub dlogits: Vec<T>,
    grounded: bool,
    g_obj_in: Vec<T>,
    g_z: Vec<T>,
    beta: Vec<T>,
    cg: Vec<T>,
    gw: Vec<T>,
    pub g_probs: Vec<T>,
    /// Loss gradient w.r.t. the grounding scores (empty: no grounding loss).
    pub d_ground: Vec<T>,
    work: Work<T>,
}

impl<T: Scalar> Tape<T> {
    fn reset(&mut self, h: usize, n_tok: usize) {
        self.n_tok = n_tok;
        self.tok_in.clear();
        self.tokens.clear();
        self.tbar.clear();
        self.tbar.resize(h, T::default());
        self.h_all.clear();
        self.hist_in.clear();
        self.steps.clear();
        self.obj_in.clear();
        self.z.clear();
        self.vin.clear();
        self.v.clear();
        self.q.clear();
        self.alpha.clear();
        self.c.clear();
        self.u.clear();
        self.a.clear();
        self.probs.clear();
        self.logits.clear();
        self.dlogits.clear();
        self.grounded = false;
        self.g_z.clear();
        self.g_probs.clear();
        self.d_ground.clear();
        self.cg.clear();
        self.cg.resize(h, T::default());
        self.gw.clear();
        self.gw.resize(h, T::default());
    }

    /// Offset of step `step`'s options in `probs`/`logits`/`dlogits`.
    pub fn logit_offset(&self, step: usize) -> usize {
        self.steps[step].opt_off
    }

    /// Action probabilities of step `step`.
    pub fn step_probs(&self, step: usize) -> &[T] {
        let r = self.steps[step];
        &self.probs[r.opt_off..r.opt_off + r.n_opt]
    }

    /// Sizes `dlogits` to match `probs`, zeroed, and `d_ground` to the grounding options.
    pub fn zero_loss_grads(&mut self) {
        self.dlogits.clear();
        self.dlogits.resize(self.probs.len(), T::default());
        self.d_ground.clear();
    }

    pub fn grounded(&self) -> bool {
        self.grounded
    }
}

#[derive(Debug, Clone, Default)]
struct Work<T> {
    dt: Vec<T>,
    dh: Vec<T>,
    dhin: Vec<T>,
    dc: Vec<T>,
    dq: Vec<T>,
    du: Vec<T>,
    dpre: Vec<T>,
    dv: Vec<T>,
    dz: Vec<T>,
    dvin: Vec<T>,
    datt: Vec<T>,
    dgw: Vec<T>,
    dgz: Vec<T>,
    dcg: Vec<T>,
}

impl<T: Scalar> Work<T> {
    fn prepare(&mut self, h: usize, n_tok: usize, n_z: usize, n_v: usize, ci: usize) {
        let z = T::default();
        for (buf, len) in [
            (&mut self.dt, n_tok * h),
            (&mut self.dh, h),
            (&mut self.dhin, h),
            (&mut self.dc, h),
            (&mut self.dq, h),
            (&mut self.du, 3 * h),
            (&mut self.dpre, h),
            (&mut self.dv, n_v * h),
            (&mut self.dz, n_z * h),
            (&mut self.dvin, ci),
            (&mut self.dgw, h),
            (&mut self.dcg, h),
        ] {
            buf.clear();
            buf.resize(len, z);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn random_obs(rng: &mut ChaCha8Rng, n_obj: usize, n_cand: usize) -> StepObs {
        random_obs_of(PolicyKind::Local, rng, n_obj, n_cand)
    }

    fn random_obs_of(
        kind: PolicyKind,
        rng: &mut ChaCha8Rng,
        n_obj: usize,
        n_cand: usize,
    ) -> StepObs {
        let mut o = StepObs::default();
        for i in 0..n_obj {
            o.objects
                .extend((0..kind.obj_in()).map(|_| rng.random::<f32>() - 0.5));
            o.object_ids.push(i);
        }
        for j in 0..=n_cand {
            o.cand_fixed
                .extend((0..kind.cand_fixed()).map(|_| rng.random::<f32>() - 0.5));
            let start = o.cand_objects.len() as u32;
            for k in 0..n_obj {
                if (j + k) % 2 == 0 {
                    o.cand_objects.push(k as u16);
                }
            }
            o.cand_ranges.push((start, o.cand_objects.len() as u32));
        }
        o
    }

    struct Episode {
        tokens: Vec<f32>,
        steps: Vec<(StepObs, usize)>,
        ground: StepObs,
        /// Loss weights on each step's log-probabilities and the grounding log-probabilities.
        weights: Vec<Vec<f64>>,
        gweights: Vec<f64>,
    }

    fn episode(rng: &mut ChaCha8Rng) -> Episode {
        episode_of(PolicyKind::Local, rng)
    }

    fn episode_of(kind: PolicyKind, rng: &mut ChaCha8Rng) -> Episode {
        let tokens: Vec<f32> = (0..5 * LANG_IN)
            .map(|_| rng.random::<f32>() - 0.5)
            .collect();
        let steps = vec![
            (random_obs_of(kind, rng, 3, 2), 0),
            (random_obs_of(kind, rng, 0, 3), 2),
            (random_obs_of(kind, rng, 2, 1), 1),
        ];
        let ground = random_obs_of(kind, rng, 4, 0);
        let weights = steps
            .iter()
            .map(|(o, _)| {
                (0..o.num_options())
                    .map(|_| rng.random::<f64>() - 0.5)
                    .collect()
            })
            .collect();
        let gweights = (0..4).map(|_| rng.random::<f64>() - 0.5).collect();
        Episode {
            tokens,
            steps,
            ground,
            weights,
            gweights,
        }
    }

    /// L = Σ w · log p over every step and the grounding; returns L and fills the tape.
    fn loss(m: &Model, p: &[f64], ep: &Episode, tape: &mut Tape<f64>) -> f64 {
        m.begin(p, &ep.tokens, tape);
        let mut l = 0.0;
        for (i, (obs, action)) in ep.steps.iter().enumerate() {
            let probs = m.step(p, obs, tape);
            l += probs
                .iter()
                .zip(&ep.weights[i])
                .map(|(q, w)| w * q.ln())
                .sum::<f64>();
            m.act(p, *action, tape);
        }
        let g = m.ground(p, &ep.ground, tape).unwrap();
        l + g
            .iter()
            .zip(&ep.gweights)
            .map(|(q, w)| w * q.ln())
            .sum::<f64>()
    }

    /// d(Σ_j w_j log p_j)/ds_k = w_k − p_k Σ_j w_j.
    fn log_softmax_grad(w: &[f64], probs: &[f64], out: &mut [f64]) {
        let total: f64 = w.iter().sum();
        for k in 0..w.len() {
            out[k] = w[k] - probs[k] * total;
        }
    }

    #[test]
    fn backward_matches_finite_differences_in_f64() {
        gradient_check(PolicyKind::Local);
    }

    /// The graph policy's inputs are wider (word matches, hops) and its options are the
    /// map's frontier; the network and its backward pass are the same code.
    #[test]
    fn graph_policy_backward_matches_finite_differences_in_f64() {
        gradient_check(PolicyKind::Graph);
    }

    /// Place inputs and memory's offsets: the place tables get their gradient, and a fixed
    /// offset changes the softmax the other parameters' gradients go through.
    #[test]
    fn place_inputs_and_memory_offsets_backward_match_finite_differences() {
        gradient_check_with(PolicyKind::Graph, true);
        gradient_check_with(PolicyKind::Local, true);
    }

    fn gradient_check(kind: PolicyKind) {
        gradient_check_with(kind, false);
    }

    fn gradient_check_with(kind: PolicyKind, places: bool) {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let mut config = ModelConfig {
            hidden: 6,
            kind,
            ..ModelConfig::default()
        };
        if places {
            config = config.with_places();
            config.places = 5;
        }
        let model = Model::new(config).unwrap();
        let p: Vec<f64> = model
            .init_params(&mut rng)
            .iter()
            .map(|&x| x as f64 + 0.05 * (rng.random::<f64>() - 0.5))
            .collect();
        let mut ep = episode_of(kind, &mut rng);
        if places {
            for (obs, _) in &mut ep.steps {
                let n = obs.num_options();
                obs.place = (0..n)
                    .map(|_| [rng.random_range(0..50), rng.random_range(0..50)])
                    .collect();
                obs.bias = (0..n).map(|_| rng.random::<f32>() * 2.0 - 1.0).collect();
            }
        }
        let mut tape = Tape::default();
        loss(&model, &p, &ep, &mut tape);
        tape.zero_loss_grads();
        for i in 0..ep.steps.len() {
            let off = tape.logit_offset(i);
            let n = tape.steps[i].n_opt;
            let probs = tape.step_probs(i).to_vec();
            log_softmax_grad(&ep.weights[i], &probs, &mut tape.dlogits[off..off + n]);
        }
        let gp = tape.g_probs.clone();
        tape.d_ground.resize(gp.len(), 0.0);
        log_softmax_grad(&ep.gweights, &gp, &mut tape.d_ground);
        let mut grads = vec![0.0; p.len()];
        model.backward(&p, &mut tape, &mut grads, true);
        let eps = 1e-6;
        let mut worst: f64 = 0.0;
        for i in 0..p.len() {
            let mut plus = p.clone();
            plus[i] += eps;
            let mut minus = p.clone();
            minus[i] -= eps;
            let num = (loss(&model, &plus, &ep, &mut Tape::default())
                - loss(&model, &minus, &ep, &mut Tape::default()))
                / (2.0 * eps);
            let err = (num - grads[i]).abs() / (1e-6 + num.abs().max(grads[i].abs()));
            let abs = (num - grads[i]).abs();
            assert!(
                err < 1e-4 || abs < 1e-8,
                "param {i} ({}): numeric {num} vs analytic {}",
                model
                    .layout
                    .entries
                    .iter()
                    .find(|e| e.range().contains(&i))
                    .unwrap()
                    .name,
                grads[i]
            );
            worst = worst.max(abs);
        }
        assert!(
            grads.iter().any(|g| g.abs() > 1e-3),
            "gradient is not trivially zero"
        );
    }

    /// Property: every decision and grounding is a probability distribution, whatever the
    /// number of options and objects (including none seen).
    #[test]
    fn policies_are_distributions_for_any_option_count() {
        let mut rng = ChaCha8Rng::seed_from_u64(12);
        let model = Model::new(ModelConfig::default()).unwrap();
        let p = model.init_params(&mut rng);
        let mut tape = Tape::default();
        for trial in 0..50 {
            let tokens: Vec<f32> = (0..(1 + trial % 9) * LANG_IN)
                .map(|_| rng.random::<f32>() - 0.5)
                .collect();
            model.begin(&p, &tokens, &mut tape);
            for step in 0..4 {
                let obs = random_obs(&mut rng, (trial + step) % 5, (trial * 7 + step) % 9);
                let probs = model.step(&p, &obs, &mut tape).to_vec();
                assert_eq!(probs.len(), obs.num_options());
                assert!(probs.iter().all(|&q| (0.0..=1.0).contains(&q)));
                assert!((probs.iter().sum::<f32>() - 1.0).abs() < 1e-5);
                // Move while there is somewhere to go; STOP ends the episode.
                let stop = probs.len() - 1;
                let action = if stop == 0 || step == 3 {
                    stop
                } else {
                    trial % stop
                };
                model.act(&p, action, &mut tape);
                if action == stop {
                    break;
                }
            }
            let seen = random_obs(&mut rng, trial % 4, 0);
            match model.ground(&p, &seen, &mut tape) {
                Some(g) => assert!((g.iter().sum::<f32>() - 1.0).abs() < 1e-5),
                None => assert_eq!(seen.num_objects(), 0),
            }
        }
    }

    #[test]
    #[should_panic(expected = "step after STOP")]
    fn a_step_after_stop_is_refused() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let model = Model::new(ModelConfig {
            hidden: 6,
            ..ModelConfig::default()
        })
        .unwrap();
        let p = model.init_params(&mut rng);
        let mut tape = Tape::default();
        model.begin(&p, &[0.1; LANG_IN], &mut tape);
        let obs = random_obs(&mut rng, 1, 2);
        model.step(&p, &obs, &mut tape);
        model.act(&p, 2, &mut tape);
        model.step(&p, &obs, &mut tape);
    }

    #[test]
    fn frozen_encoders_get_no_gradient_when_skipped() {
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let model = Model::new(ModelConfig {
            hidden: 6,
            ..ModelConfig::default()
        })
        .unwrap();
        let p: Vec<f64> = model
            .init_params(&mut rng)
            .iter()
            .map(|&x| x as f64)
            .collect();
        let ep = episode(&mut rng);
        let mut tape = Tape::default();
        loss(&model, &p, &ep, &mut tape);
        tape.zero_loss_grads();
        for x in tape.dlogits.iter_mut() {
            *x = 0.3;
        }
        let mut grads = vec![0.0; p.len()];
        model.backward(&p, &mut tape, &mut grads, false);
        for (g, &adapt) in grads.iter().zip(model.adaptable_mask()) {
            if !adapt {
                assert_eq!(*g, 0.0);
            }
        }
        assert!(model.num_adaptable() < model.num_params());
    }

    #[test]
    fn unknown_adaptable_names_are_rejected() {
        let bad = ModelConfig {
            hidden: 8,
            adaptable: vec!["act.w".into(), "nope".into()],
            ..ModelConfig::default()
        };
        assert!(matches!(Model::new(bad), Err(ModelError::UnknownTensor(n)) if n == "nope"));
    }
}
