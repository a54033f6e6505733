//! The orientation chart of section III: ξ = (r13/r33, r23/r33, atan2(-r12, r22)),
//! its rates, and ξ̈ = A(R) τ + σ(R, ω) (32a)-(32c), derived here from Ṙ = R Ω̂
//! and (5d) instead of transcribed from Appendix A (whose OCR is garbled).
//!
//! Derivation: with b = R e3 and a = R e2 (third and second columns of R),
//!   ḃ = R (ω × e3),  b̈ = R (ω × (ω × e3) + ω̇ × e3),  and likewise for a,
//!   ω̇ = J⁻¹ (Jω × ω) + J⁻¹ τ  (5d),
//! so b̈ and ä are affine in τ. Then
//!   ξ1 = bx/bz:  ξ̈1 = (b̈x bz − bx b̈z)/bz² − 2 ḃz ξ̇1 / bz   (ξ2 the same with by)
//!   ξ3 = atan2(−ax, ay):  ξ̇3 = (ax ȧy − ay ȧx)/n,  ξ̈3 = (ax äy − ay äx)/n − ξ̇3 ṅ/n,
//!   with n = ax² + ay², ṅ = 2(ax ȧx + ay ȧy).
//! Row 1 and 2 of A have no τz term and row 3 no τy term, as in (10).
//!
//! The chart is valid on r33 > 0 and r12² + r22² > 0; outside a margin of both it
//! returns an error instead of a huge or NaN value.

use qball::{Mat3, Vec3};

/// ξ, ξ̇ and the affine map ξ̈ = A τ + σ at one state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ChartPoint {
    /// ξ = (ξ1, ξ2, ξ3): tilt ratios (dimensionless) and heading (rad).
    pub xi: Vec3,
    /// ξ̇ = (ξ4, ξ5, ξ6), 1/s and rad/s.
    pub xi_dot: Vec3,
    /// A(R) of (10): ξ̈ per unit body torque, 1/(kg·m²).
    pub a: Mat3,
    /// σ(R, ω): ξ̈ with zero torque, 1/s² and rad/s².
    pub sigma: Vec3,
}

/// Why a state is outside the chart.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum ChartError {
    #[error("tilt outside the chart: r33 = {r33:.3} is below the limit {min:.3}")]
    Tilt { r33: f64, min: f64 },
    #[error("heading undefined: r12² + r22² = {n:.3e} is below the limit {min:.3e}")]
    Heading { n: f64, min: f64 },
    #[error("attitude or rate is not finite")]
    NotFinite,
}

/// Limits of the chart: below these the controller reports an error.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ChartLimits {
    /// Smallest r33 = cos(tilt) accepted.
    pub r33_min: f64,
    /// Smallest r12² + r22² accepted.
    pub heading_norm_min: f64,
}

impl Default for ChartLimits {
    /// r33 ≥ cos 80°: the controller's own tilt limit (default 35°) keeps it far
    /// from this; r12² + r22² ≥ 0.03 (body y axis at most ~80° from horizontal).
    fn default() -> Self {
        Self {
            r33_min: 80f64.to_radians().cos(),
            heading_norm_min: 0.03,
        }
    }
}

/// ξ alone (no rates), for references and logs. Errors as [`chart`].
pub fn xi_of(rot: &Mat3, limits: &ChartLimits) -> Result<Vec3, ChartError> {
    let r33 = rot[(2, 2)];
    let n = rot[(0, 1)].powi(2) + rot[(1, 1)].powi(2);
    check(r33, n, limits)?;
    Ok(Vec3::new(
        rot[(0, 2)] / r33,
        rot[(1, 2)] / r33,
        (-rot[(0, 1)]).atan2(rot[(1, 1)]),
    ))
}

fn check(r33: f64, n: f64, limits: &ChartLimits) -> Result<(), ChartError> {
    if !(r33.is_finite() && n.is_finite()) {
        return Err(ChartError::NotFinite);
    }
    if r33 < limits.r33_min {
        return Err(ChartError::Tilt {
            r33,
            min: limits.r33_min,
        });
    }
    if n < limits.heading_norm_min {
        return Err(ChartError::Heading {
            n,
            min: limits.heading_norm_min,
        });
    }
    Ok(())
}

/// ξ, ξ̇, A(R) and σ(R, ω) for attitude `rot`, body rate `omega` and the
/// (diagonal) inertia `inertia` = (J_p, J_r, J_y) the controller assumes.
pub fn chart(
    rot: &Mat3,
    omega: &Vec3,
    inertia: &Vec3,
    limits: &ChartLimits,
) -> Result<ChartPoint, ChartError> {
    if !omega.iter().all(|w| w.is_finite()) {
        return Err(ChartError::NotFinite);
    }
    let xi = xi_of(rot, limits)?;
    let j_inv = Vec3::new(1.0 / inertia.x, 1.0 / inertia.y, 1.0 / inertia.z);
    // Angular acceleration with zero torque: J⁻¹ (Jω × ω).
    let drift = (inertia.component_mul(omega))
        .cross(omega)
        .component_mul(&j_inv);

    // Thrust axis b = R e3.
    let b = rot.column(2).into_owned();
    let e3 = Vec3::z();
    let b_dot = rot * omega.cross(&e3);
    let b_dd0 = rot * (omega.cross(&omega.cross(&e3)) + drift.cross(&e3));
    // ω̇ × e3 = (ω̇y, −ω̇x, 0), so ∂b̈/∂τ = R · [[0, 1/J2, 0], [−1/J1, 0, 0], [0, 0, 0]].
    let gb = rot
        * Mat3::new(
            0.0, j_inv.y, 0.0, //
            -j_inv.x, 0.0, 0.0, //
            0.0, 0.0, 0.0,
        );

    // Body y axis a = R e2.
    let a = rot.column(1).into_owned();
    let e2 = Vec3::y();
    let a_dot = rot * omega.cross(&e2);
    let a_dd0 = rot * (omega.cross(&omega.cross(&e2)) + drift.cross(&e2));
    // ω̇ × e2 = (−ω̇z, 0, ω̇x), so ∂ä/∂τ = R · [[0, 0, −1/J3], [0, 0, 0], [1/J1, 0, 0]].
    let ga = rot
        * Mat3::new(
            0.0, 0.0, -j_inv.z, //
            0.0, 0.0, 0.0, //
            j_inv.x, 0.0, 0.0,
        );

    let bz = b.z;
    let bz2 = bz * bz;
    let mut xi_dot = Vec3::zeros();
    let mut sigma = Vec3::zeros();
    let mut a_mat = Mat3::zeros();
    for (row, comp) in [(0usize, 0usize), (1, 1)] {
        let rate = (b_dot[comp] * bz - b[comp] * b_dot.z) / bz2;
        xi_dot[row] = rate;
        sigma[row] = (b_dd0[comp] * bz - b[comp] * b_dd0.z) / bz2 - 2.0 * b_dot.z * rate / bz;
        let grad = (gb.row(comp) * bz - gb.row(2) * b[comp]) / bz2;
        a_mat.set_row(row, &grad);
    }
    let n = a.x * a.x + a.y * a.y;
    let n_dot = 2.0 * (a.x * a_dot.x + a.y * a_dot.y);
    let yaw_rate = (a.x * a_dot.y - a.y * a_dot.x) / n;
    xi_dot.z = yaw_rate;
    sigma.z = (a.x * a_dd0.y - a.y * a_dd0.x) / n - yaw_rate * n_dot / n;
    a_mat.set_row(2, &((ga.row(1) * a.x - ga.row(0) * a.y) / n));

    Ok(ChartPoint {
        xi,
        xi_dot,
        a: a_mat,
        sigma,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use qball::so3;

    /// One RK4 step of Ṙ = RΩ̂, Jω̇ = Jω×ω + τ (test-only reference integrator).
    fn rk4(rot: &Mat3, w: &Vec3, tau: &Vec3, j: &Vec3, dt: f64) -> (Mat3, Vec3) {
        let f = |r: &Mat3, w: &Vec3| {
            let wd = (j.component_mul(w).cross(w) + tau).component_div(j);
            (r * so3::hat(w), wd)
        };
        let (k1r, k1w) = f(rot, w);
        let (k2r, k2w) = f(&(rot + k1r * (dt / 2.0)), &(w + k1w * (dt / 2.0)));
        let (k3r, k3w) = f(&(rot + k2r * (dt / 2.0)), &(w + k2w * (dt / 2.0)));
        let (k4r, k4w) = f(&(rot + k3r * dt), &(w + k3w * dt));
        (
            rot + (k1r + k2r * 2.0 + k3r * 2.0 + k4r) * (dt / 6.0),
            w + (k1w + k2w * 2.0 + k3w * 2.0 + k4w) * (dt / 6.0),
        )
    }

    #[test]
    fn derivatives_match_finite_differences_along_a_tumbling_trajectory() {
        let j = Vec3::new(0.03, 0.035, 0.05);
        let limits = ChartLimits::default();
        let mut rot = so3::exp(&Vec3::new(0.3, -0.2, 2.5));
        let mut w = Vec3::new(1.1, -0.7, 0.9);
        let dt = 1e-5;
        let mut checked = 0;
        for step in 0..100_000 {
            let t = step as f64 * dt;
            let tau = Vec3::new(0.02 * (3.0 * t).sin(), -0.015 * (2.0 * t).cos(), 0.01);
            if step % 5000 == 2500 {
                let Ok(p) = chart(&rot, &w, &j, &limits) else {
                    continue;
                };
                // Central differences over ±h with the torque held (it varies slowly).
                let h = 1e-4;
                let mut rp = (rot, w);
                let mut rm = (rot, w);
                let n = 10;
                for _ in 0..n {
                    rp = rk4(&rp.0, &rp.1, &tau, &j, h / n as f64);
                    rm = rk4(&rm.0, &rm.1, &tau, &j, -h / n as f64);
                }
                let xp = xi_of(&rp.0, &limits).unwrap();
                let xm = xi_of(&rm.0, &limits).unwrap();
                let x0 = p.xi;
                let fd_rate = (xp - xm) / (2.0 * h);
                let fd_acc = (xp - x0 * 2.0 + xm) / (h * h);
                let model_acc = p.a * tau + p.sigma;
                // Truncation O(h²·|ξ⁗|) ~ 1e-8·100 and round-off O(eps/h²) ~ 2e-8 for ξ̈.
                for k in 0..3 {
                    assert!(
                        (fd_rate[k] - p.xi_dot[k]).abs() < 1e-6,
                        "rate {k}: {fd_rate} vs {}",
                        p.xi_dot
                    );
                    assert!(
                        (fd_acc[k] - model_acc[k]).abs() < 1e-3 * (1.0 + model_acc[k].abs()),
                        "acc {k}: {fd_acc} vs {model_acc}"
                    );
                }
                checked += 1;
            }
            let (r2, w2) = rk4(&rot, &w, &tau, &j, dt);
            rot = so3::orthonormalize(&r2);
            w = w2;
        }
        assert!(checked >= 10, "only {checked} points inside the chart");
    }

    #[test]
    fn hover_is_the_identity_chart() {
        let p = chart(
            &Mat3::identity(),
            &Vec3::zeros(),
            &Vec3::new(0.03, 0.03, 0.03),
            &ChartLimits::default(),
        )
        .unwrap();
        assert_eq!(p.xi, Vec3::zeros());
        assert_eq!(p.sigma, Vec3::zeros());
        // At hover ξ̈1 = τy/Jr... the tilt ratio r13/r33 grows with a pitch torque.
        let expect = Mat3::new(
            0.0,
            1.0 / 0.03,
            0.0,
            -1.0 / 0.03,
            0.0,
            0.0,
            0.0,
            0.0,
            1.0 / 0.03,
        );
        assert!((p.a - expect).norm() < 1e-12);
    }

    #[test]
    fn structure_of_a_matches_equation_10() {
        let rot = so3::exp(&Vec3::new(0.2, -0.3, 0.8));
        let p = chart(
            &rot,
            &Vec3::new(0.3, 0.1, -0.2),
            &Vec3::new(0.03, 0.03, 0.04),
            &ChartLimits::default(),
        )
        .unwrap();
        assert!(
            p.a[(0, 2)].abs() < 1e-15 && p.a[(1, 2)].abs() < 1e-15 && p.a[(2, 1)].abs() < 1e-15
        );
        assert!(p.a.determinant().abs() > 1.0);
    }

    #[test]
    fn outside_the_chart_is_an_error_not_a_nan() {
        let upside = so3::exp(&Vec3::new(3.0, 0.0, 0.0));
        let r = chart(
            &upside,
            &Vec3::zeros(),
            &Vec3::new(0.03, 0.03, 0.03),
            &ChartLimits::default(),
        );
        assert!(matches!(r, Err(ChartError::Tilt { .. })));
        let nan = Mat3::from_element(f64::NAN);
        assert!(matches!(
            xi_of(&nan, &ChartLimits::default()),
            Err(ChartError::NotFinite)
        ));
        // Body y axis vertical: heading undefined.
        let y_up = so3::exp(&Vec3::new(-std::f64::consts::FRAC_PI_2 * 0.999, 0.0, 0.0));
        let limits = ChartLimits {
            r33_min: -1.0,
            heading_norm_min: 0.03,
        };
        assert!(matches!(
            xi_of(&y_up, &limits),
            Err(ChartError::Heading { .. })
        ));
    }
}
