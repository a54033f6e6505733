//! Running error statistics (Welford), so long flights need no sample buffers.

use qball::Vec3;
use serde::Serialize;

/// Mean, standard deviation, RMS and maximum of a vector error signal.
#[derive(Debug, Clone, Copy, Default)]
pub struct ErrorStats {
    n: u64,
    mean: Vec3,
    m2: Vec3,
    sum_sq_norm: f64,
    max_norm: f64,
}

/// A finished summary.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ErrorSummary {
    pub samples: u64,
    /// Mean error per axis, m.
    pub mean_m: [f64; 3],
    /// Population standard deviation per axis, m.
    pub std_m: [f64; 3],
    /// RMS of the error norm, m.
    pub rms_m: f64,
    /// Largest error norm, m.
    pub max_m: f64,
}

impl ErrorStats {
    pub fn push(&mut self, e: &Vec3) {
        self.n += 1;
        let delta = e - self.mean;
        self.mean += delta / self.n as f64;
        self.m2 += delta.component_mul(&(e - self.mean));
        let norm = e.norm();
        self.sum_sq_norm += norm * norm;
        if norm > self.max_norm || norm.is_nan() {
            self.max_norm = norm;
        }
    }

    pub fn summary(&self) -> ErrorSummary {
        let n = self.n.max(1) as f64;
        let var = self.m2 / n;
        ErrorSummary {
            samples: self.n,
            mean_m: self.mean.into(),
            std_m: [var.x.sqrt(), var.y.sqrt(), var.z.sqrt()],
            rms_m: (self.sum_sq_norm / n).sqrt(),
            max_m: self.max_norm,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_the_two_pass_formulas() {
        let mut s = ErrorStats::default();
        let data: Vec<Vec3> = (0..1000)
            .map(|k| Vec3::new((k as f64).sin(), 0.5, -(k as f64) * 1e-3))
            .collect();
        data.iter().for_each(|e| s.push(e));
        let n = data.len() as f64;
        let mean = data.iter().sum::<Vec3>() / n;
        let var_x = data.iter().map(|e| (e.x - mean.x).powi(2)).sum::<f64>() / n;
        let r = s.summary();
        assert!((r.mean_m[0] - mean.x).abs() < 1e-12 && (r.std_m[0] - var_x.sqrt()).abs() < 1e-12);
        assert!(r.std_m[1] < 1e-12);
        let rms = (data.iter().map(|e| e.norm_squared()).sum::<f64>() / n).sqrt();
        assert!((r.rms_m - rms).abs() < 1e-12);
    }
}
