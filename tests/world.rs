//! Synthetic worlds: determinism, graph invariants, expert paths, the domain shift, and the
//! reference agents' scores.

use std::sync::OnceLock;

use feedtta::metrics::{score_episode, summarize};
use feedtta::sim::{Action, DEFAULT_STEP_CAP, Sim};
use feedtta::world::lexicon::SHIFT_SYNONYMS;
use feedtta::world::{Goal, Split, World};

fn world() -> &'static World {
    static W: OnceLock<World> = OnceLock::new();
    W.get_or_init(|| World::from_spec("synth:7").expect("synth:7 builds"))
}

#[test]
fn same_seed_gives_identical_worlds_and_other_seeds_differ() {
    let a = World::from_spec("synth:7").unwrap();
    let b = World::from_spec("synth:7").unwrap();
    // Debug prints every f64 in its shortest round-trip form (and the world holds no hash
    // map), so equal text means equal bits. Compare digests to keep failures readable.
    let digest = |w: &World| {
        let text = format!("{w:?}");
        text.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
            (h ^ b as u64).wrapping_mul(0x0100_0000_01b3)
        })
    };
    assert_eq!(digest(&a), digest(&b));
    let c = World::from_spec("synth:8").unwrap();
    assert_ne!(digest(&a), digest(&c));
}

#[test]
fn graphs_are_connected_symmetric_and_spaced_like_matterport() {
    for scene in &world().scenes {
        let g = &scene.graph;
        assert!(g.is_connected(), "{} is not connected", scene.id);
        for a in 0..g.len() {
            for &(b, w) in g.neighbours(a) {
                assert!(g.has_edge(b, a), "{}: edge {a}-{b} one-way", scene.id);
                assert!(
                    (1.5..=3.0).contains(&w),
                    "{}: edge {a}-{b} is {w} m",
                    scene.id
                );
            }
            for b in 0..g.len() {
                assert_eq!(g.distance(a, b), g.distance(b, a));
            }
        }
        let rooms = scene
            .regions
            .iter()
            .filter(|r| r.kind != "hallway" && r.kind != "stairs")
            .count();
        assert!((4..=20).contains(&rooms), "{} has {rooms} rooms", scene.id);
        assert!((1..=3).contains(&scene.num_floors()));
    }
}

#[test]
fn expert_paths_are_shortest_paths_that_reach_the_goal() {
    let w = world();
    for split in Split::ALL {
        for ep in w.episodes(split) {
            let scene = &w.scenes[ep.scene];
            let len = scene
                .graph
                .path_length(&ep.path)
                .expect("consecutive viewpoints adjacent");
            let sp = scene.graph.distance(ep.start(), ep.goal_viewpoint());
            assert!(
                (len - sp).abs() < 1e-9,
                "{}: path {len} vs shortest {sp}",
                ep.id
            );
            assert!(ep.path.len() - 1 < DEFAULT_STEP_CAP);
            if let Goal::Object { object, obj_id } = &ep.goal {
                assert_eq!(&scene.objects[*object].id, obj_id);
                assert!(
                    scene
                        .viewpoints_seeing(*object)
                        .contains(&ep.goal_viewpoint()),
                    "{}: target not visible at the goal",
                    ep.id
                );
            }
        }
    }
}

/// Plays a sequence of viewpoints through the simulator's candidates, then stops.
fn follow(
    scene: &feedtta::world::Scene,
    start: usize,
    heading: f64,
    route: &[usize],
) -> Vec<usize> {
    let mut sim = Sim::new(scene, start, heading, DEFAULT_STEP_CAP).unwrap();
    for &next in route {
        let i = sim
            .candidates()
            .iter()
            .position(|c| c.viewpoint == next)
            .expect("next viewpoint is a candidate");
        sim.step(Action::Move(i)).unwrap();
    }
    if !sim.is_done() {
        sim.step(Action::Stop).unwrap();
    }
    assert!(sim.is_done());
    sim.path().to_vec()
}

#[test]
fn shortest_path_agent_scores_100_and_stop_at_start_scores_0() {
    let w = world();
    for split in [Split::ValSeen, Split::ValUnseen] {
        let mut expert = Vec::new();
        let mut idle = Vec::new();
        for ep in w.episodes(split) {
            let scene = &w.scenes[ep.scene];
            let target = match ep.goal {
                Goal::Object { object, .. } => Some(object),
                Goal::Viewpoint => None,
            };
            let path = follow(scene, ep.start(), ep.heading, &ep.path[1..]);
            expert.push(score_episode(scene, ep, &path, target));
            let stay = follow(scene, ep.start(), ep.heading, &[]);
            idle.push(score_episode(scene, ep, &stay, None));
        }
        let m = summarize(&expert);
        assert_eq!(m.sr, 100.0, "{split}");
        assert!((m.spl - 100.0).abs() < 1e-9, "{split}: SPL {}", m.spl);
        assert_eq!(m.osr, 100.0);
        assert_eq!(m.rgs, Some(100.0));
        assert_eq!(m.ne, 0.0);
        let idle = summarize(&idle);
        assert!(idle.sr < 1.0, "{split}: stop-at-start SR {}", idle.sr);
        assert_eq!(idle.tl, 0.0);
        assert_eq!(idle.rgs, Some(0.0));
    }
}

#[test]
fn val_unseen_is_shifted_in_language_layout_and_appearance() {
    let w = world();
    let train = w.vocabulary(Split::Train);
    let unseen = w.vocabulary(Split::ValUnseen);
    let fresh: Vec<_> = unseen.difference(&train).collect();
    assert!(!fresh.is_empty(), "val-unseen has words absent from train");
    // No shift synonym leaks into training instructions; many reach val-unseen.
    let mut used = 0;
    for (_, syns) in SHIFT_SYNONYMS {
        for s in *syns {
            assert!(!train.contains(*s), "{s} occurs in train");
            used += usize::from(unseen.contains(*s));
        }
    }
    assert!(used > 20, "only {used} synonyms used");
    assert!(w.vocabulary(Split::ValSeen).is_subset(&train));
    // Larger houses and longer paths.
    let mean = |split: Split, f: &dyn Fn(&feedtta::world::Scene) -> f64| {
        let s: Vec<f64> = w.scenes_of(split).map(f).collect();
        s.iter().sum::<f64>() / s.len() as f64
    };
    let vps = |s: &feedtta::world::Scene| s.viewpoints.len() as f64;
    assert!(mean(Split::ValUnseen, &vps) > 1.2 * mean(Split::Train, &vps));
    let moves = |split: Split| {
        let e = w.episodes(split);
        e.iter().map(|e| e.path.len() as f64).sum::<f64>() / e.len() as f64
    };
    assert!(moves(Split::ValUnseen) > moves(Split::Train) + 0.5);
    // Dimmer, bluer-starved light.
    let blue = |s: &feedtta::world::Scene| s.lighting.gain[2] as f64;
    assert!(mean(Split::ValUnseen, &blue) < 0.8 * mean(Split::Train, &blue));
    // A long enough online stream.
    assert!(w.tasks(Split::ValUnseen).len() >= 2000);
}

#[test]
fn tasks_are_found_by_instruction_id() {
    let w = world();
    let ep = &w.episodes(Split::ValUnseen)[3];
    let (split, t) = w.find_task(&ep.instr_id(2)).unwrap();
    assert_eq!(split, Split::ValUnseen);
    assert_eq!(&w.episodes(split)[t.episode].id, &ep.id);
    assert_eq!(t.instruction, 2);
    assert!(w.find_task("nope_0").is_err());
    assert!(w.find_task(&ep.instr_id(9)).is_err());
}

#[test]
fn shift_lists_switch_the_named_shifts_off() {
    let none = World::from_spec("synth:7:none").unwrap();
    // Without the language shift, val-unseen speaks the training language.
    assert!(
        none.vocabulary(Split::ValUnseen)
            .is_subset(&none.vocabulary(Split::Train))
    );
    // Without the appearance shift, new houses are lit like training houses.
    let blue = |w: &World, s: Split| {
        let v: Vec<f64> = w.scenes_of(s).map(|x| x.lighting.gain[2] as f64).collect();
        v.iter().sum::<f64>() / v.len() as f64
    };
    assert!((blue(&none, Split::ValUnseen) - blue(&none, Split::Train)).abs() < 0.05);
    let language = World::from_spec("synth:7:language").unwrap();
    assert!(
        !language
            .vocabulary(Split::ValUnseen)
            .is_subset(&language.vocabulary(Split::Train))
    );
    // The training houses are the same whatever the shift list.
    assert_eq!(
        format!("{:?}", none.scenes[0]),
        format!("{:?}", world().scenes[0])
    );
    assert!(World::from_spec("synth:7:weather").is_err());
    assert!(World::from_spec("synth:7:all:extra").is_err());
}
