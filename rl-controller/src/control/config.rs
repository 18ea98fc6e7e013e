//! Settings of the control loop: the command line fills most of them, a TOML file
//! (`--config FILE`, see `rl-controller/config/controller.toml`) the rest.

use std::path::{Path, PathBuf};
use std::str::FromStr;

use serde::{Deserialize, Serialize};

use super::latency::LatencyModel;
use crate::plant::{ActionMap, RewardConfig, SysfsConfig};
use crate::sac::SacConfig;

/// How fast a simulation runs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Speed {
    /// As fast as the learner allows.
    Max,
    /// This many simulated seconds per wall second (1 = real time).
    Factor(f64),
}

impl FromStr for Speed {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        if s == "max" {
            return Ok(Self::Max);
        }
        match s.parse::<f64>() {
            Ok(x) if x.is_finite() && x > 0.0 => Ok(Self::Factor(x)),
            _ => Err(format!(
                "bad speed {s:?}: use max or a positive factor such as 1 or 60"
            )),
        }
    }
}

/// The part of the configuration that lives in the TOML file. Every field has a default.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct FileConfig {
    /// SAC hyper-parameters (defaults: Stable-Baselines3's).
    pub sac: SacConfig,
    /// Reward shaping (see docs/plant.md).
    pub reward: RewardConfig,
    /// Mapping from the policy's outputs to core settings.
    pub action: ActionMap,
    /// Loop settings.
    pub control: LoopConfig,
    /// The Linux backend (used with `--plant sysfs`).
    pub sysfs: Option<SysfsConfig>,
    /// A simulated-plant parameter file (TOML, see docs/plant.md), instead of the preset.
    pub plant_config: Option<PathBuf>,
}

/// Loop settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LoopConfig {
    /// Steps between checkpoints. Default 3600 (one hour of 1 s periods). Each checkpoint
    /// writes the head (networks and state) and one replay segment of the transitions since
    /// the last, so the number of segment files on disk is about `buffer_size` over this.
    pub checkpoint_every_steps: u64,
    /// Longest wall time to wait for an expected α decision at full speed, s. Default 120.
    pub alpha_wait_max_s: f64,
    /// A supervisor whose last heartbeat is older than this is treated as gone, wall s. Default 5.
    pub supervisor_stale_s: f64,
}

impl Default for LoopConfig {
    fn default() -> Self {
        Self {
            checkpoint_every_steps: 3600,
            alpha_wait_max_s: 120.0,
            supervisor_stale_s: 5.0,
        }
    }
}

impl FileConfig {
    /// Reads and checks a config file.
    pub fn load(path: &Path) -> anyhow::Result<Self> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| anyhow::anyhow!("cannot read config {}: {e}", path.display()))?;
        let cfg: Self =
            toml::from_str(&text).map_err(|e| anyhow::anyhow!("config {}: {e}", path.display()))?;
        cfg.sac.validate()?;
        Ok(cfg)
    }
}

/// Which α decisions the loop takes and when they apply.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AlphaTiming {
    /// Latency model.
    pub latency: LatencyModel,
    /// The supervisor's window, s of mission time, if known: then, at full speed, the loop
    /// waits at each window's end for the decision it expects (bounded).
    pub window_s: Option<f64>,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_shipped_example_config_loads() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("config/controller.toml");
        let cfg = FileConfig::load(&path).unwrap();
        assert_eq!(cfg.sac, SacConfig::default());
        assert_eq!(cfg.control, LoopConfig::default());
        assert_eq!(cfg.reward, RewardConfig::default());
        assert_eq!(cfg.action, ActionMap::default());
    }

    #[test]
    fn speeds_parse() {
        assert_eq!("max".parse(), Ok(Speed::Max));
        assert_eq!("60".parse(), Ok(Speed::Factor(60.0)));
        assert!("0".parse::<Speed>().is_err());
        assert!("fast".parse::<Speed>().is_err());
    }

    #[test]
    fn an_unknown_key_is_an_error_that_names_it() {
        let err = toml::from_str::<FileConfig>("[control]\ncheckpoint_every = 5\n").unwrap_err();
        assert!(err.to_string().contains("checkpoint_every"), "{err}");
        let ok: FileConfig = toml::from_str("[sac]\nbatch_size = 64\n").unwrap();
        assert_eq!(ok.sac.batch_size, 64);
        assert_eq!(ok.control.checkpoint_every_steps, 3600);
    }
}
