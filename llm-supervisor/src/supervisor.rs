//! The supervisor loop: drain `<prefix>/episode-summary` into the window collector, and when a
//! window closes ask the backend and publish one [`AlphaDecision`] on `<prefix>/alpha`.
//!
//! An empty window makes no backend call and is logged as keep. A backend failure is logged and
//! the next window starts normally. SIGTERM or SIGINT ends the loop.

use std::time::{Duration, Instant};

use anyhow::Context;
use iceoryx2::prelude::*;
use ipc_types::services::{EPISODE_SUMMARY_QOS, open_alpha, open_episode_summary, port_error};
use ipc_types::{AlphaDecision, HeartbeatPublisher, ProcessRole, ProcessState, ServiceNames};
use tracing::{info, warn};

use crate::backend::Backend;
use crate::window::{Offer, WindowCollector, WindowStats};

/// Settings of the supervisor loop.
#[derive(Debug, Clone)]
pub struct SupervisorConfig {
    /// Service names.
    pub names: ServiceNames,
    /// Window length in mission time, s.
    pub window_s: f64,
    /// Loop period.
    pub period: Duration,
    /// Stop after publishing this many decisions (None: until signalled).
    pub exit_after_decisions: Option<u64>,
}

/// Counts of what the loop did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SupervisorReport {
    /// Decisions published.
    pub decisions: u64,
    /// Empty windows (no backend call).
    pub empty_windows: u64,
    /// Backend failures.
    pub failures: u64,
    /// Summaries received and accepted into a window.
    pub summaries: u64,
}

/// Runs the loop until a termination signal or `exit_after_decisions`.
pub fn run(cfg: &SupervisorConfig, backend: &mut dyn Backend) -> anyhow::Result<SupervisorReport> {
    let node = NodeBuilder::new()
        .name(&"llm-supervisor".try_into().context("node name")?)
        .create::<ipc::Service>()
        .context("cannot create the iceoryx2 node (is /dev/shm writable?)")?;
    let names = &cfg.names;
    let summary_sub = open_episode_summary(&node, names)?
        .subscriber_builder()
        .buffer_size(EPISODE_SUMMARY_QOS.max_buffer)
        .create()
        .map_err(port_error(names.episode_summary()))?;
    let alpha_pub = open_alpha(&node, names)?
        .publisher_builder()
        .create()
        .map_err(port_error(names.alpha()))?;
    let mut heartbeat = HeartbeatPublisher::new(&node, names, ProcessRole::Supervisor)?;
    info!(
        prefix = names.prefix(),
        backend = backend.name(),
        window_s = cfg.window_s,
        "supervisor started"
    );

    let mut collector = WindowCollector::new(cfg.window_s);
    let mut report = SupervisorReport::default();
    let mut mission_time_s = 0.0_f64;

    'outer: while node.wait(cfg.period).is_ok() {
        let _ = heartbeat.beat(ProcessState::Running, mission_time_s);
        while let Some(sample) = summary_sub
            .receive()
            .context("receiving from the episode-summary service")?
        {
            let summary = *sample;
            drop(sample);
            let closed = match collector.offer(summary) {
                Offer::Added => Vec::new(),
                Offer::Closed(closed) => closed,
                Offer::Duplicate => continue,
                Offer::Late => {
                    warn!(
                        seq = summary.seq,
                        "summary for an already closed window, dropped"
                    );
                    continue;
                }
                Offer::WrongSchema(e) => {
                    warn!(seq = summary.seq, error = %e, dropped = collector.wrong_schema, "summary dropped");
                    continue;
                }
            };
            report.summaries += 1;
            mission_time_s = mission_time_s.max(summary.mission_time_end_s);
            for window in closed {
                if window.is_empty() {
                    report.empty_windows += 1;
                    info!(
                        window = window.window_id,
                        "empty window: no model call, keep"
                    );
                    continue;
                }
                let _ = heartbeat.beat(ProcessState::Busy, mission_time_s);
                match decide(backend, &window) {
                    Ok(decision) => {
                        alpha_pub
                            .send_copy(decision)
                            .context("publishing an α decision")?;
                        report.decisions += 1;
                        info!(
                            window = window.window_id,
                            episodes = window.episodes,
                            tool = decision.tool().map_or("?", |t| t.name()),
                            alpha = decision.alpha,
                            latency_s = decision.latency_s,
                            "decision published"
                        );
                    }
                    Err(e) => {
                        report.failures += 1;
                        warn!(window = window.window_id, error = %e, "no decision for this window");
                    }
                }
                if cfg
                    .exit_after_decisions
                    .is_some_and(|n| report.decisions >= n)
                {
                    break 'outer;
                }
            }
        }
    }
    let _ = heartbeat.beat(ProcessState::Stopping, mission_time_s);
    info!(
        decisions = report.decisions,
        empty_windows = report.empty_windows,
        failures = report.failures,
        duplicates = collector.duplicates,
        wrong_schema = collector.wrong_schema,
        "supervisor stopped"
    );
    Ok(report)
}

/// Asks the backend about one window and stamps the answer with the window and the latency.
fn decide(backend: &mut dyn Backend, window: &WindowStats) -> anyhow::Result<AlphaDecision> {
    let started = Instant::now();
    let r = backend.recommend(window)?;
    let mut d = AlphaDecision::new(r.tool, r.alpha, window.window_id, window.end_s)
        .with_justification(&r.justification);
    d.latency_s = started.elapsed().as_secs_f64();
    d.prompt_tokens = r.prompt_tokens;
    d.generated_tokens = r.generated_tokens;
    d.prompt_tokens_per_s = r.prompt_tokens_per_s;
    d.gen_tokens_per_s = r.gen_tokens_per_s;
    Ok(d)
}
