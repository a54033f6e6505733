//! RGTC: the robust geometric tracking controller of Lee, Leok and McClamroch
//! ([15], built on [8]) that the paper compares against, written in the paper's
//! z-up frame (Lee et al. use z down: f and e3 change sign, nothing else).
//!
//! Translational: e_x = p − p_d, e_v = v − v_d, e_A = e_v + (c1/m) e_x,
//!   μ_x = δ_x² e_A / (δ_x |e_A| + ε_x),
//!   F = −k_x e_x − k_v e_v − μ_x + m g e3 + m p̈_d,  f = F · R e3,  b3c = F / |F|.
//! Rotational: e_R = ½ (R_cᵀ R − Rᵀ R_c)^∨, e_Ω = ω − Rᵀ R_c Ω_c,
//!   e_B = e_Ω + c2 J⁻¹ e_R,  μ_R = δ_R² e_B / (δ_R |e_B| + ε_R),
//!   M = −k_R e_R − k_Ω e_Ω − μ_R + ω × Jω − J (ω̂ Rᵀ R_c Ω_c − Rᵀ R_c Ω̇_c).
//! The uncertainty bounds δ_x (N) and δ_R (N·m) are not in the paper: they are
//! choices, and with both at zero this is the plain geometric controller of [8]
//! (docs/reproduction.md shows how the set-point offset depends on them).
//!
//! Heading: b2c is chosen so that atan2(−r12, r22) of R_c equals the commanded
//! heading exactly, the same definition as LARS's ξ3, so both fly the same yaw.

use super::{
    check_inputs, ControlError, ControlOutput, Controller, ControllerKind, ReferenceMode,
    VehicleState,
};
use mission::FlatOutput;
use qball::{so3, Airframe, Mat3, Vec3, Wrench, GRAVITY_MPS2};
use serde::{Deserialize, Serialize};

/// RGTC parameters. Defaults: Table 2; the bounds δ and the limits are choices.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RgtcConfig {
    /// Position gain k_x, N/m (Table 2: 6).
    pub k_x: f64,
    /// Velocity gain k_v, N·s/m (Table 2: 5.4).
    pub k_v: f64,
    /// Attitude gain K_R, N·m/rad, times I (Table 2: 5.3394).
    pub k_r: f64,
    /// Rate gain K_Ω, N·m·s/rad (Table 2: 0.7).
    pub k_omega: f64,
    /// Cross term c1 of e_A, kg/s (Table 2: 3.6).
    pub c1: f64,
    /// Cross term c2 of e_B, N·m·s... per J⁻¹ (Table 2: 0.6).
    pub c2: f64,
    /// Smoothing ε_x of the translational robust term, N (Table 2: 0.04).
    pub eps_x: f64,
    /// Smoothing ε_R of the rotational robust term, N·m (Table 2: 0.04).
    pub eps_r: f64,
    /// Bound δ_x on the translational force uncertainty, N. Choice: 0.3 N (about
    /// 2 % of the weight); 0 gives the plain geometric controller of [8].
    pub delta_x_n: f64,
    /// Bound δ_R on the moment uncertainty, N·m. Choice: 0.05 N·m.
    pub delta_r_nm: f64,
    /// Which parts of the set-point are used. Default: full feed-forward, as LARS.
    pub reference: ReferenceMode,
    /// Largest commanded tilt, deg (choice, as LARS: 35°).
    pub tilt_max_deg: f64,
    /// Largest total thrust as a fraction of 4·f_max (choice, as LARS: 0.9).
    pub thrust_max_frac: f64,
}

impl Default for RgtcConfig {
    fn default() -> Self {
        Self {
            k_x: 6.0,
            k_v: 5.4,
            k_r: 5.3394,
            k_omega: 0.7,
            c1: 3.6,
            c2: 0.6,
            eps_x: 0.04,
            eps_r: 0.04,
            delta_x_n: 0.3,
            delta_r_nm: 0.05,
            reference: ReferenceMode::Full,
            tilt_max_deg: 35.0,
            thrust_max_frac: 0.9,
        }
    }
}

impl RgtcConfig {
    /// Checks every value; the error names the key.
    pub fn validate(&self) -> Result<(), String> {
        let positive = [
            ("k_x", self.k_x),
            ("k_v", self.k_v),
            ("k_r", self.k_r),
            ("k_omega", self.k_omega),
            ("eps_x", self.eps_x),
            ("eps_r", self.eps_r),
        ];
        for (k, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("rgtc.{k}: must be finite and > 0 (got {v})"));
            }
        }
        let non_negative = [
            ("c1", self.c1),
            ("c2", self.c2),
            ("delta_x_n", self.delta_x_n),
            ("delta_r_nm", self.delta_r_nm),
        ];
        for (k, v) in non_negative {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!("rgtc.{k}: must be finite and >= 0 (got {v})"));
            }
        }
        super::check_limits("rgtc", self.tilt_max_deg, self.thrust_max_frac)?;
        Ok(())
    }
}

/// The robust term δ² e / (δ |e| + ε) of [15] (zero when δ = 0).
fn robust_term(e: &Vec3, delta: f64, eps: f64) -> Vec3 {
    e * (delta * delta / (delta * e.norm() + eps))
}

/// Desired attitude whose thrust axis is `b3` and whose ξ3 heading is `yaw_rad`.
pub fn attitude_with_heading(b3: &Vec3, yaw_rad: f64) -> Mat3 {
    let (s, c) = yaw_rad.sin_cos();
    // Body y axis with horizontal part along (−sin ψ, cos ψ), orthogonal to b3.
    let b2 = Vec3::new(-s, c, (s * b3.x - c * b3.y) / b3.z).normalize();
    let b1 = b2.cross(b3);
    Mat3::from_columns(&[b1, b2, *b3])
}

/// The RGTC controller. Stateless apart from its configuration.
#[derive(Debug, Clone)]
pub struct Rgtc {
    cfg: RgtcConfig,
    airframe: Airframe,
    inertia: Vec3,
}

impl Rgtc {
    pub fn new(cfg: RgtcConfig, airframe: Airframe) -> Self {
        Self {
            cfg,
            airframe,
            inertia: Vec3::from(airframe.inertia_kgm2),
        }
    }

    pub fn config(&self) -> &RgtcConfig {
        &self.cfg
    }

    pub fn set_config(&mut self, cfg: RgtcConfig) {
        self.cfg = cfg;
    }
}

impl Controller for Rgtc {
    fn reconfigure(&mut self, _lars: &super::LarsConfig, rgtc: &RgtcConfig) {
        self.set_config(*rgtc);
    }

    fn kind(&self) -> ControllerKind {
        ControllerKind::Rgtc
    }

    fn update(
        &mut self,
        state: &VehicleState,
        sp: &FlatOutput,
        dt_s: f64,
    ) -> Result<ControlOutput, ControlError> {
        check_inputs(state, sp, dt_s)?;
        let c = &self.cfg;
        let m = self.airframe.mass_kg;
        let g = GRAVITY_MPS2;
        let full = c.reference == ReferenceMode::Full;
        let e3 = Vec3::z();

        let e_x = state.pos_m - sp.pos_m;
        let e_v = if full {
            state.vel_mps - sp.vel_mps
        } else {
            state.vel_mps
        };
        let e_a = e_v + e_x * (c.c1 / m);
        let mu_x = robust_term(&e_a, c.delta_x_n, c.eps_x);
        let a_ff = if full { sp.acc_mps2 } else { Vec3::zeros() };
        let mut force = -e_x * c.k_x - e_v * c.k_v - mu_x + e3 * (m * g) + a_ff * m;

        // Keep the commanded force inside the tilt cone and above a minimum lift.
        let mut limited = false;
        let fz_min = 0.2 * m * g;
        if force.z < fz_min {
            force.z = fz_min;
            limited = true;
        }
        let horizontal = force.xy().norm();
        let h_max = force.z * c.tilt_max_deg.to_radians().tan();
        if horizontal > h_max {
            let s = h_max / horizontal;
            force.x *= s;
            force.y *= s;
            limited = true;
        }
        let b3c = force.normalize();
        let b3 = state.rot.column(2).into_owned();
        let f_max = c.thrust_max_frac * 4.0 * self.airframe.rotor_max_n;
        let thrust_wanted = force.dot(&b3);
        let thrust_n = thrust_wanted.clamp(0.0, f_max);
        limited |= thrust_n != thrust_wanted;

        let rc = attitude_with_heading(&b3c, sp.yaw_rad);
        let omega_c = if full {
            // Thrust-axis rate of the feed-forward alone (no jerk of the feedback terms).
            let acc = sp.acc_mps2 + e3 * g;
            let n = acc.norm().max(0.2 * g);
            let b = acc / n;
            let b_dot = (sp.jerk_mps3 - b * b.dot(&sp.jerk_mps3)) / n;
            Vec3::new(
                -rc.column(1).dot(&b_dot),
                rc.column(0).dot(&b_dot),
                sp.yaw_rate_radps,
            )
        } else {
            Vec3::new(0.0, 0.0, sp.yaw_rate_radps)
        };

        let r = &state.rot;
        let w = &state.rate_radps;
        let j = &self.inertia;
        let e_r = so3::vee(&(rc.transpose() * r - r.transpose() * rc)) * 0.5;
        let rt_rc_wc = r.transpose() * rc * omega_c;
        let e_w = w - rt_rc_wc;
        let e_b = e_w + e_r.component_div(j) * c.c2;
        let mu_r = robust_term(&e_b, c.delta_r_nm, c.eps_r);
        let jw = j.component_mul(w);
        let torque_nm = -e_r * c.k_r - e_w * c.k_omega - mu_r + w.cross(&jw)
            - j.component_mul(&w.cross(&rt_rc_wc));
        if !(thrust_n.is_finite() && torque_nm.iter().all(|t| t.is_finite())) {
            return Err(ControlError::NotFinite);
        }
        Ok(ControlOutput {
            wrench: Wrench {
                thrust_n,
                torque_nm,
            },
            xi_desired: Vec3::new(b3c.x / b3c.z, b3c.y / b3c.z, sp.yaw_rad),
            limited,
        })
    }

    fn reset(&mut self) {}
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::chart::{xi_of, ChartLimits};

    #[test]
    fn desired_attitude_has_the_commanded_heading_and_axis() {
        let b3 = Vec3::new(0.2, -0.3, 0.9).normalize();
        for yaw in [-2.0, -0.3, 0.0, 1.0, 3.0] {
            let rc = attitude_with_heading(&b3, yaw);
            assert!((rc.transpose() * rc - Mat3::identity()).norm() < 1e-12);
            assert!((rc.determinant() - 1.0).abs() < 1e-12);
            assert!((rc.column(2) - b3).norm() < 1e-12);
            let xi = xi_of(&rc, &ChartLimits::default()).unwrap();
            assert!((crate::control::wrap_pi(xi.z - yaw)).abs() < 1e-12);
        }
    }

    #[test]
    fn hover_needs_mg_and_no_torque() {
        let mut c = Rgtc::new(RgtcConfig::default(), Airframe::default());
        let s = VehicleState::at_rest(Vec3::new(0.0, 0.0, 1.0));
        let out = c
            .update(&s, &FlatOutput::hold(s.pos_m, 0.0), 0.002)
            .unwrap();
        assert!((out.wrench.thrust_n - 1.4 * GRAVITY_MPS2).abs() < 1e-12);
        assert!(out.wrench.torque_nm.norm() < 1e-12);
    }

    #[test]
    fn zero_bounds_give_the_plain_geometric_controller() {
        let e = Vec3::new(0.1, -0.2, 0.3);
        assert_eq!(robust_term(&e, 0.0, 0.04), Vec3::zeros());
        // Large errors: the robust term approaches δ in the error's direction.
        let big = Vec3::new(100.0, 0.0, 0.0);
        assert!((robust_term(&big, 0.3, 0.04).x - 0.3).abs() < 1e-3);
    }

    #[test]
    fn error_directions() {
        let mut c = Rgtc::new(RgtcConfig::default(), Airframe::default());
        let s = VehicleState::at_rest(Vec3::new(0.0, 0.0, 1.0));
        let out = c
            .update(&s, &FlatOutput::hold(Vec3::new(1.0, 0.0, 1.0), 0.0), 0.002)
            .unwrap();
        assert!(out.xi_desired.x > 0.0 && out.wrench.torque_nm.y > 0.0);
        let out = c
            .update(&s, &FlatOutput::hold(s.pos_m, 0.5), 0.002)
            .unwrap();
        assert!(out.wrench.torque_nm.z > 0.0);
    }
}
