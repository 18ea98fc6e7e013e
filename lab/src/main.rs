//! `astrea-lab` binary: see [`lab::cli`].

use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    let cli = lab::cli::Cli::parse();
    match lab::cli::run(cli) {
        Ok(code) => code,
        Err(err) => {
            eprintln!("{}: error: {err:#}", lab::cli::invoked_name());
            ExitCode::FAILURE
        }
    }
}
