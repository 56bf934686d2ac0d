//! The navigation simulator: a discretised Matterport-style agent moving over a scene's graph.
//!
//! At a viewpoint the agent sees a 36-view panorama (the objects visible in each view, with
//! boxes) and the navigable candidates, each with its heading and elevation relative to the
//! agent, its distance and the view it falls in. It moves to a candidate or stops; the
//! episode also ends when the step cap is reached (R2R's 15 actions by default). After a move
//! the agent faces the direction it moved in, at level elevation, as the R2R agents do.
//!
//! What the simulator exposes is what a camera at the current viewpoint could see: nothing
//! about the goal and no global map.

use serde::{Deserialize, Serialize};

use crate::world::{
    BBox, NUM_VIEWS, Scene, Vp, elevation_between, heading_between, view_index, wrap_angle,
};

/// Default maximum number of moves in an episode.
pub const DEFAULT_STEP_CAP: usize = 15;

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SimError {
    #[error("the episode is over; no further action is accepted")]
    EpisodeOver,
    #[error("candidate {index} does not exist here (there are {count})")]
    NoSuchCandidate { index: usize, count: usize },
    #[error("start viewpoint {0} is out of range")]
    BadStart(usize),
}

/// A navigable neighbour as seen from the agent's pose.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Candidate {
    pub viewpoint: Vp,
    /// Absolute heading of the direction (Matterport convention).
    pub heading: f64,
    /// Heading relative to the agent, in (-π, π].
    pub rel_heading: f64,
    pub rel_elevation: f64,
    pub distance: f64,
    /// Discretised view the direction falls in.
    pub view: u8,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct NavState {
    pub viewpoint: Vp,
    pub heading: f64,
    pub elevation: f64,
    /// Moves made so far.
    pub step: usize,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Action {
    /// Move to the candidate with this index in [`Sim::candidates`].
    Move(usize),
    Stop,
}

/// One trajectory point in the R2R results format: `[viewpoint, heading, elevation]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrajectoryPoint(pub String, pub f64, pub f64);

/// A finished (or running) trajectory, serialised exactly as an R2R results entry.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Trajectory {
    pub instr_id: String,
    pub trajectory: Vec<TrajectoryPoint>,
}

impl Trajectory {
    /// Viewpoint indices of the trajectory in `scene`, or the first unknown id.
    pub fn viewpoints(&self, scene: &Scene) -> Result<Vec<Vp>, String> {
        self.trajectory
            .iter()
            .map(|p| scene.viewpoint_index(&p.0).ok_or_else(|| p.0.clone()))
            .collect()
    }
}

/// Objects visible in one view from the current viewpoint.
#[derive(Debug, Clone, PartialEq, Default, Serialize)]
pub struct ViewObservation {
    /// `(object index, box)` for every object seen in this view.
    pub objects: Vec<(usize, BBox)>,
}

/// Everything the agent perceives at one viewpoint.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Panorama {
    pub viewpoint: Vp,
    pub heading: f64,
    /// Indexed by Matterport view index 0–35.
    pub views: Vec<ViewObservation>,
    pub candidates: Vec<Candidate>,
}

/// Candidates from `vp` for an agent facing `heading`, in graph (neighbour index) order.
pub fn candidates_at(scene: &Scene, vp: Vp, heading: f64) -> Vec<Candidate> {
    let here = scene.graph.position(vp);
    scene
        .graph
        .neighbours(vp)
        .iter()
        .map(|&(nb, distance)| {
            let there = scene.graph.position(nb);
            let h = heading_between(here, there);
            let e = elevation_between(here, there);
            Candidate {
                viewpoint: nb,
                heading: h,
                rel_heading: wrap_angle(h - heading),
                rel_elevation: e,
                distance,
                view: view_index(h, e),
            }
        })
        .collect()
}

/// The panorama at `vp` for an agent facing `heading`.
pub fn observe(scene: &Scene, vp: Vp, heading: f64) -> Panorama {
    let mut views = vec![ViewObservation::default(); NUM_VIEWS];
    for s in &scene.sightings[vp] {
        for vb in &s.views {
            views[vb.view as usize].objects.push((s.object, vb.bbox));
        }
    }
    Panorama {
        viewpoint: vp,
        heading,
        views,
        candidates: candidates_at(scene, vp, heading),
    }
}

/// A running episode.
#[derive(Debug, Clone)]
pub struct Sim<'s> {
    scene: &'s Scene,
    state: NavState,
    step_cap: usize,
    candidates: Vec<Candidate>,
    path: Vec<Vp>,
    points: Vec<TrajectoryPoint>,
    done: bool,
}

impl<'s> Sim<'s> {
    pub fn new(
        scene: &'s Scene,
        start: Vp,
        heading: f64,
        step_cap: usize,
    ) -> Result<Self, SimError> {
        if start >= scene.viewpoints.len() {
            return Err(SimError::BadStart(start));
        }
        let heading = heading.rem_euclid(std::f64::consts::TAU);
        Ok(Sim {
            scene,
            state: NavState {
                viewpoint: start,
                heading,
                elevation: 0.0,
                step: 0,
            },
            step_cap,
            candidates: candidates_at(scene, start, heading),
            path: vec![start],
            points: vec![TrajectoryPoint(
                scene.viewpoints[start].id.clone(),
                heading,
                0.0,
            )],
            done: step_cap == 0,
        })
    }

    pub fn scene(&self) -> &'s Scene {
        self.scene
    }

    pub fn state(&self) -> NavState {
        self.state
    }

    pub fn candidates(&self) -> &[Candidate] {
        &self.candidates
    }

    pub fn observe(&self) -> Panorama {
        observe(self.scene, self.state.viewpoint, self.state.heading)
    }

    pub fn is_done(&self) -> bool {
        self.done
    }

    /// Viewpoints visited, start first.
    pub fn path(&self) -> &[Vp] {
        &self.path
    }

    pub fn step(&mut self, action: Action) -> Result<(), SimError> {
        if self.done {
            return Err(SimError::EpisodeOver);
        }
        match action {
            Action::Stop => self.done = true,
            Action::Move(index) => {
                let c = self
                    .candidates
                    .get(index)
                    .ok_or(SimError::NoSuchCandidate {
                        index,
                        count: self.candidates.len(),
                    })?
                    .clone();
                let heading = c.heading.rem_euclid(std::f64::consts::TAU);
                self.state = NavState {
                    viewpoint: c.viewpoint,
                    heading,
                    elevation: 0.0,
                    step: self.state.step + 1,
                };
                self.path.push(c.viewpoint);
                self.points.push(TrajectoryPoint(
                    self.scene.viewpoints[c.viewpoint].id.clone(),
                    heading,
                    0.0,
                ));
                self.candidates = candidates_at(self.scene, c.viewpoint, heading);
                if self.state.step >= self.step_cap {
                    self.done = true;
                }
            }
        }
        Ok(())
    }

    pub fn trajectory(&self, instr_id: &str) -> Trajectory {
        Trajectory {
            instr_id: instr_id.to_string(),
            trajectory: self.points.clone(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::world::World;

    fn scene() -> Scene {
        World::from_spec("synth:3").unwrap().scenes.swap_remove(0)
    }

    #[test]
    fn moving_faces_the_direction_of_travel_and_records_the_trajectory() {
        let s = scene();
        let mut sim = Sim::new(&s, 0, 0.0, DEFAULT_STEP_CAP).unwrap();
        let c = sim.candidates()[0].clone();
        assert_eq!(c.view, view_index(c.heading, c.rel_elevation));
        sim.step(Action::Move(0)).unwrap();
        assert_eq!(sim.state().viewpoint, c.viewpoint);
        assert!((sim.state().heading - c.heading.rem_euclid(std::f64::consts::TAU)).abs() < 1e-12);
        // Straight back is now behind the agent.
        let back = sim.candidates().iter().find(|b| b.viewpoint == 0).unwrap();
        assert!(back.rel_heading.abs() > 3.0);
        sim.step(Action::Stop).unwrap();
        assert!(sim.is_done());
        assert_eq!(sim.step(Action::Stop), Err(SimError::EpisodeOver));
        let json = serde_json::to_value(sim.trajectory("7_1")).unwrap();
        assert_eq!(json["instr_id"], "7_1");
        assert_eq!(json["trajectory"][0][0], s.viewpoints[0].id.as_str());
        assert_eq!(json["trajectory"].as_array().unwrap().len(), 2);
    }

    #[test]
    fn the_step_cap_ends_the_episode_and_bad_actions_are_refused() {
        let s = scene();
        let mut sim = Sim::new(&s, 0, 0.0, 3).unwrap();
        let n = sim.candidates().len();
        assert_eq!(
            sim.step(Action::Move(n)),
            Err(SimError::NoSuchCandidate { index: n, count: n })
        );
        for _ in 0..3 {
            sim.step(Action::Move(0)).unwrap();
        }
        assert!(sim.is_done());
        assert_eq!(sim.path().len(), 4);
        assert_eq!(sim.step(Action::Move(0)), Err(SimError::EpisodeOver));
        assert!(Sim::new(&s, s.viewpoints.len(), 0.0, 3).is_err());
    }

    #[test]
    fn the_panorama_lists_each_sighting_in_each_of_its_views() {
        let s = scene();
        let vp = (0..s.viewpoints.len())
            .find(|&v| !s.sightings[v].is_empty())
            .unwrap();
        let pano = observe(&s, vp, 1.0);
        let listed: usize = pano.views.iter().map(|v| v.objects.len()).sum();
        let expected: usize = s.sightings[vp].iter().map(|x| x.views.len()).sum();
        assert_eq!(listed, expected);
        assert_eq!(pano.views.len(), NUM_VIEWS);
    }
}
