//! Rotation helpers on SO(3): hat/vee, re-orthonormalisation, exponential map.

use crate::{Mat3, Vec3};

/// The hat map ℝ³ → so(3): `hat(a) * b == a × b`.
pub fn hat(a: &Vec3) -> Mat3 {
    Mat3::new(0.0, -a.z, a.y, a.z, 0.0, -a.x, -a.y, a.x, 0.0)
}

/// The vee map so(3) → ℝ³, the inverse of [`hat`] on skew-symmetric matrices.
pub fn vee(m: &Mat3) -> Vec3 {
    Vec3::new(m[(2, 1)], m[(0, 2)], m[(1, 0)])
}

/// Exponential map: the rotation by |w| rad about w/|w| (Rodrigues' formula).
///
/// Below 1e-3 rad (one gyro step) the coefficients come from their Taylor series,
/// exact to ~1e-22, which avoids a sin/cos in the estimator's hot loop.
pub fn exp(w: &Vec3) -> Mat3 {
    let t2 = w.norm_squared();
    let (a, b) = if t2 < 1e-6 {
        // sin θ/θ and (1 − cos θ)/θ².
        (
            1.0 - t2 / 6.0 + t2 * t2 / 120.0,
            0.5 - t2 / 24.0 + t2 * t2 / 720.0,
        )
    } else {
        let t = t2.sqrt();
        let (s, c) = t.sin_cos();
        (s / t, (1.0 - c) / t2)
    };
    let k = hat(w);
    Mat3::identity() + k * a + k * k * b
}

/// Nearest rotation by Gram-Schmidt on the columns (x first, then y, z = x × y).
///
/// Why Gram-Schmidt and not the polar decomposition: it is what the lab's motion
/// capture does (section V), it is cheap, and for the O(1e-12) drift of one
/// integration step the two agree to second order.
pub fn orthonormalize(r: &Mat3) -> Mat3 {
    let x = r.column(0).into_owned();
    let x = x / x.norm();
    let y = r.column(1).into_owned();
    let y = y - x * x.dot(&y);
    let y = y / y.norm();
    let z = x.cross(&y);
    Mat3::from_columns(&[x, y, z])
}

/// Orthogonality defect |x·x − 1| + |y·y − 1| + |x·y| of the first two columns:
/// cheap (no square root), so a hot loop can re-orthonormalise only when needed.
#[inline]
pub fn orthogonality_defect(r: &Mat3) -> f64 {
    let x = r.column(0);
    let y = r.column(1);
    (x.dot(&x) - 1.0).abs() + (y.dot(&y) - 1.0).abs() + x.dot(&y).abs()
}

/// Rotation from three body-fixed marker vectors as in section V (Fig. 9):
/// v1 back→front, v2 back→left, v3 back→top, all in the world frame.
/// Returns None when the markers are degenerate (collinear or zero).
pub fn from_markers(v1: &Vec3, v2: &Vec3) -> Option<Mat3> {
    let n1 = v1.norm();
    if n1.is_nan() || n1 <= 1e-9 {
        return None;
    }
    let x = v1 / n1;
    let y = v2 - x * x.dot(v2);
    let ny = y.norm();
    if ny.is_nan() || ny <= 1e-9 {
        return None;
    }
    let y = y / ny;
    Some(Mat3::from_columns(&[x, y, x.cross(&y)]))
}

/// Geodesic angle between two rotations, rad.
pub fn angle_between(a: &Mat3, b: &Mat3) -> f64 {
    let c = ((a.transpose() * b).trace() - 1.0) / 2.0;
    c.clamp(-1.0, 1.0).acos()
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn hat_vee_cross() {
        let a = Vec3::new(0.3, -1.2, 2.0);
        let b = Vec3::new(-0.7, 0.4, 0.1);
        assert_relative_eq!(hat(&a) * b, a.cross(&b), epsilon = 1e-15);
        assert_relative_eq!(vee(&hat(&a)), a, epsilon = 1e-15);
    }

    #[test]
    fn orthonormalize_repairs_drift() {
        let r = exp(&Vec3::new(0.4, -0.3, 1.1));
        let drifted = r + Mat3::from_element(1e-6);
        let fixed = orthonormalize(&drifted);
        assert_relative_eq!(fixed.transpose() * fixed, Mat3::identity(), epsilon = 1e-12);
        assert_relative_eq!(fixed.determinant(), 1.0, epsilon = 1e-12);
        assert!(angle_between(&fixed, &r) < 1e-5);
    }

    #[test]
    fn exp_matches_nalgebra_on_both_branches() {
        for w in [
            Vec3::new(1e-5, -2e-5, 3e-6),
            Vec3::new(4e-4, 5e-4, -3e-4),
            Vec3::new(0.3, -1.2, 2.0),
        ] {
            let want = nalgebra::Rotation3::new(w).into_inner();
            assert_relative_eq!(exp(&w), want, epsilon = 1e-15);
        }
        assert_eq!(exp(&Vec3::zeros()), Mat3::identity());
    }

    #[test]
    fn defect_measures_drift() {
        let r = exp(&Vec3::new(0.4, -0.3, 1.1));
        assert!(orthogonality_defect(&r) < 1e-15);
        assert!(orthogonality_defect(&(r * 1.001)) > 1e-3);
    }

    #[test]
    fn markers_give_the_rotation() {
        let r = exp(&Vec3::new(0.1, 0.2, -0.5));
        let v1 = r * Vec3::new(0.4, 0.0, 0.0);
        let v2 = r * Vec3::new(0.2, 0.2, 0.0);
        let got = from_markers(&v1, &v2).unwrap();
        assert_relative_eq!(got, r, epsilon = 1e-12);
        assert!(from_markers(&v1, &(v1 * 2.0)).is_none());
    }
}

/// Wraps an angle to (−π, π]: the one definition every crate uses (headings,
/// yaw errors, transfers, NED yaw).
#[inline]
pub fn wrap_pi(a: f64) -> f64 {
    let w = a.rem_euclid(std::f64::consts::TAU);
    if w > std::f64::consts::PI {
        w - std::f64::consts::TAU
    } else {
        w
    }
}

#[cfg(test)]
mod wrap_tests {
    use super::wrap_pi;
    use std::f64::consts::PI;

    #[test]
    fn wrap_pi_is_half_open_at_minus_pi() {
        assert_eq!(wrap_pi(PI), PI);
        assert_eq!(wrap_pi(-PI), PI);
        assert!((wrap_pi(3.0 * PI / 2.0) + PI / 2.0).abs() < 1e-12);
        assert!((wrap_pi(-7.0) - (-7.0 + 2.0 * PI)).abs() < 1e-12);
        assert_eq!(wrap_pi(0.25), 0.25);
        for k in -50..50 {
            let a = f64::from(k) * 0.37;
            let w = wrap_pi(a);
            assert!(w > -PI && w <= PI, "{a} -> {w}");
            assert!(
                ((a - w) / (2.0 * PI)).fract().abs() < 1e-9
                    || ((a - w) / (2.0 * PI)).fract().abs() > 1.0 - 1e-9
            );
        }
    }
}
