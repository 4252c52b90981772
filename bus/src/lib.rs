//! Typed Zenoh publish/subscribe for comanip's streams: the one bus layer every service uses.
//!
//! - [`ConnectArgs`]: the connection flags every comanip command shares (`--zenoh-config`, `-m`, `-e`, `-l`, `--cfg`,
//!   `--cell`), as in zenoh's examples, also read from `COMANIP_*` environment variables. The default is an
//!   embedded peer on loopback with multicast scouting off, which connects to a cell router on
//!   `tcp/127.0.0.1:7447` when one runs (`comanip router`) and otherwise talks only within its own process.
//! - [`Bus`]: an open session bound to one cell. [`Bus::publisher`] gives a [`Publisher`] that can only publish
//!   its stream's message type, with the stream's QoS; [`Bus::subscribe`], [`Bus::channel`] and [`Bus::latest`]
//!   decode, validate and count every sample, and drop bad ones without dying ([`SubscriberStats`]).
//! - Liveliness: [`Bus::declare_alive`] puts a token `comanip/<cell>/@alive/<service>` for a running service;
//!   [`Bus::watch_services`] reports services appearing and vanishing; [`Bus::alive_services`] lists them.
//! - ROS 2 mode (`--ros-domain N`, [`ConnectArgs::ros_domain`]): every stream on rmw_zenoh's key for the topic
//!   `/comanip/<cell>/<stream>`, with rmw_zenoh's attachment (already on every sample) and graph tokens for the
//!   session's node and each publisher and subscription, so ROS 2 nodes on rmw_zenoh see the cell.
//! - [`Shutdown`]: the stop flag every service loop checks.
//! - [`bench`]: the bus benchmark behind `comanip bench bus`.
//!
//! ```no_run
//! use comanip_bus::{Bus, ConnectArgs};
//! use comanip_protocol::{ros::WrenchStamped, streams};
//! let bus = Bus::open(&ConnectArgs::default()).unwrap();
//! let _sub = bus.subscribe(&streams::FT_RAW, |sample| println!("{:?}", sample.message.wrench)).unwrap();
//! let mut publisher = bus.publisher(&streams::FT_RAW).unwrap();
//! publisher.put(&WrenchStamped::default()).unwrap();
//! ```
#![deny(missing_docs)]

pub mod bench;
mod config;
mod error;
mod liveliness;
mod publisher;
mod ros;
mod session;
mod shutdown;
mod subscriber;

pub use config::{ConnectArgs, DEFAULT_ROUTER_ENDPOINT, Mode, TX_QUEUE};
pub use error::BusError;
pub use liveliness::{AliveToken, ServiceEvent, ServiceWatcher};
pub use publisher::{ATTACHMENT_LEN, Publisher, RawPublisher, SourceInfo};
pub use session::Bus;
pub use shutdown::Shutdown;
pub use subscriber::{Latest, RawSample, Received, Receiver, StatsSnapshot, SubscriberStats, Subscription};

/// Nanoseconds since the Unix epoch on the wall clock (the receive-time stamp of samples).
pub fn wall_clock_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64)
}
