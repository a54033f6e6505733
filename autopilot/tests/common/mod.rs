//! An in-test ground station: spawns `autopilot sitl` with a UDP link to a
//! socket the test owns, and speaks MAVLink 2 to it with the `mavlink` crate.
//! Shared by the ground-station integration tests (`mod common;`).

#![allow(dead_code)] // each test file uses a different part of it

use mavlink::dialects::common::*;
use mavlink::{MavHeader, Message, MessageData};
use std::net::{SocketAddr, UdpSocket};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

pub fn autopilot_bin() -> PathBuf {
    PathBuf::from(env!("CARGO_BIN_EXE_autopilot"))
}

pub fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

pub fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("qball-gcs-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("scratch dir");
    d
}

/// How to start the vehicle.
pub struct VehicleOpts {
    pub speed: &'static str,
    pub instance: u16,
    pub extra: Vec<String>,
}

impl Default for VehicleOpts {
    fn default() -> Self {
        Self {
            speed: "1",
            instance: 0,
            extra: Vec::new(),
        }
    }
}

/// The vehicle process and a ground-station socket talking to it.
pub struct Gcs {
    pub child: Option<Child>,
    pub sock: UdpSocket,
    /// The vehicle's address (learned from its first packet).
    pub vehicle: Option<SocketAddr>,
    pub logs: PathBuf,
    pub tcp_port: u16,
    seq: u8,
    /// Everything received, in order (tests search it).
    pub rx: Vec<MavMessage>,
    pub system_id: u8,
}

impl Drop for Gcs {
    fn drop(&mut self) {
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// A free TCP port (bound and released; racy only against other processes).
pub fn free_tcp_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .expect("a free port")
}

impl Gcs {
    /// Starts `autopilot sitl` sending to a fresh local UDP socket, and waits
    /// for its first heartbeat.
    pub fn start(name: &str, opts: VehicleOpts) -> Gcs {
        let sock = UdpSocket::bind("127.0.0.1:0").expect("udp");
        sock.set_read_timeout(Some(Duration::from_millis(20)))
            .expect("timeout");
        let port = sock.local_addr().expect("addr").port();
        let logs = scratch(name);
        let tcp_port = free_tcp_port();
        let child = Command::new(autopilot_bin())
            .args(["sitl", "--speed", opts.speed, "--seed", "7"])
            .args(["--instance", &opts.instance.to_string()])
            .args(["--gcs", &format!("udpout:127.0.0.1:{port}")])
            .args(["--tcp", &tcp_port.to_string()])
            .args(["--log-root", &logs.display().to_string()])
            .args(["--param-file", &logs.join("params.txt").display().to_string()])
            .args(&opts.extra)
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .expect("autopilot starts");
        let mut g = Gcs {
            child: Some(child),
            sock,
            vehicle: None,
            logs,
            tcp_port,
            seq: 0,
            rx: Vec::new(),
            system_id: 1 + opts.instance as u8,
        };
        g.wait_for(Duration::from_secs(20), |m| matches!(m, MavMessage::HEARTBEAT(_)))
            .expect("first heartbeat");
        g
    }

    /// Sends one message as a ground station (system 255, component 190).
    pub fn send(&mut self, msg: &MavMessage) {
        let h = MavHeader {
            system_id: 255,
            component_id: 190,
            sequence: self.seq,
        };
        self.seq = self.seq.wrapping_add(1);
        let mut buf = Vec::new();
        mavlink::write_v2_msg(&mut buf, h, msg).expect("encode");
        self.send_bytes(&buf);
    }

    pub fn send_bytes(&mut self, bytes: &[u8]) {
        let to = self.vehicle.expect("vehicle address known");
        self.sock.send_to(bytes, to).expect("send");
    }

    /// Receives for up to `dt`, appending to `rx`; returns what arrived.
    pub fn pump(&mut self, dt: Duration) -> Vec<MavMessage> {
        let end = Instant::now() + dt;
        let mut got = Vec::new();
        let mut buf = [0u8; 2048];
        while Instant::now() < end {
            match self.sock.recv_from(&mut buf) {
                Ok((n, from)) => {
                    self.vehicle.get_or_insert(from);
                    let mut r = mavlink::MavlinkReader::new(&buf[..n]);
                    while let Ok((h, m)) = r.read_any_message::<MavMessage>() {
                        if h.system_id == u32::from(self.system_id) {
                            got.push(m);
                        }
                    }
                }
                Err(_) => continue,
            }
        }
        self.rx.extend(got.iter().cloned());
        got
    }

    /// Waits for the first message satisfying `f`.
    pub fn wait_for(
        &mut self,
        timeout: Duration,
        mut f: impl FnMut(&MavMessage) -> bool,
    ) -> Option<MavMessage> {
        let end = Instant::now() + timeout;
        let mut buf = [0u8; 2048];
        while Instant::now() < end {
            if let Ok((n, from)) = self.sock.recv_from(&mut buf) {
                self.vehicle.get_or_insert(from);
                let mut r = mavlink::MavlinkReader::new(&buf[..n]);
                while let Ok((h, m)) = r.read_any_message::<MavMessage>() {
                    if h.system_id != u32::from(self.system_id) {
                        continue;
                    }
                    self.rx.push(m.clone());
                    if f(&m) {
                        return Some(m);
                    }
                }
            }
        }
        None
    }

    /// Sends COMMAND_LONG and returns the ACK's result (None: no ACK in 3 s).
    pub fn command(&mut self, cmd: MavCmd, p: [f32; 7]) -> Option<MavResult> {
        self.command_to(cmd, p, self.system_id, 1, 0)
    }

    pub fn command_to(
        &mut self,
        cmd: MavCmd,
        p: [f32; 7],
        target_system: u8,
        target_component: u8,
        confirmation: u8,
    ) -> Option<MavResult> {
        self.send(&MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            param1: p[0],
            param2: p[1],
            param3: p[2],
            param4: p[3],
            param5: p[4],
            param6: p[5],
            param7: p[6],
            command: cmd,
            target_system,
            target_component,
            confirmation,
        }));
        self.ack_for(cmd, Duration::from_secs(3))
    }

    pub fn ack_for(&mut self, cmd: MavCmd, timeout: Duration) -> Option<MavResult> {
        match self.wait_for(timeout, |m| {
            matches!(m, MavMessage::COMMAND_ACK(a) if a.command == cmd)
        }) {
            Some(MavMessage::COMMAND_ACK(a)) => Some(a.result),
            _ => None,
        }
    }

    pub fn arm(&mut self) -> Option<MavResult> {
        self.command(
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        )
    }

    /// Take-off with param 7 NaN (MIS_TAKEOFF_ALT), as MAVSDK sends it.
    pub fn takeoff_default(&mut self) -> Option<MavResult> {
        let n = f32::NAN;
        self.command(MavCmd::MAV_CMD_NAV_TAKEOFF, [n, n, n, n, n, n, n])
    }

    /// DO_SET_MODE with PX4's custom mode (main, sub).
    pub fn set_mode(&mut self, main: u8, sub: u8) -> Option<MavResult> {
        self.command(
            MavCmd::MAV_CMD_DO_SET_MODE,
            [1.0, f32::from(main), f32::from(sub), 0.0, 0.0, 0.0, 0.0],
        )
    }

    /// The latest LOCAL_POSITION_NED (waits up to 2 s for a fresh one).
    pub fn local_position(&mut self) -> Option<LOCAL_POSITION_NED_DATA> {
        match self.wait_for(Duration::from_secs(2), |m| {
            matches!(m, MavMessage::LOCAL_POSITION_NED(_))
        }) {
            Some(MavMessage::LOCAL_POSITION_NED(p)) => Some(p),
            _ => None,
        }
    }

    pub fn heartbeat(&mut self) -> Option<HEARTBEAT_DATA> {
        match self.wait_for(Duration::from_secs(3), |m| matches!(m, MavMessage::HEARTBEAT(_))) {
            Some(MavMessage::HEARTBEAT(h)) => Some(h),
            _ => None,
        }
    }

    pub fn armed(&mut self) -> Option<bool> {
        self.heartbeat()
            .map(|h| h.base_mode.contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED))
    }

    /// Waits until EXTENDED_SYS_STATE says `state`.
    pub fn wait_landed_state(&mut self, state: MavLandedState, timeout: Duration) -> bool {
        self.wait_for(timeout, |m| {
            matches!(m, MavMessage::EXTENDED_SYS_STATE(e) if e.landed_state == state)
        })
        .is_some()
    }

    /// STATUSTEXTs received so far, as strings.
    pub fn texts(&self) -> Vec<String> {
        self.rx
            .iter()
            .filter_map(|m| match m {
                MavMessage::STATUSTEXT(s) => Some(s.text.to_str().unwrap_or("").to_string()),
                _ => None,
            })
            .collect()
    }

    /// Stops the vehicle with SIGINT and returns its exit code and stderr.
    pub fn stop(&mut self) -> (Option<i32>, String) {
        let Some(mut c) = self.child.take() else {
            return (None, String::new());
        };
        let _ = Command::new("kill")
            .args(["-INT", &c.id().to_string()])
            .status();
        let end = Instant::now() + Duration::from_secs(10);
        let status = loop {
            if let Ok(Some(s)) = c.try_wait() {
                break Some(s);
            }
            if Instant::now() > end {
                let _ = c.kill();
                break c.wait().ok();
            }
            std::thread::sleep(Duration::from_millis(20));
        };
        let mut err = String::new();
        if let Some(mut e) = c.stderr.take() {
            use std::io::Read;
            let _ = e.read_to_string(&mut err);
        }
        (status.and_then(|s| s.code()), err)
    }

    /// The run's log folder (the one folder under the log root).
    pub fn log_dir(&self) -> Option<PathBuf> {
        first_dir(&self.logs)
    }
}

fn first_dir(root: &Path) -> Option<PathBuf> {
    std::fs::read_dir(root)
        .ok()?
        .filter_map(|e| e.ok())
        .map(|e| e.path())
        .find(|p| p.is_dir())
}

/// The message id of a message (for REQUEST_MESSAGE).
pub fn id_of<M: MessageData>() -> f32 {
    M::ID as f32
}

/// Message name (for assertion messages).
pub fn name(m: &MavMessage) -> &'static str {
    m.message_name()
}
