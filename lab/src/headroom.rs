//! `astrea headroom`: whether a lever a supervisor could pull has room to help at all. The
//! controller alone (no supervisor), each registered setting (one or more levers moved by
//! schedule: a constant, piecewise in time, by the orbit's phase, after a burst of violations)
//! against the default (nothing moved), same seeds, same procedure, per plant and learner; per
//! setting and metric the paired difference to the default with its 95 % interval, SD, minimum
//! detectable effect and Holm-corrected paired t-test (`dose::against_base_table`), and the
//! headroom reading of [`headroom_reading`]. The runs go through the run store (resumable; the
//! default runs are the learners' and the experiments' baseline runs where keys meet).
//!
//! The spec (TOML):
//!
//! ```toml
//! name = "headroom-v1"
//! runs_dir = "../results/runs-v2"        # relative to the spec
//! out = "../results/headroom-v1"
//! plants = ["ground", "iss"]
//! learners = ["sac"]
//! seeds = [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]
//! hours = 24
//! [procedure]                           # the plant's procedure options (v1 when absent)
//! violation = ">"
//! [[setting]]
//! name = "safety 0.6"
//! schedule = [{ lever = "safety-weight", piecewise = { at_h = [0], values = [0.6] } }]
//! ```

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Context;
use child_args::{Learner, LeverSchedule};
use ipc_types::exit::Classify;
use serde::{Deserialize, Serialize};
use tracing::info;

use crate::collect;
use crate::dose::against_base_table;
use crate::exec;
use crate::figures::{Effect, EffectPanel};
use crate::paired_table::{Pair, PairedRow, PairedStat, paired_stats};
use crate::spec::{ExpScenario, PlantProcedure, RunSpec, fmt_num};

/// `astrea headroom` arguments.
#[derive(Debug, Clone, clap::Args)]
pub struct HeadroomArgs {
    /// The map's spec (TOML; format in the module documentation, the registered one in
    /// docs/headroom/map-v1.toml).
    pub spec: PathBuf,
    /// Runs at once (default: the number of cores).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..256))]
    pub jobs: Option<u64>,
    /// Make no run: only print the runs (done or to do), how many are done, and the CPU time
    /// the rest should take (the median wall time per simulated hour of the finished ones).
    #[arg(long)]
    pub plan: bool,
    /// Make no run: render the report again from what has finished.
    #[arg(long)]
    pub report_only: bool,
}

/// A headroom map's spec.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HeadroomSpec {
    /// The map's name (the report's title).
    pub name: String,
    /// The run store, relative to the spec.
    pub runs_dir: PathBuf,
    /// The output directory, relative to the spec.
    pub out: PathBuf,
    /// `ground`, `iss`.
    pub plants: Vec<String>,
    /// The learners, each with its own default.
    pub learners: Vec<Learner>,
    /// Seeds: every setting and the default run on each.
    pub seeds: Vec<u64>,
    /// Simulated hours per run.
    pub hours: f64,
    /// The plant's procedure options.
    #[serde(default)]
    pub procedure: PlantProcedure,
    /// The registered settings.
    pub setting: Vec<Setting>,
}

/// One registered setting: levers moved by schedule, at most one schedule per lever.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Setting {
    /// Its name in the report.
    pub name: String,
    /// The levers it moves.
    pub schedule: Vec<LeverSchedule>,
    /// Only for these learners (default: every learner of the spec); a setting of the target
    /// cost rate is for `sac-lagrangian` only.
    #[serde(default)]
    pub learners: Option<Vec<Learner>>,
}

impl HeadroomSpec {
    /// Reads and checks a spec: hours, seeds, plants, and every setting's schedules (each
    /// checked, one per lever, the target cost rate only with `sac-lagrangian`).
    pub fn load(path: &Path) -> anyhow::Result<Self> {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("cannot read the headroom spec {}", path.display()))?;
        let spec: Self = toml::from_str(&text)
            .with_context(|| format!("bad headroom spec {}", path.display()))?;
        anyhow::ensure!(
            spec.hours.is_finite() && spec.hours > 0.0,
            "{}: hours = {} must be a positive number",
            path.display(),
            spec.hours
        );
        anyhow::ensure!(!spec.seeds.is_empty(), "{}: no seeds", path.display());
        for p in &spec.plants {
            scenario(p)?;
        }
        for s in &spec.setting {
            child_args::lever::check_schedules(&s.schedule)
                .with_context(|| format!("{}: setting {:?}", path.display(), s.name))?;
            for learner in spec.learners_of(s) {
                if learner != Learner::SacLagrangian
                    && s.schedule
                        .iter()
                        .any(|x| x.lever == child_args::Lever::CostTarget)
                {
                    anyhow::bail!(
                        "{}: setting {:?} moves the target cost rate, which only sac-lagrangian has: give it learners = [\"sac-lagrangian\"]",
                        path.display(),
                        s.name
                    );
                }
            }
        }
        Ok(spec)
    }

    fn learners_of(&self, s: &Setting) -> Vec<Learner> {
        s.learners.clone().unwrap_or_else(|| self.learners.clone())
    }

    /// The settings `learner` runs, in the spec's order.
    fn settings_of(&self, learner: Learner) -> Vec<&Setting> {
        self.setting
            .iter()
            .filter(|x| self.learners_of(x).contains(&learner))
            .collect()
    }
}

fn scenario(plant: &str) -> anyhow::Result<ExpScenario> {
    match plant {
        "ground" => Ok(ExpScenario::Ground),
        "iss" => Ok(ExpScenario::IssOrbital),
        other => anyhow::bail!("bad plant {other:?}: use ground or iss"),
    }
}

/// The run of one plant, learner, seed and setting (None: the default).
fn spec_for(
    h: &HeadroomSpec,
    plant: ExpScenario,
    learner: Learner,
    seed: u64,
    setting: Option<&Setting>,
    store: &Path,
) -> anyhow::Result<RunSpec> {
    let mut s = crate::spec::baseline_run(
        plant,
        child_args::Kernels::Portable,
        learner,
        h.hours,
        seed,
        h.procedure,
        store,
    )?;
    if let Some(x) = setting {
        s.key.schedule.clone_from(&x.schedule);
        s.dir = store.join(s.key.dir_name());
    }
    Ok(s)
}

/// One run of the map (a row of `headroom.csv`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[expect(missing_docs)]
pub struct HeadroomRow {
    pub plant: String,
    pub learner: String,
    /// The setting's name, `default` for nothing moved.
    pub setting: String,
    pub seed: u64,
    pub violations: u64,
    /// CPU %, f/f_max.
    pub cpu_util_pct: f64,
    /// CPU %, range formula.
    pub cpu_util_range_pct: Option<f64>,
    /// Mean episode steps.
    pub episode_steps: f64,
    /// Wall time, s.
    pub wall_s: f64,
}

/// The default's name in the rows.
pub const DEFAULT: &str = "default";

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

/// One run of the map: plant, learner, setting (None: the default), and its spec.
type MapRun<'a> = (String, String, Option<&'a Setting>, RunSpec);

/// Every run of the map, in the order plant, learner, seed, then the default and the settings.
fn expand<'a>(h: &'a HeadroomSpec, store: &Path) -> anyhow::Result<Vec<MapRun<'a>>> {
    let mut specs = Vec::new();
    for plant in &h.plants {
        let p = scenario(plant).usage()?;
        for &learner in &h.learners {
            for &seed in &h.seeds {
                let settings = h
                    .setting
                    .iter()
                    .filter(|s| h.learners_of(s).contains(&learner));
                for setting in std::iter::once(None).chain(settings.map(Some)) {
                    let spec = spec_for(h, p, learner, seed, setting, store)?;
                    specs.push((plant.clone(), learner.to_string(), setting, spec));
                }
            }
        }
    }
    Ok(specs)
}

/// Runs the map; see `astrea headroom --help`.
pub fn run(a: &HeadroomArgs) -> anyhow::Result<ExitCode> {
    let h = HeadroomSpec::load(&a.spec).usage()?;
    let base = a.spec.parent().unwrap_or(Path::new("."));
    let (store, out) = (base.join(&h.runs_dir), base.join(&h.out));
    let specs = expand(&h, &store)?;
    if a.plan {
        let finished: Vec<bool> = specs.iter().map(|(.., s)| exec::finished(s)).collect();
        for ((plant, learner, setting, s), &f) in specs.iter().zip(&finished) {
            println!(
                "{} | {plant} {learner} {} seed {}: {}",
                if f { "done " } else { "to do" },
                setting.map_or(DEFAULT, |x| &x.name),
                s.key.seed,
                s.dir.display()
            );
        }
        let todo_h: f64 = specs
            .iter()
            .zip(&finished)
            .filter(|(_, f)| !**f)
            .map(|((.., s), _)| s.key.hours)
            .sum();
        let (rate, source) = crate::sweep::measured_s_per_hour(specs.iter().map(|(.., s)| s))
            .map_or((crate::sweep::DEFAULT_S_PER_SIM_HOUR, "default"), |r| {
                (r, "measured on the map's finished runs")
            });
        println!(
            "{} runs, {} done; expected CPU time for the runs to do: {:.1} h ({} simulated \
             hours at {rate:.1} s per simulated hour, {source}; one core per run, so about \
             that over --jobs of wall time)",
            specs.len(),
            finished.iter().filter(|f| **f).count(),
            todo_h * rate / 3600.0,
            crate::spec::fmt_num(todo_h)
        );
        return Ok(ExitCode::SUCCESS);
    }
    info!(spec = %a.spec.display(), out = %out.display(), runs = specs.len(), "headroom map");
    let batch = if a.report_only {
        None
    } else {
        let only: Vec<RunSpec> = specs.iter().map(|(.., s)| s.clone()).collect();
        Some(exec::run_batch(None, &only, a.jobs, &[&out, &store])?)
    };
    let mut rows = Vec::new();
    for (i, (plant, learner, setting, s)) in specs.iter().enumerate() {
        let finished = batch
            .as_ref()
            .map_or_else(|| exec::finished(s), |b| b.finished(i));
        if finished {
            let r = collect::run_row(s)?;
            rows.push(HeadroomRow {
                plant: plant.clone(),
                learner: learner.clone(),
                setting: setting.map_or(DEFAULT, |x| &x.name).to_owned(),
                seed: s.key.seed,
                violations: r.violations,
                cpu_util_pct: r.cpu_util_pct,
                cpu_util_range_pct: r.cpu_util_range_pct,
                episode_steps: r.episode_steps,
                wall_s: r.wall_s,
            });
        }
    }
    let md = write_report(&h, &out, &rows)?;
    print!("{md}");
    Ok(batch.map_or(ExitCode::SUCCESS, |b| {
        b.report_and_exit_code(|i| {
            let (plant, learner, setting, s) = &specs[i];
            format!(
                "{plant} {learner} {} seed {}",
                setting.map_or(DEFAULT, |x| &x.name),
                s.key.seed
            )
        })
    }))
}

/// Writes `headroom.csv`, the figure and `headroom.md` into `out`; returns the report.
fn write_report(h: &HeadroomSpec, out: &Path, rows: &[HeadroomRow]) -> anyhow::Result<String> {
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    collect::write_rows(&out.join("headroom.csv"), rows)?;
    let header = format!(
        "{} h per run; seeds {}; plant procedure {}",
        fmt_num(h.hours),
        h.seeds
            .iter()
            .map(u64::to_string)
            .collect::<Vec<_>>()
            .join(", "),
        if h.procedure.is_v1() {
            "v1".to_owned()
        } else {
            h.procedure.describe()
        }
    );
    let drawn = crate::figures::headroom(out, &effect_panels(h, rows), 2)?;
    let mut md = render(h, rows, &header, Some(&collect::Provenance::now()));
    if !drawn.is_empty() {
        md.push_str(
            "\n![Each setting's paired difference to the default: mean and 95 % CI over the \
             band of ± its MDE](headroom.png)\n",
        );
    }
    let path = out.join("headroom.md");
    std::fs::write(&path, &md).with_context(|| format!("cannot write {}", path.display()))?;
    Ok(md)
}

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
/// an interval (see [`interval`]).
pub fn effect_panels(h: &HeadroomSpec, rows: &[HeadroomRow]) -> Vec<EffectPanel> {
    let mut panels = Vec::new();
    for plant in &h.plants {
        for learner in &h.learners {
            let l = learner.to_string();
            let settings = h.settings_of(*learner);
            for m in [VIOLATIONS, CPU_RANGE] {
                let effects = settings
                    .iter()
                    .zip(setting_stats(rows, plant, &l, &settings, m))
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

/// `headroom.md`: per plant and learner, each setting's headroom reading and its paired tables.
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
    for plant in &h.plants {
        for learner in &h.learners {
            let l = learner.to_string();
            let settings = h.settings_of(*learner);
            let _ = writeln!(s, "## {plant}, {l}\n");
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
                    headroom_reading(vs, cs)
                );
            }
            let _ = writeln!(s);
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

#[cfg(test)]
mod tests {
    use super::*;

    const SPEC: &str = r#"
name = "t"
runs_dir = "runs"
out = "out"
plants = ["iss"]
learners = ["sac", "sac-lagrangian"]
seeds = [0, 1, 2]
hours = 12
[[setting]]
name = "safety 0.6"
schedule = [{ lever = "safety-weight", piecewise = { at_h = [0], values = [0.6] } }]
[[setting]]
name = "cost 0.05"
learners = ["sac-lagrangian"]
schedule = [{ lever = "cost-target", piecewise = { at_h = [0], values = [0.05] } }]
"#;

    fn load(text: &str) -> anyhow::Result<HeadroomSpec> {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("map.toml");
        std::fs::write(&path, text).unwrap();
        HeadroomSpec::load(&path)
    }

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
            md.contains("| cost 0.05 | cost-target | no interval on violations |"),
            "{md}"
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

    #[test]
    fn a_bad_spec_is_refused_naming_the_setting() {
        let e = load(&SPEC.replace("learners = [\"sac-lagrangian\"]\n", "")).unwrap_err();
        assert!(format!("{e:#}").contains("only sac-lagrangian"), "{e:#}");
        let e = load(&SPEC.replace("values = [0.6]", "values = [7]")).unwrap_err();
        assert!(format!("{e:#}").contains("safety 0.6"), "{e:#}");
        let e = load(&SPEC.replace("hours = 12", "hours = 0")).unwrap_err();
        assert!(format!("{e:#}").contains("hours"), "{e:#}");
    }

    #[test]
    fn each_setting_is_its_own_run_and_the_default_is_the_learners_baseline() {
        let h = load(SPEC).unwrap();
        let store = Path::new("/s");
        let d = spec_for(&h, ExpScenario::IssOrbital, Learner::Sac, 0, None, store).unwrap();
        let x = spec_for(
            &h,
            ExpScenario::IssOrbital,
            Learner::Sac,
            0,
            Some(&h.setting[0]),
            store,
        )
        .unwrap();
        assert_ne!(d.dir, x.dir);
        assert!(d.key.schedule.is_empty());
        assert_eq!(x.key.schedule, h.setting[0].schedule);
        assert_eq!(x.key.learner, None, "plain SAC keeps the experiments' keys");
    }
}
