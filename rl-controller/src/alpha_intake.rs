//! α intake: every decision from the supervisor is checked here before it can touch the learner
//! (ARCHITECTURE.md, invariant 3). Rejections are counted by cause and logged, never fatal.

use std::collections::BTreeMap;

use ipc_types::validate::{AcceptedAlpha, check_decision};
use ipc_types::{AlphaCheck, AlphaDecision, AlphaError};

/// Checks incoming decisions and remembers which window was applied last.
#[derive(Debug, Clone)]
pub struct AlphaIntake {
    check: AlphaCheck,
    accepted: u64,
    rejected: BTreeMap<&'static str, u64>,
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
            check: AlphaCheck {
                min,
                max,
                last_applied_window: None,
            },
            accepted: 0,
            rejected: BTreeMap::new(),
        }
    }

    /// Continues after a restart: windows up to `last_applied` count as applied.
    pub fn resume(&mut self, last_applied: Option<u64>) {
        self.check.last_applied_window = last_applied;
    }

    /// Checks `decision`; on success the window counts as applied, so a repeat is stale.
    pub fn offer(&mut self, decision: &AlphaDecision) -> Result<AcceptedAlpha, AlphaError> {
        match check_decision(decision, &self.check) {
            Ok(accepted) => {
                self.check.last_applied_window = Some(accepted.window);
                self.accepted += 1;
                Ok(accepted)
            }
            Err(err) => {
                *self.rejected.entry(cause_name(&err)).or_insert(0) += 1;
                Err(err)
            }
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
        self.check.last_applied_window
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
