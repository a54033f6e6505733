//! A blocking MAVLink 2 byte stream over TCP or a Unix socket, as PX4's
//! simulator interface uses in lockstep (the sim is the server, the autopilot
//! connects).
//!
//! Sending uses the mavlink crate's framing (`write_v2_msg`) into a `BufWriter`,
//! so a step's messages leave in one syscall at [`Link::flush`]. Receiving uses
//! our own frame scanner over a fixed 16 KiB buffer: it has to *count* what it
//! skips (`rx_dropped`, `rx_skipped_bytes`), which the crate's reader does
//! silently, and it re-synchronises on the next valid frame instead of waiting
//! for the bytes a corrupted length field promised (which, in lockstep, would
//! deadlock). CRCs are checked with the crate's `calculate_crc` and the
//! dialect's CRC_EXTRA; payloads are parsed by the dialect. Neither path
//! allocates after construction.

use crate::hil::{encode_actuators, encode_imu, ActuatorMsg, HilMsg, ImuMsg};
use mavlink::consts::{v2, CHECKSUM_SIZE, MAX_FRAME_SIZE, STX_SIZE};
use mavlink::dialects::common::MavMessage;
use mavlink::{MavHeader, MavlinkVersion, Message, MAV_STX_V2};
use std::fmt;
use std::io::{self, BufWriter, Read, Write};
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::os::unix::fs::FileTypeExt;
use std::os::unix::net::{UnixListener, UnixStream};
use std::path::PathBuf;
use std::str::FromStr;
use std::time::{Duration, Instant};

/// Where a link lives: `tcp:127.0.0.1:4560` or `unix:/tmp/qball.sock`.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub enum Endpoint {
    Tcp(SocketAddr),
    Unix(PathBuf),
}

/// Why an endpoint string did not parse.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum EndpointParseError {
    #[error("endpoint {0:?}: expected \"tcp:<ip>:<port>\" or \"unix:<path>\"")]
    Scheme(String),
    #[error("endpoint {input:?}: {addr:?} is not an <ip>:<port> socket address ({reason})")]
    TcpAddr {
        input: String,
        addr: String,
        reason: String,
    },
    #[error("endpoint {0:?}: empty unix socket path")]
    EmptyPath(String),
}

impl FromStr for Endpoint {
    type Err = EndpointParseError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        if let Some(addr) = s.strip_prefix("tcp:") {
            addr.parse::<SocketAddr>()
                .map(Endpoint::Tcp)
                .map_err(|e| EndpointParseError::TcpAddr {
                    input: s.to_owned(),
                    addr: addr.to_owned(),
                    reason: e.to_string(),
                })
        } else if let Some(path) = s.strip_prefix("unix:") {
            if path.is_empty() {
                Err(EndpointParseError::EmptyPath(s.to_owned()))
            } else {
                Ok(Endpoint::Unix(PathBuf::from(path)))
            }
        } else {
            Err(EndpointParseError::Scheme(s.to_owned()))
        }
    }
}

impl fmt::Display for Endpoint {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Endpoint::Tcp(a) => write!(f, "tcp:{a}"),
            Endpoint::Unix(p) => write!(f, "unix:{}", p.display()),
        }
    }
}

/// Either socket type, so one `Link` serves both.
#[derive(Debug)]
enum Stream {
    Tcp(TcpStream),
    Unix(UnixStream),
}

impl Stream {
    fn try_clone(&self) -> io::Result<Stream> {
        Ok(match self {
            Stream::Tcp(s) => Stream::Tcp(s.try_clone()?),
            Stream::Unix(s) => Stream::Unix(s.try_clone()?),
        })
    }

    fn set_read_timeout(&self, t: Option<Duration>) -> io::Result<()> {
        match self {
            Stream::Tcp(s) => s.set_read_timeout(t),
            Stream::Unix(s) => s.set_read_timeout(t),
        }
    }

    fn shutdown(&self) -> io::Result<()> {
        match self {
            Stream::Tcp(s) => s.shutdown(std::net::Shutdown::Both),
            Stream::Unix(s) => s.shutdown(std::net::Shutdown::Both),
        }
    }
}

impl Read for Stream {
    #[inline]
    fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        match self {
            Stream::Tcp(s) => s.read(buf),
            Stream::Unix(s) => s.read(buf),
        }
    }
}

impl Write for Stream {
    #[inline]
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        match self {
            Stream::Tcp(s) => s.write(buf),
            Stream::Unix(s) => s.write(buf),
        }
    }

    #[inline]
    fn flush(&mut self) -> io::Result<()> {
        match self {
            Stream::Tcp(s) => s.flush(),
            Stream::Unix(s) => s.flush(),
        }
    }
}

#[derive(Debug)]
enum ListenerInner {
    Tcp(TcpListener, SocketAddr),
    Unix(UnixListener, PathBuf),
}

/// A bound server socket (the sim side).
#[derive(Debug)]
pub struct Listener {
    inner: ListenerInner,
}

impl Listener {
    /// Binds. For a Unix socket a stale socket file left by a crashed run is
    /// removed first; a path that exists and is *not* a socket is an error
    /// (we never delete a user's file).
    pub fn bind(ep: &Endpoint) -> io::Result<Listener> {
        let inner = match ep {
            Endpoint::Tcp(addr) => {
                let l = TcpListener::bind(addr)?;
                let local = l.local_addr()?;
                ListenerInner::Tcp(l, local)
            }
            Endpoint::Unix(path) => {
                match std::fs::symlink_metadata(path) {
                    Ok(md) if md.file_type().is_socket() => std::fs::remove_file(path)?,
                    Ok(_) => {
                        return Err(io::Error::new(
                            io::ErrorKind::AlreadyExists,
                            format!("{} exists and is not a socket", path.display()),
                        ))
                    }
                    Err(e) if e.kind() == io::ErrorKind::NotFound => {}
                    Err(e) => return Err(e),
                }
                ListenerInner::Unix(UnixListener::bind(path)?, path.clone())
            }
        };
        Ok(Listener { inner })
    }

    /// Waits for one peer (or returns WouldBlock when non-blocking).
    pub fn accept(&self) -> io::Result<Link> {
        let stream = match &self.inner {
            ListenerInner::Tcp(l, _) => {
                let (s, _) = l.accept()?;
                s.set_nonblocking(false)?;
                s.set_nodelay(true)?;
                Stream::Tcp(s)
            }
            ListenerInner::Unix(l, _) => {
                let (s, _) = l.accept()?;
                s.set_nonblocking(false)?;
                Stream::Unix(s)
            }
        };
        Link::from_stream(stream)
    }

    /// The bound endpoint, with the real port when port 0 was asked for.
    pub fn local_endpoint(&self) -> Endpoint {
        match &self.inner {
            ListenerInner::Tcp(_, a) => Endpoint::Tcp(*a),
            ListenerInner::Unix(_, p) => Endpoint::Unix(p.clone()),
        }
    }

    /// Non-blocking accept, so a sim can poll for its autopilot while doing
    /// other work. Accepted links are always blocking.
    pub fn set_nonblocking(&self, nonblocking: bool) -> io::Result<()> {
        match &self.inner {
            ListenerInner::Tcp(l, _) => l.set_nonblocking(nonblocking),
            ListenerInner::Unix(l, _) => l.set_nonblocking(nonblocking),
        }
    }
}

impl Drop for Listener {
    /// Removes the Unix socket file (established links are unaffected), so
    /// runs don't leave sockets behind in /tmp.
    fn drop(&mut self) {
        if let ListenerInner::Unix(_, p) = &self.inner {
            let _ = std::fs::remove_file(p);
        }
    }
}

/// Counters of one link.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LinkStats {
    /// Valid messages returned by [`Link::recv`].
    pub rx_msgs: u64,
    /// Stretches of unusable bytes skipped between valid messages (garbage,
    /// bad CRC, unknown message id, bad enum value, unsupported flags). A
    /// corrupted frame followed directly by garbage counts once.
    pub rx_dropped: u64,
    pub tx_msgs: u64,
    pub rx_bytes: u64,
    pub tx_bytes: u64,
    /// Total bytes skipped in those stretches (an addition to the brief's fields).
    pub rx_skipped_bytes: u64,
}

/// Why [`Link::recv`] returned without a message.
#[derive(Debug, thiserror::Error)]
pub enum LinkError {
    /// The peer closed the stream (EOF).
    #[error("link closed by peer")]
    Closed,
    /// No complete message within the read timeout; the link stays usable.
    #[error("link read timed out")]
    Timeout,
    #[error("link i/o error: {0}")]
    Io(#[from] io::Error),
}

/// Receive buffer size. Many frames fit, so one read drains a burst.
const RX_BUF_LEN: usize = 16 * 1024;

/// Outcome of looking at the bytes after a frame marker.
enum Candidate {
    /// Not enough bytes yet to decide.
    Incomplete,
    /// Cannot be a valid frame: skip the marker byte and rescan.
    Bad,
    /// CRC-valid frame of `len` bytes.
    Valid {
        len: usize,
        msg_id: u32,
        header: MavHeader,
        payload: (usize, usize),
    },
}

/// Checks a MAVLink 2 frame candidate starting at `c[0] == 0xFD`.
fn check_candidate(c: &[u8]) -> Candidate {
    if c.len() < STX_SIZE + v2::MIN_HEADER_SIZE {
        return Candidate::Incomplete;
    }
    let iflags = c[v2::INCOMPAT_FLAGS_OFFSET];
    if iflags & !v2::SUPPORTED_IFLAGS != 0 {
        return Candidate::Bad;
    }
    let sysid32 = iflags & v2::IFLAG_SYSID32 != 0;
    let header_len = v2::MIN_HEADER_SIZE
        + if sysid32 {
            v2::SYSID32_EXTRA_HEADER_SIZE
        } else {
            0
        };
    let sig_len = if iflags & v2::IFLAG_SIGNED != 0 {
        v2::SIGNATURE_SIZE
    } else {
        0
    };
    let payload_len = usize::from(c[1]);
    let cks = STX_SIZE + header_len + payload_len;
    let len = cks + CHECKSUM_SIZE + sig_len;
    if c.len() < len {
        return Candidate::Incomplete;
    }
    let (system_id, component_id, id_at) = if sysid32 {
        (u32::from_le_bytes([c[5], c[6], c[7], c[8]]), c[9], 10)
    } else {
        (u32::from(c[5]), c[6], 7)
    };
    let msg_id = u32::from_le_bytes([c[id_at], c[id_at + 1], c[id_at + 2], 0]);
    let crc = mavlink::calculate_crc(&c[STX_SIZE..cks], MavMessage::extra_crc(msg_id));
    if crc != u16::from_le_bytes([c[cks], c[cks + 1]]) {
        return Candidate::Bad;
    }
    Candidate::Valid {
        len,
        msg_id,
        header: MavHeader {
            system_id,
            component_id,
            sequence: c[4],
        },
        payload: (STX_SIZE + header_len, cks),
    }
}

/// Position of the first MAVLink 2 marker in `b`.
#[inline]
fn find_marker(b: &[u8]) -> Option<usize> {
    b.iter().position(|&x| x == MAV_STX_V2)
}

/// A connected MAVLink 2 stream.
pub struct Link {
    reader: Stream,
    writer: BufWriter<Stream>,
    rx: Box<[u8]>,
    start: usize,
    end: usize,
    /// Bytes were skipped since the last valid message (one `rx_dropped` is
    /// counted when the next valid message arrives, or at EOF).
    in_junk: bool,
    header: MavHeader,
    stats: LinkStats,
    /// Spin on a nonblocking socket this long before backing off (lockstep at
    /// full speed); None = ordinary blocking reads.
    busy_poll: Option<Duration>,
}

impl fmt::Debug for Link {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Link")
            .field("stream", &self.reader)
            .field("header", &self.header)
            .field("stats", &self.stats)
            .finish()
    }
}

impl Link {
    fn from_stream(stream: Stream) -> io::Result<Link> {
        let reader = stream.try_clone()?;
        Ok(Link {
            reader,
            writer: BufWriter::with_capacity(4096, stream),
            rx: vec![0u8; RX_BUF_LEN].into_boxed_slice(),
            start: 0,
            end: 0,
            in_junk: false,
            header: MavHeader {
                system_id: 1,
                component_id: 1,
                sequence: 0,
            },
            stats: LinkStats::default(),
            busy_poll: None,
        })
    }

    /// Connects, retrying every 20 ms until `retry_for` has passed (the sim may
    /// still be starting). Returns the last connect error after the window.
    pub fn connect(ep: &Endpoint, retry_for: Duration) -> io::Result<Link> {
        let deadline = Instant::now() + retry_for;
        loop {
            let attempt = match ep {
                Endpoint::Tcp(addr) => {
                    let left = deadline.saturating_duration_since(Instant::now());
                    TcpStream::connect_timeout(addr, left.max(Duration::from_millis(20))).and_then(
                        |s| {
                            s.set_nodelay(true)?;
                            Ok(Stream::Tcp(s))
                        },
                    )
                }
                Endpoint::Unix(p) => UnixStream::connect(p).map(Stream::Unix),
            };
            match attempt {
                Ok(s) => return Link::from_stream(s),
                Err(e) => {
                    if Instant::now() >= deadline {
                        return Err(e);
                    }
                    std::thread::sleep(Duration::from_millis(20));
                }
            }
        }
    }

    /// System/component id in the header of what we send (default 1, 1).
    pub fn set_ids(&mut self, system_id: u8, component_id: u8) {
        self.header.system_id = u32::from(system_id);
        self.header.component_id = component_id;
    }

    /// Frames `msg` as MAVLink 2 (the crate's framing) into the write buffer;
    /// nothing leaves until the buffer fills or [`Link::flush`]. The sequence
    /// number increments (wrapping) per message.
    pub fn send(&mut self, msg: &MavMessage) -> io::Result<()> {
        let n = mavlink::write_v2_msg(&mut self.writer, self.header, msg).map_err(|e| match e {
            mavlink::error::MessageWriteError::Io(e) => e,
            other => io::Error::other(other.to_string()),
        })?;
        self.header.sequence = self.header.sequence.wrapping_add(1);
        self.stats.tx_msgs += 1;
        self.stats.tx_bytes += n as u64;
        Ok(())
    }

    /// Pushes buffered frames to the socket.
    pub fn flush(&mut self) -> io::Result<()> {
        self.writer.flush()
    }

    /// Read timeout of [`Link::recv`] (None = block forever); a timeout is
    /// [`LinkError::Timeout`] and loses no buffered data.
    pub fn set_read_timeout(&self, t: Option<Duration>) -> io::Result<()> {
        self.reader.set_read_timeout(t)
    }

    /// Busy-polls the socket for up to `spin` before each wait, then falls back to
    /// one blocking read (still honouring the read timeout); None restores blocking
    /// reads.
    ///
    /// Why: in lockstep at full speed each step is one round trip, and on this
    /// class of VM a sleeping process takes ~30-40 µs to be woken, several times
    /// the work of the step. Spinning keeps both processes on their cores. Use it
    /// only when running as fast as possible: it burns a core while waiting.
    pub fn set_busy_poll(&mut self, spin: Option<Duration>) -> io::Result<()> {
        self.set_stream_nonblocking(spin.is_some())?;
        self.busy_poll = spin;
        Ok(())
    }

    fn set_stream_nonblocking(&self, on: bool) -> io::Result<()> {
        match &self.reader {
            Stream::Tcp(s) => s.set_nonblocking(on),
            Stream::Unix(s) => s.set_nonblocking(on),
        }
    }

    /// One read: blocking, or busy-polling then one blocking read.
    ///
    /// The spin is counted in attempts, not timed, so the lockstep path never
    /// reads a clock: each attempt is one nonblocking `recv` (≈ 0.2 µs here), so
    /// `spin` in µs × 5 attempts ≈ the budget.
    fn read_some(&mut self) -> io::Result<usize> {
        let Some(spin) = self.busy_poll else {
            return self.reader.read(&mut self.rx[self.end..]);
        };
        let attempts = (spin.as_micros() as u64).saturating_mul(5).max(1);
        for _ in 0..attempts {
            match self.reader.read(&mut self.rx[self.end..]) {
                Err(e) if e.kind() == io::ErrorKind::WouldBlock => std::hint::spin_loop(),
                other => return other,
            }
        }
        // The peer is slow (or descheduled): block properly, with the read
        // timeout, then go back to spinning for the next read.
        self.set_stream_nonblocking(false)?;
        let got = self.reader.read(&mut self.rx[self.end..]);
        self.set_stream_nonblocking(true)?;
        got
    }

    pub fn stats(&self) -> LinkStats {
        self.stats
    }

    /// Shuts the socket down in both directions (the peer sees EOF).
    pub fn shutdown(&self) -> io::Result<()> {
        self.reader.shutdown()
    }

    /// Marks `n` bytes at `start` as skipped.
    #[inline]
    fn skip(&mut self, n: usize) {
        self.start += n;
        self.stats.rx_skipped_bytes += n as u64;
        self.in_junk = true;
    }

    /// True when a CRC-valid frame starts somewhere after the (incomplete)
    /// candidate at `start`: then that candidate's length byte was a lie.
    fn valid_frame_later(&self) -> bool {
        let mut p = self.start + 1;
        while let Some(off) = find_marker(&self.rx[p..self.end]) {
            p += off;
            if matches!(
                check_candidate(&self.rx[p..self.end]),
                Candidate::Valid { .. }
            ) {
                return true;
            }
            p += 1;
        }
        false
    }

    /// Next message from the buffer, if one is complete.
    fn next_buffered(&mut self) -> Option<(MavHeader, MavMessage)> {
        loop {
            match find_marker(&self.rx[self.start..self.end]) {
                None => {
                    let n = self.end - self.start;
                    if n > 0 {
                        self.skip(n);
                    }
                    self.start = 0;
                    self.end = 0;
                    return None;
                }
                Some(off) if off > 0 => self.skip(off),
                Some(_) => {}
            }
            match check_candidate(&self.rx[self.start..self.end]) {
                Candidate::Incomplete => {
                    if self.valid_frame_later() {
                        self.skip(1);
                        continue;
                    }
                    return None;
                }
                Candidate::Bad => self.skip(1),
                Candidate::Valid {
                    len,
                    msg_id,
                    header,
                    payload: (a, b),
                } => {
                    let f = self.start;
                    let parsed =
                        MavMessage::parse(MavlinkVersion::V2, msg_id, &self.rx[f + a..f + b]);
                    match parsed {
                        Ok(msg) => {
                            self.start += len;
                            if self.in_junk {
                                self.stats.rx_dropped += 1;
                                self.in_junk = false;
                            }
                            self.stats.rx_msgs += 1;
                            return Some((header, msg));
                        }
                        // CRC fine but unknown id / bad enum: skip the whole frame.
                        Err(_) => self.skip(len),
                    }
                }
            }
        }
    }

    /// Blocks for the next valid message. Malformed input is skipped and
    /// counted, never fatal; EOF is [`LinkError::Closed`].
    pub fn recv(&mut self) -> Result<(MavHeader, MavMessage), LinkError> {
        loop {
            if let Some(m) = self.next_buffered() {
                return Ok(m);
            }
            // Make room: a pending partial frame is < MAX_FRAME_SIZE bytes.
            if self.start == self.end {
                self.start = 0;
                self.end = 0;
            } else if self.rx.len() - self.end < MAX_FRAME_SIZE {
                self.rx.copy_within(self.start..self.end, 0);
                self.end -= self.start;
                self.start = 0;
            }
            let n = loop {
                match self.read_some() {
                    Ok(n) => break n,
                    Err(e) if e.kind() == io::ErrorKind::Interrupted => continue,
                    Err(e)
                        if matches!(
                            e.kind(),
                            io::ErrorKind::WouldBlock | io::ErrorKind::TimedOut
                        ) =>
                    {
                        return Err(LinkError::Timeout)
                    }
                    Err(e) => return Err(LinkError::Io(e)),
                }
            };
            if n == 0 {
                // A partial frame at EOF is junk too.
                if self.end > self.start {
                    let n = self.end - self.start;
                    self.skip(n);
                    self.start = 0;
                    self.end = 0;
                }
                if self.in_junk {
                    self.stats.rx_dropped += 1;
                    self.in_junk = false;
                }
                return Err(LinkError::Closed);
            }
            self.end += n;
            self.stats.rx_bytes += n as u64;
        }
    }
}

/// A temporary Unix socket path unique to this process and call.
fn temp_socket_path(tag: &str) -> PathBuf {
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::hil::{encode_heartbeat, encode_mocap, MocapMsg};
    use crate::{Mat3, Vec3};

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
}
