//! The simulated Quanser Qball (the "plant") for the reproduction of Satici,
//! Poonawala & Spong, "Robust Optimal Control of Quadrotor UAVs" (IEEE Access 2013).
//!
//! Functional core: plain structs stepped by (state, input, dt); no I/O, clocks,
//! threads or global state. Every random source is a seeded ChaCha8 stream, so the
//! same seed and inputs give bit-identical output. SI units, world frame z-up,
//! body frame z along the nominal thrust (as in the paper).
//!
//! * [`rigid_body`]: equations (5) and the RK4 integrator;
//! * [`actual_model`]: the "actual" vehicle (28)-(29), corrected;
//! * [`actuator`]: lead compensator (27), motor saturation, rotor lag (26b);
//! * [`ground`]: the floor at z = 0;
//! * [`disturbance`]: constant wind and Gauss-Markov gusts;
//! * [`sensors`]: motion capture (Table 3, section V) and IMU;
//! * [`faults`]: fault injection for failsafe tests (mocap dropout, latency and
//!   loss, truth loss, a weakened rotor), all off by default;
//! * [`plant`]: the [`Plant`] facade the closed-loop runner uses;
//! * [`stepper`]: plant + sensors in IMU-period lockstep steps (the HIL link's unit);
//! * [`link_config`]: the `[link]` table (where the simulator listens).
//!
//! Rotor layout and spin signs come from `qball::mixer` (never redefined here).

pub mod actual_model;
pub mod actuator;
pub mod checks;
pub mod config;
pub mod disturbance;
pub mod faults;
pub mod ground;
pub mod link_config;
pub mod plant;
pub mod rigid_body;
pub mod sensors;
pub mod stepper;

pub use actual_model::{ActualModel, BodyWrench, RotorGeometry};
pub use actuator::{ActuatorConfig, ActuatorState, Actuators};
pub use config::{ConfigError, PlantConfig, SimConfig};
pub use disturbance::{Disturbance, DisturbanceConfig};
pub use faults::{FaultConfig, MocapChannel, MocapFaultStats, WeakRotor};
pub use ground::{GroundConfig, GroundContact};
pub use link_config::LinkConfig;
pub use plant::Plant;
pub use rigid_body::{MassProperties, RigidBodyState};
pub use sensors::{ImuSample, MocapAttitude, MocapSample, SensorConfig, SensorFrame, Sensors};
pub use stepper::{StepOutput, Stepper};
