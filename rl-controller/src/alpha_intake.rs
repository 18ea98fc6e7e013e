//! α intake: every decision from the supervisor is checked here before it can touch the learner
//! (ARCHITECTURE.md, invariant 3). Rejections are counted by cause and logged, never fatal.

use std::collections::BTreeMap;

use ipc_types::validate::{AcceptedAlpha, check_decision};
use ipc_types::{AlphaCheck, AlphaDecision, AlphaError};
use serde::{Deserialize, Serialize};

/// Checks incoming decisions and remembers which window was applied last. Plain data, so it is
/// part of the controller's checkpoint.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AlphaIntake {
    min: f64,
    max: f64,
    last_applied_window: Option<u64>,
    accepted: u64,
    rejected: BTreeMap<String, u64>,
}

/// A short, stable name per rejection cause, used as a counter key and a log field.
pub fn cause_name(err: &AlphaError) -> &'static str {
    match err {
        AlphaError::WrongSchema(_) => "wrong_schema",
        AlphaError::UnknownTool(_) => "unknown_tool",
        AlphaError::NonFinite(_) => "non_finite",
        AlphaError::OutOfBounds { .. } => "out_of_bounds",
        AlphaError::ToolMismatch { .. } => "tool_mismatch",
        AlphaError::StaleWindow { .. } => "stale_window",
    }
}

impl AlphaIntake {
    /// An intake accepting α in `[min, max]`, with nothing applied yet.
    pub fn new(min: f64, max: f64) -> Self {
        Self {
            min,
            max,
            last_applied_window: None,
            accepted: 0,
            rejected: BTreeMap::new(),
        }
    }

    /// Checks `decision`; on success the window counts as applied, so a repeat is stale.
    pub fn offer(&mut self, decision: &AlphaDecision) -> Result<AcceptedAlpha, AlphaError> {
        let check = AlphaCheck {
            min: self.min,
            max: self.max,
            last_applied_window: self.last_applied_window,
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
    use ipc_types::AlphaTool;

    #[test]
    fn counts_each_rejection_cause_and_keeps_going() {
        let mut intake = AlphaIntake::new(0.01, 1.0);
        let ok = AlphaDecision::new(AlphaTool::Increase, 0.5, 0, 10.0);
        assert!(intake.offer(&ok).is_ok());
        assert!(matches!(
            intake.offer(&ok),
            Err(AlphaError::StaleWindow { .. })
        ));
        let nan = AlphaDecision::new(AlphaTool::Increase, f64::NAN, 1, 10.0);
        assert!(intake.offer(&nan).is_err());
        let mismatch = AlphaDecision::new(AlphaTool::Decrease, 0.5, 1, 10.0);
        assert!(intake.offer(&mismatch).is_err());
        let next = AlphaDecision::new(AlphaTool::Reset, 0.2, 1, 20.0);
        assert_eq!(intake.offer(&next).map(|a| a.alpha), Ok(Some(0.2)));
        assert_eq!(intake.accepted(), 2);
        assert_eq!(intake.rejected_total(), 3);
        assert_eq!(intake.rejected("stale_window"), 1);
        assert_eq!(intake.rejected("non_finite"), 1);
        assert_eq!(intake.rejected("tool_mismatch"), 1);
        assert_eq!(intake.last_applied_window(), Some(1));
    }
}
