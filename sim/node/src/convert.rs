//! Conversions between comanip-sim's plain structs and the protocol's messages.

use comanip_protocol::msgs::{CommandMode, RobotCommand, RobotState, SimTruth};
use comanip_protocol::ros::{Header, Point, Pose, Quaternion, Time, Twist, Vector3, Wrench, WrenchStamped};
use comanip_sim as sim;

/// Frame of the robot state and commands.
pub const BASE_FRAME: &str = "base";
/// Frame of the raw F/T wrench.
pub const SENSOR_FRAME: &str = "ft_sensor";
/// Frame of the truth.
pub const WORLD_FRAME: &str = "world";

/// The sim's robot state as a protocol message.
pub fn robot_state(state: &sim::RobotState, stamp: Time, sequence: u64) -> RobotState {
    RobotState {
        header: Header::new(stamp, BASE_FRAME),
        pose: Pose {
            position: Point::from_array(state.position),
            orientation: Quaternion::from_array(state.orientation),
        },
        twist: Twist {
            linear: Vector3::from_array(state.linear_velocity),
            angular: Vector3::from_array(state.angular_velocity),
        },
        sequence,
    }
}

/// The raw F/T reading as a protocol message.
pub fn ft_raw(ft: &[f64; 6], stamp: Time) -> WrenchStamped {
    WrenchStamped {
        header: Header::new(stamp, SENSOR_FRAME),
        wrench: Wrench::from_array(*ft),
    }
}

fn wrench(force: [f64; 3], torque: [f64; 3]) -> Wrench {
    Wrench {
        force: Vector3::from_array(force),
        torque: Vector3::from_array(torque),
    }
}

/// The ground truth as a protocol message.
pub fn truth(t: &sim::Truth, stamp: Time) -> SimTruth {
    SimTruth {
        header: Header::new(stamp, WORLD_FRAME),
        human_force: wrench(t.human_force, t.human_torque),
        contact_force: wrench(t.contact_force, t.contact_torque),
        disturbance_force: wrench(t.disturbance_force, t.disturbance_torque),
        goal: t.goal_name.to_string(),
        goal_index: u32::try_from(t.goal_index).unwrap_or(u32::MAX),
        in_contact: t.in_contact,
        penetration: t.penetration_m,
        shoulder: Point::from_array(t.shoulder),
    }
}

/// Turns protocol commands into the sim's, holding a pose across a run of `Hold` commands.
///
/// `Hold` means "stay where the robot is" *when the hold begins*: the first `Hold` latches the measured pose
/// and every following `Hold` holds that same pose, until a `Follow` ends the hold. Re-reading the measured pose
/// on every `Hold` instead lets a steady external force (the person still pushing) walk the robot away: each
/// step the servo gives a little (force / servo stiffness) and the next hold target starts from there, about
/// 2 mm/s in the peg-in-hole scenario with the person's 30 N.
#[derive(Debug, Clone, Default)]
pub struct CommandConverter {
    held: Option<sim::RobotCommand>,
}

impl CommandConverter {
    /// A converter with no hold latched.
    pub fn new() -> Self {
        Self::default()
    }

    /// The sim's command for `c`; `current` is the robot's measured state, latched by the first `Hold`.
    pub fn command(&mut self, c: &RobotCommand, current: &sim::RobotState) -> sim::RobotCommand {
        match c.mode {
            CommandMode::Hold => *self
                .held
                .get_or_insert_with(|| sim::RobotCommand::hold(current.position, current.orientation)),
            CommandMode::Follow => {
                self.held = None;
                sim::RobotCommand {
                    position: c.pose.position.to_array(),
                    orientation: c.pose.orientation.to_array(),
                    linear_velocity: c.twist.linear.to_array(),
                    angular_velocity: c.twist.angular.to_array(),
                }
            }
        }
    }
}
