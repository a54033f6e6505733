//! The px4-sitl profile's commander behaviours (issue 16) against an ideal
//! vehicle that is wherever its set-point says: OFFBOARD entry on one
//! set-point and its loss failsafe, the orbit, uploaded geofence zones and
//! rally points.

use super::geofence::{GeoZones, Zone};
use super::orbit::{OrbitRequest, OrbitYaw};
use super::*;
use crate::control::VehicleState;
use crate::profile::Profile;

const DT_US: u64 = 2000;

struct Sim {
    c: Commander,
    t_us: u64,
    est: VehicleState,
    texts: Vec<String>,
}

impl Sim {
    fn new(profile: Profile) -> Self {
        let cfg = CommanderConfig::from_extra(&crate::params::ExtraParams::for_profile(profile));
        Self {
            c: Commander::new(cfg, Vec3::zeros(), 0.0),
            t_us: 0,
            est: VehicleState::at_rest(Vec3::zeros()),
            texts: Vec::new(),
        }
    }

    fn step(&mut self) -> CommanderOutput {
        self.t_us += DT_US;
        let out = self.c.update(self.t_us, Some(&self.est));
        if out.armed {
            let mut p = out.setpoint.pos_m;
            p.z = p.z.max(0.0);
            self.est.pos_m = p;
            self.est.vel_mps = if p.z > 0.0 {
                out.setpoint.vel_mps
            } else {
                Vec3::zeros()
            };
            self.est.rot = nalgebra::Rotation3::from_axis_angle(
                &nalgebra::Vector3::z_axis(),
                out.setpoint.yaw_rad,
            )
            .into_inner();
        } else {
            self.est.pos_m.z = 0.0;
            self.est.vel_mps = Vec3::zeros();
        }
        for e in self.c.take_events() {
            if let Event::Text(_, s) = e {
                self.texts.push(s);
            }
        }
        out
    }

    fn run_s(&mut self, s: f64) -> CommanderOutput {
        let n = (s * 1e6 / DT_US as f64) as u64;
        let mut o = self.step();
        for _ in 1..n {
            o = self.step();
        }
        o
    }

    fn req(&mut self, r: Request) -> Result<(), Refusal> {
        self.c.request(self.t_us, r, true)
    }

    fn hover_at(&mut self, h: f64) {
        self.run_s(0.1);
        self.req(Request::Arm { force: false }).unwrap();
        self.req(Request::Takeoff { height_m: h }).unwrap();
        self.run_s(20.0);
        assert!((self.est.pos_m.z - h).abs() < 1e-3, "{}", self.est.pos_m.z);
    }
}

fn velocity(v: [f64; 3]) -> OffboardTarget {
    OffboardTarget {
        vel_mps: v,
        ..OffboardTarget::EMPTY
    }
}

#[test]
fn offboard_on_one_setpoint_then_the_loss_failsafe() {
    // Lab: one set-point is no stream.
    let mut lab = Sim::new(Profile::Lab);
    lab.hover_at(1.0);
    lab.c.offboard_setpoint(lab.t_us, velocity([0.0; 3]));
    lab.step();
    let e = lab.req(Request::SetMode(FlightMode::Offboard)).unwrap_err();
    assert!(e.text().contains("2 Hz"), "{}", e.text());

    // px4-sitl: MAVSDK's pattern, one set-point then start 12 ms later.
    let mut s = Sim::new(Profile::Px4Sitl);
    s.hover_at(2.5);
    s.c.offboard_setpoint(s.t_us, velocity([0.0; 3]));
    s.run_s(0.012);
    s.req(Request::SetMode(FlightMode::Offboard)).unwrap();
    assert_eq!(s.c.mode(), FlightMode::Offboard);
    // No more set-points: hold after COM_OF_LOSS_T (0.5 s) ...
    s.run_s(0.45);
    assert_eq!(s.c.mode(), FlightMode::Offboard, "within COM_OF_LOSS_T");
    s.run_s(0.1);
    assert_eq!(s.c.mode(), FlightMode::Loiter, "held after the loss");
    // ... and land after COM_OF_LAND_T (5 s) more.
    s.run_s(5.1);
    assert_eq!(s.c.mode(), FlightMode::Land, "texts {:?}", s.texts);
    // A stale set-point does not enter OFFBOARD: the refusal says how old.
    let mut s = Sim::new(Profile::Px4Sitl);
    s.hover_at(2.5);
    s.c.offboard_setpoint(s.t_us, velocity([0.0; 3]));
    s.run_s(0.8);
    let e = s.req(Request::SetMode(FlightMode::Offboard)).unwrap_err();
    assert!(
        e.text().contains("COM_OF_LOSS_T") && e.text().contains("0.80 s ago"),
        "{}",
        e.text()
    );
}

#[test]
fn orbit_is_the_circle_entered_without_a_step() {
    let mut s = Sim::new(Profile::Px4Sitl);
    s.hover_at(2.0);
    let req = OrbitRequest {
        radius_m: 1.5,
        speed_mps: 0.75,
        yaw: OrbitYaw::FrontToCentre,
        center_m: [1.5, 0.0, 2.5],
        orbits_rad: f64::NAN,
    };
    s.req(Request::Orbit(req)).unwrap();
    assert!(s.c.orbit().is_some());
    assert_eq!(s.c.mode(), FlightMode::Posctl, "PX4: POSCTL main mode");
    // The transfer onto the circle, sampled: the set-point velocity changes
    // by at most a few cm/s per tick (no step), 2 ms apart.
    let mut prev = s.step().setpoint;
    let mut max_dv = 0.0f64;
    let mut max_r = 0.0f64;
    let centre = Vec3::new(1.5, 0.0, 2.5);
    for _ in 0..(15.0e6 / DT_US as f64) as usize {
        let sp = s.step().setpoint;
        max_dv = max_dv.max((sp.vel_mps - prev.vel_mps).norm());
        max_r = max_r.max((sp.pos_m.xy() - centre.xy()).norm());
        prev = sp;
    }
    assert!(max_dv < 0.01, "velocity jump {max_dv} m/s in one tick");
    // No excursion: the entry point is on the tangent 0.75 m (v·T/2, T = 2 s)
    // behind the start point, √(1.5² + 0.75²) = 1.68 m from the centre.
    assert!(max_r < 1.68, "entry reached {max_r:.3} m from the centre");
    // One turn on the circle: radius, height, speed and heading.
    let c = Vec3::new(1.5, 0.0, 2.5);
    for _ in 0..(12.6e6 / DT_US as f64) as usize {
        let sp = s.step().setpoint;
        let r = (sp.pos_m.xy() - c.xy()).norm();
        assert!((r - 1.5).abs() < 1e-6, "radius {r}");
        assert!((sp.pos_m.z - 2.5).abs() < 1e-9);
        assert!(
            (sp.vel_mps.norm() - 0.75).abs() < 1e-6,
            "speed {}",
            sp.vel_mps.norm()
        );
        let to_c = c - sp.pos_m;
        let err = (sp.yaw_rad - to_c.y.atan2(to_c.x) + std::f64::consts::PI)
            .rem_euclid(std::f64::consts::TAU)
            - std::f64::consts::PI;
        assert!(err.abs() < 1e-6, "front to centre: {err}");
    }
    // Radius positive: clockwise seen from above (ω < 0 in the z-up world).
    assert!(s.c.orbit().is_some_and(|o| o.circle.omega_radps < 0.0));
    // A mode change ends it.
    s.req(Request::SetMode(FlightMode::Loiter)).unwrap();
    assert!(s.c.orbit().is_none());
    // Beyond the geofence cylinder: refused with the distance.
    let far = OrbitRequest {
        center_m: [995.0, 0.0, 2.0],
        radius_m: 10.0,
        ..req
    };
    let e = s.req(Request::Orbit(far)).unwrap_err();
    assert!(e.text().contains("1005.0 m from home"), "{}", e.text());
    // The lab has no orbit.
    let mut lab = Sim::new(Profile::Lab);
    lab.hover_at(1.0);
    assert!(lab.req(Request::Orbit(req)).is_err());
}

fn square(h: f64) -> GeoZones {
    GeoZones {
        inclusion: vec![Zone::Polygon(vec![[-h, -h], [h, -h], [h, h], [-h, h]])],
        exclusion: vec![],
    }
}

#[test]
fn uploaded_zones_refuse_points_and_a_breach_holds() {
    let mut s = Sim::new(Profile::Px4Sitl);
    s.c.set_geofence(square(3.0));
    s.hover_at(2.0);
    let e = s
        .req(Request::Reposition {
            pos_m: [0.0, -5.0, 2.0],
            yaw_rad: f64::NAN,
        })
        .unwrap_err();
    assert!(
        e.text().contains("2.00 m outside inclusion polygon 1"),
        "{}",
        e.text()
    );
    // Off-board velocity East (world −y) at 1 m/s: out of the square's East edge.
    s.c.offboard_setpoint(s.t_us, velocity([0.0, -1.0, 0.0]));
    s.req(Request::SetMode(FlightMode::Offboard)).unwrap();
    for _ in 0..50 {
        s.c.offboard_setpoint(s.t_us, velocity([0.0, -1.0, 0.0]));
        s.run_s(0.1);
    }
    assert_eq!(
        s.c.mode(),
        FlightMode::Loiter,
        "GF_ACTION 1 holds; texts {:?}",
        s.texts
    );
    let y = s.est.pos_m.y;
    assert!(
        (-3.0 - FENCE_MARGIN_M - 0.01..-3.0 - FENCE_MARGIN_M + 0.01).contains(&y),
        "held at y = {y}"
    );
    assert!(
        s.texts
            .iter()
            .any(|t| t.contains("Geofence breached") && t.contains("inclusion polygon")),
        "{:?}",
        s.texts
    );
}

#[test]
fn rtl_lands_at_the_nearest_rally_point() {
    let mut s = Sim::new(Profile::Px4Sitl);
    s.c.set_rally_points(vec![Vec3::new(20.0, 0.0, 0.0), Vec3::new(4.0, 3.0, 0.0)]);
    s.hover_at(2.0);
    s.req(Request::Reposition {
        pos_m: [5.0, 5.0, 2.0],
        yaw_rad: f64::NAN,
    })
    .unwrap();
    s.run_s(30.0);
    s.req(Request::ReturnToLaunch).unwrap();
    let o = s.run_s(80.0);
    assert!(
        s.texts.iter().any(|t| t.contains("nearest rally point")),
        "{:?}",
        s.texts
    );
    assert!(!o.armed, "landed and disarmed; texts {:?}", s.texts);
    let d = (s.est.pos_m.xy() - Vec3::new(4.0, 3.0, 0.0).xy()).norm();
    assert!(
        d < 0.6,
        "landed {d:.2} m from the nearest rally point (landing prediction)"
    );
}
