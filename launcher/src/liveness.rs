//! Liveness from heartbeats: a child whose beats stop (hung, deadlocked, SIGSTOPped) is treated
//! like a dead one (F Prime's Health component, systemd's `WatchdogSec=`). Each beat on
//! `<prefix>/heartbeat` carries the sender's role and pid, so a beat from a previous incarnation
//! (history) or another process never counts for the current child.
//!
//! A beat counts whatever its state: `Starting` included. The supervisor beats `Starting` from
//! its main thread while a worker thread loads the model and computes the cached prompt prefix,
//! so once its first beat has arrived a supervisor stopped or hung while loading is caught by
//! the heartbeat timeout, like one stopped later; the start-up timeout only covers the time to
//! that first beat (exec, iceoryx2 node). (A loader thread that hangs while the main thread
//! keeps beating is not caught here: that would need a deadline on leaving `Starting`.)
//!
//! [`Watch`] is the rule without I/O, tested with a fake clock; [`Heartbeats`] drains the
//! service.

use std::time::Duration;

use iceoryx2::prelude::*;
use ipc_types::services::{FULL_BUFFER, HEARTBEAT, ServiceError};
use ipc_types::{Heartbeat, Inbox, ProcessRole, ProcessState, ReceiveError, ServiceNames};

/// Why a child is considered dead although its process exists.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Silence {
    /// No beat since the start within the startup timeout.
    NeverBeat {
        /// Time since the start.
        waited: Duration,
    },
    /// Beats stopped.
    Stopped {
        /// Time since the last beat.
        silent: Duration,
    },
}

/// The liveness of one child incarnation. Times are since any fixed origin.
#[derive(Debug, Clone)]
pub struct Watch {
    pid: u32,
    started: Duration,
    last_beat: Option<Duration>,
    heartbeat_timeout: Duration,
    startup_timeout: Duration,
}

impl Watch {
    /// A child `pid` started at `started`.
    pub fn new(
        pid: u32,
        started: Duration,
        heartbeat_timeout: Duration,
        startup_timeout: Duration,
    ) -> Self {
        Self {
            pid,
            started,
            last_beat: None,
            heartbeat_timeout,
            startup_timeout,
        }
    }

    /// The watched pid.
    pub fn pid(&self) -> u32 {
        self.pid
    }

    /// Whether any beat arrived.
    pub fn has_beaten(&self) -> bool {
        self.last_beat.is_some()
    }

    /// A beat from `pid` at `now`; ignored unless it is the watched pid.
    pub fn beat(&mut self, pid: u32, now: Duration) {
        if pid == self.pid {
            self.last_beat = Some(now);
        }
    }

    /// `Some` when the child must be treated as dead at `now`.
    pub fn verdict(&self, now: Duration) -> Option<Silence> {
        match self.last_beat {
            Some(t) => {
                let silent = now.saturating_sub(t);
                (silent > self.heartbeat_timeout).then_some(Silence::Stopped { silent })
            }
            None => {
                let waited = now.saturating_sub(self.started);
                (waited > self.startup_timeout).then_some(Silence::NeverBeat { waited })
            }
        }
    }
}

/// A subscriber on `<prefix>/heartbeat`.
pub struct Heartbeats {
    sub: Inbox<Heartbeat>,
}

impl Heartbeats {
    /// Subscribes.
    pub fn new(node: &Node<ipc::Service>, names: &ServiceNames) -> Result<Self, ServiceError> {
        Ok(Self {
            sub: HEARTBEAT.inbox(node, names, FULL_BUFFER)?,
        })
    }

    /// Every beat received since the last call, as (role, pid, state); beats of another schema
    /// version (dropped and counted by the [`Inbox`]) or an unknown role are skipped.
    pub fn drain(&mut self) -> Result<Vec<(ProcessRole, u32, Option<ProcessState>)>, ReceiveError> {
        let mut out = Vec::new();
        while let Some(hb) = self.sub.receive()? {
            if let Some(role) = hb.role() {
                out.push((role, hb.pid, hb.state()));
            }
        }
        Ok(out)
    }

    /// Beats dropped so far for another schema version.
    pub fn wrong_schema(&self) -> u64 {
        self.sub.wrong_schema()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ms(n: u64) -> Duration {
        Duration::from_millis(n)
    }

    fn watch() -> Watch {
        Watch::new(42, ms(1000), ms(500), ms(3000))
    }

    #[test]
    fn a_child_has_its_startup_timeout_for_the_first_beat() {
        let w = watch();
        assert_eq!(w.verdict(ms(3900)), None);
        assert_eq!(
            w.verdict(ms(4100)),
            Some(Silence::NeverBeat { waited: ms(3100) })
        );
    }

    #[test]
    fn beats_keep_it_alive_and_silence_kills_it() {
        let mut w = watch();
        for t in (1100..5000).step_by(100) {
            w.beat(42, ms(t));
            assert_eq!(w.verdict(ms(t + 400)), None);
        }
        assert_eq!(
            w.verdict(ms(5500)),
            Some(Silence::Stopped { silent: ms(600) })
        );
    }

    #[test]
    fn beats_of_another_pid_do_not_count() {
        let mut w = watch();
        w.beat(41, ms(1100));
        assert!(!w.has_beaten());
        w.beat(42, ms(1200));
        w.beat(7, ms(2000));
        assert!(w.verdict(ms(1800)).is_some());
    }
}
