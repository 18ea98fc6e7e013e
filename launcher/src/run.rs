//! `astrea run --config FILE`: starts the controller and the supervisor, pinned and prioritised
//! as configured, and keeps them running until SIGTERM or SIGINT.
//!
//! One timed loop (`node.wait(TICK)`), every tick:
//! 1. drain heartbeats and credit them to the child with that role and pid;
//! 2. reap every child that exited (a zombie would hold its pid and block iceoryx2's dead-node
//!    cleanup) and kill (SIGKILL, reap) every child whose heartbeat stopped;
//! 3. for a dead child: on the controller with the sysfs plant, write the fail-safe state first;
//!    clean dead iceoryx2 nodes; schedule the restart by [`crate::restart`];
//! 4. start the children whose restart time has come.
//!
//! On SIGTERM/SIGINT: SIGTERM to the controller (it writes a checkpoint), then to the
//! supervisor (so it drains the controller's last summaries), each given `shutdown.grace_s`
//! before SIGKILL; every child is reaped, dead nodes cleaned.
//!
//! Exit codes (the table every ASTREA binary shares, `ipc_types::exit`): [`EXIT_OK`],
//! [`EXIT_ERROR`], [`EXIT_CONFIG`] (also clap's for a bad command line), [`EXIT_UNAVAILABLE`].

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use iceoryx2::prelude::*;
use ipc_types::{Inbox, ProcessRole, ServiceNames};
use tracing::{info, warn};

use crate::affinity;
use crate::child::ChildError;
use crate::config::{Config, ConfigError, PlantKind};
use crate::liveness::Heartbeats;
use crate::notify::Notifier;
use crate::restart::secs;
use crate::slot::{ChildSpec, Slot};

/// Stopped on SIGTERM/SIGINT; every child stopped and reaped.
pub const EXIT_OK: u8 = ipc_types::exit::OK;
/// A runtime error (iceoryx2 unusable, log directory not writable); message on stderr.
pub const EXIT_ERROR: u8 = ipc_types::exit::FAILED;
/// The configuration is unusable (a bad key or value); nothing was started.
pub const EXIT_CONFIG: u8 = ipc_types::exit::USAGE;
/// Something the configuration names is unavailable (a CPU, a binary, the model); nothing
/// was started.
pub const EXIT_UNAVAILABLE: u8 = ipc_types::exit::UNAVAILABLE;

/// Period of the supervision loop.
const TICK: Duration = Duration::from_millis(20);

/// A failure of `astrea run`.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// The config file is unusable (exit code [`EXIT_CONFIG`]).
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// The config file parses but does not fit this machine, or a value is out of its range
    /// (exit code [`EXIT_CONFIG`]).
    #[error("{path}: {source}")]
    Check {
        /// The config file.
        path: PathBuf,
        /// What is wrong, naming the key.
        source: Box<ConfigError>,
    },
    /// The log directory cannot be created.
    #[error("cannot create the log directory {path}: {source}")]
    #[expect(missing_docs)]
    LogDir {
        path: PathBuf,
        source: std::io::Error,
    },
    /// iceoryx2 cannot be used.
    #[error("iceoryx2: {0}")]
    Ipc(String),
    /// The signal handlers cannot be installed.
    #[error("cannot install the SIGTERM/SIGINT handlers: {0}")]
    Signals(std::io::Error),
    /// A child could not be stopped or reaped.
    #[error(transparent)]
    Child(#[from] ChildError),
    /// A child refused the settings the config gives it (its own `--check-config`, the one
    /// code path that decides what it accepts).
    #[error("{path}: [{table}] refused by {name} --check-config: {message}")]
    ChildCheck {
        /// The config file.
        path: PathBuf,
        /// The table that configures the child (`controller`, `supervisor`).
        table: &'static str,
        /// The child's program name.
        name: &'static str,
        /// The child's exit code: 2 a bad setting, 3 an unavailable resource.
        code: Option<i32>,
        /// The child's own error lines.
        message: String,
    },
}

impl RunError {
    /// The process exit code for this error.
    pub fn exit_code(&self) -> u8 {
        match self {
            Self::Config(e) => e.exit_code(),
            Self::Check { source, .. } => source.exit_code(),
            Self::ChildCheck { code, .. } => match code {
                Some(3) => EXIT_UNAVAILABLE,
                _ => EXIT_CONFIG,
            },
            Self::LogDir { .. } => EXIT_UNAVAILABLE,
            _ => EXIT_ERROR,
        }
    }
}

/// Loads the config and checks it against this machine, then asks each child to check the
/// settings it will be given (`--check-config`); returns the config with the binaries'
/// directory. Every error names the file and the key: parsing refuses unknown keys and every
/// value its child would refuse (`controller.mode = "supervized" is not one of: auto,
/// supervised`), the check what does not fit this machine, the child what it refuses itself
/// (its own config file, the model file).
/// Also returns what the children's checks printed (what the controller would do with its
/// checkpoint, among others).
fn load(config_path: &Path) -> Result<(Config, PathBuf, Vec<String>), RunError> {
    let cfg = Config::load(config_path)?;
    let bin_dir = cfg.bin_dir.clone().unwrap_or_else(crate::child::bin_dir);
    cfg.validate(&affinity::available_cpus(), &bin_dir)
        .map_err(|e| RunError::Check {
            path: config_path.to_path_buf(),
            source: Box::new(e),
        })?;
    let mut said = Vec::new();
    for child in children(&cfg, &bin_dir) {
        said.extend(check_child(&child, config_path)?);
    }
    Ok((cfg, bin_dir, said))
}

/// The children the config starts, with their command lines as spawned.
fn children(cfg: &Config, bin_dir: &Path) -> Vec<ChildSpec> {
    let common = |args: Vec<String>| -> Vec<String> {
        let mut v = vec![
            "--prefix".to_owned(),
            cfg.prefix.clone(),
            "--log-format".to_owned(),
            "json".to_owned(),
        ];
        v.extend(args);
        v
    };
    let mut v = vec![ChildSpec {
        name: "rl-controller",
        table: "controller",
        role: ProcessRole::Controller,
        program: bin_dir.join("rl-controller"),
        // The supervisor's window, so that the controller bounds window ids by its mission time
        // (and, at `--speed max`, waits for each window's decision, as an experiment does).
        args: common({
            let mut a = cfg.controller.args();
            if cfg.supervisor.enabled {
                a.extend(["--window-min".into(), cfg.supervisor.window_min.to_string()]);
            }
            a
        }),
        placement: cfg.controller.placement(),
        log: cfg.log_dir.join("rl-controller.log"),
        failsafe: cfg.controller.plant == PlantKind::Sysfs,
    }];
    if cfg.supervisor.enabled {
        v.push(ChildSpec {
            name: "llm-supervisor",
            table: "supervisor",
            role: ProcessRole::Supervisor,
            program: bin_dir.join("llm-supervisor"),
            args: common(cfg.supervisor.args()),
            placement: cfg.supervisor.placement(),
            log: cfg.log_dir.join("llm-supervisor.log"),
            failsafe: false,
        });
    }
    v
}

/// Runs `child --check-config` with the arguments and environment it would be started with;
/// returns the lines it printed; a refusal carries the child's own error lines.
fn check_child(child: &ChildSpec, config_path: &Path) -> Result<Vec<String>, RunError> {
    let out = std::process::Command::new(&child.program)
        .args(&child.args)
        .arg("--check-config")
        .envs(&child.placement.env)
        .stdin(std::process::Stdio::null())
        .output()
        .map_err(|e| RunError::ChildCheck {
            path: config_path.to_path_buf(),
            table: child.table,
            name: child.name,
            code: None,
            message: format!("cannot run {}: {e}", child.program.display()),
        })?;
    if out.status.success() {
        let stdout = String::from_utf8_lossy(&out.stdout);
        return Ok(stdout.lines().map(str::to_owned).collect());
    }
    let stderr = String::from_utf8_lossy(&out.stderr);
    Err(RunError::ChildCheck {
        path: config_path.to_path_buf(),
        table: child.table,
        name: child.name,
        code: out.status.code(),
        message: crate::child::error_lines(&stderr, child.name).join("; "),
    })
}

/// `astrea run --check`: loads and checks the config, starts nothing.
pub fn check(config_path: &Path) -> Result<u8, RunError> {
    let (_, _, said) = load(config_path)?;
    println!("{}: ok", config_path.display());
    for line in said {
        println!("  {line}");
    }
    Ok(EXIT_OK)
}

/// Loads and checks the config, then supervises until a signal. Returns the exit code.
pub fn run(config_path: &Path) -> Result<u8, RunError> {
    let (cfg, bin_dir, _) = load(config_path)?;
    let names = ServiceNames::new(&cfg.prefix).map_err(ConfigError::from)?;
    std::fs::create_dir_all(&cfg.log_dir).map_err(|source| RunError::LogDir {
        path: cfg.log_dir.clone(),
        source,
    })?;
    // Stale resources of processes killed before this start (a previous launcher's children).
    let cleaned = ipc_types::services::clean_dead_nodes();
    let mut ports = Ports::open(&names)?;
    let stop = StopRequest::install(&ports.node)?;
    let mut slots: Vec<Slot> = children(&cfg, &bin_dir)
        .into_iter()
        .map(|spec| Slot::new(spec, cfg.restart.clone()))
        .collect();
    info!(
        config = %config_path.display(),
        prefix = cfg.prefix,
        log_dir = %cfg.log_dir.display(),
        stale_nodes_cleaned = cleaned,
        pid = std::process::id(),
        "launcher started"
    );

    let mut notifier = Notifier::from_env();
    let mut seen = Seen::default();
    let origin = Instant::now();
    // iceoryx2's wait also ends on a termination request.
    while ports.node.wait(TICK).is_ok() && !stop.requested() {
        let now = origin.elapsed();
        ports.credit_heartbeats(&mut slots, now);
        if slots.iter().all(Slot::is_settled) {
            notifier.ready();
        }
        notifier.tick(Instant::now());
        ports.observe_telemetry(&mut seen);
        for slot in &mut slots {
            slot.supervise(now, &cfg.failsafe)?;
        }
    }
    info!(signal = stop.signal(), "stopping");
    notifier.stopping();
    let grace = secs(cfg.shutdown.grace_s);
    // Controller first: it writes its checkpoint, and its last summaries reach the supervisor.
    for slot in &mut slots {
        slot.stop(grace)?;
    }
    let cleaned = ipc_types::services::clean_dead_nodes();
    info!(
        stale_nodes_cleaned = cleaned,
        controller_step = seen.step,
        controller_mission_time_s = seen.mission_time_s,
        controller_worst_period_ms = seen.worst_period_ms,
        controller_deadline_overruns = seen.deadline_overruns,
        "launcher stopped"
    );
    Ok(EXIT_OK)
}

/// The launcher's node and what it receives: every child's heartbeats, the controller's
/// telemetry.
struct Ports {
    node: Node<ipc::Service>,
    heartbeats: Heartbeats,
    telemetry: Inbox<ipc_types::Telemetry>,
}

impl Ports {
    fn open(names: &ServiceNames) -> Result<Self, RunError> {
        let node = NodeBuilder::new().create::<ipc::Service>().map_err(|e| {
            RunError::Ipc(format!(
                "cannot create a node (is /dev/shm writable?): {e:?}"
            ))
        })?;
        let heartbeats = Heartbeats::new(&node, names).map_err(|e| RunError::Ipc(e.to_string()))?;
        let telemetry = ipc_types::services::TELEMETRY
            .inbox(&node, names, ipc_types::services::WATCH_BUFFER)
            .map_err(|e| RunError::Ipc(e.to_string()))?;
        Ok(Self {
            node,
            heartbeats,
            telemetry,
        })
    }

    /// Credits every heartbeat received since the last tick to the slot of its role.
    fn credit_heartbeats(&mut self, slots: &mut [Slot], now: Duration) {
        match self.heartbeats.drain() {
            Ok(beats) => {
                for (role, pid, state) in beats {
                    for s in slots.iter_mut() {
                        s.credit(role, pid, state, now);
                    }
                }
            }
            Err(e) => warn!(error = %e, "cannot read heartbeats"),
        }
    }

    fn observe_telemetry(&mut self, seen: &mut Seen) {
        while let Ok(Some(t)) = self.telemetry.receive() {
            seen.observe(&t);
        }
    }
}

/// SIGTERM and SIGINT, each setting its own flag.
struct StopRequest {
    term: Arc<AtomicBool>,
    int: Arc<AtomicBool>,
}

impl StopRequest {
    /// Registered after iceoryx2's own handler, which its first `wait` installs (replacing any
    /// handler before it: a SIGINT was then seen only by iceoryx2 and logged as SIGTERM), so
    /// that the two are chained and each signal sets its own flag. A signal before this point
    /// is a request to stop, of unknown kind: it reads as SIGTERM.
    fn install(node: &Node<ipc::Service>) -> Result<Self, RunError> {
        let early = node.wait(Duration::ZERO).is_err();
        let term = Arc::new(AtomicBool::new(early));
        let int = Arc::new(AtomicBool::new(false));
        signal_hook::flag::register(signal_hook::consts::SIGTERM, Arc::clone(&term))
            .map_err(RunError::Signals)?;
        signal_hook::flag::register(signal_hook::consts::SIGINT, Arc::clone(&int))
            .map_err(RunError::Signals)?;
        Ok(Self { term, int })
    }

    fn requested(&self) -> bool {
        self.term.load(Ordering::Relaxed) || self.int.load(Ordering::Relaxed)
    }

    /// The signal that asked to stop, for the log.
    fn signal(&self) -> &'static str {
        if self.int.load(Ordering::Relaxed) {
            "SIGINT"
        } else {
            "SIGTERM"
        }
    }
}

/// What the launcher saw of the controller's telemetry, over all its incarnations (for the
/// shutdown record: the worst control period while faults happened).
#[derive(Debug, Default)]
struct Seen {
    step: u64,
    mission_time_s: f64,
    /// Worst compute time of one control period, ms.
    worst_period_ms: f32,
    /// The latest incarnation's deadline overruns.
    deadline_overruns: u64,
}

impl Seen {
    fn observe(&mut self, t: &ipc_types::Telemetry) {
        self.step = t.step;
        self.mission_time_s = t.mission_time_s;
        if t.worst_period_ms.is_finite() {
            self.worst_period_ms = self.worst_period_ms.max(t.worst_period_ms);
        }
        self.deadline_overruns = t.counters.deadline_overruns;
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::*;

    /// `astrea run --check` and the start share `load`: what it refuses, both refuse.
    #[test]
    fn check_refuses_a_misspelt_mode_naming_the_file_the_key_and_the_allowed_values() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("astrea.toml");
        std::fs::write(&path, "[controller]\nmode = \"supervized\"\n").unwrap();
        let err = check(&path).unwrap_err();
        assert_eq!(err.exit_code(), EXIT_CONFIG);
        assert_eq!(
            err.to_string(),
            format!(
                "{}: controller.mode = \"supervized\" is not one of: auto, supervised \
                 (line 2, column 8)",
                path.display()
            )
        );
    }

    /// Regression: `--check` said ok to a `log_dir` that is a file; the start then exited 3.
    #[test]
    fn check_refuses_a_log_dir_that_is_a_file_as_unavailable() {
        let dir = tempfile::tempdir().unwrap();
        let (path, logs, bins) = (
            dir.path().join("astrea.toml"),
            dir.path().join("logs"),
            dir.path().join("bin"),
        );
        std::fs::write(&logs, "").unwrap();
        std::fs::create_dir(&bins).unwrap();
        for b in ["rl-controller", "llm-supervisor"] {
            std::fs::write(bins.join(b), "").unwrap();
        }
        std::fs::write(
            &path,
            format!(
                "log_dir = {:?}\nbin_dir = {:?}\n[controller]\ncpus = \"any\"\n\
                 [supervisor]\ncpus = \"any\"\nbackend = \"mock\"\n",
                logs.display().to_string(),
                bins.display().to_string()
            ),
        )
        .unwrap();
        let err = check(&path).unwrap_err();
        assert_eq!(err.exit_code(), EXIT_UNAVAILABLE, "{err}");
        assert!(
            err.to_string()
                .contains(&format!("log_dir {}: ", logs.display())),
            "{err}"
        );
    }

    #[test]
    fn check_names_the_file_and_the_key_of_a_value_out_of_range() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("astrea.toml");
        std::fs::write(
            &path,
            "[controller]\ncpus = \"any\"\nstartup_timeout_s = 0.0\n",
        )
        .unwrap();
        let err = check(&path).unwrap_err();
        assert_eq!(err.exit_code(), EXIT_CONFIG);
        assert_eq!(
            err.to_string(),
            format!(
                "{}: controller.startup_timeout_s: must be a number of seconds > 0",
                path.display()
            )
        );
    }
}
