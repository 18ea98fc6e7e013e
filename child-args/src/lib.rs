//! The children's command lines as typed contracts.
//!
//! The messages between ASTREA's processes are `ipc-types`; this crate is the other contract
//! that crosses the same boundaries: what a parent writes on a child's command line. Each value
//! a child takes (plant, scenario, mode, speed, latency model, α semantics, supervisor backend)
//! is defined once, in [`values`] and [`latency`], with the same words for clap, serde and
//! `FromStr`; [`ControllerArgs`] and [`SupervisorArgs`] are at once each child's clap arguments
//! and the argv its parents build (`to_argv`), so the launcher's config and the lab's run specs
//! cannot spell a setting another way than the controller parses it.
//!
//! It depends on neither tch nor llama.cpp nor iceoryx2: the launcher, the lab, the plant and
//! both children link it.
//!
//! ```
//! use child_args::{ControllerArgs, Mode, Speed};
//! let args = ControllerArgs {
//!     mode: Mode::Supervised,
//!     speed: Speed::Max,
//!     hours: Some(24.0),
//!     ..ControllerArgs::default()
//! };
//! let argv = args.to_argv();
//! assert!(argv.contains(&"--speed=max".to_owned()));
//! ```
#![deny(missing_docs)]

#[macro_use]
pub mod values;
pub mod controller;
pub mod latency;
pub mod lever;
pub mod supervisor;

pub use controller::ControllerArgs;
pub use latency::LatencyModel;
pub use lever::{Lever, LeverSchedule};
pub use supervisor::SupervisorArgs;
pub use values::{AlphaSemantics, Backend, Kernels, Learner, Mode, PlantKind, Scenario, Speed};

/// The flag of an argv word: `--threads` for `--threads=2` or `--threads`; None for a value.
pub fn flag_of(word: &str) -> Option<&str> {
    word.starts_with("--")
        .then(|| word.split_once('=').map_or(word, |(f, _)| f))
}
