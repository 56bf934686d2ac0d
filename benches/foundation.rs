//! Hot paths of the foundation: building a world, rolling out an episode in the simulator,
//! and drawing/encoding the panorama every front end shows.
//! Run: `cargo bench --no-default-features --bench foundation`.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use feedtta::render::{PanoramaOptions, render_panorama};
use feedtta::sim::{Action, DEFAULT_STEP_CAP, Sim, observe};
use feedtta::world::{Split, World};

fn benches(c: &mut Criterion) {
    let world = World::from_spec("synth:7").unwrap();
    let episodes = world.episodes(Split::ValUnseen);

    let mut g = c.benchmark_group("world");
    g.sample_size(10);
    g.bench_function("generate synth:7", |b| {
        b.iter(|| World::from_spec(black_box("synth:7")).unwrap())
    });
    g.finish();

    // The simulator side of a rollout: candidates and panorama at every step of an expert
    // path, as a policy consumes them.
    c.bench_function(
        "sim/expert rollout with observations (val-unseen ep 0)",
        |b| {
            let ep = &episodes[0];
            let scene = &world.scenes[ep.scene];
            b.iter(|| {
                let mut sim = Sim::new(scene, ep.start(), ep.heading, DEFAULT_STEP_CAP).unwrap();
                for &next in &ep.path[1..] {
                    black_box(sim.observe());
                    let i = sim
                        .candidates()
                        .iter()
                        .position(|c| c.viewpoint == next)
                        .unwrap();
                    sim.step(Action::Move(i)).unwrap();
                }
                sim.step(Action::Stop).unwrap();
                black_box(sim.trajectory("x"))
            })
        },
    );

    let ep = &episodes[1];
    let scene = &world.scenes[ep.scene];
    let pano = observe(scene, ep.goal_viewpoint(), ep.heading);
    let opts = PanoramaOptions::default();
    c.bench_function("render/panorama 1536x316", |b| {
        b.iter(|| render_panorama(scene, black_box(&pano), &opts))
    });
    let img = render_panorama(scene, &pano, &opts);
    c.bench_function("render/panorama png encode", |b| {
        b.iter(|| img.encode_png().unwrap())
    });
    // What the browser page requests per step: drawn and encoded.
    let page = PanoramaOptions::page(Some(0));
    c.bench_function(
        "render/panorama as the page serves it (1536x344, letters x2) + png",
        |b| {
            b.iter(|| {
                render_panorama(scene, black_box(&pano), &page)
                    .encode_png()
                    .unwrap()
            })
        },
    );
}

criterion_group!(foundation, benches);
criterion_main!(foundation);
