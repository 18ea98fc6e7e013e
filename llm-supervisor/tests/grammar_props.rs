//! Property tests of the answer grammar (`prompts/vN/tool_call.gbnf`) as llama.cpp's grammar
//! sampler sees it, against the real SmolLM2 vocabulary (fetched by scripts/bootstrap): any
//! text the grammar accepts is an answer the parser accepts, a known tool with α inside its
//! range, and every valid answer of the version is accepted. The same generators as
//! `tool_call_props.rs`; `make test` runs 256 cases per property with a fixed seed, `make fuzz`
//! the same properties with `PROPTEST_CASES` raised.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::PathBuf;
use std::sync::{Mutex, MutexGuard, OnceLock};

use llm_supervisor::backend::llama::{LlamaConfig, LlamaEngine};
use llm_supervisor::grammar::ToolGrammar;
use llm_supervisor::prompt::{PromptSet, PromptVersion};
use llm_supervisor::tool_call::{in_range, parse_answer};
use prop_inputs::Reached;
use proptest::prelude::*;

/// The generators of answers (shared with `tool_call_props.rs`).
#[path = "support/answers.rs"]
#[allow(dead_code)]
mod answers;

fn engine() -> &'static LlamaEngine {
    static ENGINE: OnceLock<LlamaEngine> = OnceLock::new();
    ENGINE.get_or_init(|| {
        let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
            .join("../models/SmolLM2-135M-Instruct.Q4_1.gguf");
        assert!(
            path.is_file(),
            "{} missing: run scripts/bootstrap",
            path.display()
        );
        LlamaEngine::load(LlamaConfig {
            model: path,
            ..LlamaConfig::default()
        })
        .unwrap()
    })
}

/// One grammar per version, used by one test at a time.
fn grammar(v: PromptVersion) -> MutexGuard<'static, ToolGrammar> {
    static GRAMMARS: OnceLock<Vec<Mutex<ToolGrammar>>> = OnceLock::new();
    let all = GRAMMARS.get_or_init(|| {
        PromptVersion::ALL
            .iter()
            .map(|&v| {
                let gbnf = PromptSet::new(v).unwrap().grammar().to_owned();
                Mutex::new(ToolGrammar::new(engine().model(), &gbnf).unwrap())
            })
            .collect()
    });
    let i = PromptVersion::ALL.iter().position(|&x| x == v).unwrap();
    all[i].lock().unwrap_or_else(|e| e.into_inner())
}

/// The longest justification line of each version.
fn max_line(v: PromptVersion) -> usize {
    match v {
        PromptVersion::V1 => 80,
        PromptVersion::V2 => 32,
    }
}

fn version() -> impl Strategy<Value = PromptVersion> {
    prop::sample::select(PromptVersion::ALL.to_vec())
}

/// Valid answers of `v` (its line length and its JSON spacing), after edits.
fn mutated_valid(v: PromptVersion) -> impl Strategy<Value = String> {
    prop_inputs::mutated_text(
        answers::valid_in(max_line(v), v == PromptVersion::V2),
        answers::TOKENS,
    )
}

/// The text the supervisor would read had the model generated `text`'s tokens.
fn detokenized(text: &str) -> Vec<u8> {
    let vocab = engine().model().vocab();
    vocab
        .tokenize(text.as_bytes(), false, false)
        .into_iter()
        .flat_map(|t| vocab.token_to_piece(t, false, None))
        .collect()
}

/// Whatever the grammar accepts, the parser accepts: a known tool, α inside its range, one
/// line of justification no longer than the version allows. What the grammar judges is the
/// text's tokens, and what the supervisor parses is their pieces put back together
/// (`backend/llama.rs`), which for a few inputs (an unassigned code point) is not the text.
/// Both the accepted and the refused branch must be reached by one case in twenty (about 12%
/// are accepted), so the property cannot pass on a grammar, or a generator, that accepts nothing.
#[test]
fn what_the_grammar_accepts_is_a_valid_answer() {
    let cases = version().prop_flat_map(|v| {
        let why = answers::tokenizable_justification(max_line(v));
        // α as the grammar writes it, on both sides of the ranges' ends, or anything.
        let alpha = prop_oneof![4 => "0\\.[0-9]{1,2}", 1 => answers::any_alpha_text()];
        let probe = answers::any_alpha_call_in(why, alpha, v == PromptVersion::V2);
        (
            Just(v),
            prop_oneof![2 => answers::any_answer(), 2 => mutated_valid(v), 4 => probe],
        )
    });
    prop_inputs::run_reaching(0xA57_0003, &cases, 0.05, |(v, text)| {
        if !grammar(v).accepts(engine().model(), &text) {
            return Ok(Reached::Refused);
        }
        let seen = String::from_utf8(detokenized(&text));
        prop_assert!(
            seen.is_ok(),
            "{v} accepts {text:?}, whose pieces are not UTF-8"
        );
        let seen = seen.unwrap();
        let a = parse_answer(&seen, 0.3);
        prop_assert!(
            a.is_ok(),
            "{v} accepts {seen:?}, the parser refuses it: {a:?}"
        );
        let a = a.unwrap();
        prop_assert!(in_range(a.tool, a.alpha), "{v} accepts {seen:?}");
        let line = seen.split_once('\n').unwrap().0;
        prop_assert!(line.chars().count() <= max_line(v), "{v} accepts {seen:?}");
        Ok(Reached::Accepted)
    });
}

proptest! {
    #![proptest_config(prop_inputs::config(0xA57_0003))]

    /// Every valid answer of a version is accepted by its grammar (with a line the tokenizer
    /// takes as written, see `tokenizable_justification`).
    #[test]
    fn the_grammar_accepts_every_valid_answer(
        (v, text) in version().prop_flat_map(|v| {
            let why = answers::tokenizable_justification(max_line(v));
            (Just(v), answers::answer(why, v == PromptVersion::V2))
        }),
    ) {
        prop_assert!(grammar(v).accepts(engine().model(), &text), "{v} refuses {text:?}");
    }
}
