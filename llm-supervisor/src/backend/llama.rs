//! The `llama` backend: any GGUF model through llama.cpp (llama-cpp-2), prompted with the
//! model's own chat template, its answer forced by the grammar into one valid tool call.
//!
//! **The cached prefix.** The chat-formatted prompt is `prefix + suffix`, where the prefix is
//! everything before the user message's window-dependent content (the system prompt with the
//! tools, the template's user header, and the user prompt's static beginning, which v2 has and
//! v1 has not: [`PromptSet::user_static_lead`]) and the suffix is the rest of the user message
//! and the assistant header. The prefix only changes with the thermal limit, so its KV state is
//! computed once (at start, for the configured limit) and every decision only trims the KV cache
//! back to the prefix length and decodes the suffix (~90 tokens with v1, ~65 with v2). The split
//! is found by rendering the template twice with two different user contents and taking the
//! common beginning, so it works for any template.
//!
//! **Sampling.** A seeded chain (top-k 40, top-p 0.95, min-p 0.05, temperature, then a seeded
//! draw), seeded per decision with `seed ⊕ window_id`, so a decision is reproducible. The
//! grammar is a check on the sampled token and a fallback when it is rejected, and forced
//! stretches are fed in one batch (see [`crate::grammar`]).

use std::num::NonZeroU32;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use ipc_types::Lever;
use llama_cpp_2::context::LlamaContext;
use llama_cpp_2::context::params::LlamaContextParams;
use llama_cpp_2::llama_batch::LlamaBatch;
use llama_cpp_2::model::params::LlamaModelParams;
use llama_cpp_2::model::{LlamaChatMessage, LlamaChatTemplate, LlamaModel};
use llama_cpp_2::sampling::LlamaSampler;
use llama_cpp_2::token::LlamaToken;
use llama_cpp_2::token::data::LlamaTokenData;
use llama_cpp_2::token::data_array::LlamaTokenDataArray;
use tracing::{debug, info, warn};

use super::llama_runtime::{model_file_problem, runtime};
use super::prompt_cache::{self, Entry, Identity, Miss};
use super::{Backend, BackendError, Recommendation};
use crate::grammar::ToolGrammar;
use crate::prompt::PromptSet;
use crate::tool_call::parse_answer_for;
use crate::window::WindowStats;

/// Settings of the llama backend.
#[derive(Debug, Clone)]
pub struct LlamaConfig {
    /// GGUF model file.
    pub model: PathBuf,
    /// CPU threads for llama.cpp (default 1: the paper's single core 0).
    pub threads: i32,
    /// Context length, tokens (default 1024: prompt ≈ 560 + answer ≤ 128).
    pub n_ctx: u32,
    /// Base seed of the sampler (default 0).
    pub seed: u32,
    /// Sampling temperature (default 0.7).
    pub temperature: f32,
    /// Most tokens an answer may take, sampled and forced (default 128).
    pub max_tokens: u32,
    /// Thermal limit the system prompt is cached for at start, °C (default 60).
    pub limit_c: f64,
    /// Directory of the prompt cache ([`super::prompt_cache`]); `None`: the prefix is decoded at
    /// every start (default).
    pub prompt_cache: Option<PathBuf>,
}

impl Default for LlamaConfig {
    fn default() -> Self {
        Self {
            model: ipc_types::paths::default_model(),
            threads: 1,
            n_ctx: 1024,
            seed: 0,
            temperature: 0.7,
            max_tokens: 128,
            limit_c: 60.0,
            prompt_cache: None,
        }
    }
}

fn failed<E: std::fmt::Display>(what: &'static str) -> impl FnOnce(E) -> BackendError {
    move |e| BackendError::Failed(format!("{what}: {e}"))
}

/// A loaded model and its chat template.
pub struct LlamaEngine {
    model: LlamaModel,
    template: LlamaChatTemplate,
    cfg: LlamaConfig,
    /// The model file's fingerprint, read once at load when there is a prompt cache (`None`
    /// without one, or when it could not be read: the cache is then not used).
    fingerprint: Option<String>,
}

impl std::fmt::Debug for LlamaEngine {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LlamaEngine")
            .field("cfg", &self.cfg)
            .finish_non_exhaustive()
    }
}

impl LlamaEngine {
    /// Loads the model. A missing or unloadable file is [`BackendError::ModelUnavailable`].
    pub fn load(cfg: LlamaConfig) -> Result<Self, BackendError> {
        let path = &cfg.model;
        if let Some(problem) = model_file_problem(path) {
            return Err(BackendError::ModelUnavailable(problem));
        }
        let backend = runtime()?;
        let model = LlamaModel::load_from_file(backend, path, &LlamaModelParams::default())
            .map_err(|e| {
                BackendError::ModelUnavailable(format!(
                    "llama.cpp cannot load {} ({e}); is it a complete GGUF file?",
                    path.display()
                ))
            })?;
        let template = match model.chat_template(None) {
            Ok(t) => t,
            Err(e) => {
                warn!(error = %e, "the model has no chat template; using chatml");
                LlamaChatTemplate::new("chatml").map_err(failed("chat template"))?
            }
        };
        info!(model = %path.display(), params = model.n_params(), threads = cfg.threads, "model loaded");
        let fingerprint = cfg.prompt_cache.as_ref().and_then(|_| {
            prompt_cache::model_fingerprint(path)
                .map_err(|e| warn!(model = %path.display(), error = %e, "cannot fingerprint the model; going on without the prompt cache"))
                .ok()
        });
        Ok(Self {
            model,
            template,
            cfg,
            fingerprint,
        })
    }

    /// The model.
    pub fn model(&self) -> &LlamaModel {
        &self.model
    }

    /// A session: a context, the grammar, and the system prompt's KV state computed now.
    pub fn session(&self, prompts: PromptSet) -> Result<LlamaSession<'_>, BackendError> {
        let threads = self.cfg.threads.max(1);
        let params = LlamaContextParams::default()
            .with_n_ctx(NonZeroU32::new(self.cfg.n_ctx))
            .with_n_batch(self.cfg.n_ctx)
            .with_n_threads(threads)
            .with_n_threads_batch(threads);
        let ctx = self
            .model
            .new_context(runtime()?, params)
            .map_err(failed("creating a llama.cpp context"))?;
        let grammar =
            ToolGrammar::new(&self.model, prompts.grammar()).map_err(failed("grammar"))?;
        let mut s = LlamaSession {
            engine: self,
            ctx,
            grammar,
            prompts,
            prefix: None,
            prefix_loaded: false,
            batch: LlamaBatch::new(self.cfg.n_ctx as usize, 1),
        };
        let started = Instant::now();
        s.ensure_prefix(self.cfg.limit_c)?;
        let n = s.prefix.as_ref().map_or(0, |p| p.tokens.len());
        info!(
            prompt_version = s.prompts.name(),
            prefix_tokens = n,
            from_prompt_cache = s.prefix_loaded,
            elapsed_s = started.elapsed().as_secs_f64(),
            "system prompt cached"
        );
        Ok(s)
    }

    fn chat(&self, system: &str, user: &str) -> Result<String, BackendError> {
        let msgs = [
            LlamaChatMessage::new("system".into(), system.into()).map_err(failed("message"))?,
            LlamaChatMessage::new("user".into(), user.into()).map_err(failed("message"))?,
        ];
        self.model
            .apply_chat_template(&self.template, &msgs, true)
            .map_err(failed("applying the chat template"))
    }
}

/// The cached static part of the prompt for one thermal limit.
#[derive(Debug, Clone)]
struct Prefix {
    limit_c: f64,
    text: String,
    tokens: Vec<LlamaToken>,
    /// Whether the KV cache holds these tokens at positions `0..tokens.len()`.
    in_kv: bool,
}

/// Timings of one answer.
#[derive(Debug, Clone, Copy, Default)]
struct Timing {
    prompt_tokens: u32,
    prompt: Duration,
    sampled: u32,
    /// Time of the generation steps: sampling plus the decode of the token alone.
    sampling: Duration,
    forced: u32,
    forced_time: Duration,
    rejected: u32,
    /// Sampled tokens decoded alone (their time is `sampling`).
    gen_steps: u32,
}

/// A context with the cached prefix; answers windows one at a time.
pub struct LlamaSession<'m> {
    engine: &'m LlamaEngine,
    ctx: LlamaContext<'m>,
    grammar: ToolGrammar,
    prompts: PromptSet,
    prefix: Option<Prefix>,
    /// Whether the last prefix put in the KV cache came from the prompt cache.
    prefix_loaded: bool,
    batch: LlamaBatch<'static>,
}

impl std::fmt::Debug for LlamaSession<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LlamaSession")
            .field(
                "prefix_tokens",
                &self.prefix.as_ref().map(|p| p.tokens.len()),
            )
            .finish_non_exhaustive()
    }
}

impl LlamaSession<'_> {
    /// Tokens in the cached prefix (0 before the first one is computed).
    pub fn prefix_tokens(&self) -> usize {
        self.prefix.as_ref().map_or(0, |p| p.tokens.len())
    }

    /// Whether the prefix now in the KV cache was loaded from the prompt cache (not decoded).
    pub fn prefix_from_cache(&self) -> bool {
        self.prefix_loaded
    }

    /// Puts the prefix for `limit_c` in the KV cache (from the prompt cache when it has a sound
    /// entry, else decoded and written to it) and returns its entry; an error without a
    /// prompt cache.
    pub fn prepare(&mut self, limit_c: f64) -> Result<Entry, BackendError> {
        self.ensure_prefix(limit_c)?;
        self.prefix
            .as_ref()
            .and_then(|p| self.cache_entry(p))
            .ok_or_else(|| {
                BackendError::Failed(
                    "no prompt cache: none configured, or the model file could not be read for its fingerprint".into(),
                )
            })
    }

    /// Answers a window. `cached`: reuse the prefix's KV state; otherwise decode the whole
    /// prompt from position 0 (the same tokens, so the same answer up to float rounding).
    pub fn answer(
        &mut self,
        w: &WindowStats,
        cached: bool,
    ) -> Result<(String, Recommendation), BackendError> {
        let (prefix, suffix_tokens) = self.prompt(w, cached)?;
        let mut timing = Timing::default();
        let (idx, pos) = self.feed_prompt(&prefix, &suffix_tokens, cached, &mut timing)?;
        let seed = self.engine.cfg.seed ^ (w.window_id as u32);
        let text = self.generate(idx, pos, seed, &mut timing)?;
        debug!(
            window = w.window_id,
            cached,
            answer = text,
            prompt_tokens = timing.prompt_tokens,
            prompt_s = timing.prompt.as_secs_f64(),
            sampled = timing.sampled,
            sampling_s = timing.sampling.as_secs_f64(),
            forced = timing.forced,
            forced_s = timing.forced_time.as_secs_f64(),
            rejected = timing.rejected,
            "model answer"
        );
        let r = recommendation(&text, self.prompts.lever(), w.current_alpha, &timing)?;
        Ok((text, r))
    }

    /// The prompt of window `w`: the prefix for its thermal limit (the configured one when the
    /// window reports none), in the KV cache when `cached`, and the tokens after it.
    fn prompt(
        &mut self,
        w: &WindowStats,
        cached: bool,
    ) -> Result<(Prefix, Vec<LlamaToken>), BackendError> {
        let limit_c = if w.limit_c.is_finite() {
            w.limit_c
        } else {
            self.engine.cfg.limit_c
        };
        if cached {
            self.ensure_prefix(limit_c)?;
        } else {
            self.split_prefix(limit_c)?;
        }
        let Some(prefix) = self.prefix.clone() else {
            return Err(BackendError::Failed("no prompt prefix".into()));
        };
        let system = self.prompts.system(limit_c).map_err(failed("prompt"))?;
        let user = self.prompts.user(w).map_err(failed("prompt"))?;
        let full = self.engine.chat(&system, &user)?;
        let suffix = full.strip_prefix(prefix.text.as_str()).ok_or_else(|| {
            BackendError::Failed("the chat template does not start with its cached prefix".into())
        })?;
        let suffix_tokens = self
            .engine
            .model
            .vocab()
            .tokenize(suffix.as_bytes(), false, true);
        Ok((prefix, suffix_tokens))
    }

    /// Decodes the prompt: with `cached`, the KV cache trimmed back to the prefix and only the
    /// suffix; otherwise the whole prompt from position 0 (which puts the prefix back in the KV
    /// cache). Records the prompt's tokens and time; returns as [`LlamaSession::feed`].
    fn feed_prompt(
        &mut self,
        prefix: &Prefix,
        suffix_tokens: &[LlamaToken],
        cached: bool,
        timing: &mut Timing,
    ) -> Result<(i32, usize), BackendError> {
        let started = Instant::now();
        let (idx, pos) = if cached {
            let n = u32::try_from(prefix.tokens.len()).map_err(failed("prefix length"))?;
            self.ctx
                .clear_kv_cache_seq(Some(0), Some(n), None)
                .map_err(failed("trimming the KV cache"))?;
            self.feed(suffix_tokens, prefix.tokens.len())?
        } else {
            self.ctx.clear_kv_cache();
            let all: Vec<LlamaToken> = prefix.tokens.iter().chain(suffix_tokens).copied().collect();
            let r = self.feed(&all, 0)?;
            // The KV cache now holds the prefix again at 0..n, decoded.
            if let Some(p) = self.prefix.as_mut() {
                p.in_kv = true;
            }
            self.prefix_loaded = false;
            r
        };
        timing.prompt = started.elapsed();
        timing.prompt_tokens = u32::try_from(if cached {
            suffix_tokens.len()
        } else {
            prefix.tokens.len() + suffix_tokens.len()
        })
        .unwrap_or(u32::MAX);
        Ok((idx, pos))
    }

    /// Renders the chat for `limit_c` twice and keeps the common beginning as the prefix
    /// (text and tokens), without touching the KV cache.
    fn split_prefix(&mut self, limit_c: f64) -> Result<(), BackendError> {
        if self.prefix.as_ref().is_some_and(|p| p.limit_c == limit_c) {
            return Ok(());
        }
        let system = self.prompts.system(limit_c).map_err(failed("prompt"))?;
        // The user prompt's window-independent beginning (v2's static sentence) is cached too.
        let lead = self.prompts.user_static_lead().map_err(failed("prompt"))?;
        let a = self.engine.chat(&system, &format!("{lead}A"))?;
        let b = self.engine.chat(&system, &format!("{lead}B"))?;
        let mut n = a.bytes().zip(b.bytes()).take_while(|(x, y)| x == y).count();
        while !a.is_char_boundary(n) {
            n -= 1;
        }
        let text = a[..n].to_owned();
        let tokens = self
            .engine
            .model
            .vocab()
            .tokenize(text.as_bytes(), true, true);
        self.prefix = Some(Prefix {
            limit_c,
            text,
            tokens,
            in_kv: false,
        });
        Ok(())
    }

    /// Makes sure the KV cache holds the prefix for `limit_c`.
    fn ensure_prefix(&mut self, limit_c: f64) -> Result<(), BackendError> {
        self.split_prefix(limit_c)?;
        let Some(p) = self.prefix.as_ref() else {
            return Err(BackendError::Failed("no prompt prefix".into()));
        };
        if p.in_kv {
            return Ok(());
        }
        let tokens = p.tokens.clone();
        let entry = self.cache_entry(p);
        self.ctx.clear_kv_cache();
        self.prefix_loaded = match &entry {
            Some(e) => self.load_cached(e, &tokens),
            None => false,
        };
        if !self.prefix_loaded {
            self.ctx.clear_kv_cache();
            self.feed(&tokens, 0)?;
            if let Some(e) = &entry {
                self.save_cached(e, &tokens);
            }
        }
        if let Some(p) = self.prefix.as_mut() {
            p.in_kv = true;
        }
        Ok(())
    }

    /// The prompt cache's entry for prefix `p`, when there is a cache.
    fn cache_entry(&self, p: &Prefix) -> Option<Entry> {
        let cfg = &self.engine.cfg;
        let dir = cfg.prompt_cache.as_ref()?;
        let model = &self.engine.model;
        let identity = Identity {
            format: prompt_cache::FORMAT,
            model_bytes: model.size(),
            model_fingerprint: self.engine.fingerprint.clone()?,
            model_params: model.n_params(),
            model_layers: model.n_layer(),
            model_embd: model.n_embd(),
            model_vocab: model.n_vocab(),
            prompt_version: self.prompts.name(),
            limit_c: p.limit_c,
            prefix_sha256: prompt_cache::sha256_hex(p.text.as_bytes()),
            prefix_tokens: p.tokens.len(),
        };
        Some(Entry::new(dir, identity))
    }

    /// Loads entry `e` into sequence 0 if it is sound and holds `tokens`; false (with the
    /// reason logged) otherwise, the KV cache then to be refilled by decoding.
    fn load_cached(&mut self, e: &Entry, tokens: &[LlamaToken]) -> bool {
        let why = match e.check() {
            Ok(()) => match self.ctx.state_seq_load_file(&e.kv, 0, tokens.len() + 1) {
                Ok((got, _)) if got == tokens => {
                    info!(file = %e.kv.display(), tokens = got.len(), "system prompt loaded from the prompt cache");
                    return true;
                }
                Ok((got, _)) => format!(
                    "it holds {} other tokens than the prefix's {}",
                    got.len(),
                    tokens.len()
                ),
                Err(err) => format!("llama.cpp refused it ({err})"),
            },
            Err(Miss::Absent) => {
                info!(file = %e.kv.display(), "no prompt cache entry yet; decoding the system prompt");
                return false;
            }
            Err(m) => m.to_string(),
        };
        warn!(file = %e.kv.display(), reason = %why, "prompt cache entry not used; decoding the system prompt and writing it again");
        false
    }

    /// Writes the prefix now in sequence 0 as entry `e`; a failure is a warning.
    fn save_cached(&self, e: &Entry, tokens: &[LlamaToken]) {
        let dir = e.kv.parent().unwrap_or_else(|| std::path::Path::new("."));
        let written = std::fs::create_dir_all(dir)
            .map_err(|err| err.to_string())
            .and_then(|()| {
                self.ctx
                    .state_seq_save_file(e.kv_tmp(), 0, tokens)
                    .map_err(|err| format!("llama.cpp could not write it ({err})"))
            })
            .and_then(|_| e.publish().map_err(|err| err.to_string()));
        match written {
            Ok(()) => info!(file = %e.kv.display(), "system prompt written to the prompt cache"),
            Err(why) => {
                let _ = std::fs::remove_file(e.kv_tmp());
                warn!(dir = %dir.display(), reason = %why, "the prompt cache cannot be written; going on without it");
            }
        }
    }

    /// Decodes `tokens` at positions `pos0..`, in batches; returns the logits index of the last
    /// token and the next position.
    fn feed(&mut self, tokens: &[LlamaToken], pos0: usize) -> Result<(i32, usize), BackendError> {
        if tokens.is_empty() {
            return Err(BackendError::Failed("nothing to decode".into()));
        }
        if pos0 + tokens.len() > self.engine.cfg.n_ctx as usize {
            return Err(BackendError::Failed(format!(
                "the prompt needs {} tokens, the context has {} (raise --ctx-size)",
                pos0 + tokens.len(),
                self.engine.cfg.n_ctx
            )));
        }
        let chunk = self.ctx.n_batch().max(1) as usize;
        let mut pos = pos0;
        for part in tokens.chunks(chunk) {
            self.batch.clear();
            for (i, t) in part.iter().enumerate() {
                let last = pos + i + 1 == pos0 + tokens.len();
                self.batch
                    .add(*t, (pos + i) as i32, &[0], last)
                    .map_err(failed("filling the batch"))?;
            }
            self.ctx
                .decode(&mut self.batch)
                .map_err(failed("llama.cpp decode"))?;
            pos += part.len();
        }
        Ok((self.batch.n_tokens() - 1, pos))
    }

    /// Generates the answer after the prompt: sampled tokens checked by the grammar, forced
    /// stretches fed in one batch, until the grammar allows only the end.
    fn generate(
        &mut self,
        mut idx: i32,
        mut pos: usize,
        seed: u32,
        timing: &mut Timing,
    ) -> Result<String, BackendError> {
        let cfg = &self.engine.cfg;
        let mut chain = LlamaSampler::chain_simple([
            LlamaSampler::top_k(40),
            LlamaSampler::top_p(0.95, 1),
            LlamaSampler::min_p(0.05, 1),
            LlamaSampler::temp(cfg.temperature),
            LlamaSampler::dist(seed),
        ]);
        self.grammar.reset();
        let max_tokens = cfg.max_tokens;
        let vocab = self.engine.model.vocab();
        let mut bytes = Vec::new();
        // Tokens to decode next: a sampled token and the forced text after it go together in
        // one batch (a batch of k tokens costs far less than k single decodes).
        let mut pending: Vec<LlamaToken> = Vec::new();
        // Sampling time of the sampled token in `pending`, if there is one.
        let mut sampled_in_pending: Option<Duration> = None;
        loop {
            let forced = self.grammar.forced().map_err(failed("grammar"))?;
            bytes.extend_from_slice(forced.text.as_bytes());
            if forced.complete {
                break;
            }
            let n_forced = if forced.text.is_empty() {
                0
            } else {
                let toks = vocab.tokenize(forced.text.as_bytes(), false, false);
                pending.extend(&toks);
                toks.len()
            };
            timing.forced += u32::try_from(n_forced).unwrap_or(u32::MAX);
            if !pending.is_empty() {
                let t0 = Instant::now();
                (idx, pos) = self.feed(&pending, pos)?;
                // A step that decoded one sampled token alone is a generation step, as in
                // llama-bench's tg; a batch with forced tokens is counted apart.
                match sampled_in_pending.take() {
                    Some(sampling) if n_forced == 0 => {
                        timing.gen_steps += 1;
                        timing.sampling += sampling + t0.elapsed();
                    }
                    Some(sampling) => timing.forced_time += sampling + t0.elapsed(),
                    None => timing.forced_time += t0.elapsed(),
                }
                pending.clear();
            }
            if timing.sampled + timing.forced >= max_tokens {
                break;
            }
            let t0 = Instant::now();
            let token = self.sample(&mut chain, idx, timing)?;
            if vocab.is_eog(token) {
                break;
            }
            self.grammar.accept(token).map_err(failed("grammar"))?;
            bytes.extend(vocab.token_to_piece(token, false, None));
            pending.push(token);
            sampled_in_pending = Some(t0.elapsed());
            timing.sampled += 1;
        }
        String::from_utf8(bytes).map_err(failed("the answer is not UTF-8"))
    }
}

impl LlamaSession<'_> {
    /// One token: sampled without the grammar, checked by it, and only if rejected resampled
    /// under it, first among the 512 likeliest candidates, else over the whole vocabulary.
    fn sample(
        &mut self,
        chain: &mut LlamaSampler,
        idx: i32,
        timing: &mut Timing,
    ) -> Result<LlamaToken, BackendError> {
        let token = chain.sample(&self.ctx, idx);
        if self.grammar.allows(token) {
            return Ok(token);
        }
        timing.rejected += 1;
        let logits = self.ctx.get_logits_ith(idx);
        let mut top: Vec<(f32, i32)> = (0_i32..).zip(logits).map(|(i, l)| (*l, i)).collect();
        let k = RESAMPLE_TOP.min(top.len());
        if k < top.len() {
            top.select_nth_unstable_by(k, |a, b| b.0.total_cmp(&a.0));
            top.truncate(k);
        }
        let mut cands = LlamaTokenDataArray::from_iter(
            top.into_iter()
                .map(|(l, i)| LlamaTokenData::new(LlamaToken(i), l, 0.0)),
            false,
        );
        self.grammar.constrain(&mut cands);
        if !cands.data.iter().any(|d| d.logit() != f32::NEG_INFINITY) {
            // Nothing likely is allowed: the slow path over every token.
            cands = self.ctx.token_data_array_ith(idx);
            self.grammar.constrain(&mut cands);
        }
        chain.apply(&mut cands);
        cands
            .selected_token()
            .ok_or_else(|| BackendError::Failed("the grammar allows no token".into()))
    }
}

/// The recommendation in the model's answer `text` to `lever`'s prompts (`current_alpha` for
/// α's keep), with the answer's token counts and rates.
fn recommendation(
    text: &str,
    lever: Lever,
    current_alpha: f64,
    timing: &Timing,
) -> Result<Recommendation, BackendError> {
    let a = parse_answer_for(text, lever, current_alpha).map_err(failed("the model's answer"))?;
    let rate = |n: u32, d: Duration| {
        if d.is_zero() {
            0.0
        } else {
            (f64::from(n) / d.as_secs_f64()) as f32
        }
    };
    Ok(Recommendation {
        tool: a.tool,
        alpha: a.alpha,
        justification: a.justification,
        prompt_tokens: timing.prompt_tokens,
        generated_tokens: timing.sampled,
        forced_tokens: timing.forced,
        prompt_tokens_per_s: rate(timing.prompt_tokens, timing.prompt),
        gen_tokens_per_s: rate(timing.gen_steps, timing.sampling),
    })
}

/// On a rejected token, the grammar is first applied to this many likeliest candidates.
const RESAMPLE_TOP: usize = 512;

impl Backend for LlamaSession<'_> {
    fn name(&self) -> &'static str {
        "llama"
    }

    fn recommend(&mut self, w: &WindowStats) -> Result<Recommendation, BackendError> {
        self.answer(w, true).map(|(_, r)| r)
    }

    fn recommend_uncached(&mut self, w: &WindowStats) -> Result<Recommendation, BackendError> {
        self.answer(w, false).map(|(_, r)| r)
    }
}
