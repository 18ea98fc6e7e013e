//! `rl-controller bench …` (also reached as `astrea bench …`): the learner's benchmarks.
//!
//! - `pendulum`: proof that SAC learns (Gymnasium's Pendulum-v1, 20k steps by default).
//! - `sac`: training steps per second and batch-1 decision latency on one thread at given
//!   shapes, with the GFLOP/s the update achieves; `--learner` adds a learner option's work
//!   per step ([`learner`]).
//! - `bound`: the training speed as a share of the update's products alone, measured in
//!   alternation ([`bound`]).
//! - `checkpoint`: bytes and time per checkpoint as the replay buffer fills, and the control
//!   period's deviation in real time while checkpoints are written ([`checkpoint`]).

pub mod bound;
pub mod checkpoint;
pub mod learner;

use std::time::Instant;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::Serialize;
use tch::{Device, Kind, Tensor};

use crate::control::learner::Learner;
use crate::sac::{AlphaMode, Batch, Sac, SacConfig, pendulum};

/// What `bench sac --json` prints.
#[derive(Debug, Clone, Serialize)]
pub struct SacBenchReport {
    /// Observation dimensions.
    pub obs: usize,
    /// Action dimensions.
    pub act: usize,
    /// Minibatch size.
    pub batch: usize,
    /// The learner option whose work per step was timed with each update.
    pub learner: Learner,
    /// Training steps per second: a decision, the learner's work for it ([`learner`]), its
    /// transition stored, a minibatch sampled and one full SAC update (actor, twin critics, α,
    /// Polyak).
    pub train_steps_per_s: f64,
    /// Median batch-1 stochastic decision, µs.
    pub decision_us_p50: f64,
    /// 99th percentile decision, µs.
    pub decision_us_p99: f64,
    /// Resident set size at the end, MB.
    pub rss_mb: f64,
    /// Intra-op threads.
    pub threads: usize,
    /// Matmul GFLOP per update (forward and backward, see [`update_flop`]); printed in the
    /// text report, not in the JSON, whose keys are fixed.
    #[serde(skip)]
    pub gflop_per_update: f64,
    /// Achieved GFLOP/s (text report only).
    #[serde(skip)]
    pub gflops: f64,
}

/// Resident set size of this process, MB (0 when /proc is unavailable).
pub fn rss_mb() -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmRSS:"))
                .and_then(|l| l.split_whitespace().nth(1))
                .and_then(|kb| kb.parse::<f64>().ok())
        })
        .map_or(0.0, |kb| kb / 1024.0)
}

/// Multiply-accumulate count of one forward pass of an MLP with these widths, per sample.
fn macs(widths: &[usize]) -> f64 {
    widths.windows(2).map(|w| (w[0] * w[1]) as f64).sum()
}

/// Matmul FLOP of one update, counting the products [`Sac::update`] actually computes (2 FLOP
/// per multiply-accumulate), per sample of the batch:
/// - actor: forward on obs (with graph) and on next obs (target), weight gradients, input
///   gradients of every layer but the first (the observations need none);
/// - critics (both): target forward on next obs; critic step forward, weight gradients, input
///   gradients of every layer but the first; actor step forward through detached weights and
///   input gradients only, of the first layer only for its action rows, each sample through the
///   critic that is its minimum only (ties, of measure zero, are not counted twice).
///
/// Element-wise work (activations, losses, Adam, Polyak) is not counted.
pub fn update_flop(obs: usize, act: usize, hidden: &[usize], batch: usize) -> f64 {
    let actor: Vec<usize> = std::iter::once(obs)
        .chain(hidden.iter().copied())
        .chain([2 * act])
        .collect();
    let critic: Vec<usize> = std::iter::once(obs + act)
        .chain(hidden.iter().copied())
        .chain([1])
        .collect();
    let (a, a_first) = (macs(&actor), (actor[0] * actor[1]) as f64);
    // Both critics.
    let (c, c_first) = (2.0 * macs(&critic), 2.0 * (critic[0] * critic[1]) as f64);
    let c_first_act = 2.0 * (act * critic[1]) as f64;
    let actor_work = 2.0 * a + a + (a - a_first);
    let critic_work = c + (c + c + (c - c_first)) + (c + (c - c_first + c_first_act) / 2.0);
    2.0 * (actor_work + critic_work) * batch as f64
}

/// The value at quantile `p` of an ascending slice (nearest rank).
pub fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let i = ((sorted.len() - 1) as f64 * p).round() as usize;
    sorted[i]
}

/// A learner ready to train at the benchmark's shapes, on a replay buffer of constant
/// transitions (the speed of a step does not depend on the values).
pub struct TrainBench {
    sac: Sac,
    step: learner::LearnerStep,
    replay: crate::sac::ReplayBuffer,
    rng: ChaCha8Rng,
    obs: Vec<f32>,
    batch_size: usize,
}

impl TrainBench {
    /// A seeded learner at these shapes, its allocator and kernels warmed up by five updates.
    pub fn new(obs: usize, act: usize, learner: Learner, cfg: &SacConfig) -> Self {
        tch::set_num_threads(cfg.threads as i32);
        tch::manual_seed(0);
        let mut sac = Sac::new(cfg, obs, act, AlphaMode::Auto);
        let b = cfg.batch_size as i64;
        let opts = (Kind::Float, Device::Cpu);
        let batch = Batch {
            obs: Tensor::randn([b, obs as i64], opts),
            act: Tensor::rand([b, act as i64], opts) * 2.0 - 1.0,
            reward: Tensor::randn([b, 1], opts),
            next_obs: Tensor::randn([b, obs as i64], opts),
            terminated: Tensor::zeros([b, 1], opts),
        };
        let mut replay = crate::sac::ReplayBuffer::new(cfg.buffer_size.min(100_000), obs, act);
        let o = vec![0.1f32; obs];
        let a = vec![0.0f32; act];
        for _ in 0..(cfg.batch_size * 4) {
            replay.push(&o, &a, 0.0, &o, false, false);
        }
        for _ in 0..5 {
            sac.update(&batch);
        }
        Self {
            sac,
            step: learner::LearnerStep::new(learner, act),
            replay,
            rng: ChaCha8Rng::seed_from_u64(0),
            obs: o,
            batch_size: cfg.batch_size,
        }
    }

    /// Times `updates` training steps as the control loop runs them (decide, map the action
    /// to settings and reward the step as the learner does, store, sample a batch, update):
    /// steps per second.
    pub fn time(&mut self, updates: usize) -> f64 {
        let o = &self.obs;
        let started = Instant::now();
        for _ in 0..updates {
            let action = self.sac.act(o, false);
            let reward = self.step.step(&action);
            self.replay.push(o, &action, reward, o, false, false);
            self.sac
                .update_from(&self.replay, self.batch_size, &mut self.rng);
        }
        updates as f64 / started.elapsed().as_secs_f64()
    }

    /// Times `n` batch-1 decisions, µs each, ascending.
    pub fn decisions_us(&mut self, n: usize) -> Vec<f64> {
        let mut lat: Vec<f64> = (0..n)
            .map(|_| {
                let t = Instant::now();
                let _ = self.sac.act(&self.obs, false);
                t.elapsed().as_secs_f64() * 1e6
            })
            .collect();
        lat.sort_by(f64::total_cmp);
        lat
    }
}

/// Times `updates` training steps of `learner` and `decisions` batch-1 decisions at the given
/// shapes.
pub fn sac(
    obs: usize,
    act: usize,
    learner: Learner,
    cfg: &SacConfig,
    updates: usize,
    decisions: usize,
) -> SacBenchReport {
    let mut bench = TrainBench::new(obs, act, learner, cfg);
    let train_steps_per_s = bench.time(updates);
    let lat = bench.decisions_us(decisions);
    let gflop = update_flop(obs, act, &cfg.hidden, cfg.batch_size) / 1e9;
    SacBenchReport {
        obs,
        act,
        batch: cfg.batch_size,
        learner,
        train_steps_per_s,
        decision_us_p50: percentile(&lat, 0.5),
        decision_us_p99: percentile(&lat, 0.99),
        rss_mb: rss_mb(),
        threads: cfg.threads,
        gflop_per_update: gflop,
        gflops: gflop * train_steps_per_s,
    }
}

/// Runs the pendulum proof.
pub fn pendulum(
    cfg: &SacConfig,
    steps: usize,
    seed: u64,
    progress: impl FnMut(usize, f64),
) -> pendulum::PendulumReport {
    tch::set_num_threads(cfg.threads as i32);
    pendulum::train(cfg, steps, seed, progress)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn flop_count_matches_a_hand_count() {
        // obs 1, act 1, no hidden layer: actor 1→2 (2 MACs), critics 2× 2→1 (4 MACs, of
        // which 2 on the action input). Actor: 2 forwards + weight gradients = 6 (its only
        // layer is the first: no input gradient). Critics: target 4, step 4 + 4 (weights,
        // no input gradient), actor step 4 + 1 (action input, through the smaller critic
        // only) → 17. 23 MACs = 46 FLOP.
        assert_eq!(update_flop(1, 1, &[], 1), 46.0);
        assert_eq!(update_flop(1, 1, &[], 256), 46.0 * 256.0);
        // The benchmark's shapes: 1 186 304 MACs per sample (1 255 936 with the action
        // gradient through both critics, 69 632 of them through the larger one).
        assert_eq!(update_flop(48, 15, &[256, 256], 1), 2.0 * 1_186_304.0);
    }

    #[test]
    fn json_has_exactly_the_documented_keys() {
        let cfg = SacConfig {
            hidden: vec![8],
            batch_size: 8,
            ..SacConfig::default()
        };
        let r = sac(3, 2, Learner::ResidualPid, &cfg, 3, 5);
        let v = serde_json::to_value(&r).unwrap();
        let mut keys: Vec<&str> = v.as_object().unwrap().keys().map(String::as_str).collect();
        keys.sort_unstable();
        assert_eq!(
            keys,
            [
                "act",
                "batch",
                "decision_us_p50",
                "decision_us_p99",
                "learner",
                "obs",
                "rss_mb",
                "threads",
                "train_steps_per_s"
            ]
        );
        assert_eq!(v["threads"], 1);
        assert_eq!(v["learner"], "residual-pid");
        assert!(r.train_steps_per_s > 0.0 && r.decision_us_p50 <= r.decision_us_p99);
    }

    #[test]
    fn percentile_is_nearest_rank() {
        let v = [1.0, 2.0, 3.0, 4.0, 5.0];
        assert_eq!(
            (
                percentile(&v, 0.5),
                percentile(&v, 0.99),
                percentile(&v, 0.0)
            ),
            (3.0, 5.0, 1.0)
        );
    }
}
