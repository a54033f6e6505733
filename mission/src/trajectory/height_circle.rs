//! Appendix B (i): horizontal circle with a sinusoidal height command whose
//! frequency is doubled during the motion.
//!
//! x, y as in [`super::Circle`]; z = z0 + a sin θz(t) with θz piecewise linear:
//! θz = φz + ωz t for t < t_sw, θz = φz + ωz t_sw + k ωz (t − t_sw) after,
//! k = `height_omega_factor` (2: "the frequency of the height command is
//! doubled during the motion"). θz is continuous, so z is continuous at t_sw;
//! ż = a θ̇z cos θz jumps there (θ̇z goes from ωz to kωz) unless cos θz(t_sw) = 0,
//! and z̈, z⃛, z⁗ jump too. The paper's lab command was switched the same way;
//! the jump is part of the test ("increased demand on quadrotor actuators").
//!
//! The paper gives no numbers. Defaults (choices, sized for a ~3 m × 3 m × 2 m
//! lab and a 1.4 kg vehicle with thrust-to-weight 1.75): r = 0.6 m, ω = 0.8
//! rad/s (horizontal rω² = 0.38 m/s²), z0 = 1.0 m, a = 0.2 m, ωz = 0.8 rad/s
//! doubled at t_sw = 15 s (vertical a(2ωz)² = 0.51 m/s² after the switch), so
//! the peak acceleration stays below 0.9 m/s² and z stays in [0.8, 1.2] m.

use super::assemble;
use super::circle::horizontal;
use super::sin_derivs;
use crate::flat::{FlatOutput, Trajectory};
use crate::validate::{finite, finite3, non_negative, positive, PlanError};
use serde::{Deserialize, Serialize};

/// Appendix B (i). Every field has a default (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct HeightCircle {
    /// Circle centre; `center_m[2]` is the mean height z0, m. Default (0, 0, 1.0).
    pub center_m: [f64; 3],
    /// Radius, m. Default 0.6.
    pub radius_m: f64,
    /// Horizontal angular rate, rad/s. Default 0.8.
    pub omega_radps: f64,
    /// Horizontal phase at t = 0, rad. Default 0.
    pub phase_rad: f64,
    /// Height amplitude a, m. Default 0.2.
    pub height_amplitude_m: f64,
    /// Height angular rate ωz before the switch, rad/s. Default 0.8.
    pub height_omega_radps: f64,
    /// Height phase φz at t = 0, rad. Default 0.
    pub height_phase_rad: f64,
    /// Time of the frequency change t_sw, s since the trajectory start. Default 15.
    pub switch_s: f64,
    /// Factor k on ωz after the switch. Default 2 (doubling, Appendix B).
    pub height_omega_factor: f64,
    /// Heading at t = 0, rad. Default 0.
    pub yaw_rad: f64,
    /// Constant heading rate, rad/s. Default 0.
    pub yaw_rate_radps: f64,
}

impl Default for HeightCircle {
    fn default() -> Self {
        Self {
            center_m: [0.0, 0.0, 1.0],
            radius_m: 0.6,
            omega_radps: 0.8,
            phase_rad: 0.0,
            height_amplitude_m: 0.2,
            height_omega_radps: 0.8,
            height_phase_rad: 0.0,
            switch_s: 15.0,
            height_omega_factor: 2.0,
            yaw_rad: 0.0,
            yaw_rate_radps: 0.0,
        }
    }
}

impl HeightCircle {
    /// Check every value; errors name `key.field`.
    pub fn validate(&self, key: &str) -> Result<(), PlanError> {
        finite3(&format!("{key}.center_m"), &self.center_m)?;
        non_negative(&format!("{key}.radius_m"), self.radius_m)?;
        finite(&format!("{key}.omega_radps"), self.omega_radps)?;
        finite(&format!("{key}.phase_rad"), self.phase_rad)?;
        finite(
            &format!("{key}.height_amplitude_m"),
            self.height_amplitude_m,
        )?;
        finite(
            &format!("{key}.height_omega_radps"),
            self.height_omega_radps,
        )?;
        finite(&format!("{key}.height_phase_rad"), self.height_phase_rad)?;
        non_negative(&format!("{key}.switch_s"), self.switch_s)?;
        positive(
            &format!("{key}.height_omega_factor"),
            self.height_omega_factor,
        )?;
        finite(&format!("{key}.yaw_rad"), self.yaw_rad)?;
        finite(&format!("{key}.yaw_rate_radps"), self.yaw_rate_radps)
    }

    /// Height phase θz(t) and its rate θ̇z(t); the rate after the switch
    /// applies from t_sw on (inclusive).
    pub fn height_phase(&self, t_s: f64) -> (f64, f64) {
        let w = self.height_omega_radps;
        if t_s < self.switch_s {
            (self.height_phase_rad + w * t_s, w)
        } else {
            let w2 = self.height_omega_factor * w;
            (
                self.height_phase_rad + w * self.switch_s + w2 * (t_s - self.switch_s),
                w2,
            )
        }
    }
}

impl Trajectory for HeightCircle {
    fn sample(&self, t_s: f64) -> FlatOutput {
        let [cx, cy, cz] = self.center_m;
        let theta = self.phase_rad + self.omega_radps * t_s;
        let [x, y] = horizontal(cx, cy, self.radius_m, self.omega_radps, theta);
        let (theta_z, omega_z) = self.height_phase(t_s);
        let mut z = sin_derivs(self.height_amplitude_m, omega_z, theta_z);
        z[0] += cz;
        assemble([x, y, z], self.yaw_rad, self.yaw_rate_radps, t_s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::trajectory::testutil::{check_fd, times, Bounds, H_S};

    fn shape() -> HeightCircle {
        HeightCircle {
            yaw_rate_radps: 0.2,
            yaw_rad: -0.4,
            height_phase_rad: 0.3,
            ..HeightCircle::default()
        }
    }

    #[test]
    fn derivatives_match_finite_differences_away_from_switch() {
        let h = shape();
        // Stay 10 h away from the switch: the central difference straddling a
        // kink is not a derivative test.
        let ts: Vec<f64> = times(-2.0, 40.0, 421)
            .into_iter()
            .filter(|t| (t - h.switch_s).abs() > 10.0 * H_S)
            .collect();
        assert!(ts.len() > 400);
        // Amplitude ≤ 0.6 m, rates ≤ 2·0.8 = 1.6 rad/s, offsets ≤ 1 m.
        let b = Bounds::sinusoid(1.0, 0.6, 1.6, 0.4, 0.2, 40.0);
        let worst = check_fd(&h, &ts, &b);
        assert!(worst <= 1.0, "worst ratio {worst}");
    }

    #[test]
    fn position_continuous_at_switch_velocity_jumps() {
        let h = shape();
        let before = h.sample(h.switch_s - 1e-12);
        let at = h.sample(h.switch_s);
        // |ż| ≤ a·kωz = 0.32 m/s, so 1e-12 s moves < 1e-12 m; allow 1e-10 m.
        assert!((at.pos_m - before.pos_m).amax() < 1e-10);
        // Velocity jump is a ωz (k − 1) cos θz(t_sw) exactly.
        let (theta, _) = h.height_phase(h.switch_s);
        let want = h.height_amplitude_m
            * h.height_omega_radps
            * (h.height_omega_factor - 1.0)
            * theta.cos();
        let got = at.vel_mps.z - before.vel_mps.z;
        assert!((got - want).abs() < 1e-12, "jump {got} vs {want}");
    }

    #[test]
    fn frequency_doubles_after_switch() {
        let h = HeightCircle::default();
        // Before the switch the height period is 2π/0.8; after it 2π/1.6.
        let p1 = 2.0 * std::f64::consts::PI / 0.8;
        let p2 = p1 / 2.0;
        let z = |t: f64| h.sample(t).pos_m.z;
        assert!((z(1.0) - z(1.0 + p1)).abs() < 1e-12);
        assert!((z(20.0) - z(20.0 + p2)).abs() < 1e-12);
        // The vertical speed peaks at a·2ωz = 0.32 m/s after the switch.
        let peak = (0..1000)
            .map(|i| h.sample(20.0 + p2 * i as f64 / 1000.0).vel_mps.z.abs())
            .fold(0.0, f64::max);
        // Sampled peak of a cosine on a 1000-point grid is within 1 − cos(π/1000) ≈ 5e-6 relative.
        assert!((peak - 0.32).abs() < 0.32 * 1e-5, "peak {peak}");
    }

    #[test]
    fn default_peak_acceleration_is_modest() {
        let h = HeightCircle::default();
        let peak = times(0.0, 40.0, 4001)
            .iter()
            .map(|&t| h.sample(t).acc_mps2.norm())
            .fold(0.0, f64::max);
        // Bound from the docs: sqrt(0.384² + 0.512²) = 0.64 m/s² < 0.9.
        assert!(peak <= 0.64 + 1e-9, "peak {peak}");
    }
}
