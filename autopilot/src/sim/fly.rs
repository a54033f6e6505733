//! Flying a mission file in one process: take off from the floor, the Appendix B
//! phases, landing, motors off. Reports the tracking errors per phase and the
//! touchdown distance from the predicted landing point.

use super::closed_loop::{ClosedLoop, SetupError, Tick};
use super::stats::{ErrorStats, ErrorSummary};
use crate::config::Config;
use mission::{MissionFile, MissionRunner, Phase, VehicleObs};
use qball::{Mat3, Vec3};
use serde::Serialize;
use sitl::RigidBodyState;

/// Why a flight could not be flown.
#[derive(Debug, thiserror::Error)]
pub enum FlyError {
    #[error("{0}")]
    Setup(#[from] SetupError),
    #[error("mission plan: {0}")]
    Plan(String),
}

/// Errors of one phase.
#[derive(Debug, Clone, Serialize)]
pub struct PhaseReport {
    pub name: String,
    /// Appendix B phase number (1 take-off and transfer, 2 tracking, 3 landing).
    pub appendix_b_phase: u8,
    pub duration_s: f64,
    pub rms_error_m: f64,
    pub max_error_m: f64,
    pub mean_error_m: [f64; 3],
    pub std_error_m: [f64; 3],
}

/// A whole flight.
#[derive(Debug, Clone, Serialize)]
pub struct FlightReport {
    pub mission: String,
    pub controller: String,
    pub seed: u64,
    pub sim_time_s: f64,
    /// The vehicle reached Done with its motors off.
    pub completed: bool,
    /// Horizontal distance of touchdown from the predicted landing point, m.
    pub landing_error_m: f64,
    pub landing_point_m: Option<[f64; 3]>,
    pub touchdown_m: Option<[f64; 3]>,
    /// Speed at the last floor contact, m/s (None if it never touched down).
    pub touchdown_speed_mps: Option<f64>,
    pub recovery_ticks: u64,
    pub phases: Vec<PhaseReport>,
}

/// Land detector: near the take-off height, slow, for a dwell time.
#[derive(Debug, Clone, Copy)]
struct LandDetector {
    ground_z_m: f64,
    since_us: Option<u64>,
}

impl LandDetector {
    /// Within 3 cm of the floor and slower than 0.1 m/s for 0.3 s. Choices: the
    /// motion capture's 1 mm noise and the Table 3 velocity noise (σ 0.1 m/s) are
    /// far inside these, a hovering vehicle 10 cm up is far outside.
    const HEIGHT_M: f64 = 0.03;
    const SPEED_MPS: f64 = 0.25;
    const DWELL_US: u64 = 300_000;
    /// Height above the floor that counts as airborne (integrators enabled), m.
    const AIRBORNE_M: f64 = 0.05;

    fn update(&mut self, t_us: u64, pos: &Vec3, vel: &Vec3) -> bool {
        if pos.z - self.ground_z_m < Self::HEIGHT_M && vel.z.abs() < Self::SPEED_MPS {
            let since = *self.since_us.get_or_insert(t_us);
            t_us - since >= Self::DWELL_US
        } else {
            self.since_us = None;
            false
        }
    }
}

/// Flies `file` with the configured controller; `on_tick` sees every tick (for logs).
pub fn fly(
    cfg: &Config,
    file: &MissionFile,
    seed: u64,
    mut on_tick: impl FnMut(&Tick),
) -> Result<FlightReport, FlyError> {
    let mut sim = ClosedLoop::new(cfg, seed)?;
    let start = Vec3::from(file.start_m);
    let rest = RigidBodyState {
        pos_m: Vec3::new(start.x, start.y, 0.0),
        vel_mps: Vec3::zeros(),
        rot: Mat3::from(qball::so3::exp(&Vec3::new(0.0, 0.0, file.start_yaw_rad))),
        rate_radps: Vec3::zeros(),
    };
    sim.start_at(rest, 0.0);
    let mut runner = MissionRunner::new(file.plan, rest.pos_m, file.start_yaw_rad)
        .map_err(|e| FlyError::Plan(e.to_string()))?;
    let mut detector = LandDetector {
        ground_z_m: 0.0,
        since_us: None,
    };
    let mut phases: Vec<(Phase, f64, ErrorStats)> = Vec::new();
    let mut touchdown = None;
    let mut last_obs = VehicleObs {
        pos_m: rest.pos_m,
        vel_mps: Vec3::zeros(),
        landed: true,
    };
    // Generous limit: climb, transfer and tracking, plus two minutes for the rest.
    let limit_s = runner.climb_duration_s()
        + runner.transfer_duration_s()
        + file.plan.track.duration_s
        + 120.0;
    let mut completed = false;
    // On the floor until the estimate is clearly above it; back on it once landed.
    let mut airborne = false;
    loop {
        let t_us = sim.time_us();
        let t = t_us as f64 * 1e-6;
        if t > limit_s {
            break;
        }
        if let Some(est) = sim.estimate() {
            let landed = detector.update(t_us, &est.pos_m, &est.vel_mps);
            if est.pos_m.z - detector.ground_z_m > LandDetector::AIRBORNE_M {
                airborne = true;
            } else if landed {
                airborne = false;
            }
            last_obs = VehicleObs {
                pos_m: est.pos_m,
                vel_mps: est.vel_mps,
                landed,
            };
        }
        let cmd = runner.update(t, &last_obs);
        if cmd.phase == Phase::Done && !cmd.motors_on {
            completed = true;
            touchdown.get_or_insert(sim.plant().state().pos_m);
            break;
        }
        if !cmd.motors_on && touchdown.is_none() {
            touchdown = Some(sim.plant().state().pos_m);
        }
        if !airborne {
            sim.reset_controller();
        }
        let tick = sim.tick(&cmd.setpoint, cmd.motors_on);
        on_tick(&tick);
        if phases.last().is_none_or(|(p, _, _)| *p != cmd.phase) {
            phases.push((cmd.phase, t, ErrorStats::default()));
        }
        if let Some((_, _, stats)) = phases.last_mut() {
            stats.push(&(cmd.setpoint.pos_m - tick.truth.pos_m));
        }
    }
    let end_s = sim.time_us() as f64 * 1e-6;
    let landing_point = runner.landing_point_m();
    let landing_error_m = match (landing_point, touchdown) {
        (Some(lp), Some(td)) => (lp.xy() - td.xy()).norm(),
        _ => f64::NAN,
    };
    let mut reports = Vec::new();
    for (i, (phase, t0, stats)) in phases.iter().enumerate() {
        let t1 = phases.get(i + 1).map_or(end_s, |p| p.1);
        let s: ErrorSummary = stats.summary();
        reports.push(PhaseReport {
            name: phase.name().to_string(),
            appendix_b_phase: phase.appendix_b_phase(),
            duration_s: t1 - t0,
            rms_error_m: s.rms_m,
            max_error_m: s.max_m,
            mean_error_m: s.mean_m,
            std_error_m: s.std_m,
        });
    }
    Ok(FlightReport {
        mission: file.name.clone(),
        controller: cfg.autopilot.controller.to_string(),
        seed,
        sim_time_s: end_s,
        completed,
        landing_error_m,
        landing_point_m: landing_point.map(|p| p.into()),
        touchdown_m: touchdown.map(|p| p.into()),
        touchdown_speed_mps: sim.plant().last_touchdown_speed_mps(),
        recovery_ticks: sim.recovery_ticks(),
        phases: reports,
    })
}

/// The report with the shell's wall-clock figures.
#[derive(Debug, Clone, Serialize)]
pub struct FlyOutput {
    #[serde(flatten)]
    pub report: FlightReport,
    pub wall_time_s: f64,
    pub real_time_factor: f64,
}

impl FlyOutput {
    pub fn new(report: FlightReport, wall_time_s: f64) -> Self {
        let real_time_factor = report.sim_time_s / wall_time_s.max(1e-9);
        Self {
            report,
            wall_time_s,
            real_time_factor,
        }
    }

    pub fn to_text(&self) -> String {
        let r = &self.report;
        let mut s = format!(
            "mission {} ({}, seed {}): {}\n",
            r.mission,
            r.controller,
            r.seed,
            if r.completed {
                "landed, motors off"
            } else {
                "DID NOT COMPLETE"
            }
        );
        s.push_str("phase     app.B  duration_s  rms_m     max_m     mean_m (x, y, z)\n");
        for p in &r.phases {
            s.push_str(&format!(
                "{:<9} {:>5} {:>11.2} {:>8.4} {:>9.4}   ({:+.4}, {:+.4}, {:+.4})\n",
                p.name,
                p.appendix_b_phase,
                p.duration_s,
                p.rms_error_m,
                p.max_error_m,
                p.mean_error_m[0],
                p.mean_error_m[1],
                p.mean_error_m[2]
            ));
        }
        s.push_str(&format!(
            "landing error {:.4} m (touchdown {:.3} m/s), flight {:.1} s simulated in {:.3} s wall: {:.0}x real time\n",
            r.landing_error_m,
            r.touchdown_speed_mps.unwrap_or(f64::NAN),
            r.sim_time_s,
            self.wall_time_s,
            self.real_time_factor
        ));
        s
    }
}
