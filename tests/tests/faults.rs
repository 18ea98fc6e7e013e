//! Fault injection on `astrea run`: the real launcher supervising the real controller (simulated
//! ISS plant, short episodes, faster than real time) and the mock supervisor, under a unique
//! iceoryx2 prefix per test. The tests kill, stop and break the children and assert on counts and
//! orderings in the logs, never on how fast anything happened.
//!
//! The tests run one at a time (a lock): each runs a learning controller, and CI has 2 cores.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::os::unix::fs::PermissionsExt;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Mutex;
use std::time::Duration;

use astrea_e2e::launch::{PATIENCE, Run, Twin, kill9, ts, u64_of};
use astrea_e2e::{bin, bin_dir, events_in, pid_exists, wait_until};
use nix::sys::signal::Signal;

static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());

/// kill -9 the supervisor three times while a window fills, then once while it infers: the
/// controller runs on (one incarnation, episodes keep ending), the window open during the kills
/// is decided with every summary published while the supervisor was down, no window is decided
/// twice, and decisions resume after the kill during inference.
#[test]
#[expect(
    clippy::too_many_lines,
    reason = "one end-to-end scenario, read top to bottom as the steps it checks"
)]
fn supervisor_killed_repeatedly_controller_unaffected_summaries_recovered_decisions_resume() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let mut run = Run::start(
        "sup-kill",
        // 8-minute windows: 12 s of wall time at 40×; 1.5 s per decision: killable while
        // inferring.
        "backend = \"mock\"\nwindow_min = 8.0\nextra_args = [\"--mock-delay-ms\", \"1500\"]\n",
        "initial_delay_s = 1.5\nmultiplier = 1.0\nintensity = 20\n",
    );
    let sup = "llm-supervisor";
    let sup_log = run.log(sup);
    run.wait_child(sup, "supervisor started", 1);
    run.wait_child("rl-controller", "episode ended", 1);

    // Phase A: three kills inside window 0, each followed by 1.5 s of restart delay.
    for k in 1..=3 {
        kill9(run.pid(sup));
        run.wait_about("child started", sup, k + 1);
        run.wait_child(sup, "supervisor started", k + 1);
    }
    let last_a_pid = run.pid(sup);

    // Window 0 is decided by the incarnation started after the last kill.
    let closed = run.wait_child(sup, "window closed, asking the model", 1);
    let close0 = closed
        .iter()
        .find(|r| r["window"] == 0)
        .expect("window 0 was asked (the kills all happened inside it)")
        .clone();
    let decided0 = run
        .wait_child(sup, "decision published", 1)
        .into_iter()
        .find(|r| r["window"] == 0)
        .expect("window 0 decided");
    assert_eq!(run.pid(sup), last_a_pid, "no restart during phase B");
    // Every episode that ended clearly before window 0 closed (1 s of wall time, 40 s of mission
    // time, before) is in the window's statistics, those of the down times included; none
    // after its close.
    let episodes = events_in(&run.log("rl-controller"), "episode ended");
    let at_close = ts(&close0);
    let surely_in = episodes.iter().filter(|e| ts(e) < at_close - 1.0).count() as u64;
    let at_most = episodes.iter().filter(|e| ts(e) <= at_close).count() as u64;
    let counted = u64_of(&decided0, "episodes");
    assert!(
        surely_in <= counted && counted <= at_most,
        "window 0 counted {counted} episodes; the controller ended {surely_in}..={at_most} in it"
    );
    assert!(
        surely_in >= 3,
        "too few episodes to mean anything: {surely_in}"
    );

    // Phase C: kill while inferring the next window: the restarted supervisor decides that
    // window (it closed within the freshness bound, half a window, before the restart), and
    // decisions go on after it.
    let asked = wait_until(PATIENCE, "window 1 asked", || {
        events_in(&sup_log, "window closed, asking the model")
            .into_iter()
            .find(|r| u64_of(r, "window") >= 1)
    });
    let inferring = u64_of(&asked, "window");
    kill9(run.pid(sup));
    run.wait_about("child started", sup, 5);
    wait_until(
        PATIENCE,
        "the killed window's decision after the restart",
        || {
            events_in(&sup_log, "decision published")
                .into_iter()
                .find(|r| u64_of(r, "window") == inferring)
        },
    );
    wait_until(PATIENCE, "a decision after that one", || {
        events_in(&sup_log, "decision published")
            .into_iter()
            .find(|r| u64_of(r, "window") > inferring)
    });

    let status = run.stop();
    assert!(status.success(), "{status}\n{}", run.launcher.log_text());

    // No window decided twice across the five incarnations, and none lost: the one killed
    // while inferring was decided by the next incarnation, and the controller applied it.
    let windows: Vec<u64> = events_in(&sup_log, "decision published")
        .iter()
        .map(|r| u64_of(r, "window"))
        .collect();
    assert!(
        windows.windows(2).all(|w| w[0] < w[1]),
        "decided twice or out of order: {windows:?}"
    );
    assert!(windows.contains(&inferring), "{windows:?}");
    let applied: Vec<u64> = events_in(&run.log("rl-controller"), "alpha applied")
        .iter()
        .map(|r| u64_of(r, "window"))
        .collect();
    assert!(applied.contains(&inferring), "applied {applied:?}");

    // The controller: one incarnation throughout, and it went on ending episodes while no
    // supervisor ran (between each death and the next start). Its deadline overruns are not
    // asserted: on a loaded 2-core CI machine they depend on the neighbours, not on the kills.
    assert_eq!(run.about("child started", "rl-controller").len(), 1);
    let exited = run.about("child exited", sup);
    let started = run.about("child started", sup);
    let episodes = events_in(&run.log("rl-controller"), "episode ended");
    let while_down = exited
        .iter()
        .zip(&started[1..])
        .map(|(e, s)| {
            episodes
                .iter()
                .filter(|x| ts(e) < ts(x) && ts(x) < ts(s))
                .count()
        })
        .sum::<usize>();
    assert!(
        while_down >= 1,
        "no episode ended while the supervisor was down"
    );
    let report = run.controller_report();
    assert!(u64_of(&report, "steps") > 0);
    eprintln!(
        "controller: {} steps, {} deadline overruns, {while_down} episodes while the supervisor was down",
        report["steps"], report["deadline_overruns"]
    );
    assert_eq!(run.about("heartbeat lost", sup).len(), 0);
    assert_eq!(run.about("child exited", sup).len(), 4);
}

/// kill -9 the controller: the launcher reaps and restarts it, it resumes from its last
/// periodic checkpoint, and mission time goes on from there.
#[test]
fn controller_killed_is_restarted_and_resumes_from_its_checkpoint() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let mut run = Run::start(
        "ctl-kill",
        "backend = \"mock\"\nwindow_min = 2.0\n",
        "initial_delay_s = 0.2\n",
    );
    let ctl = "rl-controller";
    run.wait_child(ctl, "checkpoint written", 2);
    let first = run.pid(ctl);
    kill9(first);
    run.wait_about("child started", ctl, 2);
    let resumed = run.wait_child(ctl, "resumed from checkpoint", 1);
    let step = u64_of(&resumed[0], "step");
    // The checkpoint it resumed from is one the first incarnation wrote.
    let written: Vec<u64> = events_in(&run.log(ctl), "checkpoint written")
        .iter()
        .map(|r| u64_of(r, "step"))
        .collect();
    assert!(
        written.contains(&step),
        "resumed at {step}, written {written:?}"
    );
    assert!(step >= 100, "resumed at {step}");
    let started = run.wait_child(ctl, "controller started", 2);
    assert_eq!(u64_of(&started[1], "step"), step);
    let episodes = run.episodes();
    wait_until(PATIENCE, "an episode after the restart", || {
        (run.episodes() > episodes).then_some(())
    });

    let exited = run.about("child exited", ctl);
    assert_eq!(exited.len(), 1);
    assert_eq!(exited[0]["signal"], 9);
    assert_eq!(u64_of(&exited[0], "pid") as u32, first);
    assert!(!pid_exists(first), "the killed controller was not reaped");
    // Simulated plant: no fail-safe writes.
    assert!(run.launcher.events("failsafe applied").is_empty());

    let status = run.stop();
    assert!(status.success(), "{status}\n{}", run.launcher.log_text());
    let report = run.controller_report();
    assert!(u64_of(&report, "steps") > step, "{report}");
    assert!(
        report["mission_time_s"].as_f64().unwrap() > step as f64,
        "{report}"
    );
}

/// SIGSTOP the supervisor: its heartbeat stops, the launcher treats it as dead (SIGKILL, reap)
/// and starts a new one; the controller is untouched.
#[test]
fn a_stopped_supervisor_is_detected_by_its_heartbeat_and_replaced() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let mut run = Run::start(
        "sup-stop",
        "backend = \"mock\"\nwindow_min = 2.0\nheartbeat_timeout_s = 1.0\n",
        "initial_delay_s = 0.2\n",
    );
    let sup = "llm-supervisor";
    run.wait_child(sup, "supervisor started", 1);
    run.wait_child("rl-controller", "episode ended", 1);
    let stopped = run.pid(sup);
    nix::sys::signal::kill(nix::unistd::Pid::from_raw(stopped as i32), Signal::SIGSTOP).unwrap();
    let lost = run.wait_about("heartbeat lost", sup, 1);
    assert_eq!(u64_of(&lost[0], "pid") as u32, stopped);
    run.wait_about("child started", sup, 2);
    run.wait_child(sup, "supervisor started", 2);
    let exited = run.about("child exited", sup);
    assert_eq!(exited[0]["signal"], 9, "{}", exited[0]);
    assert!(
        !pid_exists(stopped),
        "the stopped supervisor was not killed and reaped"
    );
    // Ordering: lost → exited → started again.
    let started = run.about("child started", sup);
    assert!(ts(&lost[0]) <= ts(&exited[0]) && ts(&exited[0]) <= ts(&started[1]));
    assert_eq!(run.about("child started", "rl-controller").len(), 1);
    assert!(run.about("heartbeat lost", "rl-controller").is_empty());
    assert!(run.stop().success());
}

/// SIGSTOP the supervisor while its backend is still loading (a mock whose start-up takes ten
/// minutes stands in for a model and its cached prompt prefix): it beats `Starting` while it
/// loads, so the launcher notices the silence by the heartbeat timeout (1 s), not the start-up
/// timeout (600 s, longer than this test waits), kills and replaces it; SIGTERM then stops the
/// replacement, still loading, cleanly.
/// Regression: the replacement supervisor, still loading, must stop on the launcher's SIGTERM.
/// It used to miss it (3 of 10 runs) when the SIGCONT sent after it overwrote iceoryx2's one
/// signal slot; now SIGCONT goes first and the children keep a sticky termination flag.
#[test]
fn a_supervisor_stopped_while_loading_is_detected_by_its_heartbeat() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let mut run = Run::start(
        "sup-stop-loading",
        "backend = \"mock\"\nwindow_min = 2.0\nheartbeat_timeout_s = 1.0\n\
         startup_timeout_s = 600.0\nextra_args = [\"--mock-load-ms\", \"600000\"]\n",
        "initial_delay_s = 0.2\n",
    );
    let sup = "llm-supervisor";
    run.wait_child(sup, "backend loading", 1);
    // Loading for several heartbeat timeouts is alive, not silence.
    std::thread::sleep(Duration::from_secs(3));
    assert!(run.about("heartbeat lost", sup).is_empty());
    assert_eq!(run.about("child started", sup).len(), 1);
    let loading = run.pid(sup);
    nix::sys::signal::kill(nix::unistd::Pid::from_raw(loading as i32), Signal::SIGSTOP).unwrap();
    let lost = run.wait_about("heartbeat lost", sup, 1);
    assert_eq!(u64_of(&lost[0], "pid") as u32, loading);
    assert_eq!(lost[0]["never_beat"], false, "{}", lost[0]);
    run.wait_about("child started", sup, 2);
    run.wait_child(sup, "backend loading", 2);
    let exited = run.about("child exited", sup);
    assert_eq!(exited[0]["signal"], 9, "{}", exited[0]);
    assert!(
        !pid_exists(loading),
        "the stopped supervisor was not killed and reaped"
    );
    assert!(events_in(&run.log(sup), "supervisor started").is_empty());
    assert_eq!(run.about("child started", "rl-controller").len(), 1);
    assert!(run.stop().success(), "{}", run.launcher.log_text());
    // The replacement, still loading, stopped on SIGTERM, not killed after the grace time.
    let stopped = run.about("child stopped", sup);
    assert_eq!(stopped.len(), 1, "{stopped:?}");
    assert_eq!(stopped[0]["killed"], false, "{}", stopped[0]);
    assert!(
        events_in(
            &run.log(sup),
            "supervisor stopped while its backend was loading"
        )
        .len()
            == 1
    );
}

/// SIGTERM reaches the controller whether it runs or is stopped (SIGSTOP) when the launcher
/// stops: it writes its final checkpoint at its last step and exits on its own, never SIGKILLed
/// (a lost SIGTERM would lose the learning since the last periodic checkpoint).
#[test]
fn the_controller_stops_on_sigterm_with_its_checkpoint_whether_running_or_stopped() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    for stopped in [false, true] {
        let mut run = Run::start(
            if stopped {
                "ctl-term-stopped"
            } else {
                "ctl-term-running"
            },
            "backend = \"mock\"\nwindow_min = 2.0\n",
            "initial_delay_s = 0.2\n",
        );
        let ctl = "rl-controller";
        run.wait_child(ctl, "checkpoint written", 1);
        if stopped {
            let pid = run.pid(ctl);
            nix::sys::signal::kill(nix::unistd::Pid::from_raw(pid as i32), Signal::SIGSTOP)
                .unwrap();
            std::thread::sleep(Duration::from_millis(300));
        }
        assert!(run.stop().success(), "{}", run.launcher.log_text());
        let done = run.about("child stopped", ctl);
        assert_eq!(done.len(), 1, "stopped {stopped}: {done:?}");
        assert_eq!(done[0]["killed"], false, "stopped {stopped}: {}", done[0]);
        let report = run.controller_report();
        let last = events_in(&run.log(ctl), "checkpoint written");
        assert_eq!(
            last.last().map(|r| u64_of(r, "step")),
            Some(u64_of(&report, "steps")),
            "stopped {stopped}: the final checkpoint is at the last step"
        );
        assert_eq!(events_in(&run.log(ctl), "controller stopped").len(), 1);
    }
}

/// Under systemd (`Type=notify`, `WatchdogSec=`): the launcher says READY=1 once both children
/// beat `running`, pings WATCHDOG=1 at half the interval while it supervises, and STOPPING=1
/// when it stops; the children never see the socket. The socket is the test's own.
#[test]
fn the_launcher_speaks_sd_notify_ready_watchdog_stopping() {
    use std::os::unix::net::UnixDatagram;
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let sock_dir = tempfile::tempdir().unwrap();
    let sock_path = sock_dir.path().join("notify.sock");
    let sock = UnixDatagram::bind(&sock_path).unwrap();
    sock.set_read_timeout(Some(Duration::from_millis(200)))
        .unwrap();
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path().display();
    std::fs::write(dir.path().join("plant.toml"), "[episode]\nstep_cap = 15\n").unwrap();
    let file = format!("plant_config = \"{d}/plant.toml\"\n");
    // A watchdog of 1 s: pings every 0.5 s.
    let launched = std::time::Instant::now();
    let mut run = Run::start_in(
        dir,
        "notify",
        "cpus = \"any\"\n",
        &file,
        "backend = \"mock\"\nwindow_min = 2.0\n",
        "initial_delay_s = 0.2\n",
        &[
            ("NOTIFY_SOCKET", sock_path.to_str().unwrap()),
            ("WATCHDOG_USEC", "1000000"),
        ],
    );
    let mut got: Vec<(std::time::Instant, String)> = Vec::new();
    let mut buf = [0u8; 256];
    let mut receive = |got: &mut Vec<(std::time::Instant, String)>| {
        if let Ok(n) = sock.recv(&mut buf) {
            let text = String::from_utf8_lossy(&buf[..n]).trim().to_owned();
            got.push((std::time::Instant::now(), text));
        }
    };
    wait_until(PATIENCE, "READY=1", || {
        receive(&mut got);
        got.iter().any(|(_, m)| m == "READY=1").then_some(())
    });
    // By then both children run, without the launcher's notification variables.
    for child in ["rl-controller", "llm-supervisor"] {
        let environ = std::fs::read(format!("/proc/{}/environ", run.pid(child))).unwrap();
        let environ = String::from_utf8_lossy(&environ);
        assert!(environ.contains("PATH="), "{child}: environment not read");
        assert!(
            !environ.contains("NOTIFY_SOCKET"),
            "{child} inherited NOTIFY_SOCKET"
        );
        assert!(
            !environ.contains("WATCHDOG_USEC"),
            "{child} inherited WATCHDOG_USEC"
        );
    }
    let ready_at = got
        .iter()
        .find(|(_, m)| m == "READY=1")
        .map(|(t, _)| *t)
        .unwrap();
    wait_until(PATIENCE, "4 watchdog pings after READY", || {
        receive(&mut got);
        (got.iter()
            .filter(|(t, m)| m == "WATCHDOG=1" && *t > ready_at)
            .count()
            >= 4)
            .then_some(())
    });
    assert!(run.stop().success(), "{}", run.launcher.log_text());
    for _ in 0..10 {
        receive(&mut got);
    }
    let messages: Vec<&str> = got.iter().map(|(_, m)| m.as_str()).collect();
    assert_eq!(
        messages.iter().filter(|m| **m == "READY=1").count(),
        1,
        "{messages:?}"
    );
    assert!(messages.contains(&"STOPPING=1"), "{messages:?}");
    // Pings at half the interval (0.5 s), not every 20 ms tick: however late they were
    // received, no more can have been sent while the launcher ran than its run time allows.
    let ran_s = launched.elapsed().as_secs_f64();
    let pings = messages.iter().filter(|m| **m == "WATCHDOG=1").count();
    assert!(
        pings as f64 <= ran_s / 0.5 + 1.0,
        "{pings} pings in {ran_s:.1} s: more often than every 0.5 s"
    );
}

/// The flight path end to end without hardware: the sysfs twin (the simulated ISS plant behind
/// a sysfs tree, `astrea plant --twin`) driven by the real `astrea run` with `plant = "sysfs"`:
/// the controller acts through the twin's files; kill -9 of the supervisor leaves them to the
/// controller (no fail-safe); kill -9 of the controller puts them in the safe state before the
/// restart (asserted on the files), and the restarted controller resumes.
#[test]
fn the_flight_path_drives_the_sysfs_twin_and_the_failsafe_writes_its_files() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let dir = tempfile::tempdir().unwrap();
    let twin = Twin::start(dir.path());
    let mut run = twin.run(dir, "twin");
    let ctl = "rl-controller";
    let sup = "llm-supervisor";
    run.wait_child(ctl, "checkpoint written", 2);
    // The controller acts through the files.
    twin.assert_written();

    // kill -9 of the supervisor: restarted, no fail-safe, the controller runs on.
    let first_ctl = run.pid(ctl);
    kill9(run.pid(sup));
    run.wait_about("child started", sup, 2);
    let checkpoints = events_in(&run.log(ctl), "checkpoint written").len();
    wait_until(PATIENCE, "the controller going on", || {
        (events_in(&run.log(ctl), "checkpoint written").len() > checkpoints).then_some(())
    });
    assert!(
        run.launcher.events("failsafe applied").is_empty(),
        "{}\n{}",
        run.launcher.log_text(),
        std::fs::read_to_string(run.log(ctl)).unwrap_or_default()
    );
    assert_eq!(run.pid(ctl), first_ctl);

    // kill -9 of the controller: the fail-safe state is in the twin's files before the restart
    // (8 s later, time enough to read them on a loaded machine).
    twin.kill_controller_into_safe_state(&mut run);
    run.wait_child(ctl, "resumed from checkpoint", 1);
    assert!(run.stop().success(), "{}", run.launcher.log_text());
    drop(twin);
}

/// The flight path's two hardware faults through the sysfs twin, with the real `astrea run`: a
/// `scaling_max_freq` that can no longer be written, then a thermal zone that vanishes. Each
/// time the controller stops with an error naming the file, and the launcher's fail-safe
/// leaves the twin's files in the safe state before the restart (the core whose cap cannot be
/// written offline, every other one online at its lowest frequency).
#[test]
fn an_unwritable_cap_or_a_vanished_zone_in_the_twin_stops_the_controller_in_the_safe_state() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let dir = tempfile::tempdir().unwrap();
    let twin = Twin::start(dir.path());
    let zones = twin.root.join("sys/class/thermal");
    let cpu = |n: usize, f: &str| twin.cpu(n, f);
    let lowest = cpu(1, "cpufreq/cpuinfo_min_freq");
    let mut run = twin.run(dir, "twin-faults");
    let ctl = "rl-controller";
    run.wait_child(ctl, "checkpoint written", 2);
    let safe_files = |offline: &[usize]| {
        for c in 1..16 {
            if offline.contains(&c) {
                assert_eq!(cpu(c, "online"), "0", "cpu{c}");
            } else {
                assert_eq!(cpu(c, "online"), "1", "cpu{c}");
                assert_eq!(cpu(c, "cpufreq/scaling_max_freq"), lowest, "cpu{c}");
            }
        }
    };

    // 1. cpu5's cap is no longer writable (mode bits: the backend refuses it, even as root).
    let cap = twin.cpu_file(5, "cpufreq/scaling_max_freq");
    std::fs::set_permissions(&cap, std::fs::Permissions::from_mode(0o444)).unwrap();
    let applied = wait_until(PATIENCE, "the fail-safe after the cap", || {
        let a = run.launcher.events("failsafe applied");
        (!a.is_empty()).then_some(a)
    });
    let exited = run.about("child exited", ctl);
    assert_eq!(exited.len(), 1, "{exited:?}");
    assert_eq!(exited[0]["code"], 1, "{}", exited[0]);
    let log = std::fs::read_to_string(run.log(ctl)).unwrap();
    assert!(
        log.contains("cpu5/cpufreq/scaling_max_freq: not writable"),
        "the controller's error does not name the file:\n{log}"
    );
    assert_eq!(
        run.about("child started", ctl).len(),
        1,
        "restarted before the check"
    );
    safe_files(&[5]);
    assert!(applied[0]["errors"].as_u64().is_some(), "{}", applied[0]);

    // 2. The cap writable again, the controller restarted; then thermal zone 3 vanishes.
    std::fs::set_permissions(&cap, std::fs::Permissions::from_mode(0o644)).unwrap();
    run.wait_about("child started", ctl, 2);
    run.wait_child(ctl, "controller started", 2);
    std::fs::remove_dir_all(zones.join("thermal_zone3")).unwrap();
    wait_until(PATIENCE, "the fail-safe after the zone", || {
        (run.launcher.events("failsafe applied").len() >= 2).then_some(())
    });
    let log = std::fs::read_to_string(run.log(ctl)).unwrap();
    assert!(
        log.contains("thermal_zone3/temp"),
        "the controller's error does not name the zone:\n{log}"
    );
    assert_eq!(run.about("child exited", ctl).len(), 2);
    assert_eq!(
        run.about("child started", ctl).len(),
        2,
        "restarted before the check"
    );
    safe_files(&[]);
    run.stop();
    drop(twin);
}

/// A supervisor that exits at once with code 3 (its model cannot be loaded): the restarts wait
/// the model-unavailable delay, then the intensity cap slows them down; never sooner than
/// scheduled; the controller is unaffected.
#[test]
fn a_supervisor_without_a_model_backs_off_and_the_controller_runs_on() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let dir = tempfile::tempdir().unwrap();
    // Exists and starts with the GGUF magic (the checks before the start pass, the
    // supervisor's own included) but is no model: llama.cpp refuses it, exit code 3.
    let model = dir.path().join("broken.gguf");
    std::fs::write(&model, b"GGUF but not a model").unwrap();
    let mut run = Run::start(
        "sup-nomodel",
        &format!(
            "backend = \"llama\"\nmodel = \"{}\"\nwindow_min = 2.0\n",
            model.display()
        ),
        "initial_delay_s = 0.1\nmultiplier = 2.0\nmax_delay_s = 0.4\nintensity = 3\n\
         period_s = 60.0\nslow_delay_s = 2.0\nmodel_unavailable_delay_s = 0.8\n",
    );
    let sup = "llm-supervisor";
    run.wait_about("child exited", sup, 5);
    let episodes = run.episodes();
    wait_until(PATIENCE, "an episode while the supervisor is down", || {
        (run.episodes() > episodes).then_some(())
    });
    assert!(run.stop().success());

    let exited = run.about("child exited", sup);
    let scheduled = run.about("restart scheduled", sup);
    let started = run.about("child started", sup);
    for e in &exited {
        assert_eq!(e["code"], 3, "{e}");
    }
    let reasons: Vec<&str> = scheduled
        .iter()
        .map(|r| r["reason"].as_str().unwrap())
        .collect();
    assert_eq!(
        &reasons[..5],
        [
            "model unavailable",
            "model unavailable",
            "model unavailable",
            "intensity cap",
            "intensity cap"
        ],
        "{reasons:?}"
    );
    // Each restart came no sooner than its delay after the death before it.
    for (i, s) in scheduled.iter().enumerate() {
        let Some(next) = started.get(i + 1) else {
            break;
        };
        let delay = s["delay_s"].as_f64().unwrap();
        let gap = ts(next) - ts(&exited[i]);
        assert!(
            gap + 0.05 >= delay,
            "restart {i}: {gap:.3} s after death, delay {delay}"
        );
    }
    assert!(started.len() <= exited.len() + 1);
    assert_eq!(run.about("child started", "rl-controller").len(), 1);
    assert!(run.about("child exited", "rl-controller").is_empty());
}

/// SIGTERM to the launcher: both children are stopped (the controller writes its checkpoint),
/// reaped, and no iceoryx2 service of the prefix is left behind. The children ran where they
/// were pinned.
#[test]
fn sigterm_stops_every_child_and_leaves_no_shared_memory() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let mut run = Run::start_with(
        "sigterm",
        "cpus = [0]\n",
        "backend = \"mock\"\nwindow_min = 1.0\n",
        "",
    );
    run.wait_child("llm-supervisor", "supervisor started", 1);
    run.wait_child("rl-controller", "episode ended", 1);
    let pids = [run.pid("rl-controller"), run.pid("llm-supervisor")];
    assert_eq!(run.about("child started", "rl-controller")[0]["cpus"], "0");
    let status = run.stop();
    assert_eq!(status.code(), Some(0), "{}", run.launcher.log_text());
    for pid in pids {
        assert!(!pid_exists(pid), "child {pid} still exists");
    }
    let stopped = run.launcher.events("child stopped");
    assert_eq!(stopped.len(), 2);
    for s in &stopped {
        assert_eq!(s["killed"], false, "{s}");
    }
    assert_eq!(
        events_in(&run.log("rl-controller"), "controller stopped").len(),
        1
    );
    assert_eq!(
        events_in(&run.log("llm-supervisor"), "supervisor stopped").len(),
        1
    );
    let leftovers = services_of(&run.prefix);
    assert!(
        leftovers.is_empty(),
        "iceoryx2 services left: {leftovers:?}"
    );
}

/// The controller dies on the sysfs plant (here: SIGKILL while it drives a fake tree; a tree
/// that lacks a file it needs is refused by the checks before any start): before the restart
/// the launcher puts the managed cores online at their lowest frequency.
#[test]
fn a_dead_sysfs_controller_gets_the_failsafe_state_before_its_restart() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let dir = tempfile::tempdir().unwrap();
    let fake = dir.path().join("fake");
    let cpu1 = fake.join("sys/devices/system/cpu/cpu1");
    std::fs::create_dir_all(cpu1.join("cpufreq")).unwrap();
    std::fs::write(cpu1.join("online"), "0\n").unwrap();
    std::fs::write(cpu1.join("cpufreq/scaling_max_freq"), "2000000\n").unwrap();
    std::fs::write(
        cpu1.join("cpufreq/scaling_available_frequencies"),
        "2000000 1500000 1000000\n",
    )
    .unwrap();
    let zone = fake.join("sys/class/thermal/thermal_zone0");
    std::fs::create_dir_all(&zone).unwrap();
    std::fs::write(zone.join("temp"), "50000\n").unwrap();
    // The controller itself is pointed at the fake tree too: it must never touch this machine.
    let controller_file = format!(
        "[sysfs]\nroot = \"{}\"\nmanaged_cpus = [1]\nthermal_zones = [0]\n",
        fake.display()
    );
    let failsafe = format!(
        "[failsafe]\nsysfs_root = \"{}\"\nmanaged_cpus = [1]\n",
        fake.display()
    );
    let mut run = Run::start_in(
        dir,
        "failsafe",
        "plant = \"sysfs\"\ncpus = \"any\"\n",
        &controller_file,
        "enabled = false\n",
        &format!("initial_delay_s = 0.2\n{failsafe}"),
        &[],
    );
    let ctl = "rl-controller";
    run.wait_child(ctl, "controller started", 1);
    kill9(run.pid(ctl));
    run.wait_about("child started", ctl, 2);
    let applied = run.launcher.events("failsafe applied");
    assert!(!applied.is_empty(), "{}", run.launcher.log_text());
    assert_eq!(applied[0]["errors"], 0, "{}", applied[0]);
    assert!(
        applied[0]["set"]
            .as_str()
            .is_some_and(|s| s.contains("capped at 1000000 kHz")),
        "{}",
        applied[0]
    );
    assert_eq!(
        std::fs::read_to_string(cpu1.join("cpufreq/scaling_max_freq"))
            .unwrap()
            .trim(),
        "1000000"
    );
    assert_eq!(
        std::fs::read_to_string(cpu1.join("online")).unwrap().trim(),
        "1"
    );
    // Order: the death, the fail-safe state, then the restart.
    let exited = run.about("child exited", ctl);
    let scheduled = run.about("restart scheduled", ctl);
    let started = run.about("child started", ctl);
    assert!(ts(&exited[0]) <= ts(&applied[0]));
    assert!(ts(&applied[0]) <= ts(&scheduled[0]));
    assert!(ts(&scheduled[0]) <= ts(&started[1]));
    assert!(run.stop().success());
}

/// The iceoryx2 service files that name a service under `prefix`.
fn services_of(prefix: &str) -> Vec<PathBuf> {
    let needle = format!("service_name = \"{prefix}/");
    std::fs::read_dir(Path::new("/tmp/iceoryx2/services"))
        .map(|d| {
            d.filter_map(Result::ok)
                .map(|e| e.path())
                .filter(|p| {
                    std::fs::read(p)
                        .map(|b| String::from_utf8_lossy(&b).contains(&needle))
                        .unwrap_or(false)
                })
                .collect()
        })
        .unwrap_or_default()
}

/// A bad config file: one clear error, exit code 2 for a bad key or value and 3 for what the
/// machine lacks (a CPU, the model), nothing started.
#[test]
fn a_bad_config_is_one_error_before_anything_starts() {
    let dir = tempfile::tempdir().unwrap();
    let cases = [
        ("[controller]\nnicenes = 1\n", "nicenes", 2),
        ("[controller]\ncpus = [4000]\n", "CPU 4000", 3),
        (
            "[supervisor]\nbackend = \"llama\"\nmodel = \"/nonexistent/m.gguf\"\n",
            "/nonexistent/m.gguf",
            3,
        ),
        (
            "[controller]\nmode = \"supervized\"\n",
            "controller.mode = \"supervized\" is not one of: auto, supervised",
            2,
        ),
        (
            "[controller]\ncpus = \"any\"\nstartup_timeout_s = 0.0\n",
            "controller.startup_timeout_s: ",
            2,
        ),
    ];
    for (i, (body, needle, code)) in cases.iter().enumerate() {
        let logs = dir.path().join(format!("logs-{i}"));
        let path = dir.path().join(format!("bad-{i}.toml"));
        std::fs::write(
            &path,
            format!(
                "log_dir = \"{}\"\nbin_dir = \"{}\"\n{body}",
                logs.display(),
                bin_dir().display()
            ),
        )
        .unwrap();
        let out = Command::new(bin("astrea"))
            .args(["run", "--config", path.to_str().unwrap()])
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(*code), "{body}: {stderr}");
        assert!(stderr.contains(needle), "{body}: {stderr}");
        assert!(!logs.exists(), "{body}: something was started");
    }
}

/// `astrea run --check` on a misspelt value: exit code 2, and one message naming the file, the
/// key, the value and the values allowed.
#[test]
fn check_refuses_a_misspelt_mode_naming_the_file_the_key_and_the_allowed_values() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("astrea.toml");
    std::fs::write(
        &path,
        format!(
            "bin_dir = \"{}\"\n[controller]\nmode = \"supervized\"\n",
            bin_dir().display()
        ),
    )
    .unwrap();
    let out = Command::new(bin("astrea"))
        .args(["run", "--config", path.to_str().unwrap(), "--check"])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(
        out.stdout.is_empty(),
        "{}",
        String::from_utf8_lossy(&out.stdout)
    );
    let want = format!(
        "{}: controller.mode = \"supervized\" is not one of: auto, supervised (line 3, column 8)",
        path.display()
    );
    assert!(stderr.contains(&want), "{stderr}");
}
