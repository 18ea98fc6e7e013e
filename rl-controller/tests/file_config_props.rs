//! Property tests of the controller's config file ([`FileConfig`] through `toml::from_str`,
//! then [`SacConfig::validate`], as `FileConfig::load` does): arbitrary text, the shipped
//! `config/controller.toml` after random edits, and documents of the file's own tables and keys
//! with values of every TOML type or near the shipped ones. Parsing never panics and refuses
//! with toml's error; what parses validates to `Ok` or a [`SacConfigError`] naming a field, and
//! what validates holds every range the check promises. `make test` runs 256 cases per property with a fixed seed,
//! `make fuzz` the same properties with `PROPTEST_CASES` raised.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::sync::OnceLock;

use prop_inputs::Reached;
use proptest::prelude::*;
use rl_controller::control::FileConfig;
use rl_controller::sac::SacConfig;
use rl_controller::sac::config::SacConfigError;

/// The generators of config texts.
mod texts {
    use super::*;

    /// The shipped example file.
    pub const SHIPPED: &str = include_str!("../config/controller.toml");

    /// The tables of the file and their keys ("" is the top level).
    pub const TABLES: &[(&str, &[&str])] = &[
        ("", &["plant_config"]),
        (
            "sac",
            &[
                "learning_rate",
                "buffer_size",
                "learning_starts",
                "batch_size",
                "tau",
                "gamma",
                "train_freq",
                "gradient_steps",
                "hidden",
                "initial_alpha",
                "target_entropy",
                "log_std_min",
                "log_std_max",
                "alpha_min",
                "alpha_max",
                "reset_alpha",
                "threads",
            ],
        ),
        (
            "reward",
            &[
                "survival",
                "utilisation_weight",
                "safety_weight",
                "safety_band_c",
                "violation_penalty",
            ],
        ),
        ("action", &["offline_below"]),
        (
            "control",
            &[
                "checkpoint_every_steps",
                "alpha_wait_max_s",
                "supervisor_stale_s",
                "wake_early_ms",
            ],
        ),
        (
            "sysfs",
            &[
                "root",
                "managed_cpus",
                "thermal_zones",
                "opp_khz",
                "limit_c",
                "control_period_s",
            ],
        ),
    ];

    /// Strings this file takes (paths), and others.
    pub const WORDS: &[&str] = &["/", "my-plant.toml", "", "nan", "1", "auto", "../x"];

    /// Pieces of this file's tables and keys, inserted by the mutations besides TOML's own.
    pub fn tokens() -> &'static [&'static str] {
        static ALL: OnceLock<Vec<&'static str>> = OnceLock::new();
        ALL.get_or_init(|| {
            let own = [
                "[sac]",
                "[reward]",
                "[action]",
                "[control]",
                "[sysfs]",
                "hidden = ",
                "[0]",
                "[]",
                "1e-300",
                "1e300",
            ];
            [prop_inputs::toml::TOKENS, &own].concat()
        })
    }

    /// A document of the file's tables and keys.
    pub fn document() -> impl Strategy<Value = String> {
        prop_inputs::toml::document(TABLES, WORDS)
    }

    /// A [`document`], and one case in three a document of the keys the shipped file sets
    /// ([`shipped_keys_near`]).
    pub fn document_or_near() -> impl Strategy<Value = String> {
        prop_oneof![2 => document(), 1 => shipped_keys_near()]
    }

    /// The keys the shipped file sets (its tables' keys, in order) and their values.
    fn shipped_keys() -> &'static [(String, String, toml::Value)] {
        static KEYS: OnceLock<Vec<(String, String, toml::Value)>> = OnceLock::new();
        KEYS.get_or_init(|| {
            let file: toml::Table = SHIPPED.parse().unwrap();
            let tables = file.into_iter().filter_map(|(name, t)| match t {
                toml::Value::Table(t) => Some((name, t)),
                _ => None,
            });
            tables
                .flat_map(|(name, t)| t.into_iter().map(move |(k, v)| (name.clone(), k, v)))
                .collect()
        })
    }

    /// `v`, or a number of its type between 0 and twice it (inside its range or past it).
    fn near(v: &toml::Value) -> BoxedStrategy<String> {
        let other = match *v {
            toml::Value::Integer(i) => (0..=2 * i.max(1)).prop_map(|i| i.to_string()).boxed(),
            toml::Value::Float(x) => (0.0..=2.0f64)
                .prop_map(move |k| format!("{:?}", x * k))
                .boxed(),
            _ => Just(v.to_string()).boxed(),
        };
        prop_oneof![2 => Just(v.to_string()), 1 => other].boxed()
    }

    /// A document of the keys the shipped file sets, each kept in nine cases of ten with its
    /// value or one [`near`] it, and in three documents of ten one key with a value of any
    /// type.
    pub fn shipped_keys_near() -> impl Strategy<Value = String> {
        let keys = shipped_keys();
        let values: Vec<_> = keys
            .iter()
            .map(|(_, _, v)| prop::option::weighted(0.9, near(v)))
            .collect();
        let odd = (
            any::<prop::sample::Index>(),
            prop_inputs::toml::value(WORDS),
        );
        let odd = prop::option::weighted(0.3, odd);
        (values, odd).prop_map(move |(mut values, odd)| {
            if let Some((at, v)) = odd {
                values[at.index(keys.len())] = Some(v);
            }
            let mut out = String::new();
            let mut table = "";
            for ((name, key, _), v) in keys.iter().zip(values) {
                let Some(v) = v else { continue };
                if name != table {
                    table = name;
                    out.push_str(&format!("[{name}]\n"));
                }
                out.push_str(&format!("{key} = {v}\n"));
            }
            out
        })
    }

    /// The shipped file with some of its values (commented out or not) replaced.
    pub fn shipped_with_other_values() -> impl Strategy<Value = String> {
        prop_inputs::toml::with_values_replaced(SHIPPED, WORDS)
    }

    /// The shipped file after edits.
    pub fn mutated_shipped() -> impl Strategy<Value = String> {
        prop_inputs::mutated_text(Just(SHIPPED.to_owned()), tokens())
    }

    /// Anything: arbitrary text, the edited shipped file, documents, deep nesting.
    pub fn any_config() -> impl Strategy<Value = String> {
        prop_oneof![
            2 => prop_inputs::any_text(tokens()),
            3 => mutated_shipped(),
            3 => document_or_near(),
            3 => shipped_with_other_values(),
            1 => (1usize..3000, prop::sample::select(vec![("[", "]"), ("{a=", "}")]))
                .prop_map(|(n, (open, close))| {
                    format!("[sac]\nhidden = {}\n", prop_inputs::deep(open, close, n))
                }),
        ]
    }
}

/// What `validate` promises of a configuration it passes.
fn assert_valid_is_in_range(c: &SacConfig) -> Result<(), TestCaseError> {
    let finite = [
        c.learning_rate,
        c.tau,
        c.gamma,
        c.initial_alpha,
        c.log_std_min,
        c.log_std_max,
        c.alpha_min,
        c.alpha_max,
        c.reset_alpha,
    ];
    prop_assert!(finite.iter().all(|x| x.is_finite()), "{c:?}");
    prop_assert!(c.target_entropy.is_none_or(f64::is_finite), "{c:?}");
    prop_assert!(c.learning_rate > 0.0 && c.initial_alpha > 0.0);
    prop_assert!(c.batch_size >= 1 && c.batch_size <= c.buffer_size);
    prop_assert!((0.0..=1.0).contains(&c.tau) && (0.0..=1.0).contains(&c.gamma));
    prop_assert!(c.train_freq >= 1 && !c.hidden.contains(&0));
    prop_assert!(
        !c.hidden.is_empty()
            && c.hidden.len() <= rl_controller::sac::config::MAX_HIDDEN_LAYERS
            && c.hidden
                .iter()
                .all(|w| *w <= rl_controller::sac::config::MAX_HIDDEN_WIDTH),
        "{:?}",
        c.hidden
    );
    prop_assert!(c.gradient_steps <= rl_controller::sac::config::MAX_GRADIENT_STEPS);
    prop_assert!(0.0 < c.alpha_min && c.alpha_min < c.alpha_max);
    prop_assert!(c.alpha_min <= c.reset_alpha && c.reset_alpha <= c.alpha_max);
    prop_assert!(c.log_std_min < c.log_std_max, "{c:?}");
    // libtorch takes the thread count as a C int.
    prop_assert!(
        i32::try_from(c.threads).is_ok_and(|t| t >= 1),
        "threads {}",
        c.threads
    );
    Ok(())
}

/// Parsing `text` gives a config or toml's error; a config validates to `Ok` (and then holds
/// its ranges) or an error naming a field. Accepted is a config that validates.
fn assert_typed(text: &str) -> Result<Reached, TestCaseError> {
    let parsed = toml::from_str::<FileConfig>(text);
    let again = toml::from_str::<FileConfig>(text);
    prop_assert_eq!(format!("{parsed:?}"), format!("{again:?}"));
    let cfg = match parsed {
        Err(e) => {
            prop_assert!(!e.to_string().is_empty());
            return Ok(Reached::Refused);
        }
        Ok(cfg) => cfg,
    };
    // Every reward weight that parsed is finite (checked where it is deserialised).
    let r = &cfg.reward;
    let weights = [
        r.survival,
        r.utilisation_weight,
        r.safety_weight,
        r.safety_band_c,
        r.violation_penalty,
    ];
    prop_assert!(
        weights.iter().all(|x| x.is_finite()) && r.safety_band_c >= 0.0,
        "{r:?}"
    );
    match cfg.sac.validate() {
        Ok(()) => {
            assert_valid_is_in_range(&cfg.sac)?;
            Ok(Reached::Accepted)
        }
        Err(SacConfigError { field, reason }) => {
            prop_assert!(!field.is_empty() && !reason.is_empty());
            Ok(Reached::Refused)
        }
    }
}

/// Runs [`assert_typed`] over `texts`, each branch (validates; is refused) reached by
/// `min_share` of the cases at least: about half of the share validating at the seeds tried.
fn validates_or_is_a_typed_error(texts: impl Strategy<Value = String>, min_share: f64) {
    prop_inputs::run_reaching(0xA57_0005, &texts, min_share, |text| assert_typed(&text));
}

/// Any text at all (about 16% validate).
#[test]
fn any_text_parses_and_validates_or_is_a_typed_error() {
    validates_or_is_a_typed_error(texts::any_config(), 0.07);
}

/// The shipped file after random edits (about 38% validate).
#[test]
fn an_edited_shipped_file_parses_and_validates_or_is_a_typed_error() {
    validates_or_is_a_typed_error(texts::mutated_shipped(), 0.15);
}

/// The shipped file with other values in its keys (about 12% validate).
#[test]
fn the_shipped_file_with_other_values_parses_and_validates_or_is_a_typed_error() {
    validates_or_is_a_typed_error(texts::shipped_with_other_values(), 0.06);
}

/// The file's own tables and keys with values of any type, or near the shipped ones (about 18%
/// validate; of [`texts::document`] alone, a few percent).
#[test]
fn any_document_of_the_schema_parses_and_validates_or_is_a_typed_error() {
    validates_or_is_a_typed_error(texts::document_or_near(), 0.045);
}

fn sac_error(text: &str) -> Option<&'static str> {
    let cfg: FileConfig = toml::from_str(text).unwrap();
    cfg.sac.validate().err().map(|e| e.field)
}

/// A regression found by `an_edited_shipped_file_parses_and_validates_or_is_a_typed_error`:
/// `threads = 42949672961` passed (only 0 was refused) and reached libtorch cast to a C int,
/// as 1; 2147483648 would have reached it negative.
#[test]
fn a_thread_count_past_libtorchs_int_is_refused() {
    for n in ["2147483648", "42949672961", "18446744073709551615"] {
        if let Ok(cfg) = toml::from_str::<FileConfig>(&format!("[sac]\nthreads = {n}\n")) {
            assert_eq!(cfg.sac.validate().unwrap_err().field, "threads", "{n}");
        }
    }
    assert_eq!(sac_error("[sac]\nthreads = 2147483647\n"), None);
}

/// A regression found by
/// `the_shipped_file_with_other_values_parses_and_validates_or_is_a_typed_error`:
/// `log_std_min = nan` (or `log_std_max = nan`) passed the check `min >= max`, which is false
/// for NaN, and would have clamped every log standard deviation of the actor to NaN.
#[test]
fn nan_log_std_bounds_are_refused() {
    for text in [
        "[sac]\nlog_std_min = nan\n",
        "[sac]\nlog_std_max = nan\n",
        "[sac]\nlog_std_min = -inf\n",
        "[sac]\nlog_std_max = inf\n",
    ] {
        assert_eq!(sac_error(text), Some("log_std_min"), "{text}");
    }
}

/// The same hole next to it (what validates must be finite, as `assert_valid_is_in_range`
/// checks): `target_entropy` was not checked at all, so `nan` or `inf` reached the α loss.
#[test]
fn a_non_finite_target_entropy_is_refused() {
    for v in ["nan", "inf", "-inf"] {
        let text = format!("[sac]\ntarget_entropy = {v}\n");
        assert_eq!(sac_error(&text), Some("target_entropy"), "{v}");
    }
    assert_eq!(sac_error("[sac]\ntarget_entropy = -15.0\n"), None);
}
