//! The controller's heartbeat states as the launcher and any client see them: `starting` while
//! it builds the learner, `running` while it controls, `stopping` on the way out.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::process::Command;
use std::time::{Duration, Instant};

use iceoryx2::prelude::*;
use ipc_types::services::{FULL_BUFFER, HEARTBEAT};
use ipc_types::{ProcessRole, ProcessState, ServiceNames};

#[test]
fn the_controller_beats_starting_then_running_then_stopping() {
    let names = ServiceNames::new(&format!("hb-states-{}", std::process::id())).unwrap();
    let node = NodeBuilder::new().create::<ipc::Service>().unwrap();
    let mut inbox = HEARTBEAT.inbox(&node, &names, FULL_BUFFER).unwrap();
    let run = format!(
        "--plant sim --scenario iss --speed 20 --hours 0.005 --log-format json --prefix {}",
        names.prefix()
    );
    let mut child = Command::new(env!("CARGO_BIN_EXE_rl-controller"))
        .args(run.split(' '))
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let mut states: Vec<ProcessState> = Vec::new();
    let deadline = Instant::now() + Duration::from_secs(120);
    let exited = loop {
        while let Some(hb) = inbox.receive().unwrap() {
            if hb.role() == Some(ProcessRole::Controller)
                && let Some(s) = hb.state()
                && states.last() != Some(&s)
            {
                states.push(s);
            }
        }
        if let Some(status) = child.try_wait().unwrap() {
            break status;
        }
        assert!(Instant::now() < deadline, "the controller did not finish");
        std::thread::sleep(Duration::from_millis(1));
    };
    while let Some(hb) = inbox.receive().unwrap() {
        if let Some(s) = hb.state().filter(|s| states.last() != Some(s)) {
            states.push(s);
        }
    }
    assert!(exited.success());
    assert_eq!(
        states,
        [
            ProcessState::Starting,
            ProcessState::Running,
            ProcessState::Stopping
        ]
    );
}
