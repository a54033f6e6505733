//! Property tests of the frame conversions at the ground-station boundary
//! (docs/fuzzing.md). simlink/src/frames.rs already checks vectors, rotations,
//! quaternions from rotations and the geodetic map by proptest; this adds what
//! it does not: NED yaw ↔ heading for any angle, quaternions straight off the
//! wire (any f32), mission items wire ↔ world in every accepted frame (both
//! directions, within the wire's resolution), and the off-board set-point
//! conversion (no NaN where the type mask keeps a finite value, finite in,
//! finite out).

#![cfg(feature = "shell")]
#![allow(deprecated)] // the `_INT` frames

use autopilot::control::VehicleState;
use autopilot::shell::gcs::commands::offboard_target;
use autopilot::shell::gcs::mission_frames::{item_from_wire, wire_from_item, FrameRef};
use mavlink::dialects::common::*;
use mavlink::MessageData;
use mission::items::{cmd, limits};
use mission::Item;
use proptest::prelude::*;
use qball::{so3, Vec3};
use simlink::frames::{self, GeoOrigin};
use std::f64::consts::PI;

// ---------------------------------------------------------------- simlink

proptest! {
    #![proptest_config(ProptestConfig::with_cases(1024))]

    /// Heading → NED yaw → heading is the identity mod 2π, lands in (−π, π],
    /// and agrees with the NED yaw of the rotated attitude.
    #[test]
    fn heading_and_ned_yaw_round_trip(psi in -1e3..1e3f64, tilt in (-0.5..0.5f64, -0.5..0.5f64)) {
        let yaw = frames::yaw_ned_from_heading(psi);
        prop_assert!(yaw > -PI && yaw <= PI, "{yaw}");
        let back = frames::heading_from_yaw_ned(yaw);
        prop_assert!(back > -PI && back <= PI);
        prop_assert!(frames::wrap_pi(back - psi).abs() < 1e-9, "{psi} -> {yaw} -> {back}");
        // The same through the rotation matrices: the NED yaw of the body's
        // right axis (FRD y) in R_ned_frd is the converted heading ξ3 of the
        // body's left axis, tilted or not.
        let r = so3::exp(&Vec3::new(0.0, 0.0, psi)) * so3::exp(&Vec3::new(tilt.0, tilt.1, 0.0));
        let xi3 = autopilot::control::heading(&r);
        let rn = frames::rot_ned_frd(&r);
        let yaw_of_right_axis = (-rn[(0, 1)]).atan2(rn[(1, 1)]);
        let want = frames::yaw_ned_from_heading(xi3);
        prop_assert!(frames::wrap_pi(yaw_of_right_axis - want).abs() < 1e-9, "{xi3}: {yaw_of_right_axis} vs {want}");
    }

    /// A quaternion off the wire (any four f32) is refused or gives an exact
    /// rotation: orthonormal, det +1, no NaN.
    #[test]
    fn wire_quaternions_are_rotations_or_refused(q in proptest::array::uniform4(any_f32())) {
        if let Some(r) = frames::rot_from_quat_wxyz(&q) {
            prop_assert!(r.iter().all(|x| x.is_finite()), "{q:?} -> {r}");
            prop_assert!((r.transpose() * r - qball::Mat3::identity()).abs().max() < 1e-12);
            prop_assert!((r.determinant() - 1.0).abs() < 1e-12);
            // And back to a unit quaternion with w ≥ 0.
            let back = frames::quat_wxyz(&r);
            let n: f32 = back.iter().map(|c| c * c).sum::<f32>().sqrt();
            prop_assert!((n - 1.0).abs() < 1e-6 && back[0] >= 0.0, "{back:?}");
        } else {
            let n = q.iter().map(|&c| f64::from(c).powi(2)).sum::<f64>().sqrt();
            prop_assert!(!n.is_finite() || !(0.5..=1.5).contains(&n), "{q:?} refused with |q| = {n}");
        }
    }
}

fn any_f32() -> impl Strategy<Value = f32> {
    prop_oneof![
        4 => -2.0..2.0f32,
        1 => proptest::num::f32::ANY,
        1 => prop_oneof![Just(f32::NAN), Just(f32::INFINITY), Just(0.0), Just(f32::MAX)],
    ]
}

// ---------------------------------------------------------------- mission items

/// Every frame `item_from_wire` accepts, with a position.
const POSITION_FRAMES: [MavFrame; 6] = [
    MavFrame::MAV_FRAME_GLOBAL,
    MavFrame::MAV_FRAME_GLOBAL_INT,
    MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT,
    MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
    MavFrame::MAV_FRAME_LOCAL_NED,
    MavFrame::MAV_FRAME_LOCAL_ENU,
];

fn is_global(f: MavFrame) -> bool {
    !matches!(
        f,
        MavFrame::MAV_FRAME_LOCAL_NED | MavFrame::MAV_FRAME_LOCAL_ENU
    )
}

fn frame_ref() -> impl Strategy<Value = FrameRef> {
    (
        -80.0..80.0f64,
        -179.0..179.0f64,
        -400.0..4000.0f64,
        -5.0..5.0f64,
    )
        .prop_map(|(lat, lon, alt, home_z)| FrameRef {
            origin: GeoOrigin {
                lat_deg: lat,
                lon_deg: lon,
                alt_m: alt,
            },
            home_z_m: home_z,
        })
}

/// Commands the dialect knows (wire_from_item refuses others), ours included.
fn command() -> impl Strategy<Value = u16> {
    prop_oneof![
        Just(cmd::NAV_WAYPOINT),
        Just(cmd::NAV_LAND),
        Just(cmd::NAV_TAKEOFF),
        Just(cmd::QB_TRACK_CIRCLE),
        Just(cmd::QB_TRACK_LISSAJOUS),
        Just(cmd::QB_SET_TRANSFER),
    ]
}

/// f32-representable params (the wire's type), NaN included.
fn param() -> impl Strategy<Value = f64> {
    prop_oneof![
        4 => (-1e4..1e4f32).prop_map(f64::from),
        1 => Just(f64::NAN),
        1 => proptest::num::f32::NORMAL.prop_map(f64::from),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(1024))]

    /// world → wire → world in every positional frame, within the wire's
    /// resolution: 1e-7° (≈ 1.1 cm of latitude, less of longitude) for global
    /// x, y; 1e-4 m for local x, y; f32 for z (relative 2^-24, after the
    /// frame's offset). Up to 1 km from the origin (the geodesy's range).
    #[test]
    fn mission_items_world_wire_world(
        r in frame_ref(),
        frame_index in 0usize..6,
        p in (-1000.0..1000.0f64, -1000.0..1000.0f64, -1000.0..1000.0f64),
        nan_z in proptest::bool::weighted(0.1),
        seq in any::<u16>(),
        command in command(),
        params in proptest::array::uniform4(param()),
        autocontinue in any::<bool>(),
    ) {
        let frame = POSITION_FRAMES[frame_index];
        let pos = [p.0, p.1, if nan_z { f64::NAN } else { p.2 }];
        let item = Item { seq, command, params, pos_m: Some(pos), autocontinue };
        let w = wire_from_item(&item, frame, &r).map_err(|e| TestCaseError::fail(e.1))?;
        prop_assert_eq!(w.frame, frame);
        let back = item_from_wire(&w, &r).map_err(|e| TestCaseError::fail(e.1))?;
        prop_assert_eq!(back.seq, seq);
        prop_assert_eq!(back.command, command);
        prop_assert_eq!(back.autocontinue, autocontinue);
        for (a, b) in params.iter().zip(back.params) {
            prop_assert!(a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan()), "{params:?} -> {:?}", back.params);
        }
        let q = back.pos_m.unwrap();
        // Global: half a step of latitude is 0.56 cm; 6e-3 m covers it and
        // the tangent-plane map's own error within 1 km (< 1 cm claimed, ~1e-9).
        let tol_xy = if is_global(frame) { 6e-3 } else { 0.5e-4 + 1e-9 };
        prop_assert!((q[0] - pos[0]).abs() <= tol_xy, "{frame:?} {pos:?} -> {q:?}");
        prop_assert!((q[1] - pos[1]).abs() <= tol_xy, "{frame:?} {pos:?} -> {q:?}");
        if nan_z {
            prop_assert!(q[2].is_nan(), "{frame:?}: NaN z must stay NaN");
        } else {
            // z travels as f32 of (z + alt) (AMSL) or (z − home_z).
            let on_wire = (pos[2] + r.origin.alt_m).abs() + pos[2].abs() + r.home_z_m.abs();
            let tol_z = on_wire * f64::from(f32::EPSILON) + 1e-9;
            prop_assert!((q[2] - pos[2]).abs() <= tol_z, "{frame:?} {pos:?} -> {q:?} (tol {tol_z})");
        }
    }

    /// wire → world → wire is exact: the same integers and the same f32 z
    /// (world holds more precision than the wire).
    #[test]
    fn mission_items_wire_world_wire(
        r in frame_ref(),
        frame_index in 0usize..6,
        dx in -90_000i32..90_000,
        dy in -90_000i32..90_000,
        z in prop_oneof![4 => -1000.0..1000.0f32, 1 => Just(f32::NAN)],
        p1 in any::<f32>(),
    ) {
        let frame = POSITION_FRAMES[frame_index];
        // Global: within ~1 km of the origin (0.009°); local: ±9 m in 0.1 mm.
        let (x, y) = if is_global(frame) {
            (
                (r.origin.lat_deg * 1e7).round() as i32 + dx,
                (r.origin.lon_deg * 1e7).round() as i32 + dy,
            )
        } else {
            (dx, dy)
        };
        let w = MISSION_ITEM_INT_DATA {
            param1: p1,
            x,
            y,
            z,
            seq: 3,
            command: MavCmd::MAV_CMD_NAV_WAYPOINT,
            frame,
            autocontinue: 1,
            ..Default::default()
        };
        let item = item_from_wire(&w, &r).map_err(|e| TestCaseError::fail(e.1))?;
        let again = wire_from_item(&item, frame, &r).map_err(|e| TestCaseError::fail(e.1))?;
        prop_assert_eq!((again.x, again.y), (x, y), "{:?} via {:?}", frame, item.pos_m);
        if z.is_nan() {
            prop_assert!(again.z.is_nan());
        } else {
            prop_assert_eq!(again.z, z, "{:?} via {:?}", frame, item.pos_m);
        }
        prop_assert!(again.param1.to_bits() == p1.to_bits() || (p1.is_nan() && again.param1.is_nan()));
    }

    /// The mission frame carries no position; x, y, z are free there.
    #[test]
    fn mission_frame_items_have_no_position(x in any::<i32>(), y in any::<i32>(), z in any::<f32>(), r in frame_ref()) {
        let w = MISSION_ITEM_INT_DATA { x, y, z, frame: MavFrame::MAV_FRAME_MISSION, command: MavCmd::MAV_CMD_NAV_LAND, ..Default::default() };
        let item = item_from_wire(&w, &r).map_err(|e| TestCaseError::fail(e.1))?;
        prop_assert_eq!(item.pos_m, None);
        let again = wire_from_item(&item, MavFrame::MAV_FRAME_MISSION, &r).map_err(|e| TestCaseError::fail(e.1))?;
        prop_assert_eq!((again.x, again.y, again.z), (0, 0, 0.0));
    }

    /// Any wire item is refused or converts without an infinite coordinate
    /// (NaN only where the frame says "not given").
    #[test]
    fn any_wire_item_converts_or_is_refused(
        frame in (0u8..22).prop_map(frame_of),
        x in any::<i32>(),
        y in any::<i32>(),
        z in any::<f32>(),
        r in frame_ref(),
    ) {
        let w = MISSION_ITEM_INT_DATA { x, y, z, frame, command: MavCmd::MAV_CMD_NAV_WAYPOINT, ..Default::default() };
        if let Ok(item) = item_from_wire(&w, &r) {
            if let Some(p) = item.pos_m {
                prop_assert!(p.iter().all(|c| !c.is_infinite()), "{w:?} -> {p:?}");
                let xy_nan = p[0].is_nan() || p[1].is_nan();
                prop_assert_eq!(xy_nan, is_global(frame) && x == 0 && y == 0, "{:?} -> {:?}", w, p);
                prop_assert_eq!(p[2].is_nan(), z.is_nan());
            }
        }
    }
}

/// MAV_FRAME by number (the dialect's enum has no FromPrimitive we can use).
fn frame_of(n: u8) -> MavFrame {
    let bytes = {
        let mut b = [0u8; 37];
        b[30] = 16; // MISSION_ITEM_INT.command: NAV_WAYPOINT
        b[34] = n; // MISSION_ITEM_INT.frame
        b
    };
    MISSION_ITEM_INT_DATA::deser(mavlink::MavlinkVersion::V2, &bytes)
        .map(|m| m.frame)
        .unwrap_or(MavFrame::MAV_FRAME_GLOBAL)
}

// ---------------------------------------------------------------- off-board

fn field() -> impl Strategy<Value = f32> {
    prop_oneof![
        6 => -50.0..50.0f32,
        1 => proptest::num::f32::ANY,
        1 => prop_oneof![Just(f32::NAN), Just(f32::INFINITY), Just(f32::NEG_INFINITY), Just(f32::MAX), Just(f32::MIN)],
    ]
}

fn estimate() -> impl Strategy<Value = VehicleState> {
    (
        (-10.0..10.0f64, -10.0..10.0f64, 0.0..5.0f64),
        (-PI..PI, -0.5..0.5f64, -0.5..0.5f64),
    )
        .prop_map(|(p, (yaw, a, b))| {
            let mut e = VehicleState::at_rest(Vec3::new(p.0, p.1, p.2));
            e.rot = so3::exp(&Vec3::new(0.0, 0.0, yaw)) * so3::exp(&Vec3::new(a, b, 0.0));
            e
        })
}

use PositionTargetTypemask as M;
const BITS: [[M; 3]; 3] = [
    [
        M::POSITION_TARGET_TYPEMASK_X_IGNORE,
        M::POSITION_TARGET_TYPEMASK_Y_IGNORE,
        M::POSITION_TARGET_TYPEMASK_Z_IGNORE,
    ],
    [
        M::POSITION_TARGET_TYPEMASK_VX_IGNORE,
        M::POSITION_TARGET_TYPEMASK_VY_IGNORE,
        M::POSITION_TARGET_TYPEMASK_VZ_IGNORE,
    ],
    [
        M::POSITION_TARGET_TYPEMASK_AX_IGNORE,
        M::POSITION_TARGET_TYPEMASK_AY_IGNORE,
        M::POSITION_TARGET_TYPEMASK_AZ_IGNORE,
    ],
];

proptest! {
    #![proptest_config(ProptestConfig::with_cases(4096))]

    /// SET_POSITION_TARGET_LOCAL_NED → world target: a field the type mask
    /// ignores, or whose value is not finite, is NaN ("not given"); a kept,
    /// finite field is finite. In BODY_NED the horizontal pair is rotated by
    /// the heading, so each horizontal output needs both inputs of its pair
    /// (forward and right): a half-given pair is "not given" in both (the
    /// NaN-propagating rotation, as in PX4's handler).
    #[test]
    fn offboard_targets_keep_what_the_mask_keeps(
        v in proptest::array::uniform11(field()),
        mask in any::<u16>(),
        body in any::<bool>(),
        est in estimate(),
    ) {
        let frame = if body { MavFrame::MAV_FRAME_BODY_NED } else { MavFrame::MAV_FRAME_LOCAL_NED };
        let s = SET_POSITION_TARGET_LOCAL_NED_DATA {
            x: v[0], y: v[1], z: v[2], vx: v[3], vy: v[4], vz: v[5],
            afx: v[6], afy: v[7], afz: v[8], yaw: v[9], yaw_rate: v[10],
            type_mask: M::from_bits_truncate(mask),
            coordinate_frame: frame,
            target_system: 1,
            target_component: 1,
            time_boot_ms: 0,
        };
        let m = s.type_mask;
        let given = |i: usize, bit: M| !m.contains(bit) && v[i].is_finite();
        let r = offboard_target(&s, Some(&est));
        let any_given = (0..3).any(|g| (0..3).any(|k| given(3 * g + k, BITS[g][k])));
        let Ok(t) = r else {
            // Refused only when nothing usable is left, or when a kept value
            // is beyond the sanity limits (mission::items::limits: garbage
            // such as 1e30 or degrees sent as radians refuses the whole
            // set-point).
            let usable = if body {
                (0..3).any(|g| (given(3 * g, BITS[g][0]) && given(3 * g + 1, BITS[g][1])) || given(3 * g + 2, BITS[g][2]))
            } else {
                any_given
            };
            let limit = |i: usize| match i {
                0..=2 => limits::MAX_COORD_M,
                3..=5 => limits::MAX_SPEED_MPS,
                6..=8 => limits::MAX_ACC_MPS2,
                9 => limits::MAX_ANGLE_RAD,
                _ => limits::MAX_RATE_RADPS,
            };
            let mask_bit = |i: usize| if i < 9 { BITS[i / 3][i % 3] } else if i == 9 { M::POSITION_TARGET_TYPEMASK_YAW_IGNORE } else { M::POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE };
            let garbage = (0..11).any(|i| given(i, mask_bit(i)) && f64::from(v[i]).abs() > limit(i));
            prop_assert!(!usable || garbage, "refused a usable set-point: {r:?} for {s:?}");
            return Ok(());
        };
        for (g, out) in [t.pos_m, t.vel_mps, t.acc_mps2].iter().enumerate() {
            let gk = |k: usize| given(3 * g + k, BITS[g][k]);
            let want = if body {
                let pair = gk(0) && gk(1);
                [pair, pair, gk(2)]
            } else {
                [gk(0), gk(1), gk(2)]
            };
            for k in 0..3 {
                prop_assert_eq!(out[k].is_finite(), want[k], "group {} axis {}: {:?} from {:?}", g, k, out, s);
                prop_assert!(!out[k].is_infinite());
            }
        }
        let yaw_given = given(9, M::POSITION_TARGET_TYPEMASK_YAW_IGNORE);
        prop_assert_eq!(t.yaw_rad.is_finite(), yaw_given);
        if yaw_given {
            prop_assert!(t.yaw_rad > -PI && t.yaw_rad <= PI);
        }
        prop_assert_eq!(
            t.yaw_rate_radps.is_finite(),
            given(10, M::POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE)
        );
    }

    /// LOCAL_NED values inside the sanity limits come through exactly (NED →
    /// world: y and z negated).
    #[test]
    fn local_ned_targets_are_exact(
        p in proptest::array::uniform3(-500.0..500.0f32),
        vel in proptest::array::uniform3(-15.0..15.0f32),
        acc in proptest::array::uniform3(-40.0..40.0f32),
        yaw in -3.1..3.1f32,
        yaw_rate in -15.0..15.0f32,
    ) {
        let v = [p[0], p[1], p[2], vel[0], vel[1], vel[2], acc[0], acc[1], acc[2], yaw, yaw_rate];
        let s = SET_POSITION_TARGET_LOCAL_NED_DATA {
            x: v[0], y: v[1], z: v[2], vx: v[3], vy: v[4], vz: v[5],
            afx: v[6], afy: v[7], afz: v[8], yaw: v[9], yaw_rate: v[10],
            coordinate_frame: MavFrame::MAV_FRAME_LOCAL_NED,
            type_mask: M::empty(),
            ..Default::default()
        };
        let t = offboard_target(&s, None).unwrap();
        let f = |i: usize| f64::from(v[i]);
        prop_assert_eq!(t.pos_m, [f(0), -f(1), -f(2)]);
        prop_assert_eq!(t.vel_mps, [f(3), -f(4), -f(5)]);
        prop_assert_eq!(t.acc_mps2, [f(6), -f(7), -f(8)]);
        prop_assert!(frames::wrap_pi(t.yaw_rad + f(9)).abs() < 1e-12);
        prop_assert_eq!(t.yaw_rate_radps, -f(10));
    }
}
