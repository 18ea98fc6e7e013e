//! Twin Q critics, fused: both networks' weights are stacked (`[2, in, out]`) and evaluated
//! with one batched matmul per layer, so the pair costs one kernel per layer instead of two.
//! The target critics are a Polyak-averaged copy of the same buffer.

use tch::Tensor;

use super::flat::{FlatParams, Layout};

/// The pair of Q networks and their targets.
#[derive(Debug)]
pub struct TwinCritic {
    /// Online parameters: per layer (w `[2, in, out]`, b `[2, 1, out]`).
    pub params: FlatParams,
    /// Target parameters (no gradients), same layout.
    pub target: FlatParams,
    n_layers: usize,
}

impl TwinCritic {
    /// Fresh critics (PyTorch's default `Linear` init), targets equal to them.
    pub fn new(obs_dim: usize, act_dim: usize, hidden: &[usize]) -> Self {
        let widths: Vec<i64> = std::iter::once((obs_dim + act_dim) as i64)
            .chain(hidden.iter().map(|&h| h as i64))
            .chain(std::iter::once(1))
            .collect();
        let mut layout = Layout::default();
        for w in widths.windows(2) {
            layout.add(&[2, w[0], w[1]]);
            layout.add(&[2, 1, w[1]]);
        }
        let params = layout.build(|i, _| {
            let bound = 1.0 / (widths[i / 2] as f64).sqrt();
            (-bound, bound)
        });
        let target = params.frozen_copy();
        Self {
            params,
            target,
            n_layers: widths.len() - 1,
        }
    }

    fn run(&self, p: &[Tensor], obs: &Tensor, act: &Tensor) -> Tensor {
        let x = Tensor::cat(&[obs, act], 1);
        let (b, d) = (x.size()[0], x.size()[1]);
        let mut h = x.unsqueeze(0).expand([2, b, d], false);
        for l in 0..self.n_layers {
            h = p[2 * l + 1].baddbmm(&h, &p[2 * l], 1.0, 1.0);
            if l + 1 < self.n_layers {
                h = h.relu();
            }
        }
        h
    }

    /// Q values of both critics, `[2, B, 1]`, with gradients to the online weights.
    pub fn q(&self, obs: &Tensor, act: &Tensor) -> Tensor {
        self.run(&self.params.views(), obs, act)
    }

    /// Q values through weights cut off from autograd: gradients reach the action (and so the
    /// actor) but no critic weight gradient is computed and thrown away.
    pub fn q_input_grad_only(&self, obs: &Tensor, act: &Tensor) -> Tensor {
        self.run(&self.params.detached_views(), obs, act)
    }

    /// Q values of the target critics.
    pub fn q_target(&self, obs: &Tensor, act: &Tensor) -> Tensor {
        self.run(&self.target.views(), obs, act)
    }

    /// Polyak update: target ← (1 − τ) target + τ online, one fused op on the flat buffers.
    pub fn update_target(&mut self, tau: f64) {
        tch::no_grad(|| {
            let _ = self.target.flat.lerp_(&self.params.flat, tau);
        });
    }
}
