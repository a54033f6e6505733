//! Appendix B (ii): a circle in a vertical plane, "when gravity acts as a
//! disturbance non-trivially" (the thrust must vary along the loop).
//!
//! p = c + r cos θ (cos α, sin α, 0) + r sin θ (0, 0, 1), θ = φ + ωt, where α
//! (`azimuth_rad`) is the horizontal direction of the plane.
//!
//! The paper gives no numbers. Defaults (choices): c = (0, 0, 1.2) m, α = 0
//! (plane x–z), r = 0.5 m so z ∈ [0.7, 1.7] m fits a 2 m lab ceiling with
//! margin, ω = 0.6 rad/s (period 10.5 s, rω² = 0.18 m/s²), φ = 0 (start at
//! the side of the loop, at the centre height).

use super::{assemble, cos_derivs, sin_derivs};
use crate::flat::{FlatOutput, Trajectory};
use crate::validate::{finite, finite3, non_negative, PlanError};
use serde::{Deserialize, Serialize};

/// Appendix B (ii). Every field has a default (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct VerticalCircle {
    /// Centre, m. Default (0, 0, 1.2).
    pub center_m: [f64; 3],
    /// Horizontal direction α of the plane, rad from +x. Default 0.
    pub azimuth_rad: f64,
    /// Radius, m. Default 0.5.
    pub radius_m: f64,
    /// Angular rate ω, rad/s. Default 0.6.
    pub omega_radps: f64,
    /// Phase φ at t = 0, rad (0: horizontal offset, π/2: top). Default 0.
    pub phase_rad: f64,
    /// Heading at t = 0, rad. Default 0.
    pub yaw_rad: f64,
    /// Constant heading rate, rad/s. Default 0.
    pub yaw_rate_radps: f64,
}

impl Default for VerticalCircle {
    fn default() -> Self {
        Self {
            center_m: [0.0, 0.0, 1.2],
            azimuth_rad: 0.0,
            radius_m: 0.5,
            omega_radps: 0.6,
            phase_rad: 0.0,
            yaw_rad: 0.0,
            yaw_rate_radps: 0.0,
        }
    }
}

impl VerticalCircle {
    /// Check every value; errors name `key.field`.
    pub fn validate(&self, key: &str) -> Result<(), PlanError> {
        finite3(&format!("{key}.center_m"), &self.center_m)?;
        finite(&format!("{key}.azimuth_rad"), self.azimuth_rad)?;
        non_negative(&format!("{key}.radius_m"), self.radius_m)?;
        finite(&format!("{key}.omega_radps"), self.omega_radps)?;
        finite(&format!("{key}.phase_rad"), self.phase_rad)?;
        finite(&format!("{key}.yaw_rad"), self.yaw_rad)?;
        finite(&format!("{key}.yaw_rate_radps"), self.yaw_rate_radps)
    }
}

impl Trajectory for VerticalCircle {
    fn sample(&self, t_s: f64) -> FlatOutput {
        let theta = self.phase_rad + self.omega_radps * t_s;
        let horiz = cos_derivs(self.radius_m, self.omega_radps, theta);
        let mut z = sin_derivs(self.radius_m, self.omega_radps, theta);
        let (sa, ca) = self.azimuth_rad.sin_cos();
        let mut x = horiz.map(|h| h * ca);
        let mut y = horiz.map(|h| h * sa);
        x[0] += self.center_m[0];
        y[0] += self.center_m[1];
        z[0] += self.center_m[2];
        assemble([x, y, z], self.yaw_rad, self.yaw_rate_radps, t_s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::trajectory::testutil::{check_fd, times, Bounds};
    use nalgebra::Vector3;

    #[test]
    fn derivatives_match_finite_differences() {
        let v = VerticalCircle {
            azimuth_rad: 0.7,
            yaw_rate_radps: -0.25,
            phase_rad: 1.0,
            ..VerticalCircle::default()
        };
        let b = Bounds::sinusoid(1.2, 0.5, 0.6, 0.0, 0.25, 40.0);
        let worst = check_fd(&v, &times(-1.0, 40.0, 301), &b);
        assert!(worst <= 1.0, "worst ratio {worst}");
    }

    #[test]
    fn stays_in_its_plane_on_its_circle() {
        let v = VerticalCircle {
            azimuth_rad: 0.7,
            center_m: [0.3, -0.1, 1.2],
            ..VerticalCircle::default()
        };
        let c = Vector3::from(v.center_m);
        // Normal of the plane: horizontal, perpendicular to the azimuth.
        let n = Vector3::new(-(0.7f64).sin(), (0.7f64).cos(), 0.0);
        for t in times(0.0, 20.0, 200) {
            let d = v.sample(t).pos_m - c;
            // Rounding of a few products of O(1) numbers: 1e-12 m.
            assert!(d.dot(&n).abs() < 1e-12);
            assert!((d.norm() - 0.5).abs() < 1e-12);
        }
        // Top of the loop at θ = π/2: z = 1.7 m.
        let top = v.sample(std::f64::consts::FRAC_PI_2 / 0.6).pos_m.z;
        assert!((top - 1.7).abs() < 1e-12);
    }
}
