//! The in-process closed loop: plant, sensors, estimator, controller and mixer
//! stepped in lockstep in one process, with no sockets. It is what `autopilot
//! repro` and `autopilot fly-inprocess` run, and what the two-process SITL must
//! reproduce.

pub mod closed_loop;
pub mod fly;
pub mod repro;

pub use closed_loop::{ClosedLoop, SetupError, Tick};
