//! The latency model: when an accepted α takes effect in mission time (defined in `child-args`
//! and re-exported by `ipc-types`, shared with the lab).

pub use ipc_types::latency::{LatencyModel, LatencyParseError, PAPER_LATENCIES_S};
