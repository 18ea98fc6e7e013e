//! Probe: the matrix products of one SAC update at obs 48 / act 15 / [256, 256] / batch 256,
//! by each backend of `sac::matmul`, on one thread, with the count of each per update and the
//! per-update total. `cargo bench -p rl-controller --bench matmul`
#![allow(missing_docs, clippy::unwrap_used)]

use rl_controller::bench::bound::{Operands, update_products};
use rl_controller::sac::kernels::Features;
use rl_controller::sac::matmul::{Backend, Op};

fn main() {
    tch::set_num_threads(1);
    tch::manual_seed(0);
    let mut totals = [0.0f64; 2];
    println!("{:<22} {:>16} {:>16}", "product", "gemm", "libtorch");
    for shape in update_products(48, 15, 256, 256) {
        let operands = Operands::new(shape);
        let (m, n, k) = (shape.m, shape.n, shape.k);
        let mut line = format!("{m}x{k}{}·{k}x{n}{}", tag(shape.op_a), tag(shape.op_b));
        for (i, backend) in [Backend::Gemm, Backend::Libtorch].into_iter().enumerate() {
            let best = operands.best_us(backend, 5, 400);
            totals[i] += best * shape.count as f64;
            let gflops = shape.flop() / best / 1e3;
            line += &format!(" {best:8.1} us {gflops:4.0} GF/s");
        }
        println!("{line}  ×{}", shape.count);
    }
    println!(
        "per update: gemm {:.0} us, libtorch {:.0} us (this CPU's choice: {})",
        totals[0],
        totals[1],
        Features::this_cpu().native_products().name()
    );
}

fn tag(op: Op) -> &'static str {
    match op {
        Op::N => "",
        Op::T => "ᵀ",
    }
}
