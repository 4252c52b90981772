//! comanip's wire protocol: every message, its ROS 2 `.msg` schema, its CDR encoding and every stream.
//!
//! - [`Message`]: a serde type with a ROS 2 type name, its `.msg` definition (dependencies included, in the
//!   `ros2msg` schema format recorders and Foxglove read) and validation ([`Validate`]).
//! - [`encode`] / [`decode`]: CDR little-endian with the 4-byte encapsulation header, byte-identical to what a
//!   ROS 2 node sends (fields in the same order, the same alignment rules).
//! - [`streams`]: every key expression `comanip/<cell>/<stream>`, each tied to its message type by a typed
//!   [`Stream`] descriptor, so a publisher and a subscriber of one stream cannot disagree on the type.
//! - [`type_hash`]: the RIHS01 type hash of every definition, computed as rosidl computes it; with
//!   [`StreamInfo::ros_key`] and [`rmw`] the key expressions and graph tokens of rmw_zenoh, the Zenoh RMW of
//!   ROS 2 Jazzy and later (the bus's ROS 2 mode).
//!
//! Where ROS 2 has a message (`geometry_msgs/msg/WrenchStamped`, `PoseStamped`, `TwistStamped`, ...), ours has the
//! same fields in the same order; comanip's own live in the ROS package `comanip_msgs` (the `.msg` files are in
//! `protocol/msg/comanip_msgs`; the ROS 2 package a workspace builds is `protocol/ros2/comanip_msgs`, whose copies a
//! test keeps equal to them).
//!
//! ```
//! use comanip_protocol::{decode, encode, ros::WrenchStamped, streams};
//! let mut wrench = WrenchStamped::default();
//! wrench.wrench.force.z = -12.5;
//! let bytes = encode(&wrench).unwrap();
//! assert_eq!(&bytes[..4], &[0x00, 0x01, 0x00, 0x00]);
//! let back: WrenchStamped = decode(&bytes).unwrap();
//! assert_eq!(back, wrench);
//! assert_eq!(streams::FT_RAW.key("cell1").unwrap(), "comanip/cell1/ft/raw");
//! ```
#![deny(missing_docs)]

mod cdr;
mod message;
pub mod msgs;
pub mod rmw;
pub mod ros;
pub mod streams;
pub mod type_hash;
mod validate;

pub use cdr::{ENCAPSULATION_CDR_LE, MAX_PAYLOAD, decode, encode, encode_into};
pub use message::{Message, MsgDef, schema_text};
pub use streams::{Priority, Qos, Stream, StreamInfo};
pub use type_hash::{TypeDescriptionError, TypeHash};
pub use validate::{DecodeError, Validate, ValidationError};

/// Every message definition of `protocol/msg/`: the ROS 2 types comanip uses and the package `comanip_msgs`.
pub static DEFINITIONS: &[&MsgDef] = &[
    &ros::TIME,
    &ros::HEADER,
    &ros::VECTOR3,
    &ros::POINT,
    &ros::QUATERNION,
    &ros::POSE,
    &ros::POSE_STAMPED,
    &ros::TWIST,
    &ros::TWIST_STAMPED,
    &ros::WRENCH,
    &ros::WRENCH_STAMPED,
    &ros::TRANSFORM,
    &ros::TRANSFORM_STAMPED,
    &ros::TF_MESSAGE,
    &ros::CLOCK,
    &msgs::ROBOT_STATE,
    &msgs::ROBOT_COMMAND,
    &msgs::IMPEDANCE_STEP,
    &msgs::PLANNED_TRAJECTORY,
    &msgs::IMPEDANCE_PLAN,
    &msgs::BELIEF,
    &msgs::ERGONOMICS,
    &msgs::LOOP_TIMING,
    &msgs::DRIVER_STATUS,
    &msgs::SIM_TRUTH,
    &msgs::SENSING_STATUS,
    &msgs::TARE_REQUEST,
    &msgs::RECORDER_STATUS,
];
