//! The value checks every part of the simulator's configuration shares, and
//! the error that names the bad key. A leaf: the parts' own configs
//! (actual model, actuators, sensors, faults, wind) and the whole tree
//! (`config`) use it without importing each other.

/// Why a configuration was rejected. `key` is the dotted path of the bad field.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConfigError {
    /// A field has a value the model cannot use.
    #[error("{key}: {reason}")]
    Invalid { key: String, reason: String },
    /// The TOML text could not be parsed (unknown key, wrong type, syntax).
    #[error("config parse error: {0}")]
    Parse(String),
}

impl ConfigError {
    pub(crate) fn invalid(key: impl Into<String>, reason: impl Into<String>) -> Self {
        Self::Invalid {
            key: key.into(),
            reason: reason.into(),
        }
    }
}

/// `value` must be finite and strictly positive.
pub(crate) fn check_positive(key: &str, value: f64) -> Result<(), ConfigError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(ConfigError::invalid(
            key,
            format!("must be finite and > 0 (got {value})"),
        ))
    }
}

/// `value` must be finite and ≥ 0 (variances, standard deviations).
pub(crate) fn check_non_negative(key: &str, value: f64) -> Result<(), ConfigError> {
    if value.is_finite() && value >= 0.0 {
        Ok(())
    } else {
        Err(ConfigError::invalid(
            key,
            format!("must be finite and >= 0 (got {value})"),
        ))
    }
}

/// Every component must be finite.
pub(crate) fn check_finite3(key: &str, v: &[f64; 3]) -> Result<(), ConfigError> {
    for (i, x) in v.iter().enumerate() {
        if !x.is_finite() {
            return Err(ConfigError::invalid(
                format!("{key}[{i}]"),
                format!("must be finite (got {x})"),
            ));
        }
    }
    Ok(())
}

/// Period of `rate_hz` in whole microseconds, or an error naming `key`.
///
/// Why whole microseconds: the simulation clock is an integer `u64` µs counter, so
/// every rate must land exactly on it (no drift between sensors and physics).
pub(crate) fn period_us(key: &str, rate_hz: f64) -> Result<u64, ConfigError> {
    check_positive(key, rate_hz)?;
    let period = 1e6 / rate_hz;
    let rounded = period.round();
    if rounded < 1.0 {
        return Err(ConfigError::invalid(
            key,
            format!("period {period:.1} µs is shorter than 1 µs"),
        ));
    }
    if (period - rounded).abs() > 1e-6 {
        return Err(ConfigError::invalid(
            key,
            format!("period {period:.1} µs is not a whole number of microseconds"),
        ));
    }
    Ok(rounded as u64)
}

/// `a` is a whole multiple of `b` (b > 0). Written out instead of
/// `u64::is_multiple_of` (Rust 1.87) to keep the workspace MSRV 1.80.
#[allow(clippy::manual_is_multiple_of)]
#[inline]
pub(crate) fn is_multiple(a: u64, b: u64) -> bool {
    b != 0 && a % b == 0
}

/// Period of a sensor rate, which must be a whole multiple of the physics step.
pub(crate) fn sensor_period_us(
    key: &str,
    rate_hz: f64,
    physics_dt_us: u64,
) -> Result<u64, ConfigError> {
    check_positive(key, rate_hz)?;
    let period = 1e6 / rate_hz;
    let multiple = physics_dt_us > 0
        && (period - period.round()).abs() <= 1e-6
        && is_multiple(period.round() as u64, physics_dt_us)
        && period.round() as u64 >= physics_dt_us;
    if !multiple {
        return Err(ConfigError::invalid(
            key,
            format!(
                "period {period:.1} µs is not a multiple of the physics step {physics_dt_us} µs"
            ),
        ));
    }
    Ok(period.round() as u64)
}
