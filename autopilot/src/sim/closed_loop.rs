//! One control tick, in the order of ARCHITECTURE.md:
//! sample → estimate → set-point → control → mix → the plant steps until the
//! next tick (the command held, zero-order hold), feeding the sensors it samples
//! to the estimator as they fall due.

use crate::config::Config;
use crate::control::{ControlOutput, Controller, VehicleState};
use crate::pilot::{Pilot, PilotOutput};
use mission::FlatOutput;
use sitl::{Plant, RigidBodyState, StepOutput, Stepper};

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

/// The simulator's lockstep unit (`sitl::Stepper`: plant, sensors and the link
/// faults of `[sim.faults]`) and the pilot, with the transport taken out: the
/// same samples, in the same order, that `sitl` sends over the link.
pub struct ClosedLoop {
    stepper: Stepper,
    pilot: Pilot,
    imu_per_tick: u32,
    control_dt_s: f64,
}

impl ClosedLoop {
    /// A closed loop with the configured controller, plant seed and sensor seed.
    pub fn new(cfg: &Config, seed: u64) -> Result<Self, SetupError> {
        cfg.validate()
            .map_err(|e| SetupError::Config(e.to_string()))?;
        let stepper =
            Stepper::new(&cfg.sim, seed).map_err(|e| SetupError::Config(format!("sim.{e}")))?;
        let imu_us = stepper.imu_period_us();
        let period_us = 1e6 / cfg.autopilot.control_rate_hz;
        let ticks = period_us / imu_us as f64;
        if (ticks - ticks.round()).abs() > 1e-9 || ticks.round() < 1.0 {
            return Err(SetupError::Config(format!(
                "autopilot.control_rate_hz: period {period_us} µs is not a whole number of IMU periods of {imu_us} µs (sim.sensors.imu_rate_hz)"
            )));
        }
        Ok(Self {
            stepper,
            pilot: Pilot::new(&cfg.autopilot),
            imu_per_tick: ticks.round() as u32,
            control_dt_s: ticks.round() * imu_us as f64 * 1e-6,
        })
    }

    /// Puts the vehicle in `state` with every rotor at `rotor_force_n` (e.g. hover in
    /// the air for the paper's scenarios), and samples the sensors once there.
    pub fn start_at(&mut self, state: RigidBodyState, rotor_force_n: f64) {
        self.pilot.reset();
        let out = self.stepper.start_at(state, rotor_force_n);
        self.feed(&out);
    }

    /// One lockstep step's samples: the IMU sample that ends the step, then
    /// the motion capture if one was delivered. At a shared instant the gyro
    /// first propagates the attitude to it and the fresh fix then replaces it
    /// (the order the paper's tables were reproduced with). The two-process
    /// loop receives the fix first (sitl sends the IMU sample last, to close
    /// the batch); at a shared instant that skips the propagation and moves
    /// the noisy rows of Tables 4-5 in their third digit (e.g. LARS S σz
    /// 7.4531 → 7.4722 mm), which is why this order is kept here.
    fn feed(&mut self, out: &StepOutput) {
        self.pilot
            .on_imu(out.imu.time_us, out.imu.gyro_radps, out.imu.accel_mps2);
        if let Some(m) = out.mocap {
            self.pilot.on_mocap(m.time_us, m.pos_m, m.vel_mps, m.rot);
        }
    }

    pub fn time_us(&self) -> u64 {
        self.stepper.time_us()
    }

    pub fn plant(&self) -> &Plant {
        self.stepper.plant()
    }

    /// What the link faults did so far (mocap lost, dropped out, delivered).
    pub fn mocap_fault_stats(&self) -> sitl::faults::MocapFaultStats {
        self.stepper.mocap_fault_stats()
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
        self.pilot.estimate(self.stepper.time_us())
    }

    /// The estimator's health now (motion capture fresh).
    pub fn healthy(&self) -> bool {
        self.pilot.healthy(self.stepper.time_us())
    }

    /// One control period with set-point `sp`; motors off when `armed` is false.
    pub fn tick(&mut self, sp: &FlatOutput, armed: bool) -> Tick {
        let time_us = self.stepper.time_us();
        let out = self.pilot.control(time_us, sp, armed, self.control_dt_s);
        self.step_with(time_us, sp, out)
    }

    /// One control period of the commander's blind descent (motion capture
    /// lost in flight), as the two-process loop flies it.
    pub fn tick_blind_descent(&mut self) -> Tick {
        let time_us = self.stepper.time_us();
        let out = self.pilot.control_blind_descent(
            time_us,
            crate::commander::BLIND_DESCENT_MPS,
            self.control_dt_s,
        );
        let sp = out.estimate.map_or_else(
            || FlatOutput::hold(self.stepper.plant().state().pos_m, 0.0),
            |e| FlatOutput::hold(e.pos_m, 0.0),
        );
        self.step_with(time_us, &sp, out)
    }

    fn step_with(&mut self, time_us: u64, sp: &FlatOutput, out: PilotOutput) -> Tick {
        let truth = *self.stepper.plant().state();
        for _ in 0..self.imu_per_tick {
            let step = self.stepper.advance(&out.rotor_cmd_n);
            self.feed(&step);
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
