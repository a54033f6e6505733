//! Trajectories (flat outputs with analytic derivatives) and the Appendix B
//! mission plans. Knows nothing of MAVLink, sockets or the plant.

pub mod flat;

pub use flat::{FlatOutput, Trajectory};
