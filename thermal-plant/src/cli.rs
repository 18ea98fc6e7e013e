//! The `plant` command: run a baseline on the simulator and print the paper's metrics.
//!
//! `astrea plant --scenario ground|iss --policy all-max|all-min|bang-bang|pid|oracle|oracle-future --hours H
//! [--objective ratio|range] [--seed S] [--config FILE] [--json]` prints one JSON object (see
//! [`PolicyReport`]) with `--json`, a table otherwise.
//! `--print-config` prints the effective plant configuration as TOML and exits.

use std::path::PathBuf;

use anyhow::{Context, bail};

use super::baselines::PolicyKind;
use super::config::{Scenario, SimConfig};
use super::oracle::{Objective, OracleConfig};
use super::runner::{PolicyReport, simulate, simulate_oracle};

/// Arguments of the `plant` command.
#[derive(Debug, Clone, clap::Parser)]
#[command(about = "Run a non-learning baseline on the simulated thermal plant")]
pub struct Args {
    /// Environment preset.
    #[arg(long, value_enum)]
    pub scenario: Scenario,
    /// Baseline policy, or `oracle` / `oracle-future`: the model-predictive bound that reads
    /// the simulator's true state (docs/oracle.md).
    #[arg(long, value_enum, default_value = "all-max")]
    pub policy: PolicyKind,
    /// `oracle` / `oracle-future` only: the CPU formula the oracle maximises, `ratio`
    /// (`f/f_max`) or `range` (`(f − f_min)/(f_max − f_min)`, procedure v2's headline); the
    /// report names it `oracle-range` / `oracle-future-range`.
    #[arg(long, value_enum, default_value = "ratio")]
    pub objective: Objective,
    /// Simulated hours of mission time.
    #[arg(long, default_value_t = 24.0)]
    pub hours: f64,
    /// Seed of the sensor noise.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// TOML file of overrides on the scenario preset (see docs/plant.md).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Print one JSON object instead of a table.
    #[arg(long)]
    pub json: bool,
    /// Print the effective plant configuration as TOML and exit.
    #[arg(long)]
    pub print_config: bool,
    /// Run the sysfs twin in DIR instead of a baseline: the simulated plant behind a
    /// sysfs-shaped tree that `rl-controller --plant sysfs` (root DIR) drives, until --hours of
    /// mission time. Prints the `[sysfs]` section to use, then steps at --speed.
    #[arg(long, value_name = "DIR")]
    pub twin: Option<PathBuf>,
    /// With --twin: simulated seconds per wall second (the controller's `control_period_s`
    /// must then be the plant's period divided by it).
    #[arg(long, default_value_t = 1.0, requires = "twin")]
    pub speed: f64,
}

/// Checks the command line and reads the plant's configuration: every error here is the
/// command line's or the config file's (a caller reports it as bad usage).
pub fn check(args: &Args) -> anyhow::Result<SimConfig> {
    let cfg = match &args.config {
        Some(path) => SimConfig::from_toml_file(path, args.scenario)?,
        None => SimConfig::preset(args.scenario),
    };
    if args.print_config {
        return Ok(cfg);
    }
    if !(args.hours.is_finite() && args.hours > 0.0) {
        bail!(
            "--hours must be a positive number of hours, got {}",
            args.hours
        );
    }
    if args.hours * 3600.0 < cfg.control_period_s {
        bail!(
            "--hours {} is shorter than one control period ({} s): a run needs at least one \
             step",
            args.hours,
            cfg.control_period_s
        );
    }
    let oracle = matches!(args.policy, PolicyKind::Oracle | PolicyKind::OracleFuture);
    if !oracle && args.objective == Objective::Range {
        bail!(
            "--objective is the oracles' option; `{}` does not maximise anything",
            args.policy.name()
        );
    }
    if args.twin.is_some() && !(args.speed.is_finite() && args.speed > 0.0) {
        bail!("--speed must be a positive number, got {}", args.speed);
    }
    Ok(cfg)
}

/// Runs the command, printing to stdout.
pub fn run(args: Args) -> anyhow::Result<()> {
    let cfg = check(&args)?;
    if args.print_config {
        print!(
            "{}",
            cfg.to_toml_string()
                .context("serialising the plant configuration")?
        );
        return Ok(());
    }
    if let Some(root) = &args.twin {
        return run_twin(root, cfg, &args);
    }
    let scenario = cfg.scenario;
    let (metrics, name) = match (args.policy, args.objective) {
        (PolicyKind::Oracle | PolicyKind::OracleFuture, objective) => {
            let base = if args.policy == PolicyKind::Oracle {
                OracleConfig::default()
            } else {
                OracleConfig::future()
            };
            let oracle = base.with_objective(objective);
            let name = oracle.name();
            let m = simulate_oracle(cfg, oracle, args.hours, args.seed);
            (m.context("running the plant simulation")?, name)
        }
        // `check` refused --objective range for a policy that maximises nothing.
        (policy, _) => {
            let m = simulate(cfg, policy, args.hours, args.seed);
            (m.context("running the plant simulation")?, policy.name())
        }
    };
    let mut report = PolicyReport::from_metrics(scenario, args.policy, args.hours, &metrics);
    report.policy = name.to_string();
    if args.json {
        println!(
            "{}",
            serde_json::to_string(&report).context("serialising the report")?
        );
    } else {
        let fv = report
            .first_violation_s
            .map_or_else(|| "none".to_string(), |s| format!("{s:.0} s"));
        println!("scenario            {}", report.scenario);
        println!("policy              {}", report.policy);
        println!("hours               {}", report.hours);
        println!("                    {:>10} {:>10}", "full run", "first 4 h");
        let (f, e) = (&metrics.full, &metrics.first_4h);
        println!(
            "violations          {:>10} {:>10}",
            f.violations, e.violations
        );
        println!("episodes            {:>10} {:>10}", f.episodes, e.episodes);
        println!(
            "episode steps mean  {:>10.1} {:>10.1}",
            f.episode_steps_mean(),
            e.episode_steps_mean()
        );
        println!(
            "cpu util %          {:>10.2} {:>10.2}",
            f.cpu_util_pct(),
            e.cpu_util_pct()
        );
        println!("peak °C             {:>10.1}", report.peak_c);
        println!("first violation     {fv:>10}");
    }
    Ok(())
}

/// `--twin DIR`: the sysfs twin, stepped in wall time until `--hours` of mission time.
fn run_twin(root: &std::path::Path, cfg: SimConfig, args: &Args) -> anyhow::Result<()> {
    let sim = crate::SimPlant::new(cfg, args.seed).context("building the simulated plant")?;
    let mut twin = crate::twin::SysfsTwin::create(root, sim)?;
    let mut sysfs = twin.sysfs_config();
    sysfs.control_period_s /= args.speed;
    #[derive(serde::Serialize)]
    struct Section {
        sysfs: crate::SysfsConfig,
    }
    print!(
        "{}",
        toml::to_string(&Section { sysfs }).context("serialising the [sysfs] section")?
    );
    use std::io::Write;
    std::io::stdout().flush().context("writing stdout")?;
    let period = std::time::Duration::from_secs_f64(sysfs_period(&twin) / args.speed);
    let steps = (args.hours * 3600.0 / sysfs_period(&twin)).round() as u64;
    let mut next = std::time::Instant::now();
    for _ in 0..steps {
        next += period;
        if let Some(wait) = next.checked_duration_since(std::time::Instant::now()) {
            std::thread::sleep(wait);
        }
        twin.step()?;
    }
    Ok(())
}

fn sysfs_period(twin: &crate::twin::SysfsTwin) -> f64 {
    use crate::Plant;
    twin.sim().control_period_s()
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[test]
    fn parses_the_documented_command_line() {
        let a = Args::try_parse_from([
            "plant",
            "--scenario",
            "iss",
            "--policy",
            "bang-bang",
            "--hours",
            "2",
            "--seed",
            "3",
            "--json",
        ])
        .unwrap();
        assert_eq!(a.scenario, Scenario::Iss);
        assert_eq!(a.policy, PolicyKind::BangBang);
        assert_eq!((a.hours, a.seed, a.json), (2.0, 3, true));
        assert!(Args::try_parse_from(["plant", "--scenario", "mars"]).is_err());
        for (name, kind) in [
            ("oracle", PolicyKind::Oracle),
            ("oracle-future", PolicyKind::OracleFuture),
        ] {
            let a =
                Args::try_parse_from(["plant", "--scenario", "ground", "--policy", name]).unwrap();
            assert_eq!(a.policy, kind);
            assert_eq!(kind.name(), name);
        }
        assert!(
            Args::try_parse_from(["plant", "--scenario", "iss", "--policy", "oracle2"]).is_err()
        );
    }

    #[test]
    fn the_check_refuses_a_run_of_no_step_and_an_objective_of_a_policy_that_has_none() {
        let check_of = |extra: &[&str]| {
            let mut argv = vec!["plant", "--scenario", "ground"];
            argv.extend_from_slice(extra);
            check(&Args::try_parse_from(argv).unwrap()).map(|_| ())
        };
        assert!(check_of(&["--hours", "0.001"]).is_ok()); // 3.6 s: three steps of 1 s
        let e = check_of(&["--hours", "0.0001"]).unwrap_err();
        assert!(
            e.to_string()
                .contains("shorter than one control period (1 s)"),
            "{e}"
        );
        let e = check_of(&["--objective", "range"]).unwrap_err();
        assert!(e.to_string().contains("`all-max` does not maximise"), "{e}");
        assert!(check_of(&["--policy", "oracle", "--objective", "range"]).is_ok());
        let e = check_of(&["--twin", "/t", "--speed", "NaN"]).unwrap_err();
        assert!(
            e.to_string().contains("--speed must be a positive number"),
            "{e}"
        );
    }

    #[test]
    fn bad_config_file_is_a_clear_error() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("p.toml");
        std::fs::write(&path, "limit_celsius = 50\n").unwrap();
        let a = Args::try_parse_from([
            "plant",
            "--scenario",
            "ground",
            "--config",
            path.to_str().unwrap(),
        ])
        .unwrap();
        let err = format!("{:#}", run(a).unwrap_err());
        assert!(
            err.contains("limit_celsius") && err.contains("p.toml"),
            "{err}"
        );
    }

    #[test]
    fn an_objective_is_for_the_oracles_only() {
        let a = Args::try_parse_from([
            "plant",
            "--scenario",
            "iss",
            "--policy",
            "pid",
            "--objective",
            "range",
            "--hours",
            "0.01",
        ])
        .unwrap();
        let err = format!("{:#}", run(a).unwrap_err());
        assert!(err.contains("--objective") && err.contains("pid"), "{err}");
        let a = Args::try_parse_from([
            "plant",
            "--scenario",
            "iss",
            "--policy",
            "oracle",
            "--objective",
            "range",
        ])
        .unwrap();
        assert_eq!(a.objective, Objective::Range);
        assert!(
            Args::try_parse_from(["plant", "--scenario", "iss", "--objective", "speed"]).is_err()
        );
    }
}
