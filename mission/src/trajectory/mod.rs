//! Analytic reference trajectories: every sample carries position, velocity,
//! acceleration, jerk, snap and heading with two derivatives, all computed in
//! closed form (no numerical differentiation), so a flatness-based controller
//! gets exact feed-forward.
//!
//! Shapes (one module each):
//! - [`Hold`]: a set-point (Table 6 (i)).
//! - [`Circle`]: horizontal circle; covers eq. (30) and Table 6 (ii).
//! - [`HeightCircle`]: Appendix B (i), horizontal circle with a sinusoidal
//!   height command whose frequency is doubled during the motion.
//! - [`VerticalCircle`]: Appendix B (ii), circle in a vertical plane.
//! - [`Lissajous`]: Appendix B (iii), a 3-D Lissajous curve.
//!
//! [`TrajectorySpec`] is the serde-tagged union used in mission files
//! (`type = "circle"`, …). Time `t_s` is seconds since the trajectory's start;
//! the moving shapes are defined for every real `t_s` (negative times simply
//! extrapolate the analytic formula).

mod circle;
mod height_circle;
mod hold;
mod lissajous;
mod vertical_circle;

pub use circle::Circle;
pub use height_circle::HeightCircle;
pub use hold::Hold;
pub use lissajous::Lissajous;
pub use vertical_circle::VerticalCircle;

use crate::flat::{FlatOutput, Trajectory};
use crate::validate::PlanError;
use nalgebra::Vector3;
use serde::de::Error as _;
use serde::{Deserialize, Deserializer, Serialize};

/// One of the trajectory shapes, as written in a mission file.
///
/// Internally tagged: `[plan.track.trajectory]` holds `type = "circle"` (or
/// `hold`, `height_circle`, `vertical_circle`, `lissajous`) next to the
/// shape's own keys; unknown keys are rejected by each shape.
///
/// Serialization is serde's internally tagged form. Deserialization is
/// written by hand with the same format: serde's derived internally tagged
/// enums buffer the table and lose the key of a bad value (a wrong type
/// inside the table would be reported without naming the field). Going
/// through a `toml::Table` keeps the key (`… in `radius_m``).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum TrajectorySpec {
    /// A set-point.
    Hold(Hold),
    /// A horizontal circle.
    Circle(Circle),
    /// Appendix B (i).
    HeightCircle(HeightCircle),
    /// Appendix B (ii).
    VerticalCircle(VerticalCircle),
    /// Appendix B (iii).
    Lissajous(Lissajous),
}

/// The `type` tags, in declaration order.
pub const TRAJECTORY_TYPES: &[&str] = &[
    "hold",
    "circle",
    "height_circle",
    "vertical_circle",
    "lissajous",
];

impl<'de> Deserialize<'de> for TrajectorySpec {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        let mut table = toml::Table::deserialize(deserializer)?;
        let tag = match table.remove("type") {
            Some(toml::Value::String(s)) => s,
            Some(other) => {
                return Err(D::Error::custom(format!(
                    "`type` must be a string, got a {}",
                    other.type_str()
                )))
            }
            None => return Err(D::Error::missing_field("type")),
        };
        let value = toml::Value::Table(table);
        let parsed = match tag.as_str() {
            "hold" => value.try_into().map(Self::Hold),
            "circle" => value.try_into().map(Self::Circle),
            "height_circle" => value.try_into().map(Self::HeightCircle),
            "vertical_circle" => value.try_into().map(Self::VerticalCircle),
            "lissajous" => value.try_into().map(Self::Lissajous),
            other => return Err(D::Error::unknown_variant(other, TRAJECTORY_TYPES)),
        };
        // toml's span-less error reads "message\nin `key`": keep it on one line.
        parsed.map_err(|e| {
            let text = e.to_string();
            D::Error::custom(format!("{tag}: {}", text.trim().replace('\n', " ")))
        })
    }
}

impl TrajectorySpec {
    /// The state at the trajectory's start, `sample(0)`: where a transfer must end.
    pub fn start(&self) -> FlatOutput {
        self.sample(0.0)
    }

    /// The `type` tag as written in a mission file.
    pub fn type_name(&self) -> &'static str {
        match self {
            Self::Hold(_) => "hold",
            Self::Circle(_) => "circle",
            Self::HeightCircle(_) => "height_circle",
            Self::VerticalCircle(_) => "vertical_circle",
            Self::Lissajous(_) => "lissajous",
        }
    }

    /// Check every value; `key` is the path of the trajectory table, e.g.
    /// `plan.track.trajectory`, and errors name `key.field`.
    pub fn validate(&self, key: &str) -> Result<(), PlanError> {
        match self {
            Self::Hold(s) => s.validate(key),
            Self::Circle(s) => s.validate(key),
            Self::HeightCircle(s) => s.validate(key),
            Self::VerticalCircle(s) => s.validate(key),
            Self::Lissajous(s) => s.validate(key),
        }
    }
}

impl Trajectory for TrajectorySpec {
    fn sample(&self, t_s: f64) -> FlatOutput {
        match self {
            Self::Hold(s) => s.sample(t_s),
            Self::Circle(s) => s.sample(t_s),
            Self::HeightCircle(s) => s.sample(t_s),
            Self::VerticalCircle(s) => s.sample(t_s),
            Self::Lissajous(s) => s.sample(t_s),
        }
    }
}

/// Value and first four time derivatives of `amp · sin θ` with θ̇ = `omega`
/// constant: dⁿ/dtⁿ = amp·ωⁿ·sin(θ + nπ/2).
pub(crate) fn sin_derivs(amp: f64, omega: f64, theta: f64) -> [f64; 5] {
    let (s, c) = theta.sin_cos();
    let w2 = omega * omega;
    [
        amp * s,
        amp * omega * c,
        -amp * w2 * s,
        -amp * w2 * omega * c,
        amp * w2 * w2 * s,
    ]
}

/// Value and first four time derivatives of `amp · cos θ` with θ̇ = `omega`.
pub(crate) fn cos_derivs(amp: f64, omega: f64, theta: f64) -> [f64; 5] {
    let (s, c) = theta.sin_cos();
    let w2 = omega * omega;
    [
        amp * c,
        -amp * omega * s,
        -amp * w2 * c,
        amp * w2 * omega * s,
        amp * w2 * w2 * c,
    ]
}

/// Assemble a flat output from per-axis derivative stacks `[p, ṗ, p̈, p⃛, p⁗]`
/// and a constant-rate heading ψ = ψ0 + ψ̇·t (ψ̈ = 0).
pub(crate) fn assemble(
    axes: [[f64; 5]; 3],
    yaw_rad: f64,
    yaw_rate_radps: f64,
    t_s: f64,
) -> FlatOutput {
    let v = |n: usize| Vector3::new(axes[0][n], axes[1][n], axes[2][n]);
    FlatOutput {
        pos_m: v(0),
        vel_mps: v(1),
        acc_mps2: v(2),
        jerk_mps3: v(3),
        snap_mps4: v(4),
        yaw_rad: yaw_rad + yaw_rate_radps * t_s,
        yaw_rate_radps,
        yaw_acc_radps2: 0.0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, PartialEq, Serialize, Deserialize)]
    struct Wrapper {
        trajectory: TrajectorySpec,
    }

    /// Every shape survives TOML serialization and parsing bit for bit (the
    /// hand-written Deserialize reads what the derived Serialize writes).
    #[test]
    fn toml_round_trip_every_shape() {
        let shapes = [
            TrajectorySpec::Hold(Hold {
                pos_m: [0.4, 0.0, 0.5],
                yaw_rad: 0.1,
            }),
            TrajectorySpec::Circle(Circle::paper_eq30()),
            TrajectorySpec::HeightCircle(HeightCircle::default()),
            TrajectorySpec::VerticalCircle(VerticalCircle::default()),
            TrajectorySpec::Lissajous(Lissajous::default()),
        ];
        for (s, name) in shapes.iter().zip(TRAJECTORY_TYPES) {
            assert_eq!(s.type_name(), *name);
            let w = Wrapper { trajectory: *s };
            let text = toml::to_string(&w).expect("serializes");
            assert!(text.contains(&format!("type = \"{name}\"")), "{text}");
            let back: Wrapper = toml::from_str(&text).expect("parses");
            assert_eq!(back, w);
            assert!(s.validate("t").is_ok());
            // start() is sample(0) exactly.
            assert_eq!(s.start(), s.sample(0.0));
        }
    }

    #[test]
    fn appendix_b_shapes_default_from_empty_tables() {
        for (ty, want) in [
            (
                "height_circle",
                TrajectorySpec::HeightCircle(HeightCircle::default()),
            ),
            (
                "vertical_circle",
                TrajectorySpec::VerticalCircle(VerticalCircle::default()),
            ),
            ("lissajous", TrajectorySpec::Lissajous(Lissajous::default())),
        ] {
            let w: Wrapper =
                toml::from_str(&format!("[trajectory]\ntype = \"{ty}\"\n")).expect("parses");
            assert_eq!(w.trajectory, want);
        }
    }
}

/// Shared helpers for the derivative tests of every shape and of the transfer.
#[cfg(test)]
pub(crate) mod testutil {
    use crate::flat::{FlatOutput, Trajectory};
    use nalgebra::Vector3;

    /// Finite-difference step, s. Central differences have truncation error
    /// h²/6·|f'''| and rounding error ~ε·|f|/h; h = 1e-4 s balances the two for
    /// the magnitudes here (both ≲ 1e-9).
    pub const H_S: f64 = 1e-4;

    /// Upper bounds on |dⁿp/dtⁿ| (any axis) for n = 0..=6 and on |dⁿψ/dtⁿ|
    /// for n = 0..=4, over the tested time range. They set the tolerances.
    pub struct Bounds {
        pub pos: [f64; 7],
        pub yaw: [f64; 5],
        /// Largest |t| tested, s (time rounding enters the FD).
        pub t_max_s: f64,
    }

    impl Bounds {
        /// Bounds for a sum of sinusoids: offset `off`, amplitude `amp`,
        /// angular rate ≤ `omega`, heading ψ0 + rate·t.
        pub fn sinusoid(
            off: f64,
            amp: f64,
            omega: f64,
            yaw0: f64,
            yaw_rate: f64,
            t_max_s: f64,
        ) -> Self {
            let mut pos = [0.0; 7];
            for (n, p) in pos.iter_mut().enumerate() {
                *p = amp * omega.powi(n as i32);
            }
            pos[0] += off;
            Self {
                pos,
                yaw: [
                    yaw0.abs() + yaw_rate.abs() * t_max_s,
                    yaw_rate.abs(),
                    0.0,
                    0.0,
                    0.0,
                ],
                t_max_s,
            }
        }
    }

    /// Tolerance for comparing the analytic level-`k` derivative with the
    /// central difference of level `k-1`: twice (truncation h²/6·|f^(k+2)|
    /// + rounding 4ε|f^(k-1)|/h + time rounding ε·t_max·|f^(k)|/h), plus 1e-12.
    fn tol(b: &[f64], k: usize, t_max_s: f64) -> f64 {
        let h = H_S;
        let eps = f64::EPSILON;
        let trunc = h * h / 6.0 * b.get(k + 2).copied().unwrap_or(0.0);
        let round = 4.0 * eps * b[k - 1] / h + eps * t_max_s.max(1.0) * b[k] / h;
        2.0 * (trunc + round) + 1e-12
    }

    fn levels(f: &FlatOutput) -> [Vector3<f64>; 5] {
        [f.pos_m, f.vel_mps, f.acc_mps2, f.jerk_mps3, f.snap_mps4]
    }

    fn yaw_levels(f: &FlatOutput) -> [f64; 3] {
        [f.yaw_rad, f.yaw_rate_radps, f.yaw_acc_radps2]
    }

    /// Assert every analytic derivative matches the central difference of the
    /// level below at each of `times`; returns the worst error ratio seen
    /// (error / tolerance), which must be ≤ 1.
    pub fn check_fd<T: Trajectory>(traj: &T, times: &[f64], b: &Bounds) -> f64 {
        let mut worst: f64 = 0.0;
        for &t in times {
            let lo = traj.sample(t - H_S);
            let hi = traj.sample(t + H_S);
            let mid = traj.sample(t);
            assert!(mid.is_finite(), "non-finite sample at t = {t}");
            let (l, m, u) = (levels(&lo), levels(&mid), levels(&hi));
            for k in 1..5 {
                let fd = (u[k - 1] - l[k - 1]) / (2.0 * H_S);
                let err = (fd - m[k]).amax();
                let tol = tol(&b.pos, k, b.t_max_s);
                assert!(
                    err <= tol,
                    "level {k} at t = {t}: analytic {:?} vs FD {:?}, err {err:e} > tol {tol:e}",
                    m[k],
                    fd
                );
                worst = worst.max(err / tol);
            }
            let (l, m, u) = (yaw_levels(&lo), yaw_levels(&mid), yaw_levels(&hi));
            for k in 1..3 {
                let fd = (u[k - 1] - l[k - 1]) / (2.0 * H_S);
                let err = (fd - m[k]).abs();
                let tol = tol(&b.yaw, k, b.t_max_s);
                assert!(
                    err <= tol,
                    "yaw level {k} at t = {t}: err {err:e} > tol {tol:e}"
                );
                worst = worst.max(err / tol);
            }
        }
        worst
    }

    /// `n` evenly spaced times in [t0, t1].
    pub fn times(t0: f64, t1: f64, n: usize) -> Vec<f64> {
        (0..n)
            .map(|i| t0 + (t1 - t0) * i as f64 / (n - 1) as f64)
            .collect()
    }
}
