//! Appendix B (iii): a three-dimensional Lissajous curve, the "significantly
//! aggressive motion".
//!
//! p_k = c_k + A_k sin(ω_k t + φ_k) for each axis k.
//!
//! The paper gives no numbers. Defaults (choices): c = (0, 0, 1.2) m,
//! A = (0.6, 0.6, 0.3) m (fits 3 m × 3 m × 2 m with ≥ 0.5 m margin),
//! ω = (0.6, 1.2, 0.9) rad/s (ratios 2 : 4 : 3, so the curve closes after
//! 2π/0.3 ≈ 20.9 s), φ = 0. Peak acceleration
//! √(0.216² + 0.864² + 0.243²) ≈ 0.92 m/s², well inside what a vehicle with
//! thrust-to-weight 1.75 can produce.

use super::{assemble, sin_derivs};
use crate::flat::{FlatOutput, Trajectory};
use crate::validate::{finite, finite3, PlanError};
use serde::{Deserialize, Serialize};

/// Appendix B (iii). Every field has a default (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Lissajous {
    /// Centre c, m. Default (0, 0, 1.2).
    pub center_m: [f64; 3],
    /// Amplitudes A_k, m. Default (0.6, 0.6, 0.3).
    pub amplitude_m: [f64; 3],
    /// Angular rates ω_k, rad/s. Default (0.6, 1.2, 0.9).
    pub omega_radps: [f64; 3],
    /// Phases φ_k, rad. Default (0, 0, 0).
    pub phase_rad: [f64; 3],
    /// Heading at t = 0, rad. Default 0.
    pub yaw_rad: f64,
    /// Constant heading rate, rad/s. Default 0.
    pub yaw_rate_radps: f64,
}

impl Default for Lissajous {
    fn default() -> Self {
        Self {
            center_m: [0.0, 0.0, 1.2],
            amplitude_m: [0.6, 0.6, 0.3],
            omega_radps: [0.6, 1.2, 0.9],
            phase_rad: [0.0; 3],
            yaw_rad: 0.0,
            yaw_rate_radps: 0.0,
        }
    }
}

impl Lissajous {
    /// Check every value; errors name `key.field`.
    pub fn validate(&self, key: &str) -> Result<(), PlanError> {
        finite3(&format!("{key}.center_m"), &self.center_m)?;
        finite3(&format!("{key}.amplitude_m"), &self.amplitude_m)?;
        finite3(&format!("{key}.omega_radps"), &self.omega_radps)?;
        finite3(&format!("{key}.phase_rad"), &self.phase_rad)?;
        finite(&format!("{key}.yaw_rad"), self.yaw_rad)?;
        finite(&format!("{key}.yaw_rate_radps"), self.yaw_rate_radps)
    }
}

impl Trajectory for Lissajous {
    fn sample(&self, t_s: f64) -> FlatOutput {
        let axis = |k: usize| {
            let w = self.omega_radps[k];
            let mut d = sin_derivs(self.amplitude_m[k], w, self.phase_rad[k] + w * t_s);
            d[0] += self.center_m[k];
            d
        };
        assemble(
            [axis(0), axis(1), axis(2)],
            self.yaw_rad,
            self.yaw_rate_radps,
            t_s,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::trajectory::testutil::{check_fd, times, Bounds};

    #[test]
    fn derivatives_match_finite_differences() {
        let l = Lissajous {
            phase_rad: [0.1, -0.5, 2.0],
            yaw_rad: 1.0,
            yaw_rate_radps: 0.4,
            ..Lissajous::default()
        };
        let b = Bounds::sinusoid(1.2, 0.6, 1.2, 1.0, 0.4, 40.0);
        let worst = check_fd(&l, &times(-1.0, 40.0, 401), &b);
        assert!(worst <= 1.0, "worst ratio {worst}");
    }

    #[test]
    fn default_closes_after_common_period_and_peak_acc_is_modest() {
        let l = Lissajous::default();
        let period = 2.0 * std::f64::consts::PI / 0.3;
        for t in [0.0, 3.0, 7.7] {
            let d = (l.sample(t + period).pos_m - l.sample(t).pos_m).amax();
            // sin of arguments ≤ 30 rad: rounding of ω·t ~ 1e-14 rad.
            assert!(d < 1e-12, "gap {d}");
        }
        let peak = times(0.0, period, 20001)
            .iter()
            .map(|&t| l.sample(t).acc_mps2.norm())
            .fold(0.0, f64::max);
        // Componentwise peaks (0.216, 0.864, 0.243) m/s² bound the norm by 0.92.
        assert!(peak < 0.92, "peak {peak}");
    }
}
