//! The bundled task scenarios play out as in the paper when a low-impedance admittance law
//! (in the test, M = 5 kg) lets the person guide the tool.

mod common;

use comanip_sim::{Scenario, Sim, SimOutput};

fn run(name: &str, damping: f64) -> (Sim, Vec<SimOutput>) {
    let scenario = Scenario::builtin(name).expect("builtin");
    let mut sim = Sim::new(scenario.clone()).expect("sim");
    let mut adm = common::Admittance::new(&scenario, sim.initial_command(), 5.0, damping);
    let mut cmd = sim.initial_command();
    let mut outs = Vec::new();
    for _ in 0..(scenario.duration_s * 1000.0) as usize {
        let o = sim.step(&cmd);
        cmd = adm.update(&o);
        outs.push(o);
    }
    (sim, outs)
}

/// Lowest point of the tip/peg (11 cm below the flange).
fn tip(o: &SimOutput) -> [f64; 3] {
    let p = o.robot.position;
    [p[0], p[1], p[2] - 0.11]
}

#[test]
fn peg_goes_into_the_hole_the_person_switched_to() {
    let (sim, outs) = run("peg-in-hole", 600.0);
    let holes = sim.environment().holes_m.clone();
    let last = outs.last().expect("ran");
    let p = tip(last);
    println!("peg end {p:?}, holes {holes:?}, goal {}", last.truth.goal_name);
    assert_eq!(&*last.truth.goal_name, "right");
    assert_eq!(last.truth.goal_index, 1);
    let at_switch = &outs[3999];
    assert_eq!(&*at_switch.truth.goal_name, "left");
    // Inserted: below the plate top, within the right hole's clearance.
    assert!(p[2] < holes[1][2] - 0.02, "peg inserted: end at z = {}", p[2]);
    assert!((p[0] - holes[1][0]).abs() < 0.003 && (p[1] - holes[1][1]).abs() < 0.003);
    assert!(
        outs.iter().any(|o| o.truth.in_contact),
        "the peg touches the hole"
    );
}

#[test]
fn rail_goal_varies_along_the_rail_only() {
    let mut ys = Vec::new();
    for seed in [4, 5, 6] {
        let scenario = Scenario::builtin("rail").expect("builtin").with_seed(seed);
        let mut sim = Sim::new(scenario.clone()).expect("sim");
        let goal = *sim.goals()[0].waypoints.last().expect("goal");
        let mut adm = common::Admittance::new(&scenario, sim.initial_command(), 5.0, 300.0);
        let mut cmd = sim.initial_command();
        let mut last = None;
        for _ in 0..(scenario.duration_s * 1000.0) as usize {
            let o = sim.step(&cmd);
            cmd = adm.update(&o);
            last = Some(o);
        }
        let o = last.expect("ran");
        let p = tip(&o);
        let floor = sim.environment().surface_point_m;
        println!(
            "seed {seed}: goal y {:.3}, tip {p:?}, contact {}",
            goal[1], o.truth.in_contact
        );
        assert!((p[0] - floor[0]).abs() < 0.006, "in the slot: x {}", p[0]);
        assert!((p[2] - floor[2]).abs() < 0.002, "on the rail floor: z {}", p[2]);
        assert!((p[1] - goal[1]).abs() < 0.01, "at the goal along the rail");
        assert!(o.truth.in_contact);
        ys.push(goal[1]);
    }
    let spread = ys.iter().copied().fold(f64::MIN, f64::max) - ys.iter().copied().fold(f64::MAX, f64::min);
    assert!(spread > 0.02, "goal positions along the rail vary: {ys:?}");
}

#[test]
fn polishing_follows_the_path_in_contact() {
    let (sim, outs) = run("polishing", 300.0);
    let path = sim.goals()[0].waypoints.clone();
    let end = *path.last().expect("path");
    let last = outs.last().expect("ran");
    println!("hand {:?}, path end {end:?}", last.truth.hand);
    assert!((last.truth.hand[0] - end[0]).abs() < 0.02 && (last.truth.hand[1] - end[1]).abs() < 0.02);
    // In contact along the path (after the first second), pressing a few newtons.
    let pressing: Vec<f64> = outs[3000..].iter().map(|o| o.truth.contact_force[2]).collect();
    let in_contact = outs[3000..].iter().filter(|o| o.truth.in_contact).count();
    let mean = pressing.iter().sum::<f64>() / pressing.len() as f64;
    println!(
        "in contact {in_contact} of {} steps, mean normal force {mean:.1} N",
        pressing.len()
    );
    assert!(in_contact as f64 > 0.95 * pressing.len() as f64);
    assert!(mean > 3.0 && mean < 20.0);
    // The corner: the hand passed the middle waypoint.
    assert!(
        outs.iter()
            .any(|o| (o.truth.hand[0] - path[1][0]).abs() < 0.01
                && (o.truth.hand[1] - path[1][1]).abs() < 0.01)
    );
}

#[test]
fn shoulder_follows_when_the_hand_is_out_of_reach() {
    let (_, outs) = run("polishing", 300.0);
    for o in &outs {
        let d = [
            o.truth.hand[0] - o.truth.shoulder[0],
            o.truth.hand[1] - o.truth.shoulder[1],
            o.truth.hand[2] - o.truth.shoulder[2],
        ];
        assert!(
            common::norm(d) <= 0.9 * 0.95 + 1e-9,
            "within reach: {}",
            common::norm(d)
        );
    }
}
