//! Set-point: Table 6 (i), e.g. hover at (0.4, 0, 0.5) m.

use crate::flat::{FlatOutput, Trajectory};
use crate::validate::{finite, finite3, PlanError};
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

/// Hold a fixed position and heading; every derivative is zero.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Hold {
    /// Position held, m (world, z up).
    pub pos_m: [f64; 3],
    /// Heading held, rad. Default 0.
    #[serde(default)]
    pub yaw_rad: f64,
}

impl Hold {
    /// Check every value; errors name `key.field`.
    pub fn validate(&self, key: &str) -> Result<(), PlanError> {
        finite3(&format!("{key}.pos_m"), &self.pos_m)?;
        finite(&format!("{key}.yaw_rad"), self.yaw_rad)
    }
}

impl Trajectory for Hold {
    fn sample(&self, _t_s: f64) -> FlatOutput {
        FlatOutput::hold(Vector3::from(self.pos_m), self.yaw_rad)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hold_is_constant_with_zero_derivatives() {
        let h = Hold {
            pos_m: [0.4, 0.0, 0.5],
            yaw_rad: 0.3,
        };
        for t in [0.0, 1.0, 100.0] {
            let s = h.sample(t);
            // Exact: the set-point is copied, not computed.
            assert_eq!(s.pos_m, Vector3::new(0.4, 0.0, 0.5));
            assert_eq!(s.yaw_rad, 0.3);
            assert_eq!(
                s.vel_mps.norm() + s.acc_mps2.norm() + s.jerk_mps3.norm(),
                0.0
            );
            assert_eq!(
                s.snap_mps4.norm() + s.yaw_rate_radps.abs() + s.yaw_acc_radps2.abs(),
                0.0
            );
        }
    }
}
