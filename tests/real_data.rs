//! Real scans: the Matterport/R2R/REVERIE loaders and `feedtta eval`.
//!
//! Small fixtures written here check the graph rules, the metrics and every error; with
//! `FEEDTTA_DATA` set (CI sets it) the same code runs on two real val_unseen scans: the
//! shortest-path agent must score SR 100 and a 50-episode adaptation stream must run.

mod common;
use common::{feedtta, succeeded};

use std::path::{Path, PathBuf};

use feedtta::eval::{EvalError, parse_results, score_results};
use feedtta::world::{Goal, Split, World, WorldError};
use serde_json::{Value, json};

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("feedtta-real-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn pose(x: f64, y: f64, z: f64) -> Vec<f64> {
    vec![
        1.0, 0.0, 0.0, x, 0.0, 1.0, 0.0, y, 0.0, 0.0, 1.0, z, 0.0, 0.0, 0.0, 1.0,
    ]
}

/// A scan `fix` of six viewpoints: a-b-c-d in a line 2 m apart (d 3 m up a stair from c),
/// `e` beside `a` but obstructed from it, and `x` not included (its edges must vanish).
fn write_fixture(dir: &Path) {
    let ids = ["a", "b", "c", "d", "e", "x"];
    let pos = [
        (0.0, 0.0, 1.5),
        (2.0, 0.0, 1.5),
        (4.0, 0.0, 1.5),
        (4.0, 2.0, 4.5),
        (0.0, 2.0, 1.5),
        (2.0, 2.0, 1.5),
    ];
    let open = [(0, 1), (1, 2), (2, 3), (1, 4), (0, 5), (4, 5)];
    let entries: Vec<Value> = (0..ids.len())
        .map(|i| {
            let unob: Vec<bool> = (0..ids.len())
                .map(|j| open.contains(&(i, j)) || open.contains(&(j, i)))
                .collect();
            json!({
                "image_id": ids[i],
                "pose": pose(pos[i].0, pos[i].1, pos[i].2),
                "included": ids[i] != "x",
                "visible": unob,
                "unobstructed": unob,
                "height": 1.5,
            })
        })
        .collect();
    let conn = dir.join("connectivity");
    std::fs::create_dir_all(&conn).unwrap();
    std::fs::write(
        conn.join("fix_connectivity.json"),
        serde_json::to_string(&entries).unwrap(),
    )
    .unwrap();
    let r2r = json!([
        {"distance": 4.0, "scan": "fix", "path_id": 7, "path": ["a", "b", "c"], "heading": 1.57,
         "instructions": ["Walk down the hall and stop at the end.", "Go straight to the end."]}
    ]);
    std::fs::write(dir.join("R2R_val_unseen.json"), r2r.to_string()).unwrap();
    let reverie = json!([
        {"id": "7_31", "scan": "fix", "path_id": 7, "path": ["a", "b", "c"], "heading": 1.57,
         "objId": 31, "instructions": ["Go to the end of the hall and touch the lamp."]}
    ]);
    std::fs::write(dir.join("REVERIE_val_unseen.json"), reverie.to_string()).unwrap();
    let bbox = dir.join("BBox");
    std::fs::create_dir_all(&bbox).unwrap();
    // The lamp (31) is seen from c and from d; a chair (32) from a, with no views from b.
    let boxes = [
        (
            "c",
            json!({"c": {"31": {"name": "lamp", "visible_pos": [13, 14], "bbox2d": [[10, 20, 30, 40], [0, 20, 12, 40]]}}}),
        ),
        (
            "d",
            json!({"d": {"31": {"name": "lamp", "visible_pos": [1], "bbox2d": [[100, 100, 50, 60]]}}}),
        ),
        (
            "a",
            json!({"a": {"32": {"name": "chair", "visible_pos": [12], "bbox2d": [[200, 300, 100, 120]]}}}),
        ),
        (
            "b",
            json!({"b": {"32": {"name": "chair", "visible_pos": [], "bbox2d": []}}}),
        ),
    ];
    for (vp, b) in boxes {
        std::fs::write(bbox.join(format!("fix_{vp}.json")), b.to_string()).unwrap();
    }
}

/// The fixture in a directory of its own (`name`), loaded as a `kind` world.
fn fixture_in(kind: &str, name: &str) -> (PathBuf, World) {
    let dir = scratch(name);
    write_fixture(&dir);
    let world = World::from_spec(&format!("{kind}:{}", dir.display())).unwrap();
    (dir, world)
}

fn fixture(kind: &str) -> (PathBuf, World) {
    fixture_in(kind, kind)
}

#[test]
fn graph_keeps_included_viewpoints_and_unobstructed_edges_with_euclidean_lengths() {
    let (_dir, world) = fixture("r2r");
    let scene = world.scene("fix").unwrap();
    let ids: Vec<&str> = scene.viewpoints.iter().map(|v| v.id.as_str()).collect();
    assert_eq!(ids, ["a", "b", "c", "d", "e"]);
    let v = |id: &str| scene.viewpoint_index(id).unwrap();
    assert!(scene.graph.has_edge(v("a"), v("b")));
    assert!(scene.graph.has_edge(v("b"), v("e")));
    assert!(!scene.graph.has_edge(v("a"), v("e")), "obstructed pair");
    assert_eq!(scene.graph.num_edges(), 4, "edges through `x` must vanish");
    assert!((scene.graph.distance(v("a"), v("c")) - 4.0).abs() < 1e-12);
    let stair = (2.0f64 * 2.0 + 3.0 * 3.0).sqrt();
    assert!((scene.graph.distance(v("c"), v("d")) - stair).abs() < 1e-12);
    assert!((scene.graph.distance(v("a"), v("e")) - (2.0 + 8f64.sqrt())).abs() < 1e-12);
    assert_eq!(scene.viewpoints[v("d")].position, [4.0, 2.0, 4.5]);
    let ep = &world.episodes(Split::ValUnseen)[0];
    assert_eq!(ep.instr_id(1), "7_1");
    assert_eq!(world.tasks(Split::ValUnseen).len(), 2);
    assert_eq!(ep.goal, Goal::Viewpoint);
    // The agent sees the BBox objects here too (found beside the episode files).
    assert_eq!(scene.sightings[v("c")].len(), 1);
    assert!(scene.sightings[v("b")].is_empty(), "no views, no sighting");
}

#[test]
fn candidates_follow_the_matterport_view_convention() {
    let (_dir, world) = fixture("r2r");
    let scene = world.scene("fix").unwrap();
    let a = scene.viewpoint_index("a").unwrap();
    let c = feedtta::sim::candidates_at(scene, a, 0.0);
    assert_eq!(c.len(), 1);
    // b is due +x of a: heading 90°, level: view 12 + 3.
    assert!((c[0].heading - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
    assert_eq!(c[0].view, 15);
    let cc = scene.viewpoint_index("c").unwrap();
    let up = feedtta::sim::candidates_at(scene, cc, 0.0)
        .into_iter()
        .find(|k| scene.viewpoints[k.viewpoint].id == "d")
        .unwrap();
    // d is +y and 3 m up over 2 m: heading 0, elevation 56°: the upper row.
    assert_eq!(up.view, 24);
}

#[test]
fn r2r_metrics_and_results_file_errors() {
    let (dir, world) = fixture("r2r");
    let file = dir.join("results.json");
    let entry = |id: &str, path: &[&str]| json!({"instr_id": id, "trajectory": path.iter().map(|v| json!([v, 0.0, 0.0])).collect::<Vec<_>>()});
    // Stop at b: 2 m from c, a success; then a detour over e and back.
    let good = json!([
        entry("7_0", &["a", "b"]),
        entry("7_1", &["a", "b", "e", "b", "c"])
    ]);
    let r = parse_results(&good.to_string(), &file, &world, Split::ValUnseen, false).unwrap();
    let (m, rows) = score_results(&world, Split::ValUnseen, &r);
    assert_eq!(r.missing, 0);
    assert_eq!(m.sr, 100.0);
    assert!((rows[0].score.ne - 2.0).abs() < 1e-12);
    assert!(
        (rows[0].score.spl - 1.0).abs() < 1e-12,
        "SP 4 m over max(TL 2 m, SP 4 m)"
    );
    let tl = 2.0 + 2.0 * 8f64.sqrt() + 2.0;
    assert!((rows[1].score.tl - tl).abs() < 1e-12);
    assert!((rows[1].score.spl - 4.0 / tl).abs() < 1e-12);

    let cases = [
        (json!([entry("7_9", &["a"])]), "7_9", "no instruction"),
        (
            json!([entry("7_0", &["b", "c"])]),
            "7_0",
            "not at the episode's start",
        ),
        (json!([entry("7_0", &["a", "c"])]), "7_0", "not neighbours"),
        (json!([entry("7_0", &["a", "x"])]), "7_0", "not in scan fix"),
        (
            json!([entry("7_0", &["a"]), entry("7_0", &["a"])]),
            "7_0",
            "second entry",
        ),
        (json!([{"instr_id": "7_0"}]), "7_0", "no `trajectory`"),
    ];
    for (doc, id, reason) in &cases {
        let e = parse_results(&doc.to_string(), &file, &world, Split::ValUnseen, false)
            .expect_err(reason);
        let text = e.to_string();
        assert!(
            matches!(e, EvalError::Entry { .. }) && text.contains(id) && text.contains(reason),
            "{text}"
        );
        let lenient =
            parse_results(&doc.to_string(), &file, &world, Split::ValUnseen, true).unwrap();
        assert_eq!(lenient.rejected.len(), 1, "{reason}");
    }
    let e = parse_results(
        "[{\"instr_id\": \"7_0\",",
        &file,
        &world,
        Split::ValUnseen,
        true,
    )
    .unwrap_err();
    assert!(e.to_string().contains("results.json") && e.to_string().contains("line 1"));
}

#[test]
fn reverie_success_is_visibility_and_grounding_compares_ids() {
    let (dir, world) = fixture("reverie");
    let ep = &world.episodes(Split::ValUnseen)[0];
    assert_eq!(ep.instr_id(0), "7_31_0");
    let scene = &world.scenes[ep.scene];
    let Goal::Object { object, obj_id } = &ep.goal else {
        panic!("REVERIE goals are objects")
    };
    assert_eq!(obj_id, "31");
    assert_eq!(scene.objects[*object].category, "lamp");
    let score = |path: &[&str], pred: Value| {
        let doc = json!([{"instr_id": "7_31_0",
            "trajectory": path.iter().map(|v| json!([v, 0, 0])).collect::<Vec<_>>(),
            "predObjId": pred}]);
        let r = parse_results(
            &doc.to_string(),
            &dir.join("r.json"),
            &world,
            Split::ValUnseen,
            false,
        )
        .unwrap();
        score_results(&world, Split::ValUnseen, &r)
            .1
            .remove(0)
            .score
    };
    // d is not the goal viewpoint but sees the lamp: a success.
    let s = score(&["a", "b", "c", "d"], json!(31));
    assert!(s.success && s.rgs == Some(true));
    let s = score(&["a", "b"], json!(31));
    assert!(!s.success && !s.oracle_success);
    assert_eq!(
        s.rgs,
        Some(true),
        "RGS compares ids only, as the REVERIE script does"
    );
    let s = score(&["a", "b", "c", "b"], json!("32"));
    assert!(!s.success && s.oracle_success && s.rgs == Some(false));
    assert_eq!(s.rgspl, Some(0.0));
}

#[test]
fn malformed_and_missing_files_are_named() {
    let dir = scratch("bad");
    write_fixture(&dir);
    let conn = dir.join("connectivity/fix_connectivity.json");
    std::fs::write(&conn, "[{\"image_id\": \"a\",\n \"pose\": [1, 2").unwrap();
    let e = World::from_spec(&format!("r2r:{}", dir.display())).unwrap_err();
    assert!(matches!(e, WorldError::Data { .. }));
    assert!(
        e.to_string().contains("fix_connectivity.json") && e.to_string().contains("line 2"),
        "{e}"
    );
    let empty = scratch("empty");
    let e = World::from_spec(&format!("r2r:{}", empty.display())).unwrap_err();
    assert!(e.to_string().contains("connectivity"), "{e}");
    write_fixture(&empty);
    std::fs::remove_dir_all(empty.join("BBox")).unwrap();
    let e = World::from_spec(&format!("reverie:{}", empty.display())).unwrap_err();
    assert!(e.to_string().contains("BBox"), "{e}");
    let e = World::from_spec(&format!("r2r:{}|color=red", empty.display())).unwrap_err();
    assert!(e.to_string().contains("color=red"), "{e}");
}

#[test]
fn eval_command_writes_metrics_and_rows_and_exits_2_on_bad_entries() {
    let (dir, _) = fixture_in("r2r", "cli");
    let good = dir.join("good.json");
    std::fs::write(
        &good,
        json!([{"instr_id": "7_0", "trajectory": [["a", 0, 0], ["b", 0, 0], ["c", 0, 0]]}])
            .to_string(),
    )
    .unwrap();
    let out_json = dir.join("e.json");
    let out = feedtta()
        .args(["eval", "--world"])
        .arg(format!("r2r:{}", dir.display()))
        .args(["--split", "val_unseen", "--trajectories"])
        .arg(&good)
        .arg("--json")
        .arg(&out_json)
        .output()
        .unwrap();
    succeeded(&out);
    let j: Value = serde_json::from_slice(&std::fs::read(&out_json).unwrap()).unwrap();
    assert_eq!(j["metrics"]["sr"], 100.0);
    assert_eq!(j["missing"], 1);
    assert_eq!(j["episodes"][0]["instr_id"], "7_0");
    let bad = dir.join("bad.json");
    std::fs::write(
        &bad,
        json!([{"instr_id": "7_0", "trajectory": [["a", 0, 0], ["c", 0, 0]]}]).to_string(),
    )
    .unwrap();
    let run = |lenient: bool| {
        let mut c = feedtta();
        c.args(["eval", "--world"])
            .arg(format!("r2r:{}", dir.display()))
            .arg("--trajectories")
            .arg(&bad);
        if lenient {
            c.arg("--lenient");
        }
        c.output().unwrap()
    };
    let out = run(false);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("7_0"));
    let out = run(true);
    assert!(out.status.success());
    assert!(String::from_utf8_lossy(&out.stdout).contains("1 rejected"));
}

/// Two real val_unseen scans (and one train scan to pretrain on), as a directory of their own.
fn real_subset(data: &Path) -> PathBuf {
    let dir = scratch("subset");
    let conn = dir.join("connectivity");
    std::fs::create_dir_all(&conn).unwrap();
    let read =
        |p: PathBuf| -> Vec<Value> { serde_json::from_slice(&std::fs::read(p).unwrap()).unwrap() };
    let mut keep = Vec::new();
    for (split, n) in [("val_unseen", 2), ("train", 1)] {
        let records = read(data.join(format!("r2r/R2R_{split}.json")));
        let mut scans: Vec<String> = records
            .iter()
            .map(|r| r["scan"].as_str().unwrap().to_string())
            .collect();
        scans.sort();
        scans.dedup();
        scans.truncate(n);
        let kept: Vec<&Value> = records
            .iter()
            .filter(|r| scans.iter().any(|s| r["scan"] == **s))
            .collect();
        std::fs::write(
            dir.join(format!("R2R_{split}.json")),
            serde_json::to_string(&kept).unwrap(),
        )
        .unwrap();
        keep.extend(scans);
    }
    for scan in &keep {
        let name = format!("{scan}_connectivity.json");
        std::os::unix::fs::symlink(
            data.join("matterport/connectivity").join(&name),
            conn.join(&name),
        )
        .unwrap();
    }
    dir
}

#[test]
fn real_scans_shortest_agent_scores_sr_100_and_a_50_episode_stream_runs() {
    let Some(data) = std::env::var_os("FEEDTTA_DATA").map(PathBuf::from) else {
        eprintln!("FEEDTTA_DATA unset: the real-data test runs on the fixtures above only");
        return;
    };
    // CI gives it relative to the checkout; the symlinks below need it absolute.
    let data = std::fs::canonicalize(&data)
        .unwrap_or_else(|e| panic!("FEEDTTA_DATA={}: {e}", data.display()));
    let dir = real_subset(&data);
    let world_spec = format!("r2r:{}", dir.display());
    let world = World::from_spec(&world_spec).unwrap();
    assert_eq!(world.scenes_of(Split::ValUnseen).count(), 2);
    // The shortest agent's entries for these two scans.
    let all: Vec<Value> = serde_json::from_slice(
        &std::fs::read(data.join("r2r/val_unseen_shortest_agent.json")).unwrap(),
    )
    .unwrap();
    let ours: Vec<&Value> = all
        .iter()
        .filter(|e| world.find_task(e["instr_id"].as_str().unwrap()).is_ok())
        .collect();
    assert_eq!(ours.len(), world.tasks(Split::ValUnseen).len());
    let results = dir.join("shortest.json");
    std::fs::write(&results, serde_json::to_string(&ours).unwrap()).unwrap();
    let out_json = dir.join("e.json");
    let out = feedtta()
        .args([
            "eval",
            "--world",
            &world_spec,
            "--split",
            "val_unseen",
            "--trajectories",
        ])
        .arg(&results)
        .arg("--json")
        .arg(&out_json)
        .output()
        .unwrap();
    succeeded(&out);
    let j: Value = serde_json::from_slice(&std::fs::read(&out_json).unwrap()).unwrap();
    assert!(
        j["metrics"]["sr"].as_f64().unwrap() > 99.99,
        "{}",
        j["metrics"]
    );
    assert_eq!(j["missing"], 0);

    // Pretrain briefly on the train scan, then adapt on a 50-episode stream.
    let policy = dir.join("base.safetensors");
    let out = feedtta()
        .args(["pretrain", "--world", &world_spec, "--epochs", "1", "--out"])
        .arg(&policy)
        .output()
        .unwrap();
    succeeded(&out);
    let report = dir.join("adapt.json");
    let out = feedtta()
        .args([
            "adapt",
            "--world",
            &world_spec,
            "--episodes",
            "50",
            "--seed",
            "1",
            "--policy",
        ])
        .arg(&policy)
        .arg("--json")
        .arg(&report)
        .output()
        .unwrap();
    succeeded(&out);
    let j: Value = serde_json::from_slice(&std::fs::read(&report).unwrap()).unwrap();
    assert_eq!(j["per_episode"].as_array().unwrap().len(), 50);
    let sr = j["metrics"]["sr"].as_f64().unwrap();
    assert!((0.0..=100.0).contains(&sr));
    let first = &j["per_episode"][0];
    assert!(
        world.find_task(first["instr_id"].as_str().unwrap()).is_ok(),
        "{first}"
    );
}

#[test]
fn external_trajectories_are_labelled_with_the_learner_off_and_replay_exactly() {
    use feedtta::learn::{LearnerConfig, Method};
    use feedtta::session::{Decision, NewSession, Session, SessionFiles, export, replay};
    let (dir, _) = fixture_in("r2r", "ext");
    let results = dir.join("agent.json");
    std::fs::write(
        &results,
        json!([
            {"instr_id": "7_1", "trajectory": [["a", 0, 0], ["a", 1.57, 0], ["b", 1.57, 0]]},
            {"instr_id": "7_0", "trajectory": [["a", 0, 0], ["b", 0, 0], ["c", 0, 0]]}
        ])
        .to_string(),
    )
    .unwrap();
    let policy = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("sessions/synth7-feedtta-sgr/policy.safetensors");
    let new = NewSession {
        world: format!("r2r:{}", dir.display()),
        split: Split::ValUnseen,
        policy,
        learner: LearnerConfig::default(),
        rollout: feedtta::learn::adapt::AdaptConfig::default().rollout,
        seed: 3,
        episodes: None,
        checkpoint_every: 1,
        trajectories: Some(results.clone()),
        show_truth: true,
    };
    let sdir = dir.join("sessions/agent");
    let mut s = Session::create(&sdir, &new).unwrap();
    assert!(s.is_external());
    assert_eq!(s.config().learner.method, Method::None);
    assert_eq!(s.progress(), (0, 2));
    let p = s.pending().unwrap();
    assert_eq!(p.episode.id, "7_1", "file order");
    assert_eq!(p.rollout.path.len(), 3, "turns in place are kept");
    let digest = s.params_digest();
    for d in [
        Decision::Fail,
        Decision::Undo,
        Decision::Success,
        Decision::Fail,
    ] {
        let c = s.command_for(d, Some("tester".into())).unwrap();
        s.apply(c).unwrap();
    }
    assert_eq!(s.params_digest(), digest, "nothing learns");
    assert!(s.pending().is_none());
    drop(s);
    // The copy in the session is what counts: the original may go.
    std::fs::remove_file(&results).unwrap();
    let s = Session::open(&sdir).unwrap();
    assert_eq!(s.progress(), (2, 2));
    drop(s);
    let report = replay(&sdir, &mut |_, _| {}, None).unwrap();
    assert_eq!((report.answers, report.undos), (3, 1));
    let files = SessionFiles::read(&sdir).unwrap();
    let mut out = Vec::new();
    assert_eq!(
        export(
            &files,
            feedtta::session::ExportFormat::Jsonl,
            true,
            &mut out
        )
        .unwrap(),
        2
    );
    let text = String::from_utf8(out).unwrap();
    assert!(text.contains("\"7_1\"") && text.contains("\"success\"") && text.contains("\"fail\""));
    // A tampered copy is refused by name.
    std::fs::write(sdir.join("trajectories.json"), "[]").unwrap();
    let e = Session::open(&sdir).unwrap_err();
    assert!(e.to_string().contains("trajectories.json"), "{e}");
}

/// Issue 23: a session with memory and place inputs on a real-scan fixture (several paths
/// in one scan, so later episodes read what earlier labels left): undo takes back exactly
/// what a label added (the next rollout is the same again), reopening in parts comes back to
/// the same state, and replay re-executes the log bit for bit.
#[test]
fn a_session_with_memory_on_a_real_scan_undoes_reopens_and_replays_exactly() {
    use feedtta::learn::LearnerSettings;
    use feedtta::session::{Decision, NewSession, Session, replay};
    let (dir, _) = fixture_in("r2r", "memory");
    let paths = [
        ["a", "b", "c"],
        ["e", "b", "c"],
        ["c", "b", "a"],
        ["a", "b", "e"],
        ["d", "c", "b"],
        ["b", "c", "d"],
    ];
    let episodes: Vec<Value> = paths
        .iter()
        .enumerate()
        .map(|(i, p)| {
            json!({"distance": 4.0, "scan": "fix", "path_id": 10 + i, "path": p, "heading": 1.57,
                   "instructions": [format!("Walk past the chair and stop by the lamp {i}."),
                                    "Go down the hall to the lamp and wait there."]})
        })
        .collect();
    std::fs::write(
        dir.join("R2R_val_unseen.json"),
        Value::from(episodes).to_string(),
    )
    .unwrap();
    let learner = LearnerSettings {
        memory: Some("on".into()),
        places: Some("on".into()),
        ..LearnerSettings::default()
    }
    .config()
    .unwrap();
    let new = NewSession {
        world: format!("r2r:{}", dir.display()),
        split: Split::ValUnseen,
        policy: Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("sessions/synth7-feedtta-sgr/policy.safetensors"),
        learner,
        rollout: feedtta::learn::adapt::AdaptConfig::default().rollout,
        seed: 5,
        episodes: None,
        checkpoint_every: 3,
        trajectories: None,
        show_truth: true,
    };
    let script = [
        Decision::Success,
        Decision::Success,
        Decision::Fail,
        Decision::Undo,
        Decision::Success,
        Decision::Success,
        Decision::Undo,
        Decision::Undo,
        Decision::Fail,
        Decision::Success,
        Decision::Success,
    ];
    let apply = |s: &mut Session, d: Decision| {
        let c = s.command_for(d, Some("tester".into())).unwrap();
        s.apply(c).unwrap();
    };
    let whole = dir.join("sessions/whole");
    let mut a = Session::create(&whole, &new).unwrap();
    assert_eq!(a.progress(), (0, 12));
    let mut shaped = 0;
    for d in script {
        // Undo gives back the episode exactly as it was before its answer (memory included).
        let before = a.pending().map(|p| p.rollout.clone());
        shaped += before.as_ref().map_or(0, |r| r.shaped.len());
        apply(&mut a, d);
        if d != Decision::Undo {
            apply(&mut a, Decision::Undo);
            assert_eq!(a.pending().map(|p| p.rollout.clone()), before);
            apply(&mut a, d);
        }
    }
    assert!(shaped > 0, "memory shaped some decision of the stream");
    let parts = dir.join("sessions/parts");
    let mut b = Session::create(&parts, &new).unwrap();
    for (i, d) in script.into_iter().enumerate() {
        apply(&mut b, d);
        if i % 2 == 0 {
            drop(b);
            b = Session::open(&parts).unwrap();
        }
    }
    assert_eq!(a.params_digest(), b.params_digest());
    assert_eq!(
        a.pending().map(|p| p.rollout.clone()),
        b.pending().map(|p| p.rollout.clone())
    );
    assert!(
        a.config().learner.memory.is_some(),
        "memory is recorded in the session"
    );
    drop(a);
    drop(b);
    let r = replay(&parts, &mut |_, _| {}, None).unwrap();
    let again = Session::open(&parts).unwrap();
    assert_eq!(r.final_params_digest, again.params_digest());
}
