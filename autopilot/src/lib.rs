//! The autopilot's pure core: controllers (LARS, RGTC), estimator, and the
//! in-process closed loop that reproduces the paper's tables. The MAVLink shell
//! lives beside it in the binary.

pub mod analysis;
pub mod battery;
pub mod commander;
pub mod config;
pub mod control;
pub mod estimator;
pub mod flight;
pub mod modes;
pub mod params;
pub mod pilot;
pub mod sim;
