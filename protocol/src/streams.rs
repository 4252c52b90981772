//! Every stream of a comanip cell: its key expression `comanip/<cell>/<name>`, message type, rate and QoS.
//!
//! This module is the one place that names streams. Each is a typed [`Stream`] constant, so
//! `bus.publisher(&streams::FT_RAW)` can only publish [`WrenchStamped`] and a subscriber of the same constant
//! can only decode one. [`ALL`] lists them untyped, for `comanip topics`, `comanip echo` and the recorder.

use std::marker::PhantomData;

use serde::Serialize;
use thiserror::Error;

use crate::msgs::{
    Belief, DriverStatus, Ergonomics, ImpedancePlan, RecorderStatus, RobotCommand, RobotState, SensingStatus,
    SimTruth, TareRequest,
};
use crate::rmw::{self, BadDomain, BadRosName};
use crate::ros::{Clock, TfMessage, WrenchStamped};
use crate::{DecodeError, Message, TypeDescriptionError, decode};

/// First chunk of every comanip key expression.
pub const PREFIX: &str = "comanip";
/// Cell name used when none is configured.
pub const DEFAULT_CELL: &str = "cell1";

/// Zenoh's message priorities, highest first (mapped one to one onto `zenoh::qos::Priority`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Priority {
    /// Robot commands.
    RealTime,
    /// Impedance plans.
    InteractiveHigh,
    /// Sensor streams.
    DataHigh,
    /// Everything else.
    Data,
    /// Bulk data (logs, replays).
    Background,
}

/// How a stream is delivered.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct Qos {
    /// Priority on the wire.
    pub priority: Priority,
    /// Zenoh's express flag: each message goes out in a transmit batch of its own. False for the 1 kHz streams:
    /// zenoh batches only while the link is busy, so an idle link sends them at once anyway, whereas a burst of
    /// express messages (one tick of six sensor streams) needs one of the priority's few batches each and drops
    /// the rest when the transmit thread is late. Measured over loopback on a loaded 2-core machine, 8 streams at
    /// 1 kHz for 30 s: express lost 3 % of the samples (p99 latency 3.9 ms); batched lost none (p99 2.9 ms).
    pub express: bool,
    /// Drop a sample rather than block the publisher when the network is congested. True for every stream
    /// whose next sample supersedes this one, so a slow link never stalls a control loop.
    pub drop_when_congested: bool,
}

/// A stream's key name is malformed or the cell name is not a single plain key chunk.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
#[error("cell name `{0}` must be non-empty and use only ASCII letters, digits, `_` and `-`")]
pub struct BadCellName(pub String);

/// Why a stream has no ROS 2 key expression in a cell.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum RosKeyError {
    /// The cell name is no ROS 2 name.
    #[error(transparent)]
    Name(#[from] BadRosName),
    /// The domain id is out of range.
    #[error(transparent)]
    Domain(#[from] BadDomain),
    /// The message's `.msg` text has no type description (a bug in `protocol/msg/`).
    #[error("no type hash: {0}")]
    Type(#[from] TypeDescriptionError),
}

/// A typed stream: key name, message type, nominal rate and QoS.
#[derive(Debug)]
pub struct Stream<M: Message> {
    /// Key name below `comanip/<cell>/`, such as `ft/raw`.
    pub name: &'static str,
    /// Nominal publication rate, Hz (0 for event streams).
    pub rate_hz: f64,
    /// Delivery.
    pub qos: Qos,
    /// What the stream carries and who publishes it.
    pub description: &'static str,
    /// In ROS 2 mode, the absolute ROS topic this stream is published on as well (`sim/clock` as `/clock`).
    pub ros_alias: Option<&'static str>,
    _message: PhantomData<fn() -> M>,
}

impl<M: Message> Stream<M> {
    const fn new(name: &'static str, rate_hz: f64, qos: Qos, description: &'static str) -> Self {
        Self {
            name,
            rate_hz,
            qos,
            description,
            ros_alias: None,
            _message: PhantomData,
        }
    }

    const fn with_ros_alias(mut self, topic: &'static str) -> Self {
        self.ros_alias = Some(topic);
        self
    }

    /// The key expression of this stream in `cell`: `comanip/<cell>/<name>`.
    pub fn key(&self, cell: &str) -> Result<String, BadCellName> {
        check_cell(cell)?;
        Ok(format!("{PREFIX}/{cell}/{}", self.name))
    }

    /// The ROS 2 topic name of this stream (`/comanip/<cell>/<name>`), used as MCAP channel name.
    pub fn topic(&self, cell: &str) -> Result<String, BadCellName> {
        Ok(format!("/{}", self.key(cell)?))
    }

    /// The key expression rmw_zenoh uses for this stream's topic in ROS domain `domain` (see
    /// [`StreamInfo::ros_key`]).
    pub fn ros_key(&self, cell: &str, domain: u32) -> Result<String, RosKeyError> {
        self.info().ros_key(cell, domain)
    }

    /// The untyped description of this stream.
    pub const fn info(&self) -> StreamInfo {
        StreamInfo {
            name: self.name,
            rate_hz: self.rate_hz,
            qos: self.qos,
            description: self.description,
            ros_alias: self.ros_alias,
            def: M::DEF,
            decode_json: decode_json::<M>,
            encode_json: encode_json::<M>,
        }
    }
}

/// A stream without its static type: what tools that handle every stream (echo, record, topics) need.
#[derive(Debug, Clone, Copy)]
pub struct StreamInfo {
    /// Key name below `comanip/<cell>/`.
    pub name: &'static str,
    /// Nominal rate, Hz (0 for event streams).
    pub rate_hz: f64,
    /// Delivery.
    pub qos: Qos,
    /// What it carries.
    pub description: &'static str,
    /// In ROS 2 mode, the absolute ROS topic it is published on as well ([`Stream::ros_alias`]).
    pub ros_alias: Option<&'static str>,
    /// Message definition (type name and schema).
    pub def: &'static crate::MsgDef,
    /// Decodes and validates a payload of this stream into JSON.
    pub decode_json: fn(&[u8]) -> Result<serde_json::Value, DecodeError>,
    /// Builds a message of this stream from JSON (missing fields are errors), validates and encodes it.
    pub encode_json: fn(&serde_json::Value) -> Result<Vec<u8>, DecodeError>,
}

impl StreamInfo {
    /// The key expression in `cell`.
    pub fn key(&self, cell: &str) -> Result<String, BadCellName> {
        check_cell(cell)?;
        Ok(format!("{PREFIX}/{cell}/{}", self.name))
    }

    /// The ROS 2 topic name, `/comanip/<cell>/<name>`.
    pub fn topic(&self, cell: &str) -> Result<String, BadCellName> {
        Ok(format!("/{}", self.key(cell)?))
    }

    /// Full ROS 2 type name of the message.
    pub fn type_name(&self) -> &'static str {
        self.def.name
    }

    /// The key expression rmw_zenoh uses for this stream's topic `/comanip/<cell>/<name>` in ROS domain
    /// `domain`: `<domain>/comanip/<cell>/<name>/<pkg>::msg::dds_::<Type>_/RIHS01_<hash>` (rmw_zenoh_cpp,
    /// `TopicInfo`: the topic without its leading `/`, the DDS type name, the RIHS01 type hash). The cell name
    /// must be a ROS 2 name ([`check_ros_cell`]).
    pub fn ros_key(&self, cell: &str, domain: u32) -> Result<String, RosKeyError> {
        check_ros_cell(cell)?;
        self.ros_topic_key(&format!("{PREFIX}/{cell}/{}", self.name), domain)
    }

    /// In ROS 2 mode, the rmw_zenoh key of the stream's alias topic ([`StreamInfo::ros_alias`]), `None` for a
    /// stream without one: `<domain>/clock/rosgraph_msgs::msg::dds_::Clock_/RIHS01_<hash>` for `sim/clock`.
    pub fn ros_alias_key(&self, domain: u32) -> Option<Result<String, RosKeyError>> {
        let topic = self.ros_alias?;
        Some(self.ros_topic_key(topic, domain))
    }

    fn ros_topic_key(&self, topic: &str, domain: u32) -> Result<String, RosKeyError> {
        rmw::check_domain(domain)?;
        let hash = self.def.type_hash()?;
        Ok(format!(
            "{domain}/{}/{}/{hash}",
            topic.trim_matches('/'),
            self.def.dds_type_name()
        ))
    }
}

/// Checks that `cell` can name a ROS 2 namespace token (no `-`, no leading digit), as the ROS mode needs.
pub fn check_ros_cell(cell: &str) -> Result<(), RosKeyError> {
    check_cell(cell).map_err(|_| BadRosName {
        what: "cell name",
        name: cell.to_owned(),
    })?;
    Ok(rmw::check_name("cell name", cell)?)
}

/// The key expression that matches in ROS domain `domain` what `pattern` (below `comanip/`) matches outside
/// it: `<domain>/<pattern>`, with `/*/*` for the type and hash chunks unless it already ends in `**`. Any other
/// pattern (already a ROS key) is returned as it is.
pub fn ros_pattern(pattern: &str, domain: u32) -> String {
    if !pattern.starts_with(PREFIX) || pattern.as_bytes().get(PREFIX.len()) != Some(&b'/') {
        pattern.to_owned()
    } else if pattern.ends_with("**") {
        format!("{domain}/{pattern}")
    } else {
        format!("{domain}/{pattern}/*/*")
    }
}

/// The comanip key `comanip/<cell>/<name>` of an rmw_zenoh topic key
/// `<domain>/comanip/<cell>/<name>/<dds type>/RIHS01_<hash>`; `None` for a key of any other form.
pub fn plain_key(ros_key: &str) -> Option<&str> {
    let (domain, rest) = ros_key.split_once('/')?;
    domain.parse::<u32>().ok()?;
    if !rest.starts_with(PREFIX) || rest.as_bytes().get(PREFIX.len()) != Some(&b'/') {
        return None;
    }
    let (rest, hash) = rest.rsplit_once('/')?;
    let (rest, dds_type) = rest.rsplit_once('/')?;
    (hash.starts_with("RIHS01_") && dds_type.contains("::msg::dds_::")).then_some(rest)
}

fn decode_json<M: Message>(payload: &[u8]) -> Result<serde_json::Value, DecodeError> {
    let message: M = decode(payload)?;
    serde_json::to_value(&message).map_err(|e| DecodeError::Malformed(e.to_string()))
}

fn encode_json<M: Message>(json: &serde_json::Value) -> Result<Vec<u8>, DecodeError> {
    let message: M =
        serde_json::from_value(json.clone()).map_err(|e| DecodeError::Malformed(e.to_string()))?;
    Ok(crate::encode(&message)?)
}

fn check_cell(cell: &str) -> Result<(), BadCellName> {
    let ok = !cell.is_empty()
        && cell
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-');
    if ok {
        Ok(())
    } else {
        Err(BadCellName(cell.to_owned()))
    }
}

const SENSOR: Qos = Qos {
    priority: Priority::DataHigh,
    express: false,
    drop_when_congested: true,
};
const COMMAND: Qos = Qos {
    priority: Priority::RealTime,
    express: false,
    drop_when_congested: true,
};
const PLAN: Qos = Qos {
    priority: Priority::InteractiveHigh,
    express: true,
    drop_when_congested: true,
};
const STATUS: Qos = Qos {
    priority: Priority::Data,
    express: false,
    drop_when_congested: true,
};
const REQUEST: Qos = Qos {
    priority: Priority::InteractiveHigh,
    express: true,
    drop_when_congested: false,
};

/// Raw F/T sensor wrench, sensor frame, published by the sensor driver or the sim at 1 kHz.
pub const FT_RAW: Stream<WrenchStamped> = Stream::new(
    "ft/raw",
    1000.0,
    SENSOR,
    "raw F/T wrench, sensor frame (sim or sensor driver)",
);
/// Compensated (tared, gravity-compensated, filtered) wrench in the control frame, from sensing at 1 kHz.
pub const SENSING_WRENCH: Stream<WrenchStamped> = Stream::new(
    "sensing/wrench",
    1000.0,
    SENSOR,
    "tared, gravity-compensated, filtered wrench, control frame (sensing)",
);
/// Health of the sensing chain, 10 Hz.
pub const SENSING_STATUS: Stream<SensingStatus> = Stream::new(
    "sensing/status",
    10.0,
    STATUS,
    "F/T bias, sample counts, stale/implausible faults (sensing)",
);
/// Requests to tare the F/T sensor.
pub const SENSING_TARE: Stream<TareRequest> = Stream::new(
    "sensing/tare",
    0.0,
    REQUEST,
    "tare requests to sensing (any operator tool)",
);
/// Measured robot state at 1 kHz.
pub const ROBOT_STATE: Stream<RobotState> = Stream::new(
    "robot/state",
    1000.0,
    SENSOR,
    "measured tool pose and twist, base frame (robot or sim)",
);
/// Commands to the robot at 1 kHz; only the driver publishes here.
pub const ROBOT_COMMAND: Stream<RobotCommand> = Stream::new(
    "robot/command",
    1000.0,
    COMMAND,
    "pose and twist to follow (driver only)",
);
/// Belief over the human's goals, at the sensor rate.
pub const INTENT_BELIEF: Stream<Belief> = Stream::new(
    "intent/belief",
    1000.0,
    SENSOR,
    "belief over the human's goals, eq. 12 (intent)",
);
/// Human arm state and ergonomic cost.
pub const ERGONOMICS_STATE: Stream<Ergonomics> = Stream::new(
    "ergonomics/state",
    100.0,
    STATUS,
    "human arm joint angles, torques, manipulability, cost (ergonomics)",
);
/// Impedance plans from the GP-MPC planner.
pub const PLANNER_PLAN: Stream<ImpedancePlan> = Stream::new(
    "planner/plan",
    100.0,
    PLAN,
    "force reference, mass and damping over the horizon (planner only)",
);
/// Driver status, 50 Hz.
pub const DRIVER_STATUS: Stream<DriverStatus> = Stream::new(
    "driver/status",
    50.0,
    STATUS,
    "driver mode, active impedance, faults, loop timing (driver)",
);
/// Simulator ground truth, 1 kHz.
pub const SIM_TRUTH: Stream<SimTruth> = Stream::new(
    "sim/truth",
    1000.0,
    SENSOR,
    "true human, contact and disturbance forces, goal (sim)",
);
/// Simulation clock (lockstep mode), 1 kHz; in ROS 2 mode also ROS's `/clock`, so ROS nodes with
/// `use_sim_time` follow the simulation.
pub const SIM_CLOCK: Stream<Clock> =
    Stream::new("sim/clock", 1000.0, SENSOR, "simulation time (sim)").with_ros_alias("/clock");
/// The cell's coordinate frames, 100 Hz: the flange, the F/T sensor, the tool tip and the person's hand in the
/// robot's base frame (frame ids: the sim's `[tf]` settings); in ROS 2 mode also ROS's `/tf`, so tf2 and RViz
/// see them.
pub const TF: Stream<TfMessage> = Stream::new(
    "tf",
    100.0,
    SENSOR,
    "flange, F/T sensor, tool tip and hand frames in the base frame (sim)",
)
.with_ros_alias("/tf");
/// Recorder health, 1 Hz and at once on a write error.
pub const RECORDER_STATUS: Stream<RecorderStatus> = Stream::new(
    "recorder/status",
    1.0,
    STATUS,
    "file, counts, messages lost, write errors (recorder)",
);

/// Every stream of a cell.
pub const ALL: &[StreamInfo] = &[
    FT_RAW.info(),
    SENSING_WRENCH.info(),
    SENSING_STATUS.info(),
    SENSING_TARE.info(),
    ROBOT_STATE.info(),
    ROBOT_COMMAND.info(),
    INTENT_BELIEF.info(),
    ERGONOMICS_STATE.info(),
    PLANNER_PLAN.info(),
    DRIVER_STATUS.info(),
    SIM_TRUTH.info(),
    SIM_CLOCK.info(),
    TF.info(),
    RECORDER_STATUS.info(),
];

/// The stream with key name `name` (`ft/raw`), with full key `comanip/<cell>/<name>`, or with an rmw_zenoh key
/// ([`StreamInfo::ros_key`]).
pub fn find(name: &str) -> Option<&'static StreamInfo> {
    let name = plain_key(name).unwrap_or(name);
    let short = name.strip_prefix('/').unwrap_or(name);
    let short = match short.strip_prefix(PREFIX).and_then(|r| r.strip_prefix('/')) {
        Some(rest) => rest.split_once('/').map_or(rest, |(_cell, stream)| stream),
        None => short,
    };
    ALL.iter().find(|s| s.name == short)
}

/// The key expression of a service's liveliness token: `comanip/<cell>/@alive/<service>`.
///
/// `@alive` is a verbatim chunk: `comanip/<cell>/**` does not match it, so recorders subscribed to the whole
/// cell do not see liveliness tokens.
pub fn alive_key(cell: &str, service: &str) -> Result<String, BadCellName> {
    check_cell(cell)?;
    check_cell(service).map_err(|_| BadCellName(service.to_owned()))?;
    Ok(format!("{PREFIX}/{cell}/@alive/{service}"))
}

/// The key expression matching every liveliness token of a cell.
pub fn alive_pattern(cell: &str) -> Result<String, BadCellName> {
    check_cell(cell)?;
    Ok(format!("{PREFIX}/{cell}/@alive/*"))
}

/// The key expression matching every stream of a cell.
pub fn cell_pattern(cell: &str) -> Result<String, BadCellName> {
    check_cell(cell)?;
    Ok(format!("{PREFIX}/{cell}/**"))
}
