//! comanip's robot service: the one place a robot joins the cell, behind one contract every backend meets.
//!
//! # The robot contract
//!
//! A backend is whatever stands between the bus and a robot's own interface. It
//!
//! - **publishes `robot/state`** ([`streams::ROBOT_STATE`]) once per robot cycle (1 kHz on a Franka and in the
//!   sim; 500 Hz on a UR's RTDE): the measured pose and twist of the control point (the end-effector frame the
//!   driver commands) in the robot's base frame `base`, stamped with **the robot's clock** (never the PC's), with
//!   `sequence` counting up by one per cycle. The driver ticks once per state, so the state is the cycle's last
//!   message;
//! - **publishes `ft/raw`** ([`streams::FT_RAW`]) at the cycle rate when the robot estimates the external wrench
//!   and no F/T sensor is fitted: the wrench the environment applies to the tool, in the frame of
//!   `robot/state`'s orientation, torque about the control point, same stamp as the state, published before it;
//! - **consumes `robot/command`** ([`streams::ROBOT_COMMAND`]) from the driver only: a pose (and feed-forward
//!   twist) in `base` stamped with the instant of the state it answers. `Follow` tracks it; `Hold` keeps the pose
//!   where the hold began. The backend answers each cycle with the command stamped with that cycle's state,
//!   waiting a bounded time for it (`franka.command_wait_us`) while the driver answers at all; a late or missing
//!   command is answered by braking along the last motion, never by a step, and counted;
//! - **smooths** what it sends so the robot's own velocity, acceleration and jerk limits hold whatever arrives
//!   ([`smoother`]), and refuses non-finite commands (the bus already drops invalid messages);
//! - **maps the robot's errors to the driver's stopped mode**: on a reflex, a protective stop or a broken
//!   real-time link it stops publishing `robot/state`, so the driver stops commanding within its
//!   `timing.state_timeout_s` (fault `state_stale`), logs the robot's own error names, and resumes only after
//!   an explicit, logged recovery an operator asked for ([`franka::Operator`]);
//! - declares the liveliness token `robot` (`sim` for the simulator, which also publishes `sim/truth`, `sim/clock`).
//!
//! Timing: the FCI drops a command that is not back within its 1 ms cycle and aborts the motion after 20 in a
//! row, so a Franka backend runs in the same process as sensing and the driver (`comanip run robot sensing
//! driver`): the state, the wrench and the command then cross no network hop.
//!
//! # Backends
//!
//! `robot.toml`'s `backend` picks one ([`Config`]):
//! - `sim`: comanip's Bullet simulator ([`comanip_sim_node`], `[sim]` takes `comanip run sim`'s keys);
//! - `franka`: a Franka FR3 or Panda through franka-rs ([`franka`]): Cartesian pose motion generator, the arm's
//!   Cartesian impedance controller, `O_F_ext_hat_K` as the wrench source where no F/T sensor is fitted.
//!
//! A UR through RTDE (500 Hz, `servoL` with a look-ahead or `speedL` from the commanded twist) and a KUKA through
//! RSI (4 or 12 ms, pose corrections) are further modules beside [`franka`] with a `backend` value each: they
//! publish and consume the same streams at their robot's cycle, stamp with the robot's clock, smooth to their
//! robot's limits and map their protective stops to a paused `robot/state`.
//!
//! Subscribes: `robot/command`. Publishes: `robot/state`, `ft/raw` (see above).
//!
//! [`streams::ROBOT_STATE`]: comanip_protocol::streams::ROBOT_STATE
//! [`streams::FT_RAW`]: comanip_protocol::streams::FT_RAW
//! [`streams::ROBOT_COMMAND`]: comanip_protocol::streams::ROBOT_COMMAND
#![deny(missing_docs)]

pub mod config;
pub mod convert;
pub mod franka;
pub mod smoother;
mod stats;
pub mod trace;

use comanip_bus::{Bus, Shutdown};
use serde::Serialize;
use thiserror::Error;

pub use config::{Backend, Collision, Config, ConfigError, FrankaConfig, Realtime, Smoothing, WrenchSource};
pub use franka::{FrankaBackendError, FrankaReport, Operator, Probe, probe};
pub use smoother::Smoother;

/// Why the robot service stopped.
#[derive(Debug, Error)]
pub enum Error {
    /// The settings are invalid.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// The sim backend failed.
    #[error(transparent)]
    Sim(#[from] comanip_sim_node::Error),
    /// The Franka backend failed.
    #[error(transparent)]
    Franka(#[from] FrankaBackendError),
}

/// What a run of the robot service did, per backend.
#[derive(Debug, Clone, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Report {
    /// The simulator's report.
    Sim(comanip_sim_node::SimReport),
    /// The Franka backend's report.
    Franka(FrankaReport),
}

/// The report in a few lines for the operator.
pub fn summary(report: &Report) -> String {
    match report {
        Report::Sim(r) => format!(
            "robot (sim): {} steps, {:.3} s simulated in {:.3} s wall, {} commands, {} late, {} refused",
            r.steps, r.simulated_s, r.wall_s, r.commands, r.late_commands, r.rejected_commands
        ),
        Report::Franka(r) => format!(
            "robot (franka, FCI {}): {} cycles in {} motion(s); state-to-command p50 {:.0} us, p99 {:.0} us, max {:.0} us\n\
             robot: states every p50 {:.0} us, p99 {:.0} us, max {:.0} us of wall time ({:.0} Hz)\n\
             robot: {} late commands, {} missed cycles; the robot reported {} lost cycles (lowest success rate {:.3}, \
             {} dropped answers coasted)\n\
             robot: {} smoothed cycles; peak commanded speed {:.3} m/s, acceleration {:.2} m/s^2, jerk {:.0} m/s^3\n\
             robot: implied joint acceleration peak {:.2} rad/s^2, jerk {:.0} rad/s^3 ({})\n\
             robot: errors {:?}, {} recoveries, {}",
            r.server_version,
            r.cycles,
            r.motions,
            r.latency_p50_us,
            r.latency_p99_us,
            r.latency_max_us,
            r.state_gap_p50_us,
            r.state_gap_p99_us,
            r.state_gap_max_us,
            r.state_rate_hz,
            r.late_commands,
            r.missed_cycles,
            r.lost_cycles,
            r.min_success_rate,
            r.reanchored_cycles,
            r.smoothed_cycles,
            r.peak_velocity_m_s,
            r.peak_acceleration_m_s2,
            r.peak_jerk_m_s3,
            r.peak_joint_acceleration_rad_s2,
            r.peak_joint_jerk_rad_s3,
            if r.joint_aware {
                "joint-aware smoothing"
            } else {
                "no kinematic model: Cartesian limits only"
            },
            r.errors,
            r.recoveries,
            if r.finished_at_rest {
                "finished at rest"
            } else {
                "did not finish at rest"
            }
        ),
    }
}

/// Runs the configured backend until it ends or `shutdown`.
pub fn run(bus: &Bus, config: &Config, shutdown: &Shutdown, operator: &Operator) -> Result<Report, Error> {
    config.validate()?;
    Ok(match config.backend {
        Backend::Sim => Report::Sim(comanip_sim_node::run(bus, &config.sim, shutdown)?),
        Backend::Franka => Report::Franka(franka::run(bus, &config.franka, shutdown, operator)?),
    })
}
