//! Trajectories (flat outputs with analytic derivatives) and the Appendix B
//! mission plans. Knows nothing of MAVLink, sockets or the plant.
pub mod flat;
pub mod trajectory;
pub mod transfer;
pub mod validate;

pub use flat::{FlatOutput, Trajectory};
pub use trajectory::{Circle, HeightCircle, Hold, Lissajous, TrajectorySpec, VerticalCircle};
pub use transfer::{Transfer, TransferLimits};
pub use validate::PlanError;
pub mod plan;
pub mod runner;

pub use plan::{LandSpec, Phase, Plan, TakeoffSpec, TrackSpec, TransferMode, TransferSpec};
pub use runner::{MissionCommand, MissionRunner, VehicleObs};
pub mod file;

pub use file::{shipped_missions, MissionFile, MissionFileError};
