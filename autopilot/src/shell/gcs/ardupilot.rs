//! The ArduPilot flavour's ground-station side (`--flavour ardupilot`,
//! docs/mavlink.md "Flavours"): what differs from the PX4 dialect, as
//! ArduCopter does it. Followed, not copied:
//! - mode numbers: ArduCopter/mode.h; mode changes by DO_SET_MODE (param 1
//!   CUSTOM_MODE_ENABLED, param 2 the number) and SET_MODE (custom_mode the
//!   number): libraries/GCS_MAVLink/GCS_Common.cpp `handle_set_mode` /
//!   `_set_mode_common`;
//! - NAV_TAKEOFF: ArduCopter/GCS_Mavlink.cpp (param 7 = altitude above home,
//!   m) and takeoff.cpp `Mode::do_user_takeoff` (armed, landed, a mode with a
//!   user take-off, the altitude above the vehicle);
//! - GUIDED: ArduCopter/mode_guided.cpp (a position target is held until the
//!   next one; no stream rule), DO_REPOSITION in GUIDED or with
//!   MAV_DO_REPOSITION_FLAGS_CHANGE_MODE, MISSION_ITEM(_INT) with current = 2
//!   (GCS_Common.cpp `handle_mission_item` → `handle_guided_request`, which
//!   ArduCopter's mode_auto.cpp `do_guided` allows in GUIDED only);
//! - AUTO from the ground: mode_auto.cpp `init` refuses a mission that does
//!   not start with a take-off ("Auto: Missing Takeoff Cmd");
//! - MAVProxy's `land` (DO_LAND_START) lands where the vehicle is (no
//!   DO_LAND_START markers in missions here);
//! - missions: seq 0 is home (AP_Mission), sent on download, skipped on upload;
//! - PARAM_VALUE of integer parameters C-cast (ArduPilot's encoding), not
//!   PX4's bytewise.

use super::commands::{self, CommandIn};
use super::links::{Incoming, PeerId};
use super::mission_frames::{self, FrameRef};
use super::param_proto::Reply;
use super::{Gcs, Vehicle};
use crate::commander::Request;
use crate::flavour::{self, copter, CopterModeState};
use crate::modes::FlightMode;
use mavlink::dialects::common::*;

type Answer = (MavResult, Option<String>);

fn temporarily(text: String) -> Answer {
    (MavResult::MAV_RESULT_TEMPORARILY_REJECTED, Some(text))
}

fn denied(text: String) -> Answer {
    (MavResult::MAV_RESULT_DENIED, Some(text))
}

/// The commands whose ArduCopter meaning differs from PX4's; None: the common
/// handling (commands.rs) applies.
pub fn execute(gcs: &mut Gcs, peer: PeerId, cmd: &CommandIn, v: &mut Vehicle) -> Option<Answer> {
    let p = cmd.params;
    let shown = gcs.copter.shown(v.commander.mode());
    Some(match cmd.cmd? {
        MavCmd::MAV_CMD_DO_SET_MODE => {
            let (base, number) = (p[0], p[1]);
            let ok = |x: f32| x.is_finite() && x.fract() == 0.0 && (0.0..=255.0).contains(&x);
            if !ok(base) || !ok(number) {
                return Some(denied(format!(
                    "DO_SET_MODE: base {base}, mode {number} must be integers 0..255"
                )));
            }
            if (base as u32) & 1 == 0 {
                return Some(denied(
                    "DO_SET_MODE: only custom modes (base mode flag CUSTOM_MODE_ENABLED)".into(),
                ));
            }
            set_mode(gcs, number as u32, v)
        }
        // The standard mode as AVAILABLE_MODES lists it (telemetry.rs): the
        // first ArduCopter mode advertising it, selected as DO_SET_MODE would
        // (so ALTITUDE_HOLD is ALT_HOLD, POSITION_HOLD LOITER).
        MavCmd::MAV_CMD_DO_SET_STANDARD_MODE => {
            let want = p[0];
            let n = (want.is_finite() && want.fract() == 0.0 && want > 0.0 && want < 256.0)
                .then(|| copter_of_standard(want as u8))
                .flatten();
            match n {
                Some(n) => set_mode(gcs, n, v),
                None => denied(format!("Standard mode {want} is not available")),
            }
        }
        MavCmd::MAV_CMD_NAV_TAKEOFF => {
            let alt = f64::from(p[6]);
            if !alt.is_finite() || alt <= 0.0 {
                return Some(denied(format!(
                    "Takeoff: altitude {} m must be above home (param 7 is metres above home)",
                    p[6]
                )));
            }
            if !v.commander.armed() {
                return Some(temporarily("Takeoff: arm first".into()));
            }
            if !on_floor(v) {
                return Some(temporarily("Takeoff: already flying".into()));
            }
            if !flavour::has_user_takeoff(shown) {
                return Some(temporarily(format!(
                    "Takeoff: not in {} (GUIDED, LOITER, POSHOLD or ALT_HOLD take off)",
                    flavour::copter_name(shown)
                )));
            }
            let height_m = v.commander.home_m().z + alt;
            commands::request(v, Request::Takeoff { height_m })
        }
        MavCmd::MAV_CMD_DO_REPOSITION => {
            // MAV_DO_REPOSITION_FLAGS_CHANGE_MODE (bit 0 of param 2).
            let change_mode = p[1].is_finite() && (p[1] as u32) & 1 == 1;
            if shown != copter::GUIDED && !change_mode {
                return Some(temporarily(format!(
                    "Reposition: not in GUIDED ({}); switch or set MAV_DO_REPOSITION_FLAGS_CHANGE_MODE",
                    flavour::copter_name(shown)
                )));
            }
            let r = commands::execute_common(gcs, peer, cmd, v);
            if r.0 == MavResult::MAV_RESULT_ACCEPTED {
                gcs.copter.select(copter::GUIDED);
            }
            r
        }
        MavCmd::MAV_CMD_MISSION_START => {
            if let Err(why) = auto_allowed(v) {
                return Some(temporarily(why));
            }
            let r = commands::execute_common(gcs, peer, cmd, v);
            if r.0 == MavResult::MAV_RESULT_ACCEPTED {
                gcs.copter.select(copter::AUTO);
            }
            r
        }
        // MAVProxy's `land` sends DO_LAND_START. Missions here carry no
        // DO_LAND_START marker to jump to, so it lands where the vehicle is,
        // as LAND does.
        MavCmd::MAV_CMD_DO_LAND_START => {
            let r = commands::request(v, Request::Land);
            if r.0 == MavResult::MAV_RESULT_ACCEPTED {
                gcs.copter.select(copter::LAND);
            }
            r
        }
        MavCmd::MAV_CMD_NAV_LAND | MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH => {
            let r = commands::execute_common(gcs, peer, cmd, v);
            if r.0 == MavResult::MAV_RESULT_ACCEPTED {
                gcs.copter
                    .select(if cmd.cmd == Some(MavCmd::MAV_CMD_NAV_LAND) {
                        copter::LAND
                    } else {
                        copter::RTL
                    });
            }
            r
        }
        _ => return None,
    })
}

/// On the floor: within the land detector's airborne height of home
/// (ArduCopter's `land_complete`; the commander's land detector needs a
/// still second after arming to say "landed" again).
fn on_floor(v: &Vehicle) -> bool {
    match v.est {
        Some(e) => e.pos_m.z - v.commander.home_m().z < crate::commander::LandDetector::AIRBORNE_M,
        None => v.commander.landed(),
    }
}

/// AUTO from the ground needs the mission to begin with a take-off
/// (mode_auto.cpp: "Auto: Missing Takeoff Cmd").
fn auto_allowed(v: &Vehicle) -> Result<(), String> {
    let first = v.commander.mission().sequence.legs.first();
    if on_floor(v) && !matches!(first, Some(mission::Leg::Takeoff(_)) | None) {
        return Err(
            "Auto: Missing Takeoff Cmd (on the ground the mission's first item must be NAV_TAKEOFF)"
                .into(),
        );
    }
    Ok(())
}

/// Selects ArduCopter mode `n` (DO_SET_MODE and SET_MODE).
fn set_mode(gcs: &mut Gcs, n: u32, v: &mut Vehicle) -> Answer {
    let Some(mode) = flavour::behaviour(n) else {
        let list: Vec<String> = flavour::SUPPORTED
            .iter()
            .map(|&m| flavour::copter_name(m))
            .collect();
        return denied(format!(
            "Mode {n} ({}) not available here; modes: {}",
            flavour::copter_name(n),
            list.join(", ")
        ));
    };
    if mode == FlightMode::Mission {
        if let Err(why) = auto_allowed(v) {
            return temporarily(why);
        }
    }
    let r = commands::request(v, Request::SetMode(mode));
    if r.0 == MavResult::MAV_RESULT_ACCEPTED {
        gcs.copter.select(n);
    }
    r
}

/// The first ArduCopter mode whose AVAILABLE_MODES entry is standard mode
/// `std` (None: no mode here is; NON_STANDARD is never one).
fn copter_of_standard(std: u8) -> Option<u32> {
    let n = super::telemetry::mode_count(flavour::Flavour::Ardupilot);
    (1..=n).find_map(
        |i| match super::telemetry::available_mode(flavour::Flavour::Ardupilot, i) {
            Some(MavMessage::AVAILABLE_MODES(a))
                if a.standard_mode as u8 == std
                    && a.standard_mode != MavStandardMode::MAV_STANDARD_MODE_NON_STANDARD =>
            {
                Some(a.custom_mode)
            }
            _ => None,
        },
    )
}

/// The standard mode AVAILABLE_MODES lists ArduCopter mode `n` as
/// (NON_STANDARD for a mode not flown here).
fn standard_of_copter(n: u32) -> MavStandardMode {
    let f = flavour::Flavour::Ardupilot;
    (1..=super::telemetry::mode_count(f))
        .find_map(|i| match super::telemetry::available_mode(f, i) {
            Some(MavMessage::AVAILABLE_MODES(a)) if a.custom_mode == n => Some(a.standard_mode),
            _ => None,
        })
        .unwrap_or(MavStandardMode::MAV_STANDARD_MODE_NON_STANDARD)
}

/// SET_MODE as ArduPilot reads it: custom_mode is the ArduCopter number.
pub fn set_mode_command(s: &SET_MODE_DATA) -> CommandIn {
    CommandIn {
        command: MavCmd::MAV_CMD_DO_SET_MODE as u16,
        cmd: Some(MavCmd::MAV_CMD_DO_SET_MODE),
        params: [
            f32::from(s.base_mode.bits()),
            // Exact for every number below 2^24 (a larger one is refused).
            s.custom_mode.min(1 << 24) as f32,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
        ],
        int_frame: None,
        target_system: s.target_system,
        target_component: 0,
        confirmation: 0,
        wants_ack: false,
    }
}

/// A position target in GUIDED: fly there and hold it (mode_guided.cpp: the
/// target stays until the next; no stream needed). Refused outside GUIDED and
/// on the floor.
fn guided_target(
    gcs: &mut Gcs,
    pos_m: [f64; 3],
    yaw_rad: f64,
    v: &mut Vehicle,
) -> Result<(), String> {
    if !gcs.copter.guided(v.commander.mode()) {
        return Err("Position target ignored: not in GUIDED (mode guided first)".into());
    }
    if !v.commander.armed() || on_floor(v) {
        return Err("Position target ignored: not flying (take off first)".into());
    }
    // A stream of the same target must not restart the transfer each time
    // (the same point and heading: a new heading alone is a new target).
    let target = (pos_m, yaw_rad.to_bits());
    if gcs.guided_last == Some(target) && v.commander.mode() == FlightMode::Loiter {
        return Ok(());
    }
    v.commander
        .request(v.t_us, Request::Reposition { pos_m, yaw_rad }, v.healthy)
        .map_err(|e| e.text().to_string())?;
    gcs.guided_last = Some(target);
    Ok(())
}

/// A streamed target's refusal: one STATUSTEXT per peer and kind.
fn stream_refused(gcs: &mut Gcs, peer: PeerId, kind: u32, why: &str) {
    if gcs.acks.warn_once(peer, kind) {
        gcs.text_to(peer, MavSeverity::MAV_SEVERITY_WARNING, why);
    }
}

fn velocity_refused(gcs: &mut Gcs, peer: PeerId) {
    if gcs.acks.warn_once(peer, 0x4703) {
        let text =
            "GUIDED: only position targets are flown here (velocity/acceleration-only ignored)";
        gcs.text_to(peer, MavSeverity::MAV_SEVERITY_WARNING, text);
    }
}

/// SET_POSITION_TARGET_LOCAL_NED in the ArduPilot flavour.
pub fn setpoint_local(
    gcs: &mut Gcs,
    m: &Incoming,
    s: &SET_POSITION_TARGET_LOCAL_NED_DATA,
    v: &mut Vehicle,
) {
    match commands::offboard_target(s, v.est) {
        Ok(t) if t.pos_m.iter().all(|x| x.is_finite()) => {
            if let Err(why) = guided_target(gcs, t.pos_m, t.yaw_rad, v) {
                stream_refused(gcs, m.peer, 0x4701, &why);
            }
        }
        Ok(_) => velocity_refused(gcs, m.peer),
        Err(why) => {
            if gcs.acks.warn_once(m.peer, 82) {
                gcs.text_to(m.peer, MavSeverity::MAV_SEVERITY_WARNING, &why);
            }
        }
    }
}

/// SET_POSITION_TARGET_GLOBAL_INT (GLOBAL_INT, GLOBAL_RELATIVE_ALT_INT) in the
/// ArduPilot flavour.
#[allow(deprecated)]
pub fn setpoint_global(
    gcs: &mut Gcs,
    m: &Incoming,
    s: &SET_POSITION_TARGET_GLOBAL_INT_DATA,
    v: &mut Vehicle,
) {
    use PositionTargetTypemask as M;
    let pos_bits = M::POSITION_TARGET_TYPEMASK_X_IGNORE
        | M::POSITION_TARGET_TYPEMASK_Y_IGNORE
        | M::POSITION_TARGET_TYPEMASK_Z_IGNORE;
    if s.type_mask.intersects(pos_bits) {
        velocity_refused(gcs, m.peer);
        return;
    }
    let frame = match s.coordinate_frame {
        MavFrame::MAV_FRAME_GLOBAL_INT | MavFrame::MAV_FRAME_GLOBAL => {
            MavFrame::MAV_FRAME_GLOBAL_INT
        }
        MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT | MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT => {
            MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
        }
        f => {
            if gcs.acks.warn_once(m.peer, 86) {
                let text = format!(
                    "SET_POSITION_TARGET_GLOBAL_INT frame {} not supported (GLOBAL_INT, GLOBAL_RELATIVE_ALT_INT)",
                    f as u8
                );
                gcs.text_to(m.peer, MavSeverity::MAV_SEVERITY_WARNING, &text);
            }
            return;
        }
    };
    let item = MISSION_ITEM_INT_DATA {
        x: s.lat_int,
        y: s.lon_int,
        z: s.alt,
        frame,
        command: MavCmd::MAV_CMD_NAV_WAYPOINT,
        ..Default::default()
    };
    match position_of(gcs, &item, v) {
        Ok(p) if p.iter().all(|x| x.is_finite()) => {
            let yaw = if s.type_mask.contains(M::POSITION_TARGET_TYPEMASK_YAW_IGNORE)
                || !s.yaw.is_finite()
            {
                f64::NAN
            } else {
                simlink::frames::heading_from_yaw_ned(f64::from(s.yaw))
            };
            if let Err(why) = guided_target(gcs, p, yaw, v) {
                stream_refused(gcs, m.peer, 0x4701, &why);
            }
        }
        Ok(_) => velocity_refused(gcs, m.peer),
        Err(why) => {
            if gcs.acks.warn_once(m.peer, 86) {
                gcs.text_to(m.peer, MavSeverity::MAV_SEVERITY_WARNING, &why);
            }
        }
    }
}

fn position_of(gcs: &Gcs, item: &MISSION_ITEM_INT_DATA, v: &Vehicle) -> Result<[f64; 3], String> {
    let r = FrameRef {
        origin: gcs.origin,
        home_z_m: v.commander.home_m().z,
    };
    let it = mission_frames::item_from_wire(item, &r).map_err(|(_, why)| why)?;
    it.pos_m.ok_or_else(|| "no position".to_string())
}

/// MISSION_ITEM(_INT) with current = 2: a GUIDED target (MAVProxy's `guided
/// LAT LON ALT`), answered with a MISSION_ACK (ACCEPTED, or ERROR with a
/// STATUSTEXT) and not stored.
pub fn guided_item(gcs: &mut Gcs, m: &Incoming, item: &MISSION_ITEM_INT_DATA, v: &mut Vehicle) {
    let target =
        guided_item_target(gcs, item, v).and_then(|pos| guided_target(gcs, pos, f64::NAN, v));
    let result = match target {
        Ok(()) => MavMissionResult::MAV_MISSION_ACCEPTED,
        Err(why) => {
            gcs.text_to(m.peer, MavSeverity::MAV_SEVERITY_WARNING, &why);
            MavMissionResult::MAV_MISSION_ERROR
        }
    };
    gcs.replies.push(Reply {
        peer: m.peer,
        msg: MavMessage::MISSION_ACK(MISSION_ACK_DATA {
            target_system: m.header.system_id as u8,
            target_component: m.header.component_id,
            mavtype: result,
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
            opaque_id: 0,
        }),
    });
}

fn guided_item_target(
    gcs: &Gcs,
    item: &MISSION_ITEM_INT_DATA,
    v: &Vehicle,
) -> Result<[f64; 3], String> {
    if item.command != MavCmd::MAV_CMD_NAV_WAYPOINT {
        return Err(format!(
            "Guided item: command {} is not NAV_WAYPOINT",
            item.command as u16
        ));
    }
    let p = position_of(gcs, item, v)?;
    if !p.iter().all(|x| x.is_finite()) {
        return Err("Guided item refused: latitude, longitude and altitude needed".into());
    }
    Ok(p)
}

/// The home row (seq 0) of an ArduPilot mission download: NAV_WAYPOINT at home,
/// MAV_FRAME_GLOBAL_INT with the altitude above mean sea level (as AP_Mission
/// stores it).
pub fn home_item(gcs: &Gcs, v: &Vehicle) -> MISSION_ITEM_INT_DATA {
    let (lat, lon, alt) = gcs.origin.to_geodetic(&v.commander.home_m());
    MISSION_ITEM_INT_DATA {
        seq: 0,
        frame: MavFrame::MAV_FRAME_GLOBAL_INT,
        command: MavCmd::MAV_CMD_NAV_WAYPOINT,
        autocontinue: 1,
        x: (lat * 1e7).round() as i32,
        y: (lon * 1e7).round() as i32,
        z: alt as f32,
        mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
        ..Default::default()
    }
}

/// The items of an uploaded ArduPilot list (row 0 is home and skipped),
/// numbered from 0 as the mission converter reads them. A refusal names the
/// row, as ArduPilot's do: item k is row k + 1 (see [`row_error`]).
pub fn items_after_home(
    list: &[MISSION_ITEM_INT_DATA],
    r: &FrameRef,
) -> Result<Vec<mission::Item>, mission_frames::FrameError> {
    list.iter()
        .enumerate()
        .skip(1)
        .map(|(i, m)| {
            if usize::from(m.seq) != i {
                return Err((
                    MavMissionResult::MAV_MISSION_INVALID_SEQUENCE,
                    format!("item {i}: seq is {}", m.seq),
                ));
            }
            let mut it = mission_frames::item_from_wire(m, r)?;
            it.seq = (i - 1) as u16;
            Ok(it)
        })
        .collect()
}

/// A converter refusal of [`items_after_home`]'s items, renumbered as rows.
pub fn row_error(e: mission::items::ItemError) -> mission::items::ItemError {
    use mission::items::ItemError as E;
    match e {
        E::Unsupported { seq, command } => E::Unsupported {
            seq: seq.saturating_add(1),
            command,
        },
        E::InvalidParam { seq, param, reason } => E::InvalidParam {
            seq: seq.saturating_add(1),
            param,
            reason,
        },
        E::BadSequence { seq, reason } => E::BadSequence {
            seq: seq.saturating_add(1),
            reason,
        },
        E::NoSpace { count, max } => E::NoSpace {
            count: count + 1,
            max,
        },
    }
}

/// Outgoing messages in ArduPilot's dress: HEARTBEAT (autopilot, mode number,
/// base mode), CURRENT_MODE (the mode number), AUTOPILOT_VERSION (capabilities), PARAM_VALUE (integers
/// C-cast).
pub fn dress(msg: &mut MavMessage, state: &CopterModeState) {
    match msg {
        MavMessage::HEARTBEAT(h) => {
            let armed = h
                .base_mode
                .contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED);
            let mode = FlightMode::from_custom_mode(h.custom_mode).unwrap_or(FlightMode::Posctl);
            let n = state.shown(mode);
            let mut base = MavModeFlag::from_bits_truncate(flavour::copter_base_mode_bits(n));
            if armed {
                base |= MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED;
            }
            h.autopilot = MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA;
            h.mavtype = MavType::MAV_TYPE_QUADROTOR;
            h.custom_mode = n;
            h.base_mode = base;
        }
        MavMessage::CURRENT_MODE(c) => {
            let mode = FlightMode::from_custom_mode(c.custom_mode).unwrap_or(FlightMode::Posctl);
            c.custom_mode = state.shown(mode);
            c.intended_custom_mode = c.custom_mode;
            // The standard mode AVAILABLE_MODES gives that number.
            c.standard_mode = standard_of_copter(c.custom_mode);
        }
        MavMessage::AUTOPILOT_VERSION(a) => {
            use MavProtocolCapability as C;
            // ArduPilot's set (GCS_MAVLINK::capabilities) less what is not
            // here (FTP, terrain, flight termination, compass calibration).
            a.capabilities = C::MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT
                | C::MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
                | C::MAV_PROTOCOL_CAPABILITY_MISSION_INT
                | C::MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                | C::MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
                | C::MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
                | C::MAV_PROTOCOL_CAPABILITY_MAVLINK2;
        }
        MavMessage::PARAM_VALUE(p) if p.param_type == MavParamType::MAV_PARAM_TYPE_INT32 => {
            // Bytewise (PX4) → C-cast (ArduPilot, MAVProxy, Mission Planner).
            p.param_value = p.param_value.to_bits() as i32 as f32;
        }
        _ => {}
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn heartbeat_is_dressed_as_arducopter() {
        let mut hb = super::super::telemetry::heartbeat_of(FlightMode::Loiter, true, true);
        let mut s = CopterModeState::default();
        s.select(copter::GUIDED);
        dress(&mut hb, &s);
        let MavMessage::HEARTBEAT(h) = hb else {
            panic!("not a heartbeat")
        };
        assert_eq!(h.autopilot, MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA);
        assert_eq!(h.custom_mode, 4, "GUIDED");
        assert!(h
            .base_mode
            .contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED));
        assert!(h
            .base_mode
            .contains(MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED));
    }

    #[test]
    fn int_params_are_c_cast() {
        let mut m = MavMessage::PARAM_VALUE(PARAM_VALUE_DATA {
            param_value: f32::from_bits(3),
            param_type: MavParamType::MAV_PARAM_TYPE_INT32,
            ..Default::default()
        });
        dress(&mut m, &CopterModeState::default());
        let MavMessage::PARAM_VALUE(p) = m else {
            panic!("not a PARAM_VALUE")
        };
        assert_eq!(p.param_value, 3.0);
    }

    #[test]
    fn standard_modes_select_the_first_copter_mode_listing_them() {
        use MavStandardMode as S;
        let n = |s: S| copter_of_standard(s as u8);
        assert_eq!(
            n(S::MAV_STANDARD_MODE_ALTITUDE_HOLD),
            Some(copter::ALT_HOLD)
        );
        assert_eq!(n(S::MAV_STANDARD_MODE_POSITION_HOLD), Some(copter::LOITER));
        assert_eq!(n(S::MAV_STANDARD_MODE_LAND), Some(copter::LAND));
        assert_eq!(n(S::MAV_STANDARD_MODE_MISSION), Some(copter::AUTO));
        assert_eq!(n(S::MAV_STANDARD_MODE_NON_STANDARD), None);
        assert_eq!(
            standard_of_copter(copter::GUIDED),
            S::MAV_STANDARD_MODE_NON_STANDARD
        );
        assert_eq!(
            standard_of_copter(copter::ALT_HOLD),
            S::MAV_STANDARD_MODE_ALTITUDE_HOLD
        );
        assert_eq!(
            standard_of_copter(copter::POSHOLD),
            S::MAV_STANDARD_MODE_POSITION_HOLD
        );
    }

    #[test]
    fn set_mode_carries_the_number() {
        let c = set_mode_command(&SET_MODE_DATA {
            custom_mode: 4,
            target_system: 1,
            base_mode: MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
        });
        assert_eq!(c.params[0], 1.0);
        assert_eq!(c.params[1], 4.0);
        assert!(!c.wants_ack);
    }
}
