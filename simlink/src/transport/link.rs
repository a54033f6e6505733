//! A connected MAVLink 2 stream: buffered sends, a counting receive path.

use super::framer::{check_candidate, find_marker, Candidate};
use super::stream::Stream;
use super::wait::{SpinWait, Step, WaitStats};
use super::Endpoint;
use mavlink::consts::MAX_FRAME_SIZE;
use mavlink::dialects::common::MavMessage;
use mavlink::{MavHeader, MavlinkVersion, Message};
use std::fmt;
use std::io::{self, BufWriter, Read, Write};
use std::net::TcpStream;
use std::os::unix::net::UnixStream;
use std::time::{Duration, Instant};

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

/// A connected MAVLink 2 stream.
pub struct Link {
    reader: Stream,
    pub(super) writer: BufWriter<Stream>,
    rx: Box<[u8]>,
    start: usize,
    end: usize,
    /// Bytes were skipped since the last valid message (one `rx_dropped` is
    /// counted when the next valid message arrives, or at EOF).
    in_junk: bool,
    header: MavHeader,
    stats: LinkStats,
    /// Spin (then yield) on a nonblocking socket before blocking (lockstep at
    /// full speed); None = ordinary blocking reads.
    busy_poll: Option<SpinWait>,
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
    pub(super) fn from_stream(stream: Stream) -> io::Result<Link> {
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

    /// Busy-polls the socket for up to `spin` before each wait (spinning, then
    /// yielding the core, see [`super::wait`]), then falls back to one blocking
    /// read (still honouring the read timeout); None restores blocking reads.
    /// Use it only when running as fast as possible.
    pub fn set_busy_poll(&mut self, spin: Option<Duration>) -> io::Result<()> {
        self.set_stream_nonblocking(spin.is_some())?;
        // Attempts, not time: one nonblocking read is ~0.2 µs here, so 5 per µs.
        self.busy_poll = spin.map(|d| {
            SpinWait::new(u32::try_from(d.as_micros().saturating_mul(5)).unwrap_or(u32::MAX))
        });
        Ok(())
    }

    /// How the busy-polled reads waited (all zero with blocking reads).
    pub fn wait_stats(&self) -> WaitStats {
        self.busy_poll.map(|w| w.stats).unwrap_or_default()
    }

    fn set_stream_nonblocking(&self, on: bool) -> io::Result<()> {
        match &self.reader {
            Stream::Tcp(s) => s.set_nonblocking(on),
            Stream::Unix(s) => s.set_nonblocking(on),
        }
    }

    /// One read: blocking, or busy-polling then one blocking read.
    fn read_some(&mut self) -> io::Result<usize> {
        let Some(wait) = self.busy_poll.as_mut() else {
            return self.reader.read(&mut self.rx[self.end..]);
        };
        wait.begin();
        loop {
            match self.reader.read(&mut self.rx[self.end..]) {
                Err(e) if e.kind() == io::ErrorKind::WouldBlock => match wait.empty() {
                    Step::Spin => std::hint::spin_loop(),
                    Step::Yield => std::thread::yield_now(),
                    Step::Block => break,
                },
                Ok(n) => {
                    wait.found();
                    return Ok(n);
                }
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
