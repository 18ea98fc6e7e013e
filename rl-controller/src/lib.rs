//! rl-controller: ASTREA's flight-critical half. It drives the thermal plant (simulated or a
//! real Linux machine through sysfs), learns online with Soft Actor-Critic on libtorch, and takes
//! α advice from the supervisor only after checking it itself.
//!
//! The binary is thin ([`cli::run`]); everything is reachable from tests through this library.
#![deny(missing_docs)]

pub mod alpha_intake;
pub mod bench;
pub mod checkpoint;
pub mod cli;
pub mod control;
pub use thermal_plant as plant;
pub mod ports;
pub mod sac;
pub mod skeleton;
pub mod torch_check;
