//! The intent service's settings, validated in one place ([`Config::validate`]).

use std::path::{Path, PathBuf};

use comanip_models::BeliefSettings;
use serde::{Deserialize, Serialize};

/// A bad configuration: unreadable, unparsable, or a value out of range (the error names the key).
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("cannot read the intent config `{path}`: {source}")]
    Io {
        /// The file.
        path: String,
        /// Why.
        source: std::io::Error,
    },
    /// The TOML does not parse or has an unknown key.
    #[error("intent config: {0}")]
    Parse(String),
    /// A value is out of its allowed range.
    #[error("intent.{key} = {value}: must be {range}")]
    Invalid {
        /// The key.
        key: &'static str,
        /// Its value, as written.
        value: String,
        /// The allowed range.
        range: &'static str,
    },
}

/// Settings of the intent service. Every field has a default; `services/intent/intent.toml` lists them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    /// The GP model file (JSON written by `ModelSet::save`), one model per mode. Default `models/default.json`,
    /// relative to the working directory. Must not be empty.
    pub model: PathBuf,
    /// Minimum norm of the linear force for a belief update, N (the authors' threshold: forces below this carry no
    /// intent). Default 3, in [0, 100].
    pub min_force_n: f64,
    /// Floor of each log-belief below the largest one (natural log), so a ruled-out goal can be chosen again.
    /// Default -8, in [-50, -0.1].
    pub log_floor: f64,
    /// Force noise variance added to the model's variance in the likelihood, N^2: the sensor's noise and the
    /// person's run-to-run variation that a model fitted to a few demonstrations does not see (its fitted noise
    /// variances are 0.3-4 N^2; the authors' fits gave 12.5-14.5 N^2). Default 9 (3 N), in (0, 1e4]. Replayed
    /// through the estimator (`examples/belief_replay.rs`), 6 peg-in-hole demo logs on 5 model sets: 9 against 1
    /// kept or raised, per goal, the share of time the belief in the true goal was >= 0.9 (on the bundled model
    /// 68.5 -> 86.7 % for the first goal, 65.3 -> 88.3 % for the second) and cut its drops below 0.5 from 5-18
    /// to 1-9 per run.
    pub sensor_noise_variance_n2: f64,
    /// Also add each GP's fitted observation-noise variance (sigma_n^2 of eq. 1): the measured force is a new
    /// observation, whose predictive variance is the latent variance plus that noise. Default true.
    pub include_model_noise: bool,
    /// A wrench sample whose nearest robot state (the newest at or before it, see `POSE_HISTORY`) is more than
    /// this away is not used (the pose it was measured at is unknown), s. Default 0.05, in (0, 10].
    pub max_state_age_s: f64,
    /// Wall-clock wait for a wrench sample before checking the shutdown flag again, s. Default 0.1, in
    /// [0.001, 10].
    pub poll_timeout_s: f64,
}

impl Default for Config {
    fn default() -> Self {
        Self {
            model: PathBuf::from("models/default.json"),
            min_force_n: 3.0,
            log_floor: -8.0,
            sensor_noise_variance_n2: 9.0,
            include_model_noise: true,
            max_state_age_s: 0.05,
            poll_timeout_s: 0.1,
        }
    }
}

fn check(key: &'static str, value: f64, ok: bool, range: &'static str) -> Result<(), ConfigError> {
    if ok && value.is_finite() {
        Ok(())
    } else {
        Err(ConfigError::Invalid {
            key,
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
        if self.model.as_os_str().is_empty() {
            return Err(ConfigError::Invalid {
                key: "model",
                value: "\"\"".into(),
                range: "a model file path",
            });
        }
        let v = self.min_force_n;
        check("min_force_n", v, (0.0..=100.0).contains(&v), "in [0, 100] N")?;
        let v = self.log_floor;
        check("log_floor", v, (-50.0..=-0.1).contains(&v), "in [-50, -0.1]")?;
        let v = self.sensor_noise_variance_n2;
        check(
            "sensor_noise_variance_n2",
            v,
            v > 0.0 && v <= 1e4,
            "in (0, 1e4] N^2",
        )?;
        let v = self.max_state_age_s;
        check("max_state_age_s", v, v > 0.0 && v <= 10.0, "in (0, 10] s")?;
        let v = self.poll_timeout_s;
        check(
            "poll_timeout_s",
            v,
            (0.001..=10.0).contains(&v),
            "in [0.001, 10] s",
        )?;
        Ok(())
    }

    /// The belief settings of the models crate these values give.
    pub fn belief_settings(&self) -> BeliefSettings {
        BeliefSettings {
            min_force: self.min_force_n,
            log_floor: self.log_floor,
            noise_variance: self.sensor_noise_variance_n2,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_file_equals_the_defaults() {
        let text = include_str!("../intent.toml");
        assert_eq!(Config::from_toml_str(text).unwrap(), Config::default());
    }

    #[test]
    fn out_of_range_names_the_key() {
        let e = Config::from_toml_str("log_floor = 1.0").unwrap_err();
        assert_eq!(e.to_string(), "intent.log_floor = 1: must be in [-50, -0.1]");
        let e = Config::from_toml_str("max_state_age_s = -1").unwrap_err();
        assert!(e.to_string().contains("max_state_age_s"), "{e}");
        let e = Config::from_toml_str("min_force_n = nan").unwrap_err();
        assert!(e.to_string().contains("min_force_n"), "{e}");
    }

    #[test]
    fn unknown_key_is_refused() {
        let e = Config::from_toml_str("min_forc_n = 3.0").unwrap_err();
        assert!(e.to_string().contains("min_forc_n"), "{e}");
    }
}
