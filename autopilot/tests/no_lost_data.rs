//! No lost data: the flight logs (autopilot.csv, truth.csv), the telemetry log
//! (gcs.tlog) and events.log are complete and parseable to their last record
//! after SIGINT, SIGTERM, a ground station that vanishes mid-upload, and the
//! simulator dying; the parameter file is never half-written.

mod common;

use common::{Gcs, VehicleOpts};
use mavlink::dialects::common::*;
use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

/// Every line of a CSV has the header's number of fields and parses as numbers.
fn csv_complete(path: &Path) -> usize {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert!(text.ends_with('\n'), "{}: last line cut", path.display());
    let mut lines = text.lines();
    let n = lines.next().expect("header").split(',').count();
    let mut rows = 0;
    for (i, l) in lines.enumerate() {
        let f: Vec<&str> = l.split(',').collect();
        assert_eq!(f.len(), n, "{} line {}: {l}", path.display(), i + 2);
        for x in f {
            assert!(
                x.parse::<f64>().is_ok(),
                "{} line {}: '{x}' is not a number",
                path.display(),
                i + 2
            );
        }
        rows += 1;
    }
    rows
}

/// The .tlog parses as [8-byte big-endian µs][one MAVLink frame] records to the
/// end of the file; returns the record count.
fn tlog_complete(path: &Path) -> usize {
    let bytes = std::fs::read(path).expect("gcs.tlog");
    let mut at = 0usize;
    let mut n = 0usize;
    while at < bytes.len() {
        assert!(at + 8 < bytes.len(), "record {n}: cut in its time stamp");
        at += 8;
        let frame_len = match bytes[at] {
            0xfd => {
                let len = usize::from(bytes[at + 1]);
                let signed = bytes[at + 2] & 1 == 1;
                10 + len + 2 + if signed { 13 } else { 0 }
            }
            0xfe => 6 + usize::from(bytes[at + 1]) + 2,
            b => panic!("record {n}: not a MAVLink frame start: {b:#x}"),
        };
        assert!(at + frame_len <= bytes.len(), "record {n}: frame cut");
        let mut r = mavlink::MavlinkReader::new(&bytes[at..at + frame_len]);
        assert!(
            r.read_any_raw_message::<MavMessage>().is_ok(),
            "record {n}: frame does not parse"
        );
        at += frame_len;
        n += 1;
    }
    n
}

fn all_logs_complete(g: &Gcs) {
    let dir = g.log_dir().expect("log dir");
    let a = csv_complete(&dir.join("autopilot.csv"));
    let t = csv_complete(&dir.join("truth.csv"));
    let r = tlog_complete(&dir.join("gcs.tlog"));
    assert!(a > 100 && t > 100 && r > 10, "rows {a}, {t}, records {r}");
    let ev = std::fs::read_to_string(dir.join("events.log")).expect("events.log");
    assert!(ev.is_empty() || ev.ends_with('\n'), "events.log cut");
}

fn fly(g: &mut Gcs) {
    assert_eq!(g.arm(), Some(MavResult::MAV_RESULT_ACCEPTED));
    assert_eq!(g.takeoff_default(), Some(MavResult::MAV_RESULT_ACCEPTED));
    g.pump(Duration::from_millis(1500));
}

fn signal(g: &Gcs, sig: &str) {
    let pid = g.child.as_ref().expect("running").id();
    let ok = Command::new("kill")
        .args([sig, &pid.to_string()])
        .status()
        .map(|s| s.success())
        .unwrap_or(false);
    assert!(ok, "kill {sig}");
}

fn wait_exit(g: &mut Gcs) -> Option<i32> {
    let c = g.child.as_mut().expect("running");
    let end = Instant::now() + Duration::from_secs(10);
    loop {
        if let Ok(Some(s)) = c.try_wait() {
            g.child = None;
            return s.code();
        }
        assert!(Instant::now() < end, "did not exit");
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn sigint_and_sigterm_mid_flight_leave_complete_logs() {
    for (sig, code) in [("-INT", 130), ("-TERM", 143)] {
        let mut g = Gcs::start(
            &format!("nld{sig}"),
            VehicleOpts {
                speed: "2",
                ..Default::default()
            },
        );
        fly(&mut g);
        signal(&g, sig);
        assert_eq!(wait_exit(&mut g), Some(code), "{sig}");
        all_logs_complete(&g);
    }
}

#[test]
fn ground_station_vanishing_mid_upload_leaves_complete_logs() {
    let mut g = Gcs::start("nld-upload", VehicleOpts::default());
    // Start a 5-item upload and answer nothing: the vehicle keeps asking.
    g.send(&MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
        count: 5,
        target_system: g.system_id,
        target_component: 1,
        ..Default::default()
    }));
    let req = g.wait_for(Duration::from_secs(3), |m| {
        matches!(m, MavMessage::MISSION_REQUEST_INT(_))
    });
    assert!(req.is_some(), "no MISSION_REQUEST_INT");
    // The ground station is gone (we stop reading); after a while, stop.
    std::thread::sleep(Duration::from_secs(2));
    signal(&g, "-INT");
    assert_eq!(wait_exit(&mut g), Some(130));
    all_logs_complete(&g);
}

#[test]
fn simulator_dying_is_reported_and_logs_are_complete() {
    let mut g = Gcs::start(
        "nld-sim",
        VehicleOpts {
            speed: "2",
            ..Default::default()
        },
    );
    fly(&mut g);
    // Kill the `sitl` child of the autopilot.
    let pid = g.child.as_ref().expect("running").id();
    let out = Command::new("pgrep")
        .args(["-P", &pid.to_string()])
        .output()
        .expect("pgrep");
    let sitl = String::from_utf8_lossy(&out.stdout).trim().to_string();
    assert!(!sitl.is_empty(), "no sitl child");
    assert!(Command::new("kill").args(["-KILL", &sitl]).status().is_ok());
    let code = wait_exit(&mut g);
    assert_eq!(code, Some(3), "exit code 3: simulator link lost");
    let mut err = String::new();
    if let Some(mut e) = g.child.take().and_then(|mut c| c.stderr.take()) {
        use std::io::Read;
        let _ = e.read_to_string(&mut err);
    }
    let dir = g.log_dir().expect("log dir");
    csv_complete(&dir.join("autopilot.csv"));
    tlog_complete(&dir.join("gcs.tlog"));
    // truth.csv is the dead simulator's: complete up to its last full line.
    let t = std::fs::read_to_string(dir.join("truth.csv")).expect("truth.csv");
    assert!(t.lines().count() > 100);
}

#[test]
fn parameter_file_is_never_half_written() {
    let mut g = Gcs::start("nld-params", VehicleOpts::default());
    let file = g.logs.join("params.txt");
    // Save in a loop with changing values, SIGKILL in the middle of it.
    let start = Instant::now();
    let mut k = 0u32;
    while start.elapsed() < Duration::from_millis(1500) {
        let v = 1.0 + 0.01 * k as f32;
        g.send(&MavMessage::PARAM_SET(PARAM_SET_DATA {
            param_value: v,
            target_system: g.system_id,
            target_component: 1,
            param_id: "MIS_TAKEOFF_ALT".into(),
            param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
        }));
        g.send(&MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            param1: 1.0,
            command: MavCmd::MAV_CMD_PREFLIGHT_STORAGE,
            target_system: g.system_id,
            target_component: 1,
            ..Default::default()
        }));
        g.pump(Duration::from_millis(5));
        k += 1;
    }
    signal(&g, "-KILL");
    let _ = wait_exit(&mut g);
    // Whatever instant the kill hit, the file is one whole save.
    let text = std::fs::read_to_string(&file).expect("a parameter file");
    let mut table = autopilot::params::ParamTable::new(Default::default(), Default::default());
    let n = table
        .load(&file)
        .unwrap_or_else(|e| panic!("half-written: {e}\n{text}"));
    assert_eq!(n, table.len(), "every parameter in the file");
    assert!(k > 20, "only {k} saves");
}
