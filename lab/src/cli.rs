//! Command line of `astrea-lab`, which users normally reach as `astrea experiment`, `astrea
//! report`, `astrea demo` and `astrea plant`: the launcher hands these over by `exec` with its own name as
//! `argv[0]`, so usage lines and errors read `astrea …` as the user typed them.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use ipc_types::exit::Classify;
use ipc_types::logging::LogFormat;

use crate::experiment::{self, ExperimentArgs};
use crate::spec::{ExpScenario, SupervisorKind};

/// ASTREA's lab: the paper's experiments (baseline against agentic) run as the real processes,
/// with statistics, report and figures. Usually invoked as `astrea experiment`, `astrea report`
/// and `astrea demo`.
#[derive(Debug, Parser)]
#[command(name = "astrea-lab", version, about, long_about)]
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
    /// The paper's experiments: baseline (controller alone) against agentic (controller plus
    /// supervisor), real processes over iceoryx2, runs in parallel, resumable with the same
    /// --out; writes results.json, CSVs, report.md and figures.
    ///
    /// Exit codes: 0 every run finished; 1 a run failed (the others are reported); 2 bad
    /// command line; 3 something it needs is unavailable (the model, a binary, a directory
    /// that cannot be written; nothing was started); 130 interrupted (finished runs kept: run
    /// the same command to resume).
    Experiment(ExperimentArgs),
    /// Procedure v2's calibration (docs/preregistration.md): the baseline arm of every
    /// candidate procedure on the ground and the ISS plant, scored against the paper's
    /// baseline figures; writes calibration.csv and calibration.md. Resumable with the same
    /// --out. Exit codes as `experiment`.
    Calibrate(crate::calibrate::CalibrateArgs),
    /// The α dose-response (docs/preregistration.md): the controller alone with α fixed from
    /// the first step at each --alphas value against automatic α, same seeds; writes dose.csv,
    /// dose.md and a figure of each metric against α. Resumable with the same --out. Exit
    /// codes as `experiment`.
    DoseResponse(crate::dose::DoseArgs),
    /// The levers' headroom map: each registered setting (levers moved by schedule, no
    /// supervisor) against the default, paired by seed, per plant and learner (a TOML spec).
    Headroom(crate::headroom::HeadroomArgs),
    /// The learners against each other and against the non-learning controllers, no
    /// supervisor: per plant × learner × seed a controller-alone run (the experiments' baseline
    /// arm, reused by its key), PID, bang-bang and the oracles in-process; each paired by seed
    /// with PID and the oracle, the pre-registered goal judged; writes runs.csv, paired.csv,
    /// results.json, report.md and the Pareto figure. Resumable with the same --out; exit
    /// codes as `experiment`.
    Learners(crate::learners::LearnersArgs),
    /// Sweeps: a grid of experiments from a TOML spec (docs/sweeps/README.md), run here
    /// (`run`), as a Slurm job array (`slurm`, whose tasks call `run-one`), planned (`plan`)
    /// and reported (`report`), all through one run store.
    #[command(subcommand)]
    Sweep(crate::sweep::SweepCommand),
    /// Two experiments' agentic arms against each other, paired by seed (the content control:
    /// SmolLM2 against `random`; or one supervisor under two α semantics); writes compare.md
    /// and compare.csv. Exit 2 if they differ in scenario, length or procedure.
    Compare(crate::compare::CompareArgs),
    /// One metric's paired tests of several experiments under one Holm correction, beside
    /// each test's value in its own report (the protocol-level family); writes family.md and
    /// family.csv.
    Family(crate::family::FamilyArgs),
    /// Re-render results.json, report.md and the figures of an experiment from its CSVs.
    Report {
        /// The experiment's --out directory.
        dir: PathBuf,
    },
    /// Run the simulated thermal plant under a non-learning policy (all-max, all-min,
    /// bang-bang, pid, or the oracles that know the plant: oracle, oracle-future) and report
    /// the paper's metrics.
    Plant(thermal_plant::cli::Args),
    /// What `make demo` runs: `astrea experiment --scenario iss-orbital --hours 6
    /// --repetitions 1 --supervisor llm --latency paper --speed max --out results/demo`.
    Demo {
        /// Output directory.
        #[arg(long, default_value = "results/demo")]
        out: PathBuf,
        /// The GGUF model.
        #[arg(long, default_value_os_t = ipc_types::paths::default_model())]
        model: PathBuf,
    },
}

/// The name this process was invoked as (`astrea` when handed over by the launcher), for
/// error messages.
pub fn invoked_name() -> String {
    std::env::args_os()
        .next()
        .and_then(|a| {
            Path::new(&a)
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
        })
        .unwrap_or_else(|| "astrea-lab".to_owned())
}

/// Runs the command line.
pub fn run(cli: Cli) -> anyhow::Result<ExitCode> {
    ipc_types::logging::init(cli.log_format);
    match cli.command {
        Command::Experiment(args) => experiment::run(&args),
        Command::Calibrate(args) => crate::calibrate::run(&args),
        Command::DoseResponse(args) => crate::dose::run(&args),
        Command::Headroom(args) => crate::headroom::run(&args),
        Command::Learners(args) => crate::learners::run(&args),
        Command::Sweep(cmd) => crate::sweep::run(&cmd),
        Command::Compare(args) => crate::compare::run(&args),
        Command::Family(args) => crate::family::run(&args),
        Command::Report { dir } => {
            experiment::report_dir(&dir)?;
            Ok(ExitCode::SUCCESS)
        }
        Command::Plant(args) => {
            thermal_plant::cli::check(&args).usage()?;
            if let Some(t) = args.twin.as_ref().filter(|t| t.exists() && !t.is_dir()) {
                return Err(ipc_types::exit::unavailable(format!(
                    "--twin {} is not a directory: the twin writes its sysfs tree there",
                    t.display()
                )));
            }
            thermal_plant::cli::run(args)?;
            Ok(ExitCode::SUCCESS)
        }
        Command::Demo { out, model } => experiment::run(&ExperimentArgs {
            kernels: child_args::Kernels::Portable,
            learner: child_args::Learner::Sac,
            scenario: ExpScenario::IssOrbital,
            hours: 6.0,
            repetitions: 1,
            supervisor: SupervisorKind::Llm,
            lever: child_args::Lever::Alpha,
            model,
            latency: child_args::LatencyModel::Paper,
            window: None,
            speed: child_args::Speed::Max,
            seed: 0,
            alpha_semantics: child_args::AlphaSemantics::Freeze,
            procedure: experiment::ProcedureArgs {
                cooldown_min_s: 0.0,
                control_period_s: 1.0,
                ..Default::default()
            },
            jobs: None,
            out: Some(out),
            runs_dir: None,
            replace: false,
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::CommandFactory;

    #[test]
    fn the_command_line_is_consistent() {
        Cli::command().debug_assert();
    }

    #[test]
    fn usage_follows_the_invoked_name() {
        let err = Cli::try_parse_from(["astrea", "experiment"])
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default();
        assert!(err.contains("Usage: astrea experiment"), "{err}");
        assert!(err.contains("--scenario"), "{err}");
    }
}
