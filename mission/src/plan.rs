//! The Appendix B mission as data.
//!
//! "The experiments consist of three phases. In the first phase, the quadrotor
//! is commanded to hover at a height above the starting position, then
//! commanded to move to a starting point at the same height. The second phase
//! consists of trajectory tracking. During the third phase [...] a predicted
//! position is calculated based on the quadrotor position and velocity at the
//! end of the second phase and commanded as a set-point. The desired height is
//! decreased in steps until the quadrotor can be powered down safely."
//!
//! [`Plan`] holds one spec per part: [`TakeoffSpec`] and [`TransferSpec`]
//! (Appendix B phase 1), [`TrackSpec`] (phase 2), [`LandSpec`] (phase 3).
//! [`crate::sequence::SequenceRunner::for_plan`] flies it. All heights are absolute world z
//! (z up); the floor is where the vehicle starts (usually z = 0).

use crate::legs::validate_land;
pub use crate::legs::{LandSpec, Phase, TakeoffSpec, TrackSpec, TransferMode, TransferSpec};
use crate::validate::{non_negative, positive, PlanError};
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

/// A whole mission plan. `track` is required; the other parts default.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Plan {
    /// Climb and hover above the start.
    #[serde(default)]
    pub takeoff: TakeoffSpec,
    /// Move from the hover point to the trajectory's start.
    #[serde(default)]
    pub transfer: TransferSpec,
    /// The trajectory to track.
    pub track: TrackSpec,
    /// Predicted-point, stepwise landing.
    #[serde(default)]
    pub land: LandSpec,
}

impl Plan {
    /// Check every value; `start_m` is where the vehicle sits. Errors name the
    /// key as in a mission file (`plan.track.duration_s`).
    pub fn validate(&self, start_m: &Vector3<f64>) -> Result<(), PlanError> {
        for (i, x) in start_m.iter().enumerate() {
            if !x.is_finite() {
                return Err(PlanError::new(
                    format!("start_m[{i}]"),
                    "must be finite",
                    *x,
                ));
            }
        }
        let t = &self.takeoff;
        non_negative("plan.takeoff.height_m", t.height_m)?;
        if t.height_m <= start_m.z {
            return Err(PlanError::new(
                "plan.takeoff.height_m",
                "must be above the start height start_m[2]",
                t.height_m,
            ));
        }
        positive("plan.takeoff.climb_rate_mps", t.climb_rate_mps)?;
        non_negative("plan.takeoff.hover_s", t.hover_s)?;
        positive("plan.takeoff.tolerance_m", t.tolerance_m)?;
        non_negative("plan.takeoff.settle_timeout_s", t.settle_timeout_s)?;

        let tr = &self.transfer;
        if let Some(d) = tr.duration_s {
            positive("plan.transfer.duration_s", d)?;
        }
        non_negative("plan.transfer.settle_s", tr.settle_s)?;
        positive("plan.transfer.max_speed_mps", tr.max_speed_mps)?;
        positive("plan.transfer.max_acc_mps2", tr.max_acc_mps2)?;
        positive("plan.transfer.max_yaw_rate_radps", tr.max_yaw_rate_radps)?;
        positive("plan.transfer.min_duration_s", tr.min_duration_s)?;

        positive("plan.track.duration_s", self.track.duration_s)?;
        self.track.trajectory.validate("plan.track.trajectory")?;
        if !crate::flat::Trajectory::sample(&self.track.trajectory, 0.0).is_finite() {
            return Err(PlanError::new(
                "plan.track.trajectory",
                "start state must be finite",
                f64::NAN,
            ));
        }

        validate_land("plan.land", &self.land)?;
        Ok(())
    }
}
