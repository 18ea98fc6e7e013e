//! Probe: cost of the parts of one SAC update at obs 48 / act 15 / [256, 256] / batch 256, on
//! one thread. `cargo bench -p rl-controller --bench sac_parts`
#![allow(missing_docs, clippy::unwrap_used)]

use std::time::Instant;

use rl_controller::sac::{AlphaMode, Batch, Sac, SacConfig};
use tch::{Device, Kind, Tensor};

/// Nanoseconds this thread has run on a CPU (robust to other processes time-slicing us).
fn cpu_ns() -> u64 {
    std::fs::read_to_string("/proc/thread-self/schedstat")
        .ok()
        .and_then(|s| s.split_whitespace().next().and_then(|v| v.parse().ok()))
        .unwrap_or(0)
}

fn time(name: &str, n: usize, mut f: impl FnMut()) -> f64 {
    for _ in 0..5 {
        f();
    }
    let (mut best, mut best_cpu) = (f64::INFINITY, f64::INFINITY);
    for _ in 0..5 {
        let (t, c) = (Instant::now(), cpu_ns());
        for _ in 0..n {
            f();
        }
        best = best.min(t.elapsed().as_secs_f64() / n as f64 * 1e6);
        best_cpu = best_cpu.min((cpu_ns() - c) as f64 / n as f64 / 1e3);
    }
    println!("{name:<50} {best:9.1} us wall {best_cpu:9.1} us cpu");
    best
}

#[expect(
    clippy::too_many_lines,
    reason = "a probe: one timed line per part of the update, in the update's order"
)]
fn main() {
    tch::set_num_threads(1);
    tch::manual_seed(0);
    let (obs, act, b) = (48i64, 15i64, 256i64);
    let cfg = SacConfig::default();
    let mut sac = Sac::new(&cfg, obs as usize, act as usize, AlphaMode::Auto);
    let opts = (Kind::Float, Device::Cpu);
    let batch = Batch {
        obs: Tensor::randn([b, obs], opts),
        act: Tensor::rand([b, act], opts) * 2.0 - 1.0,
        reward: Tensor::randn([b, 1], opts),
        next_obs: Tensor::randn([b, obs], opts),
        terminated: Tensor::zeros([b, 1], opts),
    };
    time("full update", 50, || {
        sac.update(&batch);
    });
    let eps = Tensor::randn([b, act], opts);
    time("actor sample no_grad", 200, || {
        tch::no_grad(|| {
            let _ = sac.actor.sample(&batch.obs, &eps);
        });
    });
    time("actor sample fwd+grad", 100, || {
        let (a, lp) = sac.actor.sample(&batch.obs, &eps);
        let _ = sac
            .actor
            .params
            .grad(&(a.sum(Kind::Float) + lp.sum(Kind::Float)));
    });
    time("actor forward (graph)", 200, || {
        let _ = sac.actor.forward(&batch.obs);
    });
    time("actor forward + grad of mean.sum", 100, || {
        let (m, _) = sac.actor.forward(&batch.obs);
        let _ = sac.actor.params.grads(&m.sum(Kind::Float));
    });
    time("actor sample (graph)", 200, || {
        let _ = sac.actor.sample(&batch.obs, &eps);
    });
    time("critic q_target (no_grad)", 200, || {
        tch::no_grad(|| {
            let _ = sac.critic.q_target(&batch.next_obs, &batch.act);
        });
    });
    time("critic q fwd (grad graph)", 200, || {
        let _ = sac.critic.q(&batch.obs, &batch.act);
    });
    time("critic q fwd+grad", 100, || {
        let (q1, q2) = sac.critic.q(&batch.obs, &batch.act);
        let _ = sac
            .critic
            .params
            .grad(&(q1.sum(Kind::Float) + q2.sum(Kind::Float)));
    });
    let a_leaf = batch.act.copy().set_requires_grad(true);
    time("critic q_input_grad_only fwd+bwd", 100, || {
        let (q1, q2) = sac.critic.q_input_grad_only(&batch.obs, &a_leaf);
        let _ = Tensor::run_backward(
            &[q1.min_other(&q2).sum(Kind::Float)],
            &[&a_leaf],
            false,
            false,
        );
    });

    // Alternatives, raw.
    let d = obs + act;
    let h = 256i64;
    let mk = |s: &[i64]| (Tensor::randn(s, opts) * 0.05).set_requires_grad(true);
    let x = Tensor::cat(&[&batch.obs, &batch.act], 1);
    // two separate mm paths
    let w: Vec<[Tensor; 6]> = (0..2)
        .map(|_| {
            [
                mk(&[d, h]),
                mk(&[h]),
                mk(&[h, h]),
                mk(&[h]),
                mk(&[h, 1]),
                mk(&[1]),
            ]
        })
        .collect();
    let two = |x: &Tensor| -> Vec<Tensor> {
        w.iter()
            .map(|p| {
                let h1 = p[1].addmm(x, &p[0]).relu();
                let h2 = p[3].addmm(&h1, &p[2]).relu();
                p[5].addmm(&h2, &p[4])
            })
            .collect()
    };
    time("two addmm critics fwd", 200, || {
        let _ = two(&x);
    });
    time("two addmm critics fwd+bwd", 100, || {
        let q = two(&x);
        (q[0].sum(Kind::Float) + q[1].sum(Kind::Float)).backward();
    });
    // wide first layer, then bmm
    let w1 = mk(&[d, 2 * h]);
    let b1 = mk(&[2 * h]);
    let w2 = mk(&[2, h, h]);
    let b2 = mk(&[2, 1, h]);
    let w3 = mk(&[2, h, 1]);
    let b3 = mk(&[2, 1, 1]);
    let wide = |x: &Tensor| -> Tensor {
        let h1 = b1.addmm(x, &w1).relu(); // [B, 2h]
        let h1 = h1.view([b, 2, h]).transpose(0, 1); // [2, B, h]
        let h2 = b2.baddbmm(&h1, &w2, 1.0, 1.0).relu();
        b3.baddbmm(&h2, &w3, 1.0, 1.0)
    };
    time("wide first + bmm fwd", 200, || {
        let _ = wide(&x);
    });
    time("wide first + bmm fwd+bwd", 100, || {
        wide(&x).sum(Kind::Float).backward();
    });
    // wide first, then two mm
    let w2s = [mk(&[h, h]), mk(&[h, h])];
    let b2s = [mk(&[h]), mk(&[h])];
    let w3s = [mk(&[h, 1]), mk(&[h, 1])];
    let b3s = [mk(&[1]), mk(&[1])];
    let wide2 = |x: &Tensor| -> Vec<Tensor> {
        let h1 = b1.addmm(x, &w1).relu(); // [B, 2h]
        (0..2)
            .map(|i| {
                let hi = h1.narrow(1, i * h, h);
                let h2 = b2s[i as usize].addmm(&hi, &w2s[i as usize]).relu();
                b3s[i as usize].addmm(&h2, &w3s[i as usize])
            })
            .collect()
    };
    time("wide first + two mm fwd+bwd", 100, || {
        let q = wide2(&x);
        (q[0].sum(Kind::Float) + q[1].sum(Kind::Float)).backward();
    });
    let leaves2: Vec<Tensor> = w
        .iter()
        .flat_map(|p| p.iter().map(|t| t.shallow_clone()))
        .collect();
    time("two addmm critics fwd+run_backward", 100, || {
        let q = two(&x);
        let _ = Tensor::run_backward(
            &[q[0].sum(Kind::Float) + q[1].sum(Kind::Float)],
            &leaves2,
            false,
            false,
        );
    });
    let two_ip = |x: &Tensor| -> Vec<Tensor> {
        w.iter()
            .map(|p| {
                let h1 = p[1].addmm(x, &p[0]).relu_();
                let h2 = p[3].addmm(&h1, &p[2]).relu_();
                p[5].addmm(&h2, &p[4])
            })
            .collect()
    };
    time("two addmm relu_ fwd+run_backward", 100, || {
        let q = two_ip(&x);
        let _ = Tensor::run_backward(
            &[q[0].sum(Kind::Float) + q[1].sum(Kind::Float)],
            &leaves2,
            false,
            false,
        );
    });
    let two_lin = |x: &Tensor| -> Vec<Tensor> {
        w.iter()
            .map(|p| {
                let h1 = x.linear(&p[0].tr(), Some(&p[1])).relu_();
                let h2 = h1.linear(&p[2].tr(), Some(&p[3])).relu_();
                h2.linear(&p[4].tr(), Some(&p[5]))
            })
            .collect()
    };
    time("two linear relu_ fwd+run_backward", 100, || {
        let q = two_lin(&x);
        let _ = Tensor::run_backward(
            &[q[0].sum(Kind::Float) + q[1].sum(Kind::Float)],
            &leaves2,
            false,
            false,
        );
    });
    let wl = [
        w1.shallow_clone(),
        b1.shallow_clone(),
        w2.shallow_clone(),
        b2.shallow_clone(),
        w3.shallow_clone(),
        b3.shallow_clone(),
    ];
    time("wide first + bmm fwd+run_backward", 100, || {
        let _ = Tensor::run_backward(&[wide(&x).sum(Kind::Float)], &wl, false, false);
    });
    // input-grad only through two critics (actor step)
    let xa = x.copy().set_requires_grad(true);
    let wd: Vec<[Tensor; 6]> = w
        .iter()
        .map(|p| {
            [
                p[0].detach(),
                p[1].detach(),
                p[2].detach(),
                p[3].detach(),
                p[4].detach(),
                p[5].detach(),
            ]
        })
        .collect();
    time("two addmm detached input-grad fwd+bwd", 100, || {
        let q: Vec<Tensor> = wd
            .iter()
            .map(|p| {
                let h1 = p[1].addmm(&xa, &p[0]).relu_();
                let h2 = p[3].addmm(&h1, &p[2]).relu_();
                p[5].addmm(&h2, &p[4])
            })
            .collect();
        let _ = Tensor::run_backward(
            &[q[0].min_other(&q[1]).sum(Kind::Float)],
            &[&xa],
            false,
            false,
        );
    });
    let flat = Tensor::randn([164_000], opts);
    let gr = Tensor::randn([164_000], opts);
    let mut adam = rl_controller::sac::adam::Adam::new(&flat, 3e-4);
    let mut flat = flat;
    time("adam 164k", 200, || {
        adam.step(&mut flat, &gr);
    });
    {
        let mut m = Tensor::zeros([164_000], opts);
        let g = Tensor::randn([164_000], opts);
        let mut v = g.square();
        let out = g.zeros_like();
        time("  lerp_ 164k", 500, || {
            let _ = m.lerp_(&g, 0.1);
        });
        time("  square 164k (alloc)", 500, || {
            let _ = g.square();
        });
        time("  square_out 164k", 500, || {
            let _ = g.square_out(&out);
        });
        time("  sqrt 164k (alloc)", 500, || {
            let _ = v.sqrt();
        });
        time("  sqrt_out 164k", 500, || {
            let _ = v.sqrt_out(&out);
        });
        time("  mul_scalar_ 164k", 500, || {
            let _ = v.g_mul_scalar_(1.0);
        });
        time("  addcdiv_ 164k", 500, || {
            let _ = m.addcdiv_(&g, &v);
        });
        time("  addcmul_ 164k", 500, || {
            let _ = v.addcmul_(&g, &g);
        });
        time("  zeros 164k", 500, || {
            let _ = g.zeros_like();
        });
        time("  empty 164k", 500, || {
            let _ = g.empty_like();
        });
    }
    {
        let r = |a: i64, b: i64| Tensor::randn([a, b], opts);
        let (h2, wh, g) = (r(256, 256), r(256, 30), r(256, 30));
        let (o, g1, w2) = (r(256, 48), r(256, 256), r(256, 256));
        let f = |m: f64, k: f64, n: f64, us: f64| 2.0 * m * k * n / us / 1e3;
        let t = time("  mm h2[256x256] @ Wh[256x30]", 500, || {
            let _ = h2.mm(&wh);
        });
        println!("      {:.0} GFLOP/s", f(256., 256., 30., t));
        let t = time("  mm h2^T @ g[256x30] (W grad)", 500, || {
            let _ = h2.tr().mm(&g);
        });
        println!("      {:.0} GFLOP/s", f(256., 256., 30., t));
        let t = time("  mm g[256x30] @ Wh^T (input grad)", 500, || {
            let _ = g.mm(&wh.tr());
        });
        println!("      {:.0} GFLOP/s", f(256., 30., 256., t));
        let t = time("  mm obs^T[48x256] @ g1 (W1 grad)", 500, || {
            let _ = o.tr().mm(&g1);
        });
        println!("      {:.0} GFLOP/s", f(48., 256., 256., t));
        let t = time("  mm obs @ W1[48x256]", 500, || {
            let _ = o.mm(&g1.narrow(0, 0, 48));
        });
        println!("      {:.0} GFLOP/s", f(256., 48., 256., t));
        let t = time("  mm g1 @ W2^T (input grad)", 500, || {
            let _ = g1.mm(&w2.tr());
        });
        println!("      {:.0} GFLOP/s", f(256., 256., 256., t));
        let t = time("  mm h^T @ g1 (W2 grad)", 500, || {
            let _ = h2.tr().mm(&g1);
        });
        println!("      {:.0} GFLOP/s", f(256., 256., 256., t));
        let w2t = w2.tr().contiguous();
        let t = time("  mm g1 @ W2^T (W2^T contiguous)", 500, || {
            let _ = g1.mm(&w2t);
        });
        println!("      {:.0} GFLOP/s", f(256., 256., 256., t));
    }
    // raw matmul rates
    let a256 = Tensor::randn([256, 256], opts);
    time("mm 256x256x256", 500, || {
        let _ = a256.mm(&a256);
    });
    let a63 = Tensor::randn([256, 63], opts);
    let w63 = Tensor::randn([63, 512], opts);
    time("mm 256x63x512", 500, || {
        let _ = a63.mm(&w63);
    });
    time("mm 63x256x512 (w grad, t)", 500, || {
        let _ = a63.tr().mm(&a256);
    });
    let big = Tensor::randn([164_000], opts);
    time("elementwise mul_ 164k", 500, || {
        let _ = big.shallow_clone().g_mul_scalar_(1.0);
    });
    let mut replay = rl_controller::sac::ReplayBuffer::new(100_000, obs as usize, act as usize);
    let o = vec![0.1f32; obs as usize];
    let a = vec![0.0f32; act as usize];
    for _ in 0..2000 {
        replay.push(&o, &a, 0.0, &o, false, false);
    }
    let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(0);
    time("replay sample 256", 500, || {
        let _ = replay.sample(256, &mut rng);
    });
    time("act (batch 1, stochastic)", 2000, || {
        let _ = sac.act(&o, false);
    });
}
