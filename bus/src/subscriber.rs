//! Typed subscribers that decode, validate, count and drop bad samples without dying.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, PoisonError};

use comanip_protocol::{DecodeError, Message, decode, streams};
use serde::Serialize;
use zenoh::liveliness::LivelinessToken;
use zenoh::{Session, Wait};

use crate::publisher::SourceInfo;
use crate::{BusError, wall_clock_ns};

/// A decoded, validated message and when it arrived.
#[derive(Debug, Clone)]
pub struct Received<M> {
    /// The message.
    pub message: M,
    /// Wall-clock receive time, ns since the Unix epoch.
    pub received_ns: u64,
}

/// A sample as it arrived, undecoded.
#[derive(Debug, Clone)]
pub struct RawSample {
    /// Key expression it was published on.
    pub key: String,
    /// The payload bytes.
    pub payload: Vec<u8>,
    /// Wall-clock receive time, ns since the Unix epoch.
    pub received_ns: u64,
    /// The publisher and its sequence number, from the sample's rmw_zenoh attachment (`None` without one).
    pub source: Option<SourceInfo>,
}

/// Counters of one subscription (or several sharing them). All relaxed atomics: cheap on zenoh's thread.
#[derive(Debug, Default)]
pub struct SubscriberStats {
    received: AtomicU64,
    accepted: AtomicU64,
    dropped_full: AtomicU64,
    rejected: [AtomicU64; 6],
}

/// A copy of [`SubscriberStats`] at one moment.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct StatsSnapshot {
    /// Samples that arrived.
    pub received: u64,
    /// Samples decoded, validated and delivered.
    pub accepted: u64,
    /// Valid samples dropped because the reader's queue was full.
    pub dropped_full: u64,
    /// Samples rejected, any reason.
    pub rejected: u64,
    /// Rejected: shorter than the CDR header.
    pub truncated: u64,
    /// Rejected: too large.
    pub too_large: u64,
    /// Rejected: unknown encapsulation.
    pub encapsulation: u64,
    /// Rejected: body does not match the type.
    pub malformed: u64,
    /// Rejected: bytes after the message.
    pub trailing_bytes: u64,
    /// Rejected: failed validation (NaN, out of range).
    pub invalid: u64,
}

impl SubscriberStats {
    fn reject(&self, error: &DecodeError) {
        let slot = match error {
            DecodeError::Truncated(_) => 0,
            DecodeError::TooLarge(_) => 1,
            DecodeError::Encapsulation(_) => 2,
            DecodeError::Malformed(_) => 3,
            DecodeError::TrailingBytes(_) => 4,
            DecodeError::Invalid(_) => 5,
        };
        self.rejected[slot].fetch_add(1, Ordering::Relaxed);
    }

    /// Current counts.
    pub fn snapshot(&self) -> StatsSnapshot {
        let r = |i: usize| self.rejected[i].load(Ordering::Relaxed);
        StatsSnapshot {
            received: self.received.load(Ordering::Relaxed),
            accepted: self.accepted.load(Ordering::Relaxed),
            dropped_full: self.dropped_full.load(Ordering::Relaxed),
            rejected: (0..6).map(r).sum(),
            truncated: r(0),
            too_large: r(1),
            encapsulation: r(2),
            malformed: r(3),
            trailing_bytes: r(4),
            invalid: r(5),
        }
    }
}

/// Keeps a subscription alive; dropping it undeclares the subscriber.
pub struct Subscription {
    _inner: zenoh::pubsub::Subscriber<()>,
    key: String,
    stats: Arc<SubscriberStats>,
    // In ROS 2 mode, the subscription's graph token.
    _graph: Option<LivelinessToken>,
}

impl std::fmt::Debug for Subscription {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Subscription")
            .field("key", &self.key)
            .field("stats", &self.stats.snapshot())
            .finish()
    }
}

impl Subscription {
    /// The subscription's counters.
    pub fn stats(&self) -> StatsSnapshot {
        self.stats.snapshot()
    }

    /// Shared handle to the counters.
    pub fn stats_handle(&self) -> Arc<SubscriberStats> {
        self.stats.clone()
    }

    /// The key expression subscribed to.
    pub fn key(&self) -> &str {
        &self.key
    }

    pub(crate) fn with_graph_token(mut self, graph: Option<LivelinessToken>) -> Self {
        self._graph = graph;
        self
    }
}

pub(crate) fn typed<M, F>(
    session: &Session,
    key: String,
    stats: Arc<SubscriberStats>,
    callback: F,
) -> Result<Subscription, BusError>
where
    M: Message,
    F: Fn(Received<M>) + Send + Sync + 'static,
{
    let s = stats.clone();
    let inner = session
        .declare_subscriber(key.clone())
        .callback(move |sample| {
            s.received.fetch_add(1, Ordering::Relaxed);
            let payload = sample.payload().to_bytes();
            match decode::<M>(&payload) {
                Ok(message) => {
                    s.accepted.fetch_add(1, Ordering::Relaxed);
                    callback(Received {
                        message,
                        received_ns: wall_clock_ns(),
                    });
                }
                Err(e) => s.reject(&e),
            }
        })
        .wait()
        .map_err(|e| BusError::Declare {
            what: "subscriber",
            key: key.clone(),
            reason: e.to_string(),
        })?;
    Ok(Subscription {
        _inner: inner,
        key,
        stats,
        _graph: None,
    })
}

/// Raw samples on `pattern`; with `plain_keys`, rmw_zenoh topic keys are reported as their comanip key.
pub(crate) fn raw<F>(
    session: &Session,
    pattern: String,
    plain_keys: bool,
    callback: F,
) -> Result<Subscription, BusError>
where
    F: Fn(RawSample) + Send + Sync + 'static,
{
    let stats = Arc::new(SubscriberStats::default());
    let s = stats.clone();
    let inner = session
        .declare_subscriber(pattern.clone())
        .callback(move |sample| {
            s.received.fetch_add(1, Ordering::Relaxed);
            s.accepted.fetch_add(1, Ordering::Relaxed);
            let key = sample.key_expr().as_str();
            let key = if plain_keys {
                streams::plain_key(key).unwrap_or(key)
            } else {
                key
            };
            callback(RawSample {
                key: key.to_owned(),
                payload: sample.payload().to_bytes().into_owned(),
                received_ns: wall_clock_ns(),
                source: sample
                    .attachment()
                    .and_then(|a| SourceInfo::from_attachment(&a.to_bytes())),
            });
        })
        .wait()
        .map_err(|e| BusError::Declare {
            what: "subscriber",
            key: pattern.clone(),
            reason: e.to_string(),
        })?;
    Ok(Subscription {
        _inner: inner,
        key: pattern,
        stats,
        _graph: None,
    })
}

/// A bounded queue of one stream's valid messages.
pub struct Receiver<M> {
    rx: flume::Receiver<Received<M>>,
    subscription: Subscription,
}

impl<M> std::fmt::Debug for Receiver<M> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Receiver")
            .field("subscription", &self.subscription)
            .finish()
    }
}

impl<M> Receiver<M> {
    /// The next message, waiting for it.
    pub fn recv(&self) -> Option<Received<M>> {
        self.rx.recv().ok()
    }

    /// The next message, waiting at most `timeout`.
    pub fn recv_timeout(&self, timeout: std::time::Duration) -> Option<Received<M>> {
        self.rx.recv_timeout(timeout).ok()
    }

    /// The next message if one is queued.
    pub fn try_recv(&self) -> Option<Received<M>> {
        self.rx.try_recv().ok()
    }

    /// The next message, awaiting it (async).
    pub async fn recv_async(&self) -> Option<Received<M>> {
        self.rx.recv_async().await.ok()
    }

    /// The subscription's counters.
    pub fn stats(&self) -> StatsSnapshot {
        self.subscription.stats()
    }

    pub(crate) fn with_graph_token(mut self, graph: Option<LivelinessToken>) -> Self {
        self.subscription._graph = graph;
        self
    }
}

pub(crate) fn channel<M: Message>(
    session: &Session,
    key: String,
    capacity: usize,
) -> Result<Receiver<M>, BusError> {
    let (tx, rx) = flume::bounded(capacity.max(1));
    let stats = Arc::new(SubscriberStats::default());
    let s = stats.clone();
    let subscription = typed::<M, _>(session, key, stats, move |received| {
        if tx.try_send(received).is_err() {
            s.dropped_full.fetch_add(1, Ordering::Relaxed);
        }
    })?;
    Ok(Receiver { rx, subscription })
}

/// The latest valid message of a stream, for loops that only care about the newest sample.
pub struct Latest<M> {
    slot: Arc<Mutex<Option<Received<M>>>>,
    subscription: Subscription,
}

impl<M> std::fmt::Debug for Latest<M> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Latest")
            .field("subscription", &self.subscription)
            .finish()
    }
}

impl<M: Clone> Latest<M> {
    /// A copy of the latest message, if any arrived.
    pub fn get(&self) -> Option<Received<M>> {
        self.slot.lock().unwrap_or_else(PoisonError::into_inner).clone()
    }

    /// Takes the latest message out, leaving the slot empty until the next one.
    pub fn take(&self) -> Option<Received<M>> {
        self.slot.lock().unwrap_or_else(PoisonError::into_inner).take()
    }

    /// The subscription's counters.
    pub fn stats(&self) -> StatsSnapshot {
        self.subscription.stats()
    }

    pub(crate) fn with_graph_token(mut self, graph: Option<LivelinessToken>) -> Self {
        self.subscription._graph = graph;
        self
    }
}

pub(crate) fn latest<M: Message>(session: &Session, key: String) -> Result<Latest<M>, BusError> {
    let slot: Arc<Mutex<Option<Received<M>>>> = Arc::new(Mutex::new(None));
    let s = slot.clone();
    let subscription = typed::<M, _>(
        session,
        key,
        Arc::new(SubscriberStats::default()),
        move |received| {
            *s.lock().unwrap_or_else(PoisonError::into_inner) = Some(received);
        },
    )?;
    Ok(Latest { slot, subscription })
}
