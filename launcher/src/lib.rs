//! The `astrea` launcher: owns the lifetimes of ASTREA's processes (ARCHITECTURE.md, invariant
//! 5) and stays small enough to outlive whatever crashes: it links neither libtorch nor
//! llama.cpp (invariant 6), and hands commands that need them to the other binaries.
//!
//! `astrea run --config launcher/config/sim.toml` supervises both processes ([`run`]): CPU
//! affinity and priority ([`affinity`]), restarts with backoff and an intensity cap
//! ([`restart`]), liveness from heartbeats ([`liveness`]), the fail-safe state of the managed
//! cores on the controller's death ([`failsafe`]), all set in one TOML file ([`config`]).
#![deny(missing_docs)]

pub mod affinity;
pub mod child;
pub mod cli;
pub mod config;
pub mod failsafe;
pub mod liveness;
pub mod notify;
pub mod restart;
pub mod round_trip;
pub mod run;
mod slot;
