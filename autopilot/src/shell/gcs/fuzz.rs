//! The body of the ground-station fuzz target (`fuzz/fuzz_targets/gcs.rs`,
//! run with `cargo +nightly fuzz run gcs`) and of the corpus replay test that CI
//! runs on stable (`autopilot/tests/fuzz_corpus.rs`).
//!
//! One input is a sequence of chunks `[kind][len lo][len hi][len bytes]`:
//! - kind % 4 == 0: a datagram, parsed exactly as a socket's (framing, CRC,
//!   signing policy), then dispatched;
//! - kind % 4 == 1: a message id (3 bytes, little endian) and a payload, decoded
//!   by the dialect and dispatched directly, so every handler is reached
//!   without the fuzzer having to find a CRC (an undecodable payload goes the
//!   raw path, as on the wire);
//! - kind % 4 == 2: control ticks (the first byte's count) of the commander
//!   against an ideal vehicle, then the telemetry that falls due;
//! - kind % 4 == 3: the estimate's health and battery (first two bytes).
//!
//! After every chunk the invariants are checked: the commander's set-point and
//! every telemetry field it feeds are finite, and the parameter table still
//! validates. A violated invariant panics (the fuzzer's finding).

use super::links::{Decoded, PeerId};
use super::telemetry::Snapshot;
use super::{Gcs, GcsSetup, Vehicle};
use crate::battery::Battery;
use crate::commander::{Commander, CommanderConfig};
use crate::config::{AutopilotConfig, Config};
use crate::control::VehicleState;
use crate::params::{ExtraParams, ParamTable};
use mavlink::dialects::common::MavMessage;
use mavlink::{MavHeader, MavlinkVersion, Message};
use qball::Vec3;

/// A socket-free vehicle the fuzz inputs drive.
pub struct FuzzVehicle {
    gcs: Gcs,
    commander: Commander,
    params: ParamTable,
    new_config: Option<AutopilotConfig>,
    est: VehicleState,
    healthy: bool,
    battery: Battery,
    t_us: u64,
}

const PEER: PeerId = 0;

impl Default for FuzzVehicle {
    fn default() -> Self {
        Self::new()
    }
}

impl FuzzVehicle {
    pub fn new() -> Self {
        let gcs = match Gcs::open(&GcsSetup {
            links: Vec::new(),
            tcp_port: None,
            system_id: 1,
            log_dir: None,
            param_file: std::env::temp_dir().join("qball-fuzz-params.txt"),
            origin: Default::default(),
            rate_mult: 1.0,
            signing: None,
        }) {
            Ok(g) => g,
            // No sockets are opened without links: this cannot fail.
            Err(e) => panic!("fuzz vehicle: {e}"),
        };
        Self {
            gcs,
            commander: Commander::new(CommanderConfig::default(), Vec3::zeros(), 0.0),
            params: ParamTable::new(Config::default(), ExtraParams::default()),
            new_config: None,
            est: VehicleState::at_rest(Vec3::zeros()),
            healthy: true,
            battery: Battery::default(),
            t_us: 0,
        }
    }

    /// One whole fuzz input.
    pub fn feed(&mut self, data: &[u8]) {
        let mut at = 0usize;
        while at + 3 <= data.len() {
            let kind = data[at];
            let len = usize::from(u16::from_le_bytes([data[at + 1], data[at + 2]]));
            at += 3;
            let end = (at + len).min(data.len());
            let chunk = &data[at..end];
            at = end;
            match kind % 4 {
                0 => {
                    let (gcs, mut v) = self.split();
                    gcs.handle_bytes(PEER, chunk, &mut v);
                }
                1 if chunk.len() >= 3 => {
                    let id = u32::from_le_bytes([chunk[0], chunk[1], chunk[2], 0]);
                    let payload = &chunk[3..];
                    let msg = match MavMessage::parse(MavlinkVersion::V2, id, payload) {
                        Ok(m) => Decoded::Msg(Box::new(m)),
                        Err(_) => Decoded::Raw {
                            msg_id: id,
                            payload: payload.to_vec(),
                        },
                    };
                    let header = MavHeader {
                        system_id: 255,
                        component_id: 190,
                        sequence: 0,
                    };
                    let (gcs, mut v) = self.split();
                    gcs.handle_message(PEER, header, msg, &mut v);
                }
                2 => {
                    let n = chunk.first().copied().unwrap_or(1).max(1);
                    for _ in 0..n {
                        self.tick();
                    }
                }
                3 => {
                    self.healthy = chunk.first().is_none_or(|b| b & 1 == 0);
                    let remaining = f64::from(chunk.get(1).copied().unwrap_or(255)) / 255.0;
                    self.battery.used_ah = self.battery.capacity_ah * (1.0 - remaining);
                }
                _ => {}
            }
            self.check();
        }
    }

    fn split(&mut self) -> (&mut Gcs, Vehicle<'_>) {
        let v = Vehicle {
            t_us: self.t_us,
            commander: &mut self.commander,
            params: &mut self.params,
            new_config: &mut self.new_config,
            healthy: self.healthy,
            est: Some(&self.est),
        };
        (&mut self.gcs, v)
    }

    /// One control tick: the commander flies an ideal vehicle that is where
    /// its set-point says (on the floor at most).
    fn tick(&mut self) {
        self.t_us += 2000;
        self.commander
            .set_health(self.healthy, self.battery.remaining());
        let out = self.commander.update(self.t_us, Some(&self.est));
        if out.armed && !out.descend_blind {
            let mut p = out.setpoint.pos_m;
            p.z = p.z.max(0.0);
            self.est.pos_m = p;
            self.est.vel_mps = out.setpoint.vel_mps;
        } else if out.descend_blind {
            self.est.pos_m.z = (self.est.pos_m.z - 0.0006).max(0.0);
            self.est.vel_mps = Vec3::new(0.0, 0.0, if self.est.pos_m.z > 0.0 { -0.3 } else { 0.0 });
        }
        let events = self.commander.take_events();
        let cout = self.commander.last_output();
        let snap = Snapshot {
            t_us: self.t_us,
            est: Some(&self.est),
            healthy: self.healthy,
            out: &cout,
            rotor_cmd_n: [3.5; 4],
            rotor_max_n: 6.0,
            battery: &self.battery,
            home_m: self.commander.home_m(),
            home_yaw_rad: self.commander.home_yaw_rad(),
            origin: &Default::default(),
            mission_seq: self.commander.mission_current_item(),
            mission_total: self.commander.mission().item_count,
            mission_state: self.commander.mission_state(),
            mission_id: self.gcs.mission_opaque_id(),
            sim_link_ok: true,
            crashed: self.commander.crashed(),
            rx_bad: 0,
            rx_unsigned: 0,
            orbit: self.commander.orbit().copied(),
        };
        self.gcs.send_outgoing(&snap, events);
    }

    fn check(&self) {
        let sp = self.commander.setpoint();
        assert!(sp.is_finite(), "non-finite set-point {sp:?}");
        assert!(
            self.params.config().validate().is_ok(),
            "parameter table left an invalid configuration"
        );
        assert!(
            self.params.extra().validate().is_ok(),
            "extra parameters invalid"
        );
        if let Some(cfg) = &self.new_config {
            assert!(
                cfg.validate().is_ok(),
                "a parameter change produced an invalid configuration"
            );
        }
    }
}

/// The fuzz target: one input on a fresh vehicle.
pub fn one_input(data: &[u8]) {
    FuzzVehicle::new().feed(data);
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::common::*;
    use mavlink::MessageData;

    fn chunk(kind: u8, bytes: &[u8]) -> Vec<u8> {
        let mut v = vec![kind];
        v.extend((bytes.len() as u16).to_le_bytes());
        v.extend_from_slice(bytes);
        v
    }

    fn structured(msg: &MavMessage) -> Vec<u8> {
        let mut payload = [0u8; 255];
        let n = msg.ser(MavlinkVersion::V2, &mut payload);
        let mut b = msg.message_id().to_le_bytes()[..3].to_vec();
        b.extend_from_slice(&payload[..n]);
        chunk(1, &b)
    }

    #[test]
    fn structured_commands_reach_the_commander() {
        let mut f = FuzzVehicle::new();
        let arm = MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            param1: 1.0,
            command: MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            target_system: 1,
            target_component: 1,
            ..Default::default()
        });
        let mut input = chunk(2, &[10]);
        input.extend(structured(&arm));
        input.extend(chunk(2, &[10]));
        f.feed(&input);
        assert!(f.commander.armed());
    }

    #[test]
    fn garbage_and_truncated_chunks_are_harmless() {
        for input in [
            vec![],
            vec![0],
            vec![0, 255, 255, 1, 2, 3],
            vec![1, 2, 0, 0xff, 0xff],
            vec![2, 1, 0, 255, 3, 0, 0],
            (0..=255u8).collect::<Vec<u8>>(),
        ] {
            one_input(&input);
        }
        let _ = AUTOPILOT_VERSION_DATA::ID;
    }
}
