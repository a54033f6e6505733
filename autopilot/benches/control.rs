//! Controller updates and the in-process closed loop.
//!
//! `cargo bench -p autopilot --bench control`; the closed-loop figure is one
//! simulated second (1000 physics steps, 500 control updates, sensors), so the
//! real-time factor is 1 s / median.

use autopilot::config::Config;
use autopilot::control::{Controller, Lars, LarsConfig, Rgtc, RgtcConfig, VehicleState};
use autopilot::sim::repro::{self, Task};
use autopilot::sim::ClosedLoop;
use criterion::{black_box, criterion_group, criterion_main, Criterion};
use qball::{so3, Airframe, Mat3, Vec3};
use sitl::RigidBodyState;

fn state() -> VehicleState {
    VehicleState {
        pos_m: Vec3::new(0.1, -0.2, 1.4),
        vel_mps: Vec3::new(0.3, 0.1, -0.05),
        rot: so3::exp(&Vec3::new(0.05, -0.08, 0.3)),
        rate_radps: Vec3::new(0.2, -0.1, 0.05),
    }
}

fn controllers(c: &mut Criterion) {
    let sp = repro::reference(Task::C, 3.0);
    let s = state();
    let mut lars = Lars::new(LarsConfig::default(), Airframe::default());
    c.bench_function("lars_update", |b| {
        b.iter(|| black_box(lars.update(black_box(&s), black_box(&sp), 0.002)))
    });
    let mut rgtc = Rgtc::new(RgtcConfig::default(), Airframe::default());
    c.bench_function("rgtc_update", |b| {
        b.iter(|| black_box(rgtc.update(black_box(&s), black_box(&sp), 0.002)))
    });
}

fn closed_loop(c: &mut Criterion) {
    let cfg = Config::default();
    let Ok(mut sim) = ClosedLoop::new(&cfg, 1) else {
        return;
    };
    sim.start_at(
        RigidBodyState {
            pos_m: Vec3::new(0.0, 0.5, 1.5),
            vel_mps: Vec3::zeros(),
            rot: Mat3::identity(),
            rate_radps: Vec3::zeros(),
        },
        cfg.sim.actual.true_mass_kg * qball::GRAVITY_MPS2 / 4.0,
    );
    let ticks = (1.0 / sim.control_dt_s()).round() as u64;
    c.bench_function("closed_loop_1_sim_second", |b| {
        b.iter(|| {
            for _ in 0..ticks {
                let t = sim.time_us() as f64 * 1e-6;
                let sp = repro::reference(Task::C, t);
                black_box(sim.tick(&sp, true));
            }
        })
    });
}

criterion_group!(benches, controllers, closed_loop);
criterion_main!(benches);
