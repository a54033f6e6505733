//! The simulator link shared by the `sitl` (simulated vehicle) and `autopilot`
//! processes: the one place where the paper's frames meet MAVLink's.
//!
//! * [`frames`]: paper world (x N, y W, z Up) / body (x fwd, y left, z up)
//!   ↔ NED / FRD, quaternions, headings, geodetic origin.
//! * [`hil`]: typed HIL messages in our frames ↔ `mavlink::common::MavMessage`
//!   (HIL_SENSOR, ODOMETRY, HIL_STATE_QUATERNION, HIL_ACTUATOR_CONTROLS,
//!   HEARTBEAT), lockstep as PX4's simulators do it.
//! * [`transport`]: blocking MAVLink 2 stream over TCP or a Unix socket.
//! * [`csvlog`]: flight logs that numpy reads back bit-exact.
//!
//! The MAVLink dialect is re-exported as [`mavlink`] so both processes use the
//! same crate version and feature set (incl. MAVLink 2 extension fields).

pub mod csvlog;
pub mod frames;
pub mod hil;
pub mod transport;

pub use mavlink;
/// The MAVLink `common` dialect (in mavlink 0.21 it lives at
/// `mavlink::dialects::common`, not `mavlink::common`).
pub use mavlink::dialects::common;
pub use mavlink::dialects::common::MavMessage;
pub use qball::{Mat3, Vec3};

pub use csvlog::CsvLog;
pub use frames::GeoOrigin;
pub use hil::{
    decode, decode_truth_position, encode_actuators, encode_heartbeat, encode_imu, encode_mocap,
    encode_truth, encode_truth_position, ActuatorMsg, HilError, HilMsg, ImuMsg, MocapMsg, TruthMsg,
    SCALING_DOC,
};
pub use transport::{Endpoint, Link, LinkError, LinkStats, Listener};
