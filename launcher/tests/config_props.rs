//! Property tests of the launcher's config parser ([`Config::parse`], then
//! [`Config::validate`]): arbitrary text, the shipped files after random edits, and documents
//! of the config's own tables and keys with values of every TOML type or the shipped files'.
//! Parsing never panics and refuses with a [`ConfigError`] that says where; what parses
//! validates to `Ok` or a `ConfigError`, and its children's command lines can be built. `make
//! test` runs 256 cases per property with a fixed seed, `make fuzz` the same properties with
//! `PROPTEST_CASES` raised; each property fails when too few of its cases parse or are refused.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::PathBuf;
use std::sync::OnceLock;

use launcher::config::{Config, ConfigError};
use launcher::restart::secs;
use prop_inputs::Reached;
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

    /// A shipped file with some of its values (commented out or not) replaced, and one case
    /// in five a file of the shipped keys with the values of either ([`shipped_keys_mixed`]):
    /// of the replaced values alone few are of their key's type, 2% to 4% of these parse.
    pub fn shipped_with_other_values() -> impl Strategy<Value = String> {
        static SIM: OnceLock<String> = OnceLock::new();
        let sim = SIM.get_or_init(|| keys_uncommentable(SHIPPED[0]));
        prop_oneof![
            2 => prop_inputs::toml::with_values_replaced(sim, WORDS),
            2 => prop_inputs::toml::with_values_replaced(SHIPPED[1], WORDS),
            1 => shipped_keys_mixed(),
        ]
    }

    /// `text` with a second `#` in front of each comment that `with_values_replaced` would
    /// take for a commented-out key and put back in, but is prose (sim.toml's `# (openai: …
    /// extra_args = [`): else every file with its keys put back in is malformed.
    fn keys_uncommentable(text: &str) -> String {
        let prose = |line: &str| {
            let key = line
                .strip_prefix("# ")
                .and_then(|rest| rest.split_once(" = "));
            key.is_some_and(|(k, _)| !k.chars().all(|c| c.is_ascii_alphanumeric() || c == '_'))
        };
        let lines: Vec<String> = text
            .lines()
            .map(|line| {
                if prose(line) {
                    format!("#{line}")
                } else {
                    line.to_owned()
                }
            })
            .collect();
        lines.join("\n") + "\n"
    }

    /// The keys the shipped files set (table, `None` at the top level; key) and the values
    /// they give them (one per file that sets it).
    fn shipped_keys() -> &'static [(Option<String>, String, Vec<toml::Value>)] {
        type Keys = Vec<(Option<String>, String, Vec<toml::Value>)>;
        static KEYS: OnceLock<Keys> = OnceLock::new();
        KEYS.get_or_init(|| {
            let mut keys = std::collections::BTreeMap::<_, Vec<toml::Value>>::new();
            for text in SHIPPED {
                for (name, v) in text.parse::<toml::Table>().unwrap() {
                    match v {
                        toml::Value::Table(t) => t.into_iter().for_each(|(k, v)| {
                            keys.entry((Some(name.clone()), k)).or_default().push(v);
                        }),
                        v => keys.entry((None, name)).or_default().push(v),
                    }
                }
            }
            keys.into_iter().map(|((t, k), v)| (t, k, v)).collect()
        })
    }

    /// A document of the keys the shipped files set, each in three cases of four, with the
    /// value one file or the other gives it (another plant, log directory, priority, window,
    /// delays), as `toml` writes it: nearly all of them parse.
    pub fn shipped_keys_mixed() -> impl Strategy<Value = String> {
        let keys = shipped_keys();
        let picks: Vec<_> = keys
            .iter()
            .map(|(_, _, values)| {
                prop::option::weighted(0.75, prop::sample::select(values.clone()))
            })
            .collect();
        picks.prop_map(move |picks| {
            let mut doc = toml::Table::new();
            for ((table, key, _), v) in keys.iter().zip(picks) {
                let Some(v) = v else { continue };
                let Some(name) = table else {
                    doc.insert(key.clone(), v);
                    continue;
                };
                let t = doc.entry(name).or_insert_with(|| toml::Table::new().into());
                t.as_table_mut().unwrap().insert(key.clone(), v);
            }
            toml::to_string(&doc).unwrap()
        })
    }

    /// A [`document`], and one case in four a document of the shipped keys
    /// ([`shipped_keys_mixed`]): of [`document`]'s alone 2% parse.
    pub fn document_or_shipped() -> impl Strategy<Value = String> {
        prop_oneof![3 => document(), 1 => shipped_keys_mixed()]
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
            3 => document_or_shipped(),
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
fn assert_typed(text: &str, available: &[usize]) -> Result<Reached, TestCaseError> {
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
            Ok(Reached::Refused)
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
            Ok(Reached::Refused)
        }
        Err(other) => Err(TestCaseError::fail(format!(
            "parsing gave a non-parse error: {other:?}"
        ))),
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
            Ok(Reached::Accepted)
        }
    }
}

/// The seed of this file's properties (unless `PROPTEST_RNG_SEED` is set).
const SEED: u64 = 0xA57_0004;

fn available() -> impl Strategy<Value = Vec<usize>> {
    prop_oneof![
        Just((0..16).collect::<Vec<_>>()),
        prop::collection::vec(0usize..20, 0..4)
    ]
}

/// Runs [`assert_typed`] over `texts` (and CPU sets), each branch (parses; is refused)
/// reached by `min_share` of the cases at least: about half of the share parsing at the seeds
/// tried.
fn parses_or_is_a_placed_error(texts: impl Strategy<Value = String>, min_share: f64) {
    let cases = (texts, available());
    prop_inputs::run_reaching(SEED, &cases, min_share, |(text, available)| {
        assert_typed(&text, &available)
    });
}

/// Any text at all (19% to 22% parse; 2% to 9% before [`texts::shipped_keys_mixed`]).
#[test]
fn any_text_parses_or_is_a_placed_error() {
    parses_or_is_a_placed_error(texts::any_config(), 0.1);
}

/// The shipped files after random edits (27% to 28% parse).
#[test]
fn an_edited_shipped_file_parses_or_is_a_placed_error() {
    parses_or_is_a_placed_error(texts::mutated_shipped(), 0.13);
}

/// A shipped file with other values in its keys (21% to 23% parse).
#[test]
fn a_shipped_file_with_other_values_parses_or_is_a_placed_error() {
    parses_or_is_a_placed_error(texts::shipped_with_other_values(), 0.1);
}

/// The config's own tables and keys with values of any type, or the shipped ones (22% to 28%
/// parse).
#[test]
fn any_document_of_the_schema_parses_or_is_a_placed_error() {
    parses_or_is_a_placed_error(texts::document_or_shipped(), 0.1);
}
