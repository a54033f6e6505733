//! The Appendix B plan flown by [`SequenceRunner::for_plan`]: phase order and
//! durations, continuity of the set-point at every switch, the predicted
//! landing point and the stepwise descent, hover tolerance and time-outs,
//! and the plan-key names of its errors.

use super::*;
use crate::flat::FlatOutput;
use crate::legs::{
    LandSpec, Phase, TakeoffSpec, TrackSpec, TransferMode, TransferSpec, VehicleObs,
};
use crate::plan::Plan;
use crate::trajectory::{Circle, Hold, Lissajous, TrajectorySpec};
use proptest::prelude::*;

/// Where the runner is: the leg of `Sequence::from_plan` and its stage.
type State = (usize, Stage);

impl SequenceRunner {
    fn state(&self) -> State {
        (self.leg, self.stage)
    }

    fn setpoint_at(&self, state: &State, t: f64) -> FlatOutput {
        self.setpoint_in(state.0, &state.1, t)
    }

    fn climb_duration_s(&self) -> f64 {
        self.path_duration_s(0).unwrap_or(0.0)
    }

    fn transfer_duration_s(&self) -> f64 {
        self.path_duration_s(1).unwrap_or(0.0)
    }
}

/// Update period of the synthetic loop, s.
const DT_S: f64 = 0.01;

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

/// An observation that is exactly the previous set-point; touch-down when
/// the set-point is on the floor (z ≤ 1e-9 m).
fn follow(sp: &FlatOutput) -> VehicleObs {
    VehicleObs {
        pos_m: sp.pos_m,
        vel_mps: sp.vel_mps,
        landed: sp.pos_m.z <= 1e-9,
    }
}

struct Run {
    cmds: Vec<(f64, SequenceCommand)>,
    /// (time, old state, new state) for each change of phase.
    changes: Vec<(f64, State, State)>,
    runner: SequenceRunner,
}

fn run_following(plan: Plan, start: Vector3<f64>, t_end_s: f64) -> Run {
    let mut runner = SequenceRunner::for_plan(&plan, start, 0.0).expect("valid plan");
    let mut obs = VehicleObs {
        pos_m: start,
        vel_mps: Vector3::zeros(),
        landed: true,
    };
    let mut cmds = Vec::new();
    let mut changes = Vec::new();
    let n = (t_end_s / DT_S).round() as usize;
    for i in 0..=n {
        let t = i as f64 * DT_S;
        let before = runner.state();
        let cmd = runner.update(t, &obs);
        if runner.phase()
            != cmds
                .last()
                .map_or(Phase::Takeoff, |c: &(f64, SequenceCommand)| c.1.phase)
        {
            changes.push((t, before, runner.state()));
        }
        obs = follow(&cmd.setpoint);
        cmds.push((t, cmd));
        if cmd.phase == Phase::Done {
            break;
        }
    }
    Run {
        cmds,
        changes,
        runner,
    }
}

fn first_time(run: &Run, phase: Phase) -> f64 {
    run.cmds
        .iter()
        .find(|(_, c)| c.phase == phase)
        .map(|(t, _)| *t)
        .expect("phase reached")
}

#[test]
fn phases_in_order_with_expected_durations() {
    let run = run_following(circle_plan(), Vector3::zeros(), 200.0);
    let order: Vec<Phase> = run
        .changes
        .iter()
        .map(|c| c.2)
        .map(|s| match s {
            (0, _) => Phase::Takeoff,
            (1, Stage::Transfer { .. }) => Phase::Transfer,
            (1, Stage::Track { .. }) => Phase::Track,
            (2, Stage::Land { .. }) => Phase::Land,
            (3, Stage::Done { .. }) => Phase::Done,
            other => panic!("unexpected state {other:?}"),
        })
        .collect();
    assert_eq!(
        order,
        vec![Phase::Transfer, Phase::Track, Phase::Land, Phase::Done]
    );
    let r = &run.runner;
    // Climb: 1.875 · 1 m / 0.5 m/s = 3.75 s.
    assert!((r.climb_duration_s() - 3.75).abs() < 1e-12);
    // Phase changes land on the first update at or after the planned
    // instant; the hover clock itself starts on an update: ≤ 2 DT total.
    let t_transfer = first_time(&run, Phase::Transfer);
    assert!(
        (t_transfer - (3.75 + 3.0)).abs() <= 2.0 * DT_S + 1e-9,
        "{t_transfer}"
    );
    let t_track = first_time(&run, Phase::Track);
    let d_transfer = r.transfer_duration_s();
    assert!(
        (t_track - t_transfer - d_transfer).abs() <= 2.0 * DT_S + 1e-9,
        "{t_track} {d_transfer}"
    );
    let t_land = first_time(&run, Phase::Land);
    assert!((t_land - t_track - 20.0).abs() <= 2.0 * DT_S + 1e-9);
    // Descent from 0.5 m in 0.1 m steps each 1 s: at the final height 0 m
    // after 5 s, Done on the next update (the follower lags one update).
    let t_done = first_time(&run, Phase::Done);
    assert!(
        (t_done - t_land - 5.0).abs() <= 2.0 * DT_S + 1e-9,
        "{}",
        t_done - t_land
    );
    // Appendix B numbering.
    let nums: Vec<u8> = [
        Phase::Takeoff,
        Phase::Transfer,
        Phase::Track,
        Phase::Land,
        Phase::Done,
    ]
    .iter()
    .map(|p| p.appendix_b_phase())
    .collect();
    assert_eq!(nums, vec![1, 1, 2, 3, 3]);
    assert_eq!(Phase::Track.to_string(), "track");
}

#[test]
fn setpoint_continuous_across_phase_changes_in_smooth_mode() {
    for plan in [circle_plan(), lissajous_plan()] {
        let run = run_following(plan, Vector3::new(0.2, -0.1, 0.0), 200.0);
        assert_eq!(run.changes.len(), 4);
        let r = &run.runner;
        for (t, old, new) in &run.changes {
            let switch_s = match new.1 {
                Stage::Transfer { since_s } | Stage::Track { since_s } => since_s,
                _ => *t,
            };
            match new.1 {
                Stage::Transfer { .. } | Stage::Track { .. } => {
                    // Left limit (1e-10 s before; |v| ≤ 1.1 m/s moves it
                    // ≤ 1.1e-10 m) against the new segment's start.
                    let left = r.setpoint_at(old, switch_s - 1e-10);
                    let right = r.setpoint_at(new, switch_s);
                    let jump = (right.pos_m - left.pos_m).norm();
                    assert!(jump < 1e-9, "{:?} → {:?}: jump {jump:e}", old, new);
                    let dv = (right.vel_mps - left.vel_mps).norm();
                    // Velocity too is continuous (C² quintic); |a| ≤ 1 m/s².
                    assert!(dv < 1e-9, "velocity jump {dv:e}");
                    let da = (right.acc_mps2 - left.acc_mps2).norm();
                    // Acceleration: |jerk| ≤ 1 m/s³ over 1e-10 s.
                    assert!(da < 1e-9, "acceleration jump {da:e}");
                    let dyaw = (right.yaw_rad - left.yaw_rad).abs();
                    assert!(dyaw < 1e-9, "yaw jump {dyaw:e}");
                }
                Stage::Land { point_m, .. } => {
                    // The paper's scheme jumps by v_xy·T_p (0.5 s): check
                    // exactly that, against the last tracked state.
                    let (_, last_track) = run
                        .cmds
                        .iter()
                        .rev()
                        .find(|(_, c)| c.phase == Phase::Track)
                        .expect("tracked");
                    let want = last_track.setpoint.pos_m + last_track.setpoint.vel_mps * 0.5;
                    assert!((point_m.xy() - want.xy()).norm() < 1e-9);
                    assert!((point_m.z - last_track.setpoint.pos_m.z).abs() < 1e-12);
                }
                Stage::Done { setpoint, .. } => {
                    let left = r.setpoint_at(old, *t);
                    assert!((setpoint.pos_m - left.pos_m).norm() < 1e-12);
                }
                _ => unreachable!("no change back to takeoff: {new:?}"),
            }
        }
    }
}

fn lissajous_plan() -> Plan {
    Plan {
        track: TrackSpec {
            trajectory: TrajectorySpec::Lissajous(Lissajous {
                yaw_rate_radps: -0.2,
                ..Lissajous::default()
            }),
            duration_s: 21.0,
        },
        ..circle_plan()
    }
}

#[test]
fn public_setpoint_has_no_large_steps_in_smooth_mode() {
    // Between consecutive updates the set-point moves ≤ v_max·DT; v_max is
    // 1 m/s (Table 6 circle) and the transfer is limited to 0.5 m/s, so
    // 1.1·DT bounds every step except the Track → Land prediction jump.
    let run = run_following(circle_plan(), Vector3::zeros(), 200.0);
    for w in run.cmds.windows(2) {
        let (a, b) = (&w[0].1, &w[1].1);
        if a.phase == Phase::Track && b.phase == Phase::Land {
            continue;
        }
        let d = (b.setpoint.pos_m - a.setpoint.pos_m).norm();
        let step = if b.phase == Phase::Land {
            0.1 + 1e-12
        } else {
            1.1 * DT_S
        };
        assert!(d <= step, "{:?} → {:?}: {d}", a.phase, b.phase);
    }
}

/// Drive `runner` with follow obs until it reaches `phase`; returns the time.
fn drive_until(
    runner: &mut SequenceRunner,
    phase: Phase,
    start: Vector3<f64>,
) -> (f64, FlatOutput) {
    let mut obs = VehicleObs {
        pos_m: start,
        vel_mps: Vector3::zeros(),
        landed: true,
    };
    let mut last = FlatOutput::hold(start, 0.0);
    for i in 0..100_000 {
        let t = i as f64 * DT_S;
        if runner.phase() == phase {
            return (t, last);
        }
        let c = runner.update(t, &obs);
        last = c.setpoint;
        obs = follow(&c.setpoint);
        obs.landed = false;
    }
    panic!("phase {phase} not reached");
}

#[test]
fn landing_point_is_predicted_and_height_steps_down() {
    let mut r = SequenceRunner::for_plan(&circle_plan(), Vector3::zeros(), 0.0).expect("valid");
    let (t0, _) = drive_until(&mut r, Phase::Track, Vector3::zeros());
    // Skip to the end of tracking with a hand-made observation.
    let obs = VehicleObs {
        pos_m: Vector3::new(0.3, -0.2, 0.93),
        vel_mps: Vector3::new(0.4, 0.1, -0.05),
        landed: false,
    };
    let t_land = t0 + 20.0 + 0.005;
    let c = r.update(t_land, &obs);
    assert_eq!(c.phase, Phase::Land);
    // (0.3 + 0.4·0.5, −0.2 + 0.1·0.5, 0.93): only rounding of two products.
    let want = Vector3::new(0.5, -0.15, 0.93);
    let lp = c.landing_point_m.expect("fixed");
    assert!((lp - want).norm() < 1e-12, "{lp:?}");
    assert!((c.setpoint.pos_m - want).norm() < 1e-12);
    // Hold at 0.93 − k·0.1 for k = 0..9, then 0 (final); later obs must not
    // move the landing point.
    let hovering = VehicleObs {
        pos_m: Vector3::new(1.0, 1.0, 0.5),
        vel_mps: Vector3::new(1.0, 1.0, 0.0),
        landed: false,
    };
    for k in 0..12 {
        let t = t_land + k as f64 * 1.0 + 0.5;
        let c = r.update(t, &hovering);
        assert_eq!(c.phase, Phase::Land, "k = {k}");
        assert!(c.motors_on);
        let z_want = (0.93 - k as f64 * 0.1).max(0.0);
        assert!(
            (c.setpoint.pos_m.z - z_want).abs() < 1e-12,
            "k={k}: {}",
            c.setpoint.pos_m.z
        );
        assert!((c.setpoint.pos_m.xy() - want.xy()).norm() < 1e-12);
        assert_eq!(r.landing_point_m(), Some(lp));
        // Set-point is a pure hold: no feed-forward while landing.
        assert_eq!(c.setpoint.vel_mps.norm(), 0.0);
    }
    // Steps occur at multiples of the interval: just before 1 s, still z₀.
    let mut r2 = r.clone();
    r2.stage = Stage::Land {
        since_s: 100.0,
        point_m: want,
        yaw_rad: 0.0,
    };
    r2.last_t_s = 100.0;
    assert!((r2.update(100.999, &hovering).setpoint.pos_m.z - 0.93).abs() < 1e-12);
    assert!((r2.update(101.0, &hovering).setpoint.pos_m.z - 0.83).abs() < 1e-12);
}

#[test]
fn motors_off_only_after_landed_or_low_at_final_height() {
    let mut r = SequenceRunner::for_plan(&circle_plan(), Vector3::zeros(), 0.0).expect("valid");
    // On the floor and `landed` during takeoff: motors stay on.
    let floor = VehicleObs {
        pos_m: Vector3::zeros(),
        vel_mps: Vector3::zeros(),
        landed: true,
    };
    for i in 0..100 {
        let c = r.update(i as f64 * 0.1, &floor);
        assert!(c.motors_on);
        assert_eq!(c.phase, Phase::Takeoff);
    }
    let mut r = SequenceRunner::for_plan(&circle_plan(), Vector3::zeros(), 0.0).expect("valid");
    let (t0, _) = drive_until(&mut r, Phase::Track, Vector3::zeros());
    let high = VehicleObs {
        pos_m: Vector3::new(0.0, 0.0, 0.5),
        vel_mps: Vector3::zeros(),
        landed: false,
    };
    let t_land = t0 + 20.0;
    assert_eq!(r.update(t_land, &high).phase, Phase::Land);
    // Below motors_off_height (4 mm) but the set-point is not yet final: on.
    let low = VehicleObs {
        pos_m: Vector3::new(0.0, 0.0, 0.002),
        ..high
    };
    let c = r.update(t_land + 2.5, &low);
    assert!(c.motors_on && c.phase == Phase::Land);
    // Set-point final (after 5 steps) but vehicle still at 0.5 m: on.
    let c = r.update(t_land + 10.0, &high);
    assert!(c.motors_on && c.phase == Phase::Land);
    assert_eq!(c.setpoint.pos_m.z, 0.0);
    // Touch-down reported: off, Done, set-point held.
    let c = r.update(
        t_land + 10.1,
        &VehicleObs {
            landed: true,
            ..high
        },
    );
    assert!(!c.motors_on);
    assert_eq!(c.phase, Phase::Done);
    let c2 = r.update(t_land + 50.0, &high);
    assert!(!c2.motors_on);
    assert_eq!(c2.setpoint, c.setpoint);

    // Alternative: low at final height without the flag.
    let mut r = SequenceRunner::for_plan(&circle_plan(), Vector3::zeros(), 0.0).expect("valid");
    let (t0, _) = drive_until(&mut r, Phase::Track, Vector3::zeros());
    r.update(t0 + 20.0, &high);
    let c = r.update(t0 + 30.0, &low);
    assert!(!c.motors_on && c.phase == Phase::Done);
}

#[test]
fn step_mode_jumps_then_holds_start_for_settle() {
    let mut plan = circle_plan();
    plan.transfer.mode = TransferMode::Step;
    plan.transfer.settle_s = 2.0;
    let run = run_following(plan, Vector3::zeros(), 200.0);
    let t_tr = first_time(&run, Phase::Transfer);
    let t_track = first_time(&run, Phase::Track);
    // Transfer lasts settle_s, to the update grid.
    assert!((t_track - t_tr - 2.0).abs() <= 2.0 * DT_S + 1e-9);
    for (_, c) in run.cmds.iter().filter(|(_, c)| c.phase == Phase::Transfer) {
        // Table 6 start (1.4, 0, 0.5), held with zero derivatives.
        assert!((c.setpoint.pos_m - Vector3::new(1.4, 0.0, 0.5)).norm() < 1e-12);
        assert_eq!(c.setpoint.vel_mps.norm(), 0.0);
    }
    assert_eq!(run.changes.len(), 4);
}

#[test]
fn hover_times_out_when_the_vehicle_never_settles() {
    let plan = circle_plan();
    let mut r = SequenceRunner::for_plan(&plan, Vector3::zeros(), 0.0).expect("valid");
    let stuck = VehicleObs {
        pos_m: Vector3::new(0.0, 0.0, 0.8),
        vel_mps: Vector3::zeros(),
        landed: false,
    };
    let hover_from = r.climb_duration_s() + plan.takeoff.settle_timeout_s;
    let mut t = 0.0;
    while t < hover_from + plan.takeoff.hover_s - 0.05 {
        assert_eq!(r.update(t, &stuck).phase, Phase::Takeoff, "t = {t}");
        t += 0.01;
    }
    assert_eq!(
        r.update(hover_from + plan.takeoff.hover_s + 0.01, &stuck)
            .phase,
        Phase::Transfer
    );
}

#[test]
fn hover_waits_for_tolerance() {
    let mut plan = circle_plan();
    plan.takeoff.settle_timeout_s = 1e6;
    let mut r = SequenceRunner::for_plan(&plan, Vector3::zeros(), 0.0).expect("valid");
    // Vehicle stuck 0.1 m below the hover point (> 0.05 m tolerance).
    let stuck = VehicleObs {
        pos_m: Vector3::new(0.0, 0.0, 0.9),
        vel_mps: Vector3::zeros(),
        landed: false,
    };
    for i in 0..600 {
        assert_eq!(r.update(i as f64 * 0.1, &stuck).phase, Phase::Takeoff);
    }
    // Gets there at t = 60 s: transfer starts hover_s = 3 s later exactly.
    let ok = VehicleObs {
        pos_m: Vector3::new(0.0, 0.0, 0.97),
        ..stuck
    };
    assert_eq!(r.update(60.0, &ok).phase, Phase::Takeoff);
    assert_eq!(r.update(62.99, &ok).phase, Phase::Takeoff);
    assert_eq!(r.update(63.0, &ok).phase, Phase::Transfer);
    assert!(matches!(r.stage, Stage::Transfer { since_s } if (since_s - 63.0).abs() < 1e-12));
}

#[test]
fn hold_trajectory_plan_runs() {
    let plan = Plan {
        takeoff: TakeoffSpec {
            height_m: 0.5,
            ..TakeoffSpec::default()
        },
        track: TrackSpec {
            trajectory: TrajectorySpec::Hold(Hold {
                pos_m: [0.4, 0.0, 0.5],
                yaw_rad: 0.0,
            }),
            duration_s: 20.0,
        },
        ..circle_plan()
    };
    let run = run_following(plan, Vector3::zeros(), 200.0);
    let track: Vec<_> = run
        .cmds
        .iter()
        .filter(|(_, c)| c.phase == Phase::Track)
        .collect();
    // 20 s at 0.01 s: 2000 updates ± 1.
    assert!((track.len() as i64 - 2000).abs() <= 1);
    for (_, c) in track {
        assert!((c.setpoint.pos_m - Vector3::new(0.4, 0.0, 0.5)).norm() < 1e-12);
    }
    // Transfer of 0.4 m: T = max(2 s, 1.875·0.4/0.5 = 1.5, √(5.77·0.4/0.5) = 2.15) = 2.15 s.
    let want = (5.773_502_691_896_258f64 * 0.4 / 0.5).sqrt();
    assert!((run.runner.transfer_duration_s() - want).abs() < 1e-12);
}

#[test]
fn bad_plans_name_the_key() {
    let mut p = circle_plan();
    p.track.duration_s = -1.0;
    let e = SequenceRunner::for_plan(&p, Vector3::zeros(), 0.0).expect_err("invalid");
    assert_eq!(e.key, "plan.track.duration_s");
    assert_eq!(
        e.to_string(),
        "plan.track.duration_s: must be > 0 and finite (got -1)"
    );

    let e = SequenceRunner::for_plan(&circle_plan(), Vector3::new(0.0, 0.0, 1.2), 0.0)
        .expect_err("invalid");
    assert_eq!(e.key, "plan.takeoff.height_m");

    let mut p = circle_plan();
    p.land.motors_off_height_m = 0.0;
    let e = SequenceRunner::for_plan(&p, Vector3::zeros(), 0.0).expect_err("invalid");
    assert_eq!(e.key, "plan.land.motors_off_height_m");

    let mut p = circle_plan();
    p.transfer.duration_s = Some(f64::NAN);
    let e = SequenceRunner::for_plan(&p, Vector3::zeros(), 0.0).expect_err("invalid");
    assert_eq!(e.key, "plan.transfer.duration_s");

    let mut p = circle_plan();
    if let TrajectorySpec::Circle(c) = &mut p.track.trajectory {
        c.radius_m = -0.5;
    }
    let e = SequenceRunner::for_plan(&p, Vector3::zeros(), 0.0).expect_err("invalid");
    assert_eq!(e.key, "plan.track.trajectory.radius_m");

    let e = SequenceRunner::for_plan(&circle_plan(), Vector3::zeros(), f64::INFINITY)
        .expect_err("invalid");
    assert_eq!(e.key, "start_yaw_rad");
}

fn any_f64() -> impl Strategy<Value = f64> {
    prop_oneof![
        4 => -5.0f64..5.0,
        1 => prop::num::f64::ANY,
    ]
}

fn any_obs() -> impl Strategy<Value = VehicleObs> {
    (
        [any_f64(), any_f64(), any_f64()],
        [any_f64(), any_f64(), any_f64()],
        prop::bool::weighted(0.05),
    )
        .prop_map(|(p, v, landed)| VehicleObs {
            pos_m: p.into(),
            vel_mps: v.into(),
            landed,
        })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]
    /// Whatever the vehicle reports (NaN, ±inf, huge, or nonsense) and
    /// however time advances (jumps, backwards, NaN), every command is
    /// finite and the phases only move forward.
    #[test]
    fn never_nan_and_phases_monotone(
        steps in prop::collection::vec((any_obs(), prop_oneof![8 => 0.0f64..3.0, 1 => -1.0f64..0.0, 1 => Just(f64::NAN)]), 1..300),
        smooth in any::<bool>(),
    ) {
        let mut plan = circle_plan();
        if !smooth {
            plan.transfer.mode = TransferMode::Step;
        }
        let mut r = SequenceRunner::for_plan(&plan, Vector3::zeros(), 0.3).expect("valid");
        let mut t = 0.0;
        let mut last_phase = 0u8;
        for (obs, dt) in steps {
            t += dt;
            let c = r.update(t, &obs);
            prop_assert!(c.setpoint.is_finite(), "{:?}", c);
            if let Some(lp) = c.landing_point_m {
                prop_assert!(lp.iter().all(|x| x.is_finite()));
            }
            let rank = c.phase as u8;
            prop_assert!(rank >= last_phase);
            last_phase = rank;
            prop_assert_eq!(c.motors_on, c.phase != Phase::Done);
        }
    }
}
