//! A mission as a sequence of legs: what an uploaded MAVLink mission, a mode
//! (take-off, land, return) or an Appendix B [`Plan`] becomes.
//!
//! Each leg starts from the set-point the previous leg ended on, so joins are
//! continuous; a leg that has to move the vehicle first flies a [`Transfer`]
//! (quintic, `crate::Transfer`) from there. [`SequenceRunner`] executes the legs in order from
//! [`VehicleObs`] and mission time, with no clocks and no I/O.
//!
//! An Appendix B plan is the three legs `[Takeoff, Track, Land]`
//! ([`Sequence::from_plan`]), and [`crate::MissionRunner`] runs exactly that.

use crate::plan::{LandSpec, Plan, TakeoffSpec, TrackSpec, TransferSpec};
use serde::{Deserialize, Serialize};

/// One leg.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "leg", rename_all = "snake_case")]
pub enum Leg {
    /// Appendix B phase 1a: climb from where the leg starts to
    /// `spec.height_m` (absolute world z) above the same xy, then hover there
    /// (tolerance, hover time and settle timeout as in [`TakeoffSpec`]).
    Takeoff(TakeoffSpec),
    /// Fly to a point and hold it: a `Transfer` with `transfer`'s limits to
    /// `pos_m` (a NaN component keeps that coordinate of the leg's start) and
    /// heading `yaw_rad` (NaN keeps the heading), then hold until the vehicle
    /// has been within `acceptance_m` of the point for `hold_s` (f64::INFINITY
    /// = hold forever: the sequence never ends there).
    Goto {
        pos_m: [f64; 3],
        yaw_rad: f64,
        hold_s: f64,
        acceptance_m: f64,
        transfer: TransferSpec,
    },
    /// Appendix B phases 1b-2: transfer to the trajectory's start state, then
    /// track it for `track.duration_s`.
    Track {
        transfer: TransferSpec,
        track: TrackSpec,
    },
    /// Appendix B phase 3: predicted-point, stepwise landing, then motors off.
    /// With `point_xy_m` the vehicle first flies there (at its height, with
    /// `transfer`'s limits) and lands on it; without it, it lands at the
    /// predicted point p_xy + v_xy·prediction_s.
    Land {
        spec: LandSpec,
        point_xy_m: Option<[f64; 2]>,
        transfer: TransferSpec,
    },
}

/// Legs flown in order. A sequence whose last leg is not a landing ends
/// holding the last set-point (PX4 loiters after the last waypoint).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Sequence {
    pub legs: Vec<Leg>,
}

impl Sequence {
    /// The Appendix B plan: `[Takeoff, Track, Land]`.
    pub fn from_plan(plan: &Plan) -> Self {
        Self {
            legs: vec![
                Leg::Takeoff(plan.takeoff),
                Leg::Track {
                    transfer: plan.transfer,
                    track: plan.track,
                },
                Leg::Land {
                    spec: plan.land,
                    point_xy_m: None,
                    transfer: plan.transfer,
                },
            ],
        }
    }
}
