//! Soft Actor-Critic on libtorch, with Stable-Baselines3's defaults and an externally settable α.

pub mod actor;
pub mod adam;
pub mod agent;
pub mod alloc;
mod backprop;
pub mod config;
pub mod critic;
pub mod flat;
mod fpu;
pub mod kernels;
pub mod matmul;
pub mod pendulum;
pub mod replay;
mod span;

pub use agent::{Sac, UpdateStats};
pub use config::{AlphaMode, SacConfig};
pub use replay::{Batch, RebuildError, ReplayBuffer, ReplayPosition, RunError, Transitions};
