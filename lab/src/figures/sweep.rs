//! The sweep's figures, per group of cells that differ only in window and latency: heat maps of
//! the mean paired difference over window × latency (the 95 % CI in each cell), and each
//! metric's paired difference against the window, one line per latency model.

use std::path::Path;

use plotters::coord::Shift;
use plotters::coord::ranged1d::{SegmentValue, SegmentedCoord};
use plotters::coord::types::RangedCoordi32;
use plotters::prelude::*;

use super::{AGENTIC, BASELINE, SIZE, chart, ensure_font, err, finish, range};
use crate::spec::fmt_num;

/// One cell's paired difference in one metric, agentic − baseline, as the sweep's figures draw
/// it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CellDiff<'a> {
    /// The metric's name, as the report's tables name it (`violations`, `episode steps`, …).
    pub metric: &'a str,
    /// The cell's supervisor window, minutes: a heat map's columns, the line plots' x axis.
    pub window_min: f64,
    /// The cell's latency model (`paper`, `fixed:0`, …): a heat map's rows, one line each in
    /// the line plots.
    pub latency: &'a str,
    /// Pairs counted, written in the cell of a heat map.
    pub pairs: usize,
    /// The mean difference; None without a pair (a grey cell, no point).
    pub mean: Option<f64>,
    /// The 95 % CI's low end; None with fewer than two pairs or no variance.
    pub lo: Option<f64>,
    /// The 95 % CI's high end; None as `lo`.
    pub hi: Option<f64>,
}

/// A heat map's chart: one segment per window (x) and per latency model (y).
type HeatChart<'a, DB> = ChartContext<
    'a,
    DB,
    Cartesian2d<SegmentedCoord<RangedCoordi32>, SegmentedCoord<RangedCoordi32>>,
>;

/// One heat map: the mean paired difference of `metric` over window × latency, the 95 % CI in
/// each cell.
fn heat_map<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    (title, metric): (&str, &str),
    cells: &[CellDiff<'_>],
) -> anyhow::Result<()> {
    root.fill(&WHITE).map_err(err)?;
    let mine: Vec<&CellDiff<'_>> = cells.iter().filter(|c| c.metric == metric).collect();
    let mut windows: Vec<f64> = mine.iter().map(|c| c.window_min).collect();
    windows.sort_by(f64::total_cmp);
    windows.dedup();
    let latencies = latencies_of(&mine);
    let scale = mine
        .iter()
        .filter_map(|c| c.mean)
        .fold(0.0f64, |m, v| m.max(v.abs()))
        .max(1e-9);
    let caption = format!("{title}: {metric}, agentic − baseline (mean [95 % CI])");
    let mut chart = heat_chart(root, caption, &windows, &latencies)?;
    for c in &mine {
        let (Some(x), Some(y)) = (
            windows.iter().position(|w| *w == c.window_min),
            latencies.iter().position(|l| *l == c.latency),
        ) else {
            continue;
        };
        heat_cell(&mut chart, (x as i32, y as i32), c, scale)?;
    }
    root.present().map_err(err)
}

/// The latency models of `cells`, in the order they first appear.
fn latencies_of<'a>(cells: &[&CellDiff<'a>]) -> Vec<&'a str> {
    let mut latencies: Vec<&str> = Vec::new();
    for c in cells {
        if !latencies.contains(&c.latency) {
            latencies.push(c.latency);
        }
    }
    latencies
}

/// The heat map's chart, its axes labelled with the windows and the latency models.
fn heat_chart<'a, DB: DrawingBackend>(
    root: &'a DrawingArea<DB, Shift>,
    caption: String,
    windows: &[f64],
    latencies: &[&str],
) -> anyhow::Result<HeatChart<'a, DB>> {
    let (nx, ny) = (windows.len() as i32, latencies.len() as i32);
    let mut chart = ChartBuilder::on(root)
        .caption(caption, ("sans-serif", 18))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(90)
        .build_cartesian_2d((0..nx - 1).into_segmented(), (0..ny - 1).into_segmented())
        .map_err(err)?;
    let label = |v: &SegmentValue<i32>, names: &dyn Fn(usize) -> String| match v {
        SegmentValue::CenterOf(i) => names(*i as usize),
        _ => String::new(),
    };
    let wname = |i: usize| {
        windows
            .get(i)
            .map_or_else(String::new, |w| format!("{} min", fmt_num(*w)))
    };
    let lname = |i: usize| {
        latencies
            .get(i)
            .map_or_else(String::new, |l| (*l).to_owned())
    };
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc("window")
        .y_desc("latency model")
        .x_label_formatter(&|v| label(v, &wname))
        .y_label_formatter(&|v| label(v, &lname))
        .draw()
        .map_err(err)?;
    Ok(chart)
}

/// One cell of a heat map at segment `(x, y)`: coloured by its mean difference (`scale`: the
/// largest in the map, full colour), with its mean, CI and pairs written in it.
fn heat_cell<DB: DrawingBackend>(
    chart: &mut HeatChart<'_, DB>,
    (x, y): (i32, i32),
    c: &CellDiff<'_>,
    scale: f64,
) -> anyhow::Result<()> {
    chart
        .draw_series([Rectangle::new(
            [
                (SegmentValue::Exact(x), SegmentValue::Exact(y)),
                (SegmentValue::Exact(x + 1), SegmentValue::Exact(y + 1)),
            ],
            diff_colour(c.mean, scale).filled(),
        )])
        .map_err(err)?;
    let text = cell_text(c);
    let centre = (SegmentValue::CenterOf(x), SegmentValue::CenterOf(y));
    let lines = text.len() as i32;
    chart
        .draw_series(text.into_iter().enumerate().map(|(k, t)| {
            EmptyElement::at(centre.clone())
                + Text::new(
                    t,
                    (-40, 18 * (k as i32) - 9 * lines),
                    ("sans-serif", 15).into_font(),
                )
        }))
        .map_err(err)?;
    Ok(())
}

/// A mean difference's colour: the agentic arm's red above 0, the baseline's blue below, as
/// strong as the difference is against `scale`; grey without a pair.
fn diff_colour(mean: Option<f64>, scale: f64) -> RGBColor {
    let Some(v) = mean else {
        return RGBColor(220, 220, 220);
    };
    let t = (v / scale).clamp(-1.0, 1.0);
    let fade = |full: u8| (255.0 - (255.0 - f64::from(full)) * t.abs()) as u8;
    if t >= 0.0 {
        RGBColor(255, fade(AGENTIC.1), fade(AGENTIC.2))
    } else {
        RGBColor(fade(BASELINE.0), fade(BASELINE.1), 255)
    }
}

/// The lines written in a heat map's cell: the mean, its CI where there is one, and the pairs.
fn cell_text(c: &CellDiff<'_>) -> Vec<String> {
    match (c.mean, c.lo, c.hi) {
        (Some(m), Some(lo), Some(hi)) => vec![
            format!("{m:+.1}"),
            format!("[{lo:+.1}, {hi:+.1}]"),
            format!("n = {}", c.pairs),
        ],
        (Some(m), _, _) => vec![format!("{m:+.1}"), format!("n = {}", c.pairs)],
        _ => vec!["no pair".to_owned()],
    }
}

/// One line plot: a metric's paired difference against the window, one line per latency.
fn against_window<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    (title, metric): (&str, &str),
    cells: &[CellDiff<'_>],
) -> anyhow::Result<()> {
    let mine: Vec<&CellDiff<'_>> = cells
        .iter()
        .filter(|c| c.metric == metric && c.mean.is_some())
        .collect();
    let (x0, x1) = range(mine.iter().map(|c| c.window_min), 0.05);
    let (y0, y1) = range(
        mine.iter()
            .flat_map(|c| [c.lo.or(c.mean), c.hi.or(c.mean)])
            .flatten()
            .chain([0.0]),
        0.1,
    );
    let mut chart = chart(
        root,
        format!("{title}: {metric}, agentic − baseline against the window"),
        x0..x1,
        y0..y1,
        ("window, min", "agentic − baseline (mean, 95 % CI)"),
    )?;
    chart
        .draw_series(LineSeries::new(
            [(x0, 0.0), (x1, 0.0)],
            BLACK.stroke_width(1),
        ))
        .map_err(err)?;
    for (k, lat) in latencies_of(&mine).iter().enumerate() {
        let colour = Palette99::pick(k).to_rgba();
        let mut pts: Vec<(f64, f64, Option<f64>, Option<f64>)> = mine
            .iter()
            .filter(|c| c.latency == *lat)
            .filter_map(|c| Some((c.window_min, c.mean?, c.lo, c.hi)))
            .collect();
        pts.sort_by(|a, b| a.0.total_cmp(&b.0));
        chart
            .draw_series(pts.iter().filter_map(|&(x, _, lo, hi)| {
                Some(PathElement::new(
                    [(x, lo?), (x, hi?)],
                    colour.stroke_width(1),
                ))
            }))
            .map_err(err)?;
        chart
            .draw_series(LineSeries::new(
                pts.iter().map(|p| (p.0, p.1)),
                colour.stroke_width(2),
            ))
            .map_err(err)?
            .label(format!("latency {lat}"))
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], colour));
    }
    finish(&mut chart, root)
}

/// The figures of one group of a sweep's cells (`k` numbers the group in file names): heat maps
/// of violations and episode steps over window × latency, and each of `metrics` (name, file-name
/// stem) that has a pair against the window.
pub fn sweep_figures(
    dir: &Path,
    k: usize,
    title: &str,
    cells: &[CellDiff<'_>],
    metrics: &[(&str, &str)],
) -> anyhow::Result<Vec<String>> {
    if cells.iter().all(|c| c.mean.is_none()) {
        return Ok(Vec::new());
    }
    ensure_font()?;
    let mut names = Vec::new();
    for (metric, stem) in [
        ("violations", "violations"),
        ("episode steps", "episode_steps"),
    ] {
        let name = format!("heatmap_{stem}_{k}");
        save_both!(dir, &name, SIZE, |r| heat_map(r, (title, metric), cells))?;
        names.push(name);
    }
    for &(metric, stem) in metrics {
        if cells.iter().any(|c| c.metric == metric && c.mean.is_some()) {
            let name = format!("window_{stem}_{k}");
            save_both!(dir, &name, SIZE, |r| against_window(
                r,
                (title, metric),
                cells
            ))?;
            names.push(name);
        }
    }
    Ok(names)
}
