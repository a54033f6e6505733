//! The Quanser Qball-X4 airframe as both the plant and the controller see it.
//!
//! Frames: the paper's world frame is z-up (x, y horizontal), the body frame has z
//! along the nominal thrust. Units are SI everywhere. Nothing here knows MAVLink.
//!
//! This crate holds the one definition of what the simulator and the autopilot
//! must agree on: the rotor layout and spin directions of the mixer (6), the
//! nominal parameters (26) and the rotation helpers.

pub mod airframe;
pub mod geo;
pub mod mixer;
pub mod so3;

pub use airframe::Airframe;
pub use mixer::{Mixer, Wrench};
pub use so3::wrap_pi;

/// Standard gravity, m/s². The paper does not give g; this is the conventional value.
pub const GRAVITY_MPS2: f64 = 9.81;

/// 3-vector of f64 (z-up world or body, as the name of the variable says).
pub type Vec3 = nalgebra::Vector3<f64>;
/// 3×3 matrix of f64.
pub type Mat3 = nalgebra::Matrix3<f64>;
