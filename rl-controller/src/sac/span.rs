//! The memory of a contiguous CPU f32 tensor as a Rust slice, for the fused loops (Adam, the
//! written-out backward passes) that libtorch has no single op for.
//!
//! Both functions are `unsafe`: the borrow checker cannot see the aliasing that matters here.
//! A `&mut Tensor` does not make its storage unique (`shallow_clone` and views share storage
//! through `&Tensor`, and libtorch's `*_out` ops write through `&Tensor`), so the caller must
//! promise what the types cannot (the `# Safety` sections). The learner keeps the promise by
//! construction: every parameter, gradient and scratch buffer is a separate allocation made
//! once (`backprop.rs`), only one thread drives it, and a slice never outlives the statement
//! or block that runs the fused loop over it.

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
/// # Safety
/// While the slice lives, nothing writes to `t`'s storage: no libtorch op has `t`, or a tensor
/// sharing its storage (a `shallow_clone`, a view), as its output, and no [`slice_mut`] of that
/// storage is alive.
///
/// # Panics
/// If `t` is not a contiguous CPU f32 tensor (a programming error: the learner allocates
/// all its buffers so).
pub(crate) unsafe fn slice(t: &Tensor) -> &[f32] {
    let (ptr, n) = checked(t);
    // SAFETY: `ptr` addresses `n` initialised f32s owned by `t`'s storage, which outlives the
    // borrow of `t`; the caller promises no write to it while the slice lives.
    unsafe { std::slice::from_raw_parts(ptr, n) }
}

/// `t`'s values, writable.
///
/// # Safety
/// While the slice lives, nothing else reads or writes `t`'s storage: no libtorch op runs on
/// `t` or on any tensor sharing its storage, and no other slice of that storage is alive.
///
/// # Panics
/// As [`slice`].
pub(crate) unsafe fn slice_mut(t: &mut Tensor) -> &mut [f32] {
    let (ptr, n) = checked(t);
    // SAFETY: as in `slice`; the caller promises that this is the only access to the storage
    // while the slice lives, so the mutable slice is unique.
    unsafe { std::slice::from_raw_parts_mut(ptr, n) }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn writes_through_a_slice_are_seen_by_libtorch() {
        let mut t = Tensor::zeros([2, 2], (Kind::Float, Device::Cpu));
        // SAFETY: `t` is this test's own allocation and no op runs while each slice lives.
        unsafe { slice_mut(&mut t)[3] = 5.0 };
        assert_eq!(t.double_value(&[1, 1]), 5.0);
        // SAFETY: as above.
        assert_eq!(unsafe { slice(&t) }, &[0.0, 0.0, 0.0, 5.0]);
    }

    #[test]
    fn a_transposed_view_is_refused() {
        let t = Tensor::zeros([2, 3], (Kind::Float, Device::Cpu));
        assert!(f32_span(&t.tr()).is_none());
        assert!(f32_span(&t.to_kind(Kind::Double)).is_none());
    }
}
