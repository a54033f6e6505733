//! `sample()` cost of each trajectory shape and of the quintic transfer.
//!
//! A 500 Hz–1 kHz control loop samples once per tick; these numbers show the
//! reference generation is negligible next to that budget.

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use mission::{
    Circle, FlatOutput, HeightCircle, Hold, Lissajous, Trajectory, TrajectorySpec, Transfer,
    TransferLimits, VerticalCircle,
};
use nalgebra::Vector3;

fn bench_shapes(c: &mut Criterion) {
    let shapes = [
        (
            "hold",
            TrajectorySpec::Hold(Hold {
                pos_m: [0.4, 0.0, 0.5],
                yaw_rad: 0.0,
            }),
        ),
        ("circle", TrajectorySpec::Circle(Circle::paper_eq30())),
        (
            "height_circle",
            TrajectorySpec::HeightCircle(HeightCircle::default()),
        ),
        (
            "vertical_circle",
            TrajectorySpec::VerticalCircle(VerticalCircle::default()),
        ),
        ("lissajous", TrajectorySpec::Lissajous(Lissajous::default())),
    ];
    for (name, spec) in shapes {
        c.bench_function(&format!("sample/{name}"), |b| {
            let mut t = 0.0;
            b.iter(|| {
                t += 0.002;
                black_box(spec.sample(black_box(t)))
            })
        });
    }
    let from = FlatOutput::hold(Vector3::new(0.0, 0.0, 1.5), 0.0);
    let to = Circle::paper_eq30().sample(0.0);
    let tr = Transfer::with_limits(&from, &to, &TransferLimits::default()).expect("valid transfer");
    let d = tr.duration_s();
    c.bench_function("sample/transfer", |b| {
        let mut t = 0.0;
        b.iter(|| {
            t = (t + 0.002) % d;
            black_box(tr.sample(black_box(t)))
        })
    });
    c.bench_function("transfer/with_limits", |b| {
        b.iter(|| {
            black_box(Transfer::with_limits(
                black_box(&from),
                black_box(&to),
                &TransferLimits::default(),
            ))
        })
    });
}

criterion_group!(benches, bench_shapes);
criterion_main!(benches);
