//! `llm-supervisor` binary: see [`llm_supervisor::cli`].

use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    let cli = llm_supervisor::cli::Cli::parse();
    ipc_types::exit::finish("llm-supervisor", llm_supervisor::cli::run(cli))
}
