//! Sensing settings: every field with unit, default and allowed range, validated in one place.

use std::path::Path;

use serde::{Deserialize, Serialize};
use thiserror::Error;

/// A bad configuration.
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
    /// The TOML does not parse or has an unknown key.
    #[error("sensing config: {0}")]
    Parse(String),
    /// A value is outside its range.
    #[error("sensing.{key} = {value}: must be {range}")]
    Invalid {
        /// Dotted key below `sensing.`.
        key: String,
        /// The value found.
        value: String,
        /// The allowed range.
        range: String,
    },
}

/// The tool beyond the sensor (its weight is compensated).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Tool {
    /// Payload mass beyond the sensor, kg. Default 1 (the sim's tool); in [0, 100].
    pub mass_kg: f64,
    /// Payload centre of mass in the sensor frame, m. Default [0, 0, -0.05]; each within +-2.
    pub com_m: [f64; 3],
    /// The control point (where `robot/state` and the driver's pose refer to) in the sensor frame, m: the
    /// output torque is about it. Default [0, 0, 0]: the sim reports the flange, which is the sensor origin.
    pub sensor_to_tcp_m: [f64; 3],
    /// Gravity in the base frame, m/s^2. Default [0, 0, -9.81].
    pub gravity_m_s2: [f64; 3],
}

impl Default for Tool {
    fn default() -> Self {
        Self {
            mass_kg: 1.0,
            com_m: [0.0, 0.0, -0.05],
            sensor_to_tcp_m: [0.0; 3],
            gravity_m_s2: [0.0, 0.0, -9.81],
        }
    }
}

/// When a raw sample is implausible (not forwarded).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Plausibility {
    /// Largest force norm, N. Default 500; in (0, 1e4].
    pub max_force_n: f64,
    /// Largest torque norm, N m. Default 50; in (0, 1e3].
    pub max_torque_nm: f64,
    /// Full scale per force axis: a reading at or beyond it is saturated, N. Default [580, 580, 1160]
    /// (ATI Mini45); each in (0, 1e5].
    pub saturation_force_n: [f64; 3],
    /// Full scale per torque axis, N m. Default [20, 20, 20]; each in (0, 1e4].
    pub saturation_torque_nm: [f64; 3],
    /// Largest change of the force between two accepted samples, N. Default 100; in (0, 1e4].
    pub max_jump_force_n: f64,
    /// Largest change of the torque between two accepted samples, N m. Default 10; in (0, 1e3].
    pub max_jump_torque_nm: f64,
    /// After this many consecutive jump rejections the new level is accepted (a real step, not a spike).
    /// Default 10; in [1, 10000].
    pub jump_accept_after: u32,
}

impl Default for Plausibility {
    fn default() -> Self {
        Self {
            max_force_n: 500.0,
            max_torque_nm: 50.0,
            saturation_force_n: [580.0, 580.0, 1160.0],
            saturation_torque_nm: [20.0; 3],
            max_jump_force_n: 100.0,
            max_jump_torque_nm: 10.0,
            jump_accept_after: 10,
        }
    }
}

/// Everything sensing reads from its TOML file (`services/sensing/sensing.toml` holds the defaults).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    /// Raw samples averaged for the start-up tare (tool at rest, nobody touching it). Default 200; in [1, 10000].
    pub tare_samples: u32,
    /// Samples taken while the tool moves faster than this are left out of the start-up tare and refuse a
    /// requested one, m/s. Default 0.02; in (0, 1].
    pub tare_max_speed_m_s: f64,
    /// A requested tare is refused when the force with the old bias removed exceeds this (someone pushes, the
    /// tool touches something): a tare under load would set a phantom bias and the robot would then move with no
    /// one pushing, N. Default 5; in (0, 100].
    pub tare_max_force_n: f64,
    /// Raw sample rate, Hz (for the filter coefficients). Default 1000; in [10, 100000].
    pub sample_rate_hz: f64,
    /// Low-pass cut-off, Hz. Default 100; in (0, sample_rate_hz / 2).
    pub cutoff_hz: f64,
    /// No raw sample for this long (wall clock) is a stale sensor, s. Default 0.01; in (0, 10].
    pub stale_timeout_s: f64,
    /// Status publication rate, Hz. Default 10; in (0, 100].
    pub status_rate_hz: f64,
    /// The tool.
    pub tool: Tool,
    /// Plausibility checks.
    pub plausibility: Plausibility,
}

impl Default for Config {
    fn default() -> Self {
        Self {
            tare_samples: 200,
            tare_max_speed_m_s: 0.02,
            tare_max_force_n: 5.0,
            sample_rate_hz: 1000.0,
            cutoff_hz: 100.0,
            stale_timeout_s: 0.01,
            status_rate_hz: 10.0,
            tool: Tool::default(),
            plausibility: Plausibility::default(),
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

fn open_closed(key: &str, v: f64, hi: f64) -> Result<(), ConfigError> {
    check(key, v, v > 0.0 && v <= hi, &format!("in (0, {hi}]"))
}

fn closed(key: &str, v: f64, lo: f64, hi: f64) -> Result<(), ConfigError> {
    check(key, v, (lo..=hi).contains(&v), &format!("in [{lo}, {hi}]"))
}

fn count(key: &str, v: u32, lo: u32, hi: u32) -> Result<(), ConfigError> {
    if (lo..=hi).contains(&v) {
        Ok(())
    } else {
        Err(ConfigError::Invalid {
            key: key.to_owned(),
            value: v.to_string(),
            range: format!("in [{lo}, {hi}]"),
        })
    }
}

impl Config {
    /// Parses and validates a TOML document.
    pub fn from_toml_str(text: &str) -> Result<Self, ConfigError> {
        let config: Self = toml::from_str(text).map_err(|e| ConfigError::Parse(e.to_string()))?;
        config.validate()?;
        Ok(config)
    }

    /// Reads, parses and validates a TOML file.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|e| ConfigError::Io {
            path: path.display().to_string(),
            reason: e.to_string(),
        })?;
        Self::from_toml_str(&text)
    }

    /// Checks every value against its range; the error names the first bad key.
    pub fn validate(&self) -> Result<(), ConfigError> {
        count("tare_samples", self.tare_samples, 1, 10_000)?;
        open_closed("tare_max_speed_m_s", self.tare_max_speed_m_s, 1.0)?;
        open_closed("tare_max_force_n", self.tare_max_force_n, 100.0)?;
        closed("sample_rate_hz", self.sample_rate_hz, 10.0, 100_000.0)?;
        let nyquist = self.sample_rate_hz / 2.0;
        check(
            "cutoff_hz",
            self.cutoff_hz,
            self.cutoff_hz > 0.0 && self.cutoff_hz < nyquist,
            &format!("in (0, {nyquist}) (below half the sample rate)"),
        )?;
        open_closed("stale_timeout_s", self.stale_timeout_s, 10.0)?;
        open_closed("status_rate_hz", self.status_rate_hz, 100.0)?;
        let t = &self.tool;
        closed("tool.mass_kg", t.mass_kg, 0.0, 100.0)?;
        for i in 0..3 {
            closed(&format!("tool.com_m[{i}]"), t.com_m[i], -2.0, 2.0)?;
            closed(
                &format!("tool.sensor_to_tcp_m[{i}]"),
                t.sensor_to_tcp_m[i],
                -2.0,
                2.0,
            )?;
            closed(&format!("tool.gravity_m_s2[{i}]"), t.gravity_m_s2[i], -20.0, 20.0)?;
        }
        let p = &self.plausibility;
        open_closed("plausibility.max_force_n", p.max_force_n, 1e4)?;
        open_closed("plausibility.max_torque_nm", p.max_torque_nm, 1e3)?;
        for i in 0..3 {
            open_closed(
                &format!("plausibility.saturation_force_n[{i}]"),
                p.saturation_force_n[i],
                1e5,
            )?;
            open_closed(
                &format!("plausibility.saturation_torque_nm[{i}]"),
                p.saturation_torque_nm[i],
                1e4,
            )?;
        }
        open_closed("plausibility.max_jump_force_n", p.max_jump_force_n, 1e4)?;
        open_closed("plausibility.max_jump_torque_nm", p.max_jump_torque_nm, 1e3)?;
        count("plausibility.jump_accept_after", p.jump_accept_after, 1, 10_000)?;
        Ok(())
    }
}
