//! `astrea dose-response`: whether α can matter at all on this plant. The controller alone,
//! α fixed from the first step (`--alpha-semantics fixed:A`, no supervisor) at each A, against
//! automatic α, same seeds, same procedure; per A and metric the paired differences against
//! automatic α with a 95 % confidence interval, a paired t-test and Holm's correction across the
//! A of one metric and plant; a figure of each metric against α. Runs go through the run store
//! (resumable; the automatic-α runs are the experiments' baseline runs when keys meet).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, bail};
use ipc_types::exit::Classify;
use serde::{Deserialize, Serialize};
use tracing::info;

use crate::collect::{self, MeanStd};
use crate::exec;
use crate::experiment::ProcedureArgs;
use crate::figures::{self, Curve};
use crate::paired;
use crate::paired_table::{Pair, PairedRow, mean_ci_cell, p_holm, paired_stats, plain};
use crate::spec::{ExpScenario, RunSpec, first_repeat, fmt_num};

/// `astrea dose-response` arguments.
#[derive(Debug, Clone, clap::Args)]
pub struct DoseArgs {
    /// Plants, comma-separated: ground, iss.
    #[arg(long, value_delimiter = ',', default_value = "ground,iss")]
    pub plants: Vec<String>,
    /// The fixed α values, comma-separated.
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "0.01,0.02,0.05,0.1,0.2,0.4,0.8"
    )]
    pub alphas: Vec<f64>,
    /// Seeds, comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "0,1,2")]
    pub seeds: Vec<u64>,
    /// Simulated hours per run.
    #[arg(long, default_value_t = 12.0)]
    pub hours: f64,
    /// The plant's procedure options.
    #[command(flatten)]
    pub procedure: ProcedureArgs,
    /// Runs at once (default: the number of cores).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..256))]
    pub jobs: Option<u64>,
    /// Output directory: dose.csv, dose.md and the figure.
    #[arg(long, default_value = "results/dose-response")]
    pub out: PathBuf,
    /// The run store (default: `runs` next to the output directory).
    #[arg(long)]
    pub runs_dir: Option<PathBuf>,
    /// Make no run: render dose.md and the figure again from the output directory's dose.csv
    /// (the other options only name the runs in the report's header).
    #[arg(long)]
    pub report_only: bool,
}

/// One run of the dose-response (a row of `dose.csv`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[expect(missing_docs)]
pub struct DoseRow {
    /// `ground` or `iss`.
    pub plant: String,
    /// The fixed α; None for automatic α.
    pub alpha: Option<f64>,
    pub seed: u64,
    pub violations: u64,
    /// Mean episode steps.
    pub episode_steps: f64,
    /// CPU %, f/f_max.
    pub cpu_util_pct: f64,
    /// CPU %, range formula.
    pub cpu_util_range_pct: Option<f64>,
    /// Wall time, s.
    pub wall_s: f64,
}

impl collect::ReadBack for DoseRow {
    fn run(&self) -> String {
        match self.alpha {
            Some(a) => format!("{} α {a} seed {}", self.plant, self.seed),
            None => format!("{} automatic α seed {}", self.plant, self.seed),
        }
    }

    fn numbers(&self) -> Vec<(&'static str, Option<f64>)> {
        vec![
            ("alpha", self.alpha),
            ("episode_steps", Some(self.episode_steps)),
            ("cpu_util_pct", Some(self.cpu_util_pct)),
            ("cpu_util_range_pct", self.cpu_util_range_pct),
            ("wall_s", Some(self.wall_s)),
        ]
    }
}

/// The metrics of the analysis: name and value.
type Metric = (&'static str, fn(&DoseRow) -> Option<f64>);

const METRICS: [Metric; 4] = [
    ("violations", |r| Some(r.violations as f64)),
    ("episode steps", |r| Some(r.episode_steps)),
    ("CPU % (f/f_max)", |r| Some(r.cpu_util_pct)),
    ("CPU % (range)", |r| r.cpu_util_range_pct),
];

fn scenario(plant: &str) -> anyhow::Result<ExpScenario> {
    match plant {
        "ground" => Ok(ExpScenario::Ground),
        "iss" => Ok(ExpScenario::IssOrbital),
        other => bail!("bad --plants entry {other:?}: use ground or iss"),
    }
}

/// The run of `plant`, `seed` and α (None: automatic).
fn spec_for(
    a: &DoseArgs,
    plant: ExpScenario,
    seed: u64,
    alpha: Option<f64>,
    store: &Path,
) -> anyhow::Result<RunSpec> {
    let mut s = crate::spec::baseline_run(
        plant,
        child_args::Kernels::Portable,
        child_args::Learner::Sac,
        a.hours,
        seed,
        a.procedure.resolve()?,
        store,
    )?;
    if let Some(x) = alpha {
        s.key.alpha_semantics = Some(child_args::AlphaSemantics::Fixed(x));
        s.dir = store.join(s.key.dir_name());
    }
    Ok(s)
}

/// Runs the dose-response; see `astrea dose-response --help`.
pub fn run(a: &DoseArgs) -> anyhow::Result<ExitCode> {
    if !(a.hours.is_finite() && a.hours > 0.0) {
        return Err(ipc_types::exit::usage(format!(
            "--hours must be a positive number of hours (got {})",
            a.hours
        )));
    }
    let (lo, hi) = child_args::Lever::Alpha.bounds();
    if let Some(x) = a.alphas.iter().find(|x| !(lo..=hi).contains(*x)) {
        return Err(ipc_types::exit::usage(format!(
            "--alphas must lie in the controller's bounds on α [{lo}, {hi}] (got {x})"
        )));
    }
    crate::spec::check_one_step(a.hours, &a.procedure.resolve().usage()?).usage()?;
    let twice = [
        ("--plants", first_repeat(&a.plants).cloned()),
        ("--alphas", first_repeat(&a.alphas).map(f64::to_string)),
        ("--seeds", first_repeat(&a.seeds).map(u64::to_string)),
    ];
    if let Some((flag, Some(x))) = twice.into_iter().find(|(_, x)| x.is_some()) {
        return Err(ipc_types::exit::usage(format!(
            "{flag} lists {x} twice: its runs would count twice; list each value once"
        )));
    }
    if a.report_only {
        let path = a.out.join("dose.csv");
        let rows: Vec<DoseRow> = csv::Reader::from_path(&path)
            .and_then(|mut r| r.deserialize().collect::<Result<_, _>>())
            .with_context(|| {
                format!(
                    "cannot read {}: --report-only needs a dose-response's dose.csv",
                    path.display()
                )
            })
            .usage()?;
        collect::check_read_back(&path, &rows)?;
        write_report(a, &rows)?;
        return Ok(ExitCode::SUCCESS);
    }
    let runs_dir = exec::runs_dir_for(&a.out, a.runs_dir.as_deref());
    let mut specs: Vec<(Option<f64>, RunSpec)> = Vec::new();
    for plant in &a.plants {
        let p = scenario(plant).usage()?;
        for &seed in &a.seeds {
            for alpha in std::iter::once(None).chain(a.alphas.iter().copied().map(Some)) {
                specs.push((alpha, spec_for(a, p, seed, alpha, &runs_dir)?));
            }
        }
    }
    info!(out = %a.out.display(), "dose-response");
    let only: Vec<RunSpec> = specs.iter().map(|(_, s)| s.clone()).collect();
    let batch = exec::run_batch(None, &only, a.jobs, &[&a.out, &runs_dir])?;
    let mut rows = Vec::new();
    for (i, (alpha, s)) in specs.iter().enumerate() {
        if batch.finished(i) {
            let r = collect::run_row(s)?;
            rows.push(DoseRow {
                plant: s.key.plant.to_string(),
                alpha: *alpha,
                seed: s.key.seed,
                violations: r.violations,
                episode_steps: r.episode_steps,
                cpu_util_pct: r.cpu_util_pct,
                cpu_util_range_pct: r.cpu_util_range_pct,
                wall_s: r.wall_s,
            });
        }
    }
    collect::write_rows(&a.out.join("dose.csv"), &rows)?;
    write_report(a, &rows)?;
    Ok(batch.report_and_exit_code(|i| {
        let (alpha, s) = &specs[i];
        format!(
            "{} α {}",
            s.key.plant,
            alpha.map_or_else(|| "auto".to_owned(), |x| x.to_string())
        )
    }))
}

/// Writes dose.md and the figure from the rows.
fn write_report(a: &DoseArgs, rows: &[DoseRow]) -> anyhow::Result<()> {
    let procedure = a.procedure.resolve()?;
    let header = format!(
        "{} h per run; seeds {}; plant procedure {}",
        fmt_num(a.hours),
        a.seeds
            .iter()
            .map(u64::to_string)
            .collect::<Vec<_>>()
            .join(", "),
        if procedure.is_v1() {
            "v1".to_owned()
        } else {
            procedure.describe()
        }
    );
    let figs = figures::dose_response(&a.out, &curves(rows))?;
    let md = render(rows, &header, &figs, Some(&collect::Provenance::now()));
    let md_path = a.out.join("dose.md");
    std::fs::write(&md_path, &md).with_context(|| format!("cannot write {}", md_path.display()))?;
    print!("{md}");
    Ok(())
}

/// The mean and its 95 % t interval (the mean alone, as both ends, for one value).
fn mean_ci(xs: &[f64]) -> Option<(f64, f64, f64)> {
    if xs.is_empty() {
        return None;
    }
    let m = MeanStd::of(xs).mean;
    Some(
        paired::paired_t(xs)
            .map(|t| (m, t.lo, t.hi))
            .unwrap_or((m, m, m)),
    )
}

fn plants(rows: &[DoseRow]) -> Vec<String> {
    let mut p: Vec<String> = rows.iter().map(|r| r.plant.clone()).collect();
    p.sort();
    p.dedup();
    p
}

fn alphas(rows: &[DoseRow], plant: &str) -> Vec<f64> {
    let mut a: Vec<f64> = rows
        .iter()
        .filter(|r| r.plant == plant)
        .filter_map(|r| r.alpha)
        .collect();
    a.sort_by(f64::total_cmp);
    a.dedup();
    a
}

/// The curves of every plant and metric.
pub fn curves(rows: &[DoseRow]) -> Vec<Curve> {
    let mut out = Vec::new();
    for plant in plants(rows) {
        for (metric, value) in METRICS {
            let of = |alpha: Option<f64>| -> Vec<f64> {
                rows.iter()
                    .filter(|r| r.plant == plant && r.alpha == alpha)
                    .filter_map(value)
                    .collect()
            };
            let points = alphas(rows, &plant)
                .into_iter()
                .filter_map(|x| mean_ci(&of(Some(x))).map(|(m, lo, hi)| (x, m, lo, hi)))
                .collect();
            out.push(Curve {
                plant: plant.clone(),
                metric,
                points,
                auto: mean_ci(&of(None)),
            });
        }
    }
    out
}

/// `dose.md`: per plant and metric, each fixed α's paired difference to automatic α.
pub fn render(
    rows: &[DoseRow],
    header: &str,
    figures: &[String],
    provenance: Option<&collect::Provenance>,
) -> String {
    let mut s =
        String::from("# α dose-response: α fixed from the first step against automatic α\n\n");
    if let Some(p) = provenance {
        let _ = writeln!(s, "{}\n", p.line());
    }
    let _ = writeln!(
        s,
        "\
         The controller alone, no supervisor; {header}. Per fixed α: the mean over seeds, and \
         each seed's run minus its automatic-α run (same seed: same plant noise, same initial \
         networks), their mean with a 95 % confidence interval and a paired t-test, Holm's \
         correction across the α of one metric and plant (the family of each table; – with fewer \
         than two pairs or no variance). MDE: the minimum detectable effect, the true mean \
         difference the row's n and SD of the differences would detect with 80 % power at \
         two-sided 5 %, {}. r: the correlation of the fixed-α and automatic-α values over the \
         seeds (near 0, pairing narrows the interval little). Reading: \"no difference \
         detected\" when the CI holds 0. Only α fixed from the first step is tried here, not α \
         changed over a run as a supervisor would; the paper gives no fixed-α figure to set \
         beside these.\n",
        paired::MDE_FORMULA
    );
    for plant in plants(rows) {
        let _ = writeln!(s, "## {plant}\n");
        for metric in METRICS {
            metric_table(&mut s, rows, &plant, metric);
        }
    }
    crate::report::figure_links(&mut s, figures);
    s
}

/// One metric's table on one plant: automatic α's mean, then per fixed α its runs, mean and
/// paired difference to automatic α (nothing where no run recorded the metric).
fn metric_table(s: &mut String, rows: &[DoseRow], plant: &str, (metric, value): Metric) {
    let of = |alpha: Option<f64>| -> Vec<(u64, f64)> {
        rows.iter()
            .filter(|r| r.plant == plant && r.alpha == alpha)
            .filter_map(|r| Some((r.seed, value(r)?)))
            .collect()
    };
    let auto = of(None);
    if auto.is_empty() && rows.iter().all(|r| value(r).is_none()) {
        return;
    }
    let arms: Vec<(String, Vec<(u64, f64)>)> = alphas(rows, plant)
        .into_iter()
        .map(|x| (fmt_num(x), of(Some(x))))
        .collect();
    against_base_table(
        s,
        metric,
        ("Automatic α", "α", "fixed − automatic"),
        &auto,
        &arms,
    );
}

/// One metric's table of settings against a base, paired by seed: the base's mean, then per
/// setting its runs, mean and paired difference to the base run of the same seed. `labels`:
/// the base's name, the settings' column and the difference's column.
pub fn against_base_table(
    s: &mut String,
    metric: &str,
    (base_name, column, difference): (&str, &str, &str),
    base: &[(u64, f64)],
    arms: &[(String, Vec<(u64, f64)>)],
) {
    let paired_rows: Vec<PairedRow<'_>> = arms
        .iter()
        .map(|(name, xs)| PairedRow {
            metric,
            duration: name,
            pairs: xs
                .iter()
                .filter_map(|&(seed, a)| {
                    let b = base.iter().find(|(s, _)| *s == seed)?.1;
                    Some(Pair { seed, a, b })
                })
                .collect(),
            paper: None,
        })
        .collect();
    let stats = paired_stats(&paired_rows);
    let base_mean = mean_ci(&base.iter().map(|x| x.1).collect::<Vec<_>>());
    let _ = writeln!(
        s,
        "### {metric}\n\n{base_name}: {}.\n\n\
         | {column} | runs | mean | {difference} [95 % CI] | SD | MDE (80 %) | r | paired t p (Holm) | reading |\n|---|---|---|---|---|---|---|---|---|",
        base_mean.map_or_else(|| "no run".to_owned(), |(m, _, _)| format!("{m:.2}"))
    );
    for ((name, xs), st) in arms.iter().zip(&stats) {
        let values: Vec<f64> = xs.iter().map(|x| x.1).collect();
        // A row without variance shows its one difference as the interval, SD and MDE 0.
        let i = st.interval();
        let diff = mean_ci_cell(st.mean, i.map(|i| i.lo), i.map(|i| i.hi));
        let _ = writeln!(
            s,
            "| {name} | {} | {:.2} | {diff} | {} | {} | {} | {} | {} |",
            values.len(),
            MeanStd::of(&values).mean,
            plain(i.and_then(|i| i.sd)),
            plain(i.map(|i| i.mde)),
            plain(st.arms_r),
            p_holm(st.t_p, st.t_p_holm),
            st.reading
        );
    }
    let _ = writeln!(s);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::spec::{Plan, SupervisorKind};

    fn row(plant: &str, alpha: Option<f64>, seed: u64, violations: u64) -> DoseRow {
        DoseRow {
            plant: plant.into(),
            alpha,
            seed,
            violations,
            episode_steps: 86_400.0 / violations as f64,
            cpu_util_pct: 60.0,
            cpu_util_range_pct: Some(20.0),
            wall_s: 1.0,
        }
    }

    #[test]
    fn each_fixed_alpha_is_paired_with_the_automatic_run_of_its_seed() {
        // Automatic: 100, 110, 120 violations; α 0.1: +10, +12, +14; α 0.8: exactly +50 each
        // (no variance: no test; that difference is its interval, SD and MDE 0).
        let mut rows = Vec::new();
        for (seed, base) in [(0, 100), (1, 110), (2, 120)] {
            rows.push(row("iss", None, seed, base));
            rows.push(row("iss", Some(0.1), seed, base + 10 + 2 * seed));
            rows.push(row("iss", Some(0.8), seed, base + 50));
        }
        let md = render(&rows, "test", &[], None);
        // Differences 10, 12, 14: mean 12, sd 2, se 2/√3, t = 10.39, two-sided p ≈ 0.0091;
        // t(0.975, 2) = 4.303, so the interval is 12 ± 4.97; MDE (4.303 + 1.061)·2/√3 = 6.19;
        // the fixed and automatic runs rise together (r = 1).
        assert!(
            md.contains("| 0.1 | 3 | 122.00 | +12.00 [+7.03, +16.97] | 2.00 | 6.19 | 1.00 | 0.009"),
            "{md}"
        );
        assert!(
            md.contains(
                "| 0.8 | 3 | 160.00 | +50.00 [+50.00, +50.00] | 0.00 | 0.00 | 1.00 | – | no variance: no test |"
            ),
            "{md}"
        );
        assert!(md.contains("Automatic α: 110.00."), "{md}");
        let c = curves(&rows);
        let v = c.iter().find(|c| c.metric == "violations").unwrap();
        assert_eq!(v.points.len(), 2);
        assert_eq!(v.points[1].0, 0.8);
        assert_eq!(v.auto.map(|a| a.0), Some(110.0));
    }

    #[test]
    fn a_value_listed_twice_is_refused_before_any_run() {
        let out = tempfile::tempdir().unwrap();
        for (alphas, seeds, says) in [
            (vec![0.1, 0.2, 0.1], vec![0], "--alphas lists 0.1 twice"),
            (vec![0.1], vec![3, 3], "--seeds lists 3 twice"),
        ] {
            let a = DoseArgs {
                plants: vec!["iss".into()],
                alphas,
                seeds,
                hours: 1.0,
                procedure: ProcedureArgs {
                    control_period_s: 1.0,
                    ..Default::default()
                },
                jobs: None,
                out: out.path().join("dose"),
                runs_dir: None,
                report_only: false,
            };
            let e = run(&a).unwrap_err();
            assert_eq!(ipc_types::exit::code_of(&e), ipc_types::exit::USAGE);
            assert!(format!("{e:#}").contains(says), "{e:#}");
            assert!(!out.path().join("dose").exists() && !out.path().join("runs").exists());
        }
    }

    #[test]
    fn a_fixed_alpha_run_has_its_own_key_and_the_automatic_one_is_the_baseline() {
        let a = DoseArgs {
            plants: vec!["iss".into()],
            alphas: vec![0.1],
            seeds: vec![0],
            hours: 12.0,
            procedure: ProcedureArgs {
                control_period_s: 1.0,
                ..Default::default()
            },
            jobs: None,
            out: "x".into(),
            runs_dir: None,
            report_only: false,
        };
        let store = Path::new("/s");
        let auto = spec_for(&a, ExpScenario::IssOrbital, 0, None, store).unwrap();
        let fixed = spec_for(&a, ExpScenario::IssOrbital, 0, Some(0.1), store).unwrap();
        assert_eq!(auto.key.alpha_semantics, None);
        assert_eq!(
            fixed.key.alpha_semantics,
            Some(child_args::AlphaSemantics::Fixed(0.1))
        );
        assert_ne!(auto.dir, fixed.dir);
        assert!(
            fixed.dir.to_string_lossy().contains("-baseline-fixed0.1-"),
            "{}",
            fixed.dir.display()
        );
        // The automatic run is the experiments' baseline run of the same seed and hours.
        let plan = Plan {
            kernels: child_args::Kernels::Portable,
            learner: child_args::Learner::Sac,
            scenario: ExpScenario::IssShort,
            hours: 12.0,
            repetitions: 1,
            supervisor: SupervisorKind::Llm,
            lever: child_args::Lever::Alpha,
            model: None,
            latency: child_args::LatencyModel::Paper,
            window_min: 15.0,
            speed: child_args::Speed::Max,
            seed: 0,
            alpha_semantics: None,
            procedure: Default::default(),
        };
        assert_eq!(plan.runs(store)[0].dir, auto.dir);
        assert!(scenario("mars").is_err());
    }
}
