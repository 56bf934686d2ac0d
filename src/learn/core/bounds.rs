//! Where a setting's value must lie, for the checks and for the words that say so.

/// The largest learning rate accepted. The paper's are 1e-5 to 1e-4 (Adam) and this
/// project's default 0.003 (plain ascent); a rate of 1 already moves a clipped update by up
/// to its whole clip norm, and larger ones only make the parameters overflow.
pub const MAX_LR: f32 = 1.0;

/// The largest gradient clip norm accepted (the paper's targets clip at 40).
pub const MAX_CLIP: f32 = 1e4;

/// The largest |alpha| accepted: the paper's SGR values lie in [-0.5, -0.1], GS's above 0.
pub const MAX_ABS_ALPHA: f32 = 10.0;

/// The memory's weight when `--memory on` gives none (logits per unit of relevance).
pub const DEFAULT_MEMORY_WEIGHT: f32 = 3.0;

/// The largest memory weight accepted.
pub const MAX_MEMORY_WEIGHT: f32 = 20.0;
