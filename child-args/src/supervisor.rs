//! [`SupervisorArgs`]: the supervisor's run settings, at once `llm-supervisor`'s clap arguments
//! and what the launcher and the lab build and turn into an argv with
//! [`SupervisorArgs::to_argv`].

use std::path::PathBuf;

use crate::lever::Lever;
use crate::values::Backend;

/// The settings of one supervisor run (everything but the prefix and the log format, and the
/// supervisor's own tools: the mock's script and delays, `--check-config`, `eval`, and the
/// llama backend's sampling settings).
#[derive(Debug, Clone, PartialEq, clap::Args)]
pub struct SupervisorArgs {
    /// Which backend decides.
    #[arg(long, value_enum, default_value_t = Backend::Mock)]
    pub backend: Backend,

    /// The lever the supervisor moves: `alpha` (the paper's), or `cost-target`,
    /// `utilisation-weight`, `safety-weight` (every backend; the LLM with that lever's prompts
    /// and tools). The controller must let a supervisor move it (`[procedure] levers`).
    #[arg(long, value_enum, default_value_t = Lever::Alpha)]
    pub lever: Lever,

    /// Window length in minutes of mission time (the paper: 60 ground, 15 or 90 ISS).
    #[arg(long, default_value_t = 60.0, conflicts_with = "window_s")]
    pub window_min: f64,

    /// Window length in seconds of mission time (overrides --window-min).
    #[arg(long)]
    pub window_s: Option<f64>,

    /// After a restart, a window that closed at most this many seconds of mission time before
    /// start-up, with no decision seen, is still decided; an older one is lost (default: half
    /// a window, the latest a decision still lands in the next window).
    #[arg(long)]
    pub recover_within_s: Option<f64>,

    /// GGUF model file for the llama backend (any model with a chat template; SmolLM2 here,
    /// Qwen2.5 on the board). Default: SmolLM2-135M-Instruct in the models directory
    /// (`$ASTREA_MODELS_DIR`, else `models/` of the installation). For the openai backend:
    /// the model's name on the server.
    #[arg(long)]
    pub model: Option<PathBuf>,

    /// The openai backend's server: the base URL its `/v1/chat/completions` is under
    /// (`http://127.0.0.1:8080`; plain HTTP: a loopback or a trusted lab network).
    #[arg(long)]
    pub url: Option<String>,

    /// The openai backend's limit on one request (connecting, sending, the answer), s.
    #[arg(long, default_value_t = 120.0)]
    pub timeout_s: f64,

    /// Directory where the llama backend keeps the system prompt's computed state, one entry
    /// per model, prompt version and thermal limit (`prefix-<key>.kv` and `.json`); a start
    /// that finds a sound entry loads it instead of decoding the prompt (on the board, about a
    /// minute of core 0). Unset: decoded at every start. A missing, corrupt or stale entry is
    /// decoded and written again; an unwritable directory is a warning.
    #[arg(long)]
    pub prompt_cache: Option<PathBuf>,

    /// CPU threads for llama.cpp.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(i32).range(1..))]
    pub threads: i32,

    /// Base seed of the sampler; a decision's seed is this XOR its window id (also the
    /// `random` backend's seed).
    #[arg(long, default_value_t = 0)]
    pub seed: u32,
}

impl Default for SupervisorArgs {
    /// What the supervisor does with no arguments.
    fn default() -> Self {
        Self {
            backend: Backend::Mock,
            lever: Lever::Alpha,
            window_min: 60.0,
            window_s: None,
            recover_within_s: None,
            model: None,
            url: None,
            timeout_s: 120.0,
            prompt_cache: None,
            threads: 1,
            seed: 0,
        }
    }
}

impl SupervisorArgs {
    /// The command line that gives back these settings when the supervisor parses it: each
    /// setting that differs from the supervisor's default, as `--flag=value` (see
    /// [`crate::ControllerArgs::to_argv`]); `--window-min` is left out when `window_s` is set
    /// (the two exclude each other).
    pub fn to_argv(&self) -> Vec<String> {
        let d = Self::default();
        let mut v: Vec<String> = Vec::new();
        let mut put = |flag: &str, differs: bool, value: &dyn std::fmt::Display| {
            if differs {
                v.push(format!("--{flag}={value}"));
            }
        };
        put("backend", self.backend != d.backend, &self.backend);
        put("lever", self.lever != d.lever, &self.lever);
        match self.window_s {
            Some(s) => put("window-s", true, &s),
            None => put(
                "window-min",
                self.window_min != d.window_min,
                &self.window_min,
            ),
        }
        if let Some(r) = self.recover_within_s {
            put("recover-within-s", true, &r);
        }
        if let Some(m) = &self.model {
            put("model", true, &m.display());
        }
        if let Some(u) = &self.url {
            put("url", true, u);
        }
        put("timeout-s", self.timeout_s != d.timeout_s, &self.timeout_s);
        if let Some(c) = &self.prompt_cache {
            put("prompt-cache", true, &c.display());
        }
        put("threads", self.threads != d.threads, &self.threads);
        put("seed", self.seed != d.seed, &self.seed);
        v
    }
}
