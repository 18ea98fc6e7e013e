//! The latency model of DESIGN §4 (defined in `ipc-types`, shared with the launcher).

pub use ipc_types::latency::{LatencyModel, LatencyParseError, PAPER_LATENCIES_S};
