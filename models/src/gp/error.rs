//! The GP part's one error type.

use thiserror::Error;

/// Everything that can go wrong when building, fitting, saving or loading a GP force model.
///
/// Every variant names what is wrong (the field, the shape, the version), so a bad model file or a bad setting
/// is fixed from the message alone.
#[derive(Debug, Error)]
pub enum GpError {
    /// A setting or hyperparameter is outside its allowed range.
    #[error("invalid value for `{field}`: {value} (allowed: {allowed})")]
    InvalidSetting {
        /// The field, e.g. `hyperparameters.noise_variance` or `fit.points`.
        field: String,
        /// The offending value, printed.
        value: String,
        /// The allowed range or set, in words.
        allowed: String,
    },
    /// Two sizes that must agree do not (training inputs vs targets, length scales vs input dimension, ...).
    #[error("shape mismatch in {what}: expected {expected}, found {found}")]
    ShapeMismatch {
        /// Which array or field, e.g. `modes[1].dims[2].targets`.
        what: String,
        /// The size it must have.
        expected: usize,
        /// The size it has.
        found: usize,
    },
    /// More training points than the allocation-free prediction supports.
    #[error("{what}: {found} training points, at most {max} are supported")]
    TooManyPoints {
        /// Which model.
        what: String,
        /// Points given.
        found: usize,
        /// [`crate::MAX_TRAINING_POINTS`].
        max: usize,
    },
    /// The kernel matrix `K + sigma_noise^2 I` is not positive definite (duplicate points with tiny noise, NaN).
    #[error("kernel matrix of {what} is not positive definite")]
    NotPositiveDefinite {
        /// Which model.
        what: String,
    },
    /// No (or too few) samples to fit from.
    #[error("not enough data for {what}: {found} samples, need at least {needed}")]
    NotEnoughData {
        /// Which fit.
        what: String,
        /// Samples available.
        found: usize,
        /// Samples needed.
        needed: usize,
    },
    /// Every start of the hyperparameter optimisation failed (non-finite likelihood everywhere).
    #[error("hyperparameter fit of {what} failed: {reason}")]
    FitFailed {
        /// Which model and dimension.
        what: String,
        /// Why.
        reason: String,
    },
    /// The model file was written by a newer comanip: refuse rather than misread it.
    #[error("model file format version {found} is newer than the supported version {supported}")]
    NewerFormatVersion {
        /// Version in the file.
        found: u64,
        /// Newest version this build reads.
        supported: u64,
    },
    /// The file is not a comanip GP model file (wrong or missing `format` / `version` field).
    #[error("not a comanip GP model file: {reason}")]
    NotAModelFile {
        /// What is missing or wrong.
        reason: String,
    },
    /// Reading or writing the model file failed.
    #[error("cannot access model file {path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
    /// The model file is not valid JSON or does not match the schema of its version.
    #[error("model file is malformed: {0}")]
    Json(#[from] serde_json::Error),
}

/// Shorthand for an [`GpError::InvalidSetting`].
pub(crate) fn invalid(field: impl Into<String>, value: impl std::fmt::Display, allowed: &str) -> GpError {
    GpError::InvalidSetting {
        field: field.into(),
        value: value.to_string(),
        allowed: allowed.to_string(),
    }
}
