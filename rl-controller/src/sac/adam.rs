//! Adam (Kingma & Ba, with PyTorch's defaults β = (0.9, 0.999), ε = 1e-8) on one flat buffer,
//! written out so that its state can be checkpointed (tch's optimiser state is opaque).

use serde::{Deserialize, Serialize};
use tch::Tensor;

use super::flat::{LengthMismatch, copy_into, tensor_to_vec};

/// First moment decay.
pub const BETA1: f64 = 0.9;
/// Second moment decay.
pub const BETA2: f64 = 0.999;
/// Denominator guard.
pub const EPS: f64 = 1e-8;

/// Adam state for one flat parameter buffer.
#[derive(Debug)]
pub struct Adam {
    lr: f64,
    m: Tensor,
    v: Tensor,
    step: u64,
}

/// Adam's state as plain data, for checkpoints.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AdamState {
    /// First moments.
    pub m: Vec<f32>,
    /// Second moments.
    pub v: Vec<f32>,
    /// Steps taken.
    pub step: u64,
}

impl Adam {
    /// Zeroed state for a buffer like `params`.
    pub fn new(params: &Tensor, lr: f64) -> Self {
        Self {
            lr,
            m: params.detach().zeros_like(),
            v: params.detach().zeros_like(),
            step: 0,
        }
    }

    /// One update of `params` (in place) from its gradient `grad`, laid out alike.
    pub fn step(&mut self, params: &mut Tensor, grad: &Tensor) {
        self.step += 1;
        let t = self.step as f64;
        let bc1 = 1.0 - BETA1.powf(t);
        let bc2 = 1.0 - BETA2.powf(t);
        tch::no_grad(|| {
            // m ← β1 m + (1−β1) g ;  v ← β2 v + (1−β2) g² = lerp(v, g², 1−β2)
            let _ = self.m.lerp_(grad, 1.0 - BETA1);
            let _ = self.v.lerp_(&grad.square(), 1.0 - BETA2);
            // p ← p − lr/bc1 · m / (√v/√bc2 + ε), as p + m / denom with
            // denom = −(bc1/lr)(√v/√bc2 + ε): the sign and scale folded into two scalar ops.
            let k = -bc1 / self.lr;
            let mut denom = self.v.sqrt();
            let _ = denom.g_mul_scalar_(k / bc2.sqrt());
            let _ = denom.g_add_scalar_(k * EPS);
            let _ = params.addcdiv_(&self.m, &denom);
        });
    }

    /// Steps taken.
    pub fn steps(&self) -> u64 {
        self.step
    }

    /// The state as plain data.
    pub fn state(&self) -> AdamState {
        AdamState {
            m: tensor_to_vec(&self.m),
            v: tensor_to_vec(&self.v),
            step: self.step,
        }
    }

    /// Restores a state taken from a buffer of the same size.
    pub fn load(&mut self, s: &AdamState) -> Result<(), LengthMismatch> {
        copy_into(&mut self.m, &s.m)?;
        copy_into(&mut self.v, &s.v)?;
        self.step = s.step;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn first_step_moves_each_parameter_by_lr_against_its_gradient() {
        let mut p = Tensor::from_slice(&[1.0f32, -1.0, 0.5]);
        let mut adam = Adam::new(&p, 0.1);
        // loss = 3 p0 − 2 p1 + 0 p2
        let g = Tensor::from_slice(&[3.0f32, -2.0, 0.0]);
        adam.step(&mut p, &g);
        let got = tensor_to_vec(&p);
        assert!((got[0] - 0.9).abs() < 1e-6, "{got:?}");
        assert!((got[1] - -0.9).abs() < 1e-6, "{got:?}");
        assert_eq!(got[2], 0.5, "zero gradient, no move");
    }

    #[test]
    fn matches_the_textbook_update_over_several_steps() {
        let mut p = Tensor::from_slice(&[2.0f32]);
        let mut adam = Adam::new(&p, 0.01);
        let (mut x, mut m, mut v) = (2.0f64, 0.0f64, 0.0f64);
        for t in 1..=5 {
            let g = &p * 2.0;
            adam.step(&mut p, &g);
            let g = 2.0 * x;
            m = BETA1 * m + (1.0 - BETA1) * g;
            v = BETA2 * v + (1.0 - BETA2) * g * g;
            let mh = m / (1.0 - BETA1.powi(t));
            let vh = v / (1.0 - BETA2.powi(t));
            x -= 0.01 * mh / (vh.sqrt() + EPS);
        }
        assert!((f64::from(tensor_to_vec(&p)[0]) - x).abs() < 1e-6);
        assert_eq!(adam.steps(), 5);
    }
}
