//! The latency model (when an accepted α takes effect) (defined in `ipc-types`, shared with the launcher).

pub use ipc_types::latency::{LatencyModel, LatencyParseError, PAPER_LATENCIES_S};
