//! Non-learning baselines a user compares the learner against.
//!
//! - `all-max` / `all-min`: every managed core online at the top / bottom operating point.
//! - `bang-bang`: a thermostat with hysteresis: all cores to the bottom when the peak reaches
//!   `limit − high_below_limit_c`, back to the top when it falls to `limit − low_below_limit_c`.
//! - `pid`: Linux's `power_allocator` (ARM IPA) governor, on the peak sensor: a PID on the power
//!   budget around a control temperature, with the kernel's default gain estimates, its
//!   asymmetric proportional gain (`k_po` when overshooting, `k_pu` under), integration only
//!   below the cut-off and a reset below the switch-on temperature. The budget is split evenly
//!   over the managed cores (they all request the same power), and each core gets the highest
//!   operating point its share affords, from a per-core power table (the kernel's energy model).

use serde::{Deserialize, Serialize};

use super::CoreSetting;

/// Which baseline policy.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum PolicyKind {
    /// All managed cores online at the top operating point.
    AllMax,
    /// All managed cores online at the bottom operating point.
    AllMin,
    /// Thermostat with hysteresis between all-max and all-min.
    BangBang,
    /// Linux `power_allocator`-style PID on the power budget.
    Pid,
    /// Not a baseline but the plant's limit: model-predictive on the simulator's true state and
    /// RC model, the environment held at its current temperature (see [`crate::oracle`]).
    Oracle,
    /// The oracle that also knows the environment's future over its horizon.
    OracleFuture,
}

impl PolicyKind {
    /// The policy's name as the CLI spells it.
    pub fn name(self) -> &'static str {
        match self {
            PolicyKind::AllMax => "all-max",
            PolicyKind::AllMin => "all-min",
            PolicyKind::BangBang => "bang-bang",
            PolicyKind::Pid => "pid",
            PolicyKind::Oracle => "oracle",
            PolicyKind::OracleFuture => "oracle-future",
        }
    }
}

/// What a baseline sees each step.
#[derive(Debug, Clone, Copy)]
pub struct PolicyInput<'a> {
    /// Sensor readings, °C.
    pub temps_c: &'a [f64],
    /// The thermal limit, °C.
    pub limit_c: f64,
    /// Length of the operating-point table.
    pub num_opps: usize,
}

/// A non-learning policy.
pub trait Policy {
    /// Its name.
    fn name(&self) -> &'static str;
    /// Writes one setting per managed core into `out`.
    fn act(&mut self, input: &PolicyInput<'_>, out: &mut [CoreSetting]);
    /// Forgets internal state (called at each episode start).
    fn reset(&mut self) {}
}

fn fill(out: &mut [CoreSetting], opp_index: usize) {
    out.fill(CoreSetting {
        online: true,
        opp_index,
    });
}

/// All cores at the top.
#[derive(Debug, Clone, Default)]
pub struct AllMax;

impl Policy for AllMax {
    fn name(&self) -> &'static str {
        "all-max"
    }
    fn act(&mut self, input: &PolicyInput<'_>, out: &mut [CoreSetting]) {
        fill(out, input.num_opps.saturating_sub(1));
    }
}

/// All cores at the bottom.
#[derive(Debug, Clone, Default)]
pub struct AllMin;

impl Policy for AllMin {
    fn name(&self) -> &'static str {
        "all-min"
    }
    fn act(&mut self, _input: &PolicyInput<'_>, out: &mut [CoreSetting]) {
        fill(out, 0);
    }
}

/// Bang-bang thermostat parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BangBangConfig {
    /// Switch to all-min when the peak reaches `limit − high_below_limit_c`, K. Default 2: the
    /// margin a user would give a thermostat whose step can move the peak by ≈1 °C.
    pub high_below_limit_c: f64,
    /// Switch back to all-max when the peak falls to `limit − low_below_limit_c`, K. Default 4:
    /// a 2 K hysteresis band.
    pub low_below_limit_c: f64,
}

impl Default for BangBangConfig {
    fn default() -> Self {
        BangBangConfig {
            high_below_limit_c: 2.0,
            low_below_limit_c: 4.0,
        }
    }
}

/// Bang-bang thermostat.
#[derive(Debug, Clone)]
pub struct BangBang {
    cfg: BangBangConfig,
    throttled: bool,
}

impl BangBang {
    /// A thermostat that starts at full speed.
    pub fn new(cfg: BangBangConfig) -> BangBang {
        BangBang {
            cfg,
            throttled: false,
        }
    }
}

impl Policy for BangBang {
    fn name(&self) -> &'static str {
        "bang-bang"
    }
    fn act(&mut self, input: &PolicyInput<'_>, out: &mut [CoreSetting]) {
        let peak = super::peak_c(input.temps_c);
        if peak >= input.limit_c - self.cfg.high_below_limit_c {
            self.throttled = true;
        } else if peak <= input.limit_c - self.cfg.low_below_limit_c {
            self.throttled = false;
        }
        fill(
            out,
            if self.throttled {
                0
            } else {
                input.num_opps.saturating_sub(1)
            },
        );
    }
    fn reset(&mut self) {
        self.throttled = false;
    }
}

/// `power_allocator` parameters. Gains left `None` take the kernel's estimates from the
/// sustainable power and the temperature range.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PidConfig {
    /// Control ("desired") temperature below the limit, K. Default 2: the control trip sits a
    /// little below the critical one, as on typical device trees.
    pub control_below_limit_c: f64,
    /// Control temperature minus switch-on temperature, K. Default 10.
    pub temperature_range_c: f64,
    /// Power the platform sustains at the control temperature, for the managed cores, W. `None`:
    /// all managed cores at the middle operating point (the integrator's measured typical value).
    pub sustainable_power_w: Option<f64>,
    /// Proportional gain when overshooting, W/K. Default `P_sust / range`.
    pub k_po: Option<f64>,
    /// Proportional gain when under the control temperature, W/K. Default `2·P_sust / range`.
    pub k_pu: Option<f64>,
    /// Integral gain, W/(K·step). Default `10·P_sust / 1000 / range` (the kernel's).
    pub k_i: Option<f64>,
    /// Derivative gain, W·step/K. Default 0 (the kernel's).
    pub k_d: f64,
    /// Integrate only while `control − T < integral_cutoff_c`, K. Default 0 (the kernel's).
    pub integral_cutoff_c: f64,
}

impl Default for PidConfig {
    fn default() -> Self {
        PidConfig {
            control_below_limit_c: 2.0,
            temperature_range_c: 10.0,
            sustainable_power_w: None,
            k_po: None,
            k_pu: None,
            k_i: None,
            k_d: 0.0,
            integral_cutoff_c: 0.0,
        }
    }
}

/// Linux `power_allocator`-style PID on the power budget of the managed cores.
#[derive(Debug, Clone)]
pub struct Pid {
    cfg: PidConfig,
    core_power_w: Vec<f64>,
    sustainable_w: f64,
    k_po: f64,
    k_pu: f64,
    k_i: f64,
    err_integral_c: f64,
    prev_err_c: Option<f64>,
}

impl Pid {
    /// A PID for `num_managed` cores whose power at each operating point is `core_power_w`
    /// (ascending, one per table entry).
    pub fn new(cfg: PidConfig, core_power_w: Vec<f64>, num_managed: usize) -> Pid {
        let mid = core_power_w
            .get(core_power_w.len() / 2)
            .copied()
            .unwrap_or(0.0);
        let sustainable_w = cfg.sustainable_power_w.unwrap_or(mid * num_managed as f64);
        let range = cfg.temperature_range_c.max(1e-6);
        Pid {
            k_po: cfg.k_po.unwrap_or(sustainable_w / range),
            k_pu: cfg.k_pu.unwrap_or(2.0 * sustainable_w / range),
            k_i: cfg.k_i.unwrap_or(10.0 * sustainable_w / 1000.0 / range),
            cfg,
            core_power_w,
            sustainable_w,
            err_integral_c: 0.0,
            prev_err_c: None,
        }
    }

    /// The power budget for this step, W, from the peak temperature.
    pub fn budget_w(&mut self, peak_c: f64, limit_c: f64, num_managed: usize) -> f64 {
        let control_c = limit_c - self.cfg.control_below_limit_c;
        let max_w = self.core_power_w.last().copied().unwrap_or(0.0) * num_managed as f64;
        if peak_c < control_c - self.cfg.temperature_range_c {
            // Below switch-on: the kernel resets the controller and grants everything.
            self.err_integral_c = 0.0;
            self.prev_err_c = None;
            return max_w;
        }
        let err = control_c - peak_c;
        let p = if err < 0.0 { self.k_po } else { self.k_pu } * err;
        let mut i = self.k_i * self.err_integral_c;
        if err < self.cfg.integral_cutoff_c {
            let i_next = i + self.k_i * err;
            if i_next.abs() < max_w {
                i = i_next;
                self.err_integral_c += err;
            }
        }
        let d = self.cfg.k_d * (err - self.prev_err_c.unwrap_or(err));
        self.prev_err_c = Some(err);
        (self.sustainable_w + p + i + d).clamp(0.0, max_w)
    }
}

impl Policy for Pid {
    fn name(&self) -> &'static str {
        "pid"
    }
    fn act(&mut self, input: &PolicyInput<'_>, out: &mut [CoreSetting]) {
        let n = out.len();
        let budget = self.budget_w(super::peak_c(input.temps_c), input.limit_c, n);
        let share = budget / n.max(1) as f64;
        let opp_index = self
            .core_power_w
            .iter()
            .rposition(|&p| p <= share)
            .unwrap_or(0);
        fill(out, opp_index.min(input.num_opps.saturating_sub(1)));
    }
    fn reset(&mut self) {
        self.err_integral_c = 0.0;
        self.prev_err_c = None;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn input(temps: &[f64]) -> PolicyInput<'_> {
        PolicyInput {
            temps_c: temps,
            limit_c: 60.0,
            num_opps: 11,
        }
    }

    #[test]
    fn bang_bang_has_hysteresis() {
        let mut b = BangBang::new(BangBangConfig::default());
        let mut out = [CoreSetting::SAFE; 3];
        b.act(&input(&[50.0]), &mut out);
        assert_eq!(out[0].opp_index, 10);
        b.act(&input(&[58.0]), &mut out);
        assert_eq!(out[0].opp_index, 0);
        b.act(&input(&[57.0]), &mut out); // inside the band: stays throttled
        assert_eq!(out[0].opp_index, 0);
        b.act(&input(&[56.0]), &mut out);
        assert_eq!(out[2].opp_index, 10);
    }

    #[test]
    fn pid_budget_falls_when_hot_and_rises_when_cool() {
        let table: Vec<f64> = (0..11).map(|i| 0.5 + 0.1 * i as f64).collect();
        let mut pid = Pid::new(PidConfig::default(), table, 15);
        let mut out = [CoreSetting::SAFE; 15];
        pid.act(&input(&[40.0]), &mut out); // below switch-on (48): everything
        assert_eq!(out[0].opp_index, 10);
        pid.act(&input(&[58.0]), &mut out); // at control: the sustainable share (middle)
        assert_eq!(out[0].opp_index, 5);
        pid.act(&input(&[61.0]), &mut out); // overshoot: less
        assert!(out[0].opp_index < 5);
        let mut cool = Pid::new(
            PidConfig::default(),
            (0..11).map(|i| 0.5 + 0.1 * i as f64).collect(),
            15,
        );
        cool.act(&input(&[53.0]), &mut out); // under: more
        assert!(out[0].opp_index > 5);
    }

    #[test]
    fn pid_integral_winds_only_while_overshooting_and_resets_below_switch_on() {
        let table: Vec<f64> = (0..11).map(|i| 0.5 + 0.1 * i as f64).collect();
        let mut pid = Pid::new(PidConfig::default(), table, 15);
        let first = pid.budget_w(59.0, 60.0, 15);
        let second = pid.budget_w(59.0, 60.0, 15);
        assert!(second < first, "integral must accumulate the overshoot");
        pid.budget_w(55.0, 60.0, 15);
        assert!(pid.err_integral_c < 0.0, "no integration under the cut-off");
        pid.budget_w(40.0, 60.0, 15);
        assert_eq!(pid.err_integral_c, 0.0);
    }
}
