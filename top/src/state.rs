//! What `astrea top` knows about the system: built only from the messages it receives, so a
//! snapshot is what any other subscriber could see. Pure (no I/O), so it is tested with
//! hand-made messages.
//!
//! Decisions' fates are followed from the controller's telemetry: each rise of the
//! `alpha_accepted` or `alpha_rejected` counter settles the oldest pending decision; a
//! rejection's cause is re-derived with the controller's own check
//! (`ipc_types::validate::check_decision`, at the mission time the decision arrived), and an
//! accepted decision is applied at the first step whose α is the decision's (a `keep` at once).

use std::collections::VecDeque;

use ipc_types::validate::{DecisionCheck, check_decision};
use ipc_types::{EpisodeSummary, Heartbeat, LeverDecision, ProcessRole, ProcessState, Telemetry};
use serde::Serialize;

/// How many points of peak and α history are kept.
pub const HISTORY: usize = 240;
/// How many decisions are kept.
pub const DECISIONS: usize = 32;

/// One core.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Core {
    pub online: bool,
    /// Frequency, MHz (0 offline).
    pub freq_mhz: f64,
}

/// The controller's latest telemetry, decoded.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Plant {
    pub mission_time_s: f64,
    /// Control step.
    pub step: u64,
    pub episode: u64,
    /// Step within it.
    pub episode_step: u32,
    /// Cooling down between episodes.
    pub cooling_down: bool,
    /// The hard thermal guard is active.
    pub guard: bool,
    /// Supervised mode.
    pub supervised: bool,
    /// Sensor readings, °C.
    pub sensors_c: Vec<f64>,
    /// Their maximum, °C.
    pub peak_c: f64,
    pub cores: Vec<Core>,
    /// α in use.
    pub alpha: f64,
    /// CPU utilisation efficiency of this step, %.
    pub cpu_util_pct: f64,
    /// Violations so far.
    pub violations: u64,
    /// Guard trips so far.
    pub guard_trips: u64,
    /// Deadline overruns so far.
    pub deadline_overruns: u64,
    /// Decisions accepted so far.
    pub alpha_accepted: u64,
    /// Decisions rejected so far.
    pub alpha_rejected: u64,
    /// Last period, ms.
    pub period_ms: f64,
    /// Worst period, ms.
    pub worst_period_ms: f64,
}

impl Plant {
    fn of(t: &Telemetry) -> Plant {
        let ns = (t.n_sensors as usize).min(t.sensor_temp_c.len());
        let nc = (t.n_cores as usize).min(t.core_freq_khz.len());
        let sensors_c: Vec<f64> = t.sensor_temp_c[..ns]
            .iter()
            .map(|x| f64::from(*x))
            .collect();
        Plant {
            mission_time_s: t.mission_time_s,
            step: t.step,
            episode: t.episode,
            episode_step: t.episode_step,
            cooling_down: t.flags & Telemetry::FLAG_COOLDOWN != 0,
            guard: t.flags & Telemetry::FLAG_GUARD != 0,
            supervised: t.flags & Telemetry::FLAG_SUPERVISED != 0,
            peak_c: sensors_c.iter().copied().fold(f64::NEG_INFINITY, f64::max),
            sensors_c,
            cores: (0..nc)
                .map(|i| Core {
                    online: t.core_online[i] != 0,
                    freq_mhz: f64::from(t.core_freq_khz[i]) / 1000.0,
                })
                .collect(),
            alpha: t.alpha,
            cpu_util_pct: t.cpu_util_pct,
            violations: t.counters.violations,
            guard_trips: t.counters.guard_trips,
            deadline_overruns: t.counters.deadline_overruns,
            alpha_accepted: t.counters.alpha_accepted,
            alpha_rejected: t.counters.alpha_rejected,
            period_ms: f64::from(t.period_ms),
            worst_period_ms: f64::from(t.worst_period_ms),
        }
    }
}

/// The last episode summary.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Episode {
    /// Sequence number.
    pub seq: u64,
    /// Steps.
    pub iterations: u32,
    /// Ended by a violation.
    pub violated: bool,
    /// Peak, °C.
    pub peak_c: f64,
    /// The limit in force, °C.
    pub limit_c: f64,
    /// Danger-zone share, %.
    pub danger_pct: f64,
    /// Mission time it ended, s.
    pub end_s: f64,
}

/// A decision's fate.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "status", rename_all = "lowercase")]
pub enum Fate {
    /// Not yet settled by the controller.
    Pending,
    /// Accepted; waiting for its application time.
    Accepted,
    /// Applied at this mission time.
    Applied {
        /// Mission time, s.
        at_s: f64,
    },
    /// Decided before `astrea top` started watching: its fate is not known here (the α
    /// service keeps the last decisions for late subscribers).
    Earlier,
    Rejected {
        /// Why (the controller's check, re-derived).
        cause: String,
    },
}

/// One α decision.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Decision {
    pub window: u64,
    /// Tool name (or the unknown code).
    pub tool: String,
    /// α.
    pub alpha: f64,
    pub justification: String,
    /// Asked at, mission s.
    pub asked_at_s: f64,
    /// Inference wall time, s.
    pub latency_s: f64,
    /// Inference outlasted its window.
    pub late: bool,
    /// What became of it.
    pub fate: Fate,
    /// The cause the controller's check gives at arrival (None: it passes).
    #[serde(skip)]
    pub check: Option<String>,
}

/// One process as its heartbeats show it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Process {
    /// What its last beat said.
    pub state: Shown,
    pub pid: u32,
    /// Beats seen from it.
    pub seq: u64,
    pub mission_time_s: f64,
    /// Seconds since its last beat (filled in by [`State::snapshot`]).
    pub age_s: f64,
    /// No beat for longer than the launcher's heartbeat timeout.
    pub stale: bool,
    #[serde(skip)]
    last_beat_s: f64,
}

/// Everything shown.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Snapshot {
    /// The services' prefix.
    pub prefix: String,
    /// Latest telemetry.
    pub plant: Option<Plant>,
    /// The limit, °C (from the episode summaries; None until the first).
    pub limit_c: Option<f64>,
    /// Peak history: (mission s, °C).
    pub peak_history: Vec<(f64, f64)>,
    /// α history: (mission s, α).
    pub alpha_history: Vec<(f64, f64)>,
    pub last_episode: Option<Episode>,
    /// Decisions, oldest first.
    pub decisions: Vec<Decision>,
    /// The controller's heartbeats.
    pub controller: Option<Process>,
    /// The supervisor's heartbeats.
    pub supervisor: Option<Process>,
}

/// The state, updated message by message.
#[derive(Debug, Clone)]
pub struct State {
    prefix: String,
    stale_s: f64,
    alpha_min: f64,
    alpha_max: f64,
    window_s: Option<f64>,
    plant: Option<Plant>,
    limit_c: Option<f64>,
    peak_history: VecDeque<(f64, f64)>,
    alpha_history: VecDeque<(f64, f64)>,
    last_episode: Option<Episode>,
    decisions: VecDeque<Decision>,
    last_accepted_window: Option<u64>,
    controller: Option<Process>,
    supervisor: Option<Process>,
}

impl State {
    /// A state for `prefix`; `stale_s` is the launcher's heartbeat timeout, `alpha_bounds` and
    /// `window_s` the controller's settings (for re-deriving a rejection's cause).
    pub fn new(
        prefix: &str,
        stale_s: f64,
        alpha_bounds: (f64, f64),
        window_s: Option<f64>,
    ) -> State {
        State {
            prefix: prefix.to_owned(),
            stale_s,
            alpha_min: alpha_bounds.0,
            alpha_max: alpha_bounds.1,
            window_s,
            plant: None,
            limit_c: None,
            peak_history: VecDeque::new(),
            alpha_history: VecDeque::new(),
            last_episode: None,
            decisions: VecDeque::new(),
            last_accepted_window: None,
            controller: None,
            supervisor: None,
        }
    }

    /// A telemetry sample.
    pub fn telemetry(&mut self, t: &Telemetry) {
        let p = Plant::of(t);
        // A restarted controller starts its counters again: forget the old run's history.
        if let Some(old) = &self.plant
            && (p.step < old.step || p.alpha_accepted < old.alpha_accepted)
        {
            self.peak_history.clear();
            self.alpha_history.clear();
        }
        let (old_acc, old_rej) = self
            .plant
            .as_ref()
            .map_or((p.alpha_accepted, p.alpha_rejected), |o| {
                (o.alpha_accepted, o.alpha_rejected)
            });
        let accepted = p.alpha_accepted.saturating_sub(old_acc);
        let rejected = p.alpha_rejected.saturating_sub(old_rej);
        for _ in 0..accepted {
            if let Some(d) = self.decisions.iter_mut().find(|d| d.fate == Fate::Pending) {
                self.last_accepted_window = Some(d.window);
                d.fate = if d.tool == "keep_alpha" {
                    Fate::Applied {
                        at_s: p.mission_time_s,
                    }
                } else {
                    Fate::Accepted
                };
            }
        }
        for _ in 0..rejected {
            if let Some(d) = self.decisions.iter_mut().find(|d| d.fate == Fate::Pending) {
                d.fate = Fate::Rejected {
                    cause: d
                        .check
                        .clone()
                        .unwrap_or_else(|| "refused by the controller".to_owned()),
                };
            }
        }
        for d in self.decisions.iter_mut() {
            if d.fate == Fate::Accepted && (p.alpha - d.alpha).abs() < 1e-6 {
                d.fate = Fate::Applied {
                    at_s: p.mission_time_s,
                };
            }
        }
        push(
            &mut self.peak_history,
            (p.mission_time_s, p.peak_c),
            HISTORY,
        );
        push(
            &mut self.alpha_history,
            (p.mission_time_s, p.alpha),
            HISTORY,
        );
        self.plant = Some(p);
    }

    /// An episode summary.
    pub fn summary(&mut self, s: &EpisodeSummary) {
        self.limit_c = Some(s.limit_c);
        self.last_episode = Some(Episode {
            seq: s.seq,
            iterations: s.iterations,
            violated: s.terminated(),
            peak_c: s.peak_temp_c,
            limit_c: s.limit_c,
            danger_pct: s.danger_zone_pct,
            end_s: s.mission_time_end_s,
        });
    }

    /// An α decision.
    pub fn decision(&mut self, d: &LeverDecision) {
        let now_s = self
            .plant
            .as_ref()
            .map_or(f64::INFINITY, |p| p.mission_time_s);
        let check = check_decision(
            d,
            &DecisionCheck {
                min: self.alpha_min,
                max: self.alpha_max,
                levers: ipc_types::LeverSet::ALL,
                last_applied_window: self.last_accepted_window,
                now_s,
                window_s: self.window_s,
            },
        )
        .err()
        .map(|e| e.to_string());
        push(
            &mut self.decisions,
            Decision {
                window: d.window_id,
                tool: d
                    .tool()
                    .map_or_else(|| format!("tool {}", d.tool), |t| t.name().to_owned()),
                alpha: d.value,
                justification: d.justification.to_string_lossy(),
                asked_at_s: d.asked_at_s,
                latency_s: d.latency_s,
                late: d.is_late(),
                fate: if self.plant.is_none() {
                    Fate::Earlier
                } else {
                    Fate::Pending
                },
                check,
            },
            DECISIONS,
        );
    }

    /// A heartbeat, at wall time `now_wall_s` (s since `astrea top` started).
    pub fn heartbeat(&mut self, h: &Heartbeat, now_wall_s: f64) {
        let state = h.state().map_or(Shown::Unknown(h.state), Shown::Known);
        let p = Process {
            state,
            pid: h.pid,
            seq: h.seq,
            mission_time_s: h.mission_time_s,
            age_s: 0.0,
            stale: false,
            last_beat_s: now_wall_s,
        };
        match h.role() {
            Some(ProcessRole::Controller) => self.controller = Some(p),
            Some(ProcessRole::Supervisor) => self.supervisor = Some(p),
            None => {}
        }
    }

    /// What is shown at wall time `now_wall_s`.
    pub fn snapshot(&self, now_wall_s: f64) -> Snapshot {
        let aged = |p: &Option<Process>| {
            p.clone().map(|mut p| {
                p.age_s = (now_wall_s - p.last_beat_s).max(0.0);
                p.stale = p.age_s > self.stale_s;
                p
            })
        };
        Snapshot {
            prefix: self.prefix.clone(),
            plant: self.plant.clone(),
            limit_c: self.limit_c,
            peak_history: self.peak_history.iter().copied().collect(),
            alpha_history: self.alpha_history.iter().copied().collect(),
            last_episode: self.last_episode.clone(),
            decisions: self.decisions.iter().cloned().collect(),
            controller: aged(&self.controller),
            supervisor: aged(&self.supervisor),
        }
    }
}

fn push<T>(q: &mut VecDeque<T>, x: T, cap: usize) {
    if q.len() == cap {
        q.pop_front();
    }
    q.push_back(x);
}

/// A process state as a heartbeat carries it: one this build knows, or the code of one it
/// does not (a newer protocol). Shown, and serialised, by the protocol's name (`running`) or
/// as `state <code>`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Shown {
    /// A state of this build's protocol.
    Known(ProcessState),
    /// An unknown state code.
    Unknown(u32),
}

impl Shown {
    /// Running or busy: the process is doing its work.
    pub fn is_working(self) -> bool {
        matches!(
            self,
            Self::Known(ProcessState::Running | ProcessState::Busy)
        )
    }
}

impl std::fmt::Display for Shown {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Known(state) => f.write_str(match state {
                ProcessState::Starting => "starting",
                ProcessState::Running => "running",
                ProcessState::Busy => "busy",
                ProcessState::Stopping => "stopping",
            }),
            Self::Unknown(code) => write!(f, "state {code}"),
        }
    }
}

impl Serialize for Shown {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.collect_str(self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ipc_types::LeverTool;

    fn telemetry(step: u64, alpha: f64, accepted: u64, rejected: u64) -> Telemetry {
        let mut t = Telemetry::empty();
        t.step = step;
        t.mission_time_s = step as f64;
        t.alpha = alpha;
        t.n_sensors = 3;
        t.sensor_temp_c[..3].copy_from_slice(&[50.0, 55.5, 52.0]);
        t.n_cores = 2;
        t.core_online[0] = 1;
        t.core_freq_khz[0] = 1_600_000;
        t.counters.alpha_accepted = accepted;
        t.counters.alpha_rejected = rejected;
        t
    }

    #[test]
    fn decisions_follow_the_controllers_counters_and_alpha() {
        let mut s = State::new("p", 5.0, (0.01, 1.0), Some(60.0));
        // A decision kept by the service from before top started: its fate is unknown.
        s.decision(&LeverDecision::new(LeverTool::Keep, 0.3, 0, 30.0));
        assert_eq!(s.snapshot(0.0).decisions[0].fate, Fate::Earlier);
        s.telemetry(&telemetry(100, 0.3, 0, 0));
        let p = s.snapshot(0.0).plant.unwrap();
        assert_eq!(p.peak_c, 55.5);
        assert_eq!(
            p.cores,
            vec![
                Core {
                    online: true,
                    freq_mhz: 1600.0
                },
                Core {
                    online: false,
                    freq_mhz: 0.0
                }
            ]
        );
        s.decision(
            &LeverDecision::new(LeverTool::Increase, 0.5, 0, 60.0).with_justification("hot"),
        );
        // A tool/α mismatch: the controller will refuse it, and top says why.
        s.decision(&LeverDecision::new(LeverTool::Decrease, 0.9, 1, 100.0));
        assert!(
            s.snapshot(0.0)
                .decisions
                .iter()
                .skip(1)
                .all(|d| d.fate == Fate::Pending)
        );
        s.telemetry(&telemetry(101, 0.3, 1, 0));
        s.telemetry(&telemetry(102, 0.3, 1, 1));
        let d = s.snapshot(0.0).decisions;
        assert_eq!(d[0].fate, Fate::Earlier);
        assert_eq!(d[1].fate, Fate::Accepted);
        assert_eq!(d[1].justification, "hot");
        match &d[2].fate {
            Fate::Rejected { cause } => assert!(cause.contains("outside the range"), "{cause}"),
            other => panic!("{other:?}"),
        }
        // Applied when the controller's α becomes the decision's.
        s.telemetry(&telemetry(150, 0.5, 1, 1));
        assert_eq!(
            s.snapshot(0.0).decisions[1].fate,
            Fate::Applied { at_s: 150.0 }
        );
        assert_eq!(s.snapshot(0.0).alpha_history.last(), Some(&(150.0, 0.5)));
    }

    #[test]
    fn a_state_code_this_build_does_not_know_is_shown_by_its_code_and_not_as_working() {
        let mut s = State::new("p", 5.0, (0.01, 1.0), None);
        let mut hb = Heartbeat::new(ProcessRole::Controller, ProcessState::Running, 1, 0.0, 1);
        s.heartbeat(&hb, 0.0);
        let running = s.snapshot(0.0).controller.unwrap().state;
        assert!(running.is_working());
        assert_eq!(serde_json::to_value(running).unwrap(), "running");
        hb.state = 9;
        s.heartbeat(&hb, 0.0);
        let unknown = s.snapshot(0.0).controller.unwrap().state;
        assert_eq!(unknown, Shown::Unknown(9));
        assert!(!unknown.is_working());
        assert_eq!(serde_json::to_value(unknown).unwrap(), "state 9");
    }

    #[test]
    fn heartbeats_age_and_go_stale_and_a_restart_clears_the_history() {
        let mut s = State::new("p", 5.0, (0.01, 1.0), None);
        s.heartbeat(
            &Heartbeat::new(ProcessRole::Supervisor, ProcessState::Busy, 7, 60.0, 1),
            10.0,
        );
        let sup = s.snapshot(12.0).supervisor.unwrap();
        assert_eq!(
            (sup.state.to_string().as_str(), sup.pid, sup.seq, sup.stale),
            ("busy", std::process::id(), 7, false)
        );
        assert!((sup.age_s - 2.0).abs() < 1e-9);
        assert!(s.snapshot(15.5).supervisor.unwrap().stale);
        assert!(s.snapshot(15.5).controller.is_none());
        s.telemetry(&telemetry(500, 0.3, 0, 0));
        s.telemetry(&telemetry(501, 0.3, 0, 0));
        assert_eq!(s.snapshot(0.0).peak_history.len(), 2);
        s.telemetry(&telemetry(1, 0.3, 0, 0));
        assert_eq!(
            s.snapshot(0.0).peak_history.len(),
            1,
            "a restarted controller"
        );
    }
}
