//! Decision backends: given a closed window, recommend α through one of the five tools.

pub mod mock;

use ipc_types::AlphaTool;

use crate::window::WindowStats;

/// One recommendation, before it is stamped with a window and a latency.
#[derive(Debug, Clone, PartialEq)]
pub struct Recommendation {
    /// Tool called.
    pub tool: AlphaTool,
    /// α argument (for Keep: the current α).
    pub alpha: f64,
    /// One line of justification.
    pub justification: String,
    /// Prompt tokens processed (LLM backends only).
    pub prompt_tokens: u32,
    /// Tokens generated (LLM backends only).
    pub generated_tokens: u32,
    /// Prompt processing rate, tokens/s.
    pub prompt_tokens_per_s: f32,
    /// Generation rate, tokens/s.
    pub gen_tokens_per_s: f32,
}

impl Recommendation {
    /// A recommendation with no token accounting (non-LLM backends).
    pub fn plain(tool: AlphaTool, alpha: f64, justification: impl Into<String>) -> Self {
        Self {
            tool,
            alpha,
            justification: justification.into(),
            prompt_tokens: 0,
            generated_tokens: 0,
            prompt_tokens_per_s: 0.0,
            gen_tokens_per_s: 0.0,
        }
    }
}

/// A failure of a backend to produce a recommendation for one window.
#[derive(Debug, thiserror::Error)]
pub enum BackendError {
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
}
