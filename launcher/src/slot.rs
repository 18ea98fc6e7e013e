//! One supervised child of `astrea run`: what the config says to start ([`ChildSpec`]), and
//! its [`Slot`]: the current incarnation, its heartbeat watch and its restart history. Each
//! tick [`Slot::supervise`] reaps the child if it exited, kills it if its heartbeat stopped,
//! writes the fail-safe state after the controller's death, and starts it again when the
//! restart policy says so.

use std::os::unix::process::ExitStatusExt;
use std::path::PathBuf;
use std::process::ExitStatus;
use std::time::Duration;

use ipc_types::{ProcessRole, ProcessState};
use tracing::{error, info, warn};

use crate::affinity;
use crate::child::{ChildError, ManagedChild};
use crate::config::{FailsafeConfig, Placement, RestartConfig};
use crate::failsafe;
use crate::liveness::{Silence, Watch};
use crate::restart::{Delay, RestartTracker, secs};

/// A child as the config describes it: what to run and where.
pub(crate) struct ChildSpec {
    /// Its program name, in logs and errors.
    pub name: &'static str,
    /// The config table that configures it.
    pub table: &'static str,
    pub role: ProcessRole,
    pub program: PathBuf,
    /// Its command line, as spawned.
    pub args: Vec<String>,
    pub placement: Placement,
    /// Its stdout and stderr, appended to across incarnations.
    pub log: PathBuf,
    /// Write the fail-safe state when this child dies.
    pub failsafe: bool,
}

/// One supervised child: how to start it, its current incarnation, its restart history.
pub(crate) struct Slot {
    spec: ChildSpec,
    /// Length of the log file when the current child started: what it wrote since.
    log_from: u64,
    child: Option<ManagedChild>,
    watch: Option<Watch>,
    started_at: Duration,
    restart_at: Option<Duration>,
    tracker: RestartTracker,
    starts: u64,
    /// The current child has beaten `running` (or `busy`).
    running: bool,
}

impl Slot {
    /// A slot whose first start is due at once.
    pub fn new(spec: ChildSpec, restart: RestartConfig) -> Self {
        let tracker = RestartTracker::new(restart, spec.role);
        Self {
            spec,
            log_from: 0,
            child: None,
            watch: None,
            started_at: Duration::ZERO,
            restart_at: Some(Duration::ZERO),
            tracker,
            starts: 0,
            running: false,
        }
    }

    /// Credits a heartbeat of `pid`, if it is this slot's role: it feeds the watch, and a
    /// `running` (or `busy`) beat of the current child marks it running.
    pub fn credit(
        &mut self,
        role: ProcessRole,
        pid: u32,
        state: Option<ProcessState>,
        now: Duration,
    ) {
        if role != self.spec.role {
            return;
        }
        if let Some(w) = self.watch.as_mut() {
            w.beat(pid, now);
        }
        let current = self.child.as_ref().is_some_and(|c| c.pid() == pid);
        if current && matches!(state, Some(ProcessState::Running | ProcessState::Busy)) {
            self.running = true;
        }
    }

    /// Running, or failed its first start and waiting for its restart (a supervisor without
    /// its model must not keep the controller's service "starting").
    pub fn is_settled(&self) -> bool {
        self.running || (self.starts > 0 && self.child.is_none())
    }

    /// One tick: reap or kill the child if dead, restart it when due.
    pub fn supervise(
        &mut self,
        now: Duration,
        failsafe: &FailsafeConfig,
    ) -> Result<(), ChildError> {
        if let Some(status) = self.reap_or_kill(now)? {
            let pid = self.watch.as_ref().map_or(0, Watch::pid);
            self.child = None;
            self.watch = None;
            self.on_death(now, pid, status, failsafe);
        }
        if self.child.is_none() && self.restart_at.is_some_and(|t| now >= t) {
            self.restart_at = None;
            self.start(now);
        }
        Ok(())
    }

    /// Stops the current child (SIGTERM, `grace`, SIGKILL) and reaps it.
    pub fn stop(&mut self, grace: Duration) -> Result<(), ChildError> {
        if let Some(child) = self.child.take() {
            let pid = child.pid();
            let (status, killed) = child.stop(grace)?;
            info!(name = self.spec.name, pid, status = %status, killed, "child stopped");
        }
        Ok(())
    }

    /// The exit status of the current child if it exited, or, if its heartbeat stopped,
    /// after killing it; `None` while it lives.
    fn reap_or_kill(&mut self, now: Duration) -> Result<Option<ExitStatus>, ChildError> {
        let Some(child) = self.child.as_mut() else {
            return Ok(None);
        };
        if let Some(status) = child.try_wait()? {
            return Ok(Some(status));
        }
        let Some(silence) = self.watch.as_ref().and_then(|w| w.verdict(now)) else {
            return Ok(None);
        };
        let (silent_s, never) = match silence {
            Silence::NeverBeat { waited } => (waited.as_secs_f64(), true),
            Silence::Stopped { silent } => (silent.as_secs_f64(), false),
        };
        warn!(
            name = self.spec.name,
            pid = child.pid(),
            silent_s,
            never_beat = never,
            "heartbeat lost"
        );
        match self.child.take() {
            Some(c) => Ok(Some(c.kill()?)),
            None => Ok(None),
        }
    }

    fn on_death(&mut self, now: Duration, pid: u32, status: ExitStatus, cfg: &FailsafeConfig) {
        let ran_for = now.saturating_sub(self.started_at);
        self.log_exit(pid, status, ran_for);
        if self.spec.failsafe {
            apply_failsafe(cfg);
        }
        // The child is reaped: its node can now be recognised as dead and removed.
        let cleaned = ipc_types::services::clean_dead_nodes();
        let d = self.tracker.on_death(now, ran_for, status.code());
        self.schedule(now, &d, Some(cleaned));
    }

    fn log_exit(&self, pid: u32, status: ExitStatus, ran_for: Duration) {
        let name = self.spec.name;
        if status.success() {
            info!(
                name,
                pid,
                status = %status,
                code = status.code(),
                ran_s = ran_for.as_secs_f64(),
                "child exited"
            );
            return;
        }
        // The reason is in the child's own words, at the end of what it wrote to its log.
        let written = crate::child::read_from(&self.spec.log, self.log_from);
        let lines = crate::child::error_lines(&written, name);
        error!(
            name,
            pid,
            status = %status,
            code = status.code(),
            signal = status.signal(),
            ran_s = ran_for.as_secs_f64(),
            child_error = lines.join("; "),
            log = %self.spec.log.display(),
            "child exited"
        );
    }

    /// Sets the next start `d` from now and logs it.
    fn schedule(&mut self, now: Duration, d: &Delay, stale_nodes_cleaned: Option<usize>) {
        info!(
            name = self.spec.name,
            delay_s = d.delay.as_secs_f64(),
            reason = d.reason.name(),
            restarts_in_period = d.restarts_in_period,
            stale_nodes_cleaned,
            "restart scheduled"
        );
        self.restart_at = Some(now + d.delay);
    }

    fn start(&mut self, now: Duration) {
        let spec = &self.spec;
        self.log_from = std::fs::metadata(&spec.log).map_or(0, |m| m.len());
        let spawned = ManagedChild::spawn_with(
            spec.name,
            &spec.program,
            &spec.args,
            &spec.log,
            true,
            |cmd| {
                cmd.envs(&spec.placement.env);
                affinity::apply_on_exec(cmd, &spec.placement);
            },
        );
        self.started_at = now;
        self.starts += 1;
        match spawned {
            Ok(child) => self.started(child, now),
            Err(e) => {
                error!(name = self.spec.name, error = %e, "cannot start child");
                let d = self.tracker.on_death(now, Duration::ZERO, None);
                self.schedule(now, &d, None);
            }
        }
    }

    /// Checks and logs the placement of a child just spawned, and starts watching it.
    fn started(&mut self, child: ManagedChild, now: Duration) {
        let spec = &self.spec;
        let pid = child.pid();
        let (applied, warnings) = affinity::check(pid, &spec.placement);
        info!(
            name = spec.name,
            pid,
            start = self.starts,
            cpus = applied.as_ref().map(|a| cpu_list(&a.cpus)),
            nice = applied.as_ref().map(|a| a.nice),
            fifo = applied.as_ref().map(|a| a.fifo),
            log = %spec.log.display(),
            "child started"
        );
        for w in warnings {
            warn!(name = spec.name, pid, warning = w, "placement not applied");
        }
        self.watch = Some(Watch::new(
            pid,
            now,
            secs(spec.placement.heartbeat_timeout_s),
            secs(spec.placement.startup_timeout_s),
        ));
        self.child = Some(child);
        self.running = false;
    }
}

/// Puts the managed cores in their safe state after the controller's death, logging what
/// was written and what could not be.
fn apply_failsafe(cfg: &FailsafeConfig) {
    let (done, errors) = failsafe::apply(&cfg.sysfs_root, &cfg.managed_cpus);
    for e in &errors {
        error!(error = %e, "fail-safe state not written");
    }
    info!(
        cpus = ?done.iter().map(|c| c.cpu).collect::<Vec<_>>(),
        set = ?done.iter().map(|c| c.set.to_string()).collect::<Vec<_>>(),
        errors = errors.len(),
        "failsafe applied"
    );
}

/// `[0, 1, 3]` as `"0,1,3"`, for logs.
fn cpu_list(cpus: &[usize]) -> String {
    cpus.iter()
        .map(ToString::to_string)
        .collect::<Vec<_>>()
        .join(",")
}
