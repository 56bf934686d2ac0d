//! `feedtta serve` as a process under faults and abuse (issue 14): a retry across a kill -9,
//! a failed create on a full disk, a torn log reported, slow and half-sent requests, the
//! cap on live-refresh streams, and SIGTERM.
#![cfg(unix)]

mod common;
use common::{Server, feedtta, scratch, shipped_policy, succeeded};

use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpStream;
use std::os::unix::process::CommandExt;
use std::path::Path;
use std::process::{Child, Stdio};
use std::time::{Duration, Instant};

use serde_json::{Value, json};

const TOKEN: &str = "serve-test-token-0123456789";

fn agent() -> ureq::Agent {
    ureq::Agent::config_builder()
        .http_status_as_error(false)
        .timeout_global(Some(Duration::from_secs(60)))
        .build()
        .into()
}

fn call(method: &str, url: &str, body: Option<Value>) -> (u16, Value) {
    let a = agent();
    let auth = format!("Bearer {TOKEN}");
    let mut r = match (method, body) {
        ("GET", _) => a.get(url).header("Authorization", &auth).call().unwrap(),
        (_, b) => a
            .post(url)
            .header("Authorization", &auth)
            .send_json(b.unwrap_or(json!({})))
            .unwrap(),
    };
    let status = r.status().as_u16();
    let text = r.body_mut().read_to_string().unwrap_or_default();
    (
        status,
        serde_json::from_str(&text).unwrap_or(Value::String(text)),
    )
}

fn start(root: &Path, extra: &[&str]) -> Server {
    let mut args: Vec<&std::ffi::OsStr> = vec![
        "--token".as_ref(),
        TOKEN.as_ref(),
        "--sessions".as_ref(),
        root.as_os_str(),
        "--no-train".as_ref(),
    ];
    args.extend(extra.iter().map(std::ffi::OsStr::new));
    Server::start(&args)
}

fn stop(mut server: Child) -> std::process::ExitStatus {
    // SAFETY: kill(2) on a child we spawned and still own.
    unsafe {
        libc::kill(server.id() as i32, libc::SIGINT);
    }
    server.wait().unwrap()
}

fn new_session(root: &Path, name: &str) {
    let out = feedtta()
        .args([
            "session",
            "new",
            name,
            "--world",
            "synth:7",
            "--episodes",
            "6",
            "--seed",
            "2",
        ])
        .arg("--policy")
        .arg(shipped_policy())
        .arg("--sessions")
        .arg(root)
        .output()
        .unwrap();
    succeeded(&out);
}

/// A limit the server runs under, set between fork and exec.
#[derive(Clone, Copy)]
enum Limit {
    /// RLIMIT_FSIZE in bytes, standing in for a full disk (SIGXFSZ ignored, so a write that
    /// would pass it fails as a full disk's does).
    FileSize(u64),
    /// RLIMIT_NOFILE: `ulimit -n`.
    OpenFiles(u64),
}

/// `serve` on a free port with the token, on `sessions`, with `extra` flags, its errors
/// discarded; for the caller to add to and [`Server::launch`].
fn serve_cmd(sessions: &Path, extra: &[&str]) -> std::process::Command {
    let mut cmd = feedtta();
    cmd.args(["serve", "--addr", "127.0.0.1:0", "--token", TOKEN])
        .arg("--sessions")
        .arg(sessions)
        .args(extra)
        .stderr(Stdio::null());
    cmd
}

/// `serve --no-train` on `root` with `extra` flags, under `limit`.
fn start_limited(root: &Path, extra: &[&str], limit: Limit) -> Server {
    let mut cmd = serve_cmd(root, extra);
    cmd.arg("--no-train");
    // SAFETY: only async-signal-safe calls (setrlimit, signal) between fork and exec.
    unsafe {
        cmd.pre_exec(move || {
            let (resource, n) = match limit {
                Limit::FileSize(n) => {
                    libc::signal(libc::SIGXFSZ, libc::SIG_IGN);
                    (libc::RLIMIT_FSIZE, n)
                }
                Limit::OpenFiles(n) => (libc::RLIMIT_NOFILE, n),
            };
            let lim = libc::rlimit {
                rlim_cur: n,
                rlim_max: n,
            };
            libc::setrlimit(resource, &lim);
            Ok(())
        });
    }
    Server::launch(cmd)
}

/// The shipped policy (and its metadata) copied into `dir` as `name`.
fn copy_policy_as(dir: &Path, name: &str) {
    let policy = shipped_policy();
    std::fs::copy(&policy, dir.join(name)).unwrap();
    std::fs::copy(
        policy.with_extension("safetensors.json"),
        dir.join(format!("{name}.json")),
    )
    .unwrap();
}

/// The shipped policy copied into `root` as `base.safetensors`, where a request may name it.
fn copy_policy(root: &Path) {
    copy_policy_as(root, "base.safetensors");
}

/// Item 3: the answer was applied, the reply lost to a kill -9; the same request sent to the
/// restarted server gets the original event back.
#[test]
fn a_retry_after_a_kill_gets_the_original_event() {
    let root = scratch("serve", "retry");
    new_session(&root, "r1");
    let server = start(&root, &[]);
    let url = format!("{}/api/sessions/r1", server.base);
    let (_, st) = call("GET", &url, None);
    let answer = json!({"episode_id": st["pending"]["episode_id"], "seq": st["pending"]["seq"],
                        "feedback": "success", "client": "tab-1"});
    let (s, first) = call("POST", &format!("{url}/feedback"), Some(answer.clone()));
    assert_eq!(s, 200, "{first}");
    let mut child = server.child;
    child.kill().unwrap();
    child.wait().unwrap();
    let server = start(&root, &[]);
    let url = format!("{}/api/sessions/r1", server.base);
    let (s, again) = call("POST", &format!("{url}/feedback"), Some(answer));
    assert_eq!(s, 200, "a 409 before the fix: {again}");
    assert_eq!(again["repeated"], true);
    assert_eq!(again["event"], first["event"]);
    let (s, other) = call(
        "POST",
        &format!("{url}/feedback"),
        Some(
            json!({"episode_id": st["pending"]["episode_id"], "seq": st["pending"]["seq"],
                    "feedback": "success", "client": "tab-2"}),
        ),
    );
    assert_eq!(s, 409, "another client's copy is still refused: {other}");
    assert!(stop(server.child).success());
}

/// Item 4: when the session's files cannot be written (here a file-size limit stands in for
/// a full disk), creating answers a server fault, twice (not "exists" the second time), and
/// leaves no directory behind.
#[test]
fn a_create_that_cannot_write_leaves_nothing_behind() {
    let root = scratch("serve", "full");
    std::fs::create_dir_all(&root).unwrap();
    let server = start_limited(&root, &[], Limit::FileSize(4096));
    // Its output stays read until the end: a server writing to a closed pipe would stop.
    let (child, base, _lines) = (server.child, server.base, server.lines);
    copy_policy(&root);
    for _ in 0..2 {
        let (s, v) = call(
            "POST",
            &format!("{base}/api/sessions"),
            Some(json!({"name": "big", "world": "synth:7", "episodes": 3,
                        "policy": "base.safetensors"})),
        );
        assert!((500..600).contains(&s), "{s} {v}");
        assert!(!root.join("big").exists(), "a partial directory was left");
    }
    assert!(stop(child).success());
}

/// Item 5: a torn tail set aside when the server opens a session is reported on its console.
#[test]
fn a_torn_log_is_reported_when_the_server_opens_it() {
    let root = scratch("serve", "torn");
    new_session(&root, "t1");
    let script = root.join("s.txt");
    std::fs::write(&script, "fail\nsuccess\n").unwrap();
    let out = feedtta()
        .args(["session", "run", "t1", "--script"])
        .arg(&script)
        .arg("--sessions")
        .arg(&root)
        .output()
        .unwrap();
    succeeded(&out);
    let mut log = std::fs::OpenOptions::new()
        .append(true)
        .open(root.join("t1/events.jsonl"))
        .unwrap();
    log.write_all(b"{\"seq\":3,\"ti").unwrap();
    let mut child = feedtta()
        .args([
            "serve",
            "--addr",
            "127.0.0.1:0",
            "--token",
            TOKEN,
            "--no-train",
            "--sessions",
        ])
        .arg(&root)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut lines = BufReader::new(child.stdout.take().unwrap()).lines();
    let base = loop {
        let line = lines.next().expect("the server printed its URL").unwrap();
        if let Some(url) = line.strip_prefix("open: ") {
            break url.split("/?token=").next().unwrap().to_string();
        }
    };
    let (s, _) = call("GET", &format!("{base}/api/sessions/t1"), None);
    assert_eq!(s, 200);
    let mut stderr = child.stderr.take().unwrap();
    assert!(stop(child).success());
    let mut said = String::new();
    stderr.read_to_string(&mut said).unwrap();
    assert!(said.contains("torn"), "{said}");
}

/// The status of one HTTP/1.1 response read off `c` (head, then the body its
/// Content-Length declares).
fn read_response(c: &mut TcpStream) -> u16 {
    let mut head = Vec::new();
    let mut byte = [0u8; 1];
    while !head.ends_with(b"\r\n\r\n") {
        c.read_exact(&mut byte).unwrap();
        head.push(byte[0]);
    }
    let head = String::from_utf8_lossy(&head).to_ascii_lowercase();
    let len: usize = head
        .lines()
        .find_map(|l| l.strip_prefix("content-length:"))
        .map_or(0, |v| v.trim().parse().unwrap());
    let mut body = vec![0u8; len];
    c.read_exact(&mut body).unwrap();
    head[9..12].parse().unwrap()
}

/// Items 14 and 15: connections that send half a request (or nothing) are closed after the
/// header timeout, so an authorised request gets through even when they outnumber the
/// connection cap; live-refresh streams are capped; SIGTERM stops the server as Ctrl-C does.
#[test]
fn slow_clients_and_streams_cannot_starve_the_server_and_sigterm_is_graceful() {
    let root = scratch("serve", "slow");
    new_session(&root, "s1");
    let server = start(
        &root,
        &[
            "--max-connections",
            "8",
            "--max-streams",
            "2",
            "--header-timeout",
            "1",
        ],
    );
    let addr = server.base.trim_start_matches("http://").to_string();
    let mut idle: Vec<TcpStream> = (0..12)
        .map(|i| {
            let mut c = TcpStream::connect(&addr).unwrap();
            if i % 2 == 0 {
                c.write_all(b"GET / HTTP/1.1\r\nHost: x\r\n").unwrap();
            }
            c
        })
        .collect();
    let t0 = Instant::now();
    let (s, _) = call("GET", &format!("{}/api/sessions/s1", server.base), None);
    assert_eq!(s, 200);
    assert!(t0.elapsed() < Duration::from_secs(15), "{:?}", t0.elapsed());
    // The half-sent ones were closed by the server.
    let c = &mut idle[0];
    c.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
    let mut buf = [0u8; 64];
    let n = c.read(&mut buf).unwrap_or(0);
    assert_eq!(n, 0, "a half-sent request is closed: {:?}", &buf[..n]);
    drop(idle);
    // Two live-refresh streams, then the third is refused.
    let stream = |expect: &str| {
        let mut c = TcpStream::connect(&addr).unwrap();
        write!(
            c,
            "GET /s/s1/events HTTP/1.1\r\nHost: {addr}\r\nAuthorization: Bearer {TOKEN}\r\n\r\n"
        )
        .unwrap();
        c.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
        let mut head = [0u8; 12];
        c.read_exact(&mut head).unwrap();
        let head = String::from_utf8_lossy(&head).to_string();
        assert!(head.ends_with(expect), "{head}");
        c
    };
    let _a = stream("200");
    let _b = stream("200");
    let _c = stream("503");
    // A kept-alive connection idle after a request with a body is not a slow client.
    let mut c = TcpStream::connect(&addr).unwrap();
    c.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
    let body = r#"{"seq": 999}"#;
    let post = format!(
        "POST /api/sessions/s1/undo HTTP/1.1\r\nHost: {addr}\r\nAuthorization: Bearer {TOKEN}\r\nContent-Type: application/json\r\nContent-Length: {}\r\n\r\n{body}",
        body.len()
    );
    for _ in 0..2 {
        c.write_all(post.as_bytes()).unwrap();
        assert_eq!(
            read_response(&mut c),
            409,
            "stale undo, on the same connection"
        );
        std::thread::sleep(Duration::from_millis(2500));
    }
    // SIGTERM: finishes what is in flight and exits cleanly, as Ctrl-C does.
    let mut child = server.child;
    // SAFETY: kill(2) on a child we spawned and still own.
    unsafe {
        libc::kill(child.id() as i32, libc::SIGTERM);
    }
    let rest: Vec<String> = server.lines.map_while(Result::ok).collect();
    assert!(child.wait().unwrap().success());
    assert!(
        rest.iter()
            .any(|l| l.contains("every acknowledged label is on disk")),
        "{rest:?}"
    );
}

/// Raises this process's soft open-file limit toward `want` (children inherit it), so a
/// test can hold a thousand connections on a machine whose default is 1,024.
fn raise_fd_limit(want: u64) {
    let mut lim = libc::rlimit {
        rlim_cur: 0,
        rlim_max: 0,
    };
    // SAFETY: getrlimit/setrlimit on a struct we own.
    unsafe {
        if libc::getrlimit(libc::RLIMIT_NOFILE, &mut lim) == 0 && lim.rlim_cur < want {
            lim.rlim_cur = want.min(lim.rlim_max);
            libc::setrlimit(libc::RLIMIT_NOFILE, &lim);
        }
    }
}

/// An authorised request on a new connection, timed.
fn timed_get(url: &str) -> Duration {
    let t0 = Instant::now();
    let (s, v) = call("GET", url, None);
    assert_eq!(s, 200, "{v}");
    t0.elapsed()
}

/// Issue 25, item 1: a thousand connections that each sent one request without the token,
/// read the 401 and stay idle, and a thousand more that sent nothing, lock no one out: a
/// 401 closes its connection, and connections that never showed the token have a budget of
/// their own (the oldest closed for a newcomer). Before, the first 512 held every slot.
#[test]
fn strangers_without_the_token_cannot_lock_anyone_out() {
    raise_fd_limit(8192);
    let root = scratch("serve", "lockout");
    new_session(&root, "s1");
    let server = start(&root, &[]);
    let addr = server.base.trim_start_matches("http://").to_string();
    let url = format!("{}/api/sessions/s1", server.base);
    // The client's own first request pays for its setup (in debug, most of a second): not
    // the server's time, so it is made before the clock matters.
    timed_get(&url);
    let mut held = Vec::new();
    for _ in 0..1000 {
        let mut c = TcpStream::connect(&addr).unwrap();
        c.write_all(b"GET /api/sessions HTTP/1.1\r\nHost: x\r\n\r\n")
            .unwrap();
        c.set_read_timeout(Some(Duration::from_secs(20))).unwrap();
        let mut head = [0u8; 12];
        c.read_exact(&mut head).unwrap();
        assert_eq!(&head[9..12], b"401");
        held.push(c);
    }
    // The server closed the first of them after its 401 (the read ends, it does not wait).
    let mut rest = Vec::new();
    held[0].read_to_end(&mut rest).unwrap();
    let rest = String::from_utf8_lossy(&rest).to_lowercase();
    assert!(rest.contains("connection: close"), "{rest}");
    let t = timed_get(&url);
    eprintln!("answered in {t:?} beside 1,000 connections idle after their 401");
    assert!(
        t < Duration::from_secs(1),
        "answered in {t:?} beside 1,000 401s"
    );
    for _ in 0..1000 {
        held.push(TcpStream::connect(&addr).unwrap());
    }
    let t = timed_get(&url);
    eprintln!("answered in {t:?} beside 1,000 more that sent nothing");
    assert!(
        t < Duration::from_secs(1),
        "answered in {t:?} beside 1,000 silent connections"
    );
    drop(held);
    assert!(stop(server.child).success());
}

/// Issue 25, item 2: a request whose body never comes (a declared length, or a chunked body
/// with no chunk) is cut off after the header timeout; before, it held its connection for
/// as long as the client liked.
#[test]
fn a_body_that_never_comes_is_cut_off() {
    let root = scratch("serve", "body");
    new_session(&root, "s1");
    let server = start(&root, &["--header-timeout", "1"]);
    let addr = server.base.trim_start_matches("http://").to_string();
    for framing in ["Content-Length: 16000", "Transfer-Encoding: chunked"] {
        let mut c = TcpStream::connect(&addr).unwrap();
        write!(
            c,
            "POST /api/sessions/s1/feedback HTTP/1.1\r\nHost: {addr}\r\nAuthorization: Bearer {TOKEN}\r\nContent-Type: application/json\r\n{framing}\r\n\r\n"
        )
        .unwrap();
        c.set_read_timeout(Some(Duration::from_secs(30))).unwrap();
        let t0 = Instant::now();
        let mut got = Vec::new();
        match c.read_to_end(&mut got) {
            Ok(_) => {}
            Err(e) if e.kind() == std::io::ErrorKind::ConnectionReset => {}
            Err(e) => panic!("{framing}: still open after {:?} ({e})", t0.elapsed()),
        }
        assert!(
            t0.elapsed() < Duration::from_secs(10),
            "{framing}: closed only after {:?}",
            t0.elapsed()
        );
    }
    // A kept-alive connection that has finished its request is not cut by that deadline.
    let t = timed_get(&format!("{}/api/sessions/s1", server.base));
    assert!(t < Duration::from_secs(5));
    assert!(stop(server.child).success());
}

/// Issue 25, item 3: under `ulimit -n 256`, the open sessions' files are reserved before
/// connections get theirs: creating sessions stops with 503 "too many open sessions" before
/// the files run out, and an authorised request is still answered beside 150 idle
/// connections. Before, 80 sessions and 150 idle connections hung every request.
#[test]
fn open_sessions_keep_their_files_under_a_small_open_file_limit() {
    let root = scratch("serve", "fds");
    std::fs::create_dir_all(&root).unwrap();
    copy_policy(&root);
    let server = start_limited(
        &root,
        &["--creates-per-minute", "1000"],
        Limit::OpenFiles(256),
    );
    // Its output stays read until the end: a server writing to a closed pipe would stop.
    let (child, base, _lines) = (server.child, server.base, server.lines);
    let (mut created, mut refused) = (0, 0);
    for i in 0..80 {
        let (s, v) = call(
            "POST",
            &format!("{base}/api/sessions"),
            Some(
                json!({"name": format!("f{i}"), "world": "synth:7", "episodes": 3,
                        "seed": i, "policy": "base.safetensors"}),
            ),
        );
        match s {
            201 => created += 1,
            503 => {
                assert!(
                    v["error"]
                        .as_str()
                        .unwrap()
                        .contains("too many open sessions"),
                    "{v}"
                );
                refused += 1;
            }
            _ => panic!("session f{i}: {s} {v}"),
        }
    }
    assert!(
        created >= 16 && refused > 0,
        "{created} created, {refused} refused"
    );
    let addr = base.trim_start_matches("http://").to_string();
    let idle: Vec<TcpStream> = (0..150)
        .map(|_| TcpStream::connect(&addr).unwrap())
        .collect();
    let t = timed_get(&format!("{base}/api/sessions/f0"));
    assert!(t < Duration::from_secs(2), "answered in {t:?}");
    drop(idle);
    assert!(stop(child).success());
}

/// Issue 25, item 7: a create whose files cannot be written at all (here a file-size limit
/// of 0 stands in for a full disk: even the lock's one line fails) leaves no directory
/// holding an empty `lock`.
#[test]
fn a_create_that_cannot_even_lock_leaves_nothing_behind() {
    let root = scratch("serve", "full-lock");
    std::fs::create_dir_all(&root).unwrap();
    let server = start_limited(&root, &[], Limit::FileSize(0));
    // Its output stays read until the end: a server writing to a closed pipe would stop.
    let (child, base, _lines) = (server.child, server.base, server.lines);
    copy_policy(&root);
    let (s, v) = call(
        "POST",
        &format!("{base}/api/sessions"),
        Some(json!({"name": "z1", "world": "synth:7", "episodes": 3,
                    "policy": "base.safetensors"})),
    );
    assert!((500..600).contains(&s), "{s} {v}");
    assert!(
        !root.join("z1").exists(),
        "left behind: {:?}",
        std::fs::read_dir(root.join("z1")).map(|d| d.count())
    );
    assert!(stop(child).success());
}

/// Starts `serve` with its own empty cache (so every world's base policy must be trained),
/// on a free port; gives the child, its base URL and the rest of its output.
fn start_training_server(root: &Path, extra: &[&str]) -> Server {
    let cache = root.join("cache");
    std::fs::create_dir_all(&cache).unwrap();
    let mut cmd = serve_cmd(&root.join("sessions"), extra);
    cmd.env("FEEDTTA_CACHE", &cache);
    Server::launch(cmd)
}

/// A creation request on a raw connection (so the test can walk away from it).
fn create_raw(addr: &str, name: &str, world: &str) -> TcpStream {
    let mut c = TcpStream::connect(addr).unwrap();
    let body = json!({"name": name, "world": world, "episodes": 3}).to_string();
    write!(
        c,
        "POST /api/sessions HTTP/1.1\r\nHost: {addr}\r\nAuthorization: Bearer {TOKEN}\r\nContent-Type: application/json\r\nContent-Length: {}\r\n\r\n{body}",
        body.len()
    )
    .unwrap();
    c
}

/// Waits (up to two minutes) for a line of the server's output containing `what`.
fn wait_line(lines: &mut std::io::Lines<BufReader<std::process::ChildStdout>>, what: &str) {
    let (tx, rx) = std::sync::mpsc::channel();
    let what = what.to_string();
    std::thread::scope(|s| {
        s.spawn(|| {
            for line in lines.by_ref() {
                let Ok(line) = line else { break };
                if line.contains(&what) {
                    let _ = tx.send(());
                    return;
                }
            }
        });
        rx.recv_timeout(Duration::from_secs(120))
            .unwrap_or_else(|_| panic!("the server never said `{what}`"));
    });
}

/// Issue 25, item 4: a training a request started stops once its client has gone, the
/// queue of worlds waiting to train is bounded (503), and SIGTERM during a training exits
/// within seconds, not after it (150 s and more before).
#[test]
fn trainings_stop_when_nobody_waits_and_on_sigterm() {
    let root = scratch("serve", "trainings");
    let mut server = start_training_server(&root, &["--max-trainings-queued", "1"]);
    let addr = server.base.trim_start_matches("http://").to_string();
    let first = create_raw(&addr, "a", "synth:5");
    wait_line(&mut server.lines, "training it for a request");
    // Another world while one trains: refused, not queued without end.
    let (s, v) = call(
        "POST",
        &format!("{}/api/sessions", server.base),
        Some(json!({"name": "b", "world": "synth:6", "episodes": 3})),
    );
    assert_eq!(s, 503, "{v}");
    assert!(
        v["error"].as_str().unwrap().contains("waiting to train"),
        "{v}"
    );
    drop(first);
    wait_line(&mut server.lines, "training for synth:5 stopped");
    assert!(!root.join("cache").read_dir().unwrap().any(|e| {
        e.unwrap()
            .file_name()
            .to_string_lossy()
            .ends_with(".safetensors")
    }));
    // The same world again (an alias of it), then SIGTERM while it trains.
    let mut again = create_raw(&addr, "c", "synth:05");
    wait_line(&mut server.lines, "training it for a request");
    let t0 = Instant::now();
    let mut child = server.child;
    // SAFETY: kill(2) on a child we spawned and still own.
    unsafe {
        libc::kill(child.id() as i32, libc::SIGTERM);
    }
    again
        .set_read_timeout(Some(Duration::from_secs(60)))
        .unwrap();
    let mut head = [0u8; 12];
    again.read_exact(&mut head).unwrap();
    assert_eq!(&head[9..12], b"503", "the waiting request is told");
    assert!(child.wait().unwrap().success());
    assert!(
        t0.elapsed() < Duration::from_secs(30),
        "SIGTERM took {:?}",
        t0.elapsed()
    );
}

/// Issue 25, item 7: a checkpoint that cannot be written (a file-size limit of 40 kB stands
/// in for a full disk: the log's lines fit, a 58 kB checkpoint does not) leaves no
/// `checkpoints/*.tmp` behind; the answer itself is applied and logged.
#[test]
fn a_checkpoint_that_cannot_be_written_leaves_no_tmp() {
    let root = scratch("serve", "full-checkpoint");
    let out = feedtta()
        .args([
            "session",
            "new",
            "c1",
            "--world",
            "synth:7",
            "--episodes",
            "6",
        ])
        .args(["--seed", "2", "--checkpoint-every", "1", "--policy"])
        .arg(shipped_policy())
        .arg("--sessions")
        .arg(&root)
        .output()
        .unwrap();
    succeeded(&out);
    let server = start_limited(&root, &[], Limit::FileSize(40_000));
    let (child, base, _lines) = (server.child, server.base, server.lines);
    let url = format!("{base}/api/sessions/c1");
    let (_, st) = call("GET", &url, None);
    let answer = json!({"episode_id": st["pending"]["episode_id"], "seq": st["pending"]["seq"],
                        "feedback": "fail"});
    let (s, v) = call("POST", &format!("{url}/feedback"), Some(answer));
    assert_eq!(s, 200, "{v}");
    let left: Vec<String> = std::fs::read_dir(root.join("c1/checkpoints"))
        .map(|d| {
            d.map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
                .filter(|n| n.ends_with(".tmp"))
                .collect()
        })
        .unwrap_or_default();
    assert!(left.is_empty(), "left behind: {left:?}");
    assert!(stop(child).success());
}

/// Issue 25, item 4: aliases of a world are one world: with the base policy of `synth:7`
/// cached, `synth:07` and `synth:+7` find it (before, each looked for a file of its own and
/// would train anew), while `synth:7:none`, another world, does not.
#[test]
fn aliases_of_a_world_find_its_cached_base_policy() {
    let root = scratch("serve", "aliases");
    let cache = root.join("cache");
    std::fs::create_dir_all(&cache).unwrap();
    copy_policy_as(&cache, "base-synth-7.safetensors");
    let mut cmd = serve_cmd(&root.join("sessions"), &["--no-train"]);
    cmd.env("FEEDTTA_CACHE", &cache);
    let server = Server::launch(cmd);
    for (name, world) in [("a", "synth:07"), ("b", "synth:+7"), ("c", "synth:7:all")] {
        let (s, v) = call(
            "POST",
            &format!("{}/api/sessions", server.base),
            Some(json!({"name": name, "world": world, "episodes": 3})),
        );
        assert_eq!(s, 201, "{world}: {v}");
    }
    let (s, v) = call(
        "POST",
        &format!("{}/api/sessions", server.base),
        Some(json!({"name": "d", "world": "synth:7:none", "episodes": 3})),
    );
    assert_eq!(s, 400, "{v}");
    assert!(
        v["error"]
            .as_str()
            .unwrap()
            .contains("no cached base policy"),
        "{v}"
    );
    assert!(stop(server.child).success());
}

/// A session `name` in `root` with `answers` answers (the ground truth's), for work that
/// re-executes a long log (a branch, a relabel of the first answer).
fn long_session(root: &Path, name: &str, answers: usize) {
    let script = root.join(format!("{name}.script"));
    std::fs::create_dir_all(root).unwrap();
    std::fs::write(&script, "gt\n".repeat(answers)).unwrap();
    let out = feedtta()
        .args(["session", "new", name, "--world", "synth:7", "--seed", "2"])
        .args(["--episodes", &answers.to_string()])
        .arg("--policy")
        .arg(shipped_policy())
        .arg("--sessions")
        .arg(root)
        .arg("--script")
        .arg(&script)
        .output()
        .unwrap();
    succeeded(&out);
}

/// Issue 36, item 5: branches count against `--creates-per-minute` as creations do.
#[test]
fn branches_respect_the_creation_cap() {
    let root = scratch("serve", "branchcap");
    new_session(&root, "src");
    let server = start(&root, &["--creates-per-minute", "3"]);
    let url = format!("{}/api/sessions/src/branch", server.base);
    let codes: Vec<u16> = (0..40)
        .map(|i| {
            call(
                "POST",
                &url,
                Some(json!({"at": 0, "name": format!("b{i}")})),
            )
            .0
        })
        .collect();
    assert_eq!(codes.iter().filter(|&&c| c == 201).count(), 3, "{codes:?}");
    assert_eq!(codes.iter().filter(|&&c| c == 429).count(), 37, "{codes:?}");
    let made = std::fs::read_dir(&root)
        .unwrap()
        .filter_map(Result::ok)
        .filter(|e| e.path().join("session.json").exists())
        .count();
    assert_eq!(made, 4, "the source and three branches");
    assert!(stop(server.child).success());
}

/// Issue 36, item 4: kill -9 during a dozen concurrent branches leaves no name half-taken:
/// after a restart every name is a whole session or free, and a create under any works.
#[test]
fn a_kill_during_concurrent_branches_leaves_no_half_taken_name() {
    let root = scratch("serve", "branchkill");
    long_session(&root, "src", 300);
    copy_policy(&root);
    let mut server = start(&root, &[]);
    let addr = server.base.trim_start_matches("http://").to_string();
    let mut conns = Vec::new();
    for i in 0..12 {
        let mut c = TcpStream::connect(&addr).unwrap();
        let body = json!({"at": 300, "name": format!("k{i}")}).to_string();
        write!(
            c,
            "POST /api/sessions/src/branch HTTP/1.1\r\nHost: {addr}\r\nAuthorization: Bearer {TOKEN}\r\nContent-Type: application/json\r\nContent-Length: {}\r\n\r\n{body}",
            body.len()
        )
        .unwrap();
        conns.push(c);
    }
    std::thread::sleep(Duration::from_millis(400));
    server.child.kill().unwrap();
    server.child.wait().unwrap();
    drop(conns);
    let server = start(&root, &[]);
    for entry in std::fs::read_dir(&root).unwrap().filter_map(Result::ok) {
        let name = entry.file_name().to_string_lossy().into_owned();
        assert!(
            !name.starts_with(".making-"),
            "{name}: left after the restart"
        );
        if entry.path().is_dir() && !name.starts_with('.') {
            assert!(
                entry.path().join("session.json").exists(),
                "{name}: half-made"
            );
        }
    }
    let mut opened = false;
    for i in 0..12 {
        let name = format!("k{i}");
        let whole = root.join(&name).join("session.json").exists();
        match whole {
            // One whole branch opened (each re-executes 300 events): it replays.
            true if !opened => {
                opened = true;
                let (s, v) = call("GET", &format!("{}/api/sessions/{name}", server.base), None);
                assert_eq!(s, 200, "{name}: {v}");
            }
            true => {}
            false => {
                let (s, v) = call("GET", &format!("{}/api/sessions/{name}", server.base), None);
                assert_eq!(s, 404, "{name}: {v}");
                let (s, v) = call(
                    "POST",
                    &format!("{}/api/sessions", server.base),
                    Some(json!({"name": name, "world": "synth:7", "episodes": 3,
                                "policy": "base.safetensors"})),
                );
                assert_eq!(s, 201, "{name}: {v}");
            }
        }
    }
    assert!(stop(server.child).success());
}

/// Issue 36, item 7: 200 connections that never show a credential, beside an authorised
/// relabel, branch and create in flight: every one of the three is answered (a connection
/// is proven from its first authorised request head, not its response).
#[test]
fn strangers_do_not_abort_authorised_requests_in_flight() {
    raise_fd_limit(4096);
    let root = scratch("serve", "inflight");
    long_session(&root, "src", 300);
    copy_policy(&root);
    let server = start(&root, &["--max-unproven", "128"]);
    let addr = server.base.trim_start_matches("http://").to_string();
    let (_, st) = call("GET", &format!("{}/api/sessions/src", server.base), None);
    let next = st["next_seq"].as_u64().unwrap();
    let requests = [
        (
            "/api/sessions/src/relabel",
            json!({"seq": next, "target": 1, "feedback": "skip"}),
        ),
        ("/api/sessions/src/branch", json!({"at": 300, "name": "br"})),
        (
            "/api/sessions",
            json!({"name": "made", "world": "synth:7", "episodes": 3, "policy": "base.safetensors"}),
        ),
    ];
    let answered = std::thread::scope(|s| {
        let handles: Vec<_> = requests
            .iter()
            .map(|(path, body)| {
                let url = format!("{}{path}", server.base);
                s.spawn(move || call("POST", &url, Some(body.clone())).0)
            })
            .collect();
        std::thread::sleep(Duration::from_millis(50));
        let strangers: Vec<TcpStream> = (0..200)
            .map(|_| TcpStream::connect(&addr).unwrap())
            .collect();
        let codes: Vec<u16> = handles.into_iter().map(|h| h.join().unwrap()).collect();
        drop(strangers);
        codes
    });
    assert_eq!(
        answered,
        [200, 201, 201],
        "every authorised request answered"
    );
    assert!(stop(server.child).success());
}
