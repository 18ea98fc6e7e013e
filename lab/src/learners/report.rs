//! The files of `astrea learners` from its rows: `paired.csv` (every paired comparison),
//! `results.json` (the settings, the means, the comparisons, the frontier, the goals, the
//! machines and every row), the Pareto figure, and `report.md`, whose layout and prose are the
//! template `report.md.jinja` beside this file, filled with formatted values.

use std::path::Path;

use anyhow::Context;
use serde::{Deserialize, Serialize};

use thermal_plant::oracle::Objective;

use super::analysis::{
    self, AGAINST_PID, CPU_RANGE, CPU_RATIO, FrontierPoint, Goal, Interval, Means, ORACLE,
    ORACLE_RANGE, PID, PairedLine, Verdict,
};
use super::{Kind, LearnersArgs, Row, procedure_text, timing};
use crate::collect::{MeanStd, Provenance};
use crate::figures::{self, ParetoFormula, ParetoRole, ParetoSet};
use crate::paired_table::{mean_ci_cell, p_holm, plain};
use crate::policies::default_margin_sd;
use crate::spec::{PlantProcedure, fmt_num};

/// `report.md`'s layout and prose.
const TEMPLATE: &str = include_str!("report.md.jinja");

/// The goal as the report and `results.json` state it.
pub fn goal_rule() -> String {
    format!(
        "Pre-registered, per plant and learner, over the seeds paired with PID and with \
         {ORACLE_RANGE} (the oracle that maximises CPU by range, noise margin {}σ): the goal is \
         met on a plant when (1) the upper end of the 95 % CI of (violations a day − PID's) is \
         at most {}, and (2) the lower end of the 95 % CI of (CPU % (range) − PID's) is at \
         least {} points, and (3) the learner's mean CPU % (range) is at least {} × \
         {ORACLE_RANGE}'s mean; it is met by a learner when it is met on every plant. A clause \
         that cannot be judged (fewer than two pairs) does not hold; with no variance the \
         interval is the mean itself. Secondary, descriptive: the same three clauses by CPU % \
         (f/f_max) against {ORACLE}.",
        fmt_num(default_margin_sd()),
        fmt_num(analysis::GOAL_MAX_EXTRA_VIOLATIONS_DAY),
        fmt_num(analysis::GOAL_MIN_CPU_GAIN),
        fmt_num(analysis::GOAL_MIN_ORACLE_FRACTION),
    )
}

/// One machine record and how many learner runs carry it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[expect(missing_docs)]
pub struct MachineCount {
    pub machine: run_record::Machine,
    pub runs: usize,
}

/// `results.json` of `astrea learners`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[expect(missing_docs)]
pub struct LearnersResults {
    /// The plants asked for.
    pub plants: Vec<String>,
    /// The seeds asked for.
    pub seeds: Vec<u64>,
    /// Simulated hours per run.
    pub hours: f64,
    /// The learners asked for.
    pub learners: Vec<String>,
    /// The oracle's frontier asked for, σ.
    pub oracle_margins_sd: Vec<f64>,
    /// The learners' kernels.
    pub kernels: String,
    /// The plant's procedure (`v1`, or the options that differ from it).
    pub procedure: String,
    pub procedure_options: PlantProcedure,
    pub goal_rule: String,
    pub means: Vec<Means>,
    /// Every paired comparison (`paired.csv`'s rows).
    pub paired: Vec<PairedLine>,
    pub frontier: Vec<FrontierPoint>,
    pub goals: Vec<Goal>,
    /// The same clauses by CPU % (f/f_max) against `oracle` (secondary, descriptive).
    pub secondary_goals: Vec<Goal>,
    /// Each learner's registered goal over the plants (met by a learner when met on each).
    pub verdicts: Vec<Verdict>,
    /// The learner runs' distinct machine records.
    pub machines: Vec<MachineCount>,
    /// Learner runs recorded before run.json held a machine.
    pub runs_without_machine: usize,
    /// The learners' violations by block of mission time (descriptive).
    #[serde(default)]
    pub violation_blocks: Vec<timing::Blocks>,
    /// Every row of `runs.csv`.
    pub runs: Vec<Row>,
    pub provenance: Provenance,
}

/// The provenance stored in `out`'s `results.json`, if it has one (a report made again keeps
/// the command that made the runs).
pub fn stored_provenance(out: &Path) -> Option<Provenance> {
    #[derive(Deserialize)]
    struct Only {
        provenance: Provenance,
    }
    let text = std::fs::read_to_string(out.join("results.json")).ok()?;
    serde_json::from_str::<Only>(&text)
        .ok()
        .map(|o| o.provenance)
}

/// The learner runs' machine records, each with its count, and the count of runs without one.
fn machines(rows: &[Row]) -> anyhow::Result<(Vec<MachineCount>, usize)> {
    let mut out: Vec<MachineCount> = Vec::new();
    let mut missing = 0;
    for r in rows.iter().filter(|r| r.kind == Kind::Learner) {
        let Some(text) = &r.machine else {
            missing += 1;
            continue;
        };
        let m: run_record::Machine =
            serde_json::from_str(text).context("a machine record in runs.csv")?;
        match out.iter_mut().find(|c| c.machine == m) {
            Some(c) => c.runs += 1,
            None => out.push(MachineCount {
                machine: m,
                runs: 1,
            }),
        }
    }
    Ok((out, missing))
}

/// The results of `rows` under `a`'s settings; the learner runs' directories in `rows` are
/// read relative to `root` (where the runs were made from).
pub fn results(
    a: &LearnersArgs,
    rows: &[Row],
    provenance: Provenance,
    root: &Path,
) -> anyhow::Result<LearnersResults> {
    let procedure = a.procedure.resolve()?;
    let means = analysis::means(rows);
    let goals = analysis::goals(rows, Objective::Range);
    let (machines, runs_without_machine) = machines(rows)?;
    let violation_blocks = timing::blocks(rows, root, timing::BLOCK_H);
    Ok(LearnersResults {
        plants: a.plants.iter().map(ToString::to_string).collect(),
        seeds: a.seeds.clone(),
        hours: a.hours,
        learners: a.learners.iter().map(ToString::to_string).collect(),
        oracle_margins_sd: a.oracle_margins_sd.clone(),
        kernels: a.kernels.to_string(),
        procedure: procedure_text(&procedure),
        procedure_options: procedure,
        goal_rule: goal_rule(),
        frontier: analysis::frontier(&means),
        means,
        paired: analysis::paired_lines(rows),
        verdicts: analysis::verdicts(&goals),
        goals,
        secondary_goals: analysis::goals(rows, Objective::Ratio),
        machines,
        runs_without_machine,
        violation_blocks,
        runs: rows.to_vec(),
        provenance,
    })
}

/// Writes `paired.csv`, `results.json`, the figure and `report.md` into `a.out` from `rows`.
pub fn write_all(a: &LearnersArgs, rows: &[Row], provenance: Provenance) -> anyhow::Result<()> {
    std::fs::create_dir_all(&a.out)
        .with_context(|| format!("cannot create {}", a.out.display()))?;
    // The run directories in runs.csv are relative to where the runs were made from, the
    // directory `astrea learners` runs in.
    let r = results(a, rows, provenance, Path::new("."))?;
    crate::collect::write_rows(&a.out.join("paired.csv"), &r.paired)?;
    let path = a.out.join("results.json");
    std::fs::write(&path, serde_json::to_string_pretty(&r)? + "\n")
        .with_context(|| format!("cannot write {}", path.display()))?;
    let figs = figures::pareto(&a.out, &pareto_sets(rows))?;
    let md = render(&r, &figs)?;
    let path = a.out.join("report.md");
    std::fs::write(&path, &md).with_context(|| format!("cannot write {}", path.display()))?;
    println!("{}", goal_lines(&md));
    println!(
        "Results: {}  Report: {}  Figure: {}/pareto.png, .svg",
        a.out.join("results.json").display(),
        path.display(),
        a.out.display()
    );
    Ok(())
}

/// The report's goal section, for the terminal.
fn goal_lines(md: &str) -> String {
    md.lines()
        .skip_while(|l| !l.starts_with("## The pre-registered goal"))
        .take_while(|l| !l.starts_with("## ") || l.starts_with("## The pre-registered goal"))
        .collect::<Vec<_>>()
        .join("\n")
}

/// The figure's point sets: every controller on every plant.
pub fn pareto_sets(rows: &[Row]) -> Vec<ParetoSet> {
    let mut out = Vec::new();
    for plant in analysis::plants(rows) {
        for (controller, kind, margin_sd, objective) in analysis::controllers(rows, &plant) {
            out.push(ParetoSet {
                points: rows
                    .iter()
                    .filter(|r| r.plant == plant && r.controller == controller)
                    .map(|r| (r.cpu_util_pct, r.cpu_util_range_pct, r.violations_per_day))
                    .collect(),
                plant: plant.clone(),
                default_oracle: controller == ORACLE || controller == ORACLE_RANGE,
                maximises: objective.map(|o| match o {
                    Objective::Ratio => ParetoFormula::Ratio,
                    Objective::Range => ParetoFormula::Range,
                }),
                controller,
                role: match kind {
                    Kind::Learner => ParetoRole::Learner,
                    Kind::Baseline => ParetoRole::Baseline,
                    Kind::Oracle => ParetoRole::Oracle,
                    Kind::OracleFuture => ParetoRole::OracleFuture,
                },
                margin_sd,
            });
        }
    }
    out
}

/// What the template is filled with, every number formatted.
#[derive(Serialize)]
struct View {
    provenance: String,
    settings: String,
    default_margin: String,
    goal_rule: String,
    /// The registered goal's table, then the secondary one.
    goal_tables: [GoalTable; 2],
    sentences: Vec<String>,
    verdicts: Vec<String>,
    /// H-residual in words (empty without residual-pid).
    h_residual: String,
    /// H-lagrangian's rows: plant, pairs, the two means, difference, SD, MDE, p, reading.
    lagrangian: Vec<[String; 9]>,
    /// Q-limit: what knowing the future adds, per plant and oracle, in words.
    q_limit: Vec<String>,
    plants: Vec<PlantView>,
    mde_formula: &'static str,
    figures: Vec<String>,
    figure_scale: String,
    runs: Vec<[String; 11]>,
    machines: Vec<[String; 10]>,
    machines_missing: String,
    command: String,
}

/// One plant's tables.
#[derive(Serialize)]
struct PlantView {
    name: String,
    means: Vec<[String; 8]>,
    against_pid: Vec<TableView>,
    against_oracles: Vec<OracleTable>,
    frontiers: Vec<FrontierTable>,
    /// The learners' violations by block of mission time (none without readable recordings).
    blocks: Option<BlocksTable>,
}

/// The learners' violations by block of mission time on one plant.
#[derive(Serialize)]
struct BlocksTable {
    block_h: String,
    /// The blocks' column heads (`0–4 h`, …).
    heads: Vec<String>,
    /// Controller, seeds read, each block's mean ± SD, the whole run's.
    rows: Vec<Vec<String>>,
    /// The runs whose recording could not be read.
    unread: Vec<String>,
}

/// One goal table: by which formula against which oracle, its rows.
#[derive(Serialize)]
struct GoalTable {
    title: String,
    cpu: &'static str,
    oracle: &'static str,
    /// The three bounds as the header gives them.
    bounds: [String; 3],
    rows: Vec<[String; 10]>,
}

/// One metric's table against the oracle that maximises it.
#[derive(Serialize)]
struct OracleTable {
    metric: &'static str,
    oracle: &'static str,
    rows: Vec<[String; 10]>,
}

/// One oracle's frontier on a plant.
#[derive(Serialize)]
struct FrontierTable {
    oracle: &'static str,
    formula: &'static str,
    /// Which of its margins are dominated, in words.
    order: String,
    rows: Vec<[String; 6]>,
}

/// One metric's table against PID.
#[derive(Serialize)]
struct TableView {
    metric: &'static str,
    rows: Vec<[String; 9]>,
}

/// `report.md` of the results `r` with `figures`.
pub fn render(r: &LearnersResults, figures: &[String]) -> anyhow::Result<String> {
    let view = View {
        provenance: r.provenance.line(),
        settings: settings(r),
        default_margin: fmt_num(default_margin_sd()),
        goal_rule: r.goal_rule.clone(),
        goal_tables: [
            goal_table("The registered goal", &r.goals, Objective::Range),
            goal_table(
                "Secondary (descriptive): the same clauses by CPU % (f/f_max)",
                &r.secondary_goals,
                Objective::Ratio,
            ),
        ],
        sentences: r.goals.iter().map(sentence).collect(),
        verdicts: r.verdicts.iter().map(verdict).collect(),
        h_residual: h_residual(&r.verdicts),
        lagrangian: r
            .paired
            .iter()
            .filter(|l| l.family == analysis::PLANTS_FAMILY)
            .map(|l| {
                let mut c = paired_cells(l);
                c[0].clone_from(&l.plant);
                c
            })
            .collect(),
        q_limit: q_limit(r),
        plants: analysis::plants(&r.runs)
            .into_iter()
            .map(|p| plant_view(r, &p))
            .collect(),
        mde_formula: crate::paired::MDE_FORMULA,
        figures: figures.to_vec(),
        figure_scale: figure_scale(&r.runs),
        runs: r
            .runs
            .iter()
            .filter(|x| x.kind == Kind::Learner)
            .map(run_cells)
            .collect(),
        machines: r.machines.iter().map(machine_cells).collect(),
        machines_missing: match r.runs_without_machine {
            0 => "Every learner run has a machine record.".to_owned(),
            n => format!(
                "{n} learner run(s) were recorded before run.json held the machine: no record."
            ),
        },
        command: r.provenance.command.join(" "),
    };
    crate::report::fill(TEMPLATE, &view)
}

/// The settings sentence.
fn settings(r: &LearnersResults) -> String {
    let list = |v: &[String]| v.join(", ");
    format!(
        "Plants {}; learners {}; seeds {}; {} h per run; plant procedure {}; the learners' \
         kernels {}; the oracles' frontiers at margins {} σ; {} rows in runs.csv.",
        list(&r.plants),
        list(&r.learners),
        list(&r.seeds.iter().map(u64::to_string).collect::<Vec<_>>()),
        fmt_num(r.hours),
        r.procedure,
        r.kernels,
        list(
            &r.oracle_margins_sd
                .iter()
                .map(|m| fmt_num(*m))
                .collect::<Vec<_>>()
        ),
        r.runs.len()
    )
}

/// The figure's scale in words (as each panel's caption says it).
fn figure_scale(rows: &[Row]) -> String {
    let sqrt: Vec<String> = analysis::plants(rows)
        .into_iter()
        .filter(|p| {
            rows.iter()
                .any(|r| r.plant == *p && r.violations_per_day > figures::SQRT_ABOVE_PER_DAY)
        })
        .collect();
    if sqrt.is_empty() {
        "Violations a day on a linear axis.".to_owned()
    } else {
        format!(
            "Violations a day on a square-root axis on {} (some seed above {} a day; the \
             caption says \"√ scale\"), linear elsewhere; a mean's cross is the mean of the \
             violations, not of their roots.",
            sqrt.join(", "),
            fmt_num(figures::SQRT_ABOVE_PER_DAY)
        )
    }
}

/// An interval as "mean [lo, hi]", "–" for none.
fn interval(i: Option<Interval>) -> String {
    i.map_or_else(
        || "–".to_owned(),
        |i| mean_ci_cell(Some(i.mean), Some(i.lo), Some(i.hi)),
    )
}

/// A clause's verdict with its value.
fn clause(c: analysis::Clause, what: &str) -> String {
    match (c.value, c.holds) {
        (Some(v), Some(true)) => format!("holds ({what} {v:+.2})"),
        (Some(v), Some(false)) => format!("fails ({what} {v:+.2})"),
        _ => "undecided (too few pairs)".to_owned(),
    }
}

/// A goal table by `formula` from its goals.
fn goal_table(title: &str, goals: &[Goal], formula: Objective) -> GoalTable {
    let (cpu, oracle) = match formula {
        Objective::Range => (CPU_RANGE.0, ORACLE_RANGE),
        Objective::Ratio => (CPU_RATIO.0, ORACLE),
    };
    GoalTable {
        title: title.to_owned(),
        cpu,
        oracle,
        bounds: [
            format!("+{}", fmt_num(analysis::GOAL_MAX_EXTRA_VIOLATIONS_DAY)),
            format!("+{}", fmt_num(analysis::GOAL_MIN_CPU_GAIN)),
            format!("{} × {oracle}", fmt_num(analysis::GOAL_MIN_ORACLE_FRACTION)),
        ],
        rows: goals.iter().map(goal_cells).collect(),
    }
}

fn goal_cells(g: &Goal) -> [String; 10] {
    let fraction = match (g.oracle_fraction.value, g.oracle_fraction.holds) {
        (Some(f), Some(true)) => format!("holds ({:.1} %)", 100.0 * f),
        (Some(f), _) => format!("fails ({:.1} %)", 100.0 * f),
        _ => format!("undecided (no {} run)", g.oracle),
    };
    [
        g.plant.clone(),
        g.learner.clone(),
        g.pairs_pid.to_string(),
        interval(g.violations_vs_pid),
        clause(g.violations, "upper"),
        interval(g.cpu_vs_pid),
        clause(g.cpu_gain, "lower"),
        format!("{} / {}", plain(g.cpu_mean), plain(g.oracle_cpu_mean)),
        fraction,
        if g.met { "**met**" } else { "not met" }.to_owned(),
    ]
}

/// How far a learner got, in one sentence.
fn sentence(g: &Goal) -> String {
    let held = [g.violations, g.cpu_gain, g.oracle_fraction]
        .iter()
        .filter(|c| c.holds == Some(true))
        .count();
    let v = match g.violations_vs_pid {
        Some(i) => format!(
            "{:+.2} violations a day against PID (95 % CI up to {:+.2})",
            i.mean, i.hi
        ),
        None => "violations against PID not judged (too few pairs)".to_owned(),
    };
    let c = match g.cpu_vs_pid {
        Some(i) => format!(
            "{:+.2} points of CPU % (range) (95 % CI from {:+.2})",
            i.mean, i.lo
        ),
        None => "CPU against PID not judged".to_owned(),
    };
    let o = g.oracle_fraction.value.map_or_else(
        || "no oracle to compare with".to_owned(),
        |f| format!("{:.1} % of {}'s mean CPU % (range)", 100.0 * f, g.oracle),
    );
    format!(
        "{} on {}: {v}, {c}, {o}; {held} of 3 clauses hold, the goal is {}.",
        g.learner,
        g.plant,
        if g.met { "met" } else { "not met" }
    )
}

/// A learner's verdict over its plants.
fn verdict(v: &Verdict) -> String {
    let on = |p: &[String]| {
        if p.is_empty() {
            "none".to_owned()
        } else {
            p.join(", ")
        }
    };
    format!(
        "{}: the goal is {} (met on {} of {}: {}).",
        v.learner,
        if v.met {
            "met on every plant"
        } else {
            "not met"
        },
        v.met_on.len(),
        v.plants.len(),
        on(&v.met_on)
    )
}

/// H-residual in words: whether `residual-pid` meets the goal on every plant.
fn h_residual(verdicts: &[Verdict]) -> String {
    match verdicts.iter().find(|v| v.learner == "residual-pid") {
        None => "No residual-pid runs: H-residual is not judged here.".to_owned(),
        Some(v) => format!(
            "H-residual (residual-pid meets the goal on both plants): {} on {} plant(s) judged ({}), met on {}.",
            if v.met && v.plants.len() >= 2 {
                "holds"
            } else if v.met {
                "holds so far"
            } else {
                "does not hold"
            },
            v.plants.len(),
            v.plants.join(", "),
            if v.met_on.is_empty() {
                "none".to_owned()
            } else {
                v.met_on.join(", ")
            }
        ),
    }
}

/// Q-limit in words: what knowing the future adds, per plant, for each oracle by the formula
/// it maximises.
fn q_limit(r: &LearnersResults) -> Vec<String> {
    let pairs = [
        (ORACLE, "oracle-future", CPU_RATIO.0),
        (ORACLE_RANGE, "oracle-future-range", CPU_RANGE.0),
    ];
    r.paired
        .iter()
        .filter(|l| {
            pairs
                .iter()
                .any(|(o, f, m)| l.reference == *o && l.controller == *f && l.metric == *m)
        })
        .map(|l| {
            format!(
                "{}: {} − {} {} points of {} over {} seeds: {}.",
                l.plant,
                l.controller,
                l.reference,
                mean_ci_cell(l.mean_diff, l.ci_lo, l.ci_hi),
                l.metric,
                l.pairs,
                l.reading
            )
        })
        .collect()
}

/// A mean ± SD over `n` runs (the mean alone for one).
fn pm(m: MeanStd, n: usize) -> String {
    if n < 2 {
        format!("{:.2}", m.mean)
    } else {
        format!("{:.2} ± {:.2}", m.mean, m.std)
    }
}

fn means_cells(m: &Means) -> [String; 8] {
    [
        m.controller.clone(),
        m.runs.to_string(),
        pm(m.violations_per_day, m.runs),
        pm(m.episodes, m.runs),
        pm(m.episode_steps, m.runs),
        pm(m.cpu_util_pct, m.runs),
        m.cpu_util_range_pct
            .map_or_else(|| "–".to_owned(), |x| pm(x, m.runs)),
        m.wall_s
            .map_or_else(|| "–".to_owned(), |w| format!("{w:.0}")),
    ]
}

/// A paired line's common cells: controller, pairs, the two means, difference, SD, MDE, p,
/// reading.
fn paired_cells(l: &PairedLine) -> [String; 9] {
    [
        l.controller.clone(),
        l.pairs.to_string(),
        plain(l.controller_mean),
        plain(l.reference_mean),
        mean_ci_cell(l.mean_diff, l.ci_lo, l.ci_hi),
        plain(l.sd_diff),
        plain(l.mde),
        p_holm(l.t_p, l.t_p_holm),
        l.reading.clone(),
    ]
}

fn oracle_cells(l: &PairedLine) -> [String; 10] {
    let [a, b, c, d, e, f, g, h, i] = paired_cells(l);
    let ratio = match (l.ratio_mean, l.ratio_ci_lo, l.ratio_ci_hi) {
        (Some(m), Some(lo), Some(hi)) => format!("{m:.3} [{lo:.3}, {hi:.3}]"),
        (Some(m), ..) => format!("{m:.3}"),
        _ => "–".to_owned(),
    };
    [a, b, c, d, e, f, g, h, i, ratio]
}

/// One plant's tables.
fn plant_view(r: &LearnersResults, plant: &str) -> PlantView {
    let lines = |reference: &str, metric: &str| -> Vec<&PairedLine> {
        r.paired
            .iter()
            .filter(|l| l.plant == plant && l.reference == reference && l.metric == metric)
            .collect()
    };
    PlantView {
        name: plant.to_owned(),
        means: r
            .means
            .iter()
            .filter(|m| m.plant == plant)
            .map(means_cells)
            .collect(),
        against_pid: AGAINST_PID
            .iter()
            .map(|m| TableView {
                metric: m.0,
                rows: lines(PID, m.0).into_iter().map(paired_cells).collect(),
            })
            .collect(),
        against_oracles: [(CPU_RANGE.0, ORACLE_RANGE), (CPU_RATIO.0, ORACLE)]
            .into_iter()
            .map(|(metric, oracle)| OracleTable {
                metric,
                oracle,
                rows: lines(oracle, metric)
                    .into_iter()
                    .map(oracle_cells)
                    .collect(),
            })
            .filter(|t| !t.rows.is_empty())
            .collect(),
        frontiers: [
            (Objective::Ratio, ORACLE, CPU_RATIO.0),
            (Objective::Range, ORACLE_RANGE, CPU_RANGE.0),
        ]
        .into_iter()
        .map(|(objective, oracle, formula)| {
            let points: Vec<FrontierPoint> = r
                .frontier
                .iter()
                .filter(|f| f.plant == plant && f.objective == objective)
                .cloned()
                .collect();
            FrontierTable {
                oracle,
                formula,
                order: frontier_order(&points),
                rows: points.iter().map(|f| frontier_cells(&points, f)).collect(),
            }
        })
        .filter(|t| !t.rows.is_empty())
        .collect(),
        blocks: blocks_table(r, plant),
    }
}

/// The learners' violations by block on `plant`: a row per learner with a recording read.
fn blocks_table(r: &LearnersResults, plant: &str) -> Option<BlocksTable> {
    let of_plant: Vec<&timing::Blocks> = r
        .violation_blocks
        .iter()
        .filter(|b| b.plant == plant)
        .collect();
    let n = of_plant.iter().map(|b| b.per_block.len()).max()?;
    let block_h = of_plant.first()?.block_h;
    if n == 0 {
        return None;
    }
    let heads = (0..n)
        .map(|i| {
            format!(
                "{}–{} h",
                fmt_num(i as f64 * block_h),
                fmt_num(((i + 1) as f64 * block_h).min(r.hours))
            )
        })
        .collect();
    let rows = of_plant
        .iter()
        .filter(|b| !b.seeds.is_empty())
        .map(|b| {
            let k = b.seeds.len();
            let mut row = vec![b.controller.clone(), k.to_string()];
            row.extend(b.per_block.iter().map(|m| pm(*m, k)));
            row.push(format!(
                "{:.1}",
                b.per_block.iter().map(|m| m.mean).sum::<f64>()
            ));
            row
        })
        .collect();
    let unread = of_plant
        .iter()
        .flat_map(|b| {
            b.unread
                .iter()
                .map(move |u| format!("{} {u}", b.controller))
        })
        .collect();
    Some(BlocksTable {
        block_h: fmt_num(block_h),
        heads,
        rows,
        unread,
    })
}

/// A frontier point's row: controller, margin, both CPU formulas, violations a day, and the
/// margin that dominates it.
fn frontier_cells(points: &[FrontierPoint], f: &FrontierPoint) -> [String; 6] {
    [
        f.controller.clone(),
        fmt_num(f.margin_sd),
        format!("{:.2}", f.cpu_util_pct),
        plain(f.cpu_util_range_pct),
        format!("{:.2}", f.violations_per_day),
        analysis::dominated_by(points, f).map_or_else(|| "–".to_owned(), |q| q.controller.clone()),
    ]
}

/// Which margins of a plant's frontier another margin dominates, in words.
fn frontier_order(frontier: &[FrontierPoint]) -> String {
    let dominated: Vec<String> = frontier
        .iter()
        .filter(|f| analysis::dominated_by(frontier, f).is_some())
        .map(|f| format!("{}σ", fmt_num(f.margin_sd)))
        .collect();
    if dominated.is_empty() {
        "No margin is dominated by another here.".to_owned()
    } else {
        format!(
            "Dominated here (another margin has at least its mean CPU % by the formula the \
             oracle maximises and at most its violations a day, one of them strictly): {}.",
            dominated.join(", ")
        )
    }
}

fn run_cells(x: &Row) -> [String; 11] {
    [
        x.plant.clone(),
        x.controller.clone(),
        x.seed.to_string(),
        x.violations.to_string(),
        format!("{:.2}", x.violations_per_day),
        x.episodes.to_string(),
        format!("{:.1}", x.episode_steps),
        format!("{:.2}", x.cpu_util_pct),
        plain(x.cpu_util_range_pct),
        x.wall_s
            .map_or_else(|| "–".to_owned(), |w| format!("{w:.0}")),
        x.run_dir
            .as_deref()
            .and_then(|d| Path::new(d).file_name())
            .map_or_else(|| "–".to_owned(), |n| format!("`{}`", n.to_string_lossy())),
    ]
}

fn machine_cells(m: &MachineCount) -> [String; 10] {
    let yes = |b: bool| if b { "yes" } else { "no" }.to_owned();
    let or_dash = |s: &str| {
        if s.is_empty() {
            "–".to_owned()
        } else {
            s.to_owned()
        }
    };
    let x = &m.machine;
    [
        or_dash(&x.cpu_model),
        yes(x.avx2),
        yes(x.fma),
        yes(x.avx512f),
        or_dash(&x.kernels),
        or_dash(&x.products),
        yes(x.avx512_loops),
        x.aten_cpu_capability
            .clone()
            .unwrap_or_else(|| "–".to_owned()),
        x.mkl_cbwr.clone().unwrap_or_else(|| "–".to_owned()),
        m.runs.to_string(),
    ]
}
