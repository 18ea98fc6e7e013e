//! Twin Q critics in one flat buffer, evaluated as two plain matmul chains.
//!
//! Layout of the buffer, per layer: critic 1's weight `[in, out]`, critic 2's, critic 1's bias
//! `[out]`, critic 2's (the same bytes as a stacked `[2, in, out]` weight and `[2, 1, out]`
//! bias, which is how checkpoints of format 1 hold them). Each critic's weights are their own
//! autograd leaves, so a backward writes each gradient once, straight into its place.
//!
//! Why not one batched matmul (`baddbmm`) per layer over stacked weights, as before: measured
//! (thread CPU time, `benches/sac_parts.rs`) at obs 48 / act 15 / [256, 256] / batch 256, the
//! forward costs the same and forward + backward was 2.84 ms fused against 2.4 ms for two
//! `addmm` chains; with per-weight leaves a fused variant (one wide first layer, `baddbmm`
//! after) only drew level (2.41 ms). The pair is "fused" where it pays: one buffer, one Adam
//! step, one Polyak step, one concatenated input.
//! The target critics are a Polyak-averaged copy of the same buffer.

use tch::Tensor;

use super::flat::{FlatParams, Layout};

/// The pair of Q networks and their targets.
#[derive(Debug)]
pub struct TwinCritic {
    /// Online parameters, per layer `[w₁, w₂, b₁, b₂]` (see the module doc).
    pub params: FlatParams,
    /// Target parameters (no gradients), same layout.
    pub target: FlatParams,
    n_layers: usize,
    obs_dim: i64,
    act_dim: i64,
}

impl TwinCritic {
    /// Fresh critics (PyTorch's default `Linear` init), targets equal to them.
    pub fn new(obs_dim: usize, act_dim: usize, hidden: &[usize]) -> Self {
        let widths: Vec<i64> = std::iter::once((obs_dim + act_dim) as i64)
            .chain(hidden.iter().map(|&h| h as i64))
            .chain(std::iter::once(1))
            .collect();
        let mut layout = Layout::default();
        for w in widths.windows(2) {
            layout.add(&[w[0], w[1]]);
            layout.add(&[w[0], w[1]]);
            layout.add(&[w[1]]);
            layout.add(&[w[1]]);
        }
        let params = layout.build(|i, _| {
            let bound = 1.0 / (widths[i / 4] as f64).sqrt();
            (-bound, bound)
        });
        let target = params.frozen_copy();
        Self {
            params,
            target,
            n_layers: widths.len() - 1,
            obs_dim: obs_dim as i64,
            act_dim: act_dim as i64,
        }
    }

    /// Critic `c`'s layers after the first, from its first pre-activation `h`.
    fn rest(&self, p: &[Tensor], c: usize, mut h: Tensor) -> Tensor {
        for l in 1..self.n_layers {
            // In place: ReLU's backward needs only its output, which the next matmul keeps.
            let _ = h.relu_();
            h = p[4 * l + 2 + c].addmm(&h, &p[4 * l + c]);
        }
        h
    }

    /// Both critics on the concatenated input: one matmul of width `obs + act` per critic
    /// for the first layer.
    fn run(&self, p: &[Tensor], obs: &Tensor, act: &Tensor) -> (Tensor, Tensor) {
        let x = Tensor::cat(&[obs, act], 1);
        let q = |c: usize| self.rest(p, c, p[2 + c].addmm(&x, &p[c]));
        (q(0), q(1))
    }

    /// Q values of both critics, each `[B, 1]`, with gradients to the online weights.
    pub fn q(&self, obs: &Tensor, act: &Tensor) -> (Tensor, Tensor) {
        self.run(&self.params.views(), obs, act)
    }

    /// Q values through weights cut off from autograd: gradients reach the action (and so the
    /// actor) but no critic weight gradient is computed and thrown away. The first layer is
    /// split into its observation rows and its action rows, so that the backward computes the
    /// input gradient for the 15 action columns only, not for the 48 observation columns.
    pub fn q_input_grad_only(&self, obs: &Tensor, act: &Tensor) -> (Tensor, Tensor) {
        let p = self.params.detached_views();
        let q = |c: usize| {
            let w = &p[c];
            let mut h = p[2 + c].addmm(obs, &w.narrow(0, 0, self.obs_dim));
            let _ = h.addmm_(act, &w.narrow(0, self.obs_dim, self.act_dim));
            self.rest(&p, c, h)
        };
        (q(0), q(1))
    }

    /// Q values of the target critics.
    pub fn q_target(&self, obs: &Tensor, act: &Tensor) -> (Tensor, Tensor) {
        self.run(&self.target.views(), obs, act)
    }

    /// Layers per critic (hidden layers + 1).
    pub fn layers(&self) -> usize {
        self.n_layers
    }

    /// Polyak update: target ← (1 − τ) target + τ online, one fused op on the flat buffers.
    pub fn update_target(&mut self, tau: f64) {
        tch::no_grad(|| {
            let _ = self.target.flat.lerp_(&self.params.flat, tau);
        });
    }
}

/// The Polyak step on plain memory, `target ← fma(τ, online − target, target)` value by value:
/// what [`TwinCritic::update_target`]'s `lerp_` computes where
/// [`super::kernels::lerp_is_fused`] (the learner then runs it on each layer right after the
/// critics' Adam step, while the new weights are in cache).
pub(crate) fn polyak(target: &mut [f32], online: &[f32], tau: f32) {
    #[inline(always)]
    fn body(target: &mut [f32], online: &[f32], tau: f32) {
        for (t, &p) in target.iter_mut().zip(online) {
            *t = (p - *t).mul_add(tau, *t);
        }
    }
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    fn avx2_fma(target: &mut [f32], online: &[f32], tau: f32) {
        body(target, online, tau);
    }
    #[cfg(target_arch = "x86_64")]
    if std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma") {
        // SAFETY: the CPU has AVX2 and FMA.
        return unsafe { avx2_fma(target, online, tau) };
    }
    // `mul_add` is the fused operation everywhere (in software where the CPU has none).
    body(target, online, tau);
}

#[cfg(test)]
mod tests {
    use super::*;
    use tch::{Device, Kind};

    #[test]
    fn the_polyak_step_on_memory_is_libtorchs_lerp_where_that_is_fused() {
        const NAME: &str = "the_polyak_step_on_memory_is_libtorchs_lerp_where_that_is_fused";
        if !crate::sac::kernels::lerp_is_fused() {
            let f = crate::sac::kernels::Features::this_cpu();
            assert!(
                std::env::var_os("ATEN_CPU_CAPABILITY").is_none(),
                "libtorch held to kernels whose lerp is not fused: unset ATEN_CPU_CAPABILITY"
            );
            if !(f.avx2 && f.fma) {
                eprintln!("{NAME}: not checked, the CPU has no AVX2 and FMA (no fused lerp)");
                return;
            }
            // libtorch would take its AVX-512 kernels here: check the step where it is held to
            // AVX2, as `--kernels portable` holds it, in a process of its own (libtorch reads
            // the variable once).
            let path = format!(
                "{}::{NAME}",
                module_path!().trim_start_matches("rl_controller::")
            );
            let out = std::process::Command::new(std::env::current_exe().unwrap())
                .args(["--exact", &path, "--test-threads", "1"])
                .env("ATEN_CPU_CAPABILITY", "avx2")
                .output()
                .unwrap();
            let stdout = String::from_utf8_lossy(&out.stdout);
            assert!(
                out.status.success() && stdout.contains("1 passed"),
                "{}\n{stdout}\n{}",
                out.status,
                String::from_utf8_lossy(&out.stderr)
            );
            return;
        }
        // Lengths around libtorch's 16-value vector steps: its scalar tails too.
        for n in [1usize, 7, 15, 16, 17, 33, 1000, 164_866] {
            let opts = (Kind::Float, Device::Cpu);
            let t = (Tensor::arange(n as i64, opts) * 0.713).sin() * 0.3;
            let p = (Tensor::arange(n as i64, opts) * 0.291 + 1.0).cos() * 0.3;
            let mut want = t.copy();
            tch::no_grad(|| {
                let _ = want.lerp_(&p, 0.005);
            });
            let mut got = Vec::<f32>::try_from(&t).unwrap();
            polyak(
                &mut got,
                &Vec::<f32>::try_from(&p).unwrap(),
                0.005f64 as f32,
            );
            let want = Vec::<f32>::try_from(&want).unwrap();
            let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&got), bits(&want), "n {n}");
        }
    }

    #[test]
    fn the_split_first_layer_gives_the_same_q_and_action_gradient() {
        tch::manual_seed(1);
        let critic = TwinCritic::new(3, 2, &[8, 8]);
        let opts = (Kind::Float, Device::Cpu);
        let obs = Tensor::randn([4, 3], opts);
        let act = Tensor::randn([4, 2], opts);
        let grads = |split: bool| {
            let a = act.copy().set_requires_grad(true);
            let (q1, q2) = if split {
                critic.q_input_grad_only(&obs, &a)
            } else {
                critic.q(&obs, &a)
            };
            let q = q1.min_other(&q2);
            let g = Tensor::run_backward(&[q.sum(Kind::Float)], &[&a], false, false);
            (q.detach(), g[0].shallow_clone())
        };
        let ((q_full, g_full), (q_split, g_split)) = (grads(false), grads(true));
        assert!(q_full.allclose(&q_split, 1e-5, 1e-6, false));
        assert!(g_full.allclose(&g_split, 1e-5, 1e-6, false));
    }
}
