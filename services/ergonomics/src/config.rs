//! The ergonomics service's settings, validated in one place ([`Config::validate`]).

use std::path::Path;

use comanip_models::HumanArm;
use serde::{Deserialize, Serialize};

/// A bad configuration: unreadable, unparsable, or a value out of range (the error names the key).
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("cannot read the ergonomics config `{path}`: {source}")]
    Io {
        /// The file.
        path: String,
        /// Why.
        source: std::io::Error,
    },
    /// The TOML does not parse or has an unknown key.
    #[error("ergonomics config: {0}")]
    Parse(String),
    /// A value is out of its allowed range.
    #[error("ergonomics.{key} = {value}: must be {range}")]
    Invalid {
        /// The key (with an index for arrays, `shoulder[2]`).
        key: String,
        /// Its value, as written.
        value: String,
        /// The allowed range.
        range: &'static str,
    },
}

/// Settings of the ergonomics service. Every field has a default; `services/ergonomics/ergonomics.toml` lists
/// them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    /// Publication rate, Hz: robot states are decimated by their stamps to this rate. Default 100, in
    /// (0, 1000].
    pub rate_hz: f64,
    /// The person's shoulder in the robot base frame, m (the authors' setups: about [1.2-1.8, 0-0.3, 0.5]).
    /// Default [1.5, 0.15, 0.5]; each in [-10, 10].
    pub shoulder: [f64; 3],
    /// Upper arm length `l1`, m. Default 0.45, in [0.1, 1].
    pub upper_arm_m: f64,
    /// Forearm length `l2` (elbow to the hand holding the tool), m. Default 0.45, in [0.1, 1].
    pub forearm_m: f64,
    /// Diagonal of `Q_tau` in the cost `tau^T Q tau` (eq. 15), one weight per joint (q1..q4), 1/(N m)^2.
    /// Default [1, 1, 1, 1]; each in [0, 1e6].
    pub torque_weights: [f64; 4],
    /// A wrench stamped more than this before a robot state is not used (zero force instead, counted), s.
    /// Default 0.05, in (0, 10].
    pub max_wrench_age_s: f64,
    /// Wall-clock wait for a robot state before checking the shutdown flag again, s. Default 0.1, in
    /// [0.001, 10].
    pub poll_timeout_s: f64,
}

impl Default for Config {
    fn default() -> Self {
        Self {
            rate_hz: 100.0,
            shoulder: [1.5, 0.15, 0.5],
            upper_arm_m: 0.45,
            forearm_m: 0.45,
            torque_weights: [1.0; 4],
            max_wrench_age_s: 0.05,
            poll_timeout_s: 0.1,
        }
    }
}

fn check(key: impl Into<String>, value: f64, ok: bool, range: &'static str) -> Result<(), ConfigError> {
    if ok && value.is_finite() {
        Ok(())
    } else {
        Err(ConfigError::Invalid {
            key: key.into(),
            value: value.to_string(),
            range,
        })
    }
}

impl Config {
    /// Parses and validates a TOML text.
    pub fn from_toml_str(text: &str) -> Result<Self, ConfigError> {
        let config: Self = toml::from_str(text).map_err(|e| ConfigError::Parse(e.to_string()))?;
        config.validate()?;
        Ok(config)
    }

    /// Reads, parses and validates a TOML file.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Io {
            path: path.display().to_string(),
            source,
        })?;
        Self::from_toml_str(&text)
    }

    /// Checks every value; the error names the first key out of range.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let v = self.rate_hz;
        check("rate_hz", v, v > 0.0 && v <= 1000.0, "in (0, 1000] Hz")?;
        for (i, &v) in self.shoulder.iter().enumerate() {
            check(
                format!("shoulder[{i}]"),
                v,
                (-10.0..=10.0).contains(&v),
                "in [-10, 10] m",
            )?;
        }
        let v = self.upper_arm_m;
        check("upper_arm_m", v, (0.1..=1.0).contains(&v), "in [0.1, 1] m")?;
        let v = self.forearm_m;
        check("forearm_m", v, (0.1..=1.0).contains(&v), "in [0.1, 1] m")?;
        for (i, &v) in self.torque_weights.iter().enumerate() {
            check(
                format!("torque_weights[{i}]"),
                v,
                (0.0..=1e6).contains(&v),
                "in [0, 1e6]",
            )?;
        }
        let v = self.max_wrench_age_s;
        check("max_wrench_age_s", v, v > 0.0 && v <= 10.0, "in (0, 10] s")?;
        let v = self.poll_timeout_s;
        check(
            "poll_timeout_s",
            v,
            (0.001..=10.0).contains(&v),
            "in [0.001, 10] s",
        )?;
        Ok(())
    }

    /// The arm model of the models crate these values give.
    pub fn arm(&self) -> HumanArm {
        HumanArm {
            shoulder: self.shoulder,
            upper_arm: self.upper_arm_m,
            forearm: self.forearm_m,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_file_equals_the_defaults() {
        let text = include_str!("../ergonomics.toml");
        assert_eq!(Config::from_toml_str(text).unwrap(), Config::default());
    }

    #[test]
    fn out_of_range_names_the_key() {
        let e = Config::from_toml_str("rate_hz = 0.0").unwrap_err();
        assert_eq!(e.to_string(), "ergonomics.rate_hz = 0: must be in (0, 1000] Hz");
        let e = Config::from_toml_str("shoulder = [1.0, 2.0, 1e9]").unwrap_err();
        assert!(e.to_string().contains("shoulder[2]"), "{e}");
        let e = Config::from_toml_str("torque_weights = [1.0, -1.0, 1.0, 1.0]").unwrap_err();
        assert!(e.to_string().contains("torque_weights[1]"), "{e}");
        let e = Config::from_toml_str("forearm_m = 5.0").unwrap_err();
        assert!(e.to_string().contains("forearm_m"), "{e}");
    }

    #[test]
    fn unknown_key_is_refused() {
        assert!(Config::from_toml_str("rate = 10.0").is_err());
    }
}
