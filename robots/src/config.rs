//! `robot.toml`: which backend, and its settings, validated in one place.

use std::path::Path;

use serde::{Deserialize, Serialize};
use thiserror::Error;

/// A bad robot configuration: the key, the value and what is allowed.
#[derive(Debug, Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("cannot read {path}: {reason}")]
    Io {
        /// The file.
        path: String,
        /// Why.
        reason: String,
    },
    /// The TOML does not parse, has an unknown key or an unknown backend.
    #[error("robot config: {0}")]
    Parse(String),
    /// A value is outside its range.
    #[error("robot.{key} = {value}: must be {range}")]
    Invalid {
        /// Dotted key below `robot.`.
        key: String,
        /// The value found.
        value: String,
        /// The allowed range.
        range: String,
    },
    /// The sim backend's settings are invalid.
    #[error(transparent)]
    Sim(#[from] comanip_sim_node::Error),
}

/// Which robot serves the contract.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Backend {
    /// comanip's Bullet simulator (`[sim]`, the same keys as `comanip run sim`).
    Sim,
    /// A Franka FR3 (FCI v10) or Panda (FCI v5) through franka-rs (`[franka]`).
    Franka,
}

/// Realtime scheduling of the FCI thread (franka-rs's `RealtimeConfig`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Realtime {
    /// Require a realtime kernel and run the FCI thread at the highest `SCHED_FIFO` priority; fail when either is
    /// impossible (libfranka's default, what a real arm needs).
    Enforce,
    /// Run on any kernel at the normal priority: for franka-sim and exploratory work (cycles will be lost under
    /// load).
    Ignore,
}

/// Where the cell's wrench comes from on a Franka.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum WrenchSource {
    /// Franka's estimate of the external wrench from its joint torque sensors (`O_F_ext_hat_K`), published on
    /// `ft/raw` in the end-effector frame: for an arm without an F/T sensor.
    ExternalWrenchEstimate,
    /// None from the robot: an F/T sensor's driver publishes `ft/raw`.
    None,
}

/// The robot service's settings (`robots/robot.toml` holds the documented defaults).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Config {
    /// `sim` or `franka`.
    pub backend: Backend,
    /// Settings of the sim backend.
    #[serde(default)]
    pub sim: comanip_sim_node::Config,
    /// Settings of the Franka backend.
    #[serde(default)]
    pub franka: FrankaConfig,
}

impl Default for Config {
    fn default() -> Self {
        Self {
            backend: Backend::Sim,
            sim: comanip_sim_node::Config::default(),
            franka: FrankaConfig::default(),
        }
    }
}

/// Smoothing of the driver's commands before they reach the arm: per-cycle limits on the commanded Cartesian
/// twist, its rate and its jerk (libfranka's `limitRate` with these values). Each must be positive and at most
/// Franka's own limit (in brackets), so franka-rs's rate limiter behind it, at Franka's limits, never has to cut.
///
/// The arm judges a Cartesian stream on the joint trajectory its inverse kinematics makes of it too (the reflex
/// `cartesian_motion_generator_joint_velocity_discontinuity` when a joint's acceleration passes 10 rad/s^2 on an
/// FR3): at the ready pose `J^+` maps 1 m/s^2 to about 3 rad/s^2 on joints 2 and 4, so Franka's own Cartesian
/// limits are far beyond what the joints allow. With the kinematic model loaded, the acceleration and jerk limits
/// are lowered per cycle to keep the implied joint acceleration and jerk within `max_joint_acceleration_rad_s2`
/// and `max_joint_jerk_rad_s3` ([`crate::Smoother::set_joint_gains`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Smoothing {
    /// m/s (3.0). Default 1.0.
    pub max_velocity_m_s: f64,
    /// m/s^2 (9.0). Default 2.0 (the driver's own `limits.max_acceleration_m_s2`).
    pub max_acceleration_m_s2: f64,
    /// m/s^3 (4500). Default 1000.
    pub max_jerk_m_s3: f64,
    /// rad/s (2.5). Default 1.0.
    pub max_angular_velocity_rad_s: f64,
    /// rad/s^2 (17). Default 6.0.
    pub max_angular_acceleration_rad_s2: f64,
    /// rad/s^3 (8500). Default 3000.
    pub max_angular_jerk_rad_s3: f64,
    /// Joint acceleration the smoothed command may imply, rad/s^2 (10 on an FR3, 7.5 on a Panda's joint 2).
    /// Default 5.0.
    pub max_joint_acceleration_rad_s2: f64,
    /// Joint jerk the smoothed command may imply, rad/s^3 (5000 on an FR3, 3750 on a Panda's joint 2). Default
    /// 2500.
    pub max_joint_jerk_rad_s3: f64,
}

impl Default for Smoothing {
    fn default() -> Self {
        Self {
            max_velocity_m_s: 1.0,
            max_acceleration_m_s2: 2.0,
            max_jerk_m_s3: 1000.0,
            max_angular_velocity_rad_s: 1.0,
            max_angular_acceleration_rad_s2: 6.0,
            max_angular_jerk_rad_s3: 3000.0,
            max_joint_acceleration_rad_s2: 5.0,
            max_joint_jerk_rad_s3: 2500.0,
        }
    }
}

/// Franka's collision thresholds (`setCollisionBehavior`): above the upper one a reflex stops the arm.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Collision {
    /// Joint torque thresholds, N m, lower (contact) then upper (collision) per joint; each in (0, 100].
    pub joint_torque_nm: [[f64; 7]; 2],
    /// Cartesian force/torque thresholds, N and N m, lower then upper per axis; each in (0, 200].
    pub cartesian_wrench: [[f64; 6]; 2],
}

impl Default for Collision {
    fn default() -> Self {
        // libfranka's examples_common `setDefaultBehavior`.
        Self {
            joint_torque_nm: [[20.0, 20.0, 18.0, 18.0, 16.0, 14.0, 12.0]; 2],
            cartesian_wrench: [[20.0, 20.0, 20.0, 25.0, 25.0, 25.0]; 2],
        }
    }
}

/// Settings of the Franka backend.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FrankaConfig {
    /// The control box's FCI address, optionally `host:port` (port 1337 by default). Default `172.16.0.2`.
    pub host: String,
    /// `enforce` (a real arm) or `ignore` (franka-sim, ordinary kernels). Default `enforce`.
    pub realtime: Realtime,
    /// `SCHED_FIFO` priority of the FCI thread, in [1, 99]: above every other thread of the process (zenoh's,
    /// sensing's, the driver's status thread, which share one priority when the process is started under
    /// `chrt`), so none of them delays the robot's answer. Unset: 99 with `realtime = "enforce"` (libfranka's),
    /// the inherited scheduling with `ignore`. With `ignore` a priority that cannot be set is logged, not fatal.
    pub fci_priority: Option<i32>,
    /// `external_wrench_estimate` (`O_F_ext_hat_K` on `ft/raw`) or `none` (an F/T sensor). Default
    /// `external_wrench_estimate`.
    pub wrench_source: WrenchSource,
    /// Sign applied to `O_F_ext_hat_K` to make it the wrench the environment applies to the tool (`ft/raw`'s
    /// convention): -1 or 1. Default -1: the estimate is the wrench the robot exerts. Check it with the first
    /// safe test (README, *Running on a Franka*).
    pub external_wrench_sign: f64,
    /// Longest wait, per robot state, for the driver's command answering it, us; after it the cycle is answered
    /// with the last command extrapolated at a braking velocity and counted late. Only while a driver answers: with
    /// no command in the last 20 ms ([`crate::franka::DRIVER_SILENT_NS`]) the cycle brakes at once. In [50, 900];
    /// default 500 (the FCI drops a command that is not back within the 1 ms cycle).
    pub command_wait_us: f64,
    /// franka-rs's rate limiter at Franka's limits behind comanip's own smoothing. Default true.
    pub franka_rate_limiting: bool,
    /// franka-rs's first-order low-pass on the commanded pose, Hz, in (0, 1000]; 1000 turns it off. Default 100
    /// (libfranka's default).
    pub cutoff_frequency_hz: f64,
    /// Cartesian impedance of Franka's internal controller, N/m (x, y, z) and N m/rad; each in [0, 3000] and
    /// [0, 300]. Default [3000, 3000, 3000, 300, 300, 300].
    pub cartesian_stiffness: [f64; 6],
    /// Collision thresholds.
    pub collision: Collision,
    /// Smoothing limits.
    pub smoothing: Smoothing,
    /// Run this long, then bring the arm to rest and finish the motion (the first safe test, scripted runs), s;
    /// none: until shut down. In (0, 86400].
    pub duration_s: Option<f64>,
    /// Flight recorder: when set, the last 60 s of cycles (command, smoothed command, its derivatives, the joint
    /// acceleration and jerk they imply, timing) are written to this CSV file whenever a motion ends, a reflex
    /// included. Unset by default.
    pub trace_path: Option<std::path::PathBuf>,
}

impl Default for FrankaConfig {
    fn default() -> Self {
        Self {
            host: "172.16.0.2".into(),
            realtime: Realtime::Enforce,
            fci_priority: None,
            wrench_source: WrenchSource::ExternalWrenchEstimate,
            external_wrench_sign: -1.0,
            command_wait_us: 500.0,
            franka_rate_limiting: true,
            cutoff_frequency_hz: 100.0,
            cartesian_stiffness: [3000.0, 3000.0, 3000.0, 300.0, 300.0, 300.0],
            collision: Collision::default(),
            smoothing: Smoothing::default(),
            duration_s: None,
            trace_path: None,
        }
    }
}

fn check(key: &str, value: f64, ok: bool, range: &str) -> Result<(), ConfigError> {
    if ok && value.is_finite() {
        Ok(())
    } else {
        Err(ConfigError::Invalid {
            key: key.to_owned(),
            value: value.to_string(),
            range: range.to_owned(),
        })
    }
}

fn in_open_closed(key: &str, value: f64, lo: f64, hi: f64) -> Result<(), ConfigError> {
    check(key, value, value > lo && value <= hi, &format!("in ({lo}, {hi}]"))
}

impl FrankaConfig {
    /// Checks every key's range.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if self.host.trim().is_empty() {
            return Err(ConfigError::Invalid {
                key: "franka.host".into(),
                value: format!("{:?}", self.host),
                range: "a host name or address, optionally with :port".into(),
            });
        }
        if let Some(p) = self.fci_priority
            && !(1..=99).contains(&p)
        {
            return Err(ConfigError::Invalid {
                key: "franka.fci_priority".into(),
                value: p.to_string(),
                range: "in [1, 99]".into(),
            });
        }
        let s = self.external_wrench_sign;
        check("franka.external_wrench_sign", s, s == 1.0 || s == -1.0, "-1 or 1")?;
        let w = self.command_wait_us;
        check(
            "franka.command_wait_us",
            w,
            (50.0..=900.0).contains(&w),
            "in [50, 900] us",
        )?;
        in_open_closed(
            "franka.cutoff_frequency_hz",
            self.cutoff_frequency_hz,
            0.0,
            1000.0,
        )?;
        for (i, &k) in self.cartesian_stiffness.iter().enumerate() {
            let max = if i < 3 { 3000.0 } else { 300.0 };
            check(
                &format!("franka.cartesian_stiffness[{i}]"),
                k,
                (0.0..=max).contains(&k),
                &format!("in [0, {max}]"),
            )?;
        }
        for (row, name) in self.collision.joint_torque_nm.iter().zip(["lower", "upper"]) {
            for (j, &v) in row.iter().enumerate() {
                in_open_closed(
                    &format!("franka.collision.joint_torque_nm ({name}, joint {})", j + 1),
                    v,
                    0.0,
                    100.0,
                )?;
            }
        }
        for (row, name) in self.collision.cartesian_wrench.iter().zip(["lower", "upper"]) {
            for (j, &v) in row.iter().enumerate() {
                in_open_closed(
                    &format!("franka.collision.cartesian_wrench ({name}, axis {j})"),
                    v,
                    0.0,
                    200.0,
                )?;
            }
        }
        let m = &self.smoothing;
        for (key, value, franka) in [
            ("max_velocity_m_s", m.max_velocity_m_s, 3.0),
            ("max_acceleration_m_s2", m.max_acceleration_m_s2, 9.0),
            ("max_jerk_m_s3", m.max_jerk_m_s3, 4500.0),
            ("max_angular_velocity_rad_s", m.max_angular_velocity_rad_s, 2.5),
            (
                "max_angular_acceleration_rad_s2",
                m.max_angular_acceleration_rad_s2,
                17.0,
            ),
            ("max_angular_jerk_rad_s3", m.max_angular_jerk_rad_s3, 8500.0),
            (
                "max_joint_acceleration_rad_s2",
                m.max_joint_acceleration_rad_s2,
                10.0,
            ),
            ("max_joint_jerk_rad_s3", m.max_joint_jerk_rad_s3, 5000.0),
        ] {
            in_open_closed(&format!("franka.smoothing.{key}"), value, 0.0, franka)?;
        }
        if let Some(d) = self.duration_s {
            in_open_closed("franka.duration_s", d, 0.0, 86_400.0)?;
        }
        Ok(())
    }
}

impl Config {
    /// Parses and validates a TOML config.
    pub fn from_toml_str(text: &str) -> Result<Self, ConfigError> {
        let config: Self = toml::from_str(text).map_err(|e| ConfigError::Parse(e.to_string()))?;
        config.validate()?;
        Ok(config)
    }

    /// Reads, parses and validates a TOML config file.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|e| ConfigError::Io {
            path: path.display().to_string(),
            reason: e.to_string(),
        })?;
        Self::from_toml_str(&text)
    }

    /// Checks the settings of the backend in use.
    pub fn validate(&self) -> Result<(), ConfigError> {
        match self.backend {
            Backend::Sim => Ok(self.sim.validate()?),
            Backend::Franka => self.franka.validate(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_shipped_file_is_the_defaults_of_the_franka_backend() {
        let text = include_str!("../robot.toml");
        let config = Config::from_toml_str(text).unwrap();
        assert_eq!(config.backend, Backend::Franka);
        assert_eq!(config.franka, FrankaConfig::default());
    }

    #[test]
    fn a_bad_value_names_the_key_and_the_range() {
        let e =
            Config::from_toml_str("backend = \"franka\"\n[franka]\ncommand_wait_us = 2000\n").unwrap_err();
        let text = e.to_string();
        assert!(
            text.contains("franka.command_wait_us") && text.contains("[50, 900]"),
            "{text}"
        );
        let e = Config::from_toml_str("backend = \"franka\"\n[franka.smoothing]\nmax_jerk_m_s3 = 5000\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("max_jerk_m_s3") && e.contains("4500"), "{e}");
    }

    #[test]
    fn an_unknown_backend_or_key_is_refused() {
        let e = Config::from_toml_str("backend = \"kuka\"\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("sim") && e.contains("franka"), "{e}");
        assert!(Config::from_toml_str("backend = \"franka\"\n[franka]\nhots = \"x\"\n").is_err());
    }
}
