//! The `random` backend: the content-free control. It ignores the window's statistics and
//! picks a tool uniformly among the five, then α uniformly in that tool's range (keep echoes
//! the current α, reset gives its fixed α). A decision depends only on the seed and the window
//! id, so a run is reproducible for a seed and a restarted supervisor decides a window as the
//! first one would have. A supervisor that does no better than this one is not reasoning
//! about the windows it reads.

use ipc_types::AlphaTool;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::{Backend, BackendError, Recommendation};
use crate::window::WindowStats;

/// Uniform tool, uniform α in the tool's range, from `seed` and the window.
#[derive(Debug, Clone, Copy)]
pub struct RandomBackend {
    seed: u64,
}

impl RandomBackend {
    /// A backend drawing from `seed`.
    pub fn new(seed: u64) -> Self {
        Self { seed }
    }

    /// The decision for window `window_id` when the controller reports `current_alpha`.
    pub fn decide(&self, window_id: u64, current_alpha: f64) -> (AlphaTool, f64) {
        // One stream per (seed, window): the window id spread by a 64-bit golden-ratio
        // multiplier so that neighbouring windows do not get neighbouring seeds.
        let stream = self.seed ^ window_id.wrapping_mul(0x9E37_79B9_7F4A_7C15);
        let mut rng = ChaCha8Rng::seed_from_u64(stream);
        let tool = AlphaTool::ALL[rng.random_range(0..AlphaTool::ALL.len())];
        let alpha = match tool.alpha_range() {
            None => current_alpha,
            Some((lo, hi)) if lo == hi => lo,
            Some((lo, hi)) => rng.random_range(lo..=hi),
        };
        (tool, alpha)
    }
}

impl Backend for RandomBackend {
    fn name(&self) -> &'static str {
        "random"
    }

    fn recommend(&mut self, window: &WindowStats) -> Result<Recommendation, BackendError> {
        let (tool, alpha) = self.decide(window.window_id, window.current_alpha);
        Ok(Recommendation::plain(tool, alpha, "random control"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_same_seed_and_window_give_the_same_decision_and_other_seeds_other_ones() {
        let a = RandomBackend::new(7);
        let b = RandomBackend::new(7);
        let c = RandomBackend::new(8);
        let run = |r: &RandomBackend| (0..200).map(|w| r.decide(w, 0.3)).collect::<Vec<_>>();
        assert_eq!(run(&a), run(&b));
        assert_ne!(run(&a), run(&c));
    }

    #[test]
    fn tools_are_uniform_and_every_alpha_is_inside_its_tools_range() {
        let r = RandomBackend::new(1);
        let mut counts = [0u32; 5];
        let n = 20_000;
        for w in 0..n {
            let (tool, alpha) = r.decide(w, 0.123);
            counts[AlphaTool::ALL.iter().position(|t| *t == tool).unwrap_or(0)] += 1;
            match tool.alpha_range() {
                None => assert_eq!(alpha, 0.123),
                Some((lo, hi)) => assert!((lo..=hi).contains(&alpha), "{tool:?} {alpha}"),
            }
            // What the controller checks (its default bounds, any window, nothing before).
            let d = ipc_types::AlphaDecision::new(tool, alpha, w, 0.0);
            let check = ipc_types::validate::AlphaCheck::default();
            assert!(
                ipc_types::validate::check_decision(&d, &check).is_ok(),
                "{d:?}"
            );
        }
        // Each tool 1/5 of the time: 4000 ± 4.5σ (σ = √(n·0.2·0.8) ≈ 57).
        for (tool, c) in AlphaTool::ALL.iter().zip(counts) {
            assert!((3740..=4260).contains(&c), "{tool:?}: {c} of {n}");
        }
    }
}
