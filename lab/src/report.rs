//! `report.md`: the paper-style table (mean ± std over repetitions; ground also over the first
//! 4 h), Welch's t-test per metric, the paper's own figures next to ours, the supervisor's
//! decisions, and one line per run.

use std::fmt::Write as _;

use crate::collect::{ArmStats, MeanStd, MergedAlpha, MergedEpisode, Results, RunRow, welch_p};
use crate::paired;
use crate::paired_table::{Pair, PairedRow, PaperFigure, paired_table};
use crate::policies::{POLICIES, PolicyRow};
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

/// A p-value to three decimals, "< 0.001" below that (never "0.000"), "–" where no test ran.
pub(crate) fn p_text(p: Option<f64>) -> String {
    match p {
        None => "–".to_owned(),
        Some(p) if p < 0.0005 => "< 0.001".to_owned(),
        Some(p) => format!("{p:.3}"),
    }
}

/// The paper's figure for a row of an experiment of `scenario` with window `window_min` and
/// `hours` per run: its table's means for the metric (both CPU formulas compare against the
/// paper's one CPU %) over the duration. None when the experiment is not one the paper ran
/// (another scenario or window) or the duration is not one of its table's (the paper's runs
/// were 24 h, so a row over another length has no paper figure).
pub fn paper_figure(
    scenario: &str,
    window_min: f64,
    hours: f64,
    metric: &str,
    duration: &str,
) -> Option<PaperFigure> {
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

/// The paired analysis: for each (metric, duration), the per-seed values of the pairs that are
/// not identical step for step (see [`paired`]).
fn paired_section(s: &mut String, rows: &[PairedRow<'_>], same: &std::collections::BTreeSet<u64>) {
    let _ = writeln!(s, "\n## Paired by seed\n");
    let _ = writeln!(
        s,
        "Each seed's agentic run against its baseline run (same plant noise, same initial \
         networks): the differences agentic − baseline, their mean with a 95 % confidence \
         interval, a paired t-test and an exact sign-flip permutation test (– with fewer than \
         two pairs, or no variance; with n pairs the sign-flip p cannot be below 2/2ⁿ, 0.25 for \
         3 pairs, 0.0625 for 5). Violations and episode length are nearly one measurement (a \
         day's episode steps are about fixed, so fewer episodes means longer ones): they move \
         together.\n"
    );
    if same.is_empty() {
        let _ = writeln!(s, "No pair is identical step for step.\n");
    } else {
        let list: Vec<String> = same.iter().map(u64::to_string).collect();
        let _ = writeln!(
            s,
            "Identical step for step to their baseline (the supervisor never changed α), \
             counted out: seed {}.\n",
            list.join(", ")
        );
    }
    paired_table(
        s,
        rows,
        ("agentic", "baseline"),
        "every metric × duration row",
        true,
    );
}

/// The non-learning baselines beside the learner's baseline arm, same plant, procedure and
/// seeds.
fn policies_section(
    s: &mut String,
    policies: &[PolicyRow],
    sac: &[&RunRow],
    durations: &[(&str, ArmStats, ArmStats, bool)],
) {
    if policies.is_empty() {
        return;
    }
    let seeds: std::collections::BTreeSet<u64> = policies.iter().map(|p| p.seed).collect();
    let _ = writeln!(
        s,
        "\n## Non-learning baselines\n\nThe same plant, procedure and seeds ({}) under a \
         thermostat with hysteresis (bang-bang) and Linux's power-allocator PID, beside SAC's \
         baseline arm (mean ± standard deviation over seeds):\n\n\
         | controller | duration | violations | episode steps | CPU % (f/f_max) | CPU % (range) |\n\
         |---|---|---|---|---|---|",
        seeds
            .iter()
            .map(u64::to_string)
            .collect::<Vec<_>>()
            .join(", ")
    );
    for (dur, _, _, h4) in durations {
        type Row<'a> = (String, Vec<[Option<f64>; 4]>);
        let mut rows: Vec<Row<'_>> = Vec::new();
        rows.push((
            "SAC (baseline arm)".to_owned(),
            sac.iter()
                .map(|x| {
                    if *h4 {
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
                })
                .collect(),
        ));
        for kind in POLICIES {
            rows.push((
                kind.name().to_owned(),
                policies
                    .iter()
                    .filter(|p| p.policy == kind.name())
                    .map(|p| {
                        if *h4 {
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
                    })
                    .collect(),
            ));
        }
        for (name, values) in rows {
            let cell = |k: usize| -> String {
                let xs: Option<Vec<f64>> = values.iter().map(|v| v[k]).collect();
                match xs {
                    Some(xs) if !xs.is_empty() => pm(MeanStd::of(&xs), xs.len() as u32),
                    _ => "–".to_owned(),
                }
            };
            let _ = writeln!(
                s,
                "| {name} | {dur} | {} | {} | {} | {} |",
                cell(0),
                cell(1),
                cell(2),
                cell(3)
            );
        }
    }
}

/// The rows of an experiment's paired analysis (every metric the runs recorded × the first 4 h
/// on the ground and the whole run, named `full`, e.g. `24 h`), with the seeds counted out as
/// identical step for step.
pub fn experiment_rows<'a>(
    r: &Results,
    runs: &[RunRow],
    episodes: &[MergedEpisode],
    full: &'a str,
) -> (Vec<PairedRow<'a>>, std::collections::BTreeSet<u64>) {
    let same = paired::identical_seeds(episodes);
    let pairs = paired::pairs(runs, &same);
    let mut durations: Vec<(&'a str, bool)> = Vec::new();
    if r.scenario == "ground" && r.hours > 4.0 {
        durations.push(("first 4 h", true));
    }
    durations.push((full, false));
    let mut rows = Vec::new();
    for (name, raw) in RUN_METRICS
        .into_iter()
        .filter(|(_, raw)| runs.iter().all(|x| raw(x, false).is_some()))
    {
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
                paper: paper_figure(&r.scenario, r.window_min, r.hours, name, dur),
            });
        }
    }
    (rows, same)
}

/// The markdown report.
pub fn render(
    r: &Results,
    runs: &[RunRow],
    alpha: &[MergedAlpha],
    episodes: &[MergedEpisode],
    policies: &[PolicyRow],
    figures: &[String],
) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "# ASTREA experiment: {} — baseline against agentic ({} supervisor)\n",
        r.scenario, r.supervisor
    );
    if let Some(p) = &r.provenance {
        let _ = writeln!(s, "{}\n", p.line());
    }
    let _ = writeln!(
        s,
        "{} h per run, {} repetition(s) asked, {} baseline and {} agentic finished; seeds from {}; \
         window {} min; limit {} °C; latency model `{}`{}.\n",
        fmt_num(r.hours),
        r.repetitions,
        r.finished.baseline,
        r.finished.agentic,
        r.seed,
        fmt_num(r.window_min),
        fmt_num(r.limit_c),
        r.latency_model,
        r.model
            .as_ref()
            .map(|m| format!("; model {m}"))
            .unwrap_or_default()
            + &format!(
                "; α semantics `{}`; plant procedure {}",
                r.alpha_semantics.as_deref().unwrap_or("freeze"),
                r.procedure
                    .as_deref()
                    .unwrap_or("v1 (sensors hotspot, violation >=)")
            )
    );
    let _ = writeln!(
        s,
        "Mean ± sample standard deviation over repetitions; p: Welch's two-sided t-test, \
         baseline against agentic (– with fewer than two runs per arm or no variance). CPU % \
         is the managed capacity in use, by two formulas the paper leaves open: f/f_max counts \
         an online core at its lowest frequency as f_min/f_max (procedure v1), range counts it \
         as zero ((f − f_min)/(f_max − f_min)).\n"
    );
    let _ = writeln!(
        s,
        "| metric | duration | baseline | agentic | change | p |\n|---|---|---|---|---|---|"
    );
    let by_arm = |a: Arm| -> Vec<&RunRow> { runs.iter().filter(|x| x.arm == a).collect() };
    let (b, g) = (by_arm(Arm::Baseline), by_arm(Arm::Agentic));
    let mut durations: Vec<(&str, ArmStats, ArmStats, bool)> = Vec::new();
    if r.scenario == "ground" && r.hours > 4.0 {
        durations.push(("first 4 h", r.first_4h.baseline, r.first_4h.agentic, true));
    }
    let full = format!("{} h", fmt_num(r.hours));
    durations.push((&full, r.baseline, r.agentic, false));
    let metrics: Vec<RunMetric> = RUN_METRICS
        .into_iter()
        .filter(|(_, raw)| runs.iter().all(|x| raw(x, false).is_some()))
        .collect();
    let (nb, ng) = (r.finished.baseline, r.finished.agentic);
    for (name, raw) in &metrics {
        for (dur, _, _, h4) in &durations {
            let xs: Vec<f64> = b.iter().filter_map(|x| raw(x, *h4)).collect();
            let ys: Vec<f64> = g.iter().filter_map(|x| raw(x, *h4)).collect();
            let (base, agentic) = (MeanStd::of(&xs), MeanStd::of(&ys));
            let _ = writeln!(
                s,
                "| {name} | {dur} | {} | {} | {} | {} |",
                pm(base, nb),
                pm(agentic, ng),
                change(base.mean, agentic.mean),
                p_text(welch_p(&xs, &ys))
            );
        }
    }

    let paper = paper_table(&r.scenario);
    if !paper.is_empty() {
        let _ = writeln!(
            s,
            "\nThe paper's figures for this experiment (flight hardware, 24 h, 3 runs):\n\n\
             | metric | duration | baseline | agentic | change |\n|---|---|---|---|---|"
        );
        for (m, d, (bm, bs), (am, as_)) in paper {
            let _ = writeln!(
                s,
                "| {m} | {d} | {bm:.2} ± {bs:.2} | {am:.2} ± {as_:.2} | {} |",
                change(*bm, *am)
            );
        }
    }
    policies_section(&mut s, policies, &b, &durations);
    let (rows, same) = experiment_rows(r, runs, episodes, &full);
    paired_section(&mut s, &rows, &same);
    let _ = writeln!(s, "\n## Supervisor decisions\n");
    let lat = r.llm.latency_s;
    let f = |x: Option<f64>| x.map_or_else(|| "–".to_owned(), |v| format!("{v:.1}"));
    let mut inference: Vec<f64> = alpha.iter().map(|a| a.row.inference_s).collect();
    inference.sort_by(f64::total_cmp);
    let _ = writeln!(
        s,
        "{} decisions received, {} accepted by the controller. Asked → applied (mission s): \
         p50 {}, p90 {}, max {}. Inference wall time (s): p50 {}, max {}.\n",
        r.llm.decisions,
        r.llm.valid,
        f(lat.p50),
        f(lat.p90),
        f(lat.max),
        f(crate::collect::percentile(&inference, 0.5)),
        f(inference.last().copied()),
    );
    let mut tools: std::collections::BTreeMap<&str, u64> = std::collections::BTreeMap::new();
    for a in alpha {
        *tools.entry(a.row.tool.as_str()).or_default() += 1;
    }
    if !tools.is_empty() {
        let list: Vec<String> = tools.iter().map(|(t, n)| format!("{t} {n}")).collect();
        let _ = writeln!(s, "Tools: {}.\n", list.join(", "));
    }
    let _ = writeln!(s, "## Runs\n");
    let _ = writeln!(
        s,
        "| arm | rep | seed | violations | episodes | episode steps | CPU % (f/f_max) | CPU % (range) | α decisions accepted | wall s |\n|---|---|---|---|---|---|---|---|---|---|"
    );
    for x in runs {
        let range = x
            .cpu_util_range_pct
            .map_or_else(|| "–".to_owned(), |v| format!("{v:.2}"));
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} | {:.1} | {:.2} | {range} | {} | {:.0} |",
            x.arm.name(),
            x.rep,
            x.seed,
            x.violations,
            x.episodes,
            x.episode_steps,
            x.cpu_util_pct,
            x.alpha_accepted,
            x.wall_s
        );
    }
    if !figures.is_empty() {
        let _ = writeln!(s, "\n## Figures\n");
        for fig in figures {
            let _ = writeln!(s, "![{fig}]({fig}.png) ([SVG]({fig}.svg))\n");
        }
    }
    s
}

#[cfg(test)]
mod tests {
    use super::p_text;

    #[test]
    fn a_p_value_below_a_thousandth_is_not_shown_as_zero() {
        assert_eq!(p_text(Some(0.0004)), "< 0.001");
        assert_eq!(p_text(Some(0.0006)), "0.001");
        assert_eq!(p_text(Some(0.0123)), "0.012");
        assert_eq!(p_text(Some(1.0)), "1.000");
        assert_eq!(p_text(None), "–");
    }
}
