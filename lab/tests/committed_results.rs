//! The committed results under `docs/results/` and `docs/results/v2/` still read with today's types: every merged CSV
//! parses into the rows of the `run-record` crate, and `results.json` and `report.md` computed
//! from the committed CSVs equal the committed ones (the figures are not redrawn here).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};

use lab::collect::{self, MergedAlpha, MergedEpisode, MergedTelemetry, Results};

/// The experiments' output directories: procedure v1's in `docs/results/`, procedure v2's in
/// `docs/results/v2/`.
fn experiments() -> Vec<PathBuf> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs/results");
    let mut dirs: Vec<PathBuf> = [root.clone(), root.join("v2")]
        .iter()
        .filter(|d| d.is_dir())
        .flat_map(|d| std::fs::read_dir(d).unwrap())
        .map(|e| e.unwrap().path())
        .filter(|p| p.join("results.json").is_file())
        .collect();
    dirs.sort();
    dirs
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
        let report = lab::report::render(&results, &runs, &alpha, &episodes, &policies, &figures);
        assert_eq!(
            report,
            std::fs::read_to_string(dir.join("report.md")).unwrap(),
            "{name}: report.md"
        );
    }
}
