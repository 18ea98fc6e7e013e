//! Command line of `astrea`.

use std::os::unix::process::CommandExt;
use std::path::PathBuf;
use std::process::{Command as Process, ExitCode};
use std::time::Duration;

use anyhow::Context;
use clap::{Parser, Subcommand, ValueEnum};
use ipc_types::exit::Classify;
use ipc_types::logging::LogFormat;

use crate::child::sibling;
use crate::round_trip::{self, DemoConfig};

/// ASTREA: agentic thermal control. `astrea` starts, watches and stops the RL controller and the
/// LLM supervisor; commands that need the learner or the model are handed to `rl-controller` or
/// `llm-supervisor` (the launcher links neither libtorch nor llama.cpp), the experiments to
/// `astrea-lab`.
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
    /// (message on stderr); 2 bad command line or config (nothing was started); 3 something the
    /// config names is unavailable: a CPU, a binary, the model, a directory that cannot be
    /// written (nothing was started).
    Run {
        /// The TOML config file (examples: launcher/config/sim.toml, launcher/config/payload.toml).
        #[arg(long)]
        config: PathBuf,
        /// Only check the config (every key and value, then this machine's CPUs and the
        /// binaries, then each child's own `--check-config` of the settings it would get: its
        /// config file, the model file, the checkpoint directory) and exit: 0 if usable, 2 or 3
        /// as above, with a message naming the file, the key and what is allowed. Prints `ok`,
        /// then what each child's check said: whether the controller would resume the
        /// checkpoint there or set it aside and start fresh.
        #[arg(long)]
        check: bool,
    },
    /// The paper's experiments: baseline (controller alone) against agentic (controller plus
    /// supervisor), real processes over iceoryx2, runs in parallel, resumable with the same
    /// --out; writes results.json, CSVs, report.md and figures (handed to `astrea-lab
    /// experiment`; try `astrea experiment --help`).
    ///
    /// Exit codes: 0 every run finished; 1 a run failed (the others are reported); 2 bad
    /// command line; 3 something it needs is unavailable (the model, a binary, a directory
    /// that cannot be written; nothing was started); 130 interrupted (finished runs kept: run
    /// the same command to resume).
    #[command(disable_help_flag = true)]
    Experiment {
        /// Arguments for `astrea-lab experiment`; try `astrea experiment --help`.
        #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
        args: Vec<String>,
    },
    /// Procedure v2's calibration on the baseline arm (handed to `astrea-lab calibrate`):
    /// `astrea calibrate --out docs/results/calibration-v2 --runs-dir docs/results/runs-v2`; see docs/preregistration.md.
    #[command(disable_help_flag = true)]
    Calibrate {
        /// Arguments for `astrea-lab calibrate`; try `astrea calibrate --help`.
        #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
        args: Vec<String>,
    },
    /// A live, read-only terminal view of a running system (handed to `astrea-top`):
    /// `astrea top [--prefix P]`, `astrea top --once --json`.
    #[command(disable_help_flag = true)]
    Top {
        /// Arguments for `astrea-top`; try `astrea top --help`.
        #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
        args: Vec<String>,
    },
    /// Sweeps over a grid of experiments, here or on Slurm (handed to `astrea-lab sweep`):
    /// `astrea sweep plan|run|slurm|run-one|report SPEC`.
    #[command(disable_help_flag = true)]
    Sweep {
        /// Arguments for `astrea-lab sweep`; try `astrea sweep --help`.
        #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
        args: Vec<String>,
    },
    /// Two experiments' agentic arms against each other, paired by seed (handed to
    /// `astrea-lab compare`): `astrea compare docs/results/v2/ground-llm docs/results/v2/ground-random`.
    #[command(disable_help_flag = true)]
    Compare {
        /// Arguments for `astrea-lab compare`; try `astrea compare --help`.
        #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
        args: Vec<String>,
    },
    /// One metric's tests of several experiments under one Holm correction (handed to
    /// `astrea-lab family`): `astrea family docs/results/v2/ground-rules docs/results/v2/ground-llm … --out
    /// docs/results/v2-family` (the experiments' directories; `make reports` lists them).
    #[command(disable_help_flag = true)]
    Family {
        /// Arguments for `astrea-lab family`; try `astrea family --help`.
        #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
        args: Vec<String>,
    },
    /// The α dose-response without a supervisor (handed to `astrea-lab dose-response`):
    /// `astrea dose-response --plants ground,iss --seeds 0,1,2 --hours 12`.
    #[command(disable_help_flag = true)]
    DoseResponse {
        /// Arguments for `astrea-lab dose-response`; try `astrea dose-response --help`.
        #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
        args: Vec<String>,
    },
    /// The levers' headroom map without a supervisor (handed to `astrea-lab headroom`):
    /// `astrea headroom docs/headroom/map-v1.toml`.
    #[command(disable_help_flag = true)]
    Headroom {
        /// Arguments for `astrea-lab headroom`; try `astrea headroom --help`.
        #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
        args: Vec<String>,
    },
    /// The learners against each other, PID and the oracle, no supervisor (handed to
    /// `astrea-lab learners`): `astrea learners --plants ground,iss --seeds 0,1,2 --hours 24`.
    #[command(disable_help_flag = true)]
    Learners {
        /// Arguments for `astrea-lab learners`; try `astrea learners --help`.
        #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
        args: Vec<String>,
    },
    /// Re-render results.json, report.md and the figures of an experiment from its CSVs
    /// (handed to `astrea-lab report`): `astrea report DIR`, DIR the experiment's --out.
    #[command(disable_help_flag = true)]
    Report {
        /// Arguments for `astrea-lab report`; try `astrea report --help`.
        #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
        args: Vec<String>,
    },
    /// What `make demo` runs: `astrea experiment --scenario iss-orbital --hours 6
    /// --repetitions 1 --supervisor llm --latency paper --speed max --out results/demo`
    /// (handed to `astrea-lab demo`; try `astrea demo --help`).
    #[command(disable_help_flag = true)]
    Demo {
        /// Arguments for `astrea-lab demo`; try `astrea demo --help`.
        #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
        args: Vec<String>,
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
    /// `astrea bench bound`, `astrea bench pendulum --steps 20000 --json`.
    #[command(disable_help_flag = true)]
    Bench {
        /// Arguments for `rl-controller bench`; try `astrea bench --help`.
        #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
        args: Vec<String>,
    },
    /// The simulated thermal plant under a non-learning policy (handed to `astrea-lab plant`):
    /// `astrea plant --scenario iss --policy bang-bang --hours 24 --json`.
    #[command(disable_help_flag = true)]
    Plant {
        /// Arguments for `astrea-lab plant`; try `astrea plant --help`.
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
        Command::Experiment { args } => hand_over_to_lab("experiment", &args, cli.log_format),
        Command::Report { args } => hand_over_to_lab("report", &args, cli.log_format),
        Command::Calibrate { args } => hand_over_to_lab("calibrate", &args, cli.log_format),
        Command::DoseResponse { args } => hand_over_to_lab("dose-response", &args, cli.log_format),
        Command::Headroom { args } => hand_over_to_lab("headroom", &args, cli.log_format),
        Command::Learners { args } => hand_over_to_lab("learners", &args, cli.log_format),
        Command::Sweep { args } => hand_over_to_lab("sweep", &args, cli.log_format),
        Command::Compare { args } => hand_over_to_lab("compare", &args, cli.log_format),
        Command::Family { args } => hand_over_to_lab("family", &args, cli.log_format),
        Command::Top { args } => {
            let path = sibling("astrea-top").unavailable()?;
            exec(Process::new(&path).arg0("astrea top").args(&args), &path)
        }
        Command::Demo { args } => hand_over_to_lab("demo", &args, cli.log_format),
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
        Command::Plant { args } => hand_over_to_lab("plant", &args, cli.log_format),
        Command::Bench { args } => hand_over("rl-controller", "bench", &args),
    }
}

/// Replaces this process with `program subcommand args…` (like git hands `git foo` to `git-foo`).
/// The child runs under this process's own name (`argv[0]`), so that its usage lines and
/// errors read `astrea bench …` as typed.
fn hand_over(program: &str, subcommand: &str, args: &[String]) -> anyhow::Result<ExitCode> {
    let path = sibling(program).unavailable()?;
    let mut cmd = Process::new(&path);
    cmd.arg0(
        std::env::args_os()
            .next()
            .unwrap_or_else(|| "astrea".into()),
    );
    exec(cmd.arg(subcommand).args(args), &path)
}

/// Replaces this process with `astrea-lab subcommand args…`, under this process's own name
/// (`argv[0]`), so that the lab's usage lines and errors read `astrea experiment …` as typed.
/// A `--log-format` given before the subcommand reaches the lab through `ASTREA_LOG_FORMAT`,
/// set only when the lab would otherwise pick another format (a `--log-format` among `args`
/// still wins).
fn hand_over_to_lab(
    subcommand: &str,
    args: &[String],
    log_format: LogFormat,
) -> anyhow::Result<ExitCode> {
    const ENV: &str = "ASTREA_LOG_FORMAT";
    let path = sibling("astrea-lab").unavailable()?;
    let mut cmd = Process::new(&path);
    cmd.arg0(
        std::env::args_os()
            .next()
            .unwrap_or_else(|| "astrea".into()),
    );
    let inherited = std::env::var(ENV)
        .ok()
        .and_then(|v| LogFormat::from_str(&v, false).ok())
        .unwrap_or_default();
    if log_format != inherited
        && let Some(v) = log_format.to_possible_value()
    {
        cmd.env(ENV, v.get_name());
    }
    exec(cmd.arg(subcommand).args(args), &path)
}

/// `exec`s `cmd`; returns only if that failed.
fn exec(cmd: &mut Process, path: &std::path::Path) -> anyhow::Result<ExitCode> {
    let err = cmd.exec();
    Err(err)
        .with_context(|| format!("cannot run {}", path.display()))
        .unavailable()
}
