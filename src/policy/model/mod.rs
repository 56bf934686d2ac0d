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

mod backward;
mod layout;
mod tape;
#[cfg(test)]
mod tests;

use layout::Slots;
pub use layout::{
    DEFAULT_ADAPTABLE, ModelConfig, PLACE_BUCKETS, PLACE_SCALE, PLACE_TABLES, ParamEntry,
    ParamLayout,
};
pub use tape::{StepRec, Tape};

use super::features::{LANG_IN, StepObs};
pub use super::kind::PolicyKind;
use super::ops::{Scalar, add_assign, dot, matvec, softmax_inplace};

#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    #[error("unknown parameter tensor `{0}` in the adaptable list")]
    UnknownTensor(String),
    #[error("hidden size must be between 4 and 256, not {0}")]
    BadHidden(usize),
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
}
