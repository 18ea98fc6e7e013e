//! The SoC power model: dynamic power `C·f·V(f)²` of a fully loaded core, leakage rising
//! exponentially with temperature, and a constant uncore.
//!
//! ```text
//! V(f)        = V_min + (V_max − V_min)·(f − f_min)/(f_max − f_min)
//! P_dyn(f)    = C_eff · f · V(f)²                               (online, fully loaded)
//! P_leak(f,T) = P_leak,ref · V(f)/V_max · exp(k·(T − T_ref))    (× offline_leak_fraction when offline)
//! ```
//!
//! Per-operating-point factors are computed once, so evaluating a core costs one `exp`.

use super::config::SocConfig;

/// Precomputed power model of one core type.
#[derive(Debug, Clone)]
pub struct PowerModel {
    dynamic_w: Vec<f64>,
    /// `P_leak,ref · V/V_max · exp(−k·T_ref)` per operating point.
    leak_prefactor_w: Vec<f64>,
    leak_per_k: f64,
    offline_leak_fraction: f64,
    voltage_v: Vec<f64>,
}

impl PowerModel {
    /// Builds the model for a validated [`SocConfig`].
    pub fn new(soc: &SocConfig) -> PowerModel {
        let f_min = f64::from(soc.opp_khz[0]);
        let f_max = f64::from(soc.opp_khz[soc.opp_khz.len() - 1]);
        let voltage_v: Vec<f64> = soc
            .opp_khz
            .iter()
            .map(|&khz| {
                let x = if f_max > f_min {
                    (f64::from(khz) - f_min) / (f_max - f_min)
                } else {
                    1.0
                };
                soc.volt_min_v + (soc.volt_max_v - soc.volt_min_v) * x
            })
            .collect();
        let dynamic_w = soc
            .opp_khz
            .iter()
            .zip(&voltage_v)
            .map(|(&khz, &v)| soc.ceff_nf * 1e-9 * f64::from(khz) * 1e3 * v * v)
            .collect();
        let leak_prefactor_w = voltage_v
            .iter()
            .map(|&v| {
                soc.leak_ref_w * v / soc.volt_max_v * (-soc.leak_per_k * soc.leak_ref_temp_c).exp()
            })
            .collect();
        PowerModel {
            dynamic_w,
            leak_prefactor_w,
            leak_per_k: soc.leak_per_k,
            offline_leak_fraction: soc.offline_leak_fraction,
            voltage_v,
        }
    }

    /// Core supply voltage at an operating point, V.
    pub fn voltage_v(&self, opp_index: usize) -> f64 {
        self.voltage_v[opp_index]
    }

    /// Dynamic power of an online, fully loaded core at an operating point, W.
    pub fn dynamic_w(&self, opp_index: usize) -> f64 {
        self.dynamic_w[opp_index]
    }

    /// Leakage of a core at an operating point and temperature, W.
    pub fn leakage_w(&self, opp_index: usize, online: bool, temp_c: f64) -> f64 {
        let gate = if online {
            1.0
        } else {
            self.offline_leak_fraction
        };
        gate * self.leak_prefactor_w[opp_index] * (self.leak_per_k * temp_c).exp()
    }

    /// Total power of one core (dynamic when online, plus leakage), W.
    pub fn core_w(&self, opp_index: usize, online: bool, temp_c: f64) -> f64 {
        let dynamic = if online {
            self.dynamic_w[opp_index]
        } else {
            0.0
        };
        dynamic + self.leakage_w(opp_index, online, temp_c)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Scenario, SimConfig};

    #[test]
    fn dynamic_power_is_c_f_v_squared() {
        let soc = SimConfig::preset(Scenario::Ground).soc;
        let m = PowerModel::new(&soc);
        let top = soc.opp_khz.len() - 1;
        assert!((m.dynamic_w(top) - 0.75e-9 * 2.0e9 * 1.0).abs() < 1e-12);
        assert!((m.dynamic_w(0) - 0.75e-9 * 1.0e9 * 0.64).abs() < 1e-12);
        assert!((m.voltage_v(5) - 0.9).abs() < 1e-12);
        assert!(m.dynamic_w.windows(2).all(|w| w[0] < w[1]));
    }

    #[test]
    fn leakage_doubles_every_35_k_and_gating_cuts_it() {
        let soc = SimConfig::preset(Scenario::Iss).soc;
        let m = PowerModel::new(&soc);
        let top = soc.opp_khz.len() - 1;
        assert!((m.leakage_w(top, true, 25.0) - 0.08).abs() < 1e-12);
        let ratio = m.leakage_w(top, true, 25.0 + 35.0) / m.leakage_w(top, true, 25.0);
        assert!((ratio - 2.0).abs() < 0.02, "{ratio}");
        assert!((m.core_w(top, false, 25.0) - 0.008).abs() < 1e-12);
    }
}
