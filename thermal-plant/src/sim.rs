//! `SimPlant`: the simulated payload — power model, RC network, environment and sensors behind
//! the [`Plant`] trait.
//!
//! One [`Plant::step`] advances one control period in `control_period_s / substep_s` implicit
//! sub-steps, then takes a new sensor reading. The whole plant (configuration, temperatures,
//! settings, random stream, energy counters) serialises with serde; a deserialised plant
//! continues bit-identically.
//!
//! ```
//! use thermal_plant::{Plant, Scenario, SimPlant};
//! let mut a = SimPlant::preset(Scenario::Ground, 3).unwrap();
//! a.step().unwrap();
//! let mut b: SimPlant = serde_json::from_str(&serde_json::to_string(&a).unwrap()).unwrap();
//! a.step().unwrap();
//! b.step().unwrap();
//! assert_eq!(a.read_sensors_c().unwrap(), b.read_sensors_c().unwrap());
//! ```

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::config::{InitialState, Scenario, SimConfig};
use super::environment::EnvironmentConfig;
use super::power::PowerModel;
use super::sensors;
use super::thermal::{NodeTemps, RcNetwork};
use super::{CoreSetting, Plant, PlantError};
use crate::error::ConfigError;

/// Errors of the simulated plant.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// The configuration is invalid.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// `apply` got the wrong number of settings.
    #[error("expected one setting per managed core ({expected}), got {got}")]
    WrongSettingCount {
        /// Managed cores.
        expected: usize,
        /// Settings given.
        got: usize,
    },
    /// An operating-point index outside the table.
    #[error("managed core {core}: operating point {index} is outside the table of {count}")]
    OppOutOfRange {
        /// Managed core index (0 = first managed core).
        core: usize,
        /// The index asked for.
        index: usize,
        /// Table length.
        count: usize,
    },
    /// A restored state does not fit its configuration.
    #[error("restored plant state is inconsistent: {0}")]
    BadState(String),
}

impl SimError {
    /// A [`PlantError`] of a [`SimPlant`] as the simulator's own error (a `SimPlant` only
    /// ever returns simulator errors; anything else is kept as its message).
    pub(crate) fn of_plant(e: PlantError) -> SimError {
        match e {
            PlantError::Sim(e) => e,
            other => SimError::BadState(other.to_string()),
        }
    }
}

/// The mutable state of the simulator: everything a checkpoint needs besides the config.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SimState {
    /// Control steps taken since mission start.
    pub step_index: u64,
    /// Node temperatures, °C.
    pub temps: NodeTemps,
    /// Managed-core settings in force (after frequency-domain aggregation).
    pub settings: Vec<CoreSetting>,
    /// Per core (all of them, core 0 first): online flag in force.
    pub core_online: Vec<bool>,
    /// Per core: operating-point index in force.
    pub core_opp: Vec<usize>,
    /// The latest sensor readings, °C.
    pub readings_c: Vec<f64>,
    /// The sensor-noise random stream.
    pub rng: ChaCha8Rng,
    /// Heat generated since mission start, J.
    pub energy_in_j: f64,
    /// Heat rejected to the environment since mission start, J.
    pub energy_out_j: f64,
    /// Heat stored in the network at mission start (relative to 0 °C), J.
    pub energy_stored_start_j: f64,
}

/// The simulated 16-core payload.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(into = "SimSnapshot", try_from = "SimSnapshot")]
pub struct SimPlant {
    cfg: SimConfig,
    state: SimState,
    power: PowerModel,
    net: RcNetwork,
    substeps: usize,
    core_power_w: Vec<f64>,
}

/// The serialised form of a [`SimPlant`]: its configuration and state; derived tables are rebuilt.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[expect(missing_docs)]
pub struct SimSnapshot {
    /// The configuration.
    pub config: SimConfig,
    pub state: SimState,
}

impl From<SimPlant> for SimSnapshot {
    fn from(p: SimPlant) -> SimSnapshot {
        SimSnapshot {
            config: p.cfg,
            state: p.state,
        }
    }
}

impl TryFrom<SimSnapshot> for SimPlant {
    type Error = SimError;
    fn try_from(s: SimSnapshot) -> Result<SimPlant, SimError> {
        let mut plant = SimPlant::new(s.config, 0)?;
        let n = plant.cfg.soc.num_cores;
        let st = &s.state;
        if st.temps.cores_c.len() != n || st.core_online.len() != n || st.core_opp.len() != n {
            return Err(SimError::BadState(format!(
                "per-core vectors must have {n} entries"
            )));
        }
        if st.settings.len() != plant.cfg.num_managed_cores() || st.readings_c.len() != n {
            return Err(SimError::BadState(
                "settings or readings have the wrong length".into(),
            ));
        }
        if st
            .core_opp
            .iter()
            .any(|&i| i >= plant.cfg.soc.opp_khz.len())
        {
            return Err(SimError::BadState(
                "operating point outside the table".into(),
            ));
        }
        plant.state = s.state;
        Ok(plant)
    }
}

impl SimPlant {
    /// A plant for a validated configuration; `seed` seeds the sensor noise.
    pub fn new(cfg: SimConfig, seed: u64) -> Result<SimPlant, SimError> {
        cfg.validate()?;
        let n = cfg.soc.num_cores;
        let managed = cfg.num_managed_cores();
        let power = PowerModel::new(&cfg.soc);
        let net = RcNetwork::new(&cfg.thermal, cfg.substep_s);
        let env0_c = cfg.environment.temp_c(0.0);
        let mut plant = SimPlant {
            substeps: cfg.substeps_per_step(),
            power,
            net,
            core_power_w: vec![0.0; n],
            state: SimState {
                step_index: 0,
                temps: NodeTemps::uniform(n, env0_c),
                settings: vec![CoreSetting::SAFE; managed],
                core_online: vec![true; n],
                core_opp: vec![0; n],
                readings_c: Vec::with_capacity(n),
                rng: ChaCha8Rng::seed_from_u64(seed),
                energy_in_j: 0.0,
                energy_out_j: 0.0,
                energy_stored_start_j: 0.0,
            },
            cfg,
        };
        plant.set_settings(&vec![CoreSetting::SAFE; managed]);
        if plant.cfg.initial == InitialState::SafeSteady {
            plant.state.temps = plant.steady_state(env0_c);
        }
        plant.state.energy_stored_start_j = plant.net.stored_energy_j(&plant.state.temps);
        plant.take_reading();
        Ok(plant)
    }

    /// A plant with a scenario's preset configuration.
    pub fn preset(scenario: Scenario, seed: u64) -> Result<SimPlant, SimError> {
        SimPlant::new(SimConfig::preset(scenario), seed)
    }

    /// The configuration.
    pub fn config(&self) -> &SimConfig {
        &self.cfg
    }

    /// The full state (what a checkpoint holds besides the configuration).
    pub fn state(&self) -> &SimState {
        &self.state
    }

    /// True (noise-free) node temperatures, °C.
    pub fn node_temps(&self) -> &NodeTemps {
        &self.state.temps
    }

    /// The hottest true core hot spot, °C.
    pub fn true_peak_c(&self) -> f64 {
        super::peak_c(&self.state.temps.cores_c)
    }

    /// Environment temperature (ambient air or base plate) now, °C.
    pub fn environment_temp_c(&self) -> f64 {
        self.cfg.environment.temp_c(self.mission_time_s())
    }

    /// A copy of this plant whose environment stays at its temperature now for ever after: the
    /// model a forecaster that knows the plant but not the environment's future steps forward
    /// (the `oracle` policy). Everything else (temperatures, settings, noise stream) is the same.
    pub fn with_environment_held(&self) -> SimPlant {
        let mut held = self.clone();
        held.cfg.environment = EnvironmentConfig::Constant {
            temp_c: self.environment_temp_c(),
        };
        held
    }

    /// Total electrical (= thermal) power at the current temperatures and settings, W.
    pub fn total_power_w(&self) -> f64 {
        let cores: f64 = (0..self.cfg.soc.num_cores)
            .map(|i| {
                self.power.core_w(
                    self.state.core_opp[i],
                    self.state.core_online[i],
                    self.state.temps.cores_c[i],
                )
            })
            .sum();
        cores + self.cfg.soc.uncore_w
    }

    /// Heat generated since mission start, J.
    pub fn energy_in_j(&self) -> f64 {
        self.state.energy_in_j
    }

    /// Heat rejected to the environment since mission start, J.
    pub fn energy_out_j(&self) -> f64 {
        self.state.energy_out_j
    }

    /// Change of the heat stored in the network since mission start, J.
    pub fn energy_stored_j(&self) -> f64 {
        self.net.stored_energy_j(&self.state.temps) - self.state.energy_stored_start_j
    }

    /// The steady state of the network, with temperature-dependent leakage, for the settings in
    /// force and a constant environment at `env_c` (fixed point of the analytic series solution).
    pub fn steady_state(&self, env_c: f64) -> NodeTemps {
        let n = self.cfg.soc.num_cores;
        let mut temps = NodeTemps::uniform(n, env_c);
        let mut powers = vec![0.0; n];
        // Leakage feedback dP/dT·R_total ≈ 0.1 ≪ 1, so the iteration contracts fast.
        for _ in 0..200 {
            for (i, p) in powers.iter_mut().enumerate() {
                *p = self.power.core_w(
                    self.state.core_opp[i],
                    self.state.core_online[i],
                    temps.cores_c[i],
                );
            }
            let next = self.net.steady_state(&powers, self.cfg.soc.uncore_w, env_c);
            let change = (next.die_c - temps.die_c).abs();
            temps = next;
            if change < 1e-12 {
                break;
            }
        }
        temps
    }

    fn take_reading(&mut self) {
        let st = &mut self.state;
        sensors::read_nodes(
            &self.cfg.sensors,
            &mut st.rng,
            &st.temps,
            &mut st.readings_c,
        );
    }

    /// Sets the settings in force: reserved cores at the top, frequency domains aggregated to
    /// the highest operating point of their online members.
    fn set_settings(&mut self, managed: &[CoreSetting]) {
        let soc = &self.cfg.soc;
        let top = soc.opp_khz.len() - 1;
        let reserved = soc.reserved_cores;
        for core in 0..soc.num_cores {
            let (online, opp) = if core < reserved {
                (true, top)
            } else {
                let s = managed[core - reserved];
                (s.online, s.opp_index)
            };
            self.state.core_online[core] = online;
            self.state.core_opp[core] = opp;
        }
        if soc.domain_size > 1 {
            for domain in self.state.core_opp.chunks_mut(soc.domain_size).enumerate() {
                let (d, opps) = domain;
                let first = d * soc.domain_size;
                let has_reserved = first < reserved;
                let online = &self.state.core_online[first..first + soc.domain_size];
                let level = if has_reserved {
                    top
                } else {
                    opps.iter()
                        .zip(online)
                        .filter(|(_, on)| **on)
                        .map(|(o, _)| *o)
                        .max()
                        .unwrap_or(opps[0])
                };
                opps.iter_mut().for_each(|o| *o = level);
            }
        }
        for (j, s) in self.state.settings.iter_mut().enumerate() {
            *s = CoreSetting {
                online: self.state.core_online[reserved + j],
                opp_index: self.state.core_opp[reserved + j],
            };
        }
    }
}

impl Plant for SimPlant {
    fn num_managed_cores(&self) -> usize {
        self.cfg.num_managed_cores()
    }

    fn opp_table_khz(&self) -> &[u32] {
        &self.cfg.soc.opp_khz
    }

    fn num_sensors(&self) -> usize {
        self.cfg.soc.num_cores
    }

    fn limit_c(&self) -> f64 {
        self.cfg.limit_c
    }

    fn control_period_s(&self) -> f64 {
        self.cfg.control_period_s
    }

    fn mission_time_s(&self) -> f64 {
        self.state.step_index as f64 * self.cfg.control_period_s
    }

    fn read_sensors_c(&self) -> Result<Vec<f64>, PlantError> {
        Ok(self.state.readings_c.clone())
    }

    fn settings(&self) -> &[CoreSetting] {
        &self.state.settings
    }

    fn apply(&mut self, settings: &[CoreSetting]) -> Result<(), PlantError> {
        let expected = self.num_managed_cores();
        let count = self.cfg.soc.opp_khz.len();
        let check = if settings.len() != expected {
            Err(SimError::WrongSettingCount {
                expected,
                got: settings.len(),
            })
        } else if let Some((core, s)) = settings
            .iter()
            .enumerate()
            .find(|(_, s)| s.opp_index >= count)
        {
            Err(SimError::OppOutOfRange {
                core,
                index: s.opp_index,
                count,
            })
        } else {
            Ok(())
        };
        match check {
            Ok(()) => {
                self.set_settings(settings);
                Ok(())
            }
            Err(e) => {
                self.set_settings(&vec![CoreSetting::SAFE; expected]);
                Err(e.into())
            }
        }
    }

    fn step(&mut self) -> Result<(), PlantError> {
        let h = self.cfg.substep_s;
        let t0 = self.mission_time_s();
        let uncore_w = self.cfg.soc.uncore_w;
        for k in 0..self.substeps {
            let st = &mut self.state;
            let mut total_w = uncore_w;
            for (i, p) in self.core_power_w.iter_mut().enumerate() {
                *p = self
                    .power
                    .core_w(st.core_opp[i], st.core_online[i], st.temps.cores_c[i]);
                total_w += *p;
            }
            let env_c = self.cfg.environment.temp_c(t0 + (k + 1) as f64 * h);
            st.energy_out_j += self
                .net
                .substep(&mut st.temps, &self.core_power_w, uncore_w, env_c);
            st.energy_in_j += h * total_w;
        }
        self.state.step_index += 1;
        self.take_reading();
        Ok(())
    }

    fn enter_safe_state(&mut self) -> Result<(), PlantError> {
        self.set_settings(&vec![CoreSetting::SAFE; self.num_managed_cores()]);
        Ok(())
    }

    fn as_sim(&self) -> Option<&SimPlant> {
        Some(self)
    }
}

#[cfg(test)]
mod placement_tests {
    use super::*;
    use crate::config::SensorPlacement;

    /// Peak reading after `steps` periods with every managed core at the top, from the preset's
    /// start, with the sensors on `placement`.
    fn rise(placement: SensorPlacement, steps: usize) -> (f64, f64) {
        let mut cfg = SimConfig::preset(Scenario::Ground);
        cfg.sensors.placement = placement;
        cfg.sensors.noise_sd_c = 0.0;
        cfg.sensors.resolution_c = 0.0;
        let mut p = SimPlant::new(cfg, 1).unwrap();
        let before = crate::peak_c(&p.read_sensors_c().unwrap());
        let top = p.opp_table_khz().len() - 1;
        let all_top = vec![
            CoreSetting {
                online: true,
                opp_index: top
            };
            p.num_managed_cores()
        ];
        p.apply(&all_top).unwrap();
        for _ in 0..steps {
            p.step().unwrap();
        }
        (before, crate::peak_c(&p.read_sensors_c().unwrap()))
    }

    #[test]
    fn a_board_sensor_lags_the_hot_spot_and_the_die() {
        // Noise-free, unquantised readings. At every instant the hottest hot spot is above the
        // die, and the die above the board; under full load the board (τ ≈ minutes) rises far
        // less than the two others, in the first periods and over 20 s.
        for steps in [2, 20] {
            let (h0, h) = rise(SensorPlacement::Hotspot, steps);
            let (d0, d) = rise(SensorPlacement::Die, steps);
            let (b0, b) = rise(SensorPlacement::Board, steps);
            let what = format!("{steps} s: hot spot {h0}→{h}, die {d0}→{d}, board {b0}→{b}");
            assert!(h0 > d0 && d0 > b0 && h > d && d > b, "{what}");
            assert!(h - h0 > 0.5 && d - d0 > 0.5, "{what}");
            assert!(b - b0 < (h - h0) / 2.0 && b - b0 < (d - d0) / 2.0, "{what}");
        }
    }

    #[test]
    fn every_placement_draws_the_same_noise_stream() {
        let mut cfg = SimConfig::preset(Scenario::Iss);
        let a = SimPlant::new(cfg.clone(), 5).unwrap();
        cfg.sensors.placement = SensorPlacement::Board;
        let b = SimPlant::new(cfg, 5).unwrap();
        assert_eq!(
            a.state.rng, b.state.rng,
            "the first reading drew differently"
        );
        assert_eq!(
            a.read_sensors_c().unwrap().len(),
            b.read_sensors_c().unwrap().len()
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn all(plant: &SimPlant, online: bool, opp_index: usize) -> Vec<CoreSetting> {
        vec![CoreSetting { online, opp_index }; plant.num_managed_cores()]
    }

    fn trace(seed: u64, steps: usize) -> Vec<Vec<f64>> {
        let mut p = SimPlant::preset(Scenario::Iss, seed).unwrap();
        let mut out = Vec::new();
        for k in 0..steps {
            let opp = (k / 7) % 11;
            p.apply(&all(&p, k % 13 != 0, opp)).unwrap();
            p.step().unwrap();
            out.push(p.read_sensors_c().unwrap());
        }
        out
    }

    #[test]
    fn same_seed_same_trajectory_other_seed_other_noise() {
        assert_eq!(trace(11, 500), trace(11, 500));
        assert_ne!(trace(11, 500), trace(12, 500));
    }

    #[test]
    fn serialise_and_restore_continues_bit_identically() {
        let mut a = SimPlant::preset(Scenario::Ground, 5).unwrap();
        for k in 0..300 {
            a.apply(&all(&a, true, k % 11)).unwrap();
            a.step().unwrap();
        }
        let json = serde_json::to_string(&a).unwrap();
        let mut b: SimPlant = serde_json::from_str(&json).unwrap();
        assert_eq!(a.state(), b.state());
        for k in 0..2000 {
            let s = all(&a, k % 5 != 0, (k * 3) % 11);
            a.apply(&s).unwrap();
            b.apply(&s).unwrap();
            a.step().unwrap();
            b.step().unwrap();
            assert_eq!(a.read_sensors_c().unwrap(), b.read_sensors_c().unwrap());
        }
        assert_eq!(a.state(), b.state());
        assert_eq!(a.mission_time_s().to_bits(), b.mission_time_s().to_bits());
    }

    #[test]
    fn restoring_a_state_that_does_not_fit_is_an_error() {
        let a = SimPlant::preset(Scenario::Ground, 5).unwrap();
        let mut snap = SimSnapshot::from(a);
        snap.state.core_opp.pop();
        let err = SimPlant::try_from(snap).unwrap_err();
        assert!(matches!(err, SimError::BadState(_)), "{err}");
    }

    #[test]
    fn plant_energy_balance_holds_over_a_varying_run() {
        let mut p = SimPlant::preset(Scenario::Iss, 1).unwrap();
        for k in 0..7200 {
            p.apply(&all(&p, true, if (k / 600) % 2 == 0 { 10 } else { 0 }))
                .unwrap();
            p.step().unwrap();
        }
        let residual = p.energy_in_j() - p.energy_out_j() - p.energy_stored_j();
        assert!(
            residual.abs() < 1e-6 * p.energy_in_j(),
            "residual {residual} J"
        );
        assert!(p.energy_stored_j().abs() > 100.0);
    }

    #[test]
    fn safe_steady_start_is_a_steady_state() {
        let mut p = SimPlant::preset(Scenario::Ground, 1).unwrap();
        let start = p.node_temps().clone();
        // Regulated day: the environment is constant, so nothing may move.
        for _ in 0..600 {
            p.step().unwrap();
        }
        assert!((p.node_temps().die_c - start.die_c).abs() < 1e-6);
        assert!((p.node_temps().sink_c - start.sink_c).abs() < 1e-6);
    }

    #[test]
    fn bad_settings_are_rejected_and_leave_the_safe_state() {
        let mut p = SimPlant::preset(Scenario::Ground, 1).unwrap();
        p.apply(&all(&p, true, 10)).unwrap();
        let err = p.apply(&all(&p, true, 11)).unwrap_err();
        assert!(err.to_string().contains("operating point 11"), "{err}");
        assert!(p.settings().iter().all(|s| *s == CoreSetting::SAFE));
        assert!(p.apply(&[CoreSetting::SAFE; 3]).is_err());
    }

    #[test]
    fn offline_cores_draw_less_power_than_online_ones() {
        let mut p = SimPlant::preset(Scenario::Ground, 1).unwrap();
        p.apply(&all(&p, true, 0)).unwrap();
        let online_w = p.total_power_w();
        p.apply(&all(&p, false, 0)).unwrap();
        let offline_w = p.total_power_w();
        assert!(
            online_w - offline_w > 15.0 * 0.48,
            "{online_w} vs {offline_w}"
        );
        p.apply(&all(&p, true, 10)).unwrap();
        let max_w = p.total_power_w();
        eprintln!(
            "calibration: power all-min {online_w:.1} W, all-max {max_w:.1} W at the safe steady state"
        );
        assert!(max_w > 2.0 * online_w - 2.0, "{max_w}");
    }

    #[test]
    fn clustered_domains_run_at_the_highest_online_request_and_core0_domain_at_top() {
        let mut cfg = SimConfig::preset(Scenario::Ground);
        cfg.soc.domain_size = 4;
        let mut p = SimPlant::new(cfg, 1).unwrap();
        let mut s = vec![
            CoreSetting {
                online: true,
                opp_index: 0
            };
            15
        ];
        s[5] = CoreSetting {
            online: true,
            opp_index: 6,
        }; // core 6, domain 1 (cores 4–7)
        s[9] = CoreSetting {
            online: false,
            opp_index: 9,
        }; // core 10, offline: does not raise domain 2
        p.apply(&s).unwrap();
        let opp: Vec<usize> = p.settings().iter().map(|s| s.opp_index).collect();
        assert_eq!(&opp[0..3], &[10, 10, 10]); // cores 1–3 share core 0's domain
        assert_eq!(&opp[3..7], &[6, 6, 6, 6]);
        assert_eq!(&opp[7..11], &[0, 0, 0, 0]);
    }
}
