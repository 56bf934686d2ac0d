//! The browser annotator's router, request by request (`tower::ServiceExt::oneshot`): the
//! token, every endpoint, and every refusal (stale answers, retries, bad input).

mod common;
use common::shipped_policy as policy;

use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;

use axum::Router;
use axum::body::Body;
use axum::http::{Request, StatusCode, header};
use http_body_util::BodyExt;
use serde_json::{Value, json};
use tower::ServiceExt;

const TOKEN: &str = "test-token-0123456789";

fn app(name: &str) -> (Router, Arc<feedtta::web::AppState>, PathBuf) {
    app_with(name, feedtta::web::ServeOptions::default())
}

fn app_with(
    name: &str,
    options: feedtta::web::ServeOptions,
) -> (Router, Arc<feedtta::web::AppState>, PathBuf) {
    let root = std::env::temp_dir().join(format!("feedtta-web-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    std::fs::create_dir_all(&root).unwrap();
    let state = feedtta::web::AppState::with_options(
        root.clone(),
        TOKEN.into(),
        "synth:7".into(),
        Box::new(|_, p, _| Ok(p.map_or_else(policy, PathBuf::from))),
        None,
        options,
    );
    (feedtta::web::router(Arc::clone(&state)), state, root)
}

/// A synth:7 session's settings, made in the test rather than through the API.
fn new_session(
    seed: u64,
    episodes: usize,
    checkpoint_every: usize,
) -> feedtta::session::NewSession {
    feedtta::session::NewSession {
        world: "synth:7".into(),
        split: feedtta::world::Split::ValUnseen,
        policy: policy(),
        learner: feedtta::learn::LearnerConfig::default(),
        rollout: feedtta::learn::adapt::AdaptConfig::default().rollout,
        seed,
        episodes: Some(episodes),
        checkpoint_every,
        trajectories: None,
        show_truth: true,
    }
}

fn get(uri: &str) -> Request<Body> {
    Request::get(uri)
        .header(header::AUTHORIZATION, format!("Bearer {TOKEN}"))
        .body(Body::empty())
        .unwrap()
}

fn post(uri: &str, body: Value) -> Request<Body> {
    Request::post(uri)
        .header(header::AUTHORIZATION, format!("Bearer {TOKEN}"))
        .header(header::CONTENT_TYPE, "application/json")
        .body(Body::from(body.to_string()))
        .unwrap()
}

async fn send(app: &Router, req: Request<Body>) -> (StatusCode, String, axum::http::HeaderMap) {
    let r = app.clone().oneshot(req).await.unwrap();
    let status = r.status();
    let headers = r.headers().clone();
    let bytes = r.into_body().collect().await.unwrap().to_bytes();
    (
        status,
        String::from_utf8_lossy(&bytes).into_owned(),
        headers,
    )
}

async fn json_of(app: &Router, req: Request<Body>) -> (StatusCode, Value) {
    let (s, body, _) = send(app, req).await;
    (
        s,
        serde_json::from_str(&body).unwrap_or(Value::String(body)),
    )
}

async fn create(app: &Router, name: &str, episodes: u64) -> Value {
    let (s, v) = json_of(
        app,
        post(
            "/api/sessions",
            json!({"name": name, "world": "synth:7", "episodes": episodes, "seed": 3}),
        ),
    )
    .await;
    assert_eq!(s, StatusCode::CREATED, "{v}");
    v
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_request_needs_the_token() {
    let (app, _, _) = app("token");
    let bare = Request::get("/api/sessions").body(Body::empty()).unwrap();
    assert_eq!(send(&app, bare).await.0, StatusCode::UNAUTHORIZED);
    let wrong = Request::get("/")
        .header(header::AUTHORIZATION, "Bearer test-token-0123456788")
        .body(Body::empty())
        .unwrap();
    let (s, _, h) = send(&app, wrong).await;
    assert_eq!(s, StatusCode::UNAUTHORIZED);
    assert!(
        h.contains_key(header::CONTENT_SECURITY_POLICY),
        "headers on refusals too"
    );
    for uri in ["/static/app.js", "/s/x/events", "/api/sessions/x/export"] {
        let r = Request::get(uri).body(Body::empty()).unwrap();
        assert_eq!(send(&app, r).await.0, StatusCode::UNAUTHORIZED, "{uri}");
    }
    // The browser brings it once in the URL and keeps it in a cookie.
    let r = Request::get(format!("/?token={TOKEN}"))
        .body(Body::empty())
        .unwrap();
    let (s, _, h) = send(&app, r).await;
    assert_eq!(s, StatusCode::SEE_OTHER);
    let cookie = h[header::SET_COOKIE].to_str().unwrap().to_string();
    assert!(
        cookie.contains("HttpOnly") && cookie.contains("SameSite=Strict"),
        "{cookie}"
    );
    assert_eq!(h[header::LOCATION], "/");
    let r = Request::get("/")
        .header(header::COOKIE, cookie.split(';').next().unwrap())
        .body(Body::empty())
        .unwrap();
    let (s, body, h) = send(&app, r).await;
    assert_eq!(s, StatusCode::OK);
    assert!(body.contains("New session"));
    let csp = h[header::CONTENT_SECURITY_POLICY].to_str().unwrap();
    assert!(csp.contains("script-src 'self'") && !csp.contains("unsafe-inline"));
    assert!(!body.contains("<script>"), "no inline script");
    let r = Request::get(format!("/s/x?reveal=1&token={TOKEN}"))
        .body(Body::empty())
        .unwrap();
    let (_, _, h) = send(&app, r).await;
    assert_eq!(
        h[header::LOCATION],
        "/s/x?reveal=1",
        "other parameters survive"
    );
    let r = Request::post(format!("/api/sessions?token={TOKEN}"))
        .header(header::CONTENT_TYPE, "application/json")
        .body(Body::from("{}"))
        .unwrap();
    let (s, _, _) = send(&app, r).await;
    // Issue 14, item 9: the token in a URL only opens pages; a link cannot change state.
    assert_eq!(
        s,
        StatusCode::UNAUTHORIZED,
        "a POST with ?token= is refused"
    );
    let r = Request::get("/?token=nope").body(Body::empty()).unwrap();
    assert_eq!(send(&app, r).await.0, StatusCode::UNAUTHORIZED);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn answers_apply_exactly_once_and_retries_are_idempotent() {
    let (app, state, root) = app("answers");
    let v = create(&app, "s1", 6).await;
    let ep = v["pending"]["episode_id"].as_str().unwrap().to_string();
    assert_eq!(v["pending"]["seq"], 1);
    let answer = |client: &str, feedback: &str| {
        post(
            "/api/sessions/s1/feedback",
            json!({"episode_id": ep, "seq": 1, "feedback": feedback, "client": client}),
        )
    };
    let (s, a) = json_of(&app, answer("tab-a", "fail")).await;
    assert_eq!(s, StatusCode::OK, "{a}");
    assert_eq!(a["repeated"], false);
    // The response was lost; tab A sends the same request again.
    let (s, again) = json_of(&app, answer("tab-a", "fail")).await;
    assert_eq!(s, StatusCode::OK);
    assert_eq!(again["repeated"], true);
    assert_eq!(again["event"]["params_digest"], a["event"]["params_digest"]);
    // Tab B answered the same episode: refused, told what is pending now.
    let (s, b) = json_of(&app, answer("tab-b", "success")).await;
    assert_eq!(s, StatusCode::CONFLICT, "{b}");
    assert_eq!(b["pending"]["seq"], 2);
    assert_eq!(b["next_seq"], 2);
    let (s, b) = json_of(&app, answer("tab-a", "success")).await;
    assert_eq!(
        s,
        StatusCode::CONFLICT,
        "a different answer is not a retry: {b}"
    );
    // Skip and undo with their own staleness.
    let (_, st) = json_of(&app, get("/api/sessions/s1")).await;
    let ep2 = st["pending"]["episode_id"].as_str().unwrap().to_string();
    let (s, _) = json_of(
        &app,
        post(
            "/api/sessions/s1/skip",
            json!({"episode_id": ep2, "seq": 2, "client": "tab-a"}),
        ),
    )
    .await;
    assert_eq!(s, StatusCode::OK);
    let (s, u) = json_of(&app, post("/api/sessions/s1/undo", json!({"seq": 2}))).await;
    assert_eq!(
        s,
        StatusCode::CONFLICT,
        "undo names the event it expects: {u}"
    );
    for seq in [3, 4] {
        let (s, u) = json_of(&app, post("/api/sessions/s1/undo", json!({"seq": seq}))).await;
        assert_eq!(s, StatusCode::OK, "{u}");
    }
    let (s, u) = json_of(&app, post("/api/sessions/s1/undo", json!({"seq": 5}))).await;
    assert_eq!(s, StatusCode::CONFLICT, "nothing to undo: {u}");
    // What is on disk: exactly one answer per accepted request, in order.
    state.hub.close_all();
    let log = std::fs::read_to_string(root.join("s1/events.jsonl")).unwrap();
    let actions: Vec<String> = log
        .lines()
        .map(|l| {
            serde_json::from_str::<Value>(l).unwrap()["action"]
                .as_str()
                .unwrap()
                .to_string()
        })
        .collect();
    assert_eq!(actions, ["fail", "skip", "undo", "undo"]);
    let report = feedtta::session::replay(&root.join("s1"), &mut |_, _| {}, None).unwrap();
    assert_eq!(report.events, 4);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bad_input_is_refused_with_a_clear_status() {
    let (app, _, _) = app("bad");
    create(&app, "s1", 4).await;
    let (s, v) = json_of(
        &app,
        post(
            "/api/sessions/s1/feedback",
            json!({"episode_id": "x", "seq": 1, "feedback": "maybe"}),
        ),
    )
    .await;
    assert_eq!(s, StatusCode::BAD_REQUEST);
    assert!(v["error"].as_str().unwrap().contains("maybe"));
    let malformed = Request::post("/api/sessions/s1/feedback")
        .header(header::AUTHORIZATION, format!("Bearer {TOKEN}"))
        .header(header::CONTENT_TYPE, "application/json")
        .body(Body::from("{\"episode_id\": "))
        .unwrap();
    let (s, v) = json_of(&app, malformed).await;
    assert_eq!(s, StatusCode::BAD_REQUEST);
    assert!(v["error"].is_string());
    let (s, _) = json_of(
        &app,
        post(
            "/api/sessions/s1/feedback",
            json!({"episode_id": "x", "seq": 1, "feedback": "fail", "extra": 1}),
        ),
    )
    .await;
    assert_eq!(
        s,
        StatusCode::UNPROCESSABLE_ENTITY,
        "unknown fields are refused"
    );
    let huge = "a".repeat(feedtta::web::MAX_BODY + 1);
    let (s, _) = json_of(
        &app,
        post(
            "/api/sessions/s1/feedback",
            json!({"episode_id": huge, "seq": 1, "feedback": "fail"}),
        ),
    )
    .await;
    assert_eq!(s, StatusCode::PAYLOAD_TOO_LARGE);
    for uri in [
        "/api/sessions/..",
        "/api/sessions/..%2F..%2Fetc",
        "/s/.hidden",
        "/api/sessions/a%2Fb/metrics",
    ] {
        let (s, _) = json_of(&app, get(uri)).await;
        assert_eq!(s, StatusCode::BAD_REQUEST, "{uri}");
    }
    let (s, _) = json_of(
        &app,
        post(
            "/api/sessions",
            json!({"name": "../escape", "world": "synth:7"}),
        ),
    )
    .await;
    assert_eq!(s, StatusCode::BAD_REQUEST);
    for uri in [
        "/api/sessions/nope",
        "/api/sessions/nope/metrics",
        "/s/nope",
    ] {
        let (s, _) = json_of(&app, get(uri)).await;
        assert_eq!(s, StatusCode::NOT_FOUND, "{uri}");
    }
    let (s, _) = json_of(&app, post("/api/sessions", json!({"name": "s1"}))).await;
    assert_eq!(s, StatusCode::CONFLICT, "exists");
    let (s, v) = json_of(
        &app,
        post("/api/sessions", json!({"name": "s2", "world": "mars"})),
    )
    .await;
    assert_eq!(s, StatusCode::BAD_REQUEST, "{v}");
    let (s, _) = json_of(
        &app,
        post("/api/sessions", json!({"name": "s3", "lr": "fast"})),
    )
    .await;
    assert_eq!(s, StatusCode::BAD_REQUEST);
    for uri in [
        "/static/../Cargo.toml",
        "/static/app.js.map",
        "/static/%2e%2e%2fCargo.toml",
    ] {
        let (s, _, _) = send(&app, get(uri)).await;
        assert_eq!(s, StatusCode::NOT_FOUND, "{uri}");
    }
    let (s, body, h) = send(&app, get("/static/app.js")).await;
    assert_eq!(s, StatusCode::OK);
    assert!(body.contains("EventSource"));
    assert_eq!(h[header::CONTENT_TYPE], "text/javascript");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn pages_metrics_export_and_live_events() {
    let (app, _, _) = app("pages");
    // The form creates and redirects to the annotation page.
    let form = Request::post("/sessions")
        .header(header::AUTHORIZATION, format!("Bearer {TOKEN}"))
        .header(header::CONTENT_TYPE, "application/x-www-form-urlencoded")
        .body(Body::from("name=f1&world=synth%3A7&split=val-unseen&method=feedtta&reg=sgr&p=0.05&alpha=-0.2&lr=0.003&episodes=5&seed=2&policy="))
        .unwrap();
    let (s, body, h) = send(&app, form).await;
    assert_eq!(s, StatusCode::SEE_OTHER, "{body}");
    assert_eq!(h[header::LOCATION], "/s/f1");
    let (s, page, _) = send(&app, get("/s/f1")).await;
    assert_eq!(s, StatusCode::OK);
    insta::assert_snapshot!("session_page", page);
    for needle in [
        "data-seq=\"1\"",
        "0 / 5 answered",
        "<svg class=\"map\"",
        "id=\"pano\"",
        "Success",
    ] {
        assert!(page.contains(needle), "{needle}");
    }
    assert!(
        !page.contains("class=\"expert\"") && !page.contains("goal:"),
        "the expert path and the goal stay hidden until revealed"
    );
    // Issue 17: the final step is shown first, its objects named in words, and the keys
    // that move the scrubber are listed.
    assert!(page.contains("class=\"current\">seen here: "), "{page}");
    // This episode ran out of steps, and the page says so (issue 26), as the terminal does.
    assert!(page.contains("end of the trajectory (step limit)"));
    assert!(!page.contains("the agent stopped here"));
    assert!(page.contains("<kbd>Home</kbd>/<kbd>End</kbd>"));
    let (_, revealed, _) = send(&app, get("/s/f1?reveal=1")).await;
    assert!(revealed.contains("class=\"expert\""));
    let (s, png, h) = send(&app, get("/s/f1/pano/1/0")).await;
    assert_eq!(s, StatusCode::OK);
    assert_eq!(h[header::CONTENT_TYPE], "image/png");
    assert!(png.len() > 1000);
    let (s, _, _) = send(&app, get("/s/f1/pano/9/0")).await;
    assert_eq!(s, StatusCode::NOT_FOUND, "a stale episode's picture");

    // Live events: a subscriber hears about an answer given elsewhere.
    let events = app.clone().oneshot(get("/s/f1/events")).await.unwrap();
    assert_eq!(events.headers()[header::CONTENT_TYPE], "text/event-stream");
    let mut body = events.into_body();
    let (_, st) = json_of(&app, get("/api/sessions/f1")).await;
    let ep = st["pending"]["episode_id"].as_str().unwrap().to_string();
    let (s, _) = json_of(
        &app,
        post(
            "/api/sessions/f1/feedback",
            json!({"episode_id": ep, "seq": 1, "feedback": "success"}),
        ),
    )
    .await;
    assert_eq!(s, StatusCode::OK);
    let frame = tokio::time::timeout(Duration::from_secs(20), body.frame())
        .await
        .expect("an event within 20 s")
        .unwrap()
        .unwrap();
    let text = String::from_utf8_lossy(frame.data_ref().unwrap()).into_owned();
    assert!(
        text.contains("event: update") && text.contains("\"next_seq\":2"),
        "{text}"
    );

    let (s, m) = json_of(&app, get("/api/sessions/f1/metrics")).await;
    assert_eq!(s, StatusCode::OK);
    assert_eq!(m["answered"], 1);
    assert_eq!(m["labelled_success"], 1);
    let (_, c) = json_of(&app, get("/api/sessions/f1/curves")).await;
    assert_eq!(c["weight_l1"].as_array().unwrap().len(), 1);
    let (s, csv, h) = send(&app, get("/api/sessions/f1/export?format=csv")).await;
    assert_eq!(s, StatusCode::OK);
    assert!(
        h[header::CONTENT_TYPE]
            .to_str()
            .unwrap()
            .starts_with("text/csv")
    );
    assert_eq!(
        h[header::CONTENT_DISPOSITION],
        "attachment; filename=\"f1-labels.csv\"",
        "the export downloads as a file"
    );
    assert_eq!(csv.lines().count(), 2);
    let (s, _, _) = send(&app, get("/api/sessions/f1/export?format=xml")).await;
    assert_eq!(s, StatusCode::BAD_REQUEST);
    let (s, list) = json_of(&app, get("/api/sessions")).await;
    assert_eq!(s, StatusCode::OK);
    assert_eq!(list["sessions"][0]["name"], "f1");
    let (s, summary, _) = send(&app, get("/s/f1/summary")).await;
    assert_eq!(s, StatusCode::OK);
    assert!(summary.contains("1 / 5 answered"));
    let (_, index, _) = send(&app, get("/")).await;
    assert!(index.contains("href=\"/s/f1\""));
    // Issue 37: the pickers offer the synthetic worlds and the session's own policy; the
    // policies cached on this machine vary machine to machine and are left out.
    assert!(
        index.contains(r#"<option value="synth:7" selected>"#),
        "{index}"
    );
    assert!(
        index.contains(r#"<option value="f1/policy.safetensors">"#),
        "{index}"
    );
    let index = without_cached_policies(&index);
    insta::assert_snapshot!("index_page", index);
    let (_, summary_page, _) = send(&app, get("/s/f1/summary")).await;
    // The update time differs run to run.
    let summary_page: String = summary_page
        .lines()
        .map(|l| {
            if l.contains("update") {
                "(update time line)"
            } else {
                l
            }
        })
        .collect::<Vec<_>>()
        .join("\n");
    insta::assert_snapshot!("summary_page", summary_page);
}

/// Issue 13: a server fault is logged, and the client is told only that it happened, never
/// the detail (here the path of a policy file that went missing under a session).
#[tokio::test(flavor = "multi_thread")]
async fn a_server_fault_answers_a_generic_message() {
    let (app, state, root) = app("fault");
    create(&app, "broken", 3).await;
    state.hub.close_all();
    std::fs::remove_file(root.join("broken/policy.safetensors")).unwrap();
    let (s, body, _) = send(&app, get("/api/sessions/broken")).await;
    assert_eq!(s, StatusCode::INTERNAL_SERVER_ERROR, "{body}");
    let v: Value = serde_json::from_str(&body).unwrap();
    assert_eq!(v["error"], feedtta::web::SERVER_FAULT);
    assert!(!body.contains("safetensors") && !body.contains(root.to_str().unwrap()));
}

fn post_cookie(uri: &str, body: &str, headers: &[(&str, &str)]) -> Request<Body> {
    let mut r = Request::post(uri)
        .header(header::COOKIE, format!("feedtta_token={TOKEN}"))
        .header(header::CONTENT_TYPE, "application/x-www-form-urlencoded");
    for (k, v) in headers {
        r = r.header(*k, *v);
    }
    r.body(Body::from(body.to_string())).unwrap()
}

/// Issue 14, items 1 and 2: every numeric setting is bounded and every field is checked,
/// whatever the method, from the API and the form alike; nothing is created.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn out_of_range_settings_are_refused_at_creation() {
    let (app, _, root) = app("ranges");
    for body in [
        json!({"name": "r1", "lr": 3.4e38}),
        json!({"name": "r1", "lr": 1e30}),
        json!({"name": "r1", "lr": -1}),
        json!({"name": "r1", "p": "NaN", "reg": "none"}),
        json!({"name": "r1", "p": 2, "method": "tent"}),
        json!({"name": "r1", "alpha": 1e9}),
        json!({"name": "r1", "alpha": "inf", "method": "fstta"}),
        json!({"name": "r1", "episodes": 0}),
    ] {
        let (s, v) = json_of(&app, post("/api/sessions", body.clone())).await;
        assert_eq!(s, StatusCode::BAD_REQUEST, "{body} -> {v}");
    }
    let form = Request::post("/sessions")
        .header(header::AUTHORIZATION, format!("Bearer {TOKEN}"))
        .header(header::CONTENT_TYPE, "application/x-www-form-urlencoded")
        .body(Body::from("name=r1&lr=3.4e38"))
        .unwrap();
    assert_eq!(send(&app, form).await.0, StatusCode::BAD_REQUEST);
    assert!(!root.join("r1").exists(), "nothing left behind");
}

/// Issue 14, item 3 (in-process half; tests/serve.rs restarts a real server): the client id
/// is logged with the event, so a retry is recognised by a server that never saw it.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_retry_is_recognised_by_a_fresh_server() {
    let (app, state, root) = app("retry-restart");
    let v = create(&app, "s1", 4).await;
    let pending = &v["pending"];
    let answer = json!({"episode_id": pending["episode_id"], "seq": pending["seq"],
                        "feedback": "fail", "client": "tab-7"});
    let (s, first) = json_of(&app, post("/api/sessions/s1/feedback", answer.clone())).await;
    assert_eq!(s, StatusCode::OK, "{first}");
    state.hub.close_all();
    drop(app);
    let state = feedtta::web::AppState::new(
        root.clone(),
        TOKEN.into(),
        "synth:7".into(),
        Box::new(|_, p, _| Ok(p.map_or_else(policy, PathBuf::from))),
        None,
    );
    let app = feedtta::web::router(Arc::clone(&state));
    let (s, again) = json_of(&app, post("/api/sessions/s1/feedback", answer)).await;
    assert_eq!(s, StatusCode::OK, "{again}");
    assert_eq!(again["repeated"], true);
    assert_eq!(again["event"], first["event"]);
}

/// Issue 14, item 6: a state change carried by the cookie alone must come from a page of
/// this server.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn cross_site_form_posts_are_refused() {
    let (app, _, root) = app("csrf");
    for headers in [
        vec![],
        vec![
            ("origin", "http://127.0.0.1:9999"),
            ("host", "127.0.0.1:8080"),
        ],
        vec![("sec-fetch-site", "same-site")],
        vec![
            ("sec-fetch-site", "cross-site"),
            ("origin", "http://evil.example"),
        ],
    ] {
        let r = post_cookie("/sessions", "name=x1&world=synth%3A7&episodes=3", &headers);
        assert_eq!(send(&app, r).await.0, StatusCode::FORBIDDEN, "{headers:?}");
    }
    assert!(!root.join("x1").exists());
    let r = post_cookie(
        "/sessions",
        "name=x1&world=synth%3A7&episodes=3",
        &[("sec-fetch-site", "same-origin")],
    );
    assert_eq!(send(&app, r).await.0, StatusCode::SEE_OTHER);
}

/// Issue 14, item 7: the token redirect stays on this server.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_token_redirect_never_leaves_the_server() {
    let (app, _, _) = app("redirect");
    for (uri, to) in [
        (format!("//evil.example/?token={TOKEN}"), "/evil.example/"),
        (
            format!("///evil.example/x?token={TOKEN}"),
            "/evil.example/x",
        ),
    ] {
        let r = Request::get(uri.as_str()).body(Body::empty()).unwrap();
        let (s, _, h) = send(&app, r).await;
        assert_eq!(s, StatusCode::SEE_OTHER, "{uri}");
        assert_eq!(h[header::LOCATION], to, "{uri}");
    }
}

/// Issue 14, item 8: policies and data only from the configured places, and no error says
/// whether a file exists or what it holds.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn requests_cannot_read_the_servers_disk() {
    let (app, _, root) = app("places");
    let secret = std::env::temp_dir().join(format!("feedtta-secret-{}", std::process::id()));
    std::fs::write(&secret, "TOP-SECRET-CONTENT").unwrap();
    let mut answers = Vec::new();
    for p in [secret.to_str().unwrap(), "/etc/passwd", "/no/such/file"] {
        let (s, v) = json_of(
            &app,
            post("/api/sessions", json!({"name": "p1", "policy": p})),
        )
        .await;
        assert_eq!(s, StatusCode::BAD_REQUEST, "{p}");
        assert!(!v.to_string().contains("TOP-SECRET") && !v.to_string().contains("root:"));
        answers.push(v);
    }
    assert!(answers.windows(2).all(|w| w[0] == w[1]), "{answers:?}");
    let mut worlds = Vec::new();
    for w in ["r2r:/etc", "r2r:/no/such/dir"] {
        let (s, v) = json_of(
            &app,
            post("/api/sessions", json!({"name": "p1", "world": w})),
        )
        .await;
        assert_eq!(s, StatusCode::BAD_REQUEST, "{w}");
        worlds.push(v);
    }
    assert_eq!(worlds[0], worlds[1]);
    // A file under the sessions directory that is no checkpoint: refused, not quoted.
    std::fs::write(root.join("junk.safetensors"), "NOT-A-CHECKPOINT-CONTENT").unwrap();
    let (s, v) = json_of(
        &app,
        post(
            "/api/sessions",
            json!({"name": "p1", "policy": "junk.safetensors"}),
        ),
    )
    .await;
    assert_eq!(s, StatusCode::BAD_REQUEST);
    assert!(!v.to_string().contains("NOT-A-CHECKPOINT"), "{v}");
    let _ = std::fs::remove_file(&secret);
}

/// Issue 14, item 10: names that would reorder or hide text are refused; formulas in the
/// CSV export stay text.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn names_cannot_hide_text_or_run_formulas() {
    let (app, _, _) = app("names");
    let v = create(&app, "n1", 4).await;
    let pending = &v["pending"];
    // ... nor take the name of the session's own predictor.
    for bad in ["ana\u{202e}gnp.exe", "zero\u{200b}width", "predictor"] {
        let answer = json!({"episode_id": pending["episode_id"], "seq": pending["seq"],
                            "feedback": "fail", "annotator": bad});
        let (s, _) = json_of(&app, post("/api/sessions/n1/feedback", answer)).await;
        assert_eq!(s, StatusCode::BAD_REQUEST, "{bad:?}");
    }
    let answer = json!({"episode_id": pending["episode_id"], "seq": pending["seq"],
                        "feedback": "fail", "annotator": "=HYPERLINK(\"http://x\")"});
    assert_eq!(
        json_of(&app, post("/api/sessions/n1/feedback", answer))
            .await
            .0,
        StatusCode::OK
    );
    let (s, csv, _) = send(&app, get("/api/sessions/n1/export?format=csv")).await;
    assert_eq!(s, StatusCode::OK);
    assert!(csv.contains("'=HYPERLINK"), "{csv}");
    assert!(
        !csv.contains(",=HYPERLINK") && !csv.contains(",\"=HYPERLINK"),
        "{csv}"
    );
}

/// Issue 14, items 12 and 13: an idle session is closed (its lock released, so a terminal
/// can open it) and reopened on the next request; viewing a page does not keep it open.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn idle_sessions_are_closed_and_reopened_on_demand() {
    let (app, state, root) = app("idle");
    create(&app, "i1", 4).await;
    assert_eq!(send(&app, get("/s/i1")).await.0, StatusCode::OK);
    assert_eq!(state.hub.open_count(), 1);
    assert!(
        feedtta::session::Session::open(&root.join("i1")).is_err(),
        "open here: locked"
    );
    let s = Arc::clone(&state);
    let closed = tokio::task::spawn_blocking(move || s.hub.close_idle(Duration::ZERO))
        .await
        .unwrap();
    assert_eq!(closed, 1);
    assert_eq!(state.hub.open_count(), 0);
    let s = feedtta::session::Session::open(&root.join("i1")).expect("the lock is free");
    drop(s);
    let (st, v) = json_of(&app, get("/api/sessions/i1")).await;
    assert_eq!(st, StatusCode::OK, "{v}");
    assert_eq!(state.hub.open_count(), 1, "reopened on demand");
}

/// Issue 14, item 13: opening one session (which re-executes its log) holds up no request
/// for another: each session has its own lock.
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn opening_a_session_holds_up_no_other() {
    let (app, state, root) = app("per-session");
    create(&app, "small", 4).await;
    // A session whose log takes a while to re-execute (no checkpoints).
    let settings = new_session(5, 120, 100_000);
    let dir = root.join("big");
    tokio::task::spawn_blocking(move || {
        let mut s = feedtta::session::Session::create(&dir, &settings).unwrap();
        for _ in 0..100 {
            let c = s
                .command_for(feedtta::session::Decision::Fail, None)
                .unwrap();
            s.apply(c).unwrap();
        }
    })
    .await
    .unwrap();
    let app2 = app.clone();
    let t0 = std::time::Instant::now();
    let big = tokio::spawn(async move { json_of(&app2, get("/api/sessions/big")).await });
    tokio::time::sleep(Duration::from_millis(50)).await;
    let t1 = std::time::Instant::now();
    let (s, _) = json_of(&app, get("/api/sessions/small")).await;
    let small = t1.elapsed();
    assert_eq!(s, StatusCode::OK);
    let (s, v) = big.await.unwrap();
    let open = t0.elapsed();
    assert_eq!(s, StatusCode::OK, "{v}");
    assert!(
        small * 4 < open,
        "the other session answered in {small:?} while the big one took {open:?} to open"
    );
    state.hub.close_all();
}

/// A session created with a label budget asks the browser about only its chosen episodes:
/// the page offers the predictor's guess folded away (shown on `p`), after the budget the
/// predictor has answered the rest, and the summary shows its labels, its quality and the
/// reliability curve.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_budgeted_session_asks_the_browser_only_its_chosen_episodes() {
    let (app, _state, _root) = app("budget");
    let (s, v) = json_of(
        &app,
        post(
            "/api/sessions",
            json!({"name": "b", "world": "synth:7", "episodes": 10, "seed": 3, "budget": 2}),
        ),
    )
    .await;
    assert_eq!(s, StatusCode::CREATED, "{v}");
    let (_, page, _) = send(&app, get("/s/b")).await;
    assert!(
        page.contains(r#"<details id="guess"><summary>Predictor's guess"#),
        "{page}"
    );
    for _ in 0..2 {
        let (_, st) = json_of(&app, get("/api/sessions/b")).await;
        let (ep, seq) = (&st["pending"]["episode_id"], &st["pending"]["seq"]);
        let (s, a) = json_of(
            &app,
            post(
                "/api/sessions/b/feedback",
                json!({"episode_id": ep, "seq": seq, "feedback": "fail"}),
            ),
        )
        .await;
        assert_eq!(s, StatusCode::OK, "{a}");
    }
    let (_, st) = json_of(&app, get("/api/sessions/b")).await;
    assert!(
        st["pending"].is_null(),
        "the predictor answered the rest: {st}"
    );
    // The answers came from the API without a name ("web"): the page says "you" only to
    // the browser whose cookie names them.
    let (_, page, _) = send(&app, get("/s/b")).await;
    assert!(page.contains("web said fail to"), "{page}");
    let mut mine = get("/s/b");
    mine.headers_mut().insert(
        header::COOKIE,
        "theme=dark; feedtta_annotator=web".parse().unwrap(),
    );
    let (_, page, _) = send(&app, mine).await;
    assert!(page.contains("you said fail to"), "{page}");
    assert!(page.contains("(+8 by the predictor)"), "{page}");
    let (_, summary, _) = send(&app, get("/s/b/summary")).await;
    for what in [
        "answered 8 episodes not asked",
        "success guess",
        "reliability",
    ] {
        assert!(summary.contains(what), "{what}: {summary}");
    }
    let (s, v) = json_of(
        &app,
        post("/api/sessions", json!({"name": "c", "budget": "lots"})),
    )
    .await;
    assert_eq!(s, StatusCode::BAD_REQUEST, "{v}");
}

/// Issue 25, item 8: names that read as the predictor's, whatever their case, spacing,
/// script or width, and names that look empty are refused; item 10: a cell with `;` is
/// quoted and a fullwidth `＝` escaped in the CSV export.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn look_alike_names_are_refused_and_every_formula_stays_text() {
    let (app, _, _) = app("look-alike");
    let mut v = create(&app, "n1", 6).await;
    for bad in [
        "Predictor",
        " predictor",
        "predictor\u{a0}",
        "pr\u{435}dictor",
        "\u{ff50}\u{ff52}\u{ff45}\u{ff44}\u{ff49}\u{ff43}\u{ff54}\u{ff4f}\u{ff52}",
        "\u{3164}\u{3164}",
        "\u{2800}",
        "\u{115f}",
    ] {
        let pending = &v["pending"];
        let answer = json!({"episode_id": pending["episode_id"], "seq": pending["seq"],
                            "feedback": "fail", "annotator": bad});
        let (s, e) = json_of(&app, post("/api/sessions/n1/feedback", answer)).await;
        assert_eq!(s, StatusCode::BAD_REQUEST, "{bad:?}: {e}");
    }
    for name in ["x;=1+1", "\u{ff1d}1+1"] {
        let pending = &v["pending"];
        let answer = json!({"episode_id": pending["episode_id"], "seq": pending["seq"],
                            "feedback": "fail", "annotator": name});
        let (s, r) = json_of(&app, post("/api/sessions/n1/feedback", answer)).await;
        assert_eq!(s, StatusCode::OK, "{r}");
        v = r["state"].clone();
    }
    let (_, csv, _) = send(&app, get("/api/sessions/n1/export?format=csv")).await;
    assert!(csv.contains("\"x;=1+1\""), "{csv}");
    assert!(csv.contains("'\u{ff1d}1+1"), "{csv}");
    assert!(!csv.contains(",\u{ff1d}1+1"), "{csv}");
}

/// Issue 25, item 5: every path field of a world spec (`|wordnet=` too) is read only from
/// `--data-dir`, with one answer whether the path exists or not.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_path_of_a_world_spec_stays_in_the_data_dir() {
    let data = std::env::temp_dir().join(format!("feedtta-web-data-{}", std::process::id()));
    std::fs::create_dir_all(data.join("r2r")).unwrap();
    let options = feedtta::web::ServeOptions {
        data_dir: Some(data.clone()),
        ..feedtta::web::ServeOptions::default()
    };
    let (app, _, _) = app_with("wordnet", options);
    let inside = data.join("r2r").canonicalize().unwrap();
    let mut answers = Vec::new();
    for field in ["wordnet", "bbox", "connectivity"] {
        for p in ["/etc/passwd", "/etc", "/no/such/dir"] {
            let world = format!("r2r:{}|{field}={p}", inside.display());
            let (s, v) = json_of(
                &app,
                post("/api/sessions", json!({"name": "w1", "world": world})),
            )
            .await;
            assert_eq!(s, StatusCode::BAD_REQUEST, "{field}={p}: {v}");
            assert!(!v.to_string().contains("/etc"), "{v}");
            answers.push(v);
        }
    }
    assert!(answers.windows(2).all(|w| w[0] == w[1]), "{answers:?}");
    let _ = std::fs::remove_dir_all(&data);
}

/// Issue 25, item 9: a locked session's 409 and a corrupt session's row say which session,
/// not where it lives on the server or what its lock file holds.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn errors_name_the_session_not_its_path() {
    let (app, _, root) = app("no-paths");
    let settings = new_session(1, 4, 2);
    let dir = root.join("held");
    let held = tokio::task::spawn_blocking(move || {
        feedtta::session::Session::create(&dir, &settings).unwrap()
    })
    .await
    .unwrap();
    let (s, v) = json_of(&app, get("/api/sessions/held")).await;
    assert_eq!(s, StatusCode::CONFLICT, "{v}");
    let text = v.to_string();
    assert!(text.contains("`held`"), "{text}");
    let root_text = root.display().to_string();
    assert!(
        !text.contains(&root_text) && !text.contains("pid "),
        "{text}"
    );
    drop(held);
    std::fs::create_dir_all(root.join("broken")).unwrap();
    std::fs::write(root.join("broken/session.json"), "{not json").unwrap();
    let (s, list, _) = send(&app, get("/api/sessions")).await;
    assert_eq!(s, StatusCode::OK);
    assert!(list.contains("broken"), "{list}");
    assert!(!list.contains(&root_text), "{list}");
    let (_, page, _) = send(&app, get("/")).await;
    assert!(!page.contains(&root_text), "{page}");
}

/// Issue 25, item 4: creations per minute and open sessions are capped (429 and 503, each
/// saying why), and the page's form offers every method of the engine's list.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn creations_and_open_sessions_are_capped() {
    let options = feedtta::web::ServeOptions {
        creates_per_minute: 3,
        max_open_sessions: 2,
        ..feedtta::web::ServeOptions::default()
    };
    let (app, state, _) = app_with("caps", options);
    create(&app, "c1", 3).await;
    create(&app, "c2", 3).await;
    let body = json!({"name": "c3", "world": "synth:7", "episodes": 3});
    let (s, v) = json_of(&app, post("/api/sessions", body.clone())).await;
    assert_eq!(s, StatusCode::SERVICE_UNAVAILABLE, "{v}");
    assert!(
        v["error"]
            .as_str()
            .unwrap()
            .contains("too many open sessions"),
        "{v}"
    );
    let s2 = Arc::clone(&state);
    tokio::task::spawn_blocking(move || s2.hub.close_idle(Duration::ZERO))
        .await
        .unwrap();
    assert_eq!(state.hub.open_count(), 0);
    let (s, v) = json_of(
        &app,
        post(
            "/api/sessions",
            json!({"name": "c4", "world": "synth:7", "episodes": 3}),
        ),
    )
    .await;
    assert_eq!(
        s,
        StatusCode::TOO_MANY_REQUESTS,
        "the fourth creation in a minute: {v}"
    );
    assert!(v["error"].as_str().unwrap().contains("try again in"), "{v}");
    let (_, page, _) = send(&app, get("/")).await;
    for (_, m) in feedtta::learn::Method::ALL {
        assert!(page.contains(&format!("<option>{m}</option>")), "{m}");
    }
}

/// Issue 25, item 6: a refused command republishes the session's view, so a page that
/// showed a stale state (after a refusal that logged what was owed) catches up.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_refused_command_republishes_the_view() {
    let (app, state, _) = app("republish");
    let v = create(&app, "r1", 4).await;
    let answer = |client: &str| {
        json!({"episode_id": v["pending"]["episode_id"], "seq": v["pending"]["seq"],
               "feedback": "fail", "client": client})
    };
    let (s, r) = json_of(&app, post("/api/sessions/r1/feedback", answer("tab-1"))).await;
    assert_eq!(s, StatusCode::OK, "{r}");
    let worker = state.hub.get_open("r1").unwrap();
    let before = worker.snapshot().version;
    // The same answer from another tab: stale, refused by the session.
    let (s, r) = json_of(&app, post("/api/sessions/r1/feedback", answer("tab-2"))).await;
    assert_eq!(s, StatusCode::CONFLICT, "{r}");
    assert!(
        worker.snapshot().version > before,
        "no new snapshot after the refusal"
    );
}

/// Issue 25, item 4: `budget: 0` makes the predictor answer every episode. One request does
/// at most a slice of that work ([`feedtta::session::SETTLE_CHUNK`] answers); the worker
/// gives the rest between requests, publishing its progress, and a person's answer meanwhile
/// is told to wait. The log replays as any other.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_predictors_answers_are_given_in_the_background() {
    let (app, state, root) = app("background");
    let (s, v) = json_of(
        &app,
        post(
            "/api/sessions",
            json!({"name": "b0", "world": "synth:7", "episodes": 120, "seed": 3, "budget": 0}),
        ),
    )
    .await;
    assert_eq!(s, StatusCode::CREATED, "{v}");
    let answered = v["answered"].as_u64().unwrap() as usize;
    assert!(
        answered <= feedtta::session::SETTLE_CHUNK,
        "the creation gave {answered} answers itself"
    );
    let mut seen_busy = v["predictor_busy"] == true;
    let t0 = std::time::Instant::now();
    let last = loop {
        let (_, st) = json_of(&app, get("/api/sessions/b0")).await;
        if st["predictor_busy"] == true {
            seen_busy = true;
            assert!(st["pending"].is_null(), "{st}");
            // Nothing is a person's to answer yet.
            let (s, r) = json_of(
                &app,
                post(
                    "/api/sessions/b0/skip",
                    json!({"episode_id": "x_0", "seq": st["next_seq"]}),
                ),
            )
            .await;
            assert!(
                s == StatusCode::CONFLICT || s == StatusCode::BAD_REQUEST,
                "{s} {r}"
            );
        }
        if st["answered"] == 120 {
            break st;
        }
        assert!(t0.elapsed() < Duration::from_secs(300), "{st}");
        tokio::time::sleep(Duration::from_millis(50)).await;
    };
    assert!(seen_busy, "the predictor's work was seen under way");
    assert!(
        last["pending"].is_null() && last["predictor_busy"] == false,
        "{last}"
    );
    let (_, page, _) = send(&app, get("/s/b0")).await;
    assert!(page.contains("All 120 episodes are answered"), "{page}");
    state.hub.close_all();
    let report = feedtta::session::replay(&root.join("b0"), &mut |_, _| {}, None).expect("replays");
    assert_eq!(report.answers, 120);
}

/// Issue 25: the API takes every learner setting of the one list by name (`gamma` is not on
/// the form, yet the API and the CLI have it), and refuses a key it does not know rather
/// than ignore a typo.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_api_takes_every_learner_setting_and_refuses_unknown_ones() {
    let (app, _, root) = app("settings");
    let (s, v) = json_of(
        &app,
        post(
            "/api/sessions",
            json!({"name": "g1", "world": "synth:7", "episodes": 3, "gamma": 0.5,
                   "optimizer": "adam", "fail_weight": "0.5"}),
        ),
    )
    .await;
    assert_eq!(s, StatusCode::CREATED, "{v}");
    let config = std::fs::read_to_string(root.join("g1/session.json")).unwrap();
    assert!(
        config.contains("\"gamma\": 0.5") || config.contains("\"gamma\":0.5"),
        "{config}"
    );
    let (s, v) = json_of(
        &app,
        post(
            "/api/sessions",
            json!({"name": "g2", "world": "synth:7", "lrr": 0.1}),
        ),
    )
    .await;
    assert_eq!(s, StatusCode::BAD_REQUEST, "{v}");
    assert!(
        v["error"]
            .as_str()
            .unwrap()
            .contains("unknown setting `lrr`"),
        "{v}"
    );
    // The form's urlencoded fields go through the same list.
    let form = Request::post("/sessions")
        .header(header::AUTHORIZATION, format!("Bearer {TOKEN}"))
        .header(header::CONTENT_TYPE, "application/x-www-form-urlencoded")
        .body(Body::from(
            "name=g3&world=synth%3A7&split=val-unseen&policy=&budget=&method=atena&reg=sgr&p=0.05&alpha=-0.2&lr=0.003&episodes=3&seed=0",
        ))
        .unwrap();
    let (s, body, _) = send(&app, form).await;
    assert_eq!(s, StatusCode::SEE_OTHER, "{body}");
    let config = std::fs::read_to_string(root.join("g3/session.json")).unwrap();
    assert!(config.contains("atena"), "{config}");
}

/// Issue 35, item 2: every session setting of the table is a field of the API and the form,
/// with the table's defaults where none is given, and a split spelled as R2R spells it.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_web_sets_every_session_setting_from_its_table() {
    let (app, _, root) = app("session-settings");
    let (s, v) = json_of(
        &app,
        post(
            "/api/sessions",
            json!({"name": "t1", "world": "synth:7", "split": "val_seen", "episodes": 4,
                   "seed": 9, "rollout": "greedy", "checkpoint_every": 2}),
        ),
    )
    .await;
    assert_eq!(s, StatusCode::CREATED, "{v}");
    let read = |name: &str| -> Value {
        serde_json::from_str(
            &std::fs::read_to_string(root.join(name).join("session.json")).unwrap(),
        )
        .unwrap()
    };
    let c = read("t1");
    assert_eq!(c["split"], "val-seen", "{c}");
    assert_eq!(c["episodes"], 4, "{c}");
    assert_eq!(c["seed"], 9, "{c}");
    assert_eq!(c["rollout"], json!("Greedy"), "{c}");
    assert_eq!(c["checkpoint_every"], 2, "{c}");
    // Nothing given: each row's default.
    let defaults = feedtta::session::NewSession::default();
    let (s, v) = json_of(
        &app,
        post(
            "/api/sessions",
            json!({"name": "t2", "world": "synth:7", "episodes": 2}),
        ),
    )
    .await;
    assert_eq!(s, StatusCode::CREATED, "{v}");
    let c = read("t2");
    assert_eq!(c["split"], defaults.split.name(), "{c}");
    assert_eq!(c["seed"], defaults.seed, "{c}");
    assert_eq!(c["checkpoint_every"], defaults.checkpoint_every, "{c}");
    // The form's fields are the same rows.
    let form = Request::post("/sessions")
        .header(header::AUTHORIZATION, format!("Bearer {TOKEN}"))
        .header(header::CONTENT_TYPE, "application/x-www-form-urlencoded")
        .body(Body::from(
            "name=t3&world=synth%3A7&split=train&episodes=2&seed=&rollout=sample%3A0.25&checkpoint_every=3",
        ))
        .unwrap();
    let (s, body, _) = send(&app, form).await;
    assert_eq!(s, StatusCode::SEE_OTHER, "{body}");
    let c = read("t3");
    assert_eq!(c["split"], "train", "{c}");
    assert_eq!(c["checkpoint_every"], 3, "{c}");
    assert_eq!(c["seed"], defaults.seed, "{c}");
    for (field, value) in [
        ("rollout", json!("sample:0")),
        ("checkpoint_every", json!(0)),
        ("split", json!("test")),
    ] {
        let mut body = json!({"name": "t4", "world": "synth:7", "episodes": 2});
        body[field] = value;
        let (s, v) = json_of(&app, post("/api/sessions", body)).await;
        assert_eq!(s, StatusCode::BAD_REQUEST, "{field}: {v}");
        assert!(v["error"].as_str().unwrap().contains(field), "{field}: {v}");
    }
}

/// Issue 34: a decision the map shaped is said on the page and in the API, in the words the
/// terminal uses; the map needs no label (every answer here is a skip).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_decision_shaped_by_the_map_is_on_the_page() {
    let (app, _, _) = app("map-page");
    let (s, v) = json_of(
        &app,
        post(
            "/api/sessions",
            json!({"name": "m1", "world": "synth:7", "episodes": 80, "map": "on"}),
        ),
    )
    .await;
    assert_eq!(s, StatusCode::CREATED, "{v}");
    let mut line = None;
    for _ in 0..80 {
        let (_, st) = json_of(&app, get("/api/sessions/m1")).await;
        let Some(p) = st["pending"].as_object() else {
            break;
        };
        let lines: Vec<String> = p["memory"]
            .as_array()
            .unwrap()
            .iter()
            .map(|l| l.as_str().unwrap().to_string())
            .collect();
        if let Some(l) = lines.into_iter().find(|l| l.starts_with("map: ")) {
            line = Some(l);
            break;
        }
        let body = json!({"episode_id": p["episode_id"], "seq": p["seq"], "client": "t"});
        let (s, a) = json_of(&app, post("/api/sessions/m1/skip", body)).await;
        assert_eq!(s, StatusCode::OK, "{a}");
    }
    let line = line.expect("the map shaped some episode within 80");
    assert!(line.contains(": saw "), "{line}");
    let (s, page, _) = send(&app, get("/s/m1")).await;
    assert_eq!(s, StatusCode::OK);
    assert!(page.contains(&line), "{line} not on the page");
    // The map tells what earlier walks remembered from this one.
    assert!(
        page.contains(r#"class="remembered""#),
        "no remembered edge drawn"
    );
    assert!(page.contains("remembered from earlier walks"), "no legend");
}

/// Issue 26: the history page lists the answers, and the API changes an earlier one (one
/// logged event); a stale page's change is refused, a predictor's answer is not a target.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_earlier_answer_is_changed_from_the_history() {
    let (app, _state, _root) = app("relabel");
    let (s, v) = json_of(
        &app,
        post(
            "/api/sessions",
            json!({"name": "h", "world": "synth:7", "episodes": 5, "seed": 1}),
        ),
    )
    .await;
    assert_eq!(s, StatusCode::CREATED, "{v}");
    for feedback in ["fail", "fail"] {
        let (_, st) = json_of(&app, get("/api/sessions/h")).await;
        let (ep, seq) = (&st["pending"]["episode_id"], &st["pending"]["seq"]);
        let body = json!({"episode_id": ep, "seq": seq, "feedback": feedback, "annotator": "ann"});
        let (s, a) = json_of(&app, post("/api/sessions/h/feedback", body)).await;
        assert_eq!(s, StatusCode::OK, "{a}");
    }
    let (s, page, _) = send(&app, get("/s/h/history")).await;
    assert_eq!(s, StatusCode::OK);
    assert!(
        page.contains(r#"data-target="1" data-feedback="success""#),
        "{page}"
    );
    let (s, r) = json_of(
        &app,
        post(
            "/api/sessions/h/relabel",
            json!({"seq": 3, "target": 1, "feedback": "success", "annotator": "ann"}),
        ),
    )
    .await;
    assert_eq!(s, StatusCode::OK, "{r}");
    assert_eq!(r["event"]["action"], "relabel");
    let (s, r) = json_of(
        &app,
        post(
            "/api/sessions/h/relabel",
            json!({"seq": 3, "target": 2, "feedback": "success"}),
        ),
    )
    .await;
    assert_eq!(s, StatusCode::CONFLICT, "a stale page: {r}");
    let (s, r) = json_of(
        &app,
        post(
            "/api/sessions/h/relabel",
            json!({"seq": 4, "target": 9, "feedback": "maybe"}),
        ),
    )
    .await;
    assert_eq!(s, StatusCode::BAD_REQUEST, "{r}");
    let (_, page, _) = send(&app, get("/s/h/history")).await;
    assert!(
        page.contains("changed ann&#39;s fail on") || page.contains("changed ann's fail on"),
        "{page}"
    );
    assert!(page.contains("(applied again)"), "{page}");
}

/// Issue 24 (rewind): the summary offers revert and branch; the API and the forms revert to
/// an earlier event (a stale page is refused, a point past the end is a 400) and branch into
/// a new session (an existing name is a 409); the summary lists the annotators.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_session_is_reverted_and_branched_from_the_summary() {
    let (app, _state, _root) = app("rewind");
    let (s, v) = json_of(
        &app,
        post(
            "/api/sessions",
            json!({"name": "r", "world": "synth:7", "episodes": 6, "seed": 2}),
        ),
    )
    .await;
    assert_eq!(s, StatusCode::CREATED, "{v}");
    for feedback in ["fail", "success", "fail"] {
        let (_, st) = json_of(&app, get("/api/sessions/r")).await;
        let (ep, seq) = (&st["pending"]["episode_id"], &st["pending"]["seq"]);
        let body = json!({"episode_id": ep, "seq": seq, "feedback": feedback, "annotator": "ann"});
        let (s, a) = json_of(&app, post("/api/sessions/r/feedback", body)).await;
        assert_eq!(s, StatusCode::OK, "{a}");
    }
    let (s, page, _) = send(&app, get("/s/r/summary")).await;
    assert_eq!(s, StatusCode::OK);
    assert!(page.contains(r#"action="/s/r/revert""#) && page.contains(r#"action="/s/r/branch""#));
    assert!(page.contains(r#"name="seq" value="4""#), "{page}");
    assert!(page.contains("ann: 3 labels"), "{page}");
    let (s, r) = json_of(
        &app,
        post("/api/sessions/r/revert", json!({"seq": 4, "to": 1})),
    )
    .await;
    assert_eq!(s, StatusCode::OK, "{r}");
    assert_eq!(
        (r["event"]["action"].as_str(), r["event"]["undone"].as_u64()),
        (Some("revert"), Some(1))
    );
    let (_, st) = json_of(&app, get("/api/sessions/r")).await;
    assert_eq!(st["answered"], 1);
    let (s, r) = json_of(
        &app,
        post("/api/sessions/r/revert", json!({"seq": 4, "to": 0})),
    )
    .await;
    assert_eq!(s, StatusCode::CONFLICT, "stale: {r}");
    let (s, r) = json_of(
        &app,
        post("/api/sessions/r/revert", json!({"seq": 5, "to": 9})),
    )
    .await;
    assert_eq!(s, StatusCode::BAD_REQUEST, "past the end: {r}");
    // The form: back to the state after event 3, when all three answers were in effect.
    let (s, _, h) = send(
        &app,
        post_cookie(
            "/s/r/revert",
            "seq=5&to=3",
            &[("sec-fetch-site", "same-origin")],
        ),
    )
    .await;
    assert_eq!(s, StatusCode::SEE_OTHER);
    assert_eq!(h[header::LOCATION], "/s/r/summary");
    let (_, st) = json_of(&app, get("/api/sessions/r")).await;
    assert_eq!(st["answered"], 3);
    let (s, r) = json_of(
        &app,
        post("/api/sessions/r/branch", json!({"at": 2, "name": "r2"})),
    )
    .await;
    assert_eq!(s, StatusCode::CREATED, "{r}");
    let (_, st) = json_of(&app, get("/api/sessions/r2")).await;
    assert_eq!(st["answered"], 2);
    let (s, _) = json_of(
        &app,
        post("/api/sessions/r/branch", json!({"at": 1, "name": "r2"})),
    )
    .await;
    assert_eq!(s, StatusCode::CONFLICT);
    let (s, _) = json_of(
        &app,
        post("/api/sessions/r/branch", json!({"at": 99, "name": "r3"})),
    )
    .await;
    assert_eq!(s, StatusCode::BAD_REQUEST);
    let (s, _, h) = send(
        &app,
        post_cookie(
            "/s/r/branch",
            "at=1&name=r4",
            &[("sec-fetch-site", "same-origin")],
        ),
    )
    .await;
    assert_eq!(s, StatusCode::SEE_OTHER);
    assert_eq!(h[header::LOCATION], "/s/r4/summary");
}

/// Issue 37, item 8: `"feedback": "unsure"` with a reason and a comment on any answer; bad
/// ones are 400s saying why; the history page, the session page and the export carry them.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_unsure_answer_with_a_reason_and_comments_reach_the_history_and_the_export() {
    let (app, _state, _root) = app("unsure");
    create(&app, "u", 5).await;
    let (s, page, _) = send(&app, get("/s/u")).await;
    assert_eq!(s, StatusCode::OK);
    assert!(page.contains(r#"id="unsure""#), "{page}");
    assert!(page.contains(r#"<option value="broken_episode">broken episode</option>"#));
    assert!(page.contains(r#"id="comment" name="comment" maxlength="500""#));
    let pending = |app: Router| async move {
        let (_, st) = json_of(&app, get("/api/sessions/u")).await;
        (
            st["pending"]["episode_id"].clone(),
            st["pending"]["seq"].clone(),
        )
    };
    let (ep, seq) = pending(app.clone()).await;
    let refused = [
        (
            json!({"feedback": "unsure", "reason": "bored"}),
            "reason must be one of cant_tell, broken_episode",
        ),
        (
            json!({"feedback": "success", "reason": "cant_tell"}),
            "a reason goes with \"feedback\": \"unsure\" only",
        ),
        (
            json!({"feedback": "maybe"}),
            "\"success\", \"fail\" or \"unsure\"",
        ),
        (
            json!({"feedback": "fail", "comment": "x".repeat(501)}),
            "comment: 501 characters; at most 500",
        ),
        (json!({"feedback": "fail", "comment": "a\u{0}b"}), "U+0000"),
    ];
    for (extra, says) in refused {
        let mut body = json!({"episode_id": ep, "seq": seq, "annotator": "ann"});
        body.as_object_mut()
            .unwrap()
            .extend(extra.as_object().unwrap().clone());
        let (s, v) = json_of(&app, post("/api/sessions/u/feedback", body)).await;
        assert_eq!(s, StatusCode::BAD_REQUEST, "{v}");
        assert!(v["error"].as_str().unwrap().contains(says), "{v}");
    }
    let body = json!({"episode_id": ep, "seq": seq, "feedback": "unsure", "reason": "broken_episode",
                      "comment": "=the door is <b>missing</b>", "annotator": "ann"});
    let (s, v) = json_of(&app, post("/api/sessions/u/feedback", body)).await;
    assert_eq!(s, StatusCode::OK, "{v}");
    assert_eq!(v["event"]["action"], "skip");
    assert_eq!(v["event"]["reason"], "broken_episode");
    assert_eq!(v["event"]["comment"], "=the door is <b>missing</b>");
    // No reason: can't tell. A comment on a label and on a bare skip.
    for (route, body) in [
        ("feedback", json!({"feedback": "unsure"})),
        (
            "feedback",
            json!({"feedback": "success", "comment": "clearly there"}),
        ),
        ("skip", json!({"comment": "later"})),
    ] {
        let (ep, seq) = pending(app.clone()).await;
        let mut b = json!({"episode_id": ep, "seq": seq, "annotator": "ann"});
        b.as_object_mut()
            .unwrap()
            .extend(body.as_object().unwrap().clone());
        let (s, v) = json_of(&app, post(&format!("/api/sessions/u/{route}"), b)).await;
        assert_eq!(s, StatusCode::OK, "{v}");
    }
    let (s, v) = json_of(
        &app,
        post(
            "/api/sessions/u/skip",
            json!({"episode_id": ep, "seq": 5, "reason": "other"}),
        ),
    )
    .await;
    assert_eq!(
        s,
        StatusCode::BAD_REQUEST,
        "a skip with a reason is unsure: {v}"
    );
    let (_, page, _) = send(&app, get("/s/u/history")).await;
    assert!(page.contains("unsure (broken episode)"), "{page}");
    assert!(page.contains("unsure (can&#39;t tell)") || page.contains("unsure (can't tell)"));
    assert!(
        page.contains("=the door is &#60;b&#62;missing") && !page.contains("<b>missing"),
        "escaped: {page}"
    );
    assert!(page.contains("clearly there"));
    let (s, jsonl, _) = send(&app, get("/api/sessions/u/export?format=jsonl")).await;
    assert_eq!(s, StatusCode::OK);
    let rows: Vec<Value> = jsonl
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let said: Vec<(&str, Option<&str>, Option<&str>)> = rows
        .iter()
        .map(|r| {
            (
                r["feedback"].as_str().unwrap(),
                r["reason"].as_str(),
                r["comment"].as_str(),
            )
        })
        .collect();
    assert_eq!(
        said,
        [
            (
                "unsure",
                Some("broken_episode"),
                Some("=the door is <b>missing</b>")
            ),
            ("unsure", Some("cant_tell"), None),
            ("success", None, Some("clearly there")),
        ],
        "the bare skip is not exported"
    );
    let (_, csv, _) = send(&app, get("/api/sessions/u/export?format=csv")).await;
    let first = csv.lines().nth(1).unwrap();
    // A comment starting a formula stays text.
    assert!(
        first.ends_with(",broken_episode,'=the door is <b>missing</b>"),
        "{first}"
    );
}

/// Issue 37: after a change of an earlier answer, the answers whose episodes now walk
/// elsewhere are shown first on the session page (a button judges the new walk, a relabel
/// of that answer); the history lists each answer's instruction and opens it to watch
/// again, its panorama served for the answer's event.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn answers_to_judge_again_come_first_and_any_answer_can_be_watched_again() {
    let (app, _state, _root) = app("judge-again");
    let (s, v) = json_of(
        &app,
        post(
            "/api/sessions",
            json!({"name": "j", "world": "synth:7", "episodes": 14, "seed": 3, "lr": 0.05}),
        ),
    )
    .await;
    assert_eq!(s, StatusCode::CREATED, "{v}");
    for feedback in "sfssfssfssfs".chars() {
        let (_, st) = json_of(&app, get("/api/sessions/j")).await;
        let (ep, seq) = (&st["pending"]["episode_id"], &st["pending"]["seq"]);
        let feedback = if feedback == 's' { "success" } else { "fail" };
        let body = json!({"episode_id": ep, "seq": seq, "feedback": feedback, "annotator": "ann"});
        let (s, a) = json_of(&app, post("/api/sessions/j/feedback", body)).await;
        assert_eq!(s, StatusCode::OK, "{a}");
    }
    // Watched again from the history: its instruction, its walk, its panorama.
    let (_, page, _) = send(&app, get("/s/j/history")).await;
    assert!(page.contains(r#"href="/s/j?answer=2""#), "{page}");
    let (_, st) = json_of(&app, get("/api/sessions/j")).await;
    let (s, page, _) = send(&app, get("/s/j?answer=2")).await;
    assert_eq!(s, StatusCode::OK);
    assert!(
        page.contains("Watching answer 2 again (fail by ann)"),
        "{page}"
    );
    assert!(page.contains(r#"data-target="2""#), "{page}");
    assert!(page.contains(r#"src="/s/j/pano/2/"#), "{page}");
    let (s, png, headers) = send(&app, get("/s/j/pano/2/0")).await;
    assert_eq!(s, StatusCode::OK, "{png}");
    assert_eq!(headers[header::CONTENT_TYPE], "image/png");
    let seq = st["next_seq"].as_u64().unwrap();
    let (s, r) = json_of(
        &app,
        post(
            "/api/sessions/j/relabel",
            json!({"seq": seq, "target": 1, "feedback": "fail", "annotator": "ann"}),
        ),
    )
    .await;
    assert_eq!(s, StatusCode::OK, "{r}");
    let (_, st) = json_of(&app, get("/api/sessions/j")).await;
    let queue = st["judge_again"].as_array().unwrap();
    assert!(!queue.is_empty(), "{st}");
    let (_, page, _) = send(&app, get("/s/j")).await;
    assert!(
        page.contains(&format!("Judge again ({} waiting)", queue.len())),
        "{page}"
    );
    assert!(page.contains("now walks elsewhere"), "{page}");
    // Its buttons change that answer, not the pending episode.
    let target = page
        .split(r#"data-target=""#)
        .nth(1)
        .and_then(|t| t.split('"').next())
        .and_then(|t| t.parse::<u64>().ok())
        .expect("the page names the answer its buttons change");
    assert_eq!(Some(target), queue[0]["seq"].as_u64());
    let (_, page, _) = send(&app, get("/s/j/history")).await;
    assert!(page.contains("judge again"), "{page}");
    assert!(page.contains("of its old walk"), "{page}");
}

/// `html` without the options naming the policies of this machine's cache.
fn without_cached_policies(html: &str) -> String {
    let mut out = String::new();
    let mut rest = html;
    while let Some(i) = rest.find("<option value=\"") {
        let (before, from) = rest.split_at(i);
        out.push_str(before);
        let end = from
            .find("</option>")
            .map_or(from.len(), |e| e + "</option>".len());
        let value = &from["<option value=\"".len()..];
        let cached = value.starts_with("base-")
            || value.starts_with("graph-")
            || from[..end].contains("has a cached policy");
        if !cached {
            out.push_str(&from[..end]);
        }
        rest = &from[end..];
    }
    out.push_str(rest);
    out
}

/// Issue 37, item 7: the form's pickers send what the server listed, and a spec typed into
/// the free-text field beside a picker wins over the picker.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_form_takes_a_picked_policy_and_a_typed_world_wins() {
    let (app, _, _) = app("pickers");
    let form = |body: &'static str| {
        Request::post("/sessions")
            .header(header::AUTHORIZATION, format!("Bearer {TOKEN}"))
            .header(header::CONTENT_TYPE, "application/x-www-form-urlencoded")
            .body(Body::from(body))
            .unwrap()
    };
    let (s, body, _) = send(&app, form("name=p1&world=synth%3A7&episodes=2&world_text=")).await;
    assert_eq!(s, StatusCode::SEE_OTHER, "{body}");
    // The first session's policy is on the picker now, by the name the form sends back.
    let (_, index, _) = send(&app, get("/")).await;
    assert!(
        index.contains(r#"<option value="p1/policy.safetensors">"#),
        "{index}"
    );
    let (s, body, _) = send(
        &app,
        form("name=p2&world=synth%3A7&episodes=2&policy=p1%2Fpolicy.safetensors&policy_text="),
    )
    .await;
    assert_eq!(s, StatusCode::SEE_OTHER, "{body}");
    // A typed world is the one used: here a bad one, refused by name.
    let (s, body, _) = send(
        &app,
        form("name=p3&world=synth%3A7&episodes=2&world_text=synth%3Aseven"),
    )
    .await;
    assert_eq!(s, StatusCode::BAD_REQUEST);
    assert!(body.contains("synth:seven"), "{body}");
    // A typed policy outside the places the server offers is refused the same way.
    let (s, body, _) = send(
        &app,
        form("name=p4&world=synth%3A7&episodes=2&policy=p1%2Fpolicy.safetensors&policy_text=%2Fetc%2Fpasswd"),
    )
    .await;
    assert_eq!(s, StatusCode::BAD_REQUEST);
    assert!(body.contains("no such checkpoint"), "{body}");
}
