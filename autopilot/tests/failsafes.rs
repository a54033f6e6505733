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
    assert!(!speeds.is_empty(), "no touchdown in truth.csv");
    let last = *speeds.last().unwrap_or(&f64::NAN);
    assert!(last < TOUCHDOWN_MAX_MPS, "touchdown at {last:.3} m/s");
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
            speed: "4",
            ..Default::default()
        },
    );
    take_off(&mut g, false);
    // ~16 min of hover drained 200x faster: 25 % left after ~3.6 s of sim time.
    param_set(&mut g, "SIM_BAT_DRAIN", 200.0);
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
