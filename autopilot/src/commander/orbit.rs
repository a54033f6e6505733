//! MAV_CMD_DO_ORBIT as PX4 flies it (FlightTasks/tasks/Orbit; POSCTL main
//! mode, ORBIT sub mode): a horizontal circle about a centre, flown as the
//! paper's circle (30) with its velocity and acceleration feed-forward, and
//! entered smoothly by the Appendix B transfer to the circle's start state
//! (position *and* velocity), so there is no step in the reference.
//!
//! Conventions (MAVLink's MAV_CMD_DO_ORBIT): radius positive = clockwise seen
//! from above, negative = counter-clockwise; the tangential speed; the yaw
//! behaviour (ORBIT_YAW_BEHAVIOUR); the centre (NaN = where the vehicle is);
//! the altitude (NaN = the current height); orbits in radians (0/NaN = forever).
//!
//! Limits (what the Qball flies; the refusal names the limit and the value):
//! |r| in [[`MIN_RADIUS_M`], [`MAX_RADIUS_M`]], speed in (0, [`MAX_SPEED_MPS`]],
//! centripetal acceleration v²/|r| ≤ [`MAX_CENTRIPETAL_MPS2`].
//! Pure: no I/O, no clocks.

use super::Refusal;
use mission::Circle;
use qball::{wrap_pi, Vec3};

/// Smallest orbit radius, m. Choice: 0.5 m (Table 6's circles are 0.5-1 m).
pub const MIN_RADIUS_M: f64 = 0.5;
/// Largest orbit radius, m: the missions' radius sanity limit (100 m).
pub const MAX_RADIUS_M: f64 = 100.0;
/// Largest tangential speed, m/s: MPC_XY_CRUISE's ceiling (3 m/s).
pub const MAX_SPEED_MPS: f64 = 3.0;
/// Largest centripetal acceleration v²/|r|, m/s². Choice: 2 m/s², a tilt of
/// 11.5°, a third of the controllers' 35° ceiling (room for gusts and the
/// position loop's corrections).
pub const MAX_CENTRIPETAL_MPS2: f64 = 2.0;
/// Speed when the command gives none (NaN), m/s: PX4's orbit default (1 m/s).
pub const DEFAULT_SPEED_MPS: f64 = 1.0;

/// ORBIT_YAW_BEHAVIOUR.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OrbitYaw {
    /// 0: the front points at the centre (PX4's default).
    FrontToCentre,
    /// 1: the heading when the orbit began.
    HoldInitial,
    /// 2: uncontrolled (here: held, the Qball has no free yaw).
    Uncontrolled,
    /// 3: the front along the tangent (direction of flight).
    FrontTangent,
    /// 4: RC controlled (no RC here: held).
    RcControlled,
}

impl OrbitYaw {
    /// From param 3 (NaN → the default, front to centre).
    pub fn from_param(p: f32) -> Result<Self, String> {
        if p.is_nan() {
            return Ok(OrbitYaw::FrontToCentre);
        }
        match p {
            0.0 => Ok(OrbitYaw::FrontToCentre),
            1.0 => Ok(OrbitYaw::HoldInitial),
            2.0 => Ok(OrbitYaw::Uncontrolled),
            3.0 => Ok(OrbitYaw::FrontTangent),
            4.0 => Ok(OrbitYaw::RcControlled),
            x => Err(format!("Orbit: yaw behaviour {x} not in 0..4")),
        }
    }
}

/// An orbit as asked for, in the world frame (z up).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OrbitRequest {
    /// Signed radius, m: > 0 clockwise seen from above (MAVLink).
    pub radius_m: f64,
    /// Tangential speed, m/s (NaN: [`DEFAULT_SPEED_MPS`]).
    pub speed_mps: f64,
    pub yaw: OrbitYaw,
    /// Centre x, y and height z (NaN components: the vehicle's).
    pub center_m: [f64; 3],
    /// Angle to fly, rad (NaN or 0: forever).
    pub orbits_rad: f64,
}

/// An orbit being flown (what ORBIT_EXECUTION_STATUS reports).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Orbit {
    /// Centre (x, y) and height (z), world frame, m.
    pub center_m: Vec3,
    /// Signed radius, m (> 0 clockwise, MAVLink's).
    pub radius_m: f64,
    pub speed_mps: f64,
    /// The circle (30) it flies.
    pub circle: Circle,
    /// How long, s (f64::INFINITY: until another mode or command).
    pub duration_s: f64,
    /// The entry: the vehicle first flies (rest to rest) to `entry_m` on the
    /// circle's tangent, `entry_s`·v/2 behind the start point, with heading
    /// `entry_yaw_rad`; from there a quintic of `entry_s` ends on the circle's
    /// start state. With that distance the quintic's speed along the tangent is
    /// v·(3σ² − 2σ³), σ = t/entry_s: monotonic from 0 to v, peak acceleration
    /// 1.5·v/entry_s (a quintic to a moving state from farther or nearer backs
    /// up or overshoots first).
    pub entry_m: Vec3,
    pub entry_yaw_rad: f64,
    pub entry_s: f64,
}

/// Peak tangential acceleration of the orbit's entry, m/s². Choice: 1 m/s².
pub const ENTRY_ACC_MPS2: f64 = 1.0;
/// Shortest entry, s (the transfers' minimum).
pub const MIN_ENTRY_S: f64 = 2.0;

/// Longest orbit, s (a track leg's limit, the missions' one day).
pub const FOREVER_S: f64 = 86_400.0;

/// Checks `req` against the Qball's limits and builds the orbit entered from
/// `here` with heading `yaw_rad`.
pub fn plan(req: &OrbitRequest, here: Vec3, yaw_rad: f64) -> Result<Orbit, Refusal> {
    let r = req.radius_m;
    let deny = |s: String| Err(Refusal::Denied(format!("Orbit denied: {s}")));
    if !r.is_finite() || r.abs() < MIN_RADIUS_M || r.abs() > MAX_RADIUS_M {
        return deny(format!(
            "radius {r} m outside [{MIN_RADIUS_M}, {MAX_RADIUS_M}] m (either sign)"
        ));
    }
    let v = if req.speed_mps.is_nan() {
        DEFAULT_SPEED_MPS
    } else {
        req.speed_mps
    };
    if !(v.is_finite() && v > 0.0 && v <= MAX_SPEED_MPS) {
        return deny(format!(
            "speed {v} m/s outside (0, {MAX_SPEED_MPS}] m/s (the Qball's)"
        ));
    }
    let a = v * v / r.abs();
    if a > MAX_CENTRIPETAL_MPS2 {
        return deny(format!(
            "{v} m/s on {:.2} m needs {a:.2} m/s² beyond {MAX_CENTRIPETAL_MPS2} m/s² (at most {:.2} m/s on this radius)",
            r.abs(),
            (MAX_CENTRIPETAL_MPS2 * r.abs()).sqrt()
        ));
    }
    let pick = |x: f64, cur: f64| if x.is_finite() { x } else { cur };
    let c = Vec3::new(
        pick(req.center_m[0], here.x),
        pick(req.center_m[1], here.y),
        pick(req.center_m[2], here.z),
    );
    // Clockwise seen from above is a negative ω in the world frame (z up).
    let omega = -r.signum() * v / r.abs();
    let d = here.xy() - c.xy();
    let phase = if d.norm() > 1e-6 { d.y.atan2(d.x) } else { 0.0 };
    let (yaw0, yaw_rate) = match req.yaw {
        OrbitYaw::FrontToCentre => (phase + std::f64::consts::PI, omega),
        OrbitYaw::FrontTangent => (phase + omega.signum() * std::f64::consts::FRAC_PI_2, omega),
        OrbitYaw::HoldInitial | OrbitYaw::Uncontrolled | OrbitYaw::RcControlled => (yaw_rad, 0.0),
    };
    // The heading reference continues from the vehicle's: the same angle
    // modulo 2π, the nearest turn.
    let yaw0 = yaw_rad + wrap_pi(yaw0 - yaw_rad);
    let duration_s = if req.orbits_rad.is_finite() && req.orbits_rad > 0.0 {
        (req.orbits_rad / omega.abs()).min(FOREVER_S)
    } else {
        FOREVER_S
    };
    let entry_s = (1.5 * v / ENTRY_ACC_MPS2).max(MIN_ENTRY_S);
    // Tangent (direction of flight) at the start point: d/dt of (cos, sin)(φ + ωt).
    let tangent = Vec3::new(-phase.sin(), phase.cos(), 0.0) * omega.signum();
    let start = Vec3::new(
        c.x + r.abs() * phase.cos(),
        c.y + r.abs() * phase.sin(),
        c.z,
    );
    let entry_m = start - tangent * (0.5 * v * entry_s);
    let entry_yaw_rad = yaw0 - 0.5 * yaw_rate * entry_s;
    Ok(Orbit {
        entry_m,
        entry_yaw_rad,
        entry_s,
        center_m: c,
        radius_m: r,
        speed_mps: v,
        circle: Circle {
            center_m: [c.x, c.y, c.z],
            radius_m: r.abs(),
            omega_radps: omega,
            phase_rad: phase,
            yaw_rad: yaw0,
            yaw_rate_radps: yaw_rate,
        },
        duration_s,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use mission::Trajectory;

    fn req(r: f64, v: f64) -> OrbitRequest {
        OrbitRequest {
            radius_m: r,
            speed_mps: v,
            yaw: OrbitYaw::FrontToCentre,
            center_m: [0.0, 0.0, 2.0],
            orbits_rad: f64::NAN,
        }
    }

    #[test]
    fn clockwise_is_positive_radius_and_enters_at_the_nearest_point() {
        let here = Vec3::new(0.0, 3.0, 2.0); // 3 m West of the centre
        let o = plan(&req(3.0, 1.5), here, 0.0).unwrap();
        assert!(o.circle.omega_radps < 0.0, "clockwise seen from above");
        assert!((o.circle.omega_radps + 0.5).abs() < 1e-12, "ω = v/r");
        let s = o.circle.sample(0.0);
        assert!(
            (s.pos_m - here).norm() < 1e-9,
            "starts where the vehicle is"
        );
        assert!((s.vel_mps.norm() - 1.5).abs() < 1e-9, "tangential speed");
        // Front to centre: the heading points from the vehicle to the centre (−y).
        let to_c = Vec3::new(0.0, 0.0, 2.0) - s.pos_m;
        let psi = to_c.y.atan2(to_c.x);
        assert!(
            wrap_pi(s.yaw_rad - psi).abs() < 1e-9,
            "{} vs {psi}",
            s.yaw_rad
        );
        let later = o.circle.sample(2.0);
        let to_c = Vec3::new(0.0, 0.0, 2.0) - later.pos_m;
        assert!(wrap_pi(later.yaw_rad - to_c.y.atan2(to_c.x)).abs() < 1e-9);
        let ccw = plan(&req(-3.0, 1.5), here, 0.0).unwrap();
        assert!(ccw.circle.omega_radps > 0.0);
        assert_eq!(o.duration_s, FOREVER_S);
    }

    #[test]
    fn limits_are_refused_with_the_number() {
        let here = Vec3::new(0.0, 0.0, 2.0);
        for (r, v, key) in [
            (0.2, 0.3, "radius 0.2"),
            (150.0, 1.0, "radius 150"),
            (f64::NAN, 1.0, "radius NaN"),
            (10.0, 5.0, "speed 5"),
            (10.0, -1.0, "speed -1"),
            (1.0, 2.0, "4.00 m/s²"),
        ] {
            let e = plan(&req(r, v), here, 0.0).unwrap_err();
            assert!(e.text().contains(key), "{r} {v}: {}", e.text());
        }
        // MAVSDK's do_orbit example: 10 m at 2 m/s is 0.4 m/s².
        assert!(plan(&req(10.0, 2.0), here, 0.0).is_ok());
        let o = plan(&req(2.0, f64::NAN), here, 0.0).unwrap();
        assert_eq!(o.speed_mps, DEFAULT_SPEED_MPS);
    }

    #[test]
    fn orbits_param_sets_the_duration_and_nan_centre_is_here() {
        let mut q = req(2.0, 1.0);
        q.center_m = [f64::NAN, f64::NAN, f64::NAN];
        q.orbits_rad = std::f64::consts::TAU;
        let here = Vec3::new(1.0, -2.0, 1.5);
        let o = plan(&q, here, 0.3).unwrap();
        assert_eq!(o.center_m, here);
        assert!((o.duration_s - std::f64::consts::TAU * 2.0).abs() < 1e-9);
        q.yaw = OrbitYaw::HoldInitial;
        let o = plan(&q, here, 0.3).unwrap();
        assert_eq!(o.circle.yaw_rad, 0.3);
        assert_eq!(o.circle.yaw_rate_radps, 0.0);
        assert!(OrbitYaw::from_param(7.0).is_err());
    }
}
