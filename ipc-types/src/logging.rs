//! Structured logs on stderr, the same for every ASTREA process: human-readable text by
//! default, JSON lines (`--log-format json`) for the launcher, the tests and log collectors.
//! Behind the `logging` feature so that readers of the messages need not pull it in.

use clap::ValueEnum;
use tracing_subscriber::EnvFilter;

/// How log records are written.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum, Default)]
pub enum LogFormat {
    /// One human-readable line per record.
    #[default]
    Text,
    /// One JSON object per line (`timestamp`, `level`, `fields`, `target`, `span`).
    Json,
}

/// Default filter: ASTREA at `info`; llama.cpp's chatty load-time logs only from `warn`.
pub const DEFAULT_FILTER: &str = "info,llama-cpp-2=warn,llama_cpp_2=error";

/// Installs the global subscriber. The filter comes from `RUST_LOG` (default [`DEFAULT_FILTER`]).
pub fn init(format: LogFormat) {
    let filter =
        EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new(DEFAULT_FILTER));
    let builder = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr);
    // iceoryx2 has its own logger; keep it to real problems unless IOX2_LOG_LEVEL says otherwise.
    iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Error);
    // A second init (tests) is harmless: the first subscriber stays.
    let _ = match format {
        LogFormat::Text => builder.try_init(),
        LogFormat::Json => builder.json().flatten_event(true).try_init(),
    };
}
