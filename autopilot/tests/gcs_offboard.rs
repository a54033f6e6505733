//! OFFBOARD as a ground station (or a companion computer) sees it, PX4's
//! semantics: SET_POSITION_TARGET_LOCAL_NED streamed at ≥ 2 Hz, each type-mask
//! class followed, BODY_NED rotated by the heading, other frames ignored, and
//! the stream-loss failsafe (COM_OF_LOSS_T = 0.5 s → AUTO.LOITER, then
//! COM_OF_LAND_T = 5 s → AUTO.LAND).
//!
//! The rate rule and the timeouts run on simulation time, so these flights run
//! at --speed 1 and the set-points go out at 20 Hz of wall time (10× the 2 Hz
//! minimum: a late packet or two never looks like a loss). Segments are timed,
//! and set-points computed, on the vehicle's own clock (the time_boot_ms of its
//! telemetry, set to 50 Hz here: `Gcs::stream_sim`), so a simulation running
//! behind real time on a busy machine changes nothing but the wall time.
//!
//! The same flights run in the ArduPilot flavour (`name::px4`,
//! `name::ardupilot`: common/flavour.rs) where GUIDED has a counterpart:
//! ArduCopter's GUIDED flies each position target (with its heading) and
//! holds the last one, with no stream rule and no loss failsafe
//! (ArduCopter/mode_guided.cpp); velocity- and acceleration-only targets and
//! feed-forward are not flown here (docs/mavlink.md "Flavours"). The PX4
//! stream rule (`offboard_is_refused_without_a_stream_and_below_2_hz`) has
//! none and runs in PX4's only.

#![allow(deprecated)] // MAV_FRAME_BODY_NED: superseded, still what PX4 and MAVSDK send

mod common;

use common::flavour::{both_flavours, copter, Flavour};
use common::{type_mask, Gcs, Setpoint, VehicleOpts};
use mavlink::dialects::common::*;
use mavlink::MessageData;
use std::time::Duration;

/// Set-point rate, Hz of wall time (module docs).
const HZ: f64 = 20.0;

/// HEARTBEAT.custom_mode (PX4: main << 16 | sub << 24).
mod mode {
    pub const OFFBOARD: u32 = 6 << 16;
    pub const LOITER: u32 = (4 << 16) | (3 << 24);
    pub const LAND: u32 = (4 << 16) | (6 << 24);
}

both_flavours!(
    position_set_point_then_a_feed_forward_ramp,
    velocity_only_then_acceleration_only,
    yaw_then_yaw_rate,
    body_ned_moves_along_the_heading,
    other_frames_are_ignored_with_one_statustext,
    stream_loss_loiters_then_lands,
);

/// The mode set-points are flown in: PX4 OFFBOARD, ArduCopter GUIDED.
fn offboard(f: Flavour) -> u32 {
    match f {
        Flavour::Px4 => mode::OFFBOARD,
        Flavour::Ardupilot => copter::GUIDED,
    }
}

/// Waits for a new STATUSTEXT containing `needle` (true if one came).
fn wait_text(g: &mut Gcs, needle: &str, timeout: Duration) -> bool {
    g.wait_for(timeout, |m| {
        matches!(m, MavMessage::STATUSTEXT(s) if s.text.to_str().unwrap_or("").contains(needle))
    })
    .is_some()
}

/// The (chunk-joined) STATUSTEXTs received so far containing `needle`.
fn texts_with(g: &Gcs, needle: &str) -> Vec<String> {
    g.full_texts()
        .into_iter()
        .filter(|t| t.contains(needle))
        .collect()
}

fn secs(s: f64) -> Duration {
    Duration::from_secs_f64(s)
}

fn positions(msgs: &[MavMessage]) -> Vec<LOCAL_POSITION_NED_DATA> {
    msgs.iter()
        .filter_map(|m| match m {
            MavMessage::LOCAL_POSITION_NED(p) => Some(p.clone()),
            _ => None,
        })
        .collect()
}

fn attitudes(msgs: &[MavMessage]) -> Vec<ATTITUDE_DATA> {
    msgs.iter()
        .filter_map(|m| match m {
            MavMessage::ATTITUDE(a) => Some(a.clone()),
            _ => None,
        })
        .collect()
}

fn modes(msgs: &[MavMessage]) -> Vec<u32> {
    msgs.iter()
        .filter_map(|m| match m {
            MavMessage::HEARTBEAT(h) => Some(h.custom_mode),
            _ => None,
        })
        .collect()
}

fn ned(p: &LOCAL_POSITION_NED_DATA) -> [f32; 3] {
    [p.x, p.y, p.z]
}

fn dist(a: [f32; 3], b: [f32; 3]) -> f32 {
    (0..3).map(|i| (a[i] - b[i]).powi(2)).sum::<f32>().sqrt()
}

/// Mean position of the samples received in the last `last_s` of `msgs`
/// (by the vehicle's clock).
fn settled(msgs: &[MavMessage], last_s: f64) -> [f32; 3] {
    let p = positions(msgs);
    let t_end = p
        .last()
        .expect("LOCAL_POSITION_NED while streaming")
        .time_boot_ms;
    let tail: Vec<_> = p
        .iter()
        .filter(|q| f64::from(t_end - q.time_boot_ms) <= last_s * 1e3)
        .collect();
    let n = tail.len() as f32;
    let mut m = [0.0; 3];
    for q in &tail {
        for (i, v) in ned(q).iter().enumerate() {
            m[i] += v / n;
        }
    }
    m
}

/// A vehicle hovering in OFFBOARD at its take-off point: take off
/// (MIS_TAKEOFF_ALT, 1 m), stream a position hold there for 1 s, switch to
/// OFFBOARD while the stream goes on. ArduPilot: GUIDED, arm, take off to
/// 1 m, the same hold stream for 1 s (GUIDED all along). Returns the vehicle
/// and the hold point (NED).
fn hovering_in_offboard(f: Flavour, name: &str) -> (Gcs, [f32; 3]) {
    let mut g = f.start(name, "1");
    // Telemetry at 50 Hz of simulation time (the control rate is 500 Hz):
    // 20 ms resolution for the timings and averages below.
    for id in [
        LOCAL_POSITION_NED_DATA::ID,
        POSITION_TARGET_LOCAL_NED_DATA::ID,
        ATTITUDE_DATA::ID,
    ] {
        assert_eq!(g.set_rate(id, 50.0), Some(MavResult::MAV_RESULT_ACCEPTED));
    }
    if f == Flavour::Ardupilot {
        assert!(g.wait_healthy(secs(10.0)), "no position estimate");
        f.take_off(&mut g);
        let p0 = ned(&g.local_position().expect("LOCAL_POSITION_NED"));
        assert!((p0[2] + 1.0).abs() < 0.05, "hover at z {}", p0[2]);
        let hold = Setpoint::position(p0);
        let got = g.stream_sim(secs(1.5), HZ, |_| hold);
        assert_eq!(modes(&got).last(), Some(&copter::GUIDED));
        return (g, p0);
    }
    g.takeoff_and_hover(Duration::from_secs(20));
    let p0 = ned(&g.local_position().expect("LOCAL_POSITION_NED"));
    assert!(
        (p0[2] + 1.0).abs() < 0.05,
        "hover 1 m above the floor (MIS_TAKEOFF_ALT): z {}",
        p0[2]
    );
    let hold = Setpoint::position(p0);
    g.stream_sim(secs(1.0), HZ, |_| hold);
    let main = 6.0; // PX4_CUSTOM_MAIN_MODE_OFFBOARD
    g.send(&MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        param1: 1.0,
        param2: main,
        command: MavCmd::MAV_CMD_DO_SET_MODE,
        target_system: g.system_id,
        target_component: 1,
        ..Default::default()
    }));
    // Heartbeats come at 1 Hz: 1.5 s of streaming sees at least one.
    let got = g.stream_sim(secs(1.5), HZ, |_| hold);
    let ack = got.iter().find_map(|m| match m {
        MavMessage::COMMAND_ACK(a) if a.command == MavCmd::MAV_CMD_DO_SET_MODE => Some(a.result),
        _ => None,
    });
    assert_eq!(
        ack,
        Some(MavResult::MAV_RESULT_ACCEPTED),
        "OFFBOARD with a 20 Hz stream; texts {:?}",
        g.texts()
    );
    assert_eq!(modes(&got).last(), Some(&mode::OFFBOARD));
    (g, p0)
}

/// Every heartbeat in `msgs` says OFFBOARD (GUIDED) (a segment shorter than
/// the 1 s heartbeat period may have none; the next one would show a change).
fn still_offboard(f: Flavour, msgs: &[MavMessage], what: &str) {
    let m = modes(msgs);
    assert!(
        m.iter().all(|&c| c == offboard(f)),
        "{what}: left OFFBOARD / GUIDED (modes {m:#x?})"
    );
}

#[test]
fn offboard_is_refused_without_a_stream_and_below_2_hz() {
    let mut g = Gcs::start("ob-refuse", VehicleOpts::default());
    // MAVSDK's "stay" set-point (zero velocity), as sent before
    // Offboard::start(). (A position set-point on the floor would not do:
    // the geofence refuses points below 0.1 m above home.)
    let hold = Setpoint::velocity([0.0; 3]);
    let denied = "OFFBOARD denied";

    // No stream at all.
    assert_eq!(
        g.set_mode(6, 0),
        Some(MavResult::MAV_RESULT_TEMPORARILY_REJECTED)
    );
    assert!(
        wait_text(&mut g, denied, secs(1.0)),
        "a STATUSTEXT says why; texts {:?}",
        g.texts()
    );

    // 1 Hz: set-points at 0, 1, 2, 3 s, the request 50 ms after the last one,
    // so only the rate (1 s between set-points > 0.5 s) can refuse it, not
    // the age of the last one.
    g.stream(secs(3.05), 1.0, |_| hold);
    assert_eq!(
        g.set_mode(6, 0),
        Some(MavResult::MAV_RESULT_TEMPORARILY_REJECTED),
        "a 1 Hz stream is below PX4's 2 Hz"
    );
    g.pump(secs(0.5));
    assert_eq!(
        texts_with(&g, denied).len(),
        2,
        "one STATUSTEXT per refusal"
    );

    // 10 Hz for 1 s (10 set-points; 5× the minimum rate): accepted, and the
    // heartbeat says OFFBOARD (disarmed: nothing flies).
    g.stream(secs(1.0), 10.0, |_| hold);
    assert_eq!(g.set_mode(6, 0), Some(MavResult::MAV_RESULT_ACCEPTED));
    let got = g.stream(secs(1.5), 10.0, |_| hold);
    assert_eq!(modes(&got).last(), Some(&mode::OFFBOARD));
}

fn position_set_point_then_a_feed_forward_ramp(f: Flavour) {
    let (mut g, p0) = hovering_in_offboard(f, "ob-pos");
    // Position only: a 0.5 m step North, held 6 s (the position loop settles
    // in about 2-3 s; the last second is averaged).
    // The take-off point is home, the origin: p0 = (0, 0, −1) within cm.
    assert!(p0[0].abs() < 0.05 && p0[1].abs() < 0.05, "hover at {p0:?}");
    let target = [0.5, 0.0, -1.0];
    let got = g.stream_sim(secs(6.0), HZ, |_| Setpoint::position(target));
    still_offboard(f, &got, "position step");
    let end = settled(&got, 1.0);
    assert!(
        dist(end, target) < 0.05,
        "position-only set-point {target:?}: vehicle at {end:?}"
    );
    let last = positions(&got).last().unwrap().clone();
    assert!(dist(ned(&last), target) < 0.05, "{last:?}");

    // Position + velocity feed-forward: a ramp back South at 0.2 m/s for
    // 4 s, each set-point carrying the ramp's velocity.
    let v = 0.2f32;
    let ramp_s = 4.0;
    let ramp = move |t: f64| {
        let t = t.min(ramp_s) as f32;
        let mut sp = Setpoint::position([target[0] - v * t, target[1], target[2]]);
        sp.mask = type_mask::POSITION_VELOCITY;
        if f64::from(t) < ramp_s {
            sp.vel = [-v, 0.0, 0.0];
        }
        sp
    };
    let got = g.stream_sim(secs(ramp_s), HZ, ramp);
    still_offboard(f, &got, "ramp");
    if f == Flavour::Ardupilot {
        // GUIDED flies each position (no feed-forward here): after the ramp
        // it stands on the ramp's end.
        let got = g.stream_sim(secs(3.0), HZ, |t| ramp(ramp_s + t));
        let end = settled(&got, 0.5);
        let want = ramp(ramp_s).pos;
        assert!(
            dist(end, want) < 0.05,
            "ramp end {want:?}: vehicle at {end:?}"
        );
        return;
    }
    // The reference as the vehicle flies it (POSITION_TARGET_LOCAL_NED, on
    // its clock): the set-points arrive with tens of ms of jitter against
    // simulation time, so the vehicle is judged against its own reference.
    let refs: Vec<_> = got
        .iter()
        .filter_map(|m| match m {
            MavMessage::POSITION_TARGET_LOCAL_NED(t) => Some(t.clone()),
            _ => None,
        })
        .collect();
    assert!(
        refs.iter().filter(|r| (r.vx + v).abs() < 1e-4).count() > refs.len() / 2,
        "the ramp's velocity is not the reference's feed-forward: {:?}",
        refs.iter().map(|r| r.vx).collect::<Vec<_>>()
    );
    // The first 1.5 s are the step from hovering into the moving ramp (the
    // position loop overshoots the velocity and catches up); after that the
    // vehicle must sit on the moving reference.
    let t_start = refs
        .iter()
        .find(|r| r.x < target[0] - 0.005)
        .expect("the ramp starts")
        .time_boot_ms;
    let mut errs = Vec::new();
    let mut lags = Vec::new();
    let mut speeds = Vec::new();
    for p in positions(&got) {
        let t = p.time_boot_ms;
        if t < t_start + 1500 {
            continue;
        }
        let (Some(a), Some(b)) = (
            refs.iter().rev().find(|r| r.time_boot_ms <= t),
            refs.iter()
                .find(|r| r.time_boot_ms >= t && r.time_boot_ms > t_start),
        ) else {
            continue;
        };
        if b.vx != -v || a.vx != -v {
            continue; // past the end of the ramp
        }
        let w = if b.time_boot_ms > a.time_boot_ms {
            (t - a.time_boot_ms) as f32 / (b.time_boot_ms - a.time_boot_ms) as f32
        } else {
            0.0
        };
        let want = [
            a.x + w * (b.x - a.x),
            a.y + w * (b.y - a.y),
            a.z + w * (b.z - a.z),
        ];
        errs.push(dist(ned(&p), want));
        // Along the ramp (South = −x): positive = behind the reference.
        lags.push(p.x - want[0]);
        speeds.push(p.vx);
    }
    assert!(errs.len() >= 50, "{} samples on the ramp", errs.len());
    let rms = (errs.iter().map(|e| e * e).sum::<f32>() / errs.len() as f32).sqrt();
    let mean_v = speeds.iter().sum::<f32>() / speeds.len() as f32;
    let lag = lags.iter().sum::<f32>() / lags.len() as f32;
    eprintln!(
        "ramp: RMS {rms:.4} m, mean lag {lag:.4} m over {} samples, mean vx {mean_v:.4} m/s",
        errs.len()
    );
    // With the ramp's velocity fed forward the vehicle keeps no lag behind
    // the moving reference: mean along-track error < 1 cm. The 3-D RMS bound
    // (3 cm) covers the reference itself stepping 1 cm per set-point, with
    // tens of ms of arrival jitter on a shared CPU, and the couple of
    // centimetres of height wander the simulated gusts cause.
    assert!(
        lag.abs() < 0.01,
        "vehicle lags the ramp by {lag} m on average"
    );
    assert!(rms < 0.03, "ramp tracking RMS {rms} m");
    assert!(
        (mean_v + v).abs() < 0.02,
        "vehicle speed along the ramp {mean_v} m/s, commanded {}",
        -v
    );
    let got = g.stream_sim(secs(2.0), HZ, |t| ramp(ramp_s + t));
    let end = settled(&got, 0.5);
    let want = ramp(ramp_s).pos;
    assert!(
        dist(end, want) < 0.05,
        "ramp end {want:?}: vehicle at {end:?}"
    );
}

fn velocity_only_then_acceleration_only(f: Flavour) {
    let (mut g, p0) = hovering_in_offboard(f, "ob-vel");
    if f == Flavour::Ardupilot {
        // Velocity-only targets are not flown in GUIDED here: one STATUSTEXT
        // for the stream, and the last position target held (5 cm).
        let got = g.stream_sim(secs(2.0), HZ, |_| Setpoint::velocity([0.2, 0.0, 0.0]));
        still_offboard(f, &got, "velocity");
        let worst = positions(&got)
            .iter()
            .map(|p| dist(ned(p), p0))
            .fold(0.0, f32::max);
        assert!(worst < 0.05, "moved {worst} m on a velocity-only target");
        let said = texts_with(&g, "only position targets");
        assert_eq!(said.len(), 1, "{:?}", g.full_texts());
        return;
    }
    // Velocity only: vx 0.2 m/s for 2 s, vy = vz = 0 (hold the height), then
    // zero velocity (the integrated reference holds where it got to).
    let got = g.stream_sim(secs(2.0), HZ, |_| Setpoint::velocity([0.2, 0.0, 0.0]));
    still_offboard(f, &got, "velocity");
    let moving: Vec<f32> = positions(&got)
        .iter()
        .skip(positions(&got).len() / 2)
        .map(|p| p.vx)
        .collect();
    let mean_vx = moving.iter().sum::<f32>() / moving.len() as f32;
    let got = g.stream_sim(secs(2.5), HZ, |_| Setpoint::velocity([0.0; 3]));
    still_offboard(f, &got, "zero velocity");
    let p1 = settled(&got, 0.5);
    let d = [p1[0] - p0[0], p1[1] - p0[1], p1[2] - p0[2]];
    eprintln!("velocity: moved {d:?}, vx in the second second {mean_vx}");
    // 0.2 m/s × 2 s = 0.4 m; ± 0.1 m covers the segment's ends (known to one
    // 20 ms telemetry period and one 50 ms set-point period: ±1.4 cm) and
    // the vehicle's lag at the start and the stop.
    assert!((d[0] - 0.4).abs() < 0.1, "vx 0.2 m/s for 2 s moved {d:?}");
    assert!(d[1].abs() < 0.05, "no East motion commanded: {d:?}");
    assert!(d[2].abs() < 0.05, "vz 0 holds the height: {d:?}");
    assert!((mean_vx - 0.2).abs() < 0.05, "speed {mean_vx} m/s");

    // Acceleration only, briefly, East: +0.5 m/s² for 0.6 s then −0.5 m/s²
    // for 0.6 s: the reference (its double integral) peaks at 0.3 m/s and
    // comes back to rest 0.18 m East; then a position hold where the
    // reference ended.
    let got_a = g.stream_sim(secs(0.6), HZ, |_| Setpoint::acceleration([0.0, 0.5, 0.0]));
    let got_b = g.stream_sim(secs(0.6), HZ, |_| Setpoint::acceleration([0.0, -0.5, 0.0]));
    still_offboard(f, &got_a, "acceleration");
    still_offboard(f, &got_b, "deceleration");
    let refs = |msgs: &[MavMessage]| -> Vec<POSITION_TARGET_LOCAL_NED_DATA> {
        msgs.iter()
            .filter_map(|m| match m {
                MavMessage::POSITION_TARGET_LOCAL_NED(t) => Some(t.clone()),
                _ => None,
            })
            .collect()
    };
    let (ra, rb) = (refs(&got_a), refs(&got_b));
    let end = rb.last().expect("POSITION_TARGET_LOCAL_NED").clone();
    let got = g.stream_sim(secs(2.5), HZ, |_| Setpoint::position([end.x, end.y, end.z]));
    let p2 = settled(&got, 0.5);
    let d = [p2[0] - p1[0], p2[1] - p1[1], p2[2] - p1[2]];
    let ref_d = end.y - p1[1];
    let peak_vy = positions(&got_a)
        .iter()
        .chain(positions(&got_b).iter())
        .map(|p| p.vy)
        .fold(f32::MIN, f32::max);
    eprintln!(
        "acceleration: reference moved {ref_d:.4} m East, ends at vy {:.4}; vehicle moved {d:?}, peak vy {peak_vy}",
        end.vy
    );
    // The reference accelerated East (+y NED: the world frame's West sign
    // flip is right) and integrated it: 0.18 m ± 0.04 (each segment's end is
    // known to a set-point period, 50 ms at up to 0.3 m/s), back to rest
    // (|vy| < 0.05 m/s: 0.5 m/s² × 50 ms of asymmetry at most, with margin).
    assert!(
        ra.iter()
            .skip(1)
            .all(|r| (r.afy - 0.5).abs() < 1e-4 && r.afx == 0.0),
        "reference acceleration {:?}",
        ra.iter().map(|r| (r.afx, r.afy)).collect::<Vec<_>>()
    );
    assert!(
        (ref_d - 0.18).abs() < 0.04,
        "reference moved {ref_d} m East"
    );
    assert!(end.vy.abs() < 0.05, "reference still moving: vy {}", end.vy);
    // The vehicle went the same way at about the reference's speed and
    // settles on where it ended (within 3 cm), nothing North or down.
    assert!(
        peak_vy > 0.2,
        "peak East speed {peak_vy} m/s (reference 0.3)"
    );
    assert!((d[1] - ref_d).abs() < 0.03, "vehicle moved {d:?}");
    assert!(d[0].abs() < 0.05 && d[2].abs() < 0.05, "only East: {d:?}");
}

/// ATTITUDE.yaw samples (NED, rad) with their time, s.
fn yaws(msgs: &[MavMessage]) -> Vec<(f64, f64)> {
    attitudes(msgs)
        .iter()
        .map(|a| (f64::from(a.time_boot_ms) * 1e-3, f64::from(a.yaw)))
        .collect()
}

/// Least-squares slope of y(t).
fn slope(pts: &[(f64, f64)]) -> f64 {
    let n = pts.len() as f64;
    let mt = pts.iter().map(|p| p.0).sum::<f64>() / n;
    let my = pts.iter().map(|p| p.1).sum::<f64>() / n;
    let num: f64 = pts.iter().map(|p| (p.0 - mt) * (p.1 - my)).sum();
    let den: f64 = pts.iter().map(|p| (p.0 - mt).powi(2)).sum();
    num / den
}

fn yaw_then_yaw_rate(f: Flavour) {
    let (mut g, p0) = hovering_in_offboard(f, "ob-yaw");
    // Yaw 0.5 rad (NED: clockwise from North seen from above) at the hover
    // point; the heading loop settles well within 4 s.
    let got = g.stream_sim(secs(4.0), HZ, |_| Setpoint::position(p0).with_yaw(0.5));
    still_offboard(f, &got, "yaw");
    let y = yaws(&got);
    let t_end = y.last().unwrap().0;
    let tail: Vec<f64> = y
        .iter()
        .filter(|s| s.0 > t_end - 1.0)
        .map(|s| s.1)
        .collect();
    let mean = tail.iter().sum::<f64>() / tail.len() as f64;
    let worst = tail.iter().map(|v| (v - 0.5).abs()).fold(0.0, f64::max);
    eprintln!("yaw: last second mean {mean:.4} rad, worst sample {worst:.4} from 0.5");
    // ± 0.05 rad on the mean of the last second; single samples carry the
    // simulated heading noise and gusts (±0.04 rad seen), so they get 0.1.
    assert!(
        (mean - 0.5).abs() < 0.05,
        "ATTITUDE.yaw {mean} rad, commanded 0.5"
    );
    assert!(worst < 0.1, "ATTITUDE.yaw {tail:?}");
    assert!(
        dist(settled(&got, 1.0), p0) < 0.05,
        "position held while yawing"
    );

    if f == Flavour::Ardupilot {
        return; // GUIDED here takes a heading, not a yaw rate
    }
    // Yaw rate only (yaw ignored): 0.3 rad/s for 3 s, at the hover point.
    let got = g.stream_sim(secs(3.0), HZ, |_| Setpoint::position(p0).with_yaw_rate(0.3));
    still_offboard(f, &got, "yaw rate");
    let y = yaws(&got);
    let (t0, t1) = (y[0].0, y.last().unwrap().0);
    // The middle of the turn (the first and last 0.5 s are the rate's
    // transients).
    let mid: Vec<_> = y
        .iter()
        .copied()
        .filter(|s| s.0 > t0 + 0.5 && s.0 < t1 - 0.5)
        .collect();
    let rate = slope(&mid);
    let got = g.stream_sim(secs(2.0), HZ, |_| Setpoint::position(p0).with_yaw_rate(0.0));
    let after = yaws(&got);
    let turned = after.last().unwrap().1 - 0.5;
    eprintln!("yaw rate: {rate:.4} rad/s over the middle, turned {turned:.4} rad in all");
    // The heading follows the integrated rate: slope within 10 % of 0.3 rad/s;
    // 3 s × 0.3 = 0.9 rad in all (± 0.15 rad: the segment's ends, known to a
    // set-point period, and the start/stop transients).
    assert!(
        (rate - 0.3).abs() < 0.03,
        "heading rate {rate} rad/s, commanded 0.3"
    );
    assert!(
        (turned - 0.9).abs() < 0.15,
        "turned {turned} rad, commanded 0.9"
    );
    // Rate 0 holds the heading reached: over the last 1.5 s it turns at
    // less than a tenth of the rate it had.
    let t_last = after.last().unwrap().0;
    let tail: Vec<_> = after
        .iter()
        .copied()
        .filter(|s| s.0 > t_last - 1.5)
        .collect();
    let drift = slope(&tail);
    assert!(drift.abs() < 0.03, "heading still turning at {drift} rad/s");
    assert!(
        dist(settled(&got, 1.0), p0) < 0.05,
        "position held while turning"
    );
}

fn body_ned_moves_along_the_heading(f: Flavour) {
    let (mut g, p0) = hovering_in_offboard(f, "ob-body");
    let east = std::f32::consts::FRAC_PI_2;
    // Face East (NED yaw +90°). GUIDED turns as a reposition does, at the
    // transfer's limited yaw rate (about 0.3 rad/s): 7 s for the quarter turn.
    let face_s = match f {
        Flavour::Px4 => 4.0,
        Flavour::Ardupilot => 7.0,
    };
    let got = g.stream_sim(secs(face_s), HZ, |_| Setpoint::position(p0).with_yaw(east));
    let y = yaws(&got);
    assert!(
        (y.last().unwrap().1 - f64::from(east)).abs() < 0.05,
        "facing East: {:?}",
        y.last()
    );
    let body = MavFrame::MAV_FRAME_BODY_NED;
    if f == Flavour::Ardupilot {
        // One BODY_NED position target 0.5 m forward: flown (East, facing
        // East) and held without a stream.
        let p1 = settled(&got, 0.5);
        g.send_setpoint(&Setpoint::position([0.5, 0.0, 0.0]).in_frame(body));
        let got = g.pump(secs(5.0));
        still_offboard(f, &got, "BODY_NED position");
        let p2 = settled(&got, 0.5);
        let d = [p2[0] - p1[0], p2[1] - p1[1], p2[2] - p1[2]];
        eprintln!("BODY_NED position (GUIDED): moved {d:?}");
        assert!(
            (d[1] - 0.5).abs() < 0.05,
            "0.5 m forward is 0.5 m East: {d:?}"
        );
        assert!(d[0].abs() < 0.05 && d[2].abs() < 0.05, "{d:?}");
        return;
    }

    // BODY_NED velocity: 0.25 m/s forward for 2 s (= 0.5 m), then zero.
    let got = g.stream_sim(secs(2.0), HZ, |_| {
        Setpoint::velocity([0.25, 0.0, 0.0]).in_frame(body)
    });
    still_offboard(f, &got, "BODY_NED velocity");
    let got = g.stream_sim(secs(2.5), HZ, |_| {
        Setpoint::velocity([0.0; 3]).in_frame(body)
    });
    let p1 = settled(&got, 0.5);
    let d = [p1[0] - p0[0], p1[1] - p0[1], p1[2] - p0[2]];
    eprintln!("BODY_NED velocity: moved {d:?}");
    // Forward is East once facing East: 0.5 m ± 0.1 m (as the LOCAL_NED
    // velocity test), nothing North or down.
    assert!(
        (d[1] - 0.5).abs() < 0.1,
        "forward at yaw 90° is East: {d:?}"
    );
    assert!(d[0].abs() < 0.05 && d[2].abs() < 0.05, "{d:?}");

    // BODY_NED position: one set-point 0.5 m forward (relative to the
    // vehicle), then zero-velocity BODY_NED set-points keep that reference.
    let ahead = Setpoint::position([0.5, 0.0, 0.0]).in_frame(body);
    g.send_setpoint(&ahead);
    // Alone for 0.1 s: sent together with the next one, the vehicle would
    // take only the newer (the last set-point of a tick wins, as in PX4).
    g.pump(secs(0.1));
    let got = g.stream_sim(secs(4.0), HZ, |_| {
        Setpoint::velocity([0.0; 3]).in_frame(body)
    });
    still_offboard(f, &got, "BODY_NED position");
    let p2 = settled(&got, 0.5);
    let d = [p2[0] - p1[0], p2[1] - p1[1], p2[2] - p1[2]];
    eprintln!("BODY_NED position: moved {d:?}");
    // A position target is flown to exactly: within 5 cm (2-3 cm of that is
    // the estimate it was taken relative to).
    assert!(
        (d[1] - 0.5).abs() < 0.05,
        "0.5 m forward is 0.5 m East: {d:?}"
    );
    assert!(d[0].abs() < 0.05 && d[2].abs() < 0.05, "{d:?}");
    let y = yaws(&got);
    assert!(
        (y.last().unwrap().1 - f64::from(east)).abs() < 0.05,
        "heading kept: {:?}",
        y.last()
    );
}

fn other_frames_are_ignored_with_one_statustext(f: Flavour) {
    let (mut g, p0) = hovering_in_offboard(f, "ob-frame");
    // The valid hold stream goes on; in between, set-points 1 m away in
    // MAV_FRAME_LOCAL_OFFSET_NED (PX4 takes it; this vehicle only
    // LOCAL_NED and BODY_NED), MAV_FRAME_LOCAL_ENU and MAV_FRAME_BODY_FRD.
    let away = [p0[0] + 1.0, p0[1] + 1.0, p0[2]];
    let frames = [
        MavFrame::MAV_FRAME_LOCAL_OFFSET_NED,
        MavFrame::MAV_FRAME_LOCAL_ENU,
        MavFrame::MAV_FRAME_BODY_FRD,
    ];
    let mut k = 0usize;
    let got = g.stream_sim(secs(3.0), HZ, |_| {
        k += 1;
        if k.is_multiple_of(2) {
            Setpoint::position(away).in_frame(frames[(k / 2 - 1) % 3])
        } else {
            Setpoint::position(p0)
        }
    });
    still_offboard(f, &got, "mixed frames");
    let worst = positions(&got)
        .iter()
        .map(|p| dist(ned(p), p0))
        .fold(0.0, f32::max);
    let not_supported = |g: &Gcs| -> Vec<String> {
        g.full_texts()
            .into_iter()
            .filter(|t| t.contains("not supported"))
            .collect()
    };
    let texts = not_supported(&g);
    eprintln!("other frames: worst {worst:.4} m from the hold; texts {texts:?}");
    assert!(
        worst < 0.05,
        "the vehicle kept its position: {worst} m away"
    );
    assert_eq!(
        texts.len(),
        1,
        "one STATUSTEXT for a stream of bad set-points: {:?}",
        g.full_texts()
    );
    assert!(texts[0].contains("frame 7"), "{}", texts[0]);

    // Ignored means ignored: bad frames alone are no stream (PX4: the loss
    // failsafe holds the position; GUIDED holds the last target), and no
    // more texts.
    let got = g.stream_sim(secs(2.5), HZ, |_| {
        Setpoint::position(away).in_frame(MavFrame::MAV_FRAME_LOCAL_OFFSET_NED)
    });
    match f {
        Flavour::Px4 => assert!(
            modes(&got).contains(&mode::LOITER),
            "bad-frame set-points kept OFFBOARD alive: modes {:#x?}",
            modes(&got)
        ),
        Flavour::Ardupilot => still_offboard(f, &got, "bad frames alone"),
    }
    let worst = positions(&got)
        .iter()
        .map(|p| dist(ned(p), p0))
        .fold(0.0, f32::max);
    assert!(worst < 0.05, "held {worst} m from the hold point");
    assert_eq!(not_supported(&g).len(), 1, "{:?}", g.full_texts());
}

/// The vehicle's clock (ATTITUDE.time_boot_ms) of the latest ATTITUDE
/// before the first STATUSTEXT containing `needle` in `msgs`, and of the
/// first one after it, s.
fn text_time(msgs: &[MavMessage], needle: &str) -> Option<(f64, f64)> {
    let i = msgs.iter().position(|m| {
        matches!(m, MavMessage::STATUSTEXT(s) if s.text.to_str().unwrap_or("").contains(needle))
    })?;
    let t = |m: &MavMessage| match m {
        MavMessage::ATTITUDE(a) => Some(f64::from(a.time_boot_ms) * 1e-3),
        _ => None,
    };
    let before = msgs[..i].iter().rev().find_map(t)?;
    let after = msgs[i..].iter().find_map(t)?;
    Some((before, after))
}

fn stream_loss_loiters_then_lands(f: Flavour) {
    let (mut g, p0) = hovering_in_offboard(f, "ob-loss");
    let hold = Setpoint::position(p0);
    g.stream_sim(secs(1.0), HZ, |_| hold);
    if f == Flavour::Ardupilot {
        // GUIDED has no stream: silence past PX4's COM_OF_LOSS_T +
        // COM_OF_LAND_T (5.5 s) changes nothing: still GUIDED, armed, held
        // within 5 cm, no loss text.
        let got = g.pump(secs(7.0));
        still_offboard(f, &got, "silence");
        assert!(modes(&got).len() >= 5, "{:?}", modes(&got));
        assert_eq!(g.armed(), Some(true));
        let worst = positions(&got)
            .iter()
            .map(|p| dist(ned(p), p0))
            .fold(0.0, f32::max);
        assert!(worst < 0.05, "drifted {worst} m in GUIDED without a stream");
        assert!(texts_with(&g, "lost").is_empty(), "{:?}", g.full_texts());
        return;
    }
    // The last set-point goes out right after an ATTITUDE arrives, so that
    // ATTITUDE's time_boot_ms is when the stream stopped (to the link's
    // sub-millisecond latency).
    let MavMessage::ATTITUDE(a) = g
        .wait_for(secs(1.0), |m| matches!(m, MavMessage::ATTITUDE(_)))
        .expect("ATTITUDE")
    else {
        unreachable!()
    };
    g.send_setpoint(&hold);
    let t_stop = f64::from(a.time_boot_ms) * 1e-3;
    let from = g.rx.len();
    // Silence. Landing from 1 m takes ~11 s (0.1 m steps every 1 s).
    let landed = g.wait_for(secs(60.0), |m| {
        matches!(m, MavMessage::HEARTBEAT(h)
            if !h.base_mode.contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED))
    });
    let msgs = g.rx[from..].to_vec();
    assert!(landed.is_some(), "never disarmed; texts {:?}", g.texts());

    let (lost_before, lost_after) =
        text_time(&msgs, "Offboard set-points lost").expect("loss STATUSTEXT");
    eprintln!(
        "loss after {:.3}..{:.3} s of silence",
        lost_before - t_stop,
        lost_after - t_stop
    );
    // COM_OF_LOSS_T = 0.5 s: not before 0.5 s of silence, and within 0.5 s
    // plus 0.1 s (one 20 ms telemetry period, a control tick, the link).
    assert!(lost_after - t_stop >= 0.5, "loss declared early");
    assert!(lost_before - t_stop <= 0.6, "loss declared late");
    let (land_before, land_after) =
        text_time(&msgs, "still lost: landing").expect("landing STATUSTEXT");
    eprintln!(
        "landing {:.3}..{:.3} s after the loss",
        land_before - lost_after,
        land_after - lost_before
    );
    // COM_OF_LAND_T = 5 s after the loss (same margins).
    assert!(land_after - lost_before >= 5.0, "landing started early");
    assert!(land_before - lost_after <= 5.1, "landing started late");

    // The modes in between: AUTO.LOITER (held), then AUTO.LAND.
    let i_land = msgs
        .iter()
        .position(|m| {
            matches!(m, MavMessage::STATUSTEXT(s)
                if s.text.to_str().unwrap_or("").contains("still lost"))
        })
        .unwrap();
    let m = modes(&msgs[..i_land]);
    assert!(
        m.iter().skip(1).all(|&c| c == mode::LOITER) && m.len() >= 4,
        "AUTO.LOITER for the 5 s hold: {m:#x?}"
    );
    assert!(
        modes(&msgs[i_land..]).contains(&mode::LAND),
        "AUTO.LAND after COM_OF_LAND_T"
    );
    // It held: every LOCAL_POSITION_NED of the hold within 5 cm.
    let hold_worst = positions(&msgs[..i_land])
        .iter()
        .map(|p| dist(ned(p), p0))
        .fold(0.0, f32::max);
    assert!(hold_worst < 0.05, "loiter drifted {hold_worst} m");
    // And it landed where it held.
    let last = ned(positions(&msgs).last().unwrap());
    eprintln!("hold worst {hold_worst:.4} m; landed at {last:?}");
    assert!(
        last[2].abs() < 0.05 && dist([last[0], last[1], 0.0], [p0[0], p0[1], 0.0]) < 0.1,
        "landed at {last:?}, held at {p0:?}"
    );
}
