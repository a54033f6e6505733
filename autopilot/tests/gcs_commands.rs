//! Commands as a ground station sends them (COMMAND_LONG / COMMAND_INT /
//! SET_MODE / PING / TIMESYNC) against the `autopilot sitl` vehicle, with the
//! MAV_RESULT each must get (autopilot/src/shell/gcs/commands.rs) and what the
//! vehicle then does.
//!
//! Timeouts are wall-clock and generous (a slow machine only makes a test
//! slower); the bounds on what is measured are justified where they are set.
//! Each test runs in both flavours (`name::px4`, `name::ardupilot`:
//! common/flavour.rs), with the dialect's mode numbers and take-off.

// Ground stations still send the superseded SET_MODE and PING: they are tested.
#![allow(deprecated)]

mod common;

use common::flavour::{both_flavours, copter, Flavour, Mode};
use common::px4_mode as mode;
use common::Gcs;
use mavlink::dialects::common::*;
use mavlink::MessageData;
use std::time::Duration;

const NAN: f32 = f32::NAN;

const ACCEPTED: Option<MavResult> = Some(MavResult::MAV_RESULT_ACCEPTED);
const TEMP_REJECTED: Option<MavResult> = Some(MavResult::MAV_RESULT_TEMPORARILY_REJECTED);
const DENIED: Option<MavResult> = Some(MavResult::MAV_RESULT_DENIED);
/// The force magic number of COMPONENT_ARM_DISARM param 2.
const FORCE: f32 = 21196.0;

fn secs(s: u64) -> Duration {
    Duration::from_secs(s)
}

both_flavours!(
    modes_on_the_ground,
    legacy_set_mode_changes_mode_without_ack,
    command_protocol,
    arming_on_the_ground,
    takeoff_retry_amsl_and_land,
    reposition_then_rtl_lands_at_home,
    force_disarm_in_flight,
    change_speed_caps_at_the_vehicle_limit_and_says_so,
);

fn disarm(g: &mut Gcs, force: bool) -> Option<MavResult> {
    g.command(
        MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
        [
            0.0,
            if force { FORCE } else { 0.0 },
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
        ],
    )
}

fn current_mode(g: &mut Gcs, custom: u32) -> Option<CURRENT_MODE_DATA> {
    // CURRENT_MODE streams at 1 Hz: within 3 s one reflects the change.
    g.next(secs(3), |m| match m {
        MavMessage::CURRENT_MODE(c) if c.custom_mode == custom => Some(c.clone()),
        _ => None,
    })
}

/// Every DO_SET_MODE a ground station may send on the floor, disarmed, and
/// the legacy SET_MODE and DO_SET_STANDARD_MODE.
fn modes_on_the_ground(f: Flavour) {
    let mut g = f.vehicle("cmd-modes", "1");
    match f {
        Flavour::Px4 => px4_modes_on_the_ground(&mut g),
        Flavour::Ardupilot => copter_modes_on_the_ground(&mut g),
    }
    // DO_SET_STANDARD_MODE: LAND (7) then POSITION_HOLD (1, which selects
    // POSCTL in PX4, LOITER in ArduCopter: the first mode listing it).
    let std_mode = |g: &mut Gcs, m: f32| {
        g.command(
            MavCmd::MAV_CMD_DO_SET_STANDARD_MODE,
            [m, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        )
    };
    assert_eq!(std_mode(&mut g, 7.0), ACCEPTED, "standard LAND");
    let c = current_mode(&mut g, f.mode(Mode::Land)).expect("CURRENT_MODE LAND");
    assert_eq!(c.standard_mode, MavStandardMode::MAV_STANDARD_MODE_LAND);
    assert_eq!(std_mode(&mut g, 1.0), ACCEPTED, "standard POSITION_HOLD");
    let hold = f.mode(Mode::Idle);
    let c = current_mode(&mut g, hold).expect("CURRENT_MODE position hold");
    assert_eq!(
        c.standard_mode,
        MavStandardMode::MAV_STANDARD_MODE_POSITION_HOLD
    );
    assert_eq!(c.intended_custom_mode, hold);
    // ORBIT (2) is a standard mode neither flavour has: DENIED.
    assert_eq!(std_mode(&mut g, 2.0), DENIED, "standard ORBIT");
    match f {
        // ALTITUDE_HOLD (4) is not in PX4's list here: DENIED.
        Flavour::Px4 => assert_eq!(std_mode(&mut g, 4.0), DENIED, "standard ALTITUDE_HOLD"),
        // ArduCopter lists ALT_HOLD as it: selected.
        Flavour::Ardupilot => {
            assert_eq!(
                std_mode(&mut g, 4.0),
                ACCEPTED,
                "standard ALTITUDE_HOLD; {:?}",
                g.texts()
            );
            let c = current_mode(&mut g, copter::ALT_HOLD).expect("CURRENT_MODE ALT_HOLD");
            assert_eq!(
                c.standard_mode,
                MavStandardMode::MAV_STANDARD_MODE_ALTITUDE_HOLD
            );
        }
    }
    // A standard mode number that does not exist: DENIED.
    assert_eq!(std_mode(&mut g, 99.0), DENIED, "standard mode 99");
}

fn px4_modes_on_the_ground(g: &mut Gcs) {
    // POSCTL (3, 0): accepted (it is also the start mode).
    assert_eq!(g.set_mode(3, 0), ACCEPTED, "POSCTL");
    assert!(g.wait_mode(mode::POSCTL, Some(false), secs(3)));
    // OFFBOARD (6, 0) without a set-point stream: not now, with the reason.
    assert_eq!(g.set_mode(6, 0), TEMP_REJECTED, "OFFBOARD without stream");
    let t = g.text_or_wait("OFFBOARD denied", secs(2));
    assert!(
        t.as_deref().is_some_and(|t| t.contains("set-point")),
        "OFFBOARD refusal text: {t:?}"
    );
    // AUTO.MISSION (4, 4) without an uploaded mission: not now.
    assert_eq!(g.set_mode(4, 4), TEMP_REJECTED, "MISSION without mission");
    assert!(
        g.text_or_wait("no mission", secs(2)).is_some(),
        "{:?}",
        g.texts()
    );
    // Neither refused mode was entered.
    assert!(g.wait_mode(mode::POSCTL, None, secs(3)));
    // AUTO.LOITER (4, 3): accepted.
    assert_eq!(g.set_mode(4, 3), ACCEPTED, "AUTO.LOITER");
    assert!(g.wait_mode(mode::LOITER, Some(false), secs(3)));
    // MANUAL (1, 0) is a PX4 mode this vehicle does not have: DENIED (a value
    // that is never acceptable, not a state that may change).
    assert_eq!(g.set_mode(1, 0), DENIED, "MANUAL");
    assert!(
        g.text_or_wait("not available", secs(2)).is_some(),
        "{:?}",
        g.texts()
    );
    assert!(g.wait_mode(mode::LOITER, None, secs(3)), "mode unchanged");
    // Legacy SET_MODE (no ACK in the protocol): POSCTL.
    g.send(&MavMessage::SET_MODE(SET_MODE_DATA {
        custom_mode: mode::POSCTL,
        target_system: g.system_id,
        base_mode: MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
    }));
    assert!(g.wait_mode(mode::POSCTL, None, secs(3)), "SET_MODE POSCTL");
}

fn copter_modes_on_the_ground(g: &mut Gcs) {
    let f = Flavour::Ardupilot;
    // Starts in LOITER; every hold mode and GUIDED is taken on the floor.
    assert!(g.wait_mode(copter::LOITER, Some(false), secs(3)), "start");
    for n in [
        copter::GUIDED,
        copter::POSHOLD,
        copter::ALT_HOLD,
        copter::BRAKE,
        copter::LOITER,
    ] {
        assert_eq!(f.set_custom(g, n), ACCEPTED, "mode {n}");
        assert!(g.wait_mode(n, Some(false), secs(3)), "mode {n} shown");
    }
    // AUTO without an uploaded mission: not now, with the reason.
    assert_eq!(
        f.set_custom(g, copter::AUTO),
        TEMP_REJECTED,
        "AUTO without mission"
    );
    assert!(
        g.text_or_wait("no mission", secs(2)).is_some(),
        "{:?}",
        g.texts()
    );
    // STABILIZE (0) is an ArduCopter mode this vehicle does not fly: DENIED,
    // and the text names it.
    assert_eq!(f.set_custom(g, copter::STABILIZE), DENIED, "STABILIZE");
    let t = g.text_or_wait("not available", secs(2));
    assert!(
        t.as_deref().is_some_and(|t| t.contains("STABILIZE")),
        "{t:?}"
    );
    assert!(g.wait_mode(copter::LOITER, None, secs(3)), "mode unchanged");
    // Legacy SET_MODE (no ACK in the protocol): GUIDED.
    g.send(&MavMessage::SET_MODE(SET_MODE_DATA {
        custom_mode: copter::GUIDED,
        target_system: g.system_id,
        base_mode: MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
    }));
    assert!(
        g.wait_mode(copter::GUIDED, None, secs(3)),
        "SET_MODE GUIDED"
    );
}

/// The legacy SET_MODE gets no ACK (the protocol has none).
fn legacy_set_mode_changes_mode_without_ack(f: Flavour) {
    let mut g = f.vehicle("cmd-setmode", "1");
    // A mode other than the start mode, and another one again.
    let (to, other) = match f {
        Flavour::Px4 => (mode::LOITER, mode::POSCTL),
        Flavour::Ardupilot => (copter::GUIDED, copter::LOITER),
    };
    g.send(&MavMessage::SET_MODE(SET_MODE_DATA {
        custom_mode: to,
        target_system: g.system_id,
        base_mode: MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
    }));
    assert!(g.wait_mode(to, None, secs(3)), "SET_MODE {to}");
    // The answer would have come within one tick; 1 s more is plenty.
    g.pump(Duration::from_secs(1));
    let acks: Vec<_> =
        g.rx.iter()
            .filter(|m| matches!(m, MavMessage::COMMAND_ACK(_)))
            .collect();
    assert!(acks.is_empty(), "SET_MODE was acknowledged: {acks:?}");
    // Addressed to another system: ignored.
    g.send(&MavMessage::SET_MODE(SET_MODE_DATA {
        custom_mode: other,
        target_system: g.system_id + 1,
        base_mode: MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
    }));
    g.pump(Duration::from_millis(500));
    // Two heartbeats later (1 Hz) the mode is still the one set.
    for _ in 0..2 {
        let h = g.heartbeat().expect("heartbeat");
        assert_eq!(h.custom_mode, to, "SET_MODE for system 2 obeyed");
    }
}

/// Addressing, unknown commands, retries, AVAILABLE_MODES, PING, TIMESYNC.
fn command_protocol(f: Flavour) {
    let mut g = f.vehicle("cmd-proto", "1");
    let us = g.system_id;

    // A real common command this vehicle does not implement: UNSUPPORTED.
    assert_eq!(
        g.command(
            MavCmd::MAV_CMD_DO_GRIPPER,
            [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
        ),
        Some(MavResult::MAV_RESULT_UNSUPPORTED),
        "DO_GRIPPER"
    );

    // Addressed to another system or another component: no ACK at all, and
    // not executed (DO_SET_MODE AUTO.LOITER / GUIDED would change the
    // heartbeat).
    let change = match f {
        Flavour::Px4 => f.mode_params(mode::LOITER),
        Flavour::Ardupilot => f.mode_params(copter::GUIDED),
    };
    g.send_command(MavCmd::MAV_CMD_DO_SET_MODE, change, us + 1, 1, 0);
    g.send_command(MavCmd::MAV_CMD_DO_SET_MODE, change, us, 2, 0);
    // An ACK comes within a tick (2 ms) of arrival; 1.5 s is 750 ticks.
    assert_eq!(
        g.ack_for(MavCmd::MAV_CMD_DO_SET_MODE, Duration::from_millis(1500)),
        None,
        "a command for system {} / component 2 was answered",
        us + 1
    );
    let h = g.heartbeat().expect("heartbeat");
    assert_eq!(
        h.custom_mode,
        f.mode(Mode::Idle),
        "a command for another target ran"
    );
    // Broadcast target 0/0 is ours: answered.
    assert_eq!(
        g.command_to(
            MavCmd::MAV_CMD_REQUEST_MESSAGE,
            [HEARTBEAT_DATA::ID as f32, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            0,
            0,
            0
        ),
        ACCEPTED,
        "target 0/0"
    );

    // A rejected take-off (disarmed): TEMPORARILY_REJECTED, with the reason
    // (PX4: param 7 NaN, MIS_TAKEOFF_ALT; ArduCopter: 1 m above home).
    let (takeoff, denied_text, why) = match f {
        Flavour::Px4 => ([NAN; 7], "Takeoff denied", "disarmed"),
        Flavour::Ardupilot => ([0.0, 0.0, 0.0, NAN, 0.0, 0.0, 1.0], "Takeoff:", "arm first"),
    };
    assert_eq!(
        g.command(MavCmd::MAV_CMD_NAV_TAKEOFF, takeoff),
        TEMP_REJECTED,
        "take-off while disarmed"
    );
    let t = g.text_or_wait(denied_text, secs(2)).expect("refusal text");
    assert!(t.contains(why), "{t}");
    // Its retry (confirmation 1, same parameters, within 3 s): the same
    // answer from the cache, not a second execution (no second text).
    assert_eq!(
        g.command_to(MavCmd::MAV_CMD_NAV_TAKEOFF, takeoff, us, 1, 1),
        TEMP_REJECTED,
        "retry"
    );
    g.pump(Duration::from_millis(500));
    assert_eq!(
        g.texts_containing(denied_text).len(),
        1,
        "the retry was executed again: {:?}",
        g.texts()
    );

    // AVAILABLE_MODES, all of them (param 2 = 0): PX4's 7 or the 8
    // ArduCopter modes flown here, indices 1..=n.
    assert_eq!(
        g.command(
            MavCmd::MAV_CMD_REQUEST_MESSAGE,
            [
                AVAILABLE_MODES_DATA::ID as f32,
                0.0,
                0.0,
                0.0,
                0.0,
                0.0,
                0.0
            ]
        ),
        ACCEPTED,
        "REQUEST_MESSAGE AVAILABLE_MODES"
    );
    // They follow the ACK in the same tick; 1 s collects any extra ones.
    let modes: Vec<AVAILABLE_MODES_DATA> = g
        .pump(Duration::from_secs(1))
        .into_iter()
        .filter_map(|m| match m {
            MavMessage::AVAILABLE_MODES(a) => Some(a),
            _ => None,
        })
        .collect();
    let want: Vec<(u32, &str)> = match f {
        Flavour::Px4 => vec![
            (mode::POSCTL, "POSCTL"),
            (mode::OFFBOARD, "OFFBOARD"),
            (mode::TAKEOFF, "AUTO.TAKEOFF"),
            (mode::LOITER, "AUTO.LOITER"),
            (mode::MISSION, "AUTO.MISSION"),
            (mode::LAND, "AUTO.LAND"),
            (mode::RTL, "AUTO.RTL"),
        ],
        // pymavlink's mode_mapping_acm names, in flavour.rs SUPPORTED order.
        Flavour::Ardupilot => vec![
            (copter::ALT_HOLD, "ALT_HOLD"),
            (copter::AUTO, "AUTO"),
            (copter::GUIDED, "GUIDED"),
            (copter::LOITER, "LOITER"),
            (copter::RTL, "RTL"),
            (copter::LAND, "LAND"),
            (copter::POSHOLD, "POSHOLD"),
            (copter::BRAKE, "BRAKE"),
        ],
    };
    assert_eq!(modes.len(), want.len(), "AVAILABLE_MODES count: {modes:?}");
    for (k, (m, &(custom, name))) in modes.iter().zip(&want).enumerate() {
        assert_eq!(usize::from(m.mode_index), k + 1, "index order");
        assert_eq!(usize::from(m.number_modes), want.len());
        assert_eq!(m.custom_mode, custom, "{name}");
        assert_eq!(m.mode_name.to_str().unwrap_or(""), name);
    }
    // One of them by index (param 2 = 4): just AUTO.LOITER (PX4), LOITER
    // (ArduCopter).
    assert_eq!(
        g.command(
            MavCmd::MAV_CMD_REQUEST_MESSAGE,
            [
                AVAILABLE_MODES_DATA::ID as f32,
                4.0,
                0.0,
                0.0,
                0.0,
                0.0,
                0.0
            ]
        ),
        ACCEPTED
    );
    let one: Vec<_> = g
        .pump(Duration::from_millis(500))
        .into_iter()
        .filter_map(|m| match m {
            MavMessage::AVAILABLE_MODES(a) => Some(a),
            _ => None,
        })
        .collect();
    assert_eq!(one.len(), 1, "{one:?}");
    assert_eq!((one[0].mode_index, one[0].custom_mode), (4, want[3].0));

    // PING request (target 0/0): answered with the same seq and time, to us.
    g.send(&MavMessage::PING(PING_DATA {
        time_usec: 123_456_789,
        seq: 4242,
        target_system: 0,
        target_component: 0,
    }));
    let p = g
        .next(secs(2), |m| match m {
            MavMessage::PING(p) => Some(p.clone()),
            _ => None,
        })
        .expect("PING answer");
    assert_eq!(p.seq, 4242);
    assert_eq!(p.time_usec, 123_456_789);
    assert_eq!((p.target_system, p.target_component), (255, 190));

    // TIMESYNC request (tc1 = 0): answered with our clock (ns) and ts1 echoed.
    g.send(&MavMessage::TIMESYNC(TIMESYNC_DATA {
        tc1: 0,
        ts1: 987_654_321,
        target_system: 0,
        target_component: 0,
    }));
    let t = g
        .next(secs(2), |m| match m {
            MavMessage::TIMESYNC(t) => Some(t.clone()),
            _ => None,
        })
        .expect("TIMESYNC answer");
    assert_eq!(t.ts1, 987_654_321, "ts1 echoed");
    assert!(t.tc1 > 0, "tc1 is the vehicle's clock: {}", t.tc1);
}

/// Arming on the floor: ACCEPTED, the heartbeat says armed, a second arm is
/// ACCEPTED (idempotent), and a disarm on the floor needs no force.
fn arming_on_the_ground(f: Flavour) {
    let mut g = f.vehicle("cmd-arm", "1");
    assert_eq!(g.armed(), Some(false));
    assert_eq!(g.arm(), ACCEPTED, "arm");
    assert!(g.wait_armed(true, secs(3)), "heartbeat not armed");
    assert_eq!(g.arm(), ACCEPTED, "arm again");
    assert_eq!(
        g.texts_containing("Armed by command").len(),
        1,
        "{:?}",
        g.texts()
    );
    assert!(g.wait_armed(true, secs(3)));
    assert_eq!(disarm(&mut g, false), ACCEPTED, "disarm on the floor");
    assert!(g.wait_armed(false, secs(3)), "heartbeat still armed");
    // COMMAND_INT NAV_LAND is answered too: on the floor, disarmed, it is
    // just the mode LAND.
    assert_eq!(
        g.command_int(
            MavCmd::MAV_CMD_NAV_LAND,
            MavFrame::MAV_FRAME_GLOBAL,
            [0.0, 0.0, 0.0, NAN],
            0,
            0,
            NAN
        ),
        ACCEPTED,
        "COMMAND_INT NAV_LAND"
    );
    assert!(g.wait_mode(f.mode(Mode::Land), Some(false), secs(3)));
    // Arming is refused in LAND (commander's rule), with the reason.
    assert_eq!(g.arm(), TEMP_REJECTED, "arm in AUTO.LAND");
    assert!(g.text_or_wait("Arming denied", secs(2)).is_some());
}

/// Take-off (PX4: param 7 NaN = MIS_TAKEOFF_ALT; ArduCopter: GUIDED, param 7
/// = 1 m above home), its retry, a refused disarm in flight, the second
/// take-off (PX4: AMSL, flown; ArduCopter: refused in the air, as
/// takeoff.cpp), a take-off below home, and NAV_LAND.
fn takeoff_retry_amsl_and_land(f: Flavour) {
    let mut g = f.vehicle("cmd-takeoff", "4");
    let home = g.home_position().expect("HOME_POSITION");
    f.guided(&mut g);
    assert_eq!(g.arm(), ACCEPTED, "arm");
    assert!(g.wait_armed(true, secs(3)));
    let us = g.system_id;
    let first = match f {
        Flavour::Px4 => [NAN; 7],
        Flavour::Ardupilot => [0.0, 0.0, 0.0, NAN, 0.0, 0.0, 1.0],
    };
    assert_eq!(
        g.command_to(MavCmd::MAV_CMD_NAV_TAKEOFF, first, us, 1, 0),
        ACCEPTED,
        "take-off; {:?}",
        g.texts()
    );
    // A ground station that missed the ACK retries (confirmation 1): the
    // same answer, and the climb is not restarted.
    assert_eq!(
        g.command_to(MavCmd::MAV_CMD_NAV_TAKEOFF, first, us, 1, 1),
        ACCEPTED,
        "take-off retry"
    );
    assert!(
        g.wait_landed_state(MavLandedState::MAV_LANDED_STATE_IN_AIR, secs(30)),
        "never IN_AIR"
    );
    assert!(
        g.wait_mode(f.mode(Mode::Hover), Some(true), secs(30)),
        "take-off did not end in the hover mode"
    );
    let hover = g
        .wait_settled_z(-1.0, 0.05, 1000, secs(20))
        .expect("no hover within 5 cm of 1 m");
    assert!(hover.len() >= 5, "{} samples", hover.len());
    let starts = g.texts_containing("Takeoff to");
    assert_eq!(
        starts,
        vec!["Takeoff to 1.00 m".to_string()],
        "{:?}",
        g.texts()
    );
    assert!(g.wait_landed_state(MavLandedState::MAV_LANDED_STATE_IN_AIR, secs(3)));

    // Disarm in flight without force: not now, still armed.
    assert_eq!(disarm(&mut g, false), TEMP_REJECTED, "disarm in flight");
    assert!(g.text_or_wait("Disarm denied", secs(2)).is_some());
    assert_eq!(g.armed(), Some(true), "disarmed in flight");

    match f {
        Flavour::Px4 => {
            // Param 7 is AMSL (PX4): home + 1.5 m.
            let home_amsl = home.altitude as f32 / 1000.0;
            let p7 = home_amsl + 1.5;
            let t = [NAN, NAN, NAN, NAN, NAN, NAN, p7];
            assert_eq!(
                g.command(MavCmd::MAV_CMD_NAV_TAKEOFF, t),
                ACCEPTED,
                "AMSL take-off"
            );
            assert!(g.wait_mode(mode::LOITER, Some(true), secs(30)));
            assert!(
                g.wait_settled_z(-1.5, 0.05, 1000, secs(20)).is_some(),
                "no hover at 1.5 m above home after the AMSL take-off"
            );
            // Below home AMSL (a relative height sent as AMSL): DENIED, saying so.
            let t = [NAN, NAN, NAN, NAN, NAN, NAN, 1.0];
            assert_eq!(
                g.command(MavCmd::MAV_CMD_NAV_TAKEOFF, t),
                DENIED,
                "take-off below home"
            );
            let why = g.text_or_wait("below home", secs(2)).expect("refusal text");
            assert!(why.contains("AMSL"), "{why}");
        }
        Flavour::Ardupilot => {
            // In the air a take-off is refused (takeoff.cpp: only landed),
            // and the hover stays where it is.
            let t = [0.0, 0.0, 0.0, NAN, 0.0, 0.0, 1.5];
            assert_eq!(
                g.command(MavCmd::MAV_CMD_NAV_TAKEOFF, t),
                TEMP_REJECTED,
                "take-off in the air"
            );
            assert!(
                g.text_or_wait("already flying", secs(2)).is_some(),
                "{:?}",
                g.texts()
            );
            assert!(
                g.wait_settled_z(-1.0, 0.05, 1000, secs(20)).is_some(),
                "the hover moved after a refused take-off"
            );
            // Not above home (0 m, or below): DENIED, saying so.
            let t = [0.0, 0.0, 0.0, NAN, 0.0, 0.0, -1.0];
            assert_eq!(
                g.command(MavCmd::MAV_CMD_NAV_TAKEOFF, t),
                DENIED,
                "take-off below home"
            );
            let why = g
                .text_or_wait("must be above home", secs(2))
                .expect("refusal text");
            assert!(why.contains("-1"), "{why}");
        }
    }

    // NAV_LAND: lands, disarms, and the mode returns to the idle one.
    assert_eq!(
        g.command(
            MavCmd::MAV_CMD_NAV_LAND,
            [0.0, 0.0, 0.0, NAN, NAN, NAN, NAN]
        ),
        ACCEPTED,
        "NAV_LAND"
    );
    assert!(g.wait_mode(f.mode(Mode::Land), Some(true), secs(3)), "LAND");
    assert!(
        g.wait_mode(f.mode(Mode::Idle), Some(false), secs(60)),
        "never landed and disarmed into the idle mode; texts {:?}",
        g.texts()
    );
    assert!(g.wait_landed_state(MavLandedState::MAV_LANDED_STATE_ON_GROUND, secs(3)));
    let p = g.local_position().expect("position");
    assert!(p.z.abs() < 0.05, "landed at z = {}", p.z);
}

/// DO_REPOSITION (COMMAND_INT, LOCAL_NED, metres × 1e4) then RTL: back over
/// home, landed, disarmed.
fn reposition_then_rtl_lands_at_home(f: Flavour) {
    let mut g = f.vehicle("cmd-rtl", "4");
    f.take_off(&mut g);
    // 1 m North, 0.5 m East, 1 m up (z down).
    assert_eq!(
        g.command_int(
            MavCmd::MAV_CMD_DO_REPOSITION,
            MavFrame::MAV_FRAME_LOCAL_NED,
            [-1.0, 0.0, 0.0, NAN],
            10_000,
            5_000,
            -1.0
        ),
        ACCEPTED,
        "DO_REPOSITION"
    );
    // At 0.5 m/s (MPC_XY_CRUISE) the 1.1 m take a few seconds.
    let near = |p: &LOCAL_POSITION_NED_DATA, x: f32, y: f32| {
        (p.x - x).abs() < 0.05 && (p.y - y).abs() < 0.05 && (p.z + 1.0).abs() < 0.05
    };
    assert!(
        g.next(secs(30), |m| match m {
            MavMessage::LOCAL_POSITION_NED(p) if near(p, 1.0, 0.5) => Some(()),
            _ => None,
        })
        .is_some(),
        "never reached (1, 0.5, -1) NED"
    );
    assert!(
        g.wait_mode(f.mode(Mode::Hover), Some(true), secs(3)),
        "reposition holds (AUTO.LOITER / GUIDED)"
    );
    assert_eq!(
        g.command(MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH, [0.0; 7]),
        ACCEPTED,
        "RTL"
    );
    assert!(g.wait_mode(f.mode(Mode::Rtl), Some(true), secs(3)), "RTL");
    assert!(
        g.wait_mode(f.mode(Mode::Idle), Some(false), secs(60)),
        "RTL never landed and disarmed; texts {:?}",
        g.texts()
    );
    assert!(g.wait_landed_state(MavLandedState::MAV_LANDED_STATE_ON_GROUND, secs(3)));
    // Home is (0, 0, 0); the Appendix B landing touches down within 5 cm of
    // its point (tests/missions.rs), 10 cm leaves room for the estimate.
    let p = g.local_position().expect("position");
    assert!(
        p.x.hypot(p.y) < 0.10 && p.z.abs() < 0.05,
        "landed at ({}, {}, {}), not home",
        p.x,
        p.y,
        p.z
    );
}

/// Force disarm (param 2 = 21196) in flight is obeyed at once.
fn force_disarm_in_flight(f: Flavour) {
    let mut g = f.vehicle("cmd-force", "2");
    f.guided(&mut g);
    assert_eq!(g.arm(), ACCEPTED);
    assert_eq!(f.takeoff(&mut g, None), ACCEPTED);
    // Airborne: 0.5 m up (the land detector's airborne threshold is well below).
    assert!(
        g.next(secs(30), |m| match m {
            MavMessage::LOCAL_POSITION_NED(p) if p.z < -0.5 => Some(()),
            _ => None,
        })
        .is_some(),
        "never climbed to 0.5 m"
    );
    assert_eq!(
        disarm(&mut g, false),
        TEMP_REJECTED,
        "unforced disarm in flight"
    );
    assert_eq!(disarm(&mut g, true), ACCEPTED, "forced disarm in flight");
    assert!(
        g.wait_armed(false, secs(3)),
        "still armed after a forced disarm"
    );
    // Motors off: SERVO_OUTPUT_RAW says 0.
    let s = g
        .next(secs(3), |m| match m {
            MavMessage::SERVO_OUTPUT_RAW(s) => Some(s.clone()),
            _ => None,
        })
        .expect("SERVO_OUTPUT_RAW");
    assert_eq!(
        [s.servo1_raw, s.servo2_raw, s.servo3_raw, s.servo4_raw],
        [0; 4]
    );
}

/// DO_CHANGE_SPEED beyond the Qball's cruise maximum flies the maximum and says
/// so (a script written for a faster vehicle still runs); a climb-speed request
/// and nonsense speeds are refused with the reason; refused PARAM_SETs and the
/// capped speed are in events.log.
fn change_speed_caps_at_the_vehicle_limit_and_says_so(f: Flavour) {
    let mut g = f.vehicle("change-speed", "max");
    let cruise = |g: &mut Gcs| g.param_read("MPC_XY_CRUISE").map(|v| v.param_value);
    assert_eq!(
        g.command(
            MavCmd::MAV_CMD_DO_CHANGE_SPEED,
            [1.0, 1.2, -1.0, 0.0, 0.0, 0.0, 0.0]
        ),
        ACCEPTED
    );
    assert_eq!(cruise(&mut g), Some(1.2));
    assert_eq!(
        g.command(
            MavCmd::MAV_CMD_DO_CHANGE_SPEED,
            [1.0, 12.0, -1.0, 0.0, 0.0, 0.0, 0.0]
        ),
        ACCEPTED
    );
    assert_eq!(
        cruise(&mut g),
        Some(3.0),
        "capped at MPC_XY_CRUISE's maximum"
    );
    let said = g.text_or_wait("12 m/s asked, flying 3 m/s", secs(3));
    assert!(
        said.is_some(),
        "no STATUSTEXT for the cap; texts {:?}",
        g.texts()
    );
    for (p, says) in [
        (
            [2.0, 1.0, -1.0, 0.0, 0.0, 0.0, 0.0],
            "climb speed is not settable",
        ),
        ([1.0, 1e30, -1.0, 0.0, 0.0, 0.0, 0.0], "Speed:"),
    ] {
        assert_eq!(
            g.command(MavCmd::MAV_CMD_DO_CHANGE_SPEED, p),
            DENIED,
            "{p:?}"
        );
        assert!(
            g.text_or_wait(says, secs(3)).is_some(),
            "{says}: {:?}",
            g.texts()
        );
    }
    assert_eq!(cruise(&mut g), Some(3.0), "refusals change nothing");
    // A refused PARAM_SET is logged with its reason.
    g.param_set("MPC_XY_CRUISE", 50.0, MavParamType::MAV_PARAM_TYPE_REAL32);
    g.pump(Duration::from_millis(300));
    let dir = g.log_dir();
    let (_, _) = g.stop();
    let events =
        std::fs::read_to_string(dir.expect("log dir").join("events.log")).expect("events.log");
    assert!(
        events.contains("accepted: Speed: 12 m/s asked, flying 3 m/s"),
        "{events}"
    );
    assert!(
        events.contains("refused: Speed: climb speed is not settable"),
        "{events}"
    );
    assert!(
        events.contains("PARAM_SET refused:") && events.contains("MPC_XY_CRUISE"),
        "{events}"
    );
}
