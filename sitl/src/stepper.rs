//! The simulator's lockstep unit: plant + sensors advanced one IMU period at a
//! time, the shape a HIL link needs (one actuator command in, one batch of
//! samples out).
//!
//! Pure like the rest of the library: no I/O, no clock. The `sitl` process wraps
//! it in the MAVLink lockstep protocol; a test can drive it directly.

use qball::{Vec3, GRAVITY_MPS2};

use crate::config::{ConfigError, SimConfig};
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
    /// The latest motion-capture sample that fell due during the step, if any.
    pub mocap: Option<MocapSample>,
    /// True body state at `time_us` (world z-up, body z along thrust).
    pub truth: RigidBodyState,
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
    imu_period_us: u64,
    /// The last IMU sample handed out (returned again if `start` is called twice
    /// at the same instant, where the sensors have nothing new).
    last_imu: Option<ImuSample>,
}

impl Stepper {
    /// Validates `cfg`; vehicle at rest on the floor at the origin, t = 0.
    /// Same seed derivation as the in-process runner: plant gets `seed`, sensors
    /// get `seed ^ 0x5eed_5e45_0000_0001`.
    pub fn new(cfg: &SimConfig, seed: u64) -> Result<Stepper, ConfigError> {
        let plant = Plant::new(cfg, seed)?;
        let sensors = Sensors::new(&cfg.sensors, plant.physics_dt_us(), seed ^ SENSOR_SEED_XOR)?;
        let imu_period_us = sensors.imu_period_us();
        Ok(Stepper {
            plant,
            sensors,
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

    /// The samples at the current time (t = 0 for a fresh stepper): the IMU and,
    /// since it is due at every multiple of its period, the mocap.
    pub fn start(&mut self) -> StepOutput {
        let frame = self.sensors.sample(&self.plant);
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
        self.output(imu, frame.mocap)
    }

    /// Physics steps with `rotor_cmd_n` (N) held until the next IMU sample falls
    /// due (one IMU period); returns that sample and the latest mocap sample that
    /// fell due in the interval. Non-finite commands are treated as 0 by the plant.
    pub fn advance(&mut self, rotor_cmd_n: &[f64; 4]) -> StepOutput {
        let mut mocap = None;
        loop {
            self.plant.step(rotor_cmd_n);
            let frame = self.sensors.sample(&self.plant);
            if frame.mocap.is_some() {
                mocap = frame.mocap;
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

    fn specific_force(&self) -> Vec3 {
        let mut a = self.plant.accel_mps2();
        a.z += GRAVITY_MPS2;
        self.plant.state().rot.transpose() * a
    }

    fn output(&mut self, imu: ImuSample, mocap: Option<MocapSample>) -> StepOutput {
        self.last_imu = Some(imu);
        StepOutput {
            time_us: self.plant.time_us(),
            imu,
            mocap,
            truth: *self.plant.state(),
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
