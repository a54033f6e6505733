//! Mission items: the MAVLink mission protocol's MISSION_ITEM_INT contents,
//! after the shell has converted the frame (x, y, z) into the world frame
//! (z up, metres), and their conversion to and from a [`crate::Sequence`]
//! and an Appendix B [`crate::Plan`]. Pure: no MAVLink types here (this crate
//! does not depend on `mavlink`); command numbers are MAV_CMD values ([`cmd`]).
//!
//! docs/mavlink.md ("Mission items") documents every command accepted and each
//! parameter of the items in the MAV_CMD user range that carry the Appendix B
//! shapes and plan settings.
//!
//! - [`to_sequence`]: items → legs, with the item each leg came from (for
//!   MISSION_CURRENT / MISSION_ITEM_REACHED). Standard commands follow PX4's
//!   multicopter semantics; the user-range `QB_*` items carry what the standard
//!   set cannot say (the Appendix B shapes, transfer, take-off and landing
//!   settings).
//! - [`from_plan`] and [`to_mission_file`]: an Appendix B mission file as items
//!   and back, losslessly up to the wire's precision (params f32, local x/y
//!   0.1 mm, z f32).
//!
//! Every value comes from a socket: nothing here panics on it; a bad value is
//! an [`ItemError`] naming the item and the parameter.

use crate::file::MissionFile;
use crate::flat::Trajectory;
use crate::plan::{LandSpec, Plan, TakeoffSpec, TrackSpec, TransferMode, TransferSpec};
use crate::sequence::{Leg, Sequence};
use crate::trajectory::{Circle, HeightCircle, Hold, Lissajous, TrajectorySpec, VerticalCircle};
use std::f64::consts::TAU;

/// One mission item, frame already resolved.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Item {
    /// Sequence number (0-based, as uploaded).
    pub seq: u16,
    /// MAV_CMD value.
    pub command: u16,
    /// param1-param4 as sent (f32 on the wire).
    pub params: [f64; 4],
    /// x, y, z in the world frame (z up), m. `None` when the item's frame
    /// carries no position (MAV_FRAME_MISSION); a NaN component means "not
    /// given" (e.g. latitude and longitude 0 in a global frame: here).
    pub pos_m: Option<[f64; 3]>,
    /// MISSION_ITEM_INT.autocontinue.
    pub autocontinue: bool,
}

/// Why a list of items was refused; each maps to one MAV_MISSION_RESULT.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ItemError {
    /// MAV_MISSION_UNSUPPORTED.
    #[error("item {seq}: command {command} is not supported")]
    Unsupported { seq: u16, command: u16 },
    /// MAV_MISSION_INVALID_PARAM1..4 (param 1-4), _PARAM5_X, _PARAM6_Y, _PARAM7 (5-7).
    #[error("item {seq}: param {param}: {reason}")]
    InvalidParam { seq: u16, param: u8, reason: String },
    /// MAV_MISSION_INVALID_SEQUENCE: items out of order, or a sequence that
    /// cannot be flown (e.g. a shape continuation item without its shape).
    #[error("item {seq}: {reason}")]
    BadSequence { seq: u16, reason: String },
    /// MAV_MISSION_NO_SPACE.
    #[error("mission has {count} items; at most {max} fit")]
    NoSpace { count: usize, max: usize },
}

/// MAV_CMD numbers used here. The standard ones are from MAVLink's
/// common.xml; the `QB_*` ones are the common dialect's user range
/// (MAV_CMD_WAYPOINT_USER_1..5 = 31000..31004, MAV_CMD_USER_1..5 =
/// 31010..31014), the only user numbers a stock MAVLink library decodes, so
/// any ground station or pymavlink can send them without a custom dialect.
pub mod cmd {
    /// MAV_CMD_NAV_WAYPOINT.
    pub const NAV_WAYPOINT: u16 = 16;
    /// MAV_CMD_NAV_LOITER_UNLIM.
    pub const NAV_LOITER_UNLIM: u16 = 17;
    /// MAV_CMD_NAV_LOITER_TURNS.
    pub const NAV_LOITER_TURNS: u16 = 18;
    /// MAV_CMD_NAV_LOITER_TIME.
    pub const NAV_LOITER_TIME: u16 = 19;
    /// MAV_CMD_NAV_RETURN_TO_LAUNCH.
    pub const NAV_RETURN_TO_LAUNCH: u16 = 20;
    /// MAV_CMD_NAV_LAND.
    pub const NAV_LAND: u16 = 21;
    /// MAV_CMD_NAV_TAKEOFF.
    pub const NAV_TAKEOFF: u16 = 22;
    /// MAV_CMD_DO_CHANGE_SPEED.
    pub const DO_CHANGE_SPEED: u16 = 178;

    /// MAV_CMD_WAYPOINT_USER_1: track a [`crate::Hold`] (Table 6 (i)).
    pub const QB_TRACK_HOLD: u16 = 31000;
    /// MAV_CMD_WAYPOINT_USER_2: track a [`crate::Circle`]; 1 × [`QB_PARAMS`].
    pub const QB_TRACK_CIRCLE: u16 = 31001;
    /// MAV_CMD_WAYPOINT_USER_3: track a [`crate::HeightCircle`]; 2 × [`QB_PARAMS`].
    pub const QB_TRACK_HEIGHT_CIRCLE: u16 = 31002;
    /// MAV_CMD_WAYPOINT_USER_4: track a [`crate::VerticalCircle`]; 1 × [`QB_PARAMS`].
    pub const QB_TRACK_VERTICAL_CIRCLE: u16 = 31003;
    /// MAV_CMD_WAYPOINT_USER_5: track a [`crate::Lissajous`]; 3 × [`QB_PARAMS`].
    pub const QB_TRACK_LISSAJOUS: u16 = 31004;
    /// MAV_CMD_USER_1: four more parameters of the item before it (a
    /// continuation); only valid right after an item that takes one.
    pub const QB_PARAMS: u16 = 31010;
    /// MAV_CMD_USER_2: take-off settings for the NAV_TAKEOFF items that follow.
    pub const QB_SET_TAKEOFF: u16 = 31011;
    /// MAV_CMD_USER_3: transfer settings for the legs that follow; 1 × [`QB_PARAMS`].
    pub const QB_SET_TRANSFER: u16 = 31012;
    /// MAV_CMD_USER_4: landing settings for the landings that follow; 1 × [`QB_PARAMS`].
    pub const QB_SET_LAND: u16 = 31013;

    /// Every command this crate converts.
    pub const ALL: [u16; 17] = [
        NAV_WAYPOINT,
        NAV_LOITER_UNLIM,
        NAV_LOITER_TURNS,
        NAV_LOITER_TIME,
        NAV_RETURN_TO_LAUNCH,
        NAV_LAND,
        NAV_TAKEOFF,
        DO_CHANGE_SPEED,
        QB_TRACK_HOLD,
        QB_TRACK_CIRCLE,
        QB_TRACK_HEIGHT_CIRCLE,
        QB_TRACK_VERTICAL_CIRCLE,
        QB_TRACK_LISSAJOUS,
        QB_PARAMS,
        QB_SET_TAKEOFF,
        QB_SET_TRANSFER,
        QB_SET_LAND,
    ];

    /// The name used in messages and docs/mavlink.md, if the command is one of ours.
    pub fn name(command: u16) -> Option<&'static str> {
        Some(match command {
            NAV_WAYPOINT => "NAV_WAYPOINT",
            NAV_LOITER_UNLIM => "NAV_LOITER_UNLIM",
            NAV_LOITER_TURNS => "NAV_LOITER_TURNS",
            NAV_LOITER_TIME => "NAV_LOITER_TIME",
            NAV_RETURN_TO_LAUNCH => "NAV_RETURN_TO_LAUNCH",
            NAV_LAND => "NAV_LAND",
            NAV_TAKEOFF => "NAV_TAKEOFF",
            DO_CHANGE_SPEED => "DO_CHANGE_SPEED",
            QB_TRACK_HOLD => "QB_TRACK_HOLD",
            QB_TRACK_CIRCLE => "QB_TRACK_CIRCLE",
            QB_TRACK_HEIGHT_CIRCLE => "QB_TRACK_HEIGHT_CIRCLE",
            QB_TRACK_VERTICAL_CIRCLE => "QB_TRACK_VERTICAL_CIRCLE",
            QB_TRACK_LISSAJOUS => "QB_TRACK_LISSAJOUS",
            QB_PARAMS => "QB_PARAMS",
            QB_SET_TAKEOFF => "QB_SET_TAKEOFF",
            QB_SET_TRANSFER => "QB_SET_TRANSFER",
            QB_SET_LAND => "QB_SET_LAND",
            _ => return None,
        })
    }

    /// How many [`QB_PARAMS`] items must follow `command` directly.
    pub fn continuations(command: u16) -> usize {
        match command {
            QB_TRACK_CIRCLE | QB_TRACK_VERTICAL_CIRCLE | QB_SET_TRANSFER | QB_SET_LAND => 1,
            QB_TRACK_HEIGHT_CIRCLE => 2,
            QB_TRACK_LISSAJOUS => 3,
            _ => 0,
        }
    }
}

/// Sanity limits on item values. They are not flight envelopes (the vehicle
/// and the controller set those); they catch garbage such as 1e30 or a
/// degrees-for-radians slip before it becomes a leg, sized for a lab.
pub mod limits {
    /// Longest duration, hold, timeout or interval, s (one day).
    pub const MAX_DURATION_S: f64 = 86_400.0;
    /// Largest radius, amplitude, acceptance radius, tolerance or step, m.
    pub const MAX_LENGTH_M: f64 = 100.0;
    /// Largest |coordinate| of a position or height (world), m.
    pub const MAX_COORD_M: f64 = 1_000.0;
    /// Largest |angle| of a phase, heading or azimuth in the QB items, rad
    /// (about 16 turns: an angle is normally within ±2π).
    pub const MAX_ANGLE_RAD: f64 = 100.0;
    /// Largest |yaw| of a standard item's param 4, deg (either 0..360 or ±180).
    pub const MAX_YAW_DEG: f64 = 360.0;
    /// Largest |angular rate| of a shape or heading, rad/s.
    pub const MAX_RATE_RADPS: f64 = 20.0;
    /// Largest speed or climb rate, m/s.
    pub const MAX_SPEED_MPS: f64 = 20.0;
    /// Largest acceleration limit, m/s².
    pub const MAX_ACC_MPS2: f64 = 50.0;
    /// Largest height-frequency factor of a height circle.
    pub const MAX_FACTOR: f64 = 100.0;
}

use limits::*;

/// NAV_WAYPOINT acceptance radius when param 2 is 0, and of the loiter items,
/// m. PX4's default (NAV_ACC_RAD, 2 m) is for outdoor vehicles; 0.1 m is
/// small against a 3 m lab yet above the few-centimetre steady offsets the
/// controllers may keep (RGTC, Table 4), so a waypoint is always reached.
pub const DEFAULT_ACCEPTANCE_M: f64 = 0.1;

/// What the conversion needs to know about the vehicle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ItemContext {
    /// Launch point (home), world z up, m: NAV_RETURN_TO_LAUNCH lands here and
    /// a NAV_TAKEOFF without altitude climbs `takeoff_alt_m` above its z.
    pub home_m: [f64; 3],
    /// MIS_TAKEOFF_ALT: climb above home when NAV_TAKEOFF's altitude is NaN, m.
    pub takeoff_alt_m: f64,
    /// Transfer peak speed until a DO_CHANGE_SPEED or QB_SET_TRANSFER changes
    /// it, and the orbit speed of NAV_LOITER_TURNS, m/s.
    pub cruise_speed_mps: f64,
    /// Most items accepted (MAV_MISSION_NO_SPACE above).
    pub max_items: usize,
}

impl Default for ItemContext {
    /// Home at the origin, the crate's take-off height (1 m) and transfer
    /// speed (0.5 m/s), and 256 items: a lab mission is tens of items, and a
    /// cap keeps a rogue upload from growing memory.
    fn default() -> Self {
        Self {
            home_m: [0.0; 3],
            takeoff_alt_m: TakeoffSpec::default().height_m,
            cruise_speed_mps: TransferSpec::default().max_speed_mps,
            max_items: 256,
        }
    }
}

/// The legs of a mission and where each came from.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Converted {
    /// The legs, in flight order.
    pub sequence: Sequence,
    /// `leg_items[k]` is the seq of the item leg k came from (the head item,
    /// not a continuation; an item may give two legs, e.g. NAV_LAND with a
    /// heading), for MISSION_CURRENT and MISSION_ITEM_REACHED.
    pub leg_items: Vec<u16>,
}

/// Convert uploaded items into legs.
///
/// Items must be in seq order 0, 1, 2, …; settings (DO_CHANGE_SPEED, QB_SET_*)
/// apply to the legs after them. An empty list is an empty sequence. See
/// docs/mavlink.md for each command.
pub fn to_sequence(items: &[Item], ctx: &ItemContext) -> Result<Converted, ItemError> {
    // u16 seq numbers: at most 65536 items whatever max_items says.
    let max = ctx.max_items.min(usize::from(u16::MAX) + 1);
    if items.len() > max {
        return Err(ItemError::NoSpace {
            count: items.len(),
            max,
        });
    }
    for (i, item) in items.iter().enumerate() {
        if usize::from(item.seq) != i {
            return Err(bad(
                item.seq,
                format!("out of order: item at position {i} has seq {}", item.seq),
            ));
        }
    }
    let mut conv = Converter::new(ctx)?;
    let mut i = 0;
    while let Some(head) = items.get(i) {
        let n = cmd::continuations(head.command);
        let conts = continuations(items, i, n)?;
        conv.apply(head, conts)?;
        i += 1 + n;
    }
    Ok(Converted {
        sequence: Sequence { legs: conv.legs },
        leg_items: conv.leg_items,
    })
}

/// An Appendix B mission file as items, seq 0.. in this order:
/// QB_SET_TAKEOFF, QB_SET_TRANSFER + QB_PARAMS, QB_SET_LAND + QB_PARAMS,
/// NAV_TAKEOFF (x, y NaN: straight up; z = take-off height; yaw NaN),
/// QB_TRACK_* (+ its QB_PARAMS), NAV_LAND (no position: predicted point;
/// yaw NaN).
///
/// The settings are always included, defaults or not, so the items fly the
/// plan whatever the vehicle's own defaults (cruise speed) are. The file's
/// name, description and start heading are not carried; `start_m` is the
/// vehicle's home when the items come back ([`to_mission_file`]).
pub fn from_plan(file: &MissionFile) -> Vec<Item> {
    let p = &file.plan;
    let t = &p.takeoff;
    let tr = &p.transfer;
    let l = &p.land;
    let mode = match tr.mode {
        TransferMode::Smooth => 0.0,
        TransferMode::Step => 1.0,
    };
    let mut out = vec![
        raw(
            cmd::QB_SET_TAKEOFF,
            [
                t.climb_rate_mps,
                t.hover_s,
                t.tolerance_m,
                t.settle_timeout_s,
            ],
            None,
        ),
        raw(
            cmd::QB_SET_TRANSFER,
            [
                mode,
                tr.duration_s.unwrap_or(0.0),
                tr.settle_s,
                tr.max_speed_mps,
            ],
            None,
        ),
        raw(
            cmd::QB_PARAMS,
            [
                tr.max_acc_mps2,
                tr.max_yaw_rate_radps,
                tr.min_duration_s,
                0.0,
            ],
            None,
        ),
        raw(
            cmd::QB_SET_LAND,
            [
                l.prediction_s,
                l.step_m,
                l.step_interval_s,
                l.final_height_m,
            ],
            None,
        ),
        raw(cmd::QB_PARAMS, [l.motors_off_height_m, 0.0, 0.0, 0.0], None),
        raw(
            cmd::NAV_TAKEOFF,
            [0.0, 0.0, 0.0, f64::NAN],
            Some([f64::NAN, f64::NAN, t.height_m]),
        ),
    ];
    out.extend(shape_items(&p.track));
    // No position: the predicted point (MAV_FRAME_MISSION on the wire).
    out.push(raw(cmd::NAV_LAND, [0.0, 0.0, 0.0, f64::NAN], None));
    for (i, item) in out.iter_mut().enumerate() {
        // At most 11 items: the cast cannot truncate.
        item.seq = i as u16;
    }
    out
}

/// Items whose legs have the Appendix B form `[Takeoff, Track, Land]` (land at
/// the predicted point, same transfer settings for the track and the landing)
/// as a mission file named `name`, starting at `ctx.home_m` with heading 0.
/// Anything else is `BadSequence`: it has no single-plan TOML form.
pub fn to_mission_file(
    items: &[Item],
    ctx: &ItemContext,
    name: &str,
) -> Result<MissionFile, ItemError> {
    let conv = to_sequence(items, ctx)?;
    let legs = &conv.sequence.legs;
    let plan = match legs.as_slice() {
        [Leg::Takeoff(takeoff), Leg::Track { transfer, track }, Leg::Land {
            spec,
            point_xy_m: None,
            transfer: land_transfer,
        }] if land_transfer == transfer => Plan {
            takeoff: *takeoff,
            transfer: *transfer,
            track: *track,
            land: *spec,
        },
        _ => {
            let kinds: Vec<&str> = legs.iter().map(leg_name).collect();
            // Blame the first leg that breaks the form: a wrong kind, the
            // fourth leg, the landing itself (point or transfer differ), or,
            // if the legs stop short, the last item.
            let expected = ["takeoff", "track", "land"];
            let k = kinds
                .iter()
                .zip(expected)
                .position(|(got, want)| *got != want)
                .unwrap_or(match kinds.len() {
                    n if n > 3 => 3,
                    3 => 2,
                    n => n,
                });
            let seq = conv
                .leg_items
                .get(k)
                .copied()
                .or_else(|| items.last().map(|i| i.seq))
                .unwrap_or(0);
            return Err(bad(
                seq,
                format!(
                    "legs [{}]: no single-plan TOML form (that needs exactly NAV_TAKEOFF \
                     without x/y/yaw, one QB_TRACK_* item and NAV_LAND without x/y/yaw, \
                     with no setting changed between the track and the landing)",
                    kinds.join(", ")
                ),
            ));
        }
    };
    let file = MissionFile {
        name: name.to_string(),
        description: format!("converted from {} MAVLink mission items", items.len()),
        start_m: ctx.home_m,
        start_yaw_rad: 0.0,
        plan,
    };
    // The items were checked one by one; this also checks what only the
    // whole plan can (e.g. the runner's transfer durations).
    file.validate()
        .map_err(|e| bad(conv.leg_items.first().copied().unwrap_or(0), e.to_string()))?;
    Ok(file)
}

/// The leg's kind, as in messages.
fn leg_name(leg: &Leg) -> &'static str {
    match leg {
        Leg::Takeoff(_) => "takeoff",
        Leg::Goto { .. } => "goto",
        Leg::Track { .. } => "track",
        Leg::Land { .. } => "land",
    }
}

fn bad(seq: u16, reason: String) -> ItemError {
    ItemError::BadSequence { seq, reason }
}

fn invalid(item: &Item, param: u8, reason: String) -> ItemError {
    ItemError::InvalidParam {
        seq: item.seq,
        param,
        reason,
    }
}

fn raw(command: u16, params: [f64; 4], pos_m: Option<[f64; 3]>) -> Item {
    Item {
        seq: 0,
        command,
        params,
        pos_m,
        autocontinue: true,
    }
}

/// The `n` QB_PARAMS items right after `items[head]`.
fn continuations(items: &[Item], head: usize, n: usize) -> Result<&[Item], ItemError> {
    let Some(h) = items.get(head) else {
        return Ok(&[]);
    };
    let name = cmd::name(h.command).unwrap_or("item");
    for k in 1..=n {
        match items.get(head + k) {
            Some(c) if c.command == cmd::QB_PARAMS => {}
            Some(c) => {
                return Err(bad(
                    c.seq,
                    format!(
                        "{name} (item {}) takes {n} QB_PARAMS item(s) right after it; \
                         this is continuation {k} but has command {}",
                        h.seq, c.command
                    ),
                ))
            }
            None => {
                return Err(bad(
                    h.seq,
                    format!(
                        "{name} takes {n} QB_PARAMS item(s) right after it; \
                         the mission ends after {} of them",
                        k - 1
                    ),
                ))
            }
        }
    }
    Ok(items.get(head + 1..head + 1 + n).unwrap_or(&[]))
}

/// Param `n` (1-4: params, 5-7: x, y, z; NaN without a position).
fn param(item: &Item, n: u8) -> f64 {
    match n {
        1..=4 => item.params[usize::from(n - 1)],
        5..=7 => item.pos_m.map_or(f64::NAN, |p| p[usize::from(n - 5)]),
        _ => f64::NAN,
    }
}

/// A value's allowed range.
#[derive(Debug, Clone, Copy)]
enum Range {
    /// lo ≤ v ≤ hi.
    Closed(f64, f64),
    /// 0 < v ≤ hi.
    Positive(f64),
    /// |v| ≤ max.
    Abs(f64),
}

impl Range {
    fn contains(self, v: f64) -> bool {
        v.is_finite()
            && match self {
                Self::Closed(lo, hi) => (lo..=hi).contains(&v),
                Self::Positive(hi) => v > 0.0 && v <= hi,
                Self::Abs(max) => v.abs() <= max,
            }
    }

    fn describe(self) -> String {
        match self {
            Self::Closed(lo, hi) => format!("in [{lo}, {hi}]"),
            Self::Positive(hi) => format!("in (0, {hi}]"),
            Self::Abs(max) => format!("in [-{max}, {max}]"),
        }
    }
}

/// Param `n`, which must be in `range`; `name` is its key as in a mission
/// file (or the MAVLink label), for the error message.
fn value(item: &Item, n: u8, name: &str, range: Range) -> Result<f64, ItemError> {
    let v = param(item, n);
    if range.contains(v) {
        Ok(v)
    } else if v.is_nan() {
        Err(invalid(item, n, format!("{name} is required (got NaN)")))
    } else {
        Err(invalid(
            item,
            n,
            format!("{name} must be {} (got {v})", range.describe()),
        ))
    }
}

/// Param `n` where NaN means "not given" (`None`); otherwise as [`value`].
fn optional(item: &Item, n: u8, name: &str, range: Range) -> Result<Option<f64>, ItemError> {
    if param(item, n).is_nan() {
        Ok(None)
    } else {
        value(item, n, name, range).map(Some)
    }
}

/// Param `n` is reserved: 0 or NaN, so a layout slip is caught, not ignored.
fn reserved(item: &Item, n: u8) -> Result<(), ItemError> {
    let v = param(item, n);
    if v == 0.0 || v.is_nan() {
        Ok(())
    } else {
        Err(invalid(
            item,
            n,
            format!("reserved: must be 0 or NaN (got {v})"),
        ))
    }
}

/// A MAV_BOOL param (0 or 1), e.g. "heading required", which a multicopter
/// ignores but common.xml calls any other value invalid.
fn mav_bool(item: &Item, n: u8, name: &str) -> Result<(), ItemError> {
    let v = param(item, n);
    if v == 0.0 || v == 1.0 {
        Ok(())
    } else {
        Err(invalid(item, n, format!("{name} must be 0 or 1 (got {v})")))
    }
}

const AXES: [&str; 3] = ["x_m", "y_m", "z_m"];

/// x, y, z all required.
fn position(item: &Item) -> Result<[f64; 3], ItemError> {
    let mut p = [0.0; 3];
    for (k, (v, name)) in p.iter_mut().zip(AXES).enumerate() {
        // k < 3, so the param number is 5..=7.
        *v = value(item, 5 + k as u8, name, Range::Abs(MAX_COORD_M))?;
    }
    Ok(p)
}

/// x, y, z each given or NaN ("keep that coordinate").
fn position_or_keep(item: &Item) -> Result<[f64; 3], ItemError> {
    let mut p = [f64::NAN; 3];
    for (k, (v, name)) in p.iter_mut().zip(AXES).enumerate() {
        if let Some(x) = optional(item, 5 + k as u8, name, Range::Abs(MAX_COORD_M))? {
            *v = x;
        }
    }
    Ok(p)
}

/// A standard item's param 4 yaw, deg clockwise from North (NED, PX4), as a
/// world heading (x North, y West, z up: counter-clockwise from above), rad;
/// NaN = keep the heading.
fn yaw_param(item: &Item) -> Result<Option<f64>, ItemError> {
    Ok(optional(item, 4, "yaw_deg", Range::Abs(MAX_YAW_DEG))?.map(|d| -d.to_radians()))
}

/// The conversion's running state: the settings in force and where the
/// vehicle is predicted to be (for a NAV_LOITER_TURNS entry point).
struct Converter<'a> {
    ctx: &'a ItemContext,
    takeoff: TakeoffSpec,
    transfer: TransferSpec,
    land: LandSpec,
    /// Predicted position at the end of the legs so far, m (finite).
    here_m: [f64; 3],
    /// Predicted heading, rad: the last one set (0 at the start; the
    /// converter does not know the vehicle's heading).
    heading_rad: f64,
    legs: Vec<Leg>,
    leg_items: Vec<u16>,
}

impl<'a> Converter<'a> {
    fn new(ctx: &'a ItemContext) -> Result<Self, ItemError> {
        // A bad context is a configuration bug on the vehicle, not the
        // uploader's fault, but it must not become a leg either.
        let ok = ctx.home_m.iter().all(|v| v.is_finite())
            && Range::Positive(MAX_COORD_M).contains(ctx.takeoff_alt_m)
            && Range::Positive(MAX_SPEED_MPS).contains(ctx.cruise_speed_mps);
        if !ok {
            return Err(bad(
                0,
                format!("vehicle settings out of range: {ctx:?} (MIS_TAKEOFF_ALT, cruise speed)"),
            ));
        }
        Ok(Self {
            ctx,
            takeoff: TakeoffSpec::default(),
            transfer: TransferSpec {
                max_speed_mps: ctx.cruise_speed_mps,
                ..TransferSpec::default()
            },
            land: LandSpec::default(),
            here_m: ctx.home_m,
            heading_rad: 0.0,
            legs: Vec::new(),
            leg_items: Vec::new(),
        })
    }

    fn push(&mut self, item: &Item, leg: Leg) {
        self.legs.push(leg);
        self.leg_items.push(item.seq);
    }

    /// A Goto that holds for 0 s, only to fly to x/y and/or turn to a heading
    /// (before NAV_LAND, after NAV_TAKEOFF: those legs carry neither).
    fn push_reposition(&mut self, item: &Item, xy: [f64; 2], yaw_rad: Option<f64>) {
        let leg = Leg::Goto {
            pos_m: [xy[0], xy[1], f64::NAN],
            yaw_rad: yaw_rad.unwrap_or(f64::NAN),
            hold_s: 0.0,
            acceptance_m: DEFAULT_ACCEPTANCE_M,
            transfer: self.transfer,
        };
        self.push(item, leg);
        self.move_to([xy[0], xy[1], f64::NAN], yaw_rad);
    }

    /// Update the prediction: NaN components keep the old value.
    fn move_to(&mut self, pos_m: [f64; 3], yaw_rad: Option<f64>) {
        for (h, p) in self.here_m.iter_mut().zip(pos_m) {
            if p.is_finite() {
                *h = p;
            }
        }
        if let Some(y) = yaw_rad {
            self.heading_rad = y;
        }
    }

    fn goto(&mut self, item: &Item, pos_m: [f64; 3], yaw: Option<f64>, hold_s: f64, acc_m: f64) {
        let leg = Leg::Goto {
            pos_m,
            yaw_rad: yaw.unwrap_or(f64::NAN),
            hold_s,
            acceptance_m: acc_m,
            transfer: self.transfer,
        };
        self.push(item, leg);
        self.move_to(pos_m, yaw);
    }

    fn track(&mut self, item: &Item, track: TrackSpec) {
        let end = track.trajectory.sample(track.duration_s);
        self.push(
            item,
            Leg::Track {
                transfer: self.transfer,
                track,
            },
        );
        self.move_to(end.pos_m.into(), Some(end.yaw_rad));
    }

    fn land(&mut self, item: &Item, point_xy_m: Option<[f64; 2]>) {
        let leg = Leg::Land {
            spec: self.land,
            point_xy_m,
            transfer: self.transfer,
        };
        self.push(item, leg);
        let [x, y] = point_xy_m.unwrap_or([f64::NAN; 2]);
        self.move_to([x, y, self.land.final_height_m], None);
    }

    fn apply(&mut self, item: &Item, conts: &[Item]) -> Result<(), ItemError> {
        match item.command {
            cmd::NAV_WAYPOINT => {
                let hold_s = value(item, 1, "hold_s", Range::Closed(0.0, MAX_DURATION_S))?;
                let acc = value(item, 2, "acceptance_m", Range::Closed(0.0, MAX_LENGTH_M))?;
                let acc = if acc == 0.0 {
                    DEFAULT_ACCEPTANCE_M
                } else {
                    acc
                };
                let yaw = yaw_param(item)?;
                let pos = position(item)?;
                self.goto(item, pos, yaw, hold_s, acc);
            }
            cmd::NAV_LOITER_UNLIM => {
                let yaw = yaw_param(item)?;
                let pos = position_or_keep(item)?;
                self.goto(item, pos, yaw, f64::INFINITY, DEFAULT_ACCEPTANCE_M);
            }
            cmd::NAV_LOITER_TIME => {
                let hold_s = value(item, 1, "time_s", Range::Closed(0.0, MAX_DURATION_S))?;
                mav_bool(item, 2, "heading_required")?;
                let pos = position_or_keep(item)?;
                self.goto(item, pos, None, hold_s, DEFAULT_ACCEPTANCE_M);
            }
            cmd::NAV_LOITER_TURNS => self.loiter_turns(item)?,
            cmd::NAV_RETURN_TO_LAUNCH => {
                let [x, y, _] = self.ctx.home_m;
                self.land(item, Some([x, y]));
            }
            cmd::NAV_LAND => {
                let yaw = yaw_param(item)?;
                let xy = self.xy_or_keep(item, true)?;
                if yaw.is_some() {
                    self.push_reposition(item, xy, yaw);
                }
                let point = (xy[0].is_finite()).then_some(xy);
                self.land(item, point);
            }
            cmd::NAV_TAKEOFF => {
                let yaw = yaw_param(item)?;
                let xy = self.xy_or_keep(item, false)?;
                let home_z = self.ctx.home_m[2];
                let height_m = match optional(item, 7, "z_m", Range::Abs(MAX_COORD_M))? {
                    None => home_z + self.ctx.takeoff_alt_m,
                    Some(z) if z > home_z => z,
                    Some(z) => {
                        return Err(invalid(
                            item,
                            7,
                            format!("take-off altitude {z} m must be above home z = {home_z} m"),
                        ))
                    }
                };
                let leg = Leg::Takeoff(TakeoffSpec {
                    height_m,
                    ..self.takeoff
                });
                self.push(item, leg);
                self.move_to([f64::NAN, f64::NAN, height_m], None);
                // The climb is vertical. x, y within the acceptance radius of
                // where it starts are "here": a local frame cannot send NaN,
                // so an upload gives the launch point; only a point farther
                // away is flown to after the climb.
                let [hx, hy, _] = self.here_m;
                let dx = if xy[0].is_finite() { xy[0] - hx } else { 0.0 };
                let dy = if xy[1].is_finite() { xy[1] - hy } else { 0.0 };
                let far = dx.hypot(dy) > DEFAULT_ACCEPTANCE_M;
                if far || yaw.is_some() {
                    let to = if far { xy } else { [f64::NAN; 2] };
                    self.push_reposition(item, to, yaw);
                }
            }
            cmd::DO_CHANGE_SPEED => {
                let kind = param(item, 1);
                if kind != 0.0 && kind != 1.0 {
                    return Err(invalid(
                        item,
                        1,
                        format!(
                            "speed type must be 0 (airspeed) or 1 (ground speed), both the \
                             horizontal speed of a multicopter (got {kind})"
                        ),
                    ));
                }
                let v = param(item, 2);
                if v == -2.0 {
                    self.transfer.max_speed_mps = self.ctx.cruise_speed_mps;
                } else if !(v.is_nan() || v == -1.0) {
                    self.transfer.max_speed_mps =
                        value(item, 2, "speed_mps", Range::Positive(MAX_SPEED_MPS))?;
                }
            }
            cmd::QB_TRACK_HOLD
            | cmd::QB_TRACK_CIRCLE
            | cmd::QB_TRACK_HEIGHT_CIRCLE
            | cmd::QB_TRACK_VERTICAL_CIRCLE
            | cmd::QB_TRACK_LISSAJOUS => {
                let track = parse_shape(item, conts)?;
                self.track(item, track);
            }
            cmd::QB_SET_TAKEOFF => {
                let t = &mut self.takeoff;
                set(
                    item,
                    1,
                    "climb_rate_mps",
                    Range::Positive(MAX_SPEED_MPS),
                    &mut t.climb_rate_mps,
                )?;
                set(
                    item,
                    2,
                    "hover_s",
                    Range::Closed(0.0, MAX_DURATION_S),
                    &mut t.hover_s,
                )?;
                set(
                    item,
                    3,
                    "tolerance_m",
                    Range::Positive(MAX_LENGTH_M),
                    &mut t.tolerance_m,
                )?;
                set(
                    item,
                    4,
                    "settle_timeout_s",
                    Range::Closed(0.0, MAX_DURATION_S),
                    &mut t.settle_timeout_s,
                )?;
            }
            cmd::QB_SET_TRANSFER => self.set_transfer(item, conts)?,
            cmd::QB_SET_LAND => self.set_land(item, conts)?,
            cmd::QB_PARAMS => {
                return Err(bad(
                    item.seq,
                    "QB_PARAMS continues the item before it, which takes no (more) \
                     continuation: it must directly follow a QB_TRACK_CIRCLE, \
                     QB_TRACK_HEIGHT_CIRCLE, QB_TRACK_VERTICAL_CIRCLE, QB_TRACK_LISSAJOUS, \
                     QB_SET_TRANSFER or QB_SET_LAND, as many as that item takes"
                        .to_string(),
                ))
            }
            command => {
                return Err(ItemError::Unsupported {
                    seq: item.seq,
                    command,
                })
            }
        }
        Ok(())
    }

    /// NAV_LAND / NAV_TAKEOFF x and y: both NaN (keep) or, for a landing,
    /// both given; a take-off may give either.
    fn xy_or_keep(&self, item: &Item, both: bool) -> Result<[f64; 2], ItemError> {
        let x = optional(item, 5, "x_m", Range::Abs(MAX_COORD_M))?;
        let y = optional(item, 6, "y_m", Range::Abs(MAX_COORD_M))?;
        match (x, y) {
            (Some(x), None) if both => Err(invalid(
                item,
                6,
                format!("y_m is NaN but x_m = {x}: give both (land there) or neither (land ahead)"),
            )),
            (None, Some(y)) if both => Err(invalid(
                item,
                5,
                format!("x_m is NaN but y_m = {y}: give both (land there) or neither (land ahead)"),
            )),
            (x, y) => Ok([x.unwrap_or(f64::NAN), y.unwrap_or(f64::NAN)]),
        }
    }

    /// NAV_LOITER_TURNS: `turns` full turns of a horizontal circle about x, y,
    /// z at the current speed, entered at the point nearest the predicted
    /// position (as PX4 does), heading held at the predicted heading.
    fn loiter_turns(&mut self, item: &Item) -> Result<(), ItemError> {
        let turns = value(item, 1, "turns", Range::Positive(f64::MAX))?;
        mav_bool(item, 2, "heading_required")?;
        let radius = param(item, 3);
        if !(radius.is_finite() && radius != 0.0 && radius.abs() <= MAX_LENGTH_M) {
            return Err(invalid(
                item,
                3,
                format!(
                    "radius_m must be non-zero with |radius| <= {MAX_LENGTH_M} \
                     (positive: clockwise from above) (got {radius})"
                ),
            ));
        }
        let center = position(item)?;
        let speed = self.transfer.max_speed_mps;
        let rate = speed / radius.abs();
        // PX4: positive radius = clockwise seen from above, which in the world
        // frame (z up) is a negative angular rate.
        if rate > MAX_RATE_RADPS {
            return Err(invalid(
                item,
                3,
                format!(
                    "radius {} m at {speed} m/s turns at {rate} rad/s, more than \
                     {MAX_RATE_RADPS} rad/s",
                    radius.abs()
                ),
            ));
        }
        let omega = if radius > 0.0 { -rate } else { rate };
        let duration_s = turns * TAU / rate;
        if !Range::Positive(MAX_DURATION_S).contains(duration_s) {
            return Err(invalid(
                item,
                1,
                format!(
                    "{turns} turns of radius {} m at {speed} m/s take {duration_s} s, \
                     more than {MAX_DURATION_S} s",
                    radius.abs()
                ),
            ));
        }
        let dx = self.here_m[0] - center[0];
        let dy = self.here_m[1] - center[1];
        let phase_rad = if dx.hypot(dy) > 1e-9 {
            dy.atan2(dx)
        } else {
            0.0
        };
        let circle = Circle {
            center_m: center,
            radius_m: radius.abs(),
            omega_radps: omega,
            phase_rad,
            yaw_rad: self.heading_rad,
            yaw_rate_radps: 0.0,
        };
        self.track(
            item,
            TrackSpec {
                trajectory: TrajectorySpec::Circle(circle),
                duration_s,
            },
        );
        Ok(())
    }

    fn set_transfer(&mut self, item: &Item, conts: &[Item]) -> Result<(), ItemError> {
        let c = cont(item, conts, 0)?;
        let t = &mut self.transfer;
        let m = param(item, 1);
        if m == 0.0 {
            t.mode = TransferMode::Smooth;
        } else if m == 1.0 {
            t.mode = TransferMode::Step;
        } else if !m.is_nan() {
            return Err(invalid(
                item,
                1,
                format!("mode must be 0 (smooth), 1 (step) or NaN (keep) (got {m})"),
            ));
        }
        if let Some(d) = optional(item, 2, "duration_s", Range::Closed(0.0, MAX_DURATION_S))? {
            t.duration_s = (d > 0.0).then_some(d);
        }
        set(
            item,
            3,
            "settle_s",
            Range::Closed(0.0, MAX_DURATION_S),
            &mut t.settle_s,
        )?;
        set(
            item,
            4,
            "max_speed_mps",
            Range::Positive(MAX_SPEED_MPS),
            &mut t.max_speed_mps,
        )?;
        set(
            c,
            1,
            "max_acc_mps2",
            Range::Positive(MAX_ACC_MPS2),
            &mut t.max_acc_mps2,
        )?;
        set(
            c,
            2,
            "max_yaw_rate_radps",
            Range::Positive(MAX_RATE_RADPS),
            &mut t.max_yaw_rate_radps,
        )?;
        set(
            c,
            3,
            "min_duration_s",
            Range::Positive(MAX_DURATION_S),
            &mut t.min_duration_s,
        )?;
        reserved(c, 4)
    }

    fn set_land(&mut self, item: &Item, conts: &[Item]) -> Result<(), ItemError> {
        let c = cont(item, conts, 0)?;
        let l = &mut self.land;
        set(
            item,
            1,
            "prediction_s",
            Range::Closed(0.0, MAX_DURATION_S),
            &mut l.prediction_s,
        )?;
        set(
            item,
            2,
            "step_m",
            Range::Positive(MAX_LENGTH_M),
            &mut l.step_m,
        )?;
        set(
            item,
            3,
            "step_interval_s",
            Range::Positive(MAX_DURATION_S),
            &mut l.step_interval_s,
        )?;
        set(
            item,
            4,
            "final_height_m",
            Range::Closed(0.0, MAX_COORD_M),
            &mut l.final_height_m,
        )?;
        set(
            c,
            1,
            "motors_off_height_m",
            Range::Closed(0.0, MAX_COORD_M),
            &mut l.motors_off_height_m,
        )?;
        for n in 2..=4 {
            reserved(c, n)?;
        }
        if l.motors_off_height_m <= l.final_height_m {
            // Otherwise a vehicle resting at the final set-point would never
            // get below the motors-off height (as in Plan::validate).
            return Err(invalid(
                c,
                1,
                format!(
                    "motors_off_height_m ({}) must be > final_height_m ({})",
                    l.motors_off_height_m, l.final_height_m
                ),
            ));
        }
        Ok(())
    }
}

/// A setting: NaN keeps `*field`, otherwise param `n` must be in `range`.
fn set(item: &Item, n: u8, name: &str, range: Range, field: &mut f64) -> Result<(), ItemError> {
    if let Some(v) = optional(item, n, name, range)? {
        *field = v;
    }
    Ok(())
}

/// Continuation `k` of `head` (present: [`continuations`] checked the count).
fn cont<'i>(head: &Item, conts: &'i [Item], k: usize) -> Result<&'i Item, ItemError> {
    conts.get(k).ok_or_else(|| {
        bad(
            head.seq,
            format!("missing QB_PARAMS continuation {}", k + 1),
        )
    })
}

fn angle(item: &Item, n: u8, name: &str) -> Result<f64, ItemError> {
    value(item, n, name, Range::Abs(MAX_ANGLE_RAD))
}

fn rate(item: &Item, n: u8, name: &str) -> Result<f64, ItemError> {
    value(item, n, name, Range::Abs(MAX_RATE_RADPS))
}

/// Head params common to the three circles: p1 duration, p2 radius,
/// p3 ω, p4 φ, x y z centre.
struct CircleHead {
    duration_s: f64,
    center_m: [f64; 3],
    radius_m: f64,
    omega_radps: f64,
    phase_rad: f64,
}

fn duration(item: &Item) -> Result<f64, ItemError> {
    value(item, 1, "duration_s", Range::Positive(MAX_DURATION_S))
}

fn circle_head(item: &Item) -> Result<CircleHead, ItemError> {
    Ok(CircleHead {
        duration_s: duration(item)?,
        radius_m: value(item, 2, "radius_m", Range::Closed(0.0, MAX_LENGTH_M))?,
        omega_radps: rate(item, 3, "omega_radps")?,
        phase_rad: angle(item, 4, "phase_rad")?,
        center_m: position(item)?,
    })
}

/// A QB_TRACK_* item and its continuations as a track.
fn parse_shape(item: &Item, conts: &[Item]) -> Result<TrackSpec, ItemError> {
    let (trajectory, duration_s) = match item.command {
        cmd::QB_TRACK_HOLD => {
            let d = duration(item)?;
            let yaw_rad = angle(item, 2, "yaw_rad")?;
            reserved(item, 3)?;
            reserved(item, 4)?;
            let pos_m = position(item)?;
            (TrajectorySpec::Hold(Hold { pos_m, yaw_rad }), d)
        }
        cmd::QB_TRACK_CIRCLE => {
            let h = circle_head(item)?;
            let c = cont(item, conts, 0)?;
            let yaw_rad = angle(c, 1, "yaw_rad")?;
            let yaw_rate_radps = rate(c, 2, "yaw_rate_radps")?;
            reserved(c, 3)?;
            reserved(c, 4)?;
            let s = Circle {
                center_m: h.center_m,
                radius_m: h.radius_m,
                omega_radps: h.omega_radps,
                phase_rad: h.phase_rad,
                yaw_rad,
                yaw_rate_radps,
            };
            (TrajectorySpec::Circle(s), h.duration_s)
        }
        cmd::QB_TRACK_HEIGHT_CIRCLE => {
            let h = circle_head(item)?;
            let c0 = cont(item, conts, 0)?;
            let c1 = cont(item, conts, 1)?;
            let s = HeightCircle {
                center_m: h.center_m,
                radius_m: h.radius_m,
                omega_radps: h.omega_radps,
                phase_rad: h.phase_rad,
                yaw_rad: angle(c0, 1, "yaw_rad")?,
                yaw_rate_radps: rate(c0, 2, "yaw_rate_radps")?,
                height_amplitude_m: value(c0, 3, "height_amplitude_m", Range::Abs(MAX_LENGTH_M))?,
                height_omega_radps: rate(c0, 4, "height_omega_radps")?,
                height_phase_rad: angle(c1, 1, "height_phase_rad")?,
                switch_s: value(c1, 2, "switch_s", Range::Closed(0.0, MAX_DURATION_S))?,
                height_omega_factor: value(
                    c1,
                    3,
                    "height_omega_factor",
                    Range::Positive(MAX_FACTOR),
                )?,
            };
            reserved(c1, 4)?;
            (TrajectorySpec::HeightCircle(s), h.duration_s)
        }
        cmd::QB_TRACK_VERTICAL_CIRCLE => {
            let h = circle_head(item)?;
            let c = cont(item, conts, 0)?;
            let s = VerticalCircle {
                center_m: h.center_m,
                azimuth_rad: angle(c, 3, "azimuth_rad")?,
                radius_m: h.radius_m,
                omega_radps: h.omega_radps,
                phase_rad: h.phase_rad,
                yaw_rad: angle(c, 1, "yaw_rad")?,
                yaw_rate_radps: rate(c, 2, "yaw_rate_radps")?,
            };
            reserved(c, 4)?;
            (TrajectorySpec::VerticalCircle(s), h.duration_s)
        }
        cmd::QB_TRACK_LISSAJOUS => {
            let d = duration(item)?;
            let yaw_rad = angle(item, 2, "yaw_rad")?;
            let yaw_rate_radps = rate(item, 3, "yaw_rate_radps")?;
            reserved(item, 4)?;
            let center_m = position(item)?;
            let triple = |k: usize, name: &str, range: Range| -> Result<[f64; 3], ItemError> {
                let c = cont(item, conts, k)?;
                let mut v = [0.0; 3];
                for (i, (x, axis)) in v.iter_mut().zip(["x", "y", "z"]).enumerate() {
                    *x = value(c, 1 + i as u8, &format!("{name}[{axis}]"), range)?;
                }
                reserved(c, 4)?;
                Ok(v)
            };
            let s = Lissajous {
                center_m,
                amplitude_m: triple(0, "amplitude_m", Range::Abs(MAX_LENGTH_M))?,
                omega_radps: triple(1, "omega_radps", Range::Abs(MAX_RATE_RADPS))?,
                phase_rad: triple(2, "phase_rad", Range::Abs(MAX_ANGLE_RAD))?,
                yaw_rad,
                yaw_rate_radps,
            };
            (TrajectorySpec::Lissajous(s), d)
        }
        command => {
            return Err(ItemError::Unsupported {
                seq: item.seq,
                command,
            })
        }
    };
    Ok(TrackSpec {
        trajectory,
        duration_s,
    })
}

/// A track as its QB_TRACK_* item and continuations (the inverse of
/// [`parse_shape`]); seq numbers are left 0.
fn shape_items(track: &TrackSpec) -> Vec<Item> {
    let d = track.duration_s;
    let params = |p: [f64; 4]| raw(cmd::QB_PARAMS, p, None);
    match &track.trajectory {
        TrajectorySpec::Hold(s) => vec![raw(
            cmd::QB_TRACK_HOLD,
            [d, s.yaw_rad, 0.0, 0.0],
            Some(s.pos_m),
        )],
        TrajectorySpec::Circle(s) => vec![
            raw(
                cmd::QB_TRACK_CIRCLE,
                [d, s.radius_m, s.omega_radps, s.phase_rad],
                Some(s.center_m),
            ),
            params([s.yaw_rad, s.yaw_rate_radps, 0.0, 0.0]),
        ],
        TrajectorySpec::HeightCircle(s) => vec![
            raw(
                cmd::QB_TRACK_HEIGHT_CIRCLE,
                [d, s.radius_m, s.omega_radps, s.phase_rad],
                Some(s.center_m),
            ),
            params([
                s.yaw_rad,
                s.yaw_rate_radps,
                s.height_amplitude_m,
                s.height_omega_radps,
            ]),
            params([s.height_phase_rad, s.switch_s, s.height_omega_factor, 0.0]),
        ],
        TrajectorySpec::VerticalCircle(s) => vec![
            raw(
                cmd::QB_TRACK_VERTICAL_CIRCLE,
                [d, s.radius_m, s.omega_radps, s.phase_rad],
                Some(s.center_m),
            ),
            params([s.yaw_rad, s.yaw_rate_radps, s.azimuth_rad, 0.0]),
        ],
        TrajectorySpec::Lissajous(s) => {
            let [a, w, p] = [s.amplitude_m, s.omega_radps, s.phase_rad];
            vec![
                raw(
                    cmd::QB_TRACK_LISSAJOUS,
                    [d, s.yaw_rad, s.yaw_rate_radps, 0.0],
                    Some(s.center_m),
                ),
                params([a[0], a[1], a[2], 0.0]),
                params([w[0], w[1], w[2], 0.0]),
                params([p[0], p[1], p[2], 0.0]),
            ]
        }
    }
}
