//! [`ControllerArgs`]: the controller's run settings, at once `rl-controller`'s clap arguments
//! (flattened into its `Cli`) and what its parents (the launcher, the lab) build and turn into
//! an argv with [`ControllerArgs::to_argv`]. What a parent can ask of the controller is a field
//! here, so the parent cannot spell it another way than the child parses it.

use std::path::PathBuf;

use crate::latency::LatencyModel;
use crate::values::{AlphaSemantics, Kernels, Learner, Mode, PlantKind, Scenario, Speed};

/// The settings of one controller run (everything but the prefix and the log format, which
/// every child takes alike, and the controller's own tools: `--skeleton`, `--check-config`,
/// `--json`, its subcommands).
#[derive(Debug, Clone, PartialEq, clap::Args)]
pub struct ControllerArgs {
    /// The plant: the RC simulator, or this Linux machine through sysfs.
    #[arg(long, value_enum, default_value_t = PlantKind::Sim)]
    pub plant: PlantKind,

    /// Simulated environment: ground lab (60 °C) or ISS orbit (57 °C).
    #[arg(long, value_enum, default_value_t = Scenario::Iss)]
    pub scenario: Scenario,

    /// α mode: `auto` tunes α itself (the paper's baseline); `supervised` starts as auto and
    /// takes each validated supervisor decision.
    #[arg(long, value_enum, default_value_t = Mode::Auto)]
    pub mode: Mode,

    /// Simulation speed: `max`, or simulated seconds per wall second (1 = real time).
    #[arg(long, default_value_t = Speed::REAL_TIME)]
    pub speed: Speed,

    /// Mission hours to run, then stop (default: until SIGTERM). Counted from step 0: a run
    /// resumed from a checkpoint stops at the same mission time, not this many hours later.
    #[arg(long)]
    pub hours: Option<f64>,

    /// Seed for libtorch, the replay sampler and the simulator.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,

    /// Directory for checkpoints (resumed at start, written every N steps and on SIGTERM).
    #[arg(long)]
    pub checkpoint_dir: Option<PathBuf>,

    /// When an accepted α takes effect: real, fixed:<s>, scale:<k> (measured × k), paper (the
    /// paper's 13 latencies, from its ground experiment with the LLM confined to core 0) or
    /// paper:<k> (those times k).
    #[arg(long, default_value_t = LatencyModel::Real)]
    pub latency: LatencyModel,

    /// The supervisor's window in minutes of mission time; at `--speed max` the controller then
    /// waits (bounded) at each window's end for the decision it expects, so runs are reproducible.
    #[arg(long)]
    pub window_min: Option<f64>,

    /// TOML file with SAC, reward, action, loop and sysfs settings
    /// (example: rl-controller/config/controller.toml).
    #[arg(long)]
    pub config: Option<PathBuf>,

    /// Record the run for an experiment in this directory: episodes.csv, alpha.csv,
    /// telemetry.csv and, when it stops, run.json (see `astrea experiment`). A directory that
    /// holds a finished run (its run.json says completed) is refused; the recording of a run
    /// that did not finish (stopped, killed) is replaced.
    #[arg(long)]
    pub record: Option<PathBuf>,

    /// What an accepted α does (overrides `[procedure] alpha` of --config): `freeze` replaces
    /// α and stops automatic tuning (procedure v1, the default), `tune` writes it into log α
    /// and tuning goes on, `fixed:<α>` fixes α from the first step (with --mode auto only).
    #[arg(long)]
    pub alpha_semantics: Option<AlphaSemantics>,

    /// With --record: seconds of mission time between telemetry rows.
    #[arg(long, default_value_t = 60.0)]
    pub record_every_s: f64,

    /// The learner's numerical kernels: `portable` gives one run per seed on every x86-64 CPU
    /// with AVX2 and FMA (and refuses to start on one without); `native` is this CPU's fastest
    /// (the AVX-512 loops where it has them, MKL's products on an Intel CPU with AVX-512),
    /// reproducible on this CPU only.
    #[arg(long, value_enum, default_value_t = Kernels::Portable)]
    pub kernels: Kernels,

    /// What learns the settings (overrides `[procedure] learner` of --config; absent: the
    /// file's, else `sac`): `sac` (plain SAC, the paper's baseline), `sac-lagrangian` (SAC on
    /// reward − λ·cost, λ by dual ascent) or `residual-pid` (the PID's setting plus a bounded
    /// learned residual). Settings in `[learner]` (docs/learner.md).
    #[arg(long, value_enum)]
    pub learner: Option<Learner>,
}

impl Default for ControllerArgs {
    /// What the controller does with no arguments.
    fn default() -> Self {
        Self {
            plant: PlantKind::Sim,
            scenario: Scenario::Iss,
            mode: Mode::Auto,
            speed: Speed::REAL_TIME,
            hours: None,
            seed: 0,
            checkpoint_dir: None,
            latency: LatencyModel::Real,
            window_min: None,
            config: None,
            record: None,
            alpha_semantics: None,
            record_every_s: 60.0,
            kernels: Kernels::Portable,
            learner: None,
        }
    }
}

impl ControllerArgs {
    /// The command line that gives back these settings when the controller parses it: each
    /// setting that differs from the controller's own default, as `--flag=value` (so that a
    /// value starting with `-`, a path such as `-run`, is not read as a flag), numbers as Rust
    /// prints them (the shortest text that reads back the same value). A setting left at its
    /// default is not written, so a parent's `extra_args` may still give it (the launcher
    /// refuses one that repeats a written flag). Paths must be UTF-8 (`Path::display`).
    pub fn to_argv(&self) -> Vec<String> {
        let d = Self::default();
        let mut v: Vec<String> = Vec::new();
        let mut put = |flag: &str, differs: bool, value: &dyn std::fmt::Display| {
            if differs {
                v.push(format!("--{flag}={value}"));
            }
        };
        put("plant", self.plant != d.plant, &self.plant);
        put("scenario", self.scenario != d.scenario, &self.scenario);
        put("mode", self.mode != d.mode, &self.mode);
        put("speed", self.speed != d.speed, &self.speed);
        if let Some(h) = self.hours {
            put("hours", true, &h);
        }
        put("seed", self.seed != d.seed, &self.seed);
        if let Some(p) = &self.checkpoint_dir {
            put("checkpoint-dir", true, &p.display());
        }
        put("latency", self.latency != d.latency, &self.latency);
        if let Some(w) = self.window_min {
            put("window-min", true, &w);
        }
        if let Some(c) = &self.config {
            put("config", true, &c.display());
        }
        if let Some(r) = &self.record {
            put("record", true, &r.display());
        }
        if let Some(a) = self.alpha_semantics {
            put("alpha-semantics", true, &a);
        }
        put(
            "record-every-s",
            self.record_every_s != d.record_every_s,
            &self.record_every_s,
        );
        put("kernels", self.kernels != d.kernels, &self.kernels);
        if let Some(l) = self.learner {
            put("learner", true, &l);
        }
        v
    }
}
