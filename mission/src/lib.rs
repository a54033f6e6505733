//! Trajectories (flat outputs with analytic derivatives) and the Appendix B
//! mission plans of Satici, Poonawala & Spong, "Robust Optimal Control of
//! Quadrotor UAVs" (IEEE Access 2013). Knows nothing of MAVLink, sockets or
//! the plant: a pure library with no clocks, no randomness and no I/O other
//! than reading a mission file it is given.
//!
//! Conventions: world frame z up (the paper's), SI units, unit suffixes on
//! names (`_m`, `_mps`, `_s`, `_rad`, `_radps`). Heights are absolute world z.
//!
//! Layers, bottom up:
//! - [`flat`]: [`FlatOutput`] (p, ṗ, p̈, p⃛, p⁗, ψ, ψ̇, ψ̈) and the
//!   [`Trajectory`] trait (`sample(t_s)`, t since the trajectory start).
//! - [`trajectory`]: closed-form shapes — [`Hold`] (Table 6 (i)), [`Circle`]
//!   (eq. (30), Table 6 (ii)), [`HeightCircle`], [`VerticalCircle`],
//!   [`Lissajous`] (Appendix B (i)–(iii)) — and the file-facing union
//!   [`TrajectorySpec`].
//! - [`transfer`]: [`Transfer`], a quintic per axis and in heading matching
//!   position, velocity and acceleration at both ends (C² joins), with a
//!   duration given or chosen from speed/acceleration limits.
//! - [`legs`]: the leg specs ([`TakeoffSpec`], [`TransferSpec`],
//!   [`TrackSpec`], [`LandSpec`]), [`Phase`] and [`VehicleObs`] (a leaf).
//! - [`plan`]: the Appendix B mission as data ([`Plan`]: takeoff, transfer,
//!   track, land).
//! - [`sequence`]: a mission as legs ([`Sequence`]: an Appendix B plan, an
//!   uploaded item list or a mode) and [`sequence::SequenceRunner`], the pure
//!   state machine flying one from [`VehicleObs`].
//! - [`items`]: MAVLink mission items to a sequence and back.
//! - [`file`](mod@file): TOML mission files ([`MissionFile`]) and the six shipped
//!   missions ([`shipped_missions`]).
//! - [`validate`]: [`PlanError`], naming the bad key as in a mission file.

pub mod file;
pub mod flat;
pub mod formats;
pub mod items;
pub mod items_file;
pub mod legs;
pub mod plan;
pub mod sequence;
pub mod trajectory;
pub mod transfer;
pub mod validate;

pub use file::{shipped_missions, Mission, MissionFile, MissionFileError};
pub use flat::{FlatOutput, Trajectory};
pub use items::{Item, ItemError};
pub use items_file::ItemsFile;
pub use legs::{LandSpec, Phase, TakeoffSpec, TrackSpec, TransferMode, TransferSpec, VehicleObs};
pub use plan::Plan;
pub use sequence::{Leg, Sequence, SequenceCommand, SequenceRunner};
pub use trajectory::{Circle, HeightCircle, Hold, Lissajous, TrajectorySpec, VerticalCircle};
pub use transfer::{Transfer, TransferLimits};
pub use validate::PlanError;
