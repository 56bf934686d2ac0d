//! The house as a map (issue 34): it never crosses houses and holds no edge that was not
//! walked, its state round-trips (undo, checkpoints, reopen), held-out scoring reads it
//! without writing, a place the agent saw the named object at shapes a later rollout and
//! says so, and a run with it is deterministic while `--map off` writes nothing of it.

use feedtta::learn::adapt::{AdaptConfig, Order, run_adapt};
use feedtta::learn::memory::Map;
use feedtta::learn::online::{Label, Lesson, Online};
use feedtta::learn::pretrain::{PretrainConfig, pretrain};
use feedtta::learn::{LearnerConfig, LearnerSettings, LearnerState};
use feedtta::oracle::{Feedback, OracleSpec, Verdict};
use feedtta::policy::agent::{Agent, RolloutMode};
use feedtta::policy::recall::Recall;
use feedtta::policy::{Model, ModelConfig, PolicyKind};
use feedtta::sim::DEFAULT_STEP_CAP;
use feedtta::world::synth::{SynthConfig, generate};
use feedtta::world::{InstructionStyle, Split, TaskRef, World};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::sync::OnceLock;

fn world() -> &'static World {
    static W: OnceLock<World> = OnceLock::new();
    W.get_or_init(|| generate("compact", 11, &SynthConfig::compact()).unwrap())
}

fn agent() -> Agent {
    let model = Model::new(ModelConfig {
        hidden: 16,
        kind: PolicyKind::Graph,
        ..ModelConfig::default()
    })
    .unwrap();
    Agent::new(model, world().lexicon.clone(), DEFAULT_STEP_CAP)
}

fn base() -> Vec<f32> {
    static B: OnceLock<Vec<f32>> = OnceLock::new();
    B.get_or_init(|| {
        let config = PretrainConfig {
            epochs: 4,
            ..PretrainConfig::default()
        };
        pretrain(world(), &mut agent(), &config, &mut |_, _, _| true)
            .expect("never stopped")
            .0
    })
    .clone()
}

fn map_on(memory: bool) -> LearnerConfig {
    LearnerSettings {
        map: Some("on".into()),
        memory: memory.then(|| "on".into()),
        ..LearnerSettings::default()
    }
    .config()
    .unwrap()
}

/// A walk of `task`: its start, then along the graph's first neighbours for `hops` moves.
fn walk(task: TaskRef, split: Split, hops: usize) -> Vec<usize> {
    let (ep, scene) = world().episode(split, task);
    let mut path = vec![ep.start()];
    for _ in 0..hops {
        let here = *path.last().unwrap();
        let next = scene
            .graph
            .neighbours(here)
            .iter()
            .map(|e| e.0)
            .find(|v| !path.contains(v))
            .unwrap_or(scene.graph.neighbours(here)[0].0);
        path.push(next);
    }
    path
}

#[test]
fn the_map_holds_walked_edges_only_and_never_crosses_houses() {
    let w = world();
    let split = Split::ValUnseen;
    let tasks = w.tasks(split);
    let house = |t: &TaskRef| w.episode(split, *t).0.scene;
    let goal = |t: &&TaskRef| w.episode(split, **t).0.style == InstructionStyle::GoalOriented;
    let a = *tasks.iter().find(goal).unwrap();
    let b = *tasks
        .iter()
        .filter(goal)
        .find(|t| house(t) != house(&a))
        .unwrap();
    let mut map = Map::default();
    let path = walk(a, split, 3);
    map.record(w, split, a, 0, &path);
    assert_eq!(map.houses(), 1);
    assert_eq!(map.walks(), 1);
    let scene = &w.scenes[house(&a)];
    for p in path.windows(2) {
        assert!(map.has_edge(house(&a), p[0], p[1]), "walked {p:?}");
    }
    // Every edge of the graph at the walked places that was not walked is absent.
    for &v in &path {
        for &(n, _) in scene.graph.neighbours(v) {
            let walked = path
                .windows(2)
                .any(|p| (p[0], p[1]) == (v, n) || (p[1], p[0]) == (v, n));
            assert_eq!(map.has_edge(house(&a), v, n), walked, "{v}-{n}");
        }
    }
    assert_eq!(map.stood(house(&a)).len(), {
        let mut s = path.clone();
        s.sort_unstable();
        s.dedup();
        s.len()
    });
    // Another house reads nothing of it.
    let mut other = Recall::default();
    map.prepare(w);
    map.shape(w, split, b, &mut other);
    assert!(
        other.cues.is_empty() && other.walked.is_empty(),
        "{other:?}"
    );
    assert!(map.stood(house(&b)).is_empty());
    // An instruction naming its goal in the same house gets the walked edges, both ways.
    let mut same = Recall::default();
    map.shape(w, split, a, &mut same);
    assert_eq!(same.walked_from(path[1]).len(), 2);
}

#[test]
fn a_place_the_named_object_was_seen_at_becomes_a_goal_and_says_so() {
    let w = world();
    let split = Split::ValUnseen;
    // A goal instruction whose named object is seen somewhere the agent walked.
    let tasks = w.tasks(split);
    let goal = tasks
        .iter()
        .copied()
        .find(|t| w.episode(split, *t).0.style == InstructionStyle::GoalOriented)
        .unwrap();
    let (ep, _) = w.episode(split, goal);
    let mut map = Map::default();
    // The reference path stands where the goal is in view: an earlier walk that went there
    // (an agent's own walk; the map is never told it was the goal).
    map.record(w, split, goal, 3, &ep.path);
    let mut r = Recall {
        weight: 3.0,
        ..Recall::default()
    };
    map.shape(w, split, goal, &mut r);
    assert!(!r.cues.is_empty(), "{r:?}");
    let best = r.best_success().unwrap();
    assert!(ep.path.contains(&best.viewpoint));
    let saw = best.source.saw.as_ref().unwrap();
    assert!(!saw.objects.is_empty());
    assert_eq!(saw.episode, 3);
    assert!(!best.source.labelled);
    assert!(
        r.commit,
        "a place the map recalls is a goal to go to and stop at"
    );
    let saw = &saw.objects;
    let shaped = feedtta::policy::recall::Shaped {
        decision: 0,
        viewpoint: best.viewpoint,
        here: false,
        source: best.source.clone(),
    };
    assert_eq!(
        shaped.describe("place 7"),
        format!("map: heading for place 7: saw {saw} there, episode 4")
    );
    // A route instruction's read is left alone.
    if let Some(route) = tasks.iter().copied().find(|t| {
        let e = w.episode(split, *t).0;
        e.style == InstructionStyle::StepByStep && e.scene == ep.scene
    }) {
        let mut r = Recall::default();
        map.shape(w, split, route, &mut r);
        assert_eq!(r, Recall::default());
    }
}

#[test]
fn map_state_round_trips_and_scoring_reads_it_without_writing() {
    let w = world();
    let split = Split::ValUnseen;
    let mut online = Online::new(
        agent(),
        base(),
        &map_on(false),
        RolloutMode::Sample { temperature: 0.5 },
        4,
    );
    let tasks = w.tasks(split);
    for (i, &task) in tasks.iter().take(30).enumerate() {
        let played = online.play(w, split, task, i);
        let judged = online.judge(w, split, task, &played.rollout, 30 - i);
        let truth = Verdict::of(&played.score);
        let f = [Feedback::Success, Feedback::Fail][i % 2];
        // Skips and predictor answers walk too: every walk is kept.
        let label = match i % 3 {
            0 => Label::Asked(None),
            _ => Label::Asked(Some(f)),
        };
        online.teach(
            w,
            split,
            Lesson::new(task, i, &played.rollout, &judged, label, truth),
        );
    }
    assert_eq!(online.map().unwrap().walks(), 30);
    let before = online.snapshot();
    assert!(before.learner.contains_key("map.meta"));
    assert!(!before.learner.contains_key("memory.meta"));
    let held = &tasks[30..60];
    let score = |o: &mut Online| {
        o.evaluate(
            true,
            w,
            split,
            held,
            RolloutMode::Greedy,
            &mut ChaCha8Rng::seed_from_u64(9),
        )
        .into_iter()
        .map(|s| (s.rollout.path, s.score.success))
        .collect::<Vec<_>>()
    };
    let first = score(&mut online);
    assert_eq!(online.snapshot(), before, "scoring wrote nothing");
    // Undo's restore (and a checkpoint's) puts the map back exactly.
    let mut other = Online::new(
        agent(),
        base(),
        &map_on(false),
        RolloutMode::Sample { temperature: 0.5 },
        4,
    );
    other.restore(&before).unwrap();
    assert_eq!(other.snapshot(), before);
    assert_eq!(score(&mut other), first);
    // A damaged state is refused, and nothing changes.
    let mut bad: LearnerState = before.learner.clone();
    bad.get_mut("map.meta").unwrap()[2] = 0.0;
    let mut damaged = before.clone();
    damaged.learner = bad;
    assert!(other.restore(&damaged).is_err());
    assert_eq!(other.snapshot(), before);
}

fn adapt(learner: LearnerConfig) -> feedtta::learn::adapt::AdaptReport {
    let config = AdaptConfig {
        split: Split::ValUnseen,
        learner,
        oracle: OracleSpec::Gt,
        order: Order::General,
        rollout: RolloutMode::Sample { temperature: 0.5 },
        episodes: Some(60),
        seed: 3,
        heldout_fraction: 0.2,
        eval_seen: false,
    };
    run_adapt(
        world(),
        &mut agent(),
        &base(),
        &config,
        serde_json::json!({}),
        false,
        &mut |_, _| {},
    )
    .unwrap()
}

#[test]
fn a_run_with_the_map_is_deterministic_and_off_writes_nothing_of_it() {
    let a = adapt(map_on(true));
    let b = adapt(map_on(true));
    assert_eq!(
        serde_json::to_string(&a).unwrap(),
        serde_json::to_string(&b).unwrap()
    );
    let size = a.map.as_ref().unwrap();
    assert_eq!(size.walks, 60, "every stream episode walked");
    let off = LearnerSettings {
        map: Some("off".into()),
        ..LearnerSettings::default()
    }
    .config()
    .unwrap();
    assert_eq!(off, LearnerConfig::default());
    let json = serde_json::to_string(&off).unwrap();
    assert!(!json.contains("map"), "{json}");
    let plain = serde_json::to_string(&adapt(LearnerConfig::default())).unwrap();
    assert!(!plain.contains("\"map\""), "no map key without the map");
    // With the map, label reuse is refused by name.
    let e = LearnerSettings {
        map: Some("on".into()),
        replay: Some(2),
        ..LearnerSettings::default()
    }
    .config()
    .unwrap_err()
    .to_string();
    assert!(e.contains("--map on"), "{e}");
}

/// A goal instruction in `world()` and the map after an earlier walk along its reference
/// path (the agent's own walk, as far as the map knows), with what the map recalls.
fn recalled_goal() -> (TaskRef, Map, Recall) {
    let w = world();
    let split = Split::ValUnseen;
    let goal = w
        .tasks(split)
        .into_iter()
        .find(|t| w.episode(split, *t).0.style == InstructionStyle::GoalOriented)
        .unwrap();
    let mut map = Map::default();
    map.record(w, split, goal, 3, &w.episode(split, goal).0.path);
    let mut r = Recall {
        weight: 3.0,
        ..Recall::default()
    };
    map.shape(w, split, goal, &mut r);
    (goal, map, r)
}

#[test]
fn labels_at_a_place_count_as_evidence_and_a_fail_lowers_without_erasing() {
    let w = world();
    let split = Split::ValUnseen;
    let (goal, map, seen) = recalled_goal();
    let place = seen.best_success().unwrap().clone();
    let cover = place.stop;
    assert!(cover > 0.0 && place.fail == 0.0, "{place:?}");
    // The memory's read with labels counted there: `tally` is Σ ±relevance.
    let with = |tally: f32| {
        let mut r = Recall {
            weight: 3.0,
            ..Recall::default()
        };
        r.cues.push(feedtta::policy::recall::Cue {
            tally,
            success: tally.max(0.0),
            fail: (-tally).max(0.0),
            stop: tally,
            source: feedtta::policy::recall::Source {
                labelled: true,
                success: tally > 0.0,
                ..place.source.clone()
            },
            ..place.clone()
        });
        map.shape(w, split, goal, &mut r);
        r
    };
    // Two successes there weigh more than one, and more than seeing alone.
    let one = with(1.0).cue(place.viewpoint).unwrap().stop;
    let two = with(2.0).cue(place.viewpoint).unwrap().stop;
    assert!(cover < one && one < two, "{cover} {one} {two}");
    // One weak fail lowers the place and it is still a goal; fails that outweigh what was
    // seen there turn it into a place not to stop at.
    let weak = with(-0.2 * cover);
    let c = weak.cue(place.viewpoint).unwrap();
    assert!(c.stop > 0.0 && c.stop < cover, "{c:?}");
    assert!(weak.go_bias(place.viewpoint) > 0.0);
    let strong = with(-2.0 * cover);
    let c = strong.cue(place.viewpoint).unwrap();
    assert!(
        c.stop < 0.0 && strong.go_bias(place.viewpoint) < 0.0,
        "{c:?}"
    );
    assert!(strong.stop_bias(place.viewpoint) < 0.0);
    // The description names both what was seen and the label.
    let shaped = feedtta::policy::recall::Shaped {
        decision: 0,
        viewpoint: place.viewpoint,
        here: false,
        source: with(1.0).cue(place.viewpoint).unwrap().source.clone(),
    };
    let line = shaped.describe("place 7");
    assert!(
        line.starts_with("map: heading for place 7: saw ") && line.contains("; success there"),
        "{line}"
    );
}

#[test]
fn choosing_a_place_the_map_recalls_goes_there_and_stops() {
    let w = world();
    let split = Split::ValUnseen;
    let (goal, _, mut r) = recalled_goal();
    let (ep, scene) = w.episode(split, goal);
    // A recalled place away from the start, the only one, and so strong that the policy's
    // own scores cannot outweigh it.
    r.cues.retain(|c| c.viewpoint != ep.start() && c.stop > 0.0);
    r.cues.truncate(1);
    let place = r.cues[0].viewpoint;
    r.weight = 1e3;
    let mut agent = agent();
    let params = base();
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let rollout = agent.rollout_recalling(
        &params,
        scene,
        ep,
        goal.instruction,
        RolloutMode::Greedy,
        &mut rng,
        None,
        Some(&r),
    );
    assert_eq!(rollout.path.last(), Some(&place), "{:?}", rollout.path);
    assert_eq!(rollout.actions.len(), 1, "one decision: go there and stop");
    assert_eq!(rollout.shaped.len(), 1);
    assert!(!rollout.shaped[0].here);
}
