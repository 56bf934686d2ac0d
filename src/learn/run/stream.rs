//! The stream a run or a session walks: its episodes in the order appendix D names
//! ([`Order`]), and the held-out episodes scored beside it, all drawn from the run's seed.

use rand::seq::SliceRandom;
use serde::{Deserialize, Serialize};

use crate::learn::core::seeds::rng;
use crate::world::{Split, TaskRef, World};

/// How the stream is ordered (appendix D).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Order {
    /// All episodes shuffled regardless of scene (the paper's main setting).
    General,
    /// Scenes one after another in a shuffled order, each scene's episodes in file order.
    Continual,
    /// Each scene adapted on its own from the base policy, its episodes shuffled.
    PerScene,
}

impl std::str::FromStr for Order {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "general" => Ok(Order::General),
            "continual" => Ok(Order::Continual),
            "per-scene" => Ok(Order::PerScene),
            _ => Err(format!(
                "unknown order `{s}` (expected general, continual or per-scene)"
            )),
        }
    }
}

/// The stream and the held-out set, per segment (one segment unless per-scene).
#[derive(Debug, Clone, PartialEq)]
pub struct StreamPlan {
    pub segments: Vec<(Vec<TaskRef>, Vec<TaskRef>)>,
}

pub fn plan_stream(
    world: &World,
    split: Split,
    order: Order,
    seed: u64,
    heldout_fraction: f64,
    episodes: Option<usize>,
) -> StreamPlan {
    let eps = world.episodes(split);
    let mut paths: Vec<usize> = (0..eps.len()).collect();
    paths.shuffle(&mut rng(seed, 1));
    let n_held = ((eps.len() as f64) * heldout_fraction).round() as usize;
    let mut held = vec![false; eps.len()];
    for &p in &paths[..n_held.min(paths.len())] {
        held[p] = true;
    }
    let tasks = world.tasks(split);
    let (mut stream, heldout): (Vec<TaskRef>, Vec<TaskRef>) =
        tasks.into_iter().partition(|t| !held[t.episode]);
    let scene_of = |t: &TaskRef| eps[t.episode].scene;
    let mut order_rng = rng(seed, 2);
    match order {
        Order::General => {
            stream.shuffle(&mut order_rng);
            if let Some(n) = episodes {
                stream.truncate(n);
            }
            StreamPlan {
                segments: vec![(stream, heldout)],
            }
        }
        Order::Continual | Order::PerScene => {
            let mut scenes: Vec<usize> = world.split_scenes[split as usize].clone();
            scenes.shuffle(&mut order_rng);
            let mut segments = Vec::new();
            for s in scenes {
                let mut seg: Vec<TaskRef> = stream
                    .iter()
                    .copied()
                    .filter(|t| scene_of(t) == s)
                    .collect();
                if order == Order::PerScene {
                    seg.shuffle(&mut order_rng);
                }
                let held: Vec<TaskRef> = heldout
                    .iter()
                    .copied()
                    .filter(|t| scene_of(t) == s)
                    .collect();
                segments.push((seg, held));
            }
            let mut left = episodes.unwrap_or(usize::MAX);
            for (seg, _) in &mut segments {
                seg.truncate(left);
                left -= seg.len();
            }
            if order == Order::Continual {
                let all: Vec<TaskRef> = segments
                    .iter()
                    .flat_map(|(s, _)| s.iter().copied())
                    .collect();
                let held: Vec<TaskRef> = segments
                    .iter()
                    .flat_map(|(_, h)| h.iter().copied())
                    .collect();
                segments = vec![(all, held)];
            }
            StreamPlan { segments }
        }
    }
}
