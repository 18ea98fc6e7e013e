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
    /// The backend `--kernels native` takes on this CPU: libtorch where it has AVX-512,
    /// `gemm` elsewhere.
    pub fn for_this_cpu() -> Backend {
        #[cfg(target_arch = "x86_64")]
        if std::is_x86_feature_detected!("avx512f") {
            return Backend::Libtorch;
        }
        Backend::Gemm
    }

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

impl Matrix {
    fn of(t: &Tensor, op: Op) -> Matrix {
        assert!(
            t.kind() == Kind::Float && t.dim() == 2 && t.device() == tch::Device::Cpu,
            "a matrix product needs 2-D CPU f32 operands, got {:?} {:?}",
            t.kind(),
            t.size()
        );
        let (size, stride) = (t.size(), t.stride());
        let m = Matrix {
            ptr: t.data_ptr().cast::<f32>(),
            rows: size[0] as usize,
            cols: size[1] as usize,
            row_stride: stride[0] as isize,
            col_stride: stride[1] as isize,
        };
        match op {
            Op::N => m,
            Op::T => Matrix {
                rows: m.cols,
                cols: m.rows,
                row_stride: m.col_stride,
                col_stride: m.row_stride,
                ..m
            },
        }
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
        return;
    }
    let (d, a, b) = (
        Matrix::of(dst, Op::N),
        Matrix::of(a, op_a),
        Matrix::of(b, op_b),
    );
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
    // SAFETY: the three matrices address live f32 memory of their tensors with the tensors' own
    // sizes and strides; the caller promises that `dst` overlaps neither input and that
    // nothing else touches them during the call. `gemm` computes
    // dst = α·dst + β·a·b, reading dst only when asked to.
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
