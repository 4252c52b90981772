//! [`Bus`]: a zenoh session bound to one cell.

use std::sync::Arc;

use comanip_protocol::{Message, Stream, StreamInfo, streams};
use zenoh::{Session, Wait};

use crate::publisher::{Publisher, RawPublisher, declare_publisher, source_gid};
use crate::subscriber::{self, Latest, RawSample, Received, Receiver, SubscriberStats, Subscription};
use crate::{BusError, ConnectArgs, Mode};

/// An open zenoh session and the cell whose streams it publishes and subscribes. Cheap to clone; every service
/// of an in-process cell (the demo) shares one.
#[derive(Clone)]
pub struct Bus {
    session: Session,
    cell: Arc<str>,
}

impl std::fmt::Debug for Bus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Bus")
            .field("cell", &self.cell)
            .field("zid", &self.session.zid())
            .finish()
    }
}

impl Bus {
    /// Opens a session as the flags say, as a peer unless they say otherwise.
    pub fn open(args: &ConnectArgs) -> Result<Self, BusError> {
        Self::open_as(args, Mode::Peer)
    }

    /// Opens a session with `default_mode` when neither the config file nor `--mode` sets one.
    pub fn open_as(args: &ConnectArgs, default_mode: Mode) -> Result<Self, BusError> {
        // Validate the cell name before touching the network.
        streams::cell_pattern(args.cell())?;
        let config = args.zenoh_config(default_mode)?;
        let session = zenoh::open(config)
            .wait()
            .map_err(|e| BusError::Open(e.to_string()))?;
        Ok(Self {
            session,
            cell: args.cell().into(),
        })
    }

    /// A bus over an existing session.
    pub fn from_session(session: Session, cell: &str) -> Result<Self, BusError> {
        streams::cell_pattern(cell)?;
        Ok(Self {
            session,
            cell: cell.into(),
        })
    }

    /// The cell name.
    pub fn cell(&self) -> &str {
        &self.cell
    }

    /// The underlying zenoh session, for what this layer does not wrap.
    pub fn session(&self) -> &Session {
        &self.session
    }

    /// The key expression of `stream` in this cell.
    pub fn key<M: Message>(&self, stream: &Stream<M>) -> String {
        // The cell name was checked when the bus was made.
        format!("{}/{}/{}", streams::PREFIX, self.cell, stream.name)
    }

    /// A publisher of `stream`, with the stream's QoS.
    pub fn publisher<M: Message>(&self, stream: &Stream<M>) -> Result<Publisher<M>, BusError> {
        let key = self.key(stream);
        let inner = declare_publisher(&self.session, key.clone(), &stream.qos)?;
        Ok(Publisher::new(inner, key, source_gid(&self.session)))
    }

    /// A publisher of raw payloads on the stream `info` (replay), with its QoS.
    pub fn raw_publisher(&self, info: &StreamInfo) -> Result<RawPublisher, BusError> {
        let key = info.key(&self.cell)?;
        let inner = declare_publisher(&self.session, key.clone(), &info.qos)?;
        Ok(RawPublisher::new(inner, key, source_gid(&self.session)))
    }

    /// Calls `callback` with every valid message of `stream`, on zenoh's thread: keep it short. Invalid samples
    /// are counted in the subscription's stats and dropped.
    pub fn subscribe<M, F>(&self, stream: &Stream<M>, callback: F) -> Result<Subscription, BusError>
    where
        M: Message,
        F: Fn(Received<M>) + Send + Sync + 'static,
    {
        let stats = Arc::new(SubscriberStats::default());
        subscriber::typed(&self.session, self.key(stream), stats, callback)
    }

    /// Like [`Bus::subscribe`], with the caller's stats (several subscriptions may share one).
    pub fn subscribe_with_stats<M, F>(
        &self,
        stream: &Stream<M>,
        stats: Arc<SubscriberStats>,
        callback: F,
    ) -> Result<Subscription, BusError>
    where
        M: Message,
        F: Fn(Received<M>) + Send + Sync + 'static,
    {
        subscriber::typed(&self.session, self.key(stream), stats, callback)
    }

    /// Valid messages of `stream` into a bounded queue of `capacity`; when it is full, new samples are dropped
    /// and counted, so a slow reader never stalls zenoh.
    pub fn channel<M: Message>(&self, stream: &Stream<M>, capacity: usize) -> Result<Receiver<M>, BusError> {
        subscriber::channel(&self.session, self.key(stream), capacity)
    }

    /// The latest valid message of `stream`, kept in a slot the caller polls without blocking.
    pub fn latest<M: Message>(&self, stream: &Stream<M>) -> Result<Latest<M>, BusError> {
        subscriber::latest(&self.session, self.key(stream))
    }

    /// Every sample on key expressions matching `pattern`, undecoded (recorders, echo of any stream).
    pub fn subscribe_raw<F>(&self, pattern: &str, callback: F) -> Result<Subscription, BusError>
    where
        F: Fn(RawSample) + Send + Sync + 'static,
    {
        subscriber::raw(&self.session, pattern.to_owned(), callback)
    }
}
