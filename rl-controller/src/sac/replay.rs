//! The replay buffer: a ring of transitions that keeps `terminated` (the episode really ended:
//! no bootstrap) apart from `truncated` (cut by a step cap: bootstrap as usual).

use rand::Rng;
use serde::{Deserialize, Serialize};
use tch::Tensor;

/// A minibatch as tensors: obs `[B, O]`, act `[B, A]`, reward `[B, 1]`, next_obs `[B, O]`,
/// terminated `[B, 1]` (1.0 or 0.0).
#[derive(Debug)]
pub struct Batch {
    /// Observations.
    pub obs: Tensor,
    /// Actions taken, in [−1, 1].
    pub act: Tensor,
    /// Rewards.
    pub reward: Tensor,
    /// Next observations (the real next state, also for truncated steps).
    pub next_obs: Tensor,
    /// 1.0 where the episode terminated at this step.
    pub terminated: Tensor,
}

/// Fixed-capacity ring of transitions, serialisable for checkpoints.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReplayBuffer {
    capacity: usize,
    obs_dim: usize,
    act_dim: usize,
    len: usize,
    next: usize,
    obs: Vec<f32>,
    act: Vec<f32>,
    reward: Vec<f32>,
    next_obs: Vec<f32>,
    terminated: Vec<bool>,
    truncated: Vec<bool>,
}

impl ReplayBuffer {
    /// An empty buffer; memory grows as it fills, up to `capacity` transitions.
    pub fn new(capacity: usize, obs_dim: usize, act_dim: usize) -> Self {
        Self {
            capacity,
            obs_dim,
            act_dim,
            len: 0,
            next: 0,
            obs: Vec::new(),
            act: Vec::new(),
            reward: Vec::new(),
            next_obs: Vec::new(),
            terminated: Vec::new(),
            truncated: Vec::new(),
        }
    }

    /// Stored transitions.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether nothing is stored.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Dimensions `(obs, act)`.
    pub fn dims(&self) -> (usize, usize) {
        (self.obs_dim, self.act_dim)
    }

    /// Stores one transition, overwriting the oldest when full.
    ///
    /// # Panics
    /// If a slice has the wrong length (a programming error, not an input error).
    pub fn push(
        &mut self,
        obs: &[f32],
        act: &[f32],
        reward: f32,
        next_obs: &[f32],
        terminated: bool,
        truncated: bool,
    ) {
        assert_eq!(obs.len(), self.obs_dim, "obs length");
        assert_eq!(next_obs.len(), self.obs_dim, "next_obs length");
        assert_eq!(act.len(), self.act_dim, "act length");
        if self.len < self.capacity {
            self.obs.extend_from_slice(obs);
            self.act.extend_from_slice(act);
            self.reward.push(reward);
            self.next_obs.extend_from_slice(next_obs);
            self.terminated.push(terminated);
            self.truncated.push(truncated);
            self.len += 1;
        } else {
            let i = self.next;
            let (o, a) = (self.obs_dim, self.act_dim);
            self.obs[i * o..(i + 1) * o].copy_from_slice(obs);
            self.act[i * a..(i + 1) * a].copy_from_slice(act);
            self.reward[i] = reward;
            self.next_obs[i * o..(i + 1) * o].copy_from_slice(next_obs);
            self.terminated[i] = terminated;
            self.truncated[i] = truncated;
        }
        self.next = (self.next + 1) % self.capacity;
    }

    /// Whether transition `i` was terminated / truncated.
    pub fn flags(&self, i: usize) -> (bool, bool) {
        (self.terminated[i], self.truncated[i])
    }

    /// Samples `batch` transitions uniformly with replacement (as SB3 does).
    ///
    /// # Panics
    /// If the buffer is empty.
    pub fn sample(&self, batch: usize, rng: &mut impl Rng) -> Batch {
        assert!(self.len > 0, "sampling an empty replay buffer");
        let idx: Vec<usize> = (0..batch).map(|_| rng.random_range(0..self.len)).collect();
        self.gather(&idx)
    }

    /// The transitions at `idx` as a batch.
    pub fn gather(&self, idx: &[usize]) -> Batch {
        let (o, a) = (self.obs_dim, self.act_dim);
        let rows = |src: &[f32], w: usize| -> Tensor {
            let mut out = Vec::with_capacity(idx.len() * w);
            for &i in idx {
                out.extend_from_slice(&src[i * w..(i + 1) * w]);
            }
            Tensor::from_slice(&out).view([idx.len() as i64, w as i64])
        };
        let col = |f: &dyn Fn(usize) -> f32| -> Tensor {
            let v: Vec<f32> = idx.iter().map(|&i| f(i)).collect();
            Tensor::from_slice(&v).view([idx.len() as i64, 1])
        };
        Batch {
            obs: rows(&self.obs, o),
            act: rows(&self.act, a),
            reward: col(&|i| self.reward[i]),
            next_obs: rows(&self.next_obs, o),
            terminated: col(&|i| if self.terminated[i] { 1.0 } else { 0.0 }),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ring_overwrites_the_oldest_and_keeps_flags_apart() {
        let mut r = ReplayBuffer::new(2, 1, 1);
        r.push(&[1.0], &[0.1], 1.0, &[2.0], false, true);
        r.push(&[2.0], &[0.2], 2.0, &[3.0], true, false);
        assert_eq!(r.flags(0), (false, true));
        assert_eq!(r.flags(1), (true, false));
        r.push(&[3.0], &[0.3], 3.0, &[4.0], false, false);
        assert_eq!(r.len(), 2);
        let b = r.gather(&[0, 1]);
        assert_eq!(
            Vec::<f32>::try_from(b.obs.view([-1])).unwrap(),
            vec![3.0, 2.0]
        );
        assert_eq!(
            Vec::<f32>::try_from(b.terminated.view([-1])).unwrap(),
            vec![0.0, 1.0]
        );
    }
}
