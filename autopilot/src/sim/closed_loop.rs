//! One control tick, in the order of ARCHITECTURE.md:
//! sample → estimate → set-point → control → mix → the plant steps until the
//! next tick (the command held, zero-order hold), feeding the sensors it samples
//! to the estimator as they fall due.

use crate::config::Config;
use crate::control::{
    recovery, ControlOutput, Controller, ControllerKind, Lars, Rgtc, VehicleState,
};
use crate::estimator::Estimator;
use mission::FlatOutput;
use qball::{Airframe, Mixer};
use sitl::{Plant, RigidBodyState, Sensors};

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
}

/// Plant, sensors, estimator, controller and mixer in lockstep.
pub struct ClosedLoop {
    plant: Plant,
    sensors: Sensors,
    estimator: Estimator,
    controller: Box<dyn Controller>,
    mixer: Mixer,
    airframe: Airframe,
    steps_per_tick: u32,
    control_dt_s: f64,
    recovery_ticks: u64,
}

/// Builds the controller the configuration selects.
pub fn make_controller(cfg: &Config, kind: ControllerKind) -> Box<dyn Controller> {
    let a = &cfg.autopilot;
    match kind {
        ControllerKind::Lars => Box::new(Lars::new(a.lars, a.airframe)),
        ControllerKind::Rgtc => Box::new(Rgtc::new(a.rgtc, a.airframe)),
    }
}

impl ClosedLoop {
    /// A closed loop with the configured controller, plant seed and sensor seed.
    pub fn new(cfg: &Config, seed: u64) -> Result<Self, SetupError> {
        cfg.validate()
            .map_err(|e| SetupError::Config(e.to_string()))?;
        let plant =
            Plant::new(&cfg.sim, seed).map_err(|e| SetupError::Config(format!("sim.{e}")))?;
        let dt_us = plant.physics_dt_us();
        // Independent streams for the plant (gusts) and the sensors, from one seed.
        let sensors = Sensors::new(&cfg.sim.sensors, dt_us, seed ^ 0x5eed_5e45_0000_0001)
            .map_err(|e| SetupError::Config(format!("sim.sensors.{e}")))?;
        let period_us = 1e6 / cfg.autopilot.control_rate_hz;
        let steps = period_us / dt_us as f64;
        if (steps - steps.round()).abs() > 1e-9 || steps.round() < 1.0 {
            return Err(SetupError::Config(format!(
                "autopilot.control_rate_hz: period {period_us} µs is not a whole number of physics steps of {dt_us} µs"
            )));
        }
        let a = &cfg.autopilot;
        Ok(Self {
            plant,
            sensors,
            estimator: Estimator::new(a.estimator),
            controller: make_controller(cfg, a.controller),
            mixer: Mixer::new(a.airframe.arm_m, a.airframe.yaw_coeff_m),
            airframe: a.airframe,
            steps_per_tick: steps.round() as u32,
            control_dt_s: steps.round() * dt_us as f64 * 1e-6,
            recovery_ticks: 0,
        })
    }

    /// Puts the vehicle in `state` with every rotor at `rotor_force_n` (e.g. hover in
    /// the air for the paper's scenarios), and samples the sensors once there.
    pub fn start_at(&mut self, state: RigidBodyState, rotor_force_n: f64) {
        self.plant.set_state(state);
        self.plant.settle_actuators(&[rotor_force_n; 4]);
        self.estimator.reset();
        self.controller.reset();
        // Prime the estimator with a sample at the start time.
        let frame = self.sensors.sample(&self.plant);
        self.feed(frame);
    }

    fn feed(&mut self, frame: sitl::SensorFrame) {
        if let Some(imu) = frame.imu {
            self.estimator
                .on_imu(imu.time_us, imu.gyro_radps, imu.accel_mps2);
        }
        if let Some(m) = frame.mocap {
            self.estimator
                .on_mocap(m.time_us, m.pos_m, Some(m.vel_mps), m.rot);
        }
    }

    pub fn time_us(&self) -> u64 {
        self.plant.time_us()
    }

    pub fn plant(&self) -> &Plant {
        &self.plant
    }

    pub fn controller(&self) -> &dyn Controller {
        self.controller.as_ref()
    }

    pub fn control_dt_s(&self) -> f64 {
        self.control_dt_s
    }

    /// Ticks where the controller failed and the recovery law flew.
    pub fn recovery_ticks(&self) -> u64 {
        self.recovery_ticks
    }

    /// Clears the controller's integrators: the shell calls this while the
    /// vehicle sits on the floor, where no loop can act and any integrator would
    /// only wind up (PX4 does the same while its land detector says landed).
    pub fn reset_controller(&mut self) {
        self.controller.reset();
    }

    /// The current estimate.
    pub fn estimate(&self) -> Option<VehicleState> {
        self.estimator.state(self.plant.time_us())
    }

    /// One control period with set-point `sp`; motors off when `armed` is false.
    pub fn tick(&mut self, sp: &FlatOutput, armed: bool) -> Tick {
        let time_us = self.plant.time_us();
        let truth = *self.plant.state();
        let estimate = self.estimator.state(time_us);
        let mut output = None;
        let mut recovery = false;
        let rotor_cmd_n = match (armed, estimate) {
            (true, Some(state)) => {
                let wrench = match self.controller.update(&state, sp, self.control_dt_s) {
                    Ok(out) => {
                        output = Some(out);
                        out.wrench
                    }
                    Err(_) => {
                        recovery = true;
                        self.recovery_ticks += 1;
                        recovery::level_wrench(&state, &self.airframe)
                    }
                };
                let alloc = self.mixer.allocate(&wrench, self.airframe.rotor_max_n);
                self.controller.on_allocation(&alloc);
                alloc.forces_n
            }
            _ => [0.0; 4],
        };
        for _ in 0..self.steps_per_tick {
            self.plant.step(&rotor_cmd_n);
            let frame = self.sensors.sample(&self.plant);
            self.feed(frame);
        }
        Tick {
            time_us,
            truth,
            estimate,
            setpoint: *sp,
            output,
            rotor_cmd_n,
            recovery,
        }
    }
}
