//! Property tests of [`check_decision`], the receiver's check of an α decision from another
//! process: arbitrary field values (any tool code, any f64 bit pattern, any window, any schema
//! version) against arbitrary receiver states. `make test` runs each property 256 times with a
//! fixed seed; `make fuzz` runs the same properties with `PROPTEST_CASES` raised (and a seed of
//! its own, printed, reproducible with `PROPTEST_RNG_SEED`).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use ipc_types::validate::{ALPHA_EPSILON, ASKED_AT_TOLERANCE_S, DecisionError, check_decision};
use ipc_types::{DecisionCheck, Lever, LeverDecision, LeverSet, LeverTool, SCHEMA_VERSION};
use prop_inputs::Reached;
use proptest::prelude::*;

/// The generators: each mixes the whole domain (every bit pattern) with the values where the
/// checks decide (range ends ± ε, the tolerance, window boundaries).
mod strategy {
    use super::*;

    /// Ends of every range the check compares against.
    const EDGES: [f64; 10] = [0.0, 0.01, 0.05, 0.1, 0.2, 0.25, 0.4, 0.8, 1.0, 3.0];

    pub fn special_f64() -> impl Strategy<Value = f64> {
        prop::sample::select(vec![
            f64::NAN,
            -f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            0.0,
            -0.0,
            f64::MIN_POSITIVE,
            -f64::MIN_POSITIVE,
            f64::from_bits(1),
            f64::MAX,
            f64::MIN,
            f64::EPSILON,
            1e300,
            -1e300,
        ])
    }

    /// Any f64 at all: every bit pattern, the specials, and ordinary magnitudes.
    pub fn any_f64() -> impl Strategy<Value = f64> {
        prop_oneof![
            3 => any::<u64>().prop_map(f64::from_bits),
            2 => special_f64(),
            3 => -1e7..1e7f64,
            2 => any::<f64>(),
        ]
    }

    /// An α: anywhere, or right at a range end (± a few ulps, ± about ε).
    pub fn alpha() -> impl Strategy<Value = f64> {
        let near_edge = (
            prop::sample::select(EDGES.to_vec()),
            prop::sample::select(vec![
                0.0,
                ALPHA_EPSILON,
                -ALPHA_EPSILON,
                0.5 * ALPHA_EPSILON,
                -0.5 * ALPHA_EPSILON,
                1.5 * ALPHA_EPSILON,
                -1.5 * ALPHA_EPSILON,
                1e-3,
                -1e-3,
            ]),
            -3i64..=3,
        )
            .prop_map(|(edge, delta, ulps)| step_ulps(edge + delta, ulps));
        prop_oneof![
            3 => any_f64(),
            3 => near_edge,
            4 => -0.2..1.2f64,
        ]
    }

    /// `x` moved by `n` units in the last place.
    pub fn step_ulps(x: f64, n: i64) -> f64 {
        if !x.is_finite() || x == 0.0 {
            return x;
        }
        let bits = x.to_bits() as i64;
        let moved = if x > 0.0 { bits + n } else { bits - n };
        f64::from_bits(moved as u64)
    }

    pub fn tool_code() -> impl Strategy<Value = u32> {
        prop_oneof![6 => 0u32..=7, 4 => 10u32..=36, 1 => any::<u32>(), 1 => Just(u32::MAX)]
    }

    pub fn schema_version() -> impl Strategy<Value = u32> {
        prop_oneof![8 => Just(SCHEMA_VERSION), 1 => any::<u32>(), 1 => Just(0u32)]
    }

    pub fn window_id() -> impl Strategy<Value = u64> {
        prop_oneof![5 => 0u64..64, 2 => any::<u64>(), 1 => Just(u64::MAX), 1 => Just(u64::MAX - 1)]
    }

    /// A mission time: anywhere, or an ordinary one.
    pub fn time_s() -> impl Strategy<Value = f64> {
        prop_oneof![
            3 => any_f64(),
            1 => special_f64(),
            5 => 0.0..200_000.0f64,
            1 => Just(f64::INFINITY),
        ]
    }

    /// A window length: none, an ordinary one, or one that bounds nothing (0, negative, NaN,
    /// infinite, subnormal).
    pub fn window_s() -> impl Strategy<Value = Option<f64>> {
        prop_oneof![
            2 => Just(None),
            4 => prop::sample::select(vec![60.0, 900.0, 3600.0, 5400.0]).prop_map(Some),
            2 => (1e-3..1e6f64).prop_map(Some),
            2 => any_f64().prop_map(Some),
        ]
    }

    /// A decision: every field from the whole domain, `asked_at_s` also just around the
    /// receiver's clock (`now`) ± the tolerance, the window also around the one open at `now`.
    pub fn decision(now_s: f64, window_s: Option<f64>) -> impl Strategy<Value = LeverDecision> {
        let asked = prop_oneof![
            3 => time_s(),
            3 => (-10.0..10.0f64).prop_map(move |d| now_s + ASKED_AT_TOLERANCE_S + d),
            1 => (-2i64..=2).prop_map(move |n| step_ulps(now_s + ASKED_AT_TOLERANCE_S, n)),
        ];
        let open = match window_s {
            Some(w) if w > 0.0 && now_s.is_finite() => {
                ((now_s + ASKED_AT_TOLERANCE_S).max(0.0) / w).floor() as u64
            }
            _ => 0,
        };
        let window = prop_oneof![
            3 => window_id(),
            2 => (0u64..=2).prop_map(move |k| open.saturating_sub(1).saturating_add(k)),
        ];
        (schema_version(), tool_code(), window, alpha(), asked).prop_map(
            |(schema_version, tool, window_id, alpha, asked_at_s)| {
                let mut d = LeverDecision::new(LeverTool::Keep, alpha, window_id, asked_at_s);
                d.schema_version = schema_version;
                d.tool = tool;
                d
            },
        )
    }

    /// A receiver's state: bounds (also inverted, equal or NaN), last window, clock, window.
    pub fn check() -> impl Strategy<Value = DecisionCheck> {
        let bound = prop_oneof![
            4 => prop::sample::select(vec![0.0, 0.01, 0.05, 0.2, 0.3, 0.4, 0.5, 0.8, 1.0, 2.0]),
            2 => alpha(),
            1 => special_f64(),
        ];
        let last = prop_oneof![2 => Just(None), 3 => window_id().prop_map(Some)];
        let levers = prop::sample::select(vec![
            LeverSet::ALL,
            LeverSet::ALPHA,
            LeverSet::of([Lever::CostTarget]),
            LeverSet::of([Lever::UtilisationWeight, Lever::SafetyWeight]),
        ]);
        (bound.clone(), bound, levers, last, time_s(), window_s()).prop_map(
            |(min, max, levers, last_applied_window, now_s, window_s)| DecisionCheck {
                min,
                max,
                levers,
                last_applied_window,
                now_s,
                window_s,
            },
        )
    }

    /// A receiver's state and a decision shaped around it.
    pub fn case() -> impl Strategy<Value = (LeverDecision, DecisionCheck)> {
        check().prop_flat_map(|c| (decision(c.now_s, c.window_s), Just(c)))
    }

    /// A decision that passes the schema and tool checks, for the later checks to see more:
    /// half of them shaped around the receiver's whole domain, half around an ordinary
    /// receiver ([`likely_case`]).
    pub fn plausible_case() -> impl Strategy<Value = (LeverDecision, DecisionCheck)> {
        let shaped = (case(), prop::sample::select(LeverTool::ALL.to_vec())).prop_map(
            |((mut d, c), tool)| {
                d.schema_version = SCHEMA_VERSION;
                d.tool = tool.code();
                (d, c)
            },
        );
        prop_oneof![shaped, likely_case()]
    }

    /// An ordinary receiver (ordered bounds, every lever open, a clock and windows as a run
    /// has them) and a decision of a known tool for the window open now or next to it, asked
    /// around the clock, with a value near a range end or inside the lever's bounds: about half
    /// are accepted, so the properties of accepted decisions see many, each near a boundary.
    pub fn likely_case() -> impl Strategy<Value = (LeverDecision, DecisionCheck)> {
        let check = (
            prop::sample::select(vec![(0.01, 1.0), (0.05, 0.8), (0.0, 3.0), (0.2, 0.4)]),
            prop::sample::select(vec![900.0, 3600.0, 5400.0]),
            0.0..200_000.0f64,
            any::<bool>(),
        )
            .prop_map(|((min, max), w, now_s, answered)| {
                let open = ((now_s + ASKED_AT_TOLERANCE_S) / w).floor() as u64;
                DecisionCheck {
                    min,
                    max,
                    levers: LeverSet::ALL,
                    last_applied_window: answered.then(|| open.saturating_sub(2)),
                    now_s,
                    window_s: Some(w),
                }
            });
        check.prop_flat_map(|c| {
            let w = c.window_s.unwrap_or(1.0);
            let open = ((c.now_s + ASKED_AT_TOLERANCE_S) / w).floor() as u64;
            let window = (0u64..=2).prop_map(move |k| open.saturating_sub(1).saturating_add(k));
            let asked = (-30.0..5.0f64).prop_map(move |d| c.now_s + ASKED_AT_TOLERANCE_S + d);
            let tool = prop::sample::select(LeverTool::ALL.to_vec());
            let value = tool.prop_flat_map(|tool| {
                let (lo, hi) = tool.value_range().unwrap_or_else(|| tool.lever().bounds());
                let range = if lo < hi {
                    (lo..=hi).boxed()
                } else {
                    Just(lo).boxed()
                };
                let inside = prop_oneof![3 => alpha(), 2 => range];
                (Just(tool), inside)
            });
            (value, window, asked).prop_map(move |((tool, value), window, asked)| {
                (LeverDecision::new(tool, value, window, asked), c)
            })
        })
    }
}

/// The bounds the receiver applies to `lever`: its own for α, the lever's for the others.
fn bounds(lever: Lever, c: &DecisionCheck) -> (f64, f64) {
    match lever {
        Lever::Alpha => (c.min, c.max),
        _ => lever.bounds(),
    }
}

/// The share of cases that must reach each branch of the properties over any input and over
/// plausible decisions: about half of what the generators give (7% and 16% accepted).
const MIN_SHARE_ANY: f64 = 0.03;
/// See [`MIN_SHARE_ANY`].
const MIN_SHARE_PLAUSIBLE: f64 = 0.08;

/// What an accepted decision must satisfy, whatever the input. Returns the branch checked.
fn assert_accepted_is_sound(
    d: &LeverDecision,
    c: &DecisionCheck,
) -> Result<Reached, TestCaseError> {
    let Ok(a) = check_decision(d, c) else {
        return Ok(Reached::Refused);
    };
    let tool = LeverTool::from_code(d.tool);
    prop_assert_eq!(d.schema_version, SCHEMA_VERSION);
    prop_assert_eq!(Some(a.tool), tool);
    prop_assert_eq!(a.window, d.window_id);
    let lever = a.tool.lever();
    prop_assert!(
        c.levers.contains(lever),
        "accepted {} for a closed lever",
        a.tool
    );
    let (min, max) = bounds(lever, c);
    prop_assert!(
        d.value.is_finite(),
        "accepted a non-finite value {}",
        d.value
    );
    prop_assert!(
        d.value >= min - ALPHA_EPSILON && d.value <= max + ALPHA_EPSILON,
        "accepted {lever} {} outside the bounds [{min}, {max}]",
        d.value,
    );
    if let Some((lo, hi)) = a.tool.value_range() {
        prop_assert!(
            d.value >= lo - ALPHA_EPSILON && d.value <= hi + ALPHA_EPSILON,
            "accepted value {} outside {}'s range [{lo}, {hi}]",
            d.value,
            a.tool
        );
        prop_assert_eq!(a.value, Some(d.value));
    } else {
        prop_assert_eq!(
            a.value,
            None,
            "keep (and a non-α reset) must not set a value"
        );
    }
    if let Some(w) = c.window_s
        && w > 0.0
        && c.now_s.is_finite()
    {
        // The window starts no later than the receiver's clock (+ the tolerance). u64 → f64
        // rounds monotonically, so this holds exactly whenever window ≤ floor(that quotient).
        let open = (c.now_s + ASKED_AT_TOLERANCE_S).max(0.0) / w;
        prop_assert!(
            d.window_id as f64 <= open,
            "accepted window {} after the open one ({open}) at {} s, windows of {w} s",
            d.window_id,
            c.now_s
        );
    }
    prop_assert!(
        d.asked_at_s.is_finite(),
        "accepted asked_at {}",
        d.asked_at_s
    );
    prop_assert!(
        d.asked_at_s <= c.now_s + ASKED_AT_TOLERANCE_S,
        "accepted asked_at {} with the clock at {}",
        d.asked_at_s,
        c.now_s
    );
    if let Some(last) = c.last_applied_window {
        prop_assert!(d.window_id > last, "accepted window {} again", d.window_id);
    }
    Ok(Reached::Accepted)
}

/// What a refusal must say: its cause, with the values of the input.
fn assert_refusal_is_typed(d: &LeverDecision, c: &DecisionCheck) -> Result<(), TestCaseError> {
    let Err(e) = check_decision(d, c) else {
        return Ok(());
    };
    match e {
        DecisionError::WrongSchema(s) => {
            prop_assert_eq!(s.found, d.schema_version);
            prop_assert_ne!(s.found, SCHEMA_VERSION);
        }
        DecisionError::UnknownTool(code) => {
            prop_assert_eq!(code, d.tool);
            prop_assert!(LeverTool::from_code(code).is_none());
        }
        DecisionError::LeverUnavailable { tool, lever } => {
            prop_assert_eq!(Some(tool), LeverTool::from_code(d.tool));
            prop_assert_eq!(tool.lever(), lever);
            prop_assert!(!c.levers.contains(lever));
        }
        DecisionError::NonFinite(_, a) => prop_assert!(!a.is_finite()),
        DecisionError::OutOfBounds {
            lever,
            value,
            min,
            max,
        } => {
            prop_assert_eq!(value.to_bits(), d.value.to_bits());
            let (lo, hi) = bounds(lever, c);
            prop_assert_eq!((min.to_bits(), max.to_bits()), (lo.to_bits(), hi.to_bits()));
        }
        DecisionError::ToolMismatch { tool, value, .. } => {
            prop_assert_eq!(Some(tool), LeverTool::from_code(d.tool));
            prop_assert!(tool.value_range().is_some(), "keep has no range to miss");
            prop_assert_eq!(value.to_bits(), d.value.to_bits());
        }
        DecisionError::FutureWindow { window, open, .. } => {
            prop_assert_eq!(window, d.window_id);
            prop_assert!(window > open);
        }
        DecisionError::AskedInFuture { asked_at_s, .. } => {
            prop_assert_eq!(asked_at_s.to_bits(), d.asked_at_s.to_bits());
        }
        DecisionError::AlreadyAccepted { window } => {
            prop_assert_eq!(Some(window), c.last_applied_window);
        }
        DecisionError::StaleWindow {
            window,
            last_accepted,
        } => {
            prop_assert_eq!(window, d.window_id);
            prop_assert_eq!(Some(last_accepted), c.last_applied_window);
            prop_assert!(window < last_accepted);
        }
    }
    Ok(())
}

/// Any input (a fifth of them around an ordinary receiver, where most acceptances are): no
/// panic, the same answer twice, and an accepted decision is sound; each branch reached by
/// [`MIN_SHARE_ANY`] of the cases at least.
#[test]
fn any_decision_against_any_receiver() {
    let cases = prop_oneof![4 => strategy::case(), 1 => strategy::likely_case()];
    prop_inputs::run_reaching(0xA57_0001, &cases, MIN_SHARE_ANY, |(d, c)| {
        let first = format!("{:?}", check_decision(&d, &c));
        let again = format!("{:?}", check_decision(&d, &c));
        prop_assert_eq!(first, again);
        assert_accepted_is_sound(&d, &c)
    });
}

/// Past the schema and tool checks: an accepted decision is sound; each branch reached by
/// [`MIN_SHARE_PLAUSIBLE`] of the cases at least.
#[test]
fn a_known_tool_is_accepted_only_when_sound() {
    let cases = strategy::plausible_case();
    prop_inputs::run_reaching(0xA57_0001, &cases, MIN_SHARE_PLAUSIBLE, |(d, c)| {
        assert_accepted_is_sound(&d, &c)
    });
}

proptest! {
    #![proptest_config(prop_inputs::config(0xA57_0001))]

    /// Every refusal is its own variant, carrying the input's values.
    #[test]
    fn every_refusal_names_its_cause((d, c) in strategy::case()) {
        assert_refusal_is_typed(&d, &c)?;
    }

    /// The same for decisions past the schema and tool checks.
    #[test]
    fn every_later_refusal_names_its_cause((d, c) in strategy::plausible_case()) {
        assert_refusal_is_typed(&d, &c)?;
    }
}

/// A regression found by `any_decision_against_any_receiver`: with NaN bounds every α passed
/// the bounds check (NaN compares false), so a NaN in the receiver's configuration accepted α
/// outside any bound. The bounds now only let through an α they contain.
#[test]
fn nan_bounds_refuse_every_alpha() {
    let d = LeverDecision::new(LeverTool::Increase, 0.5, 0, 0.0);
    for (min, max) in [(f64::NAN, 1.0), (0.01, f64::NAN), (f64::NAN, f64::NAN)] {
        let c = DecisionCheck {
            min,
            max,
            ..DecisionCheck::default()
        };
        assert!(
            matches!(
                check_decision(&d, &c),
                Err(DecisionError::OutOfBounds { .. })
            ),
            "[{min}, {max}]"
        );
    }
}

/// A regression found by `any_decision_against_any_receiver`: with the receiver's clock NaN,
/// every finite `asked_at_s` passed (NaN compares false). A clock that is not a number now
/// bounds everything rather than nothing (`f64::INFINITY` is the way to say "no clock").
#[test]
fn nan_mission_time_refuses_every_decision() {
    let d = LeverDecision::new(LeverTool::Moderate, 0.3, 0, 0.0);
    let c = DecisionCheck {
        now_s: f64::NAN,
        ..DecisionCheck::default()
    };
    assert!(matches!(
        check_decision(&d, &c),
        Err(DecisionError::AskedInFuture { .. })
    ));
    let no_clock = DecisionCheck::default();
    assert!(check_decision(&d, &no_clock).is_ok());
}
