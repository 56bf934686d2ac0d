//! The browser annotator in a real browser: the real `feedtta serve` binary, Debian's
//! chromium driven by Playwright (`tests/browser/annotate.mjs`), keyboard shortcuts, the Undo
//! button, a second tab refreshing over SSE, then Ctrl-C and the session's events.jsonl.
//! Needs `/usr/bin/chromium` (or `$CHROMIUM`) and `npm install --prefix tests/browser`;
//! without them the test says so and passes, unless `FEEDTTA_REQUIRE_BROWSER=1` (CI).
//! The screenshot goes to `target/browser-annotate.png`.

mod common;
use common::{Server, succeeded};

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

const TOKEN: &str = "browser-test-token-42";

fn manifest() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn ready() -> Option<PathBuf> {
    let chromium = std::env::var_os("CHROMIUM")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from("/usr/bin/chromium"));
    let playwright = manifest().join("tests/browser/node_modules/playwright-core");
    let ok = chromium.exists() && playwright.exists();
    if !ok && std::env::var_os("FEEDTTA_REQUIRE_BROWSER").is_some() {
        panic!(
            "the browser test needs {} and {} (apt install chromium; npm install --prefix tests/browser)",
            chromium.display(),
            playwright.display()
        );
    }
    ok.then_some(chromium)
}

/// A fresh sessions folder `feedtta-SCRATCH-PID` holding session `name` on synth:7 (seed 1,
/// the shipped policy) with `flags` added, made by the binary as a person would.
fn new_session(scratch: &str, name: &str, flags: &[&str]) -> PathBuf {
    let root = std::env::temp_dir().join(format!("feedtta-{scratch}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    std::fs::create_dir_all(&root).unwrap();
    let policy = manifest().join("sessions/synth7-feedtta-sgr/policy.safetensors");
    let out = Command::new(env!("CARGO_BIN_EXE_feedtta"))
        .args(["session", "new", name, "--world", "synth:7", "--seed", "1"])
        .args(flags)
        .arg("--policy")
        .arg(&policy)
        .arg("--sessions")
        .arg(&root)
        .output()
        .unwrap();
    succeeded(&out);
    root
}

/// Runs browser script `script` on session `session` and returns the one JSON line it
/// prints (what the pages showed); a failing script fails the test with its output.
fn seen_by(chromium: &Path, root: &Path, script: &str, session: &str) -> serde_json::Value {
    let node = drive(chromium, root, script, &[session.as_ref()]).node;
    let stdout = String::from_utf8_lossy(&node.stdout).into_owned();
    assert!(
        node.status.success(),
        "browser script failed:\n{stdout}\n{}",
        String::from_utf8_lossy(&node.stderr)
    );
    serde_json::from_str(stdout.trim().lines().last().unwrap()).unwrap()
}

/// What [`drive`] saw.
struct Driven {
    node: std::process::Output,
    /// How long the script ran.
    elapsed: Duration,
    /// The server's lines after it started.
    rest: Vec<String>,
    status: std::process::ExitStatus,
}

/// Serves the sessions under `root` with the token, runs `node tests/browser/SCRIPT BASE
/// TOKEN ARGS...` against it in `chromium`, then stops the server with Ctrl-C.
fn drive(chromium: &Path, root: &Path, script: &str, args: &[&std::ffi::OsStr]) -> Driven {
    let Server {
        child: mut server,
        base,
        lines,
    } = Server::start(&[
        "--token".as_ref(),
        TOKEN.as_ref(),
        "--sessions".as_ref(),
        root.as_os_str(),
    ]);
    let started = Instant::now();
    let node = Command::new("node")
        .arg(manifest().join("tests/browser").join(script))
        .args([&base, TOKEN])
        .args(args)
        .env("CHROMIUM", chromium)
        .output()
        .unwrap();
    let elapsed = started.elapsed();
    // Ctrl-C: the server finishes what is in flight and says every label is on disk.
    // SAFETY: kill(2) on a child we spawned and still own.
    unsafe {
        libc::kill(server.id() as i32, libc::SIGINT);
    }
    let rest: Vec<String> = lines.map_while(Result::ok).collect();
    let status = server.wait().unwrap();
    Driven {
        node,
        elapsed,
        rest,
        status,
    }
}

#[test]
fn annotate_in_chromium_with_keys_undo_and_a_second_tab() {
    let Some(chromium) = ready() else {
        eprintln!("no chromium or playwright-core here: the browser test is skipped");
        return;
    };
    let root = new_session("browser", "web1", &["--episodes", "10"]);
    // What the first episode's final step shows, computed from the session itself.
    let final_step = {
        let s = feedtta::session::Session::open(&root.join("web1")).unwrap();
        let p = s.pending().unwrap();
        let ep = &s.world().episodes(s.config().split)[p.task.episode];
        let scene = &s.world().scenes[ep.scene];
        let vp = *p.rollout.path.last().unwrap();
        let names: Vec<String> = scene.sightings[vp]
            .iter()
            .filter(|o| !o.views.is_empty())
            .map(|o| scene.objects[o.object].category.clone())
            .collect();
        (p.rollout.path.len(), names)
    };

    let shot = manifest().join("target/browser-annotate.png");
    let Driven {
        node,
        elapsed,
        rest,
        status,
    } = drive(
        &chromium,
        &root,
        "annotate.mjs",
        &["web1".as_ref(), shot.as_os_str()],
    );
    let stdout = String::from_utf8_lossy(&node.stdout).into_owned();
    assert!(
        node.status.success(),
        "browser script failed after {elapsed:?}:\n{stdout}\n{}",
        String::from_utf8_lossy(&node.stderr)
    );
    assert!(status.success(), "server exit {status}: {rest:?}");
    assert!(
        rest.iter()
            .any(|l| l.contains("every acknowledged label is on disk")),
        "{rest:?}"
    );

    let seen: serde_json::Value =
        serde_json::from_str(stdout.trim().lines().last().unwrap()).unwrap();
    assert_eq!(
        seen["errors"],
        serde_json::json!([]),
        "no script errors (CSP included)"
    );
    assert_eq!(
        seen["url_after_token"], "",
        "the token leaves the address bar"
    );
    // Issue 17: it opens on the final step, whose objects are named under the panorama,
    // and Home / End move the scrubber.
    let steps = final_step.0;
    assert_eq!(seen["opened_on"], format!("step {steps} / {steps}"));
    let words = seen["seen_final"].as_str().unwrap();
    // How the episode ended, in the terminal's words (tests/web.rs checks which is which).
    let endings = [
        "the agent stopped here",
        "end of the trajectory (step limit)",
        "the episode ended here",
    ];
    assert!(endings.iter().any(|e| words.contains(e)), "{words}");
    for name in &final_step.1 {
        assert!(words.contains(name.as_str()), "{name} in {words}");
    }
    assert_eq!(seen["after_home"], format!("step 1 / {steps}"));
    assert!(!seen["seen_first"].as_str().unwrap().contains("stopped"));
    assert_eq!(
        seen["step_label"],
        format!("step 2 / {steps}"),
        "→ moved the scrubber"
    );
    assert_eq!(seen["after_end"], format!("step {steps} / {steps}"));
    assert_eq!(seen["other_tab"], "2 / 10 answered");
    // Issue 26: no ground truth on the page while labelling; a name asked once, kept.
    assert_eq!(seen["truth_before"], "at the end");
    assert_eq!(seen["truth_after"], "at the end");
    assert_eq!(seen["truth_series"], 0);
    assert!(
        seen["asked_name"]
            .as_str()
            .unwrap()
            .contains("who is labelling"),
        "{seen}"
    );
    assert_eq!(seen["name_kept"], "ann-1");
    assert_eq!(
        seen["other_name"], "ann-1",
        "the cookie names the second tab too"
    );
    assert!(
        seen["relabelled"]
            .as_str()
            .unwrap()
            .contains("changed ann-1's fail on"),
        "{seen}"
    );
    let log = std::fs::read_to_string(root.join("web1/events.jsonl")).unwrap();
    let actions: Vec<String> = log
        .lines()
        .map(|l| {
            let v: serde_json::Value = serde_json::from_str(l).unwrap();
            v["action"].as_str().unwrap().to_string()
        })
        .collect();
    assert_eq!(actions, ["fail", "success", "undo", "skip", "relabel"]);
    for l in log.lines() {
        let v: serde_json::Value = serde_json::from_str(l).unwrap();
        assert_eq!(v["annotator"], "ann-1", "{l}");
    }
    assert!(shot.exists());
    assert!(elapsed < Duration::from_secs(300));
}

/// Issue 23: a decision memory shaped is said in words on the page, in Chromium.
#[test]
fn a_decision_shaped_by_memory_is_shown_in_chromium() {
    use feedtta::oracle::Feedback;
    use feedtta::session::{Command as SessionCommand, Session};
    let Some(chromium) = ready() else {
        eprintln!("no chromium or playwright-core here: the browser test is skipped");
        return;
    };
    let root = new_session(
        "browser-mem",
        "mem",
        &["--episodes", "80", "--memory", "on"],
    );
    // Answer "success" until memory shapes the pending episode (the session's own lock is
    // released before the server opens it).
    let expected = {
        let mut s = Session::open(&root.join("mem")).unwrap();
        loop {
            let v = feedtta::session::View::of(&s);
            let p = v.pending.expect("memory shaped some episode within 80");
            if !p.memory.is_empty() {
                break p.memory;
            }
            s.apply(SessionCommand::Feedback {
                episode: p.episode.clone(),
                feedback: Feedback::Success,
                annotator: Some("test".into()),
                revealed_goal: false,
                comment: None,
            })
            .unwrap();
        }
    };
    let seen = seen_by(&chromium, &root, "memory.mjs", "mem");
    assert_eq!(seen["errors"], serde_json::json!([]));
    assert_eq!(seen["visible"], true);
    assert_eq!(seen["memory"], serde_json::json!(expected));
    assert!(
        expected[0].starts_with("remembered: success"),
        "{expected:?}"
    );
    std::fs::remove_dir_all(&root).ok();
}

/// Issue 24: two annotators, each in their own browser, on a session that asks two people
/// per episode: both see the same episode, the first answer is a vote that changes nothing,
/// and the learner updates once, after both have answered.
#[test]
fn two_annotators_answer_one_episode_and_the_learner_updates_once_in_chromium() {
    let Some(chromium) = ready() else {
        eprintln!("no chromium or playwright-core here: the browser test is skipped");
        return;
    };
    let root = new_session(
        "browser-overlap",
        "two",
        &["--episodes", "6", "--overlap", "2"],
    );
    let initial = {
        let s = feedtta::session::Session::open(&root.join("two")).unwrap();
        s.params_digest()
    };
    let seen = seen_by(&chromium, &root, "overlap.mjs", "two");
    assert_eq!(seen["errors"], serde_json::json!([]), "{seen}");
    assert_eq!(seen["episode_a"], seen["episode_b"]);
    assert_eq!(
        seen["episode_b_after"], seen["episode_a"],
        "the same episode waits"
    );
    assert!(
        seen["waiting_a"]
            .as_str()
            .unwrap()
            .contains("waiting for 1 more person"),
        "{seen}"
    );
    assert!(
        seen["waiting_b"]
            .as_str()
            .unwrap()
            .contains("ann-a answered"),
        "{seen}"
    );
    assert_eq!(seen["progress_after_a"], "0 / 6 answered");
    assert_eq!(seen["progress_after_b"], "1 / 6 answered");
    let log = std::fs::read_to_string(root.join("two/events.jsonl")).unwrap();
    let events: Vec<serde_json::Value> = log
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(events.len(), 2, "{log}");
    assert_eq!(
        (
            events[0]["action"].as_str(),
            events[0]["annotator"].as_str()
        ),
        (Some("vote"), Some("ann-a"))
    );
    assert_eq!(
        events[0]["params_digest"], initial,
        "a vote changes nothing"
    );
    assert_eq!(events[1]["action"], "success");
    assert_eq!(events[1]["record"]["votes"].as_array().unwrap().len(), 2);
    assert_eq!(
        events[1]["record"]["update"]["updated"], true,
        "one update, after both"
    );
    std::fs::remove_dir_all(&root).ok();
}

/// Issue 37, item 8 (the floor): an `unsure` answer with a reason and a comment, given in
/// the page, is in the export with both; the history page lists it with its instruction.
#[test]
fn an_unsure_answer_with_a_comment_given_in_chromium_lands_in_the_export() {
    let Some(chromium) = ready() else {
        eprintln!("no chromium or playwright-core here: the browser test is skipped");
        return;
    };
    let root = new_session("browser-unsure", "u", &["--episodes", "4"]);
    let seen = seen_by(&chromium, &root, "unsure.mjs", "u");
    assert_eq!(seen["errors"], serde_json::json!([]));
    let episode = seen["episode"].as_str().unwrap();
    let said = seen["said"].as_str().unwrap();
    assert!(said.contains("unsure (broken episode)"), "{said}");
    let row: serde_json::Value =
        serde_json::from_str(seen["jsonl"].as_str().unwrap().lines().next().unwrap()).unwrap();
    assert_eq!(row["instr_id"], episode);
    assert_eq!(row["feedback"], "unsure");
    assert_eq!(row["reason"], "broken_episode");
    assert_eq!(row["comment"], "the door, is \"missing\"");
    // Issue 37 (floor): the history page lists each answer's instruction, to watch again.
    let instruction = seen["instruction"].as_str().unwrap();
    let rows: Vec<&str> = seen["history"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|v| v.as_str())
        .collect();
    assert_eq!(rows.len(), 1, "{rows:?}");
    assert!(rows[0].starts_with(instruction), "{rows:?} / {instruction}");
    assert_eq!(seen["watch"], 1);
    let csv = seen["csv"].as_str().unwrap();
    let line = csv.lines().nth(1).unwrap_or_default();
    assert!(
        line.contains(",unsure,")
            && line.ends_with(",broken_episode,\"the door, is \"\"missing\"\"\""),
        "{csv}"
    );
    // The page's answer is the log's.
    let log = std::fs::read_to_string(root.join("u/events.jsonl")).unwrap();
    let e: serde_json::Value = serde_json::from_str(log.lines().next().unwrap()).unwrap();
    assert_eq!(e["record"]["unsure"], "broken_episode");
    std::fs::remove_dir_all(&root).ok();
}

/// A REVERIE scan `lab` in `dir`: a 4 × 3 grid of viewpoints 1 m apart (level 1, with
/// diagonal edges, so frontiers crowd) and a 3 × 2 grid 3 m up (level 2) reached by a
/// stair from `a20`; every viewpoint sees three objects, some with long names; six
/// episodes (train and val_unseen alike), two of them ending on level 2.
fn write_reverie_fixture(dir: &Path) {
    use serde_json::{Value, json};
    let mut ids = Vec::new();
    let mut pos = Vec::new();
    for j in 0..3 {
        for i in 0..4 {
            ids.push(format!("a{j}{i}"));
            pos.push([f64::from(i), f64::from(j), 1.5]);
        }
    }
    for j in 0..2 {
        for i in 0..3 {
            ids.push(format!("b{j}{i}"));
            pos.push([f64::from(i), f64::from(j) + 3.0, 4.5]);
        }
    }
    let near = |a: usize, b: usize| {
        let (p, q) = (pos[a], pos[b]);
        if (p[2] - q[2]).abs() < 0.1 {
            (p[0] - q[0]).abs().max((p[1] - q[1]).abs()) <= 1.01
        } else {
            let pair = [ids[a].as_str(), ids[b].as_str()];
            pair == ["a20", "b00"] || pair == ["b00", "a20"]
        }
    };
    let entries: Vec<Value> = (0..ids.len())
        .map(|a| {
            let open: Vec<bool> = (0..ids.len()).map(|b| a != b && near(a, b)).collect();
            let p = pos[a];
            json!({"image_id": ids[a], "included": true, "visible": open, "unobstructed": open,
                "height": 1.5,
                "pose": [1, 0, 0, p[0], 0, 1, 0, p[1], 0, 0, 1, p[2], 0, 0, 0, 1]})
        })
        .collect();
    for sub in ["connectivity", "BBox"] {
        std::fs::create_dir_all(dir.join(sub)).unwrap();
    }
    std::fs::write(
        dir.join("connectivity/lab_connectivity.json"),
        serde_json::to_string(&entries).unwrap(),
    )
    .unwrap();
    let names = [
        "table light",
        "kitchen countertop",
        "wall mounted picture frame",
        "chair",
        "bathroom sink",
        "potted plant",
    ];
    let object_of = |k: usize| (k * 3) % names.len();
    for (k, id) in ids.iter().enumerate() {
        let objects: serde_json::Map<String, Value> = (0..3)
            .map(|o| {
                let n = (k * 3 + o) % names.len();
                (
                    (100 + n).to_string(),
                    json!({"name": names[n], "visible_pos": [12 + o, 13 + o],
                        "bbox2d": [[10, 20, 200, 100], [0, 20, 12, 40]]}),
                )
            })
            .collect();
        let file = dir.join(format!("BBox/lab_{id}.json"));
        std::fs::write(file, json!({ id.as_str(): objects }).to_string()).unwrap();
    }
    let paths: [&[&str]; 6] = [
        &["a00", "a01", "a02", "a12"],
        &["a00", "a10", "a20", "b00", "b01"],
        &["a03", "a13", "a23"],
        &["a23", "a22", "a21", "a20", "b00"],
        &["a11", "a12", "a13"],
        &["a02", "a12", "a22"],
    ];
    let episodes: Vec<Value> = paths
        .iter()
        .enumerate()
        .map(|(i, path)| {
            let end = path[path.len() - 1];
            let n = object_of(ids.iter().position(|v| v == end).unwrap());
            let level = if end.starts_with('a') { 1 } else { 2 };
            json!({"id": format!("{i}_{}", 100 + n), "scan": "lab", "path_id": i, "path": path,
                "heading": 0.0, "objId": 100 + n,
                "instructions": [format!("Go to the {} on level {level} and touch it.", names[n])]})
        })
        .collect();
    for split in ["train", "val_unseen"] {
        let file = dir.join(format!("REVERIE_{split}.json"));
        std::fs::write(file, Value::Array(episodes.clone()).to_string()).unwrap();
    }
}

/// Runs `layout.mjs` over the first `episodes` episodes of `session` and checks what it
/// measured: no two markers' or names' boxes overlap at any step, legends at body size, the
/// step lines in words, the maps named by level. Returns the measurements.
fn laid_out_apart(
    chromium: &Path,
    root: &Path,
    session: &str,
    episodes: usize,
) -> serde_json::Value {
    let shot = manifest().join(format!("target/browser-layout-{session}.png"));
    let n = episodes.to_string();
    let args: [&std::ffi::OsStr; 3] = [session.as_ref(), n.as_ref(), shot.as_os_str()];
    let node = drive(chromium, root, "layout.mjs", &args).node;
    let stdout = String::from_utf8_lossy(&node.stdout).into_owned();
    assert!(
        node.status.success(),
        "layout.mjs failed:\n{stdout}\n{}",
        String::from_utf8_lossy(&node.stderr)
    );
    let seen: serde_json::Value =
        serde_json::from_str(stdout.trim().lines().last().unwrap()).unwrap();
    assert_eq!(seen["errors"], serde_json::json!([]), "{seen}");
    assert_eq!(seen["episodes"], episodes, "{seen}");
    assert_eq!(
        seen["overlaps"],
        serde_json::json!([]),
        "boxes overlap: {seen}"
    );
    assert!(
        seen["boxes"].as_u64().unwrap() >= 2 * episodes as u64,
        "{seen}"
    );
    // Issue 37: the legends are the body's size, and the step lines say the policy in words.
    assert!(seen["body_px"].as_f64().unwrap() >= 14.0, "{seen}");
    assert_eq!(seen["legend_px"], seen["body_px"], "{seen}");
    for line in seen["step_lines"].as_array().unwrap() {
        let line = line.as_str().unwrap();
        assert!(!line.contains('['), "a raw vector: {line}");
        assert!(
            !line.contains("took") || line.contains("policy: "),
            "{line}"
        );
    }
    for maps in seen["levels"].as_array().unwrap() {
        let maps = maps.as_array().unwrap();
        assert!(!maps.is_empty(), "{seen}");
        for m in maps {
            assert!(m.as_str().unwrap().starts_with("level "), "{seen}");
        }
    }
    seen
}

/// Issue 37, item 7: on a REVERIE scan with crowded frontiers and two floors, the graph
/// policy's markers and every name on the maps stay apart at every step, each floor's map
/// is named by the level its instruction says, and the step lines say the policy in words.
#[test]
fn markers_and_names_stay_apart_on_a_reverie_scan_in_chromium() {
    let Some(chromium) = ready() else {
        eprintln!("no chromium or playwright-core here: the browser test is skipped");
        return;
    };
    let base = std::env::temp_dir().join(format!("feedtta-layout-rev-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&base);
    let (data, root, cache) = (
        base.join("reverie"),
        base.join("sessions"),
        base.join("cache"),
    );
    for d in [&data, &root, &cache] {
        std::fs::create_dir_all(d).unwrap();
    }
    write_reverie_fixture(&data);
    let world = format!("reverie:{}", data.display());
    let policy = base.join("graph.safetensors");
    let run = |args: &[&std::ffi::OsStr]| {
        let out = Command::new(env!("CARGO_BIN_EXE_feedtta"))
            .args(args)
            .env("FEEDTTA_CACHE", &cache)
            .output()
            .unwrap();
        succeeded(&out);
    };
    run(&[
        "pretrain".as_ref(),
        "--world".as_ref(),
        world.as_ref(),
        "--policy-kind".as_ref(),
        "graph".as_ref(),
        "--epochs".as_ref(),
        "3".as_ref(),
        "--out".as_ref(),
        policy.as_os_str(),
    ]);
    run(&[
        "session".as_ref(),
        "new".as_ref(),
        "lab".as_ref(),
        "--world".as_ref(),
        world.as_ref(),
        "--seed".as_ref(),
        "3".as_ref(),
        "--policy".as_ref(),
        policy.as_os_str(),
        "--sessions".as_ref(),
        root.as_os_str(),
    ]);
    let seen = laid_out_apart(&chromium, &root, "lab", 6);
    assert!(seen["frontier_steps"].as_u64().unwrap() > 0, "{seen}");
    // The episodes whose goal is up the stair show both floors, named as the
    // instructions count ("on level 2").
    let levels = seen["levels"].to_string();
    assert!(
        levels.contains("\"level 1 · the walk starts here"),
        "{levels}"
    );
    assert!(
        levels.contains("\"level 2 · the goal is here\""),
        "{levels}"
    );
    let lines = seen["step_lines"].to_string();
    assert!(lines.contains("on level 1"), "{lines}");
    assert!(lines.contains("policy: "), "{lines}");
    std::fs::remove_dir_all(&base).ok();
}

/// Issue 37, item 7: the same on a synthetic house (rooms named on the map, the shipped
/// policy).
#[test]
fn markers_and_names_stay_apart_on_a_synthetic_house_in_chromium() {
    let Some(chromium) = ready() else {
        eprintln!("no chromium or playwright-core here: the browser test is skipped");
        return;
    };
    let root = new_session("layout-synth", "house", &["--episodes", "6"]);
    let seen = laid_out_apart(&chromium, &root, "house", 6);
    assert!(
        seen["boxes"].as_u64().unwrap() > 6 * 4,
        "room names too: {seen}"
    );
    std::fs::remove_dir_all(&root).ok();
}

/// Issue 37, item 1: a REVERIE session given `|images=` shows the real panorama on its page:
/// the fixture skybox's ceiling and floor colours where the page's picture looks up and down.
#[test]
fn a_reverie_session_with_images_shows_the_fixtures_pixels_in_chromium() {
    use common::scans::{FACE_RGB, Layout, direction, near, write_reverie, write_skybox};
    let Some(chromium) = ready() else {
        eprintln!("no chromium or playwright-core here: the browser test is skipped");
        return;
    };
    let root = std::env::temp_dir().join(format!("feedtta-browser-images-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    let (dir, scans, sessions) = (
        root.join("reverie"),
        root.join("v1/scans"),
        root.join("sessions"),
    );
    std::fs::create_dir_all(&dir).unwrap();
    write_reverie(&dir);
    for vp in ["a", "b", "c"] {
        write_skybox(&scans, vp, Layout::Strip, direction(45.0, 0.0));
    }
    let out = Command::new(env!("CARGO_BIN_EXE_feedtta"))
        .args(["session", "new", "real", "--seed", "1", "--world"])
        .arg(format!("reverie:{}", dir.display()))
        .arg("--images")
        .arg(&scans)
        .arg("--policy")
        .arg(manifest().join("sessions/synth7-feedtta-sgr/policy.safetensors"))
        .arg("--sessions")
        .arg(&sessions)
        .output()
        .unwrap();
    succeeded(&out);
    // The page's picture: 128×96 tiles under a 28-pixel header (text twice the font).
    let (tw, th, top) = (128, 96, 28);
    let probes: Vec<[u32; 2]> = (0..12)
        .flat_map(|c| {
            [
                [c * tw + tw / 2, top + 3],
                [c * tw + tw / 2, top + 3 * th - 3],
            ]
        })
        .collect();
    let node = drive(
        &chromium,
        &sessions,
        "pano.mjs",
        &[
            "real".as_ref(),
            serde_json::to_string(&probes).unwrap().as_ref(),
        ],
    )
    .node;
    let stdout = String::from_utf8_lossy(&node.stdout).into_owned();
    assert!(
        node.status.success(),
        "browser script failed:\n{stdout}\n{}",
        String::from_utf8_lossy(&node.stderr)
    );
    let seen: serde_json::Value =
        serde_json::from_str(stdout.trim().lines().last().unwrap()).unwrap();
    assert_eq!(seen["errors"], serde_json::json!([]));
    assert_eq!(seen["size"], serde_json::json!([1536, 344]));
    assert_eq!(seen["visible"], true);
    let pixels: Vec<[u8; 3]> = serde_json::from_value(seen["pixels"].clone()).unwrap();
    for (i, p) in pixels.iter().enumerate() {
        let (what, face) = if i % 2 == 0 { ("up", 0) } else { ("down", 5) };
        assert!(
            near(*p, FACE_RGB[face], 30),
            "column {} looking {what}: {p:?}, the skybox's {:?}",
            i / 2,
            FACE_RGB[face]
        );
    }
    std::fs::remove_dir_all(&root).ok();
}
