//! MISSION_ITEM_INT ↔ [`mission::Item`]: where a mission item's frame
//! (global, relative, local NED/ENU, none) becomes the paper's world frame
//! (x North, y West, z Up, metres, origin at the [`GeoOrigin`]).
//!
//! Frames accepted, and what x, y, z mean on the wire (MISSION_ITEM_INT):
//!
//! | frame | x, y | z | world |
//! |---|---|---|---|
//! | GLOBAL (0), GLOBAL_INT (5) | lat, lon × 1e7 | m AMSL | `GeoOrigin::from_geodetic` |
//! | GLOBAL_RELATIVE_ALT (3), _INT (6) | lat, lon × 1e7 | m above home | xy as above, z = home_z + alt |
//! | LOCAL_NED (1) | North, East m × 1e4 | m down | (N, −E, −D) |
//! | LOCAL_ENU (4) | East, North m × 1e4 | m up | (N, −E, U) |
//! | MISSION (2) | — | — | no position |
//!
//! The non-`_INT` global frames are read scaled too: QGroundControl sends
//! MAV_FRAME_GLOBAL_RELATIVE_ALT (3) in MISSION_ITEM_INT with degrees × 1e7,
//! and PX4 reads them that way (the spec leaves it to the flight stack).
//! Every other frame is refused with MAV_MISSION_UNSUPPORTED_FRAME.
//!
//! "Not given": latitude = longitude = 0 in a global frame means "here" (NaN x
//! and y in the world); a NaN z (on the wire) is a NaN world z. The local
//! frames' integer x, y cannot say "not given".
//!
//! The geodetic conversion is `GeoOrigin`'s tangent plane: < 1 cm error within
//! 1 km of the origin. How far from the origin a mission may go is the
//! mission validator's call, not this module's.

// MISSION_ITEM is deprecated, but the mission protocol still requires accepting it.
#[allow(deprecated)]
use mavlink::dialects::common::MISSION_ITEM_DATA;
use mavlink::dialects::common::{
    MavCmd, MavFrame, MavMissionResult, COMMAND_ACK_DATA, MISSION_ITEM_INT_DATA,
};
use mavlink::{MavlinkVersion, MessageData};
use mission::{Item, ItemError};
use simlink::frames::GeoOrigin;

/// A refusal: the MISSION_ACK result and a STATUSTEXT-sized reason.
pub type FrameError = (MavMissionResult, String);

/// What the frames are relative to: the world origin's geodetic position (for
/// the global frames) and the home height in the world (z-up, m) that
/// GLOBAL_RELATIVE_ALT altitudes are measured from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameRef {
    pub origin: GeoOrigin,
    pub home_z_m: f64,
}

/// Degrees × 1e7 (global x, y on the wire).
const DEG_E7: f64 = 1e7;
/// Metres × 1e4 (local x, y on the wire).
const M_E4: f64 = 1e4;

/// How a frame places x, y, z.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kind {
    /// Altitude above mean sea level.
    GlobalAmsl,
    /// Altitude above home.
    GlobalRelative,
    LocalNed,
    LocalEnu,
    /// No position (x, y, z are free parameters or unused).
    None,
}

#[allow(deprecated)] // the `_INT` frames are deprecated in MAVLink but still what GCSs send
fn kind(frame: MavFrame) -> Option<Kind> {
    match frame {
        MavFrame::MAV_FRAME_GLOBAL | MavFrame::MAV_FRAME_GLOBAL_INT => Some(Kind::GlobalAmsl),
        MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT | MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT => {
            Some(Kind::GlobalRelative)
        }
        MavFrame::MAV_FRAME_LOCAL_NED => Some(Kind::LocalNed),
        MavFrame::MAV_FRAME_LOCAL_ENU => Some(Kind::LocalEnu),
        MavFrame::MAV_FRAME_MISSION => Some(Kind::None),
        _ => None,
    }
}

/// Items (world frame) → wire items a ground station can upload as they are:
/// a full position in MAV_FRAME_LOCAL_NED (0.1 mm resolution, no geodesy), a
/// position whose x, y are "here" (NaN) in GLOBAL_RELATIVE_ALT_INT with
/// latitude = longitude = 0, no position in MAV_FRAME_MISSION.
pub fn upload_items(
    items: &[Item],
    r: &FrameRef,
) -> Result<Vec<MISSION_ITEM_INT_DATA>, FrameError> {
    items
        .iter()
        .map(|it| {
            let frame = match it.pos_m {
                None => MavFrame::MAV_FRAME_MISSION,
                Some([x, y, _]) if x.is_nan() && y.is_nan() => {
                    MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
                }
                Some(_) => MavFrame::MAV_FRAME_LOCAL_NED,
            };
            wire_from_item(it, frame, r)
        })
        .collect()
}

/// One wire item → [`Item`] in the world frame. Refused: an unsupported frame
/// (UNSUPPORTED_FRAME), latitude beyond ±90° (INVALID_PARAM5_X), longitude
/// beyond ±180° (INVALID_PARAM6_Y), an infinite z (INVALID_PARAM7).
pub fn item_from_wire(m: &MISSION_ITEM_INT_DATA, r: &FrameRef) -> Result<Item, FrameError> {
    let seq = m.seq;
    let kind = kind(m.frame).ok_or_else(|| {
        (
            MavMissionResult::MAV_MISSION_UNSUPPORTED_FRAME,
            format!("item {seq}: frame {} not supported", m.frame as u8),
        )
    })?;
    let z = f64::from(m.z);
    if z.is_infinite() && kind != Kind::None {
        return Err((
            MavMissionResult::MAV_MISSION_INVALID_PARAM7,
            format!("item {seq}: z is infinite"),
        ));
    }
    let pos_m = match kind {
        Kind::None => None,
        Kind::GlobalAmsl | Kind::GlobalRelative => {
            let (lat, lon) = (f64::from(m.x) / DEG_E7, f64::from(m.y) / DEG_E7);
            if lat.abs() > 90.0 {
                return Err((
                    MavMissionResult::MAV_MISSION_INVALID_PARAM5_X,
                    format!("item {seq}: latitude {lat} out of range"),
                ));
            }
            if lon.abs() > 180.0 {
                return Err((
                    MavMissionResult::MAV_MISSION_INVALID_PARAM6_Y,
                    format!("item {seq}: longitude {lon} out of range"),
                ));
            }
            let world_z = match kind {
                Kind::GlobalAmsl => z - r.origin.alt_m,
                _ => r.home_z_m + z,
            };
            if m.x == 0 && m.y == 0 {
                Some([f64::NAN, f64::NAN, world_z])
            } else {
                // from_geodetic's x, y do not depend on the altitude.
                let p = r.origin.from_geodetic(lat, lon, r.origin.alt_m);
                Some([p.x, p.y, world_z])
            }
        }
        Kind::LocalNed => {
            let (n, e) = (f64::from(m.x) / M_E4, f64::from(m.y) / M_E4);
            Some(simlink::frames::world_from_ned3([n, e, z]))
        }
        Kind::LocalEnu => {
            let (e, n) = (f64::from(m.x) / M_E4, f64::from(m.y) / M_E4);
            Some(simlink::frames::world_from_enu3([e, n, z]))
        }
    };
    Ok(Item {
        seq,
        command: m.command as u16,
        params: [
            f64::from(m.param1),
            f64::from(m.param2),
            f64::from(m.param3),
            f64::from(m.param4),
        ],
        pos_m,
        autocontinue: m.autocontinue != 0,
    })
}

/// A whole uploaded list → items, refusing the first bad one. Also refuses a
/// list whose `seq` fields are not 0, 1, 2, … (INVALID_SEQUENCE): the mission
/// protocol stores them in order, so this only catches a caller's mistake.
pub fn items_from_wire(
    list: &[MISSION_ITEM_INT_DATA],
    r: &FrameRef,
) -> Result<Vec<Item>, FrameError> {
    list.iter()
        .enumerate()
        .map(|(i, m)| {
            if usize::from(m.seq) != i {
                return Err((
                    MavMissionResult::MAV_MISSION_INVALID_SEQUENCE,
                    format!("item {i}: seq is {}", m.seq),
                ));
            }
            item_from_wire(m, r)
        })
        .collect()
}

/// An [`Item`] → a wire item in `frame` (the inverse of [`item_from_wire`] up
/// to the wire's resolution: 1e-7° ≈ 1.1 cm for global x, y; 0.1 mm for local
/// x, y; f32 for z). Target ids are 0 and `current` 0: the mission protocol
/// fills them per request. Refused: an unsupported frame or one
/// [`item_from_wire`] does not read; a command this dialect lacks
/// (UNSUPPORTED); a position in a frame with none or none in a frame with one,
/// NaN local x/y, or just one of x, y NaN in a global frame (INVALID_PARAM5_X);
/// a local coordinate beyond ±214 km (the i32 range).
pub fn wire_from_item(
    item: &Item,
    frame: MavFrame,
    r: &FrameRef,
) -> Result<MISSION_ITEM_INT_DATA, FrameError> {
    let seq = item.seq;
    let bad_x = |why: &str| {
        (
            MavMissionResult::MAV_MISSION_INVALID_PARAM5_X,
            format!("item {seq}: {why}"),
        )
    };
    let kind = kind(frame).ok_or_else(|| {
        (
            MavMissionResult::MAV_MISSION_UNSUPPORTED_FRAME,
            format!("item {seq}: frame {} not supported", frame as u8),
        )
    })?;
    let command = mav_cmd(item.command).ok_or_else(|| {
        (
            MavMissionResult::MAV_MISSION_UNSUPPORTED,
            format!("item {seq}: command {} unknown", item.command),
        )
    })?;
    let (x, y, z) = match (kind, item.pos_m) {
        (Kind::None, None) => (0, 0, 0.0),
        (Kind::None, Some(_)) => return Err(bad_x("position given in MAV_FRAME_MISSION")),
        (_, None) => return Err(bad_x("no position for a positional frame")),
        (Kind::GlobalAmsl | Kind::GlobalRelative, Some([wx, wy, wz])) => {
            let alt = match kind {
                Kind::GlobalAmsl => r.origin.alt_m + wz,
                _ => wz - r.home_z_m,
            };
            match (wx.is_nan(), wy.is_nan()) {
                (true, true) => (0, 0, alt as f32),
                (false, false) => {
                    let (lat, lon, _) = r.origin.to_geodetic(&simlink::Vec3::new(wx, wy, wz));
                    let xi = to_i32(lat * DEG_E7).ok_or_else(|| bad_x("latitude out of range"))?;
                    let yi = to_i32(lon * DEG_E7).ok_or_else(|| {
                        (
                            MavMissionResult::MAV_MISSION_INVALID_PARAM6_Y,
                            format!("item {seq}: longitude out of range"),
                        )
                    })?;
                    (xi, yi, alt as f32)
                }
                _ => return Err(bad_x("only one of x, y is NaN")),
            }
        }
        (Kind::LocalNed | Kind::LocalEnu, Some([wx, wy, wz])) => {
            // world (N, W, U) → (N, E) and the frame's own axis order.
            let (north, east) = (wx, -wy);
            let (a, b, zz) = if kind == Kind::LocalNed {
                (north, east, -wz)
            } else {
                (east, north, wz)
            };
            let xi = to_i32(a * M_E4).ok_or_else(|| bad_x("x not a finite local coordinate"))?;
            let yi = to_i32(b * M_E4).ok_or_else(|| {
                (
                    MavMissionResult::MAV_MISSION_INVALID_PARAM6_Y,
                    format!("item {seq}: y not a finite local coordinate"),
                )
            })?;
            (xi, yi, zz as f32)
        }
    };
    Ok(MISSION_ITEM_INT_DATA {
        param1: item.params[0] as f32,
        param2: item.params[1] as f32,
        param3: item.params[2] as f32,
        param4: item.params[3] as f32,
        x,
        y,
        z,
        seq,
        command,
        target_system: 0,
        target_component: 0,
        frame,
        current: 0,
        autocontinue: u8::from(item.autocontinue),
        mission_type: mavlink::dialects::common::MavMissionType::MAV_MISSION_TYPE_MISSION,
    })
}

/// Rounds to i32; None if not finite or out of range.
fn to_i32(v: f64) -> Option<i32> {
    let r = v.round();
    (r.is_finite() && r >= f64::from(i32::MIN) && r <= f64::from(i32::MAX)).then_some(r as i32)
}

/// A legacy (deprecated) MISSION_ITEM → MISSION_ITEM_INT, so the protocol has
/// one item type. Global frames scale degrees by 1e7, local frames metres by
/// 1e4; other frames (MISSION: free parameters) keep x, y rounded. A NaN
/// x or y becomes 0 (in a global frame: "here", as a NaN lat/lon means); an
/// out-of-range one saturates and is refused later by [`item_from_wire`].
#[allow(deprecated)] // MISSION_ITEM: the spec still requires accepting it
pub fn item_int_from_legacy(m: &MISSION_ITEM_DATA) -> MISSION_ITEM_INT_DATA {
    let scale = match kind(m.frame) {
        Some(Kind::GlobalAmsl | Kind::GlobalRelative) => DEG_E7,
        Some(Kind::LocalNed | Kind::LocalEnu) => M_E4,
        _ => 1.0,
    };
    // `as` saturates and maps NaN to 0: exactly the behaviour documented.
    let conv = |v: f32| (f64::from(v) * scale).round() as i32;
    MISSION_ITEM_INT_DATA {
        param1: m.param1,
        param2: m.param2,
        param3: m.param3,
        param4: m.param4,
        x: conv(m.x),
        y: conv(m.y),
        z: m.z,
        seq: m.seq,
        command: m.command,
        target_system: m.target_system,
        target_component: m.target_component,
        frame: m.frame,
        current: m.current,
        autocontinue: m.autocontinue,
        mission_type: m.mission_type,
    }
}

/// The MAV_CMD of a number, if the dialect has it. (The enum's FromPrimitive
/// comes from a crate we do not depend on; COMMAND_ACK's payload starts with
/// the u16 command, so the generated parser does the lookup.)
pub fn mav_cmd(command: u16) -> Option<MavCmd> {
    COMMAND_ACK_DATA::deser(MavlinkVersion::V2, &command.to_le_bytes())
        .ok()
        .map(|ack| ack.command)
}

/// The MISSION_ACK result for a mission-crate refusal.
pub fn mission_result(e: &ItemError) -> MavMissionResult {
    use MavMissionResult::*;
    match e {
        ItemError::Unsupported { .. } => MAV_MISSION_UNSUPPORTED,
        ItemError::InvalidParam { param, .. } => match param {
            1 => MAV_MISSION_INVALID_PARAM1,
            2 => MAV_MISSION_INVALID_PARAM2,
            3 => MAV_MISSION_INVALID_PARAM3,
            4 => MAV_MISSION_INVALID_PARAM4,
            5 => MAV_MISSION_INVALID_PARAM5_X,
            6 => MAV_MISSION_INVALID_PARAM6_Y,
            7 => MAV_MISSION_INVALID_PARAM7,
            _ => MAV_MISSION_INVALID,
        },
        ItemError::BadSequence { .. } => MAV_MISSION_INVALID_SEQUENCE,
        ItemError::NoSpace { .. } => MAV_MISSION_NO_SPACE,
    }
}

#[cfg(test)]
#[allow(deprecated)] // the `_INT` frames
mod tests {
    use super::*;

    fn r() -> FrameRef {
        FrameRef {
            origin: GeoOrigin::default(),
            home_z_m: 0.25,
        }
    }

    fn item(pos_m: Option<[f64; 3]>) -> Item {
        Item {
            seq: 3,
            command: MavCmd::MAV_CMD_NAV_WAYPOINT as u16,
            params: [1.5, 0.25, 0.0, 90.0],
            pos_m,
            autocontinue: true,
        }
    }

    fn wire(frame: MavFrame, x: i32, y: i32, z: f32) -> MISSION_ITEM_INT_DATA {
        MISSION_ITEM_INT_DATA {
            x,
            y,
            z,
            frame,
            command: MavCmd::MAV_CMD_NAV_WAYPOINT,
            seq: 0,
            ..Default::default()
        }
    }

    /// world → wire → world within the wire's resolution, per frame.
    #[test]
    fn round_trips_per_frame() {
        // (frame, xy tolerance m, z tolerance m)
        let frames = [
            (MavFrame::MAV_FRAME_GLOBAL, 6e-3, 2e-5),
            (MavFrame::MAV_FRAME_GLOBAL_INT, 6e-3, 2e-5),
            (MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT, 6e-3, 1e-6),
            (MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, 6e-3, 1e-6),
            (MavFrame::MAV_FRAME_LOCAL_NED, 5.1e-5, 1e-6),
            (MavFrame::MAV_FRAME_LOCAL_ENU, 5.1e-5, 1e-6),
        ];
        let points = [
            [0.0, 0.0, 0.0],
            [1.234_567, -2.5, 1.5],
            [-3.21, 0.987_654, 2.75],
            [812.3, -640.7, 30.0],
            [0.5, 0.5, f64::NAN],
        ];
        for (frame, tol_xy, tol_z) in frames {
            for p in points {
                let it = item(Some(p));
                let w = wire_from_item(&it, frame, &r()).unwrap();
                assert_eq!(w.frame, frame);
                let back = item_from_wire(&w, &r()).unwrap();
                let q = back.pos_m.unwrap();
                // (0, 0) m is the origin, not (0°, 0°): it stays a real point.
                assert!((q[0] - p[0]).abs() <= tol_xy, "{frame:?} {p:?} -> {q:?}");
                assert!((q[1] - p[1]).abs() <= tol_xy, "{frame:?} {p:?} -> {q:?}");
                if p[2].is_nan() {
                    assert!(q[2].is_nan(), "{frame:?}: NaN z must stay NaN");
                } else {
                    assert!((q[2] - p[2]).abs() <= tol_z, "{frame:?} {p:?} -> {q:?}");
                }
                assert_eq!(back.seq, it.seq);
                assert_eq!(back.command, it.command);
                assert_eq!(back.params, it.params);
                assert!(back.autocontinue);
            }
        }
    }

    #[test]
    fn mission_frame_has_no_position() {
        let it = item(None);
        let w = wire_from_item(&it, MavFrame::MAV_FRAME_MISSION, &r()).unwrap();
        assert_eq!((w.x, w.y, w.z), (0, 0, 0.0));
        let back = item_from_wire(&w, &r()).unwrap();
        assert_eq!(back, it);
        // x, y, z of a MISSION-frame item are free parameters: anything goes.
        let mut w = w;
        (w.x, w.y, w.z) = (123, -7, f32::INFINITY);
        assert_eq!(item_from_wire(&w, &r()).unwrap().pos_m, None);
    }

    #[test]
    fn global_lat_lon_zero_means_here() {
        for (frame, want_z) in [
            (MavFrame::MAV_FRAME_GLOBAL_INT, 210.0 - 200.0),
            (MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, 0.25 + 210.0),
        ] {
            let it = item_from_wire(&wire(frame, 0, 0, 210.0), &r()).unwrap();
            let p = it.pos_m.unwrap();
            assert!(p[0].is_nan() && p[1].is_nan(), "{frame:?}");
            assert_eq!(p[2], want_z);
            // And back: NaN x, y become lat = lon = 0.
            let w = wire_from_item(&it, frame, &r()).unwrap();
            assert_eq!((w.x, w.y, w.z), (0, 0, 210.0));
        }
        // Only one of x, y NaN cannot be said on the wire.
        let e = wire_from_item(
            &item(Some([f64::NAN, 1.0, 1.0])),
            MavFrame::MAV_FRAME_GLOBAL_INT,
            &r(),
        )
        .unwrap_err();
        assert_eq!(e.0, MavMissionResult::MAV_MISSION_INVALID_PARAM5_X);
    }

    #[test]
    fn signs_of_each_frame() {
        let rr = r();
        // LOCAL_NED: 1 m North, 2 m East, 3 m down → world (1, −2, −3).
        let p = item_from_wire(
            &wire(MavFrame::MAV_FRAME_LOCAL_NED, 10_000, 20_000, 3.0),
            &rr,
        )
        .unwrap()
        .pos_m
        .unwrap();
        assert_eq!(p, [1.0, -2.0, -3.0]);
        // LOCAL_ENU: 1 m East, 2 m North, 3 m up → world (2, −1, 3).
        let p = item_from_wire(
            &wire(MavFrame::MAV_FRAME_LOCAL_ENU, 10_000, 20_000, 3.0),
            &rr,
        )
        .unwrap()
        .pos_m
        .unwrap();
        assert_eq!(p, [2.0, -1.0, 3.0]);
        // GLOBAL: north of the origin is +x, east is −y (world y is West);
        // AMSL 201 m is 1 m above the origin's 200 m.
        let o = rr.origin;
        let lat = ((o.lat_deg + 1e-4) * 1e7).round() as i32;
        let lon = ((o.lon_deg + 1e-4) * 1e7).round() as i32;
        let p = item_from_wire(&wire(MavFrame::MAV_FRAME_GLOBAL_INT, lat, lon, 201.0), &rr)
            .unwrap()
            .pos_m
            .unwrap();
        assert!(p[0] > 10.0 && p[0] < 12.0, "{p:?}");
        assert!(p[1] < -8.0 && p[1] > -10.0, "{p:?}");
        assert!((p[2] - 1.0).abs() < 1e-9);
        // GLOBAL_RELATIVE_ALT: altitude above home.
        let p = item_from_wire(
            &wire(MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT, lat, lon, 1.0),
            &rr,
        )
        .unwrap()
        .pos_m
        .unwrap();
        assert_eq!(p[2], 1.25);
    }

    #[test]
    fn refusals_name_the_right_result() {
        let rr = r();
        let cases = [
            (
                wire(MavFrame::MAV_FRAME_BODY_FRD, 0, 0, 0.0),
                MavMissionResult::MAV_MISSION_UNSUPPORTED_FRAME,
            ),
            (
                wire(MavFrame::MAV_FRAME_GLOBAL_TERRAIN_ALT_INT, 1, 1, 0.0),
                MavMissionResult::MAV_MISSION_UNSUPPORTED_FRAME,
            ),
            (
                wire(MavFrame::MAV_FRAME_LOCAL_OFFSET_NED, 0, 0, 0.0),
                MavMissionResult::MAV_MISSION_UNSUPPORTED_FRAME,
            ),
            (
                wire(MavFrame::MAV_FRAME_GLOBAL_INT, 910_000_000, 0, 0.0),
                MavMissionResult::MAV_MISSION_INVALID_PARAM5_X,
            ),
            (
                wire(MavFrame::MAV_FRAME_GLOBAL_INT, 1, 1_810_000_000, 0.0),
                MavMissionResult::MAV_MISSION_INVALID_PARAM6_Y,
            ),
            (
                wire(MavFrame::MAV_FRAME_LOCAL_NED, 0, 0, f32::NEG_INFINITY),
                MavMissionResult::MAV_MISSION_INVALID_PARAM7,
            ),
        ];
        for (w, want) in cases {
            let e = item_from_wire(&w, &rr).unwrap_err();
            assert_eq!(e.0, want, "{w:?}: {}", e.1);
            assert!(e.1.starts_with("item 0:"), "{}", e.1);
        }
        // World → wire refusals.
        let e = wire_from_item(
            &item(Some([f64::NAN; 3])),
            MavFrame::MAV_FRAME_LOCAL_NED,
            &rr,
        )
        .unwrap_err();
        assert_eq!(e.0, MavMissionResult::MAV_MISSION_INVALID_PARAM5_X);
        let e = wire_from_item(
            &item(Some([1e6, 0.0, 0.0])),
            MavFrame::MAV_FRAME_LOCAL_ENU,
            &rr,
        )
        .unwrap_err();
        assert_eq!(e.0, MavMissionResult::MAV_MISSION_INVALID_PARAM6_Y);
        let e = wire_from_item(&item(None), MavFrame::MAV_FRAME_GLOBAL_INT, &rr).unwrap_err();
        assert_eq!(e.0, MavMissionResult::MAV_MISSION_INVALID_PARAM5_X);
        let e =
            wire_from_item(&item(Some([0.0; 3])), MavFrame::MAV_FRAME_MISSION, &rr).unwrap_err();
        assert_eq!(e.0, MavMissionResult::MAV_MISSION_INVALID_PARAM5_X);
        let mut odd = item(None);
        odd.command = 65_000;
        let e = wire_from_item(&odd, MavFrame::MAV_FRAME_MISSION, &rr).unwrap_err();
        assert_eq!(e.0, MavMissionResult::MAV_MISSION_UNSUPPORTED);
    }

    #[test]
    fn whole_lists_check_sequence() {
        let mut a = wire(MavFrame::MAV_FRAME_LOCAL_NED, 0, 0, -1.0);
        let mut b = a.clone();
        b.seq = 1;
        assert_eq!(
            items_from_wire(&[a.clone(), b.clone()], &r())
                .unwrap()
                .len(),
            2
        );
        a.seq = 1;
        let e = items_from_wire(&[a, b], &r()).unwrap_err();
        assert_eq!(e.0, MavMissionResult::MAV_MISSION_INVALID_SEQUENCE);
    }

    #[test]
    fn legacy_items_are_scaled_by_frame() {
        let legacy = |frame, x, y| MISSION_ITEM_DATA {
            x,
            y,
            z: 5.0,
            frame,
            seq: 2,
            command: MavCmd::MAV_CMD_NAV_WAYPOINT,
            autocontinue: 1,
            ..Default::default()
        };
        let g = item_int_from_legacy(&legacy(
            MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT,
            32.5,
            -96.75,
        ));
        assert_eq!((g.x, g.y, g.z), (325_000_000, -967_500_000, 5.0));
        assert_eq!((g.seq, g.autocontinue), (2, 1));
        let l = item_int_from_legacy(&legacy(MavFrame::MAV_FRAME_LOCAL_NED, 1.5, -0.25));
        assert_eq!((l.x, l.y), (15_000, -2_500));
        let m = item_int_from_legacy(&legacy(MavFrame::MAV_FRAME_MISSION, 3.0, f32::NAN));
        assert_eq!((m.x, m.y), (3, 0));
        let big = item_int_from_legacy(&legacy(MavFrame::MAV_FRAME_GLOBAL, 1e9, 0.0));
        assert_eq!(big.x, i32::MAX);
        assert!(item_from_wire(&big, &r()).is_err());
    }

    #[test]
    fn commands_and_item_errors_map() {
        assert_eq!(mav_cmd(16), Some(MavCmd::MAV_CMD_NAV_WAYPOINT));
        assert_eq!(mav_cmd(21), Some(MavCmd::MAV_CMD_NAV_LAND));
        assert_eq!(mav_cmd(64_999), None);
        let p = |param| ItemError::InvalidParam {
            seq: 0,
            param,
            reason: String::new(),
        };
        assert_eq!(
            mission_result(&p(1)),
            MavMissionResult::MAV_MISSION_INVALID_PARAM1
        );
        assert_eq!(
            mission_result(&p(7)),
            MavMissionResult::MAV_MISSION_INVALID_PARAM7
        );
        assert_eq!(mission_result(&p(9)), MavMissionResult::MAV_MISSION_INVALID);
        assert_eq!(
            mission_result(&ItemError::NoSpace { count: 9, max: 2 }),
            MavMissionResult::MAV_MISSION_NO_SPACE
        );
        assert_eq!(
            mission_result(&ItemError::BadSequence {
                seq: 1,
                reason: String::new()
            }),
            MavMissionResult::MAV_MISSION_INVALID_SEQUENCE
        );
        assert_eq!(
            mission_result(&ItemError::Unsupported { seq: 1, command: 5 }),
            MavMissionResult::MAV_MISSION_UNSUPPORTED
        );
    }

    #[test]
    fn shipped_missions_survive_the_upload_encoding() {
        // TOML → items → wire (as `autopilot mission-items` prints them) →
        // items → TOML: the same plan, up to the wire's f32 / 0.1 mm resolution.
        let r = FrameRef {
            origin: GeoOrigin::default(),
            home_z_m: 0.0,
        };
        for (name, text) in mission::shipped_missions() {
            let file = mission::MissionFile::from_toml_str(text).unwrap();
            let items = mission::items::from_plan(&file);
            let wire = upload_items(&items, &r).unwrap();
            assert_eq!(wire.len(), items.len(), "{name}");
            let back = items_from_wire(&wire, &r).unwrap();
            let ctx = mission::items::ItemContext {
                home_m: file.start_m,
                ..Default::default()
            };
            let got = mission::items::to_mission_file(&back, &ctx, &file.name).unwrap();
            let a = mission::Sequence::from_plan(&file.plan);
            let b = mission::Sequence::from_plan(&got.plan);
            // Compare through JSON numbers with a relative tolerance.
            let (ja, jb) = (
                serde_json::to_value(&a).unwrap(),
                serde_json::to_value(&b).unwrap(),
            );
            assert!(close(&ja, &jb), "{name}: {ja}\n{jb}");
        }
    }

    fn close(a: &serde_json::Value, b: &serde_json::Value) -> bool {
        use serde_json::Value::*;
        match (a, b) {
            (Number(x), Number(y)) => {
                let (x, y) = (
                    x.as_f64().unwrap_or(f64::NAN),
                    y.as_f64().unwrap_or(f64::NAN),
                );
                (x - y).abs() <= 1e-6 * x.abs().max(1.0) + 1e-4
            }
            (Array(x), Array(y)) => x.len() == y.len() && x.iter().zip(y).all(|(p, q)| close(p, q)),
            (Object(x), Object(y)) => {
                x.len() == y.len() && x.iter().all(|(k, v)| y.get(k).is_some_and(|w| close(v, w)))
            }
            _ => a == b,
        }
    }
}
