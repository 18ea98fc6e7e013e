//! The values the children take on their command lines and the parents write in their
//! configs and run keys, each defined once: the words (`plant`, `scenario`, `mode`, `backend`,
//! each a [`Choice`] made with `choice!`, parsed the same way by clap, serde and `FromStr`) and
//! the two that take a number or a form ([`Speed`], [`AlphaSemantics`]).

use std::fmt;
use std::marker::PhantomData;
use std::str::FromStr;

use serde::de::{self, Deserializer, Visitor};
use serde::{Deserialize, Serialize, Serializer};

/// How the value checks of this module start their messages, so that an error reads on from
/// the value (`controller.mode = "supervized" is not one of: auto, supervised`).
pub const IS_NOT_ONE_OF: &str = "is not one of: ";

/// A setting that is one of a fixed set of words; the same words in a file and on a command
/// line.
pub trait Choice: Copy + 'static {
    /// Every value, in the order messages list them.
    const ALL: &'static [Self];
    /// The word in the file and on the command line.
    fn word(self) -> &'static str;
}

/// `"a, b, c"`: the allowed words of `T`.
pub fn words<T: Choice>() -> String {
    T::ALL
        .iter()
        .map(|c| c.word())
        .collect::<Vec<_>>()
        .join(", ")
}

/// The value of `T` whose word is `s`, or the message that lists the allowed words.
pub fn choice_from_str<T: Choice>(s: &str) -> Result<T, String> {
    T::ALL
        .iter()
        .copied()
        .find(|c| c.word() == s)
        .ok_or_else(|| format!("{IS_NOT_ONE_OF}{}", words::<T>()))
}

/// Deserializes a [`Choice`] from its word; anything else is refused with the allowed words.
pub struct ChoiceVisitor<T>(PhantomData<T>);

impl<T> ChoiceVisitor<T> {
    /// The visitor of `T`.
    pub fn new() -> Self {
        Self(PhantomData)
    }
}

impl<T> Default for ChoiceVisitor<T> {
    fn default() -> Self {
        Self::new()
    }
}

impl<T: Choice> Visitor<'_> for ChoiceVisitor<T> {
    type Value = T;

    fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "one of: {}", words::<T>())
    }

    fn visit_str<E: de::Error>(self, v: &str) -> Result<T, E> {
        choice_from_str(v).map_err(E::custom)
    }
}

/// Defines a [`Choice`] enum with its words: `as_str` and `Display` give the word; `FromStr`,
/// `Deserialize` and clap's `ValueEnum` take exactly those words; `Serialize` writes the word.
macro_rules! choice {
    (
        $(#[$meta:meta])*
        pub enum $name:ident {
            $( $(#[$vmeta:meta])* $variant:ident => $word:literal, )+
        }
    ) => {
        $(#[$meta])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
        pub enum $name {
            $( $(#[$vmeta])* $variant, )+
        }

        impl $name {
            /// The word in a file and on a command line.
            pub fn as_str(self) -> &'static str {
                match self {
                    $( Self::$variant => $word, )+
                }
            }

            /// The same word (the name reports print).
            pub fn name(self) -> &'static str {
                self.as_str()
            }
        }

        impl Choice for $name {
            const ALL: &'static [Self] = &[$( Self::$variant, )+];
            fn word(self) -> &'static str {
                self.as_str()
            }
        }

        impl fmt::Display for $name {
            fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str(self.as_str())
            }
        }

        impl FromStr for $name {
            type Err = String;
            fn from_str(s: &str) -> Result<Self, String> {
                choice_from_str(s)
            }
        }

        impl<'de> Deserialize<'de> for $name {
            fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
                d.deserialize_str(ChoiceVisitor::<Self>::new())
            }
        }

        impl Serialize for $name {
            fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
                s.serialize_str(self.as_str())
            }
        }

        impl clap::ValueEnum for $name {
            fn value_variants<'a>() -> &'a [Self] {
                <Self as Choice>::ALL
            }
            fn to_possible_value(&self) -> Option<clap::builder::PossibleValue> {
                Some(clap::builder::PossibleValue::new(self.as_str()))
            }
        }
    };
}

choice! {
    /// The controller's `--plant`: what it controls.
    pub enum PlantKind {
        /// The RC simulator.
        Sim => "sim",
        /// This Linux machine through sysfs (the fail-safe applies on the controller's death).
        Sysfs => "sysfs",
    }
}

choice! {
    /// The controller's `--scenario`: the simulated environment (the paper's two).
    pub enum Scenario {
        /// ISS external payload: no fan, passive heat pipe to a base plate following the orbit,
        /// 57 °C.
        Iss => "iss",
        /// Ground lab: fan-cooled mini-rack, ambient regulated 10 h a day, drifting at night,
        /// 60 °C.
        Ground => "ground",
    }
}

choice! {
    /// The controller's `--mode`: how α is governed.
    pub enum Mode {
        /// Automatic entropy tuning on log α for the whole run (the paper's RL-only baseline).
        Auto => "auto",
        /// Starts as `auto`; each validated supervisor decision is applied.
        Supervised => "supervised",
    }
}

choice! {
    /// The controller's `--kernels`: which numerical kernels the learner computes with.
    pub enum Kernels {
        /// One choice for every x86-64 CPU with AVX2 and FMA (the `gemm` crate's products,
        /// libtorch held to its AVX2 kernels), so that a seed gives one run on all of them.
        Portable => "portable",
        /// The fastest for this CPU (AVX-512 loops where it has AVX-512, MKL's products on an
        /// Intel CPU with AVX-512): reproducible on this CPU only.
        Native => "native",
    }
}

choice! {
    /// The controller's `--learner` (and `[procedure] learner`): what learns the core settings.
    /// Each keeps SAC's entropy coefficient α, tuned automatically, and takes the supervisor's
    /// α unchanged (docs/learner.md, "Learner options").
    pub enum Learner {
        /// Plain SAC: the policy's action is the setting (the paper's baseline, the default).
        Sac => "sac",
        /// SAC on reward − λ·cost, λ ≥ 0 learned by dual ascent towards a target cost rate.
        SacLagrangian => "sac-lagrangian",
        /// The Linux `power_allocator`-style PID's setting plus a bounded residual SAC learns.
        ResidualPid => "residual-pid",
    }
}

impl Default for Learner {
    /// Plain SAC.
    fn default() -> Self {
        Self::Sac
    }
}

impl Learner {
    /// Whether this is plain SAC (the default, which configs and argv leave out).
    pub fn is_sac(&self) -> bool {
        *self == Self::Sac
    }
}

choice! {
    /// The supervisor's `--backend`.
    pub enum Backend {
        /// A local GGUF model through llama.cpp.
        Llama => "llama",
        /// The system prompt's rules as code.
        Rules => "rules",
        /// Scripted decisions (tests, fault injection).
        Mock => "mock",
        /// A uniformly random tool and α: the content-free control.
        Random => "random",
        /// Any OpenAI-compatible chat-completions server (`--url`, `--model NAME`), the answer
        /// forced by a JSON schema.
        Openai => "openai",
    }
}

/// The controller's `--speed`: `max`, or simulated seconds per wall second (a finite number
/// > 0). In a file, a string or a number.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Speed {
    /// As fast as the learner allows.
    Max,
    /// This many simulated seconds per wall second (1 = real time).
    Factor(f64),
}

/// What a speed may be, after [`IS_NOT_ONE_OF`].
pub const SPEEDS: &str = "max, a number > 0 (simulated seconds per wall second)";

impl Speed {
    /// Real time, the default.
    pub const REAL_TIME: Speed = Speed::Factor(1.0);

    /// The factor, `None` for `max`.
    pub fn factor(self) -> Option<f64> {
        match self {
            Self::Max => None,
            Self::Factor(x) => Some(x),
        }
    }

    fn from_factor(x: f64) -> Result<Self, String> {
        if x.is_finite() && x > 0.0 {
            Ok(Self::Factor(x))
        } else {
            Err(format!("{IS_NOT_ONE_OF}{SPEEDS}"))
        }
    }
}

impl Default for Speed {
    fn default() -> Self {
        Self::REAL_TIME
    }
}

impl FromStr for Speed {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        if s == "max" {
            return Ok(Self::Max);
        }
        s.parse::<f64>()
            .map_err(|_| format!("{IS_NOT_ONE_OF}{SPEEDS}"))
            .and_then(Self::from_factor)
    }
}

impl fmt::Display for Speed {
    /// `max`, or the factor as Rust prints it (the shortest text that reads back the same).
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Max => f.write_str("max"),
            Self::Factor(x) => write!(f, "{x}"),
        }
    }
}

impl Serialize for Speed {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

impl<'de> Deserialize<'de> for Speed {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl Visitor<'_> for V {
            type Value = Speed;
            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                write!(f, "one of: {SPEEDS}")
            }
            fn visit_str<E: de::Error>(self, v: &str) -> Result<Speed, E> {
                v.parse().map_err(E::custom)
            }
            fn visit_i64<E: de::Error>(self, v: i64) -> Result<Speed, E> {
                Speed::from_factor(v as f64).map_err(E::custom)
            }
            fn visit_u64<E: de::Error>(self, v: u64) -> Result<Speed, E> {
                Speed::from_factor(v as f64).map_err(E::custom)
            }
            fn visit_f64<E: de::Error>(self, v: f64) -> Result<Speed, E> {
                Speed::from_factor(v).map_err(E::custom)
            }
        }
        d.deserialize_any(V)
    }
}

/// What a supervisor's accepted α does, or that α never moves: a procedure choice the paper
/// leaves open. `freeze` is procedure v1 (every result committed before it was named).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum AlphaSemantics {
    /// The decision's α replaces α and automatic tuning stops for the rest of the run (v1).
    #[default]
    Freeze,
    /// The decision's α is written into log α and automatic tuning goes on from it.
    Tune,
    /// α is this value from the first step and never moves; no supervisor (`--mode auto`).
    Fixed(f64),
}

impl FromStr for AlphaSemantics {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let bad =
            || format!("bad α semantics {s:?}: use freeze, tune or fixed:<α> such as fixed:0.05");
        match s {
            "freeze" => Ok(Self::Freeze),
            "tune" => Ok(Self::Tune),
            _ => {
                let a: f64 = s
                    .strip_prefix("fixed:")
                    .ok_or_else(bad)?
                    .parse()
                    .map_err(|_| bad())?;
                if a.is_finite() && a > 0.0 {
                    Ok(Self::Fixed(a))
                } else {
                    Err(format!(
                        "bad α semantics {s:?}: a fixed α must be a positive number"
                    ))
                }
            }
        }
    }
}

impl fmt::Display for AlphaSemantics {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Freeze => f.write_str("freeze"),
            Self::Tune => f.write_str("tune"),
            Self::Fixed(a) => write!(f, "fixed:{a}"),
        }
    }
}

impl Serialize for AlphaSemantics {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

impl<'de> Deserialize<'de> for AlphaSemantics {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        String::deserialize(d)?.parse().map_err(de::Error::custom)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_choice_reads_its_words_and_refuses_others_with_the_list() {
        assert_eq!("supervised".parse::<Mode>(), Ok(Mode::Supervised));
        assert_eq!(
            "supervized".parse::<Mode>().unwrap_err(),
            "is not one of: auto, supervised"
        );
        assert_eq!(Scenario::Ground.to_string(), "ground");
        #[derive(Deserialize, Serialize, Debug, PartialEq)]
        struct T {
            p: PlantKind,
        }
        let t: T = toml::from_str("p = \"sysfs\"").unwrap();
        assert_eq!(t.p, PlantKind::Sysfs);
        assert_eq!(toml::to_string(&t).unwrap().trim(), "p = \"sysfs\"");
        let e = toml::from_str::<T>("p = \"vm\"").unwrap_err().to_string();
        assert!(e.contains("is not one of: sim, sysfs"), "{e}");
    }

    #[test]
    fn a_speed_is_max_or_a_positive_factor_and_prints_what_reads_back() {
        assert_eq!("max".parse(), Ok(Speed::Max));
        assert_eq!("0.5".parse(), Ok(Speed::Factor(0.5)));
        for bad in ["0", "-1", "nan", "inf", "fast", ""] {
            assert!(bad.parse::<Speed>().is_err(), "{bad}");
        }
        for s in [
            Speed::Max,
            Speed::Factor(1.0),
            Speed::Factor(1e-7),
            Speed::Factor(60.0),
        ] {
            assert_eq!(s.to_string().parse::<Speed>(), Ok(s));
        }
        assert_eq!(Speed::Factor(1.0).to_string(), "1");
        #[derive(Deserialize, Debug)]
        struct T {
            s: Speed,
        }
        assert_eq!(toml::from_str::<T>("s = 2").unwrap().s, Speed::Factor(2.0));
        assert_eq!(toml::from_str::<T>("s = \"max\"").unwrap().s, Speed::Max);
        assert!(toml::from_str::<T>("s = 0.0").is_err());
    }

    #[test]
    fn alpha_semantics_read_back_what_they_print() {
        for a in [
            AlphaSemantics::Freeze,
            AlphaSemantics::Tune,
            AlphaSemantics::Fixed(0.05),
        ] {
            assert_eq!(a.to_string().parse::<AlphaSemantics>(), Ok(a));
        }
        assert!("fixed:0".parse::<AlphaSemantics>().is_err());
        assert!("thaw".parse::<AlphaSemantics>().is_err());
    }
}
