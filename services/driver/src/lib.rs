//! comanip's driver: the only process that commands the robot, so it owns safety.
//!
//! Per robot state it renders the admittance of eq. 4 (`f - f_r = M xdd + D xd`, `K = 0`) per axis, with the
//! force reference `f_r`, mass `M` and damping `D` of the planner's time-indexed [`ImpedancePlan`] step
//! `k = floor((now - t0) / step_dt)`, integrated semi-implicitly (eq. 5) into the commanded pose and twist.
//! Around that law it enforces: fallback to a safe impedance along a smooth ramp when the plan expires, hold
//! when the wrench is stale, stamped ahead of the robot clock, silent on the wall clock or invalid, and a
//! protective stop when such a hold lasts (released after a time of healthy inputs); stop when the robot state
//! is stale; a robot clock that jumps back drops every plan and carries on with the new clock, refusing the
//! plans and states from before it still in transport, a state stamped far in the future does not move the
//! clock; plans are judged on the driver's own clock; per-body-region force limits (ISO/TS 15066 Annex A): compliant above the quasi-static limit, a
//! protective stop above the transient one; limits on force reference, velocity, acceleration, workspace and
//! gain rates; refusal of bad plans with the reason counted, and [`check_envelope`]: the planner's bounds
//! within the driver's.
//!
//! - [`Driver`]: the pure core, [`Driver::tick`] (no I/O, `now` from the state's stamp, allocation-free).
//! - [`PlanBuffer`]: a preallocated plan, filled and checked off the real-time thread ([`PlanBuffer::load`]).
//! - [`Config`]: every setting with unit and range (`services/driver/driver.toml`).
//! - [`node::run`]: the bus wrapper. Subscribes `streams::ROBOT_STATE` (ticks once per state),
//!   `streams::SENSING_WRENCH`, `streams::PLANNER_PLAN`; publishes `streams::ROBOT_COMMAND` and
//!   `streams::DRIVER_STATUS` (50 Hz).
//! - [`bench::run_bench`]: tick compute time.
//!
//! ```
//! use comanip_driver::{Config, Driver, StateInput, WrenchInput};
//! let mut driver = Driver::new(&Config::default());
//! let mut state = StateInput {
//!     stamp_ns: 1_000_000_000,
//!     position: [0.7, 0.0, 0.5],
//!     orientation: [0.0, 0.0, 0.0, 1.0],
//!     linear_velocity: [0.0; 3],
//!     angular_velocity: [0.0; 3],
//! };
//! // No plan yet: the safe impedance (10 kg, 600 Ns/m). A person pushes with 12 N along x.
//! for _ in 0..500 {
//!     state.stamp_ns += 1_000_000;
//!     let wrench = WrenchInput { stamp_ns: state.stamp_ns, wrench: [12.0, 0.0, 0.0, 0.0, 0.0, 0.0] };
//!     let command = driver.tick(&state, Some(&wrench)).unwrap();
//!     state.position = command.position;
//! }
//! let v = (state.position[0] - 0.7) / 0.5;
//! assert!((driver.snapshot().mass[0] - 10.0).abs() < 1e-12);
//! assert!(v > 0.018 && v < 0.02, "about 12 N / 600 Ns/m = 0.02 m/s: {v}");
//! ```
//!
//! [`ImpedancePlan`]: comanip_protocol::msgs::ImpedancePlan
#![deny(missing_docs)]

pub mod admittance;
pub mod bench;
mod config;
mod driver;
mod envelope;
mod force_limits;
mod math;
pub mod node;
mod plan;
pub mod timing;

pub use config::{
    Bounds, Config, ConfigError, Fallback, ForceLimits, Integrator, Limits, PlanRules, RotationMode,
    SafeImpedance, Timing, Workspace,
};
pub use driver::{
    Command, Driver, DriverSnapshot, FAULT_NAMES, InputWatch, LIMIT_NAMES, Limit, RESUME_TOLERANCE_M,
    StateInput, WrenchInput, command_is_safe, fault,
};
pub use envelope::{EnvelopeError, PlannerEnvelope, check_envelope};
pub use force_limits::{BodyRegion, RegionLimit};
pub use node::{Error, run};
pub use plan::{PlanBuffer, PlanStep, RejectReason};
