//! Service names under a configurable prefix, and the one place where each service's quality of
//! service is chosen, so that every process opens a service with the same settings.

use iceoryx2::prelude::*;
use iceoryx2::service::builder::publish_subscribe::PublishSubscribeOpenOrCreateError;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory;

use crate::{EpisodeSummary, Heartbeat, LeverDecision, Telemetry};

/// Default prefix of every service name.
pub const DEFAULT_PREFIX: &str = "astrea";

/// A service prefix that cannot be used.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ServicePrefixError {
    /// Empty prefix.
    #[error("the service prefix is empty; use something like \"astrea\"")]
    Empty,
    /// Too long for iceoryx2's service names once a suffix is added.
    #[error("the service prefix {prefix:?} is {len} bytes long; at most {max} are allowed")]
    #[expect(missing_docs)]
    TooLong {
        prefix: String,
        /// Its length in bytes.
        len: usize,
        /// The maximum.
        max: usize,
    },
    /// A character outside `[A-Za-z0-9_.-/]`, or a leading/trailing `/`.
    #[error(
        "the service prefix {prefix:?} may only contain letters, digits, '_', '-', '.' and inner '/'"
    )]
    #[expect(missing_docs)]
    BadCharacter { prefix: String },
}

/// A failure to open or create one of ASTREA's services.
#[derive(Debug, thiserror::Error)]
pub enum ServiceError {
    /// iceoryx2 refused the name (should not happen for a validated prefix).
    #[error("invalid iceoryx2 service name {name:?}: {reason}")]
    Name {
        /// The full service name.
        name: String,
        /// iceoryx2's reason.
        reason: String,
    },
    /// iceoryx2 could not open or create the service, e.g. because a service of the same name
    /// exists with another payload type or incompatible settings (another ASTREA version, or a
    /// stale service: `astrea clean` removes those).
    #[error("cannot open or create iceoryx2 service {name:?}: {source:?}")]
    Open {
        /// The full service name.
        name: String,
        /// iceoryx2's error.
        source: PublishSubscribeOpenOrCreateError,
    },
    /// A publisher or subscriber could not be created on an open service (too many ports:
    /// another process with the same prefix is running, or a dead one was not cleaned up).
    #[error("cannot create a port on iceoryx2 service {name:?}: {reason}")]
    Port {
        /// The full service name.
        name: String,
        /// iceoryx2's error.
        reason: String,
    },
}

/// Longest prefix accepted; iceoryx2 service names are limited in length and we append suffixes.
pub const MAX_PREFIX_BYTES: usize = 64;

/// The names of ASTREA's services under one prefix.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ServiceNames {
    prefix: String,
}

impl ServiceNames {
    /// Validates `prefix` and builds the names under it.
    pub fn new(prefix: &str) -> Result<Self, ServicePrefixError> {
        if prefix.is_empty() {
            return Err(ServicePrefixError::Empty);
        }
        if prefix.len() > MAX_PREFIX_BYTES {
            return Err(ServicePrefixError::TooLong {
                prefix: prefix.to_owned(),
                len: prefix.len(),
                max: MAX_PREFIX_BYTES,
            });
        }
        let ok_chars = prefix
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '.' | '/'));
        if !ok_chars || prefix.starts_with('/') || prefix.ends_with('/') || prefix.contains("//") {
            return Err(ServicePrefixError::BadCharacter {
                prefix: prefix.to_owned(),
            });
        }
        Ok(Self {
            prefix: prefix.to_owned(),
        })
    }

    /// The prefix.
    pub fn prefix(&self) -> &str {
        &self.prefix
    }

    /// `<prefix>/episode-summary`.
    pub fn episode_summary(&self) -> String {
        EPISODE_SUMMARY.full_name(self)
    }

    /// `<prefix>/alpha`.
    pub fn alpha(&self) -> String {
        ALPHA.full_name(self)
    }

    /// `<prefix>/telemetry`.
    pub fn telemetry(&self) -> String {
        TELEMETRY.full_name(self)
    }

    /// `<prefix>/heartbeat`.
    pub fn heartbeat(&self) -> String {
        HEARTBEAT.full_name(self)
    }
}

impl Default for ServiceNames {
    fn default() -> Self {
        Self {
            prefix: DEFAULT_PREFIX.to_owned(),
        }
    }
}

/// Quality of service of one publish/subscribe service.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Qos {
    /// Samples a late or restarted subscriber receives from each publisher's history.
    pub history: usize,
    /// Largest buffer a subscriber may ask for (the oldest sample is dropped on overflow).
    pub max_buffer: usize,
    /// Publishers allowed at once (a restarted process may briefly coexist with its dead self).
    pub max_publishers: usize,
    /// Subscribers allowed at once.
    pub max_subscribers: usize,
}

/// Episode summaries: a history long enough that a restarted supervisor recovers its current
/// window (a 90-minute window holds at most a few hundred episodes of the shortest kind).
pub const EPISODE_SUMMARY_QOS: Qos = Qos {
    history: 1024,
    max_buffer: 1024,
    max_publishers: 4,
    max_subscribers: 8,
};

/// α decisions: a small history, so a restarted controller sees the latest few.
pub const ALPHA_QOS: Qos = Qos {
    history: 8,
    max_buffer: 16,
    max_publishers: 4,
    max_subscribers: 8,
};

/// Telemetry: the latest sample matters; a logger may ask for a deeper buffer.
pub const TELEMETRY_QOS: Qos = Qos {
    history: 1,
    max_buffer: 256,
    max_publishers: 4,
    max_subscribers: 8,
};

/// Heartbeats: both processes publish, the launcher listens.
pub const HEARTBEAT_QOS: Qos = Qos {
    history: 1,
    max_buffer: 16,
    max_publishers: 8,
    max_subscribers: 8,
};

/// Opens (or creates) a service with `qos` (through a [`ServiceSpec`] only, so the name and the
/// QoS always belong together).
fn open<T>(
    node: &Node<ipc::Service>,
    name: &str,
    qos: Qos,
) -> Result<PortFactory<ipc::Service, T, ()>, ServiceError>
where
    T: std::fmt::Debug + ZeroCopySend + 'static,
{
    let service_name: ServiceName = name.try_into().map_err(|e| ServiceError::Name {
        name: name.to_owned(),
        reason: format!("{e:?}"),
    })?;
    node.service_builder(&service_name)
        .publish_subscribe::<T>()
        .history_size(qos.history)
        .subscriber_max_buffer_size(qos.max_buffer)
        .max_publishers(qos.max_publishers)
        .max_subscribers(qos.max_subscribers)
        .enable_safe_overflow(true)
        .open_or_create()
        .map_err(|source| ServiceError::Open {
            name: name.to_owned(),
            source,
        })
}

/// One service, declared once: its name under the prefix, its payload type and its QoS.
/// Publishers, subscribers and [`Inbox`](crate::Inbox)es are made from it, so a port cannot be
/// opened with another service's settings or name, and a subscriber's buffer cannot exceed
/// what the service allows (it is clamped to `qos.max_buffer`).
#[derive(Debug)]
pub struct ServiceSpec<T> {
    /// The name after `<prefix>/`.
    pub name: &'static str,
    /// Its quality of service.
    pub qos: Qos,
    payload: std::marker::PhantomData<fn() -> T>,
}

impl<T> ServiceSpec<T> {
    const fn new(name: &'static str, qos: Qos) -> Self {
        Self {
            name,
            qos,
            payload: std::marker::PhantomData,
        }
    }

    /// `<prefix>/<name>`.
    pub fn full_name(&self, names: &ServiceNames) -> String {
        format!("{}/{}", names.prefix(), self.name)
    }
}

impl<T: std::fmt::Debug + ZeroCopySend + 'static> ServiceSpec<T> {
    /// Opens (or creates) the service under `names`.
    pub fn open(
        &self,
        node: &Node<ipc::Service>,
        names: &ServiceNames,
    ) -> Result<PortFactory<ipc::Service, T, ()>, ServiceError> {
        open(node, &self.full_name(names), self.qos)
    }

    /// A publisher on the service.
    pub fn publisher(
        &self,
        node: &Node<ipc::Service>,
        names: &ServiceNames,
    ) -> Result<iceoryx2::port::publisher::Publisher<ipc::Service, T, ()>, ServiceError> {
        self.open(node, names)?
            .publisher_builder()
            .create()
            .map_err(port_error(self.full_name(names)))
    }

    /// A plain subscriber with a buffer of `buffer` samples (at most the service's
    /// `max_buffer`), for the receivers that only count or wake on samples.
    pub fn subscriber(
        &self,
        node: &Node<ipc::Service>,
        names: &ServiceNames,
        buffer: usize,
    ) -> Result<iceoryx2::port::subscriber::Subscriber<ipc::Service, T, ()>, ServiceError> {
        self.open(node, names)?
            .subscriber_builder()
            .buffer_size(buffer.clamp(1, self.qos.max_buffer))
            .create()
            .map_err(port_error(self.full_name(names)))
    }
}

impl<T: crate::receive::Message> ServiceSpec<T> {
    /// An [`Inbox`](crate::Inbox) on the service, named after it, with a buffer of `buffer`
    /// samples (at most the service's `max_buffer`).
    pub fn inbox(
        &self,
        node: &Node<ipc::Service>,
        names: &ServiceNames,
        buffer: usize,
    ) -> Result<crate::Inbox<T>, ServiceError> {
        Ok(crate::Inbox::new(
            self.subscriber(node, names, buffer)?,
            self.full_name(names),
        ))
    }
}

/// `<prefix>/episode-summary`: controller → supervisor.
pub const EPISODE_SUMMARY: ServiceSpec<EpisodeSummary> =
    ServiceSpec::new("episode-summary", EPISODE_SUMMARY_QOS);
/// `<prefix>/alpha`: supervisor → controller.
pub const ALPHA: ServiceSpec<LeverDecision> = ServiceSpec::new("alpha", ALPHA_QOS);
/// `<prefix>/telemetry`: controller → anyone.
pub const TELEMETRY: ServiceSpec<Telemetry> = ServiceSpec::new("telemetry", TELEMETRY_QOS);
/// `<prefix>/heartbeat`: every process → the launcher.
pub const HEARTBEAT: ServiceSpec<Heartbeat> = ServiceSpec::new("heartbeat", HEARTBEAT_QOS);

/// A subscriber's buffer that keeps every sample the service can hold: a receiver that must
/// miss none (the supervisor's summaries, the controller's decisions, heartbeats).
pub const FULL_BUFFER: usize = usize::MAX;

/// The buffer of a receiver that only watches the latest telemetry (the supervisor's view of
/// the controller's step, the launcher's progress): 16 samples, about a second at the
/// fastest simulated speeds between two drains.
pub const WATCH_BUFFER: usize = 16;

/// Maps a port-creation error of service `name` into [`ServiceError::Port`].
pub fn port_error<E: std::fmt::Debug>(name: String) -> impl FnOnce(E) -> ServiceError {
    move |e| ServiceError::Port {
        name,
        reason: format!("{e:?}"),
    }
}

/// Publishes this process's [`Heartbeat`]s with a running sequence number and uptime.
pub struct HeartbeatPublisher {
    publisher: iceoryx2::port::publisher::Publisher<ipc::Service, Heartbeat, ()>,
    role: crate::ProcessRole,
    seq: u64,
    started: std::time::Instant,
}

impl HeartbeatPublisher {
    /// Opens `<prefix>/heartbeat` and creates a publisher on it.
    pub fn new(
        node: &Node<ipc::Service>,
        names: &ServiceNames,
        role: crate::ProcessRole,
    ) -> Result<Self, ServiceError> {
        let publisher = HEARTBEAT.publisher(node, names)?;
        Ok(Self {
            publisher,
            role,
            seq: 0,
            started: std::time::Instant::now(),
        })
    }

    /// Sends one beat. A failed send is returned, not fatal: liveness is the launcher's concern.
    pub fn beat(
        &mut self,
        state: crate::ProcessState,
        mission_time_s: f64,
    ) -> Result<(), BeatError> {
        let uptime_ms = u64::try_from(self.started.elapsed().as_millis()).unwrap_or(u64::MAX);
        let hb = Heartbeat::new(self.role, state, self.seq, mission_time_s, uptime_ms);
        self.seq += 1;
        self.publisher
            .send_copy(hb)
            .map(|_| ())
            .map_err(|e| BeatError(format!("{e:?}")))
    }
}

/// A heartbeat could not be sent (iceoryx2's reason): the launcher will see the beat missing
/// and, after its timeout, restart the process.
#[derive(Debug, thiserror::Error)]
#[error("iceoryx2 refused the heartbeat: {0}")]
pub struct BeatError(pub String);

/// Removes the resources of every dead iceoryx2 node on this machine (a crashed process that
/// has been reaped). Returns how many dead nodes were cleaned.
pub fn clean_dead_nodes() -> usize {
    let mut cleaned = 0;
    let _ = Node::<ipc::Service>::list(Config::global_config(), |state| {
        if let NodeState::Dead(view) = state
            && view.try_remove_stale_resources().is_ok()
        {
            cleaned += 1;
        }
        CallbackProgression::Continue
    });
    cleaned
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_sit_under_the_prefix() {
        let n = ServiceNames::new("test/run-1").unwrap();
        assert_eq!(n.episode_summary(), "test/run-1/episode-summary");
        assert_eq!(n.alpha(), "test/run-1/alpha");
        assert_eq!(n.telemetry(), "test/run-1/telemetry");
        assert_eq!(n.heartbeat(), "test/run-1/heartbeat");
        assert_eq!(ServiceNames::default().prefix(), "astrea");
    }

    #[test]
    fn bad_prefixes_are_rejected_with_their_cause() {
        assert_eq!(ServiceNames::new(""), Err(ServicePrefixError::Empty));
        assert!(matches!(
            ServiceNames::new(&"a".repeat(65)),
            Err(ServicePrefixError::TooLong { len: 65, .. })
        ));
        for bad in ["/a", "a/", "a//b", "a b", "ä"] {
            assert!(
                matches!(
                    ServiceNames::new(bad),
                    Err(ServicePrefixError::BadCharacter { .. })
                ),
                "{bad:?} accepted"
            );
        }
    }

    #[test]
    fn a_sample_crosses_real_shared_memory() {
        let node = NodeBuilder::new().create::<ipc::Service>().unwrap();
        let names = ServiceNames::new(&format!("ipc-types-test/{}", std::process::id())).unwrap();
        let publisher = EPISODE_SUMMARY.publisher(&node, &names).unwrap();
        let subscriber = EPISODE_SUMMARY.subscriber(&node, &names, 2).unwrap();
        let mut s = EpisodeSummary::empty(11);
        s.iterations = 42;
        publisher.send_copy(s).unwrap();
        let got = subscriber.receive().unwrap().unwrap();
        assert_eq!(*got, s);
    }

    #[test]
    fn a_spec_names_its_service_under_the_prefix_and_bounds_the_buffer() {
        let names = ServiceNames::new(&format!("spec-test/{}", std::process::id())).unwrap();
        assert_eq!(
            ALPHA.full_name(&names),
            format!("spec-test/{}/alpha", std::process::id())
        );
        assert_eq!(TELEMETRY.full_name(&names), names.telemetry());
        let node = NodeBuilder::new().create::<ipc::Service>().unwrap();
        // More than the service allows is clamped to it, so the subscriber still opens.
        let inbox = ALPHA.inbox(&node, &names, FULL_BUFFER).unwrap();
        assert_eq!(inbox.service(), names.alpha());
        assert_eq!(inbox.subscriber().buffer_size(), ALPHA_QOS.max_buffer);
        let watch = TELEMETRY.inbox(&node, &names, WATCH_BUFFER).unwrap();
        assert_eq!(watch.subscriber().buffer_size(), WATCH_BUFFER);
    }
}
