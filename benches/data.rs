//! Real data: building the REVERIE world (every split's scans, their graphs with all-pairs
//! shortest paths, and the BBox object files) and scoring a results file as `feedtta eval`
//! does. Needs the files: `FEEDTTA_DATA=../shared/data cargo bench --no-default-features
//! --bench data` (without it the bench says so and measures nothing).

use std::hint::black_box;
use std::path::PathBuf;

use criterion::{Criterion, criterion_group, criterion_main};
use feedtta::eval::{read_results, score_results};
use feedtta::world::{Split, World};

fn data(c: &mut Criterion) {
    let Some(root) = std::env::var_os("FEEDTTA_DATA").map(PathBuf::from) else {
        eprintln!("FEEDTTA_DATA unset: nothing to measure");
        return;
    };
    let reverie = format!("reverie:{}", root.join("reverie").display());
    let r2r = format!("r2r:{}", root.join("r2r").display());
    let mut g = c.benchmark_group("data");
    g.sample_size(10);
    g.bench_function("load reverie (all splits, boxes)", |b| {
        b.iter(|| black_box(World::from_spec(&reverie).unwrap().scenes.len()))
    });
    g.bench_function("load r2r (all splits)", |b| {
        b.iter(|| black_box(World::from_spec(&r2r).unwrap().scenes.len()))
    });
    let world = World::from_spec(&r2r).unwrap();
    let file = root.join("r2r/val_unseen_shortest_agent.json");
    g.bench_function("eval shortest agent (2,349 trajectories)", |b| {
        b.iter(|| {
            let r = read_results(&file, &world, Split::ValUnseen, false).unwrap();
            black_box(score_results(&world, Split::ValUnseen, &r).0.sr)
        })
    });
    g.finish();
}

criterion_group!(benches, data);
criterion_main!(benches);
