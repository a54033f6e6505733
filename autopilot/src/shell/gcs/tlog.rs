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

use std::fs::File;
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};
use std::time::{SystemTime, UNIX_EPOCH};

/// An open `.tlog` being written.
#[derive(Debug)]
pub struct Tlog {
    out: BufWriter<File>,
    path: PathBuf,
    records: u64,
    errors: u64,
}

impl Tlog {
    /// The file name inside the log folder.
    pub const FILE_NAME: &'static str = "gcs.tlog";

    /// Creates (truncating) `<dir>/gcs.tlog`, creating `dir` if needed.
    pub fn create(dir: &Path) -> io::Result<Tlog> {
        std::fs::create_dir_all(dir)?;
        let path = dir.join(Self::FILE_NAME);
        let file = File::create(&path)?;
        Ok(Tlog {
            out: BufWriter::with_capacity(64 * 1024, file),
            path,
            records: 0,
            errors: 0,
        })
    }

    /// Appends one record: `unix_us` then the frame as it went on the wire.
    /// An empty frame is not a frame and is skipped. A failed write counts
    /// one error (the record may then be partial: readers resynchronise on
    /// the next magic byte).
    pub fn record(&mut self, unix_us: u64, frame: &[u8]) {
        if frame.is_empty() {
            return;
        }
        let ok = self
            .out
            .write_all(&unix_us.to_be_bytes())
            .and_then(|()| self.out.write_all(frame));
        match ok {
            Ok(()) => self.records += 1,
            Err(_) => self.errors += 1,
        }
    }

    /// Pushes buffered records to the file (counting a failure as an error).
    pub fn flush(&mut self) {
        if self.out.flush().is_err() {
            self.errors += 1;
        }
    }
}

impl Drop for Tlog {
    /// Flushes, and says on stderr if records were lost: nobody polls the
    /// counters, and an incomplete tlog should not pass unnoticed.
    fn drop(&mut self) {
        self.flush();
        if self.errors > 0 {
            eprintln!(
                "autopilot: {}: {} write(s) failed ({} records written)",
                self.path.display(),
                self.errors,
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
            }
            // A MAVLink 1 frame too (old GCSs send them; we log what came in).
            let mut v1 = Vec::new();
            mavlink::write_v1_msg(&mut v1, header(9), &msgs[0]).unwrap();
            log.record(t0 + 5000, &v1);
            log.record(t0 + 6000, &[]); // skipped
            let mut v2 = Vec::new();
            mavlink::write_v2_msg(&mut v2, header(10), &msgs[1]).unwrap();
            log.record(t0 + 7000, &v2);
            assert_eq!(log.records, 5);
            log.flush();
            assert_eq!(log.errors, 0);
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
        let mut log = Tlog {
            out: BufWriter::with_capacity(16, file),
            path: PathBuf::from("/dev/full"),
            records: 0,
            errors: 0,
        };
        for _ in 0..4 {
            log.record(1, &[0u8; 32]); // larger than the buffer: written through
        }
        log.flush();
        assert!(log.errors >= 4, "errors {}", log.errors);
        assert_eq!(log.records, 0);
    }

    #[test]
    fn the_clock_is_plausible() {
        let now = unix_us_now();
        // After 2024-01-01 and before 2100.
        assert!(now > 1_704_067_200_000_000 && now < 4_102_444_800_000_000);
    }
}
