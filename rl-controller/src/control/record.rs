//! `--record DIR`: what an experiment needs from one run, as files the lab reads afterwards
//! (`astrea experiment`). The controller writes them itself, from the loop, so that nothing
//! depends on a log format. The files, their rows and the writer are declared once, in the
//! `run-record` crate, which the lab reads them with:
//!
//! - `episodes.csv`: one row per finished episode ([`EpisodeRow`], built by [`episode_row`]);
//! - `alpha.csv`: one row per supervisor decision received: applied or rejected ([`AlphaRow`]);
//! - `telemetry.csv`: one row every `every_s` seconds of mission time ([`TelemetryRow`]);
//! - `run.json`: the [`RunReport`] when the loop stops, written last and atomically
//!   ([`Recorder::finish`]), so its presence with `"completed": true` means the run finished.

pub use run_record::{AlphaRow, EpisodeRow, FirstHours, Recorder, RunReport, TelemetryRow};

use crate::plant::EpisodeSummary;
use crate::plant::episode::EpisodeEnd;

/// The row of the finished episode `s`, with α at its end and its sum of rewards.
pub fn episode_row(s: &EpisodeSummary, alpha: f64, reward: f64) -> EpisodeRow {
    EpisodeRow {
        episode: s.index,
        start_time_s: s.start_time_s,
        end_time_s: s.end_time_s,
        steps: s.iterations,
        end: match s.end {
            EpisodeEnd::Terminated => run_record::EpisodeEnd::Terminated,
            EpisodeEnd::Truncated => run_record::EpisodeEnd::Truncated,
            EpisodeEnd::RunEnded => run_record::EpisodeEnd::RunEnded,
        },
        violated: s.violated,
        peak_c: s.peak_c,
        danger_pct: s.danger_pct,
        cpu_util_pct: 100.0 * s.mean_cpu_util,
        alpha,
        reward,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_episode_row_keeps_the_summary_and_names_its_end() {
        let mut s = EpisodeSummary {
            index: 3,
            start_time_s: 10.0,
            end_time_s: 20.0,
            iterations: 11,
            near_limit_iterations: 2,
            danger_pct: 18.0,
            avg_gradient_c_per_step: 0.1,
            peak_c: 57.0,
            mean_cpu_util: 0.5,
            violated: true,
            end: EpisodeEnd::Terminated,
        };
        let row = episode_row(&s, 0.2, -1.5);
        assert_eq!(
            (
                row.episode,
                row.steps,
                row.cpu_util_pct,
                row.alpha,
                row.reward
            ),
            (3, 11, 50.0, 0.2, -1.5)
        );
        assert_eq!(row.end, run_record::EpisodeEnd::Terminated);
        s.end = EpisodeEnd::RunEnded;
        assert_eq!(
            episode_row(&s, 0.2, 0.0).end,
            run_record::EpisodeEnd::RunEnded
        );
    }
}
