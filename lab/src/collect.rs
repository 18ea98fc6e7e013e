//! From finished runs to the experiment's files: `runs.csv` (one row per run), `episodes.csv`,
//! `alpha.csv`, `telemetry.csv` (each run's rows with arm, repetition and seed in front) and
//! `results.json` (means and standard deviations over repetitions). `astrea report` rebuilds
//! the tables and figures from these CSVs alone. What a run recorded is read with the types
//! of the `run-record` crate, the ones the controller wrote it with.

use std::path::Path;

use anyhow::Context;
use run_record::{ALPHA_CSV, EPISODES_CSV, TELEMETRY_CSV};
use serde::{Deserialize, Serialize};

use crate::spec::{Arm, RunSpec};

/// One run's figures, as `runs.csv` stores them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[expect(missing_docs)]
pub struct RunRow {
    /// `baseline` or `agentic`.
    pub arm: Arm,
    /// Repetition, from 0.
    pub rep: u32,
    pub seed: u64,
    /// Thermal violations over the run.
    pub violations: u64,
    pub episodes: u64,
    /// Mean episode duration, steps.
    pub episode_steps: f64,
    /// CPU utilisation efficiency, ratio formula (`f / f_max`), %.
    pub cpu_util_pct: f64,
    /// CPU utilisation efficiency, range formula (`(f − f_min) / (f_max − f_min)`), %; absent
    /// for runs recorded before it was reported.
    #[serde(default)]
    pub cpu_util_range_pct: Option<f64>,
    /// Violations in the first 4 h.
    pub violations_4h: u64,
    /// Mean episode duration in the first 4 h, steps.
    pub episode_steps_4h: f64,
    /// CPU utilisation efficiency in the first 4 h, ratio formula, %.
    pub cpu_util_pct_4h: f64,
    /// CPU utilisation efficiency in the first 4 h, range formula, %.
    #[serde(default)]
    pub cpu_util_range_pct_4h: Option<f64>,
    /// Decisions accepted by the controller.
    pub alpha_accepted: u64,
    /// Decisions rejected by the controller.
    pub alpha_rejected: u64,
    /// Control steps.
    pub steps: u64,
    /// Wall time of the run, s.
    pub wall_s: f64,
    /// The run's directory in the store.
    pub run_dir: String,
}

/// Reads one finished run's summary row.
pub fn run_row(spec: &RunSpec) -> anyhow::Result<RunRow> {
    let r = run_record::read_report(&spec.dir)?;
    Ok(RunRow {
        arm: spec.key.arm,
        rep: spec.rep,
        seed: spec.key.seed,
        violations: r.violations,
        episodes: r.episodes,
        episode_steps: r.episode_steps_mean,
        cpu_util_pct: r.cpu_util_pct,
        cpu_util_range_pct: r.cpu_util_range_pct,
        violations_4h: r.first_4h.violations,
        episode_steps_4h: r.first_4h.episode_steps_mean,
        cpu_util_pct_4h: r.first_4h.cpu_util_pct,
        cpu_util_range_pct_4h: r.first_4h.cpu_util_range_pct,
        alpha_accepted: r.alpha_accepted,
        alpha_rejected: r.alpha_rejected,
        steps: r.steps,
        wall_s: r.wall_s,
        run_dir: spec.dir.to_string_lossy().into_owned(),
    })
}

/// Concatenates `name` of every run into `out/name`, with `arm,rep,seed` in front of each row.
/// Runs whose file is empty (no rows, e.g. a baseline's alpha.csv) add nothing.
fn merge_csv(out: &Path, name: &str, specs: &[&RunSpec]) -> anyhow::Result<()> {
    let path = out.join(name);
    let mut w = csv::Writer::from_path(&path)
        .with_context(|| format!("cannot create {}", path.display()))?;
    let mut header_written = false;
    for spec in specs {
        let src = spec.dir.join(name);
        let mut r = csv::Reader::from_path(&src)
            .with_context(|| format!("cannot read {}", src.display()))?;
        let headers = r.headers()?.clone();
        if headers.is_empty() {
            continue;
        }
        if !header_written {
            let mut h = csv::StringRecord::from(vec!["arm", "rep", "seed"]);
            h.extend(headers.iter());
            w.write_record(&h)?;
            header_written = true;
        }
        let (arm, rep, seed) = (
            spec.key.arm.name().to_owned(),
            spec.rep.to_string(),
            spec.key.seed.to_string(),
        );
        for rec in r.records() {
            let rec = rec.with_context(|| format!("malformed {}", src.display()))?;
            let mut row = csv::StringRecord::from(vec![arm.as_str(), rep.as_str(), seed.as_str()]);
            row.extend(rec.iter());
            w.write_record(&row)?;
        }
    }
    w.flush()
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}

/// Writes `rows` to the CSV file `path`, a header from the fields.
pub fn write_rows<T: Serialize>(path: &Path, rows: &[T]) -> anyhow::Result<()> {
    let mut w = csv::Writer::from_path(path)
        .with_context(|| format!("cannot create {}", path.display()))?;
    for r in rows {
        w.serialize(r)
            .with_context(|| format!("writing {}", path.display()))?;
    }
    w.flush()
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}

/// Writes `runs.csv` and the merged CSVs for the finished runs.
pub fn write_csvs(out: &Path, finished: &[&RunSpec]) -> anyhow::Result<Vec<RunRow>> {
    let rows: Vec<RunRow> = finished
        .iter()
        .map(|s| run_row(s))
        .collect::<anyhow::Result<_>>()?;
    let path = out.join("runs.csv");
    let mut w = csv::Writer::from_path(&path)
        .with_context(|| format!("cannot create {}", path.display()))?;
    for r in &rows {
        w.serialize(r)?;
    }
    w.flush()?;
    for name in [EPISODES_CSV, TELEMETRY_CSV] {
        merge_csv(out, name, finished)?;
    }
    let agentic: Vec<&RunSpec> = finished
        .iter()
        .copied()
        .filter(|s| s.key.arm == Arm::Agentic)
        .collect();
    merge_csv(out, ALPHA_CSV, &agentic)?;
    Ok(rows)
}

/// Reads `runs.csv`, each row checked ([`check_read_back`]).
pub fn read_runs(dir: &Path) -> anyhow::Result<Vec<RunRow>> {
    let path = dir.join("runs.csv");
    let rows: Vec<RunRow> = run_record::read_csv(&path)?;
    check_read_back(&path, &rows)?;
    Ok(rows)
}

/// A row of a table a report is rendered again from (`runs.csv`, `dose.csv`, the learners'
/// `runs.csv`): what makes it one run, and its measurements.
pub trait ReadBack {
    /// The run the row is (two rows of one run would count it twice).
    fn run(&self) -> String;
    /// The row's measurements, named; each must be a number where present.
    fn numbers(&self) -> Vec<(&'static str, Option<f64>)>;
}

impl ReadBack for RunRow {
    fn run(&self) -> String {
        format!("{} seed {}", self.arm.name(), self.seed)
    }

    fn numbers(&self) -> Vec<(&'static str, Option<f64>)> {
        vec![
            ("episode_steps", Some(self.episode_steps)),
            ("cpu_util_pct", Some(self.cpu_util_pct)),
            ("cpu_util_range_pct", self.cpu_util_range_pct),
            ("episode_steps_4h", Some(self.episode_steps_4h)),
            ("cpu_util_pct_4h", Some(self.cpu_util_pct_4h)),
            ("cpu_util_range_pct_4h", self.cpu_util_range_pct_4h),
            ("wall_s", Some(self.wall_s)),
        ]
    }
}

/// Refuses (2) a table whose rows the tools could not have written: a run in two rows (its
/// pairs counted twice) or a measurement that is not a finite number (a NaN made a sign-flip
/// p of 0). The table is made from the run store: running the command that made it again
/// writes it afresh.
pub fn check_read_back<T: ReadBack>(path: &Path, rows: &[T]) -> anyhow::Result<()> {
    let runs: Vec<String> = rows.iter().map(ReadBack::run).collect();
    if let Some(run) = crate::spec::first_repeat(&runs) {
        return Err(ipc_types::exit::usage(format!(
            "{}: {run} is in two rows: each run is one row; run the command that made the \
             table again to write it afresh from the run store",
            path.display()
        )));
    }
    for (i, row) in rows.iter().enumerate() {
        if let Some((name, x)) = row
            .numbers()
            .into_iter()
            .find_map(|(n, x)| x.filter(|x| !x.is_finite()).map(|x| (n, x)))
        {
            return Err(ipc_types::exit::usage(format!(
                "{}: row {} ({}): {name} is {x}, not a number a run records; run the command \
                 that made the table again to write it afresh from the run store",
                path.display(),
                i + 1,
                runs[i]
            )));
        }
    }
    Ok(())
}

/// A row of a merged CSV: the run it comes from (the `arm,rep,seed` columns in front) and the
/// row that run recorded.
#[derive(Debug, Clone, PartialEq)]
pub struct Merged<T> {
    /// The run's arm.
    pub arm: Arm,
    /// The run's repetition, from 0.
    pub rep: u32,
    /// The run's seed.
    pub seed: u64,
    /// The recorded row.
    pub row: T,
}

/// A row of the merged `episodes.csv`.
pub type MergedEpisode = Merged<run_record::EpisodeRow>;
/// A row of the merged `alpha.csv` (agentic runs only).
pub type MergedAlpha = Merged<run_record::AlphaRow>;
/// A row of the merged `telemetry.csv`.
pub type MergedTelemetry = Merged<run_record::TelemetryRow>;

/// The columns [`merge_csv`] puts in front.
#[derive(Deserialize)]
struct Tag {
    arm: Arm,
    rep: u32,
    seed: u64,
}

/// Reads a merged CSV written by [`write_csvs`]; a missing file is no rows (a baseline-only
/// experiment has no `alpha.csv` rows).
pub fn read_merged<T: serde::de::DeserializeOwned>(path: &Path) -> anyhow::Result<Vec<Merged<T>>> {
    if !path.exists() {
        return Ok(Vec::new());
    }
    Ok(run_record::read_keyed_csv::<Tag, T>(path)?
        .into_iter()
        .map(|(t, row)| Merged {
            arm: t.arm,
            rep: t.rep,
            seed: t.seed,
            row,
        })
        .collect())
}

/// Mean and sample standard deviation.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[expect(missing_docs)]
pub struct MeanStd {
    pub mean: f64,
    /// Sample standard deviation (n − 1; 0 for one value).
    pub std: f64,
}

impl MeanStd {
    /// Of `xs` (NaN mean for none).
    pub fn of(xs: &[f64]) -> Self {
        let n = xs.len() as f64;
        let mean = xs.iter().sum::<f64>() / n;
        let std = if xs.len() > 1 {
            (xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt()
        } else {
            0.0
        };
        Self { mean, std }
    }
}

/// One arm's three metrics.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ArmStats {
    /// Thermal violations.
    pub violations: MeanStd,
    /// Mean episode duration, steps.
    pub episode_steps: MeanStd,
    /// CPU utilisation efficiency, ratio formula, %.
    pub cpu_util_pct: MeanStd,
    /// CPU utilisation efficiency, range formula, % (None when a run lacks it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cpu_util_range_pct: Option<MeanStd>,
}

impl ArmStats {
    /// Over `rows` of one arm; `first_4h` picks the first-4-hours columns.
    pub fn of(rows: &[&RunRow], first_4h: bool) -> Self {
        let pick =
            |f: fn(&RunRow) -> f64| MeanStd::of(&rows.iter().map(|r| f(r)).collect::<Vec<_>>());
        let pick_some = |f: fn(&RunRow) -> Option<f64>| {
            rows.iter()
                .map(|r| f(r))
                .collect::<Option<Vec<f64>>>()
                .map(|xs| MeanStd::of(&xs))
        };
        if first_4h {
            Self {
                violations: pick(|r| r.violations_4h as f64),
                episode_steps: pick(|r| r.episode_steps_4h),
                cpu_util_pct: pick(|r| r.cpu_util_pct_4h),
                cpu_util_range_pct: pick_some(|r| r.cpu_util_range_pct_4h),
            }
        } else {
            Self {
                violations: pick(|r| r.violations as f64),
                episode_steps: pick(|r| r.episode_steps),
                cpu_util_pct: pick(|r| r.cpu_util_pct),
                cpu_util_range_pct: pick_some(|r| r.cpu_util_range_pct),
            }
        }
    }
}

/// Percentiles of the supervisor's decisions.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Percentiles {
    /// Median.
    pub p50: Option<f64>,
    /// 90th percentile.
    pub p90: Option<f64>,
    /// Maximum.
    pub max: Option<f64>,
}

/// Nearest-rank percentile of sorted values.
pub fn percentile(sorted: &[f64], q: f64) -> Option<f64> {
    if sorted.is_empty() {
        return None;
    }
    let rank = ((q * sorted.len() as f64).ceil() as usize).clamp(1, sorted.len());
    Some(sorted[rank - 1])
}

/// The supervisor's side of `results.json`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LlmStats {
    /// Decisions the controller received.
    pub decisions: u64,
    /// Decisions it accepted.
    pub valid: u64,
    /// Latency from asked to applied, mission s (the modelled latency as it played out).
    pub latency_s: Percentiles,
}

impl LlmStats {
    /// Over the merged alpha rows.
    pub fn of(rows: &[MergedAlpha]) -> Self {
        let mut lat: Vec<f64> = rows.iter().filter_map(|r| r.row.latency_s).collect();
        lat.sort_by(f64::total_cmp);
        Self {
            decisions: rows.len() as u64,
            valid: rows.iter().filter(|r| r.row.applied()).count() as u64,
            latency_s: Percentiles {
                p50: percentile(&lat, 0.5),
                p90: percentile(&lat, 0.9),
                max: lat.last().copied(),
            },
        }
    }
}

/// `results.json`: an experiment's settings and `S`, what its runs came to ([`Stats`]; nothing
/// in [`Meta`], the settings alone).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[expect(missing_docs)]
pub struct Results<S = Stats> {
    pub scenario: String,
    /// Simulated hours per run.
    pub hours: f64,
    /// Repetitions asked for.
    pub repetitions: u32,
    /// Supervisor window, minutes.
    pub window_min: f64,
    /// Thermal limit, °C.
    pub limit_c: f64,
    /// `llm`, `rules`, `random` or `mock`.
    pub supervisor: String,
    pub latency_model: String,
    /// What the runs came to; `results.json` has it between the settings it recorded from the
    /// first and those added since.
    #[serde(flatten)]
    pub stats: S,
    /// The model file (LLM only).
    pub model: Option<String>,
    /// First seed.
    pub seed: u64,
    /// The agentic arm's α semantics (absent: `freeze`, procedure v1).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub alpha_semantics: Option<String>,
    /// The lever the agentic arm's supervisor moves when it is not α (absent: α, the paper's).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lever: Option<String>,
    /// Both arms' learner when it is not plain SAC (absent: `sac`, the paper's).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub learner: Option<String>,
    /// Both arms' kernels when they are not `portable` (absent: portable, the one choice
    /// every AVX2+FMA machine computes alike).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub kernels: Option<String>,
    /// The plant's procedure options that differ from procedure v1's (absent: none).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub procedure: Option<String>,
    /// The plant's procedure options themselves (absent in results made before they were
    /// stored: procedure v1).
    #[serde(default, skip_serializing_if = "thermal_plant::PlantProcedure::is_v1")]
    pub procedure_options: thermal_plant::PlantProcedure,
    /// How the experiment was made (absent in results made before it was recorded).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub provenance: Option<Provenance>,
}

/// How an experiment's results were made: enough to make them again.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Provenance {
    /// The command line, as typed (program name first).
    pub command: Vec<String>,
    /// The version of ASTREA.
    pub version: String,
    /// The commit the binaries were built from, `-dirty` with uncommitted changes (absent
    /// when built outside a git checkout).
    pub commit: Option<String>,
    /// When the experiment finished, UTC, RFC 3339.
    pub date: String,
}

impl Provenance {
    /// This process's.
    pub fn now() -> Self {
        let date = time::OffsetDateTime::now_utc()
            .format(&time::format_description::well_known::Rfc3339)
            .unwrap_or_default();
        Self {
            command: std::env::args().collect(),
            version: env!("CARGO_PKG_VERSION").to_owned(),
            commit: option_env!("ASTREA_COMMIT").map(str::to_owned),
            date,
        }
    }

    /// The provenance line every report opens with.
    pub fn line(&self) -> String {
        format!(
            "Made by `{}` (ASTREA {}, commit {}) on {}.",
            self.command.join(" "),
            self.version,
            self.commit.as_deref().unwrap_or("unknown"),
            self.date
        )
    }
}

/// First-4-hours statistics of both arms.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[expect(missing_docs)]
pub struct FirstHours {
    pub baseline: ArmStats,
    pub agentic: ArmStats,
}

/// Finished repetitions.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Finished {
    /// Baseline runs.
    pub baseline: u32,
    /// Agentic runs.
    pub agentic: u32,
}

/// The parts of `results.json` that do not come from the runs: an experiment's settings, from
/// its plan or (for `astrea report`) from its `results.json`.
pub type Meta = Results<()>;

/// What an experiment's runs came to, as `results.json` records it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Stats {
    /// The controller alone.
    pub baseline: ArmStats,
    /// Controller plus supervisor.
    pub agentic: ArmStats,
    /// The supervisor's decisions, all repetitions.
    pub llm: LlmStats,
    /// Sum of the runs' wall times, s (elapsed time is about this over `--jobs`).
    pub wall_s: f64,
    /// The same metrics over the first 4 h of each run.
    pub first_4h: FirstHours,
    /// Finished repetitions per arm (fewer than `repetitions` while a protocol is in parts).
    pub finished: Finished,
}

impl Stats {
    /// Aggregates the run rows and decisions.
    pub fn of(runs: &[RunRow], alpha: &[MergedAlpha]) -> Self {
        let arm = |a: Arm| -> Vec<&RunRow> { runs.iter().filter(|r| r.arm == a).collect() };
        let (b, g) = (arm(Arm::Baseline), arm(Arm::Agentic));
        Self {
            baseline: ArmStats::of(&b, false),
            agentic: ArmStats::of(&g, false),
            llm: LlmStats::of(alpha),
            wall_s: runs.iter().map(|r| r.wall_s).sum(),
            first_4h: FirstHours {
                baseline: ArmStats::of(&b, true),
                agentic: ArmStats::of(&g, true),
            },
            finished: Finished {
                baseline: b.len() as u32,
                agentic: g.len() as u32,
            },
        }
    }
}

impl Results {
    /// The settings with the statistics of the run rows and decisions.
    pub fn new(meta: Meta, runs: &[RunRow], alpha: &[MergedAlpha]) -> Self {
        meta.with_stats(Stats::of(runs, alpha))
    }

    /// The settings alone (for `astrea report`).
    pub fn meta(&self) -> Meta {
        self.clone().with_stats(())
    }
}

impl<S> Results<S> {
    /// Whether both arms run the paper's learner (plain SAC) and the supervisor moves the
    /// paper's lever (α): the only experiments the paper's figures are figures of.
    pub fn papers_controller(&self) -> bool {
        self.lever.is_none() && self.learner.is_none()
    }

    /// The same settings with `stats`.
    fn with_stats<T>(self, stats: T) -> Results<T> {
        Results {
            scenario: self.scenario,
            hours: self.hours,
            repetitions: self.repetitions,
            window_min: self.window_min,
            limit_c: self.limit_c,
            supervisor: self.supervisor,
            latency_model: self.latency_model,
            stats,
            model: self.model,
            seed: self.seed,
            alpha_semantics: self.alpha_semantics,
            lever: self.lever,
            learner: self.learner,
            kernels: self.kernels,
            procedure: self.procedure,
            procedure_options: self.procedure_options,
            provenance: self.provenance,
        }
    }
}

/// Welch's two-sided t-test: the p-value that two samples have the same mean (None with fewer
/// than two values on a side or no variance at all).
pub fn welch_p(a: &[f64], b: &[f64]) -> Option<f64> {
    use statrs::distribution::{ContinuousCDF, StudentsT};
    if a.len() < 2 || b.len() < 2 {
        return None;
    }
    let (ma, mb) = (MeanStd::of(a), MeanStd::of(b));
    let (va, vb) = (
        ma.std.powi(2) / a.len() as f64,
        mb.std.powi(2) / b.len() as f64,
    );
    if va + vb == 0.0 {
        return None;
    }
    let t = (ma.mean - mb.mean) / (va + vb).sqrt();
    let df = (va + vb).powi(2)
        / (va.powi(2) / (a.len() as f64 - 1.0) + vb.powi(2) / (b.len() as f64 - 1.0));
    let dist = StudentsT::new(0.0, 1.0, df).ok()?;
    Some(2.0 * (1.0 - dist.cdf(t.abs())))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::spec::{ExpScenario, Plan, SupervisorKind};
    use run_record::{EpisodeEnd, FirstHours, Recorder, RunReport};

    #[test]
    fn a_runs_csv_with_a_run_twice_or_a_metric_not_a_number_is_refused() {
        let committed =
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs/results/v2/ground-rules");
        let text = std::fs::read_to_string(committed.join("runs.csv")).unwrap();
        let dir = tempfile::tempdir().unwrap();
        let write = |t: &str| std::fs::write(dir.path().join("runs.csv"), t).unwrap();
        write(&text);
        let rows = read_runs(dir.path()).unwrap();
        assert_eq!(rows.len(), 10);
        // The first baseline row again, at the end.
        let second = text.lines().nth(1).unwrap();
        write(&format!("{text}{second}\n"));
        let e = read_runs(dir.path()).unwrap_err();
        assert_eq!(ipc_types::exit::code_of(&e), ipc_types::exit::USAGE);
        assert!(
            format!("{e:#}").contains("baseline seed 0 is in two rows"),
            "{e:#}"
        );
        // Its CPU (f/f_max) made NaN.
        let cpu = format!("{}", rows[0].cpu_util_pct);
        assert!(second.contains(&cpu), "{second}");
        write(&text.replacen(&cpu, "NaN", 1));
        let e = read_runs(dir.path()).unwrap_err();
        assert!(
            format!("{e:#}").contains("row 1 (baseline seed 0): cpu_util_pct is NaN"),
            "{e:#}"
        );
    }

    /// Records a small run into `spec.dir` as the controller does.
    fn record(
        spec: &RunSpec,
        violations: u64,
    ) -> (run_record::EpisodeRow, Vec<run_record::AlphaRow>) {
        let mut r = Recorder::create(&spec.dir, 60.0).unwrap();
        let episode = run_record::EpisodeRow {
            episode: 0,
            start_time_s: 0.0,
            end_time_s: 120.0,
            steps: 120,
            end: EpisodeEnd::RunEnded,
            violated: false,
            peak_c: 55.5,
            danger_pct: 1.25,
            cpu_util_pct: 61.0,
            alpha: 0.3,
            reward: 7.5,
        };
        r.episode(&episode).unwrap();
        let alpha = if spec.key.arm == Arm::Agentic {
            vec![run_record::AlphaRow {
                window: 0,
                asked_at_s: 60.0,
                applied_at_s: Some(61.0),
                tool: "keep".into(),
                alpha: Some(0.3),
                latency_s: Some(1.0),
                inference_s: 0.25,
                status: run_record::AlphaRow::APPLIED.into(),
                lever: Some("alpha".into()),
                value: Some(0.3),
            }]
        } else {
            Vec::new()
        };
        for a in &alpha {
            r.alpha(a).unwrap();
        }
        r.finish(&RunReport {
            steps: 120,
            mission_time_s: 120.0,
            violations,
            episodes: 1,
            episode_steps_mean: 120.0,
            cpu_util_pct: 61.0,
            cpu_util_range_pct: Some(22.0),
            first_4h: FirstHours {
                violations,
                episode_steps_mean: 120.0,
                cpu_util_pct: 61.0,
                cpu_util_range_pct: Some(22.0),
            },
            alpha_accepted: alpha.len() as u64,
            alpha_rejected: 0,
            deadline_overruns: 0,
            final_alpha: 0.3,
            wall_s: 1.0,
            completed: true,
            period: None,
        })
        .unwrap();
        (episode, alpha)
    }

    #[test]
    fn recorded_runs_merge_into_tagged_rows() {
        let root = tempfile::tempdir().unwrap();
        let plan = Plan {
            kernels: child_args::Kernels::Portable,
            learner: child_args::Learner::Sac,
            scenario: ExpScenario::IssShort,
            hours: 0.1,
            repetitions: 1,
            supervisor: SupervisorKind::Mock,
            lever: child_args::Lever::Alpha,
            model: None,
            latency: child_args::LatencyModel::Paper,
            window_min: 1.0,
            speed: child_args::Speed::Max,
            seed: 4,
            alpha_semantics: None,
            procedure: Default::default(),
        };
        let specs = plan.runs(root.path());
        let (base_ep, _) = record(&specs[0], 2);
        let (agentic_ep, agentic_alpha) = record(&specs[1], 1);
        let out = root.path().join("out");
        std::fs::create_dir_all(&out).unwrap();
        let rows = write_csvs(&out, &specs.iter().collect::<Vec<_>>()).unwrap();
        assert_eq!(rows.len(), 2);
        assert_eq!((rows[0].violations, rows[1].violations), (2, 1));
        assert_eq!(read_runs(&out).unwrap(), rows);

        let episodes: Vec<MergedEpisode> = read_merged(&out.join(EPISODES_CSV)).unwrap();
        assert_eq!(
            episodes,
            [
                Merged {
                    arm: Arm::Baseline,
                    rep: 0,
                    seed: 4,
                    row: base_ep
                },
                Merged {
                    arm: Arm::Agentic,
                    rep: 0,
                    seed: 4,
                    row: agentic_ep
                },
            ]
        );
        let alpha: Vec<MergedAlpha> = read_merged(&out.join(ALPHA_CSV)).unwrap();
        assert_eq!(alpha.len(), 1);
        assert_eq!(
            (alpha[0].arm, &alpha[0].row),
            (Arm::Agentic, &agentic_alpha[0])
        );
        let telemetry: Vec<MergedTelemetry> = read_merged(&out.join(TELEMETRY_CSV)).unwrap();
        assert!(telemetry.is_empty());
        assert!(
            read_merged::<run_record::AlphaRow>(&out.join("absent.csv"))
                .unwrap()
                .is_empty()
        );
        assert_eq!(LlmStats::of(&alpha).valid, 1);
    }

    #[test]
    fn mean_and_sample_std() {
        let m = MeanStd::of(&[2.0, 4.0, 4.0, 4.0, 5.0, 5.0, 7.0, 9.0]);
        assert_eq!(m.mean, 5.0);
        assert!((m.std - 2.138_089_935).abs() < 1e-9);
        assert_eq!(MeanStd::of(&[3.0]).std, 0.0);
    }

    #[test]
    fn welch_matches_a_hand_computed_case() {
        // a: mean 2, var 1; b: mean 5, var 1; n 3 each → t = -3/sqrt(2/3) = -3.674, df = 4,
        // two-sided p = 0.02131 (Student's t table).
        let p = welch_p(&[1.0, 2.0, 3.0], &[4.0, 5.0, 6.0]).unwrap();
        assert!((p - 0.021_311).abs() < 1e-4, "{p}");
        assert!(welch_p(&[1.0], &[2.0, 3.0]).is_none());
        assert!(welch_p(&[1.0, 1.0], &[1.0, 1.0]).is_none());
    }

    #[test]
    fn nearest_rank_percentiles() {
        let v = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0, 10.0];
        assert_eq!(percentile(&v, 0.5), Some(5.0));
        assert_eq!(percentile(&v, 0.9), Some(9.0));
        assert_eq!(percentile(&[], 0.5), None);
    }
}
