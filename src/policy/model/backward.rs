//! The backward pass: the gradients of the loss set on the tape, through the cross-modal
//! part and (unless frozen) the encoders, in reverse order of [`Model::step`].

use std::ops::Range;

use super::super::features::LANG_IN;
use super::super::ops::{Scalar, add_assign, dot, matvec_t_add, outer_add};
use super::{Model, PLACE_SCALE, Tape};

impl Model {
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
