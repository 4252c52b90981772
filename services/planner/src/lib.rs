//! comanip planner service: the GP-MPC planner of the paper's section 4 ([`comanip_mpc::Planner`]) on the bus,
//! planning for the moment its plan will be applied.
//!
//! - Subscribes [`streams::ROBOT_STATE`](comanip_protocol::streams::ROBOT_STATE) (tool pose and twist),
//!   [`streams::INTENT_BELIEF`](comanip_protocol::streams::INTENT_BELIEF) (belief over the modes, matched by mode
//!   name), [`streams::SENSING_WRENCH`](comanip_protocol::streams::SENSING_WRENCH) (the measured force, for the
//!   state prediction) and [`streams::DRIVER_STATUS`](comanip_protocol::streams::DRIVER_STATUS) (the impedance
//!   the driver renders now).
//! - Publishes [`streams::PLANNER_PLAN`](comanip_protocol::streams::PLANNER_PLAN): an
//!   [`ImpedancePlan`](comanip_protocol::msgs::ImpedancePlan) per solve, validated before it is sent.
//!
//! Each iteration takes the newest robot state and predicts it forward by the planner's own latency
//! ([`LatencyEstimator`]: the robot time ([`RobotClock`]) that passed between a state's stamp and the publication of the plan made
//! from it, the interquartile mean of the recent measurements) with the admittance dynamics of the models crate, the impedance rendered now
//! and the measured force ([`predict_state`]). The MPC plans from that predicted state, and the plan's stamp is
//! the time the prediction is for: the time step 0 applies. A planner on another machine with a few
//! milliseconds of delay therefore still plans for "now". The library warm-starts each solve from the previous
//! plan shifted by one step. Solves are counted by status ([`PlannerCounters`]). A robot clock that jumps back
//! (a controller reboot, a restarted sim) is a reset ([`ClockGuard`]): the warm start, the latency estimate and
//! the last plan are dropped and planning carries on with the new clock; a state stamped far in the future is
//! set aside (counted) until the next states confirm its clock.
//!
//! The MPC plans the three translational axes; the rotational mass and damping of each step are configured
//! constants and the rotational force reference is zero. [`run`] is the bus wrapper, [`Config`] its settings
//! (`services/planner/planner.toml` holds the defaults).
#![deny(missing_docs)]

mod clock;
mod config;
mod node;
mod plan_msg;
mod predict;

pub use clock::{ClockGuard, StampVerdict};
pub use config::{Config, ConfigError};
pub use node::{Error, PlannerCounters, run, run_counted};
pub use plan_msg::{PlanContext, PlanMessage, solver_status};
pub use predict::{LatencyEstimator, MAX_LATENCY_WINDOW, RobotClock, predict_state};
