//! The `sitl` process around the pure library: command line, the project's
//! configuration file, the MAVLink lockstep server and the truth log.

pub mod cli;
pub mod file_config;
pub mod serve;
pub mod truth_log;
