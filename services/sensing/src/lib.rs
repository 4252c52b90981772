//! comanip's F/T sensing chain: from the raw sensor wrench to the external wrench the driver renders.
//!
//! Per raw sample: plausibility (finite, in range, not saturated, no jump; an implausible sample is not
//! forwarded), tool gravity compensation (payload mass and centre of mass in the sensor frame, following the
//! tool's orientation), tare (the mean of the first samples at rest, and on request: a requested tare is
//! refused while the force is above `tare_max_force_n` or the tool moves, and every tare is logged and reported
//! on `sensing/status` with the old and the new bias), transform into the control frame (robot base frame,
//! torque about the control point) and a 2nd-order Butterworth low-pass.
//!
//! - [`Sensing`]: the pure pipeline, [`Sensing::process`] (no I/O, allocation-free).
//! - [`Butterworth2`]: the filter.
//! - [`Config`]: every setting with unit and range (`services/sensing/sensing.toml`).
//! - [`node::run`]: the bus wrapper. Subscribes `streams::FT_RAW`, `streams::ROBOT_STATE` (orientation),
//!   `streams::SENSING_TARE`; publishes `streams::SENSING_WRENCH` (per raw sample, with the raw stamp) and
//!   `streams::SENSING_STATUS` (10 Hz).
//! - [`bench::run_bench`]: per-sample compute time.
//!
//! ```
//! use comanip_sensing::{Config, Outcome, RawSample, Sensing};
//! let config = Config { tare_samples: 10, ..Config::default() };
//! let mut sensing = Sensing::new(&config);
//! sensing.set_pose([0.0, 0.0, 0.0, 1.0], 0.0); // upright, at rest
//! // Bias 2 N on z plus the 1 kg tool's weight; then a person pushes with 5 N along the sensor's x.
//! let at_rest = [0.0, 0.0, 2.0 - 9.81, 0.0, 0.0, 0.0];
//! for k in 0..10 {
//!     sensing.process(&RawSample { stamp_ns: k, wrench: at_rest });
//! }
//! let pushed = [5.0, 0.0, 2.0 - 9.81, 0.0, 0.0, 0.0];
//! let mut out = [0.0; 6];
//! for k in 10..100 {
//!     if let Outcome::Wrench(w) = sensing.process(&RawSample { stamp_ns: k, wrench: pushed }) {
//!         out = w;
//!     }
//! }
//! assert!((out[0] - 5.0).abs() < 1e-6 && out[2].abs() < 1e-9);
//! // The tool's weight acts 5 cm below the sensor; with no offset the torque is the 5 N push's: none here.
//! assert!(out[4].abs() < 1e-9);
//! ```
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
pub use pipeline::{
    FAULT_NAMES, Implausible, Outcome, RawSample, Sensing, SensingSnapshot, TareEvent, TareRefusal, fault,
};
