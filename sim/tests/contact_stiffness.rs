//! Steady contact force equals stiffness times penetration (sphere tip: one contact point).

mod common;

use comanip_sim::{RobotCommand, Sim};

fn steady_contact(stiffness_n_per_mm: f64) -> (f64, f64, f64, f64) {
    let k_line = format!("stiffness_n_per_mm = {stiffness_n_per_mm}");
    let scenario = common::scenario_with(
        "contact-soft",
        &[
            ("stiffness_n_per_mm = 45.0", &k_line),
            // No person: the servo alone presses the tool into the table.
            ("max_force_n = 30.0", "max_force_n = 0.0"),
            ("noise_n = 0.5", "noise_n = 0.0"),
        ],
    );
    let mut sim = Sim::new(scenario).expect("sim");
    let surface = sim.environment().surface_point_m[2];
    let start = sim.initial_command();
    // Flange 5 mm lower than where the tip (11 cm below the flange) touches the table.
    let target = RobotCommand::hold(
        [start.position[0], start.position[1], surface + 0.11 - 0.005],
        start.orientation,
    );
    let mut last = None;
    for _ in 0..3000 {
        last = Some(sim.step(&target));
    }
    let out = last.expect("stepped");
    let tip_bottom = out.robot.position[2] - 0.11;
    let penetration = surface - tip_bottom;
    (
        out.truth.contact_force[2],
        penetration,
        out.truth.penetration_m,
        out.ft_raw[2] - out.truth.ft_offset[2] - out.truth.payload_weight[2],
    )
}

#[test]
fn steady_force_is_stiffness_times_penetration() {
    for k in [15.0, 45.0, 126.0] {
        let (force, penetration, bullet_penetration, measured) = steady_contact(k);
        let expected = k * 1000.0 * penetration;
        println!(
            "k = {k} N/mm: force {force:.3} N, penetration {:.4} mm (Bullet {:.4} mm), k*pen {expected:.3} N (rel. error {:.1e}), F/T {measured:.3} N",
            penetration * 1e3,
            bullet_penetration * 1e3,
            (force - expected).abs() / expected
        );
        assert!(force > 5.0, "the tool must be pressed into the table");
        assert!(
            (force - expected).abs() <= 0.01 * expected,
            "k = {k} N/mm: force {force} N vs k * penetration {expected} N"
        );
        // The sensor sees the same force within its noise (0.05 N std).
        assert!((measured - force).abs() < 0.3, "F/T {measured} vs {force}");
    }
}
