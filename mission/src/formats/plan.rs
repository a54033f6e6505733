//! QGroundControl's `.plan` file (JSON, `fileType: "Plan"`, `version: 1`),
//! the mission part: `mission.plannedHomePosition` `[lat, lon, alt AMSL]` and
//! `mission.items`, each a `SimpleItem` with its MAV_CMD `command`, MAV_FRAME
//! `frame`, `autoContinue` and the seven `params` (param 1-4, then x, y, z:
//! latitude and longitude in degrees for the global frames). A parameter
//! left out (NaN) is `null`, as QGroundControl writes it. The `geoFence` and
//! `rallyPoints` sections are written empty and ignored when read; a
//! `ComplexItem` (survey, corridor scan, structure scan) is refused.
//!
//! Written by this module: `groundStation: "QGroundControl"` (QGC checks the
//! field is there), `firmwareType` 12 (PX4; QGC uses it for command names
//! only), `vehicleType` 2 (quadrotor), mission `version` 2, `doJumpId` the
//! 1-based item number, `Altitude` / `AltitudeMode` 1 (relative) /
//! `AMSLAltAboveTerrain` null as QGC's SimpleItem has them.

use super::{check_home, check_row, FileMission, FormatError, Row};
use serde::Deserialize;
use serde_json::{json, Value};

fn or_null(v: f64) -> Value {
    if v.is_finite() {
        json!(v)
    } else {
        Value::Null
    }
}

/// The file's text.
pub fn write(m: &FileMission) -> String {
    let items: Vec<Value> = m
        .rows
        .iter()
        .enumerate()
        .map(|(i, r)| {
            let params: Vec<Value> = r
                .params
                .iter()
                .chain([r.x, r.y, r.z].iter())
                .map(|&v| or_null(v))
                .collect();
            json!({
                "AMSLAltAboveTerrain": null,
                "Altitude": or_null(r.z),
                "AltitudeMode": 1,
                "autoContinue": r.autocontinue,
                "command": r.command,
                "doJumpId": i + 1,
                "frame": r.frame,
                "params": params,
                "type": "SimpleItem",
            })
        })
        .collect();
    let plan = json!({
        "fileType": "Plan",
        "geoFence": { "circles": [], "polygons": [], "version": 2 },
        "groundStation": "QGroundControl",
        "mission": {
            "cruiseSpeed": 0.5,
            "firmwareType": 12,
            "hoverSpeed": 0.5,
            "items": items,
            "plannedHomePosition": m.home.iter().map(|&v| or_null(v)).collect::<Vec<_>>(),
            "vehicleType": 2,
            "version": 2,
        },
        "rallyPoints": { "points": [], "version": 2 },
        "version": 1,
    });
    let mut s = serde_json::to_string_pretty(&plan).unwrap_or_default();
    s.push('\n');
    s
}

#[derive(Deserialize)]
#[serde(rename_all = "camelCase")]
struct PlanFile {
    file_type: String,
    version: u32,
    mission: Mission,
}

#[derive(Deserialize)]
#[serde(rename_all = "camelCase")]
struct Mission {
    planned_home_position: [f64; 3],
    items: Vec<Simple>,
}

#[derive(Deserialize)]
#[serde(rename_all = "camelCase")]
struct RawSimple {
    #[serde(rename = "type")]
    ty: String,
    command: u16,
    frame: u8,
    params: [Option<f64>; 7],
    #[serde(default = "yes")]
    auto_continue: bool,
}

fn yes() -> bool {
    true
}

#[derive(Deserialize)]
#[serde(try_from = "RawSimple")]
struct Simple(Row);

impl TryFrom<RawSimple> for Simple {
    type Error = String;
    fn try_from(r: RawSimple) -> Result<Self, String> {
        if r.ty != "SimpleItem" {
            return Err(format!(
                "item type '{}' not supported (only SimpleItem; surveys and scans are ComplexItems)",
                r.ty
            ));
        }
        let p = r.params.map(|v| v.unwrap_or(f64::NAN));
        let row = Row {
            frame: r.frame,
            command: r.command,
            params: [p[0], p[1], p[2], p[3]],
            x: p[4],
            y: p[5],
            z: p[6],
            autocontinue: r.auto_continue,
        };
        check_row(&row, |_| (0, 0)).map_err(|e| e.what)?;
        Ok(Simple(row))
    }
}

fn located(e: serde_json::Error) -> FormatError {
    let text = e.to_string();
    let what = match text.rsplit_once(" at line ") {
        Some((w, _)) => w.to_string(),
        None => text,
    };
    FormatError {
        line: e.line(),
        column: e.column(),
        what,
    }
}

/// Reads a `.plan` file (see the module docs).
pub fn read(text: &str) -> Result<FileMission, FormatError> {
    let f: PlanFile = serde_json::from_str(text).map_err(located)?;
    // Where a key of the parsed file is (serde_json keeps no positions once
    // it has parsed): `"fileType"` and `"plannedHomePosition"` occur once; the
    // top-level `"version"` is the last one (each section has its own before
    // it, as QGroundControl writes them). (1, 1) if the text does not have it.
    let at_key = |key: &str, last: bool, what: String| {
        let needle = format!("\"{key}\"");
        let at = if last {
            text.rfind(&needle)
        } else {
            text.find(&needle)
        };
        let (line, column) = at.map_or((1, 1), |i| {
            let before = &text[..i];
            let line = before.matches('\n').count() + 1;
            let column = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
            (line, column)
        });
        FormatError { line, column, what }
    };
    if f.file_type != "Plan" {
        return Err(at_key(
            "fileType",
            false,
            format!("fileType '{}': expected 'Plan'", f.file_type),
        ));
    }
    if f.version != 1 {
        return Err(at_key(
            "version",
            true,
            format!("version {}: expected 1", f.version),
        ));
    }
    let home = f.mission.planned_home_position;
    check_home(&home, |_| (1, 1)).map_err(|e| at_key("plannedHomePosition", false, e.what))?;
    Ok(FileMission {
        home,
        rows: f.mission.items.into_iter().map(|s| s.0).collect(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> FileMission {
        FileMission {
            home: [43.0735283, -89.4012302, 266.5],
            rows: vec![
                Row {
                    frame: 3,
                    command: 22,
                    params: [0.0, 0.0, 0.0, f64::NAN],
                    x: 0.0,
                    y: 0.0,
                    z: 1.2,
                    autocontinue: true,
                },
                Row {
                    frame: 3,
                    command: 16,
                    params: [0.0; 4],
                    x: 43.07353,
                    y: -89.40123,
                    z: 1.0 / 3.0,
                    autocontinue: true,
                },
            ],
        }
    }

    #[test]
    fn round_trips_bit_for_bit() {
        let m = sample();
        let text = write(&m);
        let v: Value = serde_json::from_str(&text).expect("json");
        assert_eq!(v["fileType"], "Plan");
        assert_eq!(v["version"], 1);
        assert_eq!(v["mission"]["items"][0]["params"][3], Value::Null);
        let back = read(&text).expect("reads what it wrote");
        assert_eq!(back.home, m.home);
        assert_eq!(back.rows[1].z.to_bits(), (1.0f64 / 3.0).to_bits());
        assert!(back.rows[0].params[3].is_nan());
    }

    #[test]
    fn malformed_files_name_line_and_column() {
        let good = write(&sample());
        let e = read(&good.replacen("\"Plan\"", "\"Mission\"", 1)).expect_err("type");
        assert!(e.what.contains("fileType"), "{e}");
        let at = good.find("\"fileType\"").expect("fileType");
        assert_eq!(e.line, good[..at].matches('\n').count() + 1, "{e}");
        assert!(e.column > 1, "the key's column: {e}");
        let e = read(&good.replacen("\"command\": 22", "\"command\": 999", 1)).expect_err("cmd");
        assert!(e.what.contains("unknown command 999"), "{e}");
        assert!(e.line > 10, "the item's line: {e}");
        let e = read(&good.replacen("1.2\n", "null\n", 1)).expect_err("NaN z");
        assert!(e.what.contains("z is NaN"), "{e}");
        let e = read(&good.replacen("\"frame\": 3,", "", 1)).expect_err("missing");
        assert!(e.what.contains("frame"), "{e}");
        assert!(e.line > 1 && e.column > 0, "{e}");
        let e = read("{ \"fileType\": \"Plan\", \n  \"version\": 1, ").expect_err("cut");
        assert_eq!(e.line, 2, "{e}");
    }
}
