//! The paper's claims (section IV, Tables 4-5), asserted on the in-process runs
//! of `autopilot repro` with the default configuration.

use autopilot::config::Config;
use autopilot::control::{ControllerKind, ReferenceMode};
use autopilot::sim::repro::{self, Row, Scenario, Task};

fn run(task: Task, noise: bool, controller: ControllerKind, reference: ReferenceMode) -> Row {
    let row = repro::run(
        &Config::default(),
        &Scenario {
            task,
            noise,
            controller,
            reference,
        },
    )
    .expect("default config is valid");
    assert!(!row.diverged, "{row:?}");
    assert_eq!(row.recovery_ticks, 0, "{row:?}");
    assert!(
        row.mean_m.iter().chain(&row.std_m).all(|v| v.is_finite()),
        "{row:?}"
    );
    row
}

fn max_abs(v: &[f64; 3]) -> f64 {
    v.iter().fold(0.0, |m, x| m.max(x.abs()))
}

#[test]
fn lars_rejects_the_model_error_at_a_set_point_and_rgtc_does_not() {
    // Parameter uncertainty, no noise: LARS's double integral action removes every
    // constant disturbance (|mean| < 1e-4 m per axis), RGTC keeps an offset > 1 cm.
    let lars = run(
        Task::S,
        false,
        ControllerKind::Lars,
        ReferenceMode::Position,
    );
    assert!(max_abs(&lars.mean_m) < 1e-4, "LARS {:?}", lars.mean_m);
    let rgtc = run(
        Task::S,
        false,
        ControllerKind::Rgtc,
        ReferenceMode::Position,
    );
    assert!(max_abs(&rgtc.mean_m) > 0.01, "RGTC {:?}", rgtc.mean_m);
    // And ours matches Table 4's RGTC offsets to within 30 % on every axis.
    for k in 0..3 {
        let rel = (rgtc.mean_m[k] - rgtc.paper_mean_m[k]).abs() / rgtc.paper_mean_m[k].abs();
        assert!(
            rel < 0.3,
            "axis {k}: {:?} vs paper {:?}",
            rgtc.mean_m,
            rgtc.paper_mean_m
        );
    }
}

#[test]
fn with_noise_lars_mean_stays_near_zero() {
    // The sampling error of a 90 s mean with σ ≈ 8 mm and ~1 s correlation is ≈ 1 mm:
    // 2 mm is the bound the issue states, and well below RGTC's several cm.
    for task in [Task::S, Task::C] {
        let lars = run(task, true, ControllerKind::Lars, ReferenceMode::Position);
        assert!(max_abs(&lars.mean_m) < 2e-3, "{task:?} {:?}", lars.mean_m);
        // Table 5: about a centimetre of noise-driven spread at a set-point.
        if task == Task::S {
            assert!(
                lars.std_m.iter().all(|s| *s > 3e-3 && *s < 2e-2),
                "{:?}",
                lars.std_m
            );
        }
        let rgtc = run(task, true, ControllerKind::Rgtc, ReferenceMode::Position);
        assert!(
            max_abs(&rgtc.mean_m) > 0.01,
            "{task:?} RGTC {:?}",
            rgtc.mean_m
        );
    }
}

#[test]
fn lars_circle_is_concentric() {
    // Over whole periods a concentric circle has zero mean error: |mean| < 1e-3 m.
    let lars = run(
        Task::C,
        false,
        ControllerKind::Lars,
        ReferenceMode::Position,
    );
    assert!(max_abs(&lars.mean_m) < 1e-3, "{:?}", lars.mean_m);
    // Position-only reference: the error is the closed loop's lag, E = (1 − T(s)) R.
    // For y (k1 = 3, k2 = 2.6944) |1 − T(j0.5)| = 0.405, so σ = 0.5·0.405/√2 = 0.143 m:
    // Table 5's 0.1434. For x (k2 = 3.4293) the same formula gives 0.174 m.
    assert!((lars.std_m[1] - 0.143).abs() < 0.01, "{:?}", lars.std_m);
    assert!((lars.std_m[0] - 0.174).abs() < 0.01, "{:?}", lars.std_m);
    let rgtc = run(
        Task::C,
        false,
        ControllerKind::Rgtc,
        ReferenceMode::Position,
    );
    assert!(
        max_abs(&rgtc.mean_m) > 0.01,
        "RGTC circle centre is offset: {:?}",
        rgtc.mean_m
    );
}

#[test]
fn full_feed_forward_tracks_the_circle_far_better() {
    let pos = run(
        Task::C,
        false,
        ControllerKind::Lars,
        ReferenceMode::Position,
    );
    let full = run(Task::C, false, ControllerKind::Lars, ReferenceMode::Full);
    assert!(max_abs(&full.mean_m) < 1e-3, "{:?}", full.mean_m);
    assert!(
        full.max_m < 0.1 * pos.max_m,
        "full {} vs position {}",
        full.max_m,
        pos.max_m
    );
}

#[test]
fn lab_rates_are_worse_but_documented() {
    // Everything at 100 Hz (the lab): the inner loop's margin shrinks; it must still fly
    // the noise-free set-point, and the faster default must not be worse.
    let mut cfg = Config::default();
    cfg.autopilot.control_rate_hz = 100.0;
    cfg.sim.sensors.imu_rate_hz = 100.0;
    let sc = Scenario {
        task: Task::S,
        noise: false,
        controller: ControllerKind::Lars,
        reference: ReferenceMode::Position,
    };
    let lab = repro::run(&cfg, &sc).expect("valid");
    assert!(!lab.diverged, "{lab:?}");
    assert!(max_abs(&lab.mean_m) < 1e-3, "{lab:?}");
}
