//! Failsafes flown in SITL with the fault injected (docs/failsafes.md): each
//! flight must end landed and disarmed with a touchdown slower than 0.5 m/s
//! (from the simulator's ground truth).

mod common;

use common::{Gcs, VehicleOpts};
use mavlink::dialects::common::*;
use std::path::Path;
use std::time::{Duration, Instant};

/// The touchdown limit of the failsafe tests, m/s.
const TOUCHDOWN_MAX_MPS: f64 = 0.5;

/// Vertical speed at each floor contact after take-off (truth.csv).
fn touchdown_speeds(log_dir: &Path) -> Vec<f64> {
    let text = std::fs::read_to_string(log_dir.join("truth.csv")).expect("truth.csv");
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().expect("header").split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).expect(name);
    let (vz, ground, z) = (col("vz_mps"), col("on_ground"), col("z_m"));
    let mut speeds = Vec::new();
    let mut was_ground = true;
    let mut prev_vz = 0.0f64;
    let mut flew = false;
    for l in lines {
        let f: Vec<&str> = l.split(',').collect();
        let (Some(v), Some(g), Some(h)) = (f.get(vz), f.get(ground), f.get(z)) else {
            continue;
        };
        let (v, g, h): (f64, bool, f64) = (
            v.parse().unwrap_or(0.0),
            g.parse::<f64>().unwrap_or(0.0) > 0.5,
            h.parse().unwrap_or(0.0),
        );
        if h > 0.2 {
            flew = true;
        }
        if flew && g && !was_ground {
            speeds.push(prev_vz.abs());
        }
        was_ground = g;
        prev_vz = v;
    }
    speeds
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

fn param_set(g: &mut Gcs, name: &str, value: f32) {
    g.send(&MavMessage::PARAM_SET(PARAM_SET_DATA {
        param_value: value,
        target_system: g.system_id,
        target_component: 1,
        param_id: name.into(),
        param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
    }));
    let got = g.wait_for(Duration::from_secs(3), |m| {
        matches!(m, MavMessage::PARAM_VALUE(p) if p.param_id.to_str().unwrap_or("").trim_end_matches('\0') == name)
    });
    match got {
        Some(MavMessage::PARAM_VALUE(p)) => {
            assert!(
                (p.param_value - value).abs() < 1e-6,
                "{name} = {}",
                p.param_value
            )
        }
        other => panic!("no PARAM_VALUE for {name}: {other:?}"),
    }
}

/// Arms and takes off to MIS_TAKEOFF_ALT (1 m), sending GCS heartbeats at 2 Hz
/// of wall time when `heartbeats` (real time: 2 Hz of simulation time).
fn take_off(g: &mut Gcs, heartbeats: bool) {
    let beat = |g: &mut Gcs| {
        if heartbeats {
            g.send(&gcs_heartbeat());
        }
    };
    beat(g);
    assert_eq!(g.arm(), Some(MavResult::MAV_RESULT_ACCEPTED));
    assert_eq!(g.takeoff_default(), Some(MavResult::MAV_RESULT_ACCEPTED));
    let end = Instant::now() + Duration::from_secs(20);
    loop {
        beat(g);
        if let Some(p) = g.local_position() {
            if (p.z + 1.0).abs() < 0.05 {
                break;
            }
        }
        assert!(Instant::now() < end, "no hover at 1 m");
        g.pump(Duration::from_millis(400));
    }
}

/// Waits (pumping) until disarmed; returns the STATUSTEXTs seen.
fn wait_disarmed(g: &mut Gcs, timeout: Duration) {
    let end = Instant::now() + timeout;
    while Instant::now() < end {
        if g.armed() == Some(false) {
            return;
        }
    }
    panic!("still armed after {timeout:?}; texts: {:?}", g.texts());
}

fn assert_soft_touchdown(g: &mut Gcs) {
    let (_, _err) = g.stop();
    let dir = g.log_dir().expect("log dir");
    let speeds = touchdown_speeds(&dir);
    let rows = std::fs::read_to_string(dir.join("truth.csv"))
        .map(|t| t.lines().count())
        .unwrap_or(0);
    assert!(
        !speeds.is_empty(),
        "no touchdown in {}/truth.csv ({rows} lines); texts {:?}",
        dir.display(),
        g.texts()
    );
    // Every contact after the flight counts (a bounce must be soft too).
    let worst = speeds.iter().copied().fold(0.0, f64::max);
    assert!(
        worst < TOUCHDOWN_MAX_MPS,
        "touchdown at {worst:.3} m/s: {speeds:?}"
    );
    assert!(speeds.len() <= 3, "the vehicle hopped: {speeds:?}");
}

#[test]
fn ground_station_loss_holds_then_lands() {
    let mut g = Gcs::start(
        "fs-gcs",
        VehicleOpts {
            speed: "2",
            ..Default::default()
        },
    );
    take_off(&mut g, true);
    // Heartbeats stop: COM_DL_LOSS_T (5 s) later the vehicle holds, 5 s after
    // that it lands (simulation time; the vehicle runs at 2x).
    let t0 = Instant::now();
    let lost = g.wait_for(Duration::from_secs(10), |m| {
        matches!(m, MavMessage::STATUSTEXT(s) if s.text.to_str().unwrap_or("").contains("link lost"))
    });
    assert!(lost.is_some(), "no link-lost STATUSTEXT: {:?}", g.texts());
    let wall = t0.elapsed().as_secs_f64();
    assert!(
        (1.5..4.5).contains(&wall),
        "5 s of sim time at 2x took {wall:.2} s"
    );
    let hold = g.heartbeat().expect("heartbeat");
    assert_eq!(hold.custom_mode, (4 << 16) | (3 << 24), "AUTO.LOITER first");
    let landing = g.wait_for(
        Duration::from_secs(8),
        |m| matches!(m, MavMessage::HEARTBEAT(h) if h.custom_mode == (4 << 16) | (6 << 24)),
    );
    assert!(landing.is_some(), "no AUTO.LAND: {:?}", g.texts());
    wait_disarmed(&mut g, Duration::from_secs(30));
    assert_soft_touchdown(&mut g);
}

#[test]
fn low_battery_warns_then_lands() {
    let mut g = Gcs::start(
        "fs-bat",
        VehicleOpts {
            speed: "2",
            ..Default::default()
        },
    );
    take_off(&mut g, false);
    // ~16 min of hover drained 100x faster: 25 % left after ~7 s of sim time.
    param_set(&mut g, "SIM_BAT_DRAIN", 100.0);
    let low = g.wait_for(Duration::from_secs(20), |m| {
        matches!(m, MavMessage::STATUSTEXT(s) if s.text.to_str().unwrap_or("").contains("Battery low"))
    });
    assert!(low.is_some(), "no low-battery warning: {:?}", g.texts());
    let crit = g.wait_for(Duration::from_secs(20), |m| {
        matches!(m, MavMessage::STATUSTEXT(s) if s.text.to_str().unwrap_or("").contains("Battery critical"))
    });
    assert!(
        crit.is_some(),
        "no critical-battery landing: {:?}",
        g.texts()
    );
    wait_disarmed(&mut g, Duration::from_secs(30));
    let b = g
        .wait_for(Duration::from_secs(3), |m| {
            matches!(m, MavMessage::BATTERY_STATUS(_))
        })
        .expect("BATTERY_STATUS");
    if let MavMessage::BATTERY_STATUS(b) = b {
        assert!(b.battery_remaining <= 15, "{}", b.battery_remaining);
    }
    // Arming is refused now.
    assert_eq!(
        g.arm(),
        Some(MavResult::MAV_RESULT_TEMPORARILY_REJECTED),
        "arming on a critical battery"
    );
    assert_soft_touchdown(&mut g);
}

fn config_file(g_name: &str, toml: &str) -> String {
    let dir = common::scratch(&format!("{g_name}-cfg"));
    let p = dir.join("faults.toml");
    std::fs::write(&p, toml).expect("config");
    p.display().to_string()
}

#[test]
fn motion_capture_loss_descends_blind_and_disarms() {
    // The motion capture stops for good 12 s into the flight (take-off done).
    let cfg = config_file("fs-mocap", "[sim.faults]\nmocap_dropout_start_s = 12.0\n");
    let mut g = Gcs::start(
        "fs-mocap",
        VehicleOpts {
            speed: "2",
            extra: vec!["--config".into(), cfg],
            ..Default::default()
        },
    );
    take_off(&mut g, false);
    let lost = g.wait_for(Duration::from_secs(15), |m| {
        matches!(m, MavMessage::STATUSTEXT(s) if s.text.to_str().unwrap_or("").contains("Motion capture lost"))
    });
    assert!(lost.is_some(), "no STATUSTEXT: {:?}", g.texts());
    // SYS_STATUS says the position source is unhealthy, the heartbeat CRITICAL.
    let st = g.wait_for(Duration::from_secs(3), |m| {
        matches!(m, MavMessage::SYS_STATUS(_))
    });
    if let Some(MavMessage::SYS_STATUS(s)) = st {
        assert!(!s
            .onboard_control_sensors_health
            .contains(MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_VISION_POSITION));
    }
    let hb = g.heartbeat().expect("heartbeat");
    assert_eq!(hb.system_status, MavState::MAV_STATE_CRITICAL);
    wait_disarmed(&mut g, Duration::from_secs(20));
    assert!(
        g.texts().iter().any(|t| t.contains("touchdown")),
        "{:?}",
        g.texts()
    );
    assert_soft_touchdown(&mut g);
}

#[test]
fn weakened_rotor_is_flown_through_without_nan() {
    // Rotor 1 loses 20 % of its thrust 10 s in: the allocation and the
    // integrators absorb it; the vehicle stays level near its set-point. (At
    // 25-30 % rotor 1 saturates: the vehicle stays level but sinks; docs/failsafes.md.)
    let cfg = config_file(
        "fs-rotor",
        "[sim.faults.weak_rotor]\nindex = 1\nfactor = 0.8\nstart_s = 10.0\n",
    );
    let mut g = Gcs::start(
        "fs-rotor",
        VehicleOpts {
            speed: "2",
            extra: vec!["--config".into(), cfg],
            ..Default::default()
        },
    );
    take_off(&mut g, false);
    let end = Instant::now() + Duration::from_secs(8);
    let mut worst = 0.0f32;
    while Instant::now() < end {
        for m in g.pump(Duration::from_millis(200)) {
            match m {
                MavMessage::LOCAL_POSITION_NED(p) => {
                    assert!(p.x.is_finite() && p.y.is_finite() && p.z.is_finite());
                    worst = worst.max((p.x * p.x + p.y * p.y + (p.z + 1.0).powi(2)).sqrt());
                }
                MavMessage::ATTITUDE(a) => {
                    assert!(a.roll.is_finite() && a.pitch.is_finite());
                    assert!(a.roll.abs() < 0.6 && a.pitch.abs() < 0.6, "tilt limited");
                }
                _ => {}
            }
        }
    }
    assert!(worst < 0.3, "hover error {worst:.3} m with a weak rotor");
    assert_eq!(
        g.command(MavCmd::MAV_CMD_NAV_LAND, [0.0; 7]),
        Some(MavResult::MAV_RESULT_ACCEPTED)
    );
    wait_disarmed(&mut g, Duration::from_secs(30));
    assert_soft_touchdown(&mut g);
}

#[test]
fn geofence_breach_holds_then_lands() {
    // An off-board velocity stream carries the vehicle out of a 1 m fence.
    let mut g = Gcs::start(
        "fs-fence",
        VehicleOpts {
            speed: "1",
            ..Default::default()
        },
    );
    param_set(&mut g, "GF_MAX_HOR_DIST", 1.0);
    take_off(&mut g, false);
    let sp = |vx: f32| {
        MavMessage::SET_POSITION_TARGET_LOCAL_NED(SET_POSITION_TARGET_LOCAL_NED_DATA {
            vx,
            z: -1.0,
            type_mask: PositionTargetTypemask::from_bits_truncate(0b1101_1100_0011),
            target_system: 1,
            target_component: 1,
            coordinate_frame: MavFrame::MAV_FRAME_LOCAL_NED,
            ..Default::default()
        })
    };
    for _ in 0..10 {
        g.send(&sp(0.4));
        g.pump(Duration::from_millis(50));
    }
    assert_eq!(g.set_mode(6, 0), Some(MavResult::MAV_RESULT_ACCEPTED));
    let end = Instant::now() + Duration::from_secs(10);
    let mut breached = false;
    while Instant::now() < end && !breached {
        g.send(&sp(0.4));
        breached = g
            .pump(Duration::from_millis(50))
            .iter()
            .any(|m| matches!(m, MavMessage::STATUSTEXT(s) if s.text.to_str().unwrap_or("").contains("Geofence breached")));
    }
    assert!(breached, "no breach: {:?}", g.texts());
    let hold = g.heartbeat().expect("heartbeat");
    assert_eq!(hold.custom_mode, (4 << 16) | (3 << 24), "holds first");
    let landing = g.wait_for(
        Duration::from_secs(8),
        |m| matches!(m, MavMessage::HEARTBEAT(h) if h.custom_mode == (4 << 16) | (6 << 24)),
    );
    assert!(
        landing.is_some(),
        "no landing after the hold: {:?}",
        g.texts()
    );
    wait_disarmed(&mut g, Duration::from_secs(30));
    assert_soft_touchdown(&mut g);
}

#[test]
fn offboard_stream_loss_holds_then_lands_softly() {
    let mut g = Gcs::start("fs-offboard", VehicleOpts::default());
    take_off(&mut g, false);
    let hold = common::Setpoint::position([0.3, 0.0, -1.0]);
    g.stream(Duration::from_millis(1500), 10.0, |_| hold);
    assert_eq!(g.set_mode(6, 0), Some(MavResult::MAV_RESULT_ACCEPTED));
    g.stream(Duration::from_secs(3), 10.0, |_| hold);
    // The stream stops: hold (AUTO.LOITER) after 0.5 s, land after 5 s more.
    let held = g.wait_for(
        Duration::from_secs(3),
        |m| matches!(m, MavMessage::HEARTBEAT(h) if h.custom_mode == (4 << 16) | (3 << 24)),
    );
    assert!(held.is_some(), "no hold: {:?}", g.texts());
    let landing = g.wait_for(
        Duration::from_secs(8),
        |m| matches!(m, MavMessage::HEARTBEAT(h) if h.custom_mode == (4 << 16) | (6 << 24)),
    );
    assert!(landing.is_some(), "no landing: {:?}", g.texts());
    wait_disarmed(&mut g, Duration::from_secs(30));
    assert_soft_touchdown(&mut g);
}
