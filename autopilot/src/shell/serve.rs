//! `autopilot sitl`'s driver: the commander flown by ground stations.
//!
//! Per tick: the GCS side drains its sockets into commander requests and
//! protocol steps, the commander gives the set-point, the loop flies it, and
//! afterwards the battery drains and telemetry goes out.

use super::gcs::telemetry::Snapshot;
use super::gcs::{Gcs, Vehicle};
use super::lockstep::{Driver, DriverCommand};
use crate::battery::Battery;
use crate::commander::Commander;
use crate::config::AutopilotConfig;
use crate::control::VehicleState;
use crate::params::ParamTable;
use crate::pilot::PilotOutput;
use simlink::frames::GeoOrigin;

/// The ground-station-driven vehicle.
pub struct ServeDriver {
    pub commander: Commander,
    pub gcs: Gcs,
    pub params: ParamTable,
    pub battery: Battery,
    pub origin: GeoOrigin,
    pub rotor_max_n: f64,
    new_config: Option<AutopilotConfig>,
    healthy: bool,
    est: Option<VehicleState>,
    last_t_us: Option<u64>,
}

impl ServeDriver {
    pub fn new(commander: Commander, gcs: Gcs, params: ParamTable, origin: GeoOrigin) -> Self {
        let rotor_max_n = params.config().sim.vehicle.rotor_max_n;
        Self {
            commander,
            gcs,
            params,
            battery: Battery::default(),
            origin,
            rotor_max_n,
            new_config: None,
            healthy: false,
            est: None,
            last_t_us: None,
        }
    }
}

impl Driver for ServeDriver {
    fn command(&mut self, t_us: u64, est: Option<&VehicleState>, healthy: bool) -> DriverCommand {
        self.healthy = healthy;
        self.est = est.copied();
        let mut v = Vehicle {
            t_us,
            commander: &mut self.commander,
            params: &mut self.params,
            new_config: &mut self.new_config,
            healthy,
            est,
        };
        self.gcs.handle_incoming(&mut v);
        self.commander.set_health(healthy, self.battery.remaining());
        let out = self.commander.update(t_us, est);
        DriverCommand {
            setpoint: out.setpoint,
            armed: out.armed,
            hold_integrators: out.hold_integrators,
            phase: f64::from(out.phase.code()),
            mode: out.mode,
            done: false,
            descend_blind: out.descend_blind,
        }
    }

    fn after_tick(&mut self, t_us: u64, cmd: &DriverCommand, out: &PilotOutput) {
        let dt_s = self
            .last_t_us
            .map_or(0.0, |p| t_us.saturating_sub(p) as f64 * 1e-6);
        self.last_t_us = Some(t_us);
        let forces = if cmd.armed { out.rotor_cmd_n } else { [0.0; 4] };
        // SIM_BAT_DRAIN: the simulated pack drains that many times faster.
        let drain = self.params.extra().battery_drain_mult;
        self.battery.step(dt_s * drain, &forces);
        let cout = self.commander.last_output();
        let events = self.commander.take_events();
        let mission = self.commander.mission();
        let snap = Snapshot {
            t_us,
            est: self.est.as_ref(),
            healthy: self.healthy,
            out: &cout,
            rotor_cmd_n: forces,
            rotor_max_n: self.rotor_max_n,
            battery: &self.battery,
            home_m: self.commander.home_m(),
            home_yaw_rad: self.commander.home_yaw_rad(),
            origin: &self.origin,
            mission_seq: self.commander.mission_current_item(),
            mission_total: mission.item_count,
            mission_state: self.commander.mission_state(),
            mission_id: self.gcs.mission_opaque_id(),
            sim_link_ok: true,
            crashed: self.commander.crashed(),
            rx_bad: self.gcs.links().counters().rx_bad,
            rx_unsigned: self.gcs.unsigned_rejected(),
            orbit: self.commander.orbit().copied(),
        };
        self.gcs.send_outgoing(&snap, events);
    }

    fn take_config(&mut self) -> Option<AutopilotConfig> {
        self.new_config.take()
    }
}

/// `autopilot fly`'s ground-station presence: a heartbeat per second of
/// simulation time to the configured UDP peers, so a ground station can watch
/// a scripted flight (it takes no commands: the mission file is in charge).
/// The sockets are the I/O thread's, as `autopilot sitl`'s are (gcs/io.rs).
pub struct Monitor {
    links: super::gcs::io::LinkPort,
    next_us: u64,
    sink: Vec<super::gcs::links::Incoming>,
}

impl Monitor {
    pub fn open(specs: &[super::gcs::links::LinkSpec], system_id: u8) -> std::io::Result<Self> {
        Ok(Self {
            links: super::gcs::io::LinkPort::open(specs, None, system_id, 1, None, None, None)?,
            next_us: 0,
            sink: Vec::new(),
        })
    }

    pub fn tick(&mut self, t_us: u64, cmd: &DriverCommand) {
        if t_us < self.next_us {
            return;
        }
        self.next_us = t_us + 1_000_000;
        // What ground stations sent is dropped unread (it makes them peers).
        self.sink.clear();
        self.links.poll(&mut self.sink);
        let msg = super::gcs::telemetry::heartbeat_of(cmd.mode, cmd.armed, cmd.armed);
        self.links.broadcast(msg);
        self.links.wake();
    }
}
