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

use ipc_types::LeverTool;
use ipc_types::decision::RESET_ALPHA;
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
}

/// A parsed, checked answer.
#[derive(Debug, Clone, PartialEq)]
pub struct Answer {
    /// The justification line.
    pub justification: String,
    /// The tool called.
    pub tool: LeverTool,
    /// The α: the argument, [`RESET_ALPHA`] for reset, the current α for keep.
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
    /// A ranged tool without α.
    #[error("{0} needs an alpha argument")]
    MissingAlpha(LeverTool),
    /// Keep or reset with an α.
    #[error("{0} takes no alpha argument")]
    UnexpectedAlpha(LeverTool),
    /// α outside the tool's range.
    #[error("alpha {alpha} is outside the range of {tool}")]
    #[expect(missing_docs)]
    OutOfRange {
        tool: LeverTool,
        /// α given.
        alpha: f64,
    },
}

/// Parses `justification \n {call}`; `current_alpha` is what keep echoes.
pub fn parse_answer(text: &str, current_alpha: f64) -> Result<Answer, ToolCallError> {
    let (justification, call) = text
        .trim()
        .split_once('\n')
        .ok_or_else(|| ToolCallError::NoCall(text.to_owned()))?;
    let call: ToolCall = serde_json::from_str(call.trim())?;
    // The prompts and the grammar are α's: another lever's tool is not an answer to them.
    let tool = LeverTool::from_name(&call.name)
        .filter(|t| t.lever() == ipc_types::Lever::Alpha)
        .ok_or_else(|| ToolCallError::UnknownTool(call.name.clone()))?;
    let alpha = match (tool, call.arguments.alpha) {
        (LeverTool::Keep, None) => current_alpha,
        (LeverTool::Reset, None) => RESET_ALPHA,
        (LeverTool::Keep | LeverTool::Reset, Some(_)) => {
            return Err(ToolCallError::UnexpectedAlpha(tool));
        }
        (_, None) => return Err(ToolCallError::MissingAlpha(tool)),
        (_, Some(alpha)) => {
            if !in_range(tool, alpha) {
                return Err(ToolCallError::OutOfRange { tool, alpha });
            }
            alpha
        }
    };
    Ok(Answer {
        justification: justification.trim().to_owned(),
        tool,
        alpha,
    })
}

/// Whether `alpha` is inside `tool`'s closed range (keep: any finite α).
pub fn in_range(tool: LeverTool, alpha: f64) -> bool {
    match tool.alpha_range() {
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
