//! Seeded Gaussian noise helpers shared by the sensor models.
//!
//! Every draw comes from a caller-owned `ChaCha8Rng` so the same seed gives the
//! same samples on every platform (ChaCha is portable; `StandardNormal` is the
//! ziggurat of `rand_distr` 0.4, deterministic for a given RNG stream).

use qball::{Mat3, Vec3};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

/// Three independent N(0, std²) draws.
#[inline]
pub fn normal3(rng: &mut ChaCha8Rng, std: f64) -> Vec3 {
    Vec3::new(
        StandardNormal.sample(rng),
        StandardNormal.sample(rng),
        StandardNormal.sample(rng),
    ) * std
}

/// A small random rotation exp(ŵ), w ~ N(0, std² I) (the σ_R noise of Table 3).
#[inline]
pub fn small_rotation(rng: &mut ChaCha8Rng, std_rad: f64) -> Mat3 {
    qball::so3::exp(&normal3(rng, std_rad))
}

/// Inverse of [`qball::so3::exp`] for |angle| < π: the rotation vector of `r`.
pub fn rotation_log(r: &Mat3) -> Vec3 {
    nalgebra::Rotation3::from_matrix_unchecked(*r).scaled_axis()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn log_inverts_exp() {
        let w = Vec3::new(0.01, -0.02, 0.005);
        let back = rotation_log(&qball::so3::exp(&w));
        // Two transcendental round trips: equal to ~1e-17 rad; bound 1e-12.
        assert!((back - w).norm() < 1e-12);
    }

    #[test]
    fn normal3_has_unit_variance_per_axis() {
        // 1e5 samples: the variance estimate has relative std √(2/1e5) = 0.45 %; bound 5 %.
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let n = 100_000;
        let mut sum2 = Vec3::zeros();
        for _ in 0..n {
            let v = normal3(&mut rng, 2.0);
            sum2 += v.component_mul(&v);
        }
        for var in (sum2 / n as f64).iter() {
            assert!((var / 4.0 - 1.0).abs() < 0.05, "{var}");
        }
    }
}
