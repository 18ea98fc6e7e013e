//! The whole system as built for the flight board (aarch64, Cortex-A72), run on this x86-64
//! machine under qemu-user (`astrea_e2e::emulation`): a checkpoint of the x86-64 controller
//! resumed by the aarch64 one; `astrea run`, launcher and children all aarch64, on the sysfs
//! twin; and one real SmolLM2 decision made by the aarch64 llama.cpp build.
//!
//! An emulated process runs a few hundred times slower than a native one, so the controller
//! learns with small networks here (its full size is checked under emulation in docs/flight.md)
//! and the tests wait long; they assert what happened and in which order, never how fast.
//! They need root (a binfmt_misc entry, registered and removed by the test) and the aarch64
//! build; without either they fail saying so.
//!
//! The tests run one at a time (a lock): CI has 2 cores.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::Path;
use std::sync::Mutex;
use std::time::{Duration, Instant};

use astrea_e2e::emulation::Aarch64;
use astrea_e2e::launch::{Run, Twin, kill9, u64_of};
use astrea_e2e::{Proc, events_in, pid_exists, unique_prefix};

static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());

/// How long to wait for one event of an emulated process.
const PATIENCE: Duration = Duration::from_secs(900);

/// The learner for the emulated runs: SAC as everywhere, at a size an emulated update does in
/// milliseconds rather than the 3 s the full [256, 256] networks at batch 256 take.
const SMALL_SAC: &str = "[sac]\nhidden = [32, 32]\nbatch_size = 32\nbuffer_size = 20000\n\
                         learning_starts = 40\n";

/// The CPUs this test may use, from /proc (`Cpus_allowed_list` of `pid`, or `self`).
fn cpus_allowed(pid: &str) -> String {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap();
    status
        .lines()
        .find_map(|l| l.strip_prefix("Cpus_allowed_list:"))
        .unwrap()
        .trim()
        .to_owned()
}

/// The first and the last CPU this test may use (the same one on a one-CPU machine).
fn two_cpus() -> (usize, usize) {
    let list = cpus_allowed("self");
    let cpus: Vec<usize> = list
        .split(',')
        .flat_map(|r| match r.split_once('-') {
            Some((a, b)) => (a.parse().unwrap()..=b.parse().unwrap()).collect::<Vec<usize>>(),
            None => vec![r.parse().unwrap()],
        })
        .collect();
    (cpus[0], *cpus.last().unwrap())
}

/// The program a process runs, from /proc: under binfmt_misc, qemu's own executable.
fn exe(pid: u32) -> String {
    std::fs::read_link(format!("/proc/{pid}/exe"))
        .unwrap()
        .to_string_lossy()
        .into_owned()
}

/// Asserts that `pid` is an aarch64 program of the build under test, run by qemu (from /proc).
fn assert_emulated(name: &str, pid: u32) {
    let program = exe(pid);
    assert!(
        program.ends_with("qemu-aarch64"),
        "{name} ({pid}) runs {program}, not qemu-aarch64"
    );
    let cmdline = std::fs::read(format!("/proc/{pid}/cmdline")).unwrap();
    let cmdline = String::from_utf8_lossy(&cmdline);
    assert!(
        cmdline.contains("aarch64-unknown-linux-gnu/release/"),
        "{name} ({pid}) is not the aarch64 build: {cmdline}"
    );
}

/// Asserts that `pid` is an aarch64 program run by qemu and pinned to `cpu` (from /proc).
fn assert_emulated_and_pinned(name: &str, pid: u32, cpu: usize) {
    assert_emulated(name, pid);
    assert_eq!(
        cpus_allowed(&pid.to_string()),
        cpu.to_string(),
        "{name} ({pid}) not pinned"
    );
}

/// `astrea run`, the aarch64 launcher with its aarch64 children, on the sysfs twin (the simulated
/// ISS plant behind a sysfs tree, run natively: it stands in for the board's hardware),
/// controller and mock supervisor each pinned to a CPU: both start pinned under qemu; the
/// controller acts through the twin's files and applies the supervisor's decisions; kill -9 of the supervisor is survived (a new
/// supervisor, the same controller stepping on, decisions again); kill -9 of the controller
/// leaves the twin in the safe state before the restart, which resumes from the checkpoint;
/// SIGTERM stops everything with a final checkpoint, which an aarch64 controller started alone
/// resumes at the same step.
#[test]
#[expect(
    clippy::too_many_lines,
    reason = "one end-to-end scenario, read top to bottom as the steps it checks"
)]
fn the_aarch64_system_runs_pinned_survives_kills_and_resumes_under_qemu() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let began = Instant::now();
    let arm = Aarch64::require(&["astrea", "rl-controller", "llm-supervisor"]);
    let dir = tempfile::tempdir().unwrap();
    let twin = Twin::start_for(dir.path(), "24");
    let (ctl_cpu, sup_cpu) = two_cpus();
    let controller_file = twin.controller_file(&format!(
        "[control]\ncheckpoint_every_steps = 20\n{SMALL_SAC}"
    ));
    let mut run = Run::start_on(
        &arm.binaries(PATIENCE),
        dir,
        "emulated",
        &format!("plant = \"sysfs\"\ncpus = [{ctl_cpu}]\nstartup_timeout_s = 600.0\n"),
        &controller_file,
        &format!(
            "backend = \"mock\"\nwindow_min = 0.1\ncpus = [{sup_cpu}]\n\
             heartbeat_timeout_s = 300.0\nstartup_timeout_s = 600.0\n"
        ),
        &format!("initial_delay_s = 8.0\n{}", twin.failsafe()),
    );
    let ctl = "rl-controller";
    let sup = "llm-supervisor";

    // Both children started pinned by the aarch64 launcher, each an aarch64 program under qemu.
    run.wait_child(ctl, "controller started", 1);
    run.wait_child(sup, "supervisor started", 1);
    assert_emulated("astrea", run.launcher.pid());
    assert_eq!(
        run.about("child started", ctl)[0]["cpus"],
        ctl_cpu.to_string()
    );
    assert_emulated_and_pinned(ctl, run.pid(ctl), ctl_cpu);
    assert_emulated_and_pinned(sup, run.pid(sup), sup_cpu);

    // The controller acts through the twin's files and applies the supervisor's decisions.
    run.wait_child(ctl, "checkpoint written", 2);
    twin.wait_written(PATIENCE);
    let applied = run.wait_child(ctl, "alpha applied", 1);
    let published = events_in(&run.log(sup), "decision published");
    assert!(
        published
            .iter()
            .any(|d| d["window"] == applied[0]["window"]),
        "applied {} but the supervisor published {published:?}",
        applied[0]
    );

    // kill -9 of the supervisor: a new one starts, the controller steps on (same process, new
    // checkpoints) and applies decisions again; no fail-safe.
    let first_ctl = run.pid(ctl);
    let first_sup = run.pid(sup);
    kill9(first_sup);
    run.wait_about("child started", sup, 2);
    assert_ne!(run.pid(sup), first_sup);
    run.wait_child(sup, "supervisor started", 2);
    let checkpoints = events_in(&run.log(ctl), "checkpoint written").len();
    let decisions = events_in(&run.log(ctl), "alpha applied").len();
    run.wait_child(ctl, "checkpoint written", checkpoints + 1);
    run.wait_child(ctl, "alpha applied", decisions + 1);
    assert_eq!(run.pid(ctl), first_ctl);
    assert_emulated_and_pinned(sup, run.pid(sup), sup_cpu);
    assert!(
        run.launcher.events("failsafe applied").is_empty(),
        "{}",
        run.launcher.log_text()
    );

    // kill -9 of the controller: the twin's files in the safe state before the restart (8 s
    // later), then the restarted controller resumes from its checkpoint.
    twin.kill_controller_into_safe_state(&mut run);
    assert!(
        !pid_exists(first_ctl),
        "the killed controller was not reaped"
    );
    let resumed = run.wait_child(ctl, "resumed from checkpoint", 1);
    let written: Vec<u64> = events_in(&run.log(ctl), "checkpoint written")
        .iter()
        .map(|r| u64_of(r, "step"))
        .collect();
    assert!(
        written.contains(&u64_of(&resumed[0], "step")),
        "resumed at {}, written {written:?}",
        resumed[0]
    );
    assert_emulated_and_pinned(ctl, run.pid(ctl), ctl_cpu);
    let checkpoints = events_in(&run.log(ctl), "checkpoint written").len();
    run.wait_child(ctl, "checkpoint written", checkpoints + 1);

    // SIGTERM: both children stop on their own, the controller with a checkpoint at its last
    // step.
    let status = run.stop();
    assert_eq!(status.code(), Some(0), "{}", run.launcher.log_text());
    let stopped = run.launcher.events("child stopped");
    assert_eq!(stopped.len(), 2, "{stopped:?}");
    for s in &stopped {
        assert_eq!(s["killed"], false, "{s}");
    }
    let steps = u64_of(&run.controller_report(), "steps");
    let last = events_in(&run.log(ctl), "checkpoint written");
    assert_eq!(last.last().map(|r| u64_of(r, "step")), Some(steps));

    // An aarch64 controller started alone resumes that checkpoint at that step.
    let d = run.dir.path();
    let ckpt = d.join("ckpt");
    let config = d.join("controller.toml");
    let prefix = unique_prefix("emulated-resume");
    let mut alone = Proc::start_at(
        &arm.bin("rl-controller"),
        "rl-controller",
        &[
            "--prefix",
            &prefix,
            "--plant",
            "sysfs",
            "--mode",
            "auto",
            "--config",
            config.to_str().unwrap(),
            "--checkpoint-dir",
            ckpt.to_str().unwrap(),
        ],
        d,
        &arm.env(),
    );
    let resumed = alone.wait_for("resumed from checkpoint", 1, PATIENCE);
    assert_eq!(u64_of(&resumed[0], "step"), steps, "{}", alone.log_text());
    alone.wait_for("controller started", 1, PATIENCE);
    let status = alone.stop().unwrap();
    assert!(status.success(), "{status}\n{}", alone.log_text());
    eprintln!(
        "emulated system test: {:.0} s, {steps} controller steps before SIGTERM",
        began.elapsed().as_secs_f64()
    );
    drop(twin);
}

/// A controller's arguments on the simulated ISS plant at full speed, learning alone, with its
/// checkpoints in `ckpt`, for `hours` of mission time.
fn sim_args<'a>(prefix: &'a str, config: &'a Path, ckpt: &'a Path, hours: &'a str) -> Vec<&'a str> {
    vec![
        "--prefix",
        prefix,
        "--plant",
        "sim",
        "--scenario",
        "iss",
        "--speed",
        "max",
        "--mode",
        "auto",
        "--seed",
        "0",
        "--hours",
        hours,
        "--config",
        config.to_str().unwrap(),
        "--checkpoint-dir",
        ckpt.to_str().unwrap(),
        "--json",
    ]
}

/// The controller's config file for the emulated runs, in `dir`: `rest` (top-level keys first,
/// then tables) and the small learner.
fn small_config(dir: &Path, rest: &str) -> std::path::PathBuf {
    let path = dir.join("controller.toml");
    std::fs::write(&path, format!("{rest}{SMALL_SAC}")).unwrap();
    path
}

/// A checkpoint written by the x86-64 controller (the native build, simulated ISS plant, 180
/// steps) is resumed by the aarch64 controller at the same step with the same number of updates,
/// not set aside or refused, and the aarch64 controller learns on from it to the end of its run.
/// The file format is little-endian throughout and names no architecture (docs/flight.md).
#[test]
fn a_checkpoint_written_on_x86_64_resumes_on_aarch64() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let arm = Aarch64::require(&["rl-controller"]);
    let dir = tempfile::tempdir().unwrap();
    let config = small_config(dir.path(), "");
    let ckpt = dir.path().join("ckpt");
    let (x86_dir, arm_dir) = (dir.path().join("x86-64"), dir.path().join("aarch64"));
    std::fs::create_dir_all(&x86_dir).unwrap();
    std::fs::create_dir_all(&arm_dir).unwrap();

    let prefix = unique_prefix("ckpt-x86");
    let mut native = Proc::start(
        "rl-controller",
        &sim_args(&prefix, &config, &ckpt, "0.05"),
        &x86_dir,
    );
    let status = native.wait_exit(PATIENCE);
    assert!(status.success(), "{status}\n{}", native.log_text());
    let steps = u64_of(&native.events("controller stopped")[0], "steps");
    let written = native.events("checkpoint written");
    assert_eq!(written.last().map(|r| u64_of(r, "step")), Some(steps));
    assert!(steps > 40, "no update before the checkpoint: {steps} steps");

    let prefix = unique_prefix("ckpt-arm");
    let mut emulated = Proc::start_at(
        &arm.bin("rl-controller"),
        "rl-controller",
        &sim_args(&prefix, &config, &ckpt, "0.1"),
        &arm_dir,
        &arm.env(),
    );
    let status = emulated.wait_exit(PATIENCE);
    assert!(status.success(), "{status}\n{}", emulated.log_text());
    for refusal in [
        "checkpoint does not fit this controller: fresh start",
        "corrupt checkpoint set aside: fresh start",
    ] {
        assert!(
            emulated.events(refusal).is_empty(),
            "{}",
            emulated.log_text()
        );
    }
    let resumed = emulated.events("resumed from checkpoint");
    assert_eq!(resumed.len(), 1, "{}", emulated.log_text());
    assert_eq!(u64_of(&resumed[0], "step"), steps);
    assert!(u64_of(&resumed[0], "updates") > 0, "{}", resumed[0]);
    let stopped = emulated.events("controller stopped");
    assert!(u64_of(&stopped[0], "steps") > steps, "{}", stopped[0]);
    eprintln!(
        "x86-64 checkpoint at step {steps} resumed on aarch64 ({} updates), ran to step {}",
        resumed[0]["updates"], stopped[0]["steps"]
    );
}

/// The system prompt's state computed on the ground: the native build prepares a prompt cache
/// in `dir` for both plants' limits (seconds here, many minutes emulated); returns its path.
fn prompt_cache_from_the_ground(dir: &Path, model: &Path) -> std::path::PathBuf {
    let cache = dir.join("prompt-cache");
    let prepared = std::process::Command::new(astrea_e2e::bin("llm-supervisor"))
        .args(["prompt-cache", "--limits", "60,57", "--model"])
        .arg(model)
        .arg("--dir")
        .arg(&cache)
        .output()
        .unwrap();
    assert!(
        prepared.status.success(),
        "{}",
        String::from_utf8_lossy(&prepared.stderr)
    );
    cache
}

/// One real decision of SmolLM2-135M by the aarch64 llama.cpp build under qemu, accepted by the
/// aarch64 controller: the supervisor (llama backend, the default model, loaded before the
/// controller starts, as the lab orders them) decides the first one-minute window of a
/// supervised controller at full speed, which waits for it; the controller applies that tool
/// and α.
///
/// The system prompt's state comes from a prompt cache the native build prepares, as a payload
/// image's would be prepared on the ground: decoding it under qemu takes some 8 min of CPU
/// (docs/flight.md), the decision itself (the window's part of the prompt and the answer) a
/// few. So this also shows that an entry computed on x86-64 is accepted on aarch64.
#[test]
#[expect(
    clippy::too_many_lines,
    reason = "one end-to-end scenario, read top to bottom as the steps it checks"
)]
fn one_smollm2_decision_by_the_aarch64_supervisor_is_applied_by_the_aarch64_controller() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let began = Instant::now();
    let arm = Aarch64::require(&["rl-controller", "llm-supervisor"]);
    let dir = tempfile::tempdir().unwrap();
    let model = astrea_e2e::repo_root().join("models/SmolLM2-135M-Instruct.Q4_1.gguf");
    assert!(
        model.is_file(),
        "{} missing: run scripts/bootstrap",
        model.display()
    );
    let cache = prompt_cache_from_the_ground(dir.path(), &model);
    let prefix = unique_prefix("emulated-llm");
    let mut supervisor = Proc::start_at(
        &arm.bin("llm-supervisor"),
        "llm-supervisor",
        &[
            "--prefix",
            &prefix,
            "--backend",
            "llama",
            "--model",
            model.to_str().unwrap(),
            "--prompt-cache",
            cache.to_str().unwrap(),
            // Both cores: nothing else runs beside this test (one emulated test at a time).
            "--threads",
            "2",
            "--window-min",
            "1",
            "--exit-after-decisions",
            "1",
        ],
        dir.path(),
        &arm.env(),
    );
    // The aarch64 build loads the entry made on x86-64 rather than decoding the prompt.
    supervisor.wait_for("system prompt loaded from the prompt cache", 1, PATIENCE);
    supervisor.wait_for("supervisor started", 1, PATIENCE);
    let loaded_s = began.elapsed().as_secs_f64();
    // The controller waits for the decision as long as it takes the emulated model. Episodes
    // are cut at 15 steps, so that the first window has summaries to decide on (a window
    // without any is kept without asking the model).
    let plant = dir.path().join("plant.toml");
    std::fs::write(&plant, "[episode]\nstep_cap = 15\n").unwrap();
    let config = small_config(
        dir.path(),
        &format!(
            "plant_config = \"{}\"\n[control]\nalpha_wait_max_s = 3600.0\n",
            plant.display()
        ),
    );
    let ckpt = dir.path().join("ckpt");
    let mut args = sim_args(&prefix, &config, &ckpt, "0.05");
    let mode = args.iter().position(|a| *a == "auto").unwrap();
    args[mode] = "supervised";
    args.extend(["--window-min", "1", "--latency", "fixed:0"]);
    let mut controller = Proc::start_at(
        &arm.bin("rl-controller"),
        "rl-controller",
        &args,
        dir.path(),
        &arm.env(),
    );
    let decided = supervisor.wait_for("decision published", 1, PATIENCE);
    let applied = controller.wait_for("alpha applied", 1, PATIENCE);
    assert_eq!(applied[0]["window"], decided[0]["window"], "{}", decided[0]);
    assert_eq!(applied[0]["tool"], decided[0]["tool"], "{}", decided[0]);
    if let Some(alpha) = decided[0]["alpha"].as_f64() {
        let got = applied[0]["alpha"].as_f64().unwrap();
        assert!(
            (got - alpha).abs() < 1e-6,
            "{} vs {}",
            applied[0],
            decided[0]
        );
    }
    assert!(supervisor.wait_exit(PATIENCE).success());
    // Whatever limit the window reported, its prompt came from the cache, never decoded here.
    for never in [
        "no prompt cache entry yet; decoding the system prompt",
        "prompt cache entry not used; decoding the system prompt and writing it again",
    ] {
        assert!(supervisor.events(never).is_empty(), "{never}");
    }
    assert!(
        controller.wait_exit(PATIENCE).success(),
        "{}",
        controller.log_text()
    );
    eprintln!(
        "emulated SmolLM2: loaded in {loaded_s:.0} s, decision {} s ({} prompt, {} generated tokens), {:.0} s in all",
        decided[0]["latency_s"],
        decided[0]["prompt_tokens"],
        decided[0]["generated_tokens"],
        began.elapsed().as_secs_f64()
    );
}
