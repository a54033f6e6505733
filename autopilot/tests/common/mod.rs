//! An in-test ground station: spawns `autopilot sitl` with a UDP link to a
//! socket the test owns, and speaks MAVLink 2 to it with the `mavlink` crate.
//! Shared by the ground-station integration tests (`mod common;`).

#![allow(dead_code)] // each test file uses a different part of it

pub mod flavour;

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
        Gcs::start_in(scratch(name), opts)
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
        match self.wait_for(
            timeout,
            |m| matches!(m, MavMessage::COMMAND_ACK(a) if a.command == cmd),
        ) {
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
        match self.wait_for(Duration::from_secs(3), |m| {
            matches!(m, MavMessage::HEARTBEAT(_))
        }) {
            Some(MavMessage::HEARTBEAT(h)) => Some(h),
            _ => None,
        }
    }

    pub fn armed(&mut self) -> Option<bool> {
        self.heartbeat().map(|h| {
            h.base_mode
                .contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED)
        })
    }

    /// Waits until EXTENDED_SYS_STATE says `state`.
    pub fn wait_landed_state(&mut self, state: MavLandedState, timeout: Duration) -> bool {
        self.wait_for(
            timeout,
            |m| matches!(m, MavMessage::EXTENDED_SYS_STATE(e) if e.landed_state == state),
        )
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

// ---------------------------------------------------------------------------
// Off-board and mission-protocol helpers (gcs_offboard.rs, gcs_missions.rs).

/// SET_POSITION_TARGET_LOCAL_NED type masks (bits set = ignored).
pub mod type_mask {
    /// Position only: velocity, acceleration, yaw and yaw rate ignored.
    pub const POSITION: u16 = 0b1101_1111_1000;
    /// Velocity only.
    pub const VELOCITY: u16 = 0b1101_1100_0111;
    /// Acceleration only.
    pub const ACCELERATION: u16 = 0b1100_0011_1111;
    /// Position and velocity (acceleration, yaw and yaw rate ignored).
    pub const POSITION_VELOCITY: u16 = 0b1101_1100_0000;
    /// Bit 10: yaw ignored; bit 11: yaw rate ignored.
    pub const YAW_IGNORE: u16 = 1 << 10;
    pub const YAW_RATE_IGNORE: u16 = 1 << 11;
}

/// One off-board set-point (NED, as on the wire); NaN fields are sent as
/// NaN, masking is the caller's `mask`.
#[derive(Debug, Clone, Copy)]
pub struct Setpoint {
    pub frame: MavFrame,
    pub mask: u16,
    pub pos: [f32; 3],
    pub vel: [f32; 3],
    pub acc: [f32; 3],
    pub yaw: f32,
    pub yaw_rate: f32,
}

impl Setpoint {
    /// Position only, LOCAL_NED.
    pub fn position(pos: [f32; 3]) -> Self {
        Self {
            frame: MavFrame::MAV_FRAME_LOCAL_NED,
            mask: type_mask::POSITION,
            pos,
            vel: [0.0; 3],
            acc: [0.0; 3],
            yaw: 0.0,
            yaw_rate: 0.0,
        }
    }

    /// Velocity only, LOCAL_NED.
    pub fn velocity(vel: [f32; 3]) -> Self {
        Self {
            mask: type_mask::VELOCITY,
            vel,
            ..Self::position([0.0; 3])
        }
    }

    /// Acceleration only, LOCAL_NED.
    pub fn acceleration(acc: [f32; 3]) -> Self {
        Self {
            mask: type_mask::ACCELERATION,
            acc,
            ..Self::position([0.0; 3])
        }
    }

    pub fn in_frame(self, frame: MavFrame) -> Self {
        Self { frame, ..self }
    }

    /// Also command the yaw (NED, rad): clears the yaw-ignore bit.
    pub fn with_yaw(self, yaw: f32) -> Self {
        Self {
            yaw,
            mask: self.mask & !type_mask::YAW_IGNORE,
            ..self
        }
    }

    /// Command the yaw rate only (NED, rad/s): yaw ignored, yaw rate kept.
    pub fn with_yaw_rate(self, yaw_rate: f32) -> Self {
        Self {
            yaw_rate,
            mask: (self.mask | type_mask::YAW_IGNORE) & !type_mask::YAW_RATE_IGNORE,
            ..self
        }
    }

    pub fn message(&self, target_system: u8) -> MavMessage {
        MavMessage::SET_POSITION_TARGET_LOCAL_NED(SET_POSITION_TARGET_LOCAL_NED_DATA {
            time_boot_ms: 0,
            x: self.pos[0],
            y: self.pos[1],
            z: self.pos[2],
            vx: self.vel[0],
            vy: self.vel[1],
            vz: self.vel[2],
            afx: self.acc[0],
            afy: self.acc[1],
            afz: self.acc[2],
            yaw: self.yaw,
            yaw_rate: self.yaw_rate,
            type_mask: PositionTargetTypemask::from_bits_truncate(self.mask),
            target_system,
            target_component: 1,
            coordinate_frame: self.frame,
        })
    }
}

/// The vehicle's clock in a message, if it carries one.
pub fn time_boot_ms(m: &MavMessage) -> Option<u32> {
    match m {
        MavMessage::ATTITUDE(a) => Some(a.time_boot_ms),
        MavMessage::ATTITUDE_QUATERNION(a) => Some(a.time_boot_ms),
        MavMessage::LOCAL_POSITION_NED(p) => Some(p.time_boot_ms),
        MavMessage::GLOBAL_POSITION_INT(p) => Some(p.time_boot_ms),
        MavMessage::POSITION_TARGET_LOCAL_NED(p) => Some(p.time_boot_ms),
        _ => None,
    }
}

/// What a mission upload saw.
#[derive(Debug, Clone, Default)]
pub struct Upload {
    /// The seq of every MISSION_REQUEST_INT (or MISSION_REQUEST), in order.
    pub requests: Vec<u16>,
    /// Wall time of each request since MISSION_COUNT went out, s.
    pub request_times_s: Vec<f64>,
    /// How many of the requests were the legacy MISSION_REQUEST.
    pub legacy_requests: usize,
    /// The final MISSION_ACK (None: none within the timeout).
    pub ack: Option<MISSION_ACK_DATA>,
}

impl Upload {
    pub fn result(&self) -> Option<MavMissionResult> {
        self.ack.as_ref().map(|a| a.mavtype)
    }
}

impl Gcs {
    /// STATUSTEXTs received so far with their chunks joined (MAVLink 2 splits
    /// a text over 50 characters into chunks sharing an `id`), in order.
    pub fn full_texts(&self) -> Vec<String> {
        let mut out: Vec<String> = Vec::new();
        let mut open: Option<u16> = None;
        for m in &self.rx {
            let MavMessage::STATUSTEXT(s) = m else {
                continue;
            };
            let t = s.text.to_str().unwrap_or("");
            match open {
                Some(id) if s.id == id && s.chunk_seq > 0 => {
                    out.last_mut().expect("open text").push_str(t);
                }
                _ => out.push(t.to_string()),
            }
            open = (s.id != 0 && t.len() == 50).then_some(s.id);
        }
        out
    }

    /// MAV_CMD_SET_MESSAGE_INTERVAL for message `id` at `hz` (sim time).
    pub fn set_rate(&mut self, id: u32, hz: f32) -> Option<MavResult> {
        self.command(
            MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
            [id as f32, 1e6 / hz, 0.0, 0.0, 0.0, 0.0, 0.0],
        )
    }

    pub fn send_setpoint(&mut self, sp: &Setpoint) {
        let m = sp.message(self.system_id);
        self.send(&m);
    }

    /// Streams set-points at `hz` (wall clock) for `dur`, `f(elapsed_s)` giving
    /// each; receives in between. Returns what arrived meanwhile.
    pub fn stream(
        &mut self,
        dur: Duration,
        hz: f64,
        mut f: impl FnMut(f64) -> Setpoint,
    ) -> Vec<MavMessage> {
        let start = Instant::now();
        let period = Duration::from_secs_f64(1.0 / hz);
        let mut next = start;
        let mut got = Vec::new();
        while start.elapsed() < dur {
            let sp = f(start.elapsed().as_secs_f64());
            self.send_setpoint(&sp);
            next += period;
            let wait = next.saturating_duration_since(Instant::now());
            got.extend(self.pump(wait));
        }
        got
    }

    /// As [`stream`](Self::stream), but timed by the vehicle's clock (the
    /// time_boot_ms of its telemetry, to one telemetry period): runs until
    /// `dur` of simulation time has passed and gives `f` the simulation time
    /// since the start, s. Set-points still go out at `hz` of wall time.
    pub fn stream_sim(
        &mut self,
        dur: Duration,
        hz: f64,
        mut f: impl FnMut(f64) -> Setpoint,
    ) -> Vec<MavMessage> {
        let period = Duration::from_secs_f64(1.0 / hz);
        let mut got = Vec::new();
        let mut t0: Option<u32> = None;
        let mut now_ms: Option<u32> = None;
        let wall_limit = Instant::now() + dur * 10 + Duration::from_secs(10);
        let mut next = Instant::now();
        loop {
            let elapsed = match (t0, now_ms) {
                (Some(a), Some(b)) => f64::from(b.saturating_sub(a)) * 1e-3,
                _ => 0.0,
            };
            if elapsed >= dur.as_secs_f64() {
                return got;
            }
            assert!(Instant::now() < wall_limit, "no telemetry clock");
            let sp = f(elapsed);
            self.send_setpoint(&sp);
            next += period;
            let wait = next.saturating_duration_since(Instant::now());
            for m in self.pump(wait) {
                if let Some(t) = time_boot_ms(&m) {
                    t0.get_or_insert(t);
                    now_ms = Some(now_ms.map_or(t, |n| n.max(t)));
                }
                got.push(m);
            }
        }
    }

    /// Arms, takes off to MIS_TAKEOFF_ALT and waits for the hover (the
    /// take-off ends in AUTO.LOITER, armed). Panics with the reason otherwise.
    pub fn takeoff_and_hover(&mut self, timeout: Duration) {
        // Arming needs the position estimate (SYS_STATUS PREARM_CHECK health).
        let healthy = self.wait_for(Duration::from_secs(10), |m| {
            matches!(m, MavMessage::SYS_STATUS(s) if s
                .onboard_control_sensors_health
                .contains(MavSysStatusSensor::MAV_SYS_STATUS_PREARM_CHECK))
        });
        assert!(healthy.is_some(), "no position estimate");
        assert_eq!(
            self.arm(),
            Some(MavResult::MAV_RESULT_ACCEPTED),
            "arm; texts {:?}",
            self.full_texts()
        );
        assert_eq!(
            self.takeoff_default(),
            Some(MavResult::MAV_RESULT_ACCEPTED),
            "takeoff; texts {:?}",
            self.full_texts()
        );
        let loiter = (4 << 16) | (3 << 24); // AUTO.LOITER
        let hover = self.wait_for(timeout, |m| {
            matches!(m, MavMessage::HEARTBEAT(h) if h.custom_mode == loiter
                && h.base_mode.contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED))
        });
        assert!(
            hover.is_some(),
            "no hover (AUTO.LOITER) after the take-off; texts {:?}",
            self.full_texts()
        );
    }

    /// Uploads `items` (seq, frame, command, params, x, y, z as given; target
    /// ids filled in), answering each request with the item it names, and
    /// returns what the vehicle asked and answered.
    pub fn upload_mission(&mut self, items: &[MISSION_ITEM_INT_DATA]) -> Upload {
        self.upload_mission_with(items.len() as u16, |seq| {
            items.get(usize::from(seq)).cloned()
        })
    }

    /// As [`upload_mission`](Self::upload_mission) with MISSION_COUNT `count`
    /// and `answer(seq)` choosing what is sent for each request (None: send
    /// nothing). Gives up 12 s after the last message from the vehicle.
    #[allow(deprecated)] // MISSION_REQUEST: a legacy request is counted
    pub fn upload_mission_with(
        &mut self,
        count: u16,
        mut answer: impl FnMut(u16) -> Option<MISSION_ITEM_INT_DATA>,
    ) -> Upload {
        let start = Instant::now();
        self.send(&MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
            count,
            target_system: self.system_id,
            target_component: 1,
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
            opaque_id: 0,
        }));
        let mut up = Upload::default();
        loop {
            let m = self.wait_for(Duration::from_secs(12), |m| {
                matches!(
                    m,
                    MavMessage::MISSION_REQUEST_INT(_)
                        | MavMessage::MISSION_REQUEST(_)
                        | MavMessage::MISSION_ACK(_)
                )
            });
            let seq = match m {
                Some(MavMessage::MISSION_REQUEST_INT(r)) => r.seq,
                Some(MavMessage::MISSION_REQUEST(r)) => {
                    up.legacy_requests += 1;
                    r.seq
                }
                Some(MavMessage::MISSION_ACK(a)) => {
                    up.ack = Some(a);
                    return up;
                }
                _ => return up,
            };
            up.requests.push(seq);
            up.request_times_s.push(start.elapsed().as_secs_f64());
            if let Some(mut item) = answer(seq) {
                item.target_system = self.system_id;
                item.target_component = 1;
                self.send(&MavMessage::MISSION_ITEM_INT(item));
            }
        }
    }

    /// Downloads the mission: MISSION_REQUEST_LIST, then MISSION_REQUEST_INT
    /// for each item, then MISSION_ACK. Err says what did not come.
    pub fn download_mission(&mut self) -> Result<Vec<MISSION_ITEM_INT_DATA>, String> {
        let (s, c) = (self.system_id, 1);
        let mt = MavMissionType::MAV_MISSION_TYPE_MISSION;
        self.send(&MavMessage::MISSION_REQUEST_LIST(
            MISSION_REQUEST_LIST_DATA {
                target_system: s,
                target_component: c,
                mission_type: mt,
            },
        ));
        let count = match self.wait_for(Duration::from_secs(3), |m| {
            matches!(m, MavMessage::MISSION_COUNT(_))
        }) {
            Some(MavMessage::MISSION_COUNT(c)) => c.count,
            _ => return Err("no MISSION_COUNT".into()),
        };
        let mut items = Vec::new();
        for seq in 0..count {
            self.send(&MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
                seq,
                target_system: s,
                target_component: c,
                mission_type: mt,
            }));
            match self.wait_for(Duration::from_secs(3), |m| {
                matches!(m, MavMessage::MISSION_ITEM_INT(i) if i.seq == seq)
                    || matches!(m, MavMessage::MISSION_ACK(_))
            }) {
                Some(MavMessage::MISSION_ITEM_INT(i)) => items.push(i),
                other => return Err(format!("item {seq}: got {other:?}")),
            }
        }
        self.send(&MavMessage::MISSION_ACK(MISSION_ACK_DATA {
            target_system: s,
            target_component: c,
            mavtype: MavMissionResult::MAV_MISSION_ACCEPTED,
            mission_type: mt,
            opaque_id: 0,
        }));
        Ok(items)
    }

    /// MISSION_CLEAR_ALL and the MISSION_ACK result.
    pub fn clear_mission(&mut self) -> Option<MavMissionResult> {
        self.send(&MavMessage::MISSION_CLEAR_ALL(MISSION_CLEAR_ALL_DATA {
            target_system: self.system_id,
            target_component: 1,
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
        }));
        match self.wait_for(Duration::from_secs(3), |m| {
            matches!(m, MavMessage::MISSION_ACK(_))
        }) {
            Some(MavMessage::MISSION_ACK(a)) => Some(a.mavtype),
            _ => None,
        }
    }
}

// Helpers for gcs_commands.rs, gcs_params.rs and gcs_telemetry.rs.

/// The PX4 custom modes (main << 16 | sub << 24) the vehicle reports.
pub mod px4_mode {
    pub const POSCTL: u32 = 3 << 16;
    pub const OFFBOARD: u32 = 6 << 16;
    pub const TAKEOFF: u32 = (4 << 16) | (2 << 24);
    pub const LOITER: u32 = (4 << 16) | (3 << 24);
    pub const MISSION: u32 = (4 << 16) | (4 << 24);
    pub const RTL: u32 = (4 << 16) | (5 << 24);
    pub const LAND: u32 = (4 << 16) | (6 << 24);
}

impl Gcs {
    /// As [`Gcs::start`], but with the log root (and `params.txt` in it) at
    /// `logs`, which is kept as it is: a second vehicle started on the same
    /// folder reads the parameter file the first one saved.
    pub fn start_in(logs: PathBuf, opts: VehicleOpts) -> Gcs {
        std::fs::create_dir_all(&logs).expect("log root");
        let sock = UdpSocket::bind("127.0.0.1:0").expect("udp");
        sock.set_read_timeout(Some(Duration::from_millis(20)))
            .expect("timeout");
        let port = sock.local_addr().expect("addr").port();
        let tcp_port = free_tcp_port();
        let child = Command::new(autopilot_bin())
            .args(["sitl", "--speed", opts.speed, "--seed", "7"])
            .args(["--instance", &opts.instance.to_string()])
            .args(["--gcs", &format!("udpout:127.0.0.1:{port}")])
            .args(["--tcp", &tcp_port.to_string()])
            .args(["--log-root", &logs.display().to_string()])
            .args([
                "--param-file",
                &logs.join("params.txt").display().to_string(),
            ])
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
        if g.wait_for(Duration::from_secs(20), |m| {
            matches!(m, MavMessage::HEARTBEAT(_))
        })
        .is_none()
        {
            // Say why: the vehicle's exit status and stderr (a port in use,
            // a bad option) or that it is still running (a starved machine).
            let running = g
                .child
                .as_mut()
                .is_some_and(|c| matches!(c.try_wait(), Ok(None)));
            let (code, err) = g.stop();
            panic!(
                "no first heartbeat within 20 s (vehicle {}; exit {code:?}); stderr:\n{err}",
                if running { "still running" } else { "exited" }
            );
        }
        g
    }

    /// Sends a COMMAND_LONG without waiting for its ACK.
    pub fn send_command(
        &mut self,
        cmd: MavCmd,
        p: [f32; 7],
        target_system: u8,
        target_component: u8,
        confirmation: u8,
    ) {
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
    }

    /// Sends COMMAND_INT to us and returns the ACK's result (None: none in 3 s).
    pub fn command_int(
        &mut self,
        cmd: MavCmd,
        frame: MavFrame,
        p: [f32; 4],
        x: i32,
        y: i32,
        z: f32,
    ) -> Option<MavResult> {
        self.send(&MavMessage::COMMAND_INT(COMMAND_INT_DATA {
            param1: p[0],
            param2: p[1],
            param3: p[2],
            param4: p[3],
            x,
            y,
            z,
            command: cmd,
            target_system: self.system_id,
            target_component: 1,
            frame,
            current: 0,
            autocontinue: 0,
        }));
        self.ack_for(cmd, Duration::from_secs(3))
    }

    /// Waits until SYS_STATUS reports the position estimate healthy (the
    /// PREARM_CHECK health bit): arming needs it.
    pub fn wait_healthy(&mut self, timeout: Duration) -> bool {
        self.wait_for(timeout, |m| {
            matches!(m, MavMessage::SYS_STATUS(s) if s
                .onboard_control_sensors_health
                .contains(MavSysStatusSensor::MAV_SYS_STATUS_PREARM_CHECK))
        })
        .is_some()
    }

    /// Waits for a HEARTBEAT with this custom mode (and arming state, if given).
    pub fn wait_mode(&mut self, custom_mode: u32, armed: Option<bool>, timeout: Duration) -> bool {
        self.wait_for(timeout, |m| match m {
            MavMessage::HEARTBEAT(h) => {
                let a = h
                    .base_mode
                    .contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED);
                h.custom_mode == custom_mode && armed.is_none_or(|want| want == a)
            }
            _ => false,
        })
        .is_some()
    }

    /// Waits for a HEARTBEAT saying disarmed (or armed).
    pub fn wait_armed(&mut self, armed: bool, timeout: Duration) -> bool {
        self.wait_for(timeout, |m| {
            matches!(m, MavMessage::HEARTBEAT(h)
                if h.base_mode.contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED) == armed)
        })
        .is_some()
    }

    /// The next message of one kind, picked by `f` (None: none in `timeout`).
    pub fn next<T>(
        &mut self,
        timeout: Duration,
        mut f: impl FnMut(&MavMessage) -> Option<T>,
    ) -> Option<T> {
        let mut out = None;
        self.wait_for(timeout, |m| {
            out = f(m);
            out.is_some()
        });
        out
    }

    /// The LOCAL_POSITION_NED messages received over `dt`.
    pub fn positions_for(&mut self, dt: Duration) -> Vec<LOCAL_POSITION_NED_DATA> {
        self.pump(dt)
            .into_iter()
            .filter_map(|m| match m {
                MavMessage::LOCAL_POSITION_NED(p) => Some(p),
                _ => None,
            })
            .collect()
    }

    /// Waits until LOCAL_POSITION_NED's z has been within `tol` of `z` for
    /// `hold_ms` of simulation time (by its time_boot_ms); returns the
    /// samples of that stretch.
    pub fn wait_settled_z(
        &mut self,
        z: f32,
        tol: f32,
        hold_ms: u32,
        timeout: Duration,
    ) -> Option<Vec<LOCAL_POSITION_NED_DATA>> {
        let mut run: Vec<LOCAL_POSITION_NED_DATA> = Vec::new();
        let mut done = false;
        self.wait_for(timeout, |m| {
            if let MavMessage::LOCAL_POSITION_NED(p) = m {
                if (p.z - z).abs() <= tol {
                    run.push(p.clone());
                    done = p.time_boot_ms.saturating_sub(run[0].time_boot_ms) >= hold_ms;
                } else {
                    run.clear();
                }
            }
            done
        });
        done.then_some(run)
    }

    /// STATUSTEXTs received so far that contain `s`.
    pub fn texts_containing(&self, s: &str) -> Vec<String> {
        self.texts().into_iter().filter(|t| t.contains(s)).collect()
    }

    /// Waits for a new STATUSTEXT containing `needle` (those already received
    /// do not count).
    pub fn wait_text(&mut self, needle: &str, timeout: Duration) -> Option<String> {
        self.next(timeout, |m| match m {
            MavMessage::STATUSTEXT(t) => {
                let t = t.text.to_str().unwrap_or("").to_string();
                t.contains(needle).then_some(t)
            }
            _ => None,
        })
    }

    /// The first STATUSTEXT containing `s`, among those already received or,
    /// failing that, the next ones.
    pub fn text_or_wait(&mut self, s: &str, timeout: Duration) -> Option<String> {
        if let Some(t) = self.texts_containing(s).into_iter().next() {
            return Some(t);
        }
        self.next(timeout, |m| match m {
            MavMessage::STATUSTEXT(t) => {
                let t = t.text.to_str().unwrap_or("").to_string();
                t.contains(s).then_some(t)
            }
            _ => None,
        })
    }

    /// REQUEST_MESSAGE HOME_POSITION and its answer.
    pub fn home_position(&mut self) -> Option<HOME_POSITION_DATA> {
        let r = self.command(
            MavCmd::MAV_CMD_REQUEST_MESSAGE,
            [HOME_POSITION_DATA::ID as f32, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        );
        assert_eq!(
            r,
            Some(MavResult::MAV_RESULT_ACCEPTED),
            "REQUEST_MESSAGE HOME_POSITION"
        );
        self.next(Duration::from_secs(2), |m| match m {
            MavMessage::HOME_POSITION(h) => Some(h.clone()),
            _ => None,
        })
    }

    /// PARAM_SET with the float field `raw` sent as type `ty`; returns the
    /// PARAM_VALUE that answers it (None: none in 2 s).
    pub fn param_set(
        &mut self,
        name: &str,
        raw: f32,
        ty: MavParamType,
    ) -> Option<PARAM_VALUE_DATA> {
        self.send(&MavMessage::PARAM_SET(PARAM_SET_DATA {
            param_value: raw,
            target_system: self.system_id,
            target_component: 1,
            param_id: name.into(),
            param_type: ty,
        }));
        self.param_value_named(name, Duration::from_secs(2))
    }

    /// PARAM_REQUEST_READ by name.
    pub fn param_read(&mut self, name: &str) -> Option<PARAM_VALUE_DATA> {
        self.send(&MavMessage::PARAM_REQUEST_READ(PARAM_REQUEST_READ_DATA {
            param_index: -1,
            target_system: self.system_id,
            target_component: 1,
            param_id: name.into(),
        }));
        self.param_value_named(name, Duration::from_secs(2))
    }

    /// PARAM_REQUEST_READ by index (the id sent is garbage: it must be ignored).
    pub fn param_read_index(&mut self, index: i16) -> Option<PARAM_VALUE_DATA> {
        self.send(&MavMessage::PARAM_REQUEST_READ(PARAM_REQUEST_READ_DATA {
            param_index: index,
            target_system: self.system_id,
            target_component: 1,
            param_id: "garbage".into(),
        }));
        self.next(Duration::from_secs(2), |m| match m {
            MavMessage::PARAM_VALUE(v) if v.param_index as i16 == index => Some(v.clone()),
            _ => None,
        })
    }

    fn param_value_named(&mut self, name: &str, timeout: Duration) -> Option<PARAM_VALUE_DATA> {
        self.next(timeout, |m| match m {
            MavMessage::PARAM_VALUE(v) if param_name(v) == name => Some(v.clone()),
            _ => None,
        })
    }
}

/// A PARAM_VALUE's name (up to the first NUL; all 16 bytes if there is none).
pub fn param_name(v: &PARAM_VALUE_DATA) -> String {
    let b: Vec<u8> = v.param_id.iter().copied().take_while(|&c| c != 0).collect();
    String::from_utf8_lossy(&b).into_owned()
}

/// An INT32 parameter's value sent bytewise (PX4): its bytes in the float.
pub fn int_bits(v: i32) -> f32 {
    f32::from_bits(v as u32)
}

/// One row of the table in docs/parameters.md.
#[derive(Debug, Clone)]
pub struct DocParam {
    pub index: usize,
    pub name: String,
    /// "REAL32" or "INT32".
    pub ty: String,
    pub default: f64,
}

/// The parameter table of docs/parameters.md, row by row.
pub fn documented_params() -> Vec<DocParam> {
    let text =
        std::fs::read_to_string(repo().join("docs/parameters.md")).expect("docs/parameters.md");
    text.lines()
        .filter_map(|l| {
            let cells: Vec<&str> = l.split('|').map(str::trim).collect();
            Some(DocParam {
                index: cells.get(1)?.parse().ok()?,
                name: cells.get(2)?.trim_matches('`').to_string(),
                ty: cells.get(3)?.to_string(),
                default: cells.get(5)?.parse().ok()?,
            })
        })
        .collect()
}

// ---------------------------------------------------------------------------
// Raw frames and the exit line (hostile.rs, flood.rs).

/// `msg` as a MAVLink 2 frame from a ground station (system 255, component
/// 190, sequence 0).
pub fn v2_frame(msg: &MavMessage) -> Vec<u8> {
    let h = MavHeader {
        system_id: 255,
        component_id: 190,
        sequence: 0,
    };
    let mut b = Vec::new();
    mavlink::write_v2_msg(&mut b, h, msg).expect("encode v2");
    b
}

/// A MAVLink 2 frame of `msg` with `bytes` written at payload offset `at`
/// (the payload zero-extended first, trailing zeros trimmed again) and the CRC
/// recomputed: a well-formed frame the common dialect cannot decode when the
/// bytes are an enum value it does not know (a command or frame number).
pub fn patched_v2(msg: &MavMessage, at: usize, bytes: &[u8]) -> Vec<u8> {
    let f = v2_frame(msg);
    let len = usize::from(f[1]);
    let mut payload = f[10..10 + len].to_vec();
    payload.resize(payload.len().max(at + bytes.len()), 0);
    payload[at..at + bytes.len()].copy_from_slice(bytes);
    let keep = payload.iter().rposition(|&b| b != 0).map_or(1, |i| i + 1);
    payload.truncate(keep);
    let mut out = f[..10].to_vec();
    out[1] = payload.len() as u8;
    out.extend_from_slice(&payload);
    let crc = mavlink::calculate_crc(&out[1..], MavMessage::extra_crc(msg.message_id()));
    out.extend_from_slice(&crc.to_le_bytes());
    out
}

/// The line `autopilot sitl` prints on stderr when it stops: `autopilot: N
/// control ticks, M over the 2.0 ms period (longest X µs); K ground-station
/// frames dropped as malformed, S by the signing policy`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ExitLine {
    pub ticks: u64,
    pub overruns: u64,
    pub longest_us: u64,
    pub malformed: u64,
    pub unsigned: u64,
}

/// The integers of the first line of `stderr` containing `marker`, in order
/// (decimals such as "2.0" or "99.9" are skipped), if there is such a line.
pub fn integers_in(stderr: &str, marker: &str) -> Option<Vec<u64>> {
    let line = stderr.lines().find(|l| l.contains(marker))?;
    Some(
        line.split(|c: char| !c.is_ascii_digit() && c != '.')
            .filter(|t| !t.is_empty() && !t.contains('.'))
            .filter_map(|t| t.parse().ok())
            .collect(),
    )
}

/// The exit line in `stderr`, if there is one.
pub fn exit_line(stderr: &str) -> Option<ExitLine> {
    let n = integers_in(stderr, "control ticks")?;
    match n[..] {
        [ticks, overruns, longest_us, malformed, unsigned] => Some(ExitLine {
            ticks,
            overruns,
            longest_us,
            malformed,
            unsigned,
        }),
        _ => None,
    }
}
