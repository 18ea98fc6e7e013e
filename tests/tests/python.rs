//! The Python client (`examples/python/`, written from `ipc-types/README.md`): its ctypes
//! structures have the Rust layouts field by field, and against a real controller (simulated
//! ISS plant at 20× real time, supervised mode, 1-minute windows) it reads telemetry that
//! matches the controller's own recording, and the decisions it publishes are checked by the
//! controller like any other: a valid one applied, a malformed one refused with its cause.
//!
//! The live test runs the client in `.deps/python`, the virtual environment with the iceoryx2
//! Python package that `scripts/test-deps` creates (`make test` runs it).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::collections::BTreeMap;
use std::mem::{align_of, offset_of, size_of};
use std::path::PathBuf;
use std::process::{Command, Output, Stdio};
use std::time::Duration;

use astrea_e2e::{recording_controller, repo_root, unique_prefix, wait_until};
use ipc_types::telemetry::Counters;
use ipc_types::{EpisodeSummary, FixedStr, Heartbeat, LeverDecision, Telemetry};
use serde_json::Value;

fn examples() -> PathBuf {
    repo_root().join("examples/python")
}

fn python() -> PathBuf {
    let p = repo_root().join(".deps/python/bin/python");
    assert!(
        p.is_file(),
        "{} is missing: the Python client's test needs the virtual environment that \
         scripts/test-deps creates (`make test` runs it)",
        p.display()
    );
    p
}

fn run(program: &std::path::Path, args: &[&str]) -> Output {
    Command::new(program)
        .args(args)
        .current_dir(examples())
        .stdin(Stdio::null())
        .output()
        .unwrap_or_else(|e| panic!("cannot run {}: {e}", program.display()))
}

#[test]
fn the_python_structures_have_the_rust_layouts() {
    // layouts.py needs only the standard library: the system python3 will do.
    let out = run(std::path::Path::new("python3"), &["layouts.py"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let py: Value = serde_json::from_slice(&out.stdout).unwrap();
    let check = |name: &str, size: usize, align: usize, fields: &[(&str, usize)]| {
        let s = &py[name];
        assert_eq!(s["size"], size, "{name} size");
        assert_eq!(s["align"], align, "{name} alignment");
        let got: BTreeMap<String, u64> = serde_json::from_value(s["fields"].clone()).unwrap();
        let want: BTreeMap<String, u64> = fields
            .iter()
            .map(|(f, o)| ((*f).to_owned(), *o as u64))
            .collect();
        assert_eq!(got, want, "{name} field offsets");
    };
    macro_rules! fields {
        ($t:ty: $($f:ident),* $(,)?) => {
            [$((stringify!($f), offset_of!($t, $f))),*]
        };
    }
    check(
        "Telemetry",
        size_of::<Telemetry>(),
        align_of::<Telemetry>(),
        &fields!(Telemetry: schema_version, n_sensors, n_cores, flags, step, episode,
            episode_step, reserved0, mission_time_s, alpha, reward, sensor_temp_c,
            core_freq_khz, core_online, counters, period_ms, worst_period_ms, cpu_util_pct),
    );
    check(
        "Counters",
        size_of::<Counters>(),
        align_of::<Counters>(),
        &fields!(Counters: deadline_overruns, alpha_accepted, alpha_rejected, violations,
            guard_trips, summaries_published),
    );
    check(
        "EpisodeSummary",
        size_of::<EpisodeSummary>(),
        align_of::<EpisodeSummary>(),
        &fields!(EpisodeSummary: schema_version, flags, seq, mission_time_start_s,
            mission_time_end_s, iterations, near_limit_iterations, danger_zone_pct,
            avg_gradient_c_per_step, peak_temp_c, cpu_util_pct, limit_c, alpha, reward_sum,
            cost_target, utilisation_weight, safety_weight),
    );
    check(
        "LeverDecision",
        size_of::<LeverDecision>(),
        align_of::<LeverDecision>(),
        &fields!(LeverDecision: schema_version, tool, window_id, value, asked_at_s, latency_s,
            prompt_tokens, generated_tokens, prompt_tokens_per_s, gen_tokens_per_s, flags,
            justification),
    );
    check(
        "Heartbeat",
        size_of::<Heartbeat>(),
        align_of::<Heartbeat>(),
        &fields!(Heartbeat: schema_version, role, pid, state, seq, mission_time_s, uptime_ms),
    );
    // FixedStr's fields are private: its documented layout is a u32 length then the bytes.
    check(
        "Justification",
        size_of::<FixedStr<192>>(),
        align_of::<FixedStr<192>>(),
        &[("len", 0), ("bytes", 4)],
    );
    // The schema version and every tool: its code and the range of the values it sends.
    assert_eq!(py["schema_version"], ipc_types::SCHEMA_VERSION);
    let tools = py["tools"].as_object().unwrap();
    assert_eq!(tools.len(), ipc_types::LeverTool::ALL.len());
    for tool in ipc_types::LeverTool::ALL {
        let t = &tools[tool.name()];
        assert_eq!(t["code"], tool.code(), "{tool}");
        let range = tool
            .value_range()
            .map(|(lo, hi)| serde_json::json!([lo, hi]));
        assert_eq!(t["range"], range.unwrap_or(Value::Null), "{tool}");
    }
}

#[test]
#[expect(
    clippy::too_many_lines,
    reason = "one end-to-end scenario, read top to bottom as the steps it checks"
)]
fn the_python_client_reads_telemetry_and_its_decisions_are_checked_by_the_controller() {
    let py = python();
    let dir = tempfile::tempdir().unwrap();
    let prefix = unique_prefix("python");
    let record = dir.path().join("record");
    let mut ctl = recording_controller(&prefix, dir.path(), "0.1", "9");
    let out = run(
        &py,
        &[
            "watch.py",
            "--prefix",
            &prefix,
            "--json",
            "--count",
            "5",
            "--timeout-s",
            "60",
        ],
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let samples: Vec<Value> = String::from_utf8_lossy(&out.stdout)
        .lines()
        .filter_map(|l| serde_json::from_str::<Value>(l).ok())
        .filter_map(|v| v.get("telemetry").cloned())
        .collect();
    assert_eq!(samples.len(), 5);
    // Once a window has closed, a valid decision for it and a malformed one (α 0.9 is outside
    // decrease_exploration's [0.05, 0.2]).
    wait_until(
        Duration::from_secs(120),
        "the first window to close",
        || {
            let text = std::fs::read_to_string(record.join("telemetry.csv")).ok()?;
            let last = text.lines().last()?;
            let t: f64 = last.split(',').next()?.parse().ok()?;
            (t > 70.0).then_some(())
        },
    );
    for (tool, alpha) in [
        ("moderate_exploration", "0.3"),
        ("decrease_exploration", "0.9"),
    ] {
        let out = run(
            &py,
            &[
                "publish_decision.py",
                "--prefix",
                &prefix,
                "--tool",
                tool,
                "--value",
                alpha,
                "--window-min",
                "1",
                "--why",
                "from the Python test",
            ],
        );
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    let status = ctl.wait_exit(Duration::from_secs(300));
    assert!(status.success(), "{}", ctl.log_text());

    // The telemetry the client read is the controller's, sample for sample.
    let mut r = csv::Reader::from_path(record.join("telemetry.csv")).unwrap();
    let headers = r.headers().unwrap().clone();
    let col = |name: &str| headers.iter().position(|h| h == name).unwrap();
    let rows: Vec<csv::StringRecord> = r.records().map(Result::unwrap).collect();
    for s in &samples {
        let t = s["mission_time_s"].as_f64().unwrap();
        let row = rows
            .iter()
            .find(|row| row[col("time_s")].parse::<f64>().unwrap() == t)
            .unwrap_or_else(|| panic!("no recorded telemetry at {t} s"));
        let num = |name: &str| row[col(name)].parse::<f64>().unwrap();
        assert!(
            (s["alpha"].as_f64().unwrap() - num("alpha")).abs() < 1e-9,
            "{s}"
        );
        assert!((s["cpu_util_pct"].as_f64().unwrap() - num("cpu_util_pct")).abs() < 1e-6);
        let online: u64 = s["core_online"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_u64().unwrap())
            .sum();
        assert_eq!(online as f64, num("online_cores"), "{s}");
        let peak = s["sensors_c"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .fold(f64::NEG_INFINITY, f64::max);
        assert!((peak - num("peak_c")).abs() < 1e-6, "{s}");
    }
    // The controller's record of the two decisions.
    let alpha = std::fs::read_to_string(record.join("alpha.csv")).unwrap();
    let lines: Vec<&str> = alpha.lines().skip(1).collect();
    assert_eq!(lines.len(), 2, "{alpha}");
    assert!(
        lines[0].contains("moderate_exploration") && lines[0].contains(",applied,alpha,0.29999"),
        "{alpha}"
    );
    assert!(
        lines[1].contains("decrease_exploration")
            && lines[1].ends_with("rejected:tool_mismatch,alpha,"),
        "{alpha}"
    );
}
