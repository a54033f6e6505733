//! Hostile and malformed input (issue 6) against the `autopilot sitl` vehicle.
//!
//! * [`malformed_frames_on_every_link`]: junk frames (bad CRC, truncated, wrong
//!   length byte, unknown message ids, random bytes, MAVLink 1 and 2 mixed) on
//!   both UDP links and the TCP server, and a 1 MB burst of garbage over TCP,
//!   while the vehicle hovers: it keeps flying and answering, counts the junk
//!   (SYS_STATUS.errors_comm and the exit line) and exits 130 on SIGINT.
//! * [`catalogue_of_bad_inputs`]: a table of well-formed but bad inputs
//!   (non-finite and out-of-range values in commands, set-points, parameters and
//!   mission items; commands in the wrong state), each with the answer it must
//!   get, each checked to change nothing (mode, arming, parameters, the stored
//!   mission, a stream interval, the position hold).
//!
//! Random junk comes from a seeded ChaCha generator, so every run sends the same
//! bytes. Timeouts are wall-clock and generous; the bounds on what is measured
//! are justified where they are set.

// Ground stations still send the superseded SET_MODE: it is tested.
#![allow(deprecated)]

mod common;

use common::{exit_line, patched_v2, px4_mode, type_mask, v2_frame, Gcs, Setpoint, VehicleOpts};
use mavlink::dialects::common::*;
use mavlink::{MavHeader, Message, MessageData};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::io::Write;
use std::net::{TcpStream, UdpSocket};
use std::time::{Duration, Instant};

const NAN: f32 = f32::NAN;
const INF: f32 = f32::INFINITY;
/// The force magic number of COMPONENT_ARM_DISARM param 2.
const FORCE: f32 = 21196.0;
/// Home's altitude above mean sea level (`[gcs].origin` default, 200 m): the
/// AMSL altitudes of COMMAND_LONG are relative to it.
const HOME_AMSL: f32 = 200.0;
/// The position hold must stay within this of its set-point, per axis, m: the
/// estimate's noise is about 7 mm σ per axis in hover (docs/reproduction.md,
/// Table 5 with noise), so 5 cm is seven σ: a bad input that moved the vehicle
/// by even a few centimetres shows, noise never does.
const HOLD_TOL_M: f32 = 0.05;

fn secs(s: u64) -> Duration {
    Duration::from_secs(s)
}

// ---------------------------------------------------------------------------
// Frames, raw and patched.

fn header(seq: u8) -> MavHeader {
    MavHeader {
        system_id: 255,
        component_id: 190,
        sequence: seq,
    }
}

fn v1_frame(msg: &MavMessage) -> Vec<u8> {
    let mut b = Vec::new();
    mavlink::write_v1_msg(&mut b, header(0), msg).expect("encode v1");
    b
}

/// A heartbeat that is not a ground station's (so it never arms the
/// data-link-loss failsafe, which waits for a GCS heartbeat first).
fn onboard_heartbeat() -> MavMessage {
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: MavType::MAV_TYPE_ONBOARD_CONTROLLER,
        autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
        base_mode: MavModeFlag::empty(),
        system_status: MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    })
}

fn command_long(system: u8, cmd: MavCmd, p: [f32; 7]) -> MavMessage {
    MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        param1: p[0],
        param2: p[1],
        param3: p[2],
        param4: p[3],
        param5: p[4],
        param6: p[5],
        param7: p[6],
        command: cmd,
        target_system: system,
        target_component: 1,
        confirmation: 0,
    })
}

/// Message ids the common dialect does not have (so no CRC can be right).
fn unknown_msg_id(rng: &mut ChaCha8Rng) -> u32 {
    loop {
        let id = rng.gen_range(1u32..(1 << 24));
        if MavMessage::default_message_from_id(id).is_none() {
            return id;
        }
    }
}

/// The junk kind that also holds valid frames (two heartbeats).
const MIXED: &str = "v1 + junk + v2 + bad-CRC v2";

/// One junk datagram of each kind, seeded: what each kind is, and its bytes.
/// The corrupted frames carry a forced disarm and a LAND mode change, so a
/// junk frame that got through would show at once (the vehicle is flying).
fn junk_datagrams(rng: &mut ChaCha8Rng, system: u8) -> Vec<(&'static str, Vec<u8>)> {
    let disarm = command_long(
        system,
        MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
        [0.0, FORCE, 0.0, 0.0, 0.0, 0.0, 0.0],
    );
    let land = command_long(
        system,
        MavCmd::MAV_CMD_DO_SET_MODE,
        [1.0, 4.0, 6.0, 0.0, 0.0, 0.0, 0.0],
    );
    let mut out = Vec::new();
    // Bad CRC: one CRC byte changed.
    for msg in [&disarm, &land] {
        let mut f = v2_frame(msg);
        let n = f.len();
        f[n - 1 - rng.gen_range(0..2)] ^= rng.gen_range(1..=255u8);
        out.push(("v2 bad CRC", f));
        let mut f = v1_frame(msg);
        let n = f.len();
        f[n - 1 - rng.gen_range(0..2)] ^= rng.gen_range(1..=255u8);
        out.push(("v1 bad CRC", f));
    }
    // A payload byte changed (the CRC no longer matches).
    let mut f = v2_frame(&disarm);
    let i = rng.gen_range(10..f.len() - 2);
    f[i] ^= rng.gen_range(1..=255u8);
    out.push(("v2 corrupted payload", f));
    // Truncated anywhere after the marker.
    let f = v2_frame(&disarm);
    out.push(("v2 truncated", f[..rng.gen_range(1..f.len() - 1)].to_vec()));
    let f = v1_frame(&land);
    out.push(("v1 truncated", f[..rng.gen_range(1..f.len() - 1)].to_vec()));
    // Wrong length byte: shorter (CRC over the wrong bytes) and longer (the
    // frame ends early).
    let mut f = v2_frame(&disarm);
    f[1] -= rng.gen_range(1..=f[1]);
    out.push(("v2 length byte too small", f));
    let mut f = v2_frame(&land);
    f[1] = f[1].saturating_add(rng.gen_range(1..=40));
    out.push(("v2 length byte too large", f));
    let mut f = v1_frame(&disarm);
    f[1] = f[1].saturating_add(rng.gen_range(1..=40));
    out.push(("v1 length byte too large", f));
    // Unknown message id with a random payload and CRC.
    let id = unknown_msg_id(rng);
    let len = rng.gen_range(1..=60u8);
    let mut f = vec![
        0xfd,
        len,
        0,
        0,
        rng.gen(),
        255,
        190,
        id as u8,
        (id >> 8) as u8,
        (id >> 16) as u8,
    ];
    f.extend((0..len).map(|_| rng.gen::<u8>()));
    f.extend([rng.gen::<u8>(), rng.gen::<u8>()]);
    out.push(("v2 unknown message id", f));
    // Unknown incompatibility flags (a future MAVLink extension).
    let mut f = v2_frame(&land);
    f[2] = 0x80;
    out.push(("v2 unknown incompat flag", f));
    // Random bytes, some starting with a frame marker.
    let mut f: Vec<u8> = (0..rng.gen_range(1..600)).map(|_| rng.gen()).collect();
    f[0] = 0xfd;
    out.push(("random bytes after a v2 marker", f));
    let mut f: Vec<u8> = (0..rng.gen_range(1..600)).map(|_| rng.gen()).collect();
    f[0] = 0xfe;
    out.push(("random bytes after a v1 marker", f));
    let f: Vec<u8> = (0..rng.gen_range(1..1400)).map(|_| rng.gen()).collect();
    out.push(("random bytes", f));
    // MAVLink 1 and 2 mixed with junk between them: the valid frames are
    // used (they are harmless heartbeats), the junk counted.
    let mut f = v1_frame(&onboard_heartbeat());
    f.extend((0..rng.gen_range(1..40)).map(|_| rng.gen::<u8>() & 0x7f));
    f.extend(v2_frame(&onboard_heartbeat()));
    let mut bad = v2_frame(&disarm);
    let n = bad.len();
    bad[n - 1] ^= 0x5a;
    f.extend(bad);
    out.push((MIXED, f));
    out
}

// ---------------------------------------------------------------------------
// The exit line and the junk counter.

/// The next SYS_STATUS whose errors_comm is at least `min` (None: none within
/// `timeout`); also returns the last value seen.
fn errors_comm_reaching(g: &mut Gcs, min: u16, timeout: Duration) -> (bool, u16) {
    let mut last = 0;
    let ok = g
        .wait_for(timeout, |m| match m {
            MavMessage::SYS_STATUS(s) => {
                last = s.errors_comm;
                s.errors_comm >= min
            }
            _ => false,
        })
        .is_some();
    (ok, last)
}

fn next_errors_comm(g: &mut Gcs) -> u16 {
    g.next(secs(3), |m| match m {
        MavMessage::SYS_STATUS(s) => Some(s.errors_comm),
        _ => None,
    })
    .expect("SYS_STATUS at 1 Hz")
}

// ---------------------------------------------------------------------------
// Other clients: a second UDP socket, a TCP connection.

/// A ground station on another socket (the udpin link, or a stranger).
struct UdpClient {
    sock: UdpSocket,
    to: std::net::SocketAddr,
}

impl UdpClient {
    fn new(to: std::net::SocketAddr) -> Self {
        let sock = UdpSocket::bind("127.0.0.1:0").expect("udp");
        sock.set_read_timeout(Some(Duration::from_millis(20)))
            .expect("timeout");
        Self { sock, to }
    }

    fn send_bytes(&self, b: &[u8]) {
        self.sock.send_to(b, self.to).expect("send");
    }

    /// Waits for a message satisfying `f` from system `system`.
    fn wait_for(
        &self,
        system: u8,
        timeout: Duration,
        mut f: impl FnMut(&MavMessage) -> bool,
    ) -> Option<MavMessage> {
        let end = Instant::now() + timeout;
        let mut buf = [0u8; 2048];
        while Instant::now() < end {
            if let Ok((n, _)) = self.sock.recv_from(&mut buf) {
                let mut r = mavlink::MavlinkReader::new(&buf[..n]);
                while let Ok((h, m)) = r.read_any_message::<MavMessage>() {
                    if h.system_id == u32::from(system) && f(&m) {
                        return Some(m);
                    }
                }
            }
        }
        None
    }

    /// Everything that arrives within `dt` (datagrams counted).
    fn drain(&self, dt: Duration) -> usize {
        let end = Instant::now() + dt;
        let mut buf = [0u8; 2048];
        let mut n = 0;
        while Instant::now() < end {
            if self.sock.recv_from(&mut buf).is_ok() {
                n += 1;
            }
        }
        n
    }
}

/// A TCP client of the vehicle's server.
struct TcpClient {
    stream: TcpStream,
    reader: mavlink::MavlinkReader<TcpStream>,
}

impl TcpClient {
    fn connect(port: u16) -> Self {
        let stream = TcpStream::connect(("127.0.0.1", port)).expect("tcp connect");
        stream.set_nodelay(true).expect("nodelay");
        stream
            .set_read_timeout(Some(Duration::from_millis(20)))
            .expect("timeout");
        let reader = mavlink::MavlinkReader::new(stream.try_clone().expect("clone"));
        Self { stream, reader }
    }

    fn send_bytes(&mut self, b: &[u8]) {
        self.stream.write_all(b).expect("tcp write");
    }

    fn wait_for(
        &mut self,
        system: u8,
        timeout: Duration,
        mut f: impl FnMut(&MavMessage) -> bool,
    ) -> Option<MavMessage> {
        let end = Instant::now() + timeout;
        while Instant::now() < end {
            if let Ok((h, m)) = self.reader.read_any_message::<MavMessage>() {
                if h.system_id == u32::from(system) && f(&m) {
                    return Some(m);
                }
            }
        }
        None
    }
}

fn is_ack(m: &MavMessage, cmd: MavCmd) -> bool {
    matches!(m, MavMessage::COMMAND_ACK(a) if a.command == cmd)
}

/// REQUEST_MESSAGE AUTOPILOT_VERSION: a harmless command every link answers.
fn probe(system: u8) -> MavMessage {
    command_long(
        system,
        MavCmd::MAV_CMD_REQUEST_MESSAGE,
        [
            AUTOPILOT_VERSION_DATA::ID as f32,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
        ],
    )
}

/// The vehicle is flying its hold: armed, AUTO.LOITER, and every position
/// received so far within [`HOLD_TOL_M`] of `hold` (NED, m).
fn assert_holding(g: &Gcs, hold: [f32; 3], since: usize, what: &str) {
    let mut worst = 0.0f32;
    for m in &g.rx[since..] {
        if let MavMessage::LOCAL_POSITION_NED(p) = m {
            for (a, b) in [p.x, p.y, p.z].iter().zip(hold) {
                worst = worst.max((a - b).abs());
            }
        }
        if let MavMessage::HEARTBEAT(h) = m {
            assert!(
                h.base_mode
                    .contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED)
                    && h.custom_mode == px4_mode::LOITER,
                "{what}: the vehicle left its armed AUTO.LOITER hold: {h:?}"
            );
        }
    }
    assert!(
        worst <= HOLD_TOL_M,
        "{what}: position left the hold by {worst:.3} m (> {HOLD_TOL_M} m)"
    );
}

/// The hover point after the take-off: the flown set-point, NED.
fn hold_point(g: &mut Gcs) -> [f32; 3] {
    g.next(secs(3), |m| match m {
        MavMessage::POSITION_TARGET_LOCAL_NED(p) => Some([p.x, p.y, p.z]),
        _ => None,
    })
    .expect("POSITION_TARGET_LOCAL_NED at 5 Hz")
}

fn healthy_vehicle(name: &str, extra: Vec<String>) -> Gcs {
    let mut g = Gcs::start(
        name,
        VehicleOpts {
            speed: "1",
            instance: 0,
            extra,
        },
    );
    assert!(g.wait_healthy(secs(15)), "{name}: no position estimate");
    g
}

fn hover(g: &mut Gcs) -> [f32; 3] {
    g.takeoff_and_hover(secs(30));
    assert!(
        g.wait_settled_z(-1.0, 0.03, 1000, secs(20)).is_some(),
        "no settled hover at 1 m"
    );
    hold_point(g)
}

// ---------------------------------------------------------------------------
// 1. Junk on every link.

/// Junk datagrams on both UDP links (udpout, udpin), junk and a 1 MB burst of
/// garbage on TCP, while the vehicle hovers at 1 m.
#[test]
fn malformed_frames_on_every_link() {
    let t0 = Instant::now();
    let udpin_port = common::free_tcp_port(); // any free port number will do
    let mut g = healthy_vehicle(
        "hostile-junk",
        vec!["--gcs".into(), format!("udpin:127.0.0.1:{udpin_port}")],
    );
    let sys = g.system_id;
    let hold = hover(&mut g);
    let since = g.rx.len();
    let base = next_errors_comm(&mut g);
    let mut rng = ChaCha8Rng::seed_from_u64(0x6a75_6e6b);

    // The udpin link: a second ground station that joins by sending first.
    let udpin = UdpClient::new(([127, 0, 0, 1], udpin_port).into());
    udpin.send_bytes(&v2_frame(&onboard_heartbeat()));
    assert!(
        udpin
            .wait_for(sys, secs(3), |m| matches!(m, MavMessage::HEARTBEAT(_)))
            .is_some(),
        "the udpin link never answered"
    );
    // A stranger that only ever sends junk (on the udpout link's port).
    let stranger = UdpClient::new(g.vehicle.expect("vehicle address"));

    // Rounds of every junk kind on the three UDP senders.
    let mut kinds: Vec<&str> = Vec::new();
    let mut udp_junk = 0u32;
    for _round in 0..20 {
        for (kind, d) in junk_datagrams(&mut rng, sys) {
            if !kinds.contains(&kind) {
                kinds.push(kind);
            }
            g.send_bytes(&d);
            udpin.send_bytes(&d);
            udp_junk += 2;
            if !kind.starts_with(MIXED) {
                stranger.send_bytes(&d);
                udp_junk += 1;
            }
        }
        g.pump(Duration::from_millis(5));
    }
    eprintln!(
        "sent {udp_junk} junk datagrams of {} kinds: {kinds:?}",
        kinds.len()
    );

    // Every link still answers a command sent after the junk.
    assert!(
        g.command(
            MavCmd::MAV_CMD_REQUEST_MESSAGE,
            [
                AUTOPILOT_VERSION_DATA::ID as f32,
                0.0,
                0.0,
                0.0,
                0.0,
                0.0,
                0.0
            ]
        ) == Some(MavResult::MAV_RESULT_ACCEPTED),
        "udpout link: no ACK after the junk"
    );
    udpin.send_bytes(&v2_frame(&probe(sys)));
    assert!(
        udpin
            .wait_for(sys, secs(3), |m| is_ack(m, MavCmd::MAV_CMD_REQUEST_MESSAGE))
            .is_some(),
        "udpin link: no ACK after the junk"
    );
    // Each junk datagram counts (at least once: a datagram holding several bad
    // frames may count more).
    let want = base.saturating_add(udp_junk as u16);
    let (ok, seen) = errors_comm_reaching(&mut g, want, secs(5));
    assert!(
        ok,
        "SYS_STATUS.errors_comm {seen}: want at least {base} + {udp_junk} junk datagrams"
    );
    // The stranger sent nothing valid: it is no ground station and gets no
    // telemetry (a spoofed source address must not become a stream target).
    let to_stranger = stranger.drain(Duration::from_millis(1500));
    assert_eq!(
        to_stranger, 0,
        "a sender of junk only got {to_stranger} datagrams back"
    );

    // TCP: the same junk as a byte stream, then a 1 MB burst of garbage.
    let mut tcp = TcpClient::connect(g.tcp_port);
    tcp.send_bytes(&v2_frame(&probe(sys)));
    assert!(
        tcp.wait_for(sys, secs(3), |m| is_ack(m, MavCmd::MAV_CMD_REQUEST_MESSAGE))
            .is_some(),
        "tcp: no ACK before the junk"
    );
    let before_tcp = next_errors_comm(&mut g);
    let mut tcp_junk = 0u32;
    for _round in 0..20 {
        for (_, d) in junk_datagrams(&mut rng, sys) {
            tcp.send_bytes(&d);
            tcp_junk += 1;
        }
    }
    let mut burst = vec![0u8; 1 << 20];
    rng.fill(&mut burst[..]);
    let burst_t = Instant::now();
    tcp.send_bytes(&burst);
    // A partial frame at the end of the garbage (a marker and a length byte)
    // waits for its bytes, as in every MAVLink parser: a ground station's
    // heartbeats fill it, then the decoder finds the frames inside them.
    for _ in 0..16 {
        tcp.send_bytes(&v2_frame(&onboard_heartbeat()));
    }
    tcp.send_bytes(&v2_frame(&probe(sys)));
    assert!(
        tcp.wait_for(sys, secs(10), |m| is_ack(
            m,
            MavCmd::MAV_CMD_REQUEST_MESSAGE
        ))
        .is_some(),
        "tcp: no ACK after the 1 MB garbage burst"
    );
    eprintln!(
        "tcp: {tcp_junk} junk frames and 1 MB of garbage, ACK {:.0} ms after the burst",
        burst_t.elapsed().as_secs_f64() * 1e3
    );
    let (ok, after_tcp) = errors_comm_reaching(&mut g, before_tcp.saturating_add(1), secs(5));
    assert!(
        ok,
        "TCP junk not counted: SYS_STATUS.errors_comm {before_tcp} before, {after_tcp} after \
         {tcp_junk} junk frames and a 1 MB garbage burst"
    );

    // Still flying the same hold, heartbeats still coming.
    assert!(g.heartbeat().is_some(), "no heartbeat after the junk");
    g.pump(Duration::from_millis(500));
    assert_holding(&g, hold, since, "junk on every link");

    let last = next_errors_comm(&mut g);
    let (code, stderr) = g.stop();
    assert!(!stderr.contains("panicked"), "panic: {stderr}");
    assert_eq!(code, Some(130), "exit code after SIGINT; stderr: {stderr}");
    let line = exit_line(&stderr).unwrap_or_else(|| panic!("no exit line: {stderr}"));
    eprintln!("exit line: {line:?}; errors_comm {last}");
    assert!(
        line.malformed >= u64::from(last) && line.malformed >= u64::from(udp_junk),
        "exit line counts {} malformed frames; SYS_STATUS said {last}, {udp_junk} junk datagrams sent",
        line.malformed
    );
    eprintln!("wall time {:.1} s", t0.elapsed().as_secs_f64());
}

// ---------------------------------------------------------------------------
// 2. The catalogue of well-formed but bad inputs.

/// The vehicle state a case runs in (cases of one phase share a vehicle and
/// run in table order).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Phase {
    /// Disarmed on the floor in POSCTL, no mission stored.
    NoMission,
    /// Disarmed on the floor in POSCTL, mission M0 stored.
    Ground,
    /// Armed, hovering at 1 m in AUTO.LOITER, M0 stored.
    Flight,
    /// Armed, hovering at 1 m in OFFBOARD on a 20 Hz position stream.
    Offboard,
}

/// What a case sends.
#[derive(Debug, Clone)]
enum Input {
    Long(MavCmd, [f32; 7]),
    /// COMMAND_LONG with a command number the common dialect does not have
    /// (sent from a second socket that reads the raw ACK).
    LongNumber(u16, [f32; 7]),
    /// COMMAND_LONG to another system / component.
    LongTo(u8, u8, MavCmd, [f32; 7]),
    Int(MavCmd, MavFrame, [f32; 4], i32, i32, f32),
    /// COMMAND_INT with a frame number the common dialect does not have.
    IntFrameNumber(MavCmd, u8, [f32; 4], i32, i32, f32),
    /// Legacy SET_MODE (no answer in the protocol).
    SetMode(u32),
    ParamSet(&'static str, f32, MavParamType),
    /// PARAM_SET with a raw param_id, to `system`.
    ParamSetRaw([u8; 16], f32, u8),
    /// A whole upload: each item as sent.
    Upload(Vec<MISSION_ITEM_INT_DATA>),
    /// An upload whose item `seq` carries `bytes` at payload offset `at` (a
    /// command or frame number the dialect does not have).
    UploadPatched(Vec<MISSION_ITEM_INT_DATA>, u16, usize, Vec<u8>),
    /// An upload answering every request with the item after it.
    UploadWrongSeq(Vec<MISSION_ITEM_INT_DATA>),
    /// MISSION_COUNT alone.
    Count(u16, MavMissionType),
    /// A set-point stream of this (for 0.3 s, at 20 Hz), then the good one.
    Stream(Setpoint, u8),
}

/// The answer a case must get.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Expect {
    Ack(MavResult),
    /// No COMMAND_ACK at all (not for us, or SET_MODE).
    NoAck,
    /// PARAM_VALUE with the value unchanged.
    ParamKept,
    /// No PARAM_VALUE (unknown name, not for us).
    NoParamValue,
    Mission(MavMissionResult),
    /// A set-point: no answer; the hold is kept.
    Hold,
}

struct Case {
    name: String,
    phase: Phase,
    input: Input,
    expect: Expect,
}

fn case(phase: Phase, name: impl Into<String>, input: Input, expect: Expect) -> Case {
    Case {
        name: name.into(),
        phase,
        input,
        expect,
    }
}

/// What must not change: mode, arming, parameters, the stored mission (count
/// and plan id) and LOCAL_POSITION_NED's stream interval.
#[derive(Debug, Clone, PartialEq)]
struct State {
    custom_mode: u32,
    armed: bool,
    params: Vec<(&'static str, u32)>,
    mission: (u16, u32),
    lpos_interval_us: i32,
}

/// Parameters the catalogue sets and checks (value bits as on the wire).
const WATCHED: [&str; 6] = [
    "MPC_XY_CRUISE",
    "NAV_DLL_ACT",
    "GF_MAX_VER_DIST",
    "CTRL_TYPE",
    "MIS_TAKEOFF_ALT",
    "COM_OF_LOSS_T",
];

fn read_state(g: &mut Gcs) -> Result<State, String> {
    let hb = g.command(
        MavCmd::MAV_CMD_REQUEST_MESSAGE,
        [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    );
    if hb != Some(MavResult::MAV_RESULT_ACCEPTED) {
        return Err(format!("REQUEST_MESSAGE HEARTBEAT: {hb:?}"));
    }
    let h = g
        .next(secs(2), |m| match m {
            MavMessage::HEARTBEAT(h) => Some(h.clone()),
            _ => None,
        })
        .ok_or("no HEARTBEAT")?;
    let mut params = Vec::new();
    for name in WATCHED {
        let v = g.param_read(name).ok_or(format!("no PARAM_VALUE {name}"))?;
        params.push((name, v.param_value.to_bits()));
    }
    let sys = g.system_id;
    g.send(&MavMessage::MISSION_REQUEST_LIST(
        MISSION_REQUEST_LIST_DATA {
            target_system: sys,
            target_component: 1,
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
        },
    ));
    let mission = g
        .next(secs(2), |m| match m {
            MavMessage::MISSION_COUNT(c) => Some((c.count, c.opaque_id)),
            _ => None,
        })
        .ok_or("no MISSION_COUNT")?;
    g.send(&MavMessage::MISSION_ACK(MISSION_ACK_DATA {
        target_system: sys,
        target_component: 1,
        mavtype: MavMissionResult::MAV_MISSION_ACCEPTED,
        mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
        opaque_id: 0,
    }));
    let r = g.command(
        MavCmd::MAV_CMD_GET_MESSAGE_INTERVAL,
        [
            LOCAL_POSITION_NED_DATA::ID as f32,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
        ],
    );
    if r != Some(MavResult::MAV_RESULT_ACCEPTED) {
        return Err(format!("GET_MESSAGE_INTERVAL: {r:?}"));
    }
    let lpos_interval_us = g
        .next(secs(2), |m| match m {
            MavMessage::MESSAGE_INTERVAL(i)
                if u32::from(i.message_id) == LOCAL_POSITION_NED_DATA::ID =>
            {
                Some(i.interval_us)
            }
            _ => None,
        })
        .ok_or("no MESSAGE_INTERVAL")?;
    Ok(State {
        custom_mode: h.custom_mode,
        armed: h
            .base_mode
            .contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED),
        params,
        mission,
        lpos_interval_us,
    })
}

fn wrap_pi(a: f32) -> f32 {
    let t = std::f32::consts::TAU;
    (a + std::f32::consts::PI).rem_euclid(t) - std::f32::consts::PI
}

/// The largest position (per axis) and heading error from the hold among the
/// telemetry received since `since`.
fn hold_error(g: &Gcs, since: usize, hold: [f32; 3], yaw: f32) -> (f32, f32) {
    let (mut dp, mut dy) = (0.0f32, 0.0f32);
    for m in &g.rx[since..] {
        match m {
            MavMessage::LOCAL_POSITION_NED(p) => {
                for (a, b) in [p.x, p.y, p.z].iter().zip(hold) {
                    dp = dp.max((a - b).abs());
                }
            }
            MavMessage::ATTITUDE(a) => dy = dy.max(wrap_pi(a.yaw - yaw).abs()),
            _ => {}
        }
    }
    (dp, dy)
}

fn mission_item(
    seq: u16,
    frame: MavFrame,
    command: MavCmd,
    p: [f32; 4],
    x: i32,
    y: i32,
    z: f32,
) -> MISSION_ITEM_INT_DATA {
    MISSION_ITEM_INT_DATA {
        param1: p[0],
        param2: p[1],
        param3: p[2],
        param4: p[3],
        x,
        y,
        z,
        seq,
        command,
        target_system: 0,
        target_component: 0,
        frame,
        current: 0,
        autocontinue: 1,
        mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
    }
}

const LOCAL: MavFrame = MavFrame::MAV_FRAME_LOCAL_NED;
const NOFRAME: MavFrame = MavFrame::MAV_FRAME_MISSION;

/// M0, the stored mission: take off to 1 m, a waypoint 0.5 m North with a 1 s
/// hold, land at the predicted point.
fn mission_m0() -> Vec<MISSION_ITEM_INT_DATA> {
    vec![
        mission_item(
            0,
            LOCAL,
            MavCmd::MAV_CMD_NAV_TAKEOFF,
            [0.0, 0.0, 0.0, NAN],
            0,
            0,
            -1.0,
        ),
        mission_item(
            1,
            LOCAL,
            MavCmd::MAV_CMD_NAV_WAYPOINT,
            [1.0, 0.0, 0.0, NAN],
            5000,
            0,
            -1.0,
        ),
        mission_item(
            2,
            NOFRAME,
            MavCmd::MAV_CMD_NAV_LAND,
            [0.0, 0.0, 0.0, NAN],
            0,
            0,
            0.0,
        ),
    ]
}

/// M0 with its waypoint (seq 1) replaced by `bad` (seq set).
fn with_bad_item(bad: MISSION_ITEM_INT_DATA) -> Vec<MISSION_ITEM_INT_DATA> {
    let mut m = mission_m0();
    m[1] = MISSION_ITEM_INT_DATA { seq: 1, ..bad };
    m
}

/// A waypoint (seq 1) with these params and local x, y (m × 1e4), z (down).
fn waypoint(p: [f32; 4], x: i32, y: i32, z: f32) -> Vec<MISSION_ITEM_INT_DATA> {
    with_bad_item(mission_item(
        1,
        LOCAL,
        MavCmd::MAV_CMD_NAV_WAYPOINT,
        p,
        x,
        y,
        z,
    ))
}

/// Uploads: MISSION_COUNT `count`, each request answered with `answer(seq)`'s
/// bytes; the final MISSION_ACK's result (None: none within 12 s of silence).
fn upload_frames(
    g: &mut Gcs,
    count: u16,
    mission_type: MavMissionType,
    mut answer: impl FnMut(u16) -> Vec<u8>,
) -> Option<MavMissionResult> {
    let sys = g.system_id;
    g.send(&MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
        count,
        target_system: sys,
        target_component: 1,
        mission_type,
        opaque_id: 0,
    }));
    loop {
        let m = g.wait_for(secs(12), |m| {
            matches!(
                m,
                MavMessage::MISSION_REQUEST_INT(_) | MavMessage::MISSION_ACK(_)
            )
        })?;
        match m {
            MavMessage::MISSION_REQUEST_INT(r) => {
                let bytes = answer(r.seq);
                g.send_bytes(&bytes);
            }
            MavMessage::MISSION_ACK(a) => return Some(a.mavtype),
            _ => unreachable!(),
        }
    }
}

fn item_frame(g: &Gcs, item: &MISSION_ITEM_INT_DATA) -> Vec<u8> {
    v2_frame(&MavMessage::MISSION_ITEM_INT(MISSION_ITEM_INT_DATA {
        target_system: g.system_id,
        target_component: 1,
        ..item.clone()
    }))
}

/// Streams `sp` at 20 Hz (wall) for `dur`, receiving in between.
fn stream_for(g: &mut Gcs, sp: &Setpoint, target: u8, dur: Duration) {
    let end = Instant::now() + dur;
    while Instant::now() < end {
        g.send(&sp.message(target));
        g.pump(Duration::from_millis(50));
    }
}

/// The raw COMMAND_ACK (command number, result) for a command the dialect
/// cannot name, read from `side`'s socket.
fn raw_ack(side: &UdpClient, system: u8, command: u16, timeout: Duration) -> Option<u8> {
    let end = Instant::now() + timeout;
    let mut buf = [0u8; 2048];
    while Instant::now() < end {
        let Ok((n, _)) = side.sock.recv_from(&mut buf) else {
            continue;
        };
        let mut r = mavlink::MavlinkReader::new(&buf[..n]);
        while let Ok(raw) = r.read_any_raw_message::<MavMessage>() {
            if raw.system_id() != u32::from(system) || raw.message_id() != COMMAND_ACK_DATA::ID {
                continue;
            }
            let mut p = [0u8; 10];
            let k = raw.payload().len().min(10);
            p[..k].copy_from_slice(&raw.payload()[..k]);
            if u16::from_le_bytes([p[0], p[1]]) == command {
                return Some(p[2]);
            }
        }
    }
    None
}

/// Sends the input and reads the answer: Ok(what came), Err(what went wrong).
fn run_input(
    g: &mut Gcs,
    side: &UdpClient,
    input: &Input,
    good_sp: &Setpoint,
) -> Result<String, String> {
    let sys = g.system_id;
    let ack = |r: Option<MavResult>| match r {
        Some(r) => format!("{r:?}"),
        None => "no ACK".to_string(),
    };
    Ok(match input {
        Input::Long(cmd, p) => ack(g.command(*cmd, *p)),
        Input::LongNumber(n, p) => {
            let f = patched_v2(
                &command_long(sys, MavCmd::MAV_CMD_NAV_WAYPOINT, *p),
                28,
                &n.to_le_bytes(),
            );
            side.send_bytes(&f);
            match raw_ack(side, sys, *n, secs(3)) {
                Some(r) => format!("{:?}", mav_result(r)),
                None => "no ACK".into(),
            }
        }
        Input::LongTo(s, c, cmd, p) => {
            let r = g.command_to(*cmd, *p, *s, *c, 0);
            ack(r)
        }
        Input::Int(cmd, frame, p, x, y, z) => ack(g.command_int(*cmd, *frame, *p, *x, *y, *z)),
        Input::IntFrameNumber(cmd, frame, p, x, y, z) => {
            let msg = MavMessage::COMMAND_INT(COMMAND_INT_DATA {
                param1: p[0],
                param2: p[1],
                param3: p[2],
                param4: p[3],
                x: *x,
                y: *y,
                z: *z,
                command: *cmd,
                target_system: sys,
                target_component: 1,
                frame: MavFrame::MAV_FRAME_GLOBAL,
                current: 0,
                autocontinue: 0,
            });
            g.send_bytes(&patched_v2(&msg, 32, &[*frame]));
            ack(g.ack_for(*cmd, secs(3)))
        }
        Input::SetMode(custom) => {
            g.send(&MavMessage::SET_MODE(SET_MODE_DATA {
                custom_mode: *custom,
                target_system: sys,
                base_mode: MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
            }));
            ack(g.ack_for(MavCmd::MAV_CMD_DO_SET_MODE, Duration::from_millis(300)))
        }
        Input::ParamSet(name, v, ty) => match g.param_set(name, *v, *ty) {
            Some(pv) => format!("PARAM_VALUE {:#010x}", pv.param_value.to_bits()),
            None => "no PARAM_VALUE".into(),
        },
        Input::ParamSetRaw(id, v, to) => {
            let mut msg = PARAM_SET_DATA {
                param_value: *v,
                target_system: *to,
                target_component: 1,
                param_id: "".into(),
                param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
            };
            msg.param_id = mavlink::types::CharArray::new(*id);
            g.send(&MavMessage::PARAM_SET(msg));
            match g.next(Duration::from_millis(500), |m| match m {
                MavMessage::PARAM_VALUE(v) => Some(v.clone()),
                _ => None,
            }) {
                Some(v) => format!("PARAM_VALUE {}", common::param_name(&v)),
                None => "no PARAM_VALUE".into(),
            }
        }
        Input::Upload(items) => {
            let items = items.clone();
            let n = items.len() as u16;
            let frames: Vec<Vec<u8>> = items.iter().map(|i| item_frame(g, i)).collect();
            let r = upload_frames(g, n, MavMissionType::MAV_MISSION_TYPE_MISSION, |s| {
                frames[usize::from(s)].clone()
            });
            format!("{r:?}")
        }
        Input::UploadPatched(items, seq, at, bytes) => {
            let n = items.len() as u16;
            let mut frames: Vec<Vec<u8>> = items.iter().map(|i| item_frame(g, i)).collect();
            let item = MISSION_ITEM_INT_DATA {
                target_system: sys,
                target_component: 1,
                ..items[usize::from(*seq)].clone()
            };
            frames[usize::from(*seq)] = patched_v2(&MavMessage::MISSION_ITEM_INT(item), *at, bytes);
            let r = upload_frames(g, n, MavMissionType::MAV_MISSION_TYPE_MISSION, |s| {
                frames[usize::from(s)].clone()
            });
            format!("{r:?}")
        }
        Input::UploadWrongSeq(items) => {
            let n = items.len() as u16;
            let frames: Vec<Vec<u8>> = items
                .iter()
                .map(|i| {
                    item_frame(
                        g,
                        &MISSION_ITEM_INT_DATA {
                            seq: i.seq + 1,
                            ..i.clone()
                        },
                    )
                })
                .collect();
            let r = upload_frames(g, n, MavMissionType::MAV_MISSION_TYPE_MISSION, |s| {
                frames[usize::from(s)].clone()
            });
            format!("{r:?}")
        }
        Input::Count(n, ty) => {
            g.send(&MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
                count: *n,
                target_system: sys,
                target_component: 1,
                mission_type: *ty,
                opaque_id: 0,
            }));
            match g.next(secs(3), |m| match m {
                MavMessage::MISSION_ACK(a) => Some(a.mavtype),
                MavMessage::MISSION_REQUEST_INT(_) => Some(MavMissionResult::MAV_MISSION_ERROR),
                _ => None,
            }) {
                Some(r) => format!("Some({r:?})"),
                None => "None".into(),
            }
        }
        Input::Stream(sp, to) => {
            stream_for(g, sp, *to, Duration::from_millis(300));
            stream_for(g, good_sp, sys, Duration::from_millis(250));
            "streamed".into()
        }
    })
}

fn mav_result(r: u8) -> MavResult {
    use MavResult::*;
    match r {
        0 => MAV_RESULT_ACCEPTED,
        1 => MAV_RESULT_TEMPORARILY_REJECTED,
        2 => MAV_RESULT_DENIED,
        3 => MAV_RESULT_UNSUPPORTED,
        4 => MAV_RESULT_FAILED,
        5 => MAV_RESULT_IN_PROGRESS,
        _ => MAV_RESULT_CANCELLED,
    }
}

/// Whether `answer` is what `expect` asks (the param cases compare with the
/// value before).
fn answer_ok(expect: Expect, answer: &str, before: &State, input: &Input) -> bool {
    match expect {
        Expect::Ack(r) => answer == format!("{r:?}"),
        Expect::NoAck => answer == "no ACK",
        Expect::NoParamValue => answer == "no PARAM_VALUE",
        Expect::Mission(r) => answer == format!("Some({r:?})"),
        Expect::Hold => answer == "streamed",
        Expect::ParamKept => {
            let Input::ParamSet(name, _, _) = input else {
                return false;
            };
            before
                .params
                .iter()
                .find(|(n, _)| n == name)
                .is_some_and(|(_, bits)| answer == format!("PARAM_VALUE {bits:#010x}"))
        }
    }
}

fn expected_text(e: Expect) -> String {
    match e {
        Expect::Ack(r) => format!("{r:?}"),
        Expect::Mission(r) => format!("MISSION_ACK {r:?}"),
        other => format!("{other:?}"),
    }
}

/// Position and acceleration given (velocity, yaw and yaw rate ignored).
const POSITION_ACCELERATION: u16 = 0b1100_0011_1000;

fn sp_pos(pos: [f32; 3]) -> Setpoint {
    Setpoint::position(pos)
}

fn sp_with(mask: u16, pos: [f32; 3], vel: [f32; 3], acc: [f32; 3]) -> Setpoint {
    Setpoint {
        mask,
        vel,
        acc,
        ..Setpoint::position(pos)
    }
}

/// The bad values every parameter gets in [`param_sweep`].
const BAD_VALUES: [(&str, f32); 4] = [("NaN", NAN), ("+Inf", INF), ("-Inf", -INF), ("1e30", 1e30)];

/// Each COMMAND_LONG parameter (1..7) of ARM_DISARM, NAV_TAKEOFF,
/// DO_REPOSITION, DO_SET_MODE, SET_MESSAGE_INTERVAL, MISSION_START and
/// DO_CHANGE_SPEED set to each of [`BAD_VALUES`] over a base command that is
/// answered without changing anything, with the answer commands.rs gives:
///
/// | command (phase) | base | bad param → answer |
/// |---|---|---|
/// | ARM_DISARM (flight) | disarm, not forced: TEMPORARILY_REJECTED | p1 → DENIED; p2..p7 ignored (only 21196 forces) |
/// | NAV_TAKEOFF (floor, disarmed) | lat = lon = 0, 201 m AMSL: TEMPORARILY_REJECTED | p5/p6 1e30 (beyond ±90°/±180°), p7 ±Inf → DENIED; p7 NaN (MIS_TAKEOFF_ALT) and 1e30 (a number: the disarmed check comes first), p5/p6 NaN/±Inf (lat/lon not both finite: "here"), p1..p4 → TEMPORARILY_REJECTED |
/// | DO_REPOSITION (flight) | all NaN: ACCEPTED, stay | p4 ±Inf/1e30 → DENIED (\|yaw\| ≤ 360°); p7 1e30 → DENIED (geofence); p7 ±Inf (kept, as PX4's isfinite), p5/p6 alone (lat/lon need both), p1..p3 → ACCEPTED |
/// | DO_SET_MODE (floor, POSCTL) | POSCTL: ACCEPTED | p1..p3 → DENIED (integers 0..255); p4..p7 ignored → ACCEPTED |
/// | SET_MESSAGE_INTERVAL (floor) | LOCAL_POSITION_NED at its 100 ms: ACCEPTED | p1, p2 → DENIED; p3..p7 ignored → ACCEPTED |
/// | MISSION_START (floor, M0) | first item 3 (M0 has 0..2): DENIED | p1 1e30 → DENIED; p2..p7 ignored → DENIED; p1 NaN/±Inf not swept: they start at item 0 (PX4 ignores an invalid p1 too) |
/// | DO_CHANGE_SPEED (floor) | speed −1 (no change): ACCEPTED | p2 ±Inf/1e30 → DENIED; p2 NaN (no change), p1, p3..p7 ignored → ACCEPTED |
fn param_sweep() -> Vec<Case> {
    use Expect::Ack;
    use MavCmd::*;
    use MavResult::*;
    use Phase::*;
    let finite_huge = |x: f32| x.is_finite();
    let mut v = Vec::new();
    let lpos = LOCAL_POSITION_NED_DATA::ID as f32;
    #[allow(clippy::type_complexity)]
    let sweeps: Vec<(
        MavCmd,
        Phase,
        [f32; 7],
        Box<dyn Fn(usize, f32) -> MavResult>,
    )> = vec![
        (
            MAV_CMD_COMPONENT_ARM_DISARM,
            Flight,
            [0.0; 7],
            Box::new(|k, _| {
                if k == 0 {
                    MAV_RESULT_DENIED
                } else {
                    MAV_RESULT_TEMPORARILY_REJECTED
                }
            }),
        ),
        (
            MAV_CMD_NAV_TAKEOFF,
            Ground,
            [NAN, NAN, NAN, NAN, 0.0, 0.0, HOME_AMSL + 1.0],
            Box::new(move |k, x| match k {
                4 | 5 if finite_huge(x) => MAV_RESULT_DENIED,
                6 if x.is_infinite() => MAV_RESULT_DENIED,
                _ => MAV_RESULT_TEMPORARILY_REJECTED,
            }),
        ),
        (
            MAV_CMD_DO_REPOSITION,
            Flight,
            [NAN; 7],
            Box::new(move |k, x| match k {
                3 if !x.is_nan() => MAV_RESULT_DENIED,
                6 if finite_huge(x) => MAV_RESULT_DENIED,
                _ => MAV_RESULT_ACCEPTED,
            }),
        ),
        (
            MAV_CMD_DO_SET_MODE,
            Ground,
            [1.0, 3.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            Box::new(|k, _| {
                if k < 3 {
                    MAV_RESULT_DENIED
                } else {
                    MAV_RESULT_ACCEPTED
                }
            }),
        ),
        (
            MAV_CMD_SET_MESSAGE_INTERVAL,
            Ground,
            [lpos, 100_000.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            Box::new(|k, _| {
                if k < 2 {
                    MAV_RESULT_DENIED
                } else {
                    MAV_RESULT_ACCEPTED
                }
            }),
        ),
        (
            MAV_CMD_MISSION_START,
            Ground,
            [3.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            Box::new(|_, _| MAV_RESULT_DENIED),
        ),
        (
            MAV_CMD_DO_CHANGE_SPEED,
            Ground,
            [1.0, -1.0, -1.0, 0.0, 0.0, 0.0, 0.0],
            Box::new(move |k, x| match k {
                1 if !x.is_nan() => MAV_RESULT_DENIED,
                _ => MAV_RESULT_ACCEPTED,
            }),
        ),
    ];
    for (cmd, phase, base, expect) in sweeps {
        for k in 0..7 {
            for (vname, x) in BAD_VALUES {
                if cmd == MAV_CMD_MISSION_START && k == 0 && !x.is_finite() {
                    continue; // starts the mission at item 0: not a no-op
                }
                let mut p = base;
                p[k] = x;
                let short = format!("{cmd:?}")
                    .trim_start_matches("MAV_CMD_")
                    .to_string();
                v.push(case(
                    phase,
                    format!("{short} p{} {vname}", k + 1),
                    Input::Long(cmd, p),
                    Ack(expect(k, x)),
                ));
            }
        }
    }
    v
}

/// The catalogue. `h` is the nominal hover point (NED) the off-board cases
/// build on.
fn catalogue(h: [f32; 3]) -> Vec<Case> {
    use Expect::*;
    use Input::*;
    use MavCmd::*;
    use MavResult::*;
    use Phase::*;
    let z7 = [0.0f32; 7];
    let with = |k: usize, v: f32, mut p: [f32; 7]| {
        p[k] = v;
        p
    };
    let arm = [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
    let disarm = [0.0f32; 7];
    let nan7 = [NAN; 7];
    let lpos = LOCAL_POSITION_NED_DATA::ID as f32;
    let mut v = Vec::new();

    // --- No mission stored.
    for (name, p) in [
        ("MISSION_START p1 NaN", with(0, NAN, z7)),
        ("MISSION_START p1 0", z7),
    ] {
        v.push(case(
            NoMission,
            format!("{name}, no mission"),
            Long(MAV_CMD_MISSION_START, p),
            Ack(MAV_RESULT_TEMPORARILY_REJECTED),
        ));
    }
    v.push(case(
        NoMission,
        "DO_SET_MODE AUTO.MISSION, no mission",
        Long(MAV_CMD_DO_SET_MODE, [1.0, 4.0, 4.0, 0.0, 0.0, 0.0, 0.0]),
        Ack(MAV_RESULT_TEMPORARILY_REJECTED),
    ));
    v.push(case(
        NoMission,
        "DO_SET_STANDARD_MODE MISSION, no mission",
        Long(MAV_CMD_DO_SET_STANDARD_MODE, with(0, 6.0, z7)),
        Ack(MAV_RESULT_TEMPORARILY_REJECTED),
    ));

    // --- On the floor, disarmed, M0 stored: commands.
    for (name, x) in [
        ("NaN", NAN),
        ("+Inf", INF),
        ("-Inf", -INF),
        ("1e30", 1e30),
        ("0.5", 0.5),
        ("2", 2.0),
        ("-1", -1.0),
    ] {
        v.push(case(
            Ground,
            format!("ARM_DISARM p1 {name}"),
            Long(MAV_CMD_COMPONENT_ARM_DISARM, with(0, x, arm)),
            Ack(MAV_RESULT_DENIED),
        ));
    }
    v.push(case(
        Ground,
        "ARM_DISARM disarm with p2..p7 NaN, disarmed already",
        Long(MAV_CMD_COMPONENT_ARM_DISARM, with(0, 0.0, nan7)),
        Ack(MAV_RESULT_ACCEPTED),
    ));
    v.push(case(
        Ground,
        "NAV_TAKEOFF disarmed (all NaN)",
        Long(MAV_CMD_NAV_TAKEOFF, nan7),
        Ack(MAV_RESULT_TEMPORARILY_REJECTED),
    ));
    for (name, x, r) in [
        ("+Inf", INF, MAV_RESULT_DENIED),
        ("-Inf", -INF, MAV_RESULT_DENIED),
        (
            "1e30 (disarmed first)",
            1e30,
            MAV_RESULT_TEMPORARILY_REJECTED,
        ),
        ("150 m AMSL (below home)", 150.0, MAV_RESULT_DENIED),
    ] {
        v.push(case(
            Ground,
            format!("NAV_TAKEOFF p7 {name}"),
            Long(MAV_CMD_NAV_TAKEOFF, with(6, x, nan7)),
            Ack(r),
        ));
    }
    v.push(case(
        Ground,
        "NAV_TAKEOFF p5 latitude 1e30",
        Long(
            MAV_CMD_NAV_TAKEOFF,
            [NAN, NAN, NAN, NAN, 1e30, 0.0, HOME_AMSL + 1.0],
        ),
        Ack(MAV_RESULT_DENIED),
    ));
    v.push(case(
        Ground,
        "DO_REPOSITION on the floor",
        Long(
            MAV_CMD_DO_REPOSITION,
            [NAN, 0.0, 0.0, NAN, NAN, NAN, HOME_AMSL + 1.0],
        ),
        Ack(MAV_RESULT_TEMPORARILY_REJECTED),
    ));
    for (name, p) in [
        ("p1 NaN", [NAN, 3.0, 0.0, 0.0, 0.0, 0.0, 0.0]),
        (
            "p1 0 (no custom-mode flag)",
            [0.0, 3.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        ),
        ("p2 NaN", [1.0, NAN, 0.0, 0.0, 0.0, 0.0, 0.0]),
        ("p2 +Inf", [1.0, INF, 0.0, 0.0, 0.0, 0.0, 0.0]),
        ("p2 1e30", [1.0, 1e30, 0.0, 0.0, 0.0, 0.0, 0.0]),
        ("p2 -1", [1.0, -1.0, 0.0, 0.0, 0.0, 0.0, 0.0]),
        ("main 1 (MANUAL)", [1.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0]),
        ("main 4 sub NaN", [1.0, 4.0, NAN, 0.0, 0.0, 0.0, 0.0]),
        ("main 4 sub 99", [1.0, 4.0, 99.0, 0.0, 0.0, 0.0, 0.0]),
    ] {
        v.push(case(
            Ground,
            format!("DO_SET_MODE {name}"),
            Long(MAV_CMD_DO_SET_MODE, p),
            Ack(MAV_RESULT_DENIED),
        ));
    }
    v.push(case(
        Ground,
        "DO_SET_MODE OFFBOARD without a stream",
        Long(MAV_CMD_DO_SET_MODE, [1.0, 6.0, 0.0, 0.0, 0.0, 0.0, 0.0]),
        Ack(MAV_RESULT_TEMPORARILY_REJECTED),
    ));
    for (name, x) in [("NaN", NAN), ("1.5", 1.5), ("257", 257.0), ("-Inf", -INF)] {
        v.push(case(
            Ground,
            format!("DO_SET_STANDARD_MODE p1 {name}"),
            Long(MAV_CMD_DO_SET_STANDARD_MODE, with(0, x, z7)),
            Ack(MAV_RESULT_DENIED),
        ));
    }
    v.push(case(
        Ground,
        "SET_MODE (legacy) custom mode main 99",
        SetMode(99 << 16),
        NoAck,
    ));
    for (name, id) in [
        ("NaN", NAN),
        ("-1", -1.0),
        ("1e30", 1e30),
        ("99999", 99999.0),
    ] {
        v.push(case(
            Ground,
            format!("SET_MESSAGE_INTERVAL message id {name}"),
            Long(
                MAV_CMD_SET_MESSAGE_INTERVAL,
                [id, 100_000.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            ),
            Ack(MAV_RESULT_DENIED),
        ));
    }
    for (name, us) in [("NaN", NAN), ("+Inf", INF), ("-Inf", -INF)] {
        v.push(case(
            Ground,
            format!("SET_MESSAGE_INTERVAL LOCAL_POSITION_NED interval {name}"),
            Long(
                MAV_CMD_SET_MESSAGE_INTERVAL,
                [lpos, us, 0.0, 0.0, 0.0, 0.0, 0.0],
            ),
            Ack(MAV_RESULT_DENIED),
        ));
    }
    for (name, id, r) in [
        ("99999 (no such message)", 99999.0, MAV_RESULT_UNSUPPORTED),
        ("1e30 (beyond 24 bits)", 1e30, MAV_RESULT_DENIED),
        (
            "12915 (a message we never send)",
            12915.0,
            MAV_RESULT_UNSUPPORTED,
        ),
        ("NaN", NAN, MAV_RESULT_DENIED),
        ("-1", -1.0, MAV_RESULT_DENIED),
        ("30.5", 30.5, MAV_RESULT_DENIED),
    ] {
        v.push(case(
            Ground,
            format!("REQUEST_MESSAGE id {name}"),
            Long(MAV_CMD_REQUEST_MESSAGE, with(0, id, z7)),
            Ack(r),
        ));
    }
    for (name, index) in [("99", 99.0), ("NaN", NAN), ("-1", -1.0)] {
        v.push(case(
            Ground,
            format!("REQUEST_MESSAGE AVAILABLE_MODES index {name}"),
            Long(
                MAV_CMD_REQUEST_MESSAGE,
                [
                    AVAILABLE_MODES_DATA::ID as f32,
                    index,
                    0.0,
                    0.0,
                    0.0,
                    0.0,
                    0.0,
                ],
            ),
            Ack(MAV_RESULT_DENIED),
        ));
    }
    v.push(case(
        Ground,
        "GET_MESSAGE_INTERVAL message id NaN",
        Long(MAV_CMD_GET_MESSAGE_INTERVAL, with(0, NAN, z7)),
        Ack(MAV_RESULT_DENIED),
    ));
    for (name, first) in [("1e30", 1e30), ("3 (M0 has 0..2)", 3.0)] {
        v.push(case(
            Ground,
            format!("MISSION_START first item {name}"),
            Long(MAV_CMD_MISSION_START, with(0, first, z7)),
            Ack(MAV_RESULT_DENIED),
        ));
    }
    for (name, s) in [
        ("+Inf", INF),
        ("-Inf", -INF),
        ("1e30", 1e30),
        ("0", 0.0),
        ("0.01 (below MPC_XY_CRUISE's 0.05)", 0.01),
        // 3 < speed <= 100 flies MPC_XY_CRUISE's maximum and says so
        // (gcs_commands::change_speed_caps_at_the_vehicle_limit_and_says_so).
        ("150 (above the 100 m/s sanity bound)", 150.0),
        ("-2", -2.0),
    ] {
        v.push(case(
            Ground,
            format!("DO_CHANGE_SPEED speed {name}"),
            Long(MAV_CMD_DO_CHANGE_SPEED, [1.0, s, -1.0, 0.0, 0.0, 0.0, 0.0]),
            Ack(MAV_RESULT_DENIED),
        ));
    }
    for (name, p) in [
        (
            "speed NaN (no change)",
            [1.0, NAN, -1.0, 0.0, 0.0, 0.0, 0.0],
        ),
        (
            "speed type NaN, speed -1",
            [NAN, -1.0, NAN, NAN, NAN, NAN, NAN],
        ),
    ] {
        v.push(case(
            Ground,
            format!("DO_CHANGE_SPEED {name}"),
            Long(MAV_CMD_DO_CHANGE_SPEED, p),
            Ack(MAV_RESULT_ACCEPTED),
        ));
    }
    for (name, a) in [("NaN", NAN), ("1.5", 1.5), ("3", 3.0), ("+Inf", INF)] {
        v.push(case(
            Ground,
            format!("PREFLIGHT_STORAGE p1 {name}"),
            Long(MAV_CMD_PREFLIGHT_STORAGE, with(0, a, z7)),
            Ack(MAV_RESULT_DENIED),
        ));
    }
    v.push(case(
        Ground,
        "COMMAND_LONG command 50000 (not in MAVLink common)",
        LongNumber(50000, nan7),
        Ack(MAV_RESULT_UNSUPPORTED),
    ));
    v.push(case(
        Ground,
        "COMMAND_LONG DO_SET_SERVO (not implemented)",
        Long(MAV_CMD_DO_SET_SERVO, [1.0, 1500.0, 0.0, 0.0, 0.0, 0.0, 0.0]),
        Ack(MAV_RESULT_UNSUPPORTED),
    ));
    v.push(case(
        Ground,
        "COMMAND_LONG arm, to system 42",
        LongTo(42, 1, MAV_CMD_COMPONENT_ARM_DISARM, arm),
        NoAck,
    ));
    v.push(case(
        Ground,
        "COMMAND_LONG arm, to component 99",
        LongTo(1, 99, MAV_CMD_COMPONENT_ARM_DISARM, arm),
        NoAck,
    ));

    // --- Parameters.
    let real = MavParamType::MAV_PARAM_TYPE_REAL32;
    let int = MavParamType::MAV_PARAM_TYPE_INT32;
    for (name, x) in [
        ("NaN", NAN),
        ("+Inf", INF),
        ("-Inf", -INF),
        ("1e30", 1e30),
        ("0.01 (below 0.05)", 0.01),
        ("3.5 (above 3)", 3.5),
        ("-0.5", -0.5),
    ] {
        v.push(case(
            Ground,
            format!("PARAM_SET MPC_XY_CRUISE {name}"),
            ParamSet("MPC_XY_CRUISE", x, real),
            ParamKept,
        ));
    }
    v.push(case(
        Ground,
        "PARAM_SET MPC_XY_CRUISE sent as INT32",
        ParamSet("MPC_XY_CRUISE", common::int_bits(1), int),
        ParamKept,
    ));
    for (name, x, ty) in [
        ("2.5 (not an integer)", 2.5, real),
        ("NaN", NAN, real),
        ("-1 (below 0)", -1.0, real),
        ("99 bytewise (above 3)", common::int_bits(99), int),
        ("-7 bytewise", common::int_bits(-7), int),
    ] {
        v.push(case(
            Ground,
            format!("PARAM_SET NAV_DLL_ACT {name}"),
            ParamSet("NAV_DLL_ACT", x, ty),
            ParamKept,
        ));
    }
    v.push(case(
        Ground,
        "PARAM_SET GF_MAX_VER_DIST 0 (below 0.5)",
        ParamSet("GF_MAX_VER_DIST", 0.0, real),
        ParamKept,
    ));
    v.push(case(
        Ground,
        "PARAM_SET MIS_TAKEOFF_ALT 1e9",
        ParamSet("MIS_TAKEOFF_ALT", 1e9, real),
        ParamKept,
    ));
    v.push(case(
        Ground,
        "PARAM_SET COM_OF_LOSS_T -Inf",
        ParamSet("COM_OF_LOSS_T", -INF, real),
        ParamKept,
    ));
    v.push(case(
        Ground,
        "PARAM_SET unknown name NO_SUCH_PARAM",
        ParamSet("NO_SUCH_PARAM", 1.0, real),
        NoParamValue,
    ));
    let mut bad_name = [0xffu8; 16];
    bad_name[..4].copy_from_slice(b"MPC_");
    v.push(case(
        Ground,
        "PARAM_SET name not UTF-8",
        ParamSetRaw(bad_name, 1.0, 1),
        NoParamValue,
    ));
    let mut cruise = [0u8; 16];
    cruise[..13].copy_from_slice(b"MPC_XY_CRUISE");
    v.push(case(
        Ground,
        "PARAM_SET MPC_XY_CRUISE 1.0, to system 42",
        ParamSetRaw(cruise, 1.0, 42),
        NoParamValue,
    ));

    // --- Mission items (each replaces M0's waypoint; M0 must survive).
    use MavMissionResult::*;
    let wp = |p: [f32; 4], x: i32, y: i32, z: f32| Upload(waypoint(p, x, y, z));
    let ok_p = [1.0, 0.0, 0.0, NAN];
    // Every param of a waypoint: NaN / ±Inf / 1e30 in param 1 (hold) and 2
    // (acceptance radius), ±Inf / 1e30 in param 4 (yaw; NaN keeps it), all four
    // in z; param 3 (pass radius) is ignored, as in PX4.
    for k in [0usize, 1, 3] {
        for (vname, x) in BAD_VALUES {
            if k == 3 && x.is_nan() {
                continue;
            }
            let mut p = ok_p;
            p[k] = x;
            let r = [
                MAV_MISSION_INVALID_PARAM1,
                MAV_MISSION_INVALID_PARAM2,
                MAV_MISSION_INVALID_PARAM3,
                MAV_MISSION_INVALID_PARAM4,
            ][k];
            v.push(case(
                Ground,
                format!("mission NAV_WAYPOINT param {} {vname}", k + 1),
                wp(p, 5000, 0, -1.0),
                Mission(r),
            ));
        }
    }
    for (vname, z) in BAD_VALUES {
        v.push(case(
            Ground,
            format!("mission NAV_WAYPOINT z {vname}"),
            wp(ok_p, 5000, 0, z),
            Mission(MAV_MISSION_INVALID_PARAM7),
        ));
    }
    for (name, p, r) in [
        (
            "hold -1 s",
            [-1.0, 0.0, 0.0, NAN],
            MAV_MISSION_INVALID_PARAM1,
        ),
        (
            "acceptance 101 m",
            [1.0, 101.0, 0.0, NAN],
            MAV_MISSION_INVALID_PARAM2,
        ),
        (
            "yaw 400 deg",
            [1.0, 0.0, 0.0, 400.0],
            MAV_MISSION_INVALID_PARAM4,
        ),
    ] {
        v.push(case(
            Ground,
            format!("mission NAV_WAYPOINT {name}"),
            wp(p, 5000, 0, -1.0),
            Mission(r),
        ));
    }
    for (name, x, y, z, r) in [
        (
            "x 1001 m",
            10_010_000,
            0,
            -1.0,
            MAV_MISSION_INVALID_PARAM5_X,
        ),
        ("x -214 km", i32::MIN, 0, -1.0, MAV_MISSION_INVALID_PARAM5_X),
        (
            "y 1001 m",
            0,
            10_010_000,
            -1.0,
            MAV_MISSION_INVALID_PARAM6_Y,
        ),
        (
            "z -1001 m (up)",
            5000,
            0,
            -1001.0,
            MAV_MISSION_INVALID_PARAM7,
        ),
    ] {
        v.push(case(
            Ground,
            format!("mission NAV_WAYPOINT {name}"),
            wp(ok_p, x, y, z),
            Mission(r),
        ));
    }
    let global = MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT;
    for (name, x, y, r) in [
        (
            "latitude 91 deg",
            910_000_000,
            0,
            MAV_MISSION_INVALID_PARAM5_X,
        ),
        (
            "latitude -214 deg (i32::MIN)",
            i32::MIN,
            1,
            MAV_MISSION_INVALID_PARAM5_X,
        ),
        (
            "longitude 181 deg",
            329_858_000,
            1_810_000_000,
            MAV_MISSION_INVALID_PARAM6_Y,
        ),
        (
            "here (lat = lon = 0): no position",
            0,
            0,
            MAV_MISSION_INVALID_PARAM5_X,
        ),
    ] {
        v.push(case(
            Ground,
            format!("mission NAV_WAYPOINT global {name}"),
            Upload(with_bad_item(mission_item(
                1,
                global,
                MavCmd::MAV_CMD_NAV_WAYPOINT,
                ok_p,
                x,
                y,
                1.0,
            ))),
            Mission(r),
        ));
    }
    v.push(case(
        Ground,
        "mission NAV_WAYPOINT frame BODY_FRD",
        Upload(with_bad_item(mission_item(
            1,
            MavFrame::MAV_FRAME_BODY_FRD,
            MavCmd::MAV_CMD_NAV_WAYPOINT,
            ok_p,
            5000,
            0,
            -1.0,
        ))),
        Mission(MAV_MISSION_UNSUPPORTED_FRAME),
    ));
    v.push(case(
        Ground,
        "mission NAV_WAYPOINT frame number 77 (not in MAVLink)",
        UploadPatched(waypoint(ok_p, 5000, 0, -1.0), 1, 34, vec![77]),
        Mission(MAV_MISSION_UNSUPPORTED),
    ));
    v.push(case(
        Ground,
        "mission item command DO_SET_SERVO (not a mission command here)",
        Upload(with_bad_item(mission_item(
            1,
            NOFRAME,
            MavCmd::MAV_CMD_DO_SET_SERVO,
            [1.0, 1500.0, 0.0, 0.0],
            0,
            0,
            0.0,
        ))),
        Mission(MAV_MISSION_UNSUPPORTED),
    ));
    v.push(case(
        Ground,
        "mission item command 50000 (not in MAVLink)",
        UploadPatched(
            waypoint(ok_p, 5000, 0, -1.0),
            1,
            30,
            50000u16.to_le_bytes().to_vec(),
        ),
        Mission(MAV_MISSION_UNSUPPORTED),
    ));
    v.push(case(
        Ground,
        "mission NAV_TAKEOFF below home",
        Upload({
            let mut m = mission_m0();
            m[0].z = 1.0; // NED: 1 m below the floor
            m
        }),
        Mission(MAV_MISSION_INVALID_PARAM7),
    ));
    v.push(case(
        Ground,
        "mission NAV_LOITER_TURNS radius 0",
        Upload(with_bad_item(mission_item(
            1,
            LOCAL,
            MavCmd::MAV_CMD_NAV_LOITER_TURNS,
            [1.0, 0.0, 0.0, 0.0],
            0,
            0,
            -1.0,
        ))),
        Mission(MAV_MISSION_INVALID_PARAM3),
    ));
    v.push(case(
        Ground,
        "mission DO_CHANGE_SPEED 50 m/s",
        Upload(with_bad_item(mission_item(
            1,
            NOFRAME,
            MavCmd::MAV_CMD_DO_CHANGE_SPEED,
            [1.0, 50.0, -1.0, 0.0],
            0,
            0,
            0.0,
        ))),
        Mission(MAV_MISSION_INVALID_PARAM2),
    ));
    v.push(case(
        Ground,
        "mission DO_CHANGE_SPEED speed type NaN",
        Upload(with_bad_item(mission_item(
            1,
            NOFRAME,
            MavCmd::MAV_CMD_DO_CHANGE_SPEED,
            [NAN, 1.0, -1.0, 0.0],
            0,
            0,
            0.0,
        ))),
        Mission(MAV_MISSION_INVALID_PARAM1),
    ));
    v.push(case(
        Ground,
        "mission QB_TRACK_HOLD duration NaN",
        Upload(with_bad_item(mission_item(
            1,
            LOCAL,
            MavCmd::MAV_CMD_WAYPOINT_USER_1,
            [NAN, 0.0, 0.0, 0.0],
            0,
            0,
            -1.0,
        ))),
        Mission(MAV_MISSION_INVALID_PARAM1),
    ));
    v.push(case(
        Ground,
        "mission QB_TRACK_CIRCLE without its QB_PARAMS",
        Upload(with_bad_item(mission_item(
            1,
            LOCAL,
            MavCmd::MAV_CMD_WAYPOINT_USER_2,
            [10.0, 0.5, 0.5, 0.0],
            0,
            0,
            -1.0,
        ))),
        Mission(MAV_MISSION_INVALID_SEQUENCE),
    ));
    v.push(case(
        Ground,
        "mission stray QB_PARAMS first",
        Upload({
            let mut m = mission_m0();
            m[0] = mission_item(0, NOFRAME, MavCmd::MAV_CMD_USER_1, [0.0; 4], 0, 0, 0.0);
            m
        }),
        Mission(MAV_MISSION_INVALID_SEQUENCE),
    ));
    v.push(case(
        Ground,
        "mission every item sent with the wrong seq",
        UploadWrongSeq(mission_m0()),
        Mission(MAV_MISSION_INVALID_SEQUENCE),
    ));
    v.push(case(
        Ground,
        "MISSION_COUNT 257 (capacity 256)",
        Count(257, MavMissionType::MAV_MISSION_TYPE_MISSION),
        Mission(MAV_MISSION_NO_SPACE),
    ));
    v.push(case(
        Ground,
        "MISSION_COUNT 65535",
        Count(u16::MAX, MavMissionType::MAV_MISSION_TYPE_MISSION),
        Mission(MAV_MISSION_NO_SPACE),
    ));
    v.push(case(
        Ground,
        "MISSION_COUNT 1 of type FENCE",
        Count(1, MavMissionType::MAV_MISSION_TYPE_FENCE),
        Mission(MAV_MISSION_UNSUPPORTED),
    ));
    v.push(case(
        Ground,
        "MISSION_COUNT 1 of type ALL",
        Count(1, MavMissionType::MAV_MISSION_TYPE_ALL),
        Mission(MAV_MISSION_UNSUPPORTED),
    ));

    // --- In flight (AUTO.LOITER at 1 m).
    for (name, p) in [
        ("disarm in flight", disarm),
        ("disarm in flight, p2 NaN", with(1, NAN, disarm)),
        ("disarm in flight, p2 21196.5", with(1, 21196.5, disarm)),
    ] {
        v.push(case(
            Flight,
            name,
            Long(MAV_CMD_COMPONENT_ARM_DISARM, p),
            Ack(MAV_RESULT_TEMPORARILY_REJECTED),
        ));
    }
    v.push(case(
        Flight,
        "ARM_DISARM p1 NaN in flight",
        Long(MAV_CMD_COMPONENT_ARM_DISARM, with(0, NAN, z7)),
        Ack(MAV_RESULT_DENIED),
    ));
    for (name, x) in [
        ("+Inf", INF),
        ("1e30 (beyond the geofence)", 1e30),
        ("150 m AMSL", 150.0),
    ] {
        v.push(case(
            Flight,
            format!("NAV_TAKEOFF in flight, p7 {name}"),
            Long(MAV_CMD_NAV_TAKEOFF, with(6, x, nan7)),
            Ack(MAV_RESULT_DENIED),
        ));
    }
    for (name, p, r) in [
        (
            "latitude 1e30",
            [NAN, 0.0, 0.0, NAN, 1e30, 0.0, NAN],
            MAV_RESULT_DENIED,
        ),
        (
            "longitude -1e30",
            [NAN, 0.0, 0.0, NAN, 32.9858, -1e30, NAN],
            MAV_RESULT_DENIED,
        ),
        (
            "latitude 91",
            [NAN, 0.0, 0.0, NAN, 91.0, 1.0, NAN],
            MAV_RESULT_DENIED,
        ),
        (
            "1.1 km away",
            [NAN, 0.0, 0.0, NAN, 32.9958, -96.75, NAN],
            MAV_RESULT_DENIED,
        ),
        (
            "altitude 1e30",
            [NAN, 0.0, 0.0, NAN, NAN, NAN, 1e30],
            MAV_RESULT_DENIED,
        ),
        (
            "altitude 150 m AMSL (below home)",
            [NAN, 0.0, 0.0, NAN, NAN, NAN, 150.0],
            MAV_RESULT_DENIED,
        ),
        (
            "yaw 1e30 deg",
            [NAN, 0.0, 0.0, 1e30, NAN, NAN, NAN],
            MAV_RESULT_DENIED,
        ),
        (
            "yaw 720 deg",
            [NAN, 0.0, 0.0, 720.0, NAN, NAN, NAN],
            MAV_RESULT_DENIED,
        ),
        ("everything NaN (stay)", nan7, MAV_RESULT_ACCEPTED),
        (
            "altitude -Inf (kept, as NaN)",
            [NAN, 0.0, 0.0, NAN, NAN, NAN, -INF],
            MAV_RESULT_ACCEPTED,
        ),
    ] {
        v.push(case(
            Flight,
            format!("DO_REPOSITION {name}"),
            Long(MAV_CMD_DO_REPOSITION, p),
            Ack(r),
        ));
    }
    let rp = [NAN, 0.0, 0.0, NAN];
    for (name, frame, x, y, z) in [
        ("frame BODY_FRD", MavFrame::MAV_FRAME_BODY_FRD, 0, 0, -1.0),
        (
            "frame MISSION (no position)",
            MavFrame::MAV_FRAME_MISSION,
            0,
            0,
            0.0,
        ),
        (
            "LOCAL_NED x 214 km",
            MavFrame::MAV_FRAME_LOCAL_NED,
            i32::MAX,
            0,
            -1.0,
        ),
        (
            "GLOBAL_INT latitude 91",
            MavFrame::MAV_FRAME_GLOBAL_INT,
            910_000_000,
            1,
            HOME_AMSL + 1.0,
        ),
        (
            "GLOBAL_INT altitude +Inf",
            MavFrame::MAV_FRAME_GLOBAL_INT,
            0,
            0,
            INF,
        ),
    ] {
        v.push(case(
            Flight,
            format!("COMMAND_INT DO_REPOSITION {name}"),
            Int(MAV_CMD_DO_REPOSITION, frame, rp, x, y, z),
            Ack(MAV_RESULT_DENIED),
        ));
    }
    v.push(case(
        Flight,
        "COMMAND_INT DO_REPOSITION frame number 77 (not in MAVLink)",
        IntFrameNumber(MAV_CMD_DO_REPOSITION, 77, rp, 0, 0, -1.0),
        Ack(MAV_RESULT_DENIED),
    ));
    v.push(case(
        Flight,
        "COMMAND_INT NAV_TAKEOFF frame BODY_FRD",
        Int(
            MAV_CMD_NAV_TAKEOFF,
            MavFrame::MAV_FRAME_BODY_FRD,
            [NAN; 4],
            0,
            0,
            -2.0,
        ),
        Ack(MAV_RESULT_DENIED),
    ));
    for (name, a) in [("load", 0.0), ("reset", 2.0)] {
        v.push(case(
            Flight,
            format!("PREFLIGHT_STORAGE {name} while armed"),
            Long(MAV_CMD_PREFLIGHT_STORAGE, with(0, a, z7)),
            Ack(MAV_RESULT_TEMPORARILY_REJECTED),
        ));
    }
    v.push(case(
        Flight,
        "PARAM_SET CTRL_TYPE 1 while armed",
        ParamSet("CTRL_TYPE", common::int_bits(1), int),
        ParamKept,
    ));
    v.push(case(
        Flight,
        "DO_SET_MODE OFFBOARD without a stream, in flight",
        Long(MAV_CMD_DO_SET_MODE, [1.0, 6.0, 0.0, 0.0, 0.0, 0.0, 0.0]),
        Ack(MAV_RESULT_TEMPORARILY_REJECTED),
    ));
    for (name, p) in [
        (
            "main 259 (POSCTL + 256)",
            [1.0, 259.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        ),
        ("main 3.5", [1.0, 3.5, 0.0, 0.0, 0.0, 0.0, 0.0]),
        (
            "main 4 sub 262 (LAND + 256)",
            [1.0, 4.0, 262.0, 0.0, 0.0, 0.0, 0.0],
        ),
        ("base mode 257", [257.0, 3.0, 0.0, 0.0, 0.0, 0.0, 0.0]),
    ] {
        v.push(case(
            Flight,
            format!("DO_SET_MODE {name}"),
            Long(MAV_CMD_DO_SET_MODE, p),
            Ack(MAV_RESULT_DENIED),
        ));
    }
    v.push(case(
        Flight,
        "SET_MODE (legacy) main 4 sub 99",
        SetMode((4 << 16) | (99 << 24)),
        NoAck,
    ));
    v.push(case(
        Flight,
        "MISSION_START first item 65535",
        Long(MAV_CMD_MISSION_START, with(0, 65535.0, z7)),
        Ack(MAV_RESULT_DENIED),
    ));
    v.push(case(
        Flight,
        "DO_CHANGE_SPEED 1e30 in flight",
        Long(
            MAV_CMD_DO_CHANGE_SPEED,
            [1.0, 1e30, -1.0, 0.0, 0.0, 0.0, 0.0],
        ),
        Ack(MAV_RESULT_DENIED),
    ));
    v.push(case(
        Flight,
        "SET_MESSAGE_INTERVAL LOCAL_POSITION_NED NaN in flight",
        Long(
            MAV_CMD_SET_MESSAGE_INTERVAL,
            [lpos, NAN, 0.0, 0.0, 0.0, 0.0, 0.0],
        ),
        Ack(MAV_RESULT_DENIED),
    ));

    // --- Every parameter of the commands that take numbers, NaN / ±Inf /
    // 1e30 in turn, over a base command that changes nothing.
    v.extend(param_sweep());

    // --- OFFBOARD: a bad set-point stream for 0.3 s between good ones.
    let [x, y, z] = h;
    let pv = type_mask::POSITION_VELOCITY;
    let pa = POSITION_ACCELERATION;
    let none = [0.0f32; 3];
    let sps: Vec<(&str, Setpoint)> = vec![
        ("x NaN", sp_pos([NAN, y, z])),
        ("x +Inf", sp_pos([INF, y, z])),
        ("x 1e30 (beyond the geofence)", sp_pos([1e30, y, z])),
        ("x 1e30 with y NaN", sp_pos([1e30, NAN, z])),
        ("y -Inf", sp_pos([x, -INF, z])),
        ("z NaN", sp_pos([x, y, NAN])),
        ("z -1e30 (up)", sp_pos([x, y, -1e30])),
        ("z 1e30 with x NaN", sp_pos([NAN, y, 1e30])),
        ("all positions NaN", sp_pos([NAN; 3])),
        (
            "vx NaN (feed-forward)",
            sp_with(pv, h, [NAN, 0.0, 0.0], none),
        ),
        (
            "vx 1e30 (feed-forward)",
            sp_with(pv, h, [1e30, 0.0, 0.0], none),
        ),
        (
            "vy -Inf (feed-forward)",
            sp_with(pv, h, [0.0, -INF, 0.0], none),
        ),
        (
            "vz 1e30, velocity only",
            sp_with(type_mask::VELOCITY, h, [0.0, 0.0, 1e30], none),
        ),
        (
            "velocity only, all NaN",
            sp_with(type_mask::VELOCITY, h, [NAN; 3], none),
        ),
        (
            "afx 1e30 (feed-forward)",
            sp_with(pa, h, none, [1e30, 0.0, 0.0]),
        ),
        (
            "afz -Inf (feed-forward)",
            sp_with(pa, h, none, [0.0, 0.0, -INF]),
        ),
        (
            "acceleration only, all NaN",
            sp_with(type_mask::ACCELERATION, h, none, [NAN; 3]),
        ),
        (
            "acceleration only, afz 1e30",
            sp_with(type_mask::ACCELERATION, h, none, [0.0, 0.0, 1e30]),
        ),
        ("yaw NaN", sp_pos(h).with_yaw(NAN)),
        ("yaw +Inf", sp_pos(h).with_yaw(INF)),
        ("yaw 1e30", sp_pos(h).with_yaw(1e30)),
        ("yaw rate 1e30", sp_pos(h).with_yaw_rate(1e30)),
        ("yaw rate NaN", sp_pos(h).with_yaw_rate(NAN)),
        (
            "every field NaN, nothing masked",
            Setpoint {
                mask: 0,
                vel: [NAN; 3],
                acc: [NAN; 3],
                yaw: NAN,
                yaw_rate: NAN,
                ..sp_pos([NAN; 3])
            },
        ),
        (
            "everything masked",
            Setpoint {
                mask: 0x0fff,
                ..sp_pos([5.0, 5.0, -2.0])
            },
        ),
        (
            "frame BODY_FRD",
            sp_pos([1.0, 0.0, 0.0]).in_frame(MavFrame::MAV_FRAME_BODY_FRD),
        ),
        (
            "frame GLOBAL_INT",
            sp_pos([1.0, 0.0, -1.0]).in_frame(MavFrame::MAV_FRAME_GLOBAL_INT),
        ),
    ];
    for (name, sp) in sps {
        v.push(case(
            Offboard,
            format!("SET_POSITION_TARGET_LOCAL_NED {name}"),
            Stream(sp, 1),
            Hold,
        ));
    }
    v.push(case(
        Offboard,
        "SET_POSITION_TARGET_LOCAL_NED 2 m away, to system 42",
        Stream(sp_pos([x + 2.0, y, z]), 42),
        Hold,
    ));
    v
}

/// Heading tolerance of the hold, rad (5°): the estimate's heading noise is
/// about 1° σ (a still vehicle on the floor shows up to 2° from the mean), so
/// noise stays inside; a yaw set-point that got through (1e30 rad is some
/// arbitrary heading) turns the vehicle by tens of degrees.
const HOLD_YAW_TOL_RAD: f32 = 0.087;

fn same_items(a: &[MISSION_ITEM_INT_DATA], b: &[MISSION_ITEM_INT_DATA]) -> bool {
    a.len() == b.len()
        && a.iter().zip(b).all(|(p, q)| {
            let f = |i: &MISSION_ITEM_INT_DATA| {
                (
                    i.seq,
                    i.frame as u8,
                    i.command as u16,
                    [i.param1, i.param2, i.param3, i.param4].map(f32::to_bits),
                    i.x,
                    i.y,
                    i.z.to_bits(),
                )
            };
            f(p) == f(q)
        })
}

struct Report {
    rows: Vec<String>,
    failures: Vec<String>,
}

impl Report {
    fn row(&mut self, phase: Phase, name: &str, expect: &str, got: &str, problem: Option<String>) {
        let mark = if problem.is_some() { "FAIL" } else { "ok" };
        let row = format!("| {phase:?} | {name} | {expect} | {got} | {mark} |");
        eprintln!("{row}");
        if let Some(p) = &problem {
            eprintln!("    {p}");
        }
        self.rows.push(row);
        if let Some(p) = problem {
            self.failures.push(format!("{phase:?} / {name}: {p}"));
        }
    }
}

/// Runs the cases of `phase` in table order against the vehicle.
fn run_phase(
    g: &mut Gcs,
    side: &UdpClient,
    cases: &[Case],
    phase: Phase,
    hold: [f32; 3],
    good_sp: &Setpoint,
    report: &mut Report,
) {
    // The heading held: the mean of half a second of ATTITUDE (20 Hz), the
    // off-board stream kept going meanwhile.
    let offboard = phase == Phase::Offboard;
    let since = g.rx.len();
    if offboard {
        stream_for(g, good_sp, g.system_id, Duration::from_millis(500));
    } else {
        g.pump(Duration::from_millis(500));
    }
    let yaws: Vec<f32> = g.rx[since..]
        .iter()
        .filter_map(|m| match m {
            MavMessage::ATTITUDE(a) => Some(a.yaw),
            _ => None,
        })
        .collect();
    assert!(!yaws.is_empty(), "no ATTITUDE in 0.5 s");
    let yaw = yaws[0] + yaws.iter().map(|y| wrap_pi(y - yaws[0])).sum::<f32>() / yaws.len() as f32;
    let mut before = read_state(g).expect("state at the phase start");
    let (mode, armed) = match phase {
        Phase::NoMission | Phase::Ground => (px4_mode::POSCTL, false),
        Phase::Flight => (px4_mode::LOITER, true),
        Phase::Offboard => (px4_mode::OFFBOARD, true),
    };
    assert!(
        before.custom_mode == mode && before.armed == armed,
        "{phase:?} phase: the vehicle is not in its state ({mode:#x}, armed {armed}): {before:?}; texts {:?}",
        g.full_texts()
    );
    for c in cases.iter().filter(|c| c.phase == phase) {
        let since = g.rx.len();
        let answer = run_input(g, side, &c.input, good_sp);
        if offboard {
            stream_for(g, good_sp, g.system_id, Duration::from_millis(100));
        }
        let after = read_state(g);
        if let Some(Ok(Some(status))) = g.child.as_mut().map(|c| c.try_wait()) {
            let (_, stderr) = g.stop();
            panic!(
                "the vehicle died ({status}) after case '{}':\n{stderr}",
                c.name
            );
        }
        let (dp, dy) = hold_error(g, since, hold, yaw);
        let got = match &answer {
            Ok(a) => a.clone(),
            Err(e) => format!("error: {e}"),
        };
        let mut problems = Vec::new();
        match &answer {
            Ok(a) if answer_ok(c.expect, a, &before, &c.input) => {}
            Ok(a) => problems.push(format!("answer {a}, want {}", expected_text(c.expect))),
            Err(e) => problems.push(e.clone()),
        }
        match &after {
            Ok(s) if *s == before => {}
            Ok(s) => problems.push(format!("state changed: {before:?} -> {s:?}")),
            Err(e) => problems.push(format!("state unreadable: {e}")),
        }
        if dp > HOLD_TOL_M {
            problems.push(format!("position left the hold by {dp:.3} m"));
        }
        if dy > HOLD_YAW_TOL_RAD {
            problems.push(format!("heading left the hold by {dy:.3} rad"));
        }
        let got = format!(
            "{got} (hold within {:.1} mm, {:.2}°)",
            dp * 1e3,
            dy.to_degrees()
        );
        let problem = (!problems.is_empty()).then(|| problems.join("; "));
        report.row(phase, &c.name, &expected_text(c.expect), &got, problem);
        if let Ok(s) = after {
            before = s;
        }
    }
}

/// Every case of the catalogue against one vehicle: on the floor without and
/// with a mission, hovering in AUTO.LOITER, hovering in OFFBOARD.
#[test]
fn catalogue_of_bad_inputs() {
    let t0 = Instant::now();
    let cases = catalogue([0.0, 0.0, -1.0]);
    let mut g = healthy_vehicle("hostile-catalogue", Vec::new());
    let sys = g.system_id;
    let side = UdpClient::new(g.vehicle.expect("vehicle address"));
    let mut report = Report {
        rows: Vec::new(),
        failures: Vec::new(),
    };
    let floor = {
        let p = g.local_position().expect("LOCAL_POSITION_NED");
        [p.x, p.y, p.z]
    };
    let floor_sp = sp_pos(floor);
    run_phase(
        &mut g,
        &side,
        &cases,
        Phase::NoMission,
        floor,
        &floor_sp,
        &mut report,
    );

    let m0 = mission_m0();
    let up = g.upload_mission(&m0);
    assert_eq!(
        up.result(),
        Some(MavMissionResult::MAV_MISSION_ACCEPTED),
        "M0 upload; texts {:?}",
        g.full_texts()
    );
    run_phase(
        &mut g,
        &side,
        &cases,
        Phase::Ground,
        floor,
        &floor_sp,
        &mut report,
    );
    let back = g
        .download_mission()
        .expect("M0 downloads after the bad uploads");
    if !same_items(&back, &m0) {
        report
            .failures
            .push(format!("stored mission changed: {back:?}"));
    }
    let t_ground = t0.elapsed();

    let hold = hover(&mut g);
    let good = sp_pos(hold);
    run_phase(
        &mut g,
        &side,
        &cases,
        Phase::Flight,
        hold,
        &good,
        &mut report,
    );
    let t_flight = t0.elapsed();

    // OFFBOARD: a position stream at the hover point first (PX4's rule).
    stream_for(&mut g, &good, sys, secs(1));
    let r = g.command(
        MavCmd::MAV_CMD_DO_SET_MODE,
        [1.0, 6.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    );
    assert_eq!(
        r,
        Some(MavResult::MAV_RESULT_ACCEPTED),
        "OFFBOARD; texts {:?}",
        g.full_texts()
    );
    stream_for(&mut g, &good, sys, secs(1));
    run_phase(
        &mut g,
        &side,
        &cases,
        Phase::Offboard,
        hold,
        &good,
        &mut report,
    );
    stream_for(&mut g, &good, sys, Duration::from_millis(200));
    let back = g.download_mission().expect("M0 still downloads");
    if !same_items(&back, &m0) {
        report
            .failures
            .push(format!("stored mission changed in flight: {back:?}"));
    }

    let (code, stderr) = g.stop();
    eprintln!(
        "{} cases; wall time: floor {:.1} s, to the end of the AUTO.LOITER cases {:.1} s, total {:.1} s",
        report.rows.len(),
        t_ground.as_secs_f64(),
        t_flight.as_secs_f64(),
        t0.elapsed().as_secs_f64()
    );
    if let Some(l) = exit_line(&stderr) {
        eprintln!("exit line: {l:?}");
    }
    assert!(!stderr.contains("panicked"), "panic: {stderr}");
    assert_eq!(code, Some(130), "exit code after SIGINT; stderr: {stderr}");
    assert!(
        report.rows.len() >= 40,
        "the catalogue has {} cases",
        report.rows.len()
    );
    assert!(
        report.failures.is_empty(),
        "{} of {} cases failed:\n{}",
        report.failures.len(),
        report.rows.len(),
        report.failures.join("\n")
    );
}
