//! Property tests of the control path (docs/fuzzing.md): for any finite state
//! inside the attitude chart and any finite, bounded set-point, LARS and RGTC
//! return either a finite wrench with the thrust inside its limits or a
//! [`ControlError`], never NaN or infinity, also over sequences of updates
//! (integrator states, anti-windup from the allocator's feedback); and the
//! allocator returns rotor forces in [0, f_max] for any wrench at all.

use autopilot::control::{
    ControlError, Controller, Lars, LarsConfig, ReferenceMode, Rgtc, RgtcConfig, VehicleState,
};
use mission::FlatOutput;
use proptest::prelude::*;
use qball::{so3, Airframe, Mat3, Mixer, Vec3, Wrench};

fn vec3(scale: f64) -> impl Strategy<Value = Vec3> {
    (-scale..=scale, -scale..=scale, -scale..=scale).prop_map(|(x, y, z)| Vec3::new(x, y, z))
}

/// The chart's tilt limit (`ChartLimits::default`: r33 ≥ cos 80°).
const CHART_TILT_DEG: f64 = 80.0;

/// An attitude with tilt below `max_tilt_deg`: a heading, then a tilt about a
/// horizontal axis.
fn attitude(max_tilt_deg: f64) -> impl Strategy<Value = Mat3> {
    (
        -std::f64::consts::PI..std::f64::consts::PI,
        0.0..max_tilt_deg.to_radians(),
        -std::f64::consts::PI..std::f64::consts::PI,
    )
        .prop_map(|(yaw, tilt, axis)| {
            let tilt_axis = Vec3::new(axis.cos(), axis.sin(), 0.0) * tilt;
            so3::exp(&Vec3::new(0.0, 0.0, yaw)) * so3::exp(&tilt_axis)
        })
}

/// Position ±10 m, velocity ±5 m/s, tilt below the chart limit, rates ±5 rad/s.
fn state() -> impl Strategy<Value = VehicleState> {
    (vec3(10.0), vec3(5.0), attitude(CHART_TILT_DEG), vec3(5.0)).prop_map(|(p, v, rot, w)| {
        VehicleState {
            pos_m: p,
            vel_mps: v,
            rot,
            rate_radps: w,
        }
    })
}

/// Finite set-points with bounded derivatives (well beyond what a mission or
/// an off-board stream produces: 10 m/s², 100 m/s³, 1000 m/s⁴).
fn setpoint() -> impl Strategy<Value = FlatOutput> {
    (
        (vec3(10.0), vec3(5.0), vec3(10.0), vec3(100.0), vec3(1000.0)),
        (-100.0..100.0f64, -5.0..5.0f64, -50.0..50.0f64),
    )
        .prop_map(|((p, v, a, j, s), (yaw, yaw_rate, yaw_acc))| FlatOutput {
            pos_m: p,
            vel_mps: v,
            acc_mps2: a,
            jerk_mps3: j,
            snap_mps4: s,
            yaw_rad: yaw,
            yaw_rate_radps: yaw_rate,
            yaw_acc_radps2: yaw_acc,
        })
}

fn reference() -> impl Strategy<Value = ReferenceMode> {
    prop_oneof![Just(ReferenceMode::Full), Just(ReferenceMode::Position)]
}

/// One update's result is Ok with a finite wrench inside the thrust limits,
/// or an error; either way no NaN reaches the mixer.
fn check(
    r: &Result<autopilot::control::ControlOutput, ControlError>,
    thrust_max_n: f64,
) -> Result<(), TestCaseError> {
    match r {
        Ok(out) => {
            let w = out.wrench;
            prop_assert!(w.thrust_n.is_finite(), "thrust {}", w.thrust_n);
            prop_assert!(
                w.torque_nm.iter().all(|t| t.is_finite()),
                "torque {}",
                w.torque_nm
            );
            prop_assert!(
                (0.0..=thrust_max_n * (1.0 + 1e-12)).contains(&w.thrust_n),
                "thrust {} outside [0, {thrust_max_n}]",
                w.thrust_n
            );
            prop_assert!(out.xi_desired.iter().all(|x| x.is_finite()));
        }
        Err(ControlError::Chart(_) | ControlError::Singular | ControlError::NotFinite) => {}
        Err(e @ ControlError::BadPeriod(_)) => {
            prop_assert!(false, "a valid period was refused: {e}");
        }
    }
    Ok(())
}

/// Runs `steps` updates on `c`, feeding each output through the allocator
/// back into the controller (its anti-windup input), as the flight loop does.
fn fly(
    c: &mut dyn Controller,
    steps: &[(VehicleState, FlatOutput)],
    dt_s: f64,
    thrust_max_n: f64,
) -> Result<(), TestCaseError> {
    let af = Airframe::default();
    let mixer = Mixer::new(af.arm_m, af.yaw_coeff_m);
    for (s, sp) in steps {
        let r = c.update(s, sp, dt_s);
        check(&r, thrust_max_n)?;
        if let Ok(out) = r {
            let alloc = mixer.allocate(&out.wrench, af.rotor_max_n);
            c.on_allocation(&alloc);
        }
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(512))]

    #[test]
    fn lars_is_finite_and_bounded(
        steps in proptest::collection::vec((state(), setpoint()), 1..24),
        dt_s in 0.0005..0.02f64,
        mode in reference(),
        tilt_max_deg in 5.0..79.0f64,
        thrust_max_frac in 0.3..=1.0f64,
        floor in 0.0..=1.0f64,
    ) {
        let af = Airframe::default();
        // The thrust floor (accel_min_frac) must fit under the ceiling at
        // every tilt of the chart; beyond that the floor wins (see
        // `finding_lars_thrust_floor_beats_the_ceiling`).
        let accel_min_frac = floor * consistent_floor_max(thrust_max_frac);
        let cfg = LarsConfig { reference: mode, tilt_max_deg, thrust_max_frac, accel_min_frac, ..Default::default() };
        prop_assert!(cfg.validate().is_ok());
        let mut c = Lars::new(cfg, af);
        fly(&mut c, &steps, dt_s, 4.0 * af.rotor_max_n * thrust_max_frac)?;
    }

    #[test]
    fn rgtc_is_finite_and_bounded(
        steps in proptest::collection::vec((state(), setpoint()), 1..24),
        dt_s in 0.0005..0.02f64,
        mode in reference(),
        tilt_max_deg in 5.0..79.0f64,
        thrust_max_frac in 0.3..=1.0f64,
    ) {
        let af = Airframe::default();
        let cfg = RgtcConfig { reference: mode, tilt_max_deg, thrust_max_frac, ..Default::default() };
        prop_assert!(cfg.validate().is_ok());
        let mut c = Rgtc::new(cfg, af);
        fly(&mut c, &steps, dt_s, 4.0 * af.rotor_max_n * thrust_max_frac)?;
    }

    /// Held at one state for many ticks with a far set-point, the integrators
    /// saturate against the limits but the output stays finite and bounded.
    #[test]
    fn lars_integrators_stay_finite_against_a_held_error(
        s in state(),
        sp in setpoint(),
        mode in reference(),
    ) {
        let af = Airframe::default();
        let cfg = LarsConfig { reference: mode, ..Default::default() };
        let mut c = Lars::new(cfg, af);
        let steps = vec![(s, sp); 2000];
        fly(&mut c, &steps, 0.002, 4.0 * af.rotor_max_n * cfg.thrust_max_frac)?;
    }

    /// Outside the chart (tilt beyond 80°) LARS refuses instead of dividing
    /// by a vanishing r33; RGTC, which needs no chart, still gives a finite,
    /// bounded wrench.
    #[test]
    fn beyond_the_chart_is_an_error_not_a_nan(
        yaw in -3.0..3.0f64,
        tilt_deg in 80.5..180.0f64,
        axis in -3.0..3.0f64,
        w in vec3(5.0),
        sp in setpoint(),
    ) {
        let tilt_axis = Vec3::new(axis.cos(), axis.sin(), 0.0) * tilt_deg.to_radians();
        let rot = so3::exp(&Vec3::new(0.0, 0.0, yaw)) * so3::exp(&tilt_axis);
        let s = VehicleState { pos_m: Vec3::zeros(), vel_mps: Vec3::zeros(), rot, rate_radps: w };
        let af = Airframe::default();
        let mut lars = Lars::new(LarsConfig::default(), af);
        let r = lars.update(&s, &sp, 0.002);
        prop_assert!(matches!(r, Err(ControlError::Chart(_))), "{r:?}");
        let mut rgtc = Rgtc::new(RgtcConfig::default(), af);
        check(&rgtc.update(&s, &sp, 0.002), 4.0 * af.rotor_max_n * 0.9)?;
    }

    /// A non-finite component anywhere in the state or set-point is refused.
    #[test]
    fn non_finite_inputs_are_refused(
        s in state(),
        sp in setpoint(),
        which in 0usize..6,
        bad in prop_oneof![Just(f64::NAN), Just(f64::INFINITY), Just(f64::NEG_INFINITY)],
    ) {
        let (mut s, mut sp) = (s, sp);
        match which {
            0 => s.pos_m.y = bad,
            1 => s.vel_mps.z = bad,
            2 => s.rot[(1, 2)] = bad,
            3 => s.rate_radps.x = bad,
            4 => sp.snap_mps4.x = bad,
            _ => sp.yaw_rad = bad,
        }
        let af = Airframe::default();
        let r = Lars::new(LarsConfig::default(), af).update(&s, &sp, 0.002);
        prop_assert!(r.is_err(), "LARS accepted {s:?} {sp:?}");
        let r = Rgtc::new(RgtcConfig::default(), af).update(&s, &sp, 0.002);
        prop_assert!(r.is_err(), "RGTC accepted {s:?} {sp:?}");
    }
}

/// The largest `accel_min_frac` whose thrust floor m·g·frac/r33 stays under
/// the ceiling `thrust_max_frac`·4·f_max at the chart's largest tilt.
fn consistent_floor_max(thrust_max_frac: f64) -> f64 {
    let af = Airframe::default();
    let r33_min = CHART_TILT_DEG.to_radians().cos();
    (thrust_max_frac * 4.0 * af.rotor_max_n * r33_min / (af.mass_kg * qball::GRAVITY_MPS2)).min(0.9)
}

/// Any f64 up to ±1e300 and the non-finite values, the extremes over-weighted.
/// (Values up to f64::MAX: `allocator_overflow_gives_no_nan_forces`.)
fn any_value() -> impl Strategy<Value = f64> {
    prop_oneof![
        4 => -100.0..100.0f64,
        2 => proptest::num::f64::ANY.prop_filter("|x| <= 1e300", |x| !x.is_finite() || x.abs() <= 1e300),
        1 => prop_oneof![
            Just(f64::NAN),
            Just(f64::INFINITY),
            Just(f64::NEG_INFINITY),
            Just(f64::MIN_POSITIVE),
            Just(-0.0),
            Just(1e300),
            Just(-1e300),
        ],
    ]
}

fn check_allocation(w: &Wrench, rotor_max_n: f64) -> Result<(), TestCaseError> {
    let af = Airframe::default();
    let mixer = Mixer::new(af.arm_m, af.yaw_coeff_m);
    let a = mixer.allocate(w, rotor_max_n);
    for f in a.forces_n {
        prop_assert!(
            (0.0..=rotor_max_n).contains(&f),
            "force {f} outside [0, {rotor_max_n}] for {w:?}: {a:?}"
        );
    }
    prop_assert!((0.0..=1.0).contains(&a.roll_pitch_scale), "{a:?}");
    prop_assert!((0.0..=1.0).contains(&a.yaw_scale), "{a:?}");
    prop_assert!(a.achieved.thrust_n.is_finite(), "{a:?}");
    prop_assert!(a.achieved.torque_nm.iter().all(|t| t.is_finite()), "{a:?}");
    prop_assert!(a.thrust_shift_n.is_finite(), "{a:?}");
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2048))]

    /// Wrenches a controller can produce: finite, up to well beyond the
    /// rotors' reach (thrust ±1e3 N, torques ±1e3 N·m).
    #[test]
    fn allocation_stays_in_the_rotor_range_for_large_wrenches(
        thrust in -1e3..1e3f64,
        torque in vec3(1e3),
        rotor_max_n in 0.1..20.0f64,
    ) {
        check_allocation(&Wrench { thrust_n: thrust, torque_nm: torque }, rotor_max_n)?;
    }

    /// Any wrench: non-finite components, and finite ones up to ±1e300 (the
    /// allocator must not turn ∞·0 into a NaN force).
    #[test]
    fn allocation_stays_in_the_rotor_range_for_any_wrench(
        thrust in any_value(),
        tx in any_value(),
        ty in any_value(),
        tz in any_value(),
    ) {
        let w = Wrench { thrust_n: thrust, torque_nm: Vec3::new(tx, ty, tz) };
        check_allocation(&w, Airframe::default().rotor_max_n)?;
    }
}

// ------------------------------------------------------------------ findings
//
// Regression tests of the fuzzing findings (docs/fuzzing.md, "Findings").

/// F3 (fixed): a torque beyond ~7e307 N·m overflowed to ∞ in
/// `Mixer::roll_pitch_part` (τ·0.5/L) or in the yaw split (τz/(4 K_τ)); the
/// scale that shed it was 0 and ∞·0 = NaN reached the rotor forces. The
/// allocator now bounds each component at `qball::mixer::WRENCH_BOUND`.
#[test]
fn allocator_overflow_gives_no_nan_forces() {
    let af = Airframe::default();
    let mixer = Mixer::new(af.arm_m, af.yaw_coeff_m);
    for torque in [
        Vec3::new(0.0, f64::MAX, 0.0),
        Vec3::new(-f64::MAX, 0.0, 0.0),
        Vec3::new(0.0, 0.0, 1e308),
        Vec3::new(f64::MAX, -f64::MAX, f64::MAX),
    ] {
        let a = mixer.allocate(
            &Wrench {
                thrust_n: 10.0,
                torque_nm: torque,
            },
            af.rotor_max_n,
        );
        assert!(
            a.forces_n
                .iter()
                .all(|f| (0.0..=af.rotor_max_n).contains(f)),
            "{torque}: {a:?}"
        );
    }
}

/// F4 (fixed): when the thrust floor m·accel_min_frac·g was above the
/// ceiling thrust_max_frac·4·f_max·r33, LARS clamped h to the floor and
/// commanded more than its thrust limit; and LARS_THR_MAX = 0.3 was accepted,
/// a ceiling (7.2 N) below the weight (13.7 N). Now a ceiling not above the
/// weight is refused (naming the key), and the ceiling wins over the floor.
#[test]
fn lars_thrust_ceiling_beats_the_floor() {
    let af = Airframe::default();
    let low = autopilot::config::AutopilotConfig {
        lars: LarsConfig {
            thrust_max_frac: 0.3,
            ..Default::default()
        },
        ..Default::default()
    };
    let err = low.validate().expect_err("a ceiling below the weight");
    assert!(err.contains("autopilot.lars.thrust_max_frac"), "{err}");
    let mut rgtc_low = autopilot::config::AutopilotConfig::default();
    rgtc_low.rgtc.thrust_max_frac = 0.5; // 12 N < 13.7 N
    let err = rgtc_low.validate().expect_err("RGTC too");
    assert!(err.contains("autopilot.rgtc.thrust_max_frac"), "{err}");

    // The highest floor with the lowest accepted ceiling, tilted: the
    // ceiling (scaled by r33) is then below the floor and must win.
    let cfg = LarsConfig {
        accel_min_frac: 0.9,
        thrust_max_frac: 0.6,
        ..Default::default()
    };
    let whole = autopilot::config::AutopilotConfig {
        lars: cfg,
        ..Default::default()
    };
    assert!(whole.validate().is_ok(), "the configuration is accepted");
    let mut s = VehicleState::at_rest(Vec3::new(0.0, 0.0, 1.0));
    let tilt = 0.6f64; // rad: r33 = 0.83, ceiling 14.3·0.83 = 11.8 N < floor 12.4 N
    s.rot = nalgebra::Rotation3::from_axis_angle(&Vec3::x_axis(), tilt).into_inner();
    let out = Lars::new(cfg, af)
        .update(&s, &FlatOutput::hold(Vec3::new(0.0, 0.0, 3.0), 0.0), 0.002)
        .unwrap();
    let ceiling = 4.0 * af.rotor_max_n * cfg.thrust_max_frac;
    assert!(
        out.wrench.thrust_n <= ceiling + 1e-9,
        "thrust {:.2} N above the ceiling {ceiling:.2} N",
        out.wrench.thrust_n
    );
}
