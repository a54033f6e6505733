//! The land detector: on the floor means low, still, for a dwell time
//! (PX4's land detector has the same three tests, MPC_LAND_* thresholds).

use qball::Vec3;

/// Land detector: near the floor, slow vertically, for a dwell time.
#[derive(Debug, Clone, Copy)]
pub struct LandDetector {
    ground_z_m: f64,
    since_us: Option<u64>,
}

impl LandDetector {
    /// A detector for a floor at world height `ground_z_m`.
    pub fn new(ground_z_m: f64) -> Self {
        Self {
            ground_z_m,
            since_us: None,
        }
    }

    /// Height of the floor, m (world z).
    pub fn ground_z_m(&self) -> f64 {
        self.ground_z_m
    }

    /// Within 6 mm of the floor and slower than 0.25 m/s vertically for 0.3 s.
    /// Every landing ends on (or under) the floor with motion capture, so the
    /// vehicle gets there: 6 mm is six motion-capture noise widths (1 mm) and
    /// the fused velocity's ~1 cm/s is far under the speed bound. A 3 cm band
    /// cut the motors while a stepped descent passed 2-3 cm slowly and dropped
    /// the vehicle at 0.5-0.55 m/s; from 6 mm the drop is at most 0.34 m/s
    /// (docs/failsafes.md, land detector).
    pub const HEIGHT_M: f64 = 0.006;
    const SPEED_MPS: f64 = 0.25;
    const DWELL_US: u64 = 300_000;
    /// Height above the floor that counts as airborne (integrators enabled), m.
    pub const AIRBORNE_M: f64 = 0.05;

    /// True once the vehicle has been on the floor for the dwell time.
    pub fn update(&mut self, t_us: u64, pos: &Vec3, vel: &Vec3) -> bool {
        if pos.z - self.ground_z_m < Self::HEIGHT_M && vel.z.abs() < Self::SPEED_MPS {
            let since = *self.since_us.get_or_insert(t_us);
            t_us - since >= Self::DWELL_US
        } else {
            self.since_us = None;
            false
        }
    }
}
