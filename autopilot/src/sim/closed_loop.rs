//! One control tick, in the order of ARCHITECTURE.md:
//! sample → estimate → set-point → control → mix → the plant steps until the
//! next tick (the command held, zero-order hold), feeding the sensors it samples
//! to the estimator as they fall due.

use crate::config::Config;
use crate::control::{ControlOutput, Controller, VehicleState};
use crate::pilot::{Pilot, PilotOutput};
use mission::FlatOutput;
use sitl::{Plant, RigidBodyState, Sensors};

/// Seed of the sensor streams derived from a run's seed (the plant gets the seed
/// itself): `sitl::Stepper`'s own, so a two-process flight sees the same noise
/// as the in-process one.
pub use sitl::stepper::SENSOR_SEED_XOR;

/// Why a closed loop could not be built.
#[derive(Debug, thiserror::Error)]
pub enum SetupError {
    #[error("{0}")]
    Config(String),
}

/// What one control tick did (everything a log or a test needs).
#[derive(Debug, Clone, Copy)]
pub struct Tick {
    /// Simulation time at the start of the tick, µs.
    pub time_us: u64,
    /// Ground truth at the start of the tick.
    pub truth: RigidBodyState,
    /// The estimate the controller used (None before the first samples).
    pub estimate: Option<VehicleState>,
    /// The set-point of this tick.
    pub setpoint: FlatOutput,
    /// The controller's output (None when disarmed or when it failed).
    pub output: Option<ControlOutput>,
    /// The rotor force commands sent, N.
    pub rotor_cmd_n: [f64; 4],
    /// The controller failed and the level-recovery law flew this tick.
    pub recovery: bool,
    /// The mission phase of this tick, when a mission flies it (`sim::fly`).
    pub phase: Option<mission::Phase>,
}

/// Plant, sensors and the pilot in lockstep.
pub struct ClosedLoop {
    plant: Plant,
    sensors: Sensors,
    pilot: Pilot,
    steps_per_tick: u32,
    control_dt_s: f64,
}

impl ClosedLoop {
    /// A closed loop with the configured controller, plant seed and sensor seed.
    pub fn new(cfg: &Config, seed: u64) -> Result<Self, SetupError> {
        cfg.validate()
            .map_err(|e| SetupError::Config(e.to_string()))?;
        let plant =
            Plant::new(&cfg.sim, seed).map_err(|e| SetupError::Config(format!("sim.{e}")))?;
        let dt_us = plant.physics_dt_us();
        let sensors = Sensors::new(&cfg.sim.sensors, dt_us, seed ^ SENSOR_SEED_XOR)
            .map_err(|e| SetupError::Config(format!("sim.sensors.{e}")))?;
        let period_us = 1e6 / cfg.autopilot.control_rate_hz;
        let steps = period_us / dt_us as f64;
        if (steps - steps.round()).abs() > 1e-9 || steps.round() < 1.0 {
            return Err(SetupError::Config(format!(
                "autopilot.control_rate_hz: period {period_us} µs is not a whole number of physics steps of {dt_us} µs"
            )));
        }
        Ok(Self {
            plant,
            sensors,
            pilot: Pilot::new(&cfg.autopilot),
            steps_per_tick: steps.round() as u32,
            control_dt_s: steps.round() * dt_us as f64 * 1e-6,
        })
    }

    /// Puts the vehicle in `state` with every rotor at `rotor_force_n` (e.g. hover in
    /// the air for the paper's scenarios), and samples the sensors once there.
    pub fn start_at(&mut self, state: RigidBodyState, rotor_force_n: f64) {
        self.plant.set_state(state);
        self.plant.settle_actuators(&[rotor_force_n; 4]);
        self.pilot.reset();
        let frame = self.sensors.sample(&self.plant);
        self.feed(frame);
    }

    fn feed(&mut self, frame: sitl::SensorFrame) {
        if let Some(imu) = frame.imu {
            self.pilot
                .on_imu(imu.time_us, imu.gyro_radps, imu.accel_mps2);
        }
        if let Some(m) = frame.mocap {
            self.pilot.on_mocap(m.time_us, m.pos_m, m.vel_mps, m.rot);
        }
    }

    pub fn time_us(&self) -> u64 {
        self.plant.time_us()
    }

    pub fn plant(&self) -> &Plant {
        &self.plant
    }

    pub fn controller(&self) -> &dyn Controller {
        self.pilot.controller()
    }

    pub fn control_dt_s(&self) -> f64 {
        self.control_dt_s
    }

    /// Ticks where the controller failed and the recovery law flew.
    pub fn recovery_ticks(&self) -> u64 {
        self.pilot.recovery_ticks()
    }

    /// Clears the controller's integrators: the shell calls this while the
    /// vehicle sits on the floor, where no loop can act and any integrator would
    /// only wind up (PX4 does the same while its land detector says landed).
    pub fn reset_controller(&mut self) {
        self.pilot.reset_controller();
    }

    /// The current estimate.
    pub fn estimate(&self) -> Option<VehicleState> {
        self.pilot.estimate(self.plant.time_us())
    }

    /// The estimator's health now (motion capture fresh).
    pub fn healthy(&self) -> bool {
        self.pilot.healthy(self.plant.time_us())
    }

    /// One control period with set-point `sp`; motors off when `armed` is false.
    pub fn tick(&mut self, sp: &FlatOutput, armed: bool) -> Tick {
        let time_us = self.plant.time_us();
        let out = self.pilot.control(time_us, sp, armed, self.control_dt_s);
        self.step_with(time_us, sp, out)
    }

    /// One control period of the commander's blind descent (motion capture
    /// lost in flight), as the two-process loop flies it.
    pub fn tick_blind_descent(&mut self) -> Tick {
        let time_us = self.plant.time_us();
        let out = self.pilot.control_blind_descent(
            time_us,
            crate::commander::BLIND_DESCENT_MPS,
            self.control_dt_s,
        );
        let sp = out.estimate.map_or_else(
            || FlatOutput::hold(self.plant.state().pos_m, 0.0),
            |e| FlatOutput::hold(e.pos_m, 0.0),
        );
        self.step_with(time_us, &sp, out)
    }

    fn step_with(&mut self, time_us: u64, sp: &FlatOutput, out: PilotOutput) -> Tick {
        let truth = *self.plant.state();
        for _ in 0..self.steps_per_tick {
            self.plant.step(&out.rotor_cmd_n);
            let frame = self.sensors.sample(&self.plant);
            self.feed(frame);
        }
        Tick {
            time_us,
            truth,
            estimate: out.estimate,
            setpoint: *sp,
            output: out.output,
            rotor_cmd_n: out.rotor_cmd_n,
            recovery: out.recovery,
            phase: None,
        }
    }
}
