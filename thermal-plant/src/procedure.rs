//! The procedure options of the simulated plant: the choices the paper leaves open that decide
//! what an episode is and what the sensors read (docs/plant.md, "Procedure options"). `None`
//! keeps the plant configuration's own value, so all `None` is procedure v1 on the presets.
//! The controller's `[procedure]` table holds these keys (plus α semantics), and the lab's run
//! keys hold this struct, so one mapping onto [`SimConfig`] serves both.

use serde::{Deserialize, Serialize};

use super::config::{SensorPlacement, SimConfig};
use super::episode::{CooldownEnd, EpisodeConfig, ViolationTest};

/// The plant's procedure options.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlantProcedure {
    /// Which node the sensors read: `hotspot` (v1), `die`, `board`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sensors: Option<SensorPlacement>,
    /// When a peak reading is a violation: `">="` (v1) or `">"`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub violation: Option<ViolationTest>,
    /// Least cool-down after a violation, s of mission time (v1: 0, the threshold alone).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cooldown_min_s: Option<f64>,
    /// What a cool-down after a violation waits for besides the start threshold:
    /// `threshold` (v1: nothing more) or `settled` (the peak has stopped falling).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cooldown_end: Option<CooldownEnd>,
    /// The control period, s (v1: 1 s, the presets').
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub control_period_s: Option<f64>,
}

impl PlantProcedure {
    /// `sim` with these options applied.
    pub fn apply_to(&self, sim: &mut SimConfig) {
        if let Some(p) = self.sensors {
            sim.sensors.placement = p;
        }
        if let Some(t) = self.control_period_s {
            sim.control_period_s = t;
        }
        sim.episode = self.episode(sim.episode.clone());
    }

    /// `base` with these options' episode rules applied (the sysfs plant has no plant
    /// configuration, only episode rules).
    pub fn episode(&self, base: EpisodeConfig) -> EpisodeConfig {
        EpisodeConfig {
            violation: self.violation.unwrap_or(base.violation),
            cooldown_min_s: self.cooldown_min_s.unwrap_or(base.cooldown_min_s),
            cooldown_end: self.cooldown_end.unwrap_or(base.cooldown_end),
            ..base
        }
    }

    /// The same procedure on the presets with every option that equals procedure v1's left
    /// out (`violation = ">="` is no option at all there): two that are equal here run alike.
    pub fn on_the_presets(&self) -> Self {
        Self {
            sensors: self.sensors.filter(|&s| s != SensorPlacement::default()),
            violation: self.violation.filter(|&v| v != ViolationTest::default()),
            cooldown_min_s: self.cooldown_min_s.filter(|&t| t != 0.0),
            cooldown_end: self.cooldown_end.filter(|&c| c != CooldownEnd::default()),
            control_period_s: self.control_period_s.filter(|&t| t != 1.0),
        }
    }

    /// Whether every option is procedure v1's (on the presets).
    pub fn is_v1(&self) -> bool {
        self.sensors.is_none_or(|s| s == SensorPlacement::default())
            && self.violation.is_none_or(|v| v == ViolationTest::default())
            && self.cooldown_min_s.is_none_or(|t| t == 0.0)
            && self
                .cooldown_end
                .is_none_or(|c| c == CooldownEnd::default())
            && self.control_period_s.is_none_or(|t| t == 1.0)
    }

    /// A short text for names and headers (`sensors board, violation >`), empty for none.
    pub fn describe(&self) -> String {
        let num = |x: f64| {
            if x.fract() == 0.0 && x.abs() < 1e15 {
                format!("{}", x as i64)
            } else {
                format!("{x}")
            }
        };
        let mut parts = Vec::new();
        if let Some(p) = self.sensors {
            parts.push(format!("sensors {}", p.name()));
        }
        if let Some(v) = self.violation {
            parts.push(format!("violation {}", v.name()));
        }
        if let Some(t) = self.cooldown_min_s {
            parts.push(format!("cool-down ≥ {} s", num(t)));
        }
        if let Some(c) = self.cooldown_end {
            parts.push(format!("cool-down end {}", c.name()));
        }
        if let Some(t) = self.control_period_s {
            parts.push(format!("period {} s", num(t)));
        }
        parts.join(", ")
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Scenario;

    #[test]
    fn options_override_the_configuration_and_none_keeps_it() {
        let preset = SimConfig::preset(Scenario::Iss);
        let mut sim = preset.clone();
        PlantProcedure::default().apply_to(&mut sim);
        assert_eq!(sim, preset);
        assert!(PlantProcedure::default().is_v1());
        let p = PlantProcedure {
            sensors: Some(SensorPlacement::Board),
            violation: Some(ViolationTest::Above),
            cooldown_min_s: Some(30.0),
            cooldown_end: Some(CooldownEnd::Settled),
            control_period_s: Some(2.0),
        };
        p.apply_to(&mut sim);
        assert_eq!(sim.sensors.placement, SensorPlacement::Board);
        assert_eq!(sim.episode.violation, ViolationTest::Above);
        assert_eq!(sim.episode.cooldown_min_s, 30.0);
        assert_eq!(sim.episode.cooldown_end, CooldownEnd::Settled);
        assert_eq!(sim.control_period_s, 2.0);
        assert_eq!(sim.episode.step_cap, preset.episode.step_cap);
        assert!(!p.is_v1());
        assert_eq!(
            p.describe(),
            "sensors board, violation >, cool-down ≥ 30 s, cool-down end settled, period 2 s"
        );
        // Serialised, the options absent are absent (run keys made before them stay the same).
        assert_eq!(
            serde_json::to_string(&PlantProcedure::default()).unwrap(),
            "{}"
        );
    }
}
