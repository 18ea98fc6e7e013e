//! The plant's limit: model-predictive oracles that know the simulator's own RC model and true
//! state, to say how close to the thermal limit any controller can run (issue 30).
//!
//! Each control step the oracle clones the simulator (true node temperatures, parameters,
//! settings in force) and asks, for a candidate setting, "if I hold it for
//! [`OracleConfig::hold_steps`] steps and then drop to the safe state for
//! [`OracleConfig::fallback_steps`] more, does every forecast sensor reading stay clear of a
//! violation?" It applies the highest-utilisation candidate that passes (the lowest one if none
//! does), and asks again the next step. The safe-state tail keeps the plant recoverable: the
//! runner drops to the safe state itself when an episode is truncated, and heat still flowing
//! from the hot spots into the die after a switch shows up in it.
//!
//! - `oracle` knows the environment only up to now: its forecast holds the environment at
//!   its current temperature ([`SimPlant::with_environment_held`]) and adds a small guard,
//!   [`OracleConfig::env_hold_guard_c`], for the drift over the forecast.
//! - `oracle-future` also knows the environment's coming values: its forecast is the simulator's
//!   own step, bit for bit, so on a noise-free plant it never violates, with no guard at all.
//!
//! Candidates are a ladder of settings ordered by CPU utilisation under the oracle's
//! [`Objective`], each rung drawing more power than the one below, so the forecast temperatures
//! rise along the ladder and the highest passing rung is found by a galloping search from the
//! last step's rung (a few forecasts per step).
//!
//! - [`Objective::Ratio`] (`f/f_max`, procedure v1; the default): first the managed cores come
//!   online one by one at the lowest operating point, then one core at a time moves up one
//!   operating point (k cores at point j + 1, the others at j). Because power is convex in
//!   frequency, spreading a power budget evenly (adjacent operating points only) gives the most
//!   frequency for it.
//! - [`Objective::Range`] (`(f − f_min)/(f_max − f_min)`, procedure v2's headline formula): an
//!   online core at the lowest point counts 0, as an offline one does, but draws power, so the
//!   ladder is indexed by the total number L of operating-point steps above the lowest over the
//!   managed cores (the utilisation is L over its maximum on an evenly spaced table), and rung L
//!   is the number k of online cores, each at L/k steps (adjacent points), that draws the least
//!   power for it under the plant's power model at the limit temperature.
//!
//! A forecast reading passes when `quantise(T + margin)` is no violation under the plant's own
//! test, with `T` the true temperature of the hottest sensed node and
//! `margin = noise_margin_sd · σ (+ env_hold_guard_c for oracle)`: exact for σ = 0, and with
//! noise a per-reading violation probability below the normal tail beyond `noise_margin_sd`.
//!
//! ```
//! use thermal_plant::oracle::{Oracle, OracleConfig};
//! use thermal_plant::{CoreSetting, Plant, Scenario, SimPlant};
//! let plant = SimPlant::preset(Scenario::Iss, 0).unwrap();
//! let mut oracle = Oracle::new(OracleConfig::default(), &plant);
//! let mut out = vec![CoreSetting::SAFE; plant.num_managed_cores()];
//! oracle.act(&plant, &mut out).unwrap();
//! assert!(out.iter().all(|s| s.online && s.opp_index == 10)); // cool start: everything up
//! ```

use serde::{Deserialize, Serialize};

use super::config::SensorPlacement;
use super::power::PowerModel;
use super::sensors::quantise;
use super::sim::{SimError, SimPlant};
use super::{CoreSetting, Plant};

/// The oracle's knobs (see the module docs).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OracleConfig {
    /// Whether the forecast uses the environment's true future (`oracle-future`) or holds it at
    /// its current temperature (`oracle`).
    pub knows_future: bool,
    /// Steps the candidate is held in the forecast. Default 3 (measured, docs/oracle.md: 2 to
    /// 8 give the same utilisation within 0.05 points). Holding it for one step only lets the
    /// search alternate between full power and near-offline, which the convex power curve makes
    /// worse than a steady middle setting (2 points less); holding it for minutes makes the
    /// forecast conservative (0.3–0.6 points less at 300 steps).
    pub hold_steps: usize,
    /// Steps of the safe state the forecast adds after the hold: the plant must stay clear of
    /// the limit when the runner (a truncated episode) or the next decision drops to it, while
    /// the hot spots' heat still flows into the die. Default 10.
    pub fallback_steps: usize,
    /// Margin for the sensor noise, in standard deviations of it. Default 5: one-sided tail
    /// 2.9e-7 per reading, so the one sensor at the limit (core 0's, always at the top)
    /// crosses it about once in 40 simulated days.
    pub noise_margin_sd: f64,
    /// `oracle` only: extra margin for the environment's drift over the forecast, K. Default
    /// 0.01: the presets' environment moves at most ≈0.03 K/s (an ISS sunrise), and the sink's
    /// minutes filter that before it reaches a hot spot; with σ = 0 it gave no violation in
    /// 24 h of either scenario (docs/oracle.md).
    pub env_hold_guard_c: f64,
    /// Which CPU utilisation the ladder maximises. Default `ratio` (the ladder of
    /// docs/oracle.md); `range` for procedure v2's headline formula.
    #[serde(default)]
    pub objective: Objective,
}

/// The utilisation formula an oracle maximises (`thermal_plant::metrics`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Objective {
    /// `f/f_max` per core, offline 0 (procedure v1).
    #[default]
    Ratio,
    /// `(f − f_min)/(f_max − f_min)` per core, offline 0 (procedure v2's headline).
    Range,
}

impl Objective {
    /// The objective as configs and the CLI spell it.
    pub fn name(self) -> &'static str {
        match self {
            Objective::Ratio => "ratio",
            Objective::Range => "range",
        }
    }
}

impl Default for OracleConfig {
    fn default() -> Self {
        OracleConfig {
            knows_future: false,
            hold_steps: 3,
            fallback_steps: 10,
            noise_margin_sd: 5.0,
            env_hold_guard_c: 0.01,
            objective: Objective::Ratio,
        }
    }
}

impl OracleConfig {
    /// The defaults with `knows_future` set.
    pub fn future() -> Self {
        OracleConfig {
            knows_future: true,
            ..OracleConfig::default()
        }
    }

    /// `oracle` or `oracle-future`, with `-range` for [`Objective::Range`].
    pub fn name(&self) -> &'static str {
        match (self.knows_future, self.objective) {
            (false, Objective::Ratio) => "oracle",
            (true, Objective::Ratio) => "oracle-future",
            (false, Objective::Range) => "oracle-range",
            (true, Objective::Range) => "oracle-future-range",
        }
    }

    /// These settings with another objective.
    pub fn with_objective(self, objective: Objective) -> Self {
        OracleConfig { objective, ..self }
    }

    /// The margin a forecast reading must keep below the violation threshold, K.
    pub fn margin_c(&self, noise_sd_c: f64) -> f64 {
        let guard = if self.knows_future {
            0.0
        } else {
            self.env_hold_guard_c
        };
        self.noise_margin_sd * noise_sd_c + guard
    }
}

/// The model-predictive oracle for one simulated plant.
#[derive(Debug, Clone)]
pub struct Oracle {
    cfg: OracleConfig,
    managed: usize,
    num_opps: usize,
    /// [`Objective::Range`] only: the online cores of each rung (index: steps above the
    /// lowest operating point, summed over the managed cores).
    range_online: Vec<usize>,
    /// The rung chosen last step: where the next search starts.
    last_rung: usize,
}

impl Oracle {
    /// An oracle for `plant`'s shape (managed cores, operating points).
    pub fn new(cfg: OracleConfig, plant: &SimPlant) -> Oracle {
        let (managed, num_opps) = (plant.num_managed_cores(), plant.opp_table_khz().len());
        let range_online = match cfg.objective {
            Objective::Ratio => Vec::new(),
            Objective::Range => {
                let model = PowerModel::new(&plant.config().soc);
                range_ladder(&model, managed, num_opps, plant.config().limit_c)
            }
        };
        Oracle {
            cfg,
            managed,
            num_opps,
            range_online,
            last_rung: 0,
        }
    }

    /// `oracle` or `oracle-future`, with `-range` for [`Objective::Range`].
    pub fn name(&self) -> &'static str {
        self.cfg.name()
    }

    /// The highest rung of the ladder: every managed core online at the top operating point.
    pub fn top_rung(&self) -> usize {
        match self.cfg.objective {
            Objective::Ratio => self.managed * self.num_opps,
            Objective::Range => self.managed * (self.num_opps - 1),
        }
    }

    /// The settings of one rung of the ladder (rung 0: every managed core offline), written
    /// into `out` (one per managed core).
    pub fn rung_settings(&self, rung: usize, out: &mut [CoreSetting]) {
        let rung = rung.min(self.top_rung());
        if self.cfg.objective == Objective::Range {
            spread(rung, self.range_online[rung], out);
            return;
        }
        let m = self.managed;
        for (i, s) in out.iter_mut().enumerate() {
            *s = if rung <= m {
                CoreSetting {
                    online: i < rung,
                    opp_index: 0,
                }
            } else {
                let (j, k) = ((rung - m) / m, (rung - m) % m);
                CoreSetting {
                    online: true,
                    opp_index: if i < k { j + 1 } else { j },
                }
            };
        }
    }

    /// Forgets the search hint (an episode start); the choice itself does not depend on it.
    pub fn reset(&mut self) {
        self.last_rung = 0;
    }

    /// Writes the highest-utilisation setting whose forecast stays clear of the limit.
    pub fn act(&mut self, plant: &SimPlant, out: &mut [CoreSetting]) -> Result<(), SimError> {
        let rung = self.search(plant, out)?;
        self.last_rung = rung;
        self.rung_settings(rung, out);
        Ok(())
    }

    /// The highest passing rung: gallop from the last one up (or down), then bisect.
    fn search(&self, plant: &SimPlant, scratch: &mut [CoreSetting]) -> Result<usize, SimError> {
        let top = self.top_rung();
        let start = self.last_rung.min(top);
        let mut pass = |rung: usize| self.passes(plant, rung, scratch);
        // Invariant once found: `lo` passes, `hi` fails (or is one past the top).
        let (mut lo, mut hi) = if pass(start)? {
            let (mut lo, mut step) = (start, 1);
            loop {
                let next = (lo + step).min(top);
                if next == lo {
                    return Ok(top);
                }
                if !pass(next)? {
                    break (lo, next);
                }
                (lo, step) = (next, step * 2);
            }
        } else {
            let (mut hi, mut step) = (start, 1);
            loop {
                if hi == 0 {
                    return Ok(0);
                }
                let next = hi.saturating_sub(step);
                if pass(next)? {
                    break (next, hi);
                }
                (hi, step) = (next, step * 2);
            }
        };
        while hi - lo > 1 {
            let mid = lo + (hi - lo) / 2;
            if pass(mid)? {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        Ok(lo)
    }

    /// Whether `rung` held for `hold_steps`, then the safe state for `fallback_steps`, keeps
    /// every forecast reading clear of a violation.
    fn passes(
        &self,
        plant: &SimPlant,
        rung: usize,
        scratch: &mut [CoreSetting],
    ) -> Result<bool, SimError> {
        let mut sim = if self.cfg.knows_future {
            plant.clone()
        } else {
            plant.with_environment_held()
        };
        let margin = self.cfg.margin_c(plant.config().sensors.noise_sd_c);
        let hold = self.cfg.hold_steps.max(1);
        self.rung_settings(rung, scratch);
        sim.apply(scratch).map_err(SimError::of_plant)?;
        for k in 0..hold + self.cfg.fallback_steps {
            if k == hold {
                sim.enter_safe_state().map_err(SimError::of_plant)?;
            }
            sim.step().map_err(SimError::of_plant)?;
            if !reading_clear(&sim, margin) {
                return Ok(false);
            }
        }
        Ok(true)
    }
}

/// `steps` operating-point steps above the lowest spread over the first `online` of `out` as
/// evenly as they go (the first `steps % online` one step higher); the rest offline.
fn spread(steps: usize, online: usize, out: &mut [CoreSetting]) {
    for (i, s) in out.iter_mut().enumerate() {
        *s = if i < online {
            CoreSetting {
                online: true,
                opp_index: steps / online + usize::from(i < steps % online),
            }
        } else {
            CoreSetting {
                online: false,
                opp_index: 0,
            }
        };
    }
}

/// For each total L of steps above the lowest operating point (0 to `managed · (num_opps − 1)`),
/// the number of online cores that carries it, at adjacent points, for the least power at
/// `temp_c` (ties: fewer cores). L = 0 is every managed core offline.
fn range_ladder(model: &PowerModel, managed: usize, num_opps: usize, temp_c: f64) -> Vec<usize> {
    let top = num_opps - 1;
    let power = |steps: usize, online: usize| -> f64 {
        let (base, extra) = (steps / online, steps % online);
        let on: f64 = (0..online)
            .map(|i| model.core_w(base + usize::from(i < extra), true, temp_c))
            .sum();
        on + (managed - online) as f64 * model.core_w(0, false, temp_c)
    };
    (0..=managed * top)
        .map(|steps| {
            if steps == 0 {
                return 0;
            }
            (steps.div_ceil(top)..=managed)
                .min_by(|&a, &b| power(steps, a).total_cmp(&power(steps, b)))
                .unwrap_or(managed)
        })
        .collect()
}

/// The true (noise-free, unquantised) temperature of the hottest sensed node, °C: the core hot
/// spots, the die or the board, as the sensors are placed.
pub fn sensed_true_peak_c(plant: &SimPlant) -> f64 {
    let t = plant.node_temps();
    match plant.config().sensors.placement {
        SensorPlacement::Hotspot => super::peak_c(&t.cores_c),
        SensorPlacement::Die => t.die_c,
        SensorPlacement::Board => t.board_c,
    }
}

/// Whether the hottest sensed node, raised by `margin_c` and quantised as a reading, is no
/// violation under the plant's own test.
fn reading_clear(plant: &SimPlant, margin_c: f64) -> bool {
    let cfg = plant.config();
    let reading = quantise(
        sensed_true_peak_c(plant) + margin_c,
        cfg.sensors.resolution_c,
    );
    !cfg.episode.violation.violates(reading, cfg.limit_c)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Scenario;
    use crate::metrics::cpu_utilisation;
    use crate::runner::{Controller, simulate_with};

    #[test]
    fn the_ladder_rises_one_core_step_at_a_time_from_all_offline_to_all_top() {
        let plant = SimPlant::preset(Scenario::Ground, 0).unwrap();
        let oracle = Oracle::new(OracleConfig::default(), &plant);
        let table = plant.opp_table_khz().to_vec();
        let mut s = vec![CoreSetting::SAFE; 15];
        let mut prev = -1.0;
        for rung in 0..=oracle.top_rung() {
            oracle.rung_settings(rung, &mut s);
            let u = cpu_utilisation(&s, &table);
            assert!(u > prev, "rung {rung}: {u} after {prev}");
            prev = u;
        }
        assert_eq!(oracle.top_rung(), 165);
        assert!(s.iter().all(|c| c.online && c.opp_index == 10));
        oracle.rung_settings(0, &mut s);
        assert!(s.iter().all(|c| !c.online));
        oracle.rung_settings(15, &mut s);
        assert!(s.iter().all(|c| *c == CoreSetting::SAFE));
    }

    #[test]
    fn the_search_finds_the_highest_passing_rung_from_any_hint() {
        // A plant warmed at the top until the top fails: the answer is a rung in the middle.
        let mut cfg = crate::SimConfig::preset(Scenario::Iss);
        cfg.sensors.noise_sd_c = 0.0;
        let mut plant = SimPlant::new(cfg, 0).unwrap();
        let o = Oracle::new(OracleConfig::future(), &plant);
        let mut scratch = vec![CoreSetting::SAFE; 15];
        o.rung_settings(o.top_rung(), &mut scratch);
        plant.apply(&scratch).unwrap();
        let top = o.top_rung();
        let mut steps = 0;
        while o.passes(&plant, top, &mut scratch.clone()).unwrap() && steps < 600 {
            plant.step().unwrap();
            steps += 1;
        }
        let passing: Vec<bool> = (0..=o.top_rung())
            .map(|r| o.passes(&plant, r, &mut scratch).unwrap())
            .collect();
        let best = passing.iter().rposition(|&p| p).unwrap();
        assert!(
            passing[..=best].iter().all(|&p| p),
            "monotone along the ladder"
        );
        assert!(15 < best && best < o.top_rung(), "{best}");
        for hint in [0, 1, best - 1, best, best + 1, o.top_rung()] {
            let mut o = o.clone();
            o.last_rung = hint;
            assert_eq!(o.search(&plant, &mut scratch).unwrap(), best, "hint {hint}");
        }
    }

    /// Every managed core online at one operating point, whatever the readings.
    struct Fixed(usize);

    impl crate::baselines::Policy for Fixed {
        fn name(&self) -> &'static str {
            "fixed"
        }
        fn act(&mut self, _: &crate::baselines::PolicyInput<'_>, out: &mut [CoreSetting]) {
            out.fill(CoreSetting {
                online: true,
                opp_index: self.0,
            });
        }
    }

    /// The preset without sensor noise; ground starts at 18:00, so that the hours run cover
    /// the unconditioned night's rising air as well.
    fn noise_free(scenario: Scenario) -> crate::SimConfig {
        let mut cfg = crate::SimConfig::preset(scenario);
        cfg.sensors.noise_sd_c = 0.0;
        if let crate::environment::EnvironmentConfig::Ground {
            start_time_of_day_h,
            ..
        } = &mut cfg.environment
        {
            *start_time_of_day_h = 18.0;
        }
        cfg
    }

    fn run(cfg: &crate::SimConfig, c: Controller, hours: f64) -> crate::RunMetrics {
        let plant = SimPlant::new(cfg.clone(), 0).unwrap();
        simulate_with(plant, c, hours).unwrap()
    }

    fn oracle(cfg: &crate::SimConfig, oc: OracleConfig, hours: f64) -> crate::RunMetrics {
        let plant = SimPlant::new(cfg.clone(), 0).unwrap();
        let o = Oracle::new(oc, &plant);
        simulate_with(plant, Controller::Oracle(o), hours).unwrap()
    }

    const HOURS: f64 = 3.0;

    #[test]
    fn neither_oracle_violates_on_a_noise_free_plant_yet_both_reach_the_limit() {
        for scenario in [Scenario::Ground, Scenario::Iss] {
            let cfg = noise_free(scenario);
            for oc in [OracleConfig::default(), OracleConfig::future()] {
                let t = std::time::Instant::now();
                let m = oracle(&cfg, oc.clone(), HOURS);
                eprintln!(
                    "{} noise-free {HOURS} h, future {}: {} violations, cpu {:.2} % / {:.2} %, peak {} °C, {:.1} s",
                    scenario.name(),
                    oc.knows_future,
                    m.full.violations,
                    m.full.cpu_util_pct(),
                    m.full.cpu_util_range_pct(),
                    m.peak_c,
                    t.elapsed().as_secs_f64()
                );
                assert_eq!(m.full.violations, 0, "{scenario:?} {oc:?}");
                // It rides the limit: the last reading below the threshold (limit − ½ step).
                assert_eq!(m.peak_c, cfg.limit_c - cfg.sensors.resolution_c, "{m:?}");
            }
        }
    }

    #[test]
    fn the_oracle_beats_the_best_violation_free_fixed_setting() {
        for scenario in [Scenario::Ground, Scenario::Iss] {
            let cfg = noise_free(scenario);
            let fixed = (0..cfg.soc.opp_khz.len())
                .rev()
                .map(|j| {
                    (
                        j,
                        run(&cfg, Controller::Baseline(Box::new(Fixed(j))), HOURS),
                    )
                })
                .find(|(_, m)| m.full.violations == 0)
                .unwrap();
            let plain = oracle(&cfg, OracleConfig::default(), HOURS);
            eprintln!(
                "{}: best fixed opp {} at {:.2} %, oracle {:.2} %",
                scenario.name(),
                fixed.0,
                fixed.1.full.cpu_util_pct(),
                plain.full.cpu_util_pct()
            );
            assert!(fixed.0 < cfg.soc.opp_khz.len() - 1, "all-max would be fine");
            assert!(
                plain.full.cpu_util_pct() > fixed.1.full.cpu_util_pct() + 1.0,
                "{scenario:?}"
            );
            assert!(plain.full.cpu_util_range_pct() > fixed.1.full.cpu_util_range_pct());
        }
    }

    #[test]
    fn knowing_the_future_is_no_worse_on_a_noise_free_plant() {
        for scenario in [Scenario::Ground, Scenario::Iss] {
            let cfg = noise_free(scenario);
            let plain = oracle(&cfg, OracleConfig::default(), HOURS);
            let future = oracle(&cfg, OracleConfig::future(), HOURS);
            eprintln!(
                "{}: oracle {:.3} %, oracle-future {:.3} %",
                scenario.name(),
                plain.full.cpu_util_pct(),
                future.full.cpu_util_pct()
            );
            assert!(
                future.full.cpu_util_pct() >= plain.full.cpu_util_pct(),
                "{scenario:?}"
            );
        }
    }

    #[test]
    fn with_noise_the_margin_keeps_a_day_free_of_violations() {
        // Seed 0, the sensors' default noise (σ = 0.3 K): margin 5σ.
        let m = oracle(
            &crate::SimConfig::preset(Scenario::Iss),
            OracleConfig::default(),
            24.0,
        );
        assert_eq!(m.full.violations, 0, "{m:?}");
        // A margin of 3σ buys about one point of CPU for a violation every quarter of an hour.
        let tight = OracleConfig {
            noise_margin_sd: 3.0,
            ..OracleConfig::default()
        };
        let t = oracle(&crate::SimConfig::preset(Scenario::Iss), tight, 24.0);
        assert!(t.full.violations > 20, "{t:?}");
    }

    #[test]
    fn the_range_ladder_raises_the_range_utilisation_every_rung_for_more_power() {
        use crate::metrics::cpu_utilisation_range;
        let plant = SimPlant::preset(Scenario::Iss, 0).unwrap();
        let o = Oracle::new(
            OracleConfig::default().with_objective(Objective::Range),
            &plant,
        );
        let model = PowerModel::new(&plant.config().soc);
        let table = plant.opp_table_khz().to_vec();
        let limit = plant.config().limit_c;
        let mut s = vec![CoreSetting::SAFE; 15];
        let (mut prev_u, mut prev_w) = (-1.0, -1.0);
        let mut online_counts = Vec::new();
        for rung in 0..=o.top_rung() {
            o.rung_settings(rung, &mut s);
            let u = cpu_utilisation_range(&s, &table);
            let w: f64 = s
                .iter()
                .map(|c| model.core_w(c.opp_index, c.online, limit))
                .sum();
            assert!(
                u > prev_u && w > prev_w,
                "rung {rung}: {u} {w} after {prev_u} {prev_w}"
            );
            assert!(s.iter().all(|c| c.online || c.opp_index == 0));
            online_counts.push(s.iter().filter(|c| c.online).count());
            (prev_u, prev_w) = (u, w);
        }
        assert_eq!(o.top_rung(), 150);
        assert!(s.iter().all(|c| c.online && c.opp_index == 10));
        o.rung_settings(0, &mut s);
        assert!(s.iter().all(|c| !c.online));
        // Not simply "every core online": some rungs leave cores offline to save their power.
        assert!(
            online_counts[1..150].iter().any(|&k| k < 15),
            "{online_counts:?}"
        );
        assert_eq!(o.name(), "oracle-range");
    }

    #[test]
    fn the_range_oracle_is_safe_noise_free_and_beats_the_ratio_oracle_on_its_own_formula() {
        for scenario in [Scenario::Ground, Scenario::Iss] {
            let cfg = noise_free(scenario);
            let ratio = oracle(&cfg, OracleConfig::future(), HOURS);
            let range = oracle(
                &cfg,
                OracleConfig::future().with_objective(Objective::Range),
                HOURS,
            );
            eprintln!(
                "{}: ratio oracle {:.2} % range, range oracle {:.2} % range",
                scenario.name(),
                ratio.full.cpu_util_range_pct(),
                range.full.cpu_util_range_pct()
            );
            assert_eq!(range.full.violations, 0, "{scenario:?}");
            assert!(
                range.full.cpu_util_range_pct() > ratio.full.cpu_util_range_pct(),
                "{scenario:?}"
            );
        }
    }
}
