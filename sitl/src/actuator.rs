//! Rotor actuators: lead compensator (27) → motor saturation → rotor lag (26b).
//!
//! u_i (commanded force, N) → C(s) = k (s+z)/(s+p) → clamp [0, f_max] → ω_m/(s+ω_m) → f_i.
//!
//! Without saturation C(s)·15/(s+15) = 37.5/(s+37.5): the lead cancels the 15 rad/s
//! rotor pole (26b) and puts a 37.5 rad/s one in its place, as section IV intends.
//!
//! Saturation placement (choice): the clamp acts on the motor command, i.e. the
//! lead's output, because the lead runs in the Qball's motor electronics and the
//! PWM command is what is physically limited to [0, full]. The rotor force then
//! follows through its lag and so also stays in [0, f_max]. A consequence the paper
//! does not discuss: the lead's 2.5× high-frequency gain saturates on any step
//! larger than f_max/2.5 = 2.4 N, so large steps are slower than 37.5 rad/s.
//!
//! Discretisation (choice): the two actuator states per rotor are integrated by the
//! same RK4 as the rigid body (see `plant`), with the command held constant over
//! the physics step (zero-order hold). That keeps one integrator for the whole
//! plant and puts the clamp inside the ODE instead of at step boundaries.
//!
//! Lead realisation: C(s) = k + k(z−p)/(s+p), so with ẋ = −p x + u the output is
//! y = k u + k (z − p) x (DC gain k z / p = 1 for the paper's values).

use serde::{Deserialize, Serialize};

use crate::checks::{check_positive, ConfigError};
use crate::rigid_body::OdeState;

/// Actuator dynamics switches and constants.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ActuatorConfig {
    /// Pass commands through the lead compensator (27). Source: (27); default true.
    pub lead: bool,
    /// Pass the motor command through the rotor lag (26b); off = force equals the
    /// clamped motor command. Source: (26b); default true.
    pub lag: bool,
    /// Lead high-frequency gain k, unitless. Source: (27), 2.5.
    pub lead_gain: f64,
    /// Lead zero z, rad/s. Source: (27), 15 (cancels the rotor pole).
    pub lead_zero_radps: f64,
    /// Lead pole p, rad/s. Source: (27), 37.5.
    pub lead_pole_radps: f64,
    /// Rotor bandwidth ω_m of the lag ω_m/(s+ω_m), rad/s. Source: (26b), 15.
    pub rotor_bandwidth_radps: f64,
}

impl Default for ActuatorConfig {
    fn default() -> Self {
        Self {
            lead: true,
            lag: true,
            lead_gain: 2.5,
            lead_zero_radps: 15.0,
            lead_pole_radps: 37.5,
            rotor_bandwidth_radps: 15.0,
        }
    }
}

impl ActuatorConfig {
    /// Force = command clamped to [0, f_max] (the ideal model (5)-(6)).
    pub fn pass_through() -> Self {
        Self {
            lead: false,
            lag: false,
            ..Self::default()
        }
    }

    /// Checks every key under `prefix`.
    pub fn validate(&self, prefix: &str) -> Result<(), ConfigError> {
        check_positive(&format!("{prefix}.lead_gain"), self.lead_gain)?;
        check_positive(&format!("{prefix}.lead_zero_radps"), self.lead_zero_radps)?;
        check_positive(&format!("{prefix}.lead_pole_radps"), self.lead_pole_radps)?;
        check_positive(
            &format!("{prefix}.rotor_bandwidth_radps"),
            self.rotor_bandwidth_radps,
        )?;
        Ok(())
    }
}

/// The two states per rotor (also used as their time derivative).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ActuatorState {
    /// Lead compensator state x_i, N·s.
    pub lead: [f64; 4],
    /// Rotor force f_i (lag output), N. Unused when the lag is off.
    pub force_n: [f64; 4],
}

impl OdeState for ActuatorState {
    type Derivative = ActuatorState;
    #[inline]
    fn advanced(&self, d: &ActuatorState, h: f64) -> Self {
        Self {
            lead: std::array::from_fn(|i| self.lead[i] + d.lead[i] * h),
            force_n: std::array::from_fn(|i| self.force_n[i] + d.force_n[i] * h),
        }
    }
}

/// Largest command magnitude the plant accepts, N. Choice: keeps the lead state
/// finite for absurd inputs; 1e6 N is far beyond anything f_max = 6 N can follow.
pub const COMMAND_LIMIT_N: f64 = 1e6;

/// Replaces non-finite commands by 0 and limits the magnitude to [`COMMAND_LIMIT_N`].
#[inline]
pub fn sanitize(cmd: &[f64; 4]) -> [f64; 4] {
    std::array::from_fn(|i| {
        let u = cmd[i];
        if u.is_finite() {
            u.clamp(-COMMAND_LIMIT_N, COMMAND_LIMIT_N)
        } else {
            0.0
        }
    })
}

/// The compiled actuator model for one vehicle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Actuators {
    lead: bool,
    lag: bool,
    k: f64,
    z: f64,
    p: f64,
    wm: f64,
    f_max: f64,
}

impl Actuators {
    /// `rotor_max_n`: f_max, the motor limit (qball `Airframe::rotor_max_n`).
    pub fn new(cfg: &ActuatorConfig, rotor_max_n: f64) -> Self {
        Self {
            lead: cfg.lead,
            lag: cfg.lag,
            k: cfg.lead_gain,
            z: cfg.lead_zero_radps,
            p: cfg.lead_pole_radps,
            wm: cfg.rotor_bandwidth_radps,
            f_max: rotor_max_n,
        }
    }

    /// Clamped motor command of rotor i (lead output, or the command itself), N.
    #[inline]
    fn motor(&self, s: &ActuatorState, u: &[f64; 4], i: usize) -> f64 {
        let y = if self.lead {
            self.k * u[i] + self.k * (self.z - self.p) * s.lead[i]
        } else {
            u[i]
        };
        // max/min (not clamp) so a NaN can never pass: f64::max(NaN, 0) = 0.
        y.max(0.0).min(self.f_max)
    }

    /// Rotor forces f_i applied to the body, N, each in [0, f_max].
    #[inline]
    pub fn forces_n(&self, s: &ActuatorState, u: &[f64; 4]) -> [f64; 4] {
        if self.lag {
            // The exact lag output of an input in [0, f_max] stays there; the clamp
            // only removes RK4 round-off at the limits.
            s.force_n.map(|f| f.max(0.0).min(self.f_max))
        } else {
            std::array::from_fn(|i| self.motor(s, u, i))
        }
    }

    /// ẋ_i = −p x_i + u_i; ḟ_i = ω_m (clamp(y_i) − f_i).
    #[inline]
    pub fn derivative(&self, s: &ActuatorState, u: &[f64; 4]) -> ActuatorState {
        let mut d = ActuatorState::default();
        for i in 0..4 {
            if self.lead {
                d.lead[i] = -self.p * s.lead[i] + u[i];
            }
            if self.lag {
                d.force_n[i] = self.wm * (self.motor(s, u, i) - s.force_n[i]);
            }
        }
        d
    }

    /// The equilibrium that delivers `forces_n` (each clamped to [0, f_max]),
    /// e.g. to start a scenario in hover without an actuator transient.
    pub fn steady_state(&self, forces_n: &[f64; 4]) -> ActuatorState {
        let f = forces_n.map(|f| if f.is_finite() { f } else { 0.0 }.clamp(0.0, self.f_max));
        // DC gain of the lead: k z / p.
        let dc = if self.lead {
            self.k * self.z / self.p
        } else {
            1.0
        };
        ActuatorState {
            lead: f.map(|fi| fi / dc / self.p),
            force_n: f,
        }
    }

    /// Command u that holds `forces_n` at steady state (inverse DC gain).
    pub fn steady_command(&self, force_n: f64) -> f64 {
        if self.lead {
            force_n * self.p / (self.k * self.z)
        } else {
            force_n
        }
    }

    /// One RK4 step of the actuators alone (the plant integrates them jointly).
    pub fn step(&self, s: &ActuatorState, u: &[f64; 4], dt_s: f64) -> ActuatorState {
        let u = sanitize(u);
        crate::rigid_body::rk4(s, dt_s, |x| self.derivative(x, &u))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(act: &Actuators, u: [f64; 4], seconds: f64, dt: f64) -> Vec<[f64; 4]> {
        let mut s = ActuatorState::default();
        let n = (seconds / dt).round() as usize;
        let mut out = Vec::with_capacity(n);
        for _ in 0..n {
            s = act.step(&s, &u, dt);
            out.push(act.forces_n(&s, &u));
        }
        out
    }

    #[test]
    fn cascade_step_is_first_order_at_37_5() {
        let act = Actuators::new(&ActuatorConfig::default(), 6.0);
        let dt = 1e-3;
        // 1 N step: lead peak 2.5 N < f_max, no saturation.
        let out = run(&act, [1.0; 4], 0.5, dt);
        let mut worst: f64 = 0.0;
        for (k, f) in out.iter().enumerate() {
            let t = (k + 1) as f64 * dt;
            let exact = 1.0 - (-37.5 * t).exp();
            worst = worst.max((f[0] - exact).abs());
        }
        // RK4 global error on a mode λ: ≈ (λh)^4/(120 e) = 6e-9 at λh = 0.0375, plus
        // the (cancelling) 15 rad/s modes: bound 5e-8.
        assert!(worst < 5e-8, "max error {worst:e}");
        // DC gain 1 (after 0.5 s = 18.75 time constants, e^-18.75 = 7e-9).
        assert!((out.last().unwrap()[0] - 1.0).abs() < 1e-7);
    }

    #[test]
    fn lag_alone_is_15_rad_per_s() {
        let cfg = ActuatorConfig {
            lead: false,
            ..ActuatorConfig::default()
        };
        let act = Actuators::new(&cfg, 6.0);
        let out = run(&act, [2.0; 4], 0.2, 1e-3);
        let t: f64 = 0.2;
        let exact = 2.0 * (1.0 - (-15.0 * t).exp());
        assert!((out.last().unwrap()[0] - exact).abs() < 1e-8);
    }

    #[test]
    fn saturation_and_negative_commands() {
        let act = Actuators::new(&ActuatorConfig::default(), 6.0);
        let out = run(&act, [100.0, -5.0, 5.9, f64::NAN], 2.0, 1e-3);
        for f in &out {
            for fi in f {
                assert!((0.0..=6.0).contains(fi), "{fi}");
            }
            assert_eq!(f[1], 0.0, "negative command gives zero force");
            assert_eq!(f[3], 0.0, "NaN command treated as 0");
        }
        // Large command: the force reaches f_max (lag settles to within e^-30).
        assert!((out.last().unwrap()[0] - 6.0).abs() < 1e-9);
        // 5.9 N: the lead output (14.75 N at the step) saturates, so the rise is
        // slower than 1 - e^{-37.5 t}; it still settles at 5.9 N (DC gain 1).
        let f_at_40ms = out[39][2];
        assert!(f_at_40ms < 5.9 * (1.0 - (-37.5f64 * 0.04).exp()) - 0.1);
        assert!((out.last().unwrap()[2] - 5.9).abs() < 1e-6);
    }

    #[test]
    fn switches_off_give_the_clamped_command() {
        let act = Actuators::new(&ActuatorConfig::pass_through(), 6.0);
        let s = ActuatorState::default();
        assert_eq!(
            act.forces_n(&s, &[1.5, -1.0, 7.0, 6.0]),
            [1.5, 0.0, 6.0, 6.0]
        );
        // Lead on, lag off: output jumps by the high-frequency gain 2.5.
        let cfg = ActuatorConfig {
            lag: false,
            ..ActuatorConfig::default()
        };
        let act = Actuators::new(&cfg, 6.0);
        assert_eq!(act.forces_n(&s, &[1.0; 4]), [2.5; 4]);
    }

    #[test]
    fn steady_state_is_an_equilibrium() {
        let act = Actuators::new(&ActuatorConfig::default(), 6.0);
        let f = [3.5, 3.4, 3.3, 3.6];
        let s = act.steady_state(&f);
        let u = f.map(|fi| act.steady_command(fi));
        let d = act.derivative(&s, &u);
        for i in 0..4 {
            assert!(d.lead[i].abs() < 1e-12 && d.force_n[i].abs() < 1e-12);
            assert!((u[i] - f[i]).abs() < 1e-12, "paper lead has DC gain 1");
        }
    }
}
