//! The Debian package (docs/flight.md, "Packages"): `scripts/deb` packs the amd64 package from
//! the release build, `scripts/deb-root` installs it with dpkg into a scratch root (this
//! machine's /usr, /etc and /var seen through overlayfs, so nothing outside the root changes)
//! and the installed binaries run from their installed paths: `astrea run --check` on the
//! installed configs, then a short supervised run (simulated ISS plant at full speed, mock
//! supervisor) whose checkpoint must appear in the installed state directory. Also the
//! package's metadata (architecture, conffiles, the unit, the runpath) and lintian.
//!
//! Needs root and overlayfs, as `make test` has on the development machine and in CI; without
//! them the tests fail, saying so. The package is packed once for all tests of this file.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

use astrea_e2e::{Proc, events_in, records_in, repo_root, unique_prefix, wait_until};
use nix::sys::signal::Signal;

/// The launcher's configs the package installs, all conffiles.
const CONFFILES: [&str; 3] = [
    "/etc/astrea/controller.toml",
    "/etc/astrea/payload.toml",
    "/etc/astrea/sim.toml",
];
const PATIENCE: Duration = Duration::from_secs(300);

/// The short run's launcher config (`{prefix}` replaced): the simulated ISS plant at full speed
/// for 0.05 h, the mock supervisor deciding every simulated minute, the installed controller
/// config, state and logs where the package's payload.toml has them, no bin_dir.
const SHORT_RUN: &str = r#"prefix = "{prefix}"
log_dir = "/var/log/astrea"
[controller]
plant = "sim"
scenario = "iss"
speed = "max"
checkpoint_dir = "/var/lib/astrea/checkpoint"
config = "/etc/astrea/controller.toml"
extra_args = ["--hours", "0.05", "--json"]
cpus = "any"
nice = 0
[supervisor]
backend = "mock"
window_min = 1.0
cpus = "any"
nice = 0
[restart]
initial_delay_s = 0.2
"#;

/// The amd64 package, packed by `scripts/deb` (which keeps one that is up to date) into
/// target/deb-test/ with its lighter compression, so that `make deb`'s own stays as it is.
fn package() -> &'static Path {
    static DEB: OnceLock<PathBuf> = OnceLock::new();
    DEB.get_or_init(|| {
        let out = Command::new(repo_root().join("scripts/deb"))
            .env("ASTREA_DEB_ARCHS", "amd64")
            .env("ASTREA_DEB_OUT", repo_root().join("target/deb-test"))
            .env("ASTREA_DEB_FAST", "1")
            .output()
            .unwrap();
        let stdout = String::from_utf8_lossy(&out.stdout);
        assert!(
            out.status.success(),
            "scripts/deb failed:\n{stdout}\n{}",
            String::from_utf8_lossy(&out.stderr)
        );
        // "==> [deb] amd64: target/deb-test/astrea_<version>_amd64.deb"
        let deb = stdout
            .lines()
            .find_map(|l| l.strip_prefix("==> [deb] amd64: "))
            .unwrap_or_else(|| panic!("no amd64 package named in:\n{stdout}"));
        repo_root().join(deb)
    })
}

/// Runs `program args…` and returns its output.
fn run(program: &Path, args: &[&str]) -> Output {
    Command::new(program).args(args).output().unwrap()
}

/// `dpkg-deb args… package`'s stdout.
fn dpkg_deb(args: &[&str]) -> String {
    let out = run(
        Path::new("dpkg-deb"),
        &[args, &[package().to_str().unwrap()]].concat(),
    );
    assert!(out.status.success(), "dpkg-deb {args:?}: {out:?}");
    String::from_utf8(out.stdout).unwrap()
}

/// A scratch root with the package installed, removed when dropped.
struct Root {
    dir: tempfile::TempDir,
}

impl Root {
    fn install(deb: &Path) -> Self {
        let id = run(Path::new("id"), &["-u"]);
        assert_eq!(
            String::from_utf8_lossy(&id.stdout).trim(),
            "0",
            "the package test installs into a scratch root: run it as root"
        );
        let dir = tempfile::tempdir().unwrap();
        let root = dir.path().join("root");
        let out = run(
            &repo_root().join("scripts/deb-root"),
            &[root.to_str().unwrap(), "install", deb.to_str().unwrap()],
        );
        assert!(out.status.success(), "dpkg --install in the root: {out:?}");
        Self { dir }
    }

    fn root(&self) -> PathBuf {
        self.dir.path().join("root")
    }

    /// A path of the installed system as this machine sees it (the overlay's upper layer:
    /// what the package and its runs wrote).
    fn written(&self, path: &str) -> PathBuf {
        self.root().join("upper").join(path.trim_start_matches('/'))
    }

    /// `cmd args…` inside the root.
    fn command(&self, args: &[&str]) -> Command {
        let mut c = Command::new(repo_root().join("scripts/deb-root"));
        c.arg(self.root()).arg("run").args(args);
        c
    }

    /// `cmd args…` inside the root, waited for: (exit code, stdout, stderr).
    fn run(&self, args: &[&str]) -> (Option<i32>, String, String) {
        let out = self.command(args).output().unwrap();
        (
            out.status.code(),
            String::from_utf8_lossy(&out.stdout).into_owned(),
            String::from_utf8_lossy(&out.stderr).into_owned(),
        )
    }
}

/// Install, check and run: the binaries find libtorch in /usr/lib/astrea, the launcher its
/// children in /usr/bin and the configs, model and state directories where the package put
/// them; a three-minute run at full speed completes, its checkpoint lands in
/// /var/lib/astrea/checkpoint, and the restarted controller resumes from it.
#[test]
fn the_amd64_package_installs_and_runs_from_its_installed_paths() {
    let started = Instant::now();
    let root = Root::install(package());

    installed_as_dpkg_says(&root);
    runs_from_the_installed_paths(&root);
    a_short_run_keeps_its_state_in_the_installed_state_directory(&root);
    eprintln!(
        "installed and ran the package in {:.0} s",
        started.elapsed().as_secs_f64()
    );
}

/// dpkg's view: installed, its conffiles registered; postinst made the state directories and
/// enabled the unit (a chroot starts nothing).
fn installed_as_dpkg_says(root: &Root) {
    let status = std::fs::read_to_string(root.written("/var/lib/dpkg/status")).unwrap();
    let entry = status
        .split("\n\n")
        .find(|e| e.starts_with("Package: astrea\n"))
        .expect("astrea in the root's dpkg database");
    assert!(entry.contains("Status: install ok installed"), "{entry}");
    for f in CONFFILES {
        assert!(
            entry.contains(&format!("\n {f} ")),
            "{f} not a conffile:\n{entry}"
        );
    }
    for d in ["/var/lib/astrea", "/var/log/astrea"] {
        assert!(root.written(d).is_dir(), "{d} not made by postinst");
    }
    let wants = root.written("/etc/systemd/system/multi-user.target.wants/astrea.service");
    assert!(wants.is_symlink(), "the unit is not enabled");
}

/// The installed controller loads the bundled libtorch (the build's runpath into ~/.cache is
/// not visible in the root), and `astrea run --check` passes on the installed configs.
fn runs_from_the_installed_paths(root: &Root) {
    let (code, ldd, _) = root.run(&["ldd", "/usr/bin/rl-controller"]);
    assert_eq!(code, Some(0), "{ldd}");
    assert!(
        ldd.contains("libtorch_cpu.so => /usr/lib/astrea/libtorch_cpu.so"),
        "{ldd}"
    );
    assert!(!ldd.contains("not found"), "{ldd}");
    let (code, out, err) = root.run(&["rl-controller", "self-test"]);
    assert_eq!(code, Some(0), "{out}{err}");
    assert!(out.contains("libtorch ok"), "{out}");

    // `astrea run --check` on the installed simulation config: every child's check, the model
    // in /usr/share/astrea/models included.
    let (code, out, err) = root.run(&[
        "astrea",
        "run",
        "--check",
        "--config",
        "/etc/astrea/sim.toml",
    ]);
    assert_eq!(code, Some(0), "{out}{err}");
    assert_eq!(
        out.lines().next(),
        Some("/etc/astrea/sim.toml: ok"),
        "{out}"
    );
    // The payload's config is read from /etc/astrea and judged against this machine.
    let (code, out, err) = root.run(&[
        "astrea",
        "run",
        "--check",
        "--config",
        "/etc/astrea/payload.toml",
    ]);
    assert!(
        err.contains("/etc/astrea/payload.toml") || out.contains("/etc/astrea/payload.toml"),
        "{code:?} {out}{err}"
    );
}

/// A short run from the installed paths: no bin_dir (the children are found next to
/// /usr/bin/astrea), the installed controller config, state under /var/lib/astrea.
fn a_short_run_keeps_its_state_in_the_installed_state_directory(root: &Root) {
    let prefix = unique_prefix("deb");
    let config = SHORT_RUN.replace("{prefix}", &prefix);
    let etc = root.written("/etc/astrea");
    std::fs::create_dir_all(&etc).unwrap();
    std::fs::write(etc.join("e2e.toml"), config).unwrap();
    let mut command = root.command(&[
        "astrea",
        "--log-format",
        "json",
        "run",
        "--config",
        "/etc/astrea/e2e.toml",
    ]);
    command.env("RUST_LOG", "info");
    let mut launcher = Proc::spawn("astrea", command, root.dir.path());
    let controller_log = root.written("/var/log/astrea/rl-controller.log");
    let resumed = wait_until(
        PATIENCE,
        "the controller's restart from its checkpoint",
        || {
            if let Some(s) = launcher.try_wait() {
                panic!("the launcher exited ({s}):\n{}", launcher.log_text());
            }
            events_in(&controller_log, "resumed from checkpoint")
                .into_iter()
                .next()
        },
    );
    launcher.signal(Signal::SIGTERM);
    let status = launcher.wait_exit(PATIENCE);
    assert!(status.success(), "{status}\n{}", launcher.log_text());

    // The first run completed its 0.05 h (180 periods of 1 s) and exited 0; its final
    // checkpoint is in the installed state directory, and the restart resumed from it.
    let exited: Vec<_> = launcher
        .events("child exited")
        .into_iter()
        .filter(|r| r["name"] == "rl-controller")
        .collect();
    assert_eq!(
        exited.first().map(|r| r["code"].clone()),
        Some(0.into()),
        "{exited:?}"
    );
    let written = events_in(&controller_log, "checkpoint written");
    let first = written.first().expect("a checkpoint written");
    assert_eq!(first["step"], 180, "{first}");
    assert!(
        first["path"]
            .as_str()
            .unwrap()
            .starts_with("/var/lib/astrea/checkpoint"),
        "{first}"
    );
    assert_eq!(resumed["step"], 180, "{resumed}");
    let checkpoint = root.written("/var/lib/astrea/checkpoint");
    assert!(
        std::fs::read_dir(&checkpoint)
            .map(|d| d.count())
            .unwrap_or(0)
            > 0,
        "nothing in {}",
        checkpoint.display()
    );
    let report = records_in(&controller_log)
        .into_iter()
        .find(|r| r.get("deadline_overruns").is_some() && r.get("mission_time_s").is_some())
        .expect("the controller's --json report");
    assert!(
        report["mission_time_s"].as_f64().unwrap() >= 180.0,
        "{report}"
    );
    let supervisor_log = root.written("/var/log/astrea/llm-supervisor.log");
    assert!(
        !events_in(&supervisor_log, "supervisor started").is_empty(),
        "{}",
        supervisor_log.display()
    );
}

/// The package's own metadata: its architecture, its conffiles, the unit (Type=notify with a
/// watchdog), the binaries for x86-64 with rl-controller's runpath the bundled libtorch's.
#[test]
fn the_amd64_package_declares_its_architecture_conffiles_and_unit() {
    assert_eq!(
        dpkg_deb(&["--field"])
            .lines()
            .find(|l| l.starts_with("Architecture:")),
        Some("Architecture: amd64")
    );
    assert_eq!(
        dpkg_deb(&["--field"])
            .lines()
            .find(|l| l.starts_with("Package:")),
        Some("Package: astrea")
    );
    let dir = tempfile::tempdir().unwrap();
    let x = dir.path();
    let out = run(
        Path::new("dpkg-deb"),
        &[
            "--control",
            package().to_str().unwrap(),
            x.join("DEBIAN").to_str().unwrap(),
        ],
    );
    assert!(out.status.success(), "{out:?}");
    let conffiles = std::fs::read_to_string(x.join("DEBIAN/conffiles")).unwrap();
    let mut listed: Vec<&str> = conffiles.lines().collect();
    listed.sort_unstable();
    assert_eq!(listed, CONFFILES);

    the_package_files_are_where_they_belong(x);
}

/// lintian on the package as built, as `scripts/deb` ran it (its whole output beside the
/// package, newer than it): no error line.
#[test]
fn lintian_finds_no_error_in_the_amd64_package() {
    let deb = package();
    let report = PathBuf::from(format!("{}.lintian", deb.display()));
    let text = std::fs::read_to_string(&report)
        .unwrap_or_else(|e| panic!("no lintian output {}: {e}", report.display()));
    let modified = |p: &Path| std::fs::metadata(p).unwrap().modified().unwrap();
    assert!(
        modified(&report) >= modified(deb),
        "{} is older than the package",
        report.display()
    );
    let errors: Vec<&str> = text.lines().filter(|l| l.starts_with("E: ")).collect();
    assert!(errors.is_empty(), "lintian errors:\n{text}");
}

/// The files of the package, extracted into `x`: the unit, the binaries, the runpath, the
/// libraries and the model.
fn the_package_files_are_where_they_belong(x: &Path) {
    let out = run(
        Path::new("dpkg-deb"),
        &[
            "--extract",
            package().to_str().unwrap(),
            x.to_str().unwrap(),
        ],
    );
    assert!(out.status.success(), "{out:?}");
    let unit = [
        "lib/systemd/system/astrea.service",
        "usr/lib/systemd/system/astrea.service",
    ]
    .iter()
    .map(|p| x.join(p))
    .find(|p| p.is_file())
    .expect("the unit astrea.service");
    let unit = std::fs::read_to_string(unit).unwrap();
    let lines: Vec<&str> = unit.lines().map(str::trim).collect();
    assert!(lines.contains(&"Type=notify"), "{unit}");
    assert!(
        lines.iter().any(|l| l.starts_with("WatchdogSec=")),
        "{unit}"
    );
    assert!(
        lines.contains(
            &"ExecStart=/usr/bin/astrea --log-format json run --config /etc/astrea/payload.toml"
        ),
        "{unit}"
    );
    assert!(lines.contains(&"StandardError=journal"), "{unit}");
    for b in [
        "astrea",
        "astrea-lab",
        "astrea-top",
        "rl-controller",
        "llm-supervisor",
    ] {
        let out = run(
            Path::new("file"),
            &[x.join("usr/bin").join(b).to_str().unwrap()],
        );
        let file = String::from_utf8_lossy(&out.stdout);
        assert!(
            file.contains("ELF 64-bit LSB pie executable, x86-64"),
            "{file}"
        );
        assert!(file.contains(", stripped"), "{file}");
    }
    let out = run(
        Path::new("readelf"),
        &["-d", x.join("usr/bin/rl-controller").to_str().unwrap()],
    );
    let dynamic = String::from_utf8_lossy(&out.stdout);
    assert!(
        dynamic.contains("Library runpath: [/usr/lib/astrea]"),
        "{dynamic}"
    );
    assert!(x.join("usr/lib/astrea/libtorch_cpu.so").is_file());
    assert!(
        x.join("usr/share/astrea/models/SmolLM2-135M-Instruct.Q4_1.gguf")
            .is_file()
    );
}
