//! Decision backends: given a closed window, recommend α through one of the five tools.
//!
//! - [`llama`]: a local GGUF model through llama.cpp, its answer forced by a grammar (on
//!   [`llama_runtime`], llama.cpp's runtime and the model-file check it shares with
//!   [`crate::llama_check`]);
//! - [`rules`]: the system prompt's rules as code;
//! - [`mock`]: scripted decisions, for CI and fault tests;
//! - [`random`]: the content-free control (uniform tool, uniform α in its range, seeded);
//! - [`openai`]: any OpenAI-compatible chat-completions server, the answer forced by a JSON
//!   schema and checked as the local model's.
//!
//! Backends run on the supervisor's worker thread ([`crate::worker`]), never in its main loop.

pub mod llama;
pub mod llama_runtime;
pub mod mock;
pub mod openai;
pub mod prompt_cache;
pub mod random;
pub mod rules;

use ipc_types::LeverTool;

use crate::window::WindowStats;

/// One recommendation, before it is stamped with a window and a latency.
#[derive(Debug, Clone, PartialEq)]
pub struct Recommendation {
    /// Tool called.
    pub tool: LeverTool,
    /// α argument (for Keep: the current α).
    pub alpha: f64,
    /// One line of justification.
    pub justification: String,
    /// Prompt tokens processed for this decision (LLM backends only; with the cached prefix,
    /// only the tokens after it).
    pub prompt_tokens: u32,
    /// Tokens the model sampled one by one (LLM backends only).
    pub generated_tokens: u32,
    /// Tokens the grammar forced (the only possible continuation), evaluated in one batch
    /// without sampling (LLM backends only).
    pub forced_tokens: u32,
    /// Prompt processing rate, tokens/s.
    pub prompt_tokens_per_s: f32,
    /// Generation rate (sampled tokens over the time of their decode and sampling), tokens/s.
    pub gen_tokens_per_s: f32,
}

impl Recommendation {
    /// A recommendation with no token accounting (non-LLM backends).
    pub fn plain(tool: LeverTool, alpha: f64, justification: impl Into<String>) -> Self {
        Self {
            tool,
            alpha,
            justification: justification.into(),
            prompt_tokens: 0,
            generated_tokens: 0,
            forced_tokens: 0,
            prompt_tokens_per_s: 0.0,
            gen_tokens_per_s: 0.0,
        }
    }
}

/// A failure of a backend.
#[derive(Debug, thiserror::Error)]
pub enum BackendError {
    /// The model file is missing or llama.cpp cannot load it: fatal at start (exit code
    /// [`crate::cli::EXIT_MODEL_UNAVAILABLE`]).
    #[error("model unavailable: {0}")]
    ModelUnavailable(String),
    /// The backend failed for this window; the supervisor logs it and carries on.
    #[error("backend failed: {0}")]
    Failed(String),
}

/// Something that turns a window into a recommendation.
pub trait Backend {
    /// Short name for logs (`mock`, `rules`, `llama`).
    fn name(&self) -> &'static str;
    /// Recommends α for a closed, non-empty window.
    fn recommend(&mut self, window: &WindowStats) -> Result<Recommendation, BackendError>;
    /// The same decision with nothing reused from earlier decisions (for `eval`'s uncached
    /// latency); backends that cache nothing answer as [`Backend::recommend`].
    fn recommend_uncached(&mut self, window: &WindowStats) -> Result<Recommendation, BackendError> {
        self.recommend(window)
    }
}
