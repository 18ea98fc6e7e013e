//! The control loop: a core without I/O ([`machine`]: guard → act → learn, one decision per
//! control period) inside a thin shell (`run.rs`: ports, plant, signals, files; `pacing.rs`:
//! the wall clock) that never waits on the supervisor in real time.

pub mod config;
mod deviation;
pub mod latency;
pub mod learner;
pub mod levers;
pub mod machine;
mod pacing;
mod pending;
pub mod record;
mod run;
mod start;

pub use config::{AlphaSemantics, AlphaTiming, FileConfig, LoopConfig, ProcedureConfig, Speed};
pub use latency::LatencyModel;
pub use machine::{ControllerCore, CoreState, ResumeError};
pub use record::{FirstHours, RunReport};
pub use run::{ControlConfig, PlantSpec, RecordConfig, run};
pub use start::{CheckpointVerdict, check_checkpoint};
