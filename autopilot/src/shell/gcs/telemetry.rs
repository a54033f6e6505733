//! Telemetry: what the vehicle tells ground stations, built from one snapshot
//! per tick, on simulation time, at per-peer rates (MAV_CMD_SET_MESSAGE_INTERVAL
//! changes the rate on the link it came from, as in PX4).
//!
//! This is the one place where the paper's frames become MAVLink's: positions
//! and velocities go world (x N, y W, z up) → NED, attitude body → FRD through
//! `simlink::frames`, the only conversion code in the workspace.

use crate::battery::Battery;
use crate::commander::{CommanderOutput, LandedState};
use crate::control::VehicleState;
use crate::flavour::Flavour;
use crate::modes::FlightMode;
use mavlink::dialects::common::*;
use mavlink::MessageData;
use mission::FlatOutput;
use qball::{Mat3, Vec3};
use simlink::frames::{self, GeoOrigin};

/// Everything telemetry is built from, at one tick.
pub struct Snapshot<'a> {
    pub t_us: u64,
    pub est: Option<&'a VehicleState>,
    pub healthy: bool,
    pub out: &'a CommanderOutput,
    pub rotor_cmd_n: [f64; 4],
    pub rotor_max_n: f64,
    pub battery: &'a Battery,
    pub home_m: Vec3,
    pub home_yaw_rad: f64,
    pub origin: &'a GeoOrigin,
    pub mission_seq: u16,
    pub mission_total: u16,
    pub mission_state: crate::commander::MissionState,
    pub mission_id: u32,
    /// The simulator link is up (sensors arriving).
    pub sim_link_ok: bool,
    /// The crash detector fired (HEARTBEAT EMERGENCY until the next arming).
    pub crashed: bool,
    pub rx_bad: u64,
    /// Frames dropped by the signing policy (SYS_STATUS.errors_count1).
    pub rx_unsigned: u64,
    /// The orbit being flown (HEARTBEAT's POSCTL/ORBIT sub mode,
    /// ORBIT_EXECUTION_STATUS).
    pub orbit: Option<crate::commander::orbit::Orbit>,
}

impl Snapshot<'_> {
    fn time_boot_ms(&self) -> u32 {
        (self.t_us / 1000) as u32
    }
}

/// Message ids of the streams, with PX4-like default rates (Hz) on a GCS link.
pub const DEFAULT_STREAMS: &[(u32, f64)] = &[
    (SYS_STATUS_DATA::ID, 1.0),
    (EXTENDED_SYS_STATE_DATA::ID, 1.0),
    (ATTITUDE_DATA::ID, 20.0),
    (ATTITUDE_QUATERNION_DATA::ID, 10.0),
    (LOCAL_POSITION_NED_DATA::ID, 10.0),
    (GLOBAL_POSITION_INT_DATA::ID, 5.0),
    (HOME_POSITION_DATA::ID, 0.5),
    (POSITION_TARGET_LOCAL_NED_DATA::ID, 5.0),
    (SERVO_OUTPUT_RAW_DATA::ID, 2.0),
    (ACTUATOR_OUTPUT_STATUS_DATA::ID, 2.0),
    (BATTERY_STATUS_DATA::ID, 1.0),
    (VFR_HUD_DATA::ID, 4.0),
    (MISSION_CURRENT_DATA::ID, 1.0),
    (CURRENT_MODE_DATA::ID, 1.0),
    (SYSTEM_TIME_DATA::ID, 0.5),
];

/// The messages this vehicle can send on request (REQUEST_MESSAGE) or stream.
pub fn is_supported(id: u32) -> bool {
    id == HEARTBEAT_DATA::ID
        || id == AUTOPILOT_VERSION_DATA::ID
        || DEFAULT_STREAMS.iter().any(|(m, _)| *m == id)
}

/// One peer's stream schedule.
#[derive(Debug, Clone)]
pub struct Schedule {
    /// (message id, interval µs (0 = off), next due µs).
    streams: Vec<(u32, u64, u64)>,
}

impl Default for Schedule {
    fn default() -> Self {
        Self::with_rate_mult(1.0)
    }
}

impl Schedule {
    /// The default rates times `mult` (MAV_RATE_MULT; 0 or less: all off).
    pub fn with_rate_mult(mult: f64) -> Self {
        let on = mult.is_finite() && mult > 0.0;
        Self {
            streams: DEFAULT_STREAMS
                .iter()
                .map(|(id, hz)| {
                    let us = if on {
                        ((1e6 / (hz * mult)) as u64).max(2000)
                    } else {
                        0
                    };
                    (*id, us, 0)
                })
                .collect(),
        }
    }

    /// MAV_CMD_SET_MESSAGE_INTERVAL: interval µs; −1 off, 0 default rate.
    /// Returns false for a message this vehicle cannot stream.
    pub fn set_interval(&mut self, id: u32, interval_us: f64) -> bool {
        if !is_supported(id) || id == HEARTBEAT_DATA::ID || id == AUTOPILOT_VERSION_DATA::ID {
            return false;
        }
        let default_us = DEFAULT_STREAMS
            .iter()
            .find(|(m, _)| *m == id)
            .map_or(0, |(_, hz)| (1e6 / hz) as u64);
        let us = if interval_us < 0.0 {
            0
        } else if interval_us == 0.0 {
            default_us
        } else {
            // At most once per control tick: faster cannot be honoured.
            (interval_us as u64).max(2000)
        };
        match self.streams.iter_mut().find(|s| s.0 == id) {
            Some(s) => {
                s.1 = us;
                s.2 = 0;
            }
            None => self.streams.push((id, us, 0)),
        }
        true
    }

    /// Interval of `id`, µs (0 off), None if unknown (MESSAGE_INTERVAL reply).
    /// The heartbeat is no scheduled stream, but it goes out once per second
    /// of simulation time (the router's), so that is its interval.
    pub fn interval_us(&self, id: u32) -> Option<u64> {
        if id == HEARTBEAT_DATA::ID {
            return Some(1_000_000);
        }
        self.streams.iter().find(|s| s.0 == id).map(|s| s.1)
    }

    /// Ids due at `t_us` (and reschedules them).
    pub fn due(&mut self, t_us: u64, out: &mut Vec<u32>) {
        for s in &mut self.streams {
            if s.1 > 0 && t_us >= s.2 {
                out.push(s.0);
                // Keep the phase, but never fall behind by more than one period.
                // Saturating: an interval near u64::MAX (a GCS's huge
                // SET_MESSAGE_INTERVAL, were it let through) means "never again".
                s.2 = if s.2 == 0 || t_us - s.2 > s.1 {
                    t_us.saturating_add(s.1)
                } else {
                    s.2.saturating_add(s.1)
                };
            }
        }
    }
}

fn ned(v: &Vec3) -> Vec3 {
    frames::ned_from_world(v)
}

fn euler_ned(r_world_body: &Mat3) -> (f32, f32, f32) {
    let r = frames::rot_ned_frd(r_world_body);
    let roll = r[(2, 1)].atan2(r[(2, 2)]);
    let pitch = -(r[(2, 0)].clamp(-1.0, 1.0)).asin();
    let yaw = r[(1, 0)].atan2(r[(0, 0)]);
    (roll as f32, pitch as f32, yaw as f32)
}

/// SYS_STATUS sensor bits, true to the link state. There is no GPS: the
/// global position is the motion capture's through the geodetic origin, and
/// MAVLink has no bit for "global position valid" but GPS (MAVSDK and QGC read
/// it so), so GPS stands for that source. No magnetometer is claimed: the
/// heading comes from the motion capture (VISION_POSITION).
fn sensors_bits(s: &Snapshot) -> (MavSysStatusSensor, MavSysStatusSensor) {
    use MavSysStatusSensor as S;
    let present = S::MAV_SYS_STATUS_SENSOR_3D_GYRO
        | S::MAV_SYS_STATUS_SENSOR_3D_ACCEL
        | S::MAV_SYS_STATUS_SENSOR_VISION_POSITION
        | S::MAV_SYS_STATUS_SENSOR_GPS
        | S::MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
        | S::MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
        | S::MAV_SYS_STATUS_SENSOR_YAW_POSITION
        | S::MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
        | S::MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
        | S::MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
        | S::MAV_SYS_STATUS_AHRS
        | S::MAV_SYS_STATUS_SENSOR_BATTERY
        | S::MAV_SYS_STATUS_PREARM_CHECK;
    let mut health = S::MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
        | S::MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
        | S::MAV_SYS_STATUS_SENSOR_YAW_POSITION
        | S::MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
        | S::MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
        | S::MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS;
    if s.sim_link_ok {
        health |= S::MAV_SYS_STATUS_SENSOR_3D_GYRO | S::MAV_SYS_STATUS_SENSOR_3D_ACCEL;
    }
    if s.healthy {
        health |= S::MAV_SYS_STATUS_SENSOR_VISION_POSITION
            | S::MAV_SYS_STATUS_SENSOR_GPS
            | S::MAV_SYS_STATUS_AHRS
            | S::MAV_SYS_STATUS_PREARM_CHECK;
    }
    if s.battery.remaining() > 0.15 {
        health |= S::MAV_SYS_STATUS_SENSOR_BATTERY;
    }
    (present, health)
}

/// HEARTBEAT.system_status: what is true now.
pub fn system_status(s: &Snapshot) -> MavState {
    if s.battery.remaining() <= 0.05 || s.crashed {
        MavState::MAV_STATE_EMERGENCY
    } else if s.out.armed && !s.healthy {
        MavState::MAV_STATE_CRITICAL
    } else if s.out.armed {
        MavState::MAV_STATE_ACTIVE
    } else {
        MavState::MAV_STATE_STANDBY
    }
}

pub fn heartbeat(s: &Snapshot) -> MavMessage {
    let mut hb = heartbeat_with(s.out.mode, s.out.armed, system_status(s));
    if let (Some(_), MavMessage::HEARTBEAT(h)) = (s.orbit, &mut hb) {
        h.custom_mode = ORBIT_CUSTOM_MODE;
    }
    hb
}

/// PX4's POSCTL main mode (3) with its ORBIT sub mode (1): main << 16 | sub << 24.
pub const ORBIT_CUSTOM_MODE: u32 = (3 << 16) | (1 << 24);

/// ORBIT_EXECUTION_STATUS of the orbit being flown (PX4 sends it while orbiting):
/// signed radius (> 0 clockwise), the centre in MAV_FRAME_GLOBAL (AMSL).
pub fn orbit_status(s: &Snapshot) -> Option<MavMessage> {
    let o = s.orbit?;
    let (lat, lon, alt) = s.origin.to_geodetic(&o.center_m);
    Some(MavMessage::ORBIT_EXECUTION_STATUS(
        ORBIT_EXECUTION_STATUS_DATA {
            time_usec: s.t_us,
            radius: o.radius_m as f32,
            frame: MavFrame::MAV_FRAME_GLOBAL,
            x: (lat * 1e7).round() as i32,
            y: (lon * 1e7).round() as i32,
            z: alt as f32,
        },
    ))
}

/// A heartbeat from the mode and arming alone (scripted flights).
pub fn heartbeat_of(mode: FlightMode, armed: bool, active: bool) -> MavMessage {
    let status = if active {
        MavState::MAV_STATE_ACTIVE
    } else {
        MavState::MAV_STATE_STANDBY
    };
    heartbeat_with(mode, armed, status)
}

fn heartbeat_with(mode: FlightMode, armed: bool, status: MavState) -> MavMessage {
    let mut base = MavModeFlag::from_bits_truncate(mode.base_mode_bits());
    if armed {
        base |= MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED;
    }
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: mode.custom_mode(),
        mavtype: MavType::MAV_TYPE_QUADROTOR,
        autopilot: MavAutopilot::MAV_AUTOPILOT_PX4,
        base_mode: base,
        system_status: status,
        mavlink_version: 3,
    })
}

fn landed(l: LandedState) -> MavLandedState {
    match l {
        LandedState::OnGround => MavLandedState::MAV_LANDED_STATE_ON_GROUND,
        LandedState::InAir => MavLandedState::MAV_LANDED_STATE_IN_AIR,
        LandedState::Takeoff => MavLandedState::MAV_LANDED_STATE_TAKEOFF,
        LandedState::Landing => MavLandedState::MAV_LANDED_STATE_LANDING,
    }
}

pub fn standard_mode(m: FlightMode) -> MavStandardMode {
    use MavStandardMode as S;
    match m.standard_mode() {
        1 => S::MAV_STANDARD_MODE_POSITION_HOLD,
        5 => S::MAV_STANDARD_MODE_SAFE_RECOVERY,
        6 => S::MAV_STANDARD_MODE_MISSION,
        7 => S::MAV_STANDARD_MODE_LAND,
        8 => S::MAV_STANDARD_MODE_TAKEOFF,
        _ => S::MAV_STANDARD_MODE_NON_STANDARD,
    }
}

/// This project's version for AUTOPILOT_VERSION.flight_sw_version: PX4's
/// layout (major << 24 | minor << 16 | patch << 8 | type 255 = release).
pub fn flight_sw_version() -> u32 {
    let p = |s: &str| s.parse::<u32>().unwrap_or(0).min(255);
    let major = p(env!("CARGO_PKG_VERSION_MAJOR"));
    let minor = p(env!("CARGO_PKG_VERSION_MINOR"));
    let patch = p(env!("CARGO_PKG_VERSION_PATCH"));
    (major << 24) | (minor << 16) | (patch << 8) | 255
}

/// The capabilities this vehicle really has.
pub fn capabilities() -> MavProtocolCapability {
    use MavProtocolCapability as C;
    C::MAV_PROTOCOL_CAPABILITY_MISSION_INT
        | C::MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT
        | C::MAV_PROTOCOL_CAPABILITY_COMMAND_INT
        | C::MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
        | C::MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
        | C::MAV_PROTOCOL_CAPABILITY_MAVLINK2
}

/// Builds message `id` from the snapshot (None for ids not supported).
pub fn build(id: u32, s: &Snapshot, system_id: u8) -> Option<MavMessage> {
    let tb = s.time_boot_ms();
    let est = s.est;
    let pos = est.map_or(Vec3::zeros(), |e| ned(&e.pos_m));
    let vel = est.map_or(Vec3::zeros(), |e| ned(&e.vel_mps));
    Some(match id {
        HEARTBEAT_DATA::ID => heartbeat(s),
        SYS_STATUS_DATA::ID => {
            let (present, health) = sensors_bits(s);
            MavMessage::SYS_STATUS(SYS_STATUS_DATA {
                onboard_control_sensors_present: present,
                onboard_control_sensors_enabled: present,
                onboard_control_sensors_health: health,
                load: 0,
                voltage_battery: (s.battery.voltage_v * 1000.0) as u16,
                current_battery: (s.battery.current_a * 100.0) as i16,
                battery_remaining: (s.battery.remaining() * 100.0).round() as i8,
                errors_comm: s.rx_bad.min(u64::from(u16::MAX)) as u16,
                errors_count1: s.rx_unsigned.min(u64::from(u16::MAX)) as u16,
                ..Default::default()
            })
        }
        EXTENDED_SYS_STATE_DATA::ID => MavMessage::EXTENDED_SYS_STATE(EXTENDED_SYS_STATE_DATA {
            vtol_state: MavVtolState::MAV_VTOL_STATE_UNDEFINED,
            landed_state: landed(s.out.landed_state),
        }),
        ATTITUDE_DATA::ID => {
            let e = est?;
            let (roll, pitch, yaw) = euler_ned(&e.rot);
            let w = frames::frd_from_body(&e.rate_radps);
            MavMessage::ATTITUDE(ATTITUDE_DATA {
                time_boot_ms: tb,
                roll,
                pitch,
                yaw,
                rollspeed: w.x as f32,
                pitchspeed: w.y as f32,
                yawspeed: w.z as f32,
            })
        }
        ATTITUDE_QUATERNION_DATA::ID => {
            let e = est?;
            let q = frames::quat_wxyz(&frames::rot_ned_frd(&e.rot));
            let w = frames::frd_from_body(&e.rate_radps);
            MavMessage::ATTITUDE_QUATERNION(ATTITUDE_QUATERNION_DATA {
                time_boot_ms: tb,
                q1: q[0],
                q2: q[1],
                q3: q[2],
                q4: q[3],
                rollspeed: w.x as f32,
                pitchspeed: w.y as f32,
                yawspeed: w.z as f32,
                repr_offset_q: [0.0; 4],
            })
        }
        LOCAL_POSITION_NED_DATA::ID => {
            est?;
            MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA {
                time_boot_ms: tb,
                x: pos.x as f32,
                y: pos.y as f32,
                z: pos.z as f32,
                vx: vel.x as f32,
                vy: vel.y as f32,
                vz: vel.z as f32,
            })
        }
        GLOBAL_POSITION_INT_DATA::ID => {
            let e = est?;
            let (lat, lon, alt) = s.origin.to_geodetic(&e.pos_m);
            let yaw = frames::yaw_ned_from_heading(crate::control::heading(&e.rot));
            let hdg = (yaw.to_degrees().rem_euclid(360.0) * 100.0) as u16;
            MavMessage::GLOBAL_POSITION_INT(GLOBAL_POSITION_INT_DATA {
                time_boot_ms: tb,
                lat: (lat * 1e7).round() as i32,
                lon: (lon * 1e7).round() as i32,
                alt: (alt * 1000.0).round() as i32,
                relative_alt: ((e.pos_m.z - s.home_m.z) * 1000.0).round() as i32,
                vx: (vel.x * 100.0) as i16,
                vy: (vel.y * 100.0) as i16,
                vz: (vel.z * 100.0) as i16,
                hdg,
            })
        }
        HOME_POSITION_DATA::ID => {
            let (lat, lon, alt) = s.origin.to_geodetic(&s.home_m);
            let h = ned(&s.home_m);
            let yaw = frames::yaw_ned_from_heading(s.home_yaw_rad);
            let (sy, cy) = (0.5 * yaw).sin_cos();
            MavMessage::HOME_POSITION(HOME_POSITION_DATA {
                latitude: (lat * 1e7).round() as i32,
                longitude: (lon * 1e7).round() as i32,
                altitude: (alt * 1000.0).round() as i32,
                x: h.x as f32,
                y: h.y as f32,
                z: h.z as f32,
                q: [cy as f32, 0.0, 0.0, sy as f32],
                // No approach vector (what PX4 sends): zeros, not NaN, so a
                // client checking every field for NaN is not misled.
                approach_x: 0.0,
                approach_y: 0.0,
                approach_z: 0.0,
                time_usec: s.t_us,
            })
        }
        POSITION_TARGET_LOCAL_NED_DATA::ID => {
            let sp: &FlatOutput = &s.out.setpoint;
            let p = ned(&sp.pos_m);
            let v = ned(&sp.vel_mps);
            let a = ned(&sp.acc_mps2);
            MavMessage::POSITION_TARGET_LOCAL_NED(POSITION_TARGET_LOCAL_NED_DATA {
                time_boot_ms: tb,
                x: p.x as f32,
                y: p.y as f32,
                z: p.z as f32,
                vx: v.x as f32,
                vy: v.y as f32,
                vz: v.z as f32,
                afx: a.x as f32,
                afy: a.y as f32,
                afz: a.z as f32,
                yaw: frames::yaw_ned_from_heading(sp.yaw_rad) as f32,
                yaw_rate: (-sp.yaw_rate_radps) as f32,
                type_mask: PositionTargetTypemask::empty(),
                coordinate_frame: MavFrame::MAV_FRAME_LOCAL_NED,
            })
        }
        SERVO_OUTPUT_RAW_DATA::ID => {
            // PWM 1000-2000 µs proportional to the rotor force command (the
            // convention ground stations display); 0 when disarmed.
            let pwm = |f: f64| {
                if s.out.armed {
                    (1000.0 + 1000.0 * (f / s.rotor_max_n).clamp(0.0, 1.0)) as u16
                } else {
                    0
                }
            };
            let r = s.rotor_cmd_n;
            MavMessage::SERVO_OUTPUT_RAW(SERVO_OUTPUT_RAW_DATA {
                time_usec: s.t_us as u32,
                servo1_raw: pwm(r[0]),
                servo2_raw: pwm(r[1]),
                servo3_raw: pwm(r[2]),
                servo4_raw: pwm(r[3]),
                ..Default::default()
            })
        }
        ACTUATOR_OUTPUT_STATUS_DATA::ID => {
            let mut actuator = [0f32; 32];
            for (a, f) in actuator.iter_mut().zip(s.rotor_cmd_n) {
                *a = f as f32;
            }
            MavMessage::ACTUATOR_OUTPUT_STATUS(ACTUATOR_OUTPUT_STATUS_DATA {
                time_usec: s.t_us,
                active: 4,
                actuator,
            })
        }
        BATTERY_STATUS_DATA::ID => {
            let b = s.battery;
            let mut voltages = [u16::MAX; 10];
            for v in voltages.iter_mut().take(3) {
                *v = (b.voltage_v / 3.0 * 1000.0) as u16;
            }
            MavMessage::BATTERY_STATUS(BATTERY_STATUS_DATA {
                current_consumed: (b.used_ah * 1000.0) as i32,
                energy_consumed: (b.used_j / 100.0) as i32,
                temperature: i16::MAX,
                voltages,
                current_battery: (b.current_a * 100.0) as i16,
                id: 0,
                battery_function: MavBatteryFunction::MAV_BATTERY_FUNCTION_ALL,
                mavtype: MavBatteryType::MAV_BATTERY_TYPE_LIPO,
                battery_remaining: (b.remaining() * 100.0).round() as i8,
                time_remaining: 0,
                charge_state: if b.remaining() > 0.15 {
                    MavBatteryChargeState::MAV_BATTERY_CHARGE_STATE_OK
                } else {
                    MavBatteryChargeState::MAV_BATTERY_CHARGE_STATE_LOW
                },
                ..Default::default()
            })
        }
        VFR_HUD_DATA::ID => {
            let e = est?;
            let yaw = frames::yaw_ned_from_heading(crate::control::heading(&e.rot));
            let total: f64 = s.rotor_cmd_n.iter().sum();
            MavMessage::VFR_HUD(VFR_HUD_DATA {
                airspeed: vel.xy().norm() as f32,
                groundspeed: vel.xy().norm() as f32,
                alt: s.origin.to_geodetic(&e.pos_m).2 as f32,
                climb: (-vel.z) as f32,
                heading: yaw.to_degrees().rem_euclid(360.0) as i16,
                throttle: (100.0 * total / (4.0 * s.rotor_max_n)).clamp(0.0, 100.0) as u16,
            })
        }
        MISSION_CURRENT_DATA::ID => MavMessage::MISSION_CURRENT(MISSION_CURRENT_DATA {
            seq: s.mission_seq,
            total: if s.mission_total == 0 {
                u16::MAX
            } else {
                s.mission_total
            },
            mission_state: {
                use crate::commander::MissionState as M;
                match s.mission_state {
                    M::NoMission => MissionState::MISSION_STATE_NO_MISSION,
                    M::NotStarted => MissionState::MISSION_STATE_NOT_STARTED,
                    M::Active => MissionState::MISSION_STATE_ACTIVE,
                    M::Paused => MissionState::MISSION_STATE_PAUSED,
                    M::Complete => MissionState::MISSION_STATE_COMPLETE,
                }
            },
            mission_mode: u8::from(s.out.mode == FlightMode::Mission),
            mission_id: s.mission_id,
            fence_id: 0,
            rally_points_id: 0,
        }),
        CURRENT_MODE_DATA::ID => MavMessage::CURRENT_MODE(CURRENT_MODE_DATA {
            custom_mode: s
                .orbit
                .map_or(s.out.mode.custom_mode(), |_| ORBIT_CUSTOM_MODE),
            intended_custom_mode: s
                .orbit
                .map_or(s.out.mode.custom_mode(), |_| ORBIT_CUSTOM_MODE),
            standard_mode: standard_mode(s.out.mode),
        }),
        SYSTEM_TIME_DATA::ID => MavMessage::SYSTEM_TIME(SYSTEM_TIME_DATA {
            // Simulation time: no wall clock leaks into telemetry.
            time_unix_usec: 0,
            time_boot_ms: tb,
        }),
        AUTOPILOT_VERSION_DATA::ID => MavMessage::AUTOPILOT_VERSION(AUTOPILOT_VERSION_DATA {
            capabilities: capabilities(),
            uid: 0x5142_414c_4c00_0000 | u64::from(system_id),
            flight_sw_version: flight_sw_version(),
            middleware_sw_version: 0,
            os_sw_version: 0,
            board_version: 0,
            vendor_id: 0,
            product_id: 0,
            flight_custom_version: *b"qball\0\0\0",
            middleware_custom_version: [0; 8],
            os_custom_version: [0; 8],
            uid2: [0; 18],
        }),
        _ => return None,
    })
}

/// How many modes AVAILABLE_MODES lists in `flavour`: PX4's
/// [`crate::modes::ALL_MODES`], or the ArduCopter modes this vehicle flies
/// ([`crate::flavour::SUPPORTED`]).
pub fn mode_count(flavour: Flavour) -> u8 {
    match flavour {
        Flavour::Px4 => crate::modes::ALL_MODES.len() as u8,
        Flavour::Ardupilot => crate::flavour::SUPPORTED.len() as u8,
    }
}

/// AVAILABLE_MODES for mode `index` (1-based) of the modes `flavour` has
/// (see [`mode_count`]): PX4's custom mode numbers and names, or ArduCopter's.
pub fn available_mode(flavour: Flavour, index: u8) -> Option<MavMessage> {
    let i = usize::from(index).checked_sub(1)?;
    let (custom_mode, name, behaviour, standard) = match flavour {
        Flavour::Px4 => {
            let m = *crate::modes::ALL_MODES.get(i)?;
            (
                m.custom_mode(),
                m.px4_name().to_string(),
                m,
                standard_mode(m),
            )
        }
        Flavour::Ardupilot => {
            let n = *crate::flavour::SUPPORTED.get(i)?;
            let m = crate::flavour::behaviour(n)?;
            use crate::flavour::copter;
            use MavStandardMode as S;
            // GUIDED and BRAKE have no standard mode; ALT_HOLD is the standard
            // altitude hold even though it holds position here (no sticks).
            let std = match n {
                copter::GUIDED | copter::BRAKE => S::MAV_STANDARD_MODE_NON_STANDARD,
                copter::ALT_HOLD => S::MAV_STANDARD_MODE_ALTITUDE_HOLD,
                _ => standard_mode(m),
            };
            (n, crate::flavour::copter_name(n), m, std)
        }
    };
    let mut props = MavModeProperty::empty();
    if matches!(
        behaviour,
        FlightMode::Takeoff | FlightMode::Mission | FlightMode::Land | FlightMode::Rtl
    ) {
        props |= MavModeProperty::MAV_MODE_PROPERTY_AUTO_MODE;
    }
    Some(MavMessage::AVAILABLE_MODES(AVAILABLE_MODES_DATA {
        custom_mode,
        properties: props,
        number_modes: mode_count(flavour),
        mode_index: index,
        standard_mode: standard,
        mode_name: name.as_str().into(),
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn schedule_rates_and_intervals() {
        let mut s = Schedule::default();
        let mut due = Vec::new();
        // 10 s at 500 Hz: ATTITUDE (20 Hz) 200 times, SYS_STATUS (1 Hz) 10.
        for k in 0..5000u64 {
            s.due(k * 2000, &mut due);
        }
        let count = |id| due.iter().filter(|&&d| d == id).count();
        assert_eq!(count(ATTITUDE_DATA::ID), 200);
        assert_eq!(count(SYS_STATUS_DATA::ID), 10);
        assert!(s.set_interval(ATTITUDE_DATA::ID, 1e6));
        assert!(s.set_interval(SYS_STATUS_DATA::ID, -1.0));
        assert!(!s.set_interval(12345, 1e5), "unknown message");
        due.clear();
        for k in 5000..10000u64 {
            s.due(k * 2000, &mut due);
        }
        let count = |id| due.iter().filter(|&&d| d == id).count();
        assert_eq!(count(ATTITUDE_DATA::ID), 10);
        assert_eq!(count(SYS_STATUS_DATA::ID), 0);
        assert!(s.set_interval(ATTITUDE_DATA::ID, 0.0));
        assert_eq!(s.interval_us(ATTITUDE_DATA::ID), Some(50_000));
        assert_eq!(s.interval_us(HEARTBEAT_DATA::ID), Some(1_000_000));
        // A huge interval goes out once, then never, without overflow.
        assert!(s.set_interval(ATTITUDE_DATA::ID, 1e30));
        due.clear();
        for t in [20_000_000u64, 20_002_000, u64::MAX - 1] {
            s.due(t, &mut due);
        }
        assert_eq!(due.iter().filter(|&&d| d == ATTITUDE_DATA::ID).count(), 1);
    }

    #[test]
    fn rate_multiplier_scales_every_stream() {
        let mut due = Vec::new();
        let mut s = Schedule::with_rate_mult(0.5);
        for k in 0..5000u64 {
            s.due(k * 2000, &mut due);
        }
        let n = due.iter().filter(|&&d| d == ATTITUDE_DATA::ID).count();
        assert_eq!(n, 100, "20 Hz × 0.5 over 10 s");
        due.clear();
        let mut off = Schedule::with_rate_mult(0.0);
        for k in 0..5000u64 {
            off.due(k * 2000, &mut due);
        }
        assert!(due.is_empty());
    }

    #[test]
    fn euler_of_a_yawed_vehicle() {
        // Paper heading +30° (counter-clockwise about z up) is NED yaw −30°.
        let r = qball::so3::exp(&Vec3::new(0.0, 0.0, 30f64.to_radians()));
        let (roll, pitch, yaw) = euler_ned(&r);
        assert!(roll.abs() < 1e-6 && pitch.abs() < 1e-6);
        assert!((yaw - (-30f32).to_radians()).abs() < 1e-5, "{yaw}");
    }

    #[test]
    fn available_modes_are_indexed_from_one() {
        assert!(available_mode(Flavour::Px4, 0).is_none());
        let n = crate::modes::ALL_MODES.len() as u8;
        assert!(available_mode(Flavour::Px4, n + 1).is_none());
        match available_mode(Flavour::Px4, 2) {
            Some(MavMessage::AVAILABLE_MODES(m)) => {
                assert_eq!(m.number_modes, n);
                assert_eq!(m.custom_mode, FlightMode::Offboard.custom_mode());
            }
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn ardupilot_lists_the_copter_modes_it_flies() {
        let n = mode_count(Flavour::Ardupilot);
        assert_eq!(usize::from(n), crate::flavour::SUPPORTED.len());
        assert!(available_mode(Flavour::Ardupilot, n + 1).is_none());
        let mut listed = Vec::new();
        for i in 1..=n {
            match available_mode(Flavour::Ardupilot, i) {
                Some(MavMessage::AVAILABLE_MODES(m)) => {
                    assert_eq!(m.number_modes, n);
                    let name = m.mode_name.to_str().unwrap_or_default().to_string();
                    assert_eq!(name, crate::flavour::copter_name(m.custom_mode));
                    listed.push((m.custom_mode, name, m.standard_mode));
                }
                other => panic!("{other:?}"),
            }
        }
        let g = crate::flavour::copter::GUIDED;
        assert!(listed.iter().any(|(c, s, st)| *c == g
            && s == "GUIDED"
            && *st == MavStandardMode::MAV_STANDARD_MODE_NON_STANDARD));
        let l = crate::flavour::copter::LAND;
        assert!(listed
            .iter()
            .any(|(c, _, st)| *c == l && *st == MavStandardMode::MAV_STANDARD_MODE_LAND));
    }

    #[test]
    fn version_is_px4_layout() {
        let v = flight_sw_version();
        assert_eq!(v & 0xff, 255);
        assert_eq!(
            v >> 24,
            env!("CARGO_PKG_VERSION_MAJOR").parse::<u32>().unwrap()
        );
    }
}
