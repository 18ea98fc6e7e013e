//! `report.md`: the paper-style table (mean ± std over repetitions; ground also over the first
//! 4 h), Welch's t-test per metric, the paper's own figures next to ours, the supervisor's
//! decisions, and one line per run. The layout and the prose are the template
//! `report.md.jinja`; this file computes and formats what fills it.

use std::collections::{BTreeMap, BTreeSet};
use std::fmt::Write as _;

use serde::Serialize;

use crate::collect::{MeanStd, MergedAlpha, MergedEpisode, Provenance, Results, RunRow, welch_p};
use crate::paired;
use crate::paired_table::{Pair, PairedRow, PaperFigure, p_text, paired_table};
use crate::policies::{PolicyRow, shown};
use crate::spec::{Arm, fmt_num};

/// The paper's table for a scenario: (metric, duration, baseline, agentic) as (mean, std).
type PaperRow = (&'static str, &'static str, (f64, f64), (f64, f64));

/// The paper's Tables (ground: "Experiment results on ground…"; ISS: short-cycle and
/// orbital-cycle tables; both ISS tables share one baseline).
pub fn paper_table(scenario: &str) -> &'static [PaperRow] {
    match scenario {
        "ground" => &[
            ("episode steps", "first 4 h", (47.17, 18.15), (78.83, 11.33)),
            ("episode steps", "24 h", (135.24, 32.94), (142.29, 8.06)),
            ("violations", "first 4 h", (39.33, 9.29), (16.33, 2.08)),
            ("violations", "24 h", (88.67, 20.50), (51.33, 4.04)),
            ("CPU %", "first 4 h", (25.81, 5.00), (26.30, 2.56)),
            ("CPU %", "24 h", (16.49, 5.57), (16.24, 4.46)),
        ],
        "iss-short" => &[
            ("episode steps", "24 h", (449.77, 295.69), (363.76, 190.23)),
            ("violations", "24 h", (66.0, 24.25), (82.0, 32.74)),
            ("CPU %", "24 h", (40.17, 17.70), (22.86, 3.05)),
        ],
        "iss-orbital" => &[
            ("episode steps", "24 h", (449.77, 295.69), (1555.09, 823.57)),
            ("violations", "24 h", (66.0, 24.25), (22.33, 9.07)),
            ("CPU %", "24 h", (40.17, 17.70), (48.27, 11.49)),
        ],
        _ => &[],
    }
}

/// A metric of a run: its name and its value (over the first 4 h or not), None when the run
/// did not record it (the range CPU formula in runs made before it was reported).
pub(crate) type RunMetric = (&'static str, fn(&RunRow, bool) -> Option<f64>);

/// The metrics every report compares.
pub(crate) const RUN_METRICS: [RunMetric; 4] = [
    ("episode steps", |x, h4| {
        Some(if h4 {
            x.episode_steps_4h
        } else {
            x.episode_steps
        })
    }),
    ("violations", |x, h4| {
        Some(if h4 { x.violations_4h } else { x.violations } as f64)
    }),
    ("CPU % (f/f_max)", |x, h4| {
        Some(if h4 {
            x.cpu_util_pct_4h
        } else {
            x.cpu_util_pct
        })
    }),
    ("CPU % (range)", |x, h4| {
        if h4 {
            x.cpu_util_range_pct_4h
        } else {
            x.cpu_util_range_pct
        }
    }),
];

/// Mean ± standard deviation over `n` runs (the mean alone for one run: no spread to show).
fn pm(m: MeanStd, n: u32) -> String {
    if m.mean.is_nan() {
        "–".to_owned()
    } else if n < 2 {
        format!("{:.2}", m.mean)
    } else {
        format!("{:.2} ± {:.2}", m.mean, m.std)
    }
}

fn change(base: f64, agentic: f64) -> String {
    if base == 0.0 || base.is_nan() || agentic.is_nan() {
        "–".to_owned()
    } else {
        format!("{:+.1} %", 100.0 * (agentic - base) / base)
    }
}

/// The Markdown that shows each figure (by name, without extension) as its PNG with a link to
/// its SVG, a paragraph each.
pub(crate) fn figure_links(s: &mut String, figures: &[String]) {
    for f in figures {
        let _ = writeln!(s, "![{f}]({f}.png) ([SVG]({f}.svg))\n");
    }
}

/// The paper's figure for a row of an experiment of `scenario` with window `window_min` and
/// `hours` per run: its table's means for the metric (both CPU formulas compare against the
/// paper's one CPU %) over the duration. None when the experiment is not one the paper ran:
/// another scenario or window, a duration not in its table (the paper's runs were 24 h, so a
/// row over another length has no paper figure), or not `papers_controller` (the paper's
/// learner, plain SAC, with the supervisor moving the paper's lever, α).
pub fn paper_figure(
    scenario: &str,
    window_min: f64,
    hours: f64,
    papers_controller: bool,
    (metric, duration): (&str, &str),
) -> Option<PaperFigure> {
    if !papers_controller {
        return None;
    }
    let paper_window = match scenario {
        "ground" => 60.0,
        "iss-short" => 15.0,
        "iss-orbital" => 90.0,
        _ => return None,
    };
    if window_min != paper_window || hours != 24.0 {
        return None;
    }
    let name = if metric.starts_with("CPU %") {
        "CPU %"
    } else {
        metric
    };
    paper_table(scenario)
        .iter()
        .find(|(m, d, ..)| *m == name && *d == duration)
        .map(|(_, _, (b, _), (a, _))| PaperFigure {
            baseline: *b,
            agentic: *a,
        })
}

/// The rows of an experiment's paired analysis (every metric the runs recorded × the first 4 h
/// on the ground and the whole run, named `full`, e.g. `24 h`), with the seeds counted out as
/// identical step for step.
pub fn experiment_rows<'a>(
    r: &Results,
    runs: &[RunRow],
    episodes: &[MergedEpisode],
    full: &'a str,
) -> (Vec<PairedRow<'a>>, BTreeSet<u64>) {
    let same = paired::identical_seeds(episodes);
    let pairs = paired::pairs(runs, &same);
    let durations = durations(r, full);
    let mut rows = Vec::new();
    for (name, raw) in recorded_metrics(runs) {
        for &(dur, h4) in &durations {
            let pairs = pairs
                .iter()
                .filter_map(|(base, agentic)| {
                    Some(Pair {
                        seed: base.seed,
                        a: raw(agentic, h4)?,
                        b: raw(base, h4)?,
                    })
                })
                .collect();
            rows.push(PairedRow {
                metric: name,
                duration: dur,
                pairs,
                paper: paper_figure(
                    &r.scenario,
                    r.window_min,
                    r.hours,
                    r.papers_controller(),
                    (name, dur),
                ),
            });
        }
    }
    (rows, same)
}

/// `report.md`'s layout and prose; [`render`] fills it with a [`View`].
const TEMPLATE: &str = include_str!("report.md.jinja");

/// What `report.md.jinja` is filled with: every number already formatted as the report shows
/// it, so that the template holds the layout and the prose, and this file the arithmetic.
#[derive(Serialize)]
struct View<'a> {
    /// The results; the template shows their names, counts and seeds as they are.
    r: &'a Results,
    /// The provenance line, where the results record how they were made.
    provenance: Option<String>,
    /// Hours per run, as [`fmt_num`] writes numbers (`24`, `0.5`).
    hours: String,
    /// The supervisor's window, minutes, as `hours`.
    window: String,
    /// The thermal limit, °C, as `hours`.
    limit: String,
    /// The model file; None, and not mentioned, but for the LLM supervisor.
    model: Option<&'a str>,
    /// The agentic arm's α semantics; `freeze` where the results name none (procedure v1).
    alpha_semantics: &'a str,
    /// The learner; None, and not mentioned, for plain SAC.
    learner: Option<&'a str>,
    /// The lever the supervisor moves; None, and not mentioned, for α.
    lever: Option<&'a str>,
    /// The plant's procedure; v1's own description where the results name none.
    procedure: &'a str,
    /// The table of means: metric, duration, baseline, agentic, change, p.
    means: Vec<[String; 6]>,
    /// The paper's table: metric, duration, baseline, agentic, change (none for a scenario the
    /// paper did not run).
    paper: Vec<[String; 5]>,
    /// The seeds of the non-learning baselines.
    policy_seeds: BTreeSet<u64>,
    /// Their table: controller, duration, violations, episode steps, both CPU formulas (none
    /// without policy runs).
    policies: Vec<[String; 6]>,
    /// The seeds whose two runs are identical step for step.
    identical: BTreeSet<u64>,
    /// The paired analysis's header and table, without its last line break.
    paired_table: String,
    /// The supervisor's decisions: counts, latencies, the tools it called.
    decisions: Decisions,
    /// The table of runs: arm, repetition, seed, violations, episodes, episode steps, both CPU
    /// formulas, α decisions accepted, wall s.
    runs: Vec<[String; 10]>,
    /// The figures' names, without extension (none: no Figures section).
    figures: &'a [String],
}

/// The supervisor's decisions as the report gives them.
#[derive(Serialize)]
struct Decisions {
    /// Decisions the controller received, all repetitions.
    received: u64,
    /// Of those, the ones it accepted.
    accepted: u64,
    /// Asked → applied, mission s: p50, p90, max.
    latency: [String; 3],
    /// Inference wall time, s: p50, max.
    inference: [String; 2],
    /// `tool count` per tool, by name.
    tools: Vec<String>,
}

/// The markdown report: the template filled from the results, the runs, the decisions and the
/// policy runs (an error only where the template names a value the view does not have).
pub fn render(
    r: &Results,
    runs: &[RunRow],
    alpha: &[MergedAlpha],
    episodes: &[MergedEpisode],
    policies: &[PolicyRow],
    figures: &[String],
) -> anyhow::Result<String> {
    let full = format!("{} h", fmt_num(r.hours));
    let durations = durations(r, &full);
    let baseline: Vec<&RunRow> = runs.iter().filter(|x| x.arm == Arm::Baseline).collect();
    let (rows, same) = experiment_rows(r, runs, episodes, &full);
    let mut paired = String::new();
    paired_table(
        &mut paired,
        &rows,
        ("agentic", "baseline"),
        "every metric × duration row",
        true,
    );
    let view = View {
        r,
        provenance: r.provenance.as_ref().map(Provenance::line),
        hours: fmt_num(r.hours),
        window: fmt_num(r.window_min),
        limit: fmt_num(r.limit_c),
        model: r.model.as_deref(),
        alpha_semantics: r.alpha_semantics.as_deref().unwrap_or("freeze"),
        learner: r.learner.as_deref(),
        lever: r.lever.as_deref(),
        procedure: r
            .procedure
            .as_deref()
            .unwrap_or("v1 (sensors hotspot, violation >=)"),
        means: mean_rows(r, runs, &durations),
        paper: if r.papers_controller() {
            paper_rows(&r.scenario)
        } else {
            Vec::new()
        },
        policy_seeds: policies.iter().map(|p| p.seed).collect(),
        policies: policy_rows(policies, &baseline, r.learner.as_deref(), &durations),
        identical: same,
        // The template ends the table's last line.
        paired_table: paired.strip_suffix('\n').unwrap_or(&paired).to_owned(),
        decisions: decisions(r, alpha),
        runs: runs.iter().map(run_cells).collect(),
        figures,
    };
    fill(TEMPLATE, &view)
}

/// Renders a Markdown template: no escaping, a line holding only a block tag leaves nothing,
/// and a value the template names but the view lacks is an error.
pub(crate) fn fill(template: &str, view: &impl Serialize) -> anyhow::Result<String> {
    let mut env = minijinja::Environment::new();
    env.set_auto_escape_callback(|_| minijinja::AutoEscape::None);
    env.set_trim_blocks(true);
    env.set_lstrip_blocks(true);
    env.set_keep_trailing_newline(true);
    env.set_undefined_behavior(minijinja::UndefinedBehavior::Strict);
    Ok(env.render_str(template, view)?)
}

/// The durations an experiment is reported over: the first 4 h on the ground (when the runs
/// are longer), and the whole run, named `full` (e.g. `24 h`); true for the first 4 h.
fn durations<'a>(r: &Results, full: &'a str) -> Vec<(&'a str, bool)> {
    let mut durations = Vec::new();
    if r.scenario == "ground" && r.hours > 4.0 {
        durations.push(("first 4 h", true));
    }
    durations.push((full, false));
    durations
}

/// The metrics every run recorded.
fn recorded_metrics(runs: &[RunRow]) -> impl Iterator<Item = RunMetric> + '_ {
    RUN_METRICS
        .into_iter()
        .filter(|(_, raw)| runs.iter().all(|x| raw(x, false).is_some()))
}

/// The table of means: per metric and duration each arm's mean ± standard deviation, the
/// change and Welch's p.
fn mean_rows(r: &Results, runs: &[RunRow], durations: &[(&str, bool)]) -> Vec<[String; 6]> {
    let mut rows = Vec::new();
    for (name, raw) in recorded_metrics(runs) {
        for &(dur, h4) in durations {
            let of = |arm: Arm| -> Vec<f64> {
                runs.iter()
                    .filter(|x| x.arm == arm)
                    .filter_map(|x| raw(x, h4))
                    .collect()
            };
            let (xs, ys) = (of(Arm::Baseline), of(Arm::Agentic));
            let (base, agentic) = (MeanStd::of(&xs), MeanStd::of(&ys));
            rows.push([
                name.to_owned(),
                dur.to_owned(),
                pm(base, r.stats.finished.baseline),
                pm(agentic, r.stats.finished.agentic),
                change(base.mean, agentic.mean),
                p_text(welch_p(&xs, &ys)),
            ]);
        }
    }
    rows
}

/// The paper's table for `scenario`, as the report shows it.
fn paper_rows(scenario: &str) -> Vec<[String; 5]> {
    paper_table(scenario)
        .iter()
        .map(|(m, d, (bm, bs), (am, as_))| {
            [
                (*m).to_owned(),
                (*d).to_owned(),
                format!("{bm:.2} ± {bs:.2}"),
                format!("{am:.2} ± {as_:.2}"),
                change(*bm, *am),
            ]
        })
        .collect()
}

/// The non-learning baselines beside the learner's baseline arm (`learner`, absent for plain
/// SAC), same plant, procedure and seeds: per duration a row for the learner and one per
/// policy. None without policy runs.
fn policy_rows(
    policies: &[PolicyRow],
    baseline: &[&RunRow],
    learner: Option<&str>,
    durations: &[(&str, bool)],
) -> Vec<[String; 6]> {
    if policies.is_empty() {
        return Vec::new();
    }
    let mut rows = Vec::new();
    for &(dur, h4) in durations {
        let values: Vec<[Option<f64>; 4]> = baseline.iter().map(|x| run_values(x, h4)).collect();
        let name = format!("{} (baseline arm)", learner.unwrap_or("SAC"));
        rows.push(controller_row(&name, dur, &values));
        for fixed in shown() {
            let name = fixed.name();
            let values: Vec<[Option<f64>; 4]> = policies
                .iter()
                .filter(|p| p.policy == name)
                .map(|p| policy_values(p, h4))
                .collect();
            rows.push(controller_row(&name, dur, &values));
        }
    }
    rows
}

/// A run's violations, mean episode steps and CPU % by both formulas, over the first 4 h
/// (`h4`) or the whole run.
fn run_values(x: &RunRow, h4: bool) -> [Option<f64>; 4] {
    if h4 {
        [
            Some(x.violations_4h as f64),
            Some(x.episode_steps_4h),
            Some(x.cpu_util_pct_4h),
            x.cpu_util_range_pct_4h,
        ]
    } else {
        [
            Some(x.violations as f64),
            Some(x.episode_steps),
            Some(x.cpu_util_pct),
            x.cpu_util_range_pct,
        ]
    }
}

/// [`run_values`] of a policy run.
fn policy_values(p: &PolicyRow, h4: bool) -> [Option<f64>; 4] {
    if h4 {
        [
            Some(p.violations_4h as f64),
            Some(p.episode_steps_4h),
            Some(p.cpu_util_pct_4h),
            Some(p.cpu_util_range_pct_4h),
        ]
    } else {
        [
            Some(p.violations as f64),
            Some(p.episode_steps),
            Some(p.cpu_util_pct),
            Some(p.cpu_util_range_pct),
        ]
    }
}

/// One controller's row: its name, the duration, and each metric's mean ± standard deviation
/// over its runs ("–" without runs or where a run lacks the metric).
fn controller_row(name: &str, dur: &str, values: &[[Option<f64>; 4]]) -> [String; 6] {
    let cell = |k: usize| -> String {
        let xs: Option<Vec<f64>> = values.iter().map(|v| v[k]).collect();
        match xs {
            Some(xs) if !xs.is_empty() => pm(MeanStd::of(&xs), xs.len() as u32),
            _ => "–".to_owned(),
        }
    };
    [
        name.to_owned(),
        dur.to_owned(),
        cell(0),
        cell(1),
        cell(2),
        cell(3),
    ]
}

/// The supervisor's decisions: counts, latency and inference percentiles to one decimal ("–"
/// for none), and how often each tool was called.
fn decisions(r: &Results, alpha: &[MergedAlpha]) -> Decisions {
    let f = |x: Option<f64>| x.map_or_else(|| "–".to_owned(), |v| format!("{v:.1}"));
    let lat = r.stats.llm.latency_s;
    let mut inference: Vec<f64> = alpha.iter().map(|a| a.row.inference_s).collect();
    inference.sort_by(f64::total_cmp);
    let mut tools: BTreeMap<&str, u64> = BTreeMap::new();
    for a in alpha {
        *tools.entry(a.row.tool.as_str()).or_default() += 1;
    }
    Decisions {
        received: r.stats.llm.decisions,
        accepted: r.stats.llm.valid,
        latency: [f(lat.p50), f(lat.p90), f(lat.max)],
        inference: [
            f(crate::collect::percentile(&inference, 0.5)),
            f(inference.last().copied()),
        ],
        tools: tools.iter().map(|(t, n)| format!("{t} {n}")).collect(),
    }
}

/// A run's row in the table of runs.
fn run_cells(x: &RunRow) -> [String; 10] {
    [
        x.arm.name().to_owned(),
        x.rep.to_string(),
        x.seed.to_string(),
        x.violations.to_string(),
        x.episodes.to_string(),
        format!("{:.1}", x.episode_steps),
        format!("{:.2}", x.cpu_util_pct),
        x.cpu_util_range_pct
            .map_or_else(|| "–".to_owned(), |v| format!("{v:.2}")),
        x.alpha_accepted.to_string(),
        format!("{:.0}", x.wall_s),
    ]
}
