//! The learner's matrix products: `dst = op(a)·op(b)` (or `dst += …`) on the memory of the
//! learner's own tensors, by the [`gemm`] crate, or by libtorch's MKL under `--kernels native`
//! where the CPU has AVX-512 (`kernels.rs` chooses).
//!
//! Why not always libtorch: on an AVX2 machine (the 2-core AMD EPYC of the project's
//! benchmarks) MKL's products at the update's shapes run at 80–88 GFLOP/s where every side is
//! 48 or more, but at 21–40 GFLOP/s where one side is the action's 15 or the head's 30 columns,
//! and with β = 0 it first scales the output by zero in a separate pass; `gemm` runs those
//! small-sided products at 73–80 GFLOP/s and writes the output once (the comparison is in
//! `docs/learner.md`). `gemm` has its AVX-512 kernels only on nightly Rust, so where the CPU has
//! AVX-512, MKL's AVX-512 kernels stay faster: `--kernels native` takes them there. The
//! default, `--kernels portable`, takes `gemm` on every CPU, so that a seed gives one run on
//! every x86-64 CPU with AVX2 and FMA (`gemm`'s k-blocking, which would depend on the L1
//! cache, is one block for the learner's inner dimensions up to 512). The choice never
//! depends on timing.
//!
//! Both compute the same products; they round differently in the last bits (the learner's
//! tests check the update against autograd to a relative 1e-5).

use tch::{Kind, Tensor};

/// Whether an operand is used as stored or transposed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Op {
    /// As stored.
    N,
    /// Transposed.
    T,
}

/// Which implementation computes the products.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Backend {
    /// The `gemm` crate (AVX2/FMA, NEON, scalar).
    Gemm,
    /// libtorch's `mm_out`/`addmm_` (MKL on x86-64).
    Libtorch,
}

impl Backend {
    /// A short name for benchmarks' output.
    pub fn name(self) -> &'static str {
        match self {
            Backend::Gemm => "gemm",
            Backend::Libtorch => "libtorch",
        }
    }
}

/// A 2-D f32 CPU tensor's memory as a strided matrix.
#[derive(Debug, Clone, Copy)]
struct Matrix {
    ptr: *mut f32,
    rows: usize,
    cols: usize,
    row_stride: isize,
    col_stride: isize,
}

// SAFETY: a `Matrix` is an address and a layout, never dereferenced except by the `unsafe`
// functions whose callers promise that the memory is live and not accessed concurrently
// (`mm`, `Mat`'s slices); moving one to another thread, with the learner that owns the
// tensor it addresses (tch's `Tensor` is `Send`), changes none of that.
unsafe impl Send for Matrix {}

impl Matrix {
    fn of(t: &Tensor, op: Op) -> Matrix {
        assert!(
            t.kind() == Kind::Float && t.dim() == 2 && t.device() == tch::Device::Cpu,
            "a matrix product needs 2-D CPU f32 operands, got {:?} {:?}",
            t.kind(),
            t.size()
        );
        let (size, stride) = (t.size(), t.stride());
        Matrix {
            ptr: t.data_ptr().cast::<f32>(),
            rows: size[0] as usize,
            cols: size[1] as usize,
            row_stride: stride[0] as isize,
            col_stride: stride[1] as isize,
        }
        .op(op)
    }

    fn op(self, op: Op) -> Matrix {
        match op {
            Op::N => self,
            Op::T => Matrix {
                rows: self.cols,
                cols: self.rows,
                row_stride: self.col_stride,
                col_stride: self.row_stride,
                ..self
            },
        }
    }

    /// Whether the elements are stored row after row with no gap (a one-column matrix whose
    /// rows are adjacent counts, whatever its column stride).
    fn is_dense(&self) -> bool {
        (self.col_stride == 1 || self.cols <= 1)
            && (self.row_stride == self.cols as isize || self.rows <= 1)
    }
}

/// A 2-D f32 CPU tensor with its memory's address, sizes and strides read once, so that a
/// product or a fused loop on it asks libtorch nothing (each question is a call across the C
/// boundary, and a view or a `size()` an allocation). The learner's buffers, its parameters'
/// views among them, keep their memory for the learner's life: they are only ever written in
/// place.
#[derive(Debug)]
pub(crate) struct Mat {
    m: Matrix,
    /// The tensor, for libtorch's ops on it (None: a row block cut for `gemm` only).
    tensor: Option<Tensor>,
}

impl Mat {
    /// The matrix of `t`, a 2-D CPU f32 tensor (which it keeps alive).
    ///
    /// # Panics
    /// If `t` is not a 2-D CPU f32 tensor (a programming error).
    pub(crate) fn new(t: Tensor) -> Mat {
        Mat {
            m: Matrix::of(&t, Op::N),
            tensor: Some(t),
        }
    }

    /// Rows.
    pub(crate) fn rows(&self) -> usize {
        self.m.rows
    }

    /// Its first `rows` rows: a view of the same memory, with the tensor's view for libtorch's
    /// products only when `backend` is libtorch (a view costs a dispatched op).
    ///
    /// # Panics
    /// If there are fewer rows.
    pub(crate) fn top(&self, rows: usize, backend: Backend) -> Mat {
        assert!(rows <= self.m.rows, "{rows} of {} rows", self.m.rows);
        let tensor = match backend {
            Backend::Libtorch => Some(self.tensor().narrow(0, 0, rows as i64)),
            Backend::Gemm => None,
        };
        Mat {
            m: Matrix { rows, ..self.m },
            tensor,
        }
    }

    /// The tensor.
    ///
    /// # Panics
    /// On a row block cut for `gemm` only ([`Mat::top`]).
    pub(crate) fn tensor(&self) -> &Tensor {
        match &self.tensor {
            Some(t) => t,
            None => panic!("a row block cut for gemm has no tensor"),
        }
    }

    /// The tensor, for an in-place op.
    ///
    /// # Panics
    /// As [`Mat::tensor`].
    pub(crate) fn tensor_mut(&mut self) -> &mut Tensor {
        match &mut self.tensor {
            Some(t) => t,
            None => panic!("a row block cut for gemm has no tensor"),
        }
    }

    fn dense_len(&self) -> usize {
        assert!(
            self.m.is_dense(),
            "expected a dense matrix, got [{}, {}] with strides ({}, {})",
            self.m.rows,
            self.m.cols,
            self.m.row_stride,
            self.m.col_stride
        );
        self.m.rows * self.m.cols
    }

    /// The values, row after row, read-only.
    ///
    /// # Safety
    /// As [`super::span::Span::slice`]: while the slice lives, nothing writes to this memory.
    ///
    /// # Panics
    /// If the matrix is not dense (a transposed view, a column block).
    pub(crate) unsafe fn slice(&self) -> &[f32] {
        let n = self.dense_len();
        // SAFETY: `ptr` addresses the `n` initialised f32s of a live tensor (kept alive by
        // this `Mat`, or by the `Mat` it was cut from, which the learner keeps); the caller
        // promises no write to them while the slice lives.
        unsafe { std::slice::from_raw_parts(self.m.ptr, n) }
    }

    /// The values, row after row, writable. Through `&self`, as libtorch's `*_out` ops write
    /// through `&Tensor`: the learner's buffers are reached through shared borrows of the
    /// structures that hold them.
    ///
    /// # Safety
    /// As [`super::span::Span::slice_mut`]: while the slice lives, nothing else reads or writes this
    /// memory (no other slice of it, no libtorch op, no product).
    ///
    /// # Panics
    /// As [`Mat::slice`].
    #[expect(
        clippy::mut_from_ref,
        reason = "the caller promises the exclusive access (# Safety)"
    )]
    pub(crate) unsafe fn slice_mut(&self) -> &mut [f32] {
        let n = self.dense_len();
        // SAFETY: as in `slice`; the caller promises that this is the only access to the
        // memory while the slice lives, so the mutable slice is unique.
        unsafe { std::slice::from_raw_parts_mut(self.m.ptr, n) }
    }
}

/// `dst = op_a(a)·op_b(b)`, or `dst += …` when `accumulate`.
///
/// # Safety
/// `dst`'s memory must not overlap `a`'s or `b`'s, and no other access to any of the three may
/// run during the call (the learner's buffers are separate allocations driven by one thread:
/// `span.rs`).
///
/// # Panics
/// If an operand is not a 2-D CPU f32 tensor or the shapes do not fit (a programming error).
pub unsafe fn mm(
    backend: Backend,
    dst: &Tensor,
    a: &Tensor,
    op_a: Op,
    b: &Tensor,
    op_b: Op,
    accumulate: bool,
) {
    if backend == Backend::Libtorch {
        libtorch_mm(dst, a, op_a, b, op_b, accumulate);
        return;
    }
    let (d, a, b) = (
        Matrix::of(dst, Op::N),
        Matrix::of(a, op_a),
        Matrix::of(b, op_b),
    );
    // SAFETY: the matrices are the tensors' own; the caller's promise is `gemm_into`'s.
    unsafe { gemm_into(d, a, b, accumulate) };
}

/// [`mm`] on matrices read once ([`Mat`]): the same product, computed by the same call.
///
/// # Safety
/// As [`mm`].
///
/// # Panics
/// As [`mm`]; also with the libtorch backend on a row block cut for `gemm` only.
pub(crate) unsafe fn mm_mat(
    backend: Backend,
    dst: &Mat,
    a: &Mat,
    op_a: Op,
    b: &Mat,
    op_b: Op,
    accumulate: bool,
) {
    if backend == Backend::Libtorch {
        libtorch_mm(dst.tensor(), a.tensor(), op_a, b.tensor(), op_b, accumulate);
        return;
    }
    // SAFETY: the matrices are the tensors' own, read once; the caller's promise is
    // `gemm_into`'s.
    unsafe { gemm_into(dst.m, a.m.op(op_a), b.m.op(op_b), accumulate) };
}

fn libtorch_mm(dst: &Tensor, a: &Tensor, op_a: Op, b: &Tensor, op_b: Op, accumulate: bool) {
    let t = |x: &Tensor, op| {
        if op == Op::T {
            x.tr()
        } else {
            x.shallow_clone()
        }
    };
    let (a, b) = (t(a, op_a), t(b, op_b));
    if accumulate {
        let _ = dst.shallow_clone().addmm_(&a, &b);
    } else {
        let _ = a.mm_out(dst, &b);
    }
}

/// `d = a·b` or `d += a·b` by `gemm`, on matrices already transposed as the product wants.
///
/// # Safety
/// The three address live f32 memory of their sizes and strides; `d`'s overlaps neither
/// input's, and nothing else touches any of them during the call.
unsafe fn gemm_into(d: Matrix, a: Matrix, b: Matrix, accumulate: bool) {
    assert!(
        a.cols == b.rows && d.rows == a.rows && d.cols == b.cols,
        "matrix product of [{}, {}]·[{}, {}] into [{}, {}]",
        a.rows,
        a.cols,
        b.rows,
        b.cols,
        d.rows,
        d.cols
    );
    // SAFETY: the caller promises that the three matrices address live f32 memory of their
    // sizes and strides, that `d` overlaps neither input and that nothing else touches them
    // during the call. `gemm` computes dst = α·dst + β·a·b, reading dst only when asked to.
    unsafe {
        gemm::gemm(
            d.rows,
            d.cols,
            a.cols,
            d.ptr,
            d.col_stride,
            d.row_stride,
            accumulate,
            a.ptr,
            a.col_stride,
            a.row_stride,
            b.ptr,
            b.col_stride,
            b.row_stride,
            1.0f32,
            1.0f32,
            false,
            false,
            false,
            gemm::Parallelism::None,
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tch::Device;

    fn wave(rows: i64, cols: i64, phase: f64) -> Tensor {
        let opts = (Kind::Float, Device::Cpu);
        ((Tensor::arange(rows * cols, opts) * 0.37 + phase).sin()).view([rows, cols])
    }

    #[test]
    fn both_backends_compute_libtorchs_products_with_every_transpose_and_accumulation() {
        let (m, k, n) = (7, 5, 3);
        for backend in [Backend::Gemm, Backend::Libtorch] {
            for (op_a, op_b) in [
                (Op::N, Op::N),
                (Op::T, Op::N),
                (Op::N, Op::T),
                (Op::T, Op::T),
            ] {
                let a = match op_a {
                    Op::N => wave(m, k, 0.1),
                    Op::T => wave(k, m, 0.1),
                };
                let b = match op_b {
                    Op::N => wave(k, n, 0.7),
                    Op::T => wave(n, k, 0.7),
                };
                let t = |x: &Tensor, op| {
                    if op == Op::T {
                        x.tr()
                    } else {
                        x.shallow_clone()
                    }
                };
                let want = t(&a, op_a).mm(&t(&b, op_b));
                let dst = wave(m, n, 2.0);
                let before = dst.copy();
                // SAFETY: separate allocations of this test, nothing else running on them.
                unsafe { mm(backend, &dst, &a, op_a, &b, op_b, true) };
                let diff = (&dst - (&before + &want)).abs().max().double_value(&[]);
                assert!(diff < 1e-5, "{backend:?} {op_a:?}{op_b:?} += : {diff}");
                // SAFETY: as above.
                unsafe { mm(backend, &dst, &a, op_a, &b, op_b, false) };
                let diff = (&dst - &want).abs().max().double_value(&[]);
                assert!(diff < 1e-5, "{backend:?} {op_a:?}{op_b:?} = : {diff}");
            }
        }
    }

    #[test]
    fn a_row_block_view_is_read_with_its_offset() {
        // The first layer's weight is read as row blocks of one matrix (observation rows, then
        // action rows): a view with a storage offset.
        let w = wave(5, 4, 0.3);
        let block = w.narrow(0, 2, 3);
        let x = wave(6, 3, 1.1);
        let dst = Tensor::zeros([6, 4], (Kind::Float, Device::Cpu));
        // SAFETY: separate allocations of this test.
        unsafe { mm(Backend::Gemm, &dst, &x, Op::N, &block, Op::N, false) };
        let diff = (&dst - x.mm(&block)).abs().max().double_value(&[]);
        assert!(diff < 1e-5, "{diff}");
    }

    #[test]
    #[should_panic(expected = "matrix product of [7, 5]·[3, 5]")]
    fn mismatched_shapes_are_refused() {
        let dst = Tensor::zeros([7, 5], (Kind::Float, Device::Cpu));
        // SAFETY: separate allocations of this test.
        unsafe {
            mm(
                Backend::Gemm,
                &dst,
                &wave(7, 5, 0.0),
                Op::N,
                &wave(3, 5, 0.0),
                Op::N,
                false,
            )
        };
    }
}
