//! Helpers shared by the integration tests.
#![allow(dead_code)]

use comanip_sim::{DT, GRAVITY, RobotCommand, Scenario, SimOutput};

/// The minimal translational admittance law of the tests: `M v' + D v = f_measured`
/// (semi-implicit: `v+ = M/(M + dt D) v + dt/(M + dt D) f`, `x+ = x + dt v+`), rotation held.
/// `f_measured` is the F/T force in the world frame minus the known bias and payload weight.
pub struct Admittance {
    pub mass: f64,
    pub damping: f64,
    pub command: RobotCommand,
    offset: [f64; 3],
}

impl Admittance {
    pub fn new(scenario: &Scenario, initial: RobotCommand, mass: f64, damping: f64) -> Self {
        let b = scenario.sensor.bias;
        let m = scenario.tool.payload_mass_kg;
        Self {
            mass,
            damping,
            command: initial,
            offset: [b[0], b[1], b[2] + m * GRAVITY[2]],
        }
    }

    pub fn update(&mut self, out: &SimOutput) -> RobotCommand {
        // The tests keep the tool's orientation fixed at identity: sensor frame = world frame.
        let f = [
            out.ft_raw[0] - self.offset[0],
            out.ft_raw[1] - self.offset[1],
            out.ft_raw[2] - self.offset[2],
        ];
        let keep = self.mass / (self.mass + DT * self.damping);
        let gain = DT / (self.mass + DT * self.damping);
        let c = &mut self.command;
        for ((v, x), f) in c.linear_velocity.iter_mut().zip(&mut c.position).zip(f) {
            *v = keep * *v + gain * f;
            *x += DT * *v;
        }
        self.command
    }
}

/// A bundled scenario with its TOML edited by `edits` (first occurrence of each string replaced).
pub fn scenario_with(name: &str, edits: &[(&str, &str)]) -> Scenario {
    let text = std::fs::read_to_string(format!("{}/scenarios/{name}.toml", env!("CARGO_MANIFEST_DIR")))
        .expect("read scenario");
    let mut text = text;
    for (from, to) in edits {
        assert!(text.contains(from), "edit target `{from}` not in {name}");
        text = text.replacen(from, to, 1);
    }
    Scenario::from_toml_str(&text, name).expect("edited scenario is valid")
}

pub fn norm(v: [f64; 3]) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}
