//! Loopback round-trip measurement: the transport cost of one lockstep step.

use super::{Endpoint, Link, LinkError, Listener};
use crate::hil::{encode_actuators, encode_imu, ActuatorMsg, HilMsg, ImuMsg};
use mavlink::dialects::common::MavMessage;
use std::io;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// A temporary Unix socket path unique to this process and call.
pub(super) fn temp_socket_path(tag: &str) -> PathBuf {
    use std::sync::atomic::{AtomicU32, Ordering};
    static COUNTER: AtomicU32 = AtomicU32::new(0);
    let k = COUNTER.fetch_add(1, Ordering::Relaxed);
    std::env::temp_dir().join(format!("simlink-{tag}-{}-{k}.sock", std::process::id()))
}

/// Median round trip of one HIL_SENSOR out and one HIL_ACTUATOR_CONTROLS back
/// over loopback (`"tcp"`: 127.0.0.1, `"unix"`: a temp socket), with an echo
/// thread as the peer: the transport cost of one lockstep step. Runs 10 % (at
/// least 10) warm-up round trips first.
pub fn measure_round_trip(ep_kind: &str, n: usize) -> io::Result<Duration> {
    measure_round_trip_with(ep_kind, n, None)
}

/// As [`measure_round_trip`], with both ends busy-polling for up to `busy_poll`
/// (see [`Link::set_busy_poll`]): the transport cost the lockstep link pays at
/// `--speed max`.
pub fn measure_round_trip_with(
    ep_kind: &str,
    n: usize,
    busy_poll: Option<Duration>,
) -> io::Result<Duration> {
    if n == 0 {
        return Err(io::Error::new(io::ErrorKind::InvalidInput, "n must be > 0"));
    }
    let ep = match ep_kind {
        "tcp" => Endpoint::Tcp(SocketAddr::from(([127, 0, 0, 1], 0))),
        "unix" => Endpoint::Unix(temp_socket_path("rtt")),
        other => {
            return Err(io::Error::new(
                io::ErrorKind::InvalidInput,
                format!("ep_kind {other:?}: expected \"tcp\" or \"unix\""),
            ))
        }
    };
    let listener = Listener::bind(&ep)?;
    let ep = listener.local_endpoint();
    let echo = std::thread::spawn(move || -> io::Result<()> {
        let mut link = listener.accept()?;
        link.set_busy_poll(busy_poll)?;
        let reply = encode_actuators(&ActuatorMsg {
            time_us: 0,
            rotor_frac: [0.5; 4],
            armed: true,
            lockstep: true,
        });
        loop {
            match link.recv() {
                Ok((_, MavMessage::HIL_SENSOR(_))) => {
                    link.send(&reply)?;
                    link.flush()?;
                }
                Ok(_) => {}
                Err(LinkError::Closed) => return Ok(()),
                Err(LinkError::Io(e)) => return Err(e),
                Err(LinkError::Timeout) => return Err(io::ErrorKind::TimedOut.into()),
            }
        }
    });
    let mut link = Link::connect(&ep, Duration::from_secs(2))?;
    link.set_busy_poll(busy_poll)?;
    link.set_read_timeout(Some(Duration::from_secs(5)))?;
    let imu = encode_imu(&ImuMsg {
        time_us: 0,
        gyro_radps: crate::Vec3::new(0.01, -0.02, 0.03),
        accel_mps2: crate::Vec3::new(0.0, 0.0, qball::GRAVITY_MPS2),
    });
    let warmup = (n / 10).max(10);
    let mut samples = Vec::with_capacity(n);
    for i in 0..warmup + n {
        let t0 = Instant::now();
        link.send(&imu)?;
        link.flush()?;
        loop {
            match link.recv() {
                Ok((_, m)) => {
                    if matches!(
                        crate::hil::decode(&m, &Default::default()),
                        Ok(HilMsg::Actuators(_))
                    ) {
                        break;
                    }
                }
                Err(LinkError::Io(e)) => return Err(e),
                Err(e) => return Err(io::Error::other(e.to_string())),
            }
        }
        if i >= warmup {
            samples.push(t0.elapsed());
        }
    }
    link.shutdown()?;
    drop(link);
    match echo.join() {
        Ok(r) => r?,
        Err(_) => return Err(io::Error::other("echo thread panicked")),
    }
    samples.sort_unstable();
    Ok(samples[samples.len() / 2])
}
