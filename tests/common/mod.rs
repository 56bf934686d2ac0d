//! Helpers the integration tests share: where the repository and the shipped policy are,
//! scratch paths, running the binary and checking it succeeded, starting `feedtta serve`.
// Each test file compiles this module on its own and uses only some of it.
#![allow(dead_code)]

pub mod scans;

use std::io::{BufRead, BufReader, Lines};
use std::path::PathBuf;
use std::process::{Child, ChildStdout, Command, Output, Stdio};

pub fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The pretrained synth:7 base policy, as the recorded session carries it.
pub fn shipped_policy() -> PathBuf {
    repo().join("sessions/synth7-feedtta-sgr/policy.safetensors")
}

/// The binary under test.
pub fn feedtta() -> Command {
    Command::new(env!("CARGO_BIN_EXE_feedtta"))
}

/// `<tmp>/feedtta-<suite>-<pid>/<name>`, its folder created and anything left there by an
/// earlier run removed.
pub fn scratch(suite: &str, name: &str) -> PathBuf {
    let d = std::env::temp_dir()
        .join(format!("feedtta-{suite}-{}", std::process::id()))
        .join(name);
    let _ = std::fs::remove_dir_all(&d);
    let _ = std::fs::remove_file(&d);
    std::fs::create_dir_all(d.parent().unwrap()).unwrap();
    d
}

/// `<tmp>/feedtta-<suite>-<pid>/<name>`, its folder created; whatever is there is kept (a
/// file a run wrote and a later line reads back by the same name).
pub fn scratch_file(suite: &str, name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("feedtta-{suite}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d.join(name)
}

/// Panics with the command's standard error unless it succeeded; gives its standard output.
pub fn succeeded(out: &Output) -> String {
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// A running `feedtta serve`, its base URL, and the rest of what it prints.
pub struct Server {
    pub child: Child,
    pub base: String,
    pub lines: Lines<BufReader<ChildStdout>>,
}

impl Server {
    /// Starts `serve` on a free loopback port with `args` after it, and waits for its URL.
    pub fn start(args: &[&std::ffi::OsStr]) -> Server {
        let mut cmd = feedtta();
        cmd.args(["serve", "--addr", "127.0.0.1:0"])
            .args(args)
            .stderr(Stdio::inherit());
        Server::launch(cmd)
    }

    /// Spawns `cmd` (a `feedtta serve` on port 0, set up as the caller needs) and waits for
    /// the URL it prints.
    pub fn launch(mut cmd: Command) -> Server {
        let mut child = cmd.stdout(Stdio::piped()).spawn().unwrap();
        let mut lines = BufReader::new(child.stdout.take().unwrap()).lines();
        let base = loop {
            let line = lines.next().expect("the server printed its URL").unwrap();
            if let Some(url) = line.strip_prefix("open: ") {
                break url.split("/?token=").next().unwrap().to_string();
            }
        };
        Server { child, base, lines }
    }
}
