//! llm-supervisor: ASTREA's advisory half. It collects episode summaries over a window of
//! mission time, asks a backend (a local LLM through llama.cpp, an OpenAI-compatible server,
//! the prompt's rules as code, a random control or a scripted mock) for a new SAC entropy
//! coefficient α (or another lever's value), and publishes one decision per window.
//! The controller checks every decision itself; nothing here is trusted on the other side.
//!
//! Map: [`window`] (summaries into windows), [`schedule`] (which windows are decided: restart
//! recovery, empty windows, no pile-up), [`worker`] (the inference thread), [`supervisor`] (the
//! iceoryx2 loop), [`prompt`] and [`grammar`] (what the model sees and may answer, from
//! `prompts/`), [`lever_tools`] (the tools and grammar of the levers beyond α), [`tool_call`]
//! (parsing the answer), [`backend`] (llama, openai, rules, random, mock), [`eval`] (decision
//! quality and speed), [`cli`].
//!
//! The binary is thin ([`cli::run`]); everything is reachable from tests through this library.
#![deny(missing_docs)]

pub mod backend;
pub mod cli;
pub mod eval;
pub mod grammar;
pub mod lever_tools;
pub mod llama_check;
pub mod ports;
pub mod prompt;
pub mod schedule;
pub mod supervisor;
pub mod tool_call;
pub mod window;
pub mod worker;
