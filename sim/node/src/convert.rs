//! Conversions between comanip-sim's plain structs and the protocol's messages.

use comanip_protocol::msgs::{CommandMode, RobotCommand, RobotState, SimTruth};
use comanip_protocol::ros::{
    Header, Point, Pose, Quaternion, TfMessage, Time, Transform, TransformStamped, Twist, Vector3, Wrench,
    WrenchStamped,
};
use comanip_sim as sim;

/// Frame of the robot state and commands (the default of `[tf] base`).
pub const BASE_FRAME: &str = "base";
/// Frame of the raw F/T wrench (the default of `[tf] sensor`).
pub const SENSOR_FRAME: &str = "ft_sensor";
/// Frame of the truth.
pub const WORLD_FRAME: &str = "world";

/// The sim's robot state as a protocol message.
pub fn robot_state(state: &sim::RobotState, stamp: Time, sequence: u64, frame: &str) -> RobotState {
    RobotState {
        header: Header::new(stamp, frame),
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
pub fn ft_raw(ft: &[f64; 6], stamp: Time, frame: &str) -> WrenchStamped {
    WrenchStamped {
        header: Header::new(stamp, frame),
        wrench: Wrench::from_array(*ft),
    }
}

fn wrench(force: [f64; 3], torque: [f64; 3]) -> Wrench {
    Wrench {
        force: Vector3::from_array(force),
        torque: Vector3::from_array(torque),
    }
}

/// The `tf` message of [`crate::TfFrames`], at identity: `base -> flange`, `flange -> sensor`,
/// `flange -> tool`, `base -> hand`, in this order ([`update_tf`] fills it in).
pub fn tf_message(frames: &crate::TfFrames) -> TfMessage {
    let link = |parent: &str, child: &str| TransformStamped {
        header: Header::new(Time::default(), parent),
        child_frame_id: child.into(),
        transform: Transform::default(),
    };
    let mut transforms = vec![
        link(&frames.base, &frames.flange),
        link(&frames.flange, &frames.sensor),
        link(&frames.flange, &frames.tool),
        link(&frames.base, &frames.hand),
    ];
    for t in &mut transforms {
        t.transform.rotation = Quaternion::from_array([0.0, 0.0, 0.0, 1.0]);
    }
    TfMessage { transforms }
}

/// Rewrites the stamps and transforms of a [`tf_message`] in place (no allocation): the flange's measured pose,
/// the tool tip at `tip_offset` in the flange frame, the hand at `hand` in the base frame.
pub fn update_tf(
    tf: &mut TfMessage,
    robot: &sim::RobotState,
    tip_offset: [f64; 3],
    hand: [f64; 3],
    stamp: Time,
) {
    for t in &mut tf.transforms {
        t.header.stamp = stamp;
    }
    if let [flange, _sensor, tool, hand_tf] = tf.transforms.as_mut_slice() {
        flange.transform = Transform {
            translation: Vector3::from_array(robot.position),
            rotation: Quaternion::from_array(robot.orientation),
        };
        tool.transform.translation = Vector3::from_array(tip_offset);
        hand_tf.transform.translation = Vector3::from_array(hand);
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

#[cfg(test)]
mod tests {
    use std::f64::consts::FRAC_1_SQRT_2;

    use super::*;
    use crate::TfFrames;

    #[test]
    fn tf_carries_the_flange_pose_the_tool_offset_and_the_hand_under_the_configured_ids() {
        let frames = TfFrames {
            base: "robot_base".into(),
            tool: "spindle_tip".into(),
            ..TfFrames::default()
        };
        let mut tf = tf_message(&frames);
        let robot = sim::RobotState {
            position: [0.5, 0.1, 0.3],
            orientation: [0.0, 0.0, FRAC_1_SQRT_2, FRAC_1_SQRT_2],
            ..sim::RobotState::default()
        };
        let stamp = Time::from_nanos(1_500_000_000);
        update_tf(&mut tf, &robot, [0.0, 0.0, -0.1], [0.45, 0.1, 0.25], stamp);
        let pairs: Vec<(&str, &str)> = tf
            .transforms
            .iter()
            .map(|t| (t.header.frame_id.as_str(), t.child_frame_id.as_str()))
            .collect();
        assert_eq!(
            pairs,
            [
                ("robot_base", "flange"),
                ("flange", "ft_sensor"),
                ("flange", "spindle_tip"),
                ("robot_base", "hand")
            ]
        );
        assert!(tf.transforms.iter().all(|t| t.header.stamp == stamp));
        assert_eq!(tf.transforms[0].transform.translation.z, 0.3);
        assert_eq!(tf.transforms[0].transform.rotation.z, FRAC_1_SQRT_2);
        assert_eq!(tf.transforms[2].transform.translation.z, -0.1);
        assert_eq!(tf.transforms[3].transform.translation.x, 0.45);
        comanip_protocol::Validate::validate(&tf).expect("a valid TFMessage");
    }
}
