//! The skeleton round trip between the real `rl-controller` and `llm-supervisor` processes over
//! iceoryx2 shared memory: summaries go one way, α decisions the other, and the controller
//! checks each decision itself.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::time::Duration;

use astrea_e2e::{Proc, unique_prefix};
use serde_json::Value;

const PATIENCE: Duration = Duration::from_secs(60);
const SCRIPT: &str = "increase:0.5,moderate:0.25,decrease:0.1";
const EXPECTED: [(&str, f64); 3] = [
    ("increase_exploration", 0.5),
    ("moderate_exploration", 0.25),
    ("decrease_exploration", 0.1),
];

fn controller(prefix: &str, dir: &std::path::Path) -> Proc {
    Proc::start(
        "rl-controller",
        &[
            "--prefix",
            prefix,
            "--skeleton",
            "--summary-interval-ms",
            "100",
        ],
        dir,
    )
}

fn supervisor(prefix: &str, script: &str, dir: &std::path::Path) -> Proc {
    Proc::start(
        "llm-supervisor",
        &[
            "--prefix",
            prefix,
            "--backend",
            "mock",
            "--window-s",
            "0.5",
            "--mock-script",
            script,
        ],
        dir,
    )
}

fn applied(records: &[Value]) -> Vec<(String, f64, u64)> {
    records
        .iter()
        .map(|r| {
            (
                r["tool"].as_str().unwrap_or("?").to_owned(),
                r["alpha"].as_f64().unwrap_or(f64::NAN),
                r["window"].as_u64().unwrap_or(u64::MAX),
            )
        })
        .collect()
}

fn check_round_trip(ctl: &mut Proc, sup: &mut Proc) {
    let got = applied(&ctl.wait_for("alpha applied", 4, PATIENCE));
    // Decision i of the mock is script item i mod 3; none lost, none reordered.
    for (i, (tool, alpha, _)) in got.iter().enumerate() {
        let (want_tool, want_alpha) = EXPECTED[i % 3];
        assert_eq!(
            (tool.as_str(), *alpha),
            (want_tool, want_alpha),
            "decision {i}: {got:?}"
        );
    }
    // The first window closed is window 0: the supervisor saw the first summaries even when it
    // started after the controller (iceoryx2 history).
    assert_eq!(got[0].2, 0, "first applied window: {got:?}");
    assert!(
        got.windows(2).all(|w| w[0].2 < w[1].2),
        "windows not increasing: {got:?}"
    );
    assert!(
        ctl.events("alpha rejected").is_empty(),
        "{}",
        ctl.log_text()
    );
    let published = sup.events("decision published");
    assert!(
        published.len() >= got.len(),
        "{} published, {} applied",
        published.len(),
        got.len()
    );
    ctl.stop();
    sup.stop();
}

#[test]
fn round_trip_with_the_supervisor_started_first() {
    let dir = tempfile::tempdir().unwrap();
    let prefix = unique_prefix("sup-first");
    let mut sup = supervisor(&prefix, SCRIPT, dir.path());
    sup.wait_for("supervisor started", 1, PATIENCE);
    let mut ctl = controller(&prefix, dir.path());
    check_round_trip(&mut ctl, &mut sup);
}

#[test]
fn round_trip_with_the_controller_started_first() {
    let dir = tempfile::tempdir().unwrap();
    let prefix = unique_prefix("ctl-first");
    let mut ctl = controller(&prefix, dir.path());
    // Let it publish summaries nobody reads yet.
    ctl.wait_for("summary published", 3, PATIENCE);
    let mut sup = supervisor(&prefix, SCRIPT, dir.path());
    check_round_trip(&mut ctl, &mut sup);
}

#[test]
fn the_controller_rejects_invalid_decisions_and_keeps_going() {
    let dir = tempfile::tempdir().unwrap();
    let prefix = unique_prefix("reject");
    // A tool/α mismatch, a NaN, an out-of-bounds α, then a valid decision.
    let mut sup = supervisor(
        &prefix,
        "increase:0.3,decrease:NaN,increase:1.5,moderate:0.3",
        dir.path(),
    );
    sup.wait_for("supervisor started", 1, PATIENCE);
    let mut ctl = controller(&prefix, dir.path());
    let ok = applied(&ctl.wait_for("alpha applied", 1, PATIENCE));
    assert_eq!((ok[0].0.as_str(), ok[0].1), ("moderate_exploration", 0.3));
    let causes: Vec<String> = ctl
        .events("alpha rejected")
        .iter()
        .map(|r| r["cause"].as_str().unwrap_or("?").to_owned())
        .collect();
    assert_eq!(
        causes,
        ["tool_mismatch", "non_finite", "out_of_bounds"],
        "{}",
        ctl.log_text()
    );
    // The rejected windows were not applied: the first applied window is the fourth one.
    assert_eq!(ok[0].2, 3);
    ctl.stop();
    sup.stop();
}

#[test]
fn sigterm_stops_both_processes_cleanly() {
    let dir = tempfile::tempdir().unwrap();
    let prefix = unique_prefix("sigterm");
    let mut sup = supervisor(&prefix, SCRIPT, dir.path());
    let mut ctl = controller(&prefix, dir.path());
    ctl.wait_for("alpha applied", 1, PATIENCE);
    let ctl_status = ctl.stop().unwrap();
    let sup_status = sup.stop().unwrap();
    assert!(
        ctl_status.success(),
        "controller: {ctl_status}\n{}",
        ctl.log_text()
    );
    assert!(
        sup_status.success(),
        "supervisor: {sup_status}\n{}",
        sup.log_text()
    );
    assert_eq!(ctl.events("controller stopped").len(), 1);
    assert_eq!(sup.events("supervisor stopped").len(), 1);
}
