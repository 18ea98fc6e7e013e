//! `astrea top` end to end, against a real controller (simulated ISS plant at 20× real time)
//! and the mock supervisor, over iceoryx2: `--once --json` agrees with the controller's own
//! recording, and the live screen, read from a tmux pane, shows a sensor reading, a decision's
//! tool and α, and both processes' states, marks the supervisor stale when it is killed and
//! running again after it is restarted.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::Path;
use std::process::{Command, Stdio};
use std::sync::Mutex;
use std::time::Duration;

use astrea_e2e::{Proc, bin, recording_controller, unique_prefix, wait_until};
use nix::sys::signal::Signal;
use serde_json::Value;

static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());
const PATIENCE: Duration = Duration::from_secs(300);

fn supervisor(prefix: &str, dir: &Path) -> Proc {
    Proc::start(
        "llm-supervisor",
        &["--backend", "mock", "--prefix", prefix, "--window-min", "1"],
        dir,
    )
}

fn controller(prefix: &str, dir: &Path, hours: &str) -> Proc {
    recording_controller(prefix, dir, hours, "5")
}

fn once(prefix: &str) -> Value {
    let out = Command::new(bin("astrea"))
        .args([
            "top",
            "--once",
            "--json",
            "--prefix",
            prefix,
            "--settle-s",
            "0.2",
        ])
        .stdin(Stdio::null())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "astrea top --once failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

#[test]
fn once_json_agrees_with_the_controllers_own_telemetry() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let dir = tempfile::tempdir().unwrap();
    let prefix = unique_prefix("top-once");
    let _sup = supervisor(&prefix, dir.path());
    let mut ctl = controller(&prefix, dir.path(), "0.1");
    let snap = once(&prefix);
    let status = ctl.wait_exit(PATIENCE);
    assert!(status.success(), "{}", ctl.log_text());
    let plant = &snap["plant"];
    let t = plant["mission_time_s"].as_f64().unwrap();
    let mut r = csv::Reader::from_path(dir.path().join("record/telemetry.csv")).unwrap();
    let headers = r.headers().unwrap().clone();
    let col = |name: &str| headers.iter().position(|h| h == name).unwrap();
    let row = r
        .records()
        .map(Result::unwrap)
        .find(|rec| rec[col("time_s")].parse::<f64>().unwrap() == t)
        .unwrap_or_else(|| panic!("no telemetry.csv row at {t} s"));
    let num = |name: &str| row[col(name)].parse::<f64>().unwrap();
    let online = plant["cores"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|c| c["online"] == true)
        .count();
    assert_eq!(online as f64, num("online_cores"), "{snap}");
    assert!((plant["alpha"].as_f64().unwrap() - num("alpha")).abs() < 1e-9);
    assert!((plant["cpu_util_pct"].as_f64().unwrap() - num("cpu_util_pct")).abs() < 1e-6);
    // Every sensor, and so the peak the controller recorded.
    assert_eq!(plant["sensors_c"].as_array().unwrap().len(), 16);
    assert!(
        (plant["peak_c"].as_f64().unwrap() - num("peak_c")).abs() < 1e-6,
        "{snap}"
    );
    assert_eq!(snap["controller"]["state"], "running");
    assert_eq!(snap["prefix"], prefix.as_str());
}

fn tmux(args: &[&str]) -> String {
    let out = Command::new("tmux")
        .args(args)
        .output()
        .unwrap_or_else(|e| {
            panic!("cannot run tmux ({e}): `make test` installs it (scripts/test-deps)")
        });
    String::from_utf8_lossy(&out.stdout).into_owned()
}

#[test]
fn the_live_screen_shows_the_system_and_follows_a_supervisor_restart() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let dir = tempfile::tempdir().unwrap();
    let prefix = unique_prefix("top-live");
    let session = prefix.replace('/', "-");
    // top first: it waits for the system.
    let cmd = format!(
        "{} top --prefix {prefix} --stale-s 2",
        bin("astrea").display()
    );
    tmux(&[
        "new-session",
        "-d",
        "-s",
        &session,
        "-x",
        "200",
        "-y",
        "50",
        &cmd,
    ]);
    let screen = || tmux(&["capture-pane", "-p", "-t", &session]);
    wait_until(PATIENCE, "top's first screen", || {
        screen()
            .contains("waiting for the controller")
            .then_some(())
    });
    let mut sup = supervisor(&prefix, dir.path());
    let _ctl = controller(&prefix, dir.path(), "1");
    let text = wait_until(PATIENCE, "a sensor, a decision and both processes", || {
        let s = screen();
        (s.contains("sensor 0:")
            && s.contains("controller: running")
            && s.contains("supervisor: running")
            && s.contains("scripted decision"))
        .then_some(s)
    });
    assert!(
        text.contains("increase_exploration 0.560") || text.contains("increase_exploration  0.560"),
        "{text}"
    );
    // Kill the supervisor: its heartbeats stop and top marks it stale.
    sup.signal(Signal::SIGKILL);
    sup.stop();
    wait_until(PATIENCE, "the supervisor marked stale", || {
        screen().contains("STALE").then_some(())
    });
    // Restart it: running again.
    let _sup2 = supervisor(&prefix, dir.path());
    let text = wait_until(PATIENCE, "the restarted supervisor", || {
        let s = screen();
        (s.contains("supervisor: running") && !s.contains("STALE")).then_some(s)
    });
    assert!(text.contains("controller: running"), "{text}");
    // q quits and leaves the terminal as it was (the pane's program exits).
    tmux(&["send-keys", "-t", &session, "q"]);
    wait_until(Duration::from_secs(30), "top to exit on q", || {
        (!tmux(&["list-sessions"]).contains(&session)).then_some(())
    });
}

/// Without a terminal, the live screen is unavailable (3) with a way out, instead of a panic
/// (101) inside the terminal library. `setsid` takes the controlling terminal away, so that the
/// test means the same under a developer's terminal as in CI.
#[test]
fn the_live_screen_without_a_terminal_is_unavailable() {
    let out = Command::new("setsid")
        .arg("--wait")
        .arg(bin("astrea"))
        .args(["top", "--prefix", &unique_prefix("top-no-tty")])
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(3), "{err}");
    assert!(
        err.contains("found none") && err.contains("--once"),
        "{err}"
    );
}
