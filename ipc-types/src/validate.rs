//! The checks a receiver applies before trusting a message (ARCHITECTURE.md, invariant 3: the
//! controller validates every α on its own; the LLM is advisory).

use crate::decision::{Lever, ToolAction};
use crate::{EpisodeSummary, LeverDecision, LeverTool, SCHEMA_VERSION};

/// A message with a schema version this build does not speak.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error(
    "message schema version {found}, expected {expected}: sender and receiver come from different ASTREA versions"
)]
pub struct SchemaError {
    /// Version in the message.
    pub found: u32,
    /// Version of this build.
    pub expected: u32,
}

/// Checks the schema version of a message header.
pub fn check_schema(found: u32) -> Result<(), SchemaError> {
    if found == SCHEMA_VERSION {
        Ok(())
    } else {
        Err(SchemaError {
            found,
            expected: SCHEMA_VERSION,
        })
    }
}

/// Checks an episode summary's schema version.
pub fn check_summary(summary: &EpisodeSummary) -> Result<(), SchemaError> {
    check_schema(summary.schema_version)
}

/// Why a decision was refused. One variant per cause, so each can be counted and tested.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum DecisionError {
    /// Wrong schema version.
    #[error(transparent)]
    WrongSchema(#[from] SchemaError),
    /// The tool code is not one of the tools.
    #[error("unknown tool code {0}")]
    UnknownTool(u32),
    /// The tool's lever is not one this controller lets a supervisor move (the target cost
    /// rate without `sac-lagrangian`, or a lever the controller was not told to open).
    #[error("tool {tool} moves {lever}, which this controller does not let a supervisor move")]
    LeverUnavailable {
        /// The tool called.
        tool: LeverTool,
        /// Its lever.
        lever: Lever,
    },
    /// The value is NaN or infinite.
    #[error("the value of {0} is not a finite number ({1})")]
    NonFinite(Lever, f64),
    /// The value is outside the controller's configured bounds for its lever.
    #[error("{lever} {value} is outside the controller's bounds [{min}, {max}]")]
    OutOfBounds {
        /// The lever.
        lever: Lever,
        /// Received value.
        value: f64,
        /// Lower bound.
        min: f64,
        /// Upper bound.
        max: f64,
    },
    /// The value is outside the range of the tool that was called.
    #[error("value {value} is outside the range [{min}, {max}] of tool {tool}")]
    ToolMismatch {
        /// The tool called.
        tool: LeverTool,
        /// Received value.
        value: f64,
        /// Lower end of the tool's range.
        min: f64,
        /// Upper end of the tool's range.
        max: f64,
    },
    /// A decision for a window that cannot have closed yet: later than the window open at the
    /// receiver's mission time.
    #[error(
        "decision for window {window} is from the future: at mission time {now_s} s the open window is {open}"
    )]
    FutureWindow {
        /// Window of the decision.
        window: u64,
        /// The window open at the receiver's mission time.
        open: u64,
        /// The receiver's mission time, s.
        now_s: f64,
    },
    /// `asked_at_s` is not finite, or later than the receiver's mission time by more than
    /// [`ASKED_AT_TOLERANCE_S`].
    #[error(
        "decision asked at mission time {asked_at_s} s, after the receiver's mission time {now_s} s (tolerance {ASKED_AT_TOLERANCE_S} s)"
    )]
    AskedInFuture {
        /// The decision's `asked_at_s`.
        asked_at_s: f64,
        /// The receiver's mission time, s.
        now_s: f64,
    },
    /// A second decision for the window whose decision was the last accepted.
    #[error("a decision for window {window} was already accepted")]
    AlreadyAccepted {
        /// Window of the decision.
        window: u64,
    },
    /// A decision for a window older than the last one accepted.
    #[error(
        "decision for window {window} is stale: the decision for the later window {last_accepted} was already accepted"
    )]
    StaleWindow {
        /// Window of the decision.
        window: u64,
        /// Last window accepted.
        last_accepted: u64,
    },
}

/// How far a decision's `asked_at_s` may lie after the receiver's mission time, s. The
/// supervisor takes mission time from the controller's own telemetry and heartbeats, so its
/// clock never runs ahead of the controller's; the tolerance only absorbs a few control periods
/// of delivery and rounding.
pub const ASKED_AT_TOLERANCE_S: f64 = 5.0;

/// Tolerance when comparing a value against a tool's range ends (the LLM writes decimals).
pub const ALPHA_EPSILON: f64 = 1e-9;

/// What the receiver knows when it checks a decision.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DecisionCheck {
    /// Smallest α the controller accepts.
    pub min: f64,
    /// Largest α the controller accepts.
    pub max: f64,
    /// The levers a supervisor may move here (α is always one); each lever other than α is
    /// bounded by its [`Lever::bounds`].
    pub levers: LeverSet,
    /// The last window whose decision was accepted, if any.
    pub last_applied_window: Option<u64>,
    /// The receiver's mission time, s: a decision asked after it (beyond
    /// [`ASKED_AT_TOLERANCE_S`]), or for a window after the one open at it, is refused.
    /// `f64::INFINITY` bounds nothing (no clock known); NaN refuses every decision.
    pub now_s: f64,
    /// The supervisor's window, s of mission time, if the receiver knows it (then window ids
    /// are bounded by `now_s`).
    pub window_s: Option<f64>,
}

impl Default for DecisionCheck {
    /// Bounds [0.01, 1.0], every lever open, nothing accepted yet, no clock and no window known.
    fn default() -> Self {
        Self {
            min: 0.01,
            max: 1.0,
            levers: LeverSet::ALL,
            last_applied_window: None,
            now_s: f64::INFINITY,
            window_s: None,
        }
    }
}

/// A decision that passed every check.
#[derive(Debug, Clone, Copy, PartialEq)]
#[expect(missing_docs)]
pub struct AcceptedDecision {
    pub tool: LeverTool,
    /// The value to set: `None` for a keep (nothing changes) and for the resets of the levers
    /// other than α (the controller's own value).
    pub value: Option<f64>,
    /// The window it answers.
    pub window: u64,
}

/// Checks a decision: schema, tool code, an open lever, a finite value, the lever's bounds,
/// the tool's range, a window and
/// an `asked_at_s` that can exist at the receiver's mission time, freshness, in that order (the
/// first failing check is reported). A refused decision changes nothing, so a faulty publisher
/// cannot lock the receiver out of later decisions.
pub fn check_decision(
    d: &LeverDecision,
    check: &DecisionCheck,
) -> Result<AcceptedDecision, DecisionError> {
    check_schema(d.schema_version)?;
    let tool = d.tool().ok_or(DecisionError::UnknownTool(d.tool))?;
    let lever = tool.lever();
    if !check.levers.contains(lever) {
        return Err(DecisionError::LeverUnavailable { tool, lever });
    }
    if !d.value.is_finite() {
        return Err(DecisionError::NonFinite(lever, d.value));
    }
    let (min, max) = match lever {
        Lever::Alpha => (check.min, check.max),
        _ => lever.bounds(),
    };
    // Written so that NaN bounds refuse rather than pass (a NaN compares false).
    if !(d.value >= min - ALPHA_EPSILON && d.value <= max + ALPHA_EPSILON) {
        return Err(DecisionError::OutOfBounds {
            lever,
            value: d.value,
            min,
            max,
        });
    }
    if let Some((min, max)) = tool.value_range()
        && (d.value < min - ALPHA_EPSILON || d.value > max + ALPHA_EPSILON)
    {
        return Err(DecisionError::ToolMismatch {
            tool,
            value: d.value,
            min,
            max,
        });
    }
    if let Some(window_s) = check.window_s
        && window_s > 0.0
        && check.now_s.is_finite()
    {
        let open = ((check.now_s + ASKED_AT_TOLERANCE_S).max(0.0) / window_s).floor() as u64;
        if d.window_id > open {
            return Err(DecisionError::FutureWindow {
                window: d.window_id,
                open,
                now_s: check.now_s,
            });
        }
    }
    // A NaN clock bounds everything, not nothing (`f64::INFINITY` is "no clock").
    if !(d.asked_at_s.is_finite() && d.asked_at_s <= check.now_s + ASKED_AT_TOLERANCE_S) {
        return Err(DecisionError::AskedInFuture {
            asked_at_s: d.asked_at_s,
            now_s: check.now_s,
        });
    }
    match check.last_applied_window {
        Some(last) if d.window_id == last => {
            return Err(DecisionError::AlreadyAccepted {
                window: d.window_id,
            });
        }
        Some(last_accepted) if d.window_id < last_accepted => {
            return Err(DecisionError::StaleWindow {
                window: d.window_id,
                last_accepted,
            });
        }
        _ => {}
    }
    let value = match (tool.action(), lever) {
        (ToolAction::Set, _) | (ToolAction::Reset, Lever::Alpha) => Some(d.value),
        _ => None,
    };
    Ok(AcceptedDecision {
        tool,
        value,
        window: d.window_id,
    })
}

/// A set of [`Lever`]s, a bit per lever.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LeverSet(u32);

impl LeverSet {
    /// Every lever.
    pub const ALL: LeverSet = LeverSet(0b1111);
    /// α alone (the paper's supervisor).
    pub const ALPHA: LeverSet = LeverSet(1);

    const fn bit(lever: Lever) -> u32 {
        1 << (lever as u32)
    }

    /// The set of these levers (α always among them).
    pub fn of(levers: impl IntoIterator<Item = Lever>) -> Self {
        levers
            .into_iter()
            .fold(Self::ALPHA, |s, l| LeverSet(s.0 | Self::bit(l)))
    }

    /// Whether `lever` is in the set.
    pub const fn contains(self, lever: Lever) -> bool {
        self.0 & Self::bit(lever) != 0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn decision(tool: LeverTool, alpha: f64) -> LeverDecision {
        LeverDecision::new(tool, alpha, 3, 100.0)
    }

    #[test]
    fn accepts_each_tool_inside_its_range() {
        let c = DecisionCheck::default();
        for (tool, alpha) in [
            (LeverTool::Increase, 0.4),
            (LeverTool::Increase, 0.8),
            (LeverTool::Moderate, 0.3),
            (LeverTool::Decrease, 0.05),
            (LeverTool::Reset, 0.2),
        ] {
            let a = check_decision(&decision(tool, alpha), &c).unwrap();
            assert_eq!((a.tool, a.value, a.window), (tool, Some(alpha), 3));
        }
        let keep = check_decision(&decision(LeverTool::Keep, 0.9), &c).unwrap();
        assert_eq!(keep.value, None, "keep must not change α");
    }

    #[test]
    fn rejects_nan_and_infinities() {
        let c = DecisionCheck::default();
        for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            let err = check_decision(&decision(LeverTool::Increase, bad), &c).unwrap_err();
            assert!(
                matches!(err, DecisionError::NonFinite(Lever::Alpha, _)),
                "{bad}: {err:?}"
            );
        }
    }

    #[test]
    fn rejects_alpha_outside_controller_bounds() {
        let c = DecisionCheck::default();
        let err = check_decision(&decision(LeverTool::Increase, 1.5), &c).unwrap_err();
        assert_eq!(
            err,
            DecisionError::OutOfBounds {
                lever: Lever::Alpha,
                value: 1.5,
                min: 0.01,
                max: 1.0
            }
        );
        let err = check_decision(&decision(LeverTool::Keep, -0.1), &c).unwrap_err();
        assert!(matches!(err, DecisionError::OutOfBounds { .. }));
        // Tighter bounds than the tool's range win.
        let tight = DecisionCheck { max: 0.5, ..c };
        let err = check_decision(&decision(LeverTool::Increase, 0.7), &tight).unwrap_err();
        assert!(matches!(err, DecisionError::OutOfBounds { max, .. } if max == 0.5));
    }

    #[test]
    fn rejects_tool_alpha_mismatch() {
        let c = DecisionCheck::default();
        let err = check_decision(&decision(LeverTool::Increase, 0.3), &c).unwrap_err();
        assert_eq!(
            err,
            DecisionError::ToolMismatch {
                tool: LeverTool::Increase,
                value: 0.3,
                min: 0.4,
                max: 0.8
            }
        );
        let err = check_decision(&decision(LeverTool::Reset, 0.25), &c).unwrap_err();
        assert!(matches!(
            err,
            DecisionError::ToolMismatch {
                tool: LeverTool::Reset,
                ..
            }
        ));
        let err = check_decision(&decision(LeverTool::Decrease, 0.21), &c).unwrap_err();
        assert!(matches!(
            err,
            DecisionError::ToolMismatch {
                tool: LeverTool::Decrease,
                ..
            }
        ));
    }

    #[test]
    fn rejects_wrong_schema_version() {
        let mut d = decision(LeverTool::Moderate, 0.3);
        d.schema_version = SCHEMA_VERSION + 1;
        let err = check_decision(&d, &DecisionCheck::default()).unwrap_err();
        assert_eq!(
            err,
            DecisionError::WrongSchema(SchemaError {
                found: SCHEMA_VERSION + 1,
                expected: SCHEMA_VERSION
            })
        );
        let mut s = EpisodeSummary::empty(1);
        s.schema_version = 0;
        assert!(check_summary(&s).is_err());
        assert!(check_summary(&EpisodeSummary::empty(1)).is_ok());
    }

    #[test]
    fn rejects_unknown_tool_code() {
        let mut d = decision(LeverTool::Moderate, 0.3);
        d.tool = 0;
        assert_eq!(
            check_decision(&d, &DecisionCheck::default()),
            Err(DecisionError::UnknownTool(0))
        );
    }

    #[test]
    fn rejects_repeated_and_stale_windows_without_calling_them_applied() {
        let c = DecisionCheck {
            last_applied_window: Some(3),
            ..DecisionCheck::default()
        };
        let err = check_decision(&decision(LeverTool::Moderate, 0.3), &c).unwrap_err();
        assert_eq!(err, DecisionError::AlreadyAccepted { window: 3 });
        let mut older = decision(LeverTool::Moderate, 0.3);
        older.window_id = 2;
        let err = check_decision(&older, &c).unwrap_err();
        assert_eq!(
            err,
            DecisionError::StaleWindow {
                window: 2,
                last_accepted: 3
            }
        );
        assert!(!err.to_string().contains("applied"), "{err}");
        let mut newer = decision(LeverTool::Moderate, 0.3);
        newer.window_id = 4;
        assert!(check_decision(&newer, &c).is_ok());
    }

    #[test]
    fn a_window_or_a_time_from_the_future_is_refused() {
        // At mission time 7000 s with 3600 s windows, window 1 is open: 0 and 1 can be decided.
        let c = DecisionCheck {
            now_s: 7000.0,
            window_s: Some(3600.0),
            ..DecisionCheck::default()
        };
        let at = |window, asked_at_s| {
            let mut d = LeverDecision::new(LeverTool::Moderate, 0.3, window, asked_at_s);
            d.window_id = window;
            check_decision(&d, &c)
        };
        assert!(at(1, 7000.0).is_ok());
        assert!(at(0, 3600.0).is_ok());
        assert_eq!(
            at(1_000_000_000, 7000.0),
            Err(DecisionError::FutureWindow {
                window: 1_000_000_000,
                open: 1,
                now_s: 7000.0
            })
        );
        assert_eq!(
            at(2, 7000.0).map(|a| a.window),
            Err(DecisionError::FutureWindow {
                window: 2,
                open: 1,
                now_s: 7000.0
            })
        );
        // asked_at may be a little after the receiver's clock, not more; and must be a number.
        assert!(at(1, 7000.0 + ASKED_AT_TOLERANCE_S).is_ok());
        for bad in [
            7000.0 + ASKED_AT_TOLERANCE_S + 0.5,
            1e12,
            f64::NAN,
            f64::INFINITY,
        ] {
            assert!(
                matches!(at(1, bad), Err(DecisionError::AskedInFuture { .. })),
                "asked_at {bad}"
            );
        }
        // Without a known window, window ids are not bounded, the time still is.
        let no_window = DecisionCheck {
            window_s: None,
            ..c
        };
        let d = LeverDecision::new(LeverTool::Moderate, 0.3, 1_000_000_000, 7000.0);
        assert!(check_decision(&d, &no_window).is_ok());
    }

    #[test]
    fn each_levers_decision_is_accepted_in_bounds_and_refused_outside() {
        use child_args::values::Choice;
        let c = DecisionCheck::default();
        for &lever in Lever::ALL {
            let (min, max) = lever.bounds();
            for tool in LeverTool::of(lever) {
                match tool.value_range() {
                    Some((lo, hi)) => {
                        for v in [lo, hi, (lo + hi) / 2.0] {
                            let a = check_decision(&decision(tool, v), &c).unwrap();
                            let expected = Some(v);
                            assert_eq!(a.value, expected, "{tool} {v}");
                        }
                        let below = check_decision(&decision(tool, lo - 0.01), &c).unwrap_err();
                        let above = check_decision(&decision(tool, hi + 0.01), &c).unwrap_err();
                        for e in [below, above] {
                            assert!(
                                matches!(
                                    e,
                                    DecisionError::ToolMismatch { .. }
                                        | DecisionError::OutOfBounds { .. }
                                ),
                                "{tool}: {e}"
                            );
                        }
                    }
                    None => {
                        let a = check_decision(&decision(tool, min), &c).unwrap();
                        assert_eq!(a.value, None, "{tool} sets nothing itself");
                    }
                }
                let e = check_decision(&decision(tool, max + 1.0), &c).unwrap_err();
                assert_eq!(
                    e,
                    DecisionError::OutOfBounds {
                        lever,
                        value: max + 1.0,
                        min,
                        max
                    },
                    "{tool}"
                );
                let e = check_decision(&decision(tool, f64::NAN), &c).unwrap_err();
                assert!(matches!(e, DecisionError::NonFinite(l, _) if l == lever));
            }
        }
    }

    #[test]
    fn a_lever_the_controller_keeps_closed_is_refused_whatever_the_value() {
        let alpha_only = DecisionCheck {
            levers: LeverSet::ALPHA,
            ..DecisionCheck::default()
        };
        let d = decision(LeverTool::RaiseCostTarget, 0.02);
        assert_eq!(
            check_decision(&d, &alpha_only),
            Err(DecisionError::LeverUnavailable {
                tool: LeverTool::RaiseCostTarget,
                lever: Lever::CostTarget
            })
        );
        assert!(check_decision(&decision(LeverTool::Moderate, 0.3), &alpha_only).is_ok());
        let reward = DecisionCheck {
            levers: LeverSet::of([Lever::SafetyWeight]),
            ..alpha_only
        };
        assert!(check_decision(&decision(LeverTool::RaiseSafetyWeight, 0.5), &reward).is_ok());
        assert!(
            check_decision(&decision(LeverTool::RaiseUtilisationWeight, 1.5), &reward).is_err()
        );
        assert!(check_decision(&decision(LeverTool::Moderate, 0.3), &reward).is_ok());
    }
}
