//! The prompts the model sees, rendered from the versioned templates in `prompts/` (embedded at
//! build time, so the binary is self-contained and the log's `prompt_version` names exactly what
//! was shown).
//!
//! ```
//! use llm_supervisor::prompt::PromptSet;
//! let prompts = PromptSet::v1().unwrap();
//! let system = prompts.system(60.0).unwrap();
//! assert!(system.contains("THERMAL LIMIT: 60°C"));
//! assert!(system.contains("danger zone (≥59°C)"));
//! ```

use minijinja::{Environment, Value, context};

use ipc_types::decision::RESET_ALPHA;

use crate::window::WindowStats;

/// The prompt version this build embeds (the directory under `prompts/`).
pub const PROMPT_VERSION: &str = "v1";

const SYSTEM_V1: &str = include_str!("../../prompts/v1/system.j2");
const USER_V1: &str = include_str!("../../prompts/v1/user.j2");
const TOOLS_V1: &str = include_str!("../../prompts/v1/tools.json");
const GRAMMAR_V1: &str = include_str!("../../prompts/v1/tool_call.gbnf");

/// The danger zone starts this far below the thermal limit, °C (the paper: 60 °C → 59 °C).
pub const DANGER_MARGIN_C: f64 = 1.0;

/// A template or the tool list failed.
#[derive(Debug, thiserror::Error)]
pub enum PromptError {
    /// A template does not parse or does not render.
    #[error("prompt template {name}: {source}")]
    Template {
        /// Template name.
        name: &'static str,
        /// Cause.
        source: minijinja::Error,
    },
    /// `tools.json` is not valid JSON.
    #[error("prompts/{PROMPT_VERSION}/tools.json: {0}")]
    Tools(#[from] serde_json::Error),
    /// A value the prompt needs is not a finite number.
    #[error("cannot render the prompt: {what} is {value}")]
    NotFinite {
        /// Which value.
        what: &'static str,
        /// The value.
        value: f64,
    },
}

/// The templates, tool definitions and grammar of one prompt version.
pub struct PromptSet {
    env: Environment<'static>,
    tools: serde_json::Value,
    grammar: &'static str,
}

impl std::fmt::Debug for PromptSet {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PromptSet")
            .field("version", &PROMPT_VERSION)
            .finish_non_exhaustive()
    }
}

/// The `fixed(n)` filter: a number with exactly `n` decimals (`0.56 | fixed(3)` → `0.560`).
fn fixed(value: f64, decimals: u32) -> String {
    format!("{:.*}", decimals as usize, value)
}

impl PromptSet {
    /// The `v1` prompts: the paper's.
    pub fn v1() -> Result<Self, PromptError> {
        let mut env = Environment::new();
        env.add_filter("fixed", fixed);
        for (name, src) in [("system", SYSTEM_V1), ("user", USER_V1)] {
            env.add_template(name, src)
                .map_err(|source| PromptError::Template { name, source })?;
        }
        Ok(Self {
            env,
            tools: serde_json::from_str(TOOLS_V1)?,
            grammar: GRAMMAR_V1,
        })
    }

    /// The system prompt for a thermal limit (the danger zone starts 1 °C below it).
    pub fn system(&self, limit_c: f64) -> Result<String, PromptError> {
        finite("the thermal limit", limit_c)?;
        self.render(
            "system",
            context! {
                limit_c,
                danger_c => limit_c - DANGER_MARGIN_C,
                tools => Value::from_serialize(&self.tools),
                reset_alpha => RESET_ALPHA,
            },
        )
    }

    /// The user prompt for a closed window. The window number is 1-based (`window_id + 1`),
    /// like the paper's "Window #4".
    pub fn user(&self, w: &WindowStats) -> Result<String, PromptError> {
        finite("the average duration", w.avg_duration_steps)?;
        finite("the average gradient", w.avg_gradient)?;
        finite("the danger-zone percentage", w.avg_danger_pct)?;
        finite("the current α", w.current_alpha)?;
        self.render(
            "user",
            context! {
                window_number => w.window_id.saturating_add(1),
                scenarios => w.episodes,
                avg_duration_steps => w.avg_duration_steps,
                avg_gradient => w.avg_gradient,
                avg_danger_pct => w.avg_danger_pct,
                current_alpha => w.current_alpha,
            },
        )
    }

    /// The tool definitions (OpenAI function-calling form).
    pub fn tools(&self) -> &serde_json::Value {
        &self.tools
    }

    /// The GBNF grammar of the answer (root rule `root`).
    pub fn grammar(&self) -> &'static str {
        self.grammar
    }

    fn render(&self, name: &'static str, ctx: Value) -> Result<String, PromptError> {
        self.env
            .get_template(name)
            .and_then(|t| t.render(ctx))
            .map_err(|source| PromptError::Template { name, source })
    }
}

fn finite(what: &'static str, value: f64) -> Result<(), PromptError> {
    if value.is_finite() {
        Ok(())
    } else {
        Err(PromptError::NotFinite { what, value })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The paper's user-prompt sample ("Window #4").
    pub(crate) fn window4() -> WindowStats {
        WindowStats {
            window_id: 3,
            end_s: 4.0 * 3600.0,
            episodes: 5,
            avg_duration_steps: 5.6,
            avg_gradient: 0.1553,
            avg_danger_pct: 0.7,
            current_alpha: 0.56,
            limit_c: 60.0,
        }
    }

    fn expected(name: &str) -> String {
        let path = format!(
            "{}/../prompts/{PROMPT_VERSION}/expected/{name}",
            env!("CARGO_MANIFEST_DIR")
        );
        std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"))
    }

    #[test]
    fn system_prompt_snapshot_matches_the_paper_sample() {
        let got = PromptSet::v1().unwrap().system(60.0).unwrap();
        assert_eq!(got.trim_end(), expected("system_60c.txt").trim_end());
    }

    #[test]
    fn user_prompt_snapshot_matches_the_paper_window_4() {
        let got = PromptSet::v1().unwrap().user(&window4()).unwrap();
        assert_eq!(got.trim_end(), expected("user_window4.txt").trim_end());
    }

    #[test]
    fn the_limit_and_danger_zone_follow_the_configured_limit() {
        let got = PromptSet::v1().unwrap().system(57.0).unwrap();
        assert!(got.contains("THERMAL LIMIT: 57°C"), "{got}");
        assert!(got.contains("(≥56°C)"), "{got}");
    }

    #[test]
    fn every_tool_is_defined_and_in_the_grammar() {
        let p = PromptSet::v1().unwrap();
        let names: Vec<&str> = p
            .tools()
            .as_array()
            .unwrap()
            .iter()
            .map(|t| t["function"]["name"].as_str().unwrap())
            .collect();
        let want: Vec<&str> = ipc_types::AlphaTool::ALL.iter().map(|t| t.name()).collect();
        assert_eq!(names, want);
        for n in names {
            assert!(p.grammar().contains(&format!("\\\"{n}\\\"")), "{n}");
        }
        // The bounds in tools.json are the wire contract's.
        for (tool, def) in ipc_types::AlphaTool::ALL
            .iter()
            .zip(p.tools().as_array().unwrap())
        {
            let a = &def["function"]["parameters"]["properties"]["alpha"];
            match tool.alpha_range() {
                Some((lo, hi)) if *tool != ipc_types::AlphaTool::Reset => {
                    assert_eq!(
                        (a["minimum"].as_f64(), a["maximum"].as_f64()),
                        (Some(lo), Some(hi))
                    );
                }
                _ => assert!(a.is_null(), "{tool} takes no α"),
            }
        }
    }

    #[test]
    fn a_non_finite_metric_is_an_error_not_a_nan_in_the_prompt() {
        let mut w = window4();
        w.current_alpha = f64::NAN;
        let err = PromptSet::v1().unwrap().user(&w).unwrap_err();
        assert!(err.to_string().contains("current α"), "{err}");
    }
}
