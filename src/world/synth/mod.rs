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

mod catalogue;
mod episodes;
mod house;
mod instructions;

use catalogue::*;
use episodes::*;
use house::*;
use instructions::*;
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

/// The named domain shifts of the unseen houses, in the order
/// [`SynthConfig::with_shifts`] takes them.
pub const SHIFT_NAMES: [&str; 3] = ["appearance", "language", "layout"];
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

    /// Keeps only the shifts that are on, in [`SHIFT_NAMES`]' order (a world spec names
    /// them: `synth:7:appearance+layout`).
    pub fn with_shifts(mut self, [appearance, language, layout]: [bool; 3]) -> Self {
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
        self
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
// Random helpers.

pub(super) fn splitmix(mut x: u64) -> u64 {
    x = x.wrapping_add(0x9e37_79b9_7f4a_7c15);
    x = (x ^ (x >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    x = (x ^ (x >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    x ^ (x >> 31)
}

/// An RNG for one purpose of one house, independent of every other draw.
pub(super) fn rng_for(seed: u64, parts: &[u64]) -> ChaCha8Rng {
    let mut h = splitmix(seed);
    for &p in parts {
        h = splitmix(h ^ p);
    }
    ChaCha8Rng::seed_from_u64(h)
}

pub(super) fn weighted<'a, T>(rng: &mut ChaCha8Rng, items: &'a [(T, f64)]) -> &'a T {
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

pub(super) fn uniform(rng: &mut ChaCha8Rng, lo: f64, hi: f64) -> f64 {
    lo + (hi - lo) * rng.random::<f64>()
}

pub(super) fn jitter_rgb(rng: &mut ChaCha8Rng, rgb: [u8; 3], amplitude: f64) -> [u8; 3] {
    std::array::from_fn(|c| {
        (rgb[c] as f64 + uniform(rng, -amplitude, amplitude))
            .round()
            .clamp(0.0, 255.0) as u8
    })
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
