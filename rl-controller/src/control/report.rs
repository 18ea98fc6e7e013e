//! What the loop reports when it stops: printed with `--json` and written as `run.json`.

use serde::Serialize;

/// What the loop reports when it stops.
#[derive(Debug, Clone, Serialize)]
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
    /// CPU utilisation efficiency, %.
    pub cpu_util_pct: f64,
    /// The same three over the first 4 h.
    pub first_4h: FirstHours,
    /// Decisions applied / rejected.
    pub alpha_accepted: u64,
    /// Decisions rejected.
    pub alpha_rejected: u64,
    /// Deadline overruns.
    pub deadline_overruns: u64,
    /// α at the end.
    pub final_alpha: f64,
    /// Wall time of this invocation, s.
    pub wall_s: f64,
    /// Whether the run reached its step budget (`--hours`), rather than being stopped.
    pub completed: bool,
}

/// Metrics over the first 4 h of mission time.
#[derive(Debug, Clone, Serialize)]
pub struct FirstHours {
    /// Violations.
    pub violations: u64,
    /// Mean episode duration, steps.
    pub episode_steps_mean: f64,
    /// CPU utilisation efficiency, %.
    pub cpu_util_pct: f64,
}
