//! The parameter protocol as a ground station uses it (PARAM_REQUEST_LIST /
//! _READ / PARAM_SET, PREFLIGHT_STORAGE) against the `autopilot sitl` vehicle:
//! the table of docs/parameters.md, PX4's bytewise INT32 encoding and the
//! C-cast one pymavlink sends (param_proto.rs), refusals with the unchanged
//! value, the parameter file, and gains changed in flight. Each test runs in
//! both flavours (`name::px4`, `name::ardupilot`: common/flavour.rs); the
//! ArduPilot flavour answers INT32 values C-cast.

mod common;

use common::flavour::{both_flavours, Flavour, Mode};
use common::{documented_params, int_bits, param_name, Gcs};
use mavlink::dialects::common::*;
use std::collections::BTreeMap;
use std::time::Duration;

const REAL32: MavParamType = MavParamType::MAV_PARAM_TYPE_REAL32;
const INT32: MavParamType = MavParamType::MAV_PARAM_TYPE_INT32;
const ACCEPTED: Option<MavResult> = Some(MavResult::MAV_RESULT_ACCEPTED);
const TEMP_REJECTED: Option<MavResult> = Some(MavResult::MAV_RESULT_TEMPORARILY_REJECTED);

fn secs(s: u64) -> Duration {
    Duration::from_secs(s)
}

both_flavours!(
    list_is_the_documented_table,
    read_set_and_refusals,
    storage_round_trip,
    armed_refusals_takeoff_alt_and_gain_in_flight,
);

fn storage(g: &mut Gcs, action: f32) -> Option<MavResult> {
    g.command(
        MavCmd::MAV_CMD_PREFLIGHT_STORAGE,
        [action, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    )
}

/// Reads `name` and checks the vehicle holds `want`.
fn assert_holds(f: Flavour, g: &mut Gcs, name: &str, want: f64) {
    let v = g
        .param_read(name)
        .unwrap_or_else(|| panic!("no PARAM_VALUE for {name}"));
    assert_eq!(f.value_of(&v), want, "{name} held");
}

/// PARAM_REQUEST_LIST: the whole table of docs/parameters.md, each index once.
fn list_is_the_documented_table(f: Flavour) {
    let doc = documented_params();
    assert!(
        doc.len() >= 30,
        "docs/parameters.md table not parsed: {doc:?}"
    );
    for (k, d) in doc.iter().enumerate() {
        assert_eq!(d.index, k, "docs table rows out of order at {}", d.name);
    }
    let mut g = f.vehicle("par-list", "1");
    g.send(&MavMessage::PARAM_REQUEST_LIST(PARAM_REQUEST_LIST_DATA {
        target_system: g.system_id,
        target_component: 1,
    }));
    // The list leaves at 10 values per 2 ms tick, so all of it within a few
    // ticks; 2 s also catches any duplicate sent late.
    let got: Vec<PARAM_VALUE_DATA> = g
        .pump(secs(2))
        .into_iter()
        .filter_map(|m| match m {
            MavMessage::PARAM_VALUE(v) => Some(v),
            _ => None,
        })
        .collect();
    let mut by_index: BTreeMap<u16, Vec<&PARAM_VALUE_DATA>> = BTreeMap::new();
    for v in &got {
        by_index.entry(v.param_index).or_default().push(v);
    }
    assert_eq!(got.len(), doc.len(), "PARAM_VALUE count");
    for d in &doc {
        let vs = by_index
            .get(&(d.index as u16))
            .unwrap_or_else(|| panic!("index {} ({}) never sent", d.index, d.name));
        assert_eq!(vs.len(), 1, "index {} sent {} times", d.index, vs.len());
        let v = vs[0];
        let name = param_name(v);
        assert_eq!(name, d.name, "name at index {}", d.index);
        assert!(name.len() <= 16, "{name}: longer than param_id");
        assert_eq!(usize::from(v.param_count), doc.len(), "{name}: param_count");
        let ty = match d.ty.as_str() {
            "INT32" => INT32,
            "REAL32" => REAL32,
            other => panic!("{name}: documented type {other}"),
        };
        assert_eq!(v.param_type, ty, "{name}: type");
        // The documented default, as an f32 (REAL32) or exactly (INT32).
        let held = f.value_of(v);
        let tol = if ty == INT32 {
            0.0
        } else {
            1e-6 * d.default.abs()
        };
        assert!(
            (held - d.default).abs() <= tol,
            "{name}: holds {held}, documented default {}",
            d.default
        );
    }
}

/// PARAM_REQUEST_READ by name and by index, PARAM_SET of REAL32 and INT32
/// (both encodings), and every refusal on the floor.
fn read_set_and_refusals(f: Flavour) {
    let mut g = f.vehicle("par-set", "1");
    let doc = documented_params();
    let index_of = |n: &str| doc.iter().position(|d| d.name == n).expect("documented");

    // Read by name.
    let v = g.param_read("RGTC_KX").expect("RGTC_KX");
    assert_eq!(usize::from(v.param_index), index_of("RGTC_KX"));
    assert_eq!((v.param_value, v.param_type), (6.0, REAL32));
    // Read by index (the id sent is ignored).
    let i = index_of("LARS_Z_K1") as i16;
    let v = g.param_read_index(i).expect("index read");
    assert_eq!(param_name(&v), "LARS_Z_K1");
    assert_eq!(v.param_value, 3.0);
    // An unknown name: no PARAM_VALUE (there is no value), a warning instead.
    g.send(&MavMessage::PARAM_REQUEST_READ(PARAM_REQUEST_READ_DATA {
        param_index: -1,
        target_system: g.system_id,
        target_component: 1,
        param_id: "NO_SUCH_PARAM".into(),
    }));
    let t = g.wait_text("no parameter", secs(2)).expect("warning");
    assert!(t.contains("NO_SUCH_PARAM"), "{t}");

    // REAL32 in range: the new value comes back (and is held).
    let v = g.param_set("LARS_X_K1", 4.5, REAL32).expect("PARAM_VALUE");
    assert_eq!(v.param_value, 4.5);
    assert_eq!(usize::from(v.param_index), index_of("LARS_X_K1"));
    assert_holds(f, &mut g, "LARS_X_K1", 4.5);

    // INT32, bytewise (QGC, MAVSDK) and C-cast (pymavlink), both accepted in
    // both flavours; the answer is always the flavour's encoding (PX4
    // bytewise, ArduPilot C-cast).
    let cases: [(&str, f32, MavParamType, i32); 4] = [
        ("LARS_REF", int_bits(0), INT32, 0),
        ("LARS_REF", 1.0, INT32, 1),
        ("CTRL_TYPE", 1.0, REAL32, 1),
        ("CTRL_TYPE", int_bits(0), INT32, 0),
    ];
    for (name, raw, ty, want) in cases {
        let v = g.param_set(name, raw, ty).expect("PARAM_VALUE");
        assert_eq!(v.param_type, INT32, "{name}");
        assert_eq!(
            v.param_value.to_bits(),
            f.int_param(want).to_bits(),
            "{name} <- {raw:e} as {ty:?}: the answer's encoding"
        );
        assert_eq!(
            f.value_of(&v),
            f64::from(want),
            "{name} <- {raw:e} as {ty:?}"
        );
        assert_holds(f, &mut g, name, f64::from(want));
    }
    let warned: Vec<String> = g
        .texts()
        .into_iter()
        .filter(|t| t.contains("CTRL_TYPE") || t.contains("LARS_REF"))
        .collect();
    assert!(
        warned.is_empty(),
        "an accepted set was warned about: {warned:?}"
    );

    // Refusals: the unchanged value back, and a STATUSTEXT saying why.
    let refusals: [(&str, f32, MavParamType, f64, &str); 4] = [
        (
            "LARS_TILT_MAX",
            95.0,
            REAL32,
            35.0,
            "LARS_TILT_MAX: 95 not in [1, 79]",
        ),
        (
            "LARS_X_K1",
            f32::NAN,
            REAL32,
            4.5,
            "LARS_X_K1: value is not finite",
        ),
        (
            "CTRL_TYPE",
            int_bits(5),
            INT32,
            0.0,
            "CTRL_TYPE: 5 not in [0, 1]",
        ),
        (
            "CTRL_TYPE",
            0.5,
            REAL32,
            0.0,
            "CTRL_TYPE: 0.5 is not an integer",
        ),
    ];
    for (name, raw, ty, held, why) in refusals {
        let v = g.param_set(name, raw, ty).expect("PARAM_VALUE");
        assert_eq!(f.value_of(&v), held, "{name} <- {raw}: reply");
        let t = g.wait_text(name, secs(2)).expect("refusal text");
        assert_eq!(t, why);
        assert_holds(f, &mut g, name, held);
    }
    // An unknown name: only a warning.
    g.send(&MavMessage::PARAM_SET(PARAM_SET_DATA {
        param_value: 1.0,
        target_system: g.system_id,
        target_component: 1,
        param_id: "NOT_A_PARAM".into(),
        param_type: REAL32,
    }));
    let t = g.wait_text("NOT_A_PARAM", secs(2)).expect("warning");
    assert_eq!(t, "NOT_A_PARAM: no such parameter");
    assert!(
        !g.rx
            .iter()
            .any(|m| matches!(m, MavMessage::PARAM_VALUE(v) if param_name(v) == "NOT_A_PARAM")),
        "a PARAM_VALUE for an unknown name"
    );
}

/// PREFLIGHT_STORAGE: save (1) writes the --param-file, a new vehicle on the
/// same file starts with its values, reset (2) restores the defaults, and
/// load (0) reads the file again.
fn storage_round_trip(f: Flavour) {
    let root = common::scratch(&format!("par-store-{}", f.name()));
    let mut g = f.start_in(root.clone(), "1");
    assert!(g.wait_healthy(secs(10)));
    assert_eq!(
        g.param_set("LARS_X_K1", 4.5, REAL32).map(|v| v.param_value),
        Some(4.5)
    );
    assert_eq!(
        g.param_set("MPC_XY_CRUISE", 0.75, REAL32)
            .map(|v| v.param_value),
        Some(0.75)
    );
    assert_eq!(
        g.param_set("CTRL_TYPE", f.int_param(1), INT32)
            .map(|v| f.value_of(&v)),
        Some(1.0)
    );
    assert_eq!(storage(&mut g, 1.0), ACCEPTED, "save");
    let file = root.join("params.txt");
    let text = std::fs::read_to_string(&file).expect("params.txt written");
    let lines: Vec<&str> = text
        .lines()
        .filter(|l| !l.starts_with('#') && l.contains('='))
        .collect();
    assert_eq!(lines.len(), documented_params().len(), "{text}");
    for want in [
        "LARS_X_K1=4.5",
        "MPC_XY_CRUISE=0.75",
        "CTRL_TYPE=1",
        "LARS_Y_K1=3",
    ] {
        assert!(lines.contains(&want), "{want} not in\n{text}");
    }
    let (code, _) = g.stop();
    assert_eq!(code, Some(130), "SIGINT exit");

    // A new vehicle on the same parameter file.
    let mut g = f.start_in(root.clone(), "1");
    assert_holds(f, &mut g, "LARS_X_K1", 4.5);
    assert_holds(f, &mut g, "MPC_XY_CRUISE", 0.75);
    assert_holds(f, &mut g, "CTRL_TYPE", 1.0);
    // Reset to defaults, then load the file again.
    assert_eq!(storage(&mut g, 2.0), ACCEPTED, "reset");
    assert_holds(f, &mut g, "LARS_X_K1", 3.0);
    assert_holds(f, &mut g, "CTRL_TYPE", 0.0);
    assert_eq!(storage(&mut g, 0.0), ACCEPTED, "load");
    assert_holds(f, &mut g, "LARS_X_K1", 4.5);
    assert_holds(f, &mut g, "CTRL_TYPE", 1.0);
    // An action that does not exist: DENIED.
    assert_eq!(
        storage(&mut g, 3.0),
        Some(MavResult::MAV_RESULT_DENIED),
        "PREFLIGHT_STORAGE 3"
    );
}

/// Armed: CTRL_TYPE and loading the file are refused; MIS_TAKEOFF_ALT and a
/// z-loop gain change are taken, the take-off goes to the new height, the
/// hover survives the gain change, and events.log records both changes.
/// ArduPilot: MIS_TAKEOFF_ALT is only PX4's default for a NaN param 7 (an
/// ArduCopter take-off always names its height), so the take-off asks for
/// 1.5 m itself; the parameter change is taken and logged all the same.
fn armed_refusals_takeoff_alt_and_gain_in_flight(f: Flavour) {
    let mut g = f.vehicle("par-flight", "2");
    f.guided(&mut g);
    assert_eq!(g.arm(), ACCEPTED, "arm");
    assert!(g.wait_armed(true, secs(3)));
    // CTRL_TYPE rebuilds the controller: refused armed, value unchanged.
    let v = g
        .param_set("CTRL_TYPE", f.int_param(1), INT32)
        .expect("PARAM_VALUE");
    assert_eq!(f.value_of(&v), 0.0, "CTRL_TYPE reply while armed");
    let t = g.wait_text("CTRL_TYPE", secs(2)).expect("refusal text");
    assert!(t.contains("disarm first"), "{t}");
    assert_holds(f, &mut g, "CTRL_TYPE", 0.0);
    // Loading or resetting the parameters armed: not now.
    assert_eq!(storage(&mut g, 0.0), TEMP_REJECTED, "load while armed");
    assert_eq!(storage(&mut g, 2.0), TEMP_REJECTED, "reset while armed");
    // MIS_TAKEOFF_ALT 1.5: the NaN take-off goes to 1.5 m.
    let v = g
        .param_set("MIS_TAKEOFF_ALT", 1.5, REAL32)
        .expect("PARAM_VALUE");
    assert_eq!(v.param_value, 1.5);
    let height = match f {
        Flavour::Px4 => None,
        Flavour::Ardupilot => Some(1.5),
    };
    assert_eq!(f.takeoff(&mut g, height), ACCEPTED, "take-off");
    assert!(
        g.wait_mode(f.mode(Mode::Hover), Some(true), secs(30)),
        "take-off never ended; texts {:?}",
        g.texts()
    );
    assert_eq!(
        g.texts_containing("Takeoff to"),
        vec!["Takeoff to 1.50 m".to_string()]
    );
    assert!(
        g.wait_settled_z(-1.5, 0.05, 1000, secs(20)).is_some(),
        "no hover within 5 cm of 1.5 m"
    );
    // The z loop's k1 from 3 to 4 in flight: the hover holds.
    let v = g.param_set("LARS_Z_K1", 4.0, REAL32).expect("PARAM_VALUE");
    assert_eq!(v.param_value, 4.0);
    let mut zs: Vec<(u32, f32)> = Vec::new();
    while zs.last().map_or(0, |l| l.0 - zs[0].0) < 3000 {
        let p = g.local_position().expect("LOCAL_POSITION_NED");
        zs.push((p.time_boot_ms, p.z));
    }
    let worst = zs.iter().map(|&(_, z)| (z + 1.5).abs()).fold(0.0, f32::max);
    assert!(
        worst < 0.05,
        "hover left by {worst} m within 3 s of the gain change: {zs:?}"
    );
    let log = g.log_dir().expect("log folder");
    let (code, _) = g.stop();
    assert_eq!(code, Some(130), "SIGINT exit");
    let events = std::fs::read_to_string(log.join("events.log")).expect("events.log");
    let params: Vec<&str> = events.lines().filter(|l| l.contains("PARAM ")).collect();
    assert!(
        params.iter().any(|l| l.contains("PARAM LARS_Z_K1 3 -> 4")),
        "{events}"
    );
    assert!(
        params
            .iter()
            .any(|l| l.contains("PARAM MIS_TAKEOFF_ALT 1 -> 1.5")),
        "{events}"
    );
    assert_eq!(params.len(), 2, "only the two changes: {params:?}");
}
