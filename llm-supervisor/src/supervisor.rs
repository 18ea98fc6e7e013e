//! The supervisor loop: follow the controller's mission time (`<prefix>/telemetry` and its
//! heartbeats), drain `<prefix>/episode-summary` into windows, hand each closed window to the
//! inference worker, and publish one [`AlphaDecision`] per decided window on `<prefix>/alpha`.
//!
//! Which windows are decided is [`crate::schedule`]'s business (restart recovery, empty windows,
//! no pile-up). The loop never waits on the model: the backend runs on the worker thread, and
//! while it is busy the loop keeps draining, closing windows and beating `Busy`. An answer that
//! outlasted its window is published marked [`AlphaDecision::FLAG_LATE`]. A backend failure is
//! logged and the next window starts normally. SIGTERM or SIGINT ends the loop.
//!
//! Before the loop, while the worker loads the backend (a model and its cached prompt prefix
//! take seconds), the main thread already beats, with state `Starting`; a signal then stops the
//! process without waiting for the load.

use std::time::{Duration, Instant};

use anyhow::Context;
use iceoryx2::prelude::*;
use ipc_types::services::{
    ALPHA, EPISODE_SUMMARY, FULL_BUFFER, HEARTBEAT, TELEMETRY, WATCH_BUFFER,
};
use ipc_types::termination::Termination;
use ipc_types::{AlphaDecision, HeartbeatPublisher, ProcessRole, ProcessState, ServiceNames};
use tracing::{info, warn};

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
    let node = NodeBuilder::new()
        .name(&"llm-supervisor".try_into().context("node name")?)
        .create::<ipc::Service>()
        .context("cannot create the iceoryx2 node (is /dev/shm writable?)")?;
    let names = &cfg.names;
    let mut heartbeat = HeartbeatPublisher::new(&node, names, ProcessRole::Supervisor)?;
    // Before the model loads: a SIGTERM during the load must not be lost to a later SIGCONT.
    let stop = Termination::register(&node).context("installing the SIGTERM handler")?;
    if !wait_for_backend(
        &node,
        &stop,
        &mut heartbeat,
        &mut worker,
        backend,
        cfg.period,
    )? {
        let _ = heartbeat.beat(ProcessState::Stopping, 0.0);
        info!(backend, "supervisor stopped while its backend was loading");
        return Ok(SupervisorReport::default());
    }
    // The ports are opened once the backend is ready, so a restarted supervisor receives the
    // summary history at that moment, as if it had loaded instantly (a summary buffer filling
    // during a long load would drop the oldest).
    let mut summary_sub = EPISODE_SUMMARY.inbox(&node, names, FULL_BUFFER)?;
    let mut alpha_sub = ALPHA.inbox(&node, names, FULL_BUFFER)?;
    let alpha_pub = ALPHA.publisher(&node, names)?;
    let mut telemetry_sub = TELEMETRY.inbox(&node, names, WATCH_BUFFER)?;
    let mut heartbeat_sub = HEARTBEAT.inbox(&node, names, FULL_BUFFER)?;
    info!(
        prefix = names.prefix(),
        backend,
        window_s = cfg.window_s,
        "supervisor started"
    );

    let mut sched = Schedule::new(cfg.window_s).with_freshness(cfg.recover_within_s);
    let mut report = SupervisorReport::default();
    let started = Instant::now();
    // Mission time at which the job in flight was asked.
    let mut asked_at_s = 0.0_f64;

    'outer: while stop.wait(&node, cfg.period) {
        let state = if worker.busy() {
            ProcessState::Busy
        } else {
            ProcessState::Running
        };
        let _ = heartbeat.beat(state, sched.now_s());

        // Clocks first, so that a summary published before a clock sample is always seen
        // before that sample closes its window.
        while let Some(t) = telemetry_sub.receive()? {
            sched.observe_time(t.mission_time_s);
        }
        while let Some(hb) = heartbeat_sub.receive()? {
            if hb.role() == Some(ProcessRole::Controller) {
                sched.observe_time(hb.mission_time_s);
            }
        }
        while let Some(d) = alpha_sub.receive()? {
            sched.observe_decision(d.window_id);
        }
        if !sched.settled() {
            if sched.start_s().is_none() && started.elapsed() < cfg.startup_wait {
                continue;
            }
            sched.settle();
            info!(
                start_mission_time_s = sched.start_s(),
                "start-up: windows that ended before this are not decided"
            );
        }

        let dropped_before = summary_sub.wrong_schema();
        while let Some(summary) = summary_sub.receive()? {
            let (offer, closed) = sched.offer(summary);
            match offer {
                Offer::Added | Offer::Closed(_) => report.summaries += 1,
                Offer::Duplicate => {}
                Offer::Late => warn!(
                    seq = summary.seq,
                    "summary for an already closed window, dropped"
                ),
                Offer::WrongSchema(e) => warn!(
                    seq = summary.seq,
                    error = %e,
                    dropped = sched.collector().wrong_schema,
                    "summary dropped"
                ),
            }
            log_closed(&closed);
        }
        if summary_sub.wrong_schema() > dropped_before {
            warn!(
                error = ?summary_sub.last_wrong_schema(),
                dropped = summary_sub.wrong_schema(),
                "summary of another schema version dropped"
            );
        }
        log_closed(&sched.tick());

        if let Some(finished) = worker.poll()? {
            if let Some(d) = publish(&alpha_pub, finished, asked_at_s, &sched, cfg, &mut report)? {
                sched.observe_decision(d.window_id);
            }
            if cfg
                .exit_after_decisions
                .is_some_and(|n| report.decisions >= n)
            {
                break 'outer;
            }
        }
        if !worker.busy()
            && let Some(window) = sched.take_queued()
        {
            asked_at_s = sched.now_s().max(window.end_s);
            info!(
                window = window.window_id,
                episodes = window.episodes,
                asked_at_s,
                "window closed, asking the model"
            );
            worker.submit(window)?;
        }
    }
    let _ = heartbeat.beat(ProcessState::Stopping, sched.now_s());
    report.empty_windows = sched.counts.empty;
    report.past_windows = sched.counts.past;
    report.lost_windows = sched.counts.lost;
    report.skipped_busy = sched.counts.skipped_busy;
    report.wrong_schema = summary_sub.wrong_schema() + sched.collector().wrong_schema;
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
    Ok(report)
}

/// While the worker builds its backend (loading a model, computing the cached prompt prefix),
/// beats `Starting` every `period`, so that the launcher's heartbeat timeout, not only its
/// start-up timeout, covers the load: a supervisor stopped or hung while loading stops beating
/// like one stopped later. Returns `false` when a termination signal came first; the init's
/// failure (e.g. [`crate::backend::BackendError::ModelUnavailable`]) is the error.
fn wait_for_backend(
    node: &Node<ipc::Service>,
    stop: &Termination,
    heartbeat: &mut HeartbeatPublisher,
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
        let _ = heartbeat.beat(ProcessState::Starting, 0.0);
        if worker.wait_ready(period)? {
            info!(
                backend,
                elapsed_s = started.elapsed().as_secs_f64(),
                "backend ready"
            );
            return Ok(true);
        }
        if !stop.wait(node, Duration::ZERO) {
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

/// Stamps a finished answer and publishes it; returns the decision if there was one.
fn publish(
    alpha_pub: &iceoryx2::port::publisher::Publisher<ipc::Service, AlphaDecision, ()>,
    f: Finished,
    asked_at_s: f64,
    sched: &Schedule,
    cfg: &SupervisorConfig,
    report: &mut SupervisorReport,
) -> anyhow::Result<Option<AlphaDecision>> {
    let w = &f.window;
    let r = match f.result {
        Ok(r) => r,
        Err(e) => {
            report.failures += 1;
            warn!(window = w.window_id, error = %e, "no decision for this window");
            return Ok(None);
        }
    };
    let mut d = AlphaDecision::new(r.tool, r.alpha, w.window_id, asked_at_s)
        .with_justification(&r.justification);
    d.latency_s = f.elapsed.as_secs_f64();
    d.prompt_tokens = r.prompt_tokens;
    d.generated_tokens = r.generated_tokens;
    d.prompt_tokens_per_s = r.prompt_tokens_per_s;
    d.gen_tokens_per_s = r.gen_tokens_per_s;
    let late = is_late(asked_at_s, sched.now_s(), d.latency_s, cfg.window_s);
    if late {
        d.flags |= AlphaDecision::FLAG_LATE;
        report.late += 1;
    }
    alpha_pub.send_copy(d).context("publishing an α decision")?;
    report.decisions += 1;
    info!(
        window = w.window_id,
        episodes = w.episodes,
        tool = r.tool.name(),
        alpha = d.alpha,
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
