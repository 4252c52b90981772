//! [`Bus`]: a zenoh session bound to one cell.

use std::sync::Arc;

use comanip_protocol::rmw::EndpointKind;
use comanip_protocol::{Message, Stream, StreamInfo, streams};
use zenoh::liveliness::LivelinessToken;
use zenoh::{Session, Wait};

use crate::publisher::{Alias, Declared, Publisher, RawPublisher, declare_publisher, source_gid};
use crate::ros::RosNode;
use crate::subscriber::{self, Latest, RawSample, Received, Receiver, SubscriberStats, Subscription};
use crate::{BusError, ConnectArgs, Mode};

/// An open zenoh session and the cell whose streams it publishes and subscribes. Cheap to clone; every service
/// of an in-process cell (the demo) shares one.
///
/// In ROS 2 mode ([`ConnectArgs::ros_domain`]) every stream travels on rmw_zenoh's key for the topic
/// `/comanip/<cell>/<stream>` ([`StreamInfo::ros_key`]), the session is a ROS node and each publisher and typed
/// subscription declares its graph token, so ROS 2 tools on rmw_zenoh list, echo and record the cell.
#[derive(Clone)]
pub struct Bus {
    session: Session,
    cell: Arc<str>,
    ros: Option<Arc<RosNode>>,
}

impl std::fmt::Debug for Bus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Bus")
            .field("cell", &self.cell)
            .field("zid", &self.session.zid())
            .field("ros", &self.ros)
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
        // Validate the cell name (and in ROS mode the domain) before touching the network.
        streams::cell_pattern(args.cell())?;
        if let Some(domain) = args.ros_domain {
            comanip_protocol::rmw::check_domain(domain)?;
            streams::check_ros_cell(args.cell())?;
        }
        let config = args.zenoh_config(default_mode)?;
        let session = zenoh::open(config)
            .wait()
            .map_err(|e| BusError::Open(e.to_string()))?;
        // A router routes and publishes nothing of its own: it is no ROS node.
        let router = args.mode.unwrap_or(default_mode) == Mode::Router;
        let ros = match args.ros_domain {
            Some(domain) if !router => Some(Arc::new(RosNode::declare(&session, args.cell(), domain)?)),
            _ => None,
        };
        Ok(Self {
            session,
            cell: args.cell().into(),
            ros,
        })
    }

    /// A bus over an existing session.
    pub fn from_session(session: Session, cell: &str) -> Result<Self, BusError> {
        streams::cell_pattern(cell)?;
        Ok(Self {
            session,
            cell: cell.into(),
            ros: None,
        })
    }

    /// A bus over an existing session in ROS 2 mode on `domain`.
    pub fn from_session_ros(session: Session, cell: &str, domain: u32) -> Result<Self, BusError> {
        streams::cell_pattern(cell)?;
        let ros = RosNode::declare(&session, cell, domain)?;
        Ok(Self {
            session,
            cell: cell.into(),
            ros: Some(Arc::new(ros)),
        })
    }

    /// The ROS domain id in ROS 2 mode, `None` otherwise.
    pub fn ros_domain(&self) -> Option<u32> {
        self.ros.as_ref().map(|r| r.domain())
    }

    /// The ROS node this bus is in ROS 2 mode (namespace `/comanip/<cell>`), `None` otherwise.
    pub fn ros_node(&self) -> Option<&comanip_protocol::rmw::Node> {
        self.ros.as_deref().map(RosNode::node)
    }

    /// The cell name.
    pub fn cell(&self) -> &str {
        &self.cell
    }

    /// The underlying zenoh session, for what this layer does not wrap.
    pub fn session(&self) -> &Session {
        &self.session
    }

    /// The key expression of `stream` in this cell: `comanip/<cell>/<name>`, in ROS 2 mode rmw_zenoh's key
    /// ([`StreamInfo::ros_key`]; a message whose type hash cannot be computed, which the protocol's tests rule
    /// out for every shipped one, keeps the plain key).
    pub fn key<M: Message>(&self, stream: &Stream<M>) -> String {
        self.stream_key(&stream.info())
            .unwrap_or_else(|_| format!("{}/{}/{}", streams::PREFIX, self.cell, stream.name))
    }

    fn stream_key(&self, info: &StreamInfo) -> Result<String, BusError> {
        match &self.ros {
            // The cell name was checked when the bus was made.
            None => Ok(format!("{}/{}/{}", streams::PREFIX, self.cell, info.name)),
            Some(ros) => Ok(info.ros_key(&self.cell, ros.domain())?),
        }
    }

    /// In ROS 2 mode, the graph token of a publisher or subscription of `info`.
    fn graph_token(
        &self,
        info: &StreamInfo,
        kind: EndpointKind,
    ) -> Result<Option<LivelinessToken>, BusError> {
        self.ros
            .as_ref()
            .map(|ros| ros.endpoint(&self.session, info.topic(&self.cell)?, info, kind))
            .transpose()
    }

    /// A publisher of `stream`, with the stream's QoS.
    pub fn publisher<M: Message>(&self, stream: &Stream<M>) -> Result<Publisher<M>, BusError> {
        Ok(Publisher::new(self.declare_publisher(&stream.info())?))
    }

    /// A publisher of raw payloads on the stream `info` (replay), with its QoS.
    pub fn raw_publisher(&self, info: &StreamInfo) -> Result<RawPublisher, BusError> {
        Ok(RawPublisher::new(self.declare_publisher(info)?))
    }

    fn declare_publisher(&self, info: &StreamInfo) -> Result<Declared, BusError> {
        let key = self.stream_key(info)?;
        Ok(Declared {
            inner: declare_publisher(&self.session, key.clone(), &info.qos)?,
            key,
            gid: source_gid(&self.session),
            graph: self.graph_token(info, EndpointKind::Publisher)?,
            alias: self.declare_alias(info)?,
        })
    }

    /// In ROS 2 mode, the publisher and graph token of the stream's alias topic (`/clock` for `sim/clock`).
    fn declare_alias(&self, info: &StreamInfo) -> Result<Option<Alias>, BusError> {
        let (Some(ros), Some(topic)) = (&self.ros, info.ros_alias) else {
            return Ok(None);
        };
        let Some(key) = info.ros_alias_key(ros.domain()) else {
            return Ok(None);
        };
        let key = key?;
        Ok(Some(Alias {
            inner: declare_publisher(&self.session, key, &info.qos)?,
            _graph: ros.endpoint(&self.session, topic.to_owned(), info, EndpointKind::Publisher)?,
        }))
    }

    /// Calls `callback` with every valid message of `stream`, on zenoh's thread: keep it short. Invalid samples
    /// are counted in the subscription's stats and dropped.
    pub fn subscribe<M, F>(&self, stream: &Stream<M>, callback: F) -> Result<Subscription, BusError>
    where
        M: Message,
        F: Fn(Received<M>) + Send + Sync + 'static,
    {
        self.subscribe_with_stats(stream, Arc::new(SubscriberStats::default()), callback)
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
        let info = stream.info();
        let key = self.stream_key(&info)?;
        let graph = self.graph_token(&info, EndpointKind::Subscription)?;
        Ok(subscriber::typed(&self.session, key, stats, callback)?.with_graph_token(graph))
    }

    /// Valid messages of `stream` into a bounded queue of `capacity`; when it is full, new samples are dropped
    /// and counted, so a slow reader never stalls zenoh.
    pub fn channel<M: Message>(&self, stream: &Stream<M>, capacity: usize) -> Result<Receiver<M>, BusError> {
        let info = stream.info();
        let key = self.stream_key(&info)?;
        let graph = self.graph_token(&info, EndpointKind::Subscription)?;
        Ok(subscriber::channel(&self.session, key, capacity)?.with_graph_token(graph))
    }

    /// The latest valid message of `stream`, kept in a slot the caller polls without blocking.
    pub fn latest<M: Message>(&self, stream: &Stream<M>) -> Result<Latest<M>, BusError> {
        let info = stream.info();
        let key = self.stream_key(&info)?;
        let graph = self.graph_token(&info, EndpointKind::Subscription)?;
        Ok(subscriber::latest(&self.session, key)?.with_graph_token(graph))
    }

    /// Every sample on key expressions matching `pattern`, undecoded (recorders, echo of any stream).
    ///
    /// In ROS 2 mode a pattern below `comanip/` matches the same streams on their rmw_zenoh keys
    /// ([`streams::ros_pattern`]), and each sample's [`RawSample::key`] is its plain key `comanip/<cell>/<name>`
    /// again, so a recorder or `comanip echo` works the same in both modes.
    pub fn subscribe_raw<F>(&self, pattern: &str, callback: F) -> Result<Subscription, BusError>
    where
        F: Fn(RawSample) + Send + Sync + 'static,
    {
        let pattern = match &self.ros {
            Some(ros) => streams::ros_pattern(pattern, ros.domain()),
            None => pattern.to_owned(),
        };
        subscriber::raw(&self.session, pattern, self.ros.is_some(), callback)
    }
}
