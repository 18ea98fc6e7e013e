//! `astrea experiment` and `astrea report`: the paper's three experiments as runs of the real
//! processes (the controller alone against the controller plus a supervisor), in parallel,
//! resumable, with the paper's tables and figures as output.
//!
//! Layout: each run lives in the *run store* (`--runs-dir`, default `runs/` next to `--out`),
//! in a directory named by its key ([`spec::RunKey`]): `key.json`, the controller's recording
//! (`episodes.csv`, `alpha.csv`, `telemetry.csv`, `run.json`, declared in the `run-record`
//! crate) and both logs. A run whose key
//! matches and whose `run.json` says completed is not run again, which is how a protocol is
//! resumed and how baselines are shared. The experiment's own files go to `--out`.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use anyhow::{Context, bail};
use ipc_types::latency::LatencyModel;
use tracing::{info, warn};

use crate::collect::{self, MergedAlpha, MergedEpisode, MergedTelemetry, Meta, Results};
use crate::exec::{self, Outcome};
use crate::figures;
use crate::report;
use crate::spec::{self, ExpScenario, Plan, SupervisorKind, model_id};

/// `astrea experiment` arguments.
#[derive(Debug, Clone, clap::Args)]
pub struct ExperimentArgs {
    /// The experiment: ground lab (60 min window, 60 °C), ISS short cycle (15 min, 57 °C) or ISS
    /// orbital cycle (90 min, 57 °C).
    #[arg(long, value_enum)]
    pub scenario: ExpScenario,
    /// Simulated hours per run.
    #[arg(long, default_value_t = 24.0)]
    pub hours: f64,
    /// Repetitions per arm (seeds --seed, --seed + 1, …).
    #[arg(long, default_value_t = 3, value_parser = clap::value_parser!(u32).range(1..))]
    pub repetitions: u32,
    /// The agentic arm's supervisor: the LLM, the prompt's rules as code, or scripted (CI).
    #[arg(long, value_enum, default_value_t = SupervisorKind::Llm)]
    pub supervisor: SupervisorKind,
    /// GGUF model for `--supervisor llm`.
    #[arg(long, default_value = "models/SmolLM2-135M-Instruct.Q4_1.gguf")]
    pub model: PathBuf,
    /// When a decision takes effect: real (measured × speed), fixed:<s>, scale:<k> or paper
    /// (the 13 latencies measured in flight). A modelled latency makes runs reproducible.
    #[arg(long, default_value = "paper")]
    pub latency: String,
    /// The supervisor's window in minutes of mission time (default: the scenario's).
    #[arg(long)]
    pub window: Option<f64>,
    /// Simulation speed: max, or simulated seconds per wall second.
    #[arg(long, default_value = "max")]
    pub speed: String,
    /// First seed.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// What an accepted α does in the agentic arm: `freeze` replaces α and stops automatic
    /// tuning (procedure v1), `tune` writes it into log α and tuning goes on.
    #[arg(long, default_value = "freeze")]
    pub alpha_semantics: String,
    /// Both arms: which node the simulated sensors read, `hotspot` (procedure v1), `die` or
    /// `board` (see docs/plant.md).
    #[arg(long, default_value = "hotspot")]
    pub sensors: String,
    /// Both arms: when a peak reading is a violation, `>=` (procedure v1) or `>`.
    #[arg(long, default_value = ">=")]
    pub violation: String,
    /// Both arms: least cool-down after a violation, s of mission time (0: the start threshold
    /// alone, procedure v1).
    #[arg(long, default_value_t = 0.0)]
    pub cooldown_min_s: f64,
    /// Runs at once (default: the number of cores).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..256))]
    pub jobs: Option<u64>,
    /// Output directory (default: results/<scenario>-<supervisor>).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// The run store (default: `runs` next to the output directory).
    #[arg(long)]
    pub runs_dir: Option<PathBuf>,
}

/// Exit code when interrupted (the finished runs are kept).
pub const EXIT_INTERRUPTED: u8 = 130;

fn check(a: &ExperimentArgs) -> anyhow::Result<(Plan, PathBuf, PathBuf)> {
    if !(a.hours.is_finite() && a.hours > 0.0) {
        bail!(
            "--hours must be a positive number of simulated hours (got {})",
            a.hours
        );
    }
    let window_min = a.window.unwrap_or_else(|| a.scenario.default_window_min());
    if !(window_min.is_finite() && window_min > 0.0) {
        bail!("--window must be a positive number of minutes (got {window_min})");
    }
    let latency: LatencyModel = a.latency.parse()?;
    let speed_ok = a.speed == "max"
        || a.speed
            .parse::<f64>()
            .is_ok_and(|x| x.is_finite() && x > 0.0);
    if !speed_ok {
        bail!(
            "bad --speed {:?}: use max or a positive factor such as 60",
            a.speed
        );
    }
    if latency == LatencyModel::Real && a.speed == "max" {
        bail!(
            "--latency real needs a finite --speed (real latency = wall latency × speed); \
             use a modelled latency (paper, fixed:<s>) with --speed max"
        );
    }
    let alpha_semantics = match a.alpha_semantics.as_str() {
        "freeze" => None,
        "tune" => Some("tune".to_owned()),
        other => bail!(
            "bad --alpha-semantics {other:?}: use freeze or tune (a fixed α is the dose-response, \
             which has no supervisor)"
        ),
    };
    let option = |flag: &str, value: &str, allowed: &str| {
        anyhow::anyhow!("bad {flag} {value:?}: use one of {allowed}")
    };
    let sensors: thermal_plant::SensorPlacement =
        serde_json::from_value(serde_json::Value::String(a.sensors.clone()))
            .map_err(|_| option("--sensors", &a.sensors, "hotspot, die, board"))?;
    let violation: thermal_plant::ViolationTest =
        serde_json::from_value(serde_json::Value::String(a.violation.clone()))
            .map_err(|_| option("--violation", &a.violation, ">=, >"))?;
    if !(a.cooldown_min_s.is_finite() && a.cooldown_min_s >= 0.0) {
        bail!(
            "--cooldown-min-s must be a number of seconds >= 0 (got {})",
            a.cooldown_min_s
        );
    }
    let procedure = spec::PlantProcedure {
        sensors: (sensors != Default::default()).then_some(sensors),
        violation: (violation != Default::default()).then_some(violation),
        cooldown_min_s: (a.cooldown_min_s > 0.0).then_some(a.cooldown_min_s),
    };
    let model = if a.supervisor == SupervisorKind::Llm {
        if !a.model.is_file() {
            bail!(
                "model {} not found: run `make bootstrap` (it downloads SmolLM2-135M) or pass --model PATH",
                a.model.display()
            );
        }
        Some(a.model.clone())
    } else {
        None
    };
    let out = a.out.clone().unwrap_or_else(|| {
        let sem = alpha_semantics
            .as_deref()
            .map(|s| format!("-{s}"))
            .unwrap_or_default();
        let sensors = procedure
            .sensors
            .map(|p| format!("-{}", p.name()))
            .unwrap_or_default();
        let violation = if procedure.violation.is_some() {
            "-gt"
        } else {
            ""
        };
        let cooldown = procedure
            .cooldown_min_s
            .map(|t| format!("-cool{}", spec::fmt_num(t)))
            .unwrap_or_default();
        PathBuf::from("results").join(format!(
            "{}-{}{sem}{sensors}{violation}{cooldown}",
            a.scenario.name(),
            a.supervisor.name()
        ))
    });
    let runs_dir = a.runs_dir.clone().unwrap_or_else(|| {
        out.parent()
            .map_or_else(|| PathBuf::from("runs"), |p| p.join("runs"))
    });
    Ok((
        Plan {
            scenario: a.scenario,
            hours: a.hours,
            repetitions: a.repetitions,
            supervisor: a.supervisor,
            model,
            latency: latency.to_string(),
            window_min,
            speed: a.speed.clone(),
            seed: a.seed,
            alpha_semantics: alpha_semantics.clone(),
            procedure,
        },
        out,
        runs_dir,
    ))
}

/// Runs an experiment; see `astrea experiment --help`.
pub fn run(a: &ExperimentArgs) -> anyhow::Result<ExitCode> {
    let started = Instant::now();
    let (plan, out, runs_dir) = check(a)?;
    for d in [&out, &runs_dir] {
        std::fs::create_dir_all(d).with_context(|| format!("cannot create {}", d.display()))?;
    }
    let stop = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(sig, Arc::clone(&stop))
            .context("cannot install the SIGINT/SIGTERM handlers")?;
    }
    let specs = plan.runs(&runs_dir);
    let jobs = a.jobs.map_or_else(
        || std::thread::available_parallelism().map_or(1, usize::from),
        |j| j as usize,
    );
    info!(
        scenario = plan.scenario.name(),
        hours = plan.hours,
        repetitions = plan.repetitions,
        supervisor = plan.supervisor.name(),
        latency = plan.latency,
        window_min = plan.window_min,
        runs = specs.len(),
        jobs,
        out = %out.display(),
        runs_dir = %runs_dir.display(),
        "experiment"
    );
    let outcomes = exec::execute(&plan, &specs, jobs, &stop)?;
    let done: Vec<&spec::RunSpec> = specs
        .iter()
        .zip(&outcomes)
        .filter(|(_, o)| matches!(o, Outcome::Found | Outcome::Done))
        .map(|(s, _)| s)
        .collect();
    let failed: Vec<(&spec::RunSpec, &String)> = specs
        .iter()
        .zip(&outcomes)
        .filter_map(|(s, o)| match o {
            Outcome::Failed(e) => Some((s, e)),
            _ => None,
        })
        .collect();
    let interrupted = outcomes.contains(&Outcome::Interrupted);
    if done.is_empty() {
        warn!("no run finished: nothing to report");
    } else {
        collect::write_csvs(&out, &done)?;
        let meta = Meta {
            scenario: plan.scenario.name().to_owned(),
            hours: plan.hours,
            repetitions: plan.repetitions,
            window_min: plan.window_min,
            limit_c: plan.scenario.limit_c(),
            supervisor: plan.supervisor.name().to_owned(),
            latency_model: plan.latency.clone(),
            model: plan.model.as_deref().map(model_id),
            seed: plan.seed,
            alpha_semantics: plan.alpha_semantics.clone(),
            procedure: (!plan.procedure.is_v1()).then(|| plan.procedure.describe()),
        };
        let report = render(&out, meta)?;
        print_summary(&out, &report)?;
    }
    println!(
        "{} of {} runs finished ({} now), elapsed {:.0} s",
        done.len(),
        specs.len(),
        outcomes.iter().filter(|o| **o == Outcome::Done).count(),
        started.elapsed().as_secs_f64()
    );
    for (s, e) in &failed {
        eprintln!("run {} failed: {e}", s.label());
    }
    if interrupted || stop.load(Ordering::Relaxed) {
        eprintln!("interrupted: run the same command again to resume (finished runs are kept)");
        return Ok(ExitCode::from(EXIT_INTERRUPTED));
    }
    Ok(if failed.is_empty() {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    })
}

fn print_summary(out: &Path, report_md: &Path) -> anyhow::Result<()> {
    let text = std::fs::read_to_string(report_md)?;
    // The tables, up to the per-run list.
    for line in text.lines().take_while(|l| !l.starts_with("## Runs")) {
        println!("{line}");
    }
    println!(
        "Results: {}  Report: {}  Figures: {}/*.png, *.svg",
        out.join("results.json").display(),
        report_md.display(),
        out.display()
    );
    Ok(())
}

/// Builds `results.json`, `report.md` and the figures in `out` from its CSVs; returns the
/// report's path.
pub fn render(out: &Path, meta: Meta) -> anyhow::Result<PathBuf> {
    let runs = collect::read_runs(out)?;
    let alpha: Vec<MergedAlpha> = collect::read_merged(&out.join(run_record::ALPHA_CSV))?;
    let episodes: Vec<MergedEpisode> = collect::read_merged(&out.join(run_record::EPISODES_CSV))?;
    let telemetry: Vec<MergedTelemetry> =
        collect::read_merged(&out.join(run_record::TELEMETRY_CSV))?;
    let results = Results::new(meta, &runs, &alpha);
    let path = out.join("results.json");
    std::fs::write(&path, serde_json::to_string_pretty(&results)? + "\n")
        .with_context(|| format!("cannot write {}", path.display()))?;
    let figs = figures::draw_all(
        out,
        &figures::FigureData {
            scenario: &results.scenario,
            limit_c: results.limit_c,
            window_min: results.window_min,
            episodes: &episodes,
            alpha: &alpha,
            telemetry: &telemetry,
        },
    )?;
    let md = report::render(&results, &runs, &alpha, &episodes, &figs);
    let report = out.join("report.md");
    std::fs::write(&report, md).with_context(|| format!("cannot write {}", report.display()))?;
    Ok(report)
}

/// `astrea report DIR`: re-renders results.json, report.md and the figures from DIR's CSVs.
pub fn report_dir(dir: &Path) -> anyhow::Result<()> {
    let path = dir.join("results.json");
    let text = std::fs::read_to_string(&path).with_context(|| {
        format!(
            "cannot read {} (is {} the --out of an `astrea experiment`?)",
            path.display(),
            dir.display()
        )
    })?;
    let old: Results =
        serde_json::from_str(&text).with_context(|| format!("malformed {}", path.display()))?;
    let report = render(dir, old.meta())?;
    print_summary(dir, &report)
}
