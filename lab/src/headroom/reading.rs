//! The headroom map's analysis: each setting paired with the default of its seed, its
//! pre-registered reading ([`headroom_reading`]), the verdict on each lever ([`lever_verdicts`]:
//! a reading backed by the Holm-corrected test on the metric it improves), the figure's
//! panels, and `headroom.md`. A plant and learner whose runs are not all in is not read: the
//! registration reads a learner's map only when it is complete, so its readings and verdicts say
//! `incomplete` and name how many runs are missing, and the figure leaves it out.

use std::fmt::Write as _;

use child_args::{Learner, Lever};
use serde::Serialize;

use super::{DEFAULT, HeadroomRow, HeadroomSpec, Setting};
use crate::collect;
use crate::dose::against_base_table;
use crate::figures::{Effect, EffectPanel};
use crate::paired_table::{Pair, PairedRow, PairedStat, paired_stats};

/// The metrics of the analysis: name and value.
type Metric = (&'static str, fn(&HeadroomRow) -> Option<f64>);

const VIOLATIONS: Metric = ("violations", |r| Some(r.violations as f64));
const CPU: Metric = ("CPU % (f/f_max)", |r| Some(r.cpu_util_pct));
const CPU_RANGE: Metric = ("CPU % (range)", |r| r.cpu_util_range_pct);
const METRICS: [Metric; 4] = [
    VIOLATIONS,
    CPU,
    CPU_RANGE,
    ("episode steps", |r| Some(r.episode_steps)),
];

/// The significance level of the verdict's test (Holm-adjusted, within one table).
const ALPHA_TEST: f64 = 0.05;

/// The pairs of one setting against the default of the same plant, learner and seed.
fn pairs(rows: &[HeadroomRow], plant: &str, learner: &str, setting: &str, m: Metric) -> Vec<Pair> {
    let of = |name: &str| -> Vec<(u64, f64)> {
        rows.iter()
            .filter(|r| r.plant == plant && r.learner == learner && r.setting == name)
            .filter_map(|r| Some((r.seed, (m.1)(r)?)))
            .collect()
    };
    let base = of(DEFAULT);
    of(setting)
        .into_iter()
        .filter_map(|(seed, a)| {
            let b = base.iter().find(|(s, _)| *s == seed)?.1;
            Some(Pair { seed, a, b })
        })
        .collect()
}

/// Each of `settings`' paired statistics against the default on metric `m`.
fn setting_stats(
    rows: &[HeadroomRow],
    plant: &str,
    learner: &str,
    settings: &[&Setting],
    m: Metric,
) -> Vec<PairedStat> {
    let prs: Vec<PairedRow<'_>> = settings
        .iter()
        .map(|x| PairedRow {
            metric: m.0,
            duration: &x.name,
            pairs: pairs(rows, plant, learner, &x.name, m),
            paper: None,
        })
        .collect();
    paired_stats(&prs)
}

/// The figure's panels: per plant and learner, violations and CPU (range), each setting with
/// an interval (see [`interval`]); a plant and learner with runs missing has empty panels.
pub fn effect_panels(h: &HeadroomSpec, rows: &[HeadroomRow]) -> Vec<EffectPanel> {
    let mut panels = Vec::new();
    for plant in &h.plants {
        for learner in &h.learners {
            let l = learner.to_string();
            let settings = h.settings_of(*learner);
            let complete = missing(h, rows, plant, *learner) == 0;
            for m in [VIOLATIONS, CPU_RANGE] {
                let effects = settings
                    .iter()
                    .zip(setting_stats(rows, plant, &l, &settings, m))
                    .filter(|_| complete)
                    .filter_map(|(x, st)| {
                        let (ci_lo, ci_hi, mde) = interval(&st)?;
                        Some(Effect {
                            setting: x.name.clone(),
                            mean: st.mean?,
                            ci_lo,
                            ci_hi,
                            mde,
                        })
                    })
                    .collect();
                panels.push(EffectPanel {
                    plant: plant.clone(),
                    learner: l.clone(),
                    metric: m.0,
                    effects,
                });
            }
        }
    }
    panels
}

/// The pre-registered headroom reading of one setting from its paired statistics against the
/// default: `fewer violations` when the violations' interval lies wholly below 0 and the CPU
/// (range) difference's interval does not reach below minus its MDE (no loss as large as
/// what the map could detect); `more CPU` when the CPU (range) interval lies wholly above 0
/// and the violations' interval does not reach above plus its MDE; else `no headroom
/// detected`. A metric whose differences are all the same (no variance: every pair 0
/// violations, say) has that difference as its interval and an MDE of 0. Without an interval
/// (fewer than two pairs) it says so.
pub fn headroom_reading(violations: &PairedStat, cpu: &PairedStat) -> &'static str {
    let Some((vlo, vhi, vmde)) = interval(violations) else {
        return "no interval on violations";
    };
    let Some((clo, chi, cmde)) = interval(cpu) else {
        return "no interval on CPU";
    };
    if vhi < 0.0 && (clo >= 0.0 || clo > -cmde) {
        "fewer violations"
    } else if clo > 0.0 && (vhi <= 0.0 || vhi < vmde) {
        "more CPU"
    } else if vlo > 0.0 || chi < 0.0 {
        "worse: no headroom"
    } else {
        "no headroom detected"
    }
}

/// A statistic's 95 % interval and MDE; for two or more pairs without variance, the one
/// difference they all have and an MDE of 0.
fn interval(st: &PairedStat) -> Option<(f64, f64, f64)> {
    match (st.ci_lo, st.ci_hi, st.mde) {
        (Some(lo), Some(hi), Some(mde)) => Some((lo, hi, mde)),
        _ if st.pairs >= 2 => st.mean.filter(|m| m.is_finite()).map(|m| (m, m, 0.0)),
        _ => None,
    }
}

/// `headroom.md`: the verdict on each lever, then per plant and learner each setting's headroom
/// reading and its paired tables.
pub fn render(
    h: &HeadroomSpec,
    rows: &[HeadroomRow],
    header: &str,
    provenance: Option<&collect::Provenance>,
) -> String {
    let mut s = format!("# {}: the levers' headroom\n\n", h.name);
    if let Some(p) = provenance {
        let _ = writeln!(s, "{}\n", p.line());
    }
    let _ = writeln!(
        s,
        "The controller alone, no supervisor; {header}. Each setting moves levers by schedule \
         from the first step; each seed's run minus the default run of the same seed (nothing \
         moved: same plant noise, same initial networks), with a 95 % interval, SD, the \
         minimum detectable effect (MDE, {}) and a paired t-test, Holm's correction across the \
         settings of one table. Headroom: `fewer violations` when the violations' interval lies \
         wholly below 0 and CPU (range) loses less than its MDE at the interval's end; `more \
         CPU` the other way round; otherwise `no headroom detected` (or `worse` when an \
         interval lies wholly on the worse side).\n",
        crate::paired::MDE_FORMULA
    );
    levers_section(&mut s, h, rows);
    for plant in &h.plants {
        for learner in &h.learners {
            let l = learner.to_string();
            let settings = h.settings_of(*learner);
            let _ = writeln!(s, "## {plant}, {l}\n");
            let gap = missing(h, rows, plant, *learner);
            if gap > 0 {
                let _ = writeln!(
                    s,
                    "**Incomplete**: {gap} of {} runs missing; the readings and tables wait for them.\n",
                    h.seeds.len() * (settings.len() + 1)
                );
            }
            let (v, c) = (
                setting_stats(rows, plant, &l, &settings, VIOLATIONS),
                setting_stats(rows, plant, &l, &settings, CPU_RANGE),
            );
            let _ = writeln!(s, "| setting | levers | headroom |\n|---|---|---|");
            for ((x, vs), cs) in settings.iter().zip(&v).zip(&c) {
                let levers: Vec<&str> = x.schedule.iter().map(|y| y.lever.as_str()).collect();
                let _ = writeln!(
                    s,
                    "| {} | {} | {} |",
                    x.name,
                    levers.join(", "),
                    if gap > 0 {
                        "incomplete"
                    } else {
                        headroom_reading(vs, cs)
                    }
                );
            }
            let _ = writeln!(s);
            if gap > 0 {
                continue;
            }
            for m in METRICS {
                let of = |name: &str| -> Vec<(u64, f64)> {
                    rows.iter()
                        .filter(|r| r.plant == *plant && r.learner == l && r.setting == name)
                        .filter_map(|r| Some((r.seed, (m.1)(r)?)))
                        .collect()
                };
                let arms: Vec<(String, Vec<(u64, f64)>)> = settings
                    .iter()
                    .map(|x| (x.name.clone(), of(&x.name)))
                    .collect();
                against_base_table(
                    &mut s,
                    m.0,
                    ("Default", "setting", "setting − default"),
                    &of(DEFAULT),
                    &arms,
                );
            }
        }
    }
    s
}

/// The verdict on each lever, a table row per plant, learner and lever.
fn levers_section(s: &mut String, h: &HeadroomSpec, rows: &[HeadroomRow]) {
    let _ = writeln!(
        *s,
        "## The levers\n\nA lever has headroom for a learner on a plant when one of its \
         settings reads `fewer violations` or `more CPU` and the paired t-test on the metric it \
         improves has a Holm-adjusted p < {ALPHA_TEST} in its table (or, where that metric's \
         differences have no variance, every one is on the better side). A plant and learner \
         with runs missing is not read: a partial map is not a result.\n\n\
         | plant | learner | lever | headroom | its settings |\n|---|---|---|---|---|"
    );
    for x in lever_verdicts(h, rows) {
        let _ = writeln!(
            *s,
            "| {} | {} | {} | {} | {} |",
            x.plant, x.learner, x.lever, x.verdict, x.settings
        );
    }
    let _ = writeln!(*s);
}

/// How many of the map's runs for `plant` and `learner` (the default and each of the learner's
/// settings on every registered seed) have not finished.
pub fn missing(h: &HeadroomSpec, rows: &[HeadroomRow], plant: &str, learner: Learner) -> usize {
    let l = learner.to_string();
    let names =
        std::iter::once(DEFAULT).chain(h.settings_of(learner).into_iter().map(|x| x.name.as_str()));
    names
        .map(|name| {
            h.seeds
                .iter()
                .filter(|&&seed| {
                    !rows.iter().any(|r| {
                        r.plant == plant && r.learner == l && r.setting == name && r.seed == seed
                    })
                })
                .count()
        })
        .sum()
}

/// The verdict on one lever for one plant and learner (a row of `levers.csv`).
#[derive(Debug, Clone, PartialEq, Serialize)]
#[expect(missing_docs)]
pub struct LeverVerdict {
    pub plant: String,
    pub learner: String,
    pub lever: String,
    /// `headroom`, `no headroom detected`, or `incomplete (runs missing: N)`.
    pub verdict: String,
    /// Each of the lever's settings with its reading (and, where it reads headroom, the
    /// Holm-adjusted p of the metric it improves); while runs are missing, only how many of
    /// its pairs are in.
    pub settings: String,
}

/// Whether a setting's reading is backed by the registered test: the paired t-test on the
/// metric it improves has a Holm-adjusted p below 0.05 in its table or, where that metric's
/// differences have no variance (no test), the reading itself (every difference the same, on
/// the better side) stands.
fn backed(reading: &str, violations: &PairedStat, cpu: &PairedStat) -> Option<Option<f64>> {
    let st = match reading {
        "fewer violations" => violations,
        "more CPU" => cpu,
        _ => return None,
    };
    match st.t_p_holm {
        Some(p) => (p < ALPHA_TEST).then_some(Some(p)),
        None => (st.pairs >= 2 && st.ci_lo.is_none()).then_some(None),
    }
}

/// The levers the map's settings move, in the spec's order.
fn levers_of(settings: &[&Setting]) -> Vec<Lever> {
    let mut out: Vec<Lever> = Vec::new();
    for x in settings.iter().flat_map(|x| &x.schedule) {
        if !out.contains(&x.lever) {
            out.push(x.lever);
        }
    }
    out
}

/// The pre-registered verdict per plant, learner and lever: the lever has headroom when one of
/// its settings reads `fewer violations` or `more CPU` and is [`backed`] by its test; a setting
/// that moves several levers counts for each. A plant and learner with runs missing is
/// `incomplete`.
pub fn lever_verdicts(h: &HeadroomSpec, rows: &[HeadroomRow]) -> Vec<LeverVerdict> {
    let mut out = Vec::new();
    for plant in &h.plants {
        for learner in &h.learners {
            let l = learner.to_string();
            let settings = h.settings_of(*learner);
            let (v, c) = (
                setting_stats(rows, plant, &l, &settings, VIOLATIONS),
                setting_stats(rows, plant, &l, &settings, CPU_RANGE),
            );
            let gap = missing(h, rows, plant, *learner);
            for lever in levers_of(&settings) {
                let mut found = false;
                let mut words = Vec::new();
                for ((x, vs), cs) in settings.iter().zip(&v).zip(&c) {
                    if !x.schedule.iter().any(|y| y.lever == lever) {
                        continue;
                    }
                    if gap > 0 {
                        words.push(format!(
                            "{}: {} of {} pairs",
                            x.name,
                            vs.pairs,
                            h.seeds.len()
                        ));
                        continue;
                    }
                    let reading = headroom_reading(vs, cs);
                    words.push(match backed(reading, vs, cs) {
                        Some(p) => {
                            found = true;
                            let p = p.map_or_else(
                                || "no variance".to_owned(),
                                |p| format!("Holm p {}", crate::paired_table::p_text(Some(p))),
                            );
                            format!("{}: {reading} ({p})", x.name)
                        }
                        None => format!("{}: {reading}", x.name),
                    });
                }
                let verdict = if gap > 0 {
                    format!("incomplete (runs missing: {gap})")
                } else if found {
                    "headroom".to_owned()
                } else {
                    "no headroom detected".to_owned()
                };
                out.push(LeverVerdict {
                    plant: plant.clone(),
                    learner: l.clone(),
                    lever: lever.as_str().to_owned(),
                    verdict,
                    settings: words.join("; "),
                });
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::super::tests::{SPEC, load};
    use super::*;

    fn row(learner: &str, setting: &str, seed: u64, violations: u64, cpu: f64) -> HeadroomRow {
        HeadroomRow {
            plant: "iss".into(),
            learner: learner.into(),
            setting: setting.into(),
            seed,
            violations,
            cpu_util_pct: cpu,
            cpu_util_range_pct: Some(cpu),
            episode_steps: 100.0,
            wall_s: 1.0,
        }
    }

    #[test]
    fn a_setting_is_paired_with_the_default_of_its_seed_and_read_against_its_mde() {
        let h = load(SPEC).unwrap();
        let mut rows = Vec::new();
        for (seed, base) in [(0u64, 100u64), (1, 110), (2, 120)] {
            rows.push(row("sac", DEFAULT, seed, base, 50.0));
            // Fewer violations (−20, −22, −24); CPU +0.1, 0, −0.1: its interval (±0.25) ends
            // above minus its MDE (0.31).
            let cpu = 50.1 - 0.1 * seed as f64;
            rows.push(row("sac", "safety 0.6", seed, base - 20 - 2 * seed, cpu));
        }
        let md = render(&h, &rows, "test", None);
        assert!(
            md.contains("| safety 0.6 | safety-weight | fewer violations |"),
            "{md}"
        );
        assert!(
            md.contains("| safety 0.6 | 3 | 88.00 | −22.00")
                || md.contains("| safety 0.6 | 3 | 88.00 | -22.00"),
            "{md}"
        );
        assert!(md.contains("## iss, sac-lagrangian"), "{md}");
        assert!(
            md.contains("| cost 0.05 | cost-target | incomplete |"),
            "{md}"
        );
    }

    /// Three seeds of every run of the spec: `sac` with safety 0.6 (violation differences
    /// `sac_d`), `sac-lagrangian` with safety 0.6 and cost 0.05 (both `lag_d`); CPU the same
    /// everywhere.
    fn complete_rows(sac_d: [i64; 3], lag_d: [i64; 3]) -> Vec<HeadroomRow> {
        let mut rows = Vec::new();
        for seed in 0..3u64 {
            let base = 100 + 10 * seed as i64;
            let k = seed as usize;
            let at = |d: i64| u64::try_from(base + d).unwrap();
            rows.push(row("sac", DEFAULT, seed, at(0), 50.0));
            rows.push(row("sac", "safety 0.6", seed, at(sac_d[k]), 50.0));
            rows.push(row("sac-lagrangian", DEFAULT, seed, at(0), 50.0));
            rows.push(row(
                "sac-lagrangian",
                "safety 0.6",
                seed,
                at(lag_d[k]),
                50.0,
            ));
            rows.push(row("sac-lagrangian", "cost 0.05", seed, at(lag_d[k]), 50.0));
        }
        rows
    }

    fn verdict<'a>(v: &'a [LeverVerdict], learner: &str, lever: &str) -> &'a LeverVerdict {
        v.iter()
            .find(|x| x.learner == learner && x.lever == lever)
            .unwrap_or_else(|| panic!("no verdict for {learner} {lever}: {v:?}"))
    }

    #[test]
    fn a_lever_has_headroom_only_where_the_holm_corrected_test_backs_its_reading() {
        let h = load(SPEC).unwrap();
        // sac: −20, −22, −24 (t ≈ −19, p ≈ 0.003, one setting in its table). sac-lagrangian:
        // −10, −7, −13 in both settings (t ≈ −5.8, p ≈ 0.029 each: each interval lies below 0,
        // but Holm over the two settings gives 0.057).
        let rows = complete_rows([-20, -22, -24], [-10, -7, -13]);
        let v = lever_verdicts(&h, &rows);
        assert_eq!(v.len(), 3, "{v:?}");
        let sac = verdict(&v, "sac", "safety-weight");
        assert_eq!(sac.verdict, "headroom");
        assert!(
            sac.settings
                .starts_with("safety 0.6: fewer violations (Holm p 0.00"),
            "{sac:?}"
        );
        for lever in ["safety-weight", "cost-target"] {
            let x = verdict(&v, "sac-lagrangian", lever);
            assert_eq!(x.verdict, "no headroom detected", "{x:?}");
            assert!(x.settings.contains(": fewer violations"), "{x:?}");
        }
        let md = render(&h, &rows, "test", None);
        assert!(
            md.contains("| iss | sac | safety-weight | headroom | safety 0.6: fewer violations"),
            "{md}"
        );
        assert!(!md.contains("Incomplete"), "{md}");

        // The same differences every seed: no test, every difference on the better side.
        let v = lever_verdicts(&h, &complete_rows([-2, -2, -2], [3, 3, 3]));
        let sac = verdict(&v, "sac", "safety-weight");
        assert_eq!(
            (sac.verdict.as_str(), sac.settings.as_str()),
            ("headroom", "safety 0.6: fewer violations (no variance)")
        );
        assert_eq!(
            verdict(&v, "sac-lagrangian", "cost-target").verdict,
            "no headroom detected"
        );
    }

    #[test]
    fn a_learner_with_runs_missing_is_not_read() {
        let h = load(SPEC).unwrap();
        let mut rows = complete_rows([-20, -22, -24], [-10, -7, -13]);
        rows.retain(|r| !(r.learner == "sac" && r.setting == DEFAULT && r.seed == 2));
        assert_eq!(missing(&h, &rows, "iss", Learner::Sac), 1);
        assert_eq!(missing(&h, &rows, "iss", Learner::SacLagrangian), 0);
        assert_eq!(missing(&h, &[], "iss", Learner::SacLagrangian), 9);
        let v = lever_verdicts(&h, &rows);
        let sac = verdict(&v, "sac", "safety-weight");
        assert_eq!(sac.verdict, "incomplete (runs missing: 1)");
        assert_eq!(sac.settings, "safety 0.6: 2 of 3 pairs");
        let md = render(&h, &rows, "test", None);
        assert!(md.contains("**Incomplete**: 1 of 6 runs missing"), "{md}");
        assert!(
            md.contains("| safety 0.6 | safety-weight | incomplete |"),
            "{md}"
        );
        let panels = effect_panels(&h, &rows);
        assert!(
            panels
                .iter()
                .all(|p| p.learner != "sac" || p.effects.is_empty())
        );
        assert!(
            panels
                .iter()
                .any(|p| p.learner == "sac-lagrangian" && p.effects.len() == 2),
            "{panels:?}"
        );
    }

    #[test]
    fn the_figure_draws_each_setting_with_an_interval() {
        let h = load(SPEC).unwrap();
        let mut rows = Vec::new();
        for (seed, base) in [(0u64, 100u64), (1, 110), (2, 120)] {
            rows.push(row("sac", DEFAULT, seed, base, 50.0));
            rows.push(row("sac", "safety 0.6", seed, base - 20 - 2 * seed, 50.0));
        }
        let panels = effect_panels(&h, &rows);
        let of = |learner: &str, metric: &str| {
            panels
                .iter()
                .find(|p| p.learner == learner && p.metric == metric)
                .unwrap()
        };
        assert_eq!(panels.len(), 4, "{panels:?}");
        let v = &of("sac", "violations").effects;
        assert_eq!(v.len(), 1);
        assert_eq!((v[0].setting.as_str(), v[0].mean), ("safety 0.6", -22.0));
        assert!(v[0].ci_hi < 0.0 && v[0].mde > 0.0, "{v:?}");
        // No CPU difference at all: drawn as exactly 0; sac-lagrangian has no runs.
        let c = &of("sac", "CPU % (range)").effects;
        assert_eq!(
            (c.len(), c[0].ci_lo, c[0].ci_hi, c[0].mde),
            (1, 0.0, 0.0, 0.0)
        );
        assert!(of("sac-lagrangian", "violations").effects.is_empty());
        let dir = tempfile::tempdir().unwrap();
        assert_eq!(
            crate::figures::headroom(dir.path(), &panels, 2).unwrap(),
            ["headroom"]
        );
        let svg = std::fs::read_to_string(dir.path().join("headroom.svg")).unwrap();
        assert!(svg.contains("safety 0.6") && svg.contains("iss, sac: violations"));
        assert!(dir.path().join("headroom.png").metadata().unwrap().len() > 0);
        let none = effect_panels(&h, &[]);
        assert!(
            crate::figures::headroom(dir.path(), &none, 2)
                .unwrap()
                .is_empty()
        );
    }

    #[test]
    fn the_reading_needs_the_whole_interval_on_the_better_side() {
        let st = |lo: f64, hi: f64, mde: f64| PairedStat {
            metric: String::new(),
            duration: String::new(),
            pairs: 10,
            mean: Some((lo + hi) / 2.0),
            ci_lo: Some(lo),
            ci_hi: Some(hi),
            sd_diff: None,
            mde: Some(mde),
            arms_r: None,
            b_mean: None,
            paper_effect: None,
            paper_effect_vs_ci: None,
            paper_effect_scaled: None,
            paper_effect_scaled_vs_ci: None,
            t_p: None,
            t_p_holm: None,
            sign_flip_p: None,
            sign_flip_p_holm: None,
            reading: String::new(),
        };
        assert_eq!(
            headroom_reading(&st(-30.0, -5.0, 10.0), &st(-1.0, 1.0, 2.0)),
            "fewer violations"
        );
        assert_eq!(
            headroom_reading(&st(-30.0, -5.0, 10.0), &st(-3.0, 1.0, 2.0)),
            "no headroom detected"
        );
        assert_eq!(
            headroom_reading(&st(-30.0, 5.0, 10.0), &st(-1.0, 1.0, 2.0)),
            "no headroom detected"
        );
        assert_eq!(
            headroom_reading(&st(-5.0, 5.0, 10.0), &st(0.5, 3.0, 2.0)),
            "more CPU"
        );
        assert_eq!(
            headroom_reading(&st(-5.0, 12.0, 10.0), &st(0.5, 3.0, 2.0)),
            "no headroom detected"
        );
        assert_eq!(
            headroom_reading(&st(2.0, 12.0, 10.0), &st(-1.0, 3.0, 2.0)),
            "worse: no headroom"
        );
        // Every pair with 0 violations on both sides: the difference is exactly 0.
        let exact = |d: f64| PairedStat {
            pairs: 10,
            mean: Some(d),
            ci_lo: None,
            ci_hi: None,
            mde: None,
            ..st(0.0, 0.0, 0.0)
        };
        assert_eq!(
            headroom_reading(&exact(0.0), &st(0.5, 3.0, 2.0)),
            "more CPU"
        );
        assert_eq!(
            headroom_reading(&exact(0.0), &st(-0.5, 3.0, 2.0)),
            "no headroom detected"
        );
        assert_eq!(
            headroom_reading(&exact(-2.0), &exact(0.0)),
            "fewer violations"
        );
        assert_eq!(
            headroom_reading(&exact(1.0), &st(0.5, 3.0, 2.0)),
            "worse: no headroom"
        );
        let one = PairedStat {
            pairs: 1,
            ..exact(0.0)
        };
        assert_eq!(
            headroom_reading(&one, &st(0.5, 3.0, 2.0)),
            "no interval on violations"
        );
    }
}
