//! `rl-controller` binary: see [`rl_controller::cli`].

use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    let cli = rl_controller::cli::Cli::parse();
    match rl_controller::cli::run(cli) {
        Ok(code) => code,
        Err(err) => {
            eprintln!("rl-controller: error: {err:#}");
            ExitCode::FAILURE
        }
    }
}
