//! The vehicle commander: arming, flight modes as behaviours, the off-board
//! stream and the uploaded mission, as one pure state machine (PX4's
//! `commander` + `navigator` in one small struct).
//!
//! The shell turns ground-station messages into [`Request`]s (answered with
//! `Ok` or a [`Refusal`] that becomes a MAV_RESULT and a STATUSTEXT), calls
//! [`Commander::update`] once per control tick with the estimate, and sends the
//! [`Event`]s it drains as STATUSTEXT / MISSION_ITEM_REACHED / MISSION_CURRENT.
//! Every behaviour that moves the vehicle (take-off, land, return, mission,
//! reposition) is a [`mission::Sequence`] flown by a
//! [`mission::sequence::SequenceRunner`], so the Appendix B take-off and
//! landing are the same code whatever started them.
//!
//! Choices (docs/mavlink.md, "Modes"):
//! - After a landing that ends in a disarm (LAND, RTL, MISSION), the mode
//!   returns to POSCTL so a later arm and take-off work from any ground station.
//! - Armed on the floor in a hold mode the set-point sits 5 cm below the floor
//!   with the integrators held: thrust stays below weight (PX4's "armed, idle");
//!   after `disarm_preflight_s` without a take-off the vehicle disarms itself.
//! - OFFBOARD loss: hold (LOITER) after `offboard_timeout_s`, land after a
//!   further `offboard_land_s`.

pub mod geofence;
pub mod land_detector;
pub mod offboard;
pub mod orbit;

use crate::control::VehicleState;
use crate::modes::FlightMode;
use crate::phase::FlightPhase;
pub use land_detector::LandDetector;
use mission::sequence::{SequenceCommand, SequenceRunner};
use mission::{FlatOutput, LandSpec, Leg, Phase, Sequence, TakeoffSpec, TransferSpec, VehicleObs};
pub use offboard::{OffboardStream, OffboardTarget};
use qball::Vec3;

/// Settings the commander uses (from the parameter table).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CommanderConfig {
    /// Take-off height above home when none is given, m (MIS_TAKEOFF_ALT).
    pub takeoff_alt_m: f64,
    /// Off-board set-point loss before holding, s (COM_OF_LOSS_T).
    pub offboard_timeout_s: f64,
    /// Holding after an off-board loss this long, then land, s (COM_OF_LAND_T).
    pub offboard_land_s: f64,
    /// Armed on the floor this long without taking off: disarm, s
    /// (COM_DISARM_PRFLT). Choice: 10 s, PX4's default.
    pub disarm_preflight_s: f64,
    /// Peak speed of the transfers modes fly (reposition, return), m/s
    /// (MPC_XY_CRUISE). Choice: 0.5 m/s, the Appendix B transfer default.
    pub cruise_speed_mps: f64,
    /// Largest take-off / reposition height above home, m (GF_MAX_VER_DIST).
    pub max_height_m: f64,
    /// Largest horizontal distance from home of a commanded point, m
    /// (GF_MAX_HOR_DIST).
    pub max_distance_m: f64,
    /// After the off-board loss hold (COM_OBL_ACT).
    pub offboard_loss_action: LossAction,
    /// A vehicle outside the geofence (GF_ACTION).
    pub fence_action: FenceAction,
    /// Ground-station heartbeat loss before the data-link failsafe, s
    /// (COM_DL_LOSS_T); the hold of action 1 lasts as long again.
    pub gcs_loss_s: f64,
    /// Data-link failsafe action (NAV_DLL_ACT).
    pub gcs_loss_action: GcsLossAction,
    /// Battery fraction that warns (BAT_LOW_THR).
    pub battery_low: f64,
    /// Battery fraction that lands (BAT_CRIT_THR).
    pub battery_critical: f64,
    /// The vehicle profile (OFFBOARD entry rule, orbit; `autopilot::profile`).
    pub profile: crate::profile::Profile,
}

/// What a lost ground-station link does (NAV_DLL_ACT).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GcsLossAction {
    None,
    HoldThenLand,
    Return,
    Land,
}

impl GcsLossAction {
    /// NAV_DLL_ACT's value (out-of-range codes land).
    pub fn from_code(c: u8) -> Self {
        match c {
            0 => GcsLossAction::None,
            1 => GcsLossAction::HoldThenLand,
            2 => GcsLossAction::Return,
            _ => GcsLossAction::Land,
        }
    }
}

/// The crash detector's tilt, rad: 60°, far beyond the 35° the controllers
/// command, so only a vehicle that lost its attitude gets there.
pub const CRASH_TILT_RAD: f64 = std::f64::consts::FRAC_PI_3;
/// ... for this long, s (PX4's attitude-failure detector uses a similar delay).
pub const CRASH_DWELL_S: f64 = 0.3;

/// How far below the floor a mode's landing puts its last set-point, m
/// (see `Commander::land_spec`).
pub const LAND_BELOW_FLOOR_M: f64 = 0.1;

/// The blind descent after a motion-capture loss: the estimate's vertical
/// velocity (accelerometer-integrated) is steered to this, m/s. Choice: 0.3
/// m/s, well under the 0.5 m/s touchdown limit with margin for the estimate's
/// drift (a few cm/s over a 3 m descent).
pub const BLIND_DESCENT_MPS: f64 = 0.3;

/// What follows the off-board loss hold (COM_OBL_ACT).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LossAction {
    Land,
    Hold,
    Return,
}

/// What a vehicle outside the geofence does (GF_ACTION).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FenceAction {
    Warn,
    Hold,
    Return,
    Land,
}

impl LossAction {
    /// COM_OBL_ACT's value (out-of-range codes land: the safe end).
    pub fn from_code(c: u8) -> Self {
        match c {
            1 => LossAction::Hold,
            2 => LossAction::Return,
            _ => LossAction::Land,
        }
    }
}

impl FenceAction {
    /// GF_ACTION's value (out-of-range codes land).
    pub fn from_code(c: u8) -> Self {
        match c {
            0 => FenceAction::Warn,
            1 => FenceAction::Hold,
            2 => FenceAction::Return,
            _ => FenceAction::Land,
        }
    }
}

/// The hold of a geofence breach (GF_ACTION 1) before it lands, s. Choice: 5 s,
/// like the off-board and data-link holds: time for an operator to take over.
pub const FENCE_HOLD_S: f64 = 5.0;

/// How far beyond a geofence limit the estimate must be to count as a breach, m:
/// well above the motion capture's noise and a hover's tracking error, so a
/// vehicle sent to the limit itself does not trip it.
pub const FENCE_MARGIN_M: f64 = 0.2;

impl CommanderConfig {
    /// The settings held in the parameter table's extra block.
    pub fn from_extra(x: &crate::params::ExtraParams) -> Self {
        Self {
            takeoff_alt_m: x.takeoff_alt_m,
            offboard_timeout_s: x.offboard_timeout_s,
            offboard_land_s: x.offboard_land_s,
            disarm_preflight_s: x.disarm_preflight_s,
            cruise_speed_mps: x.cruise_speed_mps,
            max_height_m: x.fence_height_m,
            max_distance_m: x.fence_distance_m,
            offboard_loss_action: LossAction::from_code(x.offboard_loss_action),
            fence_action: FenceAction::from_code(x.fence_action),
            gcs_loss_s: x.gcs_loss_s,
            gcs_loss_action: GcsLossAction::from_code(x.gcs_loss_action),
            battery_low: x.battery_low,
            battery_critical: x.battery_critical,
            profile: x.profile,
        }
    }
}

impl Default for CommanderConfig {
    fn default() -> Self {
        Self {
            takeoff_alt_m: 1.0,
            offboard_timeout_s: 0.5,
            offboard_land_s: 5.0,
            disarm_preflight_s: 10.0,
            cruise_speed_mps: 0.5,
            max_height_m: 3.0,
            max_distance_m: 5.0,
            offboard_loss_action: LossAction::Land,
            fence_action: FenceAction::Hold,
            gcs_loss_s: 5.0,
            gcs_loss_action: GcsLossAction::HoldThenLand,
            battery_low: 0.25,
            battery_critical: 0.15,
            profile: crate::profile::Profile::Lab,
        }
    }
}

/// MAV_LANDED_STATE as the commander knows it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LandedState {
    OnGround,
    InAir,
    Takeoff,
    Landing,
}

/// STATUSTEXT severity (MAV_SEVERITY values).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Severity {
    Critical = 2,
    Warning = 4,
    Notice = 5,
    Info = 6,
}

/// Something ground stations should hear about.
#[derive(Debug, Clone, PartialEq)]
pub enum Event {
    Text(Severity, String),
    /// MISSION_ITEM_REACHED(seq).
    ItemReached(u16),
    /// The current mission item changed (MISSION_CURRENT).
    MissionCurrent(u16),
}

/// Why a request was refused; each maps to one MAV_RESULT.
#[derive(Debug, Clone, PartialEq)]
pub enum Refusal {
    /// MAV_RESULT_TEMPORARILY_REJECTED: valid, but not in this state.
    NotNow(String),
    /// MAV_RESULT_DENIED: the values are not acceptable.
    Denied(String),
}

impl Refusal {
    pub fn text(&self) -> &str {
        match self {
            Refusal::NotNow(s) | Refusal::Denied(s) => s,
        }
    }
}

/// What a ground station can ask for.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Request {
    Arm {
        force: bool,
    },
    Disarm {
        force: bool,
    },
    /// Take off to world height `height_m` (NaN: MIS_TAKEOFF_ALT above home).
    Takeoff {
        height_m: f64,
    },
    Land,
    ReturnToLaunch,
    SetMode(FlightMode),
    /// Start (or restart) the mission at item `first_item`.
    MissionStart {
        first_item: u16,
    },
    /// Fly to a point and hold it (NaN components: keep), heading NaN: keep.
    Reposition {
        pos_m: [f64; 3],
        yaw_rad: f64,
    },
    /// MAV_CMD_DO_ORBIT (`orbit`): circle a centre (px4-sitl profile).
    Orbit(orbit::OrbitRequest),
}

/// An uploaded mission, converted.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct MissionPlan {
    pub sequence: Sequence,
    /// The item each leg came from.
    pub leg_items: Vec<u16>,
    /// Number of items uploaded.
    pub item_count: u16,
}

/// What the commander wants at one tick.
#[derive(Debug, Clone, Copy)]
pub struct CommanderOutput {
    pub setpoint: FlatOutput,
    pub armed: bool,
    pub hold_integrators: bool,
    pub mode: FlightMode,
    pub landed_state: LandedState,
    /// What the vehicle is doing (logged as its code).
    pub phase: FlightPhase,
    /// The motion capture is lost in flight: fly the blind descent (level
    /// attitude, vertical speed [`BLIND_DESCENT_MPS`]) instead of the set-point.
    pub descend_blind: bool,
}

/// MISSION_CURRENT.mission_state as the commander knows it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MissionState {
    NoMission,
    NotStarted,
    Active,
    /// Started, then left for another mode before the end.
    Paused,
    Complete,
}

/// What a running sequence is for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Purpose {
    Takeoff,
    Land,
    Rtl,
    Mission,
    Reposition,
    Orbit,
}

/// The geofence: a cylinder about home, GF_MAX_HOR_DIST in radius, from 0.1 m
/// to GF_MAX_VER_DIST above home.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fence {
    pub home_m: Vec3,
    pub max_height_m: f64,
    pub max_distance_m: f64,
}

impl Fence {
    /// A point inside the cylinder (any height up to the top: an off-board
    /// stream may put the vehicle down on the floor), or the refusal.
    pub fn check_inside(&self, p: &Vec3) -> Result<(), Refusal> {
        let h = p.z - self.home_m.z;
        if h > self.max_height_m {
            return Err(Refusal::Denied(format!(
                "Height {h:.2} m above home beyond {:.2} m (GF_MAX_VER_DIST)",
                self.max_height_m
            )));
        }
        self.check_distance(p)
    }

    fn check_distance(&self, p: &Vec3) -> Result<(), Refusal> {
        let d = (p.xy() - self.home_m.xy()).norm();
        if d > self.max_distance_m {
            return Err(Refusal::Denied(format!(
                "Point {d:.2} m from home beyond {:.2} m (GF_MAX_HOR_DIST)",
                self.max_distance_m
            )));
        }
        Ok(())
    }

    /// A commanded flight point (take-off, reposition, mission): inside the
    /// fence and at least 0.1 m above home, or the refusal naming the limit.
    pub fn check_point(&self, p: &Vec3) -> Result<(), Refusal> {
        let h = p.z - self.home_m.z;
        if !(0.1..=self.max_height_m).contains(&h) {
            return Err(Refusal::Denied(format!(
                "Height {h:.2} m above home outside [0.1, {:.2}] m (GF_MAX_VER_DIST)",
                self.max_height_m
            )));
        }
        let d = (p.xy() - self.home_m.xy()).norm();
        if d > self.max_distance_m {
            return Err(Refusal::Denied(format!(
                "Point {d:.2} m from home beyond {:.2} m (GF_MAX_HOR_DIST)",
                self.max_distance_m
            )));
        }
        Ok(())
    }

    /// Every point a sequence would fly, checked against the geofence (the
    /// mission validator's up-front refusal): take-off heights, waypoints,
    /// landing points, and each trajectory and each transfer between legs
    /// sampled at 20 Hz over its duration.
    /// The error names the leg.
    pub fn check_sequence(&self, seq: &Sequence) -> Result<(), (usize, String)> {
        for (i, leg) in seq.legs.iter().enumerate() {
            let bad = |e: Refusal| (i, e.text().to_string());
            match leg {
                Leg::Takeoff(t) => {
                    let p = Vec3::new(self.home_m.x, self.home_m.y, t.height_m);
                    self.check_point(&p).map_err(bad)?;
                }
                Leg::Goto { pos_m, .. } => {
                    let p = Vec3::new(
                        if pos_m[0].is_finite() {
                            pos_m[0]
                        } else {
                            self.home_m.x
                        },
                        if pos_m[1].is_finite() {
                            pos_m[1]
                        } else {
                            self.home_m.y
                        },
                        if pos_m[2].is_finite() {
                            pos_m[2]
                        } else {
                            self.home_m.z + 1.0
                        },
                    );
                    self.check_point(&p).map_err(bad)?;
                }
                Leg::Track { .. } => {} // sampled below, with the transfers
                Leg::Land { point_xy_m, .. } => {
                    if let Some([x, y]) = point_xy_m {
                        let d = (Vec3::new(*x, *y, 0.0).xy() - self.home_m.xy()).norm();
                        if d > self.max_distance_m {
                            return Err((
                                i,
                                format!(
                                    "landing point {d:.2} m from home beyond {:.2} m (GF_MAX_HOR_DIST)",
                                    self.max_distance_m
                                ),
                            ));
                        }
                    }
                }
            }
        }
        // The paths the runner will fly between the legs and the tracks,
        // built as the runner builds them from home (fuzz finding F1: an
        // orbit's exit transfer swung out of the fence and was not seen).
        // A sequence the runner refuses is refused by the mission validator.
        if let Ok(runner) =
            SequenceRunner::new(seq.clone(), FlatOutput::hold(self.home_m, 0.0), 0.0)
        {
            runner.visit_planned(0.05, |leg, what, t, p| {
                // A take-off climbs from the floor, below the fence's floor
                // (its height is checked above). The first leg's transfer
                // starts wherever the vehicle holds when the mission starts,
                // not at home: a rest-to-rest quintic stays on the segment
                // between two points inside the (convex) fence, so it needs
                // no sampling; only later legs start from known set-points.
                if matches!(seq.legs.get(leg), Some(Leg::Takeoff(_)))
                    || (leg == 0 && what == "transfer")
                {
                    return Ok(());
                }
                self.check_point(p)
                    .map_err(|e| (leg, format!("{what} at t = {t:.1} s: {}", e.text())))
            })?;
        }
        Ok(())
    }
}

/// The commander; see the module docs.
pub struct Commander {
    cfg: CommanderConfig,
    armed: bool,
    mode: FlightMode,
    home_m: Vec3,
    home_yaw_rad: f64,
    detector: LandDetector,
    airborne: bool,
    landed: bool,
    last_obs: Option<VehicleObs>,
    /// (−R12, R22) of the last estimate: its heading is their atan2, taken
    /// only when a mode needs it (a per-tick atan2 was 4 % of a flight).
    last_heading_sc: Option<(f64, f64)>,
    /// The hold set-point of POSCTL / LOITER.
    hold: FlatOutput,
    /// The last set-point flown (modes start from it: continuous references).
    last_sp: FlatOutput,
    runner: Option<(SequenceRunner, Purpose)>,
    offboard: OffboardStream,
    /// When the off-board stream was lost in OFFBOARD (hold started).
    offboard_lost_us: Option<u64>,
    mission: MissionPlan,
    /// Leg of the mission to start from.
    mission_start_leg: usize,
    /// Legs inserted before the mission's own (an automatic take-off).
    mission_leg_offset: usize,
    mission_current_item: u16,
    mission_started: bool,
    mission_complete: bool,
    armed_on_ground_since_us: Option<u64>,
    /// Outside the geofence now (the action fires once per breach).
    fence_breached: bool,
    /// The geofence hold began (GF_ACTION 1: it lands after FENCE_HOLD_S).
    fence_hold_us: Option<u64>,
    /// Off-board set-points outside the fence were refused (warned once).
    offboard_fence_warned: bool,
    /// The last orbit started (flown while the runner's purpose is Orbit).
    orbit: Option<orbit::Orbit>,
    /// Uploaded geofence zones (mission type FENCE), beside GF_MAX_*.
    zones: geofence::GeoZones,
    /// Uploaded rally points (mission type RALLY): RTL lands at the nearest.
    rally: Vec<Vec3>,
    /// Last ground-station heartbeat (None: no ground station seen yet).
    gcs_seen_us: Option<u64>,
    /// The data-link failsafe fired at this time (cleared by a heartbeat).
    gcs_lost_us: Option<u64>,
    /// Estimator health and battery, from the shell before each update.
    estimate_ok: bool,
    battery_remaining: f64,
    battery_warned: bool,
    battery_landing: bool,
    /// Tilted past CRASH_TILT_RAD since (the crash detector), and whether it fired.
    tilted_since_us: Option<u64>,
    crashed: bool,
    /// The last estimate's r33 (cos tilt), for the arming check.
    last_r33: f64,
    /// Blind descent since (motion capture lost in flight), and since when the
    /// vertical speed estimate has been still (touchdown).
    blind_since_us: Option<u64>,
    blind_still_since_us: Option<u64>,
    events: Vec<Event>,
    t_us: u64,
    last_output: CommanderOutput,
}

fn text(sev: Severity, s: impl Into<String>) -> Event {
    Event::Text(sev, s.into())
}

impl Commander {
    /// A disarmed vehicle in POSCTL at `home_m` with heading `home_yaw_rad`.
    pub fn new(cfg: CommanderConfig, home_m: Vec3, home_yaw_rad: f64) -> Self {
        let hold = FlatOutput::hold(home_m, home_yaw_rad);
        Self {
            cfg,
            armed: false,
            mode: FlightMode::Posctl,
            home_m,
            home_yaw_rad,
            detector: LandDetector::new(home_m.z),
            airborne: false,
            landed: true,
            last_obs: None,
            last_heading_sc: None,
            hold,
            last_sp: hold,
            runner: None,
            offboard: OffboardStream::default(),
            offboard_lost_us: None,
            mission: MissionPlan::default(),
            mission_start_leg: 0,
            mission_leg_offset: 0,
            mission_current_item: 0,
            mission_started: false,
            mission_complete: false,
            armed_on_ground_since_us: None,
            fence_breached: false,
            fence_hold_us: None,
            offboard_fence_warned: false,
            orbit: None,
            zones: geofence::GeoZones::default(),
            rally: Vec::new(),
            gcs_seen_us: None,
            gcs_lost_us: None,
            estimate_ok: true,
            battery_remaining: 1.0,
            battery_warned: false,
            battery_landing: false,
            blind_since_us: None,
            blind_still_since_us: None,
            tilted_since_us: None,
            crashed: false,
            last_r33: 1.0,
            events: Vec::new(),
            t_us: 0,
            last_output: CommanderOutput {
                setpoint: hold,
                armed: false,
                hold_integrators: true,
                mode: FlightMode::Posctl,
                landed_state: LandedState::OnGround,
                phase: FlightPhase::Done,
                descend_blind: false,
            },
        }
    }

    pub fn set_config(&mut self, cfg: CommanderConfig) {
        self.cfg = cfg;
    }

    pub fn config(&self) -> &CommanderConfig {
        &self.cfg
    }

    pub fn armed(&self) -> bool {
        self.armed
    }

    pub fn mode(&self) -> FlightMode {
        self.mode
    }

    pub fn home_m(&self) -> Vec3 {
        self.home_m
    }

    pub fn home_yaw_rad(&self) -> f64 {
        self.home_yaw_rad
    }

    /// The vehicle is on the floor (land detector).
    pub fn landed(&self) -> bool {
        self.landed && !self.airborne
    }

    /// The set-point flown last (POSITION_TARGET_LOCAL_NED).
    pub fn setpoint(&self) -> &FlatOutput {
        &self.last_sp
    }

    pub fn mission(&self) -> &MissionPlan {
        &self.mission
    }

    /// The mission item being flown (MISSION_CURRENT.seq).
    pub fn mission_current_item(&self) -> u16 {
        self.mission_current_item
    }

    /// The crash detector fired (cleared by the next successful arming).
    pub fn crashed(&self) -> bool {
        self.crashed
    }

    /// Tilted past [`CRASH_TILT_RAD`] for [`CRASH_DWELL_S`] while armed: the
    /// attitude is lost (a flip, a rotor failure): motors off at once, as PX4's
    /// failure detector does, rather than driving a vehicle lying on its back.
    fn crash_check(&mut self, t_us: u64, e: &VehicleState) {
        let r33 = e.rot[(2, 2)];
        if !self.armed || !r33.is_finite() || r33 > CRASH_TILT_RAD.cos() {
            self.tilted_since_us = None;
            return;
        }
        let since = *self.tilted_since_us.get_or_insert(t_us);
        if t_us.saturating_sub(since) as f64 * 1e-6 >= CRASH_DWELL_S {
            self.tilted_since_us = None;
            self.crashed = true;
            let tilt = r33.clamp(-1.0, 1.0).acos().to_degrees();
            self.events.push(text(
                Severity::Critical,
                format!("Crash detected (tilt {tilt:.0} deg): motors off"),
            ));
            self.disarm("Disarmed: crash");
            self.mode = FlightMode::Posctl;
        }
    }

    /// The mission's state (MISSION_CURRENT.mission_state).
    pub fn mission_state(&self) -> MissionState {
        if self.mission.sequence.legs.is_empty() {
            MissionState::NoMission
        } else if self.mission_running() {
            MissionState::Active
        } else if self.mission_complete {
            MissionState::Complete
        } else if self.mission_started {
            MissionState::Paused
        } else {
            MissionState::NotStarted
        }
    }

    /// Whether a mission is being flown now.
    pub fn mission_running(&self) -> bool {
        matches!(self.runner, Some((_, Purpose::Mission)))
    }

    /// Events since the last call.
    pub fn take_events(&mut self) -> Vec<Event> {
        std::mem::take(&mut self.events)
    }

    /// Replaces the mission (the shell validated it). Refused while it flies.
    pub fn set_mission(&mut self, plan: MissionPlan) -> Result<(), Refusal> {
        if self.mission_running() {
            return Err(Refusal::NotNow(
                "Mission running: switch to LOITER before changing it".into(),
            ));
        }
        self.mission = plan;
        self.mission_start_leg = 0;
        self.mission_started = false;
        self.mission_complete = false;
        self.set_current_item(self.mission.leg_items.first().copied().unwrap_or(0));
        Ok(())
    }

    /// MISSION_SET_CURRENT: the mission continues (or will start) at `item`.
    pub fn set_mission_current(&mut self, item: u16) -> Result<(), Refusal> {
        if item >= self.mission.item_count.max(1) {
            return Err(Refusal::Denied(format!(
                "Mission item {item} does not exist ({} items)",
                self.mission.item_count
            )));
        }
        self.mission_start_leg = self.leg_of_item(item);
        self.set_current_item(item);
        if self.mission_running() {
            self.start_mission();
        }
        Ok(())
    }

    fn leg_of_item(&self, item: u16) -> usize {
        self.mission
            .leg_items
            .iter()
            .position(|&s| s >= item)
            .unwrap_or(self.mission.leg_items.len())
    }

    fn set_current_item(&mut self, item: u16) {
        if item != self.mission_current_item {
            self.mission_current_item = item;
            self.events.push(Event::MissionCurrent(item));
        }
    }

    /// A ground station's HEARTBEAT arrived (the data-link failsafe watches
    /// these, and only once one was seen).
    pub fn gcs_heartbeat(&mut self, t_us: u64) {
        self.gcs_seen_us = Some(t_us);
        if self.gcs_lost_us.take().is_some() {
            self.events
                .push(text(Severity::Info, "Ground station link regained"));
        }
    }

    /// The estimator's health and the battery's remaining fraction, before
    /// each [`Commander::update`].
    pub fn set_health(&mut self, estimate_ok: bool, battery_remaining: f64) {
        self.estimate_ok = estimate_ok;
        self.battery_remaining = battery_remaining;
    }

    /// An off-board set-point arrived.
    /// A set-point whose position lies outside the geofence is refused (it does
    /// not count towards the stream either) with one STATUSTEXT per stream.
    pub fn offboard_setpoint(&mut self, t_us: u64, target: OffboardTarget) {
        let p = target.pos_m;
        if p.iter().all(|x| x.is_finite()) {
            let p = Vec3::from(p);
            let inside = self
                .fence()
                .check_inside(&p)
                .and_then(|()| self.zones.check(&p).map_err(Refusal::Denied));
            if let Err(e) = inside {
                if !self.offboard_fence_warned {
                    self.offboard_fence_warned = true;
                    self.events.push(text(
                        Severity::Warning,
                        format!("Off-board set-point refused: {}", e.text()),
                    ));
                }
                return;
            }
        }
        self.offboard_fence_warned = false;
        self.offboard.receive(t_us, target);
    }

    /// Whether an off-board stream good enough to enter OFFBOARD is arriving.
    /// Lab: an established ≥ 2 Hz stream; px4-sitl: PX4's rule, one valid
    /// set-point within COM_OF_LOSS_T (MAVSDK sets one, then starts at once).
    pub fn offboard_streaming(&self, t_us: u64) -> bool {
        if self.cfg.profile.offboard_entry_on_one_setpoint() {
            self.offboard.is_fresh(t_us, self.cfg.offboard_timeout_s)
        } else {
            self.offboard
                .is_streaming(t_us, self.cfg.offboard_timeout_s)
        }
    }

    /// A request from a ground station at `t_us`; `healthy` is the estimator's
    /// health (arming needs it unless forced).
    pub fn request(&mut self, t_us: u64, req: Request, healthy: bool) -> Result<(), Refusal> {
        let r = self.request_inner(t_us, req, healthy);
        match &r {
            Ok(()) => {}
            Err(e) => self.events.push(text(Severity::Warning, e.text())),
        }
        r
    }

    fn request_inner(&mut self, t_us: u64, req: Request, healthy: bool) -> Result<(), Refusal> {
        match req {
            Request::Arm { force } => self.arm(t_us, force, healthy),
            Request::Disarm { force } => {
                if !self.armed {
                    return Ok(());
                }
                if self.airborne && !force {
                    return Err(Refusal::NotNow(
                        "Disarm denied: in flight (land first, or force with 21196)".into(),
                    ));
                }
                self.disarm("Disarmed by command");
                Ok(())
            }
            Request::Takeoff { height_m } => self.takeoff(height_m),
            Request::Land => self.set_mode(t_us, FlightMode::Land),
            Request::ReturnToLaunch => self.set_mode(t_us, FlightMode::Rtl),
            Request::SetMode(m) => self.set_mode(t_us, m),
            Request::MissionStart { first_item } => {
                if self.mission.sequence.legs.is_empty() {
                    return Err(Refusal::NotNow("Mission start denied: no mission".into()));
                }
                if first_item >= self.mission.item_count {
                    return Err(Refusal::Denied(format!(
                        "Mission start denied: item {first_item} does not exist"
                    )));
                }
                self.mission_start_leg = self.leg_of_item(first_item);
                self.set_current_item(first_item);
                self.enter(FlightMode::Mission);
                if self.armed {
                    self.start_mission();
                }
                Ok(())
            }
            Request::Reposition { pos_m, yaw_rad } => self.reposition(pos_m, yaw_rad),
            Request::Orbit(r) => self.start_orbit(&r),
        }
    }

    /// The orbit being flown (POSCTL with the ORBIT sub mode), if any.
    pub fn orbit(&self) -> Option<&orbit::Orbit> {
        match (&self.runner, &self.orbit) {
            (Some((_, Purpose::Orbit)), Some(o)) => Some(o),
            _ => None,
        }
    }

    /// MAV_CMD_DO_ORBIT: checked against the vehicle's limits and the geofence,
    /// then a Track leg (the transfer to the circle's start state, then the
    /// circle (30)) in POSCTL.
    fn start_orbit(&mut self, req: &orbit::OrbitRequest) -> Result<(), Refusal> {
        if !self.cfg.profile.has_orbit() {
            return Err(Refusal::Denied(
                "Orbit denied: not on this profile (--profile px4-sitl)".into(),
            ));
        }
        if !self.armed || self.landed() {
            return Err(Refusal::NotNow(
                "Orbit denied: not flying (take off first)".into(),
            ));
        }
        let here = self.last_sp.pos_m;
        let o = orbit::plan(req, here, self.last_sp.yaw_rad)?;
        let fence = self.fence();
        fence
            .check_point(&o.center_m)
            .map_err(|e| Refusal::Denied(format!("Orbit denied: centre: {}", e.text())))?;
        let far = (o.center_m.xy() - self.home_m.xy()).norm() + o.radius_m.abs();
        if far > fence.max_distance_m {
            return Err(Refusal::Denied(format!(
                "Orbit denied: circle reaches {far:.1} m from home beyond GF_MAX_HOR_DIST {:.1} m",
                fence.max_distance_m
            )));
        }
        fence
            .check_point(&o.entry_m)
            .map_err(|e| Refusal::Denied(format!("Orbit denied: entry point: {}", e.text())))?;
        self.zones
            .check(&o.entry_m)
            .and_then(|()| self.zones.check(&o.center_m))
            .map_err(|e| Refusal::Denied(format!("Orbit denied: {e}")))?;
        // Rest to rest onto the tangent behind the start point, then the
        // entry quintic onto the circle's start state (`orbit::Orbit`).
        let legs = vec![
            Leg::Goto {
                pos_m: o.entry_m.into(),
                yaw_rad: o.entry_yaw_rad,
                hold_s: 0.0,
                acceptance_m: 0.1,
                transfer: self.transfer(),
            },
            Leg::Track {
                transfer: TransferSpec {
                    duration_s: Some(o.entry_s),
                    ..self.transfer()
                },
                track: mission::TrackSpec {
                    trajectory: mission::TrajectorySpec::Circle(o.circle),
                    duration_s: o.duration_s,
                },
            },
        ];
        self.start_sequence(legs, Purpose::Orbit)?;
        self.orbit = Some(o);
        self.mode = FlightMode::Posctl;
        self.events.push(text(
            Severity::Info,
            format!(
                "Orbit: radius {:.1} m, {:.1} m/s, {:.1} m up",
                o.radius_m,
                o.speed_mps,
                o.center_m.z - self.home_m.z
            ),
        ));
        Ok(())
    }

    fn arm(&mut self, t_us: u64, force: bool, healthy: bool) -> Result<(), Refusal> {
        if self.armed {
            return Ok(());
        }
        if !force {
            if self.last_r33 < (20f64).to_radians().cos() {
                return Err(Refusal::NotNow(format!(
                    "Arming denied: not level (tilt {:.0} deg)",
                    self.last_r33.clamp(-1.0, 1.0).acos().to_degrees()
                )));
            }
            if !healthy {
                return Err(Refusal::NotNow(
                    "Arming denied: no position estimate (motion capture)".into(),
                ));
            }
            if matches!(self.mode, FlightMode::Land | FlightMode::Rtl) {
                return Err(Refusal::NotNow(format!(
                    "Arming denied: not in {} (switch to POSCTL or LOITER)",
                    self.mode.px4_name()
                )));
            }
            if self.mode == FlightMode::Mission && self.mission.sequence.legs.is_empty() {
                return Err(Refusal::NotNow("Arming denied: no mission".into()));
            }
            if self.battery_remaining <= self.cfg.battery_critical {
                return Err(Refusal::NotNow(format!(
                    "Arming denied: battery critical ({:.0} %)",
                    self.battery_remaining * 100.0
                )));
            }
            if self.mode == FlightMode::Offboard && !self.offboard_streaming(t_us) {
                return Err(Refusal::NotNow(
                    "Arming denied: no off-board set-point stream".into(),
                ));
            }
        }
        self.armed = true;
        self.crashed = false;
        self.armed_on_ground_since_us = Some(t_us);
        // Home is where the vehicle is armed on the floor (PX4 sets it so):
        // the floor height for the land detector and the return point.
        if self.landed() {
            if let Some(o) = self.last_obs {
                self.home_m = o.pos_m;
                self.detector = LandDetector::new(o.pos_m.z);
            }
        }
        self.events.push(text(Severity::Info, "Armed by command"));
        let here = self.here();
        self.hold = FlatOutput::hold(here, self.last_yaw_rad());
        self.last_sp = self.hold;
        match self.mode {
            FlightMode::Mission => self.start_mission(),
            FlightMode::Takeoff => {
                self.takeoff(f64::NAN)?;
            }
            FlightMode::Offboard => self.offboard.engage(t_us, &self.last_sp),
            _ => {}
        }
        Ok(())
    }

    fn disarm(&mut self, why: &str) {
        self.armed = false;
        self.runner = None;
        self.armed_on_ground_since_us = None;
        self.events.push(text(Severity::Info, why));
        let here = self.here();
        self.hold = FlatOutput::hold(here, self.last_yaw_rad());
        self.last_sp = self.hold;
    }

    /// Where the vehicle is (the estimate, else the last set-point).
    fn here(&self) -> Vec3 {
        self.last_obs.map_or(self.last_sp.pos_m, |o| o.pos_m)
    }

    fn check_point(&self, p: &Vec3) -> Result<(), Refusal> {
        self.fence().check_point(p)?;
        self.zones.check(p).map_err(Refusal::Denied)
    }

    /// Replaces the uploaded geofence zones (an empty set clears them).
    pub fn set_geofence(&mut self, zones: geofence::GeoZones) {
        self.zones = zones;
        self.fence_breached = false;
    }

    /// The uploaded geofence zones.
    pub fn geofence_zones(&self) -> &geofence::GeoZones {
        &self.zones
    }

    /// Replaces the rally points (world frame).
    pub fn set_rally_points(&mut self, points: Vec<Vec3>) {
        self.rally = points;
    }

    /// Where RTL lands: the rally point nearest to the vehicle, else home.
    fn return_point_xy(&self) -> [f64; 2] {
        let here = self.here();
        self.rally
            .iter()
            .min_by(|a, b| {
                (a.xy() - here.xy())
                    .norm()
                    .total_cmp(&(b.xy() - here.xy()).norm())
            })
            .map_or([self.home_m.x, self.home_m.y], |r| [r.x, r.y])
    }

    /// The geofence as it stands (home and the GF_* limits).
    pub fn fence(&self) -> Fence {
        Fence {
            home_m: self.home_m,
            max_height_m: self.cfg.max_height_m,
            max_distance_m: self.cfg.max_distance_m,
        }
    }

    /// The Appendix B landing as modes fly it: the stepwise descent ends 10 cm
    /// *below* the floor, so the last step presses the vehicle onto it, and the
    /// motors stop when the land detector sees it resting there (within
    /// [`LandDetector::HEIGHT_M`] and still). Pressing below the floor makes
    /// sure the vehicle gets there whatever a controller's steady height
    /// offset; the height cut-off is kept below the floor, so it never fires
    /// first.
    fn land_spec(&self) -> LandSpec {
        let floor = self.detector.ground_z_m();
        LandSpec {
            final_height_m: floor - LAND_BELOW_FLOOR_M,
            motors_off_height_m: floor - 0.5 * LAND_BELOW_FLOOR_M,
            ..LandSpec::default()
        }
    }

    fn transfer(&self) -> TransferSpec {
        TransferSpec {
            max_speed_mps: self.cfg.cruise_speed_mps,
            ..TransferSpec::default()
        }
    }

    fn takeoff(&mut self, height_m: f64) -> Result<(), Refusal> {
        if !self.armed {
            return Err(Refusal::NotNow(
                "Takeoff denied: disarmed (arm first)".into(),
            ));
        }
        let h = if height_m.is_finite() {
            height_m
        } else {
            self.home_m.z + self.cfg.takeoff_alt_m
        };
        let here = self.here();
        self.check_point(&Vec3::new(here.x, here.y, h))?;
        let spec = TakeoffSpec {
            height_m: h,
            // A commanded take-off ends at the hover point: no Appendix B dwell.
            hover_s: 0.0,
            ..TakeoffSpec::default()
        };
        if h <= here.z {
            return Err(Refusal::Denied(format!(
                "Takeoff denied: {:.2} m is not above the vehicle ({:.2} m)",
                h - self.home_m.z,
                here.z - self.home_m.z
            )));
        }
        self.start_sequence(vec![Leg::Takeoff(spec)], Purpose::Takeoff)?;
        self.mode = FlightMode::Takeoff;
        self.events.push(text(
            Severity::Info,
            format!("Takeoff to {:.2} m", h - self.home_m.z),
        ));
        Ok(())
    }

    fn reposition(&mut self, pos_m: [f64; 3], yaw_rad: f64) -> Result<(), Refusal> {
        if !self.armed || self.landed() {
            return Err(Refusal::NotNow(
                "Reposition denied: not flying (take off first)".into(),
            ));
        }
        let cur = self.last_sp.pos_m;
        let target = Vec3::new(
            if pos_m[0].is_finite() {
                pos_m[0]
            } else {
                cur.x
            },
            if pos_m[1].is_finite() {
                pos_m[1]
            } else {
                cur.y
            },
            if pos_m[2].is_finite() {
                pos_m[2]
            } else {
                cur.z
            },
        );
        self.check_point(&target)?;
        let leg = Leg::Goto {
            pos_m: target.into(),
            yaw_rad,
            hold_s: f64::INFINITY,
            acceptance_m: 0.1,
            transfer: self.transfer(),
        };
        self.start_sequence(vec![leg], Purpose::Reposition)?;
        self.mode = FlightMode::Loiter;
        Ok(())
    }

    fn start_sequence(&mut self, legs: Vec<Leg>, purpose: Purpose) -> Result<(), Refusal> {
        let t_s = self.t_us as f64 * 1e-6;
        let start = FlatOutput::hold(self.last_sp.pos_m, self.last_sp.yaw_rad);
        match SequenceRunner::new(Sequence { legs }, start, t_s) {
            Ok(r) => {
                self.runner = Some((r, purpose));
                Ok(())
            }
            Err(e) => Err(Refusal::Denied(format!("Cannot fly that: {e}"))),
        }
    }

    fn start_mission(&mut self) {
        let mut legs: Vec<Leg> = self
            .mission
            .sequence
            .legs
            .get(self.mission_start_leg..)
            .map(|l| l.to_vec())
            .unwrap_or_default();
        if legs.is_empty() {
            self.events
                .push(text(Severity::Warning, "Mission has no legs left: holding"));
            self.enter(FlightMode::Loiter);
            return;
        }
        // On the floor a mission that does not begin with a take-off gets one
        // (PX4 does the same) to MIS_TAKEOFF_ALT.
        if self.landed() && !matches!(legs.first(), Some(Leg::Takeoff(_))) {
            legs.insert(
                0,
                Leg::Takeoff(TakeoffSpec {
                    height_m: self.home_m.z + self.cfg.takeoff_alt_m,
                    hover_s: 0.0,
                    ..TakeoffSpec::default()
                }),
            );
            self.mission_leg_offset = 1;
        } else {
            self.mission_leg_offset = 0;
        }
        match self.start_sequence(legs, Purpose::Mission) {
            Ok(()) => {
                self.mode = FlightMode::Mission;
                self.mission_started = true;
                self.mission_complete = false;
                self.events.push(text(Severity::Info, "Mission started"));
            }
            Err(e) => {
                self.events.push(text(Severity::Critical, e.text()));
                self.enter(FlightMode::Loiter);
            }
        }
    }

    /// Switch to a hold mode at the current set-point (no refusal possible).
    fn enter(&mut self, mode: FlightMode) {
        self.mode = mode;
        if matches!(mode, FlightMode::Posctl | FlightMode::Loiter) {
            self.runner = None;
            self.hold = FlatOutput::hold(self.last_sp.pos_m, self.last_sp.yaw_rad);
        }
    }

    fn set_mode(&mut self, t_us: u64, mode: FlightMode) -> Result<(), Refusal> {
        match mode {
            FlightMode::Posctl | FlightMode::Loiter => {
                self.enter(mode);
                Ok(())
            }
            FlightMode::Offboard => {
                if !self.offboard_streaming(t_us) {
                    let age = self.offboard.age_s(t_us);
                    let why = if self.cfg.profile.offboard_entry_on_one_setpoint() {
                        format!(
                            "OFFBOARD denied: no set-point within COM_OF_LOSS_T {:.2} s (last {})",
                            self.cfg.offboard_timeout_s,
                            if age.is_finite() {
                                format!("{age:.2} s ago")
                            } else {
                                "never".into()
                            }
                        )
                    } else {
                        "OFFBOARD denied: no set-point stream (send SET_POSITION_TARGET_LOCAL_NED at 2 Hz or more first)".into()
                    };
                    return Err(Refusal::NotNow(why));
                }
                self.runner = None;
                self.offboard_lost_us = None;
                self.offboard.engage(t_us, &self.last_sp);
                self.mode = FlightMode::Offboard;
                Ok(())
            }
            FlightMode::Takeoff => self.takeoff(f64::NAN),
            FlightMode::Mission => {
                if self.mission.sequence.legs.is_empty() {
                    return Err(Refusal::NotNow(
                        "MISSION denied: no mission uploaded".into(),
                    ));
                }
                if self.mode == FlightMode::Mission && self.mission_running() {
                    return Ok(());
                }
                self.mode = FlightMode::Mission;
                if self.armed {
                    self.start_mission();
                }
                Ok(())
            }
            FlightMode::Land => {
                if self.armed && !self.landed() {
                    let leg = Leg::Land {
                        spec: self.land_spec(),
                        point_xy_m: None,
                        transfer: self.transfer(),
                    };
                    self.start_sequence(vec![leg], Purpose::Land)?;
                    self.events.push(text(Severity::Info, "Landing"));
                } else if self.armed {
                    self.disarm("Landed: disarmed");
                }
                self.mode = FlightMode::Land;
                Ok(())
            }
            FlightMode::Rtl => {
                if self.armed && !self.landed() {
                    let leg = Leg::Land {
                        spec: self.land_spec(),
                        point_xy_m: Some(self.return_point_xy()),
                        transfer: self.transfer(),
                    };
                    self.start_sequence(vec![leg], Purpose::Rtl)?;
                    self.events.push(text(
                        Severity::Info,
                        if self.rally.is_empty() {
                            "Returning to launch"
                        } else {
                            "Returning to the nearest rally point"
                        },
                    ));
                } else if self.armed {
                    self.disarm("Landed: disarmed");
                }
                self.mode = FlightMode::Rtl;
                Ok(())
            }
        }
    }

    /// One control tick.
    pub fn update(&mut self, t_us: u64, est: Option<&VehicleState>) -> CommanderOutput {
        self.t_us = t_us;
        if let Some(e) = est {
            let landed = self.detector.update(t_us, &e.pos_m, &e.vel_mps);
            if e.pos_m.z - self.detector.ground_z_m() > LandDetector::AIRBORNE_M {
                self.airborne = true;
            } else if landed {
                self.airborne = false;
            }
            self.landed = landed;
            self.last_obs = Some(VehicleObs {
                pos_m: e.pos_m,
                vel_mps: e.vel_mps,
                landed,
            });
            self.last_heading_sc = Some((-e.rot[(0, 1)], e.rot[(1, 1)]));
            self.last_r33 = e.rot[(2, 2)];
            self.crash_check(t_us, e);
        }
        if !self.armed {
            let here = self.here();
            self.last_sp = FlatOutput::hold(here, self.last_yaw_rad());
            return self.output(false, true, FlightPhase::Done);
        }
        self.preflight_disarm(t_us);
        if !self.armed {
            return self.output(false, true, FlightPhase::Done);
        }
        if self.mode == FlightMode::Offboard {
            self.offboard_tick(t_us);
        }
        // The blind descent comes first: with the position estimate gone the
        // other failsafes (fence, data link, battery landing) would fly the
        // position controller on a drifting dead reckoning.
        if self.blind_check(t_us) {
            return self.output(self.armed, false, FlightPhase::Land);
        }
        if self.estimate_ok {
            self.fence_check(t_us);
        }
        self.gcs_check(t_us);
        self.battery_check(t_us);
        let mut phase = FlightPhase::Hold;
        if let Some((runner, purpose)) = self.runner.as_mut() {
            let purpose = *purpose;
            let obs = self.last_obs.unwrap_or(VehicleObs {
                pos_m: self.last_sp.pos_m,
                vel_mps: Vec3::zeros(),
                landed: false,
            });
            let c = runner.update(t_us as f64 * 1e-6, &obs);
            self.last_sp = c.setpoint;
            phase = c.phase.into();
            self.after_sequence(purpose, &c);
        } else if self.mode == FlightMode::Offboard {
            self.last_sp = self.offboard.reference(t_us);
            phase = FlightPhase::Offboard;
        } else {
            self.last_sp = self.hold;
            // Armed, idle on the floor: press down lightly (module docs).
            if self.landed() {
                self.last_sp.pos_m.z = self.detector.ground_z_m() - 0.05;
            }
        }
        if !self.armed {
            return self.output(false, true, FlightPhase::Done);
        }
        let hold_integrators = !self.airborne;
        self.output(true, hold_integrators, phase)
    }

    fn preflight_disarm(&mut self, t_us: u64) {
        let climbing = matches!(
            self.runner,
            Some((_, Purpose::Takeoff)) | Some((_, Purpose::Mission))
        ) || self.mode == FlightMode::Offboard && self.offboard_lost_us.is_none();
        if self.airborne || climbing {
            self.armed_on_ground_since_us = None;
            return;
        }
        let since = *self.armed_on_ground_since_us.get_or_insert(t_us);
        if (t_us.saturating_sub(since) as f64) * 1e-6 > self.cfg.disarm_preflight_s {
            self.disarm("Disarmed: no take-off (COM_DISARM_PRFLT)");
        }
    }

    /// Motion capture lost in flight: the blind descent until the vertical
    /// speed estimate has been still (|v̂_z| < 0.1 m/s) for 1 s after at least
    /// 1 s of descent, then disarm. Returns true while it flies.
    fn blind_check(&mut self, t_us: u64) -> bool {
        if self.blind_since_us.is_none() {
            if self.estimate_ok || !self.airborne {
                return false;
            }
            self.blind_since_us = Some(t_us);
            self.runner = None;
            self.mode = FlightMode::Land;
            self.events.push(text(
                Severity::Critical,
                "Motion capture lost: blind descent (level, 0.3 m/s)",
            ));
        }
        let since = self.blind_since_us.unwrap_or(t_us);
        let vz = self.last_obs.map_or(0.0, |o| o.vel_mps.z);
        let descending_s = t_us.saturating_sub(since) as f64 * 1e-6;
        if vz.abs() < 0.1 && descending_s > 1.0 {
            let still = *self.blind_still_since_us.get_or_insert(t_us);
            if t_us.saturating_sub(still) >= 1_000_000 {
                self.blind_since_us = None;
                self.blind_still_since_us = None;
                self.airborne = false;
                self.disarm("Blind descent: touchdown, disarmed");
                self.mode = FlightMode::Posctl;
                return false;
            }
        } else {
            self.blind_still_since_us = None;
        }
        true
    }

    fn gcs_check(&mut self, t_us: u64) {
        let (Some(seen), None) = (self.gcs_seen_us, self.gcs_lost_us) else {
            // No ground station yet, or the failsafe already running: the
            // hold-then-land stage is handled below.
            if let (Some(lost), GcsLossAction::HoldThenLand) =
                (self.gcs_lost_us, self.cfg.gcs_loss_action)
            {
                let held_s = t_us.saturating_sub(lost) as f64 * 1e-6;
                if held_s > self.cfg.gcs_loss_s && self.mode == FlightMode::Loiter && !self.landed()
                {
                    self.events.push(text(
                        Severity::Critical,
                        "Ground station still lost: landing",
                    ));
                    let _ = self.set_mode(t_us, FlightMode::Land);
                }
            }
            return;
        };
        let age_s = t_us.saturating_sub(seen) as f64 * 1e-6;
        if age_s <= self.cfg.gcs_loss_s || self.cfg.gcs_loss_action == GcsLossAction::None {
            return;
        }
        self.gcs_lost_us = Some(t_us);
        if self.landed() {
            return;
        }
        let (what, mode) = match self.cfg.gcs_loss_action {
            GcsLossAction::None => return,
            GcsLossAction::HoldThenLand => ("holding, then landing", FlightMode::Loiter),
            GcsLossAction::Return => ("returning", FlightMode::Rtl),
            GcsLossAction::Land => ("landing", FlightMode::Land),
        };
        self.events.push(text(
            Severity::Critical,
            format!("Ground station link lost ({age_s:.1} s): {what}"),
        ));
        let _ = self.set_mode(t_us, mode);
    }

    fn battery_check(&mut self, t_us: u64) {
        let r = self.battery_remaining;
        if r <= self.cfg.battery_low && !self.battery_warned {
            self.battery_warned = true;
            self.events.push(text(
                Severity::Warning,
                format!("Battery low: {:.0} % remaining", r * 100.0),
            ));
        }
        if r <= self.cfg.battery_critical && !self.battery_landing {
            self.battery_landing = true;
            self.events.push(text(
                Severity::Critical,
                format!("Battery critical ({:.0} %): landing", r * 100.0),
            ));
            if !self.landed() && self.mode != FlightMode::Land {
                let _ = self.set_mode(t_us, FlightMode::Land);
            }
        }
    }

    fn fence_check(&mut self, t_us: u64) {
        // The hold of GF_ACTION 1 becomes a landing after FENCE_HOLD_S, unless
        // the operator took over (changed mode) meanwhile.
        if let Some(since) = self.fence_hold_us {
            if self.mode != FlightMode::Loiter || !self.armed {
                self.fence_hold_us = None;
            } else if t_us.saturating_sub(since) as f64 * 1e-6 > FENCE_HOLD_S {
                self.fence_hold_us = None;
                self.events
                    .push(text(Severity::Critical, "Geofence: hold over, landing"));
                let _ = self.set_mode(t_us, FlightMode::Land);
            }
        }
        let Some(obs) = self.last_obs else { return };
        if !self.airborne {
            return;
        }
        let h = obs.pos_m.z - self.home_m.z;
        let d = (obs.pos_m.xy() - self.home_m.xy()).norm();
        // The uploaded zones: how far outside what they allow (≤ 0: allowed).
        let (zone_excess, zone_why) = if self.zones.is_empty() {
            (f64::NEG_INFINITY, String::new())
        } else {
            self.zones.excess([obs.pos_m.x, obs.pos_m.y])
        };
        let out = h > self.cfg.max_height_m + FENCE_MARGIN_M
            || d > self.cfg.max_distance_m + FENCE_MARGIN_M
            || zone_excess > FENCE_MARGIN_M;
        // Hysteresis: a breach ends only back inside the fence itself, so a
        // vehicle holding at the margin does not trip it again and again.
        let inside =
            h <= self.cfg.max_height_m && d <= self.cfg.max_distance_m && zone_excess <= 0.0;
        if inside {
            self.fence_breached = false;
            return;
        }
        // Already acting on it, or landing / returning anyway.
        if !out || self.fence_breached || matches!(self.mode, FlightMode::Land | FlightMode::Rtl) {
            return;
        }
        self.fence_breached = true;
        let what = match self.cfg.fence_action {
            FenceAction::Warn => "warning only",
            FenceAction::Hold => "holding, then landing",
            FenceAction::Return => "returning",
            FenceAction::Land => "landing",
        };
        self.events.push(text(
            Severity::Critical,
            if zone_excess > FENCE_MARGIN_M {
                format!("Geofence breached ({zone_why}): {what}")
            } else {
                format!("Geofence breached ({h:.2} m up, {d:.2} m out): {what}")
            },
        ));
        match self.cfg.fence_action {
            FenceAction::Warn => {}
            FenceAction::Hold => {
                self.last_sp = FlatOutput::hold(obs.pos_m, self.last_yaw_rad());
                self.enter(FlightMode::Loiter);
                self.fence_hold_us = Some(t_us);
            }
            FenceAction::Return
                if self.mode != FlightMode::Rtl && self.mode != FlightMode::Land =>
            {
                let _ = self.set_mode(t_us, FlightMode::Rtl);
            }
            FenceAction::Land if self.mode != FlightMode::Land => {
                let _ = self.set_mode(t_us, FlightMode::Land);
            }
            _ => {}
        }
    }

    fn offboard_tick(&mut self, t_us: u64) {
        if self.offboard.age_s(t_us) > self.cfg.offboard_timeout_s {
            self.offboard_lost_us = Some(t_us);
            self.events.push(text(
                Severity::Critical,
                "Offboard set-points lost: holding position",
            ));
            self.enter(FlightMode::Loiter);
        }
    }

    fn after_sequence(&mut self, purpose: Purpose, c: &SequenceCommand) {
        if purpose == Purpose::Mission {
            let off = self.mission_leg_offset;
            let item_of = |leg: usize| -> Option<u16> {
                leg.checked_sub(off)
                    .map(|l| l + self.mission_start_leg)
                    .and_then(|l| self.mission.leg_items.get(l).copied())
            };
            if let Some(done) = c.reached {
                if let Some(item) = item_of(done) {
                    self.events.push(Event::ItemReached(item));
                }
            }
            if let Some(item) = item_of(c.leg) {
                self.set_current_item(item);
            }
        }
        if purpose == Purpose::Mission && (c.finished || !c.motors_on) {
            self.mission_complete = true;
        }
        if !c.motors_on {
            let what = match purpose {
                Purpose::Mission => "Mission complete: landed, disarmed",
                _ => "Landed: disarmed",
            };
            self.disarm(what);
            self.mode = FlightMode::Posctl;
            return;
        }
        if c.finished {
            match purpose {
                Purpose::Takeoff => {
                    self.events
                        .push(text(Severity::Info, "Takeoff complete: holding (LOITER)"));
                    self.enter(FlightMode::Loiter);
                }
                Purpose::Mission => {
                    self.events
                        .push(text(Severity::Info, "Mission complete: holding (LOITER)"));
                    self.enter(FlightMode::Loiter);
                }
                _ => {}
            }
        }
    }

    fn output(
        &mut self,
        armed: bool,
        hold_integrators: bool,
        phase: FlightPhase,
    ) -> CommanderOutput {
        // The off-board hold becomes a landing after COM_OF_LAND_T.
        if let Some(lost) = self.offboard_lost_us {
            if self.mode != FlightMode::Loiter || !self.armed {
                self.offboard_lost_us = None;
            } else if (self.t_us.saturating_sub(lost) as f64) * 1e-6 > self.cfg.offboard_land_s {
                self.offboard_lost_us = None;
                let (mode, what) = match self.cfg.offboard_loss_action {
                    LossAction::Land => (Some(FlightMode::Land), "landing"),
                    LossAction::Hold => (None, "holding on (COM_OBL_ACT)"),
                    LossAction::Return => (Some(FlightMode::Rtl), "returning"),
                };
                self.events.push(text(
                    Severity::Critical,
                    format!("Offboard set-points still lost: {what}"),
                ));
                if let Some(m) = mode {
                    let _ = self.set_mode(self.t_us, m);
                }
            }
        }
        let landed_state = if !armed || self.landed() && self.runner.is_none() {
            LandedState::OnGround
        } else {
            match &self.runner {
                Some((r, _)) if r.phase() == Phase::Takeoff => LandedState::Takeoff,
                Some((r, _)) if r.phase() == Phase::Land => LandedState::Landing,
                _ if self.landed() => LandedState::OnGround,
                _ => LandedState::InAir,
            }
        };
        self.last_output = CommanderOutput {
            setpoint: self.last_sp,
            armed,
            hold_integrators,
            mode: self.mode,
            landed_state,
            phase,
            descend_blind: armed && self.blind_since_us.is_some(),
        };
        self.last_output
    }

    /// The heading of the last estimate (`control::heading`), or home's
    /// before the first.
    fn last_yaw_rad(&self) -> f64 {
        self.last_heading_sc
            .map_or(self.home_yaw_rad, |(s, c)| s.atan2(c))
    }

    /// The landing point of the sequence flying, once its landing has begun.
    pub fn landing_point_m(&self) -> Option<Vec3> {
        self.runner.as_ref().and_then(|(r, _)| r.landing_point_m())
    }

    /// The output of the last [`Commander::update`].
    pub fn last_output(&self) -> CommanderOutput {
        self.last_output
    }
}

#[cfg(test)]
mod tests;
#[cfg(test)]
mod tests_px4;
