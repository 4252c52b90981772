//! Typed and raw publishers. Every publication carries rmw_zenoh's attachment ([`SourceInfo`]): a sequence
//! number counting up by one per publisher, the source time and the publisher's GID, so a subscriber (the
//! recorder) counts the messages lost on the way. (zenoh's own `SourceInfo` is an unstable API in 1.10 and
//! a plain publisher sends none, so the sequence travels in the attachment, as rmw_zenoh sends it.)

use std::marker::PhantomData;
use std::sync::atomic::{AtomicU32, Ordering};

use comanip_protocol::{Message, Priority, Qos, encode_into};
use zenoh::liveliness::LivelinessToken;
use zenoh::qos::{CongestionControl, Priority as ZPriority};
use zenoh::{Session, Wait};

use crate::{BusError, wall_clock_ns};

/// Length of rmw_zenoh's attachment: i64 sequence number, i64 source timestamp (ns), the GID's length (16) and
/// the 16-byte GID, in zenoh-ext serialization (little endian, the array prefixed by its LEB128 length).
pub const ATTACHMENT_LEN: usize = 33;

/// Who published a sample and its place in that publisher's sequence: rmw_zenoh's attachment.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct SourceInfo {
    /// The publisher's global id: its session's zenoh id with the publisher's number in the session mixed into
    /// the last four bytes.
    pub gid: [u8; 16],
    /// Counts up by one per publication of this publisher, from 1.
    pub sequence: i64,
    /// Wall-clock time of the publication, ns since the Unix epoch.
    pub source_timestamp_ns: i64,
}

impl SourceInfo {
    /// The attachment bytes.
    pub fn to_attachment(&self) -> [u8; ATTACHMENT_LEN] {
        let mut out = [0u8; ATTACHMENT_LEN];
        out[..8].copy_from_slice(&self.sequence.to_le_bytes());
        out[8..16].copy_from_slice(&self.source_timestamp_ns.to_le_bytes());
        out[16] = 16;
        out[17..].copy_from_slice(&self.gid);
        out
    }

    /// Reads an attachment; `None` when it is not rmw_zenoh's (wrong length or GID length).
    pub fn from_attachment(bytes: &[u8]) -> Option<Self> {
        if bytes.len() != ATTACHMENT_LEN || bytes[16] != 16 {
            return None;
        }
        let mut seq = [0u8; 8];
        seq.copy_from_slice(&bytes[..8]);
        let mut ts = [0u8; 8];
        ts.copy_from_slice(&bytes[8..16]);
        let mut gid = [0u8; 16];
        gid.copy_from_slice(&bytes[17..]);
        Some(Self {
            gid,
            sequence: i64::from_le_bytes(seq),
            source_timestamp_ns: i64::from_le_bytes(ts),
        })
    }
}

/// A fresh GID for a publisher of `session`: the session's zenoh id, its last four bytes mixed with a number
/// counting this process's publishers.
pub(crate) fn source_gid(session: &Session) -> [u8; 16] {
    static NEXT: AtomicU32 = AtomicU32::new(1);
    let mut gid = session.zid().to_le_bytes();
    let n = NEXT.fetch_add(1, Ordering::Relaxed).to_le_bytes();
    for (g, b) in gid[12..].iter_mut().zip(n) {
        *g ^= b;
    }
    gid
}

/// The next attachment of a publisher with `gid` whose last sequence number was `*sequence`.
fn next_attachment(gid: [u8; 16], sequence: &mut i64) -> [u8; ATTACHMENT_LEN] {
    *sequence += 1;
    SourceInfo {
        gid,
        sequence: *sequence,
        source_timestamp_ns: i64::try_from(wall_clock_ns()).unwrap_or(i64::MAX),
    }
    .to_attachment()
}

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

/// A declared zenoh publisher, its key, its GID and, in ROS 2 mode, its graph token and alias.
pub(crate) struct Declared {
    pub(crate) inner: zenoh::pubsub::Publisher<'static>,
    pub(crate) key: String,
    pub(crate) gid: [u8; 16],
    pub(crate) graph: Option<LivelinessToken>,
    pub(crate) alias: Option<Alias>,
}

/// In ROS 2 mode, the second topic a stream is published on (`sim/clock` as `/clock`), with its graph token;
/// each sample goes out on it too, with the same attachment.
pub(crate) struct Alias {
    pub(crate) inner: zenoh::pubsub::Publisher<'static>,
    pub(crate) _graph: LivelinessToken,
}

/// Puts `payload` with `attachment` on `inner` and, when there is one, on the alias.
fn put_with_alias(
    inner: &zenoh::pubsub::Publisher<'static>,
    alias: Option<&Alias>,
    key: &str,
    payload: &[u8],
    attachment: [u8; ATTACHMENT_LEN],
) -> Result<(), BusError> {
    let failed = |e: zenoh::Error| BusError::Put {
        key: key.to_owned(),
        reason: e.to_string(),
    };
    inner.put(payload).attachment(attachment).wait().map_err(failed)?;
    if let Some(alias) = alias {
        alias
            .inner
            .put(payload)
            .attachment(attachment)
            .wait()
            .map_err(failed)?;
    }
    Ok(())
}

/// Publishes one stream's messages: validates, encodes into a reused buffer, puts.
pub struct Publisher<M: Message> {
    inner: zenoh::pubsub::Publisher<'static>,
    key: String,
    buffer: Vec<u8>,
    sent: u64,
    gid: [u8; 16],
    sequence: i64,
    // In ROS 2 mode, the publisher's graph token: it leaves the graph when the publisher is dropped.
    _graph: Option<LivelinessToken>,
    alias: Option<Alias>,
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
    pub(crate) fn new(declared: Declared) -> Self {
        Self {
            inner: declared.inner,
            key: declared.key,
            buffer: Vec::with_capacity(256),
            sent: 0,
            gid: declared.gid,
            sequence: 0,
            _graph: declared.graph,
            alias: declared.alias,
            _message: PhantomData,
        }
    }

    /// Validates and publishes `message`. An invalid message (a NaN, a bad length) is never sent.
    pub fn put(&mut self, message: &M) -> Result<(), BusError> {
        encode_into(message, &mut self.buffer)?;
        let attachment = next_attachment(self.gid, &mut self.sequence);
        put_with_alias(
            &self.inner,
            self.alias.as_ref(),
            &self.key,
            &self.buffer,
            attachment,
        )?;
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

    /// The GID in this publisher's attachments ([`SourceInfo::gid`]), so a subscriber can tell its samples.
    pub fn gid(&self) -> [u8; 16] {
        self.gid
    }
}

/// Publishes raw payloads (already-encoded CDR) on one key, for replay and benchmarks.
pub struct RawPublisher {
    inner: zenoh::pubsub::Publisher<'static>,
    key: String,
    gid: [u8; 16],
    // Raw publishers are shared across threads (a pong answered from zenoh's callback): `put` takes `&self`.
    sequence: std::sync::atomic::AtomicI64,
    _graph: Option<LivelinessToken>,
    alias: Option<Alias>,
}

impl std::fmt::Debug for RawPublisher {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RawPublisher").field("key", &self.key).finish()
    }
}

impl RawPublisher {
    pub(crate) fn new(declared: Declared) -> Self {
        Self {
            inner: declared.inner,
            key: declared.key,
            gid: declared.gid,
            sequence: std::sync::atomic::AtomicI64::new(0),
            _graph: declared.graph,
            alias: declared.alias,
        }
    }

    /// Publishes `payload` as it is.
    pub fn put(&self, payload: &[u8]) -> Result<(), BusError> {
        let mut sequence = self.sequence.fetch_add(1, Ordering::Relaxed);
        let attachment = next_attachment(self.gid, &mut sequence);
        put_with_alias(&self.inner, self.alias.as_ref(), &self.key, payload, attachment)
    }

    /// The key expression published on.
    pub fn key(&self) -> &str {
        &self.key
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_attachment_round_trips_and_refuses_other_bytes() {
        let info = SourceInfo {
            gid: [7; 16],
            sequence: 42,
            source_timestamp_ns: -3,
        };
        let bytes = info.to_attachment();
        assert_eq!(&bytes[..8], &42i64.to_le_bytes());
        assert_eq!(bytes[16], 16);
        assert_eq!(SourceInfo::from_attachment(&bytes), Some(info));
        assert_eq!(SourceInfo::from_attachment(&bytes[..32]), None);
        let mut bad = bytes;
        bad[16] = 15;
        assert_eq!(SourceInfo::from_attachment(&bad), None);
        let mut seq = 0;
        let a = next_attachment([1; 16], &mut seq);
        let b = next_attachment([1; 16], &mut seq);
        assert_eq!(SourceInfo::from_attachment(&a).map(|s| s.sequence), Some(1));
        assert_eq!(SourceInfo::from_attachment(&b).map(|s| s.sequence), Some(2));
    }
}
