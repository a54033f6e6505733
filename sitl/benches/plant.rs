//! One physics step of the actual model and one sensor sample.
//!
//! Budget: the in-process closed loop must run ≥ 3000× real time at 1 kHz, i.e.
//! the whole loop (plant + sensors + autopilot) ≤ 333 ns per physics step.

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, BatchSize, Criterion};
use sitl::{Plant, RigidBodyState, Sensors, SimConfig};

fn airborne_plant(cfg: &SimConfig) -> Plant {
    let mut plant = Plant::new(cfg, 1).expect("default config is valid");
    plant.set_state(RigidBodyState {
        pos_m: qball::Vec3::new(0.0, 0.0, 1000.0),
        ..Default::default()
    });
    plant.settle_actuators(&[3.68; 4]);
    plant
}

fn bench(c: &mut Criterion) {
    let cfg = SimConfig::default();
    let plant = airborne_plant(&cfg);
    let cmd = [3.7, 3.6, 3.7, 3.65];
    let mut gusty = cfg.clone();
    gusty.disturbance.gust_enabled = true;
    let plant_g = airborne_plant(&gusty);
    // 1 simulated second = 1000 steps from a fresh copy of the settled hover
    // state, so a long benchmark never lets the (uncontrolled) vehicle tumble or
    // land. Divide by 1000 for the cost of one `Plant::step`.
    for (name, p) in [
        ("plant_1000_steps_actual_model", &plant),
        ("plant_1000_steps_actual_model_gust", &plant_g),
    ] {
        c.bench_function(name, |b| {
            b.iter_batched_ref(
                || p.clone(),
                |p| {
                    for _ in 0..1000 {
                        p.step(black_box(&cmd));
                    }
                },
                BatchSize::SmallInput,
            )
        });
    }

    // One sample with both sensors due and noise on (the worst case), measured
    // directly on the models so every iteration draws.
    let sensors = Sensors::new(&cfg.sensors, plant.physics_dt_us(), 2).expect("valid");
    let (mut mocap, mut imu) = sensors.models();
    c.bench_function("sensor_sample_mocap", |b| {
        b.iter(|| black_box(mocap.measure(black_box(plant.state()), 0)))
    });
    c.bench_function("sensor_sample_imu", |b| {
        b.iter(|| black_box(imu.measure(black_box(plant.state()), &plant.accel_mps2(), 0)))
    });
    // The facade as the runner calls it: 1 simulated second = 1000 × (step +
    // sample), with 100 mocap and 500 IMU samples due. Divide by 1000 per step.
    c.bench_function("one_sim_second_step_plus_sample", |b| {
        b.iter_batched_ref(
            || (plant.clone(), sensors.clone()),
            |(p, s)| {
                for _ in 0..1000 {
                    p.step(black_box(&cmd));
                    black_box(s.sample(p));
                }
            },
            BatchSize::SmallInput,
        )
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
