//! Probe: the matrix products of one SAC update at obs 48 / act 15 / [256, 256] / batch 256,
//! by each backend of `sac::matmul`, on one thread, with the count of each per update and the
//! per-update total. `cargo bench -p rl-controller --bench matmul`
#![allow(missing_docs, clippy::unwrap_used)]

use std::time::Instant;

use rl_controller::sac::matmul::{Backend, Op, mm};
use tch::{Device, Kind, Tensor};

fn main() {
    tch::set_num_threads(1);
    tch::manual_seed(0);
    let (b, o, a, h) = (256i64, 48i64, 15i64, 256i64);
    // (rows, cols, inner, op of the left, op of the right, products per update), row-major.
    let shapes = [
        (b, h, o, Op::N, Op::N, 8),
        (b, h, a, Op::N, Op::N, 6),
        (b, h, h, Op::N, Op::N, 8),
        (b, 2 * a, h, Op::N, Op::N, 2),
        (b, 1, h, Op::N, Op::N, 6),
        (o, h, b, Op::T, Op::N, 3),
        (a, h, b, Op::T, Op::N, 2),
        (h, h, b, Op::T, Op::N, 3),
        (h, 2 * a, b, Op::T, Op::N, 1),
        (h, 1, b, Op::T, Op::N, 2),
        (b, h, h, Op::N, Op::T, 4),
        (b, h, 2 * a, Op::N, Op::T, 1),
        (b, h, 1, Op::N, Op::T, 3),
        (b, a, h, Op::N, Op::T, 1),
    ];
    let opts = (Kind::Float, Device::Cpu);
    let mut totals = [0.0f64; 2];
    println!("{:<22} {:>16} {:>16}", "product", "gemm", "libtorch");
    for (m, n, k, op_a, op_b, count) in shapes {
        let lhs = match op_a {
            Op::N => Tensor::randn([m, k], opts),
            Op::T => Tensor::randn([k, m], opts),
        };
        let rhs = match op_b {
            Op::N => Tensor::randn([k, n], opts),
            Op::T => Tensor::randn([n, k], opts),
        };
        let dst = Tensor::zeros([m, n], opts);
        let mut line = format!("{m}x{k}{}·{k}x{n}{}", tag(op_a), tag(op_b));
        for (i, backend) in [Backend::Gemm, Backend::Libtorch].into_iter().enumerate() {
            let reps = 400;
            let mut best = f64::INFINITY;
            for _ in 0..5 {
                let t = Instant::now();
                for _ in 0..reps {
                    // SAFETY: three separate allocations of this probe, one thread.
                    unsafe { mm(backend, &dst, &lhs, op_a, &rhs, op_b, false) };
                }
                best = best.min(t.elapsed().as_secs_f64() / f64::from(reps) * 1e6);
            }
            totals[i] += best * f64::from(count);
            let gflops = 2.0 * (m * n * k) as f64 / best / 1e3;
            line += &format!(" {best:8.1} us {gflops:4.0} GF/s");
        }
        println!("{line}  ×{count}");
    }
    println!(
        "per update: gemm {:.0} us, libtorch {:.0} us (this CPU's choice: {})",
        totals[0],
        totals[1],
        Backend::for_this_cpu().name()
    );
}

fn tag(op: Op) -> &'static str {
    match op {
        Op::N => "",
        Op::T => "ᵀ",
    }
}
