//! `llm-supervisor` binary: see [`llm_supervisor::cli`].

use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    let cli = llm_supervisor::cli::Cli::parse();
    match llm_supervisor::cli::run(cli) {
        Ok(code) => code,
        Err(err) => {
            eprintln!("llm-supervisor: error: {err:#}");
            ExitCode::FAILURE
        }
    }
}
