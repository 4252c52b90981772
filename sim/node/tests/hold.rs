//! A robot told to hold stays put, even while the person keeps pushing on the tool.

use comanip_protocol::msgs::{CommandMode, RobotCommand};
use comanip_protocol::ros::{Point, Pose, Quaternion};
use comanip_sim::{Scenario, Sim};
use comanip_sim_node::convert::CommandConverter;

fn norm(v: [f64; 3]) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

/// Peg-in-hole from 3 s (the person pulling with up to 30 N) under `Hold` commands for 4.5 s: the flange may give
/// only what the servo's stiffness allows (30 N / 500 N/mm = 0.06 mm), not creep.
#[test]
fn held_robot_holds_under_the_persons_force() {
    let mut sim = Sim::new(Scenario::builtin("peg-in-hole").expect("bundled")).expect("sim");
    let start = sim.robot_state();
    let follow = RobotCommand {
        pose: Pose {
            position: Point::from_array(start.position),
            orientation: Quaternion::from_array(start.orientation),
        },
        ..RobotCommand::default()
    };
    let mut converter = CommandConverter::new();
    // Follow the start pose until 3 s (the person is pulling by then), then hold.
    for _ in 0..3000 {
        let c = converter.command(&follow, &sim.robot_state());
        sim.step(&c);
    }
    let hold = RobotCommand {
        mode: CommandMode::Hold,
        ..follow.clone()
    };
    let mut first = None;
    let mut drift: f64 = 0.0;
    let mut peak_force: f64 = 0.0;
    for _ in 0..4500 {
        let c = converter.command(&hold, &sim.robot_state());
        let out = sim.step(&c);
        let p = out.robot.position;
        let p0 = *first.get_or_insert(p);
        drift = drift.max(norm([p[0] - p0[0], p[1] - p0[1], p[2] - p0[2]]));
        peak_force = peak_force.max(norm(out.truth.human_force));
    }
    eprintln!(
        "held for 4.5 s: drift {:.4} mm with the person's force up to {peak_force:.1} N",
        drift * 1e3
    );
    assert!(peak_force > 10.0, "the person must be pushing: {peak_force:.1} N");
    assert!(drift < 5e-4, "the held robot moved {:.3} mm", drift * 1e3);
}

/// `Follow` after a hold ends it: the next hold latches the pose of its own start.
#[test]
fn follow_ends_a_hold() {
    let mut converter = CommandConverter::new();
    let here = comanip_sim::RobotState {
        position: [0.1, 0.2, 0.3],
        orientation: [0.0, 0.0, 0.0, 1.0],
        ..Default::default()
    };
    let there = comanip_sim::RobotState {
        position: [0.4, 0.5, 0.6],
        ..here
    };
    let hold = RobotCommand {
        mode: CommandMode::Hold,
        ..RobotCommand::default()
    };
    assert_eq!(converter.command(&hold, &here).position, here.position);
    assert_eq!(
        converter.command(&hold, &there).position,
        here.position,
        "latched"
    );
    let follow = RobotCommand {
        pose: Pose {
            position: Point::from_array([1.0, 1.0, 1.0]),
            orientation: Quaternion::from_array([0.0, 0.0, 0.0, 1.0]),
        },
        ..RobotCommand::default()
    };
    assert_eq!(converter.command(&follow, &there).position, [1.0, 1.0, 1.0]);
    assert_eq!(converter.command(&hold, &there).position, there.position);
}
