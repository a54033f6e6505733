//! The autopilot's per-tick pipeline, independent of where samples come from
//! (the in-process plant or the MAVLink simulator link):
//! estimate → control (or level recovery) → mix, with the allocation fed back
//! to the controller for anti-windup.

use crate::config::AutopilotConfig;
use crate::control::{
    recovery, ControlOutput, Controller, ControllerKind, Lars, Rgtc, VehicleState,
};
use crate::estimator::Estimator;
use mission::FlatOutput;
use qball::{Airframe, Mat3, Mixer, Vec3};

/// What one control tick produced.
#[derive(Debug, Clone, Copy)]
pub struct PilotOutput {
    /// The estimate the controller used (None before the first samples).
    pub estimate: Option<VehicleState>,
    /// The controller's output (None when disarmed or when it failed).
    pub output: Option<ControlOutput>,
    /// Rotor force commands, N, each in [0, f_max].
    pub rotor_cmd_n: [f64; 4],
    /// The controller failed and the level-recovery law flew this tick.
    pub recovery: bool,
}

/// Builds the controller `kind` from the configuration.
pub fn make_controller(cfg: &AutopilotConfig, kind: ControllerKind) -> Box<dyn Controller> {
    match kind {
        ControllerKind::Lars => Box::new(Lars::new(cfg.lars, cfg.airframe)),
        ControllerKind::Rgtc => Box::new(Rgtc::new(cfg.rgtc, cfg.airframe)),
    }
}

/// Estimator, controller and mixer of one vehicle.
pub struct Pilot {
    estimator: Estimator,
    estimator_cfg: crate::estimator::EstimatorConfig,
    controller: Box<dyn Controller>,
    mixer: Mixer,
    airframe: Airframe,
    recovery_ticks: u64,
    /// The blind descent's speed integral, m/s².
    blind_trim_mps2: f64,
    /// The controller's vertical trim in flight, low-passed, m/s².
    hover_trim_mps2: f64,
    /// The blind descent flew the last tick.
    blind_active: bool,
    /// The shell reported the vehicle on the floor for the coming tick.
    ground_hold: bool,
    /// Estimated height of the floor under the vehicle, m: the estimate while
    /// held on the floor with no climb asked.
    floor_z_m: Option<f64>,
    /// Latest accelerometer sample (body specific force), m/s².
    last_accel_mps2: Option<Vec3>,
    /// After lift-off: ticks averaged and the sum of the unexplained
    /// horizontal world acceleration (see `measure_trim`).
    trim_ticks: u32,
    trim_sum_mps2: [f64; 2],
}

/// Ticks after lift-off over which the horizontal trim is measured: 25 ticks
/// (50 ms at 500 Hz), averaging the accelerometer's noise (Table 3) down by 5.
pub const TRIM_TICKS: u32 = 10;

/// Height above the floor (estimated, m) from which a vehicle asked to climb
/// counts as lifted off and its loops run: 5 mm, five times the motion
/// capture's 1 mm noise (Table 3) and ~0.1 s into a take-off climb.
pub const LIFT_OFF_M: f64 = 0.005;

impl Pilot {
    pub fn new(cfg: &AutopilotConfig) -> Self {
        Self {
            estimator: Estimator::new(cfg.estimator),
            estimator_cfg: cfg.estimator,
            controller: make_controller(cfg, cfg.controller),
            mixer: Mixer::new(cfg.airframe.arm_m, cfg.airframe.yaw_coeff_m),
            airframe: cfg.airframe,
            recovery_ticks: 0,
            blind_trim_mps2: 0.0,
            hover_trim_mps2: 0.0,
            blind_active: false,
            ground_hold: false,
            floor_z_m: None,
            last_accel_mps2: None,
            trim_ticks: TRIM_TICKS,
            trim_sum_mps2: [0.0; 2],
        }
    }

    /// Applies a changed configuration in flight. Same controller kind: gains and
    /// limits change with the compensator states carried over (bumpless). A new
    /// kind or airframe builds a fresh controller (its states start at zero), and
    /// a new estimator configuration a fresh estimator: the shell allows those
    /// only while disarmed.
    pub fn apply_config(&mut self, cfg: &AutopilotConfig) {
        if cfg.airframe != self.airframe || cfg.controller != self.controller.kind() {
            self.controller = make_controller(cfg, cfg.controller);
            self.mixer = Mixer::new(cfg.airframe.arm_m, cfg.airframe.yaw_coeff_m);
            self.airframe = cfg.airframe;
        } else {
            self.controller.reconfigure(&cfg.lars, &cfg.rgtc);
        }
        if cfg.estimator != self.estimator_cfg {
            self.estimator = Estimator::new(cfg.estimator);
            self.estimator_cfg = cfg.estimator;
        }
    }

    /// An IMU sample (paper body frame).
    pub fn on_imu(&mut self, time_us: u64, gyro_radps: Vec3, accel_mps2: Vec3) {
        self.estimator.on_imu(time_us, gyro_radps, accel_mps2);
        self.last_accel_mps2 = Some(accel_mps2);
    }

    /// A motion-capture sample (paper world frame).
    pub fn on_mocap(&mut self, time_us: u64, pos_m: Vec3, vel_mps: Vec3, rot: Mat3) {
        self.estimator.on_mocap(time_us, pos_m, Some(vel_mps), rot);
    }

    /// The estimate at `time_us`.
    pub fn estimate(&self, time_us: u64) -> Option<VehicleState> {
        self.estimator.state(time_us)
    }

    /// Motion capture arrived within the estimator's timeout.
    pub fn healthy(&self, time_us: u64) -> bool {
        self.estimator.healthy(time_us)
    }

    /// The shell says the vehicle is on the floor for the coming tick (its land
    /// detector has not seen it airborne): [`Pilot::control`] then holds the
    /// controller's integrators at zero until lift-off (see `hold_on_floor`).
    pub fn reset_controller(&mut self) {
        self.ground_hold = true;
    }

    /// Ground contact, shared by every route (Appendix B take-off, AUTO.TAKEOFF,
    /// mission NAV_TAKEOFF, OFFBOARD from the ground): while the floor holds the
    /// vehicle no loop can act, and its integrators would only wind up (PX4
    /// freezes them while its land detector says "ground contact"). They are
    /// held at zero while no climb is asked (set-point not above the vehicle)
    /// or the vehicle is still within [`LIFT_OFF_M`] of the floor; from lift-off
    /// on they run, although the shell's detector may call the vehicle grounded
    /// for a few centimetres more (its airborne height is 5 cm).
    ///
    /// Issue 12: resetting until 5 cm let the vehicle fly its first ~0.7 s with
    /// every integrator zeroed each tick and LARS's tilt slew restarted from the
    /// measured tilt, so the commanded tilt followed whatever tilt the CoM
    /// offset's torque produced: 0.27-0.42 m of slide and 15-19° at take-off.
    fn hold_on_floor(&mut self, sp: &FlatOutput, armed: bool, estimate: Option<&VehicleState>) {
        let Some(est) = estimate else {
            self.controller.reset();
            return;
        };
        let climb = armed && sp.pos_m.z > est.pos_m.z;
        let floor = match self.floor_z_m {
            Some(z) if climb => z,
            _ => {
                self.floor_z_m = Some(est.pos_m.z);
                est.pos_m.z
            }
        };
        if !(climb && est.pos_m.z - floor > LIFT_OFF_M) {
            self.controller.hold_on_floor();
            self.trim_ticks = 0;
            self.trim_sum_mps2 = [0.0; 2];
        }
    }

    /// The first [`TRIM_TICKS`] ticks after lift-off: averages the horizontal
    /// world acceleration the rotors give that the thrust axis does not (the
    /// body-horizontal part of the accelerometer's specific force, rotated to
    /// the world), and then starts the horizontal loops' integrators at minus
    /// it, where they would settle seconds later ([`Controller::preload_horizontal_trim`]).
    fn measure_trim(&mut self, est: &VehicleState) {
        if self.trim_ticks >= TRIM_TICKS {
            return;
        }
        let Some(a) = self.last_accel_mps2 else {
            return;
        };
        let w = est.rot * Vec3::new(a.x, a.y, 0.0);
        if !(w.x.is_finite() && w.y.is_finite()) {
            return;
        }
        self.trim_sum_mps2[0] += w.x;
        self.trim_sum_mps2[1] += w.y;
        self.trim_ticks += 1;
        if self.trim_ticks == TRIM_TICKS {
            let n = f64::from(TRIM_TICKS);
            self.controller
                .preload_horizontal_trim([-self.trim_sum_mps2[0] / n, -self.trim_sum_mps2[1] / n]);
        }
    }

    /// Forgets the estimate and the controller state.
    pub fn reset(&mut self) {
        self.estimator.reset();
        self.controller.reset();
    }

    pub fn controller(&self) -> &dyn Controller {
        self.controller.as_ref()
    }

    pub fn airframe(&self) -> &Airframe {
        &self.airframe
    }

    /// Ticks flown by the recovery law so far.
    pub fn recovery_ticks(&self) -> u64 {
        self.recovery_ticks
    }

    /// The blind descent (motion capture lost): [`recovery::descent_wrench`] on the
    /// dead-reckoned estimate, through the same allocation as [`Pilot::control`].
    pub fn control_blind_descent(
        &mut self,
        time_us: u64,
        v_down_mps: f64,
        dt_s: f64,
    ) -> PilotOutput {
        /// Integral gain of the descent speed, 1/s²: a time constant of ~2 s,
        /// slower than the proportional part (0.5 s) so the two do not fight.
        const K_I: f64 = 1.0;
        if !self.blind_active {
            self.blind_active = true;
            self.blind_trim_mps2 = self.hover_trim_mps2.clamp(-2.0, 2.0);
        }
        let estimate = self.estimator.state(time_us);
        let rotor_cmd_n = match estimate {
            Some(state) => {
                let e = -v_down_mps.abs() - state.vel_mps.z;
                // Fine trim only near the target speed: a large error (the
                // vehicle standing on the floor, or a bad estimate) must not
                // wind the integral up and lift the vehicle again.
                if e.is_finite() && e.abs() < 0.15 && dt_s.is_finite() && dt_s > 0.0 {
                    self.blind_trim_mps2 = (self.blind_trim_mps2 + K_I * e * dt_s).clamp(-2.0, 2.0);
                }
                let wrench = recovery::descent_wrench_trimmed(
                    &state,
                    &self.airframe,
                    v_down_mps,
                    self.blind_trim_mps2,
                );
                self.mixer
                    .allocate(&wrench, self.airframe.rotor_max_n)
                    .forces_n
            }
            None => [0.0; 4],
        };
        PilotOutput {
            estimate,
            output: None,
            rotor_cmd_n,
            recovery: true,
        }
    }

    /// One control tick at `time_us` over the period `dt_s`; motors off when not armed.
    pub fn control(
        &mut self,
        time_us: u64,
        sp: &FlatOutput,
        armed: bool,
        dt_s: f64,
    ) -> PilotOutput {
        let estimate = self.estimator.state(time_us);
        if std::mem::take(&mut self.ground_hold) {
            self.hold_on_floor(sp, armed, estimate.as_ref());
        } else {
            self.floor_z_m = None;
        }
        let mut output = None;
        let mut recovery = false;
        let rotor_cmd_n = match (armed, estimate) {
            (true, Some(state)) => {
                self.measure_trim(&state);
                let wrench = match self.controller.update(&state, sp, dt_s) {
                    Ok(out) => {
                        output = Some(out);
                        // The vertical trim the controller flies with (its
                        // integrators know the true mass and rotor tilts),
                        // low-passed over ~1 s: the blind descent starts from it.
                        let a = out.wrench.thrust_n * state.rot[(2, 2)] / self.airframe.mass_kg
                            - qball::GRAVITY_MPS2;
                        if a.is_finite() && dt_s > 0.0 && dt_s < 1.0 {
                            self.hover_trim_mps2 += (a - self.hover_trim_mps2) * dt_s;
                        }
                        self.blind_active = false;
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
        PilotOutput {
            estimate,
            output,
            rotor_cmd_n,
            recovery,
        }
    }
}
