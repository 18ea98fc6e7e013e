//! The experiment's single decisions and single runs: the decision latencies (the paper's bar
//! chart, one repetition's bars over every repetition's dots) and each repetition's
//! violations, episode length and CPU per arm, the two runs of a seed joined.

use plotters::coord::Shift;
use plotters::prelude::*;

use super::{AGENTIC, BASELINE, FigureData, Ticks, chart_of, err, finish, range, reps_of, tick};
use crate::collect::RunRow;
use crate::spec::Arm;

pub(super) fn latency<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    d: &FigureData,
) -> anyhow::Result<()> {
    let reps = reps_of(d.alpha.iter().map(|a| a.rep));
    let per_rep: Vec<Vec<f64>> = reps
        .iter()
        .map(|r| {
            d.alpha
                .iter()
                .filter(|a| a.rep == *r)
                .filter_map(|a| a.row.latency_s)
                .collect()
        })
        .collect();
    let bars: Vec<f64> = per_rep.first().cloned().unwrap_or_default();
    let rep = reps.first().copied().unwrap_or(0);
    let window_s = d.window_min * 60.0;
    let y_max = per_rep.iter().flatten().copied().fold(window_s, f64::max) * 1.1;
    let n = per_rep.iter().map(Vec::len).max().unwrap_or(0).max(1) as f64;
    let mut chart = chart_of(
        root,
        format!(
            "{}: decision latency, asked → applied (bars: repetition {rep}; dots: every repetition)",
            d.scenario
        ),
        0.0..n,
        0.0..y_max,
        ("decision", "latency, mission s"),
        Ticks {
            int_x: true,
            int_y: false,
        },
    )?;
    chart
        .draw_series(bars.iter().enumerate().map(|(i, v)| {
            let x = i as f64;
            Rectangle::new([(x + 0.15, 0.0), (x + 0.85, *v)], AGENTIC.mix(0.8).filled())
        }))
        .map_err(err)?
        .label("latency")
        .legend(|(x, y)| Rectangle::new([(x, y - 5), (x + 15, y + 5)], AGENTIC.filled()));
    chart
        .draw_series(per_rep.iter().flat_map(|v| {
            v.iter()
                .enumerate()
                .map(|(i, l)| Circle::new((i as f64 + 0.5, *l), 3, BLACK.mix(0.6).filled()))
        }))
        .map_err(err)?;
    chart
        .draw_series(DashedLineSeries::new(
            [(0.0, window_s), (n, window_s)],
            8,
            4,
            BLACK.stroke_width(1),
        ))
        .map_err(err)?
        .label("window length")
        .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], BLACK));
    finish(&mut chart, root)
}

/// Each repetition's violations, mean episode length and CPU per arm: a dot per run, baseline
/// at the left and agentic at the right of each panel, the two runs of one seed joined.
pub(super) fn repetitions<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    d: &FigureData,
) -> anyhow::Result<()> {
    root.fill(&WHITE).map_err(err)?;
    let panels = root.split_evenly((1, 3));
    type Metric = fn(&RunRow) -> f64;
    let metrics: [(&str, Metric, bool); 3] = [
        ("violations", |r| r.violations as f64, true),
        ("mean episode length, steps", |r| r.episode_steps, false),
        ("CPU %, f/f_max", |r| r.cpu_util_pct, false),
    ];
    for (panel, (name, value, int)) in panels.iter().zip(metrics) {
        let (lo, hi) = range(d.runs.iter().map(value), 0.1);
        let lo = if int { lo.floor().max(0.0) } else { lo };
        let hi = if int { hi.ceil() } else { hi };
        let mut c = ChartBuilder::on(panel)
            .caption(format!("{}: {name}", d.scenario), ("sans-serif", 16))
            .margin(10)
            .x_label_area_size(30)
            .y_label_area_size(50)
            .build_cartesian_2d(-0.5..1.5f64, lo..hi)
            .map_err(err)?;
        let fx = |v: &f64| match tick(*v, true).as_str() {
            "0" => "baseline".to_owned(),
            "1" => "agentic".to_owned(),
            _ => String::new(),
        };
        let fy = move |v: &f64| tick(*v, int);
        c.configure_mesh()
            .disable_x_mesh()
            .x_labels(3)
            .x_label_formatter(&fx)
            .y_label_formatter(&fy)
            .draw()
            .map_err(err)?;
        let of = |arm: Arm| d.runs.iter().filter(move |r| r.arm == arm);
        for b in of(Arm::Baseline) {
            if let Some(g) = of(Arm::Agentic).find(|g| g.seed == b.seed) {
                c.draw_series(LineSeries::new(
                    [(0.0, value(b)), (1.0, value(g))],
                    RGBColor(150, 150, 150).stroke_width(1),
                ))
                .map_err(err)?;
            }
        }
        for (arm, x, colour) in [(Arm::Baseline, 0.0, BASELINE), (Arm::Agentic, 1.0, AGENTIC)] {
            c.draw_series(of(arm).map(|r| Circle::new((x, value(r)), 4, colour.filled())))
                .map_err(err)?;
        }
    }
    root.present().map_err(err)
}
