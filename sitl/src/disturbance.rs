//! Wind: a constant world force, a constant body torque and an optional gust.
//!
//! The paper's disturbances d_η, d_ζ (section III) come from the model errors of
//! (28); this module adds external ones for robustness tests. Default: all off.
//!
//! Gust (choice): a first-order Gauss-Markov force per world axis,
//! ġ = −g/τ + noise, discretised exactly per physics step:
//! g_{k+1} = φ g_k + σ √(1 − φ²) n_k, φ = e^{−Δt/τ}, n_k ~ N(0, 1), so the stationary
//! standard deviation is exactly σ for any step. It starts calm (g_0 = 0) and is
//! held constant within a physics step.

use qball::Vec3;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

use crate::checks::{check_finite3, check_non_negative, check_positive, ConfigError};

/// Wind configuration.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DisturbanceConfig {
    /// Constant force in the world frame, N. Choice: 0 (off).
    pub force_world_n: [f64; 3],
    /// Constant torque in the body frame, N·m. Choice: 0 (off).
    pub torque_body_nm: [f64; 3],
    /// Enable the Gauss-Markov gust force. Choice: false (off).
    pub gust_enabled: bool,
    /// Stationary standard deviation σ of the gust force per world axis, N.
    /// Choice: (0.2, 0.2, 0.1) N ≈ 1.5 % of the weight horizontally, a light
    /// indoor draught.
    pub gust_std_n: [f64; 3],
    /// Correlation time τ of the gust, s. Choice: 1 s, slower than the position
    /// loop (k1 = 3, Table 1) so it acts as a wandering bias.
    pub gust_time_constant_s: f64,
}

impl Default for DisturbanceConfig {
    fn default() -> Self {
        Self {
            force_world_n: [0.0; 3],
            torque_body_nm: [0.0; 3],
            gust_enabled: false,
            gust_std_n: [0.2, 0.2, 0.1],
            gust_time_constant_s: 1.0,
        }
    }
}

impl DisturbanceConfig {
    /// Checks every key under `prefix`.
    pub fn validate(&self, prefix: &str) -> Result<(), ConfigError> {
        check_finite3(&format!("{prefix}.force_world_n"), &self.force_world_n)?;
        check_finite3(&format!("{prefix}.torque_body_nm"), &self.torque_body_nm)?;
        for (i, s) in self.gust_std_n.iter().enumerate() {
            check_non_negative(&format!("{prefix}.gust_std_n[{i}]"), *s)?;
        }
        check_positive(
            &format!("{prefix}.gust_time_constant_s"),
            self.gust_time_constant_s,
        )?;
        Ok(())
    }
}

/// The wind acting during one physics step.
#[derive(Debug, Clone)]
pub struct Disturbance {
    force_world_n: Vec3,
    torque_body_nm: Vec3,
    gust_enabled: bool,
    phi: f64,
    drive_std_n: Vec3,
    gust_n: Vec3,
    rng: ChaCha8Rng,
}

impl Disturbance {
    /// Assumes `cfg` validated. `seed` drives the gust only.
    pub fn new(cfg: &DisturbanceConfig, dt_s: f64, seed: u64) -> Self {
        let phi = (-dt_s / cfg.gust_time_constant_s).exp();
        let drive = (1.0 - phi * phi).max(0.0).sqrt();
        Self {
            force_world_n: Vec3::from(cfg.force_world_n),
            torque_body_nm: Vec3::from(cfg.torque_body_nm),
            gust_enabled: cfg.gust_enabled,
            phi,
            drive_std_n: Vec3::from(cfg.gust_std_n) * drive,
            gust_n: Vec3::zeros(),
            rng: ChaCha8Rng::seed_from_u64(seed),
        }
    }

    /// Advances the gust by one physics step.
    #[inline]
    pub fn step(&mut self) {
        if self.gust_enabled {
            let n = Vec3::new(
                StandardNormal.sample(&mut self.rng),
                StandardNormal.sample(&mut self.rng),
                StandardNormal.sample(&mut self.rng),
            );
            self.gust_n = self.gust_n * self.phi + self.drive_std_n.component_mul(&n);
        }
    }

    /// Current gust force, world frame, N.
    pub fn gust_n(&self) -> Vec3 {
        self.gust_n
    }

    /// Total wind force (constant + gust), world frame, N.
    #[inline]
    pub fn force_world_n(&self) -> Vec3 {
        self.force_world_n + self.gust_n
    }

    /// Constant wind torque, body frame, N·m.
    #[inline]
    pub fn torque_body_nm(&self) -> Vec3 {
        self.torque_body_nm
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn gusty(tau: f64) -> DisturbanceConfig {
        DisturbanceConfig {
            gust_enabled: true,
            gust_time_constant_s: tau,
            ..DisturbanceConfig::default()
        }
    }

    #[test]
    fn gust_has_the_configured_stationary_variance() {
        // τ = 10 ms over 1000 s: ~T/(2τ) = 5e4 independent samples, so the variance
        // estimate has relative std √(2/5e4) ≈ 0.6 %; bound 5 %.
        let mut d = Disturbance::new(&gusty(0.01), 1e-3, 7);
        let n = 1_000_000;
        let (mut sum, mut sum2) = (0.0, 0.0);
        for _ in 0..n {
            d.step();
            let x = d.gust_n().x;
            sum += x;
            sum2 += x * x;
        }
        let mean = sum / n as f64;
        let var = sum2 / n as f64 - mean * mean;
        assert!((var / 0.04 - 1.0).abs() < 0.05, "var {var}");
        assert!(mean.abs() < 0.01, "mean {mean}");
    }

    #[test]
    fn same_seed_same_gusts_different_seed_different() {
        let cfg = gusty(1.0);
        let mut a = Disturbance::new(&cfg, 1e-3, 42);
        let mut b = Disturbance::new(&cfg, 1e-3, 42);
        let mut c = Disturbance::new(&cfg, 1e-3, 43);
        let mut differs = 0;
        for _ in 0..1000 {
            a.step();
            b.step();
            c.step();
            assert_eq!(a.force_world_n(), b.force_world_n());
            if a.force_world_n() != c.force_world_n() {
                differs += 1;
            }
        }
        assert_eq!(differs, 1000);
    }

    #[test]
    fn off_by_default() {
        let mut d = Disturbance::new(&DisturbanceConfig::default(), 1e-3, 1);
        for _ in 0..100 {
            d.step();
        }
        assert_eq!(d.force_world_n(), Vec3::zeros());
        assert_eq!(d.torque_body_nm(), Vec3::zeros());
    }
}
