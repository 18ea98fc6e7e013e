//! The dose-response figure: per plant and metric a panel of the metric against fixed α (log
//! scale, mean and 95 % CI over seeds), automatic α's mean and CI as a band across it.

use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;

use super::{AGENTIC, BASELINE, Chart, ensure_font, err, range};

/// A metric's values against α on one plant: per fixed α (α, mean, 95 % CI low, high) over
/// seeds, and automatic α's (mean, low, high).
#[derive(Debug, Clone, PartialEq)]
#[expect(missing_docs)]
pub struct Curve {
    pub plant: String,
    pub metric: &'static str,
    /// Per fixed α.
    pub points: Vec<(f64, f64, f64, f64)>,
    /// Automatic α.
    pub auto: Option<(f64, f64, f64)>,
}

/// A panel per plant (rows) and metric (columns), the legend in the first.
fn dose_panels<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    curves: &[Curve],
) -> anyhow::Result<()> {
    root.fill(&WHITE).map_err(err)?;
    let plants: Vec<&str> = {
        let mut p: Vec<&str> = curves.iter().map(|c| c.plant.as_str()).collect();
        p.dedup();
        p
    };
    let metrics: Vec<&str> = {
        let mut m: Vec<&str> = Vec::new();
        for c in curves
            .iter()
            .filter(|c| !c.points.is_empty() || c.auto.is_some())
        {
            if !m.contains(&c.metric) {
                m.push(c.metric);
            }
        }
        m
    };
    let areas = root.split_evenly((plants.len().max(1), metrics.len().max(1)));
    for (i, plant) in plants.iter().enumerate() {
        for (j, metric) in metrics.iter().enumerate() {
            let area = &areas[i * metrics.len() + j];
            if let Some(c) = curves
                .iter()
                .find(|c| c.plant == *plant && c.metric == *metric)
            {
                dose_panel(area, c, i == 0 && j == 0)?;
            }
        }
    }
    root.present().map_err(err)
}

/// One metric against α (log scale) on one plant: each fixed α's mean with its CI, automatic
/// α's mean and CI as a band; with the `legend` in the first panel.
fn dose_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    c: &Curve,
    legend: bool,
) -> anyhow::Result<()> {
    let xs = c.points.iter().map(|p| p.0.log10());
    let (x0, x1) = range(xs, 0.08);
    let ys = c
        .points
        .iter()
        .flat_map(|p| [p.2, p.3])
        .chain(c.auto.iter().flat_map(|a| [a.1, a.2]));
    let (y0, y1) = range(ys, 0.1);
    let mut chart = ChartBuilder::on(area)
        .caption(format!("{}: {}", c.plant, c.metric), ("sans-serif", 16))
        .margin(8)
        .x_label_area_size(30)
        .y_label_area_size(50)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc("α (log scale)")
        .x_label_formatter(&|v| format!("{:.2}", 10f64.powf(*v)))
        .draw()
        .map_err(err)?;
    if let Some(auto) = c.auto {
        auto_band(&mut chart, auto, (x0, x1))?;
    }
    chart
        .draw_series(c.points.iter().map(|&(a, _, lo, hi)| {
            PathElement::new([(a.log10(), lo), (a.log10(), hi)], AGENTIC.stroke_width(1))
        }))
        .map_err(err)?;
    chart
        .draw_series(LineSeries::new(
            c.points.iter().map(|p| (p.0.log10(), p.1)),
            AGENTIC.stroke_width(2),
        ))
        .map_err(err)?
        .label("fixed α (mean, 95 % CI)")
        .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], AGENTIC));
    if legend {
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()
            .map_err(err)?;
    }
    Ok(())
}

/// Automatic α's (mean, CI low, high) across the panel, from `x.0` to `x.1`.
fn auto_band<DB: DrawingBackend>(
    chart: &mut Chart<'_, DB>,
    (m, lo, hi): (f64, f64, f64),
    (x0, x1): (f64, f64),
) -> anyhow::Result<()> {
    chart
        .draw_series([Rectangle::new(
            [(x0, lo), (x1, hi)],
            BASELINE.mix(0.15).filled(),
        )])
        .map_err(err)?;
    chart
        .draw_series(LineSeries::new(
            [(x0, m), (x1, m)],
            BASELINE.stroke_width(2),
        ))
        .map_err(err)?
        .label("automatic α (95 % CI)")
        .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], BASELINE));
    Ok(())
}

/// Draws the dose-response figure (`dose_response.png`, `.svg`) into `dir`: each metric against
/// fixed α per plant, automatic α as a band; returns its name.
pub fn dose_response(dir: &Path, curves: &[Curve]) -> anyhow::Result<Vec<String>> {
    if curves.iter().all(|c| c.points.is_empty()) {
        return Ok(Vec::new());
    }
    ensure_font()?;
    save_both!(dir, "dose_response", (1400, 700), |r| dose_panels(
        r, curves
    ))?;
    Ok(vec!["dose_response".to_owned()])
}
