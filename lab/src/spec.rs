//! What an experiment is made of: the paper's three scenarios, the supervisors, and the runs
//! (one per arm and repetition), each with a key that names its directory in the run store so
//! that a finished run is found again (resume) and shared (the baseline does not depend on the
//! supervisor, and the two ISS experiments fly the same plant).

use std::path::{Path, PathBuf};

use child_args::{AlphaSemantics, Backend, Kernels, LatencyModel, Learner, Scenario, Speed};
use serde::{Deserialize, Serialize};

/// The paper's experiments.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum ExpScenario {
    /// Ground lab: fan-cooled rack, 60 °C limit, 60 min window.
    Ground,
    /// ISS, short cycle: 57 °C limit, 15 min window.
    IssShort,
    /// ISS, orbital cycle: 57 °C limit, 90 min window (one orbit).
    IssOrbital,
}

impl ExpScenario {
    /// The name used in files and directories.
    pub fn name(self) -> &'static str {
        match self {
            Self::Ground => "ground",
            Self::IssShort => "iss-short",
            Self::IssOrbital => "iss-orbital",
        }
    }

    /// The simulated plant (`rl-controller --scenario`).
    pub fn plant(self) -> Scenario {
        match self {
            Self::Ground => Scenario::Ground,
            Self::IssShort | Self::IssOrbital => Scenario::Iss,
        }
    }

    /// The paper's supervisor window, minutes.
    pub fn default_window_min(self) -> f64 {
        match self {
            Self::Ground => 60.0,
            Self::IssShort => 15.0,
            Self::IssOrbital => 90.0,
        }
    }

    /// The thermal limit of the plant preset, °C (docs/plant.md).
    pub fn limit_c(self) -> f64 {
        match self {
            Self::Ground => 60.0,
            Self::IssShort | Self::IssOrbital => 57.0,
        }
    }
}

/// Who supervises the agentic arm.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum SupervisorKind {
    /// The LLM (llama.cpp, `--model`).
    Llm,
    /// The system prompt's rules written as code.
    Rules,
    /// Scripted decisions (CI).
    Mock,
    /// The content-free control: a uniform tool and α, seeded by the run's seed.
    Random,
}

impl SupervisorKind {
    /// The name used in files and directories.
    pub fn name(self) -> &'static str {
        match self {
            Self::Llm => "llm",
            Self::Rules => "rules",
            Self::Mock => "mock",
            Self::Random => "random",
        }
    }

    /// `llm-supervisor --backend`.
    pub fn backend(self) -> Backend {
        match self {
            Self::Llm => Backend::Llama,
            Self::Rules => Backend::Rules,
            Self::Mock => Backend::Mock,
            Self::Random => Backend::Random,
        }
    }
}

/// The two arms of a comparison.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, PartialOrd, Ord)]
#[serde(rename_all = "lowercase")]
pub enum Arm {
    /// The controller alone, α tuned by SAC (`--mode auto`).
    Baseline,
    /// The controller in `--mode supervised` plus the supervisor.
    Agentic,
}

impl Arm {
    /// The name used in files.
    pub fn name(self) -> &'static str {
        match self {
            Self::Baseline => "baseline",
            Self::Agentic => "agentic",
        }
    }
}

/// Everything that decides the outcome of one run. Two runs with equal keys are the same run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[expect(missing_docs)]
pub struct RunKey {
    /// Bumped when the meaning of a key changes.
    pub key_version: u32,
    /// ASTREA's version (a new version re-runs).
    pub astrea_version: String,
    /// The plant (`ground` or `iss`).
    pub plant: Scenario,
    /// Simulated hours.
    pub hours: f64,
    /// Seed of the controller (and of the LLM's sampler).
    pub seed: u64,
    pub arm: Arm,
    /// Agentic only: the supervisor.
    pub supervisor: Option<SupervisorKind>,
    /// Agentic only: the model file (name and size).
    pub model: Option<String>,
    /// Agentic only: the latency model.
    pub latency: Option<LatencyModel>,
    /// Agentic only: the window, minutes.
    pub window_min: Option<f64>,
    /// Simulation speed (`max` or a factor).
    pub speed: Speed,
    /// Agentic only: what an accepted α does (`rl-controller --alpha-semantics`); absent for
    /// `freeze`, procedure v1, so that the keys of the runs made before it was named stay the
    /// same.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub alpha_semantics: Option<AlphaSemantics>,
    /// Both arms: the plant's procedure options (`[procedure]` of the controller's config),
    /// absent when they are procedure v1's, so that older keys stay the same.
    #[serde(default, skip_serializing_if = "PlantProcedure::is_v1")]
    pub procedure: PlantProcedure,
    /// Both arms: the controller's kernels (`rl-controller --kernels`) when they are the
    /// per-CPU `native` ones, whose numerics differ between machines; absent for `portable`,
    /// the one choice every AVX2+FMA machine computes alike, so older keys stay the same.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub kernels: Option<Kernels>,
    /// Both arms: the controller's learner (`rl-controller --learner`) when it is not plain
    /// `sac`, the paper's; absent for `sac`, so older keys stay the same.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub learner: Option<Learner>,
    /// The architecture the controller runs on when it is not x86-64 (`aarch64`): its
    /// portable kernels differ from x86-64's (`rl-controller/src/sac/kernels.rs`), so its runs
    /// are other runs; absent on x86-64, so older keys stay the same.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub arch: Option<String>,
    /// Baseline arm: levers moved by schedule (`[[procedure.schedule]]` of the controller's
    /// config; the headroom map's settings); absent when none, so older keys stay the same.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub schedule: Vec<child_args::LeverSchedule>,
    /// Agentic only: the lever the supervisor moves (`llm-supervisor --lever`) when it is not
    /// α, the paper's; absent for α, so older keys stay the same.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lever: Option<child_args::Lever>,
}

/// The baseline-arm run (the controller alone, automatic α) of these options: the key the
/// experiments' baseline of the same plant, learner, hours, seed and procedure has, so that
/// the dose-response, the learners and the headroom map share those runs with them.
pub fn baseline_run(
    scenario: ExpScenario,
    kernels: Kernels,
    learner: Learner,
    hours: f64,
    seed: u64,
    procedure: PlantProcedure,
    store: &Path,
) -> anyhow::Result<RunSpec> {
    baseline_plan(scenario, kernels, learner, hours, seed, procedure)
        .runs(store)
        .into_iter()
        .find(|s| s.key.arm == Arm::Baseline)
        .ok_or_else(|| anyhow::anyhow!("a plan has a baseline run"))
}

/// The one-repetition plan whose baseline arm is [`baseline_run`] (its agentic arm, the rules
/// at the scenario's window, is never run by the commands that use it).
pub fn baseline_plan(
    scenario: ExpScenario,
    kernels: Kernels,
    learner: Learner,
    hours: f64,
    seed: u64,
    procedure: PlantProcedure,
) -> Plan {
    Plan {
        kernels,
        learner,
        scenario,
        hours,
        repetitions: 1,
        supervisor: SupervisorKind::Rules,
        lever: child_args::Lever::Alpha,
        model: None,
        latency: child_args::LatencyModel::Paper,
        window_min: scenario.default_window_min(),
        speed: child_args::Speed::Max,
        seed,
        alpha_semantics: None,
        procedure,
    }
}

/// [`RunKey::arch`] for the architecture this binary was built for.
pub fn key_arch() -> Option<String> {
    (std::env::consts::ARCH != "x86_64").then(|| std::env::consts::ARCH.to_owned())
}

pub use thermal_plant::PlantProcedure;

/// The controller's `[procedure]` table for a run's plant options and schedules (the
/// controller's keys are the same names).
pub fn controller_toml(p: &PlantProcedure, schedule: &[child_args::LeverSchedule]) -> String {
    #[derive(Serialize)]
    struct Procedure<'a> {
        #[serde(flatten)]
        plant: &'a PlantProcedure,
        #[serde(skip_serializing_if = "<[_]>::is_empty")]
        schedule: &'a [child_args::LeverSchedule],
    }
    #[derive(Serialize)]
    struct File<'a> {
        procedure: Procedure<'a>,
    }
    toml::to_string(&File {
        procedure: Procedure { plant: p, schedule },
    })
    .unwrap_or_default()
}

impl RunKey {
    /// The directory name in the run store: readable, plus a hash of the whole key.
    pub fn dir_name(&self) -> String {
        let json = serde_json::to_string(self).unwrap_or_default();
        let hash = crc32fast::hash(json.as_bytes());
        let hours = fmt_num(self.hours);
        match (self.arm, self.supervisor) {
            (Arm::Agentic, Some(s)) => format!(
                "{}-{hours}h-seed{}-{}{}-w{}{}-{hash:08x}",
                self.plant,
                self.seed,
                s.name(),
                self.lever.map(|l| format!("-{l}")).unwrap_or_default(),
                fmt_num(self.window_min.unwrap_or_default()),
                self.alpha_semantics
                    .map(|a| format!("-{a}"))
                    .unwrap_or_default()
            ),
            _ => format!(
                "{}-{hours}h-seed{}-baseline{}-{hash:08x}",
                self.plant,
                self.seed,
                self.alpha_semantics
                    .map(|a| format!("-{}", a.to_string().replace(':', "")))
                    .unwrap_or_default()
            ),
        }
    }
}

/// Whether `lever` and `learner` are the paper's (α on plain SAC): the only controller the
/// paper's figures are figures of. `collect::Results::papers_controller` is the same rule on
/// a recorded result, where the paper's lever and learner are left out (`None`).
pub fn papers_controller(lever: child_args::Lever, learner: Learner) -> bool {
    lever == child_args::Lever::Alpha && learner.is_sac()
}

/// The lever and the learner, each after `sep`, where they are not the paper's (α, `sac`):
/// what names an experiment's output directory and a sweep's cell beyond the paper's settings.
pub fn beyond_the_paper(lever: child_args::Lever, learner: Learner, sep: &str) -> String {
    let mut s = String::new();
    if lever != child_args::Lever::Alpha {
        s += &format!("{sep}{lever}");
    }
    if learner != Learner::Sac {
        s += &format!("{sep}{learner}");
    }
    s
}

/// Refuses a run length shorter than one control period of `procedure` (1 s unless it says
/// otherwise): such a run has no step, and would read as finished with nothing measured.
pub fn check_one_step(hours: f64, procedure: &PlantProcedure) -> anyhow::Result<()> {
    let period = procedure.control_period_s.unwrap_or(1.0);
    anyhow::ensure!(
        hours * 3600.0 >= period,
        "{} h is {} s, shorter than one control period ({period} s): a run needs at least one \
         step; give more hours",
        fmt_num(hours),
        fmt_num((hours * 3600.0 * 1000.0).round() / 1000.0)
    );
    Ok(())
}

/// The first entry of `values` that an earlier one equals: a list of seeds, arms or
/// directories naming one twice would count its runs twice.
pub fn first_repeat<T: PartialEq>(values: &[T]) -> Option<&T> {
    values
        .iter()
        .enumerate()
        .find(|(i, v)| values[..*i].contains(v))
        .map(|(_, v)| v)
}

/// A number without a trailing `.0`.
pub fn fmt_num(x: f64) -> String {
    if x.fract() == 0.0 && x.abs() < 1e15 {
        format!("{}", x as i64)
    } else {
        format!("{x}")
    }
}

/// One run of the experiment.
#[derive(Debug, Clone, PartialEq)]
#[expect(missing_docs)]
pub struct RunSpec {
    pub key: RunKey,
    /// Repetition index, from 0.
    pub rep: u32,
    /// Its directory in the run store.
    pub dir: PathBuf,
}

impl RunSpec {
    /// A short label for progress bars and logs (the learner named when it is not `sac`).
    pub fn label(&self) -> String {
        format!(
            "{}{} rep {} (seed {})",
            match self.key.supervisor {
                Some(s) => format!("agentic/{}", s.name()),
                None => "baseline".to_owned(),
            },
            self.key
                .learner
                .map(|l| format!(" {l}"))
                .unwrap_or_default(),
            self.rep,
            self.key.seed
        )
    }
}

/// The settings of one experiment, resolved.
#[derive(Debug, Clone, PartialEq)]
#[expect(missing_docs)]
pub struct Plan {
    pub scenario: ExpScenario,
    /// Simulated hours per run.
    pub hours: f64,
    /// Repetitions (seeds `seed`, `seed + 1`, …).
    pub repetitions: u32,
    /// The supervisor of the agentic arm.
    pub supervisor: SupervisorKind,
    /// The lever the agentic arm's supervisor moves (α: the paper's).
    pub lever: child_args::Lever,
    /// The model (LLM only).
    pub model: Option<PathBuf>,
    /// Latency model (`rl-controller --latency`).
    pub latency: LatencyModel,
    /// Window, minutes.
    pub window_min: f64,
    /// Simulation speed.
    pub speed: Speed,
    /// First seed.
    pub seed: u64,
    /// The agentic arm's α semantics (None: `freeze`, procedure v1).
    pub alpha_semantics: Option<AlphaSemantics>,
    /// Both arms: the plant's procedure options.
    pub procedure: PlantProcedure,
    /// Both arms: the controller's kernels.
    pub kernels: Kernels,
    /// Both arms: the controller's learner.
    pub learner: Learner,
}

/// How a model file enters a key: its name and size (hashing 100 MB–1 GB at every start would
/// cost more than it buys; the bootstrap script checks the SHA-256).
pub fn model_id(path: &Path) -> String {
    let size = std::fs::metadata(path).map(|m| m.len()).unwrap_or(0);
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    format!("{name} ({size} bytes)")
}

impl Plan {
    /// Every run, baseline and agentic for each repetition, with directories under `store`.
    pub fn runs(&self, store: &Path) -> Vec<RunSpec> {
        let mut out = Vec::new();
        for rep in 0..self.repetitions {
            let seed = self.seed + u64::from(rep);
            let base = RunKey {
                key_version: 1,
                astrea_version: env!("CARGO_PKG_VERSION").to_owned(),
                plant: self.scenario.plant(),
                hours: self.hours,
                seed,
                arm: Arm::Baseline,
                supervisor: None,
                model: None,
                latency: None,
                window_min: None,
                speed: self.speed,
                alpha_semantics: None,
                procedure: self.procedure,
                kernels: (self.kernels != Kernels::Portable).then_some(self.kernels),
                learner: (self.learner != Learner::Sac).then_some(self.learner),
                arch: key_arch(),
                schedule: Vec::new(),
                lever: None,
            };
            let agentic = RunKey {
                arm: Arm::Agentic,
                supervisor: Some(self.supervisor),
                model: (self.supervisor == SupervisorKind::Llm)
                    .then(|| self.model.as_deref().map(model_id))
                    .flatten(),
                latency: Some(self.latency),
                window_min: Some(self.window_min),
                alpha_semantics: self.alpha_semantics,
                lever: (self.lever != child_args::Lever::Alpha).then_some(self.lever),
                ..base.clone()
            };
            for key in [base, agentic] {
                out.push(RunSpec {
                    dir: store.join(key.dir_name()),
                    key,
                    rep,
                });
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plan(scenario: ExpScenario, supervisor: SupervisorKind) -> Plan {
        Plan {
            scenario,
            hours: 24.0,
            repetitions: 3,
            supervisor,
            lever: child_args::Lever::Alpha,
            model: None,
            latency: LatencyModel::Paper,
            window_min: scenario.default_window_min(),
            speed: Speed::Max,
            seed: 0,
            alpha_semantics: None,
            procedure: PlantProcedure::default(),
            kernels: Kernels::Portable,
            learner: Learner::Sac,
        }
    }

    #[test]
    fn another_learner_makes_other_runs_and_sac_keeps_the_old_keys() {
        let store = Path::new("/store");
        let p = plan(ExpScenario::Ground, SupervisorKind::Rules);
        let sac = p.runs(store);
        for r in &sac {
            let json = serde_json::to_string(&r.key).unwrap();
            assert!(
                !json.contains("learner"),
                "a sac key gained a field: {json}"
            );
        }
        for learner in [Learner::SacLagrangian, Learner::ResidualPid] {
            let other = Plan {
                learner,
                ..p.clone()
            }
            .runs(store);
            for (o, s) in other.iter().zip(&sac) {
                assert_eq!(o.key.learner, Some(learner));
                assert_ne!(o.dir, s.dir, "{learner} would share a sac run's directory");
            }
        }
    }

    #[test]
    fn another_lever_makes_other_agentic_runs_on_the_same_baselines() {
        let store = Path::new("/store");
        let p = plan(ExpScenario::Ground, SupervisorKind::Random);
        let alpha = p.runs(store);
        for r in &alpha {
            let json = serde_json::to_string(&r.key).unwrap();
            assert!(!json.contains("lever"), "an α key gained a field: {json}");
        }
        let safety = Plan {
            lever: child_args::Lever::SafetyWeight,
            ..p.clone()
        }
        .runs(store);
        for (s, a) in safety.iter().zip(&alpha) {
            match s.key.arm {
                Arm::Baseline => {
                    assert_eq!(s.dir, a.dir, "the baseline does not depend on the lever")
                }
                Arm::Agentic => {
                    assert_eq!(s.key.lever, Some(child_args::Lever::SafetyWeight));
                    assert_ne!(s.dir, a.dir);
                    let name = s.dir.file_name().unwrap().to_string_lossy().into_owned();
                    assert!(name.contains("random-safety-weight-w60"), "{name}");
                }
            }
        }
    }

    #[test]
    fn an_aarch64_run_is_another_run_and_x86_64_keys_name_no_architecture() {
        let store = Path::new("/store");
        let runs = plan(ExpScenario::IssShort, SupervisorKind::Mock).runs(store);
        #[cfg(target_arch = "x86_64")]
        for r in &runs {
            assert_eq!(key_arch(), None);
            let json = serde_json::to_string(&r.key).unwrap();
            assert!(
                !json.contains("arch"),
                "an x86-64 key gained a field: {json}"
            );
        }
        for r in &runs {
            let mut other = r.key.clone();
            other.arch = Some(
                if r.key.arch.is_some() {
                    "riscv64"
                } else {
                    "aarch64"
                }
                .into(),
            );
            assert_ne!(other.dir_name(), r.key.dir_name());
        }
    }

    #[test]
    fn native_kernels_make_other_runs_and_portable_keeps_the_old_keys() {
        let store = Path::new("/store");
        let p = plan(ExpScenario::IssShort, SupervisorKind::Mock);
        let portable = p.runs(store);
        for r in &portable {
            let json = serde_json::to_string(&r.key).unwrap();
            assert!(
                !json.contains("kernels"),
                "a portable key gained a field: {json}"
            );
        }
        let native = Plan {
            kernels: Kernels::Native,
            ..p.clone()
        }
        .runs(store);
        assert_eq!(native.len(), portable.len());
        for (n, q) in native.iter().zip(&portable) {
            assert_eq!(n.key.kernels, Some(Kernels::Native));
            assert_ne!(
                n.dir, q.dir,
                "a native run would share a portable run's directory"
            );
        }
    }

    #[test]
    fn procedure_v1_keeps_the_old_keys_and_other_options_make_other_runs() {
        let store = Path::new("/store");
        let p = plan(ExpScenario::Ground, SupervisorKind::Rules);
        let v1 = p.runs(store);
        let json = serde_json::to_string(&v1[1].key).unwrap();
        assert!(
            !json.contains("procedure") && !json.contains("alpha_semantics"),
            "a v1 key gained fields: {json}"
        );
        // The plant's options change both arms.
        let mut q = p.clone();
        q.procedure.sensors = Some(thermal_plant::SensorPlacement::Board);
        let board = q.runs(store);
        assert_ne!(v1[0].dir, board[0].dir);
        assert_ne!(v1[1].dir, board[1].dir);
        let toml = controller_toml(&board[0].key.procedure, &[]);
        assert_eq!(toml, "[procedure]\nsensors = \"board\"\n");
        // The controller reads it: its [procedure] keys are the same names.
        let all = PlantProcedure {
            sensors: Some(thermal_plant::SensorPlacement::Die),
            violation: Some(thermal_plant::ViolationTest::Above),
            cooldown_min_s: Some(60.0),
            cooldown_end: Some(thermal_plant::CooldownEnd::Settled),
            control_period_s: Some(2.0),
        };
        let back: std::collections::BTreeMap<String, PlantProcedure> =
            toml::from_str(&controller_toml(&all, &[])).unwrap();
        assert_eq!(back["procedure"], all);
        // α semantics only the agentic arm: the baseline is shared.
        let mut r = p.clone();
        r.alpha_semantics = Some(child_args::AlphaSemantics::Tune);
        let tune = r.runs(store);
        assert_eq!(v1[0].dir, tune[0].dir);
        assert_ne!(v1[1].dir, tune[1].dir);
        assert!(tune[1].dir.to_string_lossy().contains("-tune-"));
    }

    #[test]
    fn a_schedule_makes_another_baseline_run_and_reaches_the_controllers_procedure_table() {
        let store = Path::new("/store");
        let p = plan(ExpScenario::Ground, SupervisorKind::Rules);
        let plain = p.runs(store);
        let mut key = plain[0].key.clone();
        let s = child_args::LeverSchedule::constant(child_args::Lever::SafetyWeight, 0.6);
        key.schedule = vec![s.clone()];
        assert_ne!(key.dir_name(), plain[0].key.dir_name());
        let json = serde_json::to_string(&plain[0].key).unwrap();
        assert!(
            !json.contains("schedule"),
            "a key without one gained it: {json}"
        );
        let text = controller_toml(&PlantProcedure::default(), &key.schedule);
        #[derive(serde::Deserialize)]
        struct File {
            procedure: Procedure,
        }
        #[derive(serde::Deserialize)]
        struct Procedure {
            schedule: Vec<child_args::LeverSchedule>,
        }
        let back: File = toml::from_str(&text).unwrap();
        assert_eq!(back.procedure.schedule, [s], "{text}");
    }

    #[test]
    fn baselines_are_shared_between_supervisors_and_between_the_iss_experiments() {
        let store = Path::new("/store");
        let a = plan(ExpScenario::IssShort, SupervisorKind::Rules).runs(store);
        let b = plan(ExpScenario::IssOrbital, SupervisorKind::Mock).runs(store);
        assert_eq!(a.len(), 6);
        let base = |v: &[RunSpec]| -> Vec<PathBuf> {
            v.iter()
                .filter(|r| r.key.arm == Arm::Baseline)
                .map(|r| r.dir.clone())
                .collect()
        };
        assert_eq!(base(&a), base(&b));
        let agentic = |v: &[RunSpec]| -> Vec<PathBuf> {
            v.iter()
                .filter(|r| r.key.arm == Arm::Agentic)
                .map(|r| r.dir.clone())
                .collect()
        };
        assert!(agentic(&a).iter().all(|d| !agentic(&b).contains(d)));
        let g = plan(ExpScenario::Ground, SupervisorKind::Rules).runs(store);
        assert!(base(&g).iter().all(|d| !base(&a).contains(d)));
    }

    #[test]
    fn repetitions_get_consecutive_seeds_and_distinct_directories() {
        let runs = plan(ExpScenario::Ground, SupervisorKind::Llm).runs(Path::new("/s"));
        let seeds: Vec<u64> = runs.iter().map(|r| r.key.seed).collect();
        assert_eq!(seeds, vec![0, 0, 1, 1, 2, 2]);
        let mut dirs: Vec<&PathBuf> = runs.iter().map(|r| &r.dir).collect();
        dirs.sort();
        dirs.dedup();
        assert_eq!(dirs.len(), 6);
        assert!(
            runs[1]
                .dir
                .to_string_lossy()
                .contains("ground-24h-seed0-llm-w60-")
        );
    }

    #[test]
    fn a_different_latency_model_is_a_different_agentic_run() {
        let mut p = plan(ExpScenario::IssOrbital, SupervisorKind::Rules);
        let a = p.runs(Path::new("/s"));
        p.latency = child_args::LatencyModel::Fixed(60.0);
        let b = p.runs(Path::new("/s"));
        assert_eq!(a[0].dir, b[0].dir);
        assert_ne!(a[1].dir, b[1].dir);
    }
}
