//! Motion capture (section V: 8-camera Vicon at 100 Hz; section IV: additive
//! Gaussian noise with the variances of Table 3).
//!
//! Position and velocity: truth + N(0, σ² I). The simulated velocity is measured
//! directly with σ_ṗ² (section IV); the lab's numerical differentiation with the
//! 40 Hz filter H(s) = 40 s/(s + 40) is the autopilot's business, not the sensor's.
//!
//! Attitude, selectable:
//! * `direct` (default): R·exp(ŵ), w ~ N(0, σ_R² I), a small random rotation in the
//!   body frame (Table 3's σ_R² read as a rotation-vector variance, rad²);
//! * `markers`: the construction of section V. Markers "back" (−a, 0, 0), "front"
//!   (a, 0, 0) and "left" (0, a, 0) (body frame, a = `marker_arm_m`) are placed in
//!   the world, each corrupted by N(0, σ_m² I); v1 = front − back, v2 = left − back
//!   and Gram-Schmidt (`qball::so3::from_markers`) give R. The "top" marker v3 of
//!   the paper is implied by x × y and not simulated.

use qball::{Mat3, Vec3};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::noise::{normal3, small_rotation};
use crate::rigid_body::RigidBodyState;

/// One motion-capture frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MocapSample {
    /// Simulation time of the measurement, µs.
    pub time_us: u64,
    /// CoM position, world frame, m.
    pub pos_m: Vec3,
    /// CoM velocity, world frame, m/s.
    pub vel_mps: Vec3,
    /// Attitude body → world (orthonormal).
    pub rot: Mat3,
}

/// How the mocap attitude is produced.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum MocapAttitude {
    /// R·exp(ŵ) with w ~ N(0, σ_R² I).
    #[default]
    Direct,
    /// Gram-Schmidt on noisy marker positions (section V).
    Markers,
}

/// Standard deviations and switches of the mocap model (from `SensorConfig`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MocapNoise {
    pub enabled: bool,
    pub pos_std_m: f64,
    pub vel_std_mps: f64,
    pub rot_std_rad: f64,
    pub attitude: MocapAttitude,
    pub marker_arm_m: f64,
    pub marker_std_m: f64,
}

/// The seeded mocap measurement model (no timing: see `Sensors`).
#[derive(Debug, Clone)]
pub struct MocapModel {
    noise: MocapNoise,
    rng: ChaCha8Rng,
}

impl MocapModel {
    pub fn new(noise: MocapNoise, rng: ChaCha8Rng) -> Self {
        Self { noise, rng }
    }

    /// Measures `truth` at `time_us`. Noise off: exactly the truth (markers mode:
    /// the Gram-Schmidt of exact markers, equal to R to rounding).
    #[inline]
    pub fn measure(&mut self, truth: &RigidBodyState, time_us: u64) -> MocapSample {
        let n = &self.noise;
        let (pos_m, vel_mps) = if n.enabled {
            (
                truth.pos_m + normal3(&mut self.rng, n.pos_std_m),
                truth.vel_mps + normal3(&mut self.rng, n.vel_std_mps),
            )
        } else {
            (truth.pos_m, truth.vel_mps)
        };
        let rot = match n.attitude {
            MocapAttitude::Direct if n.enabled => {
                truth.rot * small_rotation(&mut self.rng, n.rot_std_rad)
            }
            MocapAttitude::Direct => truth.rot,
            MocapAttitude::Markers => self.markers_rotation(truth),
        };
        MocapSample {
            time_us,
            pos_m,
            vel_mps,
            rot,
        }
    }

    fn markers_rotation(&mut self, truth: &RigidBodyState) -> Mat3 {
        let a = self.noise.marker_arm_m;
        let std = if self.noise.enabled {
            self.noise.marker_std_m
        } else {
            0.0
        };
        let mut place = |body: Vec3| -> Vec3 {
            let w = truth.pos_m + truth.rot * body;
            if std > 0.0 {
                w + normal3(&mut self.rng, std)
            } else {
                w
            }
        };
        let back = place(Vec3::new(-a, 0.0, 0.0));
        let front = place(Vec3::new(a, 0.0, 0.0));
        let left = place(Vec3::new(0.0, a, 0.0));
        // Degenerate only if the noise is comparable to the 0.2 m marker spacing,
        // which validation rules out in practice; fall back to the truth then.
        qball::so3::from_markers(&(front - back), &(left - back)).unwrap_or(truth.rot)
    }
}
