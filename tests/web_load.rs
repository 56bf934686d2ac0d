//! Load: 50 sessions on one server (loopback only), each driven by its own scripted client
//! at the same time; every answer goes through HTTP, the session's learner thread, the
//! fsync'd log. Reports throughput and p50/p99 feedback latency; checks every log.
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
    let auth = format!("Bearer {TOKEN}");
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

#[test]
fn fifty_sessions_driven_concurrently() {
    let sessions = env_or("FEEDTTA_LOAD_SESSIONS", 50);
    let labels = env_or("FEEDTTA_LOAD_LABELS", 20);
    let root = std::env::temp_dir().join(format!("feedtta-load-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    std::fs::create_dir_all(&root).unwrap();
    let policy = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("sessions/synth7-feedtta-sgr/policy.safetensors");
    let state = feedtta::web::AppState::new(
        root.clone(),
        TOKEN.into(),
        "synth:7".into(),
        Box::new(move |_, _| Ok(policy.clone())),
        None,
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
    let app = feedtta::web::router(Arc::clone(&state));
    runtime.spawn(async move { axum::serve(listener, app).await });

    let agent: ureq::Agent = ureq::Agent::config_builder()
        .timeout_global(Some(Duration::from_secs(120)))
        .http_status_as_error(false)
        .build()
        .into();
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
