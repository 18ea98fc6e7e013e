//! Parameters of one network kept in a single flat leaf tensor, with each weight a view into it.
//!
//! One leaf per network means one gradient buffer, one Adam update, one Polyak update and one
//! zeroing per step instead of one per layer, and a checkpoint is one `Vec<f32>` per network.

use tch::{Device, Kind, Tensor};

/// Shape and offset of one parameter inside the flat buffer.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Slot {
    /// Offset in elements.
    pub offset: i64,
    /// Shape.
    pub shape: Vec<i64>,
}

impl Slot {
    fn numel(&self) -> i64 {
        self.shape.iter().product()
    }
}

/// A flat, gradient-tracking parameter buffer and the layout of its views.
#[derive(Debug)]
pub struct FlatParams {
    /// The leaf tensor (1-D, f32).
    pub flat: Tensor,
    slots: Vec<Slot>,
}

/// Builds the layout of a [`FlatParams`].
#[derive(Debug, Default)]
pub struct Layout {
    slots: Vec<Slot>,
    total: i64,
}

impl Layout {
    /// Adds a parameter of `shape`; returns its index.
    pub fn add(&mut self, shape: &[i64]) -> usize {
        let slot = Slot {
            offset: self.total,
            shape: shape.to_vec(),
        };
        self.total += slot.numel();
        self.slots.push(slot);
        self.slots.len() - 1
    }

    /// Total elements.
    pub fn numel(&self) -> i64 {
        self.total
    }

    /// Allocates the buffer, filling each parameter by `init(index, shape) -> (low, high)` as
    /// a uniform draw (PyTorch's default `Linear` init is U(−1/√fan_in, 1/√fan_in)).
    pub fn build(self, init: impl Fn(usize, &[i64]) -> (f64, f64)) -> FlatParams {
        let flat = Tensor::zeros([self.total], (Kind::Float, Device::Cpu));
        for (i, s) in self.slots.iter().enumerate() {
            let (lo, hi) = init(i, &s.shape);
            let _ = flat.narrow(0, s.offset, s.numel()).uniform_(lo, hi);
        }
        FlatParams {
            flat: flat.set_requires_grad(true),
            slots: self.slots,
        }
    }
}

impl FlatParams {
    /// A view of parameter `i`, part of the autograd graph of the flat leaf.
    pub fn view(&self, i: usize) -> Tensor {
        let s = &self.slots[i];
        self.flat
            .narrow(0, s.offset, s.numel())
            .view(s.shape.as_slice())
    }

    /// Views of every parameter, in insertion order.
    pub fn views(&self) -> Vec<Tensor> {
        (0..self.slots.len()).map(|i| self.view(i)).collect()
    }

    /// Views of every parameter cut off from autograd (no weight gradients are computed
    /// through them: used where only input gradients are wanted).
    pub fn detached_views(&self) -> Vec<Tensor> {
        let flat = self.flat.detach();
        self.slots
            .iter()
            .map(|s| flat.narrow(0, s.offset, s.numel()).view(s.shape.as_slice()))
            .collect()
    }

    /// Number of scalar parameters.
    pub fn numel(&self) -> i64 {
        self.flat.numel() as i64
    }

    /// An independent copy with gradients off (for target networks).
    pub fn frozen_copy(&self) -> FlatParams {
        FlatParams {
            flat: self.flat.detach().copy(),
            slots: self.slots.clone(),
        }
    }

    /// The values, for checkpoints.
    pub fn to_vec(&self) -> Vec<f32> {
        tensor_to_vec(&self.flat)
    }

    /// Overwrites the values from a checkpoint; the length must match.
    pub fn load(&mut self, values: &[f32]) -> Result<(), LengthMismatch> {
        copy_into(&mut self.flat, values)
    }
}

/// A checkpointed buffer whose length differs from the network's.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("parameter buffer holds {expected} values, the checkpoint {found}")]
pub struct LengthMismatch {
    /// Length of the live buffer.
    pub expected: usize,
    /// Length in the checkpoint.
    pub found: usize,
}

/// Copies a 1-D f32 tensor out.
pub fn tensor_to_vec(t: &Tensor) -> Vec<f32> {
    let t = t.detach().to_kind(Kind::Float).contiguous();
    let n = t.numel();
    let mut out = vec![0f32; n];
    t.copy_data(&mut out, n);
    out
}

/// Copies values into a 1-D tensor in place (outside autograd).
pub fn copy_into(t: &mut Tensor, values: &[f32]) -> Result<(), LengthMismatch> {
    if t.numel() != values.len() {
        return Err(LengthMismatch {
            expected: t.numel(),
            found: values.len(),
        });
    }
    tch::no_grad(|| t.copy_(&Tensor::from_slice(values)));
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn views_share_the_flat_buffer_and_its_gradient() {
        let mut layout = Layout::default();
        let w = layout.add(&[2, 3]);
        let b = layout.add(&[3]);
        let p = layout.build(|_, _| (1.0, 1.0));
        assert_eq!(p.numel(), 9);
        let x = Tensor::from_slice(&[1.0f32, 2.0]).view([1, 2]);
        let y = x.matmul(&p.view(w)) + p.view(b);
        y.sum(Kind::Float).backward();
        // d/dw = x broadcast, d/db = 1.
        assert_eq!(
            tensor_to_vec(&p.flat.grad()),
            vec![1., 1., 1., 2., 2., 2., 1., 1., 1.]
        );
    }

    #[test]
    fn detached_views_do_not_collect_gradients() {
        let mut layout = Layout::default();
        let w = layout.add(&[1]);
        let p = layout.build(|_, _| (2.0, 2.0));
        let x = Tensor::from_slice(&[3.0f32]).set_requires_grad(true);
        let y = &x * &p.detached_views()[w];
        y.sum(Kind::Float).backward();
        assert!(!p.flat.grad().defined());
        assert_eq!(tensor_to_vec(&x.grad()), vec![2.0]);
    }

    #[test]
    fn load_checks_the_length() {
        let mut layout = Layout::default();
        layout.add(&[2]);
        let mut p = layout.build(|_, _| (0.0, 0.0));
        assert!(p.load(&[1.0, 2.0]).is_ok());
        assert_eq!(p.to_vec(), vec![1.0, 2.0]);
        assert_eq!(
            p.load(&[1.0]),
            Err(LengthMismatch {
                expected: 2,
                found: 1
            })
        );
    }
}
