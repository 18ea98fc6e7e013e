//! The error of a plant configuration, in a file of its own: [`crate::config`] (the whole
//! [`SimConfig`](crate::SimConfig)) and the files of its parts ([`crate::environment`],
//! [`crate::episode`]) all report through it, so none of them needs another's file for it.

/// Errors loading or validating a [`SimConfig`](crate::SimConfig).
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The configuration file could not be read.
    #[error("cannot read plant config {path}: {source}")]
    #[expect(missing_docs)]
    Read {
        path: std::path::PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The TOML is malformed or names an unknown field or a wrong type.
    #[error("invalid plant config{}: {source}", path.as_ref().map(|p| format!(" {}", p.display())).unwrap_or_default())]
    Parse {
        /// The file, when loaded from one.
        path: Option<std::path::PathBuf>,
        /// The TOML error (it names the offending key).
        source: toml::de::Error,
    },
    /// A value is out of its physical range.
    #[error("invalid plant config: `{field}` {reason}")]
    Invalid {
        /// The offending field, as a TOML path.
        field: &'static str,
        /// What is wrong with it.
        reason: String,
    },
}
