//! [`AlphaDecision`]: one recommendation of the SAC entropy coefficient α, supervisor → controller.

use iceoryx2::prelude::ZeroCopySend;

use crate::{FixedStr, SCHEMA_VERSION};

/// Capacity of [`AlphaDecision::justification`] in bytes of UTF-8.
pub const JUSTIFICATION_BYTES: usize = 192;

/// The five tools of the paper's LLM agent. On the wire this is a `u32` (see
/// [`AlphaDecision::tool`]) so that a foreign publisher cannot write an invalid enum value.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u32)]
pub enum AlphaTool {
    /// More exploration: α ∈ [0.4, 0.8].
    Increase = 1,
    /// Balanced exploration: α ∈ [0.2, 0.4].
    Moderate = 2,
    /// Exploit proven policies: α ∈ [0.05, 0.2].
    Decrease = 3,
    /// Keep the current α (the α field then only echoes what the supervisor saw).
    Keep = 4,
    /// Back to the default, α = 0.2.
    Reset = 5,
}

/// α used by [`AlphaTool::Reset`].
pub const RESET_ALPHA: f64 = 0.2;

impl AlphaTool {
    /// Every tool, in wire-code order.
    pub const ALL: [AlphaTool; 5] = [
        AlphaTool::Increase,
        AlphaTool::Moderate,
        AlphaTool::Decrease,
        AlphaTool::Keep,
        AlphaTool::Reset,
    ];

    /// The wire code.
    pub const fn code(self) -> u32 {
        self as u32
    }

    /// The tool for a wire code, if there is one.
    pub fn from_code(code: u32) -> Option<Self> {
        Self::ALL.into_iter().find(|t| t.code() == code)
    }

    /// The function name the LLM calls (as in the prompts and grammar under `prompts/`).
    pub const fn name(self) -> &'static str {
        match self {
            AlphaTool::Increase => "increase_exploration",
            AlphaTool::Moderate => "moderate_exploration",
            AlphaTool::Decrease => "decrease_exploration",
            AlphaTool::Keep => "keep_alpha",
            AlphaTool::Reset => "reset_alpha",
        }
    }

    /// The tool for a function name.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|t| t.name() == name)
    }

    /// The closed α range this tool may set, or `None` for [`AlphaTool::Keep`], which sets
    /// nothing. Reset's range is the single point [`RESET_ALPHA`].
    pub const fn alpha_range(self) -> Option<(f64, f64)> {
        match self {
            AlphaTool::Increase => Some((0.4, 0.8)),
            AlphaTool::Moderate => Some((0.2, 0.4)),
            AlphaTool::Decrease => Some((0.05, 0.2)),
            AlphaTool::Keep => None,
            AlphaTool::Reset => Some((RESET_ALPHA, RESET_ALPHA)),
        }
    }
}

impl std::fmt::Display for AlphaTool {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// One α recommendation for one window. Service `<prefix>/alpha`.
///
/// Layout (`#[repr(C)]`, 256 bytes, little-endian on every supported target):
///
/// | offset | field | type | unit / meaning |
/// |---|---|---|---|
/// | 0 | `schema_version` | u32 | [`SCHEMA_VERSION`] |
/// | 4 | `tool` | u32 | [`AlphaTool`] code |
/// | 8 | `window_id` | u64 | index of the window the decision answers (0-based) |
/// | 16 | `alpha` | f64 | recommended α (Keep: the α the supervisor saw) |
/// | 24 | `asked_at_s` | f64 | mission time the window closed and the model was asked, s |
/// | 32 | `latency_s` | f64 | measured wall time from asking to publishing, s |
/// | 40 | `prompt_tokens` | u32 | tokens the model processed for this decision |
/// | 44 | `generated_tokens` | u32 | tokens it generated |
/// | 48 | `prompt_tokens_per_s` | f32 | prompt processing rate |
/// | 52 | `gen_tokens_per_s` | f32 | generation rate |
/// | 56 | `flags` | u32 | bit 0: late (inference outlasted the window) |
/// | 60 | `justification` | FixedStr<192> | u32 length + 192 bytes UTF-8 |
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("astrea.AlphaDecision")]
#[repr(C)]
pub struct AlphaDecision {
    /// Must equal [`SCHEMA_VERSION`].
    pub schema_version: u32,
    /// [`AlphaTool`] wire code; read it with [`AlphaDecision::tool`].
    pub tool: u32,
    /// The window this decision answers.
    pub window_id: u64,
    /// Recommended α.
    pub alpha: f64,
    /// Mission time at which the window closed and the model was asked, in seconds.
    pub asked_at_s: f64,
    /// Measured wall-clock latency of the decision, in seconds.
    pub latency_s: f64,
    /// Prompt tokens processed (0 for non-LLM backends).
    pub prompt_tokens: u32,
    /// Tokens generated (0 for non-LLM backends).
    pub generated_tokens: u32,
    /// Prompt processing throughput, tokens per second.
    pub prompt_tokens_per_s: f32,
    /// Generation throughput, tokens per second.
    pub gen_tokens_per_s: f32,
    /// Bit field, see [`AlphaDecision::FLAG_LATE`].
    pub flags: u32,
    /// One line of justification, UTF-8.
    pub justification: FixedStr<JUSTIFICATION_BYTES>,
}

impl AlphaDecision {
    /// What a latency model reads of this decision.
    pub fn asked(&self) -> crate::latency::Asked {
        crate::latency::Asked {
            asked_at_s: self.asked_at_s,
            measured_s: self.latency_s,
            window_id: self.window_id,
        }
    }

    /// The inference took longer than the window it answers.
    pub const FLAG_LATE: u32 = 1;

    /// A decision with the current schema version and no measurements.
    pub fn new(tool: AlphaTool, alpha: f64, window_id: u64, asked_at_s: f64) -> Self {
        Self {
            schema_version: SCHEMA_VERSION,
            tool: tool.code(),
            window_id,
            alpha,
            asked_at_s,
            latency_s: 0.0,
            prompt_tokens: 0,
            generated_tokens: 0,
            prompt_tokens_per_s: 0.0,
            gen_tokens_per_s: 0.0,
            flags: 0,
            justification: FixedStr::default(),
        }
    }

    /// Sets the justification (truncated to [`JUSTIFICATION_BYTES`] at a character boundary).
    pub fn with_justification(mut self, text: &str) -> Self {
        self.justification = FixedStr::new(text);
        self
    }

    /// The tool, or `None` for an unknown wire code.
    pub fn tool(&self) -> Option<AlphaTool> {
        AlphaTool::from_code(self.tool)
    }

    /// Whether the decision was marked late.
    pub fn is_late(&self) -> bool {
        self.flags & Self::FLAG_LATE != 0
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::mem::{align_of, offset_of, size_of};

    #[test]
    fn layout_is_pinned() {
        assert_eq!(size_of::<AlphaDecision>(), 256);
        assert_eq!(align_of::<AlphaDecision>(), 8);
        assert_eq!(offset_of!(AlphaDecision, schema_version), 0);
        assert_eq!(offset_of!(AlphaDecision, tool), 4);
        assert_eq!(offset_of!(AlphaDecision, window_id), 8);
        assert_eq!(offset_of!(AlphaDecision, alpha), 16);
        assert_eq!(offset_of!(AlphaDecision, asked_at_s), 24);
        assert_eq!(offset_of!(AlphaDecision, latency_s), 32);
        assert_eq!(offset_of!(AlphaDecision, prompt_tokens), 40);
        assert_eq!(offset_of!(AlphaDecision, generated_tokens), 44);
        assert_eq!(offset_of!(AlphaDecision, prompt_tokens_per_s), 48);
        assert_eq!(offset_of!(AlphaDecision, gen_tokens_per_s), 52);
        assert_eq!(offset_of!(AlphaDecision, flags), 56);
        assert_eq!(offset_of!(AlphaDecision, justification), 60);
    }

    #[test]
    fn tool_codes_and_names_round_trip() {
        for tool in AlphaTool::ALL {
            assert_eq!(AlphaTool::from_code(tool.code()), Some(tool));
            assert_eq!(AlphaTool::from_name(tool.name()), Some(tool));
        }
        assert_eq!(AlphaTool::from_code(0), None);
        assert_eq!(AlphaTool::from_code(6), None);
        assert_eq!(AlphaTool::from_name("increase"), None);
    }

    #[test]
    fn unknown_tool_code_reads_as_none() {
        let mut d = AlphaDecision::new(AlphaTool::Keep, 0.3, 0, 0.0);
        d.tool = 42;
        assert_eq!(d.tool(), None);
    }
}
