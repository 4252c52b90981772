//! The step allocates nothing on the Rust side after construction, the sim can move to another
//! thread, and orientation commands are followed too.

mod common;

use comanip_sim::{RobotCommand, Scenario, Sim};

#[global_allocator]
static GLOBAL: comanip_alloc_counter::Counting = comanip_alloc_counter::Counting;

/// Allocations made by this thread (other tests run on other threads).
fn allocations() -> u64 {
    comanip_alloc_counter::this_thread()
}

#[test]
fn step_allocates_nothing_and_sim_is_send() {
    fn assert_send<T: Send>(_: &T) {}
    for name in Scenario::builtin_names() {
        let scenario = Scenario::builtin(name).expect("builtin");
        let mut sim = Sim::new(scenario.clone()).expect("sim");
        assert_send(&sim);
        let mut adm = common::Admittance::new(&scenario, sim.initial_command(), 5.0, 500.0);
        let mut cmd = sim.initial_command();
        // Warm-up, then count over 2 s including goal switches and contacts.
        for _ in 0..100 {
            let out = sim.step(&cmd);
            cmd = adm.update(&out);
        }
        let before = allocations();
        for _ in 0..5000 {
            let out = sim.step(&cmd);
            cmd = adm.update(&out);
        }
        let after = allocations();
        assert_eq!(
            after - before,
            0,
            "{name}: {} Rust allocations in 5000 steps",
            after - before
        );
    }
}

#[test]
fn orientation_command_is_followed() {
    let scenario = Scenario::builtin("peg-in-hole").expect("builtin");
    let mut sim = Sim::new(scenario.clone().with_seed(1)).expect("sim");
    let start = sim.initial_command();
    // 0.2 rad about z: quaternion [0, 0, sin(0.1), cos(0.1)].
    let target = RobotCommand::hold(start.position, [0.0, 0.0, 0.1f64.sin(), 0.1f64.cos()]);
    let mut last = None;
    for _ in 0..1500 {
        last = Some(sim.step(&target));
    }
    let q = last.expect("ran").robot.orientation;
    let angle = 2.0 * q[2].atan2(q[3]);
    println!("orientation after 1.5 s: {q:?}, angle about z {angle:.5} rad");
    assert!((angle - 0.2).abs() < 2e-3, "angle {angle}");
}

#[test]
fn invalid_commands_are_refused_not_simulated() {
    let scenario = Scenario::builtin("contact-soft").expect("builtin");
    let mut sim = Sim::new(scenario).expect("sim");
    let hold = sim.initial_command();
    let mut bad = hold;
    bad.position[0] = f64::NAN;
    let mut zero_q = hold;
    zero_q.orientation = [0.0; 4];
    let mut far = hold;
    far.linear_velocity[2] = f64::INFINITY;
    for c in [bad, zero_q, far] {
        assert!(!c.is_valid());
        let out = sim.step(&c);
        assert!(out.robot.position.iter().all(|v| v.is_finite()));
        assert!(out.ft_raw.iter().all(|v| v.is_finite()));
    }
    assert_eq!(sim.rejected_commands(), 3);
    let p = sim.robot_state().position;
    assert!((p[0] - hold.position[0]).abs() < 1e-6, "held the last valid pose");
}
