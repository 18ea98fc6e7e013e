//! `astrea-lab` binary: see [`lab::cli`].

use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    let cli = lab::cli::Cli::parse();
    ipc_types::exit::finish(&lab::cli::invoked_name(), lab::cli::run(cli))
}
