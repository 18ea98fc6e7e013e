//! The lumped RC network and its integrator.
//!
//! Nodes: one hot spot per core (capacity `C_c`), the die (`C_d`), the board/spreader (`C_b`) and
//! the sink (`C_s`); the environment is a boundary temperature `T_e(t)`. Topology is a tree:
//!
//! ```text
//! core_i ──G_cd── die ──G_db── board ──G_bs── sink ──G_se── environment
//!   P_i             P_uncore
//! ```
//!
//! `C dT/dt = P + Σ G (T_neighbour − T)` per node, integrated with **backward (implicit) Euler**
//! on sub-steps of `h`: unconditionally stable, exact at steady state, and conserving energy
//! exactly in the discrete sense (`Σ C ΔT = h·(ΣP − G_se·(T_s' − T_e'))`). The implicit system is
//! solved in O(n) by eliminating the cores into the die row and running the Thomas algorithm on
//! the remaining 3 × 3 tridiagonal chain. Power is evaluated at the start of each sub-step
//! (leakage lags by one sub-step, far below its own time scale).

use serde::{Deserialize, Serialize};

use super::config::ThermalConfig;

/// Temperatures of every node, °C.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NodeTemps {
    /// Core hot spots, one per core (core 0 first).
    pub cores_c: Vec<f64>,
    /// Die and package.
    pub die_c: f64,
    /// Board and heat spreader.
    pub board_c: f64,
    /// Sink (heatsink on ground, heat-pipe interface on the ISS).
    pub sink_c: f64,
}

impl NodeTemps {
    /// Every node at one temperature.
    pub fn uniform(num_cores: usize, temp_c: f64) -> NodeTemps {
        NodeTemps {
            cores_c: vec![temp_c; num_cores],
            die_c: temp_c,
            board_c: temp_c,
            sink_c: temp_c,
        }
    }
}

/// The RC network with its sub-step `h` folded into precomputed coefficients.
#[derive(Debug, Clone)]
pub struct RcNetwork {
    c_core: f64,
    c_die: f64,
    c_board: f64,
    c_sink: f64,
    g_cd: f64,
    g_db: f64,
    g_bs: f64,
    g_se: f64,
    h_s: f64,
    // Backward-Euler coefficients for sub-step h.
    a_core: f64,
    beta: f64,
    inv_core_row: f64,
}

impl RcNetwork {
    /// Builds the network for a validated config and sub-step `h_s`.
    pub fn new(cfg: &ThermalConfig, h_s: f64) -> RcNetwork {
        let g_cd = 1.0 / cfg.core_die_k_per_w;
        let a_core = cfg.core_j_per_k / h_s;
        RcNetwork {
            c_core: cfg.core_j_per_k,
            c_die: cfg.die_j_per_k,
            c_board: cfg.board_j_per_k,
            c_sink: cfg.sink_j_per_k,
            g_cd,
            g_db: 1.0 / cfg.die_board_k_per_w,
            g_bs: 1.0 / cfg.board_sink_k_per_w,
            g_se: 1.0 / cfg.sink_env_k_per_w,
            h_s,
            a_core,
            beta: g_cd / (a_core + g_cd),
            inv_core_row: 1.0 / (a_core + g_cd),
        }
    }

    /// The sub-step, s.
    pub fn substep_s(&self) -> f64 {
        self.h_s
    }

    /// Advances `temps` by one sub-step with per-core powers `core_power_w` (W, one per core),
    /// uncore power at the die and the environment at the end of the sub-step. Returns the heat
    /// rejected to the environment during the sub-step, J.
    pub fn substep(
        &self,
        temps: &mut NodeTemps,
        core_power_w: &[f64],
        uncore_w: f64,
        env_c: f64,
    ) -> f64 {
        let h = self.h_s;
        let n = temps.cores_c.len() as f64;
        // Core rows: T_i' = alpha_i + beta·T_d'.
        let mut sum_alpha = 0.0;
        for (t, p) in temps.cores_c.iter_mut().zip(core_power_w) {
            let alpha = (self.a_core * *t + p) * self.inv_core_row;
            *t = alpha; // provisional, completed below once T_d' is known
            sum_alpha += alpha;
        }
        let (a_d, a_b, a_s) = (self.c_die / h, self.c_board / h, self.c_sink / h);
        // Tridiagonal chain die–board–sink.
        let b1 = a_d + n * self.g_cd * (1.0 - self.beta) + self.g_db;
        let c1 = -self.g_db;
        let d1 = a_d * temps.die_c + uncore_w + self.g_cd * sum_alpha;
        let a2 = -self.g_db;
        let b2 = a_b + self.g_db + self.g_bs;
        let c2 = -self.g_bs;
        let d2 = a_b * temps.board_c;
        let a3 = -self.g_bs;
        let b3 = a_s + self.g_bs + self.g_se;
        let d3 = a_s * temps.sink_c + self.g_se * env_c;
        let c1p = c1 / b1;
        let d1p = d1 / b1;
        let b2p = b2 - a2 * c1p;
        let c2p = c2 / b2p;
        let d2p = (d2 - a2 * d1p) / b2p;
        let sink = (d3 - a3 * d2p) / (b3 - a3 * c2p);
        let board = d2p - c2p * sink;
        let die = d1p - c1p * board;
        for t in &mut temps.cores_c {
            *t += self.beta * die;
        }
        temps.die_c = die;
        temps.board_c = board;
        temps.sink_c = sink;
        h * self.g_se * (sink - env_c)
    }

    /// The analytic steady state under constant powers and environment: the network is a
    /// series chain, so `T_s = T_e + P/G_se`, `T_b = T_s + P/G_bs`, `T_d = T_b + P/G_db`,
    /// `T_i = T_d + P_i/G_cd`, with `P` the total power.
    pub fn steady_state(&self, core_power_w: &[f64], uncore_w: f64, env_c: f64) -> NodeTemps {
        let total_w: f64 = core_power_w.iter().sum::<f64>() + uncore_w;
        let sink_c = env_c + total_w / self.g_se;
        let board_c = sink_c + total_w / self.g_bs;
        let die_c = board_c + total_w / self.g_db;
        NodeTemps {
            cores_c: core_power_w.iter().map(|p| die_c + p / self.g_cd).collect(),
            die_c,
            board_c,
            sink_c,
        }
    }

    /// Heat stored in the network relative to every node at 0 °C, J.
    pub fn stored_energy_j(&self, temps: &NodeTemps) -> f64 {
        self.c_core * temps.cores_c.iter().sum::<f64>()
            + self.c_die * temps.die_c
            + self.c_board * temps.board_c
            + self.c_sink * temps.sink_c
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Scenario, SimConfig};

    fn network() -> RcNetwork {
        RcNetwork::new(&SimConfig::preset(Scenario::Ground).thermal, 0.1)
    }

    fn powers() -> Vec<f64> {
        (0..16).map(|i| 0.5 + 0.07 * i as f64).collect()
    }

    #[test]
    fn integrator_matches_analytic_steady_state_under_constant_power() {
        let net = network();
        let p = powers();
        let mut t = NodeTemps::uniform(16, 20.0);
        // 4 h of simulated time: ≫ the slowest time constant (≈20 min).
        for _ in 0..(4 * 36_000) {
            net.substep(&mut t, &p, 4.0, 20.0);
        }
        let ss = net.steady_state(&p, 4.0, 20.0);
        for (a, b) in t.cores_c.iter().zip(&ss.cores_c) {
            assert!((a - b).abs() < 0.1, "core {a} vs analytic {b}");
        }
        assert!((t.die_c - ss.die_c).abs() < 0.1);
        assert!((t.board_c - ss.board_c).abs() < 0.1);
        assert!((t.sink_c - ss.sink_c).abs() < 0.1);
        // And the analytic answer is not trivial: the hottest core is well above ambient.
        assert!(ss.cores_c[15] > 50.0, "{}", ss.cores_c[15]);
    }

    #[test]
    fn energy_in_equals_stored_plus_rejected() {
        let net = network();
        let mut t = NodeTemps::uniform(16, 25.0);
        let e0 = net.stored_energy_j(&t);
        let (mut e_in, mut e_out) = (0.0, 0.0);
        for k in 0..20_000 {
            // Time-varying power and environment exercise every term.
            let p: Vec<f64> = powers()
                .iter()
                .map(|p| p * (1.0 + 0.5 * ((k / 300) % 2) as f64))
                .collect();
            let env = 20.0 + 5.0 * (k as f64 / 3000.0).sin();
            e_in += 0.1 * (p.iter().sum::<f64>() + 4.0);
            e_out += net.substep(&mut t, &p, 4.0, env);
        }
        let stored = net.stored_energy_j(&t) - e0;
        let residual = e_in - e_out - stored;
        assert!(
            residual.abs() < 1e-6 * e_in,
            "residual {residual} J of {e_in} J in"
        );
        assert!(
            stored.abs() > 1000.0,
            "the test must actually heat the network: {stored}"
        );
    }

    #[test]
    fn time_constants_are_seconds_for_the_die_and_minutes_for_the_sink() {
        let net = network();
        let p = powers();
        let ss = net.steady_state(&p, 4.0, 20.0);
        let mut t = NodeTemps::uniform(16, 20.0);
        let (mut die_63_s, mut sink_63_s) = (None, None);
        for k in 1..=72_000 {
            net.substep(&mut t, &p, 4.0, 20.0);
            let s = k as f64 * 0.1;
            if die_63_s.is_none() && t.die_c - t.board_c >= 0.632 * (ss.die_c - ss.board_c) {
                die_63_s = Some(s);
            }
            if sink_63_s.is_none() && t.sink_c - 20.0 >= 0.632 * (ss.sink_c - 20.0) {
                sink_63_s = Some(s);
            }
        }
        let die = die_63_s.unwrap();
        let sink = sink_63_s.unwrap();
        eprintln!("calibration: 63 % rise, die over board {die} s, sink {sink} s");
        assert!((0.5..30.0).contains(&die), "die–board rise time {die} s");
        assert!((120.0..3600.0).contains(&sink), "sink rise time {sink} s");
    }
}
