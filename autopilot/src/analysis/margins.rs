//! Discrete-time stability margins of one LARS loop.
//!
//! The loop: compensator (25a)+(25b) as implemented (held errors, exact
//! integrators), a zero-order hold, the actuator (lead (27) × rotor lag (26b) =
//! 37.5/(s+37.5) without saturation), an optional whole-sample delay, and the
//! double integrator the linearisation leaves (ÿ = u). The rate error is measured
//! (gyro or velocity sensor), not differentiated, so the loop broken at the plant
//! input is L(z) = C_e(z) P_y(z) + C_ė(z) P_ẏ(z).
//!
//! Reported: gain crossover, phase margin, gain margin (at the −180° crossing
//! above crossover), delay margin, the modulus margin min|1 + L| and whether the
//! closed loop is stable (all eigenvalues of the discrete closed loop inside the
//! unit circle), the definitive check.

use crate::control::LoopGains;
use nalgebra::{DMatrix, Matrix4};
use num_complex::Complex64;
use serde::Serialize;

/// Margins of one loop at one rate.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Margins {
    pub rate_hz: f64,
    pub delay_samples: u32,
    /// Gain crossover |L| = 1, rad/s.
    pub crossover_radps: f64,
    /// Phase margin at the crossover, deg.
    pub phase_margin_deg: f64,
    /// Gain margin above the crossover, dB (infinite if the phase never reaches −180°).
    pub gain_margin_db: f64,
    /// Extra delay the loop tolerates, ms.
    pub delay_margin_ms: f64,
    /// min over frequency of |1 + L|.
    pub modulus_margin: f64,
    /// Largest closed-loop eigenvalue modulus (< 1 is stable).
    pub spectral_radius: f64,
}

/// Actuator bandwidth of lead (27) × lag (26b), rad/s.
pub const ACTUATOR_RADPS: f64 = 37.5;

/// Discrete plant (actuator, ẏ, y) under ZOH at period `t`.
fn plant(t: f64, act: f64) -> (nalgebra::Matrix3<f64>, nalgebra::Vector3<f64>) {
    // States (f, ẏ, y): ḟ = act (u − f), ÿ = f.
    let mut m = Matrix4::<f64>::zeros();
    m[(0, 0)] = -act;
    m[(0, 3)] = act;
    m[(1, 0)] = 1.0;
    m[(2, 1)] = 1.0;
    let e = (m * t).exp();
    (
        e.fixed_view::<3, 3>(0, 0).into_owned(),
        e.fixed_view::<3, 1>(0, 3).into_owned(),
    )
}

/// Compensator as implemented: x' = F x + G (e, ė), u = H x + D (e, ė).
fn compensator(g: LoopGains, t: f64) -> ([[f64; 2]; 2], [[f64; 2]; 2], [f64; 2]) {
    let LoopGains { k1, k2 } = g;
    let f = [[1.0, t], [0.0, 1.0]];
    let gm = [
        [
            t * k1 * k2 + 0.5 * t * t * k1 * k1,
            t * k2 * k2 + 0.5 * t * t * k1 * k2,
        ],
        [t * k1 * k1, t * k1 * k2],
    ];
    (f, gm, [2.0 * k1, 2.0 * k2])
}

fn inv2(m: [[Complex64; 2]; 2]) -> [[Complex64; 2]; 2] {
    let det = m[0][0] * m[1][1] - m[0][1] * m[1][0];
    [
        [m[1][1] / det, -m[0][1] / det],
        [-m[1][0] / det, m[0][0] / det],
    ]
}

/// Loop transfer L(e^{jωT}).
fn loop_gain(g: LoopGains, rate_hz: f64, delay: u32, act: f64, w: f64) -> Complex64 {
    let t = 1.0 / rate_hz;
    let z = Complex64::from_polar(1.0, w * t);
    let (ad, bd) = plant(t, act);
    // P(z) = C (zI − A)⁻¹ B for outputs y (row 2) and ẏ (row 1).
    let mut zi_a = DMatrix::<Complex64>::zeros(3, 3);
    for i in 0..3 {
        for j in 0..3 {
            zi_a[(i, j)] = Complex64::new(-ad[(i, j)], 0.0)
                + if i == j { z } else { Complex64::new(0.0, 0.0) };
        }
    }
    let Some(inv) = zi_a.try_inverse() else {
        return Complex64::new(f64::INFINITY, 0.0);
    };
    let bc = DMatrix::from_iterator(3, 1, bd.iter().map(|b| Complex64::new(*b, 0.0)));
    let x = inv * bc;
    let (p_y, p_v) = (x[(2, 0)], x[(1, 0)]);
    let (f, gm, d) = compensator(g, t);
    let c0 = Complex64::new(0.0, 0.0);
    let zf = [[z - f[0][0], c0 - f[0][1]], [c0 - f[1][0], z - f[1][1]]];
    let zinv = inv2(zf);
    // C_k(z) = D_k + H (zI − F)⁻¹ G[:, k], H = (1, 0).
    let c = |k: usize| Complex64::new(d[k], 0.0) + zinv[0][0] * gm[0][k] + zinv[0][1] * gm[1][k];
    let delay_factor = z.powi(-(delay as i32));
    (c(0) * p_y + c(1) * p_v) * delay_factor
}

/// Spectral radius of the discrete closed loop (plant, compensator, delay line).
fn spectral_radius(g: LoopGains, rate_hz: f64, delay: u32, act: f64) -> f64 {
    let t = 1.0 / rate_hz;
    let (ad, bd) = plant(t, act);
    let (f, gm, d) = compensator(g, t);
    let nd = delay as usize;
    let n = 3 + 2 + nd;
    let mut a = DMatrix::<f64>::zeros(n, n);
    // u = H x_c − D (y, ẏ) (e = −y, ė = −ẏ for r = 0); with a delay line u reaches the plant nd steps later.
    let u_row = {
        let mut r = vec![0.0; n];
        r[3] = 1.0;
        r[2] -= d[0];
        r[1] -= d[1];
        r
    };
    for i in 0..3 {
        for j in 0..3 {
            a[(i, j)] = ad[(i, j)];
        }
    }
    let feed = |a: &mut DMatrix<f64>, row: usize, gain: f64, src: &[f64]| {
        for (j, v) in src.iter().enumerate() {
            a[(row, j)] += gain * v;
        }
    };
    if nd == 0 {
        for i in 0..3 {
            feed(&mut a, i, bd[i], &u_row);
        }
    } else {
        for i in 0..3 {
            a[(i, 5 + nd - 1)] += bd[i];
        }
        feed(&mut a, 5, 1.0, &u_row);
        for k in 1..nd {
            a[(5 + k, 5 + k - 1)] = 1.0;
        }
    }
    // Compensator states: x' = F x + G (−y, −ẏ).
    for i in 0..2 {
        for j in 0..2 {
            a[(3 + i, 3 + j)] = f[i][j];
        }
        a[(3 + i, 2)] -= gm[i][0];
        a[(3 + i, 1)] -= gm[i][1];
    }
    a.complex_eigenvalues()
        .iter()
        .map(|e| e.norm())
        .fold(0.0, f64::max)
}

/// Margins of the loop with gains `g` at `rate_hz`, with `delay` whole samples.
pub fn margins(g: LoopGains, rate_hz: f64, delay: u32) -> Margins {
    margins_with_actuator(g, rate_hz, delay, ACTUATOR_RADPS)
}

/// As [`margins`] with another actuator bandwidth, rad/s.
pub fn margins_with_actuator(g: LoopGains, rate_hz: f64, delay: u32, act: f64) -> Margins {
    let nyquist = std::f64::consts::PI * rate_hz;
    let n = 20_000;
    let (w_lo, w_hi) = (1e-2_f64, nyquist * 0.9999);
    let mut crossover = f64::NAN;
    let mut pm = f64::INFINITY;
    let mut gm_db = f64::INFINITY;
    let mut modulus = f64::INFINITY;
    let mut prev: Option<(f64, Complex64)> = None;
    let mut phase_unwrapped = 0.0;
    for i in 0..=n {
        let w = w_lo * (w_hi / w_lo).powf(i as f64 / n as f64);
        let l = loop_gain(g, rate_hz, delay, act, w);
        modulus = modulus.min((l + 1.0).norm());
        let ph = l.arg();
        if let Some((w0, l0)) = prev {
            let mut d = ph - l0.arg();
            while d > std::f64::consts::PI {
                d -= std::f64::consts::TAU;
            }
            while d < -std::f64::consts::PI {
                d += std::f64::consts::TAU;
            }
            let ph0 = phase_unwrapped;
            phase_unwrapped += d;
            // Gain crossover (last one going down through 1).
            if l0.norm() >= 1.0 && l.norm() < 1.0 {
                crossover = 0.5 * (w0 + w);
                pm = 180.0 + phase_unwrapped.to_degrees().rem_euclid(360.0) - 360.0;
                pm = (pm + 180.0).rem_euclid(360.0) - 180.0;
            }
            // Phase crossing an odd multiple of 180° above crossover: gain margin.
            let k0 = ((ph0.to_degrees() + 180.0) / 360.0).floor();
            let k1 = ((phase_unwrapped.to_degrees() + 180.0) / 360.0).floor();
            if k0 != k1 && !crossover.is_nan() && l.norm() < 1.0 {
                gm_db = gm_db.min(-20.0 * l.norm().log10());
            }
        } else {
            phase_unwrapped = ph;
        }
        prev = Some((w, l));
    }
    Margins {
        rate_hz,
        delay_samples: delay,
        crossover_radps: crossover,
        phase_margin_deg: pm,
        gain_margin_db: gm_db,
        delay_margin_ms: if crossover.is_nan() {
            f64::NAN
        } else {
            pm.to_radians() / crossover * 1e3
        },
        modulus_margin: modulus,
        spectral_radius: spectral_radius(g, rate_hz, delay, act),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fast_sampling_approaches_the_continuous_loop() {
        // Inner ξ loop, Table 1: at 2 kHz the discrete margins are those of the continuous loop.
        let g = LoopGains::new(176.2, 26.5481);
        let fast = margins(g, 2000.0, 0);
        let faster = margins(g, 8000.0, 0);
        assert!(fast.spectral_radius < 1.0);
        assert!((fast.phase_margin_deg - faster.phase_margin_deg).abs() < 2.0);
        // Continuous loop by hand at ω = 38 rad/s: |L| ≈ 1, arg N = −120.3°, actuator −45.4°,
        // so the continuous phase margin is ≈ 14°: little, as the issue warns.
        assert!((faster.phase_margin_deg - 14.3).abs() < 1.0, "{faster:?}");
    }

    #[test]
    fn slower_sampling_and_delay_erode_the_inner_margin() {
        let g = LoopGains::new(176.2, 26.5481);
        let m500 = margins(g, 500.0, 0);
        let m100 = margins(g, 100.0, 0);
        let m100d = margins(g, 100.0, 1);
        assert!(m500.phase_margin_deg > m100.phase_margin_deg);
        assert!(m100.phase_margin_deg > m100d.phase_margin_deg);
        assert!(m500.spectral_radius < 1.0);
        // The documented choice: 500 Hz tolerates one sample of latency, 100 Hz does not.
        assert!(margins(g, 500.0, 1).spectral_radius < 1.0);
        assert!(m100d.spectral_radius > 1.0, "{m100d:?}");
        assert!(
            m100.phase_margin_deg > 0.0 && m100.phase_margin_deg < 6.0,
            "{m100:?}"
        );
    }

    #[test]
    fn outer_loop_without_actuator_is_the_squared_second_order() {
        // With a very fast actuator and fast sampling the closed loop is (s²+k2 s+k1)²: stable.
        let g = LoopGains::new(3.0, 3.4293);
        let m = margins_with_actuator(g, 1000.0, 0, 1e4);
        assert!(
            m.spectral_radius < 1.0 && m.phase_margin_deg > 30.0,
            "{m:?}"
        );
    }
}
