//! The levers other than α as they are in force, and the schedules that move levers without a
//! supervisor (`[[procedure.schedule]]`, `child_args::lever`).
//!
//! α lives in the learner (`Sac::alpha`); the target cost rate and the reward's weights are
//! settings of `[learner]` and `[reward]` that a supervisor's decision or a schedule overrides
//! here. An override of `None` is the configured value, which a `reset` tool restores.

use child_args::lever::LeverSchedule;
use ipc_types::Lever;
use serde::{Deserialize, Serialize};

use crate::plant::RewardConfig;

/// The overrides in force and the violations schedules read. In the checkpoint, after the
/// learner options' state, only when not the default (so older heads still load).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct LeverState {
    /// `sac-lagrangian`'s target cost rate, when moved.
    pub cost_target: Option<f64>,
    /// The reward's utilisation weight, when moved.
    pub utilisation_weight: Option<f64>,
    /// The reward's safety weight, when moved.
    pub safety_weight: Option<f64>,
    /// Mission times of the violations that ended episodes, oldest first, as far back as the
    /// schedules read (`after_violations`); empty without such a schedule.
    pub violations_s: Vec<f64>,
}

impl LeverState {
    /// The override of a lever other than α (α: always `None`, it lives in the learner).
    pub fn get(&self, lever: Lever) -> Option<f64> {
        match lever {
            Lever::Alpha => None,
            Lever::CostTarget => self.cost_target,
            Lever::UtilisationWeight => self.utilisation_weight,
            Lever::SafetyWeight => self.safety_weight,
        }
    }

    /// Sets (or with `None` clears) the override of a lever other than α; α is ignored here.
    pub fn set(&mut self, lever: Lever, value: Option<f64>) {
        match lever {
            Lever::Alpha => {}
            Lever::CostTarget => self.cost_target = value,
            Lever::UtilisationWeight => self.utilisation_weight = value,
            Lever::SafetyWeight => self.safety_weight = value,
        }
    }

    /// The reward in force: `base` with the weights' overrides.
    pub fn reward(&self, base: &RewardConfig) -> RewardConfig {
        RewardConfig {
            utilisation_weight: self.utilisation_weight.unwrap_or(base.utilisation_weight),
            safety_weight: self.safety_weight.unwrap_or(base.safety_weight),
            ..base.clone()
        }
    }

    /// Remembers a violation at `now_s`, forgetting those older than `memory_s` (the longest a
    /// schedule reads back); with no schedule reading violations nothing is kept.
    pub fn note_violation(&mut self, now_s: f64, memory_s: f64) {
        if memory_s <= 0.0 {
            return;
        }
        self.violations_s.push(now_s);
        let keep_from = self.violations_s.partition_point(|t| *t < now_s - memory_s);
        self.violations_s.drain(..keep_from);
    }

    /// Each schedule's value at `now_s` with what it reads: `(lever, value)` for the schedules
    /// whose lever's value differs from `current(lever)` by more than rounding.
    pub fn scheduled(
        &self,
        schedules: &[LeverSchedule],
        now_s: f64,
        current: impl Fn(Lever) -> f64,
    ) -> Vec<(Lever, f64)> {
        schedules
            .iter()
            .map(|s| (s.lever, s.value_at(now_s, &self.violations_s)))
            // Relative to the value: α is held as log α in f32, so it reads back within ~1e-7.
            .filter(|(lever, v)| (current(*lever) - *v).abs() > 1e-6 * v.abs().max(1e-9))
            .collect()
    }
}

/// How far back the schedules read violations, s.
pub fn memory_s(schedules: &[LeverSchedule]) -> f64 {
    schedules
        .iter()
        .map(LeverSchedule::memory_s)
        .fold(0.0, f64::max)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn overrides_replace_the_configured_weights_and_clear_back_to_them() {
        let base = RewardConfig::default();
        let mut s = LeverState::default();
        assert_eq!(s.reward(&base), base);
        s.set(Lever::SafetyWeight, Some(0.7));
        s.set(Lever::Alpha, Some(0.5));
        let r = s.reward(&base);
        assert_eq!((r.safety_weight, r.utilisation_weight), (0.7, 1.0));
        assert_eq!(s.get(Lever::Alpha), None);
        s.set(Lever::SafetyWeight, None);
        assert_eq!(s.reward(&base), base);
    }

    #[test]
    fn violations_are_kept_only_as_far_back_as_a_schedule_reads() {
        let mut s = LeverState::default();
        s.note_violation(10.0, 0.0);
        assert!(s.violations_s.is_empty());
        for t in [0.0, 100.0, 200.0, 300.0] {
            s.note_violation(t, 150.0);
        }
        assert_eq!(s.violations_s, vec![200.0, 300.0]);
    }
}
