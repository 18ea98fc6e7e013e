//! Decision intake: every decision from the supervisor, whichever lever it moves, is checked
//! here before it can touch the learner (ARCHITECTURE.md, invariant 3). Rejections are counted
//! by cause and logged, never fatal.

use std::collections::BTreeMap;

use ipc_types::validate::{AcceptedDecision, check_decision};
use ipc_types::{DecisionCheck, DecisionError, LeverDecision, LeverSet};
use serde::{Deserialize, Serialize};

/// Checks incoming decisions and remembers which window was applied last. Plain data, so it is
/// part of the controller's checkpoint.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AlphaIntake {
    min: f64,
    max: f64,
    window_s: Option<f64>,
    last_applied_window: Option<u64>,
    accepted: u64,
    #[serde(deserialize_with = "crate::checkpoint::borrowed::string_map")]
    rejected: BTreeMap<String, u64>,
}

/// A short, stable name per rejection cause, used as a counter key and a log field.
pub fn cause_name(err: &DecisionError) -> &'static str {
    match err {
        DecisionError::WrongSchema(_) => "wrong_schema",
        DecisionError::UnknownTool(_) => "unknown_tool",
        DecisionError::LeverUnavailable { .. } => "lever_unavailable",
        DecisionError::NonFinite(..) => "non_finite",
        DecisionError::OutOfBounds { .. } => "out_of_bounds",
        DecisionError::ToolMismatch { .. } => "tool_mismatch",
        DecisionError::FutureWindow { .. } => "future_window",
        DecisionError::AskedInFuture { .. } => "asked_in_future",
        DecisionError::AlreadyAccepted { .. } => "already_accepted",
        DecisionError::StaleWindow { .. } => "stale_window",
    }
}

impl AlphaIntake {
    /// An intake accepting α in `[min, max]`, with nothing applied yet. With the supervisor's
    /// window (`window_s`, s of mission time) known, window ids are bounded by mission time.
    pub fn new(min: f64, max: f64, window_s: Option<f64>) -> Self {
        Self {
            min,
            max,
            window_s,
            last_applied_window: None,
            accepted: 0,
            rejected: BTreeMap::new(),
        }
    }

    /// Checks `decision` at the receiver's mission time `now_s`, with the supervisor allowed
    /// to move `levers`; on success the window counts as accepted, so a repeat is refused. A
    /// refused decision changes nothing but the counts.
    pub fn offer(
        &mut self,
        decision: &LeverDecision,
        now_s: f64,
        levers: LeverSet,
    ) -> Result<AcceptedDecision, DecisionError> {
        let check = DecisionCheck {
            min: self.min,
            max: self.max,
            levers,
            last_applied_window: self.last_applied_window,
            now_s,
            window_s: self.window_s,
        };
        match check_decision(decision, &check) {
            Ok(accepted) => {
                self.last_applied_window = Some(accepted.window);
                self.accepted += 1;
                Ok(accepted)
            }
            Err(err) => {
                self.count_rejection(cause_name(&err), 1);
                Err(err)
            }
        }
    }

    /// Counts `n` rejections for `cause` that were refused before they reached
    /// [`AlphaIntake::offer`] (samples of another schema version, dropped on receipt).
    pub fn count_rejection(&mut self, cause: &str, n: u64) {
        if n > 0 {
            *self.rejected.entry(cause.to_owned()).or_insert(0) += n;
        }
    }

    /// Decisions accepted so far.
    pub fn accepted(&self) -> u64 {
        self.accepted
    }

    /// Decisions rejected so far, all causes.
    pub fn rejected_total(&self) -> u64 {
        self.rejected.values().sum()
    }

    /// Decisions rejected for one cause (see [`cause_name`]).
    pub fn rejected(&self, cause: &str) -> u64 {
        self.rejected.get(cause).copied().unwrap_or(0)
    }

    /// The last window applied.
    pub fn last_applied_window(&self) -> Option<u64> {
        self.last_applied_window
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ipc_types::LeverTool;

    #[test]
    fn counts_each_rejection_cause_and_keeps_going() {
        let mut intake = AlphaIntake::new(0.01, 1.0, None);
        let ok = LeverDecision::new(LeverTool::Increase, 0.5, 0, 10.0);
        assert!(intake.offer(&ok, 10.0, LeverSet::ALL).is_ok());
        assert!(matches!(
            intake.offer(&ok, 10.0, LeverSet::ALL),
            Err(DecisionError::AlreadyAccepted { .. })
        ));
        let nan = LeverDecision::new(LeverTool::Increase, f64::NAN, 1, 10.0);
        assert!(intake.offer(&nan, 10.0, LeverSet::ALL).is_err());
        let mismatch = LeverDecision::new(LeverTool::Decrease, 0.5, 1, 10.0);
        assert!(intake.offer(&mismatch, 10.0, LeverSet::ALL).is_err());
        let next = LeverDecision::new(LeverTool::Reset, 0.2, 1, 20.0);
        assert_eq!(
            intake.offer(&next, 20.0, LeverSet::ALL).map(|a| a.value),
            Ok(Some(0.2))
        );
        assert_eq!(intake.accepted(), 2);
        assert_eq!(intake.rejected_total(), 3);
        assert_eq!(intake.rejected("already_accepted"), 1);
        assert_eq!(intake.rejected("non_finite"), 1);
        assert_eq!(intake.rejected("tool_mismatch"), 1);
        assert_eq!(intake.last_applied_window(), Some(1));
    }

    #[test]
    fn a_lever_the_controller_keeps_closed_is_counted_and_locks_nothing_out() {
        let mut intake = AlphaIntake::new(0.01, 1.0, None);
        let cost = LeverDecision::new(LeverTool::RaiseCostTarget, 0.02, 0, 10.0);
        assert!(matches!(
            intake.offer(&cost, 10.0, LeverSet::ALPHA),
            Err(DecisionError::LeverUnavailable { .. })
        ));
        assert_eq!(intake.rejected("lever_unavailable"), 1);
        assert_eq!(intake.last_applied_window(), None);
        let weight = LeverDecision::new(LeverTool::LowerSafetyWeight, 0.1, 0, 10.0);
        assert_eq!(
            intake
                .offer(
                    &weight,
                    10.0,
                    LeverSet::of([ipc_types::Lever::SafetyWeight])
                )
                .map(|a| a.value),
            Ok(Some(0.1))
        );
    }

    #[test]
    fn a_decision_from_the_future_is_refused_and_locks_nothing_out() {
        // 15-minute windows; the controller is at mission time 1000 s (window 1 open).
        let mut intake = AlphaIntake::new(0.01, 1.0, Some(900.0));
        let rogue = LeverDecision::new(LeverTool::Increase, 0.5, 1_000_000_000, 1000.0);
        assert!(matches!(
            intake.offer(&rogue, 1000.0, LeverSet::ALL),
            Err(DecisionError::FutureWindow { .. })
        ));
        let early = LeverDecision::new(LeverTool::Increase, 0.5, 0, 1e9);
        assert!(matches!(
            intake.offer(&early, 1000.0, LeverSet::ALL),
            Err(DecisionError::AskedInFuture { .. })
        ));
        assert_eq!(
            intake.last_applied_window(),
            None,
            "a refusal changes no state"
        );
        // The real decision for window 0 is still taken.
        let real = LeverDecision::new(LeverTool::Increase, 0.5, 0, 905.0);
        assert_eq!(
            intake.offer(&real, 1000.0, LeverSet::ALL).map(|a| a.window),
            Ok(0)
        );
        assert_eq!(intake.rejected("future_window"), 1);
        assert_eq!(intake.rejected("asked_in_future"), 1);
    }
}
