//! `astrea compare A B`: the agentic arms of two experiments against each other, paired by
//! seed: the pre-registration's content control (SmolLM2's decisions against the `random`
//! supervisor's, the same seed meaning the same plant noise and the same initial networks), or
//! one supervisor under two α semantics.
//!
//! Both experiments must be of the same scenario, length, procedure and learner (else the
//! comparison is refused, exit 2); other differences (supervisor, lever, window, latency, α
//! semantics) are what is
//! compared and are listed in the report. The analysis is the experiments' own paired analysis
//! (per-seed differences A − B, mean with a 95 % CI, paired t-test, exact sign-flip test, Holm
//! across the rows); seeds whose two agentic runs are the same step for step are named and
//! counted out. Writes `compare.md` and `compare.csv`.

use std::collections::BTreeSet;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::Context;
use ipc_types::exit::Classify;

use crate::collect::{self, MergedEpisode, Results, RunRow};
use crate::paired_table::{Pair, PairedRow, paired_stats, paired_table};
use crate::report::RUN_METRICS;
use crate::spec::{Arm, fmt_num};

/// `astrea compare`.
#[derive(Debug, clap::Args)]
pub struct CompareArgs {
    /// The first experiment's --out directory (differences are A − B).
    pub a: PathBuf,
    /// The second experiment's --out directory.
    pub b: PathBuf,
    /// Where compare.md and compare.csv go. Default: A/compare-<B's directory name>.
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// One experiment as the comparison reads it.
pub(crate) struct Side {
    pub(crate) dir: PathBuf,
    pub(crate) results: Results,
    pub(crate) runs: Vec<RunRow>,
    pub(crate) episodes: Vec<MergedEpisode>,
}

impl Side {
    /// Reads an experiment's --out directory (exit 2 when it is not one).
    pub(crate) fn read(dir: &Path) -> anyhow::Result<Side> {
        let path = dir.join("results.json");
        let text = std::fs::read_to_string(&path)
            .with_context(|| {
                format!(
                    "cannot read {}: is {} an experiment's --out directory?",
                    path.display(),
                    dir.display()
                )
            })
            .usage()?;
        let results: Results = serde_json::from_str(&text)
            .with_context(|| format!("{} is not an experiment's results.json", path.display()))
            .usage()?;
        Ok(Side {
            dir: dir.to_path_buf(),
            results,
            runs: collect::read_runs(dir)?,
            episodes: collect::read_merged(&dir.join(run_record::EPISODES_CSV))?,
        })
    }

    /// The supervisor and α semantics, the arm's name in the report.
    fn label(&self) -> String {
        let r = &self.results;
        format!(
            "{} {}",
            r.supervisor,
            r.alpha_semantics.as_deref().unwrap_or("freeze")
        )
    }

    fn agentic(&self, seed: u64) -> Option<&RunRow> {
        self.runs
            .iter()
            .find(|r| r.arm == Arm::Agentic && r.seed == seed)
    }

    fn baseline(&self, seed: u64) -> Option<&RunRow> {
        self.runs
            .iter()
            .find(|r| r.arm == Arm::Baseline && r.seed == seed)
    }

    fn agentic_episodes(&self, seed: u64) -> Vec<&run_record::EpisodeRow> {
        self.episodes
            .iter()
            .filter(|e| e.arm == Arm::Agentic && e.seed == seed)
            .map(|e| &e.row)
            .collect()
    }
}

/// Refuses two experiments that differ in what must be the same.
fn check_comparable(a: &Results, b: &Results) -> anyhow::Result<()> {
    let mut differ = Vec::new();
    if a.scenario != b.scenario {
        differ.push(format!("scenario {} vs {}", a.scenario, b.scenario));
    }
    if a.hours != b.hours {
        differ.push(format!("{} h vs {} h", fmt_num(a.hours), fmt_num(b.hours)));
    }
    if a.procedure_options != b.procedure_options {
        let name = |p: &thermal_plant::PlantProcedure| {
            if p.is_v1() {
                "v1".to_owned()
            } else {
                p.describe()
            }
        };
        differ.push(format!(
            "procedure {} vs {}",
            name(&a.procedure_options),
            name(&b.procedure_options)
        ));
    }
    if a.learner != b.learner {
        let name = |l: &Option<String>| l.clone().unwrap_or_else(|| "sac".into());
        differ.push(format!(
            "learner {} vs {}",
            name(&a.learner),
            name(&b.learner)
        ));
    }
    if differ.is_empty() {
        Ok(())
    } else {
        Err(ipc_types::exit::usage(format!(
            "the two experiments cannot be paired: {} (compare experiments of one scenario, \
             length, procedure and learner)",
            differ.join(", ")
        )))
    }
}

/// What differs between the two, for the report.
fn differences(a: &Results, b: &Results) -> Vec<String> {
    let mut d = Vec::new();
    let mut one = |what: &str, x: String, y: String| {
        if x != y {
            d.push(format!("{what}: {x} (A) vs {y} (B)"));
        }
    };
    one("supervisor", a.supervisor.clone(), b.supervisor.clone());
    one(
        "lever",
        a.lever.clone().unwrap_or_else(|| "alpha".into()),
        b.lever.clone().unwrap_or_else(|| "alpha".into()),
    );
    one(
        "α semantics",
        a.alpha_semantics.clone().unwrap_or_else(|| "freeze".into()),
        b.alpha_semantics.clone().unwrap_or_else(|| "freeze".into()),
    );
    one(
        "window",
        format!("{} min", fmt_num(a.window_min)),
        format!("{} min", fmt_num(b.window_min)),
    );
    one("latency", a.latency_model.clone(), b.latency_model.clone());
    d
}

/// The comparison: its rows (metric, duration, per-seed A − B), the seeds counted out as
/// identical, and the seeds whose baselines are not the same run.
/// `whole` names the whole run's duration (`24 h`).
fn analyse<'a>(
    a: &Side,
    b: &Side,
    whole: &'a str,
) -> (Vec<PairedRow<'a>>, BTreeSet<u64>, Vec<u64>) {
    let seeds: BTreeSet<u64> = a
        .runs
        .iter()
        .filter(|r| r.arm == Arm::Agentic && b.agentic(r.seed).is_some())
        .map(|r| r.seed)
        .collect();
    let identical: BTreeSet<u64> = seeds
        .iter()
        .copied()
        .filter(|&s| {
            let (x, y) = (a.agentic_episodes(s), b.agentic_episodes(s));
            !x.is_empty() && x == y
        })
        .collect();
    let other_baseline: Vec<u64> = seeds
        .iter()
        .copied()
        .filter(|&s| match (a.baseline(s), b.baseline(s)) {
            (Some(x), Some(y)) => x.run_dir != y.run_dir,
            _ => true,
        })
        .collect();
    let r = &a.results;
    let mut durations: Vec<(&'a str, bool)> = Vec::new();
    if r.scenario == "ground" && r.hours > 4.0 {
        durations.push(("first 4 h", true));
    }
    durations.push((whole, false));
    let all: Vec<&RunRow> = a.runs.iter().chain(&b.runs).collect();
    let mut rows = Vec::new();
    for (name, value) in RUN_METRICS {
        if !all.iter().all(|x| value(x, false).is_some()) {
            continue;
        }
        for &(dur, h4) in &durations {
            let pairs = seeds
                .iter()
                .filter(|s| !identical.contains(s))
                .filter_map(|&seed| {
                    Some(Pair {
                        seed,
                        a: value(a.agentic(seed)?, h4)?,
                        b: value(b.agentic(seed)?, h4)?,
                    })
                })
                .collect();
            rows.push(PairedRow {
                metric: name,
                duration: dur,
                pairs,
                paper: None,
            });
        }
    }
    (rows, identical, other_baseline)
}

/// `astrea compare A B`.
pub fn run(args: &CompareArgs) -> anyhow::Result<std::process::ExitCode> {
    let (a, b) = (Side::read(&args.a)?, Side::read(&args.b)?);
    check_comparable(&a.results, &b.results)?;
    let out = args.out.clone().unwrap_or_else(|| {
        let name = b
            .dir
            .file_name()
            .map_or_else(|| "b".into(), |n| n.to_string_lossy().into_owned());
        a.dir.join(format!("compare-{name}"))
    });
    crate::exec::create_out(&out)?;
    let whole = format!("{} h", fmt_num(a.results.hours));
    let (rows, identical, other_baseline) = analyse(&a, &b, &whole);
    let stats = paired_stats(&rows);
    collect::write_rows(&out.join("compare.csv"), &stats)?;
    let provenance = collect::Provenance::now();
    let md = render(
        &a,
        &b,
        &rows,
        &identical,
        &other_baseline,
        Some(&provenance),
    );
    let path = out.join("compare.md");
    std::fs::write(&path, md).with_context(|| format!("cannot write {}", path.display()))?;
    println!(
        "{} pairs ({} identical, counted out). Report: {}",
        rows.first().map_or(0, |r| r.pairs.len()),
        identical.len(),
        path.display()
    );
    Ok(std::process::ExitCode::SUCCESS)
}

fn render(
    a: &Side,
    b: &Side,
    rows: &[PairedRow<'_>],
    identical: &BTreeSet<u64>,
    other_baseline: &[u64],
    provenance: Option<&collect::Provenance>,
) -> String {
    let (la, lb) = (a.label(), b.label());
    let (la, lb) = if la == lb {
        ("A".to_owned(), "B".to_owned())
    } else {
        (la, lb)
    };
    let mut s = String::new();
    let r = &a.results;
    let _ = writeln!(
        s,
        "# {} against {}: {}, {} h\n\nA = `{}`, B = `{}`. Each seed's agentic run of A against \
         the agentic run of B with the same seed (same plant noise, same initial networks): the \
         differences A − B, their mean with a 95 % confidence interval, a paired t-test and an \
         exact sign-flip permutation test, both corrected with Holm's method across the rows \
         (– with fewer than two pairs, or no variance). Violations and episode length are \
         nearly one measurement.\n",
        la,
        lb,
        r.scenario,
        fmt_num(r.hours),
        a.dir.display(),
        b.dir.display()
    );
    if let Some(p) = provenance {
        let _ = writeln!(s, "{}\n", p.line());
    }
    let diffs = differences(&a.results, &b.results);
    if !diffs.is_empty() {
        let _ = writeln!(s, "What differs: {}.\n", diffs.join("; "));
    }
    if identical.is_empty() {
        let _ = writeln!(s, "No pair is identical step for step.\n");
    } else {
        let list: Vec<String> = identical.iter().map(u64::to_string).collect();
        let _ = writeln!(
            s,
            "Identical step for step (neither changed the run differently), counted out: seed \
             {}.\n",
            list.join(", ")
        );
    }
    if !other_baseline.is_empty() {
        let list: Vec<String> = other_baseline.iter().map(u64::to_string).collect();
        let _ = writeln!(
            s,
            "The two experiments' baseline runs are not the same run for seed {} (another run \
             store or version): the pairs still share the seed.\n",
            list.join(", ")
        );
    }
    paired_table(
        &mut s,
        rows,
        (&la, &lb),
        "every metric × duration row",
        false,
    );
    let _ = writeln!(
        s,
        "\nThe paper compares no two supervisors and no two α semantics: it gives no figure to set \
         beside these rows."
    );
    s
}

/// A committed experiment under `docs/results/`, for tests.
#[cfg(test)]
pub(crate) fn committed(name: &str) -> Side {
    Side::read(
        &Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../docs/results")
            .join(name),
    )
    .unwrap()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn experiments_of_different_scenarios_or_lengths_are_refused_and_the_rest_is_listed() {
        let text = std::fs::read_to_string(
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs/results/ground-llm/results.json"),
        )
        .unwrap();
        let a: Results = serde_json::from_str(&text).unwrap();
        let mut b = a.clone();
        b.supervisor = "random".into();
        b.latency_model = "fixed:0".into();
        assert!(check_comparable(&a, &b).is_ok());
        assert_eq!(
            differences(&a, &b),
            [
                "supervisor: llm (A) vs random (B)".to_owned(),
                format!("latency: {} (A) vs fixed:0 (B)", a.latency_model)
            ]
        );
        b.lever = Some("safety-weight".into());
        assert!(check_comparable(&a, &b).is_ok());
        assert!(differences(&a, &b).contains(&"lever: alpha (A) vs safety-weight (B)".to_owned()));
        b.scenario = "iss-orbital".into();
        b.hours = 12.0;
        b.learner = Some("residual-pid".into());
        let e = check_comparable(&a, &b).unwrap_err();
        assert_eq!(ipc_types::exit::code_of(&e), ipc_types::exit::USAGE);
        let msg = format!("{e:#}");
        assert!(
            msg.contains("scenario ground vs iss-orbital")
                && msg.contains("24 h vs 12 h")
                && msg.contains("learner sac vs residual-pid"),
            "{msg}"
        );
    }

    use super::committed;

    #[test]
    fn the_committed_ground_experiments_pair_seed_by_seed() {
        // Procedure v1, 24 h, seeds 0-2, one set of baselines. Violations of the agentic runs:
        // SmolLM2 323, 333, 337; rules 293, 262, 287.
        let (a, b) = (committed("ground-llm"), committed("ground-rules"));
        let (rows, identical, other_baseline) = analyse(&a, &b, "24 h");
        assert!(identical.is_empty() && other_baseline.is_empty());
        let row = rows
            .iter()
            .find(|r| r.metric == "violations" && r.duration == "24 h")
            .unwrap();
        let d: Vec<(u64, f64)> = row.pairs.iter().map(|p| (p.seed, p.a - p.b)).collect();
        assert_eq!(d, vec![(0, 30.0), (1, 71.0), (2, 50.0)]);
        let stats = paired_stats(&rows);
        let v = stats
            .iter()
            .find(|s| s.metric == "violations" && s.duration == "24 h")
            .unwrap();
        // Mean 50.33, s 20.50, t = 4.25 on 2 degrees of freedom: p 0.051; all three signs
        // positive: sign-flip p 2/8.
        assert!((v.mean.unwrap() - 50.333).abs() < 1e-3);
        assert!((v.t_p.unwrap() - 0.051).abs() < 0.002, "{v:?}");
        assert_eq!(v.sign_flip_p, Some(0.25));
        assert!(rows.iter().any(|r| r.duration == "first 4 h"));
    }

    #[test]
    fn an_experiment_against_itself_is_identical_in_every_pair() {
        let a = committed("ground-rules");
        let (rows, identical, _) = analyse(&a, &committed("ground-rules"), "24 h");
        assert_eq!(identical, BTreeSet::from([0, 1, 2]));
        assert!(rows.iter().all(|r| r.pairs.is_empty()));
        let md = render(&a, &a, &rows, &identical, &[], None);
        assert!(md.contains("counted out: seed 0, 1, 2"), "{md}");
        assert!(md.contains("A − B"), "{md}");
    }
}
