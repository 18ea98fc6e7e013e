//! [`SacConfig`]: every hyper-parameter of the learner in one place, defaulting to
//! Stable-Baselines3's SAC (the baseline the paper used).

use serde::{Deserialize, Serialize};

/// How α is governed: `auto` (automatic tuning on log α for the whole run, the paper's RL-only
/// baseline) or `supervised` (starts as `auto`; each applied supervisor decision sets α). The
/// controller's `--mode`, defined with the other command-line values in `child-args`.
pub use child_args::Mode as AlphaMode;

/// Hyper-parameters of SAC. Defaults follow Stable-Baselines3 2.x `SAC` unless noted.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SacConfig {
    /// Adam learning rate for actor, critics and log α (SB3: 3e-4).
    pub learning_rate: f64,
    /// Replay buffer capacity in transitions (SB3: 1e6).
    pub buffer_size: usize,
    /// Transitions collected with random actions before learning starts (SB3: 100).
    pub learning_starts: usize,
    /// Minibatch size (SB3: 256).
    pub batch_size: usize,
    /// Polyak coefficient of the target critics (SB3: 0.005).
    pub tau: f64,
    /// Discount factor (SB3: 0.99).
    pub gamma: f64,
    /// Environment steps between gradient phases (SB3: 1).
    pub train_freq: usize,
    /// Gradient steps per phase (SB3: 1).
    pub gradient_steps: usize,
    /// Hidden layer widths of actor and critics, ReLU (SB3: [256, 256]).
    pub hidden: Vec<usize>,
    /// Initial α in auto mode (SB3 `ent_coef="auto"` starts at 1.0).
    pub initial_alpha: f64,
    /// Target entropy; `None` means −|A| (SB3's default).
    pub target_entropy: Option<f64>,
    /// Lower clamp of the actor's log standard deviation (SB3: −20).
    pub log_std_min: f64,
    /// Upper clamp of the actor's log standard deviation (SB3: 2).
    pub log_std_max: f64,
    /// Smallest α the supervisor may set (ours: 0.01, below every tool's range, so the bound never hides a tool).
    pub alpha_min: f64,
    /// Largest α the supervisor may set (ours: 1.0).
    pub alpha_max: f64,
    /// α of the reset tool (the paper: 0.2).
    pub reset_alpha: f64,
    /// Intra-op threads for libtorch (ours: 1; the paper pins ASTREA to one core).
    pub threads: usize,
}

impl Default for SacConfig {
    fn default() -> Self {
        Self {
            learning_rate: 3e-4,
            buffer_size: 1_000_000,
            learning_starts: 100,
            batch_size: 256,
            tau: 0.005,
            gamma: 0.99,
            train_freq: 1,
            gradient_steps: 1,
            hidden: vec![256, 256],
            initial_alpha: 1.0,
            target_entropy: None,
            log_std_min: -20.0,
            log_std_max: 2.0,
            alpha_min: 0.01,
            alpha_max: 1.0,
            reset_alpha: 0.2,
            threads: 1,
        }
    }
}

/// The widest hidden layer a config may ask for (a 16384 × 16384 layer is already 1 GiB of
/// weights per copy).
pub const MAX_HIDDEN_WIDTH: usize = 16_384;

/// The most hidden layers a config may ask for.
pub const MAX_HIDDEN_LAYERS: usize = 8;

/// The most gradient steps per phase a config may ask for.
pub const MAX_GRADIENT_STEPS: usize = 1_000;

/// A hyper-parameter that cannot work.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("[sac] {field}: {reason}")]
#[expect(missing_docs)]
pub struct SacConfigError {
    pub field: &'static str,
    /// What is wrong.
    pub reason: String,
}

impl SacConfig {
    /// Checks ranges, so a bad config fails at start with the field's name and value.
    pub fn validate(&self) -> Result<(), SacConfigError> {
        self.check_training()?;
        self.check_policy()
    }

    /// The learning's settings: rates, sizes, widths, steps, threads.
    fn check_training(&self) -> Result<(), SacConfigError> {
        let bad = |field, reason: String| Err(SacConfigError { field, reason });
        if !(self.learning_rate.is_finite() && self.learning_rate > 0.0) {
            return bad(
                "learning_rate",
                format!("must be a positive number (got {})", self.learning_rate),
            );
        }
        if self.batch_size == 0 || self.buffer_size < self.batch_size {
            return bad(
                "batch_size",
                format!(
                    "must be at least 1 and at most buffer_size (got {}, buffer_size {})",
                    self.batch_size, self.buffer_size
                ),
            );
        }
        for (field, v) in [("tau", self.tau), ("gamma", self.gamma)] {
            if !(0.0..=1.0).contains(&v) {
                return bad(field, format!("must lie in [0, 1] (got {v})"));
            }
        }
        if self.train_freq == 0 {
            return bad("train_freq", "must be at least 1 (got 0)".to_owned());
        }
        if self.hidden.is_empty()
            || self.hidden.len() > MAX_HIDDEN_LAYERS
            || self
                .hidden
                .iter()
                .any(|w| !(1..=MAX_HIDDEN_WIDTH).contains(w))
        {
            return Err(SacConfigError {
                field: "hidden",
                reason: format!(
                    "{:?}: needs 1 to {MAX_HIDDEN_LAYERS} layers, each 1 to {MAX_HIDDEN_WIDTH} wide",
                    self.hidden
                ),
            });
        }
        if self.gradient_steps > MAX_GRADIENT_STEPS {
            return Err(SacConfigError {
                field: "gradient_steps",
                reason: format!(
                    "{}: must be at most {MAX_GRADIENT_STEPS}",
                    self.gradient_steps
                ),
            });
        }
        // libtorch takes the count as a C int.
        if self.threads == 0 || i32::try_from(self.threads).is_err() {
            return bad(
                "threads",
                format!(
                    "must be at least 1 and at most 2147483647 (got {})",
                    self.threads
                ),
            );
        }
        Ok(())
    }

    /// The policy's settings: α's start, bounds and reset, the target entropy, log σ's range.
    fn check_policy(&self) -> Result<(), SacConfigError> {
        let bad = |field, reason: String| Err(SacConfigError { field, reason });
        if !(self.initial_alpha.is_finite() && self.initial_alpha > 0.0) {
            return bad(
                "initial_alpha",
                format!("must be a positive number (got {})", self.initial_alpha),
            );
        }
        let (lo, hi) = (self.alpha_min, self.alpha_max);
        if !(lo > 0.0 && lo < hi && hi.is_finite()) {
            return bad(
                "alpha_min/alpha_max",
                format!("need 0 < alpha_min < alpha_max (got {lo} and {hi})"),
            );
        }
        if !(lo..=hi).contains(&self.reset_alpha) {
            return bad(
                "reset_alpha",
                format!("must lie inside [{lo}, {hi}] (got {})", self.reset_alpha),
            );
        }
        if let Some(t) = self.target_entropy.filter(|t| !t.is_finite()) {
            return bad(
                "target_entropy",
                format!("must be a finite number (got {t})"),
            );
        }
        // Written so that NaN fails (a NaN compares false).
        if !(self.log_std_min.is_finite()
            && self.log_std_max.is_finite()
            && self.log_std_min < self.log_std_max)
        {
            return bad(
                "log_std_min",
                format!(
                    "must be finite numbers with log_std_min below log_std_max (got {} and {})",
                    self.log_std_min, self.log_std_max
                ),
            );
        }
        Ok(())
    }

    /// About how many bytes the learner and a full replay buffer take for these dimensions:
    /// the actor (weights, gradients and Adam's two moments), both critics and their targets
    /// (the same and a target copy), and the ring's observations, next observations, actions,
    /// rewards and flags, all f32.
    pub fn memory_bytes(&self, obs_dim: usize, act_dim: usize) -> u128 {
        let mlp = |inputs: usize, outputs: usize| -> u128 {
            let mut widths = vec![inputs as u128];
            widths.extend(self.hidden.iter().map(|&w| w as u128));
            widths.push(outputs as u128);
            widths.windows(2).map(|p| p[0] * p[1] + p[1]).sum()
        };
        let actor = mlp(obs_dim, 2 * act_dim);
        let critic = 2 * mlp(obs_dim + act_dim, 1);
        let nets = 4 * actor + 5 * critic;
        let replay = self.buffer_size as u128 * (2 * obs_dim + act_dim + 3) as u128;
        4 * (nets + replay)
    }

    /// Refuses a learner and replay buffer (at these dimensions) larger than `memory_bytes`.
    pub fn check_memory(
        &self,
        obs_dim: usize,
        act_dim: usize,
        memory_bytes: u64,
    ) -> Result<(), SacConfigError> {
        let need = self.memory_bytes(obs_dim, act_dim);
        if need > u128::from(memory_bytes) {
            let gib = |b: u128| b as f64 / (1u128 << 30) as f64;
            return Err(SacConfigError {
                field: "hidden/buffer_size",
                reason: format!(
                    "hidden = {:?} with buffer_size = {} needs about {:.1} GiB, more than this \
                     machine's {:.1} GiB of memory",
                    self.hidden,
                    self.buffer_size,
                    gib(need),
                    gib(u128::from(memory_bytes))
                ),
            });
        }
        Ok(())
    }

    /// The target entropy for an action space of `act_dim` dimensions.
    pub fn target_entropy_for(&self, act_dim: usize) -> f64 {
        self.target_entropy.unwrap_or(-(act_dim as f64))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_sb3s() {
        let c = SacConfig::default();
        assert_eq!(
            (
                c.learning_rate,
                c.batch_size,
                c.tau,
                c.gamma,
                c.learning_starts,
                c.buffer_size
            ),
            (3e-4, 256, 0.005, 0.99, 100, 1_000_000)
        );
        assert_eq!(c.hidden, vec![256, 256]);
        assert_eq!(c.target_entropy_for(15), -15.0);
        assert!(c.validate().is_ok());
    }

    #[test]
    fn bad_settings_name_their_field() {
        let c = SacConfig {
            tau: 2.0,
            ..SacConfig::default()
        };
        assert_eq!(
            c.validate().unwrap_err().to_string(),
            "[sac] tau: must lie in [0, 1] (got 2)"
        );
        let c = SacConfig {
            gamma: f64::NAN,
            ..SacConfig::default()
        };
        assert_eq!(
            c.validate().unwrap_err().to_string(),
            "[sac] gamma: must lie in [0, 1] (got NaN)"
        );
        let c = SacConfig {
            reset_alpha: 5.0,
            ..SacConfig::default()
        };
        assert_eq!(
            c.validate().unwrap_err().to_string(),
            "[sac] reset_alpha: must lie inside [0.01, 1] (got 5)"
        );
        for hidden in [
            vec![],
            vec![100_000_000, 100_000_000],
            vec![0, 8],
            vec![8; 9],
        ] {
            let c = SacConfig {
                hidden,
                ..SacConfig::default()
            };
            let e = c.validate().unwrap_err();
            assert_eq!(e.field, "hidden", "{e}");
        }
        let e = SacConfig {
            gradient_steps: 1001,
            ..SacConfig::default()
        }
        .validate()
        .unwrap_err();
        assert!(
            e.to_string().starts_with("[sac] gradient_steps: 1001"),
            "{e}"
        );
        let toml_err = toml::from_str::<SacConfig>("learning_rat = 1.0").unwrap_err();
        assert!(toml_err.to_string().contains("learning_rat"), "{toml_err}");
    }

    #[test]
    fn the_memory_estimate_counts_the_networks_and_the_ring_by_hand() {
        // hidden [4], obs 3, act 2: actor 3→4→4 = 16 + 20 = 36 values; one critic 5→4→1 =
        // 24 + 5 = 29, two 58; nets 4·36 + 5·58 = 434; ring 10·(6 + 2 + 3) = 110; ×4 bytes.
        let c = SacConfig {
            hidden: vec![4],
            buffer_size: 10,
            ..SacConfig::default()
        };
        assert_eq!(c.memory_bytes(3, 2), 4 * (434 + 110));
        assert!(c.check_memory(3, 2, 4 * 544).is_ok());
        let e = c.check_memory(3, 2, 4 * 543).unwrap_err();
        assert_eq!(e.field, "hidden/buffer_size");
        // The defaults at the largest plant fit in 8 GiB; two layers of 10⁸ need
        // about 4·10¹⁷ bytes, not in a TiB.
        assert!(SacConfig::default().check_memory(50, 16, 8 << 30).is_ok());
        let huge = SacConfig {
            hidden: vec![100_000_000, 100_000_000],
            ..SacConfig::default()
        };
        assert!(huge.check_memory(50, 16, 1 << 40).is_err());
    }
}
