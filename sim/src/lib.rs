//! Bullet-based contact simulator standing in for the robot, the environment and the person.
//!
//! A [`Scenario`] (TOML, see `sim/README.md`; six are bundled, [`Scenario::builtin`]) describes a
//! position-controlled robot carrying a tool behind an F/T sensor, a compliant environment (table,
//! rail, plate with holes), a person pulling the tool towards scripted goals, a polishing
//! disturbance and the sensor's errors. [`Sim`] runs it in deterministic 1 ms lockstep:
//! [`Sim::step`] takes a [`RobotCommand`] and returns a [`SimOutput`] with the measured
//! [`RobotState`], the raw F/T wrench and the ground [`Truth`]. The simulated clock is owned by
//! the sim; [`Pacer`] paces a loop against a wall [`Clock`] for real-time use.
//!
//! ```
//! use comanip_sim::{Scenario, Sim};
//! let mut sim = Sim::new(Scenario::builtin("contact-soft")?)?;
//! let hold = sim.initial_command();
//! let out = sim.step(&hold);
//! assert_eq!(out.step, 1);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
#![deny(missing_docs)]

mod bench;
mod disturbance;
mod environment;
mod ffi;
mod math;
mod pacing;
mod person;
mod robot;
mod scenario;
mod sensor;
mod sim;

pub use bench::{BenchConfig, SimBenchReport, run_bench};
pub use environment::EnvironmentTruth;
pub use pacing::{Clock, MonotonicClock, Pacer, Tick};
pub use person::Goal;
pub use robot::{RobotCommand, RobotState};
pub use scenario::{
    AlignConfig, Behaviour, ContactConfig, DT, DisturbanceConfig, EnvironmentConfig, GoalConfig, GoalSwitch,
    PersonConfig, PersonVariation, RobotConfig, Scenario, ScenarioError, SensorConfig, TipShape, ToolConfig,
};
pub use sim::{GRAVITY, Sim, SimError, SimOutput, Truth, point_in_world};
