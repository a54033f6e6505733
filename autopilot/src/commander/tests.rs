//! Commander behaviours against an ideal vehicle that is wherever its set-point
//! says (clamped to the floor): the mode logic, not the control, is under test.

use super::*;
use crate::control::VehicleState;
use mission::{LandSpec, Leg, Sequence, TakeoffSpec, TransferSpec};
use qball::Mat3;

const DT_US: u64 = 2000;

struct Sim {
    c: Commander,
    t_us: u64,
    est: VehicleState,
    out: Option<CommanderOutput>,
    events: Vec<Event>,
}

impl Sim {
    fn new() -> Self {
        Self {
            c: Commander::new(CommanderConfig::default(), Vec3::zeros(), 0.0),
            t_us: 0,
            est: VehicleState::at_rest(Vec3::zeros()),
            out: None,
            events: Vec::new(),
        }
    }

    fn step(&mut self) -> CommanderOutput {
        self.t_us += DT_US;
        let out = self.c.update(self.t_us, Some(&self.est));
        if out.armed && out.descend_blind {
            // The blind descent: down at its speed until the floor.
            let dz = BLIND_DESCENT_MPS * DT_US as f64 * 1e-6;
            self.est.pos_m.z = (self.est.pos_m.z - dz).max(0.0);
            self.est.vel_mps = if self.est.pos_m.z > 0.0 {
                Vec3::new(0.0, 0.0, -BLIND_DESCENT_MPS)
            } else {
                Vec3::zeros()
            };
        } else if out.armed {
            let mut p = out.setpoint.pos_m;
            p.z = p.z.max(0.0);
            self.est.pos_m = p;
            self.est.vel_mps = if p.z > 0.0 {
                out.setpoint.vel_mps
            } else {
                Vec3::zeros()
            };
        } else {
            // Motors off: it falls to the floor.
            self.est.pos_m.z = 0.0;
            self.est.vel_mps = Vec3::zeros();
        }
        self.events.extend(self.c.take_events());
        self.out = Some(out);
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

    fn texts(&self) -> Vec<String> {
        self.events
            .iter()
            .filter_map(|e| match e {
                Event::Text(_, s) => Some(s.clone()),
                _ => None,
            })
            .collect()
    }
}

#[test]
fn arming_needs_an_estimate_unless_forced() {
    let mut s = Sim::new();
    s.run_s(0.1);
    let r = s.c.request(s.t_us, Request::Arm { force: false }, false);
    assert!(matches!(r, Err(Refusal::NotNow(_))), "{r:?}");
    assert!(!s.c.armed());
    assert!(s
        .c
        .take_events()
        .iter()
        .any(|e| matches!(e, Event::Text(Severity::Warning, t) if t.contains("Arming denied"))));
    assert_eq!(
        s.c.request(s.t_us, Request::Arm { force: true }, false),
        Ok(())
    );
    assert!(s.c.armed());
}

#[test]
fn takeoff_while_disarmed_is_refused() {
    let mut s = Sim::new();
    s.run_s(0.1);
    let r = s.req(Request::Takeoff { height_m: 1.0 });
    assert!(
        matches!(r, Err(Refusal::NotNow(ref t)) if t.contains("disarmed")),
        "{r:?}"
    );
    assert_eq!(s.c.mode(), FlightMode::Posctl);
    let r = s.req(Request::SetMode(FlightMode::Takeoff));
    assert!(matches!(r, Err(Refusal::NotNow(_))));
}

#[test]
fn takeoff_hover_land_disarm() {
    let mut s = Sim::new();
    s.run_s(0.1);
    s.req(Request::Arm { force: false }).unwrap();
    assert_eq!(s.run_s(0.5).landed_state, LandedState::OnGround);
    s.req(Request::Takeoff { height_m: f64::NAN }).unwrap();
    assert_eq!(s.c.mode(), FlightMode::Takeoff);
    let o = s.run_s(1.0);
    assert_eq!(o.landed_state, LandedState::Takeoff);
    let o = s.run_s(10.0);
    assert_eq!(s.c.mode(), FlightMode::Loiter, "take-off ends in LOITER");
    assert!(
        (o.setpoint.pos_m.z - 1.0).abs() < 1e-9,
        "MIS_TAKEOFF_ALT 1 m"
    );
    assert_eq!(o.landed_state, LandedState::InAir);
    assert!(!o.hold_integrators);
    // Disarm in flight needs the force flag.
    let r = s.req(Request::Disarm { force: false });
    assert!(matches!(r, Err(Refusal::NotNow(_))));
    assert!(s.c.armed());
    s.req(Request::Land).unwrap();
    assert_eq!(s.c.mode(), FlightMode::Land);
    let o = s.run_s(3.0);
    assert_eq!(o.landed_state, LandedState::Landing);
    let o = s.run_s(20.0);
    assert!(!o.armed, "landed and disarmed");
    assert_eq!(
        s.c.mode(),
        FlightMode::Posctl,
        "mode back to POSCTL after landing"
    );
    assert!(s.est.pos_m.z.abs() < 1e-9);
    assert!(s.texts().iter().any(|t| t.contains("Landed")));
}

#[test]
fn takeoff_height_is_checked() {
    let mut s = Sim::new();
    s.run_s(0.1);
    s.req(Request::Arm { force: false }).unwrap();
    for h in [-1.0, 0.05, 100.0] {
        let r = s.req(Request::Takeoff { height_m: h });
        assert!(matches!(r, Err(Refusal::Denied(_))), "{h}: {r:?}");
    }
    assert_eq!(s.c.mode(), FlightMode::Posctl);
}

#[test]
fn armed_idle_on_the_floor_disarms_itself() {
    let mut s = Sim::new();
    s.run_s(0.1);
    s.req(Request::Arm { force: false }).unwrap();
    let o = s.run_s(5.0);
    assert!(o.armed && o.hold_integrators);
    assert!(o.setpoint.pos_m.z < 0.0, "presses on the floor");
    let o = s.run_s(6.0);
    assert!(!o.armed, "COM_DISARM_PRFLT 10 s");
}

fn fly_to_hover(s: &mut Sim) {
    s.run_s(0.1);
    s.req(Request::Arm { force: false }).unwrap();
    s.req(Request::Takeoff { height_m: 1.0 }).unwrap();
    s.run_s(12.0);
    assert_eq!(s.c.mode(), FlightMode::Loiter);
}

fn offboard_target(x: f64) -> OffboardTarget {
    OffboardTarget {
        pos_m: [x, 0.0, 1.0],
        ..OffboardTarget::EMPTY
    }
}

#[test]
fn offboard_needs_a_stream_then_fails_safe() {
    let mut s = Sim::new();
    fly_to_hover(&mut s);
    let r = s.req(Request::SetMode(FlightMode::Offboard));
    assert!(
        matches!(r, Err(Refusal::NotNow(ref t)) if t.contains("stream")),
        "{r:?}"
    );
    // 10 Hz stream for 1 s, then switch.
    for _ in 0..10 {
        s.c.offboard_setpoint(s.t_us, offboard_target(0.5));
        s.run_s(0.1);
    }
    s.req(Request::SetMode(FlightMode::Offboard)).unwrap();
    for _ in 0..20 {
        s.c.offboard_setpoint(s.t_us, offboard_target(0.5));
        s.run_s(0.1);
    }
    assert_eq!(s.c.mode(), FlightMode::Offboard);
    assert!((s.est.pos_m.x - 0.5).abs() < 1e-9);
    // Stream stops (the last set-point is 0.1 s old): hold once it is 0.5 s
    // old, land 5 s later.
    s.run_s(0.35);
    assert_eq!(s.c.mode(), FlightMode::Offboard);
    s.run_s(0.1);
    assert_eq!(s.c.mode(), FlightMode::Loiter);
    s.run_s(4.8);
    assert_eq!(s.c.mode(), FlightMode::Loiter);
    s.run_s(0.3);
    assert_eq!(s.c.mode(), FlightMode::Land);
    let o = s.run_s(20.0);
    assert!(!o.armed);
    let t = s.texts();
    assert!(t.iter().any(|x| x.contains("lost: holding")));
    assert!(t.iter().any(|x| x.contains("landing")));
}

fn mission_plan() -> MissionPlan {
    let tr = TransferSpec::default();
    let goto = |x: f64| Leg::Goto {
        pos_m: [x, 0.0, 1.0],
        yaw_rad: f64::NAN,
        hold_s: 0.5,
        acceptance_m: 0.1,
        transfer: tr,
    };
    MissionPlan {
        sequence: Sequence {
            legs: vec![
                Leg::Takeoff(TakeoffSpec {
                    height_m: 1.0,
                    ..TakeoffSpec::default()
                }),
                goto(0.5),
                goto(-0.5),
                Leg::Land {
                    spec: LandSpec::default(),
                    point_xy_m: None,
                    transfer: tr,
                },
            ],
        },
        leg_items: vec![0, 1, 2, 3],
        item_count: 4,
    }
}

#[test]
fn mission_without_upload_is_refused() {
    let mut s = Sim::new();
    s.run_s(0.1);
    let r = s.req(Request::SetMode(FlightMode::Mission));
    assert!(
        matches!(r, Err(Refusal::NotNow(ref t)) if t.contains("no mission")),
        "{r:?}"
    );
    let r = s.req(Request::MissionStart { first_item: 0 });
    assert!(matches!(r, Err(Refusal::NotNow(_))));
}

#[test]
fn mission_flies_every_item_and_lands() {
    let mut s = Sim::new();
    s.run_s(0.1);
    s.c.set_mission(mission_plan()).unwrap();
    s.req(Request::SetMode(FlightMode::Mission)).unwrap();
    s.req(Request::Arm { force: false }).unwrap();
    assert!(s.c.mission_running());
    assert_eq!(s.c.mission_state(), MissionState::Active);
    let o = s.run_s(60.0);
    assert_eq!(s.c.mission_state(), MissionState::Complete);
    assert!(!o.armed, "landed and disarmed");
    let reached: Vec<u16> = s
        .events
        .iter()
        .filter_map(|e| match e {
            Event::ItemReached(i) => Some(*i),
            _ => None,
        })
        .collect();
    assert_eq!(reached, vec![0, 1, 2, 3]);
    assert!(
        (s.est.pos_m.x + 0.5).abs() < 0.05,
        "landed near the last point"
    );
    assert!(s.texts().iter().any(|t| t.contains("Mission complete")));
}

#[test]
fn mission_cannot_change_while_flying() {
    let mut s = Sim::new();
    s.run_s(0.1);
    s.c.set_mission(mission_plan()).unwrap();
    s.req(Request::SetMode(FlightMode::Mission)).unwrap();
    s.req(Request::Arm { force: false }).unwrap();
    s.run_s(2.0);
    assert!(matches!(
        s.c.set_mission(MissionPlan::default()),
        Err(Refusal::NotNow(_))
    ));
    assert_eq!(s.c.mission().item_count, 4);
}

#[test]
fn rtl_lands_at_home() {
    let mut s = Sim::new();
    fly_to_hover(&mut s);
    s.req(Request::Reposition {
        pos_m: [1.0, 1.0, f64::NAN],
        yaw_rad: f64::NAN,
    })
    .unwrap();
    s.run_s(10.0);
    assert!((s.est.pos_m - Vec3::new(1.0, 1.0, 1.0)).norm() < 1e-6);
    s.req(Request::ReturnToLaunch).unwrap();
    let o = s.run_s(40.0);
    assert!(!o.armed);
    assert!(s.est.pos_m.xy().norm() < 1e-6, "at home: {:?}", s.est.pos_m);
}

#[test]
fn reposition_is_checked_against_the_fence() {
    let mut s = Sim::new();
    fly_to_hover(&mut s);
    let r = s.req(Request::Reposition {
        pos_m: [100.0, 0.0, 1.0],
        yaw_rad: f64::NAN,
    });
    assert!(matches!(r, Err(Refusal::Denied(ref t)) if t.contains("GF_MAX_HOR_DIST")));
}

#[test]
fn parameter_defaults_are_the_commander_defaults() {
    let x = crate::params::ExtraParams::default();
    assert_eq!(CommanderConfig::from_extra(&x), CommanderConfig::default());
}

#[test]
fn mission_without_landing_reports_every_item_then_loiters() {
    let mut s = Sim::new();
    fly_to_hover(&mut s);
    let tr = TransferSpec::default();
    let goto = |x: f64| Leg::Goto {
        pos_m: [x, 0.0, 1.0],
        yaw_rad: f64::NAN,
        hold_s: 0.5,
        acceptance_m: 0.15,
        transfer: tr,
    };
    s.c.set_mission(MissionPlan {
        sequence: Sequence {
            legs: vec![goto(0.5), goto(0.0)],
        },
        leg_items: vec![0, 1],
        item_count: 2,
    })
    .unwrap();
    s.events.clear();
    s.req(Request::SetMode(FlightMode::Mission)).unwrap();
    s.run_s(30.0);
    let reached: Vec<u16> = s
        .events
        .iter()
        .filter_map(|e| match e {
            Event::ItemReached(i) => Some(*i),
            _ => None,
        })
        .collect();
    assert_eq!(reached, vec![0, 1]);
    assert_eq!(s.c.mode(), FlightMode::Loiter);
    assert_eq!(s.c.mission_state(), MissionState::Complete);
}

#[test]
fn offboard_loss_action_return() {
    let mut s = Sim::new();
    s.c.set_config(CommanderConfig {
        offboard_loss_action: LossAction::Return,
        ..CommanderConfig::default()
    });
    fly_to_hover(&mut s);
    for _ in 0..10 {
        s.c.offboard_setpoint(s.t_us, offboard_target(0.5));
        s.run_s(0.1);
    }
    s.req(Request::SetMode(FlightMode::Offboard)).unwrap();
    s.run_s(0.5);
    assert_eq!(s.c.mode(), FlightMode::Loiter);
    s.run_s(5.2);
    assert_eq!(s.c.mode(), FlightMode::Rtl);
    let o = s.run_s(30.0);
    assert!(!o.armed);
    assert!(s.est.pos_m.xy().norm() < 1e-6, "landed at home");
}

#[test]
fn geofence_breach_by_an_offboard_stream_holds_once() {
    let mut s = Sim::new();
    fly_to_hover(&mut s);
    // Stream a velocity that carries the vehicle past GF_MAX_HOR_DIST (5 m).
    let v = OffboardTarget {
        vel_mps: [1.0, 0.0, 0.0],
        pos_m: [f64::NAN, f64::NAN, 1.0],
        ..OffboardTarget::EMPTY
    };
    for _ in 0..10 {
        s.c.offboard_setpoint(s.t_us, v);
        s.run_s(0.1);
    }
    s.req(Request::SetMode(FlightMode::Offboard)).unwrap();
    for _ in 0..80 {
        s.c.offboard_setpoint(s.t_us, v);
        s.run_s(0.1);
    }
    assert_eq!(s.c.mode(), FlightMode::Loiter, "GF_ACTION hold");
    let x = s.est.pos_m.x;
    assert!((5.2..5.4).contains(&x), "held just past the fence: {x}");
    let breaches = s
        .texts()
        .iter()
        .filter(|t| t.contains("Geofence breached"))
        .count();
    assert_eq!(breaches, 1);
    // Then it lands after FENCE_HOLD_S.
    s.run_s(FENCE_HOLD_S + 0.2);
    assert_eq!(s.c.mode(), FlightMode::Land);
    let o = s.run_s(20.0);
    assert!(!o.armed);
}

#[test]
fn offboard_setpoints_outside_the_fence_are_refused() {
    let mut s = Sim::new();
    fly_to_hover(&mut s);
    for _ in 0..10 {
        s.c.offboard_setpoint(s.t_us, offboard_target(10.0));
        s.run_s(0.1);
    }
    assert!(
        !s.c.offboard_streaming(s.t_us),
        "refused set-points are no stream"
    );
    let n = s.texts().iter().filter(|t| t.contains("refused")).count();
    assert_eq!(n, 1, "one warning per stream");
}

#[test]
fn sequences_are_checked_against_the_fence() {
    let s = Sim::new();
    let fence = s.c.fence();
    for (_, text) in mission::shipped_missions() {
        let f = mission::MissionFile::from_toml_str(text).unwrap();
        assert!(
            fence.check_sequence(&Sequence::from_plan(&f.plan)).is_ok(),
            "{}",
            f.name
        );
    }
    let far = Sequence {
        legs: vec![Leg::Goto {
            pos_m: [0.0, 6.0, 1.0],
            yaw_rad: f64::NAN,
            hold_s: 1.0,
            acceptance_m: 0.1,
            transfer: TransferSpec::default(),
        }],
    };
    let e = fence.check_sequence(&far).unwrap_err();
    assert_eq!(e.0, 0);
    assert!(e.1.contains("GF_MAX_HOR_DIST"), "{}", e.1);
    let mut high = mission::MissionFile::from_toml_str(mission::shipped_missions()[0].1).unwrap();
    high.plan.takeoff.height_m = 10.0;
    let e = fence
        .check_sequence(&Sequence::from_plan(&high.plan))
        .unwrap_err();
    assert!(e.1.contains("GF_MAX_VER_DIST"), "{}", e.1);
}

/// Fuzz finding F1: the check samples the transfers between legs, not only
/// the legs' own points. A circle of 4.7 m radius at 1 rad/s is inside the
/// 5 m fence, and so is the hold on its end point; the transfer that brakes
/// from 4.7 m/s to that hold (at up to the circle's own 4.7 m/s²) runs on
/// along the tangent for over a metre and crosses the fence.
#[test]
fn sequences_are_checked_along_their_transfers() {
    use mission::trajectory::{Circle, Hold};
    use mission::{TrackSpec, TrajectorySpec};
    let s = Sim::new();
    let fence = s.c.fence();
    let circle = TrajectorySpec::Circle(Circle {
        center_m: [0.0, 0.0, 1.0],
        radius_m: 4.7,
        omega_radps: 1.0,
        phase_rad: 0.0,
        yaw_rad: 0.0,
        yaw_rate_radps: 0.0,
    });
    // Into the circle by a step (the set-point jumps onto it: nothing swings
    // out), out of it by the default smooth transfer.
    let step = TransferSpec {
        mode: mission::TransferMode::Step,
        ..TransferSpec::default()
    };
    let track = |transfer, trajectory, duration_s| Leg::Track {
        transfer,
        track: TrackSpec {
            trajectory,
            duration_s,
        },
    };
    let smooth = TransferSpec::default();
    let lap = std::f64::consts::TAU;
    let end = mission::Trajectory::sample(&circle, lap).pos_m;
    let hold = TrajectorySpec::Hold(Hold {
        pos_m: [end.x, end.y, end.z],
        yaw_rad: 0.0,
    });
    let takeoff = Leg::Takeoff(TakeoffSpec::default());
    let seq = Sequence {
        legs: vec![takeoff, track(step, circle, lap), track(smooth, hold, 5.0)],
    };
    let e = fence.check_sequence(&seq).unwrap_err();
    assert_eq!(e.0, 2, "the exit transfer, in the hold's leg: {}", e.1);
    assert!(e.1.starts_with("transfer at t = "), "{}", e.1);
    assert!(e.1.contains("GF_MAX_HOR_DIST"), "{}", e.1);
    // The same legs slowly (0.1 rad/s, 0.47 m/s): accepted.
    let slow = TrajectorySpec::Circle(Circle {
        omega_radps: 0.1,
        ..match circle {
            TrajectorySpec::Circle(c) => c,
            _ => unreachable!(),
        }
    });
    let seq = Sequence {
        legs: vec![takeoff, track(step, slow, 5.0), track(smooth, hold, 5.0)],
    };
    assert!(fence.check_sequence(&seq).is_ok());
}

#[test]
fn gcs_loss_holds_then_lands_only_after_a_gcs_was_seen() {
    let mut s = Sim::new();
    fly_to_hover(&mut s);
    // No ground station heartbeat ever: nothing happens.
    s.run_s(10.0);
    assert_eq!(s.c.mode(), FlightMode::Loiter);
    assert!(!s.texts().iter().any(|t| t.contains("link lost")));
    // A ground station appears, then goes quiet.
    s.c.gcs_heartbeat(s.t_us);
    s.run_s(4.9);
    assert!(!s.texts().iter().any(|t| t.contains("link lost")));
    s.run_s(0.2);
    assert!(s.texts().iter().any(|t| t.contains("link lost")));
    assert_eq!(s.c.mode(), FlightMode::Loiter, "hold first");
    s.run_s(5.1);
    assert_eq!(s.c.mode(), FlightMode::Land, "then land");
    let o = s.run_s(20.0);
    assert!(!o.armed);
}

#[test]
fn gcs_regained_during_the_hold_cancels_the_landing() {
    let mut s = Sim::new();
    fly_to_hover(&mut s);
    s.c.gcs_heartbeat(s.t_us);
    s.run_s(5.5);
    assert!(s.texts().iter().any(|t| t.contains("link lost")));
    s.c.gcs_heartbeat(s.t_us);
    s.run_s(8.0);
    assert_eq!(s.c.mode(), FlightMode::Loiter, "stays holding, no landing");
    assert!(s.texts().iter().any(|t| t.contains("regained")));
}

#[test]
fn battery_warns_then_lands_and_blocks_arming() {
    let mut s = Sim::new();
    fly_to_hover(&mut s);
    s.c.set_health(true, 0.24);
    s.run_s(0.1);
    assert!(s.texts().iter().any(|t| t.contains("Battery low")));
    assert_eq!(s.c.mode(), FlightMode::Loiter);
    s.c.set_health(true, 0.14);
    s.run_s(0.1);
    assert_eq!(s.c.mode(), FlightMode::Land);
    let o = s.run_s(20.0);
    assert!(!o.armed);
    let warnings = s.texts().iter().filter(|t| t.contains("Battery")).count();
    assert_eq!(warnings, 2, "each warning once");
    let r = s.req(Request::Arm { force: false });
    assert!(
        matches!(r, Err(Refusal::NotNow(ref t)) if t.contains("battery")),
        "{r:?}"
    );
}

#[test]
fn motion_capture_loss_descends_blind_and_disarms() {
    let mut s = Sim::new();
    fly_to_hover(&mut s);
    s.c.set_health(false, 1.0);
    let o = s.run_s(0.1);
    assert!(o.descend_blind);
    assert_eq!(s.c.mode(), FlightMode::Land);
    // 1 m at 0.3 m/s ≈ 3.3 s, then 1 s still.
    let o = s.run_s(3.0);
    assert!(o.armed && o.descend_blind);
    let o = s.run_s(3.0);
    assert!(!o.armed, "disarmed after touchdown");
    assert!(!o.descend_blind);
    let t = s.texts();
    assert!(t.iter().any(|x| x.contains("Motion capture lost")));
    assert!(t.iter().any(|x| x.contains("touchdown")));
}

#[test]
fn motion_capture_loss_on_the_floor_is_not_a_descent() {
    let mut s = Sim::new();
    s.run_s(0.1);
    s.c.set_health(false, 1.0);
    let o = s.run_s(1.0);
    assert!(!o.descend_blind);
    let r = s.c.request(s.t_us, Request::Arm { force: false }, false);
    assert!(matches!(r, Err(Refusal::NotNow(_))));
}

#[test]
fn a_flipped_vehicle_is_disarmed_and_cannot_rearm() {
    let mut s = Sim::new();
    fly_to_hover(&mut s);
    // On its back: the estimate says tilt 180°.
    s.est.rot = qball::so3::exp(&Vec3::new(std::f64::consts::PI, 0.0, 0.0));
    let t0 = s.t_us;
    let mut o = s.step();
    while o.armed && s.t_us - t0 < 1_000_000 {
        // Hold the attitude: the ideal Sim only moves the position.
        o = s.step();
    }
    assert!(!o.armed, "disarmed by the crash detector");
    let dt = (s.t_us - t0) as f64 * 1e-6;
    assert!(
        (CRASH_DWELL_S..CRASH_DWELL_S + 0.05).contains(&dt),
        "after {dt} s"
    );
    assert!(s.c.crashed());
    assert!(s.texts().iter().any(|t| t.contains("Crash detected")));
    let r = s.req(Request::Arm { force: false });
    assert!(
        matches!(r, Err(Refusal::NotNow(ref t)) if t.contains("not level")),
        "{r:?}"
    );
}

#[test]
fn a_brief_large_tilt_is_not_a_crash() {
    let mut s = Sim::new();
    fly_to_hover(&mut s);
    s.est.rot = qball::so3::exp(&Vec3::new(1.2, 0.0, 0.0));
    s.run_s(0.2);
    s.est.rot = Mat3::identity();
    let o = s.run_s(1.0);
    assert!(o.armed);
    assert!(!s.c.crashed());
}
