//! The real `sitl` binary over a real socket: the lockstep protocol, exit codes,
//! the truth log. Each test owns its child through a guard that kills it on drop
//! (also when an assertion fails), and its own socket path / port.

use std::io::Read;
use std::path::PathBuf;
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::{Duration, Instant};

use simlink::{
    decode, encode_actuators, encode_heartbeat, ActuatorMsg, Endpoint, GeoOrigin, HilMsg, ImuMsg,
    Link, LinkError, MocapMsg, TruthMsg,
};
use sitl::SimConfig;

const IMU_PERIOD_US: u64 = 2_000;
const MAV_STATE_POWEROFF: u8 = 7;

/// A unique scratch path for this test process and call.
fn scratch(tag: &str) -> PathBuf {
    static N: AtomicU32 = AtomicU32::new(0);
    let k = N.fetch_add(1, Ordering::Relaxed);
    std::env::temp_dir().join(format!("sitl-test-{}-{k}-{tag}", std::process::id()))
}

/// The child process; killed and reaped on drop.
struct Sitl {
    child: Child,
}

impl Sitl {
    fn spawn(args: &[&str]) -> Sitl {
        let child = Command::new(env!("CARGO_BIN_EXE_sitl"))
            .args(args)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .expect("spawn sitl");
        Sitl { child }
    }

    /// Spawns serving on a fresh Unix socket; returns the guard and the endpoint.
    fn spawn_unix(extra: &[&str]) -> (Sitl, Endpoint) {
        let path = scratch("link.sock");
        let listen = format!("unix:{}", path.display());
        let mut args = vec!["--listen", listen.as_str()];
        args.extend_from_slice(extra);
        let s = Sitl::spawn(&args);
        (s, listen.parse().unwrap())
    }

    fn wait_for(&mut self, limit: Duration) -> Option<ExitStatus> {
        let deadline = Instant::now() + limit;
        loop {
            if let Some(st) = self.child.try_wait().expect("try_wait") {
                return Some(st);
            }
            if Instant::now() >= deadline {
                return None;
            }
            std::thread::sleep(Duration::from_millis(5));
        }
    }

    /// Exit code within `limit` (panics otherwise; the guard then kills it).
    fn exit_code(&mut self, limit: Duration) -> i32 {
        let st = self
            .wait_for(limit)
            .unwrap_or_else(|| panic!("sitl still running after {limit:?}"));
        st.code()
            .unwrap_or_else(|| panic!("sitl killed by a signal: {st:?}"))
    }

    /// Everything written to stderr (call after exit).
    fn stderr(&mut self) -> String {
        let mut s = String::new();
        if let Some(mut e) = self.child.stderr.take() {
            let _ = e.read_to_string(&mut s);
        }
        s
    }

    fn pid(&self) -> u32 {
        self.child.id()
    }

    fn signal(&self, sig: &str) {
        let st = Command::new("kill")
            .args([sig, &self.pid().to_string()])
            .status()
            .expect("run kill");
        assert!(st.success());
    }
}

impl Drop for Sitl {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn connect(ep: &Endpoint) -> Link {
    let link = Link::connect(ep, Duration::from_secs(10)).expect("connect to sitl");
    // Never hang a test on a silent sim.
    link.set_read_timeout(Some(Duration::from_secs(10)))
        .unwrap();
    link
}

/// One step's batch, checked for order: truth first, mocap (optional), IMU last.
struct Batch {
    truth: TruthMsg,
    mocap: Option<MocapMsg>,
    imu: ImuMsg,
}

fn recv_batch(link: &mut Link) -> Batch {
    let origin = GeoOrigin::default();
    let (mut truth, mut mocap) = (None, None);
    loop {
        let (_, msg) = link.recv().expect("recv from sitl");
        match decode(&msg, &origin).expect("decode") {
            HilMsg::Truth(t) => {
                assert!(truth.is_none() && mocap.is_none(), "truth comes first");
                truth = Some(t);
            }
            HilMsg::Mocap(m) => {
                assert!(truth.is_some() && mocap.is_none(), "mocap after truth");
                mocap = Some(m);
            }
            HilMsg::Imu(imu) => {
                let truth = truth.expect("truth before the IMU");
                assert_eq!(truth.time_us, imu.time_us);
                return Batch { truth, mocap, imu };
            }
            other => panic!("unexpected message {other:?}"),
        }
    }
}

fn send_cmd(link: &mut Link, time_us: u64, frac: f64, armed: bool) {
    let m = ActuatorMsg {
        time_us,
        rotor_frac: [frac; 4],
        armed,
        lockstep: true,
    };
    link.send(&encode_actuators(&m)).unwrap();
    link.flush().unwrap();
}

fn send_poweroff(link: &mut Link) {
    link.send(&encode_heartbeat(MAV_STATE_POWEROFF)).unwrap();
    link.flush().unwrap();
}

/// rotor_frac of the true hover force.
fn hover_frac() -> f64 {
    let cfg = SimConfig::default();
    cfg.actual.true_mass_kg * qball::GRAVITY_MPS2 / 4.0 / cfg.vehicle.rotor_max_n
}

fn vm_hwm_kb(pid: u32) -> Option<u64> {
    let s = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let line = s.lines().find(|l| l.starts_with("VmHWM:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

#[test]
fn hover_steps_advance_one_imu_period_and_poweroff_writes_the_log() {
    let dir = scratch("logs");
    let dir_s = dir.display().to_string();
    let (mut sitl, ep) = Sitl::spawn_unix(&["--log-dir", &dir_s, "--seed", "3"]);
    let mut link = connect(&ep);

    // (a) the t = 0 batch, mocap included (due at every multiple of 10 ms).
    let first = recv_batch(&mut link);
    assert_eq!(first.imu.time_us, 0);
    assert_eq!(first.mocap.map(|m| m.time_us), Some(0));
    assert!(first.truth.pos_m.norm() < 0.02, "{:?}", first.truth.pos_m);

    // (b) 100 armed hover commands.
    let frac = hover_frac();
    let mut t = 0;
    for k in 1..=100u64 {
        send_cmd(&mut link, t, frac, true);
        let b = recv_batch(&mut link);
        assert_eq!(b.imu.time_us, t + IMU_PERIOD_US, "step {k}");
        assert_eq!(b.mocap.is_some(), k % 5 == 0, "mocap at step {k}");
        if let Some(m) = b.mocap {
            assert_eq!(m.time_us, b.imu.time_us);
        }
        t = b.imu.time_us;
    }
    assert_eq!(t, 200_000);
    let hwm = vm_hwm_kb(sitl.pid());

    // (d) POWEROFF: exit 0, one log row per batch (t = 0 and 100 steps).
    send_poweroff(&mut link);
    assert_eq!(sitl.exit_code(Duration::from_secs(5)), 0);
    let err = sitl.stderr();
    assert!(err.contains("sitl: listening on unix:"), "{err}");
    assert!(
        err.contains("100 steps") && err.contains("0 lockstep mismatches"),
        "{err}"
    );
    eprintln!("sitl VmHWM after 100 steps: {hwm:?} kB");

    let text = std::fs::read_to_string(dir.join("truth.csv")).unwrap();
    let mut lines = text.lines();
    assert_eq!(
        lines.next(),
        Some(
            "time_us,x_m,y_m,z_m,vx_mps,vy_mps,vz_mps,qw,qx,qy,qz,wx_radps,wy_radps,wz_radps,f1_n,f2_n,f3_n,f4_n,on_ground"
        )
    );
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|v| v.parse::<f64>().unwrap()).collect())
        .collect();
    assert_eq!(rows.len(), 101);
    for (k, r) in rows.iter().enumerate() {
        assert_eq!(r.len(), 19);
        assert_eq!(r[0], (k as u64 * IMU_PERIOD_US) as f64);
        let qn = (r[7] * r[7] + r[8] * r[8] + r[9] * r[9] + r[10] * r[10]).sqrt();
        assert!((qn - 1.0).abs() < 1e-9 && r[7] >= 0.0);
        assert!(r[18] == 0.0 || r[18] == 1.0);
    }
    // On the floor at rest at t = 0; the rotors spin up under the hover command.
    assert_eq!((rows[0][3], rows[0][18]), (0.0, 1.0));
    assert!(rows[100][14] > 0.5 * frac * 6.0, "{:?}", rows[100]);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn lockstep_nothing_arrives_without_an_actuator_message() {
    let (mut sitl, ep) = Sitl::spawn_unix(&["--quiet"]);
    let mut link = connect(&ep);
    let b = recv_batch(&mut link);
    assert_eq!(b.imu.time_us, 0);
    // (c) no command: silence for 200 ms.
    link.set_read_timeout(Some(Duration::from_millis(200)))
        .unwrap();
    match link.recv() {
        Err(LinkError::Timeout) => {}
        other => panic!("expected silence, got {other:?}"),
    }
    // The step still happens once the command arrives.
    link.set_read_timeout(Some(Duration::from_secs(10)))
        .unwrap();
    send_cmd(&mut link, 0, 0.0, false);
    assert_eq!(recv_batch(&mut link).imu.time_us, IMU_PERIOD_US);
    // (d) closing without POWEROFF: exit 3.
    drop(link);
    assert_eq!(sitl.exit_code(Duration::from_secs(5)), 3);
    let err = sitl.stderr();
    assert!(
        err.contains("sitl: autopilot link closed without shutdown at t = 0.002"),
        "{err}"
    );
    assert!(!err.contains("listening"), "--quiet: {err}");
}

#[test]
fn tcp_port_is_link_base_plus_instance() {
    // A private port base (from our pid) so parallel runs don't collide; the
    // [autopilot] table is someone else's and must be accepted as is.
    let base = 20_000 + (std::process::id() % 20_000) as u16;
    let cfg = scratch("cfg.toml");
    std::fs::write(
        &cfg,
        format!(
            "[link]\ntcp_port_base = {base}\n[autopilot]\nwhatever = {{ a = 1 }}\n[sim.sensors]\nnoise = false\n"
        ),
    )
    .unwrap();
    let cfg_s = cfg.display().to_string();
    let mut sitl = Sitl::spawn(&["--config", &cfg_s, "--instance", "7", "--start", "1,-2,0.5"]);
    let ep: Endpoint = format!("tcp:127.0.0.1:{}", base + 7).parse().unwrap();
    let mut link = connect(&ep);
    let b = recv_batch(&mut link);
    assert_eq!(b.imu.time_us, 0);
    // --start: on the floor at (1, -2) (HIL_STATE_QUATERNION carries lat/lon
    // to 1e-7 deg ≈ 1 cm), heading 0.5 rad; exact sensors (noise off).
    let p = b.truth.pos_m;
    assert!((p.x - 1.0).abs() < 0.02 && (p.y + 2.0).abs() < 0.02 && p.z.abs() < 0.01);
    let m = b.mocap.unwrap();
    assert!((m.pos_m - qball::Vec3::new(1.0, -2.0, 0.0)).norm() < 1e-5);
    let yaw = m.rot[(1, 0)].atan2(m.rot[(0, 0)]);
    assert!((yaw - 0.5).abs() < 1e-5, "{yaw}");
    send_poweroff(&mut link);
    assert_eq!(sitl.exit_code(Duration::from_secs(5)), 0);
    let err = sitl.stderr();
    assert!(
        err.contains(&format!(
            "listening on tcp:127.0.0.1:{} (instance 7",
            base + 7
        )),
        "{err}"
    );
    let _ = std::fs::remove_file(&cfg);
}

#[test]
fn exits_4_when_the_parent_pid_is_not_our_parent() {
    // (e) Our real parent is this test process, never pid 1: the check fails
    // at once, both while waiting for a connection and while waiting for a command.
    let (mut waiting, _) = Sitl::spawn_unix(&["--parent-pid", "1"]);
    let t0 = Instant::now();
    assert_eq!(waiting.exit_code(Duration::from_secs(3)), 4);
    assert!(t0.elapsed() < Duration::from_secs(2), "{:?}", t0.elapsed());
    assert!(waiting.stderr().contains("parent process 1 is gone"));

    // Connected: the 100 ms read timeout notices it within a second.
    let me = std::process::id().to_string();
    let (mut ok, ep) = Sitl::spawn_unix(&["--parent-pid", &me]);
    let mut link = connect(&ep);
    recv_batch(&mut link);
    std::thread::sleep(Duration::from_millis(300));
    assert!(ok.wait_for(Duration::ZERO).is_none(), "the parent is alive");
    send_poweroff(&mut link);
    assert_eq!(ok.exit_code(Duration::from_secs(5)), 0);
}

#[test]
fn unknown_config_key_is_named() {
    // (f)
    let cfg = scratch("bad.toml");
    std::fs::write(&cfg, "[sim]\nphysics_rate_hz = 1000.0\nbogus_gain = 3\n").unwrap();
    let cfg_s = cfg.display().to_string();
    let mut sitl = Sitl::spawn(&["--config", &cfg_s, "--listen", "unix:/nonexistent/x.sock"]);
    let code = sitl.exit_code(Duration::from_secs(5));
    let err = sitl.stderr();
    assert_ne!(code, 0);
    assert!(err.contains("bogus_gain"), "{err}");
    // An unknown top-level table too; `config` validates the same way.
    std::fs::write(&cfg, "[simulator]\nx = 1\n").unwrap();
    let mut sitl = Sitl::spawn(&["config", "--config", &cfg_s]);
    assert_eq!(sitl.exit_code(Duration::from_secs(5)), 2);
    assert!(sitl.stderr().contains("simulator"));
    let _ = std::fs::remove_file(&cfg);
}

#[test]
fn signals_flush_and_exit_130_143_and_mismatches_are_counted() {
    for (sig, code) in [("-TERM", 143), ("-INT", 130)] {
        let (mut sitl, ep) = Sitl::spawn_unix(&[]);
        let mut link = connect(&ep);
        recv_batch(&mut link);
        // A command stamped with the wrong time: applied, counted, warned once.
        send_cmd(&mut link, 12_345, 0.0, true);
        assert_eq!(recv_batch(&mut link).imu.time_us, IMU_PERIOD_US);
        send_cmd(&mut link, 99, 0.0, true);
        assert_eq!(recv_batch(&mut link).imu.time_us, 2 * IMU_PERIOD_US);
        sitl.signal(sig);
        assert_eq!(sitl.exit_code(Duration::from_secs(3)), code, "{sig}");
        let err = sitl.stderr();
        assert_eq!(err.matches("(lockstep mismatch;").count(), 1, "{err}");
        assert!(
            err.contains("2 steps") && err.contains("2 lockstep mismatches"),
            "{err}"
        );
    }
}

#[test]
fn speed_1_paces_to_real_time_and_max_is_fast() {
    let run = |speed: &str, steps: u64| {
        let (mut sitl, ep) = Sitl::spawn_unix(&["--speed", speed, "--quiet"]);
        let mut link = connect(&ep);
        let mut t = recv_batch(&mut link).imu.time_us;
        let t0 = Instant::now();
        for _ in 0..steps {
            send_cmd(&mut link, t, hover_frac(), true);
            t = recv_batch(&mut link).imu.time_us;
        }
        let wall = t0.elapsed();
        let hwm = vm_hwm_kb(sitl.pid());
        send_poweroff(&mut link);
        assert_eq!(sitl.exit_code(Duration::from_secs(5)), 0);
        (wall, hwm)
    };
    // 100 steps = 0.2 s of simulated time: at 1× it takes at least ~0.2 s.
    let (wall, _) = run("1", 100);
    assert!(wall >= Duration::from_millis(190), "{wall:?}");
    let steps = 5_000;
    let (wall, hwm) = run("max", steps);
    let rate = steps as f64 / wall.as_secs_f64();
    eprintln!(
        "--speed max: {steps} steps in {wall:?} = {rate:.0} steps/s ({:.0}x real time); sitl VmHWM {hwm:?} kB",
        rate * IMU_PERIOD_US as f64 * 1e-6
    );
    assert!(rate > 500.0, "{rate} steps/s");
}

#[test]
fn other_messages_are_ignored_and_a_bad_actuator_message_still_steps() {
    let (mut sitl, ep) = Sitl::spawn_unix(&[]);
    let mut link = connect(&ep);
    recv_batch(&mut link);
    // A heartbeat (ACTIVE) is counted and ignored: no step.
    link.send(&encode_heartbeat(4)).unwrap();
    link.flush().unwrap();
    link.set_read_timeout(Some(Duration::from_millis(150)))
        .unwrap();
    assert!(matches!(link.recv(), Err(LinkError::Timeout)));
    link.set_read_timeout(Some(Duration::from_secs(10)))
        .unwrap();
    // controls out of [0, 1]: undecodable, counted, but it is this step's
    // command (clamped), so the lockstep goes on.
    send_cmd(&mut link, 0, 2.0, true);
    assert_eq!(recv_batch(&mut link).imu.time_us, IMU_PERIOD_US);
    send_poweroff(&mut link);
    assert_eq!(sitl.exit_code(Duration::from_secs(5)), 0);
    let err = sitl.stderr();
    assert!(err.contains("1 undecodable, 1 ignored"), "{err}");
}

/// One step's messages in order, any of truth and mocap possibly missing (faults).
fn recv_lossy_batch(link: &mut Link) -> (Option<TruthMsg>, Option<MocapMsg>, ImuMsg) {
    let origin = GeoOrigin::default();
    let (mut truth, mut mocap) = (None, None);
    loop {
        let (_, msg) = link.recv().expect("recv from sitl");
        match decode(&msg, &origin).expect("decode") {
            HilMsg::Truth(t) => {
                assert!(truth.is_none() && mocap.is_none(), "truth comes first");
                truth = Some(t);
            }
            HilMsg::Mocap(m) => {
                assert!(mocap.is_none(), "one mocap per batch");
                mocap = Some(m);
            }
            HilMsg::Imu(imu) => return (truth, mocap, imu),
            other => panic!("unexpected message {other:?}"),
        }
    }
}

#[test]
fn faults_act_on_the_link_and_the_imu_always_closes_the_batch() {
    // Dropout [50, 100) ms, 4 ms latency (2 steps), every truth message lost.
    let cfg = scratch("faults.toml");
    std::fs::write(
        &cfg,
        "[sim.faults]\nmocap_dropout_start_s = 0.05\nmocap_dropout_duration_s = 0.05\nmocap_latency_s = 0.004\ntruth_loss_prob = 1.0\n",
    )
    .unwrap();
    let cfg_s = cfg.display().to_string();
    let dir = scratch("fault-logs");
    let dir_s = dir.display().to_string();
    let (mut sitl, ep) = Sitl::spawn_unix(&["--config", &cfg_s, "--log-dir", &dir_s]);
    let mut link = connect(&ep);
    let mut stamps = Vec::new();
    let (truth, mocap, imu) = recv_lossy_batch(&mut link);
    assert_eq!(
        (truth.is_none(), mocap.is_none(), imu.time_us),
        (true, true, 0)
    );
    let mut t = 0;
    for k in 1..=100u64 {
        send_cmd(&mut link, t, 0.0, false);
        let (truth, mocap, imu) = recv_lossy_batch(&mut link);
        assert_eq!(imu.time_us, k * IMU_PERIOD_US, "the IMU sample every step");
        assert!(truth.is_none(), "truth_loss_prob = 1");
        if let Some(m) = mocap {
            // Measurement stamp, delivered 2 steps later, never in the window.
            assert_eq!(m.time_us + 2 * IMU_PERIOD_US, imu.time_us);
            assert!(!(50_000..100_000).contains(&imu.time_us), "{}", imu.time_us);
            stamps.push(m.time_us / 1000);
        }
        t = imu.time_us;
    }
    // Measured 0..=190 ms (200 ms is still in flight); 50..=90 ms fall due in the window.
    assert_eq!(
        stamps,
        [0, 10, 20, 30, 40, 100, 110, 120, 130, 140, 150, 160, 170, 180, 190]
    );
    send_poweroff(&mut link);
    assert_eq!(sitl.exit_code(Duration::from_secs(5)), 0);
    let err = sitl.stderr();
    assert!(
        err.contains("sitl: fault injection: mocap dropout from 0.05 s for 0.05 s, mocap latency 0.004 s, truth loss 1"),
        "{err}"
    );
    assert!(
        err.contains("sitl: faults: mocap 15 delivered, 0 lost, 5 in dropout; truth 101 lost"),
        "{err}"
    );
    // truth.csv still has every step: the loss is on the link only.
    let text = std::fs::read_to_string(dir.join("truth.csv")).unwrap();
    assert_eq!(text.lines().count(), 1 + 101);
    let _ = std::fs::remove_dir_all(&dir);
    let _ = std::fs::remove_file(&cfg);
}

#[test]
fn config_print_shows_the_fault_table_and_bad_values_exit_2() {
    let out = Command::new(env!("CARGO_BIN_EXE_sitl"))
        .args(["config", "--print"])
        .output()
        .expect("run sitl config --print");
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    for line in [
        "[sim.faults]",
        "mocap_dropout_duration_s = inf",
        "mocap_latency_s = 0.0",
        "mocap_loss_prob = 0.0",
        "truth_loss_prob = 0.0",
        "# mocap_dropout_start_s = ",
        "# weak_rotor = { index = 1, factor = 0.5, start_s = 0.0 }",
    ] {
        assert!(text.contains(line), "{line:?} missing:\n{text}");
    }
    let cfg = scratch("bad-faults.toml");
    std::fs::write(&cfg, "[sim.faults.weak_rotor]\nindex = 1\nfactor = 2.0\n").unwrap();
    let cfg_s = cfg.display().to_string();
    let mut sitl = Sitl::spawn(&["config", "--config", &cfg_s]);
    assert_eq!(sitl.exit_code(Duration::from_secs(5)), 2);
    let err = sitl.stderr();
    assert!(
        err.contains("sim.faults.weak_rotor.factor: must be in [0, 1] (got 2)"),
        "{err}"
    );
    let _ = std::fs::remove_file(&cfg);
}
