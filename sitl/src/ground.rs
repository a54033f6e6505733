//! The floor at z = 0: a unilateral, perfectly inelastic, infinitely rough contact.
//!
//! Choice (the paper has no ground model): the vehicle's reference point is its
//! CoM and the leg geometry is ignored, so "on the floor" means p_z = 0. While on
//! the floor with a net upward force ≤ weight the vehicle is held (v = 0, ω = 0,
//! attitude kept): the autopilot's arming and take-off logic see a vehicle that
//! sits still, not one that sinks or skates. It lifts off as soon as the net
//! upward force exceeds the weight. An airborne vehicle that crosses z = 0 is
//! stopped there (velocity and rate zeroed, no bounce) and the impact velocity is
//! recorded so landing tests can check touchdown speed. No tipping over.
//!
//! A vehicle on the floor tilted by less than [`STANDS_LEVEL_RAD`] stands level
//! (its heading kept): it rests on its legs on a level floor. Until issue 12
//! the floor kept whatever attitude the vehicle touched down with, so a
//! vehicle that hopped at take-off and came down 4° tilted sat there tilted,
//! and the autopilot's effort to level it (torque the floor takes) cut its
//! net thrust below the weight: it never lifted off. Tilted further, it has
//! tipped over and lies as it fell.

use qball::Vec3;
use serde::{Deserialize, Serialize};

use crate::rigid_body::RigidBodyState;

/// Largest tilt at which a vehicle on the floor stands on its legs, level,
/// rad: 30°. Choice: beyond it the Qball (cage Ø ~0.6 m, CoM ~0.15 m up)
/// has tipped onto its cage.
pub const STANDS_LEVEL_RAD: f64 = std::f64::consts::FRAC_PI_6;

/// Floor switch.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GroundConfig {
    /// Model the floor at z = 0 (true) or fly in free space (false).
    /// Choice: true, the lab scenario starts at rest on the floor.
    pub enabled: bool,
}

impl Default for GroundConfig {
    fn default() -> Self {
        Self { enabled: true }
    }
}

/// Contact state carried by the plant.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct GroundContact {
    /// Currently resting on the floor.
    pub on_ground: bool,
    /// World velocity at the last air → floor transition, m/s.
    pub last_touchdown_vel_mps: Option<Vec3>,
    /// Sum of the velocity changes the floor has imposed, m/s (world): the
    /// impulse an accelerometer feels at an impact (see `Sensors::sample`).
    pub impulse_dv_mps: Vec3,
}

impl GroundContact {
    /// True when the floor holds the vehicle for the coming step: on the floor
    /// and the net upward world force does not exceed the weight.
    #[inline]
    pub fn holds(&self, upward_force_n: f64, weight_n: f64) -> bool {
        self.on_ground && upward_force_n <= weight_n
    }

    /// Applies the floor to the state after an integration step.
    #[inline]
    pub fn resolve(&mut self, s: &mut RigidBodyState) {
        if s.pos_m.z <= 0.0 {
            if !self.on_ground {
                self.last_touchdown_vel_mps = Some(s.vel_mps);
            }
            // The floor's impulse: what an accelerometer feels at the impact.
            self.impulse_dv_mps -= s.vel_mps;
            s.pos_m.z = 0.0;
            s.vel_mps = Vec3::zeros();
            s.rate_radps = Vec3::zeros();
            if s.rot[(2, 2)] > STANDS_LEVEL_RAD.cos() {
                // On its legs: level, with its heading (body x in the plane).
                let yaw = s.rot[(1, 0)].atan2(s.rot[(0, 0)]);
                s.rot = qball::so3::exp(&Vec3::new(0.0, 0.0, yaw));
            }
            self.on_ground = true;
        } else {
            self.on_ground = false;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crossing_the_floor_stops_and_records() {
        let mut c = GroundContact::default();
        let mut s = RigidBodyState {
            pos_m: Vec3::new(1.0, 2.0, -0.001),
            vel_mps: Vec3::new(0.1, 0.0, -0.5),
            rate_radps: Vec3::new(0.2, 0.0, 0.0),
            ..Default::default()
        };
        c.resolve(&mut s);
        assert!(c.on_ground);
        assert_eq!(s.pos_m, Vec3::new(1.0, 2.0, 0.0));
        assert_eq!(s.vel_mps.norm(), 0.0);
        assert_eq!(s.rate_radps.norm(), 0.0);
        assert_eq!(c.last_touchdown_vel_mps, Some(Vec3::new(0.1, 0.0, -0.5)));
        // Staying on the floor does not overwrite the touchdown record.
        c.resolve(&mut s);
        assert_eq!(c.last_touchdown_vel_mps, Some(Vec3::new(0.1, 0.0, -0.5)));
        assert!(c.holds(10.0, 13.734) && !c.holds(14.0, 13.734));
    }

    #[test]
    fn on_its_legs_it_stands_level_tipped_over_it_lies() {
        let yaw = 0.7;
        let tilted = |deg: f64| {
            qball::so3::exp(&Vec3::new(0.0, 0.0, yaw))
                * qball::so3::exp(&Vec3::new(deg.to_radians(), 0.0, 0.0))
        };
        let mut c = GroundContact::default();
        let mut s = RigidBodyState {
            pos_m: Vec3::new(0.0, 0.0, -0.001),
            rot: tilted(4.4),
            ..Default::default()
        };
        c.resolve(&mut s);
        let level = qball::so3::exp(&Vec3::new(0.0, 0.0, yaw));
        assert!((s.rot - level).norm() < 1e-12, "{}", s.rot);
        let mut s = RigidBodyState {
            pos_m: Vec3::new(0.0, 0.0, -0.001),
            rot: tilted(60.0),
            ..Default::default()
        };
        c.resolve(&mut s);
        assert!((s.rot - tilted(60.0)).norm() < 1e-12, "tipped over: kept");
    }
}
