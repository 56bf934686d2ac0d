//! Sampling the episodes of a house: paths, goals and their instructions.

use super::*;

pub(super) struct EpisodeSampler<'a> {
    pub(super) scene: &'a Scene,
    pub(super) scene_index: usize,
    pub(super) layout: &'a Layout,
    pub(super) object_goal_fraction: f64,
    pub(super) instructions: usize,
    pub(super) domain: Domain,
    pub(super) lang: &'a LanguageShift,
}

impl EpisodeSampler<'_> {
    pub(super) fn sample(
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
