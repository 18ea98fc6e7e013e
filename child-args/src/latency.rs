//! When an accepted α takes effect, in mission time: `asked_at + latency`, with the latency
//! chosen by a model (the wall latency as measured, a fixed or scaled one, or the paper's
//! measurements from its ground experiment, as they are or scaled), so that simulations can
//! stand in for slower flight hardware.
//! It lives here because the controller (which applies it), the launcher and the lab (which
//! check a command line before starting anything and build the controller's) all need it.

use std::str::FromStr;

/// What the latency models read of a decision: when it was asked, how long its inference took
/// on the wall clock, and its window.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Asked {
    /// Mission time the decision was asked at, s.
    pub asked_at_s: f64,
    /// Measured wall latency of the decision, s.
    pub measured_s: f64,
    /// The window the decision is for.
    pub window_id: u64,
}

/// The 13 decision latencies of the paper's latency figure, s: measured in its ground
/// experiment (the LLM confined to core 0 of the edge computer), not in flight.
pub const PAPER_LATENCIES_S: [f64; 13] = [
    142.166_52, 503.938_77, 67.042_44, 45.084_23, 158.521_38, 150.725_53, 133.599_47, 182.307_7,
    223.620_77, 319.048_48, 234.883_1, 260.199_35, 461.657_09,
];

/// How the latency of a decision is modelled.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum LatencyModel {
    /// The measured wall latency times the simulation speed (real time: as measured).
    Real,
    /// A fixed latency, s of mission time.
    Fixed(f64),
    /// The measured wall latency times `k` (a slower board).
    Scale(f64),
    /// The paper's 13 measured latencies, cycled by window index.
    Paper,
    /// The paper's latencies times `k` (a board `k` times slower than the paper's, known in
    /// advance like `Paper`).
    PaperTimes(f64),
}

/// A latency model that does not parse.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error(
    "bad latency model {0:?}: use real, fixed:<seconds>, scale:<factor>, paper or paper:<factor>"
)]
pub struct LatencyParseError(pub String);

impl FromStr for LatencyModel {
    type Err = LatencyParseError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let bad = || LatencyParseError(s.to_owned());
        let number = |v: &str| {
            v.parse::<f64>()
                .ok()
                .filter(|x| x.is_finite() && *x >= 0.0)
                .ok_or_else(bad)
        };
        match s.split_once(':') {
            None if s == "real" => Ok(Self::Real),
            None if s == "paper" => Ok(Self::Paper),
            Some(("fixed", v)) => Ok(Self::Fixed(number(v)?)),
            Some(("scale", v)) => Ok(Self::Scale(number(v)?)),
            Some(("paper", v)) => Ok(Self::PaperTimes(number(v)?)),
            _ => Err(bad()),
        }
    }
}

impl std::fmt::Display for LatencyModel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Real => write!(f, "real"),
            Self::Fixed(s) => write!(f, "fixed:{s}"),
            Self::Scale(k) => write!(f, "scale:{k}"),
            Self::Paper => write!(f, "paper"),
            Self::PaperTimes(k) => write!(f, "paper:{k}"),
        }
    }
}

impl serde::Serialize for LatencyModel {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

impl<'de> serde::Deserialize<'de> for LatencyModel {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let s = <String as serde::Deserialize>::deserialize(d)?;
        s.parse().map_err(serde::de::Error::custom)
    }
}

impl LatencyModel {
    /// The modelled latency of `d` in mission seconds; `speed` is simulated seconds per wall
    /// second (1 in real time).
    pub fn latency_s(&self, d: &Asked, speed: f64) -> f64 {
        match *self {
            Self::Real => d.measured_s * speed,
            Self::Fixed(s) => s,
            Self::Scale(k) => d.measured_s * k,
            Self::Paper => paper_latency_s(d),
            Self::PaperTimes(k) => paper_latency_s(d) * k,
        }
    }

    /// The mission time at which `d` takes effect.
    pub fn due_s(&self, d: &Asked, speed: f64) -> f64 {
        d.asked_at_s + self.latency_s(d, speed)
    }

    /// Whether the latency is known before the decision arrives (then a simulation at full
    /// speed is deterministic for a seed).
    pub fn is_modelled(&self) -> bool {
        matches!(self, Self::Fixed(_) | Self::Paper | Self::PaperTimes(_))
    }
}

/// The paper's latency for `d`'s window (its 13 measurements cycled by window index).
fn paper_latency_s(d: &Asked) -> f64 {
    PAPER_LATENCIES_S[(d.window_id % PAPER_LATENCIES_S.len() as u64) as usize]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_every_form_and_rejects_the_rest() {
        assert_eq!("real".parse(), Ok(LatencyModel::Real));
        assert_eq!("paper".parse(), Ok(LatencyModel::Paper));
        assert_eq!("fixed:45".parse(), Ok(LatencyModel::Fixed(45.0)));
        assert_eq!("scale:100".parse(), Ok(LatencyModel::Scale(100.0)));
        assert_eq!("paper:3".parse(), Ok(LatencyModel::PaperTimes(3.0)));
        for bad in [
            "",
            "fixed",
            "fixed:-1",
            "scale:x",
            "fast",
            "fixed:NaN",
            "paper:",
            "paper:-2",
        ] {
            assert!(bad.parse::<LatencyModel>().is_err(), "{bad:?} accepted");
        }
    }

    #[test]
    fn due_times_follow_the_model() {
        let d = Asked {
            asked_at_s: 1000.0,
            measured_s: 2.0,
            window_id: 14,
        };
        assert_eq!(LatencyModel::Real.due_s(&d, 10.0), 1020.0);
        assert_eq!(LatencyModel::Fixed(45.0).due_s(&d, 10.0), 1045.0);
        assert_eq!(LatencyModel::Scale(100.0).due_s(&d, 10.0), 1200.0);
        // Window 14 → the paper's second latency (14 mod 13 = 1).
        assert_eq!(LatencyModel::Paper.due_s(&d, 1.0), 1000.0 + 503.938_77);
        assert_eq!(
            LatencyModel::PaperTimes(3.0).due_s(&d, 1.0),
            1000.0 + 3.0 * 503.938_77
        );
        assert!(LatencyModel::PaperTimes(3.0).is_modelled());
        assert_eq!(LatencyModel::PaperTimes(3.0).to_string(), "paper:3");
    }
}
