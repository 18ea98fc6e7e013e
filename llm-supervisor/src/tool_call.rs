//! The model's answer: one justification line, then one tool call as a JSON line (the form the
//! grammars `prompts/vN/tool_call.gbnf` force), parsed with serde_json into a tool and an α.
//!
//! The grammar already makes an invalid answer impossible; this parser checks again anyway,
//! because a grammar edit or another backend must not be able to slip an invalid action through.
//!
//! ```
//! use llm_supervisor::tool_call::parse_answer;
//! let text = "Short episodes, explore more.\n\
//!             {\"name\": \"increase_exploration\", \"arguments\": {\"alpha\": 0.56}}";
//! let a = parse_answer(text, 0.3).unwrap();
//! assert_eq!((a.tool.name(), a.alpha), ("increase_exploration", 0.56));
//! assert_eq!(a.justification, "Short episodes, explore more.");
//! ```

use ipc_types::decision::RESET_ALPHA;
use ipc_types::{Lever, LeverTool, ToolAction};
use serde::Deserialize;

/// One tool call, as the model writes it.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ToolCall {
    /// Function name (`increase_exploration`, …).
    pub name: String,
    /// Arguments (`{"alpha": 0.56}`, or `{}` for keep and reset).
    #[serde(default)]
    pub arguments: Arguments,
}

/// The arguments of a tool call.
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Arguments {
    /// The α to set (increase, moderate, decrease).
    pub alpha: Option<f64>,
    /// Another lever's value to set (its `raise` and `lower` tools).
    pub value: Option<f64>,
}

/// A parsed, checked answer.
#[derive(Debug, Clone, PartialEq)]
pub struct Answer {
    /// The justification line.
    pub justification: String,
    /// The tool called.
    pub tool: LeverTool,
    /// The lever's value: the argument; for α [`RESET_ALPHA`] for reset and the current α for
    /// keep; for another lever its default for keep and reset (the controller keeps or
    /// restores its own value whatever the decision carries).
    pub alpha: f64,
}

/// Why an answer is not a valid decision.
#[derive(Debug, thiserror::Error)]
pub enum ToolCallError {
    /// No line after the justification.
    #[error("the answer has no tool call line after the justification: {0:?}")]
    NoCall(String),
    /// The call line is not the expected JSON.
    #[error("the tool call is not valid JSON of the expected form: {0}")]
    Json(#[from] serde_json::Error),
    /// The function name is not one of the five tools.
    #[error("unknown tool {0:?}")]
    UnknownTool(String),
    /// A ranged tool without its value (`alpha` for α's tools, `value` for the others').
    #[error("{0} needs its {arg} argument", arg = crate::lever_tools::argument(.0.lever()))]
    MissingAlpha(LeverTool),
    /// Keep or reset with a value, or a value under the other lever's name.
    #[error("{0} takes no such argument")]
    UnexpectedAlpha(LeverTool),
    /// The value outside the tool's range.
    #[error("{arg} {alpha} is outside the range of {tool}", arg = crate::lever_tools::argument(tool.lever()))]
    #[expect(missing_docs)]
    OutOfRange {
        tool: LeverTool,
        /// α given.
        alpha: f64,
    },
}

/// Parses `justification \n {call}` as an answer to α's prompts; `current_alpha` is what keep
/// echoes.
pub fn parse_answer(text: &str, current_alpha: f64) -> Result<Answer, ToolCallError> {
    parse_answer_for(text, Lever::Alpha, current_alpha)
}

/// Parses `justification \n {call}` as an answer to `lever`'s prompts: a call of one of its
/// tools, with its value in range; `current` is what α's keep echoes.
pub fn parse_answer_for(text: &str, lever: Lever, current: f64) -> Result<Answer, ToolCallError> {
    let (justification, call) = text
        .trim()
        .split_once('\n')
        .ok_or_else(|| ToolCallError::NoCall(text.to_owned()))?;
    let call: ToolCall = serde_json::from_str(call.trim())?;
    // The prompts and the grammar are one lever's: another lever's tool is not an answer.
    let tool = LeverTool::from_name(&call.name)
        .filter(|t| t.lever() == lever)
        .ok_or_else(|| ToolCallError::UnknownTool(call.name.clone()))?;
    let (given, other) = match lever {
        Lever::Alpha => (call.arguments.alpha, call.arguments.value),
        _ => (call.arguments.value, call.arguments.alpha),
    };
    if other.is_some() {
        return Err(ToolCallError::UnexpectedAlpha(tool));
    }
    let alpha = match (tool.action(), given) {
        (ToolAction::Keep, None) if lever == Lever::Alpha => current,
        (ToolAction::Reset, None) if lever == Lever::Alpha => RESET_ALPHA,
        (ToolAction::Keep | ToolAction::Reset, None) => lever.default_value(),
        (ToolAction::Keep | ToolAction::Reset, Some(_)) => {
            return Err(ToolCallError::UnexpectedAlpha(tool));
        }
        (ToolAction::Set, None) => return Err(ToolCallError::MissingAlpha(tool)),
        (ToolAction::Set, Some(v)) => {
            if !in_range(tool, v) {
                return Err(ToolCallError::OutOfRange { tool, alpha: v });
            }
            v
        }
    };
    Ok(Answer {
        justification: justification.trim().to_owned(),
        tool,
        alpha,
    })
}

/// Whether `alpha` (the lever's value) is inside `tool`'s closed range (keep, and another
/// lever's reset: any finite value).
pub fn in_range(tool: LeverTool, alpha: f64) -> bool {
    match tool.value_range() {
        Some((lo, hi)) => alpha.is_finite() && (lo..=hi).contains(&alpha),
        None => alpha.is_finite(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn call(name: &str, args: &str) -> String {
        format!("why\n{{\"name\": \"{name}\", \"arguments\": {args}}}")
    }

    #[test]
    fn every_tool_parses_with_its_alpha() {
        let cases = [
            (call("increase_exploration", r#"{"alpha": 0.4}"#), 0.4),
            (call("increase_exploration", r#"{"alpha": 0.80}"#), 0.8),
            (call("moderate_exploration", r#"{"alpha": 0.2}"#), 0.2),
            (call("decrease_exploration", r#"{"alpha": 0.05}"#), 0.05),
            (call("keep_alpha", "{}"), 0.33),
            (call("reset_alpha", "{}"), 0.2),
        ];
        for (text, alpha) in cases {
            assert_eq!(parse_answer(&text, 0.33).unwrap().alpha, alpha, "{text}");
        }
    }

    #[test]
    fn the_compact_form_of_prompts_v2_parses_the_same() {
        let compact =
            "Long episodes.\n{\"name\":\"decrease_exploration\",\"arguments\":{\"alpha\":0.05}}";
        let a = parse_answer(compact, 0.3).unwrap();
        assert_eq!((a.tool, a.alpha), (LeverTool::Decrease, 0.05));
        let keep = "Mixed.\n{\"name\":\"keep_alpha\",\"arguments\":{}}";
        assert_eq!(parse_answer(keep, 0.31).unwrap().alpha, 0.31);
    }

    #[test]
    fn another_levers_tools_parse_with_their_value_and_only_for_that_lever() {
        let p = |t: &str, lever| parse_answer_for(t, lever, 0.3);
        let raise = call("raise_safety_weight", r#"{"value": 0.65}"#);
        let a = p(&raise, Lever::SafetyWeight).unwrap();
        assert_eq!((a.tool, a.alpha), (LeverTool::RaiseSafetyWeight, 0.65));
        let keep = p(&call("keep_cost_target", "{}"), Lever::CostTarget).unwrap();
        assert_eq!((keep.tool, keep.alpha), (LeverTool::KeepCostTarget, 0.01));
        // Another lever's tool, α's tool for a lever, α's argument name, out of range: refused.
        assert!(matches!(
            p(&raise, Lever::UtilisationWeight),
            Err(ToolCallError::UnknownTool(_))
        ));
        assert!(matches!(
            p(&raise, Lever::Alpha),
            Err(ToolCallError::UnknownTool(_))
        ));
        assert!(matches!(
            p(
                &call("increase_exploration", r#"{"alpha": 0.5}"#),
                Lever::SafetyWeight
            ),
            Err(ToolCallError::UnknownTool(_))
        ));
        assert!(matches!(
            p(
                &call("raise_safety_weight", r#"{"alpha": 0.5}"#),
                Lever::SafetyWeight
            ),
            Err(ToolCallError::UnexpectedAlpha(_))
        ));
        assert!(matches!(
            p(
                &call("increase_exploration", r#"{"value": 0.5}"#),
                Lever::Alpha
            ),
            Err(ToolCallError::UnexpectedAlpha(_))
        ));
        let e = p(
            &call("lower_safety_weight", r#"{"value": 0.5}"#),
            Lever::SafetyWeight,
        )
        .unwrap_err();
        assert_eq!(
            e.to_string(),
            "value 0.5 is outside the range of lower_safety_weight"
        );
        let e = p(&call("raise_cost_target", "{}"), Lever::CostTarget).unwrap_err();
        assert_eq!(e.to_string(), "raise_cost_target needs its value argument");
    }

    #[test]
    fn invalid_calls_are_errors_with_their_cause() {
        let e = |t: &str| parse_answer(t, 0.3).unwrap_err();
        assert!(matches!(e("just words"), ToolCallError::NoCall(_)));
        assert!(matches!(e("why\n{\"name\": 3}"), ToolCallError::Json(_)));
        assert!(matches!(
            e(&call("explode", "{}")),
            ToolCallError::UnknownTool(_)
        ));
        assert!(matches!(
            e(&call("moderate_exploration", "{}")),
            ToolCallError::MissingAlpha(LeverTool::Moderate)
        ));
        assert!(matches!(
            e(&call("keep_alpha", r#"{"alpha": 0.3}"#)),
            ToolCallError::UnexpectedAlpha(LeverTool::Keep)
        ));
        assert!(matches!(
            e(&call("decrease_exploration", r#"{"alpha": 0.21}"#)),
            ToolCallError::OutOfRange { .. }
        ));
        assert!(matches!(
            e(&call("keep_alpha", r#"{"beta": 1}"#)),
            ToolCallError::Json(_)
        ));
    }
}
