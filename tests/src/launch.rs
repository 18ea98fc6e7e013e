//! `astrea run` as the end-to-end tests drive it: a config written into a temporary directory,
//! the real launcher started on it, its events and its children's logs read back; and the sysfs
//! twin (`astrea plant --twin`) for the flight path without hardware.
//!
//! The launcher and its children come from a [`Binaries`]: the native release build
//! (`faults.rs`), or the aarch64 build run through qemu (`emulated.rs`).

use std::path::{Path, PathBuf};
use std::process::ExitStatus;
use std::time::Duration;

use nix::sys::signal::Signal;
use serde_json::Value;

use crate::{Proc, bin_dir, events_in, records_in, unique_prefix, wait_until};

/// How long the native tests wait for one event (a guard against hanging, not a speed check).
pub const PATIENCE: Duration = Duration::from_secs(120);

/// Controller speed of the simulated plant, simulated seconds per wall second.
pub const SPEED: &str = "40";

/// Where `astrea` and the children it starts come from, with what they need to run.
pub struct Binaries {
    /// The launcher, `astrea`.
    pub launcher: PathBuf,
    /// The directory of `rl-controller` and `llm-supervisor` (the config's `bin_dir`).
    pub dir: PathBuf,
    /// Environment of the launcher, which its children inherit.
    pub env: Vec<(String, String)>,
    /// How long to wait for one event.
    pub patience: Duration,
    /// The controller's heartbeat timeout, s (`[controller] heartbeat_timeout_s`).
    pub heartbeat_timeout_s: f64,
}

impl Binaries {
    /// The release build under test ([`bin_dir`]), with `env` for the launcher.
    pub fn native(env: &[(&str, &str)]) -> Self {
        Self {
            launcher: bin_dir().join("astrea"),
            dir: bin_dir(),
            env: env
                .iter()
                .map(|(k, v)| ((*k).to_owned(), (*v).to_owned()))
                .collect(),
            patience: PATIENCE,
            heartbeat_timeout_s: 10.0,
        }
    }
}

/// One `astrea run` in its own temporary directory, under its own iceoryx2 prefix.
pub struct Run {
    /// The directory holding the configs, `logs/` and `ckpt/`.
    pub dir: tempfile::TempDir,
    /// The run's iceoryx2 prefix.
    pub prefix: String,
    /// The launcher process.
    pub launcher: Proc,
    patience: Duration,
}

impl Run {
    /// Writes the config (`supervisor` and `restart` are TOML table bodies) and starts
    /// `astrea run`.
    pub fn start(test: &str, supervisor: &str, restart: &str) -> Self {
        Self::start_with(test, "cpus = \"any\"\n", supervisor, restart)
    }

    /// As [`Run::start`], with lines of the launcher's `[controller]` table.
    pub fn start_with(test: &str, controller: &str, supervisor: &str, restart: &str) -> Self {
        let dir = tempfile::tempdir().unwrap();
        let d = dir.path().display();
        // Short episodes (a step cap of 15) so that summaries flow; a checkpoint every 50 steps
        // so that a controller killed with -9 has one to resume from.
        std::fs::write(dir.path().join("plant.toml"), "[episode]\nstep_cap = 15\n").unwrap();
        let file =
            format!("plant_config = \"{d}/plant.toml\"\n[control]\ncheckpoint_every_steps = 50\n");
        Self::start_in(dir, test, controller, &file, supervisor, restart, &[])
    }

    /// As [`Run::start_with`], with the controller's own config file `controller_file`.
    pub fn start_in(
        dir: tempfile::TempDir,
        test: &str,
        controller: &str,
        controller_file: &str,
        supervisor: &str,
        restart: &str,
        env: &[(&str, &str)],
    ) -> Self {
        let bins = Binaries::native(env);
        Self::start_on(
            &bins,
            dir,
            test,
            controller,
            controller_file,
            supervisor,
            restart,
        )
    }

    /// As [`Run::start_in`], with the launcher and its children from `bins`.
    pub fn start_on(
        bins: &Binaries,
        dir: tempfile::TempDir,
        test: &str,
        controller: &str,
        controller_file: &str,
        supervisor: &str,
        restart: &str,
    ) -> Self {
        let prefix = unique_prefix(test);
        let d = dir.path().display();
        std::fs::write(dir.path().join("controller.toml"), controller_file).unwrap();
        // The supervisor is not pinned unless its lines pin it.
        let supervisor_cpus = if supervisor.contains("cpus =") {
            ""
        } else {
            "cpus = \"any\"\n"
        };
        let config = format!(
            r#"prefix = "{prefix}"
log_dir = "{d}/logs"
bin_dir = "{bins}"
[controller]
scenario = "iss"
speed = "{SPEED}"
checkpoint_dir = "{d}/ckpt"
config = "{d}/controller.toml"
extra_args = ["--json"]
nice = 0
heartbeat_timeout_s = {heartbeat_s:?}
{controller}
[supervisor]
{supervisor_cpus}nice = 0
{supervisor}
[restart]
{restart}
[shutdown]
grace_s = 20.0
"#,
            bins = bins.dir.display(),
            heartbeat_s = bins.heartbeat_timeout_s,
        );
        let path = dir.path().join("astrea.toml");
        std::fs::write(&path, config).unwrap();
        let env: Vec<(&str, &str)> = bins
            .env
            .iter()
            .map(|(k, v)| (k.as_str(), v.as_str()))
            .collect();
        let launcher = Proc::start_at(
            &bins.launcher,
            "astrea",
            &["run", "--config", path.to_str().unwrap()],
            dir.path(),
            &env,
        );
        Self {
            dir,
            prefix,
            launcher,
            patience: bins.patience,
        }
    }

    /// The log file of child `name`.
    pub fn log(&self, name: &str) -> PathBuf {
        self.dir.path().join("logs").join(format!("{name}.log"))
    }

    /// The launcher's events `message` about child `name`.
    pub fn about(&self, message: &str, name: &str) -> Vec<Value> {
        self.launcher
            .events(message)
            .into_iter()
            .filter(|r| r["name"] == name)
            .collect()
    }

    /// Waits until the launcher has logged `n` events `message` about `name`.
    pub fn wait_about(&mut self, message: &str, name: &str, n: usize) -> Vec<Value> {
        wait_until(
            self.patience,
            &format!("{n}× {message:?} for {name}"),
            || {
                if let Some(s) = self.launcher.try_wait() {
                    panic!("launcher exited ({s}):\n{}", self.launcher.log_text());
                }
                let found = self.about(message, name);
                (found.len() >= n).then_some(found)
            },
        )
    }

    /// Waits until the child log `name` holds `n` records `message`.
    pub fn wait_child(&mut self, name: &str, message: &str, n: usize) -> Vec<Value> {
        let log = self.log(name);
        wait_until(
            self.patience,
            &format!("{n}× {message:?} in {name}'s log"),
            || {
                if let Some(s) = self.launcher.try_wait() {
                    panic!("launcher exited ({s}):\n{}", self.launcher.log_text());
                }
                let found = events_in(&log, message);
                (found.len() >= n).then_some(found)
            },
        )
    }

    /// The pid of the newest incarnation of `name`.
    pub fn pid(&self, name: &str) -> u32 {
        let started = self.about("child started", name);
        started.last().unwrap()["pid"].as_u64().unwrap() as u32
    }

    /// Episodes the controller has ended so far (all incarnations).
    pub fn episodes(&self) -> usize {
        events_in(&self.log("rl-controller"), "episode ended").len()
    }

    /// SIGTERM to the launcher; waits for it.
    pub fn stop(&mut self) -> ExitStatus {
        self.launcher.signal(Signal::SIGTERM);
        self.launcher.wait_exit(self.patience)
    }

    /// The controller's final report (`--json` on its stdout, which goes to its log).
    pub fn controller_report(&self) -> Value {
        records_in(&self.log("rl-controller"))
            .into_iter()
            .rfind(|r| r.get("deadline_overruns").is_some())
            .expect("the controller printed its report")
    }
}

/// SIGKILL to `pid`.
pub fn kill9(pid: u32) {
    nix::sys::signal::kill(nix::unistd::Pid::from_raw(pid as i32), Signal::SIGKILL).unwrap();
}

/// Seconds of a log record's RFC 3339 timestamp (monotonic within a run, enough for ordering).
pub fn ts(r: &Value) -> f64 {
    let t = r["timestamp"].as_str().unwrap();
    let (date, time) = t.trim_end_matches('Z').split_once('T').unwrap();
    let d: Vec<f64> = date.split('-').map(|x| x.parse().unwrap()).collect();
    let h: Vec<f64> = time.split(':').map(|x| x.parse().unwrap()).collect();
    ((d[0] * 372.0 + d[1] * 31.0 + d[2]) * 24.0 + h[0]) * 3600.0 + h[1] * 60.0 + h[2]
}

/// The unsigned integer field `key` of a record.
pub fn u64_of(r: &Value, key: &str) -> u64 {
    r[key].as_u64().unwrap_or_else(|| panic!("no {key} in {r}"))
}

/// The sysfs twin (`astrea plant --twin`, the native build) of the simulated ISS plant at 20×
/// real time (the controller's 1 s period becomes 50 ms of wall time), in `dir/twin`.
pub struct Twin {
    _proc: Proc,
    /// The root of the twin's sysfs-shaped tree.
    pub root: PathBuf,
}

impl Twin {
    /// Starts the twin (4 simulated hours, 12 min of wall time) and waits for its tree.
    pub fn start(dir: &Path) -> Twin {
        Self::start_for(dir, "4")
    }

    /// As [`Twin::start`], for `hours` simulated hours.
    pub fn start_for(dir: &Path, hours: &str) -> Twin {
        let root = dir.join("twin");
        let r = root.display().to_string();
        let proc = Proc::start(
            "astrea",
            &[
                "plant",
                "--scenario",
                "iss",
                "--twin",
                &r,
                "--speed",
                "20",
                "--hours",
                hours,
            ],
            dir,
        );
        let zone = root.join("sys/class/thermal/thermal_zone0/temp");
        wait_until(PATIENCE, "the twin's tree", || zone.exists().then_some(()));
        Twin { _proc: proc, root }
    }

    /// The path of file `f` of cpu `n`.
    pub fn cpu_file(&self, n: usize, f: &str) -> PathBuf {
        self.root.join(format!("sys/devices/system/cpu/cpu{n}/{f}"))
    }

    /// The trimmed contents of file `f` of cpu `n`.
    pub fn cpu(&self, n: usize, f: &str) -> String {
        std::fs::read_to_string(self.cpu_file(n, f))
            .unwrap()
            .trim()
            .to_owned()
    }

    /// Whether a controller has written to the twin: a cap between the lowest and the top
    /// frequency, or a core offline (warm-up actions are random caps and hotplug); what the
    /// files hold when it has not.
    fn written(&self) -> Result<(), String> {
        let (lowest, top) = (
            self.cpu(1, "cpufreq/cpuinfo_min_freq"),
            self.cpu(1, "cpufreq/cpuinfo_max_freq"),
        );
        let caps: Vec<String> = (1..16)
            .map(|c| self.cpu(c, "cpufreq/scaling_max_freq"))
            .collect();
        let online: Vec<String> = (1..16).map(|c| self.cpu(c, "online")).collect();
        if caps.iter().any(|c| *c != top && *c != lowest) || online.iter().any(|o| o == "0") {
            Ok(())
        } else {
            Err(format!(
                "the controller wrote nothing: caps {caps:?}, online {online:?}"
            ))
        }
    }

    /// Asserts that a controller has written to the twin ([`Twin::written`]) and that the
    /// twin's current frequency reads as a number.
    pub fn assert_written(&self) {
        if let Err(e) = self.written() {
            panic!("{e}");
        }
        assert!(
            self.cpu(1, "cpufreq/scaling_cur_freq")
                .parse::<u32>()
                .is_ok()
        );
    }

    /// Waits up to `patience` until a controller has written to the twin. For a controller
    /// that starts slowly (under emulation): the twin heats up at its start-up settings
    /// meanwhile, and the controller holds the safe state until the peak is back under the
    /// limit, so its first actions come later than its first checkpoints.
    pub fn wait_written(&self, patience: Duration) {
        wait_until(patience, "the controller's writes to the twin", || {
            self.written().ok()
        });
        self.assert_written();
    }

    /// kill -9 of `run`'s controller (the only incarnation so far), then asserts that the
    /// launcher's fail-safe left the twin's files in the safe state (every managed core online
    /// at its lowest frequency) before any restart. Returns the killed pid.
    pub fn kill_controller_into_safe_state(&self, run: &mut Run) -> u32 {
        let ctl = "rl-controller";
        let pid = run.pid(ctl);
        kill9(pid);
        let applied = wait_until(run.patience, "the fail-safe", || {
            let a = run.launcher.events("failsafe applied");
            (!a.is_empty()).then_some(a)
        });
        assert_eq!(applied[0]["errors"], 0, "{}", applied[0]);
        assert_eq!(
            run.about("child started", ctl).len(),
            1,
            "restarted before the check"
        );
        let lowest = self.cpu(1, "cpufreq/cpuinfo_min_freq");
        for c in 1..16 {
            assert_eq!(self.cpu(c, "online"), "1", "cpu{c}");
            assert_eq!(self.cpu(c, "cpufreq/scaling_max_freq"), lowest, "cpu{c}");
        }
        pid
    }

    /// The controller's config file for the twin: its `[sysfs]` table at the twin's 50 ms
    /// period, then `rest` (further tables).
    pub fn controller_file(&self, rest: &str) -> String {
        format!(
            "[sysfs]\nroot = \"{}\"\ncontrol_period_s = 0.05\n{rest}",
            self.root.display()
        )
    }

    /// The launcher's `[failsafe]` table for cpu1–15 of the twin.
    pub fn failsafe(&self) -> String {
        let managed: Vec<String> = (1..16).map(|c| c.to_string()).collect();
        format!(
            "[failsafe]\nsysfs_root = \"{}\"\nmanaged_cpus = [{}]\n",
            self.root.display(),
            managed.join(", ")
        )
    }

    /// `astrea run` with `plant = "sysfs"` on the twin (a checkpoint every 20 steps), the mock
    /// supervisor, and the fail-safe on cpu1–15; a restart 8 s after a death, so that the
    /// fail-safe's files can be read before it.
    pub fn run(&self, dir: tempfile::TempDir, name: &str) -> Run {
        Run::start_in(
            dir,
            name,
            "plant = \"sysfs\"\ncpus = \"any\"\n",
            &self.controller_file("[control]\ncheckpoint_every_steps = 20\n"),
            "backend = \"mock\"\nwindow_min = 0.1\n",
            &format!("initial_delay_s = 8.0\n{}", self.failsafe()),
            &[],
        )
    }
}
