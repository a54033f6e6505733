//! Off-board set-points (SET_POSITION_TARGET_LOCAL_NED after the shell's frame
//! conversion) turned into a flat-output reference.
//!
//! What a set-point gives is used; what it leaves out is made consistent with
//! what it gives, PX4-style:
//! - position given: it is the reference; given velocity and acceleration are
//!   feed-forward (zero when absent);
//! - velocity without position: the position reference is the integral of the
//!   velocity from where the reference was when the stream began, so the
//!   position loop tracks the velocity without drift;
//! - acceleration alone: velocity and position references are its integrals;
//! - yaw given: the heading reference; yaw rate alone: its integral; neither:
//!   the heading is held.
//!
//! Times are simulation microseconds; the rate check and the loss timeout are on
//! the same clock (a stream sent in wall time to a vehicle simulated at N× real
//! time arrives N times slower: documented in docs/mavlink.md).

use mission::FlatOutput;
use qball::Vec3;

/// One set-point in the world frame (z up), SI units; NaN = not given.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OffboardTarget {
    pub pos_m: [f64; 3],
    pub vel_mps: [f64; 3],
    pub acc_mps2: [f64; 3],
    pub yaw_rad: f64,
    pub yaw_rate_radps: f64,
}

impl OffboardTarget {
    /// Nothing given: hold.
    pub const EMPTY: OffboardTarget = OffboardTarget {
        pos_m: [f64::NAN; 3],
        vel_mps: [f64::NAN; 3],
        acc_mps2: [f64::NAN; 3],
        yaw_rad: f64::NAN,
        yaw_rate_radps: f64::NAN,
    };

    /// Whether the set-point gives anything to fly (PX4 ignores one that masks
    /// out position, velocity and acceleration alike).
    pub fn is_usable(&self) -> bool {
        let any = |v: &[f64; 3]| v.iter().any(|x| x.is_finite());
        any(&self.pos_m) || any(&self.vel_mps) || any(&self.acc_mps2)
    }
}

fn or0(x: f64) -> f64 {
    if x.is_finite() {
        x
    } else {
        0.0
    }
}

/// The stream and the reference built from it.
#[derive(Debug, Clone, Copy)]
pub struct OffboardStream {
    last_rx_us: Option<u64>,
    prev_rx_us: Option<u64>,
    target: OffboardTarget,
    /// Integrated references for the axes the target leaves out.
    ref_pos_m: Vec3,
    ref_vel_mps: Vec3,
    ref_yaw_rad: f64,
    last_t_us: Option<u64>,
}

impl Default for OffboardStream {
    fn default() -> Self {
        Self {
            last_rx_us: None,
            prev_rx_us: None,
            target: OffboardTarget::EMPTY,
            ref_pos_m: Vec3::zeros(),
            ref_vel_mps: Vec3::zeros(),
            ref_yaw_rad: 0.0,
            last_t_us: None,
        }
    }
}

impl OffboardStream {
    /// PX4's rule for entering OFFBOARD: a stream of at least 2 Hz.
    pub const MIN_RATE_HZ: f64 = 2.0;

    /// A set-point arrived at `t_us`.
    pub fn receive(&mut self, t_us: u64, target: OffboardTarget) {
        self.prev_rx_us = self.last_rx_us;
        self.last_rx_us = Some(t_us);
        self.target = target;
    }

    /// Two set-points in a row at ≥ 2 Hz, the last no older than `timeout_s`.
    pub fn is_streaming(&self, t_us: u64, timeout_s: f64) -> bool {
        let max_gap_us = (1e6 / Self::MIN_RATE_HZ) as u64;
        match (self.prev_rx_us, self.last_rx_us) {
            (Some(p), Some(l)) => {
                l.saturating_sub(p) <= max_gap_us
                    && (t_us.saturating_sub(l) as f64) * 1e-6 <= timeout_s
            }
            _ => false,
        }
    }

    /// PX4's entry rule: a valid set-point arrived no longer than `timeout_s`
    /// ago (COM_OF_LOSS_T), however many came before it.
    pub fn is_fresh(&self, t_us: u64, timeout_s: f64) -> bool {
        self.age_s(t_us) <= timeout_s
    }

    /// Time since the last set-point, s (infinite if none ever came).
    pub fn age_s(&self, t_us: u64) -> f64 {
        self.last_rx_us
            .map_or(f64::INFINITY, |l| t_us.saturating_sub(l) as f64 * 1e-6)
    }

    /// Starts the integrated references at the current set-point (entering
    /// OFFBOARD), so the reference is continuous.
    pub fn engage(&mut self, t_us: u64, from: &FlatOutput) {
        self.ref_pos_m = from.pos_m;
        self.ref_vel_mps = Vec3::zeros();
        self.ref_yaw_rad = from.yaw_rad;
        self.last_t_us = Some(t_us);
    }

    /// The reference at `t_us` (call once per control tick while in OFFBOARD).
    pub fn reference(&mut self, t_us: u64) -> FlatOutput {
        let dt_s = self
            .last_t_us
            .map_or(0.0, |l| t_us.saturating_sub(l) as f64 * 1e-6)
            .min(0.1);
        self.last_t_us = Some(t_us);
        let tg = self.target;
        let mut pos = Vec3::zeros();
        let mut vel = Vec3::zeros();
        let mut acc = Vec3::zeros();
        for i in 0..3 {
            let (p, v, a) = (tg.pos_m[i], tg.vel_mps[i], tg.acc_mps2[i]);
            if p.is_finite() {
                pos[i] = p;
                vel[i] = or0(v);
                acc[i] = or0(a);
                self.ref_vel_mps[i] = vel[i];
            } else if v.is_finite() {
                vel[i] = v;
                acc[i] = or0(a);
                self.ref_pos_m[i] += v * dt_s;
                pos[i] = self.ref_pos_m[i];
                self.ref_vel_mps[i] = v;
            } else if a.is_finite() {
                acc[i] = a;
                self.ref_vel_mps[i] += a * dt_s;
                self.ref_pos_m[i] += self.ref_vel_mps[i] * dt_s;
                vel[i] = self.ref_vel_mps[i];
                pos[i] = self.ref_pos_m[i];
            } else {
                // Axis not given: hold where the reference is.
                pos[i] = self.ref_pos_m[i];
                self.ref_vel_mps[i] = 0.0;
            }
            if p.is_finite() {
                self.ref_pos_m[i] = p;
            }
        }
        let mut yaw_rate = 0.0;
        if tg.yaw_rad.is_finite() {
            self.ref_yaw_rad = tg.yaw_rad;
            yaw_rate = or0(tg.yaw_rate_radps);
        } else if tg.yaw_rate_radps.is_finite() {
            yaw_rate = tg.yaw_rate_radps;
            self.ref_yaw_rad = crate::control::wrap_pi(self.ref_yaw_rad + yaw_rate * dt_s);
        }
        let mut sp = FlatOutput::hold(pos, self.ref_yaw_rad);
        sp.vel_mps = vel;
        sp.acc_mps2 = acc;
        sp.yaw_rate_radps = yaw_rate;
        sp
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn target() -> OffboardTarget {
        OffboardTarget::EMPTY
    }

    #[test]
    fn stream_rate_rule() {
        let mut s = OffboardStream::default();
        assert!(!s.is_streaming(0, 0.5));
        s.receive(0, target());
        assert!(!s.is_streaming(0, 0.5), "one set-point is not a stream");
        s.receive(600_000, target());
        assert!(!s.is_streaming(600_000, 0.5), "1.67 Hz is below 2 Hz");
        s.receive(1_000_000, target());
        assert!(s.is_streaming(1_000_000, 0.5));
        assert!(s.is_streaming(1_500_000, 0.5));
        assert!(!s.is_streaming(1_500_001, 0.5), "older than the timeout");
    }

    #[test]
    fn fresh_rule_takes_one_setpoint() {
        let mut s = OffboardStream::default();
        assert!(!s.is_fresh(0, 0.5), "nothing received");
        s.receive(1_000_000, target());
        assert!(
            s.is_fresh(1_012_000, 0.5),
            "MAVSDK: start 12 ms after one set-point"
        );
        assert!(s.is_fresh(1_500_000, 0.5));
        assert!(!s.is_fresh(1_500_001, 0.5), "older than COM_OF_LOSS_T");
    }

    #[test]
    fn position_only_is_a_hold() {
        let mut s = OffboardStream::default();
        s.engage(0, &FlatOutput::hold(Vec3::zeros(), 0.0));
        let mut t = target();
        t.pos_m = [1.0, 2.0, 3.0];
        s.receive(0, t);
        let sp = s.reference(2000);
        assert_eq!(sp.pos_m, Vec3::new(1.0, 2.0, 3.0));
        assert_eq!(sp.vel_mps, Vec3::zeros());
        assert_eq!(sp.yaw_rad, 0.0);
    }

    #[test]
    fn velocity_only_integrates_position() {
        let mut s = OffboardStream::default();
        s.engage(0, &FlatOutput::hold(Vec3::new(0.0, 0.0, 1.0), 0.3));
        let mut t = target();
        t.vel_mps = [0.5, 0.0, f64::NAN];
        s.receive(0, t);
        let mut sp = s.reference(0);
        for k in 1..=1000 {
            sp = s.reference(k * 2000);
        }
        // 2 s at 0.5 m/s from x = 0; z not given: held at 1 m; yaw held.
        assert!((sp.pos_m.x - 1.0).abs() < 1e-9, "{}", sp.pos_m.x);
        assert_eq!(sp.vel_mps.x, 0.5);
        assert_eq!(sp.pos_m.z, 1.0);
        assert_eq!(sp.yaw_rad, 0.3);
    }

    #[test]
    fn acceleration_only_integrates_twice() {
        let mut s = OffboardStream::default();
        s.engage(0, &FlatOutput::hold(Vec3::zeros(), 0.0));
        let mut t = target();
        t.acc_mps2 = [0.0, 0.2, 0.0];
        s.receive(0, t);
        let mut sp = s.reference(0);
        for k in 1..=500 {
            sp = s.reference(k * 2000);
        }
        // 1 s at 0.2 m/s²: v = 0.2 m/s, p = 0.1 m (Euler: within one step).
        assert!((sp.vel_mps.y - 0.2).abs() < 1e-9);
        assert!((sp.pos_m.y - 0.1).abs() < 1e-3, "{}", sp.pos_m.y);
        assert_eq!(sp.acc_mps2.y, 0.2);
    }

    #[test]
    fn yaw_rate_only_integrates_heading() {
        let mut s = OffboardStream::default();
        s.engage(0, &FlatOutput::hold(Vec3::zeros(), 0.0));
        let mut t = target();
        t.pos_m = [0.0, 0.0, 1.0];
        t.yaw_rate_radps = 0.5;
        s.receive(0, t);
        let mut sp = s.reference(0);
        for k in 1..=500 {
            sp = s.reference(k * 2000);
        }
        assert!((sp.yaw_rad - 0.5).abs() < 1e-9);
        assert_eq!(sp.yaw_rate_radps, 0.5);
    }

    #[test]
    fn position_with_velocity_feed_forward() {
        let mut s = OffboardStream::default();
        s.engage(0, &FlatOutput::hold(Vec3::zeros(), 0.0));
        let mut t = target();
        t.pos_m = [1.0, 0.0, 1.0];
        t.vel_mps = [0.3, 0.0, 0.0];
        t.acc_mps2 = [0.1, 0.0, 0.0];
        t.yaw_rad = 1.0;
        s.receive(0, t);
        let sp = s.reference(2000);
        assert_eq!(sp.pos_m.x, 1.0);
        assert_eq!(sp.vel_mps.x, 0.3);
        assert_eq!(sp.acc_mps2.x, 0.1);
        assert_eq!(sp.yaw_rad, 1.0);
    }

    #[test]
    fn unusable_target() {
        assert!(!OffboardTarget::EMPTY.is_usable());
        let mut t = target();
        t.yaw_rad = 1.0;
        assert!(!t.is_usable(), "yaw alone is not a set-point");
        t.vel_mps[2] = 0.0;
        assert!(t.is_usable());
    }
}
