//! Helpers for ASTREA's end-to-end tests: find the real binaries, run them as child processes
//! with JSON logs in a temporary directory, read those logs back, stop and reap the children.
//!
//! The binaries are the release build next to the test executable (`target/release/`), or those
//! in `$ASTREA_BIN_DIR`. `make test` builds them before running the tests.
#![deny(missing_docs)]
// Test support: a panic here is a test failure with its message, which is what we want.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::fs::File;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::{Duration, Instant};

use nix::sys::signal::{Signal, kill};
use nix::unistd::Pid;
use serde_json::Value;

pub mod emulation;
pub mod launch;

/// Directory of the binaries under test.
pub fn bin_dir() -> PathBuf {
    if let Some(dir) = std::env::var_os("ASTREA_BIN_DIR") {
        return PathBuf::from(dir);
    }
    // target/release/deps/<test-exe> → target/release
    let exe = std::env::current_exe().expect("test executable path");
    exe.parent()
        .and_then(Path::parent)
        .expect("test executable lives in target/<profile>/deps")
        .to_path_buf()
}

/// Path of one binary, which must exist.
pub fn bin(name: &str) -> PathBuf {
    let path = bin_dir().join(name);
    assert!(
        path.is_file(),
        "{} not built: run `cargo build --release --workspace` (or `make test`) first",
        path.display()
    );
    path
}

/// The repository root.
pub fn repo_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("tests/ sits in the repository root")
        .to_path_buf()
}

/// A service prefix no other test or run uses.
pub fn unique_prefix(test: &str) -> String {
    static N: AtomicU32 = AtomicU32::new(0);
    format!(
        "e2e-{test}-{}-{}",
        std::process::id(),
        N.fetch_add(1, Ordering::Relaxed)
    )
}

/// A running binary whose stderr (JSON log lines) goes to a file.
pub struct Proc {
    name: String,
    child: Option<Child>,
    log: PathBuf,
}

impl Proc {
    /// Starts `bin(name) args…` with `--log-format json`, logging into `dir/<name>.log`.
    pub fn start(name: &str, args: &[&str], dir: &Path) -> Self {
        Self::start_env(name, args, dir, &[])
    }

    /// As [`Proc::start`], with extra environment variables.
    pub fn start_env(name: &str, args: &[&str], dir: &Path, env: &[(&str, &str)]) -> Self {
        Self::start_at(&bin(name), name, args, dir, env)
    }

    /// As [`Proc::start_env`], for the binary at `program` (another build's), named `name`.
    pub fn start_at(
        program: &Path,
        name: &str,
        args: &[&str],
        dir: &Path,
        env: &[(&str, &str)],
    ) -> Self {
        let mut command = Command::new(program);
        command
            .args(args)
            .envs(env.iter().copied())
            .args(["--log-format", "json"]);
        Self::spawn(name, command, dir)
    }

    /// Starts `command` as it is (a binary reached another way, such as inside the scratch
    /// root of an installed package), its stderr into `dir/<name>.log`, called `name`.
    pub fn spawn(name: &str, mut command: Command, dir: &Path) -> Self {
        let log = dir.join(format!("{name}-{}.log", std::process::id()));
        let out = File::create(&log).expect("create log file");
        let child = command
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(out)
            .spawn()
            .unwrap_or_else(|e| panic!("cannot start {name}: {e}"));
        Self {
            name: name.to_owned(),
            child: Some(child),
            log,
        }
    }

    /// The JSON log records written so far (non-JSON lines are skipped).
    pub fn records(&self) -> Vec<Value> {
        let text = std::fs::read_to_string(&self.log).unwrap_or_default();
        text.lines()
            .filter_map(|l| serde_json::from_str::<Value>(l).ok())
            .collect()
    }

    /// The records whose message is `message`.
    pub fn events(&self, message: &str) -> Vec<Value> {
        self.records()
            .into_iter()
            .filter(|r| r["message"] == message)
            .collect()
    }

    /// Waits until at least `n` records with `message` exist. Panics with the log if the
    /// process exits or `patience` runs out first (a guard against hanging, not a speed check).
    pub fn wait_for(&mut self, message: &str, n: usize, patience: Duration) -> Vec<Value> {
        let deadline = Instant::now() + patience;
        loop {
            let found = self.events(message);
            if found.len() >= n {
                return found;
            }
            if let Some(status) = self.try_wait() {
                panic!(
                    "{} exited ({status}) before logging {n}× {message:?}:\n{}",
                    self.name,
                    self.log_text()
                );
            }
            if Instant::now() > deadline {
                panic!(
                    "{} did not log {n}× {message:?} in {patience:?}:\n{}",
                    self.name,
                    self.log_text()
                );
            }
            std::thread::sleep(Duration::from_millis(50));
        }
    }

    /// The process id (0 once it has been stopped).
    pub fn pid(&self) -> u32 {
        self.child.as_ref().map_or(0, Child::id)
    }

    /// Sends `signal` to the process.
    pub fn signal(&self, signal: Signal) {
        if let Some(c) = &self.child {
            let _ = kill(Pid::from_raw(c.id() as i32), signal);
        }
    }

    /// The whole log.
    pub fn log_text(&self) -> String {
        std::fs::read_to_string(&self.log).unwrap_or_default()
    }

    /// Reaps the process if it exited.
    pub fn try_wait(&mut self) -> Option<ExitStatus> {
        self.child
            .as_mut()
            .and_then(|c| c.try_wait().ok().flatten())
    }

    /// Waits for the process to exit on its own (bounded by `patience`).
    pub fn wait_exit(&mut self, patience: Duration) -> ExitStatus {
        let deadline = Instant::now() + patience;
        loop {
            if let Some(s) = self.try_wait() {
                return s;
            }
            if Instant::now() > deadline {
                panic!(
                    "{} did not exit within {patience:?}:\n{}",
                    self.name,
                    self.log_text()
                );
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// SIGTERM, then SIGKILL after 10 s; reaps. Returns the exit status.
    pub fn stop(&mut self) -> Option<ExitStatus> {
        let mut child = self.child.take()?;
        if let Ok(Some(s)) = child.try_wait() {
            return Some(s);
        }
        let _ = kill(Pid::from_raw(child.id() as i32), Signal::SIGTERM);
        let deadline = Instant::now() + Duration::from_secs(10);
        while Instant::now() < deadline {
            if let Ok(Some(s)) = child.try_wait() {
                return Some(s);
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        let _ = child.kill();
        child.wait().ok()
    }
}

/// A supervised controller on the simulated ISS plant at 20× real time, 1-minute windows, α
/// applied at once (`--latency fixed:0`), recording every second of mission time into
/// `dir/record` (the live tests of `astrea top` and the Python client).
pub fn recording_controller(prefix: &str, dir: &Path, hours: &str, seed: &str) -> Proc {
    let record = dir.join("record");
    Proc::start(
        "rl-controller",
        &[
            "--plant",
            "sim",
            "--scenario",
            "iss",
            "--mode",
            "supervised",
            "--speed",
            "20",
            "--hours",
            hours,
            "--seed",
            seed,
            "--prefix",
            prefix,
            "--window-min",
            "1",
            "--latency",
            "fixed:0",
            "--record",
            &record.to_string_lossy(),
            "--record-every-s",
            "1",
        ],
        dir,
    )
}

/// A supervised half-hour ground mission at full speed (seed 3, 5-minute windows, a modelled
/// latency of 30 s) with `llm-supervisor --backend openai --url url --timeout-s timeout_s`
/// (model name `smollm2`) and `extra` arguments, the controller waiting at most `wait_max_s`
/// for a closed window's decision. Runs the controller to its end (asserting it succeeded) and
/// returns the supervisor, still running, and the controller.
pub fn openai_mission(
    dir: &Path,
    url: &str,
    (timeout_s, wait_max_s): (&str, &str),
    extra: &[&str],
) -> (Proc, Proc) {
    let prefix = unique_prefix("openai");
    let mut args = vec![
        "--prefix",
        &prefix,
        "--backend",
        "openai",
        "--url",
        url,
        "--model",
        "smollm2",
        "--timeout-s",
        timeout_s,
        "--window-min",
        "5",
    ];
    args.extend_from_slice(extra);
    let mut sup = Proc::start("llm-supervisor", &args, dir);
    sup.wait_for("supervisor started", 1, Duration::from_secs(300));
    let config = dir.join("controller.toml");
    std::fs::write(
        &config,
        format!("[control]\nalpha_wait_max_s = {wait_max_s}\n"),
    )
    .expect("write the controller's config");
    let mut ctl = Proc::start(
        "rl-controller",
        &[
            "--config",
            &config.to_string_lossy(),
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
            "fixed:30",
            "--window-min",
            "5",
        ],
        dir,
    );
    let status = ctl.wait_exit(Duration::from_secs(300));
    assert!(status.success(), "{}", ctl.log_text());
    (sup, ctl)
}

/// The JSON records of a log file written by someone else (a child of the launcher).
pub fn records_in(path: &Path) -> Vec<Value> {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    text.lines()
        .filter_map(|l| serde_json::from_str::<Value>(l).ok())
        .collect()
}

/// The records of `path` whose message is `message`.
pub fn events_in(path: &Path, message: &str) -> Vec<Value> {
    records_in(path)
        .into_iter()
        .filter(|r| r["message"] == message)
        .collect()
}

/// Polls `done` every 50 ms until it returns `Some`; panics with `what` after `patience` (a guard
/// against hanging, not a speed check).
pub fn wait_until<T>(patience: Duration, what: &str, mut done: impl FnMut() -> Option<T>) -> T {
    let deadline = Instant::now() + patience;
    loop {
        if let Some(v) = done() {
            return v;
        }
        if Instant::now() > deadline {
            panic!("gave up after {patience:?} waiting for {what}");
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// Whether a process with this pid exists (a zombie counts).
pub fn pid_exists(pid: u32) -> bool {
    kill(Pid::from_raw(pid as i32), None).is_ok()
}

impl Drop for Proc {
    fn drop(&mut self) {
        self.stop();
    }
}
