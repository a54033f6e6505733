//! The rotor mixer (6), corrected, and its saturating inverse.
//!
//! Layout (body frame, thrust along +z): rotor 1 at -x, 2 at -y, 3 at +x, 4 at +y,
//! each at distance L. Spin: σ = (+1, -1, +1, -1), so opposite rotors (1,3) and
//! (2,4) spin the same way. The paper prints σ = (+1, +1, -1, -1), which makes the
//! matrix singular: (1, -1, 1, -1) is then a null vector and yaw cannot be commanded
//! independently of thrust, roll and pitch. See `docs/model.md` ("Mixer erratum").

use crate::Vec3;

/// Yaw reaction sign σ(i) of each rotor: +1 means rotor i pushes the body +z torque.
pub const SPIN: [f64; 4] = [1.0, -1.0, 1.0, -1.0];

/// Unit direction of each rotor from the frame centre, body frame (multiply by L).
pub const ROTOR_DIRECTION: [[f64; 3]; 4] = [
    [-1.0, 0.0, 0.0],
    [0.0, -1.0, 0.0],
    [1.0, 0.0, 0.0],
    [0.0, 1.0, 0.0],
];

/// Largest fraction of the requested collective thrust the allocator may add or
/// remove to make room for roll/pitch torque. Choice: 35 %. With 15 % (the first
/// choice) a rotor that lost 25 % of its thrust (SITL fault injection) left too
/// little room for the balancing torque and the vehicle flipped (in-process
/// table6-setpoint, rotor 1 at 0.75 from 10 s: 12 886 recovery ticks); with 35 %
/// it stays level and sinks instead. The table6-circle step (1 m lateral at
/// 0.5 m height), which motivated bounding the shift at all, still flies (its
/// tests pass unchanged).
pub const THRUST_SHIFT_MAX_FRAC: f64 = 0.35;

/// The largest thrust (N) or torque (N·m) component [`Mixer::allocate`]
/// takes as given; beyond it the request is saturated anyway.
pub const WRENCH_BOUND: f64 = 1e12;

/// Total thrust and body torques.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Wrench {
    /// Total thrust f along body +z, N.
    pub thrust_n: f64,
    /// Body torque τ = (τx, τy, τz), N·m.
    pub torque_nm: Vec3,
}

/// What the allocator could and could not deliver.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Allocation {
    /// Rotor force commands, N, each in [0, f_max].
    pub forces_n: [f64; 4],
    /// The wrench those forces give through (6).
    pub achieved: Wrench,
    /// Roll/pitch torque had to be scaled down (factor in [0, 1], 1 = untouched).
    pub roll_pitch_scale: f64,
    /// Yaw torque had to be scaled down (factor in [0, 1], 1 = untouched).
    pub yaw_scale: f64,
    /// Thrust had to move away from the request to make room for roll/pitch.
    pub thrust_limited: bool,
    /// Delivered minus requested thrust, N: > 0 when thrust was raised to keep
    /// every rotor above 0, < 0 when it was cut to keep them below f_max.
    pub thrust_shift_n: f64,
}

impl Allocation {
    /// True when any part of the requested wrench was not delivered.
    pub fn saturated(&self) -> bool {
        self.thrust_limited || self.roll_pitch_scale < 1.0 || self.yaw_scale < 1.0
    }
}

/// The mixer (6) with the corrected spin directions.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Mixer {
    /// Arm length L, m.
    pub arm_m: f64,
    /// Yaw torque per newton of thrust K_τ, m.
    pub yaw_coeff_m: f64,
}

impl Mixer {
    pub fn new(arm_m: f64, yaw_coeff_m: f64) -> Self {
        Self { arm_m, yaw_coeff_m }
    }

    /// Rotor positions p_i in the body frame from the frame centre, m.
    pub fn rotor_positions_m(&self) -> [Vec3; 4] {
        ROTOR_DIRECTION.map(|d| Vec3::new(d[0], d[1], d[2]) * self.arm_m)
    }

    /// Mixer (6): rotor forces to (f, τx, τy, τz).
    pub fn wrench(&self, forces_n: &[f64; 4]) -> Wrench {
        let [f1, f2, f3, f4] = *forces_n;
        let l = self.arm_m;
        let k = self.yaw_coeff_m;
        Wrench {
            thrust_n: f1 + f2 + f3 + f4,
            torque_nm: Vec3::new(
                l * (f4 - f2),
                l * (f1 - f3),
                k * (SPIN[0] * f1 + SPIN[1] * f2 + SPIN[2] * f3 + SPIN[3] * f4),
            ),
        }
    }

    /// Exact inverse of (6), no limits: may return negative or too-large forces.
    pub fn rotor_forces_unlimited(&self, w: &Wrench) -> [f64; 4] {
        let base = w.thrust_n / 4.0;
        let rp = self.roll_pitch_part(&w.torque_nm);
        let yaw = w.torque_nm.z / (4.0 * self.yaw_coeff_m);
        std::array::from_fn(|i| base + rp[i] + SPIN[i] * yaw)
    }

    /// Per-rotor force differences that produce τx and τy with zero net thrust.
    fn roll_pitch_part(&self, torque_nm: &Vec3) -> [f64; 4] {
        let half_inv_l = 0.5 / self.arm_m;
        let x = torque_nm.x * half_inv_l;
        let y = torque_nm.y * half_inv_l;
        [y, -x, -y, x]
    }

    /// Saturating inverse of (6): roll/pitch first, but the collective thrust may
    /// move by at most [`THRUST_SHIFT_MAX_FRAC`] of the request to make room for
    /// them; beyond that roll/pitch torque is scaled down. Yaw is shed first.
    ///
    /// Why: the position loops act through the tilt, so roll and pitch authority
    /// matters most; but giving it unlimited priority lets a large attitude step
    /// cut the thrust below the weight for as long as the step saturates, and the
    /// vehicle drops (a 1 m lateral step at 0.5 m height hit the floor that way).
    /// Bounding the thrust shift keeps height while the tilt catches up. Yaw is the
    /// least coupled axis (as in PX4's allocator without air-mode).
    pub fn allocate(&self, w: &Wrench, rotor_max_n: f64) -> Allocation {
        let f_max = rotor_max_n.max(0.0);
        // Non-finite parts are dropped, and finite ones bounded far beyond
        // any rotor's reach, so τ·0.5/L and τz/(4 K_τ) stay finite (a torque
        // near f64::MAX overflowed to ∞ there and ∞·0 gave NaN forces: fuzz
        // finding F3, docs/fuzzing.md).
        let finite = |v: f64| {
            if v.is_finite() {
                v.clamp(-WRENCH_BOUND, WRENCH_BOUND)
            } else {
                0.0
            }
        };
        let torque = Vec3::new(
            finite(w.torque_nm.x),
            finite(w.torque_nm.y),
            finite(w.torque_nm.z),
        );
        let mut rp = self.roll_pitch_part(&torque);
        let rp_min = rp.iter().copied().fold(f64::INFINITY, f64::min).min(0.0);
        let rp_max = rp
            .iter()
            .copied()
            .fold(f64::NEG_INFINITY, f64::max)
            .max(0.0);

        // The common part c must keep every rotor in [0, f_max] and stay within
        // the allowed shift of the (clamped) request.
        let wanted = finite(w.thrust_n) / 4.0;
        let request = wanted.clamp(0.0, f_max);
        let c_lo = request * (1.0 - THRUST_SHIFT_MAX_FRAC);
        let c_hi = (request * (1.0 + THRUST_SHIFT_MAX_FRAC)).min(f_max);
        // Largest s ≤ 1 with [−s·rp_min, f_max − s·rp_max] meeting [c_lo, c_hi].
        let mut roll_pitch_scale: f64 = 1.0;
        if rp_min < 0.0 {
            roll_pitch_scale = roll_pitch_scale.min(c_hi / -rp_min);
        }
        if rp_max > 0.0 {
            roll_pitch_scale = roll_pitch_scale.min((f_max - c_lo) / rp_max);
        }
        let range = rp_max - rp_min;
        if range > 0.0 {
            roll_pitch_scale = roll_pitch_scale.min(f_max / range);
        }
        let roll_pitch_scale = roll_pitch_scale.clamp(0.0, 1.0);
        rp.iter_mut().for_each(|d| *d *= roll_pitch_scale);
        let (rp_min, rp_max) = (rp_min * roll_pitch_scale, rp_max * roll_pitch_scale);
        let lo = (-rp_min).max(c_lo);
        let hi = (f_max - rp_max).min(c_hi);
        let c = wanted.clamp(lo, hi.max(lo));
        let thrust_limited = (c - wanted).abs() > 1e-12;

        let yaw = torque.z / (4.0 * self.yaw_coeff_m);
        let mut yaw_scale: f64 = 1.0;
        for (i, d) in rp.iter().enumerate() {
            let g = c + d;
            let delta = SPIN[i] * yaw;
            if delta > 0.0 {
                yaw_scale = yaw_scale.min((f_max - g) / delta);
            } else if delta < 0.0 {
                yaw_scale = yaw_scale.min(g / -delta);
            }
        }
        let yaw_scale = yaw_scale.clamp(0.0, 1.0);
        let forces_n: [f64; 4] =
            std::array::from_fn(|i| (c + rp[i] + SPIN[i] * yaw * yaw_scale).clamp(0.0, f_max));
        Allocation {
            forces_n,
            achieved: self.wrench(&forces_n),
            roll_pitch_scale,
            yaw_scale,
            thrust_limited,
            thrust_shift_n: 4.0 * (c - wanted),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use proptest::prelude::*;

    fn mixer() -> Mixer {
        Mixer::new(0.2, 0.0333)
    }

    #[test]
    fn printed_mixer_is_singular_and_corrected_one_is_not() {
        // (6) as printed: yaw row K_τ (1, 1, -1, -1).
        let l = 0.2;
        let k = 0.0333;
        let printed = nalgebra::Matrix4::<f64>::new(
            1.0, 1.0, 1.0, 1.0, 0.0, -l, 0.0, l, l, 0.0, -l, 0.0, k, k, -k, -k,
        );
        let null = nalgebra::Vector4::new(1.0, -1.0, 1.0, -1.0);
        assert!((printed * null).norm() < 1e-12);
        assert!(printed.determinant().abs() < 1e-12);
        let m = mixer();
        let w = m.wrench(&[1.0, -1.0, 1.0, -1.0]);
        assert!(w.torque_nm.z.abs() > 0.1, "corrected mixer commands yaw");
    }

    #[test]
    fn torque_signs_follow_rotor_layout() {
        let m = mixer();
        // Rotor 4 at +y pushing up rolls the body about +x; rotor 1 at -x pitches about +y.
        let w4 = m.wrench(&[0.0, 0.0, 0.0, 1.0]);
        assert!(w4.torque_nm.x > 0.0 && w4.torque_nm.y.abs() < 1e-15);
        let w2 = m.wrench(&[0.0, 1.0, 0.0, 0.0]);
        assert!(w2.torque_nm.x < 0.0);
        let w1 = m.wrench(&[1.0, 0.0, 0.0, 0.0]);
        assert!(w1.torque_nm.y > 0.0 && w1.torque_nm.x.abs() < 1e-15);
        let w3 = m.wrench(&[0.0, 0.0, 1.0, 0.0]);
        assert!(w3.torque_nm.y < 0.0);
        // Same as p_i × (f e3) from the positions.
        for (i, p) in m.rotor_positions_m().iter().enumerate() {
            let mut f = [0.0; 4];
            f[i] = 1.0;
            let from_positions = p.cross(&Vec3::z());
            let w = m.wrench(&f);
            assert_relative_eq!(w.torque_nm.x, from_positions.x, epsilon = 1e-15);
            assert_relative_eq!(w.torque_nm.y, from_positions.y, epsilon = 1e-15);
        }
    }

    proptest! {
        #[test]
        fn inverse_round_trips(f in proptest::array::uniform4(-10.0f64..10.0)) {
            let m = mixer();
            let back = m.rotor_forces_unlimited(&m.wrench(&f));
            for i in 0..4 {
                prop_assert!((back[i] - f[i]).abs() < 1e-9);
            }
        }

        #[test]
        fn allocation_stays_in_limits(t in -50.0f64..50.0, tx in -5.0f64..5.0,
                                      ty in -5.0f64..5.0, tz in -2.0f64..2.0) {
            let m = mixer();
            let a = m.allocate(&Wrench { thrust_n: t, torque_nm: Vec3::new(tx, ty, tz) }, 6.0);
            for f in a.forces_n {
                prop_assert!((0.0..=6.0).contains(&f));
            }
        }
    }

    #[test]
    fn allocation_within_limits_is_exact() {
        let m = mixer();
        let w = Wrench {
            thrust_n: 14.0,
            torque_nm: Vec3::new(0.1, -0.2, 0.05),
        };
        let a = m.allocate(&w, 6.0);
        assert!(!a.saturated());
        assert_relative_eq!(a.achieved.thrust_n, w.thrust_n, epsilon = 1e-12);
        assert_relative_eq!(a.achieved.torque_nm, w.torque_nm, epsilon = 1e-12);
    }

    #[test]
    fn yaw_is_shed_before_roll_pitch_and_thrust() {
        let m = mixer();
        let w = Wrench {
            thrust_n: 14.0,
            torque_nm: Vec3::new(0.3, 0.0, 1.0),
        };
        let a = m.allocate(&w, 6.0);
        assert!(a.yaw_scale < 1.0);
        assert_eq!(a.roll_pitch_scale, 1.0);
        assert!(!a.thrust_limited);
        assert_relative_eq!(a.achieved.thrust_n, 14.0, epsilon = 1e-12);
        assert_relative_eq!(a.achieved.torque_nm.x, 0.3, epsilon = 1e-12);
    }

    #[test]
    fn a_huge_attitude_request_cannot_cut_thrust_below_the_allowed_shift() {
        let m = mixer();
        let w = Wrench {
            thrust_n: 14.0,
            torque_nm: Vec3::new(0.0, 7.0, 0.0),
        };
        let a = m.allocate(&w, 6.0);
        assert!(a.roll_pitch_scale < 1.0);
        assert!(
            a.achieved.thrust_n >= 14.0 * (1.0 - THRUST_SHIFT_MAX_FRAC) - 1e-9,
            "{a:?}"
        );
        assert!(a.achieved.torque_nm.y > 0.0, "still pitches the right way");
        assert!(a.forces_n.iter().all(|f| (0.0..=6.0).contains(f)));
    }

    #[test]
    fn non_finite_request_gives_finite_forces() {
        let m = mixer();
        let w = Wrench {
            thrust_n: f64::NAN,
            torque_nm: Vec3::new(f64::INFINITY, 0.0, f64::NAN),
        };
        let a = m.allocate(&w, 6.0);
        assert!(a.forces_n.iter().all(|f| f.is_finite()));
    }
}
