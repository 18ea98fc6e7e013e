//! Property tests of the launcher's config parser ([`Config::parse`], then
//! [`Config::validate`]): arbitrary text, the shipped files after random edits, and documents
//! of the config's own tables and keys with values of every TOML type. Parsing never panics and
//! refuses with a [`ConfigError`] that says where; what parses validates to `Ok` or a
//! `ConfigError`, and its children's command lines can be built. `make test` runs 256 cases per
//! property with a fixed seed, `make fuzz` the same properties with `PROPTEST_CASES` raised.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::PathBuf;
use std::sync::OnceLock;

use launcher::config::{Config, ConfigError};
use launcher::restart::secs;
use proptest::prelude::*;

/// The generators of config texts.
mod texts {
    use super::*;

    /// The shipped example files.
    pub const SHIPPED: [&str; 2] = [
        include_str!("../config/sim.toml"),
        include_str!("../config/payload.toml"),
    ];

    /// Pieces of this config's values and tables, inserted by the mutations besides TOML's
    /// own ([`prop_inputs::toml::TOKENS`]).
    pub const TOKENS: &[&str] = &[
        "[controller]",
        "[supervisor]",
        "[restart]",
        "[failsafe]",
        "[shutdown]",
        "controller.",
        "nice",
        "cpus",
        "speed",
        "latency",
        "\"fixed:",
        "\"scale:",
        "\"max\"",
        "\"sysfs\"",
        "\"mock\"",
    ];

    /// Both lists of tokens.
    pub fn tokens() -> &'static [&'static str] {
        static ALL: OnceLock<Vec<&'static str>> = OnceLock::new();
        ALL.get_or_init(|| [prop_inputs::toml::TOKENS, TOKENS].concat())
    }

    /// The tables of the file and their keys ("" is the top level).
    pub const TABLES: &[(&str, &[&str])] = &[
        ("", &["prefix", "log_dir", "bin_dir"]),
        (
            "controller",
            &[
                "plant",
                "scenario",
                "mode",
                "speed",
                "seed",
                "checkpoint_dir",
                "config",
                "latency",
                "extra_args",
                "cpus",
                "nice",
                "fifo_priority",
                "env",
                "heartbeat_timeout_s",
                "startup_timeout_s",
            ],
        ),
        (
            "supervisor",
            &[
                "enabled",
                "backend",
                "model",
                "window_min",
                "extra_args",
                "cpus",
                "nice",
                "fifo_priority",
                "env",
                "heartbeat_timeout_s",
                "startup_timeout_s",
            ],
        ),
        (
            "restart",
            &[
                "initial_delay_s",
                "multiplier",
                "max_delay_s",
                "intensity",
                "period_s",
                "slow_delay_s",
                "stable_after_s",
                "model_unavailable_delay_s",
            ],
        ),
        ("failsafe", &["sysfs_root", "managed_cpus"]),
        ("shutdown", &["grace_s"]),
    ];

    /// The words this config takes, and near misses.
    pub const WORDS: &[&str] = &[
        "sim",
        "sysfs",
        "iss",
        "ground",
        "auto",
        "supervised",
        "llama",
        "rules",
        "mock",
        "max",
        "1",
        "60",
        "0",
        "-1",
        "nan",
        "inf",
        "1e400",
        "1e-400",
        "real",
        "paper",
        "fixed:1.5",
        "fixed:-1",
        "fixed:nan",
        "fixed:",
        "scale:2",
        "scale:1e309",
        "astrea",
        "",
        "a/b",
        "..",
        "/",
        "astrea/../x",
    ];

    /// A document of the config's tables and keys.
    pub fn document() -> impl Strategy<Value = String> {
        prop_inputs::toml::document(TABLES, WORDS)
    }

    /// A shipped file with some of its values (commented out or not) replaced.
    pub fn shipped_with_other_values() -> impl Strategy<Value = String> {
        prop_oneof![
            prop_inputs::toml::with_values_replaced(SHIPPED[0], WORDS),
            prop_inputs::toml::with_values_replaced(SHIPPED[1], WORDS),
        ]
    }

    /// A shipped file after edits.
    pub fn mutated_shipped() -> impl Strategy<Value = String> {
        prop_inputs::mutated_text(
            prop::sample::select(SHIPPED.to_vec()).prop_map(str::to_owned),
            tokens(),
        )
    }

    /// Anything: arbitrary text, edited shipped files, documents, deep nesting.
    pub fn any_config() -> impl Strategy<Value = String> {
        prop_oneof![
            2 => prop_inputs::any_text(tokens()),
            3 => mutated_shipped(),
            3 => document(),
            3 => shipped_with_other_values(),
            1 => (1usize..3000, prop::sample::select(vec![("[", "]"), ("{a=", "}")]))
                .prop_map(|(n, (open, close))| format!("x = {}\n", prop_inputs::deep(open, close, n))),
        ]
    }
}

/// A directory of this thread's holding (empty) `rl-controller` and `llm-supervisor` files,
/// for the binary checks of `validate` to pass (removed when the thread ends).
fn bin_dir() -> PathBuf {
    thread_local! {
        static DIR: tempfile::TempDir = {
            let d = tempfile::tempdir().unwrap();
            for name in ["rl-controller", "llm-supervisor"] {
                std::fs::write(d.path().join(name), b"").unwrap();
            }
            d
        };
    }
    DIR.with(|d| d.path().to_path_buf())
}

/// Parsing `text` gives a config or a typed error that places itself; a config validates to
/// `Ok` or a typed error, and the children's command lines and delays can be built from it.
fn assert_typed(text: &str, available: &[usize]) -> Result<(), TestCaseError> {
    let path = PathBuf::from("fuzz.toml");
    let parsed = Config::parse(text, &path);
    prop_assert_eq!(
        format!("{parsed:?}"),
        format!("{:?}", Config::parse(text, &path))
    );
    let lines = text.split('\n').count();
    match parsed {
        Err(ConfigError::Parse { path: p, message }) => {
            prop_assert_eq!(p, path);
            prop_assert!(!message.is_empty());
        }
        Err(
            ConfigError::BadKey {
                path: p,
                key,
                line,
                column,
                ..
            }
            | ConfigError::BadValue {
                path: p,
                key,
                line,
                column,
                ..
            },
        ) => {
            prop_assert_eq!(p, path);
            prop_assert!(!key.is_empty());
            prop_assert!(line >= 1 && line <= lines && column >= 1, "{line}:{column}");
        }
        Err(other) => prop_assert!(false, "parsing gave a non-parse error: {other:?}"),
        Ok(cfg) => {
            // Also with a model file that exists, for the checks after it to be reached.
            let mut with_model = cfg.clone();
            with_model.supervisor.model = bin_dir().join("rl-controller");
            for c in [&cfg, &with_model] {
                for bins in [bin_dir(), PathBuf::from("/nonexistent")] {
                    let _: Result<(), ConfigError> = c.validate(available, &bins);
                }
            }
            let _ = (cfg.controller.args(), cfg.supervisor.args());
            let _ = (cfg.controller.placement(), cfg.supervisor.placement());
            let _ = [
                secs(cfg.shutdown.grace_s),
                secs(cfg.restart.max_delay_s),
                secs(cfg.controller.heartbeat_timeout_s),
            ];
        }
    }
    Ok(())
}

fn available() -> impl Strategy<Value = Vec<usize>> {
    prop_oneof![
        Just((0..16).collect::<Vec<_>>()),
        prop::collection::vec(0usize..20, 0..4)
    ]
}

proptest! {
    #![proptest_config(prop_inputs::config(0xA57_0004))]

    /// Any text at all.
    #[test]
    fn any_text_parses_or_is_a_placed_error(
        text in texts::any_config(),
        available in available(),
    ) {
        assert_typed(&text, &available)?;
    }

    /// The shipped files after random edits.
    #[test]
    fn an_edited_shipped_file_parses_or_is_a_placed_error(
        text in texts::mutated_shipped(),
        available in available(),
    ) {
        assert_typed(&text, &available)?;
    }

    /// A shipped file with other values in its keys.
    #[test]
    fn a_shipped_file_with_other_values_parses_or_is_a_placed_error(
        text in texts::shipped_with_other_values(),
        available in available(),
    ) {
        assert_typed(&text, &available)?;
    }

    /// The config's own tables and keys with values of any type.
    #[test]
    fn any_document_of_the_schema_parses_or_is_a_placed_error(
        text in texts::document(),
        available in available(),
    ) {
        assert_typed(&text, &available)?;
    }
}
