//! The `openai` backend: any OpenAI-compatible chat-completions server (llama.cpp's
//! `llama-server`, `llama-cpp-python`'s server, a lab's larger model), as the paper ran
//! llama-server behind its agent framework.
//!
//! One request per decision: `POST {url}/v1/chat/completions` with the same system and user
//! prompts the llama backend renders (`prompts/v2` by default, `prompts/levers-v2` for another
//! lever), seeded by `--seed XOR window`, temperature 0.7, and the answer forced by a
//! JSON-schema response format in the form llama.cpp's servers read (`{"type": "json_object",
//! "schema": …}`: `{"justification": …, "name": one of the lever's tools, "arguments": its
//! own}`). The answer then goes through the same parser and range check as the llama
//! backend's ([`crate::tool_call::parse_answer_for`]), so the server is advisory like the
//! local model: a
//! refused connection, a request that outlasts `--timeout-s`, an HTTP error or an answer that
//! is not a valid call is a failed window (logged; the supervisor carries on, the controller
//! is never asked to wait for it). Plain HTTP only: a loopback or a trusted lab network.

use std::time::{Duration, Instant};

use serde::Deserialize;
use serde_json::json;

use super::{Backend, BackendError, Recommendation};
use crate::lever_tools;
use crate::prompt::PromptSet;
use crate::tool_call::parse_answer_for;
use crate::window::WindowStats;

/// Sampling temperature, as the llama backend's.
pub const TEMPERATURE: f64 = 0.7;
/// Most tokens an answer may take (a justification line and one call fit in far fewer).
pub const MAX_TOKENS: u32 = 96;

/// Where the server is and how long to wait for it.
#[derive(Debug, Clone, PartialEq)]
pub struct OpenAiConfig {
    /// Base URL (`http://127.0.0.1:8080`); `/v1/chat/completions` is appended.
    pub url: String,
    /// The model's name on the server.
    pub model: String,
    /// Limit on one request, connecting included.
    pub timeout: Duration,
    /// Base seed; a decision's is this XOR its window id.
    pub seed: u32,
}

/// The backend: a client and the prompts.
pub struct OpenAiBackend {
    cfg: OpenAiConfig,
    agent: ureq::Agent,
    prompts: PromptSet,
    endpoint: String,
}

/// The part of a chat-completions response the backend reads.
#[derive(Debug, Deserialize)]
struct Completion {
    choices: Vec<Choice>,
    #[serde(default)]
    usage: Option<Usage>,
}

#[derive(Debug, Deserialize)]
struct Choice {
    message: Message,
}

#[derive(Debug, Deserialize)]
struct Message {
    #[serde(default)]
    content: Option<String>,
}

#[derive(Debug, Deserialize)]
struct Usage {
    #[serde(default)]
    prompt_tokens: u32,
    #[serde(default)]
    completion_tokens: u32,
}

/// The forced answer's form.
#[derive(Debug, Deserialize)]
struct Forced {
    justification: String,
    name: String,
    #[serde(default)]
    arguments: serde_json::Value,
}

impl OpenAiBackend {
    /// A backend for `cfg` with `prompts`; refuses a URL that is not `http://`.
    pub fn new(cfg: OpenAiConfig, prompts: PromptSet) -> Result<Self, BackendError> {
        let base = cfg.url.trim_end_matches('/');
        if !base.starts_with("http://") {
            return Err(BackendError::ModelUnavailable(format!(
                "--url {:?}: give the server's base URL as http://HOST:PORT (plain HTTP only)",
                cfg.url
            )));
        }
        let endpoint = format!("{base}/v1/chat/completions");
        let agent: ureq::Agent = ureq::Agent::config_builder()
            .timeout_global(Some(cfg.timeout))
            .http_status_as_error(false)
            .build()
            .into();
        Ok(Self {
            cfg,
            agent,
            prompts,
            endpoint,
        })
    }

    /// Whether the server answers at all (`GET /v1/models`, any HTTP status): the reason when
    /// it does not. Only for a warning at start: a server may come up after the supervisor,
    /// and every decision reports its own failure.
    pub fn probe(&self) -> Result<(), String> {
        let url = self.endpoint.replace("/chat/completions", "/models");
        match self.agent.get(&url).call() {
            Ok(_) => Ok(()),
            Err(ureq::Error::Timeout(_)) => Err(format!(
                "no answer from {url} within {} s (--timeout-s)",
                self.cfg.timeout.as_secs_f64()
            )),
            Err(ureq::Error::Io(io)) => Err(format!("cannot reach {url}: {io}")),
            Err(other) => Err(format!("request to {url} failed: {other}")),
        }
    }

    /// The JSON schema the answer is forced into: a short justification and one of the
    /// lever's tools with its own arguments, one alternative per tool. The value is an enum of
    /// [`lever_tools::values`] (none for keep and reset): the servers that turn a schema into
    /// a grammar (llama.cpp's) enforce an enum but not a number's bounds, and the local
    /// backend's grammar allows the same values.
    pub fn answer_schema(&self) -> serde_json::Value {
        let lever = self.prompts.lever();
        let arg = lever_tools::argument(lever);
        let calls: Vec<serde_json::Value> = ipc_types::LeverTool::of(lever)
            .map(|t| {
                let values = lever_tools::values(t);
                let arguments = if values.len() > 1 {
                    json!({
                        "type": "object",
                        "properties": { arg: { "enum": values } },
                        "required": [arg],
                        "additionalProperties": false
                    })
                } else {
                    json!({ "type": "object", "additionalProperties": false })
                };
                json!({
                    "type": "object",
                    "properties": {
                        "justification": { "type": "string", "maxLength": 80 },
                        "name": { "const": t.name() },
                        "arguments": arguments
                    },
                    "required": ["justification", "name", "arguments"],
                    "additionalProperties": false
                })
            })
            .collect();
        json!({ "anyOf": calls })
    }

    /// The request body for window `w`.
    fn body(&self, w: &WindowStats) -> Result<serde_json::Value, BackendError> {
        let failed = |e: crate::prompt::PromptError| BackendError::Failed(e.to_string());
        let system = self.prompts.system(w.limit_c).map_err(failed)?;
        let user = self.prompts.user(w).map_err(failed)?;
        let seed = u64::from(self.cfg.seed) ^ w.window_id;
        Ok(json!({
            "model": self.cfg.model,
            "messages": [
                { "role": "system", "content": system },
                { "role": "user", "content": user }
            ],
            "temperature": TEMPERATURE,
            "max_tokens": MAX_TOKENS,
            "seed": seed,
            // The form llama.cpp's server and llama-cpp-python's read (the JSON object, its
            // schema beside it; llama-cpp-python refuses OpenAI's `json_schema` type).
            "response_format": { "type": "json_object", "schema": self.answer_schema() }
        }))
    }

    /// Sends the request; the answer's text and the server's token counts.
    fn ask(&self, body: &serde_json::Value) -> Result<(String, Option<Usage>), BackendError> {
        let url = &self.endpoint;
        let mut resp = self.agent.post(url).send_json(body).map_err(|e| {
            BackendError::Failed(match e {
                ureq::Error::Timeout(_) => format!(
                    "no answer from {url} within {} s (--timeout-s)",
                    self.cfg.timeout.as_secs_f64()
                ),
                ureq::Error::Io(io) => format!("cannot reach {url}: {io}"),
                other => format!("request to {url} failed: {other}"),
            })
        })?;
        let status = resp.status();
        let text = resp
            .body_mut()
            .read_to_string()
            .map_err(|e| BackendError::Failed(format!("reading the answer of {url}: {e}")))?;
        if !status.is_success() {
            let head: String = text.chars().take(200).collect();
            return Err(BackendError::Failed(format!(
                "{url} answered HTTP {status}: {head}"
            )));
        }
        let c: Completion = serde_json::from_str(&text).map_err(|e| {
            let head: String = text.chars().take(120).collect();
            BackendError::Failed(format!(
                "{url} answered something that is not a chat completion ({e}): {head:?}"
            ))
        })?;
        let content = c
            .choices
            .into_iter()
            .next()
            .and_then(|ch| ch.message.content)
            .ok_or_else(|| BackendError::Failed(format!("{url} answered no message")))?;
        Ok((content, c.usage))
    }
}

/// The forced answer as the llama backend's text form (`justification` line, then the call),
/// for [`parse_answer`].
fn as_answer_text(content: &str) -> Result<String, BackendError> {
    let f: Forced = serde_json::from_str(content.trim()).map_err(|e| {
        BackendError::Failed(format!(
            "the model's answer is not the forced form ({e}): {content:?}"
        ))
    })?;
    let args = match f.arguments {
        serde_json::Value::Object(m) if m.is_empty() => None,
        serde_json::Value::Null => None,
        other => Some(other),
    };
    let call = match args {
        Some(a) => json!({ "name": f.name, "arguments": a }),
        None => json!({ "name": f.name, "arguments": {} }),
    };
    let line = f.justification.replace(['\n', '\r'], " ");
    Ok(format!(
        "{}\n{call}",
        if line.trim().is_empty() {
            "-"
        } else {
            line.trim()
        }
    ))
}

impl Backend for OpenAiBackend {
    fn name(&self) -> &'static str {
        "openai"
    }

    fn recommend(&mut self, w: &WindowStats) -> Result<Recommendation, BackendError> {
        let body = self.body(w)?;
        let started = Instant::now();
        let (content, usage) = self.ask(&body)?;
        let secs = started.elapsed().as_secs_f64().max(1e-9);
        let text = as_answer_text(&content)?;
        let a = parse_answer_for(&text, self.prompts.lever(), w.current_alpha)
            .map_err(|e| BackendError::Failed(format!("the model's call is refused: {e}")))?;
        let (prompt, generated) = usage.map_or((0, 0), |u| (u.prompt_tokens, u.completion_tokens));
        Ok(Recommendation {
            tool: a.tool,
            alpha: a.alpha,
            justification: a.justification,
            prompt_tokens: prompt,
            generated_tokens: generated,
            forced_tokens: 0,
            // The server reports no split of its time: the whole request's rate.
            prompt_tokens_per_s: (f64::from(prompt) / secs) as f32,
            gen_tokens_per_s: (f64::from(generated) / secs) as f32,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tool_call::parse_answer;
    use ipc_types::LeverTool;

    #[test]
    fn a_forced_answer_becomes_a_checked_call() {
        let text = as_answer_text(
            r#"{"justification":"short episodes","name":"increase_exploration","arguments":{"alpha":0.55}}"#,
        )
        .unwrap();
        let a = parse_answer(&text, 0.3).unwrap();
        assert_eq!((a.tool, a.alpha), (LeverTool::Increase, 0.55));
        let keep =
            as_answer_text(r#"{"justification":"x","name":"keep_alpha","arguments":{}}"#).unwrap();
        assert_eq!(parse_answer(&keep, 0.3).unwrap().alpha, 0.3);
        // Out of the tool's range, another lever's tool, or not the form: refused.
        let high = as_answer_text(
            r#"{"justification":"x","name":"decrease_exploration","arguments":{"alpha":0.5}}"#,
        )
        .unwrap();
        assert!(parse_answer(&high, 0.3).is_err());
        let other = as_answer_text(
            r#"{"justification":"x","name":"raise_safety_weight","arguments":{"alpha":0.5}}"#,
        )
        .unwrap();
        assert!(parse_answer(&other, 0.3).is_err());
        assert!(as_answer_text("increase please").is_err());
    }

    #[test]
    fn another_levers_schema_offers_its_tools_and_values() {
        let cfg = OpenAiConfig {
            url: "http://127.0.0.1:1".into(),
            model: "m".into(),
            timeout: Duration::from_secs(1),
            seed: 0,
        };
        let prompts = PromptSet::for_lever(
            crate::prompt::PromptVersion::V2,
            ipc_types::Lever::SafetyWeight,
        )
        .unwrap();
        let b = OpenAiBackend::new(cfg, prompts).unwrap();
        let calls = b.answer_schema()["anyOf"].as_array().unwrap().clone();
        let names: Vec<&str> = calls
            .iter()
            .map(|c| c["properties"]["name"]["const"].as_str().unwrap())
            .collect();
        assert_eq!(
            names,
            [
                "raise_safety_weight",
                "lower_safety_weight",
                "keep_safety_weight",
                "reset_safety_weight"
            ]
        );
        let raise = &calls[0]["properties"]["arguments"]["properties"]["value"]["enum"];
        let raise: Vec<f64> = serde_json::from_value(raise.clone()).unwrap();
        assert_eq!((raise.len(), raise[0], raise[80]), (81, 0.2, 1.0));
        let text = as_answer_text(
            r#"{"justification":"x","name":"raise_safety_weight","arguments":{"value":0.6}}"#,
        )
        .unwrap();
        let a = parse_answer_for(&text, ipc_types::Lever::SafetyWeight, 0.3).unwrap();
        assert_eq!((a.tool, a.alpha), (LeverTool::RaiseSafetyWeight, 0.6));
    }

    #[test]
    fn only_a_plain_http_url_is_taken() {
        let cfg = |url: &str| OpenAiConfig {
            url: url.into(),
            model: "m".into(),
            timeout: Duration::from_secs(1),
            seed: 0,
        };
        let p = || PromptSet::v2().unwrap();
        assert!(OpenAiBackend::new(cfg("https://example.org"), p()).is_err());
        assert!(OpenAiBackend::new(cfg("127.0.0.1:8080"), p()).is_err());
        let b = OpenAiBackend::new(cfg("http://127.0.0.1:8080/"), p()).unwrap();
        assert_eq!(b.endpoint, "http://127.0.0.1:8080/v1/chat/completions");
        let calls = b.answer_schema()["anyOf"].as_array().unwrap().clone();
        let names: Vec<&str> = calls
            .iter()
            .map(|c| c["properties"]["name"]["const"].as_str().unwrap())
            .collect();
        let want: Vec<&str> = LeverTool::ALPHA.iter().map(|t| t.name()).collect();
        assert_eq!(names, want);
        // α is the enum of the tool's two-decimal values, each one the parser accepts.
        let inc = calls[0]["properties"]["arguments"]["properties"]["alpha"]["enum"].clone();
        let inc: Vec<f64> = serde_json::from_value(inc).unwrap();
        assert_eq!((inc.len(), inc[0], inc[40]), (41, 0.4, 0.8));
        for a in inc {
            let text =
                format!("x\n{{\"name\":\"increase_exploration\",\"arguments\":{{\"alpha\":{a}}}}}");
            assert!(parse_answer(&text, 0.3).is_ok(), "{text}");
        }
        let keep = &calls[3]["properties"]["arguments"];
        assert!(keep.get("properties").is_none(), "keep takes no α: {keep}");
    }
}
