//! A session command as the annotator issues it: a label (update, fsync'd append, next
//! episode rolled out) followed by its undo (state restored from the in-memory snapshot,
//! fsync'd append, the episode rolled out again), on the recorded session's pretrained
//! policy in a temporary directory; then one answer with 100, 2,000 and 3,000 answers before
//! it (issue 35 asks that the cost at 2,000 stay within 1.3 times the cost at 100).
//! Run: `cargo bench --no-default-features --bench session`.
//! The fsync makes the figure depend on the disk; `feedtta session new --script` prints the
//! same path's median and p99 over a whole script.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use feedtta::learn::LearnerConfig;
use feedtta::learn::adapt::AdaptConfig;
use feedtta::session::{Decision, NewSession, Session, View};
use feedtta::world::Split;

fn session(c: &mut Criterion) {
    let root = std::env::temp_dir().join(format!("feedtta-bench-session-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    std::fs::create_dir_all(&root).unwrap();
    let policy = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("sessions/synth7-feedtta-sgr/policy.safetensors");
    let settings = |split| NewSession {
        world: "synth:7".into(),
        split,
        policy: policy.clone(),
        learner: LearnerConfig::default(),
        rollout: AdaptConfig::default().rollout,
        seed: 0,
        episodes: None,
        // No checkpoint inside the measured loop (at most one per 100,000 events): those
        // are every K events, timed apart.
        checkpoint_every: feedtta::session::MAX_CHECKPOINT_EVERY,
        trajectories: None,
        show_truth: true,
    };
    let mut s = Session::create(&root.join("bench"), &settings(Split::ValUnseen)).unwrap();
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
    // One answer's cost at two lengths of the session, as a front end pays it (the answer
    // applied, then the view the worker publishes); its undo and the view after it, which
    // put the session back as a worker would, are not timed. A cost that grows with the log
    // shows as a gap between the two.
    for answers in [100, 2000, 3000] {
        // The train split: val-unseen's 2,400 instructions are too few for 3,000 answers.
        let at = root.join(format!("long-{answers}"));
        let mut s = Session::create(&at, &settings(Split::Train)).unwrap();
        for i in 0..answers {
            apply(&mut s, [Decision::Success, Decision::Fail][i % 2]);
        }
        let name =
            format!("session: one answer with {answers} answers before it (fsync'd, next rollout)");
        c.bench_function(&name, |b| {
            b.iter_custom(|iters| {
                let mut spent = std::time::Duration::ZERO;
                for _ in 0..iters {
                    let t = std::time::Instant::now();
                    apply(&mut s, Decision::Fail);
                    // What the worker publishes after every event.
                    black_box(View::of(&s));
                    spent += t.elapsed();
                    apply(&mut s, Decision::Undo);
                    black_box(View::of(&s));
                }
                spent
            })
        });
        // The view alone, as every subscriber's refresh reads it.
        c.bench_function(&format!("session: the view with {answers} answers"), |b| {
            b.iter(|| black_box(View::of(&s)))
        });
    }
    let _ = std::fs::remove_dir_all(&root);
}

criterion_group!(benches, session);
criterion_main!(benches);
