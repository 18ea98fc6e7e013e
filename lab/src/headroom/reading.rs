//! The headroom map's analysis: each setting paired with the default of its seed, its
//! pre-registered reading ([`headroom_reading`]), the verdict on each lever ([`lever_verdicts`]:
//! a reading backed by the Holm-corrected test on the metric it improves), the figure's
//! panels, and `headroom.md`. A learner whose runs are not all in, on every plant, is not read:
//! the registration reads a learner's map only when it is complete, so its readings and
//! verdicts say `incomplete` and name how many runs are missing, and the figure leaves it out.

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
            let complete = learner_missing(h, rows, *learner) == 0;
            for m in [VIOLATIONS, CPU_RANGE] {
                let effects = settings
                    .iter()
                    .zip(setting_stats(rows, plant, &l, &settings, m))
                    .filter(|_| complete)
                    .filter_map(|(x, st)| {
                        let i = st.interval()?;
                        Some(Effect {
                            setting: x.name.clone(),
                            mean: st.mean?,
                            ci_lo: i.lo,
                            ci_hi: i.hi,
                            mde: i.mde,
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
/// and the violations' interval does not reach above plus its MDE; `fewer violations, more
/// CPU` when both hold (each is then backed by its own test, see [`backed`]); else `worse: no
/// headroom` when an interval lies wholly on the worse side, or `no headroom detected`. A
/// metric whose differences are all the same (no variance: every pair 0 violations, say) has
/// that difference as its interval and an MDE of 0, and a difference of exactly 0 there counts
/// as no loss (`docs/results/headroom-v1/DEVIATIONS.md`). Without an interval (fewer than two
/// pairs) it says so.
pub fn headroom_reading(violations: &PairedStat, cpu: &PairedStat) -> &'static str {
    let Some(v) = violations.interval() else {
        return "no interval on violations";
    };
    let Some(c) = cpu.interval() else {
        return "no interval on CPU";
    };
    let fewer = v.hi < 0.0 && (c.lo >= 0.0 || c.lo > -c.mde);
    let more = c.lo > 0.0 && (v.hi <= 0.0 || v.hi < v.mde);
    match (fewer, more) {
        (true, true) => BOTH,
        (true, false) => FEWER,
        (false, true) => MORE,
        _ if v.lo > 0.0 || c.hi < 0.0 => "worse: no headroom",
        _ => "no headroom detected",
    }
}

/// The readings of [`headroom_reading`] that claim headroom.
const FEWER: &str = "fewer violations";
const MORE: &str = "more CPU";
const BOTH: &str = "fewer violations, more CPU";

/// The settings the map keeps and does not run, as a list (empty when it runs them all).
fn not_run_list(h: &HeadroomSpec) -> String {
    let lines = super::not_run_lines(h);
    if lines.is_empty() {
        return String::new();
    }
    format!(
        "- {}

",
        lines.join("\n- ")
    )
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
         CPU` the other way round (both when both hold); otherwise `no headroom detected` (or \
         `worse` when an interval lies wholly on the worse side).\n",
        crate::paired::MDE_FORMULA
    );
    s.push_str(&not_run_list(h));
    levers_section(&mut s, h, rows);
    for plant in &h.plants {
        for learner in &h.learners {
            let l = learner.to_string();
            let settings = h.settings_of(*learner);
            let _ = writeln!(s, "## {plant}, {l}\n");
            let gap = learner_missing(h, rows, *learner);
            if gap > 0 {
                let _ = writeln!(
                    s,
                    "**Incomplete**: {} of {} runs missing here, {gap} of {} for {l} on every \
                     plant; the readings and tables wait for all of them.\n",
                    missing(h, rows, plant, *learner),
                    h.seeds.len() * (settings.len() + 1),
                    h.plants.len() * h.seeds.len() * (settings.len() + 1)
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
         differences have no variance, every one is on the better side). A learner with runs \
         missing on any plant is not read: a partial map is not a result.\n\n\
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

/// How many of the map's runs of `learner` on every plant are missing: the registration reads
/// a learner's map when all of its runs are in.
pub fn learner_missing(h: &HeadroomSpec, rows: &[HeadroomRow], learner: Learner) -> usize {
    h.plants
        .iter()
        .map(|plant| missing(h, rows, plant, learner))
        .sum()
}

/// How many of the map's runs for `plant` and `learner` (the default and each of the learner's
/// settings on every registered seed) have not finished, or lack a metric of the analysis.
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
                        r.plant == plant
                            && r.learner == l
                            && r.setting == name
                            && r.seed == seed
                            && METRICS.iter().all(|m| (m.1)(r).is_some())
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
/// metric it improves (either one, for a setting that improves both) has a Holm-adjusted p
/// below 0.05 in its table or, where that metric's differences have no variance (no test), the
/// reading itself (every difference the same, on the better side) stands. Returns the metric
/// that backs it and its Holm p (`None`: no variance).
fn backed(
    reading: &str,
    violations: &PairedStat,
    cpu: &PairedStat,
) -> Option<(&'static str, Option<f64>)> {
    let improved: &[(&'static str, &PairedStat)] = match reading {
        FEWER => &[(VIOLATIONS.0, violations)],
        MORE => &[(CPU_RANGE.0, cpu)],
        BOTH => &[(VIOLATIONS.0, violations), (CPU_RANGE.0, cpu)],
        _ => return None,
    };
    improved.iter().find_map(|&(metric, st)| match st.t_p_holm {
        Some(p) => (p < ALPHA_TEST).then_some((metric, Some(p))),
        None => (st.pairs >= 2 && st.ci_lo.is_none()).then_some((metric, None)),
    })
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

/// The same statistics with Holm's family counted whole: a setting without a t-test (no
/// variance) counted as p = 1 (`docs/results/headroom-v1/DEVIATIONS.md`, 4). `None` when every
/// setting with two pairs or more has a test, so the family is whole already.
fn whole_family(stats: &[PairedStat]) -> Option<Vec<PairedStat>> {
    if !stats
        .iter()
        .any(|st| st.t_p.is_none() && st.pairs >= 2 && st.ci_lo.is_none())
    {
        return None;
    }
    let ps: Vec<Option<f64>> = stats.iter().map(|st| st.t_p.or(Some(1.0))).collect();
    let adjusted = crate::paired::holm(&ps);
    Some(
        stats
            .iter()
            .zip(adjusted)
            .map(|(st, p)| PairedStat {
                t_p_holm: st.t_p.and(p),
                ..st.clone()
            })
            .collect(),
    )
}

/// One table's statistics: violations and CPU (range), per setting.
struct Table<'a> {
    v: &'a [PairedStat],
    c: &'a [PairedStat],
}

/// The verdict on `lever` and each of its settings' words, from a complete table; `whole`, the
/// table with Holm's family counted whole, where it differs (see [`whole_family`]).
fn lever_verdict(
    settings: &[&Setting],
    lever: Lever,
    table: &Table<'_>,
    whole: &Table<'_>,
) -> (String, String) {
    let (mut found, mut found_whole) = (false, false);
    let mut words = Vec::new();
    for (k, x) in settings.iter().enumerate() {
        if !x.schedule.iter().any(|y| y.lever == lever) {
            continue;
        }
        let (vs, cs) = (&table.v[k], &table.c[k]);
        let reading = headroom_reading(vs, cs);
        found_whole |= backed(reading, &whole.v[k], &whole.c[k]).is_some();
        words.push(match backed(reading, vs, cs) {
            Some((metric, p)) => {
                found = true;
                let p = p.map_or_else(
                    || "no variance".to_owned(),
                    |p| format!("Holm p {}", crate::paired_table::p_text(Some(p))),
                );
                let on = if reading == BOTH {
                    format!(" on {metric}")
                } else {
                    String::new()
                };
                format!("{}: {reading} ({p}{on})", x.name)
            }
            None => format!("{}: {reading}", x.name),
        });
    }
    let verdict = match (found, found_whole) {
        (true, true) => "headroom",
        (true, false) => "headroom, but not with Holm's family counted whole (DEVIATIONS.md, 4)",
        _ => "no headroom detected",
    };
    (verdict.to_owned(), words.join("; "))
}

/// The pre-registered verdict per plant, learner and lever: the lever has headroom when one of
/// its settings reads `fewer violations` or `more CPU` and is [`backed`] by its test; a setting
/// that moves several levers counts for each. A learner with runs missing on any plant is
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
            let (v_whole, c_whole) = (whole_family(&v), whole_family(&c));
            let table = Table { v: &v, c: &c };
            let whole = Table {
                v: v_whole.as_deref().unwrap_or(&v),
                c: c_whole.as_deref().unwrap_or(&c),
            };
            let gap = learner_missing(h, rows, *learner);
            for lever in levers_of(&settings) {
                let (verdict, settings) = if gap > 0 {
                    let words: Vec<String> = settings
                        .iter()
                        .zip(&v)
                        .filter(|(x, _)| x.schedule.iter().any(|y| y.lever == lever))
                        .map(|(x, vs)| {
                            format!("{}: {} of {} pairs", x.name, vs.pairs, h.seeds.len())
                        })
                        .collect();
                    (
                        format!("incomplete (runs missing: {gap})"),
                        words.join("; "),
                    )
                } else {
                    lever_verdict(&settings, lever, &table, &whole)
                };
                out.push(LeverVerdict {
                    plant: plant.clone(),
                    learner: l.clone(),
                    lever: lever.as_str().to_owned(),
                    verdict,
                    settings,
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
        complete_rows_cpu(sac_d, lag_d, [0.0; 3])
    }

    /// [`complete_rows`] with CPU differences `lag_cpu` in both of sac-lagrangian's settings.
    fn complete_rows_cpu(sac_d: [i64; 3], lag_d: [i64; 3], lag_cpu: [f64; 3]) -> Vec<HeadroomRow> {
        let mut rows = Vec::new();
        for seed in 0..3u64 {
            let base = 100 + 10 * seed as i64;
            let k = seed as usize;
            let at = |d: i64| u64::try_from(base + d).unwrap();
            rows.push(row("sac", DEFAULT, seed, at(0), 50.0));
            rows.push(row("sac", "safety 0.6", seed, at(sac_d[k]), 50.0));
            rows.push(row("sac-lagrangian", DEFAULT, seed, at(0), 50.0));
            let cpu = 50.0 + lag_cpu[k];
            rows.push(row("sac-lagrangian", "safety 0.6", seed, at(lag_d[k]), cpu));
            rows.push(row("sac-lagrangian", "cost 0.05", seed, at(lag_d[k]), cpu));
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

        // The same differences every seed: no test, every difference on the better side. Its
        // table row has that difference as its interval, and an SD and MDE of 0.
        let rows = complete_rows([-2, -2, -2], [3, 3, 3]);
        let md = render(&h, &rows, "test", None);
        assert!(
            md.contains("| -2.00 [-2.00, -2.00] | 0.00 | 0.00 |"),
            "{md}"
        );
        assert!(
            md.contains("| +0.00 [+0.00, +0.00] | 0.00 | 0.00 |"),
            "{md}"
        );
        let v = lever_verdicts(&h, &rows);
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

    /// A setting better on both metrics is backed by either test: here violations do not
    /// survive Holm (0.057, as above) but CPU does (+1.0, +1.1, +0.9: t ≈ 17, p ≈ 0.003 each).
    #[test]
    fn a_setting_better_on_both_metrics_is_backed_by_either_test() {
        let h = load(SPEC).unwrap();
        let rows = complete_rows_cpu([-20, -22, -24], [-10, -7, -13], [1.0, 1.1, 0.9]);
        let v = lever_verdicts(&h, &rows);
        for lever in ["safety-weight", "cost-target"] {
            let x = verdict(&v, "sac-lagrangian", lever);
            assert_eq!(x.verdict, "headroom", "{x:?}");
            assert!(
                x.settings
                    .contains(": fewer violations, more CPU (Holm p 0.0")
                    && x.settings.contains(" on CPU % (range))"),
                "{x:?}"
            );
        }
        // CPU better, violations' interval holding 0 (but below its MDE): only `more CPU`,
        // backed by the CPU test alone.
        let rows = complete_rows_cpu([-20, -22, -24], [-10, 7, -13], [1.0, 1.1, 0.9]);
        let x = verdict(&lever_verdicts(&h, &rows), "sac-lagrangian", "cost-target").clone();
        assert_eq!(x.settings, "cost 0.05: more CPU (Holm p 0.007)", "{x:?}");
    }

    /// The registration reads a learner's map when all of its runs are in, on every plant: a
    /// plant complete for a learner still missing runs on the other is not read; a run without
    /// CPU by range counts as missing.
    #[test]
    fn a_learner_is_read_only_when_complete_on_every_plant() {
        let h =
            load(&SPEC.replace(r#"plants = ["iss"]"#, r#"plants = ["iss", "ground"]"#)).unwrap();
        let mut rows = complete_rows([-20, -22, -24], [-10, -7, -13]);
        assert_eq!(learner_missing(&h, &rows, Learner::Sac), 6);
        let v = lever_verdicts(&h, &rows);
        let iss = v
            .iter()
            .find(|x| x.plant == "iss" && x.learner == "sac")
            .unwrap();
        assert_eq!(iss.verdict, "incomplete (runs missing: 6)", "{iss:?}");
        let md = render(&h, &rows, "test", None);
        assert!(
            md.contains("**Incomplete**: 0 of 6 runs missing here, 6 of 12 for sac"),
            "{md}"
        );
        for r in rows.clone() {
            rows.push(HeadroomRow {
                plant: "ground".into(),
                ..r
            });
        }
        assert_eq!(learner_missing(&h, &rows, Learner::Sac), 0);
        rows[0].cpu_util_range_pct = None;
        assert_eq!(missing(&h, &rows, "iss", Learner::Sac), 1);
        assert_eq!(missing(&h, &rows, "ground", Learner::Sac), 0);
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
        assert!(
            md.contains("**Incomplete**: 1 of 6 runs missing here"),
            "{md}"
        );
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

    /// Ten pairs with this interval and MDE, no test.
    fn stat(lo: f64, hi: f64, mde: f64) -> PairedStat {
        PairedStat {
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
        }
    }

    /// A setting without a t-test (no variance) leaves Holm's family smaller; the verdict says
    /// when it rests on that (DEVIATIONS.md, 4).
    #[test]
    fn a_verdict_that_needs_the_smaller_family_says_so() {
        let h = load(SPEC).unwrap();
        let settings = h.settings_of(Learner::SacLagrangian);
        let tested = |p: f64| PairedStat {
            t_p: Some(p),
            t_p_holm: Some(p),
            ..stat(-30.0, -5.0, 10.0)
        };
        // safety 0.6 tested (p 0.03, alone in its family); cost 0.05 every difference +3.
        let untested = PairedStat {
            mean: Some(3.0),
            ci_lo: None,
            ci_hi: None,
            mde: None,
            ..stat(0.0, 0.0, 0.0)
        };
        let v = vec![tested(0.03), untested.clone()];
        let c = vec![stat(-1.0, 1.0, 2.0), stat(-1.0, 1.0, 2.0)];
        let whole_v = whole_family(&v).unwrap();
        assert_eq!(whole_v[0].t_p_holm, Some(0.06));
        assert_eq!(whole_v[1].t_p_holm, None);
        assert!(whole_family(&c).is_none());
        let table = Table { v: &v, c: &c };
        let whole = Table { v: &whole_v, c: &c };
        let (verdict, words) = lever_verdict(&settings, Lever::SafetyWeight, &table, &whole);
        assert_eq!(
            verdict,
            "headroom, but not with Holm's family counted whole (DEVIATIONS.md, 4)"
        );
        assert_eq!(words, "safety 0.6: fewer violations (Holm p 0.030)");
        // With p 0.01 it survives either way.
        let v = vec![tested(0.01), untested];
        let whole_v = whole_family(&v).unwrap();
        let (table, whole) = (Table { v: &v, c: &c }, Table { v: &whole_v, c: &c });
        let (verdict, _) = lever_verdict(&settings, Lever::SafetyWeight, &table, &whole);
        assert_eq!(verdict, "headroom");
    }

    #[test]
    fn the_reading_needs_the_whole_interval_on_the_better_side() {
        let st = stat;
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
