//! The supervisor's levers and their schedules.
//!
//! A [`Lever`] is one setting of the controller a supervisor may move while the controller
//! runs: SAC's entropy coefficient α (the paper's one lever), the constrained learner's target
//! cost rate, and the reward's two weights (adaptive reward shaping). Each has a default, the
//! controller's bounds and, for the supervisor's tools, the ranges `raise` and `lower` may set
//! (`ipc-types` carries them on the wire).
//!
//! A [`LeverSchedule`] moves one lever over mission time and what the controller has seen,
//! without a supervisor: the generalisation of `fixed:A` that the headroom map measures, so
//! that a lever's headroom is measured over trajectories a supervisor could follow.
//!
//! ```
//! use child_args::lever::{Lever, LeverSchedule};
//! let s: LeverSchedule = toml::from_str(
//!     "lever = 'alpha'\npiecewise = { at_h = [0, 4], values = [0.3, 0.05] }",
//! ).unwrap();
//! s.check().unwrap();
//! assert_eq!(s.value_at(3.0 * 3600.0, &[]), 0.3);
//! assert_eq!(s.value_at(5.0 * 3600.0, &[]), 0.05);
//! ```

use std::fmt;
use std::str::FromStr;

use serde::de::Deserializer;
use serde::{Deserialize, Serialize, Serializer};

use crate::values::{Choice, ChoiceVisitor, choice_from_str};

choice! {
    /// A setting of the controller a supervisor (or a schedule) may move during a run.
    pub enum Lever {
        /// SAC's entropy coefficient α (the paper's lever).
        Alpha => "alpha",
        /// `sac-lagrangian`'s target cost rate: the share of steps with cost λ aims at.
        CostTarget => "cost-target",
        /// The reward's weight of CPU utilisation efficiency (`[reward] utilisation_weight`).
        UtilisationWeight => "utilisation-weight",
        /// The reward's weight of the thermal safety bonus (`[reward] safety_weight`).
        SafetyWeight => "safety-weight",
    }
}

impl Lever {
    /// The controller's value when nothing moved it (the defaults of `[sac] reset_alpha`,
    /// `[learner] cost_target`, `[reward]`); the value a `reset` tool restores is the
    /// controller's configured one.
    pub const fn default_value(self) -> f64 {
        match self {
            Lever::Alpha => 0.2,
            Lever::CostTarget => 0.01,
            Lever::UtilisationWeight => 1.0,
            Lever::SafetyWeight => 0.2,
        }
    }

    /// The widest range the controller accepts for this lever by default, closed.
    pub const fn bounds(self) -> (f64, f64) {
        match self {
            Lever::Alpha => (0.01, 1.0),
            Lever::CostTarget => (0.0, 0.1),
            Lever::UtilisationWeight => (0.25, 3.0),
            Lever::SafetyWeight => (0.0, 1.0),
        }
    }

    /// The range a `raise` tool may set (α: `increase_exploration`'s).
    pub const fn raise_range(self) -> (f64, f64) {
        match self {
            Lever::Alpha => (0.4, 0.8),
            Lever::CostTarget => (0.01, 0.1),
            Lever::UtilisationWeight => (1.0, 3.0),
            Lever::SafetyWeight => (0.2, 1.0),
        }
    }

    /// The range a `lower` tool may set (α: `decrease_exploration`'s).
    pub const fn lower_range(self) -> (f64, f64) {
        match self {
            Lever::Alpha => (0.05, 0.2),
            Lever::CostTarget => (0.0, 0.01),
            Lever::UtilisationWeight => (0.25, 1.0),
            Lever::SafetyWeight => (0.0, 0.2),
        }
    }
}

/// One lever moved over a run. Exactly one of the shapes is given.
///
/// ```toml
/// [[procedure.schedule]]
/// lever = "alpha"
/// piecewise = { at_h = [0, 4], values = [0.3, 0.05] }   # 0.3 for 4 h, then 0.05
///
/// [[procedure.schedule]]
/// lever = "safety-weight"
/// orbit = { period_min = 92.68, phase_min = [0, 57], values = [0.2, 0.6] }
///
/// [[procedure.schedule]]
/// lever = "alpha"
/// after_violations = { base = 0.2, raised = 0.05, violations = 3, within_min = 30, hold_min = 60 }
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LeverSchedule {
    /// The lever moved.
    pub lever: Lever,
    /// Piecewise constant in mission time.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub piecewise: Option<Piecewise>,
    /// Piecewise constant in the phase of a period of mission time (an orbit).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub orbit: Option<Orbit>,
    /// `base`, moved to `raised` for a while after a burst of violations.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub after_violations: Option<AfterViolations>,
}

/// `values[i]` from hour `at_h[i]` of mission time until `at_h[i + 1]`; `at_h[0]` is 0.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Piecewise {
    /// Where each piece starts, hours of mission time, strictly increasing from 0.
    pub at_h: Vec<f64>,
    /// The lever's value in each piece.
    pub values: Vec<f64>,
}

/// `values[i]` from minute `phase_min[i]` of each period until `phase_min[i + 1]` (or the end
/// of the period); the first period starts at mission time 0 (the simulated orbit's phase 0).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Orbit {
    /// The period, minutes of mission time (the ISS's orbit: 92.68).
    pub period_min: f64,
    /// Where each piece starts within a period, minutes, strictly increasing from 0.
    pub phase_min: Vec<f64>,
    /// The lever's value in each piece.
    pub values: Vec<f64>,
}

/// `base`, except for `hold_min` minutes after the moment `violations` violations have
/// happened within `within_min` minutes: then `raised` (whether it is higher or lower).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AfterViolations {
    /// The value outside a burst.
    pub base: f64,
    /// The value during the hold after a burst.
    pub raised: f64,
    /// Violations that make a burst (at least 1).
    pub violations: u32,
    /// Within how many minutes of mission time they must fall.
    pub within_min: f64,
    /// How long `raised` holds after the burst's last violation, minutes.
    pub hold_min: f64,
}

/// What is wrong with a schedule.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("schedule of {lever}: {reason}")]
pub struct ScheduleError {
    /// The lever the schedule moves.
    pub lever: Lever,
    /// What is wrong, and what to write instead.
    pub reason: String,
}

impl LeverSchedule {
    /// A constant schedule: `value` from the first step (`fixed:A` is `constant(Alpha, A)`).
    pub fn constant(lever: Lever, value: f64) -> Self {
        Self {
            lever,
            piecewise: Some(Piecewise {
                at_h: vec![0.0],
                values: vec![value],
            }),
            orbit: None,
            after_violations: None,
        }
    }

    /// Every value the schedule can set the lever to (of each shape it has).
    pub fn values(&self) -> Vec<f64> {
        let mut v = Vec::new();
        if let Some(p) = &self.piecewise {
            v.extend(&p.values);
        }
        if let Some(o) = &self.orbit {
            v.extend(&o.values);
        }
        if let Some(a) = &self.after_violations {
            v.extend([a.base, a.raised]);
        }
        v
    }

    /// Checks the schedule: exactly one shape, starts at 0 and strictly increasing, as many
    /// values as pieces, every value finite and inside the lever's [`Lever::bounds`].
    pub fn check(&self) -> Result<(), ScheduleError> {
        let err = |reason: String| ScheduleError {
            lever: self.lever,
            reason,
        };
        let given = [
            self.piecewise.is_some(),
            self.orbit.is_some(),
            self.after_violations.is_some(),
        ]
        .iter()
        .filter(|g| **g)
        .count();
        if given != 1 {
            return Err(err(format!(
                "{given} shapes given: give exactly one of piecewise, orbit, after_violations"
            )));
        }
        let values: Vec<f64> = match (&self.piecewise, &self.orbit, &self.after_violations) {
            (Some(p), _, _) => {
                check_pieces(&p.at_h, &p.values, "h").map_err(err)?;
                p.values.clone()
            }
            (_, Some(o), _) => {
                if !(o.period_min.is_finite() && o.period_min > 0.0) {
                    return Err(err(format!(
                        "orbit period {} min: it must be a positive number",
                        o.period_min
                    )));
                }
                check_pieces(&o.phase_min, &o.values, "min").map_err(err)?;
                if let Some(last) = o.phase_min.last()
                    && *last >= o.period_min
                {
                    return Err(err(format!(
                        "a piece starts at {last} min, not within the {} min period",
                        o.period_min
                    )));
                }
                o.values.clone()
            }
            (_, _, Some(a)) => {
                if a.violations == 0 {
                    return Err(err("violations = 0: a burst is at least 1".to_owned()));
                }
                for (name, x) in [("within_min", a.within_min), ("hold_min", a.hold_min)] {
                    if !(x.is_finite() && x > 0.0) {
                        return Err(err(format!("{name} = {x}: it must be a positive number")));
                    }
                }
                vec![a.base, a.raised]
            }
            _ => unreachable!("exactly one shape was checked above"),
        };
        let (min, max) = self.lever.bounds();
        if let Some(v) = values
            .iter()
            .find(|v| !(v.is_finite() && **v >= min && **v <= max))
        {
            return Err(err(format!(
                "value {v} outside the lever's bounds [{min}, {max}]"
            )));
        }
        Ok(())
    }

    /// The lever's value at mission time `now_s`, given the mission times of the violations so
    /// far (oldest first; only `after_violations` reads them). Call on a checked schedule.
    pub fn value_at(&self, now_s: f64, violations_s: &[f64]) -> f64 {
        let piece = |starts: &[f64], values: &[f64], x: f64| {
            let i = starts.partition_point(|s| *s <= x).max(1) - 1;
            values[i]
        };
        if let Some(p) = &self.piecewise {
            piece(&p.at_h, &p.values, now_s / 3600.0)
        } else if let Some(o) = &self.orbit {
            let phase = (now_s / 60.0).rem_euclid(o.period_min);
            piece(&o.phase_min, &o.values, phase)
        } else if let Some(a) = &self.after_violations {
            if burst_holds(a, now_s, violations_s) {
                a.raised
            } else {
                a.base
            }
        } else {
            self.lever.default_value()
        }
    }

    /// How far back in mission time this schedule reads violations, s (0: it reads none), so
    /// that the controller keeps only those.
    pub fn memory_s(&self) -> f64 {
        self.after_violations
            .as_ref()
            .map_or(0.0, |a| (a.within_min + a.hold_min) * 60.0)
    }
}

/// Checks the pieces of a piecewise shape: one value per start, at least one, the first at 0,
/// strictly increasing. The reason if not.
fn check_pieces(starts: &[f64], values: &[f64], unit: &str) -> Result<(), String> {
    if starts.is_empty() || starts.len() != values.len() {
        return Err(format!(
            "{} starts and {} values: give one value per piece, at least one",
            starts.len(),
            values.len()
        ));
    }
    if starts[0] != 0.0 {
        return Err(format!(
            "the first piece starts at {} {unit}: it must start at 0",
            starts[0]
        ));
    }
    if let Some(w) = starts
        .windows(2)
        .find(|w| w[1].partial_cmp(&w[0]) != Some(std::cmp::Ordering::Greater))
    {
        return Err(format!(
            "piece starts {} then {} {unit}: they must increase strictly",
            w[0], w[1]
        ));
    }
    Ok(())
}

/// Whether `now_s` lies in the hold after a burst: some run of `violations` consecutive
/// violations within `within_min`, the last of them at most `hold_min` before `now_s`.
fn burst_holds(a: &AfterViolations, now_s: f64, violations_s: &[f64]) -> bool {
    let n = a.violations as usize;
    let past: Vec<f64> = violations_s
        .iter()
        .copied()
        .filter(|t| *t <= now_s)
        .collect();
    past.windows(n).any(|w| {
        let (first, last) = (w[0], w[n - 1]);
        last - first <= a.within_min * 60.0 && now_s - last < a.hold_min * 60.0
    })
}

/// Checks a list of schedules: each on its own, and at most one per lever.
pub fn check_schedules(schedules: &[LeverSchedule]) -> Result<(), ScheduleError> {
    for (i, s) in schedules.iter().enumerate() {
        s.check()?;
        if schedules[..i].iter().any(|o| o.lever == s.lever) {
            return Err(ScheduleError {
                lever: s.lever,
                reason: "two schedules: give at most one per lever".to_owned(),
            });
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> LeverSchedule {
        let s: LeverSchedule = toml::from_str(text).unwrap();
        s.check().unwrap();
        s
    }

    const H: f64 = 3600.0;
    const MIN: f64 = 60.0;

    #[test]
    fn a_piecewise_schedule_at_hand_picked_mission_times() {
        let s =
            parse("lever = 'alpha'\npiecewise = { at_h = [0, 4, 12], values = [0.3, 0.1, 0.05] }");
        for (t, v) in [
            (0.0, 0.3),
            (4.0 * H - 1.0, 0.3),
            (4.0 * H, 0.1),
            (11.9 * H, 0.1),
            (12.0 * H, 0.05),
            (30.0 * H, 0.05),
        ] {
            assert_eq!(s.value_at(t, &[]), v, "at {t} s");
        }
    }

    #[test]
    fn an_orbit_schedule_repeats_every_period() {
        let s = parse(
            "lever = 'safety-weight'\norbit = { period_min = 90, phase_min = [0, 60], values = [0.2, 0.6] }",
        );
        for (t, v) in [
            (0.0, 0.2),
            (59.0 * MIN, 0.2),
            (60.0 * MIN, 0.6),
            (89.0 * MIN, 0.6),
            (90.0 * MIN, 0.2),
            (150.0 * MIN, 0.6),
            (10.0 * 90.0 * MIN + 30.0 * MIN, 0.2),
        ] {
            assert_eq!(s.value_at(t, &[]), v, "at {} min", t / MIN);
        }
    }

    #[test]
    fn after_a_burst_of_violations_the_raised_value_holds_then_lapses() {
        let s = parse(
            "lever = 'alpha'\nafter_violations = { base = 0.2, raised = 0.05, violations = 3, within_min = 30, hold_min = 60 }",
        );
        // Two violations are no burst; a third within 30 min of the first is.
        let v = [10.0 * MIN, 20.0 * MIN, 35.0 * MIN];
        assert_eq!(s.value_at(30.0 * MIN, &v), 0.2, "two violations so far");
        assert_eq!(
            s.value_at(35.0 * MIN, &v),
            0.05,
            "the burst's third violation"
        );
        assert_eq!(s.value_at(94.0 * MIN, &v), 0.05, "within the hour's hold");
        assert_eq!(s.value_at(95.0 * MIN, &v), 0.2, "the hold lapsed");
        // Three violations spread over more than 30 min are no burst.
        let spread = [0.0, 20.0 * MIN, 40.0 * MIN];
        assert_eq!(s.value_at(41.0 * MIN, &spread), 0.2);
        // A violation after now is not seen yet.
        assert_eq!(s.value_at(25.0 * MIN, &v), 0.2);
        assert_eq!(s.memory_s(), 90.0 * MIN);
    }

    #[test]
    fn a_constant_schedule_is_fixed_from_the_first_step() {
        let s = LeverSchedule::constant(Lever::CostTarget, 0.05);
        s.check().unwrap();
        assert_eq!(s.value_at(0.0, &[]), 0.05);
        assert_eq!(s.value_at(1e6, &[1.0, 2.0, 3.0]), 0.05);
    }

    #[test]
    fn bad_schedules_are_refused_saying_what_to_write() {
        let refused = |text: &str, needle: &str| {
            let s: LeverSchedule = toml::from_str(text).unwrap();
            let e = s.check().unwrap_err().to_string();
            assert!(e.contains(needle), "{text}: {e}");
        };
        refused("lever = 'alpha'", "give exactly one of");
        refused(
            "lever = 'alpha'\npiecewise = { at_h = [1], values = [0.3] }",
            "must start at 0",
        );
        refused(
            "lever = 'alpha'\npiecewise = { at_h = [0, 4, 4], values = [0.3, 0.1, 0.2] }",
            "increase strictly",
        );
        refused(
            "lever = 'alpha'\npiecewise = { at_h = [0, 4], values = [0.3] }",
            "one value per piece",
        );
        refused(
            "lever = 'alpha'\npiecewise = { at_h = [0], values = [2.0] }",
            "outside the lever's bounds [0.01, 1]",
        );
        refused(
            "lever = 'safety-weight'\norbit = { period_min = 90, phase_min = [0, 95], values = [0.2, 0.6] }",
            "not within the 90 min period",
        );
        refused(
            "lever = 'alpha'\nafter_violations = { base = 0.2, raised = 0.05, violations = 0, within_min = 30, hold_min = 60 }",
            "at least 1",
        );
        assert!(toml::from_str::<LeverSchedule>("lever = 'gain'").is_err());
        let two = [
            LeverSchedule::constant(Lever::Alpha, 0.1),
            LeverSchedule::constant(Lever::Alpha, 0.2),
        ];
        assert!(
            check_schedules(&two)
                .unwrap_err()
                .to_string()
                .contains("one per lever")
        );
    }

    #[test]
    fn every_lever_has_its_default_inside_its_tool_ranges_and_bounds() {
        for &lever in Lever::ALL {
            let (min, max) = lever.bounds();
            let d = lever.default_value();
            assert!(min <= d && d <= max, "{lever}");
            let (rl, rh) = lever.raise_range();
            let (ll, lh) = lever.lower_range();
            assert!(min <= ll && lh <= d + 1e-12 && ll < lh, "{lever} lower");
            assert!(d - 1e-12 <= rl && rh <= max && rl < rh, "{lever} raise");
            assert_eq!(lever.as_str().parse::<Lever>(), Ok(lever));
        }
    }
}
