//! Memory sessions on a real-scan fixture survive hundreds of mixed answers (issue 34's crash:
//! a label's echo replayed stored action indices under a memory that had moved the graph
//! policy's options), and a learner thread that panics anyway reopens its session from the
//! log and says so, instead of leaving the session dead.

mod common;

use std::path::{Path, PathBuf};
use std::sync::mpsc;

use feedtta::learn::adapt::AdaptConfig;
use feedtta::learn::{LearnerConfig, LearnerSettings};
use feedtta::oracle::Feedback;
use feedtta::policy::checkpoint::{CheckpointMeta, save};
use feedtta::policy::{Model, ModelConfig, PolicyKind};
use feedtta::session::{
    Action, Command, Decision, NewSession, Outcome, Refusal, Session, SessionError, Worker, replay,
};
use feedtta::world::Split;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::{Value, json};

const COLS: usize = 5;
const ROWS: usize = 4;
const NAMES: [&str; 12] = [
    "lamp", "chair", "bed", "pillow", "sink", "towel", "table", "plant", "mirror", "sofa",
    "cabinet", "picture",
];

fn pose(x: f64, y: f64) -> Vec<f64> {
    vec![
        1.0, 0.0, 0.0, x, 0.0, 1.0, 0.0, y, 0.0, 0.0, 1.0, 1.5, 0.0, 0.0, 0.0, 1.0,
    ]
}

fn vp(scan: &str, i: usize) -> String {
    format!("{scan}{i:02}")
}

/// The grid's edges: 4-neighbours 2 m apart, with two walls so routes are not all straight.
fn open(i: usize, j: usize) -> bool {
    let (ri, ci, rj, cj) = (i / COLS, i % COLS, j / COLS, j % COLS);
    let neighbours = (ri == rj && ci.abs_diff(cj) == 1) || (ci == cj && ri.abs_diff(rj) == 1);
    let wall = [(1, 6), (12, 13)].contains(&(i.min(j), i.max(j)));
    neighbours && !wall
}

/// Shortest hop path from `a` to `b` over the grid.
fn route(a: usize, b: usize) -> Vec<usize> {
    let n = COLS * ROWS;
    let mut prev = vec![usize::MAX; n];
    prev[a] = a;
    let mut queue = std::collections::VecDeque::from([a]);
    while let Some(i) = queue.pop_front() {
        for (j, p) in prev.iter_mut().enumerate() {
            if open(i, j) && *p == usize::MAX {
                *p = i;
                queue.push_back(j);
            }
        }
    }
    let mut path = vec![b];
    while *path.last().unwrap() != a {
        path.push(prev[*path.last().unwrap()]);
    }
    path.reverse();
    path
}

/// A REVERIE world of two 5×4 scans, with two objects seen at each viewpoint and 60
/// object-seeking instructions per scan: the shape of the real data, small enough for
/// hundreds of answers in a debug build.
fn write_world(dir: &Path) {
    let conn = dir.join("connectivity");
    let bbox = dir.join("BBox");
    std::fs::create_dir_all(&conn).unwrap();
    std::fs::create_dir_all(&bbox).unwrap();
    let n = COLS * ROWS;
    let mut records = Vec::new();
    for (s, scan) in ["alpha", "bravo"].into_iter().enumerate() {
        let entries: Vec<Value> = (0..n)
            .map(|i| {
                let unob: Vec<bool> = (0..n).map(|j| open(i, j)).collect();
                json!({
                    "image_id": vp(scan, i),
                    "pose": pose(2.0 * (i % COLS) as f64, 2.0 * (i / COLS) as f64),
                    "included": true,
                    "visible": unob,
                    "unobstructed": unob,
                    "height": 1.5,
                })
            })
            .collect();
        std::fs::write(
            conn.join(format!("{scan}_connectivity.json")),
            serde_json::to_string(&entries).unwrap(),
        )
        .unwrap();
        // Object 100·i + k is the k-th thing seen at viewpoint i.
        let object = |i: usize, k: usize| NAMES[(3 * i + 5 * k + s) % NAMES.len()];
        for i in 0..n {
            let seen: serde_json::Map<String, Value> = (0..2)
                .map(|k| {
                    let view = 12 + (3 * i + 4 * k) % 12;
                    (
                        (100 * i + k).to_string(),
                        json!({"name": object(i, k), "visible_pos": [view],
                               "bbox2d": [[100 + 40 * k, 120, 80, 90]]}),
                    )
                })
                .collect();
            std::fs::write(
                bbox.join(format!("{scan}_{}.json", vp(scan, i))),
                json!({ vp(scan, i): seen }).to_string(),
            )
            .unwrap();
        }
        for p in 0..30 {
            let (start, goal) = ((7 * p + s) % n, (11 * p + 3 + 2 * s) % n);
            let goal = if goal == start { (goal + 1) % n } else { goal };
            let k = p % 2;
            let path: Vec<String> = route(start, goal).iter().map(|&i| vp(scan, i)).collect();
            let (name, beside) = (object(goal, k), object(goal, 1 - k));
            let path_id = 1000 * (s + 1) + p;
            let obj = 100 * goal + k;
            records.push(json!({
                "id": format!("{path_id}_{obj}"), "scan": scan, "path_id": path_id,
                "path": path, "heading": 0.0, "objId": obj,
                "instructions": [
                    format!("Go to the {name} beside the {beside} and touch it"),
                    format!("Find the {name} in the room with the {beside}"),
                ],
            }));
        }
    }
    std::fs::write(
        dir.join("REVERIE_val_unseen.json"),
        Value::from(records).to_string(),
    )
    .unwrap();
}

/// An untrained graph policy (its greedy walks wander, which is what moves a memory's
/// options around), written as a checkpoint.
fn graph_policy(dir: &Path, world: &str) -> PathBuf {
    let model = Model::new(ModelConfig {
        kind: PolicyKind::Graph,
        ..ModelConfig::default()
    })
    .unwrap();
    let params = model.init_params(&mut ChaCha8Rng::seed_from_u64(3));
    let path = dir.join("graph-reverie.safetensors");
    save(
        &path,
        &model,
        &params,
        &CheckpointMeta::new(&model, &params, world),
    )
    .unwrap();
    path
}

fn new_session(dir: &Path, learner: LearnerConfig, seed: u64) -> NewSession {
    let world = format!("reverie:{}", dir.display());
    NewSession {
        policy: graph_policy(dir, &world),
        world,
        split: Split::ValUnseen,
        learner,
        rollout: AdaptConfig::default().rollout,
        seed,
        episodes: None,
        checkpoint_every: 10,
        trajectories: None,
        show_truth: true,
    }
}

fn memory(weight: f32, map: bool) -> LearnerConfig {
    LearnerSettings {
        memory: Some("on".into()),
        memory_weight: Some(weight),
        map: map.then(|| "on".into()),
        ..LearnerSettings::default()
    }
    .config()
    .unwrap()
}

/// A person's answer in effect among the last few events (relabelling an early one would
/// re-execute the whole session each time).
fn recent_answer(s: &Session, rng: &mut ChaCha8Rng) -> Option<u64> {
    let recent: Vec<u64> = s
        .events()
        .iter()
        .rev()
        .take(8)
        .filter(|e| matches!(e.action, Action::Success | Action::Fail | Action::Skip))
        .map(|e| e.seq)
        .collect();
    (!recent.is_empty()).then(|| recent[rng.random_range(0..recent.len())])
}

/// Drives `s` to its end with a seeded mix of answers: the truth, success, fail, skip, undo
/// and relabels of recent answers. Returns how many relabels and undos were applied, and how
/// many decisions of the episodes shown memory shaped.
fn drive(s: &mut Session, seed: u64) -> (usize, usize, usize) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (mut relabels, mut undos, mut shaped) = (0, 0, 0);
    let who = Some("tester".to_string());
    for _ in 0..1000 {
        if s.pending().is_none() {
            break;
        }
        shaped += s.pending().map_or(0, |p| p.rollout.shaped.len());
        let x: f32 = rng.random();
        if x < 0.08 {
            let Some(target) = recent_answer(s, &mut rng) else {
                continue;
            };
            let feedback =
                [Some(Feedback::Success), Some(Feedback::Fail), None][rng.random_range(0..3)];
            let seq = s.next_seq();
            match s.apply(Command::Relabel {
                seq,
                target,
                feedback,
                annotator: who.clone(),
            }) {
                Ok(_) => relabels += 1,
                // Undone since, or relabelled to what it was: refused, nothing changed.
                Err(SessionError::NotAnAnswer(_) | SessionError::BadSetting(_)) => {}
                Err(e) => panic!("relabel of event {target}: {e}"),
            }
            continue;
        }
        let d = match x {
            x if x < 0.45 => Decision::Truth,
            x if x < 0.65 => Decision::Success,
            x if x < 0.82 => Decision::Fail,
            x if x < 0.90 => Decision::Skip,
            _ => Decision::Undo,
        };
        let Some(c) = s.command_for(d, who.clone()) else {
            continue;
        };
        match s.apply(c) {
            Ok(_) => undos += usize::from(d == Decision::Undo),
            Err(SessionError::NothingToUndo) => {}
            Err(e) => panic!("{d:?}: {e}"),
        }
    }
    (relabels, undos, shaped)
}

#[test]
fn memory_sessions_on_a_real_scan_take_hundreds_of_mixed_answers_and_stay_exact() {
    let dir = common::scratch("recovery", "memory-world");
    std::fs::create_dir_all(&dir).unwrap();
    write_world(&dir);
    // Weight 3 with the map too (issue 34): undo, relabel, reopen and replay stay exact.
    for (weight, seed, map) in [(1.0, 1, false), (3.0, 2, true), (20.0, 3, false)] {
        let new = new_session(&dir, memory(weight, map), seed);
        let at = dir.join(format!("sessions/w{weight}"));
        let mut s = Session::create(&at, &new).unwrap();
        assert_eq!(s.progress(), (0, 120));
        let (relabels, undos, shaped) = drive(&mut s, seed);
        let events = s.events().len();
        assert!(s.pending().is_none(), "weight {weight}: the stream ends");
        assert!(events >= 150, "weight {weight}: only {events} events");
        assert!(
            relabels >= 5 && undos >= 5,
            "{relabels} relabels, {undos} undos"
        );
        assert!(shaped > 0, "weight {weight}: memory shaped no decision");
        // Exact through reopen and replay.
        let digest = s.params_digest();
        drop(s);
        let again = Session::open(&at).unwrap();
        assert_eq!(again.params_digest(), digest, "weight {weight}: reopened");
        drop(again);
        let r = replay(&at, &mut |_, _| {}, None).unwrap();
        assert_eq!(r.final_params_digest, digest, "weight {weight}: replayed");
    }
}

/// A session on the default synthetic world, behind a worker whose observer panics at the
/// `at`-th event it is shown (a stand-in for any bug on the learner thread).
fn panicking_worker(name: &str, at: usize) -> (Worker, PathBuf) {
    let dir = common::scratch("recovery", name);
    let new = NewSession {
        world: "synth:7".into(),
        split: Split::ValUnseen,
        policy: common::shipped_policy(),
        learner: LearnerConfig::default(),
        rollout: AdaptConfig::default().rollout,
        seed: 4,
        episodes: Some(12),
        checkpoint_every: 2,
        trajectories: None,
        show_truth: true,
    };
    let session = Session::create(&dir, &new).unwrap();
    let mut seen = 0;
    let observer: feedtta::session::Observer = Box::new(move |_, _| {
        seen += 1;
        assert!(seen != at, "the observer's bug at event {at}");
        None
    });
    (Worker::spawn(session, Some(observer)).unwrap(), dir)
}

fn send(w: &Worker, command: Command) -> Outcome {
    let (tx, rx) = mpsc::channel();
    w.send(command.into(), move |o| {
        let _ = tx.send(o);
    });
    rx.recv()
        .expect("every request is answered, a panic or not")
}

fn answer(w: &Worker, feedback: Feedback) -> Outcome {
    let view = w.snapshot().view;
    let episode = view.pending.as_ref().expect("pending").episode.clone();
    send(
        w,
        Command::Feedback {
            episode,
            feedback,
            annotator: Some("tester".into()),
            revealed_goal: false,
            comment: None,
        },
    )
}

#[test]
fn a_panic_on_the_learner_thread_reopens_the_session_from_its_log_and_says_so() {
    let (w, dir) = panicking_worker("panic", 3);
    answer(&w, Feedback::Success).unwrap();
    answer(&w, Feedback::Fail).unwrap();
    // The third event is in the log when the observer panics: it is kept, and said to be.
    let Err(refusal @ Refusal::Recovered { .. }) = answer(&w, Feedback::Success) else {
        panic!("the panic is reported as a recovery");
    };
    let message = refusal.to_string();
    assert!(
        message.contains("the observer's bug at event 3")
            && message.contains("tests/recovery.rs")
            && message.contains("reopened from its log and your answer is in it"),
        "{message}"
    );
    // The session goes on: the next answers are applied and the log holds every one.
    assert!(!w.is_stopped());
    assert_eq!(w.snapshot().view.progress.0, 3);
    answer(&w, Feedback::Fail).unwrap();
    let undo = send(
        &w,
        Command::Undo {
            seq: w.snapshot().view.next_seq,
            annotator: Some("tester".into()),
        },
    );
    undo.unwrap();
    let s = w.shutdown().expect("the session comes back");
    let digest = s.params_digest();
    assert_eq!(s.events().len(), 5);
    drop(s);
    let r = replay(&dir, &mut |_, _| {}, None).unwrap();
    assert_eq!(r.final_params_digest, digest);
}

#[test]
fn a_session_that_cannot_be_reopened_after_a_panic_stops_and_says_why() {
    let (w, dir) = panicking_worker("unreopenable", 2);
    answer(&w, Feedback::Success).unwrap();
    // The log becomes unreadable behind the session's back; the panic then cannot reopen it.
    std::fs::write(dir.join(feedtta::session::EVENTS_FILE), "not json\n").unwrap();
    let Err(Refusal::Failed(message)) = answer(&w, Feedback::Fail) else {
        panic!("a session that cannot be reopened is a failure");
    };
    assert!(
        message.contains("the observer's bug at event 2")
            && message.contains("could not be reopened"),
        "{message}"
    );
    // The thread ends right after its reply.
    for _ in 0..200 {
        if w.is_stopped() {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    assert!(w.is_stopped());
    assert!(matches!(answer(&w, Feedback::Fail), Err(Refusal::Gone)));
}
