//! The px4-sitl profile over MAVLink (issue 16), as a ground station sees it:
//! MAV_CMD_DO_ORBIT (refusal with the reason, POSCTL/ORBIT in the heartbeat,
//! ORBIT_EXECUTION_STATUS at 2 Hz, the circle flown), and the FENCE and RALLY
//! mission types (upload, download, clear, atomic refusal in events.log),
//! which the lab profile still refuses. MAVSDK's own call patterns are
//! tests/python/test_mavsdk_px4.py.

#![allow(deprecated)] // the `_INT` frames

mod common;

use common::{Gcs, VehicleOpts};
use mavlink::dialects::common::*;
use std::time::{Duration, Instant};

fn secs(s: f64) -> Duration {
    Duration::from_secs_f64(s)
}

fn px4(speed: &'static str) -> VehicleOpts {
    VehicleOpts {
        speed,
        instance: 0,
        extra: vec!["--profile".into(), "px4-sitl".into()],
    }
}

const ORBIT_MODE: u32 = (3 << 16) | (1 << 24);

fn events_log(g: &Gcs) -> String {
    std::fs::read_to_string(g.log_dir().expect("log folder").join("events.log")).unwrap_or_default()
}

#[test]
fn orbit_over_mavlink() {
    let mut g = Gcs::start("px4-orbit", px4("2"));
    let home = g.home_position().expect("HOME_POSITION");
    // PX4 SITL's home (autopilot::profile::PX4_HOME).
    assert_eq!((home.latitude, home.longitude), (473_977_420, 85_455_940));
    assert_eq!(home.altitude, 488_000);
    g.takeoff_and_hover(secs(40.0));
    let nan = f32::NAN;
    // 3 m/s on a 1 m circle needs 9 m/s²: DENIED, and the text says so.
    assert_eq!(
        g.command(
            MavCmd::MAV_CMD_DO_ORBIT,
            [1.0, 3.0, 0.0, nan, nan, nan, nan]
        ),
        Some(MavResult::MAV_RESULT_DENIED)
    );
    let t = g.text_or_wait("Orbit denied", secs(2.0));
    assert!(
        t.as_deref().is_some_and(|t| t.contains("9.00 m/s²")),
        "{t:?}"
    );
    // Here (NaN centre, NaN altitude), 2 m, 1 m/s, clockwise.
    assert_eq!(
        g.command(
            MavCmd::MAV_CMD_DO_ORBIT,
            [2.0, 1.0, 0.0, nan, nan, nan, nan]
        ),
        Some(MavResult::MAV_RESULT_ACCEPTED),
        "texts {:?}",
        g.full_texts()
    );
    assert!(
        g.wait_for(
            secs(3.0),
            |m| matches!(m, MavMessage::HEARTBEAT(h) if h.custom_mode == ORBIT_MODE)
        )
        .is_some(),
        "heartbeat in POSCTL/ORBIT"
    );
    // 6 s of simulation time (speed 2): about 12 ORBIT_EXECUTION_STATUS, and
    // the vehicle on the circle once the transfer (from the centre) is over.
    let t0 = Instant::now();
    let mut status = Vec::new();
    let mut radii = Vec::new();
    while t0.elapsed() < secs(3.0) {
        for m in g.pump(secs(0.05)) {
            match m {
                MavMessage::ORBIT_EXECUTION_STATUS(s) => status.push(s),
                MavMessage::LOCAL_POSITION_NED(p) => radii.push((p.x.hypot(p.y), p.z)),
                _ => {}
            }
        }
    }
    assert!(
        (9..=14).contains(&status.len()),
        "{} ORBIT_EXECUTION_STATUS in 6 s at 2 Hz",
        status.len()
    );
    for s in &status {
        assert_eq!(s.radius, 2.0);
        assert_eq!(s.frame, MavFrame::MAV_FRAME_GLOBAL);
        assert!(
            (s.x - home.latitude).abs() <= 2 && (s.y - home.longitude).abs() <= 2,
            "{s:?}"
        );
        assert!(
            (s.z - 490.5).abs() < 0.1,
            "centre 2.5 m above home AMSL: {}",
            s.z
        );
    }
    // Wait out the entry, then one stretch on the circle.
    let on: Vec<(f32, f32)> = (0..200)
        .flat_map(|_| g.pump(secs(0.05)))
        .filter_map(|m| match m {
            MavMessage::LOCAL_POSITION_NED(p) => Some((p.x.hypot(p.y), p.z)),
            _ => None,
        })
        .collect();
    let tail = &on[on.len() / 2..];
    assert!(tail.len() > 20, "{} samples", tail.len());
    for (r, z) in tail {
        assert!(
            (r - 2.0).abs() < 0.15 && (z + 2.5).abs() < 0.15,
            "r {r} z {z}; all {on:?}; texts {:?}",
            g.full_texts()
        );
    }
    let log = events_log(&g);
    assert!(
        log.contains("Orbit denied: 3 m/s on 1.00 m needs 9.00 m/s²"),
        "{log}"
    );
}

fn fence_item(seq: u16, cmd: MavCmd, p1: f32, north_m: f64, east_m: f64) -> MISSION_ITEM_INT_DATA {
    let lat = 47.397742 + (north_m / 6_371_000.0).to_degrees();
    let lon = 8.545594 + (east_m / (6_371_000.0 * 47.397742f64.to_radians().cos())).to_degrees();
    MISSION_ITEM_INT_DATA {
        param1: p1,
        x: (lat * 1e7).round() as i32,
        y: (lon * 1e7).round() as i32,
        seq,
        command: cmd,
        frame: MavFrame::MAV_FRAME_GLOBAL_INT,
        autocontinue: 1,
        mission_type: MavMissionType::MAV_MISSION_TYPE_FENCE,
        ..Default::default()
    }
}

/// Uploads `items` as plan type `t`; the MISSION_ACK.
fn upload(
    g: &mut Gcs,
    t: MavMissionType,
    items: &[MISSION_ITEM_INT_DATA],
) -> Option<MISSION_ACK_DATA> {
    g.send(&MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
        count: items.len() as u16,
        target_system: g.system_id,
        target_component: 1,
        mission_type: t,
        opaque_id: 0,
    }));
    loop {
        match g.wait_for(secs(5.0), |m| {
            matches!(
                m,
                MavMessage::MISSION_REQUEST_INT(_) | MavMessage::MISSION_ACK(_)
            )
        }) {
            Some(MavMessage::MISSION_REQUEST_INT(r)) => {
                assert_eq!(r.mission_type, t, "requests name the plan type");
                let mut it = items[usize::from(r.seq)].clone();
                it.target_system = g.system_id;
                it.target_component = 1;
                it.mission_type = t;
                g.send(&MavMessage::MISSION_ITEM_INT(it));
            }
            Some(MavMessage::MISSION_ACK(a)) => return Some(a),
            _ => return None,
        }
    }
}

/// Downloads plan type `t`: the items.
fn download(g: &mut Gcs, t: MavMissionType) -> Vec<MISSION_ITEM_INT_DATA> {
    g.send(&MavMessage::MISSION_REQUEST_LIST(
        MISSION_REQUEST_LIST_DATA {
            target_system: g.system_id,
            target_component: 1,
            mission_type: t,
        },
    ));
    let count = g
        .next(secs(3.0), |m| match m {
            MavMessage::MISSION_COUNT(c) if c.mission_type == t => Some(c.count),
            _ => None,
        })
        .expect("MISSION_COUNT");
    let mut out = Vec::new();
    for seq in 0..count {
        g.send(&MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
            seq,
            target_system: g.system_id,
            target_component: 1,
            mission_type: t,
        }));
        let it = g
            .next(secs(3.0), |m| match m {
                MavMessage::MISSION_ITEM_INT(i) if i.seq == seq => Some(i.clone()),
                _ => None,
            })
            .expect("MISSION_ITEM_INT");
        assert_eq!(it.mission_type, t);
        out.push(it);
    }
    g.send(&MavMessage::MISSION_ACK(MISSION_ACK_DATA {
        target_system: g.system_id,
        target_component: 1,
        mavtype: MavMissionResult::MAV_MISSION_ACCEPTED,
        mission_type: t,
        opaque_id: 0,
    }));
    out
}

fn square() -> Vec<MISSION_ITEM_INT_DATA> {
    let v = MavCmd::MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION;
    [(-20.0, -20.0), (20.0, -20.0), (20.0, 20.0), (-20.0, 20.0)]
        .iter()
        .enumerate()
        .map(|(k, &(n, e))| fence_item(k as u16, v, 4.0, n, e))
        .collect()
}

#[test]
fn fence_and_rally_upload_download_clear() {
    const FENCE: MavMissionType = MavMissionType::MAV_MISSION_TYPE_FENCE;
    const RALLY: MavMissionType = MavMissionType::MAV_MISSION_TYPE_RALLY;
    let mut g = Gcs::start("px4-fence", px4("1"));
    let sq = square();
    let ack = upload(&mut g, FENCE, &sq).expect("MISSION_ACK");
    assert_eq!(
        (ack.mavtype, ack.mission_type),
        (MavMissionResult::MAV_MISSION_ACCEPTED, FENCE)
    );
    g.pump(secs(0.5));
    assert!(
        g.full_texts()
            .iter()
            .any(|t| t.contains("1 inclusion, 0 exclusion zones from 4 items")),
        "{:?}",
        g.full_texts()
    );
    let back = download(&mut g, FENCE);
    assert_eq!(back.len(), 4);
    for (a, b) in back.iter().zip(&sq) {
        assert_eq!(
            (a.x, a.y, a.param1, a.command),
            (b.x, b.y, b.param1, b.command)
        );
    }
    // A polygon of 2 vertices: INVALID_PARAM1, named; the square stays.
    let mut bad = sq[..2].to_vec();
    for it in &mut bad {
        it.param1 = 2.0;
    }
    let ack = upload(&mut g, FENCE, &bad).expect("MISSION_ACK");
    assert_eq!(ack.mavtype, MavMissionResult::MAV_MISSION_INVALID_PARAM1);
    g.pump(secs(0.5));
    assert!(
        g.full_texts().iter().any(|t| t.contains("vertex count 2")),
        "{:?}",
        g.full_texts()
    );
    assert_eq!(download(&mut g, FENCE).len(), 4, "atomic: the square stays");
    // A rally point 10 m North, 5 m up.
    let mut r = fence_item(0, MavCmd::MAV_CMD_NAV_RALLY_POINT, 0.0, 10.0, 0.0);
    r.frame = MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT;
    r.z = 5.0;
    let ack = upload(&mut g, RALLY, &[r.clone()]).expect("MISSION_ACK");
    assert_eq!(ack.mavtype, MavMissionResult::MAV_MISSION_ACCEPTED);
    let rb = download(&mut g, RALLY);
    assert_eq!(rb.len(), 1);
    assert_eq!((rb[0].x, rb[0].y, rb[0].z), (r.x, r.y, 5.0));
    // The mission store is not touched by either.
    assert!(g.download_mission().expect("mission download").is_empty());
    // Clear the fence: empty again.
    g.send(&MavMessage::MISSION_CLEAR_ALL(MISSION_CLEAR_ALL_DATA {
        target_system: g.system_id,
        target_component: 1,
        mission_type: FENCE,
    }));
    let a = g
        .next(secs(3.0), |m| match m {
            MavMessage::MISSION_ACK(a) => Some(a.clone()),
            _ => None,
        })
        .expect("MISSION_ACK");
    assert_eq!(
        (a.mavtype, a.mission_type),
        (MavMissionResult::MAV_MISSION_ACCEPTED, FENCE)
    );
    assert!(download(&mut g, FENCE).is_empty());
    assert_eq!(
        download(&mut g, RALLY).len(),
        1,
        "only the fence was cleared"
    );
    g.pump(secs(0.3));
    let log = events_log(&g);
    for line in [
        "FENCE uploaded",
        "FENCE upload refused (MAV_MISSION_INVALID_PARAM1)",
        "RALLY uploaded, 1 points",
        "FENCE cleared",
    ] {
        assert!(log.contains(line), "{line}: {log}");
    }

    // The lab profile still refuses fences (unchanged).
    let mut lab = Gcs::start("lab-fence", VehicleOpts::default());
    let ack = upload(&mut lab, FENCE, &sq).expect("MISSION_ACK");
    assert_eq!(ack.mavtype, MavMissionResult::MAV_MISSION_UNSUPPORTED);
    assert_eq!(
        lab.command(
            MavCmd::MAV_CMD_DO_ORBIT,
            [2.0, 1.0, 0.0, f32::NAN, f32::NAN, f32::NAN, f32::NAN]
        ),
        Some(MavResult::MAV_RESULT_UNSUPPORTED)
    );
}
