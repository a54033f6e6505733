//! The ground-station I/O thread: the sockets, the framing, MAVLink 2 signing
//! and the `.tlog` live on a thread of their own, which runs a tokio
//! (current-thread) runtime; the control thread only exchanges decoded
//! messages with it through two bounded queues ([`LinkPort`]).
//!
//! ```text
//!  control thread (lockstep tick)            GCS I/O thread (tokio)
//!  Gcs::handle_incoming ── poll ◄── inbound ◄── UDP readers, TCP readers
//!  Gcs::flush_replies  ── send ──► outbound ──► encode, sign, send, .tlog
//! ```
//!
//! The tick makes no socket or file system call and never waits for the
//! ground station: [`LinkPort::poll`] takes what is queued (at most
//! [`MAX_INCOMING_PER_POLL`] messages, which bounds a tick's share of a
//! flood), and [`LinkPort::send`] pushes onto a lock-free queue. A full queue
//! drops the message and counts it ([`LinkCounters::rx_queue_full`],
//! [`LinkCounters::tx_queue_full`]), so a flood or a stalled I/O thread costs
//! messages, never control ticks. The one cost left on the control thread is
//! waking the I/O thread ([`LinkPort::wake`], once per tick: an eventfd write
//! inside tokio when that thread sleeps; waking it per message was a tenth of
//! the tick under the flood test). The `events.log` lines go the same way.
//!
//! The peers the I/O thread knows are published as a bit set the control
//! thread reads lock-free ([`LinkPort::peer_ids`], for the telemetry fan-out),
//! and the link counters as atomics. A peer appears in the set before its
//! first message is queued, so an answer to it always has somewhere to go.
//!
//! A port without sockets (the fuzz target, unit tests) starts no thread: it
//! frames and encodes on the calling thread with the same code, and sends
//! nowhere.

use super::links::{Dest, Incoming, LinkCounters, LinkSpec, Links, PeerId};
use super::tlog::{self, Tlog};
use crossbeam_queue::ArrayQueue;
use mavlink::dialects::common::{MavMessage, COMMAND_ACK_DATA};
use std::cell::RefCell;
use std::collections::HashMap;
use std::io;
use std::io::Write;
use std::net::SocketAddr;
use std::rc::Rc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering::Relaxed};
use std::sync::Arc;
use std::time::Duration;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::sync::{mpsc, watch, Notify};

/// Messages queued from the I/O thread to the control thread. At the flood
/// test's 10,000 messages per second this is 0.4 s of backlog; the control
/// thread takes up to [`MAX_INCOMING_PER_POLL`] per tick (128,000 per second
/// at 500 Hz), so it fills only when the control thread stalls.
pub const INBOUND_CAPACITY: usize = 4096;
/// Messages queued from the control thread to the I/O thread (replies,
/// telemetry and `events.log` lines: a parameter list at the full rate is a
/// few hundred).
pub const OUTBOUND_CAPACITY: usize = 4096;
/// Most messages one [`LinkPort::poll`] hands to the tick. The tick's cost
/// per message is the router's (about 5 µs for the flood's mix), so 256 is
/// well under the 2 ms period; the rest waits in the queue for the next tick.
pub const MAX_INCOMING_PER_POLL: usize = 256;
/// Frames queued for one TCP connection's writer; more are dropped (counted
/// as send errors), as a full socket buffer dropped them before.
const TCP_WRITE_QUEUE: usize = 256;
/// The UDP receive buffer: a datagram longer than this is truncated (and its
/// tail counted as junk), as before.
const UDP_BUF: usize = 2048;
/// How often the I/O thread hands `.tlog` records to the tlog writer.
const TLOG_HAND_OFF: Duration = Duration::from_millis(20);

/// What the control thread asks of the I/O thread.
enum Out {
    To(PeerId, MavMessage),
    All(MavMessage),
    /// A COMMAND_ACK naming a command number the dialect has no MavCmd for
    /// ([`Links::ack_for_unknown`]).
    AckUnknown {
        peer: PeerId,
        ack: COMMAND_ACK_DATA,
        command: u16,
    },
    /// One `events.log` line.
    Event(String),
    /// Flush the `.tlog` and `events.log`, then answer (at exit).
    Flush(std::sync::mpsc::Sender<()>),
}

/// Counters and the peer set, written by the I/O thread, read by the control
/// thread.
struct Shared {
    rx_msgs: AtomicU64,
    rx_bad: AtomicU64,
    rx_unsigned: AtomicU64,
    tx_msgs: AtomicU64,
    tx_errors: AtomicU64,
    rx_queue_full: AtomicU64,
    /// Bit `i` of word `i / 64`: peer `i` is known.
    peers: Vec<AtomicU64>,
}

impl Shared {
    fn new(max_peers: usize) -> Self {
        Self {
            rx_msgs: AtomicU64::new(0),
            rx_bad: AtomicU64::new(0),
            rx_unsigned: AtomicU64::new(0),
            tx_msgs: AtomicU64::new(0),
            tx_errors: AtomicU64::new(0),
            rx_queue_full: AtomicU64::new(0),
            peers: (0..max_peers.div_ceil(64).max(1))
                .map(|_| AtomicU64::new(0))
                .collect(),
        }
    }

    /// Publishes the core's counters, and its peers when they changed since
    /// generation `seen` (the I/O thread, after each change).
    fn publish(&self, core: &Links, seen: &mut u64) {
        let c = core.counters();
        self.rx_msgs.store(c.rx_msgs, Relaxed);
        self.rx_bad.store(c.rx_bad, Relaxed);
        self.rx_unsigned.store(c.rx_unsigned, Relaxed);
        self.tx_msgs.store(c.tx_msgs, Relaxed);
        self.tx_errors.store(c.tx_errors, Relaxed);
        if *seen == core.peer_generation() {
            return;
        }
        *seen = core.peer_generation();
        let mut words = vec![0u64; self.peers.len()];
        for p in core.peer_ids() {
            if let Some(w) = words.get_mut(p / 64) {
                *w |= 1 << (p % 64);
            }
        }
        for (a, w) in self.peers.iter().zip(words) {
            a.store(w, Relaxed);
        }
    }
}

/// The control thread's outbound queue and the I/O thread's wake-up.
struct Outbound {
    queue: ArrayQueue<Out>,
    wake: Notify,
    /// The control thread is gone: send what is queued, then end.
    closed: AtomicBool,
}

/// The I/O thread and its queues.
struct Thread {
    inbound: mpsc::Receiver<Incoming>,
    outbound: Arc<Outbound>,
    key: watch::Sender<Option<[u8; 32]>>,
    shared: Arc<Shared>,
    join: Option<std::thread::JoinHandle<()>>,
    udp_addrs: Vec<SocketAddr>,
    tcp_addr: Option<SocketAddr>,
}

/// The control thread's side of the ground-station links (module docs).
pub struct LinkPort {
    thread: Option<Thread>,
    /// Framing on the calling thread: the socket-free port's whole link, and
    /// [`LinkPort::ingest_datagram`] (the fuzz target's entry) on either.
    local: Links,
    /// `events.log` of a port without a thread (written on the calling thread).
    events: Option<std::io::BufWriter<std::fs::File>>,
    signing: bool,
    tx_queue_full: u64,
}

/// Binds one UDP link: (socket, the fixed peer of a `udpout` link).
fn bind_udp(spec: &LinkSpec) -> io::Result<(std::net::UdpSocket, Option<SocketAddr>)> {
    let (socket, fixed) = match spec {
        LinkSpec::UdpOut(a) => (std::net::UdpSocket::bind("0.0.0.0:0")?, Some(*a)),
        LinkSpec::UdpIn(a) => (
            std::net::UdpSocket::bind(a)
                .map_err(|e| io::Error::new(e.kind(), format!("cannot listen on udp {a}: {e}")))?,
            None,
        ),
    };
    socket.set_nonblocking(true)?;
    Ok((socket, fixed))
}

impl LinkPort {
    /// Binds the UDP links and the TCP server and starts the I/O thread (no
    /// thread without sockets). A link that cannot bind is an error naming it
    /// (the operator asked for it). `tlog` records every frame sent and
    /// received; `events` gets the [`LinkPort::log_event`] lines.
    pub fn open(
        specs: &[LinkSpec],
        tcp_port: Option<u16>,
        system_id: u8,
        component_id: u8,
        signing: Option<[u8; 32]>,
        tlog: Option<Tlog>,
        events: Option<std::fs::File>,
    ) -> io::Result<Self> {
        let mut udp = Vec::new();
        for spec in specs {
            udp.push(bind_udp(spec)?);
        }
        let listener = match tcp_port {
            Some(p) => {
                let l = std::net::TcpListener::bind(("0.0.0.0", p)).map_err(|e| {
                    io::Error::new(e.kind(), format!("cannot listen on tcp port {p}: {e}"))
                })?;
                l.set_nonblocking(true)?;
                Some(l)
            }
            None => None,
        };
        let fixed: Vec<Option<SocketAddr>> = udp.iter().map(|(_, f)| *f).collect();
        let mut local = Links::new(&fixed, system_id, component_id);
        local.set_signing_key(signing);
        let events = events.map(std::io::BufWriter::new);
        let mut port = Self {
            thread: None,
            local,
            events: None,
            signing: signing.is_some(),
            tx_queue_full: 0,
        };
        if udp.is_empty() && listener.is_none() {
            port.events = events;
            return Ok(port);
        }
        let mut core = Links::new(&fixed, system_id, component_id);
        core.set_signing_key(signing);
        let udp_addrs = udp
            .iter()
            .map(|(s, _)| s.local_addr())
            .collect::<io::Result<Vec<_>>>()?;
        let tcp_addr = listener.as_ref().map(|l| l.local_addr()).transpose()?;
        let rt = tokio::runtime::Builder::new_current_thread()
            .enable_io()
            .enable_time()
            .build()?;
        // Sockets join the runtime's reactor here (it needs its context); the
        // I/O thread then owns them. Each UDP socket is cloned: the reader
        // task owns the tokio one, sends go out on the plain one (a send that
        // would block drops the frame, counted, as before).
        let (udp_rx, udp_tx, listener) = {
            let _enter = rt.enter();
            let mut rx = Vec::new();
            let mut tx = Vec::new();
            for (s, _) in udp {
                tx.push(s.try_clone()?);
                rx.push(tokio::net::UdpSocket::from_std(s)?);
            }
            let l = listener
                .map(tokio::net::TcpListener::from_std)
                .transpose()?;
            (rx, tx, l)
        };
        let max_peers =
            specs.len() * (super::links::MAX_UDP_PEERS + 1) + super::links::MAX_TCP_PEERS + 1;
        let shared = Arc::new(Shared::new(max_peers));
        let mut seen = u64::MAX;
        shared.publish(&core, &mut seen);
        let (in_tx, in_rx) = mpsc::channel(INBOUND_CAPACITY);
        let outbound = Arc::new(Outbound {
            queue: ArrayQueue::new(OUTBOUND_CAPACITY),
            wake: Notify::new(),
            closed: AtomicBool::new(false),
        });
        let (key_tx, key_rx) = watch::channel(signing);
        let io = Io {
            core,
            udp_send: udp_tx,
            tcp_writers: HashMap::new(),
            inbound: in_tx,
            shared: shared.clone(),
            tlog,
            events,
            scratch: Vec::new(),
            seen,
        };
        let out_rx = outbound.clone();
        let join = std::thread::Builder::new()
            .name("gcs-io".into())
            .spawn(move || io_main(rt, io, udp_rx, listener, out_rx, key_rx))?;
        port.thread = Some(Thread {
            inbound: in_rx,
            outbound,
            key: key_tx,
            shared,
            join: Some(join),
            udp_addrs,
            tcp_addr,
        });
        Ok(port)
    }

    /// The local address of UDP link `i` (tests bind ephemeral ports).
    pub fn udp_local_addr(&self, i: usize) -> Option<SocketAddr> {
        self.thread.as_ref()?.udp_addrs.get(i).copied()
    }

    /// The TCP server's local address.
    pub fn tcp_local_addr(&self) -> Option<SocketAddr> {
        self.thread.as_ref()?.tcp_addr
    }

    /// The messages received since the last poll, oldest first (at most
    /// [`MAX_INCOMING_PER_POLL`]; the rest stay queued).
    pub fn poll(&mut self, out: &mut Vec<Incoming>) {
        let Some(t) = self.thread.as_mut() else {
            return;
        };
        for _ in 0..MAX_INCOMING_PER_POLL {
            match t.inbound.try_recv() {
                Ok(m) => out.push(m),
                Err(_) => break,
            }
        }
    }

    /// One datagram's frames from `peer`, framed and admitted exactly as a
    /// socket's, on the calling thread (the fuzz target's entry).
    pub fn ingest_datagram(&mut self, peer: PeerId, bytes: &[u8], out: &mut Vec<Incoming>) {
        self.local.ingest_datagram(peer, bytes, out);
    }

    fn queue(&mut self, o: Out) {
        match self.thread.as_ref() {
            Some(t) => {
                if t.outbound.queue.push(o).is_err() {
                    self.tx_queue_full += 1;
                }
            }
            // No sockets: encoded (so every reply is still built and framed)
            // and sent nowhere.
            None => match o {
                Out::To(peer, msg) => {
                    if let Some(f) = self.local.encode(&msg) {
                        self.local
                            .count_tx(self.local.dest(peer).is_some() && !f.is_empty());
                    }
                }
                Out::All(msg) => {
                    let _ = self.local.encode(&msg);
                }
                Out::AckUnknown { ack, command, .. } => {
                    let _ = self.local.ack_for_unknown(&ack, command);
                }
                Out::Event(line) => write_event(&mut self.events, &line),
                Out::Flush(done) => {
                    if let Some(f) = self.events.as_mut() {
                        let _ = f.flush();
                    }
                    let _ = done.send(());
                }
            },
        }
    }

    /// Wakes the I/O thread for what was queued since the last wake (once
    /// per tick: the control thread's one system call for the ground station,
    /// and only when that thread sleeps).
    pub fn wake(&self) {
        if let Some(t) = &self.thread {
            if !t.outbound.queue.is_empty() {
                t.outbound.wake.notify_one();
            }
        }
    }

    /// Appends a line to `events.log` (written and flushed by the I/O thread).
    pub fn log_event(&mut self, line: String) {
        self.queue(Out::Event(line));
    }

    /// Sends `msg` to one peer.
    pub fn send(&mut self, peer: PeerId, msg: MavMessage) {
        self.queue(Out::To(peer, msg));
    }

    /// Sends `msg` to every peer (one sequence number: it is one message).
    pub fn broadcast(&mut self, msg: MavMessage) {
        self.queue(Out::All(msg));
    }

    /// A COMMAND_ACK for a command number the dialect has no MavCmd for
    /// (see [`Links::ack_for_unknown`]).
    pub fn send_ack_for_unknown(&mut self, peer: PeerId, ack: &COMMAND_ACK_DATA, command: u16) {
        self.queue(Out::AckUnknown {
            peer,
            ack: ack.clone(),
            command,
        });
    }

    /// Turns signing on with `key` (or off with None). Frames queued after
    /// this call are signed with the new key; incoming frames are checked
    /// with it from the I/O thread's next wake-up on.
    pub fn set_signing_key(&mut self, key: Option<[u8; 32]>) {
        self.signing = key.is_some();
        self.local.set_signing_key(key);
        if let Some(t) = &self.thread {
            t.key.send_replace(key);
        }
    }

    pub fn signing_enabled(&self) -> bool {
        self.signing
    }

    /// The link counters (the I/O thread's, as of its last change).
    pub fn counters(&self) -> LinkCounters {
        match &self.thread {
            Some(t) => LinkCounters {
                rx_msgs: t.shared.rx_msgs.load(Relaxed),
                rx_bad: t.shared.rx_bad.load(Relaxed),
                rx_unsigned: t.shared.rx_unsigned.load(Relaxed),
                tx_msgs: t.shared.tx_msgs.load(Relaxed),
                tx_errors: t.shared.tx_errors.load(Relaxed),
                rx_queue_full: t.shared.rx_queue_full.load(Relaxed),
                tx_queue_full: self.tx_queue_full,
            },
            None => LinkCounters {
                tx_queue_full: self.tx_queue_full,
                ..self.local.counters()
            },
        }
    }

    /// Peers currently known (for telemetry fan-out), lowest id first.
    pub fn peer_ids(&self) -> Vec<PeerId> {
        let Some(t) = &self.thread else {
            return self.local.peer_ids();
        };
        let mut v = Vec::new();
        for (wi, w) in t.shared.peers.iter().enumerate() {
            let mut bits = w.load(Relaxed);
            while bits != 0 {
                let b = bits.trailing_zeros() as usize;
                v.push(wi * 64 + b);
                bits &= bits - 1;
            }
        }
        v
    }

    /// Waits (up to 2 s) until everything queued so far is sent and the
    /// `.tlog` is on disk. For the exit path only: it blocks.
    pub fn flush(&mut self) {
        let (done, wait) = std::sync::mpsc::channel();
        self.queue(Out::Flush(done));
        self.wake();
        let _ = wait.recv_timeout(Duration::from_secs(2));
    }
}

impl Drop for LinkPort {
    /// Closes the outbound queue (the I/O thread sends what is queued,
    /// flushes the `.tlog` and ends) and waits for the thread.
    fn drop(&mut self) {
        if let Some(t) = self.thread.as_mut() {
            t.outbound
                .closed
                .store(true, std::sync::atomic::Ordering::Release);
            t.outbound.wake.notify_one();
            if let Some(j) = t.join.take() {
                let _ = j.join();
            }
        }
    }
}

/// The I/O thread's state, shared by its tasks (one thread: `Rc<RefCell>`).
struct Io {
    core: Links,
    udp_send: Vec<std::net::UdpSocket>,
    tcp_writers: HashMap<PeerId, mpsc::Sender<Vec<u8>>>,
    inbound: mpsc::Sender<Incoming>,
    shared: Arc<Shared>,
    tlog: Option<Tlog>,
    events: Option<std::io::BufWriter<std::fs::File>>,
    scratch: Vec<Incoming>,
    /// The peer generation last published.
    seen: u64,
}

impl Io {
    /// Queues what the core decoded for the control thread (a full queue
    /// drops, counted), records the frames in the `.tlog` and publishes the
    /// counters and peers.
    fn deliver(&mut self) {
        let frames = self.core.take_received_frames();
        if let Some(t) = self.tlog.as_mut() {
            let now = tlog::unix_us_now();
            for f in &frames {
                t.record(now, f);
            }
        }
        // Peers first: an answer to a new peer must find it in the set.
        self.publish();
        for m in self.scratch.drain(..) {
            if self.inbound.try_send(m).is_err() {
                self.shared.rx_queue_full.fetch_add(1, Relaxed);
            }
        }
    }

    fn udp_in(&mut self, link: usize, from: SocketAddr, bytes: &[u8]) {
        let mut out = std::mem::take(&mut self.scratch);
        self.core.ingest_udp(link, from, bytes, &mut out);
        self.scratch = out;
        self.deliver();
    }

    fn tcp_in(&mut self, id: PeerId, bytes: &[u8]) {
        let mut out = std::mem::take(&mut self.scratch);
        self.core.ingest_tcp(id, bytes, &mut out);
        self.scratch = out;
        self.deliver();
    }

    fn tcp_closed(&mut self, id: PeerId) {
        self.core.tcp_close(id);
        self.tcp_writers.remove(&id);
        self.publish();
    }

    fn publish(&mut self) {
        self.shared.publish(&self.core, &mut self.seen);
    }

    /// Sends one frame to one peer; false if it could not go.
    fn send_frame(&mut self, peer: PeerId, frame: &[u8]) -> bool {
        match self.core.dest(peer) {
            Some(Dest::Udp { link, addr }) => self
                .udp_send
                .get(link)
                .is_some_and(|s| s.send_to(frame, addr).is_ok()),
            Some(Dest::Tcp) => match self.tcp_writers.get(&peer) {
                Some(w) => match w.try_send(frame.to_vec()) {
                    Ok(()) => true,
                    // Full: dropped rather than wait. Closed: the writer
                    // failed; the reader sees the connection end and
                    // forgets the peer.
                    Err(_) => false,
                },
                None => false,
            },
            None => false,
        }
    }

    fn record(&mut self, frame: &[u8]) {
        if let Some(t) = self.tlog.as_mut() {
            t.record(tlog::unix_us_now(), frame);
        }
    }

    fn out(&mut self, o: Out) {
        match o {
            Out::To(peer, msg) => {
                if let Some(f) = self.core.encode(&msg) {
                    let ok = self.send_frame(peer, &f);
                    self.core.count_tx(ok);
                    self.record(&f);
                }
            }
            Out::All(msg) => {
                if let Some(f) = self.core.encode(&msg) {
                    for p in self.core.peer_ids() {
                        let ok = self.send_frame(p, &f);
                        self.core.count_tx(ok);
                    }
                    self.record(&f);
                }
            }
            Out::AckUnknown { peer, ack, command } => {
                if let Some(f) = self.core.ack_for_unknown(&ack, command) {
                    let ok = self.send_frame(peer, &f);
                    self.core.count_tx(ok);
                    self.record(&f);
                }
            }
            Out::Event(line) => write_event(&mut self.events, &line),
            Out::Flush(done) => {
                if let Some(t) = self.tlog.as_mut() {
                    t.flush();
                }
                if let Some(f) = self.events.as_mut() {
                    let _ = f.flush();
                }
                let _ = done.send(());
            }
        }
    }

    fn apply_key(&mut self, key: &mut watch::Receiver<Option<[u8; 32]>>) {
        if key.has_changed().unwrap_or(false) {
            let k = *key.borrow_and_update();
            self.core.set_signing_key(k);
        }
    }
}

/// The I/O thread: a reader task per UDP link and per TCP connection, the
/// TCP acceptor, and the outbound queue served by the main future; it ends
/// when the control thread closes the outbound queue.
fn io_main(
    rt: tokio::runtime::Runtime,
    io: Io,
    udp: Vec<tokio::net::UdpSocket>,
    listener: Option<tokio::net::TcpListener>,
    outbound: Arc<Outbound>,
    mut key: watch::Receiver<Option<[u8; 32]>>,
) {
    let io = Rc::new(RefCell::new(io));
    let local = tokio::task::LocalSet::new();
    local.block_on(&rt, async {
        for (link, sock) in udp.into_iter().enumerate() {
            tokio::task::spawn_local(udp_reader(io.clone(), link, sock));
        }
        if let Some(l) = listener {
            tokio::task::spawn_local(tcp_acceptor(io.clone(), l));
        }
        let mut hand_off = tokio::time::interval(TLOG_HAND_OFF);
        hand_off.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
        loop {
            tokio::select! {
                () = outbound.wake.notified() => {
                    let mut s = io.borrow_mut();
                    s.apply_key(&mut key);
                    while let Some(o) = outbound.queue.pop() {
                        s.out(o);
                    }
                    s.publish();
                    if outbound.closed.load(std::sync::atomic::Ordering::Acquire) {
                        // Anything pushed before `closed` was set is out.
                        while let Some(o) = outbound.queue.pop() {
                            s.out(o);
                        }
                        break;
                    }
                }
                Ok(()) = key.changed() => io.borrow_mut().apply_key(&mut key),
                _ = hand_off.tick() => {
                    if let Some(t) = io.borrow_mut().tlog.as_mut() {
                        t.hand_off();
                    }
                }
            }
        }
    });
    let mut s = io.borrow_mut();
    if let Some(t) = s.tlog.as_mut() {
        t.flush();
    }
    if let Some(f) = s.events.as_mut() {
        let _ = f.flush();
    }
}

/// One `events.log` line, flushed at once: events are rare, and a crash must
/// not lose the reason it happened.
fn write_event(f: &mut Option<std::io::BufWriter<std::fs::File>>, line: &str) {
    if let Some(f) = f.as_mut() {
        let _ = writeln!(f, "{line}");
        let _ = f.flush();
    }
}

async fn udp_reader(io: Rc<RefCell<Io>>, link: usize, sock: tokio::net::UdpSocket) {
    let mut buf = vec![0u8; UDP_BUF];
    loop {
        match sock.recv_from(&mut buf).await {
            Ok((n, from)) => io.borrow_mut().udp_in(link, from, &buf[..n]),
            // ConnectionRefused (an ICMP port-unreachable from a peer that
            // went away) and the like are not fatal: read on, after a pause
            // so an error that repeats cannot spin the thread.
            Err(_) => tokio::time::sleep(Duration::from_millis(1)).await,
        }
    }
}

async fn tcp_acceptor(io: Rc<RefCell<Io>>, listener: tokio::net::TcpListener) {
    loop {
        let Ok((stream, _)) = listener.accept().await else {
            tokio::time::sleep(Duration::from_millis(10)).await;
            continue;
        };
        if stream.set_nodelay(true).is_err() {
            continue; // dropped: closes the connection
        }
        let Some(id) = io.borrow_mut().core.tcp_open() else {
            continue; // too many connections: closed at once
        };
        let (reader, writer) = stream.into_split();
        let (wtx, wrx) = mpsc::channel(TCP_WRITE_QUEUE);
        {
            let mut s = io.borrow_mut();
            s.tcp_writers.insert(id, wtx);
            s.publish();
        }
        tokio::task::spawn_local(tcp_writer(writer, wrx));
        tokio::task::spawn_local(tcp_reader(io.clone(), id, reader));
    }
}

async fn tcp_reader(io: Rc<RefCell<Io>>, id: PeerId, mut r: tokio::net::tcp::OwnedReadHalf) {
    let mut buf = vec![0u8; 4096];
    loop {
        match r.read(&mut buf).await {
            Ok(0) => break,
            Ok(n) => io.borrow_mut().tcp_in(id, &buf[..n]),
            Err(e) if e.kind() == io::ErrorKind::Interrupted => continue,
            Err(_) => break,
        }
    }
    io.borrow_mut().tcp_closed(id);
}

async fn tcp_writer(mut w: tokio::net::tcp::OwnedWriteHalf, mut frames: mpsc::Receiver<Vec<u8>>) {
    while let Some(f) = frames.recv().await {
        if w.write_all(&f).await.is_err() {
            break;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::common::*;
    use std::net::UdpSocket;
    use std::time::Instant;

    fn hb_frame() -> Vec<u8> {
        let msg = MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode: 0,
            mavtype: MavType::MAV_TYPE_GCS,
            autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
            base_mode: MavModeFlag::empty(),
            system_status: MavState::MAV_STATE_ACTIVE,
            mavlink_version: 3,
        });
        let h = mavlink::MavHeader {
            system_id: 255,
            component_id: 190,
            sequence: 0,
        };
        let mut b = Vec::new();
        mavlink::write_v2_msg(&mut b, h, &msg).unwrap();
        b
    }

    #[test]
    fn a_full_inbound_queue_drops_and_counts() {
        let gcs = UdpSocket::bind("127.0.0.1:0").unwrap();
        let mut port = LinkPort::open(
            &[LinkSpec::UdpOut(gcs.local_addr().unwrap())],
            None,
            1,
            1,
            None,
            None,
            None,
        )
        .unwrap();
        let to = port.udp_local_addr(0).unwrap();
        let n = INBOUND_CAPACITY + 100;
        let f = hb_frame();
        // Nobody polls: the first INBOUND_CAPACITY wait, the rest are dropped.
        for k in (0..n).step_by(32) {
            for _ in k..(k + 32).min(n) {
                gcs.send_to(&f, to).unwrap();
            }
            let want = (k + 32).min(n) as u64;
            let t0 = Instant::now();
            while port.counters().rx_msgs < want && t0.elapsed() < Duration::from_secs(2) {
                std::thread::sleep(Duration::from_millis(1));
            }
        }
        let c = port.counters();
        assert_eq!(c.rx_msgs, n as u64, "every datagram read and framed");
        assert_eq!(c.rx_queue_full, 100, "the overflow counted");
        let mut got = Vec::new();
        while got.len() < n {
            let before = got.len();
            port.poll(&mut got);
            if got.len() == before {
                break;
            }
        }
        assert_eq!(got.len(), INBOUND_CAPACITY, "the queue's worth delivered");
    }

    #[test]
    fn a_port_without_sockets_starts_no_thread_and_still_frames() {
        let mut port = LinkPort::open(&[], None, 1, 1, None, None, None).unwrap();
        assert!(port.thread.is_none());
        let mut got = Vec::new();
        port.ingest_datagram(3, &hb_frame(), &mut got);
        assert_eq!(got.len(), 1);
        assert_eq!(got[0].peer, 3);
        port.broadcast(MavMessage::HEARTBEAT(HEARTBEAT_DATA::default()));
        port.send(0, MavMessage::HEARTBEAT(HEARTBEAT_DATA::default()));
        // Peer 0 does not exist: a send error, as on a socket.
        assert_eq!(port.counters().tx_errors, 1);
        assert_eq!(port.counters().tx_queue_full, 0);
        port.flush(); // answers at once
    }
}
