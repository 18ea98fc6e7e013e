//! The reward (our choice). The paper says only that its revised reward has "a base survival
//! reward and a thermal safety bonus" besides CPU usage; we write it as
//!
//! ```text
//! r = −violation_penalty                                   if the step ended in a violation
//! r = survival + utilisation_weight·U + safety_weight·S    otherwise
//! S = clamp((limit − peak) / safety_band_c, 0, 1)
//! ```
//!
//! with `U` the CPU utilisation efficiency of the step. `S` is 1 when the peak is at least
//! `safety_band_c` below the limit and falls linearly to 0 at it, so the best steady policy sits
//! just outside the band: "just below the threshold" as the paper's prompt puts it.

use serde::{Deserialize, Serialize};

use crate::episode::ViolationTest;

/// Reward weights.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RewardConfig {
    /// Reward for every step survived without violation. Default 0.1.
    #[serde(deserialize_with = "crate::checked::finite")]
    pub survival: f64,
    /// Weight of CPU utilisation efficiency (in [0, 1]). Default 1.0: the main objective.
    #[serde(deserialize_with = "crate::checked::finite")]
    pub utilisation_weight: f64,
    /// Weight of the thermal safety bonus. Default 0.2: a fifth of the utilisation span, so it
    /// keeps the policy off the limit without making throttling pay.
    #[serde(deserialize_with = "crate::checked::finite")]
    pub safety_weight: f64,
    /// Width of the band below the limit over which the safety bonus falls to 0, K. Default 2.
    #[serde(deserialize_with = "crate::checked::non_negative")]
    pub safety_band_c: f64,
    /// Penalty of a violating step (terminal). Default 10: ≈ the reward of 10 good steps.
    #[serde(deserialize_with = "crate::checked::finite")]
    pub violation_penalty: f64,
}

impl Default for RewardConfig {
    fn default() -> Self {
        RewardConfig {
            survival: 0.1,
            utilisation_weight: 1.0,
            safety_weight: 0.2,
            safety_band_c: 2.0,
            violation_penalty: 10.0,
        }
    }
}

impl RewardConfig {
    /// The reward of one step that ended with peak `peak_c` (°C), utilisation `cpu_util` ∈ [0, 1];
    /// the violation penalty when `violation` says the peak violates the limit.
    pub fn reward(
        &self,
        peak_c: f64,
        limit_c: f64,
        cpu_util: f64,
        violation: ViolationTest,
    ) -> f64 {
        if violation.violates(peak_c, limit_c) {
            return -self.violation_penalty;
        }
        let safety = if self.safety_band_c > 0.0 {
            ((limit_c - peak_c) / self.safety_band_c).clamp(0.0, 1.0)
        } else {
            1.0
        };
        self.survival + self.utilisation_weight * cpu_util + self.safety_weight * safety
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn violation_is_penalised_and_safety_bonus_fades_near_the_limit() {
        const V: ViolationTest = ViolationTest::AtOrAbove;
        let r = RewardConfig::default();
        assert_eq!(r.reward(60.0, 60.0, 1.0, V), -10.0);
        assert!((r.reward(50.0, 60.0, 1.0, V) - 1.3).abs() < 1e-12);
        assert!((r.reward(59.0, 60.0, 1.0, V) - 1.2).abs() < 1e-12);
        assert!((r.reward(59.99, 60.0, 0.0, V) - 0.101).abs() < 1e-9);
        // More utilisation at the same temperature is always better.
        assert!(r.reward(55.0, 60.0, 0.9, V) > r.reward(55.0, 60.0, 0.8, V));
        // "Exceeds": a peak exactly at the limit is no violation, just no safety bonus left.
        let above = ViolationTest::Above;
        assert!((r.reward(60.0, 60.0, 1.0, above) - 1.1).abs() < 1e-12);
        assert_eq!(r.reward(60.5, 60.0, 1.0, above), -10.0);
    }
}
