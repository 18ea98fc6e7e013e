//! Every parameter of the simulated plant, in one documented place, with the `ground` and `iss`
//! presets and TOML loading.
//!
//! A TOML file is read as *overrides on a preset*: the file may set `scenario = "iss"` to pick
//! the base preset (otherwise the caller's scenario is used) and then any subset of the fields
//! below. Unknown fields are errors (`deny_unknown_fields`), so a typo never silently keeps a
//! default.
//!
//! ```
//! use thermal_plant::{Scenario, SimConfig};
//! let cfg = SimConfig::from_toml_str("[thermal]\nsink_env_k_per_w = 0.8\n", Scenario::Ground).unwrap();
//! assert_eq!(cfg.thermal.sink_env_k_per_w, 0.8);
//! assert_eq!(cfg.limit_c, 60.0);
//! assert!(SimConfig::from_toml_str("[thermal]\nsink_env = 0.8\n", Scenario::Ground).is_err());
//! ```

use std::path::Path;

use serde::{Deserialize, Serialize};

use super::environment::EnvironmentConfig;
use super::episode::EpisodeConfig;
// Defined in `error.rs`, which the files of a configuration's parts share, and re-exported
// here, where it has always been public.
pub use crate::error::ConfigError;

/// The two environments of the paper (one type across the workspace: the controller's
/// `--scenario`, the launcher's `controller.scenario`, the lab's run keys).
pub use child_args::Scenario;

/// The whole simulator configuration. Field docs give unit, default and reason.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimConfig {
    /// Which preset this configuration started from (informational; reports print it).
    pub scenario: Scenario,
    /// Control period, s. Default 1.0: one decision per second, as the telemetry step.
    pub control_period_s: f64,
    /// Integration sub-step, s. Default 0.1: ten sub-steps per control step, well below the
    /// fastest time constant that matters (the die, seconds); backward Euler is stable anyway.
    pub substep_s: f64,
    /// Thermal limit, °C. Default 60 (ground, the paper's prompt) / 57 (ISS, the paper's flight limit).
    pub limit_c: f64,
    /// Where the simulation starts. Default `safe-steady`: the payload has been running its load
    /// in the safe state before ASTREA starts, as on the real payload.
    pub initial: InitialState,
    /// The SoC's cores, operating points and power model.
    pub soc: SocConfig,
    /// The lumped RC network.
    pub thermal: ThermalConfig,
    /// Temperature sensors.
    pub sensors: SensorConfig,
    /// The thermal environment (ambient air or orbital base plate).
    pub environment: EnvironmentConfig,
    /// Episode rules (cool-down margin, step cap, danger band) used by runs on this plant.
    pub episode: EpisodeConfig,
}

/// Initial temperatures of the RC network.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum InitialState {
    /// Steady state of the safe state (all managed cores online at the lowest operating point)
    /// under the environment temperature at time 0.
    SafeSteady,
    /// Every node at the environment temperature at time 0 (a cold, unpowered start).
    Environment,
}

/// Cores, operating points and the power model (see `docs/plant.md`, "Power").
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SocConfig {
    /// Number of cores, all of the same kind. Default 16: the IMAGIN-e class SoC (16 × Cortex-A72).
    pub num_cores: usize,
    /// Cores 0..reserved_cores are reserved for ASTREA: always online, at the top operating point,
    /// fully loaded. Default 1: the paper pins ASTREA to core 0.
    pub reserved_cores: usize,
    /// Operating points, kHz, ascending. Default 1.0–2.0 GHz in 100 MHz steps (11 points): the
    /// board's 1.0–2.0 GHz range at the granularity cpufreq tables of this class offer.
    pub opp_khz: Vec<u32>,
    /// Core supply voltage at the lowest operating point, V. Default 0.80: typical A72 DVFS floor.
    pub volt_min_v: f64,
    /// Core supply voltage at the highest operating point, V (linear in f in between). Default 1.00:
    /// typical A72 voltage at 2 GHz.
    pub volt_max_v: f64,
    /// Effective switched capacitance per fully loaded core, nF (P = C·f·V²). Default 0.75: gives
    /// 1.5 W per core at 2 GHz, 1.0 V, in the range published for 16 nm A72 under stress.
    pub ceff_nf: f64,
    /// Leakage per online core at `leak_ref_temp_c` and `volt_max_v`, W. Default 0.08: a few
    /// percent of dynamic power at room temperature, as for a 16 nm low-power process.
    pub leak_ref_w: f64,
    /// Reference temperature of `leak_ref_w`, °C. Default 25.
    pub leak_ref_temp_c: f64,
    /// Exponential temperature coefficient of leakage, 1/K (P ∝ exp(k·(T−T_ref))). Default 0.02:
    /// leakage doubles every ≈35 K, the usual sub-threshold behaviour.
    pub leak_per_k: f64,
    /// Fraction of leakage an offline (power-gated) core still draws. Default 0.1: retention
    /// rails and imperfect gating.
    pub offline_leak_fraction: f64,
    /// Uncore power (interconnect, caches, memory controllers, I/O), W, injected at the die.
    /// Default 4.0: constant because the load keeps the fabric busy whatever the cores do.
    pub uncore_w: f64,
    /// Cores per frequency domain. Default 1 (per-core DVFS, the paper's per-core control);
    /// e.g. 2 or 4 for clusters, where a domain runs at the highest operating point any of its
    /// online cores asks for, and a domain holding a reserved core stays at the top.
    pub domain_size: usize,
}

/// The lumped RC network: per-core hot spots → die → board/spreader → sink → environment.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ThermalConfig {
    /// Heat capacity of one core hot spot (core silicon plus its share of the lid), J/K.
    /// Default 0.3: with `core_die_k_per_w` a ≈0.6 s time constant.
    pub core_j_per_k: f64,
    /// Heat capacity of the die and package lid, J/K. Default 10: ≈25 g of copper lid and
    /// substrate; time constant of seconds.
    pub die_j_per_k: f64,
    /// Heat capacity of the board and heat spreader, J/K. Default 100: ≈110 g of aluminium plate
    /// plus PCB; time constant of tens of seconds.
    pub board_j_per_k: f64,
    /// Heat capacity of the sink, J/K. Default 300 (ground: finned heatsink ≈330 g Al) /
    /// 250 (ISS: heat-pipe saddle and cold-plate interface); time constant of minutes.
    pub sink_j_per_k: f64,
    /// Thermal resistance core hot spot → die, K/W. Default 2.0: a ≈3 K hot spot at 1.5 W.
    pub core_die_k_per_w: f64,
    /// Thermal resistance die → board/spreader (TIM and lid), K/W. Default 0.3.
    pub die_board_k_per_w: f64,
    /// Thermal resistance board/spreader → sink, K/W. Default 0.4 (mounting interface).
    pub board_sink_k_per_w: f64,
    /// Thermal resistance sink → environment, K/W. Default 1.0 (ground: fan-cooled heatsink to
    /// rack air) / 1.0 (ISS: passive heat pipe to the base plate, no convection in vacuum).
    pub sink_env_k_per_w: f64,
}

/// Temperature sensors: one per core, read with noise and quantisation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SensorConfig {
    /// Standard deviation of Gaussian read noise, °C. Default 0.3: typical on-die TMU noise.
    pub noise_sd_c: f64,
    /// Quantisation step of a reading, °C. Default 0.5: on-die TMU resolution class.
    pub resolution_c: f64,
    /// Which node the sensors read (a procedure choice the paper leaves open; `hotspot` is
    /// procedure v1).
    #[serde(default)]
    pub placement: SensorPlacement,
}

/// Which node of the RC network the sensors read. Every placement keeps one sensor per core
/// and one noise draw per sensor, so the random stream is the same whatever is chosen.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum SensorPlacement {
    /// Each core's hot spot (τ ≈ 0.6 s): procedure v1.
    #[default]
    Hotspot,
    /// The die and package node, the same for every sensor (τ ≈ tens of seconds).
    Die,
    /// The board and heat-spreader node (the paper's "board temperature"; τ ≈ minutes).
    Board,
}

impl SensorPlacement {
    /// Its name in files.
    pub fn name(self) -> &'static str {
        match self {
            Self::Hotspot => "hotspot",
            Self::Die => "die",
            Self::Board => "board",
        }
    }
}

impl SimConfig {
    /// The preset for a scenario (the documented defaults).
    pub fn preset(scenario: Scenario) -> SimConfig {
        let (limit_c, sink_j_per_k, sink_env_k_per_w, environment) = match scenario {
            Scenario::Ground => (60.0, 300.0, 1.0, EnvironmentConfig::ground_default()),
            Scenario::Iss => (57.0, 250.0, 1.0, EnvironmentConfig::iss_default()),
        };
        SimConfig {
            scenario,
            control_period_s: 1.0,
            substep_s: 0.1,
            limit_c,
            initial: InitialState::SafeSteady,
            soc: SocConfig {
                num_cores: 16,
                reserved_cores: 1,
                opp_khz: (0..=10).map(|i| 1_000_000 + 100_000 * i).collect(),
                volt_min_v: 0.80,
                volt_max_v: 1.00,
                ceff_nf: 0.75,
                leak_ref_w: 0.08,
                leak_ref_temp_c: 25.0,
                leak_per_k: 0.02,
                offline_leak_fraction: 0.1,
                uncore_w: 4.0,
                domain_size: 1,
            },
            thermal: ThermalConfig {
                core_j_per_k: 0.3,
                die_j_per_k: 10.0,
                board_j_per_k: 100.0,
                sink_j_per_k,
                core_die_k_per_w: 2.0,
                die_board_k_per_w: 0.3,
                board_sink_k_per_w: 0.4,
                sink_env_k_per_w,
            },
            sensors: SensorConfig {
                noise_sd_c: 0.3,
                resolution_c: 0.5,
                placement: SensorPlacement::Hotspot,
            },
            environment,
            episode: EpisodeConfig::default(),
        }
    }

    /// Parses TOML overrides on top of a preset: the preset is `scenario` from the text if it
    /// names one, else `base`. The result is validated.
    pub fn from_toml_str(text: &str, base: Scenario) -> Result<SimConfig, ConfigError> {
        Self::parse(text, base, None)
    }

    /// Reads TOML overrides from a file (see [`SimConfig::from_toml_str`]).
    pub fn from_toml_file(path: &Path, base: Scenario) -> Result<SimConfig, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
            path: path.to_path_buf(),
            source,
        })?;
        Self::parse(&text, base, Some(path))
    }

    fn parse(text: &str, base: Scenario, path: Option<&Path>) -> Result<SimConfig, ConfigError> {
        let parse_err = |source| ConfigError::Parse {
            path: path.map(Path::to_path_buf),
            source,
        };
        let overrides: toml::Table = toml::from_str(text).map_err(parse_err)?;
        let scenario = match overrides.get("scenario") {
            Some(v) => Scenario::deserialize(v.clone()).map_err(parse_err)?,
            None => base,
        };
        let mut merged = toml::Table::try_from(SimConfig::preset(scenario)).map_err(|e| {
            ConfigError::Invalid {
                field: "scenario",
                reason: format!("preset does not serialise: {e}"),
            }
        })?;
        merge(&mut merged, overrides);
        let cfg = SimConfig::deserialize(toml::Value::Table(merged)).map_err(parse_err)?;
        cfg.validate()?;
        Ok(cfg)
    }

    /// The configuration as TOML (a complete, commented-free file that loads back unchanged).
    pub fn to_toml_string(&self) -> Result<String, toml::ser::Error> {
        toml::to_string(self)
    }

    /// Checks physical ranges; the simulator calls this before it runs.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let bad = |field, reason: &str| {
            Err(ConfigError::Invalid {
                field,
                reason: reason.to_string(),
            })
        };
        let positive = [
            ("control_period_s", self.control_period_s),
            ("substep_s", self.substep_s),
            ("soc.volt_min_v", self.soc.volt_min_v),
            ("soc.volt_max_v", self.soc.volt_max_v),
            ("thermal.core_j_per_k", self.thermal.core_j_per_k),
            ("thermal.die_j_per_k", self.thermal.die_j_per_k),
            ("thermal.board_j_per_k", self.thermal.board_j_per_k),
            ("thermal.sink_j_per_k", self.thermal.sink_j_per_k),
            ("thermal.core_die_k_per_w", self.thermal.core_die_k_per_w),
            ("thermal.die_board_k_per_w", self.thermal.die_board_k_per_w),
            (
                "thermal.board_sink_k_per_w",
                self.thermal.board_sink_k_per_w,
            ),
            ("thermal.sink_env_k_per_w", self.thermal.sink_env_k_per_w),
        ];
        for (field, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return bad(field, &format!("must be finite and > 0, got {v}"));
            }
        }
        let non_negative = [
            ("soc.ceff_nf", self.soc.ceff_nf),
            ("soc.leak_ref_w", self.soc.leak_ref_w),
            ("soc.leak_per_k", self.soc.leak_per_k),
            ("soc.offline_leak_fraction", self.soc.offline_leak_fraction),
            ("soc.uncore_w", self.soc.uncore_w),
            ("sensors.noise_sd_c", self.sensors.noise_sd_c),
            ("sensors.resolution_c", self.sensors.resolution_c),
        ];
        for (field, v) in non_negative {
            if !(v.is_finite() && v >= 0.0) {
                return bad(field, &format!("must be finite and >= 0, got {v}"));
            }
        }
        if !self.limit_c.is_finite() {
            return bad("limit_c", "must be finite");
        }
        if self.substep_s > self.control_period_s {
            return bad("substep_s", "must not exceed control_period_s");
        }
        let ratio = self.control_period_s / self.substep_s;
        if (ratio - ratio.round()).abs() > 1e-9 {
            return bad(
                "substep_s",
                "must divide control_period_s into a whole number of sub-steps",
            );
        }
        if self.soc.reserved_cores >= self.soc.num_cores {
            return bad("soc.reserved_cores", "must leave at least one managed core");
        }
        if self.soc.opp_khz.is_empty() || self.soc.opp_khz.windows(2).any(|w| w[0] >= w[1]) {
            return bad("soc.opp_khz", "must be non-empty and strictly ascending");
        }
        if self.soc.opp_khz[0] == 0 {
            return bad("soc.opp_khz", "frequencies must be > 0");
        }
        if self.soc.volt_max_v < self.soc.volt_min_v {
            return bad("soc.volt_max_v", "must be >= soc.volt_min_v");
        }
        if self.soc.offline_leak_fraction > 1.0 {
            return bad("soc.offline_leak_fraction", "must be <= 1");
        }
        if self.soc.domain_size == 0 || self.soc.num_cores % self.soc.domain_size != 0 {
            return bad("soc.domain_size", "must be >= 1 and divide soc.num_cores");
        }
        self.environment.validate()?;
        self.episode.validate()?;
        Ok(())
    }

    /// Number of managed cores (`num_cores − reserved_cores`).
    pub fn num_managed_cores(&self) -> usize {
        self.soc.num_cores - self.soc.reserved_cores
    }

    /// Number of integration sub-steps per control step.
    pub fn substeps_per_step(&self) -> usize {
        // validate() guarantees a whole, positive ratio.
        (self.control_period_s / self.substep_s).round().max(1.0) as usize
    }
}

/// Merges `overrides` into `base`, table by table. A table whose `kind` differs from the base's
/// (another environment variant) replaces the base table instead of merging into it.
fn merge(base: &mut toml::Table, overrides: toml::Table) {
    for (key, value) in overrides {
        match (base.get_mut(&key), value) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o))
                if b.get("kind").is_none()
                    || o.get("kind").is_none()
                    || b.get("kind") == o.get("kind") =>
            {
                merge(b, o)
            }
            (_, value) => {
                base.insert(key, value);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_validate_and_round_trip_through_toml() {
        for s in [Scenario::Ground, Scenario::Iss] {
            let cfg = SimConfig::preset(s);
            cfg.validate().unwrap();
            let text = cfg.to_toml_string().unwrap();
            let back = SimConfig::from_toml_str(&text, Scenario::Ground).unwrap();
            assert_eq!(back, cfg);
        }
    }

    #[test]
    fn scenario_key_picks_the_base_preset() {
        let cfg =
            SimConfig::from_toml_str("scenario = \"iss\"\nlimit_c = 55.0\n", Scenario::Ground)
                .unwrap();
        assert_eq!(cfg.scenario, Scenario::Iss);
        assert_eq!(cfg.limit_c, 55.0);
        assert_eq!(cfg.environment, EnvironmentConfig::iss_default());
    }

    #[test]
    fn unknown_field_is_an_error_naming_it() {
        let err = SimConfig::from_toml_str("[soc]\nuncore = 3.0\n", Scenario::Ground).unwrap_err();
        assert!(err.to_string().contains("uncore"), "{err}");
    }

    #[test]
    fn unknown_environment_field_is_an_error_naming_it() {
        let err = SimConfig::from_toml_str("[environment]\nsun_temp = 30.0\n", Scenario::Iss)
            .unwrap_err();
        assert!(err.to_string().contains("sun_temp"), "{err}");
    }

    #[test]
    fn out_of_range_value_is_an_error_naming_the_field() {
        let err = SimConfig::from_toml_str("substep_s = 0.3\n", Scenario::Ground).unwrap_err();
        assert!(
            matches!(
                err,
                ConfigError::Invalid {
                    field: "substep_s",
                    ..
                }
            ),
            "{err}"
        );
        let err = SimConfig::from_toml_str("[soc]\nopp_khz = [2000000, 1000000]\n", Scenario::Iss)
            .unwrap_err();
        assert!(err.to_string().contains("soc.opp_khz"), "{err}");
    }

    #[test]
    fn environment_of_another_kind_replaces_instead_of_merging() {
        let cfg = SimConfig::from_toml_str(
            "[environment]\nkind = \"constant\"\ntemp_c = 30.0\n",
            Scenario::Iss,
        )
        .unwrap();
        assert_eq!(
            cfg.environment,
            EnvironmentConfig::Constant { temp_c: 30.0 }
        );
    }

    #[test]
    fn missing_file_error_names_the_path() {
        let err = SimConfig::from_toml_file(Path::new("/nonexistent/plant.toml"), Scenario::Ground)
            .unwrap_err();
        assert!(err.to_string().contains("/nonexistent/plant.toml"), "{err}");
    }
}
