//! The thermal plant: the simulated 16-core payload and the Linux sysfs backend (issue 3).
//!
//! Everything the controller needs from the plant goes through the object-safe [`Plant`]
//! trait, so the control loop holds a `Box<dyn Plant>` and never knows whether it drives the
//! RC simulator ([`SimPlant`]) or a real Linux machine ([`SysfsPlant`]).
//!
//! The model, its parameters and its calibration are written down in `docs/plant.md`; the
//! paper gives no equations, so every choice there is ours.
//!
//! A crate of its own, apart from the learner: it links neither libtorch nor llama.cpp, so the
//! plant's tests and benches build without either, and the launcher writes the managed cores'
//! safe state with the same code as the controller ([`sysfs::write_safe_state`]).
//! `rl-controller` re-exports it as `rl_controller::plant`.
//!
//! ```
//! use thermal_plant::{Plant, Scenario, SimConfig, SimPlant, CoreSetting};
//!
//! let mut plant = SimPlant::new(SimConfig::preset(Scenario::Iss), 7).unwrap();
//! let top = plant.opp_table_khz().len() - 1;
//! let all_max = vec![CoreSetting { online: true, opp_index: top }; plant.num_managed_cores()];
//! plant.apply(&all_max).unwrap();
//! plant.step().unwrap();
//! let peak_c = thermal_plant::peak_c(&plant.read_sensors_c().unwrap());
//! assert!(peak_c < plant.limit_c());
//! assert_eq!(plant.mission_time_s(), 1.0);
//! ```
#![deny(missing_docs)]

pub mod action;
pub mod baselines;
#[cfg(test)]
mod calibration;
pub mod checked;
pub mod cli;
pub mod config;
pub mod environment;
pub mod episode;
mod error;
pub mod metrics;
pub mod observation;
pub mod oracle;
pub mod power;
pub mod procedure;
pub mod reward;
pub mod runner;
pub mod sensors;
pub mod sim;
pub mod sysfs;
pub mod thermal;
pub mod twin;

pub use action::ActionMap;
pub use config::{Scenario, SensorPlacement, SimConfig};
pub use episode::{
    CooldownEnd, EpisodeConfig, EpisodeEvent, EpisodeSummary, EpisodeTracker, ViolationTest,
};
pub use error::ConfigError;
pub use metrics::{RunMetrics, cpu_utilisation, cpu_utilisation_range};
pub use observation::{observation, observation_dim};
pub use procedure::PlantProcedure;
pub use reward::RewardConfig;
pub use runner::{PolicyReport, run_policy};
pub use sim::{SimError, SimPlant};
pub use sysfs::{SysfsConfig, SysfsError, SysfsPlant};

use serde::{Deserialize, Serialize};

/// What the controller sets for one managed core.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct CoreSetting {
    /// Whether the core is online (hotplugged in). An offline core does no work and draws
    /// only residual leakage.
    pub online: bool,
    /// Index into [`Plant::opp_table_khz`] (0 = lowest frequency). Kept even when the core is
    /// offline, so that onlining it again restores the last frequency.
    pub opp_index: usize,
}

impl CoreSetting {
    /// The safe state of one core: online at the lowest operating point (see [`Plant::enter_safe_state`]).
    pub const SAFE: CoreSetting = CoreSetting {
        online: true,
        opp_index: 0,
    };
}

/// Any error a plant reports, whichever backend it comes from.
#[derive(Debug, thiserror::Error)]
pub enum PlantError {
    /// The simulator refused a request.
    #[error(transparent)]
    Sim(#[from] SimError),
    /// The Linux sysfs backend failed.
    #[error(transparent)]
    Sysfs(#[from] SysfsError),
}

/// The controlled thermal plant: a 16-core SoC whose managed cores the controller switches
/// online/offline and moves between operating points, while it reads temperature sensors.
///
/// Object-safe: the control loop holds a `Box<dyn Plant>`.
pub trait Plant {
    /// Number of managed cores (15 on the payload: core 0 is reserved for ASTREA).
    fn num_managed_cores(&self) -> usize;

    /// The operating-point table in kHz, ascending; [`CoreSetting::opp_index`] indexes it.
    fn opp_table_khz(&self) -> &[u32];

    /// Number of temperature sensors that [`Plant::read_sensors_c`] returns.
    fn num_sensors(&self) -> usize;

    /// The thermal limit in °C: a violation is any sensor at or above it.
    fn limit_c(&self) -> f64;

    /// The control period in seconds (the time one [`Plant::step`] covers in simulation, and
    /// the period the caller sleeps on hardware).
    fn control_period_s(&self) -> f64;

    /// Mission time in seconds since the plant was created: the simulator's clock, or the
    /// monotonic clock on hardware.
    fn mission_time_s(&self) -> f64;

    /// The latest temperature of every sensor, in °C. On the simulator this is the noisy,
    /// quantised reading taken at the end of the last step (reading twice gives the same
    /// values); on hardware it reads the thermal zones now.
    fn read_sensors_c(&self) -> Result<Vec<f64>, PlantError>;

    /// The settings currently in force for the managed cores (the last applied ones).
    fn settings(&self) -> &[CoreSetting];

    /// Applies one setting per managed core (`settings.len() == num_managed_cores()`).
    /// On error the plant is left in its safe state.
    fn apply(&mut self, settings: &[CoreSetting]) -> Result<(), PlantError>;

    /// Advances the plant by one control period. The simulator integrates its RC network; on
    /// hardware this does nothing and returns at once (the caller sleeps the period).
    fn step(&mut self) -> Result<(), PlantError>;

    /// Puts every managed core in the safe state: **online at the lowest operating point**.
    ///
    /// Why not offline: capping the frequency is one reversible write that cannot be refused,
    /// whereas hotplug can fail (a core may refuse to go offline) and moves the load onto the
    /// remaining cores; and the calibration guarantees that all cores at the lowest operating
    /// point never reach the limit. A backend that cannot cap a core's frequency takes that core
    /// offline instead. On hardware, a core whose cpufreq policy also drives a CPU the controller
    /// does not manage stays at the top, so that ASTREA's own core is not throttled (the rules
    /// are in [`sysfs::safe_state`]).
    fn enter_safe_state(&mut self) -> Result<(), PlantError>;

    /// The simulator behind this plant, if it is one (for checkpoints: [`SimPlant`] is
    /// serialisable as a whole). `None` on hardware.
    fn as_sim(&self) -> Option<&SimPlant> {
        None
    }
}

/// The peak temperature over all sensors ("the peak temperature recorded by any sensor", as
/// the paper uses it), in °C; `f64::NEG_INFINITY` for no sensors.
pub fn peak_c(temps_c: &[f64]) -> f64 {
    temps_c.iter().copied().fold(f64::NEG_INFINITY, f64::max)
}
