//! The per-episode hot path of online adaptation: one rollout of the default model and one
//! FeedTTA+SGR update from its tape. Run: `cargo bench --no-default-features --bench learn`.
//!
//! The weights are freshly initialised (seeded), not pretrained, so the bench needs no cached
//! policy; so that the episode has a realistic length, the actions follow the expert path of
//! the first val-unseen episode (through the same chooser hook pretraining uses), which makes
//! every step's forward pass and the whole backward pass the size a real episode has.
//! `graph_benches` does the same for the graph policy, and `memory_benches` times what
//! `adapt` does per episode with `--memory on --places on`: recall, rollout, update and
//! remembering, with the house's memory full.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use feedtta::learn::{LearnerConfig, Signal, Step, build};
use feedtta::oracle::Feedback;
use feedtta::policy::agent::{Agent, Chooser, Decision, RolloutMode};
use feedtta::policy::graph::{Expert, expert_choice};
use feedtta::policy::{Model, ModelConfig, PolicyKind};
use feedtta::sim::DEFAULT_STEP_CAP;
use feedtta::world::{Episode, Scene, Split, World};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn benches(c: &mut Criterion) {
    let world = World::from_spec("synth:7").unwrap();
    let model = Model::new(ModelConfig::default()).unwrap();
    let params = model.init_params(&mut ChaCha8Rng::seed_from_u64(0));
    let mut agent = Agent::new(model.clone(), world.lexicon.clone(), DEFAULT_STEP_CAP);
    let ep = &world.episodes(Split::ValUnseen)[0];
    let scene = &world.scenes[ep.scene];
    let mode = RolloutMode::Sample { temperature: 1.0 };

    let goal = ep.goal_viewpoint();
    let mut expert = |d: &Decision<'_>| {
        let next = scene
            .graph
            .shortest_path(d.here, goal)
            .and_then(|p| p.get(1).copied());
        Some(
            next.and_then(|n| d.options.iter().position(|&c| c == n))
                .unwrap_or(d.options.len()),
        )
    };
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let steps = agent
        .rollout(&params, scene, ep, 0, mode, &mut rng, Some(&mut expert))
        .actions
        .len();
    c.bench_function(
        &format!("learn/rollout ({steps} steps, default model)"),
        |b| {
            b.iter(|| {
                black_box(agent.rollout(&params, scene, ep, 0, mode, &mut rng, Some(&mut expert)))
            })
        },
    );

    let name = "learn/rollout + feedtta+sgr update";
    bench_update(
        c,
        name,
        &mut agent,
        &params,
        scene,
        ep,
        &mut rng,
        &mut expert,
    );
}

/// The graph policy's episode: the map, its options and the walks. On a REVERIE scan when
/// `FEEDTTA_DATA` is set (real scans see many more objects per view), else on synth:7; the
/// decisions follow the graph expert re-planned from the map, as pretraining does.
fn graph_benches(c: &mut Criterion) {
    let (spec, world, model, params) = graph_policy();
    let mut agent = Agent::new(model.clone(), world.lexicon.clone(), DEFAULT_STEP_CAP);
    let ep = &world.episodes(Split::ValUnseen)[0];
    let scene = &world.scenes[ep.scene];
    let mode = RolloutMode::Sample { temperature: 1.0 };
    let goal = ep.goal_viewpoint();
    let mut expert = |d: &Decision<'_>| match d.map.map(|m| expert_choice(scene, m, d.here, goal)) {
        Some(Expert::Go(i)) => Some(i),
        _ => Some(d.options.len()),
    };
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let r = agent.rollout(&params, scene, ep, 0, mode, &mut rng, Some(&mut expert));
    let name = format!(
        "learn/graph rollout ({} decisions, {} viewpoints walked, {spec})",
        r.actions.len(),
        r.path.len()
    );
    c.bench_function(&name, |b| {
        b.iter(|| {
            black_box(agent.rollout(&params, scene, ep, 0, mode, &mut rng, Some(&mut expert)))
        })
    });
    let name = "learn/graph rollout + feedtta+sgr update";
    bench_update(
        c,
        name,
        &mut agent,
        &params,
        scene,
        ep,
        &mut rng,
        &mut expert,
    );
}

/// The graph benches' world (REVERIE with `FEEDTTA_DATA`, else synth:7) and a freshly
/// initialised graph policy (seeded).
fn graph_policy() -> (String, World, Model, Vec<f32>) {
    let spec = std::env::var("FEEDTTA_DATA")
        .map(|d| format!("reverie:{d}/reverie"))
        .unwrap_or_else(|_| "synth:7".into());
    let world = World::from_spec(&spec).unwrap();
    let model = Model::new(ModelConfig {
        kind: PolicyKind::Graph,
        ..ModelConfig::default()
    })
    .unwrap();
    let params = model.init_params(&mut ChaCha8Rng::seed_from_u64(0));
    (spec, world, model, params)
}

/// One rollout and the default FeedTTA+SGR update from its tape, per iteration: what
/// `adapt` does per labelled episode.
#[allow(clippy::too_many_arguments)]
fn bench_update(
    c: &mut Criterion,
    name: &str,
    agent: &mut Agent,
    params: &[f32],
    scene: &Scene,
    ep: &Episode,
    rng: &mut ChaCha8Rng,
    expert: &mut Chooser<'_>,
) {
    // `feedtta adapt`'s defaults: FeedTTA with SGR p 0.05, alpha -0.2, clipped SGD.
    let config = LearnerConfig::default().check().unwrap();
    let model = agent.model.clone();
    let mode = RolloutMode::Sample { temperature: 1.0 };
    let mut learner = build(&config, &model);
    let mut p = params.to_vec();
    let mut lrng = ChaCha8Rng::seed_from_u64(2);
    c.bench_function(name, |b| {
        b.iter(|| {
            let rollout = agent.rollout(&p, scene, ep, 0, mode, rng, Some(&mut *expert));
            let signal = Signal {
                feedback: Some(Feedback::Fail),
                dense: None,
                temperature: 1.0,
                weight: 1.0,
            };
            let step = Step {
                model: &model,
                params: &mut p,
                tape: &mut agent.tape,
                rollout: &rollout,
                rng: &mut lrng,
            };
            black_box(learner.update(step, signal))
        })
    });
}

/// One stream episode as `adapt --places on --memory on` plays it (recall from the house's
/// memory, rollout, judging, FeedTTA update, remembering), after 1,200 labelled episodes
/// of the same stream, so the houses' memories are at their cap of 256. On REVERIE
/// val_unseen (goal instructions) and R2R val_unseen (route instructions, whose recall also
/// walks the house's walked graph from the start) with `FEEDTTA_DATA`, else synth:7 (both
/// kinds).
///
/// The same with `--map on` beside it on the first world (every walk of those episodes on
/// the map, up to its 512 walks a house).
fn memory_benches(c: &mut Criterion) {
    let (spec, world, model, params) = graph_policy();
    memory_bench(c, &spec, &world, model.clone(), params.clone(), false);
    memory_bench(c, &spec, &world, model.clone(), params.clone(), true);
    if let Ok(d) = std::env::var("FEEDTTA_DATA") {
        let spec = format!("r2r:{d}/r2r");
        let world = World::from_spec(&spec).unwrap();
        memory_bench(c, &spec, &world, model, params, false);
    }
}

fn memory_bench(
    c: &mut Criterion,
    spec: &str,
    world: &World,
    model: Model,
    params: Vec<f32>,
    map: bool,
) {
    use feedtta::learn::LearnerSettings;
    use feedtta::learn::online::{Label, Lesson, Online};
    use feedtta::oracle::Verdict;
    let agent = Agent::new(model, world.lexicon.clone(), DEFAULT_STEP_CAP);
    let config = LearnerSettings {
        memory: Some("on".into()),
        places: Some("on".into()),
        map: map.then(|| "on".into()),
        ..LearnerSettings::default()
    }
    .config()
    .unwrap();
    let mode = RolloutMode::Sample { temperature: 0.5 };
    let mut online = Online::new(agent, params, &config, mode, 1);
    let split = Split::ValUnseen;
    let tasks = world.tasks(split);
    let mut i = 0;
    let mut step = |online: &mut Online| {
        let task = tasks[i % tasks.len()];
        let played = online.play(world, split, task, i);
        let judged = online.judge(world, split, task, &played.rollout, 1);
        let truth = Verdict::of(&played.score);
        let f = if truth.success {
            Feedback::Success
        } else {
            Feedback::Fail
        };
        let label = Label::Asked(Some(f));
        online.teach(
            world,
            split,
            Lesson::new(task, i, &played.rollout, &judged, label, truth),
        );
        i += 1;
    };
    for _ in 0..1200 {
        step(&mut online);
    }
    let size = online.memory().map_or(0, |m| m.len());
    let name = match map {
        false => format!(
            "learn/memory: recall + rollout + update + remember ({size} remembered, {spec})"
        ),
        true => format!(
            "learn/memory + map: recall + rollout + update + remember ({size} remembered, {spec})"
        ),
    };
    c.bench_function(&name, |b| b.iter(|| step(black_box(&mut online))));
}

criterion_group!(learn, benches, graph_benches, memory_benches);
criterion_main!(learn);
