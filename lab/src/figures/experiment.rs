//! The experiment's figures: what they are drawn from and which of them an experiment gets.

use std::path::Path;

use crate::collect::{MergedAlpha, MergedEpisode, MergedTelemetry, RunRow};

use super::runs::{latency, repetitions};
use super::series::{alpha_over_time, episode_length, lever_over_time, temperature};
use super::{SIZE, ensure_font};

/// What the figures are drawn from.
#[derive(Debug, Clone)]
pub struct FigureData<'a> {
    /// Scenario name, for titles.
    pub scenario: &'a str,
    /// Thermal limit, °C.
    pub limit_c: f64,
    /// Window, minutes.
    pub window_min: f64,
    /// Merged episodes.
    pub episodes: &'a [MergedEpisode],
    /// Merged decisions.
    pub alpha: &'a [MergedAlpha],
    /// Merged telemetry.
    pub telemetry: &'a [MergedTelemetry],
    /// One row per finished run.
    pub runs: &'a [RunRow],
    /// The lever the supervisor moved when it is not α (its own figure).
    pub lever: Option<child_args::Lever>,
}

/// Draws every figure of an experiment into `dir` (the lever's own only when it is not α, the
/// decision latencies only when a decision was applied, the repetitions only with a finished
/// run); returns their names (without extension).
pub fn draw_all(dir: &Path, d: &FigureData) -> anyhow::Result<Vec<String>> {
    ensure_font()?;
    save_both!(dir, "episode_length", SIZE, |r| episode_length(r, d))?;
    save_both!(dir, "temperature", SIZE, |r| temperature(r, d))?;
    save_both!(dir, "alpha", SIZE, |r| alpha_over_time(r, d))?;
    let mut names = vec![
        "episode_length".to_owned(),
        "temperature".to_owned(),
        "alpha".to_owned(),
    ];
    if let Some(lever) = d.lever.filter(|&l| l != child_args::Lever::Alpha) {
        save_both!(dir, "lever", SIZE, |r| lever_over_time(r, d, lever))?;
        names.push("lever".to_owned());
    }
    if d.alpha.iter().any(|a| a.row.latency_s.is_some()) {
        save_both!(dir, "latency", SIZE, |r| latency(r, d))?;
        names.push("latency".to_owned());
    }
    if !d.runs.is_empty() {
        save_both!(dir, "repetitions", SIZE, |r| repetitions(r, d))?;
        names.push("repetitions".to_owned());
    }
    Ok(names)
}
