//! [`Config`]: the dashboard's settings, validated in one place.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::Error;

/// Where the dashboard's default gRPC sink connects: a Rerun viewer started with `rerun` on this machine.
pub const DEFAULT_CONNECT_URL: &str = "rerun+http://127.0.0.1:9876/proxy";

/// Dashboard settings (`services/dashboard/dashboard.toml` holds the defaults, every key documented).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    /// Highest rate at which any one stream is sent to the viewer, Hz of the header clock: the 1 kHz streams
    /// are decimated to it. Default 100, allowed (0, 1000].
    pub max_rate_hz: f64,
    /// Highest rate of the 3D plan (trajectories and covariance ellipsoids), Hz. Default 10, allowed (0, 100].
    pub plan_rate_hz: f64,
    /// Half-size of the covariance ellipsoids, in standard deviations. Default 2, allowed (0, 10].
    pub ellipsoid_sigma: f64,
    /// Draw an ellipsoid every this many plan steps. Default 5, allowed [1, 200].
    pub ellipsoid_every: usize,
    /// Write the recording to this .rrd file instead of connecting to a viewer. Default "" (connect).
    pub save: String,
    /// The viewer's gRPC proxy URL when not saving. Default `rerun+http://127.0.0.1:9876/proxy`.
    pub connect: String,
}

impl Default for Config {
    fn default() -> Self {
        Self {
            max_rate_hz: 100.0,
            plan_rate_hz: 10.0,
            ellipsoid_sigma: 2.0,
            ellipsoid_every: 5,
            save: String::new(),
            connect: DEFAULT_CONNECT_URL.to_owned(),
        }
    }
}

impl Config {
    /// Parses and validates a TOML document.
    pub fn from_toml_str(text: &str) -> Result<Self, Error> {
        let config: Self = toml::from_str(text).map_err(|e| Error::ConfigSyntax(e.to_string()))?;
        config.validate()?;
        Ok(config)
    }

    /// Reads, parses and validates a TOML file.
    pub fn load(path: &Path) -> Result<Self, Error> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::Io {
            path: path.to_owned(),
            source: e,
        })?;
        Self::from_toml_str(&text)
    }

    /// Checks every value against its allowed range; the error names the key and the range.
    pub fn validate(&self) -> Result<(), Error> {
        let bad = |key: &'static str, value: String, allowed: &'static str| {
            Err(Error::Config { key, value, allowed })
        };
        if !(self.max_rate_hz > 0.0 && self.max_rate_hz <= 1000.0) {
            return bad(
                "dashboard.max_rate_hz",
                self.max_rate_hz.to_string(),
                "must be in (0, 1000]",
            );
        }
        if !(self.plan_rate_hz > 0.0 && self.plan_rate_hz <= 100.0) {
            return bad(
                "dashboard.plan_rate_hz",
                self.plan_rate_hz.to_string(),
                "must be in (0, 100]",
            );
        }
        if !(self.ellipsoid_sigma > 0.0 && self.ellipsoid_sigma <= 10.0) {
            return bad(
                "dashboard.ellipsoid_sigma",
                self.ellipsoid_sigma.to_string(),
                "must be in (0, 10]",
            );
        }
        if !(1..=200).contains(&self.ellipsoid_every) {
            return bad(
                "dashboard.ellipsoid_every",
                self.ellipsoid_every.to_string(),
                "must be in [1, 200]",
            );
        }
        if self.save.is_empty() && !self.connect.starts_with("rerun") {
            return bad(
                "dashboard.connect",
                self.connect.clone(),
                "must be a Rerun URL such as rerun+http://127.0.0.1:9876/proxy",
            );
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_committed_default_file_is_the_defaults() {
        assert_eq!(
            Config::from_toml_str(include_str!("../dashboard.toml")).unwrap(),
            Config::default()
        );
    }

    #[test]
    fn bad_values_name_the_key_and_range() {
        let err = Config::from_toml_str("max_rate_hz = 0.0")
            .unwrap_err()
            .to_string();
        assert_eq!(err, "dashboard.max_rate_hz = 0: must be in (0, 1000]");
        assert!(Config::from_toml_str("ellipsoid_every = 0").is_err());
        assert!(Config::from_toml_str("connect = \"http://x\"").is_err());
        assert!(Config::from_toml_str("save = \"a.rrd\"\nconnect = \"x\"").is_ok());
        assert!(Config::from_toml_str("bogus = 1").is_err());
    }
}
