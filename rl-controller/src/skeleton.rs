//! The skeleton round trip (issue 2): no plant and no learner yet, only the contract between
//! the processes exercised end to end over real iceoryx2 shared memory.
//!
//! Every `summary_interval` of wall time the controller publishes an [`EpisodeSummary`] whose
//! metrics are synthetic (deterministic from the sequence number, and logged as such), and
//! drains `<prefix>/alpha` without ever blocking: each decision goes through [`AlphaIntake`] and
//! is logged as applied or rejected. Mission time is the monotonic clock since start. Telemetry
//! and heartbeats are published every period. SIGTERM or SIGINT ends the loop cleanly.

use std::time::{Duration, Instant};

use anyhow::Context;
use ipc_types::{
    EpisodeSummary, LeverDecision, ProcessState, ServiceNames, Telemetry, validate::check_schema,
};
use tracing::{info, warn};

use crate::alpha_intake::{AlphaIntake, cause_name};

/// Settings of the skeleton loop.
#[derive(Debug, Clone)]
pub struct SkeletonConfig {
    /// Service names.
    pub names: ServiceNames,
    /// Wall time between two synthetic summaries.
    pub summary_interval: Duration,
    /// Loop period (telemetry, heartbeat, α intake).
    pub period: Duration,
    /// α bounds the intake enforces.
    pub alpha_min: f64,
    /// α bounds the intake enforces.
    pub alpha_max: f64,
    /// Stop after this many applied decisions (None: run until signalled).
    pub exit_after_decisions: Option<u64>,
}

/// What the loop did, returned when it stops.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SkeletonReport {
    /// Summaries published.
    pub summaries: u64,
    /// Decisions applied.
    pub accepted: u64,
    /// Decisions rejected.
    pub rejected: u64,
}

/// Runs the skeleton loop until a termination signal or `exit_after_decisions`.
pub fn run(cfg: &SkeletonConfig) -> anyhow::Result<SkeletonReport> {
    let names = &cfg.names;
    let crate::ports::ControllerPorts {
        node,
        summary: summary_pub,
        telemetry: telemetry_pub,
        alpha: mut alpha_sub,
        mut heartbeat,
        ..
    } = crate::ports::ControllerPorts::open(names)?;

    info!(
        prefix = names.prefix(),
        summary_interval_ms = cfg.summary_interval.as_millis() as u64,
        "skeleton mode: summaries are synthetic, no plant and no learner"
    );

    let start = Instant::now();
    let mut intake = AlphaIntake::new(cfg.alpha_min, cfg.alpha_max, None);
    let mut alpha = 0.2_f64;
    let mut seq = 0_u64;
    let mut next_summary = start + cfg.summary_interval;
    let mut last_end_s = 0.0_f64;
    let mut step = 0_u64;

    let stop = ipc_types::termination::Termination::register(&node)
        .context("installing the SIGTERM handler")?;
    while stop.wait(&node, cfg.period) {
        let mission_time_s = start.elapsed().as_secs_f64();
        step += 1;

        while let Some(decision) = alpha_sub.receive()? {
            offer(&mut intake, &decision, mission_time_s, &mut alpha);
        }

        if Instant::now() >= next_summary {
            next_summary += cfg.summary_interval;
            let summary = synthetic_summary(seq, last_end_s, mission_time_s, alpha);
            check_schema(summary.schema_version)?;
            summary_pub
                .send_copy(summary)
                .context("publishing an episode summary")?;
            info!(seq, mission_time_s, "summary published");
            seq += 1;
            last_end_s = mission_time_s;
        }

        let t = telemetry(step, seq, mission_time_s, alpha, &intake);
        if let Err(e) = telemetry_pub.send_copy(t) {
            warn!(error = ?e, "telemetry not sent");
        }
        if let Err(e) = heartbeat.beat(ProcessState::Running, mission_time_s) {
            warn!(error = %e, "heartbeat not sent");
        }

        if cfg
            .exit_after_decisions
            .is_some_and(|n| intake.accepted() >= n)
        {
            break;
        }
    }
    let _ = heartbeat.beat(ProcessState::Stopping, start.elapsed().as_secs_f64());
    let report = SkeletonReport {
        summaries: seq,
        accepted: intake.accepted(),
        rejected: intake.rejected_total(),
    };
    info!(
        summaries = report.summaries,
        accepted = report.accepted,
        rejected = report.rejected,
        "controller stopped"
    );
    Ok(report)
}

/// One decision through the intake: applied to `alpha` (and logged) or rejected (logged).
fn offer(intake: &mut AlphaIntake, decision: &LeverDecision, mission_time_s: f64, alpha: &mut f64) {
    match intake.offer(decision, mission_time_s, ipc_types::LeverSet::ALPHA) {
        Ok(accepted) => {
            if let Some(a) = accepted.value {
                *alpha = a;
            }
            info!(
                window = accepted.window,
                tool = accepted.tool.name(),
                alpha = *alpha,
                latency_s = decision.latency_s,
                justification = decision.justification.to_string_lossy(),
                "alpha applied"
            );
        }
        Err(err) => warn!(
            window = decision.window_id,
            cause = cause_name(&err),
            error = %err,
            "alpha rejected"
        ),
    }
}

/// The period's telemetry: step, summaries so far, α and the intake's counters.
fn telemetry(
    step: u64,
    seq: u64,
    mission_time_s: f64,
    alpha: f64,
    intake: &AlphaIntake,
) -> Telemetry {
    let mut t = Telemetry::empty();
    t.step = step;
    t.episode = seq;
    t.mission_time_s = mission_time_s;
    t.alpha = alpha;
    t.counters.alpha_accepted = intake.accepted();
    t.counters.alpha_rejected = intake.rejected_total();
    t.counters.summaries_published = seq;
    t
}

/// A summary with made-up but well-formed metrics (the skeleton has no plant).
fn synthetic_summary(seq: u64, start_s: f64, end_s: f64, alpha: f64) -> EpisodeSummary {
    let mut s = EpisodeSummary::empty(seq);
    s.mission_time_start_s = start_s;
    s.mission_time_end_s = end_s;
    s.iterations = 5 + (seq % 7) as u32;
    s.near_limit_iterations = (seq % 3) as u32;
    s.danger_zone_pct = 100.0 * f64::from(s.near_limit_iterations) / f64::from(s.iterations);
    s.avg_gradient_c_per_step = 0.15;
    s.peak_temp_c = 60.0;
    s.cpu_util_pct = 50.0;
    s.limit_c = 60.0;
    s.alpha = alpha;
    s.utilisation_weight = ipc_types::Lever::UtilisationWeight.default_value();
    s.safety_weight = ipc_types::Lever::SafetyWeight.default_value();
    s.flags = EpisodeSummary::FLAG_TERMINATED;
    s
}
