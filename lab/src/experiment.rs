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
use std::time::Instant;

use anyhow::{Context, bail};
use child_args::{AlphaSemantics, Kernels, LatencyModel, Learner, Lever, Speed};
use ipc_types::exit::Classify;
use tracing::{info, warn};

use crate::collect::{self, MergedAlpha, MergedEpisode, MergedTelemetry, Meta, Results};
use crate::exec::{self, Outcome};
use crate::figures;
use crate::policies;
use crate::report;
use crate::spec::{self, ExpScenario, Plan, PlantProcedure, SupervisorKind, model_id};
use thermal_plant::{CooldownEnd, SensorPlacement, ViolationTest};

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
    /// The lever the agentic arm's supervisor moves (`llm-supervisor --lever`): `alpha` (the
    /// paper's), `safety-weight` or `utilisation-weight` (the reward's weights), or
    /// `cost-target` (`sac-lagrangian`'s target cost rate; with `--learner sac-lagrangian`).
    /// Each has its own tools, prompts and bounds (ipc-types/README.md); another lever makes
    /// other agentic runs on the same baselines.
    #[arg(long, default_value_t = Lever::Alpha)]
    pub lever: Lever,
    /// GGUF model for `--supervisor llm`.
    #[arg(long, default_value_os_t = ipc_types::paths::default_model())]
    pub model: PathBuf,
    /// When a decision takes effect: real (measured × speed), fixed:<s>, scale:<k> (measured ×
    /// k), paper (the paper's 13 latencies, from its ground experiment with the LLM on core 0)
    /// or paper:<k> (those times k). A modelled latency (fixed, paper) makes runs reproducible.
    #[arg(long, default_value_t = LatencyModel::Paper)]
    pub latency: LatencyModel,
    /// The supervisor's window in minutes of mission time (default: the scenario's; `--window`
    /// is the old spelling).
    #[arg(long = "window-min", visible_alias = "window")]
    pub window: Option<f64>,
    /// Simulation speed: max, or simulated seconds per wall second.
    #[arg(long, default_value_t = Speed::Max)]
    pub speed: Speed,
    /// First seed (the repetitions take it and the next ones; each below 2³², the width of
    /// the supervisor sampler's seed).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// What an accepted α does in the agentic arm: `freeze` replaces α and stops automatic
    /// tuning (procedure v1), `tune` writes it into log α and tuning goes on.
    #[arg(long, default_value_t = AlphaSemantics::Freeze)]
    pub alpha_semantics: AlphaSemantics,
    /// Both arms: the plant's procedure options.
    #[command(flatten)]
    pub procedure: ProcedureArgs,
    /// Both arms: the controller's kernels. `portable` (default) computes alike on every
    /// x86-64 machine with AVX2 and FMA; `native` takes the CPU's fastest (AVX-512 loops where
    /// it has them, MKL's products on an Intel CPU with AVX-512), whose runs repeat on that kind
    /// of CPU only and get keys of their own.
    #[arg(long, default_value_t = Kernels::Portable)]
    pub kernels: Kernels,
    /// Both arms: the controller's learner: `sac` (plain SAC, the paper's baseline),
    /// `sac-lagrangian` or `residual-pid` (docs/learner.md). Another learner makes other runs.
    #[arg(long, default_value_t = Learner::Sac)]
    pub learner: Learner,
    /// Runs at once (default: the number of cores).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..256))]
    pub jobs: Option<u64>,
    /// Output directory (default: results/<scenario>-<supervisor>).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// The run store (default: `runs` next to the output directory).
    #[arg(long)]
    pub runs_dir: Option<PathBuf>,
    /// Let this experiment's results replace those of another experiment in --out (without it,
    /// an --out whose results.json describes other settings is refused; the same settings
    /// resume).
    #[arg(long)]
    pub replace: bool,
}

/// The plant's procedure options on the command line (both arms; docs/plant.md). The
/// defaults are procedure v1.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct ProcedureArgs {
    /// Which node the simulated sensors read.
    #[arg(long, value_enum, default_value_t)]
    pub sensors: SensorPlacement,
    /// When a peak reading is a violation: at or above the limit (v1), or above it.
    #[arg(long, value_enum, default_value_t)]
    pub violation: ViolationTest,
    /// Least cool-down after a violation, s of mission time (0: the start threshold alone, v1).
    #[arg(long, default_value_t = 0.0)]
    pub cooldown_min_s: f64,
    /// What a cool-down after a violation waits for besides the start threshold: nothing more
    /// (v1), or the peak to stop falling.
    #[arg(long, value_enum, default_value_t)]
    pub cooldown_end: CooldownEnd,
    /// The control period, s (1 in procedure v1).
    #[arg(long, default_value_t = 1.0)]
    pub control_period_s: f64,
}

impl ProcedureArgs {
    /// The options, range-checked; v1's values are left out, so that keys stay v1's.
    pub fn resolve(&self) -> anyhow::Result<PlantProcedure> {
        if !(self.cooldown_min_s.is_finite() && self.cooldown_min_s >= 0.0) {
            bail!(
                "--cooldown-min-s must be a number of seconds >= 0 (got {})",
                self.cooldown_min_s
            );
        }
        if !(self.control_period_s.is_finite() && self.control_period_s > 0.0) {
            bail!(
                "--control-period-s must be a positive number of seconds (got {})",
                self.control_period_s
            );
        }
        Ok(PlantProcedure {
            sensors: Some(self.sensors).filter(|&s| s != SensorPlacement::default()),
            violation: Some(self.violation).filter(|&v| v != ViolationTest::default()),
            cooldown_min_s: Some(self.cooldown_min_s).filter(|&t| t != 0.0),
            cooldown_end: Some(self.cooldown_end).filter(|&c| c != CooldownEnd::default()),
            control_period_s: Some(self.control_period_s).filter(|&t| t != 1.0),
        })
    }
}

impl From<PlantProcedure> for ProcedureArgs {
    fn from(p: PlantProcedure) -> Self {
        ProcedureArgs {
            sensors: p.sensors.unwrap_or_default(),
            violation: p.violation.unwrap_or_default(),
            cooldown_min_s: p.cooldown_min_s.unwrap_or(0.0),
            cooldown_end: p.cooldown_end.unwrap_or_default(),
            control_period_s: p.control_period_s.unwrap_or(1.0),
        }
    }
}

/// What the default output directory's name says about a procedure (`-board-gt-settled`).
pub fn procedure_suffix(p: &PlantProcedure) -> String {
    let mut s = String::new();
    if let Some(x) = p.sensors {
        s += &format!("-{}", x.name());
    }
    if p.violation.is_some() {
        s += "-gt";
    }
    if let Some(t) = p.cooldown_min_s {
        s += &format!("-cool{}", spec::fmt_num(t));
    }
    if p.cooldown_end.is_some() {
        s += "-settled";
    }
    if let Some(t) = p.control_period_s {
        s += &format!("-period{}", spec::fmt_num(t));
    }
    s
}

pub use crate::exec::EXIT_INTERRUPTED;

/// Refuses a lever the learner does not have (the target cost rate is `sac-lagrangian`'s),
/// and α semantics other than `freeze` for a supervisor that sends no α.
fn check_lever(
    lever: Lever,
    learner: Learner,
    alpha_semantics: Option<AlphaSemantics>,
) -> anyhow::Result<()> {
    if lever == Lever::CostTarget && learner != Learner::SacLagrangian {
        bail!(
            "--lever cost-target is sac-lagrangian's target cost rate, and the learner is \
             {learner}: add --learner sac-lagrangian, or choose another --lever"
        );
    }
    if let (Some(s), false) = (alpha_semantics, lever == Lever::Alpha) {
        bail!(
            "--alpha-semantics {s} says what an accepted α does, and the supervisor moves \
             {lever}, not α: leave --alpha-semantics out"
        );
    }
    Ok(())
}

/// Refuses hours, seeds and a window no run can have; returns the window, minutes.
fn check_numbers(a: &ExperimentArgs) -> anyhow::Result<f64> {
    if !(a.hours.is_finite() && a.hours > 0.0) {
        bail!(
            "--hours must be a positive number of simulated hours (got {})",
            a.hours
        );
    }
    let last_seed = a
        .seed
        .checked_add(u64::from(a.repetitions).saturating_sub(1));
    if last_seed.is_none_or(|s| u32::try_from(s).is_err()) {
        bail!(
            "--seed {} with --repetitions {} goes past {}: the supervisor's sampler takes a \
             32-bit seed; give a smaller --seed",
            a.seed,
            a.repetitions,
            u32::MAX
        );
    }
    let window_min = a.window.unwrap_or_else(|| a.scenario.default_window_min());
    if !(window_min.is_finite() && window_min > 0.0) {
        bail!("--window-min must be a positive number of minutes (got {window_min})");
    }
    Ok(window_min)
}

/// Checks an experiment's arguments and resolves them into its plan, output directory and run
/// store.
pub fn check(a: &ExperimentArgs) -> anyhow::Result<(Plan, PathBuf, PathBuf)> {
    let window_min = check_numbers(a)?;
    let latency = a.latency;
    if latency == LatencyModel::Real && a.speed == Speed::Max {
        bail!(
            "--latency real needs a finite --speed (real latency = wall latency × speed); \
             use a modelled latency (paper, fixed:<s>) with --speed max"
        );
    }
    let alpha_semantics = match a.alpha_semantics {
        AlphaSemantics::Freeze => None,
        AlphaSemantics::Tune => Some(AlphaSemantics::Tune),
        other @ AlphaSemantics::Fixed(_) => bail!(
            "bad --alpha-semantics {other}: use freeze or tune (a fixed α is the dose-response, \
             which has no supervisor)"
        ),
    };
    let procedure = a.procedure.resolve()?;
    crate::spec::check_one_step(a.hours, &procedure)?;
    check_lever(a.lever, a.learner, alpha_semantics)?;
    let model = if a.supervisor == SupervisorKind::Llm {
        if a.model.is_dir() {
            return Err(ipc_types::exit::unavailable(format!(
                "model {} is a directory, not a GGUF file: pass --model PATH/TO/FILE.gguf",
                a.model.display()
            )));
        }
        if !a.model.is_file() {
            return Err(ipc_types::exit::unavailable(format!(
                "model {} not found: run `make bootstrap` (it downloads SmolLM2-135M), set \
                 ASTREA_MODELS_DIR, or pass --model PATH",
                a.model.display()
            )));
        }
        Some(a.model.clone())
    } else {
        None
    };
    let out = a.out.clone().unwrap_or_else(|| {
        let sem = alpha_semantics.map(|s| format!("-{s}")).unwrap_or_default();
        PathBuf::from("results").join(format!(
            "{}-{}{}{sem}{}",
            a.scenario.name(),
            a.supervisor.name(),
            spec::beyond_the_paper(a.lever, a.learner, "-"),
            procedure_suffix(&procedure)
        ))
    });
    let runs_dir = exec::runs_dir_for(&out, a.runs_dir.as_deref());
    Ok((
        Plan {
            scenario: a.scenario,
            hours: a.hours,
            repetitions: a.repetitions,
            supervisor: a.supervisor,
            lever: a.lever,
            model,
            latency,
            window_min,
            speed: a.speed,
            seed: a.seed,
            alpha_semantics,
            procedure,
            kernels: a.kernels,
            learner: a.learner,
        },
        out,
        runs_dir,
    ))
}

/// Runs an experiment; see `astrea experiment --help`.
pub fn run(a: &ExperimentArgs) -> anyhow::Result<ExitCode> {
    let started = Instant::now();
    let (plan, out, runs_dir) = check(a).usage()?;
    if !a.replace {
        refuse_another_experiment(&out, &plan).usage()?;
    }
    if plan.hours * 60.0 < plan.window_min {
        warn!(
            hours = plan.hours,
            window_min = plan.window_min,
            "--hours is shorter than one supervisor window: the agentic arm gets no decision"
        );
    }
    let specs = plan.runs(&runs_dir);
    info!(
        scenario = plan.scenario.name(),
        hours = plan.hours,
        repetitions = plan.repetitions,
        supervisor = plan.supervisor.name(),
        latency = %plan.latency,
        window_min = plan.window_min,
        out = %out.display(),
        runs_dir = %runs_dir.display(),
        "experiment"
    );
    let batch = exec::run_batch(plan.model.as_deref(), &specs, a.jobs, &[&out, &runs_dir])?;
    let done: Vec<&spec::RunSpec> = specs
        .iter()
        .enumerate()
        .filter(|(i, _)| batch.finished(*i))
        .map(|(_, s)| s)
        .collect();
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
            latency_model: plan.latency.to_string(),
            stats: (),
            model: plan.model.as_deref().map(model_id),
            seed: plan.seed,
            alpha_semantics: plan.alpha_semantics.map(|a| a.to_string()),
            lever: (plan.lever != Lever::Alpha).then(|| plan.lever.to_string()),
            learner: (plan.learner != Learner::Sac).then(|| plan.learner.to_string()),
            kernels: (plan.kernels != Kernels::Portable).then(|| plan.kernels.to_string()),
            procedure: (!plan.procedure.is_v1()).then(|| plan.procedure.describe()),
            procedure_options: plan.procedure,
            provenance: Some(collect::Provenance::now()),
        };
        let report = render(&out, meta, true)?;
        print_summary(&out, &report)?;
    }
    println!(
        "{} of {} runs finished ({} now), elapsed {:.0} s",
        done.len(),
        specs.len(),
        batch
            .outcomes
            .iter()
            .filter(|o| **o == Outcome::Done)
            .count(),
        started.elapsed().as_secs_f64()
    );
    Ok(batch.report_and_exit_code(|i| specs[i].label()))
}

/// The settings an experiment's `results.json` records (its statistics left out).
#[derive(Debug, serde::Deserialize)]
struct Made {
    scenario: String,
    hours: f64,
    supervisor: String,
    latency_model: String,
    window_min: f64,
    seed: u64,
    #[serde(default)]
    alpha_semantics: Option<String>,
    #[serde(default)]
    procedure_options: thermal_plant::PlantProcedure,
    #[serde(default)]
    lever: Option<String>,
    #[serde(default)]
    learner: Option<String>,
    #[serde(default)]
    kernels: Option<String>,
}

/// Refuses an `out` whose `results.json` was made with other settings than `plan`'s (the
/// same settings are a resume, and more or fewer repetitions of them the same experiment
/// grown or cut). A `results.json` that is not an experiment's (another command's, or
/// damaged) is refused too: it is not this experiment's to overwrite.
fn refuse_another_experiment(out: &Path, plan: &Plan) -> anyhow::Result<()> {
    let path = out.join("results.json");
    let Ok(text) = std::fs::read_to_string(&path) else {
        return Ok(());
    };
    // The settings alone: an interrupted experiment's results.json may lack statistics (an
    // arm with no run writes its means as null) and is still this experiment's to resume.
    let old = serde_json::from_str::<Made>(&text).map_err(|e| {
        anyhow::anyhow!(
            "--out {} holds a results.json that is not an experiment's ({e}): choose another \
             --out, or pass --replace to overwrite it",
            out.display()
        )
    })?;
    let (latency, semantics) = (
        plan.latency.to_string(),
        plan.alpha_semantics.map(|a| a.to_string()),
    );
    let lever = (plan.lever != Lever::Alpha).then(|| plan.lever.to_string());
    let learner = (plan.learner != Learner::Sac).then(|| plan.learner.to_string());
    let kernels = (plan.kernels != Kernels::Portable).then(|| plan.kernels.to_string());
    let ours = (
        kernels.as_deref(),
        plan.scenario.name(),
        plan.hours,
        plan.supervisor.name(),
        latency.as_str(),
        plan.window_min,
        plan.seed,
        semantics.as_deref(),
        plan.procedure,
        lever.as_deref(),
        learner.as_deref(),
    );
    let theirs = (
        old.kernels.as_deref(),
        old.scenario.as_str(),
        old.hours,
        old.supervisor.as_str(),
        old.latency_model.as_str(),
        old.window_min,
        old.seed,
        old.alpha_semantics.as_deref(),
        old.procedure_options,
        old.lever.as_deref(),
        old.learner.as_deref(),
    );
    if ours == theirs {
        return Ok(());
    }
    bail!(
        "--out {} holds another experiment (scenario {}, {} h, supervisor {} moving {}, \
         learner {}, kernels {}, latency {}, window {} min, seed {}): choose another --out, \
         or pass --replace to overwrite its results",
        out.display(),
        old.scenario,
        old.hours,
        old.supervisor,
        old.lever.as_deref().unwrap_or("alpha"),
        old.learner.as_deref().unwrap_or("sac"),
        old.kernels.as_deref().unwrap_or("portable"),
        old.latency_model,
        old.window_min,
        old.seed
    )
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
/// report's path. The non-learning controllers are simulated anew with `fresh_policies` (an
/// experiment's end); otherwise `policies.csv`'s rows are kept and only what it lacks (an older
/// experiment's file, from before a controller was shown) is simulated and written back.
pub fn render(out: &Path, meta: Meta, fresh_policies: bool) -> anyhow::Result<PathBuf> {
    let stored = if fresh_policies {
        Vec::new()
    } else {
        policies::read(out)?.unwrap_or_default()
    };
    let plant = if meta.scenario == "ground" {
        "ground"
    } else {
        "iss"
    };
    let seeds = meta.seed..meta.seed + u64::from(meta.repetitions);
    let policy_rows =
        policies::completed(&stored, plant, &meta.procedure_options, meta.hours, seeds)?;
    if policy_rows != stored {
        policies::write(out, &policy_rows)?;
    }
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
            runs: &runs,
            lever: results
                .lever
                .as_deref()
                .map(str::parse::<Lever>)
                .transpose()
                .map_err(|e| anyhow::anyhow!("results.json's lever: {e}"))?,
        },
    )?;
    let md = report::render(&results, &runs, &alpha, &episodes, &policy_rows, &figs)?;
    let report = out.join("report.md");
    std::fs::write(&report, md).with_context(|| format!("cannot write {}", report.display()))?;
    Ok(report)
}

/// `astrea report DIR`: re-renders results.json, report.md and the figures from DIR's CSVs.
pub fn report_dir(dir: &Path) -> anyhow::Result<()> {
    let path = dir.join("results.json");
    let text = std::fs::read_to_string(&path)
        .with_context(|| {
            format!(
                "cannot read {} (is {} the --out of an `astrea experiment`?)",
                path.display(),
                dir.display()
            )
        })
        .usage()?;
    let old: Results =
        serde_json::from_str(&text).with_context(|| format!("malformed {}", path.display()))?;
    let report = render(dir, old.meta(), false)?;
    print_summary(dir, &report)
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    /// The plan and output directory of `astrea experiment` (the ground, the rules) with
    /// `extra` flags.
    fn checked(out: &Path, extra: &[&str]) -> (Plan, PathBuf) {
        let mut argv = vec!["astrea", "experiment", "--scenario", "ground"];
        argv.extend_from_slice(&["--supervisor", "rules", "--out", out.to_str().unwrap()]);
        argv.extend_from_slice(extra);
        let cli = crate::cli::Cli::try_parse_from(argv).unwrap();
        let crate::cli::Command::Experiment(a) = cli.command else {
            unreachable!("parsed as an experiment")
        };
        let (plan, out, _) = check(&a).unwrap();
        (plan, out)
    }

    #[test]
    fn an_out_holding_what_is_not_this_experiment_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let (plan, out) = checked(dir.path(), &["--hours", "1"]);
        // Nothing there yet: a fresh experiment.
        refuse_another_experiment(&out, &plan).unwrap();
        // Another command's results.json (or a damaged one) is not overwritten.
        std::fs::write(out.join("results.json"), r#"{"not": "an experiment"}"#).unwrap();
        let e = refuse_another_experiment(&out, &plan).unwrap_err();
        assert!(format!("{e:#}").contains("not an experiment's"), "{e:#}");
        // A committed experiment (v2's ground rules, portable kernels) is this one resumed,
        // and another one for the native kernels.
        let committed = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../docs/results/v2/ground-rules/results.json");
        std::fs::copy(committed, out.join("results.json")).unwrap();
        let v2 = ["--hours", "24", "--repetitions", "5", "--violation", ">"];
        let (same, _) = checked(dir.path(), &v2);
        refuse_another_experiment(&out, &same).unwrap();
        let (native, _) = checked(dir.path(), &[&v2[..], &["--kernels", "native"]].concat());
        let e = refuse_another_experiment(&out, &native).unwrap_err();
        assert!(format!("{e:#}").contains("kernels portable"), "{e:#}");
    }
}
