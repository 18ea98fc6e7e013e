//! The only contract between ASTREA's processes: fixed-size, `#[repr(C)]`, heap-free message
//! types sent over iceoryx2 zero-copy publish/subscribe, the service names they travel on, and
//! the checks every receiver applies before trusting one.
//!
//! This crate depends on neither libtorch nor llama.cpp (ARCHITECTURE.md, invariant 2), so the
//! launcher and any tool can read ASTREA's traffic without linking the learner or the model.
//!
//! Every message starts with a `schema_version: u32` equal to [`SCHEMA_VERSION`]; a receiver
//! drops a message with any other version: every receiver takes samples through an
//! [`Inbox`], which drops and counts them (see [`receive`] and [`validate`]). Layouts are pinned by tests in
//! each module and documented byte by byte in `ipc-types/README.md`.
//!
//! ```
//! use ipc_types::{LeverDecision, LeverTool, DecisionCheck, validate::check_decision};
//!
//! let decision = LeverDecision::new(LeverTool::Increase, 0.56, 4, 3600.0)
//!     .with_justification("short episodes, little time near the limit: explore");
//! let check = DecisionCheck::default();
//! let accepted = check_decision(&decision, &check).unwrap();
//! assert_eq!(accepted.value, Some(0.56));
//! ```
#![deny(missing_docs)]

pub mod decision;
#[cfg(feature = "logging")]
pub mod exit;
pub mod fixed_str;
pub mod heartbeat;
/// When an accepted α takes effect (defined in `child-args`, where the command lines that
/// name a latency model are).
pub use child_args::latency;
#[cfg(feature = "logging")]
pub mod logging;
#[cfg(feature = "logging")]
pub mod paths;
pub mod receive;
pub mod services;
pub mod summary;
pub mod telemetry;
#[cfg(feature = "logging")]
pub mod termination;
pub mod validate;

pub use decision::{Lever, LeverDecision, LeverTool, ToolAction};
pub use fixed_str::FixedStr;
pub use heartbeat::{Heartbeat, ProcessRole, ProcessState};
pub use receive::{Inbox, Message, ReceiveError};
pub use services::{HeartbeatPublisher, ServiceError, ServiceNames, ServicePrefixError};
pub use summary::EpisodeSummary;
pub use telemetry::{MAX_CORES, MAX_SENSORS, Telemetry};
pub use validate::{DecisionCheck, DecisionError, LeverSet, SchemaError};

/// Version of every message layout in this crate. Bump it on any change to a field's meaning,
/// type, order or size; receivers drop messages with another version.
pub const SCHEMA_VERSION: u32 = 4;
