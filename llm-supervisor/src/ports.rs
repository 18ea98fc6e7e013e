//! The supervisor's iceoryx2 node and ports, opened in two steps: the node and its heartbeat at
//! once ([`StartupPorts`]), so that the process beats `Starting` while its backend loads, and the
//! rest once the backend is ready ([`SupervisorPorts`]), so that a restarted supervisor receives
//! the summary history at that moment, as if it had loaded instantly (a summary buffer filling
//! during a long load would drop the oldest).

use anyhow::Context;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::prelude::*;
use ipc_types::services::{
    ALPHA, EPISODE_SUMMARY, FULL_BUFFER, HEARTBEAT, TELEMETRY, WATCH_BUFFER,
};
use ipc_types::{
    EpisodeSummary, Heartbeat, HeartbeatPublisher, Inbox, LeverDecision, ProcessRole, ServiceNames,
    Telemetry,
};

/// What the supervisor opens before its backend is ready: the node and its own heartbeat.
pub struct StartupPorts {
    /// The node (its `wait` is how SIGTERM/SIGINT are seen).
    pub node: Node<ipc::Service>,
    /// This process's own heartbeat (`Starting` during the load, then `Running` or `Busy`).
    pub heartbeat: HeartbeatPublisher,
}

impl StartupPorts {
    /// Creates the node `llm-supervisor` and this process's heartbeat publisher under `names`.
    pub fn open(names: &ServiceNames) -> anyhow::Result<Self> {
        let node = NodeBuilder::new()
            .name(&"llm-supervisor".try_into().context("node name")?)
            .create::<ipc::Service>()
            .context("cannot create the iceoryx2 node (is /dev/shm writable?)")?;
        let heartbeat = HeartbeatPublisher::new(&node, names, ProcessRole::Supervisor)?;
        Ok(Self { node, heartbeat })
    }

    /// Opens every other port under `names` (call it once the backend is ready).
    pub fn open_rest(self, names: &ServiceNames) -> anyhow::Result<SupervisorPorts> {
        let Self { node, heartbeat } = self;
        let summaries = EPISODE_SUMMARY.inbox(&node, names, FULL_BUFFER)?;
        let decided = ALPHA.inbox(&node, names, FULL_BUFFER)?;
        let alpha = ALPHA.publisher(&node, names)?;
        let telemetry = TELEMETRY.inbox(&node, names, WATCH_BUFFER)?;
        let heartbeats = HEARTBEAT.inbox(&node, names, FULL_BUFFER)?;
        Ok(SupervisorPorts {
            node,
            heartbeat,
            summaries,
            decided,
            alpha,
            telemetry,
            heartbeats,
        })
    }
}

/// Everything the supervisor sends and receives on.
pub struct SupervisorPorts {
    /// The node (its `wait` is how SIGTERM/SIGINT are seen).
    pub node: Node<ipc::Service>,
    /// This process's own heartbeat.
    pub heartbeat: HeartbeatPublisher,
    /// `<prefix>/episode-summary`, every sample kept (samples of another schema version dropped
    /// and counted).
    pub summaries: Inbox<EpisodeSummary>,
    /// `<prefix>/alpha` as received: the windows already decided, by this process or an
    /// earlier incarnation, which are not decided again.
    pub decided: Inbox<LeverDecision>,
    /// `<prefix>/alpha`, where the decisions are published.
    pub alpha: Publisher<ipc::Service, LeverDecision, ()>,
    /// `<prefix>/telemetry`, for the controller's mission time (latest samples only).
    pub telemetry: Inbox<Telemetry>,
    /// `<prefix>/heartbeat`: the controller's beats carry its mission time too.
    pub heartbeats: Inbox<Heartbeat>,
}
