//! What one episode's forward pass records for the backward pass, and the backward pass's
//! scratch buffers: both keep their capacity across episodes.

use super::super::features::StepObs;
use super::super::ops::Scalar;

#[derive(Debug, Clone, Copy, Default)]
pub struct StepRec {
    pub(super) obj_off: usize,
    pub(super) n_obj: usize,
    pub(super) opt_off: usize,
    pub n_opt: usize,
    /// `usize::MAX` until [`super::Model::act`]; `n_opt - 1` is STOP.
    pub action: usize,
}

/// Everything one episode's forward pass recorded, for the backward pass. Buffers keep their
/// capacity across episodes, so a warmed-up tape allocates nothing.
#[derive(Debug, Clone, Default)]
pub struct Tape<T> {
    pub(super) n_tok: usize,
    pub(super) tok_in: Vec<T>,
    pub(super) tokens: Vec<T>,
    pub(super) tbar: Vec<T>,
    /// States: `h_all[0..H]` is h0, then one more per move.
    pub(super) h_all: Vec<T>,
    pub(super) hist_in: Vec<T>,
    pub steps: Vec<StepRec>,
    pub(super) obs: Vec<StepObs>,
    pub(super) obj_in: Vec<T>,
    pub(super) z: Vec<T>,
    pub(super) vin: Vec<T>,
    pub(super) v: Vec<T>,
    pub(super) q: Vec<T>,
    pub(super) alpha: Vec<T>,
    pub(super) c: Vec<T>,
    pub(super) u: Vec<T>,
    pub(super) a: Vec<T>,
    /// Softmax of each step's scores, flattened over steps.
    pub probs: Vec<T>,
    /// The raw scores, flattened like `probs`.
    pub logits: Vec<T>,
    /// Loss gradient w.r.t. `logits`, set by the learner before [`super::Model::backward`].
    pub dlogits: Vec<T>,
    pub(super) grounded: bool,
    pub(super) g_obj_in: Vec<T>,
    pub(super) g_z: Vec<T>,
    pub(super) beta: Vec<T>,
    pub(super) cg: Vec<T>,
    pub(super) gw: Vec<T>,
    pub g_probs: Vec<T>,
    /// Loss gradient w.r.t. the grounding scores (empty: no grounding loss).
    pub d_ground: Vec<T>,
    pub(super) work: Work<T>,
}

impl<T: Scalar> Tape<T> {
    pub(super) fn reset(&mut self, h: usize, n_tok: usize) {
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
pub(super) struct Work<T> {
    pub(super) dt: Vec<T>,
    pub(super) dh: Vec<T>,
    pub(super) dhin: Vec<T>,
    pub(super) dc: Vec<T>,
    pub(super) dq: Vec<T>,
    pub(super) du: Vec<T>,
    pub(super) dpre: Vec<T>,
    pub(super) dv: Vec<T>,
    pub(super) dz: Vec<T>,
    pub(super) dvin: Vec<T>,
    pub(super) datt: Vec<T>,
    pub(super) dgw: Vec<T>,
    pub(super) dgz: Vec<T>,
    pub(super) dcg: Vec<T>,
}

impl<T: Scalar> Work<T> {
    pub(super) fn prepare(&mut self, h: usize, n_tok: usize, n_z: usize, n_v: usize, ci: usize) {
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
