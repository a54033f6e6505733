//! The simulator's lockstep unit: plant + sensors advanced one IMU period at a
//! time, the shape a HIL link needs (one actuator command in, one batch of
//! samples out).
//!
//! Pure like the rest of the library: no I/O, no clock. The `sitl` process wraps
//! it in the MAVLink lockstep protocol; a test can drive it directly.
//!
//! The link faults of `[sim.faults]` act here: the mocap samples pass through a
//! [`MocapChannel`] (loss, latency, dropout) at every physics instant, and each
//! step draws whether its truth message is lost (`truth_delivered`). The IMU
//! sample is never lost (see [`crate::faults`]).

use qball::{Vec3, GRAVITY_MPS2};

use crate::config::{ConfigError, SimConfig};
use crate::faults::{FaultConfig, Loss, MocapChannel, MocapFaultStats, TRUTH_LOSS_STREAM};
use crate::plant::Plant;
use crate::rigid_body::RigidBodyState;
use crate::sensors::{ImuSample, MocapSample, Sensors};

/// XOR applied to the run's seed for the sensors' streams; the plant (gusts) gets
/// the seed itself. The same derivation as the in-process runner
/// (`autopilot::sim::closed_loop`), so one seed means the same noise in both.
pub const SENSOR_SEED_XOR: u64 = 0x5eed_5e45_0000_0001;

/// What one lockstep step produced.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepOutput {
    /// Simulation time at the end of the step, µs (= `imu.time_us`).
    pub time_us: u64,
    /// The IMU sample that ended the step.
    pub imu: ImuSample,
    /// The latest motion-capture sample delivered during the step, if any, after
    /// the mocap faults (loss, latency, dropout); its `time_us` is the measurement
    /// time, earlier than `time_us` when there is latency.
    pub mocap: Option<MocapSample>,
    /// True body state at `time_us` (world z-up, body z along thrust).
    pub truth: RigidBodyState,
    /// False when the link loses this step's truth message
    /// (`faults.truth_loss_prob`); `truth` itself is always the true state.
    pub truth_delivered: bool,
    /// True specific force R^T (a + g e3), body frame, m/s² (no noise).
    pub accel_mps2: Vec3,
    /// True rotor forces f_i, N.
    pub rotor_forces_n: [f64; 4],
    /// Resting on the floor.
    pub on_ground: bool,
}

/// Plant and sensors stepped in IMU periods.
#[derive(Debug, Clone)]
pub struct Stepper {
    plant: Plant,
    sensors: Sensors,
    faults: FaultConfig,
    mocap_channel: MocapChannel,
    truth_loss: Loss,
    truth_lost: u64,
    imu_period_us: u64,
    /// The last IMU sample handed out (returned again if `start` is called twice
    /// at the same instant, where the sensors have nothing new).
    last_imu: Option<ImuSample>,
}

impl Stepper {
    /// Validates `cfg`; vehicle at rest on the floor at the origin, t = 0.
    /// Same seed derivation as the in-process runner: plant gets `seed`, sensors
    /// get `seed ^ 0x5eed_5e45_0000_0001`; the fault losses use streams 3 and 4
    /// of the sensors' seed (the noise uses 1 and 2).
    pub fn new(cfg: &SimConfig, seed: u64) -> Result<Stepper, ConfigError> {
        let plant = Plant::new(cfg, seed)?;
        let sensor_seed = seed ^ SENSOR_SEED_XOR;
        let sensors = Sensors::new(&cfg.sensors, plant.physics_dt_us(), sensor_seed)?;
        let imu_period_us = sensors.imu_period_us();
        Ok(Stepper {
            plant,
            sensors,
            faults: cfg.faults,
            mocap_channel: MocapChannel::new(&cfg.faults, sensor_seed),
            truth_loss: Loss::new(cfg.faults.truth_loss_prob, sensor_seed, TRUTH_LOSS_STREAM),
            truth_lost: 0,
            imu_period_us,
            last_imu: None,
        })
    }

    /// Puts the vehicle at rest at `pos_m` with heading `yaw_rad` (rotation about
    /// world z), level, rotors stopped. With the floor enabled, z ≤ 0 means on the
    /// floor (z = 0). Call before [`Stepper::start`].
    pub fn place(&mut self, pos_m: Vec3, yaw_rad: f64) {
        self.plant.set_state(RigidBodyState {
            pos_m,
            vel_mps: Vec3::zeros(),
            rot: qball::so3::exp(&Vec3::new(0.0, 0.0, yaw_rad)),
            rate_radps: Vec3::zeros(),
        });
    }

    /// Puts the vehicle in `state` (e.g. hovering in the air, the paper's
    /// scenarios) with every rotor settled at `rotor_force_n`, N, and returns
    /// the samples there, as [`Stepper::start`].
    pub fn start_at(&mut self, state: RigidBodyState, rotor_force_n: f64) -> StepOutput {
        self.plant.set_state(state);
        self.plant.settle_actuators(&[rotor_force_n; 4]);
        self.start()
    }

    /// The samples at the current time (t = 0 for a fresh stepper): the IMU and,
    /// since it is due at every multiple of its period, the mocap.
    pub fn start(&mut self) -> StepOutput {
        let frame = self.sensors.sample(&self.plant);
        let mocap = self.mocap_channel.pass(self.plant.time_us(), frame.mocap);
        let imu = match (frame.imu, self.last_imu) {
            (Some(i), _) => i,
            (None, Some(prev)) => prev,
            // Not due now (only when not started at a multiple of the IMU period,
            // which `Plant` never does): the exact value, stamped now.
            (None, None) => ImuSample {
                time_us: self.plant.time_us(),
                gyro_radps: self.plant.state().rate_radps,
                accel_mps2: self.specific_force(),
            },
        };
        self.output(imu, mocap)
    }

    /// Physics steps with `rotor_cmd_n` (N) held until the next IMU sample falls
    /// due (one IMU period); returns that sample and the latest mocap sample
    /// delivered in the interval. Non-finite commands are treated as 0 by the plant.
    pub fn advance(&mut self, rotor_cmd_n: &[f64; 4]) -> StepOutput {
        let mut mocap = None;
        loop {
            self.plant.step(rotor_cmd_n);
            let frame = self.sensors.sample(&self.plant);
            if let Some(m) = self.mocap_channel.pass(self.plant.time_us(), frame.mocap) {
                mocap = Some(m);
            }
            if let Some(imu) = frame.imu {
                return self.output(imu, mocap);
            }
        }
    }

    /// IMU period = lockstep period, µs.
    pub fn imu_period_us(&self) -> u64 {
        self.imu_period_us
    }

    /// Simulation time, µs.
    pub fn time_us(&self) -> u64 {
        self.plant.time_us()
    }

    /// The plant (true state, forces, contact).
    pub fn plant(&self) -> &Plant {
        &self.plant
    }

    /// The configured faults (`[sim.faults]`).
    pub fn faults(&self) -> &FaultConfig {
        &self.faults
    }

    /// What the mocap faults did so far (lost, dropped out, delivered).
    pub fn mocap_fault_stats(&self) -> MocapFaultStats {
        self.mocap_channel.stats()
    }

    /// Truth messages lost so far (`faults.truth_loss_prob`).
    pub fn truth_lost(&self) -> u64 {
        self.truth_lost
    }

    fn specific_force(&self) -> Vec3 {
        let mut a = self.plant.accel_mps2();
        a.z += GRAVITY_MPS2;
        self.plant.state().rot.transpose() * a
    }

    fn output(&mut self, imu: ImuSample, mocap: Option<MocapSample>) -> StepOutput {
        self.last_imu = Some(imu);
        let truth_delivered = !self.truth_loss.lost();
        if !truth_delivered {
            self.truth_lost += 1;
        }
        StepOutput {
            time_us: self.plant.time_us(),
            imu,
            mocap,
            truth: *self.plant.state(),
            truth_delivered,
            accel_mps2: self.specific_force(),
            rotor_forces_n: self.plant.rotor_forces_n(),
            on_ground: self.plant.on_ground(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn advance_moves_time_by_one_imu_period_and_mocap_every_fifth() {
        let cfg = SimConfig::default();
        let mut s = Stepper::new(&cfg, 1).unwrap();
        assert_eq!(s.imu_period_us(), 2_000);
        let first = s.start();
        assert_eq!((first.time_us, first.imu.time_us), (0, 0));
        assert_eq!(first.mocap.map(|m| m.time_us), Some(0));
        let hover = cfg.actual.true_mass_kg * GRAVITY_MPS2 / 4.0;
        for k in 1..=100u64 {
            let out = s.advance(&[hover; 4]);
            assert_eq!(out.time_us, k * 2_000);
            assert_eq!(out.imu.time_us, out.time_us);
            assert_eq!(out.mocap.is_some(), k % 5 == 0, "step {k}");
            if let Some(m) = out.mocap {
                assert_eq!(m.time_us, out.time_us);
            }
        }
        assert_eq!(s.time_us(), 200_000);
    }

    #[test]
    fn same_seed_same_outputs_different_seed_different() {
        let cfg = SimConfig::default();
        let run = |seed| {
            let mut s = Stepper::new(&cfg, seed).unwrap();
            s.place(Vec3::new(0.5, -0.25, 0.0), 0.3);
            let mut out = vec![s.start()];
            for k in 0..200 {
                let f = if k < 20 { 0.0 } else { 3.9 };
                out.push(s.advance(&[f, f * 1.01, f, f * 0.99]));
            }
            out
        };
        let (a, b, c) = (run(7), run(7), run(8));
        assert_eq!(a, b);
        assert_ne!(a, c);
    }

    #[test]
    fn place_puts_the_vehicle_on_the_floor_with_the_heading() {
        let mut cfg = SimConfig::default();
        cfg.sensors.noise = false;
        let mut s = Stepper::new(&cfg, 0).unwrap();
        s.place(Vec3::new(1.0, 2.0, 0.0), std::f64::consts::FRAC_PI_2);
        let out = s.start();
        assert!(out.on_ground);
        assert_eq!(out.truth.pos_m, Vec3::new(1.0, 2.0, 0.0));
        // Body x points along world y.
        let bx = out.truth.rot.column(0);
        assert!((bx[1] - 1.0).abs() < 1e-12 && bx[0].abs() < 1e-12);
        // At rest: specific force +g along body z, and the exact IMU agrees.
        assert!((out.accel_mps2 - Vec3::new(0.0, 0.0, GRAVITY_MPS2)).norm() < 1e-12);
        assert!((out.imu.accel_mps2 - out.accel_mps2).norm() < 1e-12);
        let next = s.advance(&[0.0; 4]);
        assert!(next.on_ground);
        assert_eq!(next.rotor_forces_n, [0.0; 4]);
        // start() twice at the same instant returns the same IMU sample.
        let mut s = Stepper::new(&cfg, 0).unwrap();
        let a = s.start();
        let b = s.start();
        assert_eq!(a.imu, b.imu);
    }
}
