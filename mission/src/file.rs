//! Mission files in TOML.
//!
//! ```toml
//! name = "paper-circle-30"
//! description = "Eq. (30)"
//! start_m = [0.0, 0.0, 0.0]      # default (0, 0, 0): where the vehicle sits
//! start_yaw_rad = 0.0            # default 0
//!
//! [plan.takeoff]                 # optional, defaults as in TakeoffSpec
//! height_m = 1.5
//!
//! [plan.transfer]                # optional: mode = "smooth" | "step"
//! mode = "smooth"
//!
//! [plan.track]
//! duration_s = 37.7
//! [plan.track.trajectory]
//! type = "circle"                # hold | circle | height_circle | vertical_circle | lissajous
//! center_m = [0.0, 0.0, 1.5]
//! radius_m = 0.5
//! omega_radps = -0.5
//! phase_rad = 1.5707963267948966
//!
//! [plan.land]                    # optional, defaults as in LandSpec
//! ```
//!
//! Unknown keys are errors (every table is `deny_unknown_fields`). A syntax or
//! type error keeps toml's message, which shows the line, column and the
//! offending key; a value out of range gives e.g.
//! `plan.track.duration_s: must be > 0 and finite (got -1)`.
//!
//! The shipped missions (`mission/missions/*.toml`) are compiled in:
//! [`shipped_missions`].

use crate::plan::Plan;
use crate::sequence::SequenceRunner;
use crate::validate::{finite, finite3, PlanError};
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};
use std::path::Path;
use thiserror::Error;

/// A mission file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MissionFile {
    /// Short name (non-empty), e.g. `table6-circle`.
    pub name: String,
    /// One line on what the mission reproduces. Default empty.
    #[serde(default)]
    pub description: String,
    /// Where the vehicle sits at the start, m. Default (0, 0, 0).
    #[serde(default)]
    pub start_m: [f64; 3],
    /// Heading at the start, rad. Default 0.
    #[serde(default)]
    pub start_yaw_rad: f64,
    /// The plan.
    pub plan: Plan,
}

/// Why a mission file was rejected.
#[derive(Debug, Error)]
pub enum MissionFileError {
    /// The file could not be read.
    #[error("{path}: {source}")]
    Io {
        /// The path given.
        path: String,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// Not valid TOML, a wrong type, a missing or an unknown key (toml's
    /// message names the key and shows where).
    #[error("{0}")]
    Parse(#[from] toml::de::Error),
    /// A value out of range.
    #[error("{0}")]
    Invalid(#[from] PlanError),
    /// `name` is empty.
    #[error("name: must not be empty")]
    EmptyName,
    /// An error in the file at `path`.
    #[error("{path}: {source}")]
    InFile {
        /// The path given.
        path: String,
        /// What was wrong.
        #[source]
        source: Box<MissionFileError>,
    },
}

impl MissionFile {
    /// Parse and validate a mission from TOML text.
    pub fn from_toml_str(text: &str) -> Result<Self, MissionFileError> {
        let file: Self = toml::from_str(text)?;
        file.validate()?;
        Ok(file)
    }

    /// Read, parse and validate the mission file at `path`.
    pub fn from_path(path: impl AsRef<Path>) -> Result<Self, MissionFileError> {
        read_named(path.as_ref(), Self::from_toml_str)
    }

    /// Check every value (done by the constructors already).
    pub fn validate(&self) -> Result<(), MissionFileError> {
        if self.name.trim().is_empty() {
            return Err(MissionFileError::EmptyName);
        }
        finite3("start_m", &self.start_m)?;
        finite("start_yaw_rad", self.start_yaw_rad)?;
        self.plan.validate(&self.start_pos_m())?;
        // Building the runner also checks what only it computes (durations).
        self.runner()?;
        Ok(())
    }

    /// The start position as a vector, m.
    pub fn start_pos_m(&self) -> Vector3<f64> {
        Vector3::from(self.start_m)
    }

    /// A runner for this mission, from rest at the start (t = 0).
    pub fn runner(&self) -> Result<SequenceRunner, PlanError> {
        SequenceRunner::for_plan(&self.plan, self.start_pos_m(), self.start_yaw_rad)
    }
}

/// A mission file of either form: one Appendix B plan ([`MissionFile`]) or a
/// list of items ([`crate::ItemsFile`]). A TOML file with an `items` array is
/// the second.
// One value per flight, never in a collection: the size difference costs
// nothing, and boxing the plan would only add an indirection to every use.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, PartialEq)]
pub enum Mission {
    Plan(MissionFile),
    Items(crate::ItemsFile),
}

impl Mission {
    /// Parse TOML text of either form (the plan form is also validated; the
    /// items are checked when converted, as an upload is).
    pub fn from_toml_str(text: &str) -> Result<Self, MissionFileError> {
        let table: toml::Table = toml::from_str(text)?;
        if table.contains_key("items") {
            let f: crate::ItemsFile = toml::from_str(text)?;
            if f.name.trim().is_empty() {
                return Err(MissionFileError::EmptyName);
            }
            finite3("start_m", &f.start_m)?;
            finite("start_yaw_rad", f.start_yaw_rad)?;
            Ok(Mission::Items(f))
        } else {
            MissionFile::from_toml_str(text).map(Mission::Plan)
        }
    }

    /// Read and parse the mission file at `path`.
    pub fn from_path(path: impl AsRef<Path>) -> Result<Self, MissionFileError> {
        read_named(path.as_ref(), Self::from_toml_str)
    }

    /// The mission's name.
    pub fn name(&self) -> &str {
        match self {
            Mission::Plan(f) => &f.name,
            Mission::Items(f) => &f.name,
        }
    }

    /// Where the vehicle sits at the start (home), m.
    pub fn start_m(&self) -> [f64; 3] {
        match self {
            Mission::Plan(f) => f.start_m,
            Mission::Items(f) => f.start_m,
        }
    }

    /// Heading at the start, rad.
    pub fn start_yaw_rad(&self) -> f64 {
        match self {
            Mission::Plan(f) => f.start_yaw_rad,
            Mission::Items(f) => f.start_yaw_rad,
        }
    }

    /// The TOML text of this mission.
    pub fn to_toml(&self) -> Result<String, toml::ser::Error> {
        match self {
            Mission::Plan(f) => toml::to_string(f),
            Mission::Items(f) => toml::to_string(f),
        }
    }
}

impl From<MissionFile> for Mission {
    fn from(f: MissionFile) -> Self {
        Mission::Plan(f)
    }
}

/// Reads the file at `path` and parses it with `parse`; errors name the path.
fn read_named<T>(
    path: &Path,
    parse: impl FnOnce(&str) -> Result<T, MissionFileError>,
) -> Result<T, MissionFileError> {
    let shown = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|source| MissionFileError::Io {
        path: shown.clone(),
        source,
    })?;
    parse(&text).map_err(|e| MissionFileError::InFile {
        path: shown,
        source: Box::new(e),
    })
}

/// The missions shipped in `mission/missions/`, as (name, TOML text).
pub fn shipped_missions() -> Vec<(&'static str, &'static str)> {
    vec![
        (
            "table6-setpoint",
            include_str!("../missions/table6-setpoint.toml"),
        ),
        (
            "table6-circle",
            include_str!("../missions/table6-circle.toml"),
        ),
        (
            "paper-circle-30",
            include_str!("../missions/paper-circle-30.toml"),
        ),
        (
            "appendix-b-horizontal-circle",
            include_str!("../missions/appendix-b-horizontal-circle.toml"),
        ),
        (
            "appendix-b-vertical-circle",
            include_str!("../missions/appendix-b-vertical-circle.toml"),
        ),
        (
            "appendix-b-lissajous",
            include_str!("../missions/appendix-b-lissajous.toml"),
        ),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::flat::{FlatOutput, Trajectory};
    use crate::legs::VehicleObs;
    use crate::plan::{Phase, TransferMode};
    use crate::trajectory::{Circle, TrajectorySpec};

    fn parse_err(text: &str) -> String {
        MissionFile::from_toml_str(text)
            .expect_err("must be rejected")
            .to_string()
    }

    const MINIMAL: &str = r#"
name = "m"
[plan.track]
duration_s = 20.0
[plan.track.trajectory]
type = "hold"
pos_m = [0.0, 0.0, 1.0]
"#;

    #[test]
    fn minimal_file_gets_defaults() {
        let f = MissionFile::from_toml_str(MINIMAL).expect("valid");
        assert_eq!(f.start_m, [0.0; 3]);
        assert_eq!(f.plan.takeoff.height_m, 1.0);
        assert_eq!(f.plan.takeoff.climb_rate_mps, 0.5);
        assert_eq!(f.plan.takeoff.hover_s, 3.0);
        assert_eq!(f.plan.takeoff.tolerance_m, 0.05);
        assert_eq!(f.plan.transfer.mode, TransferMode::Smooth);
        assert_eq!(f.plan.transfer.duration_s, None);
        assert_eq!(f.plan.land.prediction_s, 0.5);
        assert_eq!(f.plan.land.step_m, 0.1);
        assert_eq!(f.plan.land.step_interval_s, 1.0);
        assert_eq!(f.plan.land.final_height_m, 0.0);
        assert_eq!(f.plan.land.motors_off_height_m, 0.004);
        // Integers are accepted for floats.
        let g = MissionFile::from_toml_str(&MINIMAL.replace("20.0", "20")).expect("valid");
        assert_eq!(g.plan.track.duration_s, 20.0);
    }

    #[test]
    fn unknown_key_is_named() {
        let e = parse_err(&MINIMAL.replace("duration_s = 20.0", "duration_s = 20.0\nspeed_up = 2"));
        assert!(e.contains("speed_up"), "{e}");
        let e = parse_err(&format!("{MINIMAL}radius_m = 1.0\n"));
        assert!(e.contains("radius_m"), "{e}");
        let e = parse_err(&format!("{MINIMAL}[plan.land]\nstep_cm = 10\n"));
        assert!(e.contains("step_cm"), "{e}");
        let e = parse_err(&MINIMAL.replace("\"hold\"", "\"spiral\""));
        assert!(e.contains("spiral"), "{e}");
    }

    #[test]
    fn negative_duration_is_named() {
        let e = parse_err(&MINIMAL.replace("20.0", "-1"));
        assert!(
            e.contains("plan.track.duration_s: must be > 0 and finite (got -1)"),
            "{e}"
        );
        let e = parse_err(&format!("{MINIMAL}[plan.transfer]\nduration_s = -3.0\n"));
        assert!(e.contains("plan.transfer.duration_s"), "{e}");
        let e = parse_err(&format!("{MINIMAL}[plan.land]\nstep_interval_s = 0.0\n"));
        assert!(e.contains("plan.land.step_interval_s"), "{e}");
    }

    #[test]
    fn wrong_type_is_named() {
        let e = parse_err(&MINIMAL.replace("20.0", "\"twenty\""));
        assert!(e.contains("duration_s"), "{e}");
        assert!(e.contains("line"), "{e}");
        let e = parse_err(&format!("{MINIMAL}[plan.takeoff]\nheight_m = [1.0]\n"));
        assert!(e.contains("height_m"), "{e}");
        let e = parse_err(&MINIMAL.replace("name = \"m\"", "name = \"\""));
        assert!(e.contains("name"), "{e}");
        let e = parse_err(&MINIMAL.replace("[0.0, 0.0, 1.0]", "[0.0, 1.0]"));
        assert!(e.contains("pos_m") && e.contains("length 3"), "{e}");
        let circle = MINIMAL.replace(
            "type = \"hold\"\npos_m = [0.0, 0.0, 1.0]",
            "type = \"circle\"\ncenter_m = [0.0, 0.0, 1.0]\nradius_m = \"big\"\nomega_radps = 1.0",
        );
        let e = parse_err(&circle);
        assert!(e.contains("radius_m") && e.contains("invalid type"), "{e}");
        let e = parse_err(&MINIMAL.replace("type = \"hold\"\n", ""));
        assert!(e.contains("type"), "{e}");
    }

    #[test]
    fn missing_file_is_an_io_error_naming_the_path() {
        let e = MissionFile::from_path("/nonexistent/dir/m.toml").expect_err("no file");
        assert!(matches!(e, MissionFileError::Io { .. }));
        assert!(e.to_string().contains("/nonexistent/dir/m.toml"));
    }

    #[test]
    fn shipped_files_load_from_disk_too() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("missions");
        for (name, text) in shipped_missions() {
            let f = MissionFile::from_path(dir.join(format!("{name}.toml"))).expect("loads");
            assert_eq!(f, MissionFile::from_toml_str(text).expect("parses"));
        }
    }

    #[test]
    fn paper_files_match_the_paper() {
        let get = |n: &str| {
            let (_, text) = shipped_missions()
                .into_iter()
                .find(|(m, _)| *m == n)
                .expect("shipped");
            MissionFile::from_toml_str(text).expect("valid")
        };
        let f = get("paper-circle-30");
        assert_eq!(f.plan.takeoff.height_m, 1.5);
        let TrajectorySpec::Circle(c) = f.plan.track.trajectory else {
            panic!("circle expected")
        };
        let eq30 = Circle::paper_eq30();
        for t in [0.0, 1.0, std::f64::consts::PI, 20.0] {
            // phase_rad is written to 17 digits: same f64 as π/2.
            assert!((c.sample(t).pos_m - eq30.sample(t).pos_m).norm() < 1e-15);
        }
        let f = get("table6-circle");
        assert_eq!(
            f.plan.track.trajectory,
            TrajectorySpec::Circle(Circle::table6())
        );
        let f = get("table6-setpoint");
        assert_eq!(f.plan.takeoff.height_m, 0.5);
        let s = f.plan.track.trajectory.start();
        assert_eq!(s, FlatOutput::hold(Vector3::new(0.4, 0.0, 0.5), 0.0));
    }

    /// Every shipped mission parses, validates and runs to Done with finite
    /// set-points, driven by an observer that follows the set-point; its
    /// tracking stays inside a 3 m × 3 m × 2 m lab and under 2 m/s².
    #[test]
    fn every_shipped_mission_runs_to_done() {
        let missions = shipped_missions();
        assert_eq!(missions.len(), 6);
        for (name, text) in missions {
            let f = MissionFile::from_toml_str(text).unwrap_or_else(|e| panic!("{name}: {e}"));
            assert_eq!(f.name, name);
            assert!(!f.description.is_empty());
            let d = f.plan.track.duration_s;
            assert!((20.0..=40.0).contains(&d), "{name}: {d}");
            let mut r = f.runner().expect("valid");
            let dt = 0.01;
            let mut obs = VehicleObs {
                pos_m: f.start_pos_m(),
                vel_mps: Vector3::zeros(),
                landed: true,
            };
            let mut done_at = None;
            let (mut lo, mut hi) = (Vector3::repeat(f64::MAX), Vector3::repeat(f64::MIN));
            let mut peak_acc: f64 = 0.0;
            // Takeoff + hover + transfer + ≤ 40 s + landing from ≤ 2 m < 120 s.
            for i in 0..12_000 {
                let c = r.update(i as f64 * dt, &obs);
                assert!(c.setpoint.is_finite(), "{name} at {i}");
                lo = lo.inf(&c.setpoint.pos_m);
                hi = hi.sup(&c.setpoint.pos_m);
                if c.phase != Phase::Land {
                    peak_acc = peak_acc.max(c.setpoint.acc_mps2.norm());
                }
                obs = VehicleObs {
                    pos_m: c.setpoint.pos_m,
                    vel_mps: c.setpoint.vel_mps,
                    landed: c.setpoint.pos_m.z <= 1e-9,
                };
                if c.phase == Phase::Done {
                    assert!(!c.motors_on);
                    done_at = Some(i);
                    break;
                }
            }
            assert!(done_at.is_some(), "{name} did not finish");
            let span = hi - lo;
            assert!(span.x <= 3.0 && span.y <= 3.0, "{name}: span {span:?}");
            assert!(
                lo.z >= 0.0 && hi.z <= 2.0,
                "{name}: z in [{}, {}]",
                lo.z,
                hi.z
            );
            assert!(peak_acc < 2.0, "{name}: peak acc {peak_acc}");
        }
    }
}
