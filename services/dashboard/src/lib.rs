//! comanip's live dashboard: the cell drawn in Rerun, a 3D scene and time series.
//!
//! Subscribes to `streams::ROBOT_STATE` (tool pose, velocity), `SENSING_WRENCH` (force), `DRIVER_STATUS`
//! (force reference, mass and damping per axis, driver mode), `INTENT_BELIEF` (belief per mode),
//! `ERGONOMICS_STATE` (the person's arm: shoulder, elbow, hand as a line strip), `PLANNER_PLAN` (the planned
//! trajectory per mode with its covariance ellipsoids, coloured and faded by belief; MPC solve time and
//! status) and `SIM_TRUTH` (contact force, the environment hint); it publishes nothing. Everything is logged on
//! the `sim_time` timeline of the header stamps, and the 1 kHz streams are decimated by stamp
//! ([`Config::max_rate_hz`]). [`dashboard`] connects to a viewer or writes an `.rrd` file ([`Config::save`]);
//! [`run`] is the service form. Rerun is a dependency of this crate only.
#![deny(missing_docs)]

mod config;
mod error;
mod node;
pub mod scene;

pub use config::{Config, DEFAULT_CONNECT_URL};
pub use error::Error;
pub use node::{DashboardReport, TIMELINE, dashboard, run};
