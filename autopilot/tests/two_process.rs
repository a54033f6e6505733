//! The two real processes (`autopilot` + `sitl`) over MAVLink in lockstep.
//!
//! These tests run the binaries the workspace build puts in target/<profile>/;
//! `cargo test --workspace` (the README's test command) builds both.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

fn autopilot_bin() -> PathBuf {
    PathBuf::from(env!("CARGO_BIN_EXE_autopilot"))
}

fn require_sitl() {
    let sitl = autopilot_bin().with_file_name("sitl");
    assert!(
        sitl.is_file(),
        "{} missing: build the workspace (cargo build -p sitl)",
        sitl.display()
    );
}

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("qball-test-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("scratch dir");
    d
}

/// Kills and reaps a child when dropped (also when an assertion fails).
struct Guard(Option<Child>);

impl Drop for Guard {
    fn drop(&mut self) {
        if let Some(mut c) = self.0.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

fn fly(mission: &str, extra: &[&str], logs: &Path) -> (serde_json::Value, Output) {
    require_sitl();
    let out = Command::new(autopilot_bin())
        .args([
            "fly",
            &repo()
                .join("mission/missions")
                .join(mission)
                .display()
                .to_string(),
            "--json",
            "--speed",
            "max",
        ])
        .args(["--log-root", &logs.display().to_string()])
        .args(extra)
        .output()
        .expect("autopilot runs");
    let v: serde_json::Value =
        serde_json::from_slice(&out.stdout).unwrap_or(serde_json::Value::Null);
    (v, out)
}

fn pid_children(pid: u32) -> Vec<u32> {
    let out = Command::new("ps")
        .args(["-o", "pid=", "--ppid", &pid.to_string()])
        .output()
        .expect("ps");
    String::from_utf8_lossy(&out.stdout)
        .split_whitespace()
        .filter_map(|s| s.parse().ok())
        .collect()
}

fn alive(pid: u32) -> bool {
    // A zombie still has /proc/PID; look at its state.
    std::fs::read_to_string(format!("/proc/{pid}/stat")).is_ok_and(|s| !s.contains(") Z "))
}

fn wait_until(timeout: Duration, mut f: impl FnMut() -> bool) -> bool {
    let t0 = Instant::now();
    while t0.elapsed() < timeout {
        if f() {
            return true;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    f()
}

/// Starts `autopilot sitl` and waits until it says it is up (connected to its
/// simulator and flying the lockstep loop), so a test never races the start-up.
fn serve(extra: &[&str], logs: &Path) -> (Guard, u32, u32) {
    use std::io::BufRead;
    require_sitl();
    // A free ground-station TCP port of our own: the default 5760 is shared by
    // every test binary running beside this one.
    let tcp = std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port().to_string())
        .expect("a free TCP port");
    let mut args: Vec<&str> = extra.to_vec();
    if !extra.contains(&"--tcp") {
        args.extend(["--tcp", &tcp]);
    }
    let mut child = Command::new(autopilot_bin())
        .args([
            "sitl",
            "--speed",
            "1",
            "--log-root",
            &logs.display().to_string(),
        ])
        .args(&args)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("autopilot starts");
    let pid = child.id();
    let stderr = child.stderr.take().expect("piped stderr");
    let guard = Guard(Some(child));
    let (tx, rx) = std::sync::mpsc::channel();
    let seen = std::sync::Arc::new(std::sync::Mutex::new(Vec::<String>::new()));
    let lines = seen.clone();
    std::thread::spawn(move || {
        for line in std::io::BufReader::new(stderr)
            .lines()
            .map_while(Result::ok)
        {
            if line.contains(" up (") {
                let _ = tx.send(());
            }
            if let Ok(mut v) = lines.lock() {
                v.push(line);
            }
        }
    });
    if rx.recv_timeout(Duration::from_secs(20)).is_err() {
        let said = seen.lock().map(|v| v.join("\n")).unwrap_or_default();
        panic!("autopilot sitl never came up; its stderr:\n{said}");
    }
    let sitl = pid_children(pid).first().copied().unwrap_or(0);
    assert!(sitl != 0, "no sitl child");
    // Fly a little simulated time.
    std::thread::sleep(Duration::from_millis(300));
    (guard, pid, sitl)
}

#[test]
fn every_shipped_mission_lands_on_its_predicted_point_through_two_processes() {
    let logs = scratch("missions");
    for (name, _) in mission::shipped_missions() {
        let (v, out) = fly(&format!("{name}.toml"), &[], &logs);
        assert!(
            out.status.success(),
            "{name}: exit {:?}\n{}",
            out.status,
            String::from_utf8_lossy(&out.stderr)
        );
        let f = &v;
        assert_eq!(f["completed"], true, "{name}: {v}");
        let landing = f["landing_error_m"].as_f64().unwrap_or(f64::NAN);
        assert!(landing < 0.05, "{name}: landing error {landing} m");
        assert_eq!(v["bad_messages"], 0, "{name}");
        // The in-process flight of the same mission and seed: tracking errors agree
        // to within the noise (f32 on the wire is the only difference).
        let cfg = autopilot::config::Config::default();
        let file = mission::MissionFile::from_path(
            repo().join("mission/missions").join(format!("{name}.toml")),
        )
        .expect("parses");
        let inproc = autopilot::sim::fly::fly(&cfg, &file, 1, |_| {}).expect("flies");
        let track_in = inproc
            .phases
            .iter()
            .find(|p| p.name == "track")
            .expect("track")
            .rms_error_m;
        let track_two = f["phases"]
            .as_array()
            .and_then(|ps| ps.iter().find(|p| p["name"] == "track"))
            .and_then(|p| p["rms_error_m"].as_f64())
            .unwrap_or(f64::NAN);
        assert!(
            (track_two - track_in).abs() < 0.2 * track_in + 2e-3,
            "{name}: two-process RMS {track_two} vs in-process {track_in}"
        );
        for col in ["autopilot.csv", "truth.csv"] {
            let dir = PathBuf::from(v["log_dir"].as_str().unwrap_or(""));
            let text = std::fs::read_to_string(dir.join(col)).expect("log exists");
            let rows = text.lines().count();
            let ticks = v["ticks"].as_u64().unwrap_or(0) as usize;
            assert!(
                rows >= ticks,
                "{name}: {col} has {rows} lines for {ticks} ticks"
            );
        }
    }
}

/// World positions (x, y, z) of truth.csv, one per simulator step.
fn truth_positions(dir: &Path) -> Vec<[f64; 3]> {
    let text = std::fs::read_to_string(dir.join("truth.csv")).expect("truth log");
    text.lines()
        .skip(1)
        .filter_map(|l| {
            let v: Vec<f64> = l
                .split(',')
                .skip(1)
                .take(3)
                .filter_map(|x| x.parse().ok())
                .collect();
            (v.len() == 3).then(|| [v[0], v[1], v[2]])
        })
        .collect()
}

#[test]
fn a_standard_waypoint_mission_flies_its_items_through_two_processes() {
    // One mission stack: `fly` hands the items to the commander as an upload
    // would, so NAV_TAKEOFF, the NAV_WAYPOINTs and NAV_RETURN_TO_LAUNCH fly as
    // they do from a ground station.
    let logs = scratch("waypoints");
    let (v, out) = fly("items/lab-square.toml", &[], &logs);
    assert!(
        out.status.success(),
        "exit {:?}\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(v["completed"], true, "{v}");
    assert_eq!(v["crashed"], false, "{v}");
    let dir = PathBuf::from(v["log_dir"].as_str().unwrap_or(""));
    let truth = truth_positions(&dir);
    assert!(truth.len() > 10_000, "{} truth rows", truth.len());
    // Each waypoint is held 2 s within its 5 cm acceptance radius: the true
    // position must come within that of every corner.
    for corner in [[0.5, 0.5], [-0.5, 0.5], [-0.5, -0.5], [0.5, -0.5]] {
        let closest = truth
            .iter()
            .map(|p| {
                ((p[0] - corner[0]).powi(2) + (p[1] - corner[1]).powi(2) + (p[2] - 1.0).powi(2))
                    .sqrt()
            })
            .fold(f64::INFINITY, f64::min);
        assert!(closest < 0.05, "corner {corner:?}: closest {closest:.3} m");
    }
    // Returned to launch and landed there, motors off on the floor.
    let last = truth.last().copied().unwrap_or([f64::NAN; 3]);
    let home_err = (last[0].powi(2) + last[1].powi(2)).sqrt();
    assert!(home_err < 0.05, "landed {home_err:.3} m from home");
    assert!(last[2].abs() < 0.01, "rests at z = {:.4} m", last[2]);
    let touchdown = v["touchdown_speed_mps"].as_f64().unwrap_or(f64::NAN);
    assert!(touchdown < 0.5, "touchdown {touchdown} m/s");
    // The same file in one process: the same legs, so the same figures to
    // within the link's f32 rounding.
    let cfg = autopilot::config::Config::default();
    let mission =
        mission::Mission::from_path(repo().join("mission/missions/items/lab-square.toml"))
            .expect("parses");
    let inproc = autopilot::sim::fly::fly_mission(&cfg, &mission, 1, |_| {}).expect("flies");
    assert!(inproc.completed);
    let sim_two = v["sim_time_s"].as_f64().unwrap_or(f64::NAN);
    assert!(
        (inproc.sim_time_s - sim_two).abs() < 1.0,
        "in-process {} s vs two-process {sim_two} s",
        inproc.sim_time_s
    );
}

#[test]
fn same_seed_gives_a_bit_identical_flight() {
    let logs = scratch("determinism");
    let mut truth = Vec::new();
    for _ in 0..2 {
        let (v, out) = fly("appendix-b-lissajous.toml", &["--seed", "5"], &logs);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        // The real-time factor has one definition, the one `bench-link`
        // reads from these reports (shell/bench.rs): simulated time over the
        // wall time of the whole `fly`, simulator start to shutdown.
        let f = |k: &str| v[k].as_f64().unwrap_or(f64::NAN);
        let rtf = f("sim_time_s") / f("wall_time_s");
        assert!(
            (f("real_time_factor") - rtf).abs() <= 1e-9 * rtf && rtf > 1.0,
            "real_time_factor {} against sim/wall {rtf}",
            f("real_time_factor")
        );
        let dir = PathBuf::from(v["log_dir"].as_str().unwrap_or(""));
        truth.push(std::fs::read(dir.join("truth.csv")).expect("truth log"));
    }
    assert!(truth[0].len() > 1000);
    assert!(
        truth[0] == truth[1],
        "two flights with the same seed differ"
    );
}

/// A ground station attached and idle changes no bit of the flight: the same
/// seed flown with no one listening on its ground-station link and with a
/// ground station that receives the vehicle's heartbeats and sends its own
/// about 200 times a second, which the GCS I/O thread reads, frames and
/// queues while the flight runs (shell/gcs/io.rs).
#[test]
fn an_attached_idle_ground_station_changes_no_bit_of_the_flight() {
    use std::net::UdpSocket;
    use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
    use std::sync::Arc;
    let logs = scratch("gcs-idle");
    let gcs = UdpSocket::bind("127.0.0.1:0").expect("gcs socket");
    gcs.set_read_timeout(Some(Duration::from_millis(5)))
        .expect("timeout");
    // Nobody listens on `closed`: the first flight's heartbeats go nowhere.
    let closed = UdpSocket::bind("127.0.0.1:0")
        .and_then(|s| s.local_addr())
        .expect("a free port");
    let config = |name: &str, port: u16| {
        let path = logs.join(name);
        std::fs::write(
            &path,
            format!(
                "[gcs]\nudp_out = [\"127.0.0.1:{port}\"]\napi_udp_out = \"127.0.0.1:{port}\"\n"
            ),
        )
        .expect("config");
        path.display().to_string()
    };
    let alone = config("alone.toml", closed.port());
    let attached = config("attached.toml", gcs.local_addr().expect("addr").port());
    let stop = Arc::new(AtomicBool::new(false));
    let heard = Arc::new(AtomicU64::new(0));
    let station = {
        let (stop, heard) = (stop.clone(), heard.clone());
        std::thread::spawn(move || {
            use mavlink::dialects::common::*;
            let hb = MavMessage::HEARTBEAT(HEARTBEAT_DATA {
                custom_mode: 0,
                mavtype: MavType::MAV_TYPE_GCS,
                autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
                base_mode: MavModeFlag::empty(),
                system_status: MavState::MAV_STATE_ACTIVE,
                mavlink_version: 3,
            });
            let header = mavlink::MavHeader {
                system_id: 255,
                component_id: 190,
                sequence: 0,
            };
            let mut frame = Vec::new();
            mavlink::write_v2_msg(&mut frame, header, &hb).expect("heartbeat frame");
            let mut buf = [0u8; 512];
            let mut vehicle = None;
            while !stop.load(Ordering::Relaxed) {
                if let Ok((_, from)) = gcs.recv_from(&mut buf) {
                    heard.fetch_add(1, Ordering::Relaxed);
                    vehicle = Some(from);
                }
                if let Some(v) = vehicle {
                    let _ = gcs.send_to(&frame, v);
                }
            }
        })
    };
    let mut truth = Vec::new();
    for cfg in [&alone, &attached] {
        let (v, out) = fly(
            "table6-setpoint.toml",
            &["--seed", "9", "--config", cfg],
            &logs,
        );
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let dir = PathBuf::from(v["log_dir"].as_str().unwrap_or(""));
        truth.push(std::fs::read(dir.join("truth.csv")).expect("truth log"));
    }
    stop.store(true, Ordering::Relaxed);
    station.join().expect("ground station");
    assert!(
        heard.load(Ordering::Relaxed) >= 1,
        "the ground station heard no heartbeat"
    );
    assert!(truth[0].len() > 1000);
    assert!(
        truth[0] == truth[1],
        "the flight with a ground station attached differs"
    );
}

#[test]
fn two_instances_fly_side_by_side_on_tcp() {
    let logs = scratch("instances");
    require_sitl();
    let spawn = |inst: &str| {
        Command::new(autopilot_bin())
            .args([
                "fly",
                &repo()
                    .join("mission/missions/table6-setpoint.toml")
                    .display()
                    .to_string(),
                "--json",
                "--sim-tcp",
                "--instance",
                inst,
            ])
            .args(["--log-root", &logs.display().to_string()])
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("starts")
    };
    let a = spawn("13");
    let b = spawn("14");
    for c in [a, b] {
        let out = c.wait_with_output().expect("finishes");
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("json");
        assert!(v["landing_error_m"].as_f64().unwrap_or(1.0) < 0.05, "{v}");
        for key in [
            "real_time_factor",
            "sim_time_s",
            "wall_time_s",
            "landing_error_m",
            "phases",
        ] {
            assert!(v.get(key).is_some(), "--json lacks {key}");
        }
    }
}

#[test]
fn killing_the_autopilot_never_leaves_the_simulator_behind() {
    let logs = scratch("orphan");
    let (mut guard, pid, sitl) = serve(&[], &logs);
    assert!(alive(sitl));
    let _ = Command::new("kill")
        .args(["-KILL", &pid.to_string()])
        .status();
    if let Some(mut c) = guard.0.take() {
        let _ = c.wait();
    }
    assert!(
        wait_until(Duration::from_secs(2), || !alive(sitl)),
        "sitl {sitl} outlived its autopilot"
    );
}

#[test]
fn sigterm_stops_both_cleanly_and_flushes_the_logs() {
    let logs = scratch("sigterm");
    let (mut guard, pid, sitl) = serve(&[], &logs);
    let _ = Command::new("kill")
        .args(["-TERM", &pid.to_string()])
        .status();
    let status = guard.0.take().map(|mut c| c.wait().expect("wait"));
    assert_eq!(
        status.and_then(|s| s.code()),
        Some(128 + 15),
        "exit code 143 after SIGTERM"
    );
    assert!(wait_until(Duration::from_secs(2), || !alive(sitl)));
    // Both logs are complete CSV: every line has the header's number of fields.
    let dir = std::fs::read_dir(&logs)
        .expect("logs")
        .filter_map(|e| e.ok())
        .map(|e| e.path())
        .find(|p| p.is_dir())
        .expect("a log folder");
    for col in ["autopilot.csv", "truth.csv"] {
        let text = std::fs::read_to_string(dir.join(col)).expect("log");
        let mut lines = text.lines();
        let n = lines.next().map(|h| h.split(',').count()).unwrap_or(0);
        let mut rows = 0;
        for l in lines {
            assert_eq!(l.split(',').count(), n, "{col}: torn line {l:?}");
            rows += 1;
        }
        assert!(
            rows > 50,
            "{col}: only {rows} rows in half a second of real time"
        );
    }
}

#[test]
fn the_autopilot_notices_when_the_simulator_dies() {
    let logs = scratch("simdies");
    let (mut guard, _pid, sitl) = serve(&[], &logs);
    let _ = Command::new("kill")
        .args(["-KILL", &sitl.to_string()])
        .status();
    let mut c = guard.0.take().expect("child");
    let t0 = Instant::now();
    let status = loop {
        if let Ok(Some(s)) = c.try_wait() {
            break Some(s);
        }
        if t0.elapsed() > Duration::from_secs(3) {
            let _ = c.kill();
            break None;
        }
        std::thread::sleep(Duration::from_millis(10));
    };
    assert_eq!(
        status.and_then(|s| s.code()),
        Some(3),
        "exit code 3 when the simulator vanishes"
    );
}

#[test]
fn a_ground_station_hears_a_quadrotor_heartbeat() {
    let logs = scratch("heartbeat");
    let sock = std::net::UdpSocket::bind("127.0.0.1:0").expect("udp");
    sock.set_read_timeout(Some(Duration::from_secs(5)))
        .expect("timeout");
    let port = sock.local_addr().expect("addr").port();
    let cfg = logs.join("gcs.toml");
    std::fs::write(&cfg, format!("[gcs]\nudp_out = [\"127.0.0.1:{port}\"]\n")).expect("config");
    let (_guard, _pid, _sitl) = serve(
        &["--config", &cfg.display().to_string(), "--instance", "2"],
        &logs,
    );
    let mut buf = [0u8; 300];
    let n = sock.recv(&mut buf).expect("a heartbeat within 5 s");
    // MAVLink 2: magic 0xFD, msg id 0 (HEARTBEAT) in bytes 7..10, system id 1 + 2.
    assert!(n >= 12 && buf[0] == 0xFD, "not MAVLink 2: {:?}", &buf[..n]);
    assert_eq!(&buf[7..10], &[0, 0, 0], "not a HEARTBEAT");
    assert_eq!(buf[5], 3, "system id is 1 + instance");
    // Payload bytes 0..4: custom_mode, PX4 POSCTL (3 << 16) on the floor in serve mode.
    let custom = u32::from_le_bytes([buf[10], buf[11], buf[12], buf[13]]);
    assert_eq!(custom, autopilot::modes::FlightMode::Posctl.custom_mode());
    // Payload byte 4 is the MAV_TYPE: 2 = quadrotor.
    assert_eq!(buf[10 + 4], 2, "MAV_TYPE_QUADROTOR");
}

/// `bench-link --parallel 2` times real `fly --json` children, alone and two at
/// once, and reports each flight of the company round against the solo median.
#[test]
fn bench_link_times_flights_alone_and_in_company() {
    require_sitl();
    let logs = scratch("benchlink");
    let out = Command::new(autopilot_bin())
        .args([
            "bench-link",
            "--mission",
            &format!(
                "{}/../mission/missions/table6-setpoint.toml",
                env!("CARGO_MANIFEST_DIR")
            ),
            "--runs",
            "1",
            "--parallel",
            "2",
            "--json",
            "--log-root",
            &logs.display().to_string(),
        ])
        .output()
        .expect("bench-link runs");
    assert!(
        out.status.success(),
        "bench-link failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON report");
    let solo = v["two_process_rtf_runs"].as_array().expect("solo runs");
    assert_eq!(solo.len(), 1);
    let company = &v["company"];
    assert_eq!(company["flights_at_once"], 2);
    let runs = company["rtf_runs"].as_array().expect("company runs");
    assert_eq!(runs.len(), 2, "one round of two flights");
    // Every flight ran faster than real time (a collapse to the lockstep's
    // blocking floor would still be far above 1x; a failed flight is an error).
    for r in solo.iter().chain(runs) {
        assert!(r.as_f64().is_some_and(|x| x > 1.0), "real-time factor {r}");
    }
    let f = company["fraction_of_solo_median"]
        .as_f64()
        .expect("fraction");
    assert!(f.is_finite() && f > 0.0, "fraction of solo {f}");
    assert!(v["transport_bound_rtf"]
        .as_f64()
        .is_some_and(f64::is_finite));
}
