//! `bench bound`: how close the training step runs to the machine's limit.
//!
//! The bound is the time of the update's matrix products alone, each shape timed on its own
//! operands, hot in cache (the products are 99.6 % of the update's arithmetic, so no
//! implementation of the same update trains faster than `1e6 / products_us` steps/s). On a
//! machine whose speed drifts from minute to minute (a virtual machine, a shared host), a bound
//! and a training speed measured minutes apart can differ by more than the gap between them;
//! here the two are measured in alternation, round after round, in one process, and each round's
//! share (training steps/s over the bound) is one paired observation.

use std::time::Instant;

use serde::Serialize;
use statrs::distribution::{ContinuousCDF, StudentsT};
use tch::{Device, Kind, Tensor};

use super::TrainBench;
use crate::control::learner::Learner;
use crate::sac::SacConfig;
use crate::sac::matmul::{Backend, Op, mm};

/// One shape of matrix product in the update, and how many times an update computes it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Product {
    /// Rows of the result.
    pub m: usize,
    /// Columns of the result.
    pub n: usize,
    /// The inner dimension.
    pub k: usize,
    /// How the left operand is stored.
    pub op_a: Op,
    /// How the right operand is stored.
    pub op_b: Op,
    /// Products of this shape per update.
    pub count: usize,
}

impl Product {
    /// FLOP of one product of this shape (2 per multiply-accumulate).
    pub fn flop(&self) -> f64 {
        2.0 * (self.m * self.n * self.k) as f64
    }
}

/// The products of one update of [`crate::sac::Sac`] with two hidden layers of `hidden` units
/// (forward passes, weight gradients, input gradients; the actor's action gradient through the
/// smaller critic counts as one critic's rows). Their FLOP are [`super::update_flop`]'s.
pub fn update_products(obs: usize, act: usize, hidden: usize, batch: usize) -> Vec<Product> {
    let (b, o, a, h) = (batch, obs, act, hidden);
    let p = |m, n, k, op_a, op_b, count| Product {
        m,
        n,
        k,
        op_a,
        op_b,
        count,
    };
    vec![
        // Forward: the first layers on observations, on actions, the hidden layers, the heads.
        p(b, h, o, Op::N, Op::N, 8),
        p(b, h, a, Op::N, Op::N, 6),
        p(b, h, h, Op::N, Op::N, 8),
        p(b, 2 * a, h, Op::N, Op::N, 2),
        p(b, 1, h, Op::N, Op::N, 6),
        // Weight gradients: inputᵀ · output gradient.
        p(o, h, b, Op::T, Op::N, 3),
        p(a, h, b, Op::T, Op::N, 2),
        p(h, h, b, Op::T, Op::N, 3),
        p(h, 2 * a, b, Op::T, Op::N, 1),
        p(h, 1, b, Op::T, Op::N, 2),
        // Input gradients: output gradient · weightᵀ.
        p(b, h, h, Op::N, Op::T, 4),
        p(b, h, 2 * a, Op::N, Op::T, 1),
        p(b, h, 1, Op::N, Op::T, 3),
        p(b, a, h, Op::N, Op::T, 1),
    ]
}

/// Operands for one product of `shape`, stored as its ops say.
pub struct Operands {
    dst: Tensor,
    lhs: Tensor,
    rhs: Tensor,
    shape: Product,
}

impl Operands {
    /// Random operands (libtorch's generator: seed it for repeatable values).
    pub fn new(shape: Product) -> Self {
        let opts = (Kind::Float, Device::Cpu);
        let dims = |rows: usize, cols: usize, op| match op {
            Op::N => [rows as i64, cols as i64],
            Op::T => [cols as i64, rows as i64],
        };
        Self {
            lhs: Tensor::randn(dims(shape.m, shape.k, shape.op_a), opts),
            rhs: Tensor::randn(dims(shape.k, shape.n, shape.op_b), opts),
            dst: Tensor::zeros([shape.m as i64, shape.n as i64], opts),
            shape,
        }
    }

    /// The best of `sittings` timings of `reps` products by `backend`, µs per product.
    ///
    /// # Panics
    /// If `sittings` or `reps` is 0 (there would be nothing to time).
    pub fn best_us(&self, backend: Backend, sittings: usize, reps: usize) -> f64 {
        assert!(
            sittings > 0 && reps > 0,
            "best_us needs a timing of a product"
        );
        let mut best = f64::INFINITY;
        for _ in 0..sittings {
            let t = Instant::now();
            for _ in 0..reps {
                // SAFETY: three separate allocations owned by `self`, one thread.
                unsafe {
                    mm(
                        backend,
                        &self.dst,
                        &self.lhs,
                        self.shape.op_a,
                        &self.rhs,
                        self.shape.op_b,
                        false,
                    );
                }
            }
            best = best.min(t.elapsed().as_secs_f64() / reps as f64 * 1e6);
        }
        best
    }
}

/// The products of one update timed shape by shape, hot: µs per update.
pub fn products_us(operands: &[Operands], backend: Backend, sittings: usize, reps: usize) -> f64 {
    operands
        .iter()
        .map(|o| o.best_us(backend, sittings, reps) * o.shape.count as f64)
        .sum()
}

/// One round: the bound, then the training speed.
#[derive(Debug, Clone, Serialize)]
pub struct Round {
    /// The update's products alone, µs.
    pub products_us: f64,
    /// `1e6 / products_us`: no update of these shapes trains faster.
    pub bound_steps_per_s: f64,
    /// Training steps/s right after, as `bench sac` times them.
    pub train_steps_per_s: f64,
    /// `train_steps_per_s / bound_steps_per_s`.
    pub share: f64,
}

/// What `bench bound --json` prints.
#[derive(Debug, Clone, Serialize)]
pub struct BoundReport {
    /// Observation dimensions.
    pub obs: usize,
    /// Action dimensions.
    pub act: usize,
    /// Minibatch size.
    pub batch: usize,
    /// The learner option timed with each update.
    pub learner: Learner,
    /// What computed the products (`gemm`, `libtorch`): the learner's own choice.
    pub products: &'static str,
    /// Training steps per round.
    pub updates: usize,
    /// The rounds in the order they ran.
    pub rounds: Vec<Round>,
    /// Mean share over the rounds.
    pub share_mean: f64,
    /// Two-sided 95 % Student-t interval of the mean share (`null` below two rounds).
    pub share_ci95: Option<[f64; 2]>,
}

/// Mean and two-sided 95 % Student-t interval of `xs` (no interval below two values).
pub fn mean_ci95(xs: &[f64]) -> (f64, Option<[f64; 2]>) {
    let n = xs.len() as f64;
    let mean = xs.iter().sum::<f64>() / n;
    if xs.len() < 2 {
        return (mean, None);
    }
    let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0);
    let t = StudentsT::new(0.0, 1.0, n - 1.0)
        .map(|d| d.inverse_cdf(0.975))
        .unwrap_or(f64::NAN);
    let half = t * (var / n).sqrt();
    (mean, Some([mean - half, mean + half]))
}

/// How many rounds of what.
#[derive(Debug, Clone, Copy)]
pub struct Plan {
    /// Rounds (pairs of a bound and a training speed).
    pub rounds: usize,
    /// Training steps timed per round.
    pub updates: usize,
    /// Timings of each product shape per round, the best kept.
    pub sittings: usize,
    /// Products per timing.
    pub reps: usize,
}

/// Runs `plan.rounds` rounds, each the products of one update timed hot (the best of
/// `plan.sittings` timings of `plan.reps` per shape) and then `plan.updates` training steps of
/// `learner`, at `cfg`'s shapes (two hidden layers of one width). `progress` hears of each
/// round as it ends.
///
/// # Errors
/// If `cfg` does not have two hidden layers of one width (the products' list assumes it).
pub fn run(
    obs: usize,
    act: usize,
    learner: Learner,
    cfg: &SacConfig,
    plan: Plan,
    mut progress: impl FnMut(&Round),
) -> anyhow::Result<BoundReport> {
    anyhow::ensure!(
        plan.rounds > 0 && plan.updates > 0 && plan.sittings > 0 && plan.reps > 0,
        "bench bound needs at least one round, update, sitting and rep each (got {plan:?})"
    );
    let [h0, h1] = cfg.hidden[..] else {
        anyhow::bail!(
            "bench bound times the products of two hidden layers; this configuration has {:?}",
            cfg.hidden
        );
    };
    anyhow::ensure!(
        h0 == h1,
        "bench bound times two hidden layers of one width; this configuration has {h0} and {h1}"
    );
    let mut train = TrainBench::new(obs, act, learner, cfg);
    let backend = crate::sac::kernels::active().products;
    let operands: Vec<Operands> = update_products(obs, act, h0, cfg.batch_size)
        .into_iter()
        .map(Operands::new)
        .collect();
    let updates = plan.updates;
    let mut done = Vec::with_capacity(plan.rounds);
    for _ in 0..plan.rounds {
        let products_us = products_us(&operands, backend, plan.sittings, plan.reps);
        let bound = 1e6 / products_us;
        let steps = train.time(updates);
        let round = Round {
            products_us,
            bound_steps_per_s: bound,
            train_steps_per_s: steps,
            share: steps / bound,
        };
        progress(&round);
        done.push(round);
    }
    let shares: Vec<f64> = done.iter().map(|r| r.share).collect();
    let (share_mean, share_ci95) = mean_ci95(&shares);
    Ok(BoundReport {
        obs,
        act,
        batch: cfg.batch_size,
        learner,
        products: backend.name(),
        updates,
        rounds: done,
        share_mean,
        share_ci95,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_products_list_counts_what_update_flop_counts() {
        for (obs, act, h, b) in [(48, 15, 256, 256), (3, 2, 8, 8), (10, 4, 64, 32)] {
            let listed: f64 = update_products(obs, act, h, b)
                .iter()
                .map(|p| p.flop() * p.count as f64)
                .sum();
            assert_eq!(listed, super::super::update_flop(obs, act, &[h, h], b));
        }
    }

    #[test]
    fn the_interval_is_students_t() {
        // n = 4, mean 2.5, s = 1.29099, t(3, 0.975) = 3.18245: half-width 2.05426.
        let (mean, ci) = mean_ci95(&[1.0, 2.0, 3.0, 4.0]);
        let [lo, hi] = ci.unwrap();
        assert_eq!(mean, 2.5);
        assert!((hi - 2.5 - 2.054_26).abs() < 1e-4 && (2.5 - lo - 2.054_26).abs() < 1e-4);
        assert_eq!(mean_ci95(&[0.9]), (0.9, None));
    }

    #[test]
    fn a_round_pairs_a_bound_with_a_training_speed() {
        let cfg = SacConfig {
            hidden: vec![8, 8],
            batch_size: 8,
            ..SacConfig::default()
        };
        let mut heard = 0;
        let plan = Plan {
            rounds: 2,
            updates: 3,
            sittings: 1,
            reps: 2,
        };
        let r = run(3, 2, Learner::Sac, &cfg, plan, |_| heard += 1).unwrap();
        assert_eq!((r.rounds.len(), heard, r.updates), (2, 2, 3));
        for round in &r.rounds {
            assert!(round.products_us > 0.0 && round.train_steps_per_s > 0.0);
            assert!((round.share - round.train_steps_per_s * round.products_us / 1e6).abs() < 1e-9);
        }
        let [lo, hi] = r.share_ci95.unwrap();
        assert!(lo <= r.share_mean && r.share_mean <= hi);
        let odd = SacConfig {
            hidden: vec![8, 16],
            ..cfg
        };
        let err = run(3, 2, Learner::Sac, &odd, plan, |_| {}).unwrap_err();
        assert!(err.to_string().contains("8 and 16"), "{err}");
        let none = Plan { rounds: 0, ..plan };
        let err = run(3, 2, Learner::Sac, &cfg, none, |_| {}).unwrap_err();
        assert!(err.to_string().contains("at least one round"), "{err}");
    }
}
