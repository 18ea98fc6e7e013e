//! The smallest proof that llama.cpp is linked and runs a GGUF model: load it, feed a prompt,
//! generate a few tokens greedily. Used by `llm-supervisor self-test` and the smoke test.

use std::num::NonZeroU32;
use std::path::Path;

use llama_cpp_2::context::params::LlamaContextParams;
use llama_cpp_2::llama_batch::LlamaBatch;
use llama_cpp_2::model::LlamaModel;
use llama_cpp_2::model::params::LlamaModelParams;
use llama_cpp_2::sampling::LlamaSampler;

use crate::backend::llama_runtime::{model_file_problem, runtime};

/// Why the check failed.
#[derive(Debug, thiserror::Error)]
pub enum LlamaCheckError {
    /// The path is not a usable model file (see [`model_file_problem`]).
    #[error("{0}")]
    Missing(String),
    /// llama.cpp refused the file or failed while running it.
    #[error("llama.cpp: {0}")]
    Llama(String),
}

fn llama<E: std::fmt::Display>(what: &'static str) -> impl FnOnce(E) -> LlamaCheckError {
    move |e| LlamaCheckError::Llama(format!("{what}: {e}"))
}

/// What the check produced.
#[derive(Debug, Clone)]
#[expect(missing_docs)]
pub struct Generated {
    pub prompt_tokens: usize,
    pub generated_tokens: usize,
    /// The generated text.
    pub text: String,
}

/// Loads `model_path` and greedily generates up to `max_tokens` tokens after `prompt`.
pub fn generate_greedy(
    model_path: &Path,
    prompt: &str,
    max_tokens: usize,
    threads: i32,
) -> Result<Generated, LlamaCheckError> {
    if let Some(problem) = model_file_problem(model_path) {
        return Err(LlamaCheckError::Missing(problem));
    }
    let backend = runtime().map_err(llama("backend init"))?;
    let model = LlamaModel::load_from_file(backend, model_path, &LlamaModelParams::default())
        .map_err(llama("loading the model"))?;
    let params = LlamaContextParams::default()
        .with_n_ctx(NonZeroU32::new(512))
        .with_n_threads(threads)
        .with_n_threads_batch(threads);
    let mut ctx = model
        .new_context(backend, params)
        .map_err(llama("creating a context"))?;
    let vocab = model.vocab();
    let tokens = vocab.tokenize(prompt.as_bytes(), true, true);
    if tokens.is_empty() {
        return Err(LlamaCheckError::Llama(
            "the prompt tokenized to nothing".into(),
        ));
    }
    let mut batch = LlamaBatch::new(512, 1);
    let last = tokens.len() - 1;
    for (i, t) in tokens.iter().enumerate() {
        batch
            .add(*t, i as i32, &[0], i == last)
            .map_err(llama("filling the batch"))?;
    }
    ctx.decode(&mut batch)
        .map_err(llama("decoding the prompt"))?;
    let mut sampler = LlamaSampler::greedy();
    let mut pos = tokens.len() as i32;
    let mut bytes = Vec::new();
    let mut generated = 0;
    while generated < max_tokens {
        let token = sampler.sample(&ctx, batch.n_tokens() - 1);
        sampler.accept(token);
        if vocab.is_eog(token) {
            break;
        }
        generated += 1;
        bytes.extend(vocab.token_to_piece(token, false, None));
        batch.clear();
        batch
            .add(token, pos, &[0], true)
            .map_err(llama("filling the batch"))?;
        pos += 1;
        ctx.decode(&mut batch).map_err(llama("decoding"))?;
    }
    Ok(Generated {
        prompt_tokens: tokens.len(),
        generated_tokens: generated,
        text: String::from_utf8_lossy(&bytes).into_owned(),
    })
}
