//! Typed receive: every ASTREA receiver takes samples through an [`Inbox`], which drops and
//! counts samples of another schema version (ARCHITECTURE.md, invariant 7), so that no
//! receiver can forget the check.
//!
//! ```no_run
//! use iceoryx2::prelude::*;
//! use ipc_types::{ServiceNames, services::{TELEMETRY, WATCH_BUFFER}};
//!
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let node = NodeBuilder::new().create::<ipc::Service>()?;
//! let names = ServiceNames::default();
//! let mut inbox = TELEMETRY.inbox(&node, &names, WATCH_BUFFER)?;
//! while let Some(t) = inbox.receive()? {
//!     println!("step {} at {} s", t.step, t.mission_time_s);
//! }
//! println!("{} samples of another schema version dropped", inbox.wrong_schema());
//! # Ok(())
//! # }
//! ```

use std::fmt::Debug;

use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;

use crate::validate::{SchemaError, check_schema};
use crate::{EpisodeSummary, Heartbeat, LeverDecision, Telemetry};

/// A message type of this crate: it carries its schema version.
pub trait Message: Copy + Debug + ZeroCopySend + 'static {
    /// The schema version in this sample.
    fn schema_version(&self) -> u32;
}

macro_rules! message {
    ($($t:ty),*) => {$(
        impl Message for $t {
            fn schema_version(&self) -> u32 {
                self.schema_version
            }
        }
    )*};
}
message!(LeverDecision, EpisodeSummary, Heartbeat, Telemetry);

/// Receiving failed in iceoryx2 itself (not a bad message: those are dropped and counted).
#[derive(Debug, thiserror::Error)]
#[error("receiving from {service}: {reason}")]
#[expect(missing_docs)]
pub struct ReceiveError {
    pub service: String,
    /// iceoryx2's error.
    pub reason: String,
}

/// A subscriber that hands out only samples of this build's schema version.
pub struct Inbox<T: Message> {
    subscriber: Subscriber<ipc::Service, T, ()>,
    service: String,
    wrong_schema: u64,
    last_wrong: Option<SchemaError>,
}

impl<T: Message> Inbox<T> {
    /// Wraps `subscriber` of the service `service` (its name, for errors).
    pub(crate) fn new(subscriber: Subscriber<ipc::Service, T, ()>, service: String) -> Self {
        Self {
            subscriber,
            service,
            wrong_schema: 0,
            last_wrong: None,
        }
    }

    /// The next sample of this schema version, without blocking; `None` when there is none.
    /// Samples of another version are dropped and counted ([`Inbox::wrong_schema`]).
    pub fn receive(&mut self) -> Result<Option<T>, ReceiveError> {
        loop {
            let sample = self.subscriber.receive().map_err(|e| ReceiveError {
                service: self.service.clone(),
                reason: format!("{e:?}"),
            })?;
            let Some(sample) = sample else {
                return Ok(None);
            };
            let message = *sample;
            match check_schema(message.schema_version()) {
                Ok(()) => return Ok(Some(message)),
                Err(e) => {
                    self.wrong_schema += 1;
                    self.last_wrong = Some(e);
                }
            }
        }
    }

    /// Samples dropped so far for another schema version.
    pub fn wrong_schema(&self) -> u64 {
        self.wrong_schema
    }

    /// Why the last dropped sample was dropped, if any was.
    pub fn last_wrong_schema(&self) -> Option<SchemaError> {
        self.last_wrong
    }

    /// The service's name.
    pub fn service(&self) -> &str {
        &self.service
    }

    /// The subscriber underneath (for `update_connections` and the like).
    pub fn subscriber(&self) -> &Subscriber<ipc::Service, T, ()> {
        &self.subscriber
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::services::{FULL_BUFFER, TELEMETRY};
    use crate::{SCHEMA_VERSION, ServiceNames};

    #[test]
    fn samples_of_another_schema_are_dropped_and_counted() {
        let names = ServiceNames::new(&format!("inbox-test-{}", std::process::id())).unwrap();
        let node = NodeBuilder::new().create::<ipc::Service>().unwrap();
        let publisher = TELEMETRY.publisher(&node, &names).unwrap();
        let mut inbox = TELEMETRY.inbox(&node, &names, FULL_BUFFER).unwrap();
        let mut good = Telemetry::empty();
        good.step = 7;
        let mut bad = good;
        bad.schema_version = SCHEMA_VERSION + 1;
        bad.step = 8;
        publisher.send_copy(bad).unwrap();
        publisher.send_copy(good).unwrap();
        let got = inbox.receive().unwrap().map(|t| t.step);
        assert_eq!(got, Some(7));
        assert_eq!(inbox.receive().unwrap().map(|t| t.step), None);
        assert_eq!(inbox.wrong_schema(), 1);
        assert_eq!(
            inbox.last_wrong_schema().map(|e| e.found),
            Some(SCHEMA_VERSION + 1)
        );
    }
}
