//! Flying a mission file, and the flight report, shared by the in-process
//! runner and the two-process MAVLink flight.
//!
//! [`Flight`] hands the file's mission to the ground-station [`Commander`]
//! and reads back each tick's set-point, phase, motor state and integrator
//! hold: one state machine for every route. [`Recorder`]
//! turns (time, phase, set-point, ground truth) rows into per-phase errors and the
//! touchdown distance from the predicted landing point.

use crate::analysis::stats::{ErrorStats, ErrorSummary};
use crate::commander::{Commander, CommanderConfig, MissionPlan, MissionState, Refusal, Request};
use crate::control::VehicleState;
use crate::modes::FlightMode;
use mission::items::ItemContext;
use mission::{FlatOutput, Mission, Phase, Sequence, SequenceRunner};
use qball::{Mat3, Vec3};
use serde::Serialize;

/// A mission phase's log code ([`crate::phase::FlightPhase::code`]).
pub fn phase_code(p: Phase) -> f64 {
    f64::from(crate::phase::FlightPhase::from(p).code())
}

/// Why a flight could not start.
#[derive(Debug, thiserror::Error)]
pub enum FlightError {
    #[error("mission plan: {0}")]
    Plan(String),
}

/// What the mission asks for at one tick.
#[derive(Debug, Clone, Copy)]
pub struct FlightCommand {
    pub setpoint: FlatOutput,
    pub phase: Phase,
    pub motors_on: bool,
    /// The vehicle is on the floor: hold the controller's integrators at zero.
    pub hold_integrators: bool,
    /// Motion capture lost in flight: fly the commander's blind descent.
    pub descend_blind: bool,
    /// The vehicle's mode as the commander reports it.
    pub mode: FlightMode,
    /// The flight is over: the motors went off after they had run (landed,
    /// or a failsafe disarmed the vehicle). `completed` says which.
    pub done: bool,
    /// The mission ran to its end and landed.
    pub completed: bool,
}

/// One mission flown from the floor by the ground-station [`Commander`],
/// exactly as a ground station flies an uploaded mission: the file's
/// [`Sequence`] is set as the mission, the vehicle is armed in MISSION at
/// t = 0, and from then on the commander's land detector, integrator hold,
/// failsafes and the [`mission::SequenceRunner`] decide each set-point. `fly`,
/// `fly-inprocess` and the served vehicle therefore share one state machine.
pub struct Flight {
    commander: Commander,
    start_pos_m: Vec3,
    start_yaw_rad: f64,
    /// Fixed when the landing leg starts (kept after the runner is gone).
    landing_point_m: Option<Vec3>,
    /// The last command while the motors ran: held once they are off, so the
    /// log shows the set-point the landing ended on.
    last: Option<FlightCommand>,
    /// Generous time limit, s: every leg as planned plus two minutes.
    pub time_limit_s: f64,
}

impl Flight {
    /// The mission `mission` (either form), with the commander's settings `cfg`.
    pub fn new(mission: &Mission, cfg: CommanderConfig) -> Result<Self, FlightError> {
        let start = Vec3::from(mission.start_m());
        let rest = Vec3::new(start.x, start.y, 0.0);
        let yaw = mission.start_yaw_rad();
        let plan_err = |e: mission::PlanError| FlightError::Plan(e.to_string());
        let (sequence, leg_items, item_count) = match mission {
            Mission::Plan(file) => {
                // The plan runner validates the file with its own key names
                // (`plan.track.duration_s`).
                SequenceRunner::for_plan(&file.plan, rest, yaw).map_err(plan_err)?;
                let sequence = Sequence::from_plan(&file.plan);
                let n = sequence.legs.len() as u16;
                (sequence, (0..n).collect(), n)
            }
            Mission::Items(file) => {
                // What an upload of the same items becomes on this vehicle.
                let ctx = ItemContext {
                    home_m: rest.into(),
                    takeoff_alt_m: cfg.takeoff_alt_m,
                    cruise_speed_mps: cfg.cruise_speed_mps,
                    ..ItemContext::default()
                };
                let c = file.sequence(&ctx).map_err(FlightError::Plan)?;
                let n = u16::try_from(file.items.len()).unwrap_or(u16::MAX);
                (c.sequence, c.leg_items, n)
            }
        };
        let time_limit_s = SequenceRunner::new(sequence.clone(), FlatOutput::hold(rest, yaw), 0.0)
            .map_err(plan_err)?
            .time_limit_s();
        let mut commander = Commander::new(cfg, rest, yaw);
        commander
            .fence()
            .check_sequence(&sequence)
            .map_err(|(leg, why)| FlightError::Plan(format!("leg {leg}: {why}")))?;
        let refused = |r: Refusal| FlightError::Plan(r.text().to_string());
        commander
            .set_mission(MissionPlan {
                sequence,
                leg_items,
                item_count,
            })
            .map_err(refused)?;
        commander
            .request(0, Request::SetMode(FlightMode::Mission), true)
            .map_err(refused)?;
        commander
            .request(0, Request::Arm { force: false }, true)
            .map_err(refused)?;
        Ok(Self {
            commander,
            start_pos_m: rest,
            start_yaw_rad: yaw,
            landing_point_m: None,
            last: None,
            time_limit_s,
        })
    }

    /// Where the vehicle starts: at rest on the floor.
    pub fn start_pose(&self) -> (Vec3, Mat3) {
        (
            self.start_pos_m,
            qball::so3::exp(&Vec3::new(0.0, 0.0, self.start_yaw_rad)),
        )
    }

    pub fn start_yaw_rad(&self) -> f64 {
        self.start_yaw_rad
    }

    /// The command for time `t_us` given the current estimate and the
    /// estimator's health (`fly` has no battery model: full throughout).
    pub fn command(
        &mut self,
        t_us: u64,
        estimate: Option<&VehicleState>,
        healthy: bool,
    ) -> FlightCommand {
        self.commander.set_health(healthy, 1.0);
        let out = self.commander.update(t_us, estimate);
        if let Some(p) = self.commander.landing_point_m() {
            self.landing_point_m = Some(p);
        }
        if !out.armed {
            let completed = self.commander.mission_state() == MissionState::Complete;
            let mut c = self.last.unwrap_or(FlightCommand {
                setpoint: out.setpoint,
                phase: Phase::Done,
                motors_on: false,
                hold_integrators: true,
                descend_blind: false,
                mode: out.mode,
                done: true,
                completed,
            });
            c.phase = Phase::Done;
            c.motors_on = false;
            c.hold_integrators = true;
            c.descend_blind = false;
            c.mode = out.mode;
            c.done = true;
            c.completed = completed;
            self.last = Some(c);
            return c;
        }
        let c = FlightCommand {
            setpoint: out.setpoint,
            phase: out.phase.mission_phase().unwrap_or(Phase::Track),
            motors_on: true,
            hold_integrators: out.hold_integrators,
            descend_blind: out.descend_blind,
            mode: out.mode,
            done: false,
            completed: false,
        };
        self.last = Some(c);
        c
    }

    /// The predicted landing point, once the landing has begun.
    pub fn landing_point_m(&self) -> Option<Vec3> {
        self.landing_point_m
    }

    /// What the commander said (STATUSTEXT-style events) since the last call.
    pub fn take_events(&mut self) -> Vec<crate::commander::Event> {
        self.commander.take_events()
    }
}

/// A touchdown faster than this is reported as a crash, m/s: twice the 0.5 m/s
/// a landing must stay under (docs/failsafes.md), a fall from ~5 cm.
pub const CRASH_SPEED_MPS: f64 = 1.0;

/// Errors of one phase.
#[derive(Debug, Clone, Serialize)]
pub struct PhaseReport {
    pub name: String,
    /// Appendix B phase number (1 take-off and transfer, 2 tracking, 3 landing).
    pub appendix_b_phase: u8,
    pub duration_s: f64,
    pub rms_error_m: f64,
    pub max_error_m: f64,
    pub mean_error_m: [f64; 3],
    pub std_error_m: [f64; 3],
}

/// A whole flight.
#[derive(Debug, Clone, Serialize)]
pub struct FlightReport {
    pub mission: String,
    pub controller: String,
    pub seed: u64,
    pub sim_time_s: f64,
    /// The vehicle reached Done with its motors off.
    pub completed: bool,
    /// Horizontal distance of touchdown from the predicted landing point, m.
    pub landing_error_m: f64,
    pub landing_point_m: Option<[f64; 3]>,
    pub touchdown_m: Option<[f64; 3]>,
    /// Speed at the last floor contact, m/s (None if it never touched down).
    pub touchdown_speed_mps: Option<f64>,
    /// The touchdown was faster than [`CRASH_SPEED_MPS`]: a crash, not a landing.
    pub crashed: bool,
    pub recovery_ticks: u64,
    pub phases: Vec<PhaseReport>,
    /// Figures of the whole flight beyond the per-phase tracking errors.
    pub whole_flight: WholeFlight,
}

/// Height above the floor (true CoM, m) that counts as lifted off for
/// [`WholeFlight::min_clearance_m`]: 2 cm, twice the floor model's resolution
/// of nothing (it is exact) and far above the motion capture's 1 mm noise.
pub const LIFTED_OFF_M: f64 = 0.02;

/// Whole-flight figures from ground truth (issue 12): the take-off, the
/// steps and the landing, which the per-phase RMS errors do not show.
#[derive(Debug, Clone, Copy, Serialize, PartialEq)]
pub struct WholeFlight {
    /// Take-off phase: largest horizontal distance of the true position from
    /// where the vehicle stood, m.
    pub takeoff_drift_m: f64,
    /// Take-off phase: largest true height above the hover set-point, m (≥ 0).
    pub takeoff_overshoot_m: f64,
    /// Take-off phase: largest true tilt (angle of body z from world z), deg.
    /// It includes the tilt the airframe hovers at: the actual model's tilted
    /// rotors (29) need ~4° (default) to ~5° (perturbed) to hover in place.
    pub takeoff_peak_tilt_deg: f64,
    /// Take-off phase: largest angle of body z from its direction in the
    /// hover that ends the take-off (the mean over its last
    /// [`HOVER_REFERENCE_S`]), deg: how far the vehicle pitched and rolled
    /// away from the attitude it hovers at. Issue 12's "tilt ≤ 5° until the
    /// climb is done" is asserted on this (docs/results.md).
    pub takeoff_tilt_excursion_deg: f64,
    /// Transfer and track phases, while the height set-point holds (steps,
    /// hovers, level circles): largest true height below it, m (≥ 0).
    pub step_height_dip_m: f64,
    /// Largest true tilt over the whole flight, deg.
    pub peak_tilt_deg: f64,
    /// Smallest true height from the end of the take-off phase to the start
    /// of the landing phase, m (None if the flight had no such ticks).
    pub min_clearance_m: Option<f64>,
    /// Times the vehicle came back to the floor (true height ≤ 1 mm) after
    /// lift-off (first above [`LIFTED_OFF_M`]) and before the landing phase.
    pub floor_contacts: u32,
    /// The vehicle left the floor (true height above [`LIFTED_OFF_M`]) at all;
    /// a flight that never did is not `completed`, even if its mission ran out.
    pub lifted_off: bool,
}

/// The end of the take-off phase over which its hover attitude is averaged, s.
pub const HOVER_REFERENCE_S: f64 = 1.0;

/// Accumulates per-phase errors e = set-point − truth.
#[derive(Debug, Default)]
pub struct Recorder {
    phases: Vec<(Phase, u64, ErrorStats)>,
    last_us: u64,
    touchdown_m: Option<Vec3>,
    start_m: Option<Vec3>,
    takeoff_drift_m: f64,
    takeoff_top_m: f64,
    takeoff_hover_z_m: f64,
    takeoff_tilt: PeakTilt,
    step_dip_m: f64,
    peak_tilt: PeakTilt,
    lifted: bool,
    landing_started: bool,
    min_clearance_m: Option<f64>,
    on_floor: bool,
    floor_contacts: u32,
    last_sp_z_m: Option<f64>,
    /// Take-off phase: (time, true body z in the world) per tick.
    takeoff_body_z: Vec<(u64, Vec3)>,
}

impl Recorder {
    /// One tick: the phase and set-point flown from `t_us`, and the true
    /// position and body z axis in the world (R e3, its z the cosine of
    /// the tilt, [`cos_tilt`]) then.
    pub fn push(
        &mut self,
        t_us: u64,
        phase: Phase,
        setpoint_m: &Vec3,
        truth_m: &Vec3,
        truth_body_z: &Vec3,
    ) {
        let truth_cos_tilt = if truth_body_z.z.is_finite() {
            truth_body_z.z.clamp(-1.0, 1.0)
        } else {
            f64::NAN
        };
        if self.phases.last().is_none_or(|(p, _, _)| *p != phase) {
            self.phases.push((phase, t_us, ErrorStats::default()));
        }
        if let Some((_, _, s)) = self.phases.last_mut() {
            s.push(&(setpoint_m - truth_m));
        }
        self.last_us = t_us;
        let start = *self.start_m.get_or_insert(*truth_m);
        self.peak_tilt.push(truth_cos_tilt);
        let holds_height = self
            .last_sp_z_m
            .is_some_and(|z| (z - setpoint_m.z).abs() < 1e-9);
        self.last_sp_z_m = Some(setpoint_m.z);
        match phase {
            Phase::Takeoff => {
                self.takeoff_drift_m = self.takeoff_drift_m.max((truth_m.xy() - start.xy()).norm());
                self.takeoff_top_m = self.takeoff_top_m.max(truth_m.z);
                self.takeoff_hover_z_m = self.takeoff_hover_z_m.max(setpoint_m.z);
                self.takeoff_tilt.push(truth_cos_tilt);
                self.takeoff_body_z.push((t_us, *truth_body_z));
            }
            Phase::Transfer | Phase::Track if holds_height => {
                self.step_dip_m = self.step_dip_m.max(setpoint_m.z - truth_m.z);
            }
            Phase::Land | Phase::Done => self.landing_started = true,
            _ => {}
        }
        if truth_m.z > LIFTED_OFF_M {
            self.lifted = true;
            self.on_floor = false;
        } else if self.lifted && !self.landing_started && truth_m.z <= 1e-3 && !self.on_floor {
            self.on_floor = true;
            self.floor_contacts += 1;
        }
        if matches!(phase, Phase::Transfer | Phase::Track) {
            let c = self.min_clearance_m.get_or_insert(truth_m.z);
            *c = c.min(truth_m.z);
        }
    }

    /// Largest angle (rad) of the take-off's body z from its mean over the
    /// last [`HOVER_REFERENCE_S`] of the take-off phase (the hover).
    fn takeoff_excursion_rad(&self) -> f64 {
        let Some(&(t_end, _)) = self.takeoff_body_z.last() else {
            return 0.0;
        };
        let from = t_end.saturating_sub((HOVER_REFERENCE_S * 1e6) as u64);
        let hover: Vec3 = self
            .takeoff_body_z
            .iter()
            .filter(|(t, _)| *t >= from)
            .map(|(_, z)| *z)
            .sum();
        let Some(hover) = hover.try_normalize(1e-9) else {
            return f64::INFINITY;
        };
        self.takeoff_body_z
            .iter()
            .map(|(_, z)| {
                let c = z.dot(&hover) / z.norm();
                if c.is_finite() {
                    c.clamp(-1.0, 1.0).acos()
                } else {
                    f64::INFINITY
                }
            })
            .fold(0.0, f64::max)
    }

    /// The whole-flight figures so far.
    pub fn whole_flight(&self) -> WholeFlight {
        WholeFlight {
            takeoff_tilt_excursion_deg: self.takeoff_excursion_rad().to_degrees(),
            takeoff_drift_m: self.takeoff_drift_m,
            takeoff_overshoot_m: (self.takeoff_top_m - self.takeoff_hover_z_m).max(0.0),
            takeoff_peak_tilt_deg: self.takeoff_tilt.rad().to_degrees(),
            step_height_dip_m: self.step_dip_m.max(0.0),
            peak_tilt_deg: self.peak_tilt.rad().to_degrees(),
            min_clearance_m: self.min_clearance_m,
            floor_contacts: self.floor_contacts,
            lifted_off: self.lifted,
        }
    }

    /// Where the vehicle was when its motors went off.
    pub fn touchdown(&mut self, truth_m: Vec3) {
        self.touchdown_m.get_or_insert(truth_m);
    }

    /// The report; `end_us` is the flight's end time.
    #[allow(clippy::too_many_arguments)]
    pub fn report(
        &self,
        mission: &str,
        controller: &str,
        seed: u64,
        end_us: u64,
        completed: bool,
        landing_point_m: Option<Vec3>,
        touchdown_speed_mps: Option<f64>,
        recovery_ticks: u64,
    ) -> FlightReport {
        let landing_error_m = match (landing_point_m, self.touchdown_m) {
            (Some(lp), Some(td)) => (lp.xy() - td.xy()).norm(),
            _ => f64::NAN,
        };
        let phases = self
            .phases
            .iter()
            .enumerate()
            .map(|(i, (phase, t0, stats))| {
                let t1 = self.phases.get(i + 1).map_or(end_us, |p| p.1);
                let s: ErrorSummary = stats.summary();
                PhaseReport {
                    name: phase.name().to_string(),
                    appendix_b_phase: phase.appendix_b_phase(),
                    duration_s: (t1.saturating_sub(*t0)) as f64 * 1e-6,
                    rms_error_m: s.rms_m,
                    max_error_m: s.max_m,
                    mean_error_m: s.mean_m,
                    std_error_m: s.std_m,
                }
            })
            .collect();
        let crashed = touchdown_speed_mps.is_some_and(|v| v > CRASH_SPEED_MPS);
        FlightReport {
            crashed,
            mission: mission.to_string(),
            controller: controller.to_string(),
            seed,
            sim_time_s: end_us as f64 * 1e-6,
            completed: completed && !crashed && self.lifted,
            landing_error_m,
            landing_point_m: landing_point_m.map(|p| p.into()),
            touchdown_m: self.touchdown_m.map(|p| p.into()),
            touchdown_speed_mps,
            recovery_ticks,
            phases,
            whole_flight: self.whole_flight(),
        }
    }
}

/// The cosine of the tilt of a body → world rotation (body z against world
/// z), clamped to [−1, 1]. The recorder keeps the smallest and takes one
/// `acos` at the end: acos is decreasing, so that is the largest tilt exactly,
/// at a fraction of a per-tick `acos` (3 % of an in-process flight).
pub fn cos_tilt(rot: &Mat3) -> f64 {
    rot[(2, 2)].clamp(-1.0, 1.0)
}

/// The smallest cosine of the tilt seen so far (None: no sample yet); a
/// non-finite sample makes the tilt infinite, as a flight that lost its
/// attitude must read.
#[derive(Debug, Clone, Copy, Default)]
struct PeakTilt {
    min_cos: Option<f64>,
    non_finite: bool,
}

impl PeakTilt {
    fn push(&mut self, cos_tilt: f64) {
        if cos_tilt.is_finite() {
            let m = self.min_cos.get_or_insert(cos_tilt);
            *m = m.min(cos_tilt);
        } else {
            self.non_finite = true;
        }
    }

    fn rad(&self) -> f64 {
        if self.non_finite {
            f64::INFINITY
        } else {
            self.min_cos.map_or(0.0, f64::acos)
        }
    }
}

/// The report with the shell's wall-clock figures.
#[derive(Debug, Clone, Serialize)]
pub struct FlyOutput {
    #[serde(flatten)]
    pub report: FlightReport,
    pub wall_time_s: f64,
    pub real_time_factor: f64,
}

impl FlyOutput {
    pub fn new(report: FlightReport, wall_time_s: f64) -> Self {
        let real_time_factor = report.sim_time_s / wall_time_s.max(1e-9);
        Self {
            report,
            wall_time_s,
            real_time_factor,
        }
    }

    pub fn to_text(&self) -> String {
        let r = &self.report;
        let mut s = format!(
            "mission {} ({}, seed {}): {}\n",
            r.mission,
            r.controller,
            r.seed,
            if r.crashed {
                "CRASHED (touchdown faster than 1 m/s)"
            } else if !r.whole_flight.lifted_off {
                "NEVER LIFTED OFF"
            } else if r.completed {
                "landed, motors off"
            } else {
                "DID NOT COMPLETE"
            }
        );
        s.push_str("phase     app.B  duration_s  rms_m     max_m     mean_m (x, y, z)\n");
        for p in &r.phases {
            s.push_str(&format!(
                "{:<9} {:>5} {:>11.2} {:>8.4} {:>9.4}   ({:+.4}, {:+.4}, {:+.4})\n",
                p.name,
                p.appendix_b_phase,
                p.duration_s,
                p.rms_error_m,
                p.max_error_m,
                p.mean_error_m[0],
                p.mean_error_m[1],
                p.mean_error_m[2]
            ));
        }
        let w = &r.whole_flight;
        s.push_str(&format!(
            "take-off: drift {:.4} m, overshoot {:.4} m, peak tilt {:.2} deg; step height dip {:.4} m; \
             peak tilt {:.2} deg; min height {:.3} m, floor contacts in flight {}\n",
            w.takeoff_drift_m,
            w.takeoff_overshoot_m,
            w.takeoff_peak_tilt_deg,
            w.step_height_dip_m,
            w.peak_tilt_deg,
            w.min_clearance_m.unwrap_or(f64::NAN),
            w.floor_contacts,
        ));
        s.push_str(&format!(
            "landing error {:.4} m (touchdown {:.3} m/s), flight {:.1} s simulated in {:.3} s wall: {:.0}x real time\n",
            r.landing_error_m,
            r.touchdown_speed_mps.unwrap_or(f64::NAN),
            r.sim_time_s,
            self.wall_time_s,
            self.real_time_factor
        ));
        s
    }
}
