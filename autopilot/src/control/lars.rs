//! The LARS cascade of section III.
//!
//! Outer loops (η): u = C(e_p, e_v) per axis with the compensator (25a)+(25b),
//! in the acceleration form h = g + u_z, f = m h / r33 (9), so that η̈ = u exactly
//! on the nominal model. (9b) as printed, h = mg + u_z, makes u_z a force while
//! (13) divides u_x by h as if both were accelerations; only the acceleration
//! form gives the closed loop (s² + k2 s + k1)² of every loop (docs/model.md).
//!
//! Backstepping (13)-(14): φ = (u_x/h, u_y/h, ξ3d), ζ = ξ − φ, and the inner
//! loops v = C(−ζ, −ζ̇) (+ feed-forward in `Full` mode) are turned into torques by
//! solving (10): A(R) τ + σ(R, ω) = v.
//!
//! Limits: h ∈ [h_min, h_max] from the rotor limits, tilt |(ξ1, ξ2)| ≤ tan θ_max;
//! the loops behind an active limit stop integrating towards it (anti-windup),
//! as do the ξ loops while the mixer sheds roll/pitch or yaw.

use super::chart::{chart, ChartLimits};
use super::compensator::{Compensator, Limit, LoopGains};
use super::{
    check_inputs, wrap_pi, ControlError, ControlOutput, Controller, ControllerKind, ReferenceMode,
    VehicleState,
};
use mission::FlatOutput;
use qball::mixer::Allocation;
use qball::{Airframe, Vec3, Wrench, GRAVITY_MPS2};
use serde::{Deserialize, Serialize};

/// LARS gains and limits. Defaults: Table 1 of the paper; limits are choices.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LarsConfig {
    /// x loop (Table 1): k1 = 3 1/s², k2 = 3.4293 1/s.
    pub x: LoopGains,
    /// y loop (Table 1): k1 = 3, k2 = 2.6944.
    pub y: LoopGains,
    /// z loop (Table 1): k1 = 3, k2 = 2.6944.
    pub z: LoopGains,
    /// ξ1 loop (Table 1): k1 = 176.2, k2 = 26.5481 (a double pole at −13.27 rad/s).
    pub xi1: LoopGains,
    /// ξ2 loop (Table 1): k1 = 176.2, k2 = 26.5481.
    pub xi2: LoopGains,
    /// ξ3 (heading) loop (Table 1): k1 = 26.43, k2 = 10.282.
    pub xi3: LoopGains,
    /// Which parts of the set-point are used. Default: full feed-forward (a mission
    /// flies what it is told); `autopilot repro` flies the paper's position-only mode.
    pub reference: ReferenceMode,
    /// Largest commanded tilt, deg. Choice: 35° (PX4's default MPC_TILTMAX_AIR is 45°).
    pub tilt_max_deg: f64,
    /// Smallest vertical acceleration command h as a fraction of g. Choice: 0.2,
    /// so the vehicle never commands free fall and keeps attitude authority.
    pub accel_min_frac: f64,
    /// Largest total thrust as a fraction of 4·f_max. Choice: 0.9, leaving a
    /// tenth of the rotor range for attitude control.
    pub thrust_max_frac: f64,
    /// Largest rate of the commanded tilt ratios (ξ1d, ξ2d), 1/s (tan of the
    /// tilt per second). Default 1e4: off. Until issue 12 it was 1.5/s, the
    /// patch that let the paper's linear ξ loops fly position steps (a step
    /// asks (13) for the full tilt at once and the torque saturates the
    /// rotors); the set-point shaper (`control::shaping`, all routes, both
    /// controllers) now keeps every step within the rotors' reach, and the
    /// slew only made take-offs worse (docs/model.md, "Set-point shaping").
    /// Kept as an option for set-points that a configuration leaves
    /// unshaped (`shaping.enabled = false`).
    pub tilt_rate_max: f64,
}

impl Default for LarsConfig {
    fn default() -> Self {
        Self {
            x: LoopGains::new(3.0, 3.4293),
            y: LoopGains::new(3.0, 2.6944),
            z: LoopGains::new(3.0, 2.6944),
            xi1: LoopGains::new(176.2, 26.5481),
            xi2: LoopGains::new(176.2, 26.5481),
            xi3: LoopGains::new(26.43, 10.282),
            reference: ReferenceMode::Full,
            tilt_max_deg: 35.0,
            accel_min_frac: 0.2,
            thrust_max_frac: 0.9,
            tilt_rate_max: 1e4,
        }
    }
}

impl LarsConfig {
    /// Checks gains and limits; the error names the key.
    pub fn validate(&self) -> Result<(), String> {
        for (key, g) in [
            ("x", self.x),
            ("y", self.y),
            ("z", self.z),
            ("xi1", self.xi1),
            ("xi2", self.xi2),
            ("xi3", self.xi3),
        ] {
            if !g.is_valid() {
                return Err(format!(
                    "lars.{key}: k1 and k2 must be finite and > 0 (got k1 = {}, k2 = {})",
                    g.k1, g.k2
                ));
            }
        }
        if !(self.accel_min_frac >= 0.0 && self.accel_min_frac < 1.0) {
            return Err(format!(
                "lars.accel_min_frac: must be in [0, 1) (got {})",
                self.accel_min_frac
            ));
        }
        super::check_limits("lars", self.tilt_max_deg, self.thrust_max_frac)?;
        if !(self.tilt_rate_max > 0.0 && self.tilt_rate_max <= 1e6) {
            return Err(format!(
                "lars.tilt_rate_max: must be in (0, 1e6] (got {})",
                self.tilt_rate_max
            ));
        }
        Ok(())
    }
}

/// Index of each loop in [`Lars::loops`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LoopId {
    X = 0,
    Y = 1,
    Z = 2,
    Xi1 = 3,
    Xi2 = 4,
    Xi3 = 5,
}

/// The LARS controller: six compensators around the partially linearised model.
#[derive(Debug, Clone)]
pub struct Lars {
    cfg: LarsConfig,
    /// Nominal model (26) the linearisation uses.
    airframe: Airframe,
    inertia: Vec3,
    limits: ChartLimits,
    loops: [Compensator; 6],
    last_alloc: Option<Allocation>,
    /// The slewed tilt command of the last update (None after a reset: the
    /// next starts from the measured tilt, bumpless).
    xi_cmd: Option<[f64; 2]>,
}

impl Lars {
    pub fn new(cfg: LarsConfig, airframe: Airframe) -> Self {
        let loops = [cfg.x, cfg.y, cfg.z, cfg.xi1, cfg.xi2, cfg.xi3].map(Compensator::new);
        Self {
            cfg,
            airframe,
            inertia: Vec3::from(airframe.inertia_kgm2),
            limits: ChartLimits::default(),
            loops,
            last_alloc: None,
            xi_cmd: None,
        }
    }

    pub fn config(&self) -> &LarsConfig {
        &self.cfg
    }

    /// Replaces gains and limits in flight; integrator states are kept.
    pub fn set_config(&mut self, cfg: LarsConfig) {
        self.cfg = cfg;
        for (c, g) in self
            .loops
            .iter_mut()
            .zip([cfg.x, cfg.y, cfg.z, cfg.xi1, cfg.xi2, cfg.xi3])
        {
            c.set_gains(g);
        }
    }

    /// The six compensators (x, y, z, ξ1, ξ2, ξ3), for logs and tests.
    pub fn loops(&self) -> &[Compensator; 6] {
        &self.loops
    }

    /// Feed-forward φ and its two derivatives for ξ1, ξ2 from the flat output:
    /// φ = a_h / (g + a_z) (the tilt ratios that produce the desired acceleration).
    fn tilt_feed_forward(sp: &FlatOutput) -> ([f64; 2], [f64; 2]) {
        let g = GRAVITY_MPS2;
        let den = (g + sp.acc_mps2.z).max(0.2 * g);
        let (jz, sz) = (sp.jerk_mps3.z, sp.snap_mps4.z);
        let mut rate = [0.0; 2];
        let mut acc = [0.0; 2];
        for k in 0..2 {
            let a = sp.acc_mps2[k];
            let r = (sp.jerk_mps3[k] * den - a * jz) / (den * den);
            rate[k] = r;
            acc[k] = (sp.snap_mps4[k] * den - a * sz) / (den * den) - 2.0 * jz * r / den;
        }
        (rate, acc)
    }
}

impl Controller for Lars {
    fn reconfigure(&mut self, lars: &LarsConfig, _rgtc: &super::RgtcConfig) {
        self.set_config(*lars);
    }

    fn kind(&self) -> ControllerKind {
        ControllerKind::Lars
    }

    fn update(
        &mut self,
        state: &VehicleState,
        sp: &FlatOutput,
        dt_s: f64,
    ) -> Result<ControlOutput, ControlError> {
        check_inputs(state, sp, dt_s)?;
        // The chart first: outside it nothing below is meaningful.
        let cp = chart(&state.rot, &state.rate_radps, &self.inertia, &self.limits)?;
        let r33 = state.rot[(2, 2)];
        let g = GRAVITY_MPS2;
        let m = self.airframe.mass_kg;
        let full = self.cfg.reference == ReferenceMode::Full;

        let e_p = sp.pos_m - state.pos_m;
        let e_v = if full {
            sp.vel_mps - state.vel_mps
        } else {
            -state.vel_mps
        };
        let a_ff = if full { sp.acc_mps2 } else { Vec3::zeros() };
        let alloc = self.last_alloc;

        // Height: thrust law (9) in acceleration form, h = g + u_z, f = m h / r33.
        let h_max = self.cfg.thrust_max_frac * 4.0 * self.airframe.rotor_max_n * r33 / m;
        let h_min = self.cfg.accel_min_frac * g;
        let h_wanted = g + self.loops[LoopId::Z as usize].output(e_p.z, e_v.z) + a_ff.z;
        // The ceiling wins over the floor: when tilted far enough that the
        // thrust limit is below the floor, commanding the floor would exceed
        // the limit (fuzz finding F4).
        let h = h_wanted.min(h_max).max(h_min.min(h_max));
        let mut z_limit = Limit::from_clamp(h_wanted, h);
        if z_limit == Limit::None {
            // The mixer moved the thrust to make room for roll/pitch: do not wind
            // the height loop up against a cut, or down against a raise.
            if let Some(a) = alloc.filter(|a| a.thrust_limited) {
                z_limit = Limit::from_clamp(0.0, a.thrust_shift_n);
            }
        }
        self.loops[LoopId::Z as usize].update_limited(e_p.z, e_v.z, dt_s, z_limit);

        // Horizontal: u_x, u_y and the desired tilt ratios of (13), tilt-limited.
        let ux = self.loops[LoopId::X as usize].output(e_p.x, e_v.x) + a_ff.x;
        let uy = self.loops[LoopId::Y as usize].output(e_p.y, e_v.y) + a_ff.y;
        let mut xi_d = [ux / h, uy / h];
        let tilt = (xi_d[0] * xi_d[0] + xi_d[1] * xi_d[1]).sqrt();
        let tilt_max = self.cfg.tilt_max_deg.to_radians().tan();
        let tilt_limited = tilt > tilt_max;
        if tilt_limited {
            let s = tilt_max / tilt;
            xi_d = [xi_d[0] * s, xi_d[1] * s];
        }
        // Slew the tilt command (LarsConfig::tilt_rate_max); the position
        // loops see a slewed command as a limit too (anti-windup).
        let prev = self.xi_cmd.unwrap_or([cp.xi.x, cp.xi.y]);
        let max_step = self.cfg.tilt_rate_max * dt_s;
        let mut slewed = false;
        for (x, p) in xi_d.iter_mut().zip(prev) {
            let d = *x - p;
            if d.abs() > max_step {
                slewed = true;
                *x = p + max_step.copysign(d);
            }
        }
        self.xi_cmd = Some(xi_d);
        let tilt_limited = tilt_limited || slewed;
        for (id, want, k) in [(LoopId::X, ux, 0usize), (LoopId::Y, uy, 1)] {
            let limit = if tilt_limited {
                Limit::from_clamp(want, xi_d[k] * h)
            } else {
                Limit::None
            };
            self.loops[id as usize].update_limited(e_p[k], e_v[k], dt_s, limit);
        }

        // Inner loops on ζ = ξ − φ (14), with φ's rates and accelerations as feed-forward.
        let (ff_rate, ff_acc) = if full {
            Self::tilt_feed_forward(sp)
        } else {
            ([0.0; 2], [0.0; 2])
        };
        let yaw_acc_ff = if full { sp.yaw_acc_radps2 } else { 0.0 };
        let e_xi = Vec3::new(
            xi_d[0] - cp.xi.x,
            xi_d[1] - cp.xi.y,
            wrap_pi(sp.yaw_rad - cp.xi.z),
        );
        let e_xi_dot = Vec3::new(
            ff_rate[0] - cp.xi_dot.x,
            ff_rate[1] - cp.xi_dot.y,
            sp.yaw_rate_radps - cp.xi_dot.z,
        );
        let rp_limit = if alloc.is_some_and(|a| a.roll_pitch_scale < 1.0) {
            Limit::Both
        } else {
            Limit::None
        };
        let yaw_limit = if alloc.is_some_and(|a| a.yaw_scale < 1.0) {
            Limit::Both
        } else {
            Limit::None
        };
        let v = Vec3::new(
            self.loops[LoopId::Xi1 as usize].update_limited(e_xi.x, e_xi_dot.x, dt_s, rp_limit)
                + ff_acc[0],
            self.loops[LoopId::Xi2 as usize].update_limited(e_xi.y, e_xi_dot.y, dt_s, rp_limit)
                + ff_acc[1],
            self.loops[LoopId::Xi3 as usize].update_limited(e_xi.z, e_xi_dot.z, dt_s, yaw_limit)
                + yaw_acc_ff,
        );

        // Torques from (10): A(R) τ = v − σ.
        let a_inv = cp.a.try_inverse().ok_or(ControlError::Singular)?;
        let torque_nm = a_inv * (v - cp.sigma);
        let thrust_n = m * h / r33;
        if !(thrust_n.is_finite() && torque_nm.iter().all(|t| t.is_finite())) {
            return Err(ControlError::NotFinite);
        }
        Ok(ControlOutput {
            wrench: Wrench {
                thrust_n,
                torque_nm,
            },
            xi_desired: Vec3::new(xi_d[0], xi_d[1], sp.yaw_rad),
            limited: tilt_limited || z_limit != Limit::None,
        })
    }

    fn on_allocation(&mut self, alloc: &Allocation) {
        self.last_alloc = Some(*alloc);
    }

    fn preload_horizontal_trim(&mut self, trim_mps2: [f64; 2]) {
        // In a steady hover x1 carries the trim and x2 = 0 (ẋ1 = x2 at e = 0).
        for (id, t) in [(LoopId::X, trim_mps2[0]), (LoopId::Y, trim_mps2[1])] {
            if t.is_finite() {
                self.loops[id as usize].set_states(t, 0.0);
            }
        }
    }

    fn reset(&mut self) {
        self.loops.iter_mut().for_each(Compensator::reset);
        self.last_alloc = None;
        self.xi_cmd = None;
    }

    fn hold_on_floor(&mut self) {
        self.reset();
        // The slew starts from level, not from the measured tilt: restarted
        // from the measured tilt every tick, the command followed whatever
        // tilt the CoM offset's torque gave a vehicle that had already left
        // the floor (issue 12).
        self.xi_cmd = Some([0.0; 2]);
    }

    fn hold_on_floor_climbing(&mut self) {
        let z = self.loops[LoopId::Z as usize];
        self.hold_on_floor();
        self.loops[LoopId::Z as usize] = z;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use qball::{so3, Mat3};

    fn lars() -> Lars {
        Lars::new(LarsConfig::default(), Airframe::default())
    }

    #[test]
    fn hover_at_the_set_point_needs_mg_and_no_torque() {
        let mut c = lars();
        let s = VehicleState::at_rest(Vec3::new(0.0, 0.0, 1.0));
        let out = c
            .update(&s, &FlatOutput::hold(s.pos_m, 0.0), 0.002)
            .unwrap();
        assert!((out.wrench.thrust_n - 1.4 * GRAVITY_MPS2).abs() < 1e-12);
        assert!(out.wrench.torque_nm.norm() < 1e-12);
    }

    #[test]
    fn position_error_tilts_towards_the_target() {
        let mut c = lars();
        let s = VehicleState::at_rest(Vec3::new(0.0, 0.0, 1.0));
        let out = c
            .update(&s, &FlatOutput::hold(Vec3::new(1.0, 0.0, 1.0), 0.0), 0.002)
            .unwrap();
        // +x needs r13 > 0: a positive pitch torque about body y (rotor 1 at −x up).
        assert!(out.xi_desired.x > 0.0);
        assert!(out.wrench.torque_nm.y > 0.0);
        let out = c
            .update(&s, &FlatOutput::hold(Vec3::new(0.0, 1.0, 1.0), 0.0), 0.002)
            .unwrap();
        // +y needs r23 > 0: a negative roll torque about body x.
        assert!(out.xi_desired.y > 0.0 && out.wrench.torque_nm.x < 0.0);
        let out = c
            .update(&s, &FlatOutput::hold(s.pos_m, 0.5), 0.002)
            .unwrap();
        assert!(
            out.wrench.torque_nm.z > 0.0,
            "positive heading error, positive yaw torque"
        );
    }

    #[test]
    fn tilt_is_limited() {
        let mut c = lars();
        let s = VehicleState::at_rest(Vec3::new(0.0, 0.0, 1.0));
        let far = FlatOutput::hold(Vec3::new(100.0, 100.0, 1.0), 0.0);
        // No slew by default: the first command is at the tilt limit.
        let out = c.update(&s, &far, 0.002).unwrap();
        let tilt = out.xi_desired.x.hypot(out.xi_desired.y).atan().to_degrees();
        assert!((tilt - 35.0).abs() < 1e-9 && out.limited, "tilt {tilt}");
    }

    #[test]
    fn the_optional_slew_limits_the_tilt_rate() {
        let mut c = Lars::new(
            LarsConfig {
                tilt_rate_max: 1.5,
                ..LarsConfig::default()
            },
            Airframe::default(),
        );
        let s = VehicleState::at_rest(Vec3::new(0.0, 0.0, 1.0));
        let far = FlatOutput::hold(Vec3::new(100.0, 100.0, 1.0), 0.0);
        // Slewed from the measured (level) tilt: at most 1.5 · dt per axis.
        let out = c.update(&s, &far, 0.002).unwrap();
        assert!(
            out.xi_desired.x.abs() <= 1.5 * 0.002 + 1e-12,
            "{:?}",
            out.xi_desired
        );
        assert!(
            out.xi_desired.y.abs() <= 1.5 * 0.002 + 1e-12,
            "{:?}",
            out.xi_desired
        );
        assert!(out.limited);
        // Slewed up to the tilt limit (tan 35° / 1.5 per s ≈ 0.47 s), it stays there.
        let mut out = out;
        for _ in 0..500 {
            out = c.update(&s, &far, 0.002).unwrap();
        }
        let tilt = out.xi_desired.x.hypot(out.xi_desired.y).atan().to_degrees();
        assert!((tilt - 35.0).abs() < 1e-9 && out.limited, "tilt {tilt}");
    }

    #[test]
    fn outside_the_chart_is_an_error() {
        let mut c = lars();
        let mut s = VehicleState::at_rest(Vec3::new(0.0, 0.0, 1.0));
        s.rot = so3::exp(&Vec3::new(1.5, 0.0, 0.0));
        assert!(matches!(
            c.update(&s, &FlatOutput::hold(s.pos_m, 0.0), 0.002),
            Err(ControlError::Chart(_))
        ));
        s.rot = Mat3::identity();
        s.vel_mps.x = f64::NAN;
        assert_eq!(
            c.update(&s, &FlatOutput::hold(s.pos_m, 0.0), 0.002),
            Err(ControlError::NotFinite)
        );
        s.vel_mps.x = 0.0;
        assert_eq!(
            c.update(&s, &FlatOutput::hold(s.pos_m, 0.0), 0.0),
            Err(ControlError::BadPeriod(0.0))
        );
    }

    #[test]
    fn torques_realise_the_commanded_xi_acceleration() {
        // With the nominal J, ξ̈ = A τ + σ must equal v (the linearisation is exact).
        let mut c = lars();
        let mut s = VehicleState::at_rest(Vec3::new(0.3, -0.2, 1.0));
        s.rot = so3::exp(&Vec3::new(0.1, -0.15, 0.4));
        s.rate_radps = Vec3::new(0.3, -0.2, 0.1);
        let sp = FlatOutput::hold(Vec3::new(0.0, 0.0, 1.2), 0.2);
        let before = c.loops;
        let out = c.update(&s, &sp, 0.002).unwrap();
        let cp = chart(
            &s.rot,
            &s.rate_radps,
            &Vec3::from(Airframe::default().inertia_kgm2),
            &ChartLimits::default(),
        )
        .unwrap();
        let xi_dd = cp.a * out.wrench.torque_nm + cp.sigma;
        let e = Vec3::new(
            out.xi_desired.x - cp.xi.x,
            out.xi_desired.y - cp.xi.y,
            wrap_pi(0.2 - cp.xi.z),
        );
        let want = Vec3::new(
            before[3].output(e.x, -cp.xi_dot.x),
            before[4].output(e.y, -cp.xi_dot.y),
            before[5].output(e.z, -cp.xi_dot.z),
        );
        assert!((xi_dd - want).norm() < 1e-9, "{xi_dd} vs {want}");
    }
}
