//! The L1-optimal compensator (25a)+(25b) of one loop, as a discrete state space.
//!
//! U(s) = (2k1 s² + k1k2 s + k1²)/s² · E_p(s) + (2k2 s² + k2² s + k1k2)/s² · E_v(s)
//!
//! Realisation (observable form, two integrators):
//!   u   = 2k1 e + 2k2 ė + x1
//!   ẋ1 = x2 + k1k2 e + k2² ė
//!   ẋ2 = k1² e + k1k2 ė
//! On a double integrator ÿ = u with e = r - y, ė = ṙ - ẏ the closed loop is
//! (s² + k2 s + k1)², which is why k1 acts as the spring and k2 as the damper.
//!
//! Discretisation: the errors are held over the control period (zero-order hold),
//! for which the two integrators are integrated exactly.

use serde::{Deserialize, Serialize};

/// The two gains of one loop (Table 1).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LoopGains {
    /// Spring gain k1, 1/s² (rad/s squared): the closed loop is (s² + k2 s + k1)².
    pub k1: f64,
    /// Damping gain k2, 1/s.
    pub k2: f64,
}

impl LoopGains {
    pub const fn new(k1: f64, k2: f64) -> Self {
        Self { k1, k2 }
    }

    /// True when both gains are finite and positive (the closed loop is then stable).
    pub fn is_valid(&self) -> bool {
        self.k1.is_finite() && self.k2.is_finite() && self.k1 > 0.0 && self.k2 > 0.0
    }
}

/// Which limit downstream of a loop is active (for anti-windup).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Limit {
    /// Nothing limits the output: integrate.
    #[default]
    None,
    /// The output is held at its upper limit: do not integrate upwards.
    Upper,
    /// The output is held at its lower limit: do not integrate downwards.
    Lower,
    /// The output is limited in an unknown direction: freeze.
    Both,
}

impl Limit {
    /// The limit hit when a request `wanted` was cut to `got`.
    pub fn from_clamp(wanted: f64, got: f64) -> Self {
        if wanted > got {
            Limit::Upper
        } else if wanted < got {
            Limit::Lower
        } else {
            Limit::None
        }
    }
}

/// One loop's compensator (25a)+(25b) with its two integrator states.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Compensator {
    gains: LoopGains,
    /// First integrator state x1 (units of the output).
    x1: f64,
    /// Second integrator state x2 (output units per second).
    x2: f64,
}

impl Compensator {
    pub fn new(gains: LoopGains) -> Self {
        Self {
            gains,
            x1: 0.0,
            x2: 0.0,
        }
    }

    pub fn gains(&self) -> LoopGains {
        self.gains
    }

    /// Changes the gains keeping the integrator states (the output jumps only
    /// through the proportional terms 2k1 e + 2k2 ė).
    pub fn set_gains(&mut self, gains: LoopGains) {
        self.gains = gains;
    }

    /// Zeroes both integrators.
    pub fn reset(&mut self) {
        self.x1 = 0.0;
        self.x2 = 0.0;
    }

    /// Sets the integrator states: x1 (output units) and x2 (per second).
    pub fn set_states(&mut self, x1: f64, x2: f64) {
        self.x1 = x1;
        self.x2 = x2;
    }

    /// Integrator states (x1, x2).
    pub fn states(&self) -> (f64, f64) {
        (self.x1, self.x2)
    }

    /// The output for errors (e, ė) now, without advancing the states.
    pub fn output(&self, e: f64, e_dot: f64) -> f64 {
        let LoopGains { k1, k2 } = self.gains;
        2.0 * k1 * e + 2.0 * k2 * e_dot + self.x1
    }

    /// Output for (e, ė) now, then advance the integrators over `dt_s` with the
    /// errors held. With `integrate == false` the states are frozen: conditional
    /// integration, the anti-windup used while a limit downstream is active.
    pub fn update(&mut self, e: f64, e_dot: f64, dt_s: f64, integrate: bool) -> f64 {
        let limit = if integrate { Limit::None } else { Limit::Both };
        self.update_limited(e, e_dot, dt_s, limit)
    }

    /// As [`Compensator::update`], freezing the integrators only when they would
    /// push further into the active limit (directional conditional integration).
    pub fn update_limited(&mut self, e: f64, e_dot: f64, dt_s: f64, limit: Limit) -> f64 {
        let u = self.output(e, e_dot);
        // Both integrator inputs have the sign of k1 e + k2 ė (times k1 or k2 > 0).
        let drive = self.gains.k1 * e + self.gains.k2 * e_dot;
        let integrate = match limit {
            Limit::None => true,
            Limit::Both => false,
            Limit::Upper => drive < 0.0,
            Limit::Lower => drive > 0.0,
        };
        if integrate && dt_s > 0.0 {
            let LoopGains { k1, k2 } = self.gains;
            let b1 = k1 * k2 * e + k2 * k2 * e_dot;
            let b2 = k1 * k1 * e + k1 * k2 * e_dot;
            self.x1 += dt_s * (self.x2 + b1) + 0.5 * dt_s * dt_s * b2;
            self.x2 += dt_s * b2;
        }
        u
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix4, Vector4};

    /// Closed loop of ÿ = u with the continuous compensator, state (y, ẏ, x1, x2), r = 0.
    fn continuous_closed_loop(g: LoopGains) -> Matrix4<f64> {
        let LoopGains { k1, k2 } = g;
        // u = -2k1 y - 2k2 ẏ + x1; ẋ1 = x2 - k1k2 y - k2² ẏ; ẋ2 = -k1² y - k1k2 ẏ.
        Matrix4::new(
            0.0,
            1.0,
            0.0,
            0.0, //
            -2.0 * k1,
            -2.0 * k2,
            1.0,
            0.0, //
            -k1 * k2,
            -k2 * k2,
            0.0,
            1.0, //
            -k1 * k1,
            -k1 * k2,
            0.0,
            0.0,
        )
    }

    /// Characteristic polynomial coefficients (monic, highest first) by Faddeev-LeVerrier.
    fn char_poly(a: &Matrix4<f64>) -> [f64; 5] {
        let mut c = [1.0, 0.0, 0.0, 0.0, 0.0];
        let mut m = Matrix4::<f64>::zeros();
        for k in 1..=4 {
            m = a * m + Matrix4::identity() * c[k - 1];
            c[k] = -(a * m).trace() / k as f64;
        }
        c
    }

    #[test]
    fn closed_loop_on_double_integrator_is_squared_second_order() {
        for g in [
            LoopGains::new(3.0, 3.4293),
            LoopGains::new(176.2, 26.5481),
            LoopGains::new(26.43, 10.282),
        ] {
            let c = char_poly(&continuous_closed_loop(g));
            let LoopGains { k1, k2 } = g;
            // (s² + k2 s + k1)² = s⁴ + 2k2 s³ + (k2² + 2k1) s² + 2k1k2 s + k1²
            let want = [1.0, 2.0 * k2, k2 * k2 + 2.0 * k1, 2.0 * k1 * k2, k1 * k1];
            for (got, want) in c.iter().zip(want) {
                assert!(
                    (got - want).abs() <= 1e-9 * want.abs().max(1.0),
                    "{c:?} vs {want:?}"
                );
            }
        }
    }

    #[test]
    fn discrete_implementation_follows_the_continuous_step_response() {
        // Double integrator integrated exactly under ZOH, compensator as implemented.
        let g = LoopGains::new(3.0, 2.6944);
        let dt = 1e-4;
        let mut comp = Compensator::new(g);
        let (mut y, mut v) = (0.0_f64, 0.0_f64);
        let r = 1.0;
        let a = continuous_closed_loop(g);
        let mut worst: f64 = 0.0;
        for k in 1..=200_000 {
            let u = comp.update(r - y, -v, dt, true);
            y += v * dt + 0.5 * u * dt * dt;
            v += u * dt;
            if k % 1000 == 0 {
                let t = k as f64 * dt;
                // Error dynamics from e(0) = 1: state (y - r) starts at -1.
                let x = (a * t).exp() * Vector4::new(-1.0, 0.0, 0.0, 0.0);
                worst = worst.max((y - r - x[0]).abs());
            }
        }
        // ZOH discretisation error is O(dt·|λ|) ~ 1e-4·3 relative to the unit step.
        assert!(worst < 2e-3, "worst deviation {worst}");
        // Type-2 compensator on a double integrator: no steady-state error.
        assert!((y - r).abs() < 1e-6, "final error {}", y - r);
    }

    #[test]
    fn frozen_integrators_do_not_move() {
        let mut comp = Compensator::new(LoopGains::new(3.0, 3.0));
        comp.update(1.0, 0.5, 0.01, false);
        assert_eq!(comp.states(), (0.0, 0.0));
        comp.update(1.0, 0.5, 0.01, true);
        assert!(comp.states().0 > 0.0);
        let before = comp.states();
        // At the upper limit a positive error may not wind up, a negative one may unwind.
        comp.update_limited(1.0, 0.0, 0.01, Limit::Upper);
        assert_eq!(comp.states(), before);
        comp.update_limited(-1.0, 0.0, 0.01, Limit::Upper);
        assert!(comp.states().1 < before.1);
    }

    #[test]
    fn rejects_a_constant_disturbance() {
        // ÿ = u + d: the double integral action must remove the offset entirely.
        let g = LoopGains::new(3.0, 3.4293);
        let dt = 1e-3;
        let mut comp = Compensator::new(g);
        let (mut y, mut v) = (0.0_f64, 0.0_f64);
        for _ in 0..40_000 {
            let u = comp.update(-y, -v, dt, true) + 0.7;
            y += v * dt + 0.5 * u * dt * dt;
            v += u * dt;
        }
        assert!(y.abs() < 1e-6, "offset {y}");
    }
}
