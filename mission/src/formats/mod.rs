//! Mission files that ground stations load and save: QGC WPL 110 text
//! (MAVProxy `wp load` / `wp save`, Mission Planner) and QGroundControl's
//! `.plan` JSON. Both hold the MAVLink mission items as a ground station
//! edits them: frame, command, param 1-4 and x, y, z, with latitude and
//! longitude in degrees (not × 1e7) for the global frames, and a home
//! position apart from the items.
//!
//! This module reads and writes those rows; where a row's frame puts it in the
//! world is the autopilot's business (its `mission_files` module, which knows
//! the geodetic origin). Every value comes from a file a user supplied:
//! nothing here panics on it, and a malformed file is a [`FormatError`]
//! naming the line and column.
//!
//! References followed (not copied): pymavlink `mavwp.py`
//! (`_read_waypoints_v110`, `save`), QGroundControl `src/MissionManager`
//! (`MissionCommandTree`, `SimpleMissionItem::save`, `MissionController`'s
//! `_loadJsonMissionFileV2`) and its plan-file documentation.

pub mod plan;
pub mod wpl;

/// A home position: latitude, longitude (degrees), altitude above mean sea
/// level (m).
pub type Home = [f64; 3];

/// One mission item as a ground station file holds it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Row {
    /// MAV_FRAME value.
    pub frame: u8,
    /// MAV_CMD value.
    pub command: u16,
    /// param 1-4 (NaN allowed: "not given").
    pub params: [f64; 4],
    /// x, y, z: latitude and longitude in degrees and an altitude in m for
    /// the global frames; metres for the local frames; free for MISSION (2).
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub autocontinue: bool,
}

/// A mission file's contents: home and the items after it.
#[derive(Debug, Clone, PartialEq)]
pub struct FileMission {
    pub home: Home,
    pub rows: Vec<Row>,
}

/// A malformed file: where (1-based line and column) and what.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("line {line}, column {column}: {what}")]
pub struct FormatError {
    pub line: usize,
    pub column: usize,
    pub what: String,
}

/// MAV_FRAME values a file may use: GLOBAL (0), LOCAL_NED (1), MISSION (2),
/// GLOBAL_RELATIVE_ALT (3), LOCAL_ENU (4), GLOBAL_INT (5),
/// GLOBAL_RELATIVE_ALT_INT (6): the frames the vehicle reads.
pub const FRAMES: [u8; 7] = [0, 1, 2, 3, 4, 5, 6];

/// Whether frame `f` carries a position in x, y, z (all but MISSION).
pub fn positional(f: u8) -> bool {
    f != 2
}

/// Which format a file name says (by extension: `.waypoints`, `.txt` →
/// QGC WPL; `.plan` → QGroundControl plan).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    Wpl,
    Plan,
}

impl Format {
    pub fn of_path(path: &std::path::Path) -> Option<Self> {
        match path.extension()?.to_str()?.to_ascii_lowercase().as_str() {
            "waypoints" | "txt" | "mission" => Some(Format::Wpl),
            "plan" => Some(Format::Plan),
            _ => None,
        }
    }

    /// Reads a file's text in this format.
    pub fn read(self, text: &str) -> Result<FileMission, FormatError> {
        match self {
            Format::Wpl => wpl::read(text),
            Format::Plan => plan::read(text),
        }
    }

    /// Writes a mission in this format.
    pub fn write(self, m: &FileMission) -> String {
        match self {
            Format::Wpl => wpl::write(m),
            Format::Plan => plan::write(m),
        }
    }
}

/// Checks one row's values (shared by both readers): a frame the vehicle
/// reads, a command the mission converter knows, finite x, y, z in a
/// positional frame. `at(field)` gives the (line, column) of a field: 0
/// frame, 1 command, 2 x, 3 y, 4 z.
pub(crate) fn check_row(r: &Row, at: impl Fn(usize) -> (usize, usize)) -> Result<(), FormatError> {
    let err = |field: usize, what: String| {
        let (line, column) = at(field);
        FormatError { line, column, what }
    };
    if !FRAMES.contains(&r.frame) {
        return Err(err(
            0,
            format!(
                "frame {} not supported (0-6: global, local, mission)",
                r.frame
            ),
        ));
    }
    if crate::items::cmd::name(r.command).is_none() {
        return Err(err(1, format!("unknown command {}", r.command)));
    }
    if positional(r.frame) {
        for (i, (name, v)) in [("x", r.x), ("y", r.y), ("z", r.z)].into_iter().enumerate() {
            if !v.is_finite() {
                return Err(err(2 + i, format!("{name} is {v}: a number is needed")));
            }
        }
    }
    Ok(())
}

/// Checks a home position.
pub(crate) fn check_home(
    h: &Home,
    at: impl Fn(usize) -> (usize, usize),
) -> Result<(), FormatError> {
    let names = ["latitude", "longitude", "altitude"];
    let limits = [90.0, 180.0, 1e5];
    for i in 0..3 {
        if !(h[i].is_finite() && h[i].abs() <= limits[i]) {
            let (line, column) = at(i);
            return Err(FormatError {
                line,
                column,
                what: format!("home {} {} is not a valid number", names[i], h[i]),
            });
        }
    }
    Ok(())
}
