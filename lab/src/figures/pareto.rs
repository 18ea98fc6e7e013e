//! The learners' Pareto figure (`astrea learners`): per plant (rows) and CPU formula (columns)
//! a panel of violations a day against CPU %, every seed of every controller a point (colour
//! and marker per controller), each controller's mean a cross, and in each panel the frontier
//! of the oracle that maximises that panel's formula: a line through that oracle's mean at each
//! noise margin, labelled with the margin (the other margins' seeds in grey). The
//! violations axis is a square-root scale when some seed has more than
//! [`SQRT_ABOVE_PER_DAY`] a day (the learners' hundreds beside the oracle's zeros), which the
//! panel's caption says.

use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;

use super::{Chart, ensure_font, err, range};

/// Violations a day above which a panel's violations axis is a square-root scale.
pub const SQRT_ABOVE_PER_DAY: f64 = 20.0;

/// What drew a point set.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    /// A learner (filled circles).
    Learner,
    /// A non-learning baseline on the readings (filled triangles).
    Baseline,
    /// The oracle, environment held, at a noise margin (hollow circles; the default margin in
    /// its own colour, the frontier's other margins in grey).
    Oracle,
    /// The oracle that knows the environment's future (hollow triangles).
    OracleFuture,
}

/// A CPU formula: a panel's x axis, and what an oracle maximises.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Formula {
    /// f/f_max.
    Ratio,
    /// (f − f_min)/(f_max − f_min).
    Range,
}

/// One controller's runs on one plant.
#[derive(Debug, Clone, PartialEq)]
#[expect(missing_docs)]
pub struct ParetoSet {
    pub plant: String,
    pub controller: String,
    pub role: Role,
    /// The oracle's noise margin, σ (the frontier's order and labels).
    pub margin_sd: Option<f64>,
    /// Whether this is an oracle at its default margin (drawn in its own colour in every
    /// panel; an oracle at another margin is drawn in grey in its formula's panel only).
    pub default_oracle: bool,
    /// The formula an oracle maximises (the panel of its frontier).
    pub maximises: Option<Formula>,
    /// Every seed's (CPU % f/f_max, CPU % range, violations a day).
    pub points: Vec<(f64, Option<f64>, f64)>,
}

/// The colours of the point sets, in the order of the sets (the frontier's grey aside).
const PALETTE: [RGBColor; 10] = [
    RGBColor(214, 39, 40),
    RGBColor(255, 127, 14),
    RGBColor(188, 189, 34),
    RGBColor(148, 103, 189),
    RGBColor(31, 119, 180),
    RGBColor(44, 160, 44),
    RGBColor(0, 0, 0),
    RGBColor(23, 190, 207),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
];
const GREY: RGBColor = RGBColor(150, 150, 150);

/// A panel's formula: which, its name, and a point's x.
type Panel = (
    Formula,
    &'static str,
    fn(&(f64, Option<f64>, f64)) -> Option<f64>,
);
const PANELS: [Panel; 2] = [
    (Formula::Ratio, "CPU % (f/f_max)", |p| Some(p.0)),
    (Formula::Range, "CPU % (range)", |p| p.1),
];

/// Whether a set is drawn in grey: the oracle at a margin of the frontier other than its
/// default.
fn is_frontier_only(s: &ParetoSet) -> bool {
    s.role == Role::Oracle && !s.default_oracle
}

/// Whether a set belongs in the panel of `formula`: every controller, but an oracle at a
/// margin other than its default only in its own formula's panel.
fn in_panel(s: &ParetoSet, formula: Formula) -> bool {
    !is_frontier_only(s) || s.maximises == Some(formula)
}

/// Each set's colour: grey for the frontier's other margins, else the palette in order.
fn colours(sets: &[&ParetoSet]) -> Vec<RGBColor> {
    let mut k = 0;
    sets.iter()
        .map(|s| {
            if is_frontier_only(s) {
                GREY
            } else {
                k += 1;
                PALETTE[(k - 1) % PALETTE.len()]
            }
        })
        .collect()
}

/// The mean of (x, y) over the points that have an x.
fn mean_of(points: &[(f64, f64)]) -> Option<(f64, f64)> {
    (!points.is_empty()).then(|| {
        let n = points.len() as f64;
        (
            points.iter().map(|p| p.0).sum::<f64>() / n,
            points.iter().map(|p| p.1).sum::<f64>() / n,
        )
    })
}

/// One set's points in a panel: (x by the panel's formula, y on the panel's scale).
fn xy(s: &ParetoSet, panel: Panel, sqrt: bool) -> Vec<(f64, f64)> {
    s.points
        .iter()
        .filter_map(|p| Some((panel.2(p)?, if sqrt { p.2.sqrt() } else { p.2 })))
        .collect()
}

/// A panel per plant (rows) and CPU formula (columns).
fn panels<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    sets: &[ParetoSet],
) -> anyhow::Result<()> {
    root.fill(&WHITE).map_err(err)?;
    let mut plants: Vec<&str> = Vec::new();
    for s in sets {
        if !plants.contains(&s.plant.as_str()) {
            plants.push(&s.plant);
        }
    }
    let areas = root.split_evenly((plants.len().max(1), PANELS.len()));
    for (i, plant) in plants.iter().enumerate() {
        for (j, p) in PANELS.into_iter().enumerate() {
            let on: Vec<&ParetoSet> = sets
                .iter()
                .filter(|s| s.plant == *plant && in_panel(s, p.0))
                .collect();
            panel(&areas[i * PANELS.len() + j], plant, &on, p)?;
        }
    }
    root.present().map_err(err)
}

/// Violations a day against CPU % by the panel's formula on `plant`.
fn panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    plant: &str,
    sets: &[&ParetoSet],
    panel: Panel,
) -> anyhow::Result<()> {
    let sqrt = sets
        .iter()
        .flat_map(|s| s.points.iter())
        .any(|p| p.2 > SQRT_ABOVE_PER_DAY);
    let all: Vec<(f64, f64)> = sets.iter().flat_map(|s| xy(s, panel, sqrt)).collect();
    let (x0, x1) = range(all.iter().map(|p| p.0), 0.08);
    let (_, y1) = range(all.iter().map(|p| p.1).chain([0.0]), 0.1);
    let scale = if sqrt { ", √ scale" } else { "" };
    let mut c = ChartBuilder::on(area)
        .caption(
            format!("{plant}: violations a day{scale} against {}", panel.1),
            ("sans-serif", 16),
        )
        .margin(10)
        .x_label_area_size(35)
        .y_label_area_size(50)
        .build_cartesian_2d(x0..x1, (if sqrt { -0.2 } else { -0.05 * y1 })..y1)
        .map_err(err)?;
    let fy = move |v: &f64| {
        let y = if sqrt { v.max(0.0).powi(2) } else { *v };
        if y < 10.0 {
            format!("{y:.1}")
        } else {
            format!("{y:.0}")
        }
    };
    c.configure_mesh()
        .x_desc(panel.1)
        .y_desc(if sqrt {
            "violations a day (√ scale)"
        } else {
            "violations a day"
        })
        .y_label_formatter(&fy)
        .draw()
        .map_err(err)?;
    let colours = colours(sets);
    // The oracle whose frontier this panel draws.
    let family = sets
        .iter()
        .find(|s| s.default_oracle && s.role == Role::Oracle && s.maximises == Some(panel.0))
        .map_or("oracle", |s| s.controller.as_str());
    // The means and the frontier first, so that no seed's point hides under a cross.
    draw_means(&mut c, sets, &colours, panel, sqrt)?;
    draw_frontier(&mut c, sets, panel, sqrt, family)?;
    let mut grey_labelled = false;
    for (s, &colour) in sets.iter().zip(&colours) {
        let label = if is_frontier_only(s) {
            (!std::mem::replace(&mut grey_labelled, true))
                .then(|| format!("{family}, other margins"))
        } else {
            Some(s.controller.clone())
        };
        draw_set(&mut c, s.role, colour, &xy(s, panel, sqrt), label)?;
    }
    c.configure_series_labels()
        .position(legend_corner(&all, (x0, x1), y1))
        .background_style(WHITE.mix(0.7))
        .border_style(BLACK)
        .label_font(("sans-serif", 12))
        .draw()
        .map_err(err)?;
    Ok(())
}

/// A hollow triangle's outline around its centre, `r` pixels to a corner (plotters' own
/// triangle marker is always filled).
fn triangle(r: i32) -> Vec<(i32, i32)> {
    let (dx, dy) = (r * 7 / 8, r / 2);
    vec![(0, -r), (dx, dy), (-dx, dy), (0, -r)]
}

/// The upper corner of the panel (x from `x.0` to `x.1`, y up to `y1`) with fewer of `points`
/// under the legend's box (about 40 % of the width and 35 % of the height): upper right on a
/// tie.
fn legend_corner(points: &[(f64, f64)], x: (f64, f64), y1: f64) -> SeriesLabelPosition {
    let (w, top) = (0.4 * (x.1 - x.0), 0.65 * y1);
    let under = |left: bool| {
        points
            .iter()
            .filter(|p| p.1 >= top && if left { p.0 <= x.0 + w } else { p.0 >= x.1 - w })
            .count()
    };
    if under(true) < under(false) {
        SeriesLabelPosition::UpperLeft
    } else {
        SeriesLabelPosition::UpperRight
    }
}

/// One set's seeds as points, with the set's marker and its legend entry (`label`).
fn draw_set<'a, DB: DrawingBackend + 'a>(
    c: &mut Chart<'a, DB>,
    role: Role,
    colour: RGBColor,
    pts: &[(f64, f64)],
    label: Option<String>,
) -> anyhow::Result<()> {
    let filled = colour.mix(0.75).filled();
    let hollow = colour.stroke_width(2);
    let a = match role {
        Role::Learner => c
            .draw_series(pts.iter().map(|&p| Circle::new(p, 4, filled)))
            .map_err(err)?,
        Role::Baseline => c
            .draw_series(pts.iter().map(|&p| TriangleMarker::new(p, 6, filled)))
            .map_err(err)?,
        Role::Oracle => c
            .draw_series(pts.iter().map(|&p| Circle::new(p, 5, hollow)))
            .map_err(err)?,
        Role::OracleFuture => c
            .draw_series(
                pts.iter()
                    .map(|&p| EmptyElement::at(p) + PathElement::new(triangle(7), hollow)),
            )
            .map_err(err)?,
    };
    let Some(l) = label else { return Ok(()) };
    let a = a.label(l);
    let at = |(x, y): (i32, i32)| (x + 8, y);
    match role {
        Role::Learner => a.legend(move |p| Circle::new(at(p), 4, colour.filled())),
        Role::Baseline => a.legend(move |p| TriangleMarker::new(at(p), 6, colour.filled())),
        Role::Oracle => a.legend(move |p| Circle::new(at(p), 4, colour.stroke_width(2))),
        Role::OracleFuture => a.legend(move |p| {
            EmptyElement::at(at(p)) + PathElement::new(triangle(6), colour.stroke_width(2))
        }),
    };
    Ok(())
}

/// Each set's mean as a cross in its colour (the frontier's other margins too, on its line).
fn draw_means<DB: DrawingBackend>(
    c: &mut Chart<'_, DB>,
    sets: &[&ParetoSet],
    colours: &[RGBColor],
    panel: Panel,
    sqrt: bool,
) -> anyhow::Result<()> {
    let means: Vec<((f64, f64), RGBColor)> = sets
        .iter()
        .zip(colours)
        .filter_map(|(s, &k)| Some((mean_point(s, panel, sqrt)?, k)))
        .collect();
    c.draw_series(
        means
            .iter()
            .map(|&(p, k)| Cross::new(p, 7, k.mix(0.8).stroke_width(2))),
    )
    .map_err(err)?
    .label("mean over seeds")
    .legend(|(x, y)| Cross::new((x + 8, y), 6, BLACK.stroke_width(2)));
    Ok(())
}

/// A set's mean on the panel's scale: violations a day averaged on their own scale, then put on the
/// panel's (the mean's cross sits at the mean, not at the mean of square roots).
fn mean_point(s: &ParetoSet, panel: Panel, sqrt: bool) -> Option<(f64, f64)> {
    let (x, y) = mean_of(&xy(s, panel, false))?;
    Some((x, if sqrt { y.sqrt() } else { y }))
}

/// The frontier of the oracle that maximises the panel's formula (named `family`): a dashed line
/// through its mean at each margin, widest first, each point labelled with its margin.
fn draw_frontier<DB: DrawingBackend>(
    c: &mut Chart<'_, DB>,
    sets: &[&ParetoSet],
    panel: Panel,
    sqrt: bool,
    family: &str,
) -> anyhow::Result<()> {
    let mut line: Vec<(f64, (f64, f64))> = sets
        .iter()
        .filter(|s| s.role == Role::Oracle && s.maximises == Some(panel.0))
        .filter_map(|s| Some((s.margin_sd?, mean_point(s, panel, sqrt)?)))
        .collect();
    if line.len() < 2 {
        return Ok(());
    }
    line.sort_by(|a, b| b.0.total_cmp(&a.0));
    c.draw_series(DashedLineSeries::new(
        line.iter().map(|l| l.1),
        6,
        4,
        BLACK.stroke_width(1),
    ))
    .map_err(err)?
    .label(format!("{family}'s frontier (means by margin)"))
    .legend(|(x, y)| PathElement::new([(x, y), (x + 16, y)], BLACK));
    c.draw_series(line.iter().map(|(m, p)| {
        Text::new(
            format!("{}σ", crate::spec::fmt_num(*m)),
            (p.0, p.1),
            ("sans-serif", 11).into_font().color(&BLACK),
        )
    }))
    .map_err(err)?;
    Ok(())
}

/// Draws the Pareto figure (`pareto.png`, `.svg`) into `dir`; returns its name (none without
/// points).
pub fn pareto(dir: &Path, sets: &[ParetoSet]) -> anyhow::Result<Vec<String>> {
    if sets.iter().all(|s| s.points.is_empty()) {
        return Ok(Vec::new());
    }
    ensure_font()?;
    let rows = {
        let mut p: Vec<&str> = sets.iter().map(|s| s.plant.as_str()).collect();
        p.sort_unstable();
        p.dedup();
        p.len().max(1) as u32
    };
    save_both!(dir, "pareto", (1400, 560 * rows), |r| panels(r, sets))?;
    Ok(vec!["pareto".to_owned()])
}

#[cfg(test)]
mod tests {
    use super::*;

    fn set(
        controller: &str,
        role: Role,
        margin: Option<f64>,
        points: Vec<(f64, Option<f64>, f64)>,
    ) -> ParetoSet {
        ParetoSet {
            plant: "iss".into(),
            controller: controller.into(),
            role,
            margin_sd: margin,
            default_oracle: margin == Some(5.0),
            maximises: margin.map(|_| Formula::Ratio),
            points,
        }
    }

    #[test]
    fn the_figure_is_drawn_with_a_square_root_axis_when_a_seed_runs_hot() {
        let dir = tempfile::tempdir().unwrap();
        let sets = vec![
            set(
                "sac",
                Role::Learner,
                None,
                vec![(60.0, Some(40.0), 190.0), (61.0, Some(41.0), 210.0)],
            ),
            set(
                "pid",
                Role::Baseline,
                None,
                vec![(70.0, Some(40.2), 4.0), (70.2, Some(40.3), 5.0)],
            ),
            set(
                "oracle",
                Role::Oracle,
                Some(5.0),
                vec![(72.0, Some(44.0), 0.0), (72.1, Some(44.1), 0.0)],
            ),
            set(
                "oracle-0sd",
                Role::Oracle,
                Some(0.0),
                vec![(74.0, Some(48.0), 30.0)],
            ),
            set(
                "oracle-future",
                Role::OracleFuture,
                Some(5.0),
                vec![(72.0, Some(44.0), 0.0)],
            ),
        ];
        assert_eq!(pareto(dir.path(), &sets).unwrap(), ["pareto"]);
        let svg = std::fs::read_to_string(dir.path().join("pareto.svg")).unwrap();
        assert!(svg.contains("√ scale"), "no square-root axis");
        assert!(svg.contains("oracle&apos;s frontier") || svg.contains("oracle's frontier"));
        assert!(svg.contains("0σ") && svg.contains("5σ"));
        // The ratio oracle's frontier is drawn in the f/f_max panel only: its 0σ point and label
        // appear once per plant, not in the range panel.
        assert_eq!(svg.matches("0σ").count(), 1, "{}", svg.len());
        let (ratio, range) = (PANELS[0].0, PANELS[1].0);
        assert!(in_panel(&sets[3], ratio) && !in_panel(&sets[3], range));
        assert!(in_panel(&sets[2], ratio) && in_panel(&sets[2], range));
        assert!(dir.path().join("pareto.png").is_file());
        // The frontier's other margins share one legend entry, in grey.
        let refs: Vec<&ParetoSet> = sets.iter().collect();
        assert_eq!(colours(&refs)[3], GREY);
        assert_eq!(colours(&refs)[4], PALETTE[3]);
        assert!(pareto(dir.path(), &[]).unwrap().is_empty());
    }
}
