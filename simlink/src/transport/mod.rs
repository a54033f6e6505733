//! A blocking MAVLink 2 byte stream over TCP or a Unix socket, as PX4's
//! simulator interface uses in lockstep (the sim is the server, the autopilot
//! connects).
//!
//! Sending uses the mavlink crate's framing (`write_v2_msg`) into a `BufWriter`,
//! so a step's messages leave in one syscall at [`Link::flush`]. Receiving uses
//! our own frame scanner over a fixed 16 KiB buffer: it has to *count* what it
//! skips (`rx_dropped`, `rx_skipped_bytes`), which the crate's reader does
//! silently, and it re-synchronises on the next valid frame instead of waiting
//! for the bytes a corrupted length field promised (which, in lockstep, would
//! deadlock). CRCs are checked with the crate's `calculate_crc` and the
//! dialect's CRC_EXTRA; payloads are parsed by the dialect. Neither path
//! allocates after construction.

mod endpoint;
mod framer;
mod link;
mod rtt;
mod stream;
mod wait;

pub use endpoint::{Endpoint, EndpointParseError};
pub use link::{Link, LinkError, LinkStats};
pub use rtt::{measure_round_trip, measure_round_trip_with};
pub use stream::Listener;
pub use wait::{WaitStats, LOCKSTEP_SPIN};

#[cfg(test)]
mod tests;
