//! `[sim.faults]` through the `Stepper` and the `Plant`: each fault does what
//! docs/model.md ("Fault injection") says, and nothing when off.

use qball::{Vec3, GRAVITY_MPS2};
use sitl::{FaultConfig, MocapSample, Plant, RigidBodyState, SimConfig, StepOutput, Stepper};

/// An open-loop command sequence: 50 ms on the floor, then a wobbling climb.
fn command(k: u64) -> [f64; 4] {
    let t = k as f64 * 2e-3;
    let base = if k < 25 {
        0.0
    } else {
        3.75 + 0.4 * (3.0 * t).sin()
    };
    [
        base,
        base * 1.01 + 0.05 * (7.0 * t).cos(),
        base * 0.995,
        base * 0.99,
    ]
}

/// The t = 0 output and `steps` steps of [`command`].
fn run(cfg: &SimConfig, seed: u64, steps: u64) -> Vec<StepOutput> {
    let mut s = Stepper::new(cfg, seed).unwrap();
    s.place(Vec3::new(0.3, -0.2, 0.0), 0.4);
    let mut out = vec![s.start()];
    out.extend((1..=steps).map(|k| s.advance(&command(k))));
    out
}

fn fnv(h: &mut u64, x: u64) {
    for b in x.to_le_bytes() {
        *h ^= u64::from(b);
        *h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
}

/// FNV-1a over the bits of every field a StepOutput had before fault injection.
fn digest(outs: &[StepOutput]) -> u64 {
    let mut h = 0xcbf2_9ce4_8422_2325;
    let v3 = |h: &mut u64, v: &Vec3| v.iter().for_each(|x| fnv(h, x.to_bits()));
    for o in outs {
        fnv(&mut h, o.time_us);
        fnv(&mut h, o.imu.time_us);
        v3(&mut h, &o.imu.gyro_radps);
        v3(&mut h, &o.imu.accel_mps2);
        match &o.mocap {
            None => fnv(&mut h, 0),
            Some(m) => {
                fnv(&mut h, 1);
                fnv(&mut h, m.time_us);
                v3(&mut h, &m.pos_m);
                v3(&mut h, &m.vel_mps);
                m.rot.iter().for_each(|x| fnv(&mut h, x.to_bits()));
            }
        }
        v3(&mut h, &o.truth.pos_m);
        v3(&mut h, &o.truth.vel_mps);
        o.truth.rot.iter().for_each(|x| fnv(&mut h, x.to_bits()));
        v3(&mut h, &o.truth.rate_radps);
        v3(&mut h, &o.accel_mps2);
        o.rotor_forces_n
            .iter()
            .for_each(|x| fnv(&mut h, x.to_bits()));
        fnv(&mut h, u64::from(o.on_ground));
    }
    h
}

fn gusty() -> SimConfig {
    let mut c = SimConfig::default();
    c.disturbance.gust_enabled = true;
    c
}

fn markers() -> SimConfig {
    let mut c = SimConfig::default();
    c.sensors.mocap_attitude = sitl::MocapAttitude::Markers;
    c
}

/// Faults configured but inert: a dropout after the run, a rotor at factor 1.
fn armed_but_inert(mut c: SimConfig) -> SimConfig {
    c.faults = FaultConfig {
        mocap_dropout_start_s: Some(1e6),
        mocap_dropout_duration_s: 1.0,
        weak_rotor: Some(sitl::WeakRotor {
            index: 2,
            factor: 1.0,
            start_s: 0.0,
        }),
        ..FaultConfig::default()
    };
    c
}

/// Digests of 2500 steps (5 s) recorded with the code as it was before
/// `[sim.faults]` existed (commit ec4948a), on x86-64 Linux. libm's sin/cos/exp
/// may round differently elsewhere, so the check is limited to that platform; if
/// the model is changed on purpose, print the new digests and update them.
#[cfg(all(target_arch = "x86_64", target_os = "linux"))]
#[test]
// The digests were recorded before fault injection and re-recorded once when
// the accelerometer began to feel the floor's impact (these runs lift off and
// come down), and again when the floor began to stand a vehicle resting on it
// level (issue 12's floor model, commit 3264b88: these runs tip over on the
// floor); nothing else changed them.
fn default_output_is_bit_identical_to_before_fault_injection() {
    for (name, cfg, seed, want) in [
        (
            "default",
            SimConfig::default(),
            1,
            0xbab9_64c4_ee89_abb7_u64,
        ),
        ("gusty", gusty(), 7, 0xe950_263c_b76a_8462),
        ("markers", markers(), 3, 0x5261_b0b7_6e69_e6fe),
    ] {
        let got = digest(&run(&cfg, seed, 2500));
        assert_eq!(got, want, "{name}: {got:#018x}");
    }
}

#[test]
fn default_faults_and_inert_faults_change_nothing() {
    for (cfg, seed) in [(SimConfig::default(), 1), (gusty(), 7), (markers(), 3)] {
        let plain = run(&cfg, seed, 2500);
        assert!(plain.iter().all(|o| o.truth_delivered));
        let explicit = SimConfig {
            faults: FaultConfig::default(),
            ..cfg.clone()
        };
        assert_eq!(run(&explicit, seed, 2500), plain);
        let inert = run(&armed_but_inert(cfg), seed, 2500);
        assert_eq!(digest(&inert), digest(&plain));
        assert_eq!(inert, plain);
    }
    // The vehicle really moved (open loop it lifts off, tips over and comes
    // down again): the comparison is not between two resting runs.
    let outs = run(&SimConfig::default(), 1, 2500);
    let top = outs.iter().map(|o| o.truth.pos_m.z).fold(0.0, f64::max);
    assert!(top > 0.02, "highest point {top} m");
    assert!(outs.iter().any(|o| o.truth.rate_radps.norm() > 1.0));
    assert!(outs.iter().any(|o| !o.on_ground) && outs.last().unwrap().on_ground);
}

fn mocap_times(outs: &[StepOutput]) -> Vec<(u64, u64)> {
    outs.iter()
        .filter_map(|o| o.mocap.map(|m| (o.time_us, m.time_us)))
        .collect()
}

/// Everything but the mocap (IMU, truth, forces) is the same in both runs.
fn assert_same_except_mocap(a: &[StepOutput], b: &[StepOutput]) {
    assert_eq!(a.len(), b.len());
    for (x, y) in a.iter().zip(b) {
        assert_eq!(
            (x.time_us, x.imu, x.truth, x.rotor_forces_n, x.on_ground),
            (y.time_us, y.imu, y.truth, y.rotor_forces_n, y.on_ground)
        );
    }
}

#[test]
fn dropout_removes_exactly_the_window() {
    let plain = run(&SimConfig::default(), 1, 250);
    let mut cfg = SimConfig::default();
    cfg.faults.mocap_dropout_start_s = Some(0.1);
    cfg.faults.mocap_dropout_duration_s = 0.2;
    let mut s = Stepper::new(&cfg, 1).unwrap();
    s.place(Vec3::new(0.3, -0.2, 0.0), 0.4);
    let mut out = vec![s.start()];
    out.extend((1..=250).map(|k| s.advance(&command(k))));
    // 0..=500 ms at 100 Hz: 51 samples; [100, 300) ms holds 20 of them.
    let got = mocap_times(&out);
    assert!(got.iter().all(|&(t, _)| !(100_000..300_000).contains(&t)));
    assert_eq!(got.len(), 31);
    assert_eq!(got.first(), Some(&(0, 0)));
    assert_eq!(got[10], (300_000, 300_000), "back at the window's end");
    // The samples outside the window are the plain run's, bit for bit.
    let want: Vec<MocapSample> = plain
        .iter()
        .filter_map(|o| o.mocap)
        .filter(|m| !(100_000..300_000).contains(&m.time_us))
        .collect();
    let have: Vec<MocapSample> = out.iter().filter_map(|o| o.mocap).collect();
    assert_eq!(have, want);
    assert_same_except_mocap(&out, &plain);
    let st = s.mocap_fault_stats();
    assert_eq!((st.delivered, st.dropped_out, st.lost), (31, 20, 0));

    // Default duration: the feed never comes back.
    let mut cfg = SimConfig::default();
    cfg.faults.mocap_dropout_start_s = Some(0.1);
    let got = mocap_times(&run(&cfg, 1, 2500));
    assert_eq!(got.len(), 10);
    assert!(got.iter().all(|&(t, _)| t < 100_000));
}

#[test]
fn latency_delivers_k_steps_late_with_the_measurement_stamps() {
    let plain = run(&SimConfig::default(), 1, 500);
    let plain_samples: Vec<MocapSample> = plain.iter().filter_map(|o| o.mocap).collect();
    // 20 ms = 10 IMU steps; 3 ms falls inside the second step after the
    // measurement (delivered at t + 3 ms, sent with the step ending at t + 4 ms).
    for (latency_s, k_steps) in [(0.02, 10u64), (0.003, 2), (0.002, 1), (0.05, 25)] {
        let mut cfg = SimConfig::default();
        cfg.faults.mocap_latency_s = latency_s;
        let out = run(&cfg, 1, 500);
        let got = mocap_times(&out);
        // Every sample measured at least k steps before the end arrives.
        let n_expected = plain_samples
            .iter()
            .filter(|m| m.time_us + k_steps * 2_000 <= 1_000_000)
            .count();
        assert_eq!(got.len(), n_expected, "latency {latency_s}");
        for (i, &(sent, stamp)) in got.iter().enumerate() {
            assert_eq!(sent, stamp + k_steps * 2_000, "latency {latency_s}");
            assert_eq!(stamp, i as u64 * 10_000, "order kept, none lost");
        }
        // The same samples (noise and all), only later.
        let have: Vec<MocapSample> = out.iter().filter_map(|o| o.mocap).collect();
        assert_eq!(have[..], plain_samples[..have.len()]);
        assert_same_except_mocap(&out, &plain);
    }
}

#[test]
fn latency_combines_with_dropout_at_the_delivery_instant() {
    // Dropout [100, 150) ms with 20 ms latency: samples measured at 80..=120 ms
    // would arrive at 100..=140 ms and are dropped; the 130 ms sample arrives at 150.
    let mut cfg = SimConfig::default();
    cfg.faults.mocap_latency_s = 0.02;
    cfg.faults.mocap_dropout_start_s = Some(0.1);
    cfg.faults.mocap_dropout_duration_s = 0.05;
    let got = mocap_times(&run(&cfg, 1, 100));
    let stamps: Vec<u64> = got.iter().map(|&(_, s)| s / 1000).collect();
    assert_eq!(
        stamps,
        [0, 10, 20, 30, 40, 50, 60, 70, 130, 140, 150, 160, 170, 180]
    );
    assert!(got.iter().all(|&(t, _)| !(100_000..150_000).contains(&t)));
}

/// |lost − n p| within 4 binomial σ.
fn assert_binomial(lost: u64, n: u64, p: f64, what: &str) {
    let mean = n as f64 * p;
    let sigma = (n as f64 * p * (1.0 - p)).sqrt();
    assert!(
        (lost as f64 - mean).abs() < 4.0 * sigma,
        "{what}: {lost} of {n} lost, expected {mean:.0} ± 4·{sigma:.1}"
    );
}

/// 200 s at rest on the floor (motors off): 20 000 mocap samples, 100 000 steps.
fn resting(cfg: &SimConfig, seed: u64) -> (Vec<StepOutput>, Stepper) {
    let mut s = Stepper::new(cfg, seed).unwrap();
    let mut out = vec![s.start()];
    out.extend((0..100_000).map(|_| s.advance(&[0.0; 4])));
    (out, s)
}

#[test]
fn mocap_loss_is_binomial_seeded_and_leaves_the_noise_alone() {
    let plain = resting(&SimConfig::default(), 5).0;
    let plain_samples: Vec<MocapSample> = plain.iter().filter_map(|o| o.mocap).collect();
    assert_eq!(plain_samples.len(), 20_001);
    for p in [0.05, 0.3, 0.9] {
        let mut cfg = SimConfig::default();
        cfg.faults.mocap_loss_prob = p;
        let (out, s) = resting(&cfg, 5);
        let have: Vec<MocapSample> = out.iter().filter_map(|o| o.mocap).collect();
        let lost = (plain_samples.len() - have.len()) as u64;
        assert_binomial(lost, plain_samples.len() as u64, p, "mocap");
        assert_eq!(s.mocap_fault_stats().lost, lost);
        assert_eq!(s.mocap_fault_stats().delivered, have.len() as u64);
        // The survivors are the plain run's samples, bit for bit: the loss stream
        // is separate from the noise stream.
        let mut it = plain_samples.iter();
        for m in &have {
            assert!(it.any(|x| x == m), "sample at {} changed", m.time_us);
        }
        assert_same_except_mocap(&out, &plain);
        // Reproducible with the seed, different with another.
        assert_eq!(resting(&cfg, 5).0, out);
        let other: Vec<u64> = resting(&cfg, 6)
            .0
            .iter()
            .filter_map(|o| o.mocap.map(|m| m.time_us))
            .collect();
        let mine: Vec<u64> = have.iter().map(|m| m.time_us).collect();
        assert_ne!(other, mine);
    }
    // p = 1: nothing arrives.
    let mut cfg = SimConfig::default();
    cfg.faults.mocap_loss_prob = 1.0;
    let (out, _) = resting(&cfg, 5);
    assert!(out.iter().all(|o| o.mocap.is_none()));
}

#[test]
fn truth_loss_is_binomial_and_the_imu_is_never_lost() {
    let plain = resting(&SimConfig::default(), 5).0;
    let mut cfg = SimConfig::default();
    cfg.faults.truth_loss_prob = 0.2;
    let (out, s) = resting(&cfg, 5);
    let lost = out.iter().filter(|o| !o.truth_delivered).count() as u64;
    assert_binomial(lost, out.len() as u64, 0.2, "truth");
    assert_eq!(s.truth_lost(), lost);
    // Every step still has its IMU sample at its own time, and the rest is as
    // without the fault (mocap included: a separate stream).
    for (k, o) in out.iter().enumerate() {
        assert_eq!(o.imu.time_us, k as u64 * 2_000);
    }
    for (a, b) in out.iter().zip(&plain) {
        assert_eq!(
            StepOutput {
                truth_delivered: true,
                ..*a
            },
            *b
        );
    }
    assert_eq!(resting(&cfg, 5).0, out);
    // The truth loss and the mocap loss do not share a stream.
    cfg.faults.mocap_loss_prob = 0.2;
    let both = resting(&cfg, 5).0;
    let pattern = |v: &[StepOutput]| v.iter().map(|o| o.truth_delivered).collect::<Vec<_>>();
    assert_eq!(pattern(&both), pattern(&out));
}

#[test]
fn weak_rotor_scales_that_rotors_force_from_its_onset() {
    for index in 1..=4u8 {
        let plain = run(&SimConfig::default(), 1, 500);
        let mut cfg = SimConfig::default();
        cfg.faults.weak_rotor = Some(sitl::WeakRotor {
            index,
            factor: 0.6,
            start_s: 0.4,
        });
        let weak = run(&cfg, 1, 500);
        let i = usize::from(index - 1);
        for (a, b) in weak.iter().zip(&plain) {
            if a.time_us < 400_000 {
                assert_eq!(a, b, "before the onset, t = {}", a.time_us);
                continue;
            }
            // The actuators are untouched (open loop: the same state), so the
            // ratio is exact; the other rotors are unchanged.
            for j in 0..4 {
                let want = if j == i {
                    0.6 * b.rotor_forces_n[j]
                } else {
                    b.rotor_forces_n[j]
                };
                assert_eq!(
                    a.rotor_forces_n[j],
                    want,
                    "rotor {} at {}",
                    j + 1,
                    a.time_us
                );
            }
            if b.rotor_forces_n[i] > 0.0 {
                assert!((a.rotor_forces_n[i] / b.rotor_forces_n[i] - 0.6).abs() < 1e-15);
            }
        }
        // …and the vehicle feels it.
        let (a, b) = (weak.last().unwrap(), plain.last().unwrap());
        assert!(
            (a.truth.pos_m - b.truth.pos_m).norm() > 1e-3,
            "rotor {index}"
        );
    }
}

#[test]
fn weak_rotor_wrench_on_the_ideal_vehicle() {
    // Ideal model (forces = commands, no tilt, no offset): rotor 2 (at −y, σ = −1)
    // at 0.5 × hover force. Net thrust (3.5/4) m g: a_z = −g/8; roll torque
    // L (f4 − f2) = +L·0.5 f (rotor 4 at +y now wins: about +x, the weak −y side
    // drops); yaw K_τ (f1 − f2 + f3 − f4) = +K_τ·0.5 f.
    let mut cfg = SimConfig::ideal();
    cfg.ground.enabled = false;
    cfg.faults.weak_rotor = Some(sitl::WeakRotor {
        index: 2,
        factor: 0.5,
        start_s: 0.0,
    });
    let mut p = Plant::new(&cfg, 0).unwrap();
    p.set_state(RigidBodyState {
        pos_m: Vec3::new(0.0, 0.0, 10.0),
        ..Default::default()
    });
    let f = cfg.vehicle.hover_rotor_force_n();
    p.step(&[f; 4]);
    assert!(p.rotor_fault_active());
    assert_eq!(p.rotor_forces_n(), [f, 0.5 * f, f, f]);
    assert!((p.accel_mps2().z + GRAVITY_MPS2 / 8.0).abs() < 1e-6);
    let w = p.state().rate_radps;
    // Angular acceleration τ/J over 1 ms.
    let j = cfg.vehicle.inertia_kgm2;
    let roll = cfg.vehicle.arm_m * 0.5 * f / j[0] * 1e-3;
    let yaw = cfg.vehicle.yaw_coeff_m * 0.5 * f / j[2] * 1e-3;
    assert!((w.x - roll).abs() < 1e-3 * roll.abs(), "{w:?} vs {roll}");
    assert!((w.z - yaw).abs() < 1e-3 * yaw.abs(), "{w:?} vs {yaw}");
    assert!(w.y.abs() < 1e-12);

    // Factor 0 from 1 s: a dead rotor; not before.
    cfg.faults.weak_rotor = Some(sitl::WeakRotor {
        index: 4,
        factor: 0.0,
        start_s: 1.0,
    });
    let mut p = Plant::new(&cfg, 0).unwrap();
    for _ in 0..999 {
        p.step(&[f; 4]);
    }
    assert!(!p.rotor_fault_active());
    assert_eq!(p.rotor_forces_n(), [f; 4]);
    p.step(&[f; 4]);
    assert_eq!(p.time_us(), 1_000_000);
    assert!(p.rotor_fault_active());
    assert_eq!(p.rotor_forces_n(), [f, f, f, 0.0]);
}

#[test]
fn the_weak_rotor_can_keep_the_vehicle_on_the_floor() {
    // 1.1 × weight commanded, one rotor dead: 0.825 mg < mg, the floor holds.
    let mut cfg = SimConfig::ideal();
    cfg.faults.weak_rotor = Some(sitl::WeakRotor {
        index: 1,
        factor: 0.0,
        start_s: 0.0,
    });
    let mut p = Plant::new(&cfg, 0).unwrap();
    let f = 1.1 * cfg.vehicle.hover_rotor_force_n();
    for _ in 0..500 {
        p.step(&[f; 4]);
    }
    assert!(p.on_ground());
    assert_eq!(p.state().pos_m, Vec3::zeros());
    cfg.faults.weak_rotor = None;
    let mut p = Plant::new(&cfg, 0).unwrap();
    for _ in 0..500 {
        p.step(&[f; 4]);
    }
    assert!(!p.on_ground(), "healthy, it lifts off");
}

#[test]
fn fault_tables_parse_and_validate_through_sim_config() {
    let cfg = SimConfig::from_toml_str(
        "[faults]\nmocap_dropout_start_s = 1.5\nmocap_latency_s = 0.01\n[faults.weak_rotor]\nindex = 2\nfactor = 0.25\nstart_s = 3.0\n",
    )
    .unwrap();
    assert_eq!(cfg.faults.mocap_dropout_start_s, Some(1.5));
    assert_eq!(cfg.faults.mocap_dropout_duration_s, f64::INFINITY);
    assert_eq!(cfg.faults.weak_rotor.unwrap().start_s, 3.0);
    assert!(!cfg.faults.is_off());
    let text = toml::to_string(&cfg).unwrap();
    assert_eq!(SimConfig::from_toml_str(&text).unwrap(), cfg);
    let err = SimConfig::from_toml_str("[faults.weak_rotor]\nindex = 1\nfactor = 2.0\n")
        .unwrap_err()
        .to_string();
    assert_eq!(err, "faults.weak_rotor.factor: must be in [0, 1] (got 2)");
    let err = SimConfig::from_toml_str("[faults]\nmocap_latency_s = 0.0005\n")
        .unwrap_err()
        .to_string();
    assert_eq!(
        err,
        "faults.mocap_latency_s: 0.0005 s is not a whole multiple of the physics step 1000 µs"
    );
    assert!(Stepper::new(
        &SimConfig::from_toml_str("physics_rate_hz = 2000.0\n[faults]\nmocap_latency_s = 0.0005\n")
            .unwrap(),
        0
    )
    .is_ok());
    assert!(matches!(
        SimConfig::from_toml_str("[faults]\nbogus = 1\n"),
        Err(sitl::ConfigError::Parse(_))
    ));
}
