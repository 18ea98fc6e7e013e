//! Which windows get a decision, and when: the supervisor's bookkeeping without any I/O, so
//! every rule is unit-tested.
//!
//! Rules, in the order they are applied to a window as it closes:
//!
//! 1. **Recovered, decided once.** After a (re)start, the summary history (1024 samples) replays
//!    past episodes, so windows that closed before this process started close again here.
//!    A window for which a decision (for it or a later window) is already on `<prefix>/alpha`
//!    (its history of 8 holds the decisions of any other live publisher) is *past*: counted,
//!    never decided again. A window that ended before the mission time first seen at start-up
//!    (from the controller's telemetry or heartbeat, read before any summary) is decided if it
//!    ended at most the *freshness bound* before it (default half a window: a decision that
//!    late still lands in the next window, and a supervisor killed while inferring would
//!    otherwise leave a whole window, with 90-minute windows an orbit, unsupervised); an older
//!    one is *lost*: counted and logged, not decided, its answer would be about the past. A
//!    decision of the dead incarnation is not on the service any more (its publisher died with
//!    it), so a window it had decided within the bound may be decided again: the controller
//!    refuses the repeat (`already_accepted`). The window that is open at start-up is
//!    recovered from the history and decided normally.
//! 2. **Empty → keep.** A window without episodes makes no model call; it is logged as keep.
//! 3. **No pile-up.** One inference at a time. A window that closes while the worker is busy
//!    waits; if another closes before the worker is free, only the newest waits and the older one
//!    is counted as skipped.

use ipc_types::EpisodeSummary;

use crate::window::{Offer, WindowCollector, WindowStats};

/// What happened to one closed window.
#[derive(Debug, Clone, PartialEq)]
pub enum Closed {
    /// No episodes: no model call, keep.
    Empty(u64),
    /// Already decided (rule 1).
    Past(u64),
    /// Closed longer than the freshness bound before this process started (rule 1).
    Lost(u64),
    /// Waiting for the worker.
    Queued(u64),
    /// Replaced in the queue by a newer window (rule 3).
    Skipped(u64),
}

/// Counters of the bookkeeping.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ScheduleCounts {
    /// Empty windows.
    pub empty: u64,
    /// Windows not decided because a decision for them (or a later one) was already seen.
    pub past: u64,
    /// Windows not decided because they closed longer than the freshness bound before start-up.
    pub lost: u64,
    /// Windows skipped because a newer one closed while the worker was busy.
    pub skipped_busy: u64,
}

/// Windows in, jobs out.
#[derive(Debug, Clone)]
pub struct Schedule {
    collector: WindowCollector,
    /// Mission time first seen from the controller before settling, s.
    start_s: Option<f64>,
    settled: bool,
    /// Newest window with a decision on the α service.
    decided: Option<u64>,
    /// How long before start-up a window may have closed and still be decided, s.
    recover_s: f64,
    /// Newest mission time seen, s.
    now_s: f64,
    queued: Option<WindowStats>,
    /// Counters.
    pub counts: ScheduleCounts,
}

impl Schedule {
    /// Windows of `window_s` seconds of mission time; a window that closed up to half a window
    /// before start-up is still decided (see [`Schedule::with_freshness`]).
    pub fn new(window_s: f64) -> Self {
        Self {
            collector: WindowCollector::new(window_s),
            start_s: None,
            settled: false,
            decided: None,
            recover_s: window_s / 2.0,
            now_s: 0.0,
            queued: None,
            counts: ScheduleCounts::default(),
        }
    }

    /// The freshness bound: a window that closed up to `recover_s` seconds of mission time
    /// before start-up is decided, an older one is lost (rule 1).
    pub fn with_freshness(mut self, recover_s: f64) -> Self {
        self.recover_s = recover_s;
        self
    }

    /// The window collector (for its drop counters).
    pub fn collector(&self) -> &WindowCollector {
        &self.collector
    }

    /// Newest mission time seen, s.
    pub fn now_s(&self) -> f64 {
        self.now_s
    }

    /// Mission time of the start-up, if the controller's clock was seen before settling.
    pub fn start_s(&self) -> Option<f64> {
        self.start_s
    }

    /// Whether start-up is over (summaries are taken from then on).
    pub fn settled(&self) -> bool {
        self.settled
    }

    /// Ends start-up: the start time is fixed from now on.
    pub fn settle(&mut self) {
        self.settled = true;
    }

    /// The controller's mission time (telemetry, heartbeat). Before settling, the first one is
    /// the start time.
    pub fn observe_time(&mut self, mission_time_s: f64) {
        if !mission_time_s.is_finite() {
            return;
        }
        if !self.settled && self.start_s.is_none() {
            self.start_s = Some(mission_time_s);
        }
        self.now_s = self.now_s.max(mission_time_s);
    }

    /// A decision seen on the α service (ours or another publisher's).
    pub fn observe_decision(&mut self, window_id: u64) {
        self.decided = Some(self.decided.map_or(window_id, |d| d.max(window_id)));
    }

    /// Offers a summary; returns the collector's verdict and what happened to closed windows.
    pub fn offer(&mut self, s: EpisodeSummary) -> (Offer, Vec<Closed>) {
        let offer = self.collector.offer(s);
        let closed = match &offer {
            Offer::Closed(windows) => windows.clone(),
            _ => Vec::new(),
        };
        if matches!(offer, Offer::Added | Offer::Closed(_)) && s.mission_time_end_s.is_finite() {
            self.now_s = self.now_s.max(s.mission_time_end_s);
        }
        let events = self.close(closed);
        (offer, events)
    }

    /// Closes the windows that mission time has passed, with or without a new summary.
    pub fn tick(&mut self) -> Vec<Closed> {
        let closed = self.collector.advance_to(self.now_s);
        self.close(closed)
    }

    /// The window waiting for the worker, taken.
    pub fn take_queued(&mut self) -> Option<WindowStats> {
        self.queued.take()
    }

    fn is_past(&self, w: &WindowStats) -> bool {
        self.decided.is_some_and(|d| w.window_id <= d)
    }

    fn is_lost(&self, w: &WindowStats) -> bool {
        self.start_s
            .is_some_and(|t0| w.end_s <= t0 && t0 - w.end_s > self.recover_s)
    }

    fn close(&mut self, windows: Vec<WindowStats>) -> Vec<Closed> {
        let mut out = Vec::new();
        for w in windows {
            let id = w.window_id;
            if self.is_past(&w) {
                self.counts.past += 1;
                out.push(Closed::Past(id));
            } else if self.is_lost(&w) {
                self.counts.lost += 1;
                out.push(Closed::Lost(id));
            } else if w.is_empty() {
                self.counts.empty += 1;
                out.push(Closed::Empty(id));
            } else {
                if let Some(old) = self.queued.replace(w) {
                    self.counts.skipped_busy += 1;
                    out.push(Closed::Skipped(old.window_id));
                }
                out.push(Closed::Queued(id));
            }
        }
        out
    }
}

/// Whether a decision is late: the inference outlasted its window, by mission time (mission
/// time passed since it was asked) or by wall time (for runs where mission time stands still).
pub fn is_late(asked_at_s: f64, now_s: f64, latency_s: f64, window_s: f64) -> bool {
    now_s - asked_at_s > window_s || latency_s > window_s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn summary(seq: u64, end_s: f64) -> EpisodeSummary {
        let mut s = EpisodeSummary::empty(seq);
        s.mission_time_end_s = end_s;
        s.iterations = 5;
        s.alpha = 0.3;
        s.limit_c = 60.0;
        s
    }

    #[test]
    fn a_window_closes_on_mission_time_without_a_new_summary() {
        let mut s = Schedule::new(10.0);
        s.settle();
        s.offer(summary(0, 3.0));
        s.observe_time(9.0);
        assert!(s.tick().is_empty());
        s.observe_time(10.5);
        assert_eq!(s.tick(), vec![Closed::Queued(0)]);
        assert_eq!(s.take_queued().unwrap().episodes, 1);
    }

    #[test]
    fn an_empty_window_is_keep_without_a_job() {
        let mut s = Schedule::new(10.0);
        s.settle();
        s.observe_time(10.0);
        assert_eq!(s.tick(), vec![Closed::Empty(0)]);
        assert!(s.take_queued().is_none());
        assert_eq!(s.counts.empty, 1);
    }

    #[test]
    fn after_a_restart_a_recent_window_is_decided_and_an_older_one_is_lost() {
        // The controller's clock says 25 s at start-up; windows of 10 s, freshness half a
        // window: window 1 (closed at 20 s) is recent, window 0 (closed at 10 s) is lost.
        let mut s = Schedule::new(10.0);
        s.observe_time(25.0);
        s.settle();
        // History replays episodes of windows 0, 1 and the open window 2.
        let mut events = Vec::new();
        for (seq, t) in [(0, 2.0), (1, 8.0), (2, 12.0), (3, 21.0), (4, 24.0)] {
            events.extend(s.offer(summary(seq, t)).1);
        }
        assert_eq!(events, vec![Closed::Lost(0), Closed::Queued(1)]);
        assert_eq!(s.take_queued().unwrap().episodes, 1);
        // Window 2 is decided when it closes, with both of its recovered episodes.
        s.observe_time(30.0);
        assert_eq!(s.tick(), vec![Closed::Queued(2)]);
        assert_eq!(s.take_queued().unwrap().episodes, 2);
        assert_eq!((s.counts.lost, s.counts.past), (1, 0));
        // A tighter bound loses window 1 too.
        let mut tight = Schedule::new(10.0).with_freshness(4.0);
        tight.observe_time(25.0);
        tight.settle();
        let mut events = Vec::new();
        for (seq, t) in [(2, 12.0), (3, 21.0)] {
            events.extend(tight.offer(summary(seq, t)).1);
        }
        assert_eq!(events, vec![Closed::Lost(0), Closed::Lost(1)]);
    }

    #[test]
    fn a_window_already_on_the_alpha_service_is_not_decided_again() {
        let mut s = Schedule::new(10.0);
        s.settle();
        s.observe_decision(1);
        s.offer(summary(0, 2.0));
        s.offer(summary(1, 12.0));
        let (_, events) = s.offer(summary(2, 22.0));
        assert_eq!(events, vec![Closed::Past(1)]);
        let (_, events) = s.offer(summary(3, 32.0));
        assert_eq!(events, vec![Closed::Queued(2)]);
    }

    #[test]
    fn the_start_time_is_fixed_at_settling() {
        let mut s = Schedule::new(10.0);
        s.settle();
        s.observe_time(55.0);
        assert_eq!(s.start_s(), None);
    }

    #[test]
    fn windows_closing_while_busy_keep_only_the_newest() {
        let mut s = Schedule::new(10.0);
        s.settle();
        for (seq, t) in [(0, 1.0), (1, 11.0), (2, 21.0), (3, 31.0)] {
            s.offer(summary(seq, t));
        }
        // Windows 0, 1, 2 closed with nobody taking them: only 2 waits.
        assert_eq!(s.take_queued().unwrap().window_id, 2);
        assert_eq!(s.counts.skipped_busy, 2);
    }

    #[test]
    fn lateness_by_mission_time_or_wall_time() {
        assert!(!is_late(60.0, 100.0, 1.0, 60.0));
        assert!(is_late(60.0, 121.0, 1.0, 60.0));
        assert!(is_late(60.0, 60.0, 61.0, 60.0));
    }
}
