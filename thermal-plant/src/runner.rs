//! Runs a baseline policy (or a model-based oracle, [`crate::oracle`]) on the simulator under
//! the episode rules and reports the paper's metrics.
//!
//! Each control step: read the sensors; during cool-down hold the safe state until the peak is
//! below `limit − margin`, then start an episode (the policy is reset) and let the policy act;
//! step the plant; record the step and any episode that ended.
//!
//! ```
//! use thermal_plant::{run_policy, Scenario};
//! use thermal_plant::baselines::PolicyKind;
//! let r = run_policy(Scenario::Ground, PolicyKind::AllMin, 0.5, 1).unwrap();
//! assert_eq!(r.violations, 0);
//! assert!(serde_json::to_string(&r).unwrap().contains("\"first_violation_s\":null"));
//! ```

use serde::{Deserialize, Serialize};

use super::baselines::{
    AllMax, AllMin, BangBang, BangBangConfig, Pid, PidConfig, Policy, PolicyInput, PolicyKind,
};
use super::config::{Scenario, SimConfig};
use super::episode::{EpisodeEvent, EpisodeTracker};
use super::metrics::{RunMetrics, cpu_utilisation, cpu_utilisation_range};
use super::oracle::{Oracle, OracleConfig};
use super::power::PowerModel;
use super::sim::{SimError, SimPlant};
use super::{CoreSetting, Plant, peak_c};

/// The one-line result of a baseline run (what `astrea plant --json` prints).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[expect(missing_docs)]
pub struct PolicyReport {
    /// `ground` or `iss`.
    pub scenario: String,
    pub policy: String,
    /// Simulated hours.
    pub hours: f64,
    /// Thermal violations (episodes terminated by peak ≥ limit).
    pub violations: u64,
    /// Episodes (finished, plus the one the end of the run cut, if it had a step).
    pub episodes: u64,
    /// Average episode duration, steps.
    pub episode_steps_mean: f64,
    /// CPU utilisation efficiency over all steps, ratio formula (`f / f_max`), percent.
    pub cpu_util_pct: f64,
    /// CPU utilisation efficiency over all steps, range formula (`(f − f_min) / (f_max −
    /// f_min)`), percent.
    pub cpu_util_range_pct: f64,
    /// Highest peak sensor reading, °C.
    pub peak_c: f64,
    /// Mission time of the first violation, s; `null` when none.
    pub first_violation_s: Option<f64>,
}

impl PolicyReport {
    /// The report of a finished run.
    pub fn from_metrics(
        scenario: Scenario,
        policy: PolicyKind,
        hours: f64,
        m: &RunMetrics,
    ) -> PolicyReport {
        PolicyReport {
            scenario: scenario.name().to_string(),
            policy: policy.name().to_string(),
            hours,
            violations: m.full.violations,
            episodes: m.full.episodes,
            episode_steps_mean: m.full.episode_steps_mean(),
            cpu_util_pct: m.full.cpu_util_pct(),
            cpu_util_range_pct: m.full.cpu_util_range_pct(),
            peak_c: m.peak_c,
            first_violation_s: m.first_violation_s,
        }
    }
}

/// Builds a baseline for a plant configuration (the PID's power table comes from the SoC power
/// model, with leakage at the control temperature, like the kernel's energy model). `None` for
/// the oracles, which need the plant itself (see [`Controller`]).
pub fn make_policy(kind: PolicyKind, cfg: &SimConfig) -> Option<Box<dyn Policy>> {
    Some(match kind {
        PolicyKind::AllMax => Box::new(AllMax),
        PolicyKind::AllMin => Box::new(AllMin),
        PolicyKind::BangBang => Box::new(BangBang::new(BangBangConfig::default())),
        PolicyKind::Pid => {
            let pid_cfg = PidConfig::default();
            let model = PowerModel::new(&cfg.soc);
            let control_c = cfg.limit_c - pid_cfg.control_below_limit_c;
            let table = (0..cfg.soc.opp_khz.len())
                .map(|i| model.core_w(i, true, control_c))
                .collect();
            Box::new(Pid::new(pid_cfg, table, cfg.num_managed_cores()))
        }
        PolicyKind::Oracle | PolicyKind::OracleFuture => return None,
    })
}

/// What decides the settings each step: a baseline, which sees the sensor readings only, or a
/// model-based oracle, which reads the simulator itself.
pub enum Controller {
    /// A non-learning baseline on the readings.
    Baseline(Box<dyn Policy>),
    /// The model-predictive oracle (read access to the simulator's state and parameters).
    Oracle(Oracle),
}

impl Controller {
    /// The controller for `kind` on a plant built from `cfg`.
    pub fn new(kind: PolicyKind, cfg: &SimConfig, plant: &SimPlant) -> Controller {
        match (kind, make_policy(kind, cfg)) {
            (_, Some(policy)) => Controller::Baseline(policy),
            (PolicyKind::OracleFuture, None) => {
                Controller::Oracle(Oracle::new(OracleConfig::future(), plant))
            }
            (_, None) => Controller::Oracle(Oracle::new(OracleConfig::default(), plant)),
        }
    }

    fn reset(&mut self) {
        match self {
            Controller::Baseline(p) => p.reset(),
            Controller::Oracle(o) => o.reset(),
        }
    }

    fn act(
        &mut self,
        plant: &SimPlant,
        temps_c: &[f64],
        out: &mut [CoreSetting],
    ) -> Result<(), SimError> {
        match self {
            Controller::Baseline(p) => {
                let input = PolicyInput {
                    temps_c,
                    limit_c: plant.limit_c(),
                    num_opps: plant.opp_table_khz().len(),
                };
                p.act(&input, out);
                Ok(())
            }
            Controller::Oracle(o) => o.act(plant, out),
        }
    }
}

/// Runs a baseline (or an oracle) on a scenario's preset for `hours` of mission time.
pub fn run_policy(
    scenario: Scenario,
    policy: PolicyKind,
    hours: f64,
    seed: u64,
) -> Result<PolicyReport, SimError> {
    let cfg = SimConfig::preset(scenario);
    let metrics = simulate(cfg, policy, hours, seed)?;
    Ok(PolicyReport::from_metrics(
        scenario, policy, hours, &metrics,
    ))
}

/// Runs a baseline (or an oracle) on any configuration; returns the full metrics (including
/// the first 4 h).
pub fn simulate(
    cfg: SimConfig,
    policy: PolicyKind,
    hours: f64,
    seed: u64,
) -> Result<RunMetrics, SimError> {
    let plant = SimPlant::new(cfg.clone(), seed)?;
    let controller = Controller::new(policy, &cfg, &plant);
    simulate_with(plant, controller, hours)
}

/// Runs an oracle with settings `oracle` on any configuration (as [`simulate`] does for the
/// oracles' defaults).
pub fn simulate_oracle(
    cfg: SimConfig,
    oracle: OracleConfig,
    hours: f64,
    seed: u64,
) -> Result<RunMetrics, SimError> {
    let plant = SimPlant::new(cfg, seed)?;
    let controller = Controller::Oracle(Oracle::new(oracle, &plant));
    simulate_with(plant, controller, hours)
}

/// Runs `controller` on `plant` for `hours` of mission time under the episode rules.
pub fn simulate_with(
    mut plant: SimPlant,
    mut controller: Controller,
    hours: f64,
) -> Result<RunMetrics, SimError> {
    let steps = (hours * 3600.0 / plant.control_period_s()).round().max(0.0) as u64;
    let mut tracker = EpisodeTracker::new(plant.config().episode.clone(), plant.limit_c());
    let mut metrics = RunMetrics::new();
    let mut settings = vec![CoreSetting::SAFE; plant.num_managed_cores()];
    let table = plant.opp_table_khz().to_vec();
    let mut temps = plant.read_sensors_c().map_err(SimError::of_plant)?;
    for _ in 0..steps {
        let was_running = tracker.is_running();
        if tracker.try_start(peak_c(&temps), plant.mission_time_s()) {
            if !was_running {
                controller.reset();
            }
            controller.act(&plant, &temps, &mut settings)?;
            plant.apply(&settings).map_err(SimError::of_plant)?;
        } else {
            plant.enter_safe_state().map_err(SimError::of_plant)?;
        }
        let util = cpu_utilisation(plant.settings(), &table);
        plant.step().map_err(SimError::of_plant)?;
        temps = plant.read_sensors_c().map_err(SimError::of_plant)?;
        let (t, peak) = (plant.mission_time_s(), peak_c(&temps));
        let util_range = cpu_utilisation_range(plant.settings(), &table);
        metrics.record_step(t, util, util_range, peak);
        if let EpisodeEvent::Ended(summary) = tracker.record_step(peak, util, t) {
            metrics.record_episode(&summary);
        }
    }
    if let Some(summary) = tracker.finish_run() {
        metrics.record_episode(&summary);
    }
    Ok(metrics)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn report_serialises_to_exactly_the_documented_keys() {
        let r = run_policy(Scenario::Iss, PolicyKind::AllMax, 0.25, 2).unwrap();
        let text = serde_json::to_string(&r).unwrap();
        let v: serde_json::Value = serde_json::from_str(&text).unwrap();
        let mut keys: Vec<(usize, &str)> = v
            .as_object()
            .unwrap()
            .keys()
            .map(|k| (text.find(&format!("\"{k}\":")).unwrap(), k.as_str()))
            .collect();
        keys.sort();
        let keys: Vec<&str> = keys.into_iter().map(|(_, k)| k).collect();
        assert_eq!(
            keys,
            [
                "scenario",
                "policy",
                "hours",
                "violations",
                "episodes",
                "episode_steps_mean",
                "cpu_util_pct",
                "cpu_util_range_pct",
                "peak_c",
                "first_violation_s"
            ]
        );
        assert_eq!(v["scenario"], "iss");
        assert_eq!(v["policy"], "all-max");
        assert!(r.violations >= 1);
        assert!(v["first_violation_s"].is_number());
    }

    #[test]
    fn same_seed_same_report() {
        let a = run_policy(Scenario::Ground, PolicyKind::BangBang, 1.0, 9).unwrap();
        let b = run_policy(Scenario::Ground, PolicyKind::BangBang, 1.0, 9).unwrap();
        assert_eq!(a, b);
    }

    #[test]
    fn baselines_over_24_h_rank_as_physics_says() {
        for scenario in [Scenario::Ground, Scenario::Iss] {
            let run = |p| run_policy(scenario, p, 24.0, 0).unwrap();
            let (max, min, bang, pid) = (
                run(PolicyKind::AllMax),
                run(PolicyKind::AllMin),
                run(PolicyKind::BangBang),
                run(PolicyKind::Pid),
            );
            for r in [&max, &min, &bang, &pid] {
                eprintln!("calibration: {}", serde_json::to_string(r).unwrap());
            }
            assert_eq!(min.violations, 0);
            assert!(min.first_violation_s.is_none());
            assert!(max.violations > 50, "{max:?}");
            // The feedback baselines beat all-max on violations and all-min on utilisation.
            for r in [&bang, &pid] {
                assert!(r.violations < max.violations / 2, "{r:?}");
                assert!(r.cpu_util_pct > min.cpu_util_pct, "{r:?}");
            }
        }
    }

    /// Steps spent cooling down per violation: all steps minus episode steps, over violations.
    fn cooldown_steps_per_violation(m: &RunMetrics) -> f64 {
        let cooling = m.full.steps - m.full.episode_steps_sum;
        cooling as f64 / m.full.violations.max(1) as f64
    }

    #[test]
    fn a_settled_cool_down_holds_the_safe_state_longer_after_each_violation() {
        // All-max violates within minutes, so a run is mostly violations and cool-downs.
        for scenario in [Scenario::Ground, Scenario::Iss] {
            let threshold = SimConfig::preset(scenario);
            let mut settled = threshold.clone();
            crate::PlantProcedure {
                cooldown_end: Some(crate::CooldownEnd::Settled),
                ..Default::default()
            }
            .apply_to(&mut settled);
            let a = simulate(threshold, PolicyKind::AllMax, 2.0, 3).unwrap();
            let b = simulate(settled, PolicyKind::AllMax, 2.0, 3).unwrap();
            let (ca, cb) = (
                cooldown_steps_per_violation(&a),
                cooldown_steps_per_violation(&b),
            );
            eprintln!(
                "{}: cool-down steps per violation, threshold {ca:.1} ({} violations), settled {cb:.1} ({} violations)",
                scenario.name(),
                a.full.violations,
                b.full.violations
            );
            assert!(
                a.full.violations > 10 && b.full.violations > 2,
                "{a:?} {b:?}"
            );
            // The settled rule waits at least one 60 s window after every violation.
            assert!(cb >= 60.0, "{cb}");
            assert!(cb > 2.0 * ca, "threshold {ca}, settled {cb}");
            assert!(b.full.violations < a.full.violations);
        }
    }

    #[test]
    fn the_control_period_option_sets_how_many_steps_an_hour_holds() {
        let mut cfg = SimConfig::preset(Scenario::Iss);
        crate::PlantProcedure {
            control_period_s: Some(2.0),
            ..Default::default()
        }
        .apply_to(&mut cfg);
        let m = simulate(cfg, PolicyKind::BangBang, 1.0, 0).unwrap();
        assert_eq!(m.full.steps, 1800);
        let v1 = simulate(
            SimConfig::preset(Scenario::Iss),
            PolicyKind::BangBang,
            1.0,
            0,
        )
        .unwrap();
        assert_eq!(v1.full.steps, 3600);
    }
}
