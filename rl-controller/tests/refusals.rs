//! What the controller refuses before anything starts, as the real binary exits on it: a run
//! too short for one control step (2), a sysfs machine without the files or operating points
//! `[sysfs]` names (3, in `--check-config` and in the run alike) or with a CPU listed twice
//! (2), and a fixed α beside an α schedule (2). Each was accepted: the run "completed" with no
//! step, the check said ok and the run then failed (1), the fixed α was silently ignored.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::Path;
use std::process::Command;

use thermal_plant::sysfs::fake::FakeSysfs;

/// `rl-controller ARGS` in `dir`: exit code, stdout, stderr.
fn controller(dir: &Path, args: &[&str]) -> (Option<i32>, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_rl-controller"))
        .current_dir(dir)
        .args(args)
        .env("RUST_BACKTRACE", "0")
        .env_remove("ASTREA_PREFIX")
        .output()
        .unwrap();
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// `got` exited `code`, printed nothing on stdout (no `ok`, no report) and said each of
/// `needles` on stderr.
fn expect(case: &str, got: (Option<i32>, String, String), code: i32, needles: &[&str]) {
    let (exit, stdout, stderr) = got;
    assert_eq!(exit, Some(code), "{case}: exit\n{stdout}\n{stderr}");
    assert!(stdout.is_empty(), "{case}: printed {stdout}");
    for n in needles {
        assert!(stderr.contains(n), "{case}: no {n:?} in\n{stderr}");
    }
}

/// A `[sysfs]` section rooted at `fake`, with `extra` lines.
fn sysfs_config(dir: &Path, fake: &FakeSysfs, extra: &str) -> String {
    let text = format!(
        "[sysfs]\nroot = {:?}\n{extra}",
        fake.root().display().to_string()
    );
    std::fs::write(dir.join("sys.toml"), text).unwrap();
    "sys.toml".to_string()
}

/// Regression: `--hours 0.0001` (0.36 s of a 1 s period) ran and "completed" with 0 steps,
/// exit 0; so did `--hours 0.002` on a machine with a period of 1e9 s.
#[test]
fn a_run_shorter_than_one_control_step_is_2_in_the_check_and_the_run() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let short = ["--hours", "0.0001", "--mode", "auto"];
    let why = [
        "--hours 0.0001 is shorter than one control period (1 s",
        "no control step",
    ];
    let run = [&short[..], &["--speed", "max", "--json"]].concat();
    expect("sim run", controller(d, &run), 2, &why);
    let check = [&short[..], &["--check-config"]].concat();
    expect("sim --check-config", controller(d, &check), 2, &why);
    // One period (1 s, to the hours' six significant figures) is a run of one step.
    let one = controller(d, &["--hours", "0.000277778", "--check-config"]);
    assert_eq!(one.0, Some(0), "{}", one.2);

    let fake = FakeSysfs::new();
    let cfg = sysfs_config(d, &fake, "managed_cpus = [1]\ncontrol_period_s = 1e9\n");
    let why = ["--hours 0.002 is shorter than one control period (1000000000 s"];
    for extra in [&["--check-config"][..], &[]] {
        let args = [
            &["--plant", "sysfs", "--config", &cfg, "--hours", "0.002"][..],
            extra,
        ];
        expect("sysfs, 1e9 s", controller(d, &args.concat()), 2, &why);
    }
    fake.assert_online_at(1..16, 2_000_000);
}

/// Regression: with a CPU the tree lacks, or an operating point its cpufreq does not offer,
/// `--check-config` said ok (the files were probed only beside a checkpoint) and the run then
/// failed (1). Now both are 3, naming the file, before anything starts; the check writes
/// nothing, the run leaves the cores it could reach in the safe state, as a failed open does.
#[test]
fn a_sysfs_file_the_machine_lacks_is_3_in_the_check_and_the_run() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let fake = FakeSysfs::new();
    let cpu99 = fake.cpu_path(99, "online").display().to_string();
    let cfg = sysfs_config(d, &fake, "managed_cpus = [1, 99]\n");
    let why = [
        "--plant sysfs: the machine under [sysfs] root",
        &cpu99,
        "missing",
    ];
    let check = ["--plant", "sysfs", "--config", &cfg, "--check-config"];
    expect("cpu99, --check-config", controller(d, &check), 3, &why);
    fake.assert_online_at(1..16, 2_000_000);
    let run = ["--plant", "sysfs", "--config", &cfg, "--hours", "0.01"];
    expect("cpu99, run", controller(d, &run), 3, &why);
    fake.assert_online_at([1], 1_000_000);
    fake.assert_online_at(2..16, 2_000_000);

    let fake = FakeSysfs::new();
    let cfg = sysfs_config(
        d,
        &fake,
        "managed_cpus = [2]\nopp_khz = [1000000, 1050000]\n",
    );
    let table = fake
        .cpu_path(2, "cpufreq/scaling_available_frequencies")
        .display()
        .to_string();
    let why = [
        &table[..],
        "frequency 1050000 kHz is not in the operating-point table",
    ];
    let check = ["--plant", "sysfs", "--config", &cfg, "--check-config"];
    expect("opp_khz, --check-config", controller(d, &check), 3, &why);
    fake.assert_online_at(1..16, 2_000_000);

    // The contrast: a tree that has them all is ok, and the check still writes nothing.
    fake.put("sys/devices/system/cpu/cpu3/online", "0");
    let cfg = sysfs_config(d, &fake, "managed_cpus = [2, 3]\n");
    let ok = controller(d, &["--plant", "sysfs", "--config", &cfg, "--check-config"]);
    assert_eq!(ok.0, Some(0), "{}", ok.2);
    assert_eq!(fake.cpu(3, "online"), "0");
    fake.assert_online_at([1, 2], 2_000_000);
}

/// Regression: `[sysfs] managed_cpus = [1, 1]` was accepted.
#[test]
fn a_cpu_listed_twice_in_managed_cpus_is_2() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let fake = FakeSysfs::new();
    let cfg = sysfs_config(d, &fake, "managed_cpus = [1, 2, 1]\n");
    let why = ["[sysfs] managed_cpus lists CPU 1 more than once"];
    for extra in [&["--check-config"][..], &["--hours", "0.01"]] {
        let args = [&["--plant", "sysfs", "--config", &cfg][..], extra].concat();
        expect("CPU 1 twice", controller(d, &args), 2, &why);
    }
    fake.assert_online_at(1..16, 2_000_000);
}

/// Regression: `--alpha-semantics fixed:X` with an α `[[procedure.schedule]]` was accepted
/// and X ignored (the run ended at the schedule's α); so was `[procedure] alpha = "fixed:X"`.
#[test]
fn a_fixed_alpha_beside_an_alpha_schedule_is_2_naming_both() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let schedule = |lever: &str| {
        format!(
            "[[procedure.schedule]]\nlever = \"{lever}\"\npiecewise = {{ at_h = [0], values = [0.3] }}\n"
        )
    };
    std::fs::write(
        d.join("alpha.toml"),
        format!("[procedure]\n{}", schedule("alpha")),
    )
    .unwrap();
    let fixed_in_file = format!("[procedure]\nalpha = \"fixed:0.1\"\n{}", schedule("alpha"));
    std::fs::write(d.join("fixed.toml"), fixed_in_file).unwrap();
    let safety = format!("[procedure]\n{}", schedule("safety-weight"));
    std::fs::write(d.join("safety.toml"), safety).unwrap();
    let with = |config: &'static str, extra: &[&'static str]| {
        [&["--mode", "auto", "--config", config][..], extra].concat()
    };
    let also = "and an alpha [[procedure.schedule]] in --config both set α";
    let why = ["--alpha-semantics fixed:0.2", also];
    let fixed = ["--alpha-semantics", "fixed:0.2"];
    let check = with("alpha.toml", &[&fixed[..], &["--check-config"]].concat());
    expect("--alpha-semantics fixed", controller(d, &check), 2, &why);
    let run = with(
        "alpha.toml",
        &[&fixed[..], &["--hours", "0.01", "--speed", "max"]].concat(),
    );
    expect("--alpha-semantics fixed, run", controller(d, &run), 2, &why);
    let why = ["[procedure] alpha = \"fixed:0.1\"", also];
    let check = with("fixed.toml", &["--check-config"]);
    expect("[procedure] alpha fixed", controller(d, &check), 2, &why);
    // Either alone, or a fixed α beside another lever's schedule, is fine.
    for args in [
        with("alpha.toml", &["--check-config"]),
        with("safety.toml", &[&fixed[..], &["--check-config"]].concat()),
    ] {
        let got = controller(d, &args);
        assert_eq!(got.0, Some(0), "{args:?}: {}", got.2);
    }
}
