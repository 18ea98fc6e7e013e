//! systemd's notification protocol, through the `sd-notify` crate, so that the shipped unit can
//! be `Type=notify` with `WatchdogSec=`: `READY=1` once every enabled child beats `running`, or
//! has failed its first start and waits for its restart (the first time only: a supervisor
//! without its model must not hold the controller's service in "starting"), `WATCHDOG=1` from the supervision loop at half the watchdog interval
//! systemd gives (`WATCHDOG_USEC`), so that a hung launcher is killed and restarted, and
//! `STOPPING=1` when a stop begins. Outside systemd (no `NOTIFY_SOCKET`) every call does
//! nothing. The children never see the variables: `child.rs` removes them from their
//! environment.

use std::time::{Duration, Instant};

use sd_notify::NotifyState;
use tracing::{info, warn};

/// The environment variables of the protocol, kept from the children.
pub const ENV_VARS: [&str; 3] = ["NOTIFY_SOCKET", "WATCHDOG_USEC", "WATCHDOG_PID"];

/// What the launcher has told systemd.
#[derive(Debug)]
pub struct Notifier {
    ready_sent: bool,
    watchdog: Option<Duration>,
    last_ping: Option<Instant>,
    warned: bool,
}

impl Notifier {
    /// Reads the watchdog interval from the environment (`WATCHDOG_USEC`, for this pid).
    pub fn from_env() -> Self {
        let watchdog = sd_notify::watchdog_enabled();
        if let Some(w) = watchdog {
            info!(watchdog_s = w.as_secs_f64(), "systemd watchdog enabled");
        }
        Self {
            ready_sent: false,
            watchdog,
            last_ping: None,
            warned: false,
        }
    }

    /// The watchdog interval systemd asked for, if any.
    pub fn watchdog(&self) -> Option<Duration> {
        self.watchdog
    }

    fn send(&mut self, state: &[NotifyState<'_>]) {
        if let Err(e) = sd_notify::notify(state) {
            if !self.warned {
                warn!(error = %e, "cannot notify systemd (NOTIFY_SOCKET)");
            }
            self.warned = true;
        }
    }

    /// `READY=1`, once: every enabled child is running.
    pub fn ready(&mut self) {
        if !self.ready_sent {
            self.ready_sent = true;
            self.send(&[NotifyState::Ready]);
            info!("ready: every child is running");
        }
    }

    /// Whether `READY=1` was sent.
    pub fn is_ready(&self) -> bool {
        self.ready_sent
    }

    /// Called every supervision tick: `WATCHDOG=1` when half the interval has passed.
    pub fn tick(&mut self, now: Instant) {
        let Some(interval) = self.watchdog else {
            return;
        };
        if self
            .last_ping
            .is_none_or(|t| now.duration_since(t) >= interval / 2)
        {
            self.last_ping = Some(now);
            self.send(&[NotifyState::Watchdog]);
        }
    }

    /// `STOPPING=1`: a stop has begun.
    pub fn stopping(&mut self) {
        self.send(&[NotifyState::Stopping]);
    }
}
