//! Property tests of the launcher's config parser ([`Config::parse`], then
//! [`Config::validate`]): arbitrary text, the shipped files after random edits, and documents
//! of the config's own tables and keys with values of every TOML type. Parsing never panics and
//! refuses with a [`ConfigError`] that says where; what parses validates to `Ok` or a
//! `ConfigError`, and its children's command lines can be built. `make test` runs 256 cases per
//! property with a fixed seed, `make fuzz` the same properties with `PROPTEST_CASES` raised.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};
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

    /// Pieces of TOML syntax and of this config's values, inserted by the mutations.
    pub const TOKENS: &[&str] = &[
        "\n",
        "=",
        " = ",
        "[",
        "]",
        "[[",
        "]]",
        "{",
        "}",
        ",",
        ".",
        "\"",
        "'",
        "\"\"\"",
        "'''",
        "#",
        "\\",
        "\\u0000",
        "\\uD800",
        "nan",
        "inf",
        "-inf",
        "1e400",
        "-0",
        "0x",
        "_",
        "true",
        "1979-05-27T07:32:00Z",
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
        "4294967296",
        "18446744073709551616",
    ];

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

    /// A TOML basic string holding `s`.
    pub fn quoted(s: &str) -> String {
        let mut out = String::from("\"");
        for c in s.chars() {
            match c {
                '"' => out.push_str("\\\""),
                '\\' => out.push_str("\\\\"),
                c if c.is_control() => out.push_str(&format!("\\u{:04X}", c as u32)),
                c => out.push(c),
            }
        }
        out.push('"');
        out
    }

    /// One TOML value, as written: every type, the words this config takes, the numbers at
    /// the ends of its ranges, and malformed numbers.
    pub fn value() -> impl Strategy<Value = String> {
        let words = prop::sample::select(vec![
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
        ])
        .prop_map(quoted);
        let integer = prop_oneof![
            2 => any::<i64>().prop_map(|i| i.to_string()),
            6 => (-30i64..120).prop_map(|i| i.to_string()),
            1 => prop::sample::select(vec![
                "0x7f",
                "0o17",
                "0b101",
                "1_000",
                "+1",
                "-0",
                "9223372036854775808",
                "-9223372036854775809",
                "01",
            ])
            .prop_map(str::to_owned),
        ];
        let float = prop_oneof![
            2 => any::<f64>()
                .prop_filter("TOML writes nan and inf in lower case", |x| x.is_finite())
                .prop_map(|x| format!("{x:?}")),
            6 => (-100.0..1000.0f64).prop_map(|x| format!("{x:?}")),
            1 => prop::sample::select(vec![
                "nan", "+nan", "-nan", "inf", "+inf", "-inf", "1e400", "-1e400", "1e-400", "0.0",
                "-0.0", "3.", ".5", "1e", "6.02e+23", "1.7976931348623157e308",
            ])
            .prop_map(str::to_owned),
        ];
        let leaf = prop_oneof![
            6 => words,
            2 => any::<String>().prop_map(|s| quoted(&s)),
            1 => "'[ -&(-~]{0,12}'",
            4 => integer,
            4 => float,
            1 => any::<bool>().prop_map(|b| b.to_string()),
            1 => Just("1979-05-27T07:32:00Z".to_owned()),
        ];
        leaf.prop_recursive(3, 24, 6, |inner| {
            prop_oneof![
                prop::collection::vec(inner.clone(), 0..6)
                    .prop_map(|v| format!("[{}]", v.join(", "))),
                prop::collection::vec(("[a-z_]{1,8}", inner), 0..4).prop_map(|kv| {
                    let kv: Vec<String> =
                        kv.into_iter().map(|(k, v)| format!("{k} = {v}")).collect();
                    format!("{{{}}}", kv.join(", "))
                }),
            ]
        })
    }

    /// A document of the config's tables (each at most once, sometimes as an array of
    /// tables), their keys (sometimes an unknown one) and values of any type.
    pub fn document() -> impl Strategy<Value = String> {
        // A dotted key (in a table it names a subtable the schema does not have).
        let key = |keys: &'static [&'static str], top: bool| {
            prop_oneof![
                8 => prop::sample::select(keys.to_vec()).prop_map(str::to_owned),
                1 => "[a-z_]{1,12}",
                if top { 0 } else { 1 } => Just("controller.nice".to_owned()),
            ]
        };
        let tables: Vec<_> = TABLES
            .iter()
            .map(|&(name, keys)| {
                prop::option::weighted(
                    0.6,
                    (
                        prop_oneof![8 => Just(false), 1 => Just(true)],
                        prop::collection::btree_map(key(keys, name.is_empty()), value(), 0..5),
                    ),
                )
                .prop_map(move |t| (name, t))
            })
            .collect();
        tables.prop_map(|tables| {
            let mut out = String::new();
            for (name, table) in tables {
                let Some((array, pairs)) = table else {
                    continue;
                };
                if !name.is_empty() {
                    out.push_str(&if array {
                        format!("[[{name}]]\n")
                    } else {
                        format!("[{name}]\n")
                    });
                }
                for (k, v) in pairs {
                    out.push_str(&format!("{k} = {v}\n"));
                }
            }
            out
        })
    }

    /// A shipped file after edits.
    pub fn mutated_shipped() -> impl Strategy<Value = String> {
        prop_inputs::mutated_text(
            prop::sample::select(SHIPPED.to_vec()).prop_map(str::to_owned),
            TOKENS,
        )
    }

    /// Anything: arbitrary text, edited shipped files, documents, deep nesting.
    pub fn any_config() -> impl Strategy<Value = String> {
        prop_oneof![
            2 => prop_inputs::any_text(TOKENS),
            3 => mutated_shipped(),
            3 => document(),
            1 => (1usize..3000, prop::sample::select(vec![("[", "]"), ("{a=", "}")]))
                .prop_map(|(n, (open, close))| format!("x = {}\n", prop_inputs::deep(open, close, n))),
        ]
    }
}

/// A directory holding (empty) `rl-controller` and `llm-supervisor` files, for the binary
/// checks of `validate` to pass.
fn bin_dir() -> &'static Path {
    static DIR: OnceLock<tempfile::TempDir> = OnceLock::new();
    DIR.get_or_init(|| {
        let d = tempfile::tempdir().unwrap();
        for name in ["rl-controller", "llm-supervisor"] {
            std::fs::write(d.path().join(name), b"").unwrap();
        }
        d
    })
    .path()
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
                for bins in [bin_dir(), Path::new("/nonexistent")] {
                    let _: Result<(), ConfigError> = c.validate(available, bins);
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

    /// The config's own tables and keys with values of any type.
    #[test]
    fn any_document_of_the_schema_parses_or_is_a_placed_error(
        text in texts::document(),
        available in available(),
    ) {
        assert_typed(&text, &available)?;
    }
}
