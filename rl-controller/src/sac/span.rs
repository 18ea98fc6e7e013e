//! The memory of a contiguous CPU f32 tensor as a Rust slice, for the fused loops (Adam, the
//! written-out backward passes) that libtorch has no single op for.
//!
//! Contract for every caller: while a slice lives, no libtorch op runs on its storage (none
//! runs concurrently here: one thread drives the learner), and a mutable slice is never taken
//! on a tensor that shares storage with another live slice. The learner's scratch tensors are
//! separate allocations, which is what makes this easy to keep.

use tch::{Device, Kind, Tensor};

/// Pointer and length of `t` if it is a defined, contiguous CPU f32 tensor.
pub(crate) fn f32_span(t: &Tensor) -> Option<(*mut f32, usize)> {
    let ok =
        t.defined() && t.kind() == Kind::Float && t.device() == Device::Cpu && t.is_contiguous();
    ok.then(|| (t.data_ptr().cast::<f32>(), t.numel()))
}

fn checked(t: &Tensor) -> (*mut f32, usize) {
    match f32_span(t) {
        Some(span) => span,
        None => panic!(
            "expected a contiguous CPU f32 tensor, got {:?} {:?} of shape {:?}",
            t.kind(),
            t.device(),
            t.size()
        ),
    }
}

/// `t`'s values, read-only.
///
/// # Panics
/// If `t` is not a contiguous CPU f32 tensor (a programming error: the learner allocates
/// all its buffers so).
pub(crate) fn slice(t: &Tensor) -> &[f32] {
    let (ptr, n) = checked(t);
    // SAFETY: `ptr` addresses `n` initialised f32s owned by `t`'s storage, which outlives the
    // borrow of `t`; the module contract rules out writes to it while the slice lives.
    unsafe { std::slice::from_raw_parts(ptr, n) }
}

/// `t`'s values, writable.
///
/// # Panics
/// As [`slice`].
pub(crate) fn slice_mut(t: &mut Tensor) -> &mut [f32] {
    let (ptr, n) = checked(t);
    // SAFETY: as in `slice`; the module contract rules out any other live slice of this
    // storage, so the mutable slice is unique.
    unsafe { std::slice::from_raw_parts_mut(ptr, n) }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn writes_through_a_slice_are_seen_by_libtorch() {
        let mut t = Tensor::zeros([2, 2], (Kind::Float, Device::Cpu));
        slice_mut(&mut t)[3] = 5.0;
        assert_eq!(t.double_value(&[1, 1]), 5.0);
        assert_eq!(slice(&t), &[0.0, 0.0, 0.0, 5.0]);
    }

    #[test]
    fn a_transposed_view_is_refused() {
        let t = Tensor::zeros([2, 3], (Kind::Float, Device::Cpu));
        assert!(f32_span(&t.tr()).is_none());
        assert!(f32_span(&t.to_kind(Kind::Double)).is_none());
    }
}
