//! The ROS 2 messages comanip uses, field for field as in `builtin_interfaces`, `std_msgs`, `geometry_msgs`,
//! `rosgraph_msgs` and `tf2_msgs`, so their CDR bytes are identical to a ROS 2 node's.

use serde::{Deserialize, Serialize};

use crate::validate::{finite, length, string};
use crate::{Message, MsgDef, Validate, ValidationError};

macro_rules! def {
    ($static:ident, $name:literal, $file:literal, [$($dep:ident),*]) => {
        #[doc = concat!("Definition of `", $name, "`.")]
        pub static $static: MsgDef = MsgDef {
            name: $name,
            text: include_str!(concat!("../msg/", $file)),
            deps: &[$(&$dep),*],
        };
    };
}
pub(crate) use def;

def!(
    TIME,
    "builtin_interfaces/msg/Time",
    "builtin_interfaces/Time.msg",
    []
);
def!(HEADER, "std_msgs/msg/Header", "std_msgs/Header.msg", [TIME]);
def!(
    VECTOR3,
    "geometry_msgs/msg/Vector3",
    "geometry_msgs/Vector3.msg",
    []
);
def!(POINT, "geometry_msgs/msg/Point", "geometry_msgs/Point.msg", []);
def!(
    QUATERNION,
    "geometry_msgs/msg/Quaternion",
    "geometry_msgs/Quaternion.msg",
    []
);
def!(
    POSE,
    "geometry_msgs/msg/Pose",
    "geometry_msgs/Pose.msg",
    [POINT, QUATERNION]
);
def!(
    POSE_STAMPED,
    "geometry_msgs/msg/PoseStamped",
    "geometry_msgs/PoseStamped.msg",
    [HEADER, POSE]
);
def!(
    TWIST,
    "geometry_msgs/msg/Twist",
    "geometry_msgs/Twist.msg",
    [VECTOR3]
);
def!(
    TWIST_STAMPED,
    "geometry_msgs/msg/TwistStamped",
    "geometry_msgs/TwistStamped.msg",
    [HEADER, TWIST]
);
def!(
    WRENCH,
    "geometry_msgs/msg/Wrench",
    "geometry_msgs/Wrench.msg",
    [VECTOR3]
);
def!(
    WRENCH_STAMPED,
    "geometry_msgs/msg/WrenchStamped",
    "geometry_msgs/WrenchStamped.msg",
    [HEADER, WRENCH]
);
def!(
    TRANSFORM,
    "geometry_msgs/msg/Transform",
    "geometry_msgs/Transform.msg",
    [VECTOR3, QUATERNION]
);
def!(
    TRANSFORM_STAMPED,
    "geometry_msgs/msg/TransformStamped",
    "geometry_msgs/TransformStamped.msg",
    [HEADER, TRANSFORM]
);
def!(
    TF_MESSAGE,
    "tf2_msgs/msg/TFMessage",
    "tf2_msgs/TFMessage.msg",
    [TRANSFORM_STAMPED]
);
def!(
    CLOCK,
    "rosgraph_msgs/msg/Clock",
    "rosgraph_msgs/Clock.msg",
    [TIME]
);

/// `builtin_interfaces/msg/Time`: seconds and nanoseconds since an epoch (Unix time, or the sim clock's zero).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
pub struct Time {
    /// Whole seconds.
    pub sec: i32,
    /// Nanoseconds within the second, `0..1_000_000_000`.
    pub nanosec: u32,
}

impl Time {
    /// The time `nanos` nanoseconds after the epoch (saturating at `i32::MAX` seconds).
    pub fn from_nanos(nanos: u64) -> Self {
        let sec = (nanos / 1_000_000_000).min(i32::MAX as u64) as i32;
        Self {
            sec,
            nanosec: (nanos % 1_000_000_000) as u32,
        }
    }

    /// Nanoseconds since the epoch (0 for times before it).
    pub fn as_nanos(&self) -> u64 {
        if self.sec < 0 {
            0
        } else {
            self.sec as u64 * 1_000_000_000 + u64::from(self.nanosec)
        }
    }

    /// Seconds since the epoch as a float.
    pub fn as_secs_f64(&self) -> f64 {
        f64::from(self.sec) + f64::from(self.nanosec) * 1e-9
    }
}

impl Validate for Time {
    fn validate(&self) -> Result<(), ValidationError> {
        if self.nanosec >= 1_000_000_000 {
            return Err(ValidationError::new(
                "nanosec",
                format!("{} is not below 1e9", self.nanosec),
            ));
        }
        Ok(())
    }
}

/// `std_msgs/msg/Header`: when and in which frame.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Header {
    /// Time of the data (not of sending).
    pub stamp: Time,
    /// Coordinate frame of the data.
    pub frame_id: String,
}

impl Header {
    /// A header with the given stamp and frame.
    pub fn new(stamp: Time, frame_id: impl Into<String>) -> Self {
        Self {
            stamp,
            frame_id: frame_id.into(),
        }
    }
}

impl Validate for Header {
    fn validate(&self) -> Result<(), ValidationError> {
        self.stamp.validate().map_err(|e| e.within("stamp"))?;
        string("frame_id", &self.frame_id)
    }
}

macro_rules! xyz {
    ($(#[$doc:meta])* $ty:ident) => {
        $(#[$doc])*
        #[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
        pub struct $ty {
            /// x component.
            pub x: f64,
            /// y component.
            pub y: f64,
            /// z component.
            pub z: f64,
        }

        impl $ty {
            /// From components.
            pub const fn new(x: f64, y: f64, z: f64) -> Self {
                Self { x, y, z }
            }
            /// As an array `[x, y, z]`.
            pub const fn to_array(self) -> [f64; 3] {
                [self.x, self.y, self.z]
            }
            /// From an array `[x, y, z]`.
            pub const fn from_array(a: [f64; 3]) -> Self {
                Self { x: a[0], y: a[1], z: a[2] }
            }
        }

        impl Validate for $ty {
            fn validate(&self) -> Result<(), ValidationError> {
                finite("x", self.x)?;
                finite("y", self.y)?;
                finite("z", self.z)
            }
        }
    };
}

xyz!(
    /// `geometry_msgs/msg/Vector3`.
    Vector3
);
xyz!(
    /// `geometry_msgs/msg/Point`.
    Point
);

/// `geometry_msgs/msg/Quaternion`, `(x, y, z, w)`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Quaternion {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
    /// w (the real part).
    pub w: f64,
}

impl Default for Quaternion {
    fn default() -> Self {
        Self::IDENTITY
    }
}

impl Quaternion {
    /// No rotation.
    pub const IDENTITY: Self = Self {
        x: 0.0,
        y: 0.0,
        z: 0.0,
        w: 1.0,
    };

    /// As `[x, y, z, w]`.
    pub const fn to_array(self) -> [f64; 4] {
        [self.x, self.y, self.z, self.w]
    }

    /// From `[x, y, z, w]`.
    pub const fn from_array(a: [f64; 4]) -> Self {
        Self {
            x: a[0],
            y: a[1],
            z: a[2],
            w: a[3],
        }
    }
}

impl Validate for Quaternion {
    fn validate(&self) -> Result<(), ValidationError> {
        finite("x", self.x)?;
        finite("y", self.y)?;
        finite("z", self.z)?;
        finite("w", self.w)?;
        let norm = (self.x * self.x + self.y * self.y + self.z * self.z + self.w * self.w).sqrt();
        if (norm - 1.0).abs() > 1e-3 {
            return Err(ValidationError::new(
                "",
                format!("norm {norm} is not 1 (within 1e-3)"),
            ));
        }
        Ok(())
    }
}

/// `geometry_msgs/msg/Pose`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    /// Position, m.
    pub position: Point,
    /// Orientation, a unit quaternion.
    pub orientation: Quaternion,
}

impl Validate for Pose {
    fn validate(&self) -> Result<(), ValidationError> {
        self.position.validate().map_err(|e| e.within("position"))?;
        self.orientation.validate().map_err(|e| e.within("orientation"))
    }
}

/// `geometry_msgs/msg/Twist`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Twist {
    /// Linear velocity, m/s.
    pub linear: Vector3,
    /// Angular velocity, rad/s.
    pub angular: Vector3,
}

impl Twist {
    /// As `[vx, vy, vz, wx, wy, wz]`.
    pub fn to_array(self) -> [f64; 6] {
        let (l, a) = (self.linear, self.angular);
        [l.x, l.y, l.z, a.x, a.y, a.z]
    }

    /// From `[vx, vy, vz, wx, wy, wz]`.
    pub fn from_array(v: [f64; 6]) -> Self {
        Self {
            linear: Vector3::new(v[0], v[1], v[2]),
            angular: Vector3::new(v[3], v[4], v[5]),
        }
    }
}

impl Validate for Twist {
    fn validate(&self) -> Result<(), ValidationError> {
        self.linear.validate().map_err(|e| e.within("linear"))?;
        self.angular.validate().map_err(|e| e.within("angular"))
    }
}

/// `geometry_msgs/msg/Wrench`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Wrench {
    /// Force, N.
    pub force: Vector3,
    /// Torque, N m.
    pub torque: Vector3,
}

impl Wrench {
    /// As `[fx, fy, fz, tx, ty, tz]`.
    pub fn to_array(self) -> [f64; 6] {
        let (f, t) = (self.force, self.torque);
        [f.x, f.y, f.z, t.x, t.y, t.z]
    }

    /// From `[fx, fy, fz, tx, ty, tz]`.
    pub fn from_array(w: [f64; 6]) -> Self {
        Self {
            force: Vector3::new(w[0], w[1], w[2]),
            torque: Vector3::new(w[3], w[4], w[5]),
        }
    }
}

impl Validate for Wrench {
    fn validate(&self) -> Result<(), ValidationError> {
        self.force.validate().map_err(|e| e.within("force"))?;
        self.torque.validate().map_err(|e| e.within("torque"))
    }
}

macro_rules! stamped {
    ($(#[$doc:meta])* $ty:ident, $field:ident: $inner:ty, $def:ident) => {
        $(#[$doc])*
        #[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
        pub struct $ty {
            /// Time and frame.
            pub header: Header,
            #[doc = concat!("The ", stringify!($field), ".")]
            pub $field: $inner,
        }

        impl Validate for $ty {
            fn validate(&self) -> Result<(), ValidationError> {
                self.header.validate().map_err(|e| e.within("header"))?;
                self.$field.validate().map_err(|e| e.within(stringify!($field)))
            }
        }

        impl Message for $ty {
            const DEF: &'static MsgDef = &$def;
        }
    };
}

stamped!(
    /// `geometry_msgs/msg/WrenchStamped`: an F/T reading.
    WrenchStamped, wrench: Wrench, WRENCH_STAMPED
);
stamped!(
    /// `geometry_msgs/msg/PoseStamped`.
    PoseStamped, pose: Pose, POSE_STAMPED
);
stamped!(
    /// `geometry_msgs/msg/TwistStamped`.
    TwistStamped, twist: Twist, TWIST_STAMPED
);

/// `rosgraph_msgs/msg/Clock`: the simulation clock, as ROS 2 publishes it on `/clock`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Clock {
    /// Current simulated time.
    pub clock: Time,
}

impl Validate for Clock {
    fn validate(&self) -> Result<(), ValidationError> {
        self.clock.validate().map_err(|e| e.within("clock"))
    }
}

impl Message for Clock {
    const DEF: &'static MsgDef = &CLOCK;
}

/// `geometry_msgs/msg/Transform`: where a child frame is in its parent frame.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Transform {
    /// The child frame's origin in the parent frame, m.
    pub translation: Vector3,
    /// The child frame's orientation in the parent frame, a unit quaternion.
    pub rotation: Quaternion,
}

impl Validate for Transform {
    fn validate(&self) -> Result<(), ValidationError> {
        self.translation.validate().map_err(|e| e.within("translation"))?;
        self.rotation.validate().map_err(|e| e.within("rotation"))
    }
}

/// `geometry_msgs/msg/TransformStamped`: the transform from `header.frame_id` (parent) to `child_frame_id`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TransformStamped {
    /// Time and parent frame.
    pub header: Header,
    /// The child frame.
    pub child_frame_id: String,
    /// The child frame in the parent frame.
    pub transform: Transform,
}

impl Validate for TransformStamped {
    fn validate(&self) -> Result<(), ValidationError> {
        self.header.validate().map_err(|e| e.within("header"))?;
        string("child_frame_id", &self.child_frame_id)?;
        self.transform.validate().map_err(|e| e.within("transform"))
    }
}

/// `tf2_msgs/msg/TFMessage`: a set of transforms, as ROS 2 publishes them on `/tf`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TfMessage {
    /// The transforms, at most [`TfMessage::MAX_TRANSFORMS`].
    pub transforms: Vec<TransformStamped>,
}

impl TfMessage {
    /// The most transforms one message may carry.
    pub const MAX_TRANSFORMS: usize = 64;
}

impl Validate for TfMessage {
    fn validate(&self) -> Result<(), ValidationError> {
        length("transforms", self.transforms.len(), Self::MAX_TRANSFORMS)?;
        for (i, t) in self.transforms.iter().enumerate() {
            t.validate().map_err(|e| e.within(&format!("transforms[{i}]")))?;
        }
        Ok(())
    }
}

impl Message for TfMessage {
    const DEF: &'static MsgDef = &TF_MESSAGE;
}
