//! The supervisor loop's defined outcomes over real iceoryx2 services, with the test playing the
//! controller (summaries, telemetry with an explicit mission time) under a unique prefix:
//! empty window, late inference without pile-up, wrong schema, restart recovery.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::sync::Arc;
use std::sync::atomic::{AtomicU32, AtomicUsize, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;
use ipc_types::services::{ALPHA, EPISODE_SUMMARY, FULL_BUFFER, HEARTBEAT, TELEMETRY};
use ipc_types::{
    EpisodeSummary, Heartbeat, LeverDecision, ProcessRole, ProcessState, ServiceNames, Telemetry,
};
use llm_supervisor::backend::mock::MockBackend;
use llm_supervisor::backend::{Backend, BackendError, Recommendation};
use llm_supervisor::supervisor::{self, SupervisorConfig, SupervisorReport};
use llm_supervisor::window::WindowStats;
use llm_supervisor::worker::DecisionWorker;

const PATIENCE: Duration = Duration::from_secs(60);

fn prefix(test: &str) -> ServiceNames {
    static N: AtomicU32 = AtomicU32::new(0);
    let p = format!(
        "sup-{test}-{}-{}",
        std::process::id(),
        N.fetch_add(1, Ordering::Relaxed)
    );
    ServiceNames::new(&p).unwrap()
}

/// The test's stand-in for the controller.
struct FakeController {
    node: Node<ipc::Service>,
    summaries: iceoryx2::port::publisher::Publisher<ipc::Service, EpisodeSummary, ()>,
    telemetry: iceoryx2::port::publisher::Publisher<ipc::Service, Telemetry, ()>,
    alpha: iceoryx2::port::subscriber::Subscriber<ipc::Service, LeverDecision, ()>,
    heartbeats: iceoryx2::port::subscriber::Subscriber<ipc::Service, Heartbeat, ()>,
    seq: u64,
}

impl FakeController {
    fn new(names: &ServiceNames) -> Self {
        let node = NodeBuilder::new().create::<ipc::Service>().unwrap();
        let summaries = EPISODE_SUMMARY.publisher(&node, names).unwrap();
        let telemetry = TELEMETRY.publisher(&node, names).unwrap();
        let alpha = ALPHA.subscriber(&node, names, FULL_BUFFER).unwrap();
        let heartbeats = HEARTBEAT.subscriber(&node, names, FULL_BUFFER).unwrap();
        Self {
            node,
            summaries,
            telemetry,
            alpha,
            heartbeats,
            seq: 0,
        }
    }

    fn summary(&mut self, end_s: f64, schema_version: u32) {
        let mut s = EpisodeSummary::empty(self.seq);
        self.seq += 1;
        s.schema_version = schema_version;
        s.mission_time_end_s = end_s;
        s.iterations = 6;
        s.danger_zone_pct = 1.0;
        s.avg_gradient_c_per_step = 0.1;
        s.alpha = 0.3;
        s.limit_c = 60.0;
        self.summaries.send_copy(s).unwrap();
    }

    fn time(&self, mission_time_s: f64) {
        let mut t = Telemetry::empty();
        t.mission_time_s = mission_time_s;
        self.telemetry.send_copy(t).unwrap();
        let _ = self.summaries.update_connections();
    }

    /// Decisions and supervisor heartbeat states received so far.
    fn drain(&self, decisions: &mut Vec<LeverDecision>, states: &mut Vec<ProcessState>) {
        while let Some(d) = self.alpha.receive().unwrap() {
            decisions.push(*d);
        }
        while let Some(h) = self.heartbeats.receive().unwrap() {
            if h.role() == Some(ProcessRole::Supervisor) {
                states.extend(h.state());
            }
        }
    }
}

/// A backend that counts its calls.
struct Counting(Arc<AtomicUsize>, MockBackend);

impl Backend for Counting {
    fn name(&self) -> &'static str {
        "counting"
    }
    fn recommend(&mut self, w: &WindowStats) -> Result<Recommendation, BackendError> {
        self.0.fetch_add(1, Ordering::SeqCst);
        self.1.recommend(w)
    }
}

fn start(
    names: &ServiceNames,
    window_s: f64,
    delay: Duration,
    exit_after: u64,
) -> (Arc<AtomicUsize>, JoinHandle<SupervisorReport>) {
    start_loading(names, window_s, delay, exit_after, Duration::ZERO)
}

/// As [`start`], with a backend that takes `load` to build (a model being loaded).
fn start_loading(
    names: &ServiceNames,
    window_s: f64,
    delay: Duration,
    exit_after: u64,
    load: Duration,
) -> (Arc<AtomicUsize>, JoinHandle<SupervisorReport>) {
    let calls = Arc::new(AtomicUsize::new(0));
    let c = calls.clone();
    let worker = DecisionWorker::start(move |serve| {
        std::thread::sleep(load);
        let mock = MockBackend::parse("moderate:0.3")
            .unwrap()
            .with_delay(delay);
        serve.run(&mut Counting(c, mock));
        Ok(())
    })
    .unwrap();
    let cfg = SupervisorConfig {
        names: names.clone(),
        window_s,
        recover_within_s: window_s / 2.0,
        period: Duration::from_millis(5),
        exit_after_decisions: Some(exit_after),
        startup_wait: Duration::from_millis(100),
    };
    let h = std::thread::spawn(move || supervisor::run(&cfg, "counting", worker).unwrap());
    (calls, h)
}

/// Drives mission time from `t0` in `step_s` steps every 5 ms until the supervisor stops.
fn drive(
    ctl: &mut FakeController,
    h: &JoinHandle<SupervisorReport>,
    t0: f64,
    step_s: f64,
    mut each: impl FnMut(&mut FakeController, f64),
) -> (Vec<LeverDecision>, Vec<ProcessState>) {
    let (mut decisions, mut states) = (Vec::new(), Vec::new());
    let deadline = Instant::now() + PATIENCE;
    let mut t = t0;
    while !h.is_finished() {
        assert!(Instant::now() < deadline, "the supervisor did not finish");
        each(ctl, t);
        ctl.time(t);
        ctl.drain(&mut decisions, &mut states);
        t += step_s;
        let _ = ctl.node.wait(Duration::from_millis(5));
    }
    ctl.drain(&mut decisions, &mut states);
    (decisions, states)
}

#[test]
fn an_empty_window_makes_no_model_call_and_wrong_schema_is_dropped() {
    let names = prefix("empty");
    let mut ctl = FakeController::new(&names);
    let (calls, h) = start(&names, 1.0, Duration::ZERO, 1);
    let (mut bad_sent, mut good_sent) = (false, false);
    // Window 0 (0–1 s) gets only a summary of the wrong schema; window 1 gets a good one.
    let (decisions, _) = drive(&mut ctl, &h, 0.0, 0.02, |c, t| {
        if !bad_sent && t > 0.3 {
            c.summary(0.3, 99);
            bad_sent = true;
        }
        if !good_sent && t > 1.5 {
            c.summary(1.5, ipc_types::SCHEMA_VERSION);
            good_sent = true;
        }
    });
    let report = h.join().unwrap();
    assert_eq!(calls.load(Ordering::SeqCst), 1, "{report:?}");
    assert_eq!(report.empty_windows, 1, "{report:?}");
    assert_eq!(report.wrong_schema, 1, "{report:?}");
    assert_eq!(decisions.len(), 1);
    assert_eq!(decisions[0].window_id, 1);
    assert!(!decisions[0].is_late());
}

#[test]
fn a_late_inference_is_published_late_and_the_newest_window_comes_next() {
    let names = prefix("late");
    let mut ctl = FakeController::new(&names);
    // Windows of 0.2 s of mission time, mission time at wall speed, inference 0.7 s.
    let (calls, h) = start(&names, 0.2, Duration::from_millis(700), 2);
    let started = Instant::now();
    let mut last_window = u64::MAX;
    let (decisions, states) = drive(&mut ctl, &h, 0.0, 0.0, |c, _| {
        let t = started.elapsed().as_secs_f64();
        let w = (t / 0.2) as u64;
        if w != last_window {
            c.summary(t, ipc_types::SCHEMA_VERSION);
            last_window = w;
        }
        c.time(t);
    });
    let report = h.join().unwrap();
    assert_eq!(decisions.len(), 2, "{report:?}");
    assert!(
        decisions.iter().all(LeverDecision::is_late),
        "{decisions:?}"
    );
    assert_eq!(decisions[0].window_id, 0);
    // While the first inference ran, several windows closed: only the newest was decided.
    assert!(decisions[1].window_id >= 2, "{decisions:?}");
    assert!(report.skipped_busy >= 1, "{report:?}");
    assert_eq!(calls.load(Ordering::SeqCst), 2);
    assert_eq!(report.late, 2);
    // The loop kept beating while the model was busy.
    assert!(states.contains(&ProcessState::Busy), "{states:?}");
    assert!(decisions[0].latency_s >= 0.7);
}

#[test]
fn after_a_restart_a_recent_window_is_decided_and_an_older_one_is_lost() {
    let names = prefix("restart");
    let mut ctl = FakeController::new(&names);
    // Before the supervisor (re)starts: episodes in windows 0, 1 and the open window 2, and
    // mission time at 2.2 s.
    for t in [0.2, 0.8, 1.3, 2.1, 2.15] {
        ctl.summary(t, ipc_types::SCHEMA_VERSION);
    }
    ctl.time(2.2);
    let (calls, h) = start(&names, 1.0, Duration::ZERO, 2);
    // The recovered history closes window 0 (ended 1.2 s before start-up: lost) and window 1
    // (0.2 s, within half a window: decided); window 2 closes at 3 s. Mission time advances
    // slowly (1 ms per 5 ms), so start-up sees it well within the bound.
    let (decisions, _) = drive(&mut ctl, &h, 2.2, 0.001, |_, _| {});
    let report = h.join().unwrap();
    let windows: Vec<u64> = decisions.iter().map(|d| d.window_id).collect();
    assert_eq!(windows, [1, 2], "{report:?}");
    assert_eq!(
        (report.lost_windows, report.past_windows),
        (1, 0),
        "{report:?}"
    );
    assert_eq!(calls.load(Ordering::SeqCst), 2);
    // The episodes of the open window were recovered from the history.
    assert_eq!(report.summaries, 5, "{report:?}");
}

/// While the backend loads (here 1.5 s), the supervisor already beats, `Starting`, so that a
/// supervisor stopped or hung while loading its model is caught by the launcher's heartbeat
/// timeout; then `Running`, and decisions as usual.
#[test]
fn the_supervisor_beats_starting_while_its_backend_loads() {
    let names = prefix("loading");
    let mut ctl = FakeController::new(&names);
    let (calls, h) = start_loading(&names, 1.0, Duration::ZERO, 1, Duration::from_millis(1500));
    // Windows closed before the load ended are past (not decided): summaries keep coming.
    let mut next_s = 0.2;
    let (decisions, states) = drive(&mut ctl, &h, 0.0, 0.02, |c, t| {
        if t > next_s {
            c.summary(t, ipc_types::SCHEMA_VERSION);
            next_s += 0.25;
        }
    });
    h.join().unwrap();
    let starting = states
        .iter()
        .take_while(|s| **s == ProcessState::Starting)
        .count();
    // One beat per 5 ms period over 1.5 s: many; at least a few whatever the machine's load.
    assert!(starting >= 3, "{starting} Starting beats before {states:?}");
    assert!(
        states[starting..].contains(&ProcessState::Running),
        "{states:?}"
    );
    assert!(
        !states[starting..].contains(&ProcessState::Starting),
        "{states:?}"
    );
    assert_eq!(calls.load(Ordering::SeqCst), 1);
    assert_eq!(decisions.len(), 1);
}
