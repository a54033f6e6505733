//! Smooth transfer between two flat states: a quintic in time per axis and in
//! heading.
//!
//! Appendix B: the vehicle "is commanded to hover at a height above the
//! starting position, then commanded to move to a starting point". The lab did
//! that with set-point steps; §V notes that "large step changes in all
//! commanded variables will often hit the saturation limits". A quintic
//! p(t) = Σ cᵢ tⁱ, i = 0..5, is the lowest-order polynomial that matches
//! position, velocity and acceleration at both ends, so the reference is C²
//! across the joins (the commanded thrust, which depends on p̈, has no step).
//! Jerk and snap come from the polynomial's derivatives; they are not matched
//! at the ends (that would need a degree-9 polynomial), so they step at the
//! joins: acceptable because the controller only feeds them forward.
//!
//! Heading travels the short way: the start heading is replaced by the angle
//! equivalent to it (mod 2π) within π of the end heading, so the transfer ends
//! exactly on the target heading value and never turns more than half a turn.
//!
//! Duration ([`Transfer::with_limits`]): for a rest-to-rest quintic over a
//! distance d in time T, the peak speed is (15/8)·d/T (at τ = ½) and the peak
//! acceleration (10/√3)·d/T² (at τ = (3 − √3)/6). T starts at the smallest
//! value meeting both limits (and the heading-rate limit, and a minimum
//! duration); since the boundary velocities/accelerations are generally
//! non-zero, the polynomial is then sampled and T grown by 10 % until the
//! sampled peaks respect the limits (raised to the boundary values themselves
//! when those already exceed them), at most 40 times (×45).

use crate::flat::{FlatOutput, Trajectory};
use crate::validate::{positive, PlanError};
use nalgebra::Vector3;

/// Peak speed of a rest-to-rest quintic, in units of d/T: 30τ²(1−τ)² at τ = ½.
pub const QUINTIC_PEAK_SPEED: f64 = 1.875;
/// Peak acceleration of a rest-to-rest quintic, in units of d/T²: 10/√3.
pub const QUINTIC_PEAK_ACC: f64 = 5.773_502_691_896_258;

/// A degree-5 polynomial in local time t ∈ [0, T].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Quintic {
    /// Coefficients c₀..c₅ of p(t) = Σ cᵢ tⁱ.
    pub coeffs: [f64; 6],
}

impl Quintic {
    /// The quintic with p, ṗ, p̈ = `start` at t = 0 and `end` at t = T
    /// (standard closed form, h = p₁ − p₀):
    /// c₃ = (20h − (8v₁ + 12v₀)T − (3a₀ − a₁)T²)/(2T³),
    /// c₄ = (−30h + (14v₁ + 16v₀)T + (3a₀ − 2a₁)T²)/(2T⁴),
    /// c₅ = (12h − 6(v₁ + v₀)T + (a₁ − a₀)T²)/(2T⁵).
    pub fn new(start: [f64; 3], end: [f64; 3], duration_s: f64) -> Self {
        let [p0, v0, a0] = start;
        let [p1, v1, a1] = end;
        let t = duration_s;
        let h = p1 - p0;
        let t2 = t * t;
        let t3 = t2 * t;
        Self {
            coeffs: [
                p0,
                v0,
                0.5 * a0,
                (20.0 * h - (8.0 * v1 + 12.0 * v0) * t - (3.0 * a0 - a1) * t2) / (2.0 * t3),
                (-30.0 * h + (14.0 * v1 + 16.0 * v0) * t + (3.0 * a0 - 2.0 * a1) * t2)
                    / (2.0 * t3 * t),
                (12.0 * h - 6.0 * (v1 + v0) * t + (a1 - a0) * t2) / (2.0 * t3 * t2),
            ],
        }
    }

    /// The `n`-th time derivative at `t_s` (Horner on the differentiated
    /// coefficients; zero for n > 5).
    pub fn deriv(&self, n: usize, t_s: f64) -> f64 {
        let mut acc = 0.0;
        for i in (n..6).rev() {
            // i! / (i − n)!
            let falling: f64 = ((i - n + 1)..=i).map(|k| k as f64).product();
            acc = acc * t_s + falling * self.coeffs[i];
        }
        acc
    }

    /// Value and derivatives 1..=4 at `t_s`.
    pub fn derivs(&self, t_s: f64) -> [f64; 5] {
        [0, 1, 2, 3, 4].map(|n| self.deriv(n, t_s))
    }
}

/// Limits used to pick a transfer duration (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TransferLimits {
    /// Peak speed, m/s.
    pub max_speed_mps: f64,
    /// Peak acceleration, m/s².
    pub max_acc_mps2: f64,
    /// Peak heading rate, rad/s.
    pub max_yaw_rate_radps: f64,
    /// Shortest duration, s.
    pub min_duration_s: f64,
}

impl Default for TransferLimits {
    /// 0.5 m/s, 0.5 m/s², 0.5 rad/s, 2 s: gentle for a 3 m lab and a vehicle
    /// with thrust-to-weight 1.75 (0.5 m/s² is 5 % of g, leaving nearly all the
    /// thrust margin to the feedback).
    fn default() -> Self {
        Self {
            max_speed_mps: 0.5,
            max_acc_mps2: 0.5,
            max_yaw_rate_radps: 0.5,
            min_duration_s: 2.0,
        }
    }
}

/// A quintic transfer from one flat state to another over `duration_s`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Transfer {
    axes: [Quintic; 3],
    yaw: Quintic,
    duration_s: f64,
    to: FlatOutput,
}

/// An angle wrapped to (−π, π] (the one definition, in `qball`).
pub use qball::wrap_pi;

impl Transfer {
    /// Transfer from `from` to `to` over `duration_s` (> 0, finite).
    pub fn new(from: &FlatOutput, to: &FlatOutput, duration_s: f64) -> Result<Self, PlanError> {
        positive("transfer.duration_s", duration_s)?;
        if !from.is_finite() {
            return Err(PlanError::new("transfer.from", "must be finite", f64::NAN));
        }
        if !to.is_finite() {
            return Err(PlanError::new("transfer.to", "must be finite", f64::NAN));
        }
        let axis = |k: usize| {
            Quintic::new(
                [from.pos_m[k], from.vel_mps[k], from.acc_mps2[k]],
                [to.pos_m[k], to.vel_mps[k], to.acc_mps2[k]],
                duration_s,
            )
        };
        let yaw0 = to.yaw_rad + wrap_pi(from.yaw_rad - to.yaw_rad);
        let yaw = Quintic::new(
            [yaw0, from.yaw_rate_radps, from.yaw_acc_radps2],
            [to.yaw_rad, to.yaw_rate_radps, to.yaw_acc_radps2],
            duration_s,
        );
        Ok(Self {
            axes: [axis(0), axis(1), axis(2)],
            yaw,
            duration_s,
            to: *to,
        })
    }

    /// Transfer with the shortest duration meeting `limits` (module docs).
    pub fn with_limits(
        from: &FlatOutput,
        to: &FlatOutput,
        limits: &TransferLimits,
    ) -> Result<Self, PlanError> {
        positive("transfer.max_speed_mps", limits.max_speed_mps)?;
        positive("transfer.max_acc_mps2", limits.max_acc_mps2)?;
        positive("transfer.max_yaw_rate_radps", limits.max_yaw_rate_radps)?;
        positive("transfer.min_duration_s", limits.min_duration_s)?;
        let d = (to.pos_m - from.pos_m).norm();
        let dyaw = wrap_pi(from.yaw_rad - to.yaw_rad).abs();
        let mut t = limits
            .min_duration_s
            .max(QUINTIC_PEAK_SPEED * d / limits.max_speed_mps)
            .max((QUINTIC_PEAK_ACC * d / limits.max_acc_mps2).sqrt())
            .max(QUINTIC_PEAK_SPEED * dyaw / limits.max_yaw_rate_radps);
        let slack = 1.0 + 1e-9;
        let v_lim = limits
            .max_speed_mps
            .max(from.vel_mps.norm())
            .max(to.vel_mps.norm())
            * slack;
        let a_lim = limits
            .max_acc_mps2
            .max(from.acc_mps2.norm())
            .max(to.acc_mps2.norm())
            * slack;
        let w_lim = limits
            .max_yaw_rate_radps
            .max(from.yaw_rate_radps.abs())
            .max(to.yaw_rate_radps.abs())
            * slack;
        // Grow T until the sampled peaks meet the limits. With non-zero
        // boundary velocity or acceleration a longer T is not always gentler
        // (the boundary terms drift further the longer they act: fuzz finding
        // F1, an orbit's exit ran away to 1 km), so when no T on the way meets
        // them, take the one that exceeds them least.
        let excess = |tr: &Self| {
            let (v, a, w) = tr.sampled_peaks(200);
            (v / v_lim).max(a / a_lim).max(w / w_lim)
        };
        let mut tr = Self::new(from, to, t)?;
        let mut best = (excess(&tr), tr);
        for _ in 0..40 {
            if best.0 <= 1.0 {
                break;
            }
            t *= 1.1;
            tr = Self::new(from, to, t)?;
            let e = excess(&tr);
            if e < best.0 {
                best = (e, tr);
            } else if e > 2.0 * best.0 {
                break; // past the least excess and growing: longer only worsens
            }
        }
        Ok(best.1)
    }

    /// Sampled peaks of |v|, |a| and |ψ̇| on `n` + 1 evenly spaced points of the
    /// polynomial part.
    pub fn sampled_peaks(&self, n: usize) -> (f64, f64, f64) {
        let mut peaks = (0.0f64, 0.0f64, 0.0f64);
        for i in 0..=n {
            let t = self.duration_s * i as f64 / n as f64;
            let v = Vector3::from_fn(|k, _| self.axes[k].deriv(1, t));
            let a = Vector3::from_fn(|k, _| self.axes[k].deriv(2, t));
            peaks.0 = peaks.0.max(v.norm());
            peaks.1 = peaks.1.max(a.norm());
            peaks.2 = peaks.2.max(self.yaw.deriv(1, t).abs());
        }
        peaks
    }

    /// Duration T, s.
    pub fn duration_s(&self) -> f64 {
        self.duration_s
    }

    /// The target state, returned unchanged for t ≥ T.
    pub fn end(&self) -> FlatOutput {
        self.to
    }
}

impl Trajectory for Transfer {
    /// The polynomial for t ∈ [0, T); for t ≥ T the target state itself (so
    /// the switch to the next segment is exact); t < 0 or NaN gives the
    /// polynomial at 0.
    fn sample(&self, t_s: f64) -> FlatOutput {
        if t_s >= self.duration_s {
            return self.to;
        }
        let t = if t_s > 0.0 { t_s } else { 0.0 };
        let [x, y, z] = self.axes.map(|q| q.derivs(t));
        let v = |n: usize| Vector3::new(x[n], y[n], z[n]);
        FlatOutput {
            pos_m: v(0),
            vel_mps: v(1),
            acc_mps2: v(2),
            jerk_mps3: v(3),
            snap_mps4: v(4),
            yaw_rad: self.yaw.deriv(0, t),
            yaw_rate_radps: self.yaw.deriv(1, t),
            yaw_acc_radps2: self.yaw.deriv(2, t),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::trajectory::testutil::{check_fd, times, Bounds};
    use std::f64::consts::TAU;

    fn state(p: [f64; 3], v: [f64; 3], a: [f64; 3], yaw: [f64; 3]) -> FlatOutput {
        FlatOutput {
            pos_m: p.into(),
            vel_mps: v.into(),
            acc_mps2: a.into(),
            yaw_rad: yaw[0],
            yaw_rate_radps: yaw[1],
            yaw_acc_radps2: yaw[2],
            ..FlatOutput::default()
        }
    }

    fn example() -> Transfer {
        let from = state(
            [0.0, 0.0, 1.0],
            [0.1, -0.2, 0.0],
            [0.0, 0.3, -0.1],
            [0.2, 0.1, 0.0],
        );
        let to = state(
            [1.4, 0.3, 0.5],
            [0.0, 1.0, 0.0],
            [-1.0, 0.0, 0.0],
            [-0.3, 0.2, 0.05],
        );
        Transfer::new(&from, &to, 3.7).expect("valid transfer")
    }

    #[test]
    fn boundary_conditions_hold() {
        let tr = example();
        let t = tr.duration_s();
        // Evaluate the polynomial itself at both ends (sample(T) returns the
        // target by construction, so test the coefficients).
        let from = state(
            [0.0, 0.0, 1.0],
            [0.1, -0.2, 0.0],
            [0.0, 0.3, -0.1],
            [0.2, 0.1, 0.0],
        );
        let to = tr.end();
        for k in 0..3 {
            let q = tr.axes[k];
            // O(1) numbers through a 6-term Horner: rounding ~1e-15; 1e-9 required.
            assert!((q.deriv(0, 0.0) - from.pos_m[k]).abs() < 1e-9);
            assert!((q.deriv(1, 0.0) - from.vel_mps[k]).abs() < 1e-9);
            assert!((q.deriv(2, 0.0) - from.acc_mps2[k]).abs() < 1e-9);
            assert!((q.deriv(0, t) - to.pos_m[k]).abs() < 1e-9);
            assert!((q.deriv(1, t) - to.vel_mps[k]).abs() < 1e-9);
            assert!((q.deriv(2, t) - to.acc_mps2[k]).abs() < 1e-9);
        }
        assert!((tr.yaw.deriv(0, 0.0) - 0.2).abs() < 1e-9);
        assert!((tr.yaw.deriv(1, 0.0) - 0.1).abs() < 1e-9);
        assert!((tr.yaw.deriv(0, t) + 0.3).abs() < 1e-9);
        assert!((tr.yaw.deriv(1, t) - 0.2).abs() < 1e-9);
        assert!((tr.yaw.deriv(2, t) - 0.05).abs() < 1e-9);
        // The sampled polynomial just before T is within |v|·δ of the target.
        let s = tr.sample(t - 1e-9);
        assert!((s.pos_m - to.pos_m).amax() < 1e-8);
        assert_eq!(tr.sample(t), to);
    }

    #[test]
    fn derivatives_match_finite_differences() {
        let tr = example();
        let t_end = tr.duration_s();
        // Bounds on |dⁿp| from a dense sample of the polynomial itself (×1.01).
        let grid = times(0.0, t_end, 2001);
        let peak =
            |f: &dyn Fn(f64) -> f64| grid.iter().map(|&t| f(t).abs()).fold(0.0, f64::max) * 1.01;
        let mut pos = [0.0; 7];
        for (n, p) in pos.iter_mut().enumerate() {
            *p = (0..3)
                .map(|k| peak(&|t| tr.axes[k].deriv(n, t)))
                .fold(0.0, f64::max);
        }
        let mut yaw = [0.0; 5];
        for (n, y) in yaw.iter_mut().enumerate() {
            *y = peak(&|t| tr.yaw.deriv(n, t));
        }
        let b = Bounds {
            pos,
            yaw,
            t_max_s: t_end,
        };
        // Interior points only (the sample is clamped outside [0, T]).
        let worst = check_fd(&tr, &times(0.01, t_end - 0.01, 200), &b);
        assert!(worst <= 1.0, "worst ratio {worst}");
    }

    #[test]
    fn heading_takes_the_short_way() {
        let from = state([0.0; 3], [0.0; 3], [0.0; 3], [3.0, 0.0, 0.0]);
        let to = state([0.0; 3], [0.0; 3], [0.0; 3], [-3.0, 0.0, 0.0]);
        let tr = Transfer::new(&from, &to, 2.0).expect("valid");
        // 3 and −3 rad are 2π − 6 ≈ 0.283 rad apart the short way.
        let start = tr.sample(0.0).yaw_rad;
        assert!(
            (start - (-3.0 - (TAU - 6.0))).abs() < 1e-12,
            "start {start}"
        );
        let swept = (tr.sample(2.0).yaw_rad - start).abs();
        assert!((swept - (TAU - 6.0)).abs() < 1e-12);
    }

    #[test]
    fn limits_respected_rest_to_rest() {
        let from = FlatOutput::hold(Vector3::new(0.0, 0.0, 1.0), 0.0);
        let to = FlatOutput::hold(Vector3::new(1.0, 0.5, 1.5), 0.0);
        let lim = TransferLimits::default();
        let tr = Transfer::with_limits(&from, &to, &lim).expect("valid");
        let (v, a, _) = tr.sampled_peaks(2000);
        // Closed form: d = 1.2247 m, T = max(1.875 d/0.5, √(5.7735 d/0.5)) =
        // max(4.59, 3.76) = 4.59 s, peak speed exactly 0.5 m/s.
        let d = (to.pos_m - from.pos_m).norm();
        assert!((tr.duration_s() - 1.875 * d / 0.5).abs() < 1e-12);
        assert!(v <= 0.5 + 1e-9 && v > 0.5 - 1e-6, "v {v}");
        assert!(a <= 0.5, "a {a}");
    }

    #[test]
    fn limits_respected_moving_target() {
        let from = FlatOutput::hold(Vector3::new(0.0, 0.0, 1.5), 0.0);
        // Eq. (30)'s start: (0, 0.5, 1.5) moving at (0.25, 0, 0), acc (0, −0.125, 0).
        let to = state(
            [0.0, 0.5, 1.5],
            [0.25, 0.0, 0.0],
            [0.0, -0.125, 0.0],
            [0.0; 3],
        );
        let lim = TransferLimits::default();
        let tr = Transfer::with_limits(&from, &to, &lim).expect("valid");
        let (v, a, _) = tr.sampled_peaks(2000);
        // The fine grid may find a peak between the 200-point check samples;
        // the curve is smooth, so allow 1 % over.
        assert!(v <= 0.5 * 1.01, "v {v}");
        assert!(a <= 0.5 * 1.01, "a {a}");
        assert!(tr.duration_s() >= 2.0 && tr.duration_s() < 10.0);
    }

    #[test]
    fn bad_duration_is_an_error() {
        let s = FlatOutput::default();
        for d in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            let e = Transfer::new(&s, &s, d).expect_err("must fail");
            assert_eq!(e.key, "transfer.duration_s");
        }
    }
}
