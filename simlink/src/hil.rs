//! Typed HIL messages in OUR frames (paper world z-up, paper body z-up, SI) and
//! their mapping to and from MAVLink's `common` dialect (NED/FRD, MAVLink units).
//!
//! Sim → autopilot: HIL_SENSOR ([`ImuMsg`]), ODOMETRY ([`MocapMsg`]),
//! HIL_STATE_QUATERNION ([`TruthMsg`], for logging/evaluation only).
//! Autopilot → sim: HIL_ACTUATOR_CONTROLS ([`ActuatorMsg`]). Both send HEARTBEAT.
//!
//! Precision: MAVLink carries f32 (relative 6e-8, so ~1e-6 absolute on O(1)–O(10)
//! values after a round trip); HIL_STATE_QUATERNION additionally quantises
//! position to 1e-7 deg (≈ 1.1 cm of latitude), altitude to 1 mm, velocity to
//! 1 cm/s and acceleration to 1 mG.

use crate::frames::{
    body_from_frd, frd_from_body, ned_from_world, quat_wxyz, rot_from_quat_wxyz, rot_ned_frd,
    rot_world_body, world_from_ned, GeoOrigin,
};
use crate::{Mat3, Vec3};
use mavlink::dialects::common::{
    HilActuatorControlsFlags, HilSensorUpdatedFlags, MavAutopilot, MavEstimatorType, MavFrame,
    MavMessage, MavModeFlag, MavState, MavType, HEARTBEAT_DATA, HIL_ACTUATOR_CONTROLS_DATA,
    HIL_SENSOR_DATA, HIL_STATE_QUATERNION_DATA, LOCAL_POSITION_NED_DATA, ODOMETRY_DATA,
};
use mavlink::Message;
use serde::{Deserialize, Serialize};

/// How the rotor commands are scaled on the wire.
pub const SCALING_DOC: &str = "HIL_ACTUATOR_CONTROLS.controls[i] (i = 0..3, rotor order of qball::Mixer) is the commanded rotor force divided by f_max, the per-rotor maximum thrust from the vehicle config, so 0 = off and 1 = full thrust.";

/// One milli-g as MAVLink's mG unit defines it (standard gravity), m/s².
/// Deliberately not qball::GRAVITY_MPS2: this is a unit, not the physics' g.
const MG_MPS2: f64 = 9.806_65e-3;

/// IMU sample (HIL_SENSOR).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ImuMsg {
    pub time_us: u64,
    /// Angular rate in the paper body frame, rad/s.
    pub gyro_radps: Vec3,
    /// Specific force (what an accelerometer reads, +g up at rest) in the paper
    /// body frame, m/s².
    pub accel_mps2: Vec3,
}

/// Motion-capture pose (ODOMETRY), as the lab's Optitrack would provide (section V).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MocapMsg {
    pub time_us: u64,
    /// Position in the world frame (x N, y W, z Up), m.
    pub pos_m: Vec3,
    /// Velocity in the world frame, m/s.
    pub vel_mps: Vec3,
    /// Rotation body→world.
    pub rot: Mat3,
}

/// Ground truth (HIL_STATE_QUATERNION), for logs and evaluation.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TruthMsg {
    pub time_us: u64,
    /// Position in the world frame, m (travels as lat/lon/alt about a [`GeoOrigin`]).
    pub pos_m: Vec3,
    /// Velocity in the world frame, m/s (travels as NED cm/s, |v| ≤ 327 m/s).
    pub vel_mps: Vec3,
    /// Rotation body→world.
    pub rot: Mat3,
    /// Angular rate in the paper body frame, rad/s.
    pub rate_radps: Vec3,
    /// Specific force in the paper body frame, m/s² (same quantity as
    /// [`ImuMsg::accel_mps2`], noise-free; travels as FRD mG).
    pub accel_mps2: Vec3,
}

/// Rotor commands (HIL_ACTUATOR_CONTROLS). See [`SCALING_DOC`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ActuatorMsg {
    pub time_us: u64,
    /// Rotor force / f_max, in [0, 1], rotor order of `qball::Mixer`.
    pub rotor_frac: [f64; 4],
    pub armed: bool,
    /// The sender runs in lockstep: the sim must wait for this before stepping.
    pub lockstep: bool,
}

/// A decoded message in our frames.
#[derive(Debug, Clone, PartialEq)]
pub enum HilMsg {
    Imu(ImuMsg),
    Mocap(MocapMsg),
    Truth(TruthMsg),
    Actuators(ActuatorMsg),
    /// `system_status` is the MAV_STATE value (e.g. 4 = ACTIVE).
    Heartbeat {
        system_status: u8,
    },
    /// Any other message of the dialect: its id.
    Other(u32),
}

/// A MAVLink message whose content cannot be used. Names message and field so a
/// log line says exactly which value went bad.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum HilError {
    #[error("{msg}.{field} is not finite ({value})")]
    NonFinite {
        msg: &'static str,
        field: &'static str,
        value: f32,
    },
    #[error(
        "{msg}.{field} is not a valid quaternion: {q:?} (non-finite or norm outside [0.5, 1.5])"
    )]
    BadQuaternion {
        msg: &'static str,
        field: &'static str,
        q: [f32; 4],
    },
    #[error("{msg}.{field} = {value} is outside [0, 1]")]
    OutOfRange {
        msg: &'static str,
        field: &'static str,
        value: f32,
    },
    #[error("{msg}.{field} = {value} is not supported (expected {expected})")]
    Unsupported {
        msg: &'static str,
        field: &'static str,
        value: u32,
        expected: &'static str,
    },
}

#[inline]
fn f32s(v: &Vec3) -> [f32; 3] {
    [v.x as f32, v.y as f32, v.z as f32]
}

#[inline]
fn finite(msg: &'static str, names: [&'static str; 3], v: [f32; 3]) -> Result<Vec3, HilError> {
    for (value, field) in v.iter().zip(names) {
        if !value.is_finite() {
            return Err(HilError::NonFinite {
                msg,
                field,
                value: *value,
            });
        }
    }
    Ok(Vec3::new(f64::from(v[0]), f64::from(v[1]), f64::from(v[2])))
}

#[inline]
fn rot(msg: &'static str, field: &'static str, q: &[f32; 4]) -> Result<Mat3, HilError> {
    rot_from_quat_wxyz(q)
        .map(|r| rot_world_body(&r))
        .ok_or(HilError::BadQuaternion { msg, field, q: *q })
}

/// Rounds to the nearest integer and saturates (NaN → 0): Rust's `as` from f64.
#[inline]
fn round_i32(x: f64) -> i32 {
    x.round() as i32
}

#[inline]
fn round_i16(x: f64) -> i16 {
    x.round() as i16
}

/// Covariance "unknown" per the MAVLink spec: NaN in the first element.
const UNKNOWN_COV: [f32; 21] = {
    let mut c = [0.0f32; 21];
    c[0] = f32::NAN;
    c
};

/// HIL_SENSOR with accel and gyro in FRD, `fields_updated` = the six accel/gyro
/// bits, sensor id 0. Mag/baro fields are 0 and not flagged as updated.
pub fn encode_imu(m: &ImuMsg) -> MavMessage {
    let a = f32s(&frd_from_body(&m.accel_mps2));
    let g = f32s(&frd_from_body(&m.gyro_radps));
    MavMessage::HIL_SENSOR(HIL_SENSOR_DATA {
        time_usec: m.time_us,
        xacc: a[0],
        yacc: a[1],
        zacc: a[2],
        xgyro: g[0],
        ygyro: g[1],
        zgyro: g[2],
        fields_updated: HilSensorUpdatedFlags::HIL_SENSOR_UPDATED_XACC
            | HilSensorUpdatedFlags::HIL_SENSOR_UPDATED_YACC
            | HilSensorUpdatedFlags::HIL_SENSOR_UPDATED_ZACC
            | HilSensorUpdatedFlags::HIL_SENSOR_UPDATED_XGYRO
            | HilSensorUpdatedFlags::HIL_SENSOR_UPDATED_YGYRO
            | HilSensorUpdatedFlags::HIL_SENSOR_UPDATED_ZGYRO,
        id: 0,
        ..HIL_SENSOR_DATA::DEFAULT
    })
}

/// ODOMETRY: pose in LOCAL_NED, velocity in the child frame BODY_FRD (as the
/// spec defines it), angular rates NaN (motion capture does not measure them),
/// covariances unknown (NaN first element), estimator MOCAP, quality 100.
pub fn encode_mocap(m: &MocapMsg) -> MavMessage {
    let r = rot_ned_frd(&m.rot);
    let p = f32s(&ned_from_world(&m.pos_m));
    let v = f32s(&(r.transpose() * ned_from_world(&m.vel_mps)));
    MavMessage::ODOMETRY(ODOMETRY_DATA {
        time_usec: m.time_us,
        x: p[0],
        y: p[1],
        z: p[2],
        q: quat_wxyz(&r),
        vx: v[0],
        vy: v[1],
        vz: v[2],
        rollspeed: f32::NAN,
        pitchspeed: f32::NAN,
        yawspeed: f32::NAN,
        pose_covariance: UNKNOWN_COV,
        velocity_covariance: UNKNOWN_COV,
        frame_id: MavFrame::MAV_FRAME_LOCAL_NED,
        child_frame_id: MavFrame::MAV_FRAME_BODY_FRD,
        reset_counter: 0,
        estimator_type: MavEstimatorType::MAV_ESTIMATOR_TYPE_MOCAP,
        quality: 100,
    })
}

/// HIL_STATE_QUATERNION: attitude FRD→NED, body rates FRD, lat/lon degE7 and
/// alt mm about `origin`, NED velocity cm/s, FRD specific force mG. Airspeeds 0.
///
/// Integer fields cannot carry NaN: a non-finite position/velocity/acceleration
/// becomes 0 or saturates (Rust `as`), so truth must be checked before it is
/// sent if that matters; the quaternion and rates are f32 and carry NaN through
/// to [`decode`], which rejects them.
pub fn encode_truth(m: &TruthMsg, origin: &GeoOrigin) -> MavMessage {
    let (lat, lon, alt) = origin.to_geodetic(&m.pos_m);
    let v = ned_from_world(&m.vel_mps) * 100.0;
    let a = frd_from_body(&m.accel_mps2) / MG_MPS2;
    let w = f32s(&frd_from_body(&m.rate_radps));
    MavMessage::HIL_STATE_QUATERNION(HIL_STATE_QUATERNION_DATA {
        time_usec: m.time_us,
        attitude_quaternion: quat_wxyz(&rot_ned_frd(&m.rot)),
        rollspeed: w[0],
        pitchspeed: w[1],
        yawspeed: w[2],
        lat: round_i32(lat * 1e7),
        lon: round_i32(lon * 1e7),
        alt: round_i32(alt * 1e3),
        vx: round_i16(v.x),
        vy: round_i16(v.y),
        vz: round_i16(v.z),
        ind_airspeed: 0,
        true_airspeed: 0,
        xacc: round_i16(a.x),
        yacc: round_i16(a.y),
        zacc: round_i16(a.z),
    })
}

/// LOCAL_POSITION_NED with the true position (and velocity) as f32 metres,
/// sent by `sitl --precise-truth` in the same batch right after
/// HIL_STATE_QUATERNION: the browser view (docs/view.md) draws truth to better
/// than 1 mm, which HIL_STATE_QUATERNION's lat/lon (1e-7 deg, about 1.1 cm)
/// cannot carry. f32 in a 3 m lab: under 1 µm. `time_boot_ms` is the step's
/// time in ms (the batch, not this field, ties it to the step's µs).
pub fn encode_truth_position(time_us: u64, pos_m: &Vec3, vel_mps: &Vec3) -> MavMessage {
    let p = ned_from_world(pos_m);
    let v = ned_from_world(vel_mps);
    MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA {
        time_boot_ms: (time_us / 1000).min(u64::from(u32::MAX)) as u32,
        x: p.x as f32,
        y: p.y as f32,
        z: p.z as f32,
        vx: v.x as f32,
        vy: v.y as f32,
        vz: v.z as f32,
    })
}

/// The world-frame true position of [`encode_truth_position`]; None for any
/// other message or a non-finite position.
pub fn decode_truth_position(msg: &MavMessage) -> Option<Vec3> {
    match msg {
        MavMessage::LOCAL_POSITION_NED(d) => {
            let ned = Vec3::new(f64::from(d.x), f64::from(d.y), f64::from(d.z));
            ned.iter()
                .all(|c| c.is_finite())
                .then(|| world_from_ned(&ned))
        }
        _ => None,
    }
}

/// HIL_ACTUATOR_CONTROLS: controls[0..4] = rotor_frac, the rest 0; mode has
/// SAFETY_ARMED when armed; flags has LOCKSTEP when lockstep.
pub fn encode_actuators(m: &ActuatorMsg) -> MavMessage {
    let mut controls = [0.0f32; 16];
    for (c, f) in controls.iter_mut().zip(m.rotor_frac) {
        *c = f as f32;
    }
    let mut mode = MavModeFlag::empty();
    if m.armed {
        mode |= MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED;
    }
    let mut flags = HilActuatorControlsFlags::empty();
    if m.lockstep {
        flags |= HilActuatorControlsFlags::HIL_ACTUATOR_CONTROLS_FLAGS_LOCKSTEP;
    }
    MavMessage::HIL_ACTUATOR_CONTROLS(HIL_ACTUATOR_CONTROLS_DATA {
        time_usec: m.time_us,
        flags,
        controls,
        mode,
    })
}

/// HEARTBEAT of a quadrotor with a generic autopilot. `system_status` is a
/// MAV_STATE value; out-of-range values are sent as MAV_STATE_UNINIT (0).
pub fn encode_heartbeat(system_status: u8) -> MavMessage {
    let system_status = match system_status {
        1 => MavState::MAV_STATE_BOOT,
        2 => MavState::MAV_STATE_CALIBRATING,
        3 => MavState::MAV_STATE_STANDBY,
        4 => MavState::MAV_STATE_ACTIVE,
        5 => MavState::MAV_STATE_CRITICAL,
        6 => MavState::MAV_STATE_EMERGENCY,
        7 => MavState::MAV_STATE_POWEROFF,
        8 => MavState::MAV_STATE_FLIGHT_TERMINATION,
        _ => MavState::MAV_STATE_UNINIT,
    };
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: MavType::MAV_TYPE_QUADROTOR,
        autopilot: MavAutopilot::MAV_AUTOPILOT_GENERIC,
        base_mode: MavModeFlag::empty(),
        system_status,
        mavlink_version: 3,
    })
}

const CONTROL_FIELDS: [&str; 4] = ["controls[0]", "controls[1]", "controls[2]", "controls[3]"];

/// The inverse of the `encode_*` functions: MAVLink message → our frames.
///
/// Errors (never panics) on non-finite values, invalid quaternions, rotor
/// commands outside [0, 1] and ODOMETRY frames other than LOCAL_NED /
/// (BODY_FRD | LOCAL_NED). Messages not in the HIL set are `Ok(Other(id))`.
/// ODOMETRY angular rates are ignored (NaN by our encoder: mocap has none).
pub fn decode(msg: &MavMessage, origin: &GeoOrigin) -> Result<HilMsg, HilError> {
    match msg {
        MavMessage::HIL_SENSOR(d) => {
            const M: &str = "HIL_SENSOR";
            let a = finite(M, ["xacc", "yacc", "zacc"], [d.xacc, d.yacc, d.zacc])?;
            let g = finite(M, ["xgyro", "ygyro", "zgyro"], [d.xgyro, d.ygyro, d.zgyro])?;
            Ok(HilMsg::Imu(ImuMsg {
                time_us: d.time_usec,
                gyro_radps: body_from_frd(&g),
                accel_mps2: body_from_frd(&a),
            }))
        }
        MavMessage::ODOMETRY(d) => {
            const M: &str = "ODOMETRY";
            if d.frame_id != MavFrame::MAV_FRAME_LOCAL_NED {
                return Err(HilError::Unsupported {
                    msg: M,
                    field: "frame_id",
                    value: d.frame_id as u32,
                    expected: "MAV_FRAME_LOCAL_NED",
                });
            }
            let p = finite(M, ["x", "y", "z"], [d.x, d.y, d.z])?;
            let v = finite(M, ["vx", "vy", "vz"], [d.vx, d.vy, d.vz])?;
            let r_ned_frd = rot_from_quat_wxyz(&d.q).ok_or(HilError::BadQuaternion {
                msg: M,
                field: "q",
                q: d.q,
            })?;
            let v_ned = match d.child_frame_id {
                MavFrame::MAV_FRAME_BODY_FRD => r_ned_frd * v,
                MavFrame::MAV_FRAME_LOCAL_NED => v,
                other => {
                    return Err(HilError::Unsupported {
                        msg: M,
                        field: "child_frame_id",
                        value: other as u32,
                        expected: "MAV_FRAME_BODY_FRD or MAV_FRAME_LOCAL_NED",
                    })
                }
            };
            Ok(HilMsg::Mocap(MocapMsg {
                time_us: d.time_usec,
                pos_m: world_from_ned(&p),
                vel_mps: world_from_ned(&v_ned),
                rot: rot_world_body(&r_ned_frd),
            }))
        }
        MavMessage::HIL_STATE_QUATERNION(d) => {
            const M: &str = "HIL_STATE_QUATERNION";
            let r = rot(M, "attitude_quaternion", &d.attitude_quaternion)?;
            let w = finite(
                M,
                ["rollspeed", "pitchspeed", "yawspeed"],
                [d.rollspeed, d.pitchspeed, d.yawspeed],
            )?;
            let pos = origin.from_geodetic(
                f64::from(d.lat) * 1e-7,
                f64::from(d.lon) * 1e-7,
                f64::from(d.alt) * 1e-3,
            );
            let v_ned = Vec3::new(f64::from(d.vx), f64::from(d.vy), f64::from(d.vz)) * 0.01;
            let a_frd =
                Vec3::new(f64::from(d.xacc), f64::from(d.yacc), f64::from(d.zacc)) * MG_MPS2;
            Ok(HilMsg::Truth(TruthMsg {
                time_us: d.time_usec,
                pos_m: pos,
                vel_mps: world_from_ned(&v_ned),
                rot: r,
                rate_radps: body_from_frd(&w),
                accel_mps2: body_from_frd(&a_frd),
            }))
        }
        MavMessage::HIL_ACTUATOR_CONTROLS(d) => {
            const M: &str = "HIL_ACTUATOR_CONTROLS";
            let mut rotor_frac = [0.0; 4];
            for ((out, c), field) in rotor_frac.iter_mut().zip(d.controls).zip(CONTROL_FIELDS) {
                if !c.is_finite() {
                    return Err(HilError::NonFinite {
                        msg: M,
                        field,
                        value: c,
                    });
                }
                if !(0.0..=1.0).contains(&c) {
                    return Err(HilError::OutOfRange {
                        msg: M,
                        field,
                        value: c,
                    });
                }
                *out = f64::from(c);
            }
            Ok(HilMsg::Actuators(ActuatorMsg {
                time_us: d.time_usec,
                rotor_frac,
                armed: d.mode.contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED),
                lockstep: d
                    .flags
                    .contains(HilActuatorControlsFlags::HIL_ACTUATOR_CONTROLS_FLAGS_LOCKSTEP),
            }))
        }
        MavMessage::HEARTBEAT(d) => Ok(HilMsg::Heartbeat {
            system_status: d.system_status as u8,
        }),
        other => Ok(HilMsg::Other(other.message_id())),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use qball::so3;

    fn origin() -> GeoOrigin {
        GeoOrigin::default()
    }

    fn sample_rot() -> Mat3 {
        so3::exp(&Vec3::new(0.3, -0.2, 2.5))
    }

    /// f32 has relative precision 6e-8; values here are O(10) at most, so a
    /// round trip is exact to 10 · 6e-8 = 6e-7 per component: 1e-6 bound.
    const F32_ABS: f64 = 1e-6;

    /// Wire round trip: serialize as a MAVLink 2 payload and parse it back, so
    /// extension fields and enum encodings are exercised, not just the structs.
    fn wire(msg: &MavMessage) -> MavMessage {
        let mut buf = [0u8; 255];
        let n = msg.ser(mavlink::MavlinkVersion::V2, &mut buf);
        MavMessage::parse(mavlink::MavlinkVersion::V2, msg.message_id(), &buf[..n]).unwrap()
    }

    #[test]
    fn imu_round_trip() {
        let m = ImuMsg {
            time_us: 123_456_789,
            gyro_radps: Vec3::new(0.1, -2.0, 3.3),
            accel_mps2: Vec3::new(-0.4, 1.2, 9.81),
        };
        let wired = wire(&encode_imu(&m));
        if let MavMessage::HIL_SENSOR(d) = &wired {
            assert_eq!(d.fields_updated.bits(), 0b11_1111);
            assert_eq!(d.id, 0);
            // At rest-like specific force +9.81 up → FRD z −9.81 (PX4's convention).
            assert!((f64::from(d.zacc) + 9.81).abs() < F32_ABS * 10.0);
        } else {
            panic!("not HIL_SENSOR: {wired:?}");
        }
        let HilMsg::Imu(back) = decode(&wired, &origin()).unwrap() else {
            panic!("wrong variant")
        };
        assert_eq!(back.time_us, m.time_us);
        assert!((back.gyro_radps - m.gyro_radps).abs().max() < F32_ABS);
        assert!((back.accel_mps2 - m.accel_mps2).abs().max() < F32_ABS * 10.0);
    }

    #[test]
    fn mocap_round_trip() {
        let m = MocapMsg {
            time_us: 42,
            pos_m: Vec3::new(1.5, -0.7, 2.0),
            vel_mps: Vec3::new(0.3, 0.8, -0.25),
            rot: sample_rot(),
        };
        let wired = wire(&encode_mocap(&m));
        let MavMessage::ODOMETRY(d) = &wired else {
            panic!("not ODOMETRY")
        };
        assert_eq!(d.frame_id, MavFrame::MAV_FRAME_LOCAL_NED);
        assert_eq!(d.child_frame_id, MavFrame::MAV_FRAME_BODY_FRD);
        assert_eq!(d.estimator_type, MavEstimatorType::MAV_ESTIMATOR_TYPE_MOCAP);
        assert_eq!(d.quality, 100);
        assert!(d.rollspeed.is_nan() && d.pose_covariance[0].is_nan());
        // Up 2 m is NED z = −2 m (exact in f32).
        assert_eq!(d.z, -2.0);
        let HilMsg::Mocap(back) = decode(&wired, &origin()).unwrap() else {
            panic!("wrong variant")
        };
        assert_eq!(back.time_us, 42);
        assert!((back.pos_m - m.pos_m).abs().max() < F32_ABS);
        // Velocity goes through two f32-rounded rotations (q and v_frd): still < 1e-6.
        assert!((back.vel_mps - m.vel_mps).abs().max() < F32_ABS);
        assert!((back.rot - m.rot).abs().max() < F32_ABS);
    }

    #[test]
    fn truth_round_trip_within_quantisation() {
        let m = TruthMsg {
            time_us: 7,
            pos_m: Vec3::new(12.345, -6.789, 1.234),
            vel_mps: Vec3::new(1.234, -0.567, 0.891),
            rot: sample_rot(),
            rate_radps: Vec3::new(-0.5, 0.25, 1.5),
            accel_mps2: Vec3::new(0.5, -0.3, 9.9),
        };
        let wired = wire(&encode_truth(&m, &origin()));
        let HilMsg::Truth(back) = decode(&wired, &origin()).unwrap() else {
            panic!("wrong variant")
        };
        let dp = back.pos_m - m.pos_m;
        // lat/lon quantum 1e-7 deg ≈ 1.1 cm (rounding: half that); alt 1 mm.
        assert!(dp.x.abs() < 0.011 && dp.y.abs() < 0.011, "{dp:?}");
        assert!(dp.z.abs() <= 0.0005 + 1e-9, "{dp:?}");
        // Velocity quantum 1 cm/s, rounded: ≤ 0.5 cm/s.
        assert!((back.vel_mps - m.vel_mps).abs().max() <= 0.005 + 1e-9);
        // Acceleration quantum 1 mG = 9.8 mm/s², rounded: ≤ 4.9 mm/s².
        assert!((back.accel_mps2 - m.accel_mps2).abs().max() <= 0.5 * MG_MPS2 + 1e-9);
        assert!((back.rot - m.rot).abs().max() < F32_ABS);
        assert!((back.rate_radps - m.rate_radps).abs().max() < F32_ABS);
    }

    #[test]
    fn truth_position_round_trip_under_a_micrometre() {
        let p = Vec3::new(1.234_567_8, -0.987_654_3, 1.5);
        let v = Vec3::new(0.1, -0.2, 0.3);
        let wired = wire(&encode_truth_position(12_345_678, &p, &v));
        let back = decode_truth_position(&wired).unwrap();
        // f32 of a value under 2 m: relative 6e-8, i.e. below 0.2 µm.
        assert!((back - p).abs().max() < 1e-6, "{back:?}");
        assert!(decode_truth_position(&encode_heartbeat(4)).is_none());
    }

    #[test]
    fn actuators_round_trip() {
        for (armed, lockstep) in [(true, true), (false, true), (true, false), (false, false)] {
            let m = ActuatorMsg {
                time_us: 99,
                rotor_frac: [0.0, 0.25, 0.6180339887, 1.0],
                armed,
                lockstep,
            };
            let wired = wire(&encode_actuators(&m));
            let MavMessage::HIL_ACTUATOR_CONTROLS(d) = &wired else {
                panic!("not HIL_ACTUATOR_CONTROLS")
            };
            assert_eq!(d.flags.bits(), u64::from(lockstep));
            assert_eq!(d.mode.bits() & 128, if armed { 128 } else { 0 });
            assert!(d.controls[4..].iter().all(|c| *c == 0.0));
            let HilMsg::Actuators(back) = decode(&wired, &origin()).unwrap() else {
                panic!("wrong variant")
            };
            assert_eq!((back.armed, back.lockstep), (armed, lockstep));
            for (b, f) in back.rotor_frac.iter().zip(m.rotor_frac) {
                // O(1) values in f32: relative 6e-8 → 1e-7 absolute is plenty.
                assert!((b - f).abs() < 1e-7);
            }
        }
    }

    #[test]
    fn heartbeat_and_other() {
        let wired = wire(&encode_heartbeat(4));
        assert_eq!(
            decode(&wired, &origin()).unwrap(),
            HilMsg::Heartbeat { system_status: 4 }
        );
        let other = MavMessage::SYSTEM_TIME(Default::default());
        assert_eq!(decode(&other, &origin()).unwrap(), HilMsg::Other(2));
    }

    #[test]
    fn non_finite_names_the_field() {
        let mut m = ImuMsg {
            time_us: 0,
            gyro_radps: Vec3::zeros(),
            accel_mps2: Vec3::zeros(),
        };
        // Paper body y → FRD y (the sign flip keeps NaN a NaN).
        m.gyro_radps.y = f64::NAN;
        let e = decode(&encode_imu(&m), &origin()).unwrap_err();
        assert!(matches!(
            e,
            HilError::NonFinite {
                msg: "HIL_SENSOR",
                field: "ygyro",
                ..
            }
        ));
        assert!(e.to_string().contains("HIL_SENSOR.ygyro"), "{e}");

        let mut a = ActuatorMsg {
            time_us: 0,
            rotor_frac: [0.5; 4],
            armed: true,
            lockstep: true,
        };
        a.rotor_frac[2] = f64::INFINITY;
        let e = decode(&encode_actuators(&a), &origin()).unwrap_err();
        assert!(e.to_string().contains("controls[2]"), "{e}");
        a.rotor_frac[2] = 1.01;
        let e = decode(&encode_actuators(&a), &origin()).unwrap_err();
        assert!(matches!(
            e,
            HilError::OutOfRange {
                field: "controls[2]",
                ..
            }
        ));
        a.rotor_frac[2] = -0.01;
        assert!(decode(&encode_actuators(&a), &origin()).is_err());

        let mut mo = MocapMsg {
            time_us: 0,
            pos_m: Vec3::zeros(),
            vel_mps: Vec3::zeros(),
            rot: Mat3::identity(),
        };
        mo.pos_m.z = f64::NAN;
        let e = decode(&encode_mocap(&mo), &origin()).unwrap_err();
        assert!(e.to_string().contains("ODOMETRY.z"), "{e}");
    }

    #[test]
    fn zero_quaternion_is_rejected() {
        let m = MocapMsg {
            time_us: 0,
            pos_m: Vec3::zeros(),
            vel_mps: Vec3::zeros(),
            rot: Mat3::identity(),
        };
        let MavMessage::ODOMETRY(mut d) = encode_mocap(&m) else {
            panic!()
        };
        d.q = [0.0; 4];
        let e = decode(&MavMessage::ODOMETRY(d.clone()), &origin()).unwrap_err();
        assert!(matches!(
            e,
            HilError::BadQuaternion {
                msg: "ODOMETRY",
                field: "q",
                ..
            }
        ));
        d.q = [1.0, 0.0, 0.0, 0.0];
        d.frame_id = MavFrame::MAV_FRAME_GLOBAL;
        assert!(matches!(
            decode(&MavMessage::ODOMETRY(d), &origin()).unwrap_err(),
            HilError::Unsupported {
                field: "frame_id",
                ..
            }
        ));
    }

    #[test]
    fn scaling_doc_is_one_sentence() {
        assert_eq!(SCALING_DOC.matches(". ").count(), 0);
        assert!(SCALING_DOC.contains("f_max"));
    }
}
