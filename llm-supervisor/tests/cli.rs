//! The binary's command line: exit codes and the `eval` output.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::process::Command;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_llm-supervisor"))
}

#[test]
fn a_missing_model_exits_with_its_own_code_before_the_loop() {
    let prefix = format!("cli-missing-{}", std::process::id());
    let out = bin()
        .args(["--prefix", &prefix, "--backend", "llama", "--model"])
        .arg("/nonexistent/model.gguf")
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(3), "{out:?}");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("does not exist"), "{stderr}");
    assert!(!stderr.contains("supervisor started"), "{stderr}");
}

#[test]
fn a_corrupt_model_exits_with_the_same_code() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("corrupt.gguf");
    std::fs::write(&path, vec![0_u8; 4096]).unwrap();
    let prefix = format!("cli-corrupt-{}", std::process::id());
    let out = bin()
        .args(["--prefix", &prefix, "--backend", "llama", "--model"])
        .arg(&path)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(3), "{out:?}");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("cannot load") && stderr.contains("not a GGUF file"),
        "{stderr}"
    );
    // A directory is named as one, with the same code.
    let out = bin()
        .args(["--prefix", &prefix, "--backend", "llama", "--model"])
        .arg(dir.path())
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(3), "{out:?}");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("is a directory, not a GGUF file"),
        "{stderr}"
    );
}

#[test]
fn the_llm_moves_any_lever_and_an_unknown_lever_lists_the_levers() {
    let prefix = format!("cli-lever-{}", std::process::id());
    let out = bin()
        .args([
            "--prefix",
            &prefix,
            "--backend",
            "llama",
            "--lever",
            "safety-weight",
            "--check-config",
        ])
        .output()
        .unwrap();
    assert!(out.status.success(), "{out:?}");
    let out = bin()
        .args(["--prefix", &prefix, "--backend", "rules", "--lever", "gain"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2), "{out:?}");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("safety-weight"), "{stderr}");
    let out = bin()
        .args([
            "--prefix",
            &prefix,
            "--backend",
            "rules",
            "--lever",
            "safety-weight",
            "--check-config",
        ])
        .output()
        .unwrap();
    assert!(out.status.success(), "{out:?}");
}

#[test]
fn a_bad_window_is_refused_in_the_unit_its_flag_names() {
    for (flag, value, says) in [
        (
            "--window-min",
            "-3",
            "--window-min must be a positive number of minutes (got -3)",
        ),
        (
            "--window-s",
            "0",
            "--window-s must be a positive number of seconds (got 0)",
        ),
    ] {
        let prefix = format!("cli-window-{}", std::process::id());
        let out = bin()
            .args(["--prefix", &prefix, "--backend", "rules"])
            .arg(format!("{flag}={value}"))
            .output()
            .unwrap();
        assert!(!out.status.success(), "{out:?}");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(stderr.contains(says), "{stderr}");
        assert!(!stderr.contains("supervisor started"), "{stderr}");
    }
}

#[test]
fn help_documents_the_exit_codes() {
    let out = bin().arg("--help").output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("Exit codes:") && text.contains("3  the model file"),
        "{text}"
    );
}

#[test]
fn eval_of_the_rules_prints_the_documented_json() {
    let out = bin()
        .args([
            "eval",
            "--backend",
            "rules",
            "--cases",
            "200",
            "--seed",
            "7",
            "--json",
        ])
        .output()
        .unwrap();
    assert!(out.status.success(), "{out:?}");
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["cases"], 200);
    assert_eq!(v["valid_rate"], 1.0);
    assert_eq!(v["agreement_with_rules"], 1.0);
    for k in ["p50", "p90", "max"] {
        assert!(v["latency_s"][k].is_number(), "{v}");
    }
    assert!(v["uncached_latency_s"]["p50"].is_number());
    assert!(v["rss_mb"].as_f64().unwrap() > 0.0);
}

/// `prompt-cache`: a limit that is not a temperature is a usage error and a missing model is
/// "unavailable", each before anything is written; a cache that cannot be written fails the
/// command (writing it is all it does) naming the entry.
#[test]
fn prompt_cache_refuses_bad_limits_a_missing_model_and_an_unwritable_directory() {
    let dir = tempfile::tempdir().unwrap();
    let cache = dir.path().join("cache");
    let out = bin()
        .args(["prompt-cache", "--limits", "60,nan", "--dir"])
        .arg(&cache)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2), "{out:?}");
    assert!(String::from_utf8_lossy(&out.stderr).contains("not a temperature"));
    let out = bin()
        .args(["prompt-cache", "--model", "/nonexistent/m.gguf", "--dir"])
        .arg(&cache)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(3), "{out:?}");
    assert!(!cache.exists(), "nothing written");
    let file = dir.path().join("a-file");
    std::fs::write(&file, b"").unwrap();
    let model = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../models/SmolLM2-135M-Instruct.Q4_1.gguf");
    let out = bin()
        .args(["prompt-cache", "--model"])
        .arg(&model)
        .arg("--dir")
        .arg(&file)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1), "{out:?}");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("could not be written"), "{stderr}");
    assert!(out.stdout.is_empty());
}

#[test]
fn eval_of_a_server_without_its_url_or_model_is_refused_naming_the_flag() {
    for (args, says) in [
        (&["--model", "smollm2"][..], "--backend openai needs --url"),
        (
            &["--url", "http://127.0.0.1:1"][..],
            "--backend openai needs --model NAME",
        ),
        (
            &["--url", "https://example.org", "--model", "m"][..],
            "plain HTTP only",
        ),
    ] {
        let out = bin()
            .args(["eval", "--backend", "openai"])
            .args(args)
            .output()
            .unwrap();
        assert_eq!(out.status.code(), Some(2), "{args:?}: {out:?}");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(stderr.contains(says), "{args:?}: {stderr}");
    }
}
