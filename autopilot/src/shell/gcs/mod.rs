//! The ground-station side of this stage: a HEARTBEAT once per second of
//! simulation time to each configured UDP peer (QGroundControl listens on 14550).

use autopilot::modes::FlightMode;
use mavlink::dialects::common::{
    MavAutopilot, MavMessage, MavModeFlag, MavState, MavType, HEARTBEAT_DATA,
};
use mavlink::MavHeader;
use std::net::{SocketAddr, UdpSocket};

/// Heartbeat sender on simulation time.
pub struct Gcs {
    socket: Option<UdpSocket>,
    peers: Vec<SocketAddr>,
    system_id: u8,
    next_us: u64,
    seq: u8,
}

impl Gcs {
    /// `peers` as "host:port"; unparsable ones are reported and skipped.
    pub fn new(peers: &[String], system_id: u8) -> Self {
        let peers: Vec<SocketAddr> = peers
            .iter()
            .filter_map(|p| match p.parse() {
                Ok(a) => Some(a),
                Err(e) => {
                    eprintln!("autopilot: ignoring GCS peer '{p}': {e}");
                    None
                }
            })
            .collect();
        let socket = UdpSocket::bind("0.0.0.0:0").ok();
        Self {
            socket,
            peers,
            system_id,
            next_us: 0,
            seq: 0,
        }
    }

    /// Sends a heartbeat when one is due at `t_us`.
    pub fn tick(&mut self, t_us: u64, mode: FlightMode, armed: bool, active: bool) {
        if t_us < self.next_us {
            return;
        }
        self.next_us = t_us + 1_000_000;
        let Some(sock) = &self.socket else { return };
        let mut base = MavModeFlag::from_bits_truncate(mode.base_mode_bits());
        if armed {
            base |= MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED;
        }
        let msg = MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode: mode.custom_mode(),
            mavtype: MavType::MAV_TYPE_QUADROTOR,
            autopilot: MavAutopilot::MAV_AUTOPILOT_PX4,
            base_mode: base,
            system_status: if active {
                MavState::MAV_STATE_ACTIVE
            } else {
                MavState::MAV_STATE_STANDBY
            },
            mavlink_version: 3,
        });
        let header = MavHeader {
            system_id: self.system_id.into(),
            component_id: 1,
            sequence: self.seq,
        };
        self.seq = self.seq.wrapping_add(1);
        let mut buf = Vec::with_capacity(32);
        if mavlink::write_v2_msg(&mut buf, header, &msg).is_ok() {
            for p in &self.peers {
                let _ = sock.send_to(&buf, p);
            }
        }
    }
}
