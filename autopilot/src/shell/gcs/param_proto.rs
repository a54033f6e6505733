//! The MAVLink parameter microservice (<https://mavlink.io/en/services/parameter.html>)
//! over the [`ParamTable`], as PX4 speaks it.
//!
//! A synchronous state machine with no sockets and no clock: the router hands
//! it each PARAM_* message with the peer it came from, and sends the
//! [`Reply`]s it pushes. [`ParamProtocol::poll`], called once per control
//! tick, drains queued PARAM_REQUEST_LIST answers a few at a time so a list
//! request never floods a link or stalls a tick.
//!
//! Decisions (each also documented where it is made):
//!
//! * **Value encoding.** We announce ourselves as PX4 (HEARTBEAT autopilot), so
//!   ground stations expect PX4's *bytewise* encoding: an INT32 parameter's
//!   PARAM_VALUE carries the integer's four bytes in the float field (QGC and
//!   MAVSDK decode it that way for PX4). We always send bytewise. On PARAM_SET
//!   we accept both bytewise (QGC, MAVSDK, PX4 itself) and C-cast (pymavlink's
//!   `param_set_send(name, 1, INT32)` sends 1.0; MAVProxy does the same), see
//!   [`decode_set_value`].
//! * **Replies.** A successful PARAM_SET is answered with one PARAM_VALUE to
//!   [`ALL_PEERS`] (the requester included): the spec and PX4 broadcast it so
//!   every ground station's cache stays right. A refused one answers only the
//!   requester, with the unchanged value (so its cache is corrected and its
//!   retry loop ends) plus a STATUSTEXT (WARNING) saying why.
//! * **Unknown parameters.** PX4 sends no PARAM_VALUE (there is no value to
//!   send); we do the same and add a STATUSTEXT (WARNING) to the requester so
//!   a human sees why the read timed out.
//! * **Lists** go to the requester only, in index order, at most
//!   [`ParamProtocol::DEFAULT_BURST`] per poll; a second PARAM_REQUEST_LIST
//!   from the same peer restarts its list.

use crate::params::{ParamDef, ParamError, ParamTable, ParamType};
use mavlink::dialects::common::{
    MavMessage, MavParamType, MavSeverity, PARAM_REQUEST_READ_DATA, PARAM_SET_DATA,
    PARAM_VALUE_DATA, STATUSTEXT_DATA,
};
use mavlink::types::CharArray;
use std::collections::VecDeque;

/// `Reply::peer` value meaning "every peer the router knows".
pub const ALL_PEERS: usize = usize::MAX;

/// One message for the router to send: to `peer` (an id the router chose when
/// it handed us the request), or to every peer when `peer == ALL_PEERS`.
#[derive(Debug, Clone, PartialEq)]
pub struct Reply {
    pub peer: usize,
    pub msg: MavMessage,
}

/// Our MAVLink identity. Handlers use `system` to drop requests explicitly
/// addressed to another system (0 = broadcast is ours too).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Ids {
    pub system: u8,
    pub component: u8,
}

impl Ids {
    /// Whether a message with this `target_system` is for us (0 or ours).
    pub fn is_for_us(&self, target_system: u8) -> bool {
        target_system == 0 || target_system == self.system
    }
}

/// What the router must act on after a message: a parameter whose value
/// changed (apply gains, log it). A set that leaves the value as it was
/// (same value sent again) reports nothing.
#[derive(Debug, Clone, PartialEq)]
pub enum ParamEvent {
    Changed {
        name: &'static str,
        old: f64,
        new: f64,
    },
    /// A PARAM_SET was refused (the STATUSTEXT's reason), for events.log.
    Refused { reason: String },
}

/// Ids for chunked (long) STATUSTEXTs. A chunked text needs an id that no other
/// chunked text in flight from this component uses; each protocol draws from
/// its own range so two modules never collide. Id 0 means "single chunk".
#[derive(Debug, Clone)]
pub struct TextIds {
    next: u16,
    first: u16,
    last: u16,
}

impl TextIds {
    /// Ids `first..=last` (`first` ≥ 1), reused round-robin.
    pub const fn new(first: u16, last: u16) -> Self {
        let first = if first == 0 { 1 } else { first };
        let last = if last < first { first } else { last };
        Self {
            next: first,
            first,
            last,
        }
    }

    /// The next id of the range.
    pub fn next_id(&mut self) -> u16 {
        let id = self.next;
        self.next = if id >= self.last { self.first } else { id + 1 };
        id
    }
}

/// STATUSTEXT's text field length.
const TEXT_LEN: usize = 50;
/// Longest text we send (in chunks): longer ones are cut. Enough for every
/// error text here (ParamError texts are at most 100 chars).
const TEXT_MAX: usize = 4 * TEXT_LEN;

/// A STATUSTEXT (or, for texts over 50 bytes, its chunks, MAVLink 2's `id` /
/// `chunk_seq` extension: QGC and MAVSDK reassemble them). Chunks split at
/// char boundaries; a text that fills its last chunk exactly gets an empty
/// final chunk, because receivers take a NUL in the text as "last chunk".
pub fn statustext(severity: MavSeverity, text: &str, ids: &mut TextIds) -> Vec<MavMessage> {
    let text = cut(text, TEXT_MAX);
    let mut chunks: Vec<&str> = Vec::new();
    let mut rest = text;
    while !rest.is_empty() {
        let n = floor_char_boundary(rest, TEXT_LEN);
        let (head, tail) = rest.split_at(n);
        chunks.push(head);
        rest = tail;
    }
    if chunks.is_empty() {
        chunks.push("");
    }
    let id = if chunks.len() > 1 { ids.next_id() } else { 0 };
    if chunks.len() > 1 && chunks.last().is_some_and(|c| c.len() == TEXT_LEN) {
        chunks.push("");
    }
    chunks
        .iter()
        .enumerate()
        .map(|(i, chunk)| {
            MavMessage::STATUSTEXT(STATUSTEXT_DATA {
                severity,
                text: CharArray::from(*chunk),
                id,
                chunk_seq: u8::try_from(i).unwrap_or(u8::MAX),
            })
        })
        .collect()
}

/// Pushes [`statustext`] for `peer`.
pub fn push_statustext(
    out: &mut Vec<Reply>,
    peer: usize,
    severity: MavSeverity,
    text: &str,
    ids: &mut TextIds,
) {
    for msg in statustext(severity, text, ids) {
        out.push(Reply { peer, msg });
    }
}

/// `s` cut to at most `max` bytes at a char boundary.
fn cut(s: &str, max: usize) -> &str {
    &s[..floor_char_boundary(s, max)]
}

/// Largest `i <= max` that is a char boundary of `s` (`str::floor_char_boundary`
/// is not stable on our MSRV).
fn floor_char_boundary(s: &str, max: usize) -> usize {
    if max >= s.len() {
        return s.len();
    }
    let mut i = max;
    while i > 0 && !s.is_char_boundary(i) {
        i -= 1;
    }
    i
}

/// A MAVLink param_id as text: up to the first NUL, all 16 bytes when there is
/// none (a 16-character name has no terminator). None if not UTF-8: no such
/// name can be in the table.
fn param_id_str(id: &CharArray<16>) -> Option<&str> {
    id.to_str().ok()
}

/// The wire type of a table parameter (the same number as `ParamType::mav_type`).
fn mav_param_type(ty: ParamType) -> MavParamType {
    match ty {
        ParamType::Real32 => MavParamType::MAV_PARAM_TYPE_REAL32,
        ParamType::Int32 => MavParamType::MAV_PARAM_TYPE_INT32,
    }
}

/// The float field of a PARAM_VALUE for `value`: REAL32 as the f32, INT32
/// bytewise (the i32's bytes reinterpreted), as PX4 sends it.
fn encode_value(ty: ParamType, value: f64) -> f32 {
    match ty {
        ParamType::Real32 => value as f32,
        // Table values of INT32 parameters are integers inside small ranges, so
        // the saturating cast is exact.
        ParamType::Int32 => f32::from_bits((value as i32) as u32),
    }
}

/// The value a PARAM_SET asks for, decoded by the *parameter's* type (the
/// table is the authority; the message's `param_type` only says how an integer
/// was packed). Err is the refusal text.
///
/// * REAL32 parameter: the float, if the set was sent as REAL32. Sent as an
///   integer type it is refused ("type mismatch"), as PX4 does: no client
///   encodes a float parameter that way except by mistake.
/// * INT32 parameter sent as REAL32 (pymavlink's default type): the float,
///   C-cast; the table then refuses a fractional value.
/// * INT32 parameter sent as an integer type of ≤ 32 bits: both encodings are
///   in use, and they cannot collide for the values we hold. The rule:
///   1. if the bytewise integer lies in the parameter's range, it is the value
///      (a bytewise small integer is a zero or subnormal float, which no C-cast
///      client sends for an integer ≥ 1);
///   2. else if the float is ±0 or a normal number, it is a C-cast value
///      (1.0 read bytewise is 1065353216, outside every INT32 range here);
///   3. else the bytewise integer (so the refusal names the integer sent).
/// * 64-bit types cannot travel in a 4-byte field: refused.
fn decode_set_value(def: &ParamDef, sent: MavParamType, raw: f32) -> Result<f64, String> {
    use MavParamType::*;
    match def.ty {
        ParamType::Real32 => match sent {
            MAV_PARAM_TYPE_REAL32 => Ok(f64::from(raw)),
            other => Err(format!(
                "{}: sent as {}, is REAL32",
                def.name,
                type_name(other)
            )),
        },
        ParamType::Int32 => {
            let bytewise = match sent {
                MAV_PARAM_TYPE_REAL32 => return Ok(f64::from(raw)),
                MAV_PARAM_TYPE_UINT8 => f64::from(raw.to_bits() as u8),
                MAV_PARAM_TYPE_INT8 => f64::from(raw.to_bits() as u8 as i8),
                MAV_PARAM_TYPE_UINT16 => f64::from(raw.to_bits() as u16),
                MAV_PARAM_TYPE_INT16 => f64::from(raw.to_bits() as u16 as i16),
                MAV_PARAM_TYPE_UINT32 => f64::from(raw.to_bits()),
                MAV_PARAM_TYPE_INT32 => f64::from(raw.to_bits() as i32),
                other => {
                    return Err(format!(
                        "{}: sent as {}, is INT32",
                        def.name,
                        type_name(other)
                    ))
                }
            };
            if bytewise >= def.min && bytewise <= def.max {
                Ok(bytewise)
            } else if raw == 0.0 {
                Ok(0.0)
            } else if raw.is_normal() {
                Ok(f64::from(raw))
            } else {
                Ok(bytewise)
            }
        }
    }
}

fn type_name(t: MavParamType) -> &'static str {
    use MavParamType::*;
    match t {
        MAV_PARAM_TYPE_UINT8 => "UINT8",
        MAV_PARAM_TYPE_INT8 => "INT8",
        MAV_PARAM_TYPE_UINT16 => "UINT16",
        MAV_PARAM_TYPE_INT16 => "INT16",
        MAV_PARAM_TYPE_UINT32 => "UINT32",
        MAV_PARAM_TYPE_INT32 => "INT32",
        MAV_PARAM_TYPE_UINT64 => "UINT64",
        MAV_PARAM_TYPE_INT64 => "INT64",
        MAV_PARAM_TYPE_REAL32 => "REAL32",
        MAV_PARAM_TYPE_REAL64 => "REAL64",
    }
}

/// A PARAM_VALUE for parameter `index` of `table` holding `value`.
pub fn param_value(table: &ParamTable, index: usize, def: &ParamDef, value: f64) -> MavMessage {
    MavMessage::PARAM_VALUE(PARAM_VALUE_DATA {
        param_value: encode_value(def.ty, value),
        param_count: u16::try_from(table.len()).unwrap_or(u16::MAX),
        param_index: u16::try_from(index).unwrap_or(u16::MAX),
        param_id: CharArray::from(def.name),
        param_type: mav_param_type(def.ty),
    })
}

/// One peer's PARAM_REQUEST_LIST in progress: the next index to send.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct ListCursor {
    peer: usize,
    next: usize,
}

/// The parameter protocol state: queued list answers.
#[derive(Debug, Clone)]
pub struct ParamProtocol {
    ids: Ids,
    burst: usize,
    lists: VecDeque<ListCursor>,
    text_ids: TextIds,
}

impl ParamProtocol {
    /// PARAM_VALUEs sent per [`poll`](Self::poll): 10 per 2 ms tick is 5000/s,
    /// so the whole table (~35) leaves in four ticks, yet one tick never sends
    /// more than ~370 bytes. (PX4 sends up to 20 per iteration on UDP.)
    pub const DEFAULT_BURST: usize = 10;

    pub fn new(ids: Ids) -> Self {
        Self::with_burst(ids, Self::DEFAULT_BURST)
    }

    /// As [`new`](Self::new) with `burst` PARAM_VALUEs per poll (at least 1).
    pub fn with_burst(ids: Ids, burst: usize) -> Self {
        Self {
            ids,
            burst: burst.max(1),
            lists: VecDeque::new(),
            // 0x8000-0xbfff: missions (mission_proto.rs); 0xc000-: the router.
            text_ids: TextIds::new(1, 0x7fff),
        }
    }

    /// PARAM_VALUEs still queued for list requests.
    #[cfg(test)]
    fn pending(&self, table: &ParamTable) -> usize {
        self.lists
            .iter()
            .map(|c| table.len().saturating_sub(c.next))
            .sum()
    }

    /// Forgets the queued list of a peer that went away.
    pub fn drop_peer(&mut self, peer: usize) {
        self.lists.retain(|c| c.peer != peer);
    }

    /// Handles one message from `peer`. Messages other than PARAM_REQUEST_LIST,
    /// PARAM_REQUEST_READ and PARAM_SET, and those addressed to another system,
    /// are ignored. Replies go to `out`; the return value says whether a
    /// parameter changed.
    pub fn handle(
        &mut self,
        peer: usize,
        msg: &MavMessage,
        table: &mut ParamTable,
        out: &mut Vec<Reply>,
    ) -> Option<ParamEvent> {
        match msg {
            MavMessage::PARAM_REQUEST_LIST(m) if self.ids.is_for_us(m.target_system) => {
                self.drop_peer(peer);
                self.lists.push_back(ListCursor { peer, next: 0 });
                None
            }
            MavMessage::PARAM_REQUEST_READ(m) if self.ids.is_for_us(m.target_system) => {
                self.read(peer, m, table, out);
                None
            }
            MavMessage::PARAM_SET(m) if self.ids.is_for_us(m.target_system) => {
                self.set(peer, m, table, out)
            }
            _ => None,
        }
    }

    /// Sends up to the burst size of queued list PARAM_VALUEs, taking the
    /// peers in turn so one list does not starve another. Values are read when
    /// sent, so a list always shows the table as it is now.
    pub fn poll(&mut self, table: &ParamTable, out: &mut Vec<Reply>) {
        let mut sent = 0;
        while sent < self.burst {
            let Some(mut cursor) = self.lists.pop_front() else {
                break;
            };
            if let Some((def, value)) = table.get_index(cursor.next) {
                out.push(Reply {
                    peer: cursor.peer,
                    msg: param_value(table, cursor.next, def, value),
                });
                sent += 1;
                cursor.next += 1;
            }
            if cursor.next < table.len() {
                self.lists.push_back(cursor);
            }
        }
    }

    /// PARAM_REQUEST_READ: by name when `param_index` is negative (the spec
    /// says −1; PX4 takes any negative), else by index.
    fn read(
        &mut self,
        peer: usize,
        m: &PARAM_REQUEST_READ_DATA,
        table: &ParamTable,
        out: &mut Vec<Reply>,
    ) {
        let found = if m.param_index < 0 {
            param_id_str(&m.param_id)
                .and_then(|name| table.get(name))
                .and_then(|(i, _)| table.get_index(i).map(|(d, v)| (i, d, v)))
        } else {
            let i = usize::from(m.param_index.unsigned_abs());
            table.get_index(i).map(|(d, v)| (i, d, v))
        };
        match found {
            Some((i, def, value)) => out.push(Reply {
                peer,
                msg: param_value(table, i, def, value),
            }),
            None => {
                let what = if m.param_index < 0 {
                    format!("'{}'", shown_id(&m.param_id))
                } else {
                    format!("index {} (of {})", m.param_index, table.len())
                };
                push_statustext(
                    out,
                    peer,
                    MavSeverity::MAV_SEVERITY_WARNING,
                    &format!("param read: no parameter {what}"),
                    &mut self.text_ids,
                );
            }
        }
    }

    /// PARAM_SET: decode by the parameter's type, apply through the table's
    /// checks, broadcast the result or refuse with the old value and a reason.
    fn set(
        &mut self,
        peer: usize,
        m: &PARAM_SET_DATA,
        table: &mut ParamTable,
        out: &mut Vec<Reply>,
    ) -> Option<ParamEvent> {
        let found = param_id_str(&m.param_id)
            .and_then(|name| table.get(name))
            .and_then(|(i, old)| table.get_index(i).map(|(d, _)| (i, d, old)));
        let Some((index, def, old)) = found else {
            let reason = ParamError::Unknown(shown_id(&m.param_id)).to_string();
            push_statustext(
                out,
                peer,
                MavSeverity::MAV_SEVERITY_WARNING,
                &reason,
                &mut self.text_ids,
            );
            return Some(ParamEvent::Refused { reason });
        };
        let result = decode_set_value(def, m.param_type, m.param_value)
            .and_then(|v| table.set(def.name, v).map_err(|e| e.to_string()));
        match result {
            Ok(new) => {
                out.push(Reply {
                    peer: ALL_PEERS,
                    msg: param_value(table, index, def, new),
                });
                (new.to_bits() != old.to_bits()).then_some(ParamEvent::Changed {
                    name: def.name,
                    old,
                    new,
                })
            }
            Err(reason) => {
                out.push(Reply {
                    peer,
                    msg: param_value(table, index, def, old),
                });
                push_statustext(
                    out,
                    peer,
                    MavSeverity::MAV_SEVERITY_WARNING,
                    &reason,
                    &mut self.text_ids,
                );
                Some(ParamEvent::Refused { reason })
            }
        }
    }
}

/// A param_id for an error message: its text, or its bytes escaped when it is
/// not UTF-8.
fn shown_id(id: &CharArray<16>) -> String {
    match param_id_str(id) {
        Some(s) => s.to_string(),
        None => id
            .iter()
            .take_while(|b| **b != 0)
            .map(|b| std::ascii::escape_default(*b).to_string())
            .collect(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Config;
    use crate::params::{definitions, ExtraParams};
    use mavlink::dialects::common::PARAM_REQUEST_LIST_DATA;

    const IDS: Ids = Ids {
        system: 1,
        component: 1,
    };

    fn table() -> ParamTable {
        ParamTable::new(Config::default(), ExtraParams::default())
    }

    fn list_request() -> MavMessage {
        MavMessage::PARAM_REQUEST_LIST(PARAM_REQUEST_LIST_DATA {
            target_system: 1,
            target_component: 1,
        })
    }

    fn set_msg(name: &str, value: f32, ty: MavParamType) -> MavMessage {
        MavMessage::PARAM_SET(PARAM_SET_DATA {
            param_value: value,
            target_system: 1,
            target_component: 1,
            param_id: CharArray::from(name),
            param_type: ty,
        })
    }

    fn read_msg(name: &str, index: i16) -> MavMessage {
        MavMessage::PARAM_REQUEST_READ(PARAM_REQUEST_READ_DATA {
            param_index: index,
            target_system: 1,
            target_component: 1,
            param_id: CharArray::from(name),
        })
    }

    fn values(out: &[Reply]) -> Vec<(usize, PARAM_VALUE_DATA)> {
        out.iter()
            .filter_map(|r| match &r.msg {
                MavMessage::PARAM_VALUE(v) => Some((r.peer, v.clone())),
                _ => None,
            })
            .collect()
    }

    fn texts(out: &[Reply]) -> Vec<(usize, MavSeverity, String)> {
        out.iter()
            .filter_map(|r| match &r.msg {
                MavMessage::STATUSTEXT(s) => {
                    Some((r.peer, s.severity, s.text.to_str().unwrap().to_string()))
                }
                _ => None,
            })
            .collect()
    }

    fn int_bits(v: i32) -> f32 {
        f32::from_bits(v as u32)
    }

    #[test]
    fn request_list_yields_every_index_exactly_once_in_order() {
        let mut t = table();
        let mut p = ParamProtocol::new(IDS);
        let mut out = Vec::new();
        assert_eq!(p.handle(7, &list_request(), &mut t, &mut out), None);
        assert!(out.is_empty(), "lists are sent by poll, not handle");
        assert_eq!(p.pending(&t), t.len());
        let mut polls = 0;
        while p.pending(&t) > 0 {
            let before = out.len();
            p.poll(&t, &mut out);
            assert!(out.len() - before <= ParamProtocol::DEFAULT_BURST);
            polls += 1;
            assert!(polls < 100);
        }
        assert_eq!(polls, t.len().div_ceil(ParamProtocol::DEFAULT_BURST));
        let vals = values(&out);
        assert_eq!(vals.len(), t.len());
        for (i, (peer, v)) in vals.iter().enumerate() {
            let def = &definitions()[i];
            assert_eq!(*peer, 7);
            assert_eq!(usize::from(v.param_index), i);
            assert_eq!(usize::from(v.param_count), t.len());
            assert_eq!(v.param_id.to_str().unwrap(), def.name);
            assert_eq!(v.param_type as u8, def.ty.mav_type());
            let (_, held) = t.get_index(i).unwrap();
            assert_eq!(
                v.param_value.to_bits(),
                encode_value(def.ty, held).to_bits()
            );
        }
        // Nothing more once done.
        out.clear();
        p.poll(&t, &mut out);
        assert!(out.is_empty());
    }

    #[test]
    fn int32_values_are_bytewise_in_lists() {
        let mut t = table();
        t.set("CTRL_TYPE", 1.0).unwrap();
        let (i, _) = t.get("CTRL_TYPE").unwrap();
        let (def, v) = t.get_index(i).unwrap();
        match param_value(&t, i, def, v) {
            MavMessage::PARAM_VALUE(pv) => {
                assert_eq!(pv.param_type, MavParamType::MAV_PARAM_TYPE_INT32);
                assert_eq!(pv.param_value.to_bits(), 1);
            }
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn two_peers_share_the_burst_and_a_repeat_restarts() {
        let mut t = table();
        let mut p = ParamProtocol::with_burst(IDS, 4);
        let mut out = Vec::new();
        p.handle(1, &list_request(), &mut t, &mut out);
        p.handle(2, &list_request(), &mut t, &mut out);
        p.poll(&t, &mut out);
        let peers: Vec<usize> = out.iter().map(|r| r.peer).collect();
        assert_eq!(peers, vec![1, 2, 1, 2]);
        // Peer 1 asks again: its list starts over, peer 2's continues.
        p.handle(1, &list_request(), &mut t, &mut out);
        while p.pending(&t) > 0 {
            p.poll(&t, &mut out);
        }
        let vals = values(&out);
        let idx = |peer| -> Vec<u16> {
            vals.iter()
                .filter(|(p, _)| *p == peer)
                .map(|(_, v)| v.param_index)
                .collect()
        };
        let n = t.len() as u16;
        let mut want1: Vec<u16> = vec![0, 1];
        want1.extend(0..n);
        assert_eq!(idx(1), want1);
        assert_eq!(idx(2), (0..n).collect::<Vec<_>>());
    }

    #[test]
    fn read_by_name_and_by_index() {
        let mut t = table();
        let mut p = ParamProtocol::new(IDS);
        let mut out = Vec::new();
        p.handle(3, &read_msg("RGTC_KX", -1), &mut t, &mut out);
        let (i, v) = t.get("RGTC_KX").unwrap();
        let vals = values(&out);
        assert_eq!(vals.len(), 1);
        assert_eq!(vals[0].0, 3);
        assert_eq!(usize::from(vals[0].1.param_index), i);
        assert_eq!(vals[0].1.param_value, v as f32);
        // By index: the id is ignored.
        out.clear();
        p.handle(3, &read_msg("garbage", 2), &mut t, &mut out);
        let vals = values(&out);
        assert_eq!(vals.len(), 1);
        assert_eq!(vals[0].1.param_index, 2);
        assert_eq!(vals[0].1.param_id.to_str().unwrap(), definitions()[2].name);
    }

    #[test]
    fn unknown_read_sends_no_value_but_a_warning() {
        let mut t = table();
        let mut p = ParamProtocol::new(IDS);
        let mut out = Vec::new();
        p.handle(3, &read_msg("NOPE", -1), &mut t, &mut out);
        p.handle(3, &read_msg("", 999), &mut t, &mut out);
        assert!(values(&out).is_empty());
        let tx = texts(&out);
        assert_eq!(tx.len(), 2);
        assert_eq!(tx[0].0, 3);
        assert_eq!(tx[0].1, MavSeverity::MAV_SEVERITY_WARNING);
        assert!(tx[0].2.contains("'NOPE'"), "{}", tx[0].2);
        assert!(tx[1].2.contains("index 999"), "{}", tx[1].2);
    }

    #[test]
    fn set_real32_broadcasts_and_reports_the_change() {
        let mut t = table();
        let mut p = ParamProtocol::new(IDS);
        let mut out = Vec::new();
        let (i, old) = t.get("LARS_X_K1").unwrap();
        let ev = p.handle(
            4,
            &set_msg("LARS_X_K1", 4.5, MavParamType::MAV_PARAM_TYPE_REAL32),
            &mut t,
            &mut out,
        );
        assert_eq!(
            ev,
            Some(ParamEvent::Changed {
                name: "LARS_X_K1",
                old,
                new: 4.5
            })
        );
        assert_eq!(t.get("LARS_X_K1").unwrap().1, 4.5);
        let vals = values(&out);
        assert_eq!(vals.len(), 1);
        assert_eq!(vals[0].0, ALL_PEERS);
        assert_eq!(usize::from(vals[0].1.param_index), i);
        assert_eq!(vals[0].1.param_value, 4.5);
        assert!(texts(&out).is_empty());
        // The same value again: still acknowledged, but no change event.
        out.clear();
        let ev = p.handle(
            4,
            &set_msg("LARS_X_K1", 4.5, MavParamType::MAV_PARAM_TYPE_REAL32),
            &mut t,
            &mut out,
        );
        assert_eq!(ev, None);
        assert_eq!(values(&out).len(), 1);
    }

    #[test]
    fn refused_sets_return_the_unchanged_value_and_a_warning() {
        let cases: [(&str, f32, MavParamType, &str); 5] = [
            (
                "LARS_X_K1",
                f32::NAN,
                MavParamType::MAV_PARAM_TYPE_REAL32,
                "LARS_X_K1: value is not finite",
            ),
            (
                "LARS_TILT_MAX",
                95.0,
                MavParamType::MAV_PARAM_TYPE_REAL32,
                "LARS_TILT_MAX: 95 not in [1, 79]",
            ),
            (
                "CTRL_TYPE",
                0.5,
                MavParamType::MAV_PARAM_TYPE_REAL32,
                "CTRL_TYPE: 0.5 is not an integer",
            ),
            (
                "CTRL_TYPE",
                int_bits(5),
                MavParamType::MAV_PARAM_TYPE_INT32,
                "CTRL_TYPE: 5 not in [0, 1]",
            ),
            (
                "LARS_X_K1",
                int_bits(3),
                MavParamType::MAV_PARAM_TYPE_INT32,
                "LARS_X_K1: sent as INT32, is REAL32",
            ),
        ];
        for (name, value, ty, why) in cases {
            let mut t = table();
            let before = t.clone();
            let mut p = ParamProtocol::new(IDS);
            let mut out = Vec::new();
            let (i, old) = t.get(name).unwrap();
            let ev = p.handle(9, &set_msg(name, value, ty), &mut t, &mut out);
            assert_eq!(
                ev,
                Some(ParamEvent::Refused {
                    reason: why.to_string()
                }),
                "{name}: the refusal is reported for events.log"
            );
            assert_eq!(t, before, "{name}: table changed");
            let vals = values(&out);
            assert_eq!(vals.len(), 1, "{name}");
            assert_eq!(vals[0].0, 9, "refusals go to the requester only");
            assert_eq!(usize::from(vals[0].1.param_index), i);
            let def = &definitions()[i];
            assert_eq!(
                vals[0].1.param_value.to_bits(),
                encode_value(def.ty, old).to_bits()
            );
            let tx = texts(&out);
            assert_eq!(tx.len(), 1, "{name}");
            assert_eq!(
                tx[0],
                (9, MavSeverity::MAV_SEVERITY_WARNING, why.to_string())
            );
        }
    }

    #[test]
    fn unknown_set_sends_only_a_warning() {
        let mut t = table();
        let mut p = ParamProtocol::new(IDS);
        let mut out = Vec::new();
        let ev = p.handle(
            2,
            &set_msg("NOT_A_PARAM", 1.0, MavParamType::MAV_PARAM_TYPE_REAL32),
            &mut t,
            &mut out,
        );
        assert_eq!(
            ev,
            Some(ParamEvent::Refused {
                reason: "NOT_A_PARAM: no such parameter".into()
            })
        );
        assert!(values(&out).is_empty());
        assert_eq!(
            texts(&out),
            vec![(
                2,
                MavSeverity::MAV_SEVERITY_WARNING,
                "NOT_A_PARAM: no such parameter".to_string()
            )]
        );
    }

    #[test]
    fn int32_set_accepts_bytewise_and_c_cast() {
        // (what the client puts in the float field, the type it claims)
        let encodings = [
            (int_bits(1), MavParamType::MAV_PARAM_TYPE_INT32), // QGC, MAVSDK, PX4
            (1.0, MavParamType::MAV_PARAM_TYPE_INT32),         // pymavlink C-cast
            (1.0, MavParamType::MAV_PARAM_TYPE_REAL32),        // pymavlink default type
            (int_bits(1), MavParamType::MAV_PARAM_TYPE_UINT8), // bytewise, narrower type
        ];
        for (raw, ty) in encodings {
            let mut t = table();
            let mut p = ParamProtocol::new(IDS);
            let mut out = Vec::new();
            assert_eq!(t.get("CTRL_TYPE").unwrap().1, 0.0);
            let ev = p.handle(1, &set_msg("CTRL_TYPE", raw, ty), &mut t, &mut out);
            assert_eq!(
                ev,
                Some(ParamEvent::Changed {
                    name: "CTRL_TYPE",
                    old: 0.0,
                    new: 1.0
                }),
                "{raw:e} as {ty:?}"
            );
            let vals = values(&out);
            assert_eq!(vals.len(), 1);
            assert_eq!(vals[0].1.param_type, MavParamType::MAV_PARAM_TYPE_INT32);
            assert_eq!(vals[0].1.param_value.to_bits(), 1, "reply is bytewise");
        }
        // Zero is zero in both encodings (and -0.0 too).
        for raw in [0.0f32, -0.0] {
            let def = &definitions()[t_index("CTRL_TYPE")];
            assert_eq!(
                decode_set_value(def, MavParamType::MAV_PARAM_TYPE_INT32, raw),
                Ok(0.0)
            );
        }
    }

    fn t_index(name: &str) -> usize {
        table().get(name).unwrap().0
    }

    #[test]
    fn messages_for_another_system_are_ignored() {
        let mut t = table();
        let before = t.clone();
        let mut p = ParamProtocol::new(IDS);
        let mut out = Vec::new();
        let mut m = set_msg("LARS_X_K1", 4.5, MavParamType::MAV_PARAM_TYPE_REAL32);
        if let MavMessage::PARAM_SET(s) = &mut m {
            s.target_system = 2;
        }
        assert_eq!(p.handle(1, &m, &mut t, &mut out), None);
        let list = MavMessage::PARAM_REQUEST_LIST(PARAM_REQUEST_LIST_DATA {
            target_system: 2,
            target_component: 1,
        });
        p.handle(1, &list, &mut t, &mut out);
        p.poll(&t, &mut out);
        assert!(out.is_empty());
        assert_eq!(t, before);
        // Broadcast (0) is for us.
        let list = MavMessage::PARAM_REQUEST_LIST(PARAM_REQUEST_LIST_DATA {
            target_system: 0,
            target_component: 0,
        });
        p.handle(1, &list, &mut t, &mut out);
        assert_eq!(p.pending(&t), t.len());
    }

    #[test]
    fn param_ids_of_16_bytes_have_no_terminator() {
        let id = CharArray::<16>::new(*b"ABCDEFGHIJKLMNOP");
        assert_eq!(param_id_str(&id), Some("ABCDEFGHIJKLMNOP"));
        let id = CharArray::<16>::from("LARS_X_K1");
        assert_eq!(param_id_str(&id), Some("LARS_X_K1"));
        assert_eq!(id[9], 0);
        let bad = CharArray::<16>::new([0xff; 16]);
        assert_eq!(param_id_str(&bad), None);
        assert_eq!(shown_id(&bad).len(), 16 * 4);
    }

    #[test]
    fn long_statustexts_are_chunked() {
        let mut ids = TextIds::new(1, 0x7fff);
        let short = statustext(MavSeverity::MAV_SEVERITY_INFO, "hello", &mut ids);
        assert_eq!(short.len(), 1);
        match &short[0] {
            MavMessage::STATUSTEXT(s) => {
                assert_eq!((s.id, s.chunk_seq), (0, 0));
                assert_eq!(s.text.to_str().unwrap(), "hello");
            }
            other => panic!("{other:?}"),
        }
        let text: String = "é".repeat(40); // 80 bytes, 2-byte chars
        let parts = statustext(MavSeverity::MAV_SEVERITY_WARNING, &text, &mut ids);
        assert_eq!(parts.len(), 2);
        let mut joined = String::new();
        for (k, m) in parts.iter().enumerate() {
            match m {
                MavMessage::STATUSTEXT(s) => {
                    assert_eq!(s.id, 1);
                    assert_eq!(usize::from(s.chunk_seq), k);
                    joined.push_str(s.text.to_str().unwrap());
                }
                other => panic!("{other:?}"),
            }
        }
        assert_eq!(joined, text);
        // Exactly 100 bytes: two full chunks plus an empty terminator chunk.
        let parts = statustext(MavSeverity::MAV_SEVERITY_INFO, &"x".repeat(100), &mut ids);
        assert_eq!(parts.len(), 3);
        if let MavMessage::STATUSTEXT(s) = &parts[0] {
            assert_eq!(s.id, 2, "each chunked text gets a fresh id");
        }
        // Ids wrap inside their range.
        let mut ids = TextIds::new(5, 6);
        assert_eq!([ids.next_id(), ids.next_id(), ids.next_id()], [5, 6, 5]);
    }
}
