//! The I/O shell around [`ControllerCore`]: ports, the plant, wall time, signals, files. One
//! iteration, in this order, so that the decision path stays short:
//!
//! 1. drain `<prefix>/alpha` (non-blocking) into the core; at full speed with a known window,
//!    wait (bounded) for a decision the core expects;
//! 2. [`ControllerCore::begin_period`]: due decisions applied, then the hard thermal guard, or
//!    the policy's action, or the cool-down; the shell applies the answer to the plant;
//! 3. advance the plant one period, then wait for its end (`pacing.rs`: to the next
//!    deadline when paced, not at all at full speed);
//! 4. read the sensors; [`ControllerCore::end_period`]: reward, episode, replay, summary, then
//!    one SAC update (after the decision has been applied);
//! 5. telemetry and heartbeat; a checkpoint every N steps (snapshot here, written on the
//!    checkpoint thread while the loop goes on) and on SIGTERM (written before exiting).

use std::ops::ControlFlow;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::Context;
use iceoryx2::port::update_connections::UpdateConnections;
use ipc_types::termination::Termination;
use ipc_types::{ProcessRole, ProcessState, ServiceNames};
use tracing::{info, info_span, warn};

use super::RunReport;
use super::config::{AlphaTiming, FileConfig, Speed};
use super::machine::{Actuation, ControllerCore, Offer, PeriodEnd, PeriodStart};
use super::pacing::{self, Pacer};
use super::record::Recorder;
use super::start::start;
use crate::checkpoint::{self, LearnerState, SegmentRef, Snapshot, Writer, Written};
use crate::plant::{Plant, SimConfig, SimPlant, SysfsConfig};
use crate::ports::ControllerPorts;
use crate::sac::AlphaMode;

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
#[expect(missing_docs)]
pub struct RecordConfig {
    pub dir: PathBuf,
    /// Seconds of mission time between telemetry rows.
    pub telemetry_every_s: f64,
}

/// The loop's I/O: ports, plant, recorder, and where it stands in wall time.
struct Shell<'a> {
    cfg: &'a ControlConfig,
    ports: ControllerPorts,
    plant: Box<dyn Plant>,
    /// The last reading of the sensors.
    temps: Vec<f64>,
    /// Wall-clock pacing and how late the periods started.
    pacer: Pacer,
    recorder: Option<Recorder>,
    supervisor_seen: Option<Instant>,
    /// α decisions of another schema version dropped so far (counted into the core).
    alpha_wrong_schema: u64,
    /// SIGTERM/SIGINT, kept whatever signal comes after (see `ipc_types::termination`).
    stop: Termination,
    /// Writes checkpoints off this thread (None: no checkpoint directory).
    writer: Option<Writer>,
    /// A checkpoint is due but the last one is still being written.
    checkpoint_due: bool,
}

impl Shell<'_> {
    /// Drains `<prefix>/alpha` into the core; rejections go to the record at once.
    fn drain_alpha(&mut self, core: &mut ControllerCore, now_s: f64) -> anyhow::Result<()> {
        while let Some(d) = self.ports.alpha.receive()? {
            if let Offer::Rejected(row) = core.offer(&d, now_s)
                && let Some(r) = self.recorder.as_mut()
            {
                r.alpha(&row)?;
            }
        }
        let dropped = self.ports.alpha.wrong_schema();
        core.reject_wrong_schema(dropped - self.alpha_wrong_schema);
        self.alpha_wrong_schema = dropped;
        while let Some(hb) = self.ports.heartbeats.receive()? {
            if hb.role() == Some(ProcessRole::Supervisor) {
                self.supervisor_seen = Some(Instant::now());
            }
        }
        Ok(())
    }

    /// At full speed, waits (bounded, and only while the supervisor beats) for the decisions
    /// the core expects, publishing the last telemetry with live counters meanwhile.
    fn await_decisions(&mut self, core: &mut ControllerCore, now_s: f64) -> anyhow::Result<()> {
        let loop_cfg = &self.cfg.file.control;
        for k in core.windows_to_await(now_s) {
            let wait_started = Instant::now();
            loop {
                let alive = self
                    .supervisor_seen
                    .is_some_and(|t| t.elapsed().as_secs_f64() < loop_cfg.supervisor_stale_s);
                if core.is_answered(k) || !alive || self.stop.requested() {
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
                let _ = self.ports.telemetry.send_copy(core.waiting_telemetry());
                let _ = self.ports.heartbeat.beat(ProcessState::Running, now_s);
                self.stop.wait(&self.ports.node, Duration::from_millis(2));
                self.drain_alpha(core, now_s)?;
            }
            core.stop_awaiting(k);
        }
        Ok(())
    }

    /// What a checkpoint of the core (and, in simulation, the plant) needs, copied.
    fn snapshot(&self, core: &ControllerCore, durable: &[SegmentRef]) -> anyhow::Result<Snapshot> {
        let plant_json = self
            .plant
            .as_sim()
            .map(checkpoint::plant_to_json)
            .transpose()?;
        Ok(Snapshot::take(
            LearnerState::capture(core.sac()),
            core.state(),
            durable,
            plant_json,
            self.cfg.seed,
        ))
    }

    /// Reports a finished checkpoint write and, when one is due and none is running, starts
    /// the next from a snapshot taken now. Never waits for the disk.
    fn checkpoint(&mut self, core: &ControllerCore, due: bool) -> anyhow::Result<()> {
        self.checkpoint_due |= due;
        let Some(writer) = self.writer.as_mut() else {
            return Ok(());
        };
        if let Some(w) = writer.poll()? {
            log_written(&w);
        }
        if !self.checkpoint_due || writer.busy() {
            return Ok(());
        }
        let durable = writer.durable().to_vec();
        let snap = self.snapshot(core, &durable)?;
        if let Some(writer) = self.writer.as_mut() {
            writer.start(snap)?;
        }
        self.checkpoint_due = false;
        Ok(())
    }

    /// Waits for the write in flight, then writes the last checkpoint on this thread.
    fn final_checkpoint(&mut self, core: &ControllerCore) -> anyhow::Result<()> {
        let Some(writer) = self.writer.as_mut() else {
            return Ok(());
        };
        if let Some(w) = writer.finish()? {
            log_written(&w);
        }
        let durable = writer.durable().to_vec();
        let snap = self.snapshot(core, &durable)?;
        if let Some(writer) = self.writer.as_mut() {
            log_written(&writer.write_now(&snap)?);
        }
        Ok(())
    }
}

fn log_written(w: &Written) {
    info!(
        path = %w.path.display(),
        step = w.step,
        bytes = w.bytes,
        segments = w.segments.len(),
        "checkpoint written"
    );
}

/// Runs the control loop until SIGTERM/SIGINT or `max_steps`: set up, one period after
/// another, shut down.
pub fn run(cfg: &ControlConfig, spec: &PlantSpec) -> anyhow::Result<RunReport> {
    let started = Instant::now();
    let (mut shell, mut core) = Shell::open(cfg, spec)?;
    let span = info_span!("control", prefix = cfg.names.prefix(), mode = ?cfg.mode);
    let _enter = span.enter();
    log_started(cfg, &core);
    if shell.all_steps_done(&core) {
        // --hours counts mission time from step 0, so a resumed run can be done already.
        warn!(
            step = core.step(),
            max_steps = cfg.max_steps,
            "resumed at or past the run's last step: no step to make (--hours is the whole \
             mission's length, counted from step 0); give a longer --hours to go on"
        );
    }
    while !shell.all_steps_done(&core) {
        if shell.period(&mut core)?.is_break() {
            break;
        }
    }
    shell.shut_down(core, started)
}

fn log_started(cfg: &ControlConfig, core: &ControllerCore) {
    let shape = core.shape();
    info!(
        obs_dim = core.state().replay.dims().0,
        act_dim = shape.n_cores,
        n_cores = shape.n_cores,
        limit_c = shape.limit_c,
        period_s = shape.period_s,
        speed = ?cfg.speed,
        latency = %cfg.timing.latency, window_s = ?cfg.timing.window_s, step = core.step(),
        "controller started"
    );
}

fn log_stopped(report: &RunReport) {
    let dev = report.period;
    info!(
        steps = report.steps,
        violations = report.violations,
        episodes = report.episodes,
        episode_steps_mean = report.episode_steps_mean,
        cpu_util_pct = report.cpu_util_pct,
        alpha_accepted = report.alpha_accepted,
        deadline_overruns = report.deadline_overruns,
        period_deviation_p50_ms = dev.map(|d| d.p50_ms),
        period_deviation_p99_ms = dev.map(|d| d.p99_ms),
        period_deviation_max_ms = dev.map(|d| d.max_ms),
        wall_s = report.wall_s,
        "controller stopped"
    );
}

/// The period's outcome as the core takes it.
fn period_end<'p>(plant: &'p dyn Plant, temps_c: &'p [f64], time_s: f64) -> PeriodEnd<'p> {
    PeriodEnd {
        time_s,
        temps_c,
        settings: plant.settings(),
    }
}

impl<'a> Shell<'a> {
    /// Sets up: the learner's threads, the ports (first, so that the launcher hears
    /// `starting` while the learner is built and a checkpoint is read; mission time is not
    /// known yet: 0), the plant and the core, the recorder, the first reading, the pacer.
    fn open(cfg: &'a ControlConfig, spec: &PlantSpec) -> anyhow::Result<(Self, ControllerCore)> {
        cfg.file.sac.validate()?;
        tch::set_num_threads(cfg.file.sac.threads as i32);
        info!(config = ?cfg.file.sac, mode = ?cfg.mode, "SAC hyper-parameters");
        let mut ports = ControllerPorts::open(&cfg.names)?;
        let stop = Termination::register(&ports.node).context("installing the SIGTERM handler")?;
        let _ = ports.heartbeat.beat(ProcessState::Starting, 0.0);
        let factor = pacing::speed_factor(matches!(spec, PlantSpec::Sysfs(_)), cfg.speed);
        let (plant, core, durable) = start(cfg, spec, factor)?;
        let recorder = match &cfg.record {
            Some(r) => Some(Recorder::create(&r.dir, r.telemetry_every_s)?),
            None => None,
        };
        let writer = cfg
            .checkpoint_dir
            .clone()
            .map(|dir| Writer::new(dir, durable));
        let temps = plant.read_sensors_c()?;
        let pacer = Pacer::new(factor, core.shape().period_s, Instant::now())
            .waking_early(cfg.file.control.wake_early(factor));
        let shell = Shell {
            cfg,
            ports,
            plant,
            temps,
            pacer,
            recorder,
            supervisor_seen: None,
            alpha_wrong_schema: 0,
            stop,
            writer,
            checkpoint_due: false,
        };
        Ok((shell, core))
    }

    /// Whether the run has done the steps it was asked for.
    fn all_steps_done(&self, core: &ControllerCore) -> bool {
        self.cfg.max_steps.is_some_and(|m| core.step() >= m)
    }

    /// One control period, steps 1 to 5 of the module documentation; `Break` when a stop was
    /// requested.
    fn period(&mut self, core: &mut ControllerCore) -> anyhow::Result<ControlFlow<()>> {
        let period_started = Instant::now();
        let now_s = self.plant.mission_time_s();
        // 1. α intake, never blocking in real time.
        self.drain_alpha(core, now_s)?;
        self.await_decisions(core, now_s)?;
        if self.stop.requested() {
            return Ok(ControlFlow::Break(()));
        }
        // 2. Due decisions, then guard, act or cool down.
        self.actuate(core, now_s)?;
        // 3. Advance.
        self.advance(core)?;
        // 4. The outcome, then learning.
        let t_s = self.conclude(core)?;
        // 5. Telemetry, heartbeat, checkpoint.
        self.publish(core, t_s, period_started)?;
        Ok(if self.stop.requested() {
            ControlFlow::Break(())
        } else {
            ControlFlow::Continue(())
        })
    }

    /// Step 2: the core's answer for the period (decisions applied are recorded), applied to
    /// the plant.
    fn actuate(&mut self, core: &mut ControllerCore, now_s: f64) -> anyhow::Result<()> {
        let begin = core.begin_period(&PeriodStart {
            now_s,
            temps_c: &self.temps,
            settings: self.plant.settings(),
        });
        if let Some(r) = self.recorder.as_mut() {
            for row in &begin.applied {
                r.alpha(row)?;
            }
        }
        match &begin.actuation {
            Actuation::Safe => self.plant.enter_safe_state()?,
            Actuation::Apply(settings) => self.plant.apply(settings)?,
        }
        Ok(())
    }

    /// Step 3: the plant advances one period, then the pacer waits for its end (an overrun is
    /// counted into the core).
    fn advance(&mut self, core: &mut ControllerCore) -> anyhow::Result<()> {
        self.plant.step()?;
        if self.pacer.wait(&self.stop, &self.ports.node) {
            core.count_deadline_overrun();
        }
        Ok(())
    }

    /// Step 4: reads the sensors and hands the outcome to the core (reward, episode, replay,
    /// learning); an episode that ended is recorded and published. Returns the mission time.
    fn conclude(&mut self, core: &mut ControllerCore) -> anyhow::Result<f64> {
        self.temps = self.plant.read_sensors_c()?;
        let t_s = self.plant.mission_time_s();
        let end = period_end(self.plant.as_ref(), &self.temps, t_s);
        if let Some(ended) = core.end_period(&end) {
            if let Some(r) = self.recorder.as_mut() {
                r.episode(&ended.row)?;
            }
            self.ports
                .summary
                .send_copy(ended.wire)
                .context("publishing an episode summary")?;
        }
        Ok(t_s)
    }

    /// Step 5: telemetry (published, and recorded when due), heartbeat, the summary history
    /// for a (re)started supervisor, and a checkpoint every N steps.
    fn publish(
        &mut self,
        core: &mut ControllerCore,
        t_s: f64,
        period_started: Instant,
    ) -> anyhow::Result<()> {
        let end = period_end(self.plant.as_ref(), &self.temps, t_s);
        let period_ms = period_started.elapsed().as_secs_f32() * 1e3;
        let t = core.telemetry(&end, period_ms);
        if let Err(e) = self.ports.telemetry.send_copy(t) {
            warn!(error = ?e, "telemetry not sent");
        }
        if let Some(r) = self.recorder.as_mut()
            && r.telemetry_due(t_s)
        {
            let sim = self.plant.as_sim();
            r.telemetry(&core.telemetry_row(
                &end,
                sim.map(SimPlant::environment_temp_c),
                sim.and_then(|p| p.config().environment.sun_weight(t_s)),
            ))?;
        }
        let _ = self.ports.heartbeat.beat(ProcessState::Running, t_s);
        // Deliver the summary history to a (re)started supervisor now, not only at the next
        // episode's end (iceoryx2 sends history on the next send or update_connections).
        if let Err(e) = self.ports.summary.update_connections() {
            warn!(error = ?e, "summary publisher could not update its connections");
        }
        let every = self.cfg.file.control.checkpoint_every_steps;
        self.checkpoint(core, every > 0 && core.step() % every == 0)
    }

    /// Shuts down: `stopping`, the last checkpoint, the safe state on hardware, the report
    /// (logged, and recorded with the episode still open).
    fn shut_down(mut self, core: ControllerCore, started: Instant) -> anyhow::Result<RunReport> {
        let mission_time_s = self.plant.mission_time_s();
        let _ = self
            .ports
            .heartbeat
            .beat(ProcessState::Stopping, mission_time_s);
        self.final_checkpoint(&core)?;
        // On hardware, leave the cores in the safe state.
        if self.plant.as_sim().is_none() {
            self.plant.enter_safe_state()?;
        }
        let completed = self.all_steps_done(&core);
        let (mut report, open_episode) =
            core.finish(mission_time_s, started.elapsed().as_secs_f64(), completed);
        report.period = self.pacer.deviations().summary();
        log_stopped(&report);
        if let Some(mut r) = self.recorder.take() {
            if let Some(row) = &open_episode {
                r.episode(row)?;
            }
            let path = r.finish_on(&report, Some(&crate::sac::kernels::machine()))?;
            info!(path = %path.display(), completed = report.completed, "run recorded");
        }
        Ok(report)
    }
}
