//! On-board IMU: gyroscope and accelerometer with additive Gaussian noise.
//!
//! Gyro: ω + N(0, σ_ω² I) (Table 3). Accelerometer: the specific force in the body
//! frame, R^T (a + g e3), + N(0, σ_a² I); at rest (or held by the floor) it reads
//! +g e3 in the body frame. No bias, scale-factor or alignment error (choice: the
//! paper's simulation has none; add them here if a scenario needs them).

use qball::{Vec3, GRAVITY_MPS2};
use rand_chacha::ChaCha8Rng;

use super::noise::normal3;
use crate::rigid_body::RigidBodyState;

/// One IMU sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImuSample {
    /// Simulation time of the measurement, µs.
    pub time_us: u64,
    /// Body angular rate, rad/s.
    pub gyro_radps: Vec3,
    /// Specific force, body frame, m/s².
    pub accel_mps2: Vec3,
}

/// Standard deviations and switch of the IMU model (from `SensorConfig`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImuNoise {
    pub enabled: bool,
    pub gyro_std_radps: f64,
    pub accel_std_mps2: f64,
}

/// The seeded IMU measurement model (no timing: see `Sensors`).
#[derive(Debug, Clone)]
pub struct ImuModel {
    noise: ImuNoise,
    rng: ChaCha8Rng,
}

impl ImuModel {
    pub fn new(noise: ImuNoise, rng: ChaCha8Rng) -> Self {
        Self { noise, rng }
    }

    /// Measures `truth` whose CoM has world acceleration `accel_world_mps2`.
    #[inline]
    pub fn measure(
        &mut self,
        truth: &RigidBodyState,
        accel_world_mps2: &Vec3,
        time_us: u64,
    ) -> ImuSample {
        let mut specific = *accel_world_mps2;
        specific.z += GRAVITY_MPS2;
        let mut accel_mps2 = truth.rot.transpose() * specific;
        let mut gyro_radps = truth.rate_radps;
        if self.noise.enabled {
            gyro_radps += normal3(&mut self.rng, self.noise.gyro_std_radps);
            accel_mps2 += normal3(&mut self.rng, self.noise.accel_std_mps2);
        }
        ImuSample {
            time_us,
            gyro_radps,
            accel_mps2,
        }
    }
}
