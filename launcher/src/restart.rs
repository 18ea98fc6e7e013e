//! When to restart a child that died: exponential backoff with an intensity cap.
//!
//! - A child that dies soon after its start waits `initial · multiplierᵏ` (capped at `max`)
//!   before its k-th consecutive restart; one that ran at least `stable_after` resets k to 0.
//! - More than `intensity` restarts within `period` (Erlang/OTP's intensity and period,
//!   systemd's `StartLimitBurst`/`StartLimitIntervalSec`) and the next restart waits `slow`
//!   instead. Unlike OTP the launcher never gives up: the controller is the payload's thermal
//!   safety, so the answer to a crash loop is a slower retry, never a busy loop and never none.
//! - A supervisor that exits with [`EXIT_MODEL_UNAVAILABLE`] waits at least
//!   `model_unavailable` (retrying at once cannot make a missing model appear); the
//!   controller's 3 (a sysfs file the machine lacks) waits the backoff.
//!
//! Time is passed in (`now` since any fixed origin), so the policy is tested with a fake clock.

use std::collections::VecDeque;
use std::time::Duration;

use ipc_types::ProcessRole;

use crate::config::RestartConfig;

/// The supervisor's exit code for a missing or unloadable model (`llm-supervisor --help`).
pub const EXIT_MODEL_UNAVAILABLE: i32 = 3;

/// Why a restart waits as long as it does.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[expect(missing_docs)]
pub enum DelayReason {
    /// Exponential backoff.
    Backoff,
    /// The intensity cap was exceeded.
    Intensity,
    ModelUnavailable,
}

impl DelayReason {
    /// A short name for logs.
    pub fn name(self) -> &'static str {
        match self {
            Self::Backoff => "backoff",
            Self::Intensity => "intensity cap",
            Self::ModelUnavailable => "model unavailable",
        }
    }
}

/// A restart decision.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Delay {
    /// How long to wait before the restart.
    pub delay: Duration,
    /// Why.
    pub reason: DelayReason,
    /// Restarts within the period, this one included.
    pub restarts_in_period: usize,
}

/// One child's restart history.
#[derive(Debug, Clone)]
pub struct RestartTracker {
    cfg: RestartConfig,
    /// Whose deaths: only the supervisor's exit 3 is its model missing (the controller's is
    /// a sysfs file the machine lacks, and waits the ordinary backoff).
    role: ProcessRole,
    /// When restarts were scheduled, oldest first, within `period` of the latest.
    recent: VecDeque<Duration>,
    /// Consecutive quick deaths.
    consecutive: u32,
}

impl RestartTracker {
    /// A tracker with no history.
    pub fn new(cfg: RestartConfig, role: ProcessRole) -> Self {
        Self {
            cfg,
            role,
            recent: VecDeque::new(),
            consecutive: 0,
        }
    }

    /// The child died at `now` after running for `ran_for`, with exit code `code` (None: killed
    /// by a signal). Records a restart and returns how long to wait before it.
    pub fn on_death(&mut self, now: Duration, ran_for: Duration, code: Option<i32>) -> Delay {
        let period = secs(self.cfg.period_s);
        while self
            .recent
            .front()
            .is_some_and(|&t| now.saturating_sub(t) > period)
        {
            self.recent.pop_front();
        }
        self.recent.push_back(now);
        if ran_for >= secs(self.cfg.stable_after_s) {
            self.consecutive = 0;
        }
        let exp = self.cfg.multiplier.powi(self.consecutive.min(64) as i32);
        let backoff = (self.cfg.initial_delay_s * exp).min(self.cfg.max_delay_s);
        self.consecutive = self.consecutive.saturating_add(1);
        let restarts_in_period = self.recent.len();
        let (delay_s, reason) = if restarts_in_period > self.cfg.intensity as usize {
            (self.cfg.slow_delay_s.max(backoff), DelayReason::Intensity)
        } else if self.role == ProcessRole::Supervisor
            && code == Some(EXIT_MODEL_UNAVAILABLE)
            && self.cfg.model_unavailable_delay_s > backoff
        {
            (
                self.cfg.model_unavailable_delay_s,
                DelayReason::ModelUnavailable,
            )
        } else {
            (backoff, DelayReason::Backoff)
        };
        Delay {
            delay: secs(delay_s),
            reason,
            restarts_in_period,
        }
    }
}

/// Seconds (validated finite and ≥ 0 by the config) as a Duration; anything else is 0.
pub fn secs(s: f64) -> Duration {
    Duration::try_from_secs_f64(s).unwrap_or_default()
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::*;

    fn cfg() -> RestartConfig {
        RestartConfig {
            initial_delay_s: 1.0,
            multiplier: 2.0,
            max_delay_s: 8.0,
            intensity: 3,
            period_s: 60.0,
            slow_delay_s: 100.0,
            stable_after_s: 30.0,
            model_unavailable_delay_s: 20.0,
        }
    }

    const QUICK: Duration = Duration::from_millis(100);

    fn at(s: u64) -> Duration {
        Duration::from_secs(s)
    }

    #[test]
    fn quick_deaths_double_the_delay_up_to_the_cap() {
        let mut c = cfg();
        c.intensity = 100;
        let mut t = RestartTracker::new(c, ProcessRole::Supervisor);
        let delays: Vec<f64> = (0..6)
            .map(|i| t.on_death(at(i * 10), QUICK, Some(1)).delay.as_secs_f64())
            .collect();
        assert_eq!(delays, [1.0, 2.0, 4.0, 8.0, 8.0, 8.0]);
    }

    #[test]
    fn a_stable_run_resets_the_backoff() {
        let mut t = RestartTracker::new(cfg(), ProcessRole::Supervisor);
        t.on_death(at(0), QUICK, None);
        assert_eq!(t.on_death(at(5), QUICK, None).delay, at(2));
        let d = t.on_death(at(50), Duration::from_secs(40), None);
        assert_eq!(d.delay, at(1));
        assert_eq!(d.reason, DelayReason::Backoff);
    }

    #[test]
    fn more_than_intensity_restarts_in_the_period_slow_down() {
        let mut t = RestartTracker::new(cfg(), ProcessRole::Supervisor);
        for i in 0..3 {
            assert_eq!(
                t.on_death(at(i), QUICK, None).reason,
                DelayReason::Backoff,
                "restart {i}"
            );
        }
        let d = t.on_death(at(3), QUICK, None);
        assert_eq!(d.reason, DelayReason::Intensity);
        assert_eq!(d.delay, at(100));
        assert_eq!(d.restarts_in_period, 4);
        // Once the old restarts have left the period, the cap no longer applies.
        let d = t.on_death(at(200), Duration::from_secs(40), None);
        assert_eq!(d.reason, DelayReason::Backoff);
        assert_eq!(d.restarts_in_period, 1);
    }

    #[test]
    fn model_unavailable_waits_at_least_its_delay() {
        let mut t = RestartTracker::new(cfg(), ProcessRole::Supervisor);
        let d = t.on_death(at(0), QUICK, Some(EXIT_MODEL_UNAVAILABLE));
        assert_eq!(d.reason, DelayReason::ModelUnavailable);
        assert_eq!(d.delay, at(20));
        assert_eq!(t.on_death(at(30), QUICK, Some(1)).delay, at(2));
        // The controller's 3 (a sysfs file the machine lacks) is no model: the backoff.
        let mut c = RestartTracker::new(cfg(), ProcessRole::Controller);
        let d = c.on_death(at(0), QUICK, Some(EXIT_MODEL_UNAVAILABLE));
        assert_eq!(d.reason, DelayReason::Backoff);
        assert_eq!(d.delay, at(1));
    }

    #[test]
    fn never_a_busy_loop_whatever_the_history() {
        let mut t = RestartTracker::new(cfg(), ProcessRole::Supervisor);
        let mut now = Duration::ZERO;
        let mut total = Duration::ZERO;
        for _ in 0..100 {
            let d = t.on_death(now, Duration::ZERO, Some(1));
            assert!(d.delay >= at(1));
            now += d.delay;
            total += d.delay;
        }
        // Every fourth restart waits the slow delay: ≈ 31 s per restart on average.
        assert!(total > at(100 * 25), "{total:?}");
    }
}
