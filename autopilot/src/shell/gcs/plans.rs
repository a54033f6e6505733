//! FENCE and RALLY plans (px4-sitl profile): the mission protocol's stores for
//! mission types 1 and 2 (`MissionProtocol::for_kind`), their lists converted
//! by `commander::geofence` and handed to the commander. Uploads are atomic as
//! missions are: a refused list (its item, parameter and reason in the
//! MISSION_ACK result and a STATUSTEXT, and a line in events.log) leaves the
//! stored zones as they were. On the lab profile the router never calls this
//! (FENCE and RALLY uploads stay refused).

use super::links::Incoming;
use super::mission_frames::{self, FrameRef};
use super::mission_proto::{MissionEvent, MissionProtocol};
use super::{Gcs, Vehicle};
use crate::commander::geofence::{self, GeoZones, ZoneError};
use mavlink::dialects::common::*;
use qball::Vec3;

/// Items a FENCE or RALLY store keeps.
pub const PLAN_CAPACITY: u16 = 256;

/// The plan type a mission-protocol message is about (None: no type field).
#[allow(deprecated)] // MISSION_ITEM / MISSION_REQUEST carry one too
pub fn plan_type(msg: &MavMessage) -> Option<MavMissionType> {
    Some(match msg {
        MavMessage::MISSION_COUNT(m) => m.mission_type,
        MavMessage::MISSION_ITEM_INT(m) => m.mission_type,
        MavMessage::MISSION_ITEM(m) => m.mission_type,
        MavMessage::MISSION_REQUEST_LIST(m) => m.mission_type,
        MavMessage::MISSION_REQUEST_INT(m) => m.mission_type,
        MavMessage::MISSION_REQUEST(m) => m.mission_type,
        MavMessage::MISSION_ACK(m) => m.mission_type,
        MavMessage::MISSION_CLEAR_ALL(m) => m.mission_type,
        _ => return None,
    })
}

fn result_of(e: &ZoneError) -> MavMissionResult {
    use MavMissionResult::*;
    match e.param {
        0 => MAV_MISSION_UNSUPPORTED,
        1 => MAV_MISSION_INVALID_PARAM1,
        2 => MAV_MISSION_INVALID_PARAM2,
        3 => MAV_MISSION_INVALID_PARAM3,
        4 => MAV_MISSION_INVALID_PARAM4,
        5 => MAV_MISSION_INVALID_PARAM5_X,
        6 => MAV_MISSION_INVALID_PARAM6_Y,
        7 => MAV_MISSION_INVALID_PARAM7,
        _ => MAV_MISSION_INVALID_SEQUENCE,
    }
}

/// What a FENCE or RALLY list became.
enum Converted {
    Fence(GeoZones, Vec<String>),
    Rally(Vec<Vec3>),
}

/// The two stores.
#[derive(Debug, Clone)]
pub struct Plans {
    pub fence: MissionProtocol,
    pub rally: MissionProtocol,
}

impl Plans {
    pub fn new(ids: super::param_proto::Ids) -> Self {
        Self {
            fence: MissionProtocol::for_kind(
                ids,
                PLAN_CAPACITY,
                MavMissionType::MAV_MISSION_TYPE_FENCE,
            ),
            rally: MissionProtocol::for_kind(
                ids,
                PLAN_CAPACITY,
                MavMissionType::MAV_MISSION_TYPE_RALLY,
            ),
        }
    }
}

impl Gcs {
    /// A FENCE or RALLY message (`kind`), or, with `kind` ALL, a
    /// MISSION_CLEAR_ALL of every type (answered by the mission store: this
    /// only empties ours, silently).
    pub(super) fn plan_message(
        &mut self,
        m: &Incoming,
        msg: &MavMessage,
        kind: MavMissionType,
        v: &mut Vehicle,
    ) {
        let now = self.wall_ms();
        let frames = FrameRef {
            origin: self.origin,
            home_z_m: v.commander.home_m().z,
        };
        let kinds: &[MavMissionType] = match kind {
            MavMissionType::MAV_MISSION_TYPE_ALL => &[
                MavMissionType::MAV_MISSION_TYPE_FENCE,
                MavMissionType::MAV_MISSION_TYPE_RALLY,
            ],
            _ => std::slice::from_ref(&kind),
        };
        for &k in kinds {
            let fence = k == MavMissionType::MAV_MISSION_TYPE_FENCE;
            let name = if fence { "FENCE" } else { "RALLY" };
            let mut converted: Option<Converted> = None;
            let mut validate =
                |list: &[MISSION_ITEM_INT_DATA]| -> Result<(), (MavMissionResult, String)> {
                    (|| {
                        let items = mission_frames::items_from_wire(list, &frames)?;
                        let c = if fence {
                            let (z, notes) = GeoZones::from_items(&items)
                                .map_err(|e| (result_of(&e), e.text))?;
                            Converted::Fence(z, notes)
                        } else {
                            Converted::Rally(
                                geofence::rally_from_items(&items)
                                    .map_err(|e| (result_of(&e), e.text))?,
                            )
                        };
                        converted = Some(c);
                        Ok(())
                    })()
                };
            let mut scratch = Vec::new();
            let out = if kind == MavMissionType::MAV_MISSION_TYPE_ALL {
                &mut scratch
            } else {
                &mut self.replies
            };
            let store = if fence {
                &mut self.plans.fence
            } else {
                &mut self.plans.rally
            };
            let event = store.handle(m.peer, &m.header, msg, now, &mut validate, out);
            match (event, converted) {
                (Some(MissionEvent::Uploaded { count, .. }), Some(Converted::Fence(z, notes))) => {
                    let t = format!(
                        "Geofence: {} inclusion, {} exclusion zones from {count} items",
                        z.inclusion.len(),
                        z.exclusion.len()
                    );
                    v.commander.set_geofence(z);
                    self.text_to(m.peer, MavSeverity::MAV_SEVERITY_INFO, &t);
                    self.log_event(v.t_us, &format!("FENCE uploaded: {t}"));
                    for n in notes {
                        self.text_to(m.peer, MavSeverity::MAV_SEVERITY_INFO, &n);
                        self.log_event(v.t_us, &format!("FENCE {n}"));
                    }
                }
                (Some(MissionEvent::Uploaded { count, .. }), Some(Converted::Rally(r))) => {
                    v.commander.set_rally_points(r);
                    self.log_event(v.t_us, &format!("RALLY uploaded, {count} points"));
                }
                (Some(MissionEvent::Cleared), _) => {
                    if fence {
                        v.commander.set_geofence(GeoZones::default());
                    } else {
                        v.commander.set_rally_points(Vec::new());
                    }
                    self.log_event(v.t_us, &format!("{name} cleared"));
                }
                _ => {}
            }
        }
    }

    /// Every refusal the three plan stores sent (as STATUSTEXT) into events.log.
    pub(super) fn log_plan_refusals(&mut self, t_us: u64) {
        for (name, lines) in [
            ("MISSION", self.missions.take_log()),
            ("FENCE", self.plans.fence.take_log()),
            ("RALLY", self.plans.rally.take_log()),
        ] {
            for l in lines {
                self.log_event(t_us, &format!("{name} {l}"));
            }
        }
    }

    /// Re-requests and download expiry of the FENCE and RALLY stores.
    pub(super) fn poll_plans(&mut self, now_ms: u64) {
        self.plans.fence.poll(now_ms, &mut self.replies);
        self.plans.rally.poll(now_ms, &mut self.replies);
    }
}
