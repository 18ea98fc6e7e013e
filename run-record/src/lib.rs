//! The record of one run, declared once: what `rl-controller --record DIR` writes and what the
//! lab (`astrea experiment`, `astrea report`) reads back. Both sides use these types, so the
//! schema cannot drift between writer and reader.
//!
//! A run's directory holds:
//!
//! - [`EPISODES_CSV`]: one [`EpisodeRow`] per finished episode;
//! - [`ALPHA_CSV`]: one [`AlphaRow`] per supervisor decision received, applied or rejected;
//! - [`TELEMETRY_CSV`]: one [`TelemetryRow`] every so many seconds of mission time;
//! - [`RUN_JSON`]: the [`RunReport`] when the loop stops, written last and atomically
//!   (temporary file, fsync, rename), so its presence with `"completed": true` means the run
//!   finished.
//!
//! The CSVs are written with the `csv` crate through serde: the header is the field names in
//! declaration order, `None` is an empty field. A CSV with no row is an empty file (no header).
//!
//! This crate knows nothing of the plant, the learner or the IPC: the controller converts its
//! own types into these rows.
#![deny(missing_docs)]

use std::fs::File;
use std::io::Write;
use std::path::{Path, PathBuf};

use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

/// The episodes of a run.
pub const EPISODES_CSV: &str = "episodes.csv";
/// The supervisor's decisions as the controller received them.
pub const ALPHA_CSV: &str = "alpha.csv";
/// The plant, sampled on a grid of mission time.
pub const TELEMETRY_CSV: &str = "telemetry.csv";
/// The run's report, written last.
pub const RUN_JSON: &str = "run.json";
/// [`RUN_JSON`] while it is being written (renamed to it once complete).
pub const RUN_JSON_PARTIAL: &str = "run.json.partial";

/// How an episode ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EpisodeEnd {
    /// On a thermal violation (`terminated`).
    Terminated,
    /// At the step cap (`truncated`).
    Truncated,
    /// Cut by the end of the run (`run_ended`).
    RunEnded,
}

/// One finished episode (a row of [`EPISODES_CSV`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeRow {
    /// Episode number, from 0.
    pub episode: u64,
    /// Mission time of its first step, s.
    pub start_time_s: f64,
    /// Mission time of its last step, s.
    pub end_time_s: f64,
    /// Control steps.
    pub steps: u64,
    /// How it ended.
    pub end: EpisodeEnd,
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

/// One decision from the supervisor (a row of [`ALPHA_CSV`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[expect(missing_docs)]
pub struct AlphaRow {
    /// The window it answers.
    pub window: u64,
    /// Mission time it was asked at, s.
    pub asked_at_s: f64,
    /// Mission time it took effect, s (empty if rejected).
    pub applied_at_s: Option<f64>,
    pub tool: String,
    /// α in force after it (empty if rejected).
    pub alpha: Option<f64>,
    /// `applied_at - asked_at`: the modelled latency as it played out, s of mission time.
    pub latency_s: Option<f64>,
    /// The supervisor's measured wall latency, s.
    pub inference_s: f64,
    /// `applied`, or `rejected:<cause>`.
    pub status: String,
    /// The lever the tool moves (`alpha`, `cost-target`, `utilisation-weight`,
    /// `safety-weight`; empty if the tool is unknown). Absent in files written before levers
    /// other than α existed, where it reads as empty.
    #[serde(default)]
    pub lever: Option<String>,
    /// The lever's value in force after it (empty if rejected; for α the same as `alpha`).
    #[serde(default)]
    pub value: Option<f64>,
}

impl AlphaRow {
    /// [`Self::status`] of a decision the controller applied.
    pub const APPLIED: &'static str = "applied";

    /// Whether the controller applied it.
    pub fn applied(&self) -> bool {
        self.status == Self::APPLIED
    }
}

/// The plant at one instant (a row of [`TELEMETRY_CSV`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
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

/// What the loop reports when it stops ([`RUN_JSON`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[expect(missing_docs)]
pub struct RunReport {
    /// Control steps done (including those before a resume).
    pub steps: u64,
    /// Mission time reached, s.
    pub mission_time_s: f64,
    /// Thermal violations.
    pub violations: u64,
    /// Episodes finished.
    pub episodes: u64,
    /// Mean episode duration, steps.
    pub episode_steps_mean: f64,
    /// CPU utilisation efficiency, ratio formula (`f / f_max` per online core), %.
    pub cpu_util_pct: f64,
    /// CPU utilisation efficiency, range formula (`(f − f_min) / (f_max − f_min)` per online
    /// core), %; absent in records made before it was reported.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cpu_util_range_pct: Option<f64>,
    /// The same three over the first 4 h of mission time.
    pub first_4h: FirstHours,
    /// Decisions applied.
    pub alpha_accepted: u64,
    /// Decisions rejected.
    pub alpha_rejected: u64,
    pub deadline_overruns: u64,
    /// α at the end.
    pub final_alpha: f64,
    /// Wall time of this invocation, s.
    pub wall_s: f64,
    /// Whether the run reached its step budget (`--hours`), rather than being stopped.
    pub completed: bool,
    /// How far from its deadline each period started, in real time (None at `--speed max`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub period: Option<PeriodDeviation>,
}

/// The machine a run was made on and the numerical kernels it used (the `machine` object of
/// [`RUN_JSON`], beside the [`RunReport`]'s fields; absent in records made before it was
/// written, and every field defaults, so such records still read).
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Machine {
    /// The CPU's model name (`/proc/cpuinfo`), empty if unknown.
    #[serde(default)]
    pub cpu_model: String,
    /// Whether the CPU has AVX2.
    #[serde(default)]
    pub avx2: bool,
    /// Whether the CPU has FMA.
    #[serde(default)]
    pub fma: bool,
    /// Whether the CPU has AVX-512F.
    #[serde(default)]
    pub avx512f: bool,
    /// The controller's `--kernels`: `portable` or `native`.
    #[serde(default)]
    pub kernels: String,
    /// What computed the learner's matrix products: `gemm` or `libtorch`.
    #[serde(default)]
    pub products: String,
    /// Whether the learner's own loops took their AVX-512 paths.
    #[serde(default)]
    pub avx512_loops: bool,
    /// The `ATEN_CPU_CAPABILITY` libtorch's elementwise kernels were held to (None: libtorch's
    /// own choice for the CPU).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub aten_cpu_capability: Option<String>,
    /// The `MKL_CBWR` MKL was held to (None: MKL's own choice for the CPU).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mkl_cbwr: Option<String>,
}

/// What [`RUN_JSON`] holds: the report's fields, then the machine's.
#[derive(Serialize)]
struct RunJson<'a> {
    #[serde(flatten)]
    report: &'a RunReport,
    #[serde(skip_serializing_if = "Option::is_none")]
    machine: Option<&'a Machine>,
}

/// How far from its scheduled instant each control period started, over one invocation in
/// real time: the deviation is the wake-up instant minus the deadline (late is positive; an
/// overrun's period starts at once, late by the overrun).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PeriodDeviation {
    /// Periods measured.
    pub periods: u64,
    /// Median, ms.
    pub p50_ms: f64,
    /// 99th percentile, ms.
    pub p99_ms: f64,
    /// Worst, ms.
    pub max_ms: f64,
}

/// Metrics over the first hours of mission time (the paper's early window, 4 h; stored as
/// `first_4h`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[expect(missing_docs)]
pub struct FirstHours {
    pub violations: u64,
    /// Mean episode duration, steps.
    pub episode_steps_mean: f64,
    /// CPU utilisation efficiency, ratio formula, %.
    pub cpu_util_pct: f64,
    /// CPU utilisation efficiency, range formula, % (absent in older records).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cpu_util_range_pct: Option<f64>,
}

/// Why a record could not be written or read: what was being done to which file, and the
/// underlying cause as the error's source.
#[derive(Debug, thiserror::Error)]
#[error("{action} {}", path.display())]
#[expect(missing_docs)]
pub struct RecordError {
    /// What failed: `cannot create`, `cannot write`, `cannot read`, `malformed`, …
    pub action: &'static str,
    pub path: PathBuf,
    #[source]
    pub cause: Cause,
}

/// The underlying cause of a [`RecordError`].
#[derive(Debug, thiserror::Error)]
pub enum Cause {
    /// A file-system error.
    #[error(transparent)]
    Io(#[from] std::io::Error),
    /// A CSV error (including a row that does not match its type).
    #[error(transparent)]
    Csv(#[from] csv::Error),
    /// A JSON error.
    #[error(transparent)]
    Json(#[from] serde_json::Error),
}

impl RecordError {
    fn new(action: &'static str, path: &Path, cause: impl Into<Cause>) -> Self {
        Self {
            action,
            path: path.to_path_buf(),
            cause: cause.into(),
        }
    }

    /// Whether the file does not exist.
    pub fn is_not_found(&self) -> bool {
        match &self.cause {
            Cause::Io(e) => e.kind() == std::io::ErrorKind::NotFound,
            Cause::Csv(e) => {
                matches!(e.kind(), csv::ErrorKind::Io(io) if io.kind() == std::io::ErrorKind::NotFound)
            }
            Cause::Json(_) => false,
        }
    }
}

/// A [`RecordError`] or the value.
pub type Result<T> = std::result::Result<T, RecordError>;

/// The open files of a recording. Rows are appended as the run goes; [`Recorder::finish`]
/// writes [`RUN_JSON`].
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

fn writer(dir: &Path, name: &str) -> Result<csv::Writer<File>> {
    let path = dir.join(name);
    csv::Writer::from_path(&path).map_err(|e| RecordError::new("cannot create", &path, e))
}

impl Recorder {
    /// Creates (truncates) the CSV files in `dir`, which is created if needed; a stale
    /// [`RUN_JSON`] is removed first, so a run that does not finish leaves none. A telemetry
    /// row is due every `every_s` seconds of mission time.
    pub fn create(dir: &Path, every_s: f64) -> Result<Self> {
        std::fs::create_dir_all(dir).map_err(|e| RecordError::new("cannot create", dir, e))?;
        let report = dir.join(RUN_JSON);
        match std::fs::remove_file(&report) {
            Ok(()) => {}
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(e) => return Err(RecordError::new("cannot remove the old", &report, e)),
        }
        Ok(Self {
            dir: dir.to_path_buf(),
            episodes: writer(dir, EPISODES_CSV)?,
            alpha: writer(dir, ALPHA_CSV)?,
            telemetry: writer(dir, TELEMETRY_CSV)?,
            every_s,
            next_sample_s: 0.0,
        })
    }

    /// The recording's directory.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    fn write_error(&self, name: &str, e: impl Into<Cause>) -> RecordError {
        RecordError::new("cannot write", &self.dir.join(name), e)
    }

    /// Records a finished episode.
    pub fn episode(&mut self, row: &EpisodeRow) -> Result<()> {
        self.episodes
            .serialize(row)
            .map_err(|e| self.write_error(EPISODES_CSV, e))
    }

    /// Records a decision (flushed at once: decisions are rare and each one matters).
    pub fn alpha(&mut self, row: &AlphaRow) -> Result<()> {
        self.alpha
            .serialize(row)
            .map_err(|e| self.write_error(ALPHA_CSV, e))?;
        self.alpha
            .flush()
            .map_err(|e| self.write_error(ALPHA_CSV, e))
    }

    /// Whether a telemetry row is due at mission time `t_s`.
    pub fn telemetry_due(&self, t_s: f64) -> bool {
        t_s >= self.next_sample_s
    }

    /// Records a telemetry row (call when [`Self::telemetry_due`]).
    pub fn telemetry(&mut self, row: &TelemetryRow) -> Result<()> {
        self.next_sample_s = (row.time_s / self.every_s).floor() * self.every_s + self.every_s;
        self.telemetry
            .serialize(row)
            .map_err(|e| self.write_error(TELEMETRY_CSV, e))
    }

    /// Flushes and syncs the CSVs, then writes [`RUN_JSON`] atomically (temporary file, fsync,
    /// rename). Returns its path.
    pub fn finish(self, report: &RunReport) -> Result<PathBuf> {
        self.finish_on(report, None)
    }

    /// [`Self::finish`], with the machine the run was made on in [`RUN_JSON`] (as `machine`).
    pub fn finish_on(mut self, report: &RunReport, machine: Option<&Machine>) -> Result<PathBuf> {
        let dir = self.dir.clone();
        for (w, name) in [
            (&mut self.episodes, EPISODES_CSV),
            (&mut self.alpha, ALPHA_CSV),
            (&mut self.telemetry, TELEMETRY_CSV),
        ] {
            let path = dir.join(name);
            w.flush()
                .map_err(|e| RecordError::new("cannot write", &path, e))?;
            w.get_ref()
                .sync_all()
                .map_err(|e| RecordError::new("cannot sync", &path, e))?;
        }
        let path = dir.join(RUN_JSON);
        let tmp = dir.join(RUN_JSON_PARTIAL);
        let mut f = File::create(&tmp).map_err(|e| RecordError::new("cannot create", &tmp, e))?;
        serde_json::to_writer_pretty(&mut f, &RunJson { report, machine })
            .map_err(|e| RecordError::new("cannot write", &tmp, e))?;
        f.write_all(b"\n")
            .map_err(|e| RecordError::new("cannot write", &tmp, e))?;
        f.sync_all()
            .map_err(|e| RecordError::new("cannot sync", &tmp, e))?;
        std::fs::rename(&tmp, &path).map_err(|e| RecordError::new("cannot write", &path, e))?;
        Ok(path)
    }
}

/// Reads a CSV of `T` rows (columns matched by name; other columns are ignored). An empty
/// file is no rows.
pub fn read_csv<T: DeserializeOwned>(path: &Path) -> Result<Vec<T>> {
    let mut r =
        csv::Reader::from_path(path).map_err(|e| RecordError::new("cannot read", path, e))?;
    r.deserialize()
        .map(|row| row.map_err(|e| RecordError::new("malformed row in", path, e)))
        .collect()
}

/// Reads a CSV whose every row holds a `K` and a `T` side by side, columns matched by name:
/// for instance a few columns that say which run a row comes from, in front of a recorded
/// row. An empty file is no rows.
pub fn read_keyed_csv<K: DeserializeOwned, T: DeserializeOwned>(
    path: &Path,
) -> Result<Vec<(K, T)>> {
    let malformed = |e| RecordError::new("malformed row in", path, e);
    let mut r =
        csv::Reader::from_path(path).map_err(|e| RecordError::new("cannot read", path, e))?;
    let headers = r.headers().map_err(malformed)?.clone();
    r.records()
        .map(|rec| {
            let rec = rec.map_err(malformed)?;
            Ok((
                rec.deserialize(Some(&headers)).map_err(malformed)?,
                rec.deserialize(Some(&headers)).map_err(malformed)?,
            ))
        })
        .collect()
}

/// The episodes recorded in the run directory `dir`.
pub fn read_episodes(dir: &Path) -> Result<Vec<EpisodeRow>> {
    read_csv(&dir.join(EPISODES_CSV))
}

/// The decisions recorded in the run directory `dir`.
pub fn read_alpha(dir: &Path) -> Result<Vec<AlphaRow>> {
    read_csv(&dir.join(ALPHA_CSV))
}

/// The telemetry recorded in the run directory `dir`.
pub fn read_telemetry(dir: &Path) -> Result<Vec<TelemetryRow>> {
    read_csv(&dir.join(TELEMETRY_CSV))
}

/// The machine recorded in the run directory `dir`'s [`RUN_JSON`] (None in records made before
/// it was written).
pub fn read_machine(dir: &Path) -> Result<Option<Machine>> {
    #[derive(Deserialize)]
    struct Only {
        #[serde(default)]
        machine: Option<Machine>,
    }
    let path = dir.join(RUN_JSON);
    let text =
        std::fs::read_to_string(&path).map_err(|e| RecordError::new("cannot read", &path, e))?;
    serde_json::from_str::<Only>(&text)
        .map(|o| o.machine)
        .map_err(|e| RecordError::new("malformed", &path, e))
}

/// The report of the run directory `dir` (an error if the run never finished writing it).
pub fn read_report(dir: &Path) -> Result<RunReport> {
    let path = dir.join(RUN_JSON);
    let text =
        std::fs::read_to_string(&path).map_err(|e| RecordError::new("cannot read", &path, e))?;
    serde_json::from_str(&text).map_err(|e| RecordError::new("malformed", &path, e))
}

/// Whether the run directory `dir` holds a finished run: a readable [`RUN_JSON`] that says
/// `completed`.
pub fn is_completed(dir: &Path) -> bool {
    read_report(dir).is_ok_and(|r| r.completed)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]

    use super::*;

    fn episode(i: u64, end: EpisodeEnd) -> EpisodeRow {
        EpisodeRow {
            episode: i,
            start_time_s: 0.0,
            end_time_s: 766.0,
            steps: 766,
            end,
            violated: end == EpisodeEnd::Terminated,
            peak_c: 60.0,
            danger_pct: 13.838120104438643,
            cpu_util_pct: 68.68059181897307,
            alpha: 0.8189674045880359,
            reward: 728.4966666666662,
        }
    }

    fn telemetry(t_s: f64) -> TelemetryRow {
        TelemetryRow {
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
        }
    }

    fn report() -> RunReport {
        RunReport {
            steps: 1440,
            mission_time_s: 1440.0,
            violations: 3,
            episodes: 4,
            episode_steps_mean: 360.0,
            cpu_util_pct: 55.25,
            cpu_util_range_pct: Some(10.5),
            first_4h: FirstHours {
                violations: 3,
                episode_steps_mean: 360.0,
                cpu_util_pct: 55.25,
                cpu_util_range_pct: Some(10.5),
            },
            alpha_accepted: 1,
            alpha_rejected: 1,
            deadline_overruns: 0,
            final_alpha: 0.4,
            wall_s: 2.5,
            completed: true,
            period: None,
        }
    }

    #[test]
    fn telemetry_is_sampled_on_the_grid_of_mission_time() {
        let dir = tempfile::tempdir().unwrap();
        let mut r = Recorder::create(dir.path(), 60.0).unwrap();
        let mut written = Vec::new();
        for t in 0..200 {
            let t_s = f64::from(t);
            if r.telemetry_due(t_s) {
                written.push(t);
                r.telemetry(&telemetry(t_s)).unwrap();
            }
        }
        assert_eq!(written, vec![0, 60, 120, 180]);
        r.finish(&report()).unwrap();
        let text = std::fs::read_to_string(dir.path().join(TELEMETRY_CSV)).unwrap();
        assert_eq!(text.lines().count(), 5, "{text}");
        assert!(text.starts_with("time_s,peak_c,mean_c,env_c,sun,"));
        assert!(is_completed(dir.path()));
    }

    #[test]
    fn a_new_recording_removes_the_old_report() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join(RUN_JSON), "{}").unwrap();
        let _r = Recorder::create(dir.path(), 60.0).unwrap();
        assert!(!dir.path().join(RUN_JSON).exists());
        assert!(!is_completed(dir.path()));
        assert!(read_report(dir.path()).unwrap_err().is_not_found());
    }

    /// The expected bytes are those the controller wrote before the schema had its own crate:
    /// the headers and first rows are those of `docs/results/ground-llm/*.csv` without the
    /// experiment's `arm,rep,seed` columns (same columns, order and floats), plus rows for the
    /// other episode ends and a rejected decision (empty fields for `None`).
    #[test]
    fn an_alpha_csv_written_before_the_levers_reads_with_an_empty_lever() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(
            dir.path().join(ALPHA_CSV),
            "window,asked_at_s,applied_at_s,tool,alpha,latency_s,inference_s,status\n\
             0,3600.0,3743.0,increase_exploration,0.4,143.0,1.2,applied\n",
        )
        .unwrap();
        let rows = read_alpha(dir.path()).unwrap();
        assert_eq!(rows.len(), 1);
        assert_eq!(
            (rows[0].alpha, rows[0].lever.as_deref(), rows[0].value),
            (Some(0.4), None, None)
        );
        assert!(rows[0].applied());
    }

    #[test]
    fn rows_are_written_byte_for_byte_as_before_and_read_back() {
        let dir = tempfile::tempdir().unwrap();
        let mut r = Recorder::create(dir.path(), 60.0).unwrap();
        let episodes = [
            episode(0, EpisodeEnd::Terminated),
            episode(1, EpisodeEnd::Truncated),
            episode(2, EpisodeEnd::RunEnded),
        ];
        for e in &episodes {
            r.episode(e).unwrap();
        }
        let decisions = [
            AlphaRow {
                window: 0,
                asked_at_s: 3600.0,
                applied_at_s: Some(3743.0),
                tool: "increase_exploration".into(),
                alpha: Some(0.3999999887335489),
                latency_s: Some(143.0),
                inference_s: 1.296886477,
                status: "applied".into(),
                lever: Some("alpha".into()),
                value: Some(0.3999999887335489),
            },
            AlphaRow {
                window: 1,
                asked_at_s: 7200.0,
                applied_at_s: None,
                tool: "set_alpha".into(),
                alpha: None,
                latency_s: None,
                inference_s: 0.5,
                status: "rejected:out_of_range".into(),
                lever: None,
                value: None,
            },
        ];
        for a in &decisions {
            r.alpha(a).unwrap();
        }
        let mut t = telemetry(1.0);
        t.peak_c = 49.5;
        t.mean_c = 48.5625;
        t.env_c = Some(22.0);
        t.sun = None;
        t.cpu_util_pct = 68.33333333333333;
        t.alpha = 1.0;
        t.online_cores = 13;
        t.mean_freq_mhz = 1576.923076923077;
        r.telemetry(&t).unwrap();
        r.finish(&report()).unwrap();

        let read = |name| std::fs::read_to_string(dir.path().join(name)).unwrap();
        assert_eq!(
            read(EPISODES_CSV),
            "episode,start_time_s,end_time_s,steps,end,violated,peak_c,danger_pct,cpu_util_pct,alpha,reward\n\
             0,0.0,766.0,766,terminated,true,60.0,13.838120104438643,68.68059181897307,0.8189674045880359,728.4966666666662\n\
             1,0.0,766.0,766,truncated,false,60.0,13.838120104438643,68.68059181897307,0.8189674045880359,728.4966666666662\n\
             2,0.0,766.0,766,run_ended,false,60.0,13.838120104438643,68.68059181897307,0.8189674045880359,728.4966666666662\n"
        );
        assert_eq!(
            read(ALPHA_CSV),
            "window,asked_at_s,applied_at_s,tool,alpha,latency_s,inference_s,status,lever,value\n\
             0,3600.0,3743.0,increase_exploration,0.3999999887335489,143.0,1.296886477,applied,alpha,0.3999999887335489\n\
             1,7200.0,,set_alpha,,,0.5,rejected:out_of_range,,\n"
        );
        assert_eq!(
            read(TELEMETRY_CSV),
            "time_s,peak_c,mean_c,env_c,sun,cpu_util_pct,alpha,online_cores,mean_freq_mhz,episodes,violations\n\
             1.0,49.5,48.5625,22.0,,68.33333333333333,1.0,13,1576.923076923077,0,0\n"
        );

        assert_eq!(read_episodes(dir.path()).unwrap(), episodes);
        assert_eq!(read_alpha(dir.path()).unwrap(), decisions);
        assert!(read_alpha(dir.path()).unwrap()[0].applied());
        assert_eq!(read_telemetry(dir.path()).unwrap(), [t]);
        assert_eq!(read_report(dir.path()).unwrap(), report());
    }

    #[test]
    fn a_file_without_rows_reads_as_none() {
        let dir = tempfile::tempdir().unwrap();
        let r = Recorder::create(dir.path(), 60.0).unwrap();
        r.finish(&report()).unwrap();
        assert_eq!(std::fs::read(dir.path().join(ALPHA_CSV)).unwrap(), b"");
        assert!(read_alpha(dir.path()).unwrap().is_empty());
    }

    /// A `run.json` as the controller wrote it before this crate existed (the 2 h ISS run of
    /// `rl-controller --plant sim --scenario iss --mode auto --speed max --hours 2 --seed 0
    /// --record DIR`, built from the commit before the record schema moved here).
    const RUN_JSON_AS_WRITTEN: &str = r#"{
  "steps": 7200,
  "mission_time_s": 7200.0,
  "violations": 39,
  "episodes": 40,
  "episode_steps_mean": 150.75,
  "cpu_util_pct": 62.68342592592564,
  "first_4h": {
    "violations": 39,
    "episode_steps_mean": 150.75,
    "cpu_util_pct": 62.68342592592564
  },
  "alpha_accepted": 0,
  "alpha_rejected": 0,
  "deadline_overruns": 0,
  "final_alpha": 0.13301219888169175,
  "wall_s": 62.689300827,
  "completed": true
}
"#;

    #[test]
    fn a_run_json_as_written_by_the_controller_parses_and_is_rewritten_identically() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join(RUN_JSON), RUN_JSON_AS_WRITTEN).unwrap();
        let r = read_report(dir.path()).unwrap();
        assert!(r.completed);
        assert_eq!((r.steps, r.violations), (7200, 39));
        assert_eq!(r.first_4h.episode_steps_mean, 150.75);
        assert_eq!(r.final_alpha, 0.13301219888169175);

        let out = tempfile::tempdir().unwrap();
        Recorder::create(out.path(), 60.0)
            .unwrap()
            .finish(&r)
            .unwrap();
        assert_eq!(
            std::fs::read_to_string(out.path().join(RUN_JSON)).unwrap(),
            RUN_JSON_AS_WRITTEN
        );
        assert!(!out.path().join(RUN_JSON_PARTIAL).exists());
    }

    #[test]
    fn the_machine_is_written_beside_the_report_and_old_records_have_none() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join(RUN_JSON), RUN_JSON_AS_WRITTEN).unwrap();
        assert_eq!(read_machine(dir.path()).unwrap(), None);
        let machine = Machine {
            cpu_model: "AMD EPYC".into(),
            avx2: true,
            fma: true,
            kernels: "portable".into(),
            products: "gemm".into(),
            aten_cpu_capability: Some("avx2".into()),
            ..Machine::default()
        };
        let out = tempfile::tempdir().unwrap();
        Recorder::create(out.path(), 60.0)
            .unwrap()
            .finish_on(&report(), Some(&machine))
            .unwrap();
        assert_eq!(read_report(out.path()).unwrap(), report());
        assert_eq!(read_machine(out.path()).unwrap(), Some(machine));
        let partial = r#"{"machine": {"cpu_model": "x"}}"#;
        std::fs::write(dir.path().join(RUN_JSON), partial).unwrap();
        assert_eq!(read_machine(dir.path()).unwrap().unwrap().cpu_model, "x");
    }

    #[test]
    fn a_merged_csv_reads_as_keys_and_rows() {
        #[derive(Debug, PartialEq, Deserialize)]
        struct Key {
            arm: String,
            rep: u32,
        }
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("merged.csv");
        std::fs::write(
            &path,
            "arm,rep,seed,window,asked_at_s,applied_at_s,tool,alpha,latency_s,inference_s,status\n\
             agentic,1,1,0,3600.0,3743.0,keep,0.2,143.0,1.2,applied\n",
        )
        .unwrap();
        let rows: Vec<(Key, AlphaRow)> = read_keyed_csv(&path).unwrap();
        assert_eq!(rows.len(), 1);
        assert_eq!(
            rows[0].0,
            Key {
                arm: "agentic".into(),
                rep: 1
            }
        );
        assert_eq!(rows[0].1.applied_at_s, Some(3743.0));
        let err = read_keyed_csv::<Key, EpisodeRow>(&path).unwrap_err();
        assert_eq!(err.action, "malformed row in");
    }
}
