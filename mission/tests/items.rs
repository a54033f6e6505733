//! mission::items: MAVLink mission items ↔ legs ↔ Appendix B mission files.
//!
//! "Wire" below means what MISSION_ITEM_INT can carry: params f32, local-frame
//! x and y as integers of 0.1 mm, z f32. Round trips are checked both exactly
//! (items built in memory) and through [`wire`] (within f32 precision).

use mission::items::{
    cmd, from_plan, limits, to_mission_file, to_sequence, Converted, ItemContext,
    DEFAULT_ACCEPTANCE_M,
};
use mission::{
    shipped_missions, Circle, HeightCircle, Hold, Item, ItemError, LandSpec, Leg, Lissajous,
    MissionFile, Plan, Sequence, TakeoffSpec, TrackSpec, Trajectory, TrajectorySpec, TransferMode,
    TransferSpec, VerticalCircle,
};
use proptest::prelude::*;
use serde::Serialize;
use std::f64::consts::{PI, TAU};

const NAN: f64 = f64::NAN;

fn ctx_at(home_m: [f64; 3]) -> ItemContext {
    ItemContext {
        home_m,
        takeoff_alt_m: 1.25,
        cruise_speed_mps: 0.5,
        max_items: 100,
    }
}

fn ctx() -> ItemContext {
    ctx_at([0.0; 3])
}

fn item(command: u16, params: [f64; 4], pos_m: Option<[f64; 3]>) -> Item {
    Item {
        seq: 0,
        command,
        params,
        pos_m,
        autocontinue: true,
    }
}

/// Number the items 0.. as an upload would.
fn numbered(mut items: Vec<Item>) -> Vec<Item> {
    for (i, it) in items.iter_mut().enumerate() {
        it.seq = i as u16;
    }
    items
}

fn convert(items: Vec<Item>) -> Result<Converted, ItemError> {
    to_sequence(&numbered(items), &ctx())
}

fn legs(items: Vec<Item>) -> Vec<Leg> {
    match convert(items) {
        Ok(c) => c.sequence.legs,
        Err(e) => panic!("conversion failed: {e}"),
    }
}

fn err(items: Vec<Item>) -> ItemError {
    match convert(items) {
        Ok(c) => panic!("accepted: {:?}", c.sequence),
        Err(e) => e,
    }
}

/// Assert an InvalidParam for (seq, param) and return its reason.
fn invalid(items: Vec<Item>, want_seq: u16, want_param: u8) -> String {
    match err(items) {
        ItemError::InvalidParam { seq, param, reason } => {
            assert_eq!((seq, param), (want_seq, want_param), "{reason}");
            reason
        }
        e => panic!("expected InvalidParam({want_seq}, {want_param}), got {e:?}"),
    }
}

/// Assert a BadSequence at `want_seq` and return its reason.
fn bad_sequence(result: Result<impl std::fmt::Debug, ItemError>, want_seq: u16) -> String {
    match result {
        Err(ItemError::BadSequence { seq, reason }) => {
            assert_eq!(seq, want_seq, "{reason}");
            reason
        }
        other => panic!("expected BadSequence at {want_seq}, got {other:?}"),
    }
}

fn waypoint(pos: [f64; 3]) -> Item {
    item(cmd::NAV_WAYPOINT, [0.0, 0.0, 0.0, NAN], Some(pos))
}

fn qb_params(p: [f64; 4]) -> Item {
    item(cmd::QB_PARAMS, p, None)
}

/// A valid QB_TRACK_CIRCLE and its continuation.
fn circle_items() -> Vec<Item> {
    vec![
        item(
            cmd::QB_TRACK_CIRCLE,
            [10.0, 0.5, 1.0, 0.0],
            Some([0.0, 0.0, 1.0]),
        ),
        qb_params([0.0, 0.0, 0.0, 0.0]),
    ]
}

/// What MISSION_ITEM_INT carries of an item: params through f32, x and y on
/// the 0.1 mm grid of a local frame, z through f32. NaN stays NaN.
fn wire(items: &[Item]) -> Vec<Item> {
    let grid = |v: f64| {
        if v.is_nan() {
            v
        } else {
            (v * 1e4).round() / 1e4
        }
    };
    items
        .iter()
        .map(|it| Item {
            params: it.params.map(|p| p as f32 as f64),
            pos_m: it
                .pos_m
                .map(|[x, y, z]| [grid(x), grid(y), z as f32 as f64]),
            ..*it
        })
        .collect()
}

/// Compare two serializable values number by number: equal within 1e-6
/// relative (f32 keeps 6e-8), NaN equals NaN; everything else exactly.
fn approx(a: &toml::Value, b: &toml::Value, path: &str) -> Result<(), String> {
    use toml::Value as V;
    match (a, b) {
        (V::Float(x), V::Float(y)) => {
            let same = (x.is_nan() && y.is_nan())
                || x == y
                || (x - y).abs() <= 1e-6 * x.abs().max(y.abs());
            if same {
                Ok(())
            } else {
                Err(format!("{path}: {x} vs {y}"))
            }
        }
        (V::Array(x), V::Array(y)) if x.len() == y.len() => x
            .iter()
            .zip(y)
            .enumerate()
            .try_for_each(|(i, (x, y))| approx(x, y, &format!("{path}[{i}]"))),
        (V::Table(x), V::Table(y)) => {
            let kx: Vec<_> = x.keys().collect();
            let ky: Vec<_> = y.keys().collect();
            if kx != ky {
                return Err(format!("{path}: keys {kx:?} vs {ky:?}"));
            }
            x.iter()
                .try_for_each(|(k, v)| approx(v, &y[k], &format!("{path}.{k}")))
        }
        (x, y) if x == y => Ok(()),
        (x, y) => Err(format!("{path}: {x} vs {y}")),
    }
}

fn assert_approx<T: Serialize>(got: &T, want: &T) {
    let g = toml::Value::try_from(got).expect("serializes");
    let w = toml::Value::try_from(want).expect("serializes");
    if let Err(e) = approx(&g, &w, "") {
        panic!("differs at {e}\ngot:  {g}\nwant: {w}");
    }
}

/// The whole round trip for one mission file; `Err` describes a failure.
fn check_round_trip(file: &MissionFile) {
    let ctx = ItemContext {
        home_m: file.start_m,
        ..ctx()
    };
    let items = from_plan(file);
    for (i, it) in items.iter().enumerate() {
        assert_eq!(usize::from(it.seq), i);
    }
    let plan_seq = Sequence::from_plan(&file.plan);

    // In memory: exact.
    let back = to_mission_file(&items, &ctx, &file.name).expect("converts back");
    assert_eq!(
        MissionFile {
            description: file.description.clone(),
            ..back.clone()
        },
        *file
    );
    let conv = to_sequence(&items, &ctx).expect("converts");
    assert_eq!(conv.sequence, plan_seq);
    // The legs come from NAV_TAKEOFF, the QB_TRACK_* item and NAV_LAND.
    let cmds: Vec<u16> = conv
        .leg_items
        .iter()
        .map(|&s| items[usize::from(s)].command)
        .collect();
    assert_eq!(cmds[0], cmd::NAV_TAKEOFF);
    assert!((cmd::QB_TRACK_HOLD..=cmd::QB_TRACK_LISSAJOUS).contains(&cmds[1]));
    assert_eq!(cmds[2], cmd::NAV_LAND);

    // It is a mission file: its TOML parses back to itself.
    let text = toml::to_string(&back).expect("serializes");
    let parsed = MissionFile::from_toml_str(&text).expect("parses");
    assert_eq!(parsed, back);

    // Through the wire: within f32 precision.
    let sent = wire(&items);
    let back = to_mission_file(&sent, &ctx, &file.name).expect("converts back from the wire");
    assert_approx(
        &MissionFile {
            description: file.description.clone(),
            ..back
        },
        file,
    );
    let conv = to_sequence(&sent, &ctx).expect("converts from the wire");
    assert_approx(&conv.sequence, &plan_seq);
}

#[test]
fn every_shipped_mission_round_trips() {
    let missions = shipped_missions();
    assert_eq!(missions.len(), 6);
    for (name, text) in missions {
        let file = MissionFile::from_toml_str(text).expect("valid");
        eprintln!("{name}: {} items", from_plan(&file).len());
        check_round_trip(&file);
    }
}

#[test]
fn from_plan_layout() {
    let (_, text) = shipped_missions()
        .into_iter()
        .find(|(n, _)| *n == "appendix-b-lissajous")
        .expect("shipped");
    let file = MissionFile::from_toml_str(text).expect("valid");
    let items = from_plan(&file);
    let cmds: Vec<u16> = items.iter().map(|i| i.command).collect();
    assert_eq!(
        cmds,
        [
            cmd::QB_SET_TAKEOFF,
            cmd::QB_SET_TRANSFER,
            cmd::QB_PARAMS,
            cmd::QB_SET_LAND,
            cmd::QB_PARAMS,
            cmd::NAV_TAKEOFF,
            cmd::QB_TRACK_LISSAJOUS,
            cmd::QB_PARAMS,
            cmd::QB_PARAMS,
            cmd::QB_PARAMS,
            cmd::NAV_LAND,
        ]
    );
    // Positions only where they are positions.
    assert!(items[..5].iter().all(|i| i.pos_m.is_none()));
    assert_eq!(items[6].pos_m, Some([0.0, 0.0, 1.2]));
    assert!(items[7..10].iter().all(|i| i.pos_m.is_none()));
    let t = items[5].pos_m.expect("takeoff altitude");
    assert!(t[0].is_nan() && t[1].is_nan() && t[2] == 1.2);
    assert_eq!(items[10].pos_m, None);
    // Every command has a name.
    assert!(cmds.iter().all(|&c| cmd::name(c).is_some()));
}

#[test]
fn empty_mission_is_an_empty_sequence() {
    let c = to_sequence(&[], &ctx()).expect("valid");
    assert_eq!(c, Converted::default());
    // Settings alone give no legs either.
    let c = convert(vec![item(
        cmd::DO_CHANGE_SPEED,
        [1.0, 1.0, -1.0, 0.0],
        None,
    )])
    .expect("ok");
    assert!(c.sequence.legs.is_empty() && c.leg_items.is_empty());
}

#[test]
fn no_space() {
    let items = vec![waypoint([0.0, 0.0, 1.0]); 4];
    let small = ItemContext {
        max_items: 3,
        ..ctx()
    };
    assert_eq!(
        to_sequence(&numbered(items.clone()), &small),
        Err(ItemError::NoSpace { count: 4, max: 3 })
    );
    let exact = ItemContext {
        max_items: 4,
        ..ctx()
    };
    assert!(to_sequence(&numbered(items), &exact).is_ok());
}

#[test]
fn unsupported_commands() {
    // NAV_VTOL_TAKEOFF, DO_SET_SERVO, SPATIAL_USER_1..5, USER_5, NAV_LAND_LOCAL.
    for command in [84, 183, 31005, 31006, 31007, 31008, 31009, 31014, 23] {
        let e = err(vec![
            waypoint([0.0, 0.0, 1.0]),
            item(command, [0.0; 4], None),
        ]);
        assert_eq!(e, ItemError::Unsupported { seq: 1, command });
    }
}

#[test]
fn out_of_order_seq_is_a_bad_sequence() {
    let mut items = numbered(vec![waypoint([0.0, 0.0, 1.0]); 3]);
    items.swap(1, 2);
    let r = bad_sequence(to_sequence(&items, &ctx()), 2);
    assert!(r.contains("out of order"), "{r}");
}

#[test]
fn invalid_params_name_the_param() {
    let wp = |p: [f64; 4], pos: Option<[f64; 3]>| vec![item(cmd::NAV_WAYPOINT, p, pos)];
    let at = Some([0.0, 0.0, 1.0]);
    // Param 1: hold time negative, NaN, longer than a day.
    for hold in [-1.0, NAN, 1e6] {
        invalid(wp([hold, 0.0, 0.0, NAN], at), 0, 1);
    }
    // Param 2: acceptance radius.
    for acc in [-0.1, NAN, 150.0] {
        invalid(wp([0.0, acc, 0.0, NAN], at), 0, 2);
    }
    // Param 4: yaw beyond a turn, infinite.
    for yaw in [720.0, f64::INFINITY] {
        invalid(wp([0.0, 0.0, 0.0, yaw], at), 0, 4);
    }
    // Params 5-7: missing, NaN, too far, infinite.
    let r = invalid(wp([0.0; 4], None), 0, 5);
    assert!(r.contains("required"), "{r}");
    invalid(wp([0.0; 4], Some([NAN, 0.0, 1.0])), 0, 5);
    invalid(wp([0.0; 4], Some([0.0, 5e3, 1.0])), 0, 6);
    invalid(wp([0.0; 4], Some([0.0, 0.0, f64::INFINITY])), 0, 7);
    invalid(wp([0.0; 4], Some([0.0, 0.0, NAN])), 0, 7);

    // Param 3 of a shape: the circle's angular rate.
    let mut c = circle_items();
    c[0].params[2] = 1e3;
    let r = invalid(c, 0, 3);
    assert!(r.contains("omega_radps"), "{r}");
    // Shape params must be finite: NaN duration, negative radius.
    let mut c = circle_items();
    c[0].params[0] = NAN;
    invalid(c, 0, 1);
    let mut c = circle_items();
    c[0].params[1] = -0.5;
    invalid(c, 0, 2);
    // A continuation's params name the continuation item.
    let mut c = circle_items();
    c[1].params[1] = NAN;
    let r = invalid(c, 1, 2);
    assert!(r.contains("yaw_rate_radps"), "{r}");
    // Reserved params must be 0 or NaN.
    let mut c = circle_items();
    c[1].params[3] = 7.0;
    let r = invalid(c, 1, 4);
    assert!(r.contains("reserved"), "{r}");
    let mut c = circle_items();
    c[1].params[3] = NAN;
    assert!(convert(c).is_ok());

    // Take-off below home.
    let r = invalid(
        vec![item(
            cmd::NAV_TAKEOFF,
            [0.0, 0.0, 0.0, NAN],
            Some([NAN, NAN, -0.5]),
        )],
        0,
        7,
    );
    assert!(r.contains("above home"), "{r}");
    // DO_CHANGE_SPEED: climb speed type, zero speed.
    invalid(
        vec![item(cmd::DO_CHANGE_SPEED, [2.0, 1.0, -1.0, 0.0], None)],
        0,
        1,
    );
    invalid(
        vec![item(cmd::DO_CHANGE_SPEED, [1.0, 0.0, -1.0, 0.0], None)],
        0,
        2,
    );
    // NAV_LAND with x but no y.
    invalid(
        vec![item(
            cmd::NAV_LAND,
            [0.0, 0.0, 0.0, NAN],
            Some([0.5, NAN, NAN]),
        )],
        0,
        6,
    );
    // NAV_LOITER_TURNS: zero radius, heading-required not a bool, too many turns.
    let turns = |p: [f64; 4]| vec![item(cmd::NAV_LOITER_TURNS, p, Some([0.0, 0.0, 1.0]))];
    invalid(turns([2.0, 0.0, 0.0, 0.0]), 0, 3);
    // 0.5 m/s on 1 mm would be 500 rad/s.
    invalid(turns([2.0, 0.0, -1e-3, 0.0]), 0, 3);
    invalid(turns([2.0, 0.5, 1.0, 0.0]), 0, 2);
    let r = invalid(turns([1e6, 0.0, 1.0, 0.0]), 0, 1);
    assert!(r.contains("86400"), "{r}");
    // QB_SET_LAND: motors-off height not above the final height.
    let r = invalid(
        vec![
            item(cmd::QB_SET_LAND, [0.5, 0.1, 1.0, 0.3], None),
            qb_params([0.2, 0.0, 0.0, 0.0]),
        ],
        1,
        1,
    );
    assert!(r.contains("final_height_m"), "{r}");
    // QB_SET_TRANSFER: unknown mode.
    invalid(
        vec![
            item(cmd::QB_SET_TRANSFER, [2.0, NAN, NAN, NAN], None),
            qb_params([NAN; 4]),
        ],
        0,
        1,
    );
    // Every limit is finite and positive (documented in docs/mavlink.md).
    for l in [
        limits::MAX_DURATION_S,
        limits::MAX_LENGTH_M,
        limits::MAX_COORD_M,
        limits::MAX_ANGLE_RAD,
        limits::MAX_YAW_DEG,
        limits::MAX_RATE_RADPS,
        limits::MAX_SPEED_MPS,
        limits::MAX_ACC_MPS2,
        limits::MAX_FACTOR,
    ] {
        assert!(l.is_finite() && l > 0.0);
    }
}

#[test]
fn continuations_are_strict() {
    // Missing at the end of the list: reported on the head.
    let r = bad_sequence(convert(vec![circle_items()[0]]), 0);
    assert!(
        r.contains("QB_TRACK_CIRCLE") && r.contains("QB_PARAMS"),
        "{r}"
    );
    // Another item where the continuation should be: reported on it.
    let mut items = vec![circle_items()[0], waypoint([0.0, 0.0, 1.0])];
    let r = bad_sequence(convert(items.clone()), 1);
    assert!(r.contains("continuation 1"), "{r}");
    // The Lissajous takes three: two are not enough.
    items = vec![
        item(
            cmd::QB_TRACK_LISSAJOUS,
            [10.0, 0.0, 0.0, 0.0],
            Some([0.0, 0.0, 1.0]),
        ),
        qb_params([0.5, 0.5, 0.2, 0.0]),
        qb_params([0.6, 1.2, 0.9, 0.0]),
        waypoint([0.0, 0.0, 1.0]),
    ];
    let r = bad_sequence(convert(items.clone()), 3);
    assert!(r.contains("continuation 3"), "{r}");
    items[3] = qb_params([0.0; 4]);
    assert!(convert(items).is_ok());
    // A stray continuation: first, after a waypoint, one too many.
    bad_sequence(convert(vec![qb_params([0.0; 4])]), 0);
    bad_sequence(
        convert(vec![waypoint([0.0, 0.0, 1.0]), qb_params([0.0; 4])]),
        1,
    );
    let mut items = circle_items();
    items.push(qb_params([0.0; 4]));
    let r = bad_sequence(convert(items), 2);
    assert!(r.contains("QB_PARAMS"), "{r}");
    // Settings with a continuation are strict too.
    bad_sequence(convert(vec![item(cmd::QB_SET_LAND, [NAN; 4], None)]), 0);
}

#[test]
fn takeoff_altitude_defaults_to_mis_takeoff_alt_above_home() {
    let home = [0.4, -0.2, 0.3];
    let c = ctx_at(home);
    for pos in [None, Some([NAN; 3])] {
        let items = vec![item(cmd::NAV_TAKEOFF, [0.0, 0.0, 0.0, NAN], pos)];
        let conv = to_sequence(&items, &c).expect("valid");
        let [Leg::Takeoff(t)] = conv.sequence.legs.as_slice() else {
            panic!("{:?}", conv.sequence)
        };
        assert_eq!(t.height_m, 0.3 + 1.25);
        assert_eq!(
            TakeoffSpec {
                height_m: TakeoffSpec::default().height_m,
                ..*t
            },
            TakeoffSpec::default()
        );
    }
    // Given: absolute world z. With a heading, a turn in place follows.
    let conv = to_sequence(
        &[item(
            cmd::NAV_TAKEOFF,
            [0.0, 0.0, 0.0, 90.0],
            Some([NAN, NAN, 1.0]),
        )],
        &c,
    )
    .expect("valid");
    assert_eq!(conv.leg_items, [0, 0]);
    match conv.sequence.legs.as_slice() {
        [Leg::Takeoff(t), Leg::Goto {
            pos_m,
            yaw_rad,
            hold_s,
            ..
        }] => {
            assert_eq!(t.height_m, 1.0);
            assert!(pos_m.iter().all(|v| v.is_nan()));
            // 90° clockwise from North (East) is −π/2 in the world frame (y West).
            assert!((yaw_rad + PI / 2.0).abs() < 1e-15);
            assert_eq!(*hold_s, 0.0);
        }
        other => panic!("{other:?}"),
    }
    // A local frame cannot send NaN x, y: the launch point (within the
    // acceptance radius) is "here", so the climb stays a single leg.
    for xy in [[0.4, -0.2], [0.45, -0.15]] {
        let conv = to_sequence(
            &[item(
                cmd::NAV_TAKEOFF,
                [0.0, 0.0, 0.0, NAN],
                Some([xy[0], xy[1], 1.0]),
            )],
            &c,
        )
        .expect("valid");
        assert!(
            matches!(conv.sequence.legs[..], [Leg::Takeoff(_)]),
            "{xy:?}"
        );
    }
    // Farther away: climb, then fly there.
    let conv = to_sequence(
        &[item(
            cmd::NAV_TAKEOFF,
            [0.0, 0.0, 0.0, NAN],
            Some([1.0, NAN, 1.0]),
        )],
        &c,
    )
    .expect("valid");
    match conv.sequence.legs.as_slice() {
        [Leg::Takeoff(_), Leg::Goto { pos_m, yaw_rad, .. }] => {
            assert_eq!(pos_m[0], 1.0);
            assert!(pos_m[1].is_nan() && pos_m[2].is_nan() && yaw_rad.is_nan());
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn standard_navigation_items() {
    let items = vec![
        item(
            cmd::NAV_TAKEOFF,
            [0.0, 0.0, 0.0, NAN],
            Some([NAN, NAN, 1.0]),
        ),
        item(
            cmd::NAV_WAYPOINT,
            [2.0, 0.0, 0.0, -45.0],
            Some([0.5, 0.5, 1.0]),
        ),
        item(
            cmd::NAV_WAYPOINT,
            [0.0, 0.3, 0.0, NAN],
            Some([0.0, 0.5, 1.2]),
        ),
        item(
            cmd::NAV_LOITER_TIME,
            [4.0, 0.0, 0.0, 0.0],
            Some([NAN, NAN, 0.8]),
        ),
        item(cmd::NAV_LAND, [0.0, 0.0, 0.0, 180.0], Some([0.2, 0.1, 0.0])),
        item(cmd::NAV_TAKEOFF, [0.0, 0.0, 0.0, NAN], None),
        item(cmd::NAV_LOITER_UNLIM, [0.0, 0.0, 0.0, NAN], None),
        item(cmd::NAV_RETURN_TO_LAUNCH, [0.0; 4], None),
    ];
    let conv = convert(items).expect("valid");
    assert_eq!(conv.leg_items, [0, 1, 2, 3, 4, 4, 5, 6, 7]);
    let tr = TransferSpec::default();
    let l = &conv.sequence.legs;
    assert_eq!(
        l[1],
        Leg::Goto {
            pos_m: [0.5, 0.5, 1.0],
            yaw_rad: PI / 4.0,
            hold_s: 2.0,
            acceptance_m: DEFAULT_ACCEPTANCE_M,
            transfer: tr,
        }
    );
    let Leg::Goto {
        yaw_rad,
        acceptance_m,
        ..
    } = l[2]
    else {
        panic!("{:?}", l[2])
    };
    assert!(yaw_rad.is_nan());
    assert_eq!(acceptance_m, 0.3);
    let Leg::Goto { pos_m, hold_s, .. } = l[3] else {
        panic!("{:?}", l[3])
    };
    assert!(pos_m[0].is_nan() && pos_m[1].is_nan() && pos_m[2] == 0.8);
    assert_eq!(hold_s, 4.0);
    // NAV_LAND with a heading: reposition (there, turned), then land there.
    let Leg::Goto { pos_m, yaw_rad, .. } = l[4] else {
        panic!("{:?}", l[4])
    };
    assert_eq!(&pos_m[..2], &[0.2, 0.1]);
    assert!((yaw_rad + PI).abs() < 1e-15);
    assert_eq!(
        l[5],
        Leg::Land {
            spec: LandSpec::default(),
            point_xy_m: Some([0.2, 0.1]),
            transfer: tr,
        }
    );
    assert!(matches!(l[6], Leg::Takeoff(t) if t.height_m == 1.25));
    let Leg::Goto { pos_m, hold_s, .. } = l[7] else {
        panic!("{:?}", l[7])
    };
    assert!(pos_m.iter().all(|v| v.is_nan()));
    assert_eq!(hold_s, f64::INFINITY);
    // RTL: land at home's xy.
    let home = ctx_at([0.7, -0.3, 0.0]);
    let conv =
        to_sequence(&[item(cmd::NAV_RETURN_TO_LAUNCH, [0.0; 4], None)], &home).expect("valid");
    assert!(matches!(
        conv.sequence.legs[..],
        [Leg::Land {
            point_xy_m: Some([x, y]),
            ..
        }] if x == 0.7 && y == -0.3
    ));
    // NAV_LAND without x/y: the predicted point.
    assert!(matches!(
        legs(vec![item(cmd::NAV_LAND, [0.0, 0.0, 0.0, NAN], None)])[..],
        [Leg::Land {
            point_xy_m: None,
            ..
        }]
    ));
}

fn orbit(items: Vec<Item>) -> (Circle, f64) {
    let l = legs(items);
    match l.last() {
        Some(Leg::Track {
            track:
                TrackSpec {
                    trajectory: TrajectorySpec::Circle(c),
                    duration_s,
                },
            ..
        }) => (*c, *duration_s),
        other => panic!("{other:?}"),
    }
}

#[test]
fn loiter_turns_direction_duration_and_entry() {
    let centre = [1.0, 0.5, 1.2];
    let turns = |r: f64| item(cmd::NAV_LOITER_TURNS, [3.0, 0.0, r, 0.0], Some(centre));
    // Entered from a waypoint due "north" (+x) of the centre.
    let from = waypoint([2.0, 0.5, 1.2]);
    for (radius, clockwise) in [(0.5, true), (-0.5, false)] {
        let (c, d) = orbit(vec![from, turns(radius)]);
        assert_eq!(c.center_m, centre);
        assert_eq!(c.radius_m, 0.5);
        // v = 0.5 m/s on r = 0.5 m: 1 rad/s; three turns take 6π s.
        assert!((c.omega_radps.abs() - 1.0).abs() < 1e-15);
        assert!((d - 3.0 * TAU).abs() < 1e-12);
        assert!(c.phase_rad.abs() < 1e-15, "enters at the nearest point");
        // Seen from above (z up): (p − c) × v has z < 0 when clockwise.
        let s = c.sample(1.0);
        let r = s.pos_m - nalgebra::Vector3::from(centre);
        let turn = r.cross(&s.vel_mps).z;
        assert_eq!(turn < 0.0, clockwise, "radius {radius}: {turn}");
        // Ends where it started after whole turns.
        let end = c.sample(d).pos_m;
        assert!((end - c.sample(0.0).pos_m).norm() < 1e-9);
        assert_eq!(c.yaw_rate_radps, 0.0);
    }
    // Entry point nearest a waypoint due "west" (+y) of the centre.
    let (c, _) = orbit(vec![waypoint([1.0, 3.0, 1.2]), turns(0.5)]);
    assert!((c.phase_rad - PI / 2.0).abs() < 1e-15);
}

#[test]
fn do_change_speed_affects_what_follows() {
    let speed_of = |leg: &Leg| match leg {
        Leg::Goto { transfer, .. } | Leg::Track { transfer, .. } | Leg::Land { transfer, .. } => {
            transfer.max_speed_mps
        }
        Leg::Takeoff(_) => NAN,
    };
    let change = |v: f64| item(cmd::DO_CHANGE_SPEED, [1.0, v, -1.0, 0.0], None);
    let wp = waypoint([0.0, 0.0, 1.0]);
    let l = legs(vec![
        wp,
        change(1.5),
        wp,
        change(-1.0),
        wp,
        change(NAN),
        item(
            cmd::NAV_LOITER_TURNS,
            [1.0, 0.0, 0.75, 0.0],
            Some([0.0, 0.0, 1.0]),
        ),
        change(-2.0),
        wp,
        item(cmd::NAV_LAND, [0.0, 0.0, 0.0, NAN], None),
    ]);
    let speeds: Vec<f64> = l.iter().map(speed_of).collect();
    assert_eq!(speeds, [0.5, 1.5, 1.5, 1.5, 0.5, 0.5]);
    // The orbit flies at the changed speed: 1.5 m/s on 0.75 m is 2 rad/s.
    let Leg::Track { track, .. } = l[3] else {
        panic!("{:?}", l[3])
    };
    let TrajectorySpec::Circle(c) = track.trajectory else {
        panic!("{track:?}")
    };
    assert!((c.omega_radps + 2.0).abs() < 1e-15);
    assert!((track.duration_s - PI).abs() < 1e-15);
}

#[test]
fn settings_apply_to_following_legs_and_nan_keeps() {
    let l = legs(vec![
        item(cmd::QB_SET_TAKEOFF, [0.25, NAN, 0.1, NAN], None),
        item(cmd::QB_SET_TRANSFER, [1.0, 4.0, NAN, NAN], None),
        qb_params([NAN, 0.8, NAN, NAN]),
        item(cmd::QB_SET_LAND, [NAN, 0.05, NAN, NAN], None),
        qb_params([NAN, 0.0, 0.0, 0.0]),
        item(
            cmd::NAV_TAKEOFF,
            [0.0, 0.0, 0.0, NAN],
            Some([NAN, NAN, 1.0]),
        ),
        item(cmd::QB_SET_TRANSFER, [0.0, 0.0, NAN, 0.3], None),
        qb_params([NAN; 4]),
        item(cmd::NAV_LAND, [0.0, 0.0, 0.0, NAN], None),
    ]);
    assert_eq!(l.len(), 2);
    let Leg::Takeoff(t) = l[0] else {
        panic!("{:?}", l[0])
    };
    assert_eq!(
        t,
        TakeoffSpec {
            height_m: 1.0,
            climb_rate_mps: 0.25,
            tolerance_m: 0.1,
            ..TakeoffSpec::default()
        }
    );
    let Leg::Land { spec, transfer, .. } = l[1] else {
        panic!("{:?}", l[1])
    };
    assert_eq!(
        spec,
        LandSpec {
            step_m: 0.05,
            ..LandSpec::default()
        }
    );
    assert_eq!(
        transfer,
        TransferSpec {
            mode: TransferMode::Smooth,
            duration_s: None,
            max_speed_mps: 0.3,
            max_yaw_rate_radps: 0.8,
            ..TransferSpec::default()
        }
    );
}

#[test]
fn only_the_appendix_b_form_becomes_a_mission_file() {
    let (_, text) = shipped_missions()[1];
    let file = MissionFile::from_toml_str(text).expect("valid");
    let good = from_plan(&file);
    let c = ItemContext {
        home_m: file.start_m,
        ..ctx()
    };
    assert!(to_mission_file(&good, &c, "x").is_ok());
    // The error names the item of the first leg that breaks the form.
    let no_form = |items: Vec<Item>, seq: u16| {
        let r = bad_sequence(to_mission_file(&numbered(items), &c, "x"), seq);
        assert!(r.contains("no single-plan TOML form"), "{r}");
    };
    // Items 0-4 settings, 5 take-off, 6-7 circle, 8 land.
    assert_eq!(good.len(), 9);
    // An extra waypoint between the track and the landing.
    let mut items = good.clone();
    items.insert(8, waypoint([0.0, 0.0, 1.0]));
    no_form(items, 8);
    // A waypoint after the landing.
    let mut items = good.clone();
    items.push(waypoint([0.0, 0.0, 1.0]));
    no_form(items, 9);
    // Landing at a point instead of the predicted one.
    let mut items = good.clone();
    items[8].pos_m = Some([0.0, 0.0, NAN]);
    no_form(items, 8);
    // A speed change between track and landing (the two transfers differ).
    let mut items = good.clone();
    items.insert(8, item(cmd::DO_CHANGE_SPEED, [1.0, 1.0, -1.0, 0.0], None));
    no_form(items, 9);
    // A take-off with a heading (two legs).
    let mut items = good.clone();
    items[5].params[3] = 10.0;
    no_form(items, 5);
    // No landing; only a waypoint; empty.
    no_form(good[..8].to_vec(), 7);
    no_form(vec![waypoint([0.0, 0.0, 1.0])], 0);
    no_form(vec![], 0);
    // Item errors come through unchanged.
    assert_eq!(
        to_mission_file(&[item(84, [0.0; 4], None)], &c, "x"),
        Err(ItemError::Unsupported {
            seq: 0,
            command: 84
        })
    );
}

// ---- random shapes and plans --------------------------------------------

/// Positions on the 0.1 mm grid the wire carries exactly, within ±2 m.
fn coord() -> impl Strategy<Value = f64> {
    (-20_000i32..=20_000).prop_map(|k| f64::from(k) * 1e-4)
}

fn point() -> impl Strategy<Value = [f64; 3]> {
    [coord(), coord(), coord()]
}

fn shape() -> impl Strategy<Value = TrajectorySpec> {
    let yaw = -4.0..4.0f64;
    let yaw_rate = -1.0..1.0f64;
    let rate = -2.0..2.0f64;
    let phase = -7.0..7.0f64;
    prop_oneof![
        (point(), yaw.clone())
            .prop_map(|(pos_m, yaw_rad)| TrajectorySpec::Hold(Hold { pos_m, yaw_rad })),
        (
            point(),
            0.0..2.0f64,
            rate.clone(),
            phase.clone(),
            yaw.clone(),
            yaw_rate.clone()
        )
            .prop_map(|(c, r, w, p, y, yr)| TrajectorySpec::Circle(Circle {
                center_m: c,
                radius_m: r,
                omega_radps: w,
                phase_rad: p,
                yaw_rad: y,
                yaw_rate_radps: yr,
            })),
        (
            (point(), 0.0..2.0f64, rate.clone(), phase.clone()),
            (-0.5..0.5f64, rate.clone(), phase.clone(), 0.0..40.0f64),
            (0.25..4.0f64, yaw.clone(), yaw_rate.clone())
        )
            .prop_map(|((c, r, w, p), (a, wz, pz, sw), (k, y, yr))| {
                TrajectorySpec::HeightCircle(HeightCircle {
                    center_m: c,
                    radius_m: r,
                    omega_radps: w,
                    phase_rad: p,
                    height_amplitude_m: a,
                    height_omega_radps: wz,
                    height_phase_rad: pz,
                    switch_s: sw,
                    height_omega_factor: k,
                    yaw_rad: y,
                    yaw_rate_radps: yr,
                })
            }),
        (
            point(),
            phase.clone(),
            0.0..2.0f64,
            rate.clone(),
            phase.clone(),
            yaw.clone(),
            yaw_rate.clone()
        )
            .prop_map(|(c, az, r, w, p, y, yr)| TrajectorySpec::VerticalCircle(
                VerticalCircle {
                    center_m: c,
                    azimuth_rad: az,
                    radius_m: r,
                    omega_radps: w,
                    phase_rad: p,
                    yaw_rad: y,
                    yaw_rate_radps: yr,
                }
            )),
        (
            point(),
            [-1.0..1.0f64, -1.0..1.0f64, -1.0..1.0f64],
            [rate.clone(), rate.clone(), rate.clone()],
            [phase.clone(), phase.clone(), phase],
            yaw,
            yaw_rate
        )
            .prop_map(|(c, a, w, p, y, yr)| TrajectorySpec::Lissajous(Lissajous {
                center_m: c,
                amplitude_m: a,
                omega_radps: w,
                phase_rad: p,
                yaw_rad: y,
                yaw_rate_radps: yr,
            })),
    ]
}

fn plan() -> impl Strategy<Value = Plan> {
    let takeoff = (
        0.3..2.0f64,
        0.1..2.0f64,
        0.0..10.0f64,
        0.01..0.5f64,
        0.0..20.0f64,
    )
        .prop_map(|(h, c, hv, tol, to)| TakeoffSpec {
            height_m: h,
            climb_rate_mps: c,
            hover_s: hv,
            tolerance_m: tol,
            settle_timeout_s: to,
        });
    let transfer = (
        any::<bool>(),
        proptest::option::of(1.0..10.0f64),
        0.0..5.0f64,
        (0.1..2.0f64, 0.1..2.0f64, 0.1..2.0f64, 0.5..5.0f64),
    )
        .prop_map(|(step, d, settle, (v, a, yr, md))| TransferSpec {
            mode: if step {
                TransferMode::Step
            } else {
                TransferMode::Smooth
            },
            duration_s: d,
            settle_s: settle,
            max_speed_mps: v,
            max_acc_mps2: a,
            max_yaw_rate_radps: yr,
            min_duration_s: md,
        });
    let land = (
        0.0..2.0f64,
        0.01..0.5f64,
        0.1..3.0f64,
        0.0..0.1f64,
        0.01..0.2f64,
    )
        .prop_map(|(p, s, i, f, gap)| LandSpec {
            prediction_s: p,
            step_m: s,
            step_interval_s: i,
            final_height_m: f,
            motors_off_height_m: f + gap,
        });
    (takeoff, transfer, shape(), 1.0..60.0f64, land).prop_map(|(takeoff, transfer, s, d, land)| {
        Plan {
            takeoff,
            transfer,
            track: TrackSpec {
                trajectory: s,
                duration_s: d,
            },
            land,
        }
    })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    /// Any valid plan with any shape: file → items → file and items → legs,
    /// exactly in memory and within f32 precision through the wire.
    #[test]
    fn random_plans_round_trip(plan in plan(), x in coord(), y in coord()) {
        let file = MissionFile {
            name: "random".into(),
            description: "random plan".into(),
            start_m: [x, y, 0.0],
            start_yaw_rad: 0.0,
            plan,
        };
        prop_assume!(file.validate().is_ok());
        check_round_trip(&file);
    }

    /// Arbitrary params never panic: every item list either converts or
    /// gives an ItemError.
    #[test]
    fn arbitrary_items_never_panic(
        raw in proptest::collection::vec(
            (
                prop_oneof![
                    Just(cmd::NAV_WAYPOINT), Just(cmd::NAV_LOITER_UNLIM),
                    Just(cmd::NAV_LOITER_TURNS), Just(cmd::NAV_LOITER_TIME),
                    Just(cmd::NAV_RETURN_TO_LAUNCH), Just(cmd::NAV_LAND),
                    Just(cmd::NAV_TAKEOFF), Just(cmd::DO_CHANGE_SPEED),
                    31000u16..=31014, any::<u16>(),
                ],
                [any::<f64>(), any::<f64>(), any::<f64>(), any::<f64>()],
                proptest::option::of([any::<f64>(), any::<f64>(), any::<f64>()]),
            ),
            0..12,
        )
    ) {
        let items: Vec<Item> = raw
            .into_iter()
            .map(|(command, params, pos_m)| item(command, params, pos_m))
            .collect();
        let items = numbered(items);
        if let Ok(c) = to_sequence(&items, &ctx()) {
            prop_assert_eq!(c.sequence.legs.len(), c.leg_items.len());
        }
        let _ = to_mission_file(&items, &ctx(), "x");
    }
}

/// The pymavlink example of docs/mavlink.md, as the vehicle receives it
/// (LOCAL_NED converted to the world frame, MAV_FRAME_MISSION without a
/// position), is the shipped eq. (30) mission to f32 precision.
#[test]
fn docs_example_is_paper_circle_30() {
    let sent = numbered(vec![
        item(
            cmd::NAV_TAKEOFF,
            [0.0, 0.0, 0.0, NAN],
            Some([0.0, 0.0, 1.5]),
        ),
        item(
            cmd::QB_TRACK_CIRCLE,
            [3.0 * TAU / 0.5, 0.5, -0.5, PI / 2.0],
            Some([0.0, 0.0, 1.5]),
        ),
        qb_params([0.0; 4]),
        item(cmd::NAV_LAND, [0.0, 0.0, 0.0, NAN], None),
    ]);
    let got = to_mission_file(&wire(&sent), &ctx(), "paper-circle-30").expect("plan form");
    let (_, text) = shipped_missions()
        .into_iter()
        .find(|(n, _)| *n == "paper-circle-30")
        .expect("shipped");
    let want = MissionFile::from_toml_str(text).expect("valid");
    assert_approx(
        &MissionFile {
            description: want.description.clone(),
            ..got
        },
        &want,
    );
}
