//! The MAVLink parameter table as a view onto the typed [`Config`].
//!
//! There is one set of values: the [`Config`] tree (plus the few shell settings in
//! [`ExtraParams`] that the tree does not hold yet). Each parameter is a name, a
//! MAVLink type, a unit and a closed range onto one field of that tree, so a gain
//! changed by a ground station and one loaded from a file go through the same
//! checks: the table's range, then [`Config::validate`]. A refused change leaves
//! everything as it was.
//!
//! Every range here lies inside what `validate()` accepts (open bounds such as
//! `k1 > 0` become a small closed floor), so a value the table accepts passes
//! `Config::validate()` by construction; the post-check and roll-back are the
//! second line of defence should a future cross-field rule appear.
//!
//! Pure apart from [`ParamTable::save`] and [`ParamTable::load`], which read and
//! write a parameter file at a path given by the caller. docs/parameters.md lists
//! every parameter.

use crate::config::Config;
use crate::control::{ControllerKind, ReferenceMode};
use crate::profile::Profile;
use serde::{Deserialize, Serialize};
use std::io::{self, Write};
use std::path::{Path, PathBuf};

/// MAVLink parameter types used here (MAV_PARAM_TYPE).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ParamType {
    /// MAV_PARAM_TYPE_REAL32 (9): gains, limits, times.
    Real32,
    /// MAV_PARAM_TYPE_INT32 (6): enumerations (controller, reference mode).
    Int32,
}

impl ParamType {
    /// The MAV_PARAM_TYPE value a PARAM_VALUE message carries.
    pub fn mav_type(&self) -> u8 {
        match self {
            ParamType::Real32 => 9,
            ParamType::Int32 => 6,
        }
    }
}

/// One parameter: what a ground station sees.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ParamDef {
    /// MAVLink param_id: at most 16 characters, PX4 style (upper case, underscores).
    pub name: &'static str,
    /// MAVLink type.
    pub ty: ParamType,
    /// SI unit ("" for enumerations).
    pub unit: &'static str,
    /// Smallest accepted value (inclusive).
    pub min: f64,
    /// Largest accepted value (inclusive).
    pub max: f64,
    /// What it is, and its source ("Table 1", "Table 2", "choice").
    pub description: &'static str,
}

/// Shell settings that have no home in [`Config`] yet. Issue 4's shell (mission
/// and failsafe logic) will own them; until then they live beside the table so
/// the ground station can see and set them with the same checks.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ExtraParams {
    /// Take-off altitude above the start point, m (MIS_TAKEOFF_ALT). Choice: 1 m.
    pub takeoff_alt_m: f64,
    /// Off-board set-point loss before holding position, s (COM_OF_LOSS_T).
    /// Choice: 0.5 s, PX4's default.
    pub offboard_timeout_s: f64,
    /// After holding for this long without off-board set-points, land, s
    /// (COM_OF_LAND_T). Choice: 5 s.
    pub offboard_land_s: f64,
    /// Ground-station heartbeat loss before the data-link failsafe, s
    /// (COM_DL_LOSS_T). Choice: 5 s.
    pub gcs_loss_s: f64,
    /// Armed on the floor this long without a take-off: disarm, s
    /// (COM_DISARM_PRFLT). Choice: 10 s, PX4's default.
    pub disarm_preflight_s: f64,
    /// Peak speed of the transfers flown by modes and missions, m/s
    /// (MPC_XY_CRUISE). Choice: 0.5 m/s, the Appendix B transfer default.
    pub cruise_speed_mps: f64,
    /// Geofence: largest height above home of a commanded point, m
    /// (GF_MAX_VER_DIST). Choice: 3 m, a lab's ceiling.
    pub fence_height_m: f64,
    /// Geofence: largest horizontal distance from home of a commanded point, m
    /// (GF_MAX_HOR_DIST). Choice: 5 m, a lab's half-width.
    pub fence_distance_m: f64,
    /// What follows the off-board loss hold (COM_OBL_ACT): 0 land, 1 keep
    /// holding, 2 return to launch. Choice: 0 (land), the safe end indoors.
    pub offboard_loss_action: u8,
    /// What a vehicle outside the geofence does (GF_ACTION): 0 warn only,
    /// 1 hold then land (after 5 s), 2 return to launch, 3 land. Choice: 1.
    pub fence_action: u8,
    /// Multiplier of every default telemetry rate (MAV_RATE_MULT); 0 streams
    /// nothing but the heartbeat. Choice: 1 (docs/mavlink.md's rates).
    pub telemetry_rate_mult: f64,
    /// Ground-station link loss action (NAV_DLL_ACT): 0 none, 1 hold then
    /// land, 2 return, 3 land. Choice: 1, the default.
    pub gcs_loss_action: u8,
    /// Battery fraction that warns (BAT_LOW_THR). Choice: 0.25 (PX4 0.15 is
    /// for large packs flown far; a lab vehicle can afford to warn early).
    pub battery_low: f64,
    /// Battery fraction that lands (BAT_CRIT_THR). Choice: 0.15.
    pub battery_critical: f64,
    /// Simulated battery drain multiplier (SIM_BAT_DRAIN): 1 real, more to
    /// test the low-battery failsafe in seconds. Choice: 1.
    pub battery_drain_mult: f64,
    /// The profile these defaults came from (`autopilot::profile`); not a
    /// parameter: it selects behaviour PX4 has no parameter for (the OFFBOARD
    /// entry rule, MAV_CMD_DO_ORBIT).
    pub profile: crate::profile::Profile,
}

impl Default for ExtraParams {
    fn default() -> Self {
        Self {
            takeoff_alt_m: 1.0,
            offboard_timeout_s: 0.5,
            offboard_land_s: 5.0,
            gcs_loss_s: 5.0,
            disarm_preflight_s: 10.0,
            cruise_speed_mps: 0.5,
            fence_height_m: 3.0,
            fence_distance_m: 5.0,
            offboard_loss_action: 0,
            fence_action: 1,
            telemetry_rate_mult: 1.0,
            gcs_loss_action: 1,
            battery_low: 0.25,
            battery_critical: 0.15,
            battery_drain_mult: 1.0,
            profile: crate::profile::Profile::Lab,
        }
    }
}

impl ExtraParams {
    /// The defaults a vehicle of `profile` starts with (before the parameter file).
    pub fn for_profile(profile: Profile) -> Self {
        use crate::profile::*;
        match profile {
            Profile::Lab => Self::default(),
            Profile::Px4Sitl => ExtraParams {
                takeoff_alt_m: PX4_TAKEOFF_ALT_M,
                fence_distance_m: PX4_FENCE_DISTANCE_M,
                fence_height_m: PX4_FENCE_HEIGHT_M,
                fence_action: PX4_FENCE_ACTION,
                cruise_speed_mps: PX4_CRUISE_MPS,
                profile: Profile::Px4Sitl,
                ..Self::default()
            },
        }
    }

    /// Checks every value against the table's ranges (so a file loaded by serde
    /// is held to the same rules as a ground-station set); the error names the key.
    pub fn validate(&self) -> Result<(), String> {
        for (key, v, def) in [
            ("takeoff_alt_m", self.takeoff_alt_m, "MIS_TAKEOFF_ALT"),
            (
                "offboard_timeout_s",
                self.offboard_timeout_s,
                "COM_OF_LOSS_T",
            ),
            ("offboard_land_s", self.offboard_land_s, "COM_OF_LAND_T"),
            ("gcs_loss_s", self.gcs_loss_s, "COM_DL_LOSS_T"),
            (
                "disarm_preflight_s",
                self.disarm_preflight_s,
                "COM_DISARM_PRFLT",
            ),
            ("cruise_speed_mps", self.cruise_speed_mps, "MPC_XY_CRUISE"),
            ("fence_height_m", self.fence_height_m, "GF_MAX_VER_DIST"),
            ("fence_distance_m", self.fence_distance_m, "GF_MAX_HOR_DIST"),
            (
                "offboard_loss_action",
                f64::from(self.offboard_loss_action),
                "COM_OBL_ACT",
            ),
            ("fence_action", f64::from(self.fence_action), "GF_ACTION"),
            (
                "telemetry_rate_mult",
                self.telemetry_rate_mult,
                "MAV_RATE_MULT",
            ),
            (
                "gcs_loss_action",
                f64::from(self.gcs_loss_action),
                "NAV_DLL_ACT",
            ),
            ("battery_low", self.battery_low, "BAT_LOW_THR"),
            ("battery_critical", self.battery_critical, "BAT_CRIT_THR"),
            (
                "battery_drain_mult",
                self.battery_drain_mult,
                "SIM_BAT_DRAIN",
            ),
        ] {
            let (min, max) = index_of(def)
                .and_then(|i| DEFS.get(i))
                .map_or((f64::NAN, f64::NAN), |d| (d.min, d.max));
            if !(v.is_finite() && v >= min && v <= max) {
                return Err(format!("{key}: must be in [{min}, {max}] (got {v})"));
            }
        }
        if self.battery_critical >= self.battery_low {
            return Err(format!(
                "battery_critical: must be below battery_low (BAT_LOW_THR {}) (got {})",
                self.battery_low, self.battery_critical
            ));
        }
        Ok(())
    }
}

/// Why a set was refused. Display texts fit a MAVLink STATUSTEXT (≤ 100 chars,
/// usually ≤ 50) and name the parameter.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ParamError {
    #[error("{0}: no such parameter")]
    Unknown(String),
    #[error("{0}: value is not finite")]
    NotFinite(String),
    #[error("{name}: {} not in [{}, {}]", short(*.value), short(*.min), short(*.max))]
    OutOfRange {
        name: String,
        value: f64,
        min: f64,
        max: f64,
    },
    #[error("{name}: {} is not an integer", short(*.value))]
    NotIntegral { name: String, value: f64 },
    /// The change was in range but the configuration check refused it; the
    /// message starts with the parameter name.
    #[error("{0}")]
    Invalid(String),
}

/// Why a parameter file was not applied. Nothing from the file is applied then.
#[derive(Debug, thiserror::Error)]
pub enum ParamFileError {
    #[error("cannot read {path}: {source}")]
    Io { path: String, source: io::Error },
    #[error("{path}:{line}: {reason}")]
    Line {
        path: String,
        /// 1-based line number.
        line: usize,
        reason: String,
    },
}

/// The parameter table: the configuration and the extra shell settings, seen
/// through [`definitions`].
#[derive(Debug, Clone, PartialEq)]
pub struct ParamTable {
    cfg: Config,
    extra: ExtraParams,
}

impl ParamTable {
    /// A table over `cfg` and `extra`. The caller passes a configuration that has
    /// passed [`Config::validate`] (as [`Config::from_path`] guarantees); every set
    /// re-checks it, so an invalid one would refuse every change.
    pub fn new(cfg: Config, extra: ExtraParams) -> Self {
        Self { cfg, extra }
    }

    /// The configuration as it is now.
    pub fn config(&self) -> &Config {
        &self.cfg
    }

    /// The extra shell settings as they are now.
    pub fn extra(&self) -> &ExtraParams {
        &self.extra
    }

    /// Number of parameters (MAVLink param_count).
    pub fn len(&self) -> usize {
        DEFS.len()
    }

    /// Always false: the table is static. (Clippy wants it beside `len`.)
    pub fn is_empty(&self) -> bool {
        DEFS.is_empty()
    }

    /// Index (MAVLink param_index) and value of `name`. Exact, case-sensitive
    /// match; trailing NULs (the padding of MAVLink's 16-byte param_id) are ignored.
    pub fn get(&self, name: &str) -> Option<(usize, f64)> {
        let i = index_of(name)?;
        Some((i, self.read(i)?))
    }

    /// Definition and value of the parameter at MAVLink index `i`.
    pub fn get_index(&self, i: usize) -> Option<(&'static ParamDef, f64)> {
        Some((DEFS.get(i)?, self.read(i)?))
    }

    /// Sets `name` to `value` and returns the value now held. Refused (and nothing
    /// changed) if the name is unknown, the value not finite, outside the range,
    /// not an integer for an INT32 parameter, or the resulting configuration fails
    /// [`Config::validate`].
    pub fn set(&mut self, name: &str, value: f64) -> Result<f64, ParamError> {
        let i = index_of(name).ok_or_else(|| ParamError::Unknown(clip(name)))?;
        let (def, access) = match (DEFS.get(i), ACCESS.get(i)) {
            (Some(d), Some(a)) => (d, a),
            _ => return Err(ParamError::Unknown(clip(name))),
        };
        let name = def.name.to_string();
        if !value.is_finite() {
            return Err(ParamError::NotFinite(name));
        }
        if !(value >= def.min && value <= def.max) {
            return Err(ParamError::OutOfRange {
                name,
                value,
                min: def.min,
                max: def.max,
            });
        }
        if def.ty == ParamType::Int32 && value.fract() != 0.0 {
            return Err(ParamError::NotIntegral { name, value });
        }
        // Apply to copies and commit only if the whole tree still validates.
        let mut cfg = self.cfg.clone();
        let mut extra = self.extra;
        (access.set)(&mut cfg, &mut extra, value);
        let checked = cfg
            .validate()
            .map_err(|e| e.to_string())
            .and_then(|()| extra.validate());
        if let Err(msg) = checked {
            let mut text = format!("{name}: {msg}");
            truncate_chars(&mut text, 100);
            return Err(ParamError::Invalid(text));
        }
        self.cfg = cfg;
        self.extra = extra;
        Ok((access.get)(&self.cfg, &self.extra))
    }

    /// Writes every parameter as `NAME=VALUE`, one a line, in table order.
    /// Atomic: the text goes to `<path>.tmp` in the same directory, is synced,
    /// and is renamed over `path`, so a crash leaves the old file or the new one.
    pub fn save(&self, path: &Path) -> io::Result<()> {
        let mut text = String::from("# autopilot parameters: NAME=VALUE (docs/parameters.md)\n");
        for (i, def) in DEFS.iter().enumerate() {
            if let Some(v) = self.read(i) {
                // `{}` prints the shortest text that parses back to the same f64.
                text.push_str(&format!("{}={}\n", def.name, v));
            }
        }
        let tmp = tmp_path(path);
        {
            let mut f = std::fs::File::create(&tmp)?;
            f.write_all(text.as_bytes())?;
            f.sync_all()?;
        }
        std::fs::rename(&tmp, path)?;
        // Make the rename itself durable. Some filesystems refuse to sync a
        // directory; the data is already safe then, so that is not an error.
        if let Some(dir) = path.parent() {
            let dir = if dir.as_os_str().is_empty() {
                Path::new(".")
            } else {
                dir
            };
            if let Ok(d) = std::fs::File::open(dir) {
                let _ = d.sync_all();
            }
        }
        Ok(())
    }

    /// Applies a parameter file written by [`save`](Self::save) (or by hand:
    /// blank lines and `#` comments are allowed; a name given twice takes its
    /// last value). Every line goes through [`set`](Self::set). All or nothing:
    /// the file is parsed and applied to a copy first, and the first bad line is
    /// reported with its number and reason. Returns the number of values applied.
    pub fn load(&mut self, path: &Path) -> Result<usize, ParamFileError> {
        let shown = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| ParamFileError::Io {
            path: shown.clone(),
            source,
        })?;
        let bad = |line: usize, reason: String| ParamFileError::Line {
            path: shown.clone(),
            line,
            reason,
        };
        let mut entries = Vec::new();
        for (n, raw) in text.lines().enumerate() {
            let line = raw.trim();
            if line.is_empty() || line.starts_with('#') {
                continue;
            }
            let (name, value) = line
                .split_once('=')
                .ok_or_else(|| bad(n + 1, "expected NAME=VALUE".to_string()))?;
            let (name, value) = (name.trim(), value.trim());
            let v: f64 = value.parse().map_err(|_| {
                bad(
                    n + 1,
                    format!("{}: '{}' is not a number", clip(name), clip(value)),
                )
            })?;
            entries.push((n + 1, name, v));
        }
        let mut next = self.clone();
        for (line, name, v) in &entries {
            next.set(name, *v).map_err(|e| bad(*line, e.to_string()))?;
        }
        *self = next;
        Ok(entries.len())
    }

    fn read(&self, i: usize) -> Option<f64> {
        ACCESS.get(i).map(|a| (a.get)(&self.cfg, &self.extra))
    }
}

/// The table, in MAVLink param_index order. The order is fixed: ground stations
/// cache parameters by index.
pub fn definitions() -> &'static [ParamDef] {
    DEFS
}

/// Index of `name` (trailing NULs ignored).
fn index_of(name: &str) -> Option<usize> {
    let name = name.trim_end_matches('\0');
    DEFS.iter().position(|d| d.name == name)
}

fn tmp_path(path: &Path) -> PathBuf {
    let mut s = path.as_os_str().to_owned();
    s.push(".tmp");
    PathBuf::from(s)
}

/// A name or text from outside, cut so that error messages stay STATUSTEXT-sized.
fn clip(s: &str) -> String {
    let mut s = s.trim_end_matches('\0').to_string();
    truncate_chars(&mut s, 24);
    s
}

fn truncate_chars(s: &mut String, n: usize) {
    if let Some((i, _)) = s.char_indices().nth(n) {
        s.truncate(i);
    }
}

/// A number in at most ~20 characters (`{}` would spell 1e300 in full).
fn short(v: f64) -> String {
    let a = v.abs();
    if v == 0.0 || (1e-4..1e7).contains(&a) {
        format!("{v}")
    } else {
        format!("{v:e}")
    }
}

/// How one parameter reads and writes its field. Kept apart from [`ParamDef`] so
/// the public definitions stay plain data.
struct Access {
    get: fn(&Config, &ExtraParams) -> f64,
    set: fn(&mut Config, &mut ExtraParams, f64),
}

/// A REAL32 parameter onto an f64 field of the config tree.
macro_rules! cfg_real {
    ($($f:ident).+) => {
        Access {
            get: |c, _| c.$($f).+,
            set: |c, _, v| c.$($f).+ = v,
        }
    };
}

/// A REAL32 parameter onto an f64 field of [`ExtraParams`].
macro_rules! extra_real {
    ($f:ident) => {
        Access {
            get: |_, e| e.$f,
            set: |_, e, v| e.$f = v,
        }
    };
}

/// An INT32 parameter onto a u8 field of [`ExtraParams`] (the table's range
/// keeps it within 0..=255 and integral).
macro_rules! extra_int {
    ($f:ident) => {
        Access {
            get: |_, e| f64::from(e.$f),
            set: |_, e, v| e.$f = v as u8,
        }
    };
}

/// An INT32 parameter onto a [`ReferenceMode`] field: 0 position, 1 full.
macro_rules! cfg_reference {
    ($($f:ident).+) => {
        Access {
            get: |c, _| match c.$($f).+ {
                ReferenceMode::Position => 0.0,
                ReferenceMode::Full => 1.0,
            },
            set: |c, _, v| {
                c.$($f).+ = if v == 0.0 {
                    ReferenceMode::Position
                } else {
                    ReferenceMode::Full
                }
            },
        }
    };
}

/// Both tables from one list, so a definition and its field cannot drift apart.
macro_rules! table {
    ($( { $($def:tt)* } => $access:expr ;)*) => {
        static DEFS: &[ParamDef] = &[ $( ParamDef { $($def)* } ),* ];
        static ACCESS: &[Access] = &[ $( $access ),* ];
    };
}

/// Loop gains: strictly positive (the loop polynomial is (s² + k2 s + k1)², so
/// k1, k2 > 0 is what makes it Hurwitz); the floor 1e-6 stands in for "> 0".
const GAIN_MIN: f64 = 1e-6;
const GAIN_MAX: f64 = 1e4;
/// Tilt limits: validate() wants (0, 80) deg; below 1° the vehicle cannot move
/// sideways, and 79° keeps the closed range inside the open one.
const TILT_MIN: f64 = 1.0;
const TILT_MAX: f64 = 79.0;
/// Thrust fraction: validate() wants (0.25, 1]; below 0.3 of 4·f_max the
/// Qball cannot hover with margin.
const THRUST_MIN: f64 = 0.3;

use ParamType::{Int32, Real32};

table! {
    { name: "LARS_X_K1", ty: Real32, unit: "1/s^2", min: GAIN_MIN, max: GAIN_MAX,
      description: "LARS x loop k1 (Table 1: 3)" } => cfg_real!(autopilot.lars.x.k1);
    { name: "LARS_X_K2", ty: Real32, unit: "1/s", min: GAIN_MIN, max: GAIN_MAX,
      description: "LARS x loop k2 (Table 1: 3.4293)" } => cfg_real!(autopilot.lars.x.k2);
    { name: "LARS_Y_K1", ty: Real32, unit: "1/s^2", min: GAIN_MIN, max: GAIN_MAX,
      description: "LARS y loop k1 (Table 1: 3)" } => cfg_real!(autopilot.lars.y.k1);
    { name: "LARS_Y_K2", ty: Real32, unit: "1/s", min: GAIN_MIN, max: GAIN_MAX,
      description: "LARS y loop k2 (Table 1: 2.6944)" } => cfg_real!(autopilot.lars.y.k2);
    { name: "LARS_Z_K1", ty: Real32, unit: "1/s^2", min: GAIN_MIN, max: GAIN_MAX,
      description: "LARS z loop k1 (Table 1: 3)" } => cfg_real!(autopilot.lars.z.k1);
    { name: "LARS_Z_K2", ty: Real32, unit: "1/s", min: GAIN_MIN, max: GAIN_MAX,
      description: "LARS z loop k2 (Table 1: 2.6944)" } => cfg_real!(autopilot.lars.z.k2);
    { name: "LARS_XI1_K1", ty: Real32, unit: "1/s^2", min: GAIN_MIN, max: GAIN_MAX,
      description: "LARS xi1 loop k1 (Table 1: 176.2)" } => cfg_real!(autopilot.lars.xi1.k1);
    { name: "LARS_XI1_K2", ty: Real32, unit: "1/s", min: GAIN_MIN, max: GAIN_MAX,
      description: "LARS xi1 loop k2 (Table 1: 26.5481)" } => cfg_real!(autopilot.lars.xi1.k2);
    { name: "LARS_XI2_K1", ty: Real32, unit: "1/s^2", min: GAIN_MIN, max: GAIN_MAX,
      description: "LARS xi2 loop k1 (Table 1: 176.2)" } => cfg_real!(autopilot.lars.xi2.k1);
    { name: "LARS_XI2_K2", ty: Real32, unit: "1/s", min: GAIN_MIN, max: GAIN_MAX,
      description: "LARS xi2 loop k2 (Table 1: 26.5481)" } => cfg_real!(autopilot.lars.xi2.k2);
    { name: "LARS_XI3_K1", ty: Real32, unit: "1/s^2", min: GAIN_MIN, max: GAIN_MAX,
      description: "LARS xi3 (heading) loop k1 (Table 1: 26.43)" } => cfg_real!(autopilot.lars.xi3.k1);
    { name: "LARS_XI3_K2", ty: Real32, unit: "1/s", min: GAIN_MIN, max: GAIN_MAX,
      description: "LARS xi3 (heading) loop k2 (Table 1: 10.282)" } => cfg_real!(autopilot.lars.xi3.k2);
    { name: "LARS_TILT_MAX", ty: Real32, unit: "deg", min: TILT_MIN, max: TILT_MAX,
      description: "LARS largest commanded tilt (choice: 35)" } => cfg_real!(autopilot.lars.tilt_max_deg);
    { name: "LARS_ACC_MIN", ty: Real32, unit: "g", min: 0.0, max: 0.9,
      description: "LARS smallest vertical accel command, fraction of g (choice: 0.2)" }
      => cfg_real!(autopilot.lars.accel_min_frac);
    { name: "LARS_THR_MAX", ty: Real32, unit: "1", min: THRUST_MIN, max: 1.0,
      description: "LARS largest thrust, fraction of 4 f_max (choice: 0.9)" }
      => cfg_real!(autopilot.lars.thrust_max_frac);
    { name: "LARS_REF", ty: Int32, unit: "", min: 0.0, max: 1.0,
      description: "LARS reference: 0 position only (paper), 1 full feed-forward (choice: 1)" }
      => cfg_reference!(autopilot.lars.reference);
    { name: "RGTC_KX", ty: Real32, unit: "N/m", min: GAIN_MIN, max: GAIN_MAX,
      description: "RGTC position gain k_x (Table 2: 6)" } => cfg_real!(autopilot.rgtc.k_x);
    { name: "RGTC_KV", ty: Real32, unit: "N s/m", min: GAIN_MIN, max: GAIN_MAX,
      description: "RGTC velocity gain k_v (Table 2: 5.4)" } => cfg_real!(autopilot.rgtc.k_v);
    { name: "RGTC_KR", ty: Real32, unit: "N m/rad", min: GAIN_MIN, max: GAIN_MAX,
      description: "RGTC attitude gain K_R (Table 2: 5.3394)" } => cfg_real!(autopilot.rgtc.k_r);
    { name: "RGTC_KOM", ty: Real32, unit: "N m s/rad", min: GAIN_MIN, max: GAIN_MAX,
      description: "RGTC rate gain K_Omega (Table 2: 0.7)" } => cfg_real!(autopilot.rgtc.k_omega);
    { name: "RGTC_C1", ty: Real32, unit: "kg/s", min: 0.0, max: GAIN_MAX,
      description: "RGTC cross term c1 of e_A (Table 2: 3.6)" } => cfg_real!(autopilot.rgtc.c1);
    { name: "RGTC_C2", ty: Real32, unit: "kg m^2/s", min: 0.0, max: GAIN_MAX,
      description: "RGTC cross term c2 of e_B (Table 2: 0.6)" } => cfg_real!(autopilot.rgtc.c2);
    { name: "RGTC_EPSX", ty: Real32, unit: "N", min: GAIN_MIN, max: 100.0,
      description: "RGTC smoothing eps_x of the robust force term (Table 2: 0.04)" }
      => cfg_real!(autopilot.rgtc.eps_x);
    { name: "RGTC_EPSR", ty: Real32, unit: "N m", min: GAIN_MIN, max: 100.0,
      description: "RGTC smoothing eps_R of the robust moment term (Table 2: 0.04)" }
      => cfg_real!(autopilot.rgtc.eps_r);
    { name: "RGTC_DX", ty: Real32, unit: "N", min: 0.0, max: 100.0,
      description: "RGTC force uncertainty bound delta_x (choice: 0.3; 0 = plain [8])" }
      => cfg_real!(autopilot.rgtc.delta_x_n);
    { name: "RGTC_DR", ty: Real32, unit: "N m", min: 0.0, max: 100.0,
      description: "RGTC moment uncertainty bound delta_R (choice: 0.05)" }
      => cfg_real!(autopilot.rgtc.delta_r_nm);
    { name: "RGTC_TILT_MAX", ty: Real32, unit: "deg", min: TILT_MIN, max: TILT_MAX,
      description: "RGTC largest commanded tilt (choice: 35)" } => cfg_real!(autopilot.rgtc.tilt_max_deg);
    { name: "RGTC_THR_MAX", ty: Real32, unit: "1", min: THRUST_MIN, max: 1.0,
      description: "RGTC largest thrust, fraction of 4 f_max (choice: 0.9)" }
      => cfg_real!(autopilot.rgtc.thrust_max_frac);
    { name: "RGTC_REF", ty: Int32, unit: "", min: 0.0, max: 1.0,
      description: "RGTC reference: 0 position only (paper), 1 full feed-forward (choice: 1)" }
      => cfg_reference!(autopilot.rgtc.reference);
    { name: "CTRL_TYPE", ty: Int32, unit: "", min: 0.0, max: 1.0,
      description: "Controller that flies: 0 LARS, 1 RGTC (choice: 0)" }
      => Access {
          get: |c, _| match c.autopilot.controller {
              ControllerKind::Lars => 0.0,
              ControllerKind::Rgtc => 1.0,
          },
          set: |c, _, v| {
              c.autopilot.controller = if v == 0.0 {
                  ControllerKind::Lars
              } else {
                  ControllerKind::Rgtc
              }
          },
      };
    { name: "MIS_TAKEOFF_ALT", ty: Real32, unit: "m", min: 0.2, max: 100.0,
      description: "Take-off altitude above the start point (choice: 1)" }
      => extra_real!(takeoff_alt_m);
    { name: "COM_OF_LOSS_T", ty: Real32, unit: "s", min: 0.1, max: 60.0,
      description: "Off-board set-point loss before holding position (choice: 0.5, PX4)" }
      => extra_real!(offboard_timeout_s);
    { name: "COM_OF_LAND_T", ty: Real32, unit: "s", min: 0.0, max: 300.0,
      description: "Hold time without off-board set-points before landing (choice: 5)" }
      => extra_real!(offboard_land_s);
    { name: "COM_DL_LOSS_T", ty: Real32, unit: "s", min: 1.0, max: 300.0,
      description: "Ground-station heartbeat loss before failsafe (choice: 5)" }
      => extra_real!(gcs_loss_s);
    { name: "COM_DISARM_PRFLT", ty: Real32, unit: "s", min: 1.0, max: 300.0,
      description: "Armed on the floor without take-off before disarming (choice: 10, PX4)" }
      => extra_real!(disarm_preflight_s);
    { name: "MPC_XY_CRUISE", ty: Real32, unit: "m/s", min: 0.05, max: 3.0,
      description: "Peak speed of mode and mission transfers (choice: 0.5, Appendix B transfer)" }
      => extra_real!(cruise_speed_mps);
    { name: "GF_MAX_VER_DIST", ty: Real32, unit: "m", min: 0.5, max: 100.0,
      description: "Geofence: highest commanded point above home (choice: 3, lab ceiling)" }
      => extra_real!(fence_height_m);
    { name: "GF_MAX_HOR_DIST", ty: Real32, unit: "m", min: 0.5, max: 1000.0,
      description: "Geofence: farthest commanded point from home (choice: 5, lab half-width)" }
      => extra_real!(fence_distance_m);
    { name: "COM_OBL_ACT", ty: Int32, unit: "", min: 0.0, max: 2.0,
      description: "After the off-board loss hold: 0 land, 1 keep holding, 2 return (choice: 0)" }
      => extra_int!(offboard_loss_action);
    { name: "GF_ACTION", ty: Int32, unit: "", min: 0.0, max: 3.0,
      description: "Outside the geofence: 0 warn, 1 hold then land, 2 return, 3 land (choice: 1)" }
      => extra_int!(fence_action);
    { name: "MAV_RATE_MULT", ty: Real32, unit: "1", min: 0.0, max: 10.0,
      description: "Multiplier of the default telemetry rates; 0: heartbeat only (choice: 1)" }
      => extra_real!(telemetry_rate_mult);
    { name: "NAV_DLL_ACT", ty: Int32, unit: "", min: 0.0, max: 3.0,
      description: "Ground-station link loss: 0 none, 1 hold then land, 2 return, 3 land (choice: 1)" }
      => extra_int!(gcs_loss_action);
    { name: "BAT_LOW_THR", ty: Real32, unit: "1", min: 0.05, max: 0.9,
      description: "Battery fraction that warns (choice: 0.25)" }
      => extra_real!(battery_low);
    { name: "BAT_CRIT_THR", ty: Real32, unit: "1", min: 0.02, max: 0.8,
      description: "Battery fraction that lands (choice: 0.15)" }
      => extra_real!(battery_critical);
    { name: "SIM_BAT_DRAIN", ty: Real32, unit: "1", min: 0.0, max: 1000.0,
      description: "Simulated battery drain multiplier, for failsafe tests (choice: 1)" }
      => extra_real!(battery_drain_mult);
    { name: "LARS_TILT_RATE", ty: Real32, unit: "1/s", min: 0.05, max: 1e4,
      description: "LARS largest rate of the commanded tilt ratio (choice: 1e4, off: set-point shaping, issue 12)" }
      => cfg_real!(autopilot.lars.tilt_rate_max);
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn table() -> ParamTable {
        ParamTable::new(Config::default(), ExtraParams::default())
    }

    fn value(t: &ParamTable, name: &str) -> f64 {
        t.get(name).unwrap().1
    }

    fn scratch(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("autopilot-params-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        dir.join(name)
    }

    #[test]
    fn profile_defaults() {
        assert_eq!(
            ExtraParams::for_profile(Profile::Lab),
            ExtraParams::default()
        );
        let x = ExtraParams::for_profile(Profile::Px4Sitl);
        assert_eq!(x.takeoff_alt_m, 2.5);
        assert_eq!(x.fence_distance_m, 1000.0);
        assert_eq!(x.fence_height_m, 100.0);
        assert_eq!(x.offboard_timeout_s, 0.5, "COM_OF_LOSS_T as PX4's");
        assert_eq!(x.profile, Profile::Px4Sitl);
        assert!(x.validate().is_ok(), "{:?}", x.validate());
    }

    #[test]
    fn names_are_short_unique_and_px4_style() {
        assert_eq!(DEFS.len(), ACCESS.len());
        let mut seen = std::collections::HashSet::new();
        for d in definitions() {
            assert!(d.name.len() <= 16, "{} too long", d.name);
            assert!(
                d.name
                    .chars()
                    .all(|c| c.is_ascii_uppercase() || c.is_ascii_digit() || c == '_'),
                "{}",
                d.name
            );
            assert!(seen.insert(d.name), "{} twice", d.name);
            assert!(d.min <= d.max, "{}", d.name);
            assert!(
                ["Table 1", "Table 2", "choice"]
                    .iter()
                    .any(|s| d.description.contains(s)),
                "{} has no source",
                d.name
            );
        }
        assert_eq!(table().len(), DEFS.len());
    }

    #[test]
    fn mav_types() {
        assert_eq!(ParamType::Real32.mav_type(), 9);
        assert_eq!(ParamType::Int32.mav_type(), 6);
    }

    #[test]
    fn defaults_read_back_the_config_defaults() {
        let t = table();
        let cfg = Config::default();
        assert_eq!(value(&t, "LARS_X_K1"), 3.0);
        assert_eq!(value(&t, "LARS_X_K2"), 3.4293);
        assert_eq!(value(&t, "LARS_Y_K2"), 2.6944);
        assert_eq!(value(&t, "LARS_XI1_K1"), 176.2);
        assert_eq!(value(&t, "LARS_XI3_K2"), 10.282);
        assert_eq!(value(&t, "LARS_TILT_MAX"), cfg.autopilot.lars.tilt_max_deg);
        assert_eq!(value(&t, "LARS_REF"), 1.0);
        assert_eq!(value(&t, "RGTC_KR"), 5.3394);
        assert_eq!(value(&t, "RGTC_KX"), 6.0);
        assert_eq!(value(&t, "RGTC_EPSX"), 0.04);
        assert_eq!(value(&t, "RGTC_DX"), 0.3);
        assert_eq!(value(&t, "CTRL_TYPE"), 0.0);
        assert_eq!(value(&t, "MIS_TAKEOFF_ALT"), 1.0);
        assert_eq!(value(&t, "COM_OF_LOSS_T"), 0.5);
        assert_eq!(value(&t, "COM_DL_LOSS_T"), 5.0);
        // Every default is inside its own range, and indices agree.
        for (i, d) in definitions().iter().enumerate() {
            let (def, v) = t.get_index(i).unwrap();
            assert_eq!(def.name, d.name);
            assert!(v >= d.min && v <= d.max, "{} = {v}", d.name);
            assert_eq!(t.get(d.name), Some((i, v)));
        }
        assert!(t.get_index(DEFS.len()).is_none());
        assert!(ExtraParams::default().validate().is_ok());
    }

    #[test]
    fn set_in_range_changes_the_config() {
        let mut t = table();
        assert_eq!(t.set("LARS_X_K2", 4.5), Ok(4.5));
        assert_eq!(t.config().autopilot.lars.x.k2, 4.5);
        assert_eq!(value(&t, "LARS_X_K2"), 4.5);
        assert_eq!(t.set("RGTC_KR", 7.0), Ok(7.0));
        assert_eq!(t.config().autopilot.rgtc.k_r, 7.0);
        assert_eq!(t.set("CTRL_TYPE", 1.0), Ok(1.0));
        assert_eq!(t.config().autopilot.controller, ControllerKind::Rgtc);
        assert_eq!(t.set("LARS_REF", 0.0), Ok(0.0));
        assert_eq!(t.config().autopilot.lars.reference, ReferenceMode::Position);
        assert_eq!(t.set("MIS_TAKEOFF_ALT", 2.5), Ok(2.5));
        assert_eq!(t.extra().takeoff_alt_m, 2.5);
        // MAVLink's param_id is NUL-padded to 16 bytes.
        assert_eq!(t.set("RGTC_DX\0\0\0\0\0\0\0\0\0", 0.0), Ok(0.0));
        assert_eq!(
            t.get("RGTC_DX\0\0\0"),
            Some((t.get("RGTC_DX").unwrap().0, 0.0))
        );
        assert!(t.config().validate().is_ok());
    }

    #[test]
    fn refused_sets_change_nothing() {
        let mut t = table();
        t.set("LARS_Z_K1", 4.0).unwrap();
        let before = t.clone();
        let cases: [(&str, f64); 12] = [
            ("LARS_X_K1", 0.0),
            ("LARS_X_K2", -1.0),
            ("LARS_X_K2", 1e5),
            ("LARS_X_K1", f64::NAN),
            ("RGTC_KR", f64::INFINITY),
            ("LARS_TILT_MAX", 80.0),
            ("RGTC_EPSR", 0.0),
            ("RGTC_DR", -0.1),
            ("CTRL_TYPE", 0.5),
            ("CTRL_TYPE", 2.0),
            ("lars_x_k1", 3.0),
            ("NO_SUCH_PARAM", 1.0),
        ];
        for (name, v) in cases {
            let e = t.set(name, v).unwrap_err();
            let msg = e.to_string();
            assert!(msg.len() <= 100, "{msg}");
            assert!(
                msg.contains(name.to_uppercase().as_str()) || msg.contains(name),
                "{msg}"
            );
            assert_eq!(t, before, "{name} = {v} changed the table");
            assert_eq!(t.config(), before.config());
        }
        assert!(matches!(
            t.set("CTRL_TYPE", 0.5),
            Err(ParamError::NotIntegral { .. })
        ));
        assert!(matches!(
            t.set("LARS_X_K1", f64::NAN),
            Err(ParamError::NotFinite(_))
        ));
        assert!(matches!(t.set("X", 1.0), Err(ParamError::Unknown(_))));
        assert!(matches!(
            t.set("LARS_X_K1", -3.0),
            Err(ParamError::OutOfRange { min, .. }) if min == GAIN_MIN
        ));
        // Huge numbers and long names still give short messages.
        let e = t.set("LARS_X_K1", 1e300).unwrap_err().to_string();
        assert!(e.len() <= 50, "{e}");
        let e = t.set(&"A".repeat(300), 1.0).unwrap_err().to_string();
        assert!(e.len() <= 50, "{e}");
    }

    #[test]
    fn a_thrust_ceiling_below_the_weight_is_refused() {
        // In range ([0.3, 1]) but 0.5 · 24 N = 12 N cannot lift 13.7 N (F4).
        let mut t = ParamTable::new(Config::default(), ExtraParams::default());
        let before = t.clone();
        for name in ["LARS_THR_MAX", "RGTC_THR_MAX"] {
            let e = t.set(name, 0.5).unwrap_err();
            let text = e.to_string();
            assert!(
                matches!(&e, ParamError::Invalid(m) if m.starts_with(name)),
                "{text}"
            );
            assert!(text.contains("not above the weight 13.7 N"), "{text}");
            assert!(text.len() <= 100, "{text}");
            assert_eq!(t, before);
        }
        assert!(t.set("LARS_THR_MAX", 0.6).is_ok(), "14.4 N lifts it");
    }

    #[test]
    fn an_invalid_config_refuses_and_rolls_back() {
        // A config the table did not build (rate out of range) makes validate()
        // fail after the change: the change is refused and nothing moves.
        let mut cfg = Config::default();
        cfg.autopilot.control_rate_hz = 1.0;
        let mut t = ParamTable::new(cfg, ExtraParams::default());
        let before = t.clone();
        let e = t.set("LARS_X_K1", 4.0).unwrap_err();
        assert!(
            matches!(&e, ParamError::Invalid(m) if m.starts_with("LARS_X_K1")),
            "{e}"
        );
        assert!(e.to_string().len() <= 100);
        assert_eq!(t, before);
    }

    #[test]
    fn save_load_round_trips_bit_exactly() {
        let mut t = table();
        t.set("LARS_X_K2", 0.1 + 0.2).unwrap();
        t.set("RGTC_KR", 1.0 / 3.0).unwrap();
        t.set("LARS_XI1_K1", GAIN_MIN).unwrap();
        t.set("RGTC_C1", -0.0).unwrap();
        t.set("CTRL_TYPE", 1.0).unwrap();
        t.set("COM_OF_LAND_T", 12.75).unwrap();
        let path = scratch("round_trip.params");
        t.save(&path).unwrap();
        assert!(!tmp_path(&path).exists());
        let mut back = table();
        assert_eq!(back.load(&path).unwrap(), DEFS.len());
        for i in 0..DEFS.len() {
            let (d, a) = t.get_index(i).unwrap();
            let (_, b) = back.get_index(i).unwrap();
            assert_eq!(a.to_bits(), b.to_bits(), "{}", d.name);
        }
        assert_eq!(back.config(), t.config());
        assert_eq!(back.extra(), t.extra());
        std::fs::remove_file(&path).ok();
    }

    #[test]
    fn a_bad_file_applies_nothing() {
        let path = scratch("bad.params");
        let mut t = table();
        let before = t.clone();
        for (text, line) in [
            ("# ok\nLARS_X_K1=4\n\nRGTC_KR=-1\n", 4),
            ("LARS_X_K1=4\nRGTC_KR 5\n", 2),
            ("LARS_X_K1=4\nRGTC_KR=five\n", 2),
            ("LARS_X_K1=4\nNOPE=1\n", 2),
            ("LARS_X_K1=4\nCTRL_TYPE=0.5\n", 2),
            ("LARS_X_K1=4\nLARS_X_K2=NaN\n", 2),
        ] {
            std::fs::write(&path, text).unwrap();
            match t.load(&path) {
                Err(ParamFileError::Line {
                    line: l, reason, ..
                }) => {
                    assert_eq!(l, line, "{text}: {reason}")
                }
                other => panic!("{text}: {other:?}"),
            }
            assert_eq!(t, before, "{text}");
        }
        std::fs::write(&path, "  LARS_X_K1 = 4 \n# c\nLARS_X_K1=5\n").unwrap();
        assert_eq!(t.load(&path).unwrap(), 2);
        assert_eq!(value(&t, "LARS_X_K1"), 5.0);
        std::fs::remove_file(&path).ok();
        assert!(matches!(
            t.load(&scratch("missing.params")),
            Err(ParamFileError::Io { .. })
        ));
    }

    #[test]
    fn docs_table_matches_the_definitions() {
        // docs/parameters.md is written by hand; this keeps it honest.
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs/parameters.md");
        let text = std::fs::read_to_string(path).unwrap();
        let t = table();
        let rows: Vec<Vec<&str>> = text
            .lines()
            .filter(|l| l.starts_with("| ") && l.contains("| `"))
            .map(|l| l.split('|').map(str::trim).collect())
            .collect();
        assert_eq!(rows.len(), DEFS.len());
        for (i, (row, d)) in rows.iter().zip(definitions()).enumerate() {
            assert_eq!(row[1], i.to_string());
            assert_eq!(row[2], format!("`{}`", d.name));
            let ty = match d.ty {
                Real32 => "REAL32",
                Int32 => "INT32",
            };
            assert_eq!(row[3], ty, "{}", d.name);
            let default: f64 = row[5].parse().unwrap();
            assert_eq!(default, value(&t, d.name), "{} default", d.name);
            let range = row[6].trim_matches(|c| c == '[' || c == ']');
            let (lo, hi) = range.split_once(", ").unwrap();
            assert_eq!(lo.parse::<f64>().unwrap(), d.min, "{} min", d.name);
            assert_eq!(hi.parse::<f64>().unwrap(), d.max, "{} max", d.name);
        }
    }

    fn any_value() -> impl Strategy<Value = f64> {
        prop_oneof![
            any::<f64>(),
            -2.0..2.0f64,
            -10.0..2e4f64,
            Just(0.0),
            Just(-0.0),
            Just(1.0),
            Just(f64::NAN),
            Just(f64::INFINITY),
        ]
    }

    proptest! {
        #[test]
        fn any_sequence_of_sets_leaves_a_valid_config(
            steps in proptest::collection::vec((0..DEFS.len(), any_value()), 1..40)
        ) {
            let mut t = table();
            for (i, v) in steps {
                let before = t.clone();
                let name = DEFS[i].name;
                match t.set(name, v) {
                    Ok(held) => prop_assert_eq!(held.to_bits(), value(&t, name).to_bits()),
                    Err(_) => prop_assert_eq!(&t, &before),
                }
                prop_assert!(t.config().validate().is_ok());
                prop_assert!(t.extra().validate().is_ok());
            }
        }
    }
}
