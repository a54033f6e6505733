//! Sensors: motion capture and IMU, each its own seeded model and its own rate.
//!
//! Timing: a sensor with period T µs (a whole multiple of the physics step) is due
//! whenever the plant clock reaches the next multiple of T; `Sensors::sample` is called once
//! per physics step after `Plant::step` and returns what is due at that instant.
//! The plant starts at t = 0, so over (0, 1 s] a 100 Hz mocap gives exactly 100
//! frames. Each model draws from its own ChaCha8 stream of the one seed, so adding
//! or removing IMU samples never changes the mocap noise sequence.

pub mod imu;
pub mod mocap;
pub mod noise;

use qball::Vec3;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

pub use imu::{ImuModel, ImuNoise, ImuSample};
pub use mocap::{MocapAttitude, MocapModel, MocapNoise, MocapSample};

use crate::checks::{check_non_negative, check_positive, sensor_period_us, ConfigError};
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
    next_mocap_us: Option<u64>,
    next_imu_us: Option<u64>,
    last_time_us: Option<u64>,
    /// The plant's floor impulse at the last IMU sample, m/s.
    last_impulse_dv_mps: Vec3,
}

/// True when a sensor with `period` is due at `t`; advances `next` past `t`.
/// The first call schedules the first multiple of `period` at or after `t`.
/// No division on the common not-due path (the hot loop calls this every step).
#[inline]
fn due(next: &mut Option<u64>, t: u64, period: u64) -> bool {
    let n = *next.get_or_insert_with(|| t.div_ceil(period) * period);
    if t >= n {
        *next = Some((t / period + 1) * period);
        true
    } else {
        false
    }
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
            next_mocap_us: None,
            next_imu_us: None,
            last_time_us: None,
            last_impulse_dv_mps: Vec3::zeros(),
        })
    }

    /// Copies of the measurement models in their current RNG state (for
    /// benchmarks and offline noise studies; using them does not advance `self`).
    pub fn models(&self) -> (MocapModel, ImuModel) {
        (self.mocap.clone(), self.imu.clone())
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
    /// returns an empty frame (no duplicated samples). Called every physics step,
    /// samples fall exactly on multiples of each period; if calls are skipped, a
    /// missed sample is taken (stamped with the current time) at the next call.
    pub fn sample(&mut self, plant: &Plant) -> SensorFrame {
        let t = plant.time_us();
        if self.last_time_us == Some(t) {
            return SensorFrame::default();
        }
        self.last_time_us = Some(t);
        let truth = plant.state();
        let imu = due(&mut self.next_imu_us, t, self.imu_period_us).then(|| {
            // The floor stops the vehicle within one physics step without a
            // force in the integrator; a real accelerometer feels that impact,
            // so its impulse since the last sample is added as the mean
            // acceleration over the period (zero, and so bit-identical, in
            // flight). Without it a vehicle that lands keeps integrating its
            // impact speed (the blind descent's touchdown test needs it).
            let dv = plant.contact_impulse_dv_mps() - self.last_impulse_dv_mps;
            self.last_impulse_dv_mps = plant.contact_impulse_dv_mps();
            let mut a = plant.accel_mps2();
            if dv != Vec3::zeros() {
                a += dv / (self.imu_period_us as f64 * 1e-6);
            }
            self.imu.measure(truth, &a, t)
        });
        let mocap = due(&mut self.next_mocap_us, t, self.mocap_period_us)
            .then(|| self.mocap.measure(truth, t));
        SensorFrame { imu, mocap }
    }
}

#[cfg(test)]
mod tests {
    use super::noise::rotation_log;
    use super::*;
    use crate::config::SimConfig;
    use crate::rigid_body::RigidBodyState;
    use qball::{Vec3, GRAVITY_MPS2};

    fn truth() -> RigidBodyState {
        RigidBodyState {
            pos_m: Vec3::new(1.0, -0.5, 1.2),
            vel_mps: Vec3::new(0.3, 0.1, -0.2),
            rot: qball::so3::exp(&Vec3::new(0.2, -0.1, 0.7)),
            rate_radps: Vec3::new(0.5, -0.4, 0.1),
        }
    }

    fn rng(seed: u64, stream: u64) -> ChaCha8Rng {
        let mut r = ChaCha8Rng::seed_from_u64(seed);
        r.set_stream(stream);
        r
    }

    /// Per-axis sample variance of `n` draws of `f`.
    fn variance(n: usize, mut f: impl FnMut() -> Vec3) -> Vec3 {
        let (mut s1, mut s2) = (Vec3::zeros(), Vec3::zeros());
        for _ in 0..n {
            let x = f();
            s1 += x;
            s2 += x.component_mul(&x);
        }
        let m = s1 / n as f64;
        s2 / n as f64 - m.component_mul(&m)
    }

    /// 1e5 samples: the variance estimate has relative std √(2/1e5) = 0.45 %, so a
    /// 5 % band is an 11-σ bound (never fails by chance, catches a wrong σ).
    fn assert_var(got: Vec3, want: f64, what: &str) {
        for v in got.iter() {
            assert!((v / want - 1.0).abs() < 0.05, "{what}: {v:e} vs {want:e}");
        }
    }

    #[test]
    fn mocap_variances_match_table_3() {
        let cfg = SensorConfig::default();
        let t = truth();
        let mut m = MocapModel::new(cfg.mocap_noise(), rng(1, MOCAP_STREAM));
        let n = 100_000;
        let mut samples = Vec::with_capacity(n);
        for k in 0..n {
            samples.push(m.measure(&t, k as u64));
        }
        let mut it = samples.iter();
        assert_var(
            variance(n, || it.next().unwrap().pos_m - t.pos_m),
            1e-6,
            "σ_p²",
        );
        let mut it = samples.iter();
        assert_var(
            variance(n, || it.next().unwrap().vel_mps - t.vel_mps),
            0.01,
            "σ_ṗ²",
        );
        // R_meas = R exp(ŵ): w = log(Rᵀ R_meas).
        let mut it = samples.iter();
        let rt = t.rot.transpose();
        assert_var(
            variance(n, || rotation_log(&(rt * it.next().unwrap().rot))),
            1e-4,
            "σ_R²",
        );
        for s in &samples[..100] {
            let e = (s.rot.transpose() * s.rot - qball::Mat3::identity())
                .abs()
                .max();
            assert!(e < 1e-12, "measured R orthonormal: {e:e}");
        }
    }

    #[test]
    fn imu_variances_and_specific_force() {
        let cfg = SensorConfig::default();
        let t = truth();
        let a = Vec3::new(0.5, 0.0, -1.0);
        let f_body = t.rot.transpose() * (a + Vec3::new(0.0, 0.0, GRAVITY_MPS2));
        let mut m = ImuModel::new(cfg.imu_noise(), rng(1, IMU_STREAM));
        let n = 100_000;
        let samples: Vec<ImuSample> = (0..n).map(|k| m.measure(&t, &a, k as u64)).collect();
        let mut it = samples.iter();
        assert_var(
            variance(n, || it.next().unwrap().gyro_radps - t.rate_radps),
            0.01,
            "σ_ω²",
        );
        let mut it = samples.iter();
        assert_var(
            variance(n, || it.next().unwrap().accel_mps2 - f_body),
            0.0025,
            "σ_a²",
        );
        // Mean specific force within 4σ/√n = 6e-4 m/s² of the truth.
        let mean: Vec3 = samples.iter().map(|s| s.accel_mps2).sum::<Vec3>() / n as f64;
        assert!((mean - f_body).abs().max() < 6e-4, "{mean:?} vs {f_body:?}");
    }

    #[test]
    fn noise_off_gives_the_exact_truth() {
        let cfg = SensorConfig {
            noise: false,
            ..SensorConfig::default()
        };
        let t = truth();
        let s = MocapModel::new(cfg.mocap_noise(), rng(1, 1)).measure(&t, 7);
        assert_eq!(
            (s.pos_m, s.vel_mps, s.rot, s.time_us),
            (t.pos_m, t.vel_mps, t.rot, 7)
        );
        let a = Vec3::new(0.1, 0.2, 0.3);
        let i = ImuModel::new(cfg.imu_noise(), rng(1, 2)).measure(&t, &a, 7);
        assert_eq!(i.gyro_radps, t.rate_radps);
        assert_eq!(
            i.accel_mps2,
            t.rot.transpose() * (a + Vec3::z() * GRAVITY_MPS2)
        );
        // Markers without noise: Gram-Schmidt of exact markers = R to rounding.
        let markers = SensorConfig {
            mocap_attitude: MocapAttitude::Markers,
            ..cfg
        };
        let s = MocapModel::new(markers.mocap_noise(), rng(1, 1)).measure(&t, 0);
        assert!((s.rot - t.rot).abs().max() < 1e-12);
    }

    #[test]
    fn marker_attitude_noise_follows_the_geometry() {
        // σ_m = 1 mm on each marker. Pitch and yaw come from v1 (baseline 2a =
        // 0.4 m): σ_m·√2/0.4 = 3.5 mrad; roll from v2's part off the x axis (a =
        // 0.2 m): σ_m·√2/0.2 = 7.1 mrad. Bound every axis's rms to [1, 8] mrad
        // and check the mean is unbiased (4σ/√n ≈ 2e-4 rad).
        let cfg = SensorConfig {
            mocap_attitude: MocapAttitude::Markers,
            ..SensorConfig::default()
        };
        let t = truth();
        let mut m = MocapModel::new(cfg.mocap_noise(), rng(2, 1));
        let rt = t.rot.transpose();
        let n = 20_000;
        let mut mean = Vec3::zeros();
        let var = variance(n, || {
            let w = rotation_log(&(rt * m.measure(&t, 0).rot));
            mean += w / n as f64;
            w
        });
        for v in var.iter() {
            let rms = v.sqrt();
            assert!((1e-3..8e-3).contains(&rms), "rms {rms:e}");
        }
        assert!(mean.abs().max() < 2e-4, "{mean:?}");
    }

    #[test]
    fn same_seed_same_samples_different_seed_different() {
        let t = truth();
        let cfg = SensorConfig::default();
        let mut a = MocapModel::new(cfg.mocap_noise(), rng(11, 1));
        let mut b = MocapModel::new(cfg.mocap_noise(), rng(11, 1));
        let mut c = MocapModel::new(cfg.mocap_noise(), rng(12, 1));
        for k in 0..100 {
            let (sa, sb, sc) = (a.measure(&t, k), b.measure(&t, k), c.measure(&t, k));
            assert_eq!(sa, sb);
            assert!(sa.pos_m != sc.pos_m && sa.rot != sc.rot);
        }
    }

    #[test]
    fn rates_give_exact_sample_counts() {
        let cfg = SimConfig::default();
        let mut plant = Plant::new(&cfg, 0).unwrap();
        let mut sensors = Sensors::new(&cfg.sensors, plant.physics_dt_us(), 3).unwrap();
        assert_eq!(
            (sensors.mocap_period_us(), sensors.imu_period_us()),
            (10_000, 2_000)
        );
        let (mut n_mocap, mut n_imu) = (0, 0);
        for _ in 0..1000 {
            plant.step(&[0.0; 4]);
            let f = sensors.sample(&plant);
            if let Some(m) = f.mocap {
                assert_eq!(m.time_us % 10_000, 0);
                assert_eq!(m.time_us, plant.time_us());
                n_mocap += 1;
            }
            if let Some(i) = f.imu {
                assert_eq!(i.time_us % 2_000, 0);
                n_imu += 1;
            }
            // A second call at the same instant adds nothing.
            assert_eq!(sensors.sample(&plant), SensorFrame::default());
        }
        assert_eq!(plant.time_us(), 1_000_000);
        assert_eq!((n_mocap, n_imu), (100, 500));
    }

    #[test]
    fn accelerometer_reads_plus_g_at_rest_on_the_floor() {
        let mut cfg = SimConfig::default();
        cfg.sensors.noise = false;
        let mut plant = Plant::new(&cfg, 0).unwrap();
        let mut sensors = Sensors::new(&cfg.sensors, plant.physics_dt_us(), 0).unwrap();
        plant.step(&[0.0; 4]);
        plant.step(&[0.0; 4]);
        let imu = sensors.sample(&plant).imu.unwrap();
        assert_eq!(imu.accel_mps2, Vec3::new(0.0, 0.0, GRAVITY_MPS2));
        assert_eq!(imu.gyro_radps, Vec3::zeros());
    }

    #[test]
    fn the_accelerometer_feels_a_touchdown() {
        // A free fall from 0.2 m: integrating the specific force minus gravity
        // over the whole fall and the stop gives back a velocity of zero.
        let mut sim = SimConfig::default();
        sim.sensors.noise = false;
        let mut plant = Plant::new(&sim, 0).unwrap();
        let mut s = *plant.state();
        s.pos_m.z = 0.2;
        plant.set_state(s);
        let mut sensors = Sensors::new(&sim.sensors, plant.physics_dt_us(), 3).unwrap();
        let dt = sensors.imu_period_us() as f64 * 1e-6;
        let mut v = 0.0;
        let mut touched = false;
        for _ in 0..1000 {
            plant.step(&[0.0; 4]);
            if let Some(imu) = sensors.sample(&plant).imu {
                let a_world = plant.state().rot * imu.accel_mps2;
                v += (a_world.z - GRAVITY_MPS2) * dt;
            }
            touched |= plant.on_ground();
        }
        assert!(touched);
        // Without the impulse this would be the impact speed, √(2 g h) = 1.98
        // m/s; what is left is the rectangle rule's one sample of g·dt.
        assert!(
            v.abs() <= 1.01 * GRAVITY_MPS2 * dt,
            "integrated vertical speed after landing: {v}"
        );
    }

    #[test]
    fn rate_validation_names_the_key() {
        let cfg = SensorConfig {
            imu_rate_hz: 400.0,
            ..SensorConfig::default()
        };
        let err = Sensors::new(&cfg, 1000, 0).unwrap_err().to_string();
        assert_eq!(
            err,
            "sensors.imu_rate_hz: period 2500.0 µs is not a multiple of the physics step 1000 µs"
        );
        let cfg = SensorConfig {
            mocap_rate_hz: 2000.0,
            ..SensorConfig::default()
        };
        assert!(Sensors::new(&cfg, 1000, 0).is_err(), "faster than physics");
        assert!(Sensors::new(&SensorConfig::default(), 1000, 0).is_ok());
    }
}
