//! The exit codes every ASTREA binary ends with, one table for `astrea`, `rl-controller`,
//! `llm-supervisor`, `astrea-lab` and `astrea-top` (README, "Exit codes"):
//!
//! | code | meaning |
//! |------|---------|
//! | 0    | done, or stopped cleanly on SIGTERM/SIGINT where stopping is the normal end (a service) |
//! | 1    | a run that failed (at run time, after it started) |
//! | 2    | bad command line or configuration: nothing was started |
//! | 3    | a resource is unavailable: model file, CPU, directory, binary; nothing was started |
//! | 130  | interrupted (SIGINT/SIGTERM) before a finite job finished; its finished parts are kept |
//!
//! An error carries its class by being wrapped in an [`ExitError`] (the [`Classify`] methods
//! do it); an error that is not wrapped is a run that failed. [`finish`] is every `main`'s
//! last line: it prints `program: error: …` once and returns the code.

use std::process::ExitCode;

/// Done.
pub const OK: u8 = 0;
/// A run that failed after it started.
pub const FAILED: u8 = 1;
/// Bad command line or configuration (clap's own code for a bad command line).
pub const USAGE: u8 = 2;
/// A resource is unavailable: model, CPU, directory, binary.
pub const UNAVAILABLE: u8 = 3;
/// Interrupted by SIGINT or SIGTERM before a finite job finished (128 + SIGINT).
pub const INTERRUPTED: u8 = 130;

/// The class of an error, which decides the exit code.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ExitClass {
    /// Bad command line or configuration: [`USAGE`].
    Usage,
    /// A resource is unavailable: [`UNAVAILABLE`].
    Unavailable,
}

impl ExitClass {
    /// The exit code of this class.
    pub fn code(self) -> u8 {
        match self {
            Self::Usage => USAGE,
            Self::Unavailable => UNAVAILABLE,
        }
    }
}

/// An error with the class that decides its exit code. Its message is the wrapped error's, and
/// its causes are the wrapped error's causes, so that `{:#}` of anything above it prints them all.
#[derive(Debug)]
#[expect(missing_docs)]
pub struct ExitError {
    pub class: ExitClass,
    /// What went wrong.
    pub error: anyhow::Error,
}

impl std::fmt::Display for ExitError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}", self.error)
    }
}

impl std::error::Error for ExitError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        self.error.chain().nth(1)
    }
}

/// Marks an error (or the error of a result) with its class.
pub trait Classify<T> {
    /// A bad command line or configuration (exit 2).
    fn usage(self) -> anyhow::Result<T>;
    /// An unavailable resource (exit 3).
    fn unavailable(self) -> anyhow::Result<T>;
}

impl<T, E: Into<anyhow::Error>> Classify<T> for Result<T, E> {
    fn usage(self) -> anyhow::Result<T> {
        self.map_err(|e| classified(ExitClass::Usage, e.into()))
    }
    fn unavailable(self) -> anyhow::Result<T> {
        self.map_err(|e| classified(ExitClass::Unavailable, e.into()))
    }
}

/// `error` marked with `class`; an error that already has a class keeps it (a missing model
/// found while checking the command line stays unavailable).
pub fn classified(class: ExitClass, error: anyhow::Error) -> anyhow::Error {
    if error.chain().any(|e| e.is::<ExitError>()) {
        return error;
    }
    anyhow::Error::new(ExitError { class, error })
}

/// A bad command line or configuration, from a message.
pub fn usage(message: impl std::fmt::Display) -> anyhow::Error {
    classified(ExitClass::Usage, anyhow::anyhow!("{message}"))
}

/// An unavailable resource, from a message.
pub fn unavailable(message: impl std::fmt::Display) -> anyhow::Error {
    classified(ExitClass::Unavailable, anyhow::anyhow!("{message}"))
}

/// The exit code of an error: its class's, or [`FAILED`] when it has none. A class found
/// anywhere in the chain counts (context added above it does not hide it).
pub fn code_of(error: &anyhow::Error) -> u8 {
    error
        .chain()
        .find_map(|e| e.downcast_ref::<ExitError>())
        .map_or(FAILED, |e| e.class.code())
}

/// What every `main` ends with: the code of `Ok`, or `program: error: <message>` on stderr
/// (once, with its causes: [`message`]) and the error's code.
pub fn finish(program: &str, result: anyhow::Result<ExitCode>) -> ExitCode {
    match result {
        Ok(code) => code,
        Err(err) => {
            eprintln!("{program}: error: {}", message(&err));
            ExitCode::from(code_of(&err))
        }
    }
}

/// An error and its causes, `: ` between them, each once: a cause whose text the message
/// already holds (an error that prints its source in its own message, as thiserror's
/// `{source}` does) is not repeated.
pub fn message(err: &anyhow::Error) -> String {
    let mut out = String::new();
    for cause in err.chain() {
        let text = cause.to_string();
        if out.contains(&text) {
            continue;
        }
        if !out.is_empty() {
            out.push_str(": ");
        }
        out.push_str(&text);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use anyhow::Context;

    #[test]
    fn a_class_survives_context_and_an_unclassified_error_is_a_failed_run() {
        let usage: anyhow::Result<()> = Err(std::io::Error::other("bad")).usage();
        let usage = usage.context("reading the config").unwrap_err();
        assert_eq!(code_of(&usage), USAGE);
        assert_eq!(format!("{usage:#}"), "reading the config: bad");
        assert_eq!(code_of(&unavailable("no model")), UNAVAILABLE);
        assert_eq!(code_of(&anyhow::anyhow!("the run died")), FAILED);
        let kept: anyhow::Result<()> = Err(unavailable("no model")).usage();
        assert_eq!(code_of(&kept.unwrap_err()), UNAVAILABLE);
    }

    /// Regression: a classified error printed only its own top line, so `bad spec f.toml`
    /// came without the parser's line, key and reason beneath it.
    #[test]
    fn a_classified_error_keeps_the_causes_beneath_it() {
        let parse: anyhow::Result<()> = Err(anyhow::anyhow!("unknown field `hourz`"));
        let e = parse
            .context("bad spec f.toml")
            .usage()
            .context("astrea headroom")
            .unwrap_err();
        assert_eq!(code_of(&e), USAGE);
        assert_eq!(
            message(&e),
            "astrea headroom: bad spec f.toml: unknown field `hourz`"
        );
        assert_eq!(e.chain().count(), 3, "{e:?}");
    }

    /// An error whose message already holds its source's (thiserror's `{source}`) prints it
    /// once, classified or not.
    #[test]
    fn a_cause_the_message_already_holds_is_printed_once() {
        #[derive(Debug, thiserror::Error)]
        #[error("cannot read plant config p.toml: {source}")]
        struct Read {
            source: std::io::Error,
        }
        let read = || Read {
            source: std::io::Error::other("No such file or directory"),
        };
        let want = "cannot read plant config p.toml: No such file or directory";
        assert_eq!(message(&anyhow::Error::new(read())), want);
        let classified: anyhow::Result<()> = Err(read()).usage();
        assert_eq!(message(&classified.unwrap_err()), want);
    }
}
