//! [`Telemetry`]: the controller's state at every control step, for anyone who listens.

use iceoryx2::prelude::ZeroCopySend;

use crate::SCHEMA_VERSION;

/// Sensor slots in a [`Telemetry`] message; `n_sensors` says how many are in use.
pub const MAX_SENSORS: usize = 16;
/// Core slots in a [`Telemetry`] message (the SoC has 16); `n_cores` says how many are in use.
pub const MAX_CORES: usize = 16;

/// Counters that only grow over a controller's life (reset by nothing but a fresh start
/// without a checkpoint).
///
/// Layout (`#[repr(C)]`, 48 bytes): six u64 in the order of the fields.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, ZeroCopySend)]
#[repr(C)]
pub struct Counters {
    /// Control periods that overran their deadline.
    pub deadline_overruns: u64,
    /// α decisions accepted and applied.
    pub alpha_accepted: u64,
    /// α decisions rejected by validation.
    pub alpha_rejected: u64,
    /// Thermal violations (episodes terminated).
    pub violations: u64,
    /// Times the hard thermal guard overrode the policy.
    pub guard_trips: u64,
    /// Episode summaries published.
    pub summaries_published: u64,
}

/// One control step, controller → anyone. Service `<prefix>/telemetry` (latest only).
///
/// Layout (`#[repr(C)]`, 272 bytes, no padding):
///
/// | offset | field | type | unit / meaning |
/// |---|---|---|---|
/// | 0 | `schema_version` | u32 | [`SCHEMA_VERSION`] |
/// | 4 | `n_sensors` | u32 | sensor slots in use (≤ 16) |
/// | 8 | `n_cores` | u32 | core slots in use (≤ 16) |
/// | 12 | `flags` | u32 | bit 0: thermal guard active; bit 1: cooling down between episodes; bit 2: supervised mode |
/// | 16 | `step` | u64 | control steps since mission start |
/// | 24 | `episode` | u64 | current episode sequence number |
/// | 32 | `episode_step` | u32 | step within the episode |
/// | 36 | `reserved0` | u32 | zero |
/// | 40 | `mission_time_s` | f64 | s since mission start |
/// | 48 | `alpha` | f64 | SAC α in use |
/// | 56 | `reward` | f64 | reward of this step |
/// | 64 | `sensor_temp_c` | [f32; 16] | °C |
/// | 128 | `core_freq_khz` | [u32; 16] | operating point per core, kHz (0 when offline) |
/// | 192 | `core_online` | [u8; 16] | 1 online, 0 offline |
/// | 208 | `counters` | Counters | see [`Counters`] |
/// | 256 | `period_ms` | f32 | wall time of the last control period, ms |
/// | 260 | `worst_period_ms` | f32 | worst period so far, ms |
/// | 264 | `cpu_util_pct` | f64 | CPU utilisation efficiency of this step, % |
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("astrea.Telemetry")]
#[repr(C)]
#[expect(missing_docs)]
pub struct Telemetry {
    /// Must equal [`SCHEMA_VERSION`].
    pub schema_version: u32,
    /// Sensor slots in use.
    pub n_sensors: u32,
    /// Core slots in use.
    pub n_cores: u32,
    /// Bit field: [`Telemetry::FLAG_GUARD`], [`Telemetry::FLAG_COOLDOWN`], [`Telemetry::FLAG_SUPERVISED`].
    pub flags: u32,
    /// Control steps since mission start.
    pub step: u64,
    /// Current episode sequence number.
    pub episode: u64,
    /// Step within the current episode.
    pub episode_step: u32,
    /// Zero; keeps the following f64 aligned without implicit padding.
    pub reserved0: u32,
    pub mission_time_s: f64,
    /// SAC α in use.
    pub alpha: f64,
    /// Reward of this step.
    pub reward: f64,
    /// Sensor readings, °C.
    pub sensor_temp_c: [f32; MAX_SENSORS],
    /// Operating point per core, kHz; 0 when offline.
    pub core_freq_khz: [u32; MAX_CORES],
    /// 1 when the core is online.
    pub core_online: [u8; MAX_CORES],
    /// Monotonic counters.
    pub counters: Counters,
    /// Wall time of the last control period, ms.
    pub period_ms: f32,
    /// Worst control period so far, ms.
    pub worst_period_ms: f32,
    /// CPU utilisation efficiency of this step, %.
    pub cpu_util_pct: f64,
}

impl Telemetry {
    /// The hard thermal guard is holding the managed cores in the safe state.
    pub const FLAG_GUARD: u32 = 1;
    /// Between episodes, cooling down.
    pub const FLAG_COOLDOWN: u32 = 2;
    /// The controller runs in supervised mode.
    pub const FLAG_SUPERVISED: u32 = 4;

    /// An all-zero message with the current schema version.
    pub fn empty() -> Self {
        Self {
            schema_version: SCHEMA_VERSION,
            n_sensors: 0,
            n_cores: 0,
            flags: 0,
            step: 0,
            episode: 0,
            episode_step: 0,
            reserved0: 0,
            mission_time_s: 0.0,
            alpha: 0.0,
            reward: 0.0,
            sensor_temp_c: [0.0; MAX_SENSORS],
            core_freq_khz: [0; MAX_CORES],
            core_online: [0; MAX_CORES],
            counters: Counters::default(),
            period_ms: 0.0,
            worst_period_ms: 0.0,
            cpu_util_pct: 0.0,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::mem::{align_of, offset_of, size_of};

    #[test]
    fn layout_is_pinned() {
        assert_eq!(size_of::<Counters>(), 48);
        assert_eq!(size_of::<Telemetry>(), 272);
        assert_eq!(align_of::<Telemetry>(), 8);
        assert_eq!(offset_of!(Telemetry, n_sensors), 4);
        assert_eq!(offset_of!(Telemetry, n_cores), 8);
        assert_eq!(offset_of!(Telemetry, flags), 12);
        assert_eq!(offset_of!(Telemetry, step), 16);
        assert_eq!(offset_of!(Telemetry, episode), 24);
        assert_eq!(offset_of!(Telemetry, episode_step), 32);
        assert_eq!(offset_of!(Telemetry, reserved0), 36);
        assert_eq!(offset_of!(Telemetry, mission_time_s), 40);
        assert_eq!(offset_of!(Telemetry, alpha), 48);
        assert_eq!(offset_of!(Telemetry, reward), 56);
        assert_eq!(offset_of!(Telemetry, sensor_temp_c), 64);
        assert_eq!(offset_of!(Telemetry, core_freq_khz), 128);
        assert_eq!(offset_of!(Telemetry, core_online), 192);
        assert_eq!(offset_of!(Telemetry, counters), 208);
        assert_eq!(offset_of!(Counters, alpha_accepted), 8);
        assert_eq!(offset_of!(Counters, summaries_published), 40);
        assert_eq!(offset_of!(Telemetry, period_ms), 256);
        assert_eq!(offset_of!(Telemetry, worst_period_ms), 260);
        assert_eq!(offset_of!(Telemetry, cpu_util_pct), 264);
    }
}
