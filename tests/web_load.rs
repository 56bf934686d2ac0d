//! Load: 50 sessions on one server (loopback only), each driven by its own scripted client
//! at the same time; every answer goes through HTTP, the session's learner thread, the
//! fsync'd log. Reports throughput and p50/p99 feedback latency; checks every log.
//!
//! The human-pace test signs every person in with a key of their own (issue 36).
//!
//! Bounded in count and time. Figures for the README come from the release build:
//! `cargo test --release --no-default-features --test web_load -- --nocapture`
//! (`FEEDTTA_LOAD_SESSIONS` and `FEEDTTA_LOAD_LABELS` change the size: 50 and 20 by default).

use std::path::Path;
use std::sync::Arc;
use std::time::{Duration, Instant};

use serde_json::{Value, json};

const TOKEN: &str = "load-test-token-0123456789";

fn env_or(name: &str, default: usize) -> usize {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

fn call(agent: &ureq::Agent, method: &str, url: &str, body: Option<Value>) -> (u16, Value) {
    call_as(agent, TOKEN, method, url, body)
}

/// [`call`] with `key` (a person's, or the token).
fn call_as(
    agent: &ureq::Agent,
    key: &str,
    method: &str,
    url: &str,
    body: Option<Value>,
) -> (u16, Value) {
    let auth = format!("Bearer {key}");
    let result = match body {
        Some(b) => agent.post(url).header("Authorization", &auth).send_json(&b),
        None => agent.get(url).header("Authorization", &auth).call(),
    };
    let mut resp = result.unwrap_or_else(|e| panic!("{method} {url}: {e}"));
    let status = resp.status().as_u16();
    let text = resp.body_mut().read_to_string().unwrap_or_default();
    (
        status,
        serde_json::from_str(&text).unwrap_or(Value::String(text)),
    )
}

/// The server on a loopback port, on a runtime of its own (two workers, as the machine has
/// cores), served as `feedtta serve` serves (its listener, limits and deadlines); sessions
/// start from `policy`. As an operator of a load would, it lets more sessions be created per
/// minute than the default.
fn serve(
    root: &Path,
    policy: std::path::PathBuf,
) -> (Arc<feedtta::web::AppState>, tokio::runtime::Runtime, String) {
    let options = feedtta::web::ServeOptions {
        creates_per_minute: 10_000,
        ..feedtta::web::ServeOptions::default()
    };
    let state = feedtta::web::AppState::with_options(
        root.to_path_buf(),
        TOKEN.into(),
        "synth:7".into(),
        Box::new(move |_, _, _| Ok(policy.clone())),
        None,
        options,
    );
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .unwrap();
    let listener = runtime
        .block_on(tokio::net::TcpListener::bind("127.0.0.1:0"))
        .unwrap();
    let base = format!("http://{}", listener.local_addr().unwrap());
    // Until the runtime is dropped with the test.
    let forever = std::future::pending::<()>();
    runtime.spawn(feedtta::web::serve(listener, Arc::clone(&state), forever));
    (state, runtime, base)
}

/// `n` connections from clients without the token, left open beside the annotators: half
/// sent a request, read its 401 and stay idle; half sent nothing at all.
fn idle_strangers(base: &str, n: usize) -> Vec<std::net::TcpStream> {
    use std::io::{Read, Write};
    let addr = base.trim_start_matches("http://");
    (0..n)
        .filter_map(|i| {
            let mut c = std::net::TcpStream::connect(addr).ok()?;
            if i % 2 == 0 {
                c.write_all(b"GET /api/sessions HTTP/1.1\r\nHost: x\r\n\r\n")
                    .ok()?;
                c.set_read_timeout(Some(Duration::from_secs(10))).ok()?;
                let mut head = [0u8; 12];
                c.read_exact(&mut head).ok()?;
                assert_eq!(&head[9..12], b"401");
            }
            Some(c)
        })
        .collect()
}

fn new_agent() -> ureq::Agent {
    ureq::Agent::config_builder()
        .timeout_global(Some(Duration::from_secs(120)))
        .http_status_as_error(false)
        .build()
        .into()
}

#[test]
fn fifty_sessions_driven_concurrently() {
    let sessions = env_or("FEEDTTA_LOAD_SESSIONS", 50);
    let labels = env_or("FEEDTTA_LOAD_LABELS", 20);
    let root = std::env::temp_dir().join(format!("feedtta-load-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    std::fs::create_dir_all(&root).unwrap();
    let policy = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("sessions/synth7-feedtta-sgr/policy.safetensors");
    let (state, _runtime, base) = serve(&root, policy.clone());

    let agent = new_agent();
    let t0 = Instant::now();
    let ids: Vec<usize> = (0..sessions).collect();
    std::thread::scope(|s| {
        for chunk in ids.chunks(sessions.div_ceil(8).max(1)) {
            let (agent, base) = (agent.clone(), base.clone());
            s.spawn(move || {
                for &i in chunk {
                    let (status, v) = call(
                        &agent,
                        "POST",
                        &format!("{base}/api/sessions"),
                        Some(json!({"name": format!("load-{i}"), "world": "synth:7",
                                    "episodes": labels + 5, "seed": i})),
                    );
                    assert_eq!(status, 201, "{v}");
                }
            });
        }
    });
    let created = t0.elapsed();

    // Each client: read the pending episode, answer it (success or fail by a fixed pattern),
    // undo every fifth answer and answer again, as a person might.
    let t1 = Instant::now();
    let runs: Vec<(Vec<Duration>, usize)> = std::thread::scope(|s| {
        let handles: Vec<_> = (0..sessions)
            .map(|i| {
                let (agent, base) = (agent.clone(), base.clone());
                s.spawn(move || {
                    let url = format!("{base}/api/sessions/load-{i}");
                    let client = format!("client-{i}");
                    let mut lat = Vec::new();
                    let mut undos = 0;
                    let (_, mut st) = call(&agent, "GET", &url, None);
                    let mut k = 0;
                    while st["answered"].as_u64().unwrap() < labels as u64 {
                        let p = &st["pending"];
                        let feedback = if (i + k) % 3 == 0 { "success" } else { "fail" };
                        let body = json!({"episode_id": p["episode_id"], "seq": p["seq"],
                                          "feedback": feedback, "client": client});
                        let t = Instant::now();
                        let (status, v) =
                            call(&agent, "POST", &format!("{url}/feedback"), Some(body));
                        lat.push(t.elapsed());
                        assert_eq!(status, 200, "{v}");
                        st = v["state"].clone();
                        k += 1;
                        if k % 5 == 0 {
                            let (status, v) = call(
                                &agent,
                                "POST",
                                &format!("{url}/undo"),
                                Some(json!({"seq": st["next_seq"], "client": client})),
                            );
                            assert_eq!(status, 200, "{v}");
                            st = v["state"].clone();
                            undos += 1;
                        }
                    }
                    (lat, undos)
                })
            })
            .collect();
        handles.into_iter().map(|h| h.join().unwrap()).collect()
    });
    let undos: usize = runs.iter().map(|r| r.1).sum();
    let latencies: Vec<Duration> = runs.into_iter().flat_map(|r| r.0).collect();
    let wall = t1.elapsed();
    state.stop();
    state.hub.close_all();

    let mut sorted = latencies.clone();
    sorted.sort();
    let q = |f: f64| sorted[((sorted.len() as f64 * f) as usize).min(sorted.len() - 1)];
    println!(
        "load: {sessions} sessions created in {:.2} s; {} feedback requests and {undos} undos in {:.2} s: {:.0} feedback/s; feedback latency p50 {:.1} ms, p99 {:.1} ms, max {:.1} ms",
        created.as_secs_f64(),
        latencies.len(),
        wall.as_secs_f64(),
        latencies.len() as f64 / wall.as_secs_f64(),
        q(0.5).as_secs_f64() * 1e3,
        q(0.99).as_secs_f64() * 1e3,
        sorted[sorted.len() - 1].as_secs_f64() * 1e3,
    );
    // Every log holds exactly the answers the clients were told were applied.
    for i in 0..sessions {
        let log = std::fs::read_to_string(root.join(format!("load-{i}/events.jsonl"))).unwrap();
        let events: Vec<Value> = log
            .lines()
            .map(|l| serde_json::from_str(l).unwrap())
            .collect();
        let answers = events.iter().filter(|e| e["action"] != "undo").count();
        let undone = events.len() - answers;
        assert_eq!(answers - undone, labels, "session load-{i}");
    }
    assert!(wall < Duration::from_secs(600), "bounded in time");
}

/// A pseudo-random gap with mean `mean` (exponential: arrivals form a Poisson process),
/// from a seeded xorshift so every run asks the same schedule.
fn exponential(state: &mut u64, mean: Duration) -> Duration {
    *state ^= *state << 13;
    *state ^= *state >> 7;
    *state ^= *state << 17;
    let u = ((*state >> 11) as f64 + 0.5) / (1u64 << 53) as f64;
    mean.mul_f64(-u.ln())
}

/// Open loop at human pace (issue 14): N annotators, each answering its own session on a
/// Poisson schedule (one label every 2 s on average), the schedule kept whatever the
/// server's answer time (a late answer does not delay the next). Reports p50/p99 latency and
/// the sustained rate; every log is replayed afterwards. In release the floor is checked:
/// 200 sessions, p99 at most 50 ms, nothing lost:
/// `cargo test --release --no-default-features --test web_load -- --nocapture`
/// (`FEEDTTA_PACE_SESSIONS`, `FEEDTTA_PACE_SECONDS`; a debug build runs 40 for 10 s).
#[test]
fn annotators_at_human_pace_get_answers_fast() {
    let release = !cfg!(debug_assertions);
    let sessions = env_or("FEEDTTA_PACE_SESSIONS", if release { 200 } else { 40 });
    let seconds = env_or("FEEDTTA_PACE_SECONDS", if release { 30 } else { 10 });
    let mean = Duration::from_secs(2);
    let root = std::env::temp_dir().join(format!("feedtta-pace-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    std::fs::create_dir_all(&root).unwrap();
    let policy = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("sessions/synth7-feedtta-sgr/policy.safetensors");
    // Where one label's time goes, on one session in process (no HTTP): the update, the
    // fsync'd append and the next rollout (all inside `apply`), then the published view.
    {
        let mut s = feedtta::session::Session::create(
            &root.join("probe"),
            &feedtta::session::NewSession {
                world: "synth:7".into(),
                split: feedtta::world::Split::ValUnseen,
                policy: policy.clone(),
                learner: feedtta::learn::LearnerConfig::default(),
                rollout: feedtta::learn::adapt::AdaptConfig::default().rollout,
                seed: 1,
                episodes: Some(60),
                checkpoint_every: 25,
                trajectories: None,
                show_truth: true,
            },
        )
        .unwrap();
        let (mut apply, mut update, mut view) = (Vec::new(), Vec::new(), Vec::new());
        for k in 0..50 {
            let c = s
                .command_for(
                    if k % 3 == 0 {
                        feedtta::session::Decision::Success
                    } else {
                        feedtta::session::Decision::Fail
                    },
                    None,
                )
                .unwrap();
            let t = Instant::now();
            let e = s.apply(c).unwrap().clone();
            apply.push(t.elapsed().as_secs_f64() * 1e3);
            update.push(e.record.unwrap().update.micros / 1e3);
            let t = Instant::now();
            let v = feedtta::session::View::of(&s);
            view.push(t.elapsed().as_secs_f64() * 1e3);
            drop(v);
        }
        let med = |v: &mut Vec<f64>| {
            v.sort_by(f64::total_cmp);
            v[v.len() / 2]
        };
        println!(
            "a label's time (median of 50, in process): apply {:.2} ms, of which the update {:.2} ms (the rest: the fsync'd append and the next rollout); then the published view {:.2} ms",
            med(&mut apply),
            med(&mut update),
            med(&mut view)
        );
    }
    let (state, _runtime, base) = serve(&root, policy.clone());
    let agent = new_agent();
    let episodes = 4 * seconds / 2 + 20;
    let ids: Vec<usize> = (0..sessions).collect();
    std::thread::scope(|s| {
        for chunk in ids.chunks(sessions.div_ceil(8).max(1)) {
            let (agent, base) = (agent.clone(), base.clone());
            s.spawn(move || {
                for &i in chunk {
                    let (status, v) = call(
                        &agent,
                        "POST",
                        &format!("{base}/api/sessions"),
                        // 5 % gold and two people per episode, so every label is weighed
                        // and every second answer is a vote (issue 24).
                        Some(json!({"name": format!("pace-{i}"), "world": "synth:7",
                                    "episodes": episodes, "seed": i, "gold_rate": 0.05,
                                    "overlap": 2})),
                    );
                    assert_eq!(status, 201, "{v}");
                }
            });
        }
    });
    // Each of the two people on a session signs in with a key of their own (issue 36): the
    // server finds it among every person's on each request.
    let key = |i: usize, k: usize| {
        let mut b = [0u8; 32];
        b[..8].copy_from_slice(&(i as u64).to_le_bytes());
        b[8] = k as u8;
        b[31] = 0xa5;
        feedtta::people::key_from(&b)
    };
    for i in 0..sessions {
        for k in 0..2 {
            feedtta::people::Roster::add(
                &root,
                &format!("ann-{i}-{k}"),
                feedtta::people::Role::Annotator,
                &key(i, k),
            )
            .unwrap();
        }
    }
    // Strangers without the token hold connections open all along.
    let strangers = idle_strangers(&base, env_or("FEEDTTA_PACE_STRANGERS", 1000));
    println!(
        "{} idle connections without the token open beside the annotators",
        strangers.len()
    );
    // Every annotator has its page (the state) before the clock starts, as after a warm-up.
    let ready = std::sync::Barrier::new(sessions);
    let clock: std::sync::OnceLock<(Instant, Instant)> = std::sync::OnceLock::new();
    let runs: Vec<(Vec<Duration>, u64)> = std::thread::scope(|s| {
        let handles: Vec<_> = (0..sessions)
            .map(|i| {
                let (base, ready, clock, key) = (base.clone(), &ready, &clock, &key);
                s.spawn(move || {
                    // One connection per annotator, kept alive, as a browser tab has.
                    let agent = new_agent();
                    let url = format!("{base}/api/sessions/pace-{i}");
                    // SplitMix64 of the annotator's number: nearby seeds, unrelated streams.
                    let mut rng = {
                        let mut z = (i as u64 + 1).wrapping_mul(0x9e37_79b9_7f4a_7c15);
                        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
                        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
                        (z ^ (z >> 31)) | 1
                    };
                    let (_, mut st) = call(&agent, "GET", &url, None);
                    ready.wait();
                    let &(start, end) = clock.get_or_init(|| {
                        let start = Instant::now();
                        (start, start + Duration::from_secs(seconds as u64))
                    });
                    let mut lat = Vec::new();
                    let mut due = start + exponential(&mut rng, mean);
                    while due < end {
                        if let Some(wait) = due.checked_duration_since(Instant::now()) {
                            std::thread::sleep(wait);
                        }
                        let p = &st["pending"];
                        let body = json!({"episode_id": p["episode_id"], "seq": p["seq"],
                                          "feedback": if lat.len() % 3 == 0 { "success" } else { "fail" },
                                          "client": format!("pace-{i}")});
                        // Two people take turns on each session, each with their key.
                        let who = key(i, lat.len() % 2);
                        let t = Instant::now();
                        let (status, v) =
                            call_as(&agent, &who, "POST", &format!("{url}/feedback"), Some(body));
                        lat.push(t.elapsed());
                        if std::env::var_os("FEEDTTA_PACE_TRACE").is_some() && t.elapsed() > Duration::from_millis(20) {
                            eprintln!(
                                "slow {:?} at {:?} session {i} label {}",
                                t.elapsed(),
                                t.duration_since(start),
                                lat.len()
                            );
                        }
                        assert_eq!(status, 200, "{v}");
                        st = v["state"].clone();
                        due += exponential(&mut rng, mean);
                    }
                    (lat, st["answered"].as_u64().unwrap())
                })
            })
            .collect();
        handles.into_iter().map(|h| h.join().unwrap()).collect()
    });
    let wall = Duration::from_secs(seconds as u64);
    drop(strangers);
    state.stop();
    state.hub.close_all();
    let mut sorted: Vec<Duration> = runs.iter().flat_map(|r| r.0.iter().copied()).collect();
    sorted.sort();
    let q = |f: f64| sorted[((sorted.len() as f64 * f) as usize).min(sorted.len() - 1)];
    let (p50, p99) = (q(0.5), q(0.99));
    println!(
        "human pace: {sessions} annotators, one label per {:.0} s each on average, {} labels in {:.0} s ({:.1} labels/s sustained); latency p50 {:.1} ms, p99 {:.1} ms, max {:.1} ms",
        mean.as_secs_f64(),
        sorted.len(),
        wall.as_secs_f64(),
        sorted.len() as f64 / wall.as_secs_f64(),
        p50.as_secs_f64() * 1e3,
        p99.as_secs_f64() * 1e3,
        sorted[sorted.len() - 1].as_secs_f64() * 1e3,
    );
    // Nothing lost: each log holds what its client was told, and replays bit for bit.
    for (i, run) in runs.iter().enumerate() {
        let dir = root.join(format!("pace-{i}"));
        let report = feedtta::session::replay(&dir, &mut |_, _| {}, None).unwrap();
        assert_eq!(report.answers as u64, run.1, "session pace-{i}");
        assert_eq!(
            report.answers + report.votes,
            run.0.len(),
            "session pace-{i}"
        );
    }
    if release {
        assert!(
            p99 <= Duration::from_millis(50),
            "p99 {:.1} ms over the 50 ms floor",
            p99.as_secs_f64() * 1e3
        );
    }
}
