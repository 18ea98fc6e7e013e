//! [`LeverDecision`]: one move of one of the controller's levers (the SAC entropy coefficient α,
//! the target cost rate, the reward's weights), supervisor → controller.

use iceoryx2::prelude::ZeroCopySend;

pub use child_args::Lever;

use crate::{FixedStr, SCHEMA_VERSION};

/// Capacity of [`LeverDecision::justification`] in bytes of UTF-8.
pub const JUSTIFICATION_BYTES: usize = 192;

/// The tools a supervisor calls, one set per [`Lever`]: the paper's five for α, and for each
/// other lever `raise_<lever>`, `lower_<lever>`, `keep_<lever>`, `reset_<lever>`. On the wire
/// this is a `u32` (see [`LeverDecision::tool`]) so that a foreign publisher cannot write an
/// invalid enum value; the code names the lever (α 1–5, then 11–15, 21–25, 31–35), so a tool
/// cannot be sent for the wrong lever.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u32)]
pub enum LeverTool {
    /// More exploration: α ∈ [0.4, 0.8].
    Increase = 1,
    /// Balanced exploration: α ∈ [0.2, 0.4].
    Moderate = 2,
    /// Exploit proven policies: α ∈ [0.05, 0.2].
    Decrease = 3,
    /// Keep the current α (the value field then only echoes what the supervisor saw).
    Keep = 4,
    /// Back to the default, α = 0.2.
    Reset = 5,
    /// A higher target cost rate: λ eases off ([`Lever::raise_range`]).
    RaiseCostTarget = 11,
    /// A lower target cost rate: λ presses harder ([`Lever::lower_range`]).
    LowerCostTarget = 13,
    /// Keep the target cost rate.
    KeepCostTarget = 14,
    /// Back to the controller's configured target cost rate (the value is ignored).
    ResetCostTarget = 15,
    /// More weight on CPU utilisation in the reward.
    RaiseUtilisationWeight = 21,
    /// Less weight on CPU utilisation in the reward.
    LowerUtilisationWeight = 23,
    /// Keep the utilisation weight.
    KeepUtilisationWeight = 24,
    /// Back to the controller's configured utilisation weight (the value is ignored).
    ResetUtilisationWeight = 25,
    /// More weight on the thermal safety bonus in the reward.
    RaiseSafetyWeight = 31,
    /// Less weight on the thermal safety bonus in the reward.
    LowerSafetyWeight = 33,
    /// Keep the safety weight.
    KeepSafetyWeight = 34,
    /// Back to the controller's configured safety weight (the value is ignored).
    ResetSafetyWeight = 35,
}

/// α used by [`LeverTool::Reset`].
pub const RESET_ALPHA: f64 = 0.2;

/// What a tool does to its lever.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ToolAction {
    /// Sets the lever to the decision's value, which must lie in the tool's range.
    Set,
    /// Changes nothing.
    Keep,
    /// Back to the controller's own value for the lever.
    Reset,
}

impl LeverTool {
    /// Every tool, in wire-code order.
    pub const ALL: [LeverTool; 17] = [
        LeverTool::Increase,
        LeverTool::Moderate,
        LeverTool::Decrease,
        LeverTool::Keep,
        LeverTool::Reset,
        LeverTool::RaiseCostTarget,
        LeverTool::LowerCostTarget,
        LeverTool::KeepCostTarget,
        LeverTool::ResetCostTarget,
        LeverTool::RaiseUtilisationWeight,
        LeverTool::LowerUtilisationWeight,
        LeverTool::KeepUtilisationWeight,
        LeverTool::ResetUtilisationWeight,
        LeverTool::RaiseSafetyWeight,
        LeverTool::LowerSafetyWeight,
        LeverTool::KeepSafetyWeight,
        LeverTool::ResetSafetyWeight,
    ];

    /// The paper's five α tools.
    pub const ALPHA: [LeverTool; 5] = [
        LeverTool::Increase,
        LeverTool::Moderate,
        LeverTool::Decrease,
        LeverTool::Keep,
        LeverTool::Reset,
    ];

    /// The wire code.
    pub const fn code(self) -> u32 {
        self as u32
    }

    /// The tool for a wire code, if there is one.
    pub fn from_code(code: u32) -> Option<Self> {
        Self::ALL.into_iter().find(|t| t.code() == code)
    }

    /// The lever this tool moves.
    pub const fn lever(self) -> Lever {
        match self.code() / 10 {
            0 => Lever::Alpha,
            1 => Lever::CostTarget,
            2 => Lever::UtilisationWeight,
            _ => Lever::SafetyWeight,
        }
    }

    /// The tools of one lever, in wire-code order.
    pub fn of(lever: Lever) -> impl Iterator<Item = LeverTool> {
        Self::ALL.into_iter().filter(move |t| t.lever() == lever)
    }

    /// What the tool does.
    pub const fn action(self) -> ToolAction {
        match self.code() % 10 {
            4 => ToolAction::Keep,
            5 => ToolAction::Reset,
            _ => ToolAction::Set,
        }
    }

    /// The function name the LLM calls (as in the prompts and grammar under `prompts/`).
    pub const fn name(self) -> &'static str {
        match self {
            LeverTool::Increase => "increase_exploration",
            LeverTool::Moderate => "moderate_exploration",
            LeverTool::Decrease => "decrease_exploration",
            LeverTool::Keep => "keep_alpha",
            LeverTool::Reset => "reset_alpha",
            LeverTool::RaiseCostTarget => "raise_cost_target",
            LeverTool::LowerCostTarget => "lower_cost_target",
            LeverTool::KeepCostTarget => "keep_cost_target",
            LeverTool::ResetCostTarget => "reset_cost_target",
            LeverTool::RaiseUtilisationWeight => "raise_utilisation_weight",
            LeverTool::LowerUtilisationWeight => "lower_utilisation_weight",
            LeverTool::KeepUtilisationWeight => "keep_utilisation_weight",
            LeverTool::ResetUtilisationWeight => "reset_utilisation_weight",
            LeverTool::RaiseSafetyWeight => "raise_safety_weight",
            LeverTool::LowerSafetyWeight => "lower_safety_weight",
            LeverTool::KeepSafetyWeight => "keep_safety_weight",
            LeverTool::ResetSafetyWeight => "reset_safety_weight",
        }
    }

    /// The tool for a function name.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|t| t.name() == name)
    }

    /// The closed range of values this tool may send, or `None` when the value is not read
    /// (every keep, and the resets of the levers other than α, which restore the controller's
    /// configured value). α's reset is the single point [`RESET_ALPHA`].
    pub const fn value_range(self) -> Option<(f64, f64)> {
        match self {
            LeverTool::Increase => Some((0.4, 0.8)),
            LeverTool::Moderate => Some((0.2, 0.4)),
            LeverTool::Decrease => Some((0.05, 0.2)),
            LeverTool::Reset => Some((RESET_ALPHA, RESET_ALPHA)),
            LeverTool::RaiseCostTarget
            | LeverTool::RaiseUtilisationWeight
            | LeverTool::RaiseSafetyWeight => Some(self.lever().raise_range()),
            LeverTool::LowerCostTarget
            | LeverTool::LowerUtilisationWeight
            | LeverTool::LowerSafetyWeight => Some(self.lever().lower_range()),
            _ => None,
        }
    }

    /// α's range of this tool (the paper's tools), `None` for the other levers' tools and keep.
    pub const fn alpha_range(self) -> Option<(f64, f64)> {
        match self.lever() {
            Lever::Alpha => self.value_range(),
            _ => None,
        }
    }
}

impl std::fmt::Display for LeverTool {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// One lever's move for one window. Service `<prefix>/alpha` (the name from when α was the
/// only lever).
///
/// Layout (`#[repr(C)]`, 256 bytes, little-endian on every supported target):
///
/// | offset | field | type | unit / meaning |
/// |---|---|---|---|
/// | 0 | `schema_version` | u32 | [`SCHEMA_VERSION`] |
/// | 4 | `tool` | u32 | [`LeverTool`] code (names the lever) |
/// | 8 | `window_id` | u64 | index of the window the decision answers (0-based) |
/// | 16 | `value` | f64 | the lever's new value (keep: the value the supervisor saw) |
/// | 24 | `asked_at_s` | f64 | mission time the window closed and the model was asked, s |
/// | 32 | `latency_s` | f64 | measured wall time from asking to publishing, s |
/// | 40 | `prompt_tokens` | u32 | tokens the model processed for this decision |
/// | 44 | `generated_tokens` | u32 | tokens it generated |
/// | 48 | `prompt_tokens_per_s` | f32 | prompt processing rate |
/// | 52 | `gen_tokens_per_s` | f32 | generation rate |
/// | 56 | `flags` | u32 | bit 0: late (inference outlasted the window) |
/// | 60 | `justification` | FixedStr<192> | u32 length + 192 bytes UTF-8 |
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("astrea.LeverDecision")]
#[repr(C)]
pub struct LeverDecision {
    /// Must equal [`SCHEMA_VERSION`].
    pub schema_version: u32,
    /// [`LeverTool`] wire code; read it with [`LeverDecision::tool`].
    pub tool: u32,
    /// The window this decision answers.
    pub window_id: u64,
    /// The lever's new value (see [`LeverTool::value_range`]).
    pub value: f64,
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
    /// Bit field, see [`LeverDecision::FLAG_LATE`].
    pub flags: u32,
    /// One line of justification, UTF-8.
    pub justification: FixedStr<JUSTIFICATION_BYTES>,
}

impl LeverDecision {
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
    pub fn new(tool: LeverTool, value: f64, window_id: u64, asked_at_s: f64) -> Self {
        Self {
            schema_version: SCHEMA_VERSION,
            tool: tool.code(),
            window_id,
            value,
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
    pub fn tool(&self) -> Option<LeverTool> {
        LeverTool::from_code(self.tool)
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
        assert_eq!(size_of::<LeverDecision>(), 256);
        assert_eq!(align_of::<LeverDecision>(), 8);
        assert_eq!(offset_of!(LeverDecision, schema_version), 0);
        assert_eq!(offset_of!(LeverDecision, tool), 4);
        assert_eq!(offset_of!(LeverDecision, window_id), 8);
        assert_eq!(offset_of!(LeverDecision, value), 16);
        assert_eq!(offset_of!(LeverDecision, asked_at_s), 24);
        assert_eq!(offset_of!(LeverDecision, latency_s), 32);
        assert_eq!(offset_of!(LeverDecision, prompt_tokens), 40);
        assert_eq!(offset_of!(LeverDecision, generated_tokens), 44);
        assert_eq!(offset_of!(LeverDecision, prompt_tokens_per_s), 48);
        assert_eq!(offset_of!(LeverDecision, gen_tokens_per_s), 52);
        assert_eq!(offset_of!(LeverDecision, flags), 56);
        assert_eq!(offset_of!(LeverDecision, justification), 60);
    }

    #[test]
    fn tool_codes_and_names_round_trip() {
        for tool in LeverTool::ALL {
            assert_eq!(LeverTool::from_code(tool.code()), Some(tool));
            assert_eq!(LeverTool::from_name(tool.name()), Some(tool));
        }
        assert_eq!(LeverTool::from_code(0), None);
        assert_eq!(LeverTool::from_code(6), None);
        assert_eq!(
            LeverTool::from_code(12),
            None,
            "no moderate for the other levers"
        );
        assert_eq!(LeverTool::from_code(41), None);
        assert_eq!(LeverTool::from_name("increase"), None);
    }

    #[test]
    fn every_lever_has_a_set_a_keep_and_a_reset_and_its_tools_name_it() {
        use child_args::values::Choice;
        for &lever in Lever::ALL {
            let tools: Vec<LeverTool> = LeverTool::of(lever).collect();
            for action in [ToolAction::Set, ToolAction::Keep, ToolAction::Reset] {
                assert!(
                    tools.iter().any(|t| t.action() == action),
                    "{lever} {action:?}"
                );
            }
            for t in &tools {
                assert_eq!(t.lever(), lever);
                if lever != Lever::Alpha {
                    let word = lever.as_str().replace('-', "_");
                    assert!(t.name().ends_with(&word), "{t} for {lever}");
                }
                let (min, max) = lever.bounds();
                if let Some((lo, hi)) = t.value_range() {
                    assert!(
                        min <= lo && hi <= max,
                        "{t}'s range inside {lever}'s bounds"
                    );
                }
            }
        }
        assert_eq!(
            LeverTool::of(Lever::Alpha).collect::<Vec<_>>(),
            LeverTool::ALPHA
        );
    }

    #[test]
    fn unknown_tool_code_reads_as_none() {
        let mut d = LeverDecision::new(LeverTool::Keep, 0.3, 0, 0.0);
        d.tool = 42;
        assert_eq!(d.tool(), None);
    }
}
