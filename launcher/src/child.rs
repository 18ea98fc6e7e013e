//! Child processes the launcher owns: spawn with a log file, stop with SIGTERM then SIGKILL,
//! and always reap (an unreaped child is a zombie that still holds iceoryx2 resources).

use std::fs::File;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use nix::sys::signal::{Signal, kill};
use nix::unistd::Pid;

/// A failure to start or stop a child.
#[derive(Debug, thiserror::Error)]
pub enum ChildError {
    /// The executable is not where it should be.
    #[error(
        "{name} not found at {path}: build it with `cargo build --release` or set ASTREA_BIN_DIR"
    )]
    NotFound {
        /// Program name.
        name: String,
        /// Where it was looked for.
        path: PathBuf,
    },
    /// The log file cannot be created.
    #[error("cannot create log file {path}: {source}")]
    #[expect(missing_docs)]
    Log {
        /// Log path.
        path: PathBuf,
        source: std::io::Error,
    },
    /// `spawn` failed.
    #[error("cannot start {name}: {source}")]
    #[expect(missing_docs)]
    Spawn {
        /// Program name.
        name: String,
        source: std::io::Error,
    },
    /// `waitpid` failed.
    #[error("cannot wait for {name}: {source}")]
    #[expect(missing_docs)]
    Wait {
        /// Program name.
        name: String,
        source: std::io::Error,
    },
}

/// Directory of ASTREA's binaries: `$ASTREA_BIN_DIR`, or the directory of this executable.
pub fn bin_dir() -> PathBuf {
    if let Some(dir) = std::env::var_os("ASTREA_BIN_DIR") {
        return PathBuf::from(dir);
    }
    std::env::current_exe()
        .ok()
        .and_then(|p| p.parent().map(Path::to_path_buf))
        .unwrap_or_else(|| PathBuf::from("."))
}

/// Path of a sibling binary, checked to exist.
pub fn sibling(name: &str) -> Result<PathBuf, ChildError> {
    let path = bin_dir().join(name);
    if path.is_file() {
        Ok(path)
    } else {
        Err(ChildError::NotFound {
            name: name.to_owned(),
            path,
        })
    }
}

/// The bytes `path` holds from `offset` on (what the current child wrote to its log), as
/// text; empty if the file cannot be read.
pub fn read_from(path: &Path, offset: u64) -> String {
    use std::io::{Read, Seek, SeekFrom};
    let mut text = Vec::new();
    if let Ok(mut f) = File::open(path)
        && f.seek(SeekFrom::Start(offset)).is_ok()
    {
        let _ = f.take(1 << 20).read_to_end(&mut text);
    }
    String::from_utf8_lossy(&text).into_owned()
}

/// Why a child stopped, in its own words: its `name: error: …` lines (every ASTREA binary
/// ends with one, `ipc_types::exit::finish`) and clap's `error: …` lines, else the messages
/// of its JSON log lines at error level, else its last lines; at most the last three.
pub fn error_lines(output: &str, name: &str) -> Vec<String> {
    const KEEP: usize = 3;
    let prefix = format!("{name}: error: ");
    let last = |v: Vec<String>| v[v.len().saturating_sub(KEEP)..].to_vec();
    let lines: Vec<&str> = output
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty())
        .collect();
    // An own error line with the plain lines that continue it (a multi-line message).
    let mut own: Vec<String> = Vec::new();
    for l in &lines {
        if let Some(m) = l
            .strip_prefix(&prefix)
            .or_else(|| l.strip_prefix("error: "))
        {
            own.push(m.to_owned());
        } else if let Some(m) = own.last_mut()
            && !l.starts_with('{')
        {
            m.push(' ');
            m.push_str(l);
        }
    }
    if !own.is_empty() {
        return last(own);
    }
    let logged: Vec<String> = lines
        .iter()
        .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
        .filter(|v| v["level"] == "ERROR")
        .map(|v| match (v["message"].as_str(), v["error"].as_str()) {
            (Some(m), Some(e)) => format!("{m}: {e}"),
            (Some(m), None) => m.to_owned(),
            _ => v.to_string(),
        })
        .collect();
    if !logged.is_empty() {
        return last(logged);
    }
    last(lines.iter().map(|l| (*l).to_owned()).collect())
}

/// A running child with its name, for logs.
#[derive(Debug)]
pub struct ManagedChild {
    name: String,
    child: Child,
}

impl ManagedChild {
    /// Starts `program args…` with stdout and stderr written to `log` (truncated).
    pub fn spawn(
        name: &str,
        program: &Path,
        args: &[String],
        log: &Path,
    ) -> Result<Self, ChildError> {
        Self::spawn_with(name, program, args, log, false, |_| {})
    }

    /// Starts `program args…` with stdout and stderr going to `log` (appended when `append`,
    /// so a restarted child continues the same file), after `configure` has set up the
    /// command (environment, a pre-exec hook).
    pub fn spawn_with(
        name: &str,
        program: &Path,
        args: &[String],
        log: &Path,
        append: bool,
        configure: impl FnOnce(&mut Command),
    ) -> Result<Self, ChildError> {
        let log_err = |source| ChildError::Log {
            path: log.to_path_buf(),
            source,
        };
        let out = if append {
            File::options().create(true).append(true).open(log)
        } else {
            File::create(log)
        }
        .map_err(log_err)?;
        let err = out.try_clone().map_err(log_err)?;
        let mut cmd = Command::new(program);
        cmd.args(args).stdin(Stdio::null()).stdout(out).stderr(err);
        // systemd's notification socket is the launcher's alone.
        for var in crate::notify::ENV_VARS {
            cmd.env_remove(var);
        }
        configure(&mut cmd);
        let child = cmd.spawn().map_err(|source| ChildError::Spawn {
            name: name.to_owned(),
            source,
        })?;
        Ok(Self {
            name: name.to_owned(),
            child,
        })
    }

    /// SIGKILL (works on a stopped process too) and reap.
    pub fn kill(mut self) -> Result<ExitStatus, ChildError> {
        if let Some(status) = self.try_wait()? {
            return Ok(status);
        }
        // ESRCH if it exited meanwhile: the wait below reaps it either way.
        let _ = self.child.kill();
        self.child.wait().map_err(|source| ChildError::Wait {
            name: self.name.clone(),
            source,
        })
    }

    /// The child's pid.
    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    /// The child's name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Reaps the child if it has exited.
    pub fn try_wait(&mut self) -> Result<Option<ExitStatus>, ChildError> {
        self.child.try_wait().map_err(|source| ChildError::Wait {
            name: self.name.clone(),
            source,
        })
    }

    /// Sends SIGTERM, waits up to `grace`, then SIGKILL; always reaps. Returns the exit status
    /// and whether SIGKILL was needed.
    pub fn stop(mut self, grace: Duration) -> Result<(ExitStatus, bool), ChildError> {
        if let Some(status) = self.try_wait()? {
            return Ok((status, false));
        }
        if let Ok(pid) = i32::try_from(self.child.id()) {
            // The child may exit between try_wait and kill; ESRCH is harmless then. A stopped
            // (SIGSTOP) child acts on SIGTERM only once continued: SIGCONT goes first, so the
            // SIGTERM is the last signal it receives (iceoryx2 keeps only the last one; the
            // children also keep their own sticky flag, `ipc_types::termination`).
            let _ = kill(Pid::from_raw(pid), Signal::SIGCONT);
            let _ = kill(Pid::from_raw(pid), Signal::SIGTERM);
        }
        let deadline = Instant::now() + grace;
        while Instant::now() < deadline {
            if let Some(status) = self.try_wait()? {
                return Ok((status, false));
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        let _ = self.child.kill();
        let status = self.child.wait().map_err(|source| ChildError::Wait {
            name: self.name.clone(),
            source,
        })?;
        Ok((status, true))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_childs_own_error_line_is_preferred_to_its_logs_and_json_errors_to_other_lines() {
        let out = "{\"level\":\"INFO\",\"message\":\"started\"}\n\
                   {\"level\":\"ERROR\",\"message\":\"cannot start\",\"error\":\"no model\"}\n\
                   llm-supervisor: error: model file m.gguf does not exist\n";
        assert_eq!(
            error_lines(out, "llm-supervisor"),
            ["model file m.gguf does not exist"]
        );
        let logged = "{\"level\":\"INFO\",\"message\":\"started\"}\n\
                      {\"level\":\"ERROR\",\"message\":\"cannot start\",\"error\":\"no model\"}\n";
        assert_eq!(
            error_lines(logged, "llm-supervisor"),
            ["cannot start: no model"]
        );
        let plain = "a\nb\nc\nd\n\n";
        assert_eq!(error_lines(plain, "x"), ["b", "c", "d"]);
    }
}
