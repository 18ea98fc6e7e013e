//! [`Sac`]: Soft Actor-Critic (Haarnoja et al. 2018) as Stable-Baselines3 implements it, with
//! α settable from outside.
//!
//! One [`Sac::update`] does, in SB3's order: sample actions for the batch's observations; in
//! auto mode step log α on `−log α · (log π + H̄)`; build the critic target under no-grad with
//! the α from *before* that step; step the critics on `½ Σᵢ MSE(Qᵢ, y)`; step the actor on
//! `α log π − minᵢ Qᵢ` with the freshly updated critics (through detached weights, so no critic
//! weight gradient is computed); Polyak-average the targets.
//!
//! Setting α ([`Sac::set_alpha`]) writes log α itself, the tensor both losses read, and freezes
//! tuning: assigning an "α field" would change nothing (the trap SB3 users hit, FACTS).

use tch::{Device, Kind, Reduction, Tensor};

use super::actor::Actor;
use super::adam::Adam;
use super::config::{AlphaMode, SacConfig};
use super::critic::TwinCritic;
use super::replay::Batch;

/// Losses and α of one update.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UpdateStats {
    /// Critic loss.
    pub critic_loss: f64,
    /// Actor loss.
    pub actor_loss: f64,
    /// Entropy-coefficient loss (auto mode only).
    pub alpha_loss: Option<f64>,
    /// α used in this update's losses.
    pub alpha: f64,
}

/// The learner.
#[derive(Debug)]
pub struct Sac {
    cfg: SacConfig,
    obs_dim: usize,
    act_dim: usize,
    /// The policy.
    pub actor: Actor,
    /// The twin critics and their targets.
    pub critic: TwinCritic,
    /// log α, a one-element tensor (its gradient is written out in [`Sac::update`]).
    pub log_alpha: Tensor,
    pub(crate) opt_actor: Adam,
    pub(crate) opt_critic: Adam,
    pub(crate) opt_alpha: Adam,
    mode: AlphaMode,
    tuning_frozen: bool,
    target_entropy: f64,
    updates: u64,
}

impl Sac {
    /// A fresh learner. `cfg` should have passed [`SacConfig::validate`].
    pub fn new(cfg: &SacConfig, obs_dim: usize, act_dim: usize, mode: AlphaMode) -> Self {
        super::alloc::retain_freed_memory();
        let actor = Actor::new(
            obs_dim,
            act_dim,
            &cfg.hidden,
            (cfg.log_std_min, cfg.log_std_max),
        );
        let critic = TwinCritic::new(obs_dim, act_dim, &cfg.hidden);
        let log_alpha = Tensor::from_slice(&[cfg.initial_alpha.ln() as f32]);
        let lr = cfg.learning_rate;
        Self {
            opt_actor: Adam::new(&actor.params.flat, lr),
            opt_critic: Adam::new(&critic.params.flat, lr),
            opt_alpha: Adam::new(&log_alpha, lr),
            cfg: cfg.clone(),
            obs_dim,
            act_dim,
            actor,
            critic,
            log_alpha,
            mode,
            tuning_frozen: false,
            target_entropy: cfg.target_entropy_for(act_dim),
            updates: 0,
        }
    }

    /// The hyper-parameters.
    pub fn config(&self) -> &SacConfig {
        &self.cfg
    }

    /// `(obs_dim, act_dim)`.
    pub fn dims(&self) -> (usize, usize) {
        (self.obs_dim, self.act_dim)
    }

    /// The α mode.
    pub fn mode(&self) -> AlphaMode {
        self.mode
    }

    /// The α the losses use now.
    pub fn alpha(&self) -> f64 {
        self.log_alpha.double_value(&[0]).exp()
    }

    /// Whether automatic tuning has been frozen by a supervisor decision.
    pub fn tuning_frozen(&self) -> bool {
        self.tuning_frozen
    }

    /// Updates done.
    pub fn updates(&self) -> u64 {
        self.updates
    }

    /// Sets α from outside (a validated supervisor decision): writes log α and freezes tuning.
    /// The caller clamps to `[alpha_min, alpha_max]`; this clamps again, defensively.
    pub fn set_alpha(&mut self, alpha: f64) {
        let a = alpha.clamp(self.cfg.alpha_min, self.cfg.alpha_max);
        tch::no_grad(|| {
            let _ = self.log_alpha.fill_(a.ln());
        });
        self.tuning_frozen = true;
    }

    /// Restores the tuning flag and counters (checkpoint resume).
    pub(crate) fn restore_flags(&mut self, tuning_frozen: bool, updates: u64) {
        self.tuning_frozen = tuning_frozen;
        self.updates = updates;
    }

    /// One action for one observation, without gradients: stochastic (training) or the mean.
    pub fn act(&self, obs: &[f32], deterministic: bool) -> Vec<f32> {
        tch::no_grad(|| {
            let o = Tensor::from_slice(obs).view([1, obs.len() as i64]);
            let a = if deterministic {
                self.actor.deterministic(&o)
            } else {
                let eps = Tensor::randn([1, self.act_dim as i64], (Kind::Float, Device::Cpu));
                self.actor.sample_action(&o, &eps)
            };
            Vec::<f32>::try_from(a.view([-1])).unwrap_or_else(|_| vec![0.0; self.act_dim])
        })
    }

    /// One gradient step on `batch`, with fresh noise.
    pub fn update(&mut self, batch: &Batch) -> UpdateStats {
        let shape = [batch.obs.size()[0], self.act_dim as i64];
        let eps_pi = Tensor::randn(shape, (Kind::Float, Device::Cpu));
        let eps_next = Tensor::randn(shape, (Kind::Float, Device::Cpu));
        self.update_with_noise(batch, &eps_pi, &eps_next)
    }

    /// One gradient step with the given policy noise (for the batch and for the next states):
    /// deterministic, so tests can check it against hand-computed numbers.
    pub fn update_with_noise(
        &mut self,
        batch: &Batch,
        eps_pi: &Tensor,
        eps_next: &Tensor,
    ) -> UpdateStats {
        let tuning = self.mode == AlphaMode::Auto || !self.tuning_frozen;
        // α from before this update's own α step, in both losses (SB3's order). A plain
        // scalar: the losses never differentiate through it.
        let log_alpha = self.log_alpha.double_value(&[0]);
        let alpha = log_alpha.exp();

        let (a_pi, logp_pi) = self.actor.sample(&batch.obs, eps_pi);

        // α loss −log α · mean(log π + H̄): its gradient −mean(log π + H̄) is written out,
        // so no graph is built for a one-element parameter.
        let alpha_loss = if tuning {
            let grad = (logp_pi.detach().mean(Kind::Float) + self.target_entropy).neg();
            let g = grad.double_value(&[]);
            self.opt_alpha.step(&mut self.log_alpha, &grad.view([1]));
            Some(log_alpha * g)
        } else {
            None
        };

        let y = tch::no_grad(|| {
            let (a_next, logp_next) = self.actor.sample(&batch.next_obs, eps_next);
            let (q1, q2) = self.critic.q_target(&batch.next_obs, &a_next);
            let soft = q1.min_other(&q2) - logp_next.unsqueeze(1) * alpha;
            // y = r + γ (1 − terminated) soft
            let not_done = (-&batch.terminated + 1.0) * self.cfg.gamma;
            soft * not_done + &batch.reward
        });

        // ½ Σᵢ MSE(Qᵢ, y)
        let (q1, q2) = self.critic.q(&batch.obs, &batch.act);
        let critic_loss =
            (q1.mse_loss(&y, Reduction::Mean) + q2.mse_loss(&y, Reduction::Mean)) * 0.5;
        let grads = self.critic.params.grads(&critic_loss);
        self.opt_critic
            .step_parts(&mut self.critic.params.flat, &grads);

        let (q1, q2) = self.critic.q_input_grad_only(&batch.obs, &a_pi);
        let q_pi = q1.min_other(&q2).squeeze_dim(1);
        let actor_loss = (logp_pi * alpha - q_pi).mean(Kind::Float);
        let grads = self.actor.params.grads(&actor_loss);
        self.opt_actor
            .step_parts(&mut self.actor.params.flat, &grads);

        self.critic.update_target(self.cfg.tau);
        self.updates += 1;
        UpdateStats {
            critic_loss: critic_loss.double_value(&[]),
            actor_loss: actor_loss.double_value(&[]),
            alpha_loss,
            alpha,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sac::ReplayBuffer;
    use crate::sac::flat::tensor_to_vec;

    const LR: f64 = 3e-4;
    /// log π of the zero action under N(0, 1) squashed by tanh.
    fn logp0() -> f64 {
        -0.5 * (2.0 * std::f64::consts::PI).ln() - (1.0f64 + 1e-6).ln()
    }

    /// obs 1, act 1, no hidden layer; actor all zeros (mean 0, std 1); critics Q₁ ≡ 1, Q₂ ≡ 2.
    fn tiny(mode: AlphaMode) -> Sac {
        let cfg = SacConfig {
            hidden: vec![],
            ..SacConfig::default()
        };
        let mut sac = Sac::new(&cfg, 1, 1, mode);
        sac.actor.params.load(&[0.0; 4]).unwrap();
        let critic = [0.0, 0.0, 0.0, 0.0, 1.0, 2.0];
        sac.critic.params.load(&critic).unwrap();
        sac.critic.target.load(&critic).unwrap();
        sac
    }

    fn batch(obs: f32, act: f32, reward: f32, next: f32, terminated: f32) -> Batch {
        let t = |v: f32| Tensor::from_slice(&[v]).view([1, 1]);
        Batch {
            obs: t(obs),
            act: t(act),
            reward: t(reward),
            next_obs: t(next),
            terminated: t(terminated),
        }
    }

    fn zeros(n: i64) -> Tensor {
        Tensor::zeros([n, 1], (Kind::Float, Device::Cpu))
    }

    fn close(a: f64, b: f64, tol: f64) -> bool {
        (a - b).abs() <= tol
    }

    #[test]
    fn one_update_matches_hand_computed_numbers() {
        let mut sac = tiny(AlphaMode::Auto);
        let s = sac.update_with_noise(&batch(0.5, 0.2, 1.0, 0.3, 0.0), &zeros(1), &zeros(1));
        let lp = logp0();
        // Target: y = r + γ (min(Q₁, Q₂) − α log π') with α = 1 before its own update.
        let y = 1.0 + 0.99 * (1.0 - lp);
        assert!(
            close(
                s.critic_loss,
                0.5 * ((1.0 - y).powi(2) + (2.0 - y).powi(2)),
                1e-5
            ),
            "{s:?}"
        );
        assert_eq!(s.alpha, 1.0);
        // α loss is −log α · (log π + H̄) = 0 at log α = 0; its gradient 1 − log π > 0, so
        // Adam's first step moves log α by −lr.
        assert!(close(s.alpha_loss.unwrap(), 0.0, 1e-9));
        assert!(close(sac.log_alpha.double_value(&[0]), -LR, 1e-9));
        // Every critic gradient is negative (Qᵢ < y, inputs positive): each weight and bias
        // moves by +lr. The actor then sees min Q = 1 + lr + lr·0.5 at action 0.
        let c = tensor_to_vec(&sac.critic.params.flat);
        let want = [LR, LR, LR, LR, 1.0 + LR, 2.0 + LR];
        for (got, want) in c.iter().zip(want) {
            assert!(close(f64::from(*got), want, 1e-7), "critic {c:?}");
        }
        assert!(close(s.actor_loss, lp - (1.0 + 1.5 * LR), 1e-5), "{s:?}");
        // Actor gradients: log-std terms −1 (and −0.5 on its weight), mean terms −lr·(…) < 0:
        // all four parameters move by +lr.
        for got in tensor_to_vec(&sac.actor.params.flat) {
            assert!(close(f64::from(got), LR, 1e-7), "actor moved by {got}");
        }
        // Polyak: target ← 0.995 target + 0.005 online.
        let t = tensor_to_vec(&sac.critic.target.flat);
        assert!(
            close(f64::from(t[4]), 1.0 + 0.005 * LR, 1e-7),
            "target {t:?}"
        );
    }

    #[test]
    fn setting_alpha_changes_the_alpha_in_both_losses_and_freezes_tuning() {
        for alpha in [0.05, 0.8] {
            let mut sac = tiny(AlphaMode::Supervised);
            sac.set_alpha(alpha);
            assert!(sac.tuning_frozen());
            let s = sac.update_with_noise(&batch(0.5, 0.2, 1.0, 0.3, 0.0), &zeros(1), &zeros(1));
            let lp = logp0();
            let y = 1.0 + 0.99 * (1.0 - alpha * lp);
            assert!(close(s.alpha, alpha, 1e-6));
            assert!(
                close(
                    s.critic_loss,
                    0.5 * ((1.0 - y).powi(2) + (2.0 - y).powi(2)),
                    1e-5
                ),
                "α {alpha}: {s:?}"
            );
            assert!(
                close(s.actor_loss, alpha * lp - (1.0 + 1.5 * LR), 1e-5),
                "α {alpha}: {s:?}"
            );
            assert_eq!(s.alpha_loss, None, "tuning must be frozen");
            assert!(
                close(sac.alpha(), alpha, 1e-6),
                "α drifted to {}",
                sac.alpha()
            );
        }
    }

    #[test]
    fn supervised_mode_tunes_until_the_first_decision() {
        let mut sac = tiny(AlphaMode::Supervised);
        let s = sac.update_with_noise(&batch(0.5, 0.2, 1.0, 0.3, 0.0), &zeros(1), &zeros(1));
        assert!(s.alpha_loss.is_some());
        assert!(sac.alpha() < 1.0);
    }

    #[test]
    fn terminated_stops_the_bootstrap_and_truncated_does_not() {
        let mut replay = ReplayBuffer::new(4, 1, 1);
        replay.push(&[0.5], &[0.2], 1.0, &[0.3], true, false);
        replay.push(&[0.5], &[0.2], 1.0, &[0.3], false, true);
        let b = replay.gather(&[0, 1]);
        let mut sac = tiny(AlphaMode::Auto);
        let s = sac.update_with_noise(&b, &zeros(2), &zeros(2));
        let y_term = 1.0;
        let y_trunc = 1.0 + 0.99 * (1.0 - logp0());
        let mse = |q: f64| ((q - y_term).powi(2) + (q - y_trunc).powi(2)) / 2.0;
        assert!(
            close(s.critic_loss, 0.5 * (mse(1.0) + mse(2.0)), 1e-5),
            "{s:?}"
        );
    }
}
