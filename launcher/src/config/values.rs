//! The typed values of the config: the settings the children take as words (`plant`,
//! `scenario`, `mode`, `backend`, each a [`Choice`] defined with `choice!`) and the two that
//! take a number or a form (`speed`, `latency`). Each refuses, while parsing, a value its child
//! would refuse, with a message that starts with [`IS_NOT_ONE_OF`] and lists what is allowed.

use std::fmt;
use std::marker::PhantomData;

use ipc_types::latency::LatencyModel;
use serde::Deserialize;
use serde::de::{self, Deserializer, Visitor};

/// How the value checks of this module start their messages, so that an error reads on from the
/// value (`controller.mode = "supervized" is not one of: auto, supervised`). Any other
/// message (toml's own, e.g. a wrong type) is given after "is not valid:".
pub(super) const IS_NOT_ONE_OF: &str = "is not one of: ";

/// A setting that is one of a fixed set of words; the same words on the child's command line.
trait Choice: Copy + 'static {
    /// Every value, in the order messages list them.
    const ALL: &'static [Self];
    /// The word in the file and on the command line.
    fn word(self) -> &'static str;
}

/// `"a, b, c"`: the allowed words of `T`.
fn words<T: Choice>() -> String {
    T::ALL
        .iter()
        .map(|c| c.word())
        .collect::<Vec<_>>()
        .join(", ")
}

/// Deserializes a [`Choice`] from its word; anything else is refused with the allowed words.
struct ChoiceVisitor<T>(PhantomData<T>);

impl<T: Choice> Visitor<'_> for ChoiceVisitor<T> {
    type Value = T;

    fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "one of: {}", words::<T>())
    }

    fn visit_str<E: de::Error>(self, v: &str) -> Result<T, E> {
        T::ALL
            .iter()
            .copied()
            .find(|c| c.word() == v)
            .ok_or_else(|| E::custom(format!("{IS_NOT_ONE_OF}{}", words::<T>())))
    }
}

/// Defines a [`Choice`] enum with its words: `as_str` and `Display` give the word, `Deserialize`
/// takes exactly those words.
macro_rules! choice {
    (
        $(#[$meta:meta])*
        pub enum $name:ident {
            $( $(#[$vmeta:meta])* $variant:ident => $word:literal, )+
        }
    ) => {
        $(#[$meta])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq)]
        pub enum $name {
            $( $(#[$vmeta])* $variant, )+
        }

        impl $name {
            /// The word in the file, and on the child's command line.
            pub fn as_str(self) -> &'static str {
                match self {
                    $( Self::$variant => $word, )+
                }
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

        impl<'de> Deserialize<'de> for $name {
            fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
                d.deserialize_str(ChoiceVisitor::<Self>(PhantomData))
            }
        }
    };
}

choice! {
    /// `controller.plant`, the controller's `--plant`.
    pub enum PlantKind {
        /// The RC simulator.
        Sim => "sim",
        /// This Linux machine through sysfs (the fail-safe applies on the controller's death).
        Sysfs => "sysfs",
    }
}

choice! {
    /// `controller.scenario`, the controller's `--scenario` (the simulated environment).
    pub enum Scenario {
        /// ISS external payload, 90-minute orbit, 57 °C.
        Iss => "iss",
        /// Fan-cooled ground lab, 60 °C.
        Ground => "ground",
    }
}

choice! {
    /// `controller.mode`, the controller's `--mode`: how α is governed.
    pub enum Mode {
        /// The controller tunes α itself (the RL-only baseline).
        Auto => "auto",
        /// Starts as `auto` and takes each validated supervisor decision.
        Supervised => "supervised",
    }
}

choice! {
    /// `supervisor.backend`, the supervisor's `--backend`.
    pub enum Backend {
        /// A local GGUF model through llama.cpp (`supervisor.model`).
        Llama => "llama",
        /// The system prompt's rules as code.
        Rules => "rules",
        /// Scripted decisions (tests, fault injection).
        Mock => "mock",
        /// A uniformly random tool and α: the content-free control.
        Random => "random",
    }
}

/// `controller.speed`, the controller's `--speed`: `"max"`, or simulated seconds per wall second
/// (a finite number > 0, as a string or a TOML number). The controller gets it as written.
#[derive(Debug, Clone, PartialEq)]
pub enum Speed {
    /// As fast as the learner allows.
    Max,
    /// This many simulated seconds per wall second (1 = real time).
    Factor {
        /// The factor, finite and > 0.
        factor: f64,
        /// Its spelling in the file (`"1"`, `"0.5"`; a TOML number as Rust prints it).
        text: String,
    },
}

/// What `controller.speed` may be, after [`IS_NOT_ONE_OF`].
pub(super) const SPEEDS: &str = "max, a number > 0 (simulated seconds per wall second)";

impl Speed {
    /// Real time, the default: `"1"`.
    pub fn real_time() -> Self {
        Self::Factor {
            factor: 1.0,
            text: "1".to_owned(),
        }
    }

    /// The factor, `None` for `max`.
    pub fn factor(&self) -> Option<f64> {
        match self {
            Self::Max => None,
            Self::Factor { factor, .. } => Some(*factor),
        }
    }

    /// The spelling on the controller's command line: `max`, or the factor as written.
    pub fn as_str(&self) -> &str {
        match self {
            Self::Max => "max",
            Self::Factor { text, .. } => text,
        }
    }

    /// `factor` if it is finite and > 0.
    fn from_factor<E: de::Error>(factor: f64, text: String) -> Result<Self, E> {
        if factor.is_finite() && factor > 0.0 {
            Ok(Self::Factor { factor, text })
        } else {
            Err(E::custom(format!("{IS_NOT_ONE_OF}{SPEEDS}")))
        }
    }
}

impl fmt::Display for Speed {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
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
            // The controller's own parse: "max", or what `f64::from_str` reads.
            fn visit_str<E: de::Error>(self, v: &str) -> Result<Speed, E> {
                if v == "max" {
                    return Ok(Speed::Max);
                }
                let factor = v
                    .parse::<f64>()
                    .map_err(|_| E::custom(format!("{IS_NOT_ONE_OF}{SPEEDS}")))?;
                Speed::from_factor(factor, v.to_owned())
            }
            fn visit_i64<E: de::Error>(self, v: i64) -> Result<Speed, E> {
                Speed::from_factor(v as f64, v.to_string())
            }
            fn visit_u64<E: de::Error>(self, v: u64) -> Result<Speed, E> {
                Speed::from_factor(v as f64, v.to_string())
            }
            fn visit_f64<E: de::Error>(self, v: f64) -> Result<Speed, E> {
                Speed::from_factor(v, v.to_string())
            }
        }
        d.deserialize_any(V)
    }
}

/// `controller.latency`, the controller's `--latency`: when an accepted α takes effect, checked
/// with the [`LatencyModel`] the controller parses it with. The controller gets it as written.
#[derive(Debug, Clone, PartialEq)]
pub struct Latency {
    model: LatencyModel,
    text: String,
}

/// What `controller.latency` may be, after [`IS_NOT_ONE_OF`] (the forms [`LatencyModel`]
/// parses).
pub(super) const LATENCIES: &str = "real, fixed:<seconds>, scale:<factor>, paper, paper:<factor>";

impl Latency {
    /// The model.
    pub fn model(&self) -> LatencyModel {
        self.model
    }

    /// The spelling on the controller's command line, as written in the file.
    pub fn as_str(&self) -> &str {
        &self.text
    }
}

impl fmt::Display for Latency {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl<'de> Deserialize<'de> for Latency {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl Visitor<'_> for V {
            type Value = Latency;
            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                write!(f, "one of: {LATENCIES}")
            }
            fn visit_str<E: de::Error>(self, v: &str) -> Result<Latency, E> {
                match v.parse::<LatencyModel>() {
                    Ok(model) => Ok(Latency {
                        model,
                        text: v.to_owned(),
                    }),
                    Err(_) => Err(E::custom(format!("{IS_NOT_ONE_OF}{LATENCIES}"))),
                }
            }
        }
        d.deserialize_str(V)
    }
}

/// `controller.cpus`, `supervisor.cpus`: a non-empty list of CPUs, or `"any"` for a child that
/// is not pinned (the tests on a small machine). An empty list is refused: it reads as "no
/// CPU" and would silently mean "any".
pub(super) fn cpus<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<usize>, D::Error> {
    d.deserialize_any(CpusVisitor)
}

const CPUS_ALLOWED: &str = "a non-empty list of CPUs such as [0], \"any\" (not pinned)";

struct CpusVisitor;

impl<'de> Visitor<'de> for CpusVisitor {
    type Value = Vec<usize>;

    fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{IS_NOT_ONE_OF}{CPUS_ALLOWED}")
    }

    fn visit_str<E: de::Error>(self, v: &str) -> Result<Self::Value, E> {
        if v == "any" {
            Ok(Vec::new())
        } else {
            Err(E::custom(format!("{IS_NOT_ONE_OF}{CPUS_ALLOWED}")))
        }
    }

    fn visit_seq<A: de::SeqAccess<'de>>(self, mut seq: A) -> Result<Self::Value, A::Error> {
        let mut v = Vec::new();
        while let Some(cpu) = seq.next_element::<usize>()? {
            v.push(cpu);
        }
        if v.is_empty() {
            return Err(de::Error::custom(format!("{IS_NOT_ONE_OF}{CPUS_ALLOWED}")));
        }
        Ok(v)
    }
}
