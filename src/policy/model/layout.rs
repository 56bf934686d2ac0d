//! The model's configuration and where each tensor lives in the flat parameter buffer.

use std::ops::Range;

use serde::{Deserialize, Serialize};

use crate::policy::kind::PolicyKind;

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
pub(super) struct Slots {
    pub(super) lang_w: Range<usize>,
    pub(super) lang_b: Range<usize>,
    pub(super) obj_w: Range<usize>,
    pub(super) obj_b: Range<usize>,
    pub(super) vis_w: Range<usize>,
    pub(super) vis_b: Range<usize>,
    pub(super) init_w: Range<usize>,
    pub(super) init_b: Range<usize>,
    pub(super) attn_w: Range<usize>,
    pub(super) attn_b: Range<usize>,
    pub(super) act_w: Range<usize>,
    pub(super) act_b: Range<usize>,
    pub(super) act_v: Range<usize>,
    pub(super) hist_w: Range<usize>,
    pub(super) hist_b: Range<usize>,
    pub(super) ground_q: Range<usize>,
    pub(super) ground_w: Range<usize>,
    pub(super) ground_b: Range<usize>,
    /// Where [`PLACE_TABLES`] start, in order (`None` without place inputs).
    pub(super) places: Option<[usize; 4]>,
}
