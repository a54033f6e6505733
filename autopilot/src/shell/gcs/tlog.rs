//! The `.tlog` telemetry log that MAVProxy, mavlogdump.py and MAVExplorer read:
//! every MAVLink frame sent or received, each record being
//!
//! ```text
//! u64 big-endian: wall-clock time, microseconds since the UNIX epoch
//! the raw frame bytes (MAVLink 1 or 2, signature included if any)
//! ```
//!
//! with nothing between records (pymavlink's `mavlogfile` reads exactly this).
//! The stamp is wall-clock on purpose: these tools show and align tlogs by
//! real time. The log must never take the vehicle down, so write errors are
//! counted ([`Tlog::errors`]), not returned, and nothing here panics.
//!
//! The control thread never touches the file: [`Tlog::record`] appends to a
//! batch in memory, [`Tlog::hand_off`] (once per GCS pass, so a few times per
//! tick) moves the batch to a writer thread, which owns the file. Under a
//! flooding GCS the log runs at about 0.5 MB/s, and its synchronous writes
//! inside the tick were measured to take 2.6-7 ms now and then (the flood
//! test, `tests/flood.rs`). Emptied batches come back to be reused, so the
//! steady state allocates nothing. If the disk stalls, batches queue up to
//! [`Tlog::MAX_QUEUED_BYTES`]; beyond that a batch is dropped and counted as
//! errors, not held in memory without bound. [`Tlog::flush`] and drop wait for
//! the writer, so a clean exit (SIGINT, SIGTERM, a lost simulator) leaves
//! every record on disk.

use std::fs::File;
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::mpsc::{self, Receiver, Sender};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{SystemTime, UNIX_EPOCH};

/// What the control thread sends the writer.
enum ToWriter {
    /// Records to append (whole records, stamp and frame).
    Batch(Vec<u8>),
    /// Flush the file, then answer.
    Flush(Sender<()>),
}

/// Counters shared with the writer thread.
#[derive(Debug, Default)]
struct Shared {
    errors: AtomicU64,
    queued_bytes: AtomicUsize,
}

/// An open `.tlog` being written.
#[derive(Debug)]
pub struct Tlog {
    pending: Vec<u8>,
    pending_records: u64,
    to_writer: Option<Sender<ToWriter>>,
    recycled: Receiver<Vec<u8>>,
    writer: Option<JoinHandle<()>>,
    shared: Arc<Shared>,
    path: PathBuf,
    records: u64,
}

impl Tlog {
    /// The file name inside the log folder.
    pub const FILE_NAME: &'static str = "gcs.tlog";
    /// Bytes handed to the writer and not yet written beyond which a batch is
    /// dropped (counted as errors): a stalled disk must not grow the
    /// vehicle's memory without bound. 16 MB is over 30 s of the flood test.
    pub const MAX_QUEUED_BYTES: usize = 16 << 20;

    /// Creates (truncating) `<dir>/gcs.tlog`, creating `dir` if needed, and
    /// starts its writer thread.
    pub fn create(dir: &Path) -> io::Result<Tlog> {
        std::fs::create_dir_all(dir)?;
        let path = dir.join(Self::FILE_NAME);
        let file = File::create(&path)?;
        Self::with_file(file, path, 64 * 1024)
    }

    fn with_file(file: File, path: PathBuf, buffer: usize) -> io::Result<Tlog> {
        let (to_writer, batches) = mpsc::channel::<ToWriter>();
        let (give_back, recycled) = mpsc::channel::<Vec<u8>>();
        let shared = Arc::new(Shared::default());
        let writer = {
            let shared = shared.clone();
            let out = BufWriter::with_capacity(buffer, file);
            std::thread::Builder::new()
                .name("tlog".into())
                .spawn(move || write_loop(out, &batches, &give_back, &shared))?
        };
        Ok(Tlog {
            pending: Vec::with_capacity(16 * 1024),
            pending_records: 0,
            to_writer: Some(to_writer),
            recycled,
            writer: Some(writer),
            shared,
            path,
            records: 0,
        })
    }

    /// Appends one record: `unix_us` then the frame as it went on the wire.
    /// An empty frame is not a frame and is skipped. Records reach the file
    /// after the next [`Tlog::hand_off`].
    pub fn record(&mut self, unix_us: u64, frame: &[u8]) {
        if frame.is_empty() {
            return;
        }
        self.pending.extend_from_slice(&unix_us.to_be_bytes());
        self.pending.extend_from_slice(frame);
        self.pending_records += 1;
    }

    /// Moves the records so far to the writer thread; never blocks.
    pub fn hand_off(&mut self) {
        if self.pending.is_empty() {
            return;
        }
        let n = self.pending.len();
        let queued = self.shared.queued_bytes.load(Ordering::Relaxed);
        let Some(tx) = self.to_writer.as_ref() else {
            return;
        };
        if queued.saturating_add(n) > Self::MAX_QUEUED_BYTES {
            self.shared
                .errors
                .fetch_add(self.pending_records, Ordering::Relaxed);
            self.pending.clear();
            self.pending_records = 0;
            return;
        }
        let next = self
            .recycled
            .try_recv()
            .unwrap_or_else(|_| Vec::with_capacity(n.max(16 * 1024)));
        let batch = std::mem::replace(&mut self.pending, next);
        self.shared.queued_bytes.fetch_add(n, Ordering::Relaxed);
        if tx.send(ToWriter::Batch(batch)).is_ok() {
            self.records += self.pending_records;
        } else {
            // The writer is gone (it cannot panic, but if it did): count.
            self.shared.queued_bytes.fetch_sub(n, Ordering::Relaxed);
            self.shared
                .errors
                .fetch_add(self.pending_records, Ordering::Relaxed);
        }
        self.pending_records = 0;
    }

    /// Hands off what is pending and waits until the writer has written and
    /// flushed it (at exit; a failure counts as an error).
    pub fn flush(&mut self) {
        self.hand_off();
        let Some(tx) = self.to_writer.as_ref() else {
            return;
        };
        let (done_tx, done_rx) = mpsc::channel();
        if tx.send(ToWriter::Flush(done_tx)).is_ok() {
            let _ = done_rx.recv();
        }
    }

    /// Records handed to the writer so far.
    pub fn records(&self) -> u64 {
        self.records
    }

    /// Records lost: failed writes or flushes, and batches dropped because
    /// the writer fell [`Tlog::MAX_QUEUED_BYTES`] behind.
    pub fn errors(&self) -> u64 {
        self.shared.errors.load(Ordering::Relaxed)
    }
}

/// The writer thread: appends batches, gives the emptied buffers back, and
/// ends when the control side hangs up (after writing everything sent).
fn write_loop(
    mut out: BufWriter<File>,
    batches: &Receiver<ToWriter>,
    give_back: &Sender<Vec<u8>>,
    shared: &Shared,
) {
    while let Ok(m) = batches.recv() {
        match m {
            ToWriter::Batch(mut b) => {
                if out.write_all(&b).is_err() {
                    shared.errors.fetch_add(1, Ordering::Relaxed);
                }
                shared.queued_bytes.fetch_sub(b.len(), Ordering::Relaxed);
                b.clear();
                let _ = give_back.send(b);
            }
            ToWriter::Flush(done) => {
                if out.flush().is_err() {
                    shared.errors.fetch_add(1, Ordering::Relaxed);
                }
                let _ = done.send(());
            }
        }
    }
    if out.flush().is_err() {
        shared.errors.fetch_add(1, Ordering::Relaxed);
    }
}

impl Drop for Tlog {
    /// Writes everything, stops the writer, and says on stderr if records
    /// were lost: nobody polls the counters, and an incomplete tlog should
    /// not pass unnoticed.
    fn drop(&mut self) {
        self.hand_off();
        self.to_writer = None; // hang up: the writer drains and ends
        if let Some(w) = self.writer.take() {
            let _ = w.join();
        }
        let errors = self.errors();
        if errors > 0 {
            eprintln!(
                "autopilot: {}: {} write(s) failed ({} records handed to the writer)",
                self.path.display(),
                errors,
                self.records
            );
        }
    }
}

/// Wall-clock time now, µs since the UNIX epoch (0 if the clock is before it).
pub fn unix_us_now() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| u64::try_from(d.as_micros()).unwrap_or(u64::MAX))
        .unwrap_or(0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::common::MavMessage;
    use mavlink::dialects::common::{
        MavAutopilot, MavCmd, MavFrame, MavModeFlag, MavParamType, MavState, MavType,
        HEARTBEAT_DATA, MISSION_ITEM_INT_DATA, PARAM_VALUE_DATA,
    };
    use mavlink::{MavHeader, MavlinkReader};

    fn scratch(name: &str) -> PathBuf {
        std::env::temp_dir().join(format!("autopilot-tlog-{}-{name}", std::process::id()))
    }

    fn header(seq: u8) -> MavHeader {
        MavHeader {
            system_id: 1,
            component_id: 1,
            sequence: seq,
        }
    }

    fn messages() -> Vec<MavMessage> {
        vec![
            MavMessage::HEARTBEAT(HEARTBEAT_DATA {
                custom_mode: 0x0404_0000,
                mavtype: MavType::MAV_TYPE_QUADROTOR,
                autopilot: MavAutopilot::MAV_AUTOPILOT_PX4,
                base_mode: MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                system_status: MavState::MAV_STATE_STANDBY,
                mavlink_version: 3,
            }),
            MavMessage::PARAM_VALUE(PARAM_VALUE_DATA {
                param_value: 3.5,
                param_count: 35,
                param_index: 0,
                param_id: "LARS_X_K1".into(),
                param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
            }),
            MavMessage::MISSION_ITEM_INT(MISSION_ITEM_INT_DATA {
                x: 329_858_000,
                y: -967_500_000,
                z: 1.5,
                seq: 4,
                command: MavCmd::MAV_CMD_NAV_WAYPOINT,
                frame: MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT,
                autocontinue: 1,
                ..Default::default()
            }),
        ]
    }

    /// Splits a tlog into (stamp, frame) the way pymavlink does: 8 bytes of
    /// stamp, then one frame whose length its header gives.
    fn split(bytes: &[u8]) -> Vec<(u64, &[u8])> {
        let mut out = Vec::new();
        let mut rest = bytes;
        while rest.len() >= 8 {
            let (stamp, tail) = rest.split_at(8);
            let stamp = u64::from_be_bytes(stamp.try_into().unwrap());
            let len = match tail[0] {
                0xfd => {
                    let signed = tail[2] & 1 != 0;
                    12 + usize::from(tail[1]) + if signed { 13 } else { 0 }
                }
                0xfe => 8 + usize::from(tail[1]),
                other => panic!("not a frame start: {other:#x}"),
            };
            let (frame, tail) = tail.split_at(len);
            out.push((stamp, frame));
            rest = tail;
        }
        assert!(rest.is_empty(), "trailing bytes");
        out
    }

    #[test]
    fn frames_read_back_with_their_stamps() {
        let dir = scratch("read-back");
        let msgs = messages();
        let t0 = 1_700_000_000_000_000u64;
        let path = {
            let mut log = Tlog::create(&dir).unwrap();
            for (i, m) in msgs.iter().enumerate() {
                let mut frame = Vec::new();
                mavlink::write_v2_msg(&mut frame, header(i as u8), m).unwrap();
                log.record(t0 + i as u64 * 1000, &frame);
                if i == 1 {
                    log.hand_off(); // records span several batches
                }
            }
            // A MAVLink 1 frame too (old GCSs send them; we log what came in).
            let mut v1 = Vec::new();
            mavlink::write_v1_msg(&mut v1, header(9), &msgs[0]).unwrap();
            log.record(t0 + 5000, &v1);
            log.record(t0 + 6000, &[]); // skipped
            let mut v2 = Vec::new();
            mavlink::write_v2_msg(&mut v2, header(10), &msgs[1]).unwrap();
            log.record(t0 + 7000, &v2);
            log.flush();
            assert_eq!(log.records(), 5);
            assert_eq!(log.errors(), 0);
            assert_eq!(log.path, dir.join("gcs.tlog"));
            log.path.clone()
        }; // dropped: flushed
        let bytes = std::fs::read(&path).unwrap();
        let records = split(&bytes);
        assert_eq!(records.len(), 5);
        let stamps: Vec<u64> = records.iter().map(|r| r.0).collect();
        assert_eq!(stamps, vec![t0, t0 + 1000, t0 + 2000, t0 + 5000, t0 + 7000]);
        let want = [&msgs[0], &msgs[1], &msgs[2], &msgs[0], &msgs[1]];
        let seqs = [0u8, 1, 2, 9, 10];
        for (k, (_, frame)) in records.iter().enumerate() {
            let mut reader = MavlinkReader::new(*frame);
            let (h, m): (MavHeader, MavMessage) = reader.read_any_message().unwrap();
            assert_eq!(&m, want[k], "record {k}");
            assert_eq!((h.system_id, h.sequence), (1, seqs[k]));
        }
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn create_truncates_and_makes_the_folder() {
        let dir = scratch("truncate").join("nested");
        {
            let mut log = Tlog::create(&dir).unwrap();
            log.record(1, &[0xfd, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0]);
        }
        assert_eq!(std::fs::metadata(dir.join("gcs.tlog")).unwrap().len(), 20);
        drop(Tlog::create(&dir).unwrap());
        assert_eq!(std::fs::metadata(dir.join("gcs.tlog")).unwrap().len(), 0);
        std::fs::remove_dir_all(dir.parent().unwrap()).ok();
    }

    #[test]
    fn write_errors_are_counted_not_raised() {
        // /dev/full accepts the open and fails every write with ENOSPC.
        let Ok(file) = File::options().write(true).open("/dev/full") else {
            return; // not on this system
        };
        let mut log = Tlog::with_file(file, PathBuf::from("/dev/full"), 16).unwrap();
        for _ in 0..4 {
            log.record(1, &[0u8; 32]); // larger than the buffer: written through
            log.hand_off();
        }
        log.flush();
        assert!(log.errors() >= 4, "errors {}", log.errors());
    }

    #[test]
    fn the_clock_is_plausible() {
        let now = unix_us_now();
        // After 2024-01-01 and before 2100.
        assert!(now > 1_704_067_200_000_000 && now < 4_102_444_800_000_000);
    }
}
