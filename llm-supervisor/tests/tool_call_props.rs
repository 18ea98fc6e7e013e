//! Property tests of [`parse_answer`], the parser of the model's answer (the text a model, or
//! any backend, writes): arbitrary strings, and valid answers of both prompt versions after
//! random edits. `make test` runs each property 256 times with a fixed seed, `make fuzz` the
//! same ones with `PROPTEST_CASES` raised. The grammar's own properties, which need the model,
//! are in `grammar_props.rs`.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use ipc_types::LeverTool;
use ipc_types::decision::RESET_ALPHA;
use llm_supervisor::tool_call::{ToolCallError, in_range, parse_answer};
use prop_inputs::Reached;
use proptest::prelude::*;

/// The generators of answers (shared with `grammar_props.rs`).
#[path = "support/answers.rs"]
#[allow(dead_code)]
mod answers;

/// What an accepted answer must be, whatever the text: a known tool with α inside its range
/// (keep echoes the current α as it is), one justification line. Returns the branch checked.
fn assert_sound(text: &str, current: f64) -> Result<Reached, TestCaseError> {
    let first = parse_answer(text, current);
    let again = parse_answer(text, current);
    prop_assert_eq!(format!("{first:?}"), format!("{again:?}"));
    match first {
        Ok(a) => {
            prop_assert!(LeverTool::ALPHA.contains(&a.tool));
            prop_assert!(!a.justification.contains('\n'));
            match a.tool {
                LeverTool::Keep => prop_assert_eq!(a.alpha.to_bits(), current.to_bits()),
                LeverTool::Reset => prop_assert_eq!(a.alpha, RESET_ALPHA),
                _ => {}
            }
            if a.tool != LeverTool::Keep || current.is_finite() {
                prop_assert!(
                    in_range(a.tool, a.alpha),
                    "{} with α {} accepted from {text:?}",
                    a.tool,
                    a.alpha
                );
            }
            if let Some((lo, hi)) = a.tool.alpha_range() {
                prop_assert!(lo <= a.alpha && a.alpha <= hi);
            }
            Ok(Reached::Accepted)
        }
        Err(e) => {
            // Each refusal is typed; the ranged ones carry an α outside the range.
            if let ToolCallError::OutOfRange { tool, alpha } = e {
                prop_assert!(!in_range(tool, alpha));
            }
            Ok(Reached::Refused)
        }
    }
}

/// The α keep would echo: the usual, or anything.
fn current_alpha() -> impl Strategy<Value = f64> {
    prop_oneof![3 => 0.01..=1.0f64, 1 => any::<f64>()]
}

/// Any text: no panic, the same answer twice, and only sound answers accepted; both branches
/// reached by one case in twenty at least.
#[test]
fn any_text_is_a_sound_answer_or_a_typed_error() {
    let cases = (answers::any_answer(), current_alpha());
    prop_inputs::run_reaching(0xA57_0002, &cases, 0.05, |(text, current)| {
        assert_sound(&text, current)
    });
}

proptest! {
    #![proptest_config(prop_inputs::config(0xA57_0002))]

    /// Every valid answer of either prompt version parses, to the tool and α it names.
    #[test]
    fn every_valid_answer_parses(text in answers::valid(), current in 0.01..=1.0f64) {
        let a = parse_answer(&text, current).unwrap();
        prop_assert!(text.contains(a.tool.name()));
        prop_assert!(in_range(a.tool, a.alpha));
        prop_assert_eq!(a.justification.as_str(), text.split_once('\n').unwrap().0.trim());
    }
}
