//! The ground-station side of the vehicle: links, routing, commands, off-board
//! set-points, parameters, missions and telemetry (docs/mavlink.md).
//!
//! The sockets are the GCS I/O thread's (`io.rs`). [`Gcs::handle_incoming`]
//! runs once per control tick before the commander updates: it takes the
//! messages that thread queued and turns each one into a commander
//! request, a parameter or mission protocol step, or a direct answer (PING,
//! TIMESYNC, REQUEST_MESSAGE). [`Gcs::send_outgoing`] runs after the control
//! update: commander events become STATUSTEXT / MISSION_ITEM_REACHED /
//! MISSION_CURRENT, and the telemetry streams that are due are sent. Both run
//! on simulation time; the only wall clock here times the mission protocol's
//! retries (a link property).

// Ground stations still send the superseded messages (PING, SET_MODE,
// MISSION_ITEM, MISSION_REQUEST, MISSION_SET_CURRENT): they must be answered.
#![allow(deprecated)]

pub mod ardupilot;
pub mod commands;
pub mod fuzz;
pub mod io;
pub mod links;
pub mod mission_frames;
pub mod mission_proto;
pub mod param_proto;
pub mod plans;
pub mod telemetry;
pub mod tlog;

use self::io::LinkPort;
use self::links::{Decoded, Incoming, LinkSpec, PeerId};
use self::param_proto::{Ids, ParamEvent, ParamProtocol, Reply, TextIds, ALL_PEERS};
use self::telemetry::{Schedule, Snapshot};
use crate::commander::{Commander, CommanderConfig, Event, Severity};
use crate::config::AutopilotConfig;
use crate::control::VehicleState;
use crate::params::ParamTable;
use mavlink::dialects::common::*;
use mavlink::{MavHeader, MessageData};
use std::collections::HashMap;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Where the ground-station side listens and logs.
pub struct GcsSetup<'a> {
    pub links: Vec<LinkSpec>,
    pub tcp_port: Option<u16>,
    pub system_id: u8,
    /// The flight's log folder: `gcs.tlog` and `events.log` go there (None:
    /// no logs, for the fuzz target).
    pub log_dir: Option<&'a Path>,
    /// PREFLIGHT_STORAGE reads and writes this file.
    pub param_file: PathBuf,
    pub origin: simlink::frames::GeoOrigin,
    /// MAV_RATE_MULT at start.
    pub rate_mult: f64,
    /// MAVLink 2 signing: the key and the file it came from (SETUP_SIGNING
    /// writes a new key there).
    pub signing: Option<([u8; 32], PathBuf)>,
}

/// What the vehicle is, for one tick of message handling.
pub struct Vehicle<'a> {
    pub t_us: u64,
    pub commander: &'a mut Commander,
    pub params: &'a mut ParamTable,
    /// Set when a parameter changed the autopilot configuration.
    pub new_config: &'a mut Option<AutopilotConfig>,
    pub healthy: bool,
    pub est: Option<&'a VehicleState>,
}

/// Most mission items stored (MAV_MISSION_NO_SPACE beyond): a lab mission is
/// tens of items; the cap bounds what a rogue upload can allocate.
pub const MISSION_CAPACITY: u16 = 256;

/// Parameters a ground station may change only while disarmed: they rebuild
/// the controller (its states start at zero), which in flight is a bump.
const DISARMED_ONLY: &[&str] = &["CTRL_TYPE"];

/// The ground-station side; see the module docs.
pub struct Gcs {
    links: LinkPort,
    ids: Ids,
    origin: simlink::frames::GeoOrigin,
    params: ParamProtocol,
    missions: mission_proto::MissionProtocol,
    /// FENCE and RALLY stores (px4-sitl; `plans`).
    plans: plans::Plans,
    schedules: HashMap<PeerId, Schedule>,
    /// MAV_RATE_MULT: new peers' schedules start from the defaults times this.
    rate_mult: f64,
    text_ids: TextIds,
    replies: Vec<Reply>,
    incoming: Vec<Incoming>,
    acks: commands::AckCache,
    next_heartbeat_us: u64,
    /// ORBIT_EXECUTION_STATUS goes out at 2 Hz while an orbit is flown.
    next_orbit_status_us: u64,
    param_file: PathBuf,
    signing_key_file: Option<PathBuf>,
    wall0: Instant,
    /// PX4 or ArduPilot dialect (ardupilot.rs); set after [`Gcs::open`].
    flavour: crate::flavour::Flavour,
    /// ArduPilot flavour: the ArduCopter mode selected and shown.
    copter: crate::flavour::CopterModeState,
    /// ArduPilot flavour: the last GUIDED position target flown (world, m)
    /// and its heading's bits (a new heading at the same point is a new target).
    guided_last: Option<([f64; 3], u64)>,
}

fn severity(s: Severity) -> MavSeverity {
    match s {
        Severity::Critical => MavSeverity::MAV_SEVERITY_CRITICAL,
        Severity::Warning => MavSeverity::MAV_SEVERITY_WARNING,
        Severity::Notice => MavSeverity::MAV_SEVERITY_NOTICE,
        Severity::Info => MavSeverity::MAV_SEVERITY_INFO,
    }
}

impl Gcs {
    /// Opens the links; a link that cannot open is an error naming it.
    pub fn open(setup: &GcsSetup) -> std::io::Result<Self> {
        let ids = Ids {
            system: setup.system_id,
            component: 1,
        };
        let tlog = setup.log_dir.and_then(|d| tlog::Tlog::create(d).ok());
        let events = setup
            .log_dir
            .and_then(|d| std::fs::File::create(d.join("events.log")).ok());
        let links = LinkPort::open(
            &setup.links,
            setup.tcp_port,
            ids.system,
            ids.component,
            setup.signing.as_ref().map(|(k, _)| *k),
            tlog,
            events,
        )?;
        Ok(Self {
            links,
            ids,
            origin: setup.origin,
            params: ParamProtocol::new(ids),
            missions: mission_proto::MissionProtocol::new(ids, MISSION_CAPACITY),
            plans: plans::Plans::new(ids),
            schedules: HashMap::new(),
            rate_mult: setup.rate_mult,
            text_ids: TextIds::new(0xc000, 0xffff),
            replies: Vec::new(),
            incoming: Vec::new(),
            acks: commands::AckCache::default(),
            next_heartbeat_us: 0,
            next_orbit_status_us: 0,
            param_file: setup.param_file.clone(),
            signing_key_file: setup.signing.as_ref().map(|(_, p)| p.clone()),
            wall0: Instant::now(),
            flavour: crate::flavour::Flavour::Px4,
            copter: Default::default(),
            guided_last: None,
        })
    }

    /// Speak the PX4 (default) or the ArduPilot dialect (docs/mavlink.md
    /// "Flavours").
    pub fn set_flavour(&mut self, flavour: crate::flavour::Flavour) {
        self.flavour = flavour;
    }

    fn ardupilot(&self) -> bool {
        self.flavour == crate::flavour::Flavour::Ardupilot
    }

    /// The links (their counters; tests read the bound ports).
    pub fn links(&self) -> &LinkPort {
        &self.links
    }

    fn wall_ms(&self) -> u64 {
        self.wall0.elapsed().as_millis() as u64
    }

    /// Appends a line to `events.log` (sim time first).
    /// Each line is flushed at once: events are rare, and a crash must not lose
    /// the reason it happened.
    pub fn log_event(&mut self, t_us: u64, text: &str) {
        self.links
            .log_event(format!("{:.3} {text}", t_us as f64 * 1e-6));
    }

    fn text_to(&mut self, peer: usize, sev: MavSeverity, text: &str) {
        param_proto::push_statustext(&mut self.replies, peer, sev, text, &mut self.text_ids);
    }

    /// Takes the queued messages and handles every one (module docs).
    pub fn handle_incoming(&mut self, v: &mut Vehicle) {
        let mut incoming = std::mem::take(&mut self.incoming);
        incoming.clear();
        self.links.poll(&mut incoming);
        for m in &incoming {
            self.schedule(m.peer);
            self.dispatch(m, v);
        }
        self.incoming = incoming;
        self.params.poll(v.params, &mut self.replies);
        let now = self.wall_ms();
        self.missions.poll(now, &mut self.replies);
        self.poll_plans(now);
        self.log_plan_refusals(v.t_us);
        self.flush_replies();
    }

    /// One datagram's bytes from `peer`, handled as [`Gcs::handle_incoming`]
    /// handles what the sockets bring (the fuzz target's entry).
    pub fn handle_bytes(&mut self, peer: PeerId, bytes: &[u8], v: &mut Vehicle) {
        let mut incoming = std::mem::take(&mut self.incoming);
        incoming.clear();
        self.links.ingest_datagram(peer, bytes, &mut incoming);
        for m in &incoming {
            self.schedule(m.peer);
            self.dispatch(m, v);
        }
        self.incoming = incoming;
        self.params.poll(v.params, &mut self.replies);
        let now = self.wall_ms();
        self.missions.poll(now, &mut self.replies);
        self.poll_plans(now);
        self.log_plan_refusals(v.t_us);
        self.flush_replies();
    }

    /// One decoded message from `peer` (the structured fuzz entry: every
    /// handler reached without having to hit a CRC).
    pub fn handle_message(
        &mut self,
        peer: PeerId,
        header: MavHeader,
        msg: Decoded,
        v: &mut Vehicle,
    ) {
        let m = Incoming { peer, header, msg };
        self.schedule(peer);
        self.dispatch(&m, v);
        self.params.poll(v.params, &mut self.replies);
        self.log_plan_refusals(v.t_us);
        self.flush_replies();
    }

    fn for_us(&self, system: u8, component: u8) -> bool {
        (system == 0 || system == self.ids.system)
            && (component == 0 || component == self.ids.component)
    }

    fn dispatch(&mut self, m: &Incoming, v: &mut Vehicle) {
        let msg = match &m.msg {
            Decoded::Msg(msg) => &**msg,
            Decoded::Raw { msg_id, payload } => {
                // A command or mission item the dialect cannot decode is still
                // answered (UNSUPPORTED), so the sender does not wait in vain.
                if let Some(cmd) = commands::CommandIn::from_raw(*msg_id, payload) {
                    if self.for_us(cmd.target_system, cmd.target_component) {
                        self.command(m, &cmd, v);
                    }
                } else if matches!(*msg_id, 39 | 73) {
                    self.missions
                        .undecodable_item(m.peer, &m.header, &mut self.replies);
                }
                return;
            }
        };
        match msg {
            MavMessage::HEARTBEAT(h) if h.mavtype == MavType::MAV_TYPE_GCS => {
                v.commander.gcs_heartbeat(v.t_us);
            }
            MavMessage::COMMAND_LONG(c) => {
                let cmd = commands::CommandIn::from_long(c);
                if self.for_us(cmd.target_system, cmd.target_component) {
                    self.command(m, &cmd, v);
                }
            }
            MavMessage::COMMAND_INT(c) => {
                let cmd = commands::CommandIn::from_int(c);
                if self.for_us(cmd.target_system, cmd.target_component) {
                    self.command(m, &cmd, v);
                }
            }
            MavMessage::SET_MODE(s) if s.target_system == self.ids.system => {
                // Legacy mode change (no acknowledgement in the protocol).
                let cmd = if self.ardupilot() {
                    ardupilot::set_mode_command(s)
                } else {
                    commands::CommandIn::set_mode(s)
                };
                self.command(m, &cmd, v);
            }
            MavMessage::SET_POSITION_TARGET_LOCAL_NED(s)
                if self.ardupilot() && self.for_us(s.target_system, s.target_component) =>
            {
                ardupilot::setpoint_local(self, m, s, v);
            }
            MavMessage::SET_POSITION_TARGET_GLOBAL_INT(s)
                if self.ardupilot() && self.for_us(s.target_system, s.target_component) =>
            {
                ardupilot::setpoint_global(self, m, s, v);
            }
            MavMessage::MISSION_ITEM_INT(i)
                if self.ardupilot() && i.current == 2 && self.for_us(i.target_system, 0) =>
            {
                ardupilot::guided_item(self, m, i, v);
            }
            MavMessage::MISSION_ITEM(i)
                if self.ardupilot() && i.current == 2 && self.for_us(i.target_system, 0) =>
            {
                let item = mission_frames::item_int_from_legacy(i);
                ardupilot::guided_item(self, m, &item, v);
            }
            MavMessage::SET_POSITION_TARGET_LOCAL_NED(s)
                if self.for_us(s.target_system, s.target_component) =>
            {
                match commands::offboard_target(s, v.est) {
                    Ok(target) => v.commander.offboard_setpoint(v.t_us, target),
                    Err(why) => {
                        if self.acks.warn_once(m.peer, 82) {
                            self.text_to(m.peer, MavSeverity::MAV_SEVERITY_WARNING, &why);
                        }
                    }
                }
            }
            MavMessage::PARAM_SET(p) if self.ids.is_for_us(p.target_system) => {
                let name = p.param_id.to_str().unwrap_or("").trim_end_matches('\0');
                if v.commander.armed() && DISARMED_ONLY.contains(&name) {
                    self.refuse_param(
                        m.peer,
                        name,
                        v.params,
                        "disarm first: it rebuilds the controller",
                    );
                    return;
                }
                self.param_message(m.peer, msg, v);
            }
            MavMessage::PARAM_REQUEST_LIST(_) | MavMessage::PARAM_REQUEST_READ(_) => {
                self.param_message(m.peer, msg, v);
            }
            MavMessage::MISSION_COUNT(_)
            | MavMessage::MISSION_ITEM_INT(_)
            | MavMessage::MISSION_ITEM(_)
            | MavMessage::MISSION_REQUEST_LIST(_)
            | MavMessage::MISSION_REQUEST_INT(_)
            | MavMessage::MISSION_REQUEST(_)
            | MavMessage::MISSION_ACK(_)
            | MavMessage::MISSION_CLEAR_ALL(_)
            | MavMessage::MISSION_SET_CURRENT(_) => self.mission_message(m, msg, v),
            // A request has target 0/0; an answer to one of ours is ignored.
            MavMessage::PING(p) if p.target_system == 0 && p.target_component == 0 => {
                self.replies.push(Reply {
                    peer: m.peer,
                    msg: MavMessage::PING(PING_DATA {
                        time_usec: p.time_usec,
                        seq: p.seq,
                        target_system: m.header.system_id as u8,
                        target_component: m.header.component_id,
                    }),
                });
            }
            MavMessage::SETUP_SIGNING(k) if self.ids.is_for_us(k.target_system) => {
                self.setup_signing(m.peer, k, v.t_us);
            }
            MavMessage::TIMESYNC(t) if t.tc1 == 0 => {
                self.replies.push(Reply {
                    peer: m.peer,
                    msg: MavMessage::TIMESYNC(TIMESYNC_DATA {
                        tc1: (v.t_us as i64).saturating_mul(1000),
                        ts1: t.ts1,
                        target_system: m.header.system_id as u8,
                        target_component: m.header.component_id,
                    }),
                });
            }
            _ => {}
        }
    }

    /// SETUP_SIGNING: only a signed one gets here while signing is on (the
    /// link admits nothing else), so the key changes only by its owner's say.
    /// A new key is written to the key file (temporary file, then rename); an
    /// all-zero key turns signing off until restart (the file is kept).
    fn setup_signing(&mut self, peer: usize, k: &SETUP_SIGNING_DATA, t_us: u64) {
        if !self.links.signing_enabled() {
            self.text_to(
                peer,
                MavSeverity::MAV_SEVERITY_WARNING,
                "SETUP_SIGNING refused: signing is off (start with --signing-key FILE)",
            );
            return;
        }
        if k.secret_key.iter().all(|&b| b == 0) {
            self.links.set_signing_key(None);
            self.log_event(t_us, "SIGNING turned off by SETUP_SIGNING");
            self.text_to(peer, MavSeverity::MAV_SEVERITY_NOTICE, "Signing off");
            return;
        }
        let saved = match &self.signing_key_file {
            Some(path) => write_key_file(path, &k.secret_key),
            None => Ok(()),
        };
        self.links.set_signing_key(Some(k.secret_key));
        match saved {
            Ok(()) => self.log_event(t_us, "SIGNING key changed by SETUP_SIGNING"),
            Err(e) => {
                let text = format!("Signing key changed, but not saved: {e}");
                self.log_event(t_us, &text);
                self.text_to(peer, MavSeverity::MAV_SEVERITY_WARNING, &text);
            }
        }
    }

    /// Frames dropped by the signing policy so far.
    pub fn unsigned_rejected(&self) -> u64 {
        self.links.counters().rx_unsigned
    }

    fn refuse_param(&mut self, peer: usize, name: &str, table: &ParamTable, why: &str) {
        if let Some((index, value)) = table.get(name) {
            if let Some((def, _)) = table.get_index(index) {
                self.replies.push(Reply {
                    peer,
                    msg: param_proto::param_value(table, index, def, value),
                });
            }
        }
        let text = format!("{name}: {why}");
        self.text_to(peer, MavSeverity::MAV_SEVERITY_WARNING, &text);
    }

    fn param_message(&mut self, peer: usize, msg: &MavMessage, v: &mut Vehicle) {
        match self.params.handle(peer, msg, v.params, &mut self.replies) {
            Some(ParamEvent::Changed { name, old, new }) => {
                *v.new_config = Some(v.params.config().autopilot.clone());
                v.commander
                    .set_config(CommanderConfig::from_extra(v.params.extra()));
                self.log_event(
                    v.t_us,
                    &format!("PARAM {name} {old} -> {new} (peer {peer})"),
                );
            }
            Some(ParamEvent::Refused { reason }) => {
                self.log_event(
                    v.t_us,
                    &format!("PARAM_SET refused: {reason} (peer {peer})"),
                );
            }
            None => {}
        }
    }

    fn mission_message(&mut self, m: &Incoming, msg: &MavMessage, v: &mut Vehicle) {
        // px4-sitl: FENCE and RALLY have their own stores (`plans`); a
        // CLEAR_ALL of every type empties them too (the mission store answers).
        if v.commander.config().profile == crate::profile::Profile::Px4Sitl {
            match plans::plan_type(msg) {
                Some(
                    k @ (MavMissionType::MAV_MISSION_TYPE_FENCE
                    | MavMissionType::MAV_MISSION_TYPE_RALLY),
                ) => {
                    self.plan_message(m, msg, k, v);
                    return;
                }
                Some(MavMissionType::MAV_MISSION_TYPE_ALL)
                    if matches!(msg, MavMessage::MISSION_CLEAR_ALL(_)) =>
                {
                    self.plan_message(m, msg, MavMissionType::MAV_MISSION_TYPE_ALL, v);
                }
                _ => {}
            }
        }
        let now = self.wall_ms();
        let frames = mission_frames::FrameRef {
            origin: self.origin,
            home_z_m: v.commander.home_m().z,
        };
        let home = v.commander.home_m();
        let extra = *v.params.extra();
        let running = v.commander.mission_running();
        let fence = v.commander.fence();
        // ArduPilot: seq 0 is home, sent on download and skipped on upload.
        let ardupilot = self.ardupilot();
        self.missions
            .set_home_item(ardupilot.then(|| ardupilot::home_item(self, v)));
        let zones = v.commander.geofence_zones().clone();
        let mut converted: Option<crate::commander::MissionPlan> = None;
        let mut validate =
            |list: &[MISSION_ITEM_INT_DATA]| -> Result<(), (MavMissionResult, String)> {
                if running {
                    return Err((
                        MavMissionResult::MAV_MISSION_DENIED,
                        "Mission running: switch to LOITER before changing it".into(),
                    ));
                }
                // ArduPilot: row 0 is home, item k is row k + 1 (refusals
                // name the row).
                let (items, first) = if ardupilot {
                    (ardupilot::items_after_home(list, &frames)?, 1)
                } else {
                    (mission_frames::items_from_wire(list, &frames)?, 0)
                };
                let ctx = mission::items::ItemContext {
                    home_m: home.into(),
                    takeoff_alt_m: extra.takeoff_alt_m,
                    cruise_speed_mps: extra.cruise_speed_mps,
                    max_items: usize::from(MISSION_CAPACITY),
                };
                let c = mission::items::to_sequence(&items, &ctx)
                    .map_err(|e| {
                        if ardupilot {
                            ardupilot::row_error(e)
                        } else {
                            e
                        }
                    })
                    .map_err(|e| (mission_frames::mission_result(&e), e.to_string()))?;
                // Every point it would fly inside the geofence, up front.
                fence.check_sequence(&c.sequence).map_err(|(leg, why)| {
                    let item = c.leg_items.get(leg).copied().unwrap_or(0) + first;
                    (
                        MavMissionResult::MAV_MISSION_DENIED,
                        format!("item {item}: outside the geofence: {why}"),
                    )
                })?;
                zones
                    .check_sequence(home, &c.sequence)
                    .map_err(|(leg, why)| {
                        let item = c.leg_items.get(leg).copied().unwrap_or(0) + first;
                        (
                            MavMissionResult::MAV_MISSION_DENIED,
                            format!("item {item}: outside the uploaded geofence: {why}"),
                        )
                    })?;
                converted = Some(crate::commander::MissionPlan {
                    sequence: c.sequence,
                    leg_items: c.leg_items.iter().map(|i| i + first).collect(),
                    item_count: list.len() as u16,
                });
                Ok(())
            };
        let event = self.missions.handle(
            m.peer,
            &m.header,
            msg,
            now,
            &mut validate,
            &mut self.replies,
        );
        self.log_plan_refusals(v.t_us);
        use mission_proto::MissionEvent;
        match event {
            Some(MissionEvent::Uploaded { .. }) => {
                let plan = converted.take().unwrap_or_default();
                let n = plan.item_count;
                match v.commander.set_mission(plan) {
                    Ok(()) => {
                        // The protocol restarts its current item at 0; the
                        // commander's (the first flown item) is the truth.
                        self.missions
                            .set_current(v.commander.mission_current_item());
                        self.log_event(v.t_us, &format!("MISSION uploaded, {n} items"))
                    }
                    Err(e) => self.log_event(v.t_us, &format!("MISSION refused: {}", e.text())),
                }
            }
            Some(MissionEvent::Cleared) => {
                let _ = v.commander.set_mission(Default::default());
                self.log_event(v.t_us, "MISSION cleared");
            }
            Some(MissionEvent::SetCurrent(seq)) => {
                if let Err(e) = v.commander.set_mission_current(seq) {
                    self.text_to(m.peer, MavSeverity::MAV_SEVERITY_WARNING, e.text());
                }
            }
            None => {}
        }
    }

    fn command(&mut self, m: &Incoming, cmd: &commands::CommandIn, v: &mut Vehicle) {
        let key = commands::AckKey::new(m.peer, &m.header, cmd);
        if cmd.confirmation > 0 {
            if let Some(result) = self.acks.get(&key, v.t_us) {
                // A retry of a command already executed: the same answer again.
                self.ack(m, cmd, result);
                return;
            }
        }
        let (result, text) = commands::execute(self, m.peer, cmd, v);
        // The reason goes out once per second per (peer, command) at most: a
        // client hammering a refused command gets every ACK, but not a
        // STATUSTEXT (and a log line) each time (no amplification).
        if let Some(t) = text {
            if self.acks.text_due(m.peer, cmd.command, &t, v.t_us) {
                self.text_to(m.peer, MavSeverity::MAV_SEVERITY_WARNING, &t);
                let what = if result == MavResult::MAV_RESULT_ACCEPTED {
                    "accepted"
                } else {
                    "refused"
                };
                self.log_event(v.t_us, &format!("COMMAND {} {what}: {t}", cmd.command));
            }
        }
        self.acks.put(key, result, v.t_us);
        if cmd.wants_ack {
            self.ack(m, cmd, result);
        }
        self.after_command(m, cmd, result, v);
    }

    fn ack(&mut self, m: &Incoming, cmd: &commands::CommandIn, result: MavResult) {
        let msg = commands::ack_message(cmd, result, &m.header);
        if cmd.cmd.is_none() {
            // Replies go out in order: flush what is queued, then this one.
            self.flush_replies();
            if let MavMessage::COMMAND_ACK(a) = &msg {
                self.links.send_ack_for_unknown(m.peer, a, cmd.command);
            }
            return;
        }
        self.replies.push(Reply { peer: m.peer, msg });
    }

    /// REQUEST_MESSAGE and friends answer after their ACK (the spec's order).
    fn after_command(
        &mut self,
        m: &Incoming,
        cmd: &commands::CommandIn,
        result: MavResult,
        v: &mut Vehicle,
    ) {
        if result != MavResult::MAV_RESULT_ACCEPTED {
            return;
        }
        for id in commands::requested_messages(cmd, self.flavour) {
            match id {
                commands::Requested::Message(id) => {
                    if let Some(msg) = self.build_now(id, v) {
                        self.replies.push(Reply { peer: m.peer, msg });
                    }
                }
                commands::Requested::Mode(index) => {
                    if let Some(msg) = telemetry::available_mode(self.flavour, index) {
                        self.replies.push(Reply { peer: m.peer, msg });
                    }
                }
                commands::Requested::Interval(id) => {
                    let us = self
                        .schedules
                        .get(&m.peer)
                        .and_then(|s| s.interval_us(id))
                        // MESSAGE_INTERVAL: 0 = not available, −1 = disabled.
                        .map_or(0, |u| if u == 0 { -1 } else { u as i32 });
                    self.replies.push(Reply {
                        peer: m.peer,
                        msg: MavMessage::MESSAGE_INTERVAL(MESSAGE_INTERVAL_DATA {
                            interval_us: us,
                            message_id: id as u16,
                        }),
                    });
                }
            }
        }
    }

    /// A message built from the vehicle's state outside the telemetry tick
    /// (REQUEST_MESSAGE): the commander's last output stands for this tick's.
    fn build_now(&self, id: u32, v: &Vehicle) -> Option<MavMessage> {
        let out = v.commander.last_output();
        let battery = crate::battery::Battery::default();
        let snap = Snapshot {
            t_us: v.t_us,
            est: v.est,
            healthy: v.healthy,
            out: &out,
            rotor_cmd_n: [0.0; 4],
            rotor_max_n: 1.0,
            battery: &battery,
            home_m: v.commander.home_m(),
            home_yaw_rad: v.commander.home_yaw_rad(),
            origin: &self.origin,
            mission_seq: v.commander.mission_current_item(),
            mission_total: v.commander.mission().item_count,
            mission_state: v.commander.mission_state(),
            mission_id: self.missions.opaque_id(),
            sim_link_ok: true,
            crashed: v.commander.crashed(),
            rx_bad: self.links.counters().rx_bad,
            rx_unsigned: self.links.counters().rx_unsigned,
            orbit: v.commander.orbit().copied(),
        };
        telemetry::build(id, &snap, self.ids.system)
    }

    /// `peer`'s stream schedule (new peers start from MAV_RATE_MULT × defaults).
    fn schedule(&mut self, peer: PeerId) -> &mut Schedule {
        let mult = self.rate_mult;
        self.schedules
            .entry(peer)
            .or_insert_with(|| Schedule::with_rate_mult(mult))
    }

    /// Set the message interval of `id` for `peer`.
    pub fn set_interval(&mut self, peer: PeerId, id: u32, interval_us: f64) -> bool {
        self.schedule(peer).set_interval(id, interval_us)
    }

    /// MISSION_CURRENT.mission_id: the stored plan's id.
    pub fn mission_opaque_id(&self) -> u32 {
        self.missions.opaque_id()
    }

    pub fn param_file(&self) -> &Path {
        &self.param_file
    }

    /// Commander events and due telemetry (module docs).
    pub fn send_outgoing(&mut self, snap: &Snapshot, events: Vec<Event>) {
        for e in events {
            match e {
                Event::Text(sev, text) => {
                    self.log_event(snap.t_us, &text);
                    param_proto::push_statustext(
                        &mut self.replies,
                        ALL_PEERS,
                        severity(sev),
                        &text,
                        &mut self.text_ids,
                    );
                }
                Event::ItemReached(seq) => {
                    self.log_event(snap.t_us, &format!("MISSION item {seq} reached"));
                    self.replies.push(Reply {
                        peer: ALL_PEERS,
                        msg: MavMessage::MISSION_ITEM_REACHED(MISSION_ITEM_REACHED_DATA { seq }),
                    });
                }
                Event::MissionCurrent(seq) => {
                    self.missions.set_current(seq);
                    if let Some(msg) =
                        telemetry::build(MISSION_CURRENT_DATA::ID, snap, self.ids.system)
                    {
                        self.replies.push(Reply {
                            peer: ALL_PEERS,
                            msg,
                        });
                    }
                }
            }
        }
        if self.ardupilot() {
            self.copter.observe(snap.out.mode);
        }
        if snap.t_us >= self.next_heartbeat_us {
            self.next_heartbeat_us = snap.t_us + 1_000_000;
            self.replies.push(Reply {
                peer: ALL_PEERS,
                msg: telemetry::heartbeat(snap),
            });
        }
        if snap.orbit.is_some() && snap.t_us >= self.next_orbit_status_us {
            self.next_orbit_status_us = snap.t_us + 500_000;
            if let Some(msg) = telemetry::orbit_status(snap) {
                self.replies.push(Reply {
                    peer: ALL_PEERS,
                    msg,
                });
            }
        }
        // Telemetry per peer: a message due on several peers is built once.
        let mut due: Vec<(PeerId, u32)> = Vec::new();
        let mut ids = Vec::new();
        for p in self.links.peer_ids() {
            ids.clear();
            self.schedule(p).due(snap.t_us, &mut ids);
            due.extend(ids.iter().map(|&id| (p, id)));
        }
        due.sort_by_key(|&(p, id)| (id, p));
        let mut built: Option<(u32, Option<MavMessage>)> = None;
        for (p, id) in due {
            if built.as_ref().is_none_or(|(b, _)| *b != id) {
                built = Some((id, telemetry::build(id, snap, self.ids.system)));
            }
            if let Some((_, Some(msg))) = &built {
                self.replies.push(Reply {
                    peer: p,
                    msg: msg.clone(),
                });
            }
        }
        self.flush_replies();
        // The tick's one wake-up of the I/O thread, for everything this tick
        // queued (handle_incoming's answers too).
        self.links.wake();
    }

    fn flush_replies(&mut self) {
        let mut replies = std::mem::take(&mut self.replies);
        if self.ardupilot() {
            for r in &mut replies {
                ardupilot::dress(&mut r.msg, &self.copter);
            }
        }
        // Queued for the I/O thread, which encodes, signs, sends and logs
        // them (io.rs).
        for r in replies.drain(..) {
            if r.peer == ALL_PEERS {
                self.links.broadcast(r.msg);
            } else {
                self.links.send(r.peer, r.msg);
            }
        }
        self.replies = replies;
    }

    /// Flushes the logs (at exit; `events.log` is flushed per line anyway).
    pub fn flush(&mut self) {
        self.links.flush();
    }
}

/// Writes a key as 64 hex digits, atomically (temporary file, then rename).
fn write_key_file(path: &Path, key: &[u8; 32]) -> std::io::Result<()> {
    let hex: String = key.iter().map(|b| format!("{b:02x}")).collect();
    let tmp = path.with_extension("tmp");
    {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(hex.as_bytes())?;
        f.write_all(b"\n")?;
        f.sync_all()?;
    }
    std::fs::rename(&tmp, path)
}

impl Drop for Gcs {
    fn drop(&mut self) {
        self.flush();
    }
}
