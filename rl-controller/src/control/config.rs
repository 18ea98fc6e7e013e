//! Settings of the control loop: the command line fills most of them, a TOML file
//! (`--config FILE`, see `rl-controller/config/controller.toml`) the rest.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::latency::LatencyModel;
use super::learner::{Learner, LearnerConfig};
use crate::plant::{
    ActionMap, CooldownEnd, PlantProcedure, RewardConfig, SensorPlacement, SysfsConfig,
    ViolationTest,
};
use crate::sac::SacConfig;
use child_args::LeverSchedule;
use child_args::values::Choice;
use ipc_types::{Lever, LeverSet};

/// How fast a simulation runs, and what an accepted α does: command-line values, defined
/// once in `child-args`.
pub use child_args::{AlphaSemantics, Speed};

/// The procedure choices the paper leaves open (`[procedure]`); the defaults are procedure v1.
/// The plant's options, when given, override the plant's own configuration (`plant_config`
/// or the scenario preset); absent, that configuration's value stands.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct ProcedureConfig {
    /// What an accepted α does: `freeze` (v1), `tune`, or `fixed:<α>` (no supervisor).
    pub alpha: AlphaSemantics,
    /// Which node the simulated sensors read: `hotspot` (v1), `die`, `board` (simulation only).
    pub sensors: Option<SensorPlacement>,
    /// When a peak reading is a violation: `">="` (v1) or `">"`.
    pub violation: Option<ViolationTest>,
    /// Least cool-down after a violation, s of mission time (v1: 0, the threshold alone).
    pub cooldown_min_s: Option<f64>,
    /// What a cool-down after a violation waits for besides the start threshold:
    /// `threshold` (v1: nothing) or `settled` (the peak has stopped falling).
    pub cooldown_end: Option<CooldownEnd>,
    /// The control period, s (simulation only; v1: the plant config's, 1 s in the presets).
    /// On `--plant sysfs` the period is `[sysfs] control_period_s`.
    pub control_period_s: Option<f64>,
    /// What learns the settings: `sac` (plain SAC, the default), `sac-lagrangian` or
    /// `residual-pid` (simulation only); `--learner` overrides it. Settings in `[learner]`.
    #[serde(skip_serializing_if = "Learner::is_sac")]
    pub learner: Learner,
    /// The levers a supervisor may move besides α (`cost-target`, `utilisation-weight`,
    /// `safety-weight`). Absent: every lever the learner has (the target cost rate only with
    /// `sac-lagrangian`); `[]`: α alone, the paper's supervisor.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub levers: Option<Vec<Lever>>,
    /// Levers moved by schedule, without a supervisor (`--mode auto`): `[[procedure.schedule]]`
    /// tables, at most one per lever (see `config/controller.toml`).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub schedule: Vec<LeverSchedule>,
}

impl ProcedureConfig {
    /// Refuses a lever the learner does not have (the target cost rate without
    /// `sac-lagrangian`) in `levers` or a schedule: checked once the command line's
    /// `--learner` is applied.
    pub fn check_levers(&self) -> Result<(), String> {
        let lagrangian = self.learner == Learner::SacLagrangian;
        let list = self.levers.iter().flatten();
        for lever in self.schedule.iter().map(|s| &s.lever).chain(list) {
            if *lever == Lever::CostTarget && !lagrangian {
                return Err(format!(
                    "[procedure] the cost-target lever is sac-lagrangian's target cost rate, and the learner is {}: use --learner sac-lagrangian or another lever",
                    self.learner
                ));
            }
        }
        Ok(())
    }

    /// The levers a supervisor may move with this procedure: α, and those `levers` names (by
    /// default all) that the learner has.
    pub fn lever_set(&self) -> LeverSet {
        let has = |l: &Lever| *l != Lever::CostTarget || self.learner == Learner::SacLagrangian;
        match &self.levers {
            Some(list) => LeverSet::of(list.iter().copied().filter(has)),
            None => LeverSet::of(Lever::ALL.iter().copied().filter(has)),
        }
    }

    /// The plant's options of this procedure.
    pub fn plant(&self) -> PlantProcedure {
        PlantProcedure {
            sensors: self.sensors,
            violation: self.violation,
            cooldown_min_s: self.cooldown_min_s,
            cooldown_end: self.cooldown_end,
            control_period_s: self.control_period_s,
        }
    }
}

/// The part of the configuration that lives in the TOML file. Every field has a default.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct FileConfig {
    /// SAC hyper-parameters (defaults: Stable-Baselines3's).
    pub sac: SacConfig,
    /// Reward shaping (see docs/plant.md).
    pub reward: RewardConfig,
    /// Mapping from the policy's outputs to core settings.
    pub action: ActionMap,
    /// Loop settings.
    pub control: LoopConfig,
    /// Procedure options (defaults: procedure v1).
    pub procedure: ProcedureConfig,
    /// The settings of the learner options (`[procedure] learner`; see docs/learner.md).
    #[serde(skip_serializing_if = "LearnerConfig::is_default")]
    pub learner: LearnerConfig,
    /// The Linux backend (used with `--plant sysfs`).
    pub sysfs: Option<SysfsConfig>,
    /// A simulated-plant parameter file (TOML, see docs/plant.md), instead of the preset.
    pub plant_config: Option<PathBuf>,
}

/// Loop settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LoopConfig {
    /// Steps between checkpoints. Default 3600 (one hour of 1 s periods). Each checkpoint
    /// writes the head (networks and state) and one replay segment of the transitions since
    /// the last, so the number of segment files on disk is about `buffer_size` over this.
    pub checkpoint_every_steps: u64,
    /// Longest wall time to wait for an expected α decision at full speed, s. Default 120.
    pub alpha_wait_max_s: f64,
    /// A supervisor whose last heartbeat is older than this is treated as gone, wall s. Default 5.
    pub supervisor_stale_s: f64,
    /// Paced loops (hardware, or a simulation at a finite speed): end each period's sleep this
    /// long before its deadline and spin on the clock to it, ms, so that a wake-up up to this
    /// much late does not delay the period; costs up to this much CPU per period; 0 sleeps to
    /// the deadline. At most 100. Default: [`REAL_TIME_WAKE_EARLY_MS`] when the loop runs in
    /// real time (hardware, or a simulation at speed 1), 0 otherwise.
    pub wake_early_ms: Option<f64>,
}

/// The default early wake-up of a real-time loop, ms: with it the period's start stayed within
/// 0.03 ms of its deadline at p99 and 1 ms at worst beside SmolLM2 with the other core busy,
/// against 0.2 and 2.2 ms without (docs/flight.md, "The control period under load").
pub const REAL_TIME_WAKE_EARLY_MS: f64 = 2.0;

impl LoopConfig {
    /// The early wake-up for a loop at `factor` simulated seconds per wall second.
    pub fn wake_early(&self, factor: f64) -> std::time::Duration {
        let ms = match self.wake_early_ms {
            Some(ms) => ms,
            None if factor == 1.0 => REAL_TIME_WAKE_EARLY_MS,
            None => 0.0,
        };
        std::time::Duration::from_secs_f64(ms / 1000.0)
    }
}

impl Default for LoopConfig {
    fn default() -> Self {
        Self {
            checkpoint_every_steps: 3600,
            alpha_wait_max_s: 120.0,
            supervisor_stale_s: 5.0,
            wake_early_ms: None,
        }
    }
}

impl FileConfig {
    /// Reads and checks a config file; every error names the file, and a bad value its key,
    /// the value and what is allowed.
    pub fn load(path: &Path) -> anyhow::Result<Self> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| anyhow::anyhow!("cannot read config {}: {e}", path.display()))?;
        let cfg: Self = toml::from_str(&text).map_err(|e| {
            // One line: toml's message (it names the key and what is allowed, except for a
            // value refused by its range check, whose key is taken from the line) and where.
            let at = e.span().map_or(String::new(), |span| {
                let before = &text[..span.start.min(text.len())];
                let line = before.matches('\n').count() + 1;
                let column = before.len() - before.rfind('\n').map_or(0, |i| i + 1) + 1;
                let key = key_at(&text, span.start).map_or(String::new(), |k| format!(", key {k}"));
                format!(" (line {line}, column {column}{key})")
            });
            anyhow::anyhow!(
                "config {}: {}{at}",
                path.display(),
                e.message().trim().replace('\n', " ")
            )
        })?;
        cfg.validate()
            .map_err(|e| anyhow::anyhow!("config {}: {e}", path.display()))?;
        Ok(cfg)
    }

    /// Checks every value the types alone do not bound (a default config passes).
    pub fn validate(&self) -> anyhow::Result<()> {
        use anyhow::bail;
        self.sac.validate()?;
        self.learner.validate()?;
        // The largest plant the messages can describe bounds the dimensions.
        let (obs, act) = (
            crate::plant::observation_dim(ipc_types::MAX_SENSORS, ipc_types::MAX_CORES),
            ipc_types::MAX_CORES,
        );
        if let Some(memory) = machine_memory_bytes() {
            self.sac.check_memory(obs, act, memory)?;
        }
        let a = self.action.offline_below;
        if !(a.is_finite() && (-1.0..1.0).contains(&a)) {
            bail!(
                "[action] offline_below = {a}: must lie in [-1, 1) (the policy's outputs span \
                 [-1, 1]; -1 never takes a core offline, a value of 1 or more would keep every core offline)"
            );
        }
        let c = &self.control;
        if c.checkpoint_every_steps == 0 {
            bail!("[control] checkpoint_every_steps = 0: must be at least 1 step");
        }
        for (key, v) in [
            ("alpha_wait_max_s", c.alpha_wait_max_s),
            ("supervisor_stale_s", c.supervisor_stale_s),
        ] {
            if !(v.is_finite() && v > 0.0) {
                bail!("[control] {key} = {v}: must be a positive number of seconds");
            }
        }
        if let Some(w) = c.wake_early_ms
            && !(w.is_finite() && (0.0..=100.0).contains(&w))
        {
            bail!("[control] wake_early_ms = {w}: must be a number of milliseconds from 0 to 100");
        }
        if let Some(t) = self.procedure.cooldown_min_s
            && !(t.is_finite() && t >= 0.0)
        {
            bail!("[procedure] cooldown_min_s = {t}: must be a number of seconds >= 0");
        }
        if let Some(t) = self.procedure.control_period_s
            && !(t.is_finite() && t > 0.0)
        {
            bail!("[procedure] control_period_s = {t}: must be a positive number of seconds");
        }
        child_args::lever::check_schedules(&self.procedure.schedule)
            .map_err(|e| anyhow::anyhow!("[[procedure.schedule]] {e}"))?;
        Ok(())
    }
}

/// The key whose value starts at byte `at` of a TOML text, with its table (`[reward]
/// violation_penalty`), when the line is a plain `key = value`.
fn key_at(text: &str, at: usize) -> Option<String> {
    let at = at.min(text.len());
    let start = text[..at].rfind('\n').map_or(0, |i| i + 1);
    let (key, _) = text[start..at].split_once('=')?;
    let key = key.trim();
    if key.is_empty() || key.starts_with('#') {
        return None;
    }
    let table = text[..start]
        .lines()
        .rev()
        .map(str::trim)
        .find(|l| l.starts_with('[') && l.ends_with(']'));
    Some(table.map_or_else(|| key.to_owned(), |t| format!("{t} {key}")))
}

/// This machine's memory (`MemTotal` of /proc/meminfo), if it can be read.
fn machine_memory_bytes() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemTotal:"))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    kib.checked_mul(1024)
}

/// Which α decisions the loop takes and when they apply.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AlphaTiming {
    /// Latency model.
    pub latency: LatencyModel,
    /// The supervisor's window, s of mission time, if known: then, at full speed, the loop
    /// waits at each window's end for the decision it expects (bounded).
    pub window_s: Option<f64>,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_shipped_example_config_loads() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("config/controller.toml");
        let cfg = FileConfig::load(&path).unwrap();
        assert_eq!(cfg.sac, SacConfig::default());
        assert_eq!(cfg.control, LoopConfig::default());
        assert_eq!(cfg.reward, RewardConfig::default());
        assert_eq!(cfg.action, ActionMap::default());
    }

    #[test]
    fn the_shipped_schedule_examples_parse_and_a_bad_or_unavailable_one_is_refused() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("config/controller.toml");
        let text = std::fs::read_to_string(path).unwrap();
        let uncommented: String = text
            .lines()
            .map(|l| {
                let body = l.strip_prefix("# ").unwrap_or(l);
                let example = [
                    "[[procedure.schedule]]",
                    "lever =",
                    "piecewise =",
                    "orbit =",
                    "after_violations =",
                ]
                .iter()
                .any(|k| body.starts_with(k));
                if example { body } else { l }
            })
            .collect::<Vec<_>>()
            .join("\n");
        let cfg: FileConfig = toml::from_str(&uncommented).unwrap();
        cfg.validate().unwrap();
        let levers: Vec<Lever> = cfg.procedure.schedule.iter().map(|s| s.lever).collect();
        assert_eq!(
            levers,
            [Lever::Alpha, Lever::SafetyWeight, Lever::UtilisationWeight]
        );
        assert_eq!(cfg.procedure.check_levers(), Ok(()));

        let bad: FileConfig = toml::from_str(
            "[[procedure.schedule]]\nlever = 'alpha'\npiecewise = { at_h = [0, 2], values = [0.3, 5.0] }",
        )
        .unwrap();
        let e = bad.validate().unwrap_err().to_string();
        assert!(
            e.contains("[[procedure.schedule]]") && e.contains("bounds"),
            "{e}"
        );
        let cost: FileConfig = toml::from_str(
            "[[procedure.schedule]]\nlever = 'cost-target'\npiecewise = { at_h = [0], values = [0.05] }",
        )
        .unwrap();
        let e = cost.procedure.check_levers().unwrap_err();
        assert!(e.contains("sac-lagrangian"), "{e}");
    }

    #[test]
    fn the_levers_a_supervisor_may_move_follow_the_learner_and_the_list() {
        let mut p = ProcedureConfig::default();
        let set = p.lever_set();
        assert!(set.contains(Lever::SafetyWeight) && !set.contains(Lever::CostTarget));
        p.learner = Learner::SacLagrangian;
        assert!(p.lever_set().contains(Lever::CostTarget));
        p.levers = Some(vec![]);
        assert_eq!(p.lever_set(), LeverSet::ALPHA);
        p.levers = Some(vec![Lever::CostTarget]);
        assert!(p.lever_set().contains(Lever::CostTarget));
        assert!(!p.lever_set().contains(Lever::UtilisationWeight));
    }

    #[test]
    fn a_real_time_loop_wakes_early_by_default_and_a_set_value_holds_at_any_speed() {
        let ms = std::time::Duration::from_millis;
        let d = LoopConfig::default();
        assert_eq!(d.wake_early(1.0), ms(2));
        assert_eq!(d.wake_early(60.0), ms(0));
        assert_eq!(d.wake_early(f64::INFINITY), ms(0));
        let set: FileConfig = toml::from_str("[control]\nwake_early_ms = 0.5\n").unwrap();
        assert_eq!(
            set.control.wake_early(60.0),
            std::time::Duration::from_micros(500)
        );
        let off: FileConfig = toml::from_str("[control]\nwake_early_ms = 0\n").unwrap();
        assert_eq!(off.control.wake_early(1.0), ms(0));
        for bad in ["-1", "101", "nan"] {
            let f: FileConfig =
                toml::from_str(&format!("[control]\nwake_early_ms = {bad}\n")).unwrap();
            let err = f.validate().unwrap_err().to_string();
            assert!(err.contains("wake_early_ms"), "{err}");
        }
    }

    #[test]
    fn speeds_parse() {
        assert_eq!("max".parse(), Ok(Speed::Max));
        assert_eq!("60".parse(), Ok(Speed::Factor(60.0)));
        assert!("0".parse::<Speed>().is_err());
        assert!("fast".parse::<Speed>().is_err());
    }

    #[test]
    fn an_unknown_key_is_an_error_that_names_it() {
        let p: FileConfig = toml::from_str("[procedure]\nalpha = \"fixed:0.05\"\n").unwrap();
        assert_eq!(p.procedure.alpha, AlphaSemantics::Fixed(0.05));
        assert_eq!((p.procedure.sensors, p.procedure.violation), (None, None));
        let p: FileConfig = toml::from_str(
            "[procedure]\nsensors = \"board\"\nviolation = \">\"\ncooldown_end = \"settled\"\n\
             control_period_s = 2.0\n",
        )
        .unwrap();
        let mut sim = crate::plant::SimConfig::preset(crate::plant::Scenario::Iss);
        p.procedure.plant().apply_to(&mut sim);
        assert_eq!(sim.sensors.placement, SensorPlacement::Board);
        assert_eq!(sim.episode.violation, ViolationTest::Above);
        assert_eq!(sim.episode.cooldown_end, CooldownEnd::Settled);
        assert_eq!(sim.control_period_s, 2.0);
        assert_eq!(
            FileConfig::default().procedure.alpha,
            AlphaSemantics::Freeze
        );
        for bad in ["\"fixed:-1\"", "\"fixed:x\"", "\"freez\""] {
            let err =
                toml::from_str::<FileConfig>(&format!("[procedure]\nalpha = {bad}\n")).unwrap_err();
            assert!(err.to_string().contains("α semantics"), "{err}");
        }
        let err = toml::from_str::<FileConfig>("[control]\ncheckpoint_every = 5\n").unwrap_err();
        assert!(err.to_string().contains("checkpoint_every"), "{err}");
        let ok: FileConfig = toml::from_str("[sac]\nbatch_size = 64\n").unwrap();
        assert_eq!(ok.sac.batch_size, 64);
        assert_eq!(ok.control.checkpoint_every_steps, 3600);
    }

    /// Every key is optional, as the shipped file says: a table with one key takes the
    /// defaults for the others. Regression: `[reward]` or `[action]` with a key left out was
    /// refused ("missing field `survival`").
    #[test]
    fn a_table_with_some_keys_takes_the_defaults_for_the_others() {
        let c: FileConfig = toml::from_str("[reward]\nsafety_weight = 0.3\n").unwrap();
        let want = RewardConfig {
            safety_weight: 0.3,
            ..RewardConfig::default()
        };
        assert_eq!(c.reward, want);
        let c: FileConfig = toml::from_str("[action]\n[reward]\n").unwrap();
        assert_eq!(
            (c.action, c.reward),
            (ActionMap::default(), RewardConfig::default())
        );
        let e = toml::from_str::<FileConfig>("[reward]\nsafety = 0.3\n").unwrap_err();
        assert!(e.to_string().contains("unknown field `safety`"), "{e}");
    }

    #[test]
    fn a_non_finite_reward_or_an_impossible_width_is_refused_with_its_key() {
        let dir = tempfile::tempdir().unwrap();
        for (text, want) in [
            (
                "[reward]\nsurvival = 0.1\nutilisation_weight = 1.0\nsafety_weight = 0.2\n\
                 safety_band_c = 2.0\nviolation_penalty = nan\n",
                "NaN is not allowed: must be a finite number (line 6, column 21, key [reward] \
                 violation_penalty)",
            ),
            (
                "[sac]\nhidden = [100000000, 100000000]\n",
                "[sac] hidden: [100000000, 100000000]: needs 1 to 8 layers, each 1 to 16384 wide",
            ),
        ] {
            let path = dir.path().join("c.toml");
            std::fs::write(&path, text).unwrap();
            let e = format!("{:#}", FileConfig::load(&path).unwrap_err());
            assert!(e.contains(want) && e.contains("c.toml"), "{e}");
        }
    }
}
