//! The control loop (issue 4): observe → act (batch 1, no gradients) → apply → step → learn,
//! one decision per control period, never waiting on the supervisor in real time.

pub mod config;
pub mod latency;
mod pending;
pub mod record;
mod run;

pub use config::{AlphaTiming, FileConfig, LoopConfig, Speed};
pub use latency::LatencyModel;
pub use record::RunReport;
pub use run::{ControlConfig, PlantSpec, RecordConfig, run};
