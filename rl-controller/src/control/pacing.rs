//! Pacing: how fast the loop runs against the wall clock. The speed factor (simulated seconds
//! per wall second) is derived here once, from the plant and `--speed`: hardware always runs
//! in real time, the simulator at the asked factor or, at `max`, unpaced. A paced loop sleeps
//! to a deadline one wall period (`period_s / factor`) after the last; a period that ends past
//! its deadline is an overrun, and the next deadline is then a whole period from that moment
//! (no catching up). How late each paced period starts is kept in [`Deviations`].
//!
//! **Waking early.** A sleeper's wake-up can come late for reasons outside the program (the
//! scheduler's wake-up latency, a virtual CPU the host has descheduled while idle). With
//! `[control] wake_early_ms` the loop sleeps to that long before the deadline and then spins
//! on the clock to the deadline itself, so a wake-up up to that much late costs nothing; the
//! price is up to that much CPU per period. A period never starts before its deadline.

use std::time::{Duration, Instant};

use iceoryx2::prelude::{Node, ipc};
use ipc_types::termination::Termination;

use super::config::Speed;
use super::deviation::Deviations;

/// Simulated seconds per wall second: 1 on hardware whatever `speed` says, else the factor
/// asked, infinite for `max`.
pub(super) fn speed_factor(hardware: bool, speed: Speed) -> f64 {
    match (hardware, speed) {
        (true, _) => 1.0,
        (false, Speed::Factor(x)) => x,
        (false, Speed::Max) => f64::INFINITY,
    }
}

/// What the loop does once the plant has advanced one period.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Wait {
    /// Unpaced (infinite factor): no sleep.
    Unpaced,
    /// The deadline passed this long ago: no sleep, and the next deadline is a period from now.
    Overrun(Duration),
    /// Sleep this long, to the deadline.
    Sleep(Duration),
}

/// The loop's wall-clock pacing. See the module documentation.
#[derive(Debug)]
pub(super) struct Pacer {
    /// Wall time per control period (None: unpaced).
    wall_period: Option<Duration>,
    next_deadline: Instant,
    deviations: Deviations,
    /// How long before a deadline the sleep ends and the spin begins.
    wake_early: Duration,
}

impl Pacer {
    /// Pacing at `factor` for control periods of `period_s` simulated seconds, the first
    /// deadline one wall period after `now`.
    pub(super) fn new(factor: f64, period_s: f64, now: Instant) -> Self {
        let wall_period = factor
            .is_finite()
            .then(|| Duration::from_secs_f64(period_s / factor));
        Self {
            wall_period,
            next_deadline: now + wall_period.unwrap_or_default(),
            deviations: Deviations::new(),
            wake_early: Duration::ZERO,
        }
    }

    /// The same pacer, sleeping to `early` before each deadline and spinning from there.
    pub(super) fn waking_early(mut self, early: Duration) -> Self {
        self.wake_early = early;
        self
    }

    /// What to do at `now`, the end of a period. An overrun is recorded as the period's
    /// deviation and moves the deadline to a period after `now`; a sleep must be followed by
    /// [`Pacer::woke`].
    pub(super) fn plan(&mut self, now: Instant) -> Wait {
        let Some(p) = self.wall_period else {
            return Wait::Unpaced;
        };
        if now > self.next_deadline {
            let late = now - self.next_deadline;
            self.deviations.record(late);
            self.next_deadline = now + p;
            Wait::Overrun(late)
        } else {
            Wait::Sleep(self.next_deadline - now)
        }
    }

    /// After a [`Wait::Sleep`]: records how late the period starts at `now` (unless the sleep
    /// was cut short by a stop request) and moves the deadline one period on.
    /// Unpaced, there is no deadline: nothing happens.
    pub(super) fn woke(&mut self, now: Instant, stopped: bool) {
        let Some(p) = self.wall_period else {
            return;
        };
        if !stopped {
            self.deviations
                .record(now.saturating_duration_since(self.next_deadline));
        }
        self.next_deadline += p;
    }

    /// Waits for the end of the period on `node` (which iceoryx2 needs waited on even with no
    /// time left, for its bookkeeping) until the deadline or a stop request. Returns whether
    /// the period overran its deadline.
    pub(super) fn wait(&mut self, stop: &Termination, node: &Node<ipc::Service>) -> bool {
        match self.plan(Instant::now()) {
            Wait::Unpaced => {
                stop.wait(node, Duration::ZERO);
                false
            }
            Wait::Overrun(_) => {
                stop.wait(node, Duration::ZERO);
                true
            }
            Wait::Sleep(d) => {
                self.sleep_to_deadline(
                    d,
                    |t| {
                        stop.wait(node, t);
                    },
                    || stop.requested(),
                );
                false
            }
        }
    }

    /// After [`Wait::Sleep`]`(d)`: `sleep`s to the early wake-up point (all of `d` without
    /// one), then spins on the clock to the deadline unless `stopped`, then [`Pacer::woke`].
    fn sleep_to_deadline(
        &mut self,
        d: Duration,
        mut sleep: impl FnMut(Duration),
        stopped: impl Fn() -> bool,
    ) {
        let deadline = self.next_deadline;
        let asleep = d.saturating_sub(self.wake_early);
        if !asleep.is_zero() || self.wake_early.is_zero() {
            sleep(asleep);
        }
        if !self.wake_early.is_zero() {
            while Instant::now() < deadline && !stopped() {
                std::hint::spin_loop();
            }
        }
        self.woke(Instant::now(), stopped());
    }

    /// How late the paced periods started.
    pub(super) fn deviations(&self) -> &Deviations {
        &self.deviations
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: Duration = Duration::from_millis(1);

    #[test]
    fn hardware_runs_in_real_time_whatever_the_speed() {
        assert_eq!(speed_factor(true, Speed::Max), 1.0);
        assert_eq!(speed_factor(true, Speed::Factor(60.0)), 1.0);
        assert_eq!(speed_factor(false, Speed::Factor(60.0)), 60.0);
        assert_eq!(speed_factor(false, Speed::Max), f64::INFINITY);
    }

    #[test]
    fn the_wall_period_is_the_control_period_over_the_factor() {
        let t0 = Instant::now();
        let mut p = Pacer::new(4.0, 1.0, t0);
        assert_eq!(p.plan(t0), Wait::Sleep(250 * MS));
        assert_eq!(p.plan(t0 + 100 * MS), Wait::Sleep(150 * MS));
        let mut p = Pacer::new(0.5, 2.0, t0);
        assert_eq!(p.plan(t0 + MS), Wait::Sleep(3999 * MS));
    }

    #[test]
    fn at_full_speed_nothing_waits_and_nothing_is_recorded() {
        let t0 = Instant::now();
        let mut p = Pacer::new(f64::INFINITY, 1.0, t0);
        assert_eq!(p.plan(t0 + 3600 * 1000 * MS), Wait::Unpaced);
        p.woke(t0 + 5 * MS, false);
        assert_eq!(p.plan(t0), Wait::Unpaced);
        assert_eq!(p.deviations().summary(), None);
    }

    #[test]
    fn deadlines_advance_by_one_period_from_the_last_deadline() {
        let t0 = Instant::now();
        let mut p = Pacer::new(10.0, 1.0, t0);
        // Period 1 ends at 30 ms: sleep 70 ms, wake 2 ms late.
        assert_eq!(p.plan(t0 + 30 * MS), Wait::Sleep(70 * MS));
        p.woke(t0 + 102 * MS, false);
        // Period 2's deadline is 200 ms (from the deadline, not from the late wake-up).
        assert_eq!(p.plan(t0 + 150 * MS), Wait::Sleep(50 * MS));
        p.woke(t0 + 200 * MS, false);
        let d = p.deviations().summary().unwrap();
        assert_eq!(d.periods, 2);
        assert!((d.max_ms - 2.0).abs() < 0.01, "{d:?}");
    }

    #[test]
    fn an_overrun_restarts_the_deadlines_a_period_after_it() {
        let t0 = Instant::now();
        let mut p = Pacer::new(10.0, 1.0, t0);
        // Deadline 100 ms, period ends at 250 ms: 150 ms late, next deadline 350 ms.
        assert_eq!(p.plan(t0 + 250 * MS), Wait::Overrun(150 * MS));
        assert_eq!(p.plan(t0 + 300 * MS), Wait::Sleep(50 * MS));
        let d = p.deviations().summary().unwrap();
        assert_eq!(d.periods, 1);
        assert!((d.max_ms - 150.0).abs() < 0.2, "{d:?}");
    }

    /// Waking early: the sleep ends `early` before the deadline, the period starts at the
    /// deadline, never before it, and a stop during the spin ends it at once.
    #[test]
    fn waking_early_sleeps_short_and_starts_at_the_deadline() {
        let t0 = Instant::now();
        let mut p = Pacer::new(50.0, 1.0, t0).waking_early(5 * MS);
        let Wait::Sleep(d) = p.plan(t0) else {
            panic!("a paced period with time left sleeps");
        };
        assert_eq!(d, 20 * MS);
        let mut slept = Vec::new();
        p.sleep_to_deadline(d, |t| slept.push(t), || false);
        assert!(
            Instant::now() >= t0 + 20 * MS,
            "started before its deadline"
        );
        assert_eq!(slept, [15 * MS], "the sleep ends 5 ms before the deadline");
        assert_eq!(p.deviations().summary().unwrap().periods, 1);
        // Less time left than the early margin: no sleep at all, only the spin.
        let mut p = Pacer::new(50.0, 1.0, t0).waking_early(30 * MS);
        let Wait::Sleep(d) = p.plan(t0) else { panic!() };
        let mut slept = 0;
        p.sleep_to_deadline(d, |_| slept += 1, || false);
        assert_eq!(slept, 0);
        assert!(Instant::now() >= t0 + 20 * MS);
        // A stop during the spin: it ends, and the period is not counted.
        let mut p = Pacer::new(1.0, 1.0, Instant::now()).waking_early(Duration::from_secs(2));
        let Wait::Sleep(d) = p.plan(Instant::now()) else {
            panic!()
        };
        p.sleep_to_deadline(d, |_| {}, || true);
        assert_eq!(p.deviations().summary(), None);
    }

    /// Without an early margin the whole time left is slept.
    #[test]
    fn without_waking_early_the_whole_time_is_slept() {
        let t0 = Instant::now();
        let mut p = Pacer::new(10.0, 1.0, t0);
        let mut slept = Vec::new();
        p.sleep_to_deadline(70 * MS, |t| slept.push(t), || false);
        assert_eq!(slept, [70 * MS]);
    }

    #[test]
    fn a_sleep_cut_short_by_a_stop_is_not_a_deviation() {
        let t0 = Instant::now();
        let mut p = Pacer::new(10.0, 1.0, t0);
        assert_eq!(p.plan(t0 + 10 * MS), Wait::Sleep(90 * MS));
        p.woke(t0 + 20 * MS, true);
        assert_eq!(p.deviations().summary(), None);
        assert_eq!(p.plan(t0 + 20 * MS), Wait::Sleep(180 * MS));
    }
}
