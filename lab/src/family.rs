//! `astrea family DIR…`: one metric's paired tests of several experiments under one Holm
//! correction. Each experiment's report corrects across its own rows (four metrics × one or two
//! durations); a protocol asks its question of one metric in many experiments, and the family
//! that matters for "does any supervisor change violations?" is all of those tests at once.
//! This command puts each test's p beside its Holm-adjusted p in its own report and in the
//! family of every test listed here. Writes `family.md` and `family.csv`.

use std::fmt::Write as _;
use std::path::PathBuf;

use anyhow::Context;
use serde::Serialize;

use crate::compare::Side;
use crate::paired;
use crate::paired_table::{mean_ci_cell, p_text, paired_stats, plain};
use crate::report::{RUN_METRICS, experiment_rows};
use crate::spec::fmt_num;

/// `astrea family` arguments.
#[derive(Debug, clap::Args)]
pub struct FamilyArgs {
    /// Experiments' --out directories, each against its own baseline arm.
    #[arg(required = true)]
    pub dirs: Vec<PathBuf>,
    /// The metric whose tests form the family.
    #[arg(long, default_value = "violations", value_parser = metric_name)]
    pub metric: String,
    /// Keep only these durations (`24 h`, `first 4 h`; repeatable). Default: every duration
    /// each report has.
    #[arg(long)]
    pub duration: Vec<String>,
    /// Where family.md and family.csv go.
    #[arg(long)]
    pub out: PathBuf,
}

fn metric_name(s: &str) -> Result<String, String> {
    RUN_METRICS
        .iter()
        .find(|(m, _)| *m == s)
        .map(|(m, _)| (*m).to_owned())
        .ok_or_else(|| {
            let names: Vec<&str> = RUN_METRICS.iter().map(|(m, _)| *m).collect();
            format!("unknown metric {s:?}; one of: {}", names.join(", "))
        })
}

/// One test of the family (a row of `family.csv`).
#[derive(Debug, Clone, PartialEq, Serialize)]
#[expect(missing_docs)]
pub struct FamilyRow {
    /// The experiment's directory name.
    pub experiment: String,
    pub scenario: String,
    pub supervisor: String,
    /// α semantics.
    pub alpha_semantics: String,
    pub duration: String,
    pub pairs: usize,
    /// Mean difference agentic − baseline.
    pub mean: Option<f64>,
    /// 95 % CI, low.
    pub ci_lo: Option<f64>,
    /// 95 % CI, high.
    pub ci_hi: Option<f64>,
    /// Minimum detectable effect (80 %, two-sided 5 %).
    pub mde: Option<f64>,
    /// Paired t p, unadjusted.
    pub t_p: Option<f64>,
    /// Holm-adjusted in its own report's family.
    pub t_p_holm_report: Option<f64>,
    /// The number of t-tests in its report's family.
    pub report_tests: usize,
    /// Holm-adjusted across every test of this family.
    pub t_p_holm_family: Option<f64>,
    /// The lever the agentic arm's supervisor moves (`alpha`, the paper's, or another).
    pub lever: String,
    /// Both arms' learner (`sac`, the paper's, or another).
    pub learner: String,
}

/// The family's rows from experiments already read.
pub(crate) fn rows(sides: &[Side], metric: &str, durations: &[String]) -> Vec<FamilyRow> {
    let mut out = Vec::new();
    for side in sides {
        let r = &side.results;
        let full = format!("{} h", fmt_num(r.hours));
        let (rows, _) = experiment_rows(r, &side.runs, &side.episodes, &full);
        let stats = paired_stats(&rows);
        let report_tests = stats.iter().filter(|s| s.t_p.is_some()).count();
        let name = side.dir.file_name().map_or_else(
            || side.dir.display().to_string(),
            |n| n.to_string_lossy().into_owned(),
        );
        for st in stats.into_iter().filter(|s| {
            s.metric == metric && (durations.is_empty() || durations.contains(&s.duration))
        }) {
            out.push(FamilyRow {
                experiment: name.clone(),
                scenario: r.scenario.clone(),
                supervisor: r.supervisor.clone(),
                alpha_semantics: r
                    .alpha_semantics
                    .clone()
                    .unwrap_or_else(|| "freeze".to_owned()),
                duration: st.duration,
                pairs: st.pairs,
                mean: st.mean,
                ci_lo: st.ci_lo,
                ci_hi: st.ci_hi,
                mde: st.mde,
                t_p: st.t_p,
                t_p_holm_report: st.t_p_holm,
                report_tests,
                t_p_holm_family: None,
                lever: r.lever.clone().unwrap_or_else(|| "alpha".to_owned()),
                learner: r.learner.clone().unwrap_or_else(|| "sac".to_owned()),
            });
        }
    }
    let adjusted = paired::holm(&out.iter().map(|r| r.t_p).collect::<Vec<_>>());
    for (row, p) in out.iter_mut().zip(adjusted) {
        row.t_p_holm_family = p;
    }
    out
}

/// `family.md`.
pub(crate) fn render(rows: &[FamilyRow], metric: &str, provenance: &str) -> String {
    let tests = rows.iter().filter(|r| r.t_p.is_some()).count();
    let mut s = format!(
        "# {metric}: every test under one Holm correction\n\n{provenance}\n\nEach row is one \
         experiment's paired t-test of {metric}, agentic − baseline (the same test as in its \
         report). *p (report)* is Holm-adjusted across the t-tests of that report alone (their \
         number beside it); *p (family)* across the {tests} tests of this table. MDE: the true \
         mean difference the row's n and SD would detect with 80 % power at two-sided 5 %, {}.\n\n\
         | experiment | scenario | supervisor | α semantics | duration | pairs | mean [95 % CI] | MDE (80 %) | p | p (report, tests) | p (family) |\n\
         |---|---|---|---|---|---|---|---|---|---|---|\n",
        paired::MDE_FORMULA
    );
    for r in rows {
        let mean = mean_ci_cell(r.mean, r.ci_lo, r.ci_hi);
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} | {} | {mean} | {} | {} | {} ({}) | {} |",
            r.experiment,
            r.scenario,
            r.supervisor,
            r.alpha_semantics,
            r.duration,
            r.pairs,
            plain(r.mde),
            p_text(r.t_p),
            p_text(r.t_p_holm_report),
            r.report_tests,
            p_text(r.t_p_holm_family)
        );
    }
    s
}

/// `astrea family`.
pub fn run(args: &FamilyArgs) -> anyhow::Result<std::process::ExitCode> {
    let sides = args
        .dirs
        .iter()
        .map(|d| Side::read(d))
        .collect::<anyhow::Result<Vec<_>>>()?;
    let same: Vec<PathBuf> = args
        .dirs
        .iter()
        .map(|d| std::fs::canonicalize(d).unwrap_or_else(|_| d.clone()))
        .collect();
    if let Some(dir) = crate::spec::first_repeat(&same) {
        return Err(ipc_types::exit::usage(format!(
            "{} is listed twice: its tests would count twice in the family; list each \
             experiment once",
            dir.display()
        )));
    }
    let rows = rows(&sides, &args.metric, &args.duration);
    if rows.is_empty() {
        return Err(ipc_types::exit::usage(format!(
            "no paired test of {} over {} in these experiments (their durations: `24 h`, and \
             `first 4 h` on the ground): nothing written",
            args.metric,
            if args.duration.is_empty() {
                "any duration".to_owned()
            } else {
                args.duration.join(", ")
            }
        )));
    }
    crate::exec::create_out(&args.out)?;
    crate::collect::write_rows(&args.out.join("family.csv"), &rows)?;
    let md = render(
        &rows,
        &args.metric,
        &crate::collect::Provenance::now().line(),
    );
    let path = args.out.join("family.md");
    std::fs::write(&path, &md).with_context(|| format!("cannot write {}", path.display()))?;
    print!("{md}");
    Ok(std::process::ExitCode::SUCCESS)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::compare::committed;

    #[test]
    fn the_family_adjusts_across_experiments_what_each_report_adjusts_alone() {
        let sides = [committed("v2/ground-llm"), committed("v2/iss-orbital-llm")];
        let rows = rows(&sides, "violations", &[]);
        // Ground has two durations, the ISS one: three tests.
        let durations: Vec<&str> = rows.iter().map(|r| r.duration.as_str()).collect();
        assert_eq!(durations, ["first 4 h", "24 h", "24 h"]);
        // Holm by hand over the three p-values (ground 4 h 0.040, ground 24 h 0.0093, ISS
        // orbital 0.967): the smallest times 3, the next times 2 (0.080), the largest times 1
        // but not below the one before.
        let p: Vec<f64> = rows.iter().map(|r| r.t_p.unwrap()).collect();
        let fam: Vec<f64> = rows.iter().map(|r| r.t_p_holm_family.unwrap()).collect();
        assert!(p[1] < p[0] && p[0] < p[2], "{p:?}");
        assert!((fam[1] - 3.0 * p[1]).abs() < 1e-12, "{fam:?}");
        assert!((fam[0] - 2.0 * p[0]).abs() < 1e-12, "{fam:?}");
        assert!((fam[2] - p[2].max(2.0 * p[0])).abs() < 1e-12, "{fam:?}");
        // Across the family, the ground's 24 h test is adjusted less than in its own report of
        // 8 tests: the family here is smaller.
        assert!(fam[1] < rows[1].t_p_holm_report.unwrap());
        // Each report has 8 (ground) or 4 (ISS) t-tests of its own.
        assert_eq!(rows[0].report_tests, 8);
        assert_eq!(rows[2].report_tests, 4);
        let only = super::rows(&sides, "violations", &["24 h".to_owned()]);
        assert_eq!(only.len(), 2);
        assert!(metric_name("violation").is_err());
        let md = render(&rows, "violations", "Made by a test.");
        assert!(md.contains("across the 3 tests of this table"), "{md}");
    }

    #[test]
    fn a_family_with_no_test_is_refused_and_writes_nothing() {
        let out = tempfile::tempdir().unwrap().path().join("family");
        let args = FamilyArgs {
            dirs: vec![
                std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
                    .join("../docs/results/v2/iss-short-llm"),
            ],
            metric: "violations".to_owned(),
            duration: vec!["first 4 h".to_owned()],
            out: out.clone(),
        };
        let e = run(&args).unwrap_err();
        assert_eq!(ipc_types::exit::code_of(&e), ipc_types::exit::USAGE);
        assert!(
            format!("{e:#}").contains("no paired test of violations over first 4 h"),
            "{e:#}"
        );
        assert!(!out.exists());
    }

    #[test]
    fn an_experiment_listed_twice_is_refused_and_nothing_is_written() {
        let out = tempfile::tempdir().unwrap().path().join("family");
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs/results/v2");
        let args = FamilyArgs {
            // The same directory by two paths.
            dirs: vec![dir.join("iss-short-llm"), dir.join("../v2/iss-short-llm")],
            metric: "violations".to_owned(),
            duration: Vec::new(),
            out: out.clone(),
        };
        let e = run(&args).unwrap_err();
        assert_eq!(ipc_types::exit::code_of(&e), ipc_types::exit::USAGE);
        assert!(
            format!("{e:#}").contains("iss-short-llm is listed twice"),
            "{e:#}"
        );
        assert!(!out.exists());
    }
}
