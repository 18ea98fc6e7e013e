//! The summary window: episode summaries collected over a span of mission time, deduplicated by
//! sequence number, and closed into the statistics the prompt needs.
//!
//! Window `k` covers mission time `[k·W, (k+1)·W)` where `W` is the window length; a summary
//! belongs to the window of its `mission_time_end_s`. A window closes when a summary of a later
//! window arrives (or [`WindowCollector::advance_to`] passes its end). Closing it yields its
//! [`WindowStats`]; windows in between that saw no summary close as empty.

use ipc_types::validate::{SchemaError, check_summary};
use ipc_types::{EpisodeSummary, Lever};

/// The levers beyond α as the newest summary of a window reports them (NaN before any
/// summary; no target cost rate where the learner has none).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CurrentLevers {
    /// `sac-lagrangian`'s target cost rate.
    pub cost_target: Option<f64>,
    /// The reward's utilisation weight.
    pub utilisation_weight: f64,
    /// The reward's safety weight.
    pub safety_weight: f64,
}

impl CurrentLevers {
    /// Before any summary.
    pub const UNKNOWN: Self = Self {
        cost_target: None,
        utilisation_weight: f64::NAN,
        safety_weight: f64::NAN,
    };

    /// Every lever at its default (the paper's sample window, tests).
    pub const DEFAULTS: Self = Self {
        cost_target: Some(Lever::CostTarget.default_value()),
        utilisation_weight: Lever::UtilisationWeight.default_value(),
        safety_weight: Lever::SafetyWeight.default_value(),
    };

    /// As one summary reports them.
    pub fn of(s: &EpisodeSummary) -> Self {
        Self {
            cost_target: s.lever_value(Lever::CostTarget),
            utilisation_weight: s.utilisation_weight,
            safety_weight: s.safety_weight,
        }
    }
}

/// The aggregated metrics of one window, as the paper's user prompt shows them.
#[derive(Debug, Clone, PartialEq)]
pub struct WindowStats {
    /// Window index (0-based).
    pub window_id: u64,
    /// Mission time at which the window closed, s.
    pub end_s: f64,
    /// Episodes ("scenarios" in the paper's prompt) in the window.
    pub episodes: u32,
    /// Mean episode duration, steps.
    pub avg_duration_steps: f64,
    /// Mean of the episodes' average thermal gradients, °C per step.
    pub avg_gradient: f64,
    /// Mean of the episodes' danger-zone percentages, %.
    pub avg_danger_pct: f64,
    /// α reported by the newest summary of the window.
    pub current_alpha: f64,
    /// The other levers as the newest summary reports them.
    pub current_levers: CurrentLevers,
    /// Thermal limit reported by the newest summary, °C.
    pub limit_c: f64,
}

impl WindowStats {
    /// Whether no episode ended in the window.
    pub fn is_empty(&self) -> bool {
        self.episodes == 0
    }

    /// The value in force of `lever` as the controller last reported it (None: unknown, or a
    /// target cost rate the learner does not have).
    pub fn current(&self, lever: Lever) -> Option<f64> {
        let l = &self.current_levers;
        match lever {
            Lever::Alpha => Some(self.current_alpha),
            Lever::CostTarget => l.cost_target,
            Lever::UtilisationWeight => Some(l.utilisation_weight),
            Lever::SafetyWeight => Some(l.safety_weight),
        }
        .filter(|v| v.is_finite())
    }

    /// The paper's user-prompt sample ("Window #4": 5 episodes of 5.6 steps, α 0.56, 60 °C),
    /// the window the prompt snapshots and the model tests are written against.
    pub fn paper_window_4() -> Self {
        Self {
            window_id: 3,
            end_s: 4.0 * 3600.0,
            episodes: 5,
            avg_duration_steps: 5.6,
            avg_gradient: 0.1553,
            avg_danger_pct: 0.7,
            current_alpha: 0.56,
            current_levers: CurrentLevers::DEFAULTS,
            limit_c: 60.0,
        }
    }
}

/// What happened to one offered summary.
#[derive(Debug, Clone, PartialEq)]
pub enum Offer {
    /// Added to the current window.
    Added,
    /// Added to a new window; the windows before it closed (oldest first).
    Closed(Vec<WindowStats>),
    /// Already seen (same or older sequence number), dropped.
    Duplicate,
    /// A summary older than the current window, dropped.
    Late,
    /// Wrong schema version, dropped.
    WrongSchema(SchemaError),
}

/// Collects summaries into windows of `window_s` seconds of mission time.
#[derive(Debug, Clone)]
pub struct WindowCollector {
    window_s: f64,
    current: u64,
    summaries: Vec<EpisodeSummary>,
    last_seq: Option<u64>,
    last_alpha: f64,
    last_levers: CurrentLevers,
    last_limit_c: f64,
    /// Summaries dropped as duplicates.
    pub duplicates: u64,
    /// Summaries dropped for their schema version.
    pub wrong_schema: u64,
    /// Summaries dropped for arriving after their window closed.
    pub late: u64,
}

/// At most this many empty windows are reported at once after a gap (the rest are skipped).
pub const MAX_EMPTY_WINDOWS_REPORTED: u64 = 16;

impl WindowCollector {
    /// A collector for windows of `window_s` seconds (must be positive and finite).
    pub fn new(window_s: f64) -> Self {
        Self {
            window_s,
            current: 0,
            summaries: Vec::new(),
            last_seq: None,
            last_alpha: f64::NAN,
            last_levers: CurrentLevers::UNKNOWN,
            last_limit_c: f64::NAN,
            duplicates: 0,
            wrong_schema: 0,
            late: 0,
        }
    }

    /// The window a mission time falls in.
    pub fn window_of(&self, mission_time_s: f64) -> u64 {
        // Negative or NaN times belong to window 0; the cast saturates for huge values.
        (mission_time_s / self.window_s).floor().max(0.0) as u64
    }

    /// The index of the window being filled.
    pub fn current_window(&self) -> u64 {
        self.current
    }

    /// Summaries in the current window.
    pub fn pending(&self) -> usize {
        self.summaries.len()
    }

    /// Offers one summary.
    pub fn offer(&mut self, s: EpisodeSummary) -> Offer {
        if let Err(e) = check_summary(&s) {
            self.wrong_schema += 1;
            return Offer::WrongSchema(e);
        }
        if self.last_seq.is_some_and(|last| s.seq <= last) {
            self.duplicates += 1;
            return Offer::Duplicate;
        }
        let w = self.window_of(s.mission_time_end_s);
        if w < self.current {
            self.late += 1;
            self.last_seq = Some(s.seq);
            return Offer::Late;
        }
        self.last_seq = Some(s.seq);
        let closed = self.close_before(w);
        self.last_alpha = s.alpha;
        self.last_levers = CurrentLevers::of(&s);
        self.last_limit_c = s.limit_c;
        self.summaries.push(s);
        if closed.is_empty() {
            Offer::Added
        } else {
            Offer::Closed(closed)
        }
    }

    /// Closes every window that ends at or before `mission_time_s` (for when time passes with
    /// no episode ending, e.g. one long episode).
    pub fn advance_to(&mut self, mission_time_s: f64) -> Vec<WindowStats> {
        let w = self.window_of(mission_time_s);
        self.close_before(w)
    }

    /// Closes windows `current..w` and makes `w` current.
    fn close_before(&mut self, w: u64) -> Vec<WindowStats> {
        let mut closed = Vec::new();
        if w <= self.current {
            return closed;
        }
        closed.push(self.stats(self.current));
        self.summaries.clear();
        let first_empty = self.current + 1;
        let last_reported = w.min(first_empty + MAX_EMPTY_WINDOWS_REPORTED);
        for id in first_empty..last_reported {
            closed.push(self.stats(id));
        }
        self.current = w;
        closed
    }

    fn stats(&self, window_id: u64) -> WindowStats {
        let n = self.summaries.len();
        let mean = |f: fn(&EpisodeSummary) -> f64| {
            if n == 0 {
                0.0
            } else {
                self.summaries.iter().map(f).sum::<f64>() / n as f64
            }
        };
        WindowStats {
            window_id,
            end_s: (window_id + 1) as f64 * self.window_s,
            episodes: u32::try_from(n).unwrap_or(u32::MAX),
            avg_duration_steps: mean(|s| f64::from(s.iterations)),
            avg_gradient: mean(|s| s.avg_gradient_c_per_step),
            avg_danger_pct: mean(|s| s.danger_zone_pct),
            current_alpha: self.last_alpha,
            current_levers: self.last_levers,
            limit_c: self.last_limit_c,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn summary(seq: u64, end_s: f64, iterations: u32, danger: f64) -> EpisodeSummary {
        let mut s = EpisodeSummary::empty(seq);
        s.mission_time_end_s = end_s;
        s.iterations = iterations;
        s.danger_zone_pct = danger;
        s.avg_gradient_c_per_step = 0.1;
        s.alpha = 0.3;
        s.limit_c = 60.0;
        s
    }

    #[test]
    fn closes_a_window_with_its_means() {
        let mut c = WindowCollector::new(60.0);
        assert_eq!(c.offer(summary(0, 10.0, 4, 0.0)), Offer::Added);
        assert_eq!(c.offer(summary(1, 50.0, 8, 10.0)), Offer::Added);
        let Offer::Closed(closed) = c.offer(summary(2, 61.0, 5, 0.0)) else {
            panic!("window 0 should close");
        };
        assert_eq!(closed.len(), 1);
        let w = &closed[0];
        assert_eq!((w.window_id, w.episodes), (0, 2));
        assert_eq!(w.avg_duration_steps, 6.0);
        assert_eq!(w.avg_danger_pct, 5.0);
        assert_eq!(w.end_s, 60.0);
        assert_eq!(c.current_window(), 1);
        assert_eq!(c.pending(), 1);
    }

    #[test]
    fn a_window_reports_the_levers_its_newest_summary_carries() {
        let mut c = WindowCollector::new(60.0);
        let mut a = summary(0, 10.0, 4, 0.0);
        (a.utilisation_weight, a.safety_weight) = (1.0, 0.2);
        let mut b = summary(1, 20.0, 4, 0.0);
        (b.utilisation_weight, b.safety_weight, b.cost_target) = (0.5, 0.6, 0.02);
        assert_eq!(c.offer(a), Offer::Added);
        assert_eq!(c.offer(b), Offer::Added);
        let w = c.advance_to(60.0).remove(0);
        assert_eq!(w.current(Lever::SafetyWeight), Some(0.6));
        assert_eq!(w.current(Lever::UtilisationWeight), Some(0.5));
        assert_eq!(w.current(Lever::Alpha), Some(0.3));
        assert_eq!(
            w.current(Lever::CostTarget),
            None,
            "a learner without a target cost rate does not flag one"
        );
        b.seq = 2;
        b.mission_time_end_s = 70.0;
        b.flags |= EpisodeSummary::FLAG_COST_TARGET;
        assert_eq!(c.offer(b), Offer::Added);
        let w = c.advance_to(120.0).remove(0);
        assert_eq!(w.current(Lever::CostTarget), Some(0.02));
        assert_eq!(
            WindowCollector::new(60.0).advance_to(60.0)[0].current(Lever::SafetyWeight),
            None,
            "nothing is known before the first summary"
        );
    }

    #[test]
    fn duplicates_and_wrong_schema_are_dropped_and_counted() {
        let mut c = WindowCollector::new(60.0);
        assert_eq!(c.offer(summary(5, 10.0, 4, 0.0)), Offer::Added);
        assert_eq!(c.offer(summary(5, 10.0, 4, 0.0)), Offer::Duplicate);
        assert_eq!(c.offer(summary(3, 10.0, 4, 0.0)), Offer::Duplicate);
        let mut bad = summary(6, 10.0, 4, 0.0);
        bad.schema_version = 99;
        assert!(matches!(c.offer(bad), Offer::WrongSchema(_)));
        assert_eq!((c.duplicates, c.wrong_schema, c.pending()), (2, 1, 1));
    }

    #[test]
    fn a_gap_closes_empty_windows_too() {
        let mut c = WindowCollector::new(10.0);
        c.offer(summary(0, 1.0, 3, 0.0));
        let Offer::Closed(closed) = c.offer(summary(1, 35.0, 3, 0.0)) else {
            panic!("windows should close");
        };
        let ids: Vec<_> = closed.iter().map(|w| (w.window_id, w.is_empty())).collect();
        assert_eq!(ids, vec![(0, false), (1, true), (2, true)]);
    }

    #[test]
    fn advancing_time_closes_without_a_summary() {
        let mut c = WindowCollector::new(10.0);
        c.offer(summary(0, 1.0, 3, 0.0));
        assert!(c.advance_to(9.9).is_empty());
        let closed = c.advance_to(10.0);
        assert_eq!(closed.len(), 1);
        assert_eq!(closed[0].episodes, 1);
        // A summary for a closed window is late, not silently merged.
        assert_eq!(c.offer(summary(1, 5.0, 3, 0.0)), Offer::Late);
    }
}
