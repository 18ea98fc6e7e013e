//! The real control loop: the simulated plant, SAC, iceoryx2, and (where it matters) the mock
//! supervisor as a separate process.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

use astrea_e2e::{Proc, bin, openai_mission, unique_prefix};
use serde_json::Value;

const PATIENCE: Duration = Duration::from_secs(300);

/// Runs the controller to completion and returns its JSON report without the wall time.
fn run_to_end(args: &[&str]) -> Value {
    let out = Command::new(bin("rl-controller"))
        .args(args)
        .args(["--json", "--log-format", "json"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "rl-controller failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let mut v: Value = serde_json::from_slice(&out.stdout).unwrap();
    v.as_object_mut().unwrap().remove("wall_s");
    v
}

#[test]
fn an_auto_run_is_reproducible_for_a_seed() {
    let prefix = unique_prefix("repro");
    let args = [
        "--prefix",
        &prefix,
        "--plant",
        "sim",
        "--scenario",
        "iss",
        "--mode",
        "auto",
        "--speed",
        "max",
        "--hours",
        "0.2",
        "--seed",
        "7",
    ];
    let a = run_to_end(&args);
    let b = run_to_end(&args);
    assert_eq!(a, b);
    assert_eq!(a["steps"], 720);
    assert!(a["episodes"].as_u64().unwrap() >= 1, "{a}");
}

/// In real time (here 10× so that the test is short) the report says how late each period
/// started against its deadline; at full speed there are no deadlines and no such figures.
#[test]
fn a_real_time_run_reports_how_far_its_periods_started_from_their_deadlines() {
    let prefix = unique_prefix("deviation");
    let base = ["--prefix", &prefix, "--plant", "sim", "--hours", "0.01"];
    let timed = run_to_end(&[&base[..], &["--speed", "10"]].concat());
    let steps = timed["steps"].as_u64().unwrap();
    let period = &timed["period"];
    assert_eq!(period["periods"].as_u64(), Some(steps), "{timed}");
    let (p50, p99, max) = (
        period["p50_ms"].as_f64().unwrap(),
        period["p99_ms"].as_f64().unwrap(),
        period["max_ms"].as_f64().unwrap(),
    );
    assert!(0.0 <= p50 && p50 <= p99 && p99 <= max, "{period}");
    let fast = run_to_end(&[&base[..], &["--speed", "max"]].concat());
    assert!(fast.get("period").is_none(), "{fast}");
}

/// `--alpha-semantics fixed:A`: α is A at the end of a run that learned, and a fixed α with a
/// supervisor is refused before anything starts, saying what to do.
#[test]
fn a_fixed_alpha_run_ends_at_its_alpha_and_is_refused_with_a_supervisor() {
    let prefix = unique_prefix("fixedalpha");
    let base = [
        "--prefix", &prefix, "--plant", "sim", "--speed", "max", "--hours", "0.1",
    ];
    let fixed = run_to_end(
        &[
            &base[..],
            &["--mode", "auto", "--alpha-semantics", "fixed:0.05"],
        ]
        .concat(),
    );
    let alpha = fixed["final_alpha"].as_f64().unwrap();
    assert!((alpha - 0.05).abs() < 1e-6, "{fixed}");
    let auto = run_to_end(&[&base[..], &["--mode", "auto"]].concat());
    assert!(
        (auto["final_alpha"].as_f64().unwrap() - 1.0).abs() > 1e-3,
        "{auto}"
    );
    let out = Command::new(bin("rl-controller"))
        .args(base)
        .args(["--mode", "supervised", "--alpha-semantics", "fixed:0.05"])
        .output()
        .unwrap();
    assert_eq!(
        out.status.code(),
        Some(2),
        "a contradictory setting is a usage error"
    );
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("fixed:0.05") && err.contains("--mode auto"),
        "{err}"
    );
    let out = Command::new(bin("rl-controller"))
        .args(base)
        .args(["--alpha-semantics", "fixed:-1"])
        .output()
        .unwrap();
    assert_eq!(
        out.status.code(),
        Some(2),
        "a bad value is a command-line error"
    );
}

#[test]
fn sigterm_writes_a_checkpoint_and_a_restart_resumes_from_it() {
    let dir = tempfile::tempdir().unwrap();
    let ckpt = dir.path().join("ckpt");
    let prefix = unique_prefix("resume");
    let args = [
        "--prefix",
        &prefix,
        "--plant",
        "sim",
        "--scenario",
        "ground",
        "--speed",
        "500",
        "--checkpoint-dir",
        ckpt.to_str().unwrap(),
    ];
    let mut first = Proc::start("rl-controller", &args, dir.path());
    first.wait_for("episode ended", 1, PATIENCE);
    let status = first.stop().unwrap();
    assert!(status.success(), "{status}\n{}", first.log_text());
    let stopped = first.events("controller stopped");
    let steps = stopped[0]["steps"].as_u64().unwrap();
    assert!(steps > 0);
    assert!(ckpt.join("controller.ckpt").is_file());

    let mut second = Proc::start("rl-controller", &args, dir.path());
    let resumed = second.wait_for("resumed from checkpoint", 1, PATIENCE);
    assert_eq!(
        resumed[0]["step"].as_u64(),
        Some(steps),
        "{}",
        second.log_text()
    );
    second.stop();
}

/// kill -9 at random instants of a run that checkpoints every few steps (so that most kills
/// land while a checkpoint is being written, many of them in the short steps between a
/// segment's and the head's rename) always resumes from the last complete checkpoint: no head
/// set aside, no segment lost, and at least the step of the last checkpoint the run logged as
/// written. The ring is small, so segments are also dropped as it overwrites them.
#[test]
#[expect(
    clippy::too_many_lines,
    reason = "one end-to-end scenario, read top to bottom as the steps it checks"
)]
fn a_kill_during_a_checkpoint_write_resumes_from_the_last_complete_checkpoint() {
    use rand::{Rng, SeedableRng};
    let dir = tempfile::tempdir().unwrap();
    let ckpt = dir.path().join("ckpt");
    let config = dir.path().join("controller.toml");
    std::fs::write(
        &config,
        "[control]\ncheckpoint_every_steps = 10\n[sac]\nbuffer_size = 400\n",
    )
    .unwrap();
    let prefix = unique_prefix("kill9ckpt");
    let args = [
        "--prefix",
        &prefix,
        "--plant",
        "sim",
        "--scenario",
        "ground",
        "--speed",
        "max",
        "--config",
        config.to_str().unwrap(),
        "--checkpoint-dir",
        ckpt.to_str().unwrap(),
    ];
    let seed = 0xC4EC_4B01;
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    let mut last_written: Option<u64> = None;
    for round in 0..12 {
        let logs = dir.path().join(format!("round-{round}"));
        std::fs::create_dir_all(&logs).unwrap();
        let mut p = Proc::start("rl-controller", &args, &logs);
        let target = if round == 0 { 2 } else { 1 };
        p.wait_for("checkpoint written", target, PATIENCE);
        std::thread::sleep(Duration::from_millis(rng.random_range(0..400)));
        p.signal(nix::sys::signal::Signal::SIGKILL);
        let status = p.wait_exit(PATIENCE);
        assert!(!status.success(), "round {round}: not killed");
        let log = p.log_text();
        for bad in [
            "corrupt checkpoint set aside: fresh start",
            "replay transitions lost with a bad segment: resuming with the rest",
            "no checkpoint: fresh start",
        ] {
            if round > 0 {
                assert!(
                    p.events(bad).is_empty(),
                    "seed {seed:#x}, round {round}: {bad}\n{log}"
                );
            }
        }
        if let Some(step) = last_written {
            let resumed = p.events("resumed from checkpoint");
            let at = resumed[0]["step"].as_u64().unwrap();
            assert!(
                at >= step,
                "seed {seed:#x}, round {round}: resumed at step {at}, the last checkpoint \
                 logged as written was at {step}\n{log}"
            );
        }
        let written = p.events("checkpoint written");
        last_written = written
            .last()
            .and_then(|w| w["step"].as_u64())
            .or(last_written);
    }
    // A last run to 0.5 h of mission time in all (1800 steps: the 400-transition ring has
    // wrapped whatever the kills left), ended cleanly: its final checkpoint keeps only the
    // segments that still hold some of the ring's 400 newest transitions (`<first>-<end>.seg`).
    let logs = dir.path().join("last");
    std::fs::create_dir_all(&logs).unwrap();
    let last = [&args[..], &["--hours", "0.5"]].concat();
    let mut p = Proc::start("rl-controller", &last, &logs);
    let status = p.wait_exit(PATIENCE);
    assert!(status.success(), "{status}\n{}", p.log_text());
    let ranges: Vec<(u64, u64)> = std::fs::read_dir(ckpt.join("replay"))
        .unwrap()
        .map(|e| {
            let name = e.unwrap().file_name().to_string_lossy().into_owned();
            let (first, end) = name.strip_suffix(".seg").unwrap().split_once('-').unwrap();
            (first.parse().unwrap(), end.parse().unwrap())
        })
        .collect();
    let pushed = ranges.iter().map(|r| r.1).max().unwrap();
    assert!(pushed > 400, "the ring never wrapped: {pushed} transitions");
    assert!(
        ranges.iter().all(|&(_, end)| end > pushed - 400),
        "overwritten segments kept: {ranges:?}"
    );
}

/// A simulated run at full speed on the checkpoint directory `ckpt` (0.01 h unless `extra`
/// gives --hours), ended cleanly.
fn short_run_on(ckpt: &Path, name: &str, extra: &[&str], logs: &Path) -> Proc {
    let prefix = unique_prefix(name);
    let args = [
        "--prefix",
        &prefix,
        "--plant",
        "sim",
        "--speed",
        "max",
        "--checkpoint-dir",
        ckpt.to_str().unwrap(),
    ];
    let hours: &[&str] = if extra.contains(&"--hours") {
        &[]
    } else {
        &["--hours", "0.01"]
    };
    let mut p = Proc::start("rl-controller", &[&args[..], hours, extra].concat(), logs);
    let status = p.wait_exit(PATIENCE);
    assert!(status.success(), "{status}\n{}", p.log_text());
    p
}

/// --hours is the mission's length from step 0: a run resumed from a checkpoint that is
/// already there makes no step and says so (as does --check-config), and a longer --hours
/// goes on from it.
#[test]
fn a_resumed_run_past_its_hours_says_it_has_no_step_to_make() {
    let dir = tempfile::tempdir().unwrap();
    let ckpt = dir.path().join("ckpt");
    let done = "resumed at or past the run's last step: no step to make (--hours is the whole \
                mission's length, counted from step 0); give a longer --hours to go on";
    let first = short_run_on(&ckpt, "pasthours1", &[], dir.path());
    assert!(first.events(done).is_empty(), "{}", first.log_text());
    let again = short_run_on(&ckpt, "pasthours2", &[], dir.path());
    let said = again.events(done);
    assert_eq!(said.len(), 1, "{}", again.log_text());
    assert_eq!(
        said[0]["step"],
        said[0]["max_steps"],
        "{}",
        again.log_text()
    );
    let check = |hours: &str| -> String {
        let out = Command::new(bin("rl-controller"))
            .args(["--prefix", &unique_prefix("pasthours"), "--plant", "sim"])
            .args(["--hours", hours, "--check-config", "--checkpoint-dir"])
            .arg(&ckpt)
            .output()
            .unwrap();
        assert!(out.status.success(), "{}", out.status);
        String::from_utf8_lossy(&out.stdout).into_owned()
    };
    let (same, more) = (check("0.01"), check("0.02"));
    assert!(same.contains("it would make no step"), "{same}");
    assert!(
        more.contains("resumes at step") && !more.contains("no step"),
        "{more}"
    );
    let longer = short_run_on(&ckpt, "pasthours3", &["--hours", "0.02"], dir.path());
    assert!(longer.events(done).is_empty(), "{}", longer.log_text());
    let resumed = longer.events("resumed from checkpoint");
    assert_eq!(resumed.len(), 1, "{}", longer.log_text());
    assert_eq!(resumed[0]["step"], said[0]["step"], "{}", longer.log_text());
    let stopped = longer.events("controller stopped");
    assert_eq!(
        stopped[0]["steps"],
        72,
        "0.02 h of 1 s steps: {}",
        longer.log_text()
    );
}

#[test]
fn a_corrupt_checkpoint_is_set_aside_and_the_controller_starts_fresh() {
    let dir = tempfile::tempdir().unwrap();
    let ckpt = dir.path().join("ckpt");
    std::fs::create_dir_all(&ckpt).unwrap();
    std::fs::write(ckpt.join("controller.ckpt"), b"ASTRCKPT not really").unwrap();
    let p = short_run_on(&ckpt, "corrupt", &[], dir.path());
    assert_eq!(
        p.events("corrupt checkpoint set aside: fresh start").len(),
        1,
        "{}",
        p.log_text()
    );
    let aside: Vec<_> = std::fs::read_dir(&ckpt)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with("controller.ckpt.corrupt-"))
        .collect();
    assert_eq!(aside.len(), 1, "{aside:?}");
    // A fresh, valid checkpoint was written at the end.
    assert!(ckpt.join("controller.ckpt").is_file());
}

/// The files under `d`, with their bytes, by path relative to `d`, sorted.
fn files(d: &Path) -> Vec<(PathBuf, Vec<u8>)> {
    let mut v = Vec::new();
    for e in std::fs::read_dir(d).unwrap() {
        let path = e.unwrap().path();
        let name = PathBuf::from(path.file_name().unwrap());
        if path.is_dir() {
            v.extend(files(&path).into_iter().map(|(p, b)| (name.join(p), b)));
        } else {
            v.push((name, std::fs::read(&path).unwrap()));
        }
    }
    v.sort();
    v
}

/// A valid checkpoint made for other shapes (an update that changed `[sac] hidden`) cannot be
/// resumed: it is set aside whole, the head and its segments as they were, and the controller
/// starts fresh. Regression: the fresh run's checkpoints replaced the head and deleted its
/// segments, so going back to the old build lost the learning.
#[test]
fn a_checkpoint_of_other_shapes_is_set_aside_whole_and_the_controller_starts_fresh() {
    let dir = tempfile::tempdir().unwrap();
    let ckpt = dir.path().join("ckpt");
    let run = |name: &str, config: &str| -> Proc {
        let path = dir.path().join(format!("{name}.toml"));
        std::fs::write(&path, config).unwrap();
        let logs = dir.path().join(name);
        std::fs::create_dir_all(&logs).unwrap();
        short_run_on(&ckpt, name, &["--config", path.to_str().unwrap()], &logs)
    };
    run("wide", "[control]\ncheckpoint_every_steps = 10\n");
    let head = std::fs::read(ckpt.join("controller.ckpt")).unwrap();
    let segments = files(&ckpt.join("replay"));
    assert!(!segments.is_empty(), "the first run wrote no segment");

    let p = run(
        "narrow",
        "[control]\ncheckpoint_every_steps = 10\n[sac]\nhidden = [32]\n",
    );
    let refused = p.events("checkpoint does not fit this controller: fresh start");
    assert_eq!(refused.len(), 1, "{}", p.log_text());
    let moved_to = PathBuf::from(refused[0]["moved_to"].as_str().unwrap());
    assert_eq!(std::fs::read(&moved_to).unwrap(), head, "the head changed");
    let aside: Vec<PathBuf> = std::fs::read_dir(&ckpt)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| {
            p.file_name()
                .unwrap()
                .to_string_lossy()
                .starts_with("replay.corrupt-")
        })
        .collect();
    assert_eq!(aside.len(), 1, "{aside:?}");
    assert!(files(&aside[0]) == segments, "the segments changed");
    // The fresh run checkpointed beside them.
    assert_ne!(std::fs::read(ckpt.join("controller.ckpt")).unwrap(), head);
    assert!(!files(&ckpt.join("replay")).is_empty());
}

/// `--check-config` says what a start would do with the checkpoint, and changes nothing: one
/// of the same settings resumes at the step it was made, one of other shapes (`[sac] hidden`)
/// and a corrupt one would be set aside, with the reason; every file stays as it was.
#[test]
fn check_config_says_whether_the_checkpoint_would_resume_and_moves_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let ckpt = dir.path().join("ckpt");
    let config = |name: &str, text: &str| -> PathBuf {
        let path = dir.path().join(format!("{name}.toml"));
        std::fs::write(&path, text).unwrap();
        path
    };
    let wide = config("wide", "[control]\ncheckpoint_every_steps = 10\n");
    let narrow = config("narrow", "[sac]\nhidden = [32]\n");
    let p = short_run_on(
        &ckpt,
        "check",
        &["--config", wide.to_str().unwrap()],
        dir.path(),
    );
    let steps = p.events("controller stopped")[0]["steps"].as_u64().unwrap();
    let check = |config: &Path| -> String {
        let prefix = unique_prefix("check");
        let out = Command::new(bin("rl-controller"))
            .args(["--prefix", &prefix, "--plant", "sim", "--checkpoint-dir"])
            .arg(&ckpt)
            .arg("--config")
            .arg(config)
            .arg("--check-config")
            .output()
            .unwrap();
        let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
        assert!(out.status.success(), "{}\n{stdout}", out.status);
        stdout
    };
    let before = files(&ckpt);
    let same = check(&wide);
    assert!(
        same.contains(&format!("resumes at step {steps} (")),
        "{same}"
    );
    let other = check(&narrow);
    assert!(other.contains("will NOT be resumed"), "{other}");
    assert!(other.contains("does not fit"), "{other}");
    assert!(
        files(&ckpt) == before,
        "a check changed the checkpoint directory"
    );

    std::fs::write(ckpt.join("controller.ckpt"), b"ASTRCKPT not really").unwrap();
    let before = files(&ckpt);
    let corrupt = check(&wide);
    assert!(corrupt.contains("will NOT be resumed"), "{corrupt}");
    assert!(corrupt.contains("corrupt"), "{corrupt}");
    assert!(
        files(&ckpt) == before,
        "a check moved the corrupt checkpoint"
    );
}

/// With a modelled latency at full speed, each α applies exactly at the first step at or after
/// `asked_at + latency`, and two runs with the same seed apply the same α at the same times.
#[test]
fn supervised_alpha_applies_at_the_modelled_mission_time_reproducibly() {
    let run = || {
        let dir = tempfile::tempdir().unwrap();
        let prefix = unique_prefix("latency");
        let mut sup = Proc::start(
            "llm-supervisor",
            &[
                "--prefix",
                &prefix,
                "--backend",
                "mock",
                "--window-min",
                "5",
                "--mock-script",
                "increase:0.5,moderate:0.3,decrease:0.1",
            ],
            dir.path(),
        );
        sup.wait_for("supervisor started", 1, PATIENCE);
        let mut ctl = Proc::start(
            "rl-controller",
            &[
                "--prefix",
                &prefix,
                "--plant",
                "sim",
                "--scenario",
                "ground",
                "--mode",
                "supervised",
                "--speed",
                "max",
                "--hours",
                "0.5",
                "--seed",
                "3",
                "--latency",
                "fixed:60",
                "--window-min",
                "5",
            ],
            dir.path(),
        );
        assert!(ctl.wait_exit(PATIENCE).success(), "{}", ctl.log_text());
        sup.stop();
        let applied: Vec<(u64, f64, f64, f64)> = ctl
            .events("alpha applied")
            .iter()
            .map(|r| {
                (
                    r["window"].as_u64().unwrap(),
                    r["alpha"].as_f64().unwrap(),
                    r["asked_at_s"].as_f64().unwrap(),
                    r["applied_at_s"].as_f64().unwrap(),
                )
            })
            .collect();
        (
            applied,
            ctl.events("controller stopped")[0]["violations"].clone(),
        )
    };
    let (a, violations_a) = run();
    assert!(a.len() >= 3, "only {} decisions applied: {a:?}", a.len());
    for (window, _, asked, applied) in &a {
        let end = (*window + 1) as f64 * 300.0;
        // The supervisor asks when it sees the window closed: at its end, or the next step.
        assert!(
            *asked >= end && *asked <= end + 1.0,
            "window {window} asked at {asked}"
        );
        assert!(
            *applied >= asked + 60.0 && *applied < asked + 61.0,
            "window {window}: applied at {applied}"
        );
    }
    let (b, violations_b) = run();
    assert_eq!(a, b, "two runs with the same seed differ");
    assert_eq!(violations_a, violations_b);
}

/// Text logs into a pipe or a file (the launcher's per-child logs, journald) carry no ANSI
/// escape codes; `NO_COLOR` is honoured too.
#[test]
fn text_logs_into_a_pipe_have_no_colour_codes() {
    for no_color in [false, true] {
        let prefix = unique_prefix("ansi");
        let mut cmd = Command::new(bin("rl-controller"));
        let run = format!("--plant sim --scenario iss --speed max --hours 0.005 --prefix {prefix}");
        cmd.args(run.split(' ')).args(["--log-format", "text"]);
        if no_color {
            cmd.env("NO_COLOR", "1");
        }
        let out = cmd.output().unwrap();
        assert!(out.status.success());
        let text = String::from_utf8_lossy(&out.stderr);
        assert!(text.contains("controller started"), "{text}");
        assert!(
            !text.contains('\u{1b}'),
            "escape codes in piped logs:\n{text}"
        );
    }
}

/// A lever beyond α through the real processes: the mock supervisor moves the reward's safety
/// weight; the controller refuses a value out of bounds and a lever it keeps closed (the target
/// cost rate without `sac-lagrangian`), applies the move in bounds, and records each in
/// `alpha.csv` with its lever.
#[test]
fn a_supervisor_moves_the_safety_weight_and_the_controller_checks_each_move() {
    let dir = tempfile::tempdir().unwrap();
    let prefix = unique_prefix("lever");
    let record = dir.path().join("record");
    let mut sup = Proc::start(
        "llm-supervisor",
        &[
            "--prefix",
            &prefix,
            "--backend",
            "mock",
            "--lever",
            "safety-weight",
            "--window-min",
            "5",
            "--mock-script",
            "raise_safety_weight:1.5,raise_cost_target:0.05,raise_safety_weight:0.7",
        ],
        dir.path(),
    );
    sup.wait_for("supervisor started", 1, PATIENCE);
    let mut ctl = Proc::start(
        "rl-controller",
        &[
            "--prefix",
            &prefix,
            "--plant",
            "sim",
            "--scenario",
            "ground",
            "--mode",
            "supervised",
            "--speed",
            "max",
            "--hours",
            "0.7",
            "--seed",
            "3",
            "--latency",
            "fixed:30",
            "--window-min",
            "5",
            "--record",
            record.to_str().unwrap(),
        ],
        dir.path(),
    );
    assert!(ctl.wait_exit(PATIENCE).success(), "{}", ctl.log_text());
    sup.stop();
    let causes: Vec<String> = ctl
        .events("alpha rejected")
        .iter()
        .map(|r| r["cause"].as_str().unwrap_or("?").to_owned())
        .collect();
    assert_eq!(
        &causes[..2],
        ["out_of_bounds", "lever_unavailable"],
        "{}",
        ctl.log_text()
    );
    let applied = ctl.events("lever applied");
    assert!(!applied.is_empty(), "{}", ctl.log_text());
    assert_eq!(applied[0]["lever"], "safety-weight");
    assert_eq!(applied[0]["value"].as_f64(), Some(0.7));
    assert!(ctl.events("alpha applied").is_empty(), "α was not moved");
    let alpha_csv = std::fs::read_to_string(record.join("alpha.csv")).unwrap();
    let rows: Vec<&str> = alpha_csv.lines().collect();
    assert!(
        rows[0].ends_with(",lever,value")
            && rows[1].contains("rejected:out_of_bounds,safety-weight,")
            && rows[2].contains("rejected:lever_unavailable,cost-target,")
            && rows[3].contains(",applied,safety-weight,0.7"),
        "{alpha_csv}"
    );
}

/// What the fault server on the loopback does with each connection.
#[derive(Clone, Copy, Debug)]
enum ServerFault {
    /// Nothing listens on the port: the connection is refused.
    Refuses,
    /// Accepts the connection and never answers.
    Hangs,
    /// Answers HTTP 200 with a body that is not JSON.
    Malformed,
}

/// A fault server for `fault` on a free loopback port; its base URL. The listener (and every
/// connection it accepted) lives as long as the returned guard.
fn fault_server(fault: ServerFault) -> (String, std::thread::JoinHandle<()>) {
    use std::io::{Read, Write};
    let listener = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let url = format!("http://{}", listener.local_addr().unwrap());
    if let ServerFault::Refuses = fault {
        drop(listener);
        return (url, std::thread::spawn(|| {}));
    }
    let handle = std::thread::spawn(move || {
        let mut held = Vec::new();
        for conn in listener.incoming().take(16) {
            let Ok(mut c) = conn else { break };
            let mut buf = [0u8; 65536];
            let _ = c.read(&mut buf);
            if let ServerFault::Malformed = fault {
                let body = b"{\"choices\": [ this is not json";
                let head = format!(
                    "HTTP/1.1 200 OK\r\ncontent-type: application/json\r\ncontent-length: {}\r\nconnection: close\r\n\r\n",
                    body.len()
                );
                let _ = c.write_all(head.as_bytes());
                let _ = c.write_all(body);
            }
            held.push(c);
        }
    });
    (url, handle)
}

/// The openai backend against a server that refuses, hangs or answers malformed JSON: each
/// window is a failed decision with an error that says which, the supervisor keeps running, and
/// the controller runs its mission to the end with no decision applied.
#[test]
fn the_openai_backend_survives_a_server_that_refuses_hangs_or_answers_garbage() {
    for (fault, says) in [
        (ServerFault::Refuses, "cannot reach"),
        (ServerFault::Hangs, "within 1 s"),
        (ServerFault::Malformed, "not a chat completion"),
    ] {
        let (url, _server) = fault_server(fault);
        let dir = tempfile::tempdir().unwrap();
        // At full speed the controller waits (bounded) for a closed window's decision: 2 s here.
        let (mut sup, ctl) = openai_mission(dir.path(), &url, ("1", "2.0"), &[]);
        let failed = sup.events("no decision for this window");
        assert!(!failed.is_empty(), "{fault:?}: {}", sup.log_text());
        for f in &failed {
            let e = f["error"].as_str().unwrap_or_default();
            assert!(e.contains(says), "{fault:?}: {e}");
        }
        assert!(ctl.events("alpha applied").is_empty(), "{fault:?}");
        // Said once at start, where the server does not answer at all.
        let warned =
            sup.events("openai server not reachable at start: decisions fail until it answers");
        assert_eq!(
            warned.len(),
            usize::from(!matches!(fault, ServerFault::Malformed)),
            "{fault:?}: {}",
            sup.log_text()
        );
        let stopped = sup.stop().unwrap();
        assert!(
            stopped.success(),
            "{fault:?}: the supervisor ran on: {}",
            sup.log_text()
        );
    }
}
