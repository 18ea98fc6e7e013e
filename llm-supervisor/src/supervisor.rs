//! The supervisor loop: follow the controller's mission time (`<prefix>/telemetry` and its
//! heartbeats), drain `<prefix>/episode-summary` into windows, hand each closed window to the
//! inference worker, and publish one [`LeverDecision`] per decided window on `<prefix>/alpha`.
//!
//! Which windows are decided is [`crate::schedule`]'s business (restart recovery, empty windows,
//! no pile-up). The loop never waits on the model: the backend runs on the worker thread, and
//! while it is busy the loop keeps draining, closing windows and beating `Busy`. An answer that
//! outlasted its window is published marked [`LeverDecision::FLAG_LATE`]. A backend failure is
//! logged and the next window starts normally. SIGTERM or SIGINT ends the loop.
//!
//! Before the loop, while the worker loads the backend (a model and its cached prompt prefix
//! take seconds), the main thread already beats, with state `Starting`; a signal then stops the
//! process without waiting for the load.

use std::ops::ControlFlow;
use std::time::{Duration, Instant};

use anyhow::Context;
use ipc_types::termination::Termination;
use ipc_types::{LeverDecision, ProcessRole, ProcessState, ServiceNames};
use tracing::{info, warn};

use crate::ports::{StartupPorts, SupervisorPorts};
use crate::schedule::{Closed, Schedule, is_late};
use crate::window::Offer;
use crate::worker::{DecisionWorker, Finished};

/// Settings of the supervisor loop.
#[derive(Debug, Clone)]
pub struct SupervisorConfig {
    /// Service names.
    pub names: ServiceNames,
    /// Window length in mission time, s.
    pub window_s: f64,
    /// After a restart, windows that closed at most this long before start-up are still
    /// decided, s of mission time (the CLI's default: half a window).
    pub recover_within_s: f64,
    /// Loop period.
    pub period: Duration,
    /// Stop after publishing this many decisions (None: until signalled).
    pub exit_after_decisions: Option<u64>,
    /// At start-up, how long to wait for the controller's clock before taking summaries
    /// (default 100 ms; it arrives within one controller period when the controller runs).
    pub startup_wait: Duration,
}

/// Counts of what the loop did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SupervisorReport {
    /// Decisions published.
    pub decisions: u64,
    /// Of which marked late.
    pub late: u64,
    /// Empty windows (no backend call).
    pub empty_windows: u64,
    /// Backend failures.
    pub failures: u64,
    /// Summaries received and accepted into a window.
    pub summaries: u64,
    /// Windows already decided (not decided again).
    pub past_windows: u64,
    /// Windows that closed longer than `recover_within_s` before start-up (not decided).
    pub lost_windows: u64,
    /// Windows skipped because a newer one closed while the model was busy.
    pub skipped_busy: u64,
    /// Summaries dropped for their schema version.
    pub wrong_schema: u64,
}

/// Runs the loop until a termination signal or `exit_after_decisions`. `backend` names the
/// backend in the logs; `worker` holds it, ready.
pub fn run(
    cfg: &SupervisorConfig,
    backend: &str,
    mut worker: DecisionWorker,
) -> anyhow::Result<SupervisorReport> {
    let mut startup = StartupPorts::open(&cfg.names)?;
    // Before the model loads: a SIGTERM during the load must not be lost to a later SIGCONT.
    let stop = Termination::register(&startup.node).context("installing the SIGTERM handler")?;
    if !wait_for_backend(&mut startup, &stop, &mut worker, backend, cfg.period)? {
        let _ = startup.heartbeat.beat(ProcessState::Stopping, 0.0);
        info!(backend, "supervisor stopped while its backend was loading");
        return Ok(SupervisorReport::default());
    }
    // The ports are opened once the backend is ready (see crate::ports).
    let ports = startup.open_rest(&cfg.names)?;
    info!(
        prefix = cfg.names.prefix(),
        backend,
        window_s = cfg.window_s,
        "supervisor started"
    );
    let mut supervisor = Supervisor::new(cfg, ports, worker);
    while stop.wait(&supervisor.ports.node, cfg.period) {
        if supervisor.step()?.is_break() {
            break;
        }
    }
    Ok(supervisor.shut_down())
}

/// The loop's state between two periods.
struct Supervisor<'c> {
    cfg: &'c SupervisorConfig,
    ports: SupervisorPorts,
    worker: DecisionWorker,
    sched: Schedule,
    report: SupervisorReport,
    started: Instant,
    /// Mission time at which the job in flight was asked.
    asked_at_s: f64,
}

impl<'c> Supervisor<'c> {
    fn new(cfg: &'c SupervisorConfig, ports: SupervisorPorts, worker: DecisionWorker) -> Self {
        Self {
            cfg,
            ports,
            worker,
            sched: Schedule::new(cfg.window_s).with_freshness(cfg.recover_within_s),
            report: SupervisorReport::default(),
            started: Instant::now(),
            asked_at_s: 0.0,
        }
    }

    /// One period: beat, follow the clocks, take the summaries, publish a finished answer and
    /// ask the next window. Breaks once `exit_after_decisions` decisions are published.
    fn step(&mut self) -> anyhow::Result<ControlFlow<()>> {
        self.beat();
        // Clocks first, so that a summary published before a clock sample is always seen
        // before that sample closes its window.
        self.follow_clocks()?;
        if !self.settled() {
            return Ok(ControlFlow::Continue(()));
        }
        self.take_summaries()?;
        log_closed(&self.sched.tick());
        if self.publish_finished()?.is_break() {
            return Ok(ControlFlow::Break(()));
        }
        self.ask_next()?;
        Ok(ControlFlow::Continue(()))
    }

    /// Beats `Busy` while the model answers, `Running` otherwise.
    fn beat(&mut self) {
        let state = if self.worker.busy() {
            ProcessState::Busy
        } else {
            ProcessState::Running
        };
        let _ = self.ports.heartbeat.beat(state, self.sched.now_s());
    }

    /// Drains the controller's mission time (telemetry, its heartbeats) and the decisions
    /// already on `<prefix>/alpha`.
    fn follow_clocks(&mut self) -> anyhow::Result<()> {
        let ports = &mut self.ports;
        while let Some(t) = ports.telemetry.receive()? {
            self.sched.observe_time(t.mission_time_s);
        }
        while let Some(hb) = ports.heartbeats.receive()? {
            if hb.role() == Some(ProcessRole::Controller) {
                self.sched.observe_time(hb.mission_time_s);
            }
        }
        while let Some(d) = ports.decided.receive()? {
            self.sched.observe_decision(d.window_id);
        }
        Ok(())
    }

    /// Whether the start-up is settled; settles it once the controller's clock is known or
    /// `startup_wait` has passed.
    fn settled(&mut self) -> bool {
        if self.sched.settled() {
            return true;
        }
        if self.sched.start_s().is_none() && self.started.elapsed() < self.cfg.startup_wait {
            return false;
        }
        self.sched.settle();
        info!(
            start_mission_time_s = self.sched.start_s(),
            "start-up: windows that ended before this are not decided"
        );
        true
    }

    /// Drains `<prefix>/episode-summary` into the windows, logging what is dropped and what
    /// closes.
    fn take_summaries(&mut self) -> anyhow::Result<()> {
        let summaries = &mut self.ports.summaries;
        let dropped_before = summaries.wrong_schema();
        while let Some(summary) = summaries.receive()? {
            let (offer, closed) = self.sched.offer(summary);
            match offer {
                Offer::Added | Offer::Closed(_) => self.report.summaries += 1,
                Offer::Duplicate => {}
                Offer::Late => warn!(
                    seq = summary.seq,
                    "summary for an already closed window, dropped"
                ),
                Offer::WrongSchema(e) => warn!(
                    seq = summary.seq,
                    error = %e,
                    dropped = self.sched.collector().wrong_schema,
                    "summary dropped"
                ),
            }
            log_closed(&closed);
        }
        if summaries.wrong_schema() > dropped_before {
            warn!(
                error = ?summaries.last_wrong_schema(),
                dropped = summaries.wrong_schema(),
                "summary of another schema version dropped"
            );
        }
        Ok(())
    }

    /// Publishes the worker's answer if it has finished; breaks once `exit_after_decisions`
    /// decisions are published.
    fn publish_finished(&mut self) -> anyhow::Result<ControlFlow<()>> {
        let Some(finished) = self.worker.poll()? else {
            return Ok(ControlFlow::Continue(()));
        };
        if let Some(d) = self.publish(finished)? {
            self.sched.observe_decision(d.window_id);
        }
        if self
            .cfg
            .exit_after_decisions
            .is_some_and(|n| self.report.decisions >= n)
        {
            return Ok(ControlFlow::Break(()));
        }
        Ok(ControlFlow::Continue(()))
    }

    /// Hands the queued window, if any, to the worker when it is idle.
    fn ask_next(&mut self) -> anyhow::Result<()> {
        if !self.worker.busy()
            && let Some(window) = self.sched.take_queued()
        {
            self.asked_at_s = self.sched.now_s().max(window.end_s);
            info!(
                window = window.window_id,
                episodes = window.episodes,
                asked_at_s = self.asked_at_s,
                "window closed, asking the model"
            );
            self.worker.submit(window)?;
        }
        Ok(())
    }

    /// Beats `Stopping`, completes the report from the schedule's counts and logs it.
    fn shut_down(mut self) -> SupervisorReport {
        let sched = &self.sched;
        let _ = self
            .ports
            .heartbeat
            .beat(ProcessState::Stopping, sched.now_s());
        let report = &mut self.report;
        report.empty_windows = sched.counts.empty;
        report.past_windows = sched.counts.past;
        report.lost_windows = sched.counts.lost;
        report.skipped_busy = sched.counts.skipped_busy;
        report.wrong_schema = self.ports.summaries.wrong_schema() + sched.collector().wrong_schema;
        info!(
            decisions = report.decisions,
            late = report.late,
            empty_windows = report.empty_windows,
            failures = report.failures,
            past_windows = report.past_windows,
            lost_windows = report.lost_windows,
            skipped_busy = report.skipped_busy,
            duplicates = sched.collector().duplicates,
            wrong_schema = report.wrong_schema,
            "supervisor stopped"
        );
        self.report
    }

    /// Stamps a finished answer and publishes it; returns the decision if there was one.
    fn publish(&mut self, f: Finished) -> anyhow::Result<Option<LeverDecision>> {
        let (asked_at_s, report) = (self.asked_at_s, &mut self.report);
        let w = &f.window;
        let r = match f.result {
            Ok(r) => r,
            Err(e) => {
                report.failures += 1;
                warn!(window = w.window_id, error = %e, "no decision for this window");
                return Ok(None);
            }
        };
        let mut d = LeverDecision::new(r.tool, r.alpha, w.window_id, asked_at_s)
            .with_justification(&r.justification);
        d.latency_s = f.elapsed.as_secs_f64();
        d.prompt_tokens = r.prompt_tokens;
        d.generated_tokens = r.generated_tokens;
        d.prompt_tokens_per_s = r.prompt_tokens_per_s;
        d.gen_tokens_per_s = r.gen_tokens_per_s;
        let late = is_late(
            asked_at_s,
            self.sched.now_s(),
            d.latency_s,
            self.cfg.window_s,
        );
        if late {
            d.flags |= LeverDecision::FLAG_LATE;
            report.late += 1;
        }
        self.ports
            .alpha
            .send_copy(d)
            .context("publishing an α decision")?;
        report.decisions += 1;
        info!(
            window = w.window_id,
            episodes = w.episodes,
            tool = r.tool.name(),
            lever = r.tool.lever().as_str(),
            value = d.value,
            latency_s = d.latency_s,
            late,
            prompt_tokens = r.prompt_tokens,
            generated_tokens = r.generated_tokens,
            forced_tokens = r.forced_tokens,
            prompt_tps = r.prompt_tokens_per_s,
            gen_tps = r.gen_tokens_per_s,
            justification = r.justification,
            "decision published"
        );
        Ok(Some(d))
    }
}

/// While the worker builds its backend (loading a model, computing the cached prompt prefix),
/// beats `Starting` every `period`, so that the launcher's heartbeat timeout, not only its
/// start-up timeout, covers the load: a supervisor stopped or hung while loading stops beating
/// like one stopped later. Returns `false` when a termination signal came first; the init's
/// failure (e.g. [`crate::backend::BackendError::ModelUnavailable`]) is the error.
fn wait_for_backend(
    startup: &mut StartupPorts,
    stop: &Termination,
    worker: &mut DecisionWorker,
    backend: &str,
    period: Duration,
) -> anyhow::Result<bool> {
    if worker.is_ready() {
        return Ok(true);
    }
    let started = Instant::now();
    info!(backend, "backend loading");
    loop {
        // Mission time is not followed yet (the ports open after the load): 0.
        let _ = startup.heartbeat.beat(ProcessState::Starting, 0.0);
        if worker.wait_ready(period)? {
            info!(
                backend,
                elapsed_s = started.elapsed().as_secs_f64(),
                "backend ready"
            );
            return Ok(true);
        }
        if !stop.wait(&startup.node, Duration::ZERO) {
            return Ok(false);
        }
    }
}

fn log_closed(events: &[Closed]) {
    for e in events {
        match *e {
            Closed::Empty(window) => info!(window, "empty window: no model call, keep"),
            Closed::Past(window) => info!(window, "window already decided: not decided again"),
            Closed::Lost(window) => warn!(
                window,
                "window closed too long before start-up: lost to the restart, not decided"
            ),
            Closed::Skipped(window) => warn!(
                window,
                "window skipped: a newer one closed while the model was busy"
            ),
            Closed::Queued(_) => {}
        }
    }
}
