//! The `random` backend: the content-free control. It ignores the window's statistics and
//! picks a tool uniformly among its lever's (α's five by default), then the value uniformly in
//! that tool's range (α's keep echoes the current α, α's reset gives its fixed α; the other
//! levers' keep and reset send the lever's default, which the controller does not read). A decision depends only on the seed and the window
//! id, so a run is reproducible for a seed and a restarted supervisor decides a window as the
//! first one would have. A supervisor that does no better than this one is not reasoning
//! about the windows it reads.

use ipc_types::{Lever, LeverTool};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::{Backend, BackendError, Recommendation};
use crate::window::WindowStats;

/// Uniform tool of one lever, uniform value in the tool's range, from `seed` and the window.
#[derive(Debug, Clone, Copy)]
pub struct RandomBackend {
    seed: u64,
    lever: Lever,
}

impl RandomBackend {
    /// A backend moving α, drawing from `seed`.
    pub fn new(seed: u64) -> Self {
        Self {
            seed,
            lever: Lever::Alpha,
        }
    }

    /// The same, moving `lever`.
    pub fn for_lever(self, lever: Lever) -> Self {
        Self { lever, ..self }
    }

    /// The decision for window `window_id` when the controller reports `current_alpha`.
    pub fn decide(&self, window_id: u64, current_alpha: f64) -> (LeverTool, f64) {
        // One stream per (seed, window): the window id spread by a 64-bit golden-ratio
        // multiplier so that neighbouring windows do not get neighbouring seeds.
        let stream = self.seed ^ window_id.wrapping_mul(0x9E37_79B9_7F4A_7C15);
        let mut rng = ChaCha8Rng::seed_from_u64(stream);
        let tools: Vec<LeverTool> = LeverTool::of(self.lever).collect();
        let tool = tools[rng.random_range(0..tools.len())];
        let alpha = match tool.value_range() {
            None if self.lever == Lever::Alpha => current_alpha,
            None => self.lever.default_value(),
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
            counts[LeverTool::ALPHA
                .iter()
                .position(|t| *t == tool)
                .unwrap_or(0)] += 1;
            match tool.alpha_range() {
                None => assert_eq!(alpha, 0.123),
                Some((lo, hi)) => assert!((lo..=hi).contains(&alpha), "{tool:?} {alpha}"),
            }
            // What the controller checks (its default bounds, any window, nothing before).
            let d = ipc_types::LeverDecision::new(tool, alpha, w, 0.0);
            let check = ipc_types::validate::DecisionCheck::default();
            assert!(
                ipc_types::validate::check_decision(&d, &check).is_ok(),
                "{d:?}"
            );
        }
        // Each tool 1/5 of the time: 4000 ± 4.5σ (σ = √(n·0.2·0.8) ≈ 57).
        for (tool, c) in LeverTool::ALPHA.iter().zip(counts) {
            assert!((3740..=4260).contains(&c), "{tool:?}: {c} of {n}");
        }
    }
}

#[cfg(test)]
mod lever_tests {
    use super::*;
    use child_args::values::Choice;

    #[test]
    fn each_lever_gets_only_its_own_tools_uniformly_with_values_in_range_reproducibly() {
        for &lever in Lever::ALL {
            let r = RandomBackend::new(3).for_lever(lever);
            let tools: Vec<LeverTool> = LeverTool::of(lever).collect();
            let mut counts = vec![0u32; tools.len()];
            let n = 8000;
            for w in 0..n {
                let (tool, value) = r.decide(w, 0.123);
                assert_eq!(tool.lever(), lever);
                counts[tools.iter().position(|t| *t == tool).unwrap()] += 1;
                if let Some((lo, hi)) = tool.value_range() {
                    assert!((lo..=hi).contains(&value), "{tool} {value}");
                }
                assert_eq!(r.decide(w, 0.123), (tool, value), "reproducible");
            }
            let expected = f64::from(n as u32) / tools.len() as f64;
            for (t, c) in tools.iter().zip(&counts) {
                assert!(
                    (f64::from(*c) - expected).abs() < 0.1 * expected,
                    "{t}: {c} of {n}"
                );
            }
        }
        // α is the lever of a backend made without one.
        assert_eq!(
            RandomBackend::new(3)
                .for_lever(Lever::Alpha)
                .decide(17, 0.3),
            RandomBackend::new(3).decide(17, 0.3)
        );
    }
}
