//! [`Heartbeat`]: liveness, from each process to the launcher.

use iceoryx2::prelude::ZeroCopySend;

use crate::SCHEMA_VERSION;

/// Which process sent a heartbeat.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u32)]
pub enum ProcessRole {
    /// `rl-controller`.
    Controller = 1,
    /// `llm-supervisor`.
    Supervisor = 2,
}

impl ProcessRole {
    /// The role for a wire code.
    pub fn from_code(code: u32) -> Option<Self> {
        match code {
            1 => Some(Self::Controller),
            2 => Some(Self::Supervisor),
            _ => None,
        }
    }
}

/// What the sending process is doing.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u32)]
pub enum ProcessState {
    /// Loading (a model, a checkpoint) and not yet in its main loop.
    Starting = 1,
    /// In its main loop.
    Running = 2,
    /// Inside a long computation (an LLM inference); still alive.
    Busy = 3,
    /// Shutting down after a stop request.
    Stopping = 4,
}

impl ProcessState {
    /// The state for a wire code.
    pub fn from_code(code: u32) -> Option<Self> {
        match code {
            1 => Some(Self::Starting),
            2 => Some(Self::Running),
            3 => Some(Self::Busy),
            4 => Some(Self::Stopping),
            _ => None,
        }
    }
}

/// A liveness beat. Service `<prefix>/heartbeat`; both processes publish on it.
///
/// Layout (`#[repr(C)]`, 40 bytes, no padding):
///
/// | offset | field | type | unit / meaning |
/// |---|---|---|---|
/// | 0 | `schema_version` | u32 | [`SCHEMA_VERSION`] |
/// | 4 | `role` | u32 | [`ProcessRole`] code |
/// | 8 | `pid` | u32 | sender's process id |
/// | 12 | `state` | u32 | [`ProcessState`] code |
/// | 16 | `seq` | u64 | beats sent by this process, from 0 |
/// | 24 | `mission_time_s` | f64 | sender's latest mission time, s |
/// | 32 | `uptime_ms` | u64 | sender's wall time since start, ms |
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("astrea.Heartbeat")]
#[repr(C)]
pub struct Heartbeat {
    /// Must equal [`SCHEMA_VERSION`].
    pub schema_version: u32,
    /// [`ProcessRole`] code.
    pub role: u32,
    /// Sender's pid.
    pub pid: u32,
    /// [`ProcessState`] code.
    pub state: u32,
    /// Beat counter.
    pub seq: u64,
    /// Sender's mission time, s.
    pub mission_time_s: f64,
    /// Sender's uptime, ms.
    pub uptime_ms: u64,
}

impl Heartbeat {
    /// A beat from this process.
    pub fn new(
        role: ProcessRole,
        state: ProcessState,
        seq: u64,
        mission_time_s: f64,
        uptime_ms: u64,
    ) -> Self {
        Self {
            schema_version: SCHEMA_VERSION,
            role: role as u32,
            pid: std::process::id(),
            state: state as u32,
            seq,
            mission_time_s,
            uptime_ms,
        }
    }

    /// The sender's role, if the code is known.
    pub fn role(&self) -> Option<ProcessRole> {
        ProcessRole::from_code(self.role)
    }

    /// The sender's state, if the code is known.
    pub fn state(&self) -> Option<ProcessState> {
        ProcessState::from_code(self.state)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::mem::{offset_of, size_of};

    #[test]
    fn layout_is_pinned() {
        assert_eq!(size_of::<Heartbeat>(), 40);
        assert_eq!(offset_of!(Heartbeat, role), 4);
        assert_eq!(offset_of!(Heartbeat, pid), 8);
        assert_eq!(offset_of!(Heartbeat, state), 12);
        assert_eq!(offset_of!(Heartbeat, seq), 16);
        assert_eq!(offset_of!(Heartbeat, mission_time_s), 24);
        assert_eq!(offset_of!(Heartbeat, uptime_ms), 32);
    }

    #[test]
    fn codes_round_trip() {
        let hb = Heartbeat::new(ProcessRole::Supervisor, ProcessState::Busy, 3, 1.5, 10);
        assert_eq!(hb.role(), Some(ProcessRole::Supervisor));
        assert_eq!(hb.state(), Some(ProcessState::Busy));
        assert_eq!(ProcessRole::from_code(0), None);
        assert_eq!(ProcessState::from_code(9), None);
    }
}
