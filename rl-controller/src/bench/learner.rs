//! A learner option's work per step, as `bench sac --learner` times it beside the SAC update:
//! the action mapping ([`learner::settings`]: `residual-pid`'s PID step and residual, the
//! others' `[action]` mapping), the step's reward and the reward SAC learns from
//! ([`learner::learned_reward`]: `sac-lagrangian`'s cost, λ bookkeeping and shaped reward).
//! These are the functions the controller's core calls each period, here on synthetic readings
//! of the ISS plant (its limit, its operating-point table and, for the PID, its power model),
//! with every learner setting at its default.

use crate::control::learner::{
    self, Learner, LearnerConfig, LearnerSetup, LearnerVariantState, ResidualPid,
};
use crate::plant::{
    ActionMap, CoreSetting, RewardConfig, Scenario, SimConfig, ViolationTest, cpu_utilisation,
    peak_c,
};

/// Sensors of the synthetic reading.
const SENSORS: usize = 4;
/// Steps of one synthetic episode: the PID is reset at each one's start, as the core resets it.
const EPISODE_STEPS: u64 = 500;

/// One learner's per-step state on a synthetic plant.
pub struct LearnerStep {
    setup: LearnerSetup,
    residual: Option<ResidualPid>,
    variant: LearnerVariantState,
    action: ActionMap,
    reward: RewardConfig,
    violation: ViolationTest,
    limit_c: f64,
    opp_khz: Vec<u32>,
    temps_c: Vec<f64>,
    settings: Vec<CoreSetting>,
    steps: u64,
}

impl LearnerStep {
    /// `kind` with its default settings for `n_cores` cores (SAC's action dimensions) of the
    /// ISS plant.
    pub fn new(kind: Learner, n_cores: usize) -> Self {
        let sim = SimConfig::preset(Scenario::Iss);
        let (limit_c, opp_khz) = (sim.limit_c, sim.soc.opp_khz.clone());
        let setup = LearnerSetup {
            kind,
            cfg: LearnerConfig::default(),
            pid_plant: Some(Box::new(sim)),
        };
        let residual = ResidualPid::new(&setup, limit_c, opp_khz.len(), n_cores, &[]);
        LearnerStep {
            variant: LearnerVariantState::new(&setup),
            setup,
            residual,
            action: ActionMap::default(),
            reward: RewardConfig::default(),
            violation: ViolationTest::default(),
            limit_c,
            opp_khz,
            temps_c: vec![0.0; SENSORS],
            settings: Vec::with_capacity(n_cores),
            steps: 0,
        }
    }

    /// One step for SAC's action `a`: a reading (a sweep over the band below the limit and
    /// past it, 200 steps a period), the settings for `a` ([`LearnerStep::settings`]), the
    /// step's reward; returns the reward SAC learns from (what the replay buffer stores).
    pub fn step(&mut self, a: &[f32]) -> f32 {
        if let (0, Some(r)) = (self.steps % EPISODE_STEPS, self.residual.as_mut()) {
            r.reset(&mut self.variant.pid_peaks);
        }
        let phase = self.steps as f64 * std::f64::consts::TAU / 200.0;
        for (k, t) in self.temps_c.iter_mut().enumerate() {
            *t = self.limit_c - 1.5 + 2.0 * (phase + k as f64).sin();
        }
        self.steps += 1;
        learner::settings(
            self.residual.as_mut(),
            &mut self.variant.pid_peaks,
            &self.action,
            &self.temps_c,
            a,
            self.opp_khz.len(),
            &mut self.settings,
        );
        let peak = peak_c(&self.temps_c);
        let util = cpu_utilisation(&self.settings, &self.opp_khz);
        let reward = self.reward.reward(peak, self.limit_c, util, self.violation);
        learner::learned_reward(
            &self.setup,
            None,
            &mut self.variant,
            reward,
            peak,
            self.limit_c,
            self.violation,
        ) as f32
    }

    /// The settings of the last step.
    pub fn settings(&self) -> &[CoreSetting] {
        &self.settings
    }

    /// `residual-pid`: the readings its PID was given since its last reset (0 for the others).
    pub fn pid_inputs(&self) -> usize {
        self.variant.pid_peaks.len()
    }

    /// `sac-lagrangian`'s λ now (0 for the others).
    pub fn lambda(&self) -> f64 {
        self.variant.lambda
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The settings and learned rewards of `kind` over `n` steps of the same actions.
    fn run(kind: Learner, n: usize) -> (LearnerStep, Vec<Vec<CoreSetting>>, Vec<f32>) {
        let mut s = LearnerStep::new(kind, 15);
        let (mut settings, mut rewards) = (Vec::new(), Vec::new());
        for k in 0..n {
            let a: Vec<f32> = (0..15).map(|c| ((k + c) as f32 * 0.37).sin()).collect();
            rewards.push(s.step(&a));
            settings.push(s.settings().to_vec());
        }
        (s, settings, rewards)
    }

    #[test]
    fn residual_pid_steps_run_the_pid_and_set_other_cores_than_plain_sac() {
        let (sac, sac_settings, _) = run(Learner::Sac, 300);
        let (pid, pid_settings, _) = run(Learner::ResidualPid, 300);
        assert_eq!(sac.pid_inputs(), 0);
        // Every step gave the PID its reading (300 since the reset at step 0).
        assert_eq!(pid.pid_inputs(), 300);
        let differ = sac_settings
            .iter()
            .zip(&pid_settings)
            .filter(|(a, b)| a != b)
            .count();
        assert!(differ > 150, "only {differ} of 300 steps differ");
        // The PID never takes a core offline; plain SAC's mapping does below −0.8.
        assert!(pid_settings.iter().flatten().all(|s| s.online));
        assert!(sac_settings.iter().flatten().any(|s| !s.online));
    }

    #[test]
    fn sac_lagrangian_steps_count_the_cost_and_learn_a_penalised_reward() {
        let (sac, _, plain) = run(Learner::Sac, 400);
        let (lag, _, learned) = run(Learner::SacLagrangian, 400);
        assert_eq!(sac.lambda(), 0.0);
        // The sweep spends most of its steps in the cost band or past the limit, far above
        // the target rate 0.01: λ rose at each of its 4 updates.
        assert!(lag.lambda() > 0.05, "λ {}", lag.lambda());
        assert_eq!(
            plain[..100],
            learned[..100],
            "λ is 0 until its first update"
        );
        assert!(
            plain.iter().zip(&learned).skip(100).any(|(p, l)| l < p),
            "the learned reward is penalised once λ > 0"
        );
    }
}
