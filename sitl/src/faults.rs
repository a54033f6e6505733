//! Fault injection for failsafe tests: `[sim.faults]`. Default: every fault off,
//! and then the simulator's output is bit-identical to a build without this module
//! (tested against digests recorded before it existed).
//!
//! * Motion-capture dropout: no sample is delivered at instants in
//!   [`mocap_dropout_start_s`, start + `mocap_dropout_duration_s`) (default
//!   duration: infinite, the feed never comes back).
//! * Motion-capture latency: every sample is delivered `mocap_latency_s` after it
//!   was measured; its `time_us` stays the measurement time (a real motion-capture
//!   system stamps the exposure), and the order is kept (a FIFO).
//! * Packet loss on the HIL link: each mocap sample is lost with probability
//!   `mocap_loss_prob`, each step's HIL_STATE_QUATERNION with `truth_loss_prob`.
//!   The IMU sample (HIL_SENSOR) is never lost: it closes every lockstep batch and
//!   its `time_usec` is the autopilot's only clock, so losing one would stall the
//!   lockstep (both processes waiting for each other), a failure of the simulator,
//!   not a fault of the vehicle.
//! * Weakened rotor: from `weak_rotor.start_s` on, rotor `weak_rotor.index` (1-4,
//!   the numbering of `qball::mixer`) delivers `weak_rotor.factor` × its force
//!   (applied in [`crate::Plant`], so also to the in-process runner).
//!
//! Determinism: each loss draw comes from its own ChaCha8 stream of the sensors'
//! seed (streams [`MOCAP_LOSS_STREAM`], [`TRUTH_LOSS_STREAM`]; the mocap and IMU
//! noise use streams 1 and 2), so switching a loss on never changes the noise
//! sequence, and the same seed gives the same losses. One draw is made per measured
//! mocap sample (also inside a dropout window) and one per step, so the loss
//! pattern does not depend on the other faults either.
//!
//! Order along the mocap path: measurement → loss → latency queue → dropout (at
//! the delivery instant). A sample measured before the window but due inside it
//! is therefore not delivered: the window is when the autopilot receives nothing.

use std::collections::VecDeque;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::checks::{is_multiple, ConfigError};
use crate::sensors::MocapSample;

/// ChaCha8 stream (of the sensors' seed) of the mocap packet loss.
pub const MOCAP_LOSS_STREAM: u64 = 3;
/// ChaCha8 stream (of the sensors' seed) of the truth packet loss.
pub const TRUTH_LOSS_STREAM: u64 = 4;
/// Upper bound of `mocap_latency_s`, s (bounds the latency queue: 10 s of samples).
pub const MAX_MOCAP_LATENCY_S: f64 = 10.0;

/// `[sim.faults]`. Every default is "off".
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FaultConfig {
    /// Start of the motion-capture dropout, s of simulation time; None (absent
    /// from the TOML): no dropout. Finite, ≥ 0.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mocap_dropout_start_s: Option<f64>,
    /// Length of the dropout, s; > 0, `inf` (the default) = the feed never comes
    /// back. Ignored without `mocap_dropout_start_s`.
    pub mocap_dropout_duration_s: f64,
    /// Delivery delay of every mocap sample, s; ≥ 0, a whole multiple of the
    /// physics step, at most 10 s. Default 0.
    pub mocap_latency_s: f64,
    /// Probability that a mocap sample (ODOMETRY) is lost on the link, [0, 1].
    /// Default 0.
    pub mocap_loss_prob: f64,
    /// Probability that a step's ground truth (HIL_STATE_QUATERNION) is lost on
    /// the link, [0, 1]; `truth.csv` still logs every step. Default 0.
    pub truth_loss_prob: f64,
    /// A rotor delivering a fraction of its force; None (absent): all healthy.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub weak_rotor: Option<WeakRotor>,
}

impl Default for FaultConfig {
    fn default() -> Self {
        Self {
            mocap_dropout_start_s: None,
            mocap_dropout_duration_s: f64::INFINITY,
            mocap_latency_s: 0.0,
            mocap_loss_prob: 0.0,
            truth_loss_prob: 0.0,
            weak_rotor: None,
        }
    }
}

/// `[sim.faults.weak_rotor]`: from `start_s` on, rotor `index` delivers
/// `factor` × the force it would deliver healthy.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WeakRotor {
    /// Rotor 1-4, the numbering of `qball::mixer` (1 at −x, 2 at −y, 3 at +x,
    /// 4 at +y). Required.
    pub index: u8,
    /// Thrust multiplier in [0, 1] (0: the rotor produces nothing). Required.
    pub factor: f64,
    /// Onset, s of simulation time, finite and ≥ 0. Default 0 (from the start).
    #[serde(default)]
    pub start_s: f64,
}

fn check_time(key: &str, value: f64) -> Result<(), ConfigError> {
    if value.is_finite() && value >= 0.0 {
        Ok(())
    } else {
        Err(ConfigError::invalid(
            key,
            format!("must be finite and >= 0 (got {value})"),
        ))
    }
}

fn check_unit(key: &str, value: f64) -> Result<(), ConfigError> {
    if (0.0..=1.0).contains(&value) {
        Ok(())
    } else {
        Err(ConfigError::invalid(
            key,
            format!("must be in [0, 1] (got {value})"),
        ))
    }
}

/// Seconds to whole µs (saturating: `inf` → u64::MAX).
fn to_us(s: f64) -> u64 {
    (s * 1e6).round() as u64
}

impl FaultConfig {
    /// Checks every key under `prefix` (latency against the physics step).
    pub fn validate(&self, prefix: &str, physics_dt_us: u64) -> Result<(), ConfigError> {
        let key = |k: &str| format!("{prefix}.{k}");
        if let Some(start) = self.mocap_dropout_start_s {
            check_time(&key("mocap_dropout_start_s"), start)?;
        }
        let d = self.mocap_dropout_duration_s;
        if d.is_nan() || d <= 0.0 {
            return Err(ConfigError::invalid(
                key("mocap_dropout_duration_s"),
                format!("must be > 0 (inf: never comes back) (got {d})"),
            ));
        }
        let lat = self.mocap_latency_s;
        check_time(&key("mocap_latency_s"), lat)?;
        if lat > MAX_MOCAP_LATENCY_S {
            return Err(ConfigError::invalid(
                key("mocap_latency_s"),
                format!("must be at most {MAX_MOCAP_LATENCY_S} s (got {lat})"),
            ));
        }
        let lat_us = lat * 1e6;
        if (lat_us - lat_us.round()).abs() > 1e-6 || !is_multiple(to_us(lat), physics_dt_us) {
            return Err(ConfigError::invalid(
                key("mocap_latency_s"),
                format!("{lat} s is not a whole multiple of the physics step {physics_dt_us} µs"),
            ));
        }
        check_unit(&key("mocap_loss_prob"), self.mocap_loss_prob)?;
        check_unit(&key("truth_loss_prob"), self.truth_loss_prob)?;
        if let Some(w) = &self.weak_rotor {
            if !(1..=4).contains(&w.index) {
                return Err(ConfigError::invalid(
                    key("weak_rotor.index"),
                    format!(
                        "must be 1, 2, 3 or 4 (the rotor numbering of qball::mixer) (got {})",
                        w.index
                    ),
                ));
            }
            check_unit(&key("weak_rotor.factor"), w.factor)?;
            check_time(&key("weak_rotor.start_s"), w.start_s)?;
        }
        Ok(())
    }

    /// True when no fault is configured (the default).
    pub fn is_off(&self) -> bool {
        self.mocap_dropout_start_s.is_none()
            && self.mocap_latency_s == 0.0
            && self.mocap_loss_prob == 0.0
            && self.truth_loss_prob == 0.0
            && self.weak_rotor.is_none()
    }

    /// One line naming the active faults, None when all are off (for logs).
    pub fn summary(&self) -> Option<String> {
        let mut parts = Vec::new();
        if let Some(start) = self.mocap_dropout_start_s {
            parts.push(format!(
                "mocap dropout from {start} s for {} s",
                self.mocap_dropout_duration_s
            ));
        }
        if self.mocap_latency_s > 0.0 {
            parts.push(format!("mocap latency {} s", self.mocap_latency_s));
        }
        if self.mocap_loss_prob > 0.0 {
            parts.push(format!("mocap loss {}", self.mocap_loss_prob));
        }
        if self.truth_loss_prob > 0.0 {
            parts.push(format!("truth loss {}", self.truth_loss_prob));
        }
        if let Some(w) = &self.weak_rotor {
            parts.push(format!(
                "rotor {} at {} × force from {} s",
                w.index, w.factor, w.start_s
            ));
        }
        (!parts.is_empty()).then(|| parts.join(", "))
    }

    /// The weakened rotor as the plant uses it: (0-based index, factor, onset µs).
    pub(crate) fn rotor_fault(&self) -> Option<RotorFault> {
        self.weak_rotor.map(|w| RotorFault {
            index: usize::from(w.index.clamp(1, 4) - 1),
            factor: w.factor,
            start_us: to_us(w.start_s),
        })
    }
}

/// A validated weak rotor, in the plant's units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct RotorFault {
    pub index: usize,
    pub factor: f64,
    pub start_us: u64,
}

/// A Bernoulli loss decision from its own seeded stream.
#[derive(Debug, Clone)]
pub struct Loss {
    prob: f64,
    rng: ChaCha8Rng,
}

impl Loss {
    /// Losses with probability `prob` from stream `stream` of `seed`.
    pub fn new(prob: f64, seed: u64, stream: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(stream);
        Self { prob, rng }
    }

    /// True with probability `prob` (one draw per call; none when `prob` = 0).
    #[inline]
    pub fn lost(&mut self) -> bool {
        self.prob > 0.0 && self.rng.gen::<f64>() < self.prob
    }
}

/// What the mocap faults did so far.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct MocapFaultStats {
    /// Samples lost to `mocap_loss_prob`.
    pub lost: u64,
    /// Samples not delivered because they fell due inside the dropout window.
    pub dropped_out: u64,
    /// Samples delivered.
    pub delivered: u64,
}

/// The motion-capture feed between the camera and the autopilot: loss, latency,
/// dropout. Call [`MocapChannel::pass`] at every physics instant.
#[derive(Debug, Clone)]
pub struct MocapChannel {
    /// [start, end) µs of the dropout.
    dropout: Option<(u64, u64)>,
    latency_us: u64,
    loss: Loss,
    /// (delivery instant µs, sample), in measurement order.
    queue: VecDeque<(u64, MocapSample)>,
    stats: MocapFaultStats,
}

impl MocapChannel {
    /// Assumes `cfg` validated. `seed` is the sensors' seed (the loss uses its
    /// stream [`MOCAP_LOSS_STREAM`]).
    pub fn new(cfg: &FaultConfig, seed: u64) -> Self {
        let dropout = cfg.mocap_dropout_start_s.map(|start| {
            let start_us = to_us(start);
            (
                start_us,
                start_us.saturating_add(to_us(cfg.mocap_dropout_duration_s)),
            )
        });
        Self {
            dropout,
            latency_us: to_us(cfg.mocap_latency_s),
            loss: Loss::new(cfg.mocap_loss_prob, seed, MOCAP_LOSS_STREAM),
            queue: VecDeque::new(),
            stats: MocapFaultStats::default(),
        }
    }

    /// Feeds the sample measured at `now_us` (if any) and returns the sample
    /// delivered at `now_us` (if any; the latest one if several fall due).
    #[inline]
    pub fn pass(&mut self, now_us: u64, measured: Option<MocapSample>) -> Option<MocapSample> {
        if let Some(m) = measured {
            if self.loss.lost() {
                self.stats.lost += 1;
            } else {
                self.queue
                    .push_back((m.time_us.saturating_add(self.latency_us), m));
            }
        }
        let mut out = None;
        while let Some(&(due, m)) = self.queue.front() {
            if due > now_us {
                break;
            }
            self.queue.pop_front();
            match self.dropout {
                Some((start, end)) if (start..end).contains(&now_us) => {
                    self.stats.dropped_out += 1;
                }
                _ => {
                    self.stats.delivered += 1;
                    out = Some(m);
                }
            }
        }
        out
    }

    /// Counters of lost, dropped and delivered samples.
    pub fn stats(&self) -> MocapFaultStats {
        self.stats
    }

    /// Samples measured but not yet delivered (the latency queue).
    pub fn in_flight(&self) -> usize {
        self.queue.len()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use qball::{Mat3, Vec3};

    fn sample(t: u64) -> MocapSample {
        MocapSample {
            time_us: t,
            pos_m: Vec3::new(t as f64, 0.0, 0.0),
            vel_mps: Vec3::zeros(),
            rot: Mat3::identity(),
        }
    }

    fn validate(f: FaultConfig) -> Result<(), String> {
        f.validate("faults", 1000).map_err(|e| e.to_string())
    }

    #[test]
    fn defaults_are_off_and_valid() {
        let f = FaultConfig::default();
        assert!(f.is_off());
        assert_eq!(f.summary(), None);
        validate(f).unwrap();
        assert!(f.rotor_fault().is_none());
    }

    #[test]
    fn errors_name_the_key() {
        let weak = |index, factor, start_s| FaultConfig {
            weak_rotor: Some(WeakRotor {
                index,
                factor,
                start_s,
            }),
            ..FaultConfig::default()
        };
        for (f, want) in [
            (
                weak(1, 2.0, 0.0),
                "faults.weak_rotor.factor: must be in [0, 1] (got 2)",
            ),
            (
                weak(0, 0.5, 0.0),
                "faults.weak_rotor.index: must be 1, 2, 3 or 4 (the rotor numbering of qball::mixer) (got 0)",
            ),
            (
                weak(5, 0.5, 0.0),
                "faults.weak_rotor.index: must be 1, 2, 3 or 4 (the rotor numbering of qball::mixer) (got 5)",
            ),
            (
                weak(2, f64::NAN, 0.0),
                "faults.weak_rotor.factor: must be in [0, 1] (got NaN)",
            ),
            (
                weak(2, 0.5, -1.0),
                "faults.weak_rotor.start_s: must be finite and >= 0 (got -1)",
            ),
            (
                FaultConfig {
                    mocap_loss_prob: -0.1,
                    ..FaultConfig::default()
                },
                "faults.mocap_loss_prob: must be in [0, 1] (got -0.1)",
            ),
            (
                FaultConfig {
                    truth_loss_prob: 1.5,
                    ..FaultConfig::default()
                },
                "faults.truth_loss_prob: must be in [0, 1] (got 1.5)",
            ),
            (
                FaultConfig {
                    mocap_dropout_start_s: Some(f64::INFINITY),
                    ..FaultConfig::default()
                },
                "faults.mocap_dropout_start_s: must be finite and >= 0 (got inf)",
            ),
            (
                FaultConfig {
                    mocap_dropout_duration_s: 0.0,
                    ..FaultConfig::default()
                },
                "faults.mocap_dropout_duration_s: must be > 0 (inf: never comes back) (got 0)",
            ),
            (
                FaultConfig {
                    mocap_latency_s: 0.0025,
                    ..FaultConfig::default()
                },
                "faults.mocap_latency_s: 0.0025 s is not a whole multiple of the physics step 1000 µs",
            ),
            (
                FaultConfig {
                    mocap_latency_s: 11.0,
                    ..FaultConfig::default()
                },
                "faults.mocap_latency_s: must be at most 10 s (got 11)",
            ),
            (
                FaultConfig {
                    mocap_latency_s: -0.001,
                    ..FaultConfig::default()
                },
                "faults.mocap_latency_s: must be finite and >= 0 (got -0.001)",
            ),
        ] {
            assert_eq!(validate(f).unwrap_err(), want);
        }
        // The edges are accepted.
        validate(weak(4, 0.0, 0.0)).unwrap();
        validate(weak(1, 1.0, 12.5)).unwrap();
        validate(FaultConfig {
            mocap_dropout_start_s: Some(0.0),
            mocap_dropout_duration_s: 0.001,
            mocap_latency_s: 0.03,
            mocap_loss_prob: 1.0,
            truth_loss_prob: 1.0,
            weak_rotor: None,
        })
        .unwrap();
    }

    #[test]
    fn channel_delays_in_order_and_keeps_the_stamps() {
        let cfg = FaultConfig {
            mocap_latency_s: 0.025,
            ..FaultConfig::default()
        };
        let mut ch = MocapChannel::new(&cfg, 1);
        let mut got = Vec::new();
        for t in (0..200_000u64).step_by(1000) {
            let measured = (t % 10_000 == 0).then(|| sample(t));
            if let Some(m) = ch.pass(t, measured) {
                got.push((t, m.time_us));
            }
        }
        // Measured at 0, 10, …, 190 ms; delivered 25 ms later: 0..=170 ms.
        let want: Vec<(u64, u64)> = (0..18).map(|k| (k * 10_000 + 25_000, k * 10_000)).collect();
        assert_eq!(got, want);
        assert_eq!(ch.in_flight(), 2);
        assert_eq!(ch.stats().delivered, 18);
    }

    #[test]
    fn loss_is_bernoulli_and_one_and_zero_are_exact() {
        let mut all = Loss::new(1.0, 3, MOCAP_LOSS_STREAM);
        let mut none = Loss::new(0.0, 3, MOCAP_LOSS_STREAM);
        assert!((0..1000).all(|_| all.lost()));
        assert!((0..1000).all(|_| !none.lost()));
        let mut a = Loss::new(0.3, 3, MOCAP_LOSS_STREAM);
        let mut b = Loss::new(0.3, 3, TRUTH_LOSS_STREAM);
        let (va, vb): (Vec<bool>, Vec<bool>) = (0..1000).map(|_| (a.lost(), b.lost())).unzip();
        assert_ne!(va, vb, "separate streams");
    }
}
