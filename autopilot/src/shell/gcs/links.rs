//! Ground-station framing: UDP links that send to a configured address and
//! answer every peer that sends to them (PX4 SITL's 14550 / 14540 links), and a
//! TCP server (5760 + 10·instance) for tools that connect.
//!
//! [`Links`] is the socket-free core: the peer table, the frame decoders (one
//! per TCP connection), the signing policy and the encoder. The sockets are
//! the ground-station I/O thread's (`io.rs`), which feeds this core what it
//! reads and sends the frames it encodes. Each remote (a UDP address on one
//! link, or one TCP connection) is a peer with a stable [`PeerId`]; replies go
//! to the peer a request came from, telemetry to all. Frames are parsed by the
//! `mavlink` crate (v1 and v2); a frame whose CRC is right but whose payload
//! the common dialect cannot decode (an enum value it does not know, e.g. a
//! MAV_CMD from another dialect) is handed on raw so the router can still
//! answer it (COMMAND_ACK UNSUPPORTED).

use mavlink::dialects::common::MavMessage;
use mavlink::{MavHeader, MavlinkVersion, Message};
use std::collections::VecDeque;
use std::io::{self, Read};
use std::net::SocketAddr;

/// A remote ground station.
pub type PeerId = usize;

/// Most peers remembered per UDP link; the least recently heard is dropped.
pub const MAX_UDP_PEERS: usize = 16;
/// Most TCP connections at once; more are refused (closed at once).
pub const MAX_TCP_PEERS: usize = 8;

/// One received message.
#[derive(Debug, Clone)]
pub struct Incoming {
    pub peer: PeerId,
    pub header: MavHeader,
    pub msg: Decoded,
}

/// A decoded message, or the raw payload of one the dialect could not decode.
#[derive(Debug, Clone)]
pub enum Decoded {
    /// Boxed: a MavMessage is a few hundred bytes, the raw case a pointer.
    Msg(Box<MavMessage>),
    Raw {
        msg_id: u32,
        payload: Vec<u8>,
    },
}

/// Link counters.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LinkCounters {
    pub rx_msgs: u64,
    /// Junk dropped (bad CRC, garbage, truncated frames): on UDP each datagram
    /// holding junk counts once, on TCP each stretch of junk between frames.
    pub rx_bad: u64,
    /// Frames dropped by the signing policy: unsigned, bad signature, replayed
    /// or stale timestamp.
    pub rx_unsigned: u64,
    pub tx_msgs: u64,
    pub tx_errors: u64,
    /// Messages received and dropped because the queue to the control thread
    /// was full (`io.rs`).
    pub rx_queue_full: u64,
    /// Replies and telemetry dropped because the queue to the I/O thread was
    /// full (`io.rs`).
    pub tx_queue_full: u64,
}

/// Where a link endpoint is.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum LinkSpec {
    /// Send to this address (and answer whoever sends to our port).
    UdpOut(SocketAddr),
    /// Listen on this address (answer whoever sends to it).
    UdpIn(SocketAddr),
}

impl std::str::FromStr for LinkSpec {
    type Err = String;
    /// `udpout:HOST:PORT`, `udpin:HOST:PORT`, or bare `HOST:PORT` (udpout).
    fn from_str(s: &str) -> Result<Self, String> {
        let (kind, rest) = match s.split_once(':') {
            Some((k @ ("udpout" | "udpin" | "udp"), r)) => (k, r),
            _ => ("udpout", s),
        };
        let addr = std::net::ToSocketAddrs::to_socket_addrs(rest)
            .map_err(|e| format!("'{s}': {e}"))?
            .find(|a| a.is_ipv4())
            .ok_or_else(|| format!("'{s}': no IPv4 address"))?;
        Ok(match kind {
            "udpin" => LinkSpec::UdpIn(addr),
            _ => LinkSpec::UdpOut(addr),
        })
    }
}

struct UdpLink {
    /// Peers of this link: (address, id, last heard: datagram counter).
    peers: Vec<(SocketAddr, PeerId, u64)>,
}

/// A byte queue the crate's frame decoder reads from; empty reads WouldBlock,
/// so a partial frame stays buffered in the decoder until the rest arrives.
#[derive(Default)]
struct Feed(VecDeque<u8>);

impl Read for Feed {
    fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        if self.0.is_empty() {
            return Err(io::ErrorKind::WouldBlock.into());
        }
        let n = buf.len().min(self.0.len());
        for (b, x) in buf.iter_mut().zip(self.0.drain(..n)) {
            *b = x;
        }
        Ok(n)
    }
}

struct TcpPeer {
    reader: mavlink::MavlinkReader<Feed>,
    junk: StreamJunk,
    id: PeerId,
}

/// The longest frame the crate's decoder reads: a signed MAVLink 2 frame with
/// 255 payload bytes and the crate's 32-bit system id header extension.
const MAX_FRAME_LEN: usize = 1 + 12 + 255 + 2 + 13;

/// Junk accounting of a byte stream (TCP) whose frames the crate's decoder
/// finds, which skips junk silently. It keeps a copy of the bytes not yet
/// accounted for. A frame the decoder returns is the first occurrence of its
/// bytes in the copy (the decoder tries every frame marker in order, so an
/// earlier copy would have been returned first): what precedes it was
/// discarded, junk. Once the decoder has drained its input it holds at most a
/// partial frame, so bytes more than a frame's length behind the end are junk
/// too. Each stretch of junk between two frames counts once, as a datagram
/// with junk does on UDP.
#[derive(Debug, Default)]
struct StreamJunk {
    bytes: Vec<u8>,
    pos: usize,
    /// The current stretch of junk is counted already.
    counted: bool,
}

impl StreamJunk {
    /// Bytes handed to the decoder.
    fn fed(&mut self, b: &[u8]) {
        self.bytes.extend_from_slice(b);
    }

    /// The decoder returned `frame`: 1 if it ends a stretch of junk not yet
    /// counted, else 0.
    fn frame(&mut self, frame: &[u8]) -> u64 {
        let rest = &self.bytes[self.pos..];
        let at = if rest.starts_with(frame) {
            Some(0)
        } else {
            rest.windows(frame.len().max(1)).position(|w| w == frame)
        };
        let Some(at) = at else {
            // Cannot happen (every frame comes from these bytes): start over.
            self.pos = self.bytes.len();
            self.counted = false;
            return 0;
        };
        self.pos += at + frame.len();
        let new = u64::from(at > 0 && !self.counted);
        self.counted = false;
        new
    }

    /// The decoder has drained its input: 1 if that leaves junk behind (more
    /// than a partial frame) in a stretch not yet counted, else 0.
    fn drained(&mut self) -> u64 {
        let keep = MAX_FRAME_LEN - 1;
        let mut new = 0;
        if self.bytes.len() - self.pos > keep {
            self.pos = self.bytes.len() - keep;
            new = u64::from(!self.counted);
            self.counted = true;
        }
        self.bytes.drain(..self.pos);
        self.pos = 0;
        new
    }
}

/// Where a peer is: the I/O thread sends a frame for it there.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Dest {
    /// An address on UDP link `link`.
    Udp { link: usize, addr: SocketAddr },
    /// A TCP connection (the I/O thread's writer for this peer id).
    Tcp,
}

/// The socket-free core of the ground-station links (module docs).
pub struct Links {
    udp: Vec<UdpLink>,
    tcp: Vec<TcpPeer>,
    peers: Vec<Option<Dest>>,
    /// Datagrams seen (the UDP peers' "last heard" clock).
    polls: u64,
    /// Bumped whenever a peer comes or goes.
    peer_generation: u64,
    header: MavHeader,
    counters: LinkCounters,
    /// Frames received since the last [`Links::take_received_frames`] (the
    /// telemetry log records them).
    received: Vec<Vec<u8>>,
    /// MAVLink 2 signing, when a key is configured (docs/mavlink.md "Signing").
    signing: Option<mavlink::SigningData>,
}

/// Messages accepted unsigned while signing is on (PX4's rule: a ground
/// station that does not sign still sees the vehicle and the radio).
const UNSIGNED_OK: [u32; 2] = [0, 109]; // HEARTBEAT, RADIO_STATUS

/// A signing key: 32 raw bytes, or 64 hexadecimal characters (a file made by
/// `head -c 32 /dev/urandom`, or the SHA-256 of a MAVProxy passphrase).
pub fn parse_signing_key(bytes: &[u8]) -> Result<[u8; 32], String> {
    if bytes.len() == 32 {
        let mut k = [0u8; 32];
        k.copy_from_slice(bytes);
        return Ok(k);
    }
    let text = std::str::from_utf8(bytes)
        .map_err(|_| {
            format!(
                "a key is 32 bytes or 64 hex digits (got {} bytes)",
                bytes.len()
            )
        })?
        .trim();
    if text.len() != 64 || !text.bytes().all(|b| b.is_ascii_hexdigit()) {
        return Err(format!(
            "a key is 32 bytes or 64 hex digits (got {} characters)",
            text.len()
        ));
    }
    let mut k = [0u8; 32];
    for (i, byte) in k.iter_mut().enumerate() {
        *byte = u8::from_str_radix(&text[2 * i..2 * i + 2], 16)
            .map_err(|e| format!("hex digit {}: {e}", 2 * i))?;
    }
    Ok(k)
}

fn decode(raw: &mavlink::MAVLinkMessageRaw) -> Decoded {
    let version = match raw {
        mavlink::MAVLinkMessageRaw::V1(_) => MavlinkVersion::V1,
        mavlink::MAVLinkMessageRaw::V2(_) => MavlinkVersion::V2,
    };
    match MavMessage::parse(version, raw.message_id(), raw.payload()) {
        Ok(m) => Decoded::Msg(Box::new(m)),
        Err(_) => Decoded::Raw {
            msg_id: raw.message_id(),
            payload: raw.payload().to_vec(),
        },
    }
}

fn header_of(raw: &mavlink::MAVLinkMessageRaw) -> MavHeader {
    MavHeader {
        system_id: raw.system_id(),
        component_id: raw.component_id(),
        sequence: raw.sequence(),
    }
}

fn raw_bytes(raw: &mavlink::MAVLinkMessageRaw) -> &[u8] {
    match raw {
        mavlink::MAVLinkMessageRaw::V1(r) => r.raw_bytes(),
        mavlink::MAVLinkMessageRaw::V2(r) => r.raw_bytes(),
    }
}

impl Links {
    /// A core for UDP links whose fixed peers (a `udpout` link's address)
    /// are `fixed`, one entry per link, and a TCP server.
    pub fn new(fixed: &[Option<SocketAddr>], system_id: u8, component_id: u8) -> Self {
        let mut udp = Vec::new();
        let mut peers = Vec::new();
        for (li, f) in fixed.iter().enumerate() {
            let mut link = UdpLink { peers: Vec::new() };
            if let Some(a) = *f {
                let id = peers.len();
                peers.push(Some(Dest::Udp { link: li, addr: a }));
                link.peers.push((a, id, u64::MAX));
            }
            udp.push(link);
        }
        Self {
            udp,
            tcp: Vec::new(),
            peers,
            polls: 0,
            peer_generation: 0,
            header: MavHeader {
                system_id: system_id.into(),
                component_id,
                sequence: 0,
            },
            counters: LinkCounters::default(),
            received: Vec::new(),
            signing: None,
        }
    }

    /// Turns signing on with `key` (or off with None): outgoing frames are
    /// signed, incoming ones must be (but HEARTBEAT and RADIO_STATUS).
    pub fn set_signing_key(&mut self, key: Option<[u8; 32]>) {
        self.signing = key.map(|k| {
            mavlink::SigningData::from_config(mavlink::SigningConfig::new(k, 0, true, false))
        });
    }

    pub fn signing_enabled(&self) -> bool {
        self.signing.is_some()
    }

    /// Whether the signing policy lets `raw` in (always, with signing off).
    fn admit(&mut self, raw: &mavlink::MAVLinkMessageRaw) -> bool {
        let Some(sd) = &self.signing else {
            return true;
        };
        let ok = UNSIGNED_OK.contains(&raw.message_id())
            || match raw {
                mavlink::MAVLinkMessageRaw::V1(_) => false,
                mavlink::MAVLinkMessageRaw::V2(r) => sd.verify_signature(r),
            };
        if !ok {
            self.counters.rx_unsigned += 1;
        }
        ok
    }

    pub fn counters(&self) -> LinkCounters {
        self.counters
    }

    /// Peers currently known (for telemetry fan-out).
    pub fn peer_ids(&self) -> Vec<PeerId> {
        self.peers
            .iter()
            .enumerate()
            .filter_map(|(i, p)| p.map(|_| i))
            .collect()
    }

    fn new_peer(&mut self, addr: Dest) -> PeerId {
        self.peer_generation += 1;
        // Reuse a freed slot so ids stay small.
        if let Some(i) = self.peers.iter().position(Option::is_none) {
            self.peers[i] = Some(addr);
            return i;
        }
        self.peers.push(Some(addr));
        self.peers.len() - 1
    }

    /// One datagram from `from` on UDP link `link`. The sender becomes a
    /// peer (gets answers and telemetry) with its first admitted frame, not
    /// with junk: a spoofed source address sending garbage must neither
    /// receive streams nor push a real ground station out of the peer table.
    pub fn ingest_udp(
        &mut self,
        link: usize,
        from: SocketAddr,
        bytes: &[u8],
        out: &mut Vec<Incoming>,
    ) {
        if link >= self.udp.len() {
            return;
        }
        self.polls += 1;
        self.ingest(bytes, |links| links.udp_peer(link, from), out);
    }

    /// A new TCP connection: its peer id, or None when [`MAX_TCP_PEERS`] are
    /// connected (the caller closes it).
    pub fn tcp_open(&mut self) -> Option<PeerId> {
        if self.tcp.len() >= MAX_TCP_PEERS {
            return None;
        }
        let id = self.new_peer(Dest::Tcp);
        self.tcp.push(TcpPeer {
            reader: mavlink::MavlinkReader::new(Feed::default()),
            junk: StreamJunk::default(),
            id,
        });
        Some(id)
    }

    /// Bytes read from TCP connection `id`: every whole frame in them (a
    /// partial one waits for the rest).
    pub fn ingest_tcp(&mut self, id: PeerId, bytes: &[u8], out: &mut Vec<Incoming>) {
        let Some(ti) = self.tcp.iter().position(|t| t.id == id) else {
            return;
        };
        self.tcp[ti].reader.get_mut().0.extend(bytes);
        self.tcp[ti].junk.fed(bytes);
        loop {
            match self.tcp[ti].reader.read_any_raw_message::<MavMessage>() {
                Ok(raw) => {
                    self.counters.rx_bad += self.tcp[ti].junk.frame(raw_bytes(&raw));
                    if !self.admit(&raw) {
                        continue;
                    }
                    self.counters.rx_msgs += 1;
                    self.received.push(raw_bytes(&raw).to_vec());
                    out.push(Incoming {
                        peer: id,
                        header: header_of(&raw),
                        msg: decode(&raw),
                    });
                }
                Err(mavlink::error::MessageReadError::Io(_)) => {
                    self.counters.rx_bad += self.tcp[ti].junk.drained();
                    break;
                }
                Err(_) => self.counters.rx_bad += 1,
            }
        }
    }

    /// TCP connection `id` closed: the peer is forgotten.
    pub fn tcp_close(&mut self, id: PeerId) {
        let before = self.tcp.len();
        self.tcp.retain(|t| t.id != id);
        if self.tcp.len() != before {
            if let Some(slot) = self.peers.get_mut(id) {
                *slot = None;
            }
            self.peer_generation += 1;
        }
    }

    /// Changes whenever a peer comes or goes.
    pub fn peer_generation(&self) -> u64 {
        self.peer_generation
    }

    /// Where `peer` is, if it is known.
    pub fn dest(&self, peer: PeerId) -> Option<Dest> {
        self.peers.get(peer).copied().flatten()
    }

    /// Counts one frame sent (`ok`) or not.
    pub fn count_tx(&mut self, ok: bool) {
        if ok {
            self.counters.tx_msgs += 1;
        } else {
            self.counters.tx_errors += 1;
        }
    }

    /// One datagram's frames from `peer`, exactly as a socket's (the fuzz
    /// target's entry).
    pub fn ingest_datagram(&mut self, peer: PeerId, bytes: &[u8], out: &mut Vec<Incoming>) {
        self.ingest(bytes, |_| peer, out);
    }

    /// A datagram's frames through the signing policy into `out`; `peer_of`
    /// names the sender at its first admitted frame. A datagram holds whole
    /// frames: bytes left over are junk (a bad CRC, a truncated or garbage
    /// frame), counted once per datagram.
    fn ingest(
        &mut self,
        bytes: &[u8],
        mut peer_of: impl FnMut(&mut Self) -> PeerId,
        out: &mut Vec<Incoming>,
    ) {
        let mut peer: Option<PeerId> = None;
        let mut reader = mavlink::MavlinkReader::new(bytes);
        let mut used = 0usize;
        loop {
            match reader.read_any_raw_message::<MavMessage>() {
                Ok(raw) => {
                    used += raw_bytes(&raw).len();
                    if !self.admit(&raw) {
                        continue;
                    }
                    let peer = match peer {
                        Some(p) => p,
                        None => *peer.insert(peer_of(self)),
                    };
                    self.counters.rx_msgs += 1;
                    self.received.push(raw_bytes(&raw).to_vec());
                    out.push(Incoming {
                        peer,
                        header: header_of(&raw),
                        msg: decode(&raw),
                    });
                }
                Err(mavlink::error::MessageReadError::Io(_)) => break,
                Err(_) => self.counters.rx_bad += 1,
            }
        }
        if used < bytes.len() {
            self.counters.rx_bad += 1;
        }
    }

    fn udp_peer(&mut self, li: usize, from: SocketAddr) -> PeerId {
        let polls = self.polls;
        if let Some(p) = self.udp[li].peers.iter_mut().find(|p| p.0 == from) {
            if p.2 != u64::MAX {
                p.2 = polls;
            }
            return p.1;
        }
        if self.udp[li].peers.len() >= MAX_UDP_PEERS {
            // Forget the least recently heard peer (never the fixed one).
            if let Some(k) = self.udp[li]
                .peers
                .iter()
                .enumerate()
                .filter(|(_, p)| p.2 != u64::MAX)
                .min_by_key(|(_, p)| p.2)
                .map(|(k, _)| k)
            {
                let (_, old, _) = self.udp[li].peers.remove(k);
                if let Some(slot) = self.peers.get_mut(old) {
                    *slot = None;
                }
                self.peer_generation += 1;
            }
        }
        let id = self.new_peer(Dest::Udp {
            link: li,
            addr: from,
        });
        self.udp[li].peers.push((from, id, polls));
        id
    }

    /// The frame of `msg` from this vehicle (signed when signing is on), the
    /// next sequence number used; None (counted as a send error) if it cannot
    /// be encoded.
    pub fn encode(&mut self, msg: &MavMessage) -> Option<Vec<u8>> {
        let mut buf = Vec::with_capacity(64);
        let ok =
            mavlink::write_v2_msg_signed(&mut buf, self.header, msg, self.signing.as_ref()).is_ok();
        self.header.sequence = self.header.sequence.wrapping_add(1);
        if !ok {
            self.counters.tx_errors += 1;
            return None;
        }
        Some(buf)
    }

    /// A COMMAND_ACK for a command number the dialect has no MavCmd for: the
    /// crate encodes the ACK with a placeholder command, then the first payload
    /// field (command, u16) is replaced and the CRC recomputed, so the sender
    /// gets an answer that names its own command. Only this one message is
    /// ever patched; everything else is the crate's framing untouched.
    pub fn ack_for_unknown(
        &mut self,
        ack: &mavlink::dialects::common::COMMAND_ACK_DATA,
        command: u16,
    ) -> Option<Vec<u8>> {
        let mut b = self.encode(&MavMessage::COMMAND_ACK(ack.clone()))?;
        patch_command_ack(&mut b, command, self.signing.as_ref())?;
        Some(b)
    }

    /// The frames received since the last call, in arrival order.
    pub fn take_received_frames(&mut self) -> Vec<Vec<u8>> {
        std::mem::take(&mut self.received)
    }
}

/// Writes `command` into a MAVLink 2 COMMAND_ACK frame, fixes its CRC and, for a
/// signed frame, signs it again (None if the frame is not a v2 COMMAND_ACK).
fn patch_command_ack(
    frame: &mut Vec<u8>,
    command: u16,
    signing: Option<&mavlink::SigningData>,
) -> Option<()> {
    use mavlink::dialects::common::COMMAND_ACK_DATA;
    use mavlink::MessageData;
    const HEADER: usize = 10;
    const SIGNATURE: usize = 13;
    let len = usize::from(*frame.get(1)?);
    let signed = *frame.get(2)? == 1;
    let msg_id = u32::from_le_bytes([*frame.get(7)?, *frame.get(8)?, *frame.get(9)?, 0]);
    let total = HEADER + len + 2 + if signed { SIGNATURE } else { 0 };
    if frame.first() != Some(&mavlink::MAV_STX_V2)
        || *frame.get(2)? > 1
        || msg_id != COMMAND_ACK_DATA::ID
        || frame.len() != total
        || signed != signing.is_some()
    {
        return None;
    }
    // The payload zero-extended, the command written, trailing zeros trimmed
    // again (MAVLink 2 truncation, at least one byte).
    let mut payload = frame[HEADER..HEADER + len].to_vec();
    payload.resize(payload.len().max(2), 0);
    payload[..2].copy_from_slice(&command.to_le_bytes());
    let keep = payload.iter().rposition(|&b| b != 0).map_or(1, |i| i + 1);
    payload.truncate(keep);
    let mut f = frame[..HEADER].to_vec();
    f[1] = payload.len() as u8;
    f.extend_from_slice(&payload);
    let crc = mavlink::calculate_crc(&f[1..], COMMAND_ACK_DATA::EXTRA_CRC);
    f.extend_from_slice(&crc.to_le_bytes());
    if signed {
        f.extend_from_slice(&[0u8; SIGNATURE]);
    }
    *frame = f;
    if let Some(sd) = signing {
        let mut raw = mavlink::MAVLinkV2MessageRaw::new();
        raw.as_mut_slice()
            .get_mut(..frame.len())?
            .copy_from_slice(frame);
        sd.sign_message(&mut raw);
        *frame = raw.raw_bytes().to_vec();
    }
    Some(())
}

#[cfg(test)]
mod tests {
    use super::super::io::{LinkPort, MAX_INCOMING_PER_POLL};
    use super::*;
    use mavlink::dialects::common::*;
    use mavlink::MessageData;
    use std::io::Write;
    use std::net::{TcpStream, UdpSocket};
    use std::time::{Duration, Instant};

    fn hb() -> MavMessage {
        MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode: 0,
            mavtype: MavType::MAV_TYPE_GCS,
            autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
            base_mode: MavModeFlag::empty(),
            system_status: MavState::MAV_STATE_ACTIVE,
            mavlink_version: 3,
        })
    }

    fn frame(msg: &MavMessage, v1: bool) -> Vec<u8> {
        let h = MavHeader {
            system_id: 255,
            component_id: 190,
            sequence: 7,
        };
        let mut b = Vec::new();
        if v1 {
            mavlink::write_v1_msg(&mut b, h, msg).unwrap();
        } else {
            mavlink::write_v2_msg(&mut b, h, msg).unwrap();
        }
        b
    }

    fn poll_until(links: &mut LinkPort, n: usize) -> Vec<Incoming> {
        let mut v = Vec::new();
        let t0 = Instant::now();
        while v.len() < n && t0.elapsed() < Duration::from_secs(2) {
            links.poll(&mut v);
            std::thread::sleep(Duration::from_millis(1));
        }
        v
    }

    #[test]
    fn udp_answers_the_sender_and_counts_garbage() {
        let gcs = UdpSocket::bind("127.0.0.1:0").unwrap();
        let spec = LinkSpec::UdpOut(gcs.local_addr().unwrap());
        let mut links = LinkPort::open(&[spec], None, 1, 1, None, None, None).unwrap();
        let port = links.udp_local_addr(0).unwrap().port();
        // A second ground station that sends first.
        let other = UdpSocket::bind("127.0.0.1:0").unwrap();
        other
            .send_to(&frame(&hb(), true), ("127.0.0.1", port))
            .unwrap();
        other
            .send_to(b"\xfd\x09garbage", ("127.0.0.1", port))
            .unwrap();
        let mut both = frame(&hb(), false);
        both.extend(frame(&hb(), false));
        other.send_to(&both, ("127.0.0.1", port)).unwrap();
        let got = poll_until(&mut links, 3);
        assert_eq!(got.len(), 3, "v1 + two v2 frames in one datagram");
        assert!(got.iter().all(|m| m.peer == got[0].peer));
        assert_eq!(got[0].header.system_id, 255);
        assert!(links.counters().rx_bad >= 1);
        assert_eq!(links.peer_ids().len(), 2, "fixed peer + the sender");
        links.send(got[0].peer, hb());
        links.wake();
        other
            .set_read_timeout(Some(Duration::from_secs(2)))
            .unwrap();
        let mut b = [0u8; 300];
        let (n, _) = other.recv_from(&mut b).unwrap();
        assert_eq!(b[0], 0xfd, "answers in MAVLink 2");
        assert!(n > 12);
        // The fixed peer hears broadcasts.
        links.broadcast(hb());
        links.wake();
        gcs.set_read_timeout(Some(Duration::from_secs(2))).unwrap();
        assert!(gcs.recv_from(&mut b).is_ok());
    }

    #[test]
    fn one_poll_handles_a_bounded_number_of_datagrams() {
        let gcs = UdpSocket::bind("127.0.0.1:0").unwrap();
        let mut links = LinkPort::open(
            &[LinkSpec::UdpOut(gcs.local_addr().unwrap())],
            None,
            1,
            1,
            None,
            None,
            None,
        )
        .unwrap();
        let port = links.udp_local_addr(0).unwrap().port();
        let n = MAX_INCOMING_PER_POLL + 36;
        // In batches, each read by the I/O thread and queued before the next
        // (a burst of hundreds could overflow the kernel's socket buffer).
        for k in (0..n).step_by(32) {
            for _ in k..(k + 32).min(n) {
                gcs.send_to(&frame(&hb(), false), ("127.0.0.1", port))
                    .unwrap();
            }
            let want = (k + 32).min(n) as u64;
            let t0 = Instant::now();
            while links.counters().rx_msgs < want && t0.elapsed() < Duration::from_secs(2) {
                std::thread::sleep(Duration::from_millis(2));
            }
        }
        assert_eq!(links.counters().rx_msgs, n as u64, "all read and queued");
        let mut got = Vec::new();
        links.poll(&mut got);
        assert_eq!(got.len(), MAX_INCOMING_PER_POLL, "one poll's share");
        links.poll(&mut got);
        assert_eq!(got.len(), n, "the rest on the next poll");
    }

    #[test]
    fn a_sender_of_junk_only_is_no_peer() {
        let gcs = UdpSocket::bind("127.0.0.1:0").unwrap();
        let mut links = LinkPort::open(
            &[LinkSpec::UdpOut(gcs.local_addr().unwrap())],
            None,
            1,
            1,
            None,
            None,
            None,
        )
        .unwrap();
        let port = links.udp_local_addr(0).unwrap().port();
        let junk = UdpSocket::bind("127.0.0.1:0").unwrap();
        let mut bad_crc = frame(&hb(), false);
        let n = bad_crc.len();
        bad_crc[n - 1] ^= 0x5a;
        for d in [&b"\xfd\x09garbage"[..], &bad_crc, &[0xfe, 0x00]] {
            junk.send_to(d, ("127.0.0.1", port)).unwrap();
        }
        let t0 = Instant::now();
        while links.counters().rx_bad < 3 && t0.elapsed() < Duration::from_secs(2) {
            links.poll(&mut Vec::new());
            std::thread::sleep(Duration::from_millis(1));
        }
        assert_eq!(links.counters().rx_bad, 3, "each junk datagram counted");
        assert_eq!(links.peer_ids().len(), 1, "only the fixed peer");
        links.broadcast(hb());
        links.wake();
        junk.set_read_timeout(Some(Duration::from_millis(200)))
            .unwrap();
        let mut b = [0u8; 300];
        assert!(junk.recv_from(&mut b).is_err(), "junk sender got telemetry");
        // Its first valid frame makes it a peer.
        junk.send_to(&frame(&hb(), false), ("127.0.0.1", port))
            .unwrap();
        let got = poll_until(&mut links, 1);
        assert_eq!(got.len(), 1);
        assert_eq!(links.peer_ids().len(), 2);
    }

    #[test]
    fn tcp_counts_each_stretch_of_junk_once() {
        let mut links = LinkPort::open(&[], Some(0), 1, 1, None, None, None).unwrap();
        let addr = links.tcp_local_addr().unwrap();
        let mut c = TcpStream::connect(("127.0.0.1", addr.port())).unwrap();
        let mut bad_crc = frame(&hb(), false);
        let n = bad_crc.len();
        bad_crc[n - 1] ^= 0x5a;
        // 10 kB without a frame marker, and one with markers in it.
        let garbage: Vec<u8> = (0..10_000u32).map(|i| (i * 37 % 127) as u8).collect();
        let mut s = b"\xfd\x09garbage".to_vec(); // stretch 1
        s.extend(frame(&hb(), false));
        s.extend(&bad_crc); // stretch 2: a bad frame and a truncated one
        s.extend(&frame(&hb(), true)[..5]);
        s.extend(frame(&hb(), true));
        s.extend(&garbage); // stretch 3, counted without a frame after it
        c.write_all(&s).unwrap();
        let mut got = Vec::new();
        let t0 = Instant::now();
        while (got.len() < 2 || links.counters().rx_bad < 3)
            && t0.elapsed() < Duration::from_secs(2)
        {
            links.poll(&mut got);
            std::thread::sleep(Duration::from_millis(1));
        }
        assert_eq!(got.len(), 2, "the two heartbeats");
        assert_eq!(links.counters().rx_bad, 3, "three stretches of junk");
        // A frame ending the counted garbage stretch does not count it again;
        // a frame split over two reads is no junk.
        let f = frame(&hb(), false);
        c.write_all(&f[..7]).unwrap();
        links.poll(&mut got);
        std::thread::sleep(Duration::from_millis(20));
        links.poll(&mut got);
        c.write_all(&f[7..]).unwrap();
        let t0 = Instant::now();
        while got.len() < 3 && t0.elapsed() < Duration::from_secs(2) {
            links.poll(&mut got);
            std::thread::sleep(Duration::from_millis(1));
        }
        assert_eq!(got.len(), 3);
        assert_eq!(links.counters().rx_bad, 3);
    }

    #[test]
    fn tcp_reassembles_split_frames() {
        let mut links = LinkPort::open(&[], Some(0), 1, 1, None, None, None).unwrap();
        let addr = links.tcp_local_addr().unwrap();
        let mut c = TcpStream::connect(("127.0.0.1", addr.port())).unwrap();
        let f = frame(&hb(), false);
        c.write_all(&f[..5]).unwrap();
        let got = poll_until(&mut links, 1);
        assert!(got.is_empty() || got.len() == 1);
        c.write_all(&f[5..]).unwrap();
        let mut got2 = got;
        got2.extend(poll_until(&mut links, 1));
        assert_eq!(got2.len(), 1);
        assert_eq!(links.counters().rx_bad, 0, "a split frame is no junk");
        links.send(got2[0].peer, hb());
        links.wake();
        c.set_read_timeout(Some(Duration::from_secs(2))).unwrap();
        let mut b = [0u8; 64];
        assert!(c.read(&mut b).unwrap() > 0);
        drop(c);
        let _ = poll_until(&mut links, 1);
        assert!(links.peer_ids().is_empty(), "closed connection forgotten");
    }

    #[test]
    fn undecodable_enum_is_passed_raw() {
        // COMMAND_LONG with command 50000 (no such MAV_CMD in common).
        let msg = COMMAND_LONG_DATA {
            target_system: 1,
            ..Default::default()
        };
        let mut b = frame(&MavMessage::COMMAND_LONG(msg), false);
        // Patch the command field (payload offset 28) and recompute the CRC.
        let payload_len = b[1] as usize;
        let mut payload = [0u8; 33];
        payload[..payload_len].copy_from_slice(&b[10..10 + payload_len]);
        payload[28..30].copy_from_slice(&50000u16.to_le_bytes());
        b.clear();
        // Build by hand only in this test: a frame our dialect cannot decode.
        let len = payload.iter().rposition(|&x| x != 0).map_or(1, |p| p + 1);
        let mut f = vec![0xfd, len as u8, 0, 0, 3, 255, 190, 76, 0, 0];
        f.extend(&payload[..len]);
        let crc = mavlink::calculate_crc(&f[1..], COMMAND_LONG_DATA::EXTRA_CRC);
        f.extend(crc.to_le_bytes());
        let gcs = UdpSocket::bind("127.0.0.1:0").unwrap();
        let mut links = LinkPort::open(
            &[LinkSpec::UdpOut(gcs.local_addr().unwrap())],
            None,
            1,
            1,
            None,
            None,
            None,
        )
        .unwrap();
        let port = links.udp_local_addr(0).unwrap().port();
        gcs.send_to(&f, ("127.0.0.1", port)).unwrap();
        let got = poll_until(&mut links, 1);
        assert_eq!(got.len(), 1);
        match &got[0].msg {
            Decoded::Raw { msg_id, payload } => {
                assert_eq!(*msg_id, 76);
                assert_eq!(u16::from_le_bytes([payload[28], payload[29]]), 50000);
            }
            other => panic!("decoded as {other:?}"),
        }
    }

    #[test]
    fn unknown_command_ack_names_the_command() {
        let mut links = Links::new(&[None], 1, 1);
        let ack = COMMAND_ACK_DATA {
            command: MavCmd::MAV_CMD_NAV_WAYPOINT,
            result: MavResult::MAV_RESULT_UNSUPPORTED,
            target_system: 255,
            target_component: 190,
            ..Default::default()
        };
        let f = links.ack_for_unknown(&ack, 50000).unwrap();
        // The crate's own reader accepts the patched frame (CRC right) and the
        // command field carries 50000, which the dialect cannot name.
        let mut r = mavlink::MavlinkReader::new(&f[..]);
        let raw = r.read_any_raw_message::<MavMessage>().unwrap();
        assert_eq!(raw.message_id(), COMMAND_ACK_DATA::ID);
        assert_eq!(
            u16::from_le_bytes([raw.payload()[0], raw.payload()[1]]),
            50000
        );
        assert_eq!(raw.payload()[2], MavResult::MAV_RESULT_UNSUPPORTED as u8);
    }

    fn signed_frame(msg: &MavMessage, key: [u8; 32], seq: u8) -> Vec<u8> {
        let sd =
            mavlink::SigningData::from_config(mavlink::SigningConfig::new(key, 1, true, false));
        let h = MavHeader {
            system_id: 255,
            component_id: 190,
            sequence: seq,
        };
        let mut b = Vec::new();
        mavlink::write_v2_msg_signed(&mut b, h, msg, Some(&sd)).unwrap();
        b
    }

    #[test]
    fn signing_admits_signed_heartbeats_and_rejects_the_rest() {
        let key = [7u8; 32];
        let gcs = UdpSocket::bind("127.0.0.1:0").unwrap();
        let mut links = LinkPort::open(
            &[LinkSpec::UdpOut(gcs.local_addr().unwrap())],
            None,
            1,
            1,
            Some(key),
            None,
            None,
        )
        .unwrap();
        let port = links.udp_local_addr(0).unwrap().port();
        let cmd = MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            target_system: 1,
            command: MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            ..Default::default()
        });
        let good = signed_frame(&cmd, key, 1);
        let wrong_key = signed_frame(&cmd, [8u8; 32], 2);
        for f in [
            frame(&hb(), false), // unsigned heartbeat: admitted
            frame(&cmd, false),  // unsigned command: rejected
            wrong_key,           // bad signature: rejected
            good.clone(),        // signed: admitted
            good,                // the same again (replay): rejected
        ] {
            gcs.send_to(&f, ("127.0.0.1", port)).unwrap();
        }
        let got = poll_until(&mut links, 2);
        std::thread::sleep(Duration::from_millis(50));
        let mut rest = Vec::new();
        links.poll(&mut rest);
        assert_eq!(got.len() + rest.len(), 2, "heartbeat + one signed command");
        assert_eq!(links.counters().rx_unsigned, 3);
        // Outgoing frames are signed (incompatibility flag 1, 13 more bytes),
        // also the patched ACK of an unknown command.
        let ack = COMMAND_ACK_DATA::default();
        let mut core = Links::new(&[None], 1, 1);
        core.set_signing_key(Some(key));
        let f = core.ack_for_unknown(&ack, 50000).unwrap();
        assert_eq!(f[2], 1);
        let sd =
            mavlink::SigningData::from_config(mavlink::SigningConfig::new(key, 0, false, false));
        let mut r = mavlink::MavlinkReader::new(&f[..]);
        let raw = r.read_any_raw_message::<MavMessage>().unwrap();
        let mavlink::MAVLinkMessageRaw::V2(v2) = raw else {
            panic!("v2")
        };
        assert!(
            sd.verify_signature(&v2),
            "our signature checks with the key"
        );
        assert_eq!(
            u16::from_le_bytes([v2.payload()[0], v2.payload()[1]]),
            50000
        );
    }

    #[test]
    fn signing_keys_parse() {
        assert_eq!(parse_signing_key(&[1u8; 32]), Ok([1u8; 32]));
        let hex = "00ff".repeat(16);
        let k = parse_signing_key(hex.as_bytes()).unwrap();
        assert_eq!((k[0], k[1]), (0, 255));
        assert!(parse_signing_key(b"short").is_err());
        assert!(parse_signing_key("zz".repeat(32).as_bytes()).is_err());
    }

    #[test]
    fn link_spec_parses() {
        assert_eq!(
            "udpout:127.0.0.1:14550".parse::<LinkSpec>(),
            Ok(LinkSpec::UdpOut("127.0.0.1:14550".parse().unwrap()))
        );
        assert_eq!(
            "udpin:0.0.0.0:14551".parse::<LinkSpec>(),
            Ok(LinkSpec::UdpIn("0.0.0.0:14551".parse().unwrap()))
        );
        assert!("udpout:nohost".parse::<LinkSpec>().is_err());
    }
}
