//! `bench checkpoint`: what a checkpoint costs as the replay buffer fills, and whether writing
//! one disturbs the control period.
//!
//! For each ring size the bench builds the controller's core for the simulated ISS plant
//! (default SAC: 256×256, a ring of 10⁶), fills the ring with that many random transitions,
//! writes a first checkpoint (the whole ring in one segment: what every checkpoint wrote
//! before segments, and what the first one after a lost segment writes), then `reps` times
//! pushes one hour of transitions (3600) and writes the next checkpoint. Each write is timed
//! in two parts: the snapshot, on the control thread, and the write itself (encode, CRC,
//! write, fsync, rename), which the controller does on its checkpoint thread.
//!
//! With `--real-time-s S`, the controller's real loop then resumes from the largest ring's
//! checkpoint and runs S control periods in real time (1 s each) writing a checkpoint every
//! `--every` periods; its report gives the period's deviation from its deadline and the
//! deadline overruns.

use std::path::Path;
use std::time::Instant;

use anyhow::Context;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use crate::checkpoint::{self, LearnerState, Snapshot, Writer};
use crate::control::machine::{CoreConfig, PlantShape};
use crate::control::{
    AlphaSemantics, AlphaTiming, ControlConfig, ControllerCore, CoreState, FileConfig,
    LatencyModel, PlantSpec, Speed,
};
use crate::plant::{ActionMap, EpisodeConfig, RewardConfig, Scenario, SimConfig, SimPlant};
use crate::sac::{AlphaMode, SacConfig};
use run_record::PeriodDeviation;

/// Transitions pushed between two hourly checkpoints (1 s periods).
pub const HOUR: usize = 3600;

/// One write.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Write {
    /// Bytes written (head and new segment).
    pub bytes: u64,
    /// Snapshot on the control thread, ms.
    pub snapshot_ms: f64,
    /// The write on the checkpoint thread, ms.
    pub write_ms: f64,
}

/// The writes at one ring size.
#[derive(Debug, Clone, Serialize)]
pub struct SizeRow {
    /// Transitions in the ring before the first write.
    pub transitions: usize,
    /// The first write: the whole ring.
    pub whole: Write,
    /// The hourly writes after it.
    pub hourly: Vec<Write>,
}

/// The real-time run.
#[derive(Debug, Clone, Serialize)]
pub struct RealTime {
    /// Transitions in the ring.
    pub transitions: usize,
    /// Periods run.
    pub periods: u64,
    /// Periods between checkpoints.
    pub every: u64,
    /// Deviation of the period starts from their deadlines.
    pub deviation: Option<PeriodDeviation>,
    /// Periods that overran their deadline.
    pub deadline_overruns: u64,
}

/// What `bench checkpoint --json` prints.
#[derive(Debug, Clone, Serialize)]
pub struct CheckpointBenchReport {
    /// Per ring size.
    pub sizes: Vec<SizeRow>,
    /// The real-time run, if asked for.
    pub real_time: Option<RealTime>,
}

fn core_config(seed: u64) -> (CoreConfig, SimConfig) {
    let sim = SimConfig::preset(Scenario::Iss);
    let cfg = CoreConfig {
        mode: AlphaMode::Auto,
        seed,
        sac: SacConfig::default(),
        reward: RewardConfig::default(),
        action: ActionMap::default(),
        episode: EpisodeConfig::default(),
        timing: AlphaTiming {
            latency: LatencyModel::Real,
            window_s: None,
        },
        speed_factor: 1.0,
        alpha: AlphaSemantics::Freeze,
        levers: ipc_types::LeverSet::ALL,
        schedules: Vec::new(),
        learner: Default::default(),
    };
    (cfg, sim)
}

fn push_random(state: &mut CoreState, n: usize, rng: &mut ChaCha8Rng) {
    let (o, a) = state.replay.dims();
    let mut obs = vec![0f32; o];
    let mut next = vec![0f32; o];
    let mut act = vec![0f32; a];
    for _ in 0..n {
        obs.iter_mut().for_each(|x| *x = rng.random());
        next.iter_mut().for_each(|x| *x = rng.random());
        act.iter_mut()
            .for_each(|x| *x = rng.random_range(-1.0..1.0));
        let r: f32 = rng.random();
        state.replay.push(&obs, &act, r, &next, r < 0.01, false);
    }
}

fn timed_write(
    writer: &mut Writer,
    core: &ControllerCore,
    state: &CoreState,
    plant_json: &str,
    seed: u64,
) -> anyhow::Result<Write> {
    let t = Instant::now();
    let durable = writer.durable().to_vec();
    let snap = Snapshot::take(
        LearnerState::capture(core.sac()),
        state,
        &durable,
        Some(plant_json.to_owned()),
        seed,
    );
    let snapshot_ms = t.elapsed().as_secs_f64() * 1e3;
    let t = Instant::now();
    let w = writer.write_now(&snap)?;
    Ok(Write {
        bytes: w.bytes,
        snapshot_ms,
        write_ms: t.elapsed().as_secs_f64() * 1e3,
    })
}

/// Runs the bench in `dir` (one sub-directory per size; the largest is kept for the real-time
/// run). `progress` is told each size as it starts.
pub fn run(
    dir: &Path,
    sizes: &[usize],
    reps: usize,
    real_time_s: u64,
    every: u64,
    seed: u64,
    mut progress: impl FnMut(&str),
) -> anyhow::Result<CheckpointBenchReport> {
    let (cfg, sim) = core_config(seed);
    let plant = SimPlant::new(sim.clone(), seed).context("building the simulated plant")?;
    let shape = PlantShape::of(&plant);
    let plant_json = checkpoint::plant_to_json(&plant)?;
    let core = ControllerCore::new(cfg.clone(), shape.clone());
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut rows = Vec::new();
    let mut largest = None;
    for &n in sizes {
        progress(&format!("{n} transitions"));
        let mut state = core.state().clone();
        push_random(&mut state, n, &mut rng);
        let sub = dir.join(format!("ring-{n}"));
        let mut writer = Writer::new(sub.clone(), Vec::new());
        let whole = timed_write(&mut writer, &core, &state, &plant_json, seed)?;
        let mut hourly = Vec::new();
        for _ in 0..reps {
            push_random(&mut state, HOUR, &mut rng);
            hourly.push(timed_write(&mut writer, &core, &state, &plant_json, seed)?);
        }
        rows.push(SizeRow {
            transitions: n,
            whole,
            hourly,
        });
        if largest.as_ref().is_none_or(|&(m, _)| n > m) {
            largest = Some((n, sub));
        }
    }
    drop(core);
    let real_time = match (real_time_s, largest) {
        (0, _) | (_, None) => None,
        (s, Some((n, sub))) => {
            progress(&format!("{s} periods in real time, {n} transitions"));
            let mut file = FileConfig::default();
            file.control.checkpoint_every_steps = every;
            let prefix = format!("astrea-bench-ckpt-{}", std::process::id());
            let steps_before = match checkpoint::load(&sub)? {
                checkpoint::Loaded::Found { ckpt, .. } => ckpt.core.step,
                _ => anyhow::bail!(
                    "the bench's own checkpoint in {} did not load",
                    sub.display()
                ),
            };
            let run_cfg = ControlConfig {
                names: ipc_types::ServiceNames::new(&prefix)?,
                mode: AlphaMode::Auto,
                speed: Speed::Factor(1.0),
                seed,
                checkpoint_dir: Some(sub),
                max_steps: Some(steps_before + s),
                timing: AlphaTiming {
                    latency: LatencyModel::Real,
                    window_s: None,
                },
                file,
                record: None,
            };
            let report = crate::control::run(&run_cfg, &PlantSpec::Sim(Box::new(sim)))?;
            Some(RealTime {
                transitions: n,
                periods: s,
                every,
                deviation: report.period,
                deadline_overruns: report.deadline_overruns,
            })
        }
    };
    Ok(CheckpointBenchReport {
        sizes: rows,
        real_time,
    })
}
