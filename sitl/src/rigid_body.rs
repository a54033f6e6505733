//! The rigid body (5) and a fixed-step RK4 integrator.
//!
//! (5a) ṗ = v, (5b) m v̇ = -m g e3 + F_world, (5c) Ṙ = R ω̂, (5d) J ω̇ = Jω × ω + τ.
//! (5b) is written with a general world force so the same equations carry the
//! ideal thrust f R e3, the "actual" thrust R Σ f_i R_i e3 of (28b) and the wind.

use qball::so3::{hat, orthonormalize};
use qball::{Mat3, Vec3, GRAVITY_MPS2};

/// Position, velocity, attitude and body rate of the centre of mass.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RigidBodyState {
    /// CoM position in the world frame (z up), m.
    pub pos_m: Vec3,
    /// CoM velocity in the world frame, m/s.
    pub vel_mps: Vec3,
    /// Attitude R: body → world.
    pub rot: Mat3,
    /// Body angular velocity ω (R^T Ṙ = ω̂, (1)), rad/s.
    pub rate_radps: Vec3,
}

impl Default for RigidBodyState {
    /// At the origin, level, at rest.
    fn default() -> Self {
        Self {
            pos_m: Vec3::zeros(),
            vel_mps: Vec3::zeros(),
            rot: Mat3::identity(),
            rate_radps: Vec3::zeros(),
        }
    }
}

/// Time derivative of a [`RigidBodyState`]: (ṗ, v̇, Ṙ, ω̇).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RigidBodyDerivative {
    pub dpos_mps: Vec3,
    pub dvel_mps2: Vec3,
    pub drot_ps: Mat3,
    pub drate_radps2: Vec3,
}

impl RigidBodyDerivative {
    /// The derivative of a body that does not move (used while resting on the floor).
    pub fn zero() -> Self {
        Self {
            dpos_mps: Vec3::zeros(),
            dvel_mps2: Vec3::zeros(),
            drot_ps: Mat3::zeros(),
            drate_radps2: Vec3::zeros(),
        }
    }
}

/// Mass and principal inertia of the body the plant integrates (the "true" ones).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MassProperties {
    /// m, kg.
    pub mass_kg: f64,
    /// diag(J), kg·m² (principal axes = body axes, as in (26a)).
    pub inertia_kgm2: Vec3,
    /// 1/m and diag(J)⁻¹, kept so the derivative multiplies instead of divides
    /// (it runs four times per physics step).
    inv_mass_per_kg: f64,
    inv_inertia: Vec3,
}

impl MassProperties {
    pub fn new(mass_kg: f64, inertia_kgm2: [f64; 3]) -> Self {
        let j = Vec3::from(inertia_kgm2);
        Self {
            mass_kg,
            inertia_kgm2: j,
            inv_mass_per_kg: 1.0 / mass_kg,
            inv_inertia: Vec3::new(1.0 / j.x, 1.0 / j.y, 1.0 / j.z),
        }
    }
}

/// Equations (5) for a world force `force_world_n` (gravity is added here) and a
/// body torque `torque_body_nm`.
#[inline]
pub fn derivative(
    mp: &MassProperties,
    s: &RigidBodyState,
    force_world_n: &Vec3,
    torque_body_nm: &Vec3,
) -> RigidBodyDerivative {
    let j = &mp.inertia_kgm2;
    let w = &s.rate_radps;
    let jw = j.component_mul(w);
    // (5d): J ω̇ = Jω × ω + τ  (= -ω × Jω + τ).
    let drate = (jw.cross(w) + torque_body_nm).component_mul(&mp.inv_inertia);
    let mut dvel = force_world_n * mp.inv_mass_per_kg;
    dvel.z -= GRAVITY_MPS2;
    RigidBodyDerivative {
        dpos_mps: s.vel_mps,
        dvel_mps2: dvel,
        drot_ps: s.rot * hat(w),
        drate_radps2: drate,
    }
}

/// A state an explicit Runge-Kutta method can advance: `s + h·d`.
pub trait OdeState: Copy {
    type Derivative: Copy;
    fn advanced(&self, d: &Self::Derivative, h: f64) -> Self;
}

impl OdeState for RigidBodyState {
    type Derivative = RigidBodyDerivative;
    #[inline]
    fn advanced(&self, d: &RigidBodyDerivative, h: f64) -> Self {
        Self {
            pos_m: self.pos_m + d.dpos_mps * h,
            vel_mps: self.vel_mps + d.dvel_mps2 * h,
            rot: self.rot + d.drot_ps * h,
            rate_radps: self.rate_radps + d.drate_radps2 * h,
        }
    }
}

/// One classical fourth-order Runge-Kutta step of length `h` s.
///
/// Why RK4 at a fixed step: deterministic (bit-identical for the same inputs),
/// allocation-free, and at 1 kHz its error on every mode of this plant (≤ 37.5
/// rad/s) is far below the sensor noise of Table 3.
#[inline]
pub fn rk4<S: OdeState>(s: &S, h: f64, mut f: impl FnMut(&S) -> S::Derivative) -> S {
    let k1 = f(s);
    let k2 = f(&s.advanced(&k1, 0.5 * h));
    let k3 = f(&s.advanced(&k2, 0.5 * h));
    let k4 = f(&s.advanced(&k3, h));
    s.advanced(&k1, h / 6.0)
        .advanced(&k2, h / 3.0)
        .advanced(&k3, h / 3.0)
        .advanced(&k4, h / 6.0)
}

/// One RK4 step of (5) under a wrench that may depend on the state; R is
/// re-orthonormalised afterwards (RK4 does not stay on SO(3) by itself).
pub fn step(
    mp: &MassProperties,
    s: &RigidBodyState,
    dt_s: f64,
    mut wrench: impl FnMut(&RigidBodyState) -> (Vec3, Vec3),
) -> RigidBodyState {
    let mut next = rk4(s, dt_s, |x| {
        let (f, t) = wrench(x);
        derivative(mp, x, &f, &t)
    });
    next.rot = orthonormalize(&next.rot);
    next
}

#[cfg(test)]
mod tests {
    use super::*;

    fn orthonormality_error(r: &Mat3) -> f64 {
        (r.transpose() * r - Mat3::identity()).abs().max()
    }

    #[test]
    fn free_fall_is_the_exact_quadratic() {
        let mp = MassProperties::new(1.4, [0.03; 3]);
        let mut s = RigidBodyState {
            pos_m: Vec3::new(1.0, -2.0, 100.0),
            vel_mps: Vec3::new(0.5, 0.0, 3.0),
            ..Default::default()
        };
        let dt = 1e-3;
        for _ in 0..3000 {
            s = step(&mp, &s, dt, |_| (Vec3::zeros(), Vec3::zeros()));
        }
        let t = 3.0;
        // RK4 is exact for a quadratic; only rounding (~1e-13 m) remains.
        let z = 100.0 + 3.0 * t - 0.5 * GRAVITY_MPS2 * t * t;
        assert!((s.pos_m.z - z).abs() < 1e-9, "z err {}", s.pos_m.z - z);
        assert!((s.pos_m.x - 2.5).abs() < 1e-9);
        assert!((s.vel_mps.z - (3.0 - GRAVITY_MPS2 * t)).abs() < 1e-9);
    }

    #[test]
    fn torque_free_precession_conserves_energy_and_momentum() {
        // Asymmetric body spinning mostly about its major axis, with wobble.
        let mp = MassProperties::new(1.0, [0.02, 0.03, 0.05]);
        let mut s = RigidBodyState {
            rate_radps: Vec3::new(0.8, -0.5, 3.0),
            ..Default::default()
        };
        let j = mp.inertia_kgm2;
        let energy = |s: &RigidBodyState| 0.5 * s.rate_radps.dot(&j.component_mul(&s.rate_radps));
        let momentum = |s: &RigidBodyState| s.rot * j.component_mul(&s.rate_radps);
        let (e0, h0) = (energy(&s), momentum(&s));
        let mut worst_ortho: f64 = 0.0;
        for _ in 0..10_000 {
            s = step(&mp, &s, 1e-3, |_| (Vec3::zeros(), Vec3::zeros()));
            worst_ortho = worst_ortho.max(orthonormality_error(&s.rot));
        }
        let de = ((energy(&s) - e0) / e0).abs();
        let dh = (momentum(&s) - h0).norm() / h0.norm();
        // RK4 global error ~ t·|ω|·(|ω| h)^4 ≈ 10·3·(3e-3)^4 ≈ 2.4e-9 (relative);
        // Gram-Schmidt moves R by O(that) too. Bound: 1e-8.
        assert!(de < 1e-8, "relative energy drift {de:e}");
        assert!(dh < 1e-8, "relative momentum drift {dh:e}");
        assert!(worst_ortho < 1e-12, "R orthonormality {worst_ortho:e}");
        // The motion is non-trivial: the body rate changed direction.
        assert!((s.rate_radps - Vec3::new(0.8, -0.5, 3.0)).norm() > 0.1);
    }

    #[test]
    fn hover_equilibrium_holds_position() {
        let mp = MassProperties::new(1.4, [0.03; 3]);
        let start = RigidBodyState {
            pos_m: Vec3::new(0.0, 0.0, 1.0),
            ..Default::default()
        };
        let mut s = start;
        let thrust = Vec3::new(0.0, 0.0, mp.mass_kg * GRAVITY_MPS2);
        for _ in 0..10_000 {
            s = step(&mp, &s, 1e-3, |x| (x.rot * thrust, Vec3::zeros()));
        }
        let drift = (s.pos_m - start.pos_m).norm();
        assert!(drift < 1e-9, "drift {drift:e} m");
        assert!(s.rate_radps.norm() < 1e-12);
    }
}
