//! Smoke test: SmolLM2 (fetched by scripts/bootstrap) loads through llama-cpp-2 and generates.

use std::path::PathBuf;

#[test]
fn smollm2_loads_and_generates_tokens() {
    let model =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../models/SmolLM2-135M-Instruct.Q4_1.gguf");
    assert!(
        model.is_file(),
        "{} missing: run scripts/bootstrap",
        model.display()
    );
    let g = llm_supervisor::llama_check::generate_greedy(&model, "The capital of France is", 6, 1)
        .unwrap();
    assert!(
        g.prompt_tokens >= 4,
        "prompt tokenized to {} tokens",
        g.prompt_tokens
    );
    assert!(g.generated_tokens >= 1, "nothing generated");
    assert!(
        !g.text.trim().is_empty(),
        "generated text is blank: {:?}",
        g.text
    );
}

#[test]
fn a_missing_model_is_a_clear_error() {
    let err = llm_supervisor::llama_check::generate_greedy(
        std::path::Path::new("/nonexistent/model.gguf"),
        "x",
        1,
        1,
    )
    .unwrap_err();
    assert!(err.to_string().contains("does not exist"), "{err}");
}
