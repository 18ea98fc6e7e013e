//! The typed values of the config. The settings the children take (`plant`, `scenario`,
//! `mode`, `backend`, `speed`, `latency`) are the children's own types from `child-args`, so
//! each refuses, while parsing, a value its child would refuse, with a message that starts
//! with [`IS_NOT_ONE_OF`] and lists what is allowed; what is left here is the launcher's own
//! (`cpus`) and the latency model's message in the config's wording.

use std::fmt;

use serde::Deserialize;
use serde::de::{self, Deserializer, Visitor};

pub use child_args::values::IS_NOT_ONE_OF;
#[cfg(test)]
pub use child_args::values::SPEEDS;
pub use child_args::{Backend, LatencyModel, Mode, PlantKind, Scenario, Speed};

/// What `controller.latency` may be, after [`IS_NOT_ONE_OF`] (the forms [`LatencyModel`]
/// parses).
pub const LATENCIES: &str = "real, fixed:<seconds>, scale:<factor>, paper, paper:<factor>";

/// `controller.latency`: a [`LatencyModel`], refused in the config's wording.
pub(super) fn latency<'de, D: Deserializer<'de>>(d: D) -> Result<Option<LatencyModel>, D::Error> {
    let text = String::deserialize(d)?;
    text.parse()
        .map(Some)
        .map_err(|_| de::Error::custom(format!("{IS_NOT_ONE_OF}{LATENCIES}")))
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
