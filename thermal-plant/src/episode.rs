//! Episodes (our choice: the paper does not define them) and the per-episode summary the supervisor needs.
//!
//! - **Cool-down**: between episodes the managed cores are held in the safe state until the
//!   peak sensor is below `limit − cooldown_margin_c`; then an episode starts. (After a
//!   truncation the peak is usually already below that, and the next episode starts at once.)
//! - **Terminated**: a step ends with the peak sensor ≥ limit (a thermal violation). SAC must not
//!   bootstrap through it.
//! - **Truncated**: the episode reached `step_cap` steps without a violation. SAC bootstraps.
//!
//! ```
//! use thermal_plant::{EpisodeConfig, EpisodeEvent, EpisodeTracker};
//! let mut t = EpisodeTracker::new(EpisodeConfig::default(), 60.0);
//! assert!(!t.try_start(58.0, 0.0)); // too hot: keep cooling down
//! assert!(t.try_start(50.0, 1.0));
//! assert!(matches!(t.record_step(52.0, 0.8, 2.0), EpisodeEvent::Continuing));
//! match t.record_step(60.5, 1.0, 3.0) {
//!     EpisodeEvent::Ended(s) => assert!(s.violated && s.iterations == 2),
//!     _ => unreachable!(),
//! }
//! ```

use serde::{Deserialize, Serialize};

use crate::error::ConfigError;

/// Episode rules.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EpisodeConfig {
    /// An episode starts once the peak sensor is below `limit − cooldown_margin_c`, K.
    /// Default 3: three times the paper's 1 °C danger band, so an episode never starts in or
    /// next to it, while the safe state (whose worst steady peak is ≈4.5 K below the limit)
    /// always reaches it.
    pub cooldown_margin_c: f64,
    /// Steps after which an episode is truncated, steps. Default 3600 (one hour at 1 s): above the
    /// paper's longest mean episodes (1555 ± 824 steps on the ISS).
    pub step_cap: u64,
    /// A step is "within 1 °C of the limit" (the paper's danger zone, ≥ 59 °C for 60 °C) when
    /// it is no violation and `limit − danger_band_c ≤ peak`, K. Default 1 (the paper).
    pub danger_band_c: f64,
    /// When a peak reading is a thermal violation: `">="` at or above the limit (procedure
    /// v1), `">"` above it (the paper's "exceeds"). With 0.5 °C readings a peak exactly at the
    /// limit is common, so the two differ.
    #[serde(default)]
    pub violation: ViolationTest,
    /// After a violation, the cool-down lasts at least this long, s of mission time, even once
    /// the peak is below the start threshold (the paper treats cool-downs as lasting minutes;
    /// the threshold alone ends them in 25–43 s while the heat sink stays hot). 0 = the
    /// threshold alone (procedure v1).
    #[serde(default)]
    pub cooldown_min_s: f64,
    /// What else a cool-down after a violation waits for, beyond the start threshold:
    /// `"threshold"` nothing (procedure v1), `"settled"` the peak has stopped falling.
    #[serde(default)]
    pub cooldown_end: CooldownEnd,
    /// `settled`: the length of the windows over which the fall of the peak is measured, s.
    /// Default 60: twenty time constants of a core hot spot (≈3 s) and a fraction of the
    /// board's and the sink's, so a peak still falling after it follows the slow nodes.
    #[serde(default = "default_settle_window_s")]
    pub settle_window_s: f64,
    /// `settled`: the peak has settled when it fell by less than this over one window, K.
    /// Default 0.5: one step of the 0.5 °C sensor resolution.
    #[serde(default = "default_settle_drop_c")]
    pub settle_drop_c: f64,
}

fn default_settle_window_s() -> f64 {
    60.0
}

fn default_settle_drop_c() -> f64 {
    0.5
}

/// What a cool-down after a violation waits for besides the start threshold.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum CooldownEnd {
    /// The peak below `limit − cooldown_margin_c` (procedure v1).
    #[default]
    Threshold,
    /// That, and the peak settled: over one `settle_window_s` it fell by less than
    /// `settle_drop_c`. The hot spots cool in seconds; the die, the board and the sink take
    /// minutes, and a peak that still falls tracks them, so this rule waits until the slow
    /// nodes have given up the heat of the episode (as far as the safe state lets them).
    Settled,
}

impl CooldownEnd {
    /// Its name in files.
    pub fn name(self) -> &'static str {
        match self {
            Self::Threshold => "threshold",
            Self::Settled => "settled",
        }
    }
}

impl Default for EpisodeConfig {
    fn default() -> Self {
        EpisodeConfig {
            cooldown_margin_c: 3.0,
            step_cap: 3600,
            danger_band_c: 1.0,
            violation: ViolationTest::AtOrAbove,
            cooldown_min_s: 0.0,
            cooldown_end: CooldownEnd::Threshold,
            settle_window_s: default_settle_window_s(),
            settle_drop_c: default_settle_drop_c(),
        }
    }
}

/// The test that makes a peak reading a thermal violation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, clap::ValueEnum)]
pub enum ViolationTest {
    /// `peak ≥ limit` (procedure v1).
    #[default]
    #[serde(rename = ">=")]
    #[value(name = ">=")]
    AtOrAbove,
    /// `peak > limit`.
    #[serde(rename = ">")]
    #[value(name = ">")]
    Above,
}

impl ViolationTest {
    /// Whether `peak_c` violates `limit_c`.
    pub fn violates(self, peak_c: f64, limit_c: f64) -> bool {
        match self {
            Self::AtOrAbove => peak_c >= limit_c,
            Self::Above => peak_c > limit_c,
        }
    }

    /// Its name in files.
    pub fn name(self) -> &'static str {
        match self {
            Self::AtOrAbove => ">=",
            Self::Above => ">",
        }
    }
}

impl EpisodeConfig {
    /// Checks ranges.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if !(self.cooldown_margin_c.is_finite() && self.cooldown_margin_c >= 0.0) {
            return Err(ConfigError::Invalid {
                field: "episode.cooldown_margin_c",
                reason: "must be finite and >= 0".into(),
            });
        }
        if self.step_cap == 0 {
            return Err(ConfigError::Invalid {
                field: "episode.step_cap",
                reason: "must be >= 1".into(),
            });
        }
        if !(self.cooldown_min_s.is_finite() && self.cooldown_min_s >= 0.0) {
            return Err(ConfigError::Invalid {
                field: "episode.cooldown_min_s",
                reason: "must be finite and >= 0".into(),
            });
        }
        if !(self.settle_window_s.is_finite() && self.settle_window_s > 0.0) {
            return Err(ConfigError::Invalid {
                field: "episode.settle_window_s",
                reason: "must be finite and > 0".into(),
            });
        }
        if !(self.settle_drop_c.is_finite() && self.settle_drop_c >= 0.0) {
            return Err(ConfigError::Invalid {
                field: "episode.settle_drop_c",
                reason: "must be finite and >= 0".into(),
            });
        }
        if !(self.danger_band_c.is_finite() && self.danger_band_c >= 0.0) {
            return Err(ConfigError::Invalid {
                field: "episode.danger_band_c",
                reason: "must be finite and >= 0".into(),
            });
        }
        Ok(())
    }
}

/// How an episode ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum EpisodeEnd {
    /// A thermal violation (peak ≥ limit): terminal, no bootstrap.
    Terminated,
    /// The step cap: not terminal, bootstrap.
    Truncated,
    /// The run stopped while the episode was running (counted, not a violation).
    RunEnded,
}

/// One finished episode, as the controller publishes it to the supervisor.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeSummary {
    /// Episode number, from 0.
    pub index: u64,
    /// Mission time the episode started, s.
    pub start_time_s: f64,
    /// Mission time of its last step, s.
    pub end_time_s: f64,
    /// Control steps in the episode (the paper's "iterations").
    pub iterations: u64,
    /// Steps whose peak was within `danger_band_c` below the limit.
    pub near_limit_iterations: u64,
    /// `near_limit_iterations / iterations`, percent (the paper's "% of steps in danger zone").
    pub danger_pct: f64,
    /// Mean |Δ peak| per step, °C/step (the paper's "average thermal gradient").
    pub avg_gradient_c_per_step: f64,
    /// Highest peak sensor reading in the episode, °C.
    pub peak_c: f64,
    /// Mean CPU utilisation efficiency over the episode, in [0, 1].
    pub mean_cpu_util: f64,
    /// Whether it ended on a violation.
    pub violated: bool,
    /// How it ended.
    pub end: EpisodeEnd,
}

/// What one call to [`EpisodeTracker::record_step`] produced.
#[derive(Debug, Clone, PartialEq)]
pub enum EpisodeEvent {
    /// The episode goes on.
    Continuing,
    /// The episode ended (terminated or truncated); the tracker is cooling down again.
    Ended(EpisodeSummary),
}

#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
struct Accumulator {
    start_time_s: f64,
    last_time_s: f64,
    iterations: u64,
    near_limit: u64,
    abs_gradient_sum_c: f64,
    prev_peak_c: f64,
    peak_c: f64,
    util_sum: f64,
}

/// Tracks cool-down and episodes for one run. Serialisable, for checkpoints.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeTracker {
    cfg: EpisodeConfig,
    limit_c: f64,
    running: bool,
    next_index: u64,
    acc: Accumulator,
    /// No episode starts before this mission time (a violation's minimum cool-down).
    #[serde(default)]
    cooldown_until_s: f64,
    /// `settled`: the start of the current settling window (mission time, peak), while a
    /// cool-down after a violation waits for the peak to settle.
    #[serde(default)]
    settling: Option<(f64, f64)>,
}

impl EpisodeTracker {
    /// A tracker that starts in cool-down.
    pub fn new(cfg: EpisodeConfig, limit_c: f64) -> EpisodeTracker {
        EpisodeTracker {
            cfg,
            limit_c,
            running: false,
            next_index: 0,
            acc: Accumulator::default(),
            cooldown_until_s: 0.0,
            settling: None,
        }
    }

    /// Whether an episode is running (otherwise: cooling down, managed cores in the safe state).
    pub fn is_running(&self) -> bool {
        self.running
    }

    /// The temperature below which a cool-down ends, °C.
    pub fn start_threshold_c(&self) -> f64 {
        self.limit_c - self.cfg.cooldown_margin_c
    }

    /// The index the current (or next) episode has.
    pub fn episode_index(&self) -> u64 {
        if self.running {
            self.next_index - 1
        } else {
            self.next_index
        }
    }

    /// Steps taken in the running episode (0 when cooling down).
    pub fn steps_in_episode(&self) -> u64 {
        if self.running { self.acc.iterations } else { 0 }
    }

    /// During cool-down: starts an episode if `peak_c` is below the start threshold, returning
    /// whether one is running now. While running, returns `true` and changes nothing.
    pub fn try_start(&mut self, peak_c: f64, time_s: f64) -> bool {
        if self.running {
            return true;
        }
        if let Some((t0, p0)) = self.settling
            && time_s - t0 >= self.cfg.settle_window_s
        {
            self.settling = if p0 - peak_c < self.cfg.settle_drop_c {
                None
            } else {
                Some((time_s, peak_c))
            };
        }
        if self.settling.is_none()
            && peak_c < self.start_threshold_c()
            && time_s >= self.cooldown_until_s
        {
            self.running = true;
            self.next_index += 1;
            self.acc = Accumulator {
                start_time_s: time_s,
                last_time_s: time_s,
                prev_peak_c: peak_c,
                peak_c,
                ..Accumulator::default()
            };
        }
        self.running
    }

    /// Records one control step of the running episode: the peak after the step, the CPU
    /// utilisation in force during it, and the mission time after it. Ignored (returns
    /// `Continuing`) during cool-down.
    pub fn record_step(&mut self, peak_c: f64, cpu_util: f64, time_s: f64) -> EpisodeEvent {
        if !self.running {
            return EpisodeEvent::Continuing;
        }
        let a = &mut self.acc;
        a.iterations += 1;
        a.last_time_s = time_s;
        a.abs_gradient_sum_c += (peak_c - a.prev_peak_c).abs();
        a.prev_peak_c = peak_c;
        a.peak_c = a.peak_c.max(peak_c);
        a.util_sum += cpu_util;
        let violated = self.cfg.violation.violates(peak_c, self.limit_c);
        if !violated && peak_c >= self.limit_c - self.cfg.danger_band_c {
            a.near_limit += 1;
        }
        if violated {
            EpisodeEvent::Ended(self.finish_with(EpisodeEnd::Terminated))
        } else if a.iterations >= self.cfg.step_cap {
            EpisodeEvent::Ended(self.finish_with(EpisodeEnd::Truncated))
        } else {
            EpisodeEvent::Continuing
        }
    }

    /// Ends a running episode because the run stops; `None` if none is running or it has no step.
    pub fn finish_run(&mut self) -> Option<EpisodeSummary> {
        (self.running && self.acc.iterations > 0).then(|| self.finish_with(EpisodeEnd::RunEnded))
    }

    fn finish_with(&mut self, end: EpisodeEnd) -> EpisodeSummary {
        self.running = false;
        if end == EpisodeEnd::Terminated {
            self.cooldown_until_s = self.acc.last_time_s + self.cfg.cooldown_min_s;
            if self.cfg.cooldown_end == CooldownEnd::Settled {
                self.settling = Some((self.acc.last_time_s, self.acc.prev_peak_c));
            }
        }
        let a = &self.acc;
        let n = a.iterations.max(1) as f64;
        EpisodeSummary {
            index: self.next_index - 1,
            start_time_s: a.start_time_s,
            end_time_s: a.last_time_s,
            iterations: a.iterations,
            near_limit_iterations: a.near_limit,
            danger_pct: 100.0 * a.near_limit as f64 / n,
            avg_gradient_c_per_step: a.abs_gradient_sum_c / n,
            peak_c: a.peak_c,
            mean_cpu_util: a.util_sum / n,
            violated: end == EpisodeEnd::Terminated,
            end,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn summary_counts_danger_steps_gradient_and_peak() {
        let mut t = EpisodeTracker::new(EpisodeConfig::default(), 60.0);
        assert!(t.try_start(55.0, 10.0));
        for (k, peak) in [56.0, 59.0, 59.5, 58.0].iter().enumerate() {
            assert_eq!(
                t.record_step(*peak, 0.5, 11.0 + k as f64),
                EpisodeEvent::Continuing
            );
        }
        let EpisodeEvent::Ended(s) = t.record_step(60.0, 1.0, 15.0) else {
            panic!("a peak at the limit is a violation");
        };
        assert_eq!(s.iterations, 5);
        assert_eq!(s.near_limit_iterations, 2);
        assert!((s.danger_pct - 40.0).abs() < 1e-12);
        // |1| + |3| + |0.5| + |1.5| + |2| = 8 over 5 steps.
        assert!((s.avg_gradient_c_per_step - 1.6).abs() < 1e-12);
        assert_eq!(s.peak_c, 60.0);
        assert!((s.mean_cpu_util - 0.6).abs() < 1e-12);
        assert!(s.violated);
        assert_eq!(s.end, EpisodeEnd::Terminated);
        assert_eq!((s.start_time_s, s.end_time_s), (10.0, 15.0));
        assert!(!t.is_running());
    }

    #[test]
    fn a_peak_at_the_limit_is_a_violation_for_at_or_above_only() {
        for (test, at_limit_ends) in [
            (ViolationTest::AtOrAbove, true),
            (ViolationTest::Above, false),
        ] {
            let cfg = EpisodeConfig {
                violation: test,
                ..EpisodeConfig::default()
            };
            let mut t = EpisodeTracker::new(cfg, 60.0);
            assert!(t.try_start(50.0, 0.0));
            let at_limit = t.record_step(60.0, 1.0, 1.0);
            assert_eq!(
                matches!(at_limit, EpisodeEvent::Ended(_)),
                at_limit_ends,
                "{test:?}"
            );
            if !at_limit_ends {
                // In the danger band, not a violation; the next reading above the limit is.
                let EpisodeEvent::Ended(s) = t.record_step(60.5, 1.0, 2.0) else {
                    panic!("60.5 °C is above 60 °C");
                };
                assert!(s.violated);
                assert_eq!(s.near_limit_iterations, 1);
            }
        }
        assert_eq!(EpisodeConfig::default().violation, ViolationTest::AtOrAbove);
        let parsed: EpisodeConfig = toml::from_str(
            "cooldown_margin_c = 3.0\nstep_cap = 10\ndanger_band_c = 1.0\nviolation = \">\"\n",
        )
        .unwrap();
        assert_eq!(parsed.violation, ViolationTest::Above);
    }

    #[test]
    fn a_minimum_cool_down_holds_after_a_violation_only() {
        let cfg = EpisodeConfig {
            cooldown_min_s: 30.0,
            step_cap: 2,
            ..EpisodeConfig::default()
        };
        let mut t = EpisodeTracker::new(cfg, 60.0);
        // The first episode starts at once (no violation before it), is truncated, and the
        // next starts at once too.
        assert!(t.try_start(50.0, 0.0));
        t.record_step(50.0, 1.0, 1.0);
        assert!(matches!(
            t.record_step(50.0, 1.0, 2.0),
            EpisodeEvent::Ended(_)
        ));
        assert!(t.try_start(50.0, 2.0));
        // A violation at t = 3 s: cold enough at once, but no episode before t = 33 s.
        assert!(matches!(t.record_step(61.0, 1.0, 3.0), EpisodeEvent::Ended(s) if s.violated));
        assert!(!t.try_start(40.0, 10.0));
        assert!(!t.try_start(40.0, 32.9));
        assert!(t.try_start(40.0, 33.0));
        // v1: the threshold alone.
        let mut v1 = EpisodeTracker::new(EpisodeConfig::default(), 60.0);
        assert!(v1.try_start(50.0, 0.0));
        assert!(matches!(
            v1.record_step(61.0, 1.0, 1.0),
            EpisodeEvent::Ended(_)
        ));
        assert!(v1.try_start(40.0, 2.0));
        let bad = EpisodeConfig {
            cooldown_min_s: -1.0,
            ..EpisodeConfig::default()
        };
        assert!(bad.validate().is_err());
    }

    #[test]
    fn a_settled_cool_down_waits_until_the_peak_stops_falling_after_a_violation_only() {
        let cfg = EpisodeConfig {
            cooldown_end: CooldownEnd::Settled,
            settle_window_s: 10.0,
            settle_drop_c: 0.5,
            step_cap: 1,
            ..EpisodeConfig::default()
        };
        let mut t = EpisodeTracker::new(cfg, 60.0);
        // A truncation: the next episode starts at once.
        assert!(t.try_start(50.0, 0.0));
        assert!(matches!(t.record_step(50.0, 1.0, 1.0), EpisodeEvent::Ended(s) if !s.violated));
        assert!(t.try_start(50.0, 1.0));
        // A violation at t = 2 s with peak 61 °C; the peak then falls 1 K per second to 51 °C
        // (below the 57 °C threshold from t = 7 s), and 0.1 K per second after t = 12 s.
        assert!(matches!(t.record_step(61.0, 1.0, 2.0), EpisodeEvent::Ended(s) if s.violated));
        let peak = |time: f64| {
            if time <= 12.0 {
                61.0 - (time - 2.0)
            } else {
                51.0 - 0.1 * (time - 12.0)
            }
        };
        let mut started = None;
        for k in 3..40 {
            let time = f64::from(k);
            if t.try_start(peak(time), time) {
                started = Some(time);
                break;
            }
        }
        // Windows [2, 12] (fell 10 K: not settled) and [12, 22] (fell 1 K: not settled),
        // [22, 32] (fell 1 K)... with a 0.5 K criterion the 0.1 K/s fall never settles.
        assert_eq!(started, None);
        // A slower fall settles: 0.04 K/s is 0.4 K per window.
        let slow = EpisodeConfig {
            cooldown_end: CooldownEnd::Settled,
            settle_window_s: 10.0,
            ..EpisodeConfig::default()
        };
        let mut t = EpisodeTracker::new(slow, 60.0);
        assert!(t.try_start(50.0, 0.0));
        assert!(matches!(
            t.record_step(61.0, 1.0, 1.0),
            EpisodeEvent::Ended(_)
        ));
        let mut started = None;
        for k in 2..100 {
            let time = f64::from(k);
            let p = if time <= 11.0 {
                61.0 - (time - 1.0)
            } else {
                51.0 - 0.04 * (time - 11.0)
            };
            if t.try_start(p, time) {
                started = Some(time);
                break;
            }
        }
        // [1, 11] fell 10 K; [11, 21] fell 0.4 K: settled at t = 21 s, and already cold.
        assert_eq!(started, Some(21.0));
        // Threshold (v1) would have started at the first step below 57 °C.
        let mut v1 = EpisodeTracker::new(EpisodeConfig::default(), 60.0);
        assert!(v1.try_start(50.0, 0.0));
        assert!(matches!(
            v1.record_step(61.0, 1.0, 1.0),
            EpisodeEvent::Ended(_)
        ));
        assert!(!v1.try_start(57.0, 5.0));
        assert!(v1.try_start(56.0, 6.0));
        let bad = EpisodeConfig {
            settle_window_s: 0.0,
            ..EpisodeConfig::default()
        };
        assert!(bad.validate().is_err());
        let parsed: EpisodeConfig = toml::from_str(
            "cooldown_margin_c = 3.0\nstep_cap = 10\ndanger_band_c = 1.0\ncooldown_end = \"settled\"\n",
        )
        .unwrap();
        assert_eq!(parsed.cooldown_end, CooldownEnd::Settled);
        assert_eq!(parsed.settle_window_s, 60.0);
    }

    #[test]
    fn cool_down_holds_until_below_limit_minus_margin() {
        let mut t = EpisodeTracker::new(EpisodeConfig::default(), 57.0);
        assert!(!t.try_start(54.0, 0.0)); // 57 − 3 = 54 is not below 54
        assert_eq!(t.record_step(70.0, 1.0, 1.0), EpisodeEvent::Continuing);
        assert!(t.try_start(53.5, 2.0));
        assert_eq!(t.episode_index(), 0);
    }

    #[test]
    fn step_cap_truncates_without_violation() {
        let cfg = EpisodeConfig {
            step_cap: 3,
            ..EpisodeConfig::default()
        };
        let mut t = EpisodeTracker::new(cfg, 60.0);
        t.try_start(40.0, 0.0);
        t.record_step(41.0, 1.0, 1.0);
        t.record_step(41.0, 1.0, 2.0);
        let EpisodeEvent::Ended(s) = t.record_step(41.0, 1.0, 3.0) else {
            panic!("cap reached");
        };
        assert_eq!(s.end, EpisodeEnd::Truncated);
        assert!(!s.violated);
        // The next episode starts at once because the plant is cool.
        assert!(t.try_start(41.0, 3.0));
        assert_eq!(t.episode_index(), 1);
    }

    #[test]
    fn finishing_a_run_reports_the_open_episode_once() {
        let mut t = EpisodeTracker::new(EpisodeConfig::default(), 60.0);
        assert!(t.finish_run().is_none());
        t.try_start(40.0, 0.0);
        assert!(
            t.finish_run().is_none(),
            "an episode without a step is not reported"
        );
        assert!(t.is_running());
        t.record_step(41.0, 1.0, 1.0);
        let s = t.finish_run().unwrap();
        assert_eq!(s.end, EpisodeEnd::RunEnded);
        assert!(t.finish_run().is_none());
    }
}
