//! The `rules` backend: the system prompt's rules written as code, for ablation and as the
//! reference the LLM's decisions are compared with (`eval`'s `agreement_with_rules`).
//!
//! Classification, from the prompt's "UTILIZATION PATTERNS" (each metric on its own):
//!
//! | metric | low | medium | high |
//! |---|---|---|---|
//! | average duration, steps | < 10 | 10–60 | > 60 |
//! | average % in the danger zone | < 20 | 20–60 | > 60 |
//!
//! The prompt joins the two with "or", so a window can match two classes; we read it as: both
//! metrics in the same class → that class; otherwise the window is "mixed/uncertain", for which
//! the prompt says "keep current or slightly adjust", and we keep.
//!
//! α inside the tool's range (our documented choice, the prompt leaves it open): the range's
//! midpoint when the average gradient is at most 0.1 °C/step, and a quarter of the range below
//! the midpoint when it is higher (the prompt: a gradient above 0.1 is "fast change", to be used
//! "for decision nuance"; heating fast argues for less exploration), rounded to two decimals:
//! increase 0.60 / 0.50, moderate 0.30 / 0.25, decrease 0.13 / 0.09.
//!
//! The other levers (our rules; the paper has none): short episodes that end in violations
//! (low) ask for more caution, long ones near the limit (high) for less, in between or mixed
//! keeps:
//!
//! | lever | low | high | medium, mixed |
//! |---|---|---|---|
//! | `safety-weight` | raise | lower | keep |
//! | `utilisation-weight` | lower | raise | keep |
//! | `cost-target` | lower | raise | keep |
//!
//! each at the midpoint of the tool's range (rounded to 3 decimals); a keep or a reset sends
//! the lever's default, which the controller does not read.

use ipc_types::{Lever, LeverTool};

use super::{Backend, BackendError, Recommendation};
use crate::window::WindowStats;

/// A utilisation class of the prompt.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Utilisation {
    /// Short episodes or little time near the limit: under-utilisation.
    Low,
    /// In between.
    Medium,
    /// Long episodes or much time near the limit: good hugging of the limit.
    High,
    /// The two metrics disagree.
    Mixed,
}

/// Average gradient above which heating counts as fast, °C per step (the prompt's 0.1).
pub const FAST_GRADIENT_C_PER_STEP: f64 = 0.1;

/// The class of an average duration, steps.
pub fn duration_class(avg_duration_steps: f64) -> Utilisation {
    if avg_duration_steps < 10.0 {
        Utilisation::Low
    } else if avg_duration_steps <= 60.0 {
        Utilisation::Medium
    } else {
        Utilisation::High
    }
}

/// The class of an average danger-zone percentage.
pub fn danger_class(avg_danger_pct: f64) -> Utilisation {
    if avg_danger_pct < 20.0 {
        Utilisation::Low
    } else if avg_danger_pct <= 60.0 {
        Utilisation::Medium
    } else {
        Utilisation::High
    }
}

/// The window's class (see the module docs).
pub fn classify(w: &WindowStats) -> Utilisation {
    let d = duration_class(w.avg_duration_steps);
    if d == danger_class(w.avg_danger_pct) {
        d
    } else {
        Utilisation::Mixed
    }
}

/// The rules' decision for a window: tool and α.
pub fn decide(w: &WindowStats) -> (LeverTool, f64) {
    let tool = match classify(w) {
        Utilisation::Low => LeverTool::Increase,
        Utilisation::Medium => LeverTool::Moderate,
        Utilisation::High => LeverTool::Decrease,
        Utilisation::Mixed => return (LeverTool::Keep, w.current_alpha),
    };
    let Some((lo, hi)) = tool.alpha_range() else {
        return (LeverTool::Keep, w.current_alpha);
    };
    let mid = (lo + hi) / 2.0;
    let alpha = if w.avg_gradient > FAST_GRADIENT_C_PER_STEP {
        mid - (hi - lo) / 4.0
    } else {
        mid
    };
    (tool, ((alpha * 100.0).round() / 100.0).clamp(lo, hi))
}

/// The rules' decision for `lever` (α: [`decide`]; the others: the table of the module docs).
pub fn decide_lever(w: &WindowStats, lever: Lever) -> (LeverTool, f64) {
    let (raise, lower, keep) = match lever {
        Lever::Alpha => return decide(w),
        Lever::CostTarget => (
            LeverTool::RaiseCostTarget,
            LeverTool::LowerCostTarget,
            LeverTool::KeepCostTarget,
        ),
        Lever::UtilisationWeight => (
            LeverTool::RaiseUtilisationWeight,
            LeverTool::LowerUtilisationWeight,
            LeverTool::KeepUtilisationWeight,
        ),
        Lever::SafetyWeight => (
            LeverTool::RaiseSafetyWeight,
            LeverTool::LowerSafetyWeight,
            LeverTool::KeepSafetyWeight,
        ),
    };
    let cautious = lever == Lever::SafetyWeight;
    let tool = match (classify(w), cautious) {
        (Utilisation::Low, true) | (Utilisation::High, false) => raise,
        (Utilisation::High, true) | (Utilisation::Low, false) => lower,
        _ => keep,
    };
    let value = tool
        .value_range()
        .map_or(lever.default_value(), |(lo, hi)| {
            (((lo + hi) / 2.0 * 1000.0).round() / 1000.0).clamp(lo, hi)
        });
    (tool, value)
}

/// The rules as a [`Backend`], for one lever (α by default).
#[derive(Debug, Clone, Copy)]
pub struct RulesBackend {
    /// The lever the rules move.
    pub lever: Lever,
}

impl Default for RulesBackend {
    fn default() -> Self {
        Self {
            lever: Lever::Alpha,
        }
    }
}

impl Backend for RulesBackend {
    fn name(&self) -> &'static str {
        "rules"
    }

    fn recommend(&mut self, w: &WindowStats) -> Result<Recommendation, BackendError> {
        let (tool, alpha) = decide_lever(w, self.lever);
        let why = format!(
            "rules: duration {:.1} steps ({:?}), danger {:.1}% ({:?}), gradient {:.4}",
            w.avg_duration_steps,
            duration_class(w.avg_duration_steps),
            w.avg_danger_pct,
            danger_class(w.avg_danger_pct),
            w.avg_gradient
        );
        Ok(Recommendation::plain(tool, alpha, why))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tool_call::in_range;

    fn w(duration: f64, danger: f64, gradient: f64) -> WindowStats {
        WindowStats {
            window_id: 0,
            end_s: 60.0,
            episodes: 3,
            avg_duration_steps: duration,
            avg_gradient: gradient,
            avg_danger_pct: danger,
            current_alpha: 0.33,
            current_levers: crate::window::CurrentLevers::DEFAULTS,
            limit_c: 60.0,
        }
    }

    #[test]
    fn the_paper_sample_is_low_utilisation_so_increase() {
        // Window #4: 5.6 steps, 0.7 % in the danger zone, gradient 0.1553 (fast).
        assert_eq!(decide(&w(5.6, 0.7, 0.1553)), (LeverTool::Increase, 0.5));
        assert_eq!(decide(&w(5.6, 0.7, 0.05)), (LeverTool::Increase, 0.6));
    }

    #[test]
    fn classes_and_their_tools() {
        assert_eq!(decide(&w(30.0, 40.0, 0.05)), (LeverTool::Moderate, 0.3));
        assert_eq!(decide(&w(30.0, 40.0, 0.2)), (LeverTool::Moderate, 0.25));
        assert_eq!(decide(&w(100.0, 80.0, 0.05)), (LeverTool::Decrease, 0.13));
        assert_eq!(decide(&w(100.0, 80.0, 0.2)), (LeverTool::Decrease, 0.09));
        // Mixed: keep the current α.
        assert_eq!(decide(&w(100.0, 5.0, 0.05)), (LeverTool::Keep, 0.33));
        assert_eq!(decide(&w(5.0, 40.0, 0.05)), (LeverTool::Keep, 0.33));
    }

    #[test]
    fn boundaries_follow_the_prompt() {
        assert_eq!(duration_class(9.99), Utilisation::Low);
        assert_eq!(duration_class(10.0), Utilisation::Medium);
        assert_eq!(duration_class(60.0), Utilisation::Medium);
        assert_eq!(duration_class(60.01), Utilisation::High);
        assert_eq!(danger_class(19.9), Utilisation::Low);
        assert_eq!(danger_class(20.0), Utilisation::Medium);
        assert_eq!(danger_class(60.0), Utilisation::Medium);
        assert_eq!(danger_class(61.0), Utilisation::High);
    }

    #[test]
    fn the_other_levers_move_towards_caution_after_short_episodes_and_away_after_long_ones() {
        let short = w(5.6, 0.7, 0.05);
        let long = w(100.0, 80.0, 0.05);
        let mixed = w(100.0, 5.0, 0.05);
        assert_eq!(
            decide_lever(&short, Lever::SafetyWeight),
            (LeverTool::RaiseSafetyWeight, 0.6)
        );
        assert_eq!(
            decide_lever(&long, Lever::SafetyWeight),
            (LeverTool::LowerSafetyWeight, 0.1)
        );
        assert_eq!(
            decide_lever(&short, Lever::UtilisationWeight),
            (LeverTool::LowerUtilisationWeight, 0.625)
        );
        assert_eq!(
            decide_lever(&long, Lever::UtilisationWeight),
            (LeverTool::RaiseUtilisationWeight, 2.0)
        );
        assert_eq!(
            decide_lever(&short, Lever::CostTarget),
            (LeverTool::LowerCostTarget, 0.005)
        );
        assert_eq!(
            decide_lever(&long, Lever::CostTarget),
            (LeverTool::RaiseCostTarget, 0.055)
        );
        assert_eq!(
            decide_lever(&mixed, Lever::CostTarget).0,
            LeverTool::KeepCostTarget
        );
        assert_eq!(decide_lever(&short, Lever::Alpha), decide(&short));
    }

    #[test]
    fn every_rules_decision_is_in_range() {
        for d in [1.0, 10.0, 35.0, 60.0, 200.0] {
            for z in [0.0, 20.0, 50.0, 90.0] {
                for g in [0.0, 0.1, 0.5] {
                    let (tool, alpha) = decide(&w(d, z, g));
                    assert!(in_range(tool, alpha), "{d} {z} {g}: {tool} {alpha}");
                }
            }
        }
    }
}
