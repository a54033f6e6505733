//! The ground-station suites in both flavours (`--flavour px4|ardupilot`,
//! docs/mavlink.md "Flavours"): what a ground station of each dialect sends
//! for the same intent, and what it must see back. A test written as
//! `fn name(f: Flavour)` and listed in [`both_flavours!`] runs twice, as
//! `name::px4` and `name::ardupilot`.
//!
//! What differs (and only that is here): mode numbers (PX4 main/sub custom
//! modes; ArduCopter's numbers), the take-off (PX4: param 7 NaN =
//! MIS_TAKEOFF_ALT from any mode; ArduCopter: GUIDED, param 7 = metres above
//! home), starting a mission (PX4: AUTO.MISSION then arm; ArduCopter:
//! GUIDED, arm, AUTO), mission numbering (ArduPilot's seq 0 is home: sent
//! by the vehicle on download, a placeholder on upload, so item k of a PX4
//! list is row k + 1) and INT32 parameter values (PX4 bytewise, ArduPilot
//! C-cast).

#![allow(dead_code, unused_imports, unused_macros, deprecated)]

use super::{Gcs, Upload, VehicleOpts};
use mavlink::dialects::common::*;
use std::path::PathBuf;
use std::time::Duration;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Flavour {
    Px4,
    Ardupilot,
}

/// A behaviour as each dialect shows it in HEARTBEAT.custom_mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// On the floor at start and after a landing: PX4 POSCTL, ArduCopter
    /// LOITER (the mode that stands for "holding", flavour.rs).
    Idle,
    /// The hover after [`Flavour::takeoff`] or a reposition: PX4
    /// AUTO.LOITER, ArduCopter GUIDED (the take-off is flown in GUIDED).
    Hover,
    /// Position hold selected by a ground station: PX4 AUTO.LOITER,
    /// ArduCopter LOITER.
    Hold,
    /// PX4 AUTO.MISSION, ArduCopter AUTO.
    Mission,
    /// PX4 AUTO.RTL, ArduCopter RTL.
    Rtl,
    /// PX4 AUTO.LAND, ArduCopter LAND.
    Land,
}

/// ArduCopter's mode numbers (ArduCopter/mode.h).
pub mod copter {
    pub const STABILIZE: u32 = 0;
    pub const ALT_HOLD: u32 = 2;
    pub const AUTO: u32 = 3;
    pub const GUIDED: u32 = 4;
    pub const LOITER: u32 = 5;
    pub const RTL: u32 = 6;
    pub const LAND: u32 = 9;
    pub const POSHOLD: u32 = 16;
    pub const BRAKE: u32 = 17;
}

impl Flavour {
    pub fn name(self) -> &'static str {
        match self {
            Flavour::Px4 => "px4",
            Flavour::Ardupilot => "ardupilot",
        }
    }

    /// The vehicle options at `speed` in this flavour.
    pub fn opts(self, speed: &'static str) -> VehicleOpts {
        VehicleOpts {
            speed,
            extra: vec!["--flavour".into(), self.name().into()],
            ..Default::default()
        }
    }

    /// `Gcs::start` in this flavour (the scratch folder named after both).
    pub fn start(self, name: &str, speed: &'static str) -> Gcs {
        Gcs::start(&format!("{name}-{}", self.name()), self.opts(speed))
    }

    /// `Gcs::start_in` in this flavour.
    pub fn start_in(self, logs: PathBuf, speed: &'static str) -> Gcs {
        Gcs::start_in(logs, self.opts(speed))
    }

    /// A healthy vehicle (arming possible).
    pub fn vehicle(self, name: &str, speed: &'static str) -> Gcs {
        let mut g = self.start(name, speed);
        assert!(
            g.wait_healthy(Duration::from_secs(10)),
            "{name} ({}): position estimate never healthy",
            self.name()
        );
        g
    }

    /// HEARTBEAT.custom_mode of `m`.
    pub fn mode(self, m: Mode) -> u32 {
        use super::px4_mode as p;
        match (self, m) {
            (Flavour::Px4, Mode::Idle) => p::POSCTL,
            (Flavour::Px4, Mode::Hover | Mode::Hold) => p::LOITER,
            (Flavour::Px4, Mode::Mission) => p::MISSION,
            (Flavour::Px4, Mode::Rtl) => p::RTL,
            (Flavour::Px4, Mode::Land) => p::LAND,
            (Flavour::Ardupilot, Mode::Idle | Mode::Hold) => copter::LOITER,
            (Flavour::Ardupilot, Mode::Hover) => copter::GUIDED,
            (Flavour::Ardupilot, Mode::Mission) => copter::AUTO,
            (Flavour::Ardupilot, Mode::Rtl) => copter::RTL,
            (Flavour::Ardupilot, Mode::Land) => copter::LAND,
        }
    }

    /// DO_SET_MODE params 1-3 for custom mode `custom` (PX4: main, sub from
    /// the custom mode's bytes 2 and 3; ArduCopter: the number).
    pub fn mode_params(self, custom: u32) -> [f32; 7] {
        match self {
            Flavour::Px4 => [
                1.0,
                ((custom >> 16) & 0xff) as f32,
                ((custom >> 24) & 0xff) as f32,
                0.0,
                0.0,
                0.0,
                0.0,
            ],
            Flavour::Ardupilot => [1.0, custom as f32, 0.0, 0.0, 0.0, 0.0, 0.0],
        }
    }

    /// DO_SET_MODE to custom mode `custom` and its ACK.
    pub fn set_custom(self, g: &mut Gcs, custom: u32) -> Option<MavResult> {
        g.command(MavCmd::MAV_CMD_DO_SET_MODE, self.mode_params(custom))
    }

    /// DO_SET_MODE to `m` (Hover: ArduCopter GUIDED, PX4 AUTO.LOITER).
    pub fn set_mode(self, g: &mut Gcs, m: Mode) -> Option<MavResult> {
        self.set_custom(g, self.mode(m))
    }

    /// The take-off as this dialect's ground station sends it, to `height_m`
    /// above home (None: the vehicle's default, MIS_TAKEOFF_ALT, which only
    /// PX4's NaN param 7 asks for; ArduCopter's always names it, 1 m here).
    /// ArduCopter: GUIDED first (a mode with a user take-off), asserted.
    pub fn takeoff(self, g: &mut Gcs, height_m: Option<f32>) -> Option<MavResult> {
        match self {
            Flavour::Px4 => match height_m {
                None => g.takeoff_default(),
                Some(h) => {
                    let home = g.home_position().expect("HOME_POSITION");
                    let p7 = home.altitude as f32 / 1000.0 + h;
                    let n = f32::NAN;
                    g.command(MavCmd::MAV_CMD_NAV_TAKEOFF, [n, n, n, n, n, n, p7])
                }
            },
            Flavour::Ardupilot => {
                self.guided(g);
                let h = height_m.unwrap_or(1.0);
                g.command(
                    MavCmd::MAV_CMD_NAV_TAKEOFF,
                    [0.0, 0.0, 0.0, f32::NAN, 0.0, 0.0, h],
                )
            }
        }
    }

    /// ArduCopter: GUIDED (asserted accepted); PX4: nothing.
    pub fn guided(self, g: &mut Gcs) {
        if self == Flavour::Ardupilot {
            let r = self.set_custom(g, copter::GUIDED);
            assert_eq!(
                r,
                Some(MavResult::MAV_RESULT_ACCEPTED),
                "GUIDED; texts {:?}",
                g.full_texts()
            );
        }
    }

    /// Arms and takes off to 1 m, waiting for the hover ([`Mode::Hover`],
    /// armed) settled within 5 cm for a second.
    pub fn take_off(self, g: &mut Gcs) {
        self.guided(g);
        assert_eq!(
            g.arm(),
            Some(MavResult::MAV_RESULT_ACCEPTED),
            "arm; {:?}",
            g.full_texts()
        );
        assert_eq!(
            self.takeoff(g, None),
            Some(MavResult::MAV_RESULT_ACCEPTED),
            "take-off; texts {:?}",
            g.full_texts()
        );
        assert!(
            g.wait_mode(self.mode(Mode::Hover), Some(true), Duration::from_secs(30)),
            "take-off never completed into the hover mode; texts {:?}",
            g.full_texts()
        );
        assert!(
            g.wait_settled_z(-1.0, 0.05, 1000, Duration::from_secs(20))
                .is_some(),
            "no settled hover at z = -1 m"
        );
    }

    /// Starts the uploaded mission from the floor as this dialect's ground
    /// station does (PX4: AUTO.MISSION, arm; ArduCopter: GUIDED, arm, AUTO),
    /// asserting each step accepted.
    pub fn start_mission(self, g: &mut Gcs) {
        let ok = Some(MavResult::MAV_RESULT_ACCEPTED);
        match self {
            Flavour::Px4 => {
                assert_eq!(
                    self.set_mode(g, Mode::Mission),
                    ok,
                    "AUTO.MISSION; {:?}",
                    g.full_texts()
                );
                assert_eq!(
                    g.arm(),
                    ok,
                    "arm in AUTO.MISSION starts it; {:?}",
                    g.full_texts()
                );
            }
            Flavour::Ardupilot => {
                self.guided(g);
                assert_eq!(g.arm(), ok, "arm in GUIDED; {:?}", g.full_texts());
                assert_eq!(
                    self.set_mode(g, Mode::Mission),
                    ok,
                    "AUTO; {:?}",
                    g.full_texts()
                );
            }
        }
    }

    /// The wire row of mission item `k` (ArduPilot: row 0 is home).
    pub fn row(self, k: u16) -> u16 {
        k + self.first_row()
    }

    /// The row of the first mission item: 0 (PX4) or 1 (ArduPilot).
    pub fn first_row(self) -> u16 {
        match self {
            Flavour::Px4 => 0,
            Flavour::Ardupilot => 1,
        }
    }

    /// The MISSION_REQUEST(_INT) seqs of an upload whose items were asked
    /// for as `items` (ArduPilot: the home row 0 first, the items one on).
    pub fn rows(self, items: &[u16]) -> Vec<u16> {
        match self {
            Flavour::Px4 => items.to_vec(),
            Flavour::Ardupilot => std::iter::once(0)
                .chain(items.iter().map(|&s| s + 1))
                .collect(),
        }
    }

    /// Uploads `items` (numbered from 0) as this dialect's ground station
    /// does: ArduPilot's with a home row first (a placeholder: the vehicle
    /// keeps its own home) and the items renumbered from 1.
    pub fn upload(self, g: &mut Gcs, items: &[MISSION_ITEM_INT_DATA]) -> Upload {
        let n = items.len() as u16;
        self.upload_with(g, n, |seq| items.get(usize::from(seq)).cloned())
    }

    /// [`Gcs::upload_mission_with`] for `count` items, `answer(k)` giving
    /// item k (numbered from 0); ArduPilot: MISSION_COUNT `count + 1`, row
    /// 0 answered with a home placeholder, row k + 1 with item k.
    pub fn upload_with(
        self,
        g: &mut Gcs,
        count: u16,
        mut answer: impl FnMut(u16) -> Option<MISSION_ITEM_INT_DATA>,
    ) -> Upload {
        match self {
            Flavour::Px4 => g.upload_mission_with(count, answer),
            Flavour::Ardupilot => g.upload_mission_with(count.saturating_add(1), |seq| {
                if seq == 0 {
                    return Some(home_placeholder());
                }
                answer(seq - 1).map(|mut it| {
                    it.seq = it.seq.wrapping_add(1);
                    it
                })
            }),
        }
    }

    /// Downloads the mission as items numbered from 0. ArduPilot: row 0 must
    /// be the vehicle's home (NAV_WAYPOINT, GLOBAL_INT, at the default origin
    /// 32.9858 N 96.75 W within 1e-5°, 11 cm of latitude: home is where the
    /// vehicle armed), checked and dropped; the rows after it renumbered from 0.
    pub fn download(self, g: &mut Gcs) -> Result<Vec<MISSION_ITEM_INT_DATA>, String> {
        let rows = g.download_mission()?;
        match self {
            Flavour::Px4 => Ok(rows),
            Flavour::Ardupilot => {
                let Some(home) = rows.first() else {
                    return Err("no home row".into());
                };
                let ok = home.seq == 0
                    && home.command == MavCmd::MAV_CMD_NAV_WAYPOINT
                    && home.frame == MavFrame::MAV_FRAME_GLOBAL_INT
                    && (f64::from(home.x) * 1e-7 - 32.9858).abs() < 1e-5
                    && (f64::from(home.y) * 1e-7 + 96.75).abs() < 1e-5;
                if !ok {
                    return Err(format!("row 0 is not the vehicle's home: {home:?}"));
                }
                Ok(rows[1..]
                    .iter()
                    .map(|r| MISSION_ITEM_INT_DATA {
                        seq: r.seq - 1,
                        ..r.clone()
                    })
                    .collect())
            }
        }
    }

    /// An INT32 parameter's value as this dialect puts it in the float
    /// (PX4 bytewise, ArduPilot C-cast).
    pub fn int_param(self, v: i32) -> f32 {
        match self {
            Flavour::Px4 => f32::from_bits(v as u32),
            Flavour::Ardupilot => v as f32,
        }
    }

    /// The value a PARAM_VALUE carries: REAL32 as is, INT32 decoded as this
    /// dialect encodes it.
    pub fn value_of(self, v: &PARAM_VALUE_DATA) -> f64 {
        match (v.param_type, self) {
            (MavParamType::MAV_PARAM_TYPE_INT32, Flavour::Px4) => {
                f64::from(v.param_value.to_bits() as i32)
            }
            _ => f64::from(v.param_value),
        }
    }
}

/// Row 0 of an ArduPilot upload: home as a ground station sends it (the
/// vehicle ignores it; a far-away point makes that visible).
pub fn home_placeholder() -> MISSION_ITEM_INT_DATA {
    MISSION_ITEM_INT_DATA {
        seq: 0,
        frame: MavFrame::MAV_FRAME_GLOBAL_INT,
        command: MavCmd::MAV_CMD_NAV_WAYPOINT,
        autocontinue: 1,
        x: 1,
        y: 1,
        z: 99.0,
        mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
        ..Default::default()
    }
}

/// `both_flavours!(a, b)` makes tests `a::px4`, `a::ardupilot`, `b::px4`,
/// ... of the functions `fn a(f: Flavour)` in scope.
macro_rules! both_flavours {
    ($($name:ident),* $(,)?) => {$(
        mod $name {
            #[test]
            fn px4() {
                super::$name(crate::common::flavour::Flavour::Px4)
            }
            #[test]
            fn ardupilot() {
                super::$name(crate::common::flavour::Flavour::Ardupilot)
            }
        }
    )*};
}
pub(crate) use both_flavours;
