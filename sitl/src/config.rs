//! The simulator's configuration: one serde tree, `Default` = the paper's values,
//! and a `validate()` that names the offending key instead of panicking.
//!
//! Every leaf documents its unit and its source: a table or equation of the paper,
//! or "choice: …" with the reason when the paper is silent.

use serde::{Deserialize, Serialize};

use crate::actual_model::ActualModel;
use crate::actuator::ActuatorConfig;
use crate::checks::period_us;
pub use crate::checks::ConfigError;
use crate::disturbance::DisturbanceConfig;
use crate::faults::FaultConfig;
use crate::ground::GroundConfig;
use crate::sensors::SensorConfig;

/// The whole simulator: physics rate, nominal airframe, the "actual" vehicle,
/// actuators, floor, wind and sensors.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimConfig {
    /// Fixed RK4 step rate, Hz; 1e6 / rate must be a whole number of µs and the
    /// step at most 10 ms. Choice: 1000 Hz, 27× the fastest actuator pole
    /// (37.5 rad/s, (27)) so the RK4 error is ~1e-8 of a step response.
    pub physics_rate_hz: f64,
    /// Nominal airframe (26): arm L, yaw coefficient K_τ and rotor limit f_max are
    /// used by the plant too; mass and inertia are what the controller believes
    /// (the plant uses `actual.true_*`).
    pub vehicle: qball::Airframe,
    /// The "actual" vehicle of (28)-(29).
    pub actual: ActualModel,
    /// Lead compensator (27) and rotor lag (26b).
    pub actuator: ActuatorConfig,
    /// The floor at z = 0.
    pub ground: GroundConfig,
    /// Wind: constant force/torque and gusts.
    pub disturbance: DisturbanceConfig,
    /// Motion capture and IMU.
    pub sensors: SensorConfig,
    /// Fault injection for failsafe tests (`[sim.faults]`): mocap dropout,
    /// latency and loss, truth loss, a weakened rotor. Default: all off.
    pub faults: FaultConfig,
}

/// Name the brief and the closed-loop runner use for the same tree.
pub type PlantConfig = SimConfig;

impl Default for SimConfig {
    fn default() -> Self {
        Self {
            physics_rate_hz: 1000.0,
            vehicle: qball::Airframe::default(),
            actual: ActualModel::default(),
            actuator: ActuatorConfig::default(),
            ground: GroundConfig::default(),
            disturbance: DisturbanceConfig::default(),
            sensors: SensorConfig::default(),
            faults: FaultConfig::default(),
        }
    }
}

impl SimConfig {
    /// Exactly (5)-(6) with the nominal airframe: no tilt, no CoM offset, true
    /// mass and inertia = nominal, force = commanded force (lead and lag off,
    /// clamped to [0, f_max]), no wind, exact sensors, no faults. The floor stays on.
    pub fn ideal() -> Self {
        let vehicle = qball::Airframe::default();
        let sensors = SensorConfig {
            noise: false,
            ..SensorConfig::default()
        };
        Self {
            physics_rate_hz: 1000.0,
            vehicle,
            actual: ActualModel::ideal(&vehicle),
            actuator: ActuatorConfig::pass_through(),
            ground: GroundConfig::default(),
            disturbance: DisturbanceConfig::default(),
            sensors,
            faults: FaultConfig::default(),
        }
    }

    /// Parses TOML (unknown keys rejected, missing keys = defaults) and validates.
    pub fn from_toml_str(text: &str) -> Result<Self, ConfigError> {
        let cfg: Self = toml::from_str(text).map_err(|e| ConfigError::Parse(e.to_string()))?;
        cfg.validate()?;
        Ok(cfg)
    }

    /// Physics step, µs (validated).
    pub fn physics_dt_us(&self) -> Result<u64, ConfigError> {
        let dt = period_us("physics_rate_hz", self.physics_rate_hz)?;
        if dt > 10_000 {
            return Err(ConfigError::invalid(
                "physics_rate_hz",
                format!("step {dt} µs is longer than 10000 µs (RK4 accuracy for the 37.5 rad/s actuator pole)"),
            ));
        }
        Ok(dt)
    }

    /// Checks every key; the error names the first bad one (dotted path).
    pub fn validate(&self) -> Result<(), ConfigError> {
        let dt_us = self.physics_dt_us()?;
        self.vehicle.validate().map_err(|e| match e {
            qball::airframe::AirframeError::NotPositive { key, value } => ConfigError::invalid(
                format!("vehicle.{key}"),
                format!("must be finite and > 0 (got {value})"),
            ),
        })?;
        self.actual.validate("actual")?;
        self.actuator.validate("actuator")?;
        self.disturbance.validate("disturbance")?;
        self.sensors.validate("sensors", dt_us)?;
        self.faults.validate("faults", dt_us)?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_validates_and_round_trips_through_toml() {
        let cfg = SimConfig::default();
        cfg.validate().unwrap();
        let text = toml::to_string(&cfg).unwrap();
        let back = SimConfig::from_toml_str(&text).unwrap();
        assert_eq!(back, cfg);
        SimConfig::ideal().validate().unwrap();
    }

    #[test]
    fn empty_toml_is_the_default_and_unknown_keys_are_rejected() {
        assert_eq!(SimConfig::from_toml_str("").unwrap(), SimConfig::default());
        let err = SimConfig::from_toml_str("physics_rate_hz = 1000.0\nbogus = 1\n");
        assert!(matches!(err, Err(ConfigError::Parse(_))));
        let err = SimConfig::from_toml_str("[sensors]\nmocap_rate = 100.0\n");
        assert!(matches!(err, Err(ConfigError::Parse(_))));
    }

    #[test]
    fn errors_name_the_key() {
        let mut cfg = SimConfig::default();
        cfg.sensors.mocap_rate_hz = 300.0;
        let msg = cfg.validate().unwrap_err().to_string();
        assert_eq!(
            msg,
            "sensors.mocap_rate_hz: period 3333.3 µs is not a multiple of the physics step 1000 µs"
        );

        let cfg = SimConfig {
            physics_rate_hz: 3000.0,
            ..SimConfig::default()
        };
        let msg = cfg.validate().unwrap_err().to_string();
        assert!(msg.starts_with("physics_rate_hz: period 333.3 µs"), "{msg}");

        let mut cfg = SimConfig::default();
        cfg.vehicle.mass_kg = -1.0;
        let msg = cfg.validate().unwrap_err().to_string();
        assert!(msg.starts_with("vehicle.mass_kg"), "{msg}");

        let mut cfg = SimConfig::default();
        cfg.actual.rotor_axes[2] = [0.0, 0.0, f64::NAN];
        let msg = cfg.validate().unwrap_err().to_string();
        assert!(msg.starts_with("actual.rotor_axes[2]"), "{msg}");

        let mut cfg = SimConfig::default();
        cfg.sensors.gyro_var_rad2ps2 = -0.1;
        let msg = cfg.validate().unwrap_err().to_string();
        assert!(msg.starts_with("sensors.gyro_var_rad2ps2"), "{msg}");

        let mut cfg = SimConfig::default();
        cfg.disturbance.gust_time_constant_s = 0.0;
        let msg = cfg.validate().unwrap_err().to_string();
        assert!(msg.starts_with("disturbance.gust_time_constant_s"), "{msg}");

        let mut cfg = SimConfig::default();
        cfg.actuator.lead_pole_radps = f64::INFINITY;
        let msg = cfg.validate().unwrap_err().to_string();
        assert!(msg.starts_with("actuator.lead_pole_radps"), "{msg}");
    }

    #[test]
    fn physics_step_is_whole_microseconds() {
        let mut cfg = SimConfig {
            physics_rate_hz: 1000.0,
            ..SimConfig::default()
        };
        assert_eq!(cfg.physics_dt_us(), Ok(1000));
        cfg.physics_rate_hz = 2000.0;
        assert_eq!(cfg.physics_dt_us(), Ok(500));
        cfg.physics_rate_hz = 50.0;
        assert!(cfg.physics_dt_us().is_err(), "20 ms step is too coarse");
    }
}
