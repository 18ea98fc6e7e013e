//! Command line of `llm-supervisor`.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Duration;

use child_args::SupervisorArgs;
use clap::{Args, Parser, Subcommand, ValueEnum};
use ipc_types::ServiceNames;
use ipc_types::exit::{self, Classify};
use ipc_types::logging::LogFormat;

use crate::backend::BackendError;
use crate::backend::llama::{LlamaConfig, LlamaEngine};
use crate::backend::llama_runtime::model_file_problem;
use crate::backend::mock::{DEFAULT_SCRIPT, MockBackend};
use crate::backend::openai::{OpenAiBackend, OpenAiConfig};
use crate::backend::random::RandomBackend;
use crate::backend::rules::RulesBackend;
use crate::eval::{self, EvalConfig};
use crate::llama_check::{self, LlamaCheckError};
use crate::prompt::{PromptSet, PromptVersion};
use crate::supervisor::{self, SupervisorConfig};
use crate::worker::{DecisionWorker, WorkerError};

/// Exit code when the model file is missing or cannot be loaded, so that a launcher backs off
/// instead of restarting in a loop (the table's "resource unavailable").
pub const EXIT_MODEL_UNAVAILABLE: u8 = ipc_types::exit::UNAVAILABLE;

const EXIT_CODES: &str =
    "Exit codes: the same table in every ASTREA binary (README, \"Exit codes\")
  0  stopped normally (signal, --exit-after-decisions, or the subcommand succeeded)
  1  a run that failed (iceoryx2, a failed evaluation)
  2  bad command line or setting (nothing started)
  3  the model file is missing, not GGUF, or llama.cpp cannot load it (a launcher backs off)";

/// ASTREA's LLM supervisor: collects episode summaries over a window of mission time and
/// recommends the SAC entropy coefficient α for the controller through one of five tools.
#[derive(Debug, Parser)]
#[command(name = "llm-supervisor", version, about, long_about, after_help = EXIT_CODES)]
pub struct Cli {
    /// Prefix of every iceoryx2 service name; processes talk only under the same prefix.
    #[arg(long, default_value = ipc_types::services::DEFAULT_PREFIX, env = "ASTREA_PREFIX")]
    pub prefix: String,

    /// Log format on stderr.
    #[arg(long, value_enum, default_value_t = LogFormat::Text, env = "ASTREA_LOG_FORMAT")]
    pub log_format: LogFormat,

    /// The run's settings (what the launcher and the lab write; see `child-args`).
    #[command(flatten)]
    pub run: SupervisorArgs,

    /// Mock backend: the scripted decisions, e.g. "increase:0.56,moderate:0.3,keep,reset".
    #[arg(long, default_value = DEFAULT_SCRIPT, conflicts_with = "mock_file")]
    pub mock_script: String,

    /// Mock backend: read the script from a file (one item per line, `#` comments).
    #[arg(long)]
    pub mock_file: Option<PathBuf>,

    /// Mock backend: time each decision takes, ms (stands in for inference).
    #[arg(long, default_value_t = 0)]
    pub mock_delay_ms: u64,

    /// Mock backend: time its start-up takes, ms (stands in for loading a model; fault tests).
    #[arg(long, default_value_t = 0)]
    pub mock_load_ms: u64,

    /// Loop period, ms.
    #[arg(long, default_value_t = 20, value_parser = clap::value_parser!(u64).range(1..))]
    pub period_ms: u64,

    /// Stop after publishing this many decisions (for demos and tests).
    #[arg(long)]
    pub exit_after_decisions: Option<u64>,

    /// Check the command line (windows, mock script, prompts, the model file's presence and
    /// GGUF header; the model is not loaded) as a run would, print `ok` and exit: 0 usable, 2 bad
    /// setting, 3 model unavailable. Nothing starts. `astrea run --check` asks this.
    #[arg(long)]
    pub check_config: bool,

    /// llama backend settings.
    #[command(flatten)]
    pub llama: LlamaArgs,

    /// A subcommand instead of the supervisor itself.
    #[command(subcommand)]
    pub command: Option<Command>,
}

/// Backends: `mock` (scripted decisions, for CI and fault injection), `rules` (the system
/// prompt's rules as code), `llama` (a local GGUF model through llama.cpp, the answer forced by
/// the tool grammar), `random` (the content-free control: a uniform tool and α from `--seed`
/// and the window id). The word the launcher and the lab write, defined once in `child-args`.
pub use child_args::Backend as BackendKind;

/// Settings of the llama backend (shared by the supervisor and `eval`).
#[derive(Debug, Clone, Args)]
pub struct LlamaArgs {
    /// Sampling temperature.
    #[arg(long, default_value_t = 0.7)]
    pub temperature: f32,
    /// Context length, tokens.
    #[arg(long, default_value_t = 1024)]
    pub ctx_size: u32,
    /// Most tokens in an answer.
    #[arg(long, default_value_t = 128)]
    pub max_tokens: u32,
    /// Thermal limit whose system prompt is cached at start, °C (a window reporting another
    /// limit gets its own prompt, cached then).
    #[arg(long, default_value_t = 60.0)]
    pub limit_c: f64,
    /// Prompt version (`prompts/<version>/`): v1 is the paper's prompts as printed, v2 the same
    /// content with fewer tokens to process and generate per decision.
    #[arg(long, value_enum, default_value_t = PromptVersion::default())]
    pub prompt_version: PromptVersion,
}

/// The model file of a run: `--model`, else the default model.
pub fn model_of(run: &SupervisorArgs) -> PathBuf {
    run.model
        .clone()
        .unwrap_or_else(ipc_types::paths::default_model)
}

impl LlamaArgs {
    /// Refuses settings no model can run with (a usage error): a temperature that is not a
    /// number ≥ 0, an empty context or answer, a limit that is not a temperature.
    pub fn check(&self) -> anyhow::Result<()> {
        if !(self.temperature.is_finite() && self.temperature >= 0.0) {
            return Err(exit::usage(format!(
                "--temperature must be a number ≥ 0 (0: always the likeliest token; got {})",
                self.temperature
            )));
        }
        if self.ctx_size == 0 || self.max_tokens == 0 {
            return Err(exit::usage(format!(
                "--ctx-size and --max-tokens must be at least 1 token (got {} and {})",
                self.ctx_size, self.max_tokens
            )));
        }
        if !(self.limit_c.is_finite() && self.limit_c > -273.15) {
            return Err(exit::usage(format!(
                "--limit-c must be a temperature in °C above absolute zero (got {})",
                self.limit_c
            )));
        }
        Ok(())
    }

    /// The backend configuration, with the run's model, threads and seed.
    pub fn config(&self, run: &SupervisorArgs) -> LlamaConfig {
        LlamaConfig {
            model: model_of(run),
            threads: run.threads,
            n_ctx: self.ctx_size,
            seed: run.seed,
            temperature: self.temperature,
            max_tokens: self.max_tokens,
            limit_c: self.limit_c,
            prompt_cache: run.prompt_cache.clone(),
        }
    }
}

/// Subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Check that llama.cpp loads a GGUF model and generates a few tokens.
    SelfTest {
        /// GGUF model file.
        #[arg(long, default_value_os_t = ipc_types::paths::default_model())]
        model: PathBuf,
        /// Tokens to generate.
        #[arg(long, default_value_t = 8)]
        tokens: usize,
        /// Threads for llama.cpp.
        #[arg(long, default_value_t = 1)]
        threads: i32,
    },
    /// Evaluate a backend on generated windows spanning the utilisation regimes.
    Eval(EvalArgs),
    /// Compute the system prompt's state for a model into a prompt cache and exit, one entry per
    /// limit (e.g. on the ground for a payload image: an entry computed on x86-64 loads on
    /// aarch64). Prints one JSON line per entry. The prompt version and context length are the
    /// ones given before the subcommand (`--prompt-version`, `--ctx-size`).
    PromptCache(PromptCacheArgs),
}

/// `llm-supervisor prompt-cache`.
#[derive(Debug, Clone, Args)]
pub struct PromptCacheArgs {
    /// The cache directory (created if missing), as the supervisor's `--prompt-cache`.
    #[arg(long)]
    pub dir: PathBuf,
    /// GGUF model file.
    #[arg(long, default_value_os_t = ipc_types::paths::default_model())]
    pub model: PathBuf,
    /// Thermal limits whose system prompt to cache, °C, comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "60")]
    pub limits: Vec<f64>,
    /// Threads for llama.cpp.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(i32).range(1..))]
    pub threads: i32,
}

/// `llm-supervisor eval`.
#[derive(Debug, Clone, Args)]
pub struct EvalArgs {
    /// Backend to evaluate.
    #[arg(long, value_enum, default_value_t = EvalBackend::Llama)]
    pub backend: EvalBackend,
    /// Windows to generate (at least 1).
    #[arg(long, default_value_t = 200,
          value_parser = clap::builder::RangedU64ValueParser::<usize>::new().range(1..))]
    pub cases: usize,
    /// Seed of the generator and the sampler.
    #[arg(long, default_value_t = 0)]
    pub seed: u32,
    /// Of the cases, how many are also answered without the cached prefix.
    #[arg(long, default_value_t = 20)]
    pub uncached_cases: usize,
    /// Print the result as one JSON object (otherwise pretty-printed JSON).
    #[arg(long)]
    pub json: bool,
    /// The llama backend's GGUF model file (default: SmolLM2-135M-Instruct in the models
    /// directory); the openai backend's model name on the server.
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// The openai backend's server: its base URL (`http://127.0.0.1:8080`).
    #[arg(long)]
    pub url: Option<String>,
    /// The openai backend's limit on one request, s.
    #[arg(long, default_value_t = 120.0)]
    pub timeout_s: f64,
    /// CPU threads for llama.cpp.
    #[arg(long, default_value_t = 1)]
    pub threads: i32,
    /// The lever the backend moves: α (the paper's tools, `--prompt-version`), or another
    /// lever's tools (`prompts/levers-v2`).
    #[arg(long, default_value_t = child_args::Lever::Alpha)]
    pub lever: child_args::Lever,
    /// Prompt version of the llama and openai backends (see the supervisor's
    /// `--prompt-version`).
    #[arg(long, value_enum, default_value_t = PromptVersion::default())]
    pub prompt_version: PromptVersion,
}

/// Backends `eval` can evaluate.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum EvalBackend {
    /// The rules as code.
    Rules,
    /// The llama backend.
    Llama,
    /// The openai backend: an OpenAI-compatible server (`--url`, `--model NAME`).
    Openai,
}

/// Runs the command line.
pub fn run(cli: Cli) -> anyhow::Result<ExitCode> {
    ipc_types::logging::init(cli.log_format);
    cli.llama.check()?;
    match &cli.command {
        Some(Command::SelfTest {
            model,
            tokens,
            threads,
        }) => return self_test(model, *tokens, *threads),
        Some(Command::Eval(args)) => return run_eval(args, &cli.llama, &cli.run),
        Some(Command::PromptCache(args)) => return run_prompt_cache(args, &cli.llama, &cli.run),
        None => {}
    }
    let cfg = supervisor_config(&cli)?;
    let mock = mock_backend(&cli)?;
    check_llama(&cli)?;
    if cli.check_config {
        println!("llm-supervisor: configuration ok");
        return Ok(ExitCode::SUCCESS);
    }
    let worker = start_worker(&cli, mock)?;
    match supervisor::run(&cfg, backend_name(cli.run.backend), worker) {
        Ok(_) => Ok(ExitCode::SUCCESS),
        Err(err) => Err(classify_run_error(err)),
    }
}

/// `llm-supervisor self-test`: loads `model` and greedily generates `tokens` tokens.
fn self_test(model: &Path, tokens: usize, threads: i32) -> anyhow::Result<ExitCode> {
    match llama_check::generate_greedy(model, "The capital of France is", tokens, threads) {
        Ok(g) => {
            println!(
                "llama.cpp ok: {} prompt tokens, {} generated: {:?}",
                g.prompt_tokens, g.generated_tokens, g.text
            );
            Ok(ExitCode::SUCCESS)
        }
        Err(e @ LlamaCheckError::Missing(_)) => Err(e).unavailable(),
        Err(e) => Err(e.into()),
    }
}

/// The loop's settings from the command line: the window, the freshness bound after a restart
/// and the service names, each checked (a bad one is a usage error).
fn supervisor_config(cli: &Cli) -> anyhow::Result<SupervisorConfig> {
    let window_s = window_s(&cli.run)?;
    let recover_within_s = cli.run.recover_within_s.unwrap_or(window_s / 2.0);
    if !(recover_within_s.is_finite() && recover_within_s >= 0.0) {
        return Err(exit::usage(format!(
            "--recover-within-s must be a number of seconds >= 0 (got {recover_within_s})"
        )));
    }
    Ok(SupervisorConfig {
        names: ServiceNames::new(&cli.prefix).usage()?,
        window_s,
        recover_within_s,
        period: Duration::from_millis(cli.period_ms),
        exit_after_decisions: cli.exit_after_decisions,
        startup_wait: Duration::from_millis(100),
    })
}

/// The window length, s: `--window-s`, else `--window-min` in seconds; positive.
fn window_s(run: &SupervisorArgs) -> anyhow::Result<f64> {
    match run.window_s {
        Some(s) if !(s.is_finite() && s > 0.0) => Err(exit::usage(format!(
            "--window-s must be a positive number of seconds (got {s})"
        ))),
        Some(s) => Ok(s),
        None if !(run.window_min.is_finite() && run.window_min > 0.0) => Err(exit::usage(format!(
            "--window-min must be a positive number of minutes (got {})",
            run.window_min
        ))),
        None => Ok(run.window_min * 60.0),
    }
}

/// The mock script, parsed whatever the backend, so that a bad one is refused in every run.
fn mock_backend(cli: &Cli) -> anyhow::Result<MockBackend> {
    match &cli.mock_file {
        Some(path) => MockBackend::from_file(path).usage(),
        None => MockBackend::parse(&cli.mock_script).usage(),
    }
}

/// For the llama backend, the model file's presence and GGUF header (unavailable otherwise)
/// and the prompts (a usage error otherwise); nothing is loaded.
fn check_llama(cli: &Cli) -> anyhow::Result<()> {
    if cli.run.backend == BackendKind::Openai {
        openai_config(&cli.run)?;
        PromptSet::for_lever(cli.llama.prompt_version, cli.run.lever).usage()?;
    }
    if cli.run.backend == BackendKind::Llama {
        if let Some(problem) = model_file_problem(&model_of(&cli.run)) {
            return Err(exit::unavailable(problem));
        }
        PromptSet::for_lever(cli.llama.prompt_version, cli.run.lever).usage()?;
    }
    Ok(())
}

/// The openai backend's settings: `--url` and `--model NAME` given, a positive timeout.
fn openai_config(run: &SupervisorArgs) -> anyhow::Result<OpenAiConfig> {
    let url = run.url.clone().ok_or_else(|| {
        exit::usage("--backend openai needs --url http://HOST:PORT (the server's base URL)")
    })?;
    let model = run
        .model
        .as_ref()
        .map(|m| m.display().to_string())
        .ok_or_else(|| {
            exit::usage("--backend openai needs --model NAME (the model's name on the server)")
        })?;
    if !(run.timeout_s.is_finite() && run.timeout_s > 0.0) {
        return Err(exit::usage(format!(
            "--timeout-s must be a positive number of seconds (got {})",
            run.timeout_s
        )));
    }
    if !url.starts_with("http://") {
        return Err(exit::usage(format!(
            "--url {url:?}: give the server's base URL as http://HOST:PORT (plain HTTP only)"
        )));
    }
    Ok(OpenAiConfig {
        url,
        model,
        timeout: Duration::from_secs_f64(run.timeout_s),
        seed: run.seed,
    })
}

/// Starts the worker thread that builds the chosen backend and then serves it.
fn start_worker(cli: &Cli, mock: MockBackend) -> Result<DecisionWorker, WorkerError> {
    match cli.run.backend {
        BackendKind::Mock => {
            let mut m = mock.with_delay(Duration::from_millis(cli.mock_delay_ms));
            let load = Duration::from_millis(cli.mock_load_ms);
            DecisionWorker::start(move |serve| {
                std::thread::sleep(load);
                serve.run(&mut m);
                Ok(())
            })
        }
        BackendKind::Rules => {
            let mut rules = RulesBackend {
                lever: cli.run.lever,
            };
            DecisionWorker::start(move |serve| {
                serve.run(&mut rules);
                Ok(())
            })
        }
        BackendKind::Random => {
            let mut random = RandomBackend::new(u64::from(cli.run.seed)).for_lever(cli.run.lever);
            DecisionWorker::start(move |serve| {
                serve.run(&mut random);
                Ok(())
            })
        }
        BackendKind::Openai => {
            let cfg = openai_config(&cli.run)
                .map_err(|e| WorkerError::Init(BackendError::Failed(exit::message(&e))))?;
            let (version, lever) = (cli.llama.prompt_version, cli.run.lever);
            DecisionWorker::start(move |serve| {
                let prompts = PromptSet::for_lever(version, lever)
                    .map_err(|e| BackendError::Failed(e.to_string()))?;
                let mut backend = OpenAiBackend::new(cfg, prompts)?;
                if let Err(reason) = backend.probe() {
                    tracing::warn!(
                        reason,
                        "openai server not reachable at start: decisions fail until it answers"
                    );
                }
                serve.run(&mut backend);
                Ok(())
            })
        }
        BackendKind::Llama => {
            let cfg = cli.llama.config(&cli.run);
            let (version, lever) = (cli.llama.prompt_version, cli.run.lever);
            // The model is loaded and the system prompt cached on the worker thread, before
            // the loop starts, while the main thread beats `Starting`; a failure there ends the
            // process with its own exit code.
            DecisionWorker::start(move |serve| {
                let prompts = PromptSet::for_lever(version, lever)
                    .map_err(|e| BackendError::Failed(e.to_string()))?;
                let engine = LlamaEngine::load(cfg)?;
                let mut session = engine.session(prompts)?;
                serve.run(&mut session);
                Ok(())
            })
        }
    }
}

/// The backend's name in the logs.
fn backend_name(kind: BackendKind) -> &'static str {
    match kind {
        BackendKind::Mock => "mock",
        BackendKind::Rules => "rules",
        BackendKind::Llama => "llama",
        BackendKind::Random => "random",
        BackendKind::Openai => "openai",
    }
}

/// A model that turned out unavailable while loading exits as unavailable; any other failure
/// of the loop as it is.
fn classify_run_error(err: anyhow::Error) -> anyhow::Error {
    match err.downcast_ref::<WorkerError>() {
        Some(WorkerError::Init(BackendError::ModelUnavailable(_))) => {
            exit::classified(exit::ExitClass::Unavailable, err)
        }
        _ => err,
    }
}

fn run_eval(args: &EvalArgs, llama: &LlamaArgs, run: &SupervisorArgs) -> anyhow::Result<ExitCode> {
    let cfg = EvalConfig {
        cases: args.cases,
        seed: args.seed,
        uncached_cases: args.uncached_cases,
        lever: args.lever,
    };
    let result = match args.backend {
        EvalBackend::Rules => eval::run(&cfg, &mut RulesBackend { lever: args.lever })?,
        EvalBackend::Llama => {
            let mut lc = llama.config(run);
            lc.model = args
                .model
                .clone()
                .unwrap_or_else(ipc_types::paths::default_model);
            lc.threads = args.threads;
            lc.seed = args.seed;
            let engine = match LlamaEngine::load(lc) {
                Ok(e) => e,
                Err(e @ BackendError::ModelUnavailable(_)) => return Err(e).unavailable(),
                Err(e) => return Err(e.into()),
            };
            let mut session =
                engine.session(PromptSet::for_lever(args.prompt_version, args.lever)?)?;
            eval::run(&cfg, &mut session)?
        }
        EvalBackend::Openai => {
            let server = SupervisorArgs {
                url: args.url.clone(),
                model: args.model.clone(),
                timeout_s: args.timeout_s,
                seed: args.seed,
                ..run.clone()
            };
            let prompts = PromptSet::for_lever(args.prompt_version, args.lever).usage()?;
            let mut backend = OpenAiBackend::new(openai_config(&server)?, prompts).usage()?;
            eval::run(&cfg, &mut backend)?
        }
    };
    let text = if args.json {
        serde_json::to_string(&result)?
    } else {
        serde_json::to_string_pretty(&result)?
    };
    println!("{text}");
    Ok(ExitCode::SUCCESS)
}

/// `llm-supervisor prompt-cache`: each limit's prefix loaded from the cache, or decoded and
/// written to it; a cache that could not be written is an error here (it is all this does).
fn run_prompt_cache(
    args: &PromptCacheArgs,
    llama: &LlamaArgs,
    run: &SupervisorArgs,
) -> anyhow::Result<ExitCode> {
    let Some(&first) = args.limits.first() else {
        return Err(exit::usage("--limits needs at least one limit"));
    };
    if let Some(bad) = args.limits.iter().find(|l| !l.is_finite()) {
        return Err(exit::usage(format!("--limits: {bad} is not a temperature")));
    }
    let mut lc = llama.config(run);
    lc.model = args.model.clone();
    lc.threads = args.threads;
    lc.limit_c = first;
    lc.prompt_cache = Some(args.dir.clone());
    let engine = match LlamaEngine::load(lc) {
        Ok(e) => e,
        Err(e @ BackendError::ModelUnavailable(_)) => return Err(e).unavailable(),
        Err(e) => return Err(e.into()),
    };
    let mut session = engine.session(PromptSet::new(llama.prompt_version)?)?;
    for &limit_c in &args.limits {
        let entry = session.prepare(limit_c)?;
        anyhow::ensure!(
            entry.kv.is_file() && entry.json.is_file(),
            "the prompt cache entry {} could not be written (see the warning above)",
            entry.kv.display()
        );
        let line = serde_json::json!({
            "limit_c": limit_c,
            "prefix_tokens": session.prefix_tokens(),
            "from_cache": session.prefix_from_cache(),
            "file": entry.kv,
        });
        println!("{line}");
    }
    Ok(ExitCode::SUCCESS)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Regression: `eval --cases 0` was accepted and then failed as a run (exit 1).
    #[test]
    fn eval_refuses_zero_cases_as_a_usage_error() {
        let parse = |cases: &str| {
            Cli::try_parse_from(["llm-supervisor", "eval", &format!("--cases={cases}")])
        };
        for bad in ["0", "-1", "x"] {
            let e = parse(bad).unwrap_err();
            assert_eq!(e.exit_code(), 2, "--cases {bad}");
            assert!(e.to_string().contains("--cases"), "{e}");
        }
        let cli = parse("1").unwrap();
        assert!(matches!(
            cli.command,
            Some(Command::Eval(EvalArgs { cases: 1, .. }))
        ));
    }
}
