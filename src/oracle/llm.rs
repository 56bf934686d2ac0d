//! A language model as the feedback oracle (section 5.3 and appendix A): where no person is
//! available, a model judges success from the instruction and the final view.
//!
//! It speaks the OpenAI-compatible chat-completions protocol (`POST {url}/chat/completions`,
//! or `url` itself when it already ends in `/chat/completions`), so a hosted model and a
//! local server (llama.cpp, vLLM, Ollama) both work. Two steps, as the paper does:
//!
//! 1. the goal: `prompts/llm-goal.txt` with the instruction; the answer, trimmed, is the goal;
//! 2. the verdict: `prompts/llm-judge.txt` with the goal and the instruction, the final
//!    panorama attached as a PNG data URL (`--llm-vision false`: `llm-judge-text.txt` with a
//!    description of the objects seen in each direction from the final viewpoint, for
//!    text-only models). The answer must be Yes or No; anything else is counted
//!    ([`OracleStats::invalid_answers`]) and gives no feedback, never success.
//!
//! The model sees what a person watching would see at the end of the episode: the
//! instruction and the final view. The ground truth verdict reaches it never.
//!
//! Every request goes out at temperature 0 and its answer is cached on disk under a digest of
//! the request (model and messages, image included): rerunning or replaying a stream makes
//! no new calls and gets the same answers. Transport errors, timeouts, 429 and 5xx are
//! retried with exponential backoff; when the retries are spent, or the server refuses the
//! request (other 4xx) or answers something that is not a chat completion, the run stops
//! with an error naming the server. The API key is read from the environment variable named
//! by `--llm-key-env`, never from the command line, and is neither logged nor cached.

use std::path::PathBuf;
use std::time::Duration;

use serde::{Deserialize, Serialize};

use super::{Feedback, Oracle, OracleError, OracleStats, Seen, Verdict};
use crate::io::digest_bytes;
use crate::render::describe::describe_viewpoint;
use crate::render::{PanoramaOptions, render_panorama};
use crate::sim::observe;

/// `--oracle llm` and its `--llm-*` flags.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LlmConfig {
    pub url: String,
    pub model: String,
    /// Name of the environment variable holding the API key (none: no Authorization header).
    pub key_env: Option<String>,
    /// Send the final panorama as an image (else a text description of it).
    pub vision: bool,
    /// A directory whose prompt files replace the built-in ones.
    pub prompts: Option<PathBuf>,
    /// Where answers are cached (none: no cache).
    pub cache: Option<PathBuf>,
    pub timeout_secs: f64,
    pub retries: u32,
    /// First backoff between retries; it doubles each time.
    pub backoff_ms: u64,
}

impl Default for LlmConfig {
    fn default() -> Self {
        LlmConfig {
            url: String::new(),
            model: String::new(),
            key_env: None,
            vision: true,
            prompts: None,
            cache: None,
            timeout_secs: 60.0,
            retries: 3,
            backoff_ms: 500,
        }
    }
}

/// The prompt templates (`prompts/` in the repository, compiled in).
#[derive(Debug, Clone, PartialEq)]
pub struct Prompts {
    pub goal: String,
    pub judge: String,
    pub judge_text: String,
}

impl Prompts {
    pub fn builtin() -> Prompts {
        Prompts {
            goal: include_str!("../../prompts/llm-goal.txt").to_string(),
            judge: include_str!("../../prompts/llm-judge.txt").to_string(),
            judge_text: include_str!("../../prompts/llm-judge-text.txt").to_string(),
        }
    }

    /// The built-in prompts, each replaced by the file of the same name in `dir` if present.
    pub fn load(dir: Option<&std::path::Path>) -> Result<Prompts, OracleError> {
        let mut p = Prompts::builtin();
        if let Some(dir) = dir {
            if !dir.is_dir() {
                return Err(OracleError::LlmConfig(format!(
                    "--llm-prompts {}: not a directory",
                    dir.display()
                )));
            }
            for (name, slot) in [
                ("llm-goal.txt", &mut p.goal),
                ("llm-judge.txt", &mut p.judge),
                ("llm-judge-text.txt", &mut p.judge_text),
            ] {
                let path = dir.join(name);
                if path.exists() {
                    *slot = std::fs::read_to_string(&path)
                        .map_err(|e| OracleError::LlmConfig(format!("{}: {e}", path.display())))?;
                }
            }
        }
        Ok(p)
    }
}

fn fill(template: &str, instruction: &str, goal: &str, view: &str) -> String {
    template
        .replace("{instruction}", instruction)
        .replace("{goal}", goal)
        .replace("{view}", view)
}

/// Standard base64 with padding (for the image data URL).
pub fn base64(bytes: &[u8]) -> String {
    const A: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut out = String::with_capacity(bytes.len().div_ceil(3) * 4);
    for chunk in bytes.chunks(3) {
        let b = [
            chunk[0],
            chunk.get(1).copied().unwrap_or(0),
            chunk.get(2).copied().unwrap_or(0),
        ];
        let n = (b[0] as u32) << 16 | (b[1] as u32) << 8 | b[2] as u32;
        out.push(A[(n >> 18) as usize & 63] as char);
        out.push(A[(n >> 12) as usize & 63] as char);
        out.push(if chunk.len() > 1 {
            A[(n >> 6) as usize & 63] as char
        } else {
            '='
        });
        out.push(if chunk.len() > 2 {
            A[n as usize & 63] as char
        } else {
            '='
        });
    }
    out
}

/// Yes or No, read generously (case, quotes, emphasis, a full stop, an explanation after a
/// comma or full stop); anything else is `None`.
pub fn parse_yes_no(answer: &str) -> Option<bool> {
    let t = answer
        .trim()
        .trim_matches(|c: char| !c.is_ascii_alphabetic())
        .to_ascii_lowercase();
    let verdict = |w: &str| match w {
        "yes" => Some(true),
        "no" => Some(false),
        _ => None,
    };
    if let Some(v) = verdict(&t) {
        return Some(v);
    }
    // "Yes, the bed is in view." but not "Yes and no".
    let cut = t.find(|c: char| !c.is_ascii_alphabetic())?;
    let (word, rest) = t.split_at(cut);
    rest.starts_with([',', '.', ':', ';', '!'])
        .then(|| verdict(word))
        .flatten()
}

#[derive(Serialize, Deserialize)]
struct CacheEntry {
    request: serde_json::Value,
    answer: String,
}

pub struct LlmOracle {
    config: LlmConfig,
    endpoint: String,
    agent: ureq::Agent,
    key: Option<String>,
    prompts: Prompts,
    stats: OracleStats,
}

impl LlmOracle {
    pub fn new(config: LlmConfig) -> Result<LlmOracle, OracleError> {
        if config.url.is_empty() || config.model.is_empty() {
            return Err(OracleError::LlmConfig(
                "needs --llm-url URL and --llm-model NAME".into(),
            ));
        }
        if !(config.timeout_secs.is_finite() && config.timeout_secs > 0.0) {
            return Err(OracleError::LlmConfig(
                "--llm-timeout must be positive".into(),
            ));
        }
        let key = match &config.key_env {
            None => None,
            Some(var) => Some(std::env::var(var).map_err(|_| {
                OracleError::LlmConfig(format!(
                    "--llm-key-env {var}: that environment variable is not set"
                ))
            })?),
        };
        let trimmed = config.url.trim_end_matches('/');
        let endpoint = if trimmed.ends_with("/chat/completions") {
            trimmed.to_string()
        } else {
            format!("{trimmed}/chat/completions")
        };
        let agent: ureq::Agent = ureq::Agent::config_builder()
            .timeout_global(Some(Duration::from_secs_f64(config.timeout_secs)))
            .http_status_as_error(false)
            .build()
            .into();
        let prompts = Prompts::load(config.prompts.as_deref())?;
        Ok(LlmOracle {
            config,
            endpoint,
            agent,
            key,
            prompts,
            stats: OracleStats::default(),
        })
    }

    fn error(&self, reason: String) -> OracleError {
        OracleError::Llm {
            url: self.endpoint.clone(),
            reason,
        }
    }

    /// One chat completion, from the cache when this exact request was answered before.
    pub fn chat(&mut self, content: serde_json::Value) -> Result<String, OracleError> {
        let request = serde_json::json!({
            "model": self.config.model,
            "temperature": 0,
            "messages": [{"role": "user", "content": content}],
        });
        let bytes = serde_json::to_vec(&request).map_err(|e| self.error(e.to_string()))?;
        let cache_file = self
            .config
            .cache
            .as_ref()
            .map(|d| d.join(format!("{}.json", digest_bytes(bytes.iter().copied()))));
        if let Some(path) = &cache_file
            && let Ok(text) = std::fs::read(path)
            && let Ok(entry) = serde_json::from_slice::<CacheEntry>(&text)
            && entry.request == request
        {
            self.stats.cached += 1;
            return Ok(entry.answer);
        }
        let answer = self.send(&request)?;
        if let Some(path) = &cache_file {
            if let Some(dir) = path.parent() {
                std::fs::create_dir_all(dir)
                    .map_err(|e| self.error(format!("cache {}: {e}", dir.display())))?;
            }
            let entry = CacheEntry {
                request,
                answer: answer.clone(),
            };
            let text = serde_json::to_vec(&entry).map_err(|e| self.error(e.to_string()))?;
            crate::io::write_atomic(path, &text).map_err(|e| self.error(format!("cache: {e}")))?;
        }
        Ok(answer)
    }

    fn send(&mut self, request: &serde_json::Value) -> Result<String, OracleError> {
        let mut last = String::new();
        for attempt in 0..=self.config.retries {
            if attempt > 0 {
                let wait = self
                    .config
                    .backoff_ms
                    .saturating_mul(1 << (attempt - 1).min(16));
                std::thread::sleep(Duration::from_millis(wait));
            }
            self.stats.calls += 1;
            let mut req = self
                .agent
                .post(&self.endpoint)
                .header("Content-Type", "application/json");
            if let Some(k) = &self.key {
                req = req.header("Authorization", format!("Bearer {k}"));
            }
            let mut resp = match req.send_json(request) {
                Ok(r) => r,
                Err(e) => {
                    // Unreachable, refused, timed out: worth another try.
                    last = match e {
                        ureq::Error::Timeout(_) => {
                            format!("no answer within {} s (timeout)", self.config.timeout_secs)
                        }
                        e => format!("unreachable: {e}"),
                    };
                    continue;
                }
            };
            let status = resp.status().as_u16();
            let body = resp.body_mut().read_to_string().unwrap_or_default();
            if status == 429 || status >= 500 {
                last = format!(
                    "HTTP {status}: {}",
                    body.chars().take(200).collect::<String>()
                );
                continue;
            }
            if status >= 400 {
                return Err(self.error(format!(
                    "refused the request with HTTP {status}: {}",
                    body.chars().take(300).collect::<String>()
                )));
            }
            let v: serde_json::Value = serde_json::from_str(&body)
                .map_err(|e| self.error(format!("answered something that is not JSON: {e}")))?;
            return v["choices"][0]["message"]["content"]
                .as_str()
                .map(str::to_string)
                .ok_or_else(|| {
                    self.error(format!(
                        "answered JSON without choices[0].message.content: {}",
                        body.chars().take(200).collect::<String>()
                    ))
                });
        }
        Err(self.error(format!(
            "{last} (after {} attempts)",
            self.config.retries + 1
        )))
    }
}

impl Oracle for LlmOracle {
    /// Without the episode there is nothing to judge.
    fn judge(&mut self, _: usize, _: usize, _: Verdict) -> Option<Feedback> {
        None
    }

    fn judge_seen(
        &mut self,
        _: usize,
        _: usize,
        _truth: Verdict,
        seen: &Seen<'_>,
    ) -> Result<Option<Feedback>, OracleError> {
        let goal_prompt = fill(&self.prompts.goal, seen.instruction, "", "");
        let goal = self.chat(serde_json::Value::String(goal_prompt))?;
        let goal = goal.trim().trim_matches(['"', '.', '\'']).to_string();
        let content = if self.config.vision {
            let pano = observe(seen.scene, seen.viewpoint, seen.heading);
            let opts = PanoramaOptions {
                tile_width: 96,
                tile_height: 72,
                ..PanoramaOptions::default()
            };
            let png = render_panorama(seen.scene, &pano, &opts)
                .encode_png()
                .map_err(|e| self.error(format!("panorama: {e}")))?;
            serde_json::json!([
                {"type": "text", "text": fill(&self.prompts.judge, seen.instruction, &goal, "")},
                {"type": "image_url", "image_url": {"url": format!("data:image/png;base64,{}", base64(&png))}},
            ])
        } else {
            let view = describe_viewpoint(seen.scene, seen.viewpoint, seen.heading);
            serde_json::Value::String(fill(
                &self.prompts.judge_text,
                seen.instruction,
                &goal,
                &view,
            ))
        };
        let answer = self.chat(content)?;
        match parse_yes_no(&answer) {
            Some(ok) => Ok(Some(Feedback::from_success(ok))),
            None => {
                self.stats.invalid_answers += 1;
                Ok(None)
            }
        }
    }

    fn name(&self) -> String {
        format!("llm:{}", self.config.model)
    }

    fn stats(&self) -> OracleStats {
        self.stats
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn base64_matches_the_standard_alphabet_and_padding() {
        assert_eq!(base64(b""), "");
        assert_eq!(base64(b"f"), "Zg==");
        assert_eq!(base64(b"fo"), "Zm8=");
        assert_eq!(base64(b"foo"), "Zm9v");
        assert_eq!(base64(b"foobar"), "Zm9vYmFy");
        assert_eq!(base64(&[0xff, 0xfe]), "//4=");
    }

    #[test]
    fn verdicts_are_read_generously_but_never_guessed() {
        for yes in ["Yes", "yes.", " \"Yes\"", "YES", "**Yes**"] {
            assert_eq!(parse_yes_no(yes), Some(true), "{yes}");
        }
        for no in ["No", "no.", "\"No\"", "NO"] {
            assert_eq!(parse_yes_no(no), Some(false), "{no}");
        }
        assert_eq!(parse_yes_no("Yes, the bed is in view."), Some(true));
        for other in ["Maybe", "", "Yes and no", "Not sure", "I think so", "Nope"] {
            assert_eq!(parse_yes_no(other), None, "{other}");
        }
    }
}
