use super::rtt::temp_socket_path;
use super::*;
use crate::hil::{
    encode_actuators, encode_heartbeat, encode_imu, encode_mocap, ActuatorMsg, ImuMsg, MocapMsg,
};
use crate::{Mat3, Vec3};
use mavlink::dialects::common::MavMessage;
use mavlink::{MavHeader, Message, MAV_STX_V2};
use std::io::{self, Write};
use std::net::{SocketAddr, TcpListener};
use std::time::{Duration, Instant};

fn pair(kind: &str) -> (Link, Link) {
    let ep = match kind {
        "tcp" => Endpoint::Tcp(SocketAddr::from(([127, 0, 0, 1], 0))),
        _ => Endpoint::Unix(temp_socket_path("test")),
    };
    let l = Listener::bind(&ep).unwrap();
    let ep = l.local_endpoint();
    if let Endpoint::Tcp(a) = ep {
        assert_ne!(a.port(), 0, "local_endpoint must report the real port");
    }
    let t = std::thread::spawn(move || l.accept().unwrap());
    let c = Link::connect(&ep, Duration::from_secs(2)).unwrap();
    (c, t.join().unwrap())
}

fn mixed(i: usize) -> MavMessage {
    match i % 3 {
        0 => encode_imu(&ImuMsg {
            time_us: i as u64,
            gyro_radps: Vec3::new(0.1, 0.2, 0.3),
            accel_mps2: Vec3::new(0.0, 0.0, 9.81),
        }),
        1 => encode_mocap(&MocapMsg {
            time_us: i as u64,
            pos_m: Vec3::new(1.0, 2.0, 3.0),
            vel_mps: Vec3::zeros(),
            rot: Mat3::identity(),
        }),
        _ => encode_actuators(&ActuatorMsg {
            time_us: i as u64,
            rotor_frac: [0.5; 4],
            armed: true,
            lockstep: true,
        }),
    }
}

fn time_of(m: &MavMessage) -> u64 {
    match m {
        MavMessage::HIL_SENSOR(d) => d.time_usec,
        MavMessage::ODOMETRY(d) => d.time_usec,
        MavMessage::HIL_ACTUATOR_CONTROLS(d) => d.time_usec,
        _ => u64::MAX,
    }
}

fn thousand_in_order(kind: &str) {
    let (mut a, mut b) = pair(kind);
    a.set_ids(7, 42);
    const N: usize = 1000;
    // Writer on its own thread: 1000 messages exceed the socket buffers
    // (~100 KB), so a single thread would deadlock writing before reading.
    let w = std::thread::spawn(move || {
        for i in 0..N {
            a.send(&mixed(i)).unwrap();
        }
        a.flush().unwrap();
        a.stats()
    });
    for i in 0..N {
        let (h, m) = b.recv().unwrap();
        assert_eq!(time_of(&m), i as u64);
        assert_eq!(m.message_id(), mixed(i).message_id());
        assert_eq!((h.system_id, h.component_id), (7, 42));
        // Sequence increments by one per message, wrapping at 256.
        assert_eq!(h.sequence, (i % 256) as u8);
    }
    let tx = w.join().unwrap();
    let rx = b.stats();
    assert_eq!(tx.tx_msgs, N as u64);
    assert_eq!(rx.rx_msgs, N as u64);
    assert_eq!(rx.rx_bytes, tx.tx_bytes);
    assert_eq!((rx.rx_dropped, rx.rx_skipped_bytes), (0, 0));
    // The writer is gone: EOF.
    assert!(matches!(b.recv(), Err(LinkError::Closed)));
}

#[test]
fn tcp_thousand_messages_in_order() {
    thousand_in_order("tcp");
}

#[test]
fn unix_thousand_messages_in_order() {
    thousand_in_order("unix");
}

/// One valid frame's bytes as the crate frames them.
fn frame_bytes(msg: &MavMessage) -> Vec<u8> {
    let mut v = Vec::new();
    mavlink::write_v2_msg(&mut v, MavHeader::default(), msg).unwrap();
    v
}

fn garbage_and_bad_crc_are_skipped(kind: &str) {
    let (a, mut b) = pair(kind);
    let mut raw = a.writer.get_ref().try_clone().unwrap();
    // Garbage without a 0xFD marker: one junk stretch of exactly 17 bytes.
    let garbage: Vec<u8> = (0u8..17).map(|i| i.wrapping_mul(37)).collect();
    assert!(!garbage.contains(&MAV_STX_V2));
    let first = frame_bytes(&encode_heartbeat(3));
    let mut corrupted = frame_bytes(&mixed(0));
    let k = corrupted.len() - 1;
    corrupted[k] ^= 0x5A; // CRC high byte
    let after = frame_bytes(&mixed(2));
    // A fake marker claiming a 200-byte payload, then the valid frame: the
    // scanner must not wait for 200 bytes that never come (lockstep).
    let liar = [MAV_STX_V2, 200, 0, 0, 0];
    let last = frame_bytes(&encode_heartbeat(4));
    let mut stream = Vec::new();
    stream.extend_from_slice(&garbage);
    stream.extend_from_slice(&first);
    stream.extend_from_slice(&corrupted);
    stream.extend_from_slice(&after);
    stream.extend_from_slice(&liar);
    stream.extend_from_slice(&last);
    raw.write_all(&stream).unwrap();
    raw.flush().unwrap();

    b.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
    let (_, m) = b.recv().unwrap();
    assert!(matches!(m, MavMessage::HEARTBEAT(ref d) if d.system_status as u8 == 3));
    assert_eq!(b.stats().rx_dropped, 1); // the garbage
    let (_, m) = b.recv().unwrap();
    assert_eq!(m.message_id(), mixed(2).message_id());
    assert_eq!(b.stats().rx_dropped, 2); // + the corrupted frame
    let (_, m) = b.recv().unwrap();
    assert!(matches!(m, MavMessage::HEARTBEAT(ref d) if d.system_status as u8 == 4));
    let s = b.stats();
    assert_eq!(s.rx_dropped, 3); // + the liar
    assert_eq!(s.rx_msgs, 3);
    assert_eq!(
        s.rx_skipped_bytes,
        (garbage.len() + corrupted.len() + liar.len()) as u64
    );
    assert_eq!(s.rx_bytes, stream.len() as u64);
    drop(raw);
    drop(a);
    assert!(matches!(b.recv(), Err(LinkError::Closed)));
}

#[test]
fn tcp_garbage_and_bad_crc_are_skipped() {
    garbage_and_bad_crc_are_skipped("tcp");
}

#[test]
fn unix_garbage_and_bad_crc_are_skipped() {
    garbage_and_bad_crc_are_skipped("unix");
}

#[test]
fn split_frames_reassemble() {
    // Byte-at-a-time delivery must still produce the message (TCP may split
    // anywhere).
    let (a, mut b) = pair("unix");
    let mut raw = a.writer.get_ref().try_clone().unwrap();
    let bytes = frame_bytes(&mixed(1));
    let w = std::thread::spawn(move || {
        for byte in bytes {
            raw.write_all(&[byte]).unwrap();
            std::thread::sleep(Duration::from_micros(200));
        }
    });
    let (_, m) = b.recv().unwrap();
    assert_eq!(time_of(&m), 1);
    assert_eq!(b.stats().rx_dropped, 0);
    w.join().unwrap();
}

#[test]
fn timeout_is_not_fatal() {
    let (mut a, mut b) = pair("tcp");
    b.set_read_timeout(Some(Duration::from_millis(30))).unwrap();
    let t0 = Instant::now();
    assert!(matches!(b.recv(), Err(LinkError::Timeout)));
    // SO_RCVTIMEO granularity is a scheduler tick: ≥ 30 ms, well under 1 s.
    let dt = t0.elapsed();
    assert!(
        dt >= Duration::from_millis(25) && dt < Duration::from_secs(1),
        "{dt:?}"
    );
    a.send(&mixed(0)).unwrap();
    a.flush().unwrap();
    assert_eq!(time_of(&b.recv().unwrap().1), 0);
}

#[test]
fn connect_to_nobody_fails_after_the_window() {
    // Bind then drop to get a port that (almost surely) nobody listens on.
    let port = TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let ep = Endpoint::Tcp(SocketAddr::from(([127, 0, 0, 1], port)));
    let t0 = Instant::now();
    let r = Link::connect(&ep, Duration::from_millis(100));
    let dt = t0.elapsed();
    assert!(r.is_err());
    // Retries for the full window, then gives up within one 20 ms retry
    // period (+ scheduling slack).
    assert!(
        dt >= Duration::from_millis(100) && dt < Duration::from_millis(400),
        "{dt:?}"
    );

    let ep = Endpoint::Unix(temp_socket_path("nobody"));
    let t0 = Instant::now();
    assert!(Link::connect(&ep, Duration::from_millis(100)).is_err());
    assert!(t0.elapsed() >= Duration::from_millis(100));
}

#[test]
fn unix_bind_replaces_stale_socket_but_not_files() {
    let p = temp_socket_path("stale");
    let ep = Endpoint::Unix(p.clone());
    // A stale socket: bound and leaked (as after a crash).
    std::mem::forget(Listener::bind(&ep).unwrap());
    assert!(p.exists());
    let l = Listener::bind(&ep).unwrap();
    drop(l);
    assert!(!p.exists(), "drop removes the socket file");
    std::fs::write(&p, b"not a socket").unwrap();
    assert_eq!(
        Listener::bind(&ep).unwrap_err().kind(),
        io::ErrorKind::AlreadyExists
    );
    std::fs::remove_file(&p).unwrap();
}

#[test]
fn endpoint_parse_display_round_trip() {
    for s in ["tcp:127.0.0.1:4560", "tcp:[::1]:14540", "unix:/tmp/x.sock"] {
        let ep: Endpoint = s.parse().unwrap();
        assert_eq!(ep.to_string(), s);
    }
    assert_eq!(
        "tcp:127.0.0.1:4560".parse::<Endpoint>().unwrap(),
        Endpoint::Tcp(SocketAddr::from(([127, 0, 0, 1], 4560)))
    );
    let e = "tcp:nonsense".parse::<Endpoint>().unwrap_err();
    assert!(matches!(e, EndpointParseError::TcpAddr { .. }));
    assert!(e.to_string().contains("\"nonsense\""), "{e}");
    let e = "ftp:x".parse::<Endpoint>().unwrap_err();
    assert!(e.to_string().contains("tcp:<ip>:<port>"), "{e}");
    assert!("unix:".parse::<Endpoint>().is_err());
}

#[test]
fn round_trip_is_measured() {
    for kind in ["tcp", "unix"] {
        let d = measure_round_trip(kind, 50).unwrap();
        // Loopback RTT is tens of µs; 50 ms would mean something is broken
        // (e.g. Nagle's 40 ms delay with TCP_NODELAY missing).
        assert!(
            d > Duration::ZERO && d < Duration::from_millis(50),
            "{kind}: {d:?}"
        );
    }
    assert!(measure_round_trip("udp", 1).is_err());
}
