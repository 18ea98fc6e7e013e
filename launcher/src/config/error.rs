//! [`ConfigError`], the ways a config file can be refused, and [`placed`], which turns a toml
//! error into one that names the file, the dotted key, the value as written and the line and
//! column (found by walking the parsed document for the key or value under toml's span).

use std::ops::Range;
use std::path::{Path, PathBuf};

use toml::de::{DeTable, DeValue};

use super::values::IS_NOT_ONE_OF;

/// A configuration that cannot be used. Nothing has been spawned when this is returned.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file cannot be read.
    #[error("cannot read the config file {path}: {source}")]
    #[expect(missing_docs)]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    /// Not valid TOML (or an error toml could not place on a key).
    #[error("bad config file {path}: {message}")]
    #[expect(missing_docs)]
    Parse {
        path: PathBuf,
        /// toml's message, with line and column.
        message: String,
    },
    /// A key the file may not have (a misspelt or unknown key).
    #[error("{path}: {key}: {message} (line {line}, column {column})")]
    #[expect(missing_docs)]
    BadKey {
        path: PathBuf,
        /// The dotted TOML path, e.g. `controller.nicenes`.
        key: String,
        /// What is wrong, e.g. toml's "unknown field" with the keys allowed there.
        message: String,
        /// 1-based line of the key.
        line: usize,
        /// 1-based column of the key.
        column: usize,
    },
    /// A value not allowed for its key: `test.toml: controller.mode = "supervized" is not one
    /// of: auto, supervised (line 2, column 8)`.
    #[error("{path}: {key} = {value} {reason} (line {line}, column {column})")]
    #[expect(missing_docs)]
    BadValue {
        path: PathBuf,
        /// The dotted TOML path, e.g. `controller.mode`.
        key: String,
        /// The value as written in the file (strings with their quotes).
        value: String,
        /// Why it is refused and what is allowed, reading on from the value: `is not one of:
        /// auto, supervised`.
        reason: String,
        /// 1-based line of the value.
        line: usize,
        /// 1-based column of the value.
        column: usize,
    },
    /// The fail-safe's sysfs root holds no CPU tree.
    #[error(
        "failsafe.sysfs_root {root}: {root}/{} is not a directory (the root holds sys/: / on \
         the payload)",
        thermal_plant::sysfs::CPU_DIR
    )]
    #[expect(missing_docs)]
    NoSysfsTree { root: std::path::PathBuf },
    /// A pinned or managed CPU this launcher may not run on (or that does not exist).
    #[error(
        "{field}: CPU {cpu} is not available on this machine (available: {available:?}); \
         fix the list or run on the payload"
    )]
    #[expect(missing_docs)]
    NoSuchCpu {
        /// Which setting named it.
        field: &'static str,
        cpu: usize,
        /// The CPUs this process may use.
        available: Vec<usize>,
    },
    /// The supervisor's model file is missing.
    #[error(
        "supervisor.model: {path} does not exist; run scripts/bootstrap to fetch SmolLM2, or \
         point it at a GGUF file"
    )]
    MissingModel {
        /// The path as configured.
        path: PathBuf,
    },
    /// A binary to spawn is missing.
    #[error("{name} not found at {path}: build it with `cargo build --release` or set bin_dir")]
    MissingBinary {
        /// Program name.
        name: String,
        /// Where it was looked for.
        path: PathBuf,
    },
    /// The log directory cannot be created or written: `at`, the directory itself or its
    /// nearest existing ancestor, is not a directory, or this process may not write in it.
    #[error("log_dir {path}: {reason}; point log_dir at a directory the launcher may create")]
    LogDir {
        /// The path as configured.
        path: PathBuf,
        /// What is wrong, naming the path at fault.
        reason: String,
    },
    /// A value out of its range.
    #[error("{field}: {message}")]
    Invalid {
        /// The setting, as its dotted TOML path.
        field: String,
        /// What is wrong with it.
        message: String,
    },
    /// The service prefix is not usable.
    #[error("prefix: {0}")]
    Prefix(#[from] ipc_types::services::ServicePrefixError),
}

impl ConfigError {
    /// The exit code (`ipc_types::exit`): what the machine lacks (a CPU, a binary, the model,
    /// a log directory it can create) is unavailable (3), everything else a bad configuration (2).
    pub fn exit_code(&self) -> u8 {
        match self {
            Self::NoSuchCpu { .. }
            | Self::NoSysfsTree { .. }
            | Self::MissingModel { .. }
            | Self::MissingBinary { .. }
            | Self::LogDir { .. } => ipc_types::exit::UNAVAILABLE,
            _ => ipc_types::exit::USAGE,
        }
    }
}

/// Where in the document a toml error points.
enum Spot {
    /// At a key (e.g. an unknown one).
    Key(String),
    /// At the value of a key.
    Value(String),
}

/// A toml error as a [`ConfigError`]: placed on its key when its span lies on one, else toml's
/// own message (a syntax error, with line, column and the line itself).
pub(super) fn placed(text: &str, path: &Path, e: &toml::de::Error) -> ConfigError {
    let spot = e.span().and_then(|at| {
        let doc = DeTable::parse(text).ok()?;
        locate(doc.get_ref(), "", &at).map(|spot| (spot, at))
    });
    let Some((spot, at)) = spot else {
        return ConfigError::Parse {
            path: path.to_path_buf(),
            message: e.to_string(),
        };
    };
    let (line, column) = line_column(text, at.start);
    let message = e.message().trim().to_owned();
    match spot {
        Spot::Key(key) => ConfigError::BadKey {
            path: path.to_path_buf(),
            key,
            message,
            line,
            column,
        },
        Spot::Value(key) => ConfigError::BadValue {
            path: path.to_path_buf(),
            key,
            value: text
                .get(at)
                .unwrap_or_default()
                .split_whitespace()
                .collect::<Vec<_>>()
                .join(" "),
            reason: if message.starts_with(IS_NOT_ONE_OF) {
                message
            } else {
                format!("is not valid: {message}")
            },
            line,
            column,
        },
    }
}

/// The key or value of `table` (whose keys are under `prefix`) that covers the span `at`.
fn locate(table: &DeTable<'_>, prefix: &str, at: &Range<usize>) -> Option<Spot> {
    let covers =
        |span: Range<usize>| span.start < span.end && span.start <= at.start && at.end <= span.end;
    for (k, v) in table.iter() {
        let key = if prefix.is_empty() {
            k.get_ref().to_string()
        } else {
            format!("{prefix}.{}", k.get_ref())
        };
        if covers(k.span()) {
            return Some(Spot::Key(key));
        }
        let inner = match v.get_ref() {
            DeValue::Table(t) => locate(t, &key, at),
            DeValue::Array(items) => items.iter().enumerate().find_map(|(i, item)| {
                let key = format!("{key}[{i}]");
                match item.get_ref() {
                    DeValue::Table(t) => locate(t, &key, at),
                    _ => covers(item.span()).then_some(Spot::Value(key)),
                }
            }),
            _ => None,
        };
        if inner.is_some() {
            return inner;
        }
        if covers(v.span()) {
            return Some(Spot::Value(key));
        }
    }
    None
}

/// 1-based line and column (in characters) of byte `offset` of `text`.
fn line_column(text: &str, offset: usize) -> (usize, usize) {
    let before = text.get(..offset).unwrap_or(text);
    let this_line = before.rsplit('\n').next().unwrap_or_default();
    (
        before.matches('\n').count() + 1,
        this_line.chars().count() + 1,
    )
}
