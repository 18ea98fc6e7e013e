//! One exit-code table for every binary (README, "Exit codes"): 0 ok, 1 a run that failed,
//! 2 bad command line or configuration, 3 an unavailable resource; each error's message names
//! its cause. Each class is provoked in each binary that has it, as a user would, and the
//! findings of issue 17 each have a case here that failed before.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::Path;
use std::process::{Command, Output};

use astrea_e2e::{bin, bin_dir};

/// Runs `program args…` in `dir`; returns the exit code and stderr.
fn run_in(dir: &Path, program: &str, args: &[&str]) -> (Option<i32>, String, Output) {
    let out = Command::new(bin(program))
        .args(args)
        .current_dir(dir)
        .env_remove("ASTREA_MODELS_DIR")
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    (out.status.code(), stderr, out)
}

/// Asserts the code, that stderr names every `needle`, and that the error is printed once.
fn expect(case: &str, got: (Option<i32>, String, Output), code: i32, needles: &[&str]) {
    let (c, stderr, _) = got;
    assert_eq!(c, Some(code), "{case}: {stderr}");
    for n in needles {
        assert!(stderr.contains(n), "{case}: {n:?} not in: {stderr}");
    }
    assert_eq!(
        stderr.matches("error: ").count(),
        1,
        "{case}: the error is not printed exactly once: {stderr}"
    );
}

/// The default model is found outside the clone: from a directory without `models/`, with no
/// ASTREA_MODELS_DIR, the installation's model (above the binaries) is the default.
#[test]
fn the_default_model_is_found_from_any_working_directory() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let (code, stderr, _) = run_in(
        d,
        "llm-supervisor",
        &["--backend", "llama", "--check-config"],
    );
    assert_eq!(code, Some(0), "{stderr}");
    let config = launcher_config(d, "llama.toml", "[supervisor]\nbackend = \"llama\"\n");
    let (code, stderr, _) = run_in(d, "astrea", &["run", "--config", &config, "--check"]);
    assert_eq!(code, Some(0), "{stderr}");
    // ASTREA_MODELS_DIR, when set, is where the model is looked for, and a wrong one is named.
    let out = Command::new(bin("llm-supervisor"))
        .args(["--backend", "llama", "--check-config"])
        .current_dir(d)
        .env("ASTREA_MODELS_DIR", d)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(3));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains(&d.display().to_string()), "{stderr}");
}

/// A launcher config in `dir` with the test's binaries and logs in `dir/logs`.
fn launcher_config(dir: &Path, name: &str, body: &str) -> String {
    let path = dir.join(name);
    std::fs::write(
        &path,
        format!(
            "log_dir = \"{}\"\nbin_dir = \"{}\"\n{body}",
            dir.join("logs").display(),
            bin_dir().display()
        ),
    )
    .unwrap();
    path.display().to_string()
}

/// `astrea run --config CONFIG` in `dir` with JSON logs to `log`; waits for its first record
/// `message` and returns the launcher and that record.
fn launch_until(
    dir: &Path,
    config: &str,
    log: &Path,
    message: &str,
) -> (std::process::Child, serde_json::Value) {
    let launcher = Command::new(bin("astrea"))
        .args(["--log-format", "json", "run", "--config", config])
        .current_dir(dir)
        .stdout(std::process::Stdio::null())
        .stderr(std::fs::File::create(log).unwrap())
        .spawn()
        .unwrap();
    let record = astrea_e2e::wait_until(std::time::Duration::from_secs(60), message, || {
        astrea_e2e::records_in(log)
            .into_iter()
            .find(|r| r["message"] == message)
    });
    (launcher, record)
}

/// Sends `signal` to `child` and waits for it.
fn signal_and_wait(
    mut child: std::process::Child,
    signal: nix::sys::signal::Signal,
) -> std::process::ExitStatus {
    nix::sys::signal::kill(nix::unistd::Pid::from_raw(child.id() as i32), signal).unwrap();
    child.wait().unwrap()
}

#[test]
fn every_binary_ends_a_bad_command_line_with_2_naming_the_argument() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    for program in [
        "astrea",
        "rl-controller",
        "llm-supervisor",
        "astrea-lab",
        "astrea-top",
    ] {
        expect(program, run_in(d, program, &["--bogus"]), 2, &["--bogus"]);
    }
    expect(
        "astrea experiment",
        run_in(d, "astrea", &["experiment", "--scenario", "mars"]),
        2,
        &["mars"],
    );
}

#[test]
fn a_bad_setting_is_2_in_every_binary_in_the_unit_its_flag_names() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    expect(
        "rl-controller --hours",
        run_in(d, "rl-controller", &["--hours=-1"]),
        2,
        &["--hours must be a positive number of hours (got -1)"],
    );
    std::fs::write(d.join("ctl.toml"), "[action]\noffline_below = 5.0\n").unwrap();
    expect(
        "rl-controller offline_below",
        run_in(
            d,
            "rl-controller",
            &["--config", "ctl.toml", "--check-config"],
        ),
        2,
        &["ctl.toml", "offline_below = 5", "[-1, 1)"],
    );
    expect(
        "llm-supervisor --window-min",
        run_in(d, "llm-supervisor", &["--window-min=-3"]),
        2,
        &["--window-min must be a positive number of minutes (got -3)"],
    );
    expect(
        "astrea experiment --hours",
        run_in(
            d,
            "astrea",
            &[
                "experiment",
                "--scenario",
                "ground",
                "--supervisor",
                "rules",
                "--hours=-1",
            ],
        ),
        2,
        &["--hours must be a positive number"],
    );
    expect(
        "astrea experiment --window-min",
        run_in(
            d,
            "astrea",
            &[
                "experiment",
                "--scenario",
                "ground",
                "--supervisor",
                "rules",
                "--window-min=0",
            ],
        ),
        2,
        &["--window-min must be a positive number of minutes"],
    );
}

/// `--check-config` refuses what would stop the run once the plant is built: a control period
/// the simulator's sub-step does not divide, a sysfs section no machine can be driven with, a
/// scheduled α outside `[sac]`'s bounds; and simulation settings on the machine, which it
/// would ignore. Regression: each passed the check, then the run failed (1), ran α outside the
/// bounds a supervisor's is held to, or ignored the setting.
#[test]
fn the_plants_own_settings_are_checked_before_the_start() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let alpha = "[sac]\nalpha_min = 0.1\n[procedure]\n[[procedure.schedule]]\nlever = \"alpha\"\n\
                 piecewise = { at_h = [0], values = [0.05] }\n";
    for (case, text, plant, needles) in [
        (
            "a period the sub-step does not divide",
            "[procedure]\ncontrol_period_s = 0.25\n",
            "sim",
            &["the simulated plant", "substep_s"][..],
        ),
        (
            "no managed CPU",
            "[sysfs]\nroot = \"/\"\nmanaged_cpus = []\n",
            "sysfs",
            &["[sysfs] managed_cpus is empty"][..],
        ),
        (
            "an infinite sysfs period",
            "[sysfs]\nroot = \"/\"\ncontrol_period_s = inf\n",
            "sysfs",
            &["[sysfs] control_period_s = inf"][..],
        ),
        (
            "simulated sensors on the machine",
            "[procedure]\nsensors = \"die\"\n[sysfs]\nroot = \"/\"\n",
            "sysfs",
            &["[procedure] sensors chooses the simulated sensors' node"][..],
        ),
        (
            "a simulator file on the machine",
            "plant_config = \"p.toml\"\n[sysfs]\nroot = \"/\"\n",
            "sysfs",
            &["plant_config = \"p.toml\" is the simulator's configuration"][..],
        ),
        (
            "a scheduled α under alpha_min",
            alpha,
            "sim",
            &["value 0.05 is outside [sac] alpha_min..alpha_max [0.1, 1]"][..],
        ),
    ] {
        std::fs::write(d.join("c.toml"), text).unwrap();
        let args = ["--plant", plant, "--config", "c.toml", "--check-config"];
        let got = run_in(d, "rl-controller", &args);
        assert!(got.2.stdout.is_empty(), "{case}: printed ok");
        expect(case, got, 2, needles);
    }
}

/// What the controller refuses of its own files: a recording over a finished run, an α fixed
/// outside its bounds (2); and the lab's spec errors come with the parser's cause.
#[test]
fn a_bad_file_setting_is_2_with_its_cause() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // Regression: a spec's error came without the parser's line and reason.
    let spec = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../docs/headroom/map-v1.toml"
    ))
    .unwrap();
    std::fs::write(d.join("map.toml"), spec.replace("hours = 24", "hourz = 24")).unwrap();
    expect(
        "astrea headroom, an unknown key",
        run_in(d, "astrea", &["headroom", "map.toml", "--plan"]),
        2,
        &[
            "bad headroom spec map.toml",
            "parse error at line",
            "unknown field `hourz`",
        ],
    );
    // Regression: `report` on what is not an experiment's --out was a failed run (1).
    expect(
        "astrea report on an empty directory",
        run_in(d, "astrea", &["report", "."]),
        2,
        &["is . the --out of an `astrea experiment`?"],
    );
    // Regression: α fixed at 1e30 was accepted and the learner stopped on a non-finite loss.
    expect(
        "rl-controller --alpha-semantics fixed:1e30",
        run_in(
            d,
            "rl-controller",
            &["--alpha-semantics", "fixed:1e30", "--check-config"],
        ),
        2,
        &["α fixed at 1000000000000000000000000000000", "[0.01, 1]"],
    );
    // Regression: a second run recorded over a finished one without a word; the recording of
    // a run that did not finish (a stopped one's run.json says so) is still replaced.
    let prefix = format!("cli-record-{}", std::process::id());
    let record = [
        "--prefix", &prefix, "--hours", "0.01", "--speed", "max", "--record", "rec",
    ];
    let first = run_in(d, "rl-controller", &record);
    assert_eq!(first.0, Some(0), "{}", first.1);
    let finished = std::fs::read_to_string(d.join("rec/run.json")).unwrap();
    expect(
        "rl-controller --record over a finished run",
        run_in(d, "rl-controller", &record),
        2,
        &["--record rec: it holds a finished run"],
    );
    assert_eq!(
        std::fs::read_to_string(d.join("rec/run.json")).unwrap(),
        finished
    );
    let stopped = finished.replace("\"completed\": true", "\"completed\": false");
    assert_ne!(stopped, finished);
    std::fs::write(d.join("rec/run.json"), &stopped).unwrap();
    let again = run_in(d, "rl-controller", &record);
    assert_eq!(again.0, Some(0), "{}", again.1);
}

/// The supervisor's model settings are checked before anything loads, whatever the backend
/// (regression: a NaN temperature or an empty context passed `--check-config`).
#[test]
fn the_supervisors_model_settings_are_2_before_anything_loads() {
    let dir = tempfile::tempdir().unwrap();
    for (flag, needle) in [
        ("--temperature=nan", "--temperature must be a number ≥ 0"),
        ("--temperature=-1", "--temperature must be a number ≥ 0"),
        (
            "--ctx-size=0",
            "--ctx-size and --max-tokens must be at least 1",
        ),
        (
            "--max-tokens=0",
            "--ctx-size and --max-tokens must be at least 1",
        ),
        ("--limit-c=-300", "--limit-c must be a temperature"),
        ("--limit-c=nan", "--limit-c must be a temperature"),
    ] {
        expect(
            flag,
            run_in(
                dir.path(),
                "llm-supervisor",
                &["--backend", "rules", flag, "--check-config"],
            ),
            2,
            &[needle],
        );
    }
    let ok = run_in(
        dir.path(),
        "llm-supervisor",
        &["--backend", "rules", "--temperature=0", "--check-config"],
    );
    assert_eq!(ok.0, Some(0), "{}", ok.1);
}

/// A sysfs root with no CPU tree under it is 3 before anything starts, naming the root, in
/// the controller and the launcher alike (regression: the controller's check passed it and the
/// run then blamed the first CPU's files; the launcher said CPU 1 was not available).
#[test]
fn a_sysfs_root_without_cpus_is_3_naming_the_root() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let root = d.join("no-such-root");
    std::fs::write(
        d.join("sys.toml"),
        format!(
            "[sysfs]\nroot = \"{}\"\nmanaged_cpus = [1]\n",
            root.display()
        ),
    )
    .unwrap();
    expect(
        "rl-controller --plant sysfs",
        run_in(
            d,
            "rl-controller",
            &["--plant", "sysfs", "--config", "sys.toml", "--check-config"],
        ),
        3,
        &[
            &format!("[sysfs] root {}", root.display()),
            "is not a directory",
        ],
    );
    let cfg = launcher_config(
        d,
        "run.toml",
        &format!(
            "[controller]\nplant = \"sysfs\"\ncpus = \"any\"\nconfig = \"sys.toml\"\n\
             [supervisor]\nenabled = false\n\
             [failsafe]\nsysfs_root = \"{}\"\nmanaged_cpus = [1]\n",
            root.display()
        ),
    );
    expect(
        "astrea run --check, the fail-safe's root",
        run_in(d, "astrea", &["run", "--config", &cfg, "--check"]),
        3,
        &[&format!("failsafe.sysfs_root {}", root.display())],
    );
}

/// The lab's directories are checked before any is made: 3, and nothing left behind.
#[test]
fn a_directory_the_lab_cannot_make_is_3_and_leaves_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    std::fs::write(d.join("file"), b"").unwrap();
    // Regression: the lab's directories were 1, and a bad --runs-dir left --out made.
    let exp = |out: &str, runs: &str| {
        let args = [
            "experiment",
            "--scenario",
            "ground",
            "--supervisor",
            "rules",
            "--hours",
            "0.01",
            "--out",
            out,
            "--runs-dir",
            runs,
        ];
        run_in(d, "astrea", &args)
    };
    expect(
        "astrea experiment --out under a file",
        exp("file/out", "runs"),
        3,
        &["cannot create file/out: file is not a directory"],
    );
    expect(
        "astrea experiment --runs-dir under a file",
        exp("out", "file/runs"),
        3,
        &["cannot create file/runs: file is not a directory"],
    );
    assert!(!d.join("out").exists() && !d.join("runs").exists());
}

/// `astrea run --check` asks each child to check what it will be given: the controller's own
/// config file and the model file are judged by the binaries that use them.
#[test]
fn astrea_run_check_refuses_what_its_children_would_refuse() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    std::fs::write(d.join("unknown.toml"), "bogus_key = 1\n").unwrap();
    std::fs::write(d.join("offline.toml"), "[action]\noffline_below = 5.0\n").unwrap();
    std::fs::write(d.join("notgguf.gguf"), "not a model\n").unwrap();
    let mock = "[supervisor]\nbackend = \"mock\"\n";
    let cases: [(&str, String, i32, &[&str]); 8] = [
        (
            "a misspelt mode",
            "[controller]\nmode = \"supervized\"\n".into(),
            2,
            &["controller.mode = \"supervized\" is not one of: auto, supervised"],
        ),
        (
            "an empty CPU list",
            format!("[controller]\ncpus = []\n{mock}"),
            2,
            &["controller.cpus = [] is not one of"],
        ),
        (
            "an unknown key in the controller's file",
            format!("[controller]\nconfig = \"unknown.toml\"\n{mock}"),
            2,
            &[
                "rl-controller --check-config",
                "unknown.toml",
                "unknown field `bogus_key`",
            ],
        ),
        (
            "offline_below out of range",
            format!("[controller]\nconfig = \"offline.toml\"\n{mock}"),
            2,
            &["offline_below = 5", "must lie in [-1, 1)"],
        ),
        (
            "a zero startup timeout, under its own name",
            format!("[controller]\nstartup_timeout_s = 0\n{mock}"),
            2,
            &["controller.startup_timeout_s: must be a number of seconds > 0"],
        ),
        (
            "a model file that is not GGUF",
            "[supervisor]\nmodel = \"notgguf.gguf\"\n".into(),
            3,
            &["llm-supervisor --check-config", "not a GGUF file"],
        ),
        (
            "a model path that is a directory",
            format!("[supervisor]\nmodel = \"{}\"\n", d.display()),
            3,
            &["is a directory, not a GGUF file"],
        ),
        (
            "an unwritable checkpoint directory",
            format!("[controller]\ncheckpoint_dir = \"/proc/astrea/ckpt\"\n{mock}"),
            3,
            &["--checkpoint-dir /proc/astrea/ckpt", "cannot write"],
        ),
    ];
    for (i, (case, body, code, needles)) in cases.iter().enumerate() {
        let config = launcher_config(d, &format!("c{i}.toml"), body);
        let got = run_in(d, "astrea", &["run", "--config", &config, "--check"]);
        assert!(got.2.stdout.is_empty(), "{case}: printed ok");
        expect(case, got, *code, needles);
        let started = run_in(d, "astrea", &["run", "--config", &config]);
        expect(case, started, *code, needles);
        assert!(!d.join("logs").exists(), "{case}: something was started");
    }
}

/// A usable config: `astrea run --check` prints `ok`, then what each child's check said.
#[test]
fn astrea_run_check_prints_ok_and_what_the_children_said() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let ckpt = d.join("ckpt");
    let body = format!(
        "[controller]\ncheckpoint_dir = \"{}\"\n[supervisor]\nbackend = \"mock\"\n",
        ckpt.display()
    );
    let ok = launcher_config(d, "ok.toml", &body);
    let (code, stderr, out) = run_in(d, "astrea", &["run", "--config", &ok, "--check"]);
    assert_eq!(code, Some(0), "{stderr}");
    let out = String::from_utf8_lossy(&out.stdout);
    assert!(out.starts_with(&format!("{ok}: ok\n")), "{out}");
    // The children's own checks, the controller's verdict on its checkpoint among them.
    assert!(out.contains("  rl-controller: configuration ok"), "{out}");
    assert!(out.contains("  rl-controller: checkpoint in "), "{out}");
    assert!(out.contains(": none, the run starts fresh"), "{out}");
}

/// A subcommand whose binary is missing is unavailable (3), as the exit-code table says, and
/// names the binary and where it was looked for. Regression: it was 1.
#[test]
fn a_missing_binary_behind_a_subcommand_is_3() {
    let empty = tempfile::tempdir().unwrap();
    for (args, name) in [
        (&["experiment", "--help"][..], "astrea-lab"),
        (&["bench", "sac"][..], "rl-controller"),
        (&["top"][..], "astrea-top"),
    ] {
        let out = Command::new(bin("astrea"))
            .args(args)
            .env("ASTREA_BIN_DIR", empty.path())
            .output()
            .unwrap();
        let got = (
            out.status.code(),
            String::from_utf8_lossy(&out.stderr).into_owned(),
            out,
        );
        let at = format!("{name} not found at {}", empty.path().join(name).display());
        expect(
            &format!("astrea {}", args[0]),
            got,
            3,
            &[&at, "ASTREA_BIN_DIR"],
        );
    }
}

#[test]
fn an_unavailable_resource_is_3_in_every_binary() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    expect(
        "rl-controller --checkpoint-dir",
        run_in(
            d,
            "rl-controller",
            &["--hours", "0.01", "--checkpoint-dir", "/proc/astrea"],
        ),
        3,
        &["--checkpoint-dir /proc/astrea", "cannot write in /proc"],
    );
    // Regression: a recording under a regular file failed the run (1) after it started.
    std::fs::write(d.join("file"), b"").unwrap();
    expect(
        "rl-controller --record under a file",
        run_in(
            d,
            "rl-controller",
            &["--hours", "0.01", "--record", "file/rec", "--check-config"],
        ),
        3,
        &["--record file/rec", "file is not a directory"],
    );
    // A checkpoint that cannot be read at all: `--check-config` says so as a start would.
    std::fs::create_dir_all(d.join("ckpt/controller.ckpt")).unwrap();
    let got = run_in(
        d,
        "rl-controller",
        &["--checkpoint-dir", "ckpt", "--check-config"],
    );
    assert!(got.2.stdout.is_empty(), "printed ok");
    expect(
        "rl-controller --check-config, a directory for the head",
        got,
        3,
        &["ckpt/controller.ckpt: Is a directory"],
    );
    expect(
        "llm-supervisor --model DIR",
        run_in(
            d,
            "llm-supervisor",
            &["--backend", "llama", "--model", "/tmp"],
        ),
        3,
        &["/tmp is a directory, not a GGUF file"],
    );
    expect(
        "astrea experiment --model",
        run_in(
            d,
            "astrea",
            &[
                "experiment",
                "--scenario",
                "ground",
                "--model",
                "/nonexistent/m.gguf",
            ],
        ),
        3,
        &["/nonexistent/m.gguf not found"],
    );
    expect(
        "astrea experiment --model DIR",
        run_in(
            d,
            "astrea",
            &["experiment", "--scenario", "ground", "--model", "/tmp"],
        ),
        3,
        &["model /tmp is a directory, not a GGUF file"],
    );
    let cpu = launcher_config(d, "cpu.toml", "[controller]\ncpus = [4000]\n");
    expect(
        "astrea run cpus",
        run_in(d, "astrea", &["run", "--config", &cpu, "--check"]),
        3,
        &["controller.cpus: CPU 4000 is not available"],
    );
}

/// A run that gets past its checks and then fails is 1, with the cause: the controller on a
/// sysfs tree whose CPU 1 the kernel will not bring online; the launcher logs that child's own
/// error line at error level.
#[test]
fn a_run_that_fails_is_1_and_the_launcher_logs_the_childs_reason() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let cpu1 = d.join("fake/sys/devices/system/cpu/cpu1");
    std::fs::create_dir_all(cpu1.join("cpufreq")).unwrap();
    std::fs::write(cpu1.join("online"), "1\n").unwrap();
    std::fs::write(cpu1.join("cpufreq/scaling_max_freq"), "2000000\n").unwrap();
    std::fs::write(
        cpu1.join("cpufreq/scaling_available_frequencies"),
        "2000000 1000000\n",
    )
    .unwrap();
    // Every file the checks look for is there (a missing one is 3 before the start); the
    // kernel's online mask says only CPU 0 is up, so bringing CPU 1 online fails once the
    // run has started.
    let zone = d.join("fake/sys/class/thermal/thermal_zone0");
    std::fs::create_dir_all(&zone).unwrap();
    std::fs::write(zone.join("temp"), "50000\n").unwrap();
    std::fs::write(d.join("fake/sys/devices/system/cpu/online"), "0\n").unwrap();
    std::fs::write(
        d.join("sys.toml"),
        format!(
            "[sysfs]\nroot = \"{}\"\nmanaged_cpus = [1]\nthermal_zones = [0]\n",
            d.join("fake").display()
        ),
    )
    .unwrap();
    expect(
        "rl-controller on a tree whose CPU 1 stays offline",
        run_in(
            d,
            "rl-controller",
            &[
                "--plant", "sysfs", "--config", "sys.toml", "--hours", "0.01",
            ],
        ),
        1,
        &["cpu1/online", "core refused to go online"],
    );
    let config = launcher_config(
        d,
        "run.toml",
        &format!(
            "[controller]\nplant = \"sysfs\"\ncpus = \"any\"\nconfig = \"sys.toml\"\n\
             [supervisor]\nenabled = false\n[restart]\ninitial_delay_s = 30\n\
             [failsafe]\nsysfs_root = \"{}\"\nmanaged_cpus = [1]\n",
            d.join("fake").display()
        ),
    );
    let (launcher, exited) = launch_until(d, &config, &d.join("launcher.log"), "child exited");
    let status = signal_and_wait(launcher, nix::sys::signal::Signal::SIGTERM);
    assert_eq!(exited["level"], "ERROR", "{exited}");
    assert_eq!(exited["name"], "rl-controller", "{exited}");
    assert_eq!(exited["code"], 1, "{exited}");
    let why = exited["child_error"].as_str().unwrap_or_default();
    assert!(
        why.contains("opening the sysfs plant") && why.contains("cpu1/online"),
        "{exited}"
    );
    assert!(status.success(), "{status}");
}

/// Ctrl-C (SIGINT) on `astrea run` is logged as SIGINT, not SIGTERM, and is a clean stop (0).
#[test]
fn the_signal_that_stops_the_launcher_is_logged_as_what_it_was() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let config = launcher_config(
        d,
        "run.toml",
        &format!(
            "prefix = \"{}\"\n[controller]\ncpus = \"any\"\nspeed = \"20\"\ncheckpoint_dir = \"{}\"\n\
             [supervisor]\nenabled = false\n",
            astrea_e2e::unique_prefix("sigint"),
            d.join("ckpt").display()
        ),
    );
    let log = d.join("launcher.log");
    let (launcher, _) = launch_until(d, &config, &log, "child started");
    let status = signal_and_wait(launcher, nix::sys::signal::Signal::SIGINT);
    assert!(status.success(), "{status}");
    let stopping = astrea_e2e::events_in(&log, "stopping");
    assert_eq!(stopping.len(), 1, "{stopping:?}");
    assert_eq!(stopping[0]["signal"], "SIGINT", "{}", stopping[0]);
}

/// A report says how it was made; an --out holding another experiment is refused unless
/// --replace; --hours shorter than one window is warned about.
#[test]
fn an_experiment_records_how_it_was_made_and_its_out_is_not_overwritten_by_another() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let common = [
        "experiment",
        "--scenario",
        "ground",
        "--supervisor",
        "rules",
        "--repetitions",
        "1",
        "--latency",
        "fixed:0",
        "--out",
        "exp",
        "--jobs",
        "2",
    ];
    let mut first: Vec<&str> = common.to_vec();
    first.extend(["--hours", "0.5", "--window-min", "60"]);
    let (code, stderr, _) = run_in(d, "astrea", &first);
    assert_eq!(code, Some(0), "{stderr}");
    assert!(
        stderr.contains("--hours is shorter than one supervisor window"),
        "{stderr}"
    );
    let results: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("exp/results.json")).unwrap())
            .unwrap();
    let p = &results["provenance"];
    assert_eq!(p["command"][1], "experiment", "{p}");
    assert!(
        p["command"].as_array().unwrap().iter().any(|a| a == "0.5"),
        "{p}"
    );
    assert_eq!(p["version"], env!("CARGO_PKG_VERSION"), "{p}");
    assert!(p["date"].as_str().unwrap().starts_with("20"), "{p}");
    let report = std::fs::read_to_string(d.join("exp/report.md")).unwrap();
    assert!(report.contains("Made by `"), "{report}");
    assert!(report.contains("--hours 0.5"), "{report}");

    let mut other: Vec<&str> = common.to_vec();
    other.extend(["--hours", "0.25", "--window-min", "60"]);
    expect(
        "another experiment in --out",
        run_in(d, "astrea", &other),
        2,
        &["--out exp holds another experiment", "--replace"],
    );
    let after: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("exp/results.json")).unwrap())
            .unwrap();
    assert_eq!(after, results, "a refused experiment changed --out");
    other.push("--replace");
    let (code, stderr, _) = run_in(d, "astrea", &other);
    assert_eq!(code, Some(0), "{stderr}");
    let replaced: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("exp/results.json")).unwrap())
            .unwrap();
    assert_eq!(replaced["hours"], 0.25);
}

/// The command lines the launcher builds from each shipped config (its typed keys through
/// `child-args`, then `extra_args`) are accepted by the children's own parsers: no flag
/// repeated, none unknown (clap's refusals end with its "Usage:" line; a refusal for another
/// reason, a missing sysfs tree or model on this machine, is not a parse error).
#[test]
fn the_shipped_configs_give_argvs_the_children_parse() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../launcher/config");
    for name in ["sim.toml", "payload.toml", "jitter.toml"] {
        let cfg = launcher::config::Config::load(&dir.join(name)).unwrap();
        for (child, args) in [
            ("rl-controller", cfg.controller.args()),
            ("llm-supervisor", cfg.supervisor.args()),
        ] {
            let out = std::process::Command::new(bin(child))
                .args(&args)
                .arg("--check-config")
                .current_dir(dir.join("../.."))
                .output()
                .unwrap();
            let stderr = String::from_utf8_lossy(&out.stderr);
            assert!(
                !stderr.contains("Usage:"),
                "{name}: {child} {args:?} refused by its parser:\n{stderr}"
            );
        }
    }
}

/// A plan read through a pipe that closes early (`astrea headroom --plan | head -1`): the lab
/// ends quietly, without a panic on the closed pipe. The plan (a spec of a thousand seeds, no
/// run made) is larger than the pipe's buffer, so the lab is still writing when it closes.
#[test]
fn a_plan_read_by_head_ends_quietly() {
    use std::io::{BufRead, BufReader};
    use std::os::unix::process::ExitStatusExt;
    use std::process::Stdio;
    let dir = tempfile::tempdir().unwrap();
    let seeds: Vec<String> = (0..1000).map(|s| s.to_string()).collect();
    let spec = dir.path().join("map.toml");
    std::fs::write(
        &spec,
        format!(
            "name = \"t\"\nruns_dir = \"runs\"\nout = \"out\"\nplants = [\"ground\", \"iss\"]\n\
             learners = [\"sac\"]\nseeds = [{}]\nhours = 24\n[[setting]]\nname = \"safety 0.6\"\n\
             schedule = [{{ lever = \"safety-weight\", piecewise = {{ at_h = [0], values = [0.6] }} }}]\n",
            seeds.join(", ")
        ),
    )
    .unwrap();
    let mut child = Command::new(bin("astrea"))
        .args(["headroom", spec.to_str().unwrap(), "--plan"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut first = String::new();
    BufReader::new(child.stdout.take().unwrap())
        .read_line(&mut first)
        .unwrap();
    assert!(
        first.starts_with("to do | ground sac default seed 0:"),
        "{first}"
    );
    // The reader is dropped here: the pipe is closed with most of the plan unwritten.
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert!(
        out.status.success() || out.status.signal() == Some(13),
        "{:?}: {stderr}",
        out.status
    );
}
