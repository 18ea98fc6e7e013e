//! Command line of `llm-supervisor`.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use anyhow::bail;
use clap::{Parser, Subcommand, ValueEnum};
use ipc_types::ServiceNames;
use ipc_types::logging::LogFormat;

use crate::backend::mock::{DEFAULT_SCRIPT, MockBackend};
use crate::llama_check::{self, LlamaCheckError};
use crate::supervisor::{self, SupervisorConfig};

/// Exit code when the model file is missing or cannot be loaded, so that a launcher backs off
/// instead of restarting in a loop.
pub const EXIT_MODEL_UNAVAILABLE: u8 = 3;

/// ASTREA's LLM supervisor: collects episode summaries over a window of mission time and
/// recommends the SAC entropy coefficient α for the controller through one of five tools.
#[derive(Debug, Parser)]
#[command(name = "llm-supervisor", version, about, long_about)]
pub struct Cli {
    /// Prefix of every iceoryx2 service name; processes talk only under the same prefix.
    #[arg(long, default_value = ipc_types::services::DEFAULT_PREFIX, env = "ASTREA_PREFIX")]
    pub prefix: String,

    /// Log format on stderr.
    #[arg(long, value_enum, default_value_t = LogFormat::Text, env = "ASTREA_LOG_FORMAT")]
    pub log_format: LogFormat,

    /// Which backend decides.
    #[arg(long, value_enum, default_value_t = BackendKind::Mock)]
    pub backend: BackendKind,

    /// Window length in minutes of mission time (the paper: 60 ground, 15 or 90 ISS).
    #[arg(long, default_value_t = 60.0, conflicts_with = "window_s")]
    pub window_min: f64,

    /// Window length in seconds of mission time (overrides --window-min).
    #[arg(long)]
    pub window_s: Option<f64>,

    /// Mock backend: the scripted decisions, e.g. "increase:0.56,moderate:0.3,keep,reset".
    #[arg(long, default_value = DEFAULT_SCRIPT, conflicts_with = "mock_file")]
    pub mock_script: String,

    /// Mock backend: read the script from a file (one item per line, `#` comments).
    #[arg(long)]
    pub mock_file: Option<PathBuf>,

    /// Mock backend: time each decision takes, ms (stands in for inference).
    #[arg(long, default_value_t = 0)]
    pub mock_delay_ms: u64,

    /// Loop period, ms.
    #[arg(long, default_value_t = 20, value_parser = clap::value_parser!(u64).range(1..))]
    pub period_ms: u64,

    /// Stop after publishing this many decisions (for demos and tests).
    #[arg(long)]
    pub exit_after_decisions: Option<u64>,

    /// A subcommand instead of the supervisor itself.
    #[command(subcommand)]
    pub command: Option<Command>,
}

/// Backends.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum BackendKind {
    /// Scripted decisions (CI, fault injection).
    Mock,
    /// The system prompt's rules as code (issue 5, not built yet).
    Rules,
    /// A local GGUF model through llama.cpp (issue 5, not built yet).
    Llama,
}

/// Subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Check that llama.cpp loads a GGUF model and generates a few tokens.
    SelfTest {
        /// GGUF model file.
        #[arg(long, default_value = "models/SmolLM2-135M-Instruct.Q4_1.gguf")]
        model: PathBuf,
        /// Tokens to generate.
        #[arg(long, default_value_t = 8)]
        tokens: usize,
        /// Threads for llama.cpp.
        #[arg(long, default_value_t = 1)]
        threads: i32,
    },
}

/// Runs the command line.
pub fn run(cli: Cli) -> anyhow::Result<ExitCode> {
    ipc_types::logging::init(cli.log_format);
    if let Some(Command::SelfTest {
        model,
        tokens,
        threads,
    }) = &cli.command
    {
        return match llama_check::generate_greedy(
            model,
            "The capital of France is",
            *tokens,
            *threads,
        ) {
            Ok(g) => {
                println!(
                    "llama.cpp ok: {} prompt tokens, {} generated: {:?}",
                    g.prompt_tokens, g.generated_tokens, g.text
                );
                Ok(ExitCode::SUCCESS)
            }
            Err(e @ LlamaCheckError::Missing(_)) => {
                eprintln!("llm-supervisor: error: {e}");
                Ok(ExitCode::from(EXIT_MODEL_UNAVAILABLE))
            }
            Err(e) => Err(e.into()),
        };
    }
    let window_s = cli.window_s.unwrap_or(cli.window_min * 60.0);
    if !(window_s.is_finite() && window_s > 0.0) {
        bail!("the window must be a positive number of seconds (got {window_s})");
    }
    let names = ServiceNames::new(&cli.prefix)?;
    let mut backend = match cli.backend {
        BackendKind::Mock => {
            let m = match &cli.mock_file {
                Some(path) => MockBackend::from_file(path)?,
                None => MockBackend::parse(&cli.mock_script)?,
            };
            m.with_delay(Duration::from_millis(cli.mock_delay_ms))
        }
        BackendKind::Rules | BackendKind::Llama => {
            bail!(
                "the {:?} backend is not built yet (issue 5); use --backend mock",
                cli.backend
            )
        }
    };
    let cfg = SupervisorConfig {
        names,
        window_s,
        period: Duration::from_millis(cli.period_ms),
        exit_after_decisions: cli.exit_after_decisions,
    };
    supervisor::run(&cfg, &mut backend)?;
    Ok(ExitCode::SUCCESS)
}
