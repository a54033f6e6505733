//! The `Plant` facade: rigid body (5) under the actual wrench (28), actuators
//! (26b)/(27), floor and wind, advanced one fixed physics step at a time.
//!
//! One step: advance the gust; decide whether the floor holds the vehicle (on the
//! floor and net upward force ≤ weight, evaluated at the start of the step); RK4 of
//! the joint state (body + 8 actuator states) with the rotor command held (ZOH);
//! re-orthonormalise R; apply the floor; advance the clock. Allocation-free.
//!
//! A weakened rotor (`faults.weak_rotor`) scales that rotor's force, as seen by
//! the body, the floor test, the accelerometer and `rotor_forces_n`, for every
//! step that starts at or after its onset; the actuator states themselves (the
//! motor electronics and the rotor lag) are not touched.

use qball::so3::orthonormalize;
use qball::{Vec3, GRAVITY_MPS2};

use crate::actual_model::RotorGeometry;
use crate::actuator::{sanitize, ActuatorState, Actuators};
use crate::config::{ConfigError, SimConfig};
use crate::disturbance::Disturbance;
use crate::faults::RotorFault;
use crate::ground::GroundContact;
use crate::rigid_body::{self, MassProperties, OdeState, RigidBodyDerivative, RigidBodyState};

/// Body and actuator states integrated together.
#[derive(Debug, Clone, Copy, PartialEq)]
struct JointState {
    body: RigidBodyState,
    act: ActuatorState,
}

#[derive(Debug, Clone, Copy)]
struct JointDerivative {
    body: RigidBodyDerivative,
    act: ActuatorState,
}

impl OdeState for JointState {
    type Derivative = JointDerivative;
    #[inline]
    fn advanced(&self, d: &JointDerivative, h: f64) -> Self {
        Self {
            body: self.body.advanced(&d.body, h),
            act: self.act.advanced(&d.act, h),
        }
    }
}

/// The simulated Qball.
#[derive(Debug, Clone)]
pub struct Plant {
    dt_us: u64,
    dt_s: f64,
    mass: MassProperties,
    geometry: RotorGeometry,
    actuators: Actuators,
    ground_enabled: bool,
    disturbance: Disturbance,
    weak_rotor: Option<RotorFault>,
    state: RigidBodyState,
    act: ActuatorState,
    last_cmd_n: [f64; 4],
    contact: GroundContact,
    time_us: u64,
}

impl Plant {
    /// Validates `cfg`; the vehicle starts at rest, level, at the origin (on the
    /// floor if the floor is enabled), rotors stopped, t = 0. `seed` drives the gust.
    pub fn new(cfg: &SimConfig, seed: u64) -> Result<Plant, ConfigError> {
        cfg.validate()?;
        let dt_us = cfg.physics_dt_us()?;
        let dt_s = dt_us as f64 * 1e-6;
        Ok(Plant {
            dt_us,
            dt_s,
            mass: MassProperties::new(cfg.actual.true_mass_kg, cfg.actual.true_inertia_kgm2),
            geometry: RotorGeometry::new(&cfg.actual, &cfg.vehicle),
            actuators: Actuators::new(&cfg.actuator, cfg.vehicle.rotor_max_n),
            ground_enabled: cfg.ground.enabled,
            disturbance: Disturbance::new(&cfg.disturbance, dt_s, seed),
            weak_rotor: cfg.faults.rotor_fault(),
            state: RigidBodyState::default(),
            act: ActuatorState::default(),
            last_cmd_n: [0.0; 4],
            contact: GroundContact {
                on_ground: cfg.ground.enabled,
                last_touchdown_vel_mps: None,
                impulse_dv_mps: Vec3::zeros(),
            },
            time_us: 0,
        })
    }

    /// Replaces the body state (e.g. start in the air for the paper's scenarios).
    /// R is re-orthonormalised. With the floor enabled a state at z ≤ 0 is put on
    /// the floor at rest (z = 0, v = ω = 0); the touchdown record is cleared.
    pub fn set_state(&mut self, s: RigidBodyState) {
        let mut s = s;
        s.rot = orthonormalize(&s.rot);
        self.contact.last_touchdown_vel_mps = None;
        self.contact.on_ground = false;
        if self.ground_enabled {
            self.contact.resolve(&mut s);
            self.contact.last_touchdown_vel_mps = None;
        }
        self.state = s;
    }

    /// Puts the actuators at the equilibrium delivering `forces_n` (clamped to
    /// [0, f_max]) and returns the held command that keeps them there (equal to
    /// the forces for the paper's lead, DC gain 1). Use with `set_state` to start
    /// a scenario in hover without an actuator transient.
    pub fn settle_actuators(&mut self, forces_n: &[f64; 4]) -> [f64; 4] {
        self.act = self.actuators.steady_state(forces_n);
        let f = self.act.force_n;
        let cmd = f.map(|fi| self.actuators.steady_command(fi));
        self.last_cmd_n = cmd;
        cmd
    }

    /// Advances exactly one physics step with `rotor_cmd_n` (N) held over the
    /// step. Non-finite commands are treated as 0.
    pub fn step(&mut self, rotor_cmd_n: &[f64; 4]) {
        let u = sanitize(rotor_cmd_n);
        self.last_cmd_n = u;
        self.disturbance.step();
        let f_wind = self.disturbance.force_world_n();
        let t_wind = self.disturbance.torque_body_nm();

        let held = self.ground_enabled && self.floor_holds(&self.act, &u);
        let weak = self.active_rotor_fault();
        let (mass, geometry, actuators) = (&self.mass, &self.geometry, &self.actuators);
        let start = JointState {
            body: self.state,
            act: self.act,
        };
        let next = rigid_body::rk4(&start, self.dt_s, |x| {
            let act = actuators.derivative(&x.act, &u);
            let body = if held {
                RigidBodyDerivative::zero()
            } else {
                let w = geometry.wrench(&weakened(actuators.forces_n(&x.act, &u), weak));
                let f = x.body.rot * w.force_n + f_wind;
                let t = w.torque_nm + t_wind;
                rigid_body::derivative(mass, &x.body, &f, &t)
            };
            JointDerivative { body, act }
        });
        self.act = next.act;
        let mut body = if held {
            self.state
        } else {
            let mut b = next.body;
            // RK4 drifts off SO(3) by ~(ω dt)⁵ per step: repair only past 1e-13, which
            // keeps R orthonormal to 1e-12 and skips two square roots on most steps.
            if qball::so3::orthogonality_defect(&b.rot) > 1e-13 {
                b.rot = orthonormalize(&b.rot);
            }
            b
        };
        if self.ground_enabled {
            self.contact.resolve(&mut body);
        }
        self.state = body;
        self.time_us += self.dt_us;
    }

    /// Net upward world force from rotors and wind ≤ weight, while on the floor.
    #[inline]
    fn floor_holds(&self, act: &ActuatorState, u: &[f64; 4]) -> bool {
        if !self.contact.on_ground {
            return false;
        }
        let w = self.geometry.wrench(&self.forces_n(act, u));
        let up = (self.state.rot * w.force_n).z + self.disturbance.force_world_n().z;
        self.contact.holds(up, self.mass.mass_kg * GRAVITY_MPS2)
    }

    /// Simulation time, µs (integer: no drift between physics and sensors).
    pub fn time_us(&self) -> u64 {
        self.time_us
    }

    /// Physics step, µs.
    pub fn physics_dt_us(&self) -> u64 {
        self.dt_us
    }

    /// True body state.
    pub fn state(&self) -> &RigidBodyState {
        &self.state
    }

    /// The weak rotor, if its onset has passed at the current time.
    #[inline]
    fn active_rotor_fault(&self) -> Option<RotorFault> {
        self.weak_rotor.filter(|w| self.time_us >= w.start_us)
    }

    /// The rotor forces of actuator state `act` under `u` at the current time,
    /// the weak rotor's scaled.
    #[inline]
    fn forces_n(&self, act: &ActuatorState, u: &[f64; 4]) -> [f64; 4] {
        weakened(self.actuators.forces_n(act, u), self.active_rotor_fault())
    }

    /// Rotor forces f_i now, N (each in [0, f_max]; a weakened rotor's after its
    /// factor).
    pub fn rotor_forces_n(&self) -> [f64; 4] {
        self.forces_n(&self.act, &self.last_cmd_n)
    }

    /// True once the configured weak rotor (`faults.weak_rotor`) has set in.
    pub fn rotor_fault_active(&self) -> bool {
        self.active_rotor_fault().is_some()
    }

    /// Resting on the floor.
    pub fn on_ground(&self) -> bool {
        self.contact.on_ground
    }

    /// Speed |v| at the last air → floor transition, m/s (None: never touched down
    /// since `new`/`set_state`).
    pub fn last_touchdown_speed_mps(&self) -> Option<f64> {
        self.contact.last_touchdown_vel_mps.map(|v| v.norm())
    }

    /// Total velocity change imposed by the floor so far, m/s (world).
    pub fn contact_impulse_dv_mps(&self) -> Vec3 {
        self.contact.impulse_dv_mps
    }

    /// World velocity at the last touchdown, m/s.
    pub fn last_touchdown_vel_mps(&self) -> Option<Vec3> {
        self.contact.last_touchdown_vel_mps
    }

    /// World acceleration of the CoM now, m/s², with the forces of the last
    /// command (zero while the floor holds the vehicle). Feeds the accelerometer.
    pub fn accel_mps2(&self) -> Vec3 {
        let u = &self.last_cmd_n;
        if self.ground_enabled && self.floor_holds(&self.act, u) {
            return Vec3::zeros();
        }
        let w = self.geometry.wrench(&self.forces_n(&self.act, u));
        let f = self.state.rot * w.force_n + self.disturbance.force_world_n();
        let mut a = f / self.mass.mass_kg;
        a.z -= GRAVITY_MPS2;
        a
    }

    /// The true mass and inertia the plant integrates.
    pub fn mass_properties(&self) -> &MassProperties {
        &self.mass
    }

    /// The compiled rotor geometry (28).
    pub fn rotor_geometry(&self) -> &RotorGeometry {
        &self.geometry
    }

    /// Current wind force, world frame, N.
    pub fn wind_force_n(&self) -> Vec3 {
        self.disturbance.force_world_n()
    }
}

/// `forces` with the weak rotor's scaled (unchanged without one).
#[inline]
fn weakened(mut forces: [f64; 4], weak: Option<RotorFault>) -> [f64; 4] {
    if let Some(w) = weak {
        forces[w.index] *= w.factor;
    }
    forces
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::actual_model::ActualModel;
    use crate::sensors::{SensorFrame, Sensors};

    fn airborne(z: f64) -> RigidBodyState {
        RigidBodyState {
            pos_m: Vec3::new(0.0, 0.0, z),
            ..Default::default()
        }
    }

    fn run(plant: &mut Plant, cmd: [f64; 4], seconds: f64) {
        let n = (seconds * 1e6 / plant.physics_dt_us() as f64).round() as u64;
        for _ in 0..n {
            plant.step(&cmd);
        }
    }

    #[test]
    fn ideal_hover_holds_position() {
        let cfg = SimConfig::ideal();
        let mut p = Plant::new(&cfg, 0).unwrap();
        p.set_state(airborne(1.0));
        let hover = cfg.vehicle.hover_rotor_force_n();
        run(&mut p, [hover; 4], 10.0);
        // Σ f = mg to one rounding (~2e-15 N): ½ (2e-15/1.4) (10 s)² ≈ 7e-14 m.
        let drift = (p.state().pos_m - Vec3::new(0.0, 0.0, 1.0)).norm();
        assert!(drift < 1e-9, "drift {drift:e}");
        assert!(!p.on_ground());
        assert_eq!(p.time_us(), 10_000_000);
    }

    #[test]
    fn rests_on_the_floor_with_motors_off() {
        let mut p = Plant::new(&SimConfig::default(), 0).unwrap();
        assert!(p.on_ground());
        run(&mut p, [0.0; 4], 2.0);
        assert!(p.on_ground());
        assert_eq!(p.state().pos_m, Vec3::zeros());
        assert_eq!(p.state().vel_mps, Vec3::zeros());
        // Accelerometer sees +g e3 at rest.
        assert_eq!(p.accel_mps2(), Vec3::zeros());
        // Thrust below weight (0.9 mg with the actual model): still held.
        let below = 0.9 * SimConfig::default().actual.true_mass_kg * GRAVITY_MPS2 / 4.0;
        run(&mut p, [below; 4], 2.0);
        assert!(p.on_ground());
        assert_eq!(p.state().pos_m, Vec3::zeros());
        assert_eq!(p.last_touchdown_speed_mps(), None);
    }

    #[test]
    fn takes_off_under_1_2_mg() {
        let cfg = SimConfig::ideal();
        let mut p = Plant::new(&cfg, 0).unwrap();
        let f = 1.2 * cfg.vehicle.mass_kg * GRAVITY_MPS2 / 4.0;
        run(&mut p, [f; 4], 1.0);
        assert!(!p.on_ground());
        // Net 0.2 g upwards from t = 0 (forces = commands): z = ½ 0.2 g t², exact
        // for RK4 apart from the first step, where the floor decides at its start.
        let expected = 0.5 * 0.2 * GRAVITY_MPS2;
        assert!(
            (p.state().pos_m.z - expected).abs() < 1e-9,
            "{}",
            p.state().pos_m.z
        );
        // With the lead + lag the force needs ~60 ms to pass the weight (the lead
        // output saturates at f_max for the first 38 ms): still on the floor at
        // 30 ms, airborne later, and below the lag-free height ½·0.2 g·(1 s)².
        let mut cfg = SimConfig::default();
        cfg.actual.rotor_tilt = false;
        cfg.actual.com_offset_m = [0.0; 3];
        let mut p = Plant::new(&cfg, 0).unwrap();
        let f = 1.2 * cfg.actual.true_mass_kg * GRAVITY_MPS2 / 4.0;
        run(&mut p, [f; 4], 0.03);
        assert!(p.on_ground(), "lifted off too early");
        run(&mut p, [f; 4], 0.97);
        let z = p.state().pos_m.z;
        assert!(!p.on_ground() && z > 0.5 && z < expected, "z = {z}");
    }

    #[test]
    fn landing_stops_at_the_floor_and_reports_contact() {
        let mut p = Plant::new(&SimConfig::ideal(), 0).unwrap();
        p.set_state(airborne(0.5));
        run(&mut p, [0.0; 4], 1.0);
        assert!(p.on_ground());
        assert_eq!(p.state().pos_m.z, 0.0);
        assert_eq!(p.state().vel_mps, Vec3::zeros());
        // Free fall from 0.5 m: v = √(2 g h) = 3.13 m/s; contact is detected at the
        // end of the step that crosses z = 0, so up to one step (g·1 ms) faster.
        let v = (2.0 * GRAVITY_MPS2 * 0.5).sqrt();
        let got = p.last_touchdown_speed_mps().unwrap();
        assert!(
            got >= v - 1e-9 && got <= v + GRAVITY_MPS2 * 1e-3,
            "{got} vs {v}"
        );
        // Never below the floor afterwards.
        run(&mut p, [0.0; 4], 1.0);
        assert_eq!(p.state().pos_m.z, 0.0);
    }

    #[test]
    fn constant_wind_force_gives_f_over_m() {
        let mut cfg = SimConfig::ideal();
        cfg.disturbance.force_world_n = [0.7, -0.35, 0.0];
        let mut p = Plant::new(&cfg, 0).unwrap();
        p.set_state(airborne(2.0));
        let hover = cfg.vehicle.hover_rotor_force_n();
        run(&mut p, [hover; 4], 2.0);
        // x = ½ (F/m) t²: RK4 is exact for constant acceleration.
        let m = cfg.vehicle.mass_kg;
        let pos = p.state().pos_m;
        assert!((pos.x - 0.5 * 0.7 / m * 4.0).abs() < 1e-9, "{}", pos.x);
        assert!((pos.y + 0.5 * 0.35 / m * 4.0).abs() < 1e-9, "{}", pos.y);
        assert!((p.accel_mps2().x - 0.5).abs() < 1e-12);
    }

    #[test]
    fn gusts_are_seeded() {
        let mut cfg = SimConfig::default();
        cfg.disturbance.gust_enabled = true;
        cfg.ground.enabled = false;
        let trajectory = |seed| {
            let mut p = Plant::new(&cfg, seed).unwrap();
            p.set_state(airborne(1.0));
            run(&mut p, [3.6; 4], 1.0);
            *p.state()
        };
        assert_eq!(trajectory(5), trajectory(5));
        assert!((trajectory(5).pos_m - trajectory(6).pos_m).norm() > 1e-6);
    }

    #[test]
    fn tilted_rotors_push_sideways() {
        let mut cfg = SimConfig::ideal();
        cfg.actual.rotor_tilt = true;
        let mut p = Plant::new(&cfg, 0).unwrap();
        p.set_state(airborne(1.0));
        let f = [3.0, 3.5, 2.5, 4.0];
        p.step(&f);
        // After one 1 ms step from rest, v ≈ (R Σ f_i R_i e3 / m - g e3)·dt; R moves
        // by O(ω dt) = O(1e-3·τ/J·dt), so the error is below 1e-7 m/s.
        let expected = p.rotor_geometry().wrench(&f).force_n / cfg.vehicle.mass_kg * 1e-3;
        let v = p.state().vel_mps;
        assert!(
            (v.x - expected.x).abs() < 1e-7 && (v.y - expected.y).abs() < 1e-7,
            "{v:?}"
        );
        assert!(v.x > 5e-4, "0.735 N / 1.4 kg · 1 ms = 5.25e-4 m/s: {}", v.x);
    }

    #[test]
    fn non_finite_commands_are_zero_and_forces_stay_in_limits() {
        let mut p = Plant::new(&SimConfig::default(), 0).unwrap();
        p.set_state(airborne(5.0));
        run(&mut p, [f64::NAN, f64::INFINITY, -1e300, 1e300], 3.0);
        let f = p.rotor_forces_n();
        assert_eq!(f[0], 0.0);
        assert_eq!(f[1], 0.0);
        assert_eq!(f[2], 0.0);
        // Saturated motor command 6 N through the 15 rad/s lag: 6 (1 − e^{−45}).
        assert!((f[3] - 6.0).abs() < 1e-12, "{}", f[3]);
        assert!(p.state().pos_m.iter().all(|x| x.is_finite()));
    }

    #[test]
    fn settled_actuators_hover_the_actual_model_vertically() {
        // Default (actual) model with settled hover forces: the vehicle is not
        // trimmed (tilt + CoM offset), but over 0.1 s it stays within a few cm.
        let cfg = SimConfig::default();
        let mut p = Plant::new(&cfg, 0).unwrap();
        p.set_state(airborne(1.0));
        let f = cfg.actual.true_mass_kg * GRAVITY_MPS2 / 4.0;
        let cmd = p.settle_actuators(&[f; 4]);
        assert_eq!(p.rotor_forces_n(), [f; 4]);
        run(&mut p, cmd, 0.1);
        assert!((p.state().pos_m.z - 1.0).abs() < 0.05);
        // The actuators did not move: equilibrium.
        for fi in p.rotor_forces_n() {
            assert!((fi - f).abs() < 1e-9);
        }
    }

    #[test]
    fn same_inputs_same_bits() {
        let cfg = SimConfig::default();
        let go = || {
            let mut p = Plant::new(&cfg, 9).unwrap();
            let mut s = Sensors::new(&cfg.sensors, p.physics_dt_us(), 9).unwrap();
            let mut frames: Vec<SensorFrame> = Vec::new();
            for k in 0..2000 {
                let c = 3.0 + 1.0 * ((k as f64) * 0.01).sin();
                p.step(&[c, c + 0.2, c, c - 0.1]);
                frames.push(s.sample(&p));
            }
            (*p.state(), frames)
        };
        let (a, fa) = go();
        let (b, fb) = go();
        assert_eq!(a, b);
        assert_eq!(fa, fb);
    }

    #[test]
    fn ideal_actual_model_is_the_default_airframe() {
        let cfg = SimConfig::ideal();
        assert_eq!(cfg.actual, ActualModel::ideal(&qball::Airframe::default()));
        let p = Plant::new(&cfg, 0).unwrap();
        assert_eq!(p.mass_properties().mass_kg, 1.4);
    }

    #[test]
    fn set_state_below_the_floor_is_put_on_it() {
        let mut p = Plant::new(&SimConfig::default(), 0).unwrap();
        p.set_state(RigidBodyState {
            pos_m: Vec3::new(0.3, 0.0, -0.1),
            vel_mps: Vec3::new(0.0, 0.0, -1.0),
            ..Default::default()
        });
        assert!(p.on_ground());
        assert_eq!(p.state().pos_m, Vec3::new(0.3, 0.0, 0.0));
        assert_eq!(p.state().vel_mps, Vec3::zeros());
        assert_eq!(p.last_touchdown_speed_mps(), None, "placing is not landing");
        p.set_state(airborne(1.0));
        assert!(!p.on_ground());
    }

    proptest::proptest! {
        #[test]
        fn any_commands_keep_forces_in_limits_and_state_finite(
            cmds in proptest::collection::vec(proptest::array::uniform4(-20.0f64..20.0), 1..200)
        ) {
            let mut p = Plant::new(&SimConfig::default(), 1).unwrap();
            p.set_state(airborne(1.0));
            for c in &cmds {
                p.step(c);
                for f in p.rotor_forces_n() {
                    proptest::prop_assert!((0.0..=6.0).contains(&f));
                }
                proptest::prop_assert!(p.state().pos_m.z >= 0.0);
            }
            let s = p.state();
            let ortho = (s.rot.transpose() * s.rot - qball::Mat3::identity()).abs().max();
            proptest::prop_assert!(ortho < 1e-12);
            proptest::prop_assert!(s.vel_mps.iter().chain(s.rate_radps.iter()).all(|x| x.is_finite()));
        }
    }
}
