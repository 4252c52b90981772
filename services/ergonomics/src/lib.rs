//! comanip ergonomics service: the person's arm holding the tool, its joint torques and the ergonomic cost
//! (paper section 3.3 and 4.2.2, eqs. 10, 11 and 15).
//!
//! - Subscribes [`streams::ROBOT_STATE`](comanip_protocol::streams::ROBOT_STATE) (the tool position) and
//!   [`streams::SENSING_WRENCH`](comanip_protocol::streams::SENSING_WRENCH) (the force on the tool).
//! - Publishes [`streams::ERGONOMICS_STATE`](comanip_protocol::streams::ERGONOMICS_STATE): an
//!   [`Ergonomics`](comanip_protocol::msgs::Ergonomics) message at a configured rate (100 Hz by default),
//!   decimating the robot states by their stamps.
//!
//! [`ArmEvaluator`] is the computation, with no I/O: the closed-form inverse kinematics with `q3 = 0` and the hand
//! at the tool point (the paper's `x^H = x`), the Jacobian, `tau = J^T f`, the manipulability and
//! `tau^T Q tau`, all from [`comanip_models::HumanArm`]. A tool out of reach gives `reachable = false` and the arm
//! stretched (or folded) towards the tool along the shoulder-tool line: finite values, never NaN.
//! [`Decimator`] picks the states to publish by their stamps. [`run`] is the bus wrapper, [`Config`] its settings
//! (`services/ergonomics/ergonomics.toml` holds the defaults).
//!
//! Force convention: `f` in eq. 11 is the force the person's hand exerts on the tool, taken as the measured force
//! on the tool (sensing/wrench, whose axes are the base frame's). Then `tau = J^T f` are the joint torques the
//! person's muscles produce to push the tool that way (the static balance `tau + J^T f_ext = 0` with the tool's
//! reaction `f_ext = -f` on the hand). The cost is quadratic, so the sign does not change it; it fixes the sign of
//! the published torques. In contact with the environment the sensor also measures the contact force, which the
//! person does not carry; this service cannot separate the two and reports the total.
#![deny(missing_docs)]

mod config;
mod evaluator;
mod node;

pub use config::{Config, ConfigError};
pub use evaluator::{ArmEvaluator, ArmSnapshot, Decimator};
pub use node::{ErgonomicsCounters, Error, run, run_counted};
