//! Validation of decoded and outgoing messages, and the decode errors.

use thiserror::Error;

/// Longest string a message may carry, in bytes.
pub const MAX_STRING: usize = 256;

/// A message field that breaks the protocol's rules.
#[derive(Debug, Clone, PartialEq, Error)]
#[error("field `{field}`: {problem}")]
pub struct ValidationError {
    /// Path of the field, such as `wrench.force.x` or `steps[3].mass[2]`.
    pub field: String,
    /// What is wrong with it.
    pub problem: String,
}

impl ValidationError {
    /// A new error for `field`.
    pub fn new(field: impl Into<String>, problem: impl Into<String>) -> Self {
        Self {
            field: field.into(),
            problem: problem.into(),
        }
    }

    /// The same error with `prefix.` put before the field path.
    pub fn within(mut self, prefix: &str) -> Self {
        self.field = if self.field.is_empty() {
            prefix.to_owned()
        } else {
            format!("{prefix}.{}", self.field)
        };
        self
    }
}

/// Why a payload could not become a message.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum DecodeError {
    /// Shorter than the 4-byte encapsulation header.
    #[error("payload of {0} bytes is shorter than the 4-byte CDR encapsulation header")]
    Truncated(usize),
    /// Larger than [`crate::MAX_PAYLOAD`].
    #[error("payload of {0} bytes exceeds the limit of {max} bytes", max = crate::MAX_PAYLOAD)]
    TooLarge(usize),
    /// The encapsulation header is not plain CDR (little or big endian).
    #[error("unsupported CDR encapsulation {0:02x?} (expected 00 01 or 00 00)")]
    Encapsulation([u8; 2]),
    /// The body does not decode as the expected type (truncated, bad string, unknown enum value, ...).
    #[error("malformed CDR body: {0}")]
    Malformed(String),
    /// Bytes left over after the message, beyond CDR's alignment padding.
    #[error("{0} unexpected bytes after the message")]
    TrailingBytes(usize),
    /// The message decoded but breaks a rule (NaN, out of range, inconsistent lengths).
    #[error("invalid message: {0}")]
    Invalid(#[from] ValidationError),
}

impl DecodeError {
    /// A short, stable name for counting rejections by reason.
    pub fn reason(&self) -> &'static str {
        match self {
            DecodeError::Truncated(_) => "truncated",
            DecodeError::TooLarge(_) => "too_large",
            DecodeError::Encapsulation(_) => "encapsulation",
            DecodeError::Malformed(_) => "malformed",
            DecodeError::TrailingBytes(_) => "trailing_bytes",
            DecodeError::Invalid(_) => "invalid",
        }
    }
}

/// Checks a message against the protocol's rules: finite numbers, sane lengths, consistent fields.
pub trait Validate {
    /// `Ok` when every field is acceptable; otherwise the first offending field.
    fn validate(&self) -> Result<(), ValidationError>;
}

/// `Ok` if `value` is finite.
pub(crate) fn finite(field: &str, value: f64) -> Result<(), ValidationError> {
    if value.is_finite() {
        Ok(())
    } else {
        Err(ValidationError::new(field, format!("{value} is not finite")))
    }
}

/// `Ok` if every element is finite.
pub(crate) fn all_finite(field: &str, values: &[f64]) -> Result<(), ValidationError> {
    for (i, v) in values.iter().enumerate() {
        if !v.is_finite() {
            return Err(ValidationError::new(
                format!("{field}[{i}]"),
                format!("{v} is not finite"),
            ));
        }
    }
    Ok(())
}

/// `Ok` if `value` is finite and within `[lo, hi]`.
pub(crate) fn in_range(field: &str, value: f64, lo: f64, hi: f64) -> Result<(), ValidationError> {
    finite(field, value)?;
    if (lo..=hi).contains(&value) {
        Ok(())
    } else {
        Err(ValidationError::new(
            field,
            format!("{value} is outside [{lo}, {hi}]"),
        ))
    }
}

/// `Ok` if the string is at most [`MAX_STRING`] bytes and has no NUL (CDR strings are NUL-terminated).
pub(crate) fn string(field: &str, value: &str) -> Result<(), ValidationError> {
    if value.len() > MAX_STRING {
        return Err(ValidationError::new(
            field,
            format!("{} bytes exceed the limit of {MAX_STRING}", value.len()),
        ));
    }
    if value.contains('\0') {
        return Err(ValidationError::new(field, "contains a NUL character"));
    }
    Ok(())
}

/// `Ok` if the sequence has at most `max` elements.
pub(crate) fn length(field: &str, len: usize, max: usize) -> Result<(), ValidationError> {
    if len > max {
        Err(ValidationError::new(
            field,
            format!("{len} elements exceed the limit of {max}"),
        ))
    } else {
        Ok(())
    }
}
