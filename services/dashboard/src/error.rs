//! [`Error`]: what the dashboard can fail with.

use std::path::PathBuf;

use thiserror::Error;

/// A dashboard error.
#[derive(Debug, Error)]
pub enum Error {
    /// A configuration value is out of its allowed range.
    #[error("{key} = {value}: {allowed}")]
    Config {
        /// Full key, e.g. `dashboard.max_rate_hz`.
        key: &'static str,
        /// The value given.
        value: String,
        /// What is allowed.
        allowed: &'static str,
    },
    /// The configuration file is not valid TOML or has unknown keys.
    #[error("bad dashboard config: {0}")]
    ConfigSyntax(String),
    /// Reading the configuration failed.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// What went wrong.
        source: std::io::Error,
    },
    /// The bus failed.
    #[error(transparent)]
    Bus(#[from] comanip_bus::BusError),
    /// Rerun refused to open the sink.
    #[error("rerun: {0}")]
    Rerun(String),
}
