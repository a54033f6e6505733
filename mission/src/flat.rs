//! Flat outputs: what a trajectory commands at one instant.
//!
//! Position in the paper's z-up world frame, SI units, with the derivatives a
//! differentially-flat quadrotor controller can use as feed-forward.

use nalgebra::Vector3;

/// Position, its first four derivatives and the heading with two derivatives.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FlatOutput {
    /// Position p, m (world, z up).
    pub pos_m: Vector3<f64>,
    /// Velocity ṗ, m/s.
    pub vel_mps: Vector3<f64>,
    /// Acceleration p̈, m/s².
    pub acc_mps2: Vector3<f64>,
    /// Jerk, m/s³.
    pub jerk_mps3: Vector3<f64>,
    /// Snap, m/s⁴.
    pub snap_mps4: Vector3<f64>,
    /// Heading ξ3 = atan2(-r12, r22), rad.
    pub yaw_rad: f64,
    /// Heading rate, rad/s.
    pub yaw_rate_radps: f64,
    /// Heading acceleration, rad/s².
    pub yaw_acc_radps2: f64,
}

impl FlatOutput {
    /// A set-point: hold `pos_m` with heading `yaw_rad`, every derivative zero.
    pub fn hold(pos_m: Vector3<f64>, yaw_rad: f64) -> Self {
        Self {
            pos_m,
            yaw_rad,
            ..Self::default()
        }
    }

    /// True when every field is finite.
    pub fn is_finite(&self) -> bool {
        [
            self.pos_m,
            self.vel_mps,
            self.acc_mps2,
            self.jerk_mps3,
            self.snap_mps4,
        ]
        .iter()
        .all(|v| v.iter().all(|x| x.is_finite()))
            && self.yaw_rad.is_finite()
            && self.yaw_rate_radps.is_finite()
            && self.yaw_acc_radps2.is_finite()
    }
}

/// Anything that can be sampled as a flat output at a time since its start.
pub trait Trajectory {
    /// The flat output `t_s` seconds after the trajectory's start.
    fn sample(&self, t_s: f64) -> FlatOutput;
}
