//! SequenceRunner against two synthetic vehicles: an ideal one whose
//! observation is the previous set-point, and a lagging one (first-order lag,
//! τ = 0.3 s) that really has to catch up with every jump and transfer.

use mission::sequence::{SequenceCommand, SequenceRunner, GOTO_ACCEPTANCE_TIMEOUT_S};
use mission::{
    Circle, FlatOutput, Hold, LandSpec, Leg, Phase, Plan, Sequence, TakeoffSpec, TrackSpec,
    Trajectory, TrajectorySpec, TransferMode, TransferSpec, VehicleObs,
};
use nalgebra::Vector3;
use proptest::prelude::*;

/// 1 kHz, the autopilot's loop rate.
const DT_S: f64 = 0.001;

#[derive(Clone, Copy)]
enum Vehicle {
    /// Observation = previous set-point (touch-down when it is on the floor).
    Ideal,
    /// ṗ = (p_sp − p)/τ.
    Lag { tau_s: f64 },
}

struct Sim {
    vehicle: Vehicle,
    pos_m: Vector3<f64>,
    vel_mps: Vector3<f64>,
}

impl Sim {
    fn new(vehicle: Vehicle, pos_m: Vector3<f64>) -> Self {
        Self {
            vehicle,
            pos_m,
            vel_mps: Vector3::zeros(),
        }
    }

    fn obs(&self) -> VehicleObs {
        VehicleObs {
            pos_m: self.pos_m,
            vel_mps: self.vel_mps,
            landed: self.pos_m.z <= 1e-3,
        }
    }

    fn step(&mut self, c: &SequenceCommand, dt_s: f64) {
        if !c.motors_on {
            self.vel_mps = Vector3::zeros();
            return;
        }
        match self.vehicle {
            Vehicle::Ideal => {
                self.pos_m = c.setpoint.pos_m;
                self.vel_mps = c.setpoint.vel_mps;
            }
            Vehicle::Lag { tau_s } => {
                self.vel_mps = (c.setpoint.pos_m - self.pos_m) / tau_s;
                self.pos_m += self.vel_mps * dt_s;
            }
        }
    }
}

/// Each update: (t, what the vehicle was at when observed, command).
struct Run {
    steps: Vec<(f64, VehicleObs, SequenceCommand)>,
    runner: SequenceRunner,
}

/// Fly `legs` from rest at `start` until finished (plus `extra_s`) or `t_max_s`.
fn fly(legs: Vec<Leg>, start: Vector3<f64>, vehicle: Vehicle, t_max_s: f64, extra_s: f64) -> Run {
    let mut runner = SequenceRunner::new(Sequence { legs }, FlatOutput::hold(start, 0.0), 0.0)
        .expect("valid sequence");
    let mut sim = Sim::new(vehicle, start);
    let mut steps = Vec::new();
    let mut finished_at = None;
    let n = (t_max_s / DT_S).round() as usize;
    for i in 0..=n {
        let t = i as f64 * DT_S;
        let obs = sim.obs();
        let c = runner.update(t, &obs);
        steps.push((t, obs, c));
        sim.step(&c, DT_S);
        if c.finished && finished_at.is_none() {
            finished_at = Some(t);
        }
        if finished_at.is_some_and(|f| t >= f + extra_s) {
            break;
        }
    }
    Run { steps, runner }
}

fn goto(pos_m: [f64; 3], hold_s: f64) -> Leg {
    Leg::Goto {
        pos_m,
        yaw_rad: f64::NAN,
        hold_s,
        acceptance_m: 0.05,
        transfer: TransferSpec::default(),
    }
}

fn takeoff(height_m: f64) -> Leg {
    Leg::Takeoff(TakeoffSpec {
        height_m,
        ..TakeoffSpec::default()
    })
}

const WAYPOINTS: [[f64; 3]; 3] = [[1.0, 0.0, 1.0], [1.0, 1.0, 1.5], [0.0, 1.0, 1.0]];

#[test]
fn goto_waypoints_visited_in_order_and_reported_once_each() {
    // Step mode with no settle time makes the lagging vehicle arrive well
    // after the set-point: only the acceptance check holds the clock back.
    let step = TransferSpec {
        mode: TransferMode::Step,
        settle_s: 0.0,
        ..TransferSpec::default()
    };
    let lag = Vehicle::Lag { tau_s: 0.3 };
    for (vehicle, transfer) in [
        (Vehicle::Ideal, TransferSpec::default()),
        (lag, TransferSpec::default()),
        (lag, step),
    ] {
        let legs = WAYPOINTS
            .iter()
            .map(|p| Leg::Goto {
                pos_m: *p,
                yaw_rad: f64::NAN,
                hold_s: 1.0,
                acceptance_m: 0.05,
                transfer,
            })
            .collect();
        let start = Vector3::new(0.0, 0.0, 1.0);
        let run = fly(legs, start, vehicle, 120.0, 1.0);
        let reached: Vec<(f64, usize)> = run
            .steps
            .iter()
            .filter_map(|(t, _, c)| c.reached.map(|r| (*t, r)))
            .collect();
        assert_eq!(
            reached.iter().map(|r| r.1).collect::<Vec<_>>(),
            vec![0, 1, 2],
            "each waypoint reported once, in order"
        );
        for (k, (t_reached, leg)) in reached.iter().enumerate() {
            let wp = Vector3::from(WAYPOINTS[*leg]);
            // Over the hold before the report the vehicle sat within
            // acceptance (the lag settles well inside 10 s: no timeout).
            let held: Vec<_> = run
                .steps
                .iter()
                .filter(|(t, _, c)| c.leg == *leg && *t > t_reached - 1.0 && *t < *t_reached)
                .collect();
            assert!(held.len() > 900, "leg {leg}: {} updates", held.len());
            for (t, obs, c) in held {
                assert!(
                    (obs.pos_m - wp).norm() <= 0.05,
                    "leg {leg} at {t}: {:?}",
                    obs.pos_m
                );
                assert_eq!(c.phase, Phase::Track, "holding a Goto point is Track");
                assert!((c.setpoint.pos_m - wp).norm() < 1e-12);
            }
            // The leg index moves on at the report.
            let (_, _, c) = run
                .steps
                .iter()
                .find(|(t, _, _)| t == t_reached)
                .expect("report step");
            assert_eq!(c.leg, leg + 1);
            assert_eq!(c.finished, k == 2);
        }
        // Finished: holding the last point, motors on, leg == len.
        let (_, _, last) = run.steps.last().expect("ran");
        assert!(last.finished && last.motors_on);
        assert_eq!(last.leg, 3);
        assert_eq!(run.runner.leg_index(), 3);
        assert_eq!(last.phase, Phase::Track);
        assert_eq!(last.setpoint, FlatOutput::hold(WAYPOINTS[2].into(), 0.0));
    }
}

#[test]
fn nan_components_keep_the_leg_start() {
    // x kept from the start, y and z given; heading NaN kept, then set.
    let legs = vec![
        Leg::Goto {
            pos_m: [f64::NAN, 0.7, 1.2],
            yaw_rad: f64::NAN,
            hold_s: 0.5,
            acceptance_m: 0.05,
            transfer: TransferSpec::default(),
        },
        Leg::Goto {
            pos_m: [f64::NAN, f64::NAN, f64::NAN],
            yaw_rad: 1.0,
            hold_s: 0.5,
            acceptance_m: 0.05,
            transfer: TransferSpec::default(),
        },
    ];
    let start = Vector3::new(0.3, -0.2, 1.0);
    let mut r =
        SequenceRunner::new(Sequence { legs }, FlatOutput::hold(start, 0.4), 0.0).expect("valid");
    let mut sim = Sim::new(Vehicle::Ideal, start);
    let mut c = r.update(0.0, &sim.obs());
    let mut t = 0.0;
    while !c.finished && t < 60.0 {
        t += DT_S;
        sim.step(&c, DT_S);
        c = r.update(t, &sim.obs());
        if c.leg == 1 && c.phase == Phase::Transfer {
            assert!((c.setpoint.pos_m - Vector3::new(0.3, 0.7, 1.2)).norm() < 1e-12);
        }
    }
    assert!(c.finished);
    assert_eq!(c.setpoint.pos_m, Vector3::new(0.3, 0.7, 1.2));
    assert_eq!(c.setpoint.yaw_rad, 1.0);
}

/// Largest |Δp| between consecutive updates outside the Land descent, and
/// where it happened.
fn largest_step(run: &Run) -> (f64, String) {
    let mut worst = (0.0, String::new());
    for w in run.steps.windows(2) {
        let ((_, _, a), (t, _, b)) = (&w[0], &w[1]);
        if b.phase == Phase::Land || b.phase == Phase::Done {
            continue;
        }
        let d = (b.setpoint.pos_m - a.setpoint.pos_m).norm();
        if d > worst.0 {
            worst = (
                d,
                format!(
                    "t = {t}: leg {} {} → leg {} {}",
                    a.leg, a.phase, b.leg, b.phase
                ),
            );
        }
    }
    worst
}

#[test]
fn setpoint_continuous_across_all_leg_joins_in_smooth_mode() {
    // Every kind of join: takeoff → goto → track (moving start and end) →
    // goto (from a moving set-point) → land on a point.
    let circle = Circle {
        center_m: [0.0, 0.0, 1.0],
        radius_m: 0.5,
        omega_radps: 1.0,
        phase_rad: 0.0,
        yaw_rad: 0.0,
        yaw_rate_radps: 0.2,
    };
    let legs = vec![
        takeoff(1.0),
        goto([0.5, 0.5, 1.2], 1.0),
        Leg::Track {
            transfer: TransferSpec::default(),
            track: TrackSpec {
                trajectory: TrajectorySpec::Circle(circle),
                duration_s: 7.0,
            },
        },
        goto([-0.5, 0.0, 1.0], 0.5),
        Leg::Land {
            spec: LandSpec::default(),
            point_xy_m: Some([0.2, -0.3]),
            transfer: TransferSpec::default(),
        },
    ];
    for vehicle in [Vehicle::Ideal, Vehicle::Lag { tau_s: 0.3 }] {
        let run = fly(legs.clone(), Vector3::zeros(), vehicle, 200.0, 0.0);
        let (_, _, last) = run.steps.last().expect("ran");
        assert_eq!(last.phase, Phase::Done);
        // Peak speeds: circle r·ω = 0.5 m/s, transfers 0.5 m/s (leaving the
        // circle at 0.5 m/s), climb 0.5 m/s.
        let v_max_mps = 0.5;
        let (d, at) = largest_step(&run);
        assert!(d <= v_max_mps * DT_S * 1.01 + 1e-9, "{d} at {at}");
        // Every leg was reached, in order, once.
        let reached: Vec<usize> = run.steps.iter().filter_map(|s| s.2.reached).collect();
        assert_eq!(reached, vec![0, 1, 2, 3, 4]);
        // Velocity too is continuous where a transfer takes over a moving
        // set-point (circle end → goto): |Δv| ≤ a_max·dt.
        for w in run.steps.windows(2) {
            let (a, b) = (&w[0].2, &w[1].2);
            if a.leg == 2 && b.leg == 3 {
                let dv = (b.setpoint.vel_mps - a.setpoint.vel_mps).norm();
                assert!(dv <= 0.6 * DT_S, "{dv}");
            }
        }
    }
}

#[test]
fn land_with_a_point_lands_on_it() {
    for vehicle in [Vehicle::Ideal, Vehicle::Lag { tau_s: 0.3 }] {
        let legs = vec![
            takeoff(1.0),
            Leg::Land {
                spec: LandSpec::default(),
                point_xy_m: Some([0.8, -0.6]),
                transfer: TransferSpec::default(),
            },
        ];
        let run = fly(legs, Vector3::zeros(), vehicle, 100.0, 0.5);
        let (_, obs, last) = run.steps.last().expect("ran");
        assert_eq!(last.phase, Phase::Done);
        assert!(!last.motors_on && last.finished);
        let reached: Vec<usize> = run.steps.iter().filter_map(|s| s.2.reached).collect();
        assert_eq!(reached, vec![0, 1]);
        assert_eq!(last.leg, 2);
        let lp = last.landing_point_m.expect("fixed");
        assert_eq!(lp, Vector3::new(0.8, -0.6, 1.0), "at the take-off height");
        assert!((last.setpoint.pos_m - Vector3::new(0.8, -0.6, 0.0)).norm() < 1e-12);
        assert!((obs.pos_m.xy() - lp.xy()).norm() < 0.01, "{:?}", obs.pos_m);
        assert!(obs.pos_m.z < 0.02);
        // While the approach flies: phase Transfer, at constant height, and no
        // landing point reported yet; the descent only starts over the point.
        for (_, _, c) in run.steps.iter().filter(|s| s.2.leg == 1) {
            match c.phase {
                Phase::Transfer => {
                    assert!((c.setpoint.pos_m.z - 1.0).abs() < 1e-12);
                    assert_eq!(c.landing_point_m, None);
                }
                Phase::Land => {
                    assert!((c.setpoint.pos_m.xy() - lp.xy()).norm() < 1e-12);
                    assert_eq!(c.landing_point_m, Some(lp));
                }
                p => panic!("unexpected phase {p} in the land leg"),
            }
        }
    }
}

#[test]
fn predicted_landing_without_a_point() {
    // Goto then land: the point is fixed at the first update in the leg from
    // p + v·T_p (the lagging vehicle is still moving a little).
    let legs = vec![
        goto([1.0, 0.0, 1.0], 0.0),
        Leg::Land {
            spec: LandSpec::default(),
            point_xy_m: None,
            transfer: TransferSpec::default(),
        },
    ];
    let run = fly(
        legs,
        Vector3::new(0.0, 0.0, 1.0),
        Vehicle::Lag { tau_s: 0.3 },
        100.0,
        0.0,
    );
    let i = run
        .steps
        .iter()
        .position(|s| s.2.leg == 1)
        .expect("land leg");
    let (_, obs, c) = &run.steps[i];
    assert_eq!(c.phase, Phase::Land);
    let want = Vector3::new(
        obs.pos_m.x + obs.vel_mps.x * 0.5,
        obs.pos_m.y + obs.vel_mps.y * 0.5,
        obs.pos_m.z,
    );
    assert_eq!(c.landing_point_m, Some(want));
    assert_eq!(run.steps.last().expect("ran").2.phase, Phase::Done);
}

#[test]
fn sequence_without_land_finishes_holding() {
    let legs = vec![takeoff(0.8), goto([0.4, 0.0, 0.8], 2.0)];
    let run = fly(legs, Vector3::zeros(), Vehicle::Ideal, 100.0, 30.0);
    let fin: Vec<_> = run.steps.iter().filter(|s| s.2.finished).collect();
    assert!(fin.len() > 29_000);
    for (_, _, c) in &fin {
        assert!(c.motors_on);
        assert_eq!(c.leg, 2);
        assert_eq!(c.phase, Phase::Track);
        assert_eq!(
            c.setpoint,
            FlatOutput::hold(Vector3::new(0.4, 0.0, 0.8), 0.0)
        );
        assert_eq!(c.landing_point_m, None);
    }
    // `reached` for the last leg exactly once, at the first finished update.
    assert_eq!(fin[0].2.reached, Some(1));
    assert!(fin[1..].iter().all(|s| s.2.reached.is_none()));

    // A track leg last: holds the trajectory's final position, at rest.
    let circle = Circle {
        center_m: [0.0, 0.0, 1.0],
        radius_m: 0.5,
        omega_radps: 0.5,
        ..Circle::table6()
    };
    let legs = vec![Leg::Track {
        transfer: TransferSpec::default(),
        track: TrackSpec {
            trajectory: TrajectorySpec::Circle(circle),
            duration_s: 3.0,
        },
    }];
    let run = fly(legs, Vector3::new(0.0, 0.0, 1.0), Vehicle::Ideal, 60.0, 1.0);
    let (_, _, c) = run.steps.last().expect("ran");
    assert!(c.finished && c.motors_on);
    let end = circle.sample(3.0);
    assert_eq!(c.setpoint, FlatOutput::hold(end.pos_m, end.yaw_rad));
}

#[test]
fn empty_sequence_is_finished_at_once() {
    let start = FlatOutput::hold(Vector3::new(1.0, 2.0, 0.5), 0.3);
    let mut r = SequenceRunner::new(Sequence::default(), start, 5.0).expect("valid");
    assert_eq!(r.leg_index(), 0);
    for t in [0.0, 5.0, 7.0] {
        let c = r.update(t, &Sim::new(Vehicle::Ideal, Vector3::zeros()).obs());
        assert!(c.finished && c.motors_on);
        assert_eq!(c.setpoint, start);
        assert_eq!(c.reached, None);
        assert_eq!(c.leg, 0);
    }
}

#[test]
fn infinite_hold_never_finishes() {
    let legs = vec![
        takeoff(1.0),
        goto([0.5, 0.0, 1.0], f64::INFINITY),
        goto([0.0, 0.0, 1.0], 1.0),
    ];
    for vehicle in [Vehicle::Ideal, Vehicle::Lag { tau_s: 0.3 }] {
        let run = fly(legs.clone(), Vector3::zeros(), vehicle, 300.0, 0.0);
        assert!(run.steps.iter().all(|s| !s.2.finished));
        let reached: Vec<usize> = run.steps.iter().filter_map(|s| s.2.reached).collect();
        assert_eq!(reached, vec![0]);
        let (_, _, c) = run.steps.last().expect("ran");
        assert_eq!(c.leg, 1);
        assert_eq!(c.phase, Phase::Track);
        assert_eq!(c.setpoint.pos_m, Vector3::new(0.5, 0.0, 1.0));
    }
    // Even a jump to the end of time does not leave it.
    let mut r = SequenceRunner::new(
        Sequence { legs },
        FlatOutput::hold(Vector3::zeros(), 0.0),
        0.0,
    )
    .expect("valid");
    let at = |p: [f64; 3]| VehicleObs {
        pos_m: p.into(),
        vel_mps: Vector3::zeros(),
        landed: false,
    };
    r.update(0.0, &at([0.0, 0.0, 0.0]));
    r.update(100.0, &at([0.0, 0.0, 1.0]));
    let c = r.update(1e300, &at([0.5, 0.0, 1.0]));
    assert!(!c.finished);
    assert_eq!(c.leg, 1);
}

#[test]
fn goto_hold_starts_after_the_acceptance_timeout() {
    // A vehicle stuck 0.2 m off the point (acceptance 0.05 m): the hold clock
    // starts GOTO_ACCEPTANCE_TIMEOUT_S after the transfer ends.
    let legs = vec![goto([1.0, 0.0, 1.0], 2.0), goto([0.0, 0.0, 1.0], 0.0)];
    let start = Vector3::new(0.0, 0.0, 1.0);
    let mut r =
        SequenceRunner::new(Sequence { legs }, FlatOutput::hold(start, 0.0), 0.0).expect("valid");
    let stuck = VehicleObs {
        pos_m: Vector3::new(0.8, 0.0, 1.0),
        vel_mps: Vector3::zeros(),
        landed: false,
    };
    // 1 m at 0.5 m/s, 0.5 m/s²: T = max(2, 3.75, √(5.77·1/0.5) = 3.40) = 3.75 s.
    let t_tr = 3.75;
    let t_leave = t_tr + GOTO_ACCEPTANCE_TIMEOUT_S + 2.0;
    for i in 0..((t_leave / DT_S) as usize - 1) {
        let t = i as f64 * DT_S;
        let c = r.update(t, &stuck);
        assert_eq!(c.leg, 0, "t = {t}");
        let want = if t < t_tr {
            Phase::Transfer
        } else {
            Phase::Track
        };
        assert_eq!(c.phase, want, "t = {t}");
    }
    let c = r.update(t_leave + 0.001, &stuck);
    assert_eq!((c.leg, c.reached), (1, Some(0)));
}

#[test]
fn step_mode_goto_jumps_and_settles() {
    let transfer = TransferSpec {
        mode: TransferMode::Step,
        settle_s: 1.5,
        ..TransferSpec::default()
    };
    let legs = vec![Leg::Goto {
        pos_m: [1.0, 0.0, 1.0],
        yaw_rad: 0.5,
        hold_s: 1.0,
        acceptance_m: 0.05,
        transfer,
    }];
    let run = fly(
        legs,
        Vector3::new(0.0, 0.0, 1.0),
        Vehicle::Lag { tau_s: 0.3 },
        30.0,
        0.0,
    );
    let target = FlatOutput::hold(Vector3::new(1.0, 0.0, 1.0), 0.5);
    assert_eq!(run.steps[0].2.setpoint, target, "jump at once");
    for (t, _, c) in &run.steps {
        assert_eq!(c.setpoint, target);
        let want = if *t < 1.5 - 1e-9 {
            Phase::Transfer
        } else {
            Phase::Track
        };
        assert_eq!(c.phase, want, "t = {t}");
    }
    assert!(run.steps.last().expect("ran").2.finished);
}

#[test]
fn legs_completed_in_one_update_report_the_highest() {
    // Track legs end at computed instants (transfer, then duration), so a
    // time jump completes several in one update. (A Goto or Takeoff hold
    // clock starts at the update that sees the vehicle there, so those
    // complete one per update at most when time jumps.)
    let here = [0.0, 0.0, 1.0];
    let hold = Leg::Track {
        transfer: TransferSpec::default(),
        track: TrackSpec {
            trajectory: TrajectorySpec::Hold(Hold {
                pos_m: here,
                yaw_rad: 0.0,
            }),
            duration_s: 1.0,
        },
    };
    let mut r = SequenceRunner::new(
        Sequence {
            legs: vec![hold; 3],
        },
        FlatOutput::hold(here.into(), 0.0),
        0.0,
    )
    .expect("valid");
    let there = VehicleObs {
        pos_m: here.into(),
        vel_mps: Vector3::zeros(),
        landed: false,
    };
    assert_eq!(r.update(0.0, &there).reached, None);
    // Three 2 s (minimum) transfers in place and 1 s of tracking each: 9 s.
    let c = r.update(8.999, &there);
    assert_eq!((c.reached, c.leg), (Some(1), 2));
    let mut r2 = r.clone();
    assert_eq!(r2.update(9.0, &there).reached, Some(2));
    let c = r.update(100.0, &there);
    assert_eq!(c.reached, Some(2));
    assert!(c.finished);
    assert_eq!(r.update(101.0, &there).reached, None);
}

#[test]
fn validation_errors_name_the_leg() {
    let new = |legs: Vec<Leg>| {
        SequenceRunner::new(
            Sequence { legs },
            FlatOutput::hold(Vector3::zeros(), 0.0),
            0.0,
        )
        .map(|_| ())
        .expect_err("invalid")
    };
    let e = new(vec![
        takeoff(1.0),
        goto([1.0, 0.0, 1.0], 1.0),
        goto([1.0, 1.0, 1.0], -1.0),
    ]);
    assert_eq!(e.key, "legs[2].hold_s");
    assert_eq!(
        e.to_string(),
        "legs[2].hold_s: must be >= 0 (inf = hold for ever) (got -1)"
    );

    let mut bad = goto([1.0, 0.0, 1.0], 1.0);
    if let Leg::Goto { acceptance_m, .. } = &mut bad {
        *acceptance_m = f64::NAN;
    }
    assert_eq!(new(vec![takeoff(1.0), bad]).key, "legs[1].acceptance_m");

    let e = new(vec![goto([1.0, f64::INFINITY, 1.0], 1.0)]);
    assert_eq!(e.key, "legs[0].pos_m[1]");
    let e = new(vec![goto([1.0, 0.0, 1.0], f64::NAN)]);
    assert_eq!(e.key, "legs[0].hold_s");

    let track = |duration_s: f64, radius_m: f64| Leg::Track {
        transfer: TransferSpec::default(),
        track: TrackSpec {
            trajectory: TrajectorySpec::Circle(Circle {
                radius_m,
                ..Circle::table6()
            }),
            duration_s,
        },
    };
    assert_eq!(
        new(vec![takeoff(1.0), track(-1.0, 1.0)]).key,
        "legs[1].track.duration_s"
    );
    assert_eq!(
        new(vec![takeoff(1.0), track(10.0, -1.0)]).key,
        "legs[1].track.trajectory.radius_m"
    );
    let mut t = track(10.0, 1.0);
    if let Leg::Track { transfer, .. } = &mut t {
        transfer.max_speed_mps = 0.0;
    }
    assert_eq!(new(vec![t]).key, "legs[0].transfer.max_speed_mps");

    let land = |spec: LandSpec, point_xy_m| Leg::Land {
        spec,
        point_xy_m,
        transfer: TransferSpec::default(),
    };
    let e = new(vec![
        takeoff(1.0),
        land(
            LandSpec {
                step_m: 0.0,
                ..LandSpec::default()
            },
            None,
        ),
    ]);
    assert_eq!(e.key, "legs[1].spec.step_m");
    let e = new(vec![land(LandSpec::default(), Some([0.0, f64::NAN]))]);
    assert_eq!(e.key, "legs[0].point_xy_m[1]");
    // Nothing can follow a landing (the motors are off).
    let e = new(vec![land(LandSpec::default(), None), takeoff(1.0)]);
    assert_eq!(e.key, "legs[0]");

    let e = new(vec![Leg::Takeoff(TakeoffSpec {
        climb_rate_mps: -0.5,
        ..TakeoffSpec::default()
    })]);
    assert_eq!(e.key, "legs[0].climb_rate_mps");

    let e = SequenceRunner::new(
        Sequence::default(),
        FlatOutput::hold(Vector3::new(f64::NAN, 0.0, 0.0), 0.0),
        0.0,
    )
    .map(|_| ())
    .expect_err("invalid");
    assert_eq!(e.key, "start");
    let e = SequenceRunner::new(
        Sequence::default(),
        FlatOutput::hold(Vector3::zeros(), 0.0),
        f64::NAN,
    )
    .map(|_| ())
    .expect_err("invalid");
    assert_eq!(e.key, "t0_s");
}

fn circle_plan() -> Plan {
    Plan {
        takeoff: TakeoffSpec::default(),
        transfer: TransferSpec::default(),
        track: TrackSpec {
            trajectory: TrajectorySpec::Circle(Circle {
                yaw_rate_radps: 0.1,
                ..Circle::table6()
            }),
            duration_s: 20.0,
        },
        land: LandSpec::default(),
    }
}

#[test]
fn track_leg_equals_the_plan_runner() {
    // The plan runner's transfer + track, against a one-leg sequence started
    // at the hover point at the instant the plan's transfer begins, and
    // against the trajectory itself.
    for mode in [TransferMode::Smooth, TransferMode::Step] {
        let mut plan = circle_plan();
        plan.transfer.mode = mode;
        let mut mr = SequenceRunner::for_plan(&plan, Vector3::zeros(), 0.0).expect("valid");
        // Ideal vehicle: the hover clock starts at the first update at or
        // after the climb end, the transfer hover_s after that.
        let climb_s = mr.path_duration_s(0).unwrap_or(0.0);
        let i_hover = (0..).find(|i| *i as f64 * DT_S >= climb_s).expect("grid");
        let t_transfer = i_hover as f64 * DT_S + plan.takeoff.hover_s;
        let hover = FlatOutput::hold(Vector3::new(0.0, 0.0, plan.takeoff.height_m), 0.0);
        let legs = vec![Leg::Track {
            transfer: plan.transfer,
            track: plan.track,
        }];
        let mut sr = SequenceRunner::new(Sequence { legs }, hover, t_transfer).expect("valid");
        let t_track = t_transfer + mr.path_duration_s(1).unwrap_or(0.0);
        let mut obs = VehicleObs {
            pos_m: Vector3::zeros(),
            vel_mps: Vector3::zeros(),
            landed: true,
        };
        let mut compared = 0;
        for i in 0.. {
            let t = i as f64 * DT_S;
            let m = mr.update(t, &obs);
            obs = VehicleObs {
                pos_m: m.setpoint.pos_m,
                vel_mps: m.setpoint.vel_mps,
                landed: false,
            };
            if m.phase == Phase::Land {
                // The sequence has no land leg: it holds the track's end.
                let s = sr.update(t, &obs);
                let end = plan.track.trajectory.sample(plan.track.duration_s);
                assert!(s.finished && s.reached == Some(0));
                assert_eq!(s.setpoint, FlatOutput::hold(end.pos_m, end.yaw_rad));
                break;
            }
            if t < t_transfer {
                assert_eq!(m.phase, Phase::Takeoff, "t = {t}");
                continue;
            }
            let s = sr.update(t, &obs);
            assert_eq!(s.phase, m.phase, "t = {t}");
            assert_eq!(s.setpoint, m.setpoint, "t = {t}");
            if t >= t_track {
                assert_eq!(m.phase, Phase::Track);
                let want = plan.track.trajectory.sample(t - t_track);
                assert!((m.setpoint.pos_m - want.pos_m).norm() < 1e-12, "t = {t}");
            }
            compared += 1;
        }
        assert!(compared > 20_000, "{compared}");
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    /// Random waypoints, holds and update steps (including time jumps,
    /// repeats and NaN times): waypoints are reported once each in order, the
    /// leg index never goes back, everything stays finite, and the sequence
    /// finishes holding the last point.
    #[test]
    fn random_goto_sequences_report_every_leg_once(
        points in prop::collection::vec(
            ([-1.5f64..1.5, -1.5f64..1.5, 0.3f64..2.0], 0.0f64..2.0, 0.01f64..0.3),
            1..6,
        ),
        dts in prop::collection::vec(
            prop_oneof![8 => 0.001f64..0.05, 1 => 0.0f64..20.0, 1 => Just(f64::NAN), 1 => -1.0f64..0.0],
            50..400,
        ),
        lag in any::<bool>(),
    ) {
        let legs: Vec<Leg> = points
            .iter()
            .map(|(p, hold_s, acceptance_m)| Leg::Goto {
                pos_m: *p,
                yaw_rad: p[0],
                hold_s: *hold_s,
                acceptance_m: *acceptance_m,
                transfer: TransferSpec::default(),
            })
            .collect();
        let n = legs.len();
        let start = Vector3::new(0.0, 0.0, 1.0);
        let mut r = SequenceRunner::new(Sequence { legs }, FlatOutput::hold(start, 0.0), 0.0)
            .expect("valid");
        let vehicle = if lag { Vehicle::Lag { tau_s: 0.3 } } else { Vehicle::Ideal };
        let mut sim = Sim::new(vehicle, start);
        let mut t = 0.0;
        let mut reached = Vec::new();
        let mut leg = 0;
        let mut dts = dts.into_iter().cycle();
        // Enough steps to finish: then a long tail at 20 ms.
        for k in 0..20_000 {
            let dt = if k < 400 { dts.next().unwrap_or(0.01) } else { 0.02 };
            let t_in = if dt.is_nan() { f64::NAN } else { t + dt };
            if t_in.is_finite() && t_in > t {
                t = t_in;
            }
            let c = r.update(t_in, &sim.obs());
            prop_assert!(c.setpoint.is_finite());
            prop_assert!(c.leg >= leg);
            prop_assert!(c.leg <= n);
            leg = c.leg;
            if let Some(i) = c.reached {
                reached.push(i);
                prop_assert_eq!(c.leg, i + 1);
            }
            prop_assert!(c.motors_on);
            prop_assert_eq!(c.finished, c.leg == n);
            let sim_dt = if dt.is_finite() && dt > 0.0 { dt.min(0.05) } else { 0.0 };
            sim.step(&c, sim_dt);
            if c.finished {
                let last = points[n - 1].0;
                prop_assert_eq!(c.setpoint, FlatOutput::hold(last.into(), last[0]));
                break;
            }
        }
        // Several legs may complete in one update (time jumps): `reached`
        // then names the highest; every report is new and in order.
        prop_assert!(reached.windows(2).all(|w| w[0] < w[1]), "{:?}", reached);
        prop_assert_eq!(reached.last().copied(), Some(n - 1));
    }

    /// Smooth transfers between random waypoints (with a track leg in the
    /// middle) never step the set-point by more than v_max·dt at 1 kHz.
    #[test]
    fn random_smooth_sequences_are_continuous(
        points in prop::collection::vec([-1.5f64..1.5, -1.5f64..1.5, 0.3f64..2.0], 1..4),
        // Circle speed r·ω ≤ 0.42 m/s, under the transfer's 0.5 m/s limit.
        radius_m in 0.1f64..0.6,
        omega_radps in -0.7f64..0.7,
    ) {
        let mut legs = vec![takeoff(1.0)];
        legs.extend(points.iter().map(|p| goto(*p, 0.2)));
        legs.push(Leg::Track {
            transfer: TransferSpec::default(),
            track: TrackSpec {
                trajectory: TrajectorySpec::Circle(Circle {
                    center_m: [0.0, 0.0, 1.0],
                    radius_m,
                    omega_radps,
                    ..Circle::table6()
                }),
                duration_s: 3.0,
            },
        });
        legs.push(goto([0.0, 0.0, 1.0], 0.2));
        let run = fly(legs, Vector3::zeros(), Vehicle::Ideal, 300.0, 0.0);
        prop_assert!(run.steps.last().expect("ran").2.finished);
        let v_max_mps = 0.5;
        let (d, at) = largest_step(&run);
        prop_assert!(d <= v_max_mps * DT_S * 1.01 + 1e-9, "{} at {}", d, at);
    }
}
