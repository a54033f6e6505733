//! Signs on the wire: fly the real `sitl` with the real pilot over the HIL link,
//! hover at 1 m and step the heading by +0.5 rad (counter-clockwise seen from
//! above in the paper's z-up frame), and read the raw MAVLink fields: NED/FRD.

use autopilot::config::Config;
use autopilot::pilot::Pilot;
use mission::FlatOutput;
use qball::Vec3;
use simlink::common::MavMessage;
use simlink::hil::{self, ActuatorMsg, HilMsg};
use simlink::transport::{Endpoint, Link};
use std::process::{Child, Command};
use std::time::Duration;

struct Guard(Child);
impl Drop for Guard {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

#[test]
fn hover_and_yaw_step_have_ned_frd_signs_on_the_wire() {
    let sitl = std::path::PathBuf::from(env!("CARGO_BIN_EXE_autopilot")).with_file_name("sitl");
    assert!(sitl.is_file(), "build the workspace first (sitl missing)");
    let sock = std::env::temp_dir().join(format!("qball-wire-{}.sock", std::process::id()));
    let ep = format!("unix:{}", sock.display());
    let logs = std::env::temp_dir().join(format!("qball-wire-logs-{}", std::process::id()));
    let _child = Guard(
        Command::new(&sitl)
            .args([
                "--listen",
                &ep,
                "--log-dir",
                &logs.display().to_string(),
                "--quiet",
            ])
            .spawn()
            .expect("sitl"),
    );
    let endpoint: Endpoint = ep.parse().expect("endpoint");
    let mut link = Link::connect(&endpoint, Duration::from_secs(5)).expect("connect");
    link.set_read_timeout(Some(Duration::from_secs(5)))
        .expect("timeout");
    let cfg = Config::default();
    let mut pilot = Pilot::new(&cfg.autopilot);
    let origin = simlink::frames::GeoOrigin::default();
    let f_max = cfg.sim.vehicle.rotor_max_n;
    let (mut acc_z_frd, mut gyro_z_frd_peak, mut yaw_ned, mut odo_z_ned) =
        (0.0f32, 0.0f32, 0.0f64, 0.0f32);
    let mut prev = None;
    let (mut ctrl_sum, mut ctrl_n) = (0.0f32, 0.0f32);
    for _step in 0..(12 * 500) {
        // One batch; inspect the raw fields as they came off the wire.
        let imu = loop {
            let (_, msg) = link.recv().expect("sim alive");
            match &msg {
                MavMessage::HIL_SENSOR(s) => {
                    acc_z_frd = s.zacc;
                    gyro_z_frd_peak = if s.zgyro.abs() > gyro_z_frd_peak.abs() {
                        s.zgyro
                    } else {
                        gyro_z_frd_peak
                    };
                }
                MavMessage::HIL_STATE_QUATERNION(s) => {
                    let [w, x, y, z] = s.attitude_quaternion.map(f64::from);
                    yaw_ned = (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z));
                }
                MavMessage::ODOMETRY(o) => odo_z_ned = o.z,
                _ => {}
            }
            match hil::decode(&msg, &origin).expect("valid") {
                HilMsg::Imu(m) => break m,
                HilMsg::Mocap(m) => pilot.on_mocap(m.time_us, m.pos_m, m.vel_mps, m.rot),
                _ => {}
            }
        };
        let t = imu.time_us;
        pilot.on_imu(t, imu.gyro_radps, imu.accel_mps2);
        let t_s = t as f64 * 1e-6;
        // Climb gently to 1 m, hover, then step the heading at 8 s.
        let z = (t_s / 4.0).min(1.0);
        let yaw = if t_s >= 8.0 { 0.5 } else { 0.0 };
        if t_s < 0.3 {
            pilot.reset_controller();
        }
        if t_s < 8.0 {
            gyro_z_frd_peak = 0.0;
        }
        let dt = prev.map_or(0.002, |p| (t - p) as f64 * 1e-6);
        prev = Some(t);
        let out = pilot.control(t, &FlatOutput::hold(Vec3::new(0.0, 0.0, z), yaw), true, dt);
        let act = ActuatorMsg {
            time_us: t,
            rotor_frac: out.rotor_cmd_n.map(|f| (f / f_max).clamp(0.0, 1.0)),
            armed: true,
            lockstep: true,
        };
        let wire = hil::encode_actuators(&act);
        if let MavMessage::HIL_ACTUATOR_CONTROLS(a) = &wire {
            if (6.0..7.9).contains(&t_s) {
                ctrl_sum += a.controls[..4].iter().sum::<f32>() / 4.0;
                ctrl_n += 1.0;
            }
        }
        link.send(&wire).expect("send");
        link.flush().expect("flush");
        if (7.9..7.91).contains(&t_s) {
            // Hovering at 1 m: NED z is −1, FRD specific force is −g along z, mean rotor command at hover.
            assert!(
                (odo_z_ned + 1.0).abs() < 0.05,
                "ODOMETRY z = {odo_z_ned} (NED, expected ≈ −1)"
            );
            assert!(
                (acc_z_frd + 9.81).abs() < 0.5,
                "HIL_SENSOR zacc = {acc_z_frd} (FRD, expected ≈ −9.81)"
            );
            let hover = (cfg.sim.actual.true_mass_kg * 9.81 / 4.0 / f_max) as f32;
            // The mean command over 2 s of hover (the offset CoM makes the four
            // unequal, the sensor noise makes each tick's differ).
            let ctrl = ctrl_sum / ctrl_n.max(1.0);
            assert!(
                (ctrl - hover).abs() < 0.05,
                "mean control = {ctrl}, hover fraction {hover}"
            );
            assert!(yaw_ned.abs() < 0.02, "heading 0: NED yaw {yaw_ned}");
        }
    }
    // After the +0.5 rad (counter-clockwise, z-up) step: NED yaw is −0.5 and the
    // FRD z gyro was negative while turning.
    assert!(
        (yaw_ned + 0.5).abs() < 0.03,
        "NED yaw after the step: {yaw_ned}"
    );
    assert!(
        gyro_z_frd_peak < -0.1,
        "FRD z rate while turning: {gyro_z_frd_peak}"
    );
    let _ = lockstep_poweroff(&mut link);
}

fn lockstep_poweroff(link: &mut Link) -> std::io::Result<()> {
    link.send(&hil::encode_heartbeat(7))?;
    link.flush()
}
