//! The actor: an MLP from observation to the mean and log standard deviation of a Gaussian,
//! squashed by tanh into [−1, 1] (SB3's `SquashedDiagGaussianDistribution`).

use tch::{Kind, Tensor};

use super::flat::{FlatParams, Layout};

/// ln(2π)/2.
pub(crate) const HALF_LN_2PI: f64 = 0.918_938_533_204_672_8;
/// SB3's guard inside log(1 − tanh²(u) + ε).
pub(crate) const SQUASH_EPS: f64 = 1e-6;

/// Squashed-Gaussian policy network.
#[derive(Debug)]
pub struct Actor {
    /// Weights and biases: per hidden layer (w, b), then a fused head producing
    /// `[mean | log_std]` (2·act_dim outputs).
    pub params: FlatParams,
    n_hidden: usize,
    act_dim: i64,
    log_std_min: f64,
    log_std_max: f64,
}

impl Actor {
    /// A freshly initialised actor (PyTorch's default `Linear` init).
    pub fn new(obs_dim: usize, act_dim: usize, hidden: &[usize], log_std: (f64, f64)) -> Self {
        let mut layout = Layout::default();
        let mut fan_in = obs_dim as i64;
        for &h in hidden {
            layout.add(&[fan_in, h as i64]);
            layout.add(&[h as i64]);
            fan_in = h as i64;
        }
        layout.add(&[fan_in, 2 * act_dim as i64]);
        layout.add(&[2 * act_dim as i64]);
        let fan_ins: Vec<i64> = std::iter::once(obs_dim as i64)
            .chain(hidden.iter().map(|&h| h as i64))
            .collect();
        let params = layout.build(|i, _| {
            let bound = 1.0 / (fan_ins[i / 2] as f64).sqrt();
            (-bound, bound)
        });
        Self {
            params,
            n_hidden: hidden.len(),
            act_dim: act_dim as i64,
            log_std_min: log_std.0,
            log_std_max: log_std.1,
        }
    }

    /// Mean and clamped log standard deviation, each `[B, act_dim]`.
    pub fn forward(&self, obs: &Tensor) -> (Tensor, Tensor) {
        let p = self.params.views();
        let mut x = obs.shallow_clone();
        for l in 0..self.n_hidden {
            x = p[2 * l + 1].addmm(&x, &p[2 * l]);
            // In place: ReLU's backward needs only its output.
            let _ = x.relu_();
        }
        let head = p[2 * self.n_hidden + 1].addmm(&x, &p[2 * self.n_hidden]);
        let mean = head.narrow(1, 0, self.act_dim);
        let log_std = head
            .narrow(1, self.act_dim, self.act_dim)
            .clamp(self.log_std_min, self.log_std_max);
        (mean, log_std)
    }

    /// A reparameterised sample `tanh(mean + std·eps)` and its log-probability `[B]`, for the
    /// given standard-normal noise `eps` (`[B, act_dim]`).
    pub fn sample(&self, obs: &Tensor, eps: &Tensor) -> (Tensor, Tensor) {
        let (mean, log_std) = self.forward(obs);
        let u = &mean + log_std.exp() * eps;
        let action = u.tanh();
        // log N(u; mean, std) = −eps²/2 − log std − ln(2π)/2, summed over dimensions,
        // minus the log-determinant of the tanh squash.
        let gauss =
            (eps.square() * -0.5 - &log_std - HALF_LN_2PI).sum_dim_intlist(1, false, Kind::Float);
        let squash = (-action.square() + (1.0 + SQUASH_EPS))
            .log()
            .sum_dim_intlist(1, false, Kind::Float);
        (action, gauss - squash)
    }

    /// A sample `tanh(mean + std·eps)` without its log-probability (acting, not learning).
    pub fn sample_action(&self, obs: &Tensor, eps: &Tensor) -> Tensor {
        let (mean, log_std) = self.forward(obs);
        (mean + log_std.exp() * eps).tanh()
    }

    /// The deterministic action `tanh(mean)`.
    pub fn deterministic(&self, obs: &Tensor) -> Tensor {
        self.forward(obs).0.tanh()
    }

    /// Hidden layers.
    pub fn hidden_layers(&self) -> usize {
        self.n_hidden
    }

    /// The clamp on the log standard deviation.
    pub fn log_std_bounds(&self) -> (f64, f64) {
        (self.log_std_min, self.log_std_max)
    }

    /// Action dimensions.
    pub fn act_dim(&self) -> usize {
        self.act_dim as usize
    }
}
