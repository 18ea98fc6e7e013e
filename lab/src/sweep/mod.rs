//! `astrea sweep`: a grid of experiments, from a TOML spec, run on this machine or as a Slurm
//! job array, all writing the one run store.
//!
//! A spec's axes (scenario, supervisor, lever, α semantics, procedure, hours, window, latency,
//! seeds)
//! expand to points; each point is one repetition of an experiment, and so two runs (its
//! baseline and its agentic run) with the run keys `astrea experiment` uses: a run made by an
//! experiment is found again by a sweep and never run twice, and the baseline of a seed is
//! shared by every window and latency. The unique runs, in the order of the expansion, are
//! numbered; `run-one --index I` (what each Slurm array task calls) runs number I. Two tasks
//! never run the same run at once ([`crate::claim`]).
//!
//! [`report`] turns whatever has finished into the paired analysis per cell and the figures.

pub mod report;
pub mod slurm;

use child_args::{AlphaSemantics, LatencyModel, Learner, Lever, Speed};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, bail};
use serde::Deserialize;

use crate::claim;
use crate::exec;
use crate::experiment::{self, ExperimentArgs, ProcedureArgs};
use crate::spec::{ExpScenario, PlantProcedure, RunSpec, SupervisorKind, first_repeat, fmt_num};

/// Wall seconds per simulated hour of one run on one core, when the store has no finished run
/// to measure it from (a 24 h run of the controller alone took 8.0–9.0 min on one core of the
/// development machine; see README, "Status").
pub const DEFAULT_S_PER_SIM_HOUR: f64 = 21.0;

/// `astrea sweep` subcommands.
#[derive(Debug, Clone, clap::Subcommand)]
pub enum SweepCommand {
    /// Print the runs of a spec, how many are done, and the CPU time the rest should take.
    Plan(Common),
    /// Run the spec's unfinished runs on this machine, --jobs at once (Ctrl-C keeps what
    /// finished; the same command resumes).
    Run {
        /// The spec and the run store.
        #[command(flatten)]
        common: Common,
        /// Runs at once (default: the number of cores).
        #[arg(long, value_parser = clap::value_parser!(u64).range(1..256))]
        jobs: Option<u64>,
    },
    /// Write an sbatch job-array script for the unfinished runs (one array task = one run,
    /// one CPU) and submit it; with --dry-run only write it.
    Slurm(slurm::SlurmArgs),
    /// Run the spec's run number --index (what each Slurm array task calls; a run that is
    /// done, or claimed by a live task, is left alone).
    RunOne {
        /// The spec and the run store.
        #[command(flatten)]
        common: Common,
        /// The run's number, as `sweep plan` prints it.
        #[arg(long)]
        index: usize,
    },
    /// Merge whatever has finished into CSVs, report.md (the paired analysis per cell) and
    /// figures (heat maps of the paired differences over window × latency, line plots).
    Report {
        /// The spec and the run store.
        #[command(flatten)]
        common: Common,
        /// Output directory (default: the spec's `out`, or `<spec name>` next to the spec).
        #[arg(long)]
        out: Option<PathBuf>,
    },
}

/// What every sweep subcommand takes.
#[derive(Debug, Clone, clap::Args)]
pub struct Common {
    /// The sweep spec (TOML; see docs/sweeps/README.md).
    pub spec: PathBuf,
    /// The run store (default: the spec's `runs_dir`, or `runs` next to the spec).
    #[arg(long)]
    pub runs_dir: Option<PathBuf>,
}

/// A sweep spec, as written.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
#[expect(missing_docs)]
pub struct SweepSpec {
    /// A name, for the report and the Slurm job.
    pub name: String,
    /// The run store, relative to the spec's directory (default `runs`).
    #[serde(default)]
    pub runs_dir: Option<PathBuf>,
    /// Where `sweep report` writes, relative to the spec's directory (default: the name).
    #[serde(default)]
    pub out: Option<PathBuf>,
    /// Settings shared by every point.
    #[serde(default)]
    pub fixed: Fixed,
    pub axes: Axes,
}

/// Settings shared by every point.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Fixed {
    /// Simulation speed: `max` or a factor.
    pub speed: Speed,
    /// The GGUF model for the `llm` supervisor, relative to the spec's directory.
    pub model: Option<PathBuf>,
    /// The plant's procedure options when the `procedure` axis is not given.
    pub procedure: PlantProcedure,
    /// Both arms' learner (`sac`, `sac-lagrangian`, `residual-pid`).
    pub learner: Learner,
}

impl Default for Fixed {
    fn default() -> Self {
        Fixed {
            speed: Speed::Max,
            model: None,
            procedure: PlantProcedure::default(),
            learner: Learner::Sac,
        }
    }
}

/// The axes: every combination is a point.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Axes {
    /// Scenarios (`ground`, `iss-short`, `iss-orbital`).
    pub scenario: Vec<ExpScenario>,
    /// Supervisors of the agentic arm.
    #[serde(default = "default_supervisor")]
    pub supervisor: Vec<SupervisorKind>,
    /// The levers the agentic arm's supervisor moves (default: α alone).
    #[serde(default = "default_lever")]
    pub lever: Vec<Lever>,
    /// α semantics of the agentic arm (`freeze`, `tune`).
    #[serde(default = "default_alpha_semantics")]
    pub alpha_semantics: Vec<AlphaSemantics>,
    /// Procedure options (default: `fixed.procedure` alone).
    #[serde(default)]
    pub procedure: Vec<PlantProcedure>,
    /// Simulated hours per run.
    #[serde(default = "default_hours")]
    pub hours: Vec<f64>,
    /// Windows, minutes (default: each scenario's own).
    #[serde(default)]
    pub window_min: Vec<f64>,
    /// Latency models (`paper`, `paper:K`, `fixed:S`, `scale:K`).
    #[serde(default = "default_latency")]
    pub latency: Vec<LatencyModel>,
    /// Seeds: each point's repetition.
    pub seeds: Vec<u64>,
}

fn default_supervisor() -> Vec<SupervisorKind> {
    vec![SupervisorKind::Rules]
}

fn default_lever() -> Vec<Lever> {
    vec![Lever::Alpha]
}

fn default_alpha_semantics() -> Vec<AlphaSemantics> {
    vec![AlphaSemantics::Freeze]
}

fn default_hours() -> Vec<f64> {
    vec![24.0]
}

fn default_latency() -> Vec<LatencyModel> {
    vec![LatencyModel::Paper]
}

/// One point of the grid: one repetition of one experiment.
#[derive(Debug, Clone, PartialEq)]
#[expect(missing_docs)]
pub struct Point {
    pub scenario: ExpScenario,
    pub supervisor: SupervisorKind,
    /// The lever the supervisor moves.
    pub lever: Lever,
    /// Both arms' learner.
    pub learner: Learner,
    /// α semantics.
    pub alpha_semantics: AlphaSemantics,
    pub procedure: PlantProcedure,
    pub hours: f64,
    /// Window, minutes.
    pub window_min: f64,
    /// Latency model.
    pub latency: LatencyModel,
    pub seed: u64,
    /// Index of its baseline run in [`Sweep::runs`].
    pub baseline: usize,
    /// Index of its agentic run in [`Sweep::runs`].
    pub agentic: usize,
}

impl Point {
    /// The point's cell: everything but the seed, as text (for grouping and tables); the lever
    /// and the learner are named when they are not the paper's (α, `sac`).
    pub fn cell(&self) -> String {
        format!(
            "{} · {}{} · {} · {} · {} h · w{} · {}",
            self.scenario.name(),
            self.supervisor.name(),
            crate::spec::beyond_the_paper(self.lever, self.learner, " · "),
            self.alpha_semantics,
            if self.procedure.is_v1() {
                "v1".to_owned()
            } else {
                self.procedure.describe()
            },
            fmt_num(self.hours),
            fmt_num(self.window_min),
            self.latency
        )
    }
}

/// A spec, expanded.
#[derive(Debug, Clone)]
#[expect(missing_docs)]
pub struct Sweep {
    pub spec: SweepSpec,
    /// The spec file's directory (relative paths in the spec are relative to it).
    pub base: PathBuf,
    /// The run store.
    pub runs_dir: PathBuf,
    /// The model, resolved.
    pub model: Option<PathBuf>,
    /// The points, in expansion order.
    pub points: Vec<Point>,
    /// The unique runs, numbered.
    pub runs: Vec<RunSpec>,
}

impl Sweep {
    /// Reads and expands a spec; `runs_dir` overrides the spec's.
    pub fn load(path: &Path, runs_dir: Option<&Path>) -> anyhow::Result<Sweep> {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("cannot read the sweep spec {}", path.display()))?;
        let spec: SweepSpec =
            toml::from_str(&text).with_context(|| format!("bad sweep spec {}", path.display()))?;
        let base = path
            .parent()
            .map_or_else(|| PathBuf::from("."), Path::to_path_buf);
        let base = if base.as_os_str().is_empty() {
            PathBuf::from(".")
        } else {
            base
        };
        let runs_dir = runs_dir.map_or_else(
            || base.join(spec.runs_dir.clone().unwrap_or_else(|| "runs".into())),
            Path::to_path_buf,
        );
        Sweep::expand(spec, base, runs_dir)
            .with_context(|| format!("in the sweep spec {}", path.display()))
    }

    /// Expands a spec whose relative paths are relative to `base`.
    pub fn expand(spec: SweepSpec, base: PathBuf, runs_dir: PathBuf) -> anyhow::Result<Sweep> {
        check_axes(&spec.axes)?;
        let model = spec.fixed.model.as_ref().map(|m| base.join(m));
        if spec.axes.supervisor.contains(&SupervisorKind::Llm) && model.is_none() {
            bail!("the llm supervisor needs fixed.model (a GGUF file, relative to the spec)");
        }
        let mut points = Vec::new();
        let mut runs: Vec<RunSpec> = Vec::new();
        for args in experiments(&spec, &base, &runs_dir, model.as_deref()) {
            points.push(point(&args, &runs_dir, &mut runs)?);
        }
        Ok(Sweep {
            spec,
            base,
            runs_dir,
            model,
            points,
            runs,
        })
    }

    /// Where `sweep report` writes by default.
    pub fn out_dir(&self) -> PathBuf {
        self.base.join(
            self.spec
                .out
                .clone()
                .unwrap_or_else(|| PathBuf::from(&self.spec.name)),
        )
    }
}

/// Refuses a spec with an empty axis (no point at all).
fn check_axes(a: &Axes) -> anyhow::Result<()> {
    for (name, empty) in [
        ("axes.scenario", a.scenario.is_empty()),
        ("axes.supervisor", a.supervisor.is_empty()),
        ("axes.lever", a.lever.is_empty()),
        ("axes.alpha_semantics", a.alpha_semantics.is_empty()),
        ("axes.hours", a.hours.is_empty()),
        ("axes.latency", a.latency.is_empty()),
        ("axes.seeds", a.seeds.is_empty()),
    ] {
        if empty {
            bail!("{name} is empty: give at least one value");
        }
    }
    // Options equal to procedure v1's are v1's: `{}` and `{ violation = ">=" }` are one.
    let on_the_presets: Vec<PlantProcedure> = a
        .procedure
        .iter()
        .map(PlantProcedure::on_the_presets)
        .collect();
    for (name, repeated) in [
        ("axes.scenario", first_repeat(&a.scenario).map(as_written)),
        (
            "axes.supervisor",
            first_repeat(&a.supervisor).map(as_written),
        ),
        ("axes.lever", first_repeat(&a.lever).map(as_written)),
        (
            "axes.alpha_semantics",
            first_repeat(&a.alpha_semantics).map(as_written),
        ),
        (
            "axes.procedure",
            first_repeat(&on_the_presets).map(|p| match p.describe() {
                d if d.is_empty() => "procedure v1 (written two ways)".to_owned(),
                d => d,
            }),
        ),
        ("axes.hours", first_repeat(&a.hours).map(as_written)),
        (
            "axes.window_min",
            first_repeat(&a.window_min).map(as_written),
        ),
        ("axes.latency", first_repeat(&a.latency).map(as_written)),
        ("axes.seeds", first_repeat(&a.seeds).map(as_written)),
    ] {
        if let Some(value) = repeated {
            bail!(
                "{name} lists {value} twice: that is every point of it twice, the same runs \
                 counted as two pairs; list each value once"
            );
        }
    }
    Ok(())
}

/// A value as the spec writes it (TOML).
fn as_written<T: serde::Serialize + std::fmt::Debug>(v: &T) -> String {
    toml::Value::try_from(v).map_or_else(|_| format!("{v:?}"), |t| t.to_string())
}

/// Every combination of the axes, as the one-repetition experiment it is, in the order of the
/// expansion (the seed varying fastest).
fn experiments(
    spec: &SweepSpec,
    base: &Path,
    runs_dir: &Path,
    model: Option<&Path>,
) -> Vec<ExperimentArgs> {
    let a = &spec.axes;
    let procedures = if a.procedure.is_empty() {
        vec![spec.fixed.procedure]
    } else {
        a.procedure.clone()
    };
    let mut out = Vec::new();
    for &scenario in &a.scenario {
        let windows = if a.window_min.is_empty() {
            vec![scenario.default_window_min()]
        } else {
            a.window_min.clone()
        };
        let arms = a
            .supervisor
            .iter()
            .flat_map(|&s| a.lever.iter().map(move |&l| (s, l)));
        for (supervisor, lever) in arms {
            for &alpha_semantics in &a.alpha_semantics {
                for procedure in &procedures {
                    for &hours in &a.hours {
                        for &window_min in &windows {
                            for &latency in &a.latency {
                                for &seed in &a.seeds {
                                    out.push(ExperimentArgs {
                                        kernels: child_args::Kernels::Portable,
                                        learner: spec.fixed.learner,
                                        scenario,
                                        hours,
                                        repetitions: 1,
                                        supervisor,
                                        lever,
                                        model: model.map(Path::to_path_buf).unwrap_or_default(),
                                        latency,
                                        window: Some(window_min),
                                        speed: spec.fixed.speed,
                                        seed,
                                        alpha_semantics,
                                        procedure: ProcedureArgs::from(*procedure),
                                        jobs: None,
                                        out: Some(base.join("unused")),
                                        runs_dir: Some(runs_dir.to_path_buf()),
                                        replace: false,
                                    });
                                }
                            }
                        }
                    }
                }
            }
        }
    }
    out
}

/// The point of one combination, its two runs numbered in `runs` (a run already there, such as
/// a baseline shared by every window and latency, keeps its number).
fn point(args: &ExperimentArgs, runs_dir: &Path, runs: &mut Vec<RunSpec>) -> anyhow::Result<Point> {
    let (plan, _, _) = experiment::check(args)?;
    let [b, g]: [RunSpec; 2] = plan
        .runs(runs_dir)
        .try_into()
        .map_err(|_| anyhow::anyhow!("a repetition is two runs"))?;
    let mut number = |r: RunSpec| -> usize {
        if let Some(i) = runs.iter().position(|x| x.dir == r.dir) {
            i
        } else {
            runs.push(r);
            runs.len() - 1
        }
    };
    let baseline = number(b);
    let agentic = number(g);
    Ok(Point {
        scenario: args.scenario,
        supervisor: args.supervisor,
        lever: args.lever,
        learner: args.learner,
        alpha_semantics: args.alpha_semantics,
        procedure: plan.procedure,
        hours: args.hours,
        window_min: plan.window_min,
        latency: plan.latency,
        seed: args.seed,
        baseline,
        agentic,
    })
}

/// Where a run stands.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Status {
    /// Finished (its `run.json` says completed).
    Done,
    /// Claimed by a live task.
    Running,
    /// To do.
    Todo,
}

impl Status {
    /// Of one run.
    pub fn of(run: &RunSpec) -> Status {
        if exec::finished(run) {
            Status::Done
        } else if claim::live_holder(&run.dir).is_some() {
            Status::Running
        } else {
            Status::Todo
        }
    }

    fn name(self) -> &'static str {
        match self {
            Status::Done => "done",
            Status::Running => "running",
            Status::Todo => "to do",
        }
    }
}

/// Wall seconds per simulated hour, the median over the finished runs of `runs` (None: none
/// finished): the median, because runs made while the machine was busy with a build or a test
/// take several times as long and would pull a mean far from what a run takes on its own.
pub fn measured_s_per_hour<'a>(runs: impl IntoIterator<Item = &'a RunSpec>) -> Option<f64> {
    use statrs::statistics::{Data, Median};
    let rates: Vec<f64> = runs
        .into_iter()
        .filter(|r| exec::finished(r))
        .filter_map(|r| run_record::read_report(&r.dir).ok())
        .filter(|r| r.mission_time_s > 0.0)
        .map(|r| r.wall_s / (r.mission_time_s / 3600.0))
        .collect();
    (!rates.is_empty()).then(|| Data::new(rates).median())
}

fn plan(c: &Common) -> anyhow::Result<ExitCode> {
    let sweep = ipc_types::exit::Classify::usage(Sweep::load(&c.spec, c.runs_dir.as_deref()))?;
    let status: Vec<Status> = sweep.runs.iter().map(Status::of).collect();
    let count = |s: Status| status.iter().filter(|x| **x == s).count();
    println!(
        "sweep {}: {} points → {} runs ({} baseline, {} agentic); run store {}",
        sweep.spec.name,
        sweep.points.len(),
        sweep.runs.len(),
        sweep
            .runs
            .iter()
            .filter(|r| r.key.arm == crate::spec::Arm::Baseline)
            .count(),
        sweep
            .runs
            .iter()
            .filter(|r| r.key.arm == crate::spec::Arm::Agentic)
            .count(),
        sweep.runs_dir.display()
    );
    println!("| # | status | run | directory |\n|---|---|---|---|");
    for (i, (r, s)) in sweep.runs.iter().zip(&status).enumerate() {
        println!(
            "| {i} | {} | {} {} h, {} | {} |",
            s.name(),
            r.key.plant,
            fmt_num(r.key.hours),
            match (r.key.supervisor, r.key.window_min, &r.key.latency) {
                (Some(k), Some(w), Some(l)) => format!(
                    "{} w{} {l}{} seed {}",
                    k.name(),
                    fmt_num(w),
                    r.key
                        .alpha_semantics
                        .map(|a| format!(" {a}"))
                        .unwrap_or_default(),
                    r.key.seed
                ),
                _ => format!("baseline seed {}", r.key.seed),
            },
            r.dir.display()
        );
    }
    let (rate, source) = measured_s_per_hour(&sweep.runs)
        .map_or((DEFAULT_S_PER_SIM_HOUR, "default"), |r| {
            (r, "measured on this sweep's finished runs")
        });
    let todo_hours: f64 = sweep
        .runs
        .iter()
        .zip(&status)
        .filter(|(_, s)| **s == Status::Todo)
        .map(|(r, _)| r.key.hours)
        .fold(0.0, |a, h| a + h); // not `sum`: an empty f64 sum is -0.0, printed "-0.0 h"
    println!(
        "\n{} done, {} running elsewhere, {} to do; expected CPU time for the runs to do: {:.1} h \
         ({} simulated hours at {rate:.1} s per simulated hour, {source}; one core per run)",
        count(Status::Done),
        count(Status::Running),
        count(Status::Todo),
        todo_hours * rate / 3600.0,
        fmt_num(todo_hours)
    );
    Ok(ExitCode::SUCCESS)
}

/// Runs a sweep subcommand.
pub fn run(cmd: &SweepCommand) -> anyhow::Result<ExitCode> {
    match cmd {
        SweepCommand::Plan(c) => plan(c),
        SweepCommand::Run { common, jobs } => {
            let sweep = ipc_types::exit::Classify::usage(Sweep::load(
                &common.spec,
                common.runs_dir.as_deref(),
            ))?;
            let batch = exec::run_batch(
                sweep.model.as_deref(),
                &sweep.runs,
                *jobs,
                &[&sweep.runs_dir],
            )?;
            let done = (0..sweep.runs.len()).filter(|&i| batch.finished(i)).count();
            println!(
                "{done} of {} runs finished; `astrea sweep report {}` merges them",
                sweep.runs.len(),
                common.spec.display()
            );
            Ok(batch.report_and_exit_code(|i| sweep.runs[i].label()))
        }
        SweepCommand::RunOne { common, index } => {
            let sweep = ipc_types::exit::Classify::usage(Sweep::load(
                &common.spec,
                common.runs_dir.as_deref(),
            ))?;
            let Some(run) = sweep.runs.get(*index) else {
                return Err(ipc_types::exit::usage(format!(
                    "--index {index} is out of range: the sweep has {} runs (0 to {})",
                    sweep.runs.len(),
                    sweep.runs.len().saturating_sub(1)
                )));
            };
            let batch = exec::run_batch(
                sweep.model.as_deref(),
                std::slice::from_ref(run),
                Some(1),
                &[&sweep.runs_dir],
            )?;
            Ok(batch.report_and_exit_code(|_| run.label()))
        }
        SweepCommand::Slurm(a) => slurm::run(a),
        SweepCommand::Report { common, out } => {
            let sweep = ipc_types::exit::Classify::usage(Sweep::load(
                &common.spec,
                common.runs_dir.as_deref(),
            ))?;
            let out = out.clone().unwrap_or_else(|| sweep.out_dir());
            report::write(&sweep, &out)?;
            Ok(ExitCode::SUCCESS)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::spec::Plan;

    fn spec(text: &str) -> anyhow::Result<Sweep> {
        let spec: SweepSpec = toml::from_str(text)?;
        Sweep::expand(spec, PathBuf::from("/sweeps"), PathBuf::from("/store"))
    }

    #[test]
    fn points_expand_to_the_experiments_run_keys_and_share_baselines() {
        let s = spec(
            r#"
name = "x"
[axes]
scenario = ["iss-orbital"]
window_min = [15, 90]
latency = ["fixed:0", "paper"]
seeds = [0, 1]
hours = [12]
"#,
        )
        .unwrap();
        // 2 windows × 2 latencies × 2 seeds = 8 points; 8 agentic runs and 2 shared baselines.
        assert_eq!(s.points.len(), 8);
        assert_eq!(s.runs.len(), 10);
        let baselines: Vec<usize> = s.points.iter().map(|p| p.baseline).collect();
        assert_eq!(
            baselines
                .iter()
                .collect::<std::collections::BTreeSet<_>>()
                .len(),
            2
        );
        // The same run as `astrea experiment --scenario iss-orbital --hours 12 --window 15
        // --latency fixed:0 --supervisor rules --seed 1 --repetitions 1`.
        let plan = Plan {
            kernels: child_args::Kernels::Portable,
            learner: child_args::Learner::Sac,
            scenario: ExpScenario::IssOrbital,
            hours: 12.0,
            repetitions: 1,
            supervisor: SupervisorKind::Rules,
            lever: child_args::Lever::Alpha,
            model: None,
            latency: child_args::LatencyModel::Fixed(0.0),
            window_min: 15.0,
            speed: child_args::Speed::Max,
            seed: 1,
            alpha_semantics: None,
            procedure: PlantProcedure::default(),
        };
        let exp = plan.runs(Path::new("/store"));
        let p = s
            .points
            .iter()
            .find(|p| p.window_min == 15.0 && p.latency == LatencyModel::Fixed(0.0) && p.seed == 1)
            .unwrap();
        assert_eq!(s.runs[p.baseline].dir, exp[0].dir);
        assert_eq!(s.runs[p.agentic].dir, exp[1].dir);
        assert_eq!(
            p.cell(),
            "iss-orbital · rules · freeze · v1 · 12 h · w15 · fixed:0"
        );
    }

    #[test]
    fn a_lever_axis_makes_agentic_runs_of_each_lever_on_the_learners_baselines() {
        let s = spec(
            r#"
name = "x"
[fixed]
learner = "residual-pid"
[axes]
scenario = ["ground"]
supervisor = ["random"]
lever = ["alpha", "safety-weight"]
seeds = [0, 1]
"#,
        )
        .unwrap();
        // 2 levers × 2 seeds = 4 points: 4 agentic runs, 2 baselines shared by both levers.
        assert_eq!((s.points.len(), s.runs.len()), (4, 6));
        for p in &s.points {
            let (b, g) = (&s.runs[p.baseline].key, &s.runs[p.agentic].key);
            assert_eq!(b.learner, Some(child_args::Learner::ResidualPid));
            assert_eq!((b.lever, g.learner), (None, b.learner));
            assert_eq!(g.lever, Some(p.lever).filter(|&l| l != Lever::Alpha));
        }
        let cells: std::collections::BTreeSet<String> = s.points.iter().map(Point::cell).collect();
        assert_eq!(
            cells.into_iter().collect::<Vec<_>>(),
            [
                "ground · random · residual-pid · freeze · v1 · 24 h · w60 · paper",
                "ground · random · safety-weight · residual-pid · freeze · v1 · 24 h · w60 · paper"
            ]
        );
        let refused = spec(
            "name = \"x\"\n[axes]\nscenario = [\"ground\"]\nlever = [\"cost-target\"]\nseeds = [0]\n",
        );
        assert!(
            format!("{:#}", refused.unwrap_err()).contains("--learner sac-lagrangian"),
            "a lever plain SAC lacks is refused"
        );
    }

    #[test]
    fn a_bad_spec_says_what_is_wrong() {
        let err = |t: &str| format!("{:#}", spec(t).unwrap_err());
        assert!(err("name = \"x\"\n[axes]\nscenario = [\"mars\"]\nseeds = [0]\n").contains("mars"));
        assert!(
            err("name = \"x\"\n[axes]\nscenario = [\"ground\"]\nseeds = []\n")
                .contains("axes.seeds is empty")
        );
        let seed =
            |s: u64| format!("name = \"x\"\n[axes]\nscenario = [\"ground\"]\nseeds = [{s}]\n");
        assert!(spec(&seed(u64::from(u32::MAX))).is_ok());
        // 0.36 s: no step of 1 s.
        let short = format!("{}hours = [0.0001]\n", seed(0));
        assert!(
            err(&short).contains("shorter than one control period (1 s)"),
            "{}",
            err(&short)
        );
        assert!(err(&seed(u64::from(u32::MAX) + 1)).contains("32-bit seed"));
        for (axis, values, says) in [
            ("seeds", "[0, 1, 0]", "axes.seeds lists 0 twice"),
            (
                "window_min",
                "[15, 30, 15.0]",
                "axes.window_min lists 15.0 twice",
            ),
            (
                "supervisor",
                "[\"rules\", \"rules\"]",
                "axes.supervisor lists \"rules\" twice",
            ),
            (
                "procedure",
                "[{}, { violation = \">=\" }]",
                "axes.procedure lists procedure v1 (written two ways) twice",
            ),
            (
                "procedure",
                "[{ violation = \">\" }, { violation = \">\", sensors = \"hotspot\" }]",
                "axes.procedure lists violation > twice",
            ),
        ] {
            let text = "name = \"x\"\n[axes]\nscenario = [\"ground\"]\nseeds = [0]\n".to_owned();
            let text = if axis == "seeds" {
                text.replace("seeds = [0]", &format!("seeds = {values}"))
            } else {
                format!("{text}{axis} = {values}\n")
            };
            assert!(err(&text).contains(says), "{text}: {}", err(&text));
        }
        assert!(
            err(
                "name = \"x\"\n[axes]\nscenario = [\"ground\"]\nseeds = [0]\nlatency = [\"soon\"]\n"
            )
            .contains("soon")
        );
        assert!(
            err("name = \"x\"\n[axes]\nscenario = [\"ground\"]\nseeds = [0]\nwindows = [5]\n")
                .contains("windows")
        );
        assert!(
            err("name = \"x\"\n[axes]\nscenario = [\"ground\"]\nseeds = [0]\nsupervisor = [\"llm\"]\n")
                .contains("fixed.model")
        );
        assert!(
            err("name = \"x\"\n[axes]\nscenario = [\"ground\"]\nseeds = [0]\nhours = [-1]\n")
                .contains("--hours")
        );
    }
}
