//! The controller's iceoryx2 node and ports, opened the same way by the control loop and the
//! skeleton round trip.

use anyhow::Context;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::prelude::*;
use ipc_types::services::{
    ALPHA_QOS, HEARTBEAT_QOS, open_alpha, open_episode_summary, open_heartbeat, open_telemetry,
    port_error,
};
use ipc_types::{
    AlphaDecision, EpisodeSummary, Heartbeat, HeartbeatPublisher, Inbox, ProcessRole, ServiceNames,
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
    pub alpha: Inbox<AlphaDecision>,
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
        let summary = open_episode_summary(&node, names)?
            .publisher_builder()
            .create()
            .map_err(port_error(names.episode_summary()))?;
        let telemetry = open_telemetry(&node, names)?
            .publisher_builder()
            .create()
            .map_err(port_error(names.telemetry()))?;
        let alpha = open_alpha(&node, names)?
            .subscriber_builder()
            .buffer_size(ALPHA_QOS.max_buffer)
            .create()
            .map_err(port_error(names.alpha()))?;
        let heartbeats = open_heartbeat(&node, names)?
            .subscriber_builder()
            .buffer_size(HEARTBEAT_QOS.max_buffer)
            .create()
            .map_err(port_error(names.heartbeat()))?;
        let heartbeat = HeartbeatPublisher::new(&node, names, ProcessRole::Controller)?;
        Ok(Self {
            node,
            summary,
            telemetry,
            alpha: Inbox::new(alpha, names.alpha()),
            heartbeats: Inbox::new(heartbeats, names.heartbeat()),
            heartbeat,
        })
    }
}
