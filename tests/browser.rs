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
