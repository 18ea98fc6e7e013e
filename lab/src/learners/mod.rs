//! `astrea learners`: a pre-registered comparison of the learners against each other and
//! against the non-learning controllers, no supervisor. Per plant × learner × seed one
//! controller-alone run (the experiments' baseline arm: automatic α, speed max) through the run
//! store, so that a finished run is reused by its key (plain `sac`'s are the committed runs of
//! `astrea experiment`); per plant × seed the non-learning controllers computed in this process
//! ([`controllers`]: PID, bang-bang, the oracles that maximise CPU by `f/f_max` and by range,
//! each also knowing the future, and the two oracles' frontiers over their noise margins),
//! cached in `policies.csv`. Then [`analysis`] pairs every controller by seed with PID and with
//! the oracles and judges the pre-registered goal (docs/preregistration-learners.md), and
//! [`report`] writes `runs.csv`, `paired.csv`, `results.json`, `report.md` and the Pareto
//! figure.

pub mod analysis;
pub mod controllers;
pub mod report;
pub mod timing;

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Context;
use child_args::{Kernels, Learner, Scenario};
use ipc_types::exit::Classify;
use serde::{Deserialize, Serialize};
use thermal_plant::oracle::Objective;
use tracing::info;

use crate::collect::{self, Provenance};
use crate::exec;
use crate::experiment::ProcedureArgs;
use crate::spec::{ExpScenario, PlantProcedure, RunSpec, first_repeat};

/// `astrea learners` arguments.
#[derive(Debug, Clone, clap::Args)]
pub struct LearnersArgs {
    /// Plants, comma-separated: ground, iss.
    #[arg(long, value_enum, value_delimiter = ',', default_value = "ground,iss")]
    pub plants: Vec<Scenario>,
    /// Seeds, comma-separated: each the plant's noise and the learner's initial networks; every
    /// controller runs every seed, and the comparisons pair them by seed.
    #[arg(long, value_delimiter = ',', default_value = "0,1,2,3,4,5,6,7,8,9")]
    pub seeds: Vec<u64>,
    /// Simulated hours per run.
    #[arg(long, default_value_t = 24.0)]
    pub hours: f64,
    /// The learners, comma-separated: sac (plain SAC, the paper's), residual-pid,
    /// sac-lagrangian (docs/learner.md). Each runs as the experiments' baseline arm.
    #[arg(
        long,
        value_enum,
        value_delimiter = ',',
        default_value = "sac,residual-pid,sac-lagrangian"
    )]
    pub learners: Vec<Learner>,
    /// The oracles' frontiers: `oracle` and `oracle-range` at each of these noise margins, in
    /// standard deviations of the sensor noise, comma-separated (5, the default, is `oracle`
    /// and `oracle-range` themselves). A smaller margin aims closer to the limit: more
    /// violations, and more CPU until the cool-downs after its violations cost more than it
    /// gains.
    #[arg(long, value_delimiter = ',', default_value = "5,3,2,1,0.5,0")]
    pub oracle_margins_sd: Vec<f64>,
    /// Every controller: the plant's procedure options.
    #[command(flatten)]
    pub procedure: ProcedureArgs,
    /// The learners' kernels: `portable` (default) computes alike on every x86-64 machine with
    /// AVX2 and FMA; `native` takes the CPU's fastest, whose runs get keys of their own.
    #[arg(long, default_value_t = Kernels::Portable)]
    pub kernels: Kernels,
    /// Runs at once, and threads for the non-learning controllers (default: the number of
    /// cores).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..256))]
    pub jobs: Option<u64>,
    /// Output directory: runs.csv, policies.csv, paired.csv, results.json, report.md and the
    /// Pareto figure.
    #[arg(long, default_value = "results/learners")]
    pub out: PathBuf,
    /// The run store (default: `runs` next to the output directory).
    #[arg(long)]
    pub runs_dir: Option<PathBuf>,
    /// Make no run and simulate nothing: render paired.csv, results.json, report.md and the
    /// figure again from the output directory's runs.csv (the other options only name the
    /// settings in the report's header).
    #[arg(long)]
    pub report_only: bool,
}

/// What made a row of `runs.csv`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Kind {
    /// A learner: a controller-alone run of the real controller.
    Learner,
    /// A non-learning baseline on the readings (PID, bang-bang), in this process.
    Baseline,
    /// An oracle (environment held) at a noise margin, in this process.
    Oracle,
    /// An oracle that knows the environment's future, in this process.
    OracleFuture,
}

impl collect::ReadBack for Row {
    fn run(&self) -> String {
        format!("{} {} seed {}", self.plant, self.controller, self.seed)
    }

    fn numbers(&self) -> Vec<(&'static str, Option<f64>)> {
        vec![
            ("margin_sd", self.margin_sd),
            ("hours", Some(self.hours)),
            ("violations_per_day", Some(self.violations_per_day)),
            ("episode_steps", Some(self.episode_steps)),
            ("cpu_util_pct", Some(self.cpu_util_pct)),
            ("cpu_util_range_pct", self.cpu_util_range_pct),
            ("wall_s", self.wall_s),
        ]
    }
}

/// One run of one controller on one plant with one seed (a row of `runs.csv` and, for the
/// non-learning controllers, of the cache `policies.csv`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[expect(missing_docs)]
pub struct Row {
    /// `ground` or `iss`.
    pub plant: String,
    /// `sac`, `residual-pid`, `sac-lagrangian`, `pid`, `bang-bang`, `oracle`, `oracle-future`,
    /// `oracle-range`, `oracle-future-range`, or one of those oracles with `-<m>sd` (at noise
    /// margin m σ).
    pub controller: String,
    pub kind: Kind,
    /// The oracles' noise margin, σ of the sensor noise (none for the others).
    pub margin_sd: Option<f64>,
    /// The CPU formula an oracle maximises: `ratio` (f/f_max) or `range` (none for the
    /// others).
    pub objective: Option<Objective>,
    pub seed: u64,
    /// Simulated hours.
    pub hours: f64,
    /// The plant's procedure (`v1`, or the options that differ from it).
    pub procedure: String,
    /// Violations over the run.
    pub violations: u64,
    /// Violations per 24 h of mission time.
    pub violations_per_day: f64,
    pub episodes: u64,
    /// Mean episode steps.
    pub episode_steps: f64,
    /// CPU %, f/f_max.
    pub cpu_util_pct: f64,
    /// CPU %, range formula (absent for learner runs recorded before it was reported).
    pub cpu_util_range_pct: Option<f64>,
    /// A learner run's wall time, s.
    pub wall_s: Option<f64>,
    /// A learner run's directory in the run store.
    pub run_dir: Option<String>,
    /// A learner run's machine record (run.json's `machine`, as JSON), where it has one.
    pub machine: Option<String>,
}

/// The plant's name in files and tables (`ground`, `iss`).
pub fn plant_name(p: Scenario) -> &'static str {
    p.as_str()
}

/// The procedure as a row records it.
pub fn procedure_text(p: &PlantProcedure) -> String {
    if p.is_v1() {
        "v1".to_owned()
    } else {
        p.describe()
    }
}

/// Violations per 24 h over a run of `hours`.
pub fn per_day(violations: u64, hours: f64) -> f64 {
    violations as f64 * 24.0 / hours
}

/// Refuses what cannot make a comparison: no positive hours, no plant, seed or learner, a
/// repeated entry, a negative or non-finite margin.
fn check(a: &LearnersArgs) -> anyhow::Result<()> {
    anyhow::ensure!(
        a.hours.is_finite() && a.hours > 0.0,
        "--hours must be a positive number of hours (got {})",
        a.hours
    );
    anyhow::ensure!(
        !a.plants.is_empty() && !a.seeds.is_empty() && !a.learners.is_empty(),
        "--plants, --seeds and --learners each need at least one entry"
    );
    if let Some(m) = a
        .oracle_margins_sd
        .iter()
        .find(|m| !(m.is_finite() && **m >= 0.0))
    {
        anyhow::bail!("--oracle-margins-sd must be numbers >= 0 (got {m})");
    }
    anyhow::ensure!(
        first_repeat(&a.plants).is_none()
            && first_repeat(&a.seeds).is_none()
            && first_repeat(&a.learners).is_none()
            && first_repeat(&a.oracle_margins_sd).is_none(),
        "--plants, --seeds, --learners and --oracle-margins-sd must not repeat an entry"
    );
    crate::spec::check_one_step(a.hours, &a.procedure.resolve()?)
}

/// The run of `learner` on `plant` with `seed`: the baseline arm `astrea experiment` gives the
/// same options (for `sac` a key without a `learner` field, so the experiments' runs are
/// reused), its directory under `store`.
pub fn spec_for(
    a: &LearnersArgs,
    plant: Scenario,
    learner: Learner,
    seed: u64,
    store: &Path,
) -> anyhow::Result<RunSpec> {
    let scenario = match plant {
        Scenario::Ground => ExpScenario::Ground,
        Scenario::Iss => ExpScenario::IssOrbital,
    };
    crate::spec::baseline_run(
        scenario,
        a.kernels,
        learner,
        a.hours,
        seed,
        a.procedure.resolve()?,
        store,
    )
}

/// One learner run: its plant, its learner and its spec.
type LearnerRun = (Scenario, Learner, RunSpec);

/// Every learner run, learner by learner (in --learners' order, so that each learner is done
/// on every plant before the next starts), plant by plant, seed by seed.
fn learner_runs(a: &LearnersArgs, store: &Path) -> anyhow::Result<Vec<LearnerRun>> {
    let mut out = Vec::new();
    for &learner in &a.learners {
        for &plant in &a.plants {
            for &seed in &a.seeds {
                out.push((plant, learner, spec_for(a, plant, learner, seed, store)?));
            }
        }
    }
    Ok(out)
}

/// A finished learner run's row, from its recording.
fn learner_row(plant: Scenario, learner: Learner, s: &RunSpec) -> anyhow::Result<Row> {
    let r = collect::run_row(s)?;
    let machine = run_record::read_machine(&s.dir)?
        .map(|m| serde_json::to_string(&m))
        .transpose()?;
    Ok(Row {
        plant: plant_name(plant).to_owned(),
        controller: learner.to_string(),
        kind: Kind::Learner,
        margin_sd: None,
        objective: None,
        seed: s.key.seed,
        hours: s.key.hours,
        procedure: procedure_text(&s.key.procedure),
        violations: r.violations,
        violations_per_day: per_day(r.violations, s.key.hours),
        episodes: r.episodes,
        episode_steps: r.episode_steps,
        cpu_util_pct: r.cpu_util_pct,
        cpu_util_range_pct: r.cpu_util_range_pct,
        wall_s: Some(r.wall_s),
        run_dir: Some(r.run_dir),
        machine,
    })
}

/// The file of every row.
pub const RUNS_CSV: &str = "runs.csv";

/// Runs the comparison; see `astrea learners --help`.
pub fn run(a: &LearnersArgs) -> anyhow::Result<ExitCode> {
    check(a).usage()?;
    let procedure = a.procedure.resolve().usage()?;
    if a.report_only {
        let path = a.out.join(RUNS_CSV);
        let rows: Vec<Row> = run_record::read_csv(&path)
            .with_context(|| {
                format!(
                    "cannot read {}: --report-only needs an `astrea learners` runs.csv",
                    path.display()
                )
            })
            .usage()?;
        collect::check_read_back(&path, &rows)?;
        let provenance = report::stored_provenance(&a.out);
        report::write_all(a, &rows, provenance.unwrap_or_else(Provenance::now))?;
        return Ok(ExitCode::SUCCESS);
    }
    let runs_dir = exec::runs_dir_for(&a.out, a.runs_dir.as_deref());
    exec::create_out(&a.out)?;
    info!(out = %a.out.display(), runs_dir = %runs_dir.display(), "learners");
    // The non-learning controllers first, while a signal still ends the process: they are
    // cached plant by plant, and the batch below takes over SIGINT/SIGTERM.
    let threads = a.jobs.map_or_else(
        || std::thread::available_parallelism().map_or(1, usize::from),
        |j| j as usize,
    );
    let fixed = controllers::cached_or_simulated(
        &a.out,
        &controllers::Wanted {
            plants: &a.plants,
            seeds: &a.seeds,
            hours: a.hours,
            procedure: &procedure,
            margins_sd: &a.oracle_margins_sd,
        },
        threads,
    )?;
    let runs = learner_runs(a, &runs_dir)?;
    let specs: Vec<RunSpec> = runs.iter().map(|(_, _, s)| s.clone()).collect();
    let batch = exec::run_batch(None, &specs, a.jobs, &[&a.out, &runs_dir])?;
    let mut rows = Vec::new();
    for &p in &a.plants {
        for (i, (plant, learner, s)) in runs.iter().enumerate() {
            if *plant == p && batch.finished(i) {
                rows.push(learner_row(*plant, *learner, s)?);
            }
        }
        rows.extend(fixed.iter().filter(|r| r.plant == plant_name(p)).cloned());
    }
    collect::write_rows(&a.out.join(RUNS_CSV), &rows)?;
    report::write_all(a, &rows, Provenance::now())?;
    Ok(batch.report_and_exit_code(|i| {
        let (plant, learner, s) = &runs[i];
        format!("{plant} {learner} seed {}", s.key.seed)
    }))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::experiment::ExperimentArgs;
    use crate::spec::{Arm, SupervisorKind};
    use thermal_plant::ViolationTest;

    fn args(hours: f64) -> LearnersArgs {
        LearnersArgs {
            plants: vec![Scenario::Ground, Scenario::Iss],
            seeds: vec![0],
            hours,
            learners: vec![Learner::Sac, Learner::ResidualPid],
            oracle_margins_sd: vec![5.0, 0.0],
            procedure: ProcedureArgs {
                violation: ViolationTest::Above,
                control_period_s: 1.0,
                ..Default::default()
            },
            kernels: Kernels::Portable,
            jobs: None,
            out: "x".into(),
            runs_dir: None,
            report_only: false,
        }
    }

    /// The committed run store of the v2 protocol.
    fn runs_v2() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs/results/runs-v2")
    }

    #[test]
    fn sac_runs_are_the_committed_baseline_runs_and_another_learner_gets_its_own() {
        let a = args(24.0);
        let store = runs_v2();
        let ground = spec_for(&a, Scenario::Ground, Learner::Sac, 0, &store).unwrap();
        let iss = spec_for(&a, Scenario::Iss, Learner::Sac, 0, &store).unwrap();
        assert_eq!(ground.key.dir_name(), "ground-24h-seed0-baseline-eb993be7");
        // The one committed 24 h ISS baseline of seed 0 in docs/results/runs-v2.
        assert_eq!(iss.key.dir_name(), "iss-24h-seed0-baseline-65d10606");
        for s in [&ground, &iss] {
            let text = std::fs::read_to_string(s.dir.join("key.json")).unwrap();
            let committed: crate::spec::RunKey = serde_json::from_str(&text).unwrap();
            assert_eq!(committed, s.key, "{}", s.dir.display());
            assert!(exec::finished(s), "{} would be run again", s.dir.display());
        }
        // The same key `astrea experiment` gives its baseline arm with the same options.
        let e = ExperimentArgs {
            scenario: ExpScenario::IssShort,
            hours: 24.0,
            repetitions: 1,
            supervisor: SupervisorKind::Random,
            lever: child_args::Lever::Alpha,
            model: "none".into(),
            latency: child_args::LatencyModel::Paper,
            window: None,
            speed: child_args::Speed::Max,
            seed: 0,
            alpha_semantics: child_args::AlphaSemantics::Freeze,
            procedure: a.procedure.clone(),
            kernels: Kernels::Portable,
            learner: Learner::ResidualPid,
            jobs: None,
            out: Some("y".into()),
            runs_dir: Some(store.clone()),
            replace: false,
        };
        let (plan, _, runs_dir) = crate::experiment::check(&e).unwrap();
        let baseline = plan.runs(&runs_dir).remove(0);
        let residual = spec_for(&a, Scenario::Iss, Learner::ResidualPid, 0, &store).unwrap();
        assert_eq!(baseline.key.arm, Arm::Baseline);
        assert_eq!(baseline, residual);
        assert_eq!(residual.key.learner, Some(Learner::ResidualPid));
        assert_ne!(residual.dir, iss.dir);
        // Where the store already holds that run (learners-v1 makes it), it is residual-pid's.
        if let Ok(text) = std::fs::read_to_string(residual.dir.join("key.json")) {
            let committed: crate::spec::RunKey = serde_json::from_str(&text).unwrap();
            assert_eq!(committed, residual.key, "{}", residual.dir.display());
        }
    }

    #[test]
    fn a_bad_command_line_is_refused() {
        assert!(check(&args(24.0)).is_ok());
        assert!(check(&args(0.0)).is_err());
        let mut a = args(1.0);
        a.oracle_margins_sd = vec![2.0, -1.0];
        assert!(check(&a).is_err());
        let mut a = args(1.0);
        a.seeds = vec![3, 3];
        assert!(check(&a).is_err());
        let mut a = args(1.0);
        a.learners.clear();
        assert!(check(&a).is_err());
        assert_eq!(per_day(3, 12.0), 6.0);
    }
}
