//! `rl-controller` binary: see [`rl_controller::cli`].

use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    let cli = rl_controller::cli::Cli::parse();
    ipc_types::exit::finish("rl-controller", rl_controller::cli::run(cli))
}
