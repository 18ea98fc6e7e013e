//! [`Backprop`]: the gradients of one SAC update written out, into buffers allocated once.
//!
//! Through autograd an update recorded a graph of some sixty nodes, allocated every activation
//! and gradient afresh, copied the transposed weight gradients into place and dispatched one
//! libtorch op per elementwise step. Written out, an update is its matmuls (`matmul.rs`, straight
//! into preallocated outputs: the weight gradients land in one flat buffer per network, ready for
//! Adam) plus a few fused loops; the transcendental functions stay libtorch's vectorised ones.
//! The tests in `agent.rs` check it against autograd: same losses, same parameters after a step.
//!
//! Conventions: a network is a chain of `x·W + b` layers (`W` is `[in, out]`), ReLU between
//! them; the loss gradient of an output `[B, out]` is back-propagated layer by layer: weight
//! gradient `inputᵀ·g`, bias gradient the column sums of `g`, input gradient `g·Wᵀ` masked where the input's
//! ReLU was off (libtorch's `threshold_backward`).

use tch::{Device, Kind, Tensor};

use super::actor::{Actor, HALF_LN_2PI, SQUASH_EPS};
use super::adam::{Adam, Step};
use super::critic::TwinCritic;
use super::flat::FlatParams;
use super::matmul::{Backend, Op, mm};
use super::replay::Batch;
use super::span::{slice, slice_mut};

/// One network's parameters (or gradients) inside a flat buffer: the weight and bias (as a
/// `[1, out]` row) of each layer with their offsets in the buffer, and the first layer's
/// weight split into row blocks, one per input piece (the critics take observation and action
/// as two pieces).
#[derive(Debug)]
struct Net {
    flat: Tensor,
    w: Vec<Tensor>,
    b: Vec<Tensor>,
    w_offset: Vec<i64>,
    b_offset: Vec<i64>,
    first: Vec<Tensor>,
}

impl Net {
    /// Views of `buf`, a buffer laid out like `p`: layer `l`'s weight is slot `w_at(l)`, its
    /// bias slot `w_at(l) + bias_after`; the first layer's rows split by `pieces` (widths).
    fn new(
        p: &FlatParams,
        buf: &Tensor,
        layers: usize,
        w_at: impl Fn(usize) -> usize,
        bias_after: usize,
        pieces: &[i64],
    ) -> Self {
        let views = p.views_of(buf);
        let w: Vec<Tensor> = (0..layers)
            .map(|l| views[w_at(l)].shallow_clone())
            .collect();
        let b = (0..layers)
            .map(|l| {
                let v = &views[w_at(l) + bias_after];
                v.view([1, v.size()[0]])
            })
            .collect();
        let mut first = Vec::with_capacity(pieces.len());
        let mut row = 0;
        for &piece in pieces {
            first.push(w[0].narrow(0, row, piece));
            row += piece;
        }
        Net {
            flat: buf.shallow_clone(),
            w,
            b,
            w_offset: (0..layers).map(|l| p.offset(w_at(l))).collect(),
            b_offset: (0..layers)
                .map(|l| p.offset(w_at(l) + bias_after))
                .collect(),
            first,
        }
    }

    fn actor(p: &FlatParams, buf: &Tensor, layers: usize, obs: i64) -> Self {
        Net::new(p, buf, layers, |l| 2 * l, 1, &[obs])
    }

    fn critic(p: &FlatParams, buf: &Tensor, c: usize, obs: i64, act: i64) -> Self {
        let layers = p.tensor_count() / 4;
        Net::new(p, buf, layers, |l| 4 * l + c, 2, &[obs, act])
    }

    fn layers(&self) -> usize {
        self.w.len()
    }
}

/// The activations of one pass through a network: each hidden layer's output after ReLU,
/// and the output layer's.
#[derive(Debug)]
struct Pass {
    hidden: Vec<Tensor>,
    out: Tensor,
}

impl Pass {
    fn new(batch: i64, hidden: &[i64], out: i64) -> Self {
        Pass {
            hidden: hidden.iter().map(|&h| zeros([batch, h])).collect(),
            out: zeros([batch, out]),
        }
    }
}

/// A squashed Gaussian sample and what its gradient needs, each `[B, A]`, and log π.
#[derive(Debug)]
struct Squash {
    log_std: Tensor,
    std: Tensor,
    action: Tensor,
    /// ln(1 − a² + ε).
    log_t: Tensor,
    logp: Vec<f32>,
    act: usize,
}

impl Squash {
    fn new(batch: i64, act: i64) -> Self {
        Squash {
            log_std: zeros([batch, act]),
            std: zeros([batch, act]),
            action: zeros([batch, act]),
            log_t: zeros([batch, act]),
            logp: vec![0.0; batch as usize],
            act: act as usize,
        }
    }
}

fn zeros(shape: [i64; 2]) -> Tensor {
    Tensor::zeros(shape, (Kind::Float, Device::Cpu))
}

/// Scratch for the updates of one learner at one batch size.
#[derive(Debug)]
pub(crate) struct Backprop {
    backend: Backend,
    batch: i64,
    act: usize,
    log_std_bounds: (f32, f32),
    actor: Net,
    actor_grad: Net,
    critic: [Net; 2],
    target: [Net; 2],
    critic_grad: [Net; 2],
    pi: Pass,
    pi_sample: Squash,
    next: Pass,
    next_sample: Squash,
    q: [Pass; 2],
    g_hidden: Vec<Tensor>,
    g_q: Tensor,
    g_act: Tensor,
    /// The action gradient of one critic's rows, before it is added into `g_act`.
    g_part: Tensor,
    /// Per critic, the batch rows where it is the minimum, with their share of the gradient.
    rows: [Vec<(usize, f32)>; 2],
    g_head: Tensor,
    y: Vec<f32>,
    /// The noise of the last [`Backprop::policy`] (a handle, not a copy).
    pi_eps: Tensor,
    /// Policy noise for the batch (refilled by [`super::agent::Sac::update`]).
    pub(crate) eps_pi: Tensor,
    /// Policy noise for the next states.
    pub(crate) eps_next: Tensor,
}

impl Backprop {
    /// Buffers for `actor` and `critic` (and views of their parameters, which stay valid: the
    /// parameters are only ever written in place) at batch size `batch`.
    pub(crate) fn new(
        actor: &Actor,
        critic: &TwinCritic,
        obs: usize,
        hidden: &[usize],
        batch: usize,
    ) -> Self {
        let (o, a, b) = (obs as i64, actor.act_dim() as i64, batch as i64);
        let hidden: Vec<i64> = hidden.iter().map(|&h| h as i64).collect();
        let layers = critic.layers();
        let actor_grad_flat = actor.params.flat.detach().zeros_like();
        let critic_grad_flat = critic.params.flat.detach().zeros_like();
        let twin = |buf: &Tensor| [0, 1].map(|c| Net::critic(&critic.params, buf, c, o, a));
        let (lo, hi) = actor.log_std_bounds();
        Backprop {
            backend: super::kernels::active().products,
            batch: b,
            act: a as usize,
            log_std_bounds: (lo as f32, hi as f32),
            actor: Net::actor(&actor.params, &actor.params.flat, layers, o),
            actor_grad: Net::actor(&actor.params, &actor_grad_flat, layers, o),
            critic: twin(&critic.params.flat),
            target: twin(&critic.target.flat),
            critic_grad: twin(&critic_grad_flat),
            pi: Pass::new(b, &hidden, 2 * a),
            pi_sample: Squash::new(b, a),
            next: Pass::new(b, &hidden, 2 * a),
            next_sample: Squash::new(b, a),
            q: [Pass::new(b, &hidden, 1), Pass::new(b, &hidden, 1)],
            g_hidden: hidden.iter().map(|&h| zeros([b, h])).collect(),
            g_q: zeros([b, 1]),
            g_act: zeros([b, a]),
            g_part: zeros([b, a]),
            rows: [Vec::with_capacity(batch), Vec::with_capacity(batch)],
            g_head: zeros([b, 2 * a]),
            y: vec![0.0; batch],
            pi_eps: zeros([b, a]),
            eps_pi: zeros([b, a]),
            eps_next: zeros([b, a]),
        }
    }

    /// The last update's critic and actor gradients, laid out like their parameters.
    #[cfg(test)]
    pub(crate) fn gradients(&self) -> (&Tensor, &Tensor) {
        (&self.critic_grad[0].flat, &self.actor_grad.flat)
    }

    /// The batch size these buffers are for.
    pub(crate) fn batch(&self) -> usize {
        self.batch as usize
    }

    /// Samples the policy at the batch's observations with noise `eps` (kept for the actor's
    /// gradient); returns mean log π.
    pub(crate) fn policy(&mut self, obs: &Tensor, eps: &Tensor) -> f64 {
        self.pi_eps = eps.shallow_clone();
        forward(self.backend, &self.actor, &[obs], &mut self.pi);
        squash(&self.pi.out, eps, self.log_std_bounds, &mut self.pi_sample);
        mean(&self.pi_sample.logp)
    }

    /// The critic target `y = r + γ (1 − terminated)(minᵢ Q̄ᵢ(s′, a′) − α log π(a′|s′))`, with
    /// `a′` drawn with noise `eps`.
    pub(crate) fn target(&mut self, batch: &Batch, eps: &Tensor, alpha: f32, gamma: f32) {
        forward(
            self.backend,
            &self.actor,
            &[&batch.next_obs],
            &mut self.next,
        );
        squash(
            &self.next.out,
            eps,
            self.log_std_bounds,
            &mut self.next_sample,
        );
        let a_next = &self.next_sample.action;
        for (net, pass) in self.target.iter().zip(&mut self.q) {
            forward(self.backend, net, &[&batch.next_obs, a_next], pass);
        }
        // SAFETY: distinct allocations of the learner (span.rs), no libtorch op while these slices live.
        let (q1, q2) = unsafe { (slice(&self.q[0].out), slice(&self.q[1].out)) };
        // SAFETY: distinct allocations of the learner (span.rs), no libtorch op while these slices live.
        let (r, done) = unsafe { (slice(&batch.reward), slice(&batch.terminated)) };
        for (i, y) in self.y.iter_mut().enumerate() {
            let soft = q1[i].min(q2[i]) - alpha * self.next_sample.logp[i];
            *y = r[i] + (1.0 - done[i]) * gamma * soft;
        }
    }

    /// The gradient of `½ Σᵢ mean (Qᵢ(s, a) − y)²` into the critics' gradient buffer, and
    /// one step of `adam` on the critics from it; returns the loss. Call [`Backprop::target`]
    /// first.
    pub(crate) fn critic_step(&mut self, batch: &Batch, adam: &mut Adam) -> f64 {
        let step = adam.begin();
        let inv_b = 1.0 / self.batch as f32;
        let mut loss = 0.0f64;
        for c in 0..2 {
            let xs = [&batch.obs, &batch.act];
            forward(self.backend, &self.critic[c], &xs, &mut self.q[c]);
            // SAFETY: distinct allocations of the learner (span.rs), no libtorch op while these slices live.
            let q = unsafe { slice(&self.q[c].out) };
            // SAFETY: distinct allocations of the learner (span.rs), no libtorch op while these slices live.
            let g = unsafe { slice_mut(&mut self.g_q) };
            for ((g, &q), &y) in g.iter_mut().zip(q).zip(&self.y) {
                let d = q - y;
                loss += f64::from(d) * f64::from(d);
                *g = d * inv_b;
            }
            let update = Update {
                grad: &self.critic_grad[c],
                adam: &mut *adam,
                step,
            };
            backward(
                self.backend,
                &self.critic[c],
                &xs,
                &self.q[c],
                &self.g_q,
                &mut self.g_hidden,
                update,
            );
        }
        0.5 * loss / f64::from(self.batch as f32)
    }

    /// The gradient of `mean(α log π − minᵢ Qᵢ(s, ã))` with respect to the actor's
    /// parameters into the actor's gradient buffer (through the critics as they are now,
    /// no critic weight gradient), and one step of `adam` on the actor from it; returns the
    /// loss. Call [`Backprop::policy`] first.
    pub(crate) fn actor_step(&mut self, obs: &Tensor, alpha: f32, adam: &mut Adam) -> f64 {
        let inv_b = 1.0 / self.batch as f32;
        let xs = [obs, &self.pi_sample.action];
        for c in 0..2 {
            forward(self.backend, &self.critic[c], &xs, &mut self.q[c]);
        }
        let mut loss = 0.0f64;
        {
            // SAFETY: distinct allocations of the learner (span.rs), no libtorch op while these slices live.
            let (q1, q2) = unsafe { (slice(&self.q[0].out), slice(&self.q[1].out)) };
            for (i, &lp) in self.pi_sample.logp.iter().enumerate() {
                loss += f64::from(alpha * lp - q1[i].min(q2[i]));
            }
        }
        self.min_q_action_grad();
        self.head_grad(alpha * inv_b);
        let step = adam.begin();
        let update = Update {
            grad: &self.actor_grad,
            adam,
            step,
        };
        backward(
            self.backend,
            &self.actor,
            &[obs],
            &self.pi,
            &self.g_head,
            &mut self.g_hidden,
            update,
        );
        loss / f64::from(self.batch as f32)
    }

    /// ∂/∂a of `−mean minᵢ Qᵢ(s, a)` into `g_act`, through the critics as they are now.
    ///
    /// A sample's gradient flows through the critic that is its minimum only (a tie splits it
    /// in half between the two, as libtorch's `minimum` does), so each critic is
    /// back-propagated on its own samples alone: the rows are gathered, about half the batch
    /// each, instead of running both critics over the whole batch with zero rows.
    fn min_q_action_grad(&mut self) {
        let inv_b = 1.0 / self.batch as f32;
        {
            // SAFETY: distinct allocations of the learner (span.rs), no libtorch op while these slices live.
            let (q1, q2) = unsafe { (slice(&self.q[0].out), slice(&self.q[1].out)) };
            let [first, second] = &mut self.rows;
            first.clear();
            second.clear();
            for (i, (&a, &b)) in q1.iter().zip(q2).enumerate() {
                if a <= b {
                    first.push((i, if a == b { 0.5 } else { 1.0 }));
                }
                if b <= a {
                    second.push((i, if a == b { 0.5 } else { 1.0 }));
                }
            }
            // SAFETY: as above.
            unsafe { slice_mut(&mut self.g_act) }.fill(0.0);
        }
        for c in 0..2 {
            let rows = &self.rows[c];
            if rows.is_empty() {
                continue;
            }
            let (net, pass) = (&self.critic[c], &self.q[c]);
            let m = rows.len() as i64;
            let mut g = self.g_q.narrow(0, 0, m);
            // SAFETY: as above.
            for (g, &(_, share)) in unsafe { slice_mut(&mut g) }.iter_mut().zip(rows) {
                *g = -share * inv_b;
            }
            for l in (1..net.layers()).rev() {
                let mut dst = self.g_hidden[l - 1].narrow(0, 0, m);
                // SAFETY: distinct allocations of the learner (span.rs): a gradient buffer
                // from the one above and a parameter; no other access during the loops.
                unsafe {
                    mm(self.backend, &dst, &g, Op::N, &net.w[l], Op::T, false);
                    relu_mask_rows(slice_mut(&mut dst), slice(&pass.hidden[l - 1]), rows);
                }
                g = dst;
            }
            let mut part = self.g_part.narrow(0, 0, m);
            let a_dim = self.act;
            // SAFETY: as above; `part` and `g_act` are separate buffers.
            unsafe {
                mm(self.backend, &part, &g, Op::N, &net.first[1], Op::T, false);
                let g_act = slice_mut(&mut self.g_act);
                for (r, &(i, _)) in rows.iter().enumerate() {
                    let src = &slice_mut(&mut part)[r * a_dim..(r + 1) * a_dim];
                    for (d, &x) in g_act[i * a_dim..(i + 1) * a_dim].iter_mut().zip(src) {
                        *d += x;
                    }
                }
            }
        }
    }

    /// The gradient at the actor's head `[mean | log std]` from the action gradient through
    /// the critics (`g_act`) and from `k·log π` (`k = α/B`).
    fn head_grad(&mut self, k: f32) {
        let a_dim = self.act;
        let s = &self.pi_sample;
        // SAFETY: distinct allocations of the learner (span.rs), no libtorch op while these slices live.
        let (act, std, eps) = unsafe { (slice(&s.action), slice(&s.std), slice(&self.pi_eps)) };
        // SAFETY: distinct allocations of the learner (span.rs), no libtorch op while these slices live.
        let (raw, g_act) = unsafe { (slice(&self.pi.out), slice(&self.g_act)) };
        let (lo, hi) = self.log_std_bounds;
        // SAFETY: distinct allocations of the learner (span.rs), no libtorch op while these slices live.
        let g_head = unsafe { slice_mut(&mut self.g_head) };
        for i in 0..self.batch as usize {
            for j in 0..a_dim {
                let n = i * a_dim + j;
                let (h_mean, h_std) = (i * 2 * a_dim + j, i * 2 * a_dim + a_dim + j);
                let (a, a2) = (act[n], act[n] * act[n]);
                // log π = Σ (−ε²/2 − log σ − ln 2π/2) − Σ ln(1 − a² + ε_sq); a = tanh(μ + σ ε).
                let g_a = g_act[n] + k * 2.0 * a / (1.0 - a2 + SQUASH_EPS as f32);
                let g_u = g_a * (1.0 - a2);
                g_head[h_mean] = g_u;
                let inside = raw[h_std] >= lo && raw[h_std] <= hi;
                g_head[h_std] = if inside {
                    g_u * eps[n] * std[n] - k
                } else {
                    0.0
                };
            }
        }
    }
}

/// Where a backward pass writes: the weight gradients into `grad` (a [`Net`] laid out like the
/// network), and Adam's `step` from them into the network's own parameters, layer by layer.
struct Update<'a> {
    grad: &'a Net,
    adam: &'a mut Adam,
    step: Step,
}

/// `net` on the input pieces `xs` (concatenated along columns), activations into `pass`.
/// Each layer is a plain matmul into its buffer, then one pass adding the bias and applying
/// ReLU (`addmm` would first copy the broadcast bias into the output, and ReLU be another pass).
fn forward(backend: Backend, net: &Net, xs: &[&Tensor], pass: &mut Pass) {
    let n = net.layers();
    for l in 0..n {
        let (done, rest) = pass.hidden.split_at_mut(l);
        let dst = if l + 1 == n {
            &mut pass.out
        } else {
            &mut rest[0]
        };
        // SAFETY: distinct allocations of the learner (span.rs): the output is a buffer of
        // `pass`, the inputs are the batch, parameters and earlier activations.
        unsafe {
            if l == 0 {
                for (i, (x, w)) in xs.iter().zip(&net.first).enumerate() {
                    mm(backend, dst, x, Op::N, w, Op::N, i > 0);
                }
            } else {
                mm(backend, dst, &done[l - 1], Op::N, &net.w[l], Op::N, false);
            }
        }
        // SAFETY: distinct allocations of the learner (span.rs), no libtorch op while these slices live.
        unsafe { add_bias(slice_mut(dst), slice(&net.b[l]), l + 1 < n) };
    }
}

/// Back-propagates `g_out`, the loss gradient at `net`'s output, through the pass that
/// [`forward`] left in `pass` for inputs `xs`, into the weight gradients and Adam's step of
/// `update`; `g_hidden` is scratch, one per hidden layer.
fn backward(
    backend: Backend,
    net: &Net,
    xs: &[&Tensor],
    pass: &Pass,
    g_out: &Tensor,
    g_hidden: &mut [Tensor],
    update: Update<'_>,
) {
    let gw = update.grad;
    let n = net.layers();
    for l in (0..n).rev() {
        let (below, at) = g_hidden.split_at_mut(l);
        let g = if l + 1 == n { g_out } else { &at[0] };
        // SAFETY (every product below): distinct allocations of the learner (span.rs): the
        // outputs are gradient buffers, the inputs activations, parameters and gradients.
        unsafe {
            if l == 0 {
                for (x, dst) in xs.iter().zip(&gw.first) {
                    mm(backend, dst, x, Op::T, g, Op::N, false);
                }
            } else {
                mm(
                    backend,
                    &gw.w[l],
                    &pass.hidden[l - 1],
                    Op::T,
                    g,
                    Op::N,
                    false,
                );
            }
        }
        // SAFETY: distinct allocations of the learner (span.rs), no libtorch op while these slices live.
        unsafe { column_sums(slice_mut(&mut gw.b[l].shallow_clone()), slice(g)) };
        if l > 0 {
            let dst = &mut below[l - 1];
            // SAFETY: as above.
            unsafe { mm(backend, dst, g, Op::N, &net.w[l], Op::T, false) };
            // SAFETY: distinct allocations of the learner (span.rs), no libtorch op while these slices live.
            unsafe { relu_mask(slice_mut(dst), slice(&pass.hidden[l - 1])) };
        }
        // Layer l's weights are no longer needed below: update them now, while they and
        // their fresh gradient are still in cache.
        update
            .adam
            .apply(update.step, &net.flat, net.w_offset[l], &gw.w[l]);
        update
            .adam
            .apply(update.step, &net.flat, net.b_offset[l], &gw.b[l]);
    }
}

/// `tanh(μ + σ ε)` and its log-probability from an actor head `[B, 2A]` (`[μ | log σ]`,
/// log σ clamped to `bounds`), as [`Actor::sample`] computes them.
fn squash(head: &Tensor, eps: &Tensor, bounds: (f32, f32), s: &mut Squash) {
    let a_dim = s.act;
    // SAFETY: distinct allocations of the learner (span.rs), no libtorch op while these slices live.
    let (h, e) = unsafe { (slice(head), slice(eps)) };
    {
        // SAFETY: distinct allocations of the learner (span.rs), no libtorch op while these slices live.
        let ls = unsafe { slice_mut(&mut s.log_std) };
        for (n, ls) in ls.iter_mut().enumerate() {
            let (i, j) = (n / a_dim, n % a_dim);
            *ls = h[i * 2 * a_dim + a_dim + j].clamp(bounds.0, bounds.1);
        }
    }
    let _ = s.log_std.exp_out(&s.std);
    {
        // SAFETY: distinct allocations of the learner (span.rs), no libtorch op while these slices live.
        let (std, u) = unsafe { (slice(&s.std), slice_mut(&mut s.action)) };
        for (n, u) in u.iter_mut().enumerate() {
            let (i, j) = (n / a_dim, n % a_dim);
            *u = h[i * 2 * a_dim + j] + std[n] * e[n];
        }
    }
    let _ = s.action.tanh_();
    {
        // SAFETY: distinct allocations of the learner (span.rs), no libtorch op while these slices live.
        let (a, t) = unsafe { (slice(&s.action), slice_mut(&mut s.log_t)) };
        for (t, &a) in t.iter_mut().zip(a) {
            *t = -(a * a) + (1.0 + SQUASH_EPS) as f32;
        }
    }
    let _ = s.log_t.log_();
    // SAFETY: distinct allocations of the learner (span.rs), no libtorch op while these slices live.
    let (ls, log_t) = unsafe { (slice(&s.log_std), slice(&s.log_t)) };
    for (i, lp) in s.logp.iter_mut().enumerate() {
        let row = i * a_dim..(i + 1) * a_dim;
        let mut gauss = 0.0f32;
        let mut jac = 0.0f32;
        for n in row {
            gauss += e[n] * e[n] * -0.5 - ls[n] - HALF_LN_2PI as f32;
            jac += log_t[n];
        }
        *lp = gauss - jac;
    }
}

fn mean(v: &[f32]) -> f64 {
    v.iter().map(|&x| f64::from(x)).sum::<f64>() / v.len() as f64
}

/// Zeroes `g` where the ReLU output `act` is not positive.
fn relu_mask(g: &mut [f32], act: &[f32]) {
    #[inline(always)]
    fn body(g: &mut [f32], act: &[f32]) {
        for (g, &a) in g.iter_mut().zip(act) {
            *g = if a > 0.0 { *g } else { 0.0 };
        }
    }
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f")]
    fn avx512(g: &mut [f32], act: &[f32]) {
        body(g, act);
    }
    #[cfg(target_arch = "x86_64")]
    if super::kernels::avx512_loops() {
        // SAFETY: the kernels take the AVX-512 loops only where the CPU has AVX-512F
        // (`kernels.rs`).
        return unsafe { avx512(g, act) };
    }
    body(g, act);
}

/// Zeroes row `r` of `g` where row `rows[r].0` of the ReLU output `act` is not positive (`g`
/// holds gathered rows of a batch whose activations are `act`).
fn relu_mask_rows(g: &mut [f32], act: &[f32], rows: &[(usize, f32)]) {
    if rows.is_empty() {
        return;
    }
    let width = g.len() / rows.len();
    for (g, &(i, _)) in g.chunks_exact_mut(width).zip(rows) {
        relu_mask(g, &act[i * width..(i + 1) * width]);
    }
}

/// `sums[j] = Σᵢ g[i][j]`, the bias gradient of a layer whose output gradient is `g` (rows of
/// `sums.len()`).
fn column_sums(sums: &mut [f32], g: &[f32]) {
    sums.fill(0.0);
    for row in g.chunks_exact(sums.len()) {
        for (s, &x) in sums.iter_mut().zip(row) {
            *s += x;
        }
    }
}

/// Adds `bias` to every row of `out` (rows of `bias.len()`), then applies ReLU if `relu`.
fn add_bias(out: &mut [f32], bias: &[f32], relu: bool) {
    #[inline(always)]
    fn body(out: &mut [f32], bias: &[f32], relu: bool) {
        for row in out.chunks_exact_mut(bias.len()) {
            for (x, &b) in row.iter_mut().zip(bias) {
                let v = *x + b;
                *x = if relu && v < 0.0 { 0.0 } else { v };
            }
        }
    }
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f")]
    fn avx512(out: &mut [f32], bias: &[f32], relu: bool) {
        body(out, bias, relu);
    }
    #[cfg(target_arch = "x86_64")]
    if super::kernels::avx512_loops() {
        // SAFETY: the kernels take the AVX-512 loops only where the CPU has AVX-512F
        // (`kernels.rs`).
        return unsafe { avx512(out, bias, relu) };
    }
    body(out, bias, relu);
}
