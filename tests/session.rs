//! The session engine: commands and their refusals, exact undo, resume and replay, crash
//! safety (a real `kill -9` of the binary), bad files, and the recorded sessions.

mod common;
use common::{repo, scratch, shipped_policy as policy, succeeded};

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command as Proc;

use feedtta::learn::LearnerConfig;
use feedtta::learn::adapt::{AdaptConfig, run_adapt};
use feedtta::oracle::{Feedback, OracleSpec};
use feedtta::policy::agent::Agent;
use feedtta::session::{
    Action, Command, Decision, EVENTS_FILE, Event, NewSession, Session, SessionError, SessionFiles,
    TORN_FILE, parse_script, replay,
};
use feedtta::world::{Split, World};

fn settings(episodes: usize, checkpoint_every: usize, seed: u64) -> NewSession {
    NewSession {
        world: "synth:7".into(),
        split: Split::ValUnseen,
        policy: policy(),
        learner: LearnerConfig::default(),
        rollout: AdaptConfig::default().rollout,
        seed,
        episodes: Some(episodes),
        checkpoint_every,
        trajectories: None,
        show_truth: true,
    }
}

fn decide(s: &mut Session, d: Decision) -> Result<Event, SessionError> {
    let c = s.command_for(d, Some("test".into())).expect("pending");
    s.apply(c).cloned()
}

fn run(s: &mut Session, script: &str) {
    for l in parse_script(script, Path::new("inline")).unwrap() {
        decide(s, l.decision).unwrap();
    }
}

/// Every file of a session directory but the lock (which holds the opener's pid).
fn files(dir: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
    let mut out = BTreeMap::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else if p.file_name().unwrap() != "lock" {
                out.insert(p.clone(), std::fs::read(&p).unwrap());
            }
        }
    }
    out
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let p = e.unwrap().path();
        let name = p.file_name().unwrap();
        if name == "lock" {
            continue;
        }
        if p.is_dir() {
            copy_dir(&p, &to.join(name));
        } else {
            std::fs::copy(&p, to.join(name)).unwrap();
        }
    }
}

#[test]
fn answers_must_name_the_pending_episode_and_are_never_applied_twice() {
    let dir = tmp("stale");
    let mut s = Session::create(&dir, &settings(3, 25, 1)).unwrap();
    let first = s.pending().unwrap().episode.clone();
    assert_eq!(first.seq, 1);
    let answer = |episode| Command::Feedback {
        episode,
        feedback: Feedback::Success,
        annotator: Some("tab-a".into()),
        revealed_goal: true,
        comment: None,
    };
    let e = s.apply(answer(first.clone())).unwrap().clone();
    assert_eq!(
        (e.seq, e.action, e.episode_id.as_str()),
        (1, Action::Success, first.id.as_str())
    );
    assert!(e.record.as_ref().unwrap().revealed_goal);
    // The same answer again (a second tab, a retried request) is refused, not re-applied.
    let digest = s.params_digest();
    match s.apply(answer(first.clone())) {
        Err(SessionError::StaleEpisode { pending, got }) => {
            assert_eq!(got, first);
            assert_eq!(pending.unwrap().seq, 2);
        }
        other => panic!("{other:?}"),
    }
    assert_eq!(s.params_digest(), digest);
    assert_eq!(s.events().len(), 1);
    // An undo issued against an older state is refused too.
    assert!(matches!(
        s.apply(Command::Undo {
            seq: 1,
            annotator: None
        }),
        Err(SessionError::StaleUndo {
            next: 2,
            got: 1,
            ..
        })
    ));
    decide(&mut s, Decision::Skip).unwrap();
    decide(&mut s, Decision::Fail).unwrap();
    assert!(s.pending().is_none());
    assert_eq!(s.progress(), (3, 3));
    let seq = s.next_seq();
    let err = s
        .apply(Command::Skip {
            episode: feedtta::session::EpisodeRef {
                id: first.id.clone(),
                seq,
            },
            annotator: None,
            unsure: None,
            comment: None,
        })
        .unwrap_err();
    assert!(
        matches!(err, SessionError::SessionFinished { total: 3 }),
        "{err}"
    );
    // Undo still works on a finished session: the last episode is pending again.
    decide(&mut s, Decision::Undo).unwrap();
    assert_eq!(s.pending().unwrap().index, 2);
}

#[test]
fn undo_restores_the_parameters_exactly_several_times_in_a_row() {
    let dir = tmp("undo");
    let mut s = Session::create(&dir, &settings(20, 3, 2)).unwrap();
    let mut digests = vec![s.params_digest()];
    let mut pendings = vec![s.pending().unwrap().trajectory_digest.clone()];
    for d in [
        Decision::Success,
        Decision::Fail,
        Decision::Truth,
        Decision::Fail,
        Decision::Success,
    ] {
        decide(&mut s, d).unwrap();
        digests.push(s.params_digest());
        pendings.push(s.pending().unwrap().trajectory_digest.clone());
    }
    assert!(
        digests.windows(2).all(|w| w[0] != w[1]),
        "every label updates"
    );
    for k in (0..5).rev() {
        let e = decide(&mut s, Decision::Undo).unwrap();
        assert_eq!(e.params_digest, digests[k]);
        assert_eq!(s.params_digest(), digests[k]);
        // The episode is shown again exactly as it was.
        assert_eq!(s.pending().unwrap().trajectory_digest, pendings[k]);
    }
    assert!(matches!(
        decide(&mut s, Decision::Undo),
        Err(SessionError::NothingToUndo)
    ));
    // Relabelling after undo takes the same path as a fresh session with the new labels.
    run(&mut s, "success\nsuccess\n");
    let twin_dir = tmp("undo-twin");
    let mut twin = Session::create(&twin_dir, &settings(20, 3, 2)).unwrap();
    run(&mut twin, "success\nsuccess\n");
    assert_eq!(s.params_digest(), twin.params_digest());
    drop(s);
    // Reopened, an undo reaching behind the in-memory snapshots rebuilds from checkpoints.
    let mut s = Session::open(&dir).unwrap();
    let e = decide(&mut s, Decision::Undo).unwrap();
    assert_eq!(e.params_digest, digests[1]);
    let e = decide(&mut s, Decision::Undo).unwrap();
    assert_eq!(e.params_digest, digests[0]);
}

#[test]
fn a_session_labelled_by_ground_truth_learns_exactly_as_adapt_does() {
    let dir = tmp("as-adapt");
    let mut s = Session::create(&dir, &settings(12, 25, 3)).unwrap();
    run(&mut s, &"gt\n".repeat(12));
    let world = World::from_spec("synth:7").unwrap();
    let (model, params, _) = feedtta::policy::checkpoint::load(&policy()).unwrap();
    let mut agent = Agent::new(model, world.lexicon.clone(), feedtta::sim::DEFAULT_STEP_CAP);
    let config = AdaptConfig {
        oracle: OracleSpec::Gt,
        episodes: Some(12),
        seed: 3,
        heldout_fraction: 0.0,
        ..AdaptConfig::default()
    };
    let report = run_adapt(
        &world,
        &mut agent,
        &params,
        &config,
        serde_json::Value::Null,
        false,
        &mut |_, _| {},
    )
    .unwrap();
    let summary = s.summary();
    assert_eq!(summary.curves.curves.weight_l1, report.curves.weight_l1);
    assert_eq!(
        summary.curves.curves.cumulative_sr,
        report.curves.cumulative_sr
    );
    let ids: Vec<&str> = s.answers().map(|e| e.episode_id.as_str()).collect();
    let adapt_ids: Vec<&str> = report
        .per_episode
        .iter()
        .map(|r| r.instr_id.as_str())
        .collect();
    assert_eq!(ids, adapt_ids);
}

#[test]
fn reopening_restores_the_state_after_the_last_event_and_replay_agrees() {
    let script = "gt\nskip\nfail\nundo\nsuccess\ngt\ngt\nundo\nundo\nfail\ngt\nskip\ngt\n";
    let whole = tmp("whole");
    let mut a = Session::create(&whole, &settings(30, 4, 4)).unwrap();
    run(&mut a, script);
    let lines: Vec<&str> = script.lines().collect();
    let parts = tmp("parts");
    let mut b = Session::create(&parts, &settings(30, 4, 4)).unwrap();
    for (i, l) in lines.iter().enumerate() {
        run(&mut b, l);
        if i % 3 == 2 {
            drop(b);
            b = Session::open(&parts).unwrap();
            assert_eq!(b.events().len(), i + 1);
            assert_eq!(b.params_digest(), b.events()[i].params_digest);
        }
    }
    assert_eq!(a.params_digest(), b.params_digest());
    let strip = |s: &Session| -> Vec<(u64, Action, String, String)> {
        s.events()
            .iter()
            .map(|e| {
                (
                    e.seq,
                    e.action,
                    e.episode_id.clone(),
                    e.params_digest.clone(),
                )
            })
            .collect()
    };
    assert_eq!(strip(&a), strip(&b));
    drop(b);
    let info = Session::open(&parts).unwrap().resume_info().clone();
    assert!(info.checkpoint.is_some(), "{info:?}");
    assert!(info.reexecuted < 4, "{info:?}");
    let r = replay(&parts, &mut |_, _| {}, None).unwrap();
    assert_eq!(r.final_params_digest, a.params_digest());
    assert_eq!((r.events, r.undos), (13, 3));
}

#[test]
fn a_torn_final_line_is_reported_and_set_aside_not_lost() {
    let dir = tmp("torn");
    let mut s = Session::create(&dir, &settings(10, 25, 5)).unwrap();
    run(&mut s, "gt\ngt\n");
    let digest = s.params_digest();
    drop(s);
    let log = dir.join(EVENTS_FILE);
    let good = std::fs::read(&log).unwrap();
    let torn = b"{\"seq\":3,\"time_ms\":17970";
    let mut bytes = good.clone();
    bytes.extend_from_slice(torn);
    std::fs::write(&log, &bytes).unwrap();
    // Reading (show, export, replay) reports it and moves nothing.
    let f = SessionFiles::read(&dir).unwrap();
    assert_eq!((f.events.len(), f.torn), (2, Some(torn.len())));
    let r = replay(&dir, &mut |_, _| {}, None).unwrap();
    assert!(r.warnings[0].contains("torn"), "{:?}", r.warnings);
    assert_eq!(std::fs::read(&log).unwrap(), bytes);
    // Opening for writing sets it aside and says so.
    let mut s = Session::open(&dir).unwrap();
    let w = &s.resume_info().warnings;
    assert!(
        w.len() == 1 && w[0].contains("line 3 was torn") && w[0].contains(TORN_FILE),
        "{w:?}"
    );
    assert_eq!(std::fs::read(&log).unwrap(), good);
    let side = std::fs::read(dir.join(TORN_FILE)).unwrap();
    assert!(side.starts_with(torn));
    assert_eq!(s.params_digest(), digest);
    decide(&mut s, Decision::Fail).unwrap();
    drop(s);
    assert_eq!(SessionFiles::read(&dir).unwrap().events.len(), 3);
}

#[test]
fn bad_files_are_errors_naming_file_and_line_and_touch_nothing() {
    let base = tmp("bad-base");
    let mut s = Session::create(&base, &settings(20, 2, 6)).unwrap();
    run(&mut s, "gt\nfail\nsuccess\ngt\ngt\n");
    drop(s);
    let case = |name: &str, damage: &dyn Fn(&Path), expect: &[&str]| {
        let dir = tmp(name);
        copy_dir(&base, &dir);
        damage(&dir);
        let before = files(&dir);
        let err = Session::open(&dir).unwrap_err().to_string();
        for e in expect {
            assert!(err.contains(e), "{name}: `{err}` lacks `{e}`");
        }
        assert_eq!(files(&dir), before, "{name} changed files");
    };
    let edit = |file: &'static str, f: fn(String) -> String| {
        move |dir: &Path| {
            let p = dir.join(file);
            let text = std::fs::read_to_string(&p).unwrap();
            std::fs::write(&p, f(text)).unwrap();
        }
    };
    case(
        "bad-json",
        &edit("session.json", |t| {
            t.replacen("\"world\"", "\"world\" 7", 1)
        }),
        &["session.json:", "expected"],
    );
    case(
        "bad-schema",
        &edit("session.json", |t| {
            t.replace("\"schema_version\": 1", "\"schema_version\": 99")
        }),
        &["session.json", "schema_version 99"],
    );
    case(
        "bad-line",
        &edit("events.jsonl", |t| {
            let mut lines: Vec<&str> = t.lines().collect();
            lines[1] = "this is not json";
            lines.join("\n") + "\n"
        }),
        &["events.jsonl:2:", "not an event"],
    );
    case(
        "bad-episode",
        &edit("events.jsonl", |t| {
            let first = t.lines().next().unwrap().to_string();
            let id = first
                .split("\"episode_id\":\"")
                .nth(1)
                .unwrap()
                .split('"')
                .next()
                .unwrap()
                .to_string();
            t.replacen(
                &format!("\"episode_id\":\"{id}\""),
                "\"episode_id\":\"999999_0\"",
                1,
            )
        }),
        &["events.jsonl:1:", "999999_0", "does not exist"],
    );
    case(
        "bad-checkpoint",
        &|dir: &Path| {
            let p = dir.join("checkpoints/00000004.safetensors");
            let mut b = std::fs::read(&p).unwrap();
            let n = b.len();
            b[n - 1] ^= 0x40;
            std::fs::write(&p, b).unwrap();
        },
        &["00000004.safetensors", "digest"],
    );
    // Held open by another process (here: another handle in this one).
    let held = Session::open(&base).unwrap();
    let err = Session::open(&base).unwrap_err();
    assert!(matches!(err, SessionError::Locked { .. }), "{err}");
    assert!(
        err.to_string().contains("lock") && err.to_string().contains("pid"),
        "{err}"
    );
    drop(held);
    Session::open(&base).unwrap();
}

#[test]
fn replay_names_the_first_divergence() {
    let src = repo().join("sessions/synth7-feedtta-sgr");
    let dir = tmp("diverge");
    copy_dir(&src, &dir);
    let log = dir.join(EVENTS_FILE);
    let text = std::fs::read_to_string(&log).unwrap();
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    let third: serde_json::Value = serde_json::from_str(&lines[2]).unwrap();
    let d = third["params_digest"].as_str().unwrap().to_string();
    lines[2] = lines[2].replace(&d, "0000000000000000");
    std::fs::write(&log, lines.join("\n") + "\n").unwrap();
    let err = replay(&dir, &mut |_, _| {}, None).unwrap_err().to_string();
    assert!(
        err.contains("events.jsonl:3:") && err.contains("event 3"),
        "{err}"
    );
}

#[test]
fn recorded_sessions_replay_bit_exactly() {
    let mut n = 0;
    for e in std::fs::read_dir(repo().join("sessions")).unwrap() {
        let dir = e.unwrap().path();
        if !dir.join(EVENTS_FILE).exists() {
            continue;
        }
        let f = SessionFiles::read(&dir).unwrap();
        let r = replay(&dir, &mut |_, _| {}, None).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(r.events, f.events.len());
        assert_eq!(
            &r.final_params_digest,
            &f.events.last().unwrap().params_digest
        );
        n += 1;
    }
    assert!(n >= 2, "at least two recorded sessions");
    let f = SessionFiles::read(&repo().join("sessions/synth7-feedtta-sgr")).unwrap();
    let actions: Vec<Action> = f.events.iter().map(|e| e.action).collect();
    assert!(actions.contains(&Action::Undo) && actions.contains(&Action::Skip));
}

#[test]
fn export_writes_one_record_per_label_in_effect() {
    let dir = repo().join("sessions/synth7-feedtta-sgr");
    let f = SessionFiles::read(&dir).unwrap();
    let labelled = f.summary().labelled;
    let mut out = Vec::new();
    let n = feedtta::session::export(&f, feedtta::session::ExportFormat::Jsonl, true, &mut out)
        .unwrap();
    assert_eq!(n, labelled);
    let text = String::from_utf8(out).unwrap();
    for line in text.lines() {
        let j: serde_json::Value = serde_json::from_str(line).unwrap();
        assert!(j["instr_id"].is_string() && j["trajectory"][0][0].is_string());
        assert!(j["feedback"] == "success" || j["feedback"] == "fail");
        assert!(j["answered_at"].as_str().unwrap().ends_with('Z'));
    }
    let mut csv = Vec::new();
    feedtta::session::export(&f, feedtta::session::ExportFormat::Csv, true, &mut csv).unwrap();
    let csv = String::from_utf8(csv).unwrap();
    assert!(csv.starts_with("session,seq,index,instr_id"));
    assert_eq!(csv.lines().count(), labelled + 1);
}

/// Kills the real binary with SIGKILL at arbitrary instants while it works through a script,
/// restarts it each time, and checks that every restart sees exactly the acknowledged events
/// and that the end state equals an uninterrupted run's.
#[cfg(unix)]
#[test]
fn kill_9_at_any_instant_loses_nothing_acknowledged() {
    let bin = env!("CARGO_BIN_EXE_feedtta");
    let root = tmp("kill");
    std::fs::create_dir_all(&root).unwrap();
    let script = root.join("script.txt");
    let text: String = (0..48)
        .map(|i| match i % 9 {
            4 => "skip\n",
            7 => "undo\n",
            _ => "gt\n",
        })
        .collect();
    std::fs::write(&script, &text).unwrap();
    let dir = root.join("sessions").join("k");
    let args = |new: bool| {
        let mut c = Proc::new(bin);
        c.current_dir(&root);
        if new {
            c.args(["session", "new", "k", "--world", "synth:7", "--seed", "7"])
                .args(["--episodes", "60", "--checkpoint-every", "5", "--policy"])
                .arg(policy());
        } else {
            c.args(["session", "run", "k"]);
        }
        c.arg("--script").arg(&script);
        c.stdout(std::process::Stdio::null());
        c.stderr(std::process::Stdio::piped());
        c
    };
    // Delays (ms) from a small LCG: reproducible, spread over startup, world building,
    // rollouts, appends and checkpoints. The windows scale with the machine: a kill that made
    // no progress (no new event, no session yet) lengthens every later window by half, so a
    // machine that needs seconds to start still gets past its start; after `KILLS` kills the
    // last run finishes unkilled, so a very slow machine ends too, having been killed in
    // every phase it reached.
    const KILLS: usize = 24;
    let mut x: u64 = 12345;
    let mut acknowledged = 0;
    let mut kills = 0;
    let mut progressed = 0;
    let mut scale = 1.0f64;
    loop {
        let existed = dir.join("session.json").exists();
        let mut child = args(!existed).spawn().unwrap();
        if kills >= KILLS {
            let out = child.wait_with_output().unwrap();
            succeeded(&out);
            break;
        }
        x = x
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        let delay = ((150 + (x >> 33) % 900) as f64 * scale) as u64;
        std::thread::sleep(std::time::Duration::from_millis(delay));
        if child.try_wait().unwrap().is_some() {
            let out = child.wait_with_output().unwrap();
            succeeded(&out);
            break;
        }
        child.kill().unwrap(); // SIGKILL
        child.wait().unwrap();
        kills += 1;
        let mut n = 0;
        if dir.join("session.json").exists() {
            let s = Session::open(&dir).unwrap_or_else(|e| panic!("after kill {kills}: {e}"));
            n = s.events().len();
            assert!(n >= acknowledged, "events went from {acknowledged} to {n}");
            if let Some(last) = s.events().last() {
                assert_eq!(s.params_digest(), last.params_digest);
            }
        }
        if n > acknowledged || (!existed && dir.join("session.json").exists()) {
            progressed += 1;
        } else {
            scale *= 1.5;
        }
        acknowledged = n;
    }
    assert!(
        kills >= 2 && progressed >= 1,
        "the test should interrupt the run mid-way ({kills} kills, {progressed} with progress)"
    );
    eprintln!(
        "finished after {kills} kills ({progressed} with progress, windows ×{scale:.2}), {acknowledged} events seen between them"
    );
    let killed = Session::open(&dir).unwrap();
    assert_eq!(killed.events().len(), 48);
    let twin_dir = tmp("kill-twin");
    let mut twin = Session::create(&twin_dir, &settings(60, 5, 7)).unwrap();
    for l in parse_script(&text, &script).unwrap() {
        decide(&mut twin, l.decision).unwrap();
    }
    assert_eq!(killed.params_digest(), twin.params_digest());
}

#[test]
fn a_session_can_move_to_a_worker_thread() {
    fn send<T: Send>() {}
    send::<Session>();
    send::<Event>();
}

#[test]
fn a_failed_undo_changes_nothing() {
    let dir = tmp("failed-undo");
    let mut s = Session::create(&dir, &settings(20, 2, 8)).unwrap();
    run(&mut s, "gt\ngt\ngt\ngt\n");
    drop(s);
    let mut s = Session::open(&dir).unwrap();
    let (digest, pending) = (
        s.params_digest(),
        s.pending().unwrap().trajectory_digest.clone(),
    );
    // Damaged after opening: the undo, which must rebuild from disk, finds out.
    let p = dir.join("checkpoints/00000004.safetensors");
    let mut b = std::fs::read(&p).unwrap();
    let n = b.len();
    b[n - 2] ^= 1;
    std::fs::write(&p, b).unwrap();
    let err = decide(&mut s, Decision::Undo).unwrap_err().to_string();
    assert!(err.contains("00000004.safetensors"), "{err}");
    assert_eq!(s.params_digest(), digest);
    assert_eq!(s.pending().unwrap().trajectory_digest, pending);
    assert_eq!(s.events().len(), 4);
    run(&mut s, "gt\n");
    let twin_dir = tmp("failed-undo-twin");
    let mut twin = Session::create(&twin_dir, &settings(20, 2, 8)).unwrap();
    run(&mut twin, "gt\ngt\ngt\ngt\ngt\n");
    assert_eq!(s.params_digest(), twin.params_digest());
}

fn tmp(name: &str) -> PathBuf {
    scratch("session", name)
}

/// Issue 14, item 1: whatever the settings, an update that would make the parameters (or
/// anything logged) non-finite is refused with a clear error and changes nothing, so the
/// log stays readable. Settings this large are refused at creation; here session.json is
/// edited, as a session written before the bounds existed might hold them.
#[test]
fn an_update_that_would_overflow_is_refused_and_changes_nothing() {
    let dir = tmp("overflow");
    drop(Session::create(&dir, &settings(6, 25, 4)).unwrap());
    let path = dir.join("session.json");
    let mut config: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&path).unwrap()).unwrap();
    config["learner"]["lr"] = serde_json::json!(3.4e38);
    std::fs::write(&path, serde_json::to_string_pretty(&config).unwrap()).unwrap();
    let before = files(&dir);
    let mut s = Session::open(&dir).unwrap();
    let pending = s.pending().unwrap().episode.clone();
    let digest = s.params_digest();
    for _ in 0..3 {
        let e = decide(&mut s, Decision::Fail).unwrap_err();
        assert!(matches!(e, SessionError::NonFinite { .. }), "{e}");
        assert!(e.to_string().contains("non-finite"), "{e}");
        assert_eq!(s.pending().unwrap().episode, pending);
        assert_eq!(s.params_digest(), digest);
    }
    assert_eq!(files(&dir), before, "nothing written");
    // A skip updates nothing and still goes through; the log reads back whole.
    decide(&mut s, Decision::Skip).unwrap();
    drop(s);
    assert!(SessionFiles::read(&dir).is_ok());
    replay(&dir, &mut |_, _| {}, None).unwrap();
}

/// Issue 14, item 5: the lock is taken before the existence check, so of several creators
/// of one name exactly one succeeds, and the others leave the winner's session whole.
#[test]
fn of_concurrent_creators_of_one_name_one_wins_and_nothing_is_lost() {
    let dir = tmp("race");
    let results: Vec<Result<Session, SessionError>> = std::thread::scope(|s| {
        let hs: Vec<_> = (0..4)
            .map(|_| s.spawn(|| Session::create(&dir, &settings(5, 25, 3))))
            .collect();
        hs.into_iter().map(|h| h.join().unwrap()).collect()
    });
    let wins = results.iter().filter(|r| r.is_ok()).count();
    assert_eq!(wins, 1, "{results:?}");
    for r in &results {
        if let Err(e) = r {
            assert!(
                matches!(e, SessionError::Exists(_) | SessionError::Locked { .. }),
                "{e}"
            );
        }
    }
    drop(results);
    let s = Session::open(&dir).expect("the winner's session is whole");
    assert_eq!(s.progress(), (0, 5));
}

/// With `--replay`, the reuse buffer and the success predictor are learner state: undo,
/// reopening (from checkpoints) and replay all come back to the same parameters, and every
/// answered episode carries the predictor's guess.
#[test]
fn label_reuse_and_the_predictor_survive_undo_reopen_and_replay() {
    let mut config = settings(30, 4, 5);
    config.learner.labels.replay = 2;
    let script = "fail\nsuccess\ngt\nfail\nundo\nsuccess\ngt\ngt\nundo\nundo\nfail\ngt\ngt\n";
    let whole = tmp("reuse-whole");
    let mut a = Session::create(&whole, &config).unwrap();
    run(&mut a, script);
    let parts = tmp("reuse-parts");
    let mut b = Session::create(&parts, &config).unwrap();
    for (i, l) in script.lines().enumerate() {
        run(&mut b, l);
        if i % 3 == 1 {
            drop(b);
            b = Session::open(&parts).unwrap();
            assert_eq!(b.params_digest(), b.events()[i].params_digest);
        }
    }
    assert_eq!(a.params_digest(), b.params_digest());
    // Reuse changes the updates: the same labels without it end elsewhere.
    let plain = tmp("reuse-plain");
    let mut c = Session::create(&plain, &settings(30, 4, 5)).unwrap();
    run(&mut c, script);
    assert_ne!(a.params_digest(), c.params_digest());
    let guesses: Vec<f32> = a
        .answers()
        .map(|e| e.record.as_ref().unwrap().success_estimate.unwrap())
        .collect();
    assert!(guesses.iter().all(|g| (0.0..=1.0).contains(g)));
    assert!(guesses.windows(2).any(|w| w[0] != w[1]), "{guesses:?}");
    drop(b);
    let r = replay(&parts, &mut |_, _| {}, None).unwrap();
    assert_eq!(r.final_params_digest, a.params_digest());
}

/// The settings `--budget N` gives (uncertain queries, confident self-labels, the baseline).
fn budgeted(episodes: usize, budget: usize, seed: u64) -> NewSession {
    let learner = feedtta::learn::LearnerSettings {
        budget: Some(budget),
        ..Default::default()
    };
    NewSession {
        learner: learner.config().unwrap(),
        ..settings(episodes, 7, seed)
    }
}

/// A session with a budget shows a person only the episodes it chose to ask: the others
/// are answered by the predictor as events of their own (labelled when it is confident,
/// passed otherwise), never more than the budget is asked, undo goes back to the state
/// before the person's last answer (the predictor's answers after it go with it), and the
/// log reopens and replays to the same parameters.
#[test]
fn a_budgeted_session_asks_only_its_chosen_episodes_and_undo_takes_the_predictors_answers_with_it()
{
    let config = budgeted(90, 12, 3);
    let script = "gt\nfail\ngt\ngt\nundo\nsuccess\ngt\ngt\ngt\nundo\nundo\ngt\ngt\ngt\nskip\ngt\ngt\ngt\ngt\ngt\ngt\ngt\n";
    let dir = tmp("budget-whole");
    let mut s = Session::create(&dir, &config).unwrap();
    // The state a person saw before each answer in effect.
    let mut before: Vec<String> = Vec::new();
    let mut applied = 0;
    for l in parse_script(script, Path::new("inline")).unwrap() {
        let Some(p) = s.pending() else { break };
        assert!(
            p.judged.ask,
            "a person is shown only episodes chosen to ask"
        );
        match l.decision {
            Decision::Undo => {
                let seq = decide(&mut s, l.decision).unwrap().seq;
                assert_eq!(
                    s.params_digest(),
                    before.pop().unwrap(),
                    "undo at event {seq}"
                );
                assert_eq!(s.events().last().unwrap().action, Action::Undo);
            }
            d => {
                before.push(s.params_digest());
                decide(&mut s, d).unwrap();
            }
        }
        applied += 1;
    }
    assert!(
        applied < script.lines().count(),
        "the script ran out before the budget"
    );
    assert!(
        s.pending().is_none(),
        "the budget is spent: the predictor answered the rest"
    );
    let sm = s.summary();
    assert_eq!(sm.answered, 90);
    assert_eq!(sm.labelled + sm.skipped, 12, "{sm:?}");
    assert_eq!(sm.predicted, 90 - 12);
    assert!(
        sm.self_labelled > 0 && sm.self_labelled < sm.predicted,
        "{sm:?}"
    );
    assert!(
        sm.predictor.as_ref().is_some_and(|q| q.judged > 60),
        "{sm:?}"
    );
    for e in s.answers().filter(|e| e.is_auto()) {
        let r = e.record.as_ref().unwrap();
        let g = r.success_estimate.unwrap();
        let c = feedtta::learn::config::BUDGET_SELF_LABEL_CONFIDENCE;
        let expected = match g {
            g if g >= c => Some(Feedback::Success),
            g if g <= 1.0 - c => Some(Feedback::Fail),
            _ => None,
        };
        assert_eq!(r.feedback, expected, "event {} guessed {g}", e.seq);
    }
    // Nobody may answer as the predictor, nor have it answer what a person is asked.
    let (dir2, mut t) = (tmp("budget-refusals"), None);
    t.replace(Session::create(&dir2, &config).unwrap());
    let t = t.as_mut().unwrap();
    let episode = t.pending().unwrap().episode.clone();
    let as_predictor = Command::Skip {
        episode: episode.clone(),
        annotator: Some("predictor".into()),
        unsure: None,
        comment: None,
    };
    assert!(matches!(
        t.apply(as_predictor),
        Err(SessionError::BadSetting(_))
    ));
    let auto = Command::Auto {
        episode: episode.clone(),
    };
    assert!(matches!(t.apply(auto), Err(SessionError::ChosenToAsk(_))));
    assert!(t.events().is_empty());
    // Reopened between lines (from checkpoints) and replayed: the same parameters.
    let parts = tmp("budget-parts");
    let mut b = Session::create(&parts, &config).unwrap();
    for (i, l) in parse_script(script, Path::new("inline"))
        .unwrap()
        .into_iter()
        .take(applied)
        .enumerate()
    {
        decide(&mut b, l.decision).unwrap();
        if i % 4 == 2 {
            drop(b);
            b = Session::open(&parts).unwrap();
        }
    }
    assert_eq!(b.params_digest(), s.params_digest());
    assert_eq!(b.events().len(), s.events().len());
    drop(b);
    let r = replay(&parts, &mut |_, _| {}, None).unwrap();
    assert_eq!(r.final_params_digest, s.params_digest());
}

/// `session new --budget --query entropy --script` interrupted, then finished by `session
/// run` with the whole script, ends where one uninterrupted run does: a script's lines are
/// the person's events, the predictor's are the session's own.
#[test]
fn a_session_with_a_query_rule_replays_from_its_script() {
    let root = tmp("query-script");
    std::fs::create_dir_all(&root).unwrap();
    let whole = "gt\ngt\nfail\ngt\nundo\ngt\nsuccess\ngt\ngt\nskip\ngt\ngt\ngt\n";
    let half: String = whole.lines().take(6).map(|l| format!("{l}\n")).collect();
    std::fs::write(root.join("whole.txt"), whole).unwrap();
    std::fs::write(root.join("half.txt"), half).unwrap();
    let new = |name: &str, script: &str| {
        let out = common::feedtta()
            .current_dir(&root)
            .args([
                "session",
                "new",
                name,
                "--world",
                "synth:7",
                "--episodes",
                "80",
            ])
            .args(["--budget", "11", "--query", "entropy", "--policy"])
            .arg(policy())
            .args(["--script", script])
            .output()
            .unwrap();
        succeeded(&out)
    };
    let digest = |out: &str| out.lines().last().unwrap().to_string();
    let one = digest(&new("one", "whole.txt"));
    new("two", "half.txt");
    let out = common::feedtta()
        .current_dir(&root)
        .args(["session", "run", "two", "--script", "whole.txt"])
        .output()
        .unwrap();
    let text = succeeded(&out);
    assert!(text.contains("skipping the first 6 script lines"), "{text}");
    assert_eq!(digest(&text), one);
    assert!(one.starts_with("parameters "), "{one}");
    let files = SessionFiles::read(&root.join("sessions").join("two")).unwrap();
    let auto = files.events.iter().filter(|e| e.is_auto()).count();
    assert!(auto > 0, "entropy queries left episodes to the predictor");
    let r = replay(&root.join("sessions").join("two"), &mut |_, _| {}, None).unwrap();
    assert_eq!(format!("parameters {}", r.final_params_digest), one);
}

/// Issue 26: ground truth is withheld while a person labels (SR by truth, the base's, the
/// truth and base curves, the person's accuracy, the per-house SR), unless the session was
/// created with `show_truth`, and shows once every episode is answered. The setting is in
/// session.json only when on, so sessions without it keep their bytes.
#[test]
fn ground_truth_is_withheld_until_the_session_ends_unless_shown() {
    let hidden_dir = tmp("truth-hidden");
    let mut hidden = Session::create(
        &hidden_dir,
        &NewSession {
            show_truth: false,
            ..settings(3, 5, 2)
        },
    )
    .unwrap();
    let shown_dir = tmp("truth-shown");
    let mut shown = Session::create(&shown_dir, &settings(3, 5, 2)).unwrap();
    let config = |d: &Path| std::fs::read_to_string(d.join("session.json")).unwrap();
    assert!(!config(&hidden_dir).contains("show_truth"));
    assert!(config(&shown_dir).contains("\"show_truth\": true"));
    run(&mut hidden, "gt\nfail\n");
    run(&mut shown, "gt\nfail\n");
    let (h, s) = (hidden.summary(), shown.summary());
    assert!(h.truth_hidden && !s.truth_hidden);
    assert!(h.metrics.is_none() && h.base_metrics.is_none() && h.annotator.is_none());
    assert!(h.curves.curves.cumulative_sr.is_empty());
    assert!(h.curves.curves.cumulative_base_sr.is_empty());
    assert!(h.house_curve.bins.iter().all(|b| b.sr.is_none()));
    assert!(s.metrics.is_some() && s.annotator.is_some());
    assert_eq!(s.curves.curves.cumulative_sr.len(), 2);
    // What the person labelled stays, the same in both.
    assert_eq!(h.feedback_sr, s.feedback_sr);
    assert_eq!(
        h.curves.curves.cumulative_feedback_sr,
        s.curves.curves.cumulative_feedback_sr
    );
    let view = feedtta::session::View::of(&hidden);
    assert!(view.truth_hidden && view.ground_truth_sr.is_none() && view.base_sr.is_none());
    // The files alone say the same (the web's summary and `session show` read them).
    assert!(
        SessionFiles::read(&hidden_dir)
            .unwrap()
            .summary()
            .truth_hidden
    );
    run(&mut hidden, "skip\n");
    let end = hidden.summary();
    assert!(!end.truth_hidden && end.metrics.is_some(), "{end:?}");
    assert_eq!(end.curves.curves.cumulative_sr.len(), 3);
}

/// Issue 26: changing an earlier label is one logged event; the learner is rebuilt from the
/// state before it, and the session is digest-equal to one that had the new answer from the
/// start (parameters, the pending episode, the curves), also after reopening and replay.
#[test]
fn changing_an_earlier_label_equals_having_given_it_from_the_start() {
    let changed_dir = tmp("relabel-changed");
    let mut changed = Session::create(&changed_dir, &settings(8, 2, 5)).unwrap();
    run(&mut changed, "success\nfail\nskip\nfail\nsuccess\n");
    let direct_dir = tmp("relabel-direct");
    let mut direct = Session::create(&direct_dir, &settings(8, 2, 5)).unwrap();
    run(&mut direct, "success\nsuccess\nskip\nfail\nsuccess\n");
    assert_ne!(changed.params_digest(), direct.params_digest());
    let lines = |d: &Path| {
        std::fs::read_to_string(d.join(EVENTS_FILE))
            .unwrap()
            .lines()
            .count()
    };
    let before = lines(&changed_dir);
    let relabel = |s: &mut Session, target: u64, feedback| {
        let seq = s.next_seq();
        s.apply(Command::Relabel {
            seq,
            target,
            feedback,
            annotator: Some("test".into()),
        })
        .cloned()
    };
    let e = relabel(&mut changed, 2, Some(Feedback::Success)).unwrap();
    assert_eq!(e.action, Action::Relabel);
    assert_eq!(e.redo.len(), 4, "the changed answer and the 3 after it");
    assert_eq!(lines(&changed_dir), before + 1, "one logged event");
    assert_eq!(changed.params_digest(), direct.params_digest());
    let pending = |s: &Session| s.pending().map(|p| p.trajectory_digest.clone());
    assert_eq!(pending(&changed), pending(&direct));
    let feedback = |s: &Session| s.summary().curves.curves.cumulative_feedback_sr;
    assert_eq!(feedback(&changed), feedback(&direct));
    let weights = |s: &Session| s.summary().curves.curves.weight_l1;
    assert_eq!(weights(&changed), weights(&direct));
    let view = feedtta::session::View::of(&changed);
    let said = view.last_event.unwrap();
    assert!(
        said.contains("changed test's fail on") && said.contains("to success"),
        "{said}"
    );
    assert!(said.contains("3 later answers applied again"), "{said}");
    // Only a person's answer in effect can be changed, and only at the event shown.
    assert!(matches!(
        relabel(&mut changed, 99, None),
        Err(SessionError::NotAnAnswer(99))
    ));
    let stale = changed.apply(Command::Relabel {
        seq: 3,
        target: 1,
        feedback: None,
        annotator: None,
    });
    assert!(matches!(stale, Err(SessionError::StaleUndo { .. })));
    // It reopens, replays and undoes like any other event.
    let digest = changed.params_digest();
    drop(changed);
    let mut reopened = Session::open(&changed_dir).unwrap();
    assert_eq!(reopened.params_digest(), digest);
    let r = replay(&changed_dir, &mut |_, _| {}, None).unwrap();
    assert_eq!(
        (r.final_params_digest.as_str(), r.relabels),
        (digest.as_str(), 1)
    );
    run(&mut reopened, "fail\nundo\n");
    run(&mut direct, "fail\nundo\n");
    assert_eq!(reopened.params_digest(), direct.params_digest());
    run(&mut reopened, "undo\n");
    run(&mut direct, "undo\n");
    assert_eq!(reopened.params_digest(), direct.params_digest());
    // A second change, of an answer a relabel made again.
    let e = relabel(&mut reopened, 3, Some(Feedback::Fail)).unwrap();
    assert_eq!(e.redo.len(), 2);
    let other_dir = tmp("relabel-other");
    let mut other = Session::create(&other_dir, &settings(8, 2, 5)).unwrap();
    run(&mut other, "success\nsuccess\nfail\nfail\n");
    assert_eq!(reopened.params_digest(), other.params_digest());
    let r = replay(&changed_dir, &mut |_, _| {}, None).unwrap();
    assert_eq!(r.final_params_digest, other.params_digest());
}

/// Issue 26: after a person's label the session says what its update did to STOP where the
/// agent ended (the same actions replayed under the new parameters); nothing after a skip
/// or an undo. Saying it changes no digest (the replay agrees).
#[test]
fn a_label_reports_what_its_update_did_to_stop_there() {
    let dir = tmp("last-stop");
    let mut s = Session::create(&dir, &settings(6, 3, 4)).unwrap();
    run(&mut s, "success\n");
    let (before, after) = s.last_stop().expect("a label's effect");
    let after = after.expect("the same actions walk the same path");
    assert!((0.0..=1.0).contains(&before) && (0.0..=1.0).contains(&after));
    assert_ne!(before, after, "the update moved STOP's probability");
    // Where the walk ran out of steps the words say so and nothing of STOP (issue 37);
    // where the policy stopped, what the update did to stopping there.
    let said = |s: &Session| feedtta::session::View::of(s).last_answer.unwrap().effect();
    let stopped = |s: &Session| {
        let r = s.answers().last().unwrap().record.clone().unwrap();
        r.steps
            .last()
            .is_some_and(|t| t.action + 1 == t.probs.len())
    };
    assert!(!stopped(&s));
    assert!(
        said(&s).starts_with("it ran out of steps: no STOP to change"),
        "{}",
        said(&s)
    );
    run(&mut s, "success\nsuccess\n");
    assert!(stopped(&s), "the third episode stops");
    assert!(said(&s).starts_with("P(STOP here) "), "{}", said(&s));
    run(&mut s, "skip\n");
    assert_eq!(s.last_stop(), None);
    run(&mut s, "fail\nundo\n");
    assert_eq!(s.last_stop(), None);
    let r = replay(&dir, &mut |_, _| {}, None).unwrap();
    assert_eq!(r.final_params_digest, s.params_digest());
}

/// Issue 24 (rewind): `branch --at N` is a new session whose log is the source's first N
/// lines byte for byte, digest-equal to replaying them; the source is untouched, and a
/// point past the end or an existing name is refused, leaving nothing behind.
#[test]
fn a_branch_at_any_event_is_the_first_events_replayed() {
    let src = tmp("branch-src");
    let mut s = Session::create(&src, &settings(8, 2, 6)).unwrap();
    run(&mut s, "success\nfail\nundo\nskip\nsuccess\n");
    let log = std::fs::read_to_string(src.join(EVENTS_FILE)).unwrap();
    let events: Vec<Event> = log
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let initial = Session::create(&tmp("branch-fresh"), &settings(8, 2, 6))
        .unwrap()
        .params_digest();
    let before = files(&src);
    let mut branches = Vec::new();
    for at in [0usize, 1, 3, 5] {
        let dir = tmp(&format!("branch-at-{at}"));
        let b = Session::branch(&src, at, &dir).unwrap();
        let expected = match at {
            0 => initial.clone(),
            _ => events[at - 1].params_digest.clone(),
        };
        assert_eq!(b.params_digest(), expected, "at {at}");
        let lines: String = log.lines().take(at).map(|l| format!("{l}\n")).collect();
        assert_eq!(
            std::fs::read_to_string(dir.join(EVENTS_FILE)).unwrap(),
            lines
        );
        let from = b.config().branched_from.clone().unwrap();
        assert_eq!((from.session.as_str(), from.at), ("branch-src", at));
        drop(b);
        let r = replay(&dir, &mut |_, _| {}, None).unwrap();
        assert_eq!(r.final_params_digest, expected);
        branches.push(dir);
    }
    assert_eq!(files(&src), before, "the source is only read");
    // At the end it continues exactly as the source does.
    let mut end = Session::open(&branches[3]).unwrap();
    run(&mut end, "fail\n");
    run(&mut s, "fail\n");
    assert_eq!(end.params_digest(), s.params_digest());
    let past = tmp("branch-past");
    assert!(matches!(
        Session::branch(&src, 99, &past),
        Err(SessionError::BadSetting(_))
    ));
    assert!(!past.exists());
    assert!(matches!(
        Session::branch(&src, 1, &branches[1]),
        Err(SessionError::Exists(_))
    ));
}

fn by(s: &mut Session, who: &str, d: Decision) -> Event {
    let c = s.command_for(d, Some(who.into())).expect("pending");
    s.apply(c).unwrap().clone()
}

/// Issue 24 (rewind): a revert puts the state after an earlier event back exactly, as one
/// logged event; an undo right after it takes it back; reopen and replay agree; a stale or
/// out-of-range revert is refused and changes nothing.
#[test]
fn a_revert_is_the_earlier_state_and_undo_takes_it_back() {
    let dir = tmp("revert");
    let mut s = Session::create(&dir, &settings(10, 3, 4)).unwrap();
    let initial = s.params_digest();
    run(&mut s, "success\nfail\nsuccess\nundo\nfail\nsuccess\n");
    let events = s.events().to_vec();
    let state = |s: &Session| {
        (
            s.params_digest(),
            s.pending().map(|p| p.trajectory_digest.clone()),
            s.progress(),
        )
    };
    let before = state(&s);
    let e = s
        .apply(Command::Revert {
            seq: s.next_seq(),
            to: 2,
            annotator: Some("lead".into()),
        })
        .unwrap()
        .clone();
    assert_eq!((e.action, e.undone), (Action::Revert, Some(2)));
    assert_eq!(s.params_digest(), events[1].params_digest);
    // The same as a session given only the first two answers.
    let mut two = Session::create(&tmp("revert-two"), &settings(10, 3, 4)).unwrap();
    run(&mut two, "success\nfail\n");
    assert_eq!(state(&s), state(&two));
    // Refused, nothing changed: stale, and past the end.
    let stale = Command::Revert {
        seq: 3,
        to: 1,
        annotator: None,
    };
    assert!(matches!(
        s.apply(stale),
        Err(SessionError::StaleUndo { .. })
    ));
    let far = Command::Revert {
        seq: s.next_seq(),
        to: 99,
        annotator: None,
    };
    assert!(matches!(s.apply(far), Err(SessionError::BadSetting(_))));
    assert_eq!(state(&s), state(&two));
    drop(s);
    let mut s = Session::open(&dir).unwrap();
    assert_eq!(state(&s), state(&two), "reopened");
    // Undo takes the revert back.
    let undo = s
        .apply(Command::Undo {
            seq: s.next_seq(),
            annotator: Some("lead".into()),
        })
        .unwrap()
        .clone();
    assert_eq!(undo.undone, Some(e.seq));
    assert_eq!(state(&s), before);
    // To the start, then onward from there.
    s.apply(Command::Revert {
        seq: s.next_seq(),
        to: 0,
        annotator: None,
    })
    .unwrap();
    assert_eq!(s.params_digest(), initial);
    run(&mut s, "fail\n");
    let mut fresh = Session::create(&tmp("revert-fresh"), &settings(10, 3, 4)).unwrap();
    run(&mut fresh, "fail\n");
    assert_eq!(state(&s), state(&fresh));
    let digest = s.params_digest();
    drop(s);
    let r = replay(&dir, &mut |_, _| {}, None).unwrap();
    assert_eq!((r.rewinds, r.final_params_digest.clone()), (2, digest));
    assert_eq!(
        Session::open(&dir).unwrap().params_digest(),
        r.final_params_digest
    );
}

/// Issue 24: retracting an annotator is digest-equal to a session in which they skipped every
/// episode (their labels stay in the log), their later answers are withheld too, and
/// reapplying them is digest-equal to never having retracted; reopen and replay are exact.
#[test]
fn retracting_an_annotator_equals_a_session_without_their_labels() {
    use Decision::{Fail as F, Skip, Success as S};
    let turns = [
        ("ana", S),
        ("bo", F),
        ("ana", F),
        ("bo", S),
        ("ana", S),
        ("bo", F),
        ("ana", S),
    ];
    let dir = tmp("retract");
    let mut s = Session::create(&dir, &settings(12, 4, 8)).unwrap();
    let mut skips = Session::create(&tmp("retract-skips"), &settings(12, 4, 8)).unwrap();
    let mut all = Session::create(&tmp("retract-all"), &settings(12, 4, 8)).unwrap();
    for (who, d) in turns {
        by(&mut s, who, d);
        by(&mut all, who, d);
        by(&mut skips, who, if who == "bo" { Skip } else { d });
    }
    assert_ne!(s.params_digest(), skips.params_digest());
    let same = |a: &Session, b: &Session| {
        assert_eq!(a.params_digest(), b.params_digest());
        assert_eq!(
            a.pending().map(|p| &p.trajectory_digest),
            b.pending().map(|p| &p.trajectory_digest)
        );
    };
    let e = s
        .apply(Command::Retract {
            seq: s.next_seq(),
            subject: "bo".into(),
            annotator: Some("lead".into()),
        })
        .unwrap()
        .clone();
    assert_eq!((e.action, e.redo.len()), (Action::Retract, 6));
    assert_eq!(e.subject.as_deref(), Some("bo"));
    same(&s, &skips);
    assert!(s.is_retracted("bo") && !s.is_retracted("ana"));
    // Their labels stay: every one of bo's answers in effect keeps its feedback, withheld.
    let bo: Vec<&Event> = s
        .answers()
        .filter(|a| a.annotator.as_deref() == Some("bo"))
        .collect();
    assert_eq!(bo.len(), 3);
    assert!(
        bo.iter()
            .all(|a| a.is_withheld() && a.action != Action::Skip)
    );
    // A later answer of theirs is withheld as well.
    by(&mut s, "bo", S);
    by(&mut skips, "bo", Skip);
    by(&mut all, "bo", S);
    same(&s, &skips);
    drop(s);
    let mut s = Session::open(&dir).unwrap();
    same(&s, &skips);
    assert!(matches!(
        s.apply(Command::Reapply {
            seq: s.next_seq(),
            subject: "ana".into(),
            annotator: None,
        }),
        Err(SessionError::BadSetting(_))
    ));
    s.apply(Command::Reapply {
        seq: s.next_seq(),
        subject: "bo".into(),
        annotator: Some("lead".into()),
    })
    .unwrap();
    same(&s, &all);
    assert!(!s.is_retracted("bo"));
    let digest = s.params_digest();
    drop(s);
    let r = replay(&dir, &mut |_, _| {}, None).unwrap();
    assert_eq!((r.rewinds, r.final_params_digest), (2, digest));
}

/// Issue 24: on gold episodes a wrong annotator's weight falls and they are quarantined; their
/// later answers stay in the log, not applied; both the summary and their own view say so;
/// the quarantine survives a restart and replay agrees.
#[test]
fn a_wrong_annotator_is_quarantined_on_gold_and_it_survives_a_restart() {
    use feedtta::oracle::Verdict;
    let mut config = settings(40, 5, 3);
    config.learner.team.gold_rate = 0.3;
    let dir = tmp("quarantine");
    let mut s = Session::create(&dir, &config).unwrap();
    let answer = |s: &mut Session, who: &str| {
        let truth = Verdict::of(&s.pending().unwrap().score).success;
        let d = match (who, truth) {
            ("ana", true) | ("bo", false) => Decision::Success,
            _ => Decision::Fail,
        };
        by(s, who, d)
    };
    for i in 0..24 {
        answer(&mut s, if i % 2 == 0 { "ana" } else { "bo" });
    }
    let sm = s.summary();
    let member = |sm: &feedtta::session::Summary, n: &str| {
        sm.annotators.iter().find(|m| m.name == n).unwrap().clone()
    };
    let (ana, bo) = (member(&sm, "ana"), member(&sm, "bo"));
    assert_eq!(
        (ana.gold_accuracy, ana.weight, ana.quarantined_at),
        (Some(100.0), 1.0, None)
    );
    let q = bo.quarantined_at.expect("bo is quarantined");
    assert_eq!((bo.gold_accuracy, bo.weight), (Some(0.0), 0.0));
    // Past the quarantine, bo's answers are logged with their labels and change nothing.
    let theirs: Vec<&Event> = s
        .answers()
        .filter(|e| e.annotator.as_deref() == Some("bo"))
        .collect();
    for e in &theirs[q..] {
        let r = e.record.as_ref().unwrap();
        assert!(r.feedback.is_some() && !r.update.updated, "{e:?}");
        assert_eq!(r.update.weight, Some(0.0));
    }
    let view = feedtta::session::View::of(&s);
    // Told as of GOLD_LAG answers ago and without the label it came at (issue 36: either
    // would say which episode was gold).
    let told = view.own_line(Some("bo")).unwrap();
    assert!(told.contains("as of 10 of your answers ago"), "{told}");
    assert!(!told.contains(&format!("label {q}")), "{told}");
    let bo_answers = s
        .answers()
        .filter(|e| e.annotator.as_deref() == Some("bo"))
        .count();
    // Said once ten of bo's own answers came after it, not before.
    assert_eq!(
        told.contains("quarantined"),
        view.annotators
            .iter()
            .any(|m| m.name == "bo" && m.quarantined_at.is_some()),
        "{told}"
    );
    assert!(bo_answers > 0);
    // One's own gold record on screen lags, so it never says which episode was gold.
    let shown = view.annotators.iter().find(|m| m.name == "ana").unwrap();
    let answers: Vec<&Event> = s.answers().collect();
    let lag = feedtta::session::GOLD_LAG;
    // ... as it was before their own last GOLD_LAG answers (issue 36: others' answers do
    // not move it).
    let theirs: Vec<&&Event> = answers
        .iter()
        .filter(|e| e.annotator.as_deref() == Some("ana"))
        .collect();
    let recent_gold = theirs[theirs.len() - lag..]
        .iter()
        .filter(|e| e.record.as_ref().unwrap().gold)
        .count();
    assert_eq!(shown.gold_answers + recent_gold, ana.gold_answers);
    // Nothing to tell until a gold answer lies before their own last GOLD_LAG.
    let line = view.own_line(Some("ana"));
    assert_eq!(line.is_some(), shown.gold_answers > 0, "{line:?}");
    assert!(line.is_none_or(|l| l.contains("weight 1.00")));
    let before = s.params_digest();
    drop(s);
    let mut s = Session::open(&dir).unwrap();
    assert_eq!(member(&s.summary(), "bo").quarantined_at, Some(q));
    let e = answer(&mut s, "bo");
    assert_eq!(
        s.params_digest(),
        before,
        "still not applied after a restart"
    );
    assert_eq!(e.record.unwrap().update.weight, Some(0.0));
    answer(&mut s, "ana");
    // A person vouches for bo: every answer of theirs is made again at full weight, and they
    // are no longer weighed.
    let frozen_out = s.params_digest();
    let e = s
        .apply(Command::Reapply {
            seq: s.next_seq(),
            subject: "bo".into(),
            annotator: Some("lead".into()),
        })
        .unwrap()
        .clone();
    assert_eq!(e.action, Action::Reapply);
    assert_ne!(s.params_digest(), frozen_out);
    assert!(s.is_trusted("bo"));
    let bo = member(&s.summary(), "bo");
    assert_eq!((bo.quarantined_at, bo.weight), (None, 1.0));
    let e = answer(&mut s, "bo");
    assert!(e.record.as_ref().unwrap().trusted && e.record.unwrap().update.updated);
    let digest = s.params_digest();
    drop(s);
    assert_eq!(
        replay(&dir, &mut |_, _| {}, None)
            .unwrap()
            .final_params_digest,
        digest
    );
    let s = Session::open(&dir).unwrap();
    assert!(
        s.is_trusted("bo") && s.params_digest() == digest,
        "after a restart"
    );
    drop(s);
    // The export carries the gold flag and the weight.
    let files = SessionFiles::read(&dir).unwrap();
    let mut out = Vec::new();
    feedtta::session::export(&files, feedtta::session::ExportFormat::Csv, true, &mut out).unwrap();
    let csv = String::from_utf8(out).unwrap();
    assert!(
        csv.lines()
            .next()
            .unwrap()
            .ends_with("gold,withheld,weight,annotator_gold_accuracy,votes,reason,comment")
    );
    // bo's answers, made again at full weight after the reapply; gold ones flagged.
    assert!(
        csv.lines()
            .any(|l| l.contains(",bo,") && l.ends_with(",true,false,1,,,,")),
        "{csv}"
    );
}

/// Issue 24 (plasticity health): on gold episodes the alarm compares the adapted policy's SR
/// with the base policy's; with `freeze_on_alarm` it stops updates (answers kept, not
/// applied) until a person resumes them. The summary, the view and the curves say so;
/// reopen and replay are exact across the freeze and the resume.
#[test]
fn the_plasticity_alarm_freezes_updates_until_a_person_resumes_them() {
    use feedtta::oracle::Verdict;
    let mut config = settings(60, 5, 2);
    config.learner.lr = 0.05;
    config.learner.team.gold_rate = 0.5;
    config.learner.team.quarantine_below = 0.0;
    config.learner.team.alarm_window = 2;
    config.learner.team.alarm_margin = 0.0;
    config.learner.team.freeze_on_alarm = true;
    let dir = tmp("alarm");
    let mut s = Session::create(&dir, &config).unwrap();
    // Every label wrong: the policy learns to fail.
    let wrong = |s: &mut Session| {
        let truth = Verdict::of(&s.pending().unwrap().score).success;
        by(
            s,
            "eve",
            if truth {
                Decision::Fail
            } else {
                Decision::Success
            },
        )
    };
    let mut n = 0;
    while !s.frozen() {
        wrong(&mut s);
        n += 1;
        assert!(n < 50, "the alarm never fired");
    }
    let at = s.alarm_at().unwrap();
    let h = s.summary().health.unwrap();
    assert!(h.frozen && h.alarm_at == Some(at), "{h:?}");
    let view = feedtta::session::View::of(&s);
    assert!(view.health.as_ref().unwrap().line().contains("frozen"));
    assert!(s.summary().curves.gold_sr.iter().any(Option::is_some));
    // Frozen: answers are logged, nothing moves.
    let digest = s.params_digest();
    for _ in 0..3 {
        let e = wrong(&mut s);
        assert_eq!(e.record.unwrap().update.weight, Some(0.0));
    }
    assert_eq!(s.params_digest(), digest);
    drop(s);
    let mut s = Session::open(&dir).unwrap();
    assert!(s.frozen(), "still frozen after a restart");
    // Not frozen: a resume is refused; frozen: it is logged and the next answer applies.
    let e = s
        .apply(Command::Resume {
            seq: s.next_seq(),
            annotator: Some("lead".into()),
        })
        .unwrap()
        .clone();
    assert_eq!(e.action, Action::Resume);
    assert!(!s.frozen());
    assert!(matches!(
        s.apply(Command::Resume {
            seq: s.next_seq(),
            annotator: None,
        }),
        Err(SessionError::BadSetting(_))
    ));
    drop(s);
    let mut s = Session::open(&dir).unwrap();
    assert!(!s.frozen(), "a pending resume survives a restart");
    let e = by(&mut s, "ana", Decision::Success);
    let r = e.record.unwrap();
    assert!(r.resumed && r.update.updated, "{r:?}");
    assert_ne!(s.params_digest(), digest);
    let last = s.params_digest();
    drop(s);
    let report = replay(&dir, &mut |_, _| {}, None).unwrap();
    assert_eq!(report.final_params_digest, last);
}

/// Issue 24 (overlap): with two people per episode, the first answer is a vote (nothing is
/// learned, the same episode stays pending for the second), one person's second answer is
/// refused, and the second person's answer merges both into one answer: digest-equal to a
/// session given the merged labels by one person. Undo takes back one's own vote; reopen and
/// replay are exact.
#[test]
fn two_people_answer_each_episode_and_the_learner_updates_once() {
    use Decision::{Fail as F, Success as S};
    let mut config = settings(10, 3, 5);
    config.learner.team.overlap = 2;
    let dir = tmp("overlap");
    let mut s = Session::create(&dir, &config).unwrap();
    let mut one = Session::create(&tmp("overlap-one"), &settings(10, 3, 5)).unwrap();
    let digest = s.params_digest();
    let first = s.pending().unwrap().episode.id.clone();
    let v = by(&mut s, "ana", S);
    assert_eq!(v.action, Action::Vote);
    assert_eq!(s.params_digest(), digest, "a vote teaches nothing");
    assert_eq!(
        s.pending().unwrap().episode.id,
        first,
        "the same episode waits"
    );
    assert_eq!(s.pending_votes().len(), 1);
    let c = s.command_for(S, Some("ana".into())).unwrap();
    assert!(matches!(
        s.apply(c),
        Err(SessionError::AlreadyAnswered { .. })
    ));
    let view = feedtta::session::View::of(&s);
    assert!(
        view.waiting_line(Some("ana"))
            .unwrap()
            .starts_with("you answered")
    );
    let e = by(&mut s, "bo", S);
    assert_eq!(
        (e.action, e.annotator.as_deref()),
        (Action::Success, Some("bo"))
    );
    assert_eq!(e.record.as_ref().unwrap().votes.len(), 2);
    by(&mut one, "lead", S);
    assert_eq!(s.params_digest(), one.params_digest());
    // Disagreement with equal weights: no label (a skip).
    by(&mut s, "ana", S);
    let e = by(&mut s, "bo", F);
    assert_eq!(e.action, Action::Skip);
    by(&mut one, "lead", Decision::Skip);
    // A vote undone, then given again; another person cannot undo past it.
    by(&mut s, "bo", F);
    assert!(matches!(
        s.apply(Command::Undo {
            seq: s.next_seq(),
            annotator: Some("cy".into()),
        }),
        Err(SessionError::BadSetting(_))
    ));
    let undo = s
        .apply(Command::Undo {
            seq: s.next_seq(),
            annotator: Some("bo".into()),
        })
        .unwrap()
        .clone();
    assert_eq!(undo.action, Action::Undo);
    assert!(s.pending_votes().is_empty());
    by(&mut s, "bo", F);
    by(&mut s, "ana", F);
    by(&mut one, "lead", F);
    assert_eq!(s.params_digest(), one.params_digest());
    assert_eq!(
        s.pending().map(|p| &p.trajectory_digest),
        one.pending().map(|p| &p.trajectory_digest)
    );
    let sm = s.summary();
    let ana = sm.annotators.iter().find(|m| m.name == "ana").unwrap();
    assert_eq!(ana.labels, 3);
    // Agreement over the three episodes both answered: ana/bo agreed on two of three.
    let a = sm.agreement.as_ref().unwrap();
    assert_eq!((a.episodes, a.pairs.len(), a.pairs[0].items), (3, 1, 3));
    assert!(a.pairs[0].kappa.unwrap() < 1.0);
    let files = SessionFiles::read(&dir).unwrap();
    let mut out = Vec::new();
    feedtta::session::export(&files, feedtta::session::ExportFormat::Csv, true, &mut out).unwrap();
    let csv = String::from_utf8(out).unwrap();
    assert!(csv.contains("ana:success bo:success"), "{csv}");
    drop(s);
    let s = Session::open(&dir).unwrap();
    assert_eq!(s.params_digest(), one.params_digest());
    let d = s.params_digest();
    drop(s);
    let r = replay(&dir, &mut |_, _| {}, None).unwrap();
    assert_eq!((r.final_params_digest, r.answers), (d, 3));
    assert!(r.votes >= 4);
}

/// Issue 35, item 6: the summary an open session keeps (folded one answer at a time, again
/// from the first after an undo, a relabel or a revert) equals the summary folded at once
/// from its files, after every event, with gold episodes, a team and the predictor's guesses.
#[test]
fn the_summary_kept_per_answer_equals_the_summary_folded_from_the_files() {
    let mut config = settings(30, 4, 6);
    config.learner.team.gold_rate = 0.3;
    let dir = tmp("tally");
    let mut s = Session::create(&dir, &config).unwrap();
    let same = |s: &Session| {
        let mut kept = s.summary();
        kept.curves.weight_l1_start = None;
        let folded = SessionFiles::read(&dir).unwrap().summary();
        assert_eq!(kept, folded, "after event {}", s.events().len());
        let view = feedtta::session::View::of(s);
        assert_eq!(view.history.len(), folded.answered);
    };
    let script = [
        ("ana", Decision::Success),
        ("bo", Decision::Fail),
        ("ana", Decision::Skip),
        ("bo", Decision::Undo),
        ("ana", Decision::Truth),
        ("bo", Decision::Truth),
        ("ana", Decision::Fail),
        ("ana", Decision::Undo),
        ("ana", Decision::Undo),
        ("bo", Decision::Success),
        ("ana", Decision::Truth),
        ("bo", Decision::Fail),
    ];
    for (who, d) in script {
        by(&mut s, who, d);
        same(&s);
    }
    let seq = s.next_seq();
    s.apply(Command::Relabel {
        seq,
        target: 5,
        feedback: Some(Feedback::Fail),
        annotator: Some("ana".into()),
    })
    .unwrap();
    same(&s);
    by(&mut s, "bo", Decision::Success);
    same(&s);
    let seq = s.next_seq();
    s.apply(Command::Revert {
        seq,
        to: 6,
        annotator: Some("bo".into()),
    })
    .unwrap();
    same(&s);
    for _ in 0..5 {
        by(&mut s, "ana", Decision::Truth);
        same(&s);
    }
}

/// Issue 36, item 4: a relabel of event 1 writes a small log line (the changed answer and
/// the digest of a file beside the log holding the answers it made again), and everything
/// reads it back whole: reopening, the files-only summary, replay and a branch.
#[test]
fn a_relabel_of_the_first_answer_writes_a_small_line() {
    let n = std::env::var("FEEDTTA_RELABEL_ANSWERS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(if cfg!(debug_assertions) { 120 } else { 1000 });
    let dir = tmp("relabel-small");
    let mut s = Session::create(&dir, &settings(n + 5, 50, 6)).unwrap();
    run(&mut s, &"gt\n".repeat(n));
    let log = dir.join(EVENTS_FILE);
    let before = std::fs::metadata(&log).unwrap().len();
    let seq = s.next_seq();
    let e = s
        .apply(Command::Relabel {
            seq,
            target: 1,
            feedback: None,
            annotator: Some("rev".into()),
        })
        .unwrap()
        .clone();
    assert_eq!(e.redo.len(), n, "in memory, every answer made again");
    let line = std::fs::metadata(&log).unwrap().len() - before;
    eprintln!("a relabel of event 1 of {n} answers: {line} bytes in the log");
    assert!(line < 64 * 1024, "{line} bytes");
    assert!(dir.join(format!("remade/{}.jsonl", e.seq)).exists());
    let (digest, summary) = (s.params_digest(), s.summary());
    drop(s);
    let files = SessionFiles::read(&dir).unwrap();
    assert_eq!(files.events.last().unwrap().redo.len(), n);
    assert_eq!(files.summary().curves.curves, summary.curves.curves);
    let s = Session::open(&dir).unwrap();
    assert_eq!(s.params_digest(), digest);
    drop(s);
    let report = feedtta::session::replay(&dir, &mut |_, _| {}, None).unwrap();
    assert_eq!(report.final_params_digest, digest);
    let b = Session::branch(&dir, files.events.len(), &tmp("relabel-small-branch")).unwrap();
    assert_eq!(b.params_digest(), digest);
    // A damaged file of re-made answers is named, and the log is left as it was.
    let side = dir.join(format!("remade/{}.jsonl", e.seq));
    let mut bytes = std::fs::read(&side).unwrap();
    bytes[10] ^= 1;
    std::fs::write(&side, &bytes).unwrap();
    let err = SessionFiles::read(&dir).unwrap_err().to_string();
    assert!(err.contains("remade/") && err.contains("digest"), "{err}");
}

/// Issue 37, item 8: `unsure` is a skip that says why. It teaches the learner what a skip
/// does (the same digests), keeps its reason and comment through reopening, replay, undo and
/// a change of an earlier answer, and is exported with them.
#[test]
fn an_unsure_answer_is_a_skip_with_a_reason_kept_through_reopen_replay_undo_and_relabel() {
    use feedtta::session::{EpisodeRef, ExportFormat, UnsureReason, export};
    let dir = tmp("unsure");
    let mut s = Session::create(&dir, &settings(8, 2, 3)).unwrap();
    let shown = |s: &Session| -> EpisodeRef { s.pending().unwrap().episode.clone() };
    let e = s
        .apply(Command::Feedback {
            episode: shown(&s),
            feedback: Feedback::Success,
            annotator: Some("ana".into()),
            revealed_goal: false,
            comment: Some("  reached the sofa  ".into()),
        })
        .unwrap()
        .clone();
    assert_eq!(e.comment(), Some("reached the sofa"), "kept trimmed");
    assert_eq!(e.unsure(), None);
    let e = s
        .apply(Command::Skip {
            episode: shown(&s),
            annotator: Some("ana".into()),
            unsure: Some(UnsureReason::BrokenEpisode),
            comment: Some("walks through a wall".into()),
        })
        .unwrap()
        .clone();
    assert_eq!(e.action, Action::Skip);
    assert_eq!(e.record.as_ref().unwrap().feedback, None);
    assert_eq!(e.unsure(), Some(UnsureReason::BrokenEpisode));
    run(&mut s, "unsure:cant_tell\nfail\n");
    // The learner sees skips: a twin answered with plain skips has the same digests.
    let twin_dir = tmp("unsure-twin");
    let mut twin = Session::create(&twin_dir, &settings(8, 2, 3)).unwrap();
    run(&mut twin, "success\nskip\nskip\nfail\n");
    let digests = |s: &Session| -> Vec<String> {
        s.events().iter().map(|e| e.params_digest.clone()).collect()
    };
    assert_eq!(digests(&s), digests(&twin));
    let line = std::fs::read_to_string(dir.join(EVENTS_FILE)).unwrap();
    let second: serde_json::Value = serde_json::from_str(line.lines().nth(1).unwrap()).unwrap();
    assert_eq!(second["record"]["unsure"], "broken_episode");
    assert_eq!(second["record"]["comment"], "walks through a wall");
    // Reopened and replayed: the same events, the same digest.
    let events = s.events().to_vec();
    drop(s);
    let mut s = Session::open(&dir).unwrap();
    assert_eq!(s.events(), &events[..]);
    let r = replay(&dir, &mut |_, _| {}, None).unwrap();
    assert_eq!(r.final_params_digest, s.params_digest());
    // Undo of an unsure answer: the state before it, its episode pending again; given
    // again, the same digests.
    run(&mut s, "undo\nundo\n");
    assert_eq!(s.params_digest(), events[1].params_digest);
    assert_eq!(s.pending().unwrap().episode.id, events[2].episode_id);
    run(&mut s, "unsure:cant_tell\nfail\n");
    assert_eq!(s.params_digest(), events[3].params_digest);
    // A change of the first answer applies the later ones again, reasons and comments kept;
    // the changed answer's own comment was about the old answer and goes.
    let seq = s.next_seq();
    let e = s
        .apply(Command::Relabel {
            seq,
            target: 1,
            feedback: Some(Feedback::Fail),
            annotator: Some("ana".into()),
        })
        .unwrap()
        .clone();
    let notes: Vec<(Option<UnsureReason>, Option<&str>)> =
        e.redo.iter().map(|r| (r.unsure(), r.comment())).collect();
    assert_eq!(
        notes,
        [
            (None, None),
            (
                Some(UnsureReason::BrokenEpisode),
                Some("walks through a wall")
            ),
            (Some(UnsureReason::CantTell), None),
            (None, None),
        ]
    );
    let r = replay(&dir, &mut |_, _| {}, None).unwrap();
    assert_eq!(r.final_params_digest, s.params_digest());
    // The export and the history carry them.
    let f = SessionFiles::read(&dir).unwrap();
    let mut out = Vec::new();
    let n = export(&f, ExportFormat::Jsonl, true, &mut out).unwrap();
    assert_eq!(n, 4, "two labels and two unsure; no bare skip here");
    let rows: Vec<serde_json::Value> = String::from_utf8(out)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(rows[1]["feedback"], "unsure");
    assert_eq!(rows[1]["reason"], "broken_episode");
    assert_eq!(rows[1]["comment"], "walks through a wall");
    assert!(rows[0].get("reason").is_none() && rows[0].get("comment").is_none());
    let mut csv = Vec::new();
    export(&f, ExportFormat::Csv, true, &mut csv).unwrap();
    let csv = String::from_utf8(csv).unwrap();
    assert!(csv.lines().next().unwrap().ends_with(",reason,comment"));
    let unsure_row = csv.lines().nth(2).unwrap();
    assert!(
        unsure_row.contains(",unsure,")
            && unsure_row.ends_with(",broken_episode,walks through a wall"),
        "{unsure_row}"
    );
    let history = f.history();
    assert_eq!(history[1].verdict(), "unsure (broken episode)");
    assert_eq!(history[2].verdict(), "unsure (can't tell)");
    assert!(history[1].describe().ends_with("· “walks through a wall”"));
}

/// A comment is a bounded line: too long, a line break or a control character is refused
/// with an error saying which, and nothing changes.
#[test]
fn a_comment_too_long_or_holding_control_characters_is_refused_and_changes_nothing() {
    use feedtta::session::MAX_COMMENT_CHARS;
    let dir = tmp("comment-bounds");
    let mut s = Session::create(&dir, &settings(3, 25, 1)).unwrap();
    let with = |s: &Session, comment: &str| Command::Skip {
        episode: s.pending().unwrap().episode.clone(),
        annotator: None,
        unsure: None,
        comment: Some(comment.into()),
    };
    let long = "é".repeat(MAX_COMMENT_CHARS + 1);
    for (bad, says) in [
        (long.as_str(), "501 characters; at most 500"),
        ("two\nlines", "U+000A"),
        ("bell\u{7}", "U+0007"),
        ("flip\u{202E}txt", "U+202E"),
    ] {
        let err = s.apply(with(&s, bad)).unwrap_err();
        assert!(matches!(err, SessionError::BadComment(_)), "{err:?}");
        assert!(
            err.to_string().starts_with("comment: ") && err.to_string().contains(says),
            "{err}"
        );
        assert!(s.events().is_empty());
    }
    // At the bound it is kept; a blank one is no comment.
    let e = s.apply(with(&s, &long[2..])).unwrap().clone();
    assert_eq!(
        e.comment().map(|c| c.chars().count()),
        Some(MAX_COMMENT_CHARS)
    );
    let e = s.apply(with(&s, "   ")).unwrap().clone();
    assert_eq!(e.comment(), None);
}

/// Logs written before the `unsure` answer existed read to events that write back the same
/// JSON: the new fields are optional and left out when absent, so old digests hold.
#[test]
fn old_logs_read_and_write_back_unchanged() {
    let mut n = 0;
    for name in ["synth7-feedtta-sgr", "synth7-adam-baseline"] {
        let text =
            std::fs::read_to_string(repo().join("sessions").join(name).join(EVENTS_FILE)).unwrap();
        for line in text.lines() {
            let raw: serde_json::Value = serde_json::from_str(line).unwrap();
            let event: Event = serde_json::from_str(line).unwrap();
            assert_eq!(event.unsure(), None);
            // Through text: f32s are written at their own precision, as the log has them.
            let back: serde_json::Value =
                serde_json::from_str(&serde_json::to_string(&event).unwrap()).unwrap();
            assert_eq!(back, raw, "{name}: {line}");
            n += 1;
        }
    }
    assert!(n > 10);
}

/// With several people per episode, each vote keeps its own reason and comment, the merged
/// answer lists them, and the session replays them exactly.
#[test]
fn each_vote_keeps_its_own_reason_and_comment() {
    use feedtta::session::UnsureReason;
    let mut config = settings(6, 3, 5);
    config.learner.team.overlap = 2;
    let dir = tmp("overlap-notes");
    let mut s = Session::create(&dir, &config).unwrap();
    let episode = s.pending().unwrap().episode.clone();
    let v = s
        .apply(Command::Skip {
            episode: episode.clone(),
            annotator: Some("ana".into()),
            unsure: Some(UnsureReason::UnclearInstruction),
            comment: Some("which door?".into()),
        })
        .unwrap()
        .clone();
    assert_eq!(v.action, Action::Vote);
    assert_eq!(v.unsure(), Some(UnsureReason::UnclearInstruction));
    assert_eq!(v.comment(), Some("which door?"));
    let pending = s.pending().unwrap().episode.clone();
    let e = s
        .apply(Command::Feedback {
            episode: pending,
            feedback: Feedback::Success,
            annotator: Some("bo".into()),
            revealed_goal: false,
            comment: Some("it is the left one".into()),
        })
        .unwrap()
        .clone();
    let votes = &e.record.as_ref().unwrap().votes;
    let notes: Vec<(Option<UnsureReason>, Option<&str>)> = votes
        .iter()
        .map(|v| (v.unsure, v.comment.as_deref()))
        .collect();
    assert_eq!(
        notes,
        [
            (Some(UnsureReason::UnclearInstruction), Some("which door?")),
            (None, Some("it is the left one")),
        ]
    );
    let digest = s.params_digest();
    drop(s);
    let r = replay(&dir, &mut |_, _| {}, None).unwrap();
    assert_eq!(r.final_params_digest, digest);
    let f = SessionFiles::read(&dir).unwrap();
    let mut csv = Vec::new();
    feedtta::session::export(&f, feedtta::session::ExportFormat::Csv, true, &mut csv).unwrap();
    let csv = String::from_utf8(csv).unwrap();
    assert!(csv.contains(",ana:unsure bo:success,"), "{csv}");
}

/// Scripts say `unsure[:REASON]`; a script is told apart from one that skipped there, and
/// `session show` lists the unsure answers with their reasons.
#[test]
fn scripts_answer_unsure_and_session_show_lists_them() {
    let root = tmp("unsure-cli");
    std::fs::create_dir_all(&root).unwrap();
    std::fs::write(
        root.join("s.txt"),
        "success\nunsure:broken_episode\n? ana\nskip\n",
    )
    .unwrap();
    std::fs::write(root.join("skips.txt"), "success\nskip\n").unwrap();
    let out = common::feedtta()
        .current_dir(&root)
        .args([
            "session",
            "new",
            "u",
            "--world",
            "synth:7",
            "--episodes",
            "6",
        ])
        .arg("--policy")
        .arg(policy())
        .args(["--script", "s.txt"])
        .output()
        .unwrap();
    succeeded(&out);
    let out = common::feedtta()
        .current_dir(&root)
        .args(["session", "run", "u", "--script", "skips.txt"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("script line 2 says Skip"), "{err}");
    let out = common::feedtta()
        .current_dir(&root)
        .args(["session", "show", "u"])
        .output()
        .unwrap();
    let text = succeeded(&out);
    assert!(
        text.contains("notes           2 unsure, 0 with a comment"),
        "{text}"
    );
    assert!(
        text.contains("· unsure (broken episode) · script"),
        "{text}"
    );
    assert!(text.contains("· unsure (can't tell) · ana"), "{text}");
    assert!(
        text.contains("1 labelled: 1 success, 0 fail; 3 skipped"),
        "unsure counts as a skip: {text}"
    );
}

/// Issue 37: a change of an earlier label rebuilds the learner, and a later episode rolled
/// out again may walk elsewhere than where its answerer judged it. Exactly those answers
/// wait to be judged again (learned from as skips), so the session is digest-equal to one
/// where they were skipped; judging one again takes it out of the queue; undo, reopen and
/// replay are exact.
#[test]
fn a_relabel_that_moves_later_walks_queues_exactly_those_to_be_judged_again() {
    // A learning rate that moves walks within a dozen answers.
    let lr = 0.05;
    let make = |dir: &Path| {
        let mut n = settings(14, 4, 3);
        n.learner.lr = lr;
        Session::create(dir, &n).unwrap()
    };
    let answers = "success\nfail\nsuccess\nsuccess\nfail\nsuccess\nsuccess\nfail\nsuccess\nsuccess\nfail\nsuccess\n";
    let changed_dir = tmp("judge-again");
    let mut changed = make(&changed_dir);
    run(&mut changed, answers);
    let walks_before: Vec<(u64, String)> = changed
        .answers()
        .map(|e| (e.seq, e.record.as_ref().unwrap().walk()))
        .collect();
    let seq = changed.next_seq();
    let e = changed
        .apply(Command::Relabel {
            seq,
            target: 1,
            feedback: Some(Feedback::Fail),
            annotator: Some("test".into()),
        })
        .cloned()
        .unwrap();
    assert!(e.judge_again);
    // The queue is exactly the later answers whose walk moved.
    let moved: Vec<u64> = e.redo[1..]
        .iter()
        .filter(|x| {
            let before = &walks_before.iter().find(|(s, _)| *s == x.seq).unwrap().1;
            x.record.as_ref().unwrap().walk() != *before
        })
        .map(|x| x.seq)
        .collect();
    let queued: Vec<u64> = changed.judge_again().iter().map(|e| e.seq).collect();
    assert_eq!(queued, moved);
    assert!(!queued.is_empty() && queued.len() < 11, "{queued:?}");
    for x in changed.judge_again() {
        let r = x.record.as_ref().unwrap();
        assert_eq!(r.feedback, None, "learned from as a skip");
        assert!(!r.update.updated);
        assert!(r.stale.is_some());
    }
    let view = feedtta::session::View::of(&changed);
    assert_eq!(
        view.judge_again().map(|h| h.seq).collect::<Vec<_>>(),
        queued
    );
    let said = view.last_event.clone().unwrap();
    assert!(
        said.starts_with(&format!(
            "event {}: {} answers to judge again (their walks moved) · changed test's success",
            e.seq,
            queued.len()
        )),
        "{said}"
    );
    // Digest-equal to a session where the queued answers were skipped.
    let mut direct = make(&tmp("judge-again-direct"));
    let words: Vec<&str> = answers.lines().collect();
    for (k, w) in words.iter().enumerate() {
        let seq = k as u64 + 1;
        let w = match (k, queued.contains(&seq)) {
            (0, _) => "fail",
            (_, true) => "skip",
            _ => w,
        };
        run(&mut direct, &format!("{w}\n"));
    }
    assert_eq!(changed.params_digest(), direct.params_digest());
    let pending = |s: &Session| s.pending().map(|p| p.trajectory_digest.clone());
    assert_eq!(pending(&changed), pending(&direct));
    // An answer after it and its undo leave the queue as it was.
    run(&mut changed, "success\nundo\n");
    let ids = |s: &Session| s.judge_again().iter().map(|e| e.seq).collect::<Vec<_>>();
    assert_eq!(ids(&changed), queued);
    assert_eq!(changed.params_digest(), direct.params_digest());
    // Judged again on its new walk: out of the queue and learned from (its new walk is
    // the one it was judged on, so it is an answer as any other).
    let first = queued[0];
    let seq = changed.next_seq();
    let e = changed
        .apply(Command::Relabel {
            seq,
            target: first,
            feedback: Some(Feedback::Success),
            annotator: Some("test".into()),
        })
        .cloned()
        .unwrap();
    assert!(!ids(&changed).contains(&first));
    let judged = e.redo[0].record.as_ref().unwrap();
    assert_eq!(judged.feedback, Some(Feedback::Success));
    assert!(judged.stale.is_none() && judged.update.updated);
    let queued = ids(&changed);
    // Reopen and replay agree.
    let digest = changed.params_digest();
    drop(changed);
    let reopened = Session::open(&changed_dir).unwrap();
    assert_eq!(reopened.params_digest(), digest);
    assert_eq!(
        reopened
            .judge_again()
            .iter()
            .map(|e| e.seq)
            .collect::<Vec<_>>(),
        queued
    );
    let r = replay(&changed_dir, &mut |_, _| {}, None).unwrap();
    assert_eq!(r.final_params_digest, digest);
}
