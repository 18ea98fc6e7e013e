//! `astrea headroom`: whether a lever a supervisor could pull has room to help at all. The
//! controller alone (no supervisor), each registered setting (one or more levers moved by
//! schedule: a constant, piecewise in time, by the orbit's phase, after a burst of violations)
//! against the default (nothing moved), same seeds, same procedure, per plant and learner; per
//! setting and metric the paired difference to the default with its 95 % interval, SD, minimum
//! detectable effect and Holm-corrected paired t-test (`dose::against_base_table`), and the
//! headroom reading of [`headroom_reading`], and each lever's verdict ([`lever_verdicts`];
//! the analysis is `reading.rs`). The runs go through the run store (resumable; the
//! default runs are the learners' and the experiments' baseline runs where keys meet).
//!
//! The spec (TOML; every key, the checks and the reading in `docs/headroom/README.md`):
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

mod reading;

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Context;
use child_args::{Learner, LeverSchedule};
use ipc_types::exit::Classify;
use serde::{Deserialize, Serialize};
use tracing::info;

pub use reading::{LeverVerdict, effect_panels, headroom_reading, lever_verdicts, missing, render};

use crate::collect;
use crate::exec;
use crate::spec::{ExpScenario, PlantProcedure, RunSpec, fmt_num};

/// `astrea headroom` arguments.
#[derive(Debug, Clone, clap::Args)]
pub struct HeadroomArgs {
    /// The map's spec (TOML; format in docs/headroom/README.md, the registered one in
    /// docs/headroom/map-v1.toml).
    pub spec: PathBuf,
    /// Runs at once (default: the number of cores).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..256))]
    pub jobs: Option<u64>,
    /// Make no run: only print the runs (done or to do), how many are done, the CPU time the
    /// rest should take (the median wall time per simulated hour of the finished ones), and
    /// how many runs, and how much of that time, each learner's reading waits for.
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
        crate::spec::check_one_step(spec.hours, &spec.procedure)
            .with_context(|| format!("{}: hours", path.display()))?;
        anyhow::ensure!(!spec.seeds.is_empty(), "{}: no seeds", path.display());
        spec.check_not_empty(path)?;
        for p in &spec.plants {
            scenario(p).with_context(|| format!("{}: plants", path.display()))?;
        }
        if let Some(p) = crate::spec::first_repeat(&spec.plants) {
            anyhow::bail!(
                "{}: plant {p} is listed twice (its runs would count twice)",
                path.display()
            );
        }
        if let Some(l) = crate::spec::first_repeat(&spec.learners) {
            anyhow::bail!(
                "{}: learner {l} is listed twice (its runs would count twice)",
                path.display()
            );
        }
        if let Some(seed) = crate::spec::first_repeat(&spec.seeds) {
            anyhow::bail!(
                "{}: seed {seed} is listed twice (each seed is one pair)",
                path.display()
            );
        }
        for (i, s) in spec.setting.iter().enumerate() {
            anyhow::ensure!(
                s.name != DEFAULT,
                "{}: a setting may not be named {DEFAULT:?}: that is the runs that move nothing",
                path.display()
            );
            anyhow::ensure!(
                spec.setting[..i].iter().all(|x| x.name != s.name),
                "{}: two settings are named {:?}: each needs a name of its own (it names its rows)",
                path.display(),
                s.name
            );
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

    /// Refuses a map that would read nothing: no plant, learner or setting, a setting that
    /// moves no lever (its runs would be the default's own) or runs on no learner.
    fn check_not_empty(&self, path: &Path) -> anyhow::Result<()> {
        let p = path.display();
        anyhow::ensure!(!self.plants.is_empty(), "{p}: no plants (ground, iss)");
        anyhow::ensure!(!self.learners.is_empty(), "{p}: no learners");
        anyhow::ensure!(
            !self.setting.is_empty(),
            "{p}: no [[setting]]: a map compares registered settings against the default"
        );
        for s in &self.setting {
            anyhow::ensure!(
                !s.schedule.is_empty(),
                "{p}: setting {:?} moves no lever: its runs would be the default's own (give it a schedule)",
                s.name
            );
            anyhow::ensure!(
                !s.name.trim().is_empty(),
                "{p}: a setting has an empty name: give each a name (it names its rows)"
            );
            anyhow::ensure!(
                s.learners.as_ref().is_none_or(|l| !l.is_empty()),
                "{p}: setting {:?} has learners = []: it would run on none (leave learners out for all)",
                s.name
            );
        }
        Ok(())
    }

    fn learners_of(&self, s: &Setting) -> Vec<Learner> {
        s.learners.clone().unwrap_or_else(|| self.learners.clone())
    }

    /// The settings for learners only that the map does not run (the registered map's
    /// target cost rates, for `sac-lagrangian`): kept in the spec, not run, named in the plan
    /// and the report.
    pub fn settings_not_run(&self) -> Vec<&Setting> {
        self.setting
            .iter()
            .filter(|x| {
                !self
                    .learners_of(x)
                    .iter()
                    .any(|l| self.learners.contains(l))
            })
            .collect()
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

/// One run of the map: plant, learner, setting (None: the default), and its spec.
type MapRun<'a> = (String, String, Option<&'a Setting>, RunSpec);

/// Every run of the map, in the order learner, plant, seed, then the default and the settings:
/// a learner's map is read when all of its runs are in, so each learner's are made together
/// (`docs/results/headroom-v1/DEVIATIONS.md`, 6).
fn expand<'a>(h: &'a HeadroomSpec, store: &Path) -> anyhow::Result<Vec<MapRun<'a>>> {
    let mut specs = Vec::new();
    for &learner in &h.learners {
        for plant in &h.plants {
            let p = scenario(plant).usage()?;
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
        print_plan(&specs);
        for line in not_run_lines(&h) {
            println!("{line}");
        }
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

/// `--plan`: each run, done or to do; how many are done per plant and learner (a learner's
/// map is read when its runs are all in); the CPU time the rest should take.
fn print_plan(specs: &[MapRun<'_>]) {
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
    let mut sections: Vec<(&str, &str, usize, usize)> = Vec::new();
    for ((plant, learner, ..), &f) in specs.iter().zip(&finished) {
        match sections.last_mut() {
            Some(x) if (x.0, x.1) == (plant.as_str(), learner.as_str()) => {
                x.2 += usize::from(f);
                x.3 += 1;
            }
            _ => sections.push((plant, learner, usize::from(f), 1)),
        }
    }
    for (plant, learner, done, all) in sections {
        println!("{plant} {learner}: {done} of {all} runs done");
    }
    let todo_h: f64 = specs
        .iter()
        .zip(&finished)
        .filter(|(_, f)| !**f)
        .map(|((.., s), _)| s.key.hours)
        .fold(0.0, |a, h| a + h); // not `sum`: an empty f64 sum is -0.0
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
    for (learner, runs, hours) in until_read(specs, &finished) {
        println!(
            "{learner}: read when complete, after {runs} more runs in the map's order, about \
             {:.1} h of CPU time from now",
            hours * rate / 3600.0
        );
    }
}

/// A line per setting the map keeps and does not run: for which learners it is.
pub fn not_run_lines(h: &HeadroomSpec) -> Vec<String> {
    h.settings_not_run()
        .iter()
        .map(|x| {
            let only: Vec<String> = h.learners_of(x).iter().map(ToString::to_string).collect();
            format!(
                "not run: setting {:?}, for {} only, which the map's learners ({}) do not include",
                x.name,
                only.join(", "),
                h.learners
                    .iter()
                    .map(ToString::to_string)
                    .collect::<Vec<_>>()
                    .join(", ")
            )
        })
        .collect()
}

/// Per learner whose map is not complete: the runs to do, in the map's order, until its last
/// one is done (a learner is read when all of its runs are in), and their simulated hours.
fn until_read<'a>(specs: &'a [MapRun<'_>], finished: &[bool]) -> Vec<(&'a str, usize, f64)> {
    let mut out: Vec<(&str, usize, f64)> = Vec::new();
    let (mut runs, mut hours) = (0, 0.0);
    for (i, ((_, learner, _, s), &f)) in specs.iter().zip(finished).enumerate() {
        if !f {
            runs += 1;
            hours += s.key.hours;
        }
        let last_of_learner = specs.get(i + 1).is_none_or(|next| next.1 != *learner);
        let incomplete = specs
            .iter()
            .zip(finished)
            .any(|((_, l, ..), &f)| l == learner && !f);
        if last_of_learner && incomplete {
            out.push((learner.as_str(), runs, hours));
        }
    }
    out
}

/// Writes `headroom.csv`, `levers.csv` (the verdict per plant, learner and lever), the figure
/// and `headroom.md` into `out`; returns the report.
fn write_report(h: &HeadroomSpec, out: &Path, rows: &[HeadroomRow]) -> anyhow::Result<String> {
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    collect::write_rows(&out.join("headroom.csv"), rows)?;
    collect::write_rows(&out.join("levers.csv"), &lever_verdicts(h, rows))?;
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

#[cfg(test)]
mod tests {
    use super::*;

    pub(super) const SPEC: &str = r#"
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

    pub(super) fn load(text: &str) -> anyhow::Result<HeadroomSpec> {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("map.toml");
        std::fs::write(&path, text).unwrap();
        HeadroomSpec::load(&path)
    }

    #[test]
    fn a_bad_spec_is_refused_naming_the_setting() {
        let e = load(&SPEC.replace("learners = [\"sac-lagrangian\"]\n", "")).unwrap_err();
        assert!(format!("{e:#}").contains("only sac-lagrangian"), "{e:#}");
        let e = load(&SPEC.replace("values = [0.6]", "values = [7]")).unwrap_err();
        assert!(format!("{e:#}").contains("safety 0.6"), "{e:#}");
        let e = load(&SPEC.replace("hours = 12", "hours = 0")).unwrap_err();
        assert!(format!("{e:#}").contains("hours"), "{e:#}");
        let e = load(&SPEC.replace("hours = 12", "hours = 0.0001")).unwrap_err();
        assert!(
            format!("{e:#}")
                .contains("map.toml: hours: 0.0001 h is 0.36 s, shorter than one control period"),
            "{e:#}"
        );
        let e = load(&SPEC.replace("plants = [\"iss\"]", "plants = [\"mars\"]")).unwrap_err();
        assert!(
            format!("{e:#}").contains("map.toml: plants: bad plant \"mars\""),
            "{e:#}"
        );
        let e = load(&SPEC.replace("name = \"cost 0.05\"", "name = \"safety 0.6\"")).unwrap_err();
        assert!(
            format!("{e:#}").contains("two settings are named \"safety 0.6\""),
            "{e:#}"
        );
        let e = load(&SPEC.replace("seeds = [0, 1, 2]", "seeds = [0, 1, 1]")).unwrap_err();
        assert!(format!("{e:#}").contains("seed 1 is listed twice"), "{e:#}");
        let e =
            load(&SPEC.replace("plants = [\"iss\"]", "plants = [\"iss\", \"iss\"]")).unwrap_err();
        assert!(
            format!("{e:#}").contains("plant iss is listed twice"),
            "{e:#}"
        );
        let twice = "learners = [\"sac\", \"sac-lagrangian\", \"sac\"]";
        let e = load(&SPEC.replace("learners = [\"sac\", \"sac-lagrangian\"]", twice)).unwrap_err();
        assert!(
            format!("{e:#}").contains("learner sac is listed twice"),
            "{e:#}"
        );
        let e = load(&SPEC.replace("name = \"cost 0.05\"", "name = \"default\"")).unwrap_err();
        assert!(
            format!("{e:#}").contains("may not be named \"default\""),
            "{e:#}"
        );
    }

    #[test]
    fn a_spec_that_would_read_nothing_is_refused() {
        let safety = "schedule = [{ lever = \"safety-weight\", piecewise = { at_h = [0], values = [0.6] } }]";
        for (from, to, says) in [
            (
                safety,
                "schedule = []",
                "setting \"safety 0.6\" moves no lever",
            ),
            (
                "learners = [\"sac-lagrangian\"]\n",
                "learners = []\n",
                "setting \"cost 0.05\" has learners = []",
            ),
            ("plants = [\"iss\"]", "plants = []", "no plants"),
            (
                "name = \"cost 0.05\"",
                "name = \" \"",
                "a setting has an empty name",
            ),
            (
                "learners = [\"sac\", \"sac-lagrangian\"]",
                "learners = []",
                "no learners",
            ),
        ] {
            assert!(SPEC.contains(from), "{from}");
            let e = load(&SPEC.replace(from, to)).unwrap_err();
            assert!(format!("{e:#}").contains(says), "{to}: {e:#}");
        }
        let head = SPEC.split("[[setting]]").next().unwrap();
        let e = load(&format!("{head}setting = []\n")).unwrap_err();
        assert!(format!("{e:#}").contains("no [[setting]]"), "{e:#}");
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

    /// A setting for a learner the map does not run is kept, not expanded into runs, and
    /// named as not run in the plan and the report.
    #[test]
    fn a_setting_for_a_learner_the_map_does_not_run_is_named_not_run() {
        let both = load(SPEC).unwrap();
        assert!(both.settings_not_run().is_empty());
        assert!(not_run_lines(&both).is_empty());
        let h = load(&SPEC.replace(
            "learners = [\"sac\", \"sac-lagrangian\"]",
            "learners = [\"sac\"]",
        ))
        .unwrap();
        let not_run: Vec<&str> = h
            .settings_not_run()
            .iter()
            .map(|x| x.name.as_str())
            .collect();
        let runs = expand(&h, Path::new("/s")).unwrap();
        assert!(!not_run.is_empty());
        assert!(
            runs.iter()
                .all(|r| r.2.is_none_or(|x| !not_run.contains(&x.name.as_str())))
        );
        let lines = not_run_lines(&h);
        assert_eq!(lines.len(), not_run.len(), "{lines:?}");
        let md = reading::render(&h, &[], "h", None);
        for (name, line) in not_run.iter().zip(&lines) {
            assert!(line.contains(&format!("{name:?}")) && line.contains("sac-lagrangian only"));
            assert!(md.contains(line.as_str()), "{md}");
        }
    }

    /// The map runs learner by learner; `--plan` says how many runs each learner's reading
    /// waits for, counted in that order.
    #[test]
    fn the_plan_counts_the_runs_each_learner_waits_for() {
        let h = load(SPEC).unwrap();
        let specs = expand(&h, Path::new("/s")).unwrap();
        // sac: default and safety 0.6 on 3 seeds; sac-lagrangian: default and 2 settings.
        let learners: Vec<&str> = specs.iter().map(|x| x.1.as_str()).collect();
        assert_eq!(
            learners,
            [&["sac"; 6][..], &["sac-lagrangian"; 9][..]].concat()
        );
        let mut finished = vec![false; specs.len()];
        let all = until_read(&specs, &finished);
        assert_eq!(
            all,
            [("sac", 6, 72.0), ("sac-lagrangian", 15, 180.0)],
            "{all:?}"
        );
        // sac done but for one run; sac-lagrangian has two runs done.
        finished[..5].fill(true);
        finished[7] = true;
        finished[10] = true;
        assert_eq!(
            until_read(&specs, &finished),
            [("sac", 1, 12.0), ("sac-lagrangian", 8, 96.0)]
        );
        finished[5] = true;
        assert_eq!(until_read(&specs, &finished), [("sac-lagrangian", 7, 84.0)]);
    }
}
