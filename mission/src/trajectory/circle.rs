//! Horizontal circle: eq. (30) and Table 6 (ii).
//!
//! x = cx + r cos(φ + ωt), y = cy + r sin(φ + ωt), z = cz, ψ = ψ0 + ψ̇t.
//!
//! - Eq. (30), x = 0.5 sin(0.5t), y = 0.5 cos(0.5t), z = 1.5, ψ = 0, is
//!   r = 0.5, ω = −0.5, φ = π/2, c = (0, 0, 1.5): cos(π/2 − t/2) = sin(t/2)
//!   and sin(π/2 − t/2) = cos(t/2).
//! - Table 6 (ii), (0.4 + cos t, sin t, 0.5), is r = 1, ω = 1, φ = 0,
//!   c = (0.4, 0, 0.5).

use super::{assemble, cos_derivs, sin_derivs};
use crate::flat::{FlatOutput, Trajectory};
use crate::validate::{finite, finite3, non_negative, PlanError};
use serde::{Deserialize, Serialize};

/// A circle in the horizontal plane z = `center_m[2]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Circle {
    /// Centre, m.
    pub center_m: [f64; 3],
    /// Radius r, m (≥ 0).
    pub radius_m: f64,
    /// Angular rate ω, rad/s; negative runs clockwise seen from above.
    pub omega_radps: f64,
    /// Phase φ at t = 0, rad. Default 0.
    #[serde(default)]
    pub phase_rad: f64,
    /// Heading at t = 0, rad. Default 0.
    #[serde(default)]
    pub yaw_rad: f64,
    /// Constant heading rate, rad/s. Default 0 (the paper holds ψ = 0).
    #[serde(default)]
    pub yaw_rate_radps: f64,
}

impl Circle {
    /// The circle of eq. (30): x = 0.5 sin(0.5t), y = 0.5 cos(0.5t), z = 1.5.
    pub fn paper_eq30() -> Self {
        Self {
            center_m: [0.0, 0.0, 1.5],
            radius_m: 0.5,
            omega_radps: -0.5,
            phase_rad: std::f64::consts::FRAC_PI_2,
            yaw_rad: 0.0,
            yaw_rate_radps: 0.0,
        }
    }

    /// Table 6 (ii) for LARS: (0.4 + cos t, sin t, 0.5).
    pub fn table6() -> Self {
        Self {
            center_m: [0.4, 0.0, 0.5],
            radius_m: 1.0,
            omega_radps: 1.0,
            phase_rad: 0.0,
            yaw_rad: 0.0,
            yaw_rate_radps: 0.0,
        }
    }

    /// Check every value; errors name `key.field`.
    pub fn validate(&self, key: &str) -> Result<(), PlanError> {
        finite3(&format!("{key}.center_m"), &self.center_m)?;
        non_negative(&format!("{key}.radius_m"), self.radius_m)?;
        finite(&format!("{key}.omega_radps"), self.omega_radps)?;
        finite(&format!("{key}.phase_rad"), self.phase_rad)?;
        finite(&format!("{key}.yaw_rad"), self.yaw_rad)?;
        finite(&format!("{key}.yaw_rate_radps"), self.yaw_rate_radps)
    }
}

/// x and y derivative stacks of a horizontal circle (shared with the height circle).
pub(crate) fn horizontal(cx: f64, cy: f64, r: f64, omega: f64, theta: f64) -> [[f64; 5]; 2] {
    let mut x = cos_derivs(r, omega, theta);
    let mut y = sin_derivs(r, omega, theta);
    x[0] += cx;
    y[0] += cy;
    [x, y]
}

impl Trajectory for Circle {
    fn sample(&self, t_s: f64) -> FlatOutput {
        let [cx, cy, cz] = self.center_m;
        let theta = self.phase_rad + self.omega_radps * t_s;
        let [x, y] = horizontal(cx, cy, self.radius_m, self.omega_radps, theta);
        let z = [cz, 0.0, 0.0, 0.0, 0.0];
        assemble([x, y, z], self.yaw_rad, self.yaw_rate_radps, t_s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::trajectory::testutil::{check_fd, times, Bounds};
    use nalgebra::Vector3;
    use std::f64::consts::PI;

    /// Eq. (30) at t = 0 and t = π, against the closed form of the paper.
    #[test]
    fn paper_circle_eq30_exact_values() {
        let c = Circle::paper_eq30();
        // Rounding of cos(π/2) ≈ 6e-17 and of sin/cos near π/4: 1e-12 m is
        // three orders of magnitude above it and far below anything physical.
        let tol = 1e-12;
        for t in [0.0, PI] {
            let s = c.sample(t);
            let want = Vector3::new(0.5 * (0.5 * t).sin(), 0.5 * (0.5 * t).cos(), 1.5);
            let want_v = Vector3::new(0.25 * (0.5 * t).cos(), -0.25 * (0.5 * t).sin(), 0.0);
            let want_a = Vector3::new(-0.125 * (0.5 * t).sin(), -0.125 * (0.5 * t).cos(), 0.0);
            assert!((s.pos_m - want).amax() < tol, "t={t}: {:?}", s.pos_m);
            assert!((s.vel_mps - want_v).amax() < tol);
            assert!((s.acc_mps2 - want_a).amax() < tol);
            assert_eq!(s.yaw_rad, 0.0);
        }
        // Spot values: (0, 0.5, 1.5) at t = 0, (0.5, 0, 1.5) at t = π.
        assert!((c.sample(0.0).pos_m - Vector3::new(0.0, 0.5, 1.5)).amax() < tol);
        assert!((c.sample(PI).pos_m - Vector3::new(0.5, 0.0, 1.5)).amax() < tol);
        // Start velocity (0.25, 0, 0) m/s: what a smooth transfer must reach.
        assert!((c.sample(0.0).vel_mps - Vector3::new(0.25, 0.0, 0.0)).amax() < tol);
    }

    #[test]
    fn table6_circle_values() {
        let c = Circle::table6();
        let s = c.sample(PI / 2.0);
        // (0.4 + cos(π/2), sin(π/2), 0.5) = (0.4, 1, 0.5), to rounding.
        assert!((s.pos_m - Vector3::new(0.4, 1.0, 0.5)).amax() < 1e-12);
        // Centripetal acceleration r ω² = 1 m/s² towards the centre.
        assert!((s.acc_mps2 - Vector3::new(0.0, -1.0, 0.0)).amax() < 1e-12);
    }

    #[test]
    fn circle_derivatives_match_finite_differences() {
        let c = Circle {
            center_m: [0.4, -0.2, 0.5],
            radius_m: 1.0,
            omega_radps: 1.3,
            phase_rad: 0.2,
            yaw_rad: 0.5,
            yaw_rate_radps: 0.3,
        };
        let ts = times(-3.0, 40.0, 301);
        let b = Bounds::sinusoid(0.5, 1.0, 1.3, 0.5, 0.3, 40.0);
        let worst = check_fd(&c, &ts, &b);
        assert!(worst <= 1.0, "worst ratio {worst}");
        let worst = check_fd(
            &Circle::paper_eq30(),
            &ts,
            &Bounds::sinusoid(1.5, 0.5, 0.5, 0.0, 0.0, 40.0),
        );
        assert!(worst <= 1.0, "worst ratio {worst}");
    }
}
