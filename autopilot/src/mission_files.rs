//! Mission items ↔ ground-station mission files (QGC WPL 110, QGroundControl
//! `.plan`; `mission::formats`), and the Appendix B TOML files through them.
//!
//! Frames. Written files put every item with a position in
//! MAV_FRAME_GLOBAL_RELATIVE_ALT (3): latitude and longitude in degrees (the
//! geodetic origin's tangent plane, `qball::geo::GeoOrigin`, as the vehicle
//! reads global items), altitude above home; latitude = longitude = 0 is
//! "here" (an item whose x, y are not given). Items without a position use
//! MAV_FRAME_MISSION (2) with x = y = z = 0. Why global and not LOCAL_NED:
//! MAVProxy's `wp load` scales x and y of every item with a location by 1e7
//! (pymavlink `wp_to_mission_item_int`), which is right only for degrees;
//! Mission Planner and QGroundControl show global items on their maps.
//! Degrees are written as full f64, so a file reads back to the same world
//! point (within 1e-9 m), not to the 1.1 cm of MISSION_ITEM_INT's 1e-7°.
//! Read files may also use GLOBAL (0) / GLOBAL_INT (5) (altitude AMSL),
//! GLOBAL_RELATIVE_ALT_INT (6), LOCAL_NED (1) and LOCAL_ENU (4) (metres).
//! Home is the file's home row / `plannedHomePosition`.
//! Pure: no I/O (main.rs reads and writes the files).

use mission::formats::{FileMission, Row};
use mission::items::{self, ItemContext};
use mission::{Item, MissionFile};
use qball::geo::GeoOrigin;
use qball::Vec3;

/// MAV_FRAME_MISSION and MAV_FRAME_GLOBAL_RELATIVE_ALT.
const MISSION: u8 = 2;
const GLOBAL_RELATIVE_ALT: u8 = 3;

/// Items → file rows, home at `home_m` (world, z up, m).
pub fn to_file(items: &[Item], origin: &GeoOrigin, home_m: [f64; 3]) -> FileMission {
    let (hlat, hlon, halt) = origin.to_geodetic(&Vec3::from(home_m));
    let rows = items
        .iter()
        .map(|it| {
            let (frame, x, y, z) = match it.pos_m {
                None => (MISSION, 0.0, 0.0, 0.0),
                Some([wx, wy, wz]) => {
                    let alt = wz - home_m[2];
                    if wx.is_nan() && wy.is_nan() {
                        (GLOBAL_RELATIVE_ALT, 0.0, 0.0, alt)
                    } else {
                        let (lat, lon, _) = origin.to_geodetic(&Vec3::new(wx, wy, wz));
                        (GLOBAL_RELATIVE_ALT, lat, lon, alt)
                    }
                }
            };
            Row {
                frame,
                command: it.command,
                params: it.params,
                x,
                y,
                z,
                autocontinue: it.autocontinue,
            }
        })
        .collect();
    FileMission {
        home: [hlat, hlon, halt],
        rows,
    }
}

/// File rows → items (seq from 0) and home (world, m).
pub fn from_file(m: &FileMission, origin: &GeoOrigin) -> Result<(Vec<Item>, [f64; 3]), String> {
    let h = origin.from_geodetic(m.home[0], m.home[1], m.home[2]);
    let home = [h.x, h.y, h.z];
    let mut out = Vec::with_capacity(m.rows.len());
    for (i, r) in m.rows.iter().enumerate() {
        let seq = u16::try_from(i).map_err(|_| "more than 65535 items".to_string())?;
        let global = |alt_world: f64| -> Result<[f64; 3], String> {
            if r.x.abs() > 90.0 || r.y.abs() > 180.0 {
                return Err(format!(
                    "item {}: latitude/longitude {}, {} out of range",
                    i + 1,
                    r.x,
                    r.y
                ));
            }
            if r.x == 0.0 && r.y == 0.0 {
                Ok([f64::NAN, f64::NAN, alt_world])
            } else {
                let p = origin.from_geodetic(r.x, r.y, origin.alt_m);
                Ok([p.x, p.y, alt_world])
            }
        };
        let pos_m = match r.frame {
            2 => None,
            0 | 5 => Some(global(r.z - origin.alt_m)?),
            3 | 6 => Some(global(home[2] + r.z)?),
            1 => Some([r.x, -r.y, -r.z]),
            4 => Some([r.y, -r.x, r.z]),
            f => return Err(format!("item {}: frame {f} not supported", i + 1)),
        };
        out.push(Item {
            seq,
            command: r.command,
            params: r.params,
            pos_m,
            autocontinue: r.autocontinue,
        });
    }
    Ok((out, home))
}

/// A TOML mission as a ground-station file's contents.
pub fn mission_to_file(file: &MissionFile, origin: &GeoOrigin) -> FileMission {
    to_file(&items::from_plan(file), origin, file.start_m)
}

/// A ground-station file's contents as an Appendix B TOML mission (named
/// `name`), if the items have that form (take-off, track, land); else the
/// reason.
pub fn file_to_mission(
    m: &FileMission,
    origin: &GeoOrigin,
    name: &str,
) -> Result<MissionFile, String> {
    let (items, home) = from_file(m, origin)?;
    let ctx = ItemContext {
        home_m: home,
        ..ItemContext::default()
    };
    items::to_mission_file(&items, &ctx, name).map_err(|e| e.to_string())
}

/// Checks that a file's items make a mission the vehicle can fly (the
/// converter's checks, home from the file): the number of legs.
pub fn check_flyable(m: &FileMission, origin: &GeoOrigin) -> Result<usize, String> {
    let (items, home) = from_file(m, origin)?;
    let ctx = ItemContext {
        home_m: home,
        ..ItemContext::default()
    };
    items::to_sequence(&items, &ctx)
        .map(|c| c.sequence.legs.len())
        .map_err(|e| e.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;
    use mission::formats::Format;

    /// |a − b| within f32's resolution of the larger (plus 1 nm for values
    /// that should be 0 and come back through the tangent plane).
    fn close(a: &serde_json::Value, b: &serde_json::Value, path: &str) -> Result<(), String> {
        use serde_json::Value as V;
        match (a, b) {
            (V::Number(x), V::Number(y)) => {
                let (x, y) = (
                    x.as_f64().unwrap_or(f64::NAN),
                    y.as_f64().unwrap_or(f64::NAN),
                );
                let tol = f64::from(f32::EPSILON) * x.abs().max(y.abs()) + 1e-9;
                if (x - y).abs() <= tol {
                    Ok(())
                } else {
                    Err(format!("{path}: {x} vs {y}"))
                }
            }
            (V::Object(x), V::Object(y)) => {
                for (k, v) in x {
                    let w = y.get(k).ok_or(format!("{path}.{k} missing"))?;
                    close(v, w, &format!("{path}.{k}"))?;
                }
                Ok(())
            }
            (V::Array(x), V::Array(y)) if x.len() == y.len() => x
                .iter()
                .zip(y)
                .enumerate()
                .try_for_each(|(i, (v, w))| close(v, w, &format!("{path}[{i}]"))),
            _ if a == b => Ok(()),
            _ => Err(format!("{path}: {a} vs {b}")),
        }
    }

    #[test]
    fn every_shipped_mission_round_trips_through_both_formats() {
        let origin = GeoOrigin::default();
        for (name, text) in mission::shipped_missions() {
            let file = MissionFile::from_toml_str(text).expect("shipped");
            for format in [Format::Wpl, Format::Plan] {
                let written = format.write(&mission_to_file(&file, &origin));
                let read = format
                    .read(&written)
                    .unwrap_or_else(|e| panic!("{name} {format:?}: {e}"));
                let again = file_to_mission(&read, &origin, &file.name)
                    .unwrap_or_else(|e| panic!("{name} {format:?}: {e}"));
                let (a, b) = (
                    serde_json::to_value(file.plan).expect("json"),
                    serde_json::to_value(again.plan).expect("json"),
                );
                close(&a, &b, "plan").unwrap_or_else(|e| panic!("{name} {format:?}: {e}"));
                for k in 0..3 {
                    assert!(
                        (again.start_m[k] - file.start_m[k]).abs() < 1e-9,
                        "{name}: start {:?} vs {:?}",
                        again.start_m,
                        file.start_m
                    );
                }
            }
        }
    }

    /// mission/missions/gcs/NAME.{waypoints,plan}: generated from the TOML
    /// with the default origin, checked in. `UPDATE_MISSION_FILES=1`
    /// rewrites them (after a mission or a format changes).
    #[test]
    fn shipped_ground_station_files_are_current() {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../mission/missions/gcs");
        let update = std::env::var_os("UPDATE_MISSION_FILES").is_some();
        let origin = crate::config::Config::default().gcs.origin;
        let mut stale = Vec::new();
        for (name, text) in mission::shipped_missions() {
            let file = MissionFile::from_toml_str(text).expect("shipped");
            let fm = mission_to_file(&file, &origin);
            for (ext, format) in [("waypoints", Format::Wpl), ("plan", Format::Plan)] {
                let path = dir.join(format!("{name}.{ext}"));
                let want = format.write(&fm);
                let have = std::fs::read_to_string(&path).unwrap_or_default();
                if have != want {
                    if update {
                        std::fs::create_dir_all(&dir).expect("dir");
                        std::fs::write(&path, &want).expect("write");
                    } else {
                        stale.push(path.display().to_string());
                    }
                }
            }
        }
        assert!(
            stale.is_empty(),
            "stale (regenerate: UPDATE_MISSION_FILES=1 cargo test -p autopilot --lib mission_files): {stale:?}"
        );
    }

    /// The hand-made samples (one per format, standard items only, as a
    /// ground station writes them) read and make a flyable mission.
    #[test]
    fn hand_made_samples_read_and_fly() {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data");
        let origin = crate::config::Config::default().gcs.origin;
        for (name, format) in [
            ("sample-mission.waypoints", Format::Wpl),
            ("sample-mission.plan", Format::Plan),
        ] {
            let text = std::fs::read_to_string(dir.join(name)).expect("sample");
            let fm = format.read(&text).unwrap_or_else(|e| panic!("{name}: {e}"));
            assert!(
                fm.rows.iter().all(|r| r.command < 31000),
                "{name}: standard items only"
            );
            let legs = check_flyable(&fm, &origin).unwrap_or_else(|e| panic!("{name}: {e}"));
            assert!(legs >= 3, "{name}: {legs} legs");
            assert_eq!(fm.rows[0].command, 22, "{name}: starts with NAV_TAKEOFF");
        }
    }

    #[test]
    fn local_and_amsl_frames_read_where_they_say() {
        let origin = GeoOrigin::default();
        let row = |frame, x, y, z| Row {
            frame,
            command: 16,
            params: [0.0; 4],
            x,
            y,
            z,
            autocontinue: true,
        };
        let (lat, lon, _) = origin.to_geodetic(&Vec3::new(1.0, -2.0, 0.0));
        let m = FileMission {
            home: [origin.lat_deg, origin.lon_deg, origin.alt_m + 0.5],
            rows: vec![
                row(1, 1.0, 2.0, -1.5),
                row(4, 2.0, 1.0, 1.5),
                row(0, lat, lon, origin.alt_m + 1.5),
                row(3, lat, lon, 1.0),
            ],
        };
        let (items, home) = from_file(&m, &origin).expect("reads");
        assert!((home[2] - 0.5).abs() < 1e-9);
        for it in &items {
            let p = it.pos_m.expect("position");
            assert!(
                (p[0] - 1.0).abs() < 1e-6 && (p[1] + 2.0).abs() < 1e-6 && (p[2] - 1.5).abs() < 1e-6,
                "item {}: {p:?}",
                it.seq
            );
        }
    }
}
