//! llm-supervisor: ASTREA's advisory half. It collects episode summaries over a window of
//! mission time, asks a backend (a local LLM through llama.cpp, the prompt's rules as code, or
//! a scripted mock) for a new SAC entropy coefficient α, and publishes one decision per window.
//! The controller checks every decision itself; nothing here is trusted on the other side.
//!
//! The binary is thin ([`cli::run`]); everything is reachable from tests through this library.
#![deny(missing_docs)]

pub mod backend;
pub mod cli;
pub mod llama_check;
pub mod supervisor;
pub mod window;
