//! One frame of the terminal annotator at 200x60, drawn from `&App` into ratatui's
//! TestBackend (everything but writing the bytes to a terminal), mid-trajectory with the
//! curves filled. Run: `cargo bench --no-default-features --bench tui`.

use std::hint::black_box;
use std::path::PathBuf;

use criterion::{Criterion, criterion_group, criterion_main};
use feedtta::learn::LearnerConfig;
use feedtta::learn::adapt::AdaptConfig;
use feedtta::session::View;
use feedtta::session::{Decision, NewSession, Session};
use feedtta::tui::{App, KeyMap, Reply, ui};
use feedtta::world::Split;
use ratatui::Terminal;
use ratatui::backend::TestBackend;
use ratatui::crossterm::event::{KeyCode, KeyEvent, KeyModifiers};

fn frame(c: &mut Criterion) {
    let root = std::env::temp_dir().join(format!("feedtta-bench-tui-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    let mut s = Session::create(
        &root.join("bench"),
        &NewSession {
            world: "synth:7".into(),
            split: Split::ValUnseen,
            policy: PathBuf::from(env!("CARGO_MANIFEST_DIR"))
                .join("sessions/synth7-feedtta-sgr/policy.safetensors"),
            learner: LearnerConfig::default(),
            rollout: AdaptConfig::default().rollout,
            seed: 1,
            episodes: Some(400),
            checkpoint_every: 1000,
            trajectories: None,
            show_truth: true,
        },
    )
    .unwrap();
    for _ in 0..300 {
        let cmd = s.command_for(Decision::Truth, None).unwrap();
        s.apply(cmd).unwrap();
    }
    let mut app = App::new(
        s.world().clone(),
        KeyMap::defaults(PathBuf::from("keys.conf")),
        None,
        true,
    );
    app.on_reply(Reply::View(Box::new(View::of(&s))));
    app.on_key(KeyEvent::new(KeyCode::Right, KeyModifiers::NONE));
    app.on_key(KeyEvent::new(KeyCode::Right, KeyModifiers::NONE));
    let mut terminal = Terminal::new(TestBackend::new(200, 60)).unwrap();
    c.bench_function("tui: draw one 200x60 frame", |b| {
        b.iter(|| {
            terminal.draw(|f| ui::draw(f, black_box(&app))).unwrap();
        })
    });
    let _ = std::fs::remove_dir_all(&root);
}

criterion_group!(benches, frame);
criterion_main!(benches);
