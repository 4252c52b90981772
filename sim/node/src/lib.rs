//! The simulated cell on the bus: runs a [`comanip_sim::Sim`] scenario and stands in for the robot, the F/T
//! sensor, the environment and the person.
//!
//! Subscribes: `robot/command` ([`comanip_protocol::streams::ROBOT_COMMAND`]).
//! Publishes, every 1 ms simulated step: `ft/raw` ([`comanip_protocol::streams::FT_RAW`], sensor frame), `robot/state`
//! ([`comanip_protocol::streams::ROBOT_STATE`], base frame), `sim/truth` ([`comanip_protocol::streams::SIM_TRUTH`]) and `sim/clock`
//! ([`comanip_protocol::streams::SIM_CLOCK`]); every 10 ms `tf` ([`comanip_protocol::streams::TF`]: the flange, F/T sensor,
//! tool tip and hand frames, ids from `[tf]`, [`TfFrames`]).
//!
//! Time: in **lockstep** (the default) the sim publishes step k and waits for the command answering it (a
//! command whose stamp is at least step k's) before stepping on, at most `lockstep_timeout_ms` of wall time;
//! the whole cell then runs as fast as its slowest service allows, deterministically in simulated time. In
//! **real time** it steps at 1 kHz on the wall clock and uses whatever command arrived last, like a robot.
//!
//! The pure conversions between the sim's structs and the protocol's messages are in [`convert`].
#![deny(missing_docs)]

pub mod convert;
mod node;

pub use node::{Config, Error, SimReport, TfFrames, run, run_scenario};
