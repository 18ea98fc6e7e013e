//! The controller's iceoryx2 node and ports, opened the same way by the control loop and the
//! skeleton round trip.

use anyhow::Context;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::prelude::*;
use ipc_types::services::{ALPHA, EPISODE_SUMMARY, FULL_BUFFER, HEARTBEAT, TELEMETRY};
use ipc_types::{
    EpisodeSummary, Heartbeat, HeartbeatPublisher, Inbox, LeverDecision, ProcessRole, ServiceNames,
    Telemetry,
};

/// Everything the controller sends and receives on.
pub struct ControllerPorts {
    /// The node (its `wait` is how SIGTERM/SIGINT are seen).
    pub node: Node<ipc::Service>,
    /// `<prefix>/episode-summary`.
    pub summary: Publisher<ipc::Service, EpisodeSummary, ()>,
    /// `<prefix>/telemetry`.
    pub telemetry: Publisher<ipc::Service, Telemetry, ()>,
    /// `<prefix>/alpha` (samples of another schema version dropped and counted).
    pub alpha: Inbox<LeverDecision>,
    /// `<prefix>/heartbeat`, to see whether a supervisor is alive.
    pub heartbeats: Inbox<Heartbeat>,
    /// This process's own heartbeat.
    pub heartbeat: HeartbeatPublisher,
}

impl ControllerPorts {
    /// Creates the node `rl-controller` and opens every port under `names`.
    pub fn open(names: &ServiceNames) -> anyhow::Result<Self> {
        let node = NodeBuilder::new()
            .name(&"rl-controller".try_into().context("node name")?)
            .create::<ipc::Service>()
            .context("cannot create the iceoryx2 node (is /dev/shm writable?)")?;
        let summary = EPISODE_SUMMARY.publisher(&node, names)?;
        let telemetry = TELEMETRY.publisher(&node, names)?;
        let alpha = ALPHA.inbox(&node, names, FULL_BUFFER)?;
        let heartbeats = HEARTBEAT.inbox(&node, names, FULL_BUFFER)?;
        let heartbeat = HeartbeatPublisher::new(&node, names, ProcessRole::Controller)?;
        Ok(Self {
            node,
            summary,
            telemetry,
            alpha,
            heartbeats,
            heartbeat,
        })
    }
}
