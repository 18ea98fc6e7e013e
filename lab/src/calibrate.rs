//! `astrea calibrate`: the choice of procedure v2 on the baseline arm alone, as
//! `docs/preregistration.md` fixes it. Every candidate of the grid (sensor placement ×
//! cool-down end, violation test `>`, period 1 s) runs the baseline arm (controller alone,
//! automatic α) on the ground and the ISS plant; each (candidate, CPU formula) pair is scored
//! by its mean absolute log ratio to the paper's baseline figures over nine targets, and the
//! lowest score is procedure v2. Runs go through the run store like an experiment's, so a
//! calibration resumes, and the protocol's baseline runs of the chosen candidate are the same
//! runs when seeds meet.

use std::fmt::Write as _;
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use serde::{Deserialize, Serialize};
use thermal_plant::{CooldownEnd, SensorPlacement, ViolationTest};
use tracing::info;

use crate::collect;
use crate::exec;
use crate::spec::{Arm, ExpScenario, Plan, PlantProcedure, RunSpec};

/// `astrea calibrate` arguments.
#[derive(Debug, Clone, clap::Args)]
pub struct CalibrateArgs {
    /// Simulated hours per run (the paper's targets are 24 h figures).
    #[arg(long, default_value_t = 24.0)]
    pub hours: f64,
    /// Seeds, comma-separated (the pre-registration: 1000, a seed the protocol does not use).
    #[arg(long, value_delimiter = ',', default_value = "1000")]
    pub seeds: Vec<u64>,
    /// Runs at once (default: the number of cores).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..256))]
    pub jobs: Option<u64>,
    /// Output directory: calibration.csv and calibration.md.
    #[arg(long, default_value = "results/calibration")]
    pub out: PathBuf,
    /// The run store (default: `runs` next to the output directory).
    #[arg(long)]
    pub runs_dir: Option<PathBuf>,
}

/// One candidate procedure of the grid.
#[derive(Debug, Clone, PartialEq)]
pub struct Candidate {
    /// Its name (`die/settled`).
    pub name: String,
    /// Its options.
    pub procedure: PlantProcedure,
}

/// The pre-registered grid: sensors {hotspot, die, board} × cool-down end {threshold,
/// settled}, violation `>`, period 1 s.
pub fn grid() -> Vec<Candidate> {
    let mut out = Vec::new();
    for sensors in [
        SensorPlacement::Hotspot,
        SensorPlacement::Die,
        SensorPlacement::Board,
    ] {
        for end in [CooldownEnd::Threshold, CooldownEnd::Settled] {
            out.push(Candidate {
                name: format!("{}/{}", sensors.name(), end.name()),
                procedure: PlantProcedure {
                    sensors: (sensors != SensorPlacement::default()).then_some(sensors),
                    violation: Some(ViolationTest::Above),
                    cooldown_min_s: None,
                    cooldown_end: (end != CooldownEnd::default()).then_some(end),
                    control_period_s: None,
                },
            });
        }
    }
    out
}

/// The paper's baseline arm: (plant, window, metric, value). Window `4h` is the first 4 h.
pub const TARGETS: [(&str, &str, Metric, f64); 9] = [
    ("ground", "4h", Metric::Violations, 39.33),
    ("ground", "4h", Metric::EpisodeSteps, 47.17),
    ("ground", "4h", Metric::Cpu, 25.81),
    ("ground", "24h", Metric::Violations, 88.67),
    ("ground", "24h", Metric::EpisodeSteps, 135.24),
    ("ground", "24h", Metric::Cpu, 16.49),
    ("iss", "24h", Metric::Violations, 66.0),
    ("iss", "24h", Metric::EpisodeSteps, 449.77),
    ("iss", "24h", Metric::Cpu, 40.17),
];

/// A calibrated metric.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Metric {
    /// Thermal violations.
    Violations,
    /// Mean episode length, steps.
    EpisodeSteps,
    /// CPU %, by the formula being scored.
    Cpu,
}

/// A CPU formula.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Formula {
    /// `f / f_max` (procedure v1).
    Ratio,
    /// `(f − f_min) / (f_max − f_min)`.
    Range,
}

impl Formula {
    fn name(self) -> &'static str {
        match self {
            Self::Ratio => "f/f_max",
            Self::Range => "range",
        }
    }
}

/// One finished calibration run (a row of `calibration.csv`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[expect(missing_docs)]
pub struct CalRow {
    pub candidate: String,
    /// `ground` or `iss`.
    pub plant: String,
    pub seed: u64,
    /// Violations, 24 h.
    pub violations: u64,
    /// Mean episode steps, 24 h.
    pub episode_steps: f64,
    /// CPU % (f/f_max), 24 h.
    pub cpu_ratio_pct: f64,
    /// CPU % (range), 24 h.
    pub cpu_range_pct: f64,
    /// Violations, first 4 h.
    pub violations_4h: u64,
    /// Mean episode steps, first 4 h.
    pub episode_steps_4h: f64,
    /// CPU % (f/f_max), first 4 h.
    pub cpu_ratio_pct_4h: f64,
    /// CPU % (range), first 4 h.
    pub cpu_range_pct_4h: f64,
    /// Wall time, s.
    pub wall_s: f64,
}

impl CalRow {
    /// The value of a target in this run.
    fn value(&self, window: &str, metric: Metric, formula: Formula) -> f64 {
        let h4 = window == "4h";
        match (metric, formula, h4) {
            (Metric::Violations, _, false) => self.violations as f64,
            (Metric::Violations, _, true) => self.violations_4h as f64,
            (Metric::EpisodeSteps, _, false) => self.episode_steps,
            (Metric::EpisodeSteps, _, true) => self.episode_steps_4h,
            (Metric::Cpu, Formula::Ratio, false) => self.cpu_ratio_pct,
            (Metric::Cpu, Formula::Ratio, true) => self.cpu_ratio_pct_4h,
            (Metric::Cpu, Formula::Range, false) => self.cpu_range_pct,
            (Metric::Cpu, Formula::Range, true) => self.cpu_range_pct_4h,
        }
    }
}

/// The score of one (candidate, formula): the mean over the targets of |ln(ours / paper)|,
/// ours the mean over the candidate's seeds; None if a plant has no run; infinite if a value
/// is zero (the log ratio to zero is unbounded, as the pre-registered score has it: such a
/// candidate cannot be chosen).
pub fn score(rows: &[&CalRow], formula: Formula) -> Option<f64> {
    let mut sum = 0.0;
    for (plant, window, metric, paper) in TARGETS {
        let xs: Vec<f64> = rows
            .iter()
            .filter(|r| r.plant == plant)
            .map(|r| r.value(window, metric, formula))
            .collect();
        if xs.is_empty() {
            return None;
        }
        let ours = xs.iter().sum::<f64>() / xs.len() as f64;
        if ours <= 0.0 {
            return Some(f64::INFINITY);
        }
        sum += (ours / paper).ln().abs();
    }
    Some(sum / TARGETS.len() as f64)
}

fn plan_for(c: &Candidate, scenario: ExpScenario, seed: u64, hours: f64) -> Plan {
    crate::spec::baseline_plan(
        scenario,
        child_args::Kernels::Portable,
        child_args::Learner::Sac,
        hours,
        seed,
        c.procedure,
    )
}

/// Runs the calibration; see `astrea calibrate --help`.
pub fn run(a: &CalibrateArgs) -> anyhow::Result<ExitCode> {
    if !(a.hours.is_finite() && a.hours > 0.0) {
        return Err(ipc_types::exit::usage(format!(
            "--hours must be a positive number of hours (got {})",
            a.hours
        )));
    }
    for c in grid() {
        crate::spec::check_one_step(a.hours, &c.procedure).map_err(ipc_types::exit::usage)?;
    }
    if let Some(seed) = crate::spec::first_repeat(&a.seeds) {
        return Err(ipc_types::exit::usage(format!(
            "--seeds lists {seed} twice: its runs would count twice; list each seed once"
        )));
    }
    let runs_dir = exec::runs_dir_for(&a.out, a.runs_dir.as_deref());
    let mut specs: Vec<(String, RunSpec)> = Vec::new();
    for c in grid() {
        for scenario in [ExpScenario::Ground, ExpScenario::IssOrbital] {
            for &seed in &a.seeds {
                for s in plan_for(&c, scenario, seed, a.hours).runs(&runs_dir) {
                    if s.key.arm == Arm::Baseline {
                        specs.push((c.name.clone(), s));
                    }
                }
            }
        }
    }
    info!(out = %a.out.display(), "calibration");
    let only: Vec<RunSpec> = specs.iter().map(|(_, s)| s.clone()).collect();
    let batch = exec::run_batch(None, &only, a.jobs, &[&a.out, &runs_dir])?;
    let mut rows = Vec::new();
    for (i, (name, s)) in specs.iter().enumerate() {
        if batch.finished(i) {
            let r = collect::run_row(s)?;
            rows.push(CalRow {
                candidate: name.clone(),
                plant: s.key.plant.to_string(),
                seed: s.key.seed,
                violations: r.violations,
                episode_steps: r.episode_steps,
                cpu_ratio_pct: r.cpu_util_pct,
                cpu_range_pct: r.cpu_util_range_pct.unwrap_or(f64::NAN),
                violations_4h: r.violations_4h,
                episode_steps_4h: r.episode_steps_4h,
                cpu_ratio_pct_4h: r.cpu_util_pct_4h,
                cpu_range_pct_4h: r.cpu_util_range_pct_4h.unwrap_or(f64::NAN),
                wall_s: r.wall_s,
            });
        }
    }
    collect::write_rows(&a.out.join("calibration.csv"), &rows)?;
    let md = render(&rows, a.hours, &a.seeds);
    let md_path = a.out.join("calibration.md");
    std::fs::write(&md_path, &md).with_context(|| format!("cannot write {}", md_path.display()))?;
    print!("{md}");
    Ok(batch.report_and_exit_code(|i| format!("{} on {}", specs[i].0, specs[i].1.key.plant)))
}

/// A candidate's scores, f/f_max and range formula (see [`score`]).
type Scores = (Option<f64>, Option<f64>);

/// The calibration table: each candidate's values next to the paper's, and its score under
/// each CPU formula, best first.
pub fn render(rows: &[CalRow], hours: f64, seeds: &[u64]) -> String {
    let mut s = String::new();
    let seeds: Vec<String> = seeds.iter().map(u64::to_string).collect();
    let _ = writeln!(
        s,
        "# Calibration of procedure v2 on the baseline arm\n\n\
         Baseline arm only (controller alone, automatic α), {} h, seed(s) {}; violation test `>`, \
         control period 1 s (docs/preregistration.md). Score D: mean over the nine targets of \
         |ln(ours / paper)|; the lowest (candidate, CPU formula) is procedure v2.\n",
        crate::spec::fmt_num(hours),
        seeds.join(", ")
    );
    table_head(&mut s);
    let candidates = grid();
    let mut scored: Vec<(&str, Scores)> = Vec::new();
    for c in &candidates {
        let mine: Vec<&CalRow> = rows.iter().filter(|r| r.candidate == c.name).collect();
        if !mine.is_empty() {
            scored.push((&c.name, candidate_row(&mut s, &c.name, &mine)));
        }
    }
    let complete = scored.iter().filter(|c| c.1.0.is_some()).count();
    let _ = writeln!(
        s,
        "\nCPU cells: f/f_max / range. A candidate without runs on both plants has no score (–); \
         ∞: a target at zero (e.g. no violation in the ground's first 4 h), whose log ratio is \
         unbounded, so the candidate cannot be chosen. Candidates scored: {complete} of {}{}.",
        candidates.len(),
        if complete < candidates.len() {
            " (the calibration is not complete: the lowest D below is provisional)"
        } else {
            ""
        }
    );
    if let Some((d, name, formula)) = lowest(&scored) {
        let _ = writeln!(
            s,
            "\nLowest D: **{name}** with the {} CPU formula, D = {d:.3}.",
            formula.name()
        );
    }
    s
}

/// The table's header: a column per target, with the paper's value, then both scores.
fn table_head(s: &mut String) {
    let mut header = String::from("| candidate |");
    let mut rule = String::from("|---|");
    for (plant, window, metric, paper) in TARGETS {
        let m = match metric {
            Metric::Violations => "viol.",
            Metric::EpisodeSteps => "ep. steps",
            Metric::Cpu => "CPU %",
        };
        let _ = write!(header, " {plant} {window} {m} (paper {paper}) |");
        rule += "---|";
    }
    header += " D f/f_max | D range |";
    rule += "---|---|";
    let _ = writeln!(s, "{header}\n{rule}");
}

/// One candidate's row (`mine`: its runs): per target the mean over its seeds (CPU by both
/// formulas), then its scores, which it returns.
fn candidate_row(s: &mut String, name: &str, mine: &[&CalRow]) -> Scores {
    let mut line = format!("| {name} |");
    for (plant, window, metric, _) in TARGETS {
        let xs: Vec<&&CalRow> = mine.iter().filter(|r| r.plant == plant).collect();
        let cell = if xs.is_empty() {
            "–".to_owned()
        } else {
            let mean = |f: Formula| {
                xs.iter().map(|r| r.value(window, metric, f)).sum::<f64>() / xs.len() as f64
            };
            match metric {
                Metric::Cpu => {
                    format!("{:.1} / {:.1}", mean(Formula::Ratio), mean(Formula::Range))
                }
                _ => format!("{:.1}", mean(Formula::Ratio)),
            }
        };
        let _ = write!(line, " {cell} |");
    }
    let (d_ratio, d_range) = (score(mine, Formula::Ratio), score(mine, Formula::Range));
    let f = |d: Option<f64>| match d {
        None => "–".to_owned(),
        Some(d) if d.is_infinite() => "∞".to_owned(),
        Some(d) => format!("{d:.3}"),
    };
    let _ = writeln!(line, " {} | {} |", f(d_ratio), f(d_range));
    *s += &line;
    (d_ratio, d_range)
}

/// The lowest finite score of any candidate under either formula: (D, candidate, formula).
fn lowest<'a>(scored: &[(&'a str, Scores)]) -> Option<(f64, &'a str, Formula)> {
    scored
        .iter()
        .flat_map(|&(n, (a, b))| {
            [
                a.map(|d| (d, n, Formula::Ratio)),
                b.map(|d| (d, n, Formula::Range)),
            ]
        })
        .flatten()
        .filter(|c| c.0.is_finite())
        .min_by(|x, y| x.0.total_cmp(&y.0))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(candidate: &str, plant: &str, scale: f64) -> CalRow {
        let t = |p: &str, w: &str, m: Metric| {
            TARGETS
                .iter()
                .find(|x| x.0 == p && x.1 == w && x.2 == m)
                .map_or(0.0, |x| x.3)
        };
        CalRow {
            candidate: candidate.into(),
            plant: plant.into(),
            seed: 1000,
            violations: (t(plant, "24h", Metric::Violations) * scale).round() as u64,
            episode_steps: t(plant, "24h", Metric::EpisodeSteps) * scale,
            cpu_ratio_pct: t(plant, "24h", Metric::Cpu) * scale,
            cpu_range_pct: t(plant, "24h", Metric::Cpu),
            violations_4h: (t(plant, "4h", Metric::Violations) * scale).round() as u64,
            episode_steps_4h: t(plant, "4h", Metric::EpisodeSteps) * scale,
            cpu_ratio_pct_4h: t(plant, "4h", Metric::Cpu) * scale,
            cpu_range_pct_4h: t(plant, "4h", Metric::Cpu),
            wall_s: 1.0,
        }
    }

    #[test]
    fn a_seed_listed_twice_is_refused_before_any_run() {
        let dir = tempfile::tempdir().unwrap();
        let a = CalibrateArgs {
            hours: 1.0,
            seeds: vec![1000, 1000],
            jobs: None,
            out: dir.path().join("calibration"),
            runs_dir: None,
        };
        let e = run(&a).unwrap_err();
        assert_eq!(ipc_types::exit::code_of(&e), ipc_types::exit::USAGE);
        assert!(
            format!("{e:#}").contains("--seeds lists 1000 twice"),
            "{e:#}"
        );
        assert!(std::fs::read_dir(dir.path()).unwrap().next().is_none());
    }

    #[test]
    fn the_grid_is_the_pre_registered_one() {
        let g = grid();
        assert_eq!(g.len(), 6);
        assert!(
            g.iter()
                .all(|c| c.procedure.violation == Some(ViolationTest::Above))
        );
        assert_eq!(g[0].name, "hotspot/threshold");
        assert_eq!(g[0].procedure.sensors, None);
        assert_eq!(g[5].name, "board/settled");
        assert_eq!(g[5].procedure.cooldown_end, Some(CooldownEnd::Settled));
    }

    #[test]
    fn the_score_is_the_mean_absolute_log_ratio_and_picks_the_closest() {
        // Ground-only targets are 6 of 9; the ISS has 3 with 24 h values. A run that is the
        // paper except for its f/f_max CPU, twice the paper's: three targets off by ln 2.
        let exact = [row("a", "ground", 1.0), row("a", "iss", 1.0)];
        let refs: Vec<&CalRow> = exact.iter().collect();
        let d = score(&refs, Formula::Range).unwrap();
        // Rounding the violations to whole numbers leaves a small residue.
        assert!(d < 0.01, "{d}");
        let mut twice = exact.clone();
        for r in &mut twice {
            r.cpu_ratio_pct *= 2.0;
            r.cpu_ratio_pct_4h *= 2.0;
        }
        let refs: Vec<&CalRow> = twice.iter().collect();
        let d_ratio = score(&refs, Formula::Ratio).unwrap();
        assert!(
            (d_ratio - d - 3.0 * 2f64.ln() / 9.0).abs() < 1e-9,
            "{d_ratio}"
        );
        // A plant without a run: no score; a target at zero: an unbounded score.
        assert_eq!(score(&refs[..1], Formula::Ratio), None);
        let mut none_4h = exact.clone();
        for r in &mut none_4h {
            r.violations_4h = 0;
        }
        let refs0: Vec<&CalRow> = none_4h.iter().collect();
        assert_eq!(score(&refs0, Formula::Range), Some(f64::INFINITY));
        // The table names the lowest.
        let mut rows = vec![row("hotspot/threshold", "ground", 2.0)];
        rows.push(row("hotspot/threshold", "iss", 2.0));
        rows.push(row("die/settled", "ground", 1.1));
        rows.push(row("die/settled", "iss", 1.1));
        let md = render(&rows, 24.0, &[1000]);
        assert!(
            md.contains("Lowest D: **die/settled** with the range"),
            "{md}"
        );
    }
}
