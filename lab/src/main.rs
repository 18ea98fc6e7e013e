//! `astrea-lab` binary: see [`lab::cli`].

use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    quiet_on_a_closed_pipe();
    let cli = lab::cli::Cli::parse();
    ipc_types::exit::finish(&lab::cli::invoked_name(), lab::cli::run(cli))
}

/// A Rust program ignores SIGPIPE, so printing into a pipe whose reader has gone
/// (`astrea headroom --plan | head`) is an error that `print!` turns into a panic. The lab's
/// commands print reports and plans that are read through pipes, and write to no pipe of their
/// own (their runs' output goes to files): the default disposition ends the process quietly
/// there, as `head`'s other writers expect. The runs it starts set their own (Rust's) again.
fn quiet_on_a_closed_pipe() {
    use nix::sys::signal::{SigHandler, Signal, signal};
    // SAFETY: first thing in `main`, before any thread exists; SIG_DFL installs no handler.
    let _ = unsafe { signal(Signal::SIGPIPE, SigHandler::SigDfl) };
}
