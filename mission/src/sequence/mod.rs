//! A mission as a sequence of legs: what an uploaded MAVLink mission, a mode
//! (take-off, land, return) or an Appendix B [`Plan`] becomes.
//!
//! Each leg starts from the set-point the previous leg ended on, so joins are
//! continuous; a leg that has to move the vehicle first flies a [`Transfer`]
//! (quintic, `crate::Transfer`) from there. [`SequenceRunner`] executes the legs in order from
//! [`VehicleObs`] and mission time, with no clocks and no I/O.
//!
//! An Appendix B plan is the three legs `[Takeoff, Track, Land]`
//! ([`Sequence::from_plan`]), flown from rest by [`SequenceRunner::for_plan`].

use crate::flat::{FlatOutput, Trajectory};
use crate::legs::{
    validate_land, LandSpec, Phase, TakeoffSpec, TrackSpec, TransferMode, TransferSpec, VehicleObs,
};
use crate::plan::Plan;
use crate::trajectory::TrajectorySpec;
use crate::transfer::{Transfer, QUINTIC_PEAK_SPEED};
use crate::validate::{finite, non_negative, positive, PlanError};
use nalgebra::Vector3;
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

/// How long after a Goto leg's transfer ends the hold clock starts even if the
/// vehicle is still outside `acceptance_m`, s. The same 10 s as the take-off
/// default `settle_timeout_s`, for the same reason: a controller with a steady
/// offset (RGTC's several cm, Table 4) must not hang the sequence at a
/// waypoint whose acceptance radius is tighter than that offset.
pub const GOTO_ACCEPTANCE_TIMEOUT_S: f64 = 10.0;

/// What [`SequenceRunner::update`] commands.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SequenceCommand {
    /// Reference with feed-forward derivatives.
    pub setpoint: FlatOutput,
    /// Takeoff for a Takeoff leg; Transfer while a Goto, Track or Land leg's
    /// transfer flies; Track while tracking, holding a Goto point or holding
    /// after the last leg; Land during the descent; Done once landed.
    pub phase: Phase,
    /// Index of the leg being flown after this update; `legs.len()` once the
    /// sequence is finished.
    pub leg: usize,
    /// False once a Land leg has finished (Done).
    pub motors_on: bool,
    /// The landing point, once fixed (descent and Done).
    pub landing_point_m: Option<Vector3<f64>>,
    /// The highest leg index completed during this update (several legs can
    /// complete in one update if time jumps), for MISSION_ITEM_REACHED.
    pub reached: Option<usize>,
    /// Every leg is done: landed (Done, motors off) or holding the last
    /// set-point (motors on) for ever.
    pub finished: bool,
}

/// Where the current leg is. `pub(crate)` so the runner tests can check the
/// exact switch instants.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Stage {
    /// The leg begins at `since_s`; resolved into its first stage by the next
    /// update (a predicted-point landing needs that update's observation).
    Begin { since_s: f64 },
    /// Flying the leg's path from `since_s`: the take-off climb, or the
    /// transfer of a Goto, Track or Land leg (quintic, or step jump + settle).
    Transfer { since_s: f64 },
    /// Takeoff and Goto legs: holding the path's end since `since_s` (the path
    /// end); the hold clock started at `hold_since_s` (within tolerance or
    /// timed out) and the leg ends `hold_s` after it.
    Settle {
        since_s: f64,
        hold_since_s: Option<f64>,
    },
    /// Track leg: `trajectory.sample(t − since_s)`.
    Track { since_s: f64 },
    /// Land leg: stepwise descent at `point_m` from height `point_m.z`, steps
    /// timed from `since_s`.
    Land {
        since_s: f64,
        point_m: Vector3<f64>,
        yaw_rad: f64,
    },
    /// Landed, motors off, `setpoint` held; the sequence is finished.
    Done {
        setpoint: FlatOutput,
        point_m: Vector3<f64>,
    },
    /// The last leg was not a landing: `setpoint` held for ever, motors on.
    Hold { setpoint: FlatOutput },
}

/// How a leg moves its set-point from where the leg starts to where it holds.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Path {
    /// C² quintic ([`Transfer`]); its end state is returned exactly at t ≥ T.
    Quintic(Transfer),
    /// The lab's way: the set-point jumps to `to` (held, zero derivatives) and
    /// the path "lasts" `settle_s` so the vehicle can catch up.
    Step { to: FlatOutput, settle_s: f64 },
}

impl Path {
    /// The path for `spec` from `from` to `to`; errors get `key.` in front
    /// (`legs[1].` + `transfer.max_speed_mps`).
    fn new(
        key: &str,
        spec: &TransferSpec,
        from: &FlatOutput,
        to: &FlatOutput,
    ) -> Result<Self, PlanError> {
        match spec.mode {
            TransferMode::Step => Ok(Self::Step {
                to: *to,
                settle_s: spec.settle_s,
            }),
            TransferMode::Smooth => match spec.duration_s {
                Some(d) => Transfer::new(from, to, d),
                None => Transfer::with_limits(from, to, &spec.limits()),
            }
            .map(Self::Quintic)
            .map_err(|e| PlanError {
                key: format!("{key}.{}", e.key),
                ..e
            }),
        }
    }

    fn duration_s(&self) -> f64 {
        match self {
            Self::Quintic(tr) => tr.duration_s(),
            Self::Step { settle_s, .. } => *settle_s,
        }
    }

    /// The set-point `t_s` after the path starts.
    fn sample(&self, t_s: f64) -> FlatOutput {
        match self {
            Self::Quintic(tr) => tr.sample(t_s),
            Self::Step { to, .. } => FlatOutput::hold(to.pos_m, to.yaw_rad),
        }
    }

    /// What the path ends on (and what a Settle stage holds).
    fn end(&self) -> FlatOutput {
        match self {
            Self::Quintic(tr) => tr.end(),
            Self::Step { to, .. } => FlatOutput::hold(to.pos_m, to.yaw_rad),
        }
    }
}

/// A leg made concrete from its start set-point. Every leg's start is known
/// at [`SequenceRunner::new`] (each leg ends on a set-point fixed by its data,
/// and only the last leg may be a landing, whose point depends on the
/// vehicle), so all paths are built, and all their errors reported, up front.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Compiled {
    /// The set-point the leg starts from (the previous leg's end).
    start: FlatOutput,
    /// The set-point the leg ends on (unused for a landing).
    end: FlatOutput,
    kind: Kind,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Kind {
    /// Takeoff and Goto: path, then hold its end until within `tolerance_m`
    /// (or `timeout_s` after the path end), then `hold_s` more.
    Settle {
        path: Path,
        tolerance_m: f64,
        timeout_s: f64,
        hold_s: f64,
    },
    /// Transfer to the trajectory start, then track it for `duration_s`.
    Track {
        path: Path,
        trajectory: TrajectorySpec,
        duration_s: f64,
    },
    /// Optional approach to a given point, then the stepwise descent.
    Land {
        spec: LandSpec,
        approach: Option<Path>,
    },
}

impl Kind {
    fn path(&self) -> Option<&Path> {
        match self {
            Self::Settle { path, .. } | Self::Track { path, .. } => Some(path),
            Self::Land { approach, .. } => approach.as_ref(),
        }
    }
}

/// Runs a [`Sequence`].
///
/// Per leg (each starting from the set-point the previous one ended on):
/// - **Takeoff**: the quintic climb of peak speed `climb_rate_mps`, T =
///   1.875·|Δh|/rate, to (x₀, y₀, `height_m`) with the start heading (no climb
///   if Δh = 0; a height below the start descends), then the hover: its clock
///   starts at the first update after the climb with |p − p_hover| ≤
///   `tolerance_m`, or `settle_timeout_s` after the climb end, and the leg ends
///   `hover_s` after that. Phase Takeoff throughout.
/// - **Goto**: the transfer (phase Transfer) to the point, then the same hold
///   logic with `acceptance_m` and [`GOTO_ACCEPTANCE_TIMEOUT_S`] (phase Track).
///   In step mode the set-point jumps and the transfer lasts `settle_s`.
/// - **Track**: the transfer to the trajectory's start state (quintic, or jump
///   and hold `settle_s`), then `trajectory.sample(t − t_track)` for
///   `duration_s`; the leg ends on the trajectory's last sample.
/// - **Land**: with `point_xy_m`, a transfer at the start height to that xy
///   (phase Transfer), then the descent from the transfer's end; without, the
///   point is fixed at the first update in the leg from the observation,
///   (p_xy + v_xy·`prediction_s`, p_z), or from the leg-start set-point if the
///   observation is not finite, and the descent is timed from that update. The
///   height set-point drops by `step_m` every `step_interval_s` to
///   `final_height_m`; Done (motors off) when `obs.landed`, or when the height
///   set-point is final and z < `motors_off_height_m`.
/// - After the last leg, unless it landed, the last set-point is held (zero
///   derivatives: the end of a moving trajectory stops there) with the motors
///   on and `finished` set. An empty sequence is finished at once, holding
///   `start`.
///
/// Leg and stage changes happen inside `update` at their computed instants
/// (path ends, hold ends, track end), so the next leg's clock does not pick up
/// the update grid; the observation-triggered ones (hold clock start, landing
/// point, touch-down) at the update that saw them. One update can pass
/// several changes if time jumps. Times that go backwards or are not finite
/// are replaced by the last good time.
#[derive(Debug, Clone)]
pub struct SequenceRunner {
    seq: Sequence,
    legs: Vec<Compiled>,
    pub(crate) leg: usize,
    pub(crate) stage: Stage,
    pub(crate) last_t_s: f64,
}

/// Most stage changes one leg can make in one update (Begin → Transfer →
/// Settle → hold clock → next leg): with one more per sequence this bounds the
/// loop in `update` however far time jumps.
const MAX_STAGES_PER_LEG: usize = 4;

/// The most samples [`SequenceRunner::visit_planned`] takes of one path or
/// track (a 10,000 s track at 20 Hz).
pub const MAX_PLANNED_SAMPLES: usize = 200_000;

/// A sequence key (`legs[1].transfer.max_speed_mps`) as the plan's mission
/// file spells it (`plan.transfer.max_speed_mps`), so errors read the same
/// whichever layer found them. The legs are those of [`Sequence::from_plan`].
fn plan_key(e: PlanError) -> PlanError {
    const LEG_TO_PLAN: [(&str, &str); 5] = [
        ("legs[0].", "plan.takeoff."),
        ("legs[1].transfer.", "plan.transfer."),
        ("legs[1].track.", "plan.track."),
        ("legs[2].spec.", "plan.land."),
        ("legs[2].transfer.", "plan.transfer."),
    ];
    let key = LEG_TO_PLAN
        .iter()
        .find_map(|(leg, plan)| e.key.strip_prefix(leg).map(|rest| format!("{plan}{rest}")))
        .unwrap_or_else(|| e.key.clone());
    PlanError { key, ..e }
}

/// Slack on top of a sequence's planned time in [`SequenceRunner::time_limit_s`], s:
/// two minutes covers every settle timeout and a landing from the 3 m fence.
pub const TIME_LIMIT_SLACK_S: f64 = 120.0;

impl SequenceRunner {
    /// Validate every leg (errors name the leg: `legs[2].hold_s`,
    /// `legs[1].track.duration_s`), build every leg's path and start leg 0 at
    /// `t0_s` from `start` (the vehicle's hold set-point, usually its position
    /// with zero derivatives).
    pub fn new(seq: Sequence, start: FlatOutput, t0_s: f64) -> Result<Self, PlanError> {
        if !start.is_finite() {
            return Err(PlanError::new("start", "must be finite", f64::NAN));
        }
        finite("t0_s", t0_s)?;
        let mut legs = Vec::with_capacity(seq.legs.len());
        let mut from = start;
        for (i, leg) in seq.legs.iter().enumerate() {
            let key = format!("legs[{i}]");
            validate_leg(&key, leg)?;
            if matches!(leg, Leg::Land { .. }) && i + 1 < seq.legs.len() {
                return Err(PlanError::new(
                    key,
                    "must be the last leg (motors are off once landed); legs after it",
                    (seq.legs.len() - i - 1) as f64,
                ));
            }
            let c = compile(&key, leg, &from)?;
            from = c.end;
            legs.push(c);
        }
        let stage = if legs.is_empty() {
            Stage::Hold {
                setpoint: FlatOutput::hold(start.pos_m, start.yaw_rad),
            }
        } else {
            Stage::Begin { since_s: t0_s }
        };
        Ok(Self {
            seq,
            legs,
            leg: 0,
            stage,
            last_t_s: t0_s,
        })
    }

    /// The Appendix B `plan` flown from rest at `start_pos_m` with heading
    /// `start_yaw_rad`: [`Sequence::from_plan`] started at t = 0. Validates the
    /// plan ([`Plan::validate`]); errors name the key as the mission file
    /// spells it (`plan.transfer.max_speed_mps`), whichever layer found them.
    pub fn for_plan(
        plan: &Plan,
        start_pos_m: Vector3<f64>,
        start_yaw_rad: f64,
    ) -> Result<Self, PlanError> {
        plan.validate(&start_pos_m)?;
        finite("start_yaw_rad", start_yaw_rad)?;
        let start = FlatOutput::hold(start_pos_m, start_yaw_rad);
        Self::new(Sequence::from_plan(plan), start, 0.0).map_err(plan_key)
    }

    /// A generous bound on how long the sequence runs, s from its start: every
    /// path, track, hover and finite hold as planned, one settle timeout per
    /// settling leg, the stepwise descents from the highest planned point,
    /// plus [`TIME_LIMIT_SLACK_S`]. A flight still running then has hung.
    pub fn time_limit_s(&self) -> f64 {
        let top = self
            .legs
            .iter()
            .map(|c| c.end.pos_m.z.max(c.start.pos_m.z))
            .fold(0.0_f64, f64::max);
        let planned: f64 = self
            .legs
            .iter()
            .map(|c| {
                let path = c.kind.path().map_or(0.0, |p| p.duration_s());
                path + match &c.kind {
                    Kind::Settle {
                        timeout_s, hold_s, ..
                    } => timeout_s + if hold_s.is_finite() { *hold_s } else { 0.0 },
                    Kind::Track { duration_s, .. } => *duration_s,
                    Kind::Land { spec, .. } => {
                        ((top - spec.final_height_m).max(0.0) / spec.step_m).ceil()
                            * spec.step_interval_s
                    }
                }
            })
            .sum();
        planned + TIME_LIMIT_SLACK_S
    }

    /// Every set-point position the legs' paths and tracks pass through,
    /// sampled every `dt_s` (at most [`MAX_PLANNED_SAMPLES`] per path or
    /// track, ends included), in flight order: `visit(leg, what, t, pos)`
    /// where `what` is "transfer" or "trajectory" and `t` the time into it.
    /// Stops at the first `Err` and returns it. For up-front checks such as
    /// the geofence: the transfers are what the runner will fly, built from
    /// each leg's planned start, so a transfer that swings out (an orbit's
    /// exit) is seen before take-off. Landing descents are vertical and not
    /// visited.
    pub fn visit_planned<E>(
        &self,
        dt_s: f64,
        mut visit: impl FnMut(usize, &'static str, f64, &Vector3<f64>) -> Result<(), E>,
    ) -> Result<(), E> {
        let dt = if dt_s.is_finite() && dt_s > 0.0 {
            dt_s
        } else {
            0.05
        };
        let mut each =
            |leg: usize, what: &'static str, dur: f64, f: &dyn Fn(f64) -> Vector3<f64>| {
                let n = if dur.is_finite() && dur > 0.0 {
                    ((dur / dt).ceil() as usize).clamp(1, MAX_PLANNED_SAMPLES)
                } else {
                    0
                };
                for k in 0..=n {
                    let t = if n == 0 {
                        0.0
                    } else {
                        dur * k as f64 / n as f64
                    };
                    visit(leg, what, t, &f(t))?;
                }
                Ok(())
            };
        for (i, c) in self.legs.iter().enumerate() {
            if let Some(path) = c.kind.path() {
                each(i, "transfer", path.duration_s(), &|t| path.sample(t).pos_m)?;
            }
            if let Kind::Track {
                trajectory,
                duration_s,
                ..
            } = &c.kind
            {
                each(i, "trajectory", *duration_s, &|t| {
                    trajectory.sample(t).pos_m
                })?;
            }
        }
        Ok(())
    }

    /// Advance to time `t_s` (same clock as `t0_s`, non-decreasing) given the
    /// observation, and return the command.
    pub fn update(&mut self, t_s: f64, obs: &VehicleObs) -> SequenceCommand {
        let t = if t_s.is_finite() && t_s > self.last_t_s {
            t_s
        } else {
            self.last_t_s
        };
        self.last_t_s = t;
        let mut reached = None;
        for _ in 0..MAX_STAGES_PER_LEG * (self.legs.len() + 1) {
            match self.next_stage(t, obs) {
                Some((stage, leg_done)) => {
                    if leg_done {
                        reached = Some(self.leg);
                        self.leg += 1;
                    }
                    self.stage = stage;
                }
                None => break,
            }
        }
        let finished = self.leg >= self.legs.len();
        SequenceCommand {
            setpoint: self.setpoint_in(self.leg, &self.stage, t),
            phase: self.phase(),
            leg: self.leg,
            motors_on: !matches!(self.stage, Stage::Done { .. }),
            landing_point_m: self.landing_point_m(),
            reached,
            finished,
        }
    }

    /// Index of the leg being flown; `legs.len()` once finished.
    pub fn leg_index(&self) -> usize {
        self.leg
    }

    /// Current phase (see [`SequenceCommand::phase`]).
    pub fn phase(&self) -> Phase {
        let takeoff = matches!(self.seq.legs.get(self.leg), Some(Leg::Takeoff(_)));
        match self.stage {
            Stage::Begin { .. } => match self.legs.get(self.leg).map(|c| &c.kind) {
                Some(Kind::Land { approach: None, .. }) => Phase::Land,
                _ if takeoff => Phase::Takeoff,
                _ => Phase::Transfer,
            },
            Stage::Transfer { .. } if takeoff => Phase::Takeoff,
            Stage::Transfer { .. } => Phase::Transfer,
            Stage::Settle { .. } if takeoff => Phase::Takeoff,
            Stage::Settle { .. } | Stage::Track { .. } | Stage::Hold { .. } => Phase::Track,
            Stage::Land { .. } => Phase::Land,
            Stage::Done { .. } => Phase::Done,
        }
    }

    /// The landing point, once fixed: from the start of the descent (for a
    /// predicted point, the first update in the Land leg) and in Done.
    pub fn landing_point_m(&self) -> Option<Vector3<f64>> {
        match self.stage {
            Stage::Land { point_m, .. } | Stage::Done { point_m, .. } => Some(point_m),
            _ => None,
        }
    }

    /// The sequence being run.
    pub fn sequence(&self) -> &Sequence {
        &self.seq
    }

    /// Duration of leg `leg`'s path (climb or transfer: the quintic's, or
    /// `settle_s` in step mode), s; `None` for a leg without one.
    pub fn path_duration_s(&self, leg: usize) -> Option<f64> {
        self.legs
            .get(leg)
            .and_then(|c| c.kind.path())
            .map(Path::duration_s)
    }

    /// The stage after `self.stage` at time `t` and whether it completes the
    /// current leg, if anything changes.
    fn next_stage(&self, t: f64, obs: &VehicleObs) -> Option<(Stage, bool)> {
        let leg = self.legs.get(self.leg)?;
        match (self.stage, &leg.kind) {
            // The point comes from this update's observation, so the descent
            // is timed from this update (not from the leg's computed start).
            (
                Stage::Begin { .. },
                Kind::Land {
                    spec,
                    approach: None,
                },
            ) => Some((
                Stage::Land {
                    since_s: t,
                    point_m: predicted_point(spec, obs, &leg.start),
                    yaw_rad: leg.start.yaw_rad,
                },
                false,
            )),
            (Stage::Begin { since_s }, _) => Some((Stage::Transfer { since_s }, false)),
            (Stage::Transfer { since_s }, kind) => {
                let path = kind.path()?;
                let end = since_s + path.duration_s();
                if t < end {
                    return None;
                }
                let stage = match kind {
                    Kind::Settle { .. } => Stage::Settle {
                        since_s: end,
                        hold_since_s: None,
                    },
                    Kind::Track { .. } => Stage::Track { since_s: end },
                    Kind::Land { .. } => {
                        let p = path.end();
                        Stage::Land {
                            since_s: end,
                            point_m: p.pos_m,
                            yaw_rad: p.yaw_rad,
                        }
                    }
                };
                Some((stage, false))
            }
            (
                Stage::Settle {
                    since_s,
                    hold_since_s: None,
                },
                Kind::Settle {
                    path,
                    tolerance_m,
                    timeout_s,
                    ..
                },
            ) => {
                let within = (obs.pos_m - path.end().pos_m).norm() <= *tolerance_m;
                let timed_out = t >= since_s + timeout_s;
                (within || timed_out).then_some((
                    Stage::Settle {
                        since_s,
                        hold_since_s: Some(t),
                    },
                    false,
                ))
            }
            (
                Stage::Settle {
                    hold_since_s: Some(h),
                    ..
                },
                Kind::Settle { hold_s, .. },
            ) => {
                // hold_s = ∞: end = ∞ and t (finite) never reaches it.
                let end = h + hold_s;
                (t >= end).then(|| self.leg_done(leg, end))
            }
            (Stage::Track { since_s }, Kind::Track { duration_s, .. }) => {
                let end = since_s + duration_s;
                (t >= end).then(|| self.leg_done(leg, end))
            }
            (
                Stage::Land {
                    since_s, point_m, ..
                },
                Kind::Land { spec, .. },
            ) => {
                let (_, at_final) = land_height(spec, since_s, point_m.z, t);
                let low = at_final && obs.pos_m.z < spec.motors_off_height_m;
                (obs.landed || low).then(|| {
                    let setpoint = self.setpoint_in(self.leg, &self.stage, t);
                    (Stage::Done { setpoint, point_m }, true)
                })
            }
            _ => None,
        }
    }

    /// The stage after the current leg, `leg`, ends at `end_s`: the next leg
    /// begins then, or the sequence holds `leg`'s end.
    fn leg_done(&self, leg: &Compiled, end_s: f64) -> (Stage, bool) {
        let stage = if self.leg + 1 < self.legs.len() {
            Stage::Begin { since_s: end_s }
        } else {
            Stage::Hold {
                setpoint: FlatOutput::hold(leg.end.pos_m, leg.end.yaw_rad),
            }
        };
        (stage, true)
    }

    /// The set-point of `stage` of leg `leg` at time `t`.
    pub(crate) fn setpoint_in(&self, leg: usize, stage: &Stage, t: f64) -> FlatOutput {
        let Some(c) = self.legs.get(leg) else {
            return match *stage {
                Stage::Done { setpoint, .. } | Stage::Hold { setpoint } => setpoint,
                // Unreachable (only Done and Hold outlive the last leg); the
                // last leg's end is the safest answer.
                _ => self.legs.last().map_or(FlatOutput::default(), |c| c.end),
            };
        };
        match (*stage, &c.kind) {
            (Stage::Transfer { since_s }, kind) => match kind.path() {
                Some(p) => p.sample(t - since_s),
                None => c.start,
            },
            (Stage::Settle { .. }, Kind::Settle { path, .. }) => path.end(),
            (Stage::Track { since_s }, Kind::Track { trajectory, .. }) => {
                trajectory.sample(t - since_s)
            }
            (
                Stage::Land {
                    since_s,
                    point_m,
                    yaw_rad,
                },
                Kind::Land { spec, .. },
            ) => {
                let (z, _) = land_height(spec, since_s, point_m.z, t);
                FlatOutput::hold(Vector3::new(point_m.x, point_m.y, z), yaw_rad)
            }
            (Stage::Done { setpoint, .. } | Stage::Hold { setpoint }, _) => setpoint,
            // Begin, and stage/kind pairs that cannot occur: the leg start.
            _ => c.start,
        }
    }
}

/// Height set-point in the descent and whether it has reached the final
/// height: z = max(z₀ − k·step, z_final), k = ⌊(t − t_land)/interval⌋.
fn land_height(spec: &LandSpec, since_s: f64, start_height_m: f64, t: f64) -> (f64, bool) {
    let k = ((t - since_s) / spec.step_interval_s).floor().max(0.0);
    let z = start_height_m - k * spec.step_m;
    (z.max(spec.final_height_m), z <= spec.final_height_m)
}

/// (p_xy + v_xy·T_p, p_z) from `obs`, or from the set-point `last` if the
/// observation (or the result) is not finite; the height is raised to
/// `final_height_m` if below it.
fn predicted_point(spec: &LandSpec, obs: &VehicleObs, last: &FlatOutput) -> Vector3<f64> {
    let tp = spec.prediction_s;
    let predict = |p: &Vector3<f64>, v: &Vector3<f64>| {
        Vector3::new(p.x + v.x * tp, p.y + v.y * tp, p.z.max(spec.final_height_m))
    };
    let from_obs = predict(&obs.pos_m, &obs.vel_mps);
    if from_obs.iter().all(|x| x.is_finite()) {
        from_obs
    } else {
        predict(&last.pos_m, &last.vel_mps)
    }
}

/// Leg `leg` flown from the set-point `from`: its path and end set-point.
/// Takes validated legs.
fn compile(key: &str, leg: &Leg, from: &FlatOutput) -> Result<Compiled, PlanError> {
    let (kind, end) = match leg {
        Leg::Takeoff(spec) => {
            let hover = FlatOutput::hold(
                Vector3::new(from.pos_m.x, from.pos_m.y, spec.height_m),
                from.yaw_rad,
            );
            // Peak speed of a rest-to-rest quintic is 1.875·Δh/T (transfer docs).
            let climb_s =
                QUINTIC_PEAK_SPEED * (spec.height_m - from.pos_m.z).abs() / spec.climb_rate_mps;
            let path = if climb_s > 0.0 {
                Path::Quintic(Transfer::new(from, &hover, climb_s).map_err(|e| PlanError {
                    key: format!("{key}.climb_rate_mps"),
                    ..e
                })?)
            } else {
                // Already at the height: nothing to climb.
                Path::Step {
                    to: hover,
                    settle_s: 0.0,
                }
            };
            let kind = Kind::Settle {
                path,
                tolerance_m: spec.tolerance_m,
                timeout_s: spec.settle_timeout_s,
                hold_s: spec.hover_s,
            };
            (kind, hover)
        }
        Leg::Goto {
            pos_m,
            yaw_rad,
            hold_s,
            acceptance_m,
            transfer,
        } => {
            let keep = |want: f64, have: f64| if want.is_nan() { have } else { want };
            let target = FlatOutput::hold(
                Vector3::from_fn(|k, _| keep(pos_m[k], from.pos_m[k])),
                keep(*yaw_rad, from.yaw_rad),
            );
            let kind = Kind::Settle {
                path: Path::new(key, transfer, from, &target)?,
                tolerance_m: *acceptance_m,
                timeout_s: GOTO_ACCEPTANCE_TIMEOUT_S,
                hold_s: *hold_s,
            };
            (kind, target)
        }
        Leg::Track { transfer, track } => {
            let kind = Kind::Track {
                path: Path::new(key, transfer, from, &track.trajectory.start())?,
                trajectory: track.trajectory,
                duration_s: track.duration_s,
            };
            (kind, track.trajectory.sample(track.duration_s))
        }
        Leg::Land {
            spec,
            point_xy_m,
            transfer,
        } => {
            let approach = match point_xy_m {
                Some([x, y]) => {
                    let to = FlatOutput::hold(
                        Vector3::new(*x, *y, from.pos_m.z.max(spec.final_height_m)),
                        from.yaw_rad,
                    );
                    Some(Path::new(key, transfer, from, &to)?)
                }
                None => None,
            };
            (
                Kind::Land {
                    spec: *spec,
                    approach,
                },
                *from,
            )
        }
    };
    if !end.is_finite() {
        return Err(PlanError::new(
            key,
            "ends on a set-point that is not finite",
            f64::NAN,
        ));
    }
    Ok(Compiled {
        start: *from,
        end,
        kind,
    })
}

/// Check every value of `leg`; errors name `key.field` as the leg serializes
/// (`legs[0].height_m`, `legs[1].transfer.max_speed_mps`, `legs[2].spec.step_m`).
fn validate_leg(key: &str, leg: &Leg) -> Result<(), PlanError> {
    match leg {
        Leg::Takeoff(spec) => validate_takeoff(key, spec),
        Leg::Goto {
            pos_m,
            yaw_rad,
            hold_s,
            acceptance_m,
            transfer,
        } => {
            const NAN_KEEPS: &str = "must be finite, or NaN to keep the leg start's";
            for (k, x) in pos_m.iter().enumerate() {
                if x.is_infinite() {
                    return Err(PlanError::new(format!("{key}.pos_m[{k}]"), NAN_KEEPS, *x));
                }
            }
            if yaw_rad.is_infinite() {
                return Err(PlanError::new(
                    format!("{key}.yaw_rad"),
                    NAN_KEEPS,
                    *yaw_rad,
                ));
            }
            // +∞ is allowed: hold for ever.
            if hold_s.is_nan() || *hold_s < 0.0 {
                return Err(PlanError::new(
                    format!("{key}.hold_s"),
                    "must be >= 0 (inf = hold for ever)",
                    *hold_s,
                ));
            }
            positive(&format!("{key}.acceptance_m"), *acceptance_m)?;
            validate_transfer(&format!("{key}.transfer"), transfer)
        }
        Leg::Track { transfer, track } => {
            validate_transfer(&format!("{key}.transfer"), transfer)?;
            validate_track(&format!("{key}.track"), track)
        }
        Leg::Land {
            spec,
            point_xy_m,
            transfer,
        } => {
            validate_land(&format!("{key}.spec"), spec)?;
            if let Some(p) = point_xy_m {
                for (k, x) in p.iter().enumerate() {
                    finite(&format!("{key}.point_xy_m[{k}]"), *x)?;
                }
            }
            validate_transfer(&format!("{key}.transfer"), transfer)
        }
    }
}

// The four checks below are the rules of `Plan::validate` per part, without
// the plan-level ones (take-off above the start), under any key prefix.

fn validate_takeoff(key: &str, t: &TakeoffSpec) -> Result<(), PlanError> {
    non_negative(&format!("{key}.height_m"), t.height_m)?;
    positive(&format!("{key}.climb_rate_mps"), t.climb_rate_mps)?;
    non_negative(&format!("{key}.hover_s"), t.hover_s)?;
    positive(&format!("{key}.tolerance_m"), t.tolerance_m)?;
    non_negative(&format!("{key}.settle_timeout_s"), t.settle_timeout_s)
}

fn validate_transfer(key: &str, tr: &TransferSpec) -> Result<(), PlanError> {
    if let Some(d) = tr.duration_s {
        positive(&format!("{key}.duration_s"), d)?;
    }
    non_negative(&format!("{key}.settle_s"), tr.settle_s)?;
    positive(&format!("{key}.max_speed_mps"), tr.max_speed_mps)?;
    positive(&format!("{key}.max_acc_mps2"), tr.max_acc_mps2)?;
    positive(&format!("{key}.max_yaw_rate_radps"), tr.max_yaw_rate_radps)?;
    positive(&format!("{key}.min_duration_s"), tr.min_duration_s)
}

fn validate_track(key: &str, track: &TrackSpec) -> Result<(), PlanError> {
    positive(&format!("{key}.duration_s"), track.duration_s)?;
    let traj_key = format!("{key}.trajectory");
    track.trajectory.validate(&traj_key)?;
    if !track.trajectory.start().is_finite() {
        return Err(PlanError::new(
            traj_key,
            "start state must be finite",
            f64::NAN,
        ));
    }
    Ok(())
}

#[cfg(test)]
mod plan_tests;
