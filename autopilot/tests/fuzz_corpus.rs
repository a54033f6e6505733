//! The fuzz corpus on stable (docs/fuzzing.md).
//!
//! `corpus_and_regressions_replay` (CI) runs every file of `fuzz/corpus/**`
//! and `fuzz/regressions/**` through the fuzz target's body
//! (`autopilot::shell::gcs::fuzz::one_input`): none may panic. Files under a
//! `frames` folder are raw datagrams (the `frames` target) and are wrapped
//! into one datagram chunk first, as that target does.
//!
//! `make_seed_corpus` (ignored) writes the seed inputs into `fuzz/corpus/gcs/`
//! and `fuzz/corpus/frames/`:
//! `cargo test -p autopilot --test fuzz_corpus -- --ignored make_seed_corpus`.
//! Each gcs seed is one ground-station session in the harness's chunk format
//! (`[kind][len lo][len hi][bytes]`; kind 0 datagram, 1 structured message,
//! 2 ticks, 3 health/battery): every message the router handles, with
//! sensible and bad values, and control ticks between them.

#![cfg(feature = "shell")]
#![allow(deprecated)] // SET_MODE, PING, MISSION_ITEM, MISSION_REQUEST, the `_INT` frames

use autopilot::shell::gcs::fuzz::one_input;
use autopilot::shell::gcs::mission_frames::{upload_items, wire_from_item, FrameRef};
use mavlink::dialects::common::*;
use mavlink::{MavHeader, MavlinkVersion, Message};
use mission::items::cmd;
use mission::Item;
use std::path::{Path, PathBuf};

fn fuzz_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../fuzz")
}

fn files_under(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for e in entries.flatten() {
        let p = e.path();
        if p.is_dir() {
            files_under(&p, out);
        } else if p.is_file() {
            out.push(p);
        }
    }
}

/// One datagram chunk around raw bytes: what the `frames` target feeds.
fn datagram_input(bytes: &[u8]) -> Vec<u8> {
    let bytes = &bytes[..bytes.len().min(usize::from(u16::MAX))];
    chunk(0, bytes)
}

#[test]
fn corpus_and_regressions_replay() {
    let root = fuzz_dir();
    let mut corpus = Vec::new();
    files_under(&root.join("corpus"), &mut corpus);
    let mut regressions = Vec::new();
    files_under(&root.join("regressions"), &mut regressions);
    let gcs_seeds = corpus
        .iter()
        .filter(|p| p.components().any(|c| c.as_os_str() == "gcs"))
        .count();
    assert!(
        gcs_seeds > 0,
        "fuzz/corpus/gcs is empty: run the ignored make_seed_corpus test"
    );
    let started = std::time::Instant::now();
    let mut failed = Vec::new();
    let mut bytes = 0usize;
    for path in corpus.iter().chain(&regressions) {
        if path.file_name().is_some_and(|n| n == "README.md") {
            continue;
        }
        let data = std::fs::read(path).unwrap();
        bytes += data.len();
        let input = if path.components().any(|c| c.as_os_str() == "frames") {
            datagram_input(&data)
        } else {
            data
        };
        let r = std::panic::catch_unwind(|| one_input(&input));
        if r.is_err() {
            failed.push(path.display().to_string());
        }
    }
    eprintln!(
        "replayed {} corpus + {} regression files ({} bytes) in {:.2?}",
        corpus.len(),
        regressions.len(),
        bytes,
        started.elapsed()
    );
    assert!(failed.is_empty(), "inputs that panic: {failed:#?}");
}

// ---------------------------------------------------------------- seed corpus

fn chunk(kind: u8, bytes: &[u8]) -> Vec<u8> {
    let len = u16::try_from(bytes.len()).expect("chunk longer than 65535 bytes");
    let mut v = vec![kind];
    v.extend(len.to_le_bytes());
    v.extend_from_slice(bytes);
    v
}

/// A session being written: chunks appended in order.
#[derive(Default, Clone)]
struct Session(Vec<u8>);

const GCS: MavHeader = MavHeader {
    system_id: 255,
    component_id: 190,
    sequence: 0,
};

impl Session {
    /// A structured message (id + payload, decoded by the dialect).
    fn msg(mut self, m: &MavMessage) -> Self {
        let mut payload = [0u8; 255];
        let n = m.ser(MavlinkVersion::V2, &mut payload);
        let mut b = m.message_id().to_le_bytes()[..3].to_vec();
        b.extend_from_slice(&payload[..n]);
        self.0.extend(chunk(1, &b));
        self
    }

    /// A structured chunk with a payload the dialect may not decode.
    fn raw_msg(mut self, id: u32, payload: &[u8]) -> Self {
        let mut b = id.to_le_bytes()[..3].to_vec();
        b.extend_from_slice(payload);
        self.0.extend(chunk(1, &b));
        self
    }

    /// A whole datagram (framing, CRC, signing policy).
    fn datagram(mut self, bytes: &[u8]) -> Self {
        self.0.extend(chunk(0, bytes));
        self
    }

    /// `n` control ticks of 2 ms (in chunks of at most 255).
    fn ticks(mut self, mut n: u32) -> Self {
        while n > 0 {
            let k = n.min(255);
            self.0.extend(chunk(2, &[k as u8]));
            n -= k;
        }
        self
    }

    /// `s` seconds of ticks with a ground-station HEARTBEAT each second.
    fn seconds(mut self, s: f64) -> Self {
        let mut left = (s * 500.0).round() as u32;
        while left > 0 {
            let n = left.min(500);
            self = self.heartbeat().ticks(n);
            left -= n;
        }
        self
    }

    /// Estimate health and battery remaining (0-255 → 0-100 %).
    fn health(mut self, healthy: bool, battery: u8) -> Self {
        self.0.extend(chunk(3, &[u8::from(!healthy), battery]));
        self
    }

    fn heartbeat(self) -> Self {
        self.msg(&MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            mavtype: MavType::MAV_TYPE_GCS,
            autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
            mavlink_version: 3,
            ..Default::default()
        }))
    }

    fn long(self, command: MavCmd, p: [f32; 7]) -> Self {
        self.msg(&long(command, p))
    }

    fn int(self, command: MavCmd, frame: MavFrame, p: [f32; 4], x: i32, y: i32, z: f32) -> Self {
        self.msg(&MavMessage::COMMAND_INT(COMMAND_INT_DATA {
            param1: p[0],
            param2: p[1],
            param3: p[2],
            param4: p[3],
            x,
            y,
            z,
            command,
            target_system: 1,
            target_component: 1,
            frame,
            ..Default::default()
        }))
    }

    fn arm(self) -> Self {
        self.long(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, p1(1.0))
    }

    fn takeoff(self) -> Self {
        self.long(MavCmd::MAV_CMD_NAV_TAKEOFF, nan7())
    }

    /// DO_SET_MODE to a PX4 (main, sub) mode.
    fn mode(self, main: u8, sub: u8) -> Self {
        self.long(
            MavCmd::MAV_CMD_DO_SET_MODE,
            [1.0, f32::from(main), f32::from(sub), 0.0, 0.0, 0.0, 0.0],
        )
    }

    fn flying(self) -> Self {
        self.heartbeat().ticks(10).arm().takeoff().seconds(4.0)
    }

    fn upload(mut self, items: &[MISSION_ITEM_INT_DATA]) -> Self {
        self = self.msg(&MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
            count: items.len() as u16,
            target_system: 1,
            target_component: 1,
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
            opaque_id: 0,
        }));
        for it in items {
            let mut it = it.clone();
            it.target_system = 1;
            it.target_component = 1;
            self = self.msg(&MavMessage::MISSION_ITEM_INT(it)).ticks(1);
        }
        self
    }

    fn setpoint(self, mask: u16, frame: MavFrame, v: [f32; 11]) -> Self {
        self.msg(&setpoint(mask, frame, v))
    }
}

fn long(command: MavCmd, p: [f32; 7]) -> MavMessage {
    MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        param1: p[0],
        param2: p[1],
        param3: p[2],
        param4: p[3],
        param5: p[4],
        param6: p[5],
        param7: p[6],
        command,
        target_system: 1,
        target_component: 1,
        confirmation: 0,
    })
}

fn setpoint(mask: u16, frame: MavFrame, v: [f32; 11]) -> MavMessage {
    MavMessage::SET_POSITION_TARGET_LOCAL_NED(SET_POSITION_TARGET_LOCAL_NED_DATA {
        time_boot_ms: 0,
        x: v[0],
        y: v[1],
        z: v[2],
        vx: v[3],
        vy: v[4],
        vz: v[5],
        afx: v[6],
        afy: v[7],
        afz: v[8],
        yaw: v[9],
        yaw_rate: v[10],
        target_system: 1,
        target_component: 1,
        coordinate_frame: frame,
        type_mask: PositionTargetTypemask::from_bits_truncate(mask),
    })
}

fn p1(x: f32) -> [f32; 7] {
    [x, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
}

fn nan7() -> [f32; 7] {
    [f32::NAN; 7]
}

fn item(seq: u16, command: u16, params: [f64; 4], pos_m: Option<[f64; 3]>) -> Item {
    Item {
        seq,
        command,
        params,
        pos_m,
        autocontinue: true,
    }
}

fn frames() -> FrameRef {
    FrameRef {
        origin: Default::default(),
        home_z_m: 0.0,
    }
}

/// Items → wire (LOCAL_NED for positions, MISSION for none), renumbered.
fn wire(items: &[Item]) -> Vec<MISSION_ITEM_INT_DATA> {
    let items: Vec<Item> = items
        .iter()
        .enumerate()
        .map(|(i, it)| Item {
            seq: i as u16,
            ..*it
        })
        .collect();
    upload_items(&items, &frames()).expect("seed items encode")
}

/// A mission of standard items and every user-range item, all valid.
fn every_item_mission() -> Vec<Item> {
    let n = f64::NAN;
    vec![
        item(0, cmd::QB_SET_TAKEOFF, [0.5, 1.0, 0.05, 10.0], None),
        item(0, cmd::QB_SET_TRANSFER, [0.0, 0.0, 2.0, 0.5], None),
        item(0, cmd::QB_PARAMS, [0.5, 0.5, 2.0, 0.0], None),
        item(0, cmd::QB_SET_LAND, [0.5, 0.1, 1.0, 0.0], None),
        item(0, cmd::QB_PARAMS, [0.02, 0.0, 0.0, 0.0], None),
        item(0, cmd::NAV_TAKEOFF, [0.0, 0.0, 0.0, n], Some([n, n, 1.0])),
        item(0, cmd::DO_CHANGE_SPEED, [1.0, 0.5, -1.0, 0.0], None),
        item(
            0,
            cmd::NAV_WAYPOINT,
            [0.5, 0.1, 0.0, 90.0],
            Some([0.5, 0.0, 1.0]),
        ),
        item(
            0,
            cmd::NAV_LOITER_TIME,
            [0.5, 0.0, 0.0, 0.0],
            Some([0.5, 0.5, 1.0]),
        ),
        item(
            0,
            cmd::NAV_LOITER_TURNS,
            [0.25, 0.0, 0.3, 0.0],
            Some([0.0, 0.0, 1.0]),
        ),
        item(
            0,
            cmd::QB_TRACK_HOLD,
            [0.5, 0.0, 0.0, 0.0],
            Some([0.0, 0.0, 1.0]),
        ),
        item(
            0,
            cmd::QB_TRACK_CIRCLE,
            [1.0, 0.3, 1.0, 0.0],
            Some([0.0, 0.0, 1.0]),
        ),
        item(0, cmd::QB_PARAMS, [0.0, 0.0, 0.0, 0.0], None),
        item(
            0,
            cmd::QB_TRACK_HEIGHT_CIRCLE,
            [1.0, 0.3, 1.0, 0.0],
            Some([0.0, 0.0, 1.0]),
        ),
        item(0, cmd::QB_PARAMS, [0.0, 0.0, 0.1, 1.0], None),
        item(0, cmd::QB_PARAMS, [0.0, 0.5, 2.0, 0.0], None),
        item(
            0,
            cmd::QB_TRACK_VERTICAL_CIRCLE,
            [1.0, 0.2, 1.0, 0.0],
            Some([0.0, 0.0, 1.0]),
        ),
        item(0, cmd::QB_PARAMS, [0.0, 0.0, 0.5, 0.0], None),
        item(
            0,
            cmd::QB_TRACK_LISSAJOUS,
            [1.0, 0.0, 0.0, 0.0],
            Some([0.0, 0.0, 1.0]),
        ),
        item(0, cmd::QB_PARAMS, [0.2, 0.2, 0.1, 0.0], None),
        item(0, cmd::QB_PARAMS, [1.0, 2.0, 1.0, 0.0], None),
        item(0, cmd::QB_PARAMS, [0.0, 1.5, 0.0, 0.0], None),
        item(
            0,
            cmd::NAV_LOITER_UNLIM,
            [0.0, 0.0, 0.0, n],
            Some([n, n, n]),
        ),
    ]
}

/// Short valid missions ending in each landing kind.
fn short_missions() -> Vec<(&'static str, Vec<Item>)> {
    let n = f64::NAN;
    let takeoff = item(0, cmd::NAV_TAKEOFF, [0.0; 4], Some([n, n, 1.0]));
    let wp = item(
        0,
        cmd::NAV_WAYPOINT,
        [0.0, 0.1, 0.0, n],
        Some([0.3, -0.2, 1.0]),
    );
    vec![
        (
            "land-here",
            vec![
                takeoff,
                wp,
                item(0, cmd::NAV_LAND, [0.0, 0.0, 0.0, n], Some([n, n, 0.0])),
            ],
        ),
        (
            "land-at",
            vec![
                takeoff,
                item(
                    0,
                    cmd::NAV_LAND,
                    [0.0, 0.0, 0.0, 45.0],
                    Some([0.2, 0.2, 0.0]),
                ),
            ],
        ),
        (
            "land-mission-frame",
            vec![takeoff, item(0, cmd::NAV_LAND, [0.0, 0.0, 0.0, n], None)],
        ),
        (
            "rtl",
            vec![
                takeoff,
                wp,
                item(0, cmd::NAV_RETURN_TO_LAUNCH, [0.0; 4], None),
            ],
        ),
        ("no-takeoff", vec![wp]),
        (
            "hold-at-end",
            vec![
                takeoff,
                item(
                    0,
                    cmd::QB_TRACK_HOLD,
                    [0.5, 1.0, n, n],
                    Some([0.0, 0.0, 1.0]),
                ),
            ],
        ),
    ]
}

/// Invalid missions: each refused with a different MISSION_ACK result.
fn bad_missions() -> Vec<(&'static str, Vec<Item>)> {
    let n = f64::NAN;
    let takeoff = item(0, cmd::NAV_TAKEOFF, [0.0; 4], Some([n, n, 1.0]));
    let with = |it: Item| vec![takeoff, it];
    vec![
        (
            "unsupported",
            with(item(0, 31005, [0.0; 4], Some([0.0; 3]))),
        ),
        ("user5", with(item(0, 31014, [0.0; 4], None))),
        (
            "hold-bad-duration",
            with(item(
                0,
                cmd::QB_TRACK_HOLD,
                [-1.0, 0.0, 0.0, 0.0],
                Some([0.0, 0.0, 1.0]),
            )),
        ),
        (
            "hold-reserved-param",
            with(item(
                0,
                cmd::QB_TRACK_HOLD,
                [1.0, 0.0, 7.0, 0.0],
                Some([0.0, 0.0, 1.0]),
            )),
        ),
        (
            "circle-missing-continuation",
            with(item(
                0,
                cmd::QB_TRACK_CIRCLE,
                [1.0, 0.3, 1.0, 0.0],
                Some([0.0, 0.0, 1.0]),
            )),
        ),
        (
            "stray-params",
            with(item(0, cmd::QB_PARAMS, [0.0; 4], None)),
        ),
        (
            "circle-radius-huge",
            vec![
                takeoff,
                item(
                    0,
                    cmd::QB_TRACK_CIRCLE,
                    [1.0, 150.0, 1.0, 0.0],
                    Some([0.0, 0.0, 1.0]),
                ),
                item(0, cmd::QB_PARAMS, [0.0; 4], None),
            ],
        ),
        (
            "lissajous-nan",
            vec![
                takeoff,
                item(
                    0,
                    cmd::QB_TRACK_LISSAJOUS,
                    [1.0, 0.0, 0.0, 0.0],
                    Some([0.0, 0.0, 1.0]),
                ),
                item(0, cmd::QB_PARAMS, [n, 0.2, 0.1, 0.0], None),
                item(0, cmd::QB_PARAMS, [1.0, 2.0, 1.0, 0.0], None),
                item(0, cmd::QB_PARAMS, [0.0, 1.5, 0.0, 0.0], None),
            ],
        ),
        (
            "waypoint-far",
            with(item(
                0,
                cmd::NAV_WAYPOINT,
                [0.0; 4],
                Some([5000.0, 0.0, 1.0]),
            )),
        ),
        (
            "waypoint-outside-fence",
            with(item(
                0,
                cmd::NAV_WAYPOINT,
                [0.0; 4],
                Some([0.0, 0.0, 500.0]),
            )),
        ),
        (
            "loiter-turns-zero-radius",
            with(item(
                0,
                cmd::NAV_LOITER_TURNS,
                [1.0, 0.0, 0.0, 0.0],
                Some([0.0, 0.0, 1.0]),
            )),
        ),
        (
            "set-land-inverted",
            vec![
                item(0, cmd::QB_SET_LAND, [0.5, 0.1, 1.0, 0.5], None),
                item(0, cmd::QB_PARAMS, [0.1, 0.0, 0.0, 0.0], None),
                takeoff,
            ],
        ),
        (
            "transfer-bad-mode",
            vec![
                item(0, cmd::QB_SET_TRANSFER, [3.0, 0.0, 2.0, 0.5], None),
                item(0, cmd::QB_PARAMS, [0.5, 0.5, 2.0, 0.0], None),
            ],
        ),
        (
            "change-speed-huge",
            with(item(0, cmd::DO_CHANGE_SPEED, [1.0, 1e9, 0.0, 0.0], None)),
        ),
        (
            "takeoff-below-home",
            vec![item(0, cmd::NAV_TAKEOFF, [0.0; 4], Some([n, n, -1.0]))],
        ),
        (
            "yaw-huge",
            with(item(
                0,
                cmd::NAV_WAYPOINT,
                [0.0, 0.0, 0.0, 1e6],
                Some([0.0, 0.0, 1.0]),
            )),
        ),
    ]
}

fn sessions() -> Vec<(String, Vec<u8>)> {
    let mut out: Vec<(String, Session)> = Vec::new();
    let mut add = |name: &str, s: Session| out.push((name.to_string(), s));
    let start = Session::default().ticks(5);
    let n = f32::NAN;
    let inf = f32::INFINITY;

    // ------------------------------------------------------------ commands
    add(
        "arm-takeoff-land",
        start
            .clone()
            .flying()
            .long(MavCmd::MAV_CMD_NAV_LAND, [0.0; 7])
            .seconds(6.0),
    );
    add(
        "arm-takeoff-rtl",
        start
            .clone()
            .flying()
            .long(MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH, [0.0; 7])
            .seconds(6.0),
    );
    add(
        "arm-unhealthy",
        start.clone().health(false, 255).arm().ticks(10),
    );
    add(
        "arm-force-unhealthy",
        start
            .clone()
            .health(false, 255)
            .long(
                MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
                [1.0, 21196.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            )
            .ticks(10),
    );
    add(
        "arm-bad-param",
        start
            .clone()
            .long(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, p1(0.5))
            .long(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, p1(n))
            .ticks(2),
    );
    add(
        "disarm-in-flight",
        start
            .clone()
            .flying()
            .long(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, p1(0.0))
            .ticks(5)
            .long(
                MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
                [0.0, 21196.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            )
            .seconds(1.0),
    );
    add("arm-idle-autodisarm", start.clone().arm().seconds(11.0));
    add("takeoff-disarmed", start.clone().takeoff().ticks(2));
    add(
        "takeoff-amsl",
        start
            .clone()
            .arm()
            .long(MavCmd::MAV_CMD_NAV_TAKEOFF, [0.0, 0.0, 0.0, n, n, n, 201.5])
            .seconds(3.0),
    );
    add(
        "takeoff-below-home",
        start
            .clone()
            .arm()
            .long(MavCmd::MAV_CMD_NAV_TAKEOFF, [0.0, 0.0, 0.0, n, n, n, 100.0])
            .ticks(2),
    );
    add(
        "takeoff-too-high",
        start
            .clone()
            .arm()
            .long(MavCmd::MAV_CMD_NAV_TAKEOFF, [0.0, 0.0, 0.0, n, n, n, 1e6])
            .ticks(2),
    );
    add(
        "takeoff-inf",
        start
            .clone()
            .arm()
            .long(MavCmd::MAV_CMD_NAV_TAKEOFF, [0.0, 0.0, 0.0, n, n, n, inf])
            .ticks(2),
    );
    add(
        "takeoff-latlon-bad",
        start
            .clone()
            .arm()
            .long(
                MavCmd::MAV_CMD_NAV_TAKEOFF,
                [0.0, 0.0, 0.0, n, 95.0, 200.0, 201.0],
            )
            .ticks(2),
    );
    add(
        "takeoff-int-local",
        start
            .clone()
            .arm()
            .int(
                MavCmd::MAV_CMD_NAV_TAKEOFF,
                MavFrame::MAV_FRAME_LOCAL_NED,
                [0.0; 4],
                0,
                0,
                -1.2,
            )
            .seconds(3.0),
    );
    add(
        "takeoff-int-relative",
        start
            .clone()
            .arm()
            .int(
                MavCmd::MAV_CMD_NAV_TAKEOFF,
                MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                [0.0; 4],
                0,
                0,
                1.0,
            )
            .seconds(3.0),
    );
    add(
        "takeoff-int-bad-frame",
        start
            .clone()
            .arm()
            .int(
                MavCmd::MAV_CMD_NAV_TAKEOFF,
                MavFrame::MAV_FRAME_BODY_FRD,
                [0.0; 4],
                0,
                0,
                1.0,
            )
            .ticks(2),
    );
    add(
        "land-disarmed",
        start
            .clone()
            .long(MavCmd::MAV_CMD_NAV_LAND, [0.0; 7])
            .long(MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH, [0.0; 7])
            .ticks(2),
    );
    for (main, sub) in [
        (3, 0),
        (6, 0),
        (4, 2),
        (4, 3),
        (4, 4),
        (4, 5),
        (4, 6),
        (1, 0),
        (2, 0),
        (4, 9),
        (255, 255),
    ] {
        add(
            &format!("set-mode-{main}-{sub}"),
            start.clone().flying().mode(main, sub).seconds(2.0),
        );
    }
    add(
        "set-mode-no-custom-bit",
        start
            .clone()
            .long(
                MavCmd::MAV_CMD_DO_SET_MODE,
                [0.0, 3.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            )
            .ticks(2),
    );
    add(
        "set-mode-nan",
        start
            .clone()
            .long(MavCmd::MAV_CMD_DO_SET_MODE, [n, n, n, 0.0, 0.0, 0.0, 0.0])
            .ticks(2),
    );
    for std_mode in [0.0, 1.0, 2.0, 5.0, 6.0, 7.0, 8.0, 1.5, -1.0, 300.0] {
        add(
            &format!("standard-mode-{std_mode}"),
            start
                .clone()
                .flying()
                .long(MavCmd::MAV_CMD_DO_SET_STANDARD_MODE, p1(std_mode))
                .seconds(1.0),
        );
    }
    add(
        "mission-start-none",
        start
            .clone()
            .long(MavCmd::MAV_CMD_MISSION_START, [0.0; 7])
            .ticks(2),
    );
    add(
        "mission-start-bad-item",
        start
            .clone()
            .upload(&wire(&short_missions()[0].1))
            .arm()
            .long(MavCmd::MAV_CMD_MISSION_START, p1(99.0))
            .long(MavCmd::MAV_CMD_MISSION_START, p1(n))
            .long(MavCmd::MAV_CMD_MISSION_START, p1(-3.0))
            .ticks(5),
    );
    add(
        "reposition-long",
        start
            .clone()
            .flying()
            .long(
                MavCmd::MAV_CMD_DO_REPOSITION,
                [-1.0, 0.0, 0.0, 90.0, n, n, 201.0],
            )
            .seconds(3.0),
    );
    add(
        "reposition-latlon",
        start
            .clone()
            .flying()
            .long(
                MavCmd::MAV_CMD_DO_REPOSITION,
                [-1.0, 0.0, 0.0, n, 47.397_75, 8.545_6, 201.0],
            )
            .seconds(3.0),
    );
    add(
        "reposition-int-local",
        start
            .clone()
            .flying()
            .int(
                MavCmd::MAV_CMD_DO_REPOSITION,
                MavFrame::MAV_FRAME_LOCAL_NED,
                [-1.0, 0.0, 0.0, 45.0],
                5_000,
                -3_000,
                -1.0,
            )
            .seconds(3.0),
    );
    add(
        "reposition-int-enu",
        start
            .clone()
            .flying()
            .int(
                MavCmd::MAV_CMD_DO_REPOSITION,
                MavFrame::MAV_FRAME_LOCAL_ENU,
                [-1.0, 0.0, 0.0, n],
                5_000,
                -3_000,
                1.0,
            )
            .seconds(3.0),
    );
    add(
        "reposition-int-global",
        start
            .clone()
            .flying()
            .int(
                MavCmd::MAV_CMD_DO_REPOSITION,
                MavFrame::MAV_FRAME_GLOBAL_INT,
                [-1.0, 0.0, 0.0, n],
                473_977_500,
                85_456_000,
                201.0,
            )
            .seconds(3.0),
    );
    add(
        "reposition-int-far",
        start
            .clone()
            .flying()
            .int(
                MavCmd::MAV_CMD_DO_REPOSITION,
                MavFrame::MAV_FRAME_LOCAL_NED,
                [0.0; 4],
                i32::MAX,
                i32::MIN,
                -1e30,
            )
            .seconds(1.0),
    );
    add(
        "reposition-int-bad-lat",
        start
            .clone()
            .flying()
            .int(
                MavCmd::MAV_CMD_DO_REPOSITION,
                MavFrame::MAV_FRAME_GLOBAL_INT,
                [0.0; 4],
                950_000_000,
                0,
                0.0,
            )
            .ticks(2),
    );
    add(
        "reposition-int-mission-frame",
        start
            .clone()
            .flying()
            .int(
                MavCmd::MAV_CMD_DO_REPOSITION,
                MavFrame::MAV_FRAME_MISSION,
                [0.0; 4],
                1,
                1,
                1.0,
            )
            .ticks(2),
    );
    add(
        "reposition-disarmed",
        start
            .clone()
            .long(
                MavCmd::MAV_CMD_DO_REPOSITION,
                [-1.0, 0.0, 0.0, 0.0, n, n, 201.0],
            )
            .ticks(2),
    );
    add(
        "reposition-inf",
        start
            .clone()
            .flying()
            .long(
                MavCmd::MAV_CMD_DO_REPOSITION,
                [inf, inf, inf, inf, inf, inf, inf],
            )
            .seconds(1.0),
    );
    for speed in [0.5, -1.0, -2.0, 0.0, 1e9, n, inf, -inf] {
        add(
            &format!("change-speed-{speed}"),
            start
                .clone()
                .long(
                    MavCmd::MAV_CMD_DO_CHANGE_SPEED,
                    [1.0, speed, -1.0, 0.0, 0.0, 0.0, 0.0],
                )
                .ticks(2),
        );
    }
    for (id, interval) in [
        (33.0, 100_000.0),
        (30.0, -1.0),
        (31.0, 0.0),
        (0.0, 1.0),
        (1e9, 1e9),
        (n, n),
        (24.0, 1.0),
        (245.0, -5.0),
    ] {
        add(
            &format!("interval-{id}-{interval}"),
            start
                .clone()
                .long(
                    MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
                    [id, interval, 0.0, 0.0, 0.0, 0.0, 0.0],
                )
                .long(MavCmd::MAV_CMD_GET_MESSAGE_INTERVAL, p1(id))
                .seconds(0.5),
        );
    }
    for id in [
        0.0, 1.0, 24.0, 30.0, 31.0, 32.0, 33.0, 74.0, 147.0, 148.0, 230.0, 242.0, 245.0, 435.0,
        436.0, 9999.0, n, -1.0,
    ] {
        add(
            &format!("request-message-{id}"),
            start
                .clone()
                .long(
                    MavCmd::MAV_CMD_REQUEST_MESSAGE,
                    [id, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
                )
                .ticks(1),
        );
    }
    add(
        "request-modes-each",
        start
            .clone()
            .long(
                MavCmd::MAV_CMD_REQUEST_MESSAGE,
                [435.0, 3.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            )
            .long(
                MavCmd::MAV_CMD_REQUEST_MESSAGE,
                [435.0, 200.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            )
            .ticks(1),
    );
    add(
        "capabilities",
        start
            .clone()
            .long(MavCmd::MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, p1(1.0))
            .ticks(1),
    );
    for action in [1.0, 0.0, 2.0, 3.0, n] {
        add(
            &format!("storage-{action}"),
            start
                .clone()
                .long(MavCmd::MAV_CMD_PREFLIGHT_STORAGE, p1(action))
                .ticks(1),
        );
    }
    add(
        "storage-armed",
        start
            .clone()
            .arm()
            .long(MavCmd::MAV_CMD_PREFLIGHT_STORAGE, p1(0.0))
            .long(MavCmd::MAV_CMD_PREFLIGHT_STORAGE, p1(2.0))
            .ticks(1),
    );
    add(
        "unsupported-command",
        start
            .clone()
            .long(MavCmd::MAV_CMD_DO_SET_SERVO, [1.0; 7])
            .long(MavCmd::MAV_CMD_DO_FLIGHTTERMINATION, p1(1.0))
            .ticks(1),
    );
    add("retry-confirmation", {
        let c = MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            confirmation: 1,
            ..match long(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, p1(1.0)) {
                MavMessage::COMMAND_LONG(c) => c,
                _ => unreachable!(),
            }
        });
        start
            .clone()
            .msg(&c)
            .ticks(2)
            .msg(&c)
            .ticks(1)
            .seconds(4.0)
            .msg(&c)
    });
    add(
        "wrong-target",
        start
            .clone()
            .msg(&MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
                target_system: 7,
                ..match long(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, p1(1.0)) {
                    MavMessage::COMMAND_LONG(c) => c,
                    _ => unreachable!(),
                }
            }))
            .ticks(1),
    );
    // A command number the dialect does not know: the raw path (UNSUPPORTED).
    let mut raw_long = vec![0u8; 33];
    raw_long[0..4].copy_from_slice(&1.0f32.to_le_bytes());
    raw_long[28..30].copy_from_slice(&50_000u16.to_le_bytes());
    raw_long[30] = 1;
    raw_long[31] = 1;
    let mut raw_int = vec![0u8; 35];
    raw_int[28..30].copy_from_slice(&65_000u16.to_le_bytes());
    raw_int[30] = 1;
    add(
        "raw-unknown-commands",
        start
            .clone()
            .raw_msg(76, &raw_long)
            .raw_msg(75, &raw_int)
            .raw_msg(76, &raw_long[..10])
            .raw_msg(39, &[1, 2, 3])
            .raw_msg(73, &[0xff; 40])
            .ticks(1),
    );

    // ------------------------------------------------------------ params
    let param_set = |name: &str, value: f32, ty: MavParamType| {
        MavMessage::PARAM_SET(PARAM_SET_DATA {
            param_value: value,
            target_system: 1,
            target_component: 1,
            param_id: param_id(name),
            param_type: ty,
        })
    };
    let mut all_params = start.clone();
    for def in autopilot::params::definitions() {
        let int = matches!(def.ty, autopilot::params::ParamType::Int32);
        let ty = if int {
            MavParamType::MAV_PARAM_TYPE_INT32
        } else {
            MavParamType::MAV_PARAM_TYPE_REAL32
        };
        let mid = if int {
            def.min.round()
        } else {
            0.5 * (def.min + def.max)
        };
        let mid_f = if int {
            // PX4's bytewise encoding of an INT32 in the float field.
            f32::from_bits(mid as i32 as u32)
        } else {
            mid as f32
        };
        all_params = all_params.msg(&param_set(def.name, mid_f, ty)).ticks(1);
        add(
            &format!("param-{}", def.name.to_ascii_lowercase()),
            start
                .clone()
                .msg(&param_set(def.name, def.max as f32, ty))
                .msg(&param_set(def.name, (def.max * 2.0 + 1.0) as f32, ty))
                .msg(&param_set(def.name, (def.min - 1.0) as f32, ty))
                .msg(&param_set(def.name, n, ty))
                .msg(&param_set(
                    def.name,
                    def.min as f32,
                    MavParamType::MAV_PARAM_TYPE_REAL32,
                ))
                .ticks(2),
        );
    }
    add("param-set-all-mid", all_params);
    add(
        "param-unknown",
        start
            .clone()
            .msg(&param_set(
                "NO_SUCH_PARAM",
                1.0,
                MavParamType::MAV_PARAM_TYPE_REAL32,
            ))
            .msg(&param_set("", 1.0, MavParamType::MAV_PARAM_TYPE_REAL32))
            .ticks(1),
    );
    add(
        "param-ctrl-type-armed",
        start
            .clone()
            .arm()
            .msg(&param_set(
                "CTRL_TYPE",
                f32::from_bits(1),
                MavParamType::MAV_PARAM_TYPE_INT32,
            ))
            .ticks(2),
    );
    add(
        "param-gain-in-flight",
        start
            .clone()
            .flying()
            .msg(&param_set(
                "LARS_Z_K1",
                5.0,
                MavParamType::MAV_PARAM_TYPE_REAL32,
            ))
            .msg(&param_set(
                "CTRL_TYPE",
                1.0,
                MavParamType::MAV_PARAM_TYPE_INT32,
            ))
            .seconds(1.0),
    );
    add(
        "param-rgtc-flight",
        start
            .clone()
            .msg(&param_set(
                "CTRL_TYPE",
                1.0,
                MavParamType::MAV_PARAM_TYPE_INT32,
            ))
            .flying()
            .seconds(1.0),
    );
    let read = |name: &str, index: i16| {
        MavMessage::PARAM_REQUEST_READ(PARAM_REQUEST_READ_DATA {
            param_index: index,
            target_system: 1,
            target_component: 1,
            param_id: param_id(name),
        })
    };
    add(
        "param-read",
        start
            .clone()
            .msg(&read("LARS_X_K1", -1))
            .msg(&read("", 3))
            .msg(&read("", 999))
            .msg(&read("NOPE", -1))
            .msg(&read("", -5))
            .ticks(1),
    );
    add(
        "param-list",
        start
            .clone()
            .msg(&MavMessage::PARAM_REQUEST_LIST(PARAM_REQUEST_LIST_DATA {
                target_system: 1,
                target_component: 1,
            }))
            .ticks(10)
            .msg(&MavMessage::PARAM_REQUEST_LIST(PARAM_REQUEST_LIST_DATA {
                target_system: 0,
                target_component: 0,
            }))
            .ticks(1)
            .msg(&param_set(
                "MPC_XY_CRUISE",
                1.0,
                MavParamType::MAV_PARAM_TYPE_REAL32,
            ))
            .ticks(10),
    );

    // ------------------------------------------------------------ missions
    for (name, text) in mission::shipped_missions() {
        let file = mission::MissionFile::from_toml_str(text).unwrap();
        let items = mission::items::from_plan(&file);
        let w = wire(&items);
        add(
            &format!("mission-{name}"),
            start
                .clone()
                .upload(&w)
                .ticks(2)
                .arm()
                .mode(4, 4)
                .seconds(30.0)
                .long(MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH, [0.0; 7])
                .seconds(2.0),
        );
        // The same in a global frame.
        let global: Vec<MISSION_ITEM_INT_DATA> = items
            .iter()
            .map(|it| {
                let frame = if it.pos_m.is_some() {
                    MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
                } else {
                    MavFrame::MAV_FRAME_MISSION
                };
                wire_from_item(it, frame, &frames()).unwrap()
            })
            .collect();
        add(
            &format!("mission-{name}-global"),
            start.clone().upload(&global).ticks(2),
        );
    }
    let every = wire(&every_item_mission());
    add(
        "mission-every-item",
        start
            .clone()
            .upload(&every)
            .ticks(2)
            .arm()
            .long(MavCmd::MAV_CMD_MISSION_START, [0.0; 7])
            .seconds(40.0),
    );
    add(
        "mission-every-item-set-current",
        start
            .clone()
            .upload(&every)
            .arm()
            .long(MavCmd::MAV_CMD_MISSION_START, p1(7.0))
            .seconds(2.0)
            .msg(&MavMessage::MISSION_SET_CURRENT(MISSION_SET_CURRENT_DATA {
                seq: 10,
                target_system: 1,
                target_component: 1,
            }))
            .seconds(2.0)
            .msg(&MavMessage::MISSION_SET_CURRENT(MISSION_SET_CURRENT_DATA {
                seq: 500,
                target_system: 1,
                target_component: 1,
            }))
            .ticks(2)
            .mode(4, 3)
            .upload(&every)
            .mode(4, 4)
            .seconds(1.0),
    );
    for (name, m) in short_missions() {
        add(
            &format!("mission-{name}"),
            start
                .clone()
                .upload(&wire(&m))
                .arm()
                .mode(4, 4)
                .seconds(15.0),
        );
    }
    for (name, m) in bad_missions() {
        add(
            &format!("mission-bad-{name}"),
            start
                .clone()
                .upload(&wire(&short_missions()[0].1))
                .upload(&wire(&m))
                .ticks(2),
        );
    }
    // Protocol: download, clear, out-of-order and truncated uploads, other types.
    let short = wire(&short_missions()[0].1);
    let req = |seq: u16| {
        MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
            seq,
            target_system: 1,
            target_component: 1,
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
        })
    };
    let req_legacy = |seq: u16| {
        MavMessage::MISSION_REQUEST(MISSION_REQUEST_DATA {
            seq,
            target_system: 1,
            target_component: 1,
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
        })
    };
    let ack = |t: MavMissionType| {
        MavMessage::MISSION_ACK(MISSION_ACK_DATA {
            target_system: 1,
            target_component: 1,
            mavtype: MavMissionResult::MAV_MISSION_ACCEPTED,
            mission_type: t,
            opaque_id: 0,
        })
    };
    let list = |t: MavMissionType| {
        MavMessage::MISSION_REQUEST_LIST(MISSION_REQUEST_LIST_DATA {
            target_system: 1,
            target_component: 1,
            mission_type: t,
        })
    };
    let count = |c: u16, t: MavMissionType| {
        MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
            count: c,
            target_system: 1,
            target_component: 1,
            mission_type: t,
            opaque_id: 0,
        })
    };
    let clear = |t: MavMissionType| {
        MavMessage::MISSION_CLEAR_ALL(MISSION_CLEAR_ALL_DATA {
            target_system: 1,
            target_component: 1,
            mission_type: t,
        })
    };
    use MavMissionType::*;
    add(
        "mission-download",
        start
            .clone()
            .upload(&short)
            .msg(&list(MAV_MISSION_TYPE_MISSION))
            .msg(&req(0))
            .msg(&req(1))
            .msg(&req_legacy(2))
            .msg(&req(3))
            .msg(&ack(MAV_MISSION_TYPE_MISSION))
            .ticks(1),
    );
    add(
        "mission-download-empty",
        start
            .clone()
            .msg(&list(MAV_MISSION_TYPE_MISSION))
            .msg(&req(0))
            .msg(&list(MAV_MISSION_TYPE_FENCE))
            .msg(&list(MAV_MISSION_TYPE_RALLY))
            .msg(&list(MAV_MISSION_TYPE_ALL))
            .ticks(1),
    );
    add(
        "mission-clear",
        start
            .clone()
            .upload(&short)
            .msg(&clear(MAV_MISSION_TYPE_MISSION))
            .msg(&clear(MAV_MISSION_TYPE_ALL))
            .msg(&clear(MAV_MISSION_TYPE_FENCE))
            .arm()
            .mode(4, 4)
            .ticks(2),
    );
    add(
        "mission-clear-while-flying",
        start
            .clone()
            .upload(&short)
            .arm()
            .mode(4, 4)
            .seconds(2.0)
            .msg(&clear(MAV_MISSION_TYPE_MISSION))
            .upload(&short)
            .seconds(1.0),
    );
    add(
        "mission-other-types",
        start
            .clone()
            .msg(&count(0, MAV_MISSION_TYPE_FENCE))
            .msg(&count(3, MAV_MISSION_TYPE_RALLY))
            .msg(&count(1, MAV_MISSION_TYPE_ALL))
            .ticks(1),
    );
    add(
        "mission-count-too-many",
        start
            .clone()
            .msg(&count(257, MAV_MISSION_TYPE_MISSION))
            .msg(&count(u16::MAX, MAV_MISSION_TYPE_MISSION))
            .msg(&count(0, MAV_MISSION_TYPE_MISSION))
            .ticks(1),
    );
    let mut shuffled = start
        .clone()
        .msg(&count(short.len() as u16, MAV_MISSION_TYPE_MISSION));
    for i in [1usize, 0, 0, 2, 2, 1] {
        let mut it = short[i].clone();
        it.target_system = 1;
        shuffled = shuffled.msg(&MavMessage::MISSION_ITEM_INT(it));
    }
    add("mission-out-of-order", shuffled.ticks(2));
    add(
        "mission-truncated",
        start
            .clone()
            .msg(&count(5, MAV_MISSION_TYPE_MISSION))
            .upload(&short[..0])
            .msg(&MavMessage::MISSION_ITEM_INT(MISSION_ITEM_INT_DATA {
                target_system: 1,
                ..short[0].clone()
            }))
            .ticks(5)
            .msg(&ack(MAV_MISSION_TYPE_MISSION))
            .ticks(1),
    );
    add(
        "mission-item-without-count",
        start
            .clone()
            .msg(&MavMessage::MISSION_ITEM_INT(MISSION_ITEM_INT_DATA {
                target_system: 1,
                ..short[1].clone()
            }))
            .ticks(1),
    );
    let legacy: Vec<MavMessage> = short
        .iter()
        .map(|w| {
            MavMessage::MISSION_ITEM(MISSION_ITEM_DATA {
                param1: w.param1,
                param2: w.param2,
                param3: w.param3,
                param4: w.param4,
                x: w.x as f32 / 1e4,
                y: w.y as f32 / 1e4,
                z: w.z,
                seq: w.seq,
                command: w.command,
                target_system: 1,
                target_component: 1,
                frame: w.frame,
                current: 0,
                autocontinue: 1,
                mission_type: MAV_MISSION_TYPE_MISSION,
            })
        })
        .collect();
    let mut legacy_upload = start
        .clone()
        .msg(&count(short.len() as u16, MAV_MISSION_TYPE_MISSION));
    for m in &legacy {
        legacy_upload = legacy_upload.msg(m);
    }
    add("mission-legacy-items", legacy_upload.ticks(2));
    let bad_frame: Vec<MISSION_ITEM_INT_DATA> = short
        .iter()
        .map(|w| MISSION_ITEM_INT_DATA {
            frame: MavFrame::MAV_FRAME_BODY_FRD,
            ..w.clone()
        })
        .collect();
    add(
        "mission-bad-frame",
        start.clone().upload(&bad_frame).ticks(1),
    );
    let inf_z: Vec<MISSION_ITEM_INT_DATA> = short
        .iter()
        .map(|w| MISSION_ITEM_INT_DATA {
            z: f32::INFINITY,
            x: i32::MAX,
            ..w.clone()
        })
        .collect();
    add("mission-inf-z", start.clone().upload(&inf_z).ticks(1));
    add("mission-second-uploader", {
        let mut s = start
            .clone()
            .msg(&count(short.len() as u16, MAV_MISSION_TYPE_MISSION));
        // The same message from another system id arrives as a datagram.
        let other = MavHeader {
            system_id: 200,
            component_id: 1,
            sequence: 0,
        };
        s = s.datagram(&frame_v2(other, &count(2, MAV_MISSION_TYPE_MISSION)));
        s.upload(&short).ticks(1)
    });

    // ------------------------------------------------------------ off-board
    let local = MavFrame::MAV_FRAME_LOCAL_NED;
    let body = MavFrame::MAV_FRAME_BODY_NED;
    let hover = [0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
    let stream = |mut s: Session, mask: u16, frame: MavFrame, v: [f32; 11], secs: f64| {
        for _ in 0..(secs * 10.0) as usize {
            s = s.setpoint(mask, frame, v).ticks(50);
        }
        s
    };
    add(
        "offboard-position",
        stream(
            stream(start.clone().heartbeat(), 3576, local, hover, 1.0)
                .arm()
                .mode(6, 0),
            3576,
            local,
            [0.5, 0.2, -1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.3, 0.0],
            3.0,
        )
        .seconds(1.0)
        .seconds(6.0),
    );
    add(
        "offboard-velocity",
        stream(
            stream(
                start.clone().flying(),
                3527,
                local,
                [0.0, 0.0, 0.0, 0.3, -0.2, 0.1, 0.0, 0.0, 0.0, 0.0, 0.2],
                1.0,
            )
            .mode(6, 0),
            3527 & !(1 << 11),
            local,
            [0.0, 0.0, 0.0, 0.3, -0.2, 0.1, 0.0, 0.0, 0.0, 0.0, 0.2],
            2.0,
        ),
    );
    add(
        "offboard-acceleration",
        stream(
            stream(start.clone().flying(), 3135, local, [0.0; 11], 1.0).mode(6, 0),
            3135,
            local,
            [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.2, 0.1, -0.1, 0.0, 0.0],
            2.0,
        ),
    );
    add(
        "offboard-body",
        stream(
            stream(
                start.clone().flying(),
                0,
                body,
                [0.1, 0.0, 0.0, 0.1, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
                1.0,
            )
            .mode(6, 0),
            0,
            body,
            [0.1, 0.1, 0.0, 0.1, 0.0, 0.0, 0.0, 0.0, 0.0, 0.5, 0.1],
            2.0,
        ),
    );
    add(
        "offboard-all-masked",
        stream(start.clone(), 0xfff, local, hover, 0.5),
    );
    add(
        "offboard-other-frame",
        stream(start.clone(), 0, MavFrame::MAV_FRAME_GLOBAL_INT, hover, 0.5),
    );
    add(
        "offboard-nan-inf",
        stream(
            start.clone().flying(),
            0,
            local,
            [n, inf, -inf, n, 1e30, -1e30, inf, n, 3e38, n, inf],
            1.0,
        )
        .mode(6, 0)
        .seconds(1.0),
    );
    add(
        "offboard-huge",
        stream(
            stream(
                start.clone().flying(),
                0,
                local,
                [
                    1e30, -1e30, 1e30, 1e30, 1e30, 1e30, 1e30, 1e30, 1e30, 1e30, 1e30,
                ],
                1.0,
            )
            .mode(6, 0),
            0,
            local,
            [3e38; 11],
            1.0,
        ),
    );
    add(
        "offboard-loss",
        stream(start.clone().flying(), 3576, local, hover, 1.0)
            .mode(6, 0)
            .seconds(7.0),
    );
    add(
        "offboard-no-stream",
        start.clone().flying().mode(6, 0).arm().ticks(2),
    );

    // ------------------------------------------------------------ others
    add(
        "set-mode-legacy",
        start
            .clone()
            .flying()
            .msg(&MavMessage::SET_MODE(SET_MODE_DATA {
                custom_mode: 4 << 16 | 3 << 24,
                target_system: 1,
                base_mode: MavModeFlag::from_bits_truncate(1),
            }))
            .ticks(5)
            .msg(&MavMessage::SET_MODE(SET_MODE_DATA {
                custom_mode: 4 << 16 | 6 << 24,
                target_system: 1,
                base_mode: MavModeFlag::from_bits_truncate(0x81),
            }))
            .seconds(2.0)
            .msg(&MavMessage::SET_MODE(SET_MODE_DATA {
                custom_mode: u32::MAX,
                target_system: 1,
                base_mode: MavModeFlag::from_bits_truncate(0),
            }))
            .msg(&MavMessage::SET_MODE(SET_MODE_DATA {
                custom_mode: 3 << 16,
                target_system: 9,
                base_mode: MavModeFlag::from_bits_truncate(1),
            }))
            .ticks(1),
    );
    add(
        "ping",
        start
            .clone()
            .msg(&MavMessage::PING(PING_DATA {
                time_usec: 123_456,
                seq: 7,
                target_system: 0,
                target_component: 0,
            }))
            .msg(&MavMessage::PING(PING_DATA {
                time_usec: u64::MAX,
                seq: u32::MAX,
                target_system: 1,
                target_component: 1,
            }))
            .ticks(1),
    );
    add(
        "timesync",
        start
            .clone()
            .ticks(100)
            .msg(&MavMessage::TIMESYNC(TIMESYNC_DATA {
                tc1: 0,
                ts1: 1_000_000,
                target_system: 0,
                target_component: 0,
            }))
            .msg(&MavMessage::TIMESYNC(TIMESYNC_DATA {
                tc1: 5,
                ts1: i64::MIN,
                target_system: 0,
                target_component: 0,
            }))
            .msg(&MavMessage::TIMESYNC(TIMESYNC_DATA {
                tc1: 0,
                ts1: i64::MAX,
                target_system: 1,
                target_component: 1,
            }))
            .ticks(1),
    );
    add(
        "setup-signing",
        start
            .clone()
            .msg(&MavMessage::SETUP_SIGNING(SETUP_SIGNING_DATA {
                initial_timestamp: 1,
                target_system: 1,
                target_component: 1,
                secret_key: [7; 32],
            }))
            .msg(&MavMessage::SETUP_SIGNING(SETUP_SIGNING_DATA {
                initial_timestamp: 0,
                target_system: 1,
                target_component: 1,
                secret_key: [0; 32],
            }))
            .ticks(1),
    );
    add(
        "heartbeats-gcs-loss",
        start
            .clone()
            .flying()
            .heartbeat()
            .seconds(1.0)
            .heartbeat()
            .seconds(7.0),
    );
    add(
        "heartbeat-not-gcs",
        start
            .clone()
            .msg(&MavMessage::HEARTBEAT(HEARTBEAT_DATA {
                mavtype: MavType::MAV_TYPE_QUADROTOR,
                ..Default::default()
            }))
            .ticks(1),
    );
    add(
        "battery-low-in-flight",
        start
            .clone()
            .flying()
            .health(true, 30)
            .seconds(1.0)
            .health(true, 5)
            .seconds(6.0),
    );
    add(
        "estimate-lost-in-flight",
        start
            .clone()
            .flying()
            .health(false, 255)
            .seconds(3.0)
            .health(true, 255)
            .seconds(1.0),
    );
    add("long-idle-telemetry", start.clone().seconds(4.0));

    // ------------------------------------------------------------ datagrams
    let frame_seq: Vec<MavMessage> = vec![
        MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            mavtype: MavType::MAV_TYPE_GCS,
            ..Default::default()
        }),
        long(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, p1(1.0)),
        long(MavCmd::MAV_CMD_NAV_TAKEOFF, nan7()),
    ];
    let mut v2 = Vec::new();
    let mut v1 = Vec::new();
    for m in &frame_seq {
        v2.extend(frame_v2(GCS, m));
        v1.extend(frame_v1(GCS, m));
    }
    add(
        "datagram-v2-arm-takeoff",
        start.clone().datagram(&v2).seconds(3.0),
    );
    add(
        "datagram-v1-arm-takeoff",
        start.clone().datagram(&v1).seconds(3.0),
    );
    let mut bad_crc = frame_v2(GCS, &frame_seq[1]);
    let last = bad_crc.len() - 1;
    bad_crc[last] ^= 0x55;
    add(
        "datagram-bad-crc",
        start
            .clone()
            .datagram(&bad_crc)
            .datagram(&[0xfd, 9, 0, 0, 0])
            .datagram(&[0xfe; 300])
            .ticks(1),
    );
    add(
        "datagram-signed",
        start
            .clone()
            .datagram(&frame_v2_signed(GCS, &frame_seq[1]))
            .ticks(1),
    );
    add(
        "datagram-junk-between",
        start
            .clone()
            .datagram(&[&[0x00, 0x13, 0x37][..], &v2, &[0xfd], &v1].concat())
            .ticks(1),
    );

    out.into_iter().map(|(n, s)| (n, s.0)).collect()
}

/// Raw datagrams for the `frames` target.
fn frame_seeds() -> Vec<(String, Vec<u8>)> {
    let msgs: Vec<(&str, MavMessage)> = vec![
        (
            "heartbeat",
            MavMessage::HEARTBEAT(HEARTBEAT_DATA {
                mavtype: MavType::MAV_TYPE_GCS,
                ..Default::default()
            }),
        ),
        ("arm", long(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, p1(1.0))),
        (
            "param-list",
            MavMessage::PARAM_REQUEST_LIST(PARAM_REQUEST_LIST_DATA {
                target_system: 1,
                target_component: 1,
            }),
        ),
        (
            "mission-count",
            MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
                count: 2,
                target_system: 1,
                target_component: 1,
                mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
                opaque_id: 0,
            }),
        ),
        (
            "setpoint",
            setpoint(
                3576,
                MavFrame::MAV_FRAME_LOCAL_NED,
                [0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            ),
        ),
        (
            "ping",
            MavMessage::PING(PING_DATA {
                time_usec: 1,
                seq: 2,
                target_system: 0,
                target_component: 0,
            }),
        ),
    ];
    let mut out = Vec::new();
    let mut all = Vec::new();
    for (name, m) in &msgs {
        out.push((format!("v2-{name}"), frame_v2(GCS, m)));
        out.push((format!("v1-{name}"), frame_v1(GCS, m)));
        out.push((format!("v2-signed-{name}"), frame_v2_signed(GCS, m)));
        all.extend(frame_v2(GCS, m));
    }
    out.push(("v2-several".into(), all));
    out
}

fn frame_v2(h: MavHeader, m: &MavMessage) -> Vec<u8> {
    let mut v = Vec::new();
    mavlink::write_versioned_msg(&mut v, MavlinkVersion::V2, h, m).unwrap();
    v
}

fn frame_v1(h: MavHeader, m: &MavMessage) -> Vec<u8> {
    let mut v = Vec::new();
    mavlink::write_versioned_msg(&mut v, MavlinkVersion::V1, h, m).unwrap();
    v
}

/// A v2 frame with the signed flag and a 13-byte signature block (link 0, a
/// fixed timestamp, a dummy signature: the fuzz vehicle runs without a key,
/// so only the framing matters, and the seed stays the same on every run).
fn frame_v2_signed(h: MavHeader, m: &MavMessage) -> Vec<u8> {
    let mut v = frame_v2(h, m);
    v[2] |= 0x01; // incompat_flags: MAVLINK_IFLAG_SIGNED
    let n = v.len();
    let crc = mavlink::calculate_crc(&v[1..n - 2], MavMessage::extra_crc(m.message_id()));
    v[n - 2..].copy_from_slice(&crc.to_le_bytes());
    v.push(0);
    v.extend_from_slice(&[0x10, 0x32, 0x54, 0x76, 0x98, 0x00]);
    v.extend_from_slice(&[0xa5; 6]);
    v
}

fn param_id(name: &str) -> mavlink::types::CharArray<16> {
    let mut b = [0u8; 16];
    let n = name.len().min(16);
    b[..n].copy_from_slice(&name.as_bytes()[..n]);
    b.into()
}

/// File name part: lower case, [a-z0-9-] only.
fn slug(s: &str) -> String {
    s.chars()
        .map(|c| match c {
            'a'..='z' | '0'..='9' | '-' => c,
            'A'..='Z' => c.to_ascii_lowercase(),
            _ => '_',
        })
        .collect()
}

fn write_seeds(dir: &Path, seeds: &[(String, Vec<u8>)]) {
    std::fs::create_dir_all(dir).unwrap();
    for (name, data) in seeds {
        std::fs::write(dir.join(format!("seed-{}", slug(name))), data).unwrap();
    }
}

#[test]
#[ignore = "writes fuzz/corpus/; run by hand (docs/fuzzing.md)"]
fn make_seed_corpus() {
    let root = fuzz_dir().join("corpus");
    let gcs = sessions();
    let frames = frame_seeds();
    // Every seed must itself pass (a seed that panics is a finding, not a seed).
    for (name, data) in &gcs {
        let t = std::time::Instant::now();
        one_input(data);
        eprintln!("{name}: {} bytes, {:.1?}", data.len(), t.elapsed());
    }
    for (_, data) in &frames {
        one_input(&datagram_input(data));
    }
    write_seeds(&root.join("gcs"), &gcs);
    write_seeds(&root.join("frames"), &frames);
    eprintln!("{} gcs seeds, {} frames seeds", gcs.len(), frames.len());
}

// ------------------------------------------------------------------ findings
//
// Regression tests of what the seeds found (docs/fuzzing.md, "Findings").

/// F1 (fixed): the transfer out of a NAV_LOITER_TURNS orbit (speed 0.5 m/s,
/// radius 0.3 m: centripetal 0.83 m/s², above the 0.5 m/s² transfer limit)
/// to a point 0.3 m away with a quarter turn of heading. `Transfer::with_limits`
/// grew T by 10 % while the sampled peaks exceeded the limits, but with a
/// non-zero boundary acceleration a longer T makes the velocity peak larger,
/// so it ran all 40 steps: T = 267 s, 15 m/s, 1 km from the target. Now it
/// takes the T that exceeds the limits least. (The upload's geofence check
/// now samples transfers too: `commander::tests::sequences_are_checked_along_their_transfers`.)
#[test]
fn transfer_out_of_an_orbit_stays_near() {
    use mission::items::ItemContext;
    use mission::{Leg, Trajectory, Transfer, TransferLimits};
    let n = f64::NAN;
    let items: Vec<Item> = [
        item(0, cmd::NAV_TAKEOFF, [0.0, 0.0, 0.0, n], Some([n, n, 1.0])),
        item(
            0,
            cmd::NAV_WAYPOINT,
            [0.5, 0.1, 0.0, 90.0],
            Some([0.5, 0.5, 1.0]),
        ),
        item(
            0,
            cmd::NAV_LOITER_TURNS,
            [0.25, 0.0, 0.3, 0.0],
            Some([0.0, 0.0, 1.0]),
        ),
        item(
            0,
            cmd::QB_TRACK_HOLD,
            [0.5, 0.0, 0.0, 0.0],
            Some([0.0, 0.0, 1.0]),
        ),
    ]
    .into_iter()
    .enumerate()
    .map(|(i, it)| Item {
        seq: i as u16,
        ..it
    })
    .collect();
    let c = mission::items::to_sequence(&items, &ItemContext::default()).unwrap();
    let (
        Leg::Track { track: orbit, .. },
        Leg::Track {
            transfer,
            track: hold,
        },
    ) = (&c.sequence.legs[2], &c.sequence.legs[3])
    else {
        panic!("unexpected legs {:?}", c.sequence.legs);
    };
    let from = orbit.trajectory.sample(orbit.duration_s);
    let to = hold.trajectory.sample(0.0);
    let limits = TransferLimits {
        max_speed_mps: transfer.max_speed_mps,
        max_acc_mps2: transfer.max_acc_mps2,
        max_yaw_rate_radps: transfer.max_yaw_rate_radps,
        min_duration_s: transfer.min_duration_s,
    };
    let tr = Transfer::with_limits(&from, &to, &limits).unwrap();
    let (v, a, _) = tr.sampled_peaks(2000);
    let far = (0..=2000)
        .map(|i| (tr.sample(tr.duration_s() * f64::from(i) / 2000.0).pos_m - to.pos_m).norm())
        .fold(0.0, f64::max);
    // No T meets the limits from this state exactly (the orbit already
    // exceeds the acceleration limit); the one chosen is within 10 % of them,
    // and the path stays within the braking distance: at 0.5 m/s and
    // 0.5 m/s², 0.25 m beyond the 0.3 m start distance, plus the turn.
    let v_lim = limits.max_speed_mps.max(from.vel_mps.norm());
    let a_lim = limits.max_acc_mps2.max(from.acc_mps2.norm());
    assert!(
        v <= 1.1 * v_lim && a <= 1.1 * a_lim && far < 1.0,
        "T = {:.1} s, peak speed {v:.2} m/s (limit {v_lim:.2}), peak acceleration {a:.2} m/s² \
         (limit {a_lim:.2}), {far:.2} m from the target",
        tr.duration_s()
    );
}
