//! Controllers behind one trait: the paper's LARS cascade and its comparison RGTC.
//!
//! Inputs: the estimated [`VehicleState`] (z-up world, body rates), a flat-output
//! set-point, and the control period. Output: a [`Wrench`] (thrust and body torques)
//! for the mixer. No clocks, no I/O: the shell owns timing and failsafes, and
//! substitutes [`recovery::level_wrench`] when `update` fails.

pub mod chart;
pub mod compensator;
pub mod lars;
pub mod recovery;
pub mod rgtc;
pub mod shaping;

use mission::FlatOutput;
use qball::mixer::Allocation;
use qball::{Mat3, Vec3, Wrench};
use serde::{Deserialize, Serialize};

pub use chart::ChartError;
pub use compensator::{Compensator, LoopGains};
pub use lars::{Lars, LarsConfig};
pub use rgtc::{Rgtc, RgtcConfig};
pub use shaping::{SetpointShaper, ShapingConfig};

/// The state a controller acts on, z-up world frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VehicleState {
    /// Position of the centre of mass, m.
    pub pos_m: Vec3,
    /// Velocity, m/s.
    pub vel_mps: Vec3,
    /// Attitude R, body → world.
    pub rot: Mat3,
    /// Body angular rate ω, rad/s.
    pub rate_radps: Vec3,
}

impl VehicleState {
    /// Level and at rest at `pos_m`.
    pub fn at_rest(pos_m: Vec3) -> Self {
        Self {
            pos_m,
            vel_mps: Vec3::zeros(),
            rot: Mat3::identity(),
            rate_radps: Vec3::zeros(),
        }
    }
}

/// Which parts of the flat output the controller uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum ReferenceMode {
    /// Position (and heading) only, E_v = −v: what the paper's tables use.
    #[default]
    Position,
    /// Position, velocity and acceleration, and through φ the ξ rates from jerk and snap.
    Full,
}

/// What one update produced.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControlOutput {
    /// Thrust and body torques for the mixer.
    pub wrench: Wrench,
    /// The attitude the controller asked for, as ξ = (ξ1, ξ2, ξ3) (RGTC: of R_c).
    pub xi_desired: Vec3,
    /// A limit (thrust or tilt) was active this update.
    pub limited: bool,
}

/// Why a controller could not produce an output.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum ControlError {
    #[error("state outside the attitude chart: {0}")]
    Chart(#[from] ChartError),
    #[error("control period {0} s is not in (0, 1]")]
    BadPeriod(f64),
    #[error("non-finite state or set-point")]
    NotFinite,
    #[error("torque equations (10) are singular at this attitude")]
    Singular,
}

/// Which controller to fly.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum ControllerKind {
    /// The paper's cascade (sections III-A, III-B, Table 1).
    #[default]
    Lars,
    /// Robust geometric tracking control of Lee, Leok and McClamroch (Table 2).
    Rgtc,
}

impl std::fmt::Display for ControllerKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            ControllerKind::Lars => "lars",
            ControllerKind::Rgtc => "rgtc",
        })
    }
}

/// One interface for both controllers (the Crazyflie pattern: same signature, any controller).
/// Heading ξ3 = atan2(−r12, r22) of the chart (section III), rad.
pub fn heading(rot: &Mat3) -> f64 {
    (-rot[(0, 1)]).atan2(rot[(1, 1)])
}

pub trait Controller: Send {
    /// Which one this is.
    fn kind(&self) -> ControllerKind;
    /// One control update over the period `dt_s` with the set-point `sp`.
    fn update(
        &mut self,
        state: &VehicleState,
        sp: &FlatOutput,
        dt_s: f64,
    ) -> Result<ControlOutput, ControlError>;
    /// What the mixer could deliver of the last output (for anti-windup).
    fn on_allocation(&mut self, _alloc: &Allocation) {}
    /// Forget all internal state (integrators, filters).
    fn reset(&mut self);
    /// Held on the (level) floor: forget the integrators as [`Controller::reset`]
    /// does, but keep the attitude command level rather than restarting it from
    /// the measured attitude, so a vehicle already light on its feet is pushed
    /// back to level. Default: [`Controller::reset`].
    fn hold_on_floor(&mut self) {
        self.reset();
    }
    /// On the floor with a climb asked, not yet let go: as
    /// [`Controller::hold_on_floor`], except that the height loop runs, so
    /// its integrators ramp the thrust up until the vehicle lifts (PX4's
    /// take-off ramp, MPC_TKO_RAMP_T). The attitude and horizontal loops stay
    /// held: the floor holds the vehicle level, and the attitude loops'
    /// integrators (k1² = 3.1e4 1/s⁴, Table 1) would wind up on the smallest
    /// bias of the attitude estimate. Default: [`Controller::hold_on_floor`].
    fn hold_on_floor_climbing(&mut self) {
        self.hold_on_floor();
    }
    /// Start the horizontal position loops' integrators at the world
    /// acceleration `trim_mps2` (x, y; m/s²) they would reach in a hover:
    /// minus the horizontal acceleration the vehicle feels that it did not
    /// command (the actual model's tilted rotors). Default: ignored.
    fn preload_horizontal_trim(&mut self, _trim_mps2: [f64; 2]) {}
    /// Take new gains and limits (each controller its own of `lars`, `rgtc`)
    /// keeping the internal states, so a change in flight is bumpless (a
    /// ground station tuning a loop).
    fn reconfigure(&mut self, lars: &LarsConfig, rgtc: &RgtcConfig);
}

pub(crate) fn check_inputs(
    state: &VehicleState,
    sp: &FlatOutput,
    dt_s: f64,
) -> Result<(), ControlError> {
    if !(dt_s.is_finite() && dt_s > 0.0 && dt_s <= 1.0) {
        return Err(ControlError::BadPeriod(dt_s));
    }
    let finite = |v: &Vec3| v.iter().all(|x| x.is_finite());
    if !(finite(&state.pos_m)
        && finite(&state.vel_mps)
        && finite(&state.rate_radps)
        && state.rot.iter().all(|x| x.is_finite())
        && sp.is_finite())
    {
        return Err(ControlError::NotFinite);
    }
    Ok(())
}

/// Checks the two limits LARS and RGTC share; the error names `prefix.key`.
pub(crate) fn check_limits(
    prefix: &str,
    tilt_max_deg: f64,
    thrust_max_frac: f64,
) -> Result<(), String> {
    if !(tilt_max_deg > 0.0 && tilt_max_deg < 80.0) {
        return Err(format!(
            "{prefix}.tilt_max_deg: must be in (0, 80) (got {tilt_max_deg})"
        ));
    }
    if !(thrust_max_frac > 0.25 && thrust_max_frac <= 1.0) {
        return Err(format!(
            "{prefix}.thrust_max_frac: must be in (0.25, 1] (got {thrust_max_frac})"
        ));
    }
    Ok(())
}

/// Wraps an angle to (−π, π] (the one definition, in `qball`).
pub use qball::wrap_pi;
