//! The experiment's figures, each as PNG and SVG (plotters): episode length against iteration
//! with the α updates as dashed lines (the paper's figure), temperature with the orbit phase,
//! α over time, the decision latencies (the paper's bar chart), and each repetition's
//! violations, episode length and CPU per arm, pairs joined by seed. Every repetition is drawn
//! (thin lines); counts are drawn on integer ticks.
//!
//! Text needs a TrueType font: DejaVu Sans from Debian's `fonts-dejavu-core` (installed by
//! `scripts/bootstrap`), or the file named by `ASTREA_FONT`.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use anyhow::{Context, anyhow};
use plotters::coord::Shift;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;

use crate::collect::{MergedAlpha, MergedEpisode, MergedTelemetry, RunRow};
use crate::spec::{Arm, fmt_num};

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

/// What the figures are drawn from.
#[derive(Debug, Clone)]
pub struct FigureData<'a> {
    /// Scenario name, for titles.
    pub scenario: &'a str,
    /// Thermal limit, °C.
    pub limit_c: f64,
    /// Window, minutes.
    pub window_min: f64,
    /// Merged episodes.
    pub episodes: &'a [MergedEpisode],
    /// Merged decisions.
    pub alpha: &'a [MergedAlpha],
    /// Merged telemetry.
    pub telemetry: &'a [MergedTelemetry],
    /// One row per finished run.
    pub runs: &'a [RunRow],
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

fn episode_length<DB: DrawingBackend>(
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

fn temperature<DB: DrawingBackend>(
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
    let (y_lo, y_hi) = range(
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
        y_lo..y_hi,
        ("mission time, h", "°C"),
    )?;
    let phase: Vec<&MergedTelemetry> = if base.is_empty() { &agentic } else { &base }
        .iter()
        .copied()
        .filter(|t| t.rep == rep)
        .collect();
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
    for (pts, colour, name) in [
        (&base, BASELINE, "baseline"),
        (&agentic, AGENTIC, "agentic"),
    ] {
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

fn alpha_over_time<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    d: &FigureData,
) -> anyhow::Result<()> {
    let x_max = d
        .telemetry
        .iter()
        .map(|t| t.row.time_s / 3600.0)
        .fold(0.1, f64::max);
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

fn latency<DB: DrawingBackend>(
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

/// The distinct repetitions, ascending.
fn reps_of(reps: impl Iterator<Item = u32>) -> Vec<u32> {
    let mut v: Vec<u32> = reps.collect();
    v.sort_unstable();
    v.dedup();
    v
}

/// Each repetition's violations, mean episode length and CPU per arm: a dot per run, baseline
/// at the left and agentic at the right of each panel, the two runs of one seed joined.
fn repetitions<DB: DrawingBackend>(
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

macro_rules! both {
    ($dir:expr, $name:expr, $f:ident, $data:expr) => {{
        let png = $dir.join(format!("{}.png", $name));
        let svg = $dir.join(format!("{}.svg", $name));
        $f(&BitMapBackend::new(&png, SIZE).into_drawing_area(), $data)
            .with_context(|| format!("drawing {}", png.display()))?;
        $f(&SVGBackend::new(&svg, SIZE).into_drawing_area(), $data)
            .with_context(|| format!("drawing {}", svg.display()))?;
    }};
}

fn dose_panels<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    curves: &[crate::dose::Curve],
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
            let Some(c) = curves
                .iter()
                .find(|c| c.plant == *plant && c.metric == *metric)
            else {
                continue;
            };
            let xs = c.points.iter().map(|p| p.0.log10());
            let (x0, x1) = range(xs, 0.08);
            let ys = c
                .points
                .iter()
                .flat_map(|p| [p.2, p.3])
                .chain(c.auto.iter().flat_map(|a| [a.1, a.2]));
            let (y0, y1) = range(ys, 0.1);
            let mut chart = ChartBuilder::on(area)
                .caption(format!("{plant}: {metric}"), ("sans-serif", 16))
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
            if let Some((m, lo, hi)) = c.auto {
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
            if i == 0 && j == 0 {
                chart
                    .configure_series_labels()
                    .background_style(WHITE.mix(0.8))
                    .border_style(BLACK)
                    .draw()
                    .map_err(err)?;
            }
        }
    }
    root.present().map_err(err)
}

/// Draws the dose-response figure (`dose_response.png`, `.svg`) into `dir`: each metric against
/// fixed α per plant, automatic α as a band; returns its name.
pub fn dose_response(dir: &Path, curves: &[crate::dose::Curve]) -> anyhow::Result<Vec<String>> {
    if curves.iter().all(|c| c.points.is_empty()) {
        return Ok(Vec::new());
    }
    ensure_font()?;
    let png = dir.join("dose_response.png");
    let svg = dir.join("dose_response.svg");
    let size = (1400, 700);
    dose_panels(&BitMapBackend::new(&png, size).into_drawing_area(), curves)
        .with_context(|| format!("drawing {}", png.display()))?;
    dose_panels(&SVGBackend::new(&svg, size).into_drawing_area(), curves)
        .with_context(|| format!("drawing {}", svg.display()))?;
    Ok(vec!["dose_response".to_owned()])
}

/// One heat map: the mean paired difference of `metric` over window × latency, the 95 % CI in
/// each cell.
fn heat_map<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    (title, metric): (&str, &str),
    cells: &[&crate::sweep::report::CellRow],
) -> anyhow::Result<()> {
    use plotters::coord::ranged1d::SegmentValue;
    root.fill(&WHITE).map_err(err)?;
    let mine: Vec<&&crate::sweep::report::CellRow> =
        cells.iter().filter(|c| c.metric == metric).collect();
    let mut windows: Vec<f64> = mine.iter().map(|c| c.window_min).collect();
    windows.sort_by(f64::total_cmp);
    windows.dedup();
    let mut latencies: Vec<&str> = Vec::new();
    for c in &mine {
        if !latencies.contains(&c.latency.as_str()) {
            latencies.push(c.latency.as_str());
        }
    }
    let (nx, ny) = (windows.len() as i32, latencies.len() as i32);
    let scale = mine
        .iter()
        .filter_map(|c| c.mean_diff)
        .fold(0.0f64, |m, v| m.max(v.abs()))
        .max(1e-9);
    let mut chart = ChartBuilder::on(root)
        .caption(
            format!("{title}: {metric}, agentic − baseline (mean [95 % CI])"),
            ("sans-serif", 18),
        )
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
    for c in &mine {
        let (Some(x), Some(y)) = (
            windows.iter().position(|w| *w == c.window_min),
            latencies.iter().position(|l| *l == c.latency),
        ) else {
            continue;
        };
        let (x, y) = (x as i32, y as i32);
        let colour = match c.mean_diff {
            None => RGBColor(220, 220, 220),
            Some(v) => {
                let t = (v / scale).clamp(-1.0, 1.0);
                let fade = |full: u8| (255.0 - (255.0 - f64::from(full)) * t.abs()) as u8;
                if t >= 0.0 {
                    RGBColor(255, fade(AGENTIC.1), fade(AGENTIC.2))
                } else {
                    RGBColor(fade(BASELINE.0), fade(BASELINE.1), 255)
                }
            }
        };
        chart
            .draw_series([Rectangle::new(
                [
                    (SegmentValue::Exact(x), SegmentValue::Exact(y)),
                    (SegmentValue::Exact(x + 1), SegmentValue::Exact(y + 1)),
                ],
                colour.filled(),
            )])
            .map_err(err)?;
        let text = match (c.mean_diff, c.ci_lo, c.ci_hi) {
            (Some(m), Some(lo), Some(hi)) => vec![
                format!("{m:+.1}"),
                format!("[{lo:+.1}, {hi:+.1}]"),
                format!("n = {}", c.pairs),
            ],
            (Some(m), _, _) => vec![format!("{m:+.1}"), format!("n = {}", c.pairs)],
            _ => vec!["no pair".to_owned()],
        };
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
    }
    root.present().map_err(err)
}

/// One line plot: a metric's paired difference against the window, one line per latency.
fn against_window<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    (title, metric): (&str, &str),
    cells: &[&crate::sweep::report::CellRow],
) -> anyhow::Result<()> {
    let mine: Vec<&&crate::sweep::report::CellRow> = cells
        .iter()
        .filter(|c| c.metric == metric && c.mean_diff.is_some())
        .collect();
    let (x0, x1) = range(mine.iter().map(|c| c.window_min), 0.05);
    let (y0, y1) = range(
        mine.iter()
            .flat_map(|c| [c.ci_lo.or(c.mean_diff), c.ci_hi.or(c.mean_diff)])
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
    let mut latencies: Vec<&str> = Vec::new();
    for c in &mine {
        if !latencies.contains(&c.latency.as_str()) {
            latencies.push(c.latency.as_str());
        }
    }
    for (k, lat) in latencies.iter().enumerate() {
        let colour = Palette99::pick(k).to_rgba();
        let mut pts: Vec<(f64, f64, Option<f64>, Option<f64>)> = mine
            .iter()
            .filter(|c| c.latency == *lat)
            .filter_map(|c| Some((c.window_min, c.mean_diff?, c.ci_lo, c.ci_hi)))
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
/// of violations and episode steps over window × latency, and each metric against the window.
pub fn sweep_figures(
    dir: &Path,
    k: usize,
    title: &str,
    cells: &[&crate::sweep::report::CellRow],
) -> anyhow::Result<Vec<String>> {
    if cells.iter().all(|c| c.mean_diff.is_none()) {
        return Ok(Vec::new());
    }
    ensure_font()?;
    let mut names = Vec::new();
    let mut draw = |name: String,
                    f: &dyn Fn(&DrawingArea<BitMapBackend, Shift>) -> anyhow::Result<()>,
                    g: &dyn Fn(&DrawingArea<SVGBackend, Shift>) -> anyhow::Result<()>|
     -> anyhow::Result<()> {
        let png = dir.join(format!("{name}.png"));
        let svg = dir.join(format!("{name}.svg"));
        f(&BitMapBackend::new(&png, SIZE).into_drawing_area())
            .with_context(|| format!("drawing {}", png.display()))?;
        g(&SVGBackend::new(&svg, SIZE).into_drawing_area())
            .with_context(|| format!("drawing {}", svg.display()))?;
        names.push(name);
        Ok(())
    };
    for (metric, stem) in [
        ("violations", "violations"),
        ("episode steps", "episode_steps"),
    ] {
        draw(
            format!("heatmap_{stem}_{k}"),
            &|r| heat_map(r, (title, metric), cells),
            &|r| heat_map(r, (title, metric), cells),
        )?;
    }
    for (metric, stem, _) in crate::sweep::report::METRICS {
        if cells
            .iter()
            .any(|c| c.metric == metric && c.mean_diff.is_some())
        {
            draw(
                format!("window_{stem}_{k}"),
                &|r| against_window(r, (title, metric), cells),
                &|r| against_window(r, (title, metric), cells),
            )?;
        }
    }
    Ok(names)
}

/// Draws every figure into `dir`; returns their names (without extension).
pub fn draw_all(dir: &Path, d: &FigureData) -> anyhow::Result<Vec<String>> {
    ensure_font()?;
    both!(dir, "episode_length", episode_length, d);
    both!(dir, "temperature", temperature, d);
    both!(dir, "alpha", alpha_over_time, d);
    let mut names = vec![
        "episode_length".to_owned(),
        "temperature".to_owned(),
        "alpha".to_owned(),
    ];
    if d.alpha.iter().any(|a| a.row.latency_s.is_some()) {
        both!(dir, "latency", latency, d);
        names.push("latency".to_owned());
    }
    if !d.runs.is_empty() {
        both!(dir, "repetitions", repetitions, d);
        names.push("repetitions".to_owned());
    }
    Ok(names)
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
    fn counted_axes_are_labelled_at_whole_numbers_only() {
        assert_eq!(tick(3.0, true), "3");
        assert_eq!(tick(2.5, true), "");
        assert_eq!(tick(2.5, false), "2.5");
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
            },
        };
        assert_eq!(alpha_update_indices(&e, &[a]), vec![2.0]);
    }
}
