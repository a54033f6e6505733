//! The parts a mission is made of, and what flying one observes: the leg
//! specs ([`TakeoffSpec`], [`TransferSpec`], [`TrackSpec`], [`LandSpec`]), the
//! [`Phase`] a leg is in, and the [`VehicleObs`] a runner is fed. A leaf: it
//! depends only on the trajectory shapes, the transfer limits and the value
//! checks, so the plan, the sequence and the item converters all build on it
//! without importing each other.

use crate::trajectory::TrajectorySpec;
use crate::transfer::TransferLimits;
use crate::validate::{finite, non_negative, positive, PlanError};
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};
use std::fmt;

/// Appendix B phase 1a: "hover at a height above the starting position".
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TakeoffSpec {
    /// Hover height, m (world z). Default 1.0 (mid-height of a 2 m lab).
    pub height_m: f64,
    /// Peak climb speed of the smooth (quintic) climb, m/s. Default 0.5; the
    /// climb takes T = 1.875·Δh/rate (3.75 s for the default 1 m climb)
    /// with peak acceleration 5.77·Δh/T² (0.41 m/s²).
    pub climb_rate_mps: f64,
    /// Hover time once within tolerance, s. Default 3 (a few closed-loop time
    /// constants, so the transfer starts from a settled hover).
    pub hover_s: f64,
    /// Hover counts once |p − p_hover| ≤ this, m. Default 0.05.
    pub tolerance_m: f64,
    /// If the vehicle is still outside the tolerance this long after the climb
    /// ends, the hover starts anyway, s. Default 10: a controller with a steady
    /// offset (RGTC's several cm, Table 4) must not hang the mission forever.
    pub settle_timeout_s: f64,
}

impl Default for TakeoffSpec {
    fn default() -> Self {
        Self {
            height_m: 1.0,
            climb_rate_mps: 0.5,
            hover_s: 3.0,
            tolerance_m: 0.05,
            settle_timeout_s: 10.0,
        }
    }
}

/// How the set-point moves from the hover point to the trajectory start.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TransferMode {
    /// Quintic transfer ending on the trajectory's start state (pos, vel, acc);
    /// tracking starts the instant it ends. Default.
    #[default]
    Smooth,
    /// As in the lab: jump the set-point to the trajectory's start point, hold
    /// it `settle_s`, then start tracking (the velocity steps there).
    Step,
}

/// Appendix B phase 1b: "move to a starting point at the same height".
///
/// The transfer ends at the trajectory's start state whatever its height: if
/// that differs from the hover height the transfer climbs or descends too.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TransferSpec {
    /// Smooth (default) or step.
    pub mode: TransferMode,
    /// Smooth-mode duration, s; `None` (default) picks it from the limits below.
    pub duration_s: Option<f64>,
    /// Step mode: hold of the start point before tracking, s. Default 2 (the
    /// step response settles in about that for the paper's gains). Unused in
    /// smooth mode.
    pub settle_s: f64,
    /// Smooth mode, automatic duration: peak speed, m/s. Default 0.5.
    pub max_speed_mps: f64,
    /// Smooth mode, automatic duration: peak acceleration, m/s². Default 0.5.
    pub max_acc_mps2: f64,
    /// Smooth mode, automatic duration: peak heading rate, rad/s. Default 0.5.
    pub max_yaw_rate_radps: f64,
    /// Smooth mode, automatic duration: shortest duration, s. Default 2.
    pub min_duration_s: f64,
}

impl Default for TransferSpec {
    fn default() -> Self {
        let lim = TransferLimits::default();
        Self {
            mode: TransferMode::Smooth,
            duration_s: None,
            settle_s: 2.0,
            max_speed_mps: lim.max_speed_mps,
            max_acc_mps2: lim.max_acc_mps2,
            max_yaw_rate_radps: lim.max_yaw_rate_radps,
            min_duration_s: lim.min_duration_s,
        }
    }
}

impl TransferSpec {
    /// The limits used for the automatic duration.
    pub fn limits(&self) -> TransferLimits {
        TransferLimits {
            max_speed_mps: self.max_speed_mps,
            max_acc_mps2: self.max_acc_mps2,
            max_yaw_rate_radps: self.max_yaw_rate_radps,
            min_duration_s: self.min_duration_s,
        }
    }
}

/// Appendix B phase 2: trajectory tracking.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrackSpec {
    /// The trajectory, sampled at t − t_track_start.
    pub trajectory: TrajectorySpec,
    /// How long to track, s (> 0).
    pub duration_s: f64,
}

/// Appendix B phase 3: predicted landing point, stepwise descent.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LandSpec {
    /// Landing point = p_xy + v_xy·prediction_s at the end of tracking, s.
    /// Default 0.5: roughly the time the position loop takes to stop the
    /// vehicle, so the set-point is about where it would come to rest.
    pub prediction_s: f64,
    /// Height decrement per step, m. Default 0.1.
    pub step_m: f64,
    /// Time between steps, s. Default 1.0 (lets each step settle; 0.1 m/s mean).
    pub step_interval_s: f64,
    /// Last height set-point, m (world z). Default 0 (the floor).
    pub final_height_m: f64,
    /// With the set-point at `final_height_m`, motors go off once z is below
    /// this, m. Default 0.004: a free fall from 4 mm ends at 0.28 m/s, within
    /// the 0.3 m/s touchdown bound (issue 12; 0.02 ended at 0.5-0.55 m/s), and
    /// 4 motion-capture noise widths (1 mm) above the floor.
    pub motors_off_height_m: f64,
}

impl Default for LandSpec {
    fn default() -> Self {
        Self {
            prediction_s: 0.5,
            step_m: 0.1,
            step_interval_s: 1.0,
            final_height_m: 0.0,
            motors_off_height_m: 0.004,
        }
    }
}

/// The landing's rules (shared with `Plan::validate`). The heights
/// may lie below the floor: a last set-point under it presses the vehicle
/// onto the floor so the land detector, not the height cut-off, ends the
/// descent (what `autopilot`'s modes do).
pub(crate) fn validate_land(key: &str, l: &LandSpec) -> Result<(), PlanError> {
    non_negative(&format!("{key}.prediction_s"), l.prediction_s)?;
    positive(&format!("{key}.step_m"), l.step_m)?;
    positive(&format!("{key}.step_interval_s"), l.step_interval_s)?;
    finite(&format!("{key}.final_height_m"), l.final_height_m)?;
    finite(&format!("{key}.motors_off_height_m"), l.motors_off_height_m)?;
    if l.motors_off_height_m <= l.final_height_m {
        // Otherwise a vehicle resting at the final set-point would never
        // satisfy z < motors_off_height_m and only `landed` could end it.
        return Err(PlanError::new(
            format!("{key}.motors_off_height_m"),
            "must be > final_height_m",
            l.motors_off_height_m,
        ));
    }
    Ok(())
}

/// What the vehicle reports at an update.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VehicleObs {
    /// Estimated position, m (world, z up).
    pub pos_m: Vector3<f64>,
    /// Estimated velocity, m/s.
    pub vel_mps: Vector3<f64>,
    /// Touch-down detected (used in Land only).
    pub landed: bool,
}

/// Where the mission is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Phase {
    /// Climb and hover (Appendix B phase 1).
    Takeoff,
    /// Move to the trajectory start (Appendix B phase 1).
    Transfer,
    /// Track the trajectory (Appendix B phase 2).
    Track,
    /// Predicted point, stepwise descent (Appendix B phase 3).
    Land,
    /// Motors off, set-point held (end of Appendix B phase 3).
    Done,
}

impl Phase {
    /// The phase number used in Appendix B: 1, 1, 2, 3, 3.
    pub fn appendix_b_phase(&self) -> u8 {
        match self {
            Self::Takeoff | Self::Transfer => 1,
            Self::Track => 2,
            Self::Land | Self::Done => 3,
        }
    }

    /// Lower-case name, as displayed.
    pub fn name(&self) -> &'static str {
        match self {
            Self::Takeoff => "takeoff",
            Self::Transfer => "transfer",
            Self::Track => "track",
            Self::Land => "land",
            Self::Done => "done",
        }
    }
}

impl fmt::Display for Phase {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}
