//! `astrea sweep report`: whatever has finished, as the paired analysis per cell (a cell is a
//! point without its seed): per metric the per-seed differences agentic − baseline, their mean
//! with a 95 % confidence interval, a paired t-test and an exact sign-flip test, with Holm's
//! correction across every test of the report. Files: `points.csv` (one row per point whose two
//! runs finished), `cells.csv` (one row per cell and metric), `report.md`, and the figures:
//! per group of cells that differ only in window and latency, a heat map of the mean paired
//! difference over window × latency (with the CI in each cell) for violations and for episode
//! length, and each metric's paired difference against the window, one line per latency model.
//! For each group and latency model the report also applies the crossover rule of the map's
//! pre-registration (`docs/preregistration-crossover.md`) to violations ([`crossover`]).

use std::collections::{BTreeMap, BTreeSet};
use std::fmt::Write as _;
use std::path::Path;

use anyhow::Context;
use serde::Serialize;
use serde::ser::{SerializeStruct, Serializer};

use super::{Point, Sweep};
use crate::collect::{self, RunRow};
use crate::figures::CellDiff;
use crate::paired_table::{Pair, PairedRow, PairedStat, p_text, paired_stats, paper_column, plain};
use crate::spec::fmt_num;

/// A metric of the analysis: name, file-name stem, value in a run.
pub type Metric = (&'static str, &'static str, fn(&RunRow) -> Option<f64>);

/// The metrics of the analysis.
pub const METRICS: [Metric; 4] = [
    ("violations", "violations", |r| Some(r.violations as f64)),
    ("episode steps", "episode_steps", |r| Some(r.episode_steps)),
    ("CPU % (f/f_max)", "cpu", |r| Some(r.cpu_util_pct)),
    ("CPU % (range)", "cpu_range", |r| r.cpu_util_range_pct),
];

/// One point whose two runs finished (a row of `points.csv`).
#[derive(Debug, Clone, Serialize)]
#[expect(missing_docs)]
pub struct PointRow {
    pub scenario: String,
    pub supervisor: String,
    /// α semantics.
    pub alpha_semantics: String,
    /// Procedure (`v1` or its options).
    pub procedure: String,
    pub hours: f64,
    /// Window, minutes.
    pub window_min: f64,
    /// Latency model.
    pub latency: String,
    pub seed: u64,
    pub baseline_violations: u64,
    pub agentic_violations: u64,
    /// Baseline mean episode steps.
    pub baseline_episode_steps: f64,
    /// Agentic mean episode steps.
    pub agentic_episode_steps: f64,
    /// Baseline CPU % (f/f_max).
    pub baseline_cpu_util_pct: f64,
    /// Agentic CPU % (f/f_max).
    pub agentic_cpu_util_pct: f64,
    pub baseline_cpu_util_range_pct: Option<f64>,
    pub agentic_cpu_util_range_pct: Option<f64>,
    /// Whether the two runs are the same step for step.
    pub identical: bool,
    /// The lever the agentic arm's supervisor moves (`alpha`, the paper's, or another).
    pub lever: String,
    /// Both arms' learner (`sac`, the paper's, or another).
    pub learner: String,
}

/// One cell and metric (a row of `cells.csv`): its paired statistics and where the cell lies
/// on the map.
#[derive(Debug, Clone, PartialEq)]
pub struct CellRow {
    /// Window, minutes.
    pub window_min: f64,
    /// Latency model.
    pub latency: String,
    /// Pairs identical step for step, counted out of `stat`.
    pub identical: usize,
    /// The statistics of the cell's pairs; their `duration` is the cell.
    pub stat: PairedStat,
}

impl CellRow {
    /// The cell (every axis but the seed).
    pub fn cell(&self) -> &str {
        &self.stat.duration
    }

    /// The cell's paired difference, as the sweep's figures draw it.
    fn diff(&self) -> CellDiff<'_> {
        CellDiff {
            metric: &self.stat.metric,
            window_min: self.window_min,
            latency: &self.latency,
            pairs: self.stat.pairs,
            mean: self.stat.mean,
            lo: self.stat.ci_lo,
            hi: self.stat.ci_hi,
        }
    }
}

/// `cells.csv`'s columns: the cell and where it lies, then the statistics (the mean named
/// `mean_diff`, no baseline mean). The csv writer cannot flatten `stat` into the row, so the
/// columns are listed here, once.
impl Serialize for CellRow {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        let st = &self.stat;
        let mut row = serializer.serialize_struct("CellRow", 21)?;
        row.serialize_field("cell", &st.duration)?;
        row.serialize_field("window_min", &self.window_min)?;
        row.serialize_field("latency", &self.latency)?;
        row.serialize_field("metric", &st.metric)?;
        row.serialize_field("pairs", &st.pairs)?;
        row.serialize_field("identical", &self.identical)?;
        row.serialize_field("mean_diff", &st.mean)?;
        row.serialize_field("ci_lo", &st.ci_lo)?;
        row.serialize_field("ci_hi", &st.ci_hi)?;
        row.serialize_field("sd_diff", &st.sd_diff)?;
        row.serialize_field("mde", &st.mde)?;
        row.serialize_field("arms_r", &st.arms_r)?;
        row.serialize_field("paper_effect", &st.paper_effect)?;
        row.serialize_field("paper_effect_vs_ci", &st.paper_effect_vs_ci)?;
        row.serialize_field("paper_effect_scaled", &st.paper_effect_scaled)?;
        row.serialize_field("paper_effect_scaled_vs_ci", &st.paper_effect_scaled_vs_ci)?;
        row.serialize_field("t_p", &st.t_p)?;
        row.serialize_field("t_p_holm", &st.t_p_holm)?;
        row.serialize_field("sign_flip_p", &st.sign_flip_p)?;
        row.serialize_field("sign_flip_p_holm", &st.sign_flip_p_holm)?;
        row.serialize_field("reading", &st.reading)?;
        row.end()
    }
}

fn identical(a: &Path, b: &Path) -> bool {
    let read = |d: &Path| std::fs::read_to_string(d.join(run_record::EPISODES_CSV)).ok();
    matches!((read(a), read(b)), (Some(x), Some(y)) if x == y && !x.is_empty())
}

/// A point whose two runs finished.
#[derive(Debug, Clone, PartialEq)]
#[expect(missing_docs)]
pub struct FinishedPoint<'a> {
    pub point: &'a Point,
    /// Its baseline run's summary.
    pub baseline: RunRow,
    /// Its agentic run's summary.
    pub agentic: RunRow,
    /// Whether the two runs are the same step for step (the supervisor never changed α):
    /// such a pair is counted out of the statistics.
    pub identical: bool,
}

/// The points of `sweep` whose two runs finished, in the order of the expansion.
fn finished_points(sweep: &Sweep) -> anyhow::Result<Vec<FinishedPoint<'_>>> {
    let mut done = Vec::new();
    for point in &sweep.points {
        let (b, g) = (&sweep.runs[point.baseline], &sweep.runs[point.agentic]);
        if crate::exec::finished(b) && crate::exec::finished(g) {
            done.push(FinishedPoint {
                point,
                baseline: collect::run_row(b)?,
                agentic: collect::run_row(g)?,
                identical: identical(&b.dir, &g.dir),
            });
        }
    }
    Ok(done)
}

/// The cells' statistics (Holm over all of them), from the finished points.
pub fn cells(points: &[FinishedPoint<'_>]) -> Vec<CellRow> {
    let mut by_cell: BTreeMap<String, Vec<&FinishedPoint<'_>>> = BTreeMap::new();
    for p in points {
        by_cell.entry(p.point.cell()).or_default().push(p);
    }
    // Per cell and metric the per-seed differences, then the reports' own statistics (Holm
    // across every row of the report).
    let mut kept = Vec::new();
    let mut diffs: Vec<PairedRow<'_>> = Vec::new();
    for (cell, ps) in &by_cell {
        let point = ps[0].point;
        for (metric, _, value) in METRICS {
            let pairs: Vec<Pair> = ps
                .iter()
                .filter(|p| !p.identical)
                .filter_map(|p| {
                    Some(Pair {
                        seed: p.point.seed,
                        a: value(&p.agentic)?,
                        b: value(&p.baseline)?,
                    })
                })
                .collect();
            if pairs.is_empty() && ps.iter().all(|p| value(&p.baseline).is_none()) {
                continue;
            }
            kept.push(ps);
            diffs.push(PairedRow {
                metric,
                duration: cell.as_str(),
                pairs,
                paper: crate::report::paper_figure(
                    point.scenario.name(),
                    point.window_min,
                    point.hours,
                    crate::spec::papers_controller(point.lever, point.learner),
                    (metric, &format!("{} h", fmt_num(point.hours))),
                ),
            });
        }
    }
    paired_stats(&diffs)
        .into_iter()
        .zip(kept)
        .map(|(stat, ps)| CellRow {
            window_min: ps[0].point.window_min,
            latency: ps[0].point.latency.to_string(),
            identical: ps.iter().filter(|p| p.identical).count(),
            stat,
        })
        .collect()
}

/// The group of a cell: every axis but window and latency (one heat map each); the lever and
/// the learner are named when they are not the paper's (α, `sac`), as in [`Point::cell`].
pub fn group_of(p: &Point) -> String {
    format!(
        "{} · {}{} · {} · {} · {} h",
        p.scenario.name(),
        p.supervisor.name(),
        crate::spec::beyond_the_paper(p.lever, p.learner, " · "),
        p.alpha_semantics,
        if p.procedure.is_v1() {
            "v1".to_owned()
        } else {
            p.procedure.describe()
        },
        fmt_num(p.hours)
    )
}

impl PointRow {
    /// The row of a finished point.
    fn of(done: &FinishedPoint<'_>) -> Self {
        let (p, b, g) = (done.point, &done.baseline, &done.agentic);
        PointRow {
            scenario: p.scenario.name().to_owned(),
            supervisor: p.supervisor.name().to_owned(),
            alpha_semantics: p.alpha_semantics.to_string(),
            procedure: if p.procedure.is_v1() {
                "v1".to_owned()
            } else {
                p.procedure.describe()
            },
            hours: p.hours,
            window_min: p.window_min,
            latency: p.latency.to_string(),
            seed: p.seed,
            baseline_violations: b.violations,
            agentic_violations: g.violations,
            baseline_episode_steps: b.episode_steps,
            agentic_episode_steps: g.episode_steps,
            baseline_cpu_util_pct: b.cpu_util_pct,
            agentic_cpu_util_pct: g.cpu_util_pct,
            baseline_cpu_util_range_pct: b.cpu_util_range_pct,
            agentic_cpu_util_range_pct: g.cpu_util_range_pct,
            identical: done.identical,
            lever: p.lever.to_string(),
            learner: p.learner.to_string(),
        }
    }
}

/// Writes the report of `sweep` into `out`.
pub fn write(sweep: &Sweep, out: &Path) -> anyhow::Result<()> {
    crate::exec::create_out(out)?;
    let done = finished_points(sweep)?;
    let point_rows: Vec<PointRow> = done.iter().map(PointRow::of).collect();
    collect::write_rows(&out.join("points.csv"), &point_rows)?;
    let cell_rows = cells(&done);
    collect::write_rows(&out.join("cells.csv"), &cell_rows)?;
    let figures = draw_figures(out, &done, &cell_rows)?;
    let md = render(
        sweep,
        &done,
        &cell_rows,
        &figures,
        Some(&collect::Provenance::now()),
    );
    let path = out.join("report.md");
    std::fs::write(&path, &md).with_context(|| format!("cannot write {}", path.display()))?;
    let cells: BTreeSet<&str> = cell_rows.iter().map(CellRow::cell).collect();
    println!(
        "{} of {} points finished; {} cells. Report: {}",
        done.len(),
        sweep.points.len(),
        cells.len(),
        path.display()
    );
    Ok(())
}

/// Draws the figures of each group of cells (in the order the groups first appear among the
/// finished points) into `out`; returns their names.
fn draw_figures(
    out: &Path,
    done: &[FinishedPoint<'_>],
    cell_rows: &[CellRow],
) -> anyhow::Result<Vec<String>> {
    let mut groups: Vec<String> = Vec::new();
    for d in done {
        let g = group_of(d.point);
        if !groups.contains(&g) {
            groups.push(g);
        }
    }
    let metrics = METRICS.map(|(name, stem, _)| (name, stem));
    let mut figures = Vec::new();
    for (k, g) in groups.iter().enumerate() {
        let mine: Vec<CellDiff<'_>> = cell_rows
            .iter()
            .filter(|c| {
                done.iter()
                    .any(|d| group_of(d.point) == *g && d.point.cell() == c.cell())
            })
            .map(CellRow::diff)
            .collect();
        figures.extend(crate::figures::sweep_figures(out, k, g, &mine, &metrics)?);
    }
    Ok(figures)
}

/// What the violations of one latency model's cells, ordered by window, show.
#[derive(Debug, Clone, PartialEq)]
pub enum Crossover {
    /// Harm (CI entirely above 0) up to window `harm`, help (CI entirely below 0) from window
    /// `help` on: the crossover lies between them.
    Found {
        /// The last harmful window before `help`, minutes.
        harm: f64,
        /// The first helpful window after a harmful one, minutes.
        help: f64,
    },
    /// The other way round: help at a shorter window, harm at a longer one.
    Reversed {
        /// The last helpful window before `harm`, minutes.
        help: f64,
        /// The first harmful window after a helpful one, minutes.
        harm: f64,
    },
    /// No crossover detected, but the mean difference changes sign between these windows
    /// (with CIs that include 0 on at least one side).
    SignChangeOnly(Vec<(f64, f64)>),
    /// No crossover detected and no change of sign.
    None,
}

/// One cell's paired difference in violations: its window, mean and 95 % CI.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WindowCell {
    /// Window, minutes.
    pub window: f64,
    /// Mean difference agentic − baseline.
    pub mean: Option<f64>,
    /// CI low.
    pub lo: Option<f64>,
    /// CI high.
    pub hi: Option<f64>,
}

impl WindowCell {
    fn harmful(&self) -> bool {
        self.lo.is_some_and(|lo| lo > 0.0)
    }

    fn helpful(&self) -> bool {
        self.hi.is_some_and(|hi| hi < 0.0)
    }
}

/// The pre-registered rule on one latency model's cells: a crossover only where a window's CI
/// is entirely above 0 and a longer window's entirely below 0 (or the reverse); else the
/// windows between which the mean changes sign, if any.
pub fn crossover(cells: &[WindowCell]) -> Crossover {
    let mut c: Vec<WindowCell> = cells.to_vec();
    c.sort_by(|a, b| a.window.total_cmp(&b.window));
    let first_after = |first: fn(&WindowCell) -> bool, then: fn(&WindowCell) -> bool| {
        let j = (0..c.len()).find(|&j| then(&c[j]) && c[..j].iter().any(first))?;
        let i = (0..j).rev().find(|&i| first(&c[i]))?;
        Some((c[i].window, c[j].window))
    };
    if let Some((harm, help)) = first_after(WindowCell::harmful, WindowCell::helpful) {
        return Crossover::Found { harm, help };
    }
    if let Some((help, harm)) = first_after(WindowCell::helpful, WindowCell::harmful) {
        return Crossover::Reversed { help, harm };
    }
    // A mean of exactly 0 has no sign: a change of sign is looked for across it.
    let means: Vec<(f64, f64)> = c
        .iter()
        .filter_map(|x| Some((x.window, x.mean?)))
        .filter(|m| m.1 != 0.0)
        .collect();
    let changes: Vec<(f64, f64)> = means
        .windows(2)
        .filter(|w| w[0].1 * w[1].1 < 0.0)
        .map(|w| (w[0].0, w[1].0))
        .collect();
    if changes.is_empty() {
        Crossover::None
    } else {
        Crossover::SignChangeOnly(changes)
    }
}

/// One line of the crossover section for a latency model's cells: the rule's verdict, then
/// each window's mean difference in violations with its 95 % CI.
fn crossover_line(result: &Crossover, pairs: usize, cells: &[WindowCell]) -> String {
    let min = |w: f64| format!("{} min", fmt_num(w));
    let mut sorted = cells.to_vec();
    sorted.sort_by(|a, b| a.window.total_cmp(&b.window));
    let each: Vec<String> = sorted
        .iter()
        .map(|c| match (c.mean, c.lo, c.hi) {
            (Some(m), Some(lo), Some(hi)) => {
                format!("{}: {m:+.1} [{lo:+.1}, {hi:+.1}]", min(c.window))
            }
            (Some(m), ..) => format!("{}: {m:+.1}", min(c.window)),
            _ => format!("{}: –", min(c.window)),
        })
        .collect();
    let verdict = match result {
        Crossover::Found { harm, help } => format!(
            "crossover between {} (more violations than the baseline) and {} (fewer)",
            min(*harm),
            min(*help)
        ),
        Crossover::Reversed { help, harm } => format!(
            "no crossover detected at n = {pairs} in the hypothesised direction; reversed: fewer \
             violations than the baseline at {}, more at {}",
            min(*help),
            min(*harm)
        ),
        Crossover::SignChangeOnly(changes) => format!(
            "no crossover detected at n = {pairs}; the mean difference changes sign between {}, \
             with confidence intervals that include 0",
            changes
                .iter()
                .map(|(a, b)| format!("{} and {}", min(*a), min(*b)))
                .collect::<Vec<_>>()
                .join(", ")
        ),
        Crossover::None => {
            format!("no crossover detected at n = {pairs}; the mean difference keeps one sign")
        }
    };
    format!("{verdict} ({})", each.join("; "))
}

fn opt(x: Option<f64>, digits: usize) -> String {
    x.map_or_else(|| "–".to_owned(), |v| format!("{v:+.digits$}"))
}

/// `report.md`.
pub fn render(
    sweep: &Sweep,
    done: &[FinishedPoint<'_>],
    cells: &[CellRow],
    figures: &[String],
    provenance: Option<&collect::Provenance>,
) -> String {
    let mut s = String::new();
    intro(&mut s, sweep, done.len(), cells, provenance);
    cell_table(&mut s, cells);
    crossover_section(&mut s, done, cells);
    if !figures.is_empty() {
        let _ = writeln!(s, "\n## Figures\n");
        crate::report::figure_links(&mut s, figures);
    }
    s
}

/// The report's title and its two opening paragraphs: what was finished and how each cell is
/// analysed.
fn intro(
    s: &mut String,
    sweep: &Sweep,
    finished: usize,
    cells: &[CellRow],
    provenance: Option<&collect::Provenance>,
) {
    let _ = writeln!(
        s,
        "# Sweep {}\n\n{}{finished} of {} points finished (a point is one seed of one cell; its \
         baseline and agentic runs share the seed). Per cell and metric: the differences \
         agentic − baseline over the seeds, their mean with a 95 % confidence interval, a \
         paired t-test and an exact sign-flip test (– with fewer than two pairs or no \
         variance). Pairs identical step for step (the supervisor never changed α) are counted \
         out. Violations and episode length are nearly one measurement.\n",
        sweep.spec.name,
        provenance.map_or_else(String::new, |p| format!("{}\n\n", p.line())),
        sweep.points.len(),
    );
    let tests = cells.iter().filter(|c| c.stat.t_p.is_some()).count();
    let _ = writeln!(
        s,
        "MDE: the minimum detectable effect, the true mean difference the cell's n and SD of the \
         differences would detect with 80 % power at two-sided 5 %, {}. r: the correlation of \
         the baseline and agentic values over the pairs (near 0, pairing narrows the interval \
         little). Holm's correction runs across the {tests} paired t-tests of this report (every \
         cell × metric), and separately across its sign-flip tests. {} Reading: \"no difference \
         detected\" when the CI holds 0.\n",
        crate::paired::MDE_FORMULA,
        if with_paper(cells) {
            "Paper's effect (own · scaled to the cell's baseline), excluded or inside the CI, \
             where the cell is one of the paper's experiments (its scenario, window and 24 h)."
        } else {
            "No cell is one of the paper's experiments (its scenario and window over 24 h): no \
             paper effect to set beside them."
        }
    );
}

/// Whether a cell is one of the paper's experiments: then the table has the paper's effect.
fn with_paper(cells: &[CellRow]) -> bool {
    cells.iter().any(|c| c.stat.paper_effect.is_some())
}

/// The table of every cell and metric.
fn cell_table(s: &mut String, cells: &[CellRow]) {
    let with_paper = with_paper(cells);
    let _ = writeln!(
        s,
        "| cell | metric | pairs (identical) | mean agentic − baseline [95 % CI] | SD | MDE (80 %) | r |{} paired t p (Holm) | sign-flip p (Holm) | reading |\n|---|---|---|---|---|---|---|{}---|---|---|",
        if with_paper {
            " paper's effect (own · scaled) |"
        } else {
            ""
        },
        if with_paper { "---|" } else { "" }
    );
    for c in cells {
        let st = &c.stat;
        let paper = paper_column(st, with_paper);
        let _ = writeln!(
            s,
            "| {} | {} | {} ({}) | {} [{}, {}] | {} | {} | {} |{paper} {} ({}) | {} ({}) | {} |",
            c.cell(),
            st.metric,
            st.pairs,
            c.identical,
            opt(st.mean, 2),
            opt(st.ci_lo, 2),
            opt(st.ci_hi, 2),
            plain(st.sd_diff),
            plain(st.mde),
            plain(st.arms_r),
            p_text(st.t_p),
            p_text(st.t_p_holm),
            p_text(st.sign_flip_p),
            p_text(st.sign_flip_p_holm),
            st.reading
        );
    }
}

/// The crossover rule applied to each group's violations, per latency model.
fn crossover_section(s: &mut String, done: &[FinishedPoint<'_>], cells: &[CellRow]) {
    let mut groups: BTreeMap<(String, String), Vec<&CellRow>> = BTreeMap::new();
    for c in cells.iter().filter(|c| c.stat.metric == METRICS[0].0) {
        if let Some(d) = done.iter().find(|d| d.point.cell() == c.cell()) {
            groups
                .entry((group_of(d.point), c.latency.clone()))
                .or_default()
                .push(c);
        }
    }
    if groups.is_empty() {
        return;
    }
    let _ = writeln!(
        s,
        "\n## Crossover\n\nThe pre-registered rule (docs/preregistration-crossover.md), on \
         violations: a crossover only where one window's 95 % CI of agentic − baseline is \
         entirely above 0 and a longer window's entirely below 0.\n"
    );
    for ((group, latency), cs) in &groups {
        let points: Vec<WindowCell> = cs
            .iter()
            .map(|c| WindowCell {
                window: c.window_min,
                mean: c.stat.mean,
                lo: c.stat.ci_lo,
                hi: c.stat.ci_hi,
            })
            .collect();
        let pairs = cs.iter().map(|c| c.stat.pairs).min().unwrap_or(0);
        let line = crossover_line(&crossover(&points), pairs, &points);
        let _ = writeln!(s, "- {group}, latency {latency}: {line}.");
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::spec::{Arm, ExpScenario, PlantProcedure, SupervisorKind};
    use child_args::{AlphaSemantics, LatencyModel, Learner, Lever};

    /// A point of the paper's ground experiment (60 min, 24 h) with this lever and learner.
    fn point(lever: Lever, learner: Learner) -> Point {
        Point {
            scenario: ExpScenario::Ground,
            supervisor: SupervisorKind::Rules,
            lever,
            learner,
            alpha_semantics: AlphaSemantics::Freeze,
            procedure: PlantProcedure::default(),
            hours: 24.0,
            window_min: 60.0,
            latency: LatencyModel::Paper,
            seed: 0,
            baseline: 0,
            agentic: 1,
        }
    }

    #[test]
    fn cells_of_another_lever_or_learner_are_another_group() {
        let paper = group_of(&point(Lever::Alpha, Learner::Sac));
        let weight = group_of(&point(Lever::SafetyWeight, Learner::Sac));
        let learner = group_of(&point(Lever::Alpha, Learner::ResidualPid));
        assert_eq!(paper, "ground · rules · freeze · v1 · 24 h");
        assert_eq!(
            weight,
            "ground · rules · safety-weight · freeze · v1 · 24 h"
        );
        assert_eq!(
            learner,
            "ground · rules · residual-pid · freeze · v1 · 24 h"
        );
    }

    /// A finished point of `p` whose agentic run has `fewer` violations fewer than its baseline.
    fn finished(p: &Point, fewer: u64) -> FinishedPoint<'_> {
        let row = |arm, violations| RunRow {
            arm,
            rep: 0,
            seed: p.seed,
            violations,
            episodes: 10,
            episode_steps: 100.0,
            cpu_util_pct: 50.0,
            cpu_util_range_pct: Some(40.0),
            violations_4h: violations / 6,
            episode_steps_4h: 100.0,
            cpu_util_pct_4h: 50.0,
            cpu_util_range_pct_4h: Some(40.0),
            alpha_accepted: 1,
            alpha_rejected: 0,
            steps: 86_400,
            wall_s: 1.0,
            run_dir: String::new(),
        };
        FinishedPoint {
            point: p,
            baseline: row(Arm::Baseline, 200),
            agentic: row(Arm::Agentic, 200 - fewer),
            identical: false,
        }
    }

    /// The cells' rows carry the paper's figures for α on plain SAC only: another lever or
    /// learner is not the controller the paper measured.
    #[test]
    fn only_the_papers_lever_and_learner_have_the_papers_figures() {
        for (lever, learner, papers) in [
            (Lever::Alpha, Learner::Sac, true),
            (Lever::SafetyWeight, Learner::Sac, false),
            (Lever::Alpha, Learner::ResidualPid, false),
        ] {
            let points: Vec<Point> = (0..3)
                .map(|seed| Point {
                    seed,
                    ..point(lever, learner)
                })
                .collect();
            let done: Vec<FinishedPoint<'_>> = points
                .iter()
                .zip([5, 9, 14])
                .map(|(p, d)| finished(p, d))
                .collect();
            let rows = cells(&done);
            let violations = rows
                .iter()
                .find(|r| r.stat.metric == "violations")
                .expect("a violations row");
            assert!((violations.stat.mean.unwrap() + 28.0 / 3.0).abs() < 1e-9);
            assert_eq!(
                violations.stat.paper_effect.is_some(),
                papers,
                "{lever} on {learner}: {:?}",
                violations.stat
            );
        }
    }

    /// A cell at window `w` whose CI is `mean ± half`.
    fn cell(window: f64, mean: f64, half: f64) -> WindowCell {
        WindowCell {
            window,
            mean: Some(mean),
            lo: Some(mean - half),
            hi: Some(mean + half),
        }
    }

    #[test]
    fn a_crossover_needs_a_harmful_window_before_a_helpful_one() {
        // Out of order on purpose: the rule sorts by window.
        let found = [
            cell(90.0, -8.0, 3.0),
            cell(15.0, 10.0, 4.0),
            cell(45.0, 6.0, 2.0),
            cell(180.0, -9.0, 2.0),
        ];
        assert_eq!(
            crossover(&found),
            Crossover::Found {
                harm: 45.0,
                help: 90.0
            }
        );
        let reversed = [cell(15.0, -5.0, 1.0), cell(90.0, 5.0, 1.0)];
        assert_eq!(
            crossover(&reversed),
            Crossover::Reversed {
                help: 15.0,
                harm: 90.0
            }
        );
    }

    #[test]
    fn means_that_change_sign_inside_their_cis_are_not_a_crossover() {
        // 15 min is harmful, but 90 min's CI includes 0: only a change of sign.
        let cells = [
            cell(15.0, 10.0, 4.0),
            cell(45.0, 2.0, 5.0),
            cell(90.0, -3.0, 5.0),
        ];
        assert_eq!(
            crossover(&cells),
            Crossover::SignChangeOnly(vec![(45.0, 90.0)])
        );
        let one_sign = [cell(15.0, 3.0, 5.0), cell(90.0, 1.0, 5.0)];
        assert_eq!(crossover(&one_sign), Crossover::None);
        // A cell without a CI (one pair) decides nothing.
        let alone = WindowCell {
            window: 15.0,
            mean: Some(9.0),
            lo: None,
            hi: None,
        };
        let no_ci = [alone, cell(90.0, -9.0, 1.0)];
        assert_eq!(
            crossover(&no_ci),
            Crossover::SignChangeOnly(vec![(15.0, 90.0)])
        );
        let line = crossover_line(&crossover(&one_sign), 5, &one_sign);
        assert!(line.contains("no crossover detected at n = 5"), "{line}");
        assert!(line.contains("15 min: +3.0 [-2.0, +8.0]"), "{line}");
        // A mean of exactly 0 between two signs: still a change of sign.
        let through_zero = [
            cell(15.0, 3.0, 5.0),
            cell(45.0, 0.0, 5.0),
            cell(90.0, -3.0, 5.0),
        ];
        assert_eq!(
            crossover(&through_zero),
            Crossover::SignChangeOnly(vec![(15.0, 90.0)])
        );
    }
}
