//! `astrea learners` end to end: the real `astrea-lab` running the real controller for a tiny
//! comparison (the ISS plant, 3 minutes of mission time, two seeds, plain SAC and residual-pid),
//! then the same command again (every run found, none made) and `--report-only` (nothing run
//! or simulated: the report is rendered again from runs.csv alone). The controller must be
//! built beside `astrea-lab` (`cargo build --release --workspace --bins`, or `make build`).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::SystemTime;

use lab::learners::report::LearnersResults;
use lab::learners::{Kind, Row};

fn lab_bin() -> PathBuf {
    PathBuf::from(env!("CARGO_BIN_EXE_astrea-lab"))
}

/// `astrea-lab learners` with the tiny comparison's options and `extra`.
fn learners(out: &Path, runs: &Path, extra: &[&str], bin_dir: Option<&Path>) -> Output {
    let mut c = Command::new(lab_bin());
    c.args([
        "learners",
        "--plants",
        "iss",
        "--seeds",
        "0,1",
        "--hours",
        "0.05",
        "--learners",
        "sac,residual-pid",
        "--violation",
        ">",
        "--oracle-margins-sd",
        "5,0",
        "--jobs",
        "2",
        "--log-format",
        "json",
    ])
    .arg("--out")
    .arg(out)
    .arg("--runs-dir")
    .arg(runs)
    .args(extra);
    if let Some(d) = bin_dir {
        c.env("ASTREA_BIN_DIR", d);
    }
    c.output().unwrap()
}

fn ok(o: &Output) -> String {
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(o.status.success(), "{}: {err}", o.status);
    err
}

/// Every file under `dir` with its modification time.
fn mtimes(dir: &Path) -> Vec<(PathBuf, SystemTime)> {
    let mut v = Vec::new();
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            v.extend(mtimes(&p));
        } else {
            let t = std::fs::metadata(&p).unwrap().modified().unwrap();
            v.push((p, t));
        }
    }
    v.sort();
    v
}

#[test]
fn a_tiny_comparison_writes_its_files_resumes_and_renders_again_without_a_run() {
    let controller = lab_bin().with_file_name("rl-controller");
    assert!(
        controller.is_file(),
        "{} not built: run `cargo build --release --workspace --bins` first",
        controller.display()
    );
    let tmp = tempfile::tempdir().unwrap();
    let (out, runs) = (tmp.path().join("out"), tmp.path().join("runs"));
    ok(&learners(&out, &runs, &[], None));
    let rows = check_runs_csv(&out, &runs);
    check_results_and_report(&out, &rows);
    let store = check_the_same_command_makes_nothing(&out, &runs, &rows);
    check_report_only(tmp.path(), &out, &runs, &store);
}

/// runs.csv: one row per controller and seed, the learners' from their recordings; returns
/// the rows.
fn check_runs_csv(out: &Path, runs: &Path) -> Vec<Row> {
    let rows: Vec<Row> = run_record::read_csv(&out.join("runs.csv")).unwrap();
    let got: BTreeSet<(String, u64)> = rows
        .iter()
        .map(|r| (r.controller.clone(), r.seed))
        .collect();
    let names = [
        "sac",
        "residual-pid",
        "pid",
        "bang-bang",
        "oracle",
        "oracle-future",
        "oracle-range",
        "oracle-future-range",
        "oracle-0sd",
        "oracle-range-0sd",
    ];
    let want: BTreeSet<(String, u64)> = names
        .iter()
        .flat_map(|c| [0, 1].map(|s| ((*c).to_owned(), s)))
        .collect();
    assert_eq!((rows.len(), got), (20, want));
    for r in &rows {
        assert_eq!((r.plant.as_str(), r.hours), ("iss", 0.05), "{r:?}");
        assert_eq!(r.violations_per_day, r.violations as f64 * 480.0, "{r:?}");
        let learner = r.kind == Kind::Learner;
        assert_eq!(
            learner,
            ["sac", "residual-pid"].contains(&r.controller.as_str())
        );
        assert_eq!(learner, r.wall_s.is_some() && r.machine.is_some(), "{r:?}");
        if let Some(d) = &r.run_dir {
            assert!(Path::new(d).join("run.json").is_file(), "{d}");
        }
        // 180 steps of the plant: one episode unless a violation cut it.
        assert!(r.episodes >= 1 && r.cpu_util_range_pct.is_some(), "{r:?}");
    }
    // The two learners of a seed are two runs of the store.
    assert_eq!(std::fs::read_dir(runs).unwrap().count(), 4);
    rows
}

/// results.json holds the rows, the goals and the comparisons paired.csv holds; the figure
/// and the report are there.
fn check_results_and_report(out: &Path, rows: &[Row]) {
    let results: LearnersResults =
        serde_json::from_str(&std::fs::read_to_string(out.join("results.json")).unwrap()).unwrap();
    assert_eq!(results.runs, rows);
    let goals: Vec<&str> = results.goals.iter().map(|g| g.learner.as_str()).collect();
    assert_eq!(goals, ["sac", "residual-pid"]);
    assert!(results.goals.iter().all(|g| g.pairs_pid == 2));
    assert_eq!(results.machines.iter().map(|m| m.runs).sum::<usize>(), 4);
    for oracle in ["oracle", "oracle-range"] {
        assert!(
            results
                .paired
                .iter()
                .any(|l| l.reference == oracle && l.ratio_mean.is_some()),
            "{oracle}"
        );
    }
    assert_eq!(results.secondary_goals.len(), 2);
    // The violations by block, read from each run's episodes.csv, add up to what its run.json
    // counted (rows' violations).
    assert_eq!(results.violation_blocks.len(), 2);
    for b in &results.violation_blocks {
        assert_eq!(
            (b.seeds.as_slice(), b.unread.len()),
            (&[0, 1][..], 0),
            "{b:?}"
        );
        let counted: Vec<f64> = rows
            .iter()
            .filter(|r| r.kind == Kind::Learner && r.controller == b.controller)
            .map(|r| r.violations as f64)
            .collect();
        let by_block: f64 = b.per_block.iter().map(|m| m.mean).sum();
        let mean = counted.iter().sum::<f64>() / counted.len() as f64;
        assert!((by_block - mean).abs() < 1e-9, "{b:?} against {counted:?}");
    }
    let paired: Vec<lab::learners::analysis::PairedLine> =
        run_record::read_csv(&out.join("paired.csv")).unwrap();
    assert_eq!(paired, results.paired);
    for f in ["pareto.png", "pareto.svg", "policies.csv", "report.md"] {
        assert!(out.join(f).is_file(), "no {f}");
    }
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    for s in [
        "## The pre-registered goal",
        "| iss | residual-pid | 2 |",
        "### CPU % (range) against oracle-range",
        "### CPU % (f/f_max) against oracle",
        "### oracle-range's frontier (CPU % (range))",
        "| oracle-0sd | 0 |",
        "| oracle-range-0sd | 0 |",
        "![pareto](pareto.png)",
        "### When the learners' violations fall",
        "| learner | seeds | 0–0.05 h | whole run |",
        "--learners sac,residual-pid",
    ] {
        assert!(report.contains(s), "report.md lacks {s:?}:\n{report}");
    }
}

/// The same command again: every learner run is found, nothing is made or simulated again;
/// returns the run store's files with their times.
fn check_the_same_command_makes_nothing(
    out: &Path,
    runs: &Path,
    rows: &[Row],
) -> Vec<(PathBuf, SystemTime)> {
    let store = mtimes(runs);
    let modified = |f: &str| std::fs::metadata(out.join(f)).unwrap().modified().unwrap();
    let policies = modified("policies.csv");
    let err = ok(&learners(out, runs, &[], None));
    assert_eq!(err.matches("finished earlier: skipped").count(), 4, "{err}");
    assert_eq!(mtimes(runs), store);
    assert_eq!(modified("policies.csv"), policies);
    let again: Vec<Row> = run_record::read_csv(&out.join("runs.csv")).unwrap();
    assert_eq!(again, rows);
    store
}

/// --report-only: with no controller to start and no cache to read, the same report; without
/// a runs.csv, a usage error.
fn check_report_only(tmp: &Path, out: &Path, runs: &Path, store: &[(PathBuf, SystemTime)]) {
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    std::fs::remove_file(out.join("policies.csv")).unwrap();
    std::fs::remove_file(out.join("pareto.png")).unwrap();
    let empty = tmp.join("no-binaries");
    std::fs::create_dir_all(&empty).unwrap();
    ok(&learners(out, runs, &["--report-only"], Some(&empty)));
    assert_eq!(mtimes(runs), store);
    assert!(
        !out.join("policies.csv").exists(),
        "--report-only simulated"
    );
    assert!(
        out.join("pareto.png").is_file(),
        "the figure is not drawn again"
    );
    assert_eq!(
        std::fs::read_to_string(out.join("report.md")).unwrap(),
        report
    );
    let o = learners(&tmp.join("other"), runs, &["--report-only"], None);
    assert_eq!(
        o.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
}
