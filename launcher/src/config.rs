//! The configuration of `astrea run`: one TOML file, unknown keys are errors, every field has a
//! documented default. Examples: `launcher/config/sim.toml` (runnable here) and
//! `launcher/config/payload.toml` (the sysfs plant on the payload).
//!
//! [`Config::load`] parses the file and [`Config::validate`] checks it against this machine (the
//! pinned CPUs exist, the model file and the binaries are there), so a bad file gives one clear
//! error before anything is spawned. Relative paths are taken from the working directory, like
//! every other ASTREA command (the systemd unit sets `WorkingDirectory=`).
//!
//! Each table has one `Default` impl, which is where its defaults live (`#[serde(default)]`
//! fills every key the file leaves out from it).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::Deserialize;

/// A configuration that cannot be used. Nothing has been spawned when this is returned.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file cannot be read.
    #[error("cannot read the config file {path}: {source}")]
    Read {
        /// The file.
        path: PathBuf,
        /// Cause.
        source: std::io::Error,
    },
    /// Not valid TOML, an unknown key, or a value of the wrong type.
    #[error("bad config file {path}: {message}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// toml's message, with line and column.
        message: String,
    },
    /// A pinned or managed CPU this launcher may not run on (or that does not exist).
    #[error(
        "{field}: CPU {cpu} is not available on this machine (available: {available:?}); \
         fix the list or run on the payload"
    )]
    NoSuchCpu {
        /// Which setting named it.
        field: &'static str,
        /// The CPU.
        cpu: usize,
        /// The CPUs this process may use.
        available: Vec<usize>,
    },
    /// The supervisor's model file is missing.
    #[error(
        "supervisor.model: {path} does not exist; run scripts/bootstrap to fetch SmolLM2, or \
         point it at a GGUF file"
    )]
    MissingModel {
        /// The path as configured.
        path: PathBuf,
    },
    /// A binary to spawn is missing.
    #[error("{name} not found at {path}: build it with `cargo build --release` or set bin_dir")]
    MissingBinary {
        /// Program name.
        name: String,
        /// Where it was looked for.
        path: PathBuf,
    },
    /// A value out of its range.
    #[error("{field}: {message}")]
    Invalid {
        /// The setting, as its dotted TOML path.
        field: String,
        /// What is wrong with it.
        message: String,
    },
    /// The service prefix is not usable.
    #[error("prefix: {0}")]
    Prefix(#[from] ipc_types::services::ServicePrefixError),
}

/// The whole file.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    /// Prefix of every iceoryx2 service name. Default `"astrea"`.
    pub prefix: String,
    /// Directory for the children's log files (`rl-controller.log`, `llm-supervisor.log`,
    /// appended across restarts). Default `"target/astrea-run"`.
    pub log_dir: PathBuf,
    /// Directory of the `rl-controller` and `llm-supervisor` binaries. Default: none, meaning
    /// `$ASTREA_BIN_DIR`, else the directory of the `astrea` executable.
    pub bin_dir: Option<PathBuf>,
    /// The RL controller. Default: every default of [`ControllerConfig`].
    pub controller: ControllerConfig,
    /// The LLM supervisor. Default: every default of [`SupervisorConfig`].
    pub supervisor: SupervisorConfig,
    /// Restart policy, the same for both children (each keeps its own count). Default: every
    /// default of [`RestartConfig`].
    pub restart: RestartConfig,
    /// The state the managed cores are put in when the controller dies on real hardware.
    /// Default: every default of [`FailsafeConfig`].
    pub failsafe: FailsafeConfig,
    /// Shutdown on SIGTERM/SIGINT. Default: every default of [`ShutdownConfig`].
    pub shutdown: ShutdownConfig,
}

impl Default for Config {
    fn default() -> Self {
        Self {
            prefix: ipc_types::services::DEFAULT_PREFIX.to_owned(),
            log_dir: PathBuf::from("target/astrea-run"),
            bin_dir: None,
            controller: ControllerConfig::default(),
            supervisor: SupervisorConfig::default(),
            restart: RestartConfig::default(),
            failsafe: FailsafeConfig::default(),
            shutdown: ShutdownConfig::default(),
        }
    }
}

/// Where and how a child runs: CPUs, priority, environment, liveness.
#[derive(Debug, Clone, PartialEq)]
pub struct Placement {
    /// CPUs the child is pinned to (empty: not pinned).
    pub cpus: Vec<usize>,
    /// Nice value, -20 (favoured) to 19.
    pub nice: i32,
    /// SCHED_FIFO priority 1–99, or 0 for the normal scheduler.
    pub fifo_priority: i32,
    /// Extra environment variables.
    pub env: BTreeMap<String, String>,
    /// Seconds without a heartbeat after which a running child is treated as dead.
    pub heartbeat_timeout_s: f64,
    /// Seconds a new child may take to send its first heartbeat.
    pub startup_timeout_s: f64,
}

/// The plant the controller drives.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PlantKind {
    /// The RC simulator.
    Sim,
    /// This Linux machine through sysfs (the fail-safe applies on the controller's death).
    Sysfs,
}

impl PlantKind {
    fn as_arg(self) -> &'static str {
        match self {
            Self::Sim => "sim",
            Self::Sysfs => "sysfs",
        }
    }
}

/// `[controller]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ControllerConfig {
    /// `"sim"` or `"sysfs"`. Default `"sim"`.
    pub plant: PlantKind,
    /// Simulated environment, `"iss"` or `"ground"` (sim only). Default `"iss"`.
    pub scenario: String,
    /// `"auto"` or `"supervised"`. Default `"supervised"`.
    pub mode: String,
    /// `"max"` or simulated seconds per wall second (sim only). Default `"1"` (real time).
    pub speed: String,
    /// Seed. Default 0.
    pub seed: u64,
    /// Checkpoint directory: a restarted controller resumes from it. Default
    /// `"target/astrea-run/checkpoint"`.
    pub checkpoint_dir: PathBuf,
    /// The controller's own TOML file (`--config`), e.g. `rl-controller/config/controller.toml`.
    /// Default: none.
    pub config: Option<PathBuf>,
    /// When an accepted α takes effect (`--latency`). Default: none (the controller's `real`).
    pub latency: Option<String>,
    /// Further arguments passed verbatim. Default `[]`.
    pub extra_args: Vec<String>,
    /// CPUs to pin to. Default `[0]` (the paper pins ASTREA to core 0).
    pub cpus: Vec<usize>,
    /// Nice value. Default -10 (wins core 0 against the supervisor).
    pub nice: i32,
    /// SCHED_FIFO priority (1–99) where permitted, 0 for none. Default 0.
    pub fifo_priority: i32,
    /// Extra environment. Default `{}`.
    pub env: BTreeMap<String, String>,
    /// Heartbeat timeout, s. Default 5.
    pub heartbeat_timeout_s: f64,
    /// First-heartbeat timeout, s (loading libtorch, a checkpoint). Default 60.
    pub startup_timeout_s: f64,
}

impl Default for ControllerConfig {
    fn default() -> Self {
        Self {
            plant: PlantKind::Sim,
            scenario: "iss".to_owned(),
            mode: "supervised".to_owned(),
            speed: "1".to_owned(),
            seed: 0,
            checkpoint_dir: PathBuf::from("target/astrea-run/checkpoint"),
            config: None,
            latency: None,
            extra_args: Vec::new(),
            cpus: vec![0],
            nice: -10,
            fifo_priority: 0,
            env: BTreeMap::new(),
            heartbeat_timeout_s: 5.0,
            startup_timeout_s: 60.0,
        }
    }
}

/// `[supervisor]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SupervisorConfig {
    /// Start the supervisor at all (false: the RL-only baseline). Default true.
    pub enabled: bool,
    /// `"llama"`, `"rules"` or `"mock"`. Default `"llama"`.
    pub backend: String,
    /// GGUF file (llama only; checked to exist). Default
    /// `"models/SmolLM2-135M-Instruct.Q4_1.gguf"`.
    pub model: PathBuf,
    /// Window, minutes of mission time. Default 15 (the ISS short cycle).
    pub window_min: f64,
    /// Further arguments passed verbatim (e.g. `["--mock-script", "increase:0.5"]`). Default `[]`.
    pub extra_args: Vec<String>,
    /// CPUs to pin to. Default `[0]`.
    pub cpus: Vec<usize>,
    /// Nice value. Default 10 (yields core 0 to the controller).
    pub nice: i32,
    /// SCHED_FIFO priority (1–99) where permitted, 0 for none. Default 0.
    pub fifo_priority: i32,
    /// Extra environment. Default `{}`.
    pub env: BTreeMap<String, String>,
    /// Heartbeat timeout, s (it beats while inferring, from its main loop). Default 5.
    pub heartbeat_timeout_s: f64,
    /// Time from spawn to the first heartbeat, s (the supervisor beats `Starting` while it loads
    /// the model, so the heartbeat timeout covers the load itself). Default 60.
    pub startup_timeout_s: f64,
}

impl Default for SupervisorConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            backend: "llama".to_owned(),
            model: PathBuf::from("models/SmolLM2-135M-Instruct.Q4_1.gguf"),
            window_min: 15.0,
            extra_args: Vec::new(),
            cpus: vec![0],
            nice: 10,
            fifo_priority: 0,
            env: BTreeMap::new(),
            heartbeat_timeout_s: 5.0,
            startup_timeout_s: 60.0,
        }
    }
}

/// `[restart]`: exponential backoff with an intensity cap (see [`crate::restart`]).
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct RestartConfig {
    /// First restart delay, s. Default 0.5.
    pub initial_delay_s: f64,
    /// Each further quick death multiplies the delay by this. Default 2.
    pub multiplier: f64,
    /// Largest backoff delay, s. Default 30.
    pub max_delay_s: f64,
    /// More than this many restarts within `period_s`… Default 5 (systemd's burst).
    pub intensity: u32,
    /// …seconds… Default 60.
    pub period_s: f64,
    /// …and the next restart waits this long, s (never a busy loop). Default 300.
    pub slow_delay_s: f64,
    /// A child that ran this long resets its backoff, s. Default 60.
    pub stable_after_s: f64,
    /// Least delay after the supervisor exits with code 3 (model unavailable), s. Default 60.
    pub model_unavailable_delay_s: f64,
}

impl Default for RestartConfig {
    fn default() -> Self {
        Self {
            initial_delay_s: 0.5,
            multiplier: 2.0,
            max_delay_s: 30.0,
            intensity: 5,
            period_s: 60.0,
            slow_delay_s: 300.0,
            stable_after_s: 60.0,
            model_unavailable_delay_s: 60.0,
        }
    }
}

/// `[failsafe]`: on the controller's death with the sysfs plant, every managed CPU is set online
/// at its lowest available frequency before the controller is restarted.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct FailsafeConfig {
    /// Root under which `sys/devices/system/cpu` is found. Default `"/"` (a test uses a fake
    /// tree in a temporary directory).
    pub sysfs_root: PathBuf,
    /// The managed CPUs. Default 1–15 (core 0 runs ASTREA).
    pub managed_cpus: Vec<usize>,
}

impl Default for FailsafeConfig {
    fn default() -> Self {
        Self {
            sysfs_root: PathBuf::from("/"),
            managed_cpus: (1..16).collect(),
        }
    }
}

/// `[shutdown]`.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct ShutdownConfig {
    /// How long each child may take after SIGTERM before SIGKILL, s. Default 10 (the controller
    /// writes a checkpoint).
    pub grace_s: f64,
}

impl Default for ShutdownConfig {
    fn default() -> Self {
        Self { grace_s: 10.0 }
    }
}

impl Config {
    /// Reads and parses `path` (no checks against the machine: see [`Config::validate`]).
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
            path: path.to_path_buf(),
            source,
        })?;
        Self::parse(&text, path)
    }

    /// Parses TOML text; `path` is for messages.
    pub fn parse(text: &str, path: &Path) -> Result<Self, ConfigError> {
        toml::from_str(text).map_err(|e| ConfigError::Parse {
            path: path.to_path_buf(),
            message: e.to_string(),
        })
    }

    /// Checks the file against this machine: `available` are the CPUs this process may run on,
    /// `bin_dir` where the binaries are.
    pub fn validate(&self, available: &[usize], bin_dir: &Path) -> Result<(), ConfigError> {
        ipc_types::ServiceNames::new(&self.prefix)?;
        let check_cpus = |field: &'static str, cpus: &[usize]| match cpus
            .iter()
            .find(|c| !available.contains(c))
        {
            Some(&cpu) => Err(ConfigError::NoSuchCpu {
                field,
                cpu,
                available: available.to_vec(),
            }),
            None => Ok(()),
        };
        check_cpus("controller.cpus", &self.controller.cpus)?;
        check_placement("controller", &self.controller.placement())?;
        check_binary(bin_dir, "rl-controller")?;
        if self.controller.plant == PlantKind::Sysfs {
            check_cpus("failsafe.managed_cpus", &self.failsafe.managed_cpus)?;
        }
        if self.supervisor.enabled {
            check_cpus("supervisor.cpus", &self.supervisor.cpus)?;
            check_placement("supervisor", &self.supervisor.placement())?;
            check_binary(bin_dir, "llm-supervisor")?;
            if self.supervisor.backend == "llama" && !self.supervisor.model.is_file() {
                return Err(ConfigError::MissingModel {
                    path: self.supervisor.model.clone(),
                });
            }
            if !(self.supervisor.window_min.is_finite() && self.supervisor.window_min > 0.0) {
                return Err(invalid("supervisor.window_min", "must be > 0"));
            }
        }
        let r = &self.restart;
        let positive = [
            ("restart.initial_delay_s", r.initial_delay_s),
            ("restart.max_delay_s", r.max_delay_s),
            ("restart.period_s", r.period_s),
            ("restart.slow_delay_s", r.slow_delay_s),
            ("restart.stable_after_s", r.stable_after_s),
            ("shutdown.grace_s", self.shutdown.grace_s),
        ];
        for (field, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(invalid(field, "must be a number of seconds > 0"));
            }
        }
        if !(r.multiplier.is_finite() && r.multiplier >= 1.0) {
            return Err(invalid("restart.multiplier", "must be ≥ 1"));
        }
        if !(r.model_unavailable_delay_s.is_finite() && r.model_unavailable_delay_s >= 0.0) {
            return Err(invalid("restart.model_unavailable_delay_s", "must be ≥ 0"));
        }
        Ok(())
    }
}

fn invalid(field: impl Into<String>, message: &str) -> ConfigError {
    ConfigError::Invalid {
        field: field.into(),
        message: message.to_owned(),
    }
}

fn check_binary(bin_dir: &Path, name: &str) -> Result<(), ConfigError> {
    let path = bin_dir.join(name);
    if path.is_file() {
        Ok(())
    } else {
        Err(ConfigError::MissingBinary {
            name: name.to_owned(),
            path,
        })
    }
}

/// The placement of the child configured in table `table` (`controller` or `supervisor`);
/// errors name the key.
fn check_placement(table: &str, p: &Placement) -> Result<(), ConfigError> {
    if !(-20..=19).contains(&p.nice) {
        return Err(invalid(
            format!("{table}.nice"),
            "must be between -20 and 19",
        ));
    }
    if !(0..=99).contains(&p.fifo_priority) {
        return Err(invalid(
            format!("{table}.fifo_priority"),
            "must be 0 (none) or 1 to 99",
        ));
    }
    for (key, v) in [
        ("heartbeat_timeout_s", p.heartbeat_timeout_s),
        ("startup_timeout_s", p.startup_timeout_s),
    ] {
        if !(v.is_finite() && v > 0.0) {
            return Err(invalid(
                format!("{table}.{key}"),
                "must be a number of seconds > 0",
            ));
        }
    }
    Ok(())
}

impl ControllerConfig {
    /// CPUs, priority, environment and liveness of the controller.
    pub fn placement(&self) -> Placement {
        Placement {
            cpus: self.cpus.clone(),
            nice: self.nice,
            fifo_priority: self.fifo_priority,
            env: self.env.clone(),
            heartbeat_timeout_s: self.heartbeat_timeout_s,
            startup_timeout_s: self.startup_timeout_s,
        }
    }

    /// The controller's command line (without `--prefix` and `--log-format`).
    pub fn args(&self) -> Vec<String> {
        let mut v: Vec<String> = vec![
            "--plant".into(),
            self.plant.as_arg().into(),
            "--mode".into(),
            self.mode.clone(),
            "--seed".into(),
            self.seed.to_string(),
            "--checkpoint-dir".into(),
            self.checkpoint_dir.display().to_string(),
        ];
        if self.plant == PlantKind::Sim {
            v.extend([
                "--scenario".into(),
                self.scenario.clone(),
                "--speed".into(),
                self.speed.clone(),
            ]);
        }
        if let Some(c) = &self.config {
            v.extend(["--config".into(), c.display().to_string()]);
        }
        if let Some(l) = &self.latency {
            v.extend(["--latency".into(), l.clone()]);
        }
        v.extend(self.extra_args.iter().cloned());
        v
    }
}

impl SupervisorConfig {
    /// CPUs, priority, environment and liveness of the supervisor.
    pub fn placement(&self) -> Placement {
        Placement {
            cpus: self.cpus.clone(),
            nice: self.nice,
            fifo_priority: self.fifo_priority,
            env: self.env.clone(),
            heartbeat_timeout_s: self.heartbeat_timeout_s,
            startup_timeout_s: self.startup_timeout_s,
        }
    }

    /// The supervisor's command line (without `--prefix` and `--log-format`).
    pub fn args(&self) -> Vec<String> {
        let mut v: Vec<String> = vec![
            "--backend".into(),
            self.backend.clone(),
            "--window-min".into(),
            self.window_min.to_string(),
        ];
        if self.backend == "llama" {
            v.extend(["--model".into(), self.model.display().to_string()]);
        }
        v.extend(self.extra_args.iter().cloned());
        v
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::*;

    fn parse(text: &str) -> Result<Config, ConfigError> {
        Config::parse(text, Path::new("test.toml"))
    }

    fn bins() -> tempfile::TempDir {
        let dir = tempfile::tempdir().unwrap();
        for b in ["rl-controller", "llm-supervisor"] {
            std::fs::write(dir.path().join(b), "").unwrap();
        }
        dir
    }

    #[test]
    fn an_empty_file_is_all_defaults() {
        let c = parse("").unwrap();
        assert_eq!(c, Config::default());
        assert_eq!(c.prefix, "astrea");
        assert_eq!(c.controller.cpus, vec![0]);
        assert!(
            c.controller.nice < c.supervisor.nice,
            "controller wins core 0"
        );
        assert_eq!(c.restart, RestartConfig::default());
        assert_eq!(c.failsafe.managed_cpus.len(), 15);
    }

    #[test]
    fn a_table_left_half_empty_takes_the_rest_from_its_default() {
        let c = parse("[controller]\nseed = 7\n[restart]\nintensity = 9\n").unwrap();
        assert_eq!(
            c.controller,
            ControllerConfig {
                seed: 7,
                ..ControllerConfig::default()
            }
        );
        assert_eq!(
            c.restart,
            RestartConfig {
                intensity: 9,
                ..RestartConfig::default()
            }
        );
    }

    #[test]
    fn an_unknown_key_is_an_error_naming_it() {
        let err = parse("[controller]\nnicenes = 3\n").unwrap_err();
        assert!(err.to_string().contains("nicenes"), "{err}");
        let err = parse("restrat = 1\n").unwrap_err();
        assert!(err.to_string().contains("restrat"), "{err}");
    }

    #[test]
    fn a_cpu_that_does_not_exist_is_refused() {
        let b = bins();
        let c = parse("[controller]\ncpus = [7]\n[supervisor]\nbackend = \"mock\"\n").unwrap();
        let err = c.validate(&[0, 1], b.path()).unwrap_err();
        assert!(
            matches!(
                err,
                ConfigError::NoSuchCpu {
                    field: "controller.cpus",
                    cpu: 7,
                    ..
                }
            ),
            "{err}"
        );
    }

    #[test]
    fn a_missing_model_is_refused() {
        let b = bins();
        let c = parse("[supervisor]\nmodel = \"/nonexistent.gguf\"\n").unwrap();
        let err = c.validate(&[0], b.path()).unwrap_err();
        assert!(matches!(err, ConfigError::MissingModel { .. }), "{err}");
        assert!(err.to_string().contains("/nonexistent.gguf"));
    }

    #[test]
    fn a_mock_supervisor_needs_no_model_and_a_bad_nice_is_refused() {
        let b = bins();
        let c = parse("[supervisor]\nbackend = \"mock\"\nmodel = \"/nonexistent\"\n").unwrap();
        c.validate(&[0], b.path()).unwrap();
        let c = parse("[supervisor]\nbackend = \"mock\"\nnice = 40\n").unwrap();
        let err = c.validate(&[0], b.path()).unwrap_err();
        assert!(err.to_string().starts_with("supervisor.nice: "), "{err}");
    }

    #[test]
    fn a_zero_timeout_is_refused_under_its_own_key() {
        let b = bins();
        for (table, text) in [
            (
                "controller",
                "[supervisor]\nbackend = \"mock\"\n[controller]\n",
            ),
            ("supervisor", "[supervisor]\nbackend = \"mock\"\n"),
        ] {
            for key in ["heartbeat_timeout_s", "startup_timeout_s"] {
                let c = parse(&format!("{text}{key} = 0.0\n")).unwrap();
                let err = c.validate(&[0], b.path()).unwrap_err();
                assert_eq!(
                    err.to_string(),
                    format!("{table}.{key}: must be a number of seconds > 0"),
                );
            }
        }
    }

    #[test]
    fn the_shipped_configs_parse() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("config");
        for f in ["sim.toml", "payload.toml"] {
            Config::load(&dir.join(f)).unwrap_or_else(|e| panic!("{f}: {e}"));
        }
        let sim = Config::load(&dir.join("sim.toml")).unwrap();
        assert_eq!(sim.controller.plant, PlantKind::Sim);
        let payload = Config::load(&dir.join("payload.toml")).unwrap();
        assert_eq!(payload.controller.plant, PlantKind::Sysfs);
    }

    /// sim.toml says every value it shows is the default: it is the documentation of
    /// the defaults, so it must agree with the `Default` impls.
    #[test]
    fn sim_toml_shows_the_defaults() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("config");
        let sim = Config::load(&dir.join("sim.toml")).unwrap();
        assert_eq!(sim, Config::default());
    }

    #[test]
    fn args_carry_the_settings() {
        let c = parse("[controller]\nspeed = \"20\"\nextra_args = [\"--hours\", \"1\"]\n").unwrap();
        let a = c.controller.args();
        assert!(a.windows(2).any(|w| w == ["--speed", "20"]));
        assert!(a.ends_with(&["--hours".to_owned(), "1".to_owned()]));
        let s = c.supervisor.args();
        assert!(s.windows(2).any(|w| w[0] == "--model"));
    }
}
