//! The prompts the model sees, rendered from the versioned templates in `prompts/` (embedded at
//! build time, so the binary is self-contained and the log's `prompt_version` names exactly what
//! was shown).
//!
//! Two versions ship: [`PromptVersion::V1`], the paper's prompts as the paper prints them, and
//! [`PromptVersion::V2`] (the default), the same content made cheaper to answer: the user
//! prompt's one static sentence comes first (so it is part of the cached prefix), the answer's
//! justification line is at most 32 characters (v1: 80) and the tool call is compact JSON.
//! The levers beyond α have their own prompts ([`PromptSet::for_lever`], `prompts/levers-v2/`),
//! in v2's form.
//!
//! ```
//! use llm_supervisor::prompt::{PromptSet, PromptVersion};
//! let prompts = PromptSet::new(PromptVersion::V1).unwrap();
//! let system = prompts.system(60.0).unwrap();
//! assert!(system.contains("THERMAL LIMIT: 60°C"));
//! assert!(system.contains("danger zone (≥59°C)"));
//! ```

use std::borrow::Cow;

use ipc_types::Lever;
use minijinja::{Environment, Value, context};

use ipc_types::decision::RESET_ALPHA;

use crate::window::WindowStats;

/// A prompt version: a directory under `prompts/`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, clap::ValueEnum)]
pub enum PromptVersion {
    /// The paper's prompts (`prompts/v1/`).
    V1,
    /// The paper's content, fewer tokens per decision (`prompts/v2/`); the default.
    #[default]
    V2,
}

impl PromptVersion {
    /// Every shipped version, oldest first.
    pub const ALL: [Self; 2] = [Self::V1, Self::V2];

    /// The directory name under `prompts/` (`"v1"`, `"v2"`), as logged.
    pub fn name(self) -> &'static str {
        match self {
            Self::V1 => "v1",
            Self::V2 => "v2",
        }
    }

    /// The embedded files: system template, user template, tools, grammar.
    fn sources(self) -> [&'static str; 4] {
        match self {
            Self::V1 => [
                include_str!("../../prompts/v1/system.j2"),
                include_str!("../../prompts/v1/user.j2"),
                include_str!("../../prompts/v1/tools.json"),
                include_str!("../../prompts/v1/tool_call.gbnf"),
            ],
            Self::V2 => [
                include_str!("../../prompts/v2/system.j2"),
                include_str!("../../prompts/v2/user.j2"),
                include_str!("../../prompts/v2/tools.json"),
                include_str!("../../prompts/v2/tool_call.gbnf"),
            ],
        }
    }
}

impl std::fmt::Display for PromptVersion {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// The danger zone starts this far below the thermal limit, °C (the paper: 60 °C → 59 °C).
pub const DANGER_MARGIN_C: f64 = 1.0;

/// A template or the tool list failed.
#[derive(Debug, thiserror::Error)]
pub enum PromptError {
    /// A template does not parse or does not render.
    #[error("prompt template {name}: {source}")]
    #[expect(missing_docs)]
    Template {
        /// Template name.
        name: &'static str,
        source: minijinja::Error,
    },
    /// `tools.json` is not valid JSON.
    #[error("prompts/{version}/tools.json: {source}")]
    #[expect(missing_docs)]
    Tools {
        version: PromptVersion,
        source: serde_json::Error,
    },
    /// A value the prompt needs is not a finite number.
    #[error("cannot render the prompt: {what} is {value}")]
    #[expect(missing_docs)]
    NotFinite {
        /// Which value.
        what: &'static str,
        value: f64,
    },
    /// The controller's summaries do not report the lever the prompts move.
    #[error(
        "cannot render the prompt: the controller's summaries report no {what} (a target cost \
         rate only with `rl-controller --learner sac-lagrangian`)"
    )]
    LeverUnknown {
        /// The lever, in the prompts' words.
        what: &'static str,
    },
}

/// The prompts of the levers beyond α (`prompts/levers-v2/`), as logged.
pub const LEVERS_VERSION: &str = "levers-v2";

/// How the levers' prompts name a lever and say what it does.
fn setting_words(lever: Lever) -> (&'static str, &'static str) {
    match lever {
        Lever::SafetyWeight => (
            "safety weight",
            "the reward's weight of the thermal safety bonus, a bonus that grows as the hottest sensor runs cooler, up to 2 °C below the limit (default 0.2; higher = more caution).",
        ),
        Lever::UtilisationWeight => (
            "utilisation weight",
            "the reward's weight of CPU utilisation (default 1.0; higher = the controller pushes CPU harder).",
        ),
        Lever::CostTarget => (
            "target cost rate",
            "the share of steps at or near the limit that the constrained learner's multiplier aims at (default 0.01; lower = more caution).",
        ),
        Lever::Alpha => ("α", "SAC's entropy coefficient."),
    }
}

/// The templates, tool definitions and grammar of one prompt version, for one lever.
pub struct PromptSet {
    version: PromptVersion,
    lever: Lever,
    env: Environment<'static>,
    tools: serde_json::Value,
    grammar: Cow<'static, str>,
}

impl std::fmt::Debug for PromptSet {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PromptSet")
            .field("version", &self.version)
            .finish_non_exhaustive()
    }
}

/// The `fixed(n)` filter: a number with exactly `n` decimals (`0.56 | fixed(3)` → `0.560`).
fn fixed(value: f64, decimals: u32) -> String {
    format!("{:.*}", decimals as usize, value)
}

impl PromptSet {
    /// The prompts of `version`.
    pub fn new(version: PromptVersion) -> Result<Self, PromptError> {
        let [system, user, tools, grammar] = version.sources();
        let mut env = Environment::new();
        env.add_filter("fixed", fixed);
        for (name, src) in [("system", system), ("user", user)] {
            env.add_template(name, src)
                .map_err(|source| PromptError::Template { name, source })?;
        }
        Ok(Self {
            version,
            lever: Lever::Alpha,
            env,
            tools: serde_json::from_str(tools)
                .map_err(|source| PromptError::Tools { version, source })?,
            grammar: Cow::Borrowed(grammar),
        })
    }

    /// The prompts for `lever`: α's of `version` (the paper's tools), or for another lever
    /// `prompts/levers-v2/` with its tools and grammar generated from the tools' ranges
    /// ([`crate::lever_tools`]; `version` does not apply to them).
    pub fn for_lever(version: PromptVersion, lever: Lever) -> Result<Self, PromptError> {
        if lever == Lever::Alpha {
            return Self::new(version);
        }
        let mut env = Environment::new();
        env.add_filter("fixed", fixed);
        for (name, src) in [
            ("system", include_str!("../../prompts/levers-v2/system.j2")),
            ("user", include_str!("../../prompts/levers-v2/user.j2")),
        ] {
            env.add_template(name, src)
                .map_err(|source| PromptError::Template { name, source })?;
        }
        Ok(Self {
            version,
            lever,
            env,
            tools: crate::lever_tools::tools_json(lever),
            grammar: Cow::Owned(crate::lever_tools::grammar(lever, 32)),
        })
    }

    /// The lever these prompts move.
    pub fn lever(&self) -> Lever {
        self.lever
    }

    /// The prompts' name, as logged and keyed in the prompt cache: `v1`, `v2` for α,
    /// `levers-v2/<lever>` for another lever.
    pub fn name(&self) -> String {
        match self.lever {
            Lever::Alpha => self.version.name().to_owned(),
            l => format!("{LEVERS_VERSION}/{l}"),
        }
    }

    /// The `v1` prompts: the paper's.
    pub fn v1() -> Result<Self, PromptError> {
        Self::new(PromptVersion::V1)
    }

    /// The `v2` prompts: the paper's content, fewer tokens per decision.
    pub fn v2() -> Result<Self, PromptError> {
        Self::new(PromptVersion::V2)
    }

    /// Which version this is.
    pub fn version(&self) -> PromptVersion {
        self.version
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
                lever => self.lever.as_str(),
                setting => setting_words(self.lever).0,
                what => setting_words(self.lever).1,
                decimals => crate::lever_tools::decimals(self.lever),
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
        // The lever's own value (α's prompts show only α): the controller's summaries carry
        // it; a target cost rate the learner does not have cannot be asked about.
        let current_value = match self.lever {
            Lever::Alpha => w.current_alpha,
            l => w.current(l).ok_or(PromptError::LeverUnknown {
                what: setting_words(l).0,
            })?,
        };
        self.render(
            "user",
            context! {
                window_number => w.window_id.saturating_add(1),
                scenarios => w.episodes,
                avg_duration_steps => w.avg_duration_steps,
                avg_gradient => w.avg_gradient,
                avg_danger_pct => w.avg_danger_pct,
                current_alpha => w.current_alpha,
                current_value,
                decimals => crate::lever_tools::decimals(self.lever),
                setting => setting_words(self.lever).0,
            },
        )
    }

    /// The beginning of every user prompt, the same whatever the window: the common beginning
    /// of two renders whose every value differs, cut after its last newline (a line boundary,
    /// so the cached and the per-window text are tokenized the way the whole would be). Empty
    /// for v1, whose user prompt starts with the window number; v2's static sentence for v2.
    /// The llama backend caches it with the system prompt.
    pub fn user_static_lead(&self) -> Result<String, PromptError> {
        let probe = |k: u32| WindowStats {
            window_id: u64::from(k),
            end_s: f64::from(k + 1),
            episodes: k + 1,
            avg_duration_steps: f64::from(k + 1),
            avg_gradient: 0.1 * f64::from(k + 1),
            avg_danger_pct: f64::from(k + 1),
            current_alpha: 0.1 * f64::from(k + 1),
            current_levers: crate::window::CurrentLevers {
                cost_target: Some(0.001 * f64::from(k + 1)),
                utilisation_weight: 0.5 * f64::from(k + 1),
                safety_weight: 0.1 * f64::from(k + 1),
            },
            limit_c: 60.0,
        };
        let (a, b) = (self.user(&probe(0))?, self.user(&probe(1))?);
        let common = a.bytes().zip(b.bytes()).take_while(|(x, y)| x == y).count();
        let cut = a[..common].rfind('\n').map_or(0, |i| i + 1);
        Ok(a[..cut].to_owned())
    }

    /// The tool definitions (OpenAI function-calling form).
    pub fn tools(&self) -> &serde_json::Value {
        &self.tools
    }

    /// The GBNF grammar of the answer (root rule `root`).
    pub fn grammar(&self) -> &str {
        &self.grammar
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

    fn window4() -> WindowStats {
        WindowStats::paper_window_4()
    }

    fn expected(v: PromptVersion, name: &str) -> String {
        let path = format!(
            "{}/../prompts/{v}/expected/{name}",
            env!("CARGO_MANIFEST_DIR")
        );
        std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"))
    }

    #[test]
    fn system_prompt_snapshot_matches_the_paper_sample() {
        for v in PromptVersion::ALL {
            let got = PromptSet::new(v).unwrap().system(60.0).unwrap();
            assert_eq!(
                got.trim_end(),
                expected(v, "system_60c.txt").trim_end(),
                "{v}"
            );
        }
    }

    #[test]
    fn user_prompt_snapshot_matches_the_paper_window_4() {
        for v in PromptVersion::ALL {
            let got = PromptSet::new(v).unwrap().user(&window4()).unwrap();
            assert_eq!(
                got.trim_end(),
                expected(v, "user_window4.txt").trim_end(),
                "{v}"
            );
        }
    }

    /// The levers' prompts, rendered for 60 °C and the paper's window 4, against the
    /// renderings read and committed with them (`prompts/levers-v2/expected/`).
    #[test]
    fn each_levers_prompts_match_their_snapshots_and_name_only_its_tools() {
        let snapshots = [
            (
                Lever::SafetyWeight,
                include_str!("../../prompts/levers-v2/expected/system_safety-weight_60c.txt"),
                include_str!("../../prompts/levers-v2/expected/user_safety-weight_window4.txt"),
            ),
            (
                Lever::UtilisationWeight,
                include_str!("../../prompts/levers-v2/expected/system_utilisation-weight_60c.txt"),
                include_str!(
                    "../../prompts/levers-v2/expected/user_utilisation-weight_window4.txt"
                ),
            ),
            (
                Lever::CostTarget,
                include_str!("../../prompts/levers-v2/expected/system_cost-target_60c.txt"),
                include_str!("../../prompts/levers-v2/expected/user_cost-target_window4.txt"),
            ),
        ];
        for (lever, system, user) in snapshots {
            let p = PromptSet::for_lever(PromptVersion::V2, lever).unwrap();
            assert_eq!(
                p.system(60.0).unwrap().trim_end(),
                system.trim_end(),
                "{lever}"
            );
            assert_eq!(
                p.user(&window4()).unwrap().trim_end(),
                user.trim_end(),
                "{lever}"
            );
            assert_eq!(p.name(), format!("levers-v2/{lever}"));
            // The lever's own value is shown, and a value the summaries lack is refused.
            let mut w = window4();
            w.current_levers = crate::window::CurrentLevers::UNKNOWN;
            let e = p.user(&w).unwrap_err().to_string();
            assert!(e.contains(setting_words(lever).0), "{lever}: {e}");
            let text = p.system(60.0).unwrap();
            for t in ipc_types::LeverTool::ALL {
                assert_eq!(text.contains(t.name()), t.lever() == lever, "{lever}: {t}");
            }
            // The static lead is cached with the system prompt, as v2's.
            assert!(p.user_static_lead().unwrap().starts_with("Optimize for"));
        }
        // α's prompts are the version's own.
        let a = PromptSet::for_lever(PromptVersion::V1, Lever::Alpha).unwrap();
        assert_eq!(
            (a.name(), a.grammar()),
            ("v1".to_owned(), PromptSet::v1().unwrap().grammar())
        );
    }

    #[test]
    fn v2_says_what_v1_says_in_another_order() {
        let (v1, v2) = (PromptSet::v1().unwrap(), PromptSet::v2().unwrap());
        let lines = |s: String| {
            let mut l: Vec<String> = s.lines().map(str::to_owned).collect();
            l.sort();
            l
        };
        assert_eq!(
            lines(v1.user(&window4()).unwrap()),
            lines(v2.user(&window4()).unwrap())
        );
        // The system prompt differs only in the line that gives the call's form.
        let (s1, s2) = (v1.system(60.0).unwrap(), v2.system(60.0).unwrap());
        let differ: Vec<(&str, &str)> =
            s1.lines().zip(s2.lines()).filter(|(a, b)| a != b).collect();
        assert_eq!(differ.len(), 1, "{differ:?}");
        assert!(
            differ[0].1.starts_with("Call a tool as one JSON line"),
            "{differ:?}"
        );
    }

    #[test]
    fn the_static_lead_of_the_user_prompt_is_its_window_independent_beginning() {
        assert_eq!(PromptSet::v1().unwrap().user_static_lead().unwrap(), "");
        let v2 = PromptSet::v2().unwrap();
        let lead = v2.user_static_lead().unwrap();
        assert!(lead.starts_with("Optimize for maximum CPU usage") && lead.ends_with('\n'));
        assert!(!lead.contains("Window"), "{lead:?}");
        assert!(v2.user(&window4()).unwrap().starts_with(&lead));
    }

    #[test]
    fn the_limit_and_danger_zone_follow_the_configured_limit() {
        for v in PromptVersion::ALL {
            let got = PromptSet::new(v).unwrap().system(57.0).unwrap();
            assert!(got.contains("THERMAL LIMIT: 57°C"), "{got}");
            assert!(got.contains("(≥56°C)"), "{got}");
        }
    }

    #[test]
    fn every_tool_is_defined_and_in_the_grammar() {
        for v in PromptVersion::ALL {
            tools_and_grammar_agree(&PromptSet::new(v).unwrap());
        }
    }

    fn tools_and_grammar_agree(p: &PromptSet) {
        let names: Vec<&str> = p
            .tools()
            .as_array()
            .unwrap()
            .iter()
            .map(|t| t["function"]["name"].as_str().unwrap())
            .collect();
        let want: Vec<&str> = ipc_types::LeverTool::ALPHA
            .iter()
            .map(|t| t.name())
            .collect();
        assert_eq!(names, want);
        for n in names {
            assert!(p.grammar().contains(&format!("\\\"{n}\\\"")), "{n}");
        }
        // The bounds in tools.json are the wire contract's.
        for (tool, def) in ipc_types::LeverTool::ALPHA
            .iter()
            .zip(p.tools().as_array().unwrap())
        {
            let a = &def["function"]["parameters"]["properties"]["alpha"];
            match tool.alpha_range() {
                Some((lo, hi)) if *tool != ipc_types::LeverTool::Reset => {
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
