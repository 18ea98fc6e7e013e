//! `astrea round-trip`: the skeleton round trip between the real `rl-controller` and
//! `llm-supervisor` processes over iceoryx2 (synthetic summaries, the mock supervisor), watched
//! from the launcher: a quick check that the two processes talk on this machine.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::{Context, bail};
use child_args::{Backend, SupervisorArgs};
use iceoryx2::prelude::*;
use ipc_types::services::{ALPHA, FULL_BUFFER, TELEMETRY, WATCH_BUFFER};
use ipc_types::{ServiceNames, Telemetry};

use crate::child::{ManagedChild, sibling};

/// Settings of the demo.
#[derive(Debug, Clone)]
pub struct DemoConfig {
    /// Decisions to see applied before stopping.
    pub decisions: u64,
    /// Window length of the supervisor, s of mission time.
    pub window_s: f64,
    /// Give up after this long.
    pub timeout: Duration,
    /// Where the children's logs go.
    pub log_dir: PathBuf,
}

/// Runs the demo; prints what crossed the process boundary.
pub fn run(cfg: &DemoConfig) -> anyhow::Result<()> {
    let prefix = format!("astrea-round-trip-{}", std::process::id());
    let names = ServiceNames::new(&prefix)?;
    std::fs::create_dir_all(&cfg.log_dir)
        .with_context(|| format!("cannot create {}", cfg.log_dir.display()))?;
    println!("ASTREA round trip: rl-controller (skeleton) and llm-supervisor (mock) over iceoryx2");

    let node = NodeBuilder::new()
        .create::<ipc::Service>()
        .context("cannot create the iceoryx2 node (is /dev/shm writable?)")?;
    let mut telemetry = TELEMETRY.inbox(&node, &names, WATCH_BUFFER)?;
    let mut decisions = ALPHA.inbox(&node, &names, FULL_BUFFER)?;
    let sup_log = cfg.log_dir.join("llm-supervisor.log");
    let ctl_log = cfg.log_dir.join("rl-controller.log");
    let mut children = spawn(cfg, &prefix, &ctl_log, &sup_log)?;

    let started = Instant::now();
    let mut last: Option<Telemetry> = None;
    let mut outcome = Ok(());
    while node.wait(Duration::from_millis(50)).is_ok() {
        while let Some(d) = decisions.receive()? {
            println!(
                "  window {:>2}: supervisor sent {:<21} α = {:.3}  ({:.1} ms)",
                d.window_id,
                d.tool().map_or("?", |t| t.name()),
                d.value,
                d.latency_s * 1e3
            );
        }
        while let Some(t) = telemetry.receive()? {
            last = Some(t);
        }
        if last.is_some_and(|t| t.counters.alpha_accepted >= cfg.decisions) {
            break;
        }
        if let Err(e) = still_going(cfg, &mut children, started) {
            outcome = Err(e);
            break;
        }
    }
    stop(children)?;
    outcome?;
    let Some(t) = last else {
        bail!("no telemetry received");
    };
    println!(
        "round trip ok: {} summaries published, {} decisions applied by the controller, {} rejected, α now {:.3}",
        t.counters.summaries_published,
        t.counters.alpha_accepted,
        t.counters.alpha_rejected,
        t.alpha
    );
    println!("logs: {} and {}", ctl_log.display(), sup_log.display());
    Ok(())
}

/// Starts the mock supervisor and the skeleton controller under `prefix`, the controller
/// first in the returned pair (it stops first).
fn spawn(
    cfg: &DemoConfig,
    prefix: &str,
    ctl_log: &Path,
    sup_log: &Path,
) -> anyhow::Result<[ManagedChild; 2]> {
    let common = |mut run: Vec<String>| -> Vec<String> {
        let mut v = vec![
            "--prefix".to_owned(),
            prefix.to_owned(),
            "--log-format".into(),
            "json".into(),
        ];
        v.append(&mut run);
        v
    };
    let mock = SupervisorArgs {
        backend: Backend::Mock,
        window_s: Some(cfg.window_s),
        ..SupervisorArgs::default()
    };
    let supervisor = ManagedChild::spawn(
        "llm-supervisor",
        &sibling("llm-supervisor")?,
        &common(mock.to_argv()),
        sup_log,
    )?;
    let controller = ManagedChild::spawn(
        "rl-controller",
        &sibling("rl-controller")?,
        &common(vec!["--skeleton".to_owned()]),
        ctl_log,
    )?;
    println!(
        "started llm-supervisor (pid {}) and rl-controller (pid {}) under prefix {prefix}",
        supervisor.pid(),
        controller.pid()
    );
    Ok([controller, supervisor])
}

/// An error if a child exited early or the demo ran out of time.
fn still_going(
    cfg: &DemoConfig,
    children: &mut [ManagedChild],
    started: Instant,
) -> anyhow::Result<()> {
    if let Some((name, status)) = children.iter_mut().find_map(|c| {
        c.try_wait()
            .ok()
            .flatten()
            .map(|s| (c.name().to_owned(), s))
    }) {
        bail!(
            "{name} exited early ({status}); see {}",
            cfg.log_dir.display()
        );
    }
    if started.elapsed() > cfg.timeout {
        bail!(
            "no {} applied decisions within {:?}; see the logs in {}",
            cfg.decisions,
            cfg.timeout,
            cfg.log_dir.display()
        );
    }
    Ok(())
}

/// Stops every child (SIGTERM, 5 s, SIGKILL), saying how each ended.
fn stop(children: [ManagedChild; 2]) -> anyhow::Result<()> {
    for child in children {
        let name = child.name().to_owned();
        let (status, killed) = child.stop(Duration::from_secs(5))?;
        println!(
            "stopped {name}: {status}{}",
            if killed { " (killed after 5 s)" } else { "" }
        );
    }
    Ok(())
}
