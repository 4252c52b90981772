//! Benchmark: simulated seconds per wall second for every bundled scenario, in lockstep with
//! the full sensor model, driven by a minimal admittance law so the contacts really happen.

use std::time::Instant;

use serde::Serialize;

use crate::math::{add, rotate, scale, sub};
use crate::robot::RobotCommand;
use crate::scenario::{DT, Scenario};
use crate::sim::{GRAVITY, Sim, SimError, SimOutput};

/// Benchmark settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BenchConfig {
    /// Simulated time per run, s (default 5).
    pub simulated_s: f64,
    /// Runs per scenario; the median is reported (default 5).
    pub repeats: usize,
}

impl Default for BenchConfig {
    fn default() -> Self {
        Self {
            simulated_s: 5.0,
            repeats: 5,
        }
    }
}

/// Real-time factors (simulated s per wall s, 1 kHz steps, one core), medians over the repeats.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SimBenchReport {
    /// contact-soft scenario.
    pub contact_soft_realtime_factor: f64,
    /// contact-variance scenario.
    pub contact_variance_realtime_factor: f64,
    /// contact-stiff scenario.
    pub contact_stiff_realtime_factor: f64,
    /// rail scenario.
    pub rail_realtime_factor: f64,
    /// polishing scenario.
    pub polishing_realtime_factor: f64,
    /// peg-in-hole scenario.
    pub peg_in_hole_realtime_factor: f64,
    /// Slowest of the above.
    pub min_realtime_factor: f64,
    /// Wall time of one step in the slowest scenario (median run), us.
    pub max_step_us: f64,
    /// Simulated time per run, s.
    pub simulated_s: f64,
    /// Runs per scenario.
    pub repeats: usize,
}

impl std::fmt::Display for SimBenchReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "sim benchmark: {} s simulated per run, median of {} runs, 1 kHz lockstep",
            self.simulated_s, self.repeats
        )?;
        writeln!(
            f,
            "{:<18} {:>16} {:>10}",
            "scenario", "realtime factor", "us/step"
        )?;
        for (name, rtf) in [
            ("contact-soft", self.contact_soft_realtime_factor),
            ("contact-variance", self.contact_variance_realtime_factor),
            ("contact-stiff", self.contact_stiff_realtime_factor),
            ("rail", self.rail_realtime_factor),
            ("polishing", self.polishing_realtime_factor),
            ("peg-in-hole", self.peg_in_hole_realtime_factor),
        ] {
            writeln!(f, "{name:<18} {rtf:>15.1}x {:>10.2}", 1e3 / rtf)?;
        }
        write!(
            f,
            "{:<18} {:>15.1}x (goal >= 50x)",
            "slowest", self.min_realtime_factor
        )
    }
}

/// The translational admittance `M v' + D v = f` (Eq. 5, semi-implicit as in the authors' code) that
/// drives the benchmark; rotation held. Not the project's driver, just enough to make contact.
#[derive(Debug, Clone)]
pub(crate) struct BenchAdmittance {
    mass: f64,
    damping: f64,
    command: RobotCommand,
    offset: [f64; 3],
}

impl BenchAdmittance {
    pub(crate) fn new(sim: &Sim, mass: f64, damping: f64) -> Self {
        let s = sim.scenario();
        let b = s.sensor.bias;
        let weight = scale(GRAVITY, s.tool.payload_mass_kg);
        Self {
            mass,
            damping,
            command: sim.initial_command(),
            // Sensor frame = world frame at the start: bias and payload weight removed.
            offset: add([b[0], b[1], b[2]], weight),
        }
    }

    pub(crate) fn update(&mut self, out: &SimOutput) -> RobotCommand {
        let f_sensor = [out.ft_raw[0], out.ft_raw[1], out.ft_raw[2]];
        let f = sub(rotate(out.robot.orientation, f_sensor), self.offset);
        let v = self.command.linear_velocity;
        let keep = self.mass / (self.mass + DT * self.damping);
        let v = add(scale(v, keep), scale(f, DT / (self.mass + DT * self.damping)));
        self.command.linear_velocity = v;
        self.command.position = add(self.command.position, scale(v, DT));
        self.command
    }
}

fn run_once(scenario: &Scenario, steps: u64) -> Result<f64, SimError> {
    let mut sim = Sim::new(scenario.clone())?;
    let mut driver = BenchAdmittance::new(&sim, 5.0, 500.0);
    let mut command = sim.initial_command();
    let start = Instant::now();
    for _ in 0..steps {
        let out = sim.step(&command);
        command = driver.update(&out);
    }
    Ok(start.elapsed().as_secs_f64())
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    if v.is_empty() {
        return f64::NAN;
    }
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// Runs every bundled scenario `repeats` times for `simulated_s` and reports median real-time
/// factors.
pub fn run_bench(config: &BenchConfig) -> Result<SimBenchReport, SimError> {
    let simulated_s = config.simulated_s.clamp(0.01, 3600.0);
    let repeats = config.repeats.max(1);
    let steps = (simulated_s / DT).round() as u64;
    let mut factors: Vec<(&str, f64)> = Vec::new();
    for name in Scenario::builtin_names() {
        let scenario = Scenario::builtin(name)?;
        let mut walls = Vec::with_capacity(repeats);
        // One discarded warm-up run (page faults, caches, CPU clock).
        run_once(&scenario, steps.min(500))?;
        for _ in 0..repeats {
            walls.push(run_once(&scenario, steps)?);
        }
        let wall = median(walls);
        factors.push((name, steps as f64 * DT / wall.max(1e-12)));
    }
    let min = factors.iter().map(|(_, f)| *f).fold(f64::INFINITY, f64::min);
    let get = |name: &str| {
        factors
            .iter()
            .find(|(n, _)| *n == name)
            .map_or(f64::NAN, |(_, f)| *f)
    };
    Ok(SimBenchReport {
        contact_soft_realtime_factor: get("contact-soft"),
        contact_variance_realtime_factor: get("contact-variance"),
        contact_stiff_realtime_factor: get("contact-stiff"),
        rail_realtime_factor: get("rail"),
        polishing_realtime_factor: get("polishing"),
        peg_in_hole_realtime_factor: get("peg-in-hole"),
        min_realtime_factor: min,
        max_step_us: 1e3 / min,
        simulated_s,
        repeats,
    })
}
