//! The two navigators ([`PolicyKind`]) and the input widths that tell them apart: what the
//! features build and the model reads, so neither has to ask the other.

use serde::{Deserialize, Serialize};

use crate::world::lexicon::EMBED_DIM;

/// Object input: visual embedding, recorded colour, box area fraction, view row.
pub const OBJ_IN: usize = EMBED_DIM + 3 + 2;
/// Candidate input before the pooled object encodings: place appearance, wall colour,
/// sin/cos relative heading, sin elevation, distance / 3 m, is-stop flag, objects-seen count,
/// whether the direction opens into another region (a doorway is visible), and whether the
/// agent has already been there this episode (its own memory, not a map).
pub const CAND_FIXED: usize = EMBED_DIM + 3 + 4 + 4;
/// What the graph policy adds to an option's fixed input: the best word match between the
/// instruction and an object in that direction's view, how many objects there match (/ 2),
/// the best match to the instruction's last third (where the goal is usually named), and
/// how far the option is in hops along the known map (/ 4; 0 for a neighbour).
pub const GRAPH_CAND_EXTRA: usize = 4;
/// What the graph policy adds to an object's input: its word match with the instruction,
/// and with the instruction's last third.
pub const GRAPH_OBJ_EXTRA: usize = 2;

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

/// A policy kind that is neither `local` nor `graph`.
#[derive(Debug, thiserror::Error)]
#[error("unknown policy kind `{0}` (expected local or graph)")]
pub struct UnknownKind(pub String);

impl std::str::FromStr for PolicyKind {
    type Err = UnknownKind;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "local" => Ok(PolicyKind::Local),
            "graph" => Ok(PolicyKind::Graph),
            _ => Err(UnknownKind(s.to_string())),
        }
    }
}
