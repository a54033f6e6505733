//! Set-point shaping (issue 12): one filter between whatever produces the
//! set-point (the Appendix B mission, the ground-station commander, OFFBOARD)
//! and the controller, so that no set-point asks a loop for more than the
//! rotors can give.
//!
//! The paper's loops are linear: a position step asks (13) for the full tilt
//! at once, the ξ loops answer with several times the torque the rotors have,
//! and the vehicle loses height or attitude (docs/model.md, "Set-point
//! shaping"). The shaper passes a set-point through unchanged while it is
//! *continuous*: its position, velocity and acceleration are what the last
//! set-point and its own derivatives predict, within [`ShapingConfig`]'s jump
//! tolerances (a mission trajectory, sampled, is continuous to ~1e-9 m). A jump
//! (a step, a new waypoint, a switch of mode) is absorbed into an *offset*
//! `d = shaped − incoming`, which then returns to zero along a jerk-limited
//! path with nested saturations (PX4's position smoothing does the same job
//! with a time-optimal jerk-limited trajectory):
//!
//! ```text
//!   v_t = −sat_V(k_p d),   a_t = sat_A(k_v (v_t − ḋ)),   d⃛ = sat_J(k_a (a_t − d̈))
//! ```
//!
//! with k_a = 3ω, k_v = ω, k_p = ω/3: unsaturated, the offset decays as
//! (s + ω)³ (a triple real pole: no overshoot). The limits apply to the offset's
//! own speed, acceleration and jerk, horizontal (the norm in x, y, so a step
//! flies a straight line) and vertical apart; a feasible trajectory's own
//! derivatives pass through untouched (`shaped = incoming + d`).
//!
//! Plain struct, no clock: `update` takes the control period.

use mission::FlatOutput;
use qball::Vec3;
use serde::{Deserialize, Serialize};

/// Speed, acceleration and jerk limits of the shaper's offset on one axis group.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ShapingLimits {
    /// Largest speed of the offset, m/s.
    pub speed_mps: f64,
    /// Largest acceleration, m/s².
    pub accel_mps2: f64,
    /// Largest jerk, m/s³.
    pub jerk_mps3: f64,
}

impl ShapingLimits {
    fn validate(&self, key: &str) -> Result<(), String> {
        for (name, v, hi) in [
            ("speed_mps", self.speed_mps, 100.0),
            ("accel_mps2", self.accel_mps2, 100.0),
            ("jerk_mps3", self.jerk_mps3, 10_000.0),
        ] {
            if !(v.is_finite() && v > 0.0 && v <= hi) {
                return Err(format!(
                    "shaping.{key}.{name}: must be in (0, {hi}] (got {v})"
                ));
            }
        }
        Ok(())
    }
}

/// Set-point shaper configuration (`[autopilot.shaping]`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ShapingConfig {
    /// Shape set-point jumps (default). Off: every set-point goes to the
    /// controller as it arrives (the paper's step responses, as flown raw).
    pub enabled: bool,
    /// Bandwidth ω of the offset's return, rad/s: (s + ω)³. Choice: 3 rad/s,
    /// faster than the LARS position loops' poles (−1.7 ± 0.6j, Table 1) so
    /// the shaper adds little lag, slow enough that a 10 cm landing step
    /// (mission `land.step_m`) asks for 0.9 m/s² at most.
    pub bandwidth_radps: f64,
    /// Horizontal limits (the norm in x, y). Choice: 1 m/s (a 3 m lab),
    /// 2 m/s² (a tilt of 11.5° on top of the trajectory's), 2 m/s³ (the
    /// commanded tilt turning at ≈ 0.2 rad/s, 12°/s). The jerk sets the
    /// height dip: measured on the 32 steps (seeds 1-2, docs/results.md) the
    /// worst dip is 1.7 cm at 2 m/s³, 3.8-5 cm at 5 and 5-14 cm at 10: a
    /// faster tilt makes the rotors' lag (15 rad/s, Table 3) show in height.
    pub horizontal: ShapingLimits,
    /// Vertical limits. Choice: 0.5 m/s (the take-off's climb rate), 1.5 m/s²
    /// (a sixth of g: the thrust stays within ±15 % of hover), 10 m/s³.
    pub vertical: ShapingLimits,
    /// A set-point within this distance of its prediction is continuous, m.
    /// Choice: 2 mm, twice the motion capture's 1 mm (Table 3) and 1e6 times
    /// what a sampled trajectory misses by; a position-only stream moving
    /// under 1 m/s at 500 Hz passes through.
    pub jump_pos_m: f64,
    /// The same for the velocity, m/s. Choice: 0.25 m/s: LARS answers a
    /// velocity jump Δv with 2 k2 Δv (Table 1: k2 = 3.43 1/s), 1.7 m/s² at
    /// most, within the horizontal acceleration limit; a velocity-only
    /// stream (OFFBOARD) then flies the speed it asks for rather than
    /// catching up the position the shaped start lost.
    pub jump_vel_mps: f64,
    /// The same for the acceleration, m/s². Choice: 1 m/s², half the
    /// horizontal acceleration limit (an acceleration feed-forward goes to
    /// the thrust direction as it is).
    pub jump_acc_mps2: f64,
    /// Longest period of a set-point stream that holds each sample until the
    /// next (an OFFBOARD stream, a ground station's), s: a stream moving at
    /// v steps by up to v times it, which is not a jump. Each tolerance
    /// above grows by this times the set-point's next derivative. Choice:
    /// 0.05 s (20 Hz; the shipped tests stream at 50 Hz). Without it a 1 m/s
    /// circle streamed at 50 Hz (Table 6) would be shaped at every sample
    /// and lag by ~1 s (3/ω).
    pub stream_period_s: f64,
}

impl Default for ShapingConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            bandwidth_radps: 3.0,
            horizontal: ShapingLimits {
                speed_mps: 1.0,
                accel_mps2: 2.0,
                jerk_mps3: 2.0,
            },
            vertical: ShapingLimits {
                speed_mps: 0.5,
                accel_mps2: 1.5,
                jerk_mps3: 10.0,
            },
            jump_pos_m: 0.002,
            jump_vel_mps: 0.25,
            jump_acc_mps2: 1.0,
            stream_period_s: 0.05,
        }
    }
}

impl ShapingConfig {
    /// Checks every field; the error names the key.
    pub fn validate(&self) -> Result<(), String> {
        if !(self.bandwidth_radps.is_finite()
            && self.bandwidth_radps > 0.0
            && self.bandwidth_radps <= 100.0)
        {
            return Err(format!(
                "shaping.bandwidth_radps: must be in (0, 100] (got {})",
                self.bandwidth_radps
            ));
        }
        self.horizontal.validate("horizontal")?;
        self.vertical.validate("vertical")?;
        for (name, v) in [
            ("jump_pos_m", self.jump_pos_m),
            ("jump_vel_mps", self.jump_vel_mps),
            ("jump_acc_mps2", self.jump_acc_mps2),
            ("stream_period_s", self.stream_period_s),
        ] {
            if !(v.is_finite() && (0.0..=10.0).contains(&v)) {
                return Err(format!("shaping.{name}: must be in [0, 10] (got {v})"));
            }
        }
        Ok(())
    }
}

/// The offset below which the shaper is idle (pass-through), m and m/s, m/s².
const IDLE: f64 = 1e-6;

/// The set-point shaper of one vehicle.
#[derive(Debug, Clone)]
pub struct SetpointShaper {
    cfg: ShapingConfig,
    /// The last incoming set-point (None after a reset: the next passes).
    last_in: Option<FlatOutput>,
    /// Offset d = shaped − incoming: position, velocity, acceleration.
    d_pos: Vec3,
    d_vel: Vec3,
    d_acc: Vec3,
    /// Jumps absorbed since the last reset (for tests and logs).
    jumps: u64,
}

/// The demand `k e` of one loop of the cascade, its horizontal norm at most
/// `h` and its vertical part within ±`z`, and each also at most what the next
/// loop's limit can take out again in time: √(2 b |e|) for the next limit `b`
/// (`b_h`, `b_z`), the time-optimal braking curve, so the speed (or
/// acceleration) stays within its limit when the inner loop is itself
/// limited (without it a jerk-limited acceleration overshoots the speed
/// limit by a²/2J, 20 % at the defaults).
fn demand(e: Vec3, k: f64, (h, b_h): (f64, f64), (z, b_z): (f64, f64)) -> Vec3 {
    let n = e.xy().norm();
    let want = (k * n).min(h).min((2.0 * b_h * n).sqrt());
    let s = if n > 0.0 { want / n } else { 0.0 };
    let ez = e.z.abs();
    let wz = (k * ez).min(z).min((2.0 * b_z * ez).sqrt());
    Vec3::new(e.x * s, e.y * s, wz.copysign(e.z))
}

impl SetpointShaper {
    pub fn new(cfg: ShapingConfig) -> Self {
        Self {
            cfg,
            last_in: None,
            d_pos: Vec3::zeros(),
            d_vel: Vec3::zeros(),
            d_acc: Vec3::zeros(),
            jumps: 0,
        }
    }

    /// New limits in flight; the offset is kept.
    pub fn set_config(&mut self, cfg: ShapingConfig) {
        self.cfg = cfg;
    }

    /// Forgets the offset: the next set-point passes as it comes (the vehicle
    /// is on the floor, disarmed, or another law flies it).
    pub fn reset(&mut self) {
        self.last_in = None;
        self.d_pos = Vec3::zeros();
        self.d_vel = Vec3::zeros();
        self.d_acc = Vec3::zeros();
    }

    /// Held on the floor with no climb asked: the shaper follows `sp` (no
    /// offset), so a climb asked as a jump (a take-off set-point 1 m up at
    /// once) is shaped from where the set-point sat, and a smooth climb passes.
    pub fn hold(&mut self, sp: &FlatOutput) {
        self.reset();
        if sp.is_finite() {
            self.last_in = Some(*sp);
        }
    }

    /// True while an absorbed jump is still being flown out.
    pub fn active(&self) -> bool {
        self.d_pos.norm() > IDLE || self.d_vel.norm() > IDLE || self.d_acc.norm() > IDLE
    }

    /// Jumps absorbed so far.
    pub fn jumps(&self) -> u64 {
        self.jumps
    }

    /// The shaped set-point for the incoming `sp` over the period `dt_s`.
    pub fn update(&mut self, sp: &FlatOutput, dt_s: f64) -> FlatOutput {
        if !(self.cfg.enabled && sp.is_finite() && dt_s.is_finite() && dt_s > 0.0) {
            self.reset();
            return *sp;
        }
        let last = self.last_in.replace(*sp);
        if let Some(l) = last {
            // What the last set-point's own derivatives predict for now.
            let (t, t2, t3) = (dt_s, dt_s * dt_s / 2.0, dt_s * dt_s * dt_s / 6.0);
            let p = l.pos_m + l.vel_mps * t + l.acc_mps2 * t2 + l.jerk_mps3 * t3;
            let v = l.vel_mps + l.acc_mps2 * t + l.jerk_mps3 * t2;
            let a = l.acc_mps2 + l.jerk_mps3 * t;
            let (jp, jv, ja) = (sp.pos_m - p, sp.vel_mps - v, sp.acc_mps2 - a);
            let ts = self.cfg.stream_period_s;
            if jp.norm() > self.cfg.jump_pos_m + ts * sp.vel_mps.norm().max(l.vel_mps.norm())
                || jv.norm()
                    > self.cfg.jump_vel_mps + ts * sp.acc_mps2.norm().max(l.acc_mps2.norm())
                || ja.norm()
                    > self.cfg.jump_acc_mps2 + ts * sp.jerk_mps3.norm().max(l.jerk_mps3.norm())
            {
                // Absorb the jump: the shaped set-point stays where it was.
                self.d_pos -= jp;
                self.d_vel -= jv;
                self.d_acc -= ja;
                self.jumps += 1;
            }
        }
        if !self.active() {
            self.d_pos = Vec3::zeros();
            self.d_vel = Vec3::zeros();
            self.d_acc = Vec3::zeros();
            return *sp;
        }
        let w = self.cfg.bandwidth_radps;
        let (kp, kv, ka) = (w / 3.0, w, 3.0 * w);
        let (h, z) = (&self.cfg.horizontal, &self.cfg.vertical);
        let v_t = demand(
            -self.d_pos,
            kp,
            (h.speed_mps, h.accel_mps2),
            (z.speed_mps, z.accel_mps2),
        );
        let a_t = demand(
            v_t - self.d_vel,
            kv,
            (h.accel_mps2, h.jerk_mps3),
            (z.accel_mps2, z.jerk_mps3),
        );
        let j = demand(
            a_t - self.d_acc,
            ka,
            (h.jerk_mps3, f64::INFINITY),
            (z.jerk_mps3, f64::INFINITY),
        );
        let out = FlatOutput {
            pos_m: sp.pos_m + self.d_pos,
            vel_mps: sp.vel_mps + self.d_vel,
            acc_mps2: sp.acc_mps2 + self.d_acc,
            jerk_mps3: sp.jerk_mps3 + j,
            ..*sp
        };
        // Advance the offset over the period with the jerk held.
        let (t, t2, t3) = (dt_s, dt_s * dt_s / 2.0, dt_s * dt_s * dt_s / 6.0);
        self.d_pos += self.d_vel * t + self.d_acc * t2 + j * t3;
        self.d_vel += self.d_acc * t + j * t2;
        self.d_acc += j * t;
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mission::Trajectory;

    const DT: f64 = 0.002;

    /// A smooth trajectory (Appendix B's Lissajous curve, 0.92 m/s² at most,
    /// with its own derivatives) passes through bit for bit.
    #[test]
    fn a_smooth_trajectory_passes_unchanged() {
        let circle = mission::Lissajous::default();
        let mut s = SetpointShaper::new(ShapingConfig::default());
        for i in 0..20_000 {
            let sp = circle.sample(f64::from(i) * DT);
            let out = s.update(&sp, DT);
            assert_eq!(out, sp, "tick {i}");
        }
        assert_eq!(s.jumps(), 0);
    }

    /// A 2 m step (the worst of the 32 steps) flies within every limit, ends
    /// on the set-point and does not overshoot it.
    #[test]
    fn a_step_is_flown_within_the_limits() {
        let cfg = ShapingConfig::default();
        let mut s = SetpointShaper::new(cfg);
        let from = FlatOutput::hold(Vec3::new(2.4, 0.0, 0.5), 0.0);
        let to = FlatOutput::hold(Vec3::new(0.4, 0.0, 0.5), 0.0);
        assert_eq!(s.update(&from, DT), from);
        let mut last = s.update(&to, DT);
        assert_eq!(last.pos_m, from.pos_m, "the jump is absorbed");
        let (mut vmax, mut amax, mut jmax, mut min_x) = (0f64, 0f64, 0f64, f64::INFINITY);
        let mut settled_at = None;
        for i in 0..5_000 {
            let out = s.update(&to, DT);
            vmax = vmax.max(out.vel_mps.norm());
            amax = amax.max(out.acc_mps2.norm());
            jmax = jmax.max(out.jerk_mps3.norm());
            min_x = min_x.min(out.pos_m.x);
            // Continuous: no tick moves further than the speed limit allows
            // (within 15 %: the braking curves are flown by the next loop,
            // which lags them by 1/k, not exactly).
            assert!((out.pos_m - last.pos_m).norm() <= 1.15 * cfg.horizontal.speed_mps * DT);
            if settled_at.is_none() && (out.pos_m - to.pos_m).norm() < 0.001 {
                settled_at = Some(f64::from(i) * DT);
            }
            last = out;
        }
        assert!(vmax <= 1.15 * cfg.horizontal.speed_mps, "speed {vmax}");
        assert!(amax <= 1.15 * cfg.horizontal.accel_mps2, "accel {amax}");
        assert!(jmax <= cfg.horizontal.jerk_mps3 + 1e-9, "jerk {jmax}");
        assert!(min_x > 0.4 - 1e-4, "overshoot to x = {min_x} (vmax {vmax})");
        // 2 m at 1 m/s plus the jerk-limited ramps and the (s + 3)³ tail
        // to 1 mm: 2-6 s.
        let t = settled_at.expect("settles");
        assert!(t > 2.0 && t < 6.0, "settled after {t} s (vmax {vmax})");
        assert_eq!(last, to, "back to pass-through");
        assert!(!s.active());
        assert_eq!(s.jumps(), 1);
    }

    /// Disabled, or after a reset, set-points pass as they come.
    #[test]
    fn disabled_and_reset_pass_through() {
        let cfg = ShapingConfig {
            enabled: false,
            ..ShapingConfig::default()
        };
        let mut s = SetpointShaper::new(cfg);
        let a = FlatOutput::hold(Vec3::new(0.0, 0.0, 0.5), 0.0);
        let b = FlatOutput::hold(Vec3::new(1.0, 0.0, 0.5), 0.0);
        assert_eq!(s.update(&a, DT), a);
        assert_eq!(s.update(&b, DT), b);
        let mut s = SetpointShaper::new(ShapingConfig::default());
        s.update(&a, DT);
        assert_ne!(s.update(&b, DT), b);
        s.reset();
        assert_eq!(s.update(&b, DT), b);
    }

    /// A 1 m/s circle streamed at 50 Hz, each sample held until the next
    /// (what the commander makes of an OFFBOARD stream), passes unshaped;
    /// a 0.5 m step in that stream is shaped.
    #[test]
    fn a_held_stream_passes_and_a_step_in_it_is_shaped() {
        let mut s = SetpointShaper::new(ShapingConfig::default());
        let sample = |t: f64| FlatOutput {
            pos_m: Vec3::new(t.cos(), t.sin(), 0.5),
            vel_mps: Vec3::new(-t.sin(), t.cos(), 0.0),
            acc_mps2: Vec3::new(-t.cos(), -t.sin(), 0.0),
            ..FlatOutput::default()
        };
        let mut held = sample(0.0);
        for i in 0..5_000 {
            let t = f64::from(i) * DT;
            if i % 10 == 0 {
                held = sample(t);
            }
            assert_eq!(s.update(&held, DT), held, "tick {i}");
        }
        let mut stepped = held;
        stepped.pos_m.x += 0.5;
        assert_ne!(s.update(&stepped, DT).pos_m, stepped.pos_m);
        assert_eq!(s.jumps(), 1);
    }

    #[test]
    fn validation_names_the_key() {
        let mut c = ShapingConfig::default();
        assert!(c.validate().is_ok());
        c.horizontal.jerk_mps3 = 0.0;
        assert!(c
            .validate()
            .unwrap_err()
            .contains("shaping.horizontal.jerk_mps3"));
        let c = ShapingConfig {
            jump_pos_m: f64::NAN,
            ..ShapingConfig::default()
        };
        assert!(c.validate().unwrap_err().contains("shaping.jump_pos_m"));
    }
}
