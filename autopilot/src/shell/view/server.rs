//! The viewer's threads: HTTP for the page, a WebSocket for the frames.
//!
//! Blocking std sockets and `tungstenite` (no async runtime: a handful of
//! clients, and a far smaller build than tokio + hyper). Threads:
//! - accept: a non-blocking listener polled every 20 ms; at most
//!   [`MAX_CLIENTS`] connections are served at once, the rest are closed at
//!   once and counted (`refused`).
//! - pump (live only): every 10 ms moves the tick's frames from the lock-free
//!   queue into the history as JSON, with the real-time factor.
//! - one per connection: reads the request (2 s limit), answers GET `/`,
//!   `/view.js` and the WebSocket `/ws`; anything else 404 (405 for other
//!   methods, 400 for what is not HTTP). A WebSocket client gets the scene,
//!   then the whole history, then new frames in batches. The page sends
//!   nothing: any data message from a client is garbage, and the client is
//!   dropped and counted. A client whose socket does not take a batch (a slow or
//!   stalled browser) skips frames, counted; after 10 s of that it is dropped.

use super::{Frame, Scene, TapCounters};
use crossbeam_queue::ArrayQueue;
use std::collections::VecDeque;
use std::io::{ErrorKind, Read, Write};
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};
use tungstenite::{Message, WebSocket};

/// Connections served at once (5 viewers in the tests, and then some).
pub const MAX_CLIENTS: usize = 16;
/// Frames kept for a page that connects late or reloads: 20 min at 50 Hz.
pub const HISTORY_FRAMES: usize = 60_000;
/// A request must arrive within this.
const REQUEST_TIMEOUT: Duration = Duration::from_secs(2);
/// A client whose socket takes nothing for this long is dropped.
const STALL_LIMIT: Duration = Duration::from_secs(10);
/// The largest request head accepted.
const MAX_HEAD: usize = 8192;

const INDEX_HTML: &str = include_str!("assets/index.html");
const VIEW_JS: &str = include_str!("assets/view.js");

/// What the viewer did, for the exit line and events.log.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct ViewStats {
    pub connections: u64,
    pub pages: u64,
    pub websockets: u64,
    pub not_found: u64,
    /// Requests that were not HTTP, or WebSocket clients that sent data or broke
    /// the protocol: dropped.
    pub garbage: u64,
    /// Connections over [`MAX_CLIENTS`]: closed at once.
    pub refused: u64,
    /// Frames the tick published, and those overwritten before the pump took them.
    pub published: u64,
    pub overwritten: u64,
    /// Frames sent to clients, and frames skipped for slow clients.
    pub frames_sent: u64,
    pub frames_dropped: u64,
    /// Clients dropped for not reading for [`STALL_LIMIT`].
    pub stalled: u64,
}

impl std::fmt::Display for ViewStats {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} connections ({} pages, {} WebSocket viewers, {} not found, {} garbage dropped, {} refused over {MAX_CLIENTS}); {} frames published ({} overwritten in the queue), {} sent, {} dropped for slow viewers, {} stalled viewers dropped",
            self.connections,
            self.pages,
            self.websockets,
            self.not_found,
            self.garbage,
            self.refused,
            self.published,
            self.overwritten,
            self.frames_sent,
            self.frames_dropped,
            self.stalled
        )
    }
}

#[derive(Default)]
struct Counters {
    connections: AtomicU64,
    pages: AtomicU64,
    websockets: AtomicU64,
    not_found: AtomicU64,
    garbage: AtomicU64,
    refused: AtomicU64,
    frames_sent: AtomicU64,
    frames_dropped: AtomicU64,
    stalled: AtomicU64,
}

fn bump(c: &AtomicU64) {
    c.fetch_add(1, Ordering::Relaxed);
}

/// Frames as JSON, with the index of the first one kept.
struct History {
    first: u64,
    frames: VecDeque<Arc<str>>,
    /// No more frames will come (replay, or the flight ended).
    finished: bool,
}

struct Shared {
    stop: AtomicBool,
    scene_json: String,
    history: Mutex<History>,
    counters: Counters,
    tap: Option<Arc<TapCounters>>,
    active: AtomicUsize,
}

impl Shared {
    fn history(&self) -> MutexGuard<'_, History> {
        // A viewer thread that panicked cannot have left the history half
        // written (pushes are single calls): keep serving.
        self.history.lock().unwrap_or_else(|p| p.into_inner())
    }
}

/// A running viewer; [`ViewServer::stop`] ends its threads and returns the counts.
pub struct ViewServer {
    shared: Arc<Shared>,
    threads: Vec<JoinHandle<()>>,
    addr: SocketAddr,
}

/// One frame as the page reads it (short keys: a frame is sent to every viewer).
pub fn frame_json(f: &Frame, rtf: f64) -> String {
    let num = |x: f64| {
        if x.is_finite() {
            serde_json::Value::from(x)
        } else {
            serde_json::Value::Null
        }
    };
    let arr = |v: &[f64]| serde_json::Value::Array(v.iter().map(|x| num(*x)).collect());
    serde_json::json!({
        "t": f.t_us as f64 * 1e-6,
        "t_us": f.t_us,
        "p": arr(&f.truth_m),
        "r": arr(&f.rot),
        "est": arr(&f.est_m),
        "sp": arr(&f.sp_m),
        "yaw": num(f.sp_yaw_rad),
        "e": arr(&f.error_m()),
        "f": arr(&f.rotor_n),
        "mode": f.mode,
        "phase": f.phase,
        "armed": f.armed,
        "rtf": num(rtf),
    })
    .to_string()
}

impl ViewServer {
    fn start(
        addr: SocketAddr,
        scene: &Scene,
        frames: Vec<Arc<str>>,
        finished: bool,
        tap: Option<Arc<TapCounters>>,
    ) -> std::io::Result<(ViewServer, Arc<Shared>)> {
        let listener = TcpListener::bind(addr)?;
        listener.set_nonblocking(true)?;
        let addr = listener.local_addr()?;
        let shared = Arc::new(Shared {
            stop: AtomicBool::new(false),
            scene_json: serde_json::to_string(scene).map_err(std::io::Error::other)?,
            history: Mutex::new(History {
                first: 0,
                frames: frames.into(),
                finished,
            }),
            counters: Counters::default(),
            tap,
            active: AtomicUsize::new(0),
        });
        let s = shared.clone();
        let accept = std::thread::Builder::new()
            .name("view-accept".into())
            .spawn(move || accept_loop(listener, s))?;
        Ok((
            ViewServer {
                shared: shared.clone(),
                threads: vec![accept],
                addr,
            },
            shared,
        ))
    }

    /// Serves a live flight: frames come from the tick's queue.
    pub fn live(
        addr: SocketAddr,
        scene: &Scene,
        queue: Arc<ArrayQueue<Frame>>,
        tap: Arc<TapCounters>,
    ) -> std::io::Result<ViewServer> {
        let (mut server, shared) = Self::start(addr, scene, Vec::new(), false, Some(tap))?;
        let pump = std::thread::Builder::new()
            .name("view-pump".into())
            .spawn(move || pump_loop(queue, shared))?;
        server.threads.push(pump);
        Ok(server)
    }

    /// Serves recorded frames (replay): all of them at connect.
    pub fn replay(
        addr: SocketAddr,
        scene: &Scene,
        frames: &[Frame],
    ) -> std::io::Result<ViewServer> {
        let json = frames
            .iter()
            .map(|f| Arc::from(frame_json(f, f64::NAN)))
            .collect();
        Ok(Self::start(addr, scene, json, true, None)?.0)
    }

    /// Where it listens (the port when asked for port 0).
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// The counts so far.
    pub fn stats(&self) -> ViewStats {
        let c = &self.shared.counters;
        let l = |a: &AtomicU64| a.load(Ordering::Relaxed);
        let (published, overwritten) = match &self.shared.tap {
            Some(t) => (l(&t.published), l(&t.overwritten)),
            None => (0, 0),
        };
        ViewStats {
            connections: l(&c.connections),
            pages: l(&c.pages),
            websockets: l(&c.websockets),
            not_found: l(&c.not_found),
            garbage: l(&c.garbage),
            refused: l(&c.refused),
            published,
            overwritten,
            frames_sent: l(&c.frames_sent),
            frames_dropped: l(&c.frames_dropped),
            stalled: l(&c.stalled),
        }
    }

    /// The flight is over: pages show it as ended (the server keeps serving).
    pub fn finish(&self) {
        self.shared.history().finished = true;
    }

    /// Stops every thread (connections are closed) and returns the counts.
    pub fn stop(mut self) -> ViewStats {
        self.shared.stop.store(true, Ordering::Relaxed);
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
        // Connection threads notice the flag within a poll (20 ms) and exit.
        let began = Instant::now();
        while self.shared.active.load(Ordering::Relaxed) > 0
            && began.elapsed() < Duration::from_secs(2)
        {
            std::thread::sleep(Duration::from_millis(10));
        }
        self.stats()
    }
}

fn pump_loop(queue: Arc<ArrayQueue<Frame>>, shared: Arc<Shared>) {
    // Real-time factor: simulation time over wall time across the last ~1 s.
    let mut marks: VecDeque<(Instant, u64)> = VecDeque::new();
    let mut rtf = f64::NAN;
    loop {
        let stopping = shared.stop.load(Ordering::Relaxed);
        let mut batch = Vec::new();
        while let Some(f) = queue.pop() {
            batch.push(f);
        }
        if let Some(last) = batch.last() {
            let now = Instant::now();
            marks.push_back((now, last.t_us));
            while marks.len() > 2 && now.duration_since(marks[0].0) > Duration::from_secs(1) {
                marks.pop_front();
            }
            if let (Some(a), Some(b)) = (marks.front(), marks.back()) {
                let wall = b.0.duration_since(a.0).as_secs_f64();
                if wall > 0.2 {
                    rtf = b.1.saturating_sub(a.1) as f64 * 1e-6 / wall;
                }
            }
            let json: Vec<Arc<str>> = batch
                .iter()
                .map(|f| Arc::from(frame_json(f, rtf)))
                .collect();
            let mut h = shared.history();
            for j in json {
                h.frames.push_back(j);
            }
            while h.frames.len() > HISTORY_FRAMES {
                h.frames.pop_front();
                h.first += 1;
            }
        }
        if stopping {
            return;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// Decrements the active count when a connection thread ends, however it ends.
struct Active(Arc<Shared>);
impl Drop for Active {
    fn drop(&mut self) {
        self.0.active.fetch_sub(1, Ordering::Relaxed);
    }
}

fn accept_loop(listener: TcpListener, shared: Arc<Shared>) {
    while !shared.stop.load(Ordering::Relaxed) {
        match listener.accept() {
            Ok((stream, _)) => {
                bump(&shared.counters.connections);
                if shared.active.load(Ordering::Relaxed) >= MAX_CLIENTS {
                    bump(&shared.counters.refused);
                    let _ = stream.shutdown(std::net::Shutdown::Both);
                    continue;
                }
                shared.active.fetch_add(1, Ordering::Relaxed);
                let guard = Active(shared.clone());
                let s = shared.clone();
                let spawned = std::thread::Builder::new()
                    .name("view-client".into())
                    .spawn(move || {
                        let _guard = guard;
                        serve_connection(stream, &s);
                    });
                if spawned.is_err() {
                    bump(&shared.counters.refused);
                }
            }
            Err(e) if e.kind() == ErrorKind::WouldBlock => {
                std::thread::sleep(Duration::from_millis(20));
            }
            Err(_) => std::thread::sleep(Duration::from_millis(20)),
        }
    }
}

/// What a request asks for.
#[derive(Debug, PartialEq, Eq)]
enum Route {
    Page(&'static str, &'static str),
    WebSocket,
    NotFound,
    BadMethod,
}

fn route(method: &str, path: &str, upgrade: bool) -> Route {
    let path = path.split('?').next().unwrap_or("");
    if method != "GET" {
        return Route::BadMethod;
    }
    match path {
        "/" | "/index.html" => Route::Page(INDEX_HTML, "text/html; charset=utf-8"),
        "/view.js" => Route::Page(VIEW_JS, "text/javascript; charset=utf-8"),
        "/ws" if upgrade => Route::WebSocket,
        _ => Route::NotFound,
    }
}

/// Peeks the request head (it stays in the socket for the WebSocket handshake).
/// Ok(None): not HTTP.
fn peek_head(stream: &TcpStream) -> std::io::Result<Option<(usize, String, String, bool)>> {
    let began = Instant::now();
    let mut buf = vec![0u8; MAX_HEAD];
    loop {
        let n = stream.peek(&mut buf)?;
        if n == 0 {
            return Err(ErrorKind::UnexpectedEof.into());
        }
        let mut headers = [httparse::EMPTY_HEADER; 32];
        let mut req = httparse::Request::new(&mut headers);
        match req.parse(&buf[..n]) {
            Ok(httparse::Status::Complete(len)) => {
                let upgrade = req.headers.iter().any(|h| {
                    h.name.eq_ignore_ascii_case("upgrade")
                        && String::from_utf8_lossy(h.value).eq_ignore_ascii_case("websocket")
                });
                let method = req.method.unwrap_or("").to_string();
                let path = req.path.unwrap_or("").to_string();
                return Ok(Some((len, method, path, upgrade)));
            }
            Ok(httparse::Status::Partial) if n < MAX_HEAD => {
                if began.elapsed() > REQUEST_TIMEOUT {
                    return Err(ErrorKind::TimedOut.into());
                }
                // Wait for more bytes than we have (peek returns at once otherwise).
                std::thread::sleep(Duration::from_millis(5));
            }
            _ => return Ok(None),
        }
    }
}

fn respond(stream: &mut TcpStream, status: &str, ctype: &str, body: &str) {
    let head = format!(
        "HTTP/1.1 {status}\r\nContent-Type: {ctype}\r\nContent-Length: {}\r\nCache-Control: no-store\r\nX-Content-Type-Options: nosniff\r\nConnection: close\r\n\r\n",
        body.len()
    );
    let _ = stream
        .write_all(head.as_bytes())
        .and_then(|()| stream.write_all(body.as_bytes()))
        .and_then(|()| stream.flush());
    let _ = stream.shutdown(std::net::Shutdown::Write);
}

fn serve_connection(mut stream: TcpStream, shared: &Shared) {
    let c = &shared.counters;
    if stream.set_read_timeout(Some(REQUEST_TIMEOUT)).is_err()
        || stream.set_write_timeout(Some(REQUEST_TIMEOUT)).is_err()
    {
        return;
    }
    let _ = stream.set_nodelay(true);
    let head = match peek_head(&stream) {
        Ok(Some(h)) => h,
        Ok(None) => {
            bump(&c.garbage);
            respond(
                &mut stream,
                "400 Bad Request",
                "text/plain",
                "bad request\n",
            );
            return;
        }
        // Closed or silent before a request: dropped, counted as garbage.
        Err(_) => {
            bump(&c.garbage);
            return;
        }
    };
    let (len, method, path, upgrade) = head;
    let r = route(&method, &path, upgrade);
    if r != Route::WebSocket {
        // Consume the head, so closing does not reset the connection before
        // the answer is read.
        let mut sink = vec![0u8; len];
        let _ = stream.read_exact(&mut sink);
    }
    match r {
        Route::Page(body, ctype) => {
            bump(&c.pages);
            respond(&mut stream, "200 OK", ctype, body);
        }
        Route::NotFound => {
            bump(&c.not_found);
            respond(&mut stream, "404 Not Found", "text/plain", "not found\n");
        }
        Route::BadMethod => {
            bump(&c.not_found);
            respond(
                &mut stream,
                "405 Method Not Allowed",
                "text/plain",
                "read-only: GET only\n",
            );
        }
        Route::WebSocket => match tungstenite::accept_with_config(stream, Some(ws_config())) {
            Ok(ws) => {
                bump(&c.websockets);
                stream_frames(ws, shared);
            }
            Err(_) => bump(&c.garbage),
        },
    }
}

/// The page sends nothing: a client's message or frame over 4 KiB is refused
/// (instead of tungstenite's 64 MiB default) before it is buffered.
fn ws_config() -> tungstenite::protocol::WebSocketConfig {
    tungstenite::protocol::WebSocketConfig::default()
        .max_message_size(Some(4096))
        .max_frame_size(Some(4096))
}

/// Frames per WebSocket message at most (a late page gets the history in chunks).
const BATCH: usize = 2000;

fn batch_json(frames: &[Arc<str>], finished: bool) -> String {
    let mut s = String::with_capacity(frames.iter().map(|f| f.len() + 1).sum::<usize>() + 48);
    s.push_str("{\"type\":\"frames\",\"finished\":");
    s.push_str(if finished { "true" } else { "false" });
    s.push_str(",\"frames\":[");
    for (i, f) in frames.iter().enumerate() {
        if i > 0 {
            s.push(',');
        }
        s.push_str(f);
    }
    s.push_str("]}");
    s
}

fn stream_frames(mut ws: WebSocket<TcpStream>, shared: &Shared) {
    let c = &shared.counters;
    // Poll period: the read timeout (the page sends nothing but pongs and close).
    if ws
        .get_mut()
        .set_read_timeout(Some(Duration::from_millis(20)))
        .is_err()
        || ws
            .get_mut()
            .set_write_timeout(Some(Duration::from_millis(50)))
            .is_err()
    {
        return;
    }
    let hello = format!("{{\"type\":\"scene\",\"scene\":{}}}", shared.scene_json);
    if ws.send(Message::text(hello)).is_err() {
        return;
    }
    let mut next: u64 = 0;
    let mut blocked_since: Option<Instant> = None;
    let mut sent_finished = false;
    loop {
        if shared.stop.load(Ordering::Relaxed) {
            let _ = ws.close(None);
            let _ = ws.flush();
            return;
        }
        match ws.read() {
            Ok(Message::Text(_)) | Ok(Message::Binary(_)) | Ok(Message::Frame(_)) => {
                // The page sends nothing: a client that does is not ours.
                bump(&c.garbage);
                return;
            }
            Ok(Message::Close(_)) => {
                let _ = ws.flush();
                return;
            }
            Ok(_) => {} // ping / pong
            Err(tungstenite::Error::Io(e))
                if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => {}
            Err(tungstenite::Error::ConnectionClosed) | Err(tungstenite::Error::AlreadyClosed) => {
                return
            }
            Err(tungstenite::Error::Io(_)) => return,
            Err(_) => {
                // Protocol violations, oversized or malformed frames.
                bump(&c.garbage);
                return;
            }
        }
        // Anything still queued from the last batch?
        if blocked_since.is_some() {
            match ws.flush() {
                Ok(()) => blocked_since = None,
                Err(tungstenite::Error::Io(e))
                    if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => {}
                Err(_) => return,
            }
        }
        let (frames, finished) = {
            let h = shared.history();
            let start = next.max(h.first);
            let end = h.first + h.frames.len() as u64;
            if blocked_since.is_some() {
                // A slow browser: skip what it cannot take.
                c.frames_dropped
                    .fetch_add(end.saturating_sub(start), Ordering::Relaxed);
                next = end;
                (Vec::new(), h.finished)
            } else {
                let take = (end.saturating_sub(start) as usize).min(BATCH);
                let skip = (start - h.first) as usize;
                let v: Vec<Arc<str>> = h.frames.iter().skip(skip).take(take).cloned().collect();
                next = start + take as u64;
                (v, h.finished && next == end)
            }
        };
        if let Some(since) = blocked_since {
            if since.elapsed() > STALL_LIMIT {
                bump(&c.stalled);
                return;
            }
            continue;
        }
        if frames.is_empty() && (!finished || sent_finished) {
            continue;
        }
        let n = frames.len() as u64;
        match ws.send(Message::text(batch_json(&frames, finished))) {
            Ok(()) => {
                c.frames_sent.fetch_add(n, Ordering::Relaxed);
                sent_finished = finished;
            }
            Err(tungstenite::Error::Io(e))
                if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) =>
            {
                // Queued in tungstenite's buffer; delivered when the socket drains.
                c.frames_sent.fetch_add(n, Ordering::Relaxed);
                sent_finished = finished;
                blocked_since = Some(Instant::now());
            }
            Err(tungstenite::Error::WriteBufferFull(_)) => {
                c.frames_dropped.fetch_add(n, Ordering::Relaxed);
                blocked_since = Some(Instant::now());
            }
            Err(_) => return,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::shell::view::Tap;

    fn frame(t_us: u64) -> Frame {
        Frame {
            t_us,
            truth_m: [0.1, 0.2, 0.3],
            rot: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
            est_m: [0.1, 0.2, 0.3],
            sp_m: [0.1, 0.2, 0.3],
            sp_yaw_rad: 0.0,
            rotor_n: [1.0; 4],
            mode: "AUTO.MISSION",
            phase: 2,
            armed: true,
        }
    }

    #[test]
    fn a_client_that_never_reads_loses_frames_and_the_tap_never_waits() {
        let (tap, queue, counters) = Tap::new();
        let scene = Scene::new("live", "test".into(), 0.2, 3.0);
        let server =
            ViewServer::live("127.0.0.1:0".parse().unwrap(), &scene, queue, counters).unwrap();
        let addr = server.addr();
        // A stalled browser: handshake, then never read.
        let stalled = TcpStream::connect(addr).unwrap();
        let (_stalled_ws, _) = tungstenite::client(format!("ws://{addr}/ws"), stalled).unwrap();
        // 60 000 frames (~25 MB of JSON) in bursts the pump can take.
        let mut publishing = Duration::ZERO;
        for burst in 0..60u64 {
            for k in 0..1000u64 {
                let t0 = Instant::now();
                tap.publish(frame((burst * 1000 + k) * 20_000));
                publishing += t0.elapsed();
            }
            std::thread::sleep(Duration::from_millis(15));
        }
        // A reading client meanwhile gets the history.
        let reader = TcpStream::connect(addr).unwrap();
        let (mut ws, _) = tungstenite::client(format!("ws://{addr}/ws"), reader).unwrap();
        let mut got = 0usize;
        while got < 1000 {
            match ws.read().unwrap() {
                Message::Text(t) => got += t.matches("\"t_us\"").count(),
                _ => continue,
            }
        }
        std::thread::sleep(Duration::from_millis(200));
        let st = server.stop();
        // Loopback socket buffers hold a few MB: the rest of 25 MB must be skipped.
        assert!(st.frames_dropped > 10_000, "{st}");
        assert_eq!(st.published, 60_000, "{st}");
        assert_eq!(st.websockets, 2, "{st}");
        // The tick's side is a few atomics: on average far below 20 µs (1 % of the
        // 2 ms control period) even on a loaded 2-core machine (a single call can
        // be pre-empted, so not the worst one).
        let mean = publishing / 60_000;
        assert!(mean < Duration::from_micros(20), "{mean:?}");
    }

    #[test]
    fn routes_serve_the_page_and_nothing_else() {
        assert!(matches!(route("GET", "/", false), Route::Page(_, _)));
        assert!(matches!(
            route("GET", "/view.js?v=1", false),
            Route::Page(_, _)
        ));
        assert_eq!(route("GET", "/ws", true), Route::WebSocket);
        assert_eq!(route("GET", "/ws", false), Route::NotFound);
        assert_eq!(route("GET", "/../etc/passwd", false), Route::NotFound);
        assert_eq!(route("POST", "/", false), Route::BadMethod);
    }

    #[test]
    fn frame_json_carries_the_numbers_bit_exact() {
        let f = Frame {
            t_us: 1_234_000,
            truth_m: [0.123_456_789_012_345_6, -1.0, 1.0],
            rot: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
            est_m: [f64::NAN; 3],
            sp_m: [0.2, -1.0, 1.0],
            sp_yaw_rad: 0.0,
            rotor_n: [1.0, 2.0, 3.0, 4.0],
            mode: "AUTO.MISSION",
            phase: 2,
            armed: true,
        };
        let v: serde_json::Value = serde_json::from_str(&frame_json(&f, 1.0)).unwrap();
        assert_eq!(v["p"][0].as_f64().unwrap(), f.truth_m[0]);
        assert_eq!(v["e"][0].as_f64().unwrap(), 0.2 - f.truth_m[0]);
        assert!(v["est"][0].is_null());
        assert_eq!(v["t_us"].as_u64().unwrap(), 1_234_000);
    }
}
