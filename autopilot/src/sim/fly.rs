//! Flying a mission file in one process (plant and pilot in lockstep).

use super::closed_loop::{ClosedLoop, SetupError, Tick};
use crate::commander::CommanderConfig;
use crate::config::Config;
use crate::flight::{Flight, FlightError, FlightReport, Recorder};
use mission::{Mission, MissionFile};
use qball::Vec3;
use sitl::RigidBodyState;

/// Longest time the plant keeps stepping with the motors off after the
/// mission ends, µs: a fall from 2 cm (the default motors-off height) takes
/// 64 ms, from 50 cm 0.32 s; 1 s covers every shipped landing.
pub const REST_AFTER_MOTORS_OFF_US: u64 = 1_000_000;

/// Why a flight could not be flown.
#[derive(Debug, thiserror::Error)]
pub enum FlyError {
    #[error("{0}")]
    Setup(#[from] SetupError),
    #[error("{0}")]
    Flight(#[from] FlightError),
}

/// The commander's settings of a configuration: the profile's parameter
/// defaults, as the served vehicle starts with.
pub fn commander_config(cfg: &Config) -> CommanderConfig {
    CommanderConfig::from_extra(&crate::params::ExtraParams::for_profile(cfg.profile))
}

/// Flies the Appendix B mission `file` with the configured controller;
/// `on_tick` sees every tick (for logs).
pub fn fly(
    cfg: &Config,
    file: &MissionFile,
    seed: u64,
    on_tick: impl FnMut(&Tick),
) -> Result<FlightReport, FlyError> {
    fly_mission(cfg, &Mission::Plan(file.clone()), seed, on_tick)
}

/// Flies `mission` (either form) with the configured controller; `on_tick`
/// sees every tick (for logs).
pub fn fly_mission(
    cfg: &Config,
    mission: &Mission,
    seed: u64,
    mut on_tick: impl FnMut(&Tick),
) -> Result<FlightReport, FlyError> {
    let mut sim = ClosedLoop::new(cfg, seed)?;
    let mut flight = Flight::new(mission, commander_config(cfg))?;
    let (pos_m, rot) = flight.start_pose();
    sim.start_at(
        RigidBodyState {
            pos_m,
            vel_mps: Vec3::zeros(),
            rot,
            rate_radps: Vec3::zeros(),
        },
        0.0,
    );
    let mut rec = Recorder::default();
    let mut completed = false;
    while (sim.time_us() as f64) * 1e-6 <= flight.time_limit_s {
        let t_us = sim.time_us();
        let cmd = flight.command(t_us, sim.estimate().as_ref(), sim.healthy());
        if cmd.done {
            completed = cmd.completed;
            rec.touchdown(sim.plant().state().pos_m);
            // The mission may end with the motors off just above the floor
            // (motors_off_height_m): keep stepping, motors off, until the
            // vehicle rests, so the touchdown speed is that of the real contact.
            let until_us = t_us + REST_AFTER_MOTORS_OFF_US;
            while !sim.plant().on_ground() && sim.time_us() < until_us {
                let tick = sim.tick(&cmd.setpoint, false);
                on_tick(&tick);
            }
            break;
        }
        if cmd.hold_integrators {
            sim.reset_controller();
        }
        let mut tick = if cmd.descend_blind {
            sim.tick_blind_descent()
        } else {
            sim.tick(&cmd.setpoint, cmd.motors_on)
        };
        tick.phase = Some(cmd.phase);
        on_tick(&tick);
        rec.push(
            t_us,
            cmd.phase,
            &cmd.setpoint.pos_m,
            &tick.truth.pos_m,
            &(tick.truth.rot * Vec3::z()),
        );
    }
    Ok(rec.report(
        mission.name(),
        &cfg.autopilot.controller.to_string(),
        seed,
        sim.time_us(),
        completed,
        flight.landing_point_m(),
        sim.plant().last_touchdown_speed_mps(),
        sim.recovery_ticks(),
    ))
}
