//! Two runs with one seed give bit-identical output streams; another seed differs.

mod common;

use comanip_sim::{Scenario, Sim, SimOutput};

fn bits(out: &SimOutput, into: &mut Vec<u64>) {
    let t = &out.truth;
    into.push(out.step);
    into.push(out.time_s.to_bits());
    let r = &out.robot;
    for v in r
        .position
        .iter()
        .chain(&r.orientation)
        .chain(&r.linear_velocity)
        .chain(&r.angular_velocity)
        .chain(&out.ft_raw)
        .chain(&t.human_force)
        .chain(&t.human_torque)
        .chain(&t.contact_force)
        .chain(&t.contact_torque)
        .chain(&t.disturbance_force)
        .chain(&t.disturbance_torque)
        .chain(&t.ft_true)
        .chain(&t.ft_offset)
        .chain(&t.attractor)
        .chain(&t.hand)
        .chain(&t.shoulder)
    {
        into.push(v.to_bits());
    }
    into.push(t.goal_index as u64);
    into.push(u64::from(t.in_contact));
    into.push(u64::from(t.contact_points));
    into.push(t.penetration_m.to_bits());
}

fn stream(scenario: &Scenario, seconds: f64) -> Vec<u64> {
    let mut sim = Sim::new(scenario.clone()).expect("sim");
    let mut adm = common::Admittance::new(scenario, sim.initial_command(), 5.0, 500.0);
    let mut cmd = sim.initial_command();
    let mut out = Vec::new();
    for _ in 0..(seconds * 1000.0) as usize {
        let o = sim.step(&cmd);
        cmd = adm.update(&o);
        bits(&o, &mut out);
    }
    out
}

#[test]
fn same_seed_gives_bit_identical_streams() {
    for name in Scenario::builtin_names() {
        let scenario = Scenario::builtin(name).expect("builtin");
        let a = stream(&scenario, 3.0);
        let b = stream(&scenario, 3.0);
        assert_eq!(a.len(), b.len());
        assert!(a == b, "{name}: two runs with one seed differ");
        let c = stream(&scenario.clone().with_seed(scenario.seed + 1), 3.0);
        assert!(a != c, "{name}: another seed must change the noise");
    }
}

#[test]
fn simulations_on_other_threads_are_identical_too() {
    let scenario = Scenario::builtin("peg-in-hole").expect("builtin");
    let here = stream(&scenario, 2.0);
    let s2 = scenario.clone();
    let there = std::thread::spawn(move || stream(&s2, 2.0))
        .join()
        .expect("thread");
    assert!(here == there);
}

#[test]
fn seed_moves_the_contact_surface_in_the_variance_scenario() {
    let base = Scenario::builtin("contact-variance").expect("builtin");
    let shifts: Vec<f64> = (0..5)
        .map(|s| {
            Sim::new(base.clone().with_seed(s))
                .expect("sim")
                .environment()
                .position_shift_m
        })
        .collect();
    println!("contact shifts over seeds 0..5: {shifts:?}");
    assert!(shifts.iter().all(|s| s.abs() <= 0.01));
    let spread =
        shifts.iter().copied().fold(f64::MIN, f64::max) - shifts.iter().copied().fold(f64::MAX, f64::min);
    assert!(spread > 0.005, "positions vary between trials: {shifts:?}");
}
