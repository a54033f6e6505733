//! The section IV scenarios and Tables 4 and 5.
//!
//! Scenario definitions (also in docs/reproduction.md):
//! - S (set-point): start hovering at rest, level, at (0, 0, 1) m; command the
//!   set-point (0.5, 0.5, 1.5) m (heading 0) from t = 0; fly 120 s; statistics
//!   over t ∈ [30, 120] s (long enough that with noise the mean's own sampling
//!   error, σ·√(τ_c/T) ≈ 0.7 mm, is below the 2 mm the claims are tested against).
//! - C (circle (30)): start hovering at rest at the circle's t = 0 point
//!   (0, 0.5, 1.5) m; command x = 0.5 sin 0.5t, y = 0.5 cos 0.5t, z = 1.5 from
//!   t = 0; fly 120 s; statistics over the last seven periods, t ∈ [120 − 7·4π, 120] s,
//!   so a concentric circle has exactly zero mean error.
//!
//! Both with the actual model (28)-(29) always on (the paper: "parameter
//! uncertainty is always assumed"), noise (Table 3) off or on, seed 2013.
//! e = desired − actual (ground truth), as in the paper's tables.

use super::closed_loop::{ClosedLoop, SetupError};
use crate::analysis::stats::ErrorStats;
use crate::config::Config;
use crate::control::{ControllerKind, ReferenceMode};
use mission::{FlatOutput, Trajectory};
use qball::{Mat3, Vec3, GRAVITY_MPS2};
use serde::Serialize;
use sitl::RigidBodyState;
use std::f64::consts::PI;

/// Seed of every reproduction run.
pub const REPRO_SEED: u64 = 2013;

/// The paper's two tasks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum Task {
    /// Set-point regulation.
    S,
    /// Tracking the circle (30).
    C,
}

/// One row of Tables 4 and 5.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Scenario {
    pub task: Task,
    pub noise: bool,
    pub controller: ControllerKind,
    pub reference: ReferenceMode,
}

/// A finished row: the measured figures and the paper's.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Row {
    pub task: Task,
    pub noise: bool,
    pub controller: ControllerKind,
    pub reference: ReferenceMode,
    /// Mean of e = desired − actual over the window, m (Table 4).
    pub mean_m: [f64; 3],
    /// Standard deviation over the window, m (Table 5).
    pub std_m: [f64; 3],
    /// Largest error norm over the window, m.
    pub max_m: f64,
    /// The run left the chart or exceeded 10 m of error.
    pub diverged: bool,
    /// Control ticks flown by the recovery law.
    pub recovery_ticks: u64,
    /// Table 4's mean for this row, m.
    pub paper_mean_m: [f64; 3],
    /// Table 5's standard deviation for this row, m.
    pub paper_std_m: [f64; 3],
}

/// The reference of a task at time t.
pub fn reference(task: Task, t_s: f64) -> FlatOutput {
    match task {
        Task::S => FlatOutput::hold(Vec3::new(0.5, 0.5, 1.5), 0.0),
        Task::C => PaperCircle.sample(t_s),
    }
}

/// The circle (30): x = 0.5 sin 0.5t, y = 0.5 cos 0.5t, z = 1.5, heading 0.
pub struct PaperCircle;

impl Trajectory for PaperCircle {
    fn sample(&self, t: f64) -> FlatOutput {
        let (r, w) = (0.5, 0.5);
        let (s, c) = (w * t).sin_cos();
        let mut f = FlatOutput::hold(Vec3::new(r * s, r * c, 1.5), 0.0);
        f.vel_mps = Vec3::new(r * w * c, -r * w * s, 0.0);
        f.acc_mps2 = Vec3::new(-r * w * w * s, -r * w * w * c, 0.0);
        f.jerk_mps3 = Vec3::new(-r * w.powi(3) * c, r * w.powi(3) * s, 0.0);
        f.snap_mps4 = Vec3::new(r * w.powi(4) * s, r * w.powi(4) * c, 0.0);
        f
    }
}

/// Flight length and statistics window of a task, s.
pub fn window(task: Task) -> (f64, f64, f64) {
    match task {
        Task::S => (120.0, 30.0, 120.0),
        Task::C => (120.0, 120.0 - 7.0 * 4.0 * PI, 120.0),
    }
}

/// The start state of a task.
pub fn start(task: Task) -> Vec3 {
    match task {
        Task::S => Vec3::new(0.0, 0.0, 1.0),
        Task::C => reference(Task::C, 0.0).pos_m,
    }
}

/// Tables 4 (mean) and 5 (standard deviation) of the paper.
pub fn paper_values(task: Task, noise: bool, controller: ControllerKind) -> ([f64; 3], [f64; 3]) {
    use ControllerKind::{Lars, Rgtc};
    match (task, noise, controller) {
        (Task::S, false, Lars) => (
            [1.4096e-7, 9.0064e-8, -1.7917e-7],
            [7.05e-7, 4.785e-7, 6.509e-7],
        ),
        (Task::S, true, Lars) => (
            [-7.4749e-4, -7.2466e-4, -7.4496e-4],
            [0.0111, 0.0081, 0.0085],
        ),
        (Task::C, false, Lars) => ([2.01e-5, 9.4342e-6, -1.33e-6], [0.1434, 0.1434, 0.0001]),
        (Task::C, true, Lars) => (
            [-7.2708e-4, -7.1625e-4, -7.4137e-4],
            [0.1430, 0.1451, 0.0086],
        ),
        (Task::S, false, Rgtc) => ([0.0658, 0.0288, 0.0697], [6.404e-4, 2.503e-4, 1.698e-4]),
        (Task::S, true, Rgtc) => ([0.0704, 0.0358, 0.0743], [0.0082, 0.0067, 0.0065]),
        (Task::C, false, Rgtc) => ([0.0791, 0.0336, 0.0754], [0.1291, 0.1183, 0.0207]),
        (Task::C, true, Rgtc) => ([0.0811, 0.0356, 0.0815], [0.1249, 0.1203, 0.0134]),
    }
}

/// The eight rows of the paper, in its order, with one reference mode.
pub fn paper_scenarios(reference: ReferenceMode) -> Vec<Scenario> {
    let mut v = Vec::new();
    for controller in [ControllerKind::Lars, ControllerKind::Rgtc] {
        for task in [Task::S, Task::C] {
            for noise in [false, true] {
                v.push(Scenario {
                    task,
                    noise,
                    controller,
                    reference,
                });
            }
        }
    }
    // The paper's order: S no, S yes, C no, C yes for LARS, then the same for RGTC.
    v
}

/// Flies one scenario in-process and returns its row.
pub fn run(base: &Config, sc: &Scenario) -> Result<Row, SetupError> {
    let mut cfg = base.clone();
    cfg.sim.sensors.noise = sc.noise;
    cfg.autopilot.controller = sc.controller;
    cfg.autopilot.lars.reference = sc.reference;
    cfg.autopilot.rgtc.reference = sc.reference;
    let mut sim = ClosedLoop::new(&cfg, REPRO_SEED)?;
    let p0 = start(sc.task);
    let hover_n = cfg.sim.actual.true_mass_kg * GRAVITY_MPS2 / 4.0;
    sim.start_at(
        RigidBodyState {
            pos_m: p0,
            vel_mps: Vec3::zeros(),
            rot: Mat3::identity(),
            rate_radps: Vec3::zeros(),
        },
        hover_n,
    );
    let (duration, from, to) = window(sc.task);
    let mut stats = ErrorStats::default();
    let mut diverged = false;
    let dt = sim.control_dt_s();
    let ticks = (duration / dt).round() as u64;
    for _ in 0..ticks {
        let t = sim.time_us() as f64 * 1e-6;
        let sp = reference(sc.task, t);
        let tick = sim.tick(&sp, true);
        let e = sp.pos_m - tick.truth.pos_m;
        if e.norm().is_nan() || e.norm() >= 10.0 || tick.recovery {
            diverged = true;
        }
        if t >= from - 1e-9 && t < to {
            stats.push(&e);
        }
    }
    let s = stats.summary();
    let (paper_mean_m, paper_std_m) = paper_values(sc.task, sc.noise, sc.controller);
    Ok(Row {
        task: sc.task,
        noise: sc.noise,
        controller: sc.controller,
        reference: sc.reference,
        mean_m: s.mean_m,
        std_m: s.std_m,
        max_m: s.max_m,
        diverged,
        recovery_ticks: sim.recovery_ticks(),
        paper_mean_m,
        paper_std_m,
    })
}

fn fmt3(v: &[f64; 3]) -> String {
    v.iter()
        .map(|x| format!("{x:>11.4e}"))
        .collect::<Vec<_>>()
        .join(" ")
}

/// Tables 4 and 5 in the paper's layout, each row followed by the paper's values.
pub fn format_tables(rows: &[Row]) -> String {
    let mut out = String::new();
    for (title, pick) in [
        (
            "TABLE 4. Mean values of errors (e = desired - actual), m",
            0usize,
        ),
        ("TABLE 5. Standard deviations of errors, m", 1),
    ] {
        out.push_str(title);
        out.push('\n');
        let sym = if pick == 0 { "mu" } else { "sigma" };
        out.push_str(&format!(
            "Task Noise Controller Ref       {:>11} {:>11} {:>11}\n",
            format!("{sym}_ex"),
            format!("{sym}_ey"),
            format!("{sym}_ez")
        ));
        for r in rows {
            let (ours, paper) = if pick == 0 {
                (r.mean_m, r.paper_mean_m)
            } else {
                (r.std_m, r.paper_std_m)
            };
            let task = match r.task {
                Task::S => "S",
                Task::C => "C",
            };
            let reference = match r.reference {
                ReferenceMode::Position => "position",
                ReferenceMode::Full => "full",
            };
            out.push_str(&format!(
                "{task:<4} {:<5} {:<10} {reference:<9} {}{}\n",
                if r.noise { "yes" } else { "no" },
                r.controller.to_string().to_uppercase(),
                fmt3(&ours),
                if r.diverged { "  DIVERGED" } else { "" }
            ));
            out.push_str(&format!("{:<31}{}\n", "       paper", fmt3(&paper)));
        }
        out.push('\n');
    }
    out
}
