//! comanip's F/T sensing chain: from the raw sensor wrench to the external wrench the driver renders.
//!
//! Per raw sample: plausibility (finite, in range, not saturated, no jump; an implausible sample is not
//! forwarded), tool gravity compensation (payload mass and centre of mass in the sensor frame, following the
//! tool's orientation), tare (the mean of the first samples at rest, and on request), transform into the control
//! frame (robot base frame, torque about the control point) and a 2nd-order Butterworth low-pass.
//!
//! - [`Sensing`]: the pure pipeline, [`Sensing::process`] (no I/O, allocation-free).
//! - [`Butterworth2`]: the filter.
//! - [`Config`]: every setting with unit and range (`services/sensing/sensing.toml`).
//! - [`node::run`]: the bus wrapper. Subscribes `streams::FT_RAW`, `streams::ROBOT_STATE` (orientation),
//!   `streams::SENSING_TARE`; publishes `streams::SENSING_WRENCH` (per raw sample, with the raw stamp) and
//!   `streams::SENSING_STATUS` (10 Hz).
//! - [`bench::run_bench`]: per-sample compute time.
#![deny(missing_docs)]

pub mod bench;
mod config;
mod filter;
mod math;
pub mod node;
mod pipeline;

pub use config::{Config, ConfigError, Plausibility, Tool};
pub use filter::Butterworth2;
pub use node::{Error, run};
pub use pipeline::{FAULT_NAMES, Implausible, Outcome, RawSample, Sensing, SensingSnapshot, fault};
