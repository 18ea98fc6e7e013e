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
    /// Benchmarks of the learner.
    #[command(subcommand)]
    Bench(BenchCommand),
}

/// Benchmarks.
#[derive(Debug, Subcommand)]
pub enum BenchCommand {
    /// Train SAC on Gymnasium's Pendulum-v1 (proof that it learns; SB3 reaches −150…−200 in 20k steps).
    Pendulum {
        /// Environment steps.
        #[arg(long, default_value_t = 20_000)]
        steps: usize,
        /// Seed (libtorch, environment, replay sampling).
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Print one JSON object `{"steps","seed","final_return","wall_s"}`.
        #[arg(long)]
        json: bool,
    },
    /// SAC training throughput and decision latency on one thread.
    Sac {
        /// Observation dimensions (default: the paper-scale shape 48).
        #[arg(long, default_value_t = 48)]
        obs: usize,
        /// Action dimensions (default 15: one per managed core).
        #[arg(long, default_value_t = 15)]
        act: usize,
        /// Updates to time.
        #[arg(long, default_value_t = 300)]
        updates: usize,
        /// Decisions to time.
        #[arg(long, default_value_t = 2000)]
        decisions: usize,
        /// Print one JSON object.
        #[arg(long)]
        json: bool,
    },
}

/// Runs the command line.
pub fn run(cli: Cli) -> anyhow::Result<ExitCode> {
    ipc_types::logging::init(cli.log_format);
    match cli.command {
        Some(Command::SelfTest) => {
            let sum = crate::torch_check::matmul_sum();
            println!(
                "libtorch ok (MKL: {}): sum of [[1,2],[3,4]]·I = {sum}",
                tch::utils::has_mkl()
            );
            return Ok(ExitCode::SUCCESS);
        }
        Some(Command::Bench(b)) => {
            run_bench(b)?;
            return Ok(ExitCode::SUCCESS);
        }
        None => {}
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

fn run_bench(b: BenchCommand) -> anyhow::Result<()> {
    let cfg = crate::sac::SacConfig::default();
    match b {
        BenchCommand::Pendulum { steps, seed, json } => {
            let bar = indicatif::ProgressBar::new(steps as u64);
            bar.set_style(indicatif::ProgressStyle::with_template(
                "{bar:40} {pos}/{len} steps, last return {msg} [{elapsed} < {eta}]",
            )?);
            let r = crate::bench::pendulum(&cfg, steps, seed, |done, ret| {
                bar.set_position(done as u64);
                bar.set_message(format!("{ret:.0}"));
            });
            bar.finish_and_clear();
            if json {
                println!("{}", serde_json::to_string(&r)?);
            } else {
                println!(
                    "pendulum: {} steps, seed {}: mean return of the last 10 episodes {:.1} ({:.1} s)",
                    r.steps, r.seed, r.final_return, r.wall_s
                );
            }
        }
        BenchCommand::Sac {
            obs,
            act,
            updates,
            decisions,
            json,
        } => {
            let r = crate::bench::sac(obs, act, &cfg, updates, decisions);
            if json {
                println!("{}", serde_json::to_string(&r)?);
            } else {
                println!(
                    "SAC obs {} act {} batch {}: {:.1} train steps/s ({:.2} GFLOP/s), decision p50 {:.1} µs p99 {:.1} µs, RSS {:.0} MB, {} thread(s)",
                    r.obs,
                    r.act,
                    r.batch,
                    r.train_steps_per_s,
                    r.gflops,
                    r.decision_us_p50,
                    r.decision_us_p99,
                    r.rss_mb,
                    r.threads
                );
            }
        }
    }
    Ok(())
}
