//! The answer grammar (`prompts/vN/tool_call.gbnf`) as llama.cpp's grammar sampler, used three
//! ways:
//!
//! - **as a check** ([`ToolGrammar::allows`]): the token sampled without the grammar is tested
//!   alone; only when it is rejected is the grammar applied to the whole vocabulary and the token
//!   resampled ([`ToolGrammar::constrain`]). This is what llama.cpp's own `common_sampler` does:
//!   applying the grammar to all 49k candidates at every step costs more than the model's
//!   forward pass on a small model;
//! - **to fast-forward** ([`ToolGrammar::forced`]): where the grammar leaves exactly one possible
//!   next character (the JSON around the tool name and α), that text is not sampled token by
//!   token but fed to the model in one batch;
//! - **to test the grammar itself** ([`ToolGrammar::accepts`]): a candidate answer is tokenized
//!   and walked through the real sampler, as the tests do for every tool and both ends of every
//!   α range.

use llama_cpp_2::model::LlamaModel;
use llama_cpp_2::sampling::LlamaSampler;
use llama_cpp_2::token::LlamaToken;
use llama_cpp_2::token::data::LlamaTokenData;
use llama_cpp_2::token::data_array::LlamaTokenDataArray;

/// The grammar sampler failed.
#[derive(Debug, thiserror::Error)]
pub enum GrammarError {
    /// llama.cpp did not accept the grammar text.
    #[error("the answer grammar does not compile: {0}")]
    Compile(String),
    /// The grammar rejected a token it was asked to accept.
    #[error("the grammar rejected token {0}")]
    Rejected(i32),
}

/// Longest run of forced characters taken in one [`ToolGrammar::forced`] call.
const MAX_FORCED_CHARS: usize = 256;

/// What the grammar forces next.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Forced {
    /// The only possible continuation (already accepted by the grammar), possibly empty.
    pub text: String,
    /// After `text`, the answer is complete: only end-of-generation is allowed.
    pub complete: bool,
}

/// llama.cpp's grammar sampler for the answer grammar, with single-character probe tokens.
pub struct ToolGrammar {
    sampler: LlamaSampler,
    /// Printable ASCII, newline and two non-ASCII letters, each with a token that is exactly it.
    probes: Vec<(char, LlamaToken)>,
    eog: LlamaToken,
}

impl std::fmt::Debug for ToolGrammar {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ToolGrammar")
            .field("probes", &self.probes.len())
            .finish_non_exhaustive()
    }
}

impl ToolGrammar {
    /// Compiles `gbnf` (root rule `root`) against `model`'s vocabulary.
    pub fn new(model: &LlamaModel, gbnf: &str) -> Result<Self, GrammarError> {
        let sampler = LlamaSampler::grammar(model, gbnf, "root")
            .map_err(|e| GrammarError::Compile(e.to_string()))?;
        let vocab = model.vocab();
        let mut probes = Vec::new();
        let chars = (' '..='~').chain(['\n', 'α', 'é']);
        for c in chars {
            let mut buf = [0_u8; 4];
            let s = c.encode_utf8(&mut buf);
            if let [t] = vocab.tokenize(s.as_bytes(), false, false)[..]
                && vocab.token_to_piece(t, false, None) == s.as_bytes()
            {
                probes.push((c, t));
            }
        }
        Ok(Self {
            sampler,
            probes,
            eog: vocab.eos(),
        })
    }

    /// Back to the start of an answer.
    pub fn reset(&mut self) {
        self.sampler.reset();
    }

    /// Whether the grammar allows `token` next (does not change the grammar's state).
    pub fn allows(&mut self, token: LlamaToken) -> bool {
        let mut one = LlamaTokenDataArray::new(vec![LlamaTokenData::new(token, 1.0, 0.0)], false);
        self.sampler.apply(&mut one);
        one.data
            .first()
            .is_some_and(|d| d.logit() != f32::NEG_INFINITY)
    }

    /// Masks every candidate the grammar does not allow next.
    pub fn constrain(&mut self, candidates: &mut LlamaTokenDataArray) {
        self.sampler.apply(candidates);
    }

    /// Advances the grammar over `token`.
    pub fn accept(&mut self, token: LlamaToken) -> Result<(), GrammarError> {
        self.sampler
            .try_accept(token)
            .map_err(|_| GrammarError::Rejected(token.0))
    }

    /// Whether end-of-generation is allowed now (the answer is complete).
    pub fn allows_end(&mut self) -> bool {
        let eog = self.eog;
        self.allows(eog)
    }

    /// The end-of-generation token used for [`ToolGrammar::allows_end`].
    pub fn end_token(&self) -> LlamaToken {
        self.eog
    }

    /// Takes the continuation the grammar forces, character by character, while exactly one
    /// probe character (and not the end) is allowed. The forced text is accepted by the
    /// grammar; the caller feeds it to the model.
    ///
    /// This assumes that wherever the grammar allows a non-ASCII character it also allows more
    /// than one character (true of the answer grammar, whose only free text is the
    /// justification line).
    pub fn forced(&mut self) -> Result<Forced, GrammarError> {
        let mut out = Forced::default();
        while out.text.len() < MAX_FORCED_CHARS {
            let end = self.allows_end();
            let mut only = None;
            let mut count = 0;
            for i in 0..self.probes.len() {
                let (c, t) = self.probes[i];
                if self.allows(t) {
                    count += 1;
                    only = Some((c, t));
                    if count > 1 {
                        break;
                    }
                }
            }
            match (end, count, only) {
                (true, 0, _) => {
                    out.complete = true;
                    break;
                }
                (false, 1, Some((c, t))) => {
                    self.accept(t)?;
                    out.text.push(c);
                }
                _ => break,
            }
        }
        Ok(out)
    }

    /// Whether the grammar accepts `text` as a whole answer: every token of its tokenization
    /// in turn, then the end. Resets the grammar before and after.
    pub fn accepts(&mut self, model: &LlamaModel, text: &str) -> bool {
        self.reset();
        let tokens = model.vocab().tokenize(text.as_bytes(), false, false);
        let mut ok = true;
        for t in tokens {
            if !self.allows(t) || self.accept(t).is_err() {
                ok = false;
                break;
            }
        }
        let ok = ok && self.allows_end();
        self.reset();
        ok
    }
}
