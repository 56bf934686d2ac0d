//! The command line: `world` and `render`, their JSON and exit codes.

mod common;
use common::{feedtta, scratch_file, succeeded};

#[test]
fn world_prints_a_summary_and_writes_json() {
    let json = tmp("w.json");
    let out = feedtta()
        .args([
            "world",
            "--world",
            "synth:7",
            "--split",
            "val-unseen",
            "--json",
        ])
        .arg(&json)
        .output()
        .unwrap();
    succeeded(&out);
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(text.contains("val-unseen") && text.contains("mean path length"));
    let j: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
    assert_eq!(j["split"], "val-unseen");
    assert_eq!(j["scenes"], 16);
    assert!(j["instructions"].as_u64().unwrap() >= 2000);
    assert!(j["vocabulary_overlap_with_train"].as_f64().unwrap() < 100.0);
    assert!(!j["words_absent_from_train"].as_array().unwrap().is_empty());
}

#[test]
fn unknown_names_exit_2_with_a_message_naming_them() {
    for (args, name) in [
        (
            vec!["world", "--world", "synth:7", "--split", "no-such-split"],
            "no-such-split",
        ),
        (vec!["world", "--world", "mars"], "mars"),
        (vec!["world", "--world", "synth:x1"], "synth:x1"),
        (
            vec![
                "render",
                "--world",
                "synth:7",
                "--episode",
                "999999_0",
                "--out",
                "/dev/null",
            ],
            "999999_0",
        ),
        (
            vec![
                "render",
                "--world",
                "synth:7",
                "--scene",
                "atlantis",
                "--out",
                "/dev/null",
            ],
            "atlantis",
        ),
        (
            vec![
                "render",
                "--scene",
                "s0t00",
                "--viewpoint",
                "v999",
                "--out",
                "/dev/null",
            ],
            "v999",
        ),
    ] {
        let out = feedtta().args(&args).output().unwrap();
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(name), "{args:?}: {err}");
    }
}

#[test]
fn render_writes_the_start_panorama() {
    let png = tmp("pano.png");
    let out = feedtta()
        .args(["render", "--world", "synth:7", "--episode", "0_0", "--out"])
        .arg(&png)
        .output()
        .unwrap();
    succeeded(&out);
    let bytes = std::fs::read(&png).unwrap();
    assert_eq!(&bytes[1..4], b"PNG");
    let out = feedtta()
        .args([
            "render",
            "--scene",
            "s0u03",
            "--viewpoint",
            "v010",
            "--heading",
            "90",
            "--out",
        ])
        .arg(&png)
        .output()
        .unwrap();
    succeeded(&out);
    assert!(String::from_utf8_lossy(&out.stdout).contains("v010"));
}

#[test]
fn adapt_refuses_bad_learner_settings_before_any_work() {
    for (args, says) in [
        (vec!["--method", "magic"], "magic"),
        (vec!["--reg", "sgr", "--alpha", "0.2"], "alpha"),
        (vec!["--reg", "gs", "--alpha", "-0.2"], "alpha"),
        (
            vec!["--reg", "sgr", "--p", "0.5", "--alpha", "-1"],
            "undefined",
        ),
        (vec!["--oracle", "noisy:2"], "noisy:2"),
        (vec!["--oracle", "human"], "front end"),
        (vec!["--rollout", "sample:-1"], "sample:-1"),
        (vec!["--lr=-1"], "learning rate"),
        (vec!["--baseline", "ema:1.5"], "ema:1.5"),
        (vec!["--order", "backwards"], "backwards"),
        (vec!["--oracle", "team:gt"], "at least two"),
        (
            vec!["--oracle", "team:gt,gt", "--overlap", "3"],
            "--overlap 3",
        ),
        (vec!["--gold-rate", "0.9"], "gold_rate"),
        (vec!["--merge", "vote"], "vote"),
    ] {
        let out = feedtta().arg("adapt").args(&args).output().unwrap();
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(says), "{args:?}: {err}");
    }
}

#[test]
fn session_commands_replay_show_export_and_name_what_is_wrong() {
    let repo = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let recorded = repo.join("sessions/synth7-feedtta-sgr");
    let out = feedtta().arg("replay").arg(&recorded).output().unwrap();
    succeeded(&out);
    assert!(
        String::from_utf8_lossy(&out.stdout)
            .contains("every trajectory and parameter digest matches")
    );
    let out = feedtta()
        .args(["export", "--format", "csv"])
        .arg(&recorded)
        .output()
        .unwrap();
    assert!(out.status.success());
    assert!(String::from_utf8_lossy(&out.stdout).starts_with("session,seq,"));
    let json = tmp("show.json");
    let out = feedtta()
        .args(["session", "show"])
        .arg(&recorded)
        .arg("--json")
        .arg(&json)
        .output()
        .unwrap();
    assert!(out.status.success());
    let j: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
    assert_eq!(j["events"], 63);
    // Recorded without --show-truth and not finished: the truth is withheld (issue 26).
    assert_eq!(j["truth_hidden"], true);
    assert!(j["annotator"].is_null() && j["metrics"].is_null(), "{j}");
    assert!(j["curves"]["cumulative_sr"].as_array().unwrap().is_empty());
    assert!(
        j["curves"]["weight_l1"].as_array().unwrap().len()
            == j["answered"].as_u64().unwrap() as usize
    );
    let root = tmp("sessions-root");
    for (args, needle) in [
        (
            vec!["session", "show", "no-such-session"],
            "no-such-session",
        ),
        (vec!["session", "new", "../escape"], "invalid session name"),
        (vec!["export", "--format", "xml", "sessions/none"], "xml"),
    ] {
        let mut cmd = feedtta();
        cmd.args(&args);
        if args[0] == "session" {
            cmd.arg("--sessions").arg(&root);
        }
        let out = cmd.output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(needle), "{args:?}: {err}");
    }
}

fn tmp(name: &str) -> std::path::PathBuf {
    scratch_file("cli", name)
}

/// With the label settings at their defaults (no budget, `first`, no self-labels, no
/// replay), `adapt` gives what the build before them gave (tests/fixtures, written by
/// 333a79b): every figure the same; only the keys added since (`labels_used`, `predictor`,
/// and per episode `asked`, `guess`, `self_label`) are new.
#[test]
fn default_label_settings_reproduce_the_earlier_report() {
    let out = common::scratch_file("cli", "adapt-default.json");
    let policy = common::shipped_policy();
    let run = common::feedtta()
        .args([
            "adapt",
            "--world",
            "synth:7",
            "--episodes",
            "40",
            "--seed",
            "1",
        ])
        .arg("--policy")
        .arg(&policy)
        .arg("--json")
        .arg(&out)
        .output()
        .unwrap();
    common::succeeded(&run);
    let mut now: serde_json::Value = serde_json::from_slice(&std::fs::read(&out).unwrap()).unwrap();
    let before: serde_json::Value = serde_json::from_slice(
        &std::fs::read(common::repo().join("tests/fixtures/adapt-default-before-labels.json"))
            .unwrap(),
    )
    .unwrap();
    assert_eq!(now["labels_used"], 40);
    let map = now.as_object_mut().unwrap();
    map.remove("labels_used");
    map.remove("predictor");
    // Issue 23's per-house curve is new since the fixture; everything it had is unchanged.
    assert!(map.remove("house_curve").is_some());
    for e in map["per_episode"].as_array_mut().unwrap() {
        let e = e.as_object_mut().unwrap();
        assert_eq!(e.remove("asked"), Some(serde_json::Value::Bool(true)));
        assert_eq!(e.remove("self_label"), Some(serde_json::Value::Null));
        assert!(e.remove("guess").is_some());
    }
    // The policy path is recorded as given; the fixture was written from the repository.
    map["config"]["policy"] = before["config"]["policy"].clone();
    assert_eq!(now, before);
}
/// Issue 24 (rewind): `session branch SRC --at EVENT NEW` makes a session from the recorded
/// one's first events, and says what is wrong with a point past its end.
#[test]
fn session_branch_makes_a_session_from_the_first_events() {
    let repo = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let recorded = repo.join("sessions/synth7-feedtta-sgr");
    let root = tmp("branch-root");
    let _ = std::fs::remove_dir_all(&root);
    let out = feedtta()
        .args(["session", "branch"])
        .arg(&recorded)
        .args(["--at", "10", "ten", "--sessions"])
        .arg(&root)
        .output()
        .unwrap();
    let said = succeeded(&out);
    assert!(
        said.contains("branched") && said.contains("at event 10"),
        "{said}"
    );
    let log = std::fs::read_to_string(root.join("ten/events.jsonl")).unwrap();
    assert_eq!(log.lines().count(), 10);
    let out = feedtta()
        .args(["session", "branch"])
        .arg(&recorded)
        .args(["--at", "100000", "far", "--sessions"])
        .arg(&root)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--at 100000"));
    assert!(!root.join("far").exists());
}

/// Issue 24 (rewind): `session revert NAME --to EVENT`, `session retract NAME --annotator X`
/// and `session reapply` each log one event and say what they did; bad input exits 2.
#[test]
fn session_revert_retract_and_reapply_log_one_event_each() {
    let repo = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let recorded = repo.join("sessions/synth7-feedtta-sgr");
    let root = tmp("rewind-root");
    let _ = std::fs::remove_dir_all(&root);
    let out = feedtta()
        .args(["session", "branch"])
        .arg(&recorded)
        .args(["--at", "12", "work", "--sessions"])
        .arg(&root)
        .output()
        .unwrap();
    succeeded(&out);
    let events = || {
        std::fs::read_to_string(root.join("work/events.jsonl"))
            .unwrap()
            .lines()
            .map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap())
            .collect::<Vec<_>>()
    };
    let who = events()[0]["annotator"].as_str().unwrap().to_string();
    let run = |args: &[&str]| {
        feedtta()
            .args(["session"])
            .args(args)
            .args(["--sessions"])
            .arg(&root)
            .output()
            .unwrap()
    };
    let said = succeeded(&run(&["revert", "work", "--to", "5"]));
    assert!(
        said.contains("reverted to the state after event 5"),
        "{said}"
    );
    assert_eq!(events().last().unwrap()["action"], "revert");
    assert_eq!(events()[12]["params_digest"], events()[4]["params_digest"]);
    let said = succeeded(&run(&["retract", "work", "--annotator", &who]));
    assert!(
        said.contains("retracted") && said.contains("answers made again"),
        "{said}"
    );
    assert_eq!(events().last().unwrap()["action"], "retract");
    let said = succeeded(&run(&["reapply", "work", "--annotator", &who]));
    assert!(said.contains("applied") && said.contains("again"), "{said}");
    let last = events().last().unwrap().clone();
    assert_eq!(
        (last["action"].as_str(), last["subject"].as_str()),
        (Some("reapply"), Some(who.as_str()))
    );
    // Reapplied: the state after the revert again.
    assert_eq!(last["params_digest"], events()[4]["params_digest"]);
    for bad in [
        vec!["revert", "work", "--to", "999"],
        vec!["retract", "work", "--annotator", "nobody"],
    ] {
        let out = run(&bad);
        assert_eq!(out.status.code(), Some(2), "{bad:?}");
    }
    let n = events().len();
    assert_eq!(n, 15, "refusals log nothing");
    let out = feedtta()
        .arg("replay")
        .arg(root.join("work"))
        .output()
        .unwrap();
    succeeded(&out);
}

/// Issue 24: `adapt --oracle team:... --gold-rate R` reports each annotator, prints them,
/// and `--freeze-on-alarm` alone means on (recorded in the report's config).
#[test]
fn adapt_with_a_team_reports_its_annotators() {
    let json = tmp("team.json");
    let out = feedtta()
        .args(["adapt", "--world", "synth:7", "--policy"])
        .arg(common::shipped_policy())
        .args([
            "--oracle",
            "team:gt,gt,inverted",
            "--gold-rate",
            "0.2",
            "--episodes",
            "40",
        ])
        .args(["--freeze-on-alarm", "--seed", "1", "--json"])
        .arg(&json)
        .output()
        .unwrap();
    let said = succeeded(&out);
    assert!(
        said.contains("annotator inverted#3") && said.contains("quarantined"),
        "{said}"
    );
    assert!(said.contains("plasticity alarm"), "{said}");
    let j: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let a = j["annotators"].as_array().unwrap();
    assert_eq!(a.len(), 3);
    assert_eq!(a[2]["gold_accuracy"], 0.0);
    assert!(a[2]["quarantined_at"].is_u64());
    assert_eq!(j["config"]["team"]["freeze_on_alarm"], true);
    assert!(j["health"]["gold_sr"].is_array());
}
