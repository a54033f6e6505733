//! From motion-capture and gyroscope samples to the controller's state.
//!
//! Position and attitude come from motion capture (100 Hz in the lab), the body
//! rate from the gyroscope. The linear velocity is either measured (section IV's
//! simulations corrupt a velocity reading with σ_ṗ² noise) or obtained as in the
//! lab (section V) by differentiating position through H(s) = 40 s / (s + 40),
//! discretised by Tustin at the motion-capture rate (the Simulink default).
//!
//! Between motion-capture samples, at the faster control rate, position is
//! extrapolated with the velocity and attitude is propagated with the gyro
//! (R ← R exp(ω̂ dt)); each new sample replaces both (no blending, as the lab did).

use crate::control::VehicleState;
use qball::{so3, Mat3, Vec3};
use serde::{Deserialize, Serialize};

/// Where the linear velocity comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum VelocitySource {
    /// The velocity reading of the motion-capture sample, raw (section IV, simulation).
    Sensor,
    /// Filtered differentiation of position, H(s) = 40s/(s+40) (section V, lab).
    Differentiation,
    /// The velocity reading fused with the accelerometer: v̂ integrates R a_meas − g e3
    /// at the IMU rate and is pulled towards each velocity reading with bandwidth
    /// `fused_bandwidth_radps` (a complementary filter: reading below, inertial above).
    /// Default: with the raw Table 3 reading (σ = 0.1 m/s at 100 Hz) the outer
    /// loops' 2k2 gain turns it into ±4° tilt commands and the rotors saturate on
    /// 59 % of control ticks (docs/reproduction.md).
    #[default]
    Fused,
}

/// Estimator settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EstimatorConfig {
    /// Velocity source. Default: fused (see [`VelocitySource::Fused`]).
    pub velocity: VelocitySource,
    /// Bandwidth of the differentiating filter, rad/s (section V: 40).
    pub diff_bandwidth_radps: f64,
    /// Crossover of the fused velocity filter, rad/s. Choice: 2 rad/s, below the
    /// outer loops' crossover (~3-5 rad/s) so the reading's noise is averaged over
    /// ~0.5 s while the accelerometer carries the fast part without lag.
    pub fused_bandwidth_radps: f64,
    /// Extrapolate position with velocity between motion-capture samples.
    /// Choice: on; off holds the last sample (a zero-order hold, as in the lab).
    pub extrapolate: bool,
    /// A motion-capture sample older than this is stale, s. Choice: 0.1 s (ten
    /// lab samples): the estimate is then reported as not healthy.
    pub mocap_timeout_s: f64,
}

impl Default for EstimatorConfig {
    fn default() -> Self {
        Self {
            velocity: VelocitySource::Fused,
            diff_bandwidth_radps: 40.0,
            fused_bandwidth_radps: 2.0,
            extrapolate: true,
            mocap_timeout_s: 0.1,
        }
    }
}

impl EstimatorConfig {
    pub fn validate(&self) -> Result<(), String> {
        if !(self.diff_bandwidth_radps.is_finite() && self.diff_bandwidth_radps > 0.0) {
            return Err(format!(
                "estimator.diff_bandwidth_radps: must be > 0 (got {})",
                self.diff_bandwidth_radps
            ));
        }
        if !(self.fused_bandwidth_radps.is_finite() && self.fused_bandwidth_radps > 0.0) {
            return Err(format!(
                "estimator.fused_bandwidth_radps: must be > 0 (got {})",
                self.fused_bandwidth_radps
            ));
        }
        if !(self.mocap_timeout_s.is_finite() && self.mocap_timeout_s > 0.0) {
            return Err(format!(
                "estimator.mocap_timeout_s: must be > 0 (got {})",
                self.mocap_timeout_s
            ));
        }
        Ok(())
    }
}

/// The state estimator (pure: time comes with every sample).
#[derive(Debug, Clone)]
pub struct Estimator {
    cfg: EstimatorConfig,
    /// Last motion-capture sample: time, position, attitude.
    mocap: Option<(u64, Vec3, Mat3)>,
    vel_mps: Vec3,
    /// Attitude propagated with the gyro since the last mocap sample.
    rot: Mat3,
    rate_radps: Vec3,
    gyro_time_us: Option<u64>,
    /// Differentiating filter's previous input.
    diff_prev_pos: Option<Vec3>,
}

impl Estimator {
    pub fn new(cfg: EstimatorConfig) -> Self {
        Self {
            cfg,
            mocap: None,
            vel_mps: Vec3::zeros(),
            rot: Mat3::identity(),
            rate_radps: Vec3::zeros(),
            gyro_time_us: None,
            diff_prev_pos: None,
        }
    }

    /// A motion-capture sample. `vel_mps` is the velocity reading, used only
    /// with [`VelocitySource::Sensor`]. Non-finite or out-of-order samples are ignored
    /// (returns false).
    pub fn on_mocap(
        &mut self,
        time_us: u64,
        pos_m: Vec3,
        vel_mps: Option<Vec3>,
        rot: Mat3,
    ) -> bool {
        let finite = pos_m.iter().all(|x| x.is_finite()) && rot.iter().all(|x| x.is_finite());
        if !finite || self.mocap.is_some_and(|(t, _, _)| time_us <= t) {
            return false;
        }
        let rot = so3::orthonormalize(&rot);
        match self.cfg.velocity {
            VelocitySource::Sensor => {
                if let Some(v) = vel_mps.filter(|v| v.iter().all(|x| x.is_finite())) {
                    self.vel_mps = v;
                }
            }
            VelocitySource::Fused => {
                if let Some(v) = vel_mps.filter(|v| v.iter().all(|x| x.is_finite())) {
                    match self.mocap {
                        Some((t_prev, _, _)) => {
                            let dt = (time_us - t_prev) as f64 * 1e-6;
                            let gain = 1.0 - (-self.cfg.fused_bandwidth_radps * dt).exp();
                            self.vel_mps += (v - self.vel_mps) * gain;
                        }
                        None => self.vel_mps = v,
                    }
                }
            }
            VelocitySource::Differentiation => {
                if let (Some(prev), Some((t_prev, _, _))) = (self.diff_prev_pos, self.mocap) {
                    // Tustin of H(s) = a s/(s + a): v_k = c1 v_{k-1} + c2 (p_k − p_{k−1}).
                    let dt = (time_us - t_prev) as f64 * 1e-6;
                    let a = self.cfg.diff_bandwidth_radps;
                    let c1 = (2.0 - a * dt) / (2.0 + a * dt);
                    let c2 = 2.0 * a / (2.0 + a * dt);
                    self.vel_mps = self.vel_mps * c1 + (pos_m - prev) * c2;
                }
                self.diff_prev_pos = Some(pos_m);
            }
        }
        self.mocap = Some((time_us, pos_m, rot));
        self.rot = rot;
        true
    }

    /// An IMU sample: gyro (rad/s) and, for the fused velocity, the accelerometer's
    /// specific force (m/s², body frame).
    pub fn on_imu(&mut self, time_us: u64, gyro_radps: Vec3, accel_mps2: Vec3) -> bool {
        let prev = self.gyro_time_us;
        if !self.on_gyro(time_us, gyro_radps) {
            return false;
        }
        if self.cfg.velocity == VelocitySource::Fused && accel_mps2.iter().all(|x| x.is_finite()) {
            if let (Some(t0), Some(_)) = (prev, self.mocap) {
                let dt = (time_us - t0) as f64 * 1e-6;
                let a_world = self.rot * accel_mps2 - Vec3::z() * qball::GRAVITY_MPS2;
                self.vel_mps += a_world * dt;
            }
        }
        true
    }

    /// A gyroscope sample; propagates the attitude from the previous one.
    pub fn on_gyro(&mut self, time_us: u64, gyro_radps: Vec3) -> bool {
        if !gyro_radps.iter().all(|x| x.is_finite())
            || self.gyro_time_us.is_some_and(|t| time_us <= t)
        {
            return false;
        }
        if let (Some(t_prev), Some((t_mocap, _, _))) = (self.gyro_time_us, self.mocap) {
            // Propagate only over the part of the interval after the last mocap fix.
            let from = t_prev.max(t_mocap);
            if time_us > from {
                let dt = (time_us - from) as f64 * 1e-6;
                // A product of rotations stays on SO(3) to rounding; every mocap fix
                // resets R, so no re-orthonormalisation is needed here.
                self.rot *= so3::exp(&(self.rate_radps * dt));
            }
        }
        self.rate_radps = gyro_radps;
        self.gyro_time_us = Some(time_us);
        true
    }

    /// The state at `time_us`, or None before the first mocap and gyro samples.
    pub fn state(&self, time_us: u64) -> Option<VehicleState> {
        let (t_mocap, pos, _) = self.mocap?;
        self.gyro_time_us?;
        let age_s = time_us.saturating_sub(t_mocap) as f64 * 1e-6;
        let pos_m = if self.cfg.extrapolate {
            pos + self.vel_mps * age_s
        } else {
            pos
        };
        Some(VehicleState {
            pos_m,
            vel_mps: self.vel_mps,
            rot: self.rot,
            rate_radps: self.rate_radps,
        })
    }

    /// True when a motion-capture sample arrived within the timeout before `time_us`.
    pub fn healthy(&self, time_us: u64) -> bool {
        match (self.mocap, self.gyro_time_us) {
            (Some((t, _, _)), Some(_)) => {
                (time_us.saturating_sub(t) as f64) * 1e-6 <= self.cfg.mocap_timeout_s
            }
            _ => false,
        }
    }

    pub fn reset(&mut self) {
        *self = Self::new(self.cfg);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn differentiation_recovers_a_ramp_velocity() {
        let mut e = Estimator::new(EstimatorConfig {
            velocity: VelocitySource::Differentiation,
            ..Default::default()
        });
        e.on_gyro(0, Vec3::zeros());
        for k in 0..200u64 {
            let t = k * 10_000;
            e.on_mocap(
                t,
                Vec3::new(0.5, -0.2, 0.1) * (t as f64 * 1e-6),
                None,
                Mat3::identity(),
            );
        }
        let v = e.state(1_990_000).unwrap().vel_mps;
        // After 2 s = 80 filter time constants the transient is gone.
        assert!((v - Vec3::new(0.5, -0.2, 0.1)).norm() < 1e-9, "{v}");
    }

    #[test]
    fn gyro_propagates_between_mocap_samples() {
        let mut e = Estimator::new(EstimatorConfig::default());
        e.on_mocap(
            0,
            Vec3::zeros(),
            Some(Vec3::new(1.0, 0.0, 0.0)),
            Mat3::identity(),
        );
        e.on_gyro(0, Vec3::new(0.0, 0.0, 1.0));
        e.on_gyro(5_000, Vec3::new(0.0, 0.0, 1.0));
        let s = e.state(5_000).unwrap();
        let yaw = s.rot[(1, 0)].atan2(s.rot[(0, 0)]);
        assert!((yaw - 0.005).abs() < 1e-12);
        assert!(
            (s.pos_m.x - 0.005).abs() < 1e-12,
            "extrapolated with velocity"
        );
        assert!(e.healthy(5_000) && !e.healthy(200_000));
    }

    #[test]
    fn bad_samples_are_ignored() {
        let mut e = Estimator::new(EstimatorConfig::default());
        assert!(e.state(0).is_none());
        assert!(!e.on_mocap(0, Vec3::new(f64::NAN, 0.0, 0.0), None, Mat3::identity()));
        assert!(e.on_mocap(10, Vec3::zeros(), None, Mat3::identity()));
        assert!(
            !e.on_mocap(10, Vec3::zeros(), None, Mat3::identity()),
            "not newer"
        );
        assert!(!e.on_gyro(0, Vec3::new(f64::INFINITY, 0.0, 0.0)));
    }
}
