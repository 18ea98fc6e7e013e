//! The mock backend: a scripted sequence of decisions, cycled, for CI and fault tests.
//!
//! A script is a list of `tool:value` items (`increase:0.56`, `moderate:0.3`, `decrease:0.1`,
//! `keep`, `reset`, or any tool's full name such as `raise_safety_weight:0.6` or
//! `reset_cost_target`), separated by commas or newlines; `#` starts a comment in a script file.
//! Values are not range-checked here on purpose: a script may contain invalid decisions to test
//! the controller's own validation.

use std::path::Path;
use std::time::Duration;

use ipc_types::LeverTool;
use ipc_types::decision::RESET_ALPHA;

use super::{Backend, BackendError, Recommendation};
use crate::window::WindowStats;

/// A bad mock script.
#[derive(Debug, thiserror::Error)]
pub enum ScriptError {
    /// The script has no items.
    #[error("the mock script is empty; give items like \"increase:0.56,moderate:0.3\"")]
    Empty,
    /// An item does not parse.
    #[error("mock script item {index} {item:?}: {reason}")]
    #[expect(missing_docs)]
    BadItem {
        /// 1-based position.
        index: usize,
        item: String,
        /// What is wrong.
        reason: String,
    },
    /// The script file cannot be read.
    #[error("cannot read mock script {path}: {source}")]
    #[expect(missing_docs)]
    Io {
        path: String,
        source: std::io::Error,
    },
}

/// Scripted decisions, cycled forever.
#[derive(Debug, Clone)]
pub struct MockBackend {
    script: Vec<(LeverTool, f64)>,
    next: usize,
    delay: Duration,
}

/// The script used when none is given: every tool once, inside its range.
pub const DEFAULT_SCRIPT: &str = "increase:0.56,moderate:0.3,decrease:0.1,keep,reset";

impl MockBackend {
    /// Parses a script (see the module docs).
    pub fn parse(script: &str) -> Result<Self, ScriptError> {
        let mut items = Vec::new();
        let lines = script.lines().map(|l| l.split('#').next().unwrap_or(""));
        for raw in lines.flat_map(|l| l.split(',')) {
            let item = raw.trim();
            if item.is_empty() {
                continue;
            }
            let index = items.len() + 1;
            let bad = |reason: &str| ScriptError::BadItem {
                index,
                item: item.to_owned(),
                reason: reason.to_owned(),
            };
            let (name, value) = match item.split_once(':') {
                Some((n, v)) => (n.trim(), Some(v.trim())),
                None => (item, None),
            };
            let tool = match name {
                "increase" | "increase_exploration" => LeverTool::Increase,
                "moderate" | "moderate_exploration" => LeverTool::Moderate,
                "decrease" | "decrease_exploration" => LeverTool::Decrease,
                "keep" | "keep_alpha" => LeverTool::Keep,
                "reset" | "reset_alpha" => LeverTool::Reset,
                other => LeverTool::from_name(other).ok_or_else(|| {
                    bad("unknown tool; use increase, moderate, decrease, keep, reset or a tool's full name (raise_safety_weight, …)")
                })?,
            };
            let alpha = match (tool, value) {
                (_, Some(v)) => v
                    .parse::<f64>()
                    .map_err(|_| bad("the value is not a number"))?,
                (LeverTool::Reset, None) => RESET_ALPHA,
                // The other levers' keep and reset send the lever's default (not read).
                (t, None) if t.lever() != ipc_types::Lever::Alpha && t.value_range().is_none() => {
                    t.lever().default_value()
                }
                // Keep without a value echoes the window's current α, filled in when the
                // decision is made; NaN marks "not given" until then.
                (LeverTool::Keep, None) => f64::NAN,
                (_, None) => return Err(bad("this tool needs a value, e.g. increase:0.5")),
            };
            items.push((tool, alpha));
        }
        if items.is_empty() {
            return Err(ScriptError::Empty);
        }
        Ok(Self {
            script: items,
            next: 0,
            delay: Duration::ZERO,
        })
    }

    /// Reads a script file.
    pub fn from_file(path: &Path) -> Result<Self, ScriptError> {
        let text = std::fs::read_to_string(path).map_err(|source| ScriptError::Io {
            path: path.display().to_string(),
            source,
        })?;
        Self::parse(&text)
    }

    /// Sleeps this long in every decision, standing in for inference time.
    pub fn with_delay(mut self, delay: Duration) -> Self {
        self.delay = delay;
        self
    }
}

impl Backend for MockBackend {
    fn name(&self) -> &'static str {
        "mock"
    }

    fn recommend(&mut self, window: &WindowStats) -> Result<Recommendation, BackendError> {
        let (tool, mut alpha) = self.script[self.next % self.script.len()];
        self.next += 1;
        if tool == LeverTool::Keep && alpha.is_nan() {
            alpha = window.current_alpha;
        }
        if !self.delay.is_zero() {
            std::thread::sleep(self.delay);
        }
        Ok(Recommendation::plain(
            tool,
            alpha,
            format!("scripted decision {} of the mock backend", self.next),
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn window(alpha: f64) -> WindowStats {
        WindowStats {
            window_id: 0,
            end_s: 60.0,
            episodes: 1,
            avg_duration_steps: 5.0,
            avg_gradient: 0.1,
            avg_danger_pct: 1.0,
            current_alpha: alpha,
            current_levers: crate::window::CurrentLevers::DEFAULTS,
            limit_c: 60.0,
        }
    }

    /// The next `n` decisions' tools and values, with the window's α at 0.33.
    fn next(m: &mut MockBackend, n: usize) -> Vec<(LeverTool, f64)> {
        (0..n)
            .map(|_| {
                let r = m.recommend(&window(0.33)).unwrap();
                (r.tool, r.alpha)
            })
            .collect()
    }

    #[test]
    fn cycles_through_the_script() {
        let mut m = MockBackend::parse("increase:0.5\nkeep # comment\n, reset").unwrap();
        assert_eq!(
            next(&mut m, 4),
            vec![
                (LeverTool::Increase, 0.5),
                (LeverTool::Keep, 0.33),
                (LeverTool::Reset, 0.2),
                (LeverTool::Increase, 0.5)
            ]
        );
    }

    #[test]
    fn scripts_name_the_other_levers_tools_in_full() {
        let mut m =
            MockBackend::parse("raise_safety_weight:0.6,reset_cost_target,keep_utilisation_weight")
                .unwrap();
        assert_eq!(
            next(&mut m, 3),
            vec![
                (LeverTool::RaiseSafetyWeight, 0.6),
                (LeverTool::ResetCostTarget, 0.01),
                (LeverTool::KeepUtilisationWeight, 1.0),
            ]
        );
        let err = MockBackend::parse("lower_safety_weight").unwrap_err();
        assert!(err.to_string().contains("needs"), "{err}");
    }

    #[test]
    fn keeps_invalid_values_for_fault_tests() {
        let mut m = MockBackend::parse("increase:NaN,decrease:0.9").unwrap();
        assert!(m.recommend(&window(0.2)).unwrap().alpha.is_nan());
        assert_eq!(m.recommend(&window(0.2)).unwrap().alpha, 0.9);
    }

    #[test]
    fn bad_scripts_say_what_is_wrong() {
        assert!(matches!(
            MockBackend::parse(" , # nothing"),
            Err(ScriptError::Empty)
        ));
        let err = MockBackend::parse("increase:0.5,explode:1").unwrap_err();
        assert!(
            matches!(err, ScriptError::BadItem { index: 2, .. }),
            "{err}"
        );
        let err = MockBackend::parse("moderate").unwrap_err();
        assert!(err.to_string().contains("needs a value"), "{err}");
        let err = MockBackend::parse("moderate:abc").unwrap_err();
        assert!(err.to_string().contains("not a number"), "{err}");
        assert!(MockBackend::parse(DEFAULT_SCRIPT).is_ok());
    }
}
