//! [`Error`]: everything the recorder, replay, info, recover and plot can fail with.

use std::path::PathBuf;

use thiserror::Error;

/// A recorder error.
#[derive(Debug, Error)]
pub enum Error {
    /// A configuration value is out of its allowed range.
    #[error("{key} = {value}: {allowed}")]
    Config {
        /// Full key, e.g. `recorder.flush_interval_s`.
        key: &'static str,
        /// The value given.
        value: String,
        /// What is allowed.
        allowed: &'static str,
    },
    /// The configuration file is not valid TOML or has unknown keys.
    #[error("bad recorder config: {0}")]
    ConfigSyntax(String),
    /// Reading or writing a file failed.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// What went wrong.
        source: std::io::Error,
    },
    /// The MCAP library refused to write or read.
    #[error("mcap: {0}")]
    Mcap(#[from] mcap::McapError),
    /// The file is not an MCAP file, or has nothing readable.
    #[error("{path}: {reason}")]
    BadLog {
        /// The file.
        path: PathBuf,
        /// Why.
        reason: String,
    },
    /// The bus failed (open, subscribe, publish).
    #[error(transparent)]
    Bus(#[from] comanip_bus::BusError),
    /// A key expression given to filter streams is not valid.
    #[error("bad key expression `{pattern}`: {reason}")]
    KeyExpr {
        /// The pattern given.
        pattern: String,
        /// Why zenoh refused it.
        reason: String,
    },
    /// A write failed (a full disk, an I/O error) and stopped the recording; the report says what was written.
    #[error(
        "{path}: recording stopped by a write error: {reason} ({} messages written, {} dropped)",
        .report.written,
        .report.dropped
    )]
    Recording {
        /// The file whose write failed.
        path: PathBuf,
        /// The error.
        reason: String,
        /// What the recording did up to the stop.
        report: Box<crate::RecordReport>,
    },
    /// The writer thread ended early or panicked.
    #[error("recorder writer thread failed: {0}")]
    Writer(String),
    /// Drawing a plot failed.
    #[error("plot {path}: {reason}")]
    Plot {
        /// The PNG being drawn.
        path: PathBuf,
        /// Why.
        reason: String,
    },
}

impl Error {
    pub(crate) fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Self::Io {
            path: path.into(),
            source,
        }
    }
}
