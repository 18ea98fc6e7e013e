//! The committed results under `docs/results/` and `docs/results/v2/` still read with today's types: every merged CSV
//! parses into the rows of the `run-record` crate, and `results.json` and `report.md` computed
//! from the committed CSVs equal the committed ones (the figures are not redrawn here).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};

use lab::collect::{self, MergedAlpha, MergedEpisode, MergedTelemetry, Results};

/// The directories under `docs/results/` and `docs/results/<sub>` (each of `subs`) that `keep`
/// keeps, sorted.
fn result_dirs(subs: &[&str], keep: impl Fn(&Path) -> bool) -> Vec<PathBuf> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs/results");
    let mut dirs: Vec<PathBuf> = std::iter::once(root.clone())
        .chain(subs.iter().map(|s| root.join(s)))
        .filter(|d| d.is_dir())
        .flat_map(|d| std::fs::read_dir(d).unwrap())
        .map(|e| e.unwrap().path())
        .filter(|p| keep(p))
        .collect();
    dirs.sort();
    dirs
}

/// The experiments' output directories: procedure v1's in `docs/results/`, procedure v2's in
/// `docs/results/v2/`. An experiment's directory has its merged episodes beside results.json;
/// a learners' comparison has a results.json of another kind and its own test.
fn experiments() -> Vec<PathBuf> {
    result_dirs(&["v2"], |p| {
        p.join("results.json").is_file() && p.join(run_record::EPISODES_CSV).is_file()
    })
}

#[test]
fn the_committed_results_are_reproduced_from_their_csvs() {
    let dirs = experiments();
    assert!(!dirs.is_empty(), "no committed results found");
    for dir in dirs {
        let name = dir.display();
        let committed: Results =
            serde_json::from_str(&std::fs::read_to_string(dir.join("results.json")).unwrap())
                .unwrap();
        let runs = collect::read_runs(&dir).unwrap();
        let alpha: Vec<MergedAlpha> =
            collect::read_merged(&dir.join(run_record::ALPHA_CSV)).unwrap();
        let episodes: Vec<MergedEpisode> =
            collect::read_merged(&dir.join(run_record::EPISODES_CSV)).unwrap();
        let telemetry: Vec<MergedTelemetry> =
            collect::read_merged(&dir.join(run_record::TELEMETRY_CSV)).unwrap();
        assert!(
            !alpha.is_empty() && !episodes.is_empty() && !telemetry.is_empty(),
            "{name}"
        );
        assert!(
            episodes
                .iter()
                .any(|e| e.row.end == run_record::EpisodeEnd::Terminated && e.row.violated),
            "{name}"
        );

        let results = Results::new(committed.meta(), &runs, &alpha);
        assert_eq!(results, committed, "{name}: results.json");

        let figures: Vec<String> = [
            "episode_length",
            "temperature",
            "alpha",
            "latency",
            "repetitions",
        ]
        .into_iter()
        .filter(|f| dir.join(format!("{f}.png")).is_file())
        .map(str::to_owned)
        .collect();
        let policies = lab::policies::read(&dir)
            .unwrap()
            .unwrap_or_else(|| panic!("{name}: no policies.csv"));
        let report =
            lab::report::render(&results, &runs, &alpha, &episodes, &policies, &figures).unwrap();
        assert_eq!(
            report,
            std::fs::read_to_string(dir.join("report.md")).unwrap(),
            "{name}: report.md"
        );
    }
}

/// Every committed run's `key.json` reads into today's typed [`lab::spec::RunKey`] and names
/// the directory it is in: the typed settings write the same key, byte for byte, as the
/// strings they replaced, so no committed run is made again.
#[test]
fn every_committed_run_key_names_its_own_directory() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs/results");
    let mut seen = 0;
    for store in ["runs", "runs-v2", "runs-crossover-v2"] {
        let Ok(entries) = std::fs::read_dir(root.join(store)) else {
            continue;
        };
        for e in entries {
            let dir = e.unwrap().path();
            let Ok(text) = std::fs::read_to_string(dir.join("key.json")) else {
                continue;
            };
            let key: lab::spec::RunKey =
                serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", dir.display()));
            assert_eq!(
                key.dir_name(),
                dir.file_name().unwrap().to_string_lossy(),
                "{}",
                dir.display()
            );
            seen += 1;
        }
    }
    assert!(seen > 100, "only {seen} committed runs found");
}

/// The launcher's `[controller]` and a lab run of the same settings give the controller the
/// same words for them: both go through `child_args::ControllerArgs::to_argv`.
#[test]
fn a_launcher_config_and_a_lab_run_of_the_same_settings_give_the_same_argv() {
    let cfg: launcher::config::Config = toml::from_str(
        "[controller]\nplant = \"sim\"\nscenario = \"ground\"\nmode = \"supervised\"\n\
         speed = \"max\"\nseed = 3\nlatency = \"paper:3.0\"\n",
    )
    .unwrap();
    let plan = lab::spec::Plan {
        kernels: child_args::Kernels::Portable,
        learner: child_args::Learner::Sac,
        scenario: lab::spec::ExpScenario::Ground,
        hours: 24.0,
        repetitions: 1,
        supervisor: lab::spec::SupervisorKind::Rules,
        lever: child_args::Lever::Alpha,
        model: None,
        latency: "paper:3".parse().unwrap(),
        window_min: 60.0,
        speed: child_args::Speed::Max,
        seed: 3,
        alpha_semantics: None,
        procedure: Default::default(),
    };
    let agentic = plan
        .runs(Path::new("/store"))
        .into_iter()
        .find(|s| s.key.arm == lab::spec::Arm::Agentic)
        .unwrap();
    let from_lab = lab::exec::controller_args(&agentic, None)
        .unwrap()
        .to_argv();
    let from_launcher = cfg.controller.args();
    let of = |v: &[String], flag: &str| {
        v.iter()
            .find(|x| x.starts_with(&format!("--{flag}=")))
            .cloned()
    };
    // Settings away from the controller's defaults are written, in the same words by both.
    for flag in ["scenario", "mode", "speed", "seed", "latency"] {
        assert!(
            of(&from_lab, flag).is_some(),
            "--{flag} missing from {from_lab:?}"
        );
        assert_eq!(of(&from_lab, flag), of(&from_launcher, flag), "--{flag}");
    }
    // The simulator is the controller's default plant: neither writes it.
    assert_eq!(of(&from_lab, "plant"), None);
    assert_eq!(of(&from_launcher, "plant"), None);
    // And the settings themselves are the same values.
    let (l, c) = (
        lab::exec::controller_args(&agentic, None).unwrap(),
        cfg.controller.controller_args(),
    );
    assert_eq!(
        (l.plant, l.scenario, l.mode, l.speed, l.seed, l.latency),
        (c.plant, c.scenario, c.mode, c.speed, c.seed, c.latency)
    );
}

/// `astrea learners`' arguments, as its command line gives them.
#[derive(clap::Parser)]
struct LearnersCommand {
    #[command(flatten)]
    args: lab::learners::LearnersArgs,
}

/// The learners' comparisons under `docs/results/`: a `runs.csv` and a `results.json`, no
/// merged episodes.
fn learners_comparisons() -> Vec<PathBuf> {
    result_dirs(&[], |p| {
        p.join("results.json").is_file()
            && p.join(lab::learners::RUNS_CSV).is_file()
            && !p.join(run_record::EPISODES_CSV).is_file()
    })
}

/// Each committed learners' comparison is what its rows give today: `results.json` and
/// `report.md` computed from its `runs.csv` (and, for the violations by block of mission time,
/// the committed run store's `episodes.csv`), under the settings of the command that made it.
#[test]
fn the_committed_learners_comparisons_are_reproduced_from_their_rows() {
    use clap::Parser;
    use lab::learners::report::{self, LearnersResults};

    let dirs = learners_comparisons();
    assert!(!dirs.is_empty(), "no committed learners' comparison found");
    // The run directories in runs.csv are relative to the repository's root.
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    for dir in dirs {
        let name = dir.display();
        let read = |f: &str| std::fs::read_to_string(dir.join(f)).unwrap();
        let committed: LearnersResults = serde_json::from_str(&read("results.json")).unwrap();
        let rows: Vec<lab::learners::Row> =
            run_record::read_csv(&dir.join(lab::learners::RUNS_CSV)).unwrap();
        // The command: the program, `learners`, then its options.
        let argv = &committed.provenance.command;
        let a = LearnersCommand::try_parse_from(
            std::iter::once("learners").chain(argv.iter().skip(2).map(String::as_str)),
        )
        .unwrap_or_else(|e| panic!("{name}: {argv:?}: {e}"))
        .args;
        let results = report::results(&a, &rows, committed.provenance.clone(), &root).unwrap();
        assert!(
            results.violation_blocks.iter().all(|b| b.unread.is_empty()),
            "{name}: a learner run's episodes.csv is missing"
        );
        assert_eq!(results, committed, "{name}: results.json");
        let figures: Vec<String> = ["pareto"]
            .into_iter()
            .filter(|f| dir.join(format!("{f}.png")).is_file())
            .map(str::to_owned)
            .collect();
        assert_eq!(
            report::render(&results, &figures).unwrap(),
            read("report.md"),
            "{name}: report.md"
        );
    }
}
