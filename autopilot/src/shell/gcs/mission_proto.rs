//! The MAVLink mission protocol (<https://mavlink.io/en/services/mission.html>)
//! for mission_type MISSION: upload, download, clear, set current.
//!
//! A synchronous state machine with no sockets and no clock: the router hands
//! it each MISSION_* message with the peer it came from and `now_ms` (any
//! monotonic millisecond clock; tests drive it by hand), sends the [`Reply`]s
//! it pushes, and calls [`MissionProtocol::poll`] each tick for the upload
//! timeouts.
//!
//! Decisions (spec and PX4 checked; each also documented where it is made):
//!
//! * **Atomic uploads.** Items are collected aside; the stored mission is
//!   replaced only when every item has arrived *and* the caller's validator
//!   accepts the whole list. Any failure (validator, timeout, cancel, error)
//!   leaves the previous mission downloadable exactly as it was.
//! * **Clearing is validated too.** MISSION_CLEAR_ALL and MISSION_COUNT 0 (the
//!   spec: "same effect as clearing") run the validator on the empty list, so
//!   the router decides with one rule whether a mission may be replaced or
//!   removed now (e.g. refuse with MAV_MISSION_DENIED while flying it). PX4
//!   always allows a clear; ours does too unless the validator says no.
//! * **Timeouts** (PX4's, `mavlink_mission.h`: MAVLINK_MISSION_RETRY_TIMEOUT_DEFAULT
//!   and MAVLINK_MISSION_PROTOCOL_TIMEOUT_DEFAULT). While uploading we re-send
//!   the outstanding request [`MissionProtocol::RETRY_MS`] (250 ms) after the
//!   last one went unanswered, as often as it takes, and give up when the
//!   partner has sent nothing for [`MissionProtocol::PROTOCOL_TIMEOUT_MS`]
//!   (5 s): MISSION_ACK MAV_MISSION_OPERATION_CANCELLED (the spec's
//!   cancellation result; a timeout is not an "error") and a STATUSTEXT. The
//!   spec's own default (1500 ms, five retries) made an upload through a link
//!   losing one frame in five stall for seconds per lost frame and fail on a
//!   few unlucky seeds; 250 ms is also the spec's suggestion for items.
//! * **Out-of-sequence items** are dropped. A duplicate of an item already
//!   stored is ignored (as PX4 does): the link repeated it, and answering it
//!   would cost the ground station a retry. An item ahead of the request gets
//!   the expected one re-requested (spec); each such re-request counts as a
//!   retry, and running out of retries that way aborts with
//!   MAV_MISSION_INVALID_SEQUENCE.
//! * **One upload at a time.** MISSION_COUNT from the uploading peer restarts
//!   its upload; from anyone else it gets MAV_MISSION_DENIED (and a
//!   STATUSTEXT) while the first upload goes on undisturbed. (PX4 answers
//!   MAV_MISSION_ERROR, and to the wrong partner.)
//! * **Downloads** answer from a snapshot taken at MISSION_REQUEST_LIST, so an
//!   upload finishing meanwhile cannot mix two missions in one download;
//!   several peers may download at once, also during an upload.
//! * **Plan ids.** Each stored mission gets an `opaque_id`, a CRC-32 of its
//!   items (as PX4 ≥ 1.15 hashes its plan), sent in MISSION_ACK (upload),
//!   MISSION_COUNT (download) and MISSION_CURRENT.mission_id; 0 = no mission.
//! * **FENCE / RALLY** are not supported: downloads report 0 items, an upload
//!   of 0 items (a clear) is ACCEPTED, any other upload is
//!   MAV_MISSION_UNSUPPORTED. (QGC only sends them to vehicles that announce
//!   MAV_PROTOCOL_CAPABILITY_MISSION_FENCE / _RALLY.)
//! * **Legacy** MISSION_ITEM is accepted (converted to MISSION_ITEM_INT) and a
//!   peer that uploads with it is then asked with MISSION_REQUEST; a legacy
//!   MISSION_REQUEST is answered with MISSION_ITEM_INT, as the spec says.
//!
//! Items whose command or frame the `common` dialect does not know never get
//! here: the parser drops the whole message, so such an upload times out.

use super::mission_frames::item_int_from_legacy;
use super::param_proto::{push_statustext, Ids, Reply, TextIds, ALL_PEERS};
use mavlink::dialects::common::{
    MavMessage, MavMissionResult, MavMissionType, MavSeverity, MissionState, MISSION_ACK_DATA,
    MISSION_CLEAR_ALL_DATA, MISSION_COUNT_DATA, MISSION_CURRENT_DATA, MISSION_ITEM_INT_DATA,
    MISSION_REQUEST_INT_DATA, MISSION_REQUEST_LIST_DATA,
};
// Deprecated (superseded by MISSION_ITEM_INT, MISSION_REQUEST_INT and
// MAV_CMD_DO_SET_MISSION_CURRENT), but ground stations still send them.
#[allow(deprecated)]
use mavlink::dialects::common::{MISSION_REQUEST_DATA, MISSION_SET_CURRENT_DATA};
use mavlink::MavHeader;

/// The caller's check of a complete list (also of the empty list, for a
/// clear): Err is the MISSION_ACK result and a STATUSTEXT reason.
pub type Validator<'a> =
    dyn FnMut(&[MISSION_ITEM_INT_DATA]) -> Result<(), (MavMissionResult, String)> + 'a;

/// What the router must act on after a message.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MissionEvent {
    /// A new, validated mission replaced the stored one (`count` ≥ 1 items,
    /// plan id `opaque_id`); its current item is the first flagged `current`,
    /// else 0.
    Uploaded { count: u16, opaque_id: u32 },
    /// The stored mission was removed (MISSION_CLEAR_ALL or an empty upload).
    Cleared,
    /// A ground station set the current item (MISSION_SET_CURRENT).
    SetCurrent(u16),
}

/// Who a transfer is with: the router's peer and the MAVLink ids it uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Partner {
    peer: usize,
    system: u8,
    component: u8,
}

impl Partner {
    fn new(peer: usize, header: &MavHeader) -> Self {
        Self {
            peer,
            // MAVLink 2 ids are 8 bits on the wire; anything else cannot be
            // targeted, so answer it as broadcast.
            system: u8::try_from(header.system_id).unwrap_or(0),
            component: header.component_id,
        }
    }
}

/// Why the last re-request was sent (decides the abort result).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Retry {
    Timeout,
    WrongSeq,
}

/// An upload in progress.
#[derive(Debug, Clone)]
struct Upload {
    partner: Partner,
    count: u16,
    items: Vec<MISSION_ITEM_INT_DATA>,
    /// When the outstanding request went out.
    last_sent_ms: u64,
    /// When the partner last sent an item (or the count).
    last_recv_ms: u64,
    /// Out-of-sequence items since the last good one.
    retries: u8,
    /// The peer sent legacy MISSION_ITEMs: ask with MISSION_REQUEST.
    legacy: bool,
}

/// The outcome of the last finished upload, to re-acknowledge a repeated last
/// item (the GCS missed our MISSION_ACK), as PX4 does.
#[derive(Debug, Clone, Copy)]
struct Finished {
    partner: Partner,
    last_seq: u16,
    result: MavMissionResult,
    opaque_id: u32,
}

/// A download in progress: a snapshot of the mission when it started.
#[derive(Debug, Clone)]
struct Download {
    partner: Partner,
    items: Vec<MISSION_ITEM_INT_DATA>,
    current: u16,
    last_ms: u64,
}

/// The mission store and its protocol state.
#[derive(Debug, Clone)]
pub struct MissionProtocol {
    ids: Ids,
    capacity: u16,
    retry_ms: u64,
    timeout_ms: u64,
    max_retries: u8,
    items: Vec<MISSION_ITEM_INT_DATA>,
    opaque_id: u32,
    current: u16,
    upload: Option<Upload>,
    finished: Option<Finished>,
    downloads: Vec<Download>,
    text_ids: TextIds,
    /// ArduPilot flavour: downloads show this as seq 0 (home), in place of
    /// the uploaded row 0, and an empty store as this row alone.
    home_item: Option<MISSION_ITEM_INT_DATA>,
    /// The plan type this store holds (MISSION; FENCE and RALLY on px4-sitl).
    kind: MavMissionType,
    /// Every refusal text sent, for the router's events.log (`take_log`).
    log: Vec<String>,
}

const MISSION: MavMissionType = MavMissionType::MAV_MISSION_TYPE_MISSION;
const WARNING: MavSeverity = MavSeverity::MAV_SEVERITY_WARNING;

impl MissionProtocol {
    /// Re-send an unanswered MISSION_REQUEST_INT after this long (PX4's
    /// MAVLINK_MISSION_RETRY_TIMEOUT_DEFAULT).
    pub const RETRY_MS: u64 = 250;
    /// Give an upload up when the partner has sent nothing for this long
    /// (PX4's MAVLINK_MISSION_PROTOCOL_TIMEOUT_DEFAULT).
    pub const PROTOCOL_TIMEOUT_MS: u64 = 5000;
    /// Out-of-sequence items in a row before giving up (the spec's retries).
    pub const DEFAULT_RETRIES: u8 = 5;
    /// A download snapshot nobody asked anything of for this long is dropped
    /// (GCSs that vanish mid-download never send the final MISSION_ACK).
    pub const DOWNLOAD_IDLE_MS: u64 = 10_000;

    /// An empty store holding at most `capacity` items.
    pub fn new(ids: Ids, capacity: u16) -> Self {
        Self::with_timing(
            ids,
            capacity,
            Self::RETRY_MS,
            Self::PROTOCOL_TIMEOUT_MS,
            Self::DEFAULT_RETRIES,
        )
    }

    /// As [`new`](Self::new) with another re-request interval, protocol
    /// timeout and count of out-of-sequence items tolerated in a row.
    pub fn with_timing(
        ids: Ids,
        capacity: u16,
        retry_ms: u64,
        timeout_ms: u64,
        max_retries: u8,
    ) -> Self {
        Self {
            ids,
            capacity,
            retry_ms: retry_ms.max(1),
            timeout_ms: timeout_ms.max(1),
            max_retries,
            items: Vec::new(),
            opaque_id: 0,
            current: 0,
            upload: None,
            finished: None,
            downloads: Vec::new(),
            home_item: None,
            // 0x0001-0x7fff: params; 0xc000-0xffff: the router.
            text_ids: TextIds::new(0x8000, 0xbfff),
            kind: MISSION,
            log: Vec::new(),
        }
    }

    /// The refusals sent since the last call (each also went out as a
    /// STATUSTEXT), for events.log.
    pub fn take_log(&mut self) -> Vec<String> {
        std::mem::take(&mut self.log)
    }

    /// A store for another plan type (FENCE or RALLY): the same protocol,
    /// atomic uploads, downloads and clear, for items of `kind`.
    pub fn for_kind(ids: Ids, capacity: u16, kind: MavMissionType) -> Self {
        Self {
            kind,
            ..Self::new(ids, capacity)
        }
    }

    /// ArduPilot flavour: the home row downloads show as seq 0 (None: PX4).
    pub fn set_home_item(&mut self, home: Option<MISSION_ITEM_INT_DATA>) {
        self.home_item = home;
    }

    /// The list a download reads: the store, with the home row in the
    /// ArduPilot flavour.
    fn download_items(&self) -> Vec<MISSION_ITEM_INT_DATA> {
        match &self.home_item {
            None => self.items.clone(),
            Some(h) => {
                let mut v = self.items.clone();
                match v.first_mut() {
                    Some(first) => *first = h.clone(),
                    None => v.push(h.clone()),
                }
                v
            }
        }
    }

    /// The stored mission's plan id (0: none).
    pub fn opaque_id(&self) -> u32 {
        self.opaque_id
    }

    /// Sets the current item as the mission advances, so downloads flag the
    /// right item `current` (no reply is sent). False, and no change, if `seq`
    /// is not an item.
    pub fn set_current(&mut self, seq: u16) -> bool {
        let ok = usize::from(seq) < self.items.len();
        if ok {
            self.current = seq;
        }
        ok
    }

    /// MISSION_CURRENT as this module knows it: the current item, the count and
    /// the plan id; with no mission total = UINT16_MAX and
    /// MISSION_STATE_NO_MISSION, as the message definition asks. The executor's
    /// state is not known here (MISSION_STATE_UNKNOWN, mission_mode 0): the
    /// router's 1 Hz stream, built from the commander, carries it.
    pub fn mission_current(&self) -> MavMessage {
        let empty = self.items.is_empty();
        MavMessage::MISSION_CURRENT(MISSION_CURRENT_DATA {
            seq: self.current,
            total: if empty {
                u16::MAX
            } else {
                len_u16(&self.items)
            },
            mission_state: if empty {
                MissionState::MISSION_STATE_NO_MISSION
            } else {
                MissionState::MISSION_STATE_UNKNOWN
            },
            mission_mode: 0,
            mission_id: self.opaque_id,
            fence_id: 0,
            rally_points_id: 0,
        })
    }

    /// Handles one message from `peer` (`header` is its MAVLink header: our
    /// replies target its system and component). Messages other than the
    /// mission protocol's, and those addressed to another system, are ignored.
    #[allow(deprecated)] // MISSION_ITEM / MISSION_REQUEST: still to be accepted
    pub fn handle(
        &mut self,
        peer: usize,
        header: &MavHeader,
        msg: &MavMessage,
        now_ms: u64,
        validate: &mut Validator<'_>,
        out: &mut Vec<Reply>,
    ) -> Option<MissionEvent> {
        let p = Partner::new(peer, header);
        match msg {
            MavMessage::MISSION_COUNT(m) if self.for_us(m.target_system) => {
                self.on_count(p, m, now_ms, validate, out)
            }
            MavMessage::MISSION_ITEM_INT(m) if self.for_us(m.target_system) => {
                self.on_item(p, m.clone(), false, now_ms, validate, out)
            }
            MavMessage::MISSION_ITEM(m) if self.for_us(m.target_system) => {
                self.on_item(p, item_int_from_legacy(m), true, now_ms, validate, out)
            }
            MavMessage::MISSION_REQUEST_LIST(m) if self.for_us(m.target_system) => {
                self.on_request_list(p, m, now_ms, out);
                None
            }
            MavMessage::MISSION_REQUEST_INT(m) if self.for_us(m.target_system) => {
                self.on_request(p, m.seq, m.mission_type, now_ms, out);
                None
            }
            MavMessage::MISSION_REQUEST(m) if self.for_us(m.target_system) => {
                let m: &MISSION_REQUEST_DATA = m;
                self.on_request(p, m.seq, m.mission_type, now_ms, out);
                None
            }
            MavMessage::MISSION_ACK(m) if self.for_us(m.target_system) => {
                self.on_ack(p, m, now_ms, out);
                None
            }
            MavMessage::MISSION_CLEAR_ALL(m) if self.for_us(m.target_system) => {
                self.on_clear(p, m, validate, out)
            }
            MavMessage::MISSION_SET_CURRENT(m) if self.for_us(m.target_system) => {
                self.on_set_current(m, out)
            }
            _ => None,
        }
    }

    /// Upload timeouts (re-request or give up) and expiry of idle download
    /// snapshots. Call every tick.
    pub fn poll(&mut self, now_ms: u64, out: &mut Vec<Reply>) {
        if let Some(up) = &self.upload {
            if now_ms.saturating_sub(up.last_recv_ms) >= self.timeout_ms {
                self.give_up(Retry::Timeout, out);
            } else if now_ms.saturating_sub(up.last_sent_ms) >= self.retry_ms {
                self.request_next(now_ms, out);
            }
        }
        self.downloads
            .retain(|d| now_ms.saturating_sub(d.last_ms) < Self::DOWNLOAD_IDLE_MS);
    }

    fn for_us(&self, target_system: u8) -> bool {
        self.ids.is_for_us(target_system)
    }

    // ---------------------------------------------------------------- upload

    /// MISSION_COUNT: start (or restart) an upload.
    fn on_count(
        &mut self,
        p: Partner,
        m: &MISSION_COUNT_DATA,
        now_ms: u64,
        validate: &mut Validator<'_>,
        out: &mut Vec<Reply>,
    ) -> Option<MissionEvent> {
        if m.mission_type != self.kind {
            // FENCE / RALLY (unsupported) or ALL (not a type one can upload).
            let result = if m.count == 0 && m.mission_type != MavMissionType::MAV_MISSION_TYPE_ALL {
                MavMissionResult::MAV_MISSION_ACCEPTED
            } else {
                MavMissionResult::MAV_MISSION_UNSUPPORTED
            };
            self.ack(out, p, result, m.mission_type, 0);
            if result != MavMissionResult::MAV_MISSION_ACCEPTED {
                self.text(
                    out,
                    p.peer,
                    "only mission uploads are supported (no fence/rally)",
                );
            }
            return None;
        }
        if self.busy_for(p, out) {
            return None;
        }
        // Idle, or the same partner restarting: drop any partial upload.
        self.upload = None;
        self.finished = None;
        if m.count > self.capacity {
            self.ack(out, p, MavMissionResult::MAV_MISSION_NO_SPACE, self.kind, 0);
            let text = format!(
                "mission has {} items; at most {} fit",
                m.count, self.capacity
            );
            self.text(out, p.peer, &text);
            return None;
        }
        if m.count == 0 {
            return self.commit(p, Vec::new(), self.kind, validate, out);
        }
        self.upload = Some(Upload {
            partner: p,
            count: m.count,
            items: Vec::with_capacity(usize::from(m.count)),
            last_sent_ms: now_ms,
            last_recv_ms: now_ms,
            retries: 0,
            legacy: false,
        });
        self.request_next(now_ms, out);
        None
    }

    /// True (and a DENIED ack sent) if another partner's upload is running.
    fn busy_for(&mut self, p: Partner, out: &mut Vec<Reply>) -> bool {
        match &self.upload {
            Some(up) if up.partner != p => {
                self.ack(out, p, MavMissionResult::MAV_MISSION_DENIED, self.kind, 0);
                self.text(out, p.peer, "mission busy: another upload is in progress");
                true
            }
            _ => false,
        }
    }

    /// MISSION_ITEM_INT (or a converted MISSION_ITEM).
    fn on_item(
        &mut self,
        p: Partner,
        item: MISSION_ITEM_INT_DATA,
        legacy: bool,
        now_ms: u64,
        validate: &mut Validator<'_>,
        out: &mut Vec<Reply>,
    ) -> Option<MissionEvent> {
        let Some(up) = &mut self.upload else {
            // Idle. A repeat of the last item of the upload that just ended
            // means the GCS missed our ack: send it again. Anything else is
            // an item nobody asked for.
            match self.finished {
                Some(f) if f.partner == p && f.last_seq == item.seq => {
                    self.ack(out, p, f.result, self.kind, f.opaque_id);
                }
                _ => {
                    self.ack(
                        out,
                        p,
                        MavMissionResult::MAV_MISSION_ERROR,
                        item.mission_type,
                        0,
                    );
                    self.text(out, p.peer, "mission item ignored: no upload in progress");
                }
            }
            return None;
        };
        if up.partner != p {
            self.ack(
                out,
                p,
                MavMissionResult::MAV_MISSION_DENIED,
                item.mission_type,
                0,
            );
            return None;
        }
        up.legacy |= legacy;
        up.last_recv_ms = now_ms;
        let expected = len_u16(&up.items);
        if item.seq < expected && item.mission_type == self.kind {
            // A duplicate of an item already stored (the link repeated it, or
            // a re-request crossed the first answer): dropped, nothing sent.
            // PX4 ignores it too (mavlink_mission.cpp); re-requesting at once
            // made MAVSDK, which counts every repeated request against its
            // retry budget, give up on a duplicating link.
            return None;
        }
        if item.seq != expected || item.mission_type != self.kind {
            // Ahead of the request (or of another plan type): dropped, re-request.
            self.retry(Retry::WrongSeq, now_ms, out);
            return None;
        }
        up.items.push(MISSION_ITEM_INT_DATA {
            target_system: 0,
            target_component: 0,
            ..item
        });
        up.retries = 0;
        if len_u16(&up.items) < up.count {
            self.request_next(now_ms, out);
            return None;
        }
        let done = self.upload.take()?;
        self.commit(p, done.items, self.kind, validate, out)
    }

    /// Re-sends the outstanding request after an out-of-sequence item, or
    /// gives up after the last retry.
    fn retry(&mut self, why: Retry, now_ms: u64, out: &mut Vec<Reply>) {
        let Some(up) = &mut self.upload else { return };
        if up.retries < self.max_retries {
            up.retries += 1;
            self.request_next(now_ms, out);
            return;
        }
        self.give_up(why, out);
    }

    /// Ends the upload: MISSION_ACK with the reason's result and a STATUSTEXT.
    fn give_up(&mut self, why: Retry, out: &mut Vec<Reply>) {
        let Some(up) = self.upload.take() else { return };
        let next = up.items.len();
        let (result, text) = match why {
            Retry::Timeout => (
                MavMissionResult::MAV_MISSION_OPERATION_CANCELLED,
                format!("mission upload timed out waiting for item {next}"),
            ),
            Retry::WrongSeq => (
                MavMissionResult::MAV_MISSION_INVALID_SEQUENCE,
                format!("mission upload aborted: item {next} never came in order"),
            ),
        };
        self.ack(out, up.partner, result, self.kind, 0);
        self.text(out, up.partner.peer, &text);
    }

    /// Sends MISSION_REQUEST_INT (MISSION_REQUEST to a legacy peer) for the
    /// next item of the upload and restarts its timeout.
    #[allow(deprecated)] // MISSION_REQUEST, for legacy peers
    fn request_next(&mut self, now_ms: u64, out: &mut Vec<Reply>) {
        let Some(up) = &mut self.upload else { return };
        up.last_sent_ms = now_ms;
        let (p, seq) = (up.partner, len_u16(&up.items));
        let msg = if up.legacy {
            MavMessage::MISSION_REQUEST(MISSION_REQUEST_DATA {
                seq,
                target_system: p.system,
                target_component: p.component,
                mission_type: self.kind,
            })
        } else {
            MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
                seq,
                target_system: p.system,
                target_component: p.component,
                mission_type: self.kind,
            })
        };
        out.push(Reply { peer: p.peer, msg });
    }

    /// Validates a complete list and, if accepted, makes it the mission.
    fn commit(
        &mut self,
        p: Partner,
        items: Vec<MISSION_ITEM_INT_DATA>,
        ack_type: MavMissionType,
        validate: &mut Validator<'_>,
        out: &mut Vec<Reply>,
    ) -> Option<MissionEvent> {
        let last_seq = len_u16(&items).saturating_sub(1);
        let (result, opaque_id, event) = match validate(&items) {
            Ok(()) => {
                let opaque_id = plan_id(&items);
                self.current = items
                    .iter()
                    .position(|i| i.current != 0)
                    .and_then(|i| u16::try_from(i).ok())
                    .unwrap_or(0);
                let count = len_u16(&items);
                self.items = items;
                self.opaque_id = opaque_id;
                let event = if count == 0 {
                    MissionEvent::Cleared
                } else {
                    MissionEvent::Uploaded { count, opaque_id }
                };
                (
                    MavMissionResult::MAV_MISSION_ACCEPTED,
                    opaque_id,
                    Some(event),
                )
            }
            Err((result, reason)) => {
                // An "error" of ACCEPTED would tell the GCS it worked.
                let result = if result == MavMissionResult::MAV_MISSION_ACCEPTED {
                    MavMissionResult::MAV_MISSION_ERROR
                } else {
                    result
                };
                push_statustext(out, p.peer, WARNING, &reason, &mut self.text_ids);
                self.log
                    .push(format!("upload refused ({result:?}): {reason}"));
                (result, 0, None)
            }
        };
        self.ack(out, p, result, ack_type, opaque_id);
        self.finished = Some(Finished {
            partner: p,
            last_seq,
            result,
            opaque_id,
        });
        event
    }

    // -------------------------------------------------------------- download

    /// MISSION_REQUEST_LIST: answer the count and snapshot the mission.
    fn on_request_list(
        &mut self,
        p: Partner,
        m: &MISSION_REQUEST_LIST_DATA,
        now_ms: u64,
        out: &mut Vec<Reply>,
    ) {
        if m.mission_type == MavMissionType::MAV_MISSION_TYPE_ALL {
            self.ack(
                out,
                p,
                MavMissionResult::MAV_MISSION_UNSUPPORTED,
                m.mission_type,
                0,
            );
            return;
        }
        let (count, opaque_id) = if m.mission_type == self.kind {
            self.downloads.retain(|d| d.partner != p);
            let items = self.download_items();
            let count = len_u16(&items);
            self.downloads.push(Download {
                partner: p,
                items,
                current: self.current,
                last_ms: now_ms,
            });
            (count, self.opaque_id)
        } else {
            (0, 0) // FENCE / RALLY: none stored
        };
        out.push(Reply {
            peer: p.peer,
            msg: MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
                count,
                target_system: p.system,
                target_component: p.component,
                mission_type: m.mission_type,
                opaque_id,
            }),
        });
    }

    /// MISSION_REQUEST_INT / MISSION_REQUEST: one item, always as
    /// MISSION_ITEM_INT, from the peer's snapshot (the live mission if it has
    /// none: some GCSs re-read single items).
    fn on_request(
        &mut self,
        p: Partner,
        seq: u16,
        mission_type: MavMissionType,
        now_ms: u64,
        out: &mut Vec<Reply>,
    ) {
        let live = self.download_items();
        let snapshot = self.downloads.iter_mut().find(|d| d.partner == p);
        let (items, current) = match (mission_type == self.kind, snapshot) {
            (false, _) => (&[][..], 0),
            (true, Some(d)) => {
                d.last_ms = now_ms;
                (&d.items[..], d.current)
            }
            (true, None) => (&live[..], self.current),
        };
        let Some(item) = items.get(usize::from(seq)) else {
            let n = items.len();
            self.downloads.retain(|d| d.partner != p);
            self.ack(
                out,
                p,
                MavMissionResult::MAV_MISSION_INVALID_SEQUENCE,
                mission_type,
                0,
            );
            let text = format!("mission request: no item {seq} ({n} items)");
            self.text(out, p.peer, &text);
            return;
        };
        let msg = MavMessage::MISSION_ITEM_INT(MISSION_ITEM_INT_DATA {
            seq,
            target_system: p.system,
            target_component: p.component,
            current: u8::from(seq == current),
            mission_type: self.kind,
            ..item.clone()
        });
        out.push(Reply { peer: p.peer, msg });
    }

    /// MISSION_ACK from a ground station: ends its download; an error from the
    /// uploading partner cancels the upload (spec "Canceling Operations"); its
    /// MAV_MISSION_UNSUPPORTED means it cannot serve the request type we used,
    /// so we switch between MISSION_REQUEST_INT and MISSION_REQUEST (as PX4).
    fn on_ack(&mut self, p: Partner, m: &MISSION_ACK_DATA, now_ms: u64, out: &mut Vec<Reply>) {
        self.downloads.retain(|d| d.partner != p);
        let Some(up) = &mut self.upload else { return };
        if up.partner != p || m.mavtype == MavMissionResult::MAV_MISSION_ACCEPTED {
            return;
        }
        if m.mavtype == MavMissionResult::MAV_MISSION_UNSUPPORTED {
            up.legacy = !up.legacy;
            self.request_next(now_ms, out);
        } else {
            self.upload = None;
        }
    }

    // ------------------------------------------------------------ clear, set

    /// MISSION_CLEAR_ALL: validated like an empty upload.
    fn on_clear(
        &mut self,
        p: Partner,
        m: &MISSION_CLEAR_ALL_DATA,
        validate: &mut Validator<'_>,
        out: &mut Vec<Reply>,
    ) -> Option<MissionEvent> {
        if m.mission_type != self.kind && m.mission_type != MavMissionType::MAV_MISSION_TYPE_ALL {
            // Another type, not stored here: cleared already.
            self.ack(
                out,
                p,
                MavMissionResult::MAV_MISSION_ACCEPTED,
                m.mission_type,
                0,
            );
            return None;
        }
        if self.busy_for(p, out) {
            return None;
        }
        self.upload = None;
        self.commit(p, Vec::new(), m.mission_type, validate, out)
    }

    /// MISSION_SET_CURRENT: on success broadcast MISSION_CURRENT, else a
    /// STATUSTEXT (both broadcast, as the spec asks: every client cares).
    #[allow(deprecated)] // MISSION_SET_CURRENT: superseded, still sent by GCSs
    fn on_set_current(
        &mut self,
        m: &MISSION_SET_CURRENT_DATA,
        out: &mut Vec<Reply>,
    ) -> Option<MissionEvent> {
        if self.set_current(m.seq) {
            out.push(Reply {
                peer: ALL_PEERS,
                msg: self.mission_current(),
            });
            Some(MissionEvent::SetCurrent(m.seq))
        } else {
            let text = format!(
                "set current: no item {} ({} items)",
                m.seq,
                self.items.len()
            );
            self.text(out, ALL_PEERS, &text);
            None
        }
    }

    /// A MISSION_ITEM_INT (or MISSION_ITEM) from `peer` whose command or frame
    /// the dialect cannot decode (the router saw its CRC pass but the parse
    /// fail): the upload in progress from that peer ends with
    /// MAV_MISSION_UNSUPPORTED and the stored mission stays as it was.
    pub fn undecodable_item(&mut self, peer: usize, header: &MavHeader, out: &mut Vec<Reply>) {
        if self.upload.as_ref().is_some_and(|u| u.partner.peer == peer) {
            self.upload = None;
            let p = Partner::new(peer, header);
            self.ack(
                out,
                p,
                MavMissionResult::MAV_MISSION_UNSUPPORTED,
                self.kind,
                0,
            );
            self.text(
                out,
                peer,
                "Mission upload refused: an item's command or frame is unknown to MAVLink common",
            );
        }
    }

    // --------------------------------------------------------------- helpers

    fn ack(
        &self,
        out: &mut Vec<Reply>,
        p: Partner,
        result: MavMissionResult,
        mission_type: MavMissionType,
        opaque_id: u32,
    ) {
        out.push(Reply {
            peer: p.peer,
            msg: MavMessage::MISSION_ACK(MISSION_ACK_DATA {
                target_system: p.system,
                target_component: p.component,
                mavtype: result,
                mission_type,
                opaque_id,
            }),
        });
    }

    fn text(&mut self, out: &mut Vec<Reply>, peer: usize, text: &str) {
        push_statustext(out, peer, WARNING, text, &mut self.text_ids);
        self.log.push(text.to_string());
    }
}

fn len_u16<T>(v: &[T]) -> u16 {
    u16::try_from(v.len()).unwrap_or(u16::MAX)
}

/// The plan id of a mission: CRC-32 (IEEE) over each item's content fields
/// (not the target ids or `current`, which change per transfer), never 0 for a
/// non-empty mission (0 means "no mission"). Only equality matters: the id
/// changes when any item changes, so a GCS knows its cached copy is stale.
pub fn plan_id(items: &[MISSION_ITEM_INT_DATA]) -> u32 {
    if items.is_empty() {
        return 0;
    }
    // CRC-32 as zlib computes it (IEEE 802.3, reflected), from crc-any, which
    // mavlink already links for its own checksums.
    let mut crc = crc_any::CRCu32::crc32();
    for it in items {
        for f in [it.param1, it.param2, it.param3, it.param4, it.z] {
            crc.digest(&f.to_bits().to_le_bytes());
        }
        crc.digest(&it.x.to_le_bytes());
        crc.digest(&it.y.to_le_bytes());
        crc.digest(&it.seq.to_le_bytes());
        crc.digest(&(it.command as u16).to_le_bytes());
        crc.digest(&[it.frame as u8, it.autocontinue]);
    }
    match crc.get_crc() {
        0 => 1,
        id => id,
    }
}

#[cfg(test)]
#[allow(deprecated)] // legacy MISSION_ITEM / MISSION_REQUEST
mod tests {
    #[test]
    fn plan_ids_are_zlib_crc32() {
        // The check value of CRC-32/ISO-HDLC (zlib's crc32): ids computed
        // before the crate replaced the hand-written loop are unchanged.
        let mut crc = crc_any::CRCu32::crc32();
        crc.digest(b"123456789");
        assert_eq!(crc.get_crc(), 0xcbf4_3926);
    }

    use super::*;
    use mavlink::dialects::common::{MavCmd, MavFrame, MISSION_ITEM_DATA};

    const IDS: Ids = Ids {
        system: 1,
        component: 1,
    };
    const GCS: MavHeader = MavHeader {
        system_id: 255,
        component_id: 190,
        sequence: 0,
    };
    const OTHER: MavHeader = MavHeader {
        system_id: 254,
        component_id: 1,
        sequence: 0,
    };

    fn proto() -> MissionProtocol {
        MissionProtocol::new(IDS, 10)
    }

    fn ok(_: &[MISSION_ITEM_INT_DATA]) -> Result<(), (MavMissionResult, String)> {
        Ok(())
    }

    fn wp(seq: u16, x: i32) -> MISSION_ITEM_INT_DATA {
        MISSION_ITEM_INT_DATA {
            x,
            y: -967_500_000,
            z: 1.5,
            seq,
            command: MavCmd::MAV_CMD_NAV_WAYPOINT,
            target_system: 1,
            target_component: 1,
            frame: MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
            autocontinue: 1,
            ..Default::default()
        }
    }

    fn count(n: u16) -> MavMessage {
        count_of(n, MISSION)
    }

    fn count_of(n: u16, mission_type: MavMissionType) -> MavMessage {
        MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
            count: n,
            target_system: 1,
            target_component: 1,
            mission_type,
            opaque_id: 0,
        })
    }

    fn item(i: &MISSION_ITEM_INT_DATA) -> MavMessage {
        MavMessage::MISSION_ITEM_INT(i.clone())
    }

    fn request_list(mission_type: MavMissionType) -> MavMessage {
        MavMessage::MISSION_REQUEST_LIST(MISSION_REQUEST_LIST_DATA {
            target_system: 1,
            target_component: 1,
            mission_type,
        })
    }

    fn request_int(seq: u16) -> MavMessage {
        MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
            seq,
            target_system: 1,
            target_component: 1,
            mission_type: MISSION,
        })
    }

    fn gcs_ack(result: MavMissionResult) -> MavMessage {
        MavMessage::MISSION_ACK(MISSION_ACK_DATA {
            target_system: 1,
            target_component: 1,
            mavtype: result,
            mission_type: MISSION,
            opaque_id: 0,
        })
    }

    fn clear(mission_type: MavMissionType) -> MavMessage {
        MavMessage::MISSION_CLEAR_ALL(MISSION_CLEAR_ALL_DATA {
            target_system: 1,
            target_component: 1,
            mission_type,
        })
    }

    fn requests(out: &[Reply]) -> Vec<u16> {
        out.iter()
            .filter_map(|r| match &r.msg {
                MavMessage::MISSION_REQUEST_INT(m) => Some(m.seq),
                _ => None,
            })
            .collect()
    }

    fn acks(out: &[Reply]) -> Vec<(usize, MISSION_ACK_DATA)> {
        out.iter()
            .filter_map(|r| match &r.msg {
                MavMessage::MISSION_ACK(m) => Some((r.peer, m.clone())),
                _ => None,
            })
            .collect()
    }

    fn texts(out: &[Reply]) -> Vec<(usize, String)> {
        out.iter()
            .filter_map(|r| match &r.msg {
                MavMessage::STATUSTEXT(s) => Some((r.peer, s.text.to_str().unwrap().to_string())),
                _ => None,
            })
            .collect()
    }

    /// Uploads `list` from peer 1 (GCS header) with validator `v`, answering
    /// every request at t = 0; returns the replies and events.
    fn upload(
        p: &mut MissionProtocol,
        list: &[MISSION_ITEM_INT_DATA],
        v: &mut Validator<'_>,
    ) -> (Vec<Reply>, Vec<MissionEvent>) {
        let mut out = Vec::new();
        let mut events = Vec::new();
        events.extend(p.handle(1, &GCS, &count(len_u16(list)), 0, v, &mut out));
        for it in list {
            events.extend(p.handle(1, &GCS, &item(it), 0, v, &mut out));
        }
        (out, events)
    }

    /// Downloads the mission as peer `peer`; returns the items received.
    fn download(
        p: &mut MissionProtocol,
        peer: usize,
    ) -> (MISSION_COUNT_DATA, Vec<MISSION_ITEM_INT_DATA>) {
        let mut out = Vec::new();
        p.handle(peer, &GCS, &request_list(MISSION), 0, &mut ok, &mut out);
        let MavMessage::MISSION_COUNT(c) = out[0].msg.clone() else {
            panic!("{out:?}")
        };
        assert_eq!(out.len(), 1);
        let mut items = Vec::new();
        for seq in 0..c.count {
            out.clear();
            p.handle(peer, &GCS, &request_int(seq), 0, &mut ok, &mut out);
            assert_eq!(out.len(), 1);
            assert_eq!(out[0].peer, peer);
            let MavMessage::MISSION_ITEM_INT(i) = out[0].msg.clone() else {
                panic!("{out:?}")
            };
            items.push(i);
        }
        out.clear();
        p.handle(
            peer,
            &GCS,
            &gcs_ack(MavMissionResult::MAV_MISSION_ACCEPTED),
            0,
            &mut ok,
            &mut out,
        );
        assert!(out.is_empty(), "the final ack gets no answer");
        (c, items)
    }

    fn three() -> Vec<MISSION_ITEM_INT_DATA> {
        (0..3)
            .map(|s| wp(s, 329_858_000 + i32::from(s) * 100))
            .collect()
    }

    #[test]
    fn three_item_upload_gives_three_requests_and_one_accepted_ack() {
        let mut p = proto();
        let list = three();
        let (out, events) = upload(&mut p, &list, &mut ok);
        assert_eq!(requests(&out), vec![0, 1, 2]);
        let a = acks(&out);
        assert_eq!(a.len(), 1);
        let (peer, ack) = &a[0];
        assert_eq!(*peer, 1);
        assert_eq!(ack.mavtype, MavMissionResult::MAV_MISSION_ACCEPTED);
        assert_eq!(ack.mission_type, MISSION);
        assert_eq!((ack.target_system, ack.target_component), (255, 190));
        assert_ne!(ack.opaque_id, 0);
        assert_eq!(ack.opaque_id, plan_id(&list));
        assert_eq!(out.len(), 4, "nothing else: {out:?}");
        assert_eq!(
            events,
            vec![MissionEvent::Uploaded {
                count: 3,
                opaque_id: ack.opaque_id
            }]
        );
        // Requests target the uploader.
        for r in &out {
            if let MavMessage::MISSION_REQUEST_INT(m) = &r.msg {
                assert_eq!((r.peer, m.target_system, m.target_component), (1, 255, 190));
            }
        }
        // Stored as sent (targets cleared), and downloadable.
        assert_eq!(p.items.len(), 3);
        let (c, got) = download(&mut p, 2);
        assert_eq!(c.count, 3);
        assert_eq!(c.opaque_id, ack.opaque_id);
        for (k, (g, want)) in got.iter().zip(&list).enumerate() {
            assert_eq!(g.seq as usize, k);
            assert_eq!(
                (g.x, g.y, g.z, g.command),
                (want.x, want.y, want.z, want.command)
            );
            assert_eq!(g.current, u8::from(k == 0), "item 0 is current");
            assert_eq!((g.target_system, g.target_component), (255, 190));
        }
        // MISSION_CURRENT reflects it.
        match p.mission_current() {
            MavMessage::MISSION_CURRENT(m) => {
                assert_eq!((m.seq, m.total, m.mission_id), (0, 3, ack.opaque_id));
            }
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn refused_upload_leaves_the_previous_mission_downloadable() {
        let mut p = proto();
        let first = three();
        upload(&mut p, &first, &mut ok);
        let before = download(&mut p, 1);
        let id = p.opaque_id();
        let mut seen = 0;
        let mut refuse = |l: &[MISSION_ITEM_INT_DATA]| {
            seen = l.len();
            Err((
                MavMissionResult::MAV_MISSION_INVALID_PARAM7,
                "item 1: param 7: too high".to_string(),
            ))
        };
        let second: Vec<_> = (0..2).map(|s| wp(s, 1)).collect();
        let (out, events) = upload(&mut p, &second, &mut refuse);
        assert_eq!(seen, 2, "validator saw the whole new list");
        assert!(events.is_empty());
        let a = acks(&out);
        assert_eq!(a.len(), 1);
        assert_eq!(a[0].1.mavtype, MavMissionResult::MAV_MISSION_INVALID_PARAM7);
        assert_eq!(a[0].1.opaque_id, 0);
        assert_eq!(
            texts(&out),
            vec![(1, "item 1: param 7: too high".to_string())]
        );
        assert_eq!(p.opaque_id(), id);
        assert_eq!(download(&mut p, 1), before);
    }

    #[test]
    fn timeouts_re_request_then_abort() {
        let mut p = proto();
        let list = three();
        let mut out = Vec::new();
        p.handle(1, &GCS, &count(3), 1000, &mut ok, &mut out);
        p.handle(1, &GCS, &item(&list[0]), 1100, &mut ok, &mut out);
        assert_eq!(requests(&out), vec![0, 1]);
        out.clear();
        // Just before the retry interval: nothing.
        p.poll(1100 + MissionProtocol::RETRY_MS - 1, &mut out);
        assert!(out.is_empty());
        // Then one re-request per 250 ms, as long as the 5 s protocol
        // timeout since the last item runs: 19 of them (at 250 ... 4750 ms).
        let mut t = 1100;
        for k in 1..=19 {
            t += MissionProtocol::RETRY_MS;
            p.poll(t, &mut out);
            assert_eq!(requests(&out), vec![1; k], "retry {k}");
            p.poll(t + 1, &mut out); // not again right away
            assert_eq!(requests(&out).len(), k);
        }
        assert!(acks(&out).is_empty());
        // 5 s after the last item it gives up.
        out.clear();
        p.poll(1100 + MissionProtocol::PROTOCOL_TIMEOUT_MS, &mut out);
        assert!(requests(&out).is_empty());
        let a = acks(&out);
        assert_eq!(a.len(), 1);
        assert_eq!(
            a[0].1.mavtype,
            MavMissionResult::MAV_MISSION_OPERATION_CANCELLED
        );
        assert_eq!(
            texts(&out),
            vec![(1, "mission upload timed out waiting for item 1".to_string())]
        );
        assert!(p.upload.is_none());
        assert!(p.items.is_empty(), "nothing stored");
        // A late item now is answered with an error.
        out.clear();
        p.handle(1, &GCS, &item(&list[1]), t + 2000, &mut ok, &mut out);
        assert_eq!(acks(&out)[0].1.mavtype, MavMissionResult::MAV_MISSION_ERROR);
    }

    #[test]
    fn an_item_restarts_the_protocol_timeout() {
        let mut p = MissionProtocol::with_timing(IDS, 10, 100, 300, 2);
        let list = three();
        let mut out = Vec::new();
        p.handle(1, &GCS, &count(3), 0, &mut ok, &mut out);
        p.poll(100, &mut out);
        p.poll(200, &mut out); // two re-requests of item 0
        p.handle(1, &GCS, &item(&list[0]), 250, &mut ok, &mut out);
        p.poll(350, &mut out);
        p.poll(450, &mut out); // 200 ms after item 0: still alive
        assert!(p.upload.is_some());
        // A duplicate item counts as hearing from the partner too.
        p.handle(1, &GCS, &item(&list[0]), 500, &mut ok, &mut out);
        p.poll(750, &mut out);
        assert!(p.upload.is_some(), "250 ms after the last item");
        p.handle(1, &GCS, &item(&list[1]), 760, &mut ok, &mut out);
        let ev = p.handle(1, &GCS, &item(&list[2]), 770, &mut ok, &mut out);
        assert!(matches!(ev, Some(MissionEvent::Uploaded { count: 3, .. })));
        // (The duplicate of item 0 at 500 ms is not answered.)
        assert_eq!(requests(&out), vec![0, 0, 0, 1, 1, 1, 1, 2]);
        // Silence for the protocol timeout ends an upload.
        let mut out = Vec::new();
        p.handle(1, &GCS, &count(3), 1000, &mut ok, &mut out);
        p.poll(1299, &mut out);
        assert!(acks(&out).is_empty());
        p.poll(1300, &mut out);
        assert_eq!(
            acks(&out)[0].1.mavtype,
            MavMissionResult::MAV_MISSION_OPERATION_CANCELLED
        );
    }

    #[test]
    fn wrong_seq_re_requests_the_expected_item() {
        let mut p = proto();
        let list = three();
        let mut out = Vec::new();
        p.handle(1, &GCS, &count(3), 0, &mut ok, &mut out);
        p.handle(1, &GCS, &item(&list[0]), 0, &mut ok, &mut out);
        p.handle(1, &GCS, &item(&list[2]), 0, &mut ok, &mut out); // skipped 1
        p.handle(1, &GCS, &item(&list[0]), 0, &mut ok, &mut out); // duplicate: ignored
        assert_eq!(requests(&out), vec![0, 1, 1]);
        p.handle(1, &GCS, &item(&list[1]), 0, &mut ok, &mut out);
        let ev = p.handle(1, &GCS, &item(&list[2]), 0, &mut ok, &mut out);
        assert!(matches!(ev, Some(MissionEvent::Uploaded { count: 3, .. })));
        assert_eq!(p.items[1].x, list[1].x);
        // Endless wrong items exhaust the retries: INVALID_SEQUENCE.
        let mut out = Vec::new();
        p.handle(1, &GCS, &count(3), 0, &mut ok, &mut out);
        for _ in 0..6 {
            p.handle(1, &GCS, &item(&list[2]), 0, &mut ok, &mut out);
        }
        let a = acks(&out);
        assert_eq!(a.len(), 1);
        assert_eq!(
            a[0].1.mavtype,
            MavMissionResult::MAV_MISSION_INVALID_SEQUENCE
        );
        assert_eq!(requests(&out), vec![0, 0, 0, 0, 0, 0]);
        assert_eq!(p.items.len(), 3, "previous mission kept");
    }

    #[test]
    fn count_from_the_same_peer_restarts_the_upload() {
        let mut p = proto();
        let list = three();
        let mut out = Vec::new();
        p.handle(1, &GCS, &count(3), 0, &mut ok, &mut out);
        p.handle(1, &GCS, &item(&list[0]), 0, &mut ok, &mut out);
        p.handle(1, &GCS, &item(&list[1]), 0, &mut ok, &mut out);
        // Restart with 2 items.
        let other: Vec<_> = (0..2).map(|s| wp(s, 7)).collect();
        p.handle(1, &GCS, &count(2), 0, &mut ok, &mut out);
        p.handle(1, &GCS, &item(&other[0]), 0, &mut ok, &mut out);
        let ev = p.handle(1, &GCS, &item(&other[1]), 0, &mut ok, &mut out);
        assert_eq!(requests(&out), vec![0, 1, 2, 0, 1]);
        assert!(matches!(ev, Some(MissionEvent::Uploaded { count: 2, .. })));
        assert!(p.items.iter().all(|i| i.x == 7));
        assert_eq!(acks(&out).len(), 1);
    }

    #[test]
    fn another_peer_is_denied_while_an_upload_runs() {
        let mut p = proto();
        let list = three();
        let mut out = Vec::new();
        p.handle(1, &GCS, &count(3), 0, &mut ok, &mut out);
        p.handle(1, &GCS, &item(&list[0]), 0, &mut ok, &mut out);
        out.clear();
        // Same system on another link, and another system on the same link.
        for (peer, hdr) in [(2, GCS), (1, OTHER)] {
            p.handle(peer, &hdr, &count(1), 0, &mut ok, &mut out);
            p.handle(peer, &hdr, &item(&wp(0, 5)), 0, &mut ok, &mut out);
            p.handle(peer, &hdr, &clear(MISSION), 0, &mut ok, &mut out);
        }
        let a = acks(&out);
        assert_eq!(a.len(), 6);
        assert!(a
            .iter()
            .all(|(_, m)| m.mavtype == MavMissionResult::MAV_MISSION_DENIED));
        assert_eq!(a[0].0, 2);
        assert_eq!((a[3].0, a[3].1.target_system), (1, 254));
        assert!(requests(&out).is_empty());
        // The first upload carries on.
        out.clear();
        p.handle(1, &GCS, &item(&list[1]), 0, &mut ok, &mut out);
        let ev = p.handle(1, &GCS, &item(&list[2]), 0, &mut ok, &mut out);
        assert!(matches!(ev, Some(MissionEvent::Uploaded { count: 3, .. })));
        assert_eq!(
            acks(&out)[0].1.mavtype,
            MavMissionResult::MAV_MISSION_ACCEPTED
        );
    }

    #[test]
    fn too_many_items_is_no_space() {
        let mut p = MissionProtocol::new(IDS, 2);
        let mut out = Vec::new();
        let ev = p.handle(1, &GCS, &count(3), 0, &mut ok, &mut out);
        assert_eq!(ev, None);
        let a = acks(&out);
        assert_eq!(a.len(), 1);
        assert_eq!(a[0].1.mavtype, MavMissionResult::MAV_MISSION_NO_SPACE);
        assert!(requests(&out).is_empty());
        assert!(p.upload.is_none());
        assert_eq!(texts(&out).len(), 1);
        // Exactly the capacity fits.
        let (out, _) = upload(&mut p, &three()[..2], &mut ok);
        assert_eq!(
            acks(&out)[0].1.mavtype,
            MavMissionResult::MAV_MISSION_ACCEPTED
        );
    }

    #[test]
    fn download_details() {
        let mut p = proto();
        // Empty: count 0, id 0.
        let (c, items) = download(&mut p, 1);
        assert_eq!((c.count, c.opaque_id), (0, 0));
        assert!(items.is_empty());
        upload(&mut p, &three(), &mut ok);
        // Legacy MISSION_REQUEST is answered with MISSION_ITEM_INT.
        let mut out = Vec::new();
        let legacy = MavMessage::MISSION_REQUEST(MISSION_REQUEST_DATA {
            seq: 2,
            target_system: 1,
            target_component: 1,
            mission_type: MISSION,
        });
        p.handle(3, &GCS, &legacy, 0, &mut ok, &mut out);
        match &out[..] {
            [Reply {
                peer: 3,
                msg: MavMessage::MISSION_ITEM_INT(i),
            }] => assert_eq!((i.seq, i.current), (2, 0)),
            other => panic!("{other:?}"),
        }
        // Out of range: INVALID_SEQUENCE.
        out.clear();
        p.handle(3, &GCS, &request_int(3), 0, &mut ok, &mut out);
        let a = acks(&out);
        assert_eq!(a.len(), 1);
        assert_eq!(
            a[0].1.mavtype,
            MavMissionResult::MAV_MISSION_INVALID_SEQUENCE
        );
        // A snapshot survives an upload that completes mid-download.
        out.clear();
        p.handle(4, &GCS, &request_list(MISSION), 0, &mut ok, &mut out);
        let new: Vec<_> = (0..1).map(|s| wp(s, 42)).collect();
        upload(&mut p, &new, &mut ok);
        out.clear();
        p.handle(4, &GCS, &request_int(2), 0, &mut ok, &mut out);
        match &out[0].msg {
            MavMessage::MISSION_ITEM_INT(i) => assert_eq!(i.x, three()[2].x),
            other => panic!("{other:?}"),
        }
        // ... until it idles out; then the live mission answers.
        p.poll(MissionProtocol::DOWNLOAD_IDLE_MS, &mut out);
        out.clear();
        p.handle(4, &GCS, &request_int(0), 20_000, &mut ok, &mut out);
        match &out[0].msg {
            MavMessage::MISSION_ITEM_INT(i) => assert_eq!(i.x, 42),
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn clear_all_is_validated_like_an_empty_upload() {
        let mut p = proto();
        upload(&mut p, &three(), &mut ok);
        // Refused (e.g. flying it): DENIED, mission kept.
        let mut out = Vec::new();
        let mut flying = |l: &[MISSION_ITEM_INT_DATA]| {
            assert!(l.is_empty());
            Err((
                MavMissionResult::MAV_MISSION_DENIED,
                "cannot clear: flying the mission".to_string(),
            ))
        };
        let ev = p.handle(1, &GCS, &clear(MISSION), 0, &mut flying, &mut out);
        assert_eq!(ev, None);
        assert_eq!(
            acks(&out)[0].1.mavtype,
            MavMissionResult::MAV_MISSION_DENIED
        );
        assert_eq!(texts(&out).len(), 1);
        assert_eq!(p.items.len(), 3);
        // Accepted.
        out.clear();
        let ev = p.handle(1, &GCS, &clear(MISSION), 0, &mut ok, &mut out);
        assert_eq!(ev, Some(MissionEvent::Cleared));
        let a = acks(&out);
        assert_eq!(a.len(), 1);
        assert_eq!(a[0].1.mavtype, MavMissionResult::MAV_MISSION_ACCEPTED);
        assert!(p.items.is_empty());
        assert_eq!(p.opaque_id(), 0);
        match p.mission_current() {
            MavMessage::MISSION_CURRENT(m) => {
                assert_eq!(m.total, u16::MAX);
                assert_eq!(m.mission_state, MissionState::MISSION_STATE_NO_MISSION);
            }
            other => panic!("{other:?}"),
        }
        // MISSION_COUNT 0 clears too; ALL is acked with its own type.
        upload(&mut p, &three(), &mut ok);
        out.clear();
        let ev = p.handle(1, &GCS, &count(0), 0, &mut ok, &mut out);
        assert_eq!(ev, Some(MissionEvent::Cleared));
        assert_eq!(
            acks(&out)[0].1.mavtype,
            MavMissionResult::MAV_MISSION_ACCEPTED
        );
        out.clear();
        let all = MavMissionType::MAV_MISSION_TYPE_ALL;
        assert_eq!(
            p.handle(1, &GCS, &clear(all), 0, &mut ok, &mut out),
            Some(MissionEvent::Cleared)
        );
        assert_eq!(acks(&out)[0].1.mission_type, all);
    }

    #[test]
    fn set_current() {
        let mut p = proto();
        upload(&mut p, &three(), &mut ok);
        let set = |seq| {
            MavMessage::MISSION_SET_CURRENT(MISSION_SET_CURRENT_DATA {
                seq,
                target_system: 1,
                target_component: 1,
            })
        };
        let mut out = Vec::new();
        let ev = p.handle(1, &GCS, &set(2), 0, &mut ok, &mut out);
        assert_eq!(ev, Some(MissionEvent::SetCurrent(2)));
        assert_eq!(p.current, 2);
        match &out[..] {
            [Reply {
                peer: ALL_PEERS,
                msg: MavMessage::MISSION_CURRENT(m),
            }] => assert_eq!((m.seq, m.total), (2, 3)),
            other => panic!("{other:?}"),
        }
        // Download marks item 2 current.
        let (_, items) = download(&mut p, 1);
        let flags: Vec<u8> = items.iter().map(|i| i.current).collect();
        assert_eq!(flags, vec![0, 0, 1]);
        // Out of range: a broadcast STATUSTEXT, no change.
        out.clear();
        let ev = p.handle(1, &GCS, &set(3), 0, &mut ok, &mut out);
        assert_eq!(ev, None);
        assert_eq!(p.current, 2);
        assert_eq!(
            texts(&out),
            vec![(ALL_PEERS, "set current: no item 3 (3 items)".to_string())]
        );
        assert_eq!(out.len(), 1);
    }

    #[test]
    fn fence_and_rally_are_empty_and_unsupported() {
        let mut p = proto();
        for t in [
            MavMissionType::MAV_MISSION_TYPE_FENCE,
            MavMissionType::MAV_MISSION_TYPE_RALLY,
        ] {
            let mut out = Vec::new();
            p.handle(1, &GCS, &request_list(t), 0, &mut ok, &mut out);
            match &out[..] {
                [Reply {
                    msg: MavMessage::MISSION_COUNT(c),
                    ..
                }] => assert_eq!((c.count, c.mission_type, c.opaque_id), (0, t, 0)),
                other => panic!("{other:?}"),
            }
            out.clear();
            p.handle(1, &GCS, &count_of(4, t), 0, &mut ok, &mut out);
            let a = acks(&out);
            assert_eq!(a.len(), 1);
            assert_eq!(a[0].1.mavtype, MavMissionResult::MAV_MISSION_UNSUPPORTED);
            assert_eq!(a[0].1.mission_type, t);
            assert!(requests(&out).is_empty());
            out.clear();
            p.handle(1, &GCS, &count_of(0, t), 0, &mut ok, &mut out);
            assert_eq!(
                acks(&out)[0].1.mavtype,
                MavMissionResult::MAV_MISSION_ACCEPTED
            );
            out.clear();
            p.handle(1, &GCS, &clear(t), 0, &mut ok, &mut out);
            assert_eq!(
                acks(&out)[0].1.mavtype,
                MavMissionResult::MAV_MISSION_ACCEPTED
            );
        }
        assert!(p.upload.is_none());
    }

    #[test]
    fn legacy_upload_is_converted_and_asked_with_mission_request() {
        let mut p = proto();
        let legacy = |seq| {
            MavMessage::MISSION_ITEM(MISSION_ITEM_DATA {
                x: 32.9858,
                y: -96.75,
                z: 2.0,
                seq,
                command: MavCmd::MAV_CMD_NAV_WAYPOINT,
                target_system: 1,
                target_component: 1,
                frame: MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT,
                autocontinue: 1,
                ..Default::default()
            })
        };
        let mut out = Vec::new();
        p.handle(1, &GCS, &count(2), 0, &mut ok, &mut out);
        p.handle(1, &GCS, &legacy(0), 0, &mut ok, &mut out);
        let ev = p.handle(1, &GCS, &legacy(1), 0, &mut ok, &mut out);
        assert!(matches!(ev, Some(MissionEvent::Uploaded { count: 2, .. })));
        assert!(matches!(out[0].msg, MavMessage::MISSION_REQUEST_INT(_)));
        match &out[1].msg {
            MavMessage::MISSION_REQUEST(r) => assert_eq!(r.seq, 1),
            other => panic!("{other:?}"),
        }
        // The f32 latitude's own value (legacy items carry only ~7 digits).
        let lat_e7 = (f64::from(32.9858f32) * 1e7).round() as i32;
        assert_eq!(p.items[0].x, lat_e7);
        assert!((lat_e7 - 329_858_000).abs() < 40);
        assert_eq!(p.items[0].y, -967_500_000);
    }

    #[test]
    fn gcs_ack_unsupported_switches_request_type_and_error_cancels() {
        let mut p = proto();
        let mut out = Vec::new();
        p.handle(1, &GCS, &count(2), 0, &mut ok, &mut out);
        p.handle(
            1,
            &GCS,
            &gcs_ack(MavMissionResult::MAV_MISSION_UNSUPPORTED),
            0,
            &mut ok,
            &mut out,
        );
        assert!(matches!(out[1].msg, MavMessage::MISSION_REQUEST(_)));
        assert!(p.upload.is_some());
        p.handle(
            1,
            &GCS,
            &gcs_ack(MavMissionResult::MAV_MISSION_OPERATION_CANCELLED),
            0,
            &mut ok,
            &mut out,
        );
        assert!(p.upload.is_none());
        assert_eq!(out.len(), 2, "a cancel gets no answer");
    }

    #[test]
    fn a_repeated_last_item_is_re_acknowledged() {
        let mut p = proto();
        let list = three();
        let (out, _) = upload(&mut p, &list, &mut ok);
        let id = acks(&out)[0].1.opaque_id;
        let mut out = Vec::new();
        let ev = p.handle(1, &GCS, &item(&list[2]), 0, &mut ok, &mut out);
        assert_eq!(ev, None);
        let a = acks(&out);
        assert_eq!(a.len(), 1);
        assert_eq!(a[0].1.mavtype, MavMissionResult::MAV_MISSION_ACCEPTED);
        assert_eq!(a[0].1.opaque_id, id);
        assert!(texts(&out).is_empty());
    }

    #[test]
    fn plan_ids_follow_content() {
        let a = three();
        let mut b = three();
        assert_eq!(plan_id(&a), plan_id(&b));
        b[1].z = 1.75;
        assert_ne!(plan_id(&a), plan_id(&b));
        // Target ids and the current flag do not count.
        let mut c = three();
        c[0].target_system = 9;
        c[2].current = 1;
        assert_eq!(plan_id(&a), plan_id(&c));
        assert_eq!(plan_id(&[]), 0);
    }

    #[test]
    fn messages_for_another_system_are_ignored() {
        let mut p = proto();
        let mut out = Vec::new();
        let m = MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
            count: 2,
            target_system: 7,
            target_component: 1,
            mission_type: MISSION,
            opaque_id: 0,
        });
        assert_eq!(p.handle(1, &GCS, &m, 0, &mut ok, &mut out), None);
        let m = MavMessage::MISSION_CLEAR_ALL(MISSION_CLEAR_ALL_DATA {
            target_system: 7,
            target_component: 0,
            mission_type: MISSION,
        });
        assert_eq!(p.handle(1, &GCS, &m, 0, &mut ok, &mut out), None);
        assert!(out.is_empty());
        assert!(p.upload.is_none());
    }
}
