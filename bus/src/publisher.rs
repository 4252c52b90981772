//! Typed and raw publishers.

use std::marker::PhantomData;

use comanip_protocol::{Message, Priority, Qos, encode_into};
use zenoh::qos::{CongestionControl, Priority as ZPriority};
use zenoh::{Session, Wait};

use crate::BusError;

pub(crate) fn declare_publisher(
    session: &Session,
    key: String,
    qos: &Qos,
) -> Result<zenoh::pubsub::Publisher<'static>, BusError> {
    let priority = match qos.priority {
        Priority::RealTime => ZPriority::RealTime,
        Priority::InteractiveHigh => ZPriority::InteractiveHigh,
        Priority::DataHigh => ZPriority::DataHigh,
        Priority::Data => ZPriority::Data,
        Priority::Background => ZPriority::Background,
    };
    let congestion = if qos.drop_when_congested {
        CongestionControl::Drop
    } else {
        CongestionControl::Block
    };
    session
        .declare_publisher(key.clone())
        .priority(priority)
        .congestion_control(congestion)
        .express(qos.express)
        .wait()
        .map_err(|e| BusError::Declare {
            what: "publisher",
            key,
            reason: e.to_string(),
        })
}

/// Publishes one stream's messages: validates, encodes into a reused buffer, puts.
pub struct Publisher<M: Message> {
    inner: zenoh::pubsub::Publisher<'static>,
    key: String,
    buffer: Vec<u8>,
    sent: u64,
    _message: PhantomData<fn(M)>,
}

impl<M: Message> std::fmt::Debug for Publisher<M> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Publisher")
            .field("key", &self.key)
            .field("sent", &self.sent)
            .finish()
    }
}

impl<M: Message> Publisher<M> {
    pub(crate) fn new(inner: zenoh::pubsub::Publisher<'static>, key: String) -> Self {
        Self {
            inner,
            key,
            buffer: Vec::with_capacity(256),
            sent: 0,
            _message: PhantomData,
        }
    }

    /// Validates and publishes `message`. An invalid message (a NaN, a bad length) is never sent.
    pub fn put(&mut self, message: &M) -> Result<(), BusError> {
        encode_into(message, &mut self.buffer)?;
        self.inner
            .put(self.buffer.as_slice())
            .wait()
            .map_err(|e| BusError::Put {
                key: self.key.clone(),
                reason: e.to_string(),
            })?;
        self.sent += 1;
        Ok(())
    }

    /// The key expression published on.
    pub fn key(&self) -> &str {
        &self.key
    }

    /// Messages sent so far.
    pub fn sent(&self) -> u64 {
        self.sent
    }
}

/// Publishes raw payloads (already-encoded CDR) on one key, for replay and benchmarks.
pub struct RawPublisher {
    inner: zenoh::pubsub::Publisher<'static>,
    key: String,
}

impl std::fmt::Debug for RawPublisher {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RawPublisher").field("key", &self.key).finish()
    }
}

impl RawPublisher {
    pub(crate) fn new(inner: zenoh::pubsub::Publisher<'static>, key: String) -> Self {
        Self { inner, key }
    }

    /// Publishes `payload` as it is.
    pub fn put(&self, payload: &[u8]) -> Result<(), BusError> {
        self.inner.put(payload).wait().map_err(|e| BusError::Put {
            key: self.key.clone(),
            reason: e.to_string(),
        })
    }

    /// The key expression published on.
    pub fn key(&self) -> &str {
        &self.key
    }
}
