//! The openai backend against a real OpenAI-compatible server on the loopback:
//! llama-cpp-python's (`python -m llama_cpp.server`) serving the SmolLM2 GGUF, from the virtual
//! environment `.deps/openai-server` that `scripts/test-deps` creates (`make test` runs it).
//! The server's faults (refusing, hanging, garbage) are tested in `control.rs` with a fault
//! server; here the answers are a real model's.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::net::{TcpListener, TcpStream};
use std::path::Path;
use std::process::Command;
use std::time::Duration;

use astrea_e2e::{Proc, bin, openai_mission, repo_root, wait_until};
use serde_json::Value;

const PATIENCE: Duration = Duration::from_secs(300);

/// The server, serving SmolLM2 as `smollm2` on a free loopback port (one thread), and its base
/// URL; it is stopped when the returned [`Proc`] is dropped.
fn start_server(dir: &Path) -> (Proc, String) {
    let python = repo_root().join(".deps/openai-server/bin/python");
    assert!(
        python.is_file(),
        "{} is missing: this test needs llama-cpp-python's server in the virtual environment \
         that scripts/test-deps creates (`make test` runs it)",
        python.display()
    );
    let model = repo_root().join("models/SmolLM2-135M-Instruct.Q4_1.gguf");
    assert!(
        model.is_file(),
        "{} is missing: scripts/bootstrap fetches it",
        model.display()
    );
    let port = TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let mut command = Command::new(python);
    command.args(["-m", "llama_cpp.server", "--model"]);
    command.arg(&model);
    command.args([
        "--model_alias",
        "smollm2",
        "--host",
        "127.0.0.1",
        "--port",
        &port.to_string(),
        "--n_threads",
        "1",
        "--n_ctx",
        "2048",
    ]);
    let mut server = Proc::spawn("openai-server", command, dir);
    // The server loads the model before it listens: a connection means it is ready.
    let addr = format!("127.0.0.1:{port}");
    wait_until(PATIENCE, "the server to listen", || {
        if let Some(status) = server.try_wait() {
            panic!("the server exited ({status}):\n{}", server.log_text());
        }
        TcpStream::connect(&addr).ok()
    });
    (server, format!("http://{addr}"))
}

/// `llm-supervisor eval --backend openai` on generated windows: every answer the server gives
/// is forced into a call and checked as the local model's, and its latency is reported.
#[test]
fn eval_asks_a_real_server_and_checks_its_answers() {
    let dir = tempfile::tempdir().unwrap();
    let (_server, url) = start_server(dir.path());
    let out = Command::new(bin("llm-supervisor"))
        .args(["eval", "--backend", "openai", "--url", &url])
        .args([
            "--model",
            "smollm2",
            "--cases",
            "4",
            "--uncached-cases",
            "0",
        ])
        .args(["--seed", "5", "--json"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let r: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(r["cases"], 4, "{r}");
    let valid = r["valid_rate"].as_f64().unwrap();
    // The schema forces a call; a call the parser takes is inside its tool's range.
    assert!(valid > 0.0, "no valid answer from the server: {r}");
    assert_eq!(r["alpha_in_range_rate"].as_f64().unwrap(), valid, "{r}");
    let lat = &r["latency_s"];
    let (p50, p95) = (lat["p50"].as_f64().unwrap(), lat["p95"].as_f64().unwrap());
    assert!(p50 > 0.0 && p50 <= p95, "{r}");
    // The server counts the prompt's tokens: the system prompt alone is hundreds.
    assert!(r["prompt_tps"].as_f64().unwrap() > 0.0, "{r}");
}

/// A supervised mission with the openai backend against the real server: the supervisor's
/// decisions come from SmolLM2 through the server, and the controller checks and applies them
/// as it does the local model's; then the same for the safety weight.
#[test]
fn a_supervised_run_applies_the_servers_decisions() {
    let dir = tempfile::tempdir().unwrap();
    let (_server, url) = start_server(dir.path());
    // The controller waits up to 120 s for each closed window's decision.
    let (mut sup, ctl) = openai_mission(dir.path(), &url, ("120", "120.0"), &[]);
    let published = sup.events("decision published");
    assert!(!published.is_empty(), "no decision: {}", sup.log_text());
    for d in &published {
        assert!(d["prompt_tokens"].as_u64().unwrap() > 100, "{d}");
        assert!(d["latency_s"].as_f64().unwrap() > 0.0, "{d}");
    }
    let applied = ctl.events("alpha applied");
    assert!(
        !applied.is_empty(),
        "no decision applied: {}",
        ctl.log_text()
    );
    // Each applied α is one the supervisor published for that window.
    for a in &applied {
        let w = a["window"].as_u64().unwrap();
        let from = published
            .iter()
            .find(|d| d["window"].as_u64() == Some(w))
            .unwrap_or_else(|| panic!("window {w} applied but not published: {a}"));
        let (got, sent) = (
            a["alpha"].as_f64().unwrap(),
            from["value"].as_f64().unwrap(),
        );
        assert!((got - sent).abs() < 1e-6, "window {w}: {got} vs {sent}");
    }
    assert!(sup.stop().unwrap().success(), "{}", sup.log_text());

    // Another lever through the same server: its prompts, its tools, checked and applied by
    // the controller (keep included: it is recorded as applied, the value unchanged).
    let lever = ["--lever", "safety-weight"];
    let (mut sup, ctl) = openai_mission(dir.path(), &url, ("120", "120.0"), &lever);
    let published = sup.events("decision published");
    assert!(!published.is_empty(), "no decision: {}", sup.log_text());
    assert!(
        published.iter().all(|d| d["lever"] == "safety-weight"),
        "{published:?}"
    );
    assert!(
        ctl.events("alpha rejected").is_empty(),
        "{}",
        ctl.log_text()
    );
    let applied = ctl.events("lever applied");
    assert!(!applied.is_empty(), "{}", ctl.log_text());
    for a in &applied {
        let v = a["value"].as_f64().unwrap();
        assert!(
            a["lever"] == "safety-weight" && (0.0..=1.0).contains(&v),
            "{a}"
        );
    }
    assert!(ctl.events("alpha applied").is_empty(), "α was not moved");
    assert!(sup.stop().unwrap().success(), "{}", sup.log_text());
}
