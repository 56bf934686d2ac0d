//! Rerun recordings checked with the official tools (`rerun-sdk==0.36.3` from PyPI, matching
//! the crate): a replayed session's .rrd verifies and holds the expected entities and one
//! instruction per answer; Ctrl-C during `adapt` still leaves a complete file.
#![cfg(feature = "rerun")]

mod common;
use common::{Server, repo, scratch_file, succeeded};

use std::path::{Path, PathBuf};
use std::process::Command;

/// Whether Python's rerun is importable; CI requires it (FEEDTTA_REQUIRE_RERUN=1).
fn have_python_rerun() -> bool {
    let ok = Command::new("python3")
        .args(["-c", "import rerun"])
        .output()
        .is_ok_and(|o| o.status.success());
    if !ok {
        assert!(
            std::env::var_os("FEEDTTA_REQUIRE_RERUN").is_none(),
            "Python's rerun-sdk is required here"
        );
        eprintln!("skipped: no Python rerun-sdk");
    }
    ok
}

/// `rerun rrd verify` exits 0 even for an empty or garbage file, so the line counts.
fn verify(rrd: &Path) {
    let out = Command::new("python3")
        .args(["-m", "rerun", "rrd", "verify"])
        .arg(rrd)
        .output()
        .unwrap();
    let text =
        String::from_utf8_lossy(&out.stdout).to_string() + &String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.success() && text.contains("1 file verified"),
        "{text}"
    );
}

const READ: &str = r#"
import json, sys
from rerun.experimental import RrdReader
store = RrdReader(sys.argv[1]).store()
rows = {}
for c in store.stream().to_chunks():
    rows[c.entity_path] = rows.get(c.entity_path, 0) + c.num_rows
print(json.dumps({"paths": sorted(store.schema().entity_paths()), "rows": rows}))
"#;

fn read(rrd: &Path) -> serde_json::Value {
    let out = Command::new("python3")
        .args(["-c", READ])
        .arg(rrd)
        .output()
        .unwrap();
    succeeded(&out);
    serde_json::from_slice(&out.stdout).unwrap()
}

#[test]
fn a_replayed_session_becomes_a_recording_the_official_tools_read() {
    if !have_python_rerun() {
        return;
    }
    let _ = Command::new("python3")
        .args(["-m", "rerun", "analytics", "disable"])
        .output();
    let rrd = tmp("replay.rrd");
    let session = repo().join("sessions/synth7-feedtta-sgr");
    let out = Command::new(env!("CARGO_BIN_EXE_feedtta"))
        .arg("replay")
        .arg(&session)
        .arg("--rerun")
        .arg(&rrd)
        .output()
        .unwrap();
    succeeded(&out);
    verify(&rrd);
    let j = read(&rrd);
    let paths: Vec<&str> = j["paths"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p.as_str().unwrap())
        .collect();
    for want in [
        "/panorama",
        "/log/instruction",
        "/log/feedback",
        "/curves/sr_feedback",
        "/curves/sr_ground_truth",
        "/curves/weight_l1",
        "/curves/grad_norm",
        "/curves/reversed_fraction",
    ] {
        assert!(paths.contains(&want), "{want} missing from {paths:?}");
    }
    for suffix in [
        "/agent/path",
        "/agent/position",
        "/expert/path",
        "/floor_1/graph",
    ] {
        assert!(
            paths
                .iter()
                .any(|p| p.starts_with("/world/") && p.ends_with(suffix)),
            "no /world/<scan>{suffix} in {paths:?}"
        );
    }
    // One instruction per answer, one feedback line per answer or undo.
    let f = feedtta::session::SessionFiles::read(&session).unwrap();
    let answers = f
        .events
        .iter()
        .filter(|e| e.action != feedtta::session::Action::Undo)
        .count();
    assert_eq!(j["rows"]["/log/instruction"], answers);
    assert_eq!(j["rows"]["/log/feedback"], f.events.len());
}

#[cfg(unix)]
#[test]
fn ctrl_c_during_adapt_leaves_a_complete_recording() {
    if !have_python_rerun() {
        return;
    }
    let rrd = tmp("adapt.rrd");
    let policy = repo().join("sessions/synth7-feedtta-sgr/policy.safetensors");
    let child = Command::new(env!("CARGO_BIN_EXE_feedtta"))
        .args([
            "adapt",
            "--world",
            "synth:7",
            "--episodes",
            "1500",
            "--policy",
        ])
        .arg(&policy)
        .arg("--rerun")
        .arg(&rrd)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // Interrupted once the recording is under way: at least 4 s in, and once the file has
    // grown since it first had bytes (episodes are being logged), however slow the machine.
    let t0 = std::time::Instant::now();
    let size = || std::fs::metadata(&rrd).map_or(0, |m| m.len());
    let mut first = 0;
    loop {
        std::thread::sleep(std::time::Duration::from_millis(200));
        let now = size();
        if first == 0 {
            first = now;
        }
        let grown = first > 0 && now > first;
        if (grown && t0.elapsed() >= std::time::Duration::from_secs(4))
            || t0.elapsed() > std::time::Duration::from_secs(180)
        {
            break;
        }
    }
    // SAFETY: sending a signal to our own child process.
    unsafe {
        libc::kill(child.id() as libc::pid_t, libc::SIGINT);
    }
    let out = child.wait_with_output().unwrap();
    assert_eq!(
        out.status.code(),
        Some(130),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    verify(&rrd);
    let j = read(&rrd);
    assert!(j["rows"]["/log/instruction"].as_u64().unwrap() > 0);
}

/// `serve --rerun FILE.rrd`: each session the server opens is recorded to `FILE-<name>.rrd`,
/// complete once the server stops.
#[cfg(unix)]
#[test]
fn a_served_session_is_recorded_and_complete_after_ctrl_c() {
    if !have_python_rerun() {
        return;
    }
    let root = tmp("served");
    let _ = std::fs::remove_dir_all(&root);
    let bin = env!("CARGO_BIN_EXE_feedtta");
    let policy = repo().join("sessions/synth7-feedtta-sgr/policy.safetensors");
    let out = Command::new(bin)
        .args([
            "session",
            "new",
            "r1",
            "--world",
            "synth:7",
            "--episodes",
            "5",
            "--policy",
        ])
        .arg(&policy)
        .arg("--sessions")
        .arg(&root)
        .output()
        .unwrap();
    succeeded(&out);
    let template = tmp("serve.rrd");
    let token = "rerun-serve-token-0123";
    let Server {
        child: mut server,
        base,
        lines,
    } = Server::start(&[
        "--token".as_ref(),
        token.as_ref(),
        "--sessions".as_ref(),
        root.as_os_str(),
        "--rerun".as_ref(),
        template.as_os_str(),
    ]);

    let agent: ureq::Agent = ureq::Agent::config_builder()
        .http_status_as_error(false)
        .build()
        .into();
    let auth = format!("Bearer {token}");
    let url = format!("{base}/api/sessions/r1");
    for feedback in ["fail", "success"] {
        let mut r = agent
            .get(&url)
            .header("Authorization", &auth)
            .call()
            .unwrap();
        let st: serde_json::Value =
            serde_json::from_str(&r.body_mut().read_to_string().unwrap()).unwrap();
        let body = serde_json::json!({"episode_id": st["pending"]["episode_id"],
                                      "seq": st["pending"]["seq"], "feedback": feedback});
        let r = agent
            .post(format!("{url}/feedback"))
            .header("Authorization", &auth)
            .send_json(&body)
            .unwrap();
        assert_eq!(r.status().as_u16(), 200);
    }
    // SAFETY: kill(2) on a child we spawned and still own.
    unsafe {
        libc::kill(server.id() as i32, libc::SIGINT);
    }
    let rest: Vec<String> = lines.map_while(Result::ok).collect();
    assert!(server.wait().unwrap().success(), "{rest:?}");
    let rrd = tmp("serve-r1.rrd");
    verify(&rrd);
    let j = read(&rrd);
    assert_eq!(j["rows"]["/log/instruction"], 2, "{j}");
}

fn tmp(name: &str) -> PathBuf {
    scratch_file("rerun", name)
}
