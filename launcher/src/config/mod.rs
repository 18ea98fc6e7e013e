//! The configuration of `astrea run`: one TOML file, unknown keys are errors, every field has a
//! documented default. Examples: `launcher/config/sim.toml` (runnable here) and
//! `launcher/config/payload.toml` (the sysfs plant on the payload).
//!
//! [`Config::load`] parses the file and [`Config::validate`] checks it against this machine (the
//! pinned CPUs exist, the model file and the binaries are there), so a bad file gives one clear
//! error before anything is spawned. The settings the children take as words (`plant`, `mode`,
//! `scenario`, `speed`, `latency`, `backend`) are typed and checked while parsing: a value the
//! child would refuse is refused here, with the file, the key, the value and what is allowed.
//! Relative paths are taken from the working directory, like every other ASTREA command (the
//! systemd unit sets `WorkingDirectory=`).
//!
//! Each table has one `Default` impl, which is where its defaults live (`#[serde(default)]`
//! fills every key the file leaves out from it).

use std::collections::BTreeMap;
use std::fmt;
use std::marker::PhantomData;
use std::ops::Range;
use std::path::{Path, PathBuf};

use ipc_types::latency::LatencyModel;
use serde::Deserialize;
use serde::de::{self, Deserializer, Visitor};
use toml::de::{DeTable, DeValue};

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
    /// Not valid TOML (or an error toml could not place on a key).
    #[error("bad config file {path}: {message}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// toml's message, with line and column.
        message: String,
    },
    /// A key the file may not have (a misspelt or unknown key).
    #[error("{path}: {key}: {message} (line {line}, column {column})")]
    BadKey {
        /// The file.
        path: PathBuf,
        /// The dotted TOML path, e.g. `controller.nicenes`.
        key: String,
        /// What is wrong, e.g. toml's "unknown field" with the keys allowed there.
        message: String,
        /// 1-based line of the key.
        line: usize,
        /// 1-based column of the key.
        column: usize,
    },
    /// A value not allowed for its key: `test.toml: controller.mode = "supervized" is not one
    /// of: auto, supervised (line 2, column 8)`.
    #[error("{path}: {key} = {value} {reason} (line {line}, column {column})")]
    BadValue {
        /// The file.
        path: PathBuf,
        /// The dotted TOML path, e.g. `controller.mode`.
        key: String,
        /// The value as written in the file (strings with their quotes).
        value: String,
        /// Why it is refused and what is allowed, reading on from the value: `is not one of:
        /// auto, supervised`.
        reason: String,
        /// 1-based line of the value.
        line: usize,
        /// 1-based column of the value.
        column: usize,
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

/// How the value checks of this file start their messages, so that an error reads on from the
/// value (`controller.mode = "supervized" is not one of: auto, supervised`). Any other
/// message (toml's own, e.g. a wrong type) is given after "is not valid:".
const IS_NOT_ONE_OF: &str = "is not one of: ";

/// A setting that is one of a fixed set of words; the same words on the child's command line.
trait Choice: Copy + 'static {
    /// Every value, in the order messages list them.
    const ALL: &'static [Self];
    /// The word in the file and on the command line.
    fn word(self) -> &'static str;
}

/// `"a, b, c"`: the allowed words of `T`.
fn words<T: Choice>() -> String {
    T::ALL
        .iter()
        .map(|c| c.word())
        .collect::<Vec<_>>()
        .join(", ")
}

/// Deserializes a [`Choice`] from its word; anything else is refused with the allowed words.
struct ChoiceVisitor<T>(PhantomData<T>);

impl<T: Choice> Visitor<'_> for ChoiceVisitor<T> {
    type Value = T;

    fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "one of: {}", words::<T>())
    }

    fn visit_str<E: de::Error>(self, v: &str) -> Result<T, E> {
        T::ALL
            .iter()
            .copied()
            .find(|c| c.word() == v)
            .ok_or_else(|| E::custom(format!("{IS_NOT_ONE_OF}{}", words::<T>())))
    }
}

/// Defines a [`Choice`] enum with its words: `as_str` and `Display` give the word, `Deserialize`
/// takes exactly those words.
macro_rules! choice {
    (
        $(#[$meta:meta])*
        pub enum $name:ident {
            $( $(#[$vmeta:meta])* $variant:ident => $word:literal, )+
        }
    ) => {
        $(#[$meta])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq)]
        pub enum $name {
            $( $(#[$vmeta])* $variant, )+
        }

        impl $name {
            /// The word in the file, and on the child's command line.
            pub fn as_str(self) -> &'static str {
                match self {
                    $( Self::$variant => $word, )+
                }
            }
        }

        impl Choice for $name {
            const ALL: &'static [Self] = &[$( Self::$variant, )+];
            fn word(self) -> &'static str {
                self.as_str()
            }
        }

        impl fmt::Display for $name {
            fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str(self.as_str())
            }
        }

        impl<'de> Deserialize<'de> for $name {
            fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
                d.deserialize_str(ChoiceVisitor::<Self>(PhantomData))
            }
        }
    };
}

choice! {
    /// `controller.plant`, the controller's `--plant`.
    pub enum PlantKind {
        /// The RC simulator.
        Sim => "sim",
        /// This Linux machine through sysfs (the fail-safe applies on the controller's death).
        Sysfs => "sysfs",
    }
}

choice! {
    /// `controller.scenario`, the controller's `--scenario` (the simulated environment).
    pub enum Scenario {
        /// ISS external payload, 90-minute orbit, 57 °C.
        Iss => "iss",
        /// Fan-cooled ground lab, 60 °C.
        Ground => "ground",
    }
}

choice! {
    /// `controller.mode`, the controller's `--mode`: how α is governed.
    pub enum Mode {
        /// The controller tunes α itself (the RL-only baseline).
        Auto => "auto",
        /// Starts as `auto` and takes each validated supervisor decision.
        Supervised => "supervised",
    }
}

choice! {
    /// `supervisor.backend`, the supervisor's `--backend`.
    pub enum Backend {
        /// A local GGUF model through llama.cpp (`supervisor.model`).
        Llama => "llama",
        /// The system prompt's rules as code.
        Rules => "rules",
        /// Scripted decisions (tests, fault injection).
        Mock => "mock",
    }
}

/// `controller.speed`, the controller's `--speed`: `"max"`, or simulated seconds per wall second
/// (a finite number > 0, as a string or a TOML number). The controller gets it as written.
#[derive(Debug, Clone, PartialEq)]
pub enum Speed {
    /// As fast as the learner allows.
    Max,
    /// This many simulated seconds per wall second (1 = real time).
    Factor {
        /// The factor, finite and > 0.
        factor: f64,
        /// Its spelling in the file (`"1"`, `"0.5"`; a TOML number as Rust prints it).
        text: String,
    },
}

/// What `controller.speed` may be, after [`IS_NOT_ONE_OF`].
const SPEEDS: &str = "max, a number > 0 (simulated seconds per wall second)";

impl Speed {
    /// Real time, the default: `"1"`.
    pub fn real_time() -> Self {
        Self::Factor {
            factor: 1.0,
            text: "1".to_owned(),
        }
    }

    /// The factor, `None` for `max`.
    pub fn factor(&self) -> Option<f64> {
        match self {
            Self::Max => None,
            Self::Factor { factor, .. } => Some(*factor),
        }
    }

    /// The spelling on the controller's command line: `max`, or the factor as written.
    pub fn as_str(&self) -> &str {
        match self {
            Self::Max => "max",
            Self::Factor { text, .. } => text,
        }
    }

    /// `factor` if it is finite and > 0.
    fn from_factor<E: de::Error>(factor: f64, text: String) -> Result<Self, E> {
        if factor.is_finite() && factor > 0.0 {
            Ok(Self::Factor { factor, text })
        } else {
            Err(E::custom(format!("{IS_NOT_ONE_OF}{SPEEDS}")))
        }
    }
}

impl fmt::Display for Speed {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl<'de> Deserialize<'de> for Speed {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl Visitor<'_> for V {
            type Value = Speed;
            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                write!(f, "one of: {SPEEDS}")
            }
            // The controller's own parse: "max", or what `f64::from_str` reads.
            fn visit_str<E: de::Error>(self, v: &str) -> Result<Speed, E> {
                if v == "max" {
                    return Ok(Speed::Max);
                }
                let factor = v
                    .parse::<f64>()
                    .map_err(|_| E::custom(format!("{IS_NOT_ONE_OF}{SPEEDS}")))?;
                Speed::from_factor(factor, v.to_owned())
            }
            fn visit_i64<E: de::Error>(self, v: i64) -> Result<Speed, E> {
                Speed::from_factor(v as f64, v.to_string())
            }
            fn visit_u64<E: de::Error>(self, v: u64) -> Result<Speed, E> {
                Speed::from_factor(v as f64, v.to_string())
            }
            fn visit_f64<E: de::Error>(self, v: f64) -> Result<Speed, E> {
                Speed::from_factor(v, v.to_string())
            }
        }
        d.deserialize_any(V)
    }
}

/// `controller.latency`, the controller's `--latency`: when an accepted α takes effect, checked
/// with the [`LatencyModel`] the controller parses it with. The controller gets it as written.
#[derive(Debug, Clone, PartialEq)]
pub struct Latency {
    model: LatencyModel,
    text: String,
}

/// What `controller.latency` may be, after [`IS_NOT_ONE_OF`] (the forms [`LatencyModel`]
/// parses).
const LATENCIES: &str = "real, fixed:<seconds>, scale:<factor>, paper";

impl Latency {
    /// The model.
    pub fn model(&self) -> LatencyModel {
        self.model
    }

    /// The spelling on the controller's command line, as written in the file.
    pub fn as_str(&self) -> &str {
        &self.text
    }
}

impl fmt::Display for Latency {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl<'de> Deserialize<'de> for Latency {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl Visitor<'_> for V {
            type Value = Latency;
            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                write!(f, "one of: {LATENCIES}")
            }
            fn visit_str<E: de::Error>(self, v: &str) -> Result<Latency, E> {
                match v.parse::<LatencyModel>() {
                    Ok(model) => Ok(Latency {
                        model,
                        text: v.to_owned(),
                    }),
                    Err(_) => Err(E::custom(format!("{IS_NOT_ONE_OF}{LATENCIES}"))),
                }
            }
        }
        d.deserialize_str(V)
    }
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
    /// When an accepted α takes effect (`--latency`): `real`, `fixed:<s>`, `scale:<k>` or
    /// `paper`. Default: none (the controller's `real`).
    pub latency: Option<Latency>,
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
            scenario: Scenario::Iss,
            mode: Mode::Supervised,
            speed: Speed::real_time(),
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
    pub backend: Backend,
    /// GGUF file (llama only; checked to exist). Default
    /// `"models/SmolLM2-135M-Instruct.Q4_1.gguf"`.
    pub model: PathBuf,
    /// Window, minutes of mission time. Default 15 (the ISS short cycle; one orbit is 90).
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
            backend: Backend::Llama,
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
        check_binary(bin_dir, "rl-controller")?;
        if self.controller.plant == PlantKind::Sysfs {
            check_cpus("failsafe.managed_cpus", &self.failsafe.managed_cpus)?;
        }
        if self.supervisor.enabled {
            check_cpus("supervisor.cpus", &self.supervisor.cpus)?;
            check_placement("supervisor", &self.supervisor.placement())?;
            check_binary(bin_dir, "llm-supervisor")?;
            if self.supervisor.backend == Backend::Llama && !self.supervisor.model.is_file() {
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

/// Where in the document a toml error points.
enum Spot {
    /// At a key (e.g. an unknown one).
    Key(String),
    /// At the value of a key.
    Value(String),
}

/// A toml error as a [`ConfigError`]: placed on its key when its span lies on one, else toml's
/// own message (a syntax error, with line, column and the line itself).
fn placed(text: &str, path: &Path, e: &toml::de::Error) -> ConfigError {
    let spot = e.span().and_then(|at| {
        let doc = DeTable::parse(text).ok()?;
        locate(doc.get_ref(), "", &at).map(|spot| (spot, at))
    });
    let Some((spot, at)) = spot else {
        return ConfigError::Parse {
            path: path.to_path_buf(),
            message: e.to_string(),
        };
    };
    let (line, column) = line_column(text, at.start);
    let message = e.message().trim().to_owned();
    match spot {
        Spot::Key(key) => ConfigError::BadKey {
            path: path.to_path_buf(),
            key,
            message,
            line,
            column,
        },
        Spot::Value(key) => ConfigError::BadValue {
            path: path.to_path_buf(),
            key,
            value: text
                .get(at)
                .unwrap_or_default()
                .split_whitespace()
                .collect::<Vec<_>>()
                .join(" "),
            reason: if message.starts_with(IS_NOT_ONE_OF) {
                message
            } else {
                format!("is not valid: {message}")
            },
            line,
            column,
        },
    }
}

/// The key or value of `table` (whose keys are under `prefix`) that covers the span `at`.
fn locate(table: &DeTable<'_>, prefix: &str, at: &Range<usize>) -> Option<Spot> {
    let covers =
        |span: Range<usize>| span.start < span.end && span.start <= at.start && at.end <= span.end;
    for (k, v) in table.iter() {
        let key = if prefix.is_empty() {
            k.get_ref().to_string()
        } else {
            format!("{prefix}.{}", k.get_ref())
        };
        if covers(k.span()) {
            return Some(Spot::Key(key));
        }
        let inner = match v.get_ref() {
            DeValue::Table(t) => locate(t, &key, at),
            DeValue::Array(items) => items.iter().enumerate().find_map(|(i, item)| {
                let key = format!("{key}[{i}]");
                match item.get_ref() {
                    DeValue::Table(t) => locate(t, &key, at),
                    _ => covers(item.span()).then_some(Spot::Value(key)),
                }
            }),
            _ => None,
        };
        if inner.is_some() {
            return inner;
        }
        if covers(v.span()) {
            return Some(Spot::Value(key));
        }
    }
    None
}

/// 1-based line and column (in characters) of byte `offset` of `text`.
fn line_column(text: &str, offset: usize) -> (usize, usize) {
    let before = text.get(..offset).unwrap_or(text);
    let this_line = before.rsplit('\n').next().unwrap_or_default();
    (
        before.matches('\n').count() + 1,
        this_line.chars().count() + 1,
    )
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
            self.plant.as_str().into(),
            "--mode".into(),
            self.mode.as_str().into(),
            "--seed".into(),
            self.seed.to_string(),
            "--checkpoint-dir".into(),
            self.checkpoint_dir.display().to_string(),
        ];
        if self.plant == PlantKind::Sim {
            v.extend([
                "--scenario".into(),
                self.scenario.as_str().into(),
                "--speed".into(),
                self.speed.as_str().into(),
            ]);
        }
        if let Some(c) = &self.config {
            v.extend(["--config".into(), c.display().to_string()]);
        }
        if let Some(l) = &self.latency {
            v.extend(["--latency".into(), l.as_str().into()]);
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
            self.backend.as_str().into(),
            "--window-min".into(),
            self.window_min.to_string(),
        ];
        if self.backend == Backend::Llama {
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

    fn shipped(name: &str) -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("config")
            .join(name)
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
        assert_eq!(c.controller.mode, Mode::Supervised);
        assert_eq!(c.controller.speed.as_str(), "1");
        assert_eq!(c.supervisor.backend, Backend::Llama);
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
        assert!(
            err.to_string()
                .starts_with("test.toml: controller.nicenes: unknown field `nicenes`"),
            "{err}"
        );
        assert!(err.to_string().contains("(line 2, column 1)"), "{err}");
        let err = parse("restrat = 1\n").unwrap_err();
        assert!(err.to_string().contains("restrat"), "{err}");
    }

    #[test]
    fn a_misspelt_mode_is_refused_naming_the_file_the_key_and_the_allowed_values() {
        let err = parse("[controller]\nmode = \"supervized\"\n").unwrap_err();
        assert_eq!(
            err.to_string(),
            "test.toml: controller.mode = \"supervized\" is not one of: auto, supervised \
             (line 2, column 8)"
        );
    }

    /// Every typed setting refuses a value its child would refuse, with the key, the value and
    /// what is allowed.
    #[test]
    fn each_typed_setting_refuses_an_unknown_value_with_the_key_and_the_allowed_values() {
        let cases = [
            (
                "[controller]\nplant = \"simulator\"",
                "controller.plant = \"simulator\"",
                "sim, sysfs",
            ),
            (
                "[controller]\nscenario = \"mars\"",
                "controller.scenario = \"mars\"",
                "iss, ground",
            ),
            (
                "[controller]\nmode = \"Auto\"",
                "controller.mode = \"Auto\"",
                "auto, supervised",
            ),
            (
                "[controller]\nspeed = \"fast\"",
                "controller.speed = \"fast\"",
                SPEEDS,
            ),
            (
                "[controller]\nspeed = \"0\"",
                "controller.speed = \"0\"",
                SPEEDS,
            ),
            (
                "[controller]\nspeed = \"-2\"",
                "controller.speed = \"-2\"",
                SPEEDS,
            ),
            (
                "[controller]\nspeed = \"inf\"",
                "controller.speed = \"inf\"",
                SPEEDS,
            ),
            (
                "[controller]\nspeed = \"NaN\"",
                "controller.speed = \"NaN\"",
                SPEEDS,
            ),
            ("[controller]\nspeed = 0", "controller.speed = 0", SPEEDS),
            (
                "[controller]\nspeed = -1.5",
                "controller.speed = -1.5",
                SPEEDS,
            ),
            (
                "[controller]\nlatency = \"slow\"",
                "controller.latency = \"slow\"",
                LATENCIES,
            ),
            (
                "[controller]\nlatency = \"fixed:-1\"",
                "controller.latency = \"fixed:-1\"",
                LATENCIES,
            ),
            (
                "[supervisor]\nbackend = \"gpt\"",
                "supervisor.backend = \"gpt\"",
                "llama, rules, mock",
            ),
        ];
        for (text, key_value, allowed) in cases {
            let err = parse(text).unwrap_err();
            let want = format!("test.toml: {key_value} is not one of: {allowed} (line 2, column ");
            assert!(err.to_string().starts_with(&want), "{text:?}: {err}");
            assert!(
                matches!(err, ConfigError::BadValue { .. }),
                "{text:?}: {err:?}"
            );
        }
    }

    #[test]
    fn a_value_of_the_wrong_type_names_the_key_and_the_allowed_values() {
        let err = parse("[controller]\nmode = 3\n").unwrap_err();
        let msg = err.to_string();
        assert!(
            msg.starts_with("test.toml: controller.mode = 3 is not valid: invalid type: integer"),
            "{msg}"
        );
        assert!(msg.contains("auto, supervised"), "{msg}");
        let err = parse("[supervisor]\nwindow_min = \"90\"\n").unwrap_err();
        assert!(
            err.to_string()
                .starts_with("test.toml: supervisor.window_min = \"90\" is not valid"),
            "{err}"
        );
    }

    #[test]
    fn keys_are_named_however_the_file_spells_the_table() {
        for text in [
            "controller.mode = \"manual\"\n",
            "controller = { mode = \"manual\" }\n",
            "# a comment\n\n[controller]\nseed = 1\nmode = \"manual\"\n",
        ] {
            let err = parse(text).unwrap_err();
            assert!(
                err.to_string()
                    .contains("controller.mode = \"manual\" is not one of: auto, supervised"),
                "{text:?}: {err}"
            );
        }
        let err = parse("[controller]\ncpus = [0, \"one\"]\n").unwrap_err();
        assert!(
            err.to_string().contains("controller.cpus[1] = \"one\""),
            "{err}"
        );
    }

    #[test]
    fn a_syntax_error_keeps_tomls_message() {
        let err = parse("[controller\nmode = \"auto\"\n").unwrap_err();
        assert!(matches!(err, ConfigError::Parse { .. }), "{err:?}");
        assert!(err.to_string().contains("line 1"), "{err}");
    }

    #[test]
    fn every_accepted_spelling_reaches_the_child_as_written() {
        let c = parse(
            "[controller]\nmode = \"auto\"\nscenario = \"ground\"\nspeed = \"1.0\"\n\
             latency = \"fixed:45.0\"\n",
        )
        .unwrap();
        assert_eq!(c.controller.speed.factor(), Some(1.0));
        assert_eq!(
            c.controller.latency.as_ref().unwrap().model(),
            LatencyModel::Fixed(45.0)
        );
        let a = c.controller.args();
        for pair in [
            ["--mode", "auto"],
            ["--scenario", "ground"],
            ["--speed", "1.0"],
            ["--latency", "fixed:45.0"],
        ] {
            assert!(a.windows(2).any(|w| w == pair), "{pair:?} not in {a:?}");
        }
        let c = parse("[controller]\nspeed = \"max\"\n").unwrap();
        assert_eq!(c.controller.speed, Speed::Max);
        assert!(
            c.controller
                .args()
                .windows(2)
                .any(|w| w == ["--speed", "max"])
        );
        // A TOML number is taken too.
        let c = parse("[controller]\nspeed = 20\n").unwrap();
        assert!(
            c.controller
                .args()
                .windows(2)
                .any(|w| w == ["--speed", "20"])
        );
        for backend in ["llama", "rules", "mock"] {
            let c = parse(&format!("[supervisor]\nbackend = \"{backend}\"\n")).unwrap();
            assert_eq!(c.supervisor.args()[..2], ["--backend", backend]);
        }
    }

    /// The defaults give the command lines the launcher has always passed.
    #[test]
    fn the_default_command_lines_are_unchanged() {
        let c = Config::default();
        assert_eq!(
            c.controller.args(),
            [
                "--plant",
                "sim",
                "--mode",
                "supervised",
                "--seed",
                "0",
                "--checkpoint-dir",
                "target/astrea-run/checkpoint",
                "--scenario",
                "iss",
                "--speed",
                "1",
            ]
        );
        assert_eq!(
            c.supervisor.args(),
            [
                "--backend",
                "llama",
                "--window-min",
                "15",
                "--model",
                "models/SmolLM2-135M-Instruct.Q4_1.gguf",
            ]
        );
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
        for f in ["sim.toml", "payload.toml"] {
            Config::load(&shipped(f)).unwrap_or_else(|e| panic!("{f}: {e}"));
        }
        let sim = Config::load(&shipped("sim.toml")).unwrap();
        assert_eq!(sim.controller.plant, PlantKind::Sim);
        let payload = Config::load(&shipped("payload.toml")).unwrap();
        assert_eq!(payload.controller.plant, PlantKind::Sysfs);
        assert_eq!(payload.controller.mode, Mode::Supervised);
        assert_eq!(payload.supervisor.backend, Backend::Llama);
        // One window per ISS orbit.
        assert_eq!(payload.supervisor.window_min, 90.0);
    }

    /// sim.toml says every value it shows is the default: it is the documentation of
    /// the defaults, so it must agree with the `Default` impls.
    #[test]
    fn sim_toml_shows_the_defaults() {
        let sim = Config::load(&shipped("sim.toml")).unwrap();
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
