//! `astrea` binary: see [`launcher::cli`].

use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    let cli = launcher::cli::Cli::parse();
    ipc_types::exit::finish("astrea", launcher::cli::run(cli))
}
