//! One error type for the core. The binding maps `InvalidParameter` to a
//! Python `ValueError` and `Interrupted` to `KeyboardInterrupt` (a panic
//! becomes a `RuntimeError`, never a PanicException).

use thiserror::Error;

#[derive(Debug, Error, Clone, PartialEq)]
pub enum CoreError {
    /// A parameter is out of its domain. The message names it and its value.
    #[error("{name} {reason}, got {value}")]
    InvalidParameter { name: String, value: String, reason: String },
    /// The caller's `Cancel` flag was set (rust/cancel.rs): the work stopped
    /// and returned nothing.
    #[error("interrupted")]
    Interrupted,
}

impl CoreError {
    pub fn invalid(name: impl Into<String>, value: impl std::fmt::Display, reason: impl Into<String>) -> Self {
        CoreError::InvalidParameter { name: name.into(), value: value.to_string(), reason: reason.into() }
    }
}

pub type CoreResult<T> = Result<T, CoreError>;

/// `value` must be finite and strictly positive.
pub fn positive(name: &str, value: f64) -> CoreResult<f64> {
    if !value.is_finite() {
        return Err(CoreError::invalid(name, value, "must be finite"));
    }
    if value <= 0.0 {
        return Err(CoreError::invalid(name, value, "must be > 0"));
    }
    Ok(value)
}

/// `value` must be finite and >= 0.
pub fn nonnegative(name: &str, value: f64) -> CoreResult<f64> {
    if !value.is_finite() {
        return Err(CoreError::invalid(name, value, "must be finite"));
    }
    if value < 0.0 {
        return Err(CoreError::invalid(name, value, "must be >= 0"));
    }
    Ok(value)
}

/// `value` must be finite.
pub fn finite(name: &str, value: f64) -> CoreResult<f64> {
    if !value.is_finite() {
        return Err(CoreError::invalid(name, value, "must be finite"));
    }
    Ok(value)
}
