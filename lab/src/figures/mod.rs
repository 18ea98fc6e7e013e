//! The lab's figures, each as PNG and SVG (plotters), drawn from plain data that the modules
//! computing it hand over: the experiment's figures (`experiment.rs`: which are drawn, from
//! [`FigureData`]), its time series (`series.rs`: episode length against iteration with the α
//! updates as dashed lines, the paper's figure; temperature with the orbit phase; α over time),
//! its decisions and runs (`runs.rs`: the decision latencies, the paper's bar chart; each
//! repetition's violations, episode length and CPU per arm, pairs joined by seed), the
//! dose-response panels (`dose.rs`, from [`Curve`]s), the sweep's heat maps and window plots
//! (`sweep.rs`, from [`CellDiff`]s), the learners' Pareto panels (`pareto.rs`, from
//! [`ParetoSet`]s) and the headroom map's effects (`headroom.rs`, from [`EffectPanel`]s). Every repetition is drawn (thin lines); counts are drawn on
//! integer ticks.
//!
//! This module holds what they share: the font, the colours of the two arms, the house style
//! of a chart and writing one figure as both files.
//!
//! Text needs a TrueType font: DejaVu Sans from Debian's `fonts-dejavu-core` (installed by
//! `scripts/bootstrap`), or the file named by `ASTREA_FONT`.

/// [`save`] with one drawing for both back ends: `$draw`, a closure over the drawing area, is
/// written once and compiled for each.
macro_rules! save_both {
    ($dir:expr, $name:expr, $size:expr, $draw:expr) => {
        $crate::figures::save($dir, $name, $size, $draw, $draw)
    };
}

mod dose;
mod experiment;
mod headroom;
mod pareto;
mod runs;
mod series;
mod sweep;

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use anyhow::{Context, anyhow};
use plotters::coord::Shift;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;

pub use dose::{Curve, dose_response};
pub use experiment::{FigureData, draw_all};
pub use headroom::{Effect, EffectPanel, headroom};
pub use pareto::{
    Formula as ParetoFormula, ParetoSet, Role as ParetoRole, SQRT_ABOVE_PER_DAY, pareto,
};
pub use series::{alpha_update_indices, mean_length_by_index};
pub use sweep::{CellDiff, sweep_figures};

const FONT_PATHS: [&str; 3] = [
    "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/TTF/DejaVuSans.ttf",
    "/usr/share/fonts/dejavu/DejaVuSans.ttf",
];
const SIZE: (u32, u32) = (1000, 500);
const BASELINE: RGBColor = RGBColor(31, 119, 180);
const AGENTIC: RGBColor = RGBColor(214, 39, 40);

fn font_path() -> Option<PathBuf> {
    if let Some(p) = std::env::var_os("ASTREA_FONT") {
        return Some(PathBuf::from(p));
    }
    FONT_PATHS.iter().map(PathBuf::from).find(|p| p.is_file())
}

/// Registers the font once; an error says how to get one.
fn ensure_font() -> anyhow::Result<()> {
    static DONE: OnceLock<Result<(), String>> = OnceLock::new();
    DONE.get_or_init(|| {
        let path = font_path().ok_or_else(|| {
            "no TrueType font for the figures: install fonts-dejavu-core \
             (apt-get install fonts-dejavu-core) or set ASTREA_FONT to a .ttf file"
                .to_owned()
        })?;
        let bytes =
            std::fs::read(&path).map_err(|e| format!("cannot read {}: {e}", path.display()))?;
        let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
        plotters::style::register_font("sans-serif", FontStyle::Normal, bytes)
            .map_err(|_| format!("{} is not a usable TrueType font", path.display()))
    })
    .clone()
    .map_err(|e| anyhow!(e))
}

fn err<E: std::fmt::Debug>(e: E) -> anyhow::Error {
    anyhow!("drawing: {e:?}")
}

type Chart<'a, DB> = ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// A chart with the house style: white background, caption, margins, labelled axes.
fn chart<'a, DB: DrawingBackend + 'a>(
    root: &'a DrawingArea<DB, Shift>,
    caption: String,
    x: std::ops::Range<f64>,
    y: std::ops::Range<f64>,
    descs: (&str, &str),
) -> anyhow::Result<Chart<'a, DB>> {
    chart_of(root, caption, x, y, descs, Ticks::default())
}

/// Which axes count things: their ticks are labelled at whole numbers only.
#[derive(Debug, Clone, Copy, Default)]
struct Ticks {
    int_x: bool,
    int_y: bool,
}

/// A tick label: `v` as a whole number when counting (blank between whole numbers), else
/// plotters' own.
fn tick(v: f64, int: bool) -> String {
    if !int {
        return format!("{}", (v * 1e6).round() / 1e6);
    }
    if (v - v.round()).abs() < 1e-9 {
        format!("{}", v.round() as i64)
    } else {
        String::new()
    }
}

/// [`chart`] with counted axes.
fn chart_of<'a, DB: DrawingBackend + 'a>(
    root: &'a DrawingArea<DB, Shift>,
    caption: String,
    x: std::ops::Range<f64>,
    y: std::ops::Range<f64>,
    (x_desc, y_desc): (&str, &str),
    ticks: Ticks,
) -> anyhow::Result<Chart<'a, DB>> {
    root.fill(&WHITE).map_err(err)?;
    let mut c = ChartBuilder::on(root)
        .caption(caption, ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(x, y)
        .map_err(err)?;
    let fx = move |v: &f64| tick(*v, ticks.int_x);
    let fy = move |v: &f64| tick(*v, ticks.int_y);
    c.configure_mesh()
        .x_desc(x_desc)
        .y_desc(y_desc)
        .x_label_formatter(&fx)
        .y_label_formatter(&fy)
        .draw()
        .map_err(err)?;
    Ok(c)
}

/// Draws the legend and writes the file.
fn finish<'a, DB: DrawingBackend + 'a>(
    c: &mut Chart<'a, DB>,
    root: &DrawingArea<DB, Shift>,
) -> anyhow::Result<()> {
    c.configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(err)?;
    root.present().map_err(err)
}

fn range(values: impl Iterator<Item = f64>, pad: f64) -> (f64, f64) {
    let (lo, hi) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
        (lo.min(v), hi.max(v))
    });
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    let span = (hi - lo).max(1e-9);
    (lo - pad * span, hi + pad * span)
}

/// The distinct repetitions, ascending.
fn reps_of(reps: impl Iterator<Item = u32>) -> Vec<u32> {
    let mut v: Vec<u32> = reps.collect();
    v.sort_unstable();
    v.dedup();
    v
}

/// Draws one figure as `<name>.png` and `<name>.svg` in `dir`, `size` pixels: `png` and `svg`
/// are the same drawing, on plotters' two back ends.
fn save(
    dir: &Path,
    name: &str,
    size: (u32, u32),
    png: impl FnOnce(&DrawingArea<BitMapBackend, Shift>) -> anyhow::Result<()>,
    svg: impl FnOnce(&DrawingArea<SVGBackend, Shift>) -> anyhow::Result<()>,
) -> anyhow::Result<()> {
    let png_path = dir.join(format!("{name}.png"));
    let svg_path = dir.join(format!("{name}.svg"));
    png(&BitMapBackend::new(&png_path, size).into_drawing_area())
        .with_context(|| format!("drawing {}", png_path.display()))?;
    svg(&SVGBackend::new(&svg_path, size).into_drawing_area())
        .with_context(|| format!("drawing {}", svg_path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counted_axes_are_labelled_at_whole_numbers_only() {
        assert_eq!(tick(3.0, true), "3");
        assert_eq!(tick(2.5, true), "");
        assert_eq!(tick(2.5, false), "2.5");
    }
}
