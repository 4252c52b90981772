//! The tool follows a commanded step with the configured bandwidth and transport delay, and
//! respects the velocity limit.

mod common;

use comanip_sim::{RobotCommand, Sim};

/// Free space, no person, 10 Hz critically damped reference model, 8 ms delay.
fn free_sim(extra: &[(&str, &str)]) -> Sim {
    // Build a free-space scenario by hand: the table section is dropped.
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/scenarios/contact-soft.toml"
    ))
    .expect("read");
    let start = text.find("[environment]").expect("env");
    let end = text.find("# The hand").expect("person");
    let mut text = format!(
        "{}[environment]\nkind = \"free\"\n\n{}",
        &text[..start],
        &text[end..]
    );
    for (from, to) in [
        ("bandwidth_hz = 15.0", "bandwidth_hz = 10.0"),
        ("delay_ms = 4", "delay_ms = 8"),
        ("max_force_n = 30.0", "max_force_n = 0.0"),
        ("noise_n = 0.5", "noise_n = 0.0"),
    ]
    .iter()
    .chain(extra.iter())
    {
        assert!(text.contains(from), "{from}");
        text = text.replacen(from, to, 1);
    }
    Sim::new(comanip_sim::Scenario::from_toml_str(&text, "free").expect("valid")).expect("sim")
}

#[test]
fn step_response_has_configured_delay_and_rise_time() {
    let mut sim = free_sim(&[]);
    let start = sim.initial_command();
    let x0 = start.position[0];
    let step = 0.005;
    let mut target = start;
    target.position[0] += step;
    let t_step = 0.1;
    let mut samples = Vec::new();
    for i in 0..1000 {
        let cmd = if (i as f64) * 1e-3 >= t_step {
            target
        } else {
            start
        };
        let out = sim.step(&cmd);
        samples.push((out.time_s, (out.robot.position[0] - x0) / step));
    }
    let first = |level: f64| {
        samples
            .iter()
            .find(|(_, y)| *y >= level)
            .map(|(t, _)| *t)
            .expect("reached")
    };
    // The command is applied in the step that starts at t_step and ends 1 ms later.
    let moved = first(1e-4) - t_step;
    let t10 = first(0.1);
    let t90 = first(0.9);
    let omega = 2.0 * std::f64::consts::PI * 10.0;
    // Critically damped: y = 1 - (1 + w t) exp(-w t); 10 % at w t = 0.5318, 90 % at 3.8897.
    let rise_expected = (3.8897 - 0.5318) / omega;
    let t10_expected = t_step + 0.008 + 0.5318 / omega;
    println!(
        "moved after {:.1} ms, t10 {:.1} ms (expected {:.1}), rise {:.1} ms (expected {:.1})",
        moved * 1e3,
        t10 * 1e3,
        t10_expected * 1e3,
        (t90 - t10) * 1e3,
        rise_expected * 1e3
    );
    assert!(
        (0.008..=0.0105).contains(&moved),
        "motion starts {moved} s after the step, configured delay 8 ms"
    );
    assert!(
        ((t90 - t10) - rise_expected).abs() < 0.05 * rise_expected,
        "rise time {} s vs {rise_expected} s",
        t90 - t10
    );
    assert!((t10 - t10_expected).abs() < 0.002, "t10 {t10} vs {t10_expected}");
    let overshoot = samples.iter().map(|(_, y)| *y).fold(0.0, f64::max);
    assert!(overshoot < 1.01, "critically damped: overshoot {overshoot}");
    let last = samples.last().expect("samples").1;
    assert!((last - 1.0).abs() < 1e-3, "settles on the command: {last}");
}

#[test]
fn shorter_delay_and_higher_bandwidth_respond_faster() {
    let mut slow = free_sim(&[]);
    let mut fast = free_sim(&[
        ("delay_ms = 8", "delay_ms = 2"),
        ("bandwidth_hz = 10.0", "bandwidth_hz = 30.0"),
    ]);
    let start = slow.initial_command();
    let mut target = start;
    target.position[2] += 0.0002;
    let (mut t_slow, mut t_fast) = (None, None);
    for _ in 0..500 {
        let a = slow.step(&target);
        let b = fast.step(&target);
        if t_slow.is_none() && a.robot.position[2] - start.position[2] > 0.0001 {
            t_slow = Some(a.time_s);
        }
        if t_fast.is_none() && b.robot.position[2] - start.position[2] > 0.0001 {
            t_fast = Some(b.time_s);
        }
    }
    let (t_slow, t_fast) = (t_slow.expect("slow"), t_fast.expect("fast"));
    println!("half-way: 10 Hz/8 ms {t_slow:.3} s, 30 Hz/2 ms {t_fast:.3} s");
    // Half-way of a critically damped model is at w t = 1.678.
    let expect = |hz: f64, delay: f64| delay + 1.678 / (2.0 * std::f64::consts::PI * hz);
    assert!((t_slow - expect(10.0, 0.008)).abs() < 0.003);
    assert!((t_fast - expect(30.0, 0.002)).abs() < 0.003);
}

#[test]
fn large_step_respects_velocity_and_acceleration_limits() {
    let mut sim = free_sim(&[
        ("max_velocity_m_s = 1.0", "max_velocity_m_s = 0.25"),
        ("max_acceleration_m_s2 = 10.0", "max_acceleration_m_s2 = 2.0"),
    ]);
    let start = sim.initial_command();
    let target = RobotCommand::hold(
        [start.position[0] - 0.3, start.position[1], start.position[2]],
        start.orientation,
    );
    let mut vmax: f64 = 0.0;
    let mut prev_v = 0.0;
    let mut amax: f64 = 0.0;
    for _ in 0..4000 {
        let out = sim.step(&target);
        let v = common::norm(out.robot.linear_velocity);
        vmax = vmax.max(v);
        amax = amax.max((v - prev_v).abs() / 1e-3);
        prev_v = v;
    }
    let end = sim.robot_state().position[0];
    println!("vmax {vmax:.4} m/s, amax {amax:.3} m/s^2, end {end:.5}");
    assert!(vmax <= 0.25 * 1.01, "speed limit: {vmax}");
    assert!(
        vmax >= 0.25 * 0.95,
        "the limit is reached on a 30 cm step: {vmax}"
    );
    assert!(amax <= 2.0 * 1.1, "acceleration limit: {amax}");
    assert!((end - (start.position[0] - 0.3)).abs() < 1e-3);
}
