//! The loop itself. One iteration, in this order, so that the decision path stays short:
//!
//! 1. drain `<prefix>/alpha` (non-blocking), validate, queue for its mission time;
//!    at full speed with a known window, wait (bounded) for a decision that is due;
//! 2. apply queued decisions that are due (set α, freeze tuning);
//! 3. the hard thermal guard: peak ≥ limit → safe state, whatever the policy says;
//!    otherwise in an episode: observe → act (batch 1, no gradients) → apply; in cool-down:
//!    safe state;
//! 4. advance the plant one period (simulation) or sleep to the next deadline (hardware);
//! 5. read sensors, reward, episode bookkeeping, replay, summary at episode end;
//! 6. one SAC update (after the decision has been applied);
//! 7. telemetry and heartbeat; a checkpoint every N steps and on SIGTERM.

use std::collections::BTreeSet;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::Context;
use iceoryx2::port::update_connections::UpdateConnections;
use ipc_types::{
    AlphaTool, EpisodeSummary as WireSummary, MAX_CORES, MAX_SENSORS, ProcessRole, ProcessState,
    ServiceNames, Telemetry,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use tracing::{info, info_span, warn};

use super::config::{AlphaTiming, FileConfig, Speed};
use super::pending::{Pending, PendingQueue};
use super::record::{AlphaRow, FirstHours, Recorder, RunReport, TelemetryRow, episode_row};
use crate::alpha_intake::{AlphaIntake, cause_name};
use crate::checkpoint::{self, Checkpoint, CheckpointRef, CountersState, LearnerState, Loaded};
use crate::plant::episode::EpisodeEnd;
use crate::plant::{
    CoreSetting, EpisodeEvent, EpisodeSummary, EpisodeTracker, Plant, RunMetrics, SimConfig,
    SimPlant, SysfsConfig, SysfsPlant, cpu_utilisation, observation, observation_dim, peak_c,
};
use crate::sac::{AlphaMode, ReplayBuffer, Sac};

/// Which plant to drive.
#[derive(Debug, Clone)]
pub enum PlantSpec {
    /// The simulator with this configuration.
    Sim(Box<SimConfig>),
    /// A real Linux machine.
    Sysfs(SysfsConfig),
}

/// Everything the loop needs.
#[derive(Debug, Clone)]
pub struct ControlConfig {
    /// Service names.
    pub names: ServiceNames,
    /// α mode.
    pub mode: AlphaMode,
    /// Simulation speed (hardware always runs in real time).
    pub speed: Speed,
    /// Seed of libtorch, the replay sampler and the simulator.
    pub seed: u64,
    /// Where checkpoints go (None: no checkpoints).
    pub checkpoint_dir: Option<PathBuf>,
    /// Stop after this many control steps in total (None: until signalled).
    pub max_steps: Option<u64>,
    /// α timing.
    pub timing: AlphaTiming,
    /// The file part of the configuration.
    pub file: FileConfig,
    /// Where to record episodes, decisions and telemetry for an experiment (None: nowhere).
    pub record: Option<RecordConfig>,
}

/// `--record DIR`: see [`super::record`].
#[derive(Debug, Clone)]
pub struct RecordConfig {
    /// The directory.
    pub dir: PathBuf,
    /// Seconds of mission time between telemetry rows.
    pub telemetry_every_s: f64,
}

fn wire_summary(s: &EpisodeSummary, limit_c: f64, alpha: f64, reward_sum: f64) -> WireSummary {
    let mut w = WireSummary::empty(s.index);
    w.flags = match s.end {
        EpisodeEnd::Terminated => WireSummary::FLAG_TERMINATED,
        EpisodeEnd::Truncated => WireSummary::FLAG_TRUNCATED,
        EpisodeEnd::RunEnded => 0,
    };
    w.mission_time_start_s = s.start_time_s;
    w.mission_time_end_s = s.end_time_s;
    w.iterations = u32::try_from(s.iterations).unwrap_or(u32::MAX);
    w.near_limit_iterations = u32::try_from(s.near_limit_iterations).unwrap_or(u32::MAX);
    w.danger_zone_pct = s.danger_pct;
    w.avg_gradient_c_per_step = s.avg_gradient_c_per_step;
    w.peak_temp_c = s.peak_c;
    w.cpu_util_pct = 100.0 * s.mean_cpu_util;
    w.limit_c = limit_c;
    w.alpha = alpha;
    w.reward_sum = reward_sum;
    w
}

/// Builds the plant, from a checkpoint's snapshot when there is one.
fn make_plant(
    spec: &PlantSpec,
    seed: u64,
    resumed: Option<SimPlant>,
) -> anyhow::Result<Box<dyn Plant>> {
    Ok(match spec {
        PlantSpec::Sim(cfg) => match resumed {
            Some(p) => Box::new(p),
            None => Box::new(
                SimPlant::new((**cfg).clone(), seed).context("building the simulated plant")?,
            ),
        },
        PlantSpec::Sysfs(cfg) => {
            Box::new(SysfsPlant::open(cfg.clone()).context("opening the sysfs plant")?)
        }
    })
}

/// Runs the control loop until SIGTERM/SIGINT or `max_steps`.
pub fn run(cfg: &ControlConfig, spec: &PlantSpec) -> anyhow::Result<RunReport> {
    let started = Instant::now();
    let sac_cfg = &cfg.file.sac;
    sac_cfg.validate()?;
    tch::set_num_threads(sac_cfg.threads as i32);
    info!(config = ?sac_cfg, mode = ?cfg.mode, "SAC hyper-parameters");

    // Resume, or set aside a corrupt checkpoint and start fresh.
    let mut resumed: Option<Box<Checkpoint>> = None;
    if let Some(dir) = &cfg.checkpoint_dir {
        match checkpoint::load(dir)? {
            Loaded::None => info!(dir = %dir.display(), "no checkpoint: fresh start"),
            Loaded::Found(c) => resumed = Some(c),
            Loaded::SetAside { moved_to, error } => warn!(
                error = %error,
                moved_to = %moved_to.display(),
                "corrupt checkpoint set aside: fresh start"
            ),
        }
    }
    let resumed_plant = match (&resumed, spec) {
        (Some(c), PlantSpec::Sim(_)) => match &c.plant_json {
            Some(j) => Some(checkpoint::plant_from_json(
                j,
                &PathBuf::from("checkpoint"),
            )?),
            None => None,
        },
        _ => None,
    };
    let mut plant = make_plant(spec, cfg.seed, resumed_plant)?;
    let n_cores = plant.num_managed_cores();
    let n_sensors = plant.num_sensors();
    let table = plant.opp_table_khz().to_vec();
    let limit_c = plant.limit_c();
    let period_s = plant.control_period_s();
    let obs_dim = observation_dim(n_sensors, n_cores);
    let act_dim = n_cores;

    // Seed before building the networks: their initial weights come from libtorch's generator.
    tch::manual_seed(cfg.seed as i64);
    let mut sac = Sac::new(sac_cfg, obs_dim, act_dim, cfg.mode);
    let mut replay = ReplayBuffer::new(sac_cfg.buffer_size, obs_dim, act_dim);
    let episode_cfg = plant
        .as_sim()
        .map(|s| s.config().episode.clone())
        .unwrap_or_default();
    let mut tracker = EpisodeTracker::new(episode_cfg, limit_c);
    let mut counters = CountersState::default();
    let mut metrics = RunMetrics::new();
    let mut step: u64 = 0;
    let mut intake = AlphaIntake::new(sac_cfg.alpha_min, sac_cfg.alpha_max);
    if let Some(c) = resumed.take() {
        match c.learner.restore(&mut sac) {
            Ok(()) => {
                replay = c.replay;
                tracker = c.tracker;
                counters = c.counters;
                metrics = c.metrics;
                step = c.step;
                intake.resume(c.last_applied_window);
                info!(
                    step,
                    updates = sac.updates(),
                    alpha = sac.alpha(),
                    "resumed from checkpoint"
                );
            }
            Err(reason) => warn!(
                reason,
                "checkpoint does not fit this controller: fresh start"
            ),
        }
    }
    tch::manual_seed((cfg.seed ^ step.wrapping_mul(0x9e37_79b9)) as i64);
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed ^ 0x5eed ^ step);

    // iceoryx2 ports.
    let names = &cfg.names;
    let crate::ports::ControllerPorts {
        node,
        summary: summary_pub,
        telemetry: telemetry_pub,
        alpha: alpha_sub,
        heartbeats: heartbeat_sub,
        mut heartbeat,
    } = crate::ports::ControllerPorts::open(names)?;

    let speed_factor = match (spec, cfg.speed) {
        (PlantSpec::Sysfs(_), _) => 1.0,
        (_, Speed::Factor(x)) => x,
        (_, Speed::Max) => f64::INFINITY,
    };
    let wall_period =
        (speed_factor.is_finite()).then(|| Duration::from_secs_f64(period_s / speed_factor));
    let loop_cfg = &cfg.file.control;
    let supervised = cfg.mode == AlphaMode::Supervised;
    let mut pending = PendingQueue::default();
    let mut answered: BTreeSet<u64> = BTreeSet::new();
    let mut expected: BTreeSet<u64> = BTreeSet::new();
    let mut supervisor_seen: Option<Instant> = None;
    let mut settings = vec![CoreSetting::SAFE; n_cores];
    let mut obs = Vec::with_capacity(obs_dim);
    let mut next_obs = Vec::with_capacity(obs_dim);
    let mut temps = plant.read_sensors_c()?;
    let mut prev_peak = peak_c(&temps);
    let mut ep_reward = 0.0;
    let mut worst_period_ms = 0.0_f32;
    let mut next_deadline = Instant::now() + wall_period.unwrap_or_default();
    let mut stop_requested = false;
    let mut recorder = match &cfg.record {
        Some(r) => Some(Recorder::create(&r.dir, r.telemetry_every_s)?),
        None => None,
    };
    let mut rejected_rows: Vec<AlphaRow> = Vec::new();
    let span = info_span!("control", prefix = names.prefix(), mode = ?cfg.mode);
    let _enter = span.enter();
    info!(
        obs_dim, act_dim, n_cores, limit_c, period_s, speed = ?cfg.speed,
        latency = %cfg.timing.latency, window_s = ?cfg.timing.window_s, step,
        "controller started"
    );

    loop {
        if cfg.max_steps.is_some_and(|m| step >= m) {
            break;
        }
        let period_started = Instant::now();
        let now_s = plant.mission_time_s();

        // 1. α intake, never blocking in real time.
        let drain = |pending: &mut PendingQueue,
                     intake: &mut AlphaIntake,
                     answered: &mut BTreeSet<u64>,
                     counters: &mut CountersState,
                     rejected_rows: &mut Vec<AlphaRow>|
         -> anyhow::Result<()> {
            while let Some(sample) = alpha_sub
                .receive()
                .context("receiving from the α service")?
            {
                let d = *sample;
                answered.insert(d.window_id);
                if !supervised {
                    info!(window = d.window_id, "alpha ignored: auto mode");
                    continue;
                }
                match intake.offer(&d) {
                    Ok(accepted) => {
                        counters.alpha_accepted += 1;
                        let due_s = cfg.timing.latency.due_s(&d, speed_factor.min(1e9));
                        pending.push(Pending {
                            due_s,
                            accepted,
                            decision: d,
                        });
                    }
                    Err(err) => {
                        counters.alpha_rejected += 1;
                        rejected_rows.push(AlphaRow {
                            window: d.window_id,
                            asked_at_s: d.asked_at_s,
                            applied_at_s: None,
                            tool: d.tool().map_or_else(
                                || format!("code {}", d.tool),
                                |t| t.name().to_owned(),
                            ),
                            alpha: None,
                            latency_s: None,
                            inference_s: d.latency_s,
                            status: format!("rejected:{}", cause_name(&err)),
                        });
                        warn!(window = d.window_id, cause = cause_name(&err), error = %err, "alpha rejected");
                    }
                }
            }
            Ok(())
        };
        drain(
            &mut pending,
            &mut intake,
            &mut answered,
            &mut counters,
            &mut rejected_rows,
        )?;
        while let Some(hb) = heartbeat_sub.receive().context("receiving heartbeats")? {
            if hb.role() == Some(ProcessRole::Supervisor) {
                supervisor_seen = Some(Instant::now());
            }
        }
        // At full speed, wait (bounded) for the decisions of windows that have closed.
        if let (Some(window_s), true, false) =
            (cfg.timing.window_s, supervised, speed_factor.is_finite())
        {
            let due: Vec<u64> = expected
                .iter()
                .copied()
                .filter(|&k| (k + 1) as f64 * window_s <= now_s && !answered.contains(&k))
                .collect();
            for k in due {
                let wait_started = Instant::now();
                loop {
                    let alive = supervisor_seen
                        .is_some_and(|t| t.elapsed().as_secs_f64() < loop_cfg.supervisor_stale_s);
                    if answered.contains(&k) || !alive || stop_requested {
                        break;
                    }
                    if wait_started.elapsed().as_secs_f64() > loop_cfg.alpha_wait_max_s {
                        warn!(
                            window = k,
                            waited_s = loop_cfg.alpha_wait_max_s,
                            "no decision for this window: going on without it"
                        );
                        break;
                    }
                    let mut t = Telemetry::empty();
                    t.mission_time_s = now_s;
                    t.step = step;
                    let _ = telemetry_pub.send_copy(t);
                    let _ = heartbeat.beat(ProcessState::Running, now_s);
                    if node.wait(Duration::from_millis(2)).is_err() {
                        stop_requested = true;
                    }
                    drain(
                        &mut pending,
                        &mut intake,
                        &mut answered,
                        &mut counters,
                        &mut rejected_rows,
                    )?;
                    while let Some(hb) = heartbeat_sub.receive().context("receiving heartbeats")? {
                        if hb.role() == Some(ProcessRole::Supervisor) {
                            supervisor_seen = Some(Instant::now());
                        }
                    }
                }
                expected.remove(&k);
            }
        }
        if let Some(r) = recorder.as_mut() {
            for row in rejected_rows.drain(..) {
                r.alpha(&row)?;
            }
        }
        if stop_requested {
            break;
        }

        // 2. Apply the decisions that are due.
        for p in pending.take_due(now_s) {
            match (p.accepted.tool, p.accepted.alpha) {
                (AlphaTool::Reset, _) => sac.set_alpha(sac_cfg.reset_alpha),
                (_, Some(a)) => sac.set_alpha(a),
                (_, None) => {}
            }
            if let Some(r) = recorder.as_mut() {
                r.alpha(&AlphaRow {
                    window: p.accepted.window,
                    asked_at_s: p.decision.asked_at_s,
                    applied_at_s: Some(now_s),
                    tool: p.accepted.tool.name().to_owned(),
                    alpha: Some(sac.alpha()),
                    latency_s: Some(now_s - p.decision.asked_at_s),
                    inference_s: p.decision.latency_s,
                    status: "applied".to_owned(),
                })?;
            }
            info!(
                window = p.accepted.window,
                tool = p.accepted.tool.name(),
                alpha = sac.alpha(),
                asked_at_s = p.decision.asked_at_s,
                applied_at_s = now_s,
                latency_s = p.decision.latency_s,
                "alpha applied"
            );
        }

        // 3. Guard, or act, or cool down.
        let peak = peak_c(&temps);
        let mut acted: Option<Vec<f32>> = None;
        if peak >= limit_c {
            plant.enter_safe_state()?;
            counters.guard_trips += 1;
        } else if tracker.try_start(peak, now_s) {
            if tracker.steps_in_episode() == 0 {
                ep_reward = 0.0;
            }
            observation(
                &temps,
                plant.settings(),
                table.len(),
                limit_c,
                peak - prev_peak,
                &mut obs,
            );
            let action: Vec<f32> = if replay.len() < sac_cfg.learning_starts && sac.updates() == 0 {
                (0..act_dim)
                    .map(|_| rng.random_range(-1.0f32..=1.0))
                    .collect()
            } else {
                sac.act(&obs, false)
            };
            cfg.file
                .action
                .to_settings(&action, table.len(), &mut settings);
            plant.apply(&settings)?;
            acted = Some(action);
        } else {
            plant.enter_safe_state()?;
        }
        let util = cpu_utilisation(plant.settings(), &table);

        // 4. Advance.
        plant.step()?;
        if let Some(p) = wall_period {
            let now = Instant::now();
            if now > next_deadline {
                counters.deadline_overruns += 1;
                next_deadline = now + p;
                // No time left to sleep, but a stop request must still be seen: iceoryx2
                // reports SIGTERM/SIGINT only through `wait`.
                if node.wait(Duration::ZERO).is_err() {
                    stop_requested = true;
                }
            } else {
                if node.wait(next_deadline - now).is_err() {
                    stop_requested = true;
                }
                next_deadline += p;
            }
        } else if node.wait(Duration::ZERO).is_err() {
            stop_requested = true;
        }

        // 5. Observe the outcome.
        prev_peak = peak;
        temps = plant.read_sensors_c()?;
        let t_s = plant.mission_time_s();
        let new_peak = peak_c(&temps);
        metrics.record_step(t_s, util, new_peak);
        step += 1;
        let mut reward = 0.0;
        if let Some(action) = acted {
            reward = cfg.file.reward.reward(new_peak, limit_c, util);
            ep_reward += reward;
            let event = tracker.record_step(new_peak, util, t_s);
            let (terminated, truncated) = match &event {
                EpisodeEvent::Ended(s) => (
                    s.end == EpisodeEnd::Terminated,
                    s.end == EpisodeEnd::Truncated,
                ),
                EpisodeEvent::Continuing => (false, false),
            };
            observation(
                &temps,
                plant.settings(),
                table.len(),
                limit_c,
                new_peak - peak,
                &mut next_obs,
            );
            replay.push(
                &obs,
                &action,
                reward as f32,
                &next_obs,
                terminated,
                truncated,
            );
            if let EpisodeEvent::Ended(s) = event {
                metrics.record_episode(&s);
                if s.violated {
                    counters.violations += 1;
                }
                if let Some(r) = recorder.as_mut() {
                    r.episode(&episode_row(&s, sac.alpha(), ep_reward))?;
                }
                let w = wire_summary(&s, limit_c, sac.alpha(), ep_reward);
                summary_pub
                    .send_copy(w)
                    .context("publishing an episode summary")?;
                counters.summaries_published += 1;
                if let Some(window_s) = cfg.timing.window_s {
                    expected.insert((s.end_time_s / window_s).floor() as u64);
                }
                info!(
                    episode = s.index,
                    steps = s.iterations,
                    violated = s.violated,
                    start_time_s = s.start_time_s,
                    end_time_s = s.end_time_s,
                    peak_c = s.peak_c,
                    cpu_util_pct = 100.0 * s.mean_cpu_util,
                    alpha = sac.alpha(),
                    "episode ended"
                );
            }
        }

        // 6. Learn, after the decision has been applied.
        if replay.len() >= sac_cfg.learning_starts.max(1) && step % sac_cfg.train_freq as u64 == 0 {
            for _ in 0..sac_cfg.gradient_steps {
                let batch = replay.sample(sac_cfg.batch_size, &mut rng);
                sac.update(&batch);
            }
        }

        // 7. Telemetry, heartbeat, checkpoint.
        let period_ms = period_started.elapsed().as_secs_f32() * 1e3;
        worst_period_ms = worst_period_ms.max(period_ms);
        let mut t = Telemetry::empty();
        t.n_sensors = n_sensors.min(MAX_SENSORS) as u32;
        t.n_cores = n_cores.min(MAX_CORES) as u32;
        t.flags = (u32::from(!tracker.is_running()) * Telemetry::FLAG_COOLDOWN)
            | (u32::from(new_peak >= limit_c) * Telemetry::FLAG_GUARD)
            | (u32::from(supervised) * Telemetry::FLAG_SUPERVISED);
        t.step = step;
        t.episode = tracker.episode_index();
        t.episode_step = u32::try_from(tracker.steps_in_episode()).unwrap_or(u32::MAX);
        t.mission_time_s = t_s;
        t.alpha = sac.alpha();
        t.reward = reward;
        for (slot, v) in t.sensor_temp_c.iter_mut().zip(&temps) {
            *slot = *v as f32;
        }
        for (i, s) in plant.settings().iter().take(MAX_CORES).enumerate() {
            t.core_online[i] = u8::from(s.online);
            t.core_freq_khz[i] = if s.online { table[s.opp_index] } else { 0 };
        }
        t.counters = ipc_types::telemetry::Counters {
            deadline_overruns: counters.deadline_overruns,
            alpha_accepted: counters.alpha_accepted,
            alpha_rejected: counters.alpha_rejected,
            violations: counters.violations,
            guard_trips: counters.guard_trips,
            summaries_published: counters.summaries_published,
        };
        t.period_ms = period_ms;
        t.worst_period_ms = worst_period_ms;
        t.cpu_util_pct = 100.0 * util;
        if let Err(e) = telemetry_pub.send_copy(t) {
            warn!(error = ?e, "telemetry not sent");
        }
        if let Some(r) = recorder.as_mut()
            && r.telemetry_due(t_s)
        {
            let online: Vec<u32> = plant
                .settings()
                .iter()
                .filter(|s| s.online)
                .map(|s| table[s.opp_index])
                .collect();
            let sim = plant.as_sim();
            r.telemetry(&TelemetryRow {
                time_s: t_s,
                peak_c: new_peak,
                mean_c: temps.iter().sum::<f64>() / temps.len().max(1) as f64,
                env_c: sim.map(SimPlant::environment_temp_c),
                sun: sim.and_then(|p| p.config().environment.sun_weight(t_s)),
                cpu_util_pct: 100.0 * util,
                alpha: sac.alpha(),
                online_cores: online.len(),
                mean_freq_mhz: if online.is_empty() {
                    0.0
                } else {
                    online.iter().map(|&f| f64::from(f)).sum::<f64>() / online.len() as f64 / 1e3
                },
                episodes: metrics.full.episodes,
                violations: counters.violations,
            })?;
        }
        let _ = heartbeat.beat(ProcessState::Running, t_s);
        // Deliver the summary history to a (re)started supervisor now, not only at the next
        // episode's end (iceoryx2 sends history on the next send or update_connections).
        if let Err(e) = summary_pub.update_connections() {
            warn!(error = ?e, "summary publisher could not update its connections");
        }
        if let Some(dir) = &cfg.checkpoint_dir
            && loop_cfg.checkpoint_every_steps > 0
            && step % loop_cfg.checkpoint_every_steps == 0
        {
            save(
                dir,
                &sac,
                &replay,
                &tracker,
                &metrics,
                plant.as_sim(),
                step,
                counters,
                &intake,
                cfg.seed,
            )?;
        }
        if stop_requested {
            break;
        }
    }

    let _ = heartbeat.beat(ProcessState::Stopping, plant.mission_time_s());
    if let Some(dir) = &cfg.checkpoint_dir {
        save(
            dir,
            &sac,
            &replay,
            &tracker,
            &metrics,
            plant.as_sim(),
            step,
            counters,
            &intake,
            cfg.seed,
        )?;
    }
    // On hardware, leave the cores in the safe state.
    if plant.as_sim().is_none() {
        plant.enter_safe_state()?;
    }
    let mut final_metrics = metrics.clone();
    let mut final_tracker = tracker.clone();
    if let Some(s) = final_tracker.finish_run() {
        final_metrics.record_episode(&s);
        if let Some(r) = recorder.as_mut() {
            r.episode(&episode_row(&s, sac.alpha(), ep_reward))?;
        }
    }
    let report = RunReport {
        steps: step,
        mission_time_s: plant.mission_time_s(),
        violations: final_metrics.full.violations,
        episodes: final_metrics.full.episodes,
        episode_steps_mean: final_metrics.full.episode_steps_mean(),
        cpu_util_pct: final_metrics.full.cpu_util_pct(),
        first_4h: FirstHours {
            violations: final_metrics.first_4h.violations,
            episode_steps_mean: final_metrics.first_4h.episode_steps_mean(),
            cpu_util_pct: final_metrics.first_4h.cpu_util_pct(),
        },
        alpha_accepted: counters.alpha_accepted,
        alpha_rejected: counters.alpha_rejected,
        deadline_overruns: counters.deadline_overruns,
        final_alpha: sac.alpha(),
        wall_s: started.elapsed().as_secs_f64(),
        completed: cfg.max_steps.is_some_and(|m| step >= m),
    };
    info!(
        steps = report.steps,
        violations = report.violations,
        episodes = report.episodes,
        episode_steps_mean = report.episode_steps_mean,
        cpu_util_pct = report.cpu_util_pct,
        wall_s = report.wall_s,
        "controller stopped"
    );
    if let Some(r) = recorder {
        let path = r.finish(&report)?;
        info!(path = %path.display(), completed = report.completed, "run recorded");
    }
    Ok(report)
}

#[allow(clippy::too_many_arguments)]
fn save(
    dir: &std::path::Path,
    sac: &Sac,
    replay: &ReplayBuffer,
    tracker: &EpisodeTracker,
    metrics: &RunMetrics,
    plant: Option<&SimPlant>,
    step: u64,
    counters: CountersState,
    intake: &AlphaIntake,
    seed: u64,
) -> anyhow::Result<()> {
    let ckpt = CheckpointRef {
        learner: LearnerState::capture(sac),
        replay,
        tracker,
        metrics,
        plant_json: plant.map(checkpoint::plant_to_json).transpose()?,
        step,
        counters,
        last_applied_window: intake.last_applied_window(),
        seed,
    };
    let path = checkpoint::save(dir, &ckpt)?;
    info!(path = %path.display(), step, "checkpoint written");
    Ok(())
}
