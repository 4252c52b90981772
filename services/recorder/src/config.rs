//! [`Config`]: the recorder's settings, validated in one place.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::Error;

/// Chunk compression.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Compression {
    /// zstd, what rosbag2 and Foxglove write.
    #[default]
    Zstd,
    /// lz4: faster, larger.
    Lz4,
    /// Uncompressed chunks.
    None,
}

/// Recorder settings (`services/recorder/recorder.toml` holds the defaults, every key documented).
///
/// With a split (`split_size_bytes`, `split_duration_s`) a recording is a series of files named after the
/// first with `_0`, `_1`, ... before the extension, as rosbag2 names its bag's files.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    /// Key expression to record. Default `""`: the whole cell, `comanip/<cell>/**`.
    pub keys: String,
    /// Folder for the files `run` writes (one per run, `comanip-<cell>-<unix s>.mcap`). Default `recordings`.
    pub out_dir: PathBuf,
    /// Messages the queue from zenoh's callback to the writer thread holds; when it is full a message is dropped
    /// and counted. Default 65536 (8 s at 8 kHz), allowed [16, 10_000_000].
    pub queue_capacity: usize,
    /// Longest time a chunk stays open, s: a SIGKILLed recorder loses at most this much. Default 1.0, allowed
    /// (0, 10].
    pub flush_interval_s: f64,
    /// A chunk is closed when its uncompressed size passes this, bytes. Default 4194304 (4 MiB), allowed
    /// [1024, 1073741824].
    pub chunk_size_bytes: u64,
    /// Chunk compression: `zstd`, `lz4` or `none`. Default `zstd`.
    pub compression: Compression,
    /// zstd level (ignored for the others). Default 1 (fastest, the recorder runs beside 1 kHz loops), allowed
    /// [1, 19].
    pub zstd_level: u32,
    /// Start a new file once this one holds this many bytes (rosbag2's `--max-bag-size`); the file is split
    /// after the chunk that passes it. 0 (default): never by size; else [65536, 2^50].
    pub split_size_bytes: u64,
    /// Start a new file once this one spans this long, s (rosbag2's `--max-bag-duration`). 0 (default): never
    /// by time; else [1, 604800].
    pub split_duration_s: f64,
}

impl Default for Config {
    fn default() -> Self {
        Self {
            keys: String::new(),
            out_dir: PathBuf::from("recordings"),
            queue_capacity: 65_536,
            flush_interval_s: 1.0,
            chunk_size_bytes: 4 * 1024 * 1024,
            compression: Compression::Zstd,
            zstd_level: 1,
            split_size_bytes: 0,
            split_duration_s: 0.0,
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
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        Self::from_toml_str(&text)
    }

    /// Checks every value against its allowed range; the error names the key and the range.
    pub fn validate(&self) -> Result<(), Error> {
        fn bad(key: &'static str, value: impl ToString, allowed: &'static str) -> Result<(), Error> {
            Err(Error::Config {
                key,
                value: value.to_string(),
                allowed,
            })
        }
        if !(16..=10_000_000).contains(&self.queue_capacity) {
            return bad(
                "recorder.queue_capacity",
                self.queue_capacity,
                "must be in [16, 10000000]",
            );
        }
        if !(self.flush_interval_s > 0.0 && self.flush_interval_s <= 10.0) {
            return bad(
                "recorder.flush_interval_s",
                self.flush_interval_s,
                "must be in (0, 10]",
            );
        }
        if !(1024..=1 << 30).contains(&self.chunk_size_bytes) {
            return bad(
                "recorder.chunk_size_bytes",
                self.chunk_size_bytes,
                "must be in [1024, 1073741824]",
            );
        }
        if !(1..=19).contains(&self.zstd_level) {
            return bad("recorder.zstd_level", self.zstd_level, "must be in [1, 19]");
        }
        if self.split_size_bytes != 0 && !(65_536..=1 << 50).contains(&self.split_size_bytes) {
            return bad(
                "recorder.split_size_bytes",
                self.split_size_bytes,
                "must be 0 (no split) or in [65536, 1125899906842624]",
            );
        }
        if !(self.split_duration_s == 0.0 || (1.0..=604_800.0).contains(&self.split_duration_s)) {
            return bad(
                "recorder.split_duration_s",
                self.split_duration_s,
                "must be 0 (no split) or in [1, 604800]",
            );
        }
        if self.keys.contains(char::is_whitespace) {
            return bad(
                "recorder.keys",
                &self.keys,
                "must be a zenoh key expression without spaces",
            );
        }
        Ok(())
    }

    /// The key expression to record in `cell`: `keys`, or the whole cell.
    pub fn pattern(&self, cell: &str) -> String {
        if self.keys.is_empty() {
            format!("{}/{cell}/**", comanip_protocol::streams::PREFIX)
        } else {
            self.keys.clone()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_committed_default_file_is_the_defaults() {
        let text = include_str!("../recorder.toml");
        assert_eq!(Config::from_toml_str(text).unwrap(), Config::default());
    }

    #[test]
    fn bad_values_name_the_key_and_range() {
        let err = Config::from_toml_str("flush_interval_s = -1.0")
            .unwrap_err()
            .to_string();
        assert_eq!(err, "recorder.flush_interval_s = -1: must be in (0, 10]");
        let err = Config::from_toml_str("queue_capacity = 2")
            .unwrap_err()
            .to_string();
        assert!(err.contains("recorder.queue_capacity = 2"), "{err}");
        let err = Config::from_toml_str("zstd_level = 40").unwrap_err().to_string();
        assert!(err.contains("recorder.zstd_level"), "{err}");
        assert!(Config::from_toml_str("no_such_key = 1").is_err());
        let err = Config::from_toml_str("split_size_bytes = 100")
            .unwrap_err()
            .to_string();
        assert!(
            err.starts_with("recorder.split_size_bytes = 100: must be 0"),
            "{err}"
        );
        let err = Config::from_toml_str("split_duration_s = 0.5")
            .unwrap_err()
            .to_string();
        assert!(
            err.starts_with("recorder.split_duration_s = 0.5: must be 0"),
            "{err}"
        );
        assert!(Config::from_toml_str("split_duration_s = -1.0").is_err());
        assert!(Config::from_toml_str("split_duration_s = nan").is_err());
        let ok = Config::from_toml_str("split_size_bytes = 1048576\nsplit_duration_s = 60.0").unwrap();
        assert_eq!((ok.split_size_bytes, ok.split_duration_s), (1 << 20, 60.0));
        assert!(Config::from_toml_str("flush_interval_s = nan").is_err());
    }

    #[test]
    fn pattern_defaults_to_the_cell() {
        assert_eq!(Config::default().pattern("cell7"), "comanip/cell7/**");
    }
}
