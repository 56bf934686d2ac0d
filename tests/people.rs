//! People with keys and roles (issue 36), request by request against the router: a key is
//! its person's, a role bounds what it may do, and an annotator reads no truth or gold from
//! any endpoint.

mod common;
use common::shipped_policy as policy;

use std::path::PathBuf;
use std::sync::Arc;

use axum::Router;
use axum::body::Body;
use axum::http::{Request, StatusCode, header};
use http_body_util::BodyExt;
use serde_json::{Value, json};
use tower::ServiceExt;

use feedtta::people::{Role, Roster, key_from};

const TOKEN: &str = "people-token-0123456789";

struct Team {
    app: Router,
    root: PathBuf,
    ana: String,
    bo: String,
    rev: String,
}

/// A server with an annotator `ana`, another `bo` and a reviewer `rev`, and a session `g`
/// with gold episodes, two people per episode, made by the admin's token.
async fn team(name: &str, overlap: bool) -> Team {
    let root = std::env::temp_dir().join(format!("feedtta-people-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    std::fs::create_dir_all(&root).unwrap();
    let (ana, bo, rev) = (key_from(&[1; 32]), key_from(&[2; 32]), key_from(&[3; 32]));
    Roster::add(&root, "ana", Role::Annotator, &ana).unwrap();
    Roster::add(&root, "bo", Role::Annotator, &bo).unwrap();
    Roster::add(&root, "rev", Role::Reviewer, &rev).unwrap();
    let state = feedtta::web::AppState::new(
        root.clone(),
        TOKEN.into(),
        "synth:7".into(),
        Box::new(|_, p, _| Ok(p.map_or_else(policy, PathBuf::from))),
        None,
    );
    let app = feedtta::web::router(Arc::clone(&state));
    let mut body = json!({"name": "g", "world": "synth:7", "episodes": 30, "seed": 3,
                          "gold_rate": 0.5});
    if overlap {
        body["overlap"] = json!(2);
    }
    let (s, v) = call(&app, TOKEN, "POST", "/api/sessions", Some(body)).await;
    assert_eq!(s, StatusCode::CREATED, "{v}");
    Team {
        app,
        root,
        ana,
        bo,
        rev,
    }
}

async fn call(
    app: &Router,
    key: &str,
    method: &str,
    uri: &str,
    body: Option<Value>,
) -> (StatusCode, Value) {
    let r = Request::builder()
        .method(method)
        .uri(uri)
        .header(header::AUTHORIZATION, format!("Bearer {key}"))
        .header(header::CONTENT_TYPE, "application/json")
        .body(body.map_or_else(Body::empty, |b| Body::from(b.to_string())))
        .unwrap();
    let r = app.clone().oneshot(r).await.unwrap();
    let status = r.status();
    let bytes = r.into_body().collect().await.unwrap().to_bytes();
    let text = String::from_utf8_lossy(&bytes).into_owned();
    (
        status,
        serde_json::from_str(&text).unwrap_or(Value::String(text)),
    )
}

/// A session's export as `key` gets it: its status and its text.
async fn export(app: &Router, key: &str) -> (StatusCode, String) {
    let r = Request::get("/api/sessions/g/export")
        .header(header::AUTHORIZATION, format!("Bearer {key}"))
        .body(Body::empty())
        .unwrap();
    let r = app.clone().oneshot(r).await.unwrap();
    let status = r.status();
    let bytes = r.into_body().collect().await.unwrap().to_bytes();
    (status, String::from_utf8_lossy(&bytes).into_owned())
}

async fn pending(app: &Router, key: &str) -> (String, u64) {
    let (s, v) = call(app, key, "GET", "/api/sessions/g", None).await;
    assert_eq!(s, StatusCode::OK, "{v}");
    (
        v["pending"]["episode_id"].as_str().unwrap().to_string(),
        v["pending"]["seq"].as_u64().unwrap(),
    )
}

async fn answer(app: &Router, key: &str, feedback: &str, extra: Value) -> (StatusCode, Value) {
    let (id, seq) = pending(app, key).await;
    let mut body = json!({"episode_id": id, "seq": seq, "feedback": feedback});
    if let (Some(b), Some(e)) = (body.as_object_mut(), extra.as_object()) {
        b.extend(e.clone());
    }
    call(app, key, "POST", "/api/sessions/g/feedback", Some(body)).await
}

/// An undo by `key`, naming the state as it now is.
async fn undo(app: &Router, key: &str) -> (StatusCode, Value) {
    let (_, next) = pending(app, key).await;
    let body = json!({"seq": next});
    call(app, key, "POST", "/api/sessions/g/undo", Some(body)).await
}

/// Every field of `v`, at any depth, named like something the truth or gold says (a
/// person's own gold record, lagged, is theirs to see: not listed).
fn truth_fields(v: &Value, at: &str, out: &mut Vec<String>) {
    match v {
        Value::Object(m) => {
            for (k, x) in m {
                let path = format!("{at}.{k}");
                let named = [
                    "ground_truth",
                    "gold_sr",
                    "gold_base_sr",
                    "sr",
                    "rates",
                    "annotator",
                    "self_labels",
                    "predictor",
                    "cumulative_sr",
                    "cumulative_base_sr",
                    "base_sr",
                    "metrics",
                    "base_metrics",
                    "accuracy",
                ]
                .iter()
                .any(|n| k == n || k.starts_with("ground_truth"));
                let empty = x.is_null()
                    || x.as_array().is_some_and(|a| a.iter().all(Value::is_null))
                    || x == &Value::Bool(false);
                if named && !empty {
                    out.push(format!("{path} = {x}"));
                }
                truth_fields(x, &path, out);
            }
        }
        Value::Array(a) => {
            for (i, x) in a.iter().enumerate() {
                truth_fields(x, &format!("{at}[{i}]"), out);
            }
        }
        _ => {}
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_annotator_key_reads_no_truth_or_gold_from_any_endpoint() {
    let t = team("truth", false).await;
    // Enough answers that every figure exists, the truth shown to the session's admin.
    for i in 0..12 {
        let key = if i % 2 == 0 { &t.ana } else { &t.bo };
        let (s, v) = answer(&t.app, key, ["success", "fail"][i % 3 % 2], json!({})).await;
        assert_eq!(s, StatusCode::OK, "{v}");
    }
    let (_, admin) = call(&t.app, TOKEN, "GET", "/api/sessions/g/metrics", None).await;
    assert!(
        admin["annotators"].as_array().unwrap().len() == 2,
        "{admin}"
    );
    for uri in [
        "/api/sessions",
        "/api/sessions/g",
        "/api/sessions/g/metrics",
        "/api/sessions/g/curves",
    ] {
        let (s, v) = call(&t.app, &t.ana, "GET", uri, None).await;
        assert_eq!(s, StatusCode::OK, "{uri}: {v}");
        let mut found = Vec::new();
        truth_fields(&v, uri, &mut found);
        assert!(found.is_empty(), "{uri} tells an annotator: {found:?}");
    }
    // Their own record only, and no agreement between people.
    let (_, m) = call(&t.app, &t.ana, "GET", "/api/sessions/g/metrics", None).await;
    let names: Vec<&str> = m["annotators"]
        .as_array()
        .unwrap()
        .iter()
        .map(|a| a["name"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["ana"]);
    assert!(m["agreement"].is_null());
    // Exports are a reviewer's; a reviewer's carries no truth while the session hides it.
    let (s, v) = call(&t.app, &t.ana, "GET", "/api/sessions/g/export", None).await;
    assert_eq!(s, StatusCode::FORBIDDEN);
    assert!(
        v["error"].as_str().unwrap().contains("reviewer role"),
        "{v}"
    );
    let (s, text) = export(&t.app, &t.rev).await;
    assert_eq!(s, StatusCode::OK);
    assert!(!text.is_empty());
    for line in text.lines() {
        let r: Value = serde_json::from_str(line).unwrap();
        assert!(r["ground_truth_success"].is_null(), "{line}");
        assert!(r["gold"].is_null(), "{line}");
        assert!(r["annotator_gold_accuracy"].is_null(), "{line}");
    }
    // The admin's export carries them.
    let (_, text) = export(&t.app, TOKEN).await;
    assert!(
        text.lines()
            .any(|l| l.contains("\"ground_truth_success\":true")
                || l.contains("\"ground_truth_success\":false"))
    );
    // Pages: no truth figure on the summary for an annotator.
    let (s, v) = call(&t.app, &t.ana, "GET", "/s/g/summary", None).await;
    assert_eq!(s, StatusCode::OK);
    let page = v.as_str().unwrap();
    assert!(!page.contains("adapted (ground truth)") && !page.contains("Rewind"));
    let _ = std::fs::remove_dir_all(&t.root);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_key_acts_only_as_its_person_and_within_its_role() {
    let t = team("acts", false).await;
    // Answering as someone else.
    let (s, v) = answer(&t.app, &t.bo, "success", json!({"annotator": "ana"})).await;
    assert_eq!(s, StatusCode::FORBIDDEN, "{v}");
    assert!(v["error"].as_str().unwrap().contains("bo's"), "{v}");
    // Answering as oneself: recorded under the key's name whatever the body leaves out.
    let (s, v) = answer(&t.app, &t.ana, "success", json!({})).await;
    assert_eq!(s, StatusCode::OK, "{v}");
    let first = v["event"]["seq"].as_u64().unwrap();
    let (s, _) = answer(&t.app, &t.bo, "fail", json!({"annotator": "bo"})).await;
    assert_eq!(s, StatusCode::OK);
    // bo may not undo ana's answer (bo's is the last, so first: bo undoes theirs)...
    let (s, v) = undo(&t.app, &t.bo).await;
    assert_eq!(s, StatusCode::OK, "bo undoes their own: {v}");
    // ... and now the last answer is ana's.
    let (s, v) = undo(&t.app, &t.bo).await;
    assert_eq!(s, StatusCode::FORBIDDEN, "{v}");
    assert!(v["error"].as_str().unwrap().contains("ana's"), "{v}");
    // bo's page does not offer it; ana's does.
    let undo_button = |page: &Value| {
        let page = page.as_str().unwrap_or_default();
        let at = page.find("id=\"undo\"").expect("an undo button");
        page[at..at + 40].contains("disabled")
    };
    let (_, page) = call(&t.app, &t.bo, "GET", "/s/g", None).await;
    assert!(undo_button(&page), "bo's undo waits");
    let (_, page) = call(&t.app, &t.ana, "GET", "/s/g", None).await;
    assert!(!undo_button(&page), "ana's undo works");
    let (_, next) = pending(&t.app, &t.bo).await;
    // Nor relabel it; the reviewer may, and the new label is the reviewer's (it is their
    // judgement, and counts toward their record, not ana's).
    let relabel = |seq| json!({"seq": seq, "target": first, "feedback": "fail"});
    let (s, _) = call(
        &t.app,
        &t.bo,
        "POST",
        "/api/sessions/g/relabel",
        Some(relabel(next)),
    )
    .await;
    assert_eq!(s, StatusCode::FORBIDDEN);
    let (s, v) = call(
        &t.app,
        &t.rev,
        "POST",
        "/api/sessions/g/relabel",
        Some(relabel(next)),
    )
    .await;
    assert_eq!(s, StatusCode::OK, "{v}");
    let (_, text) = export(&t.app, TOKEN).await;
    let first_line: Value = serde_json::from_str(text.lines().next().unwrap()).unwrap();
    assert_eq!(first_line["annotator"], "rev", "{text}");
    assert_eq!(first_line["feedback"], "fail");
    // Another role's endpoints: each refusal names the role needed.
    let (_, next) = pending(&t.app, &t.ana).await;
    for (key, uri, body, role) in [
        (
            &t.ana,
            "/api/sessions",
            json!({"name": "x", "world": "synth:7"}),
            "admin",
        ),
        (
            &t.rev,
            "/api/sessions/g/branch",
            json!({"at": 1, "name": "probe"}),
            "admin",
        ),
        (
            &t.rev,
            "/api/sessions/g/revert",
            json!({"seq": next, "to": 0}),
            "admin",
        ),
        (
            &t.ana,
            "/api/sessions/g/retract",
            json!({"seq": next, "subject": "bo"}),
            "reviewer",
        ),
        (
            &t.ana,
            "/api/sessions/g/resume",
            json!({"seq": next}),
            "reviewer",
        ),
    ] {
        let (s, v) = call(&t.app, key, "POST", uri, Some(body)).await;
        assert_eq!(s, StatusCode::FORBIDDEN, "{uri}: {v}");
        let said = v["error"].as_str().unwrap_or_default();
        assert!(said.contains(&format!("the {role} role")), "{uri}: {said}");
    }
    assert!(
        !t.root.join("probe").exists(),
        "a refused branch made nothing"
    );
    // A reviewer retracts and reapplies from the web.
    let (s, v) = call(
        &t.app,
        &t.rev,
        "POST",
        "/api/sessions/g/retract",
        Some(json!({"seq": next, "subject": "rev"})),
    )
    .await;
    assert_eq!(s, StatusCode::OK, "{v}");
    assert_eq!(v["event"]["action"], "retract");
    let (_, next) = pending(&t.app, &t.ana).await;
    let (s, v) = call(
        &t.app,
        &t.rev,
        "POST",
        "/api/sessions/g/reapply",
        Some(json!({"seq": next, "subject": "rev"})),
    )
    .await;
    assert_eq!(s, StatusCode::OK, "{v}");
    let _ = std::fs::remove_dir_all(&t.root);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn overlap_votes_are_one_per_key() {
    let t = team("votes", true).await;
    // Three names from one key: the first counts as the key's person, the others are 403.
    let (s, v) = answer(&t.app, &t.ana, "success", json!({"annotator": "ana"})).await;
    assert_eq!(s, StatusCode::OK, "{v}");
    for fake in ["m2", "m3"] {
        let (s, _) = answer(&t.app, &t.ana, "success", json!({"annotator": fake})).await;
        assert_eq!(s, StatusCode::FORBIDDEN, "{fake}");
    }
    // bo cannot take back ana's vote by naming her.
    let (_, next) = pending(&t.app, &t.bo).await;
    let (s, _) = call(
        &t.app,
        &t.bo,
        "POST",
        "/api/sessions/g/undo",
        Some(json!({"seq": next, "annotator": "ana"})),
    )
    .await;
    assert_eq!(s, StatusCode::FORBIDDEN);
    let _ = std::fs::remove_dir_all(&t.root);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_revoked_key_fails_at_once_and_a_link_signs_in_with_an_expiry() {
    let t = team("revoke", false).await;
    let (s, _) = call(&t.app, &t.ana, "GET", "/api/sessions/g", None).await;
    assert_eq!(s, StatusCode::OK);
    // The sign-in link: a cookie with an expiry, the key out of the address.
    let r = Request::get(format!("/s/g?key={}", t.ana))
        .body(Body::empty())
        .unwrap();
    let r = t.app.clone().oneshot(r).await.unwrap();
    assert_eq!(r.status(), StatusCode::SEE_OTHER);
    assert_eq!(r.headers()[header::LOCATION], "/s/g");
    let cookie = r.headers()[header::SET_COOKIE]
        .to_str()
        .unwrap()
        .to_string();
    assert!(
        cookie.starts_with("feedtta_key=")
            && cookie.contains("Max-Age=")
            && cookie.contains("HttpOnly"),
        "{cookie}"
    );
    let page = |cookie: String| {
        Request::get("/s/g")
            .header(header::COOKIE, cookie)
            .header(header::ACCEPT, "text/html")
            .body(Body::empty())
            .unwrap()
    };
    let jar = cookie.split(';').next().unwrap().to_string();
    let r = t.app.clone().oneshot(page(jar.clone())).await.unwrap();
    assert_eq!(r.status(), StatusCode::OK);
    let body = r.into_body().collect().await.unwrap().to_bytes();
    let body = String::from_utf8_lossy(&body);
    assert!(
        body.contains("value=\"ana\" readonly"),
        "the name box is the key's person"
    );
    // Another person's link in the same browser signs that person in instead (one
    // browser, one person), and a key pasted with spaces or as the whole link signs in too.
    let r = Request::get(format!("/s/g?key={}", t.bo))
        .header(header::COOKIE, jar.clone())
        .body(Body::empty())
        .unwrap();
    let r = t.app.clone().oneshot(r).await.unwrap();
    assert_eq!(r.status(), StatusCode::SEE_OTHER);
    let set: Vec<String> = r
        .headers()
        .get_all(header::SET_COOKIE)
        .iter()
        .map(|v| v.to_str().unwrap().to_string())
        .collect();
    assert!(
        set.iter()
            .any(|c| c.starts_with(&format!("feedtta_key={}", t.bo))),
        "{set:?}"
    );
    let pasted = format!(
        "key=  http://127.0.0.1:8080/?key={}%20&next=%2Fs%2Fg",
        t.rev
    );
    let r = Request::post("/signin")
        .header(header::CONTENT_TYPE, "application/x-www-form-urlencoded")
        .header("sec-fetch-site", "same-origin")
        .body(Body::from(pasted))
        .unwrap();
    let r = t.app.clone().oneshot(r).await.unwrap();
    assert_eq!(r.status(), StatusCode::SEE_OTHER);
    assert_eq!(r.headers()[header::LOCATION], "/s/g");
    let wrong = Request::post("/signin")
        .header(header::CONTENT_TYPE, "application/x-www-form-urlencoded")
        .header("sec-fetch-site", "same-origin")
        .body(Body::from("key=nope"))
        .unwrap();
    let r = t.app.clone().oneshot(wrong).await.unwrap();
    assert_eq!(r.status(), StatusCode::UNAUTHORIZED);
    let body = r.into_body().collect().await.unwrap().to_bytes();
    assert!(String::from_utf8_lossy(&body).contains("not one this server knows"));
    let r = Request::get("/signout").body(Body::empty()).unwrap();
    let r = t.app.clone().oneshot(r).await.unwrap();
    assert!(
        r.headers()
            .get_all(header::SET_COOKIE)
            .iter()
            .all(|v| v.to_str().unwrap().contains("Max-Age=0"))
    );
    Roster::revoke(&t.root, "ana").unwrap();
    let (s, _) = call(&t.app, &t.ana, "GET", "/api/sessions/g", None).await;
    assert_eq!(s, StatusCode::UNAUTHORIZED, "revoked: fails at once");
    // A browser with a lapsed or revoked sign-in gets the sign-in page.
    let r = t.app.clone().oneshot(page(jar)).await.unwrap();
    assert_eq!(r.status(), StatusCode::UNAUTHORIZED);
    let body = r.into_body().collect().await.unwrap().to_bytes();
    let body = String::from_utf8_lossy(&body);
    assert!(body.contains("<form") && body.contains("lapsed"), "{body}");
    let _ = std::fs::remove_dir_all(&t.root);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_goal_shown_is_recorded_whatever_the_client_claims() {
    let t = team("reveal", false).await;
    let (id, seq) = pending(&t.app, &t.ana).await;
    let (s, _) = call(&t.app, &t.ana, "GET", "/s/g?reveal=1", None).await;
    assert_eq!(s, StatusCode::OK);
    let body = json!({"episode_id": id, "seq": seq, "feedback": "success", "revealed_goal": false});
    let (s, v) = call(
        &t.app,
        &t.ana,
        "POST",
        "/api/sessions/g/feedback",
        Some(body),
    )
    .await;
    assert_eq!(s, StatusCode::OK, "{v}");
    let (_, text) = export(&t.app, TOKEN).await;
    let first: Value = serde_json::from_str(text.lines().next().unwrap()).unwrap();
    assert_eq!(first["revealed_goal"], true);
    let _ = std::fs::remove_dir_all(&t.root);
}
