//! Telemetry as a ground station receives it from the `autopilot sitl`
//! vehicle: default stream rates on simulation time, message-interval
//! commands, REQUEST_MESSAGE, values on the floor and in flight, several
//! ground stations (UDP and TCP), and the `.tlog`. Each test runs in both
//! flavours (`name::px4`, `name::ardupilot`: common/flavour.rs).

mod common;

use common::flavour::{both_flavours, Flavour, Mode};
use common::Gcs;
use mavlink::dialects::common::*;
use mavlink::{MavHeader, Message, MessageData};
use std::collections::BTreeMap;
use std::io::{Read, Write};
use std::net::{TcpStream, UdpSocket};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

const ACCEPTED: Option<MavResult> = Some(MavResult::MAV_RESULT_ACCEPTED);
const DENIED: Option<MavResult> = Some(MavResult::MAV_RESULT_DENIED);

fn secs(s: u64) -> Duration {
    Duration::from_secs(s)
}

both_flavours!(
    default_rates_on_sim_time,
    time_fields_follow_the_simulation_at_speed_4,
    message_interval_and_request_message,
    message_interval_of_heartbeat_and_of_unavailable_messages,
    on_the_floor,
    in_flight,
    several_ground_stations_and_the_tlog,
);

/// The simulation time a message carries, µs (None: it has no time field).
fn stamp_us(m: &MavMessage) -> Option<u64> {
    let ms = |t: u32| Some(u64::from(t) * 1000);
    match m {
        MavMessage::ATTITUDE(a) => ms(a.time_boot_ms),
        MavMessage::ATTITUDE_QUATERNION(a) => ms(a.time_boot_ms),
        MavMessage::LOCAL_POSITION_NED(p) => ms(p.time_boot_ms),
        MavMessage::GLOBAL_POSITION_INT(p) => ms(p.time_boot_ms),
        MavMessage::POSITION_TARGET_LOCAL_NED(p) => ms(p.time_boot_ms),
        MavMessage::SYSTEM_TIME(s) => ms(s.time_boot_ms),
        MavMessage::HOME_POSITION(h) => Some(h.time_usec),
        MavMessage::SERVO_OUTPUT_RAW(s) => Some(u64::from(s.time_usec)),
        MavMessage::ACTUATOR_OUTPUT_STATUS(a) => Some(a.time_usec),
        _ => None,
    }
}

/// Rate of each message type in `msgs` (arrival order), Hz of simulation
/// time: (n − 1) over the span from the first to the last of its kind. A
/// message without a time field is placed at the latest time seen before
/// it (ATTITUDE's 50 ms make that a few per cent at most over seconds).
fn rates(msgs: &[MavMessage]) -> BTreeMap<&'static str, (usize, f64)> {
    let mut now_us = 0u64;
    let mut seen: BTreeMap<&'static str, Vec<u64>> = BTreeMap::new();
    for m in msgs {
        let t = match stamp_us(m) {
            Some(t) => {
                now_us = now_us.max(t);
                t
            }
            None => now_us,
        };
        if now_us > 0 {
            seen.entry(m.message_name()).or_default().push(t);
        }
    }
    seen.into_iter()
        .map(|(k, ts)| {
            let span_s = (ts[ts.len() - 1] as f64 - ts[0] as f64) * 1e-6;
            let hz = if ts.len() > 1 && span_s > 0.0 {
                (ts.len() - 1) as f64 / span_s
            } else {
                0.0
            };
            (k, (ts.len(), hz))
        })
        .collect()
}

fn count(msgs: &[MavMessage], f: impl Fn(&MavMessage) -> bool) -> usize {
    msgs.iter().filter(|m| f(m)).count()
}

fn interval(g: &mut Gcs, id: u32, us: f32) -> Option<MavResult> {
    g.command(
        MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
        [id as f32, us, 0.0, 0.0, 0.0, 0.0, 0.0],
    )
}

/// GET_MESSAGE_INTERVAL: the ACK and the MESSAGE_INTERVAL that follows it.
// Superseded by REQUEST_MESSAGE(MESSAGE_INTERVAL), but still sent and answered.
#[allow(deprecated)]
fn get_interval(g: &mut Gcs, id: u32) -> (Option<MavResult>, Option<i32>) {
    let r = g.command(
        MavCmd::MAV_CMD_GET_MESSAGE_INTERVAL,
        [id as f32, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    );
    let v = g.next(secs(2), |m| match m {
        MavMessage::MESSAGE_INTERVAL(i) if u32::from(i.message_id) == id => Some(i.interval_us),
        _ => None,
    });
    (r, v)
}

/// The default streams of a ground-station link, at their PX4-like rates on
/// simulation time (telemetry.rs DEFAULT_STREAMS), at --speed 1.
fn default_rates_on_sim_time(f: Flavour) {
    let mut g = f.vehicle("tel-rates", "1");
    let wall0 = Instant::now();
    // 4.5 s of simulation time (the vehicle's clock, from ATTITUDE): at least
    // two of the 0.5 Hz messages, so each has an interval. Pumped by sim time,
    // not wall time: on a loaded host the simulation may run a little slow,
    // and 4.5 s of wall time could then hold only one of them.
    let span_ms = |got: &[MavMessage]| {
        let mut tb = got.iter().filter_map(|m| match m {
            MavMessage::ATTITUDE(a) => Some(a.time_boot_ms),
            _ => None,
        });
        let first = tb.next();
        first.map_or(0, |f| tb.next_back().unwrap_or(f) - f)
    };
    let mut got = Vec::new();
    while span_ms(&got) < 4500 && wall0.elapsed() < Duration::from_secs(15) {
        got.extend(g.pump(Duration::from_millis(100)));
    }
    let wall_s = wall0.elapsed().as_secs_f64();
    let r = rates(&got);
    let want: [(&str, f64); 16] = [
        ("ATTITUDE", 20.0),
        ("ATTITUDE_QUATERNION", 10.0),
        ("LOCAL_POSITION_NED", 10.0),
        ("GLOBAL_POSITION_INT", 5.0),
        ("POSITION_TARGET_LOCAL_NED", 5.0),
        ("VFR_HUD", 4.0),
        ("SERVO_OUTPUT_RAW", 2.0),
        ("ACTUATOR_OUTPUT_STATUS", 2.0),
        ("HEARTBEAT", 1.0),
        ("SYS_STATUS", 1.0),
        ("EXTENDED_SYS_STATE", 1.0),
        ("BATTERY_STATUS", 1.0),
        ("MISSION_CURRENT", 1.0),
        ("CURRENT_MODE", 1.0),
        ("HOME_POSITION", 0.5),
        ("SYSTEM_TIME", 0.5),
    ];
    for (name, hz) in want {
        let (n, got_hz) = r.get(name).copied().unwrap_or((0, 0.0));
        assert!(n >= 2, "{name}: {n} received in 4.5 s of simulation time");
        assert!(
            (got_hz - hz).abs() <= 0.3 * hz,
            "{name}: {got_hz:.2} Hz ({n} messages), default {hz} Hz"
        );
    }
    // Nothing else streams (STATUSTEXT may come with events).
    let extra: Vec<_> = r
        .keys()
        .filter(|k| **k != "STATUSTEXT" && !want.iter().any(|(w, _)| w == *k))
        .collect();
    assert!(extra.is_empty(), "unexpected streams {extra:?}");
    // The time fields are simulation time, which at --speed 1 runs with the
    // wall clock: ATTITUDE's span over the wall time it took.
    let tb: Vec<u32> = got
        .iter()
        .filter_map(|m| match m {
            MavMessage::ATTITUDE(a) => Some(a.time_boot_ms),
            _ => None,
        })
        .collect();
    let sim_s = f64::from(tb[tb.len() - 1] - tb[0]) * 1e-3;
    let ratio = sim_s / wall_s;
    assert!(
        (ratio - 1.0).abs() < 0.3,
        "sim {sim_s:.2} s in {wall_s:.2} s wall at --speed 1"
    );
    // SYSTEM_TIME carries no wall clock (simulation time only).
    for m in &got {
        if let MavMessage::SYSTEM_TIME(s) = m {
            assert_eq!(s.time_unix_usec, 0, "wall clock leaked into SYSTEM_TIME");
        }
    }
}

/// At --speed 4 the time fields advance four times as fast as the wall clock.
fn time_fields_follow_the_simulation_at_speed_4(f: Flavour) {
    let mut g = f.vehicle("tel-speed4", "4");
    let first = |g: &mut Gcs| {
        g.next(secs(2), |m| match m {
            MavMessage::ATTITUDE(a) => Some((Instant::now(), a.time_boot_ms)),
            _ => None,
        })
        .expect("ATTITUDE")
    };
    let (w0, t0) = first(&mut g);
    g.pump(secs(2));
    let (w1, t1) = first(&mut g);
    let ratio = f64::from(t1 - t0) * 1e-3 / (w1 - w0).as_secs_f64();
    assert!(
        (ratio - 4.0).abs() < 0.3 * 4.0,
        "time_boot_ms advanced {ratio:.2}× the wall clock at --speed 4"
    );
}

/// SET_MESSAGE_INTERVAL / GET_MESSAGE_INTERVAL / REQUEST_MESSAGE.
fn message_interval_and_request_message(f: Flavour) {
    let mut g = f.vehicle("tel-interval", "2");
    let att = ATTITUDE_DATA::ID;
    // 200 000 µs: 5 Hz (simulation time).
    assert_eq!(interval(&mut g, att, 200_000.0), ACCEPTED, "ATTITUDE 5 Hz");
    let got = g.pump(Duration::from_millis(1500)); // 3 s of sim at speed 2
    let (n, hz) = rates(&got)["ATTITUDE"];
    assert!(
        (hz - 5.0).abs() <= 1.5,
        "ATTITUDE at {hz:.2} Hz ({n}) after 200 ms interval"
    );
    assert_eq!(get_interval(&mut g, att), (ACCEPTED, Some(200_000)));
    // −1: off. Anything after the ACK is a violation (the ACK leaves first).
    assert_eq!(interval(&mut g, att, -1.0), ACCEPTED, "ATTITUDE off");
    let got = g.pump(secs(1));
    assert_eq!(
        count(&got, |m| matches!(m, MavMessage::ATTITUDE(_))),
        0,
        "ATTITUDE still streaming after interval -1"
    );
    assert!(
        count(&got, |m| matches!(m, MavMessage::LOCAL_POSITION_NED(_))) > 5,
        "the other streams stopped too"
    );
    assert_eq!(
        get_interval(&mut g, att),
        (ACCEPTED, Some(-1)),
        "disabled is -1"
    );
    // 0: back to the default 20 Hz.
    assert_eq!(interval(&mut g, att, 0.0), ACCEPTED, "ATTITUDE default");
    let got = g.pump(secs(1));
    let (n, hz) = rates(&got)["ATTITUDE"];
    assert!(
        (hz - 20.0).abs() <= 6.0,
        "ATTITUDE at {hz:.2} Hz ({n}) after interval 0"
    );
    assert_eq!(get_interval(&mut g, att), (ACCEPTED, Some(50_000)));
    // A message id that does not exist, and one this vehicle cannot send.
    assert_eq!(interval(&mut g, 12_345, 100_000.0), DENIED, "unknown id");
    assert_eq!(
        interval(&mut g, HIL_SENSOR_DATA::ID, 100_000.0),
        DENIED,
        "HIL_SENSOR"
    );
    for id in [12_345, HIL_SENSOR_DATA::ID] {
        let t = format!("Message {id} cannot be streamed");
        assert!(g.text_or_wait(&t, secs(2)).is_some(), "{:?}", g.texts());
    }

    // REQUEST_MESSAGE HOME_POSITION with its stream off: the ACK, then
    // exactly one HOME_POSITION.
    assert_eq!(interval(&mut g, HOME_POSITION_DATA::ID, -1.0), ACCEPTED);
    g.pump(Duration::from_millis(300));
    let r = g.command(
        MavCmd::MAV_CMD_REQUEST_MESSAGE,
        [HOME_POSITION_DATA::ID as f32, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    );
    assert_eq!(r, ACCEPTED, "REQUEST_MESSAGE HOME_POSITION");
    // The answer leaves in the ACK's tick; 1.5 s (3 s of sim) for any extra.
    let got = g.pump(Duration::from_millis(1500));
    assert_eq!(
        count(&got, |m| matches!(m, MavMessage::HOME_POSITION(_))),
        1,
        "HOME_POSITION answers"
    );
    // A message this vehicle cannot send: UNSUPPORTED.
    assert_eq!(
        g.command(
            MavCmd::MAV_CMD_REQUEST_MESSAGE,
            [HIL_SENSOR_DATA::ID as f32, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
        ),
        Some(MavResult::MAV_RESULT_UNSUPPORTED)
    );
}

/// GET_MESSAGE_INTERVAL of the heartbeat (sent at 1 Hz, not a scheduled
/// stream) and of a message the vehicle cannot send at all. The spec's
/// MESSAGE_INTERVAL.interval_us: -1 disabled, 0 not available, > 0 the
/// interval.
fn message_interval_of_heartbeat_and_of_unavailable_messages(f: Flavour) {
    let mut g = f.vehicle("tel-getint", "1");
    assert_eq!(
        get_interval(&mut g, HEARTBEAT_DATA::ID),
        (ACCEPTED, Some(1_000_000)),
        "HEARTBEAT goes out at 1 Hz"
    );
    assert_eq!(
        get_interval(&mut g, HIL_SENSOR_DATA::ID),
        (ACCEPTED, Some(0)),
        "a message this vehicle never sends must be reported as 0 (not available), \
         not -1 (disabled): MAVLink MESSAGE_INTERVAL.interval_us"
    );
}

/// What a ground station sees of a healthy vehicle on the floor.
fn on_the_floor(f: Flavour) {
    let mut g = f.vehicle("tel-floor", "1");
    use MavSysStatusSensor as S;
    let s = g
        .next(secs(3), |m| match m {
            MavMessage::SYS_STATUS(s) => Some(s.clone()),
            _ => None,
        })
        .expect("SYS_STATUS");
    for bit in [
        S::MAV_SYS_STATUS_SENSOR_VISION_POSITION,
        S::MAV_SYS_STATUS_PREARM_CHECK,
        S::MAV_SYS_STATUS_SENSOR_GPS,
        S::MAV_SYS_STATUS_AHRS,
        S::MAV_SYS_STATUS_SENSOR_3D_GYRO,
        S::MAV_SYS_STATUS_SENSOR_BATTERY,
    ] {
        assert!(
            s.onboard_control_sensors_present.contains(bit),
            "{bit:?} present"
        );
        assert!(
            s.onboard_control_sensors_enabled.contains(bit),
            "{bit:?} enabled"
        );
        assert!(
            s.onboard_control_sensors_health.contains(bit),
            "{bit:?} healthy"
        );
    }
    assert!(
        !s.onboard_control_sensors_present
            .contains(S::MAV_SYS_STATUS_SENSOR_3D_MAG),
        "no magnetometer is claimed"
    );
    assert_eq!(s.battery_remaining, 100);
    // The vehicle starts at the origin of the configuration's geodetic frame
    // (qball/src/geo.rs): 32.9858 N, 96.75 W, 200 m. The estimate on the floor
    // is within millimetres; 1e-6 deg is 11 cm of latitude (9 cm of
    // longitude), 0.1 m of altitude.
    let p = g
        .next(secs(2), |m| match m {
            MavMessage::GLOBAL_POSITION_INT(p) => Some(p.clone()),
            _ => None,
        })
        .expect("GLOBAL_POSITION_INT");
    assert!(
        (f64::from(p.lat) * 1e-7 - 32.9858).abs() < 1e-6,
        "lat {}",
        p.lat
    );
    assert!(
        (f64::from(p.lon) * 1e-7 + 96.75).abs() < 1e-6,
        "lon {}",
        p.lon
    );
    assert!((p.alt - 200_000).abs() <= 100, "alt {} mm", p.alt);
    assert!(
        p.relative_alt.abs() <= 100,
        "relative_alt {} mm",
        p.relative_alt
    );
    let h = g.home_position().expect("HOME_POSITION");
    assert!((f64::from(h.latitude) * 1e-7 - 32.9858).abs() < 1e-6);
    assert!((f64::from(h.longitude) * 1e-7 + 96.75).abs() < 1e-6);
    assert!(
        (h.altitude - 200_000).abs() <= 100,
        "home alt {} mm",
        h.altitude
    );
    // Battery: 3S, each cell between empty (3.5 V) and full (4.2 V).
    let b = g
        .next(secs(3), |m| match m {
            MavMessage::BATTERY_STATUS(b) => Some(b.clone()),
            _ => None,
        })
        .expect("BATTERY_STATUS");
    for v in &b.voltages[..3] {
        assert!((3500..=4200).contains(v), "cell {v} mV");
    }
    assert!(
        b.voltages[3..].iter().all(|&v| v == u16::MAX),
        "{:?}",
        b.voltages
    );
    assert_eq!(b.battery_remaining, 100);
    // Disarmed: motors off, on the ground.
    let s = g
        .next(secs(2), |m| match m {
            MavMessage::SERVO_OUTPUT_RAW(s) => Some(s.clone()),
            _ => None,
        })
        .expect("SERVO_OUTPUT_RAW");
    assert_eq!(
        [s.servo1_raw, s.servo2_raw, s.servo3_raw, s.servo4_raw],
        [0; 4]
    );
    assert!(g.wait_landed_state(MavLandedState::MAV_LANDED_STATE_ON_GROUND, secs(3)));
    let hb = g.heartbeat().expect("heartbeat");
    assert_eq!(hb.system_status, MavState::MAV_STATE_STANDBY);
    assert_eq!(hb.mavtype, MavType::MAV_TYPE_QUADROTOR);
    let autopilot = match f {
        Flavour::Px4 => MavAutopilot::MAV_AUTOPILOT_PX4,
        Flavour::Ardupilot => MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
    };
    assert_eq!(hb.autopilot, autopilot);
    assert_eq!(hb.custom_mode, f.mode(Mode::Idle), "the start mode");
}

/// A flight: landed states in order, PWM in range, the target at the
/// take-off height, the battery draining.
fn in_flight(f: Flavour) {
    let mut g = f.vehicle("tel-flight", "4");
    let battery = |g: &mut Gcs| {
        g.next(secs(3), |m| match m {
            MavMessage::BATTERY_STATUS(b) => Some(b.clone()),
            _ => None,
        })
        .expect("BATTERY_STATUS")
    };
    let ground = battery(&mut g);
    f.guided(&mut g);
    assert_eq!(g.arm(), ACCEPTED);
    assert_eq!(f.takeoff(&mut g, None), ACCEPTED);
    assert!(
        g.wait_mode(f.mode(Mode::Hover), Some(true), secs(30)),
        "no hover"
    );
    assert!(g.wait_settled_z(-1.0, 0.05, 1000, secs(20)).is_some());
    // The set-point is the take-off height (1 m: MIS_TAKEOFF_ALT, or
    // ArduCopter's param 7), exactly.
    let t = g
        .next(secs(2), |m| match m {
            MavMessage::POSITION_TARGET_LOCAL_NED(t) => Some(t.clone()),
            _ => None,
        })
        .expect("POSITION_TARGET_LOCAL_NED");
    assert!((t.z + 1.0).abs() < 1e-4, "target z {}", t.z);
    assert!(t.vx.abs() < 1e-4 && t.vy.abs() < 1e-4 && t.vz.abs() < 1e-4);
    assert_eq!(t.coordinate_frame, MavFrame::MAV_FRAME_LOCAL_NED);
    // PWM: 1000-2000 µs proportional to each rotor's force, f_max = 6 N
    // (qball Airframe). Single rotors swing widely in the hover (the CoM
    // offset of the simulated airframe, sitl actual_model.rs, needs a steady
    // moment, and the attitude loop works against gyro noise), but their sum
    // is the thrust, which holds the weight: 1.45 kg × 9.81 = 14.2 N; ±20 %
    // covers the rotors that clip at 0 or f_max in a sample.
    let got = g.pump(secs(1));
    let pwm: Vec<[u16; 4]> = got
        .iter()
        .filter_map(|m| match m {
            MavMessage::SERVO_OUTPUT_RAW(s) => {
                Some([s.servo1_raw, s.servo2_raw, s.servo3_raw, s.servo4_raw])
            }
            _ => None,
        })
        .collect();
    assert!(
        pwm.len() >= 4,
        "{} SERVO_OUTPUT_RAW in 4 s of sim",
        pwm.len()
    );
    for p in &pwm {
        assert!(
            p.iter().all(|v| (1000..=2000).contains(v)),
            "PWM {p:?} armed in flight"
        );
        let thrust_n: f64 = p.iter().map(|&v| f64::from(v - 1000) / 1000.0 * 6.0).sum();
        assert!(
            (thrust_n - 14.2).abs() < 0.2 * 14.2,
            "PWM {p:?} is {thrust_n:.1} N of thrust in the hover"
        );
    }
    // The battery: far more current than on the floor, charge being used.
    let air = battery(&mut g);
    assert!(
        air.current_battery > 500 && air.current_battery > 10 * ground.current_battery.max(1),
        "current {} cA in the air, {} cA on the floor",
        air.current_battery,
        ground.current_battery
    );
    assert!(air.current_consumed > ground.current_consumed);
    for v in &air.voltages[..3] {
        assert!((3500..=4200).contains(v), "cell {v} mV in flight");
    }
    assert!(
        air.voltages[0] < ground.voltages[0],
        "no load drop in flight"
    );
    // Land.
    assert_eq!(
        g.command(
            MavCmd::MAV_CMD_NAV_LAND,
            [0.0, 0.0, 0.0, f32::NAN, f32::NAN, f32::NAN, f32::NAN]
        ),
        ACCEPTED
    );
    assert!(
        g.wait_mode(f.mode(Mode::Idle), Some(false), secs(60)),
        "never landed; texts {:?}",
        g.texts()
    );
    let after = battery(&mut g);
    // ~15 s of flight at ~15 A is about 1.3 % of 5 Ah: the percentage drops.
    assert!(
        after.battery_remaining < ground.battery_remaining,
        "remaining {} % after the flight, {} % before",
        after.battery_remaining,
        ground.battery_remaining
    );
    let s = g
        .next(secs(2), |m| match m {
            MavMessage::SERVO_OUTPUT_RAW(s) => Some(s.clone()),
            _ => None,
        })
        .expect("SERVO_OUTPUT_RAW");
    assert_eq!(
        [s.servo1_raw, s.servo2_raw, s.servo3_raw, s.servo4_raw],
        [0; 4]
    );
    // EXTENDED_SYS_STATE went ON_GROUND → TAKEOFF → IN_AIR → LANDING → ON_GROUND.
    use MavLandedState as L;
    let mut states: Vec<L> = Vec::new();
    for m in &g.rx {
        if let MavMessage::EXTENDED_SYS_STATE(e) = m {
            if states.last() != Some(&e.landed_state) {
                states.push(e.landed_state);
            }
        }
    }
    assert_eq!(
        states,
        vec![
            L::MAV_LANDED_STATE_ON_GROUND,
            L::MAV_LANDED_STATE_TAKEOFF,
            L::MAV_LANDED_STATE_IN_AIR,
            L::MAV_LANDED_STATE_LANDING,
            L::MAV_LANDED_STATE_ON_GROUND
        ]
    );
}

/// Messages from the vehicle (system `sys`) on a socket, for `dt`.
fn recv_udp(sock: &UdpSocket, sys: u8, dt: Duration) -> Vec<(MavHeader, MavMessage)> {
    let end = Instant::now() + dt;
    let mut out = Vec::new();
    let mut buf = [0u8; 2048];
    while Instant::now() < end {
        if let Ok((n, _)) = sock.recv_from(&mut buf) {
            let mut r = mavlink::MavlinkReader::new(&buf[..n]);
            while let Ok((h, m)) = r.read_any_message::<MavMessage>() {
                if h.system_id == u32::from(sys) {
                    out.push((h, m));
                }
            }
        }
    }
    out
}

fn frame(sys: u8, seq: u8, msg: &MavMessage) -> Vec<u8> {
    let h = MavHeader {
        system_id: sys.into(),
        component_id: 190,
        sequence: seq,
    };
    let mut b = Vec::new();
    mavlink::write_v2_msg(&mut b, h, msg).expect("encode");
    b
}

fn gcs_heartbeat() -> MavMessage {
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: MavType::MAV_TYPE_GCS,
        autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
        base_mode: MavModeFlag::empty(),
        system_status: MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    })
}

fn request_version(target: u8) -> MavMessage {
    MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        param1: AUTOPILOT_VERSION_DATA::ID as f32,
        command: MavCmd::MAV_CMD_REQUEST_MESSAGE,
        target_system: target,
        target_component: 1,
        ..Default::default()
    })
}

/// One `.tlog` record: (UNIX µs, frame bytes).
fn tlog_records(bytes: &[u8]) -> Result<Vec<(u64, &[u8])>, String> {
    let mut out = Vec::new();
    let mut i = 0;
    while i < bytes.len() {
        let ts = bytes
            .get(i..i + 8)
            .ok_or_else(|| format!("truncated stamp at {i}"))?;
        let t = u64::from_be_bytes(ts.try_into().expect("8 bytes"));
        let f = i + 8;
        let len = match bytes.get(f) {
            Some(0xfd) => {
                let n = usize::from(*bytes.get(f + 1).ok_or("truncated")?);
                let signed = bytes.get(f + 2).ok_or("truncated")? & 1 != 0;
                10 + n + 2 + if signed { 13 } else { 0 }
            }
            Some(0xfe) => 6 + usize::from(*bytes.get(f + 1).ok_or("truncated")?) + 2,
            other => return Err(format!("no frame magic at {f}: {other:?}")),
        };
        let fr = bytes
            .get(f..f + len)
            .ok_or_else(|| format!("truncated frame at {f}"))?;
        out.push((t, fr));
        i = f + len;
    }
    Ok(out)
}

/// A second UDP ground station and a TCP one are served alongside the first;
/// each gets its own answers, rates are per link, and the `.tlog` records
/// all of it.
fn several_ground_stations_and_the_tlog(f: Flavour) {
    let unix0 = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .expect("clock")
        .as_micros() as u64;
    let mut g = f.vehicle("tel-multi", "1");
    let sys = g.system_id;
    let vehicle_addr = g.vehicle.expect("vehicle address");

    // A second ground station (system 254) makes itself known by a heartbeat.
    let other = UdpSocket::bind("127.0.0.1:0").expect("udp");
    other
        .set_read_timeout(Some(Duration::from_millis(20)))
        .expect("timeout");
    other
        .send_to(&frame(254, 0, &gcs_heartbeat()), vehicle_addr)
        .expect("send");
    let got = recv_udp(&other, sys, Duration::from_millis(1500));
    let names: Vec<&str> = got.iter().map(|(_, m)| m.message_name()).collect();
    for want in ["HEARTBEAT", "ATTITUDE", "LOCAL_POSITION_NED"] {
        assert!(
            names.contains(&want),
            "second station got no {want}: {names:?}"
        );
    }
    // Its command is answered to it alone.
    other
        .send_to(&frame(254, 1, &request_version(sys)), vehicle_addr)
        .expect("send");
    let got = recv_udp(&other, sys, secs(1));
    let ack = got.iter().find_map(|(_, m)| match m {
        MavMessage::COMMAND_ACK(a) if a.command == MavCmd::MAV_CMD_REQUEST_MESSAGE => Some(a),
        _ => None,
    });
    let ack = ack.expect("no COMMAND_ACK on the second station");
    assert_eq!(ack.result, MavResult::MAV_RESULT_ACCEPTED);
    assert_eq!((ack.target_system, ack.target_component), (254, 190));
    assert!(got
        .iter()
        .any(|(_, m)| matches!(m, MavMessage::AUTOPILOT_VERSION(_))));
    let first = g.pump(Duration::from_millis(500));
    assert!(
        !first.iter().any(|m| matches!(m, MavMessage::COMMAND_ACK(_))
            || matches!(m, MavMessage::AUTOPILOT_VERSION(_))),
        "the first station got the second one's answer"
    );
    // Rates are per link: the first station turns ATTITUDE off, the second
    // still gets it at 20 Hz (by its time_boot_ms: the socket may hold a
    // backlog from before).
    assert_eq!(interval(&mut g, ATTITUDE_DATA::ID, -1.0), ACCEPTED);
    let got: Vec<MavMessage> = recv_udp(&other, sys, Duration::from_millis(1500))
        .into_iter()
        .map(|(_, m)| m)
        .collect();
    let (n, hz) = rates(&got).get("ATTITUDE").copied().unwrap_or((0, 0.0));
    assert!(
        (hz - 20.0).abs() <= 6.0,
        "second station: ATTITUDE at {hz:.1} Hz ({n}) after the first turned it off"
    );
    assert_eq!(
        count(&g.pump(Duration::from_millis(500)), |m| matches!(
            m,
            MavMessage::ATTITUDE(_)
        )),
        0,
        "first station still gets ATTITUDE"
    );

    // TCP: connect, send a heartbeat and a command, get the ACK (and telemetry).
    let mut tcp = TcpStream::connect(("127.0.0.1", g.tcp_port)).expect("TCP connect");
    tcp.set_read_timeout(Some(Duration::from_millis(50)))
        .expect("timeout");
    tcp.write_all(&frame(253, 0, &gcs_heartbeat()))
        .expect("write");
    tcp.write_all(&frame(253, 1, &request_version(sys)))
        .expect("write");
    let mut bytes = Vec::new();
    let end = Instant::now() + secs(3);
    let mut tcp_got: Vec<MavMessage> = Vec::new();
    while Instant::now() < end
        && !tcp_got
            .iter()
            .any(|m| matches!(m, MavMessage::COMMAND_ACK(_)))
    {
        let mut buf = [0u8; 4096];
        if let Ok(n) = tcp.read(&mut buf) {
            bytes.extend_from_slice(&buf[..n]);
        }
        let mut r = mavlink::MavlinkReader::new(&bytes[..]);
        tcp_got.clear();
        while let Ok((h, m)) = r.read_any_message::<MavMessage>() {
            if h.system_id == u32::from(sys) {
                tcp_got.push(m);
            }
        }
    }
    let ack = tcp_got.iter().find_map(|m| match m {
        MavMessage::COMMAND_ACK(a) => Some(a),
        _ => None,
    });
    let ack = ack.expect("no COMMAND_ACK over TCP");
    assert_eq!(ack.command, MavCmd::MAV_CMD_REQUEST_MESSAGE);
    assert_eq!(ack.result, MavResult::MAV_RESULT_ACCEPTED);
    assert_eq!(ack.target_system, 253);
    drop(tcp);

    // The .tlog: [u64 BE UNIX µs][frame] records, frames in both directions.
    let log = g.log_dir().expect("log folder");
    let (code, _) = g.stop();
    assert_eq!(code, Some(130), "SIGINT exit");
    let unix1 = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .expect("clock")
        .as_micros() as u64;
    let bytes = std::fs::read(log.join("gcs.tlog")).expect("gcs.tlog");
    let recs = tlog_records(&bytes).expect("tlog layout");
    assert!(recs.len() > 100, "{} records", recs.len());
    let mut last = 0;
    let mut from: BTreeMap<u32, usize> = BTreeMap::new();
    let mut heartbeats = 0;
    for (t, f) in &recs {
        assert!(
            (unix0..=unix1).contains(t),
            "stamp {t} outside the run [{unix0}, {unix1}]"
        );
        assert!(*t >= last, "stamps go back: {last} then {t}");
        last = *t;
        let mut r = mavlink::MavlinkReader::new(*f);
        let (h, m) = r
            .read_any_message::<MavMessage>()
            .unwrap_or_else(|e| panic!("record does not parse: {e:?}"));
        *from.entry(h.system_id).or_default() += 1;
        if h.system_id == u32::from(sys) && matches!(m, MavMessage::HEARTBEAT(_)) {
            heartbeats += 1;
        }
    }
    // The run lasted several seconds at --speed 1: a heartbeat per second.
    let run_s = (unix1 - unix0) as f64 * 1e-6;
    assert!(
        heartbeats >= 3 && f64::from(heartbeats) <= run_s + 2.0,
        "{heartbeats} vehicle heartbeats in a {run_s:.1} s run"
    );
    for s in [255, 254, 253] {
        assert!(
            from.contains_key(&s),
            "nothing from system {s} recorded: {from:?}"
        );
    }
}
