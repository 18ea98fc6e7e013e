//! The generators of the model's answers, valid and not, shared by `tool_call_props.rs` (the
//! parser) and `grammar_props.rs` (the grammar).

use ipc_types::LeverTool;
use proptest::prelude::*;

/// Pieces of the answer's syntax, inserted by the mutations.
pub const TOKENS: &[&str] = &[
    "\n",
    "\r\n",
    "{",
    "}",
    "[",
    "]",
    ":",
    ",",
    "\"",
    "\\",
    "\\u0000",
    "\\ud800",
    " ",
    "0.",
    "-",
    "e",
    "1e999",
    "-0",
    "NaN",
    "null",
    "true",
    "\"name\"",
    "\"arguments\"",
    "\"alpha\"",
    "{}",
    "\"increase_exploration\"",
    "\"moderate_exploration\"",
    "\"decrease_exploration\"",
    "\"keep_alpha\"",
    "\"reset_alpha\"",
    "0.4",
    "0.8",
    "0.2",
    "0.05",
    "0.19",
    "0.81",
    "é",
    "α",
];

/// One justification line as the grammars allow it, at most `max_chars` characters (v1: 80,
/// v2: 32).
pub fn justification(max_chars: usize) -> impl Strategy<Value = String> {
    prop::string::string_regex(&format!("[A-Za-z][^\n\r{{}}]{{0,{}}}", max_chars - 1))
        .expect("a valid regex")
}

/// α as the model writes it inside `tool`'s range: one or two decimals, both ends included.
pub fn alpha_text(tool: LeverTool) -> BoxedStrategy<String> {
    let (lo, hi) = tool.alpha_range().unwrap_or((0.0, 1.0));
    let (lo, hi) = ((lo * 100.0).round() as u32, (hi * 100.0).round() as u32);
    (lo..=hi, any::<bool>())
        .prop_map(|(c, two)| {
            if two || c % 10 != 0 {
                format!("0.{c:02}")
            } else {
                format!("0.{}", c / 10)
            }
        })
        .boxed()
}

/// A valid answer in the form of prompts v1 (spaces after `:` and `,`) or v2 (none).
pub fn valid() -> impl Strategy<Value = String> {
    any::<bool>().prop_flat_map(|compact| valid_in(40, compact))
}

/// A justification line of at most `max_chars` characters that llama.cpp's tokenizer and
/// grammar take as written: ASCII, Latin, Greek, CJK, emoji. (Not NUL, which the grammar sampler
/// reads as the end of a piece, nor an unassigned code point, which the tokenizer does not
/// round-trip: the grammar refuses both, which is safe, though its text allows them.)
pub fn tokenizable_justification(max_chars: usize) -> impl Strategy<Value = String> {
    prop::string::string_regex(&format!(
        "[A-Za-z][\t -z|~\\x{{a0}}-\\x{{24f}}\\x{{391}}-\\x{{3a1}}\\x{{3a3}}-\\x{{3c9}}\\x{{4e00}}-\\x{{9fff}}\\x{{1f600}}-\\x{{1f64f}}]{{0,{}}}",
        max_chars - 1
    ))
    .expect("a valid regex")
}

/// A valid answer with a line of at most `max_chars` characters, in v2's compact JSON or v1's.
pub fn valid_in(max_chars: usize, compact: bool) -> impl Strategy<Value = String> {
    answer(justification(max_chars), compact)
}

/// A valid answer after the line `why`, in v2's compact JSON or v1's.
pub fn answer(why: impl Strategy<Value = String>, compact: bool) -> impl Strategy<Value = String> {
    (why, prop::sample::select(LeverTool::ALPHA.to_vec())).prop_flat_map(move |(why, tool)| {
        let args = match tool {
            LeverTool::Keep | LeverTool::Reset => Just("{}".to_owned()).boxed(),
            _ => alpha_text(tool)
                .prop_map(|a| format!("{{\"alpha\": {a}}}"))
                .boxed(),
        };
        args.prop_map(move |args| written(&why, tool, &args, compact))
    })
}

/// The answer: the line `why`, then the call of `tool` with `args`, in v2's compact JSON or
/// v1's (a space after `:` and `,`).
fn written(why: &str, tool: LeverTool, args: &str, compact: bool) -> String {
    let json = format!("{{\"name\": \"{}\", \"arguments\": {args}}}", tool.name());
    let json = if compact {
        json.replace(": ", ":").replace(", ", ",")
    } else {
        json
    };
    format!("{why}\n{json}")
}

/// α written in any way a float (or not) can be, most often as the model would: a short
/// decimal near the ranges' ends, on either side.
pub fn any_alpha_text() -> impl Strategy<Value = String> {
    prop_oneof![
        3 => "0\\.[0-9]{1,3}",
        1 => any::<f64>().prop_map(|a| format!("{a}")),
        1 => any::<f64>().prop_map(|a| format!("{a:e}")),
        1 => any::<u64>().prop_map(|b| format!("{}", f64::from_bits(b))),
        1 => "-?[0-9]{0,3}(\\.[0-9]{0,20})?([eE][+-]?[0-9]{1,4})?",
        1 => prop::sample::select(vec![
            "0.4000000000000000001",
            "0.39999999999999999999",
            "1e400",
            "-1e400",
            "-0",
            "NaN",
            "Infinity",
            "\"0.5\"",
            "null",
            "[0.5]",
            "{}",
        ])
        .prop_map(str::to_owned),
    ]
}

/// A call line with any α ([`any_alpha_text`]), after a v1 line of at most 40 characters.
pub fn any_alpha_call() -> impl Strategy<Value = String> {
    any_alpha_call_in(justification(40), any_alpha_text(), false)
}

/// A call line of any of the five tools with the α `alpha` writes (keep and reset, which take
/// none, get one half the time), after the line `why`, in v2's compact JSON or v1's.
pub fn any_alpha_call_in(
    why: impl Strategy<Value = String>,
    alpha: impl Strategy<Value = String>,
    compact: bool,
) -> impl Strategy<Value = String> {
    (
        why,
        prop::sample::select(LeverTool::ALPHA.to_vec()),
        alpha,
        any::<bool>(),
    )
        .prop_map(move |(why, tool, a, bare)| {
            let args = if bare && tool.alpha_range().is_none() {
                "{}".to_owned()
            } else {
                format!("{{\"alpha\": {a}}}")
            };
            written(&why, tool, &args, compact)
        })
}

/// Anything: arbitrary text, a valid answer after edits, any α, deep nesting.
pub fn any_answer() -> impl Strategy<Value = String> {
    prop_oneof![
        2 => prop_inputs::any_text(TOKENS),
        4 => prop_inputs::mutated_text(valid(), TOKENS),
        2 => any_alpha_call(),
        1 => valid(),
        1 => (1usize..5000, prop::sample::select(vec![("[", "]"), ("{\"a\":", "}")]))
            .prop_map(|(n, (open, close))| format!("why\n{}", prop_inputs::deep(open, close, n))),
    ]
}
