//! Command line of `rl-controller`.

use std::process::ExitCode;
use std::time::Duration;

use anyhow::{Context, bail};
use clap::{Parser, Subcommand};
use ipc_types::ServiceNames;
use ipc_types::exit::{self, Classify};
use ipc_types::logging::LogFormat;

use std::path::PathBuf;

use child_args::{ControllerArgs, Lever, PlantKind};

use crate::control::{
    self, AlphaSemantics, AlphaTiming, ControlConfig, FileConfig, PlantSpec, RecordConfig,
};
use crate::plant::sysfs::write_safe_state;
use crate::plant::{SimConfig, SysfsConfig, SysfsPlant};
use crate::sac::AlphaMode;
use crate::skeleton;

/// ASTREA's RL controller: keeps the SoC under its thermal limit while using as much CPU as it
/// can (Soft Actor-Critic on libtorch, learning online), and takes α advice from the LLM
/// supervisor over iceoryx2 without ever waiting for it in real time.
///
/// Typical uses:
///
///   rl-controller --plant sim --scenario iss --mode auto --speed max --hours 24 --json
///
///   rl-controller --plant sysfs --config /etc/astrea/controller.toml --checkpoint-dir /var/lib/astrea
///
/// On SIGTERM or SIGINT it finishes the current period, writes a checkpoint and exits 0.
/// Exit codes: 0 stopped cleanly (or --hours done), 1 the run failed (message on stderr),
/// 2 bad command line or config, 3 something it needs is unavailable: a directory that cannot
/// be written, a checkpoint that cannot be read, the sysfs tree, a CPU without AVX2 and FMA.
#[derive(Debug, Parser)]
#[command(
    name = "rl-controller",
    version,
    about,
    long_about,
    verbatim_doc_comment
)]
pub struct Cli {
    /// Prefix of every iceoryx2 service name; processes talk only under the same prefix.
    #[arg(long, default_value = ipc_types::services::DEFAULT_PREFIX, env = "ASTREA_PREFIX")]
    pub prefix: String,

    /// Log format on stderr.
    #[arg(long, value_enum, default_value_t = LogFormat::Text, env = "ASTREA_LOG_FORMAT")]
    pub log_format: LogFormat,

    /// The run's settings (what the launcher and the lab write; see `child-args`).
    #[command(flatten)]
    pub run: ControllerArgs,

    /// Print the run's report as one JSON object on stdout when it stops.
    #[arg(long)]
    pub json: bool,

    /// The inter-process round trip only: synthetic summaries, α intake, telemetry; no plant.
    #[arg(long)]
    pub skeleton: bool,

    /// Skeleton: wall time between synthetic episode summaries, in ms.
    #[arg(long, default_value_t = 200, value_parser = clap::value_parser!(u64).range(1..))]
    pub summary_interval_ms: u64,

    /// Skeleton: loop period, in ms.
    #[arg(long, default_value_t = 20, value_parser = clap::value_parser!(u64).range(1..))]
    pub period_ms: u64,

    /// Skeleton: stop after this many applied α decisions.
    #[arg(long)]
    pub exit_after_decisions: Option<u64>,

    /// Check the command line and the config files (every key and value, the checkpoint
    /// directory's writability, with --plant sysfs the machine's files) as a run would, print
    /// `ok` and what the run would do with the checkpoint there (resume it at step N, or set it
    /// aside and start fresh: corrupt, or made for other settings), and exit: 0 usable, 2 bad
    /// setting, 3 unavailable directory or sysfs file. Nothing starts, nothing is moved, the
    /// machine is not written. `astrea run --check` asks this.
    #[arg(long)]
    pub check_config: bool,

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
        /// The learner option whose work per step (action mapping, reward shaping) each
        /// training step adds to the SAC update, with its default `[learner]` settings.
        #[arg(long, default_value_t = crate::control::learner::Learner::Sac)]
        learner: crate::control::learner::Learner,
        /// Print one JSON object.
        #[arg(long)]
        json: bool,
    },
    /// How close training runs to the machine's limit: rounds of the update's products timed
    /// alone (the bound: no update of these shapes trains faster than 1e6 / their µs steps/s),
    /// each followed by a training run as `bench sac` times it; prints each round's share of
    /// its bound and the mean share with a 95 % Student-t interval.
    Bound {
        /// Observation dimensions.
        #[arg(long, default_value_t = 48)]
        obs: usize,
        /// Action dimensions.
        #[arg(long, default_value_t = 15)]
        act: usize,
        /// Rounds (pairs of a bound and a training speed).
        #[arg(long, default_value_t = 10)]
        rounds: usize,
        /// Training steps timed per round.
        #[arg(long, default_value_t = 300)]
        updates: usize,
        /// Products per timing of one shape; each shape is timed five times, the best kept.
        #[arg(long, default_value_t = 100)]
        reps: usize,
        /// The learner option timed with each update.
        #[arg(long, default_value_t = crate::control::learner::Learner::Sac)]
        learner: crate::control::learner::Learner,
        /// Print one JSON object (the rounds, the mean share and its interval).
        #[arg(long)]
        json: bool,
    },
    /// Bytes and time per checkpoint as the replay buffer fills (the whole ring, then hourly
    /// checkpoints of 3600 new transitions), and the control period's deviation in real time
    /// while checkpoints are written: `bench checkpoint --real-time-s 600 --json`.
    Checkpoint {
        /// Ring sizes to measure, transitions, comma-separated.
        #[arg(long, value_delimiter = ',', default_value = "1,100000,1000000")]
        transitions: Vec<usize>,
        /// Hourly checkpoints timed after the first, per size.
        #[arg(long, default_value_t = 3)]
        reps: usize,
        /// Then run the real control loop this many 1 s periods in real time on the largest
        /// ring, writing checkpoints (0: skip).
        #[arg(long, default_value_t = 0)]
        real_time_s: u64,
        /// Periods between checkpoints in the real-time run.
        #[arg(long, default_value_t = 60)]
        every: u64,
        /// Directory for the checkpoints (default: a temporary directory, removed after).
        #[arg(long)]
        dir: Option<std::path::PathBuf>,
        /// Seed of the random transitions and of the learner.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Print one JSON object.
        #[arg(long)]
        json: bool,
    },
}

/// Runs the command line.
pub fn run(cli: Cli) -> anyhow::Result<ExitCode> {
    ipc_types::logging::init(cli.log_format);
    // Before the first tensor op: libtorch and MKL read their kernel settings at first use.
    let kernels = crate::sac::kernels::select(cli.run.kernels).unavailable()?;
    tracing::info!(
        kernels = %kernels.kernels,
        products = kernels.products.name(),
        avx512_loops = kernels.avx512_loops,
        aten_cpu_capability = kernels.aten_cpu_capability.as_deref(),
        mkl_cbwr = kernels.mkl_cbwr.as_deref(),
        "numerical kernels"
    );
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
    let prepared = prepare(&cli)?;
    if let Prepared::Loop(_, PlantSpec::Sysfs(c)) = &prepared {
        probe_sysfs(c, cli.check_config).unavailable()?;
    }
    if cli.check_config {
        let verdict = match &prepared {
            Prepared::Loop(cfg, spec) => checkpoint_verdict(cfg, spec)?,
            Prepared::Skeleton(_) => None,
        };
        println!("rl-controller: configuration ok");
        if let Some(line) = verdict {
            println!("{line}");
        }
        return Ok(ExitCode::SUCCESS);
    }
    match prepared {
        Prepared::Skeleton(cfg) => {
            skeleton::run(&cfg)?;
        }
        Prepared::Loop(cfg, spec) => {
            if let Some(dir) = &cfg.checkpoint_dir {
                prove_writable("--checkpoint-dir", dir, true).unavailable()?;
            }
            if let Some(r) = &cfg.record {
                prove_writable("--record", &r.dir, true).unavailable()?;
            }
            let report = control::run(&cfg, &spec)?;
            if cli.json {
                println!("{}", serde_json::to_string(&report)?);
            }
        }
    }
    Ok(ExitCode::SUCCESS)
}

/// The sysfs files the run drives, found as its start would find them (each managed CPU's
/// hotplug and cpufreq files, the operating points, the thermal zones), with nothing written:
/// what is missing is unavailable (3) before anything starts, naming the file, rather than the
/// run failing (1) once it has started. `--check-config` (`check_only`) stops there; a run
/// that cannot start then puts the managed cores in the safe state as far as the files allow,
/// as a failed open of the plant does.
fn probe_sysfs(c: &SysfsConfig, check_only: bool) -> anyhow::Result<()> {
    let Err(e) = SysfsPlant::probe(c.clone()) else {
        return Ok(());
    };
    if !check_only {
        let report = write_safe_state(&c.root, &c.managed_cpus, &c.opp_khz);
        for err in &report.errors {
            tracing::error!(error = %err, "safe state not fully written");
        }
    }
    Err(anyhow::Error::new(e).context(format!(
        "--plant sysfs: the machine under [sysfs] root {} lacks what the run needs (nothing \
         started); fix [sysfs] managed_cpus, opp_khz or thermal_zones to match it",
        c.root.display()
    )))
}

/// `--check-config`: the line saying what the start would do with the checkpoint directory's
/// checkpoint (resume it, or set it aside and start fresh), with a warning logged when it would
/// not be resumed; `None` without a checkpoint directory. A checkpoint that cannot be read at
/// all (a directory in its place, say) is unavailable, as at a start.
fn checkpoint_verdict(cfg: &ControlConfig, spec: &PlantSpec) -> anyhow::Result<Option<String>> {
    let (Some(verdict), Some(dir)) = (
        control::check_checkpoint(cfg, spec).unavailable()?,
        &cfg.checkpoint_dir,
    ) else {
        return Ok(None);
    };
    match &verdict {
        control::CheckpointVerdict::SetAside(reason) => {
            tracing::warn!(reason, "the checkpoint will not be resumed");
        }
        control::CheckpointVerdict::Resumes {
            step, last_step, ..
        } if verdict.makes_no_step() => {
            tracing::warn!(
                step,
                last_step,
                "the run would make no step: give a longer --hours"
            );
        }
        _ => {}
    }
    Ok(Some(format!(
        "rl-controller: checkpoint in {}: {verdict}",
        dir.display()
    )))
}

/// What the command line asks for, checked.
enum Prepared {
    Skeleton(skeleton::SkeletonConfig),
    Loop(Box<ControlConfig>, PlantSpec),
}

/// Every check of the command line and the config files, before anything starts: errors of
/// the settings are [`ExitClass::Usage`](ipc_types::exit::ExitClass), a checkpoint directory
/// that cannot be written is unavailable. `--check-config` stops after this and, on sysfs,
/// the probe of the machine's files ([`probe_sysfs`]).
fn prepare(cli: &Cli) -> anyhow::Result<Prepared> {
    let names = ServiceNames::new(&cli.prefix).usage()?;
    let file = file_config(cli)?;
    if let Some(dir) = &cli.run.checkpoint_dir {
        prove_writable("--checkpoint-dir", dir, false).unavailable()?;
    }
    if let Some(dir) = &cli.run.record {
        prove_writable("--record", dir, false).unavailable()?;
        if run_record::is_completed(dir) {
            return Err(ipc_types::exit::usage(format!(
                "--record {}: it holds a finished run ({} says completed); record into another \
                 directory, or remove that one first",
                dir.display(),
                dir.join(run_record::RUN_JSON).display()
            )));
        }
    }
    if cli.skeleton {
        return Ok(Prepared::Skeleton(skeleton::SkeletonConfig {
            names,
            summary_interval: Duration::from_millis(cli.summary_interval_ms),
            period: Duration::from_millis(cli.period_ms),
            alpha_min: file.sac.alpha_min,
            alpha_max: file.sac.alpha_max,
            exit_after_decisions: cli.exit_after_decisions,
        }));
    }
    let spec = plant_spec(cli, &file)?;
    // The plant's own checks, which building it would make only after the start.
    match &spec {
        PlantSpec::Sysfs(c) => {
            c.check_root().unavailable()?;
            c.check_values().usage()?;
            if let Some(cpu) = first_repeat(&c.managed_cpus) {
                return Err(exit::usage(format!(
                    "[sysfs] managed_cpus lists CPU {cpu} more than once: list each CPU once"
                )));
            }
        }
        PlantSpec::Sim(c) => c
            .validate()
            .context("the simulated plant ([procedure] and plant_config)")
            .usage()?,
    }
    let period_s = match &spec {
        PlantSpec::Sim(c) => c.control_period_s,
        PlantSpec::Sysfs(c) => c.control_period_s,
    };
    check_positive_flags(cli)?;
    let max_steps = match cli.run.hours {
        Some(h) => Some(control_steps(h, period_s)?),
        None => None,
    };
    Ok(Prepared::Loop(
        Box::new(ControlConfig {
            names,
            mode: cli.run.mode,
            speed: cli.run.speed,
            seed: cli.run.seed,
            checkpoint_dir: cli.run.checkpoint_dir.clone(),
            max_steps,
            timing: AlphaTiming {
                latency: cli.run.latency,
                window_s: cli.run.window_min.map(|m| m * 60.0),
            },
            file,
            record: cli.run.record.clone().map(|dir| RecordConfig {
                dir,
                telemetry_every_s: cli.run.record_every_s,
            }),
        }),
        spec,
    ))
}

/// `--config` (or the defaults) with `--alpha-semantics` and `--learner` applied, refused when its settings
/// contradict the command line.
fn file_config(cli: &Cli) -> anyhow::Result<FileConfig> {
    let mut file = match &cli.run.config {
        Some(path) => FileConfig::load(path).usage()?,
        None => FileConfig::default(),
    };
    if let Some(a) = cli.run.alpha_semantics {
        file.procedure.alpha = a;
    }
    if let Some(l) = cli.run.learner {
        file.procedure.learner = l;
    }
    if file.procedure.learner == child_args::Learner::ResidualPid
        && cli.run.plant == PlantKind::Sysfs
    {
        return Err(exit::usage(
            "--learner residual-pid is for the simulated plant (the PID's power table comes from its model)",
        ));
    }
    if file.procedure.control_period_s.is_some() && cli.run.plant == PlantKind::Sysfs {
        return Err(exit::usage(
            "[procedure] control_period_s is for the simulated plant; on --plant sysfs set [sysfs] control_period_s",
        ));
    }
    // Simulation settings would be ignored on the machine: refused rather than ignored.
    if cli.run.plant == PlantKind::Sysfs {
        if file.procedure.sensors.is_some() {
            return Err(exit::usage(
                "[procedure] sensors chooses the simulated sensors' node; on --plant sysfs the \
                 sensors are [sysfs] zones: remove it",
            ));
        }
        if let Some(p) = &file.plant_config {
            return Err(exit::usage(format!(
                "plant_config = {:?} is the simulator's configuration; on --plant sysfs the \
                 plant is the machine ([sysfs]): remove it",
                p.display().to_string()
            )));
        }
    }
    file.procedure.check_levers().map_err(exit::usage)?;
    if let AlphaSemantics::Fixed(a) = file.procedure.alpha {
        let (min, max) = (file.sac.alpha_min, file.sac.alpha_max);
        if !(min..=max).contains(&a) {
            return Err(exit::usage(format!(
                "α fixed at {a} (--alpha-semantics or [procedure] alpha) is outside [sac] \
                 alpha_min..alpha_max [{min}, {max}]: a fixed α is held inside the bounds a \
                 supervisor's is"
            )));
        }
    }
    let (min, max) = (file.sac.alpha_min, file.sac.alpha_max);
    for sch in file
        .procedure
        .schedule
        .iter()
        .filter(|s| s.lever == Lever::Alpha)
    {
        if let Some(v) = sch.values().into_iter().find(|v| !(min..=max).contains(v)) {
            return Err(exit::usage(format!(
                "[[procedure.schedule]] of alpha: value {v} is outside [sac] \
                 alpha_min..alpha_max [{min}, {max}]: a scheduled α is held inside the bounds a \
                 supervisor's is"
            )));
        }
    }
    check_alpha_sources(cli, &file)?;
    if !file.procedure.schedule.is_empty() && cli.run.mode == AlphaMode::Supervised {
        return Err(exit::usage(
            "[[procedure.schedule]] moves levers without a supervisor, so there is none to take decisions from: use --mode auto",
        ));
    }
    if let (AlphaSemantics::Fixed(a), AlphaMode::Supervised) = (file.procedure.alpha, cli.run.mode)
    {
        return Err(exit::usage(format!(
            "α semantics fixed:{a} fixes α for the whole run, so there is no supervisor to take decisions from: use --mode auto"
        )));
    }
    Ok(file)
}

/// A fixed α and an α schedule both set α for the whole run: the schedule's would win and
/// the fixed value be ignored, so the pair is refused, naming where each comes from.
fn check_alpha_sources(cli: &Cli, file: &FileConfig) -> anyhow::Result<()> {
    let AlphaSemantics::Fixed(a) = file.procedure.alpha else {
        return Ok(());
    };
    if !file
        .procedure
        .schedule
        .iter()
        .any(|s| s.lever == Lever::Alpha)
    {
        return Ok(());
    }
    let fixed = match cli.run.alpha_semantics {
        Some(AlphaSemantics::Fixed(_)) => format!("--alpha-semantics fixed:{a}"),
        _ => format!("[procedure] alpha = \"fixed:{a}\""),
    };
    Err(exit::usage(format!(
        "{fixed} and an alpha [[procedure.schedule]] in --config both set α, and the schedule \
         would override the fixed value: keep one (drop the schedule of alpha, or the fixed α)"
    )))
}

/// The plant `--plant` asks for: the simulator (its preset or `plant_config`, with the
/// `[procedure]` overrides) or the `[sysfs]` machine.
fn plant_spec(cli: &Cli, file: &FileConfig) -> anyhow::Result<PlantSpec> {
    Ok(match cli.run.plant {
        PlantKind::Sim => {
            let scenario = cli.run.scenario;
            let mut sim = match &file.plant_config {
                Some(path) => SimConfig::from_toml_file(path, scenario).usage()?,
                None => SimConfig::preset(scenario),
            };
            file.procedure.plant().apply_to(&mut sim);
            PlantSpec::Sim(Box::new(sim))
        }
        PlantKind::Sysfs => PlantSpec::Sysfs(file.sysfs.clone().ok_or_else(|| {
            exit::usage("--plant sysfs needs a [sysfs] section in --config (see rl-controller/config/controller.toml)")
        })?),
    })
}

/// `--hours`, `--record-every-s` and `--window-min` must be positive numbers.
fn check_positive_flags(cli: &Cli) -> anyhow::Result<()> {
    let positive = |flag: &str, unit: &str, v: f64| {
        if v.is_finite() && v > 0.0 {
            Ok(())
        } else {
            Err(exit::usage(format!(
                "{flag} must be a positive number of {unit} (got {v})"
            )))
        }
    };
    if let Some(h) = cli.run.hours {
        positive("--hours", "hours", h)?;
    }
    positive("--record-every-s", "seconds", cli.run.record_every_s)?;
    if let Some(w) = cli.run.window_min {
        positive("--window-min", "minutes", w)?;
    }
    Ok(())
}

/// The control steps `--hours hours` makes with a control period of `period_s` seconds;
/// refused when that is none (a run shorter than half a period would "complete" at once).
fn control_steps(hours: f64, period_s: f64) -> anyhow::Result<u64> {
    let steps = (hours * 3600.0 / period_s).round();
    if steps >= 1.0 {
        // Saturates past u64::MAX: a run that long stops only on a signal anyway.
        return Ok(steps as u64);
    }
    let one_period_h = period_s / 3600.0;
    Err(exit::usage(format!(
        "--hours {hours} is shorter than one control period ({period_s} s, {one_period_h} h): \
         the run would make no control step; give --hours {one_period_h} or more, or leave \
         --hours out to run until stopped"
    )))
}

/// The first value `values` holds more than once.
fn first_repeat<T: PartialEq>(values: &[T]) -> Option<&T> {
    values
        .iter()
        .enumerate()
        .find_map(|(i, v)| values[..i].contains(v).then_some(v))
}

/// Proves that `flag`'s directory `dir` can be written before the first step, so that a run
/// does not learn for an hour and then die at its first checkpoint or record. With `create`,
/// `dir` is created and a probe file written and removed in it; without, the directory (or, if
/// it does not exist yet, its nearest existing parent) is probed, and nothing is left behind.
fn prove_writable(flag: &str, dir: &std::path::Path, create: bool) -> anyhow::Result<()> {
    let target = if create {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("{flag} {}: cannot create the directory", dir.display()))?;
        dir.to_path_buf()
    } else {
        let mut d = dir.to_path_buf();
        while !d.exists() {
            match d.parent() {
                Some(p) if !p.as_os_str().is_empty() => d = p.to_path_buf(),
                _ => {
                    d = PathBuf::from(".");
                    break;
                }
            }
        }
        if !d.is_dir() {
            bail!(
                "{flag} {}: {} is not a directory",
                dir.display(),
                d.display()
            );
        }
        d
    };
    tempfile::NamedTempFile::new_in(&target)
        .map(drop)
        .with_context(|| {
            format!(
                "{flag} {}: cannot write in {} (it needs a writable directory)",
                dir.display(),
                target.display()
            )
        })
}

/// Runs one benchmark and prints its report.
fn run_bench(b: BenchCommand) -> anyhow::Result<()> {
    let cfg = crate::sac::SacConfig::default();
    match b {
        BenchCommand::Pendulum { steps, seed, json } => bench_pendulum(&cfg, steps, seed, json),
        BenchCommand::Sac {
            obs,
            act,
            updates,
            decisions,
            learner,
            json,
        } => {
            let r = crate::bench::sac(obs, act, learner, &cfg, updates, decisions);
            if json {
                println!("{}", serde_json::to_string(&r)?);
            } else {
                println!(
                    "SAC obs {} act {} batch {}, learner {}: {:.1} train steps/s ({:.2} GFLOP/s), decision p50 {:.1} µs p99 {:.1} µs, RSS {:.0} MB, {} thread(s)",
                    r.obs,
                    r.act,
                    r.batch,
                    r.learner,
                    r.train_steps_per_s,
                    r.gflops,
                    r.decision_us_p50,
                    r.decision_us_p99,
                    r.rss_mb,
                    r.threads
                );
            }
            Ok(())
        }
        BenchCommand::Bound {
            obs,
            act,
            rounds,
            updates,
            reps,
            learner,
            json,
        } => bench_bound(obs, act, learner, &cfg, rounds, updates, reps, json),
        BenchCommand::Checkpoint {
            transitions,
            reps,
            real_time_s,
            every,
            dir,
            seed,
            json,
        } => {
            if transitions.is_empty() || transitions.contains(&0) {
                return Err(exit::usage(format!(
                    "--transitions needs ring sizes of at least 1 (got {transitions:?})"
                )));
            }
            if real_time_s > 0 && every == 0 {
                return Err(exit::usage("--every must be at least 1 period"));
            }
            let tmp = tempfile::tempdir().context("creating a temporary directory")?;
            let dir = dir.unwrap_or_else(|| tmp.path().to_path_buf());
            let r = crate::bench::checkpoint::run(
                &dir,
                &transitions,
                reps,
                real_time_s,
                every,
                seed,
                |what| eprintln!("bench checkpoint: {what}"),
            )?;
            if json {
                println!("{}", serde_json::to_string(&r)?);
            } else {
                print_checkpoint_bench(&r);
            }
            Ok(())
        }
    }
}

/// `bench bound`: each round on stderr as it ends, then the report.
#[allow(clippy::too_many_arguments)] // the subcommand's own flags, passed through
fn bench_bound(
    obs: usize,
    act: usize,
    learner: crate::control::learner::Learner,
    cfg: &crate::sac::SacConfig,
    rounds: usize,
    updates: usize,
    reps: usize,
    json: bool,
) -> anyhow::Result<()> {
    if rounds == 0 || updates == 0 || reps == 0 {
        return Err(exit::usage(
            "--rounds, --updates and --reps need at least 1 each",
        ));
    }
    let plan = crate::bench::bound::Plan {
        rounds,
        updates,
        sittings: 5,
        reps,
    };
    let mut i = 0;
    let r = crate::bench::bound::run(obs, act, learner, cfg, plan, |round| {
        i += 1;
        eprintln!(
            "bench bound: round {i}/{rounds}: products {:.0} µs (bound {:.1} steps/s), trained {:.1} steps/s: {:.1} % of the bound",
            round.products_us,
            round.bound_steps_per_s,
            round.train_steps_per_s,
            100.0 * round.share
        );
    })?;
    if json {
        println!("{}", serde_json::to_string(&r)?);
    } else {
        let ci = r.share_ci95.map_or_else(String::new, |[lo, hi]| {
            format!(" (95 % CI {:.1} to {:.1} %)", 100.0 * lo, 100.0 * hi)
        });
        println!(
            "SAC obs {} act {} batch {}, learner {}, products by {}: training at {:.1} % of the products' bound{ci}, mean of {} rounds of {} steps",
            r.obs,
            r.act,
            r.batch,
            r.learner,
            r.products,
            100.0 * r.share_mean,
            r.rounds.len(),
            r.updates
        );
    }
    Ok(())
}

/// `bench pendulum`, with a progress bar while it trains.
fn bench_pendulum(
    cfg: &crate::sac::SacConfig,
    steps: usize,
    seed: u64,
    json: bool,
) -> anyhow::Result<()> {
    let bar = indicatif::ProgressBar::new(steps as u64);
    bar.set_style(indicatif::ProgressStyle::with_template(
        "{bar:40} {pos}/{len} steps, last return {msg} [{elapsed} < {eta}]",
    )?);
    let r = crate::bench::pendulum(cfg, steps, seed, |done, ret| {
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
    Ok(())
}

fn print_checkpoint_bench(r: &crate::bench::checkpoint::CheckpointBenchReport) {
    let mb = |b: u64| b as f64 / 1e6;
    for row in &r.sizes {
        println!(
            "{:>8} transitions: whole ring {:.2} MB (snapshot {:.1} ms, write {:.1} ms)",
            row.transitions,
            mb(row.whole.bytes),
            row.whole.snapshot_ms,
            row.whole.write_ms
        );
        for w in &row.hourly {
            println!(
                "           hourly: {:.2} MB (snapshot {:.1} ms, write {:.1} ms)",
                mb(w.bytes),
                w.snapshot_ms,
                w.write_ms
            );
        }
    }
    if let Some(rt) = &r.real_time {
        match rt.deviation {
            Some(d) => println!(
                "real time, {} transitions, {} periods, a checkpoint every {}: period start deviation p50 {:.3} ms, p99 {:.3} ms, worst {:.3} ms; {} overruns",
                rt.transitions,
                rt.periods,
                rt.every,
                d.p50_ms,
                d.p99_ms,
                d.max_ms,
                rt.deadline_overruns
            ),
            None => println!("real time: no period measured"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `--hours` becomes whole control steps, rounded; none at all is refused (2), naming the
    /// hours, the period and the least hours of one step. Regression: 0 steps ran and
    /// "completed".
    #[test]
    fn hours_are_whole_control_steps_and_none_is_refused() {
        assert_eq!(control_steps(24.0, 1.0).unwrap(), 86_400);
        assert_eq!(control_steps(1.0 / 3600.0, 1.0).unwrap(), 1);
        assert_eq!(control_steps(0.6 / 3600.0, 1.0).unwrap(), 1);
        assert_eq!(control_steps(1e300, 1.0).unwrap(), u64::MAX);
        for (hours, period_s) in [(0.0001, 1.0), (0.002, 1e9), (f64::MIN_POSITIVE, 0.5)] {
            let e = control_steps(hours, period_s).unwrap_err();
            assert_eq!(exit::code_of(&e), exit::USAGE, "{e:#}");
            let text = format!("{e:#}");
            let one = (period_s / 3600.0).to_string();
            for needle in [
                &format!("--hours {hours} "),
                &format!("({period_s} s"),
                &one,
            ] {
                assert!(text.contains(needle.as_str()), "{needle:?} in {text}");
            }
        }
    }

    #[test]
    fn first_repeat_finds_the_first_value_listed_again() {
        assert_eq!(first_repeat(&[1, 2, 3]), None);
        assert_eq!(first_repeat(&[1, 2, 1, 2]), Some(&1));
        assert_eq!(first_repeat(&[3, 2, 2, 3]), Some(&2));
        assert_eq!(first_repeat::<usize>(&[]), None);
    }
}
