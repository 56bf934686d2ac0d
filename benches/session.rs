//! A session command as the annotator issues it: a label (update, fsync'd append, next
//! episode rolled out) followed by its undo (state restored from the in-memory snapshot,
//! fsync'd append, the episode rolled out again), on the recorded session's pretrained
//! policy in a temporary directory. Run: `cargo bench --no-default-features --bench session`.
//! The fsync makes the figure depend on the disk; `feedtta session new --script` prints the
//! same path's median and p99 over a whole script.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use feedtta::learn::LearnerConfig;
use feedtta::learn::adapt::AdaptConfig;
use feedtta::session::{Decision, NewSession, Session};
use feedtta::world::Split;

fn session(c: &mut Criterion) {
    let root = std::env::temp_dir().join(format!("feedtta-bench-session-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    std::fs::create_dir_all(&root).unwrap();
    let policy = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("sessions/synth7-feedtta-sgr/policy.safetensors");
    let mut s = Session::create(
        &root.join("bench"),
        &NewSession {
            world: "synth:7".into(),
            split: Split::ValUnseen,
            policy,
            learner: LearnerConfig::default(),
            rollout: AdaptConfig::default().rollout,
            seed: 0,
            episodes: None,
            // No checkpoint inside the measured loop (at most one per 100,000 events): those
            // are every K events, timed apart.
            checkpoint_every: feedtta::session::MAX_CHECKPOINT_EVERY,
            trajectories: None,
            show_truth: true,
        },
    )
    .unwrap();
    let apply = |s: &mut Session, d: Decision| {
        let c = s.command_for(d, None).unwrap();
        black_box(s.apply(c).unwrap().seq);
    };
    c.bench_function("session: fail + undo (2 fsync'd events, 2 rollouts)", |b| {
        b.iter(|| {
            apply(&mut s, Decision::Fail);
            apply(&mut s, Decision::Undo);
        })
    });
    drop(s);
    let _ = std::fs::remove_dir_all(&root);
}

criterion_group!(benches, session);
criterion_main!(benches);
