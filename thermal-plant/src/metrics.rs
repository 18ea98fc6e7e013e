//! Run metrics as the paper defines them: thermal violations (count), average episode duration
//! (steps), CPU utilisation efficiency — each over the whole run and over its first 4 h.
//!
//! CPU utilisation efficiency is the frequency-weighted share of the managed capacity in use:
//! `U = Σ_{managed, online} f_i / f_max / N_managed`; an offline core counts zero. The run's
//! value is the mean of `U` over every control step, cool-down steps included (the safe state
//! is capacity the controller gave up). This is the *ratio* formula (procedure v1): an online
//! core at the lowest frequency counts `f_min / f_max` (50 % on the presets).
//!
//! The paper does not give its formula, so the *range* formula is reported beside it:
//! `U_range = Σ_{managed, online} (f_i − f_min) / (f_max − f_min) / N_managed`, which counts a
//! core at the lowest frequency as zero (and an online core of a one-point table as one).

use serde::{Deserialize, Serialize};

use super::CoreSetting;
use super::episode::EpisodeSummary;

/// Length of the paper's early window, s (the "first 4 h").
pub const FIRST_WINDOW_S: f64 = 4.0 * 3600.0;

/// CPU utilisation efficiency of the settings in force, in [0, 1].
pub fn cpu_utilisation(settings: &[CoreSetting], opp_table_khz: &[u32]) -> f64 {
    let Some(&f_max) = opp_table_khz.last() else {
        return 0.0;
    };
    if settings.is_empty() {
        return 0.0;
    }
    let used: f64 = settings
        .iter()
        .filter(|s| s.online)
        .map(|s| {
            f64::from(opp_table_khz[s.opp_index.min(opp_table_khz.len() - 1)]) / f64::from(f_max)
        })
        .sum();
    used / settings.len() as f64
}

/// CPU utilisation efficiency of the settings in force by the range formula, in [0, 1].
pub fn cpu_utilisation_range(settings: &[CoreSetting], opp_table_khz: &[u32]) -> f64 {
    let (Some(&f_min), Some(&f_max)) = (opp_table_khz.first(), opp_table_khz.last()) else {
        return 0.0;
    };
    if settings.is_empty() {
        return 0.0;
    }
    let span = f64::from(f_max) - f64::from(f_min);
    let used: f64 = settings
        .iter()
        .filter(|s| s.online)
        .map(|s| {
            let f = f64::from(opp_table_khz[s.opp_index.min(opp_table_khz.len() - 1)]);
            if span > 0.0 {
                (f - f64::from(f_min)) / span
            } else {
                1.0
            }
        })
        .sum();
    used / settings.len() as f64
}

/// Counters over one time window.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct WindowMetrics {
    /// Episodes that ended on a violation.
    pub violations: u64,
    /// Episodes counted (ended in the window, or cut by the end of the run).
    pub episodes: u64,
    /// Sum of their lengths, steps.
    pub episode_steps_sum: u64,
    /// Control steps in the window.
    pub steps: u64,
    /// Sum of the per-step CPU utilisation (ratio formula).
    pub util_sum: f64,
    /// Sum of the per-step CPU utilisation by the range formula.
    #[serde(default)]
    pub util_range_sum: f64,
}

impl WindowMetrics {
    /// Average episode duration, steps (0 when there is no episode).
    pub fn episode_steps_mean(&self) -> f64 {
        if self.episodes == 0 {
            0.0
        } else {
            self.episode_steps_sum as f64 / self.episodes as f64
        }
    }

    /// Mean CPU utilisation efficiency (ratio formula), percent.
    pub fn cpu_util_pct(&self) -> f64 {
        self.pct(self.util_sum)
    }

    /// Mean CPU utilisation efficiency by the range formula, percent.
    pub fn cpu_util_range_pct(&self) -> f64 {
        self.pct(self.util_range_sum)
    }

    fn pct(&self, sum: f64) -> f64 {
        if self.steps == 0 {
            0.0
        } else {
            100.0 * sum / self.steps as f64
        }
    }

    fn add_episode(&mut self, s: &EpisodeSummary) {
        self.episodes += 1;
        self.episode_steps_sum += s.iterations;
        if s.violated {
            self.violations += 1;
        }
    }
}

/// Metrics of one run.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct RunMetrics {
    /// The whole run.
    pub full: WindowMetrics,
    /// Mission time ≤ 4 h (episodes that ended by then).
    pub first_4h: WindowMetrics,
    /// Highest peak sensor reading seen, °C (−∞ before any step).
    pub peak_c: f64,
    /// Mission time of the first violation, s.
    pub first_violation_s: Option<f64>,
}

impl RunMetrics {
    /// Empty metrics.
    pub fn new() -> RunMetrics {
        RunMetrics {
            peak_c: f64::NEG_INFINITY,
            ..RunMetrics::default()
        }
    }

    /// Records one control step ending at `time_s` with utilisation `cpu_util` (ratio formula)
    /// and `cpu_util_range` (range formula), and peak `peak_c`.
    pub fn record_step(&mut self, time_s: f64, cpu_util: f64, cpu_util_range: f64, peak_c: f64) {
        self.peak_c = self.peak_c.max(peak_c);
        let add = |w: &mut WindowMetrics| {
            w.steps += 1;
            w.util_sum += cpu_util;
            w.util_range_sum += cpu_util_range;
        };
        add(&mut self.full);
        if time_s <= FIRST_WINDOW_S {
            add(&mut self.first_4h);
        }
    }

    /// Records a finished (or run-ended) episode.
    pub fn record_episode(&mut self, s: &EpisodeSummary) {
        self.full.add_episode(s);
        if s.end_time_s <= FIRST_WINDOW_S {
            self.first_4h.add_episode(s);
        }
        if s.violated && self.first_violation_s.is_none() {
            self.first_violation_s = Some(s.end_time_s);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::episode::EpisodeEnd;

    #[test]
    fn utilisation_is_frequency_weighted_and_offline_counts_zero() {
        let table = [1_000_000, 1_500_000, 2_000_000];
        let s = |online, opp_index| CoreSetting { online, opp_index };
        assert_eq!(cpu_utilisation(&[s(true, 2); 15], &table), 1.0);
        assert_eq!(cpu_utilisation(&[s(true, 0); 15], &table), 0.5);
        assert_eq!(cpu_utilisation(&[s(false, 2); 15], &table), 0.0);
        let mixed = [s(true, 2), s(true, 1), s(false, 2), s(true, 0)];
        assert!((cpu_utilisation(&mixed, &table) - (1.0 + 0.75 + 0.0 + 0.5) / 4.0).abs() < 1e-12);
        // The range formula: the lowest point counts zero, the middle one half.
        assert_eq!(cpu_utilisation_range(&[s(true, 2); 15], &table), 1.0);
        assert_eq!(cpu_utilisation_range(&[s(true, 0); 15], &table), 0.0);
        assert_eq!(cpu_utilisation_range(&[s(false, 2); 15], &table), 0.0);
        let range = cpu_utilisation_range(&mixed, &table);
        assert!((range - (1.0 + 0.5 + 0.0 + 0.0) / 4.0).abs() < 1e-12);
        assert_eq!(cpu_utilisation_range(&[s(true, 0)], &[1_000_000]), 1.0);
    }

    fn episode(end_time_s: f64, iterations: u64, violated: bool) -> EpisodeSummary {
        EpisodeSummary {
            index: 0,
            start_time_s: end_time_s - iterations as f64,
            end_time_s,
            iterations,
            near_limit_iterations: 0,
            danger_pct: 0.0,
            avg_gradient_c_per_step: 0.0,
            peak_c: 0.0,
            mean_cpu_util: 0.0,
            violated,
            end: if violated {
                EpisodeEnd::Terminated
            } else {
                EpisodeEnd::Truncated
            },
        }
    }

    #[test]
    fn first_4h_window_counts_only_early_episodes_and_steps() {
        let mut m = RunMetrics::new();
        m.record_step(100.0, 1.0, 0.5, 50.0);
        m.record_step(FIRST_WINDOW_S + 1.0, 0.0, 0.0, 61.0);
        m.record_episode(&episode(1000.0, 100, true));
        m.record_episode(&episode(20_000.0, 300, true));
        m.record_episode(&episode(30_000.0, 50, false));
        assert_eq!(m.full.violations, 2);
        assert_eq!(m.first_4h.violations, 1);
        assert_eq!(m.full.episode_steps_mean(), 150.0);
        assert_eq!(m.first_4h.episode_steps_mean(), 100.0);
        assert_eq!(m.full.cpu_util_pct(), 50.0);
        assert_eq!(m.first_4h.cpu_util_pct(), 100.0);
        assert_eq!(m.full.cpu_util_range_pct(), 25.0);
        assert_eq!(m.first_4h.cpu_util_range_pct(), 50.0);
        assert_eq!(m.first_violation_s, Some(1000.0));
        assert_eq!(m.peak_c, 61.0);
    }
}
