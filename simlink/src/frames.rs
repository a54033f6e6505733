//! The one place where the paper's frames meet MAVLink's.
//!
//! Paper world frame: x = North, y = West, z = Up (z-up as in the paper, with the
//! horizontal axes pinned to compass directions so geodetic output means something).
//! Paper body frame: x forward, y left, z up along the thrust.
//! MAVLink uses NED for the world and FRD for the body, so with
//! `T = diag(1, −1, −1)`:
//!
//! * `v_ned = T v_world`, `v_frd = T v_body` (T is its own inverse),
//! * `R_ned_frd = T R_world_body T`.
//!
//! Every conversion between the two conventions in the workspace goes through
//! this module, so a sign error can only live here (and the tests pin the signs).

use crate::{Mat3, Vec3};
use nalgebra::{Quaternion, Rotation3, UnitQuaternion};

/// `T = diag(1, −1, −1)` applied to a vector: flips y and z.
#[inline]
fn flip(v: &Vec3) -> Vec3 {
    Vec3::new(v.x, -v.y, -v.z)
}

/// World (x N, y W, z Up) → NED.
#[inline]
pub fn ned_from_world(v: &Vec3) -> Vec3 {
    flip(v)
}

/// NED → world (x N, y W, z Up).
#[inline]
pub fn world_from_ned(v: &Vec3) -> Vec3 {
    flip(v)
}

/// NED → world for the three components of a MAVLink field (a set-point, a
/// mission item's x, y, z), NaN-preserving: NaN is MAVLink's "not given".
#[inline]
pub fn world_from_ned3(v: [f64; 3]) -> [f64; 3] {
    [v[0], -v[1], -v[2]]
}

/// ENU (x East, y North, z Up; MAV_FRAME_LOCAL_ENU) → world (x N, y W, z Up),
/// NaN-preserving.
#[inline]
pub fn world_from_enu3(v: [f64; 3]) -> [f64; 3] {
    [v[1], -v[0], v[2]]
}

/// World → ENU, the inverse of [`world_from_enu3`].
#[inline]
pub fn enu3_from_world(v: [f64; 3]) -> [f64; 3] {
    [-v[1], v[0], v[2]]
}

/// Paper body (x fwd, y left, z up) → FRD.
#[inline]
pub fn frd_from_body(v: &Vec3) -> Vec3 {
    flip(v)
}

/// FRD → paper body (x fwd, y left, z up).
#[inline]
pub fn body_from_frd(v: &Vec3) -> Vec3 {
    flip(v)
}

/// `T R T` with `T = diag(1, −1, −1)`: negates the entries whose row and column
/// parities differ (rows/cols 1, 2 are flipped, row/col 0 is not).
#[inline]
fn conj_t(r: &Mat3) -> Mat3 {
    let mut m = *r;
    for i in 0..3 {
        for j in 0..3 {
            if (i == 0) != (j == 0) {
                m[(i, j)] = -m[(i, j)];
            }
        }
    }
    m
}

/// Body→world rotation (paper frames) → FRD→NED rotation (MAVLink frames).
#[inline]
pub fn rot_ned_frd(r_world_body: &Mat3) -> Mat3 {
    conj_t(r_world_body)
}

/// FRD→NED rotation (MAVLink frames) → body→world rotation (paper frames).
#[inline]
pub fn rot_world_body(r_ned_frd: &Mat3) -> Mat3 {
    conj_t(r_ned_frd)
}

/// Unit quaternion `[w, x, y, z]` (Hamilton, as MAVLink's `q` fields) of a rotation
/// matrix, with `w ≥ 0` so that the representation is unique (q and −q are the
/// same rotation; picking one makes logs and tests comparable).
///
/// Uses nalgebra's Shepperd-style conversion, accurate for any angle incl. π.
pub fn quat_wxyz(r: &Mat3) -> [f32; 4] {
    let q = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(*r));
    let q = q.quaternion();
    let s = if q.w < 0.0 { -1.0 } else { 1.0 };
    [
        (s * q.w) as f32,
        (s * q.i) as f32,
        (s * q.j) as f32,
        (s * q.k) as f32,
    ]
}

/// Rotation matrix of a quaternion `[w, x, y, z]` as it arrives off the wire.
///
/// Returns None when a component is non-finite or the norm is outside
/// [0.5, 1.5] (a zeroed or garbage field, not f32 rounding); otherwise the
/// quaternion is normalised first, so f32 rounding never leaks non-orthogonality
/// into the controller.
pub fn rot_from_quat_wxyz(q: &[f32; 4]) -> Option<Mat3> {
    if q.iter().any(|c| !c.is_finite()) {
        return None;
    }
    let q = Quaternion::new(
        f64::from(q[0]),
        f64::from(q[1]),
        f64::from(q[2]),
        f64::from(q[3]),
    );
    let n = q.norm();
    if !(0.5..=1.5).contains(&n) {
        return None;
    }
    Some(
        UnitQuaternion::from_quaternion(q)
            .to_rotation_matrix()
            .into_inner(),
    )
}

/// Wraps an angle to (−π, π] (the one definition, in `qball`).
pub use qball::wrap_pi;

/// NED yaw of a vehicle whose paper heading is ψ (ξ3 = atan2(−r12, r22), the
/// counter-clockwise yaw about z-up): yaw about z-down is −ψ, wrapped to (−π, π].
#[inline]
pub fn yaw_ned_from_heading(psi: f64) -> f64 {
    wrap_pi(-psi)
}

/// The inverse of [`yaw_ned_from_heading`]: paper heading ψ from NED yaw, wrapped
/// to (−π, π].
#[inline]
pub fn heading_from_yaw_ned(yaw_ned: f64) -> f64 {
    wrap_pi(-yaw_ned)
}

pub use qball::geo::GeoOrigin;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn component_conversions_round_trip_and_keep_nan() {
        let v = [1.5, -2.25, 3.0];
        assert_eq!(world_from_ned3(world_from_ned3(v)), v);
        assert_eq!(enu3_from_world(world_from_enu3(v)), v);
        assert_eq!(world_from_enu3(enu3_from_world(v)), v);
        let w = world_from_ned3(v);
        let as_vec = world_from_ned(&Vec3::from(v));
        assert_eq!(
            w,
            [as_vec.x, as_vec.y, as_vec.z],
            "same flip as the vector form"
        );
        // East 1 m, north 2 m, up 3 m is world (2, -1, 3): y points west.
        assert_eq!(world_from_enu3([1.0, 2.0, 3.0]), [2.0, -1.0, 3.0]);
        let n = world_from_ned3([f64::NAN, 1.0, f64::NAN]);
        assert!(n[0].is_nan() && n[2].is_nan() && n[1] == -1.0);
    }
    use approx::assert_relative_eq;
    use proptest::prelude::*;
    use qball::so3;
    use std::f64::consts::PI;

    fn arb_vec(scale: f64) -> impl Strategy<Value = Vec3> {
        (-scale..scale, -scale..scale, -scale..scale).prop_map(|(x, y, z)| Vec3::new(x, y, z))
    }

    /// Random rotations: exp of an axis-angle vector with |w| up to ~π√3
    /// (covers every rotation, incl. near-π ones where naive quaternion
    /// conversions break).
    fn arb_rot() -> impl Strategy<Value = Mat3> {
        arb_vec(PI).prop_map(|w| so3::exp(&w))
    }

    proptest! {
        #[test]
        fn vectors_round_trip_exactly(v in arb_vec(1e3)) {
            // A sign flip is exact in floating point: bound 0.
            prop_assert_eq!(world_from_ned(&ned_from_world(&v)), v);
            prop_assert_eq!(body_from_frd(&frd_from_body(&v)), v);
        }

        #[test]
        fn rotations_round_trip_and_stay_rotations(r in arb_rot(), v in arb_vec(10.0)) {
            prop_assert_eq!(rot_world_body(&rot_ned_frd(&r)), r);
            let rn = rot_ned_frd(&r);
            // Still in SO(3): orthogonal and det +1 (to f64 rounding of exp, 1e-12).
            prop_assert!((rn.transpose() * rn - Mat3::identity()).abs().max() < 1e-12);
            prop_assert!((rn.determinant() - 1.0).abs() < 1e-12);
            // The defining property: rotating in NED/FRD equals rotating in world/body.
            let lhs = rn * frd_from_body(&v);
            let rhs = ned_from_world(&(r * v));
            prop_assert!((lhs - rhs).norm() < 1e-12);
        }

        #[test]
        fn quaternions_round_trip(r in arb_rot()) {
            let q = quat_wxyz(&r);
            prop_assert!(q[0] >= 0.0);
            let back = rot_from_quat_wxyz(&q).unwrap();
            // f32 quaternion: relative precision 6e-8 per component, entries of R
            // are quadratic in q, so a few 1e-7 at most; 1e-6 leaves margin.
            prop_assert!((back - r).abs().max() < 1e-6);
            // q and −q are the same rotation.
            let neg = [-q[0], -q[1], -q[2], -q[3]];
            let back_neg = rot_from_quat_wxyz(&neg).unwrap();
            prop_assert!((back_neg - back).abs().max() < 1e-12);
        }

        #[test]
        fn geodetic_round_trip_within_1km(p in arb_vec(1000.0)) {
            let o = GeoOrigin::default();
            let (lat, lon, alt) = o.to_geodetic(&p);
            let back = o.from_geodetic(lat, lon, alt);
            // Requirement < 1 mm; the map is linear so it is ~1e-9 m in f64.
            prop_assert!((back - p).norm() < 1e-6);
        }
    }

    #[test]
    fn quaternion_rejects_garbage() {
        assert!(rot_from_quat_wxyz(&[0.0; 4]).is_none());
        assert!(rot_from_quat_wxyz(&[f32::NAN, 0.0, 0.0, 0.0]).is_none());
        assert!(rot_from_quat_wxyz(&[2.0, 0.0, 0.0, 0.0]).is_none());
        // Norm 1.2 is accepted and normalised: result is exactly a rotation.
        let r = rot_from_quat_wxyz(&[1.2, 0.0, 0.0, 0.0]).unwrap();
        assert_relative_eq!(r, Mat3::identity(), epsilon = 1e-15);
    }

    #[test]
    fn hover_accel_is_minus_g_in_frd() {
        // At rest the accelerometer reads the specific force +g along paper body z
        // (up); PX4 expects z ≈ −9.81 in FRD from HIL_SENSOR at rest.
        let f_body = Vec3::new(0.0, 0.0, qball::GRAVITY_MPS2);
        let f_frd = frd_from_body(&f_body);
        assert_eq!(f_frd, Vec3::new(0.0, 0.0, -9.81));
    }

    #[test]
    fn positive_paper_yaw_rate_is_negative_frd_z_gyro() {
        let w_body = Vec3::new(0.0, 0.0, 0.5); // CCW seen from above, rad/s
        assert_eq!(frd_from_body(&w_body).z, -0.5);
    }

    #[test]
    fn up_is_negative_ned_down() {
        assert_eq!(ned_from_world(&Vec3::new(0.0, 0.0, 1.0)).z, -1.0);
        // and world y (West) is −East.
        assert_eq!(ned_from_world(&Vec3::new(0.0, 2.0, 0.0)).y, -2.0);
    }

    #[test]
    fn heading_maps_to_ned_yaw() {
        for psi in [-3.0, -1.0, -0.2, 0.0, 0.3, 1.2, 3.1] {
            let r = so3::exp(&Vec3::new(0.0, 0.0, psi));
            // Paper heading ξ3 = atan2(−r12, r22) equals ψ for a pure yaw.
            let xi3 = (-r[(0, 1)]).atan2(r[(1, 1)]);
            assert_relative_eq!(xi3, psi, epsilon = 1e-12);
            // NED yaw (ZYX Euler about z-down) of R_ned_frd: atan2(r10, r00).
            let rn = rot_ned_frd(&r);
            let yaw_ned = rn[(1, 0)].atan2(rn[(0, 0)]);
            assert_relative_eq!(yaw_ned, yaw_ned_from_heading(psi), epsilon = 1e-12);
            assert_relative_eq!(heading_from_yaw_ned(yaw_ned), psi, epsilon = 1e-12);
        }
        // Wrapping: the range is (−π, π].
        assert_eq!(yaw_ned_from_heading(-PI), PI);
        assert_eq!(yaw_ned_from_heading(PI), PI);
        assert_relative_eq!(
            yaw_ned_from_heading(3.0 * PI / 2.0),
            PI / 2.0,
            epsilon = 1e-12
        );
    }

    #[test]
    fn geodetic_directions_and_scale() {
        let o = GeoOrigin::default();
        // 1 km North is 1000 / 6.3e6 rad ≈ 0.009 deg of latitude; world +y is West.
        let (lat, lon, alt) = o.to_geodetic(&Vec3::new(1000.0, 1000.0, 10.0));
        assert!((lat - o.lat_deg - 0.00902).abs() < 5e-5, "lat {lat}");
        assert!(lon < o.lon_deg, "West must decrease longitude: {lon}");
        assert_eq!(alt, 210.0);
    }
}
