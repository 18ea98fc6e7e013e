//! `--record DIR`: what an experiment needs from one run, as files the launcher reads
//! afterwards (`astrea experiment`). The controller writes them itself, from the loop, so that
//! nothing depends on a log format:
//!
//! - `episodes.csv`: one row per finished episode ([`EpisodeRow`]);
//! - `alpha.csv`: one row per supervisor decision received: applied or rejected ([`AlphaRow`]);
//! - `telemetry.csv`: one row every `every_s` seconds of mission time ([`TelemetryRow`]);
//! - `run.json`: the [`super::RunReport`] when the loop stops, written last and atomically
//!   (temporary file, fsync, rename), so its presence with `"completed": true` means the run
//!   finished.

use std::fs::File;
use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::Context;
use serde::Serialize;

use crate::plant::EpisodeSummary;
use crate::plant::episode::EpisodeEnd;

/// One finished episode.
#[derive(Debug, Clone, Serialize)]
pub struct EpisodeRow {
    /// Episode number, from 0.
    pub episode: u64,
    /// Mission time of its first step, s.
    pub start_time_s: f64,
    /// Mission time of its last step, s.
    pub end_time_s: f64,
    /// Control steps.
    pub steps: u64,
    /// `terminated` (violation), `truncated` (step cap) or `run_ended`.
    pub end: &'static str,
    /// Whether it ended on a violation.
    pub violated: bool,
    /// Highest peak reading, °C.
    pub peak_c: f64,
    /// Steps in the danger band, %.
    pub danger_pct: f64,
    /// Mean CPU utilisation efficiency, %.
    pub cpu_util_pct: f64,
    /// α at its end.
    pub alpha: f64,
    /// Sum of rewards.
    pub reward: f64,
}

impl EpisodeRow {
    /// The row of `s`.
    pub fn new(s: &EpisodeSummary, alpha: f64, reward: f64) -> Self {
        Self {
            episode: s.index,
            start_time_s: s.start_time_s,
            end_time_s: s.end_time_s,
            steps: s.iterations,
            end: match s.end {
                EpisodeEnd::Terminated => "terminated",
                EpisodeEnd::Truncated => "truncated",
                EpisodeEnd::RunEnded => "run_ended",
            },
            violated: s.violated,
            peak_c: s.peak_c,
            danger_pct: s.danger_pct,
            cpu_util_pct: 100.0 * s.mean_cpu_util,
            alpha,
            reward,
        }
    }
}

/// One decision from the supervisor.
#[derive(Debug, Clone, Serialize)]
pub struct AlphaRow {
    /// The window it answers.
    pub window: u64,
    /// Mission time it was asked at, s.
    pub asked_at_s: f64,
    /// Mission time it took effect, s (empty if rejected).
    pub applied_at_s: Option<f64>,
    /// Tool name.
    pub tool: String,
    /// α in force after it (empty if rejected).
    pub alpha: Option<f64>,
    /// `applied_at - asked_at`: the modelled latency as it played out, s of mission time.
    pub latency_s: Option<f64>,
    /// The supervisor's measured wall latency, s.
    pub inference_s: f64,
    /// `applied`, or `rejected:<cause>`.
    pub status: String,
}

/// The plant every `every_s` seconds of mission time.
#[derive(Debug, Clone, Serialize)]
pub struct TelemetryRow {
    /// Mission time, s.
    pub time_s: f64,
    /// Peak sensor reading, °C.
    pub peak_c: f64,
    /// Mean sensor reading, °C.
    pub mean_c: f64,
    /// Environment temperature (simulation only), °C.
    pub env_c: Option<f64>,
    /// ISS sun weight in [0, 1] (> 0.5: sun; simulation of the ISS only).
    pub sun: Option<f64>,
    /// CPU utilisation efficiency of this step, %.
    pub cpu_util_pct: f64,
    /// α.
    pub alpha: f64,
    /// Managed cores online.
    pub online_cores: usize,
    /// Mean frequency of the online managed cores, MHz.
    pub mean_freq_mhz: f64,
    /// Episodes finished so far.
    pub episodes: u64,
    /// Violations so far.
    pub violations: u64,
}

/// The open files of a recording.
pub struct Recorder {
    dir: PathBuf,
    episodes: csv::Writer<File>,
    alpha: csv::Writer<File>,
    telemetry: csv::Writer<File>,
    every_s: f64,
    next_sample_s: f64,
}

impl std::fmt::Debug for Recorder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Recorder").field("dir", &self.dir).finish()
    }
}

fn writer(dir: &Path, name: &str) -> anyhow::Result<csv::Writer<File>> {
    let path = dir.join(name);
    csv::Writer::from_path(&path).with_context(|| format!("cannot create {}", path.display()))
}

impl Recorder {
    /// Creates (truncates) the CSV files in `dir`, which is created if needed; a stale
    /// `run.json` is removed first, so a run that does not finish leaves none.
    pub fn create(dir: &Path, every_s: f64) -> anyhow::Result<Self> {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("cannot create the record directory {}", dir.display()))?;
        match std::fs::remove_file(dir.join("run.json")) {
            Ok(()) => {}
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(e) => return Err(e).context("cannot remove the old run.json"),
        }
        Ok(Self {
            dir: dir.to_path_buf(),
            episodes: writer(dir, "episodes.csv")?,
            alpha: writer(dir, "alpha.csv")?,
            telemetry: writer(dir, "telemetry.csv")?,
            every_s,
            next_sample_s: 0.0,
        })
    }

    /// Records a finished episode.
    pub fn episode(&mut self, row: &EpisodeRow) -> anyhow::Result<()> {
        self.episodes.serialize(row).context("writing episodes.csv")
    }

    /// Records a decision.
    pub fn alpha(&mut self, row: &AlphaRow) -> anyhow::Result<()> {
        self.alpha.serialize(row).context("writing alpha.csv")?;
        self.alpha.flush().context("writing alpha.csv")
    }

    /// Whether a telemetry row is due at mission time `t_s`.
    pub fn telemetry_due(&self, t_s: f64) -> bool {
        t_s >= self.next_sample_s
    }

    /// Records a telemetry row (call when [`Self::telemetry_due`]).
    pub fn telemetry(&mut self, row: &TelemetryRow) -> anyhow::Result<()> {
        self.next_sample_s = (row.time_s / self.every_s).floor() * self.every_s + self.every_s;
        self.telemetry
            .serialize(row)
            .context("writing telemetry.csv")
    }

    /// Flushes the CSVs and writes `run.json` atomically.
    pub fn finish(mut self, report: &impl Serialize) -> anyhow::Result<PathBuf> {
        for (w, name) in [
            (&mut self.episodes, "episodes.csv"),
            (&mut self.alpha, "alpha.csv"),
            (&mut self.telemetry, "telemetry.csv"),
        ] {
            w.flush().with_context(|| format!("writing {name}"))?;
            w.get_ref()
                .sync_all()
                .with_context(|| format!("syncing {name}"))?;
        }
        let path = self.dir.join("run.json");
        let tmp = self.dir.join("run.json.partial");
        let mut f =
            File::create(&tmp).with_context(|| format!("cannot create {}", tmp.display()))?;
        serde_json::to_writer_pretty(&mut f, report).context("writing run.json")?;
        f.write_all(b"\n").context("writing run.json")?;
        f.sync_all().context("syncing run.json")?;
        std::fs::rename(&tmp, &path).with_context(|| format!("cannot write {}", path.display()))?;
        Ok(path)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn telemetry_is_sampled_on_the_grid_of_mission_time() {
        let dir = tempfile::tempdir().unwrap();
        let mut r = Recorder::create(dir.path(), 60.0).unwrap();
        let mut written = Vec::new();
        for t in 0..200 {
            let t_s = f64::from(t);
            if r.telemetry_due(t_s) {
                written.push(t);
                r.telemetry(&TelemetryRow {
                    time_s: t_s,
                    peak_c: 50.0,
                    mean_c: 45.0,
                    env_c: None,
                    sun: Some(0.9),
                    cpu_util_pct: 60.0,
                    alpha: 0.2,
                    online_cores: 15,
                    mean_freq_mhz: 1500.0,
                    episodes: 0,
                    violations: 0,
                })
                .unwrap();
            }
        }
        assert_eq!(written, vec![0, 60, 120, 180]);
        r.finish(&serde_json::json!({"completed": true})).unwrap();
        let text = std::fs::read_to_string(dir.path().join("telemetry.csv")).unwrap();
        assert_eq!(text.lines().count(), 5, "{text}");
        assert!(text.starts_with("time_s,peak_c,mean_c,env_c,sun,"));
        let run: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.path().join("run.json")).unwrap())
                .unwrap();
        assert_eq!(run["completed"], true);
    }

    #[test]
    fn a_new_recording_removes_the_old_report() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("run.json"), "{}").unwrap();
        let _r = Recorder::create(dir.path(), 60.0).unwrap();
        assert!(!dir.path().join("run.json").exists());
    }
}
