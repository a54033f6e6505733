//! The MAVLink 2 frame scanner: finds CRC-valid frames in a byte buffer so the
//! link can count, and resynchronise past, what it skips.

use mavlink::consts::{v2, CHECKSUM_SIZE, STX_SIZE};
use mavlink::dialects::common::MavMessage;
use mavlink::{MavHeader, Message, MAV_STX_V2};

/// Outcome of looking at the bytes after a frame marker.
pub(super) enum Candidate {
    /// Not enough bytes yet to decide.
    Incomplete,
    /// Cannot be a valid frame: skip the marker byte and rescan.
    Bad,
    /// CRC-valid frame of `len` bytes.
    Valid {
        len: usize,
        msg_id: u32,
        header: MavHeader,
        payload: (usize, usize),
    },
}

/// Checks a MAVLink 2 frame candidate starting at `c[0] == 0xFD`.
pub(super) fn check_candidate(c: &[u8]) -> Candidate {
    if c.len() < STX_SIZE + v2::MIN_HEADER_SIZE {
        return Candidate::Incomplete;
    }
    let iflags = c[v2::INCOMPAT_FLAGS_OFFSET];
    if iflags & !v2::SUPPORTED_IFLAGS != 0 {
        return Candidate::Bad;
    }
    let sysid32 = iflags & v2::IFLAG_SYSID32 != 0;
    let header_len = v2::MIN_HEADER_SIZE
        + if sysid32 {
            v2::SYSID32_EXTRA_HEADER_SIZE
        } else {
            0
        };
    let sig_len = if iflags & v2::IFLAG_SIGNED != 0 {
        v2::SIGNATURE_SIZE
    } else {
        0
    };
    let payload_len = usize::from(c[1]);
    let cks = STX_SIZE + header_len + payload_len;
    let len = cks + CHECKSUM_SIZE + sig_len;
    if c.len() < len {
        return Candidate::Incomplete;
    }
    let (system_id, component_id, id_at) = if sysid32 {
        (u32::from_le_bytes([c[5], c[6], c[7], c[8]]), c[9], 10)
    } else {
        (u32::from(c[5]), c[6], 7)
    };
    let msg_id = u32::from_le_bytes([c[id_at], c[id_at + 1], c[id_at + 2], 0]);
    let crc = mavlink::calculate_crc(&c[STX_SIZE..cks], MavMessage::extra_crc(msg_id));
    if crc != u16::from_le_bytes([c[cks], c[cks + 1]]) {
        return Candidate::Bad;
    }
    Candidate::Valid {
        len,
        msg_id,
        header: MavHeader {
            system_id,
            component_id,
            sequence: c[4],
        },
        payload: (STX_SIZE + header_len, cks),
    }
}

/// Position of the first MAVLink 2 marker in `b`.
#[inline]
pub(super) fn find_marker(b: &[u8]) -> Option<usize> {
    b.iter().position(|&x| x == MAV_STX_V2)
}
