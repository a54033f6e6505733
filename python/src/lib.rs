//! `qball._native`: the Rust core behind the `qball` Python package.
//!
//! One flight is `autopilot::sim::fly` (what `autopilot fly-inprocess` runs),
//! with the GIL released. Its metrics come back as the JSON `fly-inprocess
//! --json` prints, and its log as one little-endian f64 matrix (row per control
//! tick, columns [`COLUMNS`]) that the Python side views with `numpy.frombuffer`
//! without a copy. Frames are the paper's: world z up, body z along the thrust.

use autopilot::config::Config;
use autopilot::control::ControllerKind;
use autopilot::flight::FlyOutput;
use autopilot::sim::closed_loop::Tick;
use autopilot::sim::fly;
use mission::{MissionFile, Phase};
use pyo3::create_exception;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyBytes;
use std::time::Instant;

create_exception!(
    _native,
    ConfigError,
    PyValueError,
    "A bad configuration override (names the key)."
);
create_exception!(
    _native,
    MissionError,
    PyValueError,
    "A mission that cannot be read or flown."
);

/// The log's columns, in order.
const COLUMNS: [&str; 38] = [
    "t_s",
    "x_m",
    "y_m",
    "z_m",
    "vx_mps",
    "vy_mps",
    "vz_mps",
    "qw",
    "qx",
    "qy",
    "qz",
    "p_radps",
    "q_radps",
    "r_radps",
    "est_x_m",
    "est_y_m",
    "est_z_m",
    "est_vx_mps",
    "est_vy_mps",
    "est_vz_mps",
    "est_qw",
    "est_qx",
    "est_qy",
    "est_qz",
    "sp_x_m",
    "sp_y_m",
    "sp_z_m",
    "sp_vx_mps",
    "sp_vy_mps",
    "sp_vz_mps",
    "sp_yaw_rad",
    "f1_n",
    "f2_n",
    "f3_n",
    "f4_n",
    "recovery",
    "phase",
    "armed_cmd",
];

/// The phase names, by the code in the log's `phase` column (−1: none).
const PHASES: [&str; 5] = ["takeoff", "transfer", "track", "land", "done"];

/// The log's phase code: autopilot.csv's ([`autopilot::flight::phase_code`]),
/// −1 where no mission phase.
fn phase_code(p: Option<Phase>) -> f64 {
    p.map_or(-1.0, autopilot::flight::phase_code)
}

/// (w, x, y, z) of a rotation matrix, by the direct (Shepperd) conversion:
/// `UnitQuaternion::from_matrix` iterates, which cost more than the flight.
fn quat(r: &nalgebra::Matrix3<f64>) -> [f64; 4] {
    let rot = nalgebra::Rotation3::from_matrix_unchecked(*r);
    let q = nalgebra::UnitQuaternion::from_rotation_matrix(&rot);
    [q.w, q.i, q.j, q.k]
}

fn push_row(v: &mut Vec<f64>, t: &Tick) {
    let s = &t.truth;
    v.push(t.time_us as f64 * 1e-6);
    v.extend(s.pos_m.iter());
    v.extend(s.vel_mps.iter());
    v.extend(quat(&s.rot));
    v.extend(s.rate_radps.iter());
    match &t.estimate {
        Some(e) => {
            v.extend(e.pos_m.iter());
            v.extend(e.vel_mps.iter());
            v.extend(quat(&e.rot));
        }
        None => v.extend([f64::NAN; 10]),
    }
    v.extend(t.setpoint.pos_m.iter());
    v.extend(t.setpoint.vel_mps.iter());
    v.push(t.setpoint.yaw_rad);
    v.extend(t.rotor_cmd_n);
    v.push(if t.recovery { 1.0 } else { 0.0 });
    v.push(phase_code(t.phase));
    v.push(if t.output.is_some() { 1.0 } else { 0.0 });
}

/// Reads a mission given as TOML text or as JSON (a dict from Python).
fn read_mission(text: &str, format: &str) -> Result<MissionFile, String> {
    match format {
        "toml" => MissionFile::from_toml_str(text).map_err(|e| e.to_string()),
        "json" => {
            let m: MissionFile = serde_json::from_str(text).map_err(|e| e.to_string())?;
            m.validate().map_err(|e| e.to_string())?;
            Ok(m)
        }
        other => Err(format!(
            "mission format '{other}': expected 'toml' or 'json'"
        )),
    }
}

/// The configuration for one flight: defaults (or `base_toml`), then the
/// controller, then the dotted overrides (a JSON object).
fn flight_config(
    base_toml: Option<&str>,
    controller: &str,
    overrides_json: &str,
) -> Result<Config, String> {
    let mut cfg = match base_toml {
        Some(t) => Config::from_toml_str(t).map_err(|e| e.to_string())?,
        None => Config::default(),
    };
    cfg.autopilot.controller = match controller {
        "lars" => ControllerKind::Lars,
        "rgtc" => ControllerKind::Rgtc,
        other => return Err(format!("controller '{other}': expected 'lars' or 'rgtc'")),
    };
    let v: serde_json::Value =
        serde_json::from_str(overrides_json).map_err(|e| format!("overrides: {e}"))?;
    let Some(obj) = v.as_object() else {
        return Err("overrides: expected a dict of dotted keys".into());
    };
    let mut list = Vec::with_capacity(obj.len());
    for (k, val) in obj {
        let tv = toml::Value::try_from(val).map_err(|e| format!("{k}: {e}"))?;
        list.push((k.clone(), tv));
    }
    autopilot::overrides::apply(&cfg, &list).map_err(|e| e.to_string())
}

enum FlyFail {
    Config(String),
    Mission(String),
}

/// Flies one mission in-process; (metrics JSON, log bytes, row count, columns).
#[pyfunction]
#[pyo3(signature = (mission_text, mission_format, controller, seed, overrides_json, base_config_toml=None, with_log=true))]
#[allow(clippy::too_many_arguments)]
fn fly_flight(
    py: Python<'_>,
    mission_text: &str,
    mission_format: &str,
    controller: &str,
    seed: u64,
    overrides_json: &str,
    base_config_toml: Option<&str>,
    with_log: bool,
) -> PyResult<(String, Py<PyBytes>, usize)> {
    let run = py.allow_threads(|| -> Result<(String, Vec<f64>), FlyFail> {
        let cfg =
            flight_config(base_config_toml, controller, overrides_json).map_err(FlyFail::Config)?;
        let file = read_mission(mission_text, mission_format).map_err(FlyFail::Mission)?;
        // One row per control tick: reserve for the mission's time limit.
        let mut log = Vec::with_capacity(if with_log {
            32 * 1024 * COLUMNS.len()
        } else {
            0
        });
        let started = Instant::now();
        let report = fly::fly(&cfg, &file, seed, |t| {
            if with_log {
                push_row(&mut log, t);
            }
        })
        .map_err(|e| FlyFail::Mission(e.to_string()))?;
        let out = FlyOutput::new(report, started.elapsed().as_secs_f64());
        let json = serde_json::to_string(&out).map_err(|e| FlyFail::Mission(e.to_string()))?;
        Ok((json, log))
    });
    match run {
        Ok((json, log)) => {
            let rows = log.len() / COLUMNS.len();
            let mut bytes = Vec::with_capacity(log.len() * 8);
            for x in &log {
                bytes.extend_from_slice(&x.to_le_bytes());
            }
            Ok((json, PyBytes::new(py, &bytes).unbind(), rows))
        }
        Err(FlyFail::Config(m)) => Err(ConfigError::new_err(m)),
        Err(FlyFail::Mission(m)) => Err(MissionError::new_err(m)),
    }
}

/// The shipped missions as (name, TOML text).
#[pyfunction]
fn shipped_missions() -> Vec<(String, String)> {
    mission::shipped_missions()
        .into_iter()
        .map(|(n, t)| (n.to_string(), t.to_string()))
        .collect()
}

/// The effective configuration (defaults, or `base_config_toml`, then the
/// overrides) as TOML, the text `autopilot config --print` shows.
#[pyfunction]
#[pyo3(signature = (overrides_json="{}", base_config_toml=None))]
fn config_toml(overrides_json: &str, base_config_toml: Option<&str>) -> PyResult<String> {
    let base = match base_config_toml {
        Some(t) => Config::from_toml_str(t).map_err(|e| ConfigError::new_err(e.to_string()))?,
        None => Config::default(),
    };
    let controller = base.autopilot.controller.to_string();
    let cfg = flight_config(base_config_toml, &controller, overrides_json)
        .map_err(ConfigError::new_err)?;
    Ok(cfg.to_toml())
}

#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(fly_flight, m)?)?;
    m.add_function(wrap_pyfunction!(shipped_missions, m)?)?;
    m.add_function(wrap_pyfunction!(config_toml, m)?)?;
    m.add("COLUMNS", COLUMNS.to_vec())?;
    m.add("PHASES", PHASES.to_vec())?;
    m.add("ConfigError", m.py().get_type::<ConfigError>())?;
    m.add("MissionError", m.py().get_type::<MissionError>())?;
    Ok(())
}
