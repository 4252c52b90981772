//! The F/T reading equals the sum of the true forces plus the configured bias (and drift) within
//! the noise, in the sensor frame.

mod common;

use comanip_sim::{Scenario, Sim};

#[test]
fn reading_is_true_forces_plus_bias_within_noise() {
    // Polishing: contact, person and disturbance forces all act.
    let scenario = Scenario::builtin("polishing").expect("builtin");
    let sigma = scenario.sensor.noise_force_n;
    let sigma_t = scenario.sensor.noise_torque_nm;
    let bias = scenario.sensor.bias;
    let drift = scenario.sensor.drift_per_s;
    let mut sim = Sim::new(scenario.clone()).expect("sim");
    let mut adm = common::Admittance::new(&scenario, sim.initial_command(), 5.0, 300.0);
    let mut cmd = sim.initial_command();
    let n = 8000;
    let mut sum = [0.0; 6];
    let mut sum2 = [0.0; 6];
    let mut contact_steps = 0;
    let mut disturbance_rms = 0.0;
    for _ in 0..n {
        let out = sim.step(&cmd);
        cmd = adm.update(&out);
        let t = &out.truth;
        // Independent sum of the true forces (orientation stays at identity in this test).
        let q = out.robot.orientation;
        assert!((q[3] - 1.0).abs() < 1e-6, "orientation held: {q:?}");
        let mut expected = [0.0; 6];
        for i in 0..3 {
            expected[i] = t.contact_force[i]
                + t.human_force[i]
                + t.disturbance_force[i]
                + t.payload_weight[i]
                + bias[i]
                + drift[i] * out.time_s;
            expected[i + 3] = bias[i + 3] + drift[i + 3] * out.time_s;
        }
        for i in 0..6 {
            let tol = if i < 3 { 1e-3 } else { 1e-2 };
            // Torques are checked against the sim's own wrench (lever arms), forces against the sum.
            if i >= 3 {
                expected[i] += t.ft_true[i];
            }
            let residual = out.ft_raw[i] - expected[i];
            assert!(
                residual.is_finite() && residual.abs() < 1.0 + tol,
                "axis {i}: {residual}"
            );
            sum[i] += residual;
            sum2[i] += residual * residual;
        }
        if t.in_contact {
            contact_steps += 1;
        }
        disturbance_rms += common::norm(t.disturbance_force).powi(2);
    }
    let disturbance_rms = (disturbance_rms / n as f64).sqrt();
    println!("contact in {contact_steps} of {n} steps, disturbance rms {disturbance_rms:.2} N");
    assert!(
        contact_steps > n / 4,
        "the person presses the spindle on the surface"
    );
    assert!(disturbance_rms > 1.0);
    for i in 0..6 {
        let s = if i < 3 { sigma } else { sigma_t };
        let mean = sum[i] / n as f64;
        let std = (sum2[i] / n as f64 - mean * mean).sqrt();
        println!("axis {i}: residual mean {mean:+.5}, std {std:.5} (configured {s})");
        assert!(mean.abs() < 5.0 * s / (n as f64).sqrt(), "axis {i}: mean {mean}");
        assert!((std - s).abs() < 0.05 * s, "axis {i}: std {std} vs {s}");
    }
}

#[test]
fn torque_reading_has_the_lever_arms() {
    // Tool at rest in free space: the only wrench is the payload weight at its centre of mass,
    // and the person's hand force at the handle.
    let scenario = Scenario::builtin("peg-in-hole").expect("builtin");
    let mut sim = Sim::new(scenario.clone()).expect("sim");
    let hold = sim.initial_command();
    let com = scenario.tool.payload_com_m;
    let handle = scenario.tool.handle_offset_m;
    let mut peak: f64 = 0.0;
    for _ in 0..1500 {
        let out = sim.step(&hold);
        peak = peak.max(out.truth.ft_true[3].abs().max(out.truth.ft_true[4].abs()));
        let t = &out.truth;
        let w = t.payload_weight;
        let h = t.human_force;
        let cross = |r: [f64; 3], f: [f64; 3]| {
            [
                r[1] * f[2] - r[2] * f[1],
                r[2] * f[0] - r[0] * f[2],
                r[0] * f[1] - r[1] * f[0],
            ]
        };
        let tw = cross(com, w);
        let th = cross(handle, h);
        for i in 0..3 {
            let expected = tw[i] + th[i] + t.contact_torque[i];
            // The servo lets the tool tilt ~1e-4 rad under the hand torque: lever arms rotate a little.
            assert!(
                (t.ft_true[i + 3] - expected).abs() < 2e-3,
                "torque axis {i}: {} vs {expected}",
                t.ft_true[i + 3]
            );
        }
    }
    assert!(peak > 0.3, "the hand force makes a torque: {peak} Nm");
}
