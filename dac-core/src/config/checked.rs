//! [`ConfigError`], what `check()` reports, and [`Checked`], a config that
//! passed it; the range checks every config's `check()` is written with.

use serde::Serialize;
use thiserror::Error;

/// An invalid hyperparameter: names the field, the value and what is allowed.
#[derive(Clone, Debug, Error, PartialEq)]
#[error("invalid config: `{field}` = {value}; allowed: {allowed}")]
pub struct ConfigError {
    /// The offending field.
    pub field: String,
    /// Its value, printed.
    pub value: String,
    /// The allowed values or range.
    pub allowed: String,
}

/// A config that passed validation. Construct with the config's `check()`.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Checked<C>(pub(crate) C);

impl<C> std::ops::Deref for Checked<C> {
    type Target = C;
    fn deref(&self) -> &C {
        &self.0
    }
}

impl<C> Checked<C> {
    /// `config` once `validate` accepts it: how a config type of its own
    /// (an algorithm outside this crate, `examples/custom_algorithm.rs`)
    /// implements [`crate::AlgoConfig::check`].
    pub fn new(
        config: C,
        validate: impl FnOnce(&C) -> Result<(), ConfigError>,
    ) -> Result<Self, ConfigError> {
        validate(&config)?;
        Ok(Self(config))
    }

    /// The validated config.
    pub fn into_inner(self) -> C {
        self.0
    }
}

pub(crate) fn err(field: &str, value: impl std::fmt::Display, allowed: &str) -> ConfigError {
    ConfigError {
        field: field.to_string(),
        value: value.to_string(),
        allowed: allowed.to_string(),
    }
}

pub(crate) fn positive(field: &str, x: f64) -> Result<(), ConfigError> {
    if x.is_finite() && x > 0.0 {
        Ok(())
    } else {
        Err(err(field, x, "a finite number > 0"))
    }
}

pub(crate) fn unit_half_open(field: &str, x: f64) -> Result<(), ConfigError> {
    if x > 0.0 && x <= 1.0 {
        Ok(())
    } else {
        Err(err(field, x, "a number in (0, 1]"))
    }
}

pub(crate) fn hidden_sizes(field: &str, h: &[usize]) -> Result<(), ConfigError> {
    if !h.is_empty() && h.iter().all(|&w| w > 0) {
        Ok(())
    } else {
        Err(err(
            field,
            format!("{h:?}"),
            "a non-empty list of positive widths",
        ))
    }
}
