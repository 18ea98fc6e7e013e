//! The headroom map's figure: per plant and learner (rows) and metric (columns) a panel with
//! one line per registered setting: its paired difference to the default (mean, 95 % CI) over
//! the band of ± its minimum detectable effect, and 0 marked. A setting whose interval lies
//! wholly outside 0 is drawn filled.

use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;

use super::{AGENTIC, BASELINE, ensure_font, err, range};

/// One setting's paired difference to the default on one metric.
#[derive(Debug, Clone, PartialEq)]
#[expect(missing_docs)]
pub struct Effect {
    pub setting: String,
    pub mean: f64,
    pub ci_lo: f64,
    pub ci_hi: f64,
    /// Minimum detectable effect (0 where there is none).
    pub mde: f64,
}

/// A panel's data: the plant and learner, the metric and each setting's effect in order.
#[derive(Debug, Clone, PartialEq)]
#[expect(missing_docs)]
pub struct EffectPanel {
    pub plant: String,
    pub learner: String,
    pub metric: &'static str,
    pub effects: Vec<Effect>,
}

/// Draws `headroom.png` and `.svg` into `dir` from `panels` (in rows of `columns`); returns
/// their name, or nothing when no panel has an effect to draw.
pub fn headroom(dir: &Path, panels: &[EffectPanel], columns: usize) -> anyhow::Result<Vec<String>> {
    if panels.iter().all(|p| p.effects.is_empty()) || columns == 0 {
        return Ok(Vec::new());
    }
    ensure_font()?;
    let rows = panels.len().div_ceil(columns);
    let settings = panels.iter().map(|p| p.effects.len()).max().unwrap_or(1);
    let height = (rows as u32) * (120 + 34 * settings as u32);
    save_both!(dir, "headroom", (700 * columns as u32, height), |r| {
        effect_panels(r, panels, columns)
    })?;
    Ok(vec!["headroom".to_owned()])
}

fn effect_panels<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    panels: &[EffectPanel],
    columns: usize,
) -> anyhow::Result<()> {
    root.fill(&WHITE).map_err(err)?;
    let areas = root.split_evenly((panels.len().div_ceil(columns), columns));
    for (area, p) in areas.iter().zip(panels) {
        if !p.effects.is_empty() {
            effect_panel(area, p)?;
        }
    }
    root.present().map_err(err)
}

/// One panel: settings top to bottom, the difference along x.
fn effect_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    p: &EffectPanel,
) -> anyhow::Result<()> {
    let n = p.effects.len();
    let xs = p
        .effects
        .iter()
        .flat_map(|e| [e.ci_lo, e.ci_hi, -e.mde, e.mde])
        .chain([0.0]);
    let (x0, x1) = range(xs, 0.08);
    // Setting k sits at y = n − 1 − k: the first at the top.
    let y_of = |k: usize| (n - 1 - k) as f64;
    let names: Vec<String> = p.effects.iter().map(|e| e.setting.clone()).collect();
    let label = move |v: &f64| {
        let k = v.round();
        if (v - k).abs() > 1e-6 || k < 0.0 || k as usize >= n {
            return String::new();
        }
        names[n - 1 - k as usize].clone()
    };
    let mut chart = ChartBuilder::on(area)
        .caption(
            format!("{}, {}: {}", p.plant, p.learner, p.metric),
            ("sans-serif", 16),
        )
        .margin(8)
        .x_label_area_size(36)
        .y_label_area_size(170)
        .build_cartesian_2d(x0..x1, -0.6..(n as f64 - 0.4))
        .map_err(err)?;
    chart
        .configure_mesh()
        .disable_y_mesh()
        .x_max_light_lines(0)
        .y_labels(n)
        .y_label_formatter(&label)
        .x_desc("setting − default (mean, 95 % CI; grey: ± MDE)")
        .draw()
        .map_err(err)?;
    chart
        .draw_series(p.effects.iter().enumerate().map(|(k, e)| {
            let y = y_of(k);
            Rectangle::new(
                [(-e.mde, y - 0.3), (e.mde, y + 0.3)],
                BLACK.mix(0.08).filled(),
            )
        }))
        .map_err(err)?;
    chart
        .draw_series([PathElement::new(
            [(0.0, -0.6), (0.0, n as f64 - 0.4)],
            BLACK.stroke_width(1),
        )])
        .map_err(err)?;
    chart
        .draw_series(p.effects.iter().enumerate().map(|(k, e)| {
            let y = y_of(k);
            PathElement::new([(e.ci_lo, y), (e.ci_hi, y)], BASELINE.stroke_width(2))
        }))
        .map_err(err)?;
    chart
        .draw_series(p.effects.iter().enumerate().map(|(k, e)| {
            let outside = e.ci_lo > 0.0 || e.ci_hi < 0.0;
            let style = if outside {
                AGENTIC.filled()
            } else {
                AGENTIC.stroke_width(2)
            };
            Circle::new((e.mean, y_of(k)), 5, style)
        }))
        .map_err(err)?;
    Ok(())
}
