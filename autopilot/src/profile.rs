//! Vehicle profiles: which defaults a `sitl` vehicle starts with.
//!
//! - `lab` (the default): the paper's indoor lab. Home at the lab's approximate
//!   coordinates (`qball::geo::GeoOrigin::default()`), a 5 m × 3 m geofence,
//!   a 1 m take-off, OFFBOARD entered only from an established ≥ 2 Hz stream.
//! - `px4-sitl`: stands in for PX4's SITL (`make px4_sitl`), so scripts written
//!   for it (MAVSDK's examples among them) run unmodified: PX4's default home
//!   near Zürich (PX4_HOME_LAT / _LON / _ALT honoured, as PX4's
//!   `px4-rc.mavlinksim` does), MIS_TAKEOFF_ALT 2.5 m, a geofence as wide as
//!   the parameter table allows, OFFBOARD accepted when one valid set-point
//!   arrived within COM_OF_LOSS_T (PX4's rule), MAV_CMD_DO_ORBIT.
//!
//! The plant stays the Qball-X4 in both: where a script asks for more than it
//! can fly the vehicle refuses or limits with a STATUSTEXT (docs/mavlink.md
//! "Profiles" lists every value that differs).
//!
//! Pure: the environment is read through a caller-given lookup.

use qball::geo::GeoOrigin;
use serde::{Deserialize, Serialize};

/// Which defaults the vehicle starts with (CLI `--profile`, config `profile`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Profile {
    /// The paper's lab (default).
    #[default]
    Lab,
    /// PX4 SITL's defaults.
    Px4Sitl,
}

/// PX4 SITL's default home (PX4-Autopilot `ROMFS/px4fmu_common/init.d-posix/
/// px4-rc.mavlinksim`, and the Gazebo worlds): 47.397742 N, 8.545594 E, 488 m.
pub const PX4_HOME: GeoOrigin = GeoOrigin {
    lat_deg: 47.397742,
    lon_deg: 8.545594,
    alt_m: 488.0,
};

/// MIS_TAKEOFF_ALT of `px4-sitl`, m: PX4's default (2.5 m).
pub const PX4_TAKEOFF_ALT_M: f64 = 2.5;
/// GF_MAX_HOR_DIST of `px4-sitl`, m: PX4's default is 0 (no limit); the widest
/// the table takes (1000 m, also the missions' coordinate sanity limit), far
/// beyond any of PX4's outdoor examples (the farthest, goto.py, is 190 m).
pub const PX4_FENCE_DISTANCE_M: f64 = 1000.0;
/// GF_MAX_VER_DIST of `px4-sitl`, m: PX4's default is 0 (no limit); the widest
/// the table takes (100 m; the examples fly at most 20 m up).
pub const PX4_FENCE_HEIGHT_M: f64 = 100.0;
/// GF_ACTION of `px4-sitl`: 1, hold (then land after 5 s), as the lab's. PX4's
/// default is its 2, "Hold mode" (PX4 has no land after it; ours keeps the
/// lab's end so an unattended breach does not hover until the battery ends).
pub const PX4_FENCE_ACTION: u8 = 1;
/// MPC_XY_CRUISE of `px4-sitl`, m/s. PX4's 5 m/s is beyond the table (3 m/s);
/// 2 m/s is the speed of do_orbit.py and a transfer the Qball flies with its
/// tilt well inside the controllers' 35°.
pub const PX4_CRUISE_MPS: f64 = 2.0;

impl Profile {
    /// OFFBOARD entry: PX4's rule (one valid set-point within COM_OF_LOSS_T)
    /// rather than the lab's established ≥ 2 Hz stream.
    pub fn offboard_entry_on_one_setpoint(self) -> bool {
        self == Profile::Px4Sitl
    }

    /// Whether MAV_CMD_DO_ORBIT is flown (PX4's POSCTL/ORBIT).
    pub fn has_orbit(self) -> bool {
        self == Profile::Px4Sitl
    }

    /// The geodetic origin (home) the profile puts the vehicle at: None for
    /// the lab (the configuration's own), PX4's for `px4-sitl`, moved by
    /// PX4_HOME_LAT / PX4_HOME_LON / PX4_HOME_ALT when `env` gives them. An
    /// unparsable or out-of-range value is an error naming the variable.
    pub fn home(self, env: impl Fn(&str) -> Option<String>) -> Result<Option<GeoOrigin>, String> {
        if self != Profile::Px4Sitl {
            return Ok(None);
        }
        let mut home = PX4_HOME;
        for (var, slot, bound) in [
            ("PX4_HOME_LAT", &mut home.lat_deg, 89.0),
            ("PX4_HOME_LON", &mut home.lon_deg, 180.0),
            ("PX4_HOME_ALT", &mut home.alt_m, 10_000.0),
        ] {
            if let Some(text) = env(var) {
                let v: f64 = text
                    .trim()
                    .parse()
                    .map_err(|_| format!("{var}: '{text}' is not a number"))?;
                if !(v.is_finite() && v.abs() <= bound) {
                    return Err(format!("{var}: must be within ±{bound} (got {v})"));
                }
                *slot = v;
            }
        }
        Ok(Some(home))
    }
}

impl std::fmt::Display for Profile {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Profile::Lab => "lab",
            Profile::Px4Sitl => "px4-sitl",
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lab_keeps_the_configured_home() {
        assert_eq!(Profile::default(), Profile::Lab);
        let env = |k: &str| (k == "PX4_HOME_LAT").then(|| "10".to_string());
        assert_eq!(
            Profile::Lab.home(env),
            Ok(None),
            "the lab ignores PX4's variables"
        );
        assert!(!Profile::Lab.offboard_entry_on_one_setpoint());
    }

    #[test]
    fn px4_home_environment_is_honoured_and_checked() {
        assert_eq!(Profile::Px4Sitl.home(|_| None), Ok(Some(PX4_HOME)));
        let env = |k: &str| match k {
            "PX4_HOME_LAT" => Some("-35.363261".to_string()),
            "PX4_HOME_ALT" => Some(" 584 ".to_string()),
            _ => None,
        };
        let h = Profile::Px4Sitl.home(env).unwrap().unwrap();
        assert_eq!(h.lat_deg, -35.363261);
        assert_eq!(h.lon_deg, PX4_HOME.lon_deg);
        assert_eq!(h.alt_m, 584.0);
        let bad = |k: &str| (k == "PX4_HOME_LON").then(|| "east".to_string());
        let e = Profile::Px4Sitl.home(bad).unwrap_err();
        assert!(e.contains("PX4_HOME_LON"), "{e}");
        let far = |k: &str| (k == "PX4_HOME_LAT").then(|| "91".to_string());
        let e = Profile::Px4Sitl.home(far).unwrap_err();
        assert!(e.contains("PX4_HOME_LAT") && e.contains("91"), "{e}");
    }
}
