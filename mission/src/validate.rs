//! Validation of plan values: one error type naming the offending key.
//!
//! Keys are spelled as they appear in a mission file (`plan.track.duration_s`,
//! `plan.track.trajectory.radius_m`), so an error from [`crate::SequenceRunner::for_plan`]
//! and one from [`crate::MissionFile::from_toml_str`] read the same.

use thiserror::Error;

/// A plan value that is out of range: which key, which rule, which value.
///
/// Displayed as `plan.track.duration_s: must be > 0 (got -1)`.
#[derive(Debug, Clone, PartialEq, Error)]
#[error("{key}: {rule} (got {value})")]
pub struct PlanError {
    /// Key path as in a mission file, e.g. `plan.land.step_m`.
    pub key: String,
    /// The rule that was broken, e.g. `must be > 0`.
    pub rule: &'static str,
    /// The offending value.
    pub value: f64,
}

impl PlanError {
    /// Build an error for `key`.
    pub fn new(key: impl Into<String>, rule: &'static str, value: f64) -> Self {
        Self {
            key: key.into(),
            rule,
            value,
        }
    }
}

/// `value` must be finite.
pub(crate) fn finite(key: &str, value: f64) -> Result<(), PlanError> {
    if value.is_finite() {
        Ok(())
    } else {
        Err(PlanError::new(key, "must be finite", value))
    }
}

/// `value` must be finite and strictly positive (durations, rates, steps).
pub(crate) fn positive(key: &str, value: f64) -> Result<(), PlanError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(PlanError::new(key, "must be > 0 and finite", value))
    }
}

/// `value` must be finite and ≥ 0 (hold times, heights, radii).
pub(crate) fn non_negative(key: &str, value: f64) -> Result<(), PlanError> {
    if value.is_finite() && value >= 0.0 {
        Ok(())
    } else {
        Err(PlanError::new(key, "must be >= 0 and finite", value))
    }
}

/// Every component of `v` must be finite; the key names the index, `key[1]`.
pub(crate) fn finite3(key: &str, v: &[f64; 3]) -> Result<(), PlanError> {
    for (i, x) in v.iter().enumerate() {
        finite(&format!("{key}[{i}]"), *x)?;
    }
    Ok(())
}
