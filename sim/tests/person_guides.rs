//! The person alone moves a low-impedance tool to their goal (admittance law in the test).

mod common;

use comanip_sim::{Scenario, Sim};

fn free_person_scenario(behaviour: &str) -> Scenario {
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
    // Goal 20 cm to the side and 5 cm down (hand = flange - 5 cm).
    for (from, to) in [
        (
            "waypoints_m = [[0.7, 0.0, 0.36]]",
            "waypoints_m = [[0.5, 0.1, 0.40]]",
        ),
        ("behaviour = \"pull\"", &format!("behaviour = \"{behaviour}\"")),
    ] {
        assert!(text.contains(from));
        text = text.replacen(from, to, 1);
    }
    Scenario::from_toml_str(&text, "free-person").expect("valid")
}

fn run(behaviour: &str, mass: f64, damping: f64, seconds: f64) -> (f64, f64) {
    let scenario = free_person_scenario(behaviour);
    let mut sim = Sim::new(scenario.clone()).expect("sim");
    let goal = sim.goals()[0].waypoints[0];
    let mut adm = common::Admittance::new(&scenario, sim.initial_command(), mass, damping);
    let mut cmd = sim.initial_command();
    let mut last = None;
    let mut peak_force: f64 = 0.0;
    for _ in 0..(seconds * 1000.0) as usize {
        let out = sim.step(&cmd);
        cmd = adm.update(&out);
        peak_force = peak_force.max(common::norm(out.truth.human_force));
        last = Some(out);
    }
    let out = last.expect("stepped");
    let hand = out.truth.hand;
    let err = common::norm([hand[0] - goal[0], hand[1] - goal[1], hand[2] - goal[2]]);
    (err, peak_force)
}

#[test]
fn person_pulls_low_impedance_tool_to_goal() {
    let (err, peak) = run("pull", 5.0, 200.0, 8.0);
    println!(
        "pull: hand {:.1} mm from goal after 8 s, peak hand force {peak:.1} N",
        err * 1e3
    );
    assert!(err < 0.01, "hand {err} m from the goal");
    assert!(peak <= 30.0 + 2.0, "saturated near 30 N (plus noise): {peak}");
    // A stiff robot (no admittance) would not move: check the same person cannot move it far.
    let (err_stiff, _) = run("pull", 5.0, 1e6, 8.0);
    assert!(err_stiff > 0.2, "with huge damping the tool stays: {err_stiff}");
}

#[test]
fn demonstration_guides_tool_to_goal() {
    let (err, _) = run("demonstrate", 5.0, 200.0, 10.0);
    println!("demonstrate: hand {:.1} mm from goal after 10 s", err * 1e3);
    assert!(err < 0.01, "hand {err} m from the goal");
}
