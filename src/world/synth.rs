//! Synthetic houses, deterministic by seed, with a named and adjustable domain shift between
//! the training houses and the val-unseen ones.
//!
//! A house has 1–3 floors joined by stairs. Each floor is a hallway running along x with rooms
//! on both sides, each room joined to the hallway by a door and sometimes to its neighbour.
//! Viewpoints sit on a jittered grid about 2 m apart (1.5–3 m), at camera height 1.5 m above
//! the floor. Rooms have one of ten types and hold objects typical of the type, each with a
//! colour, sometimes a size and a shape.
//!
//! # The domain shift (see [`DomainShift`])
//! val-unseen differs from train the way a new building differs in deployment, and every
//! difference keeps the same words and things, only seen differently, so feedback can teach
//! the policy to bridge it:
//! - **appearance**: a dimmer, warmer light ([`AppearanceShift::lighting`]), wider object
//!   colour variation and off-catalogue colours ([`AppearanceShift::palette`]), and other
//!   object mixes per room type ([`AppearanceShift::object_mix`]): a kitchen's rarer
//!   appliances become its common ones, but it holds only kitchen things;
//! - **language**: synonyms and paraphrases that never occur in training instructions
//!   ([`LanguageShift`]); the [`Lexicon`] places each synonym at an adjustable distance from
//!   the word it replaces;
//! - **layout**: larger houses (more rooms, more floors) and longer paths ([`Layout`]).
//!
//! The default strengths were calibrated once: with 10–20 rooms and 5–12-move paths in the
//! new houses, the layout shift alone cost the base policy 21 SR points and all shifts
//! together left it at 29 % on val-unseen, too few successes for a single bit to teach much;
//! at 8–16 rooms and 4–10 moves the base policy scores about 37 % there (65.6 % on val-seen).

use std::collections::HashSet;

use rand::seq::{IndexedRandom, SliceRandom};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::graph::euclidean;
use super::{
    Episode, Goal, InstructionStyle, Lexicon, Lighting, NUM_VIEWS, NavGraph, ObjectAttributes,
    Region, Scene, SceneObject, Sighting, Split, VIEW_HEIGHT, VIEW_VFOV_DEG, VIEW_WIDTH, ViewBox,
    Viewpoint, Vp, World, WorldError, heading_between,
};

/// The seed `--world synth` uses.
pub const DEFAULT_SEED: u64 = 0;
/// Objects farther than this from a viewpoint are not listed as seen from it (REVERIE lists
/// objects within 3 m of each viewpoint); walls hide objects in other regions.
pub const VISIBILITY_RANGE_M: f64 = 3.0;
const FLOOR_HEIGHT_M: f64 = 3.0;
const CAMERA_HEIGHT_M: f64 = 1.5;
const MAX_EDGE_M: f64 = 3.0;

/// House size and path length ranges (inclusive).
#[derive(Debug, Clone, PartialEq)]
pub struct Layout {
    pub rooms: (usize, usize),
    pub floors: (usize, usize),
    /// Expert path length in moves.
    pub path_hops: (usize, usize),
}

/// Appearance shift of val-unseen houses; 0 means none.
#[derive(Debug, Clone, PartialEq)]
pub struct AppearanceShift {
    /// Strength of the dimmer, warmer light: at 1.0 brightness drops by 30 %, red gains 15 %
    /// and blue loses 20 % relative to the training light.
    pub lighting: f32,
    /// Strength of the colour shift: per-object colour jitter grows by 40 levels and a
    /// fraction `0.3 · palette` of objects take a colour their category never has in training.
    pub palette: f32,
    /// Blend `m` between each room type's training object mix and its reversed mix.
    pub object_mix: f32,
}

/// Language shift of val-unseen instructions.
#[derive(Debug, Clone, PartialEq)]
pub struct LanguageShift {
    /// Probability that a word with a shift synonym is replaced by it.
    pub synonym_rate: f64,
    /// Probability that an instruction uses a paraphrase template unseen in training.
    pub paraphrase_rate: f64,
    /// Distance of each synonym from its canonical word in the [`Lexicon`].
    pub synonym_distance: f32,
}

/// Everything that makes val-unseen a new building.
#[derive(Debug, Clone, PartialEq)]
pub struct DomainShift {
    pub appearance: AppearanceShift,
    pub language: LanguageShift,
    /// Layout of the val-unseen houses (train and val-seen use [`SynthConfig::train_layout`]).
    pub unseen_layout: Layout,
}

/// Sizes of the synthetic world and its shift.
#[derive(Debug, Clone, PartialEq)]
pub struct SynthConfig {
    pub train_houses: usize,
    pub unseen_houses: usize,
    pub train_paths_per_house: usize,
    pub val_seen_paths_per_house: usize,
    pub unseen_paths_per_house: usize,
    pub instructions_per_path: usize,
    /// Fraction of paths with an object goal (REVERIE-like); the rest are step-by-step.
    pub object_goal_fraction: f64,
    pub train_layout: Layout,
    pub shift: DomainShift,
}

impl Default for SynthConfig {
    fn default() -> Self {
        SynthConfig {
            train_houses: 48,
            unseen_houses: 16,
            train_paths_per_house: 50,
            val_seen_paths_per_house: 6,
            unseen_paths_per_house: 50,
            instructions_per_path: 3,
            object_goal_fraction: 0.5,
            train_layout: Layout {
                rooms: (4, 12),
                floors: (1, 2),
                path_hops: (3, 8),
            },
            shift: DomainShift {
                appearance: AppearanceShift {
                    lighting: 1.0,
                    palette: 1.0,
                    object_mix: 0.6,
                },
                language: LanguageShift {
                    synonym_rate: 0.5,
                    paraphrase_rate: 0.5,
                    synonym_distance: 0.5,
                },
                unseen_layout: Layout {
                    rooms: (8, 16),
                    floors: (2, 3),
                    path_hops: (4, 10),
                },
            },
        }
    }
}

impl SynthConfig {
    /// The same generator with a few houses and paths, for tests that must run in seconds in
    /// a debug build.
    pub fn compact() -> Self {
        SynthConfig {
            train_houses: 6,
            unseen_houses: 3,
            train_paths_per_house: 12,
            val_seen_paths_per_house: 3,
            unseen_paths_per_house: 12,
            ..SynthConfig::default()
        }
    }

    /// Keeps only the named shifts (`all`, `none`, or a `+`-joined subset of `appearance`,
    /// `language`, `layout`); `None` for an unknown name.
    pub fn with_shifts(mut self, list: &str) -> Option<Self> {
        let (mut appearance, mut language, mut layout) = (false, false, false);
        match list {
            "all" => return Some(self),
            "none" => {}
            _ => {
                for name in list.split('+') {
                    match name {
                        "appearance" => appearance = true,
                        "language" => language = true,
                        "layout" => layout = true,
                        _ => return None,
                    }
                }
            }
        }
        if !appearance {
            self.shift.appearance = AppearanceShift {
                lighting: 0.0,
                palette: 0.0,
                object_mix: 0.0,
            };
        }
        if !language {
            self.shift.language.synonym_rate = 0.0;
            self.shift.language.paraphrase_rate = 0.0;
        }
        if !layout {
            self.shift.unseen_layout = self.train_layout.clone();
        }
        Some(self)
    }

    /// Rejects configurations that cannot produce a valid world.
    pub fn check(&self) -> Result<(), WorldError> {
        let bad = |m: &str| Err(WorldError::InvalidConfig(m.to_string()));
        for (name, l) in [
            ("train_layout", &self.train_layout),
            ("unseen_layout", &self.shift.unseen_layout),
        ] {
            if l.rooms.0 < 4 || l.rooms.1 > 20 || l.rooms.0 > l.rooms.1 {
                return bad(&format!("{name}.rooms must lie within 4..=20"));
            }
            if l.floors.0 < 1 || l.floors.1 > 3 || l.floors.0 > l.floors.1 {
                return bad(&format!("{name}.floors must lie within 1..=3"));
            }
            if l.path_hops.0 < 1 || l.path_hops.1 > 14 || l.path_hops.0 > l.path_hops.1 {
                return bad(&format!("{name}.path_hops must lie within 1..=14"));
            }
        }
        let lang = &self.shift.language;
        if !(0.0..=1.0).contains(&lang.synonym_rate) || !(0.0..=1.0).contains(&lang.paraphrase_rate)
        {
            return bad("language rates must lie in [0, 1]");
        }
        if !(lang.synonym_distance.is_finite() && lang.synonym_distance >= 0.0) {
            return bad("synonym_distance must be finite and non-negative");
        }
        let a = &self.shift.appearance;
        if ![a.lighting, a.palette, a.object_mix]
            .iter()
            .all(|x| (0.0..=1.0).contains(x))
        {
            return bad("appearance shifts must lie in [0, 1]");
        }
        if !(0.0..=1.0).contains(&self.object_goal_fraction) || self.instructions_per_path == 0 {
            return bad("object_goal_fraction must lie in [0, 1] and instructions_per_path be > 0");
        }
        Ok(())
    }
}

// ---------------------------------------------------------------------------------------
// Catalogue: colours, object categories, room types.

/// Colour words and their sRGB under neutral light.
pub const COLOURS: &[(&str, [u8; 3])] = &[
    ("red", [200, 40, 40]),
    ("blue", [40, 80, 200]),
    ("green", [40, 160, 60]),
    ("yellow", [230, 210, 50]),
    ("white", [235, 235, 235]),
    ("black", [30, 30, 30]),
    ("brown", [130, 80, 40]),
    ("grey", [128, 128, 128]),
    ("orange", [240, 140, 30]),
    ("purple", [130, 50, 160]),
    ("pink", [240, 150, 190]),
];

fn colour_rgb(name: &str) -> [u8; 3] {
    COLOURS
        .iter()
        .find(|(n, _)| *n == name)
        .map(|(_, c)| *c)
        .unwrap_or([128, 128, 128])
}

struct Category {
    name: &'static str,
    /// Half width and half height in metres.
    half: [f64; 2],
    /// Height of the centre above the floor.
    z: f64,
    has_size: bool,
    has_shape: bool,
    colours: &'static [&'static str],
}

const fn cat(
    name: &'static str,
    half: [f64; 2],
    z: f64,
    has_size: bool,
    has_shape: bool,
    colours: &'static [&'static str],
) -> Category {
    Category {
        name,
        half,
        z,
        has_size,
        has_shape,
        colours,
    }
}

const CATEGORIES: &[Category] = &[
    cat(
        "bed",
        [1.0, 0.35],
        0.4,
        true,
        false,
        &["white", "blue", "grey", "brown", "red"],
    ),
    cat(
        "nightstand",
        [0.3, 0.3],
        0.3,
        false,
        false,
        &["brown", "white", "black"],
    ),
    cat(
        "wardrobe",
        [0.6, 1.0],
        1.0,
        true,
        false,
        &["brown", "white", "black"],
    ),
    cat(
        "lamp",
        [0.2, 0.4],
        0.9,
        true,
        false,
        &["white", "yellow", "black", "red"],
    ),
    cat(
        "painting",
        [0.5, 0.35],
        1.6,
        true,
        false,
        &["red", "blue", "green", "yellow", "orange"],
    ),
    cat(
        "desk",
        [0.7, 0.4],
        0.4,
        true,
        false,
        &["brown", "white", "black"],
    ),
    cat(
        "sofa",
        [1.0, 0.4],
        0.45,
        true,
        false,
        &["blue", "grey", "brown", "green", "red"],
    ),
    cat(
        "armchair",
        [0.5, 0.45],
        0.45,
        false,
        false,
        &["red", "brown", "green", "blue"],
    ),
    cat("tv", [0.6, 0.35], 1.1, true, false, &["black", "grey"]),
    cat(
        "coffee table",
        [0.6, 0.25],
        0.25,
        false,
        true,
        &["brown", "white", "black"],
    ),
    cat(
        "rug",
        [0.9, 0.05],
        0.05,
        true,
        true,
        &["red", "blue", "green", "grey"],
    ),
    cat("plant", [0.25, 0.5], 0.5, true, false, &["green"]),
    cat(
        "fridge",
        [0.45, 0.9],
        0.9,
        false,
        false,
        &["white", "grey", "black"],
    ),
    cat(
        "stove",
        [0.4, 0.45],
        0.45,
        false,
        false,
        &["white", "black", "grey"],
    ),
    cat("sink", [0.35, 0.15], 0.85, false, false, &["white", "grey"]),
    cat(
        "cabinet",
        [0.5, 0.45],
        0.45,
        true,
        false,
        &["brown", "white", "grey"],
    ),
    cat(
        "microwave",
        [0.25, 0.15],
        1.05,
        false,
        false,
        &["white", "black"],
    ),
    cat(
        "dining table",
        [0.9, 0.38],
        0.38,
        true,
        true,
        &["brown", "white", "black"],
    ),
    cat(
        "chair",
        [0.25, 0.45],
        0.45,
        false,
        false,
        &["brown", "black", "white", "red"],
    ),
    cat(
        "vase",
        [0.12, 0.2],
        1.0,
        true,
        true,
        &["blue", "white", "red", "yellow"],
    ),
    cat(
        "mirror",
        [0.35, 0.45],
        1.5,
        true,
        true,
        &["white", "black", "brown"],
    ),
    cat("toilet", [0.2, 0.4], 0.4, false, false, &["white"]),
    cat("bathtub", [0.8, 0.3], 0.3, false, false, &["white", "blue"]),
    cat(
        "towel",
        [0.3, 0.3],
        1.0,
        false,
        false,
        &["white", "blue", "pink", "yellow", "green"],
    ),
    cat("shower", [0.45, 1.0], 1.0, false, false, &["white", "grey"]),
    cat(
        "washing machine",
        [0.3, 0.45],
        0.45,
        false,
        false,
        &["white", "grey"],
    ),
    cat("dryer", [0.3, 0.45], 0.45, false, false, &["white", "grey"]),
    cat(
        "basket",
        [0.25, 0.25],
        0.25,
        true,
        true,
        &["brown", "white", "blue"],
    ),
    cat(
        "shelf",
        [0.5, 0.6],
        1.0,
        true,
        false,
        &["brown", "white", "black"],
    ),
    cat(
        "bookshelf",
        [0.6, 1.0],
        1.0,
        true,
        false,
        &["brown", "black", "white"],
    ),
    cat(
        "computer",
        [0.25, 0.2],
        0.9,
        false,
        false,
        &["black", "grey", "white"],
    ),
    cat(
        "treadmill",
        [0.4, 0.6],
        0.6,
        false,
        false,
        &["black", "grey"],
    ),
    cat("bench", [0.6, 0.25], 0.25, true, false, &["brown", "black"]),
    cat(
        "mat",
        [0.5, 0.05],
        0.05,
        false,
        false,
        &["blue", "purple", "pink", "green"],
    ),
    cat("globe", [0.2, 0.2], 1.0, false, false, &["blue"]),
    cat("box", [0.25, 0.25], 0.25, true, false, &["brown"]),
    cat("clock", [0.2, 0.2], 2.0, false, true, &["white", "black"]),
];

fn category(name: &str) -> &'static Category {
    CATEGORIES
        .iter()
        .find(|c| c.name == name)
        .unwrap_or(&CATEGORIES[0])
}

struct RoomType {
    kind: &'static str,
    wall: [u8; 3],
    floor: [u8; 3],
    /// Typical objects, most typical first, with weights.
    objects: &'static [(&'static str, f64)],
}

const ROOM_TYPES: &[RoomType] = &[
    RoomType {
        kind: "bedroom",
        wall: [205, 190, 165],
        floor: [150, 110, 70],
        objects: &[
            ("bed", 3.0),
            ("nightstand", 2.0),
            ("wardrobe", 2.0),
            ("lamp", 1.5),
            ("painting", 1.0),
            ("desk", 1.0),
            ("rug", 1.0),
            ("mirror", 0.5),
            ("plant", 0.5),
            ("clock", 0.5),
        ],
    },
    RoomType {
        kind: "bathroom",
        wall: [200, 225, 235],
        floor: [210, 210, 215],
        objects: &[
            ("mirror", 3.0),
            ("sink", 3.0),
            ("toilet", 3.0),
            ("bathtub", 2.0),
            ("towel", 2.0),
            ("shower", 1.5),
            ("cabinet", 1.0),
            ("plant", 0.3),
        ],
    },
    RoomType {
        kind: "kitchen",
        wall: [235, 225, 190],
        floor: [170, 170, 160],
        objects: &[
            ("fridge", 3.0),
            ("stove", 3.0),
            ("sink", 2.0),
            ("cabinet", 2.0),
            ("microwave", 2.0),
            ("clock", 1.0),
            ("chair", 1.0),
            ("plant", 0.5),
        ],
    },
    RoomType {
        kind: "living room",
        wall: [225, 205, 175],
        floor: [120, 85, 55],
        objects: &[
            ("sofa", 3.0),
            ("armchair", 2.0),
            ("tv", 2.0),
            ("coffee table", 2.0),
            ("rug", 1.5),
            ("lamp", 1.5),
            ("painting", 1.5),
            ("plant", 1.5),
            ("bookshelf", 0.5),
        ],
    },
    RoomType {
        kind: "dining room",
        wall: [215, 195, 195],
        floor: [140, 95, 60],
        objects: &[
            ("dining table", 3.0),
            ("chair", 3.0),
            ("cabinet", 1.5),
            ("vase", 1.5),
            ("painting", 1.5),
            ("plant", 1.0),
            ("clock", 0.5),
            ("lamp", 0.5),
        ],
    },
    RoomType {
        kind: "office",
        wall: [200, 205, 200],
        floor: [110, 110, 120],
        objects: &[
            ("desk", 3.0),
            ("chair", 2.5),
            ("computer", 2.5),
            ("bookshelf", 2.0),
            ("lamp", 1.5),
            ("plant", 1.0),
            ("painting", 0.5),
            ("clock", 0.5),
        ],
    },
    RoomType {
        kind: "laundry room",
        wall: [225, 230, 225],
        floor: [185, 185, 175],
        objects: &[
            ("washing machine", 3.0),
            ("dryer", 3.0),
            ("basket", 2.0),
            ("shelf", 2.0),
            ("sink", 1.0),
            ("towel", 1.0),
        ],
    },
    RoomType {
        kind: "gym",
        wall: [190, 200, 215],
        floor: [70, 70, 75],
        objects: &[
            ("treadmill", 3.0),
            ("bench", 2.0),
            ("mat", 2.0),
            ("mirror", 1.5),
            ("towel", 1.0),
            ("tv", 0.5),
        ],
    },
    RoomType {
        kind: "library",
        wall: [170, 140, 110],
        floor: [100, 65, 40],
        objects: &[
            ("bookshelf", 3.0),
            ("armchair", 2.0),
            ("globe", 1.5),
            ("lamp", 1.5),
            ("desk", 1.0),
            ("rug", 1.0),
            ("painting", 0.5),
        ],
    },
    RoomType {
        kind: "closet",
        wall: [220, 215, 205],
        floor: [160, 130, 100],
        objects: &[
            ("shelf", 3.0),
            ("wardrobe", 2.0),
            ("basket", 2.0),
            ("box", 2.0),
            ("mirror", 1.0),
        ],
    },
];

const HALLWAY: RoomType = RoomType {
    kind: "hallway",
    wall: [230, 230, 220],
    floor: [135, 100, 70],
    objects: &[
        ("painting", 2.0),
        ("plant", 2.0),
        ("lamp", 1.0),
        ("bench", 1.0),
        ("clock", 1.0),
        ("rug", 1.0),
    ],
};
const STAIRS_WALL: [u8; 3] = [210, 205, 195];
const STAIRS_FLOOR: [u8; 3] = [110, 80, 55];

fn room_type(kind: &str) -> &'static RoomType {
    ROOM_TYPES
        .iter()
        .find(|r| r.kind == kind)
        .unwrap_or(&HALLWAY)
}

/// Weights for picking extra room types beyond the four every house has.
const EXTRA_ROOM_WEIGHTS: &[(&str, f64)] = &[
    ("bedroom", 3.0),
    ("bathroom", 2.0),
    ("office", 1.0),
    ("dining room", 1.0),
    ("laundry room", 1.0),
    ("closet", 1.0),
    ("gym", 0.5),
    ("library", 0.5),
    ("living room", 0.4),
    ("kitchen", 0.2),
];

// ---------------------------------------------------------------------------------------
// Random helpers.

fn splitmix(mut x: u64) -> u64 {
    x = x.wrapping_add(0x9e37_79b9_7f4a_7c15);
    x = (x ^ (x >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    x = (x ^ (x >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    x ^ (x >> 31)
}

/// An RNG for one purpose of one house, independent of every other draw.
fn rng_for(seed: u64, parts: &[u64]) -> ChaCha8Rng {
    let mut h = splitmix(seed);
    for &p in parts {
        h = splitmix(h ^ p);
    }
    ChaCha8Rng::seed_from_u64(h)
}

fn weighted<'a, T>(rng: &mut ChaCha8Rng, items: &'a [(T, f64)]) -> &'a T {
    let total: f64 = items.iter().map(|(_, w)| w).sum();
    let mut x = rng.random::<f64>() * total;
    for (item, w) in items {
        if x < *w {
            return item;
        }
        x -= w;
    }
    &items[items.len() - 1].0
}

fn uniform(rng: &mut ChaCha8Rng, lo: f64, hi: f64) -> f64 {
    lo + (hi - lo) * rng.random::<f64>()
}

fn jitter_rgb(rng: &mut ChaCha8Rng, rgb: [u8; 3], amplitude: f64) -> [u8; 3] {
    std::array::from_fn(|c| {
        (rgb[c] as f64 + uniform(rng, -amplitude, amplitude))
            .round()
            .clamp(0.0, 255.0) as u8
    })
}

// ---------------------------------------------------------------------------------------
// Houses.

/// Whether a house is generated with the training or the shifted distribution.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Domain {
    Train,
    Unseen,
}

struct HouseBuilder {
    viewpoints: Vec<Viewpoint>,
    edges: Vec<(Vp, Vp)>,
    regions: Vec<Region>,
    /// Viewpoints of each region.
    members: Vec<Vec<Vp>>,
}

impl HouseBuilder {
    fn add_region(
        &mut self,
        kind: &str,
        floor: u8,
        bounds: [f64; 4],
        wall: [u8; 3],
        fl: [u8; 3],
    ) -> usize {
        self.regions.push(Region {
            id: format!("r{:02}", self.regions.len()),
            kind: kind.to_string(),
            floor,
            bounds: Some(bounds),
            wall_rgb: Some(wall),
            floor_rgb: Some(fl),
        });
        self.members.push(Vec::new());
        self.regions.len() - 1
    }

    fn add_vp(&mut self, position: [f64; 3], floor: u8, region: usize) -> Vp {
        let vp = self.viewpoints.len();
        self.viewpoints.push(Viewpoint {
            id: format!("v{vp:03}"),
            position,
            floor,
            region: Some(region),
        });
        self.members[region].push(vp);
        vp
    }

    fn closest_pair(&self, a: &[Vp], b: &[Vp]) -> (Vp, Vp, f64) {
        let mut best = (a[0], b[0], f64::INFINITY);
        for &x in a {
            for &y in b {
                let d = euclidean(self.viewpoints[x].position, self.viewpoints[y].position);
                if d < best.2 {
                    best = (x, y, d);
                }
            }
        }
        best
    }
}

struct PlannedRoom {
    kind: &'static str,
    floor: usize,
    north: bool,
    width: f64,
    depth: f64,
}

fn plan_rooms(rng: &mut ChaCha8Rng, layout: &Layout) -> (Vec<PlannedRoom>, usize) {
    let n_rooms = rng.random_range(layout.rooms.0..=layout.rooms.1);
    let n_floors = rng
        .random_range(layout.floors.0..=layout.floors.1)
        .min(n_rooms / 2)
        .max(1);
    let mut kinds: Vec<&'static str> = vec!["kitchen", "living room", "bathroom", "bedroom"];
    while kinds.len() < n_rooms {
        kinds.push(*weighted(rng, EXTRA_ROOM_WEIGHTS));
    }
    // Kitchen and living room stay on the ground floor; the rest are shuffled over floors.
    let mut rest: Vec<&'static str> = kinds.split_off(2);
    rest.shuffle(rng);
    let mut per_floor: Vec<Vec<&'static str>> = vec![Vec::new(); n_floors];
    per_floor[0].extend(kinds);
    for (i, k) in rest.into_iter().enumerate() {
        // Fill floors evenly so each has at least two rooms.
        let f = if i < 2 * n_floors {
            i % n_floors
        } else {
            rng.random_range(0..n_floors)
        };
        per_floor[f].push(k);
    }
    let mut rooms = Vec::new();
    for (f, list) in per_floor.into_iter().enumerate() {
        let mut order = list;
        order.shuffle(rng);
        for (i, kind) in order.into_iter().enumerate() {
            let small = kind == "closet" || kind == "bathroom" || kind == "laundry room";
            let sizes: &[f64] = if small { &[4.0, 5.0] } else { &[4.0, 5.0, 6.0] };
            rooms.push(PlannedRoom {
                kind,
                floor: f,
                north: i % 2 == 0,
                width: *sizes.choose(rng).unwrap_or(&4.0),
                depth: *sizes.choose(rng).unwrap_or(&4.0),
            });
        }
    }
    (rooms, n_floors)
}

/// Object colour and look, drawn from the category's catalogue or, shifted, outside it.
fn draw_attributes(
    rng: &mut ChaCha8Rng,
    cat: &Category,
    domain: Domain,
    shift: &AppearanceShift,
) -> ObjectAttributes {
    let off_catalogue =
        domain == Domain::Unseen && rng.random_bool((0.3 * shift.palette as f64).clamp(0.0, 1.0));
    let colour = if off_catalogue {
        COLOURS.choose(rng).map(|c| c.0).unwrap_or("grey")
    } else {
        cat.colours.choose(rng).copied().unwrap_or("grey")
    };
    let amplitude = match domain {
        Domain::Train => 12.0,
        Domain::Unseen => 12.0 + 40.0 * shift.palette as f64,
    };
    ObjectAttributes {
        colour: Some(colour.to_string()),
        rgb: Some(jitter_rgb(rng, colour_rgb(colour), amplitude)),
        size: cat.has_size.then(|| {
            if rng.random_bool(0.5) {
                "small"
            } else {
                "large"
            }
            .to_string()
        }),
        shape: cat.has_shape.then(|| {
            if rng.random_bool(0.5) {
                "round"
            } else {
                "square"
            }
            .to_string()
        }),
    }
}

fn object_weights(
    kind: &RoomType,
    domain: Domain,
    shift: &AppearanceShift,
) -> Vec<(&'static str, f64)> {
    let n = kind.objects.len();
    let m = match domain {
        Domain::Train => 0.0,
        Domain::Unseen => shift.object_mix as f64,
    };
    (0..n)
        .map(|i| {
            let (name, w) = kind.objects[i];
            let reversed = kind.objects[n - 1 - i].1;
            (name, (1.0 - m) * w + m * reversed)
        })
        .collect()
}

fn lighting_for(rng: &mut ChaCha8Rng, domain: Domain, shift: &AppearanceShift) -> Lighting {
    let brightness = uniform(rng, 0.9, 1.1) as f32;
    let mut gain: [f32; 3] =
        std::array::from_fn(|_| brightness * (1.0 + uniform(rng, -0.05, 0.05) as f32));
    if domain == Domain::Unseen {
        let s = shift.lighting;
        let tint = [1.0 + 0.15 * s, 1.0 + 0.02 * s, 1.0 - 0.2 * s];
        for c in 0..3 {
            gain[c] *= (1.0 - 0.3 * s) * tint[c];
        }
    }
    Lighting { gain }
}

/// Projects an object into each of the 36 views of a camera at `cam` and returns the views
/// where a meaningful part of it falls inside the 640×480 image, with the clipped box.
pub(crate) fn project_object(cam: [f64; 3], centre: [f64; 3], half: [f64; 2]) -> Vec<ViewBox> {
    let focal = (VIEW_HEIGHT as f64 / 2.0) / (VIEW_VFOV_DEG.to_radians() / 2.0).tan();
    let d = [centre[0] - cam[0], centre[1] - cam[1], centre[2] - cam[2]];
    let mut out = Vec::new();
    for view in 0..NUM_VIEWS as u8 {
        let (h, e) = super::view_direction(view);
        let (sh, ch, se, ce) = (h.sin(), h.cos(), e.sin(), e.cos());
        let forward = [sh * ce, ch * ce, se];
        let right = [ch, -sh, 0.0];
        let up = [-sh * se, -ch * se, ce];
        let dot = |a: [f64; 3]| a[0] * d[0] + a[1] * d[1] + a[2] * d[2];
        let zc = dot(forward);
        if zc < 0.2 {
            continue;
        }
        let (xc, yc) = (dot(right), dot(up));
        let cx = VIEW_WIDTH as f64 / 2.0 + focal * xc / zc;
        let cy = VIEW_HEIGHT as f64 / 2.0 - focal * yc / zc;
        let hw = focal * half[0] / zc;
        let hh = focal * half[1].max(0.08) / zc;
        let (x0, x1) = ((cx - hw).max(0.0), (cx + hw).min(VIEW_WIDTH as f64));
        let (y0, y1) = ((cy - hh).max(0.0), (cy + hh).min(VIEW_HEIGHT as f64));
        if x1 - x0 < 4.0 || y1 - y0 < 4.0 {
            continue;
        }
        let visible = (x1 - x0) * (y1 - y0);
        // Keep a view only if a fair part of the box is in it, or the box fills the view.
        if visible < 0.25 * (4.0 * hw * hh) && visible < 0.25 * (VIEW_WIDTH * VIEW_HEIGHT) as f64 {
            continue;
        }
        out.push(ViewBox {
            view,
            bbox: [x0 as f32, y0 as f32, (x1 - x0) as f32, (y1 - y0) as f32],
        });
    }
    out
}

fn build_house(
    scan: String,
    rng: &mut ChaCha8Rng,
    layout: &Layout,
    domain: Domain,
    shift: &AppearanceShift,
) -> Scene {
    let (rooms, n_floors) = plan_rooms(rng, layout);
    let mut b = HouseBuilder {
        viewpoints: Vec::new(),
        edges: Vec::new(),
        regions: Vec::new(),
        members: Vec::new(),
    };
    let style_amp = match domain {
        Domain::Train => 15.0,
        Domain::Unseen => 15.0 + 20.0 * shift.palette as f64,
    };
    // Room footprints: rooms of a floor and side are laid out along x.
    let mut footprints = Vec::new();
    let mut cursor = vec![[0.0f64; 2]; n_floors];
    for room in &rooms {
        let side = usize::from(!room.north);
        let x0 = cursor[room.floor][side];
        cursor[room.floor][side] += room.width;
        let (y0, y1) = if room.north {
            (1.0, 1.0 + room.depth)
        } else {
            (-1.0 - room.depth, -1.0)
        };
        footprints.push([x0, y0, x0 + room.width, y1]);
    }
    let length = cursor.iter().map(|c| c[0].max(c[1])).fold(4.0f64, f64::max);
    let mut hallway_vps = Vec::new();
    for f in 0..n_floors {
        let z = f as f64 * FLOOR_HEIGHT_M + CAMERA_HEIGHT_M;
        let r = b.add_region(
            "hallway",
            f as u8,
            [0.0, -1.0, length, 1.0],
            jitter_rgb(rng, HALLWAY.wall, style_amp),
            jitter_rgb(rng, HALLWAY.floor, style_amp),
        );
        let n = ((length / 2.0).floor() as usize).max(1);
        let vps: Vec<Vp> = (0..n)
            .map(|i| {
                b.add_vp(
                    [
                        1.0 + 2.0 * i as f64 + uniform(rng, -0.1, 0.1),
                        uniform(rng, -0.1, 0.1),
                        z,
                    ],
                    f as u8,
                    r,
                )
            })
            .collect();
        for w in vps.windows(2) {
            b.edges.push((w[0], w[1]));
        }
        hallway_vps.push(vps);
    }
    // Rooms: a jittered grid of viewpoints, a door to the hallway, sometimes one to the
    // neighbouring room.
    let mut room_regions = Vec::new();
    for (room, fp) in rooms.iter().zip(&footprints) {
        let rt = room_type(room.kind);
        let z = room.floor as f64 * FLOOR_HEIGHT_M + CAMERA_HEIGHT_M;
        let r = b.add_region(
            room.kind,
            room.floor as u8,
            *fp,
            jitter_rgb(rng, rt.wall, style_amp),
            jitter_rgb(rng, rt.floor, style_amp),
        );
        room_regions.push(r);
        let nx = (room.width / 2.5).ceil() as usize;
        let ny = (room.depth / 2.5).ceil() as usize;
        let (sx, sy) = (room.width / nx as f64, room.depth / ny as f64);
        let mut vps = Vec::new();
        for j in 0..ny {
            for i in 0..nx {
                let p = [
                    fp[0] + (i as f64 + 0.5) * sx + uniform(rng, -0.15, 0.15),
                    fp[1] + (j as f64 + 0.5) * sy + uniform(rng, -0.15, 0.15),
                    z,
                ];
                vps.push(b.add_vp(p, room.floor as u8, r));
            }
        }
        for (a, &x) in vps.iter().enumerate() {
            for &y in &vps[a + 1..] {
                if euclidean(b.viewpoints[x].position, b.viewpoints[y].position) <= MAX_EDGE_M {
                    b.edges.push((x, y));
                }
            }
        }
        let (door_room, door_hall, _) = b.closest_pair(&vps, &hallway_vps[room.floor]);
        b.edges.push((door_room, door_hall));
    }
    for i in 0..rooms.len() {
        for j in (i + 1)..rooms.len() {
            let (a, c) = (&rooms[i], &rooms[j]);
            let touching = a.floor == c.floor
                && a.north == c.north
                && (footprints[i][2] - footprints[j][0]).abs() < 1e-9;
            if touching && rng.random_bool(0.35) {
                let (x, y, d) =
                    b.closest_pair(&b.members[room_regions[i]], &b.members[room_regions[j]]);
                if d <= MAX_EDGE_M {
                    b.edges.push((x, y));
                }
            }
        }
    }
    // Stairs alternate between the west and east ends of the hallways.
    for f in 0..n_floors.saturating_sub(1) {
        let west = f % 2 == 0;
        let end = |list: &Vec<Vp>| if west { list[0] } else { list[list.len() - 1] };
        // The stairs start 2 m beyond whichever hallway end they are at.
        let landing = b.viewpoints[end(&hallway_vps[f])].position[0];
        let x = if west { landing - 2.0 } else { landing + 2.0 };
        let out = if west { -1.2 } else { 1.2 };
        let z = f as f64 * FLOOR_HEIGHT_M + CAMERA_HEIGHT_M;
        let bounds = if west {
            [x - 2.0, -1.0, x + 1.0, 1.0]
        } else {
            [x - 1.0, -1.0, x + 2.0, 1.0]
        };
        let r = b.add_region("stairs", f as u8, bounds, STAIRS_WALL, STAIRS_FLOOR);
        let bottom = b.add_vp([x, 0.0, z], f as u8, r);
        let mid = b.add_vp([x + out, 0.0, z + FLOOR_HEIGHT_M / 2.0], f as u8, r);
        let top = b.add_vp([x, 0.0, z + FLOOR_HEIGHT_M], f as u8 + 1, r);
        b.edges.extend([
            (end(&hallway_vps[f]), bottom),
            (bottom, mid),
            (mid, top),
            (top, end(&hallway_vps[f + 1])),
        ]);
    }
    // Objects: typical of each region's type, placed near one of its viewpoints so at least
    // one viewpoint sees each of them.
    let mut objects = Vec::new();
    for (r, region) in b.regions.iter().enumerate() {
        if region.kind == "stairs" {
            continue;
        }
        let rt = room_type(&region.kind);
        let weights = object_weights(rt, domain, shift);
        let count = if region.kind == "hallway" {
            rng.random_range(1..=3)
        } else {
            rng.random_range(3..=6)
        };
        let bounds = region.bounds.unwrap_or([0.0; 4]);
        for _ in 0..count {
            let name = *weighted(rng, &weights);
            let c = category(name);
            let attributes = draw_attributes(rng, c, domain, shift);
            let scale: f64 = match attributes.size.as_deref() {
                Some("large") => 1.25,
                Some("small") => 0.75,
                _ => 1.0,
            };
            let anchor = b.members[r][rng.random_range(0..b.members[r].len())];
            let ap = b.viewpoints[anchor].position;
            let angle = uniform(rng, 0.0, std::f64::consts::TAU);
            let dist = uniform(rng, 0.8, 2.0);
            let margin = 0.4;
            let x = (ap[0] + dist * angle.sin()).clamp(bounds[0] + margin, bounds[2] - margin);
            let y = (ap[1] + dist * angle.cos()).clamp(bounds[1] + margin, bounds[3] - margin);
            let floor_z = region.floor as f64 * FLOOR_HEIGHT_M;
            objects.push(SceneObject {
                id: objects.len().to_string(),
                category: name.to_string(),
                attributes,
                position: Some([x, y, floor_z + c.z * scale.min(1.0)]),
                half_extent: Some([c.half[0] * scale, c.half[1] * scale]),
                region: Some(r),
            });
        }
    }
    let sightings = b
        .viewpoints
        .iter()
        .map(|vp| {
            objects
                .iter()
                .enumerate()
                .filter(|(_, o)| o.region == vp.region)
                .filter_map(|(i, o)| {
                    let pos = o.position?;
                    if euclidean(pos, vp.position) > VISIBILITY_RANGE_M {
                        return None;
                    }
                    let views = project_object(vp.position, pos, o.half_extent?);
                    (!views.is_empty()).then_some(Sighting { object: i, views })
                })
                .collect()
        })
        .collect();
    let positions = b.viewpoints.iter().map(|v| v.position).collect();
    let graph = NavGraph::new(positions, &b.edges);
    let lighting = lighting_for(rng, domain, shift);
    Scene::new(
        scan,
        b.viewpoints,
        graph,
        b.regions,
        objects,
        sightings,
        lighting,
    )
}

// ---------------------------------------------------------------------------------------
// Instructions.

struct Phrasing<'a> {
    rng: &'a mut ChaCha8Rng,
    domain: Domain,
    lang: &'a LanguageShift,
}

const ORDINALS: &[&str] = &["first", "second", "third"];
const VERBS: &[&str] = &["clean", "wipe", "dust", "check", "inspect"];

impl Phrasing<'_> {
    fn pick<'b>(&mut self, items: &[&'b str]) -> &'b str {
        items.choose(self.rng).copied().unwrap_or("")
    }

    /// Replaces words by their shift synonyms (val-unseen only) and capitalises sentences.
    fn finish(&mut self, text: &str) -> String {
        let mut out = String::with_capacity(text.len() + 8);
        let mut sentence_start = true;
        let pieces: Vec<&str> = text.split(' ').filter(|p| !p.is_empty()).collect();
        for (i, piece) in pieces.iter().enumerate() {
            let core = piece.trim_end_matches([',', '.']);
            let tail = &piece[core.len()..];
            let mut word = core.to_string();
            // "turn around" has no synonym that reads well ("bear around").
            let fixed =
                core == "turn" && pieces.get(i + 1).is_some_and(|n| n.starts_with("around"));
            if self.domain == Domain::Unseen && !fixed {
                let syns = Lexicon::synonyms(core);
                if !syns.is_empty() && self.rng.random_bool(self.lang.synonym_rate) {
                    word = self.pick(syns).to_string();
                }
            }
            if i > 0 {
                out.push(' ');
            }
            if sentence_start {
                let mut chars = word.chars();
                if let Some(c) = chars.next() {
                    out.extend(c.to_uppercase());
                    out.push_str(chars.as_str());
                }
            } else {
                out.push_str(&word);
            }
            out.push_str(tail);
            sentence_start = tail.contains('.');
        }
        if !out.ends_with('.') {
            out.push('.');
        }
        out
    }

    fn paraphrase(&mut self) -> bool {
        self.domain == Domain::Unseen && self.rng.random_bool(self.lang.paraphrase_rate)
    }
}

/// The words that single out `object` among the other objects of its category seen from `vp`.
fn describe_object(scene: &Scene, object: usize, vp: Vp, rng: &mut ChaCha8Rng) -> String {
    let o = &scene.objects[object];
    let rivals: Vec<&SceneObject> = scene.sightings[vp]
        .iter()
        .map(|s| &scene.objects[s.object])
        .filter(|x| x.category == o.category && x.id != o.id)
        .collect();
    let a = &o.attributes;
    let mut words = Vec::new();
    let differs = |f: fn(&ObjectAttributes) -> &Option<String>| {
        rivals.iter().any(|r| f(&r.attributes) != f(a))
    };
    let need = !rivals.is_empty();
    if a.size.is_some() && ((need && differs(|x| &x.size)) || rng.random_bool(0.2)) {
        words.push(a.size.clone().unwrap_or_default());
    }
    if a.colour.is_some() && (need || rng.random_bool(0.6)) {
        words.push(a.colour.clone().unwrap_or_default());
    }
    if a.shape.is_some() && ((need && differs(|x| &x.shape)) || rng.random_bool(0.3)) {
        words.push(a.shape.clone().unwrap_or_default());
    }
    words.push(o.category.clone());
    words.join(" ")
}

/// How to name the goal room so it is not confused with another room of the same type.
fn describe_room(scene: &Scene, start: Vp, goal: Vp, rng: &mut ChaCha8Rng) -> String {
    let Some(r) = scene.viewpoints[goal].region else {
        return "room".to_string();
    };
    let region = &scene.regions[r];
    let (sf, gf) = (scene.viewpoints[start].floor, scene.viewpoints[goal].floor);
    let twins = scene
        .regions
        .iter()
        .enumerate()
        .filter(|(i, x)| *i != r && x.kind == region.kind)
        .count();
    let kind = &region.kind;
    if gf != sf && (twins > 0 || rng.random_bool(0.6)) {
        return if gf > sf {
            format!("{kind} upstairs")
        } else {
            format!("{kind} downstairs")
        };
    }
    if twins > 0 && scene.num_floors() > 1 {
        return format!("{kind} on the {} floor", ORDINALS[(gf as usize).min(2)]);
    }
    kind.clone()
}

fn goal_instruction(scene: &Scene, path: &[Vp], object: usize, ph: &mut Phrasing) -> String {
    let goal = path[path.len() - 1];
    let room = describe_room(scene, path[0], goal, ph.rng);
    let obj = describe_object(scene, object, goal, ph.rng);
    let verb = ph.pick(VERBS);
    let text = if ph.paraphrase() {
        match ph.rng.random_range(0..3) {
            0 => format!("head to the {room} and {verb} the {obj}"),
            1 => format!("proceed into the {room}, then {verb} the {obj}"),
            _ => format!("in the {room}, {verb} the {obj}"),
        }
    } else {
        match ph.rng.random_range(0..4) {
            0 => format!("go to the {room} and {verb} the {obj}"),
            1 => format!("walk into the {room} and {verb} the {obj}"),
            2 => format!("{verb} the {obj} in the {room}"),
            _ => format!("find the {obj} in the {room} and {verb} it"),
        }
    };
    ph.finish(&text)
}

fn turn_phrase(delta: f64) -> Option<&'static str> {
    let deg = delta.to_degrees();
    if deg.abs() > 135.0 {
        Some("turn around")
    } else if deg < -40.0 {
        Some("turn left")
    } else if deg > 40.0 {
        Some("turn right")
    } else {
        None
    }
}

fn landmark(scene: &Scene, vp: Vp, rng: &mut ChaCha8Rng) -> Option<String> {
    let seen = &scene.sightings[vp];
    let s = seen.choose(rng)?;
    let o = &scene.objects[s.object];
    Some(match &o.attributes.colour {
        Some(c) if rng.random_bool(0.7) => format!("{c} {}", o.category),
        _ => o.category.clone(),
    })
}

fn step_instruction(scene: &Scene, path: &[Vp], start_heading: f64, ph: &mut Phrasing) -> String {
    let pos = |v: Vp| scene.viewpoints[v].position;
    let kind = |v: Vp| {
        scene
            .region_of(v)
            .map(|r| r.kind.as_str())
            .unwrap_or("room")
    };
    let heading_at = |i: usize| heading_between(pos(path[i]), pos(path[i + 1]));
    let mut parts: Vec<String> = Vec::new();
    let paraphrase = ph.paraphrase();
    if let Some(t) = turn_phrase(super::wrap_angle(heading_at(0) - start_heading)) {
        parts.push(t.to_string());
    }
    // Runs of consecutive viewpoints in one region.
    let mut runs: Vec<(usize, usize)> = Vec::new();
    for i in 0..path.len() {
        let r = scene.viewpoints[path[i]].region;
        match runs.last_mut() {
            Some((s, e)) if scene.viewpoints[path[*s]].region == r => *e = i,
            _ => runs.push((i, i)),
        }
    }
    let first_kind = kind(path[0]);
    if runs.len() == 1 {
        parts.push(format!("walk across the {first_kind}"));
    }
    for w in 0..runs.len().saturating_sub(1) {
        let (s, _) = runs[w];
        let (ns, ne) = runs[w + 1];
        let here = kind(path[s]);
        let next = kind(path[ns]);
        let mut phrase = match (w, next) {
            (_, "stairs") => {
                let up = pos(path[ne])[2] > pos(path[ns])[2] + 0.1
                    || (ne + 1 < path.len() && pos(path[ne + 1])[2] > pos(path[ns])[2] + 0.1);
                if up {
                    "go up the stairs".to_string()
                } else {
                    "go down the stairs".to_string()
                }
            }
            (0, "hallway") if here != "stairs" => format!("exit the {here} into the hallway"),
            (_, "hallway") => "walk into the hallway".to_string(),
            _ => format!("enter the {next}"),
        };
        // The turn taken where the next region begins.
        if ns + 1 < path.len() && ns >= 1 {
            let delta = super::wrap_angle(heading_at(ns) - heading_at(ns - 1));
            match turn_phrase(delta) {
                Some(t) => phrase = format!("{phrase}, {t}"),
                None if ne > ns && ph.rng.random_bool(0.4) => {
                    phrase = format!("{phrase}, continue straight")
                }
                None => {}
            }
        }
        parts.push(phrase);
        if next == "hallway" && ne > ns && ph.rng.random_bool(0.6) {
            let mid = path[(ns + ne) / 2];
            if let Some(l) = landmark(scene, mid, ph.rng) {
                parts.push(format!("walk past the {l}"));
            }
        }
    }
    let goal = path[path.len() - 1];
    let goal_kind = kind(goal);
    let last_run = runs[runs.len() - 1];
    let stop = if last_run.0 == path.len() - 1 && runs.len() > 1 && goal_kind != "hallway" {
        format!("stop at the {goal_kind} door")
    } else {
        match landmark(scene, goal, ph.rng) {
            Some(l) => format!("stop next to the {l}"),
            None => format!("stop in the {goal_kind}"),
        }
    };
    parts.push(stop);
    let mut text = String::new();
    for (i, p) in parts.iter().enumerate() {
        if i > 0 {
            text.push_str(if i % 2 == 0 { ". " } else { ", " });
            if i % 2 == 1 && i == parts.len() - 1 {
                text.push_str("then ");
            }
        }
        text.push_str(p);
    }
    if paraphrase {
        // Paraphrase: other constructions from the same words.
        text = text
            .replace(
                "walk into the hallway",
                "continue straight into the hallway",
            )
            .replace("stop next to the", "go to the");
    }
    ph.finish(&text)
}

// ---------------------------------------------------------------------------------------
// Episodes and the world.

struct EpisodeSampler<'a> {
    scene: &'a Scene,
    scene_index: usize,
    layout: &'a Layout,
    object_goal_fraction: f64,
    instructions: usize,
    domain: Domain,
    lang: &'a LanguageShift,
}

impl EpisodeSampler<'_> {
    fn sample(
        &self,
        rng: &mut ChaCha8Rng,
        count: usize,
        next_path_id: &mut u64,
        taken: &mut HashSet<(usize, Vp, Vp)>,
    ) -> Vec<Episode> {
        let scene = self.scene;
        let n = scene.viewpoints.len();
        let room_vps: Vec<Vp> = (0..n)
            .filter(|&v| {
                !matches!(
                    scene.region_of(v).map(|r| r.kind.as_str()),
                    Some("hallway" | "stairs")
                )
            })
            .collect();
        // Goal objects: anything in a room (hallway decorations are landmarks, not goals),
        // with the viewpoints that see it.
        let targets: Vec<(usize, Vec<Vp>)> = (0..scene.objects.len())
            .filter(|&o| {
                scene.objects[o]
                    .region
                    .is_some_and(|r| scene.regions[r].kind != "hallway")
            })
            .map(|o| (o, scene.viewpoints_seeing(o)))
            .collect();
        let mut out = Vec::new();
        let mut attempts = 0;
        while out.len() < count && attempts < count * 200 {
            attempts += 1;
            let object_goal = rng.random_bool(self.object_goal_fraction);
            let (goal, target) = if object_goal {
                let Some((o, seeing)) = targets.choose(rng) else {
                    continue;
                };
                let o = *o;
                let Some(&g) = seeing.choose(rng) else {
                    continue;
                };
                (g, Some(o))
            } else {
                let Some(&g) = room_vps.choose(rng) else {
                    continue;
                };
                (g, None)
            };
            let start = rng.random_range(0..n);
            let Some(path) = scene.graph.shortest_path(start, goal) else {
                continue;
            };
            let moves = path.len() - 1;
            if moves < self.layout.path_hops.0 || moves > self.layout.path_hops.1 {
                continue;
            }
            if let Some(o) = target
                && scene.sightings[start].iter().any(|s| s.object == o)
            {
                continue;
            }
            if !taken.insert((self.scene_index, start, goal)) {
                continue;
            }
            let heading = uniform(rng, 0.0, std::f64::consts::TAU);
            let path_id = *next_path_id;
            *next_path_id += 1;
            let mut ph = Phrasing {
                rng,
                domain: self.domain,
                lang: self.lang,
            };
            let instructions = (0..self.instructions)
                .map(|_| match target {
                    Some(o) => goal_instruction(scene, &path, o, &mut ph),
                    None => step_instruction(scene, &path, heading, &mut ph),
                })
                .collect();
            // Synthetic paths are unique per target, so unlike REVERIE (`<path_id>_<objId>`)
            // the path id alone names an episode, whatever its goal.
            let (style, goal) = match target {
                Some(o) => (
                    InstructionStyle::GoalOriented,
                    Goal::Object {
                        object: o,
                        obj_id: scene.objects[o].id.clone(),
                    },
                ),
                None => (InstructionStyle::StepByStep, Goal::Viewpoint),
            };
            out.push(Episode {
                id: path_id.to_string(),
                path_id: path_id.to_string(),
                scene: self.scene_index,
                scan: scene.id.clone(),
                path,
                heading,
                instructions,
                style,
                goal,
            });
        }
        out
    }
}

/// Generates the synthetic world `name` from `seed`.
pub fn generate(name: &str, seed: u64, config: &SynthConfig) -> Result<World, WorldError> {
    config.check()?;
    let shift = &config.shift;
    let mut scenes = Vec::new();
    let mut split_scenes: [Vec<usize>; 3] = Default::default();
    for (tag, count, domain, layout) in [
        (
            0u64,
            config.train_houses,
            Domain::Train,
            &config.train_layout,
        ),
        (
            1u64,
            config.unseen_houses,
            Domain::Unseen,
            &shift.unseen_layout,
        ),
    ] {
        for h in 0..count {
            let mut rng = rng_for(seed, &[1, tag, h as u64]);
            let letter = if domain == Domain::Train { 't' } else { 'u' };
            let scan = format!("s{seed}{letter}{h:02}");
            let scene = build_house(scan, &mut rng, layout, domain, &shift.appearance);
            if domain == Domain::Train {
                split_scenes[0].push(scenes.len());
                split_scenes[1].push(scenes.len());
            } else {
                split_scenes[2].push(scenes.len());
            }
            scenes.push(scene);
        }
    }
    let mut episodes: [Vec<Episode>; 3] = Default::default();
    let mut next_path_id = 0u64;
    let mut taken = HashSet::new();
    for split in Split::ALL {
        let (domain, layout, per_house) = match split {
            Split::Train => (
                Domain::Train,
                &config.train_layout,
                config.train_paths_per_house,
            ),
            Split::ValSeen => (
                Domain::Train,
                &config.train_layout,
                config.val_seen_paths_per_house,
            ),
            Split::ValUnseen => (
                Domain::Unseen,
                &shift.unseen_layout,
                config.unseen_paths_per_house,
            ),
        };
        let si = split as usize;
        for &scene_index in &split_scenes[si] {
            let mut rng = rng_for(seed, &[2, si as u64, scene_index as u64]);
            let sampler = EpisodeSampler {
                scene: &scenes[scene_index],
                scene_index,
                layout,
                object_goal_fraction: config.object_goal_fraction,
                instructions: config.instructions_per_path,
                domain,
                lang: &shift.language,
            };
            let eps = sampler.sample(&mut rng, per_house, &mut next_path_id, &mut taken);
            episodes[si].extend(eps);
        }
    }
    Ok(World::new(
        name.to_string(),
        scenes,
        split_scenes,
        episodes,
        Lexicon::new(shift.language.synonym_distance),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn projection_puts_an_object_ahead_in_the_level_view_facing_it() {
        let cam = [0.0, 0.0, 1.5];
        // Two metres north (+y, heading 0), at camera height: view 12, centred.
        let views = project_object(cam, [0.0, 2.0, 1.5], [0.3, 0.3]);
        let v12 = views
            .iter()
            .find(|v| v.view == 12)
            .expect("seen in view 12");
        let cx = v12.bbox[0] + v12.bbox[2] / 2.0;
        let cy = v12.bbox[1] + v12.bbox[3] / 2.0;
        assert!((cx - 320.0).abs() < 1.0 && (cy - 240.0).abs() < 1.0);
        // Nothing behind the camera.
        assert!(views.iter().all(|v| v.view % 12 != 6));
        // East (+x) is heading 90°: view 15.
        let east = project_object(cam, [2.0, 0.0, 1.5], [0.3, 0.3]);
        assert!(east.iter().any(|v| v.view == 15));
        // Low objects show in the row looking down.
        let low = project_object(cam, [0.0, 1.0, 0.2], [0.2, 0.2]);
        assert!(low.iter().any(|v| v.view == 0));
    }

    #[test]
    fn bad_configs_are_rejected() {
        let mut c = SynthConfig::default();
        c.shift.language.synonym_rate = 1.5;
        assert!(c.check().is_err());
        let mut c = SynthConfig::default();
        c.train_layout.rooms = (2, 30);
        assert!(c.check().is_err());
        assert!(SynthConfig::default().check().is_ok());
    }
}
