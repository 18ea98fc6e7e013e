//! Command line of `rl-controller`.

use std::process::ExitCode;
use std::time::Duration;

use anyhow::bail;
use clap::{Parser, Subcommand};
use ipc_types::ServiceNames;
use ipc_types::logging::LogFormat;

use crate::skeleton;

/// ASTREA's RL controller: keeps the SoC under its thermal limit while using as much CPU as it
/// can, and takes α advice from the LLM supervisor over iceoryx2 without ever waiting for it.
///
/// Until the control loop lands, the only runnable mode is `--skeleton`: the inter-process round
/// trip with synthetic episode summaries.
#[derive(Debug, Parser)]
#[command(name = "rl-controller", version, about, long_about)]
pub struct Cli {
    /// Prefix of every iceoryx2 service name; processes talk only under the same prefix.
    #[arg(long, default_value = ipc_types::services::DEFAULT_PREFIX, env = "ASTREA_PREFIX")]
    pub prefix: String,

    /// Log format on stderr.
    #[arg(long, value_enum, default_value_t = LogFormat::Text, env = "ASTREA_LOG_FORMAT")]
    pub log_format: LogFormat,

    /// Run the skeleton round trip: synthetic summaries, α intake, telemetry; no plant, no SAC.
    #[arg(long)]
    pub skeleton: bool,

    /// Skeleton: wall time between synthetic episode summaries, in ms.
    #[arg(long, default_value_t = 200, value_parser = clap::value_parser!(u64).range(1..))]
    pub summary_interval_ms: u64,

    /// Loop period, in ms.
    #[arg(long, default_value_t = 20, value_parser = clap::value_parser!(u64).range(1..))]
    pub period_ms: u64,

    /// Smallest α accepted from the supervisor.
    #[arg(long, default_value_t = 0.01)]
    pub alpha_min: f64,

    /// Largest α accepted from the supervisor.
    #[arg(long, default_value_t = 1.0)]
    pub alpha_max: f64,

    /// Stop after this many applied α decisions (for demos and tests).
    #[arg(long)]
    pub exit_after_decisions: Option<u64>,

    /// A subcommand instead of the controller itself.
    #[command(subcommand)]
    pub command: Option<Command>,
}

/// Subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Check that libtorch loads and computes (prints the result of a small matmul).
    SelfTest,
}

/// Runs the command line.
pub fn run(cli: Cli) -> anyhow::Result<ExitCode> {
    ipc_types::logging::init(cli.log_format);
    if let Some(Command::SelfTest) = cli.command {
        let sum = crate::torch_check::matmul_sum();
        println!(
            "libtorch ok (MKL: {}): sum of [[1,2],[3,4]]·I = {sum}",
            tch::utils::has_mkl()
        );
        return Ok(ExitCode::SUCCESS);
    }
    if !(cli.alpha_min.is_finite()
        && cli.alpha_max.is_finite()
        && 0.0 < cli.alpha_min
        && cli.alpha_min < cli.alpha_max)
    {
        bail!(
            "--alpha-min {} and --alpha-max {} must be finite with 0 < min < max",
            cli.alpha_min,
            cli.alpha_max
        );
    }
    let names = ServiceNames::new(&cli.prefix)?;
    if !cli.skeleton {
        bail!(
            "the SAC control loop is not built yet (issue 4); run with --skeleton for the inter-process round trip"
        );
    }
    let cfg = skeleton::SkeletonConfig {
        names,
        summary_interval: Duration::from_millis(cli.summary_interval_ms),
        period: Duration::from_millis(cli.period_ms),
        alpha_min: cli.alpha_min,
        alpha_max: cli.alpha_max,
        exit_after_decisions: cli.exit_after_decisions,
    };
    skeleton::run(&cfg)?;
    Ok(ExitCode::SUCCESS)
}
