//! Cost of the simulator link per lockstep step: message mapping (encode +
//! decode) and a loopback round trip (HIL_SENSOR out, HIL_ACTUATOR_CONTROLS
//! back) over TCP and a Unix socket.

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use simlink::hil::{
    decode, encode_actuators, encode_imu, encode_mocap, encode_truth, ActuatorMsg, ImuMsg,
    MocapMsg, TruthMsg,
};
use simlink::{GeoOrigin, Vec3};
use std::time::Duration;

fn codec(c: &mut Criterion) {
    let o = GeoOrigin::default();
    let rot = qball::so3::exp(&Vec3::new(0.1, -0.2, 0.7));
    let imu = ImuMsg {
        time_us: 1,
        gyro_radps: Vec3::new(0.1, 0.2, 0.3),
        accel_mps2: Vec3::new(0.0, 0.0, 9.81),
    };
    let mocap = MocapMsg {
        time_us: 1,
        pos_m: Vec3::new(1.0, 2.0, 3.0),
        vel_mps: Vec3::new(0.1, 0.2, 0.3),
        rot,
    };
    let truth = TruthMsg {
        time_us: 1,
        pos_m: Vec3::new(1.0, 2.0, 3.0),
        vel_mps: Vec3::new(0.1, 0.2, 0.3),
        rot,
        rate_radps: Vec3::new(0.1, 0.2, 0.3),
        accel_mps2: Vec3::new(0.0, 0.0, 9.81),
    };
    let act = ActuatorMsg {
        time_us: 1,
        rotor_frac: [0.4, 0.5, 0.6, 0.7],
        armed: true,
        lockstep: true,
    };
    let mut g = c.benchmark_group("codec");
    g.bench_function("imu", |b| {
        b.iter(|| decode(&encode_imu(black_box(&imu)), &o))
    });
    g.bench_function("mocap", |b| {
        b.iter(|| decode(&encode_mocap(black_box(&mocap)), &o))
    });
    g.bench_function("truth", |b| {
        b.iter(|| decode(&encode_truth(black_box(&truth), &o), &o))
    });
    g.bench_function("actuators", |b| {
        b.iter(|| decode(&encode_actuators(black_box(&act)), &o))
    });
    g.finish();
}

fn loopback(c: &mut Criterion) {
    let mut g = c.benchmark_group("loopback_rtt");
    g.sample_size(20).measurement_time(Duration::from_secs(4));
    for kind in ["tcp", "unix"] {
        // Each criterion iteration is the median of 200 round trips over a
        // fresh connection, so connection setup is amortised out of the figure.
        g.bench_function(kind, |b| {
            b.iter_custom(|iters| {
                let mut total = Duration::ZERO;
                for _ in 0..iters {
                    total += simlink::transport::measure_round_trip(kind, 200)
                        .unwrap_or(Duration::MAX / 1024);
                }
                total
            })
        });
    }
    g.finish();
}

criterion_group!(benches, codec, loopback);
criterion_main!(benches);
