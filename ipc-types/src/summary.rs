//! [`EpisodeSummary`]: what the controller tells the supervisor at the end of every episode.

use iceoryx2::prelude::ZeroCopySend;

use crate::SCHEMA_VERSION;

/// One finished episode, controller → supervisor. Service `<prefix>/episode-summary`.
///
/// Layout (`#[repr(C)]`, 120 bytes, no padding):
///
/// | offset | field | type | unit / meaning |
/// |---|---|---|---|
/// | 0 | `schema_version` | u32 | [`SCHEMA_VERSION`] |
/// | 4 | `flags` | u32 | bit 0: terminated by a violation; bit 1: truncated at the step cap; bit 2: the learner has a target cost rate |
/// | 8 | `seq` | u64 | episode sequence number, strictly increasing over the mission |
/// | 16 | `mission_time_start_s` | f64 | mission time of the episode's first step, s |
/// | 24 | `mission_time_end_s` | f64 | mission time of its last step, s |
/// | 32 | `iterations` | u32 | control steps in the episode |
/// | 36 | `near_limit_iterations` | u32 | steps whose peak sensor was within 1 °C of the limit |
/// | 40 | `danger_zone_pct` | f64 | share of steps in the danger zone (≥ limit − 1 °C), % |
/// | 48 | `avg_gradient_c_per_step` | f64 | mean absolute change of the peak sensor per step, °C |
/// | 56 | `peak_temp_c` | f64 | highest sensor reading in the episode, °C |
/// | 64 | `cpu_util_pct` | f64 | mean CPU utilisation efficiency over the episode, % |
/// | 72 | `limit_c` | f64 | thermal limit in force, °C |
/// | 80 | `alpha` | f64 | SAC α in use at the episode's end |
/// | 88 | `reward_sum` | f64 | sum of rewards over the episode |
/// | 96 | `cost_target` | f64 | `sac-lagrangian`'s target cost rate in force at the end (0 without flag bit 2) |
/// | 104 | `utilisation_weight` | f64 | the reward's utilisation weight in force at the end |
/// | 112 | `safety_weight` | f64 | the reward's safety weight in force at the end |
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("astrea.EpisodeSummary")]
#[repr(C)]
#[expect(missing_docs)]
pub struct EpisodeSummary {
    /// Must equal [`SCHEMA_VERSION`].
    pub schema_version: u32,
    /// Bit field: [`EpisodeSummary::FLAG_TERMINATED`], [`EpisodeSummary::FLAG_TRUNCATED`].
    pub flags: u32,
    /// Episode sequence number; receivers deduplicate on it.
    pub seq: u64,
    /// Mission time of the first step, in seconds.
    pub mission_time_start_s: f64,
    /// Mission time of the last step, in seconds.
    pub mission_time_end_s: f64,
    /// Control steps in the episode.
    pub iterations: u32,
    /// Steps whose peak sensor was within 1 °C of the limit.
    pub near_limit_iterations: u32,
    /// Percentage of steps in the danger zone.
    pub danger_zone_pct: f64,
    /// Mean absolute per-step change of the peak sensor, °C per step.
    pub avg_gradient_c_per_step: f64,
    /// Highest sensor reading during the episode, °C.
    pub peak_temp_c: f64,
    /// Mean CPU utilisation efficiency, percent of the managed capacity.
    pub cpu_util_pct: f64,
    /// Thermal limit, °C.
    pub limit_c: f64,
    /// α in use when the episode ended.
    pub alpha: f64,
    pub reward_sum: f64,
    /// The target cost rate in force when the episode ended (0 when the learner has none:
    /// [`EpisodeSummary::FLAG_COST_TARGET`] unset), so that a supervisor of that lever sees
    /// what it moves.
    pub cost_target: f64,
    /// The reward's utilisation weight in force when the episode ended.
    pub utilisation_weight: f64,
    /// The reward's safety weight in force when the episode ended.
    pub safety_weight: f64,
}

impl EpisodeSummary {
    /// The episode ended on a thermal violation.
    pub const FLAG_TERMINATED: u32 = 1;
    /// The episode reached the step cap.
    pub const FLAG_TRUNCATED: u32 = 2;
    /// The learner has a target cost rate (`sac-lagrangian`): `cost_target` is its value.
    pub const FLAG_COST_TARGET: u32 = 4;

    /// An all-zero summary with the current schema version, for filling in.
    pub fn empty(seq: u64) -> Self {
        Self {
            schema_version: SCHEMA_VERSION,
            flags: 0,
            seq,
            mission_time_start_s: 0.0,
            mission_time_end_s: 0.0,
            iterations: 0,
            near_limit_iterations: 0,
            danger_zone_pct: 0.0,
            avg_gradient_c_per_step: 0.0,
            peak_temp_c: 0.0,
            cpu_util_pct: 0.0,
            limit_c: 0.0,
            alpha: 0.0,
            reward_sum: 0.0,
            cost_target: 0.0,
            utilisation_weight: 0.0,
            safety_weight: 0.0,
        }
    }

    /// Whether the episode ended on a violation.
    pub fn terminated(&self) -> bool {
        self.flags & Self::FLAG_TERMINATED != 0
    }

    /// Whether the episode reached the step cap.
    pub fn truncated(&self) -> bool {
        self.flags & Self::FLAG_TRUNCATED != 0
    }

    /// The value in force at the episode's end of a lever beyond α (None: α, which is
    /// [`EpisodeSummary::alpha`], or a target cost rate the learner does not have).
    pub fn lever_value(&self, lever: crate::Lever) -> Option<f64> {
        match lever {
            crate::Lever::Alpha => None,
            crate::Lever::CostTarget => {
                (self.flags & Self::FLAG_COST_TARGET != 0).then_some(self.cost_target)
            }
            crate::Lever::UtilisationWeight => Some(self.utilisation_weight),
            crate::Lever::SafetyWeight => Some(self.safety_weight),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::mem::{align_of, offset_of, size_of};

    #[test]
    fn layout_is_pinned() {
        assert_eq!(size_of::<EpisodeSummary>(), 120);
        assert_eq!(align_of::<EpisodeSummary>(), 8);
        assert_eq!(offset_of!(EpisodeSummary, schema_version), 0);
        assert_eq!(offset_of!(EpisodeSummary, flags), 4);
        assert_eq!(offset_of!(EpisodeSummary, seq), 8);
        assert_eq!(offset_of!(EpisodeSummary, mission_time_start_s), 16);
        assert_eq!(offset_of!(EpisodeSummary, mission_time_end_s), 24);
        assert_eq!(offset_of!(EpisodeSummary, iterations), 32);
        assert_eq!(offset_of!(EpisodeSummary, near_limit_iterations), 36);
        assert_eq!(offset_of!(EpisodeSummary, danger_zone_pct), 40);
        assert_eq!(offset_of!(EpisodeSummary, avg_gradient_c_per_step), 48);
        assert_eq!(offset_of!(EpisodeSummary, peak_temp_c), 56);
        assert_eq!(offset_of!(EpisodeSummary, cpu_util_pct), 64);
        assert_eq!(offset_of!(EpisodeSummary, limit_c), 72);
        assert_eq!(offset_of!(EpisodeSummary, alpha), 80);
        assert_eq!(offset_of!(EpisodeSummary, reward_sum), 88);
        assert_eq!(offset_of!(EpisodeSummary, cost_target), 96);
        assert_eq!(offset_of!(EpisodeSummary, utilisation_weight), 104);
        assert_eq!(offset_of!(EpisodeSummary, safety_weight), 112);
    }

    #[test]
    fn flags_read_back() {
        let mut s = EpisodeSummary::empty(7);
        assert!(!s.terminated() && !s.truncated());
        s.flags = EpisodeSummary::FLAG_TERMINATED;
        assert!(s.terminated() && !s.truncated());
        s.flags = EpisodeSummary::FLAG_TRUNCATED;
        assert!(!s.terminated() && s.truncated());
    }

    #[test]
    fn a_target_cost_rate_is_read_only_where_the_flag_says_the_learner_has_one() {
        use crate::Lever;
        let mut s = EpisodeSummary::empty(1);
        (s.cost_target, s.utilisation_weight, s.safety_weight) = (0.02, 1.5, 0.6);
        assert_eq!(s.lever_value(Lever::CostTarget), None);
        s.flags |= EpisodeSummary::FLAG_COST_TARGET;
        assert_eq!(s.lever_value(Lever::CostTarget), Some(0.02));
        assert_eq!(s.lever_value(Lever::UtilisationWeight), Some(1.5));
        assert_eq!(s.lever_value(Lever::SafetyWeight), Some(0.6));
        assert_eq!(s.lever_value(Lever::Alpha), None);
    }
}
