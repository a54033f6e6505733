//! The mission protocol (<https://mavlink.io/en/services/mission.html>) as a
//! ground station sees it: upload, download, clear, refusals (atomic: the
//! previous mission stays), out-of-order items, capacity, the upload timeout,
//! set-current; then missions flown: a waypoint mission and an Appendix B
//! shape sent as the user-range QB_* items (docs/mavlink.md).
//!
//! The protocol's retries run on wall time (a link property), so the
//! protocol tests run at --speed 1; the flights run at --speed 4 and measure
//! everything on the vehicle's clock (time_boot_ms).
//!
//! Each test runs in both flavours (`name::px4`, `name::ardupilot`:
//! common/flavour.rs). The lists here are numbered from 0; in the ArduPilot
//! flavour they go up with a home row first (item k is row k + 1), and every
//! seq the vehicle says (requests, MISSION_CURRENT, MISSION_ITEM_REACHED, the
//! item a refusal names) is a row.

#![allow(deprecated)] // MISSION_SET_CURRENT, MISSION_REQUEST, the `_INT` frames

mod common;

use common::flavour::{both_flavours, Flavour};
use common::{Gcs, Upload};
use mavlink::dialects::common::*;
use mavlink::MessageData;
use mission::items::{cmd, ItemContext};
use mission::{Item, MissionFile, Trajectory};
use std::time::{Duration, Instant};

fn secs(s: f64) -> Duration {
    Duration::from_secs_f64(s)
}

/// The next message `f` picks (None: none within `timeout`).
fn next<T>(
    g: &mut Gcs,
    timeout: Duration,
    mut f: impl FnMut(&MavMessage) -> Option<T>,
) -> Option<T> {
    let mut out = None;
    g.wait_for(timeout, |m| {
        out = f(m);
        out.is_some()
    });
    out
}

/// Waits for a new STATUSTEXT containing `needle` (true if one came).
fn wait_text(g: &mut Gcs, needle: &str, timeout: Duration) -> bool {
    g.wait_for(timeout, |m| {
        matches!(m, MavMessage::STATUSTEXT(s) if s.text.to_str().unwrap_or("").contains(needle))
    })
    .is_some()
}

const NAN: f32 = f32::NAN;
const LOCAL: MavFrame = MavFrame::MAV_FRAME_LOCAL_NED;
const NONE: MavFrame = MavFrame::MAV_FRAME_MISSION;
const REL: MavFrame = MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT;

/// A wire item (seq set by [`numbered`]).
fn item(
    frame: MavFrame,
    command: MavCmd,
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
        seq: 0,
        command,
        target_system: 0,
        target_component: 0,
        frame,
        current: 0,
        autocontinue: 1,
        mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
    }
}

fn numbered(mut list: Vec<MISSION_ITEM_INT_DATA>) -> Vec<MISSION_ITEM_INT_DATA> {
    for (i, it) in list.iter_mut().enumerate() {
        it.seq = i as u16;
    }
    list
}

/// Waypoints of [`waypoint_mission`], NED m.
const WP1: [f32; 3] = [0.5, 0.0, -1.0];
const WP2: [f32; 3] = [0.5, 0.5, -1.2];

/// Take off straight up to 1 m (LOCAL_NED at the launch point), two
/// waypoints (LOCAL_NED, x, y in m × 1e4, hold 1 s, default acceptance
/// radius), land at the predicted point (GLOBAL_RELATIVE_ALT_INT with
/// latitude = longitude = 0: "here").
fn waypoint_mission() -> Vec<MISSION_ITEM_INT_DATA> {
    let e4 = |m: f32| (m * 1e4).round() as i32;
    let wp = |p: [f32; 3]| {
        item(
            LOCAL,
            MavCmd::MAV_CMD_NAV_WAYPOINT,
            [1.0, 0.0, 0.0, NAN],
            e4(p[0]),
            e4(p[1]),
            p[2],
        )
    };
    numbered(vec![
        item(
            LOCAL,
            MavCmd::MAV_CMD_NAV_TAKEOFF,
            [0.0, 0.0, 0.0, NAN],
            0,
            0,
            -1.0,
        ),
        wp(WP1),
        wp(WP2),
        item(
            REL,
            MavCmd::MAV_CMD_NAV_LAND,
            [0.0, 0.0, 0.0, NAN],
            0,
            0,
            0.0,
        ),
    ])
}

/// Field-by-field equality of what was sent and what came back (NaN params
/// equal NaN; `current` and the target ids are per transfer, not content).
fn same_items(a: &[MISSION_ITEM_INT_DATA], b: &[MISSION_ITEM_INT_DATA]) -> Result<(), String> {
    if a.len() != b.len() {
        return Err(format!("{} items, expected {}", b.len(), a.len()));
    }
    let f = |x: f32, y: f32| x == y || (x.is_nan() && y.is_nan());
    for (x, y) in a.iter().zip(b) {
        let same = x.seq == y.seq
            && x.frame == y.frame
            && x.command == y.command
            && f(x.param1, y.param1)
            && f(x.param2, y.param2)
            && f(x.param3, y.param3)
            && f(x.param4, y.param4)
            && x.x == y.x
            && x.y == y.y
            && f(x.z, y.z)
            && x.autocontinue == y.autocontinue
            && x.mission_type == y.mission_type;
        if !same {
            return Err(format!("item {}: sent {x:?}, got {y:?}", x.seq));
        }
    }
    Ok(())
}

both_flavours!(
    upload_download_and_clear,
    refused_uploads_leave_the_previous_mission,
    an_out_of_order_item_is_dropped_and_the_expected_one_re_requested,
    more_items_than_the_capacity_is_no_space,
    a_silent_upload_is_re_requested_then_cancelled,
    set_current_broadcasts_mission_current,
    a_waypoint_mission_flies_in_order_and_lands_at_the_last_waypoint,
    every_shipped_mission_round_trips_toml_items_upload_download_toml,
    an_appendix_b_vertical_circle_flown_from_mission_items,
    the_current_item_is_the_same_in_mission_current_and_the_download,
);

/// Uploads and asserts the protocol's happy path: one MISSION_REQUEST_INT
/// per row, in order, then MISSION_ACK ACCEPTED.
fn upload_ok(f: Flavour, g: &mut Gcs, items: &[MISSION_ITEM_INT_DATA]) -> Upload {
    let up = f.upload(g, items);
    let want = f.rows(&(0..items.len() as u16).collect::<Vec<_>>());
    assert_eq!(up.requests, want, "one request per item, in order");
    assert_eq!(
        up.legacy_requests, 0,
        "MISSION_REQUEST_INT, not MISSION_REQUEST"
    );
    assert_eq!(
        up.result(),
        Some(MavMissionResult::MAV_MISSION_ACCEPTED),
        "{:?}; texts {:?}",
        up.ack,
        g.full_texts()
    );
    let a = up.ack.as_ref().unwrap();
    assert_eq!(
        (a.target_system, a.target_component),
        (255, 190),
        "ACK to us"
    );
    up
}

fn assert_mission_is(f: Flavour, g: &mut Gcs, items: &[MISSION_ITEM_INT_DATA], what: &str) {
    let back = f.download(g).expect("download");
    if let Err(e) = same_items(items, &back) {
        panic!("{what}: {e}");
    }
}

fn upload_download_and_clear(f: Flavour) {
    let mut g = f.start("mis-updown", "1");
    let items = waypoint_mission();
    let up = upload_ok(f, &mut g, &items);
    let id = up.ack.as_ref().unwrap().opaque_id;
    assert_ne!(id, 0, "a stored mission has a plan id");

    // Download: the same items, and MISSION_COUNT carries the same plan id.
    g.send(&MavMessage::MISSION_REQUEST_LIST(
        MISSION_REQUEST_LIST_DATA {
            target_system: g.system_id,
            target_component: 1,
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
        },
    ));
    let c = next(&mut g, secs(3.0), |m| match m {
        MavMessage::MISSION_COUNT(c) => Some(c.clone()),
        _ => None,
    })
    .expect("MISSION_COUNT");
    assert_eq!((c.count, c.opaque_id), (f.row(4), id));
    let back = f.download(&mut g).expect("download");
    same_items(&items, &back).unwrap();
    let flags: Vec<u8> = back.iter().map(|i| i.current).collect();
    assert_eq!(flags, [1, 0, 0, 0], "item 0 is current after an upload");

    // Clear: ACCEPTED, then nothing to download and MISSION_CURRENT says so.
    assert_eq!(
        g.clear_mission(),
        Some(MavMissionResult::MAV_MISSION_ACCEPTED)
    );
    assert!(f.download(&mut g).expect("download").is_empty());
    let cur = next(&mut g, secs(2.5), |m| match m {
        MavMessage::MISSION_CURRENT(c) => Some(c.clone()),
        _ => None,
    })
    .expect("MISSION_CURRENT (1 Hz)");
    assert_eq!(
        (cur.total, cur.mission_state, cur.mission_id),
        (u16::MAX, MissionState::MISSION_STATE_NO_MISSION, 0),
        "no mission after MISSION_CLEAR_ALL"
    );
}

fn refused_uploads_leave_the_previous_mission(f: Flavour) {
    let mut g = f.start("mis-refuse", "1");
    let good = waypoint_mission();
    let id = upload_ok(f, &mut g, &good).ack.unwrap().opaque_id;
    // The refusals name the row: item 2 is row 2 (PX4), 3 (ArduPilot).
    let item2 = format!("item {}", f.row(2));

    // (what, the list, the MISSION_ACK result, a word of the STATUSTEXT)
    let mut gripper = good.clone();
    gripper.insert(
        2,
        item(
            NONE,
            MavCmd::MAV_CMD_DO_GRIPPER,
            [1.0, 0.0, 0.0, 0.0],
            0,
            0,
            0.0,
        ),
    );
    let mut frame = good.clone();
    frame[1].frame = MavFrame::MAV_FRAME_BODY_FRD;
    let mut hold = good.clone();
    hold[2].param1 = -1.0;
    // A circle (QB_TRACK_CIRCLE + its QB_PARAMS) with a NaN radius.
    let mut circle = good.clone();
    circle.insert(
        3,
        item(
            LOCAL,
            MavCmd::MAV_CMD_WAYPOINT_USER_2,
            [10.0, NAN, 0.5, 0.0],
            5000,
            0,
            -1.0,
        ),
    );
    circle.insert(
        4,
        item(
            NONE,
            MavCmd::MAV_CMD_USER_1,
            [0.0, 0.0, 0.0, 0.0],
            0,
            0,
            0.0,
        ),
    );
    let cases = [
        (
            "DO_GRIPPER in a mission",
            numbered(gripper),
            MavMissionResult::MAV_MISSION_UNSUPPORTED,
            item2.as_str(),
        ),
        (
            "a waypoint in MAV_FRAME_BODY_FRD",
            frame,
            MavMissionResult::MAV_MISSION_UNSUPPORTED_FRAME,
            "frame 12",
        ),
        (
            "a negative hold time",
            hold,
            MavMissionResult::MAV_MISSION_INVALID_PARAM1,
            item2.as_str(),
        ),
        (
            "a NaN circle radius",
            numbered(circle),
            MavMissionResult::MAV_MISSION_INVALID_PARAM2,
            "radius",
        ),
    ];
    let n_cases = cases.len();
    for (what, list, want, word) in cases {
        let up = f.upload(&mut g, &list);
        // The whole list is checked once it is in (atomic replace), so every
        // item is still asked for exactly once.
        let all = f.rows(&(0..list.len() as u16).collect::<Vec<_>>());
        assert_eq!(up.requests, all, "{what}");
        assert_eq!(up.result(), Some(want), "{what}: {:?}", up.ack);
        assert_eq!(up.ack.as_ref().unwrap().opaque_id, 0, "{what}: no new plan");
        g.pump(secs(0.3));
        let texts = g.full_texts();
        assert!(
            texts.last().is_some_and(|t| t.contains(word)),
            "{what}: the STATUSTEXT says why: {texts:?}"
        );
        assert_mission_is(f, &mut g, &good, what);
    }
    // Each refusal is a line in events.log with the result and the reason
    // (issue 16: the user can tell why afterwards too).
    let log = std::fs::read_to_string(g.log_dir().expect("log folder").join("events.log"))
        .expect("events.log");
    let refused: Vec<&str> = log
        .lines()
        .filter(|l| l.contains("MISSION upload refused"))
        .collect();
    assert_eq!(refused.len(), n_cases, "one line per refusal: {log}");
    for (line, (want, word)) in refused.iter().zip([
        ("MAV_MISSION_UNSUPPORTED)", item2.as_str()),
        ("MAV_MISSION_UNSUPPORTED_FRAME", "frame 12"),
        ("MAV_MISSION_INVALID_PARAM1", item2.as_str()),
        ("MAV_MISSION_INVALID_PARAM2", "radius"),
    ]) {
        assert!(line.contains(want) && line.contains(word), "{line}");
    }
    // The plan id did not change either.
    g.send(&MavMessage::MISSION_REQUEST_LIST(
        MISSION_REQUEST_LIST_DATA {
            target_system: g.system_id,
            target_component: 1,
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
        },
    ));
    let c = next(&mut g, secs(3.0), |m| match m {
        MavMessage::MISSION_COUNT(c) => Some(c.clone()),
        _ => None,
    })
    .expect("MISSION_COUNT");
    assert_eq!((c.count, c.opaque_id), (f.row(4), id));
}

fn an_out_of_order_item_is_dropped_and_the_expected_one_re_requested(f: Flavour) {
    // The spec: "If an item is received out-of-sequence the expected item
    // should be re-requested by the vehicle (the out-of-sequence item is
    // dropped)", and it is not an error. mission_proto.rs does exactly that
    // (and only gives up, INVALID_SEQUENCE, after 5 such re-requests in a row).
    let mut g = f.start("mis-order", "1");
    let items = waypoint_mission();
    let mut skipped = false;
    let up = f.upload_with(&mut g, 4, |seq| {
        if seq == 1 && !skipped {
            skipped = true;
            return Some(items[2].clone()); // seq 2 where 1 is expected
        }
        Some(items[usize::from(seq)].clone())
    });
    assert_eq!(
        up.requests,
        f.rows(&[0, 1, 1, 2, 3]),
        "item 1 re-requested once"
    );
    assert_eq!(up.result(), Some(MavMissionResult::MAV_MISSION_ACCEPTED));
    assert_mission_is(f, &mut g, &items, "after an out-of-order item");
}

fn more_items_than_the_capacity_is_no_space(f: Flavour) {
    let mut g = f.start("mis-space", "1");
    // 1000 rows (ArduPilot: home and 999 items).
    let up = f.upload_with(&mut g, 1000 - f.first_row(), |_| None);
    assert_eq!(up.result(), Some(MavMissionResult::MAV_MISSION_NO_SPACE));
    assert!(
        up.requests.is_empty(),
        "nothing requested: {:?}",
        up.requests
    );
    g.pump(secs(0.3));
    assert!(
        g.full_texts()
            .iter()
            .any(|t| t.contains("1000") && t.contains("256")),
        "{:?}",
        g.full_texts()
    );
    // Exactly the capacity (256 rows) fits: 255 waypoints and a landing
    // (ArduPilot: home takes a row, as AP_Mission counts it: 254).
    let e4 = |m: f32| (m * 1e4).round() as i32;
    let mut list: Vec<_> = (0..255 - f.first_row())
        .map(|k| {
            let a = k as f32 * 0.1;
            item(
                LOCAL,
                MavCmd::MAV_CMD_NAV_WAYPOINT,
                [0.0, 0.0, 0.0, NAN],
                e4(0.5 * a.cos()),
                e4(0.5 * a.sin()),
                -1.0,
            )
        })
        .collect();
    list.push(item(
        NONE,
        MavCmd::MAV_CMD_NAV_LAND,
        [0.0, 0.0, 0.0, NAN],
        0,
        0,
        0.0,
    ));
    upload_ok(f, &mut g, &numbered(list));
}

fn a_silent_upload_is_re_requested_then_cancelled(f: Flavour) {
    let mut g = f.start("mis-timeout", "1");
    let good = waypoint_mission();
    upload_ok(f, &mut g, &good);
    // MISSION_COUNT, then nothing (ArduPilot: the home row, then nothing).
    let t = Instant::now();
    let up = f.upload_with(&mut g, 3, |_| None);
    let took = t.elapsed().as_secs_f64();
    eprintln!(
        "timeout: requests {:?} at {:?} s; ack {:?} after {took:.2} s",
        up.requests, up.request_times_s, up.ack
    );
    // mission_proto.rs, PX4's timing (mavlink_mission.h): re-send the
    // request 250 ms after it went unanswered, and cancel when the partner
    // has sent nothing for 5 s. So about 20 requests, all for item 0 (after
    // ArduPilot's home row), 0.25 s apart, and the ACK 5 s after the last
    // row sent. The spec: "If no response is received after a number of
    // retries then the client must cancel the operation"; a timeout is not
    // an error, so the cancel result, MAV_MISSION_OPERATION_CANCELLED.
    let first = usize::from(f.first_row());
    assert_eq!(up.requests[..first], f.rows(&[])[..], "{:?}", up.requests);
    let silent = &up.requests[first..];
    assert!(
        silent.iter().all(|&s| s == f.first_row()),
        "{:?}",
        up.requests
    );
    assert!(
        (16..=21).contains(&silent.len()),
        "{} requests in 5 s (one per 0.25 s)",
        silent.len()
    );
    for w in up.request_times_s[first..].windows(2) {
        let dt = w[1] - w[0];
        assert!((dt - 0.25).abs() < 0.15, "retry interval {dt} s (0.25 s)");
    }
    assert_eq!(
        up.result(),
        Some(MavMissionResult::MAV_MISSION_OPERATION_CANCELLED)
    );
    assert!((took - 5.0).abs() < 1.0, "gave up after {took} s (5 s)");
    g.pump(secs(0.3)); // the STATUSTEXT follows the ACK
    assert!(
        g.full_texts().iter().any(|t| t.contains("timed out")),
        "{:?}",
        g.full_texts()
    );
    assert_mission_is(f, &mut g, &good, "after a timed-out upload");
}

fn set_current_broadcasts_mission_current(f: Flavour) {
    let mut g = f.start("mis-current", "1");
    upload_ok(f, &mut g, &waypoint_mission());
    let two = f.row(2);
    let set = |g: &mut Gcs, seq: u16| {
        let s = g.system_id;
        g.send(&MavMessage::MISSION_SET_CURRENT(MISSION_SET_CURRENT_DATA {
            seq,
            target_system: s,
            target_component: 1,
        }));
    };
    set(&mut g, two);
    // The answer, not the 1 Hz stream: within 0.5 s.
    let c = next(&mut g, secs(0.5), |m| match m {
        MavMessage::MISSION_CURRENT(c) if c.seq == two => Some(c.clone()),
        _ => None,
    })
    .expect("MISSION_CURRENT item 2 right after MISSION_SET_CURRENT");
    assert_eq!(c.total, f.row(4));
    // No item 9: a STATUSTEXT, and the current item stays 2.
    set(&mut g, 9);
    assert!(
        wait_text(&mut g, "no item 9", secs(1.0)),
        "{:?}",
        g.full_texts()
    );
    let c = next(&mut g, secs(2.5), |m| match m {
        MavMessage::MISSION_CURRENT(c) => Some(c.clone()),
        _ => None,
    })
    .expect("MISSION_CURRENT");
    assert_eq!(c.seq, two, "unchanged by a bad MISSION_SET_CURRENT");
    let back = f.download(&mut g).expect("download");
    let flags: Vec<u8> = back.iter().map(|i| i.current).collect();
    assert_eq!(flags, [0, 0, 1, 0], "the download marks item 2 current");
}

// ------------------------------------------------------------------ flights

/// What a flight produced: everything received from arming to the disarm.
fn fly_mission(f: Flavour, g: &mut Gcs, timeout: Duration) -> Vec<MavMessage> {
    let healthy = g.wait_for(secs(10.0), |m| {
        matches!(m, MavMessage::SYS_STATUS(s) if s
            .onboard_control_sensors_health
            .contains(MavSysStatusSensor::MAV_SYS_STATUS_PREARM_CHECK))
    });
    assert!(healthy.is_some(), "no position estimate");
    let from = g.rx.len();
    f.start_mission(g);
    let mut armed_seen = false;
    let done = g.wait_for(timeout, |m| match m {
        MavMessage::HEARTBEAT(h) => {
            let armed = h
                .base_mode
                .contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED);
            armed_seen |= armed;
            armed_seen && !armed
        }
        _ => false,
    });
    assert!(
        done.is_some(),
        "mission did not end in a disarm; texts {:?}",
        g.full_texts()
    );
    g.rx[from..].to_vec()
}

fn reached(msgs: &[MavMessage]) -> Vec<(usize, u16)> {
    msgs.iter()
        .enumerate()
        .filter_map(|(i, m)| match m {
            MavMessage::MISSION_ITEM_REACHED(r) => Some((i, r.seq)),
            _ => None,
        })
        .collect()
}

fn currents(msgs: &[MavMessage]) -> Vec<(usize, u16)> {
    msgs.iter()
        .enumerate()
        .filter_map(|(i, m)| match m {
            MavMessage::MISSION_CURRENT(c) => Some((i, c.seq)),
            _ => None,
        })
        .collect()
}

fn positions(msgs: &[MavMessage]) -> Vec<LOCAL_POSITION_NED_DATA> {
    msgs.iter()
        .filter_map(|m| match m {
            MavMessage::LOCAL_POSITION_NED(p) => Some(p.clone()),
            _ => None,
        })
        .collect()
}

/// The latest LOCAL_POSITION_NED before message `i`.
fn position_before(msgs: &[MavMessage], i: usize) -> LOCAL_POSITION_NED_DATA {
    positions(&msgs[..i]).pop().expect("a position before")
}

/// MISSION_ITEM_REACHED in item order, each item that makes a leg once, and
/// MISSION_CURRENT moving to each next item only after the one before was
/// reached (`legs` numbered from 0; the vehicle says rows).
fn check_progress(f: Flavour, msgs: &[MavMessage], legs: &[u16]) {
    let legs: Vec<u16> = legs.iter().map(|&k| f.row(k)).collect();
    let legs = &legs[..];
    let r = reached(msgs);
    let seqs: Vec<u16> = r.iter().map(|x| x.1).collect();
    assert_eq!(seqs, legs, "MISSION_ITEM_REACHED");
    let c = currents(msgs);
    let cseq: Vec<u16> = c.iter().map(|x| x.1).collect();
    assert!(
        cseq.windows(2).all(|w| w[0] <= w[1]),
        "MISSION_CURRENT goes forward: {cseq:?}"
    );
    for w in legs.windows(2) {
        let first = c.iter().find(|x| x.1 == w[1]).map(|x| x.0);
        let done = r.iter().find(|x| x.1 == w[0]).map(|x| x.0);
        match (done, first) {
            (Some(d), Some(f)) => assert!(
                d < f,
                "MISSION_CURRENT {} before MISSION_ITEM_REACHED {}",
                w[1],
                w[0]
            ),
            _ => panic!("item {} never current: {cseq:?}", w[1]),
        }
    }
}

fn a_waypoint_mission_flies_in_order_and_lands_at_the_last_waypoint(f: Flavour) {
    let mut g = f.start("mis-fly-wp", "4");
    let items = waypoint_mission();
    upload_ok(f, &mut g, &items);
    let msgs = fly_mission(f, &mut g, secs(60.0));
    check_progress(f, &msgs, &[0, 1, 2, 3]);
    // Each waypoint is reached within its acceptance radius (0 → 0.1 m).
    let r = reached(&msgs);
    for (i, seq) in &r {
        let wp = match seq - f.first_row() {
            1 => WP1,
            2 => WP2,
            _ => continue,
        };
        let p = position_before(&msgs, *i);
        let d = ((p.x - wp[0]).powi(2) + (p.y - wp[1]).powi(2) + (p.z - wp[2]).powi(2)).sqrt();
        eprintln!("waypoint {seq} reached {d:.4} m from it");
        assert!(d < 0.1, "waypoint {seq} reached {d} m away ({p:?})");
    }
    // Landed at the predicted point after holding at WP2: its x, y.
    let last = positions(&msgs).pop().unwrap();
    let off = ((last.x - WP2[0]).powi(2) + (last.y - WP2[1]).powi(2)).sqrt();
    eprintln!("landed {off:.4} m from the last waypoint, z {:.4}", last.z);
    assert!(off < 0.1, "landed {off} m from the last waypoint: {last:?}");
    assert!(last.z.abs() < 0.05, "on the floor: {last:?}");
    assert!(
        g.full_texts()
            .iter()
            .any(|t| t.contains("Mission complete")),
        "{:?}",
        g.full_texts()
    );
}

/// World (x North, y West, z up) → MISSION_ITEM_INT in the frame
/// docs/mavlink.md prescribes: a position in LOCAL_NED (x, y m × 1e4),
/// NaN x, y (take-off straight up) in GLOBAL_RELATIVE_ALT_INT with
/// latitude = longitude = 0 (altitude above home, home z = 0 here), no
/// position in MAV_FRAME_MISSION.
fn to_wire(it: &Item) -> MISSION_ITEM_INT_DATA {
    let command = mav_cmd(it.command);
    let p = it.params.map(|v| v as f32);
    let mut w = match it.pos_m {
        None => item(NONE, command, p, 0, 0, 0.0),
        Some([x, y, z]) if x.is_nan() && y.is_nan() => item(REL, command, p, 0, 0, z as f32),
        Some([x, y, z]) => item(
            LOCAL,
            command,
            p,
            (x * 1e4).round() as i32,
            (-y * 1e4).round() as i32,
            -z as f32,
        ),
    };
    w.seq = it.seq;
    w
}

/// The inverse of [`to_wire`].
fn from_wire(w: &MISSION_ITEM_INT_DATA) -> Item {
    let pos_m = match w.frame {
        f if f == NONE => None,
        f if f == REL && w.x == 0 && w.y == 0 => Some([f64::NAN, f64::NAN, f64::from(w.z)]),
        f if f == LOCAL => Some([
            f64::from(w.x) * 1e-4,
            -f64::from(w.y) * 1e-4,
            -f64::from(w.z),
        ]),
        f => panic!("item {}: frame {f:?} not sent", w.seq),
    };
    Item {
        seq: w.seq,
        command: w.command as u16,
        params: [w.param1, w.param2, w.param3, w.param4].map(f64::from),
        pos_m,
        autocontinue: w.autocontinue != 0,
    }
}

/// MAV_CMD of a number (COMMAND_ACK's payload starts with it).
fn mav_cmd(n: u16) -> MavCmd {
    COMMAND_ACK_DATA::deser(mavlink::MavlinkVersion::V2, &n.to_le_bytes())
        .map(|a| a.command)
        .unwrap_or_else(|_| panic!("command {n} not in the dialect"))
}

/// The vehicle's defaults (MIS_TAKEOFF_ALT 1 m, MPC_XY_CRUISE 0.5 m/s,
/// home at the origin): what it converts uploads with.
fn vehicle_ctx() -> ItemContext {
    ItemContext::default()
}

/// Numbers equal within f32 precision (relative 1e-6) or the local frames'
/// 0.1 mm; everything else exactly.
fn close(a: &serde_json::Value, b: &serde_json::Value, path: &str) -> Result<(), String> {
    use serde_json::Value as V;
    match (a, b) {
        (V::Number(x), V::Number(y)) => {
            let (x, y) = (x.as_f64().unwrap(), y.as_f64().unwrap());
            let tol = 1e-6 * x.abs().max(1.0) + 5e-5;
            if (x - y).abs() <= tol {
                Ok(())
            } else {
                Err(format!("{path}: {x} vs {y}"))
            }
        }
        (V::Object(x), V::Object(y)) => {
            if x.len() != y.len() {
                return Err(format!("{path}: keys {x:?} vs {y:?}"));
            }
            for (k, v) in x {
                let w = y.get(k).ok_or(format!("{path}.{k} missing"))?;
                close(v, w, &format!("{path}.{k}"))?;
            }
            Ok(())
        }
        (V::Array(x), V::Array(y)) if x.len() == y.len() => x
            .iter()
            .zip(y)
            .enumerate()
            .try_for_each(|(i, (v, w))| close(v, w, &format!("{path}[{i}]"))),
        _ if a == b => Ok(()),
        _ => Err(format!("{path}: {a} vs {b}")),
    }
}

fn every_shipped_mission_round_trips_toml_items_upload_download_toml(f: Flavour) {
    let mut g = f.start("mis-roundtrip", "1");
    for (name, text) in mission::shipped_missions() {
        let file = MissionFile::from_toml_str(text).expect("shipped mission");
        let items = mission::items::from_plan(&file);
        let wire: Vec<_> = items.iter().map(to_wire).collect();
        upload_ok(f, &mut g, &wire);
        let back = f.download(&mut g).expect("download");
        same_items(&wire, &back).unwrap_or_else(|e| panic!("{name}: {e}"));
        let items_back: Vec<Item> = back.iter().map(from_wire).collect();
        let again = mission::items::to_mission_file(&items_back, &vehicle_ctx(), name)
            .unwrap_or_else(|e| panic!("{name}: {e}"));
        let (a, b) = (
            serde_json::to_value(file.plan).unwrap(),
            serde_json::to_value(again.plan).unwrap(),
        );
        close(&a, &b, "plan").unwrap_or_else(|e| panic!("{name}: {e}"));
        // start_m is where the vehicle is (home), which these files assume
        // but one (table6-circle starts at x = 0.4 m: its take-off is still
        // "straight up", from wherever the vehicle stands).
        assert_eq!(again.start_m, [0.0; 3], "{name}");
        eprintln!("{name}: {} items round-trip", wire.len());
    }
}

fn an_appendix_b_vertical_circle_flown_from_mission_items(f: Flavour) {
    let path = common::repo().join("mission/missions/appendix-b-vertical-circle.toml");
    let file = MissionFile::from_path(&path).expect("mission file");
    let items = mission::items::from_plan(&file);
    let shape = items
        .iter()
        .find(|i| (cmd::QB_TRACK_HOLD..=cmd::QB_TRACK_LISSAJOUS).contains(&i.command))
        .expect("a QB_TRACK_* item")
        .seq;
    let legs: Vec<u16> = items
        .iter()
        .filter(|i| [cmd::NAV_TAKEOFF, cmd::NAV_LAND].contains(&i.command) || i.seq == shape)
        .map(|i| i.seq)
        .collect();
    let track = file.plan.track;
    let wire: Vec<_> = items.iter().map(to_wire).collect();

    let mut g = f.start("mis-fly-vcircle", "4");
    for id in [
        LOCAL_POSITION_NED_DATA::ID,
        POSITION_TARGET_LOCAL_NED_DATA::ID,
    ] {
        assert_eq!(g.set_rate(id, 50.0), Some(MavResult::MAV_RESULT_ACCEPTED));
    }
    upload_ok(f, &mut g, &wire);
    let msgs = fly_mission(f, &mut g, secs(60.0));
    check_progress(f, &msgs, &legs);

    // When the track ended: MISSION_ITEM_REACHED(shape) goes out in the tick
    // the track leg ends, before that tick's telemetry, so the positions
    // around it bracket the end to one 20 ms telemetry period.
    let (i_end, _) = reached(&msgs)
        .into_iter()
        .find(|r| r.1 == f.row(shape))
        .expect("shape reached");
    let before = position_before(&msgs, i_end).time_boot_ms;
    let after = positions(&msgs[i_end..])[0].time_boot_ms;
    // The track started `duration_s` earlier; pin it to the millisecond by
    // matching the vehicle's own reference (POSITION_TARGET_LOCAL_NED) to the
    // trajectory (mission::TrajectorySpec::sample) over the track.
    let refs: Vec<_> = msgs
        .iter()
        .filter_map(|m| match m {
            MavMessage::POSITION_TARGET_LOCAL_NED(t) => Some(t.clone()),
            _ => None,
        })
        .collect();
    let ned_at = |t0: f64, t_ms: u32| {
        let p = track.trajectory.sample(f64::from(t_ms) * 1e-3 - t0).pos_m;
        [p.x, -p.y, -p.z]
    };
    let mismatch = |t0: f64| -> f64 {
        let (mut s, mut n) = (0.0, 0);
        for r in &refs {
            let t = f64::from(r.time_boot_ms) * 1e-3;
            if t > t0 + 0.1 && t < t0 + track.duration_s - 0.1 {
                let w = ned_at(t0, r.time_boot_ms);
                s += (f64::from(r.x) - w[0]).powi(2)
                    + (f64::from(r.y) - w[1]).powi(2)
                    + (f64::from(r.z) - w[2]).powi(2);
                n += 1;
            }
        }
        (s / f64::from(n.max(1))).sqrt()
    };
    let lo = f64::from(before) * 1e-3 - track.duration_s - 0.005;
    let hi = f64::from(after) * 1e-3 - track.duration_s + 0.005;
    let t0 = (0..=((hi - lo) / 5e-4) as usize)
        .map(|k| lo + k as f64 * 5e-4)
        .min_by(|a, b| mismatch(*a).total_cmp(&mismatch(*b)))
        .unwrap();
    let ref_rms = mismatch(t0);
    // The reference is the shape the file describes (to f32 on the wire and
    // the 0.5 ms grid: 0.3 m/s × 0.25 ms < 0.1 mm).
    eprintln!("track start {t0:.4} s; reference vs the file's shape: RMS {ref_rms:.6} m");
    assert!(
        ref_rms < 1e-3,
        "the vehicle flew another shape: RMS {ref_rms} m"
    );

    // Tracking error of the vehicle over the whole track.
    let errs: Vec<f64> = positions(&msgs)
        .iter()
        .filter(|p| {
            let t = f64::from(p.time_boot_ms) * 1e-3;
            t >= t0 && t <= t0 + track.duration_s
        })
        .map(|p| {
            let w = ned_at(t0, p.time_boot_ms);
            ((f64::from(p.x) - w[0]).powi(2)
                + (f64::from(p.y) - w[1]).powi(2)
                + (f64::from(p.z) - w[2]).powi(2))
            .sqrt()
        })
        .collect();
    let n = errs.len();
    let rms = (errs.iter().map(|e| e * e).sum::<f64>() / n as f64).sqrt();
    let max = errs.iter().copied().fold(0.0, f64::max);
    eprintln!("tracking: RMS {rms:.4} m, max {max:.4} m over {n} samples");
    // 50 Hz for 31.4 s: about 1570 samples (a few lost to UDP at most).
    assert!(n > 1400, "{n} samples over the track");
    // The bound: ~10 cm RMS (the brief); LARS with full feed-forward does a
    // couple of cm in-process (tests/missions.rs bounds it at 5 cm).
    assert!(rms < 0.1, "tracking RMS {rms} m");

    // Landed (the predicted point: the circle ends at its start, moving up,
    // so the landing point is p_xy + v_xy · 0.5 s near the circle's side).
    let last = positions(&msgs).pop().unwrap();
    assert!(last.z.abs() < 0.05, "on the floor: {last:?}");
}

fn the_current_item_is_the_same_in_mission_current_and_the_download(f: Flavour) {
    // A mission whose first item makes no leg (settings first, as every
    // mission file does): the vehicle starts it at the first item that flies
    // (the NAV_TAKEOFF) and says so in MISSION_CURRENT; a download must mark
    // the same item current (MISSION_ITEM_INT.current), after every upload.
    let path = common::repo().join("mission/missions/appendix-b-vertical-circle.toml");
    let file = MissionFile::from_path(&path).expect("mission file");
    let wire: Vec<_> = mission::items::from_plan(&file)
        .iter()
        .map(to_wire)
        .collect();
    let mut g = f.start("mis-cur-agree", "1");
    for round in 1..=2 {
        upload_ok(f, &mut g, &wire);
        g.pump(secs(0.2));
        let streamed = next(&mut g, secs(2.5), |m| match m {
            MavMessage::MISSION_CURRENT(c) => Some(c.seq),
            _ => None,
        })
        .expect("MISSION_CURRENT");
        let back = f.download(&mut g).expect("download");
        let flagged: Vec<u16> = back
            .iter()
            .filter(|i| i.current != 0)
            .map(|i| f.row(i.seq))
            .collect();
        eprintln!("upload {round}: MISSION_CURRENT {streamed}, download marks {flagged:?}");
        assert_eq!(
            flagged,
            [streamed],
            "upload {round}: the download marks another current item than MISSION_CURRENT. \
             BUG in the router (autopilot/src/shell/gcs/mod.rs): an upload resets the mission \
             protocol's current item to 0 (mission_proto.rs commit) while the commander starts \
             at its first leg item ({streamed}); the router copies the commander's item into \
             the protocol only when it changes (Event::MissionCurrent), so re-uploading a \
             mission whose first leg item equals the current one leaves the download at 0. \
             Fix: on MissionEvent::Uploaded, \
             self.missions.set_current(v.commander.mission_current_item())."
        );
    }
}
