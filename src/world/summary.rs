//! What `feedtta world` prints of a split: scenes, viewpoints, episodes, path lengths,
//! vocabulary and its overlap with train.

use serde::Serialize;

use super::{InstructionStyle, Split, World};

#[derive(Debug, Serialize)]
pub struct WorldSummary {
    pub world: String,
    pub split: Split,
    pub scenes: usize,
    pub viewpoints: usize,
    pub edges: usize,
    pub floors_mean: f64,
    pub rooms_mean: f64,
    pub objects: usize,
    pub paths: usize,
    pub instructions: usize,
    pub goal_oriented_paths: usize,
    pub step_by_step_paths: usize,
    pub mean_path_length_m: f64,
    pub mean_path_moves: f64,
    pub vocabulary_size: usize,
    /// Percentage of this split's word types that also occur in train instructions.
    pub vocabulary_overlap_with_train: f64,
    pub words_absent_from_train: Vec<String>,
}

pub fn summarize_world(world: &World, split: Split) -> WorldSummary {
    let scenes: Vec<_> = world.scenes_of(split).collect();
    let episodes = world.episodes(split);
    let n_eps = episodes.len().max(1) as f64;
    let vocab = world.vocabulary(split);
    let train = world.vocabulary(Split::Train);
    let absent: Vec<String> = vocab.difference(&train).cloned().collect();
    let rooms = |s: &&crate::world::Scene| {
        s.regions
            .iter()
            .filter(|r| r.kind != "hallway" && r.kind != "stairs")
            .count()
    };
    WorldSummary {
        world: world.name.clone(),
        split,
        scenes: scenes.len(),
        viewpoints: scenes.iter().map(|s| s.viewpoints.len()).sum(),
        edges: scenes.iter().map(|s| s.graph.num_edges()).sum(),
        floors_mean: scenes.iter().map(|s| s.num_floors() as f64).sum::<f64>()
            / scenes.len().max(1) as f64,
        rooms_mean: scenes.iter().map(|s| rooms(s) as f64).sum::<f64>()
            / scenes.len().max(1) as f64,
        objects: scenes.iter().map(|s| s.objects.len()).sum(),
        paths: episodes.len(),
        instructions: episodes.iter().map(|e| e.instructions.len()).sum(),
        goal_oriented_paths: episodes
            .iter()
            .filter(|e| e.style == InstructionStyle::GoalOriented)
            .count(),
        step_by_step_paths: episodes
            .iter()
            .filter(|e| e.style == InstructionStyle::StepByStep)
            .count(),
        mean_path_length_m: episodes
            .iter()
            .map(|e| {
                world.scenes[e.scene]
                    .graph
                    .distance(e.start(), e.goal_viewpoint())
            })
            .sum::<f64>()
            / n_eps,
        mean_path_moves: episodes
            .iter()
            .map(|e| (e.path.len() - 1) as f64)
            .sum::<f64>()
            / n_eps,
        vocabulary_size: vocab.len(),
        vocabulary_overlap_with_train: if vocab.is_empty() {
            100.0
        } else {
            100.0 * (vocab.len() - absent.len()) as f64 / vocab.len() as f64
        },
        words_absent_from_train: absent,
    }
}
