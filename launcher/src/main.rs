//! `astrea` binary: see [`launcher::cli`].

use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    let cli = launcher::cli::Cli::parse();
    match launcher::cli::run(cli) {
        Ok(code) => code,
        Err(err) => {
            eprintln!("astrea: error: {}", ipc_types::exit::message(&err));
            ExitCode::FAILURE
        }
    }
}
