//! The experiment's time series: episode length against iteration with the α updates as
//! dashed lines (the paper's figure), the peak temperature over mission time with the eclipses
//! shaded, and α over mission time; every repetition drawn.

use plotters::coord::Shift;
use plotters::prelude::*;

use super::{
    AGENTIC, BASELINE, Chart, FigureData, Ticks, chart, chart_of, err, finish, range, reps_of,
};
use crate::collect::{MergedAlpha, MergedEpisode, MergedTelemetry};
use crate::spec::Arm;

/// Mean episode length at each episode index over the repetitions that reached it, of the
/// episodes that ended on their own: the one cut by the end of the run is partial, and
/// averaging it in drew a spike at the curve's end.
pub fn mean_length_by_index(episodes: &[MergedEpisode], arm: Arm) -> Vec<(f64, f64)> {
    let mut sums: Vec<(f64, u32)> = Vec::new();
    for e in episodes
        .iter()
        .filter(|e| e.arm == arm && e.row.end != run_record::EpisodeEnd::RunEnded)
    {
        let i = e.row.episode as usize;
        if sums.len() <= i {
            sums.resize(i + 1, (0.0, 0));
        }
        sums[i].0 += e.row.steps as f64;
        sums[i].1 += 1;
    }
    sums.iter()
        .enumerate()
        .filter(|(_, (_, n))| *n > 0)
        .map(|(i, (s, n))| (i as f64, s / f64::from(*n)))
        .collect()
}

/// The episode index (of the agentic arm's first repetition) at which each applied decision
/// took effect.
pub fn alpha_update_indices(episodes: &[MergedEpisode], alpha: &[MergedAlpha]) -> Vec<f64> {
    let Some(rep) = alpha.iter().map(|a| a.rep).min() else {
        return Vec::new();
    };
    let ends: Vec<f64> = episodes
        .iter()
        .filter(|e| e.arm == Arm::Agentic && e.rep == rep)
        .map(|e| e.row.end_time_s)
        .collect();
    alpha
        .iter()
        .filter(|a| a.rep == rep)
        .filter_map(|a| a.row.applied_at_s)
        .map(|t| ends.iter().filter(|&&e| e <= t).count() as f64)
        .collect()
}

pub(super) fn episode_length<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    d: &FigureData,
) -> anyhow::Result<()> {
    let base = mean_length_by_index(d.episodes, Arm::Baseline);
    let agentic = mean_length_by_index(d.episodes, Arm::Agentic);
    let updates = alpha_update_indices(d.episodes, d.alpha);
    let x_max = base.iter().chain(&agentic).map(|p| p.0).fold(1.0, f64::max);
    let y_max = base.iter().chain(&agentic).map(|p| p.1).fold(1.0, f64::max) * 1.05;
    let mut chart = chart_of(
        root,
        format!(
            "{}: episode length per iteration (thick: mean over repetitions; thin: each)",
            d.scenario
        ),
        0.0..x_max,
        0.0..y_max,
        ("episode (iteration)", "episode length, steps"),
        Ticks {
            int_x: true,
            int_y: false,
        },
    )?;
    for (arm, colour) in [(Arm::Baseline, BASELINE), (Arm::Agentic, AGENTIC)] {
        for rep in reps_of(d.episodes.iter().map(|e| e.rep)) {
            chart
                .draw_series(LineSeries::new(
                    d.episodes
                        .iter()
                        .filter(|e| {
                            e.arm == arm
                                && e.rep == rep
                                && e.row.end != run_record::EpisodeEnd::RunEnded
                        })
                        .map(|e| (e.row.episode as f64, e.row.steps as f64)),
                    colour.mix(0.25).stroke_width(1),
                ))
                .map_err(err)?;
        }
    }
    for (i, x) in updates.iter().enumerate() {
        let s = chart
            .draw_series(DashedLineSeries::new(
                [(*x, 0.0), (*x, y_max)],
                6,
                4,
                RGBColor(120, 120, 120).stroke_width(1),
            ))
            .map_err(err)?;
        if i == 0 {
            s.label("α update (agentic, first repetition)")
                .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], RGBColor(120, 120, 120)));
        }
    }
    for (pts, colour, name) in [
        (&base, BASELINE, "baseline"),
        (&agentic, AGENTIC, "agentic"),
    ] {
        chart
            .draw_series(LineSeries::new(pts.iter().copied(), colour.stroke_width(2)))
            .map_err(err)?
            .label(name)
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], colour.stroke_width(2)));
    }
    finish(&mut chart, root)
}

/// The peak temperature over mission time, every repetition of both arms, the environment and
/// the eclipses (of the first repetition; baseline's, else agentic's) and the limit.
pub(super) fn temperature<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    d: &FigureData,
) -> anyhow::Result<()> {
    let reps = reps_of(d.telemetry.iter().map(|t| t.rep));
    let rep = reps.first().copied().unwrap_or(0);
    let rows = |arm: Arm| -> Vec<&MergedTelemetry> {
        d.telemetry.iter().filter(|t| t.arm == arm).collect()
    };
    let (base, agentic) = (rows(Arm::Baseline), rows(Arm::Agentic));
    let x_max = base
        .iter()
        .chain(&agentic)
        .map(|t| t.row.time_s / 3600.0)
        .fold(0.1, f64::max);
    let y = range(
        base.iter()
            .chain(&agentic)
            .flat_map(|t| [Some(t.row.peak_c), t.row.env_c])
            .flatten()
            .chain([d.limit_c]),
        0.05,
    );
    let mut chart = chart(
        root,
        format!(
            "{}: peak temperature, every repetition; grey = eclipse",
            d.scenario
        ),
        0.0..x_max,
        y.0..y.1,
        ("mission time, h", "°C"),
    )?;
    let phase: Vec<&MergedTelemetry> = if base.is_empty() { &agentic } else { &base }
        .iter()
        .copied()
        .filter(|t| t.rep == rep)
        .collect();
    eclipses(&mut chart, &phase, y)?;
    environment(&mut chart, &phase)?;
    for (pts, colour, name) in [
        (&base, BASELINE, "baseline"),
        (&agentic, AGENTIC, "agentic"),
    ] {
        peaks(&mut chart, pts, &reps, colour, name)?;
    }
    chart
        .draw_series(DashedLineSeries::new(
            [(0.0, d.limit_c), (x_max, d.limit_c)],
            8,
            4,
            BLACK.stroke_width(1),
        ))
        .map_err(err)?
        .label("limit")
        .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], BLACK));
    finish(&mut chart, root)
}

/// Grey bands over the spans of `phase` in eclipse (sun below half), from `y.0` to `y.1`.
fn eclipses<DB: DrawingBackend>(
    chart: &mut Chart<'_, DB>,
    phase: &[&MergedTelemetry],
    (y_lo, y_hi): (f64, f64),
) -> anyhow::Result<()> {
    let eclipse = phase
        .windows(2)
        .filter(|w| w[0].row.sun.is_some_and(|s| s < 0.5));
    chart
        .draw_series(eclipse.map(|w| {
            Rectangle::new(
                [
                    (w[0].row.time_s / 3600.0, y_lo),
                    (w[1].row.time_s / 3600.0, y_hi),
                ],
                RGBColor(225, 225, 225).filled(),
            )
        }))
        .map_err(err)?;
    Ok(())
}

/// The environment's temperature over `phase`, where it was recorded.
fn environment<DB: DrawingBackend>(
    chart: &mut Chart<'_, DB>,
    phase: &[&MergedTelemetry],
) -> anyhow::Result<()> {
    if phase.iter().any(|t| t.row.env_c.is_some()) {
        chart
            .draw_series(LineSeries::new(
                phase
                    .iter()
                    .filter_map(|t| t.row.env_c.map(|e| (t.row.time_s / 3600.0, e))),
                RGBColor(44, 160, 44).stroke_width(1),
            ))
            .map_err(err)?
            .label("environment")
            .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], RGBColor(44, 160, 44)));
    }
    Ok(())
}

/// One arm's peak temperature, a line per repetition, the arm named in the legend once.
fn peaks<DB: DrawingBackend>(
    chart: &mut Chart<'_, DB>,
    pts: &[&MergedTelemetry],
    reps: &[u32],
    colour: RGBColor,
    name: &str,
) -> anyhow::Result<()> {
    for (k, r) in reps.iter().enumerate() {
        let s = chart
            .draw_series(LineSeries::new(
                pts.iter()
                    .filter(|t| t.rep == *r)
                    .map(|t| (t.row.time_s / 3600.0, t.row.peak_c)),
                colour.mix(0.6).stroke_width(1),
            ))
            .map_err(err)?;
        if k == 0 {
            s.label(name).legend(move |(x, y)| {
                PathElement::new([(x, y), (x + 20, y)], colour.stroke_width(2))
            });
        }
    }
    Ok(())
}

/// The last mission time of the telemetry, h (at least 0.1): the time axis's end.
fn telemetry_end_h(d: &FigureData) -> f64 {
    d.telemetry
        .iter()
        .map(|t| t.row.time_s / 3600.0)
        .fold(0.1, f64::max)
}

pub(super) fn alpha_over_time<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    d: &FigureData,
) -> anyhow::Result<()> {
    let x_max = telemetry_end_h(d);
    let y_max = d.telemetry.iter().map(|t| t.row.alpha).fold(0.1, f64::max) * 1.05;
    let mut chart = chart(
        root,
        format!("{}: entropy coefficient α", d.scenario),
        0.0..x_max,
        0.0..y_max,
        ("mission time, h", "α"),
    )?;
    let reps = reps_of(d.telemetry.iter().map(|t| t.rep));
    for (arm, colour, name) in [
        (Arm::Baseline, BASELINE, "baseline (SAC auto-tuning)"),
        (Arm::Agentic, AGENTIC, "agentic (supervisor)"),
    ] {
        for (k, rep) in reps.iter().enumerate() {
            let s = chart
                .draw_series(LineSeries::new(
                    d.telemetry
                        .iter()
                        .filter(|t| t.arm == arm && t.rep == *rep)
                        .map(|t| (t.row.time_s / 3600.0, t.row.alpha)),
                    colour.stroke_width(1),
                ))
                .map_err(err)?;
            if k == 0 {
                s.label(name)
                    .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], colour));
            }
        }
    }
    finish(&mut chart, root)
}

/// The value of `lever` in force over mission time (h) in each agentic repetition, as steps:
/// the default until the first applied decision of that lever, each applied value from the
/// time it took effect, held to `end_h`. Repetitions without a decision hold the default.
pub fn lever_steps(
    alpha: &[MergedAlpha],
    reps: &[u32],
    lever: child_args::Lever,
    end_h: f64,
) -> Vec<(u32, Vec<(f64, f64)>)> {
    let name = lever.to_string();
    reps.iter()
        .map(|&rep| {
            let mut v = lever.default_value();
            let mut points = vec![(0.0, v)];
            let mut applied: Vec<(f64, f64)> = alpha
                .iter()
                .filter(|a| a.arm == Arm::Agentic && a.rep == rep && a.row.applied())
                .filter(|a| a.row.lever.as_deref() == Some(name.as_str()))
                .filter_map(|a| Some((a.row.applied_at_s? / 3600.0, a.row.value?)))
                .collect();
            applied.sort_by(|x, y| x.0.total_cmp(&y.0));
            for (t, value) in applied {
                points.push((t, v));
                points.push((t, value));
                v = value;
            }
            points.push((end_h.max(points[points.len() - 1].0), v));
            (rep, points)
        })
        .collect()
}

/// The lever the supervisor moved (not α) over mission time, each agentic repetition, beside
/// its default, at which the baseline arm holds it.
pub(super) fn lever_over_time<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    d: &FigureData,
    lever: child_args::Lever,
) -> anyhow::Result<()> {
    let x_max = telemetry_end_h(d);
    let reps = reps_of(d.telemetry.iter().map(|t| t.rep));
    let steps = lever_steps(d.alpha, &reps, lever, x_max);
    let (lo, hi) = lever.bounds();
    let mut chart = chart(
        root,
        format!("{}: the supervisor's lever, {lever}", d.scenario),
        0.0..x_max,
        lo..hi * 1.05,
        ("mission time, h", &lever.to_string()),
    )?;
    let default = lever.default_value();
    chart
        .draw_series(LineSeries::new(
            [(0.0, default), (x_max, default)],
            BASELINE.stroke_width(2),
        ))
        .map_err(err)?
        .label("baseline (the default, never moved)")
        .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], BASELINE));
    for (k, (_, points)) in steps.into_iter().enumerate() {
        let s = chart
            .draw_series(LineSeries::new(points, AGENTIC.stroke_width(1)))
            .map_err(err)?;
        if k == 0 {
            s.label("agentic (supervisor), each repetition")
                .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], AGENTIC));
        }
    }
    finish(&mut chart, root)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::collect::Merged;

    fn ep(arm: Arm, rep: u32, episode: u64, steps: u64, end: f64) -> MergedEpisode {
        Merged {
            arm,
            rep,
            seed: u64::from(rep),
            row: run_record::EpisodeRow {
                episode,
                start_time_s: end - steps as f64,
                end_time_s: end,
                steps,
                end: run_record::EpisodeEnd::Terminated,
                violated: true,
                peak_c: 60.0,
                danger_pct: 10.0,
                cpu_util_pct: 50.0,
                alpha: 0.2,
                reward: 1.0,
            },
        }
    }

    #[test]
    fn the_partial_episode_cut_by_the_end_of_a_run_is_left_out_of_the_mean() {
        let mut cut = ep(Arm::Baseline, 0, 1, 2, 12.0);
        cut.row.end = run_record::EpisodeEnd::RunEnded;
        let e = [ep(Arm::Baseline, 0, 0, 10, 10.0), cut];
        assert_eq!(mean_length_by_index(&e, Arm::Baseline), vec![(0.0, 10.0)]);
    }

    #[test]
    fn episode_lengths_are_averaged_over_the_repetitions_that_reached_an_index() {
        let e = [
            ep(Arm::Baseline, 0, 0, 10, 10.0),
            ep(Arm::Baseline, 1, 0, 30, 30.0),
            ep(Arm::Baseline, 1, 1, 50, 90.0),
            ep(Arm::Agentic, 0, 0, 99, 99.0),
        ];
        assert_eq!(
            mean_length_by_index(&e, Arm::Baseline),
            vec![(0.0, 20.0), (1.0, 50.0)]
        );
    }

    #[test]
    fn alpha_updates_land_after_the_episodes_that_ended_before_them() {
        let e = [
            ep(Arm::Agentic, 0, 0, 10, 10.0),
            ep(Arm::Agentic, 0, 1, 10, 25.0),
            ep(Arm::Agentic, 0, 2, 10, 40.0),
        ];
        let a = Merged {
            arm: Arm::Agentic,
            rep: 0,
            seed: 0,
            row: run_record::AlphaRow {
                window: 0,
                asked_at_s: 20.0,
                applied_at_s: Some(30.0),
                tool: "increase".into(),
                alpha: Some(0.5),
                latency_s: Some(10.0),
                inference_s: 0.1,
                status: "applied".into(),
                lever: Some("alpha".into()),
                value: Some(0.5),
            },
        };
        assert_eq!(alpha_update_indices(&e, &[a]), vec![2.0]);
    }

    fn decision(rep: u32, applied_h: Option<f64>, lever: &str, value: f64) -> MergedAlpha {
        Merged {
            arm: Arm::Agentic,
            rep,
            seed: u64::from(rep),
            row: run_record::AlphaRow {
                window: 0,
                asked_at_s: 0.0,
                applied_at_s: applied_h.map(|h| h * 3600.0),
                tool: "raise".into(),
                alpha: None,
                latency_s: None,
                inference_s: 0.1,
                status: if applied_h.is_some() {
                    "applied".into()
                } else {
                    "rejected:out_of_bounds".into()
                },
                lever: Some(lever.into()),
                value: applied_h.map(|_| value),
            },
        }
    }

    #[test]
    fn a_levers_steps_hold_each_applied_value_and_skip_the_rest() {
        use child_args::Lever;
        let a = [
            decision(0, Some(2.0), "safety-weight", 0.6),
            decision(0, None, "safety-weight", 5.0),
            decision(0, Some(1.0), "safety-weight", 0.4),
            decision(0, Some(3.0), "alpha", 0.05),
        ];
        let steps = lever_steps(&a, &[0, 1], Lever::SafetyWeight, 4.0);
        assert_eq!(
            steps,
            vec![
                (
                    0,
                    vec![
                        (0.0, 0.2),
                        (1.0, 0.2),
                        (1.0, 0.4),
                        (2.0, 0.4),
                        (2.0, 0.6),
                        (4.0, 0.6)
                    ]
                ),
                (1, vec![(0.0, 0.2), (4.0, 0.2)]),
            ]
        );
    }
}
