//! Command line of `astrea`.

use std::os::unix::process::CommandExt;
use std::path::PathBuf;
use std::process::{Command as Process, ExitCode};
use std::time::Duration;

use anyhow::Context;
use clap::{Parser, Subcommand};
use ipc_types::logging::LogFormat;

use crate::child::sibling;
use crate::experiment::{self, ExperimentArgs};
use crate::round_trip::{self, DemoConfig};

/// ASTREA: agentic thermal control. `astrea` starts, watches and stops the RL controller and the
/// LLM supervisor; commands that need the learner or the model are handed to `rl-controller` or
/// `llm-supervisor` (the launcher links neither libtorch nor llama.cpp).
#[derive(Debug, Parser)]
#[command(name = "astrea", version, about, long_about)]
pub struct Cli {
    /// Log format on stderr.
    #[arg(long, value_enum, default_value_t = LogFormat::Text, env = "ASTREA_LOG_FORMAT", global = true)]
    pub log_format: LogFormat,

    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// Subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Start and supervise the controller and the supervisor until SIGTERM or SIGINT (the
    /// payload's entry point; see launcher/config/*.toml).
    ///
    /// Exit codes: 0 stopped on SIGTERM/SIGINT, every child stopped and reaped; 1 runtime error
    /// (message on stderr); 2 bad command line; 3 unusable config file (nothing was started).
    Run {
        /// The TOML config file (examples: launcher/config/sim.toml, launcher/config/payload.toml).
        #[arg(long)]
        config: PathBuf,
        /// Only check the config (every key and value, then this machine's CPUs, the model and
        /// the binaries) and exit: 0 if usable, 3 if not, with a message naming the key.
        #[arg(long)]
        check: bool,
    },
    /// The paper's experiments: baseline (controller alone) against agentic (controller plus
    /// supervisor), real processes over iceoryx2, runs in parallel, resumable with the same
    /// --out; writes results.json, CSVs, report.md and figures.
    ///
    /// Exit codes: 0 every run finished; 1 a run failed (the others are reported); 2 bad
    /// command line; 130 interrupted (finished runs kept: run the same command to resume).
    Experiment(ExperimentArgs),
    /// Re-render results.json, report.md and the figures of an experiment from its CSVs.
    Report {
        /// The experiment's --out directory.
        dir: PathBuf,
    },
    /// What `make demo` runs: `astrea experiment --scenario iss-orbital --hours 6
    /// --repetitions 1 --supervisor llm --latency paper --speed max --out results/demo`.
    Demo {
        /// Output directory.
        #[arg(long, default_value = "results/demo")]
        out: PathBuf,
        /// The GGUF model.
        #[arg(long, default_value = "models/SmolLM2-135M-Instruct.Q4_1.gguf")]
        model: PathBuf,
    },
    /// Quick check that the two processes talk: the skeleton round trip (synthetic summaries,
    /// mock supervisor) over iceoryx2.
    RoundTrip {
        /// Applied decisions to wait for.
        #[arg(long, default_value_t = 5)]
        decisions: u64,
        /// Supervisor window, seconds of mission time.
        #[arg(long, default_value_t = 1.0)]
        window_s: f64,
        /// Give up after this many seconds.
        #[arg(long, default_value_t = 60)]
        timeout_s: u64,
        /// Directory for the children's logs.
        #[arg(long, default_value = "target/astrea-round-trip")]
        log_dir: PathBuf,
    },
    /// Remove the iceoryx2 resources of dead ASTREA processes (after a crash or kill -9).
    Clean,
    /// Benchmarks of the learner (handed to `rl-controller bench`): `astrea bench sac --json`,
    /// `astrea bench pendulum --steps 20000 --json`.
    #[command(disable_help_flag = true)]
    Bench {
        /// Arguments for `rl-controller bench`; try `astrea bench --help`.
        #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
        args: Vec<String>,
    },
    /// Thermal plant tools (handed to `rl-controller plant`).
    #[command(disable_help_flag = true)]
    Plant {
        /// Arguments for `rl-controller plant`; try `astrea plant --help`.
        #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
        args: Vec<String>,
    },
}

/// Runs the command line.
pub fn run(cli: Cli) -> anyhow::Result<ExitCode> {
    ipc_types::logging::init(cli.log_format);
    match cli.command {
        Command::Run { config, check } => match if check {
            crate::run::check(&config)
        } else {
            crate::run::run(&config)
        } {
            Ok(code) => Ok(ExitCode::from(code)),
            Err(e) => {
                eprintln!("astrea: error: {e}");
                Ok(ExitCode::from(e.exit_code()))
            }
        },
        Command::Experiment(args) => experiment::run(&args),
        Command::Report { dir } => {
            experiment::report_dir(&dir)?;
            Ok(ExitCode::SUCCESS)
        }
        Command::Demo { out, model } => {
            let args = ExperimentArgs {
                scenario: experiment::spec::ExpScenario::IssOrbital,
                hours: 6.0,
                repetitions: 1,
                supervisor: experiment::spec::SupervisorKind::Llm,
                model,
                latency: "paper".into(),
                window: None,
                speed: "max".into(),
                seed: 0,
                jobs: None,
                out: Some(out),
                runs_dir: None,
            };
            experiment::run(&args)
        }
        Command::RoundTrip {
            decisions,
            window_s,
            timeout_s,
            log_dir,
        } => {
            round_trip::run(&DemoConfig {
                decisions,
                window_s,
                timeout: Duration::from_secs(timeout_s),
                log_dir,
            })?;
            Ok(ExitCode::SUCCESS)
        }
        Command::Clean => {
            let n = ipc_types::services::clean_dead_nodes();
            println!("removed the resources of {n} dead iceoryx2 node(s)");
            Ok(ExitCode::SUCCESS)
        }
        Command::Plant { args } => hand_over("rl-controller", "plant", &args),
        Command::Bench { args } => hand_over("rl-controller", "bench", &args),
    }
}

/// Replaces this process with `program subcommand args…` (like git hands `git foo` to `git-foo`).
fn hand_over(program: &str, subcommand: &str, args: &[String]) -> anyhow::Result<ExitCode> {
    let path = sibling(program)?;
    let err = Process::new(&path).arg(subcommand).args(args).exec();
    Err(err).with_context(|| format!("cannot run {}", path.display()))
}
