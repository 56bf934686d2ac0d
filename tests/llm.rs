//! The language-model oracle against a small chat-completions server started here on
//! loopback, which answers from what it is sent: the two-step exchange, the image payload, the
//! text-only mode, the key, retries, garbage answers, timeouts, an unreachable server, the
//! cache, and the oracle quality report of `adapt`.

use std::sync::{Arc, Mutex, OnceLock};
use std::time::Duration;

use axum::extract::State;
use axum::http::{HeaderMap, StatusCode};
use axum::response::IntoResponse;
use axum::routing::post;
use feedtta::learn::adapt::{AdaptConfig, run_adapt};
use feedtta::oracle::llm::{LlmConfig, LlmOracle};
use feedtta::oracle::{Feedback, Oracle, OracleError, OracleSpec, Seen, Verdict};
use feedtta::policy::agent::Agent;
use feedtta::policy::{Model, ModelConfig};
use feedtta::world::synth::{SynthConfig, generate};
use feedtta::world::{Split, World};
use rand::SeedableRng;

#[derive(Default)]
struct Log {
    requests: Vec<(HeaderMap, serde_json::Value)>,
    /// Requests seen per model name (for the flaky modes).
    per_model: std::collections::BTreeMap<String, usize>,
}

type Shared = Arc<Mutex<Log>>;

fn reply(text: &str) -> axum::response::Response {
    axum::Json(serde_json::json!({
        "choices": [{"message": {"role": "assistant", "content": text}}]
    }))
    .into_response()
}

/// Answers as a model would, from the request: the goal is the instruction's last word; the
/// verdict is Yes when the image is a PNG, or (text mode) when the view names the goal. The
/// model name selects a failure: `flaky-N` (the first N requests fail with 500), `garbage`,
/// `slow`, `auth` (needs `Bearer secret`).
async fn chat(
    State(log): State<Shared>,
    headers: HeaderMap,
    axum::Json(body): axum::Json<serde_json::Value>,
) -> axum::response::Response {
    let model = body["model"].as_str().unwrap_or_default().to_string();
    let seen = {
        let mut l = log.lock().unwrap();
        l.requests.push((headers.clone(), body.clone()));
        let n = l.per_model.entry(model.clone()).or_default();
        *n += 1;
        *n
    };
    if let Some(k) = model.strip_prefix("flaky-") {
        let fails: usize = k.parse().unwrap();
        if seen <= fails {
            return (StatusCode::INTERNAL_SERVER_ERROR, "overloaded").into_response();
        }
    }
    if model == "slow" {
        tokio::time::sleep(Duration::from_secs(3)).await;
    }
    if model == "auth"
        && headers.get("authorization").and_then(|v| v.to_str().ok()) != Some("Bearer secret")
    {
        return (StatusCode::UNAUTHORIZED, "bad key").into_response();
    }
    let content = &body["messages"][0]["content"];
    if let Some(text) = content.as_str()
        && text.contains("what is the place or object")
    {
        let instruction = text
            .lines()
            .find_map(|l| l.strip_prefix("Instruction: "))
            .unwrap_or_default();
        let goal = instruction
            .trim_end_matches(['.', '!'])
            .rsplit(' ')
            .next()
            .unwrap_or_default();
        return reply(goal);
    }
    if model == "garbage" {
        return reply("Perhaps, hard to say.");
    }
    let verdict = match content {
        serde_json::Value::Array(parts) => parts.iter().any(|p| {
            p["image_url"]["url"]
                .as_str()
                .is_some_and(|u| u.starts_with("data:image/png;base64,iVBORw0KGgo"))
        }),
        serde_json::Value::String(text) => {
            let goal = text
                .split("scenario where the ")
                .nth(1)
                .and_then(|t| t.split(' ').next())
                .unwrap_or("?");
            let view = text.split("final position:").nth(1).unwrap_or_default();
            view.contains(goal)
        }
        _ => false,
    };
    reply(if verdict { "Yes" } else { "No." })
}

/// The server, once for all tests: (base URL, request log).
fn server() -> &'static (String, Shared) {
    static S: OnceLock<(String, Shared)> = OnceLock::new();
    S.get_or_init(|| {
        let log: Shared = Arc::default();
        let state = log.clone();
        let (tx, rx) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            let rt = tokio::runtime::Builder::new_current_thread()
                .enable_all()
                .build()
                .unwrap();
            rt.block_on(async move {
                let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
                tx.send(listener.local_addr().unwrap()).unwrap();
                let app = axum::Router::new()
                    .route("/v1/chat/completions", post(chat))
                    .with_state(state);
                axum::serve(listener, app).await.unwrap();
            });
        });
        let addr = rx.recv().unwrap();
        (format!("http://{addr}/v1"), log)
    })
}

fn world() -> &'static World {
    static W: OnceLock<World> = OnceLock::new();
    W.get_or_init(|| generate("compact", 11, &SynthConfig::compact()).unwrap())
}

fn config(model: &str) -> LlmConfig {
    LlmConfig {
        url: server().0.clone(),
        model: model.into(),
        timeout_secs: 5.0,
        retries: 0,
        backoff_ms: 1,
        ..LlmConfig::default()
    }
}

fn requests_for(model: &str) -> Vec<(HeaderMap, serde_json::Value)> {
    server()
        .1
        .lock()
        .unwrap()
        .requests
        .iter()
        .filter(|(_, b)| b["model"] == model)
        .cloned()
        .collect()
}

/// An object episode's instruction and its goal viewpoint (where the object is in view).
fn at_goal(k: usize) -> (String, Seen<'static>) {
    let w = world();
    let ep = w
        .episodes(Split::ValUnseen)
        .iter()
        .filter(|e| matches!(e.goal, feedtta::world::Goal::Object { .. }))
        .nth(k)
        .unwrap();
    let scene = &w.scenes[ep.scene];
    let instruction: &'static str = ep.instructions[0].as_str();
    (
        instruction.to_string(),
        Seen {
            scene,
            instruction,
            viewpoint: ep.goal_viewpoint(),
            heading: 0.0,
        },
    )
}

fn judge(o: &mut LlmOracle, seen: &Seen<'_>) -> Result<Option<Feedback>, OracleError> {
    o.judge_seen(0, 1, Verdict { success: true }, seen)
}

#[test]
fn two_steps_with_the_panorama_as_an_image_and_the_key_from_the_environment() {
    // SAFETY: this test's own variable, set before any thread reads it.
    unsafe { std::env::set_var("FEEDTTA_TEST_LLM_KEY", "secret") };
    let mut o = LlmOracle::new(LlmConfig {
        key_env: Some("FEEDTTA_TEST_LLM_KEY".into()),
        ..config("auth")
    })
    .unwrap();
    let (instruction, seen) = at_goal(0);
    assert_eq!(judge(&mut o, &seen).unwrap(), Some(Feedback::Success));
    let reqs = requests_for("auth");
    assert_eq!(reqs.len(), 2, "goal, then verdict");
    let first = reqs[0].1["messages"][0]["content"].as_str().unwrap();
    assert!(first.contains(&instruction), "{first}");
    let parts = reqs[1].1["messages"][0]["content"].as_array().unwrap();
    assert!(parts[0]["text"].as_str().unwrap().contains("Yes"));
    let url = parts[1]["image_url"]["url"].as_str().unwrap();
    assert!(
        url.starts_with("data:image/png;base64,iVBORw0KGgo"),
        "{}",
        &url[..40]
    );
    assert_eq!(reqs[1].0["authorization"], "Bearer secret");
    // A missing variable is a clear error before any request.
    let err = LlmOracle::new(LlmConfig {
        key_env: Some("FEEDTTA_TEST_NO_SUCH_VAR".into()),
        ..config("auth")
    })
    .err()
    .unwrap();
    assert!(
        err.to_string().contains("FEEDTTA_TEST_NO_SUCH_VAR"),
        "{err}"
    );
}

#[test]
fn text_mode_sends_what_is_seen_in_words() {
    let mut o = LlmOracle::new(LlmConfig {
        vision: false,
        ..config("text")
    })
    .unwrap();
    let (_, seen) = at_goal(1);
    let verdict = judge(&mut o, &seen).unwrap();
    let reqs = requests_for("text");
    let second = reqs[1].1["messages"][0]["content"].as_str().unwrap();
    assert!(second.contains("You are standing in"), "{second}");
    assert!(!second.contains("base64"));
    // At the goal viewpoint the goal object is in the description, so the model says yes.
    assert_eq!(verdict, Some(Feedback::Success), "{second}");
}

#[test]
fn failures_are_retried_with_backoff_then_reported_naming_the_server() {
    let mut o = LlmOracle::new(LlmConfig {
        retries: 3,
        ..config("flaky-2")
    })
    .unwrap();
    let (_, seen) = at_goal(2);
    assert_eq!(judge(&mut o, &seen).unwrap(), Some(Feedback::Success));
    assert_eq!(o.stats().calls, 4, "two failures, then goal and verdict");
    let mut o = LlmOracle::new(LlmConfig {
        retries: 1,
        ..config("flaky-9")
    })
    .unwrap();
    let err = judge(&mut o, &seen).unwrap_err().to_string();
    assert!(
        err.contains(&server().0) && err.contains("HTTP 500") && err.contains("2 attempts"),
        "{err}"
    );
}

#[test]
fn an_answer_neither_yes_nor_no_is_counted_and_gives_no_feedback() {
    let mut o = LlmOracle::new(config("garbage")).unwrap();
    let (_, seen) = at_goal(3);
    assert_eq!(judge(&mut o, &seen).unwrap(), None);
    assert_eq!(o.stats().invalid_answers, 1);
}

#[test]
fn a_slow_server_times_out_and_a_missing_one_is_unreachable() {
    let mut o = LlmOracle::new(LlmConfig {
        timeout_secs: 0.3,
        ..config("slow")
    })
    .unwrap();
    let (_, seen) = at_goal(4);
    let err = judge(&mut o, &seen).unwrap_err().to_string();
    assert!(err.contains("timeout"), "{err}");
    let mut o = LlmOracle::new(LlmConfig {
        url: "http://127.0.0.1:9/v1".into(),
        ..config("nobody")
    })
    .unwrap();
    let err = judge(&mut o, &seen).unwrap_err().to_string();
    assert!(
        err.contains("127.0.0.1:9") && err.contains("unreachable"),
        "{err}"
    );
}

#[test]
fn answers_are_cached_by_request_so_a_rerun_makes_no_calls() {
    let dir = std::env::temp_dir().join(format!("feedtta-llm-cache-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let cfg = LlmConfig {
        cache: Some(dir.clone()),
        ..config("cached")
    };
    let (_, seen) = at_goal(5);
    let mut a = LlmOracle::new(cfg.clone()).unwrap();
    let first = judge(&mut a, &seen).unwrap();
    let sent = requests_for("cached").len();
    assert_eq!((sent, a.stats().calls, a.stats().cached), (2, 2, 0));
    let mut b = LlmOracle::new(cfg).unwrap();
    assert_eq!(judge(&mut b, &seen).unwrap(), first);
    assert_eq!(requests_for("cached").len(), sent, "no new request");
    assert_eq!((b.stats().calls, b.stats().cached), (0, 2));
}

#[test]
fn adapt_with_the_model_as_oracle_reports_its_quality_and_reruns_from_the_cache() {
    let dir = std::env::temp_dir().join(format!("feedtta-llm-adapt-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let w = world();
    let model = Model::new(ModelConfig {
        hidden: 8,
        ..ModelConfig::default()
    })
    .unwrap();
    let params = model.init_params(&mut rand_chacha::ChaCha8Rng::seed_from_u64(3));
    let mut agent = Agent::new(model, w.lexicon.clone(), feedtta::sim::DEFAULT_STEP_CAP);
    let cfg = AdaptConfig {
        oracle: OracleSpec::Llm(LlmConfig {
            vision: false,
            cache: Some(dir),
            ..config("adapt")
        }),
        episodes: Some(8),
        seed: 2,
        ..AdaptConfig::default()
    };
    let run = |agent: &mut Agent| {
        run_adapt(
            w,
            agent,
            &params,
            &cfg,
            serde_json::Value::Null,
            false,
            &mut |_, _| {},
        )
        .unwrap()
    };
    let first = run(&mut agent);
    let q = &first.oracle_quality;
    assert_eq!(q.oracle, "llm:adapt");
    assert_eq!(q.episodes, 8);
    assert_eq!(q.agreement.labels + q.no_feedback, 8);
    assert!(q.agreement.accuracy.is_some());
    assert_eq!(q.stats.calls, 16, "two requests per episode");
    let again = run(&mut agent);
    assert_eq!(again.oracle_quality.stats.calls, 0);
    assert_eq!(again.oracle_quality.stats.cached, 16);
    assert_eq!(again.per_episode, first.per_episode);
    assert_eq!(again.curves, first.curves);
}
