//! The "actual" Qball of section IV, (28)-(29), as corrected.
//!
//! (28a) J ω̇ + ω × Jω = Σ f_i [K_τ σ(i) I + p̂_i] R_i e3
//! (28b) m p̈ = -m g e3 + R Σ f_i R_i e3
//!
//! The printed (28b) is `Σ (-m g I + f_i R_i) e3`: it counts gravity four times and
//! forgets that R_i e3 is in the body frame (it must be rotated by R). We use the
//! physically consistent form above. σ(i) and the rotor positions are the corrected
//! ones of `qball::mixer` (σ = (+1, -1, +1, -1)), not the printed σ = (1, 1, -1, -1)
//! which makes (6) singular; the plant and the mixer must agree or the autopilot's
//! attitude loop is unstable.

use qball::mixer::{ROTOR_DIRECTION, SPIN};
use qball::{Airframe, Vec3};
use serde::{Deserialize, Serialize};

use crate::checks::{check_finite3, check_positive, ConfigError};

/// Thrust axes R_i e3 of (29), body frame, as printed (normalised at use: the
/// printed vectors have norms 1.0000, 0.9986, 0.9986, 1.0000).
pub const PAPER_ROTOR_AXES: [[f64; 3]; 4] = [
    [0.03, 0.03, 0.9991],
    [0.06, 0.03, 0.9977],
    [0.03, 0.06, 0.9977],
    [0.09, 0.09, 0.9919],
];

/// What differs between the real vehicle and the nominal model (5)-(6).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ActualModel {
    /// Use the tilted rotor axes `rotor_axes` (true) or all along body e3 (false).
    /// Source: (28)-(29); default true.
    pub rotor_tilt: bool,
    /// Thrust direction R_i e3 of each rotor in the body frame, unitless (normalised
    /// before use; z must be > 0). Source: (29).
    pub rotor_axes: [[f64; 3]; 4],
    /// Position of the true CoM relative to the frame centre, body frame, m; rotor
    /// i sits at p_i = L·ROTOR_DIRECTION[i] − com_offset_m. Choice: (−0.036, −0.027,
    /// −0.02) m, the CoM behind, right of and below the frame centre. The paper states an
    /// offset exists (Fig. 2) but gives no value; these make RGTC's set-point offsets
    /// match Table 4 in sign and size (docs/reproduction.md). LARS rejects it by design.
    pub com_offset_m: [f64; 3],
    /// True mass, kg. Choice: 1.45 kg (+3.6 % on the nominal 1.4 of (26b)); the paper
    /// says the mass is uncertain without a value; this gives RGTC's Table 4 height offset.
    pub true_mass_kg: f64,
    /// True principal inertia diag(J), kg·m². Choice: (0.033, 0.033, 0.04), +10 %
    /// roll/pitch and +33 % yaw on the nominal 0.03 of (26a).
    pub true_inertia_kgm2: [f64; 3],
    /// Include the rotor reaction torque K_τ σ(i) f_i R_i e3 of (28a) / (6).
    /// Source: (6), (28a); default true. Off removes yaw authority entirely.
    pub yaw_torque: bool,
}

impl Default for ActualModel {
    fn default() -> Self {
        Self {
            rotor_tilt: true,
            rotor_axes: PAPER_ROTOR_AXES,
            com_offset_m: [-0.036, -0.027, -0.02],
            true_mass_kg: 1.45,
            true_inertia_kgm2: [0.033, 0.033, 0.04],
            yaw_torque: true,
        }
    }
}

impl ActualModel {
    /// The nominal vehicle: (28) reduces exactly to (5)-(6).
    pub fn ideal(vehicle: &Airframe) -> Self {
        Self {
            rotor_tilt: false,
            rotor_axes: PAPER_ROTOR_AXES,
            com_offset_m: [0.0; 3],
            true_mass_kg: vehicle.mass_kg,
            true_inertia_kgm2: vehicle.inertia_kgm2,
            yaw_torque: true,
        }
    }

    /// Checks every key under `prefix`.
    pub fn validate(&self, prefix: &str) -> Result<(), ConfigError> {
        for (i, a) in self.rotor_axes.iter().enumerate() {
            let key = format!("{prefix}.rotor_axes[{i}]");
            check_finite3(&key, a)?;
            let v = Vec3::from(*a);
            if !(v.norm() > 1e-6 && v.z > 0.0) {
                return Err(ConfigError::invalid(
                    key,
                    format!("must be non-zero with z > 0 (got {a:?})"),
                ));
            }
        }
        check_finite3(&format!("{prefix}.com_offset_m"), &self.com_offset_m)?;
        check_positive(&format!("{prefix}.true_mass_kg"), self.true_mass_kg)?;
        for (i, j) in self.true_inertia_kgm2.iter().enumerate() {
            check_positive(&format!("{prefix}.true_inertia_kgm2[{i}]"), *j)?;
        }
        Ok(())
    }
}

/// Total body-frame force and torque of the four rotors.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BodyWrench {
    /// Σ f_i R_i e3, body frame, N.
    pub force_n: Vec3,
    /// Σ f_i [K_τ σ(i) I + p̂_i] R_i e3, body frame, N·m.
    pub torque_nm: Vec3,
}

/// (28) compiled into two per-rotor vectors: force per newton a_i = R_i e3 and
/// torque per newton b_i = K_τ σ(i) a_i + p_i × a_i, so the hot path is 2×(3×4).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RotorGeometry {
    /// a_i, unit, body frame.
    pub force_per_n: [Vec3; 4],
    /// b_i, m (N·m per N), body frame.
    pub torque_per_n: [Vec3; 4],
}

impl RotorGeometry {
    /// Geometry of `actual` on the nominal arm and yaw coefficient of `vehicle`.
    /// Assumes `actual` validated (non-zero axes).
    pub fn new(actual: &ActualModel, vehicle: &Airframe) -> Self {
        let com = Vec3::from(actual.com_offset_m);
        let k = if actual.yaw_torque {
            vehicle.yaw_coeff_m
        } else {
            0.0
        };
        let mut force_per_n = [Vec3::z(); 4];
        let mut torque_per_n = [Vec3::zeros(); 4];
        for i in 0..4 {
            let a = if actual.rotor_tilt {
                let v = Vec3::from(actual.rotor_axes[i]);
                v / v.norm()
            } else {
                Vec3::z()
            };
            let p = Vec3::from(ROTOR_DIRECTION[i]) * vehicle.arm_m - com;
            force_per_n[i] = a;
            torque_per_n[i] = a * (k * SPIN[i]) + p.cross(&a);
        }
        Self {
            force_per_n,
            torque_per_n,
        }
    }

    /// Body wrench of rotor forces `f` (N).
    #[inline]
    pub fn wrench(&self, f: &[f64; 4]) -> BodyWrench {
        let a = &self.force_per_n;
        let b = &self.torque_per_n;
        BodyWrench {
            force_n: a[0] * f[0] + a[1] * f[1] + a[2] * f[2] + a[3] * f[3],
            torque_nm: b[0] * f[0] + b[1] * f[1] + b[2] * f[2] + b[3] * f[3],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use qball::Mixer;

    fn vehicle() -> Airframe {
        Airframe::default()
    }

    #[test]
    fn ideal_wrench_equals_the_mixer() {
        let v = vehicle();
        let g = RotorGeometry::new(&ActualModel::ideal(&v), &v);
        let mixer = Mixer::new(v.arm_m, v.yaw_coeff_m);
        for f in [
            [1.0, 2.0, 3.0, 4.0],
            [3.4335, 3.4335, 3.4335, 3.4335],
            [6.0, 0.0, 0.5, 2.25],
        ] {
            let w = g.wrench(&f);
            let m = mixer.wrench(&f);
            // Same products and sums in a different order: equal to rounding (1e-15).
            assert!((w.force_n - Vec3::new(0.0, 0.0, m.thrust_n)).norm() < 1e-14);
            assert!((w.torque_nm - m.torque_nm).norm() < 1e-15, "{w:?} vs {m:?}");
        }
    }

    #[test]
    fn single_rotor_torque_signs() {
        let v = vehicle();
        // Expected signs (τx, τy, τz) for rotor i alone: 1 at -x pitches +y,
        // 2 at -y rolls -x, 3 at +x pitches -y, 4 at +y rolls +x; τz = σ(i).
        let expected = [[0, 1, 1], [-1, 0, -1], [0, -1, 1], [1, 0, -1]];
        for model in [ActualModel::ideal(&v), ActualModel::default()] {
            let g = RotorGeometry::new(&model, &v);
            for (i, sign) in expected.iter().enumerate() {
                let mut f = [0.0; 4];
                f[i] = 1.0;
                let t = g.wrench(&f).torque_nm;
                for axis in 0..3 {
                    if sign[axis] != 0 {
                        // Dominant terms: L = 0.2 N·m/N on roll/pitch, K_τ = 0.0333 on yaw;
                        // the tilt lever arm eats up to 0.0115 of K_τ (rotor 2): bound 0.015.
                        assert!(
                            t[axis] * sign[axis] as f64 > 0.015,
                            "rotor {i} axis {axis}: {t:?}"
                        );
                    } else if !model.rotor_tilt {
                        assert!(t[axis].abs() < 1e-15);
                    }
                }
            }
        }
    }

    #[test]
    fn tilted_rotors_give_the_horizontal_force_of_29() {
        let v = vehicle();
        let g = RotorGeometry::new(&ActualModel::default(), &v);
        let f = [3.0, 3.5, 2.5, 4.0];
        let w = g.wrench(&f);
        let mut expected = Vec3::zeros();
        for i in 0..4 {
            let a = Vec3::from(PAPER_ROTOR_AXES[i]);
            expected += a / a.norm() * f[i];
        }
        assert!((w.force_n - expected).norm() < 1e-14);
        // Hand value: Σ f_i a_ix ≈ 3·0.03 + 3.5·0.0601 + 2.5·0.03 + 4·0.09 = 0.735 N.
        assert!((w.force_n.x - 0.735).abs() < 2e-3, "{}", w.force_n.x);
        // Yaw switch: removing K_τ leaves only the lever-arm yaw from the tilt.
        let no_yaw = ActualModel {
            yaw_torque: false,
            rotor_tilt: false,
            ..ActualModel::default()
        };
        let t = RotorGeometry::new(&no_yaw, &v).wrench(&f).torque_nm;
        assert!(t.z.abs() < 1e-15, "{}", t.z);
    }

    #[test]
    fn com_offset_moves_the_lever_arms() {
        let v = vehicle();
        let model = ActualModel {
            rotor_tilt: false,
            ..ActualModel::default()
        };
        let g = RotorGeometry::new(&model, &v);
        // Equal forces: the net torque is -c × (Σf e3) = (-c_y, c_x, 0)·Σf.
        let w = g.wrench(&[3.0; 4]);
        let c = Vec3::from(model.com_offset_m);
        let expected = -c.cross(&Vec3::new(0.0, 0.0, 12.0));
        assert!((w.torque_nm - expected).norm() < 1e-14, "{w:?}");
    }
}
