//! Sensors: motion capture and IMU, each its own seeded model and its own rate.
//!
//! Timing: a sensor with period T µs (a whole multiple of the physics step) is due
//! whenever the plant clock is a multiple of T; `Sensors::sample` is called once
//! per physics step after `Plant::step` and returns what is due at that instant.
//! The plant starts at t = 0, so over (0, 1 s] a 100 Hz mocap gives exactly 100
//! frames. Each model draws from its own ChaCha8 stream of the one seed, so adding
//! or removing IMU samples never changes the mocap noise sequence.

pub mod imu;
pub mod mocap;
pub mod noise;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

pub use imu::{ImuModel, ImuNoise, ImuSample};
pub use mocap::{MocapAttitude, MocapModel, MocapNoise, MocapSample};

use crate::config::{
    check_non_negative, check_positive, is_multiple, sensor_period_us, ConfigError,
};
use crate::plant::Plant;

/// Sensor rates and noise. Variances are those of Table 3 where the paper gives one.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SensorConfig {
    /// Global noise switch: false = every measurement is the exact truth.
    /// Source: section IV simulates both cases; default true.
    pub noise: bool,
    /// Motion-capture rate, Hz; period must be a multiple of the physics step.
    /// Source: section V, Vicon at 100 Hz.
    pub mocap_rate_hz: f64,
    /// Position noise variance σ_p², m². Source: Table 3, 1e-6.
    pub mocap_pos_var_m2: f64,
    /// Velocity noise variance σ_ṗ², (m/s)². Source: Table 3, 0.01.
    pub mocap_vel_var_m2ps2: f64,
    /// Attitude noise variance σ_R² of the rotation vector w in R·exp(ŵ), rad².
    /// Source: Table 3, 1e-4.
    pub mocap_rot_var_rad2: f64,
    /// `direct` (R·exp(ŵ)) or `markers` (Gram-Schmidt of noisy markers, section V).
    /// Choice: direct, the simulation case of section IV.
    pub mocap_attitude: MocapAttitude,
    /// Distance of the back/front/left markers from the frame centre, m.
    /// Choice: 0.2 m = the arm L (markers at the rod ends, section V / Fig. 9).
    pub marker_arm_m: f64,
    /// Variance of each marker's world position noise, m²; its standard deviation
    /// must be below marker_arm_m / 10. Choice: 1e-6 = σ_p² of Table 3 (same cameras).
    pub marker_pos_var_m2: f64,
    /// IMU (gyro + accelerometer) rate, Hz; period must be a multiple of the physics
    /// step. Choice: 500 Hz, the autopilot's control rate (the lab downsampled to
    /// 100 Hz, section V; the autopilot may do the same).
    pub imu_rate_hz: f64,
    /// Gyro noise variance σ_ω², (rad/s)². Source: Table 3, 0.01.
    pub gyro_var_rad2ps2: f64,
    /// Accelerometer noise variance, (m/s²)². Choice: 0.0025 (σ = 0.05 m/s², a
    /// typical MEMS accelerometer at a few hundred Hz); the paper uses none.
    pub accel_var_m2ps4: f64,
}

impl Default for SensorConfig {
    fn default() -> Self {
        Self {
            noise: true,
            mocap_rate_hz: 100.0,
            mocap_pos_var_m2: 1e-6,
            mocap_vel_var_m2ps2: 0.01,
            mocap_rot_var_rad2: 1e-4,
            mocap_attitude: MocapAttitude::Direct,
            marker_arm_m: 0.2,
            marker_pos_var_m2: 1e-6,
            imu_rate_hz: 500.0,
            gyro_var_rad2ps2: 0.01,
            accel_var_m2ps4: 0.0025,
        }
    }
}

impl SensorConfig {
    /// Checks every key under `prefix`; rates against the physics step `physics_dt_us`.
    pub fn validate(&self, prefix: &str, physics_dt_us: u64) -> Result<(), ConfigError> {
        let key = |k: &str| format!("{prefix}.{k}");
        sensor_period_us(&key("mocap_rate_hz"), self.mocap_rate_hz, physics_dt_us)?;
        sensor_period_us(&key("imu_rate_hz"), self.imu_rate_hz, physics_dt_us)?;
        for (k, v) in [
            ("mocap_pos_var_m2", self.mocap_pos_var_m2),
            ("mocap_vel_var_m2ps2", self.mocap_vel_var_m2ps2),
            ("mocap_rot_var_rad2", self.mocap_rot_var_rad2),
            ("marker_pos_var_m2", self.marker_pos_var_m2),
            ("gyro_var_rad2ps2", self.gyro_var_rad2ps2),
            ("accel_var_m2ps4", self.accel_var_m2ps4),
        ] {
            check_non_negative(&key(k), v)?;
        }
        check_positive(&key("marker_arm_m"), self.marker_arm_m)?;
        if self.marker_pos_var_m2.sqrt() >= self.marker_arm_m / 10.0 {
            return Err(ConfigError::invalid(
                key("marker_pos_var_m2"),
                format!(
                    "marker noise σ = {:.4} m must be below marker_arm_m / 10 = {:.4} m",
                    self.marker_pos_var_m2.sqrt(),
                    self.marker_arm_m / 10.0
                ),
            ));
        }
        Ok(())
    }

    fn mocap_noise(&self) -> MocapNoise {
        MocapNoise {
            enabled: self.noise,
            pos_std_m: self.mocap_pos_var_m2.sqrt(),
            vel_std_mps: self.mocap_vel_var_m2ps2.sqrt(),
            rot_std_rad: self.mocap_rot_var_rad2.sqrt(),
            attitude: self.mocap_attitude,
            marker_arm_m: self.marker_arm_m,
            marker_std_m: self.marker_pos_var_m2.sqrt(),
        }
    }

    fn imu_noise(&self) -> ImuNoise {
        ImuNoise {
            enabled: self.noise,
            gyro_std_radps: self.gyro_var_rad2ps2.sqrt(),
            accel_std_mps2: self.accel_var_m2ps4.sqrt(),
        }
    }
}

/// What the sensors produced at one physics instant.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SensorFrame {
    pub imu: Option<ImuSample>,
    pub mocap: Option<MocapSample>,
}

/// ChaCha8 stream of the mocap model (the IMU uses `IMU_STREAM`).
const MOCAP_STREAM: u64 = 1;
const IMU_STREAM: u64 = 2;

/// All sensors of the vehicle, separate from the `Plant` and seeded on their own.
#[derive(Debug, Clone)]
pub struct Sensors {
    mocap: MocapModel,
    imu: ImuModel,
    mocap_period_us: u64,
    imu_period_us: u64,
    last_time_us: Option<u64>,
}

impl Sensors {
    /// Validates `cfg` against the physics step and seeds every model from `seed`.
    pub fn new(cfg: &SensorConfig, physics_dt_us: u64, seed: u64) -> Result<Self, ConfigError> {
        cfg.validate("sensors", physics_dt_us)?;
        let rng = |stream| {
            let mut r = ChaCha8Rng::seed_from_u64(seed);
            r.set_stream(stream);
            r
        };
        Ok(Self {
            mocap: MocapModel::new(cfg.mocap_noise(), rng(MOCAP_STREAM)),
            imu: ImuModel::new(cfg.imu_noise(), rng(IMU_STREAM)),
            mocap_period_us: sensor_period_us(
                "sensors.mocap_rate_hz",
                cfg.mocap_rate_hz,
                physics_dt_us,
            )?,
            imu_period_us: sensor_period_us("sensors.imu_rate_hz", cfg.imu_rate_hz, physics_dt_us)?,
            last_time_us: None,
        })
    }

    /// Mocap period, µs.
    pub fn mocap_period_us(&self) -> u64 {
        self.mocap_period_us
    }

    /// IMU period, µs.
    pub fn imu_period_us(&self) -> u64 {
        self.imu_period_us
    }

    /// The samples due at `plant.time_us()`. A second call at the same instant
    /// returns an empty frame (no duplicated samples).
    pub fn sample(&mut self, plant: &Plant) -> SensorFrame {
        let t = plant.time_us();
        if self.last_time_us == Some(t) {
            return SensorFrame::default();
        }
        self.last_time_us = Some(t);
        let truth = plant.state();
        let imu = is_multiple(t, self.imu_period_us)
            .then(|| self.imu.measure(truth, &plant.accel_mps2(), t));
        let mocap = is_multiple(t, self.mocap_period_us).then(|| self.mocap.measure(truth, t));
        SensorFrame { imu, mocap }
    }
}
