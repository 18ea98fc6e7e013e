//! The non-learning baselines (bang-bang, PID) beside every experiment, on the same plant,
//! under the same procedure, with the same seeds (the plant's sensor noise), so that a reader
//! sees where SAC stands. They run in this process on the simulator (no learning, no
//! supervisor: seconds per simulated day) and are stored in `policies.csv`, which `astrea
//! report` computes when an older experiment lacks it.

use std::path::Path;

use anyhow::Context;
use serde::{Deserialize, Serialize};
use thermal_plant::baselines::PolicyKind;
use thermal_plant::runner::simulate;
use thermal_plant::{PlantProcedure, Scenario, SimConfig};

/// The file in an experiment's directory.
pub const POLICIES_CSV: &str = "policies.csv";

/// The policies shown.
pub const POLICIES: [PolicyKind; 2] = [PolicyKind::BangBang, PolicyKind::Pid];

/// One policy run (a row of `policies.csv`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[expect(missing_docs)]
pub struct PolicyRow {
    /// `bang-bang` or `pid`.
    pub policy: String,
    /// Seed of the plant.
    pub seed: u64,
    /// Violations over the run.
    pub violations: u64,
    pub episodes: u64,
    /// Mean episode steps.
    pub episode_steps: f64,
    /// CPU %, f/f_max.
    pub cpu_util_pct: f64,
    /// CPU %, range formula.
    pub cpu_util_range_pct: f64,
    /// Violations, first 4 h.
    pub violations_4h: u64,
    /// Mean episode steps, first 4 h.
    pub episode_steps_4h: f64,
    /// CPU %, f/f_max, first 4 h.
    pub cpu_util_pct_4h: f64,
    /// CPU %, range formula, first 4 h.
    pub cpu_util_range_pct_4h: f64,
}

/// Runs every policy for every seed on `plant` (`ground` or `iss`) under `procedure`.
pub fn simulate_all(
    plant: &str,
    procedure: &PlantProcedure,
    hours: f64,
    seeds: impl Iterator<Item = u64> + Clone,
) -> anyhow::Result<Vec<PolicyRow>> {
    let scenario = match plant {
        "ground" => Scenario::Ground,
        "iss" => Scenario::Iss,
        other => anyhow::bail!("no simulated plant {other:?} (ground or iss)"),
    };
    let mut cfg = SimConfig::preset(scenario);
    procedure.apply_to(&mut cfg);
    let mut rows = Vec::new();
    for policy in POLICIES {
        for seed in seeds.clone() {
            let m = simulate(cfg.clone(), policy, hours, seed)
                .with_context(|| format!("simulating {} on {plant}", policy.name()))?;
            rows.push(PolicyRow {
                policy: policy.name().to_owned(),
                seed,
                violations: m.full.violations,
                episodes: m.full.episodes,
                episode_steps: m.full.episode_steps_mean(),
                cpu_util_pct: m.full.cpu_util_pct(),
                cpu_util_range_pct: m.full.cpu_util_range_pct(),
                violations_4h: m.first_4h.violations,
                episode_steps_4h: m.first_4h.episode_steps_mean(),
                cpu_util_pct_4h: m.first_4h.cpu_util_pct(),
                cpu_util_range_pct_4h: m.first_4h.cpu_util_range_pct(),
            });
        }
    }
    Ok(rows)
}

/// Writes `policies.csv` into `out`.
pub fn write(out: &Path, rows: &[PolicyRow]) -> anyhow::Result<()> {
    crate::collect::write_rows(&out.join(POLICIES_CSV), rows)
}

/// Reads `policies.csv` from `out`; None when there is none.
pub fn read(out: &Path) -> anyhow::Result<Option<Vec<PolicyRow>>> {
    let path = out.join(POLICIES_CSV);
    if !path.exists() {
        return Ok(None);
    }
    let mut r =
        csv::Reader::from_path(&path).with_context(|| format!("cannot read {}", path.display()))?;
    let rows = r
        .deserialize()
        .collect::<Result<Vec<PolicyRow>, _>>()
        .with_context(|| format!("malformed {}", path.display()))?;
    Ok(Some(rows))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_policies_follow_the_procedure_and_the_seed() {
        let v1 = simulate_all("iss", &PlantProcedure::default(), 1.0, 0..2).unwrap();
        assert_eq!(v1.len(), 4);
        assert_eq!(
            v1.iter().map(|r| r.policy.as_str()).collect::<Vec<_>>(),
            ["bang-bang", "bang-bang", "pid", "pid"]
        );
        // Both formulas: the range formula counts the lowest frequency as zero, so it is lower.
        assert!(v1.iter().all(|r| r.cpu_util_range_pct < r.cpu_util_pct));
        // Reproducible from the seed.
        assert_eq!(
            v1,
            simulate_all("iss", &PlantProcedure::default(), 1.0, 0..2).unwrap()
        );
        // The procedure reaches the plant: board sensors lag the hot spots, so the same
        // thermostat sees a different plant.
        let board = PlantProcedure {
            sensors: Some(thermal_plant::SensorPlacement::Board),
            ..PlantProcedure::default()
        };
        assert_ne!(v1, simulate_all("iss", &board, 1.0, 0..2).unwrap());
        assert!(simulate_all("mars", &board, 1.0, 0..1).is_err());
        let dir = tempfile::tempdir().unwrap();
        assert_eq!(read(dir.path()).unwrap(), None);
        write(dir.path(), &v1).unwrap();
        assert_eq!(read(dir.path()).unwrap(), Some(v1));
    }
}
