//! Worlds: scenes (houses) and the episodes that happen in them, split into `train`,
//! `val-seen` and `val-unseen`.
//!
//! One data model serves the synthetic houses of [`synth`] and, later, real Matterport3D scans
//! with R2R/REVERIE episodes: viewpoint ids are strings, object categories and room labels are
//! free text, object colour/size/position are optional (REVERIE boxes carry only a name), and
//! per-viewpoint object sightings have exactly the REVERIE `BBox` shape (view indices 0–35 and
//! one `[x, y, w, h]` box in a 640×480 image for each).

pub mod graph;
pub mod lexicon;
pub mod matterport;
pub mod skybox;
pub mod spec;
pub mod summary;
pub mod synth;
pub mod wordnet;

use std::collections::{BTreeMap, BTreeSet};
use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

pub use graph::{NavGraph, Vp};
pub use lexicon::Lexicon;

/// Width and height of one discretised Matterport view, in pixels.
pub const VIEW_WIDTH: u32 = 640;
pub const VIEW_HEIGHT: u32 = 480;
/// Vertical field of view of one discretised view (the Matterport3D simulator's R2R setting).
pub const VIEW_VFOV_DEG: f64 = 60.0;
/// Number of discretised views in a panorama: 12 headings × 3 elevations.
pub const NUM_VIEWS: usize = 36;

#[derive(Debug, thiserror::Error)]
pub enum WorldError {
    #[error(
        "unknown world `{0}` (expected `synth`, `synth:SEED`, `synth:SEED:SHIFTS`, `r2r:DIR` or `reverie:DIR`)"
    )]
    UnknownWorld(String),
    #[error("{}: {reason}", path.display())]
    Data {
        path: std::path::PathBuf,
        reason: String,
    },
    #[error("invalid seed in world `{spec}`: {reason}")]
    BadSeed { spec: String, reason: String },
    #[error("unknown split `{0}` (expected train, val-seen or val-unseen)")]
    UnknownSplit(String),
    #[error("unknown scene `{0}`")]
    UnknownScene(String),
    #[error("unknown episode `{0}` (instruction ids look like `<path_id>_<k>`)")]
    UnknownEpisode(String),
    #[error("invalid world configuration: {0}")]
    InvalidConfig(String),
}

/// Which part of a world an episode belongs to.
#[derive(Debug, Copy, Clone, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
pub enum Split {
    #[serde(rename = "train")]
    Train,
    /// New episodes in training houses.
    #[serde(rename = "val-seen")]
    ValSeen,
    /// New houses, shifted the way a new building differs in deployment.
    #[serde(rename = "val-unseen")]
    ValUnseen,
}

impl Split {
    pub const ALL: [Split; 3] = [Split::Train, Split::ValSeen, Split::ValUnseen];

    /// Each split's name, in [`Split::ALL`]'s order.
    pub const NAMES: [&'static str; 3] = ["train", "val-seen", "val-unseen"];

    /// What a command or a session works on when no split is given: the paper's
    /// test-time setting, new houses.
    pub const DEFAULT: Split = Split::ValUnseen;

    pub fn name(self) -> &'static str {
        Split::NAMES[self as usize]
    }

    /// The split as R2R and REVERIE name their files (`R2R_val_unseen.json`).
    pub fn file_name(self) -> &'static str {
        match self {
            Split::Train => "train",
            Split::ValSeen => "val_seen",
            Split::ValUnseen => "val_unseen",
        }
    }
}

impl fmt::Display for Split {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Split {
    type Err = WorldError;
    /// Accepts both our spelling (`val-seen`) and the R2R file names' (`val_seen`).
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.to_ascii_lowercase().replace('_', "-").as_str() {
            "train" => Ok(Split::Train),
            "val-seen" => Ok(Split::ValSeen),
            "val-unseen" => Ok(Split::ValUnseen),
            _ => Err(WorldError::UnknownSplit(s.to_string())),
        }
    }
}

/// How an object looks: optional because real annotations carry only a name.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct ObjectAttributes {
    /// Colour word as a person would say it ("blue").
    pub colour: Option<String>,
    /// Surface colour under neutral light, sRGB.
    pub rgb: Option<[u8; 3]>,
    /// "small" or "large" when it tells the object apart.
    pub size: Option<String>,
    /// "round", "square", ... for categories that have a shape.
    pub shape: Option<String>,
}

/// A physical object in a scene.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SceneObject {
    /// Unique within the scene (REVERIE `objId`).
    pub id: String,
    pub category: String,
    pub attributes: ObjectAttributes,
    /// Centre of the object, metres, z-up.
    pub position: Option<[f64; 3]>,
    /// Half extents (horizontal, vertical) in metres, for projection and the top-down map.
    pub half_extent: Option<[f64; 2]>,
    pub region: Option<usize>,
}

/// A 2-D box `[x, y, w, h]` in a 640×480 view, as REVERIE's `bbox2d`.
pub type BBox = [f32; 4];

/// One view in which an object is seen from a viewpoint.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ViewBox {
    /// Matterport view index: `12 * elevation_row + heading_bin`.
    pub view: u8,
    pub bbox: BBox,
}

/// An object as seen from one viewpoint (REVERIE: one entry of a `BBox/<scan>_<vp>.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Sighting {
    pub object: usize,
    pub views: Vec<ViewBox>,
}

/// A room or other region (hallway, stairs).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Region {
    pub id: String,
    /// Room type as a person says it ("bathroom", "living room").
    pub kind: String,
    pub floor: u8,
    /// Axis-aligned footprint `[xmin, ymin, xmax, ymax]` in metres, when known.
    pub bounds: Option<[f64; 4]>,
    /// Wall and floor colours under neutral light, when known (synthetic houses).
    pub wall_rgb: Option<[u8; 3]>,
    pub floor_rgb: Option<[u8; 3]>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Viewpoint {
    pub id: String,
    /// Camera position in metres, z-up (Matterport pose translation).
    pub position: [f64; 3],
    pub floor: u8,
    pub region: Option<usize>,
}

/// The light a scene is lit by: a per-channel gain applied to every surface colour. A camera
/// (and so the visual encoder and the panorama) sees `rgb * gain`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Lighting {
    pub gain: [f32; 3],
}

impl Default for Lighting {
    fn default() -> Self {
        Lighting { gain: [1.0; 3] }
    }
}

impl Lighting {
    /// The colour a camera records for a surface of colour `rgb` under this light.
    pub fn apply(&self, rgb: [u8; 3]) -> [u8; 3] {
        std::array::from_fn(|c| (rgb[c] as f32 * self.gain[c]).round().clamp(0.0, 255.0) as u8)
    }
}

/// A house: its navigation graph, regions, objects and what each viewpoint sees.
#[derive(Debug, Clone, PartialEq)]
pub struct Scene {
    /// Scan id (Matterport `scan`).
    pub id: String,
    pub viewpoints: Vec<Viewpoint>,
    pub graph: NavGraph,
    pub regions: Vec<Region>,
    pub objects: Vec<SceneObject>,
    /// `sightings[vp]`: objects visible from `vp`, with their boxes per view.
    pub sightings: Vec<Vec<Sighting>>,
    pub lighting: Lighting,
    index: BTreeMap<String, Vp>,
}

impl Scene {
    pub fn new(
        id: String,
        viewpoints: Vec<Viewpoint>,
        graph: NavGraph,
        regions: Vec<Region>,
        objects: Vec<SceneObject>,
        sightings: Vec<Vec<Sighting>>,
        lighting: Lighting,
    ) -> Self {
        let index = viewpoints
            .iter()
            .enumerate()
            .map(|(i, v)| (v.id.clone(), i))
            .collect();
        Scene {
            id,
            viewpoints,
            graph,
            regions,
            objects,
            sightings,
            lighting,
            index,
        }
    }

    pub fn viewpoint_index(&self, id: &str) -> Option<Vp> {
        self.index.get(id).copied()
    }

    pub fn num_floors(&self) -> usize {
        self.viewpoints
            .iter()
            .map(|v| v.floor as usize + 1)
            .max()
            .unwrap_or(0)
    }

    pub fn region_of(&self, vp: Vp) -> Option<&Region> {
        self.viewpoints[vp].region.map(|r| &self.regions[r])
    }

    /// Viewpoints from which `object` is visible: REVERIE's success set for object goals.
    pub fn viewpoints_seeing(&self, object: usize) -> Vec<Vp> {
        (0..self.viewpoints.len())
            .filter(|&vp| self.sightings[vp].iter().any(|s| s.object == object))
            .collect()
    }
}

/// What the agent must reach.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Goal {
    /// R2R: stop within 3 m (shortest path) of the final viewpoint of the expert path.
    Viewpoint,
    /// REVERIE: stop where the target object is visible, and pick it.
    Object { object: usize, obj_id: String },
}

impl Goal {
    /// The success rule in words, as the person labelling is told it
    /// ([`crate::metrics::score_episode`] is the rule itself).
    pub fn rule(&self) -> &'static str {
        match self {
            Goal::Viewpoint => {
                "success = the agent stops within 3 m (walking) of where the instruction ends"
            }
            // The truth also needs the object grounded (`Verdict::of`: success and RGS).
            Goal::Object { .. } => {
                "success = it stops where the object named is in view and points at that object (its box is outlined)"
            }
        }
    }
}

/// How an episode that ran out of steps counts, in words ([`crate::metrics::score_episode`]
/// scores every walk where it ended, stopped or not, as R2R's and REVERIE's evaluation
/// scripts score a trajectory's last viewpoint).
pub const STEP_LIMIT_RULE: &str = "out of steps: judged where it ended";

/// How an instruction is phrased.
#[derive(Debug, Copy, Clone, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum InstructionStyle {
    /// REVERIE-like: names the place and the object ("Go to the bathroom and clean the mirror").
    GoalOriented,
    /// R2R-like: describes the route ("Walk past the sofa, turn left, stop at the door").
    StepByStep,
}

/// One expert path with its instructions: an R2R or REVERIE record.
#[derive(Debug, Clone, PartialEq)]
pub struct Episode {
    /// Prefix of the instruction ids: R2R's `path_id`, REVERIE's `id` (`<path_id>_<objId>`).
    pub id: String,
    pub path_id: String,
    pub scene: usize,
    pub scan: String,
    /// Expert path, start to goal.
    pub path: Vec<Vp>,
    /// Start heading in radians (Matterport convention: from +y, clockwise positive).
    pub heading: f64,
    pub instructions: Vec<String>,
    pub style: InstructionStyle,
    pub goal: Goal,
}

impl Episode {
    pub fn start(&self) -> Vp {
        self.path[0]
    }
    pub fn goal_viewpoint(&self) -> Vp {
        self.path[self.path.len() - 1]
    }
    pub fn instr_id(&self, k: usize) -> String {
        format!("{}_{}", self.id, k)
    }
}

/// One instruction of one episode: the unit the online stream is made of.
#[derive(Debug, Copy, Clone, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct TaskRef {
    pub episode: usize,
    pub instruction: usize,
}

/// Scenes plus the episodes of each split.
#[derive(Debug, Clone)]
pub struct World {
    /// The spec the world was built from (`synth:7`).
    pub name: String,
    pub scenes: Vec<Scene>,
    /// Scenes (by index) that belong to each split's houses.
    pub split_scenes: [Vec<usize>; 3],
    /// Episodes per split, indexed like [`Split::ALL`].
    pub episodes: [Vec<Episode>; 3],
    pub lexicon: Lexicon,
    /// The real panoramas of a real-scan world given `|images=DIR`: pictures for a person,
    /// never an input of the policy (so a world with them trains and acts as one without).
    pub images: Option<std::sync::Arc<skybox::Skyboxes>>,
    /// Episode id → (split, episode index), for instruction-id lookups.
    episode_index: BTreeMap<String, (Split, usize)>,
}

impl World {
    pub fn new(
        name: String,
        scenes: Vec<Scene>,
        split_scenes: [Vec<usize>; 3],
        episodes: [Vec<Episode>; 3],
        lexicon: Lexicon,
    ) -> Self {
        let episode_index = Split::ALL
            .iter()
            .flat_map(|&split| {
                episodes[split as usize]
                    .iter()
                    .enumerate()
                    .map(move |(i, e)| (e.id.clone(), (split, i)))
            })
            .collect();
        World {
            name,
            scenes,
            split_scenes,
            episodes,
            lexicon,
            images: None,
            episode_index,
        }
    }

    /// The skybox of viewpoint `vp` of `scene`, decoded, when the world has images and
    /// the viewpoint's files read (else `None`, and the panorama draws what it draws without).
    pub fn skybox(&self, scene: &Scene, vp: Vp) -> Option<std::sync::Arc<skybox::CubeMap>> {
        self.images.as_ref()?.cube(scene, vp)
    }

    /// Builds a world from a spec: `synth`, `synth:SEED`, or `synth:SEED:SHIFTS` where
    /// SHIFTS is `all` (the default), `none`, or a `+`-joined subset of `appearance`,
    /// `language` and `layout` (the named shifts of [`synth::DomainShift`]; the others off);
    /// or real scans, `r2r:DIR` / `reverie:DIR` with optional `|connectivity=PATH` and
    /// `|bbox=PATH` (see [`matterport::parse_location`]).
    pub fn from_spec(spec: &str) -> Result<World, WorldError> {
        let parsed = spec::WorldSpec::parse(spec)?;
        parsed.build(&parsed.canonical())
    }

    /// [`World::from_spec`], shared: every caller naming the same spec while one still holds
    /// it gets the same world (a server with fifty sessions on one world builds and holds it
    /// once). Worlds are pure functions of their spec (and, for real scans, of files read
    /// once), so sharing cannot change what anyone sees.
    pub fn shared(spec: &str) -> Result<std::sync::Arc<World>, WorldError> {
        use std::sync::{Arc, Mutex, Weak};
        static CACHE: Mutex<BTreeMap<String, Weak<World>>> = Mutex::new(BTreeMap::new());
        // Held while building, so concurrent callers of one spec build it once.
        // Keyed by the canonical spelling: `synth:07` is `synth:7`'s world.
        let key = spec::canonical(spec);
        let mut cache = CACHE.lock().unwrap_or_else(|p| p.into_inner());
        if let Some(w) = cache.get(&key).and_then(Weak::upgrade) {
            return Ok(w);
        }
        cache.retain(|_, w| w.strong_count() > 0);
        let world = Arc::new(World::from_spec(spec)?);
        cache.insert(key, Arc::downgrade(&world));
        Ok(world)
    }

    fn split_index(split: Split) -> usize {
        split as usize
    }

    /// Episode `task.episode` of `split`, with the scene it happens in: the one lookup every
    /// rollout, score and view goes through.
    ///
    /// # Panics
    /// If `task` is not one of `split`'s (tasks come from [`World::tasks`]).
    #[track_caller]
    pub fn episode(&self, split: Split, task: TaskRef) -> (&Episode, &Scene) {
        let ep = &self.episodes(split)[task.episode];
        (ep, &self.scenes[ep.scene])
    }

    pub fn episodes(&self, split: Split) -> &[Episode] {
        &self.episodes[Self::split_index(split)]
    }

    pub fn scenes_of(&self, split: Split) -> impl Iterator<Item = &Scene> + '_ {
        self.split_scenes[Self::split_index(split)]
            .iter()
            .map(|&i| &self.scenes[i])
    }

    pub fn scene(&self, id: &str) -> Result<&Scene, WorldError> {
        self.scenes
            .iter()
            .find(|s| s.id == id)
            .ok_or_else(|| WorldError::UnknownScene(id.to_string()))
    }

    /// Every instruction of the split, in file order: the online stream before any shuffle.
    pub fn tasks(&self, split: Split) -> Vec<TaskRef> {
        self.episodes(split)
            .iter()
            .enumerate()
            .flat_map(|(e, ep)| {
                (0..ep.instructions.len()).map(move |k| TaskRef {
                    episode: e,
                    instruction: k,
                })
            })
            .collect()
    }

    /// Finds an instruction by its id (`<episode id>_<k>`) in any split.
    pub fn find_task(&self, instr_id: &str) -> Result<(Split, TaskRef), WorldError> {
        let unknown = || WorldError::UnknownEpisode(instr_id.to_string());
        let (prefix, k) = instr_id.rsplit_once('_').ok_or_else(unknown)?;
        let k: usize = k.parse().map_err(|_| unknown())?;
        let &(split, episode) = self.episode_index.get(prefix).ok_or_else(unknown)?;
        if k >= self.episodes(split)[episode].instructions.len() {
            return Err(unknown());
        }
        Ok((
            split,
            TaskRef {
                episode,
                instruction: k,
            },
        ))
    }

    /// The word types used by a split's instructions.
    pub fn vocabulary(&self, split: Split) -> BTreeSet<String> {
        self.episodes(split)
            .iter()
            .flat_map(|e| e.instructions.iter())
            .flat_map(|s| tokenize(s))
            .collect()
    }
}

/// Lower-cased word tokens of an instruction; punctuation separates tokens and is dropped.
pub fn tokenize(text: &str) -> Vec<String> {
    text.split(|c: char| !c.is_alphanumeric() && c != '\'')
        .filter(|w| !w.is_empty())
        .map(|w| w.to_lowercase())
        .collect()
}

/// Matterport heading from `a` to `b`: from +y, clockwise (towards +x) positive.
pub fn heading_between(a: [f64; 3], b: [f64; 3]) -> f64 {
    (b[0] - a[0]).atan2(b[1] - a[1])
}

/// Matterport elevation from `a` to `b`.
pub fn elevation_between(a: [f64; 3], b: [f64; 3]) -> f64 {
    let horizontal = ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt();
    (b[2] - a[2]).atan2(horizontal)
}

/// Wraps an angle to (-π, π].
pub fn wrap_angle(a: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    let mut x = a.rem_euclid(TAU);
    if x > PI {
        x -= TAU;
    }
    x
}

/// The discretised view containing a direction: heading bin `round(h / 30°) mod 12`, elevation
/// row 0/1/2 for down/level/up with boundaries at ±15°; index `12 * row + bin`.
pub fn view_index(heading: f64, elevation: f64) -> u8 {
    let step = 30f64.to_radians();
    let bin = ((heading.rem_euclid(std::f64::consts::TAU) / step).round() as i64).rem_euclid(12);
    let limit = 15f64.to_radians();
    let row = if elevation < -limit {
        0
    } else if elevation > limit {
        2
    } else {
        1
    };
    (12 * row + bin) as u8
}

/// Heading and elevation (radians) at the centre of view `view`.
pub fn view_direction(view: u8) -> (f64, f64) {
    let bin = (view % 12) as f64;
    let row = (view / 12) as f64;
    ((bin * 30.0).to_radians(), ((row - 1.0) * 30.0).to_radians())
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    #[test]
    fn split_names_round_trip_and_accept_r2r_spelling() {
        for s in Split::ALL {
            assert_eq!(s.name().parse::<Split>().unwrap(), s);
        }
        assert_eq!("val_unseen".parse::<Split>().unwrap(), Split::ValUnseen);
        assert!("test".parse::<Split>().is_err());
    }

    #[test]
    fn matterport_angle_conventions() {
        let o = [0.0, 0.0, 0.0];
        assert!((heading_between(o, [0.0, 1.0, 0.0])).abs() < 1e-12);
        assert!((heading_between(o, [1.0, 0.0, 0.0]) - PI / 2.0).abs() < 1e-12);
        assert!((elevation_between(o, [1.0, 0.0, 1.0]) - PI / 4.0).abs() < 1e-12);
        assert_eq!(view_index(0.0, 0.0), 12);
        assert_eq!(view_index(PI / 2.0, 0.0), 15);
        assert_eq!(view_index(-0.1, -0.5), 0);
        assert_eq!(view_index(2.0 * PI - 0.01, 0.6), 24);
        assert_eq!(view_index(29f64.to_radians(), 0.0), 13);
        assert!((wrap_angle(3.0 * PI / 2.0) + PI / 2.0).abs() < 1e-12);
        assert!((wrap_angle(PI) - PI).abs() < 1e-12);
        assert!((wrap_angle(-PI) - PI).abs() < 1e-12);
        for v in 0..36u8 {
            let (h, e) = view_direction(v);
            assert_eq!(view_index(h, e), v);
        }
    }

    #[test]
    fn tokenize_lowercases_and_drops_punctuation() {
        assert_eq!(
            tokenize("Go to the Bathroom, then stop."),
            vec!["go", "to", "the", "bathroom", "then", "stop"]
        );
    }
}
