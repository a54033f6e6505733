//! The ArduPilot flavour (`--flavour ardupilot`, docs/mavlink.md "Flavours")
//! as an ArduCopter ground station sees it: identity, mode numbers by
//! DO_SET_MODE and SET_MODE, refusals naming the mode, GUIDED take-off to a
//! height above home, position targets held, a `guided` mission item, LAND
//! to disarm; missions with seq 0 = home, AUTO refused without a take-off
//! item and flown with one; parameters and the QB_* items as in PX4's.
//! The generic suites (gcs_params, gcs_commands, gcs_telemetry,
//! gcs_missions, gcs_offboard) also run in this flavour (`name::ardupilot`).

#![allow(deprecated)] // SET_MODE, the `_INT` frames

mod common;

use common::{Gcs, VehicleOpts};
use mavlink::dialects::common::*;
use std::time::Duration;

const STABILIZE: f32 = 0.0;
const AUTO: u32 = 3;
const GUIDED: u32 = 4;
const LOITER: u32 = 5;
const LAND: u32 = 9;
const POSHOLD: u32 = 16;

fn secs(s: f64) -> Duration {
    Duration::from_secs_f64(s)
}

fn start(name: &str, speed: &'static str) -> Gcs {
    Gcs::start(
        name,
        VehicleOpts {
            speed,
            extra: vec!["--flavour".into(), "ardupilot".into()],
            ..Default::default()
        },
    )
}

fn mode(g: &mut Gcs, n: u32) -> Option<MavResult> {
    g.command(
        MavCmd::MAV_CMD_DO_SET_MODE,
        [1.0, n as f32, 0.0, 0.0, 0.0, 0.0, 0.0],
    )
}

/// Waits for a heartbeat with custom_mode `n` (and the armed flag `armed`).
fn wait_mode(g: &mut Gcs, n: u32, armed: Option<bool>, timeout: Duration) -> bool {
    g.wait_for(timeout, |m| {
        matches!(m, MavMessage::HEARTBEAT(h) if h.custom_mode == n
            && armed.is_none_or(|a| a == h.base_mode.contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED)))
    })
    .is_some()
}

fn wait_healthy(g: &mut Gcs) {
    let healthy = g.wait_for(secs(10.0), |m| {
        matches!(m, MavMessage::SYS_STATUS(s) if s
            .onboard_control_sensors_health
            .contains(MavSysStatusSensor::MAV_SYS_STATUS_PREARM_CHECK))
    });
    assert!(healthy.is_some(), "no position estimate");
}

/// Waits until LOCAL_POSITION_NED is within `tol` m of `want` (NED, m) and
/// returns the position then; None on timeout.
fn wait_at(g: &mut Gcs, want: [f32; 3], tol: f32, timeout: Duration) -> Option<[f32; 3]> {
    let mut at = None;
    g.wait_for(timeout, |m| {
        if let MavMessage::LOCAL_POSITION_NED(p) = m {
            let d = ((p.x - want[0]).powi(2) + (p.y - want[1]).powi(2) + (p.z - want[2]).powi(2))
                .sqrt();
            if d < tol {
                at = Some([p.x, p.y, p.z]);
                return true;
            }
        }
        false
    });
    at
}

fn wait_disarmed(g: &mut Gcs, timeout: Duration) -> bool {
    g.wait_for(timeout, |m| {
        matches!(m, MavMessage::HEARTBEAT(h)
            if !h.base_mode.contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED))
    })
    .is_some()
}

#[test]
fn identity_modes_and_parameters() {
    let mut g = start("ap-identity", "1");
    let h = g.heartbeat().expect("heartbeat");
    assert_eq!(h.autopilot, MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA);
    assert_eq!(h.mavtype, MavType::MAV_TYPE_QUADROTOR);
    assert!(h
        .base_mode
        .contains(MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED));
    assert_eq!(h.custom_mode, LOITER, "starts holding: LOITER");

    // DO_SET_MODE (param 2 the ArduCopter number) and SET_MODE.
    assert_eq!(mode(&mut g, GUIDED), Some(MavResult::MAV_RESULT_ACCEPTED));
    assert!(wait_mode(&mut g, GUIDED, Some(false), secs(3.0)));
    g.send(&MavMessage::SET_MODE(SET_MODE_DATA {
        custom_mode: POSHOLD,
        target_system: g.system_id,
        base_mode: MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
    }));
    assert!(wait_mode(&mut g, POSHOLD, Some(false), secs(3.0)));
    // A mode this vehicle does not fly: DENIED and a STATUSTEXT naming it.
    assert_eq!(
        g.command(
            MavCmd::MAV_CMD_DO_SET_MODE,
            [1.0, STABILIZE, 0.0, 0.0, 0.0, 0.0, 0.0]
        ),
        Some(MavResult::MAV_RESULT_DENIED)
    );
    g.pump(secs(0.3));
    assert!(
        g.full_texts().iter().any(|t| t.contains("STABILIZE")),
        "{:?}",
        g.full_texts()
    );
    assert!(wait_mode(&mut g, POSHOLD, None, secs(3.0)), "unchanged");

    // AUTOPILOT_VERSION: ArduPilot's capabilities.
    assert_eq!(
        g.command(
            MavCmd::MAV_CMD_REQUEST_MESSAGE,
            [
                common::id_of::<AUTOPILOT_VERSION_DATA>(),
                0.0,
                0.0,
                0.0,
                0.0,
                0.0,
                0.0
            ]
        ),
        Some(MavResult::MAV_RESULT_ACCEPTED)
    );
    let caps = match g.wait_for(secs(3.0), |m| matches!(m, MavMessage::AUTOPILOT_VERSION(_))) {
        Some(MavMessage::AUTOPILOT_VERSION(a)) => a.capabilities,
        _ => panic!("no AUTOPILOT_VERSION"),
    };
    assert!(caps.contains(MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT));
    assert!(caps
        .contains(MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT));

    // Parameters as in PX4's flavour, integers C-cast: CTRL_TYPE is 0 (LARS).
    let mut id = [0u8; 16];
    id[..9].copy_from_slice(b"CTRL_TYPE");
    g.send(&MavMessage::PARAM_REQUEST_READ(PARAM_REQUEST_READ_DATA {
        param_index: -1,
        target_system: g.system_id,
        target_component: 1,
        param_id: id.into(),
    }));
    let v = match g.wait_for(secs(3.0), |m| matches!(m, MavMessage::PARAM_VALUE(_))) {
        Some(MavMessage::PARAM_VALUE(p)) => p,
        _ => panic!("no PARAM_VALUE"),
    };
    assert_eq!(v.param_type, MavParamType::MAV_PARAM_TYPE_INT32);
    assert_eq!(v.param_value, 0.0, "C-cast LARS");
    g.send(&MavMessage::PARAM_SET(PARAM_SET_DATA {
        param_value: 1.0,
        target_system: g.system_id,
        target_component: 1,
        param_id: id.into(),
        param_type: MavParamType::MAV_PARAM_TYPE_INT32,
    }));
    let v = match g.wait_for(secs(3.0), |m| matches!(m, MavMessage::PARAM_VALUE(_))) {
        Some(MavMessage::PARAM_VALUE(p)) => p,
        _ => panic!("no PARAM_VALUE after PARAM_SET"),
    };
    assert_eq!(v.param_value, 1.0, "RGTC, C-cast both ways");
}

#[test]
fn guided_takeoff_targets_and_land() {
    let mut g = start("ap-guided", "2");
    wait_healthy(&mut g);
    // Take-off outside GUIDED-like modes and before arming: refused.
    assert_eq!(
        g.command(
            MavCmd::MAV_CMD_NAV_TAKEOFF,
            [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]
        ),
        Some(MavResult::MAV_RESULT_TEMPORARILY_REJECTED),
        "disarmed"
    );
    assert_eq!(mode(&mut g, GUIDED), Some(MavResult::MAV_RESULT_ACCEPTED));
    assert_eq!(g.arm(), Some(MavResult::MAV_RESULT_ACCEPTED));
    // param 7 = 1 m above home (PX4 would read it as 1 m AMSL).
    assert_eq!(
        g.command(
            MavCmd::MAV_CMD_NAV_TAKEOFF,
            [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]
        ),
        Some(MavResult::MAV_RESULT_ACCEPTED),
        "{:?}",
        g.full_texts()
    );
    let up = wait_at(&mut g, [0.0, 0.0, -1.0], 0.05, secs(20.0));
    assert!(up.is_some(), "no hover at 1 m; {:?}", g.full_texts());
    assert!(wait_mode(&mut g, GUIDED, Some(true), secs(2.0)));

    // One SET_POSITION_TARGET_LOCAL_NED (no stream): flown and held.
    g.send(&MavMessage::SET_POSITION_TARGET_LOCAL_NED(
        SET_POSITION_TARGET_LOCAL_NED_DATA {
            x: 0.5,
            y: 0.0,
            z: -1.0,
            type_mask: PositionTargetTypemask::from_bits_truncate(0b1101_1111_1000),
            coordinate_frame: MavFrame::MAV_FRAME_LOCAL_NED,
            target_system: g.system_id,
            target_component: 1,
            ..Default::default()
        },
    ));
    assert!(
        wait_at(&mut g, [0.5, 0.0, -1.0], 0.05, secs(15.0)).is_some(),
        "no arrival at (0.5, 0, -1); {:?}",
        g.full_texts()
    );
    // Still there 3 s later (of wall time, 6 s simulated): held without a stream.
    g.pump(secs(3.0));
    let p = g.local_position().expect("position");
    assert!(
        (p.x - 0.5).abs() < 0.05 && (p.z + 1.0).abs() < 0.05,
        "drifted: {p:?}"
    );

    // MAVProxy's `guided LAT LON ALT`: a MISSION_ITEM_INT with current = 2,
    // here 0.5 m south-west... of the origin: lat/lon of world (0, 0.3) m.
    let origin = autopilot::config::Config::default().gcs.origin;
    let (lat, lon, _) = origin.to_geodetic(&qball::Vec3::new(0.0, 0.3, 0.0));
    g.send(&MavMessage::MISSION_ITEM_INT(MISSION_ITEM_INT_DATA {
        x: (lat * 1e7).round() as i32,
        y: (lon * 1e7).round() as i32,
        z: 0.8,
        frame: MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
        command: MavCmd::MAV_CMD_NAV_WAYPOINT,
        current: 2,
        autocontinue: 1,
        target_system: g.system_id,
        target_component: 1,
        ..Default::default()
    }));
    let ack = g.wait_for(secs(3.0), |m| matches!(m, MavMessage::MISSION_ACK(_)));
    assert!(
        matches!(&ack, Some(MavMessage::MISSION_ACK(a)) if a.mavtype == MavMissionResult::MAV_MISSION_ACCEPTED),
        "{ack:?}"
    );
    // World (0, 0.3, 0.8) is NED (0, -0.3, -0.8).
    assert!(
        wait_at(&mut g, [0.0, -0.3, -0.8], 0.05, secs(15.0)).is_some(),
        "no arrival at the guided point; {:?}",
        g.full_texts()
    );

    // LAND: down and disarmed.
    assert_eq!(mode(&mut g, LAND), Some(MavResult::MAV_RESULT_ACCEPTED));
    assert!(wait_disarmed(&mut g, secs(30.0)), "{:?}", g.full_texts());
    let p = g.local_position().expect("position");
    assert!(p.z.abs() < 0.05, "landed at z {}", p.z);
    assert!(
        (p.y + 0.3).abs() < 0.1,
        "landed below the guided point: {p:?}"
    );
}

/// A wire item (the caller numbers them).
fn it(
    command: MavCmd,
    frame: MavFrame,
    p: [f32; 4],
    x: i32,
    y: i32,
    z: f32,
) -> MISSION_ITEM_INT_DATA {
    MISSION_ITEM_INT_DATA {
        param1: p[0],
        param2: p[1],
        param3: p[2],
        param4: p[3],
        x,
        y,
        z,
        command,
        frame,
        autocontinue: 1,
        mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
        ..Default::default()
    }
}

fn numbered(mut v: Vec<MISSION_ITEM_INT_DATA>) -> Vec<MISSION_ITEM_INT_DATA> {
    for (i, m) in v.iter_mut().enumerate() {
        m.seq = i as u16;
    }
    v
}

#[test]
fn missions_have_home_at_seq_0_and_auto_needs_a_takeoff() {
    let mut g = start("ap-mission", "2");
    wait_healthy(&mut g);
    let local = MavFrame::MAV_FRAME_LOCAL_NED;
    let none = MavFrame::MAV_FRAME_MISSION;
    // Row 0: a made-up home (the vehicle keeps its own).
    let home = it(
        MavCmd::MAV_CMD_NAV_WAYPOINT,
        MavFrame::MAV_FRAME_GLOBAL_INT,
        [0.0; 4],
        1,
        1,
        99.0,
    );
    let wp = it(MavCmd::MAV_CMD_NAV_WAYPOINT, local, [0.0; 4], 5000, 0, -1.0);
    let land = it(MavCmd::MAV_CMD_NAV_LAND, none, [0.0; 4], 0, 0, 0.0);
    let takeoff = it(
        MavCmd::MAV_CMD_NAV_TAKEOFF,
        MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
        [0.0; 4],
        0,
        0,
        1.0,
    );

    // Without a take-off item: uploaded, but AUTO from the floor is refused.
    let bad = numbered(vec![home.clone(), wp.clone(), land.clone()]);
    let up = g.upload_mission(&bad);
    assert_eq!(
        up.result(),
        Some(MavMissionResult::MAV_MISSION_ACCEPTED),
        "{:?}",
        g.full_texts()
    );
    assert_eq!(
        mode(&mut g, AUTO),
        Some(MavResult::MAV_RESULT_TEMPORARILY_REJECTED)
    );
    g.pump(secs(0.3));
    assert!(
        g.full_texts().iter().any(|t| t.contains("Missing Takeoff")),
        "{:?}",
        g.full_texts()
    );

    let good = numbered(vec![home, takeoff, wp, land]);
    let up = g.upload_mission(&good);
    assert_eq!(
        up.result(),
        Some(MavMissionResult::MAV_MISSION_ACCEPTED),
        "{:?}",
        g.full_texts()
    );
    // Download: 4 rows, row 0 the vehicle's home (global, near the origin,
    // not the uploaded 1e-7°), rows 1.. as uploaded.
    let back = g.download_mission().expect("download");
    assert_eq!(back.len(), 4);
    let origin = autopilot::config::Config::default().gcs.origin;
    assert_eq!(back[0].frame, MavFrame::MAV_FRAME_GLOBAL_INT);
    assert!(
        ((f64::from(back[0].x) * 1e-7) - origin.lat_deg).abs() < 1e-5,
        "{:?}",
        back[0]
    );
    assert!(
        (f64::from(back[0].z) - origin.alt_m).abs() < 0.1,
        "{:?}",
        back[0]
    );
    for (a, b) in good.iter().zip(&back).skip(1) {
        assert_eq!(
            (a.command, a.x, a.y, a.z),
            (b.command, b.x, b.y, b.z),
            "row {}",
            a.seq
        );
    }

    // GUIDED, arm, AUTO: take-off, waypoint 0.5 m north, land, disarm.
    assert_eq!(mode(&mut g, GUIDED), Some(MavResult::MAV_RESULT_ACCEPTED));
    assert_eq!(g.arm(), Some(MavResult::MAV_RESULT_ACCEPTED));
    assert_eq!(
        mode(&mut g, AUTO),
        Some(MavResult::MAV_RESULT_ACCEPTED),
        "{:?}",
        g.full_texts()
    );
    assert!(wait_mode(&mut g, AUTO, Some(true), secs(3.0)));
    let mut reached = Vec::new();
    let mut max_x = f32::MIN;
    let done = g.wait_for(secs(60.0), |m| {
        match m {
            MavMessage::MISSION_ITEM_REACHED(r) => reached.push(r.seq),
            MavMessage::LOCAL_POSITION_NED(p) => max_x = max_x.max(p.x),
            _ => {}
        }
        matches!(m, MavMessage::HEARTBEAT(h)
            if !h.base_mode.contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED))
    });
    assert!(
        done.is_some(),
        "not landed and disarmed; {:?}",
        g.full_texts()
    );
    // Items reached are numbered as the ground station numbered them (home 0).
    assert!(
        reached.contains(&1) && reached.contains(&2),
        "reached {reached:?}"
    );
    assert!(!reached.contains(&0), "home is not flown: {reached:?}");
    assert!((max_x - 0.5).abs() < 0.1, "waypoint x reached {max_x}");
    let p = g.local_position().expect("position");
    assert!(
        p.z.abs() < 0.05 && (p.x - 0.5).abs() < 0.1,
        "landed at {p:?}"
    );
}

#[test]
fn qb_items_upload_and_download_as_in_px4() {
    let mut g = start("ap-qb", "1");
    let path = common::repo().join("mission/missions/appendix-b-lissajous.toml");
    let file = mission::MissionFile::from_path(&path).expect("mission file");
    let items = mission::items::from_plan(&file);
    let frames = autopilot::shell::gcs::mission_frames::FrameRef {
        origin: autopilot::config::Config::default().gcs.origin,
        home_z_m: 0.0,
    };
    let wire =
        autopilot::shell::gcs::mission_frames::upload_items(&items, &frames).expect("wire items");
    let home = it(
        MavCmd::MAV_CMD_NAV_WAYPOINT,
        MavFrame::MAV_FRAME_GLOBAL_INT,
        [0.0; 4],
        0,
        0,
        0.0,
    );
    let list = numbered(std::iter::once(home).chain(wire.iter().cloned()).collect());
    let up = g.upload_mission(&list);
    assert_eq!(
        up.result(),
        Some(MavMissionResult::MAV_MISSION_ACCEPTED),
        "{:?}",
        g.full_texts()
    );
    let back = g.download_mission().expect("download");
    assert_eq!(back.len(), wire.len() + 1);
    let qb = back[1..]
        .iter()
        .filter(|b| (b.command as u16) >= 31000)
        .count();
    assert!(qb >= 2, "QB_* items kept: {qb}");
    for (a, b) in wire.iter().zip(&back[1..]) {
        assert_eq!(
            (
                a.command,
                a.param1.to_bits(),
                a.param2.to_bits(),
                a.x,
                a.y,
                a.z.to_bits()
            ),
            (
                b.command,
                b.param1.to_bits(),
                b.param2.to_bits(),
                b.x,
                b.y,
                b.z.to_bits()
            ),
            "item {}",
            b.seq
        );
    }
}
