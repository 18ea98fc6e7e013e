//! When the learners' violations fall: each learner run's violations counted by block of
//! mission time, from its recorded `episodes.csv` (a violation ends its episode, so a violation
//! is an episode that ended `violated`, counted at its end). Descriptive, not pre-registered:
//! it says where in the day a learner loses to the PID, which the means over the day cannot.
//! The non-learning controllers run in-process and record no episodes, so they have no rows.

use std::path::Path;

use serde::{Deserialize, Serialize};

use super::{Kind, Row};
use crate::collect::MeanStd;

/// Hours of mission time per block.
pub const BLOCK_H: f64 = 4.0;

/// One learner on one plant: violations per block, over the seeds whose recordings were read.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Blocks {
    /// `ground` or `iss`.
    pub plant: String,
    /// The learner.
    pub controller: String,
    /// Hours per block; block `i` holds the violations whose episode ended in
    /// `[i·block_h, (i+1)·block_h)` h (the last block also the run's last instant).
    pub block_h: f64,
    /// The seeds whose `episodes.csv` was read.
    pub seeds: Vec<u64>,
    /// Per block, the violations' mean and sample SD over those seeds.
    pub per_block: Vec<MeanStd>,
    /// The learner runs whose recording could not be read, with why.
    pub unread: Vec<String>,
}

/// Violations of one recorded run by block: `hours / block_h` blocks (rounded up).
///
/// # Errors
/// If `episodes.csv` cannot be read.
pub fn run_blocks(dir: &Path, hours: f64, block_h: f64) -> anyhow::Result<Vec<u64>> {
    let n = (hours / block_h).ceil().max(1.0) as usize;
    let mut counts = vec![0u64; n];
    for e in run_record::read_episodes(dir)?
        .into_iter()
        .filter(|e| e.violated)
    {
        let i = (e.end_time_s / 3600.0 / block_h).floor().max(0.0) as usize;
        counts[i.min(n - 1)] += 1;
    }
    Ok(counts)
}

/// The learners' violations by block, per plant and learner in the order of `rows`; the run
/// directories are read relative to `root` (the directory the runs were made from).
pub fn blocks(rows: &[Row], root: &Path, block_h: f64) -> Vec<Blocks> {
    let mut out: Vec<(Blocks, Vec<Vec<u64>>)> = Vec::new();
    for r in rows.iter().filter(|r| r.kind == Kind::Learner) {
        let i = match out
            .iter()
            .position(|(b, _)| b.plant == r.plant && b.controller == r.controller)
        {
            Some(i) => i,
            None => {
                out.push((
                    Blocks {
                        plant: r.plant.clone(),
                        controller: r.controller.clone(),
                        block_h,
                        seeds: Vec::new(),
                        per_block: Vec::new(),
                        unread: Vec::new(),
                    },
                    Vec::new(),
                ));
                out.len() - 1
            }
        };
        let (b, counts) = &mut out[i];
        let read = r
            .run_dir
            .as_deref()
            .ok_or_else(|| anyhow::anyhow!("no run directory in runs.csv"))
            .and_then(|d| run_blocks(&root.join(d), r.hours, block_h));
        match read {
            Ok(c) => {
                b.seeds.push(r.seed);
                counts.push(c);
            }
            Err(e) => b.unread.push(format!("seed {}: {e:#}", r.seed)),
        }
    }
    out.into_iter()
        .map(|(mut b, counts)| {
            let n = counts.iter().map(Vec::len).max().unwrap_or(0);
            b.per_block = (0..n)
                .map(|i| {
                    let xs: Vec<f64> = counts
                        .iter()
                        .map(|c| c.get(i).copied().unwrap_or(0) as f64)
                        .collect();
                    MeanStd::of(&xs)
                })
                .collect();
            b
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn episodes(dir: &Path, ends: &[(f64, bool)]) {
        let mut text = String::from(
            "episode,start_time_s,end_time_s,steps,end,violated,peak_c,danger_pct,cpu_util_pct,alpha,reward\n",
        );
        let mut start = 0.0;
        for (i, &(end, violated)) in ends.iter().enumerate() {
            let how = if violated { "terminated" } else { "truncated" };
            text += &format!(
                "{i},{start},{end},{},{how},{violated},60.5,1.0,50.0,0.2,1.0\n",
                (end - start) as u64
            );
            start = end;
        }
        std::fs::write(dir.join(run_record::EPISODES_CSV), text).unwrap();
    }

    fn row(plant: &str, controller: &str, kind: Kind, seed: u64, dir: Option<&str>) -> Row {
        Row {
            plant: plant.into(),
            controller: controller.into(),
            kind,
            margin_sd: None,
            objective: None,
            seed,
            hours: 8.0,
            procedure: "violation >".into(),
            violations: 0,
            violations_per_day: 0.0,
            episodes: 0,
            episode_steps: 0.0,
            cpu_util_pct: 0.0,
            cpu_util_range_pct: None,
            wall_s: None,
            run_dir: dir.map(Into::into),
            machine: None,
        }
    }

    #[test]
    fn violations_fall_in_the_block_their_episode_ends_in() {
        let root = tempfile::tempdir().unwrap();
        for d in ["a", "b"] {
            std::fs::create_dir(root.path().join(d)).unwrap();
        }
        // 8 h in blocks of 4 h: a violation at 1 h and two at 5 h and at the run's end (8 h,
        // counted in the last block); a truncated episode at 3 h is not a violation.
        episodes(
            &root.path().join("a"),
            &[
                (3600.0, true),
                (10_800.0, false),
                (18_000.0, true),
                (28_800.0, true),
            ],
        );
        episodes(
            &root.path().join("b"),
            &[(14_400.0, true), (28_800.0, false)],
        );
        assert_eq!(
            run_blocks(&root.path().join("a"), 8.0, BLOCK_H).unwrap(),
            [1, 2]
        );
        assert_eq!(
            run_blocks(&root.path().join("b"), 8.0, BLOCK_H).unwrap(),
            [0, 1]
        );
        let rows = [
            row("ground", "sac", Kind::Learner, 0, Some("a")),
            row("ground", "sac", Kind::Learner, 1, Some("b")),
            row("ground", "sac", Kind::Learner, 2, Some("missing")),
            row("ground", "pid", Kind::Baseline, 0, None),
        ];
        let b = blocks(&rows, root.path(), BLOCK_H);
        assert_eq!(b.len(), 1, "the PID records no episodes");
        assert_eq!(
            (b[0].controller.as_str(), &b[0].seeds[..]),
            ("sac", &[0, 1][..])
        );
        let means: Vec<f64> = b[0].per_block.iter().map(|m| m.mean).collect();
        assert_eq!(means, [0.5, 1.5]);
        assert_eq!(b[0].unread.len(), 1);
        assert!(b[0].unread[0].starts_with("seed 2:"), "{:?}", b[0].unread);
    }
}
