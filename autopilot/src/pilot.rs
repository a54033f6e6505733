//! The autopilot's per-tick pipeline, independent of where samples come from
//! (the in-process plant or the MAVLink simulator link):
//! estimate → control (or level recovery) → mix, with the allocation fed back
//! to the controller for anti-windup.

use crate::config::AutopilotConfig;
use crate::control::{
    recovery, ControlOutput, Controller, ControllerKind, Lars, Rgtc, SetpointShaper, VehicleState,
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
    /// The set-point the controller flew: the incoming one after the
    /// set-point shaper ([`SetpointShaper`]).
    pub setpoint: FlatOutput,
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
    /// Set-point shaping between the commander and the controller (issue 12).
    shaper: SetpointShaper,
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
    /// Time the floor's height has been filtered for, s.
    floor_s: f64,
    /// Latest accelerometer sample (body specific force), m/s².
    last_accel_mps2: Option<Vec3>,
    /// After lift-off: ticks averaged and the sum of the unexplained
    /// horizontal world acceleration (see `measure_trim`).
    trim_ticks: u32,
    trim_sum_mps2: [f64; 2],
    /// The floor has let the vehicle go since the climb was asked (see
    /// `released`): the trim measurement runs from then.
    released: bool,
    /// Consecutive ticks the accelerometer has shown a free vehicle.
    free_ticks: u32,
    /// Consecutive ticks it has shown the floor holding the vehicle.
    pinned_ticks: u32,
    /// The estimate has been [`LIFT_OFF_M`] above the floor since the climb
    /// was asked: released for good.
    lifted: bool,
}

/// Ticks after the floor lets go over which the horizontal trim is measured:
/// 10 ticks (20 ms at 500 Hz), averaging the accelerometer's noise (Table 3,
/// 0.05 m/s²) down to 0.016 m/s² against a trim of ~0.5 m/s².
pub const TRIM_TICKS: u32 = 10;

/// Height of the set-point above the floor (m) that counts as a climb asked:
/// 2 mm, twice the motion capture's 1 mm noise (Table 3). Below it the vehicle
/// is held on the floor (integrators at zero, attitude command level).
pub const CLIMB_ASKED_M: f64 = 0.002;

/// Height above the floor (estimated, m) at which the floor has let the
/// vehicle go whatever the accelerometer says: 8 mm, six times the estimate's
/// noise on the floor (~1.3 mm, the motion capture's 1 mm plus prediction).
pub const LIFT_OFF_M: f64 = 0.008;

/// Time constant of the floor height estimate while held there, s: 0.1 s,
/// ten motion-capture samples.
pub const FLOOR_TAU_S: f64 = 0.1;

/// Specific force beyond the floor's (m/s², accelerometer) that shows the
/// floor has let the vehicle go: on the level floor the accelerometer reads g
/// along body z and nothing else; free, the tilted rotors (29) push it
/// sideways at ~0.5 m/s² per axis. 0.25 m/s² is five times the
/// accelerometer's noise (Table 3), seen on [`FREE_TICKS`] ticks in a row.
pub const FREE_ACCEL_MPS2: f64 = 0.25;

/// Consecutive ticks above [`FREE_ACCEL_MPS2`] that count as released.
pub const FREE_TICKS: u32 = 2;

/// Consecutive ticks below it that put a released vehicle (not yet
/// [`LIFT_OFF_M`] up) back on hold: 25 ticks, 50 ms.
pub const PINNED_TICKS: u32 = 25;

impl Pilot {
    pub fn new(cfg: &AutopilotConfig) -> Self {
        Self {
            estimator: Estimator::new(cfg.estimator),
            estimator_cfg: cfg.estimator,
            controller: make_controller(cfg, cfg.controller),
            shaper: SetpointShaper::new(cfg.shaping),
            mixer: Mixer::new(cfg.airframe.arm_m, cfg.airframe.yaw_coeff_m),
            airframe: cfg.airframe,
            recovery_ticks: 0,
            blind_trim_mps2: 0.0,
            hover_trim_mps2: 0.0,
            blind_active: false,
            ground_hold: false,
            floor_z_m: None,
            floor_s: 0.0,
            last_accel_mps2: None,
            trim_ticks: TRIM_TICKS,
            trim_sum_mps2: [0.0; 2],
            released: true,
            free_ticks: 0,
            pinned_ticks: 0,
            lifted: true,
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
        self.shaper.set_config(cfg.shaping);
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
    /// mission NAV_TAKEOFF, OFFBOARD from the ground): while no climb is asked
    /// (the set-point within [`CLIMB_ASKED_M`] of the floor, or disarmed) the
    /// integrators are held at zero and the attitude command level (PX4
    /// freezes them while its land detector says "ground contact"), and the
    /// set-point shaper follows the set-point. Once a climb is asked every loop
    /// runs, on the floor too: the height loop's integrators then ramp the
    /// thrust up until the vehicle lifts (PX4's MPC_TKO_RAMP_T does it with a
    /// timed ramp), so a vehicle heavier than its nominal mass lifts as well;
    /// the horizontal and attitude errors are zero while the floor holds the
    /// vehicle level and still, so those integrators do not wind up.
    ///
    /// Issue 12: resetting until the estimate was 5 cm up let the vehicle fly
    /// its first ~0.7 s with every integrator zeroed each tick and LARS's tilt
    /// slew restarted from the measured tilt: 0.27-0.42 m of slide and 15-19°
    /// at take-off. Holding until 5 mm still left it ~0.25 s free with the
    /// loops held while the tilted rotors pushed it sideways (3-6 cm).
    fn hold_on_floor(
        &mut self,
        sp: &FlatOutput,
        armed: bool,
        estimate: Option<&VehicleState>,
        dt_s: f64,
    ) {
        let Some(est) = estimate else {
            self.controller.reset();
            self.shaper.reset();
            return;
        };
        let floor = match self.floor_z_m {
            Some(z) => z,
            None => {
                self.floor_s = 0.0;
                self.floor_z_m = Some(est.pos_m.z);
                est.pos_m.z
            }
        };
        // A climb is asked once the floor's height is known (3 time constants
        // of its filter) and the set-point is above it.
        let climb =
            armed && self.floor_s >= 3.0 * FLOOR_TAU_S && sp.pos_m.z > floor + CLIMB_ASKED_M;
        if !climb {
            if dt_s.is_finite() && dt_s > 0.0 {
                self.floor_s += dt_s;
            }
            // The floor's height: the estimate low-passed over FLOOR_TAU_S,
            // so that one noisy sample neither asks for a climb nor lets go.
            let k = (dt_s / FLOOR_TAU_S).min(1.0);
            if est.pos_m.z.is_finite() {
                self.floor_z_m = Some(floor + k * (est.pos_m.z - floor));
            }
            self.controller.hold_on_floor();
            self.shaper.hold(sp);
            self.trim_ticks = 0;
            self.trim_sum_mps2 = [0.0; 2];
            self.released = false;
            self.lifted = false;
            self.free_ticks = 0;
        } else if !self.lifted {
            // Asked to climb and below LIFT_OFF_M: let go once the
            // accelerometer shows a free vehicle, and hold again if it sits
            // on the floor for PINNED_TICKS (a first hop of a few tenths of a
            // mm, then pinned: the attitude loops must not wind up against
            // the floor); brief contacts while it hops do not count.
            self.lifted = est.pos_m.z - floor > LIFT_OFF_M;
            let free = self.free_from_accel();
            self.released = self.lifted
                || if self.released {
                    self.pinned_ticks < PINNED_TICKS
                } else {
                    free
                };
            if !self.released {
                self.controller.hold_on_floor_climbing();
                self.trim_ticks = 0;
                self.trim_sum_mps2 = [0.0; 2];
            }
        }
    }

    /// The accelerometer shows a vehicle the floor no longer holds, on
    /// [`FREE_TICKS`] ticks in a row: the body-horizontal specific force (the
    /// tilted rotors' sideways push, ~0.5 m/s² per axis; zero while the level
    /// floor carries the vehicle) or the vertical one above g by
    /// [`FREE_ACCEL_MPS2`]. The body frame, not the world: on the floor the two
    /// agree, and the attitude estimate's noise (0.01 rad, 0.1 m/s² of g) does
    /// not enter.
    fn free_from_accel(&mut self) -> bool {
        let Some(a) = self.last_accel_mps2 else {
            return false;
        };
        let free = a.xy().norm() > FREE_ACCEL_MPS2 || a.z > qball::GRAVITY_MPS2 + FREE_ACCEL_MPS2;
        self.free_ticks = if free { self.free_ticks + 1 } else { 0 };
        self.pinned_ticks = if free { 0 } else { self.pinned_ticks + 1 };
        self.free_ticks >= FREE_TICKS
    }

    /// The first [`TRIM_TICKS`] ticks after the floor let the vehicle go
    /// (`free_from_accel`, or [`LIFT_OFF_M`] up):
    /// averages the horizontal world acceleration the rotors give that the
    /// thrust axis does not (the body-horizontal part of the accelerometer's
    /// specific force, rotated to the world), and then starts the horizontal
    /// loops' integrators at minus it, where they would settle seconds later
    /// ([`Controller::preload_horizontal_trim`]).
    fn measure_trim(&mut self, est: &VehicleState) {
        if self.trim_ticks >= TRIM_TICKS {
            return;
        }
        let Some(a) = self.last_accel_mps2 else {
            return;
        };
        if !self.released {
            return;
        }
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
        self.shaper.reset();
    }

    /// The set-point shaper (for logs and tests).
    pub fn shaper(&self) -> &SetpointShaper {
        &self.shaper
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
        self.shaper.reset();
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
            setpoint: FlatOutput::default(),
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
            self.hold_on_floor(sp, armed, estimate.as_ref(), dt_s);
        } else {
            self.floor_z_m = None;
        }
        let mut output = None;
        let mut recovery = false;
        let mut flown = *sp;
        let rotor_cmd_n = match (armed, estimate) {
            (true, Some(state)) => {
                self.measure_trim(&state);
                flown = self.shaper.update(sp, dt_s);
                let wrench = match self.controller.update(&state, &flown, dt_s) {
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
            _ => {
                self.shaper.reset();
                [0.0; 4]
            }
        };
        PilotOutput {
            estimate,
            output,
            setpoint: flown,
            rotor_cmd_n,
            recovery,
        }
    }
}
