//! The memory of labelled episodes (issue 23): it never crosses houses, its state round-trips
//! and stays bounded, held-out scoring reads it without writing, a remembered success shapes
//! a later rollout (and says so), and a run with it is deterministic.

use feedtta::learn::adapt::{AdaptConfig, Order, run_adapt};
use feedtta::learn::memory::{
    Memory, PER_HOUSE, ROUTE_ELSEWHERE, SAME_START, STOP_GAIN, route_reach,
};
use feedtta::learn::online::{Label, Lesson, Online};
use feedtta::learn::pretrain::{PretrainConfig, pretrain};
use feedtta::learn::{LearnerConfig, LearnerSettings, LearnerState};
use feedtta::oracle::{Feedback, OracleSpec, Verdict};
use feedtta::policy::agent::{Agent, RolloutMode};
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

fn agent(kind: PolicyKind) -> Agent {
    let model = Model::new(ModelConfig {
        hidden: 16,
        kind,
        ..ModelConfig::default()
    })
    .unwrap();
    Agent::new(model, world().lexicon.clone(), DEFAULT_STEP_CAP)
}

fn base(kind: PolicyKind) -> Vec<f32> {
    static B: [OnceLock<Vec<f32>>; 2] = [OnceLock::new(), OnceLock::new()];
    B[usize::from(kind == PolicyKind::Graph)]
        .get_or_init(|| {
            let config = PretrainConfig {
                epochs: 4,
                ..PretrainConfig::default()
            };
            pretrain(world(), &mut agent(kind), &config, &mut |_, _, _| true)
                .expect("never stopped")
                .0
        })
        .clone()
}

fn memory_on() -> LearnerConfig {
    LearnerSettings {
        memory: Some("on".into()),
        ..LearnerSettings::default()
    }
    .config()
    .unwrap()
}

/// Two tasks of `split` in different houses, and one more in the first one's house.
fn tasks_in_two_houses(split: Split) -> (TaskRef, TaskRef, TaskRef) {
    let w = world();
    let tasks = w.tasks(split);
    let house = |t: &TaskRef| w.episode(split, *t).0.scene;
    let a = tasks[0];
    let b = *tasks.iter().find(|t| house(t) != house(&a)).unwrap();
    let c = *tasks[1..].iter().find(|t| house(t) == house(&a)).unwrap();
    (a, b, c)
}

#[test]
fn memory_never_crosses_houses() {
    let w = world();
    let split = Split::ValUnseen;
    let (a, b, c) = tasks_in_two_houses(split);
    let mut m = Memory::default();
    let (ep, scene) = w.episode(split, a);
    let path: Vec<usize> = {
        let s = ep.start();
        let next = scene.graph.neighbours(s)[0].0;
        vec![s, next]
    };
    m.record(w, split, a, 0, Feedback::Success, &path);
    let here = m.recall(w, split, a, 3.0);
    assert_eq!(here.cues.len(), 1, "the same instruction recalls its stop");
    assert_eq!(here.cues[0].viewpoint, path[1]);
    // Same words; the same start counts for route instructions only.
    let route = ep.style == InstructionStyle::StepByStep;
    let expected = if route { 1.0 + SAME_START } else { 1.0 };
    assert_eq!(here.cues[0].success, expected);
    assert_eq!(here.cues[0].source.same_start, route);
    assert!(!here.walked.is_empty());
    let other = m.recall(w, split, b, 3.0);
    assert!(
        other.cues.is_empty() && other.walked.is_empty(),
        "{other:?}"
    );
    // Another instruction in the same house still gets the walked edges.
    let same_house = m.recall(w, split, c, 3.0);
    assert!(!same_house.walked.is_empty());
    assert_eq!(m.houses(), 1);
}

/// For a route instruction, of two remembered successes for the same words, the one that
/// started where this episode starts is the route: the other's stop does not count (route
/// words alone pick no stop), while a fail from this start counts fully against its own
/// stop. For an instruction naming its goal, the start adds nothing.
#[test]
fn a_remembered_route_from_the_same_start_outranks_the_same_words() {
    let w = world();
    let split = Split::ValUnseen;
    let style = |t: &TaskRef| w.episode(split, *t).0.style;
    let tasks = w.tasks(split);
    let a = *tasks
        .iter()
        .find(|t| style(t) == InstructionStyle::StepByStep)
        .expect("synthetic worlds have route instructions");
    let (ep, scene) = w.episode(split, a);
    let s = ep.start();
    let elsewhere = scene
        .graph
        .neighbours(s)
        .iter()
        .map(|e| e.0)
        .find(|&v| v != s)
        .unwrap();
    let far = scene
        .graph
        .neighbours(elsewhere)
        .iter()
        .map(|e| e.0)
        .find(|&v| v != s && v != elsewhere)
        .unwrap();
    let mut m = Memory::default();
    // The same instruction from another start stopped at `far`; from this start, a fail at
    // `s` itself and a success at `elsewhere`.
    m.record(w, split, a, 0, Feedback::Success, &[elsewhere, far]);
    m.record(w, split, a, 1, Feedback::Fail, &[s]);
    m.record(w, split, a, 2, Feedback::Success, &[s, elsewhere]);
    let r = m.recall(w, split, a, 3.0);
    let cue = |v| r.cues.iter().find(|c| c.viewpoint == v);
    assert_eq!(cue(elsewhere).map(|c| c.success), Some(1.0 + SAME_START));
    assert!(cue(elsewhere).unwrap().source.same_start);
    assert!(cue(far).is_none(), "{:?}", r.cues);
    assert_eq!(
        cue(s).map(|c| (c.success, c.fail)),
        Some((0.0, 1.0 + SAME_START))
    );
    assert_eq!(
        cue(s).map(|c| c.stop),
        Some(-STOP_GAIN * (1.0 + SAME_START))
    );
    assert!(r.stop_bias(s) < 0.0 && r.stop_bias(elsewhere) > r.go_bias(elsewhere));

    // The same memory for an instruction that names its goal: words alone, no start.
    let g = *tasks
        .iter()
        .find(|t| {
            style(t) == InstructionStyle::GoalOriented && w.episode(split, **t).0.scene == ep.scene
        })
        .expect("and goal instructions in the same house");
    let (gep, _) = w.episode(split, g);
    let mut m = Memory::default();
    m.record(w, split, g, 0, Feedback::Success, &[gep.start(), elsewhere]);
    let r = m.recall(w, split, g, 3.0);
    assert_eq!(r.cues.len(), 1);
    assert_eq!(r.cues[0].success, 1.0);
    assert_eq!(r.cues[0].stop, 1.0);
    assert!(!r.cues[0].source.same_start);
}

/// A held-out route is a new path, so nothing remembered started where it does and ended
/// where it should; but another start's remembered route that ended at a walked distance
/// from this start that a route can have (the training routes' reach) counts, by its last
/// words: not when it ended nearer than routes end, not off the walked places, and never
/// above a route remembered from this start.
#[test]
fn a_remembered_route_from_another_start_counts_where_a_route_can_end() {
    let w = world();
    let split = Split::ValUnseen;
    let (near, far) = route_reach(w).expect("the synthetic world has training routes");
    assert!(0.0 < near && near < far, "{near} {far}");
    // A route instruction whose start has a neighbour and a viewpoint within reach of it.
    let found = w.tasks(split).into_iter().find_map(|t| {
        let (ep, scene) = w.episode(split, t);
        if ep.style != InstructionStyle::StepByStep {
            return None;
        }
        let s = ep.start();
        let other = scene.graph.neighbours(s).first()?.0;
        let end = (0..scene.graph.len()).find(|&v| {
            let d = scene.graph.distance(s, v);
            d >= near
                && d <= far
                && scene
                    .graph
                    .shortest_path(s, v)
                    .is_some_and(|p| !p.contains(&other))
        })?;
        Some((t, s, other, scene.graph.shortest_path(s, end)?))
    });
    let (a, s, other, route) = found.expect("a route with room for another start");
    let end = *route.last().unwrap();
    // Walked from `other` through this start to `end`: the walked length from `s` to `end`
    // is the graph's shortest, within reach.
    let walked: Vec<usize> = std::iter::once(other)
        .chain(route.iter().copied())
        .collect();
    let mut m = Memory::default();
    m.record(w, split, a, 0, Feedback::Success, &walked);
    let r = m.recall(w, split, a, 3.0);
    let cue = r.cues.iter().find(|c| c.viewpoint == end).expect("counts");
    assert_eq!(cue.success, 1.0, "the same words, no start bonus");
    assert!(cue.success >= ROUTE_ELSEWHERE);
    assert_eq!(cue.stop, STOP_GAIN * 1.0);
    assert!(!cue.source.same_start);

    // Stopped at this start (nearer than any route ends): no evidence.
    let mut m = Memory::default();
    m.record(w, split, a, 0, Feedback::Success, &[other, s]);
    assert!(m.recall(w, split, a, 3.0).cues.is_empty());

    // Ended within reach of `s` as the graph goes, but the agent never walked from `s`:
    // the simulator's graph beyond the walked edges is not read.
    let mut m = Memory::default();
    m.record(w, split, a, 0, Feedback::Success, &route[1..]);
    assert!(m.recall(w, split, a, 3.0).cues.is_empty());

    // A route remembered from this start outranks it: only this start's success speaks.
    let mut m = Memory::default();
    m.record(w, split, a, 0, Feedback::Success, &walked);
    m.record(w, split, a, 1, Feedback::Success, &[s, other]);
    let r = m.recall(w, split, a, 3.0);
    assert_eq!(r.cues.len(), 1, "{:?}", r.cues);
    assert_eq!(r.cues[0].viewpoint, other);
    assert_eq!(r.cues[0].success, 1.0 + SAME_START);
}

#[test]
fn memory_state_round_trips_and_each_house_is_bounded() {
    let w = world();
    let split = Split::ValUnseen;
    let (a, b, _) = tasks_in_two_houses(split);
    let mut m = Memory::default();
    for i in 0..PER_HOUSE + 10 {
        let f = if i % 3 == 0 {
            Feedback::Fail
        } else {
            Feedback::Success
        };
        m.record(w, split, a, i, f, &[0, 1, 2]);
    }
    m.record(w, split, b, 999, Feedback::Success, &[3]);
    assert_eq!(
        m.len(),
        PER_HOUSE + 1,
        "one house keeps at most {PER_HOUSE}"
    );
    assert_eq!(
        m.house(w.episode(split, a).0.scene).next().unwrap().index,
        10
    );
    let mut state = LearnerState::new();
    m.state(&mut state);
    let mut back = Memory::default();
    back.restore(&state).unwrap();
    back.prepare(w, split);
    assert_eq!(back, m);
    // A damaged state is refused and changes nothing.
    state.get_mut("memory.paths").unwrap().pop();
    assert!(back.restore(&state).is_err());
    assert_eq!(back, m);
    // No keys: an empty memory (a learner without memory).
    back.restore(&LearnerState::new()).unwrap();
    assert!(back.is_empty());
}

/// A success remembered at where the agent stopped brings it back there (both kinds), and
/// the rollout names the remembered episode.
#[test]
fn a_remembered_success_shapes_the_next_rollout() {
    let w = world();
    let split = Split::ValUnseen;
    for kind in [PolicyKind::Local, PolicyKind::Graph] {
        let mut agent = agent(kind);
        let params = base(kind);
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        // An episode whose rollout walks somewhere, remembered as a success.
        let (task, first) = w
            .tasks(split)
            .into_iter()
            .find_map(|t| {
                let (ep, scene) = w.episode(split, t);
                let r = agent.rollout(
                    &params,
                    scene,
                    ep,
                    t.instruction,
                    RolloutMode::Sample { temperature: 2.0 },
                    &mut rng,
                    None,
                );
                (r.path.len() > 2 && r.path.last() != r.path.first()).then_some((t, r))
            })
            .unwrap();
        let mut m = Memory::default();
        m.record(w, split, task, 41, Feedback::Success, &first.path);
        let recall = m.recall(w, split, task, 20.0);
        let (ep, scene) = w.episode(split, task);
        let again = agent.rollout_recalling(
            &params,
            scene,
            ep,
            task.instruction,
            RolloutMode::Greedy,
            &mut rng,
            None,
            Some(&recall),
        );
        assert_eq!(
            again.path.last(),
            first.path.last(),
            "{kind}: back to the remembered stop"
        );
        assert!(!again.shaped.is_empty(), "{kind}: memory shaped a decision");
        let said = again.shaped[0].describe("there");
        assert!(
            said.contains("remembered: success") && said.ends_with("episode 42"),
            "{said}"
        );
        // Without the memory, no decision is shaped.
        let plain = agent.rollout(
            &params,
            scene,
            ep,
            task.instruction,
            RolloutMode::Greedy,
            &mut rng,
            None,
        );
        assert!(plain.shaped.is_empty());
    }
}

/// Held-out scoring reads the memory and writes nothing: the learner's state (memory
/// included) is the same before and after, and scoring twice gives the same results.
#[test]
fn heldout_scoring_is_read_only() {
    let w = world();
    let split = Split::ValUnseen;
    let kind = PolicyKind::Graph;
    let mut online = Online::new(
        agent(kind),
        base(kind),
        &memory_on(),
        RolloutMode::Sample { temperature: 0.5 },
        4,
    );
    let tasks = w.tasks(split);
    for (i, &task) in tasks.iter().take(30).enumerate() {
        let played = online.play(w, split, task, i);
        let judged = online.judge(w, split, task, &played.rollout, 30 - i);
        let truth = Verdict::of(&played.score);
        let f = if truth.success {
            Feedback::Success
        } else {
            Feedback::Fail
        };
        online.teach(
            w,
            split,
            Lesson::new(
                task,
                i,
                &played.rollout,
                &judged,
                Label::Asked(Some(f)),
                truth,
            ),
        );
    }
    let memory = online.memory().unwrap();
    assert_eq!(memory.len(), 30);
    let before = online.snapshot();
    assert!(before.learner.contains_key("memory.meta"));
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
    assert_eq!(score(&mut online), first);
    // Undo's restore puts the memory back exactly.
    let mut other = Online::new(
        agent(kind),
        base(kind),
        &memory_on(),
        RolloutMode::Sample { temperature: 0.5 },
        4,
    );
    other.restore(&before).unwrap();
    assert_eq!(other.snapshot(), before);
    assert_eq!(score(&mut other), first);
}

fn adapt(learner: LearnerConfig, kind: PolicyKind) -> feedtta::learn::adapt::AdaptReport {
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
        &mut agent(kind),
        &base(kind),
        &config,
        serde_json::json!({}),
        false,
        &mut |_, _| {},
    )
    .unwrap()
}

#[test]
fn a_run_with_memory_is_deterministic_and_off_is_the_paper() {
    let kind = PolicyKind::Graph;
    let a = adapt(memory_on(), kind);
    let b = adapt(memory_on(), kind);
    assert_eq!(
        serde_json::to_string(&a).unwrap(),
        serde_json::to_string(&b).unwrap()
    );
    let off = LearnerSettings {
        memory: Some("off".into()),
        places: Some("off".into()),
        ..LearnerSettings::default()
    }
    .config()
    .unwrap();
    assert_eq!(off, LearnerConfig::default());
    let json = serde_json::to_string(&off).unwrap();
    assert!(
        !json.contains("memory") && !json.contains("places"),
        "{json}"
    );
    // Place inputs start neutral: the first episode is the base policy's.
    let places = LearnerSettings {
        places: Some("on".into()),
        ..LearnerSettings::default()
    }
    .config()
    .unwrap();
    let p = adapt(places, kind);
    let plain = adapt(LearnerConfig::default(), kind);
    let (x, y) = (&p.per_episode[0], &plain.per_episode[0]);
    assert_eq!((x.success, x.tl, x.ne), (y.success, y.tl, y.ne));
    assert_eq!(p.base_metrics, plain.base_metrics);
}
