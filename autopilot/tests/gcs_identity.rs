//! Identity and modes as a ground station sees them.

mod common;

use common::{Gcs, VehicleOpts};
use mavlink::dialects::common::*;
use mavlink::MessageData;
use std::time::Duration;

#[test]
fn heartbeat_says_px4_quadrotor_in_posctl_standby() {
    let mut g = Gcs::start("hb", VehicleOpts::default());
    let h = g.heartbeat().expect("heartbeat");
    assert_eq!(h.mavtype, MavType::MAV_TYPE_QUADROTOR);
    assert_eq!(h.autopilot, MavAutopilot::MAV_AUTOPILOT_PX4);
    assert_eq!(h.custom_mode, 3 << 16, "POSCTL");
    assert!(h
        .base_mode
        .contains(MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED));
    assert!(!h
        .base_mode
        .contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED));
    assert_eq!(h.system_status, MavState::MAV_STATE_STANDBY);
    assert_eq!(h.mavlink_version, 3);
}

#[test]
fn autopilot_version_on_request() {
    let mut g = Gcs::start("ver", VehicleOpts::default());
    let r = g.command(
        MavCmd::MAV_CMD_REQUEST_MESSAGE,
        [
            AUTOPILOT_VERSION_DATA::ID as f32,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
        ],
    );
    assert_eq!(r, Some(MavResult::MAV_RESULT_ACCEPTED));
    let v = g
        .wait_for(Duration::from_secs(2), |m| {
            matches!(m, MavMessage::AUTOPILOT_VERSION(_))
        })
        .expect("AUTOPILOT_VERSION");
    let MavMessage::AUTOPILOT_VERSION(v) = v else {
        unreachable!()
    };
    assert!(v
        .capabilities
        .contains(MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MISSION_INT));
    assert!(v
        .capabilities
        .contains(MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MAVLINK2));
    assert!(!v
        .capabilities
        .contains(MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_FTP));
    assert_eq!(v.flight_sw_version >> 8, 0x00_01_00, "0.1.0");
}
