//! The configuration of `astrea run`: one TOML file, unknown keys are errors, every field has a
//! documented default. Examples: `launcher/config/sim.toml` (runnable here) and
//! `launcher/config/payload.toml` (the sysfs plant on the payload).
//!
//! [`Config::load`] parses the file and [`Config::validate`] checks it against this machine (the
//! pinned CPUs exist, the binaries are there, the log directory can be made), so a bad file gives one clear
//! error before anything is spawned. The settings the children take as words (`plant`, `mode`,
//! `scenario`, `speed`, `latency`, `backend`) are typed and checked while parsing: a value the
//! child would refuse is refused here, with the file, the key, the value and what is allowed.
//! Relative paths are taken from the working directory, like every other ASTREA command (the
//! systemd unit sets `WorkingDirectory=`).
//!
//! Each table has one `Default` impl, which is where its defaults live (`#[serde(default)]`
//! fills every key the file leaves out from it).
//!
//! This file holds the tables, their defaults and the checks; the typed values are in
//! `values.rs`, [`ConfigError`] and the placing of a toml error on its key in `error.rs`.

mod error;
mod values;

#[cfg(test)]
mod tests;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::Deserialize;

pub use error::ConfigError;
use error::placed;
pub use values::{Backend, LatencyModel, Mode, PlantKind, Scenario, Speed};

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
    /// CPUs the child is pinned to (empty: not pinned, `"any"` in the file).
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

/// `[controller]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ControllerConfig {
    /// `"sim"` or `"sysfs"`. Default `"sim"`.
    pub plant: PlantKind,
    /// Simulated environment, `"iss"` or `"ground"` (sim only). Default `"iss"`.
    pub scenario: Scenario,
    /// `"auto"` or `"supervised"`. Default `"supervised"`.
    pub mode: Mode,
    /// `"max"` or simulated seconds per wall second (sim only). Default `"1"` (real time).
    pub speed: Speed,
    /// Seed. Default 0.
    pub seed: u64,
    /// Checkpoint directory: a restarted controller resumes from it. Default
    /// `"target/astrea-run/checkpoint"`.
    pub checkpoint_dir: PathBuf,
    /// The controller's own TOML file (`--config`), e.g. `rl-controller/config/controller.toml`.
    /// Default: none.
    pub config: Option<PathBuf>,
    /// When an accepted α takes effect (`--latency`): `real`, `fixed:<s>`, `scale:<k>`,
    /// `paper` or `paper:<k>`. Default: none (the controller's `real`).
    #[serde(deserialize_with = "values::latency")]
    pub latency: Option<LatencyModel>,
    /// Further arguments passed verbatim. Default `[]`.
    pub extra_args: Vec<String>,
    /// CPUs to pin to, at least one, or `"any"` (not pinned). Default `[0]` (the paper pins
    /// ASTREA to core 0).
    #[serde(deserialize_with = "values::cpus")]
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
            scenario: Scenario::Iss,
            mode: Mode::Supervised,
            speed: Speed::REAL_TIME,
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
    /// `"llama"`, `"openai"`, `"rules"`, `"random"` or `"mock"`. Default `"llama"`.
    pub backend: Backend,
    /// The lever it moves: `"alpha"` (default), `"cost-target"`, `"utilisation-weight"`,
    /// `"safety-weight"` (every backend moves every lever; the LLM with the lever's own
    /// prompts, `prompts/levers-v2`).
    pub lever: child_args::Lever,
    /// GGUF file (llama only; checked by `llm-supervisor --check-config`: present, GGUF).
    /// Default: `$ASTREA_MODELS_DIR/SmolLM2-135M-Instruct.Q4_1.gguf`, else that file under
    /// `models/` in the working directory, else in the installation's `models/` (above the
    /// binaries).
    pub model: PathBuf,
    /// Directory of the prompt cache (llama only): the system prompt's computed state, loaded
    /// at a restart instead of decoded again (`llm-supervisor --prompt-cache`). Default: none.
    pub prompt_cache: Option<PathBuf>,
    /// Window, minutes of mission time. Default 15 (the ISS short cycle; one orbit is 90).
    pub window_min: f64,
    /// Further arguments passed verbatim (e.g. `["--mock-script", "increase:0.5"]`). Default `[]`.
    pub extra_args: Vec<String>,
    /// CPUs to pin to, at least one, or `"any"` (not pinned). Default `[0]`.
    #[serde(deserialize_with = "values::cpus")]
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
            backend: Backend::Llama,
            lever: child_args::Lever::Alpha,
            model: ipc_types::paths::default_model(),
            prompt_cache: None,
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

    /// Parses TOML text; `path` is for messages. An error at a key or a value names the key by
    /// its dotted path (`controller.mode`), the value as written and what is allowed.
    pub fn parse(text: &str, path: &Path) -> Result<Self, ConfigError> {
        toml::from_str(text).map_err(|e| placed(text, path, &e))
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
        check_extra_args(
            "controller",
            &self.controller.controller_args().to_argv(),
            &self.controller.extra_args,
        )?;
        check_binary(bin_dir, "rl-controller")?;
        if self.controller.plant == PlantKind::Sysfs {
            // The fail-safe writes under its sysfs root: the CPUs must exist in that tree (this
            // machine's own under `/`, a twin's or a test's elsewhere).
            let root = &self.failsafe.sysfs_root;
            if !root.join(thermal_plant::sysfs::CPU_DIR).is_dir() {
                return Err(ConfigError::NoSysfsTree { root: root.clone() });
            }
            let present = cpus_under(root);
            if let Some(&cpu) = self
                .failsafe
                .managed_cpus
                .iter()
                .find(|c| !present.contains(c))
            {
                return Err(ConfigError::NoSuchCpu {
                    field: "failsafe.managed_cpus",
                    cpu,
                    available: present,
                });
            }
        }
        if self.supervisor.enabled {
            check_cpus("supervisor.cpus", &self.supervisor.cpus)?;
            check_placement("supervisor", &self.supervisor.placement())?;
            check_extra_args(
                "supervisor",
                &self.supervisor.supervisor_args().to_argv(),
                &self.supervisor.extra_args,
            )?;
            check_binary(bin_dir, "llm-supervisor")?;
            // The model file is the supervisor's to judge (`llm-supervisor --check-config`,
            // asked by `astrea run` after this check): one code path decides what loads.
            if !(self.supervisor.window_min.is_finite() && self.supervisor.window_min > 0.0) {
                return Err(invalid(
                    "supervisor.window_min",
                    "must be a number of minutes > 0",
                ));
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
        check_log_dir(&self.log_dir)
    }
}

/// That `log_dir` is a directory this process may write in, or can be made: its nearest
/// existing ancestor (the working directory for a relative path) is a directory it may write
/// in. Nothing is created (`astrea run` creates it after every check has passed).
fn check_log_dir(log_dir: &Path) -> Result<(), ConfigError> {
    use nix::unistd::{AccessFlags, access};
    let at = nearest_existing(log_dir);
    let refuse = |reason: String| ConfigError::LogDir {
        path: log_dir.to_path_buf(),
        reason,
    };
    if !at.is_dir() {
        return Err(refuse(format!("{} is not a directory", at.display())));
    }
    access(at, AccessFlags::W_OK | AccessFlags::X_OK)
        .map_err(|e| refuse(format!("cannot write in {}: {e}", at.display())))
}

/// Where a directory `d` would be made: `d` itself when it exists, else its nearest existing
/// ancestor (the working directory for a relative path none of whose parts exist). What a
/// check of "can this directory be made" looks at (here and in the lab's run store).
pub fn nearest_existing(d: &Path) -> &Path {
    let mut at = d;
    while !at.exists() {
        match at.parent() {
            Some(p) if !p.as_os_str().is_empty() => at = p,
            _ => return Path::new("."),
        }
    }
    at
}

fn invalid(field: impl Into<String>, message: &str) -> ConfigError {
    ConfigError::Invalid {
        field: field.into(),
        message: message.to_owned(),
    }
}

/// Refuses `extra_args` that repeat a flag the launcher already writes from the table's typed
/// keys (`written`): the child would refuse the repeated flag and never start.
fn check_extra_args(table: &str, written: &[String], extra: &[String]) -> Result<(), ConfigError> {
    let ours: Vec<&str> = written
        .iter()
        .filter_map(|w| child_args::flag_of(w))
        .collect();
    match extra
        .iter()
        .filter_map(|w| child_args::flag_of(w))
        .find(|f| ours.contains(f))
    {
        Some(flag) => Err(invalid(
            format!("{table}.extra_args"),
            &format!(
                "repeats {flag}, which the launcher already passes from the [{table}] keys: \
                 set it there, or drop it from extra_args"
            ),
        )),
        None => Ok(()),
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

    /// The controller's run settings, as the controller's own [`child_args::ControllerArgs`].
    pub fn controller_args(&self) -> child_args::ControllerArgs {
        child_args::ControllerArgs {
            plant: self.plant,
            scenario: self.scenario,
            mode: self.mode,
            speed: self.speed,
            seed: self.seed,
            checkpoint_dir: Some(self.checkpoint_dir.clone()),
            config: self.config.clone(),
            latency: self.latency.unwrap_or(LatencyModel::Real),
            ..child_args::ControllerArgs::default()
        }
    }

    /// The controller's command line (without `--prefix` and `--log-format`): its settings
    /// through [`child_args::ControllerArgs::to_argv`], then `extra_args` as written.
    pub fn args(&self) -> Vec<String> {
        let mut v = self.controller_args().to_argv();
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

    /// The supervisor's run settings, as the supervisor's own [`child_args::SupervisorArgs`]
    /// (the model and the prompt cache only for the llama backend).
    pub fn supervisor_args(&self) -> child_args::SupervisorArgs {
        child_args::SupervisorArgs {
            backend: self.backend,
            lever: self.lever,
            window_min: self.window_min,
            model: (self.backend == Backend::Llama).then(|| self.model.clone()),
            prompt_cache: self
                .prompt_cache
                .clone()
                .filter(|_| self.backend == Backend::Llama),
            ..child_args::SupervisorArgs::default()
        }
    }

    /// The supervisor's command line (without `--prefix` and `--log-format`): its settings
    /// through [`child_args::SupervisorArgs::to_argv`], then `extra_args` as written.
    pub fn args(&self) -> Vec<String> {
        let mut v = self.supervisor_args().to_argv();
        v.extend(self.extra_args.iter().cloned());
        v
    }
}

/// The CPUs `root/sys/devices/system/cpu/cpuN` holds, ascending.
fn cpus_under(root: &Path) -> Vec<usize> {
    let mut cpus: Vec<usize> = std::fs::read_dir(root.join(thermal_plant::sysfs::CPU_DIR))
        .map(|entries| {
            entries
                .filter_map(Result::ok)
                .filter_map(|e| e.file_name().to_str()?.strip_prefix("cpu")?.parse().ok())
                .collect()
        })
        .unwrap_or_default();
    cpus.sort_unstable();
    cpus
}
