//! comanip's recorder and the tools around its files: record the cell into MCAP, replay, info, recover, plot.
//!
//! - [`record`] / [`run`]: subscribes (raw) to `comanip/<cell>/**` (every stream of
//!   [`comanip_protocol::streams::ALL`]), publishes `recorder/status` (1 Hz, and at once on a write error) and
//!   the token `@alive/recorder`, and writes an MCAP file in the `ros2` profile: one
//!   channel per stream named like its ROS topic `/comanip/<cell>/<stream>`, message encoding `cdr`, schema
//!   `ros2msg` with every dependency, the payload as received, `log_time` the receive time and `publish_time`
//!   the header stamp, zstd chunks closed (and fsynced) at least every second, and the `rosbag2` metadata
//!   record; never over an existing file (a suffix), split by size or duration on request. Zenoh's
//!   callback only enqueues (and counts gaps in each publisher's sequence number as lost); a writer thread
//!   writes. Drops (full queue) are counted and reported, never silent; a write error (ENOSPC, EIO) makes the
//!   recorder unhealthy at once and [`record`] an error.
//!   Samples on keys that name no comanip stream are skipped and counted per key ([`RecordingSummary`]): a
//!   `ros2`-profile channel needs a schema, and replay needs a stream to publish on.
//! - [`Recording`]: the MCAP writer itself, no bus ([`Log`] reads files back, [`info`] tallies them,
//!   [`recover`] rewrites a file cut short by a SIGKILL as a whole one).
//! - [`replay()`]: publishes a file back with its original timing (by log time, scaled by a rate).
//! - [`plot()`]: the paper's figures as PNG (force, mass and damping, belief, velocity spectrum).
//! - [`bench`]: the benchmark behind `comanip bench record`; [`load`]: the synthetic cell load it and the
//!   end-to-end tests publish.
//!
//! ```no_run
//! use comanip_bus::{Bus, ConnectArgs, Shutdown};
//! use comanip_recorder::{Config, record};
//! let bus = Bus::open(&ConnectArgs::default()).unwrap();
//! let shutdown = Shutdown::new();
//! let report = record(&bus, &Config::default(), "run.mcap".as_ref(), &shutdown, Some(std::time::Duration::from_secs(5))).unwrap();
//! println!("{report}");
//! ```
#![deny(missing_docs)]

pub mod bench;
mod config;
mod error;
pub mod load;
mod log;
mod node;
mod out;
mod plot;
mod replay;
mod rosbag2;
pub mod spectrum;
mod stamp;

pub use config::{Compression, Config};
pub use error::Error;
pub use log::{
    ChannelInfo, Log, LogInfo, RECOVER_RECORD_LIMIT, ReadOutcome, RecoverReport, info, peak_rss_bytes,
    recover, recovered_path,
};
pub use node::{RecordReport, RecordedFile, default_file, record, run, split_path};
pub use out::{
    ChannelCount, MESSAGE_ENCODING, PROFILE, Recording, RecordingSummary, SCHEMA_ENCODING, SyncFile, Written,
    create_new_file,
};
pub use plot::{PlotReport, SPLIT_HZ, plot};
pub use replay::{ReplayOptions, ReplayReport, replay};
pub use rosbag2::{TopicCount, serialized_metadata};
pub use stamp::{header_stamp_ns, stamp_ns};
