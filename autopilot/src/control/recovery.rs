//! The failsafe attitude law the shell uses when a controller's `update` fails
//! (state outside the chart, non-finite input): level the vehicle at its current
//! heading with a geometric SO(3) PD law, which is defined on all of SO(3).

use super::VehicleState;
use qball::{so3, Airframe, Mat3, Vec3, Wrench, GRAVITY_MPS2};

/// Thrust and torque that level the vehicle: torque −k_R e_R − k_Ω ω towards
/// R_d = yaw rotation of the body x axis's heading, thrust m g · max(r33, 0) so an
/// inverted vehicle does not drive itself into the floor.
pub fn level_wrench(state: &VehicleState, airframe: &Airframe) -> Wrench {
    // Gains of Table 2's attitude loop (K_R, K_Ω): known to be stable on this airframe.
    const K_R: f64 = 5.3394;
    const K_OMEGA: f64 = 0.7;
    let r = &state.rot;
    let finite = r.iter().all(|x| x.is_finite()) && state.rate_radps.iter().all(|x| x.is_finite());
    if !finite {
        return Wrench {
            thrust_n: airframe.mass_kg * GRAVITY_MPS2 * 0.8,
            torque_nm: Vec3::zeros(),
        };
    }
    let heading = r[(1, 0)].atan2(r[(0, 0)]);
    let heading = if heading.is_finite() { heading } else { 0.0 };
    let rd: Mat3 = so3::exp(&Vec3::new(0.0, 0.0, heading));
    let e_r = so3::vee(&(rd.transpose() * r - r.transpose() * rd)) * 0.5;
    let torque_nm = -e_r * K_R - state.rate_radps * K_OMEGA;
    Wrench {
        thrust_n: airframe.mass_kg * GRAVITY_MPS2 * r[(2, 2)].max(0.0),
        torque_nm,
    }
}

/// The blind descent of a motion-capture loss: the attitude levelled as in
/// [`level_wrench`] (from the gyro-propagated attitude), the thrust steering the
/// accelerometer-integrated vertical velocity to `v_down_mps` (> 0, downwards):
/// f = m (g + k_v (−v_down − v_z)) / r33, with k_v = 2 1/s (a 0.5 s time
/// constant: quick, yet far below the attitude loop's bandwidth), and the
/// thrust kept within [0.5, 1.5] m g so a bad estimate cannot drop or launch it.
pub fn descent_wrench(state: &VehicleState, airframe: &Airframe, v_down_mps: f64) -> Wrench {
    descent_wrench_trimmed(state, airframe, v_down_mps, 0.0)
}

/// [`descent_wrench`] plus `trim_mps2`, the integral of the speed error that
/// the caller keeps (the model's mass and the tilted rotors differ from the
/// truth by a few percent: without it the descent settles ~0.2 m/s fast).
pub fn descent_wrench_trimmed(
    state: &VehicleState,
    airframe: &Airframe,
    v_down_mps: f64,
    trim_mps2: f64,
) -> Wrench {
    const K_V: f64 = 2.0;
    let level = level_wrench(state, airframe);
    let w = airframe.mass_kg * GRAVITY_MPS2;
    let vz = state.vel_mps.z;
    let r33 = state.rot[(2, 2)];
    if !(vz.is_finite() && r33.is_finite()) {
        return level;
    }
    let trim = if trim_mps2.is_finite() {
        trim_mps2
    } else {
        0.0
    };
    let acc = K_V * (-v_down_mps.abs() - vz) + trim;
    let thrust = airframe.mass_kg * (GRAVITY_MPS2 + acc) / r33.max(0.5);
    Wrench {
        thrust_n: thrust.clamp(0.5 * w, 1.5 * w) * f64::from(u8::from(r33 > 0.0)),
        torque_nm: level.torque_nm,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn descent_thrust_steers_the_vertical_speed() {
        let a = Airframe::default();
        let w = a.mass_kg * GRAVITY_MPS2;
        let mut s = VehicleState::at_rest(Vec3::new(0.0, 0.0, 1.0));
        // At rest: less than weight (start down); at −0.3 m/s: weight; faster: more.
        assert!(descent_wrench(&s, &a, 0.3).thrust_n < w);
        s.vel_mps.z = -0.3;
        assert!((descent_wrench(&s, &a, 0.3).thrust_n - w).abs() < 1e-9);
        s.vel_mps.z = -1.0;
        assert!(descent_wrench(&s, &a, 0.3).thrust_n > w);
        s.vel_mps.z = -100.0;
        assert!((descent_wrench(&s, &a, 0.3).thrust_n - 1.5 * w).abs() < 1e-9);
        s.vel_mps.z = f64::NAN;
        assert!(descent_wrench(&s, &a, 0.3).thrust_n.is_finite());
    }

    #[test]
    fn rights_a_tilted_vehicle() {
        let mut s = VehicleState::at_rest(Vec3::zeros());
        s.rot = so3::exp(&Vec3::new(0.5, 0.0, 0.0));
        let w = level_wrench(&s, &Airframe::default());
        assert!(w.torque_nm.x < 0.0, "rolls back");
        s.rot = so3::exp(&Vec3::new(3.0, 0.0, 0.0));
        let w = level_wrench(&s, &Airframe::default());
        assert_eq!(w.thrust_n, 0.0);
        assert!(w.torque_nm.iter().all(|t| t.is_finite()));
    }
}
