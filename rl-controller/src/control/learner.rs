//! The learner options besides plain SAC (`--learner`, `[procedure] learner`; settings in
//! `[learner]`, docs/learner.md). Plain SAC (`sac`) computes nothing here: the core maps the
//! policy's action to settings and stores the reward as it always did.
//!
//! - `residual-pid`: the setting is the Linux `power_allocator`-style PID's
//!   ([`thermal_plant::baselines::Pid`], built by [`thermal_plant::make_policy`] from the
//!   simulated plant's configuration, reading the same sensors the controller reads) plus a
//!   bounded residual: SAC's action `a ∈ [-1, 1]` per core times `residual_bound_opps`, rounded
//!   to operating-point indices and added to the PID's index, then clipped to the table. At a
//!   residual of zero it is the PID exactly. The PID is reset at each episode's start (as the
//!   plant's baseline runner does) and its state is a function of the peaks it was given since:
//!   the checkpoint stores those peaks and a resumed core replays them into a fresh PID.
//! - `sac-lagrangian`: a cost per in-episode step, `1` for a reading that violates the limit,
//!   else `clamp((peak − (limit − cost_margin_c)) / cost_margin_c, 0, 1)` (a smooth near-limit
//!   cost), and a multiplier λ ≥ 0 learned by dual ascent every `lambda_every_steps` steps:
//!   `λ ← max(0, λ + lambda_lr · (mean cost − cost_target))`. SAC learns from `reward − λ·cost`
//!   stored in the replay buffer with the λ of its step: the reward-penalty form of
//!   SAC-Lagrangian, not a separate cost critic.

use serde::{Deserialize, Serialize};

use crate::plant::baselines::{Policy, PolicyInput, PolicyKind};
use crate::plant::runner::make_policy;
use crate::plant::{ActionMap, CoreSetting, SimConfig, ViolationTest};

pub use child_args::Learner;

/// The learners' settings (`[learner]`); each is used by one learner only.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LearnerConfig {
    /// `residual-pid`: the largest residual, operating-point indices (SAC's action 1 adds this
    /// many, rounded). Default 2. 0 is the PID alone.
    pub residual_bound_opps: f64,
    /// `sac-lagrangian`: the width of the near-limit cost band below the limit, K. Default 1.
    pub cost_margin_c: f64,
    /// `sac-lagrangian`: the mean cost per step λ steers towards. Default 0.01.
    pub cost_target: f64,
    /// `sac-lagrangian`: the dual ascent's step size. Default 0.1.
    pub lambda_lr: f64,
    /// `sac-lagrangian`: in-episode steps between λ updates (the mean cost is over these).
    /// Default 100.
    pub lambda_every_steps: u64,
    /// `sac-lagrangian`: λ at the start. Default 0.
    pub lambda_init: f64,
}

impl Default for LearnerConfig {
    fn default() -> Self {
        Self {
            residual_bound_opps: 2.0,
            cost_margin_c: 1.0,
            cost_target: 0.01,
            lambda_lr: 0.1,
            lambda_every_steps: 100,
            lambda_init: 0.0,
        }
    }
}

impl LearnerConfig {
    /// Whether every setting is the default (then a written config leaves `[learner]` out).
    pub fn is_default(&self) -> bool {
        *self == Self::default()
    }

    /// Checks the values the types do not bound.
    pub fn validate(&self) -> anyhow::Result<()> {
        for (key, v, positive) in [
            ("residual_bound_opps", self.residual_bound_opps, false),
            ("cost_margin_c", self.cost_margin_c, true),
            ("cost_target", self.cost_target, false),
            ("lambda_lr", self.lambda_lr, false),
            ("lambda_init", self.lambda_init, false),
        ] {
            if !(v.is_finite() && v >= 0.0) || (positive && v == 0.0) {
                let bound = if positive { "> 0" } else { ">= 0" };
                anyhow::bail!("[learner] {key} = {v}: must be a finite number {bound}");
            }
        }
        if self.lambda_every_steps == 0 {
            anyhow::bail!("[learner] lambda_every_steps = 0: must be at least 1 step");
        }
        Ok(())
    }
}

/// Which learner the core runs, with its settings and (for `residual-pid`) the simulated
/// plant's configuration the PID's power table comes from.
#[derive(Debug, Clone, Default)]
pub struct LearnerSetup {
    /// The learner.
    pub kind: Learner,
    /// Its settings.
    pub cfg: LearnerConfig,
    /// The simulated plant's configuration (`residual-pid` needs it; None on hardware).
    pub pid_plant: Option<Box<SimConfig>>,
}

/// What the learner options carry from one period to the next (in the checkpoint, after the
/// rest of the head; all default for plain SAC, and then not written).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct LearnerVariantState {
    /// `residual-pid`: the peaks the PID was given since it was last reset (its state).
    pub pid_peaks: Vec<f64>,
    /// `sac-lagrangian`: the multiplier λ.
    pub lambda: f64,
    /// `sac-lagrangian`: the costs summed since the last λ update.
    pub cost_sum: f64,
    /// `sac-lagrangian`: the steps since the last λ update.
    pub cost_steps: u64,
}

/// `residual-pid`'s PID with what it needs to act: the plant's limit and table, the bound.
pub struct ResidualPid {
    pid: Box<dyn Policy>,
    bound: f64,
    limit_c: f64,
    num_opps: usize,
    n_cores: usize,
}

impl ResidualPid {
    /// The PID of `setup` (None unless it is `residual-pid` with a simulated plant's config),
    /// for `n_cores` cores of a plant with this limit and table, in the state `peaks` (its
    /// inputs since its last reset, from a checkpoint) leave it in.
    pub fn new(
        setup: &LearnerSetup,
        limit_c: f64,
        num_opps: usize,
        n_cores: usize,
        peaks: &[f64],
    ) -> Option<Self> {
        let sim = match (setup.kind, &setup.pid_plant) {
            (Learner::ResidualPid, Some(sim)) => sim,
            _ => return None,
        };
        let mut r = Self {
            pid: make_policy(PolicyKind::Pid, sim)?,
            bound: setup.cfg.residual_bound_opps,
            limit_c,
            num_opps,
            n_cores,
        };
        let mut out = vec![CoreSetting::SAFE; n_cores];
        for &p in peaks {
            r.pid.act(&r.input(&[p]), &mut out);
        }
        Some(r)
    }

    fn input<'a>(&self, temps_c: &'a [f64]) -> PolicyInput<'a> {
        PolicyInput {
            temps_c,
            limit_c: self.limit_c,
            num_opps: self.num_opps,
        }
    }

    /// Resets the PID (at an episode's start) and forgets its inputs.
    pub fn reset(&mut self, peaks: &mut Vec<f64>) {
        self.pid.reset();
        peaks.clear();
    }

    /// The settings: the PID's on `temps_c` (its peak remembered in `peaks`), each core's
    /// index moved by `round(bound · a)` and clipped to the table.
    pub fn settings(
        &mut self,
        peaks: &mut Vec<f64>,
        temps_c: &[f64],
        a: &[f32],
        out: &mut Vec<CoreSetting>,
    ) {
        out.clear();
        out.resize(self.n_cores, CoreSetting::SAFE);
        self.pid.act(&self.input(temps_c), out);
        peaks.push(crate::plant::peak_c(temps_c));
        let top = self.num_opps.saturating_sub(1) as f64;
        for (s, &ai) in out.iter_mut().zip(a) {
            let moved = s.opp_index as f64 + (self.bound * f64::from(ai.clamp(-1.0, 1.0))).round();
            s.opp_index = moved.clamp(0.0, top) as usize;
        }
    }
}

/// The settings for SAC's action `a` at the reading `temps_c`, into `out`: with `residual`
/// (`residual-pid`'s PID) the PID's setting plus the bounded residual, the reading's peak
/// remembered in `peaks`; else `action`'s mapping of `a` onto `num_opps` operating points.
/// The learners' action mapping, as the controller's core and `bench sac --learner` run it.
pub fn settings(
    residual: Option<&mut ResidualPid>,
    peaks: &mut Vec<f64>,
    action: &ActionMap,
    temps_c: &[f64],
    a: &[f32],
    num_opps: usize,
    out: &mut Vec<CoreSetting>,
) {
    match residual {
        Some(r) => r.settings(peaks, temps_c, a, out),
        None => action.to_settings(a, num_opps, out),
    }
}

/// The reward SAC learns from for a step of reward `reward` whose reading peaked at `peak_c`:
/// for `sac-lagrangian` `reward − λ·cost`, the cost counted and λ stepped in `variant`
/// ([`LearnerVariantState::penalised`]); for the others `reward` itself. As the controller's
/// core and `bench sac --learner` run it.
pub fn learned_reward(
    setup: &LearnerSetup,
    cost_target: Option<f64>,
    variant: &mut LearnerVariantState,
    reward: f64,
    peak_c: f64,
    limit_c: f64,
    violation: ViolationTest,
) -> f64 {
    match setup.kind {
        Learner::SacLagrangian => {
            let l = &setup.cfg;
            let c = cost(peak_c, limit_c, l.cost_margin_c, violation);
            variant.penalised(reward, c, l, cost_target.unwrap_or(l.cost_target))
        }
        Learner::Sac | Learner::ResidualPid => reward,
    }
}

/// `sac-lagrangian`'s cost of a step whose reading peaks at `peak_c`: 1 for a violation, else
/// the near-limit ramp over the `margin_c` below the limit.
pub fn cost(peak_c: f64, limit_c: f64, margin_c: f64, violation: ViolationTest) -> f64 {
    if violation.violates(peak_c, limit_c) {
        1.0
    } else {
        ((peak_c - (limit_c - margin_c)) / margin_c).clamp(0.0, 1.0)
    }
}

impl LearnerVariantState {
    /// A fresh state for `setup` (λ at its initial value).
    pub fn new(setup: &LearnerSetup) -> Self {
        Self {
            lambda: match setup.kind {
                Learner::SacLagrangian => setup.cfg.lambda_init,
                _ => 0.0,
            },
            ..Self::default()
        }
    }

    /// `sac-lagrangian`: the reward SAC learns from for a step of cost `c` (with λ now), then
    /// the cost counted and, every `lambda_every_steps`, λ's dual-ascent step.
    pub fn penalised(&mut self, reward: f64, c: f64, cfg: &LearnerConfig, cost_target: f64) -> f64 {
        let learned = reward - self.lambda * c;
        self.cost_sum += c;
        self.cost_steps += 1;
        if self.cost_steps >= cfg.lambda_every_steps {
            let mean = self.cost_sum / self.cost_steps as f64;
            self.lambda = (self.lambda + cfg.lambda_lr * (mean - cost_target)).max(0.0);
            self.cost_sum = 0.0;
            self.cost_steps = 0;
        }
        learned
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lambda_rises_above_the_target_cost_rate_and_falls_to_zero_at_most_below_it() {
        let cfg = LearnerConfig {
            lambda_every_steps: 10,
            cost_target: 0.1,
            lambda_lr: 0.5,
            ..LearnerConfig::default()
        };
        let mut s = LearnerVariantState::default();
        let mut last = s.lambda;
        for _ in 0..5 {
            for _ in 0..10 {
                s.penalised(1.0, 0.5, &cfg, cfg.cost_target); // cost rate 0.5 > 0.1
            }
            assert!(s.lambda > last, "λ {} did not rise from {last}", s.lambda);
            last = s.lambda;
        }
        assert!((s.lambda - 5.0 * 0.5 * 0.4).abs() < 1e-12);
        let mut falls = 0;
        for _ in 0..20 {
            for _ in 0..10 {
                s.penalised(1.0, 0.0, &cfg, cfg.cost_target); // cost rate 0 < 0.1
            }
            assert!(s.lambda >= 0.0);
            assert!(
                s.lambda < last || s.lambda == 0.0,
                "λ {} from {last}",
                s.lambda
            );
            falls += usize::from(s.lambda < last);
            last = s.lambda;
        }
        assert_eq!(s.lambda, 0.0, "λ ends at 0, never below");
        assert!(falls >= 19);
        // The learned reward is the penalty form: reward − λ·cost with λ before the update.
        s.lambda = 2.0;
        assert_eq!(s.penalised(1.0, 0.25, &cfg, cfg.cost_target), 0.5);
    }

    #[test]
    fn the_cost_is_one_at_a_violation_and_a_ramp_below_the_limit() {
        let t = ViolationTest::AtOrAbove;
        assert_eq!(cost(57.0, 57.0, 1.0, t), 1.0);
        assert_eq!(cost(56.5, 57.0, 1.0, t), 0.5);
        assert_eq!(cost(50.0, 57.0, 1.0, t), 0.0);
    }

    #[test]
    fn bad_learner_settings_are_refused_with_their_key() {
        assert!(LearnerConfig::default().validate().is_ok());
        for (c, key) in [
            (
                LearnerConfig {
                    residual_bound_opps: -1.0,
                    ..LearnerConfig::default()
                },
                "residual_bound_opps",
            ),
            (
                LearnerConfig {
                    cost_margin_c: 0.0,
                    ..LearnerConfig::default()
                },
                "cost_margin_c",
            ),
            (
                LearnerConfig {
                    lambda_every_steps: 0,
                    ..LearnerConfig::default()
                },
                "lambda_every_steps",
            ),
        ] {
            let e = c.validate().unwrap_err().to_string();
            assert!(e.contains(key), "{e}");
        }
    }
}

#[cfg(test)]
mod residual_tests {
    use super::*;

    #[test]
    fn a_pid_rebuilt_from_its_inputs_acts_as_the_one_that_saw_them() {
        let sim = SimConfig::preset(crate::plant::Scenario::Iss);
        let (limit, n_opps, n) = (sim.limit_c, sim.soc.opp_khz.len(), sim.num_managed_cores());
        let setup = LearnerSetup {
            kind: Learner::ResidualPid,
            cfg: LearnerConfig::default(),
            pid_plant: Some(Box::new(sim)),
        };
        let mut a = ResidualPid::new(&setup, limit, n_opps, n, &[]).unwrap();
        let mut peaks = Vec::new();
        let mut out = Vec::new();
        let zero = vec![0.0f32; n];
        for k in 0..50 {
            let t = limit - 1.0 + 0.1 * f64::from(k % 7);
            a.settings(&mut peaks, &[t, t - 3.0], &zero, &mut out);
        }
        let mut b = ResidualPid::new(&setup, limit, n_opps, n, &peaks).unwrap();
        let mut fresh = ResidualPid::new(&setup, limit, n_opps, n, &[]).unwrap();
        let (mut pa, mut pb, mut pf) = (peaks.clone(), peaks.clone(), Vec::new());
        let (mut oa, mut ob, mut of) = (Vec::new(), Vec::new(), Vec::new());
        let mut differs = false;
        for k in 0..20 {
            let t = [limit - 2.5 + 0.2 * f64::from(k % 5)];
            let r = [0.7f32; 64];
            a.settings(&mut pa, &t, &r[..n], &mut oa);
            b.settings(&mut pb, &t, &r[..n], &mut ob);
            fresh.settings(&mut pf, &t, &r[..n], &mut of);
            assert_eq!(oa, ob, "step {k}");
            differs |= oa != of;
        }
        assert!(differs, "the history mattered (the integrator)");
        assert!(oa.iter().all(|s| s.online && s.opp_index < n_opps));
    }
}
