//! COMMAND_LONG / COMMAND_INT: decoding, the commands this vehicle executes,
//! their MAV_RESULTs, idempotent retries, and SET_POSITION_TARGET_LOCAL_NED.
//!
//! Heights and positions follow PX4: COMMAND_LONG's param 5/6 are latitude and
//! longitude in degrees and param 7 is the altitude above mean sea level;
//! COMMAND_INT carries x, y as degrees × 1e7 (or metres × 1e4 in a local frame)
//! with z in its frame (mission_frames.rs does that conversion for both). A
//! NaN keeps the current value. Refusals: TEMPORARILY_REJECTED for a valid
//! request the current state does not allow (the commander says why in a
//! STATUSTEXT), DENIED for values that are not acceptable, UNSUPPORTED for a
//! command this vehicle does not implement, FAILED for a storage error.

use super::links::PeerId;
use super::mission_frames::{self, FrameRef};
use super::{Gcs, Vehicle};
use crate::commander::{OffboardTarget, Refusal, Request};
use crate::control::VehicleState;
use crate::modes::FlightMode;
use mavlink::dialects::common::*;
use mavlink::MavHeader;
use mavlink::MessageData;

/// The force magic number of COMPONENT_ARM_DISARM param 2 (PX4, ArduPilot).
pub const FORCE_MAGIC: f32 = 21196.0;

/// A command, from COMMAND_LONG, COMMAND_INT, a raw frame the dialect could
/// not decode, or a legacy SET_MODE.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CommandIn {
    /// The MAV_CMD number as sent.
    pub command: u16,
    /// The same, when the dialect knows it.
    pub cmd: Option<MavCmd>,
    pub params: [f32; 7],
    /// COMMAND_INT's frame (Err: a frame number the dialect does not know)
    /// and integer x, y (None for COMMAND_LONG).
    pub int_frame: Option<(Result<MavFrame, u8>, i32, i32)>,
    pub target_system: u8,
    pub target_component: u8,
    pub confirmation: u8,
    /// False for SET_MODE, which the protocol does not acknowledge.
    pub wants_ack: bool,
}

fn mav_cmd_of(n: u16) -> Option<MavCmd> {
    mission_frames::mav_cmd(n)
}

impl CommandIn {
    pub fn from_long(c: &COMMAND_LONG_DATA) -> Self {
        Self {
            command: c.command as u16,
            cmd: Some(c.command),
            params: [
                c.param1, c.param2, c.param3, c.param4, c.param5, c.param6, c.param7,
            ],
            int_frame: None,
            target_system: c.target_system,
            target_component: c.target_component,
            confirmation: c.confirmation,
            wants_ack: true,
        }
    }

    pub fn from_int(c: &COMMAND_INT_DATA) -> Self {
        Self {
            command: c.command as u16,
            cmd: Some(c.command),
            params: [
                c.param1, c.param2, c.param3, c.param4, c.x as f32, c.y as f32, c.z,
            ],
            int_frame: Some((Ok(c.frame), c.x, c.y)),
            target_system: c.target_system,
            target_component: c.target_component,
            confirmation: 0,
            wants_ack: true,
        }
    }

    /// SET_MODE as the DO_SET_MODE it means.
    pub fn set_mode(s: &SET_MODE_DATA) -> Self {
        let main = ((s.custom_mode >> 16) & 0xff) as f32;
        let sub = ((s.custom_mode >> 24) & 0xff) as f32;
        Self {
            command: MavCmd::MAV_CMD_DO_SET_MODE as u16,
            cmd: Some(MavCmd::MAV_CMD_DO_SET_MODE),
            params: [f32::from(s.base_mode.bits()), main, sub, 0.0, 0.0, 0.0, 0.0],
            int_frame: None,
            target_system: s.target_system,
            target_component: 0,
            confirmation: 0,
            wants_ack: false,
        }
    }

    /// COMMAND_LONG (76) or COMMAND_INT (75) whose command number the common
    /// dialect does not know: read the fields from the (zero-extended) payload
    /// so the command can still be answered UNSUPPORTED. A COMMAND_INT whose
    /// command the dialect knows came raw because of its frame: the frame is
    /// kept as the unknown number, so a command that needs a position is
    /// refused rather than read as a COMMAND_LONG.
    pub fn from_raw(msg_id: u32, payload: &[u8]) -> Option<Self> {
        let mut p = [0u8; 35];
        let n = payload.len().min(p.len());
        p[..n].copy_from_slice(&payload[..n]);
        let f32_at = |o: usize| f32::from_le_bytes([p[o], p[o + 1], p[o + 2], p[o + 3]]);
        let command = u16::from_le_bytes([p[28], p[29]]);
        match msg_id {
            76 => Some(Self {
                command,
                cmd: mav_cmd_of(command),
                params: std::array::from_fn(|i| f32_at(4 * i)),
                int_frame: None,
                target_system: p[30],
                target_component: p[31],
                confirmation: p[32],
                wants_ack: true,
            }),
            75 => {
                let i32_at = |o: usize| i32::from_le_bytes([p[o], p[o + 1], p[o + 2], p[o + 3]]);
                let (x, y) = (i32_at(16), i32_at(20));
                Some(Self {
                    command,
                    cmd: mav_cmd_of(command),
                    params: std::array::from_fn(|i| match i {
                        0..=3 => f32_at(4 * i),
                        4 => x as f32,
                        5 => y as f32,
                        _ => f32_at(24),
                    }),
                    int_frame: Some((Err(p[32]), x, y)),
                    target_system: p[30],
                    target_component: p[31],
                    confirmation: 0,
                    wants_ack: true,
                })
            }
            _ => None,
        }
    }
}

/// Identity of a command for retry detection: who sent it and what it says.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AckKey {
    peer: PeerId,
    system: u32,
    component: u8,
    command: u16,
    params: [u32; 7],
}

impl AckKey {
    pub fn new(peer: PeerId, h: &MavHeader, c: &CommandIn) -> Self {
        Self {
            peer,
            system: h.system_id,
            component: h.component_id,
            command: c.command,
            params: c.params.map(f32::to_bits),
        }
    }
}

/// Recent answers, so a retry (confirmation > 0, same command and params
/// within [`AckCache::RETRY_WINDOW_US`]) gets the first answer again without
/// being executed twice (a repeated take-off would restart the climb).
#[derive(Debug, Default)]
pub struct AckCache {
    recent: Vec<(AckKey, MavResult, u64)>,
    warned: Vec<(PeerId, u32)>,
    /// When each (peer, command, text) last got a refusal STATUSTEXT, µs.
    texted: Vec<(PeerId, u16, u64, u64)>,
}

impl AckCache {
    /// How long a command's answer is remembered, µs (simulation time).
    pub const RETRY_WINDOW_US: u64 = 3_000_000;

    pub fn get(&self, key: &AckKey, t_us: u64) -> Option<MavResult> {
        self.recent
            .iter()
            .rev()
            .find(|(k, _, t)| k == key && t_us.saturating_sub(*t) <= Self::RETRY_WINDOW_US)
            .map(|(_, r, _)| *r)
    }

    pub fn put(&mut self, key: AckKey, result: MavResult, t_us: u64) {
        self.recent
            .retain(|(_, _, t)| t_us.saturating_sub(*t) <= Self::RETRY_WINDOW_US);
        self.recent.push((key, result, t_us));
        if self.recent.len() > 64 {
            self.recent.remove(0);
        }
    }

    /// Whether the refusal `text` for `(peer, command)` may go out at `t_us`:
    /// the same text at most once per second of simulation time (a different
    /// reason always goes out; the table keeps 64 entries).
    pub fn text_due(&mut self, peer: PeerId, command: u16, text: &str, t_us: u64) -> bool {
        use std::hash::{Hash, Hasher};
        let mut h = std::collections::hash_map::DefaultHasher::new();
        text.hash(&mut h);
        let key = h.finish();
        match self
            .texted
            .iter_mut()
            .find(|e| e.0 == peer && e.1 == command && e.2 == key)
        {
            Some(e) if t_us.saturating_sub(e.3) < 1_000_000 => false,
            Some(e) => {
                e.3 = t_us;
                true
            }
            None => {
                if self.texted.len() >= 64 {
                    self.texted.remove(0);
                }
                self.texted.push((peer, command, key, t_us));
                true
            }
        }
    }

    /// True the first time `(peer, id)` is warned about (rate-limits texts
    /// about a stream of bad messages to one per peer and kind).
    pub fn warn_once(&mut self, peer: PeerId, id: u32) -> bool {
        if self.warned.contains(&(peer, id)) {
            false
        } else {
            self.warned.push((peer, id));
            true
        }
    }
}

/// The COMMAND_ACK for `cmd`, addressed to its sender.
pub fn ack_message(cmd: &CommandIn, result: MavResult, to: &MavHeader) -> MavMessage {
    MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
        // A number the dialect cannot name is acknowledged as the closest it
        // can: the raw path exists so such commands are answered at all.
        command: cmd.cmd.unwrap_or(MavCmd::MAV_CMD_NAV_WAYPOINT),
        result,
        progress: 0,
        result_param2: 0,
        target_system: to.system_id as u8,
        target_component: to.component_id,
    })
}

/// DO_CHANGE_SPEED requests up to this are capped at the vehicle's cruise
/// maximum; above it (1e30, overflowed values) they are refused as nonsense.
const SPEED_SANE_MAX_MPS: f64 = 100.0;

/// What an accepted command asks to be sent after its ACK.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Requested {
    Message(u32),
    /// AVAILABLE_MODES for mode index (1-based).
    Mode(u8),
    Interval(u32),
}

pub fn requested_messages(cmd: &CommandIn, flavour: crate::flavour::Flavour) -> Vec<Requested> {
    let p = cmd.params;
    match cmd.cmd {
        Some(MavCmd::MAV_CMD_REQUEST_MESSAGE) => {
            let id = p[0] as u32;
            if id == AVAILABLE_MODES_DATA::ID {
                let n = super::telemetry::mode_count(flavour);
                let index = p[1] as u8;
                if index == 0 {
                    (1..=n).map(Requested::Mode).collect()
                } else {
                    vec![Requested::Mode(index)]
                }
            } else {
                vec![Requested::Message(id)]
            }
        }
        #[allow(deprecated)]
        Some(MavCmd::MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES) => {
            vec![Requested::Message(AUTOPILOT_VERSION_DATA::ID)]
        }
        Some(MavCmd::MAV_CMD_GET_MESSAGE_INTERVAL) => vec![Requested::Interval(p[0] as u32)],
        _ => Vec::new(),
    }
}

/// MAVLink result of a commander refusal.
fn refused(r: Refusal) -> (MavResult, Option<String>) {
    // The commander already sent its reason as a STATUSTEXT event.
    match r {
        Refusal::NotNow(_) => (MavResult::MAV_RESULT_TEMPORARILY_REJECTED, None),
        Refusal::Denied(_) => (MavResult::MAV_RESULT_DENIED, None),
    }
}

pub(super) fn request(v: &mut Vehicle, req: Request) -> (MavResult, Option<String>) {
    match v.commander.request(v.t_us, req, v.healthy) {
        Ok(()) => (MavResult::MAV_RESULT_ACCEPTED, None),
        Err(e) => refused(e),
    }
}

fn denied(text: String) -> (MavResult, Option<String>) {
    (MavResult::MAV_RESULT_DENIED, Some(text))
}

/// A float parameter that must hold an integer in `[lo, hi]` (a message id,
/// a mode number, an index): the integer, or None for NaN, ±Inf, a fraction
/// or a value out of range. (`as` would turn NaN and −1 into 0, and 259 into
/// 255, silently naming something the sender did not.)
fn integer_param(x: f32, lo: u32, hi: u32) -> Option<u32> {
    let ok = x.is_finite() && x.fract() == 0.0 && x >= lo as f32 && x <= hi as f32;
    ok.then_some(x as u32)
}

/// The largest MAVLink 2 message id (24 bits).
const MAX_MESSAGE_ID: u32 = (1 << 24) - 1;

/// Longest stream interval accepted, µs: what MESSAGE_INTERVAL's i32 can
/// report (about 36 minutes). Longer, and infinite, intervals are garbage (and
/// would overflow the schedule's clock arithmetic).
const MAX_INTERVAL_US: f32 = i32::MAX as f32;

/// Largest |yaw| of a DO_REPOSITION, degrees (the mission items' limit).
const MAX_YAW_DEG: f32 = 360.0;

/// A commanded position in the world frame (NaN components: keep), from
/// COMMAND_INT's frame or COMMAND_LONG's degrees and metres AMSL.
pub(super) fn commanded_position(cmd: &CommandIn, r: &FrameRef) -> Result<[f64; 3], String> {
    let p = cmd.params;
    match cmd.int_frame {
        Some((frame, x, y)) => {
            let frame = frame.map_err(|n| format!("frame {n} not supported"))?;
            let item = MISSION_ITEM_INT_DATA {
                x,
                y,
                z: p[6],
                frame,
                ..Default::default()
            };
            let it = mission_frames::item_from_wire(&item, r).map_err(|(_, why)| why)?;
            it.pos_m
                .ok_or_else(|| "frame carries no position".to_string())
        }
        None => {
            let (lat, lon, alt) = (f64::from(p[4]), f64::from(p[5]), f64::from(p[6]));
            let z = alt - r.origin.alt_m;
            let given = lat.is_finite() && lon.is_finite() && !(lat == 0.0 && lon == 0.0);
            if given {
                if lat.abs() > 90.0 || lon.abs() > 180.0 {
                    return Err(format!("latitude/longitude {lat}, {lon} out of range"));
                }
                let w = r.origin.from_geodetic(lat, lon, r.origin.alt_m);
                Ok([w.x, w.y, z])
            } else {
                Ok([f64::NAN, f64::NAN, z])
            }
        }
    }
}

/// Yaw in degrees (NED, MAVLink's) → the paper's heading, NaN kept.
fn heading_of_yaw_deg(yaw_deg: f32) -> f64 {
    let y = f64::from(yaw_deg);
    if y.is_finite() {
        simlink::frames::heading_from_yaw_ned(y.to_radians())
    } else {
        f64::NAN
    }
}

/// Executes one command: its result and, for refusals decided here, the text.
/// The ArduPilot flavour answers the commands whose meaning differs first
/// (ardupilot.rs).
pub fn execute(
    gcs: &mut Gcs,
    peer: PeerId,
    cmd: &CommandIn,
    v: &mut Vehicle,
) -> (MavResult, Option<String>) {
    if gcs.flavour == crate::flavour::Flavour::Ardupilot {
        if let Some(r) = super::ardupilot::execute(gcs, peer, cmd, v) {
            return r;
        }
    }
    execute_common(gcs, peer, cmd, v)
}

/// The commands as both flavours (and PX4 alone) execute them.
pub(super) fn execute_common(
    gcs: &mut Gcs,
    peer: PeerId,
    cmd: &CommandIn,
    v: &mut Vehicle,
) -> (MavResult, Option<String>) {
    let p = cmd.params;
    let frames = FrameRef {
        origin: gcs.origin,
        home_z_m: v.commander.home_m().z,
    };
    let Some(c) = cmd.cmd else {
        return (
            MavResult::MAV_RESULT_UNSUPPORTED,
            Some(format!("Command {} not supported", cmd.command)),
        );
    };
    #[allow(deprecated)]
    match c {
        MavCmd::MAV_CMD_COMPONENT_ARM_DISARM => {
            let force = p[1] == FORCE_MAGIC;
            match p[0] {
                1.0 => request(v, Request::Arm { force }),
                0.0 => request(v, Request::Disarm { force }),
                x => denied(format!("ARM_DISARM param1 must be 0 or 1 (got {x})")),
            }
        }
        MavCmd::MAV_CMD_NAV_TAKEOFF => {
            let z = f64::from(p[6]);
            let height = if z.is_nan() {
                f64::NAN
            } else {
                match commanded_position(cmd, &frames) {
                    Ok(pos) if pos[2].is_finite() => pos[2],
                    Ok(_) => return denied("Takeoff altitude is not finite".into()),
                    Err(why) => return denied(format!("Takeoff: {why}")),
                }
            };
            if height.is_finite() && height < v.commander.home_m().z {
                return denied(format!(
                    "Takeoff altitude {:.2} m AMSL is below home ({:.2} m AMSL): param 7 is AMSL (PX4); NaN uses MIS_TAKEOFF_ALT",
                    p[6],
                    gcs.origin.alt_m + v.commander.home_m().z
                ));
            }
            request(v, Request::Takeoff { height_m: height })
        }
        MavCmd::MAV_CMD_NAV_LAND => request(v, Request::Land),
        MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH => request(v, Request::ReturnToLaunch),
        MavCmd::MAV_CMD_DO_SET_MODE => {
            let (Some(base), Some(main), Some(sub)) = (
                integer_param(p[0], 0, 255),
                integer_param(p[1], 0, 255),
                integer_param(p[2], 0, 255),
            ) else {
                return denied(format!(
                    "DO_SET_MODE: base {}, main {}, sub {} must be integers 0..255",
                    p[0], p[1], p[2]
                ));
            };
            if base & 1 == 0 {
                return denied(
                    "DO_SET_MODE: only custom modes (base mode flag CUSTOM_MODE_ENABLED)".into(),
                );
            }
            let custom = (main << 16) | (sub << 24);
            match FlightMode::from_custom_mode(custom) {
                Some(m) => request(v, Request::SetMode(m)),
                None => denied(format!(
                    "Mode main {} sub {} is not available on this vehicle",
                    p[1], p[2]
                )),
            }
        }
        MavCmd::MAV_CMD_DO_SET_STANDARD_MODE => match FlightMode::from_standard_mode(p[0] as u8) {
            Some(m) if p[0] >= 0.0 && p[0].fract() == 0.0 => request(v, Request::SetMode(m)),
            _ => denied(format!("Standard mode {} is not available", p[0])),
        },
        MavCmd::MAV_CMD_MISSION_START => {
            let first = if p[0].is_finite() && p[0] >= 0.0 {
                p[0] as u16
            } else {
                0
            };
            request(v, Request::MissionStart { first_item: first })
        }
        MavCmd::MAV_CMD_DO_REPOSITION => {
            if !(p[3].is_nan() || p[3].abs() <= MAX_YAW_DEG) {
                return denied(format!(
                    "Reposition: yaw {} deg not in [-{MAX_YAW_DEG}, {MAX_YAW_DEG}] (NaN keeps it)",
                    p[3]
                ));
            }
            let pos = match commanded_position(cmd, &frames) {
                Ok(pos) => pos,
                Err(why) => return denied(format!("Reposition: {why}")),
            };
            request(
                v,
                Request::Reposition {
                    pos_m: pos,
                    yaw_rad: heading_of_yaw_deg(p[3]),
                },
            )
        }
        MavCmd::MAV_CMD_DO_ORBIT if v.commander.config().profile.has_orbit() => {
            // p1 radius (> 0 clockwise), p2 speed, p3 yaw behaviour, p4 orbits
            // (rad), p5/p6/p7 (x/y/z) the centre: NaN = here (COMMAND_INT:
            // INT32_MAX), altitude NaN = the current height.
            let yaw = match crate::commander::orbit::OrbitYaw::from_param(p[2]) {
                Ok(y) => y,
                Err(why) => return denied(why),
            };
            let center = match cmd.int_frame {
                Some((_, x, y)) if x == i32::MAX || y == i32::MAX => {
                    let z = if p[6].is_nan() {
                        f64::NAN
                    } else {
                        match commanded_position(
                            &CommandIn {
                                int_frame: cmd.int_frame.map(|(f, _, _)| (f, 0, 0)),
                                ..*cmd
                            },
                            &frames,
                        ) {
                            Ok(pos) => pos[2],
                            Err(why) => return denied(format!("Orbit: {why}")),
                        }
                    };
                    [f64::NAN, f64::NAN, z]
                }
                _ => match commanded_position(cmd, &frames) {
                    Ok(pos) => pos,
                    Err(why) => return denied(format!("Orbit: {why}")),
                },
            };
            // PX4 reads DO_ORBIT's param 7 as AMSL whatever COMMAND_INT's
            // frame says, and MAVSDK relies on it (its do_orbit sends an
            // absolute altitude in COMMAND_INT's default frame,
            // GLOBAL_RELATIVE_ALT): so do we, for the global frames.
            let mut center = center;
            if let Some((Ok(frame), _, _)) = cmd.int_frame {
                use MavFrame::*;
                if matches!(
                    frame,
                    MAV_FRAME_GLOBAL
                        | MAV_FRAME_GLOBAL_INT
                        | MAV_FRAME_GLOBAL_RELATIVE_ALT
                        | MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
                        | MAV_FRAME_GLOBAL_TERRAIN_ALT
                        | MAV_FRAME_GLOBAL_TERRAIN_ALT_INT
                ) {
                    center[2] = f64::from(p[6]) - gcs.origin.alt_m;
                }
            }
            request(
                v,
                Request::Orbit(crate::commander::orbit::OrbitRequest {
                    radius_m: f64::from(p[0]),
                    speed_mps: f64::from(p[1]),
                    yaw,
                    center_m: center,
                    orbits_rad: f64::from(p[3]),
                }),
            )
        }
        MavCmd::MAV_CMD_DO_CHANGE_SPEED => {
            let speed = f64::from(p[1]);
            if speed == -1.0 || speed.is_nan() {
                return (MavResult::MAV_RESULT_ACCEPTED, None);
            }
            // Speed type 2/3 (climb, descent): the climb and descent here are
            // the take-off and landing profiles, not a settable speed.
            if p[0] == 2.0 || p[0] == 3.0 {
                return denied(format!(
                    "Speed: {} speed is not settable on this vehicle",
                    if p[0] == 2.0 { "climb" } else { "descent" }
                ));
            }
            // More than the Qball can fly (but a plausible speed): fly what it
            // can and say so, as a script written for a faster vehicle expects.
            let max = v
                .params
                .get("MPC_XY_CRUISE")
                .and_then(|(i, _)| v.params.get_index(i))
                .map_or(3.0, |(d, _)| d.max);
            let (fly, note) = if speed > max && speed <= SPEED_SANE_MAX_MPS {
                (
                    max,
                    Some(format!(
                        "Speed: {speed} m/s asked, flying {max} m/s (MPC_XY_CRUISE maximum, the Qball's limit)"
                    )),
                )
            } else {
                (speed, None)
            };
            match v.params.set("MPC_XY_CRUISE", fly) {
                Ok(_) => {
                    v.commander
                        .set_config(crate::commander::CommanderConfig::from_extra(
                            v.params.extra(),
                        ));
                    (MavResult::MAV_RESULT_ACCEPTED, note)
                }
                Err(e) => denied(format!("Speed: {e}")),
            }
        }
        MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL => {
            let Some(id) = integer_param(p[0], 0, MAX_MESSAGE_ID) else {
                return denied(format!(
                    "SET_MESSAGE_INTERVAL: message id {} is no id",
                    p[0]
                ));
            };
            // −1 (any negative, as PX4) stops the stream, 0 is the default rate.
            if !p[1].is_finite() || p[1] > MAX_INTERVAL_US {
                return denied(format!(
                    "SET_MESSAGE_INTERVAL: interval {} us not in [-1, {MAX_INTERVAL_US}]",
                    p[1]
                ));
            }
            if gcs.set_interval(peer, id, f64::from(p[1])) {
                (MavResult::MAV_RESULT_ACCEPTED, None)
            } else {
                denied(format!("Message {id} cannot be streamed"))
            }
        }
        MavCmd::MAV_CMD_GET_MESSAGE_INTERVAL => match integer_param(p[0], 0, MAX_MESSAGE_ID) {
            Some(_) => (MavResult::MAV_RESULT_ACCEPTED, None),
            None => denied(format!(
                "GET_MESSAGE_INTERVAL: message id {} is no id",
                p[0]
            )),
        },
        MavCmd::MAV_CMD_REQUEST_MESSAGE => {
            let Some(id) = integer_param(p[0], 0, MAX_MESSAGE_ID) else {
                return denied(format!("REQUEST_MESSAGE: message id {} is no id", p[0]));
            };
            let modes = u32::from(super::telemetry::mode_count(gcs.flavour));
            if id == AVAILABLE_MODES_DATA::ID && integer_param(p[1], 0, modes).is_none() {
                return denied(format!(
                    "REQUEST_MESSAGE AVAILABLE_MODES: index {} not in 0..={modes}",
                    p[1]
                ));
            }
            if super::telemetry::is_supported(id) || id == AVAILABLE_MODES_DATA::ID {
                (MavResult::MAV_RESULT_ACCEPTED, None)
            } else {
                (
                    MavResult::MAV_RESULT_UNSUPPORTED,
                    Some(format!("Message {id} cannot be requested")),
                )
            }
        }
        MavCmd::MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES => (MavResult::MAV_RESULT_ACCEPTED, None),
        MavCmd::MAV_CMD_PREFLIGHT_STORAGE => storage(gcs, p[0], v),
        _ => (
            MavResult::MAV_RESULT_UNSUPPORTED,
            Some(format!("Command {} not supported", cmd.command)),
        ),
    }
}

/// PREFLIGHT_STORAGE param 1: 0 load the parameter file, 1 save it, 2 reset
/// to defaults. Loading or resetting changes gains, so it needs disarmed.
fn storage(gcs: &mut Gcs, action: f32, v: &mut Vehicle) -> (MavResult, Option<String>) {
    let path = gcs.param_file().to_path_buf();
    let reload = |v: &mut Vehicle| {
        *v.new_config = Some(v.params.config().autopilot.clone());
        v.commander
            .set_config(crate::commander::CommanderConfig::from_extra(
                v.params.extra(),
            ));
    };
    match action {
        1.0 => match v.params.save(&path) {
            Ok(()) => {
                gcs.log_event(v.t_us, &format!("PARAMS saved to {}", path.display()));
                (MavResult::MAV_RESULT_ACCEPTED, None)
            }
            Err(e) => (
                MavResult::MAV_RESULT_FAILED,
                Some(format!("Parameter save failed: {e}")),
            ),
        },
        a if (a == 0.0 || a == 2.0) && v.commander.armed() => (
            MavResult::MAV_RESULT_TEMPORARILY_REJECTED,
            Some("Parameter load/reset denied: disarm first".into()),
        ),
        0.0 => match v.params.load(&path) {
            Ok(n) => {
                reload(v);
                gcs.log_event(
                    v.t_us,
                    &format!("PARAMS loaded {n} from {}", path.display()),
                );
                (MavResult::MAV_RESULT_ACCEPTED, None)
            }
            Err(e) => (
                MavResult::MAV_RESULT_FAILED,
                Some(format!("Parameter load failed: {e}")),
            ),
        },
        2.0 => {
            *v.params = crate::params::ParamTable::new(
                crate::config::Config {
                    gcs: v.params.config().gcs.clone(),
                    link: v.params.config().link.clone(),
                    sim: v.params.config().sim.clone(),
                    profile: v.params.config().profile,
                    ..Default::default()
                },
                // The profile's defaults (px4-sitl's fence, take-off height).
                crate::params::ExtraParams::for_profile(v.params.config().profile),
            );
            reload(v);
            gcs.log_event(v.t_us, "PARAMS reset to defaults");
            (MavResult::MAV_RESULT_ACCEPTED, None)
        }
        a => denied(format!(
            "PREFLIGHT_STORAGE param1 {a} not supported (0, 1, 2)"
        )),
    }
}

/// SET_POSITION_TARGET_LOCAL_NED → an off-board target in the world frame.
/// MAV_FRAME_LOCAL_NED: as given. MAV_FRAME_BODY_NED (PX4's meaning):
/// velocity and acceleration in the heading-aligned frame, position relative
/// to the vehicle in that frame. Type-mask bits mark fields to ignore; a
/// non-finite value in a field the mask keeps is ignored too. A finite value
/// beyond the mission items' sanity limits (`mission::items::limits`: 1000 m,
/// 20 m/s, 50 m/s², 100 rad, 20 rad/s) refuses the whole set-point: it is
/// garbage (1e30, degrees for radians), and the commander's geofence check
/// sees only complete positions, so a 1e30 x with y left out would be flown.
pub fn offboard_target(
    s: &SET_POSITION_TARGET_LOCAL_NED_DATA,
    est: Option<&VehicleState>,
) -> Result<OffboardTarget, String> {
    use PositionTargetTypemask as M;
    let m = s.type_mask;
    let pick = |v: f32, bit: M| {
        if m.contains(bit) || !v.is_finite() {
            f64::NAN
        } else {
            f64::from(v)
        }
    };
    let pos_ned = [
        pick(s.x, M::POSITION_TARGET_TYPEMASK_X_IGNORE),
        pick(s.y, M::POSITION_TARGET_TYPEMASK_Y_IGNORE),
        pick(s.z, M::POSITION_TARGET_TYPEMASK_Z_IGNORE),
    ];
    let vel_ned = [
        pick(s.vx, M::POSITION_TARGET_TYPEMASK_VX_IGNORE),
        pick(s.vy, M::POSITION_TARGET_TYPEMASK_VY_IGNORE),
        pick(s.vz, M::POSITION_TARGET_TYPEMASK_VZ_IGNORE),
    ];
    let acc_ned = [
        pick(s.afx, M::POSITION_TARGET_TYPEMASK_AX_IGNORE),
        pick(s.afy, M::POSITION_TARGET_TYPEMASK_AY_IGNORE),
        pick(s.afz, M::POSITION_TARGET_TYPEMASK_AZ_IGNORE),
    ];
    let yaw = pick(s.yaw, M::POSITION_TARGET_TYPEMASK_YAW_IGNORE);
    let yaw_rate = pick(s.yaw_rate, M::POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE);
    {
        use mission::items::limits::*;
        let fields: [(&str, &[f64], f64, &str); 5] = [
            ("position", &pos_ned, MAX_COORD_M, "m"),
            ("velocity", &vel_ned, MAX_SPEED_MPS, "m/s"),
            ("acceleration", &acc_ned, MAX_ACC_MPS2, "m/s²"),
            ("yaw", &[yaw], MAX_ANGLE_RAD, "rad"),
            ("yaw rate", &[yaw_rate], MAX_RATE_RADPS, "rad/s"),
        ];
        for (name, values, limit, unit) in fields {
            if let Some(v) = values.iter().find(|v| v.abs() > limit) {
                return Err(format!(
                    "Set-point ignored: {name} {v:e} beyond ±{limit} {unit}"
                ));
            }
        }
    }
    let world = simlink::frames::world_from_ned3;
    let (pos, vel, acc) = match s.coordinate_frame {
        MavFrame::MAV_FRAME_LOCAL_NED => (world(pos_ned), world(vel_ned), world(acc_ned)),
        MavFrame::MAV_FRAME_BODY_NED => {
            let Some(e) = est else {
                return Err("BODY_NED set-point ignored: no position estimate".into());
            };
            let psi = crate::control::heading(&e.rot);
            let (sn, cs) = psi.sin_cos();
            // Heading frame (x forward, y left, z up) → world: rotate by ψ.
            let rot = |v: [f64; 3]| {
                let w = world(v);
                [cs * w[0] - sn * w[1], sn * w[0] + cs * w[1], w[2]]
            };
            let rel = rot(pos_ned);
            let p = [e.pos_m.x + rel[0], e.pos_m.y + rel[1], e.pos_m.z + rel[2]];
            (p, rot(vel_ned), rot(acc_ned))
        }
        f => {
            return Err(format!(
                "SET_POSITION_TARGET_LOCAL_NED frame {} not supported (LOCAL_NED, BODY_NED)",
                f as u8
            ))
        }
    };
    let target = OffboardTarget {
        pos_m: pos,
        vel_mps: vel,
        acc_mps2: acc,
        yaw_rad: if yaw.is_finite() {
            simlink::frames::heading_from_yaw_ned(yaw)
        } else {
            f64::NAN
        },
        yaw_rate_radps: -yaw_rate,
    };
    if !target.is_usable() {
        return Err("Set-point ignored: position, velocity and acceleration all masked".into());
    }
    Ok(target)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A socket-free ground-station side and a vehicle on the floor,
    /// disarmed, with a position estimate: `execute`'s answer to `cmd`.
    fn answer(cmd: &CommandIn) -> MavResult {
        let mut gcs = Gcs::open(&super::super::GcsSetup {
            links: Vec::new(),
            tcp_port: None,
            system_id: 1,
            log_dir: None,
            param_file: std::env::temp_dir().join("qball-commands-test-params.txt"),
            origin: Default::default(),
            rate_mult: 1.0,
            signing: None,
        })
        .expect("no sockets to open");
        let mut commander = crate::commander::Commander::new(
            crate::commander::CommanderConfig::default(),
            qball::Vec3::zeros(),
            0.0,
        );
        let mut params = crate::params::ParamTable::new(
            crate::config::Config::default(),
            crate::params::ExtraParams::default(),
        );
        let mut new_config = None;
        let est = VehicleState::at_rest(qball::Vec3::zeros());
        let mut v = Vehicle {
            t_us: 1_000_000,
            commander: &mut commander,
            params: &mut params,
            new_config: &mut new_config,
            healthy: true,
            est: Some(&est),
        };
        execute(&mut gcs, 0, cmd, &mut v).0
    }

    fn long(command: MavCmd, p: [f32; 7]) -> MavResult {
        answer(&CommandIn::from_long(&COMMAND_LONG_DATA {
            param1: p[0],
            param2: p[1],
            param3: p[2],
            param4: p[3],
            param5: p[4],
            param6: p[5],
            param7: p[6],
            command,
            target_system: 1,
            target_component: 1,
            confirmation: 0,
        }))
    }

    #[test]
    fn integer_params_take_integers_only() {
        assert_eq!(integer_param(3.0, 0, 255), Some(3));
        assert_eq!(integer_param(0.0, 0, 255), Some(0));
        for bad in [f32::NAN, f32::INFINITY, -1.0, 3.5, 256.0, 1e30] {
            assert_eq!(integer_param(bad, 0, 255), None, "{bad}");
        }
    }

    #[test]
    fn message_ids_and_intervals_must_be_numbers_that_fit() {
        use MavCmd::*;
        use MavResult::*;
        let lpos = LOCAL_POSITION_NED_DATA::ID as f32;
        let interval = |id: f32, us: f32| {
            long(
                MAV_CMD_SET_MESSAGE_INTERVAL,
                [id, us, 0.0, 0.0, 0.0, 0.0, 0.0],
            )
        };
        assert_eq!(interval(lpos, 1e5), MAV_RESULT_ACCEPTED);
        assert_eq!(interval(lpos, -1.0), MAV_RESULT_ACCEPTED, "off");
        assert_eq!(interval(lpos, 0.0), MAV_RESULT_ACCEPTED, "default");
        // An infinite or huge interval used to overflow the schedule's
        // `t + interval` (a panic with overflow checks, every tick without).
        for us in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY, 1e30, 3e9] {
            assert_eq!(interval(lpos, us), MAV_RESULT_DENIED, "interval {us}");
        }
        // NaN and -1 used to become message 0 (HEARTBEAT), 30.5 message 30.
        for id in [f32::NAN, -1.0, 30.5, 1e30] {
            assert_eq!(interval(id, 1e5), MAV_RESULT_DENIED, "id {id}");
            let r = long(MAV_CMD_REQUEST_MESSAGE, [id, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]);
            assert_eq!(r, MAV_RESULT_DENIED, "REQUEST_MESSAGE {id}");
            let r = long(
                MAV_CMD_GET_MESSAGE_INTERVAL,
                [id, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            );
            assert_eq!(r, MAV_RESULT_DENIED, "GET_MESSAGE_INTERVAL {id}");
        }
        let r = long(
            MAV_CMD_REQUEST_MESSAGE,
            [99999.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        );
        assert_eq!(r, MAV_RESULT_UNSUPPORTED, "a real id we do not send");
        let modes = AVAILABLE_MODES_DATA::ID as f32;
        for (index, want) in [
            (0.0, MAV_RESULT_ACCEPTED),
            (7.0, MAV_RESULT_ACCEPTED),
            (8.0, MAV_RESULT_DENIED),
            (99.0, MAV_RESULT_DENIED),
            (f32::NAN, MAV_RESULT_DENIED),
        ] {
            let r = long(
                MAV_CMD_REQUEST_MESSAGE,
                [modes, index, 0.0, 0.0, 0.0, 0.0, 0.0],
            );
            assert_eq!(r, want, "AVAILABLE_MODES index {index}");
        }
    }

    #[test]
    fn mode_numbers_are_not_truncated() {
        use MavResult::*;
        let mode = |p: [f32; 3]| {
            long(
                MavCmd::MAV_CMD_DO_SET_MODE,
                [p[0], p[1], p[2], 0.0, 0.0, 0.0, 0.0],
            )
        };
        assert_eq!(mode([1.0, 4.0, 3.0]), MAV_RESULT_ACCEPTED, "AUTO.LOITER");
        // 259 & 0xff is POSCTL's 3, 3.5 as u32 is 3, 262 & 0xff LAND's 6.
        for p in [
            [1.0, 259.0, 0.0],
            [1.0, 3.5, 0.0],
            [1.0, 4.0, 262.0],
            [257.0, 3.0, 0.0],
        ] {
            assert_eq!(mode(p), MAV_RESULT_DENIED, "{p:?}");
        }
    }

    #[test]
    fn reposition_yaw_and_unknown_frames_are_refused() {
        use MavResult::*;
        let nan = f32::NAN;
        let r = long(
            MavCmd::MAV_CMD_DO_REPOSITION,
            [nan, 0.0, 0.0, 1e30, nan, nan, nan],
        );
        assert_eq!(r, MAV_RESULT_DENIED, "yaw 1e30 deg");
        let r = long(
            MavCmd::MAV_CMD_DO_REPOSITION,
            [nan, 0.0, 0.0, 90.0, nan, nan, nan],
        );
        assert_eq!(
            r, MAV_RESULT_TEMPORARILY_REJECTED,
            "a good one, on the floor"
        );
        // COMMAND_INT DO_REPOSITION with frame 77: the dialect cannot decode
        // it, so it comes raw; it used to be read as a COMMAND_LONG with
        // zeros for the position.
        let mut p = vec![0u8; 35];
        p[24..28].copy_from_slice(&(-1.0f32).to_le_bytes());
        p[28..30].copy_from_slice(&(MavCmd::MAV_CMD_DO_REPOSITION as u16).to_le_bytes());
        p[30] = 1;
        p[31] = 1;
        p[32] = 77;
        let c = CommandIn::from_raw(75, &p).unwrap();
        assert_eq!(c.int_frame, Some((Err(77), 0, 0)));
        assert_eq!(c.params[6], -1.0, "z read");
        assert_eq!(answer(&c), MAV_RESULT_DENIED);
    }

    fn sp(mask: u16, frame: MavFrame) -> SET_POSITION_TARGET_LOCAL_NED_DATA {
        SET_POSITION_TARGET_LOCAL_NED_DATA {
            x: 1.0,
            y: 2.0,
            z: -3.0,
            vx: 0.1,
            vy: 0.2,
            vz: -0.3,
            afx: 0.01,
            afy: 0.02,
            afz: -0.03,
            yaw: 0.5,
            yaw_rate: 0.1,
            type_mask: PositionTargetTypemask::from_bits_truncate(mask),
            coordinate_frame: frame,
            ..Default::default()
        }
    }

    #[test]
    fn local_ned_is_flipped_into_the_world() {
        let t = offboard_target(&sp(0, MavFrame::MAV_FRAME_LOCAL_NED), None).unwrap();
        assert_eq!(t.pos_m, [1.0, -2.0, 3.0]);
        assert!((t.vel_mps[1] + 0.2).abs() < 1e-6 && (t.vel_mps[2] - 0.3).abs() < 1e-6);
        assert!((t.acc_mps2[2] - 0.03).abs() < 1e-6);
        assert!(
            (t.yaw_rad + 0.5).abs() < 1e-6,
            "NED yaw +0.5 is heading −0.5"
        );
        assert!((t.yaw_rate_radps + 0.1).abs() < 1e-6);
    }

    #[test]
    fn type_mask_classes() {
        // Position only (0b110111111000 = 3576), velocity only (3527),
        // acceleration only (3135), yaw ignored keeps yaw rate, and both.
        let f = MavFrame::MAV_FRAME_LOCAL_NED;
        let pos = offboard_target(&sp(3576, f), None).unwrap();
        assert!(pos.pos_m.iter().all(|x| x.is_finite()));
        assert!(pos.vel_mps.iter().all(|x| x.is_nan()));
        assert!(pos.yaw_rad.is_nan() && pos.yaw_rate_radps.is_nan());
        let vel = offboard_target(&sp(3527, f), None).unwrap();
        assert!(vel.pos_m.iter().all(|x| x.is_nan()));
        assert!(vel.vel_mps.iter().all(|x| x.is_finite()));
        let acc = offboard_target(&sp(3135, f), None).unwrap();
        assert!(acc.acc_mps2.iter().all(|x| x.is_finite()));
        assert!(acc.vel_mps.iter().all(|x| x.is_nan()));
        let rate = offboard_target(&sp(1024, f), None).unwrap();
        assert!(rate.yaw_rad.is_nan() && rate.yaw_rate_radps.is_finite());
        let all_masked = offboard_target(&sp(0b1111_1111_1111, f), None);
        assert!(all_masked.is_err());
    }

    #[test]
    fn body_ned_is_relative_and_heading_aligned() {
        // Vehicle at (1, 1, 1) heading +90° (nose to world +y = West).
        let mut e = VehicleState::at_rest(qball::Vec3::new(1.0, 1.0, 1.0));
        e.rot = qball::so3::exp(&qball::Vec3::new(0.0, 0.0, std::f64::consts::FRAC_PI_2));
        let mut s = sp(0, MavFrame::MAV_FRAME_BODY_NED);
        s.x = 1.0; // one metre forward
        s.y = 0.0;
        s.z = 0.0;
        s.vx = 0.5;
        s.vy = 0.0;
        s.vz = 0.0;
        let t = offboard_target(&s, Some(&e)).unwrap();
        assert!((t.pos_m[0] - 1.0).abs() < 1e-9 && (t.pos_m[1] - 2.0).abs() < 1e-9);
        assert!(t.vel_mps[0].abs() < 1e-9 && (t.vel_mps[1] - 0.5).abs() < 1e-7);
        assert!(offboard_target(&s, None).is_err(), "needs an estimate");
    }

    #[test]
    fn garbage_values_refuse_the_set_point() {
        let f = MavFrame::MAV_FRAME_LOCAL_NED;
        let ok = sp(0, f);
        assert!(offboard_target(&ok, None).is_ok());
        // 1e30 in x with y left out bypassed the geofence (only complete
        // positions are checked) and was flown.
        let mut s = sp(0, f);
        s.x = 1e30;
        s.y = f32::NAN;
        assert!(offboard_target(&s, None).is_err(), "x 1e30");
        let bad: [fn(&mut SET_POSITION_TARGET_LOCAL_NED_DATA); 6] = [
            |s| s.z = -1001.0,
            |s| s.vx = 1e30,
            |s| s.vz = -21.0,
            |s| s.afy = 51.0,
            |s| s.yaw = 1e30,
            |s| s.yaw_rate = -21.0,
        ];
        for (i, b) in bad.iter().enumerate() {
            let mut s = sp(0, f);
            b(&mut s);
            assert!(offboard_target(&s, None).is_err(), "case {i}: {s:?}");
        }
        // Masked out, a garbage value is not looked at; a non-finite one is
        // left out, as before.
        let mut s = sp(type_mask_velocity_ignored(), f);
        s.vx = 1e30;
        assert!(offboard_target(&s, None).is_ok());
        let mut s = sp(0, f);
        s.vx = f32::INFINITY;
        assert!(offboard_target(&s, None).unwrap().vel_mps[0].is_nan());
    }

    /// Velocity bits 3..5 set: velocity ignored.
    fn type_mask_velocity_ignored() -> u16 {
        0b111 << 3
    }

    #[test]
    fn other_frames_are_refused() {
        let r = offboard_target(&sp(0, MavFrame::MAV_FRAME_GLOBAL), None);
        assert!(r.is_err());
    }

    #[test]
    fn raw_commands_decode() {
        let mut p = vec![0u8; 33];
        p[0..4].copy_from_slice(&1.5f32.to_le_bytes());
        p[28..30].copy_from_slice(&50000u16.to_le_bytes());
        p[30] = 1;
        p[32] = 2;
        let c = CommandIn::from_raw(76, &p[..31]).unwrap();
        assert_eq!(c.command, 50000);
        assert_eq!(c.cmd, None);
        assert_eq!(c.params[0], 1.5);
        assert_eq!(c.target_system, 1);
        assert_eq!(c.confirmation, 0, "truncated payload zero-extended");
        assert!(CommandIn::from_raw(0, &p).is_none());
    }

    #[test]
    fn retries_are_remembered_for_three_seconds() {
        let h = MavHeader {
            system_id: 255,
            component_id: 190,
            sequence: 0,
        };
        let c = CommandIn::from_long(&COMMAND_LONG_DATA {
            command: MavCmd::MAV_CMD_NAV_TAKEOFF,
            ..Default::default()
        });
        let k = AckKey::new(3, &h, &c);
        let mut cache = AckCache::default();
        cache.put(k, MavResult::MAV_RESULT_ACCEPTED, 1_000_000);
        assert_eq!(
            cache.get(&k, 2_000_000),
            Some(MavResult::MAV_RESULT_ACCEPTED)
        );
        assert_eq!(cache.get(&k, 4_000_001), None);
        let other = AckKey::new(4, &h, &c);
        assert_eq!(cache.get(&other, 2_000_000), None, "another peer");
    }
}
