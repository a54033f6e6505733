//! Mission items: the MAVLink mission protocol's MISSION_ITEM_INT contents,
//! after the shell has converted the frame (x, y, z) into the world frame
//! (z up, metres), and their conversion to and from a [`crate::Sequence`]
//! and an Appendix B [`crate::Plan`]. Pure: no MAVLink types here (this crate
//! does not depend on `mavlink`); command numbers are MAV_CMD values.
//!
//! docs/mavlink.md documents every command accepted and each parameter of the
//! items in the MAV_CMD user range that carry the Appendix B shapes.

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
