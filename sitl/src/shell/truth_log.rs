//! `truth.csv`: the true vehicle state, one row per lockstep step (the control
//! rate, 500 Hz by default), starting with the t = 0 state sent on connection.
//!
//! Columns (paper frames: world x North, y West, z Up; body x forward, y left,
//! z up; SI units):
//!
//! | column | meaning |
//! |---|---|
//! | `time_us` | simulation time, µs (integer) |
//! | `x_m`, `y_m`, `z_m` | CoM position, world, m |
//! | `vx_mps`, `vy_mps`, `vz_mps` | CoM velocity, world, m/s |
//! | `qw`, `qx`, `qy`, `qz` | unit quaternion of R (body → world), qw ≥ 0 |
//! | `wx_radps`, `wy_radps`, `wz_radps` | body angular rate ω, body, rad/s |
//! | `f1_n` … `f4_n` | true rotor forces (after lead, saturation and lag), N, rotor order of `qball::mixer` |
//! | `on_ground` | 1 while resting on the floor, else 0 |

use nalgebra::{Rotation3, UnitQuaternion};
use sitl::StepOutput;

/// The columns, shared with the autopilot that reads the file back.
pub use simlink::csvlog::TRUTH_COLUMNS;

/// Number of value columns after `time_us`.
pub const VALUES: usize = TRUTH_COLUMNS.len() - 1;

/// The row after `time_us`, written into `row` (reused: no allocation).
pub fn fill_row(out: &StepOutput, row: &mut [f64; VALUES]) {
    let s = &out.truth;
    let q = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(s.rot));
    let q = q.quaternion();
    let sign = if q.w < 0.0 { -1.0 } else { 1.0 };
    let f = &out.rotor_forces_n;
    *row = [
        s.pos_m.x,
        s.pos_m.y,
        s.pos_m.z,
        s.vel_mps.x,
        s.vel_mps.y,
        s.vel_mps.z,
        sign * q.w,
        sign * q.i,
        sign * q.j,
        sign * q.k,
        s.rate_radps.x,
        s.rate_radps.y,
        s.rate_radps.z,
        f[0],
        f[1],
        f[2],
        f[3],
        if out.on_ground { 1.0 } else { 0.0 },
    ];
}

#[cfg(test)]
mod tests {
    use super::*;
    use qball::Vec3;
    use sitl::{SimConfig, Stepper};

    #[test]
    fn quaternion_matches_the_heading() {
        let mut s = Stepper::new(&SimConfig::default(), 0).unwrap();
        s.place(Vec3::new(1.0, -2.0, 0.0), 1.0);
        let out = s.start();
        let mut row = [0.0; VALUES];
        fill_row(&out, &mut row);
        assert_eq!(&row[..3], &[1.0, -2.0, 0.0]);
        // Yaw 1 rad about z: q = (cos 0.5, 0, 0, sin 0.5).
        assert!((row[6] - 0.5f64.cos()).abs() < 1e-12);
        assert!(row[7].abs() < 1e-12 && row[8].abs() < 1e-12);
        assert!((row[9] - 0.5f64.sin()).abs() < 1e-12);
        assert_eq!(row[17], 1.0);
    }
}
